// The clearance-bounded speed policy (issue 19) in the post-check and the planner: the check's
// named verdict, the planner's bound on every success, the paper policy untouched by it, and
// speed_limit_exceeded when the limit cannot be met.

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "understory/field/cylinder_forest.hpp"
#include "understory/planner/planner.hpp"

using understory::check_trajectory;
using understory::PlannerParams;
using understory::PlanResult;
using understory::SpeedPolicy;
using understory::State;
using understory::Status;
using understory::TrajectoryCheck;
using understory::TrajectoryCheckParams;
using understory::UniformBSpline;

namespace {

// One vertical trunk of radius 0.15 m at (3, y0).
struct OneTrunk {
  double y0 = 0.0;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    const Eigen::Vector2d r = p.head<2>() - Eigen::Vector2d(3.0, y0);
    if (g) *g << r.normalized(), 0.0;
    return r.norm() - 0.15;
  }
};

UniformBSpline<double, 3> straight_line(double length, int n, double dt) {
  Eigen::Matrix3Xd q(3, n);
  for (int i = 0; i < n; ++i) q.col(i) << length * (i - 1) / (n - 3), 0.0, 0.0;
  return UniformBSpline<double, 3>(q, dt);
}

PlannerParams bounded() {
  PlannerParams p;
  p.speed_policy = SpeedPolicy::clearance_bounded;
  return p;
}

// Two trunks of radius 0.15 m at (3, +-half_gap): a gate the path must fly through.
struct Gate {
  double half_gap = 0.75;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    const OneTrunk left{half_gap}, right{-half_gap};
    Eigen::Vector3d gl, gr;
    const double dl = left(p, &gl), dr = right(p, &gr);
    if (g) *g = dl < dr ? gl : gr;
    return std::min(dl, dr);
  }
};

}  // namespace

TEST_CASE("check_trajectory: the speed limit is a separate verdict, with a braking allowance",
          "[planner][speed_limit]") {
  // 2 m/s past the trunk at 0.35 m from its surface: the profile allows 0.8 m/s there.
  const UniformBSpline<double, 3> fast = straight_line(6.0, 13, 0.3);
  TrajectoryCheckParams params;
  CHECK(check_trajectory(OneTrunk{0.5}, fast, params).passed());  // no limit: not checked
  params.speed_limit = bounded().resolved_speed_limit();
  const auto c = check_trajectory(OneTrunk{0.5}, fast, params);
  CHECK(c.collision_free);
  CHECK(c.within_limits);
  CHECK_FALSE(c.within_speed_limit);
  CHECK_FALSE(c.passed());
  CHECK(c.max_speed_limit_ratio == Approx(2.0 / 0.8).epsilon(1e-6));
  // 0.7 m/s passes (6 m in 8.7 s).
  const UniformBSpline<double, 3> slow = straight_line(6.0, 32, 0.3);
  const auto s = check_trajectory(OneTrunk{0.5}, slow, params);
  CHECK(s.within_speed_limit);
  CHECK(s.passed());
  CHECK(s.max_speed_limit_ratio <= 1.0);
  // Braking allowance: a start at 2 m/s shed at 0.01 m/s^2 covers the whole 3 s line, at
  // 10 m/s^2 it covers 0.2 s only.
  params.start_speed = 2.0;
  params.braking_deceleration = 0.01;
  CHECK(check_trajectory(OneTrunk{0.5}, fast, params).within_speed_limit);
  params.braking_deceleration = 10.0;
  CHECK_FALSE(check_trajectory(OneTrunk{0.5}, fast, params).within_speed_limit);
  params.braking_deceleration = 0.0;  // out of range: never a pass
  CHECK(check_trajectory(OneTrunk{0.5}, fast, params).invalid_input);
}

TEST_CASE("the paper policy ignores speed_limit: the same plan bit for bit",
          "[planner][speed_limit]") {
  PlannerParams a, b;
  b.speed_limit.v_near = 0.3;
  b.speed_limit.form = understory::SpeedLimitForm::camera;
  State<double> start;
  start.velocity = Eigen::Vector3d(1.0, 0.0, 0.0);
  const Eigen::Vector3d goal(8.0, 0.3, 0.0);
  const PlanResult ra = understory::Planner(a).plan(OneTrunk{0.1}, start, goal);
  const PlanResult rb = understory::Planner(b).plan(OneTrunk{0.1}, start, goal);
  REQUIRE(ra);
  REQUIRE(rb);
  CHECK(ra.trajectory.control_points() == rb.trajectory.control_points());
  CHECK(ra.trajectory.dt() == rb.trajectory.dt());
  CHECK(ra.cost.speed_limit == 0.0);
  CHECK(ra.max_speed_limit_ratio == 0.0);
}

TEST_CASE("bounded policy: every success keeps |v| <= 1.05 v_limit(d) in random forests",
          "[planner][speed_limit]") {
  std::mt19937_64 rng(20261218);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (const PlannerParams& params : {bounded(), PlannerParams::survey()}) {
    understory::Planner planner(params);
    const understory::SpeedLimit<double> limit = params.resolved_speed_limit();
    int successes = 0, slower = 0;
    const int worlds = 30;
    for (int w = 0; w < worlds; ++w) {
      std::vector<understory::Trunk<double>> trunks;
      for (int k = 0; k < 12; ++k) {
        understory::Trunk<double> t;
        t.center = Eigen::Vector2d(1.5 + 7.0 * unit(rng), 3.0 * (unit(rng) - 0.5));
        t.radius = 0.1 + 0.1 * unit(rng);
        t.base = -2.0;
        t.top = 10.0;
        bool overlaps = false;
        for (const auto& o : trunks) overlaps |= (o.center - t.center).norm() < 1.2;
        if (!overlaps) trunks.push_back(t);
      }
      const understory::CylinderForest<double> forest(trunks);
      State<double> start;
      start.velocity = Eigen::Vector3d(0.5 * unit(rng), 0.0, 0.0);
      const Eigen::Vector3d goal(10.0, 0.0, 0.5);
      const PlanResult r = planner.plan(forest, start, goal);
      if (!r) {
        CHECK_FALSE(r.message.empty());
        continue;
      }
      ++successes;
      CHECK(r.max_speed_limit_ratio <= 1.05);
      const double T = r.trajectory.duration();
      for (double t = 0.0; t <= T; t += 0.01) {
        const Eigen::Vector3d p = r.trajectory.position(t);
        const double v = r.trajectory.velocity(t).norm();
        const double allowance = 1.05 * start.velocity.norm() - 0.5 * params.a_max * t;
        INFO("world " << w << " t " << t << " d " << forest(p, nullptr) << " v " << v);
        if (v > allowance) REQUIRE(v <= 1.05 * limit(forest(p, nullptr)) + 1e-9);
      }
      // The same world under the paper policy is at least as fast.
      const PlanResult paper = understory::Planner(PlannerParams{}).plan(forest, start, goal);
      if (paper) slower += r.trajectory.duration() >= paper.trajectory.duration() - 1e-9;
    }
    CHECK(successes >= worlds * 9 / 10);
    CHECK(slower >= successes * 9 / 10);
  }
}

TEST_CASE(
    "bounded policy: field_error holds the limit against the true surface of a field that "
    "over-reads",
    "[planner][speed_limit]") {
  // The planner sees the trunks 0.08 m farther than they are (a voxel map measuring to voxel
  // centres). With field_error = 0.08 every sample keeps the limit of the true distance; with
  // field_error = 0 the same plans exceed it (the control that shows the test can fail).
  const double over_read = 0.08;
  auto worst_true_ratio = [&](double field_error) {
    PlannerParams params = bounded();
    params.speed_limit.field_error = field_error;
    params.speed_limit.speed_margin = 0.0;  // only field_error stands between plan and truth
    const understory::SpeedLimit<double> limit = params.resolved_speed_limit();
    understory::Planner planner(params);
    double worst = 0.0;
    // Gates whose centre is 0.55-0.65 m from both surfaces, where the profile is steep.
    for (double half_gap : {0.7, 0.75, 0.8}) {
      const Gate truth{half_gap};
      auto seen = [&](const Eigen::Vector3d& p, Eigen::Vector3d* g) {
        return truth(p, g) + over_read;
      };
      const PlanResult r = planner.plan(seen, State<double>{}, Eigen::Vector3d(7.0, 0.0, 0.0));
      INFO("half gap " << half_gap << ": " << r.message);
      REQUIRE(r);
      for (double t = 0.0; t <= r.trajectory.duration(); t += 0.01) {
        const double v = r.trajectory.velocity(t).norm();
        worst = std::max(worst, v / limit(truth(r.trajectory.position(t), nullptr)));
      }
    }
    return worst;
  };
  const double with_error = worst_true_ratio(over_read), without = worst_true_ratio(0.0);
  INFO("worst |v| / v_limit(d_true): " << with_error << " with field_error, " << without
                                       << " without");
  CHECK(with_error <= 1.05);
  CHECK(without > 1.05);
  PlannerParams p = bounded();
  p.speed_limit.field_error = -0.1;
  CHECK(understory::Planner::check_params(p).find("field_error") != std::string::npos);
}

TEST_CASE("bounded policy: a limit it does not meet is speed_limit_exceeded, not a success",
          "[planner][speed_limit]") {
  // Towards a trunk 1.5 m ahead that the straight path passes at 0.35 m, where the limit is
  // 0.1 m/s (v_near 0.1 m/s out to d_near 0.9 m). At 1 m/s the unpreconditioned back end finds
  // no plan within the limit (the braking allowance, 0.5 a_max = 1 m/s^2 from a = 0, cannot be
  // kept on its path, and the time stretches only delay the braking); the preconditioned one
  // swerves to y = -0.87 m, outside the slow zone, and that plan passes the post-check: a
  // success, its bound checked here again. At 1.5 m/s neither passes (measured in session 9:
  // speed_limit_exceeded from 1.25 to 2 m/s with both back ends).
  PlannerParams params = bounded();
  params.speed_limit.v_near = 0.1;
  params.speed_limit.d_near = 0.9;
  State<double> start;
  start.position = Eigen::Vector3d(1.5, 0.0, 0.0);
  start.velocity = Eigen::Vector3d(1.0, 0.0, 0.0);
  const Eigen::Vector3d goal(8.0, 0.0, 0.0);
  for (bool precondition : {false, true}) {
    INFO("precondition_back_end " << precondition);
    params.precondition_back_end = precondition;
    const PlanResult r = understory::Planner(params).plan(OneTrunk{0.5}, start, goal);
    INFO(r.message);
    if (!precondition) {
      CHECK(r.status == Status::speed_limit_exceeded);
      CHECK(r.message.find("v_limit") != std::string::npos);
      CHECK_FALSE(r.trajectory.valid());
      continue;
    }
    REQUIRE(r);
    TrajectoryCheckParams c;
    c.speed_limit = params.checked_speed_limit();
    c.start_speed = start.velocity.norm();
    c.braking_deceleration = 0.5 * params.a_max;
    c.limit_tolerance = params.limit_tolerance;
    c.check_step = 0.002;
    const TrajectoryCheck check = check_trajectory(OneTrunk{0.5}, r.trajectory, c);
    CHECK(check.passed());
    CHECK(check.max_speed_limit_ratio <= 1.0 + params.limit_tolerance);
  }
  start.velocity = Eigen::Vector3d(1.5, 0.0, 0.0);
  for (bool precondition : {false, true}) {
    INFO("precondition_back_end " << precondition);
    params.precondition_back_end = precondition;
    const PlanResult r = understory::Planner(params).plan(OneTrunk{0.5}, start, goal);
    INFO(r.message);
    CHECK(r.status == Status::speed_limit_exceeded);
    CHECK(r.message.find("v_limit") != std::string::npos);
    CHECK_FALSE(r.trajectory.valid());
  }
  // The paper policy flies it.
  CHECK(understory::Planner(PlannerParams{}).plan(OneTrunk{0.5}, start, goal));
}

TEST_CASE("bounded policy: bad speed-limit parameters are named", "[planner][speed_limit]") {
  PlannerParams p = bounded();
  p.speed_limit.v_near = 3.0;
  CHECK(understory::Planner::check_params(p).find("v_near") != std::string::npos);
  p = bounded();
  p.speed_limit.exposure_s = std::nan("");
  CHECK(understory::Planner::parameter_status(p) == Status::non_finite_input);
  p = bounded();
  p.weights.speed_limit = -1.0;
  CHECK(understory::Planner::check_params(p).find("speed_limit") != std::string::npos);
  const PlanResult r =
      understory::Planner(p).plan(OneTrunk{}, State<double>{}, Eigen::Vector3d(1, 0, 0));
  CHECK(r.status == Status::invalid_parameters);
  p.speed_policy = SpeedPolicy::paper;  // the paper policy does not read them
  CHECK(understory::Planner::check_params(p).empty());
}
