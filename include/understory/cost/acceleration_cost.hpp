#pragma once
// Acceleration term J_ea (paper 3.2):
//   J_ea = sum_{i=3}^{n-2} w(d_i) |a_i|^2,  w(d) = F_c(d, d_thr0) / d_f(d)^2,
//   p_i = (q_{i-1} + 4 q_i + q_{i+1}) / 6,  a_i = (q_{i-1} - 2 q_i + q_{i+1}) / dt^2,
// where d_f is the paper's d floored (erratum 6, CostParams::distance_floor f):
//   d_f = d for d >= 2 f,  f + d^2 / (4 f) on [0, 2 f],  f for d <= 0   (C1, >= f).
// Gradient: dw/dd = F'(d) / d_f^2 - 2 F d_f'(d) / d_f^3,
//   dJ/dp_i = dw/dd |a_i|^2 grad d(p_i),  dJ/da_i = 2 w a_i,
// then dp_i/dq_{i-1,i,i+1} = (1, 4, 1) / 6 and da_i/dq_{i-1,i,i+1} = (1, -2, 1) / dt^2.
// Touches q_2..q_{n-1} through knots 3..n-2; one gradient query per knot, at the knot's
// time params.start_time + (i - 1) dt for a time-aware field.

#include <limits>

#include "understory/core/types.hpp"
#include "understory/cost/cost_params.hpp"
#include "understory/field/distance_field.hpp"

namespace understory {

namespace detail {
/// The C1 floor d_f(d) of the header comment; writes d d_f / d d. NaN propagates.
template <typename Scalar>
UNDERSTORY_COST_INLINE Scalar smooth_distance_floor(Scalar d, Scalar floor, Scalar* derivative) {
  if (d >= Scalar(2) * floor) {
    *derivative = Scalar(1);
    return d;
  }
  if (d <= Scalar(0)) {
    *derivative = Scalar(0);
    return floor;
  }
  *derivative = d / (Scalar(2) * floor);
  return floor + d * d / (Scalar(4) * floor);
}
}  // namespace detail

template <typename Scalar = double>
class AccelerationCost {
 public:
  /// Returns J_ea ((m/s^2)^2) and adds gradient_scale * dJ_ea/dq into gradient (3 x n; NaN
  /// if the shape differs). dt: knot spacing (s).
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
    for (Eigen::Index i = 3; i + 1 < n; ++i) {
      const detail::Knot<Scalar> knot = detail::knot_at(q, i, scale);
      const Scalar d =
          field_distance_at<Scalar>(field, knot.p, detail::knot_field_time(params, i, dt), &g);
      detail::KnotAdjoint<Scalar> adj;
      cost += knot_term(knot, params, d, g, gradient_scale, adj);
      detail::scatter_knot(adj, i, scale, free, gradient);
    }
    return cost;
  }

  /// Knot i's term given d and grad d at p_i; adds its scaled gradient to the free columns
  /// among i-1, i, i+1.
  static Scalar add_knot(const ControlPoints<Scalar, 3>& q, Eigen::Index i, Scalar dt,
                         const CostParams<Scalar>& params, Scalar d, const Vector3<Scalar>& g,
                         const detail::FreeRange& free, ControlPoints<Scalar, 3>& gradient,
                         Scalar gradient_scale) {
    const detail::KnotScale<Scalar> scale(dt);
    detail::KnotAdjoint<Scalar> adj;
    const Scalar value = knot_term(detail::knot_at(q, i, scale), params, d, g, gradient_scale, adj);
    detail::scatter_knot(adj, i, scale, free, gradient);
    return value;
  }

  /// Knot term on precomputed kinematics: returns w(d) |a_i|^2 and adds gradient_scale times
  /// dJ/dp_i and dJ/da_i into adj (TotalCost shares the knot with J_e and J_d).
  UNDERSTORY_COST_INLINE static Scalar knot_term(const detail::Knot<Scalar>& knot,
                                                 const CostParams<Scalar>& params, Scalar d,
                                                 const Vector3<Scalar>& g, Scalar gradient_scale,
                                                 detail::KnotAdjoint<Scalar>& adj) {
    Scalar d_penalty;
    const Scalar penalty = detail::threshold_penalty(d, params.speed_distance, &d_penalty);
    if (penalty == Scalar(0)) return Scalar(0);  // inactive: value and gradient are 0
    Scalar d_floor_d;
    const Scalar d_floor = detail::smooth_distance_floor(d, params.distance_floor, &d_floor_d);
    const Scalar inv_f = Scalar(1) / d_floor;
    const Scalar inv_f2 = inv_f * inv_f;
    const Scalar weight = penalty * inv_f2;
    const Scalar d_weight = (d_penalty - Scalar(2) * penalty * inv_f * d_floor_d) * inv_f2;
    const Scalar a2 = knot.a.squaredNorm();
    adj.d_p += (gradient_scale * d_weight * a2) * g;
    adj.d_a += (gradient_scale * Scalar(2) * weight) * knot.a;
    return weight * a2;
  }
};

}  // namespace understory
