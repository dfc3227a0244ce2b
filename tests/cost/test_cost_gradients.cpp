// Analytic gradients of every cost term and of TotalCost against central finite differences
// of the term's own value, at random configurations that put control points inside, near
// and far from obstacles, on both sides of every activation threshold, and at speeds and
// accelerations above and below the limits.

#include "eigen_malloc_guard.hpp"  // first: see the header

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "sphere_field.hpp"
#include "understory/cost/curve_collision_cost.hpp"
#include "understory/cost/total_cost.hpp"

using understory::ControlPoints;
using understory::CostParams;
using Q = ControlPoints<double, 3>;
using Field = understory_test::PrimitiveField<double>;
using FdField = understory_test::GradientOnlyField<double>;

namespace {

struct Config {
  Q q;
  double dt = 0.3;
  CostParams<double> params;
  Field field;
  // J_c's curve samples (issue 16), drawn only for the terms that read them (add_curve_samples).
  mutable understory::CurveCollisionCost<double> curve;
};

Eigen::Vector3d random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector3d u(normal(rng), normal(rng), normal(rng));
  return u.normalized();
}

Config random_config(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * unit(rng); };
  Config c;
  const int n = 6 + static_cast<int>(unit(rng) * 19);  // 6..24
  c.dt = uniform(0.1, 0.5);
  c.params.v_max = uniform(0.5, 3.0);
  c.params.a_max = uniform(0.5, 4.0);
  c.params.alpha = uniform(1.0, 6.0);
  c.params.v_thr = uniform(0.0, 0.5);
  c.params.fixed_end = unit(rng) < 0.5 ? 0 : 3;
  c.params.weights.smoothness = std::exp(uniform(-3.0, 3.0));
  c.params.weights.collision = std::exp(uniform(-3.0, 3.0));
  c.params.weights.feasibility = std::exp(uniform(-3.0, 3.0));
  c.params.weights.speed = std::exp(uniform(-3.0, 3.0));
  c.params.weights.acceleration = std::exp(uniform(-3.0, 3.0));
  // A noisy straight pass at a random speed (0.05..4.5 m/s), so the speed, velocity and
  // acceleration control points straddle v_thr, v_max and a_max.
  const Eigen::Vector3d start(uniform(-2, 2), uniform(-2, 2), uniform(-2, 2));
  const Eigen::Vector3d direction = random_unit(rng);
  const double speed = uniform(0.05, 4.5);
  // At least 1 mm of noise: on an exactly straight line at constant speed the accelerations
  // are pure rounding (~1e-12 m/s^2) and no finite difference can check their gradient.
  const double noise = uniform(1e-3, 0.3);
  c.q.resize(3, n);
  for (int j = 0; j < n; ++j) {
    c.q.col(j) = start + direction * (speed * c.dt * j) + noise * random_unit(rng) * unit(rng);
  }
  // Obstacles placed so that a chosen control point sits at a chosen signed distance from
  // the primitive's surface: inside, at the floor of J_ea, at either threshold, or far.
  const int count = 1 + static_cast<int>(unit(rng) * 4);
  for (int o = 0; o < count; ++o) {
    const int j = 2 + static_cast<int>(unit(rng) * (n - 2));
    const double radius = uniform(0.1, 0.8);
    double delta = 0.0;
    const double pick = unit(rng);
    if (pick < 0.3) {
      delta = uniform(-0.3, 1.3);
    } else if (pick < 0.5) {
      delta = c.params.collision_distance + uniform(-0.03, 0.03);
    } else if (pick < 0.7) {
      delta = c.params.speed_distance + uniform(-0.03, 0.03);
    } else if (pick < 0.85) {
      delta = uniform(-0.05, 2.5 * c.params.distance_floor);
    } else {
      delta = uniform(-radius * 0.9, 0.0);
    }
    const bool cylinder = unit(rng) < 0.5;
    Eigen::Vector3d away = random_unit(rng);
    if (cylinder) {
      away.z() = 0.0;
      if (away.norm() < 1e-3) away = Eigen::Vector3d::UnitX();
      away.normalize();
    }
    Field::Primitive primitive;
    primitive.centre = Eigen::Vector3d(c.q.col(j)) - away * (radius + delta);
    primitive.radius = radius;
    primitive.vertical_cylinder = cylinder;
    c.field.primitives.push_back(primitive);
  }
  // J_l's limit (drawn last, so the configurations above are those of the other terms): a
  // profile or a camera limit whose transitions fall among the distances placed above.
  c.params.weights.speed_limit = std::exp(uniform(-3.0, 3.0));
  understory::SpeedLimit<double>& l = c.params.speed_limit;
  l.form =
      unit(rng) < 0.5 ? understory::SpeedLimitForm::profile : understory::SpeedLimitForm::camera;
  l.v_far = uniform(0.5, 3.0);
  l.v_near = uniform(0.1, 0.9) * l.v_far;
  l.d_near = uniform(0.0, 0.6);
  l.d_far = l.d_near + uniform(0.2, 1.5);
  l.blur_gain = uniform(1.0, 5.0);
  l.reaction_s = uniform(0.05, 0.4);
  l.brake_acceleration = uniform(1.0, 4.0);
  l.standoff = uniform(0.0, 0.3);
  l.smoothing = uniform(0.05, 0.3);
  l.margin = uniform(0.0, 0.3);
  l.shift = uniform(0.0, 0.2);
  return c;
}

// Points of the curve for J_c's curve samples: 1-4 at random times, each with an obstacle
// placed at a chosen signed distance from it as random_config does for control points (inside,
// at d_thr1, or beyond), so that the term is active, inactive and crossing its threshold.
void add_curve_samples(Config& c, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * unit(rng); };
  const Eigen::Index n = c.q.cols();
  const double duration = double(n - 3) * c.dt;
  const int count = 1 + static_cast<int>(unit(rng) * 4);
  c.curve.clear();
  for (int s = 0; s < count; ++s) {
    REQUIRE(c.curve.add(uniform(0.0, duration), c.dt, n));
    const auto& sample = c.curve.sample(c.curve.size() - 1);
    double b[4];
    understory::CurveCollisionCost<double>::basis(sample.u, b);
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int j = 0; j < 4; ++j) p += b[j] * c.q.col(sample.segment + j);
    if (unit(rng) < 0.25) continue;  // no obstacle of its own
    const double radius = uniform(0.1, 0.8);
    const double pick = unit(rng);
    const double delta = pick < 0.4   ? uniform(-0.3, 1.0)
                         : pick < 0.7 ? c.params.collision_distance + uniform(-0.03, 0.03)
                                      : uniform(-radius * 0.9, 0.0);
    Eigen::Vector3d away = random_unit(rng);
    const bool cylinder = unit(rng) < 0.5;
    if (cylinder) {
      away.z() = 0.0;
      if (away.norm() < 1e-3) away = Eigen::Vector3d::UnitX();
      away.normalize();
    }
    c.field.primitives.push_back({p - away * (radius + delta), radius, cylinder});
  }
}

// The points of c's curve samples (m).
std::vector<Eigen::Vector3d> curve_points(const Config& c) {
  std::vector<Eigen::Vector3d> points;
  for (std::size_t s = 0; s < c.curve.size(); ++s) {
    const auto& sample = c.curve.sample(s);
    double b[4];
    understory::CurveCollisionCost<double>::basis(sample.u, b);
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int j = 0; j < 4; ++j) p += b[j] * c.q.col(sample.segment + j);
    points.push_back(p);
  }
  return points;
}

enum class Term {
  jerk,
  collision,
  feasibility,
  speed,
  speed_fd_hessian,
  acceleration,
  speed_limit,
  total,
  total_fd_hessian,
  curve_collision,  ///< J_c at curve samples alone (CurveCollisionCost)
  total_curve       ///< TotalCost with curve samples
};

double evaluate(Term term, const Config& c, const Q& q, Q& gradient) {
  const FdField fd_field{&c.field};
  switch (term) {
    case Term::jerk:
      return understory::JerkCost<double>().evaluate(q, c.params, gradient);
    case Term::collision:
      return understory::CollisionCost<double>().evaluate(c.field, q, c.params, gradient);
    case Term::feasibility:
      return understory::FeasibilityCost<double>().evaluate(q, c.dt, c.params, gradient);
    case Term::speed:
      return understory::SpeedCost<double>().evaluate(c.field, q, c.dt, c.params, gradient);
    case Term::speed_fd_hessian:
      return understory::SpeedCost<double>().evaluate(fd_field, q, c.dt, c.params, gradient);
    case Term::acceleration:
      return understory::AccelerationCost<double>().evaluate(c.field, q, c.dt, c.params, gradient);
    case Term::speed_limit:
      return understory::SpeedLimitCost<double>().evaluate(c.field, q, c.dt, c.params, gradient);
    case Term::total:
      return understory::TotalCost<double>(c.params).evaluate(c.field, q, c.dt, gradient);
    case Term::total_fd_hessian:
      return understory::TotalCost<double>(c.params).evaluate(fd_field, q, c.dt, gradient);
    case Term::curve_collision:
      return c.curve.evaluate(c.field, q, c.dt, c.params,
                              understory::detail::free_range(q.cols(), c.params), gradient, 1.0);
    case Term::total_curve:
      return understory::TotalCost<double>(c.params).evaluate(c.field, q, c.dt, gradient, nullptr,
                                                              nullptr, &c.curve);
  }
  return 0.0;
}

constexpr double kTiny = 1e-4;
constexpr double kFieldKink = 1e-3;
constexpr double kFdHessianRadius = 0.1;

bool uses_field_at_control_points(Term t) {
  return t == Term::collision || t == Term::total || t == Term::total_fd_hessian ||
         t == Term::total_curve;
}
bool uses_field_at_knots(Term t) {
  return t == Term::speed || t == Term::speed_fd_hessian || t == Term::acceleration ||
         t == Term::total || t == Term::total_fd_hessian || t == Term::total_curve;
}
bool uses_speed_limit(Term t) {
  return t == Term::speed_limit || t == Term::total || t == Term::total_fd_hessian ||
         t == Term::total_curve;
}
bool uses_curve_samples(Term t) {
  return t == Term::curve_collision || t == Term::total_curve;
}

// J_l is C1 where |v_i| = L(d_i) and L is C1 only where the camera form's stopping bound
// starts (d = standoff), where it is clamped at 0, and where a soft minimum changes branch
// (|x - y| = w): the same
// 100 h margins as the other kinks, in speed scaled by 1/dt, and in distance.
bool near_speed_limit_kink(const Config& c) {
  const understory::SpeedLimit<double>& l = c.params.speed_limit;
  const Eigen::Index n = c.q.cols();
  for (Eigen::Index i = 3; i + 1 < n; ++i) {
    const Eigen::Vector3d x = (c.q.col(i - 1) + 4.0 * c.q.col(i) + c.q.col(i + 1)) / 6.0;
    const double d = c.field(x, nullptr);
    if (d < l.activation_distance() + kTiny && c.field.kink_margin(x) < kFieldKink) return true;
    const double speed = (c.q.col(i + 1) - c.q.col(i - 1)).norm() / (2.0 * c.dt);
    if (std::abs(speed - l(d)) * c.dt < kTiny) return true;
    if (std::abs(d - l.activation_distance()) < kTiny) return true;
    if (l.form != understory::SpeedLimitForm::camera) continue;
    const double e = d - l.shift;
    double unused, a, b;
    const double blur = l.blur_speed(e), stop = l.stopping_speed(e, &unused);
    const double inner = understory::SpeedLimit<double>::soft_min(blur, stop, l.smoothing, &a, &b);
    constexpr double kSpeedKink = 1e-3;  // m/s: the bounds' slopes are at most ~1/t_r, 20 1/s
    const bool clamp_edge = (l(d - kFieldKink) == 0.0) != (l(d + kFieldKink) == 0.0);
    if (std::abs(e - l.standoff) < kTiny || std::abs(e) < kTiny || clamp_edge ||
        std::abs(std::abs(blur - stop) - l.smoothing) < kSpeedKink ||
        std::abs(std::abs(inner - l.v_far) - l.smoothing) < kSpeedKink)
      return true;
  }
  return false;
}
bool uses_limits(Term t) {
  return t == Term::feasibility || t == Term::total || t == Term::total_fd_hessian ||
         t == Term::total_curve;
}
bool uses_fd_hessian(Term t) {
  return t == Term::speed_fd_hessian || t == Term::total_fd_hessian;
}

// Whether the configuration is within a tiny distance of a kink of the term (where it is
// only C1, so a central difference across it is O(h) instead of O(h^2)) or of a field
// singularity. The FD step h = 1e-6 m moves a distance by at most ~1e-6 m and |V|, |A| by
// ~2e-6/dt, 4e-6/dt^2: margins of 100 h (in metres of control-point motion) are skipped.
// The min-of-primitives kink needs 1e-3 m because the FD Hessian samples +-1e-4 m. For the
// FD-Hessian path, active knots closer than 0.1 m to a primitive's centre or axis are skipped
// too: the fallback's truncation error is ~ (step / rho)^2 of H (distance_field.hpp), which
// exceeds the 1e-6 budget there; that is a property of the fallback step, not of J_e.

bool near_kink(Term term, const Config& c) {
  if (uses_speed_limit(term) && near_speed_limit_kink(c)) return true;
  const Q& q = c.q;
  const Eigen::Index n = q.cols();
  const CostParams<double>& p = c.params;
  bool near = false;
  auto check_field = [&](const Eigen::Vector3d& x, double threshold) {
    const double d = c.field(x, nullptr);
    near = near || std::abs(d - threshold) < kTiny;
    if (d <= threshold + kTiny) near = near || c.field.kink_margin(x) < kFieldKink;
    return d;
  };
  if (uses_field_at_control_points(term)) {
    for (Eigen::Index i = 3; i + 1 < n; ++i) check_field(q.col(i), p.collision_distance);
  }
  if (uses_curve_samples(term)) {
    for (const Eigen::Vector3d& x : curve_points(c)) check_field(x, p.collision_distance);
  }
  if (uses_field_at_knots(term)) {
    for (Eigen::Index i = 3; i + 1 < n; ++i) {
      const Eigen::Vector3d x = (q.col(i - 1) + 4.0 * q.col(i) + q.col(i + 1)) / 6.0;
      const double d = check_field(x, p.speed_distance);
      if (d > p.speed_distance) continue;
      if (term != Term::speed && term != Term::speed_fd_hessian) {
        near = near || std::abs(d) < kTiny || std::abs(d - 2.0 * p.distance_floor) < kTiny;
      }
      if (uses_fd_hessian(term)) near = near || c.field.centre_distance(x) < kFdHessianRadius;
    }
  }
  if (uses_limits(term)) {
    for (Eigen::Index i = 0; i + 1 < n; ++i) {
      const double v = (q.col(i + 1) - q.col(i)).norm() / c.dt;
      near = near || std::abs(v - p.v_max) * c.dt < kTiny;
    }
    for (Eigen::Index i = 0; i + 2 < n; ++i) {
      const double a = (q.col(i + 2) - 2.0 * q.col(i + 1) + q.col(i)).norm() / (c.dt * c.dt);
      near = near || std::abs(a - p.a_max) * c.dt * c.dt < kTiny;
    }
  }
  return near;
}

struct Coverage {
  int checked = 0, skipped = 0, active = 0, inside = 0, near_threshold = 0, above_limit = 0,
      below_limit = 0;
  int speed_limit_sloped = 0;  ///< J_l active at a knot where L'(d) != 0 (gradient through d)
};

void record_coverage(const Config& c, Coverage& cov) {
  const Eigen::Index n = c.q.cols();
  bool inside = false, near = false, above = false, below = false;
  for (const Eigen::Vector3d& x : curve_points(c)) {
    const double d = c.field(x, nullptr);
    inside = inside || d < 0.0;
    near = near || std::abs(d - c.params.collision_distance) < 0.05;
  }
  for (Eigen::Index i = 3; i + 1 < n; ++i) {
    const Eigen::Vector3d x = (c.q.col(i - 1) + 4.0 * c.q.col(i) + c.q.col(i + 1)) / 6.0;
    for (const double d : {c.field(c.q.col(i), nullptr), c.field(x, nullptr)}) {
      inside = inside || d < 0.0;
      near = near || std::abs(d - c.params.collision_distance) < 0.05 ||
             std::abs(d - c.params.speed_distance) < 0.05;
    }
  }
  for (Eigen::Index i = 0; i + 1 < n; ++i) {
    const double v = (c.q.col(i + 1) - c.q.col(i)).norm() / c.dt;
    above = above || v > c.params.v_max;
    below = below || v < c.params.v_max;
  }
  bool sloped = false;
  for (Eigen::Index i = 3; i + 1 < n; ++i) {
    const Eigen::Vector3d x = (c.q.col(i - 1) + 4.0 * c.q.col(i) + c.q.col(i + 1)) / 6.0;
    double slope;
    const double limit = c.params.speed_limit(c.field(x, nullptr), &slope);
    const double speed = (c.q.col(i + 1) - c.q.col(i - 1)).norm() / (2.0 * c.dt);
    sloped = sloped || (speed > limit && slope != 0.0);
  }
  cov.speed_limit_sloped += sloped;
  cov.inside += inside;
  cov.near_threshold += near;
  cov.above_limit += above;
  cov.below_limit += below;
}

// |g_analytic - g_fd|_F / max(|g_fd|_F, 1e-2 |J|). The floor is where a central difference
// of J stops resolving a gradient: its rounding error is ~ kappa eps |J| / h = kappa 2e-10 |J|
// for h = 1e-6, with kappa up to ~10 from cancellations inside the terms (|u| - u_max with
// |u| >> |u| - u_max), so the test still demands |error| < 1e-8 |J| for tiny gradients.
double relative_error(const Q& analytic, const Q& numeric, double value) {
  const double scale = std::max(numeric.norm(), 1e-2 * std::abs(value));
  if (scale == 0.0) return analytic.norm();
  return (analytic - numeric).norm() / scale;
}

Coverage check_term(Term term, std::uint64_t seed, int wanted) {
  std::mt19937_64 rng(seed);
  Coverage cov;
  constexpr double h = 1e-6;
  for (int attempt = 0; attempt < 40 * wanted && cov.checked < wanted; ++attempt) {
    Config c = random_config(rng);
    if (uses_curve_samples(term)) add_curve_samples(c, rng);
    if (near_kink(term, c)) {
      ++cov.skipped;
      continue;
    }
    const Eigen::Index n = c.q.cols();
    Q analytic = Q::Zero(3, n);
    const double value = evaluate(term, c, c.q, analytic);
    REQUIRE(std::isfinite(value));
    if (analytic.norm() == 0.0) continue;  // inactive everywhere: nothing to compare
    Q numeric = Q::Zero(3, n);
    Q scratch = Q::Zero(3, n);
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
    // Fixed columns: no gradient at all.
    REQUIRE(analytic.leftCols(begin).norm() == 0.0);
    REQUIRE(analytic.rightCols(n - end).norm() == 0.0);
    const double error = relative_error(analytic, numeric, value);
    INFO("term " << static_cast<int>(term) << " attempt " << attempt << " n " << n << " value "
                 << value << " |g| " << numeric.norm() << "\nanalytic\n"
                 << analytic << "\nnumeric\n"
                 << numeric);
    REQUIRE(error < 1e-6);
    ++cov.checked;
    ++cov.active;
    record_coverage(c, cov);
  }
  return cov;
}

// max_skip_fraction: 0.1 in general; 0.25 on the FD-Hessian path, whose extra skip of knots
// within 0.1 m of a centre or axis removes the deep-inside samples of the small primitives.
void require_coverage(const Coverage& cov, int wanted, bool field_term, bool limit_term,
                      double max_skip_fraction = 0.1) {
  INFO("checked " << cov.checked << " skipped " << cov.skipped << " inside " << cov.inside
                  << " near threshold " << cov.near_threshold << " above limit " << cov.above_limit
                  << " below limit " << cov.below_limit);
  REQUIRE(cov.checked >= wanted);
  // Skips are the exception, not the way to pass.
  REQUIRE(cov.skipped < max_skip_fraction * cov.checked);
  if (field_term) {
    REQUIRE(cov.inside >= wanted / 10);
    REQUIRE(cov.near_threshold >= wanted / 10);
  }
  if (limit_term) {
    REQUIRE(cov.above_limit >= wanted / 10);
    REQUIRE(cov.below_limit >= wanted / 10);
  }
}

constexpr int kWanted = 120;

}  // namespace

TEST_CASE("J_s gradient matches central differences", "[cost][gradient]") {
  require_coverage(check_term(Term::jerk, 11, kWanted), kWanted, false, false);
}

TEST_CASE("J_c gradient matches central differences", "[cost][gradient]") {
  require_coverage(check_term(Term::collision, 12, kWanted), kWanted, true, false);
}

TEST_CASE("J_d gradient matches central differences", "[cost][gradient]") {
  require_coverage(check_term(Term::feasibility, 13, kWanted), kWanted, false, true);
}

TEST_CASE("J_e gradient matches central differences with the field's Hessian", "[cost][gradient]") {
  require_coverage(check_term(Term::speed, 14, kWanted), kWanted, true, false);
}

TEST_CASE("J_e gradient matches central differences with the finite-difference Hessian",
          "[cost][gradient]") {
  STATIC_REQUIRE_FALSE(understory::has_hessian_v<FdField>);
  require_coverage(check_term(Term::speed_fd_hessian, 15, kWanted), kWanted, true, false, 0.25);
}

TEST_CASE("J_ea gradient matches central differences", "[cost][gradient]") {
  require_coverage(check_term(Term::acceleration, 16, kWanted), kWanted, true, false);
}

TEST_CASE("J_l gradient matches central differences", "[cost][gradient]") {
  const Coverage cov = check_term(Term::speed_limit, 19, kWanted);
  require_coverage(cov, kWanted, true, false);
  // The gradient through d (L'(d) g) is exercised, not only the one through v.
  CHECK(cov.speed_limit_sloped >= kWanted / 4);
}

TEST_CASE("TotalCost gradient matches central differences", "[cost][gradient]") {
  require_coverage(check_term(Term::total, 17, kWanted), kWanted, true, true);
}

TEST_CASE("J_c at curve samples: gradient matches central differences", "[cost][gradient]") {
  require_coverage(check_term(Term::curve_collision, 20, kWanted), kWanted, true, false);
}

TEST_CASE("TotalCost with curve samples: gradient matches central differences",
          "[cost][gradient]") {
  require_coverage(check_term(Term::total_curve, 21, kWanted), kWanted, true, true);
}

TEST_CASE("TotalCost gradient matches central differences with the finite-difference Hessian",
          "[cost][gradient]") {
  require_coverage(check_term(Term::total_fd_hessian, 18, kWanted), kWanted, true, true, 0.25);
}
