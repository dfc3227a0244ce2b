#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "understory/field/distance_field.hpp"
#include "understory/map/esdf_map.hpp"

namespace {

using understory::EsdfMap;
using understory::OccupancyMap;
using understory::UnknownPolicy;
using understory::VoxelState;

static_assert(understory::is_distance_field_v<EsdfMap, double>);
static_assert(understory::has_hessian_v<EsdfMap, double>);

OccupancyMap::Params window_params() {
  OccupancyMap::Params p;
  p.origin = Eigen::Vector3d(-1.73, 0.41, -0.2);
  p.resolution = 0.1;
  p.size = Eigen::Vector3i(36, 30, 14);
  p.occlusion_depth = 0.3;
  return p;
}

// Brute force: for each voxel, the nearest voxel centre of the other kind (obstacle under
// the policy or not) among all voxels of the window, truncated to +-max_distance. Offsets
// are tried in order of length, so the first voxel of the other kind is the nearest; any
// offset of length >= max_distance gives the truncated value, so longer ones are not listed.
struct BruteForce {
  std::vector<Eigen::Vector3i> offsets;  // sorted by squared length
  BruteForce(double max_distance, double resolution) {
    const int m = static_cast<int>(std::ceil(max_distance / resolution)) + 1;
    for (int dz = -m; dz <= m; ++dz)
      for (int dy = -m; dy <= m; ++dy)
        for (int dx = -m; dx <= m; ++dx)
          if (resolution * std::sqrt(dx * dx + dy * dy + dz * dz) < max_distance + resolution)
            offsets.emplace_back(dx, dy, dz);
    std::stable_sort(offsets.begin(), offsets.end(),
                     [](const Eigen::Vector3i& a, const Eigen::Vector3i& b) {
                       return a.squaredNorm() < b.squaredNorm();
                     });
  }
  float operator()(const OccupancyMap& map, const EsdfMap& esdf, const Eigen::Vector3i& v) const {
    const double dmax = esdf.params().max_distance;
    const bool obstacle = esdf.is_obstacle(map.state(v));
    double d = dmax;
    for (const Eigen::Vector3i& o : offsets) {
      const Eigen::Vector3i w = v + o;
      if (!map.in_window(w) || esdf.is_obstacle(map.state(w)) == obstacle) continue;
      d = std::min(dmax, map.resolution() * std::sqrt(static_cast<double>(o.squaredNorm())));
      break;
    }
    return static_cast<float>(obstacle ? -d : d);
  }
};

void require_exact(const OccupancyMap& map, const EsdfMap& esdf, int step) {
  const BruteForce brute_force(esdf.params().max_distance, map.resolution());
  const Eigen::Vector3i n = map.size();
  int mismatches = 0;
  for (int z = 0; z < n.z(); ++z)
    for (int y = 0; y < n.y(); ++y)
      for (int x = 0; x < n.x(); ++x) {
        const Eigen::Vector3i v(x, y, z);
        if (esdf.voxel_distance(v) != brute_force(map, esdf, v)) ++mismatches;
      }
  INFO("step " << step);
  REQUIRE(mismatches == 0);
}

std::vector<Eigen::Vector3d> random_scan(std::mt19937_64& rng, const OccupancyMap& map,
                                         Eigen::Vector3d& sensor) {
  const Eigen::Vector3d lo = map.origin() - Eigen::Vector3d::Constant(0.5);
  const Eigen::Vector3d extent =
      map.size().cast<double>() * map.resolution() + Eigen::Vector3d::Constant(1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto random_point = [&] {
    return Eigen::Vector3d(lo +
                           extent.cwiseProduct(Eigen::Vector3d(unit(rng), unit(rng), unit(rng))));
  };
  sensor = random_point();
  // A few small "objects" (clusters of points) and scattered returns.
  std::vector<Eigen::Vector3d> points;
  for (int c = 0; c < 3; ++c) {
    const Eigen::Vector3d centre = random_point();
    for (int i = 0; i < 25; ++i)
      points.push_back(centre +
                       0.25 * Eigen::Vector3d(unit(rng) - 0.5, unit(rng) - 0.5, unit(rng) - 0.5));
  }
  for (int i = 0; i < 20; ++i) points.push_back(random_point());
  points.push_back(Eigen::Vector3d(std::nan(""), 0.0, 0.0));
  return points;
}

}  // namespace

TEST_CASE("EsdfMap: incremental updates equal a brute-force truncated EDT after every step",
          "[map][esdf]") {
  const UnknownPolicy policy =
      GENERATE(UnknownPolicy::free, UnknownPolicy::occluded_as_occupied, UnknownPolicy::occupied);
  OccupancyMap map(window_params());
  EsdfMap::Params ep;
  ep.max_distance = 0.45;
  ep.unknown = policy;
  EsdfMap esdf(map, ep);
  REQUIRE(esdf.status() == understory::Status::success);
  esdf.update();
  require_exact(map, esdf, -1);
  std::mt19937_64 rng(1700 + static_cast<int>(policy));
  std::uniform_int_distribution<int> op(0, 99), shift(-6, 6);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int incremental = 0;
  for (int step = 0; step < 50; ++step) {
    const int o = op(rng);
    if (o < 60) {
      Eigen::Vector3d sensor;
      const std::vector<Eigen::Vector3d> points = random_scan(rng, map, sensor);
      map.insert_point_cloud(points, sensor);
    } else if (o < 72) {
      const Eigen::Vector3d c =
          map.origin() +
          map.size().cast<double>().cwiseProduct(Eigen::Vector3d(unit(rng), unit(rng), unit(rng))) *
              map.resolution();
      map.set_free_sphere(c, 0.3 * unit(rng));
    } else if (o < 75) {
      map.clear();
    } else {
      const int recenters = o < 95 ? 1 : 2;  // two without an update in between
      for (int k = 0; k < recenters; ++k) {
        const Eigen::Vector3i s(shift(rng), shift(rng), shift(rng) / 2);
        REQUIRE(map.recenter(map.origin() + s.cast<double>() * map.resolution()) ==
                understory::Status::success);
      }
    }
    esdf.update();
    if (!esdf.last_update().full && esdf.last_update().seeds > 0) ++incremental;
    require_exact(map, esdf, step);
  }
  CHECK(incremental >= 10);
}

TEST_CASE("EsdfMap: a small change recomputes only its neighbourhood", "[map][esdf]") {
  OccupancyMap::Params p = window_params();
  p.size = Eigen::Vector3i(100, 100, 20);
  OccupancyMap map(p);
  EsdfMap::Params ep;
  ep.max_distance = 0.5;
  EsdfMap esdf(map, ep);
  esdf.update();
  CHECK(esdf.last_update().full);
  const Eigen::Vector3d c = map.origin() + Eigen::Vector3d(5.05, 5.05, 1.05);
  const std::vector<Eigen::Vector3d> one = {c};
  map.insert_point_cloud(one, c - Eigen::Vector3d(0.5, 0.0, 0.0));
  esdf.update();
  CHECK_FALSE(esdf.last_update().full);
  // The hit and the voxels occluded within 0.3 m behind it changed (under the default
  // policy the free voxels were already free space): the z pass reruns at most the columns
  // within reach (5 voxels) of them, out of 100 x 100.
  CHECK(esdf.last_update().seeds >= 4);  // the hit and the voxels it occludes
  CHECK(esdf.last_update().columns > 0);
  CHECK(esdf.last_update().columns <= 26 * 11);
  // Only the parts of the lines within reach are rerun: of each x row at most the seeds'
  // span (the hit and the 3 voxels it occludes, along x) plus 2 x 2 (reach - 1) voxels of
  // input, not whole rows of 100; of the z columns at most their 20 voxels.
  const auto& u = esdf.last_update();
  CHECK(u.rows > 0);
  CHECK(u.x_voxels <= u.rows * (4 + 4 * 4));
  CHECK(u.y_voxels > 0);
  CHECK(u.y_voxels < 100 * u.columns);
  CHECK(u.z_voxels > 0);
  CHECK(u.z_voxels <= u.columns * 20);
  CHECK(esdf.voxel_distance(Eigen::Vector3i(50, 50, 10)) == Approx(-0.1f));
  CHECK(esdf.voxel_distance(Eigen::Vector3i(50, 53, 10)) ==
        Approx(0.1f * std::sqrt(5.0f)));  // to (51, 51, 10)
}

TEST_CASE("EsdfMap: updates stay exact for scattered single-voxel changes in long lines",
          "[map][esdf]") {
  // Lines longer than the tiles (32 lines) and than 4 reaches, changes far apart in one line
  // (one range per line covers both), and in neighbouring lines of different ranges.
  OccupancyMap::Params p = window_params();
  p.size = Eigen::Vector3i(70, 4, 18);  // cheap under the sanitizers: 5,000 voxels
  OccupancyMap map(p);
  EsdfMap::Params ep;
  ep.max_distance = 0.35;
  EsdfMap esdf(map, ep);
  esdf.update();
  std::mt19937_64 rng(4242);
  std::uniform_int_distribution<int> x(0, 69), y(0, 3), z(0, 17), state(0, 3), count(1, 12);
  for (int step = 0; step < 6; ++step) {
    for (int k = count(rng); k > 0; --k)
      map.set_state(Eigen::Vector3i(x(rng), y(rng), z(rng)), static_cast<VoxelState>(state(rng)));
    if (step % 2 == 1) {  // two voxels far apart in one x row: one range spans both
      const int yy = y(rng), zz = z(rng);
      map.set_state(Eigen::Vector3i(2, yy, zz), VoxelState::occupied);
      map.set_state(Eigen::Vector3i(67, yy, zz), VoxelState::occupied);
    }
    esdf.update();
    REQUIRE_FALSE(esdf.last_update().full);
    require_exact(map, esdf, step);
  }
}

TEST_CASE("EsdfMap: a truncation beyond 255 voxels (32-bit pass results) stays exact",
          "[map][esdf]") {
  // reach^2 above 65535 keeps the pass results in 32 bits (memory_bytes() says which); a
  // window small enough for an all-pairs brute force.
  OccupancyMap::Params p = window_params();
  p.size = Eigen::Vector3i(24, 7, 5);
  OccupancyMap map(p);
  EsdfMap::Params wide_params, narrow_params;
  wide_params.max_distance = 30.0;  // 300 voxels
  narrow_params.max_distance = 0.45;
  EsdfMap wide(map, wide_params), narrow(map, narrow_params);
  REQUIRE(wide.status() == understory::Status::success);
  const std::size_t n = 24 * 7 * 5;
  CHECK(wide.memory_bytes() == EsdfMap::bytes_for(p.size));
  CHECK(narrow.memory_bytes() == EsdfMap::bytes_for(p.size) - 4.0 * n);
  auto brute_force = [&](const Eigen::Vector3i& v) {
    const bool obstacle = wide.is_obstacle(map.state(v));
    double d2 = std::numeric_limits<double>::infinity();
    for (int z = 0; z < p.size.z(); ++z)
      for (int y = 0; y < p.size.y(); ++y)
        for (int x = 0; x < p.size.x(); ++x) {
          const Eigen::Vector3i w(x, y, z);
          if (wide.is_obstacle(map.state(w)) != obstacle)
            d2 = std::min(d2, static_cast<double>((w - v).squaredNorm()));
        }
    const double d = std::min(30.0, map.resolution() * std::sqrt(d2));
    return static_cast<float>(obstacle ? -d : d);
  };
  std::mt19937_64 rng(300);
  std::uniform_int_distribution<int> x(0, 23), y(0, 6), z(0, 4), state(0, 3), count(1, 6),
      shift(-3, 3);
  for (int step = 0; step < 12; ++step) {
    for (int k = count(rng); k > 0; --k)
      map.set_state(Eigen::Vector3i(x(rng), y(rng), z(rng)), static_cast<VoxelState>(state(rng)));
    if (step % 5 == 4)
      REQUIRE(map.recenter(map.origin() + Eigen::Vector3d(shift(rng), shift(rng), 0) *
                                              map.resolution()) == understory::Status::success);
    wide.update();
    int mismatches = 0;
    for (int k = 0; k < static_cast<int>(n); ++k) {
      const Eigen::Vector3i v(k % 24, (k / 24) % 7, k / (24 * 7));
      if (wide.voxel_distance(v) != brute_force(v)) ++mismatches;
    }
    INFO("step " << step);
    REQUIRE(mismatches == 0);
  }
}

TEST_CASE("EsdfMap: the gradient and Hessian are those of the trilinear interpolant",
          "[map][esdf]") {
  OccupancyMap map(window_params());
  EsdfMap::Params ep;
  ep.max_distance = 0.6;
  EsdfMap esdf(map, ep);
  std::mt19937_64 rng(5);
  for (int i = 0; i < 4; ++i) {
    Eigen::Vector3d sensor;
    map.insert_point_cloud(random_scan(rng, map, sensor), sensor);
  }
  esdf.update();
  std::uniform_real_distribution<double> unit(0.05, 0.95);
  const double h = 1e-6;
  int checked = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Eigen::Vector3d u(unit(rng), unit(rng), unit(rng));
    const Eigen::Vector3d p =
        map.origin() + map.size().cast<double>().cwiseProduct(u) * map.resolution();
    // Skip points within h of a cell face of the centre lattice (the interpolant's kinks).
    const Eigen::Vector3d c =
        (p - map.origin()) / map.resolution() - Eigen::Vector3d::Constant(0.5);
    const Eigen::Vector3d frac = c - c.array().floor().matrix();
    if ((frac.array() < 1e-4).any() || (frac.array() > 1 - 1e-4).any()) continue;
    Eigen::Vector3d g;
    Eigen::Matrix3d H;
    const double d = esdf(p, &g, &H);
    CHECK(esdf(p, nullptr) == d);
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d e = Eigen::Vector3d::Zero();
      e[k] = h;
      Eigen::Vector3d gp, gm;
      const double fd = (esdf(p + e, &gp) - esdf(p - e, &gm)) / (2 * h);
      CHECK(g[k] == Approx(fd).margin(1e-6));
      const Eigen::Vector3d hcol = (gp - gm) / (2 * h);
      for (int j = 0; j < 3; ++j) CHECK(H(j, k) == Approx(hcol[j]).margin(1e-5));
    }
    ++checked;
  }
  CHECK(checked > 200);
  Eigen::Vector3d g;
  CHECK(std::isnan(esdf(Eigen::Vector3d(std::nan(""), 0, 0), &g)));
  CHECK(esdf(map.origin() - Eigen::Vector3d::Ones(), &g) == Approx(0.6));
  CHECK(g.isZero());
}

TEST_CASE("EsdfMap: refuses a bad map or truncation with a status", "[map][esdf]") {
  OccupancyMap map(window_params());
  EsdfMap::Params ep;
  ep.max_distance = -1.0;
  CHECK(EsdfMap(map, ep).status() == understory::Status::invalid_parameters);
  ep.max_distance = std::nan("");
  CHECK(EsdfMap(map, ep).status() == understory::Status::non_finite_input);
  ep = EsdfMap::Params{};
  ep.max_bytes = 100;
  const EsdfMap small(map, ep);
  CHECK(small.status() == understory::Status::invalid_parameters);
  CHECK(small.message().find("max_bytes") != std::string::npos);
  OccupancyMap::Params bad = window_params();
  bad.resolution = 0.0;
  OccupancyMap bad_map(bad);
  CHECK(EsdfMap(bad_map, EsdfMap::Params{}).status() == understory::Status::invalid_parameters);
}

TEST_CASE("EsdfMap: conservative queries never read more than the distance to the surface",
          "[map][esdf]") {
  // Three vertical trunks through a 4 x 4 x 1.5 m window; every voxel a surface point falls
  // in is occupied (perfect hits), so the true surface lies inside the occupied voxels.
  OccupancyMap::Params p;
  p.origin = Eigen::Vector3d(-2.03, -1.97, 0.0);
  p.resolution = 0.1;
  p.size = Eigen::Vector3i(40, 40, 15);
  OccupancyMap map(p);
  struct Trunk {
    Eigen::Vector2d centre;
    double radius;
  };
  const Trunk trunks[] = {{{-0.9, -0.6}, 0.17}, {{0.4, 0.5}, 0.23}, {{1.1, -1.0}, 0.11}};
  for (const Trunk& t : trunks)
    for (double a = 0.0; a < 2.0 * M_PI; a += 0.002)
      for (double z = 0.0; z < 1.5; z += 0.02) {
        Eigen::Vector3i v;
        const Eigen::Vector3d s(t.centre.x() + t.radius * std::cos(a),
                                t.centre.y() + t.radius * std::sin(a), z);
        if (map.voxel_of(s, v)) map.set_state(v, VoxelState::occupied);
      }
  auto surface_distance = [&](const Eigen::Vector3d& q) {
    double d = std::numeric_limits<double>::infinity();
    for (const Trunk& t : trunks) d = std::min(d, (q.head<2>() - t.centre).norm() - t.radius);
    return d;
  };
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(0.05, 0.95);
  for (const bool conservative : {false, true}) {
    EsdfMap::Params ep;
    ep.unknown = UnknownPolicy::free;  // the trunks are hollow shells here
    ep.conservative = conservative;
    EsdfMap esdf(map, ep);
    esdf.update();
    CHECK(esdf.margin() == (conservative ? Approx(0.05 * std::sqrt(3.0)) : Approx(0.0)));
    // At voxel centres outside the trunks and within the truncation.
    double worst_centre = -1.0, worst_between = -1.0;
    for (int z = 0; z < 15; ++z)
      for (int y = 0; y < 40; ++y)
        for (int x = 0; x < 40; ++x) {
          const Eigen::Vector3d c = map.voxel_center(Eigen::Vector3i(x, y, z));
          const double truth = surface_distance(c);
          if (truth > 0.0 && truth < 1.2)
            worst_centre = std::max(worst_centre, esdf(c, nullptr) - truth);
        }
    // Between centres (away from the window faces, where the interpolant is held constant).
    for (int i = 0; i < 20000; ++i) {
      const Eigen::Vector3d q =
          map.origin() + Eigen::Vector3d(4.0 * unit(rng), 4.0 * unit(rng), 1.5 * unit(rng));
      const double truth = surface_distance(q);
      if (truth > 0.0 && truth < 1.2)
        worst_between = std::max(worst_between, esdf(q, nullptr) - truth);
    }
    INFO("conservative " << conservative << ": worst excess over the surface distance at centres "
                         << worst_centre << " m, between centres " << worst_between << " m");
    // Measured: 0.0499 / 0.0500 m without the margin, -0.0367 / -0.0366 m with it.
    if (!conservative) {
      CHECK(worst_centre > 0.04);  // the centre EDT reads more than the surface distance
      CHECK(worst_between > 0.04);
    } else {
      CHECK(worst_centre <= 1e-6);  // float storage
      CHECK(worst_between <= 1e-6);
    }
  }
}

TEST_CASE("EsdfMap: outside the window unknown-as-free space reads the Lipschitz extension",
          "[map][esdf]") {
  // A hit in the window's top layer: right above it the map must read about the height above
  // the face (not max_distance), so a planner's Lipschitz certificate from outside the window
  // cannot reach into the obstacle (field/lipschitz_extension.hpp).
  OccupancyMap map(window_params());
  EsdfMap esdf(map, EsdfMap::Params{});
  const double top = map.origin().z() + map.size().z() * map.resolution();
  const Eigen::Vector3d hit = map.origin() + Eigen::Vector3d(1.55, 1.55, 1.35);  // top layer
  const std::vector<Eigen::Vector3d> one = {hit};
  map.insert_point_cloud(one, hit - Eigen::Vector3d(0.5, 0.0, 0.0));
  esdf.update();
  REQUIRE(esdf(hit, nullptr) < 0.0);
  for (double h : {1e-6, 0.05, 0.3}) {
    INFO("height above the top face " << h);
    CHECK(esdf(Eigen::Vector3d(hit.x(), hit.y(), top + h), nullptr) <= h + 1e-12);
  }
  CHECK(esdf(Eigen::Vector3d(hit.x(), hit.y(), top + 5.0), nullptr) == esdf.params().max_distance);
  // Gradient against central differences on the distance-to-face branch.
  const Eigen::Vector3d x(hit.x() + 0.01, hit.y() - 0.02, top + 0.2);
  Eigen::Vector3d g;
  esdf(x, &g);
  for (int a = 0; a < 3; ++a) {
    const Eigen::Vector3d e = 1e-6 * Eigen::Vector3d::Unit(a);
    CHECK(g[a] == Approx((esdf(x + e, nullptr) - esdf(x - e, nullptr)) / 2e-6).margin(1e-6));
  }
  // UnknownPolicy::occupied keeps -max_distance outside.
  EsdfMap::Params occupied;
  occupied.unknown = UnknownPolicy::occupied;
  EsdfMap solid(map, occupied);
  solid.update();
  CHECK(solid(Eigen::Vector3d(hit.x(), hit.y(), top + 0.05), nullptr) == -occupied.max_distance);
}
