#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "understory/field/distance_field.hpp"
#include "understory/field/moving_obstacles.hpp"

namespace {

using V = Eigen::Vector3d;
using M = Eigen::Matrix3d;

struct StaticSphere {  // |p| - 1
  double operator()(const V& p, V* g) const {
    if (g) *g = p.normalized();
    return p.norm() - 1.0;
  }
};

// A unit sphere moving along +x at 1 m/s: d = |p - t e_x| - 1, without a Hessian overload.
struct MovingSphere {
  double operator()(const V& p, double t, V* g) const {
    const V q = p - t * V::UnitX();
    if (g) *g = q.normalized();
    return q.norm() - 1.0;
  }
  // The sphere sweeps the capsule of the segment between its centres at t0 and t1.
  double lower_bound(const V& p, double t0, double t1) const {
    const double x = std::min(std::max(p.x(), t0), t1);
    return (p - x * V::UnitX()).norm() - 1.0;
  }
};

// Time-aware call operator but no lower_bound: not a time-aware field.
struct NoLowerBound {
  double operator()(const V& p, double, V* g) const {
    if (g) g->setZero();
    return p.norm();
  }
};

}  // namespace

TEST_CASE("time-aware detection traits", "[field][time]") {
  using understory::DynamicField;
  STATIC_REQUIRE_FALSE(understory::is_time_aware_field_v<StaticSphere>);
  STATIC_REQUIRE(understory::is_any_distance_field_v<StaticSphere>);
  STATIC_REQUIRE(understory::is_time_aware_field_v<MovingSphere>);
  STATIC_REQUIRE_FALSE(understory::is_distance_field_v<MovingSphere>);
  STATIC_REQUIRE_FALSE(understory::has_time_hessian_v<MovingSphere>);
  STATIC_REQUIRE(understory::is_any_distance_field_v<MovingSphere>);
  STATIC_REQUIRE_FALSE(understory::is_time_aware_field_v<NoLowerBound>);
  STATIC_REQUIRE_FALSE(understory::is_any_distance_field_v<NoLowerBound>);
  STATIC_REQUIRE(understory::is_time_aware_field_v<DynamicField<StaticSphere>>);
  STATIC_REQUIRE(understory::has_time_hessian_v<DynamicField<StaticSphere>>);
  // float fields are detected for float only.
  STATIC_REQUIRE_FALSE(understory::is_time_aware_field_v<MovingSphere, float>);
}

TEST_CASE("static fields through the *_at functions: t ignored, same bits", "[field][time]") {
  const StaticSphere field;
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int trial = 0; trial < 100; ++trial) {
    const V p(u(rng), u(rng), u(rng));
    V g_static, g_at, g_h;
    M h_static, h_at;
    const double d = understory::field_distance<double>(field, p, &g_static);
    REQUIRE(understory::field_distance_at<double>(field, p, u(rng), &g_at) == d);
    REQUIRE(g_at == g_static);
    REQUIRE(understory::field_lower_bound<double>(field, p, u(rng), u(rng)) == d);
    understory::field_distance_hessian<double>(field, p, &g_h, &h_static);
    REQUIRE(understory::field_distance_hessian_at<double>(field, p, u(rng), &g_at, &h_at) == d);
    REQUIRE(h_at == h_static);
  }
}

TEST_CASE("time-aware fields through the *_at functions", "[field][time]") {
  const MovingSphere field;
  std::mt19937 rng(22);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int trial = 0; trial < 100; ++trial) {
    const V p(u(rng), u(rng), u(rng));
    const double t = u(rng);
    V g;
    const double d = understory::field_distance_at<double>(field, p, t, &g);
    REQUIRE(d == Approx((p - t * V::UnitX()).norm() - 1.0));
    // Fallback Hessian by central differences of the gradient at fixed t vs the exact one.
    M h;
    V g_h;
    REQUIRE(understory::field_distance_hessian_at<double>(field, p, t, &g_h, &h) == d);
    const V q = p - t * V::UnitX();
    if (q.norm() < 0.1) continue;
    const V n = q.normalized();
    const M exact = (M::Identity() - n * n.transpose()) / q.norm();
    REQUIRE((h - exact).norm() < 1e-6);
    // Reversed windows are swapped.
    const double t1 = t + 1.0;
    REQUIRE(understory::field_lower_bound<double>(field, p, t1, t) ==
            understory::field_lower_bound<double>(field, p, t, t1));
    REQUIRE(understory::field_lower_bound<double>(field, p, t, t1) <= d + 1e-12);
  }
}
