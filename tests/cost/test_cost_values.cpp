// Cost values on hand-computed configurations, fixed columns, accumulation, TotalCost's
// weighting and breakdown, NaN propagation, float instantiation and allocation-freedom.

#include "eigen_malloc_guard.hpp"  // first: see the header

#include <catch2/catch.hpp>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <vector>

#include "sphere_field.hpp"
#include "understory/bspline/uniform_bspline.hpp"
#include "understory/cost/curve_collision_cost.hpp"
#include "understory/cost/total_cost.hpp"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

// Counting global allocation for the allocation test below (whole test_cost executable).
// Every non-aligned form is replaced so that new and delete always pair on malloc/free
// (ASan checks the pairing). GCC flags free() in a replacement operator delete as
// mismatched; here it is the matching deallocation of the replacement's malloc().
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
namespace {
void* counted_malloc(std::size_t size) noexcept {
  ++g_allocations;
  return std::malloc(size == 0 ? 1 : size);
}
}  // namespace
void* operator new(std::size_t size) {
  if (void* p = counted_malloc(size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
  if (void* p = counted_malloc(size)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  return counted_malloc(size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return counted_malloc(size);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
#pragma GCC diagnostic pop

using understory::ControlPoints;
using understory::CostParams;
using Q = ControlPoints<double, 3>;
using Field = understory_test::PrimitiveField<double>;

namespace {

Field one_sphere(const Eigen::Vector3d& centre, double radius) {
  Field f;
  f.primitives.push_back({centre, radius, false});
  return f;
}

// Straight line along x at constant speed: q_j = (j * step, 0, 0).
Q line(int n, double step) {
  Q q = Q::Zero(3, n);
  for (int j = 0; j < n; ++j) q(0, j) = j * step;
  return q;
}

}  // namespace

TEST_CASE("J_s: zero on a line, known value for a kink", "[cost]") {
  CostParams<double> params;
  Q q = line(8, 0.5);
  Q g = Q::Zero(3, 8);
  CHECK(understory::JerkCost<double>().evaluate(q, params, g) == Approx(0.0).margin(1e-24));
  // Moving q5 of 8 by e along y: it enters j_2, j_3, j_4 (j_5 would need q8) with
  // coefficients 1, -3, 3: J = 19 e^2, dJ/de = 38 e.
  q(1, 5) = 0.1;
  g.setZero();
  CHECK(understory::JerkCost<double>().evaluate(q, params, g) == Approx(19 * 0.01));
  CHECK(g(1, 5) == Approx(38 * 0.1));
  // squared_jerk_integral = J_s / dt^5.
  const understory::UniformBSpline<double, 3> spline(q, 0.3);
  CHECK(understory::squared_jerk_integral(spline) == Approx(0.19 / std::pow(0.3, 5)));
}

TEST_CASE("J_d: known values above the limits, zero below", "[cost]") {
  CostParams<double> params;  // v_max = a_max = 2
  const double dt = 0.5;
  Q q = line(6, 1.5);  // V = 3 m/s everywhere (5 velocity points), A = 0
  Q g = Q::Zero(3, 6);
  CHECK(understory::FeasibilityCost<double>().evaluate(q, dt, params, g) == Approx(5 * 1.0));
  Q slow = line(6, 0.5);  // 1 m/s
  g.setZero();
  CHECK(understory::FeasibilityCost<double>().evaluate(slow, dt, params, g) == 0.0);
  CHECK(g.norm() == 0.0);
}

TEST_CASE("J_c: known value inside and near a sphere, range 3..n-2", "[cost]") {
  CostParams<double> params;  // d_thr1 = 0.5
  Q q = line(7, 1.0);
  // Sphere of radius 0.2 centred 0.3 m above q4: d(q4) = 0.1, F_c = (0.1 - 0.5)^2 = 0.16.
  const Field field = one_sphere(Eigen::Vector3d(4.0, 0.3, 0.0), 0.2);
  Q g = Q::Zero(3, 7);
  CHECK(understory::CollisionCost<double>().evaluate(field, q, params, g) == Approx(0.16));
  CHECK(g(1, 4) == Approx(2 * (0.1 - 0.5) * -1.0));  // grad d = -y at q4
  // q_{n-1} (= q6) is outside the paper's range, and q0..q2 too.
  const Field at_end = one_sphere(Eigen::Vector3d(6.0, 0.3, 0.0), 0.2);
  g.setZero();
  CHECK(understory::CollisionCost<double>().evaluate(at_end, q, params, g) == 0.0);
  const Field at_start = one_sphere(Eigen::Vector3d(2.0, 0.3, 0.0), 0.2);
  CHECK(understory::CollisionCost<double>().evaluate(at_start, q, params, g) == 0.0);
}

TEST_CASE("J_c at a curve sample sees a trunk the curve crosses between clear control points",
          "[cost]") {
  // Issue 16: control points 1.6 m apart (5.3 m/s at dt = 0.3 s) along x, a trunk of radius
  // 0.15 m midway between q5 and q6, 0.02 m off the line: every control point is 0.65 m from
  // its surface, so J_c (read at the control points) is 0, while the curve passes 0.13 m
  // inside it. A sample at the curve's time there reads F_c(d(p(t))) with p(t) the spline's
  // own position, and pushes the four control points of its segment by their basis weights.
  CostParams<double> params;  // d_thr1 = 0.5
  const double dt = 0.3;
  const Q q = line(12, 1.6);
  Field field;
  field.primitives.push_back({Eigen::Vector3d(8.8, 0.02, 0.0), 0.15, true});
  Q g = Q::Zero(3, 12);
  CHECK(understory::CollisionCost<double>().evaluate(field, q, dt, params, g) == 0.0);
  CHECK(g.norm() == 0.0);
  const understory::UniformBSpline<double, 3> spline(q, dt);
  // Knot i is q_i on this line, at x = 1.6 i and time (i - 1) dt: x = 8.8 m is at t = 4.5 dt.
  const double t = 4.5 * dt;
  const Eigen::Vector3d p = spline.position(t);
  REQUIRE(p.x() == Approx(8.8));
  understory::CurveCollisionCost<double> curve;
  REQUIRE(curve.add(t, dt, 12));
  REQUIRE(curve.add(t, dt, 12));  // the same point once
  CHECK(curve.size() == 1);
  CHECK(curve.sample(0).segment == 4);
  CHECK(curve.sample(0).u == Approx(0.5));
  const double d = field(p, nullptr);
  CHECK(d == Approx(-0.13));
  const understory::detail::FreeRange free{3, 9};  // q0..q2 and q9..q11 fixed
  const double cost = curve.evaluate(field, q, dt, params, free, g, 1.0);
  CHECK(cost == Approx((d - 0.5) * (d - 0.5)));
  double b[4];
  understory::CurveCollisionCost<double>::basis(0.5, b);
  CHECK(b[0] + b[1] + b[2] + b[3] == Approx(1.0));
  for (int j = 0; j < 4; ++j) {  // grad d = -y at p (the axis is 0.02 m towards +y)
    CHECK(g(1, 4 + j) == Approx(2.0 * (d - 0.5) * b[j] * -1.0));
    CHECK(g(0, 4 + j) == Approx(0.0).margin(1e-12));
  }
  CHECK(g.leftCols(4).norm() == 0.0);
  CHECK(g.rightCols(4).norm() == 0.0);
  // TotalCost adds it to the collision term with the collision weight.
  understory::CostBreakdown<double> with, without;
  const understory::TotalCost<double> total(params);
  total.evaluate(field, q, dt, g, &without);
  total.evaluate(field, q, dt, g, &with, nullptr, &curve);
  CHECK(without.collision == 0.0);
  CHECK(with.collision == Approx(cost));
  CHECK(with.total - without.total == Approx(params.weights.collision * cost));
  // Bad input adds nothing.
  CHECK_FALSE(curve.add(std::nan(""), dt, 12));
  CHECK_FALSE(curve.add(1.0, 0.0, 12));
  CHECK_FALSE(curve.add(1.0, dt, 3));
  CHECK(curve.size() == 1);
}

TEST_CASE("J_e: head-on approach has eta(-1) and the paper's product", "[cost]") {
  CostParams<double> params;  // d_thr0 = 1, v_thr = 0.1, alpha = 3
  const double dt = 0.5;
  Q q = line(7, 1.0);  // v = 2 m/s along +x at every knot
  // Knot i sits at p = (i, 0, 0). Sphere centre (3.6, 0, 0), r = 0.1: knot 3 has d = 0.5 and
  // grad d = -x against v (beta = -1), knot 4 has d = 0.3 and beta = +1, knot 5 d = 1.3.
  const Field field = one_sphere(Eigen::Vector3d(3.6, 0.0, 0.0), 0.1);
  Q g = Q::Zero(3, 7);
  const double value = understory::SpeedCost<double>().evaluate(field, q, dt, params, g);
  const double eta = 2.0 / (1.0 + std::exp(-3.0));
  const double knot3 = eta * 0.25 * (2.0 - 0.1) * (2.0 - 0.1);
  const double knot4 = (2.0 / (1.0 + std::exp(3.0))) * 0.49 * 1.9 * 1.9;
  CHECK(value == Approx(knot3 + knot4).epsilon(1e-9));
}

TEST_CASE("J_ea: weight F_c / d^2, floored near the surface", "[cost]") {
  CostParams<double> params;  // d_thr0 = 1, floor 0.1
  const double dt = 0.5;
  Q q = line(6, 1.0);
  q(1, 3) = 0.25;  // a at knot 3: (0 - 0.5 + 0) / 0.25 = -2 m/s^2 along y
  // Knot 3 sits at p3 = (3, 0.25 * 4/6, 0); the sphere is placed so that d(p3) = 0.5.
  const Eigen::Vector3d p3(3.0, 0.25 * 4.0 / 6.0, 0.0);
  const Field field = one_sphere(p3 + Eigen::Vector3d(0.0, 0.0, 0.7), 0.2);
  Q g = Q::Zero(3, 6);
  const double value = understory::AccelerationCost<double>().evaluate(field, q, dt, params, g);
  // Knot 3: w = 0.25 / 0.25 = 1, |a|^2 = 4 (knot 4's a = 1 m/s^2 at some d; compute exactly).
  const Eigen::Vector3d p4 = (q.col(3) + 4.0 * q.col(4) + q.col(5)) / 6.0;
  const double d4 = (p4 - (p3 + Eigen::Vector3d(0, 0, 0.7))).norm() - 0.2;
  const double a4 = (q.col(3) - 2.0 * q.col(4) + q.col(5)).squaredNorm() / std::pow(dt, 4);
  const double w4 = d4 < 1.0 ? (d4 - 1.0) * (d4 - 1.0) / (d4 * d4) : 0.0;
  CHECK(value == Approx(1.0 * 4.0 + w4 * a4).epsilon(1e-12));
  // Inside the obstacle the weight is F_c(d) / f^2, finite.
  // d(p3) = 0.05 - 0.35 = -0.3 (off the sphere's centre, where its gradient is undefined).
  const Field inside = one_sphere(p3 + Eigen::Vector3d(0.0, 0.0, 0.05), 0.35);
  g.setZero();
  const double deep = understory::AccelerationCost<double>().evaluate(inside, q, dt, params, g);
  CHECK(std::isfinite(deep));
  CHECK(g.allFinite());
  CHECK(deep >= (1.3 * 1.3) / (0.1 * 0.1) * 4.0 * (1 - 1e-12));
}

TEST_CASE("terms add into the gradient and leave fixed columns alone", "[cost]") {
  CostParams<double> params;
  params.fixed_end = 3;
  Q q = line(12, 1.2);
  for (int j = 0; j < 12; ++j) q(1, j) = 0.3 * std::sin(1.7 * j);
  const Field field = one_sphere(Eigen::Vector3d(6.0, 0.6, 0.0), 0.4);
  const double dt = 0.4;
  Q g1 = Q::Zero(3, 12);
  understory::SpeedCost<double>().evaluate(field, q, dt, params, g1);
  understory::AccelerationCost<double>().evaluate(field, q, dt, params, g1);
  understory::CollisionCost<double>().evaluate(field, q, params, g1);
  understory::FeasibilityCost<double>().evaluate(q, dt, params, g1);
  understory::JerkCost<double>().evaluate(q, params, g1);
  REQUIRE(g1.middleCols(3, 6).norm() > 0.0);
  CHECK(g1.leftCols(3).norm() == 0.0);
  CHECK(g1.rightCols(3).norm() == 0.0);
  Q g2 = g1;
  understory::JerkCost<double>().evaluate(q, params, g2);
  Q g_jerk = Q::Zero(3, 12);
  understory::JerkCost<double>().evaluate(q, params, g_jerk);
  CHECK((g2 - g1 - g_jerk).norm() < 1e-12 * (1.0 + g2.norm()));
  // A gradient of the wrong shape is refused with NaN, not written out of bounds.
  Q wrong = Q::Zero(3, 5);
  CHECK(std::isnan(understory::JerkCost<double>().evaluate(q, params, wrong)));
}

TEST_CASE("TotalCost: weighted sum, breakdown, gradient set not added", "[cost]") {
  CostParams<double> params;
  params.weights.feasibility = 0.5;
  Q q = line(14, 1.0);
  for (int j = 0; j < 14; ++j) q(2, j) = 0.4 * std::cos(1.3 * j);
  const Field field = one_sphere(Eigen::Vector3d(7.0, 0.5, 0.0), 0.3);
  const double dt = 0.3;
  const understory::TotalCost<double> total(params);
  Q g = Q::Constant(3, 14, 123.0);  // garbage the evaluation must overwrite
  understory::CostBreakdown<double> b;
  const double value = total.evaluate(field, q, dt, g, &b);
  const auto& w = params.weights;
  CHECK(b.smoothness > 0.0);
  CHECK(b.collision > 0.0);
  CHECK(b.feasibility > 0.0);
  CHECK(b.speed > 0.0);
  CHECK(b.acceleration > 0.0);
  CHECK(value == Approx(w.smoothness * b.smoothness + w.collision * b.collision +
                        w.feasibility * b.feasibility + w.speed * b.speed +
                        w.acceleration * b.acceleration));
  CHECK(b.total == value);
  CHECK(g.leftCols(3).norm() == 0.0);
  Q expected = Q::Zero(3, 14);
  understory::JerkCost<double>().evaluate(q, params, expected, w.smoothness);
  understory::CollisionCost<double>().evaluate(field, q, params, expected, w.collision);
  understory::FeasibilityCost<double>().evaluate(q, dt, params, expected, w.feasibility);
  understory::SpeedCost<double>().evaluate(field, q, dt, params, expected, w.speed);
  understory::AccelerationCost<double>().evaluate(field, q, dt, params, expected, w.acceleration);
  CHECK((g - expected).norm() < 1e-12 * (1.0 + g.norm()));
  // Defaults are paper Table 1.
  const understory::CostWeights<double> table1;
  CHECK(table1.smoothness == 10.0);
  CHECK(table1.collision == 2.0);
  CHECK(table1.feasibility == 1e-5);
  CHECK(table1.speed == 0.1);
  CHECK(table1.acceleration == 1.0);
}

TEST_CASE("TotalCost: a NaN from the field makes the cost NaN", "[cost]") {
  struct NanField {
    double operator()(const Eigen::Vector3d&, Eigen::Vector3d* g) const {
      if (g) g->setConstant(std::numeric_limits<double>::quiet_NaN());
      return std::numeric_limits<double>::quiet_NaN();
    }
  };
  const understory::TotalCost<double> total;
  Q q = line(8, 0.5);
  Q g;
  CHECK(std::isnan(total.evaluate(NanField{}, q, 0.3, g)));
}

TEST_CASE("TotalCost compiles and runs in float", "[cost]") {
  understory_test::PrimitiveField<float> field;
  field.primitives.push_back({Eigen::Vector3f(2.0f, 0.4f, 0.0f), 0.3f, true});
  understory::ControlPoints<float, 3> q = understory::ControlPoints<float, 3>::Zero(3, 10);
  for (int j = 0; j < 10; ++j) q(0, j) = 0.5f * j;
  understory::ControlPoints<float, 3> g;
  const understory::TotalCost<float> total;
  understory::CostBreakdown<float> b;
  const float value = total.evaluate(field, q, 0.3f, g, &b);
  CHECK(std::isfinite(value));
  CHECK(b.collision > 0.0f);
  CHECK(g.allFinite());
  const understory_test::GradientOnlyField<float> fd{&field};
  CHECK(std::isfinite(total.evaluate(fd, q, 0.3f, g)));
  const CostParams<float> params;
  g.setZero();
  CHECK(std::isfinite(understory::SpeedCost<float>().evaluate(fd, q, 0.3f, params, g)));
  CHECK(std::isfinite(understory::AccelerationCost<float>().evaluate(field, q, 0.3f, params, g)));
  CHECK(std::isfinite(understory::CollisionCost<float>().evaluate(field, q, params, g)));
  CHECK(std::isfinite(understory::FeasibilityCost<float>().evaluate(q, 0.3f, params, g)));
  CHECK(std::isfinite(understory::JerkCost<float>().evaluate(q, params, g)));
  CHECK(understory::validate_cost_params(params) == understory::Status::success);
}

TEST_CASE("cost parameters: bad values give a named status", "[cost]") {
  using understory::Status;
  CostParams<double> ok;
  CHECK(understory::validate_cost_params(ok) == Status::success);
  auto with = [](auto change) {
    CostParams<double> p;
    change(p);
    return understory::validate_cost_params(p);
  };
  CHECK(with([](auto& p) { p.distance_floor = 0.0; }) == Status::invalid_parameters);
  CHECK(with([](auto& p) { p.v_max = -1.0; }) == Status::invalid_parameters);
  CHECK(with([](auto& p) { p.a_max = 0.0; }) == Status::invalid_parameters);
  CHECK(with([](auto& p) { p.weights.speed = -0.1; }) == Status::invalid_parameters);
  CHECK(with([](auto& p) { p.speed_distance = 0.0; }) == Status::invalid_parameters);
  CHECK(with([](auto& p) { p.fixed_end = -1; }) == Status::invalid_parameters);
  CHECK(with([](auto& p) { p.alpha = std::nan(""); }) == Status::non_finite_input);
  CHECK(with([](auto& p) { p.weights.collision = INFINITY; }) == Status::non_finite_input);
}

TEST_CASE("TotalCost::evaluate does not allocate once the gradient has its size", "[cost]") {
  Field field;
  for (int k = 0; k < 8; ++k) {
    field.primitives.push_back({Eigen::Vector3d(1.5 * k, 0.3 * (k % 3), 0.0), 0.25, k % 2 == 0});
  }
  const int n = 40;
  Q q = line(n, 0.45);
  for (int j = 0; j < n; ++j) q(1, j) = 0.2 * std::sin(0.9 * j);
  const understory::TotalCost<double> total;
  const understory_test::GradientOnlyField<double> fd{&field};
  Q g = Q::Zero(3, n);
  understory::CostBreakdown<double> b;
  understory::CurveCollisionCost<double> curve;  // samples added before the guard
  curve.reserve(4);
  for (const double t : {1.0, 2.5, 4.0, 7.7}) REQUIRE(curve.add(t, 0.3, n));
  understory::DistanceMemory<double> memory;
  memory.reset(n);
  auto& eigen_count = understory_test::eigen_forbidden_allocations();
  const long before = g_allocations.load();
  const long eigen_before = eigen_count.load();
  double sum = 0.0;
  Eigen::internal::set_is_malloc_allowed(false);
  for (int r = 0; r < 10; ++r) {
    sum += total.evaluate(field, q, 0.3, g, &b);
    sum += total.evaluate(fd, q, 0.3, g, &b);
    sum += total.evaluate(field, q, 0.3, g, &b, &memory, &curve);
  }
  Eigen::internal::set_is_malloc_allowed(true);
  const long after = g_allocations.load();
  const long eigen_after = eigen_count.load();
  CHECK(std::isfinite(sum));
  CHECK(b.speed > 0.0);  // the Hessian paths really ran
  CHECK(after - before == 0);
  CHECK(eigen_after - eigen_before == 0);
  // Both counters are live: a resize under the guard is seen by Eigen's check, a
  // std::vector by operator new.
  Eigen::internal::set_is_malloc_allowed(false);
  {
    Q resized = Q::Zero(3, n + 1);
    (void)resized;
  }
  Eigen::internal::set_is_malloc_allowed(true);
  CHECK(eigen_count.load() > eigen_after);
  {
    std::vector<int> v(10);
    (void)v;
  }
  CHECK(g_allocations.load() > after);
}
