#pragma once
// The hierarchical speed-adaptive planner (paper section 3), one call per replanning cycle:
//   A* on the distance field -> key waypoints -> variable-step goal extension -> initial
//   B-spline fit from the current state -> L-BFGS on J = l1 Js + l2 Jc + l3 Jd + l4 Je + la Jea
//   -> post-check (clearance, limits) with bounded retries.
// A trajectory is returned as a success only after it passed the post-check.
//
// Time-aware fields (moving obstacles, docs/moving_obstacles.md): plan(field, start, goal,
// start_time) puts the spline's time 0 at start_time on the field's clock. A* judges nodes on
// arrival windows, key waypoints and the goal extension read lower bounds over the times the
// drone can be there, the back end reads knot i at start_time + (i - 1) dt, and the post-check
// certifies d(p(t), start_time + t) between samples with the field's lower bound over each
// sample's time interval. A static field takes exactly the code paths it took before.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <new>
#include <string>
#include <vector>

#include "understory/bspline/fitting.hpp"
#include "understory/bspline/uniform_bspline.hpp"
#include "understory/core/buffer.hpp"
#include "understory/core/deadline.hpp"
#include "understory/core/status.hpp"
#include "understory/core/types.hpp"
#include "understory/cost/curve_collision_cost.hpp"
#include "understory/cost/jerk_preconditioner.hpp"
#include "understory/cost/total_cost.hpp"
#include "understory/field/distance_field.hpp"
#include "understory/frontend/goal_extension.hpp"
#include "understory/frontend/initial_trajectory.hpp"
#include "understory/optim/lbfgs.hpp"
#include "understory/planner/check_trajectory.hpp"
#include "understory/planner/params.hpp"
#include "understory/search/astar.hpp"
#include "understory/search/key_waypoints.hpp"

namespace understory {

namespace detail {
/// A field seen from a frame whose origin is at `origin` (world m): queries p + origin.
/// Forwards the Hessian overload only when the field has one, so the cost's choice between
/// the exact and the finite-difference Hessian is the field's, as without the shift.
/// A time-aware field is forwarded as time-aware (with its Hessian overload only when it has
/// one, and its lower bound); the static overloads exist only when the field has them.
///
/// Every query first polls `deadline` (Deadline::poll: one clock read per kPollPeriod
/// queries). Once it has expired the field is not asked again: the query returns NaN (value,
/// gradient and Hessian), so one cost evaluation of thousands of control points stops within
/// kPollPeriod queries of the deadline instead of finishing. The optimiser then sees a
/// non-finite value and the expired deadline, and plan() discards the candidate.
template <typename Field>
struct LocalFrameField {
  const Field& field;
  Eigen::Vector3d origin;
  const Deadline* deadline = nullptr;  ///< null: never polled

  bool stopped() const { return deadline != nullptr && deadline->poll(); }
  static double stopped_value(Eigen::Vector3d* gradient, Eigen::Matrix3d* hessian = nullptr) {
    constexpr double nan = std::numeric_limits<double>::quiet_NaN();
    if (gradient != nullptr) gradient->setConstant(nan);
    if (hessian != nullptr) hessian->setConstant(nan);
    return nan;
  }

  template <typename F = Field, std::enable_if_t<is_distance_field_v<F, double>, int> = 0>
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
    if (stopped()) return stopped_value(gradient);
    return field_distance<double>(field, Eigen::Vector3d(p + origin), gradient);
  }
  template <typename F = Field, std::enable_if_t<has_hessian_v<F, double>, int> = 0>
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient,
                    Eigen::Matrix3d* hessian) const {
    if (stopped()) return stopped_value(gradient, hessian);
    return field_distance_hessian<double>(field, Eigen::Vector3d(p + origin), gradient, hessian);
  }
  template <typename F = Field, std::enable_if_t<is_time_aware_field_v<F, double>, int> = 0>
  double operator()(const Eigen::Vector3d& p, double t, Eigen::Vector3d* gradient) const {
    if (stopped()) return stopped_value(gradient);
    return field_distance_at<double>(field, Eigen::Vector3d(p + origin), t, gradient);
  }
  template <typename F = Field, std::enable_if_t<has_time_hessian_v<F, double>, int> = 0>
  double operator()(const Eigen::Vector3d& p, double t, Eigen::Vector3d* gradient,
                    Eigen::Matrix3d* hessian) const {
    if (stopped()) return stopped_value(gradient, hessian);
    return field_distance_hessian_at<double>(field, Eigen::Vector3d(p + origin), t, gradient,
                                             hessian);
  }
  template <typename F = Field, std::enable_if_t<is_time_aware_field_v<F, double>, int> = 0>
  double lower_bound(const Eigen::Vector3d& p, double t0, double t1) const {
    if (stopped()) return stopped_value(nullptr);
    return field_lower_bound<double>(field, Eigen::Vector3d(p + origin), t0, t1);
  }
};

/// The caller's field with every call counted into *count (one per operator() or lower_bound
/// call: a field without a Hessian overload is asked six more times by the finite-difference
/// Hessian, and each of those is counted). The overloads are forwarded exactly as the field
/// has them, so the cost's and the check's choices are the field's own.
template <typename Field>
struct CountingField {
  const Field& field;
  std::size_t* count;

  template <typename F = Field, std::enable_if_t<is_distance_field_v<F, double>, int> = 0>
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
    ++*count;
    return field_distance<double>(field, p, gradient);
  }
  template <typename F = Field, std::enable_if_t<has_hessian_v<F, double>, int> = 0>
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient,
                    Eigen::Matrix3d* hessian) const {
    ++*count;
    return field_distance_hessian<double>(field, p, gradient, hessian);
  }
  template <typename F = Field, std::enable_if_t<is_time_aware_field_v<F, double>, int> = 0>
  double operator()(const Eigen::Vector3d& p, double t, Eigen::Vector3d* gradient) const {
    ++*count;
    return field_distance_at<double>(field, p, t, gradient);
  }
  template <typename F = Field, std::enable_if_t<has_time_hessian_v<F, double>, int> = 0>
  double operator()(const Eigen::Vector3d& p, double t, Eigen::Vector3d* gradient,
                    Eigen::Matrix3d* hessian) const {
    ++*count;
    return field_distance_hessian_at<double>(field, p, t, gradient, hessian);
  }
  template <typename F = Field, std::enable_if_t<is_time_aware_field_v<F, double>, int> = 0>
  double lower_bound(const Eigen::Vector3d& p, double t0, double t1) const {
    ++*count;
    return field_lower_bound<double>(field, p, t0, t1);
  }
};

}  // namespace detail

/// Calls of the caller's distance field during one plan() call, by stage: the field is the
/// planner's only view of the world and, with a real map (a KD-tree, an FCL distance), its
/// most expensive part. Every call counts once (a distance with its gradient and Hessian is
/// one call; a lower_bound of a time-aware field is one call).
struct FieldQueries {
  std::size_t start = 0;          ///< d(start) of the input check
  std::size_t astar = 0;          ///< A* (free-node tests, goal selection)
  std::size_t key_waypoints = 0;  ///< line-of-sight pruning
  std::size_t extension = 0;      ///< goal extension and the q0..q2 test of the initial fit
  std::size_t optimisation = 0;   ///< cost evaluations of L-BFGS, all retries
  std::size_t post_check = 0;     ///< check_trajectory of every candidate
  std::size_t final_cost = 0;     ///< the cost breakdown of the returned trajectory
  std::size_t total() const {
    return start + astar + key_waypoints + extension + optimisation + post_check + final_cost;
  }
};

/// Wall-clock time of each stage of one plan() call (ms).
struct PlanTimings {
  double astar_ms = 0.0;
  double extension_ms = 0.0;  ///< key waypoints + goal extension + speed profile (all dt attempts)
  double fit_ms = 0.0;        ///< initial least-squares fits (all dt attempts)
  double optimization_ms = 0.0;
  double check_ms = 0.0;
  double total_ms = 0.0;
};

/// What PlannerParams::warm_start did for a plan.
enum class WarmStart {
  none,       ///< off, no previous plan, the start not on it, or its end off this plan's path
  seeded,     ///< the first optimisation started from the previous plan, and it was flown
  fell_back,  ///< that candidate failed its post-check: the plan went on from the initial fit
};

struct PlanResult {
  Status status = Status::invalid_parameters;
  std::string message;
  UniformBSpline<double, 3> trajectory;  ///< valid only when status == success
  PlanTimings timings;
  std::vector<Eigen::Vector3d> astar_path;
  std::vector<Eigen::Vector3d> key_waypoints;
  std::vector<Eigen::Vector3d> extended_points;
  Eigen::Vector3d local_goal = Eigen::Vector3d::Zero();  ///< goal of this plan (m)
  /// s, the field's time of trajectory time 0: trajectory.position(t) is where the drone is
  /// at field time start_time + t (docs/moving_obstacles.md). 0 for static fields by default.
  double start_time = 0.0;
  /// Time-aware fields: A* found no path with the conservative arrival windows and the plan
  /// used the optimistic ones (docs/moving_obstacles.md, section 5).
  bool optimistic_window = false;
  bool goal_moved = false;     ///< the local goal was in an obstacle and was moved
  bool stops_at_goal = false;  ///< the final goal is within the horizon: v = a = 0 at the end
  int solver_iterations = 0;   ///< L-BFGS iterations, summed over retries
  int solver_evaluations = 0;  ///< cost evaluations, summed over retries
  FieldQueries field_queries;  ///< calls of the caller's field, by stage
  LbfgsStatus solver_status = LbfgsStatus::max_iterations;
  /// At the returned trajectory. NaN terms when the time budget ran out while it was being
  /// evaluated (after the post-check had passed: the trajectory is still valid).
  CostBreakdown<double> cost{};
  int retries = 0;  ///< post-check retries used (optimisations - 1, both passes)
  /// precondition_back_end or precondition_retries: the preconditioned retries ended
  /// unsafe_after_retries with the curve possibly through an obstacle, and the
  /// unpreconditioned back end planned again from the initial fit (retries then counts both
  /// passes).
  bool unpreconditioned_fallback = false;
  WarmStart warm_start = WarmStart::none;  ///< PlannerParams::warm_start
  int dt_shrinks = 0;                      ///< erratum 3 knot-spacing reductions
  double min_clearance = 0.0;              ///< over the post-check samples (m)
  double max_speed = 0.0;                  ///< m/s
  double max_acceleration = 0.0;           ///< m/s^2
  /// clearance_bounded policy: max |v| / v_limit(d) over the post-check samples outside the
  /// braking allowance (check_trajectory.hpp); 0 under the paper policy.
  double max_speed_limit_ratio = 0.0;

  explicit operator bool() const { return status == Status::success; }
};

/// Thread safety: plan() reuses its A* and solver buffers, so a Planner plans for one thread
/// at a time; give each thread its own. A plan() call made while another thread is inside
/// plan() of the same Planner is detected and refused with Status::planner_busy (see plan()).
/// Distinct Planners may share one const field if the field's const queries are thread-safe
/// (the library's fields are; tests/tsan).
class Planner {
 public:
  explicit Planner(PlannerParams params = {})
      : params_(params), astar_(astar_params(params)), solver_(params.solver) {
    reserve_search();
  }

  const PlannerParams& params() const { return params_; }
  void set_params(const PlannerParams& params) {
    params_ = params;
    // The A* keeps its buffers (a caller that changes parameters often does not free and
    // re-allocate megabytes each time, which fragmented the heap: +7 MB peak in the soak).
    astar_.set_params(astar_params(params));
    solver_ = Lbfgs<double>(params.solver);
    reserve_search();
  }

  /// Upper bound on the A* lattice of one plan() call: the box spans |delta| + 2 margin in x
  /// and y and |delta_z| + box_below + box_above in z, with |delta| <= horizon. With
  /// c = |delta_z|, (a + 2m)(b + 2m) is at most (sqrt((h^2 - c^2) / 2) + 2m)^2 (AM-GM,
  /// a^2 + b^2 = h^2 - c^2); the product with c + band is maximised over c on a fine grid,
  /// plus one node per axis for the lattice's rounding. A goal moved off the straight line
  /// can exceed it; the buffers then grow as before.
  static std::size_t astar_box_bound(const PlannerParams& p) {
    const double h = p.horizon, m2 = 2.0 * p.box_margin, band = p.box_below + p.box_above;
    const double res = p.resolution;
    double best = 0.0;
    constexpr int kSteps = 1000;
    for (int k = 0; k <= kSteps; ++k) {
      const double c = h * k / kSteps;
      const double side = std::sqrt(std::max(0.0, (h * h - c * c) / 2.0)) + m2;
      const double nodes_xy = side / res + 2.0;
      const double nodes_z = (c + band) / res + 2.0;
      best = std::max(best, nodes_xy * nodes_xy * nodes_z);
    }
    return static_cast<std::size_t>(std::min(best, 1e12));
  }

  /// Most knots a trajectory may have: bounds the fit (a banded QR, O(knots)), the cost
  /// evaluations and the post-check. check_params refuses a_max and s_min below floors under
  /// which even the easiest plan over the horizon (from rest to rest) would need more. The
  /// floors are necessary, not sufficient: the speed profile ramps by 0.7 a_max dt per
  /// extension segment, so a low a_max with a fast start or a near stop can still need more
  /// knots (a_max 4x the floor, 1 m/s toward a stop 3.5 m away: 4,781), and that plan() ends
  /// with invalid_parameters and a message naming a_max and dt (at the default horizon and
  /// dt, 8x the floor needed at most 2,901 knots over starts of 0-2 m/s and goals 3.5-100 m).
  static constexpr std::size_t kMaxKnots = 10000;
  /// Most dt attempts of erratum 3: log(min_dt_fraction) / log(dt_shrink) <= this.
  static constexpr int kMaxDtAttempts = 200;
  /// Retries stop raising the collision weight once it is this many times weights.collision,
  /// and stop stretching time once dt is this many times its first value (then the plan
  /// ends with unsafe_after_retries / infeasible_limits): the arithmetic cannot overflow
  /// whatever max_retries is.
  static constexpr double kMaxCollisionWeightGrowth = 1e12;
  static constexpr double kMaxTimeStretch = 100.0;
  /// PlanResult::message of a failed allocation inside plan() (status invalid_parameters).
  static constexpr const char* kAllocationFailed =
      "a memory allocation failed inside plan(): lower horizon, box_margin or the z band, raise "
      "resolution or dt, or free memory";
  /// mu of the back end's preconditioner M = 2 w_s (D^T D)_free + mu I (cost per m^2,
  /// cost/jerk_preconditioner.hpp): of the order of J_c's curvature at an active point
  /// (2 w_c |grad d|^2 = 4 at the defaults), so that the bends J_s barely resists are not
  /// stretched without bound. 0.002 to 1 gave the same evaluations within 10% on the planner
  /// benchmarks; 1 kept every success count (docs/performance.md, "Query economy").
  static constexpr double kPreconditionerShift = 1.0;
  /// Model checks per optimisation (field_model_radius > 0); the last continuation reads the
  /// field alone, so the check cannot loop.
  static constexpr int kModelCheckRounds = 3;
  /// Largest |coordinate| (m) of a start or goal for a given lattice resolution: doubles
  /// there are spaced at most resolution * 1e-6 apart (|p| eps <= 1e-6 resolution), so a
  /// step of the extension or the lattice still moves a point. 4.5e8 m at 0.1 m.
  static double max_coordinate(double resolution) {
    return 1e-6 * resolution / std::numeric_limits<double>::epsilon();
  }

  /// Empty string when params are usable, else what is wrong with them: the parameter and
  /// its valid range.
  static std::string check_params(const PlannerParams& p) { return check_params(p, nullptr); }

 private:
  // box_nodes: astar_box_bound(p) when known (plan() reads the one cached when the params
  // were set: the bound's 1001-point loop cost 6 us a call, bench_params), else null.
  static std::string check_params(const PlannerParams& p, const std::size_t* box_nodes) {
    struct Named {
      const char* name;
      double value;
    };
    const Named values[] = {{"dt", p.dt},
                            {"resolution", p.resolution},
                            {"s_min", p.s_min},
                            {"s_max", p.s_max},
                            {"v_max", p.v_max},
                            {"a_max", p.a_max},
                            {"collision_distance", p.collision_distance},
                            {"speed_distance", p.speed_distance},
                            {"full_reduction_distance", p.full_reduction_distance},
                            {"alpha", p.alpha},
                            {"v_thr", p.v_thr},
                            {"drone_radius", p.drone_radius},
                            {"horizon", p.horizon},
                            {"box_margin", p.box_margin},
                            {"box_below", p.box_below},
                            {"box_above", p.box_above},
                            {"min_dt_fraction", p.min_dt_fraction},
                            {"dt_shrink", p.dt_shrink},
                            {"collision_weight_raise", p.collision_weight_raise},
                            {"time_stretch", p.time_stretch},
                            {"limit_tolerance", p.limit_tolerance},
                            {"check_step", p.check_step},
                            {"field_lipschitz", p.field_lipschitz},
                            {"field_model_radius", p.field_model_radius},
                            {"arrival_slack", p.arrival_slack},
                            {"time_budget", p.time_budget},
                            {"weights.smoothness", p.weights.smoothness},
                            {"weights.collision", p.weights.collision},
                            {"weights.feasibility", p.weights.feasibility},
                            {"weights.speed", p.weights.speed},
                            {"weights.acceleration", p.weights.acceleration}};
    for (const Named& v : values)
      if (!std::isfinite(v.value)) return std::string("a parameter is NaN or inf: ") + v.name;
    if (!(p.dt >= 1e-3 && p.dt <= 10)) return "dt must be in [0.001, 10] s";
    if (!(p.resolution > 0)) return "resolution must be > 0 m";
    if (!(p.s_min > 0) || !(p.s_min <= p.s_max)) return "need 0 < s_min <= s_max";
    if (!(p.v_max > 0)) return "v_max must be > 0";
    if (!(p.a_max > 0)) return "a_max must be > 0";
    if (!(p.drone_radius >= 0) || !(p.collision_distance >= p.drone_radius))
      return "need 0 <= drone_radius <= collision_distance";
    if (!(p.speed_distance > 0)) return "speed_distance (l_reduce) must be > 0";
    if (!(p.full_reduction_distance >= 0 && p.full_reduction_distance < p.speed_distance))
      return "need 0 <= full_reduction_distance < speed_distance";
    if (!(p.horizon > 0) || !(p.box_margin >= 0)) return "horizon must be > 0, box_margin >= 0";
    if (!(p.box_below >= 0) || !(p.box_above >= 0) || !(p.box_below + p.box_above >= p.resolution))
      return "need box_below, box_above >= 0 m with box_below + box_above >= resolution (the "
             "A* height band would be a plane)";
    if (!(p.min_dt_fraction >= 1e-3 && p.min_dt_fraction <= 1))
      return "min_dt_fraction must be in [0.001, 1]";
    if (!(p.dt_shrink >= 0.01 && p.dt_shrink <= 0.99)) return "dt_shrink must be in [0.01, 0.99]";
    if (std::log(p.min_dt_fraction) / std::log(p.dt_shrink) > kMaxDtAttempts)
      return "dt_shrink " + fmt(p.dt_shrink) + " and min_dt_fraction " + fmt(p.min_dt_fraction) +
             " give more than " + std::to_string(kMaxDtAttempts) +
             " dt attempts: need log(min_dt_fraction) / log(dt_shrink) <= " +
             std::to_string(kMaxDtAttempts);
    if (!(p.max_retries >= 0 && p.max_retries <= 1000)) return "max_retries must be in [0, 1000]";
    if (!(p.warm_start_cold_plans >= 0 && p.warm_start_cold_plans <= 1000000))
      return "warm_start_cold_plans must be in [0, 1000000]";
    if (!(p.collision_weight_raise >= 1 && p.collision_weight_raise <= 1000))
      return "collision_weight_raise must be in [1, 1000]";
    if (!(p.time_stretch > 1 && p.time_stretch <= 10)) return "time_stretch must be in (1, 10]";
    if (!(p.limit_tolerance >= 0)) return "limit_tolerance must be >= 0";
    if (!(p.check_step >= 1e-6 && p.check_step <= 1)) return "check_step must be in [1e-6, 1] s";
    if (!(p.arrival_slack >= 0)) return "arrival_slack must be >= 0 s";
    if (!(p.field_lipschitz >= 0)) return "field_lipschitz must be >= 0 (0 turns the bound off)";
    if (!(p.field_model_radius >= 0 && p.field_model_radius <= 0.1))
      return "field_model_radius must be in [0, 0.1] m (0 turns the field model off)";
    if (!(p.time_budget > 0 && p.time_budget <= 3600)) return "time_budget must be in (0, 3600] s";
    if (p.astar_max_nodes == 0) return "astar_max_nodes must be > 0";
    if (const char* why = p.solver.invalid_reason()) return why;
    if (std::string why = check_speed_limit_params(p); !why.empty()) return why;
    if (p.weights.smoothness < 0 || p.weights.collision < 0 || p.weights.feasibility < 0 ||
        p.weights.speed < 0 || p.weights.acceleration < 0)
      return "cost weights must be >= 0";
    // Work and memory bounds that couple parameters.
    const double nodes = double(box_nodes != nullptr ? *box_nodes : astar_box_bound(p));
    if (!(nodes <= double(AStarParams<double>{}.max_box_nodes)))
      return "the A* box can reach " + fmt(nodes) + " lattice nodes, above " +
             std::to_string(AStarParams<double>{}.max_box_nodes) +
             ": raise resolution or lower horizon, box_margin or the z band";
    const double min_dt = p.dt * p.min_dt_fraction;
    // From rest to rest over the horizon at the speed profile's ramp 0.7 a_max takes
    // 2 sqrt(horizon / (0.7 a_max min_dt^2)) knots; keep that within kMaxKnots / 4. A
    // necessary floor only (kMaxKnots): plan() still names a profile that exceeds kMaxKnots.
    const double a_floor =
        64.0 * p.horizon / (0.7 * min_dt * min_dt * double(kMaxKnots * kMaxKnots));
    if (!(p.a_max >= a_floor))
      return "a_max must be >= " + fmt_g(a_floor) + " m/s^2 for horizon " + fmt(p.horizon) +
             " m and dt * min_dt_fraction " + fmt_g(min_dt) + " s (else the fit exceeds " +
             std::to_string(kMaxKnots / 4) + " knots)";
    // The extension's slowest step is s_min min_dt: 3 horizons of path within kMaxKnots / 4.
    const double s_floor = 3.0 * p.horizon / (min_dt * double(kMaxKnots / 4));
    if (!(p.s_min >= s_floor))
      return "s_min must be >= " + fmt_g(s_floor) + " m/s for horizon " + fmt(p.horizon) +
             " m and dt * min_dt_fraction " + fmt_g(min_dt) + " s (else the extension exceeds " +
             std::to_string(kMaxKnots / 4) + " points)";
    return {};
  }

 public:
  /// The clearance_bounded policy's part of check_params (the paper policy ignores it).
  static std::string check_speed_limit_params(const PlannerParams& p) {
    if (p.speed_policy == SpeedPolicy::paper) return {};
    if (p.speed_policy != SpeedPolicy::clearance_bounded)
      return "speed_policy is not a SpeedPolicy";
    const SpeedLimitParams& l = p.speed_limit;
    const double values[] = {
        l.v_near,       l.d_near,          l.exposure_s,         l.focal_px,
        l.blur_px,      l.reaction_s,      l.brake_acceleration, l.smoothing,
        l.speed_margin, l.distance_margin, l.field_error,        p.weights.speed_limit};
    for (double v : values)
      if (!std::isfinite(v)) return "a parameter is NaN or inf (speed_limit)";
    if (!(p.weights.speed_limit >= 0)) return "weights.speed_limit must be >= 0";
    return speed_limit_problem(l, p.s_max, p.speed_distance);
  }

  /// The status of unusable parameters: non_finite_input when one is NaN or inf (as for
  /// every other input), else invalid_parameters. Only meaningful when check_params fails.
  static Status parameter_status(const PlannerParams& p) {
    return check_params(p).rfind("a parameter is NaN", 0) == 0 ? Status::non_finite_input
                                                               : Status::invalid_parameters;
  }

  /// Plans from `start` towards `goal` (m, world frame). A goal beyond `horizon` is replaced
  /// by the local goal at the horizon along start->goal; a local goal inside an obstacle is
  /// moved to the nearest free lattice node by the A*. start_time (s, the field's clock) is
  /// the time of `start`; a static field ignores it (PlanResult::start_time is then 0 when
  /// start_time is NaN or inf; non_finite_input if NaN/inf with a time-aware field).
  ///
  /// Returns within params().time_budget plus a small overshoot (docs/robustness.md) with
  /// deadline_exceeded, or cancelled when the flag of set_cancel_flag() is set, and no
  /// trajectory; a success has passed the full post-check.
  ///
  /// Threads: a Planner holds the reusable buffers of one plan at a time. A call made while
  /// another thread is inside plan() of the same Planner is refused with planner_busy (it
  /// touches nothing); use one Planner per thread. Fields are only read (const), so one field
  /// may serve several Planners on several threads at once, as long as nobody modifies it
  /// meanwhile (tests/tsan).
  ///
  /// Memory: a failed allocation inside plan() (std::bad_alloc) is invalid_parameters with a
  /// message saying so and what to lower (kAllocationFailed, or the stage's own: A*, fit);
  /// plan() never throws it. The Planner's reused buffers are then empty, never half-resized,
  /// so the next plan() works and returns what a fresh Planner would (tests/robustness/faults).
  template <typename Field>
  PlanResult plan(const Field& field, const State<double>& start, const Eigen::Vector3d& goal,
                  double start_time = 0.0) {
    UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, double);
    const auto t_begin = Clock::now();
    if (busy_.flag.exchange(true, std::memory_order_acquire)) {
      PlanResult r;
      r.status = Status::planner_busy;
      r.message = "another thread is inside plan() of this Planner: use one Planner per thread";
      return r;
    }
    struct Release {
      std::atomic<bool>& flag;
      ~Release() { flag.store(false, std::memory_order_release); }
    } release{busy_.flag};
    try {
      return plan_owned(field, start, goal, start_time, t_begin);
    } catch (const std::bad_alloc&) {
      PlanResult r;
      r.status = Status::invalid_parameters;
      r.timings.total_ms = ms_since(t_begin);
      try {
        r.message = kAllocationFailed;
      } catch (const std::bad_alloc&) {  // the status alone then says it
      }
      return r;
    }
  }

 private:
  // plan() once this thread owns the Planner's buffers.
  template <typename Field>
  PlanResult plan_owned(const Field& field, const State<double>& start, const Eigen::Vector3d& goal,
                        double start_time, std::chrono::steady_clock::time_point t_begin) {
    PlanResult r;
    // Only the thread that owns the buffers may touch them: this comes after the busy check
    // (a refused call writes nothing, tests/tsan).
    memory_valid_ = false;
    curve_.clear();
    if constexpr (!is_time_aware_field_v<Field, double>) {
      if (!std::isfinite(start_time)) start_time = 0.0;  // ignored by a static field
    }
    r.start_time = start_time;
    auto finish = [&](Status status, std::string message) -> PlanResult& {
      r.status = status;
      r.message = std::move(message);
      r.timings.total_ms = ms_since(t_begin);
      if (status != Status::success) r.trajectory = UniformBSpline<double, 3>();
      return r;
    };

    if (std::string why = check_params(params_, box_bound_ > 0 ? &box_bound_ : nullptr);
        !why.empty())
      return finish(parameter_status(params_), "invalid parameters: " + why);
    const Deadline deadline(t_begin + std::chrono::duration_cast<Clock::duration>(
                                          std::chrono::duration<double>(params_.time_budget)),
                            cancel_flag_);
    auto stopped = [&](const char* stage) -> PlanResult& {
      return finish(deadline_status(deadline),
                    std::string(deadline.state() == DeadlineState::cancelled
                                    ? "cancelled by the caller's flag in "
                                    : "the time budget of ") +
                        (deadline.state() == DeadlineState::cancelled
                             ? std::string(stage)
                             : fmt(params_.time_budget) + " s ran out in " + stage));
    };
    if (!start.position.allFinite() || !start.velocity.allFinite() ||
        !start.acceleration.allFinite() || !goal.allFinite())
      return finish(Status::non_finite_input, "the start state or the goal contains NaN or inf");
    if constexpr (is_time_aware_field_v<Field, double>) {
      if (!std::isfinite(start_time))
        return finish(Status::non_finite_input, "start_time is NaN or inf");
    }
    {
      const double extent =
          std::max(start.position.cwiseAbs().maxCoeff(), goal.cwiseAbs().maxCoeff());
      const double limit = max_coordinate(params_.resolution);
      if (!(extent <= limit))
        return finish(Status::invalid_parameters,
                      "a start or goal coordinate is " + fmt_g(extent) +
                          " m from the origin: doubles there are " +
                          fmt_g(extent * std::numeric_limits<double>::epsilon()) +
                          " m apart, too coarse for resolution " + fmt(params_.resolution) +
                          " m (need |coordinates| <= " + fmt_g(limit) +
                          " m): plan in a local frame");
    }
    if (deadline.expired()) return stopped("setup");

    // Every field call below goes through `counted`, whose target moves from stage to stage.
    FieldQueries& queries = r.field_queries;
    detail::CountingField<Field> counted{field, &queries.start};
    const double d_start = field_distance_at<double>(counted, start.position, start_time);
    if (!std::isfinite(d_start))
      return finish(Status::field_non_finite, "the distance field is not finite at the start");
    if (d_start < params_.drone_radius)
      return finish(Status::start_in_collision, "the start is " + fmt(d_start) +
                                                    " m from an obstacle, below the drone radius " +
                                                    fmt(params_.drone_radius) + " m");

    // Local goal: at most `horizon` away along start->goal.
    const Eigen::Vector3d delta = goal - start.position;
    const double distance = delta.norm();
    r.stops_at_goal = distance <= params_.horizon;
    r.local_goal = r.stops_at_goal
                       ? goal
                       : Eigen::Vector3d(start.position + delta * (params_.horizon / distance));

    // ---- A* ----
    auto t_stage = Clock::now();
    counted.count = &queries.astar;
    Eigen::Vector3d box_min = start.position.cwiseMin(r.local_goal).array() - params_.box_margin;
    Eigen::Vector3d box_max = start.position.cwiseMax(r.local_goal).array() + params_.box_margin;
    box_min.z() = std::min(start.position.z(), r.local_goal.z()) - params_.box_below;
    box_max.z() = std::max(start.position.z(), r.local_goal.z()) + params_.box_above;
    const AStarResult<double>& search = astar_.search(counted, start.position, r.local_goal,
                                                      box_min, box_max, start_time, deadline);
    ArrivalWindowParams<double> window = astar_.params().window;
    if constexpr (is_time_aware_field_v<Field, double>) {
      if (search.status == Status::no_path) {
        // The conservative windows can wall the drone in (a long window sweeps the box across
        // the whole corridor): search again with the optimistic one, the drone at v_max all
        // the way (v_slow = v_fast, no slack). The back end and the post-check still use the
        // exact times (docs/moving_obstacles.md, section 5).
        const AStarParams<double> conservative = astar_.params();
        AStarParams<double> optimistic = conservative;
        optimistic.window.v_slow = optimistic.window.v_fast;
        optimistic.window.slack = 0.0;
        window = optimistic.window;
        astar_.set_params(optimistic);
        astar_.search(counted, start.position, r.local_goal, box_min, box_max, start_time,
                      deadline);
        astar_.set_params(conservative);
        r.optimistic_window = true;
      }
    }
    r.timings.astar_ms = ms_since(t_stage);
    if (search.status == Status::deadline_exceeded || search.status == Status::cancelled)
      return stopped("the A* search");
    if (search.status != Status::success)
      return finish(search.status, std::string("A* failed: ") + to_string(search.status) + " (" +
                                       std::to_string(search.expanded_nodes) + " nodes expanded)" +
                                       (*search.message ? std::string(": ") + search.message : ""));
    r.astar_path = search.path;
    r.goal_moved = search.goal_moved;
    if (search.goal_moved) {
      r.local_goal = search.reached_goal;
      r.stops_at_goal = r.stops_at_goal && (r.local_goal - goal).norm() < 1e-9;
    }

    // ---- front end: key waypoints, extension, initial fit ----
    t_stage = Clock::now();
    counted.count = &queries.key_waypoints;
    Status pruned;
    if constexpr (is_time_aware_field_v<Field, double>) {
      pruned =
          key_waypoints(counted, r.astar_path, params_.collision_distance, params_.resolution * 0.5,
                        r.key_waypoints, window, start_time, 1.0, deadline);
    } else {
      pruned =
          key_waypoints(counted, r.astar_path, params_.collision_distance, params_.resolution * 0.5,
                        r.key_waypoints, params_.field_lipschitz, deadline);
    }
    if (pruned == Status::deadline_exceeded || pruned == Status::cancelled)
      return stopped("the key waypoints");
    if (pruned != Status::success)
      return finish(pruned, std::string("key waypoints failed: ") + to_string(pruned));
    InitialTrajectoryParams init;
    init.extension.dt = params_.dt;
    init.extension.s_min = params_.s_min;
    init.extension.s_max = params_.s_max;
    init.extension.l_reduce = params_.speed_distance;
    init.extension.d_full = params_.full_reduction_distance;
    init.extension.alpha = params_.alpha;
    init.extension.fixed_step = fixed_step_extension_;
    init.extension.start_time = start_time;
    if (params_.speed_policy == SpeedPolicy::clearance_bounded)
      init.extension.speed_limit = params_.planning_speed_limit();
    init.min_dt = params_.dt * params_.min_dt_fraction;
    init.dt_shrink = params_.dt_shrink;
    init.a_max = params_.a_max;
    init.extension.max_points = kMaxKnots - 2;
    const EndCondition end = r.stops_at_goal ? EndCondition::stop : EndCondition::free;
    counted.count = &queries.extension;
    InitialTrajectory initial =
        make_initial_trajectory(counted, r.key_waypoints, start, init, end, deadline);
    r.timings.fit_ms = initial.fit_ms;
    r.timings.extension_ms = ms_since(t_stage) - initial.fit_ms;
    r.extended_points = std::move(initial.points);
    r.dt_shrinks = initial.dt_shrinks;
    if (initial.status == Status::deadline_exceeded || initial.status == Status::cancelled)
      return stopped("the goal extension and initial fits");
    if (initial.status != Status::success) return finish(initial.status, initial.message);

    // ---- back end with post-check and retries ----
    CostParams<double> cost_params = cost_params_from(params_);
    cost_params.start_time = start_time;
    (void)window;
    UniformBSpline<double, 3> candidate = std::move(initial.spline);
    Status last_failure = Status::optimization_failed;
    std::string last_message;
    const double max_collision_weight = cost_params.weights.collision * kMaxCollisionWeightGrowth;
    const double max_dt = candidate.dt() * kMaxTimeStretch;
    // Two passes with the preconditioned back end: when its retries end unsafe_after_retries
    // with the curve possibly through an obstacle (certified clearance < 0), the
    // unpreconditioned back end plans again from the initial fit with the first weights
    // (PlanResult::unpreconditioned_fallback). The long steps of the first pass can leave the
    // curve in a trunk that no raised weight pulls it out of, where the unpreconditioned back
    // end, stopping nearer the initial fit, flies round it (docs/planner.md, "Preconditioned
    // back end"). A graze (0 <= certified clearance < radius) is not retried: on the planner
    // benchmark's problems the second pass never saved one.
    // precondition_retries: only the optimisations after the first, in the first pass.
    const bool any_preconditioned = params_.precondition_back_end || params_.precondition_retries;
    auto preconditioned = [&](int pass, int attempt) {
      return pass == 0 &&
             (params_.precondition_back_end || (params_.precondition_retries && attempt > 0));
    };
    const int passes = any_preconditioned ? 2 : 1;
    if (passes == 2) {
      resize_buffer(fallback_points_, 3, candidate.num_control_points());
      if (fallback_points_.cols() != candidate.num_control_points())
        return finish(Status::invalid_parameters, kAllocationFailed);
      fallback_points_ = candidate.control_points();
    }
    const double initial_dt = candidate.dt();
    auto record_check = [&](const TrajectoryCheck& check) {
      r.min_clearance = check.min_clearance;
      r.max_speed = check.max_speed;
      r.max_acceleration = check.max_acceleration;
      r.max_speed_limit_ratio = check.max_speed_limit_ratio;
    };
    auto accept_candidate = [&](UniformBSpline<double, 3>& accepted) -> PlanResult& {
      r.trajectory = std::move(accepted);
      // The breakdown is a report, not part of the verdict: under the same deadline (polled
      // per query), so a long trajectory cannot overrun the budget here; if it expires, the
      // breakdown reads NaN and the checked trajectory is still returned.
      // It reads the field exactly (no model) in the last optimisation's frame, with its
      // distance memory: a term the Lipschitz bound proves zero is not queried again.
      counted.count = &queries.final_cost;
      const Eigen::Index n = r.trajectory.num_control_points();
      bool in_memory_frame = memory_valid_;
      if (in_memory_frame) {
        resize_buffer(work_points_, 3, n);
        in_memory_frame = work_points_.cols() == n;
      }
      const Eigen::Vector3d frame = in_memory_frame ? memory_origin_ : Eigen::Vector3d::Zero();
      const detail::LocalFrameField<decltype(counted)> polled{counted, frame, &deadline};
      memory_.model_radius = 0.0;
      if (in_memory_frame) work_points_ = r.trajectory.control_points().colwise() - frame;
      TotalCost<double>(cost_params)
          .evaluate(polled, in_memory_frame ? work_points_ : r.trajectory.control_points(),
                    r.trajectory.dt(), work_gradient_, &r.cost,
                    in_memory_frame ? &memory_ : nullptr);
      if (params_.warm_start) {
        warm_previous_ = r.trajectory;
        warm_start_time_ = start_time;
        warm_valid_ = warm_previous_.valid();
      }
      return finish(Status::success, "ok");
    };

    // ---- warm start: the previous plan's remainder as the first optimisation's start ----
    // After a plan that could not continue the previous one, the next warm_start_cold_plans
    // plans start cold: the loop settles on the fresh plans before it continues them, instead
    // of switching between the two (docs/planner.md, "Warm start").
    const bool resting = params_.warm_start && cold_plans_left_ > 0;
    if (resting) --cold_plans_left_;
    if (params_.warm_start && !resting &&
        warm_start_targets(start, start_time, candidate.dt(), end, r.extended_points)) {
      FitResult<double> warm_fit = fit_bspline(warm_targets_, start, candidate.dt(), end);
      if (warm_fit.status == Status::success) {
        UniformBSpline<double, 3> warm = std::move(warm_fit.spline);
        precondition_pass_ = preconditioned(0, 0);
        t_stage = Clock::now();
        counted.count = &queries.optimisation;
        const bool optimised = optimise(counted, cost_params, warm, r, deadline);
        r.timings.optimization_ms += ms_since(t_stage);
        if (deadline.expired()) return stopped("the optimisation");
        if (optimised) {
          t_stage = Clock::now();
          counted.count = &queries.post_check;
          const TrajectoryCheck check = post_check(counted, warm, start, start_time, deadline);
          r.timings.check_ms += ms_since(t_stage);
          if (check.deadline_expired) return stopped("the post-check");
          record_check(check);
          // Any other outcome, a field or sampling failure included, is the cold path's to
          // meet and name.
          if (check.collision_free && check.within_limits && check.within_speed_limit &&
              !check.non_finite && !check.sample_limit_exceeded && !check.invalid_input) {
            r.warm_start = WarmStart::seeded;
            return accept_candidate(warm);
          }
        }
        r.warm_start = WarmStart::fell_back;
        // The cold path below then plans exactly as without the warm start: its memory of
        // distances starts afresh, as in a plan() without one.
        memory_valid_ = false;
      }
    }
    if (params_.warm_start && !resting && warm_valid_ && r.warm_start != WarmStart::seeded)
      cold_plans_left_ = params_.warm_start_cold_plans;
    int optimisations = 0;  // over both passes
    // m, of the last failed post-check: < 0 where the curve may pass through an obstacle
    double last_certified_clearance = std::numeric_limits<double>::infinity();
    for (int pass = 0; pass < passes; ++pass) {
      if (pass == 1) {
        if (last_failure != Status::unsafe_after_retries || !(last_certified_clearance < 0.0))
          break;
        r.unpreconditioned_fallback = true;
        candidate = UniformBSpline<double, 3>(fallback_points_, initial_dt);
        cost_params = cost_params_from(params_);
        cost_params.start_time = start_time;
        curve_.clear();
      }
      for (int attempt = 0; attempt <= params_.max_retries; ++attempt) {
        r.retries = optimisations++;
        precondition_pass_ = preconditioned(pass, attempt);
        t_stage = Clock::now();
        counted.count = &queries.optimisation;
        const bool optimised = optimise(counted, cost_params, candidate, r, deadline);
        r.timings.optimization_ms += ms_since(t_stage);
        if (deadline.expired()) return stopped("the optimisation");
        // The planner's own check_params refuses invalid solver parameters, so the solver's
        // invalid_parameters here is a failed allocation of its buffers (Lbfgs catches it).
        if (!optimised && r.solver_status == LbfgsStatus::invalid_parameters)
          return finish(Status::invalid_parameters, kAllocationFailed);
        if (!optimised)
          return finish(Status::optimization_failed,
                        std::string("L-BFGS gave no usable result: ") + to_string(r.solver_status));
        t_stage = Clock::now();
        counted.count = &queries.post_check;
        const TrajectoryCheck check = post_check(counted, candidate, start, start_time, deadline);
        r.timings.check_ms += ms_since(t_stage);
        if (check.deadline_expired) return stopped("the post-check");
        record_check(check);
        if (check.non_finite)
          return finish(Status::field_non_finite,
                        "the distance field returned NaN or inf along the trajectory");
        if (check.sample_limit_exceeded || check.invalid_input)
          return finish(Status::invalid_parameters,
                        "the post-check cannot sample the trajectory: raise check_step (" +
                            fmt(params_.check_step) + " s) so that duration / check_step <= 1e7");
        if (check.collision_free && check.within_limits && check.within_speed_limit)
          return accept_candidate(candidate);
        if (!check.collision_free) {
          // A sampled point inside the drone radius is a collision and is named so; when only
          // the certification margin fails and the limits fail too, the limits are named (at
          // absurd speeds the margin, (h/2)|v|, is what fails).
          last_failure = (check.within_limits || check.min_clearance < params_.drone_radius)
                             ? Status::unsafe_after_retries
                             : Status::infeasible_limits;
          last_message = "clearance " + fmt(check.min_clearance) +
                         " m (certified between samples: below the drone radius " +
                         fmt(params_.drone_radius) + " m), max |v| " + fmt(check.max_speed) +
                         " m/s, max |a| " + fmt(check.max_acceleration) + " m/s^2 after " +
                         std::to_string(optimisations) + " optimisation(s)";
          // Where the check cannot certify the curve outside the obstacle (certified clearance
          // < 0: it may pass through it), the preconditioned back end's retries also read J_c at
          // that point of the curve (cost/curve_collision_cost.hpp): its long steps can carry the
          // spline through a trunk between control points that J_c, read at the control points,
          // sees as clear or nearly so, and the raised weight below then acts on nothing. A graze
          // (0 <= clearance < radius) is left to the raised weight, and so is the
          // unpreconditioned back end, where the samples traded exact successes for limit
          // failures (docs/performance.md, issue 16, session 8).
          last_certified_clearance = check.certified_clearance;
          if (precondition_pass_ && check.certified_clearance < 0.0)
            curve_.add(check.worst_time, candidate.dt(), candidate.num_control_points());
          if (cost_params.weights.collision >= max_collision_weight) {
            last_message += "; the collision weight reached its ceiling (" +
                            fmt_g(kMaxCollisionWeightGrowth) + " x weights.collision)";
            break;
          }
          cost_params.weights.collision = std::min(
              cost_params.weights.collision * params_.collision_weight_raise, max_collision_weight);
        } else {
          last_failure =
              check.within_limits ? Status::speed_limit_exceeded : Status::infeasible_limits;
          last_message = check.within_limits
                             ? "max |v| / v_limit(d) " + fmt(check.max_speed_limit_ratio) +
                                   " exceeds 1 + limit_tolerance after " +
                                   std::to_string(optimisations) + " optimisation(s)"
                             : "max |v| " + fmt(check.max_speed) + " m/s, max |a| " +
                                   fmt(check.max_acceleration) + " m/s^2 exceed the limits after " +
                                   std::to_string(optimisations) + " optimisation(s)";
          // Time re-allocation: keep the geometry, slow it down. The knot points of the
          // candidate become the fit targets at the stretched dt; the start state stays exact.
          const double stretched = candidate.dt() * params_.time_stretch;
          if (!(stretched <= max_dt)) {
            last_message +=
                "; dt reached its ceiling (" + fmt_g(kMaxTimeStretch) + " x the initial dt)";
            break;
          }
          std::vector<Eigen::Vector3d>& targets = stretch_targets_;
          targets.clear();
          for (Eigen::Index i = 1; i <= candidate.num_control_points() - 2; ++i)
            targets.push_back(candidate.knot_position(i));
          FitResult<double> refit = fit_bspline(targets, start, stretched, end);
          if (refit.status != Status::success)
            return finish(refit.status, "time re-allocation refit failed");
          candidate = std::move(refit.spline);
        }
      }
    }
    return finish(last_failure, last_message);
  }

 public:
  /// Ablation switch for the "fixed-step extension" variant (issue 7): S_max * dt steps.
  void set_fixed_step_extension(bool fixed) { fixed_step_extension_ = fixed; }

  /// Cancel hook: while *flag is true (set from any thread), a running or later plan() stops
  /// at its next deadline poll with Status::cancelled. Null (the default) removes the hook.
  /// The flag must outlive the plans that use it; the caller resets it.
  void set_cancel_flag(const std::atomic<bool>* flag) { cancel_flag_ = flag; }

 private:
  using Clock = std::chrono::steady_clock;
  static double ms_since(Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
  }
  static std::string fmt(double v) {
    char buffer[32];
    std::snprintf(buffer, sizeof(buffer), "%.3f", v);
    return buffer;
  }
  static std::string fmt_g(double v) {
    char buffer[32];
    std::snprintf(buffer, sizeof(buffer), "%.3g", v);
    return buffer;
  }

  // The A* buffers sized once for the params (a long-running planner's memory stays flat;
  // docs/robustness.md, soak). Skipped for unusable params: plan() reports those. A failed
  // reservation is not an error here (the constructor never throws): the search allocates
  // what it needs and plan() reports a failure there.
  void reserve_search() {
    box_bound_ = 0;
    if (check_params(params_).empty()) {
      box_bound_ = astar_box_bound(params_);
      astar_.reserve(box_bound_);
      // One curve sample per collision retry (max_retries <= 1000 by check_params).
      try {
        curve_.reserve(static_cast<std::size_t>(params_.max_retries) + 1);
      } catch (const std::bad_alloc&) {  // plan() grows it (or reports the failure)
      }
    }
  }

  static AStarParams<double> astar_params(const PlannerParams& p) {
    AStarParams<double> a;
    a.resolution = p.resolution;
    a.clearance = p.collision_distance;
    a.min_clearance = p.drone_radius;
    a.max_nodes = p.astar_max_nodes;
    a.lipschitz = p.field_lipschitz;
    // The key waypoints' sample step: the segment passes the test they would apply to it.
    a.line_of_sight_step = p.astar_line_of_sight ? 0.5 * p.resolution : 0.0;
    a.window.v_fast = p.v_max;
    a.window.v_slow = std::min(0.5 * (p.s_min + p.s_max), p.v_max);
    a.window.slack = p.arrival_slack;
    return a;
  }

  static CostParams<double> cost_params_from(const PlannerParams& p) {
    CostParams<double> c;
    c.weights = p.weights;
    c.collision_distance = p.collision_distance;
    c.speed_distance = p.speed_distance;
    c.v_max = p.v_max;
    c.a_max = p.a_max;
    c.v_thr = p.v_thr;
    c.alpha = p.alpha;
    c.fixed_start = 3;
    // Both ends are held: the start by the state, the end by the initial fit (at rest at a
    // final goal, at the extension's end velocity at a local goal). With a free end, J_s
    // alone would shrink a trajectory from rest to a point (zero jerk), as Fast-Planner and
    // EGO-Planner also avoid by fixing the end.
    c.fixed_end = 3;
    if (p.speed_policy == SpeedPolicy::clearance_bounded) {
      c.speed_limit = p.planning_speed_limit();
    } else {
      c.weights.speed_limit = 0.0;  // the paper's objective, exactly
    }
    return c;
  }

  // Minimises the total cost over the free control points of `spline` in place.
  template <typename Field>
  bool optimise(const Field& field, const CostParams<double>& cost_params,
                UniformBSpline<double, 3>& spline, PlanResult& r, const Deadline& deadline) {
    const Eigen::Index n = spline.num_control_points();
    const Eigen::Index first = cost_params.fixed_start;
    const Eigen::Index free_count = n - cost_params.fixed_start - cost_params.fixed_end;
    if (free_count <= 0) return true;
    // The back end works in a frame centred at q0: the solver's convergence test is relative
    // to |x|, and the cost's differences of control points (jerk, velocity, acceleration)
    // would lose their low digits to world coordinates far from the origin (at 1e6 m a
    // coordinate's rounding, 1e-10 m, is 1e-7 of a typical jerk difference). Only the field
    // sees world coordinates, through LocalFrameField.
    // Every reused Eigen buffer is sized by resize_buffer: an allocation that fails leaves it
    // empty and valid for the next plan() (Eigen's in-place resize kept a freed pointer).
    const Eigen::Vector3d origin = spline.control_points().col(0);
    resize_buffer(work_points_, 3, n);
    work_points_ = spline.control_points().colwise() - origin;
    resize_buffer(work_gradient_, 3, n);
    const double dt = spline.dt();
    const TotalCost<double> cost(cost_params);
    // Distances of this plan's back-end queries: a term the Lipschitz bound proves zero is
    // not queried again (TotalCost, exact). A static field keeps them across the retries of
    // one plan (moved into this optimisation's frame); a time-aware field's knot times change
    // with dt, so it starts afresh.
    memory_.lipschitz = params_.field_lipschitz;
    // The field model serves unpreconditioned optimisations only: the preconditioned steps are
    // long and its retries' collision handling (curve samples) was measured without it.
    const double model_radius = precondition_pass_ ? 0.0 : params_.field_model_radius;
    memory_.model_radius = model_radius;
    // The curve samples of this plan's failed post-checks (cost/curve_collision_cost.hpp):
    // their remembered distances follow the frame as the memory's do.
    if (is_time_aware_field_v<Field, double>) {
      curve_.forget();
    } else if (memory_valid_) {
      curve_.shift_memory(memory_origin_ - origin);
    }
    // With the field model each optimisation starts afresh too: a model anchored in the
    // previous one would make a retry depend on it (a static field then plans exactly as the
    // same field behind a time-aware wrapper).
    if (is_time_aware_field_v<Field, double> || model_radius > 0.0 || !memory_valid_ ||
        memory_.point_d.size() != n) {
      memory_.reset(n);
    } else {
      const Eigen::Vector3d shift = memory_origin_ - origin;
      memory_.point_at.colwise() += shift;
      memory_.knot_at.colwise() += shift;
    }
    memory_valid_ = true;
    memory_origin_ = origin;
    const detail::LocalFrameField<Field> local_field{field, origin, &deadline};
    auto free_block = [&]() { return work_points_.middleCols(first, free_count); };
    resize_buffer(offsets_, 3, free_count);
    offsets_ = free_block();
    resize_buffer(x_, 3 * free_count);
    x_ = Eigen::Map<const Eigen::VectorXd>(offsets_.data(), 3 * free_count);
    // precondition_back_end: J_s's Hessian as the preconditioner (cost/jerk_preconditioner.hpp),
    // the solver works on y = L^T x. Otherwise (or w_s = mu = 0) on the free control points.
    const bool precondition =
        precondition_pass_ &&
        precond_.factor(first, free_count, n, cost_params.weights.smoothness, kPreconditionerShift);
    // The field model (field_model_radius) keeps the queries of an evaluation pending until
    // the solver takes its point as the next iterate (or it is the first): within one line
    // search the model is then one fixed function, as the search assumes (a model re-centred
    // mid-search moves f by the model's error, which near the plateau exceeds the decrease the
    // search asks for).
    bool first_evaluation = true;
    resize_buffer(last_evaluated_, x_.size());
    auto objective = [&](const Eigen::VectorXd& y, Eigen::VectorXd& grad) -> double {
      if (precondition) {
        precond_.solve_lt(y.data(), work_points_.col(first).data());
      } else {
        free_block() = Eigen::Map<const Eigen::Matrix3Xd>(y.data(), 3, free_count);
      }
      double f =
          cost.evaluate(local_field, work_points_, dt, work_gradient_, nullptr, &memory_, &curve_);
      // Expired during this evaluation: some queries were not made, so f is not the cost
      // (the NaN of a skipped query can vanish in a term's comparisons). Say so with NaN; the
      // solver reads the deadline next and stops (state() is sticky and reads no clock).
      if (deadline.state() != DeadlineState::running) f = std::numeric_limits<double>::quiet_NaN();
      if (memory_.deferred()) {
        if (first_evaluation) memory_.commit();
        if (last_evaluated_.size() == y.size()) last_evaluated_ = y;
      }
      first_evaluation = false;
      if (precondition) {
        grad.resize(3 * free_count);  // sized by the solver already: no allocation
        precond_.solve_l(work_gradient_.col(first).data(), grad.data());
      } else {
        grad = Eigen::Map<const Eigen::VectorXd>(work_gradient_.col(first).data(), 3 * free_count);
      }
      return f;
    };
    if (precondition) precond_.multiply_lt(offsets_.data(), x_.data());
    auto commit_iterate = [&](int, const Eigen::VectorXd& y, double, const Eigen::VectorXd&) {
      if (memory_.deferred() && y.size() == last_evaluated_.size() &&
          std::equal(y.data(), y.data() + y.size(), last_evaluated_.data()))
        memory_.commit();
      return true;
    };
    LbfgsResult<double> result = solver_.minimize(objective, x_, commit_iterate, deadline);
    // The model check (cost/total_cost.hpp, "Checked at the end"): the point the solver
    // stopped at is evaluated once more with every modelled column queried; where a model
    // disagrees with the field, that column is exact-only and the solver goes on. The last of
    // kModelCheckRounds continuations reads the field alone.
    auto model_check_applies = [](LbfgsStatus status) {
      return status == LbfgsStatus::converged_gradient ||
             status == LbfgsStatus::stopped_on_plateau || status == LbfgsStatus::stalled ||
             status == LbfgsStatus::max_iterations;
    };
    bool finished_on_field = false;
    for (int round = 0; memory_.modelling() && model_check_applies(result.status); ++round) {
      free_block() = Eigen::Map<const Eigen::Matrix3Xd>(x_.data(), 3, free_count);
      const std::size_t disagreements = memory_.model_disagreements;
      memory_.check_models = true;
      cost.evaluate(local_field, work_points_, dt, work_gradient_, nullptr, &memory_, &curve_);
      memory_.check_models = false;
      memory_.commit();
      ++result.evaluations;
      if (memory_.model_disagreements == disagreements ||
          deadline.state() != DeadlineState::running)
        break;
      const bool last = round + 1 == kModelCheckRounds;
      if (last) memory_.model_radius = 0.0;
      const LbfgsResult<double> more = solver_.minimize(objective, x_, commit_iterate, deadline);
      if (last) memory_.model_radius = model_radius;
      result.iterations += more.iterations;
      result.evaluations += more.evaluations;
      result.status = more.status;
      finished_on_field = last;
      if (last) break;
    }
    if (result.status == LbfgsStatus::line_search_failed && memory_.model_radius > 0.0 &&
        !finished_on_field) {
      // Where a trial point leaves a model's ball, f steps by the model's error there; a solver
      // run to a tight tolerance can ask for less decrease than that and fail its line search.
      // The rest of the way on the field itself, from the point reached.
      memory_.model_radius = 0.0;
      const LbfgsResult<double> exact = solver_.minimize(objective, x_, commit_iterate, deadline);
      memory_.model_radius = model_radius;
      result.iterations += exact.iterations;
      result.evaluations += exact.evaluations;
      result.status = exact.status;
    }
    if (precondition) {
      resize_buffer(precond_y_, x_.size());
      precond_y_ = x_;
      precond_.solve_lt(precond_y_.data(), x_.data());
    }
    r.solver_status = result.status;
    r.solver_iterations += result.iterations;
    r.solver_evaluations += result.evaluations;
    if (!x_.allFinite()) return false;
    // Which solver endings give a candidate for the post-check. The plateau stop is asked
    // for (PlannerParams::solver.past) and accepted: the post-check, not the solver, decides
    // whether the result is flown. So are max_iterations, stalled and line_search_failed (the
    // best point seen, f <= f(initial fit)). The others give no candidate.
    switch (result.status) {
      case LbfgsStatus::converged_gradient:
      case LbfgsStatus::stopped_on_plateau:
      case LbfgsStatus::max_iterations:
      case LbfgsStatus::stalled:
      case LbfgsStatus::line_search_failed:
        break;
      case LbfgsStatus::non_finite_input:
      case LbfgsStatus::invalid_parameters:
      case LbfgsStatus::cancelled:
      case LbfgsStatus::deadline_exceeded:
        return false;
    }
    free_block() = Eigen::Map<const Eigen::Matrix3Xd>(x_.data(), 3, free_count);
    work_points_.colwise() += origin;
    spline = UniformBSpline<double, 3>(work_points_, dt);
    return spline.valid();
  }

  // Where `point` projects onto the polyline `points` (nearest over its segments).
  struct PolylineFoot {
    std::size_t segment = 0;  // from points[segment] to points[segment + 1]
    double along = 0.0;       // m, from points[segment]
    Eigen::Vector3d offset = Eigen::Vector3d::Zero();           // m, point - foot
    double distance = std::numeric_limits<double>::infinity();  // m, |offset|
  };
  static PolylineFoot polyline_foot(const std::vector<Eigen::Vector3d>& points,
                                    const Eigen::Vector3d& point) {
    PolylineFoot best;
    for (std::size_t i = 0; i + 1 < points.size(); ++i) {
      const Eigen::Vector3d step = points[i + 1] - points[i];
      const double length = step.norm();
      const double along =
          length > 0.0 ? std::clamp((point - points[i]).dot(step) / length, 0.0, length) : 0.0;
      const Eigen::Vector3d foot =
          length > 0.0 ? Eigen::Vector3d(points[i] + step * (along / length)) : points[i];
      const double d = (point - foot).norm();
      if (d < best.distance) best = PolylineFoot{i, along, point - foot, d};
    }
    return best;
  }

  // Appends to `out` the points of the polyline reached from `foot` by its own steps
  // |points[j] - points[j-1]| (j past the foot's segment), each held within `ramp` (m) of
  // the step before, starting from `first_step` (m); stops at the polyline's end. False if
  // `out` would exceed max_size.
  static bool walk_polyline(const std::vector<Eigen::Vector3d>& points, const PolylineFoot& foot,
                            double first_step, double ramp, std::size_t max_size,
                            std::vector<Eigen::Vector3d>& out) {
    double previous_step = first_step;
    std::size_t i = foot.segment;
    double into = foot.along;  // m past points[i] along segment i
    for (std::size_t j = foot.segment + 1; j < points.size(); ++j) {
      double advance = std::clamp((points[j] - points[j - 1]).norm(), previous_step - ramp,
                                  previous_step + ramp);
      previous_step = advance;
      while (i + 1 < points.size()) {
        const double length = (points[i + 1] - points[i]).norm();
        if (into + advance <= length) break;
        advance -= length - into;
        into = 0.0;
        ++i;
      }
      if (i + 1 >= points.size()) return true;  // past the polyline's end
      into += advance;
      const Eigen::Vector3d step = points[i + 1] - points[i];
      const double length = step.norm();
      if (out.size() >= max_size) return false;
      out.push_back(length > 0.0 ? Eigen::Vector3d(points[i] + step * (into / length)) : points[i]);
    }
    return true;
  }

  // The warm-start fit targets (PlannerParams::warm_start) in warm_targets_, one per knot
  // time t = k dt of this plan (its field time start_time + t):
  // - while the previous plan lasts, its positions at those times;
  // - then as many more as this plan's extended points reach past where those samples end
  //   (projected onto their polyline, stepping by its own steps within the front end's ramp
  //   InitialTrajectoryParams::ramp_fraction a_max dt^2 of the samples' last step: the front
  //   end times its steps from this plan's start, not from the previous plan's speed there).
  //   The end's control points are fixed by the fit (cost_params_from), so a kink there would
  //   be flown: with a free end they continue the previous plan's end at its end velocity
  //   (the usual shift-and-extend of a receding horizon), and with a stop end they run beside
  //   the polyline at the samples' end's offset from it, shrinking to zero at the goal, which
  //   is the last target.
  // False (a cold start) when there is no previous plan, the start is more than `resolution`
  // from it at start_time, or the samples end more than a full step (s_max dt) from the
  // extended polyline (this plan's path goes another way).
  bool warm_start_targets(const State<double>& start, double start_time, double dt,
                          EndCondition end, const std::vector<Eigen::Vector3d>& extended) {
    if (!warm_valid_ || extended.size() < 2 || !(dt > 0.0)) return false;
    const double tau0 = start_time - warm_start_time_;  // s, on the previous plan
    const double duration = warm_previous_.duration();
    if (!(tau0 >= 0.0 && tau0 < duration)) return false;
    if (!((warm_previous_.position(tau0) - start.position).norm() <= params_.resolution))
      return false;
    warm_targets_.clear();
    const std::size_t max_targets = kMaxKnots - 2;
    for (std::size_t k = 0; tau0 + double(k) * dt <= duration; ++k) {
      if (warm_targets_.size() >= max_targets) return false;
      warm_targets_.push_back(warm_previous_.position(tau0 + double(k) * dt));
    }
    const PolylineFoot foot = polyline_foot(extended, warm_targets_.back());
    if (!(foot.distance <= params_.s_max * dt)) return false;
    const std::size_t samples = warm_targets_.size();
    const double last_step = samples >= 2
                                 ? (warm_targets_[samples - 1] - warm_targets_[samples - 2]).norm()
                                 : params_.s_max * dt;
    const double ramp = InitialTrajectoryParams{}.ramp_fraction * params_.a_max * dt * dt;
    if (!walk_polyline(extended, foot, last_step, ramp, max_targets, warm_targets_)) return false;
    const std::size_t tail = warm_targets_.size() - samples;
    const Eigen::Vector3d end_position = warm_previous_.position(duration);
    const Eigen::Vector3d end_velocity = warm_previous_.velocity(duration);
    for (std::size_t k = 0; k < tail; ++k) {
      Eigen::Vector3d& target = warm_targets_[samples + k];
      if (end == EndCondition::stop)
        target += (1.0 - double(k + 1) / double(tail + 1)) * foot.offset;
      else
        target = end_position + end_velocity * (tau0 + double(samples + k) * dt - duration);
    }
    if (end == EndCondition::stop && warm_targets_.back() != extended.back()) {
      if (warm_targets_.size() >= max_targets) return false;
      warm_targets_.push_back(extended.back());
    }
    return warm_targets_.size() >= (end == EndCondition::stop ? 4u : 2u);
  }

  // The post-check of one candidate: check_trajectory() with the planner's parameters. A
  // start state already beyond a limit cannot be undone at t = 0 (q0..q2 are fixed by it);
  // the check then holds the trajectory to the start's value instead.
  template <typename Field>
  TrajectoryCheck post_check(const Field& field, const UniformBSpline<double, 3>& spline,
                             const State<double>& start, double start_time,
                             const Deadline& deadline) const {
    TrajectoryCheckParams c;
    c.drone_radius = params_.drone_radius;
    c.v_max = std::max(params_.v_max, start.velocity.norm());
    c.a_max = std::max(params_.a_max, start.acceleration.norm());
    c.limit_tolerance = params_.limit_tolerance;
    c.check_step = params_.check_step;
    c.start_time = start_time;
    c.lipschitz = params_.field_lipschitz;
    if (params_.speed_policy == SpeedPolicy::clearance_bounded) {
      c.speed_limit = params_.checked_speed_limit();
      // Braking allowance (check_trajectory.hpp): a start above the limit (a trunk just seen)
      // may shed the excess at half of a_max, the rest of a_max left to the turns.
      c.start_speed = start.velocity.norm();
      c.braking_deceleration = 0.5 * params_.a_max;
    }
    return check_trajectory(field, spline, c, deadline);
  }

  PlannerParams params_;
  std::size_t box_bound_ = 0;  // astar_box_bound(params_) for usable params_, else 0
  AStar<double> astar_;
  Lbfgs<double> solver_;
  bool fixed_step_extension_ = false;
  const std::atomic<bool>* cancel_flag_ = nullptr;
  // Set while a thread is inside plan(). Copies and assignments start not busy, so a Planner
  // stays copyable (a copy made while another thread plans gets its own flag).
  struct BusyFlag {
    std::atomic<bool> flag{false};
    BusyFlag() = default;
    BusyFlag(const BusyFlag&) {}
    BusyFlag& operator=(const BusyFlag&) { return *this; }
  } busy_;
  ControlPoints<double, 3> work_points_, work_gradient_, offsets_;
  DistanceMemory<double> memory_;
  Eigen::VectorXd last_evaluated_;    // the solver's variable at its last evaluation (field model)
  CurveCollisionCost<double> curve_;  // J_c at the collisions of this plan's failed post-checks
  bool memory_valid_ = false;         // memory_ holds distances of the current plan() call
  Eigen::Vector3d memory_origin_ = Eigen::Vector3d::Zero();  // m, its frame's origin
  Eigen::VectorXd x_, precond_y_;
  JerkPreconditioner precond_;
  bool precondition_pass_ = false;    // the next optimise() works on y = L^T x
  Eigen::Matrix3Xd fallback_points_;  // the initial fit's control points, for the second pass
  std::vector<Eigen::Vector3d> stretch_targets_;
  // PlannerParams::warm_start: this Planner's last successful plan and its start_time (s).
  UniformBSpline<double, 3> warm_previous_;
  double warm_start_time_ = 0.0;
  bool warm_valid_ = false;
  int cold_plans_left_ = 0;  // plans still to start cold (PlannerParams::warm_start_cold_plans)
  std::vector<Eigen::Vector3d> warm_targets_;
};

}  // namespace understory
