#pragma once
// Speed term J_e (paper 3.2; EVA-planner's speed-adaptation term moved to B-spline knots):
//   J_e = sum_{i=3}^{n-2} eta(beta_i) F_c(d_i, d_thr0) (s_i - v_thr)^2,
//   p_i = (q_{i-1} + 4 q_i + q_{i+1}) / 6,  v_i = (q_{i+1} - q_{i-1}) / (2 dt),
//   d_i = d(p_i),  g_i = grad d(p_i),  beta_i = direction_cosine(v_i, g_i),
//   s_i = sqrt(|v_i|^2 + eps^2)  (eps = 1e-6 m/s, so the term is smooth at v = 0).
// Gradient (erratum 5: beta depends on g, so on the Hessian H of d):
//   dJ/dv_i = eta' F S dbeta/dv + eta F 2 (s - v_thr) v / s,
//   dJ/dp_i = eta' F S H dbeta/dg + eta S F' g,       with S = (s - v_thr)^2,
// then dp_i/dq_{i-1,i,i+1} = (1, 4, 1) / 6 and dv_i/dq_{i-1,i+1} = -+1 / (2 dt).
// Touches q_2..q_{n-1} through knots 3..n-2. H comes from field_distance_hessian: the
// field's Hessian overload when it has one (one query per knot for d, g and H), else
// central differences of its gradient, only at active knots (d_i <= d_thr0). A time-aware
// field is queried at the knot's time params.start_time + (i - 1) dt (spatial derivatives).

#include <cmath>
#include <limits>

#include "understory/core/types.hpp"
#include "understory/cost/cost_params.hpp"
#include "understory/field/distance_field.hpp"
#include "understory/risk/risk_weight.hpp"

namespace understory {

namespace detail {
/// True iff the field answers the Hessian itself (no finite differences) for the queries
/// the cost makes: at a time for a time-aware field, in space for a static one.
template <typename Field, typename Scalar>
inline constexpr bool has_analytic_hessian_v =
    is_time_aware_field_v<Field, Scalar> ? has_time_hessian_v<Field, Scalar>
                                         : has_hessian_v<Field, Scalar>;

/// d and grad d at p, and the Hessian H when d <= activation (the only knots where J_e
/// needs it). A field with a Hessian overload is asked once for all three; otherwise H is
/// the central-difference fallback of field_distance_hessian, only at active knots.
template <typename Scalar, typename Field>
Scalar distance_with_hessian(const Field& field, const Vector3<Scalar>& p, Scalar activation,
                             Vector3<Scalar>& gradient, Matrix3<Scalar>& hessian) {
  if constexpr (has_hessian_v<Field, Scalar>) {
    (void)activation;
    return field_distance_hessian<Scalar>(field, p, &gradient, &hessian);
  } else {
    const Scalar d = field_distance<Scalar>(field, p, &gradient);
    if (!(d > activation)) field_distance_hessian<Scalar>(field, p, &gradient, &hessian);
    return d;
  }
}

/// distance_with_hessian at time t (s): the same rule through field_distance_hessian_at for
/// a time-aware field; exactly distance_with_hessian for a static one.
template <typename Scalar, typename Field>
Scalar distance_with_hessian_at(const Field& field, const Vector3<Scalar>& p, Scalar t,
                                Scalar activation, Vector3<Scalar>& gradient,
                                Matrix3<Scalar>& hessian) {
  if constexpr (!is_time_aware_field_v<Field, Scalar>) {
    (void)t;
    return distance_with_hessian(field, p, activation, gradient, hessian);
  } else if constexpr (has_time_hessian_v<Field, Scalar>) {
    (void)activation;
    return field_distance_hessian_at<Scalar>(field, p, t, &gradient, &hessian);
  } else {
    const Scalar d = field_distance_at<Scalar>(field, p, t, &gradient);
    if (!(d > activation)) field_distance_hessian_at<Scalar>(field, p, t, &gradient, &hessian);
    return d;
  }
}
}  // namespace detail

template <typename Scalar = double>
class SpeedCost {
 public:
  /// m/s, the smoothing of |v| in s_i (see the header comment).
  static constexpr Scalar kSpeedEpsilon = Scalar(1e-6);

  /// Returns J_e and adds gradient_scale * dJ_e/dq into gradient (3 x n; NaN if the shape
  /// differs). dt: knot spacing (s).
  template <typename Field>
  Scalar evaluate(const Field& field, const ControlPoints<Scalar, 3>& q, Scalar dt,
                  const CostParams<Scalar>& params, ControlPoints<Scalar, 3>& gradient,
                  Scalar gradient_scale = Scalar(1)) const {
    UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar);
    const Eigen::Index n = q.cols();
    if (gradient.cols() != n) return std::numeric_limits<Scalar>::quiet_NaN();
    const detail::FreeRange free = detail::free_range(n, params);
    const detail::KnotScale<Scalar> scale(dt);
    Scalar cost = Scalar(0);
    Vector3<Scalar> g;
    Matrix3<Scalar> h;
    for (Eigen::Index i = 3; i + 1 < n; ++i) {
      const detail::Knot<Scalar> knot = detail::knot_at(q, i, scale);
      const Scalar d = detail::distance_with_hessian_at(
          field, knot.p, detail::knot_field_time(params, i, dt), params.speed_distance, g, h);
      detail::KnotAdjoint<Scalar> adj;
      cost += knot_term(knot, params, d, g, h, gradient_scale, adj);
      detail::scatter_knot(adj, i, scale, free, gradient);
    }
    return cost;
  }

  /// Knot i's term given d, grad d and (when d <= d_thr0) H at p_i; adds its scaled
  /// gradient to the free columns among i-1, i, i+1.
  static Scalar add_knot(const ControlPoints<Scalar, 3>& q, Eigen::Index i, Scalar dt,
                         const CostParams<Scalar>& params, Scalar d, const Vector3<Scalar>& g,
                         const Matrix3<Scalar>& h, const detail::FreeRange& free,
                         ControlPoints<Scalar, 3>& gradient, Scalar gradient_scale) {
    const detail::KnotScale<Scalar> scale(dt);
    detail::KnotAdjoint<Scalar> adj;
    const Scalar value =
        knot_term(detail::knot_at(q, i, scale), params, d, g, h, gradient_scale, adj);
    detail::scatter_knot(adj, i, scale, free, gradient);
    return value;
  }

  /// Knot term on precomputed kinematics: returns eta F_c S and adds gradient_scale times
  /// dJ/dp_i and dJ/dv_i into adj (TotalCost shares the knot, its field query and the
  /// scatter with J_ea and J_d). h is read only when d <= d_thr0.
  UNDERSTORY_COST_INLINE static Scalar knot_term(const detail::Knot<Scalar>& knot,
                                                 const CostParams<Scalar>& params, Scalar d,
                                                 const Vector3<Scalar>& g, const Matrix3<Scalar>& h,
                                                 Scalar gradient_scale,
                                                 detail::KnotAdjoint<Scalar>& adj) {
    Scalar d_penalty;
    const Scalar penalty = detail::threshold_penalty(d, params.speed_distance, &d_penalty);
    if (penalty == Scalar(0)) return Scalar(0);  // inactive: value and gradient are 0
    const Vector3<Scalar>& v = knot.v;
    // direction_cosine (risk_weight.hpp) inlined: its smoothed norm |v|_e with the same
    // epsilon is s itself, so one sqrt serves both, and 1/|v|_e^2 = (1/s)^2 saves divisions.
    constexpr Scalar eps2 = kSpeedEpsilon * kSpeedEpsilon;
    const Scalar s = std::sqrt(v.squaredNorm() + eps2);
    const Scalar inv_s = Scalar(1) / s;
    const Scalar inv_g = Scalar(1) / std::sqrt(g.squaredNorm() + eps2);
    const Scalar inv_norms = inv_s * inv_g;
    const Scalar beta = v.dot(g) * inv_norms;
    const Scalar s_excess = s - params.v_thr;
    const Scalar speed_term = s_excess * s_excess;
    const Scalar eta = risk_weight(beta, params.alpha);
    // risk_weight_derivative's identity, without a second exp.
    const Scalar d_eta = -params.alpha * eta * (Scalar(1) - eta / Scalar(2));
    const Scalar eta_penalty = eta * penalty;

    // dbeta/dv = g / (|v|_e |g|_e) - beta v / |v|_e^2, dbeta/dg symmetric (direction_cosine).
    const Scalar beta_factor = gradient_scale * d_eta * penalty * speed_term;
    const Scalar bv = beta * inv_s * inv_s, bg = beta * inv_g * inv_g;
    adj.d_v +=
        (beta_factor * inv_norms) * g +
        (gradient_scale * (Scalar(2) * eta_penalty * s_excess * inv_s) - beta_factor * bv) * v;
    // H dbeta/dg = inv_norms H v - bg H g: the product is zero exactly when beta_factor is
    // (speed_term = 0, s = v_thr), the only case where H may be skipped.
    if (beta_factor != Scalar(0)) adj.d_p += beta_factor * (h * (inv_norms * v - bg * g));
    adj.d_p += (gradient_scale * eta * speed_term * d_penalty) * g;
    return eta_penalty * speed_term;
  }
};

}  // namespace understory
