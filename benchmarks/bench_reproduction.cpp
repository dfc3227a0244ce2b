// Reproduction of the paper's Tables 2 and 3 (issue 7) in our forest-flight simulation:
// every variant on the same seeds, for each preset, S_max and tracking model.
//
//   bench_reproduction [--seeds N] [--jobs J] [--csv FILE] [--md FILE] [--cells all|paper]
//                      [--lambda-a W1,W2,...] [--variants full,...] [--shard K/N]
//                      [--first-seed S] [--profile V_NEAR,D_NEAR] [--speed-margin M]
//                      [--timing on|off] [--stop-margin M]
//                      [--map perfect,occupancy] [--precondition on|off|retries] [--plateau-delta
//                      D]
//                      [--ground-margin M] [--plan-radius R] [--model-radius R]
//                      [--warm-start on|off]
//   bench_reproduction --merge A.csv B.csv ... [--csv FILE] [--md FILE]
//
// --cells dense-2 (or sparse-3, mixed-2, ...) runs one modelled-tracking cell; --cells presets
// runs dense_branches, undergrowth, slope and mixed (sim/world_presets.hpp) at 2 and 3 m/s.
// --map lists the local maps each variant flies on: perfect (the default: every camera hit
// written into a VoxelEsdf, the paper's setting) and occupancy (the noisy depth camera into
// OccupancyMap + EsdfMap, MapSource in sim/flight.hpp, docs/map.md); a variant on the
// occupancy map is named "<variant> on occupancy map" in the CSV and the tables.
// --lambda-a replaces the four variants by the full method at each listed J_ea weight
// (lambda_a; 0 is the "without J_ea" variant): the sensitivity study of docs/reproduction.md.
// --variants keeps the listed variants only (e.g. "full" for the flight-manager campaign).
// Besides the paper's four, the default list has the two clearance-bounded speed policies of
// issue 19 (docs/speed_limit.md): "bounded-profile" (the profile limit at its defaults) and
// "survey" (PlannerParams::survey(), the camera-derived limit); their tables add the worst
// flown |v| / v_limit(d_true) and motion blur.
// --first-seed S: seeds S..S+N-1 (default 1), to check the bounded policies on other seeds.
// --profile V_NEAR,D_NEAR and --speed-margin M override SpeedLimitParams' v_near, d_near
// ("bounded-profile") and speed_margin (both bounded variants).
// --stop-margin M (m): StopParams::preferred_margin of every flight's stops (default 0: off).
// --precondition on|off sets PlannerParams::precondition_back_end of every variant (retries:
// off, with PlannerParams::precondition_retries), and
// --plateau-delta D its solver's plateau test (LbfgsParameters::delta), both to compare back
// ends on the same flights (default: the planner's).
// --ground-margin M (m): FlightParams::ground_margin_m of the dense and sparse cells (default:
// FlightParams' own; the world presets always map their ground).
// --model-radius R (m): PlannerParams::field_model_radius of every variant (0: the back end
// reads the field at every evaluation; default: the planner's).
// --warm-start on|off: PlannerParams::warm_start of every variant (default: the planner's).
// --plan-radius R (m): PlannerParams::drone_radius of every variant, the clearance the planner
// certifies (default 0.2 m); success is still judged at MetricsParams' 0.2 m, so R - 0.2 is a
// margin for the tracking error.
// --shard K/N flies only the jobs k (0-based index in the cell x variant x seed list) with
// k mod N = K - 1, and writes their CSV (and tables only if --md is given).
// --merge reads shard CSVs (of one campaign, same options), sorts their rows by job and writes
// the CSV and the tables exactly as the unsharded run would have: the tables are always made
// from the CSV rows. --timing off writes the wall-clock columns as nan (comparable runs).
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
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <understory/sim/flight.hpp>
#include <understory/sim/flight_outcome.hpp>
#include <understory/sim/forest.hpp>
#include <understory/sim/speed_limit_metrics.hpp>
#include <understory/sim/world_presets.hpp>

namespace {

enum class Limit { none, profile, survey };

struct Variant {
  std::string name;
  bool use_speed_cost, use_acceleration_cost, fixed_step;
  double acceleration_weight = -1;  ///< lambda_a when >= 0, else the planner's default
  Limit limit = Limit::none;        ///< the speed policy: paper, or a clearance-bounded one
  understory::MapSource map = understory::MapSource::perfect_hits;
};
const Variant kVariants[] = {{"full", true, true, false},
                             {"without J_ea", true, false, false},
                             {"without J_e", false, true, false},
                             {"fixed-step extension", true, true, true},
                             {"bounded-profile", true, true, false, -1, Limit::profile},
                             {"survey", true, true, false, -1, Limit::survey}};

/// --profile V,D and --speed-margin M (negative: the defaults): the bounded variants' knobs.
double g_profile_v_near = -1, g_profile_d_near = -1, g_speed_margin = -1;
/// --field-error E (m): SpeedLimitParams::field_error of the bounded variants (negative: the
/// simulation map's bound, sim_map_field_error()).
double g_field_error = -1;
/// --stop-margin M (m): StopParams::preferred_margin of every flight's stops (0: the default).
double g_stop_margin = 0;
/// --precondition on|off|retries (1, 0, 2; -1: the planner's default) and --plateau-delta D
/// (negative: default).
int g_precondition = -1;
double g_plateau_delta = -1;
/// --ground-margin M (NaN: FlightParams' default).
double g_ground_margin = std::nan("");
/// --plan-radius R (NaN: PlannerParams' drone_radius).
double g_plan_radius = std::nan("");
/// --model-radius R (NaN: PlannerParams' field_model_radius).
double g_model_radius = std::nan("");
/// --warm-start on|off (-1: PlannerParams' warm_start).
int g_warm_start = -1;

/// The planner of a variant at a cell's S_max: the survey preset, or the clearance-bounded
/// profile at its defaults, or Table 1 with the paper's policy.
understory::PlannerParams planner_of(const Variant& variant, double s_max) {
  understory::PlannerParams p;
  if (variant.limit == Limit::survey) p = understory::PlannerParams::survey();
  if (variant.limit == Limit::profile) {
    p.speed_policy = understory::SpeedPolicy::clearance_bounded;
    if (g_profile_v_near > 0) p.speed_limit.v_near = g_profile_v_near;
    if (g_profile_d_near >= 0) p.speed_limit.d_near = g_profile_d_near;
  }
  if (variant.limit != Limit::none && g_speed_margin >= 0)
    p.speed_limit.speed_margin = g_speed_margin;
  if (variant.limit != Limit::none)
    p.speed_limit.field_error =
        g_field_error >= 0 ? g_field_error : understory::sim_map_field_error(p.resolution);
  p.s_max = s_max;
  p.v_max = s_max;
  if (g_precondition >= 0) {
    p.precondition_back_end = g_precondition == 1;
    p.precondition_retries = g_precondition == 2;
  }
  if (g_plateau_delta >= 0) p.solver.delta = g_plateau_delta;
  if (!std::isnan(g_plan_radius)) p.drone_radius = g_plan_radius;
  if (!std::isnan(g_model_radius)) p.field_model_radius = g_model_radius;
  if (g_warm_start >= 0) p.warm_start = g_warm_start == 1;
  // fly()'s budget (60 s of wall clock), not PlannerParams' 0.05 s: with the latter a plan
  // that a loaded machine slows past 50 ms ends deadline_exceeded (a late cycle), and the
  // flights depended on the host's load (FlightParams::planner).
  p.time_budget = understory::FlightParams{}.planner.time_budget;
  return p;
}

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
  understory::FlightOutcome outcome = understory::FlightOutcome::success;
  understory::Status last_plan_status = understory::Status::success;
  // The flight manager (issue 18): stop-guarantee violations, largest |yaw rate| (rad/s),
  // largest setpoint steps per 10 ms (m, m/s, rad), cycle outcomes.
  int stop_violations = 0;
  double max_yaw_rate = 0, max_dp = 0, max_dv = 0, max_dyaw = 0;
  understory::CycleCounts cycles;
  bool bounded = false;                              ///< a clearance-bounded variant
  understory::SpeedLimitFlightMetrics limit;         ///< bounded: against its own limit, true d
  long long plan_evaluations = 0, plan_queries = 0;  ///< summed over the flight's plans
  int warm_seeded = 0;                               ///< plans flown from a warm start
};

/// The presets of sim/world_presets.hpp beyond dense (dense and sparse fly today's forests).
const char* const kWorldPresets[] = {"dense_branches", "undergrowth", "slope", "mixed"};

Row fly_one(const Cell& cell, const Variant& variant, std::uint64_t seed) {
  understory::ForestParams forest = std::strcmp(cell.preset, "dense") == 0
                                        ? understory::ForestParams::dense()
                                        : understory::ForestParams::sparse();
  forest.seed = seed;
  Eigen::Vector3d start(0, 0, 0), goal(36, 1, 3);
  std::optional<understory::WorldParams> world_params =
      understory::WorldParams::preset(cell.preset);
  if (world_params && !std::strcmp(cell.preset, "dense")) world_params.reset();
  understory::World world;
  if (world_params) {
    world_params->forest.seed = seed;
    world = understory::generate_world(*world_params);
    start = understory::mission_start(world);
    goal = understory::mission_goal(world);
  } else {
    world =
        understory::World(understory::generate_forest(forest, start, goal), forest.ground_height);
  }
  understory::FlightParams params;
  params.planner = planner_of(variant, cell.s_max);
  params.stop.preferred_margin = g_stop_margin;
  if (!std::isnan(g_ground_margin)) params.ground_margin_m = g_ground_margin;
  if (world_params) {
    // Branches reach 5 m above the ground plus their length: a 6.5 m map from 0.5 m below the
    // ground (under the start; the floor follows the ground) sees them and the ground.
    params.map_size.z() = 65;
    params.map_min_z = start.z() - 2.0;
    // 128 x 80 rays, a tenth of the D435's 1280 x 800: rows 0.73 deg apart hit a 2 cm branch
    // at camera height from 3.2 m (64 x 40: 1.6 m, less than the stopping distance at 3 m/s).
    params.camera.width = 128;
    params.camera.height = 80;
  }
  if (!variant.use_speed_cost) params.planner.weights.speed = 0.0;
  if (!variant.use_acceleration_cost) params.planner.weights.acceleration = 0.0;
  if (variant.acceleration_weight >= 0)
    params.planner.weights.acceleration = variant.acceleration_weight;
  params.fixed_step_extension = variant.fixed_step;
  if (variant.limit != Limit::none && !world_params && forest.ground_height)
    understory::map_the_ground(params, *forest.ground_height);
  params.tracker.perfect = cell.perfect_tracking;
  params.map_source = variant.map;
  params.depth_noise.seed = seed;
  const understory::FlightResult r = understory::fly(world, start, goal, params);
  Row row;
  row.preset = cell.preset;
  row.variant = variant.name;
  row.tracking = cell.perfect_tracking ? "perfect" : "modelled";
  row.s_max = cell.s_max;
  row.seed = seed;
  row.m = r.metrics;
  row.trunks = world.trunks().size();
  row.forced = r.committed_conflicts;
  row.last_plan_status = r.last_plan_status;
  row.stop_violations = r.stop_guarantee_violations;
  row.max_yaw_rate = r.max_yaw_rate;
  row.max_dp = r.max_setpoint_position_step;
  row.max_dv = r.max_setpoint_velocity_step;
  row.max_dyaw = r.max_setpoint_yaw_step;
  row.plan_evaluations = r.plan_evaluations;
  row.plan_queries = r.plan_field_queries;
  row.warm_seeded = r.warm_seeded;
  row.cycles = r.cycles;
  const double final_speed = r.samples.empty() ? 0.0 : r.samples.back().state.velocity.norm();
  row.outcome = understory::classify_flight(r.metrics, r.crashed, final_speed, params.arrival_speed,
                                            r.last_plan_status);
  row.bounded = variant.limit != Limit::none;
  if (row.bounded) {
    const understory::SpeedLimitParams& l = params.planner.speed_limit;
    auto truth = [&world](const Eigen::Vector3d& p) { return world(p, nullptr); };
    row.limit =
        understory::speed_limit_metrics(r.samples, truth, params.planner.resolved_speed_limit(),
                                        params.planner.limit_tolerance, l.exposure_s, l.focal_px);
  }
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

const char* const kCsvHeader =
    "job,preset,s_max,tracking,variant,seed,trunks,success,reached_goal,collision_free,length_m,"
    "flight_time_s,smoothness_m2s5,min_clearance_m,mean_speed_near,mean_speed_far,"
    "mean_speed_near_cruise,mean_speed_far_cruise,replan_median_ms,replan_p99_ms,replans,"
    "committed_conflicts,outcome,last_plan_status,stop_violations,max_yaw_rate,max_setpoint_dp_m,"
    "max_setpoint_dv_mps,max_setpoint_dyaw_rad,cycles_planned,cycles_kept,cycles_late,"
    "cycles_failed,cycles_stopping,max_speed_limit_ratio,max_blur_px,plan_evaluations,plan_queries,"
    "warm_seeded";

std::string csv_line(std::size_t job, const Row& r, bool timing) {
  std::ostringstream csv;
  csv << job << ',' << r.preset << ',' << r.s_max << ',' << r.tracking << ',' << r.variant << ','
      << r.seed << ',' << r.trunks << ',' << r.m.success << ',' << r.m.reached_goal << ','
      << r.m.collision_free << ',' << r.m.length_m << ',' << r.m.flight_time_s << ','
      << r.m.smoothness << ',' << r.m.min_clearance_m << ',' << r.m.mean_speed_near << ','
      << r.m.mean_speed_far << ',' << r.m.mean_speed_near_cruise << ',' << r.m.mean_speed_far_cruise
      << ',' << (timing ? r.m.replan_time_median_ms : NAN) << ','
      << (timing ? r.m.replan_time_p99_ms : NAN) << ',' << r.m.replan_count << ',' << r.forced
      << ',' << understory::to_string(r.outcome) << ',' << understory::to_string(r.last_plan_status)
      << ',' << r.stop_violations << ',' << r.max_yaw_rate << ',' << r.max_dp << ',' << r.max_dv
      << ',' << r.max_dyaw << ',' << r.cycles.planned << ',' << r.cycles.kept << ','
      << r.cycles.late << ',' << r.cycles.failed << ',' << r.cycles.stopping << ',';
  if (r.bounded)
    csv << r.limit.max_ratio << ',' << r.limit.max_blur_px;
  else
    csv << ',';
  csv << ',' << r.plan_evaluations << ',' << r.plan_queries << ',' << r.warm_seeded;
  return csv.str();
}

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> fields;  // our fields never contain a comma or a quote
  std::size_t from = 0;
  for (std::size_t comma; (comma = line.find(',', from)) != std::string::npos; from = comma + 1)
    fields.push_back(line.substr(from, comma - from));
  fields.push_back(line.substr(from));
  return fields;
}

/// The rows of one campaign: every flight's CSV line keyed by its job index.
struct Campaign {
  std::vector<std::string> header;
  std::map<std::size_t, std::string> lines;
};

/// Adds one CSV file's rows; false (with a message) on a different header or a repeated job.
bool read_csv(const std::string& path, Campaign& campaign) {
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) {
    std::fprintf(stderr, "--merge: cannot read %s\n", path.c_str());
    return false;
  }
  if (campaign.header.empty()) campaign.header = split_csv(line);
  if (split_csv(line) != campaign.header || campaign.header.front() != "job") {
    std::fprintf(stderr, "--merge: %s has another header (a different version or campaign)\n",
                 path.c_str());
    return false;
  }
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const std::size_t job = std::strtoull(line.c_str(), nullptr, 10);
    if (!campaign.lines.emplace(job, line).second) {
      std::fprintf(stderr, "--merge: job %zu appears twice (%s): merge each shard once\n", job,
                   path.c_str());
      return false;
    }
  }
  return true;
}

/// The clearance-bounded rows of a cell (issue 19), from the CSV rows: means over the
/// successful flights, the worst flown |v| / v_limit(d_true) and blur over all flights, the
/// flight time against "full" (the paper policy) on the same seeds.
template <typename Col>
void write_bounded_table(const std::string& cell, const std::vector<std::string>& variants,
                         const std::vector<std::vector<std::string>>& rows, const Col& col,
                         std::ostream& md) {
  auto num = [](const std::string& s) { return std::strtod(s.c_str(), nullptr); };
  auto in_cell = [&](const std::vector<std::string>& r, const std::string& v) {
    return r[col("preset")] + ',' + r[col("s_max")] + ',' + r[col("tracking")] == cell &&
           r[col("variant")] == v;
  };
  std::map<std::string, double> full_time;  // seed -> flight time of "full"
  for (const auto& r : rows)
    if (in_cell(r, "full") && r[col("success")] == "1")
      full_time[r[col("seed")]] = num(r[col("flight_time_s")]);
  bool header = false;
  for (const auto& v : variants) {
    std::vector<double> len, time, smooth, near, far, ratio, vs_full;
    int ok = 0, total = 0, over = 0;
    double worst = 0, blur = 0;
    for (const auto& r : rows) {
      if (!in_cell(r, v) || r[col("max_speed_limit_ratio")].empty()) continue;
      ++total;
      worst = std::max(worst, num(r[col("max_speed_limit_ratio")]));
      blur = std::max(blur, num(r[col("max_blur_px")]));
      over += num(r[col("max_speed_limit_ratio")]) > 1.05;
      if (r[col("success")] != "1") continue;
      ++ok;
      len.push_back(num(r[col("length_m")]));
      time.push_back(num(r[col("flight_time_s")]));
      smooth.push_back(num(r[col("smoothness_m2s5")]));
      const auto full = full_time.find(r[col("seed")]);
      if (full != full_time.end()) vs_full.push_back(time.back() / full->second - 1.0);
      const double n = num(r[col("mean_speed_near_cruise")]);
      const double f = num(r[col("mean_speed_far_cruise")]);
      if (std::isfinite(n) && std::isfinite(f)) {
        near.push_back(n);
        far.push_back(f);
        ratio.push_back(n / f);
      }
    }
    if (total == 0) continue;
    if (!header) {
      md << "Clearance-bounded speed policies (issue 19, docs/speed_limit.md). Worst values over "
            "all flights of the cell, v_limit without margins at the true distance d_true to "
            "the trunks and the ground; time against \"full\" (the paper policy) on the same "
            "seeds:\n\n"
            "| Policy | Success | Length (m) | Time (s) | Time vs paper | Smoothness (m^2/s^5) | "
            "Cruise speed near / far (m/s) | Near / far (max per flight) | "
            "Worst v / v_limit(d_true) | Flights over 1.05 | Worst blur (px) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n";
      header = true;
    }
    char line[640];
    std::snprintf(
        line, sizeof(line),
        "| %s | %d/%d (%.0f%%) | %.1f | %.1f | %+.0f%% | %.1f | %.2f / %.2f | %.2f "
        "(%.2f) | %.3f | %d | %.2f |\n",
        v.c_str(), ok, total, 100.0 * ok / std::max(total, 1), mean(len), mean(time),
        100.0 * mean(vs_full), mean(smooth), mean(near), mean(far), mean(near) / mean(far),
        ratio.empty() ? NAN : *std::max_element(ratio.begin(), ratio.end()), worst, over, blur);
    md << line;
  }
  if (header) md << "\n";
}

/// Tables per cell (preset, S_max, tracking) and variant, in job order, from the CSV rows only.
void write_tables(const Campaign& campaign, std::ostream& md) {
  const auto& h = campaign.header;
  auto col = [&h](const char* name) {
    return static_cast<std::size_t>(std::find(h.begin(), h.end(), name) - h.begin());
  };
  std::vector<std::vector<std::string>> rows;
  for (const auto& [job, line] : campaign.lines) {
    rows.push_back(split_csv(line));
    rows.back().resize(h.size());
  }
  auto num = [](const std::string& s) { return std::strtod(s.c_str(), nullptr); };
  const std::size_t c_preset = col("preset"), c_smax = col("s_max"), c_track = col("tracking"),
                    c_variant = col("variant"), c_seed = col("seed");
  std::vector<std::string> cells, variants;
  std::vector<double> seeds;
  for (const auto& r : rows) {
    const std::string cell = r[c_preset] + ',' + r[c_smax] + ',' + r[c_track];
    if (std::find(cells.begin(), cells.end(), cell) == cells.end()) cells.push_back(cell);
    if (std::find(variants.begin(), variants.end(), r[c_variant]) == variants.end())
      variants.push_back(r[c_variant]);
    seeds.push_back(num(r[c_seed]));
  }
  const std::size_t highest = campaign.lines.empty() ? 0 : campaign.lines.rbegin()->first + 1;
  if (highest != campaign.lines.size())
    md << "**Incomplete: " << highest - campaign.lines.size() << " of the first " << highest
       << " jobs are missing** (a shard not merged or not finished).\n\n";
  md << "Seeds " << (seeds.empty() ? 0 : *std::min_element(seeds.begin(), seeds.end())) << ".."
     << (seeds.empty() ? 0 : *std::max_element(seeds.begin(), seeds.end()))
     << " per cell, the same seeds for every variant. Means over the "
        "successful flights (length, time, smoothness, speeds); planning time is the median over "
        "all replans of all flights of the cell, p99 likewise; min clearance is the minimum over "
        "all flights. Failures: collision / stopped safely / timeout / no path "
        "(sim/flight_outcome.hpp).\n\n";
  for (const auto& cell : cells) {
    const auto cf = split_csv(cell);
    md << "### " << cf[0] << " forest, S_max = v_max = " << cf[1] << " m/s, " << cf[2]
       << " tracking\n\n";
    md << "| Method | Length (m) | Time (s) | Smoothness (m^2/s^5) | Planning time median / p99 "
          "(ms) | Success | Min clearance (m) | Speed near / far (m/s) | Cruise speed near / far "
          "(m/s) | Failures: collision / stopped / timeout / no path |\n"
          "|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& v : variants) {
      std::vector<double> len, time, smooth, near, far, cruise_near, cruise_far, plan_med, plan_p99;
      std::map<std::string, int> outcomes;
      int ok = 0, total = 0;
      double min_clear = INFINITY;
      for (const auto& r : rows) {
        if (r[c_preset] + ',' + r[c_smax] + ',' + r[c_track] != cell || r[c_variant] != v) continue;
        ++total;
        ++outcomes[r[col("outcome")]];
        min_clear = std::min(min_clear, num(r[col("min_clearance_m")]));
        plan_med.push_back(num(r[col("replan_median_ms")]));
        plan_p99.push_back(num(r[col("replan_p99_ms")]));
        if (r[col("success")] != "1") continue;
        ++ok;
        len.push_back(num(r[col("length_m")]));
        time.push_back(num(r[col("flight_time_s")]));
        smooth.push_back(num(r[col("smoothness_m2s5")]));
        const std::pair<const char*, std::vector<double>*> speeds[] = {
            {"mean_speed_near", &near},
            {"mean_speed_far", &far},
            {"mean_speed_near_cruise", &cruise_near},
            {"mean_speed_far_cruise", &cruise_far}};
        for (const auto& [name, out] : speeds)
          if (std::isfinite(num(r[col(name)]))) out->push_back(num(r[col(name)]));
      }
      if (total == 0) continue;
      char line[640];
      std::snprintf(line, sizeof(line),
                    "| %s | %.1f | %.1f | %.1f | %.2f / %.2f | %d/%d (%.0f%%) | %.3f | %.2f / %.2f "
                    "| %.2f / %.2f | %d / %d / %d / %d |\n",
                    v.c_str(), mean(len), mean(time), mean(smooth), median(plan_med),
                    median(plan_p99), ok, total, 100.0 * ok / std::max(total, 1), min_clear,
                    mean(near), mean(far), mean(cruise_near), mean(cruise_far),
                    outcomes["collision"], outcomes["stopped_safely"], outcomes["timeout"],
                    outcomes["no_path"]);
      md << line;
    }
    md << "\n";
    write_bounded_table(cell, variants, rows, col, md);
  }
}

/// Writes the campaign's CSV (header, rows in job order) and, if md_path is not empty, its tables.
int write_outputs(const Campaign& campaign, const std::string& csv_path,
                  const std::string& md_path) {
  std::ofstream csv(csv_path);
  for (std::size_t k = 0; k < campaign.header.size(); ++k)
    csv << (k ? "," : "") << campaign.header[k];
  csv << '\n';
  for (const auto& [job, line] : campaign.lines) csv << line << '\n';
  if (!csv) {
    std::fprintf(stderr, "cannot write %s\n", csv_path.c_str());
    return 1;
  }
  if (!md_path.empty()) {
    std::ofstream md(md_path);
    write_tables(campaign, md);
  }
  std::fprintf(stderr, "wrote %s%s%s\n", csv_path.c_str(), md_path.empty() ? "" : " and ",
               md_path.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 50, jobs = 2, shard = 1, shards = 1, first_seed = 1;
  bool timing = true, md_given = false;
  std::string csv_path = "reproduction.csv", md_path = "reproduction_tables.md", cells_arg = "all";
  std::vector<std::string> merge;
  std::vector<Variant> variants(std::begin(kVariants), std::end(kVariants));
  std::vector<understory::MapSource> maps = {understory::MapSource::perfect_hits};
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--merge")) {
      while (i + 1 < argc && std::strncmp(argv[i + 1], "--", 2)) merge.push_back(argv[++i]);
      if (merge.empty()) {
        std::fprintf(stderr, "--merge: list the shard CSV files\n");
        return 2;
      }
      continue;
    }
    if (i + 1 == argc) {
      std::fprintf(stderr, "%s needs a value\n", argv[i]);
      return 2;
    }
    ++i;
    if (!std::strcmp(argv[i - 1], "--seeds"))
      seeds = std::atoi(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--jobs"))
      jobs = std::atoi(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--csv"))
      csv_path = argv[i];
    else if (!std::strcmp(argv[i - 1], "--md"))
      md_path = argv[i], md_given = true;
    else if (!std::strcmp(argv[i - 1], "--cells"))
      cells_arg = argv[i];
    else if (!std::strcmp(argv[i - 1], "--first-seed"))
      first_seed = std::atoi(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--speed-margin"))
      g_speed_margin = std::atof(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--field-error"))
      g_field_error = std::atof(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--stop-margin"))
      g_stop_margin = std::atof(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--plan-radius"))
      g_plan_radius = std::atof(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--model-radius"))
      g_model_radius = std::atof(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--warm-start")) {
      if (std::strcmp(argv[i], "on") && std::strcmp(argv[i], "off")) {
        std::fprintf(stderr, "--warm-start: on or off\n");
        return 2;
      }
      g_warm_start = !std::strcmp(argv[i], "on");
    } else if (!std::strcmp(argv[i - 1], "--ground-margin"))
      g_ground_margin = std::atof(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--plateau-delta"))
      g_plateau_delta = std::atof(argv[i]);
    else if (!std::strcmp(argv[i - 1], "--precondition")) {
      if (!std::strcmp(argv[i], "on")) {
        g_precondition = 1;
      } else if (!std::strcmp(argv[i], "off")) {
        g_precondition = 0;
      } else if (!std::strcmp(argv[i], "retries")) {
        g_precondition = 2;
      } else {
        std::fprintf(stderr, "--precondition: on, off or retries\n");
        return 2;
      }
    } else if (!std::strcmp(argv[i - 1], "--profile")) {
      if (std::sscanf(argv[i], "%lf,%lf", &g_profile_v_near, &g_profile_d_near) != 2) {
        std::fprintf(stderr, "--profile: v_near,d_near (m/s, m)\n");
        return 2;
      }
    } else if (!std::strcmp(argv[i - 1], "--map")) {
      maps.clear();
      for (const char* c = argv[i]; *c;) {
        const char* end = std::strchr(c, ',');
        const std::string name(c, end ? static_cast<std::size_t>(end - c) : std::strlen(c));
        if (name == "perfect") {
          maps.push_back(understory::MapSource::perfect_hits);
        } else if (name == "occupancy") {
          maps.push_back(understory::MapSource::occupancy_map);
        } else {
          std::fprintf(stderr, "--map: a comma-separated list of perfect, occupancy\n");
          return 2;
        }
        c = end ? end + 1 : c + name.size();
      }
    } else if (!std::strcmp(argv[i - 1], "--timing"))
      timing = std::strcmp(argv[i], "off") != 0;
    else if (!std::strcmp(argv[i - 1], "--shard")) {
      char rest = 0;
      if (std::sscanf(argv[i], "%d/%d%c", &shard, &shards, &rest) != 2 || shards < 1 || shard < 1 ||
          shard > shards) {
        std::fprintf(stderr, "--shard K/N with 1 <= K <= N, e.g. --shard 3/8\n");
        return 2;
      }
    } else if (!std::strcmp(argv[i - 1], "--variants")) {
      // A comma-separated subset of the variants by name ("full", "without J_ea", "survey"...).
      std::vector<Variant> chosen;
      for (const char* c = argv[i]; *c;) {
        const char* end = std::strchr(c, ',');
        const std::string name(c, end ? static_cast<std::size_t>(end - c) : std::strlen(c));
        const auto it = std::find_if(std::begin(kVariants), std::end(kVariants),
                                     [&](const Variant& v) { return v.name == name; });
        if (it == std::end(kVariants)) {
          std::fprintf(stderr, "--variants: unknown variant \"%s\"\n", name.c_str());
          return 2;
        }
        chosen.push_back(*it);
        c = end ? end + 1 : c + name.size();
      }
      variants = chosen;
    } else if (!std::strcmp(argv[i - 1], "--lambda-a")) {
      variants.clear();
      for (const char* c = argv[i]; *c;) {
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
      std::fprintf(stderr, "unknown option %s\n", argv[i - 1]);
      return 2;
    }
  }
  {
    std::vector<Variant> on_maps;
    for (const Variant& v : variants)
      for (const understory::MapSource m : maps) {
        on_maps.push_back(v);
        on_maps.back().map = m;
        if (m == understory::MapSource::occupancy_map) on_maps.back().name += " on occupancy map";
      }
    variants = on_maps;
  }
  if (!merge.empty()) {
    Campaign campaign;
    for (const auto& path : merge)
      if (!read_csv(path, campaign)) return 1;
    return write_outputs(campaign, csv_path, md_path);
  }
  if (seeds < 1 || jobs < 1 || first_seed < 1) {
    std::fprintf(stderr, "--seeds, --first-seed and --jobs must be >= 1\n");
    return 2;
  }
  std::vector<Cell> cells = {{"dense", 2.0, false}, {"dense", 3.0, false}, {"sparse", 2.0, false}};
  if (cells_arg == "all") {
    cells.push_back({"sparse", 3.0, false});
    cells.push_back({"dense", 2.0, true});
    cells.push_back({"dense", 3.0, true});
    cells.push_back({"sparse", 2.0, true});
    cells.push_back({"sparse", 3.0, true});
  } else if (cells_arg == "presets") {
    cells.clear();
    for (const char* preset : kWorldPresets)
      for (const double s_max : {2.0, 3.0}) cells.push_back({preset, s_max, false});
  } else if (cells_arg != "paper") {
    // One modelled-tracking cell: <preset>-<S_max>, e.g. dense-2 or dense_branches-3.
    const std::size_t dash = cells_arg.rfind('-');
    const std::string preset = cells_arg.substr(0, dash);
    const double s_max = dash == std::string::npos ? 0.0 : std::atof(cells_arg.c_str() + dash + 1);
    const char* name = preset == "dense" ? "dense" : preset == "sparse" ? "sparse" : nullptr;
    for (const char* p : kWorldPresets)
      if (preset == p) name = p;
    if (!name || !(s_max > 0)) {
      std::fprintf(stderr,
                   "--cells: all, paper, presets, or <preset>-<S_max> with a preset of dense, "
                   "sparse, dense_branches, undergrowth, slope, mixed, e.g. dense-2\n");
      return 2;
    }
    cells = {{name, s_max, false}};
  }
  struct Job {
    std::size_t index;  ///< position in the full (unsharded) list: the CSV's job column
    const Cell* cell;
    const Variant* variant;
    std::uint64_t seed;
  };
  std::vector<Job> work;
  std::size_t index = 0;
  for (const auto& c : cells)
    for (const auto& v : variants)
      for (int s = first_seed; s < first_seed + seeds; ++s, ++index)
        if (index % shards == static_cast<std::size_t>(shard - 1))
          work.push_back({index, &c, &v, static_cast<std::uint64_t>(s)});
  std::vector<Row> rows(work.size());
  std::atomic<std::size_t> next{0}, done{0};
  std::mutex print;
  auto worker = [&] {
    for (std::size_t k; (k = next++) < work.size();) {
      rows[k] = fly_one(*work[k].cell, *work[k].variant, work[k].seed);
      const std::size_t n = ++done;
      std::lock_guard<std::mutex> lock(print);
      std::fprintf(stderr, "\r[%zu/%zu] %s S_max=%.0f %s %-32s seed %llu: %s   ", n, work.size(),
                   rows[k].preset.c_str(), rows[k].s_max, rows[k].tracking.c_str(),
                   rows[k].variant.c_str(), static_cast<unsigned long long>(rows[k].seed),
                   understory::to_string(rows[k].outcome));
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < jobs; ++j) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  std::fprintf(stderr, "\n");

  Campaign campaign;
  campaign.header = split_csv(kCsvHeader);
  for (std::size_t k = 0; k < work.size(); ++k)
    campaign.lines.emplace(work[k].index, csv_line(work[k].index, rows[k], timing));
  return write_outputs(campaign, csv_path, shards > 1 && !md_given ? std::string() : md_path);
}
