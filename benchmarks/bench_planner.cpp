// Planning time of one Planner::plan call on dense-forest local problems (issue 6):
// 7 m horizon, 0.1 m lattice, start states drawn along the paper's start->goal corridor.
// Two fields: the analytic CylinderForest (exact) and a VoxelEsdf built from the same trunks
// (what the flight uses). Counters: per-stage means and total median / p99 over the set.
// BM_PlanBruteForce (issue 16): the caller's field is expensive, as a KD-tree or an FCL
// distance is: a functor that scans 100 trunks per query. Counters: field queries per plan
// (median, p99, by stage) and CPU time per plan (median, p99) at 600, 1000, 1400 trees/ha.
// BM_ReplanBruteForce: the same problems and field in a replanning loop (0.1 s cycles), cold
// against PlannerParams::warm_start.
#include <benchmark/benchmark.h>

#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <random>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <understory/sim/forest.hpp>
#include <understory/understory.hpp>

#include "brute_force_problems.hpp"  // the problems of BM_PlanBruteForce (shared with bench_search)

namespace {

struct Problem {
  understory::State<double> start;
  Eigen::Vector3d goal;
};

const std::vector<understory::Trunk<double>>& dense_trunks() {
  static const auto trunks = understory::generate_forest(
      understory::ForestParams::dense(), Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(36, 1, 3));
  return trunks;
}

std::vector<Problem> make_problems(const understory::CylinderForest<double>& forest, int count) {
  std::mt19937_64 rng(42);
  auto unit = [&] { return understory::uniform_unit(rng); };
  std::vector<Problem> problems;
  while (static_cast<int>(problems.size()) < count) {
    Problem p;
    p.start.position = Eigen::Vector3d(30.0 * unit(), 4.0 * (unit() - 0.5), 3.0 * unit());
    if (forest(p.start.position, nullptr) < 0.6) continue;
    const double speed = 2.0 * unit(), heading = 0.8 * (unit() - 0.5);
    p.start.velocity = speed * Eigen::Vector3d(std::cos(heading), std::sin(heading), 0.0);
    p.goal = Eigen::Vector3d(36.0, 1.0, 3.0);
    problems.push_back(p);
  }
  return problems;
}

template <typename Params, typename = void>
struct has_field_model : std::false_type {};
template <typename Params>
struct has_field_model<Params, std::void_t<decltype(std::declval<Params>().field_model_radius)>>
    : std::true_type {};

// PlannerParams::field_model_radius = radius (m) where the commit has it, else its default;
// a NaN radius keeps the default.
template <typename Params>
void set_field_model(Params& p, double radius) {
  if constexpr (has_field_model<Params>::value) {
    if (!std::isnan(radius)) p.field_model_radius = radius;
  }
  (void)p;
  (void)radius;
}
constexpr double kDefaultModel = std::numeric_limits<double>::quiet_NaN();

template <typename Field>
void run(benchmark::State& state, const Field& field, const std::vector<Problem>& problems) {
  // Arg 0 More-Thuente (the default), 1 Lewis-Overton, 2 More-Thuente with the field model
  // (1 cm; the default since session 11), 3 More-Thuente without it.
  understory::PlannerParams params;
  params.solver.line_search = state.range(0) == 1 ? understory::LineSearch::lewis_overton
                                                  : understory::LineSearch::more_thuente;
  set_field_model(params, state.range(0) == 2 ? 0.01 : state.range(0) == 3 ? 0.0 : kDefaultModel);
  state.SetLabel(std::string(understory::to_string(params.solver.line_search)) +
                 (state.range(0) == 2   ? " + field model"
                  : state.range(0) == 3 ? " without field model"
                                        : ""));
  understory::Planner planner(params);
  for (const auto& p : problems) planner.plan(field, p.start, p.goal);  // warm the buffers
  std::vector<double> totals;
  totals.reserve(problems.size() * 64);
  double astar = 0, extension = 0, optimisation = 0, check = 0;
  int successes = 0, calls = 0;
  long evaluations = 0;
  std::size_t k = 0;
  for (auto _ : state) {
    const auto& p = problems[k++ % problems.size()];
    // Per-call percentiles from this thread's CPU time: the wall-clock timings in PlanResult
    // also count preemption, which on a shared 2-core machine dominates the tail.
    timespec t0{}, t1{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
    const understory::PlanResult r = planner.plan(field, p.start, p.goal);
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1);
    benchmark::DoNotOptimize(r.trajectory);
    totals.push_back(1e3 * (t1.tv_sec - t0.tv_sec) + 1e-6 * (t1.tv_nsec - t0.tv_nsec));
    astar += r.timings.astar_ms;
    extension += r.timings.extension_ms + r.timings.fit_ms;
    optimisation += r.timings.optimization_ms;
    check += r.timings.check_ms;
    successes += r ? 1 : 0;
    evaluations += r.solver_evaluations;
    ++calls;
  }
  std::sort(totals.begin(), totals.end());
  auto percentile = [&](double q) {
    return totals[std::min(totals.size() - 1, static_cast<std::size_t>(q * totals.size()))];
  };
  state.counters["cpu_p50_ms"] = percentile(0.5);
  state.counters["cpu_p99_ms"] = percentile(0.99);
  state.counters["astar_ms"] = astar / calls;
  state.counters["front_ms"] = extension / calls;
  state.counters["optim_ms"] = optimisation / calls;
  state.counters["check_ms"] = check / calls;
  state.counters["success"] = double(successes) / calls;
  state.counters["evals"] = double(evaluations) / calls;
}

void BM_PlanDenseAnalytic(benchmark::State& state) {
  static const understory::CylinderForest<double> forest(dense_trunks());
  static const auto problems = make_problems(forest, 100);
  run(state, forest, problems);
}
BENCHMARK(BM_PlanDenseAnalytic)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Arg(3)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);

void BM_PlanDenseVoxelEsdf(benchmark::State& state) {
  static const understory::CylinderForest<double> forest(dense_trunks());
  static const auto problems = make_problems(forest, 100);
  // A 46 x 21 x 4.5 m map of the whole stand at 0.1 m, filled from the true trunks.
  static const understory::VoxelEsdf<double> esdf = [] {
    understory::VoxelEsdf<double>::Params p;
    p.origin = Eigen::Vector3d(-5.0, -10.0, -1.0);
    p.size = Eigen::Vector3i(460, 210, 45);
    understory::VoxelEsdf<double> map(p);
    for (int i = 0; i < p.size.x(); ++i)
      for (int j = 0; j < p.size.y(); ++j)
        for (int k = 0; k < p.size.z(); ++k) {
          const Eigen::Vector3i v(i, j, k);
          if (forest(map.voxel_center(v), nullptr) <= 0.0) map.set_occupied(v);
        }
    map.update();
    return map;
  }();
  run(state, esdf, problems);
}
BENCHMARK(BM_PlanDenseVoxelEsdf)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Arg(3)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);

// ---- issue 16: an expensive user functor ----

using bench::BruteForceProblem;
using bench::BruteForceTrunks;
using bench::make_brute_force_problems;

// Counts every call of the functor, outside the planner, so that the same benchmark runs on
// commits whose PlanResult has no counter of its own.
struct CountingTrunks {
  const BruteForceTrunks& field;
  std::size_t* calls;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
    ++*calls;
    return field(p, gradient);
  }
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient,
                    Eigen::Matrix3d* hessian) const {
    ++*calls;
    return field(p, gradient, hessian);
  }
};

// True iff r is a success that an independent check confirms: the start state within 1e-6,
// clearance >= drone radius sampled every 2 ms, |v| and |a| within (1 + tol) of the limits.
bool exact_success(const understory::PlanResult& r, const understory::State<double>& start,
                   const BruteForceTrunks& field, const understory::PlannerParams& params) {
  if (!r) return false;
  const auto& s = r.trajectory;
  if ((s.position(0.0) - start.position).norm() > 1e-6 ||
      (s.velocity(0.0) - start.velocity).norm() > 1e-6 ||
      (s.acceleration(0.0) - start.acceleration).norm() > 1e-6)
    return false;
  const double v_max = std::max(params.v_max, start.velocity.norm());
  const double tol = 1.0 + params.limit_tolerance;
  for (double t = 0.0; t <= s.duration(); t += 0.002) {
    if (field(s.position(t), nullptr) < params.drone_radius) return false;
    if (s.velocity(t).norm() > v_max * tol || s.acceleration(t).norm() > params.a_max * tol)
      return false;
  }
  return true;
}

template <typename Result, typename = void>
struct has_field_queries : std::false_type {};
template <typename Result>
struct has_field_queries<Result, std::void_t<decltype(std::declval<Result>().field_queries)>>
    : std::true_type {};

// Adds r's per-stage field queries to stage[0..6] when PlanResult has them (a template, so
// that the benchmark also compiles on commits without the counter).
template <typename Result>
void add_stage_queries(const Result& r, double* stage) {
  if constexpr (has_field_queries<Result>::value) {
    const auto& q = r.field_queries;
    const std::size_t by_stage[7] = {q.start,        q.astar,      q.key_waypoints, q.extension,
                                     q.optimisation, q.post_check, q.final_cost};
    for (int k = 0; k < 7; ++k) stage[k] += static_cast<double>(by_stage[k]);
  } else {
    (void)r;
    (void)stage;
  }
}

template <typename Params, typename = void>
struct has_precondition : std::false_type {};
template <typename Params>
struct has_precondition<Params, std::void_t<decltype(std::declval<Params>().precondition_back_end)>>
    : std::true_type {};

template <typename Params, typename = void>
struct has_precondition_retries : std::false_type {};
template <typename Params>
struct has_precondition_retries<Params,
                                std::void_t<decltype(std::declval<Params>().precondition_retries)>>
    : std::true_type {};

// mode 1: PlannerParams::precondition_back_end, mode 2: precondition_retries, mode 3:
// field_model_radius = 1 cm (the default since session 11), mode 4: field_model_radius = 0
// (off; the back end otherwise the default's), where the commit has them (older commits
// ignore them and plan with their default).
template <typename Params>
void set_precondition(Params& p, long mode) {
  if constexpr (has_precondition<Params>::value) p.precondition_back_end = mode == 1;
  if constexpr (has_precondition_retries<Params>::value) p.precondition_retries = mode == 2;
  set_field_model(p, mode == 3 ? 0.01 : mode == 4 ? 0.0 : kDefaultModel);
  (void)p;
  (void)mode;
}

double percentile(std::vector<double> values, double q) {
  std::sort(values.begin(), values.end());
  return values[std::min(values.size() - 1, static_cast<std::size_t>(q * values.size()))];
}

// Args: trees per hectare, back end (0 the default, 1 precondition_back_end, 2
// precondition_retries, 3 the field model). One pass over the 200 problems counts the queries
// (deterministic) and checks every success; the timed iterations then cycle through the problems.
void BM_PlanBruteForce(benchmark::State& state) {
  const auto problems = make_brute_force_problems(static_cast<double>(state.range(0)));
  understory::PlannerParams params;
  set_precondition(params, state.range(1));
  understory::Planner planner(params);
  std::vector<double> queries, evaluations;
  double retries = 0, length = 0, jerk = 0;
  int exact = 0;
  double stage[7] = {0, 0, 0, 0, 0, 0, 0};
  for (const auto& p : problems) {
    std::size_t calls = 0;
    const understory::PlanResult r = planner.plan(CountingTrunks{p.field, &calls}, p.start, p.goal);
    queries.push_back(static_cast<double>(calls));
    evaluations.push_back(r.solver_evaluations);
    exact += exact_success(r, p.start, p.field, params) ? 1 : 0;
    retries += r.retries;
    if (r) {
      length += r.trajectory.duration();
      jerk += r.cost.smoothness;
    }
    add_stage_queries(r, stage);
  }
  std::vector<double> cpu_ms;
  std::size_t k = 0;
  for (auto _ : state) {
    const auto& p = problems[k++ % problems.size()];
    timespec t0{}, t1{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
    const understory::PlanResult r = planner.plan(p.field, p.start, p.goal);
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1);
    benchmark::DoNotOptimize(r.trajectory);
    cpu_ms.push_back(1e3 * (t1.tv_sec - t0.tv_sec) + 1e-6 * (t1.tv_nsec - t0.tv_nsec));
  }
  const double n = static_cast<double>(problems.size());
  state.counters["exact"] = exact;
  state.counters["retries"] = retries / n;
  state.counters["duration_sum_s"] = length;  // over the successes: a change shows here
  state.counters["Js_sum"] = jerk;
  state.counters["queries_p50"] = percentile(queries, 0.5);
  state.counters["queries_p99"] = percentile(queries, 0.99);
  state.counters["evals_p50"] = percentile(evaluations, 0.5);
  state.counters["evals_p99"] = percentile(evaluations, 0.99);
  state.counters["cpu_p50_ms"] = percentile(cpu_ms, 0.5);
  state.counters["cpu_p99_ms"] = percentile(cpu_ms, 0.99);
  if (has_field_queries<understory::PlanResult>::value) {
    const char* names[7] = {"q_start", "q_astar", "q_keys", "q_ext",
                            "q_optim", "q_check", "q_final"};
    for (int s = 0; s < 7; ++s) state.counters[names[s]] = stage[s] / n;
  }
}
// 200 problems, each timed twice. Second argument: the back end (set_precondition).
BENCHMARK(BM_PlanBruteForce)
    ->Args({600, 0})
    ->Args({1000, 0})
    ->Args({1400, 0})
    ->Args({600, 1})
    ->Args({1000, 1})
    ->Args({1400, 1})
    ->Args({600, 2})
    ->Args({1000, 2})
    ->Args({1400, 2})
    ->Args({600, 3})
    ->Args({1000, 3})
    ->Args({1400, 3})
    ->Args({600, 4})
    ->Args({1000, 4})
    ->Args({1400, 4})
    ->Iterations(400)
    ->Unit(benchmark::kMillisecond);

template <typename Params, typename = void>
struct has_warm_start : std::false_type {};
template <typename Params>
struct has_warm_start<Params, std::void_t<decltype(std::declval<Params>().warm_start)>>
    : std::true_type {};
template <typename Params>
void set_warm_start(Params& p, bool on) {
  if constexpr (has_warm_start<Params>::value) p.warm_start = on;
  (void)p;
  (void)on;
}
template <typename Result, typename = void>
struct has_warm_result : std::false_type {};
template <typename Result>
struct has_warm_result<Result, std::void_t<decltype(std::declval<Result>().warm_start)>>
    : std::true_type {};
template <typename Result>
bool warm_seeded(const Result& r) {
  if constexpr (has_warm_result<Result>::value)
    return r.warm_start == decltype(r.warm_start)::seeded;
  (void)r;
  return false;
}

// BM_ReplanBruteForce: the replanning loop of a flight on the same 200 problems and field.
// From each problem's start, kReplanCycles plans 0.1 s apart (FlightManager's cycle), each
// from the previous plan's state 0.1 s in, with start_time advancing by 0.1 s; a failed plan
// ends that loop. Args: trees per hectare, PlannerParams::warm_start (0 off, 1 on; a commit
// without it plans cold). Counters are over the replans (every plan after a loop's first,
// which is cold either way): CPU per plan (median, p99), field queries and evaluations per
// plan, exact successes (exact_success against that replan's start) and warm-seeded plans.
// Each iteration flies one problem's loop, so 200 iterations fly them all once.
constexpr int kReplanCycles = 10;
void BM_ReplanBruteForce(benchmark::State& state) {
  const auto problems = make_brute_force_problems(static_cast<double>(state.range(0)));
  understory::PlannerParams params;
  set_warm_start(params, state.range(1) == 1);
  std::vector<double> cpu_ms, queries, evaluations;
  int replans = 0, exact = 0, seeded = 0;
  double jerk = 0;
  std::size_t k = 0;
  for (auto _ : state) {
    const auto& p = problems[k++ % problems.size()];
    understory::Planner planner(params);
    understory::State<double> start = p.start;
    double t = 0.0;
    for (int c = 0; c < kReplanCycles; ++c, t += 0.1) {
      std::size_t calls = 0;
      timespec t0{}, t1{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
      const understory::PlanResult r =
          planner.plan(CountingTrunks{p.field, &calls}, start, p.goal, t);
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1);
      benchmark::DoNotOptimize(r.trajectory);
      if (c > 0) {
        state.PauseTiming();
        ++replans;
        cpu_ms.push_back(1e3 * (t1.tv_sec - t0.tv_sec) + 1e-6 * (t1.tv_nsec - t0.tv_nsec));
        queries.push_back(static_cast<double>(calls));
        evaluations.push_back(r.solver_evaluations);
        exact += exact_success(r, start, p.field, params) ? 1 : 0;
        seeded += warm_seeded(r) ? 1 : 0;
        if (r) jerk += r.cost.smoothness;
        state.ResumeTiming();
      }
      if (!r) break;
      start.position = r.trajectory.position(0.1);
      start.velocity = r.trajectory.velocity(0.1);
      start.acceleration = r.trajectory.acceleration(0.1);
    }
  }
  state.counters["replans"] = replans;
  state.counters["exact"] = exact;
  state.counters["seeded"] = seeded;
  state.counters["Js_sum"] = jerk;
  state.counters["queries_p50"] = percentile(queries, 0.5);
  state.counters["queries_p99"] = percentile(queries, 0.99);
  state.counters["evals_p50"] = percentile(evaluations, 0.5);
  state.counters["evals_p99"] = percentile(evaluations, 0.99);
  state.counters["cpu_p50_ms"] = percentile(cpu_ms, 0.5);
  state.counters["cpu_p99_ms"] = percentile(cpu_ms, 0.99);
}
BENCHMARK(BM_ReplanBruteForce)
    ->Args({600, 0})
    ->Args({600, 1})
    ->Args({1000, 0})
    ->Args({1000, 1})
    ->Args({1400, 0})
    ->Args({1400, 1})
    ->Iterations(200)
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
