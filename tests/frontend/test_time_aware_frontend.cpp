// Goal extension and initial trajectory with a time-aware field (docs/moving_obstacles.md):
// unchanged for a static field or a moving box that is elsewhere in time; slower (never
// faster) where the box will be near the drone during the step.

#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

#include "understory/field/moving_obstacles.hpp"
#include "understory/frontend/goal_extension.hpp"
#include "understory/frontend/initial_trajectory.hpp"

using understory::DynamicField;
using understory::extend_goal;
using understory::GoalExtensionParams;
using understory::MovingObstacle;
using understory::Status;
using Vec = Eigen::Vector3d;

namespace {

// Open space above a far ground: d = z + 10.
struct Open {
  double operator()(const Vec& p, Vec* g) const {
    if (g) *g = Vec::UnitZ();
    return p.z() + 10.0;
  }
};

// A 0.5 m cube crossing the x axis at x = 3 along +y at 1 m/s, centred on the axis at t_cross.
MovingObstacle<double> crossing_cube(double t_cross) {
  MovingObstacle<double> o;
  o.position = Vec(3.0, 0.0, 0.0);
  o.velocity = Vec(0.0, 1.0, 0.0);
  o.half_extents = Vec::Constant(0.25);
  o.time = t_cross;
  return o;
}

std::vector<Vec> straight_line() {
  return {Vec(0, 0, 0), Vec(7, 0, 0)};
}

}  // namespace

TEST_CASE("goal extension: a static field or an absent box changes nothing", "[frontend][time]") {
  const Open open;
  GoalExtensionParams<double> params;
  params.start_time = 12.0;
  std::vector<Vec> reference, with_empty, with_late_box;
  REQUIRE(extend_goal(open, straight_line(), params, reference) == Status::success);
  const DynamicField<Open> empty(open, {});
  REQUIRE(extend_goal(empty, straight_line(), params, with_empty) == Status::success);
  CHECK(with_empty == reference);
  // The cube crosses 100 s after the plan's start: far outside every step's interval.
  const DynamicField<Open> late(open, {crossing_cube(112.0)});
  REQUIRE(extend_goal(late, straight_line(), params, with_late_box) == Status::success);
  CHECK(with_late_box == reference);
}

TEST_CASE("goal extension slows the steps during which the box is near", "[frontend][time]") {
  const Open open;
  GoalExtensionParams<double> params;
  params.start_time = 5.0;
  std::vector<Vec> reference, predicted;
  REQUIRE(extend_goal(open, straight_line(), params, reference) == Status::success);
  // At S_max = 2 m/s the drone is at x = 3 about 1.5 s after the start: the cube crosses then.
  const DynamicField<Open> field(open, {crossing_cube(6.5)});
  REQUIRE(extend_goal(field, straight_line(), params, predicted) == Status::success);
  CHECK(predicted.size() > reference.size());
  // Every step within [S_min, S_max] dt, and the first ones, far from the cube, at S_max dt.
  for (std::size_t k = 1; k < predicted.size(); ++k) {
    const double step = (predicted[k] - predicted[k - 1]).norm();
    CHECK(step <= params.s_max * params.dt + 1e-12);
    if (k + 1 < predicted.size()) CHECK(step >= params.s_min * params.dt - 1e-12);
  }
  CHECK((predicted[1] - predicted[0]).norm() == Approx(params.s_max * params.dt));
}

TEST_CASE("initial trajectory: a static field and an empty DynamicField give the same spline",
          "[frontend][time]") {
  const Open open;
  const DynamicField<Open> empty(open, {});
  understory::InitialTrajectoryParams params;
  params.extension.start_time = 3.0;
  understory::State<double> start;
  start.velocity = Vec(1.0, 0.2, 0.0);
  const auto a = understory::make_initial_trajectory(open, straight_line(), start, params,
                                                     understory::EndCondition::stop);
  const auto b = understory::make_initial_trajectory(empty, straight_line(), start, params,
                                                     understory::EndCondition::stop);
  REQUIRE(a.status == Status::success);
  REQUIRE(b.status == Status::success);
  CHECK(a.spline.control_points() == b.spline.control_points());
  CHECK(a.dt == b.dt);
}

TEST_CASE("initial trajectory: q0..q2 are checked against the box over the first interval",
          "[frontend][time]") {
  const Open open;
  // A cube that sweeps over the start position soon after t = 0 (its near face reaches y = 0
  // at t = 0.175 s): dt = 0.3, 0.24, 0.192 s put q0..q2 = p0 (at rest) inside its sweep over
  // [0, dt]; dt = 0.1536 s does not.
  MovingObstacle<double> o;
  o.position = Vec(0.1, -2.0, 0.0);
  o.velocity = Vec(0.0, 10.0, 0.0);
  o.half_extents = Vec::Constant(0.25);
  o.time = 0.0;
  DynamicField<Open>::Params rigid;
  rigid.inflation = 0.0;
  rigid.uncertainty_growth = 0.0;
  const DynamicField<Open> field(open, {o}, rigid);
  REQUIRE(field(Vec::Zero(), 0.0, nullptr) > 1.0);  // free at the start instant
  understory::InitialTrajectoryParams params;
  understory::State<double> start;
  const auto r = understory::make_initial_trajectory(field, straight_line(), start, params,
                                                     understory::EndCondition::stop);
  REQUIRE(r.status == Status::success);
  CHECK(r.dt_shrinks == 3);
  CHECK(r.dt == Approx(0.3 * 0.8 * 0.8 * 0.8));
}
