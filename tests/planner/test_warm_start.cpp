// PlannerParams::warm_start: a replanning loop that plans from its own trajectory starts each
// optimisation from the previous plan's remainder (planner/planner.hpp, warm_start_targets).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "random_trunks.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/planner/planner.hpp"

#include "../fuzz/plan_invariants.hpp"

using understory::Planner;
using understory::PlannerParams;
using understory::PlanResult;
using understory::State;
using understory::Status;
using understory::Trunk;
using understory::WarmStart;

namespace {

// Independent exact clearance: brute force over every trunk (vertical cylinder, capped at
// base/top), not CylinderForest's; no ground.
double exact_clearance(const std::vector<Trunk<double>>& trunks, const Eigen::Vector3d& p) {
  return understory_test::exact_world_clearance(trunks, std::nullopt, p);
}

State<double> state_at(const PlanResult& r, double t) {
  State<double> s;
  s.position = r.trajectory.position(t);
  s.velocity = r.trajectory.velocity(t);
  s.acceleration = r.trajectory.acceleration(t);
  return s;
}

bool same_plan(const PlanResult& a, const PlanResult& b) {
  return a.status == b.status && a.trajectory.dt() == b.trajectory.dt() &&
         a.trajectory.control_points() == b.trajectory.control_points() &&
         a.solver_evaluations == b.solver_evaluations;
}

}  // namespace

TEST_CASE(
    "warm start: a replanning loop flies safe plans from the previous one, with fewer "
    "cost evaluations",
    "[planner][warm_start]") {
  std::mt19937_64 rng(20261224);
  PlannerParams params;
  params.warm_start = true;
  PlannerParams cold_params = params;
  cold_params.warm_start = false;
  const double cycle = 0.1;  // s, FlightManager's default cycle_period_s
  int plans = 0, seeded = 0, fell_back = 0, none = 0;
  long warm_evaluations = 0, cold_evaluations = 0;  // over the seeded plans
  for (int w = 0; w < 12; ++w) {
    State<double> start;
    start.position = Eigen::Vector3d(0.0, 0.0, 1.0);
    const Eigen::Vector3d goal(20.0, 0.0, 1.0);
    const auto trunks =
        understory_test::random_trunks(rng, 900.0 + 50.0 * w, -3.0, 24.0, {start.position});
    const understory::CylinderForest<double> forest(trunks);
    Planner warm(params), cold(cold_params);
    double t = 0.0;
    for (int c = 0; c < 25; ++c, t += cycle) {
      const PlanResult r = warm.plan(forest, start, goal, t);
      const PlanResult reference = cold.plan(forest, start, goal, t);
      ++plans;
      INFO("world " << w << " cycle " << c << " status " << understory::to_string(r.status));
      REQUIRE(reference.warm_start == WarmStart::none);
      if (c == 0) REQUIRE(r.warm_start == WarmStart::none);
      if (r.warm_start == WarmStart::seeded) {
        ++seeded;
        warm_evaluations += r.solver_evaluations;
        cold_evaluations += reference.solver_evaluations;
        REQUIRE(r.status == Status::success);
      } else {
        // No warm start, or one that failed its post-check: exactly the cold plan.
        fell_back += r.warm_start == WarmStart::fell_back;
        none += r.warm_start == WarmStart::none;
        if (r.warm_start == WarmStart::none) REQUIRE(same_plan(r, reference));
        if (r.warm_start == WarmStart::fell_back) {
          REQUIRE(r.status == reference.status);
          REQUIRE(r.trajectory.control_points() == reference.trajectory.control_points());
          REQUIRE(r.solver_evaluations > reference.solver_evaluations);  // the warm one's too
        }
      }
      if (!r) break;
      // Every success, warm or not, is continuous with its start, clear and within limits.
      REQUIRE((r.trajectory.position(0.0) - start.position).norm() < 1e-9);
      REQUIRE((r.trajectory.velocity(0.0) - start.velocity).norm() < 1e-9);
      REQUIRE((r.trajectory.acceleration(0.0) - start.acceleration).norm() < 1e-9);
      for (double s = 0.0; s <= r.trajectory.duration(); s += 0.002)
        REQUIRE(exact_clearance(trunks, r.trajectory.position(s)) >= params.drone_radius);
      for (double s = 0.0; s <= r.trajectory.duration(); s += 0.01) {
        REQUIRE(r.trajectory.velocity(s).norm() <=
                std::max(params.v_max, start.velocity.norm()) * 1.05 + 1e-9);
        REQUIRE(r.trajectory.acceleration(s).norm() <=
                std::max(params.a_max, start.acceleration.norm()) * 1.05 + 1e-9);
      }
      start = state_at(r, cycle);
    }
  }
  std::printf(
      "warm start: %d plans, %d seeded, %d fell back, %d cold; evaluations of the "
      "seeded plans %ld (cold %ld)\n",
      plans, seeded, fell_back, none, warm_evaluations, cold_evaluations);
  CHECK(seeded >= plans / 2);  // the loop plans from its own trajectory
  CHECK(warm_evaluations < 0.8 * cold_evaluations);
}

TEST_CASE("warm start applies only where the start lies on the previous plan at start_time",
          "[planner][warm_start]") {
  const std::vector<Trunk<double>> trunks = {{Eigen::Vector2d(4.0, 0.3), 0.2, -2.0, 10.0},
                                             {Eigen::Vector2d(6.5, -0.6), 0.15, -2.0, 10.0}};
  const understory::CylinderForest<double> forest(trunks);
  PlannerParams params;
  params.warm_start = true;
  params.warm_start_cold_plans = 0;  // the rest after a cold plan: its own test below
  Planner planner(params);
  State<double> start;
  start.position = Eigen::Vector3d(0.0, 0.0, 1.0);
  const Eigen::Vector3d goal(9.0, 0.0, 1.0);
  const double t0 = 5.0;  // s, any time base
  const PlanResult first = planner.plan(forest, start, goal, t0);
  REQUIRE(first.status == Status::success);
  REQUIRE(first.warm_start == WarmStart::none);
  const double T = first.trajectory.duration();

  SECTION("on it: seeded") {
    const PlanResult r = planner.plan(forest, state_at(first, 0.3), goal, t0 + 0.3);
    REQUIRE(r.status == Status::success);
    CHECK(r.warm_start == WarmStart::seeded);
  }
  SECTION("half a metre off it: cold") {
    State<double> off = state_at(first, 0.3);
    off.position.y() += 0.5;
    CHECK(planner.plan(forest, off, goal, t0 + 0.3).warm_start == WarmStart::none);
  }
  SECTION("before it starts or after it ends: cold") {
    CHECK(planner.plan(forest, start, goal, t0 - 0.1).warm_start == WarmStart::none);
    CHECK(planner.plan(forest, state_at(first, T), goal, t0 + T + 0.1).warm_start ==
          WarmStart::none);
  }
  SECTION("a failed plan leaves the last success as the previous plan") {
    State<double> inside;
    inside.position = Eigen::Vector3d(4.0, 0.3, 1.0);  // in the first trunk
    REQUIRE(planner.plan(forest, inside, goal, t0 + 0.2).status == Status::start_in_collision);
    const PlanResult r = planner.plan(forest, state_at(first, 0.3), goal, t0 + 0.3);
    REQUIRE(r.status == Status::success);
    CHECK(r.warm_start == WarmStart::seeded);
  }
  SECTION("each success replaces the previous plan") {
    State<double> off = state_at(first, 0.3);
    off.position.y() += 0.5;
    const PlanResult second = planner.plan(forest, off, goal, t0 + 0.3);
    REQUIRE(second.status == Status::success);
    REQUIRE(second.warm_start == WarmStart::none);
    const PlanResult third = planner.plan(forest, state_at(second, 0.3), goal, t0 + 0.6);
    REQUIRE(third.status == Status::success);
    CHECK(third.warm_start == WarmStart::seeded);
    // The first plan is no longer the previous one: 0.5 m off the third there.
    CHECK(planner.plan(forest, state_at(first, 0.9), goal, t0 + 0.9).warm_start == WarmStart::none);
  }
  SECTION("off: never seeded") {
    PlannerParams off = params;
    off.warm_start = false;
    planner.set_params(off);
    CHECK(planner.plan(forest, state_at(first, 0.3), goal, t0 + 0.3).warm_start == WarmStart::none);
  }
}

TEST_CASE(
    "warm start: a trunk newly on the previous plan is flown round or planned cold, "
    "exactly as without the warm start",
    "[planner][warm_start]") {
  PlannerParams params;
  params.warm_start = true;
  PlannerParams cold_params = params;
  cold_params.warm_start = false;
  State<double> start;
  start.position = Eigen::Vector3d(0.0, 0.0, 1.0);
  const Eigen::Vector3d goal(20.0, 0.0, 1.0);
  const understory::CylinderForest<double> open_field(std::vector<Trunk<double>>{});
  int seeded = 0, fell_back = 0;
  // A trunk appears on the remainder of the previous plan (a map update between cycles), at
  // several places along it.
  for (double fraction = 0.2; fraction < 0.95; fraction += 0.05) {
    Planner planner(params);
    const PlanResult first = planner.plan(open_field, start, goal, 0.0);
    REQUIRE(first.status == Status::success);
    const double T = first.trajectory.duration();
    const Eigen::Vector3d at = first.trajectory.position(fraction * T);
    const std::vector<Trunk<double>> trunks = {{at.head<2>(), 0.3, -2.0, 10.0}};
    const understory::CylinderForest<double> blocked(trunks);
    const State<double> next = state_at(first, 0.1);
    const PlanResult r = planner.plan(blocked, next, goal, 0.1);
    const PlanResult reference = Planner(cold_params).plan(blocked, next, goal, 0.1);
    INFO("trunk at " << fraction << " of the previous plan: " << understory::to_string(r.status));
    if (r.warm_start == WarmStart::seeded) {
      ++seeded;
      REQUIRE(r.status == Status::success);
      for (double s = 0.0; s <= r.trajectory.duration(); s += 0.002)
        REQUIRE(exact_clearance(trunks, r.trajectory.position(s)) >= params.drone_radius);
    } else {
      fell_back += r.warm_start == WarmStart::fell_back;
      REQUIRE(r.status == reference.status);
      REQUIRE(r.trajectory.control_points() == reference.trajectory.control_points());
      REQUIRE(r.trajectory.dt() == reference.trajectory.dt());
    }
  }
  std::printf("warm start, a trunk on the previous plan: %d seeded, %d fell back\n", seeded,
              fell_back);
  CHECK(fell_back > 0);  // the fallback's identity above was exercised
}

TEST_CASE(
    "warm start: after a plan that did not continue the previous one, "
    "warm_start_cold_plans plans start cold",
    "[planner][warm_start]") {
  const std::vector<Trunk<double>> trunks = {{Eigen::Vector2d(4.0, 0.3), 0.2, -2.0, 10.0}};
  const understory::CylinderForest<double> forest(trunks);
  State<double> start;
  start.position = Eigen::Vector3d(0.0, 0.0, 1.0);
  const Eigen::Vector3d goal(20.0, 0.0, 1.0);
  for (const int rest : {0, 1, 3}) {
    PlannerParams params;
    params.warm_start = true;
    params.warm_start_cold_plans = rest;
    Planner planner(params);
    PlanResult r = planner.plan(forest, start, goal, 0.0);
    REQUIRE(r.status == Status::success);
    // Half a metre off the plan: not a continuation, so the next `rest` plans start cold
    // even on the newest plan.
    State<double> off = state_at(r, 0.1);
    off.position.y() += 0.5;
    r = planner.plan(forest, off, goal, 0.1);
    REQUIRE(r.status == Status::success);
    REQUIRE(r.warm_start == WarmStart::none);
    double t = 0.1;
    for (int k = 0; k < rest; ++k) {
      const State<double> on = state_at(r, 0.1);
      t += 0.1;
      r = planner.plan(forest, on, goal, t);
      INFO("rest " << rest << ", plan " << k);
      REQUIRE(r.status == Status::success);
      CHECK(r.warm_start == WarmStart::none);
    }
    r = planner.plan(forest, state_at(r, 0.1), goal, t + 0.1);
    REQUIRE(r.status == Status::success);
    CHECK(r.warm_start == WarmStart::seeded);
  }
}

TEST_CASE("warm start: warm_start_cold_plans out of range is invalid_parameters",
          "[planner][warm_start]") {
  for (const int bad : {-1, 1000001}) {
    PlannerParams params;
    params.warm_start_cold_plans = bad;
    const understory::CylinderForest<double> open_field(std::vector<Trunk<double>>{});
    State<double> start;
    const PlanResult r = Planner(params).plan(open_field, start, Eigen::Vector3d(5, 0, 0));
    CHECK(r.status == Status::invalid_parameters);
    CHECK(r.message.find("warm_start_cold_plans") != std::string::npos);
  }
}
