#pragma once
// The replanning loop of an onboard stack, as library code: one step(now, odometry, field)
// per cycle turns a goal (or a list of waypoints) and the current distance field into a
// committed trajectory that setpoints are sampled from (flight/setpoint.hpp).
//
// What the manager holds, and the guarantee (docs/flight.md):
//   the committed trajectory = a plan flown up to its branch time, then a stop that brakes
//   along it to rest (flight/stop_trajectory.hpp). A plan is accepted only together with a
//   stop branching one cycle after its start that check_trajectory() verified against the
//   field of that cycle (FASTER's idea: a committed plan is accepted only with a stop
//   reachable from it). Every later cycle re-checks what is still ahead (the plan up to the
//   branch, then the stop). So if step() is never called again, or the next plan fails or
//   comes late, the drone is already on a trajectory that ends at rest in space the field
//   showed free: nothing has to be computed at the moment things go wrong.
//
// Per cycle, at time `now` (s, the caller's clock):
//   1. the part still ahead of the committed trajectory is checked against the field; if it
//      meets an obstacle, a fresh stop branching at now + switch_delay_s replaces it
//      (outcome `stopping` unless a new plan is accepted in the same cycle);
//   2. the planner plans from the committed reference at t_r = now + latency_s, with exact
//      continuity: position, velocity and acceleration of the committed trajectory at t_r are
//      the plan's start state, and the plan replaces the committed trajectory from t_r on;
//   3. a successful plan that came in time and has a verified stop is accepted (`planned`);
//      a failed one (`failed`), or one that took longer than latency_s of wall-clock time or
//      ran out of the planner's time_budget (`late`: Status::deadline_exceeded; its start is
//      already in the past, or would be), is discarded, and the drone stays on the
//      committed trajectory, which brakes at its branch time. On the final approach (the
//      committed plan ends at rest at the goal, less than final_approach away) and at the
//      goal there is nothing to plan (`kept`).
//
// Thread safety: a FlightManager is not thread-safe (step() changes it; at() reads what step()
// changes); call both from one thread, or guard them with one mutex. The field passed to
// step() is only read, during the call.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "understory/flight/stop_trajectory.hpp"
#include "understory/flight/timed_trajectory.hpp"
#include "understory/planner/check_trajectory.hpp"
#include "understory/planner/planner.hpp"

namespace understory {

/// The vehicle's estimate, world frame (ENU, m, m/s, m/s^2, rad).
struct Odometry {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  Eigen::Vector3d acceleration = Eigen::Vector3d::Zero();  ///< zero if unknown
  double yaw = 0.0;                                        ///< rad, ENU (flight/yaw.hpp)
};

/// What one cycle did (file comment).
enum class CycleOutcome {
  planned,  ///< a new plan with a verified stop was accepted
  kept,     ///< nothing to plan (on the final approach, or at rest at the goal): kept
  /// the plan took longer than latency_s, or plan() ran out of its time_budget
  /// (Status::deadline_exceeded): discarded, the committed one brakes
  late,
  failed,    ///< the planner (or the new plan's stop) failed: the committed one brakes
  stopping,  ///< the committed trajectory met an obstacle: switched to a fresh stop
};

constexpr const char* to_string(CycleOutcome o) {
  switch (o) {
    case CycleOutcome::planned:
      return "planned";
    case CycleOutcome::kept:
      return "kept";
    case CycleOutcome::late:
      return "late";
    case CycleOutcome::failed:
      return "failed";
    case CycleOutcome::stopping:
      return "stopping";
  }
  return "unknown";
}

struct FlightManagerParams {
  PlannerParams planner;
  StopParams stop;
  /// s: a plan starts at now + latency_s, the time it may take to compute and reach the
  /// vehicle; a plan that takes longer (wall clock) is late. Pair it with the planner's time
  /// budget (time_budget <= latency_s) so that plan() gives up before it is late.
  double latency_s = 0.05;
  /// s, expected time between step() calls: a new plan's stop branches this long after the
  /// plan's start, where the next cycle's plan would take over.
  double cycle_period_s = 0.1;
  /// s, from step() to the first setpoint it can still change (the setpoint stream reads
  /// at(t) for t >= now after step(now)): where a fresh stop branches. <= latency_s.
  double switch_delay_s = 0.0;
  /// true: a plan is late when plan() took longer than latency_s on the wall clock. false:
  /// planning is treated as instantaneous (a simulation whose clock is not the wall clock;
  /// lateness can still be injected with the plan hook).
  bool late_by_wall_clock = true;
  /// m: an intermediate waypoint counts as passed once the odometry is this close; the
  /// manager then plans toward the next one.
  double waypoint_radius = 1.0;
  /// false: every waypoint is a goal the plans stop at until it is passed. true: the waypoints
  /// are a path (e.g. points at flight height above uneven ground): each cycle plans toward
  /// the first point of the polyline from the current waypoint on that lies farther than the
  /// planner's horizon from the reference, so the local goal runs along the path and no plan
  /// ends at rest before the final goal. A waypoint also counts as passed once the reference
  /// is beyond the plane through it normal to the next leg, within the horizon.
  bool follow_waypoint_path = false;
  /// m: the final goal is reached when the reference is at rest this close to it.
  double goal_tolerance = 0.05;
  /// m: once the committed plan ends at rest at the final goal and the reference is this
  /// close to the goal, the plan is kept to its end (re-checked, not replanned): a replan
  /// from a state that is almost at rest would only move the end of the approach.
  double final_approach = 1.0;
  /// m: if the odometry is farther than this from the reference, the reference is reset to
  /// the odometry (a stop from the measured state); continuity is then broken on purpose.
  /// Infinity disables it.
  double max_tracking_error = 2.0;
  /// s, sampling period of the manager's own checks (the re-check of what is ahead, the
  /// stops). Coarser than the planner's 0.01 s: the certification margin (h/2)(|v| + h |a|max)
  /// is 2 cm at 2 m/s, and the checks cost a third.
  double check_step = 0.02;
  /// TrajectoryCheckParams::evaluate_all_samples of the manager's checks. false (the
  /// default): a sample that the last queried one already certifies through a bound on the
  /// speed is not evaluated (most samples of a stop lie far from any obstacle); the verdicts
  /// are those of evaluating every sample, so the flight is the same. true: evaluate them all
  /// (for comparisons).
  bool evaluate_all_samples = false;
};

/// The committed trajectory: `plan` until branch_time, then `stop` (ends at rest). A plan that
/// stops at the final goal is its own stop (branch_time = +inf, `stop` empty); after an
/// emergency or at the start there is only a stop (branch_time = -inf, `plan` empty).
struct CommittedTrajectory {
  TimedTrajectory plan;
  TimedTrajectory stop;
  double branch_time = -std::numeric_limits<double>::infinity();  ///< s, caller's clock

  bool valid() const { return (plan.valid() && branch_time > plan.start_time) || stop.valid(); }
  bool on_plan(double t) const { return plan.valid() && t < branch_time; }
  /// The piece flown at t.
  const TimedTrajectory& piece(double t) const { return on_plan(t) ? plan : stop; }
  Kinematics at(double t) const { return piece(t).at(t); }
  /// s, when the drone is at rest for good.
  double rest_time() const { return stop.valid() ? stop.end_time() : plan.end_time(); }
};

/// One step()'s report.
struct CycleReport {
  double now = 0.0;  ///< s
  CycleOutcome outcome = CycleOutcome::failed;
  bool plan_attempted = false;
  Status plan_status = Status::success;  ///< of plan() when attempted
  /// of the new plan's stop when the plan succeeded (success: verified)
  Status stop_status = Status::success;
  std::string message;          ///< why, when the outcome is not `planned`/`kept`
  bool committed_safe = false;  ///< the part ahead passed the check at the cycle's start
  /// after the cycle, the committed trajectory ends at rest and what is ahead of it passed
  /// check_trajectory() against this cycle's field (false counts a stop-guarantee violation)
  bool stop_verified = false;
  bool braking = false;          ///< at now + latency the drone is on a stop, not a plan
  bool reset = false;            ///< the reference was reset to the odometry (max_tracking_error)
  std::size_t waypoint = 0;      ///< index of the waypoint planned toward
  double plan_wall_s = 0.0;      ///< s, measured wall-clock time of plan()
  double plan_elapsed_s = 0.0;   ///< s, the duration lateness was judged by (PlanHook)
  double overhead_wall_s = 0.0;  ///< s, wall-clock time of step() without plan()
};

/// Cycle counts since construction (or the last set_waypoints()).
struct CycleCounts {
  int cycles = 0;
  int planned = 0, kept = 0, late = 0, failed = 0, stopping = 0;
  int stop_guarantee_violations = 0;  ///< cycles that ended without a verified stop
  int rejected_without_stop = 0;      ///< successful plans refused for want of a verified stop
  int resets = 0;                     ///< reference reset to the odometry
  int invalid_calls = 0;              ///< step() refused its input (nothing changed)
};

class FlightManager {
 public:
  /// Called after every plan() with the cycle time, the result and the duration lateness is
  /// judged by (the measured wall time, or 0 without late_by_wall_clock); may change both
  /// (tests and fault injection: a plan that fails, or one that takes too long).
  using PlanHook = std::function<void(double now, PlanResult& result, double& elapsed_s)>;

  explicit FlightManager(const FlightManagerParams& params = {})
      : params_(params), planner_(params.planner), message_(check_params(params)) {}

  /// Empty when usable, else what to change.
  static std::string check_params(const FlightManagerParams& p) {
    if (std::string why = Planner::check_params(p.planner); !why.empty()) return "planner: " + why;
    if (std::string why = check_stop_params(p.stop); !why.empty()) return "stop: " + why;
    if (!std::isfinite(p.latency_s) || !std::isfinite(p.cycle_period_s) ||
        !std::isfinite(p.switch_delay_s) || !std::isfinite(p.waypoint_radius) ||
        !std::isfinite(p.goal_tolerance) || !std::isfinite(p.final_approach) ||
        !std::isfinite(p.check_step) || std::isnan(p.max_tracking_error))
      return "a flight manager parameter is NaN or inf";
    if (!(p.latency_s >= 0) || !(p.cycle_period_s > 0) || !(p.check_step > 0))
      return "need latency_s >= 0, cycle_period_s > 0 and check_step > 0";
    if (!(p.switch_delay_s >= 0) || !(p.switch_delay_s <= p.latency_s))
      return "need 0 <= switch_delay_s <= latency_s";
    if (!(p.waypoint_radius >= 0) || !(p.goal_tolerance >= 0) || !(p.final_approach >= 0) ||
        !(p.max_tracking_error > 0))
      return "need waypoint_radius, goal_tolerance, final_approach >= 0, max_tracking_error > 0";
    return {};
  }
  bool valid() const { return message_.empty(); }
  /// Why the parameters are unusable (empty when valid()).
  const std::string& message() const { return message_; }
  const FlightManagerParams& params() const { return params_; }
  Planner& planner() { return planner_; }
  void set_plan_hook(PlanHook hook) { hook_ = std::move(hook); }

  /// The goal (m, world); same as set_waypoints({goal}).
  void set_goal(const Eigen::Vector3d& goal) { set_waypoints({goal}); }
  /// Waypoints flown in order, the last one is the final goal (reached at rest). Resets the
  /// counts. A NaN waypoint makes every later step() refuse with non_finite_input.
  void set_waypoints(std::vector<Eigen::Vector3d> waypoints) {
    waypoints_ = std::move(waypoints);
    waypoint_ = 0;
    counts_ = CycleCounts{};
  }
  const std::vector<Eigen::Vector3d>& waypoints() const { return waypoints_; }

  /// One cycle (file comment). `now` must not decrease between calls.
  template <typename Field>
  CycleReport step(double now, const Odometry& odometry, const Field& field) {
    UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, double);
    const auto t_begin = Clock::now();
    CycleReport rep;
    rep.now = now;
    if (!refuse(rep, now, odometry)) return finish(rep, t_begin);
    ++counts_.cycles;
    const State<double> measured{odometry.position, odometry.velocity, odometry.acceleration};
    if (!initialized_) {
      start_from(field, measured, now);
      initialized_ = true;
    } else if ((odometry.position - at(now).position).norm() > params_.max_tracking_error) {
      start_from(field, measured, now);
      rep.reset = true;
      ++counts_.resets;
    }
    prune(now);
    const Eigen::Vector3d ahead_of = current().at(now + params_.latency_s).position;
    while (waypoint_ + 1 < waypoints_.size() &&
           ((odometry.position - waypoints_[waypoint_]).norm() <= params_.waypoint_radius ||
            (params_.follow_waypoint_path && passed_on_path(ahead_of))))
      ++waypoint_;
    rep.waypoint = waypoint_;
    const Eigen::Vector3d goal =
        params_.follow_waypoint_path ? path_goal(ahead_of) : waypoints_[waypoint_];

    // 1. What is still ahead, against this cycle's field.
    rep.committed_safe = check_ahead(field, current(), now);
    bool verified = rep.committed_safe;
    bool switched = false;
    if (!rep.committed_safe) {
      const double t_s = now + params_.switch_delay_s;
      const CommittedTrajectory& c = current();
      StopResult s = make_stop_trajectory(field, c.at(t_s).state(), &c.piece(t_s), t_s,
                                          params_.stop, check_params_clearance());
      if (s.trajectory.valid()) {
        install(CommittedTrajectory{TimedTrajectory{}, std::move(s.trajectory),
                                    -std::numeric_limits<double>::infinity()},
                t_s);
        switched = true;
        verified = s.status == Status::success;
        rep.message = "the committed trajectory meets an obstacle: stopping";
        if (!verified) rep.message += " (no verified stop: " + s.message + ")";
      }
    }

    // 2-3. Plan from the committed reference at now + latency.
    const double t_r = now + params_.latency_s;
    const State<double> reference = current().at(t_r).state();
    const bool final_goal = waypoint_ + 1 == waypoints_.size();
    const CommittedTrajectory& c = current();
    const bool approaching = c.plan.valid() && c.branch_time == kInf &&
                             (c.plan.at(kInf).position - goal).norm() <= params_.goal_tolerance &&
                             (reference.position - goal).norm() <= params_.final_approach;
    const bool at_rest = (reference.position - goal).norm() <= params_.goal_tolerance &&
                         reference.velocity.squaredNorm() == 0.0 &&
                         reference.acceleration.squaredNorm() == 0.0;
    if (final_goal && rep.committed_safe && (approaching || at_rest)) {
      rep.outcome = switched ? CycleOutcome::stopping : CycleOutcome::kept;
    } else {
      rep.plan_attempted = true;
      const auto t_plan = Clock::now();
      PlanResult r = planner_.plan(field, reference, goal, t_r);
      rep.plan_wall_s = std::chrono::duration<double>(Clock::now() - t_plan).count();
      rep.plan_elapsed_s = params_.late_by_wall_clock ? rep.plan_wall_s : 0.0;
      if (hook_) hook_(now, r, rep.plan_elapsed_s);
      rep.plan_status = r.status;
      rep.outcome = accept(field, r, t_r, rep, verified);
      if (switched && rep.outcome != CycleOutcome::planned) rep.outcome = CycleOutcome::stopping;
    }
    rep.stop_verified = verified;
    if (!verified) ++counts_.stop_guarantee_violations;
    rep.braking = !current().on_plan(t_r);
    count(rep.outcome);
    return finish(rep, t_begin, rep.plan_wall_s);
  }

  /// The setpoint source: kinematics of the stitched committed trajectory at t (s). Before
  /// the first step(): NaN.
  Kinematics at(double t) const {
    if (segments_.empty()) {
      Kinematics k;
      k.position = k.velocity = k.acceleration = k.jerk =
          Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
      return k;
    }
    std::size_t j = 0;
    while (j + 1 < segments_.size() && t >= segments_[j + 1].from) ++j;
    return segments_[j].trajectory.at(t);
  }
  bool has_trajectory() const { return !segments_.empty(); }
  /// The committed trajectory now in force (the last one installed).
  const CommittedTrajectory& committed() const { return current(); }
  const CycleCounts& counts() const { return counts_; }
  std::size_t waypoint_index() const { return waypoint_; }
  /// The final goal is reached: the committed trajectory is at rest within goal_tolerance.
  bool goal_reached(double now) const {
    if (segments_.empty() || waypoints_.empty() || waypoint_ + 1 != waypoints_.size()) return false;
    const Kinematics k = at(now);
    return (k.position - waypoints_.back()).norm() <= params_.goal_tolerance &&
           k.velocity.squaredNorm() == 0.0;
  }

 private:
  using Clock = std::chrono::steady_clock;
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  struct Segment {
    double from;  ///< s, in force from here until the next segment's `from`
    CommittedTrajectory trajectory;
  };

  const CommittedTrajectory& current() const { return segments_.back().trajectory; }

  /// follow_waypoint_path: the reference p is beyond the plane through the current waypoint
  /// normal to the next leg, and within the horizon of it.
  bool passed_on_path(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d& w = waypoints_[waypoint_];
    const Eigen::Vector3d leg = waypoints_[waypoint_ + 1] - w;
    return (p - w).dot(leg) > 0.0 && (p - w).norm() <= params_.planner.horizon;
  }
  /// follow_waypoint_path: the first point of the polyline waypoints_[waypoint_..] farther than
  /// the horizon (plus one lattice step, so the planner's local goal is the horizon point on
  /// the chord to it, not a stop) from p; the final goal when all of it is nearer.
  Eigen::Vector3d path_goal(const Eigen::Vector3d& p) const {
    const double reach = params_.planner.horizon + params_.planner.resolution;
    for (std::size_t j = waypoint_; j + 1 < waypoints_.size(); ++j) {
      const Eigen::Vector3d& a = waypoints_[j];
      if ((a - p).norm() > reach) return a;
      const Eigen::Vector3d d = waypoints_[j + 1] - a;
      const Eigen::Vector3d f = a - p;
      const double dd = d.squaredNorm();
      if (!((waypoints_[j + 1] - p).norm() > reach) || !(dd > 0.0)) continue;
      // |f + s d| = reach on s in (0, 1]: the larger root (|f| <= reach < |f + d|).
      const double b = f.dot(d), c = f.squaredNorm() - reach * reach;
      const double s = (-b + std::sqrt(std::max(0.0, b * b - dd * c))) / dd;
      return a + std::clamp(s, 0.0, 1.0) * d;
    }
    return waypoints_.back();
  }

  bool refuse(CycleReport& rep, double now, const Odometry& o) {
    auto no = [&](Status s, std::string why) {
      rep.plan_status = s;
      rep.message = std::move(why);
      rep.outcome = CycleOutcome::failed;
      rep.stop_verified = false;
      ++counts_.invalid_calls;
      return false;
    };
    if (!valid()) return no(Planner::parameter_status(params_.planner), message_);
    if (waypoints_.empty()) return no(Status::invalid_parameters, "no goal: call set_goal()");
    for (const auto& w : waypoints_)
      if (!w.allFinite()) return no(Status::non_finite_input, "a waypoint is NaN or inf");
    if (!std::isfinite(now) || !o.position.allFinite() || !o.velocity.allFinite() ||
        !o.acceleration.allFinite() || !std::isfinite(o.yaw))
      return no(Status::non_finite_input, "now or the odometry is NaN or inf");
    if (initialized_ && now < last_now_)
      return no(Status::invalid_parameters, "now went backwards");
    last_now_ = now;
    return true;
  }

  CycleReport& finish(CycleReport& rep, Clock::time_point t_begin, double plan_s = 0.0) {
    rep.overhead_wall_s = std::chrono::duration<double>(Clock::now() - t_begin).count() - plan_s;
    return rep;
  }

  void count(CycleOutcome o) {
    switch (o) {
      case CycleOutcome::planned:
        ++counts_.planned;
        break;
      case CycleOutcome::kept:
        ++counts_.kept;
        break;
      case CycleOutcome::late:
        ++counts_.late;
        break;
      case CycleOutcome::failed:
        ++counts_.failed;
        break;
      case CycleOutcome::stopping:
        ++counts_.stopping;
        break;
    }
  }

  /// Clearance only: the limits of every piece were verified when it was accepted and do not
  /// change with the map.
  TrajectoryCheckParams check_params_clearance() const {
    TrajectoryCheckParams c;
    c.drone_radius = params_.planner.drone_radius;
    c.v_max = std::numeric_limits<double>::infinity();
    c.a_max = std::numeric_limits<double>::infinity();
    c.check_step = params_.check_step;
    // Certified without a query where the last queried sample's distance already clears
    // (|grad d| <= 1, the distance-field contract): the same verdict, fewer queries; and
    // without evaluating the trajectory where a bound on its speed shows that.
    c.lipschitz = 1.0;
    c.evaluate_all_samples = params_.evaluate_all_samples;
    return c;
  }

  template <typename Field>
  bool check_piece(const Field& field, const TimedTrajectory& piece, double from, double to) const {
    TrajectoryCheckParams c = check_params_clearance();
    c.start_time = piece.start_time;
    c.t_begin = from - piece.start_time;
    c.t_end = std::max(to, from) - piece.start_time;  // past the end: the held end point
    return check_trajectory(field, piece.spline, c).passed();
  }

  /// The part of `c` from `now` on: the plan up to the branch, then the stop.
  template <typename Field>
  bool check_ahead(const Field& field, const CommittedTrajectory& c, double now) const {
    if (c.on_plan(now) &&
        !check_piece(field, c.plan, now, std::min(c.branch_time, c.plan.end_time())))
      return false;
    if (c.stop.valid() && !check_piece(field, c.stop, std::max(now, c.stop.start_time),
                                       std::numeric_limits<double>::infinity()))
      return false;
    return c.valid();
  }

  /// The part of `c` over [from, to] only.
  template <typename Field>
  bool check_span(const Field& field, const CommittedTrajectory& c, double from, double to) const {
    if (c.on_plan(from) &&
        !check_piece(field, c.plan, from, std::min({to, c.branch_time, c.plan.end_time()})))
      return false;
    if (c.stop.valid() && to >= c.stop.start_time &&
        !check_piece(field, c.stop, std::max(from, c.stop.start_time), to))
      return false;
    return c.valid();
  }

  /// The first trajectory (or a reset): a stop from the measured state.
  template <typename Field>
  void start_from(const Field& field, const State<double>& measured, double now) {
    StopResult s =
        make_stop_trajectory(field, measured, nullptr, now, params_.stop, check_params_clearance());
    TimedTrajectory stop = std::move(s.trajectory);
    if (!stop.valid()) {  // cannot fit (never for finite input): hold the measured position
      ControlPoints<double, 3> q = measured.position.replicate(1, 4);
      stop = TimedTrajectory{UniformBSpline<double, 3>(q, params_.stop.knot_spacing), now};
    }
    segments_.clear();
    segments_.push_back(Segment{-std::numeric_limits<double>::infinity(),
                                CommittedTrajectory{TimedTrajectory{}, std::move(stop),
                                                    -std::numeric_limits<double>::infinity()}});
  }

  void install(CommittedTrajectory c, double from) {
    segments_.push_back(Segment{from, std::move(c)});
  }
  /// Segments no longer reachable from `now` on are dropped.
  void prune(double now) {
    std::size_t keep = 0;
    while (keep + 1 < segments_.size() && segments_[keep + 1].from <= now) ++keep;
    if (keep > 0) segments_.erase(segments_.begin(), segments_.begin() + static_cast<long>(keep));
  }

  template <typename Field>
  CycleOutcome accept(const Field& field, PlanResult& r, double t_r, CycleReport& rep,
                      bool& verified) {
    if (!r) {
      if (is_deadline(r.status)) {
        rep.message = std::string("plan came late: ") + r.message;
        return CycleOutcome::late;
      }
      rep.message = std::string("plan failed: ") + to_string(r.status) + " (" + r.message + ")";
      return CycleOutcome::failed;
    }
    if (rep.plan_elapsed_s > params_.latency_s) {
      rep.message = "plan came late: " + std::to_string(rep.plan_elapsed_s * 1e3) +
                    " ms > latency " + std::to_string(params_.latency_s * 1e3) + " ms";
      return CycleOutcome::late;
    }
    CommittedTrajectory next;
    next.plan = TimedTrajectory{std::move(r.trajectory), t_r};
    if (r.stops_at_goal) {
      // The plan ends at rest at the final goal and passed the post-check whole: it is its
      // own stop.
      next.branch_time = std::numeric_limits<double>::infinity();
    } else {
      const double t_b = std::min(t_r + params_.cycle_period_s, next.plan.end_time());
      StopResult s = make_stop_trajectory(field, next.plan.at(t_b).state(), &next.plan, t_b,
                                          params_.stop, check_params_clearance());
      rep.stop_status = s.status;
      if (!s) {
        ++counts_.rejected_without_stop;
        rep.message = "plan refused: no verified stop from it (" + s.message + ")";
        return CycleOutcome::failed;
      }
      next.stop = std::move(s.trajectory);
      next.branch_time = t_b;
    }
    // What is flown before the plan takes over, [now, t_r), is still the old trajectory.
    if (!verified) verified = check_span(field, current(), rep.now, t_r);
    install(std::move(next), t_r);
    return CycleOutcome::planned;
  }

  /// plan() gave up at its time_budget (issue 15): the plan would have come late.
  static bool is_deadline(Status s) { return s == Status::deadline_exceeded; }

  FlightManagerParams params_;
  Planner planner_;
  std::string message_;
  PlanHook hook_;
  std::vector<Eigen::Vector3d> waypoints_;
  std::size_t waypoint_ = 0;
  std::vector<Segment> segments_;
  CycleCounts counts_;
  bool initialized_ = false;
  double last_now_ = -std::numeric_limits<double>::infinity();
};

}  // namespace understory
