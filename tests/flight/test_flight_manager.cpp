#include <catch2/catch.hpp>

#include <cmath>
#include <functional>
#include <limits>
#include <vector>

#include "understory/field/cylinder_forest.hpp"
#include "understory/field/voxel_esdf.hpp"
#include "understory/flight/flight_manager.hpp"
#include "understory/flight/setpoint.hpp"

using namespace understory;

namespace {

Trunk<double> trunk(double x, double y) {
  Trunk<double> t;
  t.center = Eigen::Vector2d(x, y);
  t.radius = 0.15;
  t.base = -5.0;
  t.top = 20.0;
  return t;
}

// A closed loop with perfect tracking: the odometry is the last setpoint. The manager steps at
// 10 Hz, setpoints are drawn at 100 Hz. `field_at(t)` gives the world the map shows at t.
struct Loop {
  FlightManager manager;
  SetpointStream stream;
  std::vector<Setpoint> setpoints;
  std::vector<CycleReport> reports;
  // Largest setpoint step between consecutive samples (m, m/s, rad).
  double max_position_step = 0, max_velocity_step = 0, max_yaw_step = 0;
  Odometry odometry;
  double clock = 0.0;  ///< s, where the next run() starts

  explicit Loop(const FlightManagerParams& p, Eigen::Vector3d start = Eigen::Vector3d(0, 0, 1))
      : manager(p), stream(SetpointStreamParams{}, 0.0, 0.0) {
    odometry.position = start;
  }

  template <typename FieldAt>
  void run(double duration, FieldAt field_at) {
    const int cycles = static_cast<int>(std::lround(duration / 0.1));
    const double t0 = clock;
    clock += 0.1 * cycles;
    for (int c = 0; c < cycles; ++c) {
      const double now = t0 + 0.1 * c;
      reports.push_back(manager.step(now, odometry, field_at(now)));
      for (int k = 0; k < 10; ++k) {
        const Setpoint s = stream.next(manager);
        if (!setpoints.empty()) {
          const Setpoint& b = setpoints.back();
          max_position_step = std::max(max_position_step, (s.position - b.position).norm());
          max_velocity_step = std::max(max_velocity_step, (s.velocity - b.velocity).norm());
          max_yaw_step = std::max(max_yaw_step, std::abs(wrap_angle(s.yaw - b.yaw)));
        }
        setpoints.push_back(s);
        odometry.position = s.position;
        odometry.velocity = s.velocity;
        odometry.acceleration = s.acceleration;
        odometry.yaw = s.yaw;
      }
    }
  }
  template <typename Field>
  double min_clearance(const Field& field) const {
    double d = 1e9;
    for (const auto& s : setpoints) d = std::min(d, field(s.position, nullptr));
    return d;
  }
  double max_speed() const {
    double v = 0;
    for (const auto& s : setpoints) v = std::max(v, s.velocity.norm());
    return v;
  }
};

FlightManagerParams manager_params() {
  FlightManagerParams p;
  p.late_by_wall_clock = false;  // deterministic under load and sanitizers
  return p;
}

}  // namespace

TEST_CASE("the manager flies to a goal among trunks with a verified stop at every cycle",
          "[flight][manager]") {
  const CylinderForest<double> forest({trunk(4.0, 0.2), trunk(7.0, -0.4), trunk(9.5, 0.6)});
  Loop loop(manager_params());
  loop.manager.set_goal(Eigen::Vector3d(14.0, 0.0, 1.0));
  loop.run(14.0, [&](double) -> const CylinderForest<double>& { return forest; });
  const CycleCounts& n = loop.manager.counts();
  CHECK(loop.manager.goal_reached(14.0));
  CHECK(n.stop_guarantee_violations == 0);
  CHECK(n.planned > 20);
  CHECK(n.kept > 0);  // at the goal nothing is planned
  CHECK(n.cycles == n.planned + n.kept + n.late + n.failed + n.stopping);
  for (const auto& r : loop.reports) CHECK(r.stop_verified);
  CHECK(loop.min_clearance(forest) >= 0.2);
  // Continuity at 100 Hz: no step above what 2 m/s and the stop's 6 m/s^2 allow in 10 ms.
  CHECK(loop.max_position_step <= 2.0 * 1.05 * 0.01 + 1e-9);
  CHECK(loop.max_velocity_step <= 6.0 * 0.01 + 1e-9);
  CHECK(loop.max_yaw_step <= 1.5 * 0.01 + 1e-12);
  CHECK(loop.max_speed() <= 2.0 * 1.05);
}

TEST_CASE("each plan starts from the committed reference at now + latency, exactly",
          "[flight][manager]") {
  FlightManagerParams p = manager_params();
  p.latency_s = 0.08;
  FlightManager m(p);
  m.set_goal(Eigen::Vector3d(20.0, 2.0, 1.0));
  const CylinderForest<double> empty({trunk(50.0, 50.0)});
  Odometry o;
  o.position << 0.0, 0.0, 1.0;
  int checked = 0;
  for (int c = 0; c < 40; ++c) {
    const double now = 0.1 * c;
    const Kinematics before = m.has_trajectory() ? m.at(now + p.latency_s) : Kinematics{};
    const CycleReport r = m.step(now, o, empty);
    if (c > 0 && r.outcome == CycleOutcome::planned) {
      const TimedTrajectory& plan = m.committed().plan;
      CHECK(plan.start_time == now + p.latency_s);
      const Kinematics start = plan.at(plan.start_time);
      CHECK((start.position - before.position).norm() < 1e-9);
      CHECK((start.velocity - before.velocity).norm() < 1e-9);
      CHECK((start.acceleration - before.acceleration).norm() < 1e-9);
      // The stitched trajectory: the old one before t_r, the new one from t_r.
      CHECK((m.at(now + p.latency_s).position - start.position).norm() < 1e-9);
      ++checked;
    }
    const Kinematics k = m.at(now + 0.1);
    o.position = k.position;
    o.velocity = k.velocity;
  }
  CHECK(checked > 30);
}

TEST_CASE("three failed plans in a row at speed: the drone brakes on its stop, then resumes",
          "[flight][manager][fault]") {
  const CylinderForest<double> forest({trunk(6.0, 0.3)});
  Loop loop(manager_params());
  loop.manager.set_goal(Eigen::Vector3d(16.0, 0.0, 1.0));
  int failing = 0;
  loop.manager.set_plan_hook([&](double now, PlanResult& r, double&) {
    if (now > 2.45 && failing < 3) {  // at cruise speed, before the trunk
      ++failing;
      r.status = Status::optimization_failed;
      r.trajectory = UniformBSpline<double, 3>();
    }
  });
  loop.run(20.0, [&](double) -> const CylinderForest<double>& { return forest; });
  const CycleCounts& n = loop.manager.counts();
  CHECK(failing == 3);
  CHECK(n.failed == 3);
  CHECK(n.stop_guarantee_violations == 0);
  CHECK(loop.manager.goal_reached(20.0));
  CHECK(loop.min_clearance(forest) >= 0.2);
  // The failures at 2.5, 2.6, 2.7 s leave the drone on the stop held since 2.4 s, which
  // branches at 2.6 s; the plan of 2.8 s takes over at 2.9 s. In between it brakes.
  auto speed_at = [&](double t) {
    for (const auto& s : loop.setpoints)
      if (s.t >= t - 1e-9) return s.velocity.norm();
    return -1.0;
  };
  CHECK(speed_at(2.9) < speed_at(2.6) - 0.3);
  // (after the first 0.05 s, in which the jerk-limited ramp takes the acceleration below 0)
  for (double t = 2.65; t < 2.89; t += 0.01) CHECK(speed_at(t + 0.01) <= speed_at(t) + 1e-12);
  CHECK(loop.max_velocity_step <= 6.0 * 0.01 + 1e-9);
  CHECK(loop.max_position_step <= 2.0 * 1.05 * 0.01 + 1e-9);
}

TEST_CASE("failing for ever: the drone comes to rest on its verified stop and stays there",
          "[flight][manager][fault]") {
  const CylinderForest<double> forest({trunk(5.0, 0.0)});
  Loop loop(manager_params());  // lateness by the hook's duration, not the wall clock
  loop.manager.set_goal(Eigen::Vector3d(12.0, 0.0, 1.0));
  loop.manager.set_plan_hook([&](double now, PlanResult&, double& elapsed) {
    if (now > 1.95) elapsed = 1.0;  // every plan from here on "takes" 1 s: late
  });
  loop.run(6.0, [&](double) -> const CylinderForest<double>& { return forest; });
  const CycleCounts& n = loop.manager.counts();
  CHECK(n.late >= 35);
  CHECK(n.stop_guarantee_violations == 0);
  const Setpoint& last = loop.setpoints.back();
  CHECK(last.velocity.norm() == 0.0);
  CHECK(last.acceleration.norm() == 0.0);
  CHECK(loop.min_clearance(forest) >= 0.2);
}

TEST_CASE("a trunk that appears ahead: swerve, or stop on the trajectory, never a collision",
          "[flight][manager][fault]") {
  // Cruising along y = 0 at about 1.8 m/s; at t = 3 s a trunk appears with its surface 2 m
  // (beyond the held stop: the next plan goes round it) or 1.1 m (on the held stop: a harder
  // stop is needed at once) ahead of the drone.
  for (double ahead : {2.0, 1.1}) {
    const CylinderForest<double> before({trunk(50.0, 50.0)});
    Loop loop(manager_params());
    loop.manager.set_goal(Eigen::Vector3d(20.0, 0.0, 1.0));
    CylinderForest<double> after({trunk(50.0, 50.0)});
    bool placed = false;
    loop.run(16.0, [&](double now) -> const CylinderForest<double>& {
      if (now < 3.0) return before;
      if (!placed) {
        placed = true;
        const Eigen::Vector3d p = loop.odometry.position;
        after = CylinderForest<double>({trunk(p.x() + ahead + 0.15, p.y())});
      }
      return after;
    });
    INFO("surface " << ahead << " m ahead");
    REQUIRE(placed);
    const CycleCounts& n = loop.manager.counts();
    CHECK(n.stop_guarantee_violations == 0);
    CHECK(loop.min_clearance(after) >= 0.2);
    bool unsafe_seen = false;
    for (const auto& r : loop.reports) unsafe_seen = unsafe_seen || !r.committed_safe;
    CHECK(unsafe_seen == (ahead < 1.5));
    CHECK(loop.manager.goal_reached(16.0));
    CHECK(loop.max_velocity_step <= 6.0 * 0.01 + 1e-9);
  }
}

TEST_CASE(
    "checks that skip the samples a speed bound certifies: every report and setpoint the same",
    "[flight][manager]") {
  // FlightManagerParams::evaluate_all_samples false (the default) and true through the same
  // flight, in which a trunk appears on the held stop (re-checks that fail, a fresh stop,
  // plans round it): the same cycles, and the same setpoints bit for bit.
  Trunk<double> appears = trunk(50.0, 50.0);
  const CylinderForest<double> before({trunk(50.0, 50.0)});
  std::vector<std::vector<CycleReport>> reports;
  std::vector<std::vector<Setpoint>> setpoints;
  for (const bool all : {false, true}) {
    FlightManagerParams p = manager_params();
    p.evaluate_all_samples = all;
    Loop loop(p);
    loop.manager.set_goal(Eigen::Vector3d(20.0, 0.0, 1.0));
    CylinderForest<double> after({trunk(50.0, 50.0)});
    loop.run(16.0, [&](double now) -> const CylinderForest<double>& {
      if (now < 3.0) return before;
      if (!all && appears.center.x() == 50.0) {
        const Eigen::Vector3d o = loop.odometry.position;
        appears = trunk(o.x() + 1.25, o.y());
      }
      after = CylinderForest<double>({appears});
      return after;
    });
    reports.push_back(loop.reports);
    setpoints.push_back(loop.setpoints);
  }
  REQUIRE(reports[0].size() == reports[1].size());
  int unsafe = 0;
  for (std::size_t i = 0; i < reports[0].size(); ++i) {
    const CycleReport &a = reports[0][i], &b = reports[1][i];
    INFO("cycle " << i);
    CHECK(a.outcome == b.outcome);
    CHECK(a.committed_safe == b.committed_safe);
    CHECK(a.stop_verified == b.stop_verified);
    CHECK(a.braking == b.braking);
    CHECK(a.plan_status == b.plan_status);
    CHECK(a.stop_status == b.stop_status);
    CHECK(a.message == b.message);
    unsafe += !a.committed_safe;
  }
  CHECK(unsafe >= 1);
  REQUIRE(setpoints[0].size() == setpoints[1].size());
  for (std::size_t i = 0; i < setpoints[0].size(); ++i) {
    CHECK(setpoints[0][i].position == setpoints[1][i].position);
    CHECK(setpoints[0][i].velocity == setpoints[1][i].velocity);
  }
}

TEST_CASE(
    "a hovering drone the map puts inside an obstacle backs out and says so; it returns "
    "to the goal once the map clears",
    "[flight][manager]") {
  // At rest at the goal, the map marks the 3 x 3 x 3 voxels around the drone occupied (a
  // phantom: noise, or a voxel the vehicle fills). The drone is then 0.2 m inside (the
  // distance's gradient is 0 at the centre): every plan is start_in_collision, and the stop
  // from rest is repaired to back out along the gradient of its targets (docs/flight.md, "The
  // stop"). Those cycles report no verified stop (they count as violations: the manager holds
  // none while inside), and nothing jumps; once out, it plans again with verified stops.
  // When the map clears it flies back to the goal.
  VoxelEsdf<double>::Params mp;
  mp.origin = Eigen::Vector3d(-2.05, -5.05, -1.05);  // a voxel centre at the goal
  mp.size = Eigen::Vector3i(100, 100, 40);
  const VoxelEsdf<double> empty(mp);
  VoxelEsdf<double> phantom(mp);
  const Eigen::Vector3d goal(4.0, 0.0, 1.0);
  Eigen::Vector3i v;
  REQUIRE(phantom.voxel_of(goal, v));
  for (int i = -1; i <= 1; ++i)
    for (int j = -1; j <= 1; ++j)
      for (int k = -1; k <= 1; ++k) phantom.set_occupied(v + Eigen::Vector3i(i, j, k));
  phantom.update();
  REQUIRE(phantom(goal, nullptr) < 0.0);
  Loop loop(manager_params());
  loop.manager.set_goal(goal);
  loop.run(8.0, [&](double) -> const VoxelEsdf<double>& { return empty; });
  REQUIRE(loop.manager.goal_reached(loop.clock));
  const std::size_t first = loop.reports.size();
  loop.run(3.0, [&](double) -> const VoxelEsdf<double>& { return phantom; });
  const CycleReport& hit = loop.reports[first];
  CHECK(hit.outcome == CycleOutcome::stopping);
  CHECK(!hit.committed_safe);
  CHECK(!hit.stop_verified);
  CHECK(hit.plan_status == Status::start_in_collision);
  int unverified = 0;
  for (std::size_t i = first; i < loop.reports.size(); ++i)
    unverified += !loop.reports[i].stop_verified;
  CHECK(unverified >= 1);
  CHECK(unverified <= 10);  // backed out within a second
  CHECK(loop.reports.back().stop_verified);
  CHECK(phantom(loop.odometry.position, nullptr) >= 0.2);  // out of it by the drone radius
  CHECK(loop.manager.counts().invalid_calls == 0);
  CHECK(loop.max_velocity_step <= 6.0 * 0.01 + 1e-9);  // within the stop's |a| bound
  loop.run(5.0, [&](double) -> const VoxelEsdf<double>& { return empty; });
  CHECK(loop.manager.goal_reached(loop.clock));
  for (const auto& s : loop.setpoints) CHECK(s.position.allFinite());
}

TEST_CASE("waypoints are flown in order", "[flight][manager]") {
  const CylinderForest<double> empty({trunk(50.0, 50.0)});
  Loop loop(manager_params());
  loop.manager.set_waypoints(
      {Eigen::Vector3d(5, 0, 1), Eigen::Vector3d(5, 5, 1.5), Eigen::Vector3d(0, 5, 1)});
  loop.run(20.0, [&](double) -> const CylinderForest<double>& { return empty; });
  CHECK(loop.manager.waypoint_index() == 2);
  CHECK(loop.manager.goal_reached(20.0));
  double near_second = 1e9;
  for (const auto& s : loop.setpoints)
    near_second = std::min(near_second, (s.position - Eigen::Vector3d(5, 5, 1.5)).norm());
  CHECK(near_second <= 1.0);
  CHECK(loop.manager.counts().stop_guarantee_violations == 0);
}

TEST_CASE("a waypoint path is flown through: no plan stops before the final goal",
          "[flight][manager]") {
  // Points 2 m apart at a height that follows a hill (as the simulation's terrain waypoints
  // do): as goals, each plan would end at rest at the next one, 2 m ahead.
  const CylinderForest<double> empty({trunk(50.0, 50.0)});
  std::vector<Eigen::Vector3d> path;
  for (int k = 1; k <= 10; ++k) path.emplace_back(2.0 * k, 0.0, 1.0 + 1.5 * std::sin(0.25 * k));
  for (const bool follow : {false, true}) {
    FlightManagerParams p = manager_params();
    p.follow_waypoint_path = follow;
    Loop loop(p);
    loop.manager.set_waypoints(path);
    // Every committed plan that is its own stop (ends at rest) must end at the final goal.
    int early_stops = 0;
    for (int c = 0; c < 300 && !loop.manager.goal_reached(loop.clock); ++c) {
      loop.run(0.1, [&](double) -> const CylinderForest<double>& { return empty; });
      const CommittedTrajectory& t = loop.manager.committed();
      if (t.plan.valid() && t.branch_time == std::numeric_limits<double>::infinity() &&
          (t.plan.at(t.plan.end_time()).position - path.back()).norm() > 1e-6)
        ++early_stops;
    }
    double cruise = 1e9;  // slowest setpoint away from the start and the goal
    for (const auto& s : loop.setpoints)
      if (s.position.x() > 4.0 && s.position.x() < 16.0)
        cruise = std::min(cruise, s.velocity.norm());
    CAPTURE(follow, early_stops, cruise);
    if (follow) {
      CHECK(early_stops == 0);
      CHECK(cruise >= 1.5);  // S_max 2 m/s
      CHECK(loop.manager.waypoint_index() == path.size() - 1);
      CHECK(loop.manager.counts().stop_guarantee_violations == 0);
      // The flown height stays near the path's: aiming at the point a horizon L = 7.1 m
      // ahead, it cuts a bend of curvature c by about c L^2 / 2 (pure pursuit's offset), here
      // c <= 1.5 * 0.125^2 = 0.0234 1/m, i.e. 0.59 m; a plan that stopped at every waypoint
      // would follow it closer, but brake every 2 m.
      double off = 0;
      for (const auto& s : loop.setpoints) {
        const double k = s.position.x() / 2.0;
        if (k >= 1.0)
          off = std::max(off, std::abs(s.position.z() - (1.0 + 1.5 * std::sin(0.25 * k))));
      }
      CHECK(off <= 0.0234 * 7.1 * 7.1 / 2.0);
    } else {
      CHECK(early_stops > 0);  // the old behaviour, kept as the default
    }
  }
}

TEST_CASE("bad input to the manager is refused with a named status", "[flight][manager]") {
  const CylinderForest<double> empty({trunk(50.0, 50.0)});
  FlightManager m(manager_params());
  Odometry o;
  CycleReport r = m.step(0.0, o, empty);
  CHECK(r.plan_status == Status::invalid_parameters);  // no goal
  CHECK_FALSE(r.message.empty());
  m.set_goal(Eigen::Vector3d(3, 0, 0));
  o.velocity.x() = std::nan("");
  r = m.step(0.0, o, empty);
  CHECK(r.plan_status == Status::non_finite_input);
  CHECK_FALSE(m.has_trajectory());
  o.velocity.x() = 0.0;
  CHECK(m.step(1.0, o, empty).outcome == CycleOutcome::planned);
  CHECK(m.step(0.5, o, empty).plan_status == Status::invalid_parameters);  // time went back
  CHECK(m.counts().invalid_calls == 2);  // set_goal reset the counts after the first
  FlightManagerParams bad = manager_params();
  bad.switch_delay_s = 1.0;  // above the latency
  FlightManager b(bad);
  CHECK_FALSE(b.valid());
  b.set_goal(Eigen::Vector3d(3, 0, 0));
  CHECK(b.step(0.0, o, empty).plan_status == Status::invalid_parameters);
  bad = manager_params();
  bad.planner.dt = std::nan("");
  CHECK(FlightManager(bad).message().find("planner") == 0);
}

TEST_CASE("a plan that runs out of its time budget is late: the drone brakes on its stop",
          "[flight][manager][fault]") {
  const CylinderForest<double> forest({trunk(50.0, 50.0)});
  Loop loop(manager_params());
  loop.manager.set_goal(Eigen::Vector3d(12.0, 0.0, 1.0));
  // From 2 s on, at cruise speed, the planner gets a budget that every plan() overruns at
  // once: it returns deadline_exceeded (issue 15's time_budget), which the manager must
  // count as late, not failed.
  loop.manager.set_plan_hook([&](double now, PlanResult&, double&) {
    if (now > 1.95 && loop.manager.planner().params().time_budget > 1e-9) {
      PlannerParams tight = loop.manager.planner().params();
      tight.time_budget = 1e-9;
      loop.manager.planner().set_params(tight);
    }
  });
  loop.run(4.0, [&](double) -> const CylinderForest<double>& { return forest; });
  const CycleCounts& n = loop.manager.counts();
  int deadline_cycles = 0;
  for (const auto& r : loop.reports) {
    if (r.plan_status != Status::deadline_exceeded) continue;
    ++deadline_cycles;
    CHECK(r.outcome == CycleOutcome::late);
  }
  CHECK(deadline_cycles >= 15);
  CHECK(n.late == deadline_cycles);
  CHECK(n.failed == 0);
  CHECK(n.stop_guarantee_violations == 0);
  const Setpoint& last = loop.setpoints.back();
  CHECK(last.velocity.norm() == 0.0);
  CHECK(loop.max_velocity_step <= 6.0 * 0.01 + 1e-9);
}
