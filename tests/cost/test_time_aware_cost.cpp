// Time-aware costs (docs/moving_obstacles.md): with a DynamicField, J_c reads q_i and J_e,
// J_ea read knot i at the field time start_time + (i - 1) dt. Gradients of every field term
// and of TotalCost against central differences with a moving box; the clock convention; and
// static fields unchanged to the bit.

#include "eigen_malloc_guard.hpp"  // first: see the header

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <random>

#include "sphere_field.hpp"
#include "understory/cost/total_cost.hpp"
#include "understory/field/moving_obstacles.hpp"

using understory::ControlPoints;
using understory::CostParams;
using Q = ControlPoints<double, 3>;
using Static = understory_test::PrimitiveField<double>;
using Dynamic = understory::DynamicField<Static>;
using V = Eigen::Vector3d;

namespace {

struct Config {
  Q q;
  double dt = 0.3;
  CostParams<double> params;
  Static world;
  understory::MovingObstacle<double> box;
  Dynamic::Params field_params;
  Dynamic field() const { return Dynamic(world, {box}, field_params); }
};

V random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  return V(normal(rng), normal(rng), normal(rng)).normalized();
}

Config random_config(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * unit(rng); };
  Config c;
  const int n = 8 + static_cast<int>(unit(rng) * 15);  // 8..22
  c.dt = uniform(0.1, 0.5);
  c.params.v_max = uniform(0.5, 3.0);
  c.params.a_max = uniform(0.5, 4.0);
  c.params.alpha = uniform(1.0, 6.0);
  c.params.v_thr = uniform(0.0, 0.5);
  c.params.fixed_end = unit(rng) < 0.5 ? 0 : 3;
  c.params.start_time = uniform(-5.0, 50.0);
  c.params.weights.smoothness = std::exp(uniform(-3.0, 3.0));
  c.params.weights.collision = std::exp(uniform(-3.0, 3.0));
  c.params.weights.feasibility = std::exp(uniform(-3.0, 3.0));
  c.params.weights.speed = std::exp(uniform(-3.0, 3.0));
  c.params.weights.acceleration = std::exp(uniform(-3.0, 3.0));
  const V start(uniform(-2, 2), uniform(-2, 2), uniform(-2, 2));
  const V direction = random_unit(rng);
  const double speed = uniform(0.05, 4.5);
  const double noise = uniform(1e-3, 0.3);
  c.q.resize(3, n);
  for (int j = 0; j < n; ++j)
    c.q.col(j) = start + direction * (speed * c.dt * j) + noise * random_unit(rng) * unit(rng);
  // The box passes a chosen control point j at knot j's time, at 0..1.2 m from it
  // (inside, on either threshold, or beyond), moving at up to 2.5 m/s in any direction.
  const int j = 3 + static_cast<int>(unit(rng) * (n - 4));
  const double t_j = c.params.start_time + (j - 1) * c.dt;
  c.box.half_extents = V(uniform(0.1, 0.5), uniform(0.1, 0.5), uniform(0.1, 0.5));
  c.box.velocity = uniform(0.0, 2.5) * random_unit(rng);
  c.box.time = t_j + uniform(-1.0, 0.5);
  c.field_params.inflation = uniform(0.0, 0.2);
  c.field_params.uncertainty_growth = uniform(0.0, 0.3);
  const V centre_at_tj = V(c.q.col(j)) + uniform(0.0, 1.2) * random_unit(rng) +
                         c.box.half_extents.cwiseProduct(random_unit(rng));
  c.box.position = centre_at_tj - c.box.velocity * (t_j - c.box.time);
  // A static sphere near another control point, so the min composition is exercised.
  Static::Primitive s;
  const int k = 3 + static_cast<int>(unit(rng) * (n - 4));
  s.radius = uniform(0.1, 0.6);
  s.centre = V(c.q.col(k)) + (s.radius + uniform(-0.2, 1.2)) * random_unit(rng);
  s.vertical_cylinder = unit(rng) < 0.5;
  c.world.primitives.push_back(s);
  return c;
}

enum class Term { collision, speed, acceleration, total };

double evaluate(Term term, const Config& c, const Q& q, Q& gradient) {
  const Dynamic field = c.field();
  switch (term) {
    case Term::collision:
      return understory::CollisionCost<double>().evaluate(field, q, c.dt, c.params, gradient);
    case Term::speed:
      return understory::SpeedCost<double>().evaluate(field, q, c.dt, c.params, gradient);
    case Term::acceleration:
      return understory::AccelerationCost<double>().evaluate(field, q, c.dt, c.params, gradient);
    case Term::total:
      return understory::TotalCost<double>(c.params).evaluate(field, q, c.dt, gradient);
  }
  return 0.0;
}

// Kinks of the time-aware field at a query (x, t) where the term is active: the static/box
// tie, the box's region boundaries (its Hessian jumps there, so J_e's gradient does), its
// medial planes inside, the static primitives' own kinks. 1e-3 m, as the static gradient
// test's field kink margin; thresholds and limits within 1e-4 as there.
constexpr double kTiny = 1e-4;
constexpr double kFieldKink = 1e-3;

bool field_kink(const Config& c, const V& x, double t, double threshold, bool floor_kinks) {
  const Dynamic field = c.field();
  const double d = field(x, t, nullptr);
  if (std::abs(d - threshold) < kTiny) return true;
  if (d > threshold + kTiny) return false;
  if (floor_kinks && (std::abs(d) < kTiny || std::abs(d - 2.0 * c.params.distance_floor) < kTiny))
    return true;
  const double d_static = c.world(x, nullptr);
  const double d_box = field.moving_distance(x, t);
  if (std::abs(d_static - d_box) < kFieldKink) return true;
  if (d_static <= d_box) return c.world.kink_margin(x) < kFieldKink;
  const double grow =
      c.field_params.inflation + c.field_params.uncertainty_growth * std::abs(t - c.box.time);
  const V local = x - c.box.position_at(t);
  const V a = local.cwiseAbs() - (c.box.half_extents.array() + grow).matrix();
  if (a.cwiseAbs().minCoeff() < kFieldKink || local.cwiseAbs().minCoeff() < kFieldKink) return true;
  V sorted = a;
  std::sort(sorted.data(), sorted.data() + 3);
  return d_box < 0 && sorted[2] - sorted[1] < kFieldKink;
}

bool near_kink(Term term, const Config& c) {
  const Q& q = c.q;
  const Eigen::Index n = q.cols();
  const CostParams<double>& p = c.params;
  for (Eigen::Index i = 3; i + 1 < n; ++i) {
    const double t = p.start_time + (i - 1) * c.dt;
    if ((term == Term::collision || term == Term::total) &&
        field_kink(c, q.col(i), t, p.collision_distance, false))
      return true;
    if (term != Term::collision) {
      const V x = (q.col(i - 1) + 4.0 * q.col(i) + q.col(i + 1)) / 6.0;
      if (field_kink(c, x, t, p.speed_distance, term != Term::speed)) return true;
    }
  }
  if (term == Term::total) {
    for (Eigen::Index i = 0; i + 1 < n; ++i) {
      if (std::abs((q.col(i + 1) - q.col(i)).norm() / c.dt - p.v_max) * c.dt < kTiny) return true;
    }
    for (Eigen::Index i = 0; i + 2 < n; ++i) {
      const double a = (q.col(i + 2) - 2.0 * q.col(i + 1) + q.col(i)).norm() / (c.dt * c.dt);
      if (std::abs(a - p.a_max) * c.dt * c.dt < kTiny) return true;
    }
  }
  return false;
}

// Same measure as test_cost_gradients.cpp: |g - g_fd| / max(|g_fd|, 1e-2 |J|).
double relative_error(const Q& analytic, const Q& numeric, double value) {
  const double scale = std::max(numeric.norm(), 1e-2 * std::abs(value));
  if (scale == 0.0) return analytic.norm();
  return (analytic - numeric).norm() / scale;
}

struct Coverage {
  int checked = 0, skipped = 0, box_active = 0, box_inside = 0, static_active = 0;
};

Coverage check_term(Term term, std::uint64_t seed, int wanted) {
  std::mt19937_64 rng(seed);
  Coverage cov;
  constexpr double h = 1e-6;
  for (int attempt = 0; attempt < 40 * wanted && cov.checked < wanted; ++attempt) {
    const Config c = random_config(rng);
    if (near_kink(term, c)) {
      ++cov.skipped;
      continue;
    }
    const Eigen::Index n = c.q.cols();
    Q analytic = Q::Zero(3, n);
    const double value = evaluate(term, c, c.q, analytic);
    REQUIRE(std::isfinite(value));
    if (analytic.norm() == 0.0) continue;
    Q numeric = Q::Zero(3, n), scratch = Q::Zero(3, n);
    const Eigen::Index begin = c.params.fixed_start, end = n - c.params.fixed_end;
    for (Eigen::Index j = begin; j < end; ++j) {
      for (int k = 0; k < 3; ++k) {
        Q plus = c.q, minus = c.q;
        plus(k, j) += h;
        minus(k, j) -= h;
        scratch.setZero();
        const double f_plus = evaluate(term, c, plus, scratch);
        scratch.setZero();
        const double f_minus = evaluate(term, c, minus, scratch);
        numeric(k, j) = (f_plus - f_minus) / (2.0 * h);
      }
    }
    INFO("term " << static_cast<int>(term) << " attempt " << attempt << " value " << value
                 << "\nanalytic\n"
                 << analytic << "\nnumeric\n"
                 << numeric);
    REQUIRE(relative_error(analytic, numeric, value) < 1e-6);
    ++cov.checked;
    // Which piece was active: the moving box at its knot time, or the static sphere.
    const Dynamic field = c.field();
    bool box_active = false, box_inside = false, static_active = false;
    for (Eigen::Index i = 3; i + 1 < n; ++i) {
      const double t = c.params.start_time + (i - 1) * c.dt;
      const double d_box = field.moving_distance(c.q.col(i), t);
      const double d_static = c.world(c.q.col(i), nullptr);
      box_active = box_active || (d_box < d_static && d_box <= c.params.speed_distance);
      box_inside = box_inside || d_box < 0.0;
      static_active = static_active || (d_static <= d_box && d_static <= c.params.speed_distance);
    }
    cov.box_active += box_active;
    cov.box_inside += box_inside;
    cov.static_active += static_active;
  }
  return cov;
}

void require_coverage(const Coverage& cov, int wanted) {
  INFO("checked " << cov.checked << " skipped " << cov.skipped << " box active " << cov.box_active
                  << " box inside " << cov.box_inside << " static active " << cov.static_active);
  REQUIRE(cov.checked >= wanted);
  REQUIRE(cov.skipped < 0.25 * cov.checked);
  REQUIRE(cov.box_active >= wanted / 3);
  REQUIRE(cov.box_inside >= wanted / 10);
  REQUIRE(cov.static_active >= wanted / 10);
}

constexpr int kWanted = 100;

}  // namespace

TEST_CASE("time-aware J_c gradient matches central differences (moving box)",
          "[cost][gradient][time]") {
  require_coverage(check_term(Term::collision, 31, kWanted), kWanted);
}

TEST_CASE("time-aware J_e gradient matches central differences (moving box, exact Hessian)",
          "[cost][gradient][time]") {
  require_coverage(check_term(Term::speed, 32, kWanted), kWanted);
}

TEST_CASE("time-aware J_ea gradient matches central differences (moving box)",
          "[cost][gradient][time]") {
  require_coverage(check_term(Term::acceleration, 33, kWanted), kWanted);
}

TEST_CASE("time-aware TotalCost gradient matches central differences (moving box)",
          "[cost][gradient][time]") {
  require_coverage(check_term(Term::total, 34, kWanted), kWanted);
}

TEST_CASE("time-aware costs read q_i and knot i at start_time + (i - 1) dt", "[cost][time]") {
  std::mt19937_64 rng(35);
  int nonzero = 0;
  for (int trial = 0; trial < 50; ++trial) {
    const Config c = random_config(rng);
    const Dynamic field = c.field();
    const Eigen::Index n = c.q.cols();
    double expected_c = 0.0, expected_ea = 0.0;
    for (Eigen::Index i = 3; i + 1 < n; ++i) {
      const double t = c.params.start_time + (i - 1) * c.dt;
      const double d = field(c.q.col(i), t, nullptr);
      if (d <= c.params.collision_distance)
        expected_c += (d - c.params.collision_distance) * (d - c.params.collision_distance);
      // J_ea's knot term through the same add_knot with the field queried by hand at time t.
      const V x = (c.q.col(i - 1) + 4.0 * c.q.col(i) + c.q.col(i + 1)) / 6.0;
      V g;
      const double dk = field(x, t, &g);
      Q scratch = Q::Zero(3, n);
      expected_ea += understory::AccelerationCost<double>::add_knot(
          c.q, i, c.dt, c.params, dk, g, understory::detail::free_range(n, c.params), scratch, 1.0);
    }
    Q g = Q::Zero(3, n);
    REQUIRE(understory::CollisionCost<double>().evaluate(field, c.q, c.dt, c.params, g) ==
            Approx(expected_c).margin(1e-15));
    g.setZero();
    REQUIRE(understory::AccelerationCost<double>().evaluate(field, c.q, c.dt, c.params, g) ==
            Approx(expected_ea).margin(1e-15));
    nonzero += expected_c > 0.0;

    // Shifting the caller's clock (start_time and the obstacle's time) changes nothing.
    Config shifted = c;
    shifted.params.start_time += 7.25;
    shifted.box.time += 7.25;
    Q g1 = Q::Zero(3, n), g2 = Q::Zero(3, n);
    const double j1 = understory::TotalCost<double>(c.params).evaluate(c.field(), c.q, c.dt, g1);
    const double j2 =
        understory::TotalCost<double>(shifted.params).evaluate(shifted.field(), c.q, c.dt, g2);
    REQUIRE(j2 == Approx(j1).epsilon(1e-9).margin(1e-12));
    REQUIRE((g2 - g1).norm() <= 1e-7 * (1.0 + g1.norm()));
  }
  CHECK(nonzero > 10);
}

TEST_CASE("static fields: start_time is ignored and an empty DynamicField is the static field",
          "[cost][time]") {
  std::mt19937_64 rng(36);
  for (int trial = 0; trial < 50; ++trial) {
    Config c = random_config(rng);
    const Eigen::Index n = c.q.cols();
    Q g_ref = Q::Zero(3, n), g_shift = Q::Zero(3, n), g_dyn = Q::Zero(3, n);
    CostParams<double> at_zero = c.params;
    at_zero.start_time = 0.0;
    const double j_ref = understory::TotalCost<double>(at_zero).evaluate(c.world, c.q, c.dt, g_ref);
    const double j_shift =
        understory::TotalCost<double>(c.params).evaluate(c.world, c.q, c.dt, g_shift);
    const Dynamic empty(c.world, {});
    const double j_dyn = understory::TotalCost<double>(c.params).evaluate(empty, c.q, c.dt, g_dyn);
    REQUIRE(j_shift == j_ref);  // bit-identical
    REQUIRE(g_shift == g_ref);
    REQUIRE(j_dyn == j_ref);
    REQUIRE(g_dyn == g_ref);
  }
}

TEST_CASE("time-aware costs do not allocate and compile for float", "[cost][time]") {
  std::mt19937_64 rng(37);
  const Config c = random_config(rng);
  const Dynamic field = c.field();
  const understory::TotalCost<double> cost(c.params);
  Q g = Q::Zero(3, c.q.cols());
  const long before = understory_test::eigen_forbidden_allocations();
  Eigen::internal::set_is_malloc_allowed(false);
  const double j = cost.evaluate(field, c.q, c.dt, g);
  Eigen::internal::set_is_malloc_allowed(true);
  CHECK(understory_test::eigen_forbidden_allocations() == before);
  CHECK(std::isfinite(j));

  using StaticF = understory_test::PrimitiveField<float>;
  StaticF world;
  understory::MovingObstacle<float> box;
  box.half_extents = Eigen::Vector3f::Constant(0.25f);
  box.velocity = Eigen::Vector3f(1, 0, 0);
  const understory::DynamicField<StaticF, float> field_f(world, {box});
  ControlPoints<float, 3> qf = c.q.cast<float>(), gf(3, c.q.cols());
  understory::CostParams<float> pf;
  pf.start_time = 1.0f;
  CHECK(std::isfinite(
      understory::TotalCost<float>(pf).evaluate(field_f, qf, static_cast<float>(c.dt), gf)));
}
