#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "understory/field/cylinder_forest.hpp"
#include "understory/field/distance_field.hpp"

namespace {

using understory::CylinderForest;
using understory::Trunk;
using Forest = CylinderForest<double>;

// Independent reference: signed distance through the nearest surface point (clamping),
// not through the radial/axial decomposition the class uses.
double reference_cylinder(const Trunk<double>& t, const Eigen::Vector3d& p) {
  // Plain scalars: this runs millions of times in the Debug sanitizer build.
  const double rx = p.x() - t.center.x(), ry = p.y() - t.center.y(), z = p.z();
  const double rho = std::sqrt(rx * rx + ry * ry);
  const bool inside = rho <= t.radius && z >= t.base && z <= t.top;
  if (inside) return -std::min({t.radius - rho, z - t.base, t.top - z});
  // Nearest point of the solid: clamp radially, then axially.
  const double scale = rho > t.radius ? t.radius / rho : 1.0;
  const double qx = t.center.x() + rx * scale, qy = t.center.y() + ry * scale;
  const double qz = std::clamp(z, t.base, t.top);
  const double ex = p.x() - qx, ey = p.y() - qy, ez = z - qz;
  return std::sqrt(ex * ex + ey * ey + ez * ez);
}

struct Reference {
  double distance;
  long trunk;  // -1: ground or cap
  double gap;  // distance to the second-nearest piece minus the nearest (kink detector)
};

Reference brute_force(const std::vector<Trunk<double>>& trunks, const Forest::Params& params,
                      const Eigen::Vector3d& p) {
  double best = params.max_distance, second = std::numeric_limits<double>::infinity();
  long best_trunk = -1;
  auto offer = [&](double d, long k) {
    if (d < best) {
      second = best;
      best = d;
      best_trunk = k;
    } else if (d < second) {
      second = d;
    }
  };
  if (params.ground_height) offer(p.z() - *params.ground_height, -1);
  for (std::size_t k = 0; k < trunks.size(); ++k)
    offer(reference_cylinder(trunks[k], p), static_cast<long>(k));
  return {best, best_trunk, second - best};
}

// True when p is within eps of a place where one trunk's distance is not C2: the inside
// medial surface r = a, the rim boundaries r = 0 / a = 0, the axis, or the top/bottom
// equidistance plane.
bool near_own_kink(const Trunk<double>& t, const Eigen::Vector3d& p, double eps) {
  const double rho = (p.head<2>() - t.center).norm();
  const double r = rho - t.radius;
  const double below = t.base - p.z(), above = p.z() - t.top;
  const double a = std::max(below, above);
  return std::abs(r) < eps || std::abs(a) < eps || (r < 0 && a < 0 && std::abs(r - a) < eps) ||
         rho < eps || std::abs(above - below) < eps;
}

std::vector<Trunk<double>> random_trunks(std::mt19937_64& rng, int n, double extent) {
  std::uniform_real_distribution<double> xy(0.0, extent), radius(0.08, 0.6), base(-2.0, 0.5),
      height(2.0, 25.0);
  std::vector<Trunk<double>> trunks(static_cast<std::size_t>(n));
  for (Trunk<double>& t : trunks) {
    t.center = Eigen::Vector2d(xy(rng), xy(rng));
    t.radius = radius(rng);
    t.base = base(rng);
    t.top = t.base + height(rng);
  }
  return trunks;
}

// Query points of the kinds the issue names: anywhere (incl. outside the grid), inside
// trunks, above trunk tops, near the ground.
std::vector<Eigen::Vector3d> sample_points(std::mt19937_64& rng,
                                           const std::vector<Trunk<double>>& trunks, double extent,
                                           int per_kind) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<std::size_t> pick(0, trunks.size() - 1);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < per_kind; ++i) {
    points.emplace_back(-20 + (extent + 40) * u(rng), -20 + (extent + 40) * u(rng),
                        -3 + 32 * u(rng));
    const Trunk<double>& t = trunks[pick(rng)];
    const double ang = 6.283185307179586 * u(rng);
    const double rr = t.radius * std::sqrt(u(rng));
    points.emplace_back(t.center.x() + rr * std::cos(ang), t.center.y() + rr * std::sin(ang),
                        t.base + (t.top - t.base) * u(rng));  // inside
    const double rr2 = 1.5 * t.radius * u(rng);
    points.emplace_back(t.center.x() + rr2 * std::cos(ang), t.center.y() + rr2 * std::sin(ang),
                        t.top + 2.0 * u(rng));  // above the top, over or beside the trunk
    points.emplace_back(extent * u(rng), extent * u(rng), -0.5 + 1.0 * u(rng));  // near ground
  }
  return points;
}

}  // namespace

TEST_CASE("CylinderForest matches brute force over all trunks", "[field][forest]") {
  std::mt19937_64 rng(11);
  const double extent = 150.0;
  const auto trunks = random_trunks(rng, 1000, extent);
  for (const bool ground : {false, true}) {
    Forest::Params params;
    if (ground) params.ground_height = 0.0;
    params.max_distance = std::numeric_limits<double>::infinity();
    const Forest forest(trunks, params);
    REQUIRE(forest.status() == understory::Status::success);
    int inside = 0, checked = 0;
    for (const Eigen::Vector3d& p : sample_points(rng, trunks, extent, 300)) {
      const Reference ref = brute_force(trunks, params, p);
      const double d = forest(p, nullptr);
      REQUIRE(d == Approx(ref.distance).margin(1e-12));
      if (ref.trunk >= 0 && ref.gap > 1e-9) {
        const auto nearest = forest.nearest_trunk(p);
        REQUIRE(nearest.has_value());
        CHECK(static_cast<long>(*nearest) == ref.trunk);
      }
      inside += d < 0;
      ++checked;
    }
    CHECK(inside > 240);  // the inside samples really are inside
    CHECK(checked == 1200);
  }
}

TEST_CASE("CylinderForest with 100,000 trunks matches brute force", "[field][forest]") {
  std::mt19937_64 rng(12);
  const double extent = 1000.0;
  const auto trunks = random_trunks(rng, 100000, extent);
  Forest::Params params;
  params.ground_height = 0.0;
  const Forest forest(trunks, params);
  REQUIRE(forest.status() == understory::Status::success);
  for (const Eigen::Vector3d& p : sample_points(rng, trunks, extent, 15)) {
    REQUIRE(forest(p, nullptr) == Approx(brute_force(trunks, params, p).distance).margin(1e-12));
  }
}

TEST_CASE("CylinderForest is exact in clumped forests (search past the first cell)",
          "[field][forest]") {
  // Dense clumps separated by clearings: many queries find no trunk within the cells' list
  // margin and fall back to the ring search, with and without ground, inside and outside the
  // grid rectangle, at grid sizes from one cell to many.
  std::mt19937_64 rng(15);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (const int clumps : {1, 3, 12}) {
    std::vector<Trunk<double>> trunks;
    for (int c = 0; c < clumps; ++c) {
      const Eigen::Vector2d centre(200.0 * u(rng), 80.0 * u(rng));
      const int n = 5 + static_cast<int>(60 * u(rng));
      for (int k = 0; k < n; ++k) {
        Trunk<double> t;
        t.center = centre + Eigen::Vector2d(6.0 * u(rng) - 3.0, 6.0 * u(rng) - 3.0);
        t.radius = 0.05 + 0.5 * u(rng);
        t.base = -1.0 + u(rng);
        t.top = t.base + 1.0 + 20.0 * u(rng);
        trunks.push_back(t);
      }
    }
    for (const bool ground : {false, true}) {
      Forest::Params params;
      if (ground) params.ground_height = 0.2;
      params.max_distance = std::numeric_limits<double>::infinity();
      const Forest forest(trunks, params);
      for (int i = 0; i < 3000; ++i) {
        const Eigen::Vector3d p(-30.0 + 260.0 * u(rng), -30.0 + 140.0 * u(rng),
                                -2.0 + 12.0 * u(rng));
        REQUIRE(forest(p, nullptr) ==
                Approx(brute_force(trunks, params, p).distance).margin(1e-12));
      }
      // Near trunks: just outside, inside and on the surface.
      for (const Trunk<double>& t : trunks) {
        const double ang = 6.283185307179586 * u(rng);
        const double rr = t.radius * (0.5 + u(rng));
        const Eigen::Vector3d p(t.center.x() + rr * std::cos(ang),
                                t.center.y() + rr * std::sin(ang), t.base + 3.0 * u(rng) - 1.0);
        REQUIRE(forest(p, nullptr) ==
                Approx(brute_force(trunks, params, p).distance).margin(1e-12));
      }
    }
  }
}

TEST_CASE("CylinderForest gradient and Hessian match central differences", "[field][forest]") {
  std::mt19937_64 rng(13);
  const double extent = 60.0;
  const auto trunks = random_trunks(rng, 300, extent);
  Forest::Params params;
  params.ground_height = 0.0;
  const Forest forest(trunks, params);
  const double h = 1e-5;
  int checked = 0, hessian_nonzero = 0;
  for (const Eigen::Vector3d& p : sample_points(rng, trunks, extent, 400)) {
    const Reference ref = brute_force(trunks, params, p);
    if (ref.gap < 1e-3) continue;  // union kink: two pieces within 1 mm
    if (ref.trunk >= 0 && near_own_kink(trunks[static_cast<std::size_t>(ref.trunk)], p, 1e-3))
      continue;
    Eigen::Vector3d g;
    Eigen::Matrix3d H;
    const double d = forest(p, &g, &H);
    REQUIRE(d == Approx(ref.distance).margin(1e-12));
    Eigen::Vector3d g_fd;
    Eigen::Matrix3d H_fd;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d e = Eigen::Vector3d::Zero();
      e[k] = h;
      Eigen::Vector3d gp, gm;
      g_fd[k] = (forest(p + e, &gp) - forest(p - e, &gm)) / (2 * h);
      H_fd.col(k) = (gp - gm) / (2 * h);
    }
    REQUIRE((g - g_fd).norm() < 1e-6);
    // Relative to the curvature scale 1/R: the FD error is O(h^2 / R^3).
    REQUIRE((H - H_fd).norm() < 1e-4 * std::max(1.0, H.norm()));
    REQUIRE((H - H.transpose()).norm() < 1e-12);
    REQUIRE(g.norm() == Approx(1.0).margin(1e-12));  // eikonal away from kinks
    hessian_nonzero += H.norm() > 1e-3;
    ++checked;
  }
  CHECK(checked > 1200);
  CHECK(hessian_nonzero > 300);
}

TEST_CASE("CylinderForest pieces: side, cap, rim, ground, axis", "[field][forest]") {
  Trunk<double> t;
  t.center = Eigen::Vector2d(1.0, 2.0);
  t.radius = 0.5;
  t.base = 0.0;
  t.top = 10.0;
  Forest::Params params;
  params.ground_height = -1.0;
  const Forest forest({t}, params);
  Eigen::Vector3d g;
  Eigen::Matrix3d H;
  // Side: 1.5 m from the axis at mid height.
  CHECK(forest(Eigen::Vector3d(2.5, 2.0, 5.0), &g, &H) == Approx(1.0));
  CHECK((g - Eigen::Vector3d(1, 0, 0)).norm() < 1e-15);
  CHECK(H(1, 1) == Approx(1.0 / 1.5));
  // Above the cap, over the axis: axial piece.
  CHECK(forest(Eigen::Vector3d(1.2, 2.0, 12.0), &g, &H) == Approx(2.0));
  CHECK((g - Eigen::Vector3d(0, 0, 1)).norm() < 1e-15);
  CHECK(H.norm() == 0.0);
  // Rim: 3-4-5 triangle off the top edge.
  CHECK(forest(Eigen::Vector3d(1.0, 2.0 + 0.5 + 3.0, 14.0), &g, &H) == Approx(5.0));
  CHECK((g - Eigen::Vector3d(0, 0.6, 0.8)).norm() < 1e-12);
  // Inside near the base: axial piece, pointing down.
  CHECK(forest(Eigen::Vector3d(1.0, 2.1, 0.1), &g) == Approx(-0.1));
  CHECK((g - Eigen::Vector3d(0, 0, -1)).norm() < 1e-15);
  // On the axis, mid height: radial piece with the documented +x direction, finite Hessian.
  CHECK(forest(Eigen::Vector3d(1.0, 2.0, 5.0), &g, &H) == Approx(-0.5));
  CHECK((g - Eigen::Vector3d(1, 0, 0)).norm() < 1e-15);
  CHECK(H.allFinite());
  // Ground wins below the trunk base, far from the trunk.
  CHECK(forest(Eigen::Vector3d(30.0, 2.0, -0.5), &g, &H) == Approx(0.5));
  CHECK((g - Eigen::Vector3d(0, 0, 1)).norm() < 1e-15);
  CHECK(forest(Eigen::Vector3d(30.0, 2.0, -1.5), &g) == Approx(-0.5));  // below ground
}

TEST_CASE("CylinderForest distance cap and far queries", "[field][forest]") {
  Trunk<double> t;
  t.center = Eigen::Vector2d(0.0, 0.0);
  t.radius = 0.2;
  Forest::Params params;
  params.max_distance = 20.0;
  const Forest capped({t}, params);
  Eigen::Vector3d g;
  Eigen::Matrix3d H;
  CHECK(capped(Eigen::Vector3d(10.2, 0, 0), &g) == Approx(10.0));
  CHECK(capped(Eigen::Vector3d(500.0, -300.0, 0), &g, &H) == 20.0);
  CHECK(g.norm() == 0.0);
  CHECK(H.norm() == 0.0);
  CHECK_FALSE(capped.nearest_trunk(Eigen::Vector3d(500.0, 0, 0)).has_value());

  params.max_distance = std::numeric_limits<double>::infinity();
  const Forest exact({t}, params);
  CHECK(exact(Eigen::Vector3d(1e6, 0, 0), &g) == Approx(1e6 - 0.2));
  CHECK(exact(Eigen::Vector3d(-1e30, 1e30, 0), &g) > 1e29);  // no int overflow in the grid

  // inf reads as far away (the cap, zero derivatives).
  CHECK(capped(Eigen::Vector3d(std::numeric_limits<double>::infinity(), 0, 0), &g, &H) == 20.0);
  CHECK(g.norm() == 0.0);
  CHECK(H.norm() == 0.0);

  const Forest empty({}, Forest::Params{});
  CHECK(empty(Eigen::Vector3d(0, 0, 0), &g) == 100.0);
  CHECK(g.norm() == 0.0);
}

TEST_CASE("CylinderForest answers a NaN query with NaN", "[field][forest]") {
  // So a caller can name the bad query (the planner: Status::field_non_finite) instead of
  // reading clear space. Every coordinate, with and without ground, and an empty forest.
  std::mt19937_64 rng(14);
  const auto trunks = random_trunks(rng, 50, 20.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Forest::Params with_ground;
  with_ground.ground_height = 0.0;
  for (const Forest& forest : {Forest(trunks), Forest(trunks, with_ground), Forest({})}) {
    for (int axis = 0; axis < 3; ++axis) {
      Eigen::Vector3d p(10.0, 10.0, 1.0);
      p[axis] = nan;
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
      CHECK(std::isnan(forest(p, nullptr)));
      CHECK(std::isnan(forest(p, &g)));
      CHECK(g.array().isNaN().all());
      g.setZero();
      CHECK(std::isnan(forest(p, &g, &H)));
      CHECK(g.array().isNaN().all());
      CHECK(H.array().isNaN().all());
      CHECK_FALSE(forest.nearest_trunk(p).has_value());
    }
    // A finite query next to it is unaffected.
    CHECK(std::isfinite(forest(Eigen::Vector3d(10.0, 10.0, 1.0), nullptr)));
  }
}

TEST_CASE("CylinderForest sparse, wide worlds keep the grid bounded", "[field][forest]") {
  Trunk<double> a, b;
  a.center = Eigen::Vector2d(-1e6, 0);
  b.center = Eigen::Vector2d(1e6, 1e6);
  Forest::Params params;
  params.max_distance = std::numeric_limits<double>::infinity();
  const Forest forest({a, b}, params);
  CHECK(forest.cell_size() > 1000.0);
  const Eigen::Vector3d p(1e6 + 3.15, 1e6, 0);
  CHECK(forest(p, nullptr) == Approx(3.0));
  CHECK(forest(Eigen::Vector3d(0, 0, 0), nullptr) == Approx(1e6 - 0.15));
}

TEST_CASE("CylinderForest rejects bad input with a named status", "[field][forest]") {
  Trunk<double> good, bad_radius, bad_height, nan_center;
  bad_radius.radius = 0.0;
  bad_height.top = bad_height.base - 1.0;
  nan_center.center.x() = std::numeric_limits<double>::quiet_NaN();
  using understory::Status;
  CHECK(Forest({good}).status() == Status::success);
  CHECK(Forest({good, bad_radius}).status() == Status::invalid_parameters);
  CHECK(Forest({bad_height}).status() == Status::invalid_parameters);
  CHECK(Forest({nan_center}).status() == Status::non_finite_input);
  Forest::Params p;
  p.cell_size = -1.0;
  CHECK(Forest({good}, p).status() == Status::invalid_parameters);
  p = Forest::Params{};
  p.ground_height = std::numeric_limits<double>::infinity();
  const Forest f({good}, p);
  CHECK(f.status() == Status::non_finite_input);
  CHECK(f.trunks().empty());
  CHECK(std::isfinite(f(Eigen::Vector3d(0, 0, 0), nullptr)));
}

TEST_CASE("CylinderForest meets the contract, in double and float", "[field][forest]") {
  STATIC_REQUIRE(understory::is_distance_field_v<Forest>);
  STATIC_REQUIRE(understory::has_hessian_v<Forest>);
  STATIC_REQUIRE(understory::has_hessian_v<CylinderForest<float>, float>);
  Trunk<float> t;
  const CylinderForest<float> forest({t});
  Eigen::Vector3f g;
  Eigen::Matrix3f H;
  CHECK(forest(Eigen::Vector3f(1.15f, 0.0f, 1.0f), &g, &H) == Approx(1.0f));
}

TEST_CASE("CylinderForest candidate cells are exact near ties, offsets and overlaps",
          "[field][forest]") {
  // The candidate grid settles a query from a per-cell list when the 2-D nearest trunk is
  // also the 3-D nearest; these worlds stress the list filter and the hand-over to the
  // general search: points nearly equidistant from two trunks, short trunks next to tall
  // ones (the 2-D winner is not the 3-D one above its top), disks larger than the cells,
  // overlapping trunks, and coordinates offset as in a UTM frame.
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  struct World {
    double offset, extent, r_lo, r_hi;
    int n;
  };
  for (const World& w : {World{0.0, 60.0, 0.05, 0.4, 400}, World{0.0, 30.0, 0.8, 3.0, 150},
                         World{5.0e5, 80.0, 0.1, 0.5, 600}, World{0.0, 5.0, 0.3, 1.5, 40}}) {
    std::vector<Trunk<double>> trunks(static_cast<std::size_t>(w.n));
    for (Trunk<double>& t : trunks) {
      t.center = Eigen::Vector2d(w.offset + w.extent * u(rng), w.offset + w.extent * u(rng));
      t.radius = w.r_lo + (w.r_hi - w.r_lo) * u(rng);
      t.base = -1.0 + 0.5 * u(rng);
      t.top = u(rng) < 0.5 ? 1.0 + 2.0 * u(rng) : 10.0 + 10.0 * u(rng);
    }
    for (const bool ground : {false, true}) {
      Forest::Params params;
      if (ground) params.ground_height = -0.5;
      const Forest forest(trunks, params);
      REQUIRE(forest.status() == understory::Status::success);
      std::uniform_int_distribution<std::size_t> pick(0, trunks.size() - 1);
      for (int i = 0; i < 3000; ++i) {
        // On the weighted bisector of two trunks (|p - c_a| - R_a = |p - c_b| - R_b), moved
        // off it by up to 1e-9 m, at heights below, within and above the short tops.
        const Trunk<double>& a = trunks[pick(rng)];
        const Trunk<double>& b = trunks[pick(rng)];
        const Eigen::Vector2d ab = b.center - a.center;
        const double len = ab.norm();
        if (len < 1e-6) continue;
        const Eigen::Vector2d e = ab / len, n(-e.y(), e.x());
        // Point on the segment where the two radial distances agree, then slid sideways along
        // the normal (a first-order move along the bisector).
        const double s = 0.5 * (len + a.radius - b.radius);
        const Eigen::Vector2d q =
            a.center + s * e + (2.0 * u(rng) - 1.0) * 0.2 * len * n + (u(rng) - 0.5) * 2e-9 * e;
        const Eigen::Vector3d p(q.x(), q.y(), -1.5 + 6.0 * u(rng));
        const Reference ref = brute_force(trunks, params, p);
        Eigen::Vector3d g;
        REQUIRE(forest(p, &g) == Approx(ref.distance).margin(1e-9));
        // Random points over the world and just around it.
        const Eigen::Vector3d r(w.offset - 2.0 + (w.extent + 4.0) * u(rng),
                                w.offset - 2.0 + (w.extent + 4.0) * u(rng), -1.5 + 6.0 * u(rng));
        REQUIRE(forest(r, &g) == Approx(brute_force(trunks, params, r).distance).margin(1e-9));
      }
    }
  }
}
