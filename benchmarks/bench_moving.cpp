// Moving obstacles (issue 9, paper 4.5): a 0.5 m cube crossing a straight 25 m flight,
// timed to hit the drone flying the straight line at cruise speed (sim/dynamic_scenario.hpp),
// for every obstacle speed x S_max x planner mode, on the same seeds for every mode.
//
//   bench_moving [--seeds N] [--jobs J] [--csv FILE] [--md FILE] [--world open|sparse]
//                [--modes baseline,predictive] [--map perfect|occupancy] [--ground-margin M]
//
// Modes: baseline (every hit into the static map, the paper's planner) and predictive (cube hits
// tracked, the planner given a DynamicField from the simulation time), FlightParams::
// moving_obstacle_mode. --map: the local map (FlightParams::map_source): perfect (the default:
// every camera hit into a VoxelEsdf) or occupancy (the noisy depth camera into an
// OccupancyMap + EsdfMap, issue 17: rays clear the cube's trail), for the reference flights too.
// --ground-margin: FlightParams::ground_margin_m, 0.5 m by default here, so that the map window
// holds the ground 1.5 m below the flight (the window's default floor at -1 m lies above it, the
// space below read as free, and the predictive planner dodged the cube by diving into the
// ground: 57 of 73 failures at 201ba75); -1 flies the window as given (the tables before
// session 7).
//
// Writes one CSV row per flight and a Markdown table (docs/reproduction.md, "Moving obstacles
// (issue 9)"). Progress goes to stderr, the wall time at the end. Deterministic for given
// seeds except the planning times, which are wall-clock.
#include <algorithm>
#include <atomic>
#include <chrono>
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

#include <understory/sim/dynamic_scenario.hpp>
#include <understory/sim/flight.hpp>

namespace {

using understory::MovingObstacleMode;

struct Mode {
  const char* name;
  MovingObstacleMode mode;
};
const Mode kAllModes[] = {{"baseline", MovingObstacleMode::baseline},
                          {"predictive", MovingObstacleMode::predictive}};

const double kObstacleSpeeds[] = {0.5, 1.0, 1.5, 2.0};
const double kSMax[] = {1.0, 2.0, 3.0};

struct Row {
  std::string mode;
  double obstacle_speed = 0, s_max = 0;
  std::uint64_t seed = 0;
  understory::CrossingScenario scenario;
  understory::FlightResult r;  // samples dropped after the run
};

understory::MapSource g_map_source = understory::MapSource::perfect_hits;  // --map
double g_ground_margin_m = 0.5;                                            // --ground-margin

understory::FlightParams flight_params(double s_max) {
  understory::FlightParams params;
  params.map_source = g_map_source;
  params.ground_margin_m = g_ground_margin_m;
  params.planner.s_max = s_max;
  params.planner.v_max = s_max;
  return params;
}

understory::CrossingScenarioParams scenario_params(double obstacle_speed, double s_max,
                                                   std::uint64_t seed,
                                                   understory::CrossingWorld world) {
  understory::CrossingScenarioParams sp;
  sp.world = world;
  sp.obstacle_speed = obstacle_speed;
  sp.cruise_speed = s_max;
  sp.seed = seed;
  return sp;
}

// `reference`: the flight without the cube that times the crossing (null: fly it here, as
// the sparse world needs per seed).
Row fly_one(const Mode& mode, double obstacle_speed, double s_max, std::uint64_t seed,
            understory::CrossingWorld world,
            const std::vector<understory::FlightSample>* reference) {
  const auto sp = scenario_params(obstacle_speed, s_max, seed, world);
  Row row;
  row.mode = mode.name;
  row.obstacle_speed = obstacle_speed;
  row.s_max = s_max;
  row.seed = seed;
  understory::FlightResult own_reference;
  if (!reference) {
    own_reference = understory::fly_without_cube(sp, flight_params(s_max));
    reference = &own_reference.samples;
  }
  row.scenario = understory::make_crossing_scenario(sp, reference);
  understory::FlightParams params = flight_params(s_max);
  params.moving_obstacle_mode = mode.mode;
  const auto& s = row.scenario;
  row.r = understory::fly(s.trunks, s.ground_height, {s.cube}, s.start, s.goal, params);
  row.r.samples.clear();
  row.r.samples.shrink_to_fit();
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
  int seeds = 20, jobs = 2;
  std::string csv_path = "moving.csv", md_path = "moving.md", world_arg = "open", modes_arg = "all",
              map_arg = "perfect";
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--seeds"))
      seeds = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--jobs"))
      jobs = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--csv"))
      csv_path = argv[i + 1];
    else if (!std::strcmp(argv[i], "--md"))
      md_path = argv[i + 1];
    else if (!std::strcmp(argv[i], "--world"))
      world_arg = argv[i + 1];
    else if (!std::strcmp(argv[i], "--modes"))
      modes_arg = argv[i + 1];
    else if (!std::strcmp(argv[i], "--map"))
      map_arg = argv[i + 1];
    else if (!std::strcmp(argv[i], "--ground-margin"))
      g_ground_margin_m = std::atof(argv[i + 1]);
    else {
      std::fprintf(stderr, "unknown option %s\n", argv[i]);
      return 2;
    }
  }
  if (map_arg == "occupancy") {
    g_map_source = understory::MapSource::occupancy_map;
  } else if (map_arg != "perfect") {
    std::fprintf(stderr, "--map: perfect or occupancy\n");
    return 2;
  }
  if (seeds < 1 || jobs < 1 || (world_arg != "open" && world_arg != "sparse")) {
    std::fprintf(stderr, "--seeds and --jobs must be >= 1, --world open or sparse\n");
    return 2;
  }
  const auto world =
      world_arg == "open" ? understory::CrossingWorld::open : understory::CrossingWorld::sparse;
  std::vector<const Mode*> modes;
  for (const auto& m : kAllModes)
    if (modes_arg == "all" || modes_arg.find(m.name) != std::string::npos) modes.push_back(&m);
  if (modes.empty()) {
    std::fprintf(stderr, "--modes: none of the known modes named\n");
    return 2;
  }

  struct Job {
    const Mode* mode;
    double obstacle_speed, s_max;
    std::uint64_t seed;
  };
  std::vector<Job> work;
  for (double s_max : kSMax)
    for (double v : kObstacleSpeeds)
      for (const Mode* m : modes)
        for (int s = 1; s <= seeds; ++s)
          work.push_back({m, v, s_max, static_cast<std::uint64_t>(s)});
  // The open world has no trunks: its reference flight depends on S_max only.
  std::map<double, std::vector<understory::FlightSample>> open_reference;
  if (world == understory::CrossingWorld::open) {
    for (double s_max : kSMax) {
      const auto ref =
          understory::fly_without_cube(scenario_params(1.0, s_max, 1, world), flight_params(s_max));
      if (!ref.metrics.success) {
        std::fprintf(stderr, "the reference flight at S_max = %.0f failed\n", s_max);
        return 1;
      }
      open_reference[s_max] = ref.samples;
    }
  }
  std::vector<Row> rows(work.size());
  std::atomic<std::size_t> next{0}, done{0};
  std::mutex print;
  const auto wall_start = std::chrono::steady_clock::now();
  auto worker = [&] {
    for (std::size_t k; (k = next++) < work.size();) {
      const auto ref = open_reference.find(work[k].s_max);
      rows[k] = fly_one(*work[k].mode, work[k].obstacle_speed, work[k].s_max, work[k].seed, world,
                        ref == open_reference.end() ? nullptr : &ref->second);
      const std::size_t n = ++done;
      std::lock_guard<std::mutex> lock(print);
      std::fprintf(stderr, "\r[%zu/%zu] S_max=%.0f v_obs=%.1f %-10s seed %llu: %s   ", n,
                   work.size(), rows[k].s_max, rows[k].obstacle_speed, rows[k].mode.c_str(),
                   static_cast<unsigned long long>(rows[k].seed),
                   rows[k].r.metrics.success ? "ok" : "FAIL");
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < jobs; ++j) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  std::fprintf(stderr, "\n");

  std::ofstream csv(csv_path);
  csv << "world,mode,s_max,obstacle_speed,seed,crossing_x_m,arrival_time_s,offset_s,status,success,"
         "reached_goal,"
         "crashed,crashed_into_moving,collision_free,min_trunk_clearance_m,min_cube_clearance_m,"
         "min_cube_clearance_time_s,flight_time_s,length_m,first_cube_seen_s,frames_seeing_cube,"
         "cube_hits,replans,tracked_replans,replan_median_ms,plan_failures,committed_conflicts\n";
  for (const auto& row : rows) {
    const auto& r = row.r;
    int failures = 0;
    for (const auto& [status, count] : r.plan_statuses)
      if (status != understory::Status::success) failures += count;
    csv << world_arg << ',' << row.mode << ',' << row.s_max << ',' << row.obstacle_speed << ','
        << row.seed << ',' << row.scenario.crossing_x_m << ',' << row.scenario.arrival_time_s << ','
        << row.scenario.offset_s << ',' << understory::to_string(r.status) << ','
        << r.metrics.success << ',' << r.metrics.reached_goal << ',' << r.crashed << ','
        << r.crashed_into_moving << ',' << r.metrics.collision_free << ','
        << r.metrics.min_clearance_m << ',' << r.min_moving_clearance_m << ','
        << r.min_moving_clearance_time_s << ',' << r.metrics.flight_time_s << ','
        << r.metrics.length_m << ',' << r.first_moving_seen_s << ',' << r.frames_seeing_moving
        << ',' << r.moving_hits << ',' << r.metrics.replan_count << ',' << r.tracked_replans << ','
        << r.metrics.replan_time_median_ms << ',' << failures << ',' << r.committed_conflicts
        << '\n';
  }

  std::ofstream md(md_path);
  md << "World: " << world_arg << "; map: " << map_arg << "; seeds 1.." << seeds
     << " per cell, the same seeds (scenarios) for every mode. Success = goal reached, no "
        "contact with trunks, ground or the cube (true geometry at the true time, drone radius "
        "0.2 m). Cube clearance: minimum / median over the cell's flights of each flight's "
        "minimum distance to the cube surface (negative: inside). Flight time: mean over the "
        "successful flights. Wall time "
     << static_cast<long>(std::lround(wall_s)) << " s with " << jobs << " jobs.\n\n";
  md << "| S_max (m/s) | obstacle (m/s) |";
  for (const Mode* m : modes) md << ' ' << m->name << " success |";
  for (const Mode* m : modes) md << ' ' << m->name << " cube clearance min / median (m) |";
  for (const Mode* m : modes) md << ' ' << m->name << " flight time (s) |";
  md << "\n|---|---|";
  for (std::size_t k = 0; k < 3 * modes.size(); ++k) md << "---|";
  md << '\n';
  for (double s_max : kSMax) {
    for (double v : kObstacleSpeeds) {
      std::string success, clearance, time;
      for (const Mode* m : modes) {
        int ok = 0, total = 0;
        std::vector<double> clear, t;
        for (const auto& row : rows) {
          if (row.s_max != s_max || row.obstacle_speed != v || row.mode != m->name) continue;
          ++total;
          clear.push_back(row.r.min_moving_clearance_m);
          if (row.r.metrics.success) {
            ++ok;
            t.push_back(row.r.metrics.flight_time_s);
          }
        }
        char buf[128];
        std::snprintf(buf, sizeof(buf), " %d/%d (%.0f%%) |", ok, total,
                      100.0 * ok / std::max(total, 1));
        success += buf;
        std::snprintf(buf, sizeof(buf), " %.2f / %.2f |",
                      clear.empty() ? NAN : *std::min_element(clear.begin(), clear.end()),
                      median(clear));
        clearance += buf;
        std::snprintf(buf, sizeof(buf), " %.1f |", mean(t));
        time += buf;
      }
      char head[64];
      std::snprintf(head, sizeof(head), "| %.0f | %.1f |", s_max, v);
      md << head << success << clearance << time << '\n';
    }
  }
  std::fprintf(stderr, "wrote %s and %s (wall time %.0f s)\n", csv_path.c_str(), md_path.c_str(),
               wall_s);
  return 0;
}
