#pragma once
// The clearance-bounded speed limit v_limit(d) (issue 19, docs/speed_limit.md): the fastest
// the drone may fly at distance d (m) from the nearest obstacle surface. Two forms.
//
// profile (the user gives the speeds):
//   v_limit(d) = v_near + (v_far - v_near) s(u),  u = clamp((d - d_near) / (d_far - d_near), 0, 1),
//   s(u) = 10 u^3 - 15 u^4 + 6 u^5  (quintic smoothstep: C2, s' = s'' = 0 at both ends),
// so v_near at or below d_near, v_far (the planner's S_max) at or beyond d_far (l_reduce).
//
// camera (the user gives the camera and the brakes; the limit follows):
//   blur:     a surface point at depth z moving across the view at v_perp sweeps v_perp f / z
//             px/s, so an exposure t_exp smears it by b = v_perp t_exp f / z px. With
//             v_perp <= |v| and z >= d (no surface is nearer than the nearest one) this is at
//             most |v| t_exp f / d, and b <= blur_px holds when
//               |v| <= v_blur(d) = blur_px d / (t_exp f).
//   stopping: reacting after t_r, then braking at a_brake, stops before the surface less the
//             drone radius r when v t_r + v^2 / (2 a_brake) <= d - r, i.e.
//               |v| <= v_stop(d) = a_brake (sqrt(t_r^2 + 2 (d - r) / a_brake) - t_r)  (d > r; 0
//               below).
//   v_limit(d) = smin(smin(v_blur, v_stop), v_cap),  v_cap = the planner's S_max, with the
//   C1 soft minimum smin(x, y) = min(x, y) - (w - |x - y|)^2 / (4 w) for |x - y| < w, else
//   min(x, y) (w = smoothing, m/s). smin <= min, so each bound holds wherever v_limit does;
//   each is at most w / 4 below min, v_limit at most w / 2 below min(v_blur, v_stop, v_cap).
//   v_limit reaches v_cap exactly (derivative 0) at and beyond activation_distance().
//
// Planning margins: the planner aims at
//   v_plan(d) = L (1 - m (1 - L / v_far)),  L = v_limit(d - distance_margin),  m = speed_margin
// (SpeedLimit::planning()): the fraction m below the limit where it is 0, shrinking to nothing
// at v_far, where the planner's v_max limit takes over (a plain (1 - m) L would also slow the
// open stretches). Its post-check accepts |v| <= (1 + tol) v_limit(d); the margins absorb what
// the plan does not see (the tracker's lag, the map's voxel error). v_plan is C1, increasing
// with L, and v_plan' = L' (1 - m + 2 m L / v_far).

#include <algorithm>
#include <cmath>
#include <limits>

namespace understory {

/// How v_limit(d) is given (file comment).
enum class SpeedLimitForm {
  profile,  ///< v_near at or below d_near, S_max at or beyond l_reduce, quintic in between
  camera,   ///< min of the motion-blur and stopping-distance bounds, capped at S_max
};

/// The user's description of the limit; the planner completes it with S_max, l_reduce, the
/// drone radius and a_max (make_speed_limit). Defaults: see each field.
struct SpeedLimitParams {
  SpeedLimitForm form = SpeedLimitForm::profile;
  // ---- profile ----
  double v_near = 0.8;  ///< m/s at or below d_near (the paper's S_min)
  double d_near = 0.5;  ///< m; the A* clearance d_thr1, the closest planned paths pass a trunk
  // ---- camera ----
  /// s, exposure time: 1/500 s, a RealSense D435's global-shutter depth imagers at a short
  /// manual exposure.
  double exposure_s = 1.0 / 500.0;
  /// px, focal length: the D435 depth imager at 848 x 480 with its 87 deg horizontal field of
  /// view, 424 / tan(43.5 deg) = 447 px.
  double focal_px = 447.0;
  double blur_px = 2.0;  ///< px, the largest motion blur allowed
  /// s, reaction time of the stopping bound: a camera frame (1/15 s), a replanning period
  /// (0.1 s) and a plan's latency (PlannerParams::time_budget, 0.05 s) of the simulated
  /// stack, 0.217 s, rounded up to 0.25 s.
  double reaction_s = 0.25;
  /// m/s^2, braking deceleration of the stopping bound; <= 0: the planner's a_max.
  double brake_acceleration = 0.0;
  double smoothing = 0.1;  ///< m/s, w of the soft minimum (v_limit is at most w/2 below the min)
  // ---- planning margins (file comment) ----
  /// m of v_plan (file comment): the plan stays this fraction below v_limit where it is 0,
  /// less as it rises, nothing at S_max (dimensionless, [0, 1)).
  double speed_margin = 0.1;
  double distance_margin = 0.0;  ///< m subtracted from the planner's d before v_limit
  /// m, how much the planner's field may read above the true distance to the nearest surface.
  /// 0 for an exact field (CylinderForest, an analytic world). A voxel map reads distances
  /// between voxel centres: the surface lies anywhere in its occupied voxel (up to half a
  /// voxel diagonal, sqrt(3)/2 res, from the centre) and trilinear interpolation adds up to
  /// as much again, so up to sqrt(3) res over the surface (0.173 m at 0.1 m). Both the plan
  /// and the post-check read v_limit(d - field_error), so the limit holds against the true
  /// surface when the field's error is within it (docs/speed_limit.md).
  double field_error = 0.0;
};

/// v_limit(d) with every parameter resolved (file comment). A plain value type: copy it.
template <typename Scalar = double>
struct SpeedLimit {
  SpeedLimitForm form = SpeedLimitForm::profile;
  Scalar v_near = Scalar(0.8);  ///< m/s (profile)
  Scalar d_near = Scalar(0.5);  ///< m (profile)
  Scalar v_far = Scalar(2.0);   ///< m/s: profile's speed at d_far, camera's cap v_cap
  Scalar d_far = Scalar(1.0);   ///< m (profile)
  Scalar blur_gain = Scalar(2.0 * 500.0 / 447.0);  ///< 1/s: blur_px / (t_exp f)
  Scalar reaction_s = Scalar(0.25);                ///< s (camera)
  Scalar brake_acceleration = Scalar(2.0);         ///< m/s^2 (camera)
  Scalar standoff = Scalar(0.2);                   ///< m, r of the stopping bound (camera)
  Scalar smoothing = Scalar(0.1);                  ///< m/s (camera)
  Scalar margin = Scalar(0);  ///< m of v_plan (file comment, planning()); 0: v_limit itself
  Scalar shift = Scalar(0);   ///< m, the distance margin

  /// The motion-blur bound v_blur(d) (m/s), without margins.
  Scalar blur_speed(Scalar d) const { return blur_gain * std::max(d, Scalar(0)); }
  /// The stopping bound v_stop(d) (m/s), without margins; writes dv/dd.
  Scalar stopping_speed(Scalar d, Scalar* derivative) const {
    const Scalar room = d - standoff;
    if (!(room > Scalar(0))) {
      *derivative = Scalar(0);
      return Scalar(0);
    }
    const Scalar root = std::sqrt(reaction_s * reaction_s + Scalar(2) * room / brake_acceleration);
    *derivative = Scalar(1) / root;
    return brake_acceleration * (root - reaction_s);
  }

  /// m: at and beyond this d (the planner's distance, shift included) v_limit is v_far
  /// exactly and does not depend on d. Cost terms need no field query beyond it.
  Scalar activation_distance() const {
    if (form == SpeedLimitForm::profile) return d_far + shift;
    // smin(x, y) >= min(x, y) - w / 4: min(v_blur, v_stop) >= v_cap + 5 w / 4 puts the inner
    // soft minimum at >= v_cap + w, where the outer one returns v_cap.
    const Scalar v = v_far + Scalar(1.25) * smoothing;
    const Scalar d_blur = v / blur_gain;
    const Scalar d_stop = standoff + v * reaction_s + v * v / (Scalar(2) * brake_acceleration);
    return std::max(d_blur, d_stop) + shift;
  }

  /// v (m/s) at distance d (m); writes dv/dd (1/s). NaN propagates; +inf gives v_far.
  Scalar operator()(Scalar d, Scalar* derivative) const {
    if (d >= activation_distance()) {
      *derivative = Scalar(0);
      return v_far;
    }
    const Scalar x = d - shift;
    Scalar dv;
    const Scalar v = form == SpeedLimitForm::profile ? profile(x, &dv) : camera(x, &dv);
    const Scalar relative = v / v_far;
    *derivative = dv * (Scalar(1) - margin + Scalar(2) * margin * relative);
    return v * (Scalar(1) - margin * (Scalar(1) - relative));
  }
  Scalar operator()(Scalar d) const {
    Scalar unused;
    return (*this)(d, &unused);
  }

  /// This limit with the planning margins of `params` applied (file comment).
  SpeedLimit planning(const SpeedLimitParams& params) const {
    SpeedLimit p = *this;
    p.margin = Scalar(params.speed_margin);
    p.shift = shift + Scalar(params.distance_margin);
    return p;
  }

  /// C1 soft minimum of the file comment; writes d/dx and d/dy.
  static Scalar soft_min(Scalar x, Scalar y, Scalar w, Scalar* dx, Scalar* dy) {
    const Scalar gap = x - y;
    const bool x_lower = gap <= Scalar(0);
    if (!(std::abs(gap) < w)) {  // NaN takes this branch and is returned
      *dx = x_lower ? Scalar(1) : Scalar(0);
      *dy = Scalar(1) - *dx;
      return x_lower ? x : (gap > Scalar(0) ? y : gap);
    }
    // d/dx of min(x, y) - e^2 / (4 w), e = w - |x - y|: the min's share plus
    // e / (2 w) sign(x - y); d/dy the opposite; the two sum to 1.
    const Scalar e = w - std::abs(gap);
    const Scalar push = e / (Scalar(2) * w) * (x_lower ? Scalar(-1) : Scalar(1));
    *dx = (x_lower ? Scalar(1) : Scalar(0)) + push;
    *dy = (x_lower ? Scalar(0) : Scalar(1)) - push;
    return std::min(x, y) - e * e / (Scalar(4) * w);
  }

 private:
  Scalar profile(Scalar d, Scalar* derivative) const {
    const Scalar span = d_far - d_near;
    const Scalar u = std::clamp((d - d_near) / span, Scalar(0), Scalar(1));
    const Scalar u2 = u * u;
    const Scalar s = u2 * u * (Scalar(10) + u * (Scalar(6) * u - Scalar(15)));
    const Scalar ds = Scalar(30) * u2 * (Scalar(1) - u) * (Scalar(1) - u);
    *derivative = (v_far - v_near) * ds / span;
    return v_near + (v_far - v_near) * s;
  }

  Scalar camera(Scalar d, Scalar* derivative) const {
    const Scalar blur = blur_speed(d);
    const Scalar d_blur = d > Scalar(0) ? blur_gain : Scalar(0);
    Scalar d_stop;
    const Scalar stop = stopping_speed(d, &d_stop);
    Scalar a, b;
    const Scalar inner = soft_min(blur, stop, smoothing, &a, &b);
    const Scalar d_inner = a * d_blur + b * d_stop;
    const Scalar outer = soft_min(inner, v_far, smoothing, &a, &b);
    // Where both bounds are within w of 0 (d near the standoff, or 0 with no standoff) the
    // soft minimum dips below 0 by up to w / 4: the limit is 0 there.
    if (outer < Scalar(0)) {
      *derivative = Scalar(0);
      return Scalar(0);
    }
    *derivative = a * d_inner;
    return outer;
  }
};

/// The limit the planner uses: `params` with v_far = s_max (m/s), d_far = l_reduce (m),
/// the stopping bound's standoff = drone_radius (m) and, when params.brake_acceleration <= 0,
/// its deceleration = a_max (m/s^2). No margins (SpeedLimit::planning adds them).
template <typename Scalar = double>
SpeedLimit<Scalar> make_speed_limit(const SpeedLimitParams& params, double s_max, double l_reduce,
                                    double drone_radius, double a_max) {
  SpeedLimit<Scalar> s;
  s.form = params.form;
  s.v_near = Scalar(params.v_near);
  s.d_near = Scalar(params.d_near);
  s.v_far = Scalar(s_max);
  s.d_far = Scalar(l_reduce);
  s.blur_gain = Scalar(params.blur_px / (params.exposure_s * params.focal_px));
  s.reaction_s = Scalar(params.reaction_s);
  s.brake_acceleration =
      Scalar(params.brake_acceleration > 0.0 ? params.brake_acceleration : a_max);
  s.standoff = Scalar(drone_radius);
  s.smoothing = Scalar(params.smoothing);
  return s;
}

/// "" when `params` (with the planner's s_max, l_reduce) describe a usable limit, else
/// what to change. NaN/inf are reported by the caller's finiteness check.
inline const char* speed_limit_problem(const SpeedLimitParams& p, double s_max, double l_reduce) {
  if (!(p.speed_margin >= 0.0 && p.speed_margin < 1.0))
    return "speed_limit.speed_margin must be in [0, 1)";
  if (!(p.distance_margin >= 0.0)) return "speed_limit.distance_margin must be >= 0 m";
  if (!(p.field_error >= 0.0)) return "speed_limit.field_error must be >= 0 m";
  if (p.form == SpeedLimitForm::profile) {
    if (!(p.v_near > 0.0 && p.v_near <= s_max))
      return "speed_limit.v_near must be in (0, s_max] m/s";
    if (!(p.d_near >= 0.0 && p.d_near < l_reduce))
      return "speed_limit.d_near must be in [0, speed_distance) m";
    return "";
  }
  if (!(p.exposure_s > 0.0) || !(p.focal_px > 0.0) || !(p.blur_px > 0.0))
    return "speed_limit: exposure_s, focal_px and blur_px must be > 0";
  if (!(p.reaction_s >= 0.0)) return "speed_limit.reaction_s must be >= 0 s";
  if (!(p.smoothing > 0.0)) return "speed_limit.smoothing must be > 0 m/s";
  return "";
}

}  // namespace understory
