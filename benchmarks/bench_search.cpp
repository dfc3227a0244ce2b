// Front-end stages on dense-forest local problems: A* (7 m horizon, 0.1 m lattice), key
// waypoints and the variable-step goal extension, each alone and chained. The world is the
// dense preset of sim/forest.hpp (about 1000 trunks/ha, radii 0.10-0.20 m) seen through the
// analytic CylinderForest field.
//
// Run (Release): bench_search --benchmark_repetitions=5 --benchmark_report_aggregates_only=true

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <ctime>
#include <vector>

#include "brute_force_problems.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/frontend/goal_extension.hpp"
#include "understory/search/astar.hpp"
#include "understory/search/key_waypoints.hpp"
#include "understory/sim/forest.hpp"

namespace {

using understory::Status;
using Vec = Eigen::Vector3d;

struct LocalProblem {
  Vec start, goal, box_min, box_max;
};

struct World {
  understory::CylinderForest<double> field;
  std::vector<LocalProblem> problems;
};

// The paper's route (0,0,0) -> (36,1,3) through seeded dense forests, cut into local
// problems: a start every 1.5 m along the route (nudged sideways until it is 0.5 m clear), the
// local goal 7 m ahead on the route (moved by the A* if it falls in a trunk's clearance), the
// box 1 m behind to 7.5 m ahead, +-3.5 m across, and from 0.5 m above the ground (at -1.5 m)
// to 4 m. The forests of several seeds are laid side by side 50 m apart in y so that one
// field serves every problem.
World make_world() {
  const Vec route_start(0, 0, 0), route_goal(36, 1, 3);
  const int seeds = 4;
  const double lane = 50.0;  // m between the forests of two seeds
  std::vector<understory::Trunk<double>> trunks;
  for (int k = 0; k < seeds; ++k) {
    understory::ForestParams fp = understory::ForestParams::dense();
    fp.seed = std::uint64_t(k + 1);
    for (understory::Trunk<double> t : understory::generate_forest(fp, route_start, route_goal)) {
      t.center.y() += lane * k;
      trunks.push_back(t);
    }
  }
  understory::CylinderForest<double>::Params cp;
  cp.ground_height = understory::ForestParams::dense().ground_height;
  World w{understory::CylinderForest<double>(trunks, cp), {}};
  const Vec dir = (route_goal - route_start).normalized();
  for (int k = 0; k < seeds; ++k) {
    const Vec offset(0, lane * k, 0);
    for (double s = 2.0; s + 7.0 < 36.0; s += 1.5) {
      Vec start = route_start + offset + s * dir;
      for (double dy = 0; w.field(start, nullptr) < 0.5; dy += 0.1) start.y() += dy;
      const Vec goal = route_start + offset + (s + 7.0) * dir;
      const Vec box_min(start.x() - 1.0, start.y() - 3.5, -1.0);
      const Vec box_max(start.x() + 7.5, start.y() + 3.5, 4.0);
      w.problems.push_back({start, goal, box_min, box_max});
    }
  }
  return w;
}

const World& world() {
  static const World w = make_world();
  return w;
}

// Per-problem thread CPU times of one benchmark run (the loop visits the problems in turn), so
// the spread over problems is reported beside Google Benchmark's mean: p50, p90, max in us.
// CPU rather than wall time: on the shared machine a wall-clock sample includes preemption.
double thread_cpu_us() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e6 * double(t.tv_sec) + 1e-3 * double(t.tv_nsec);
}

struct Spread {
  std::vector<double> us;
  explicit Spread(std::size_t reserve) { us.reserve(reserve); }
  void add(double sample_us) {
    if (us.size() < us.capacity()) us.push_back(sample_us);
  }
  void report(benchmark::State& state) {
    if (us.empty()) return;
    std::sort(us.begin(), us.end());
    auto q = [&](double p) { return us[std::size_t(p * double(us.size() - 1))]; };
    state.counters["cpu_p50_us"] = q(0.5);
    state.counters["cpu_p90_us"] = q(0.9);
    state.counters["cpu_p99_us"] = q(0.99);
    state.counters["cpu_max_us"] = us.back();
  }
};

// Args: lattice resolution (cm), tie_breaker * 100.
void BM_AStarDenseLocal(benchmark::State& state) {
  const World& w = world();
  understory::AStarParams<double> prm;
  prm.resolution = double(state.range(0)) / 100.0;
  prm.tie_breaker = double(state.range(1)) / 100.0;
  understory::AStar<double> astar(prm);
  // Untimed: lattice length against plain A* (w = 1, optimal) on every problem, in %; this
  // also warms up the buffers to the largest box.
  understory::AStarParams<double> plain_prm = prm;
  plain_prm.tie_breaker = 1.0;
  understory::AStar<double> plain(plain_prm);
  std::vector<double> excess;
  for (const LocalProblem& p : w.problems) {
    const double c = astar.search(w.field, p.start, p.goal, p.box_min, p.box_max).cost;
    const auto& r0 = plain.search(w.field, p.start, p.goal, p.box_min, p.box_max);
    if (r0.status == Status::success && r0.cost > 0) excess.push_back(100.0 * (c / r0.cost - 1));
  }
  std::sort(excess.begin(), excess.end());
  std::size_t i = 0, expanded = 0, solved = 0, runs = 0;
  Spread spread(100000);
  for (auto _ : state) {
    const LocalProblem& p = w.problems[i++ % w.problems.size()];
    const double t0 = thread_cpu_us();
    const auto& r = astar.search(w.field, p.start, p.goal, p.box_min, p.box_max);
    benchmark::DoNotOptimize(r.path.data());
    spread.add(thread_cpu_us() - t0);
    expanded += r.expanded_nodes;
    solved += r.status == Status::success;
    ++runs;
  }
  state.counters["expanded"] = double(expanded) / double(runs);
  state.counters["solved"] = double(solved) / double(runs);
  state.counters["problems"] = double(w.problems.size());
  if (!excess.empty()) {
    state.counters["excess_p50_pct"] = excess[excess.size() / 2];
    state.counters["excess_max_pct"] = excess.back();
  }
  spread.report(state);
}
BENCHMARK(BM_AStarDenseLocal)
    ->Args({10, 120})
    ->Args({10, 105})
    ->Args({10, 100})
    ->Args({20, 120})
    ->Unit(benchmark::kMicrosecond);

struct Paths {
  std::vector<std::vector<Vec>> astar, waypoints;
};

const Paths& paths() {
  static const Paths p = [] {
    Paths out;
    const World& w = world();
    understory::AStar<double> astar;
    for (const LocalProblem& q : w.problems) {
      const auto& r = astar.search(w.field, q.start, q.goal, q.box_min, q.box_max);
      if (r.status != Status::success) continue;
      out.astar.push_back(r.path);
      std::vector<Vec> wps;
      understory::key_waypoints(w.field, r.path, 0.5, 0.05, wps);
      out.waypoints.push_back(wps);
    }
    return out;
  }();
  return p;
}

void BM_KeyWaypoints(benchmark::State& state) {
  const World& w = world();
  const Paths& p = paths();
  std::vector<Vec> wps;
  wps.reserve(256);
  std::size_t i = 0, kept = 0, runs = 0;
  for (auto _ : state) {
    const std::vector<Vec>& path = p.astar[i++ % p.astar.size()];
    understory::key_waypoints(w.field, path, 0.5, 0.05, wps);
    benchmark::DoNotOptimize(wps.data());
    kept += wps.size();
    ++runs;
  }
  state.counters["kept"] = double(kept) / double(runs);
}
BENCHMARK(BM_KeyWaypoints)->Unit(benchmark::kMicrosecond);

void BM_GoalExtension(benchmark::State& state) {
  const World& w = world();
  const Paths& p = paths();
  understory::GoalExtensionParams<double> prm;
  prm.fixed_step = state.range(0) != 0;
  std::vector<Vec> pts;
  pts.reserve(256);
  std::size_t i = 0, n = 0, runs = 0;
  for (auto _ : state) {
    understory::extend_goal(w.field, p.waypoints[i++ % p.waypoints.size()], prm, pts);
    benchmark::DoNotOptimize(pts.data());
    n += pts.size();
    ++runs;
  }
  state.counters["points"] = double(n) / double(runs);
}
BENCHMARK(BM_GoalExtension)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// The whole front end as the planner chains it: A*, pruning, extension.
void BM_FrontEndDenseLocal(benchmark::State& state) {
  const World& w = world();
  understory::AStar<double> astar;
  std::vector<Vec> wps, pts;
  for (const LocalProblem& p : w.problems) {
    const auto& r = astar.search(w.field, p.start, p.goal, p.box_min, p.box_max);
    understory::key_waypoints(w.field, r.path, 0.5, 0.05, wps);
    understory::extend_goal(w.field, wps, understory::GoalExtensionParams<double>{}, pts);
  }
  std::size_t i = 0;
  Spread spread(100000);
  for (auto _ : state) {
    const LocalProblem& p = w.problems[i++ % w.problems.size()];
    const double t0 = thread_cpu_us();
    const auto& r = astar.search(w.field, p.start, p.goal, p.box_min, p.box_max);
    if (r.status == Status::success) {
      understory::key_waypoints(w.field, r.path, 0.5, 0.05, wps);
      understory::extend_goal(w.field, wps, understory::GoalExtensionParams<double>{}, pts);
    }
    benchmark::DoNotOptimize(pts.data());
    spread.add(thread_cpu_us() - t0);
  }
  spread.report(state);
}
BENCHMARK(BM_FrontEndDenseLocal)->Unit(benchmark::kMicrosecond);

// Issue 16, the front half of a plan on the expensive field of bench_planner's
// BM_PlanBruteForce (the same 200 problems): Planner::plan on each, twice, and the medians
// over the calls of the stage times of PlanResult::timings (wall clock, ms): astar_p50_ms,
// front_p50_ms (key waypoints + goal extension + speed profile + initial fits),
// half_p50_ms (the two summed per plan), optim_p50_ms, and the thread CPU time of the whole
// plan, cpu_p50_ms. Mean field queries per plan of the A* and the front end (deterministic)
// from one untimed pass. Args: trees per hectare, PlannerParams::precondition_back_end.
// Compiles against older commits too (bench_planner's problems, PlanResult::field_queries).
void BM_FrontHalfBruteForce(benchmark::State& state) {
  const auto problems = bench::make_brute_force_problems(double(state.range(0)));
  understory::PlannerParams params;
  params.precondition_back_end = state.range(1) != 0;
  understory::Planner planner(params);
  double q_astar = 0, q_keys = 0, q_ext = 0;
  for (const auto& p : problems) {
    const understory::PlanResult r = planner.plan(p.field, p.start, p.goal);
    q_astar += double(r.field_queries.astar);
    q_keys += double(r.field_queries.key_waypoints);
    q_ext += double(r.field_queries.extension);
  }
  std::vector<double> astar, front, half, optim, cpu;
  std::size_t k = 0;
  for (auto _ : state) {
    const auto& p = problems[k++ % problems.size()];
    const double t0 = thread_cpu_us();
    const understory::PlanResult r = planner.plan(p.field, p.start, p.goal);
    cpu.push_back(1e-3 * (thread_cpu_us() - t0));
    benchmark::DoNotOptimize(r.trajectory);
    const understory::PlanTimings& t = r.timings;
    astar.push_back(t.astar_ms);
    front.push_back(t.extension_ms + t.fit_ms);
    half.push_back(t.astar_ms + t.extension_ms + t.fit_ms);
    optim.push_back(t.optimization_ms);
  }
  auto median = [](std::vector<double>& v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
  };
  state.counters["astar_p50_ms"] = median(astar);
  state.counters["front_p50_ms"] = median(front);
  state.counters["half_p50_ms"] = median(half);
  state.counters["optim_p50_ms"] = median(optim);
  state.counters["cpu_p50_ms"] = median(cpu);
  const double n = double(problems.size());
  state.counters["q_astar"] = q_astar / n;
  state.counters["q_keys"] = q_keys / n;
  state.counters["q_ext"] = q_ext / n;
}
BENCHMARK(BM_FrontHalfBruteForce)
    ->Args({600, 1})
    ->Args({1400, 1})
    ->Args({600, 0})
    ->Args({1400, 0})
    ->Iterations(400)
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
