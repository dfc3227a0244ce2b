#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "understory/field/moving_obstacles.hpp"

namespace {

using understory::box_signed_distance;
using understory::ConstantVelocityFilter;
using understory::DynamicField;
using understory::MovingObstacle;
using understory::Status;
using V = Eigen::Vector3d;
using M = Eigen::Matrix3d;

// Static world for the composition tests: the ground plane z = 0 (d = z, H = 0).
struct Ground {
  double operator()(const V& p, V* g) const {
    if (g) *g = V::UnitZ();
    return p.z();
  }
};

// Brute force: distance to a dense sampling of the box surface (grid step h/n on every face),
// negative when q is inside. Independent of the closed form; off by at most half a grid cell
// diagonal.
double brute_force_box(const V& q, const V& h, int n) {
  double best = std::numeric_limits<double>::infinity();
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, w = (axis + 2) % 3;
    for (int side = -1; side <= 1; side += 2) {
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j <= n; ++j) {
          V s;
          s[axis] = side * h[axis];
          s[u] = -h[u] + 2.0 * h[u] * i / n;
          s[w] = -h[w] + 2.0 * h[w] * j / n;
          best = std::min(best, (q - s).norm());
        }
      }
    }
  }
  const bool inside = (q.cwiseAbs().array() <= h.array()).all();
  return inside ? -best : best;
}

// Smallest |a_k| with a = |q| - h: how far q is from a face/edge/corner region boundary,
// where the box Hessian jumps; and the gap between the two largest a_k (the medial planes
// inside, where the gradient jumps).
double region_margin(const V& q, const V& h) {
  const V a = q.cwiseAbs() - h;
  double m = a.cwiseAbs().minCoeff();
  return std::min(m, q.cwiseAbs().minCoeff());
}
double medial_margin(const V& q, const V& h) {
  V a = q.cwiseAbs() - h;
  std::sort(a.data(), a.data() + 3);
  return a[2] - a[1];
}

}  // namespace

TEST_CASE("box signed distance matches a brute-force surface sampling", "[field][moving]") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> coord(-1.5, 1.5);
  std::uniform_real_distribution<double> extent(0.05, 0.6);
  const int n = 60;
  for (int trial = 0; trial < 300; ++trial) {
    const V h(extent(rng), extent(rng), extent(rng));
    const V q(coord(rng), coord(rng), coord(rng));
    const double exact = box_signed_distance<double>(q, h, nullptr);
    // Half a grid cell diagonal on the largest face.
    const double tol = 0.5 * std::sqrt(2.0) * 2.0 * h.maxCoeff() / n + 1e-12;
    const double brute = brute_force_box(q, h, n);
    // Sampling can only overestimate the distance to the surface.
    REQUIRE((exact < 0) == (brute < 0));
    REQUIRE(std::abs(exact) <= std::abs(brute) + 1e-12);
    REQUIRE(std::abs(exact) >= std::abs(brute) - tol);
  }
}

TEST_CASE("box gradient and Hessian match central differences", "[field][moving]") {
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> coord(-1.2, 1.2);
  std::uniform_real_distribution<double> extent(0.05, 0.6);
  const double step = 1e-6;
  int checked_gradient = 0, checked_hessian = 0, edges_or_corners = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const V h(extent(rng), extent(rng), extent(rng));
    const V q(coord(rng), coord(rng), coord(rng));
    V g;
    M hess;
    box_signed_distance<double>(q, h, &g, &hess);
    const bool inside = (q.cwiseAbs().array() <= h.array()).all();
    if (inside && medial_margin(q, h) < 1e-3) continue;
    if (region_margin(q, h) < 1e-3) continue;
    V g_fd;
    M h_fd;
    for (int k = 0; k < 3; ++k) {
      const V e = V::Unit(k) * step;
      V gp, gm;
      g_fd[k] = (box_signed_distance<double>(q + e, h, &gp) -
                 box_signed_distance<double>(q - e, h, &gm)) /
                (2 * step);
      h_fd.col(k) = (gp - gm) / (2 * step);
    }
    REQUIRE((g - g_fd).norm() < 1e-6);
    REQUIRE(std::abs(g.norm() - 1.0) < 1e-12);
    ++checked_gradient;
    REQUIRE((hess - h_fd).norm() < 1e-5 * (1.0 + hess.norm()));
    REQUIRE((hess - hess.transpose()).norm() < 1e-15);
    ++checked_hessian;
    const int active = ((q.cwiseAbs() - h).array() > 0).count();
    if (active >= 2) ++edges_or_corners;
  }
  CHECK(checked_gradient > 1000);
  CHECK(checked_hessian > 1000);
  CHECK(edges_or_corners > 200);  // the curved regions were exercised, not only faces
}

TEST_CASE("box Hessian: zero on faces and inside, curvature 1/d across an edge",
          "[field][moving]") {
  const V h(0.25, 0.25, 0.25);
  V g;
  M hess;
  // Face region: d = 0.75 along +x, flat.
  CHECK(box_signed_distance<double>(V(1.0, 0.1, -0.1), h, &g, &hess) == Approx(0.75));
  CHECK(hess.isZero(0.0));
  CHECK(g.isApprox(V::UnitX()));
  // Inside: d = -(0.25 - 0.1) toward +x, flat.
  CHECK(box_signed_distance<double>(V(0.1, 0.0, 0.05), h, &g, &hess) == Approx(-0.15));
  CHECK(hess.isZero(0.0));
  CHECK(g.isApprox(V::UnitX()));
  // Edge region along z: d = |(0.75, 0.75)| , H = (I_xy - n n^T) / d, zero in z.
  const double d = box_signed_distance<double>(V(1.0, -1.0, 0.0), h, &g, &hess);
  CHECK(d == Approx(0.75 * std::sqrt(2.0)));
  const V nrm(1.0 / std::sqrt(2.0), -1.0 / std::sqrt(2.0), 0.0);
  CHECK(g.isApprox(nrm));
  M expected = M::Zero();
  expected.topLeftCorner<2, 2>() = Eigen::Matrix2d::Identity();
  expected -= nrm * nrm.transpose();
  expected /= d;
  CHECK((hess - expected).norm() < 1e-14);
  // NaN propagates.
  CHECK(std::isnan(box_signed_distance<double>(V(NAN, 0.0, 0.0), h, &g, &hess)));
}

TEST_CASE("MovingObstacle predicts on the constant-velocity model", "[field][moving]") {
  MovingObstacle<double> o;
  o.position = V(1, 2, 3);
  o.velocity = V(0.5, -1, 0);
  o.time = 10.0;
  CHECK(o.position_at(12.0).isApprox(V(2, 0, 3)));
  CHECK(o.position_at(9.0).isApprox(V(0.5, 3, 3)));
}

TEST_CASE("DynamicField: min of static and inflated moving boxes, with the argmin's derivatives",
          "[field][moving]") {
  Ground ground;
  MovingObstacle<double> o;
  o.position = V(0, 0, 2);
  o.velocity = V(1, 0, 0);
  o.half_extents = V(0.25, 0.25, 0.25);
  o.time = 1.0;
  DynamicField<Ground>::Params params;
  params.inflation = 0.1;
  params.uncertainty_growth = 0.2;
  const DynamicField<Ground> field(ground, {o}, params);
  REQUIRE(field.validate() == Status::success);
  CHECK(field.reference_time() == 1.0);
  STATIC_REQUIRE(understory::is_time_aware_field_v<DynamicField<Ground>>);
  STATIC_REQUIRE(understory::has_time_hessian_v<DynamicField<Ground>>);
  STATIC_REQUIRE(understory::is_distance_field_v<DynamicField<Ground>>);

  V g;
  M hess;
  // At t = 3 the box is centred at x = 2 with half extent 0.25 + 0.1 + 0.2 * 2 = 0.75.
  const V p(2.0, 1.5, 2.0);
  CHECK(field(p, 3.0, &g, &hess) == Approx(1.5 - 0.75));
  CHECK(g.isApprox(V::UnitY()));
  CHECK(hess.isZero(0.0));
  // The static view is the field at the newest obstacle time (t = 1: centre x = 0, h = 0.35).
  CHECK(field(V(0.0, 1.0, 2.0), &g) == Approx(1.0 - 0.35));
  CHECK(field(V(0.0, 1.0, 2.0), 1.0, nullptr) == field(V(0.0, 1.0, 2.0), nullptr));
  // Near the ground the plane wins, with its gradient.
  CHECK(field(V(5.0, 0.0, 0.3), 1.0, &g, &hess) == Approx(0.3));
  CHECK(g.isApprox(V::UnitZ()));
  CHECK(hess.isZero(0.0));
  // Inflation grows symmetrically in |t - time|.
  CHECK(field.moving_distance(V(-1.0, 1.5, 2.0), -1.0) ==
        Approx(field.moving_distance(V(3.0, 1.5, 2.0), 3.0)));

  // Gradient and Hessian of the composed field vs central differences at random (p, t).
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> xy(-3.0, 3.0), z(0.2, 4.0), time(0.0, 3.0);
  int checked = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const V q(xy(rng), xy(rng), z(rng));
    const double t = time(rng);
    const double d = field(q, t, &g, &hess);
    // Skip kinks: static/box ties and box region boundaries.
    const double d_box = field.moving_distance(q, t);
    if (std::abs(d_box - q.z()) < 1e-3) continue;
    const double half = 0.25 + 0.1 + 0.2 * std::abs(t - 1.0);
    const V local = q - o.position_at(t);
    if (d_box < q.z() && (region_margin(local, V::Constant(half)) < 1e-3 ||
                          (d_box < 0 && medial_margin(local, V::Constant(half)) < 1e-3)))
      continue;
    const double step = 1e-6;
    V g_fd;
    M h_fd;
    for (int k = 0; k < 3; ++k) {
      const V e = V::Unit(k) * step;
      V gp, gm;
      g_fd[k] = (field(V(q + e), t, &gp) - field(V(q - e), t, &gm)) / (2 * step);
      h_fd.col(k) = (gp - gm) / (2 * step);
    }
    REQUIRE(std::isfinite(d));
    REQUIRE((g - g_fd).norm() < 1e-6);
    REQUIRE((hess - h_fd).norm() < 1e-5 * (1.0 + hess.norm()));
    ++checked;
  }
  CHECK(checked > 300);
}

TEST_CASE("DynamicField::lower_bound is below d(p, t) on random windows", "[field][moving]") {
  Ground ground;
  std::mt19937 rng(14);
  std::uniform_real_distribution<double> u(-1.0, 1.0), pos(-4.0, 4.0), ext(0.05, 0.5),
      when(-2.0, 6.0), len(0.0, 3.0);
  DynamicField<Ground>::Params params;
  params.inflation = 0.05;
  params.uncertainty_growth = 0.15;
  std::vector<MovingObstacle<double>> obstacles;
  for (int k = 0; k < 3; ++k) {
    MovingObstacle<double> o;
    o.position = V(pos(rng), pos(rng), 2.0 + u(rng));
    o.velocity = 2.0 * V(u(rng), u(rng), 0.3 * u(rng));  // diagonal motion: the hull is loose
    o.half_extents = V(ext(rng), ext(rng), ext(rng));
    o.time = 0.5 * k;
    obstacles.push_back(o);
  }
  const DynamicField<Ground> field(ground, obstacles, params);
  for (int trial = 0; trial < 2000; ++trial) {
    const V p(pos(rng), pos(rng), 2.0 + 2.0 * u(rng));
    const double t0 = when(rng), t1 = t0 + len(rng);
    const double lb = trial % 2 ? field.lower_bound(p, t0, t1) : field.lower_bound(p, t1, t0);
    double d_min = std::numeric_limits<double>::infinity();
    for (int s = 0; s <= 400; ++s)
      d_min = std::min(d_min, field(p, t0 + (t1 - t0) * s / 400.0, nullptr));
    REQUIRE(lb <= d_min + 1e-12);
  }

  // Motion along one axis: the hull is the swept volume, so the bound is tight.
  MovingObstacle<double> o;
  o.position = V(0, 0, 2);
  o.velocity = V(1.0, 0, 0);
  o.half_extents = V(0.25, 0.25, 0.25);
  DynamicField<Ground>::Params rigid;
  rigid.inflation = 0.0;
  rigid.uncertainty_growth = 0.0;
  const DynamicField<Ground> axis_field(ground, {o}, rigid);
  for (int trial = 0; trial < 200; ++trial) {
    const V p(pos(rng), pos(rng), 2.0 + u(rng));
    const double t0 = when(rng), t1 = t0 + len(rng);
    double d_min = std::numeric_limits<double>::infinity();
    for (int s = 0; s <= 2000; ++s)
      d_min = std::min(d_min, axis_field(p, t0 + (t1 - t0) * s / 2000.0, nullptr));
    const double lb = axis_field.lower_bound(p, t0, t1);
    REQUIRE(lb <= d_min + 1e-12);
    REQUIRE(lb >= d_min - (t1 - t0) / 2000.0 - 1e-12);  // one time sample of box travel
  }
}

TEST_CASE("DynamicField::validate names bad obstacles; NaN propagates", "[field][moving]") {
  Ground ground;
  MovingObstacle<double> o;
  o.half_extents = V(0.25, 0.25, 0.25);
  o.position = V(0, 0, 2);
  MovingObstacle<double> bad = o;
  bad.velocity.x() = NAN;
  const DynamicField<Ground> nan_field(ground, {o, bad});
  CHECK(nan_field.validate() == Status::non_finite_input);
  CHECK(std::isnan(nan_field(V(0, 3, 2), 0.5, nullptr)));
  CHECK(std::isnan(nan_field.lower_bound(V(0, 3, 2), 0.0, 1.0)));
  MovingObstacle<double> negative = o;
  negative.half_extents.y() = -0.1;
  CHECK(DynamicField<Ground>(ground, {negative}).validate() == Status::invalid_parameters);
  DynamicField<Ground>::Params p;
  p.uncertainty_growth = -1.0;
  CHECK(DynamicField<Ground>(ground, {o}, p).validate() == Status::invalid_parameters);
  // No obstacles: the static field itself.
  const DynamicField<Ground> empty(ground, {});
  V g;
  CHECK(empty(V(1, 2, 0.7), 5.0, &g) == 0.7);
  CHECK(g == V::UnitZ());
  CHECK(empty.lower_bound(V(1, 2, 0.7), 0.0, 9.0) == 0.7);
}

TEST_CASE("ConstantVelocityFilter recovers a noise-free constant-velocity track",
          "[field][moving][filter]") {
  const V p0(4.0, -2.0, 1.5), v(-1.0, 0.5, 0.0);
  ConstantVelocityFilter<double> filter;
  CHECK_FALSE(filter.initialized());
  const double rate_hz = 30.0;
  for (int k = 0; k < 30; ++k) {  // K = 30 updates, 1 s
    const double t = 2.0 + k / rate_hz;
    filter.update(p0 + v * (t - 2.0), t);
  }
  REQUIRE(filter.initialized());
  CHECK(filter.time() == Approx(2.0 + 29 / rate_hz));
  // Without noise the only error is the decaying transient of the zero initial velocity.
  CHECK((filter.velocity() - v).norm() < 0.02);
  CHECK((filter.position() - (p0 + v * (filter.time() - 2.0))).norm() < 2e-3);
  for (int k = 30; k < 90; ++k) {
    const double t = 2.0 + k / rate_hz;
    filter.update(p0 + v * (t - 2.0), t);
  }
  CHECK((filter.velocity() - v).norm() < 1e-4);
  const MovingObstacle<double> o = filter.obstacle(V::Constant(0.25));
  CHECK((o.position_at(o.time + 2.0) - (p0 + v * (o.time + 2.0 - 2.0))).norm() < 1e-3);
}

TEST_CASE("ConstantVelocityFilter with measurement noise: velocity within 3 of its sigmas",
          "[field][moving][filter]") {
  // sigma_z = 0.05 m at 30 Hz, K = 60 updates (2 s). Stated tolerance: every axis of the
  // velocity error within 3 sigma of the filter's own velocity_std in >= 97% of 200 tracks,
  // that sigma below 0.15 m/s, and the RMS error below 0.1 m/s.
  std::mt19937 rng(15);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  int within = 0;
  double sum_sq = 0.0;
  const int tracks = 200;
  double sigma = 0.0;
  for (int track = 0; track < tracks; ++track) {
    const V p0(u(rng), u(rng), 2.0), v(u(rng), u(rng), 0.0);
    ConstantVelocityFilter<double> filter;
    for (int k = 0; k < 60; ++k) {
      const double t = k / 30.0;
      filter.update(p0 + v * t + V(noise(rng), noise(rng), noise(rng)), t);
    }
    const V err = filter.velocity() - v;
    sigma = filter.velocity_std().x();
    if ((err.cwiseAbs().array() <= 3.0 * filter.velocity_std().array()).all()) ++within;
    sum_sq += err.squaredNorm() / 3.0;
  }
  INFO("velocity sigma " << sigma << " m/s, RMS error " << std::sqrt(sum_sq / tracks));
  CHECK(sigma < 0.15);
  CHECK(within >= 0.97 * tracks);
  CHECK(std::sqrt(sum_sq / tracks) < 0.1);
  CHECK(std::sqrt(sum_sq / tracks) > 0.1 * sigma);  // the noise really reached the estimate
}

TEST_CASE("ConstantVelocityFilter rejects NaN and out-of-order measurements",
          "[field][moving][filter]") {
  ConstantVelocityFilter<double> filter;
  filter.update(V(NAN, 0, 0), 0.0);
  CHECK_FALSE(filter.initialized());
  filter.update(V(0, 0, 0), 1.0);
  filter.update(V(1, 0, 0), 2.0);
  const V v = filter.velocity();
  filter.update(V(5, 5, 5), 1.5);  // older than the last: ignored
  filter.update(V(1, 0, 0), INFINITY);
  CHECK(filter.rejected_updates() == 3);
  CHECK(filter.velocity() == v);
  CHECK(filter.time() == 2.0);
  filter.update(V(1, 0, 0), 2.0);  // same time: fused without prediction
  CHECK(filter.time() == 2.0);
  CHECK(filter.position_std().x() > 0.0);
}

TEST_CASE("moving obstacles compile for float", "[field][moving]") {
  struct GroundF {
    float operator()(const Eigen::Vector3f& p, Eigen::Vector3f* g) const {
      if (g) *g = Eigen::Vector3f::UnitZ();
      return p.z();
    }
  };
  GroundF ground;
  MovingObstacle<float> o;
  o.position = Eigen::Vector3f(0, 0, 2);
  o.half_extents = Eigen::Vector3f::Constant(0.25f);
  const DynamicField<GroundF, float> field(ground, {o});
  Eigen::Vector3f g;
  Eigen::Matrix3f h;
  CHECK(field(Eigen::Vector3f(0, 1, 2), 0.0f, &g, &h) == Approx(1.0f - 0.35f));
  CHECK(field.lower_bound(Eigen::Vector3f(0, 1, 2), 0.0f, 1.0f) <= 0.65f + 1e-5f);
  ConstantVelocityFilter<float> filter;
  filter.update(Eigen::Vector3f(0, 0, 0), 0.0f);
  filter.update(Eigen::Vector3f(0.1f, 0, 0), 0.1f);
  CHECK(filter.velocity().x() > 0.0f);
}
