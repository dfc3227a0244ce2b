// The clearance-bounded speed limit v_limit(d) (cost/speed_limit.hpp) and its penalty J_l
// (cost/speed_limit_cost.hpp): known values, the bounds it promises, its derivative, and
// J_l's place in TotalCost. The gradients are in test_cost_gradients.cpp.

#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "sphere_field.hpp"
#include "understory/cost/total_cost.hpp"

using understory::SpeedLimit;
using understory::SpeedLimitForm;
using understory::SpeedLimitParams;

namespace {

SpeedLimit<double> camera_limit() {
  SpeedLimitParams p;
  p.form = SpeedLimitForm::camera;
  return understory::make_speed_limit(p, 2.0, 1.0, 0.2, 2.0);
}

double central_slope(const SpeedLimit<double>& l, double d) {
  constexpr double h = 1e-6;
  return (l(d + h) - l(d - h)) / (2.0 * h);
}

}  // namespace

TEST_CASE("speed limit profile: v_near at d_near, S_max at l_reduce, C1 in between",
          "[cost][speed_limit]") {
  const SpeedLimit<double> l = understory::make_speed_limit(SpeedLimitParams{}, 2.0, 1.0, 0.2, 2.0);
  CHECK(l(0.2) == Approx(0.8));
  CHECK(l(0.5) == Approx(0.8));
  CHECK(l(0.75) == Approx(1.4));  // s(1/2) = 1/2
  CHECK(l(1.0) == Approx(2.0));
  CHECK(l(5.0) == 2.0);
  CHECK(l(std::numeric_limits<double>::infinity()) == 2.0);
  CHECK(l.activation_distance() == 1.0);
  double previous = 0.0;
  for (double d = 0.0; d <= 1.5; d += 0.01) {
    double slope;
    const double v = l(d, &slope);
    CHECK(v >= previous);  // non-decreasing
    previous = v;
    if (std::abs(d - 0.5) > 1e-3 && std::abs(d - 1.0) > 1e-3)
      CHECK(slope == Approx(central_slope(l, d)).margin(1e-6));
  }
  double slope_at_ends;
  l(0.5, &slope_at_ends);
  CHECK(slope_at_ends == 0.0);
  l(1.0, &slope_at_ends);
  CHECK(slope_at_ends == 0.0);
}

TEST_CASE("speed limit camera form: the blur and stopping formulas at the survey defaults",
          "[cost][speed_limit]") {
  const SpeedLimit<double> l = camera_limit();
  // v_blur = blur_px d / (t_exp f) = 2 d / (0.002 447).
  CHECK(l.blur_speed(0.5) == Approx(2.0 * 0.5 / (0.002 * 447.0)));
  // v_stop solves v t_r + v^2 / (2 a) = d - r: d = 0.5, r = 0.2, t_r = 0.25, a = 2.
  double slope;
  CHECK(l.reaction_s == 0.25);
  const double stop = l.stopping_speed(0.5, &slope);
  CHECK(stop * 0.25 + stop * stop / 4.0 == Approx(0.3));
  CHECK(l.stopping_speed(0.2, &slope) == 0.0);
  CHECK(l.stopping_speed(0.1, &slope) == 0.0);
  CHECK(l(0.1) == 0.0);  // inside the drone radius: stop
}

TEST_CASE("speed limit camera form: never above either bound or the cap, C1, reaches the cap",
          "[cost][speed_limit]") {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    SpeedLimitParams p;
    p.form = SpeedLimitForm::camera;
    p.exposure_s = 1.0 / (100.0 + 900.0 * unit(rng));
    p.focal_px = 200.0 + 800.0 * unit(rng);
    p.blur_px = 0.5 + 4.0 * unit(rng);
    p.reaction_s = 0.4 * unit(rng);
    p.smoothing = 0.02 + 0.3 * unit(rng);
    const double s_max = 0.5 + 3.0 * unit(rng), a_max = 0.5 + 4.0 * unit(rng);
    const SpeedLimit<double> l = understory::make_speed_limit(p, s_max, 1.0, 0.2, a_max);
    const double activation = l.activation_distance();
    for (double d = 0.0; d < activation + 1.0; d += 0.003) {
      double slope, stop_slope;
      const double v = l(d, &slope);
      const double hard = std::min({l.blur_speed(d), l.stopping_speed(d, &stop_slope), s_max});
      INFO("trial " << trial << " d " << d);
      CHECK(v <= hard + 1e-12);
      CHECK(v >= hard - p.smoothing / 2.0 - 1e-12);  // two soft minima, w / 4 each
      if (d >= activation) CHECK(v == s_max);
      // Away from the stopping bound's onset the slope is the derivative of the value.
      if (std::abs(d - 0.2) > 1e-4 && d > 1e-4)
        CHECK(slope == Approx(central_slope(l, d)).epsilon(1e-5).margin(1e-5));
    }
  }
}

TEST_CASE("speed limit: planning() takes m of the reduction, shifts, activation follows",
          "[cost][speed_limit]") {
  SpeedLimitParams margins;
  margins.speed_margin = 0.2;
  margins.distance_margin = 0.1;
  for (const SpeedLimit<double>& raw :
       {understory::make_speed_limit(SpeedLimitParams{}, 2.0, 1.0, 0.2, 2.0), camera_limit()}) {
    const SpeedLimit<double> plan = raw.planning(margins);
    for (double d = 0.0; d < 3.0; d += 0.05) {
      const double l = raw(d - 0.1);
      CHECK(plan(d) == Approx(l * (1.0 - 0.2 * (1.0 - l / 2.0))));
      CHECK(plan(d) <= raw(d));
      double slope;
      plan(d, &slope);
      INFO("d " << d);
      if (std::abs(d - 0.3) > 1e-3)  // the stopping bound's onset, 0.2 m + the shift
        CHECK(slope == Approx((plan(d + 1e-6) - plan(d - 1e-6)) / 2e-6).epsilon(1e-5).margin(1e-5));
    }
    CHECK(plan.activation_distance() == Approx(raw.activation_distance() + 0.1));
  }
}

TEST_CASE("speed limit: parameter problems are named", "[cost][speed_limit]") {
  using understory::speed_limit_problem;
  CHECK(std::string(speed_limit_problem(SpeedLimitParams{}, 2.0, 1.0)).empty());
  SpeedLimitParams p;
  p.v_near = 2.5;
  CHECK(std::string(speed_limit_problem(p, 2.0, 1.0)).find("v_near") != std::string::npos);
  p = SpeedLimitParams{};
  p.d_near = 1.0;
  CHECK(std::string(speed_limit_problem(p, 2.0, 1.0)).find("d_near") != std::string::npos);
  p = SpeedLimitParams{};
  p.speed_margin = 1.0;
  CHECK(std::string(speed_limit_problem(p, 2.0, 1.0)).find("speed_margin") != std::string::npos);
  p = SpeedLimitParams{};
  p.form = SpeedLimitForm::camera;
  p.exposure_s = 0.0;
  CHECK(std::string(speed_limit_problem(p, 2.0, 1.0)).find("exposure_s") != std::string::npos);
  p.exposure_s = 0.002;
  p.smoothing = 0.0;
  CHECK(std::string(speed_limit_problem(p, 2.0, 1.0)).find("smoothing") != std::string::npos);

  understory::CostParams<double> c;
  c.weights.speed_limit = 1.0;
  c.speed_limit.d_far = c.speed_limit.d_near;
  CHECK(understory::validate_cost_params(c) == understory::Status::invalid_parameters);
  c.speed_limit.d_far = std::nan("");
  CHECK(understory::validate_cost_params(c) == understory::Status::non_finite_input);
  c.weights.speed_limit = 0.0;  // unused limit: not checked
  CHECK(understory::validate_cost_params(c) == understory::Status::success);
}

TEST_CASE("J_l: (|v| - L(d))^2 at a knot above the limit, 0 below; in TotalCost's sum",
          "[cost][speed_limit]") {
  // A straight pass along x at 2 m/s, 0.7 m beside a vertical cylinder of radius 0.3 m.
  using Q = understory::ControlPoints<double, 3>;
  understory_test::PrimitiveField<double> field;
  field.primitives.push_back({Eigen::Vector3d(1.5, 1.0, 0.0), 0.3, true});
  const double dt = 0.3, speed = 2.0;
  Q q(3, 12);
  for (int j = 0; j < 12; ++j) q.col(j) = Eigen::Vector3d(speed * dt * j, 0.0, 0.0);
  understory::CostParams<double> params;
  params.speed_limit = understory::make_speed_limit(SpeedLimitParams{}, 2.0, 1.0, 0.2, 2.0);
  params.fixed_end = 3;
  double expected = 0.0;
  for (int i = 3; i + 1 < 12; ++i) {
    const Eigen::Vector3d p = q.col(i);  // on a line the knot is the control point
    const double limit = params.speed_limit(field(p, nullptr));
    if (speed > limit) expected += (speed - limit) * (speed - limit);
  }
  REQUIRE(expected > 0.1);  // the pass is fast enough near the trunk for the term to act
  Q gradient = Q::Zero(3, 12);
  CHECK(understory::SpeedLimitCost<double>().evaluate(field, q, dt, params, gradient) ==
        Approx(expected));

  // TotalCost: weight 0 leaves the total exactly as without the term; weight w adds w J_l.
  understory::CostBreakdown<double> off, on;
  const double total_off =
      understory::TotalCost<double>(params).evaluate(field, q, dt, gradient, &off);
  CHECK(off.speed_limit == 0.0);
  params.weights.speed_limit = 3.0;
  const double total_on =
      understory::TotalCost<double>(params).evaluate(field, q, dt, gradient, &on);
  CHECK(on.speed_limit == Approx(expected));
  CHECK(total_on == Approx(total_off + 3.0 * expected));
  CHECK(on.total == total_on);
}
