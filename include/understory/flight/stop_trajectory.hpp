#pragma once
// The stop: a trajectory that leaves a given state with exact continuity (p, v, a) and brakes
// along the path the drone was following until it is at rest (the FASTER idea: Tordesillas
// et al., "FASTER: Fast and Safe Trajectory Planner", 2019, keeps a safe trajectory that ends
// at rest in known-free space at every instant). FlightManager accepts a plan only together
// with a stop that check_trajectory() verified against the current field, and flies it
// whenever a plan fails, comes late or the committed trajectory meets a new obstacle.
//
// Construction (docs/flight.md, "The stop"): from the start speed v0 and tangential
// acceleration a0, a braking profile s(t) whose acceleration moves at a bounded jerk to -D and
// back to 0 at rest (detail::BrakingProfile, in closed form) is sampled one point per knot spacing
// h along the path by arc length (past the path's end, straight along its last direction of
// motion), then fit_bspline() fits a uniform cubic B-spline to those points with q0..q2 fixed by
// the start state (erratum 1) and EndCondition::stop (v = a = 0 at the end). The fit absorbs the
// start acceleration (the drone may be speeding up when it has to brake); check_trajectory() then
// verifies clearance and |a| <= max_acceleration. A stop that fails its check is retried with a
// harder (collision) or softer (limits) deceleration within [min_deceleration, max_deceleration];
// if every deceleration leaves free space, each is tried once more with its targets moved away from
// the obstacle along the distance gradient (detail::push_clear; from rest inside the drone radius
// this backs the drone out).
//
// Thread safety: make_stop_trajectory() is a pure function; its working memory is per thread
// (detail::StopBuffers), so calls on several threads at once are safe.

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "understory/bspline/fitting.hpp"
#include "understory/core/status.hpp"
#include "understory/flight/timed_trajectory.hpp"
#include "understory/planner/check_trajectory.hpp"

namespace understory {

struct StopParams {
  /// m/s^2, braking deceleration of the first attempt: the planner's a_max, so that a stop
  /// after a failed or late plan is as gentle as the plans and a plan from it starts within
  /// the planner's limits.
  double deceleration = 2.0;
  double min_deceleration = 1.0;  ///< m/s^2, the softest retry (limits failed)
  /// m/s^2, the hardest retry (clearance failed): an emergency stop may use more of what the
  /// vehicle can do than the planner's comfort limit. From 3 m/s it stops in about 1.2 m.
  double max_deceleration = 5.0;
  /// m/s^2, the acceleration bound the stop is checked against (the fit rounds the profile's
  /// corners: its peak |a| lies above the nominal deceleration). Must be within what the
  /// vehicle can fly: the simulated tracker's limit is 6 m/s^2.
  double max_acceleration = 6.0;
  /// m/s^3, how fast the braking profile moves its acceleration (from the start's tangential
  /// acceleration to -deceleration, and back to 0 at rest): a step would make the fit
  /// overshoot |a|. From 3 m/s, accelerating at 2 m/s^2, it stops in about 1.3 m.
  double jerk = 50.0;
  double knot_spacing = 0.1;  ///< s, h of the stop's B-spline (at most; shorter for short stops)
  int attempts = 4;           ///< fits tried at most (2, 3.75, 5 m/s^2 by default, then stop)
  /// Passes of the repair of a stop that leaves free space (detail::push_clear: its targets
  /// moved along the distance gradient, away from the obstacle); 0: no repair. Each failing
  /// attempt is tried once more repaired.
  int repair_passes = 4;
  /// m, the repair moves the targets to at least the drone radius plus this: room for the
  /// fit's rounding and the check's certification margin between samples.
  double repair_margin = 0.05;
  /// m, 0 (the default): off. When > 0, a stop is sought that keeps this much clearance
  /// beyond the drone radius: room for the map's boundary to move towards a held stop (an
  /// occupancy map can turn a voxel it observed free into an obstacle after a few noisy hits,
  /// moving a trunk's surface by a voxel; docs/flight.md, "What the guarantee covers"). The
  /// attempts are checked against drone radius + preferred_margin (one check gives both
  /// verdicts: below that every sample is evaluated and queried); one that clears only the
  /// drone radius is kept and the attempts go on harder; if none keeps the margin, the first
  /// that cleared the radius is returned: the stop made with 0, bit for bit. The repair stays
  /// at the drone radius. A held stop is then often a harder one (from 3 m/s, 3.75 instead of
  /// 2 m/s^2) beside trunks, and a cycle may need up to `attempts` fits instead of one.
  double preferred_margin = 0.0;
};

/// success, invalid_parameters or non_finite_input; Status::field_non_finite when the check
/// met NaN; unsafe_after_retries (clearance) or infeasible_limits (|a|) when every attempt
/// failed its check. The last attempt's trajectory and check are returned in every case
/// with a trajectory, so that a caller without a verified stop can still brake.
struct StopResult {
  Status status = Status::invalid_parameters;
  std::string message;
  TimedTrajectory trajectory;  ///< starts at the branch time, ends at rest
  TrajectoryCheck check;       ///< of `trajectory` against the field
  double deceleration = 0.0;   ///< m/s^2, of the returned attempt
  explicit operator bool() const { return status == Status::success; }
};

/// Empty when usable, else what to change.
inline std::string check_stop_params(const StopParams& p) {
  if (!std::isfinite(p.deceleration) || !std::isfinite(p.min_deceleration) ||
      !std::isfinite(p.max_deceleration) || !std::isfinite(p.max_acceleration) ||
      !std::isfinite(p.knot_spacing) || !std::isfinite(p.jerk) || !std::isfinite(p.repair_margin) ||
      !std::isfinite(p.preferred_margin))
    return "a stop parameter is NaN or inf";
  if (!(p.min_deceleration > 0) || !(p.min_deceleration <= p.deceleration) ||
      !(p.deceleration <= p.max_deceleration) || !(p.max_deceleration <= p.max_acceleration))
    return "need 0 < min_deceleration <= deceleration <= max_deceleration <= max_acceleration";
  if (!(p.knot_spacing > 0) || !(p.jerk > 0)) return "need stop knot_spacing > 0 s, jerk > 0";
  if (p.attempts < 1) return "stop attempts must be >= 1";
  if (p.repair_passes < 0 || p.repair_passes > 100 || !(p.repair_margin >= 0))
    return "need 0 <= stop repair_passes <= 100 and repair_margin >= 0 m";
  if (!(p.preferred_margin >= 0)) return "need stop preferred_margin >= 0 m";
  return {};
}

namespace detail {
/// Points along a path by arc length: built from `along` (sampled from t_branch towards its
/// end, lazily: only as far as at() has been asked for), then straight on along its last
/// direction of motion (or the start's).
class ArcLengthPath {
 public:
  /// `points` and `lengths` are its storage (cleared here).
  ArcLengthPath(const State<double>& start, const TimedTrajectory* along, double t_branch,
                double max_length, std::vector<Eigen::Vector3d>& points,
                std::vector<double>& lengths)
      : along_(along && along->valid() && t_branch < along->end_time() ? along : nullptr),
        t_(t_branch),
        max_length_(max_length),
        points_(points),
        lengths_(lengths) {
    points_.clear();
    lengths_.clear();
    points_.push_back(start.position);
    lengths_.push_back(0.0);
    direction_ = start.velocity.norm() > 1e-9 ? Eigen::Vector3d(start.velocity.normalized())
                                              : Eigen::Vector3d::Zero();
  }
  Eigen::Vector3d at(double s) const {
    while (along_ && s >= lengths_.back()) extend();
    if (s >= lengths_.back()) return points_.back() + (s - lengths_.back()) * direction_;
    const auto it = std::upper_bound(lengths_.begin(), lengths_.end(), s);
    const std::size_t j = static_cast<std::size_t>(it - lengths_.begin());  // lengths_[j] > s
    const double w = (s - lengths_[j - 1]) / (lengths_[j] - lengths_[j - 1]);
    return (1.0 - w) * points_[j - 1] + w * points_[j];
  }

 private:
  /// One more chord of `along`, 20 ms on: 4 cm at 2 m/s, where a plan's curvature radius
  /// (>= 1 m) makes the chord's arc-length error below 0.1 mm. Ends the sampling at the
  /// trajectory's end, past max_length, or where `along` turns back: a stop's fit overshoots
  /// its rest point by millimetres and returns, and a path that went on along that last chord
  /// sent a longer stop braking along it backwards, through the start (the path ends before
  /// the turn instead, and goes on straight in the direction of motion).
  void extend() const {
    constexpr double step = 0.02;  // s
    const double end = along_->end_time();
    t_ = std::min(t_ + step, end);
    const Eigen::Vector3d p = along_->spline.position(t_ - along_->start_time);
    const double ds = (p - points_.back()).norm();
    if (ds > 1e-12) {
      if ((p - points_.back()).dot(direction_) < 0.0) {
        along_ = nullptr;
        return;
      }
      direction_ = (p - points_.back()) / ds;
      points_.push_back(p);
      lengths_.push_back(lengths_.back() + ds);
    }
    if (t_ >= end || lengths_.back() >= max_length_) along_ = nullptr;
  }

  // Grown by at(): mutable (an ArcLengthPath is used by one thread, make_stop_trajectory's).
  mutable const TimedTrajectory* along_;
  mutable double t_;  ///< s, caller's clock: the last time sampled
  double max_length_;
  std::vector<Eigen::Vector3d>& points_;
  std::vector<double>& lengths_;
  mutable Eigen::Vector3d direction_;
};

/// The braking profile along the path: arc length s(t) (m) from the start speed v0 (m/s)
/// and tangential acceleration a0 (m/s^2) to rest, the acceleration moving at |jerk| toward
/// -deceleration and, once the speed left is what a ramp back to 0 takes (a^2 / (2 jerk)),
/// back to 0 (a start acceleration below -deceleration is taken as -deceleration, unless the
/// ramp back must begin at once). Piecewise constant jerk, integrated in closed form: at most
/// three phases (jerk -J, jerk 0 at -deceleration, jerk +J), their switching times exact, so
/// the duration and the arc length at any time cost a few operations (the profile used to be
/// integrated per 5 ms step, twice: once for the duration, once for the knots).
class BrakingProfile {
 public:
  /// Longest profile (s): a stop from an absurd speed is cut here (the fit still ends at rest).
  static constexpr double kMaxDuration = 100.0;

  BrakingProfile(double v0, double a0, double deceleration, double jerk) {
    if (!(v0 > 0.0)) return;  // at rest: no phase, duration 0
    const double J = jerk, D = deceleration;
    double t = 0.0, s = 0.0, v = v0, a = a0;
    auto ending = [&](double v_, double a_) { return a_ < 0.0 && v_ <= a_ * a_ / (2.0 * J); };
    auto push = [&](double duration, double j) {
      phases_[count_++] = Phase{t, s, v, a, j};
      s += v * duration + a * duration * duration / 2.0 + j * duration * duration * duration / 6.0;
      v += a * duration + j * duration * duration / 2.0;
      a += j * duration;
      t += duration;
    };
    // At the start already below the ramp's speed: the ramp from there until at rest (the
    // acceleration does not reach 0). Otherwise the ramp starts at v = a^2 / (2 J) exactly.
    const bool late = ending(v, a);
    if (!late) a = std::max(a, -D);  // braking harder than D already: at D from the start
    if (!late && a > -D) {
      // Jerk -J until the acceleration is -D, or until the ramp back to 0 must begin: v(t) =
      // a(t)^2 / (2 J) at the larger root of v0 - a0^2 / (2J) + 2 a0 t - J t^2.
      const double to_floor = (a + D) / J;
      const double to_ending = (a + std::sqrt(a * a / 2.0 + J * v)) / J;
      push(std::max(0.0, std::min(to_floor, to_ending)), -J);
      if (to_floor < to_ending) a = -D;  // exactly at the floor (not off by rounding)
    }
    if (!late && a <= -D) push(std::max(0.0, (v - a * a / (2.0 * J)) / D), 0.0);  // at -D
    // Jerk +J until at rest: from the ramp's speed -a / J, where the acceleration reaches 0
    // too; from below it the smaller root of v + a t + J t^2 / 2 = 0.
    if (a < 0.0) {
      const double disc = std::max(0.0, a * a - 2.0 * J * std::max(v, 0.0));
      push(late ? std::max(0.0, (-a - std::sqrt(disc)) / J) : -a / J, J);
    }
    duration_ = std::min(t, kMaxDuration);
  }
  double duration() const { return duration_; }  ///< s, to rest
  /// Arc length (m) at time t (s) from the start; the rest point's after the duration.
  double at(double t) const {
    if (!(t < duration_) || count_ == 0) return count_ == 0 ? 0.0 : length_at(duration_);
    return length_at(std::max(t, 0.0));
  }

 private:
  struct Phase {
    double t, s, v, a, j;  ///< start time (s) and state (m, m/s, m/s^2), jerk (m/s^3)
  };
  double length_at(double t) const {
    int k = count_ - 1;
    while (k > 0 && t < phases_[k].t) --k;
    const Phase& p = phases_[k];
    const double dt = t - p.t;
    return std::max(0.0, p.s + p.v * dt + p.a * dt * dt / 2.0 + p.j * dt * dt * dt / 6.0);
  }
  std::array<Phase, 3> phases_{};
  int count_ = 0;
  double duration_ = 0.0;
};

/// The working memory of one make_stop_trajectory() call, kept per thread so that a stop
/// allocates only its trajectory once the buffers have grown (the manager builds one or two
/// stops every cycle).
struct StopBuffers {
  std::vector<Eigen::Vector3d> path_points;
  std::vector<double> path_lengths;
  std::vector<Eigen::Vector3d> points;      ///< the fit's targets, one per knot
  std::vector<double> s_at;                 ///< m, the braking profile's arc length at the knots
  std::vector<std::array<double, 4>> band;  ///< the fit's normal matrix (while factorising)
  std::vector<Eigen::Vector3d> rhs;
  /// The Cholesky factor of the fit's normal matrix for `factor_targets` targets (empty: none
  /// yet). The normal matrix depends on the number of targets only (the rows' coefficients
  /// are constants; h and the targets enter the right-hand side), so consecutive stops with
  /// as many knots reuse it: the same factor, bit for bit, as computing it again.
  std::vector<std::array<double, 4>> low;
  Eigen::Index factor_targets = -1;
};

/// The stop's fit targets: one point per knot along the path, by the braking profile's arc
/// length; returns the knot spacing h (s).
inline double stop_points(const State<double>& start, const ArcLengthPath& path,
                          double deceleration, const StopParams& params,
                          std::vector<Eigen::Vector3d>& points, std::vector<double>& s_at) {
  const double v0 = start.velocity.norm();
  const double a0 = v0 > 1e-9 ? start.acceleration.dot(start.velocity) / v0 : 0.0;
  const BrakingProfile profile(v0 > 1e-9 ? v0 : 0.0, a0, deceleration, params.jerk);
  const double t_stop = profile.duration();
  const int intervals =
      std::max(3, static_cast<int>(std::ceil(t_stop / params.knot_spacing - 1e-9)));
  const double h = std::max(t_stop, 3.0 * params.knot_spacing) / intervals;
  s_at.resize(static_cast<std::size_t>(intervals) + 1);
  points.resize(s_at.size());
  for (std::size_t k = 0; k < s_at.size(); ++k) {
    s_at[k] = profile.at(h * static_cast<double>(k));
    points[k] = path.at(s_at[k]);
  }
  return h;
}

/// The least-squares fit of fit_bspline(points, start, h, EndCondition::stop) (its rows: knot
/// positions, jerk regularisation w = 1e-4), solved by a banded Cholesky factorisation of the
/// normal equations instead of a sparse QR: with both ends pinned (q0..q2 by the start state,
/// the last three at the rest point) the knot rows (1, 4, 1) / 6 are diagonally dominant, so
/// their singular values lie in [1/3, 1] and the normal equations have a condition number of
/// at most ~9 (the free-end fit is the ill-conditioned one that needs QR). The normal matrix
/// has half-bandwidth 3 (a jerk row spans four control points). Same solution up to rounding
/// (tests/flight: within 1e-9 m of fit_bspline's), at a fraction of the cost.
inline TimedTrajectory fit_stop(const std::vector<Eigen::Vector3d>& points,
                                const State<double>& start, double h, double t_branch,
                                Status& status, StopBuffers& buffers) {
  const Eigen::Index m = static_cast<Eigen::Index>(points.size());
  if (m < 4 || !(h > 0.0)) {
    status = Status::invalid_parameters;
    return {};
  }
  const Eigen::Index n = m + 2;
  ControlPoints<double, 3> q(3, n);
  q.leftCols(3) = initial_control_points(start, h);
  for (Eigen::Index j = n - 3; j < n; ++j) q.col(j) = points.back();
  const Eigen::Index unknowns = n - 6;  // q3 .. q_{n-4}
  if (unknowns > 0) {
    const auto u = static_cast<std::size_t>(unknowns);
    const double knot_c[3] = {1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0};
    const double sqrt_w = std::sqrt(FitOptions<double>{}.jerk_regularization);
    const double jerk_c[4] = {-sqrt_w, 3.0 * sqrt_w, -3.0 * sqrt_w, sqrt_w};
    // L(i, i - d) stored in low[i][d] (Cholesky N = L L^T); N(j, i) for j < i is band[j][i - j].
    std::vector<std::array<double, 4>>& low = buffers.low;
    if (buffers.factor_targets != m) {
      // band[i][d] = N(i, i + d), d = 0..3: the sum over the rows of c(i) c(i + d).
      std::vector<std::array<double, 4>>& band = buffers.band;
      band.assign(u, std::array<double, 4>{0.0, 0.0, 0.0, 0.0});
      auto add_row = [&](Eigen::Index first, const double* c, int count) {
        for (int l1 = 0; l1 < count; ++l1) {
          const Eigen::Index j1 = first + l1 - 3;
          if (j1 < 0 || j1 >= unknowns) continue;
          for (int l2 = l1; l2 < count; ++l2) {
            const Eigen::Index j2 = first + l2 - 3;
            if (j2 >= unknowns) break;
            band[static_cast<std::size_t>(j1)][static_cast<std::size_t>(l2 - l1)] += c[l1] * c[l2];
          }
        }
      };
      for (Eigen::Index k = 1; k < m; ++k) add_row(k, knot_c, 3);
      for (Eigen::Index i = 0; i + 3 < n; ++i) add_row(i, jerk_c, 4);
      low.assign(u, std::array<double, 4>{0.0, 0.0, 0.0, 0.0});
      buffers.factor_targets = -1;  // until the factorisation below succeeds
      for (std::size_t i = 0; i < u; ++i) {
        for (std::size_t d = std::min<std::size_t>(3, i); d >= 1; --d) {
          const std::size_t j = i - d;
          double sum = band[j][d];
          for (std::size_t k = (i >= 3 ? i - 3 : 0); k < j; ++k)
            sum -= low[i][i - k] * low[j][j - k];
          low[i][d] = sum / low[j][0];
        }
        double diag = band[i][0];
        for (std::size_t k = (i >= 3 ? i - 3 : 0); k < i; ++k)
          diag -= low[i][i - k] * low[i][i - k];
        if (!(diag > 0.0) || !std::isfinite(diag)) {
          status = Status::invalid_parameters;
          return {};
        }
        low[i][0] = std::sqrt(diag);
      }
      buffers.factor_targets = m;
    }
    // The right-hand side A^T (target - the fixed control points' part), row by row.
    std::vector<Eigen::Vector3d>& rhs = buffers.rhs;
    rhs.assign(u, Eigen::Vector3d::Zero());
    auto add_rhs = [&](Eigen::Index first, const double* c, int count, Eigen::Vector3d target) {
      for (int l = 0; l < count; ++l) {
        const Eigen::Index j = first + l;
        if (j < 3 || j >= n - 3) target -= c[l] * q.col(j);
      }
      for (int l1 = 0; l1 < count; ++l1) {
        const Eigen::Index j1 = first + l1 - 3;
        if (j1 < 0 || j1 >= unknowns) continue;
        rhs[static_cast<std::size_t>(j1)] += c[l1] * target;
      }
    };
    for (Eigen::Index k = 1; k < m; ++k) add_rhs(k, knot_c, 3, points[static_cast<std::size_t>(k)]);
    for (Eigen::Index i = 0; i + 3 < n; ++i) add_rhs(i, jerk_c, 4, Eigen::Vector3d::Zero());
    for (std::size_t i = 0; i < u; ++i) {  // L y = rhs
      Eigen::Vector3d y = rhs[i];
      for (std::size_t d = 1; d <= std::min<std::size_t>(3, i); ++d) y -= low[i][d] * rhs[i - d];
      rhs[i] = y / low[i][0];
    }
    for (std::size_t i = u; i-- > 0;) {  // L^T x = y
      Eigen::Vector3d x = rhs[i];
      for (std::size_t d = 1; d <= 3 && i + d < u; ++d) x -= low[i + d][d] * rhs[i + d];
      rhs[i] = x / low[i][0];
      q.col(static_cast<Eigen::Index>(i) + 3) = rhs[i];
    }
  }
  if (!q.allFinite()) {
    status = Status::non_finite_input;
    return {};
  }
  status = Status::success;
  return TimedTrajectory{UniformBSpline<double, 3>(std::move(q), h), t_branch};
}

/// C1 smoothstep 3x^2 - 2x^3 on [0, 1] (peak second derivative 6).
inline double smoothstep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

/// Knots a smoothstep move of delta (m) needs at `acceleration` (m/s^2) with knot spacing h
/// (s): 6 delta / (L h)^2 <= acceleration (the smoothstep's peak second derivative is 6).
inline std::size_t ramp_knots(double delta, double acceleration, double h) {
  return static_cast<std::size_t>(std::ceil(std::sqrt(6.0 * delta / acceleration) / h - 1e-9));
}

/// The repair of a stop that leaves free space (StopParams::repair_passes). A target k >= 1
/// with d < clearance is repairable when a smooth move of its deficit delta = clearance - d
/// fits in k knots at `acceleration` (ramp_knots(delta) <= k); earlier ones cannot be moved
/// away in time (harder braking is the remedy there). Each pass takes the repairable target
/// with the largest deficit and moves target j by delta * smoothstep(j / k) along the
/// field's gradient n at target k: all of the stop from k on moves by delta, the part before
/// it ramps in. Later passes look only from the last k on (the ramp is the check's to judge),
/// for obstacles met by the moved part. At speed this swerves the stop away from an obstacle beside
/// the path; from a start inside the clearance (at rest, every target at the start) it backs the
/// drone out along the gradient: targets at rest are appended first so that the move fits. Returns
/// false when nothing moved.
template <typename Field>
bool push_clear(const Field& field, std::vector<Eigen::Vector3d>& points, double h, double t_branch,
                double clearance, double acceleration, int passes) {
  bool moved = false;
  std::size_t from = 1;  // later passes: only the part that moved in full (not the ramp)
  for (int pass = 0; pass < passes; ++pass) {
    // The rest point: room for its move (the stop end pins the last three control points at
    // the last target, so three targets stay at rest after the ramp).
    const double end_d =
        field_distance_at<double>(field, points.back(), t_branch + h * (points.size() - 1));
    if (!std::isfinite(end_d)) return moved;
    if (end_d < clearance) {
      const std::size_t need = ramp_knots(clearance - end_d, acceleration, h) + 3;
      while (points.size() < need + 1) points.push_back(points.back());
    }
    std::size_t worst = 0;
    double worst_delta = 0.0;
    Eigen::Vector3d worst_g = Eigen::Vector3d::Zero();
    for (std::size_t k = from; k < points.size(); ++k) {
      Eigen::Vector3d g;
      const double d = field_distance_at<double>(field, points[k], t_branch + h * k, &g);
      if (!std::isfinite(d) || !g.allFinite()) return moved;
      const double delta = clearance - d;
      if (delta > worst_delta && ramp_knots(delta, acceleration, h) <= k && g.norm() > 1e-6) {
        worst = k;
        worst_delta = delta;
        worst_g = g;
      }
    }
    if (worst == 0) return moved;
    from = worst;
    const Eigen::Vector3d n = worst_g.normalized();
    for (std::size_t j = 1; j < points.size(); ++j)
      points[j] +=
          worst_delta * smoothstep(static_cast<double>(j) / static_cast<double>(worst)) * n;
    moved = true;
  }
  return moved;
}
}  // namespace detail

/// The stop leaving `start` at time t_branch (s, caller's clock) and braking along `along`
/// (the trajectory the drone is on; nullptr: straight along start.velocity), checked against
/// `field` with `check` (its a_max is replaced by params.max_acceleration and its v_max by
/// max(check.v_max, |start.velocity|); start_time and the window are set here).
template <typename Field>
StopResult make_stop_trajectory(const Field& field, const State<double>& start,
                                const TimedTrajectory* along, double t_branch,
                                const StopParams& params, TrajectoryCheckParams check) {
  StopResult r;
  if (std::string why = check_stop_params(params); !why.empty()) {
    r.status = why.rfind("a stop parameter is NaN", 0) == 0 ? Status::non_finite_input
                                                            : Status::invalid_parameters;
    r.message = why;
    return r;
  }
  if (!start.position.allFinite() || !start.velocity.allFinite() ||
      !start.acceleration.allFinite() || !std::isfinite(t_branch)) {
    r.status = Status::non_finite_input;
    r.message = "the stop's start state or branch time is NaN or inf";
    return r;
  }
  const double v0 = start.velocity.norm();
  check.a_max = params.max_acceleration;
  check.v_max = std::max(check.v_max, v0);
  check.start_time = t_branch;
  check.t_begin = 0.0;
  check.t_end = std::numeric_limits<double>::infinity();
  thread_local detail::StopBuffers buffers;
  const detail::ArcLengthPath path(
      start, along, t_branch,
      v0 * v0 / (2.0 * params.min_deceleration) +
          v0 * (params.max_acceleration + params.deceleration) / params.jerk + 1.0,
      buffers.path_points, buffers.path_lengths);
  double deceleration = params.deceleration;
  std::vector<Eigen::Vector3d>& points = buffers.points;  // the fit's targets, one per knot
  std::vector<double>& s_at = buffers.s_at;
  // Of the attempts that fail their check, the one returned: within the limits if any is (the
  // vehicle can fly it), then the largest certified clearance, then, among clearances within
  // kTie (from a start inside the drone radius every attempt has about the start's), the
  // largest distance at rest.
  StopResult best;
  double best_end = -std::numeric_limits<double>::infinity();
  constexpr double kTie = 0.01;  // m: certified clearances this close count as equal
  auto consider = [&](StopResult& candidate) {
    const double end = field_distance_at<double>(
        field, candidate.trajectory.at(candidate.trajectory.end_time()).position,
        candidate.trajectory.end_time());
    const double c = candidate.check.certified_clearance, b = best.check.certified_clearance;
    const bool flyable = candidate.check.within_limits, best_flyable = best.check.within_limits;
    if (!best.trajectory.valid() || (flyable && !best_flyable) ||
        (flyable == best_flyable && (c > b + kTie || (c >= b - kTie && end > best_end)))) {
      best_end = end;
      best = candidate;
    }
  };
  // StopParams::preferred_margin: the plain attempts are checked against the radius plus the
  // margin; `fallback` keeps the first that cleared the radius only.
  const double radius = check.drone_radius;
  const bool prefer = params.preferred_margin > 0.0;
  TrajectoryCheckParams check_margin = check;
  check_margin.drone_radius = radius + params.preferred_margin;
  StopResult fallback;
  bool margin_only = false;  // the last attempt cleared the radius, not the margin
  // One attempt: fit the targets, check; true when the stop verified (r holds it).
  auto attempt_with = [&](double h, bool repaired, const TrajectoryCheckParams& with) -> bool {
    margin_only = false;
    Status fit_status;
    r.trajectory = detail::fit_stop(points, start, h, t_branch, fit_status, buffers);
    r.deceleration = deceleration;
    if (fit_status != Status::success) {
      r.status = fit_status;
      r.message = std::string("the stop's fit failed: ") + to_string(fit_status);
      return true;
    }
    r.check = check_trajectory(field, r.trajectory.spline, with);
    if (!r.check.passed() && with.drone_radius != radius) {
      // Against the radius, from the same check: every sample below radius + margin was
      // evaluated and queried, so the least certified clearance is exact below it.
      r.check.collision_free = r.check.certified_clearance >= radius;
      if (r.check.passed()) {
        margin_only = true;
        if (!fallback.trajectory.valid()) {
          fallback = std::move(r);
          fallback.status = Status::success;
          fallback.message = "ok (without the preferred margin: none kept it)";
        }
        r.status = Status::unsafe_after_retries;
        return false;
      }
    }
    if (r.check.passed()) {
      r.status = Status::success;
      r.message = repaired ? "ok (moved away from the obstacle along the distance gradient)" : "ok";
      return true;
    }
    if (r.check.non_finite) {
      r.status = Status::field_non_finite;
      r.message = "the distance field returned NaN or inf along the stop";
      return true;
    }
    if (r.check.collision_free) {
      r.status = Status::infeasible_limits;
      r.message = "the stop's |a| " + std::to_string(r.check.max_acceleration) +
                  " m/s^2 exceeds max_acceleration";
    } else {
      r.status = Status::unsafe_after_retries;
      r.message = "the stop at " + std::to_string(deceleration) + " m/s^2 leaves free space";
    }
    consider(r);
    return false;
  };
  // Braking along the path, harder (clearance failed) or softer (limits failed); then, if
  // every one left free space, the same decelerations repaired (detail::push_clear).
  std::vector<double> collided;  // m/s^2, decelerations whose stop left free space
  for (int attempt = 0; attempt < params.attempts; ++attempt) {
    const double h = detail::stop_points(start, path, deceleration, params, points, s_at);
    if (attempt_with(h, false, prefer ? check_margin : check)) return r;
    if (r.status == Status::unsafe_after_retries) {
      if (!margin_only) collided.push_back(deceleration);
      if (deceleration >= params.max_deceleration) break;
      deceleration =
          std::min(params.max_deceleration, 0.5 * (deceleration + params.max_deceleration) + 0.25);
    } else {
      if (deceleration <= params.min_deceleration) break;
      deceleration = std::max(params.min_deceleration, 0.8 * deceleration);
    }
  }
  if (fallback.trajectory.valid()) return fallback;
  if (params.repair_passes > 0) {
    for (const double a : collided) {
      deceleration = a;
      const double h = detail::stop_points(start, path, deceleration, params, points, s_at);
      if (!detail::push_clear(field, points, h, t_branch, check.drone_radius + params.repair_margin,
                              deceleration, params.repair_passes))
        break;  // nothing to move: the same for every deceleration
      if (attempt_with(h, true, check)) return r;
    }
  }
  return best.trajectory.valid() ? best : r;
}

}  // namespace understory
