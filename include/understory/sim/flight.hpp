#pragma once
// Receding-horizon forest flight (design card section 6, issues 7 and 18): the simulation is a
// world, a depth camera and a tracker around library code. The camera senses the true trunks,
// its hits fill a rolling local VoxelEsdf, and the library's FlightManager
// (flight/flight_manager.hpp) does all the planning logic on ONLY that local map: it re-checks
// the committed trajectory, replans from the committed reference at now + latency_s, holds a
// verified stop, and the library's SetpointStream turns the result into the setpoints (with
// yaw) that the tracking model flies; the true position is what is checked.
//
// Per simulation step (sim_step_s):
//   1. camera frame due (15 Hz) -> scan from the true pose, with the setpoint's yaw, insert
//      the hits;
//   2. cycle due (10 Hz) -> recompute the ESDF if the map changed, FlightManager::step() with
//      the true state as odometry; the simulation re-checks independently that the manager
//      holds a trajectory that ends at rest in free space (stop_guarantee_violations);
//   3. the next setpoint (SetpointStream at 1 / sim_step_s) -> the tracker steps towards it;
//      the true state is recorded.
// Planning takes no simulated time (FlightManagerParams::late_by_wall_clock is off: the result
// does not depend on the machine's load); a plan still starts latency_s after its cycle.
// The flight ends at the goal (within tolerance and nearly at rest), on a crash (true
// clearance below the drone radius) or at the time limit.
//
// Faults (FlightFaults, docs/flight.md's fault table): a plan that times out, plans that fail
// several cycles in a row, and a trunk that appears in the true world ahead of the drone.
//
// Moving obstacles (issue 9, the overload with a MovingBox list): the camera also sees the
// boxes at the frame's time and the crash check uses their true position at the true time.
// FlightParams::moving_obstacle_mode says what the planner gets:
//   baseline   every hit goes into the VoxelEsdf, as in the paper's static-map planner (the map
//              never clears a voxel, so a moving box leaves a trail of occupied voxels);
//   predictive hits labelled with a box (the camera's label, a simplification: perfect
//              segmentation and data association) stay out of the map; per frame their
//              centroid updates that box's ConstantVelocityFilter, and each replan plans in
//              DynamicField(map, {track predictions}) from start_time = the simulation time.
//              Tracks not updated for track_timeout_s are dropped; the size of a tracked box
//              is a prior (tracked_half_extents), not estimated from the hits.
// Without moving boxes the flight is the same, bit for bit, as the overload without them.

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <type_traits>
#include <vector>

#include "understory/bspline/uniform_bspline.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/field/moving_obstacles.hpp"
#include "understory/field/voxel_esdf.hpp"
#include "understory/flight/flight_manager.hpp"
#include "understory/flight/setpoint.hpp"
#include "understory/map/esdf_map.hpp"
#include "understory/planner/planner.hpp"
#include "understory/sim/depth_noise.hpp"
#include "understory/sim/depth_sensor.hpp"
#include "understory/sim/metrics.hpp"
#include "understory/sim/moving_box.hpp"
#include "understory/sim/tracker.hpp"
#include "understory/sim/world.hpp"

namespace understory {

/// What the flight loop does with camera hits on moving obstacles (file comment).
enum class MovingObstacleMode {
  baseline,    ///< all hits into the static map (the paper's planner)
  predictive,  ///< labelled hits tracked, the planner given a time-aware DynamicField
};

/// Injected faults (docs/flight.md). Times are simulated seconds; infinity: no fault.
struct FlightFaults {
  /// The first plan of a cycle at or after this time takes 1 s (it comes late).
  double plan_timeout_at_s = std::numeric_limits<double>::infinity();
  /// From the first cycle at or after this time, `plan_failures` plans in a row fail
  /// (optimization_failed).
  double plan_failures_at_s = std::numeric_limits<double>::infinity();
  int plan_failures = 3;
  /// At the first step at or after this time with a true speed of at least trunk_min_speed,
  /// a trunk (radius trunk_radius, from the ground to 10 m) appears in the true world with
  /// its surface trunk_ahead_m ahead of the drone along its horizontal velocity.
  double trunk_at_s = std::numeric_limits<double>::infinity();
  double trunk_min_speed = 0.0;  ///< m/s
  double trunk_ahead_m = 2.0;    ///< m, drone centre to trunk surface
  double trunk_radius = 0.15;    ///< m
};

/// Where the local map comes from (issue 17, docs/map.md).
enum class MapSource {
  perfect_hits,   ///< every camera hit marks its voxel of a VoxelEsdf (the paper's setting)
  occupancy_map,  ///< each frame as a noisy depth image into an OccupancyMap + EsdfMap
};

struct FlightParams {
  /// The planner's time_budget is 60 s here, not PlannerParams' 0.05 s: fly() runs on
  /// simulated time, and a wall-clock budget would make a simulated flight (and the paper
  /// cells of bench_reproduction) depend on the host's load. Set it back to study budgets.
  PlannerParams planner = [] {
    PlannerParams p;
    p.time_budget = 60.0;
    return p;
  }();
  /// The flight manager's own parameters (its planner parameters are `planner`).
  StopParams stop;
  YawParams yaw;
  double latency_s = 0.05;  ///< s, FlightManagerParams::latency_s
  FlightFaults faults;
  DepthCameraParams camera;
  TrackerParams<double> tracker;
  MetricsParams metrics;
  double replan_rate_hz = 10.0;  ///< receding-horizon rate (paper: 10-20 Hz)
  double sim_step_s = 0.01;      ///< integration and sampling step (s)
  double time_limit_s = 120.0;   ///< the flight is abandoned after this (s)
  double arrival_speed = 0.3;    ///< the flight ends within goal tolerance below this (m/s)
  /// Local map: a VoxelEsdf window of this many voxels at the planner's resolution, rolled
  /// with the drone and shifted `map_lookahead` metres ahead along the direction to the goal
  /// (the camera sees forwards, so most of the window should be in front).
  Eigen::Vector3i map_size = Eigen::Vector3i(100, 100, 45);
  double map_lookahead = 3.0;  ///< m
  double map_min_z = -1.0;     ///< z of the window's floor (m)
  /// The window holds the world's ground: with a margin >= 0, when the floor (map_min_z) is
  /// less than this far (m) below the ground under the start, fly() lowers it to this far
  /// below, keeping the window's top (map_size.z() grows), so that the camera's hits on the
  /// ground enter the map (map_window_floor()). A window whose floor lies above the ground
  /// reads the space down to it as free (VoxelEsdf's OutsidePolicy::free below the floor), and
  /// a plan that dodges an obstacle by going under it can fly into the ground (the
  /// preconditioned back end did, docs/simulation.md). Negative (the default, the paper
  /// tables' window): the window as given. 0.5 m is what map_the_ground() uses; as the
  /// default it moved 163 of the 300 paper-cell flights and lost one (docs/performance.md,
  /// "Query economy", session 7), so it is opt-in until that is decided.
  double ground_margin_m = -1.0;
  /// Uneven ground: the goal is followed through waypoints this far apart (m, horizontal) at
  /// the mission's height above the ground, flown as a path (FlightManagerParams::
  /// follow_waypoint_path: the local goal is the point of the path at the horizon, no plan
  /// stops before the goal), each also passed within the radius (m). 2 m apart, a chord of
  /// the presets' ground (wavelengths >= 15 m) leaves it by at most a few centimetres.
  double terrain_waypoint_spacing_m = 2.0;
  double terrain_waypoint_radius_m = 2.5;
  /// The window is re-centred once its ideal origin is this far from the current one (m).
  double map_recenter_distance = 1.0;
  bool planning_enabled = true;       ///< false: fly the straight line start->goal (checker test)
  bool fixed_step_extension = false;  ///< ablation: no eta in the goal extension
  /// occupancy_map: the camera's hits are rendered into its depth image, degraded by
  /// depth_noise and inserted with OccupancyMap::insert_depth_image into the same window
  /// (free space cleared by rays, moving objects forgotten); the vehicle flies on its
  /// EsdfMap (occupancy_field).
  MapSource map_source = MapSource::perfect_hits;
  /// occupancy_map: the map's sensor model (fly() sets origin, resolution, size and
  /// max_range = the camera's range). OctoMap's hit / miss / clamping with the occupancy
  /// threshold at 0.8 instead of 0.5 (EGO-Planner's grid map uses the same p_occ): a
  /// never-observed voxel is occupied after two hits (2 logit(0.7) = 1.69 >= logit(0.8) =
  /// 1.39), so one outlier pixel neither makes an obstacle nor hides the space behind it; and
  /// pixels without a return clear their ray up to the camera's range (as that grid map
  /// does), so the space behind trunks that other rays pass by is seen free.
  /// docs/map.md, "Noisy depth cameras".
  OccupancyMap::Params occupancy_map = [] {
    OccupancyMap::Params p;
    p.occupancy_threshold = 0.8;
    p.no_return_range = 1e3;  // m, clipped to max_range
    return p;
  }();
  DepthNoiseParams depth_noise;
  EsdfMap::Params occupancy_field;
  /// Moving obstacles only: how their hits reach the planner (file comment).
  MovingObstacleMode moving_obstacle_mode = MovingObstacleMode::baseline;
  /// Predictive mode: the per-obstacle track (field/moving_obstacles.hpp defaults).
  ConstantVelocityFilter<double>::Params track_filter;
  /// Predictive mode: inflation of the predicted boxes (field/moving_obstacles.hpp defaults).
  DynamicField<VoxelEsdf<double>, double>::Params dynamic_field;
  /// Predictive mode: half extents given to every track (m): the paper's 0.5 m cube, known a
  /// priori. The near-face centroid's bias is the DynamicField inflation's to cover.
  Eigen::Vector3d tracked_half_extents = Eigen::Vector3d::Constant(0.25);
  double track_timeout_s = 1.0;  ///< predictive: a track unseen this long is dropped (s)
  /// Called after every cycle with the simulation time, the cycle's report, the manager, the
  /// distance field the manager planned on (the VoxelEsdf, or the EsdfMap of the occupancy
  /// map: map_distance(p) is its signed distance at p, m) and the true state (traces and
  /// debugging; empty: not called). Does not change the flight.
  std::function<void(double t, const CycleReport&, const FlightManager&,
                     const std::function<double(const Eigen::Vector3d&)>& map_distance,
                     const State<double>& true_state)>
      cycle_observer;
};

/// One replan of a flight with moving obstacles (diagnostics for traces).
struct ReplanRecord {
  double time_s = 0.0;
  Status status = Status::success;
  int tracks = 0;  ///< predictive: predicted obstacles given to the planner
  /// The first track's estimate at time_s (m, m/s); NaN without one.
  Eigen::Vector3d track_position = Eigen::Vector3d::Constant(std::nan(""));
  Eigen::Vector3d track_velocity = Eigen::Vector3d::Constant(std::nan(""));
};

struct FlightResult {
  Status status = Status::success;  ///< invalid input to the flight itself, else success
  FlightMetrics metrics;
  std::vector<FlightSample> samples;    ///< true states every sim step
  std::vector<double> replan_times_ms;  ///< wall-clock planner time per call
  /// wall-clock time of each FlightManager::step() without its plan() (ms), bench_flight's
  std::vector<double> cycle_overhead_ms;
  std::map<Status, int> plan_statuses;  ///< planner outcomes over the flight
  /// The last replan's outcome (success if none): sim/flight_outcome.hpp's no_path test.
  Status last_plan_status = Status::success;
  /// Cycles whose committed trajectory met the newly sensed map (the manager switched to a
  /// fresh stop, or replaced it with a plan in the same cycle).
  int committed_conflicts = 0;
  CycleCounts cycles;  ///< the manager's outcomes (planned, kept, late, failed, stopping)
  /// Cycles after which the simulation's own check found no trajectory ending at rest in free
  /// space (the manager's trajectory sampled every 10 ms against the map: each sample clear of
  /// the drone radius, at rest at the end), or the manager reported none. Must be 0.
  int stop_guarantee_violations = 0;
  std::vector<Setpoint> setpoints;  ///< the stream the tracker flew, one per sim step
  // Largest change between consecutive setpoints (m, m/s, rad) and largest |yaw rate| (rad/s).
  double max_setpoint_position_step = 0.0;
  double max_setpoint_velocity_step = 0.0;
  double max_setpoint_yaw_step = 0.0;
  double max_yaw_rate = 0.0;
  // Faults: when the trunk appeared (s), the true speed then (m/s); NaN if it did not.
  double fault_trunk_time_s = std::numeric_limits<double>::quiet_NaN();
  double fault_trunk_speed_mps = std::numeric_limits<double>::quiet_NaN();
  int injected_plan_faults = 0;  ///< plans made late or failed by FlightFaults
  // The planner's work over every plan() of the flight (deterministic, unlike the times).
  long long plan_evaluations = 0;    ///< cost evaluations (PlanResult::solver_evaluations)
  long long plan_field_queries = 0;  ///< field calls (PlanResult::field_queries.total())
  int warm_seeded = 0;     ///< plans flown from the previous plan (PlannerParams::warm_start)
  int warm_fell_back = 0;  ///< warm starts whose candidate failed its post-check
  bool crashed = false;    ///< true clearance fell below the drone radius
  // Moving obstacles (zero / +inf without them). metrics.collision_free and metrics.success
  // also require min_moving_clearance_m >= the drone radius; metrics.min_clearance_m stays the
  // clearance to trunks and ground.
  double min_moving_clearance_m = std::numeric_limits<double>::infinity();  ///< m, polyline
  double min_moving_clearance_time_s = 0.0;  ///< s, start of the closest segment
  bool crashed_into_moving = false;          ///< the crash was a moving box
  int moving_hits = 0;                       ///< camera hits on moving boxes, all frames
  int frames_seeing_moving = 0;              ///< frames with at least one such hit
  /// Time of the first such frame (s); NaN if the camera never saw a moving box.
  double first_moving_seen_s = std::numeric_limits<double>::quiet_NaN();
  int tracked_replans = 0;  ///< predictive: replans given at least one predicted obstacle
  std::vector<ReplanRecord> replan_log;  ///< one per replan, only with moving boxes
};

/// Lowers a map window's floor `floor_z` (m) to `margin_m` below the ground at `ground_z`
/// (m) when it is higher, keeping the window's top: `size_z` (voxels of `resolution_m`) grows
/// to cover it. Nothing changes for a floor already that low, a negative margin or a ground_z
/// that is not finite (no ground). fly() applies it with FlightParams::ground_margin_m and the
/// ground under the start.
inline void map_window_floor(double ground_z, double margin_m, double resolution_m, double& floor_z,
                             int& size_z) {
  if (!(margin_m >= 0.0) || !std::isfinite(ground_z)) return;
  const double lowest = ground_z - margin_m;
  // A floor already there up to rounding (the presets' start.z() - 2.0 over a ground 1.5 m
  // under the start) stays bit for bit: its voxel lattice, and so its flights, are unchanged.
  if (!(lowest < floor_z - 1e-9)) return;
  const double top = floor_z + size_z * resolution_m;
  floor_z = lowest;
  size_z = static_cast<int>(std::ceil((top - floor_z) / resolution_m - 1e-9));
}

namespace detail {
/// The simulation's own check of the stop guarantee after a cycle: the manager's trajectory,
/// sampled every 10 ms from `now` until it is at rest, keeps every sample at least
/// drone_radius from the obstacles of `field` (at the sample's time for a time-aware field) and
/// is at rest at the end. Pointwise, independent of check_trajectory's certification.
template <typename Field>
bool holds_verified_stop(const FlightManager& manager, const Field& field, double now,
                         double drone_radius) {
  if (!manager.has_trajectory()) return false;
  const double rest = manager.committed().rest_time();
  if (!std::isfinite(rest)) return false;
  for (double t = now;; t += 0.01) {
    const double tc = std::min(t, rest);
    if (!(field_distance_at<double>(field, manager.at(tc).position, tc) >= drone_radius))
      return false;
    if (tc >= rest) break;
  }
  // At rest: v = a = 0 up to the rounding of rest - start_time inside at() (1e-9 m/s).
  const Kinematics end = manager.at(rest);
  return end.velocity.norm() <= 1e-9 && end.acceleration.norm() <= 1e-9;
}
}  // namespace detail

/// The flight in a true World (sim/world.hpp) with moving boxes. Bad boxes (MovingBox::valid()
/// false) are non_finite_input for NaN/inf members, else invalid_parameters. On uneven ground
/// the local map's floor follows the ground under the window centre (map_min_z is relative to
/// the ground under the start), and so does the goal (terrain waypoints, FlightParams).
inline FlightResult fly(const World& world_in, const std::vector<MovingBox<double>>& moving,
                        const Eigen::Vector3d& start, const Eigen::Vector3d& goal,
                        const FlightParams& params) {
  FlightResult out;
  if (!start.allFinite() || !goal.allFinite()) {
    out.status = Status::non_finite_input;
    return out;
  }
  for (const auto& box : moving) {
    if (!box.valid()) {
      out.status = box.position.allFinite() && box.velocity.allFinite() &&
                           box.half_extents.allFinite() && std::isfinite(box.time)
                       ? Status::invalid_parameters
                       : Status::non_finite_input;
      return out;
    }
  }
  if (!(params.sim_step_s > 0) || !(params.replan_rate_hz > 0) || !(params.time_limit_s > 0) ||
      !(params.terrain_waypoint_spacing_m > 0) || !(params.terrain_waypoint_radius_m >= 0) ||
      !std::isfinite(params.ground_margin_m)) {
    out.status = Status::invalid_parameters;
    return out;
  }
  // Every component's parameters are checked here: an unusable camera would leave the map
  // empty and the plans would fly through trunks; an unusable planner would hover forever.
  if (!Planner::check_params(params.planner).empty()) {
    out.status = Planner::parameter_status(params.planner);
    return out;
  }
  for (const Status component : {validate(params.camera), validate(params.tracker)}) {
    if (component != Status::success) {
      out.status = component;
      return out;
    }
  }
  FlightManagerParams manager_params;
  manager_params.planner = params.planner;
  manager_params.stop = params.stop;
  manager_params.latency_s = params.latency_s;
  manager_params.cycle_period_s = 1.0 / params.replan_rate_hz;
  manager_params.late_by_wall_clock = false;
  if (!FlightManager::check_params(manager_params).empty() ||
      !check_yaw_params(params.yaw).empty()) {
    out.status = Status::invalid_parameters;
    return out;
  }
  // The true world; a fault may add a trunk to a copy.
  const World* world_ptr = &world_in;
  std::optional<World> faulted;

  const bool uneven_ground = world_in.ground() && !world_in.ground()->is_plane();
  if (uneven_ground) {
    manager_params.waypoint_radius = params.terrain_waypoint_radius_m;
    manager_params.follow_waypoint_path = true;
  }
  FlightManager manager(manager_params);
  manager.planner().set_fixed_step_extension(params.fixed_step_extension);
  // Over uneven ground the goal follows the ground: waypoints every terrain_waypoint_spacing_m
  // (horizontally) along start -> goal, each above the ground there by the start's height
  // above ground interpolated to the goal's; each counts as passed within
  // terrain_waypoint_radius_m. The straight line to a goal beyond a hill would run through it.
  if (uneven_ground) {
    const double start_above = start.z() - world_in.ground_height(start.x(), start.y());
    const double goal_above = goal.z() - world_in.ground_height(goal.x(), goal.y());
    const double span = (goal.head<2>() - start.head<2>()).norm();
    const int legs =
        std::max(1, static_cast<int>(std::ceil(span / params.terrain_waypoint_spacing_m)));
    std::vector<Eigen::Vector3d> waypoints;
    for (int k = 1; k < legs; ++k) {
      const double s = static_cast<double>(k) / legs;
      const Eigen::Vector2d xy = start.head<2>() + s * (goal.head<2>() - start.head<2>());
      waypoints.emplace_back(
          xy.x(), xy.y(),
          world_in.ground_height(xy.x(), xy.y()) + start_above + s * (goal_above - start_above));
    }
    waypoints.push_back(goal);
    manager.set_waypoints(std::move(waypoints));
  } else {
    manager.set_goal(goal);
  }
  int failures_left = params.faults.plan_failures;
  bool timeout_done = false;
  manager.set_plan_hook([&](double now, PlanResult& r, double& elapsed_s) {
    out.plan_evaluations += r.solver_evaluations;
    out.plan_field_queries += static_cast<long long>(r.field_queries.total());
    out.warm_seeded += r.warm_start == WarmStart::seeded;
    out.warm_fell_back += r.warm_start == WarmStart::fell_back;
    if (!timeout_done && now + 1e-12 >= params.faults.plan_timeout_at_s) {
      timeout_done = true;
      elapsed_s = 1.0;
      ++out.injected_plan_faults;
    }
    if (failures_left > 0 && now + 1e-12 >= params.faults.plan_failures_at_s) {
      --failures_left;
      r.status = Status::optimization_failed;
      r.message = "injected fault";
      r.trajectory = UniformBSpline<double, 3>();
      ++out.injected_plan_faults;
    }
  });
  DepthCamera<double> camera(params.camera);
  Tracker<double> tracker(params.tracker);
  // The window holds the ground under the start (FlightParams::ground_margin_m).
  double map_min_z = params.map_min_z;
  Eigen::Vector3i map_size = params.map_size;
  if (world_in.ground())
    map_window_floor(world_in.ground_height(start.x(), start.y()), params.ground_margin_m,
                     params.planner.resolution, map_min_z, map_size.z());
  typename VoxelEsdf<double>::Params map_params;
  map_params.resolution = params.planner.resolution;
  map_params.size = map_size;
  VoxelEsdf<double> map(map_params);
  if (map.status() != Status::success) {
    out.status = map.status();
    return out;
  }
  const Eigen::Vector3d map_extent = map_size.cast<double>() * map_params.resolution;
  auto window_origin = [&](const Eigen::Vector3d& p) {
    Eigen::Vector3d ahead = goal - p;
    ahead.z() = 0.0;
    const double n = ahead.norm();
    Eigen::Vector3d centre = p;
    if (n > 1e-9) centre += ahead * (std::min(n, params.map_lookahead) / n);
    Eigen::Vector3d origin = centre - 0.5 * map_extent;
    origin.z() = map_min_z;
    if (world_in.ground() && !world_in.ground()->is_plane())
      origin.z() += world_in.ground_height(centre.x(), centre.y()) -
                    world_in.ground_height(start.x(), start.y());
    return origin;
  };
  map.recenter(window_origin(start));
  // MapSource::occupancy_map: the same window as an OccupancyMap and its distance field.
  const bool occupancy = params.map_source == MapSource::occupancy_map;
  std::optional<OccupancyMap> occupancy_map;
  std::optional<EsdfMap> occupancy_field;
  DepthNoise depth_noise(params.depth_noise);
  std::vector<float> depth_image;
  const PinholeIntrinsics intrinsics = depth_camera_intrinsics(params.camera);
  if (occupancy) {
    if (depth_noise.status() != Status::success) {
      out.status = depth_noise.status();
      return out;
    }
    OccupancyMap::Params op = params.occupancy_map;
    op.origin = map.params().origin;
    op.resolution = map_params.resolution;
    op.size = map_size;
    op.max_range = params.camera.range;
    // A return nearer to the camera than the drone radius would lie inside the vehicle (the
    // camera is at its centre): it can only be noise. DepthNoise draws its outliers uniform in
    // (0, range], and a few per frame land within the camera's own voxel; two of them while
    // the drone is slow made that voxel occupied, the next plan start_in_collision and the
    // drone stop where nothing was (mixed-2 seed 22 on occupancy, 4 stop-guarantee
    // violations). A real D435 reports nothing below its minimum depth (0.1-0.3 m) either.
    op.min_range = std::max(op.min_range, params.planner.drone_radius);
    occupancy_map.emplace(op);
    occupancy_field.emplace(*occupancy_map, params.occupancy_field);
    if (occupancy_field->status() != Status::success) {
      out.status = occupancy_field->status();
      return out;
    }
    // The space the vehicle fills at the start is free (it is standing there).
    occupancy_map->set_free_sphere(start, params.planner.drone_radius + map_params.resolution);
  }

  State<double> true_state;
  true_state.position = start;
  tracker.reset(true_state);

  // planning_enabled = false: a straight line at S_max through knot points, no obstacle
  // awareness at all (the checker's test), flown as a TimedTrajectory (at rest at its end).
  TimedTrajectory blind;
  if (!params.planning_enabled) {
    const double length = (goal - start).norm();
    const int knots = std::max(
        2, static_cast<int>(std::ceil(length / (params.planner.s_max * params.planner.dt))) + 1);
    ControlPoints<double, 3> q(3, knots + 2);
    for (int i = 0; i < knots + 2; ++i) {
      const double s = std::clamp((i - 1.0) / (knots - 1.0), 0.0, 1.0);
      q.col(i) = start + s * (goal - start);
    }
    blind = TimedTrajectory{UniformBSpline<double, 3>(q, params.planner.dt), 0.0};
  }

  const Eigen::Vector3d to_goal0 = goal - start;
  SetpointStreamParams stream_params;
  stream_params.rate_hz = 1.0 / params.sim_step_s;
  stream_params.yaw = params.yaw;
  // The first setpoint is the reference for the end of the first step.
  SetpointStream stream(stream_params, params.sim_step_s, std::atan2(to_goal0.y(), to_goal0.x()));
  Setpoint setpoint;
  setpoint.position = start;
  setpoint.yaw = std::atan2(to_goal0.y(), to_goal0.x());

  const double scan_period = camera.period_s();
  const double replan_period = 1.0 / params.replan_rate_hz;
  double next_scan = 0.0, next_replan = 0.0;
  bool map_changed = false;
  std::vector<Eigen::Vector3d> hits;
  std::vector<int> labels;
  const bool predictive =
      !moving.empty() && params.moving_obstacle_mode == MovingObstacleMode::predictive;
  // Predictive mode: one track per true box (the label is the data association).
  std::vector<ConstantVelocityFilter<double>> tracks(
      predictive ? moving.size() : 0, ConstantVelocityFilter<double>(params.track_filter));
  std::vector<double> last_seen(tracks.size(), -std::numeric_limits<double>::infinity());
  std::vector<Eigen::Vector3d> centroid_sum(tracks.size());
  std::vector<int> centroid_count(tracks.size());
  std::vector<MovingObstacle<double>> predicted;
  out.samples.push_back(FlightSample{0.0, true_state});
  const int steps = static_cast<int>(std::ceil(params.time_limit_s / params.sim_step_s));
  for (int step = 0; step < steps; ++step) {
    const double t = step * params.sim_step_s;
    if (!(out.fault_trunk_time_s == out.fault_trunk_time_s) &&
        t + 1e-12 >= params.faults.trunk_at_s &&
        true_state.velocity.norm() >= params.faults.trunk_min_speed) {
      Eigen::Vector2d heading = true_state.velocity.head<2>();
      if (heading.norm() < 1e-9) heading = (goal - true_state.position).head<2>();
      heading.normalize();
      Trunk<double> fault;
      fault.radius = params.faults.trunk_radius;
      fault.center =
          true_state.position.head<2>() + (params.faults.trunk_ahead_m + fault.radius) * heading;
      fault.base = world_in.ground() ? world_in.ground_height(fault.center.x(), fault.center.y())
                                     : true_state.position.z() - 10.0;
      fault.top = 10.0;
      std::vector<Trunk<double>> trunks = world_in.trunks();
      trunks.push_back(fault);
      faulted.emplace(std::move(trunks), world_in.capsules(), world_in.ellipsoids(),
                      world_in.ground());
      world_ptr = &*faulted;
      out.fault_trunk_time_s = t;
      out.fault_trunk_speed_mps = true_state.velocity.norm();
    }
    if (params.planning_enabled && t + 1e-12 >= next_scan) {
      next_scan += scan_period;
      // The window rolls only after the drone has moved `map_recenter_distance`; hits that
      // fall in voxels not yet occupied mark the map as changed (in a static forest most hits
      // re-mark known trunk voxels).
      const Eigen::Vector3d origin = window_origin(true_state.position);
      if ((origin - map.params().origin).norm() > params.map_recenter_distance) {
        map.recenter(origin);
        if (occupancy) occupancy_map->recenter(origin);
        map_changed = true;
      }
      camera.scan(*world_ptr, moving, t, true_state.position, setpoint.yaw, hits,
                  moving.empty() ? nullptr : &labels);
      if (!moving.empty()) {
        const auto seen = std::count_if(labels.begin(), labels.end(), [](int l) { return l >= 0; });
        out.moving_hits += static_cast<int>(seen);
        if (seen > 0 && out.frames_seeing_moving++ == 0) out.first_moving_seen_s = t;
      }
      Eigen::Vector3i voxel;
      std::fill(centroid_sum.begin(), centroid_sum.end(), Eigen::Vector3d::Zero());
      std::fill(centroid_count.begin(), centroid_count.end(), 0);
      for (std::size_t k = 0; k < hits.size(); ++k) {
        const auto& h = hits[k];
        if (predictive && labels[k] >= 0) {
          centroid_sum[static_cast<std::size_t>(labels[k])] += h;
          ++centroid_count[static_cast<std::size_t>(labels[k])];
          continue;
        }
        if (occupancy) continue;  // the depth image below carries it
        if (map.voxel_of(h, voxel) && !map.occupied(voxel)) {
          map.set_occupied(voxel);
          map_changed = true;
        }
      }
      if (occupancy) {
        // Predictive mode keeps labelled hits out of the map: they are dropped from the image.
        if (predictive) {
          std::size_t kept = 0;
          for (std::size_t k = 0; k < hits.size(); ++k)
            if (labels[k] < 0) hits[kept++] = hits[k];
          hits.resize(kept);
        }
        const Eigen::Isometry3d pose = depth_camera_pose(true_state.position, setpoint.yaw);
        render_depth_image(hits, pose, intrinsics, params.camera.width, params.camera.height,
                           depth_image);
        depth_noise.apply(depth_image, params.camera.range);
        const InsertResult inserted = occupancy_map->insert_depth_image(
            depth_image.data(), params.camera.width, params.camera.height, intrinsics, pose);
        if (inserted.state_changes > 0) map_changed = true;
      }
      for (std::size_t k = 0; k < tracks.size(); ++k) {
        if (centroid_count[k] == 0) continue;
        tracks[k].update(centroid_sum[k] / centroid_count[k], t);
        last_seen[k] = t;
      }
    }
    if (params.planning_enabled && t + 1e-12 >= next_replan) {
      next_replan = t + replan_period;
      // The distance transform is recomputed at the cycle rate, when the map changed.
      if (map_changed) {
        if (occupancy) {
          occupancy_field->update();
        } else {
          map.update();
        }
        map_changed = false;
      }
      predicted.clear();
      for (std::size_t k = 0; k < tracks.size(); ++k) {
        if (tracks[k].initialized() && t - last_seen[k] <= params.track_timeout_s)
          predicted.push_back(tracks[k].obstacle(params.tracked_half_extents));
      }
      Odometry odometry;
      odometry.position = true_state.position;
      odometry.velocity = true_state.velocity;
      odometry.acceleration = true_state.acceleration;
      odometry.yaw = setpoint.yaw;
      CycleReport report;
      bool stop_held;
      auto cycle_on = [&](const auto& static_field) {
        using StaticField = std::decay_t<decltype(static_field)>;
        if (predicted.empty()) {
          report = manager.step(t, odometry, static_field);
          stop_held =
              detail::holds_verified_stop(manager, static_field, t, params.planner.drone_radius);
        } else {
          typename DynamicField<StaticField, double>::Params dp;
          dp.inflation = params.dynamic_field.inflation;
          dp.uncertainty_growth = params.dynamic_field.uncertainty_growth;
          const DynamicField<StaticField, double> field(static_field, predicted, dp);
          report = manager.step(t, odometry, field);
          stop_held = detail::holds_verified_stop(manager, field, t, params.planner.drone_radius);
          ++out.tracked_replans;
        }
      };
      if (occupancy) {
        cycle_on(*occupancy_field);
      } else {
        cycle_on(map);
      }
      if (!stop_held || !report.stop_verified) ++out.stop_guarantee_violations;
      if (params.cycle_observer) {
        const std::function<double(const Eigen::Vector3d&)> map_distance =
            [&](const Eigen::Vector3d& p) {
              return occupancy ? (*occupancy_field)(p, nullptr) : map(p, nullptr);
            };
        params.cycle_observer(t, report, manager, map_distance, true_state);
      }
      if (!report.committed_safe) ++out.committed_conflicts;
      out.cycle_overhead_ms.push_back(report.overhead_wall_s * 1e3);
      if (report.plan_attempted) {
        out.replan_times_ms.push_back(report.plan_wall_s * 1e3);
        ++out.plan_statuses[report.plan_status];
        out.last_plan_status = report.plan_status;
      }
      if (!moving.empty()) {
        ReplanRecord record;
        record.time_s = t;
        record.status = report.plan_status;
        record.tracks = static_cast<int>(predicted.size());
        if (!predicted.empty()) {
          record.track_position = predicted.front().position_at(t);
          record.track_velocity = predicted.front().velocity;
        }
        out.replan_log.push_back(record);
      }
    }
    const Setpoint previous = setpoint;
    if (params.planning_enabled) {
      setpoint = manager.has_trajectory() ? stream.next(manager) : previous;
    } else {
      setpoint = stream.next(blind);
    }
    if (!out.setpoints.empty()) {
      out.max_setpoint_position_step =
          std::max(out.max_setpoint_position_step, (setpoint.position - previous.position).norm());
      out.max_setpoint_velocity_step =
          std::max(out.max_setpoint_velocity_step, (setpoint.velocity - previous.velocity).norm());
      out.max_setpoint_yaw_step =
          std::max(out.max_setpoint_yaw_step, std::abs(wrap_angle(setpoint.yaw - previous.yaw)));
    }
    out.max_yaw_rate = std::max(out.max_yaw_rate, std::abs(setpoint.yaw_rate));
    out.setpoints.push_back(setpoint);
    true_state =
        tracker.step(State<double>{setpoint.position, setpoint.velocity, setpoint.acceleration},
                     params.sim_step_s);
    out.samples.push_back(FlightSample{t + params.sim_step_s, true_state});
    if ((*world_ptr)(true_state.position, nullptr) < params.metrics.drone_radius_m) {
      out.crashed = true;
      break;
    }
    const double now = t + params.sim_step_s;
    if (std::any_of(moving.begin(), moving.end(), [&](const MovingBox<double>& box) {
          return moving_box_distance(box, true_state.position, now) < params.metrics.drone_radius_m;
        })) {
      out.crashed = out.crashed_into_moving = true;
      break;
    }
    if ((true_state.position - goal).norm() <= params.metrics.goal_tolerance_m &&
        true_state.velocity.norm() < params.arrival_speed)
      break;
  }
  out.cycles = manager.counts();
  MetricsParams metrics_params = params.metrics;
  metrics_params.time_limit_s = params.time_limit_s;
  metrics_params.l_reduce_m = params.planner.speed_distance;
  out.metrics = compute_metrics(out.samples, *world_ptr, goal, out.replan_times_ms, metrics_params);
  if (!moving.empty() && out.metrics.status == Status::success) {
    out.min_moving_clearance_m =
        min_moving_box_clearance(out.samples, moving, &out.min_moving_clearance_time_s);
    if (!(out.min_moving_clearance_m >= metrics_params.drone_radius_m)) {
      out.metrics.collision_free = false;
      out.metrics.success = false;
    }
  }
  return out;
}

/// The flight among trunks and moving boxes (the World of the trunks and a ground plane).
inline FlightResult fly(const std::vector<Trunk<double>>& trunks,
                        std::optional<double> ground_height,
                        const std::vector<MovingBox<double>>& moving, const Eigen::Vector3d& start,
                        const Eigen::Vector3d& goal, const FlightParams& params) {
  return fly(World(trunks, ground_height), moving, start, goal, params);
}

/// The flight in a World without moving obstacles.
inline FlightResult fly(const World& world, const Eigen::Vector3d& start,
                        const Eigen::Vector3d& goal, const FlightParams& params) {
  return fly(world, {}, start, goal, params);
}

/// The flight among trunks only.
inline FlightResult fly(const std::vector<Trunk<double>>& trunks,
                        std::optional<double> ground_height, const Eigen::Vector3d& start,
                        const Eigen::Vector3d& goal, const FlightParams& params) {
  return fly(trunks, ground_height, {}, start, goal, params);
}

}  // namespace understory
