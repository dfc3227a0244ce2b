#pragma once
// The post-check of a trajectory against a distance field and the dynamic limits, public so
// that a flight loop can re-check the committed trajectory every cycle against the current
// map (the planner runs the same check on every candidate before calling it a success).
//
// Clearance is certified between samples, not hoped for: a point within time h/2 of a
// sample at time t lies within (h/2)(|v(t)| + h |a|max) of p(t), and a distance field changes
// by at most that much over that distance (|grad d| <= 1, the contract). A sample whose
// distance exceeds the drone radius by that margin therefore clears its whole neighbourhood.
// Time-aware fields: the sample at t certifies [t - h/2, t + h/2] with the field's lower bound
// over that time interval at p(t) (docs/moving_obstacles.md).

#include <algorithm>
#include <cmath>
#include <limits>

#include <optional>

#include "understory/bspline/uniform_bspline.hpp"
#include "understory/core/deadline.hpp"
#include "understory/cost/speed_limit.hpp"
#include "understory/field/distance_field.hpp"

namespace understory {

/// What check_trajectory() tests. The planner fills it from PlannerParams.
struct TrajectoryCheckParams {
  double drone_radius = 0.2;      ///< certified clearance required everywhere (m)
  double v_max = 2.0;             ///< speed limit (m/s)
  double a_max = 2.0;             ///< acceleration limit (m/s^2)
  double limit_tolerance = 0.05;  ///< accepts |v| <= (1 + tol) v_max, same for |a|
  double check_step = 0.01;       ///< sampling period (s), > 0
  /// Upper bound on the number of samples (duration / check_step); a trajectory that would
  /// need more is not checked and reported with sample_limit_exceeded (never passed).
  double max_samples = 1e7;
  /// s, the field's time of trajectory time 0 (time-aware fields only; ignored otherwise).
  double start_time = 0.0;
  /// Window checked, in trajectory time (s): [max(t_begin, 0), min(t_end, duration)]. The
  /// default checks the whole trajectory; a flight loop re-checks only what is still ahead
  /// (t_begin = now - the trajectory's start). A t_begin past the end checks the end point
  /// (where the trajectory holds); t_end < t_begin or a NaN is invalid_input.
  double t_begin = 0.0;
  double t_end = std::numeric_limits<double>::infinity();
  /// Bound L on |grad d| used to certify samples without a query (static fields): the last
  /// queried sample p0 proves d(p) >= d(p0) - L |p - p0|, so a sample whose bound already
  /// clears its certification margin is not queried. The verdict is the one of querying every
  /// sample, since a sample the bound cannot certify is queried and judged as before.
  /// 0 (the default): every sample is queried. The planner uses 1, the contract's bound.
  double lipschitz = 0.0;
  /// With lipschitz > 0 (static fields, no speed_limit): true (the default) evaluates the
  /// trajectory at every sample. false: a sample that a bound already certifies is not even
  /// evaluated. The bound starts from the last evaluated sample p_e (its queried d, or its
  /// bound from p0) with |p - p_e| <= s (t - t_e), s the largest speed the window's velocity
  /// control points allow (a B-spline lies in the convex hull of its control points), and
  /// the margin with s for |v|; used only when s is within the speed limit (so that no
  /// unevaluated sample could fail it). A sample it certifies is one the bound from p0
  /// certifies too, so the field is queried at the same samples as with true: the same
  /// verdict, and the same certified_clearance and worst_time when the check fails (the
  /// samples below the drone radius are all evaluated); min_clearance and a passing
  /// certified_clearance are then lower bounds, and max_speed is over the evaluated samples. The
  /// flight manager's clearance checks use false: most samples of a stop lie far from any obstacle.
  bool evaluate_all_samples = true;
  /// Clearance-bounded speed limit (issue 19; none: not checked): every sample must have
  /// |v(t)| <= (1 + limit_tolerance) v_limit(d(p(t))), or lie under the braking allowance.
  std::optional<SpeedLimit<double>> speed_limit;
  /// Braking allowance of the speed limit: a trajectory that starts faster than the limit
  /// cannot be below it at once (q0..q2 are fixed by the start state), so a sample at time t
  /// also passes with |v(t)| <= (1 + tol) start_speed - braking_deceleration t, i.e. when the
  /// excess is being shed at braking_deceleration or faster. m/s and m/s^2; start_speed = 0
  /// (the default) disables the allowance.
  double start_speed = 0.0;
  double braking_deceleration = 1.0;
};

/// The verdict of check_trajectory(). `passed()` is true only when every sample was finite,
/// the certified clearance is at least the drone radius and both limits hold.
struct TrajectoryCheck {
  bool collision_free = false;         ///< certified clearance >= drone_radius between all samples
  bool within_limits = false;          ///< max |v|, max |a| within (1 + tol) of the limits
  bool non_finite = false;             ///< the field (or the trajectory) gave NaN or inf somewhere
  bool sample_limit_exceeded = false;  ///< duration / check_step above max_samples: unchecked
  bool invalid_input = false;          ///< empty/invalid trajectory or parameters out of range
  bool deadline_expired = false;       ///< the deadline stopped the check: unchecked
  int samples = 0;                     ///< samples evaluated
  /// smallest sampled d(p(t)) (m); with lipschitz > 0, a sample certified without a query
  /// contributes its lower bound, so this is then a lower bound of the sampled minimum.
  double min_clearance = 0.0;
  /// smallest d - certification margin over the samples (m): the clearance guaranteed
  /// between samples; compared with drone_radius.
  double certified_clearance = 0.0;
  /// Trajectory time (s) of the sample with the least certified clearance (the first such
  /// sample; NaN before any sample): where a failed check found its collision. The planner's
  /// collision retries add a cost sample there (cost/curve_collision_cost.hpp).
  double worst_time = std::numeric_limits<double>::quiet_NaN();
  double max_speed = 0.0;         ///< over the samples (m/s)
  double max_acceleration = 0.0;  ///< exact: |a| is largest at a knot (m/s^2)
  /// With params.speed_limit: every sample within (1 + tol) v_limit(d) or the braking
  /// allowance. true when no speed limit is checked.
  bool within_speed_limit = true;
  /// max |v| / v_limit(d) over the samples outside the braking allowance (0 without a limit
  /// or when every sample is inside it; +inf where v_limit(d) = 0 and |v| > 0).
  double max_speed_limit_ratio = 0.0;

  bool passed() const {
    return collision_free && within_limits && within_speed_limit && !non_finite &&
           !sample_limit_exceeded && !invalid_input && !deadline_expired;
  }
  explicit operator bool() const { return passed(); }
};

namespace detail {
/// One sample of the speed-limit check: |v| against (1 + tol) v_limit(d), unless the sample is
/// under the braking allowance (TrajectoryCheckParams::start_speed).
inline void check_speed_limit(const SpeedLimit<double>& limit, const TrajectoryCheckParams& params,
                              double t, double d, double speed, TrajectoryCheck& c) {
  const double allowance =
      (1.0 + params.limit_tolerance) * params.start_speed - params.braking_deceleration * t;
  if (speed <= allowance) return;
  const double v_limit = limit(d);
  const double ratio = speed > 0.0 ? speed / v_limit : 0.0;
  c.max_speed_limit_ratio = std::max(c.max_speed_limit_ratio, ratio);
  if (!(speed <= (1.0 + params.limit_tolerance) * v_limit)) c.within_speed_limit = false;
}
}  // namespace detail

/// Samples `trajectory` every <= params.check_step seconds over the window [t_begin, t_end]
/// (default: from t = 0 to its end) and certifies the clearance in between (see the header
/// comment); with params.speed_limit, also |v| <= (1 + tol) v_limit(d) at every sample (d:
/// the sampled distance, not certified between samples; the braking allowance's t is
/// trajectory time). Works with static and time-aware fields. Never throws; a bad input
/// gives invalid_input, not a pass. `deadline` is polled once per sample; when it expires the
/// check stops with deadline_expired (not a pass).
template <typename Field>
TrajectoryCheck check_trajectory(const Field& field, const UniformBSpline<double, 3>& trajectory,
                                 const TrajectoryCheckParams& params,
                                 const Deadline& deadline = no_deadline()) {
  UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, double);
  TrajectoryCheck c;
  if (!trajectory.valid() || !(params.check_step > 0) || !std::isfinite(params.check_step) ||
      !(params.drone_radius >= 0) || !(params.v_max > 0) || !(params.a_max > 0) ||
      !(params.limit_tolerance >= 0) || !(params.max_samples >= 1) ||
      !std::isfinite(params.start_time) || std::isnan(params.t_begin) || std::isnan(params.t_end) ||
      !(params.t_end >= params.t_begin) || !(params.start_speed >= 0) ||
      !std::isfinite(params.start_speed) || !(params.braking_deceleration > 0) ||
      !std::isfinite(params.braking_deceleration)) {
    c.invalid_input = true;
    return c;
  }
  const double duration = trajectory.duration();
  if (!std::isfinite(duration)) {
    c.non_finite = true;
    return c;
  }
  const double t0 = std::min(std::max(params.t_begin, 0.0), duration);
  const double t1 = std::max(std::min(params.t_end, duration), t0);
  // |a(t)| is the norm of a piecewise-linear function, convex on each segment: its maximum
  // over [t0, t1] is at a knot inside the window or at an end, so these values give it exactly.
  c.max_acceleration =
      std::max(trajectory.acceleration(t0).norm(), trajectory.acceleration(t1).norm());
  for (Eigen::Index i = 1; i <= trajectory.num_control_points() - 2; ++i) {
    const double t_knot = trajectory.knot_time(i);
    if (t_knot > t0 && t_knot < t1)
      c.max_acceleration = std::max(c.max_acceleration, trajectory.knot_acceleration(i).norm());
  }
  if (!std::isfinite(c.max_acceleration)) {
    c.non_finite = true;
    return c;
  }
  // The count in double first: (t1 - t0) / check_step can exceed any integer type.
  const double wanted = std::ceil((t1 - t0) / params.check_step);
  if (!(wanted <= params.max_samples) || !(wanted <= 1e9)) {
    c.sample_limit_exceeded = true;
    return c;
  }
  const int samples = 1 + static_cast<int>(wanted);
  const double h = (t1 - t0) / samples;  // s between samples
  // evaluate_all_samples false: s, the largest |v| the velocity control points of the segments
  // the window touches allow, and the margin (h/2)(s + h |a|max) that bounds every sample's.
  double speed_bound = std::numeric_limits<double>::infinity();
  if (!params.evaluate_all_samples && params.lipschitz > 0.0 && !params.speed_limit &&
      !is_time_aware_field_v<Field, double>) {
    const Eigen::Index segments = trajectory.num_control_points() - 3;
    const auto segment_of = [&](double t) {
      return std::min<Eigen::Index>(segments - 1,
                                    static_cast<Eigen::Index>(std::floor(t / trajectory.dt())));
    };
    const Eigen::Index first = std::max<Eigen::Index>(0, segment_of(t0));
    const Eigen::Index last = std::max(first, segment_of(t1));
    double s2 = 0.0;
    for (Eigen::Index i = first; i <= last + 2; ++i)
      s2 = std::max(s2, trajectory.velocity_control_point(i).squaredNorm());
    speed_bound = std::sqrt(s2);
    if (!(speed_bound <= params.v_max * (1.0 + params.limit_tolerance)))
      speed_bound = std::numeric_limits<double>::infinity();  // every speed is needed
  }
  const bool skip_unevaluated = std::isfinite(speed_bound);
  const double margin_bound = 0.5 * h * (speed_bound + h * c.max_acceleration);
  const double rate = params.lipschitz * speed_bound;  // m/s: how fast the bound falls
  c.min_clearance = std::numeric_limits<double>::infinity();
  c.certified_clearance = std::numeric_limits<double>::infinity();
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();  // m, the last queried sample (static)
  double anchor_d = -std::numeric_limits<double>::infinity();
  // evaluate_all_samples false: the last evaluated sample's time (s) and lower bound on d
  // (m; its d if queried, else the bound from the anchor), from which the speed bound gives
  // sample j the lower bound d_skip(j) (non-increasing in j).
  double base_t = 0.0, base_d = -std::numeric_limits<double>::infinity();
  auto d_skip = [&](int j) { return base_d - rate * ((t0 + h * j) - base_t); };
  for (int k = 0; k <= samples; ++k) {
    if (deadline.poll()) {
      c.deadline_expired = true;
      return c;
    }
    if (skip_unevaluated && d_skip(k) - margin_bound >= params.drone_radius) {
      // Samples k..last are certified by the speed bound from the last evaluated sample: not
      // evaluated. Each would pass the anchor's bound too (|p_j - anchor| <= |p_base -
      // anchor| + s (t_j - t_base)), so none of them would have been queried: the queried
      // samples, and so the verdict, are those of evaluating every sample. The bound falls
      // with j, so the last one's is the run's least and the test at `last` (exact, the same
      // expression) covers the run.
      const double reach =
          rate > 0.0 && h > 0.0
              ? std::floor((base_t + (base_d - margin_bound - params.drone_radius) / rate - t0) / h)
              : static_cast<double>(samples);
      int last = static_cast<int>(std::max<double>(k, std::min<double>(samples, reach)));
      while (last > k && !(d_skip(last) - margin_bound >= params.drone_radius)) --last;
      c.samples += last - k + 1;
      c.min_clearance = std::min(c.min_clearance, d_skip(last));
      if (d_skip(last) - margin_bound < c.certified_clearance) {
        c.certified_clearance = d_skip(last) - margin_bound;
        c.worst_time = t0 + h * last;
      }
      k = last;
      continue;
    }
    const double t = t0 + h * k;
    const Eigen::Vector3d p = trajectory.position(t);
    const double speed = trajectory.velocity(t).norm();
    const double margin = 0.5 * h * (speed + h * c.max_acceleration);
    double d, d_bound;
    if constexpr (is_time_aware_field_v<Field, double>) {
      const double t_field = params.start_time + t;
      d = field_distance_at<double>(field, p, t_field);
      d_bound = field_lower_bound<double>(field, p, t_field - 0.5 * h, t_field + 0.5 * h);
      if (!std::isfinite(d_bound)) d = d_bound;
    } else {
      d = anchor_d - params.lipschitz * (p - anchor).norm();
      // With a speed limit every sample is queried: v_limit needs d itself, not a bound.
      if (!(params.lipschitz > 0.0 && !params.speed_limit && d - margin >= params.drone_radius)) {
        d = field(p, nullptr);
        anchor = p;
        anchor_d = d;
      }
      d_bound = d;
      base_t = t;
      base_d = d;
    }
    ++c.samples;
    if (!std::isfinite(d) || !std::isfinite(speed)) {
      c.non_finite = true;
      return c;
    }
    c.min_clearance = std::min(c.min_clearance, d);
    if (d_bound - margin < c.certified_clearance) {
      c.certified_clearance = d_bound - margin;
      c.worst_time = t;
    }
    c.max_speed = std::max(c.max_speed, speed);
    if (params.speed_limit) detail::check_speed_limit(*params.speed_limit, params, t, d, speed, c);
  }
  c.collision_free = c.certified_clearance >= params.drone_radius;
  c.within_limits = c.max_speed <= params.v_max * (1.0 + params.limit_tolerance) &&
                    c.max_acceleration <= params.a_max * (1.0 + params.limit_tolerance);
  return c;
}

}  // namespace understory
