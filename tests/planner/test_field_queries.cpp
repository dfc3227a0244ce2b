#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "understory/field/cylinder_forest.hpp"
#include "understory/planner/planner.hpp"

using understory::Planner;
using understory::PlanResult;
using understory::State;
using understory::Trunk;

namespace {

// The forest behind a counter of its own, with and without the Hessian overload: the
// planner's per-stage counts must add up to every call the field saw.
struct CountedForest {
  const understory::CylinderForest<double>& forest;
  std::size_t* calls;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    ++*calls;
    return forest(p, g);
  }
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g, Eigen::Matrix3d* h) const {
    ++*calls;
    return forest(p, g, h);
  }
};

struct CountedForestNoHessian {
  const understory::CylinderForest<double>& forest;
  std::size_t* calls;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    ++*calls;
    return forest(p, g);
  }
};

std::vector<Trunk<double>> row_of_trunks() {
  std::vector<Trunk<double>> trunks;
  for (int k = 0; k < 5; ++k) {
    Trunk<double> t;
    t.center = Eigen::Vector2d(1.5 + 1.3 * k, (k % 2 == 0 ? 0.3 : -0.4));
    t.radius = 0.15;
    t.base = -2.0;
    t.top = 10.0;
    trunks.push_back(t);
  }
  return trunks;
}

// The start of every row-of-trunks problem: 1 m up, flying along the row at 1 m/s.
State<double> row_start() {
  State<double> start;
  start.position = Eigen::Vector3d(0.0, 0.0, 1.0);
  start.velocity = Eigen::Vector3d(1.0, 0.0, 0.0);
  return start;
}

template <typename Field>
void check_counts(const Field& field, const std::size_t& calls) {
  Planner planner;
  const State<double> start = row_start();
  const PlanResult r = planner.plan(field, start, Eigen::Vector3d(9.0, 0.2, 1.2));
  INFO(r.message);
  REQUIRE(r);
  const understory::FieldQueries& q = r.field_queries;
  CHECK(q.total() == calls);
  CHECK(q.start == 1);
  CHECK(q.astar > 0);
  CHECK(q.key_waypoints > 0);
  CHECK(q.extension > 0);
  CHECK(q.optimisation > 0);
  CHECK(q.post_check > 0);
  CHECK(q.final_cost > 0);
}

}  // namespace

TEST_CASE("PlanResult::field_queries counts every call of the caller's field, by stage",
          "[planner]") {
  const understory::CylinderForest<double> forest(row_of_trunks());
  std::size_t calls = 0;
  SECTION("field with a Hessian overload") {
    check_counts(CountedForest{forest, &calls}, calls);
  }
  SECTION("field without one (finite-difference Hessian calls count too)") {
    check_counts(CountedForestNoHessian{forest, &calls}, calls);
  }
}

TEST_CASE("precondition_back_end plans the row of trunks in few evaluations", "[planner]") {
  // Issue 16: L-BFGS on the free control points spends 439 evaluations here (two optimisations
  // to max_iterations); on y = L^T x (precondition_back_end, cost/jerk_preconditioner.hpp) 160.
  const understory::CylinderForest<double> forest(row_of_trunks());
  const State<double> start = row_start();
  understory::PlannerParams params;
  params.precondition_back_end = true;
  Planner planner(params);
  const PlanResult r = planner.plan(forest, start, Eigen::Vector3d(9.0, 0.2, 1.2));
  INFO(r.message << ": " << r.solver_evaluations << " evaluations, " << r.retries << " retries");
  REQUIRE(r);
  CHECK(r.solver_evaluations < 250);
  const PlanResult far = planner.plan(forest, start, Eigen::Vector3d(30.0, 0.2, 1.2));
  INFO(far.message << ": " << far.solver_evaluations << " evaluations (was 443)");
  REQUIRE(far);
  CHECK(far.solver_evaluations < 250);
}

TEST_CASE(
    "precondition_retries: the first optimisation unpreconditioned, the retries preconditioned",
    "[planner]") {
  // Issue 16: a plan that passes its first post-check is the unpreconditioned back end's, bit
  // for bit; a plan that needs a retry (the row of trunks: 439 evaluations, two
  // optimisations) spends far fewer on it.
  const understory::CylinderForest<double> forest(row_of_trunks());
  std::vector<Trunk<double>> beside = row_of_trunks();
  for (Trunk<double>& t : beside) t.center.y() += 3.0;
  const understory::CylinderForest<double> clear(beside);
  const State<double> start = row_start();
  understory::PlannerParams params;
  Planner plain(params);
  params.precondition_retries = true;
  Planner retried(params);
  const Eigen::Vector3d goal(9.0, 0.2, 1.2);
  const PlanResult a = plain.plan(forest, start, goal), b = retried.plan(forest, start, goal);
  INFO(a.message << ", " << b.message << ": " << a.solver_evaluations << " / "
                 << b.solver_evaluations << " evaluations, " << a.retries << " / " << b.retries
                 << " retries");
  REQUIRE(a);
  REQUIRE(b);
  REQUIRE(a.retries >= 1);
  // The first optimisation alone (no retry allowed): the same in both.
  understory::PlannerParams once = params;
  once.precondition_retries = false;
  once.max_retries = 0;
  const int first = Planner(once).plan(forest, start, goal).solver_evaluations;
  INFO("first optimisation " << first << " evaluations");
  CHECK(b.solver_evaluations - first < (a.solver_evaluations - first) / 2);
  const PlanResult c = plain.plan(clear, start, goal), d = retried.plan(clear, start, goal);
  REQUIRE(c);
  REQUIRE(d);
  REQUIRE(c.retries == 0);
  CHECK(d.retries == 0);
  CHECK(d.solver_evaluations == c.solver_evaluations);
  CHECK(d.trajectory.control_points() == c.trajectory.control_points());
}

TEST_CASE("astar_line_of_sight: a straight clear local problem needs no A* search and no pruning",
          "[planner]") {
  // Issue 16: with PlannerParams::astar_line_of_sight the A* first tests the segment
  // start -> local goal (AStarParams::line_of_sight_step = resolution / 2, the key waypoints'
  // sample step); when it is free the front end flies it as is. Without it the lattice path
  // wanders off the line and its pruning reads the field again.
  std::vector<Trunk<double>> trunks = row_of_trunks();
  for (Trunk<double>& t : trunks) t.center.y() += 3.0;  // beside the line, 2.5 m away
  const understory::CylinderForest<double> forest(trunks);
  std::size_t calls = 0;
  const State<double> start = row_start();
  understory::PlannerParams params;
  params.astar_line_of_sight = true;
  Planner planner(params);
  const Eigen::Vector3d goal(6.5, 0.4, 1.3);
  const PlanResult r = planner.plan(CountedForest{forest, &calls}, start, goal);
  INFO(r.message);
  REQUIRE(r);
  CHECK(r.astar_path == std::vector<Eigen::Vector3d>{start.position, goal});
  CHECK(r.key_waypoints == r.astar_path);
  CHECK(r.field_queries.key_waypoints == 0);
  CHECK(r.field_queries.total() == calls);
  // The default searches the lattice and prunes its path.
  Planner lattice;
  const PlanResult d = lattice.plan(forest, start, goal);
  REQUIRE(d);
  CHECK(d.astar_path.size() > 2);
  CHECK(d.field_queries.key_waypoints > 0);
}

TEST_CASE("field_model_radius: the back end reads the field model, the post-check the field",
          "[planner]") {
  // Issue 16: with the field model (1 cm) an unpreconditioned optimisation, whose
  // late iterations move the control points by far less than a centimetre, asks the field a
  // fraction of what it asks without; the plan it returns is checked on the field itself.
  const understory::CylinderForest<double> forest(row_of_trunks());
  const State<double> start = row_start();
  const Eigen::Vector3d goal(30.0, 0.2, 1.2);
  understory::PlannerParams model_params, exact_params;
  model_params.field_model_radius = 0.01;
  exact_params.field_model_radius = 0.0;
  std::size_t calls = 0;
  const PlanResult modelled =
      Planner(model_params).plan(CountedForest{forest, &calls}, start, goal);
  const PlanResult exact = Planner(exact_params).plan(forest, start, goal);
  INFO(modelled.message << " / " << exact.message << ": optimisation queries "
                        << modelled.field_queries.optimisation << " / "
                        << exact.field_queries.optimisation << ", evaluations "
                        << modelled.solver_evaluations << " / " << exact.solver_evaluations);
  REQUIRE(modelled);
  REQUIRE(exact);
  CHECK(modelled.field_queries.total() == calls);
  CHECK(2 * modelled.field_queries.optimisation < exact.field_queries.optimisation);
  // The same optimum within 1% and the same retries: re-centring the models at trial points
  // instead of at iterates (no DistanceMemory::commit) ends here with 3 retries, J 23.2
  // against 4.40 and nearly the exact optimisation's queries.
  CHECK(modelled.retries == exact.retries);
  CHECK(std::abs(modelled.cost.total - exact.cost.total) <= 0.01 * exact.cost.total);
  // The same post-check: the clearance sampled every 2 ms on the field itself.
  const auto& s = modelled.trajectory;
  double clearance = std::numeric_limits<double>::infinity();
  for (double t = 0.0; t <= s.duration(); t += 0.002)
    clearance = std::min(clearance, forest(s.position(t), nullptr));
  CHECK(clearance >= understory::PlannerParams{}.drone_radius);
  CHECK(modelled.min_clearance <= clearance + 1e-9);
}

TEST_CASE("field_model_radius: preconditioned passes ignore it", "[planner]") {
  const understory::CylinderForest<double> forest(row_of_trunks());
  const State<double> start = row_start();
  const Eigen::Vector3d goal(9.0, 0.2, 1.2);
  // precondition_back_end: every pass preconditioned here, none reads the model.
  understory::PlannerParams pre;
  pre.precondition_back_end = true;
  understory::PlannerParams pre_model = pre;
  pre_model.field_model_radius = 0.01;
  const PlanResult a = Planner(pre).plan(forest, start, goal);
  const PlanResult b = Planner(pre_model).plan(forest, start, goal);
  REQUIRE(a);
  REQUIRE(b);
  REQUIRE_FALSE(a.unpreconditioned_fallback);
  CHECK(b.trajectory.control_points() == a.trajectory.control_points());
  CHECK(b.field_queries.optimisation == a.field_queries.optimisation);
}

TEST_CASE("field_model_radius: ignored with field_lipschitz = 0, its check too", "[planner]") {
  // A field not vouched for (field_lipschitz = 0) is read at every point: no model serves a
  // column, so there is nothing to check where the solver stops and no evaluation is added.
  const understory::CylinderForest<double> forest(row_of_trunks());
  const State<double> start = row_start();
  understory::PlannerParams model, none;
  model.field_lipschitz = none.field_lipschitz = 0.0;
  model.field_model_radius = 0.01;
  none.field_model_radius = 0.0;
  const PlanResult a = Planner(model).plan(forest, start, Eigen::Vector3d(9.0, 0.2, 1.2));
  const PlanResult b = Planner(none).plan(forest, start, Eigen::Vector3d(9.0, 0.2, 1.2));
  REQUIRE(a);
  REQUIRE(b);
  CHECK(a.trajectory.control_points() == b.trajectory.control_points());
  CHECK(a.solver_evaluations == b.solver_evaluations);
  CHECK(a.field_queries.optimisation == b.field_queries.optimisation);
}

TEST_CASE("PlanResult::cost: the breakdown of the returned trajectory, from the plan's memory",
          "[planner]") {
  // Issue 16: the final cost breakdown reads the field in the last optimisation's frame with its
  // distance memory (exact skips and reuses, no model). field_lipschitz = 0 plans the same
  // trajectory bit for bit (the bound only saves queries) and queries every term of the
  // breakdown: the same breakdown, bit for bit, for a fraction of the queries.
  const understory::CylinderForest<double> forest(row_of_trunks());
  const State<double> start = row_start();
  understory::PlannerParams with_memory, every_query;
  with_memory.field_model_radius = every_query.field_model_radius = 0.0;
  every_query.field_lipschitz = 0.0;
  for (const double goal_x : {9.0, 30.0}) {
    const Eigen::Vector3d goal(goal_x, 0.2, 1.2);
    const PlanResult a = Planner(with_memory).plan(forest, start, goal);
    const PlanResult b = Planner(every_query).plan(forest, start, goal);
    REQUIRE(a);
    REQUIRE(b);
    REQUIRE(a.trajectory.control_points() == b.trajectory.control_points());
    INFO("goal x " << goal_x << ": final-cost queries " << a.field_queries.final_cost << " / "
                   << b.field_queries.final_cost);
    CHECK(2 * a.field_queries.final_cost < b.field_queries.final_cost);
    CHECK(a.cost.smoothness == b.cost.smoothness);
    CHECK(a.cost.collision == b.cost.collision);
    CHECK(a.cost.feasibility == b.cost.feasibility);
    CHECK(a.cost.speed == b.cost.speed);
    CHECK(a.cost.acceleration == b.cost.acceleration);
    CHECK(a.cost.total == b.cost.total);
  }
}
