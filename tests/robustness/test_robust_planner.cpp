// Robustness of Planner::plan: every class of bad input of issue 8 gets a named status, and no
// success violates the invariants of tests/fuzz/plan_invariants.hpp (exact clearance, start
// continuity, limits). Table: docs/robustness.md.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <vector>

#include "../fuzz/plan_invariants.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/field/voxel_esdf.hpp"
#include "understory/planner/planner.hpp"
#include "understory/sim/forest.hpp"

using understory::CylinderForest;
using understory::OutsidePolicy;
using understory::Planner;
using understory::PlannerParams;
using understory::PlanResult;
using understory::State;
using understory::Status;
using understory::Trunk;
using understory::VoxelEsdf;
using understory_test::check_plan;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

Trunk<double> trunk(double x, double y, double r = 0.15) {
  Trunk<double> t;
  t.center = Eigen::Vector2d(x, y);
  t.radius = r;
  t.base = -2.0;
  t.top = 10.0;
  return t;
}

// A few trunks between (0,0,1) and (6,0,1).
std::vector<Trunk<double>> small_forest(double shift = 0.0) {
  return {trunk(shift + 2.0, 0.3), trunk(shift + 3.5, -0.8), trunk(shift + 4.5, 1.0),
          trunk(shift + 3.0, 2.0)};
}

State<double> at(const Eigen::Vector3d& p) {
  State<double> s;
  s.position = p;
  return s;
}

// Decorators of a real field that misbehave in a region, for the field-contract rows.
enum class Defect { nan_distance, inf_distance, nan_gradient, flipped_gradient, noise_gradient };

struct DefectiveField {
  const CylinderForest<double>* base;
  Defect defect;
  double x_lo, x_hi;  // m, the defect applies where x_lo < x < x_hi
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    double d = (*base)(p, g);
    if (!(p.x() > x_lo && p.x() < x_hi)) return d;
    switch (defect) {
      case Defect::nan_distance:
        d = kNaN;
        break;
      case Defect::inf_distance:
        d = kInf;
        break;
      case Defect::nan_gradient:
        if (g) g->setConstant(kNaN);
        break;
      case Defect::flipped_gradient:
        if (g) *g = -*g;
        break;
      case Defect::noise_gradient:
        if (g) *g = Eigen::Vector3d(std::sin(1e3 * p.x()), std::cos(7e2 * p.y()), 0.3);
        break;
    }
    return d;
  }
};

// A ring of touching trunks around (8, 0): the goal at its centre is free but unreachable.
std::vector<Trunk<double>> walled_goal(const Eigen::Vector2d& c) {
  std::vector<Trunk<double>> trunks;
  const double ring = 1.6, r = 0.3;
  const int count = 24;  // 2 pi 1.6 / 24 = 0.42 m between centres < 2 r + clearance gaps
  for (int k = 0; k < count; ++k) {
    const double a = 2 * M_PI * k / count;
    trunks.push_back(trunk(c.x() + ring * std::cos(a), c.y() + ring * std::sin(a), r));
  }
  return trunks;
}

}  // namespace

TEST_CASE("robust plan: NaN or inf in the start state or goal is non_finite_input",
          "[robustness][plan]") {
  CylinderForest<double> forest(small_forest());
  Planner planner;
  const Eigen::Vector3d goal(6, 0, 1);
  for (double bad : {kNaN, kInf, -kInf}) {
    for (int field = 0; field < 4; ++field) {
      for (int axis = 0; axis < 3; ++axis) {
        State<double> s = at(Eigen::Vector3d(0, 0, 1));
        Eigen::Vector3d g = goal;
        Eigen::Vector3d* target[] = {&s.position, &s.velocity, &s.acceleration, &g};
        (*target[field])[axis] = bad;
        const PlanResult r = planner.plan(forest, s, g);
        CHECK(r.status == Status::non_finite_input);
        CHECK_FALSE(r.trajectory.valid());
      }
    }
  }
}

TEST_CASE("robust plan: bad parameters are invalid_parameters", "[robustness][plan]") {
  CylinderForest<double> forest(small_forest());
  const State<double> s = at(Eigen::Vector3d(0, 0, 1));
  const Eigen::Vector3d goal(6, 0, 1);
  auto status_with = [&](auto mutate) {
    PlannerParams p;
    mutate(p);
    Planner planner(p);
    const PlanResult r = planner.plan(forest, s, goal);
    CHECK_FALSE(r.trajectory.valid());
    CHECK_FALSE(r.message.empty());
    return r.status;
  };
  SECTION("dt <= 0") {
    CHECK(status_with([](PlannerParams& p) { p.dt = 0; }) == Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.dt = -0.3; }) == Status::invalid_parameters);
  }
  SECTION("negative or inverted limits") {
    CHECK(status_with([](PlannerParams& p) { p.v_max = 0; }) == Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.v_max = -1; }) == Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.a_max = -2; }) == Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.s_min = 3, p.s_max = 2; }) ==
          Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.s_min = -1; }) == Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.drone_radius = 0.6; }) ==
          Status::invalid_parameters);  // above the collision distance
    CHECK(status_with([](PlannerParams& p) { p.box_below = -1; }) == Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.box_below = p.box_above = 0.01; }) ==
          Status::invalid_parameters);  // a flat band is refused, not searched as a plane
    CHECK(status_with([](PlannerParams& p) { p.resolution = 0; }) == Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.max_retries = -1; }) == Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.astar_max_nodes = 0; }) ==
          Status::invalid_parameters);
    CHECK(status_with([](PlannerParams& p) { p.weights.collision = -1; }) ==
          Status::invalid_parameters);
  }
  SECTION("NaN or inf in a parameter is named") {
    // non_finite_input is the documented status (status.hpp); invalid_parameters was returned
    // before the fix of the BUG below. Either way it is named and carries no trajectory.
    for (double bad : {kNaN, kInf}) {
      for (int which = 0; which < 4; ++which) {
        const Status st = status_with([&](PlannerParams& p) {
          double* field[] = {&p.dt, &p.v_max, &p.weights.speed, &p.horizon};
          *field[which] = bad;
        });
        CHECK((st == Status::non_finite_input || st == Status::invalid_parameters));
      }
    }
  }
}

// Was a BUG, fixed in 61c297f: status.hpp documents non_finite_input for "NaN or inf in a ...
// parameter", and fit_bspline, AStar::search and VoxelEsdf return it, but Planner::check_params
// maps NaN/inf parameters to invalid_parameters. Input: PlannerParams{} with dt = NaN. (planner/,
// lead.)
TEST_CASE("robust plan: NaN parameter should be non_finite_input as documented",
          "[robustness][plan]") {
  CylinderForest<double> forest(small_forest());
  PlannerParams p;
  p.dt = kNaN;
  Planner planner(p);
  CHECK(planner.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1)).status ==
        Status::non_finite_input);
}

// Was a BUG, fixed in 61c297f: Planner::check_params did not validate PlannerParams::solver. With
// an invalid LbfgsParameters (memory = 0) the solver returns LbfgsStatus::invalid_parameters
// without a step, optimise() accepts the unchanged initial fit, and plan() can report success (the
// unoptimised trajectory, which did pass the post-check). Input: PlannerParams{} with
// solver.memory = 0, start (0,0,1), goal (6,0,1), small_forest(). (planner/, lead.)
TEST_CASE("robust plan: invalid solver parameters should be invalid_parameters",
          "[robustness][plan]") {
  CylinderForest<double> forest(small_forest());
  PlannerParams p;
  p.solver.memory = 0;
  Planner planner(p);
  const State<double> s = at(Eigen::Vector3d(0, 0, 1));
  const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(6, 0, 1));
  // Whatever it returns must satisfy the invariants...
  CHECK(check_plan(r, forest.trunks(), std::nullopt, s, p).error == "");
  // ...but the documented contract is a named rejection of the parameter.
  CHECK(r.status == Status::invalid_parameters);
}

TEST_CASE("robust plan: empty and degenerate fields", "[robustness][plan]") {
  const State<double> s = at(Eigen::Vector3d(0, 0, 1));
  const Eigen::Vector3d goal(6, 0, 1);
  Planner planner;
  SECTION("a forest without trunks: success, straight and checked") {
    CylinderForest<double> empty({});
    const PlanResult r = planner.plan(empty, s, goal);
    REQUIRE(r.status == Status::success);
    CHECK(check_plan(r, {}, std::nullopt, s, planner.params()).error == "");
  }
  SECTION("an invalid forest (status set, no trunks) plans as open space") {
    CylinderForest<double> bad({trunk(kNaN, 0)});
    REQUIRE(bad.status() == Status::non_finite_input);
    const PlanResult r = planner.plan(bad, s, goal);
    CHECK(r.status == Status::success);
  }
  SECTION("an empty VoxelEsdf (invalid size) reads outside everywhere") {
    VoxelEsdf<double>::Params vp;
    vp.size = Eigen::Vector3i(0, 10, 10);
    VoxelEsdf<double> free_map(vp);
    REQUIRE(free_map.status() == Status::invalid_parameters);
    CHECK(planner.plan(free_map, s, goal).status == Status::success);
    vp.outside = OutsidePolicy::occupied;
    VoxelEsdf<double> solid_map(vp);
    CHECK(planner.plan(solid_map, s, goal).status == Status::start_in_collision);
  }
  SECTION("a one-voxel VoxelEsdf") {
    VoxelEsdf<double>::Params vp;
    vp.size = Eigen::Vector3i(1, 1, 1);
    vp.origin = Eigen::Vector3d(0, 0, 1);
    VoxelEsdf<double> map(vp);
    REQUIRE(map.status() == Status::success);
    map.set_occupied(Eigen::Vector3i(0, 0, 0));
    map.update();
    const PlanResult r = planner.plan(map, at(Eigen::Vector3d(0.05, 0.05, 1.05)), goal);
    CHECK(r.status == Status::start_in_collision);
  }
}

TEST_CASE("robust plan: a field returning NaN or inf is field_non_finite",
          "[robustness][plan][field_contract]") {
  CylinderForest<double> forest(small_forest());
  const State<double> s = at(Eigen::Vector3d(0, 0, 1));
  const Eigen::Vector3d goal(6, 0, 1);
  Planner planner;
  SECTION("everywhere") {
    for (Defect d : {Defect::nan_distance, Defect::inf_distance}) {
      DefectiveField f{&forest, d, -kInf, kInf};
      CHECK(planner.plan(f, s, goal).status == Status::field_non_finite);
    }
  }
  SECTION("in a slab the path must cross") {
    for (Defect d : {Defect::nan_distance, Defect::inf_distance}) {
      DefectiveField f{&forest, d, 2.6, 2.9};
      const PlanResult r = planner.plan(f, s, goal);
      CHECK(r.status == Status::field_non_finite);
      CHECK_FALSE(r.trajectory.valid());
    }
  }
  SECTION("NaN gradient with a finite distance") {
    DefectiveField f{&forest, Defect::nan_gradient, 1.0, 4.0};
    const PlanResult r = planner.plan(f, s, goal);
    CHECK(r.status == Status::field_non_finite);
  }
}

TEST_CASE("robust plan: a wrong-signed or inconsistent gradient never yields a colliding success",
          "[robustness][plan][field_contract]") {
  CylinderForest<double> forest(small_forest());
  const State<double> s = at(Eigen::Vector3d(0, 0, 1));
  const Eigen::Vector3d goal(6, 0, 1);
  Planner planner;
  for (Defect d : {Defect::flipped_gradient, Defect::noise_gradient}) {
    for (double lo : {-kInf, 1.5, 3.0}) {
      DefectiveField f{&forest, d, lo, lo + 2.0};
      const PlanResult r = planner.plan(f, s, goal);
      INFO("defect " << static_cast<int>(d) << " from x = " << lo << ": "
                     << understory::to_string(r.status) << " " << r.message);
      CHECK(understory_test::is_named_status(r.status));
      CHECK(check_plan(r, forest.trunks(), std::nullopt, s, planner.params()).error == "");
    }
  }
}

TEST_CASE("robust plan: start or goal inside an obstacle", "[robustness][plan]") {
  std::vector<Trunk<double>> trunks = small_forest();
  trunks.push_back(trunk(0, 0, 0.3));  // around the start
  CylinderForest<double> forest(trunks);
  Planner planner;
  SECTION("start inside a trunk, and inside the drone radius") {
    CHECK(planner.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1)).status ==
          Status::start_in_collision);
    CHECK(planner.plan(forest, at(Eigen::Vector3d(0.45, 0, 1)), Eigen::Vector3d(6, 0, 1)).status ==
          Status::start_in_collision);
  }
  SECTION("goal inside a small trunk: moved to a free node, checked") {
    CylinderForest<double> f(small_forest());
    const State<double> s = at(Eigen::Vector3d(0, 0, 1));
    const PlanResult r = planner.plan(f, s, Eigen::Vector3d(3.5, -0.8, 1));
    INFO(understory::to_string(r.status) << " " << r.message);
    CHECK(r.status == Status::success);
    CHECK(r.goal_moved);
    CHECK(check_plan(r, f.trunks(), std::nullopt, s, planner.params()).error == "");
  }
  SECTION("goal deep in a trunk wider than the goal search radius: goal_in_collision") {
    CylinderForest<double> f({trunk(5, 0, 2.5)});
    const PlanResult r = planner.plan(f, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(5, 0, 1));
    CHECK(r.status == Status::goal_in_collision);
  }
}

TEST_CASE("robust plan: start or goal outside the map", "[robustness][plan]") {
  VoxelEsdf<double>::Params vp;
  vp.origin = Eigen::Vector3d(-1, -5, -0.5);
  vp.size = Eigen::Vector3i(100, 100, 45);
  Planner planner;
  SECTION("unknown space is solid: start outside is start_in_collision") {
    vp.outside = OutsidePolicy::occupied;
    VoxelEsdf<double> map(vp);
    CHECK(planner.plan(map, at(Eigen::Vector3d(-5, 0, 1)), Eigen::Vector3d(6, 0, 1)).status ==
          Status::start_in_collision);
  }
  SECTION("unknown space is solid: a goal just outside moves to a free node inside, checked") {
    vp.outside = OutsidePolicy::occupied;
    VoxelEsdf<double> map(vp);
    const State<double> s = at(Eigen::Vector3d(4, 0, 1));
    const PlanResult r = planner.plan(map, s, Eigen::Vector3d(9.5, 0, 1));  // map ends at x = 9
    INFO(understory::to_string(r.status) << " " << r.message);
    REQUIRE(r.status == Status::success);
    CHECK(r.goal_moved);
    CHECK(r.local_goal.x() <= 9.0);
    const auto& t = r.trajectory;
    for (double u = 0; u <= t.duration(); u += 0.01) CHECK(map(t.position(u), nullptr) >= 0.2);
  }
  SECTION("unknown space is solid: a goal 3 m outside is goal_in_collision") {
    vp.outside = OutsidePolicy::occupied;
    VoxelEsdf<double> map(vp);
    CHECK(planner.plan(map, at(Eigen::Vector3d(6, 0, 1)), Eigen::Vector3d(12, 0, 1)).status ==
          Status::goal_in_collision);
  }
  SECTION("unknown space is free: start and goal outside plan as open space") {
    vp.outside = OutsidePolicy::free;
    VoxelEsdf<double> map(vp);
    const State<double> s = at(Eigen::Vector3d(-5, 0, 1));
    const PlanResult r = planner.plan(map, s, Eigen::Vector3d(-5, 6, 1));
    CHECK(r.status == Status::success);
    CHECK(check_plan(r, {}, std::nullopt, s, planner.params()).error == "");
  }
}

TEST_CASE("robust plan: start equal to the goal", "[robustness][plan]") {
  CylinderForest<double> forest(small_forest());
  Planner planner;
  SECTION("at rest") {
    const State<double> s = at(Eigen::Vector3d(0, 0, 1));
    const PlanResult r = planner.plan(forest, s, s.position);
    INFO(understory::to_string(r.status) << " " << r.message);
    CHECK(understory_test::is_named_status(r.status));
    CHECK(check_plan(r, forest.trunks(), std::nullopt, s, planner.params()).error == "");
  }
  SECTION("moving through the goal") {
    State<double> s = at(Eigen::Vector3d(0, 0, 1));
    s.velocity = Eigen::Vector3d(1.5, 0, 0);
    const PlanResult r = planner.plan(forest, s, s.position);
    INFO(understory::to_string(r.status) << " " << r.message);
    CHECK(understory_test::is_named_status(r.status));
    CHECK(check_plan(r, forest.trunks(), std::nullopt, s, planner.params()).error == "");
  }
}

// Was a BUG, fixed in 61c297f: with start == goal (at rest, or moving at 1.5 m/s) plan() returned
// invalid_parameters
// ("initial B-spline fit failed: invalid_parameters"): the extension of a zero-length path is one
// point, the stop end adds two, and fit_bspline needs four for a stop. Nothing the caller passed is
// invalid. Input: small_forest(), start (0,0,1) at rest, goal (0,0,1), default PlannerParams.
// Expected: success (a trajectory that holds the goal). frontend/initial_trajectory.hpp.
TEST_CASE("robust plan: start equal to the goal at rest should succeed", "[robustness][plan]") {
  CylinderForest<double> forest(small_forest());
  Planner planner;
  const State<double> s = at(Eigen::Vector3d(0, 0, 1));
  const PlanResult r = planner.plan(forest, s, s.position);
  INFO(understory::to_string(r.status) << " " << r.message);
  CHECK(r.status == Status::success);
}

TEST_CASE("robust plan: unreachable goal and exhausted A* budget are no_path",
          "[robustness][plan]") {
  const Eigen::Vector2d c(5, 0);
  CylinderForest<double> forest(walled_goal(c));
  Planner planner;
  const State<double> s = at(Eigen::Vector3d(0, 0, 1));
  SECTION("goal inside a closed ring of trunks") {
    PlannerParams p;
    p.box_below = 0.5;  // keep the box from going over or under the 12 m trunks
    p.box_above = 0.5;
    planner.set_params(p);
    const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(c.x(), c.y(), 1));
    CHECK(r.status == Status::no_path);
  }
  SECTION("a node budget far below what the problem needs") {
    PlannerParams p;
    p.astar_max_nodes = 20;
    planner.set_params(p);
    CylinderForest<double> f(small_forest());
    const PlanResult r = planner.plan(f, s, Eigen::Vector3d(6, 0, 1));
    CHECK(r.status == Status::no_path);
    CHECK(r.message.find("20 nodes") != std::string::npos);
  }
}

TEST_CASE("robust plan: a failing L-BFGS line search still gives a checked result",
          "[robustness][plan]") {
  CylinderForest<double> forest(small_forest());
  const State<double> s = at(Eigen::Vector3d(0, 0, 1));
  PlannerParams p;
  // One trial per line search and a step range that excludes every useful step: the line
  // search fails at once, from the quasi-Newton direction and from steepest descent.
  p.solver.max_line_search_trials = 1;
  p.solver.min_step = 1e-20;
  p.solver.max_step = 1e-19;
  Planner planner(p);
  const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(6, 0, 1));
  INFO(understory::to_string(r.status)
       << " " << r.message << " solver " << understory::to_string(r.solver_status));
  CHECK(r.solver_status == understory::LbfgsStatus::line_search_failed);
  CHECK(understory_test::is_named_status(r.status));
  CHECK(check_plan(r, forest.trunks(), std::nullopt, s, p).error == "");
}

TEST_CASE("robust plan: an initial velocity into a trunk is named", "[robustness][plan]") {
  Planner planner;
  SECTION("q2 = p0 + v0 dt inside a wide trunk for every dt down to min_dt") {
    // dt in [0.075, 0.3] s at 14 m/s puts q2 at x in [1.05, 4.2], inside the trunk [1, 5].
    CylinderForest<double> forest({trunk(3.0, 0, 2.0)});
    State<double> s = at(Eigen::Vector3d(0, 0, 1));
    s.velocity = Eigen::Vector3d(14.0, 0, 0);
    const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(0, 5, 1));
    INFO(r.message);
    CHECK(r.status == Status::initial_state_unfittable);
  }
  SECTION("a thin trunk that a short enough dt avoids: no success through it") {
    CylinderForest<double> forest({trunk(0.75, 0, 0.3)});
    State<double> s = at(Eigen::Vector3d(0, 0, 1));
    s.velocity = Eigen::Vector3d(6.0, 0, 0);
    const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(0, 5, 1));
    INFO(understory::to_string(r.status) << " " << r.message);
    CHECK(r.status == Status::unsafe_after_retries);  // observed: clearance -0.28 m
    CHECK(check_plan(r, forest.trunks(), std::nullopt, s, planner.params()).error == "");
  }
}

// Translation invariance. History: far from the origin the back end first did not optimise
// at all (the solver's relative gradient test saw |x| ~ 1e6; fixed by optimising offsets), then
// stopped at a cost 3.9% off the origin's. That remainder is not a frame effect: with the
// planner's plateau stop (delta 1e-4) the stopping point depends on the iterate path, which
// rounding at the 1e-13 level already changes; the same problem shifted by 1 km, 10 km and
// 100 km stops at J = 0.2886, 0.2882, 0.2992 against 0.2968 at the origin (iterations 102-170).
// So invariance is tested where it is a property of the implementation: solved to convergence
// (gradient test), the optimum at 1e6 m equals the origin's (measured: 9 offsets from 0 to
// 1e6 m agree to 1.2e-7 relative; 1e-6 is asserted). With the default stop the far plan must
// still do real work and stop near that optimum, as it does at the origin.
// "Solved to convergence" means the plateau test off (solver.past = 0): with the planner's
// past = 3 and delta 1e-10 whether the gradient test or the plateau test fires first is the
// same lottery (before the banded fit: plateau at offsets 0 and 1 km, gradient at 1e6 m; with
// it: plateau at all three). With past = 0 the gradient test ends all three, before and after,
// J equal to 2.6e-8 relative.
TEST_CASE("robust plan: the back end is translation invariant", "[robustness][plan]") {
  std::vector<Trunk<double>> far_trunks = small_forest(1e6);
  for (auto& t : far_trunks) t.center.y() += 1e6;
  const CylinderForest<double> near(small_forest()), far(far_trunks);
  const State<double> s0 = at(Eigen::Vector3d(0, 0, 1)), s1 = at(Eigen::Vector3d(1e6, 1e6, 1));
  const Eigen::Vector3d g0(6, 0, 1), g1(1e6 + 6, 1e6, 1);

  PlannerParams converged;
  converged.solver.delta = 1e-10;
  converged.solver.past = 0;
  converged.solver.max_iterations = 5000;
  Planner exact(converged);
  const PlanResult c0 = exact.plan(near, s0, g0);
  const PlanResult c1 = exact.plan(far, s1, g1);
  REQUIRE(c0.status == Status::success);
  REQUIRE(c1.status == Status::success);
  INFO("converged: J " << c0.cost.total << " at the origin, " << c1.cost.total << " at 1e6 m ("
                       << c0.solver_iterations << " / " << c1.solver_iterations << " iterations)");
  CHECK(c0.solver_status == understory::LbfgsStatus::converged_gradient);
  CHECK(c1.solver_status == understory::LbfgsStatus::converged_gradient);
  CHECK(std::abs(c1.cost.total - c0.cost.total) <= 1e-6 * c0.cost.total);
  // With the field model: f steps by the model's error where a trial point leaves a model's
  // ball, more than a line search this near the optimum allows; the solver then finishes on
  // the field itself and converges to the same J.
  PlannerParams converged_model = converged;
  converged_model.field_model_radius = 0.01;
  Planner modelled(converged_model);
  const PlanResult m0 = modelled.plan(near, s0, g0);
  const PlanResult m1 = modelled.plan(far, s1, g1);
  REQUIRE(m0.status == Status::success);
  REQUIRE(m1.status == Status::success);
  INFO("field model: J " << m0.cost.total << " at the origin, " << m1.cost.total << " at 1e6 m");
  CHECK(m0.solver_status == understory::LbfgsStatus::converged_gradient);
  CHECK(m1.solver_status == understory::LbfgsStatus::converged_gradient);
  CHECK(std::abs(m0.cost.total - c0.cost.total) <= 1e-6 * c0.cost.total);
  CHECK(std::abs(m1.cost.total - c0.cost.total) <= 1e-6 * c0.cost.total);

  Planner planner;
  const PlanResult r0 = planner.plan(near, s0, g0);
  const PlanResult r1 = planner.plan(far, s1, g1);
  REQUIRE(r0.status == Status::success);
  REQUIRE(r1.status == Status::success);
  INFO("default stop: J " << r0.cost.total << " at the origin, " << r1.cost.total << " at 1e6 m, "
                          << r0.solver_iterations << " / " << r1.solver_iterations
                          << " iterations");
  CHECK(r1.solver_iterations >= r0.solver_iterations / 2);
  // Both stop within 5% above the converged optimum (measured 0.7-4.5% over 9 offsets).
  for (const PlanResult* r : {&r0, &r1}) {
    CHECK(r->cost.total >= c0.cost.total * (1.0 - 1e-6));
    CHECK(r->cost.total <= 1.05 * c0.cost.total);
  }
}

TEST_CASE("robust plan: huge coordinates (1e6 m)", "[robustness][plan]") {
  Planner planner;
  for (double offset : {1e6, -1e6}) {
    std::vector<Trunk<double>> trunks = small_forest(offset);
    for (auto& t : trunks) t.center.y() += offset;
    CylinderForest<double> forest(trunks);
    const State<double> s = at(Eigen::Vector3d(offset, offset, 1));
    const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(offset + 6, offset, 1));
    INFO(understory::to_string(r.status) << " " << r.message);
    CHECK(r.status == Status::success);
    const auto c = check_plan(r, trunks, std::nullopt, s, planner.params());
    CHECK(c.error == "");
  }
  SECTION("a goal 1e6 m away is cut at the horizon") {
    CylinderForest<double> forest(small_forest());
    const State<double> s = at(Eigen::Vector3d(0, 0, 1));
    const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(1e6, 0, 1));
    CHECK(r.status == Status::success);
    CHECK((r.local_goal - s.position).norm() <= planner.params().horizon + 1e-9);
    CHECK(check_plan(r, forest.trunks(), std::nullopt, s, planner.params()).error == "");
  }
  SECTION("a start state with a huge velocity or acceleration is named") {
    CylinderForest<double> forest(small_forest());
    State<double> s = at(Eigen::Vector3d(0, 0, 1));
    s.velocity = Eigen::Vector3d(1e6, 0, 0);
    const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(6, 0, 1));
    CHECK(r.status == Status::infeasible_limits);  // braking from 1e6 m/s needs ~1e6 m/s^2
    s.velocity.setZero();
    s.acceleration = Eigen::Vector3d(0, 1e6, 0);
    const PlanResult r2 = planner.plan(forest, s, Eigen::Vector3d(6, 0, 1));
    CHECK(r2.status == Status::infeasible_limits);
    CHECK(check_plan(r2, forest.trunks(), std::nullopt, s, planner.params()).error == "");
  }
}

// FIXED (found by bench_soak --seed=3, call 59446; the post-check now certifies the clearance
// between samples with the margin (h/2)(|v| + h |a|max)): the post-check sampled the trajectory
// every check_step = 0.01 s and accepts d >= drone_radius at the samples only; between two samples
// a trajectory at 1.94 m/s can come up to 1 cm closer. Here the planner's samples give 0.2000012 m
// and the exact clearance at 1 ms samples is 0.1999855 m: a success that collides by 15 um.
// Input: generate_forest(dense, seed 3005953, density 902.37155836285524 /ha, region (-2,-6) to
// (14,6), clear_radius 0, start = goal = (-100,-100,0)) with ground -1.5; start p =
// (10.653867163470606, 2.7636954517774477, 0.47676495464624991), v = 0,
// a = (-1.256139659233412, 1.3791208975481708, 0); goal (13.96838737179867,
// -4.3678945767524819, 2.2381378106695813); default PlannerParams. Fix: require
// d >= drone_radius + max|v| check_step / 2 at the samples (d is 1-Lipschitz), which certifies
// the whole trajectory (planner/, lead).
TEST_CASE("robust plan: a success is collision-free between the post-check samples",
          "[robustness][plan]") {
  understory::ForestParams fp = understory::ForestParams::dense();
  fp.region_min = Eigen::Vector2d(-2.0, -6.0);
  fp.region_max = Eigen::Vector2d(14.0, 6.0);
  fp.clear_radius = 0.0;
  fp.seed = 3005953;
  fp.density_per_ha = 902.37155836285524;
  const auto trunks = understory::generate_forest(fp, Eigen::Vector3d(-100, -100, 0),
                                                  Eigen::Vector3d(-100, -100, 0));
  REQUIRE(trunks.size() == 17);
  CylinderForest<double>::Params cp;
  cp.ground_height = fp.ground_height;
  CylinderForest<double> forest(trunks, cp);
  State<double> s =
      at(Eigen::Vector3d(10.653867163470606, 2.7636954517774477, 0.47676495464624991));
  s.acceleration = Eigen::Vector3d(-1.256139659233412, 1.3791208975481708, 0);
  const Eigen::Vector3d goal(13.96838737179867, -4.3678945767524819, 2.2381378106695813);
  Planner planner;
  const PlanResult r = planner.plan(forest, s, goal);
  INFO(understory::to_string(r.status) << " planner min clearance " << r.min_clearance);
  const auto c = check_plan(r, trunks, fp.ground_height, s, planner.params());
  INFO("exact clearance at 1 ms " << c.sampled_clearance);
  CHECK(c.error == "");
}
