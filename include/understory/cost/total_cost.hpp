#pragma once
// The back-end objective of paper 3.2:
//   J = l1 J_s + l2 J_c + l3 J_d + l4 J_e + la J_ea
// with the weights of CostParams::weights. Each term adds its weighted gradient straight
// into the output (gradient_scale), so no scratch matrix is needed and evaluate() does not
// allocate once `gradient` has the shape of q. A time-aware field is read at the knot times
// params().start_time + (i - 1) dt (CostParams::start_time, docs/moving_obstacles.md); a
// static field compiles to the same code as before start_time existed.

#include "understory/core/types.hpp"
#include "understory/cost/acceleration_cost.hpp"
#include "understory/cost/collision_cost.hpp"
#include "understory/cost/cost_params.hpp"
#include "understory/cost/feasibility_cost.hpp"
#include "understory/cost/jerk_cost.hpp"
#include "understory/cost/speed_cost.hpp"
#include "understory/field/distance_field.hpp"

namespace understory {

template <typename Scalar = double>
class TotalCost {
 public:
  explicit TotalCost(CostParams<Scalar> params = {}) : params_(params) {}

  const CostParams<Scalar>& params() const { return params_; }
  CostParams<Scalar>& params() { return params_; }

  /// Returns J and SETS gradient = dJ/dq (resized to 3 x n, which allocates only when the
  /// size changes; fixed columns are 0). dt: knot spacing (s). breakdown, when given,
  /// receives the unweighted terms and the weighted total. A NaN from the field makes J NaN.
  template <typename Field>
  Scalar evaluate(const Field& field, const ControlPoints<Scalar, 3>& q, Scalar dt,
                  ControlPoints<Scalar, 3>& gradient,
                  CostBreakdown<Scalar>* breakdown = nullptr) const {
    UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar);
    gradient.resize(3, q.cols());
    gradient.setZero();
    const CostWeights<Scalar>& w = params_.weights;
    CostBreakdown<Scalar> terms;
    terms.smoothness = jerk_.evaluate(q, params_, gradient, w.smoothness);
    terms.collision = collision_.evaluate(field, q, dt, params_, gradient, w.collision);
    terms.feasibility = feasibility_.evaluate(q, dt, params_, gradient, w.feasibility);
    // J_e and J_ea share one field query per knot (with the Hessian where J_e needs it).
    const detail::FreeRange free = detail::free_range(q.cols(), params_);
    Vector3<Scalar> g;
    Matrix3<Scalar> h;
    for (Eigen::Index i = 3; i + 1 < q.cols(); ++i) {
      const Vector3<Scalar> p = (q.col(i - 1) + Scalar(4) * q.col(i) + q.col(i + 1)) / Scalar(6);
      const Scalar d = detail::distance_with_hessian_at(
          field, p, detail::knot_field_time(params_, i, dt), params_.speed_distance, g, h);
      terms.speed +=
          SpeedCost<Scalar>::add_knot(q, i, dt, params_, d, g, h, free, gradient, w.speed);
      terms.acceleration += AccelerationCost<Scalar>::add_knot(q, i, dt, params_, d, g, free,
                                                               gradient, w.acceleration);
    }
    terms.total = w.smoothness * terms.smoothness + w.collision * terms.collision +
                  w.feasibility * terms.feasibility + w.speed * terms.speed +
                  w.acceleration * terms.acceleration;
    if (breakdown) *breakdown = terms;
    return terms.total;
  }

 private:
  CostParams<Scalar> params_;
  JerkCost<Scalar> jerk_;
  CollisionCost<Scalar> collision_;
  FeasibilityCost<Scalar> feasibility_;
};

}  // namespace understory
