// Reproduction of the paper's Tables 2 and 3 (issue 7) in our forest-flight simulation:
// every variant on the same seeds, for each preset, S_max and tracking model.
//
//   bench_reproduction [--seeds N] [--jobs J] [--csv FILE] [--md FILE] [--cells all|paper]
//                      [--lambda-a W1,W2,...]
//
// --cells dense-2 (or sparse-3, ...) runs one modelled-tracking cell.
// --lambda-a replaces the four variants by the full method at each listed J_ea weight
// (lambda_a; 0 is the "without J_ea" variant): the sensitivity study of docs/reproduction.md.
//
// Writes one CSV row per flight and a Markdown summary (docs/reproduction.md is made from
// it). Progress goes to stderr. Deterministic for given seeds except the planning times,
// which are wall-clock (and share the machine with the other job).
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <mutex>
#include <numeric>
#include <string>
#include <thread>
#include <vector>

#include <understory/sim/flight.hpp>
#include <understory/sim/forest.hpp>

namespace {

struct Variant {
  std::string name;
  bool use_speed_cost, use_acceleration_cost, fixed_step;
  double acceleration_weight = -1;  ///< lambda_a when >= 0, else the planner's default
};
const Variant kVariants[] = {{"full", true, true, false},
                             {"without J_ea", true, false, false},
                             {"without J_e", false, true, false},
                             {"fixed-step extension", true, true, true}};

struct Cell {
  const char* preset;
  double s_max;
  bool perfect_tracking;
};

struct Row {
  std::string preset, variant, tracking;
  double s_max = 0;
  std::uint64_t seed = 0;
  understory::FlightMetrics m;
  std::size_t trunks = 0;
  int forced = 0;
  bool crashed = false;
};

Row fly_one(const Cell& cell, const Variant& variant, std::uint64_t seed) {
  understory::ForestParams forest = std::strcmp(cell.preset, "dense") == 0
                                        ? understory::ForestParams::dense()
                                        : understory::ForestParams::sparse();
  forest.seed = seed;
  const Eigen::Vector3d start(0, 0, 0), goal(36, 1, 3);
  const auto trunks = understory::generate_forest(forest, start, goal);
  understory::FlightParams params;
  params.planner.s_max = cell.s_max;
  params.planner.v_max = cell.s_max;
  if (!variant.use_speed_cost) params.planner.weights.speed = 0.0;
  if (!variant.use_acceleration_cost) params.planner.weights.acceleration = 0.0;
  if (variant.acceleration_weight >= 0)
    params.planner.weights.acceleration = variant.acceleration_weight;
  params.fixed_step_extension = variant.fixed_step;
  params.tracker.perfect = cell.perfect_tracking;
  const understory::FlightResult r =
      understory::fly(trunks, forest.ground_height, start, goal, params);
  Row row;
  row.preset = cell.preset;
  row.variant = variant.name;
  row.tracking = cell.perfect_tracking ? "perfect" : "modelled";
  row.s_max = cell.s_max;
  row.seed = seed;
  row.m = r.metrics;
  row.trunks = trunks.size();
  row.forced = r.committed_conflicts;
  row.crashed = r.crashed;
  return row;
}

double mean(const std::vector<double>& v) {
  return v.empty() ? NAN : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
}
double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 50, jobs = 2;
  std::string csv_path = "reproduction.csv", md_path = "reproduction_tables.md", cells_arg = "all";
  std::vector<Variant> variants(std::begin(kVariants), std::end(kVariants));
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--seeds"))
      seeds = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--jobs"))
      jobs = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--csv"))
      csv_path = argv[i + 1];
    else if (!std::strcmp(argv[i], "--md"))
      md_path = argv[i + 1];
    else if (!std::strcmp(argv[i], "--cells"))
      cells_arg = argv[i + 1];
    else if (!std::strcmp(argv[i], "--lambda-a")) {
      variants.clear();
      for (const char* c = argv[i + 1]; *c;) {
        char* end = nullptr;
        const double w = std::strtod(c, &end);
        if (end == c || !(w >= 0) || !std::isfinite(w)) {
          std::fprintf(stderr, "--lambda-a: a comma-separated list of weights >= 0\n");
          return 2;
        }
        char name[64];
        std::snprintf(name, sizeof(name), "lambda_a = %g", w);
        variants.push_back({name, true, true, false, w});
        c = *end == ',' ? end + 1 : end;
        if (*end != ',' && *end != '\0') {
          std::fprintf(stderr, "--lambda-a: a comma-separated list of weights >= 0\n");
          return 2;
        }
      }
    } else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  if (seeds < 1 || jobs < 1) {
    std::fprintf(stderr, "--seeds and --jobs must be >= 1\n");
    return 2;
  }
  std::vector<Cell> cells = {{"dense", 2.0, false}, {"dense", 3.0, false}, {"sparse", 2.0, false}};
  if (cells_arg == "all") {
    cells.push_back({"sparse", 3.0, false});
    cells.push_back({"dense", 2.0, true});
    cells.push_back({"dense", 3.0, true});
    cells.push_back({"sparse", 2.0, true});
    cells.push_back({"sparse", 3.0, true});
  } else if (cells_arg != "paper") {
    // One modelled-tracking cell: dense-2, dense-3, sparse-2 or sparse-3.
    const std::size_t dash = cells_arg.find('-');
    const std::string preset = cells_arg.substr(0, dash);
    const double s_max = dash == std::string::npos ? 0.0 : std::atof(cells_arg.c_str() + dash + 1);
    if ((preset != "dense" && preset != "sparse") || !(s_max > 0)) {
      std::fprintf(stderr, "--cells: all, paper, or <dense|sparse>-<S_max>, e.g. dense-2\n");
      return 2;
    }
    cells = {{preset == "dense" ? "dense" : "sparse", s_max, false}};
  }
  struct Job {
    const Cell* cell;
    const Variant* variant;
    std::uint64_t seed;
  };
  std::vector<Job> work;
  for (const auto& c : cells)
    for (const auto& v : variants)
      for (int s = 1; s <= seeds; ++s) work.push_back({&c, &v, static_cast<std::uint64_t>(s)});
  std::vector<Row> rows(work.size());
  std::atomic<std::size_t> next{0}, done{0};
  std::mutex print;
  auto worker = [&] {
    for (std::size_t k; (k = next++) < work.size();) {
      rows[k] = fly_one(*work[k].cell, *work[k].variant, work[k].seed);
      const std::size_t n = ++done;
      std::lock_guard<std::mutex> lock(print);
      std::fprintf(stderr, "\r[%zu/%zu] %s S_max=%.0f %s %-22s seed %llu: %s   ", n, work.size(),
                   rows[k].preset.c_str(), rows[k].s_max, rows[k].tracking.c_str(),
                   rows[k].variant.c_str(), static_cast<unsigned long long>(rows[k].seed),
                   rows[k].m.success ? "ok" : "FAIL");
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < jobs; ++j) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  std::fprintf(stderr, "\n");

  std::ofstream csv(csv_path);
  csv << "preset,s_max,tracking,variant,seed,trunks,success,reached_goal,collision_free,length_m,"
         "flight_time_s,smoothness_m2s5,min_clearance_m,mean_speed_near,mean_speed_far,"
         "mean_speed_near_cruise,mean_speed_far_cruise,replan_median_ms,replan_p99_ms,replans,"
         "committed_conflicts\n";
  for (const auto& r : rows)
    csv << r.preset << ',' << r.s_max << ',' << r.tracking << ',' << r.variant << ',' << r.seed
        << ',' << r.trunks << ',' << r.m.success << ',' << r.m.reached_goal << ','
        << r.m.collision_free << ',' << r.m.length_m << ',' << r.m.flight_time_s << ','
        << r.m.smoothness << ',' << r.m.min_clearance_m << ',' << r.m.mean_speed_near << ','
        << r.m.mean_speed_far << ',' << r.m.mean_speed_near_cruise << ','
        << r.m.mean_speed_far_cruise << ',' << r.m.replan_time_median_ms << ','
        << r.m.replan_time_p99_ms << ',' << r.m.replan_count << ',' << r.forced << '\n';

  std::ofstream md(md_path);
  md << "Seeds 1.." << seeds
     << " per cell, the same seeds for every variant. Means over the "
        "successful flights (length, time, smoothness, speeds); planning time is the median over "
        "all replans of all flights of the cell, p99 likewise; min clearance is the minimum over "
        "all flights.\n\n";
  for (const auto& c : cells) {
    md << "### " << c.preset << " forest, S_max = v_max = " << c.s_max << " m/s, "
       << (c.perfect_tracking ? "perfect" : "modelled") << " tracking\n\n";
    md << "| Method | Length (m) | Time (s) | Smoothness (m^2/s^5) | Planning time median / p99 "
          "(ms) | Success | Min clearance (m) | Speed near / far (m/s) | Cruise speed near / far "
          "(m/s) |\n"
          "|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& v : variants) {
      std::vector<double> len, time, smooth, near, far, cruise_near, cruise_far, plan_med, plan_p99;
      int ok = 0, total = 0;
      double min_clear = INFINITY;
      for (const auto& r : rows) {
        if (r.preset != c.preset || r.s_max != c.s_max || r.variant != v.name ||
            (r.tracking == "perfect") != c.perfect_tracking)
          continue;
        ++total;
        min_clear = std::min(min_clear, r.m.min_clearance_m);
        plan_med.push_back(r.m.replan_time_median_ms);
        plan_p99.push_back(r.m.replan_time_p99_ms);
        if (!r.m.success) continue;
        ++ok;
        len.push_back(r.m.length_m);
        time.push_back(r.m.flight_time_s);
        smooth.push_back(r.m.smoothness);
        if (std::isfinite(r.m.mean_speed_near)) near.push_back(r.m.mean_speed_near);
        if (std::isfinite(r.m.mean_speed_far)) far.push_back(r.m.mean_speed_far);
        if (std::isfinite(r.m.mean_speed_near_cruise))
          cruise_near.push_back(r.m.mean_speed_near_cruise);
        if (std::isfinite(r.m.mean_speed_far_cruise))
          cruise_far.push_back(r.m.mean_speed_far_cruise);
      }
      char line[512];
      std::snprintf(line, sizeof(line),
                    "| %s | %.1f | %.1f | %.1f | %.2f / %.2f | %d/%d (%.0f%%) | %.3f | %.2f / %.2f "
                    "| %.2f / %.2f |\n",
                    v.name.c_str(), mean(len), mean(time), mean(smooth), median(plan_med),
                    median(plan_p99), ok, total, 100.0 * ok / std::max(total, 1), min_clear,
                    mean(near), mean(far), mean(cruise_near), mean(cruise_far));
      md << line;
    }
    md << "\n";
  }
  std::fprintf(stderr, "wrote %s and %s\n", csv_path.c_str(), md_path.c_str());
  return 0;
}
