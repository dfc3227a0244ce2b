// Planner with a time-aware field (docs/moving_obstacles.md): a cube crossing the straight
// line at the moment the straight-line plan would be there is avoided, checked by an
// independent brute-force distance along the returned trajectory at 2 ms steps; a static field
// behind DynamicField gives the bit-identical trajectory.

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "understory/field/cylinder_forest.hpp"
#include "understory/field/moving_obstacles.hpp"
#include "understory/planner/planner.hpp"

using understory::DynamicField;
using understory::MovingObstacle;
using understory::Planner;
using understory::PlannerParams;
using understory::PlanResult;
using understory::State;
using understory::Status;
using Vec = Eigen::Vector3d;

namespace {

// Ground far below: open space.
struct Open {
  double operator()(const Vec& p, Vec* g) const {
    if (g) *g = Vec::UnitZ();
    return p.z() + 20.0;
  }
};

// Independent distance from p to the axis-aligned box (centre c, half extents h): the
// Euclidean distance to the clamped point outside, minus the depth inside. Not the library's
// box_signed_distance.
double brute_box_distance(const Vec& p, const Vec& c, const Vec& h) {
  const Vec lo = c - h, hi = c + h;
  const Vec closest = p.cwiseMax(lo).cwiseMin(hi);
  if (closest != p) return (p - closest).norm();
  double depth = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) depth = std::min({depth, p[k] - lo[k], hi[k] - p[k]});
  return -depth;
}

// The true cube (no inflation) at time t, sampled along the trajectory every 2 ms.
double min_true_clearance(const PlanResult& r, const MovingObstacle<double>& cube) {
  double best = std::numeric_limits<double>::infinity();
  const double duration = r.trajectory.duration();
  const int steps = static_cast<int>(std::ceil(duration / 0.002));
  for (int k = 0; k <= steps; ++k) {
    const double t = std::min(duration, 0.002 * k);
    const Vec c = cube.position + cube.velocity * (r.start_time + t - cube.time);
    best = std::min(best, brute_box_distance(r.trajectory.position(t), c, cube.half_extents));
  }
  return best;
}

// Time (s, trajectory clock) at which the trajectory first reaches x >= x_cross.
double time_at_x(const PlanResult& r, double x_cross) {
  const double duration = r.trajectory.duration();
  for (double t = 0.0; t <= duration; t += 0.002)
    if (r.trajectory.position(t).x() >= x_cross) return t;
  return duration;
}

MovingObstacle<double> cube_crossing(double x_cross, double field_time, double speed) {
  MovingObstacle<double> o;
  o.position = Vec(x_cross, 0.0, 1.0);  // on the straight line at field_time
  o.velocity = Vec(0.0, speed, 0.0);
  o.half_extents = Vec::Constant(0.25);  // the paper's 0.5 m cube
  o.time = field_time;
  return o;
}

}  // namespace

TEST_CASE("planner: a cube crossing the straight line at the wrong moment is avoided",
          "[planner][time]") {
  const Open open;
  Planner planner;
  State<double> start;
  start.position = Vec(0, 0, 1);
  const Vec goal(6.0, 0.0, 1.0);
  const double start_time = 20.0;
  const PlanResult straight = planner.plan(open, start, goal, start_time);
  REQUIRE(straight.status == Status::success);
  CHECK(straight.start_time == start_time);
  for (const double speed : {0.5, 1.0, 1.5, 2.0}) {
    // The cube is on the line at x = 3 exactly when the straight-line plan gets there.
    const double t_cross = start_time + time_at_x(straight, 3.0);
    const MovingObstacle<double> cube = cube_crossing(3.0, t_cross, speed);
    INFO("cube speed " << speed << " m/s");
    REQUIRE(min_true_clearance(straight, cube) < planner.params().drone_radius);
    const DynamicField<Open> field(open, {cube});
    const PlanResult r = planner.plan(field, start, goal, start_time);
    INFO("status " << understory::to_string(r.status) << ": " << r.message);
    REQUIRE(r.status == Status::success);
    CHECK(r.start_time == start_time);
    CHECK(min_true_clearance(r, cube) >= planner.params().drone_radius);
    CHECK(r.min_clearance >= planner.params().drone_radius);
  }
}

TEST_CASE("planner: random crossings: every success clears the true cube (2 ms brute force)",
          "[planner][time]") {
  std::mt19937_64 rng(51);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Open open;
  Planner planner;
  int success = 0, total = 0;
  for (int trial = 0; trial < 40; ++trial) {
    State<double> start;
    start.position = Vec(0, 0, 1);
    start.velocity = Vec(u(rng) * 1.5, 0, 0);
    const Vec goal(5.0 + 3.0 * u(rng), 0.0, 1.0);
    const double speed = 0.5 + 1.5 * u(rng);
    const double x_cross = 2.0 + 3.0 * u(rng);
    const double t_cross = x_cross / 1.8 + 1.0 * (u(rng) - 0.5);
    MovingObstacle<double> cube = cube_crossing(x_cross, t_cross, speed);
    if (brute_box_distance(start.position, cube.position_at(0.0), cube.half_extents) < 1.0)
      continue;
    const DynamicField<Open> field(open, {cube});
    const PlanResult r = planner.plan(field, start, goal, 0.0);
    ++total;
    if (r.status != Status::success) continue;
    ++success;
    INFO("trial " << trial);
    REQUIRE(min_true_clearance(r, cube) >= planner.params().drone_radius);
  }
  INFO("success " << success << " of " << total);
  CHECK(success >= 0.9 * total);
}

TEST_CASE("planner: a static field behind DynamicField gives the bit-identical trajectory",
          "[planner][time]") {
  std::mt19937_64 rng(52);
  std::uniform_real_distribution<double> ux(-1.0, 9.0), uy(-4.0, 4.0), ur(0.1, 0.2);
  int compared = 0;
  for (int trial = 0; trial < 10; ++trial) {
    std::vector<understory::Trunk<double>> trunks;
    for (int k = 0; k < 20; ++k) {
      understory::Trunk<double> t;
      t.center = Eigen::Vector2d(ux(rng), uy(rng));
      t.radius = ur(rng);
      t.base = -2.0;
      t.top = 10.0;
      if (t.center.norm() < 1.5 || (t.center - Eigen::Vector2d(7, 0.5)).norm() < 1.5) continue;
      trunks.push_back(t);
    }
    const understory::CylinderForest<double> forest(trunks);
    State<double> start;
    start.position = Vec(0, 0, 1);
    const Vec goal(7.0, 0.5, 1.2);
    Planner a, b;
    const PlanResult rs = a.plan(forest, start, goal);
    const DynamicField<understory::CylinderForest<double>> wrapped(forest, {});
    const PlanResult rd = b.plan(wrapped, start, goal, 123.0);
    REQUIRE(rd.status == rs.status);
    if (rs.status != Status::success) continue;
    REQUIRE(rd.astar_path == rs.astar_path);
    REQUIRE(rd.key_waypoints == rs.key_waypoints);
    REQUIRE(rd.extended_points == rs.extended_points);
    REQUIRE(rd.trajectory.dt() == rs.trajectory.dt());
    REQUIRE(rd.trajectory.control_points() == rs.trajectory.control_points());
    ++compared;
  }
  CHECK(compared >= 5);
}

TEST_CASE("planner: time-aware bad input gets a named status", "[planner][time]") {
  const Open open;
  Planner planner;
  State<double> start;
  start.position = Vec(0, 0, 1);
  MovingObstacle<double> cube = cube_crossing(3.0, 0.0, 1.0);
  const DynamicField<Open> field(open, {cube});
  CHECK(planner.plan(field, start, Vec(6, 0, 1), std::nan("")).status == Status::non_finite_input);
  // The cube sits on the start at the start time.
  MovingObstacle<double> on_start = cube_crossing(0.0, 5.0, 1.0);
  const DynamicField<Open> blocked(open, {on_start});
  CHECK(planner.plan(blocked, start, Vec(6, 0, 1), 5.0).status == Status::start_in_collision);
  // A NaN obstacle: the field is not finite.
  MovingObstacle<double> nan_cube = cube;
  nan_cube.velocity.y() = std::nan("");
  const DynamicField<Open> nan_field(open, {nan_cube});
  CHECK(planner.plan(nan_field, start, Vec(6, 0, 1), 0.0).status == Status::field_non_finite);
}

TEST_CASE("planner: when the conservative windows wall the drone in, A* retries optimistically",
          "[planner][time]") {
  // A cube at rest on the route whose inflation grows at 0.3 m/s: over the conservative
  // window at x = 3 (to ~3 s) it fills the whole A* box cross-section (|y| <= 1.5 m,
  // z in [-0.5, 2.5]) with the clearance; over the optimistic one (to ~1.8 s) it leaves a gap
  // at |y| > 1.3 m.
  const Open open;
  MovingObstacle<double> cube = cube_crossing(3.0, 0.0, 0.0);
  DynamicField<Open>::Params growing;
  growing.inflation = 0.0;
  growing.uncertainty_growth = 0.3;
  const DynamicField<Open> field(open, {cube}, growing);
  Planner planner;
  State<double> start;
  start.position = Vec(0, 0, 1);
  start.velocity = Vec(2.0, 0, 0);
  const PlanResult r = planner.plan(field, start, Vec(6.0, 0.0, 1.0), 0.0);
  INFO("status " << understory::to_string(r.status) << ": " << r.message);
  CHECK(r.optimistic_window);
  CHECK(r.status != Status::no_path);
  if (r.status == Status::success) {
    // Against the grown box the planner saw (the true box is smaller).
    const double duration = r.trajectory.duration();
    for (double t = 0.0; t <= duration; t += 0.002) {
      const Vec half = cube.half_extents + Vec::Constant(0.3 * t);
      REQUIRE(brute_box_distance(r.trajectory.position(t), cube.position, half) >=
              planner.params().drone_radius);
    }
  }
  // A static field never takes the retry.
  CHECK_FALSE(planner.plan(open, start, Vec(6.0, 0.0, 1.0)).optimistic_window);
}

TEST_CASE(
    "planner: warm start in a replanning loop with a crossing cube: every success clears "
    "the true cube",
    "[planner][time][warm_start]") {
  const Open open;
  PlannerParams params;
  params.warm_start = true;
  int seeded = 0, successes = 0;
  for (const double speed : {0.5, 1.0, 2.0}) {
    Planner planner(params);
    State<double> start;
    start.position = Vec(0, 0, 1);
    const Vec goal(12.0, 0.0, 1.0);
    double t = 10.0;  // s, field time
    const PlanResult straight = Planner(params).plan(open, start, goal, t);
    REQUIRE(straight.status == Status::success);
    // On the straight line at x = 4 when the straight plan gets there.
    const MovingObstacle<double> cube = cube_crossing(4.0, t + time_at_x(straight, 4.0), speed);
    const DynamicField<Open> field(open, {cube});
    for (int c = 0; c < 30; ++c, t += 0.1) {
      const PlanResult r = planner.plan(field, start, goal, t);
      INFO("cube " << speed << " m/s, cycle " << c << ": " << understory::to_string(r.status));
      if (r.warm_start == understory::WarmStart::seeded) {
        ++seeded;
        REQUIRE(r.status == Status::success);
      }
      if (!r) break;
      ++successes;
      REQUIRE(min_true_clearance(r, cube) >= params.drone_radius);
      start.position = r.trajectory.position(0.1);
      start.velocity = r.trajectory.velocity(0.1);
      start.acceleration = r.trajectory.acceleration(0.1);
    }
  }
  std::printf("warm start with a crossing cube: %d successes, %d seeded\n", successes, seeded);
  CHECK(seeded > successes / 2);
}
