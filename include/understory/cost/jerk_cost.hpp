#pragma once
// Smoothness term J_s (paper 3.2, Fast-Planner's B-spline smoothness):
//   J_s = sum_{i=0}^{n-4} |j_i|^2,  j_i = -q_i + 3 q_{i+1} - 3 q_{i+2} + q_{i+3}  (m),
// and dJ_s/dq_{i+l} += 2 c_l j_i with c = (-1, 3, -3, 1). Every jerk segment counts, so the
// fixed start points shape it too; only free columns receive gradient.
// j_i / dt^3 is the (constant) jerk on segment i, hence squared_jerk_integral below.

#include <limits>

#include "understory/bspline/uniform_bspline.hpp"
#include "understory/core/types.hpp"
#include "understory/cost/cost_params.hpp"

namespace understory {

template <typename Scalar = double>
class JerkCost {
 public:
  /// Returns J_s (m^2) and adds gradient_scale * dJ_s/dq into gradient (3 x n, the shape of
  /// q; NaN if not).
  Scalar evaluate(const ControlPoints<Scalar, 3>& q, const CostParams<Scalar>& params,
                  ControlPoints<Scalar, 3>& gradient, Scalar gradient_scale = Scalar(1)) const {
    const Eigen::Index n = q.cols();
    if (gradient.cols() != n) return std::numeric_limits<Scalar>::quiet_NaN();
    return accumulate(q, detail::free_range(n, params), gradient, gradient_scale);
  }

  /// J_s, adding gradient_scale * dJ_s/dq into the columns in `free` (TotalCost passes all
  /// columns and clears the fixed ones once at the end).
  static Scalar accumulate(const ControlPoints<Scalar, 3>& q, const detail::FreeRange& free,
                           ControlPoints<Scalar, 3>& gradient, Scalar gradient_scale) {
    const Eigen::Index n = q.cols();
    const Scalar c[4] = {Scalar(-1), Scalar(3), Scalar(-3), Scalar(1)};
    Scalar cost = Scalar(0);
    for (Eigen::Index i = 0; i + 3 < n; ++i) {
      const Vector3<Scalar> jerk =
          -q.col(i) + Scalar(3) * q.col(i + 1) - Scalar(3) * q.col(i + 2) + q.col(i + 3);
      cost += jerk.squaredNorm();
      for (int l = 0; l < 4; ++l) {
        if (free.contains(i + l)) gradient.col(i + l) += (Scalar(2) * c[l] * gradient_scale) * jerk;
      }
    }
    return cost;
  }
};

/// Integral of |jerk|^2 over the spline (m^2/s^5): jerk is constant j_i / dt^3 on each
/// segment of length dt, so the integral is sum |j_i|^2 / dt^5, the paper's "smoothness
/// cost" of Tables 2 and 3. 0 for an invalid spline.
template <typename Scalar>
Scalar squared_jerk_integral(const UniformBSpline<Scalar, 3>& spline) {
  if (!spline.valid()) return Scalar(0);
  const ControlPoints<Scalar, 3>& q = spline.control_points();
  Scalar sum = Scalar(0);
  for (Eigen::Index i = 0; i + 3 < q.cols(); ++i) {
    sum += (-q.col(i) + Scalar(3) * q.col(i + 1) - Scalar(3) * q.col(i + 2) + q.col(i + 3))
               .squaredNorm();
  }
  const Scalar dt = spline.dt();
  return sum / (dt * dt * dt * dt * dt);
}

}  // namespace understory
