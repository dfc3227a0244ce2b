#pragma once
// Dynamic feasibility term J_d (paper 3.2, Fast-Planner's B-spline feasibility), norm form
// on the control points of the derivative splines (convex hull: bounding them bounds v(t), a(t)):
//   V_i = (q_{i+1} - q_i) / dt,                i = 0..n-2   (m/s)
//   A_i = (q_{i+2} - 2 q_{i+1} + q_i) / dt^2,  i = 0..n-3   (m/s^2)
//   J_d = sum_i F_u(V_i, v_max) + sum_i F_u(A_i, a_max),
//   F_u(u, u_max) = (|u| - u_max)^2 if |u| > u_max else 0,
//   dF_u/du = 2 (|u| - u_max) u / |u|   (|u| > u_max > 0, so never at u = 0),
// chained through dV_i/dq_{i+1} = -dV_i/dq_i = 1/dt and dA_i/dq = (1, -2, 1) / dt^2.
// The paper sums the acceleration term to N-1; only n-2 acceleration control points exist.

#include <cmath>
#include <limits>

#include "understory/core/types.hpp"
#include "understory/cost/cost_params.hpp"

namespace understory {

namespace detail {
/// F_u(u, u_max) of the header comment; adds scale * dF_u/du into d_u. |u| is only taken
/// near or above the limit: for |u|^2 <= u_max^2 (1 - 64 eps) the rounded |u| is below u_max
/// (the roundings of |u|^2, u_max^2 and sqrt are each < 1 eps relative), so skipping the sqrt
/// there takes exactly the branch that testing |u| > u_max takes. NaN gives 0, as that test.
template <typename Scalar>
UNDERSTORY_COST_INLINE Scalar limit_penalty(const Vector3<Scalar>& u, Scalar u_max, Scalar scale,
                                            Vector3<Scalar>& d_u) {
  constexpr Scalar kMargin = Scalar(1) - Scalar(64) * std::numeric_limits<Scalar>::epsilon();
  const Scalar u2 = u.squaredNorm();
  if (!(u2 > u_max * u_max * kMargin)) return Scalar(0);
  const Scalar norm = std::sqrt(u2);
  if (!(norm > u_max)) return Scalar(0);
  const Scalar excess = norm - u_max;
  d_u += (scale * Scalar(2) * excess / norm) * u;
  return excess * excess;
}
}  // namespace detail

template <typename Scalar = double>
class FeasibilityCost {
 public:
  /// Returns J_d and adds gradient_scale * dJ_d/dq into gradient (3 x n; NaN if the shape
  /// differs). dt: knot spacing (s).
  Scalar evaluate(const ControlPoints<Scalar, 3>& q, Scalar dt, const CostParams<Scalar>& params,
                  ControlPoints<Scalar, 3>& gradient, Scalar gradient_scale = Scalar(1)) const {
    const Eigen::Index n = q.cols();
    if (gradient.cols() != n) return std::numeric_limits<Scalar>::quiet_NaN();
    const detail::FreeRange free = detail::free_range(n, params);
    const detail::KnotScale<Scalar> scale(dt);
    Scalar cost = velocity_terms(q, scale, params, free, gradient, gradient_scale);
    for (Eigen::Index i = 0; i + 2 < n; ++i) {
      const Vector3<Scalar> a =
          (q.col(i + 2) - Scalar(2) * q.col(i + 1) + q.col(i)) * scale.inv_dt2;
      Vector3<Scalar> d_a = Vector3<Scalar>::Zero();
      cost += detail::limit_penalty(a, params.a_max, gradient_scale * scale.inv_dt2, d_a);
      if (free.contains(i)) gradient.col(i) += d_a;
      if (free.contains(i + 1)) gradient.col(i + 1) -= Scalar(2) * d_a;
      if (free.contains(i + 2)) gradient.col(i + 2) += d_a;
    }
    return cost;
  }

  /// The V_i part of J_d; adds its scaled gradient into the free columns. TotalCost takes
  /// the A_i part at the knots instead, where A_{i-1} = a(t_i) is already computed.
  static Scalar velocity_terms(const ControlPoints<Scalar, 3>& q,
                               const detail::KnotScale<Scalar>& scale,
                               const CostParams<Scalar>& params, const detail::FreeRange& free,
                               ControlPoints<Scalar, 3>& gradient, Scalar gradient_scale) {
    Scalar cost = Scalar(0);
    for (Eigen::Index i = 0; i + 1 < q.cols(); ++i) {
      const Vector3<Scalar> v = (q.col(i + 1) - q.col(i)) * scale.inv_dt;
      Vector3<Scalar> d_v = Vector3<Scalar>::Zero();
      cost += detail::limit_penalty(v, params.v_max, gradient_scale * scale.inv_dt, d_v);
      if (free.contains(i)) gradient.col(i) -= d_v;
      if (free.contains(i + 1)) gradient.col(i + 1) += d_v;
    }
    return cost;
  }
};

}  // namespace understory
