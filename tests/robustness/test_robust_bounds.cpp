// Issue 15: bounded and honest. Every plan() ends within its time budget (or on its cancel
// flag), every parameter whose size drives work or memory is range-checked with a message that
// names it, nothing hangs or throws, and no status claims more than was shown. Table:
// docs/robustness.md, "Bounds (issue 15)".
#include <catch2/catch.hpp>

#include <atomic>
#include <chrono>
#include <climits>
#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "../fuzz/plan_invariants.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/field/voxel_esdf.hpp"
#include "understory/planner/planner.hpp"

using understory::CylinderForest;
using understory::Planner;
using understory::PlannerParams;
using understory::PlanResult;
using understory::State;
using understory::Status;
using understory::Trunk;
using understory::VoxelEsdf;
using understory_test::check_plan;

namespace {

Trunk<double> trunk(double x, double y, double r = 0.15) {
  Trunk<double> t;
  t.center = Eigen::Vector2d(x, y);
  t.radius = r;
  t.base = -2.0;
  t.top = 10.0;
  return t;
}

std::vector<Trunk<double>> small_forest() {
  return {trunk(2.0, 0.3), trunk(3.5, -0.8), trunk(4.5, 1.0), trunk(3.0, 2.0)};
}

State<double> at(const Eigen::Vector3d& p) {
  State<double> s;
  s.position = p;
  return s;
}

// A forest that spins `spin_us` per query (a slow map), and can block its first caller until
// released (for the sharing test). Counts its queries.
struct SlowField {
  const CylinderForest<double>* forest;
  double spin_us = 200.0;
  mutable std::atomic<long> queries{0};
  std::atomic<bool>* entered = nullptr;  // set on the first query
  std::atomic<bool>* release = nullptr;  // the first query waits for it
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    if (queries.fetch_add(1) == 0 && entered != nullptr) {
      entered->store(true);
      while (!release->load()) std::this_thread::yield();
    }
    const auto until =
        std::chrono::steady_clock::now() + std::chrono::duration<double, std::micro>(spin_us);
    while (std::chrono::steady_clock::now() < until) {
    }
    return (*forest)(p, g);
  }
};

std::string why(const PlannerParams& p) {
  return Planner::check_params(p);
}

}  // namespace

TEST_CASE("robust bounds: plan() ends within its time budget on a slow field",
          "[robustness][bounds][budget]") {
  const CylinderForest<double> forest(small_forest());
  SlowField slow{&forest};
  PlannerParams p;
  p.time_budget = 0.02;
  Planner planner(p);
  const auto t0 = std::chrono::steady_clock::now();
  const PlanResult r = planner.plan(slow, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1));
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  INFO(understory::to_string(r.status) << ": " << r.message << ", " << slow.queries << " queries");
  // A full plan needs thousands of 200 us queries (> 0.2 s): the budget must stop it.
  CHECK(r.status == Status::deadline_exceeded);
  CHECK_FALSE(r.trajectory.valid());
  CHECK(r.message.find("time budget") != std::string::npos);
  // Not a timing claim (bench_budget measures the overshoot): only that it did not run on.
  CHECK(wall < 1.0);
  CHECK(check_plan(r, forest.trunks(), std::nullopt, at(Eigen::Vector3d(0, 0, 1)), p).error == "");

  // The same plan with a budget it fits in succeeds and is checked.
  slow.spin_us = 0.0;
  p.time_budget = 60.0;
  planner.set_params(p);
  const PlanResult ok = planner.plan(slow, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1));
  CHECK(ok.status == Status::success);
}

TEST_CASE("robust bounds: a plan whose fit has thousands of points ends within its budget",
          "[robustness][bounds][budget]") {
  // a_max = 0.01 m/s^2 (accepted: the floor is 0.00114) on a 30 m goal: the speed profile
  // gives 2,776 extended points. The fit is not polled by the deadline; its sparse QR took
  // 15.3 s for them (plan() returned deadline_exceeded 15.28 s past a 0.05 s budget), the
  // banded QR takes milliseconds.
  const CylinderForest<double> forest(small_forest());
  PlannerParams p;
  p.a_max = 0.01;
  p.time_budget = 0.05;
  Planner planner(p);
  const State<double> start = at(Eigen::Vector3d(0, 0, 1));
  const auto t0 = std::chrono::steady_clock::now();
  const PlanResult r = planner.plan(forest, start, Eigen::Vector3d(30, 0, 1));
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  INFO(understory::to_string(r.status) << ": " << r.message << ", " << r.extended_points.size()
                                       << " points, fit " << r.timings.fit_ms << " ms");
  CHECK((r.status == Status::deadline_exceeded || r.status == Status::success));
  // Not a timing claim (bench_budget measures the overshoot): only that it did not run on.
  CHECK(wall < 1.0);
  CHECK(check_plan(r, forest.trunks(), std::nullopt, start, p).error == "");
}

TEST_CASE("robust bounds: a_max above its floor whose profile still exceeds kMaxKnots is named",
          "[robustness][bounds]") {
  // check_params' a_max floor (0.00114 m/s^2 at the defaults) is necessary, not sufficient:
  // from 1 m/s toward a stop 3.5 m away the profile ramps by 0.7 a_max dt per extension
  // segment and needs more than kMaxKnots points. plan() names it, at once, without a
  // trajectory.
  const CylinderForest<double> forest(small_forest());
  PlannerParams p;
  p.a_max = 0.0012;
  REQUIRE(why(p).empty());
  p.a_max = 0.0011;
  REQUIRE_FALSE(why(p).empty());
  p.a_max = 0.0012;
  Planner planner(p);
  State<double> start = at(Eigen::Vector3d(0, 0, 1));
  start.velocity = Eigen::Vector3d(1, 0, 0);
  const auto t0 = std::chrono::steady_clock::now();
  const PlanResult r = planner.plan(forest, start, Eigen::Vector3d(3.5, 0, 1));
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  INFO(understory::to_string(r.status) << ": " << r.message);
  CHECK(r.status == Status::invalid_parameters);
  CHECK(r.message.find("a_max") != std::string::npos);
  CHECK_FALSE(r.trajectory.valid());
  CHECK(wall < 1.0);  // not a timing claim: only that it did not run on
}

TEST_CASE("robust bounds: the cancel flag stops plan() from another thread",
          "[robustness][bounds][budget]") {
  const CylinderForest<double> forest(small_forest());
  std::atomic<bool> cancel{true};
  PlannerParams p;
  p.time_budget = 60.0;
  Planner planner(p);
  planner.set_cancel_flag(&cancel);
  SECTION("set before the call") {
    const PlanResult r =
        planner.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1));
    CHECK(r.status == Status::cancelled);
    CHECK_FALSE(r.trajectory.valid());
  }
  SECTION("set by another thread during a slow plan") {
    cancel = false;
    SlowField slow{&forest};
    std::thread canceller([&] {
      while (slow.queries.load() < 20) std::this_thread::yield();
      cancel = true;
    });
    const PlanResult r = planner.plan(slow, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1));
    canceller.join();
    CHECK(r.status == Status::cancelled);
    CHECK_FALSE(r.trajectory.valid());
  }
  SECTION("removed again") {
    planner.set_cancel_flag(nullptr);
    CHECK(planner.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1)).status ==
          Status::success);
  }
}

namespace {
// The forest, with the cancel flag raised at query number `trigger` (0: never); counts the
// queries made after it.
struct TriggeringField {
  const CylinderForest<double>* forest;
  std::atomic<bool>* cancel;
  long trigger = 0;
  mutable long queries = 0;
  mutable long after_trigger = 0;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    ++queries;
    if (trigger > 0 && queries > trigger) ++after_trigger;
    if (queries == trigger) cancel->store(true);
    return (*forest)(p, g);
  }
};
}  // namespace

TEST_CASE("robust bounds: a stop inside one large cost evaluation comes within 16 queries",
          "[robustness][bounds][budget]") {
  // a_max = 0.01 m/s^2 toward 30 m: ~2,800 control points, so one cost evaluation asks the
  // field ~2,800 times. The deadline used to be read only between evaluations, so a stop
  // that came during one ran on for the rest of it (6,040 late queries in bench_budget).
  // Every query now polls it (Deadline::kPollPeriod = 16). The plan is deterministic, so a
  // first, unstopped run tells which query numbers fall inside the optimisation.
  const CylinderForest<double> forest(small_forest());
  std::atomic<bool> cancel{false};
  PlannerParams p;
  p.a_max = 0.01;
  p.time_budget = 60.0;
  p.field_model_radius = 0.0;  // every evaluation reads the field at its thousands of points
  const State<double> start = at(Eigen::Vector3d(0, 0, 1));
  const Eigen::Vector3d goal(30, 0, 1);
  Planner planner(p);
  planner.set_cancel_flag(&cancel);
  TriggeringField probe{&forest, &cancel};
  const PlanResult full = planner.plan(probe, start, goal);
  REQUIRE(full.status == Status::success);
  const auto& q = full.field_queries;
  const long before = static_cast<long>(q.start + q.astar + q.key_waypoints + q.extension);
  INFO("queries by stage: before the optimisation " << before << ", optimisation "
                                                    << q.optimisation);
  REQUIRE(q.optimisation > 20000);  // several evaluations of thousands of points
  for (const double fraction : {0.1, 0.37, 0.5, 0.83}) {
    cancel = false;
    TriggeringField field{&forest, &cancel};
    field.trigger = before + static_cast<long>(fraction * static_cast<double>(q.optimisation));
    const PlanResult r = planner.plan(field, start, goal);
    INFO("trigger at optimisation query " << field.trigger - before << ": "
                                          << understory::to_string(r.status) << ", "
                                          << field.after_trigger << " queries after the flag");
    CHECK(r.status == Status::cancelled);
    CHECK_FALSE(r.trajectory.valid());
    CHECK(field.after_trigger <= static_cast<long>(understory::Deadline::kPollPeriod));
  }
}

TEST_CASE("robust bounds: a concurrent plan() on one Planner is refused with planner_busy",
          "[robustness][bounds][threads]") {
  const CylinderForest<double> forest(small_forest());
  std::atomic<bool> entered{false}, release{false};
  SlowField blocking{&forest, 0.0};
  blocking.entered = &entered;
  blocking.release = &release;
  PlannerParams p;
  p.time_budget = 60.0;
  Planner planner(p);
  PlanResult first;
  std::thread worker([&] {
    first = planner.plan(blocking, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1));
  });
  while (!entered.load()) std::this_thread::yield();
  // The worker is inside plan() (blocked in its first field query).
  const PlanResult second =
      planner.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1));
  release = true;
  worker.join();
  CHECK(second.status == Status::planner_busy);
  CHECK_FALSE(second.trajectory.valid());
  CHECK(first.status == Status::success);
  // Free again once the first call returned; a copy is never busy.
  CHECK(planner.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1)).status ==
        Status::success);
  Planner copy = planner;
  CHECK(copy.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1)).status ==
        Status::success);
}

TEST_CASE("robust bounds: parameters that drive work or memory have upper bounds",
          "[robustness][bounds][params]") {
  auto rejected = [](auto change, const char* name) {
    PlannerParams p;
    change(p);
    const std::string message = why(p);
    INFO(name << ": " << message);
    CHECK(message.find(name) != std::string::npos);
    const CylinderForest<double> forest(small_forest());
    const auto t0 = std::chrono::steady_clock::now();
    const PlanResult r =
        Planner(p).plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1));
    CHECK(r.status == Status::invalid_parameters);
    CHECK(r.message.find(name) != std::string::npos);
    CHECK(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < 1.0);
  };
  // Issue 15, class 1 and 2 reproductions, and their neighbours.
  rejected([](PlannerParams& p) { p.check_step = 1e-300; }, "check_step");
  rejected([](PlannerParams& p) { p.check_step = 1e-9; }, "check_step");
  rejected([](PlannerParams& p) { p.check_step = 5.0; }, "check_step");
  rejected([](PlannerParams& p) { p.dt_shrink = 0.9999999; }, "dt_shrink");
  rejected([](PlannerParams& p) { p.dt_shrink = 1e-300; }, "dt_shrink");
  rejected(
      [](PlannerParams& p) {
        p.dt_shrink = 0.99;
        p.min_dt_fraction = 1e-3;  // 688 attempts
      },
      "dt_shrink");
  rejected([](PlannerParams& p) { p.min_dt_fraction = 1e-300; }, "min_dt_fraction");
  rejected(
      [](PlannerParams& p) {
        p.collision_weight_raise = 1;
        p.max_retries = INT_MAX;
      },
      "max_retries");
  rejected([](PlannerParams& p) { p.collision_weight_raise = 1e300; }, "collision_weight_raise");
  rejected([](PlannerParams& p) { p.time_stretch = 1e300; }, "time_stretch");
  rejected([](PlannerParams& p) { p.a_max = 1e-300; }, "a_max");
  rejected([](PlannerParams& p) { p.a_max = 1e-4; }, "a_max");
  rejected(
      [](PlannerParams& p) {
        p.s_min = 1e-6;
        p.s_max = 1e-6;
      },
      "s_min");
  rejected([](PlannerParams& p) { p.dt = 1e-300; }, "dt");
  rejected([](PlannerParams& p) { p.dt = 1e300; }, "dt");
  rejected([](PlannerParams& p) { p.resolution = 1e-4; }, "resolution");
  rejected([](PlannerParams& p) { p.horizon = 1e6; }, "horizon");
  rejected([](PlannerParams& p) { p.time_budget = 0; }, "time_budget");
  rejected([](PlannerParams& p) { p.time_budget = 1e9; }, "time_budget");
  rejected([](PlannerParams& p) { p.solver.memory = INT_MAX; }, "solver.memory");
  rejected([](PlannerParams& p) { p.solver.past = INT_MAX; }, "solver.past");
  rejected([](PlannerParams& p) { p.solver.max_iterations = INT_MAX; }, "solver.max_iterations");
  rejected([](PlannerParams& p) { p.solver.max_line_search_trials = INT_MAX; },
           "solver.max_line_search_trials");
  rejected([](PlannerParams& p) { p.field_model_radius = -0.01; }, "field_model_radius");
  rejected([](PlannerParams& p) { p.field_model_radius = 0.2; }, "field_model_radius");
  // A NaN names the parameter too (status non_finite_input, as for every other input).
  PlannerParams nan_model;
  nan_model.field_model_radius = std::numeric_limits<double>::quiet_NaN();
  CHECK(why(nan_model).find("field_model_radius") != std::string::npos);
  PlannerParams nan;
  nan.time_budget = std::numeric_limits<double>::quiet_NaN();
  CHECK(why(nan).find("time_budget") != std::string::npos);
  CHECK(Planner::parameter_status(nan) == Status::non_finite_input);
  // The defaults and the paper's high-speed setting are inside every range.
  CHECK(why(PlannerParams{}) == "");
  PlannerParams fast;
  fast.s_max = fast.v_max = 3.0;
  CHECK(why(fast) == "");
}

TEST_CASE("robust bounds: retries cannot overflow on the way to a verdict",
          "[robustness][bounds][retries]") {
  // Issue 15, class 5: max_retries = 600 on a thin-trunk input raised lambda2 by 4^k until it
  // overflowed and the solver reported non_finite_input. The weight now stops at 1e12 times
  // its start, and the verdict is the post-check's.
  CylinderForest<double> forest({trunk(0.75, 0, 0.3)});
  State<double> s = at(Eigen::Vector3d(0, 0, 1));
  s.velocity = Eigen::Vector3d(6.0, 0, 0);
  PlannerParams p;
  p.time_budget = 60.0;
  p.max_retries = 600;
  Planner planner(p);
  const PlanResult r = planner.plan(forest, s, Eigen::Vector3d(0, 5, 1));
  INFO(understory::to_string(r.status) << " " << r.message);
  CHECK(r.status == Status::unsafe_after_retries);
  CHECK(r.retries < 600);  // stopped at the weight ceiling, not by running all of them
  CHECK(r.message.find("ceiling") != std::string::npos);
  CHECK(check_plan(r, forest.trunks(), std::nullopt, s, p).error == "");

  // Time stretches: with no feasibility term and no tolerance the optimiser overshoots the
  // limits and the post-check stretches time; dt stops at 100 x its first value.
  const CylinderForest<double> empty(std::vector<Trunk<double>>{});
  p.max_retries = 1000;
  p.weights.feasibility = 0.0;
  p.limit_tolerance = 0.0;
  p.v_max = p.s_max = 0.3;
  p.s_min = 0.2;
  p.a_max = 0.05;
  planner.set_params(p);
  const State<double> rest = at(Eigen::Vector3d(0, 0, 1));
  const PlanResult stretched = planner.plan(empty, rest, Eigen::Vector3d(6, 0, 1));
  INFO(understory::to_string(stretched.status)
       << " " << stretched.message << " after " << stretched.retries << " retries");
  CHECK((stretched.status == Status::success || stretched.status == Status::infeasible_limits));
  CHECK(stretched.retries <= 21);  // 1.25^21 > 100
  CHECK(check_plan(stretched, empty.trunks(), std::nullopt, rest, p).error == "");
}

TEST_CASE("robust bounds: statuses and messages say what happened",
          "[robustness][bounds][messages]") {
  const CylinderForest<double> forest(small_forest());
  Planner planner;
  SECTION("start_time NaN with a static field is ignored, as planner.hpp documents") {
    const PlanResult a =
        planner.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1),
                     std::numeric_limits<double>::quiet_NaN());
    INFO(a.message);
    CHECK(a.status == Status::success);
    CHECK(a.start_time == 0.0);
    const PlanResult b =
        planner.plan(forest, at(Eigen::Vector3d(0, 0, 1)), Eigen::Vector3d(6, 0, 1),
                     std::numeric_limits<double>::infinity());
    CHECK(b.status == Status::success);
  }
  SECTION("a world at 1e16 m is refused with the reason") {
    std::vector<Trunk<double>> far = small_forest();
    for (auto& t : far) t.center.x() += 1e8;  // the forest itself stays within its limit
    const CylinderForest<double> shifted(far);
    const PlanResult r =
        planner.plan(shifted, at(Eigen::Vector3d(1e16, 0, 1)), Eigen::Vector3d(1e16 + 6, 0, 1));
    INFO(r.message);
    CHECK(r.status == Status::invalid_parameters);
    CHECK(r.message.find("local frame") != std::string::npos);
    CHECK(r.message.find("apart") != std::string::npos);
    // 1e6 m (tested in test_robust_planner) stays well inside.
    CHECK(Planner::max_coordinate(0.1) > 1e8);
  }
}

TEST_CASE("robust bounds: VoxelEsdf sizes beyond its byte limit are refused, never bad_alloc",
          "[robustness][bounds][esdf]") {
  auto grid = [](int x, int y, int z) {
    VoxelEsdf<double>::Params p;
    p.size = Eigen::Vector3i(x, y, z);
    return p;
  };
  for (const auto& p : {grid(23170, 23170, 4), grid(1000, 1000, 1000), grid(600, 600, 600)}) {
    const VoxelEsdf<double> esdf(p);  // must not throw
    INFO(p.size.transpose() << ": " << esdf.message());
    CHECK(esdf.status() == Status::invalid_parameters);
    CHECK(std::string(esdf.message()).find("max_bytes") != std::string::npos);
    CHECK(esdf(Eigen::Vector3d(1, 1, 1), nullptr) == 2.0);  // empty grid: the outside value
  }
  // The limit is a parameter: the same grid fits when allowed, a small one fits always.
  VoxelEsdf<double>::Params small = grid(64, 64, 32);
  CHECK(VoxelEsdf<double>(small).status() == Status::success);
  small.max_bytes = 1000.0;
  CHECK(VoxelEsdf<double>(small).status() == Status::invalid_parameters);
  VoxelEsdf<double>::Params far;
  far.origin = Eigen::Vector3d(1e300, 0, 0);
  const VoxelEsdf<double> far_grid(far);
  CHECK(far_grid.status() == Status::invalid_parameters);
  CHECK(std::string(far_grid.message()).find("origin") != std::string::npos);
}

TEST_CASE("robust bounds: VoxelEsdf::recenter refuses an absurd origin and keeps the map",
          "[robustness][bounds][esdf]") {
  // Issue 15, class 4: recenter({1.7e308, 0, 0}) then recenter({0, 0, 0}) left the origin NaN,
  // status() success, every query "free", and plan() succeeded on a map without obstacles.
  VoxelEsdf<double>::Params p;
  p.size = Eigen::Vector3i(40, 40, 20);
  VoxelEsdf<double> esdf(p);
  esdf.set_occupied(Eigen::Vector3i(20, 20, 10));
  esdf.update();
  const double before = esdf(Eigen::Vector3d(2.05, 2.05, 1.05), nullptr);
  CHECK(before < 0.0);
  const double kInf = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& o :
       {Eigen::Vector3d(1.7e308, 0, 0), Eigen::Vector3d(-1e300, 0, 0), Eigen::Vector3d(0, 2e9, 0),
        Eigen::Vector3d(kInf, 0, 0), Eigen::Vector3d(std::nan(""), 0, 0)}) {
    CHECK_FALSE(esdf.recenter(o));
    CHECK(esdf.params().origin == Eigen::Vector3d::Zero());
  }
  CHECK(esdf.recenter(Eigen::Vector3d::Zero()));
  CHECK(esdf.params().origin.allFinite());
  CHECK(esdf(Eigen::Vector3d(2.05, 2.05, 1.05), nullptr) == before);
  CHECK(esdf.status() == Status::success);
  // A plan from inside the obstacle is still refused on the map.
  CHECK(Planner()
            .plan(esdf, at(Eigen::Vector3d(2.05, 2.05, 1.05)), Eigen::Vector3d(3, 3, 1))
            .status == Status::start_in_collision);
}

TEST_CASE("robust bounds: CylinderForest inputs that hung its build are refused at once",
          "[robustness][bounds][forest]") {
  // Issue 15, class 2: one trunk of radius 1e-20, or any world offset by 1e18 m, gave a
  // candidate-grid cell of 0 and `h *= 1.5` for ever.
  auto built = [](std::vector<Trunk<double>> trunks, CylinderForest<double>::Params params = {}) {
    const auto t0 = std::chrono::steady_clock::now();
    CylinderForest<double> forest(std::move(trunks), params);
    CHECK(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < 1.0);
    return forest;
  };
  const auto tiny = built({trunk(3.0, 0.0, 1e-20)});
  CHECK(tiny.status() == Status::invalid_parameters);
  CHECK(std::string(tiny.message()).find("radius") != std::string::npos);
  std::vector<Trunk<double>> offset = small_forest();
  for (auto& t : offset) t.center.x() += 1e18;
  const auto far = built(offset);
  CHECK(far.status() == Status::invalid_parameters);
  CHECK(std::string(far.message()).find("1e9") != std::string::npos);
  CylinderForest<double>::Params cells;
  cells.cell_size = 1e-300;
  const auto fine = built(small_forest(), cells);
  CHECK(fine.status() == Status::invalid_parameters);
  CHECK(std::string(fine.message()).find("cell_size") != std::string::npos);
  cells.cell_size = 1e300;
  CHECK(built(small_forest(), cells).status() == Status::invalid_parameters);
  // At the limits the build still terminates and answers exactly.
  const auto small_r = built({trunk(3.0, 0.0, 1e-6)});
  CHECK(small_r.status() == Status::success);
  CHECK(small_r(Eigen::Vector3d(4.0, 0, 1), nullptr) == Approx(1.0 - 1e-6));
  std::vector<Trunk<double>> edge = small_forest();
  for (auto& t : edge) t.center.x() += 1e9 - 10.0;
  const auto at_limit = built(edge);
  CHECK(at_limit.status() == Status::success);
  CHECK(std::isfinite(at_limit(Eigen::Vector3d(1e9 - 8.0, 0.3, 1), nullptr)));
}
