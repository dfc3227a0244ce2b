#pragma once
// The back-end objective of paper 3.2:
//   J = l1 J_s + l2 J_c + l3 J_d + l4 J_e + la J_ea  (+ ll J_l, the clearance-bounded speed
//   limit of issue 19, only when weights.speed_limit > 0; the paper policy leaves it at 0)
// with the weights of CostParams::weights. The terms are the classes of this directory, each
// usable alone; TotalCost runs J_s and J_d's V_i as they are and everything per knot in one
// pass (docs/math.md section 4, "TotalCost"), adding the weighted gradients straight into
// the output, so no scratch matrix is needed and evaluate() does not allocate once
// `gradient` has the shape of q. A time-aware field is read at the knot times
// params().start_time + (i - 1) dt (CostParams::start_time, docs/moving_obstacles.md); a
// static field compiles to the same code as before start_time existed.
//
// Lipschitz skip (issue 16): with a DistanceMemory, a control point whose last queried
// distance d0 (at q0) gives d0 - L |q - q0| > d_thr1 has J_c = 0 and no gradient, and a knot
// whose bound clears d_thr0 has J_e = J_ea = 0 and no gradient (both are exactly zero above
// their threshold: threshold_penalty), so neither needs a query. The skipped terms are zero,
// not small: the value and gradient are bit for bit those of the evaluation without memory,
// for any field with |grad d| <= L (the contract's L = 1, docs/fields.md). A control point is
// also proven clear by its knot's distance in the same evaluation (queried, reused or the
// knot's own bound): d(q_i) >= d(p_i) - L |q_i - p_i|, and |q_i - p_i| = dt^2 |a_i| / 6 is
// centimetres, so a knot beyond ~0.53 m (queried because J_e's d_thr0 is 1 m) spares J_c's
// query at q_i (the knot is evaluated first; the sums are the same, each term has its own).
//
// Curve samples (issue 16): with a CurveCollisionCost, J_c also reads d at its points of the
// curve (curve_collision_cost.hpp), added to the collision term with the same weight; with a
// memory, its Lipschitz bound skips them as it skips control points.
//
// Exact reuse: a point or knot at bit for bit the position of its last query (the fixed end
// points, a retry's first evaluation at the previous optimum) takes the remembered d, grad d
// and Hessian instead of a new query: the same inputs of the same (pure, const) field, so the
// same value and gradient.

#include <algorithm>
#include <cstddef>
#include <limits>

#include "understory/core/buffer.hpp"
#include "understory/core/types.hpp"
#include "understory/cost/acceleration_cost.hpp"
#include "understory/cost/collision_cost.hpp"
#include "understory/cost/cost_params.hpp"
#include "understory/cost/curve_collision_cost.hpp"
#include "understory/cost/feasibility_cost.hpp"
#include "understory/cost/jerk_cost.hpp"
#include "understory/cost/speed_cost.hpp"
#include "understory/cost/speed_limit_cost.hpp"
#include "understory/field/distance_field.hpp"

namespace understory {

/// Distances last queried per control point (J_c, at q_i) and per knot (J_e and J_ea, at
/// p_i), kept by the caller across the evaluations of one optimisation: the same field, the
/// same dt and start_time (so the same knot times). reset() before a new optimisation.
template <typename Scalar = double>
struct DistanceMemory {
  /// Bound L on |grad d| (1 for a true distance, the contract). 0: every point is queried.
  Scalar lipschitz = Scalar(1);
  ControlPoints<Scalar, 3> point_at, knot_at;                ///< m, where each distance was queried
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> point_d, knot_d;  ///< m; -inf: not queried yet
  ControlPoints<Scalar, 3> point_g, knot_g;                  ///< grad d at point_at, knot_at
  Eigen::Matrix<Scalar, 9, Eigen::Dynamic> knot_h;           ///< Hessian at knot_at, column-major
  std::size_t skipped_points = 0, skipped_knots = 0;         ///< queries saved, since reset()
  std::size_t reused_points = 0, reused_knots = 0;  ///< of which exact reuses (same position)
  /// Of skipped_points, those proven clear by their knot's distance (header comment).
  std::size_t cross_points = 0;

  /// Forgets every distance and sizes the memory for n control points (allocates only when
  /// n changes). A failed allocation (std::bad_alloc, propagated) leaves the memory empty
  /// and valid (resize_buffer), so the next reset() works.
  void reset(Eigen::Index n) {
    skipped_points = skipped_knots = reused_points = reused_knots = cross_points = 0;
    resize_buffer(point_at, 3, n);
    resize_buffer(knot_at, 3, n);
    resize_buffer(point_g, 3, n);
    resize_buffer(knot_g, 3, n);
    resize_buffer(knot_h, 9, n);
    resize_buffer(point_d, n);
    resize_buffer(knot_d, n);
    point_d.setConstant(-std::numeric_limits<Scalar>::infinity());
    knot_d.setConstant(-std::numeric_limits<Scalar>::infinity());
  }

  /// True iff column i of `at`/`d` holds a query made at exactly x (bit for bit). Off with
  /// lipschitz = 0, which asks the field at every point.
  bool same_point(const ControlPoints<Scalar, 3>& at,
                  const Eigen::Matrix<Scalar, 1, Eigen::Dynamic>& d, Eigen::Index i,
                  const Vector3<Scalar>& x) const {
    return lipschitz > Scalar(0) && d[i] != -std::numeric_limits<Scalar>::infinity() &&
           at(0, i) == x.x() && at(1, i) == x.y() && at(2, i) == x.z();
  }

  /// True iff the remembered distance at column i of `at`/`d` proves d(x) > threshold: then
  /// the term with that threshold is exactly zero at x. The 1e-9 m guards the rounding of the
  /// remembered d and of |x - x0| (both far below it at planning scales); a NaN never skips.
  bool clears(const ControlPoints<Scalar, 3>& at, const Eigen::Matrix<Scalar, 1, Eigen::Dynamic>& d,
              Eigen::Index i, const Vector3<Scalar>& x, Scalar threshold) const {
    if (!(lipschitz > Scalar(0))) return false;
    const Scalar bound = d[i] - lipschitz * (x - at.col(i)).norm();
    return bound > threshold + Scalar(1e-9);
  }
};

template <typename Scalar = double>
class TotalCost {
 public:
  explicit TotalCost(CostParams<Scalar> params = {}) : params_(params) {}

  const CostParams<Scalar>& params() const { return params_; }
  CostParams<Scalar>& params() { return params_; }

  /// Returns J and SETS gradient = dJ/dq (resized to 3 x n by resize_buffer, which allocates
  /// only when the size changes and leaves it empty if that fails; fixed columns are 0). dt: knot
  /// spacing (s). breakdown, when given, receives the unweighted terms and the weighted total. A
  /// NaN from the field makes J NaN. memory, when given, skips the queries whose terms it proves
  /// zero (the header comment) and records the others; it is reset when its size is not n.
  /// curve, when given, adds J_c at its points of the curve to the collision term (the
  /// breakdown's `collision` then includes it).
  template <typename Field>
  Scalar evaluate(const Field& field, const ControlPoints<Scalar, 3>& q, Scalar dt,
                  ControlPoints<Scalar, 3>& gradient, CostBreakdown<Scalar>* breakdown = nullptr,
                  DistanceMemory<Scalar>* memory = nullptr,
                  CurveCollisionCost<Scalar>* curve = nullptr) const {
    UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar);
    const Eigen::Index n = q.cols();
    if (memory && memory->point_d.size() != n) memory->reset(n);
    resize_buffer(gradient, 3, n);
    gradient.setZero();
    const CostWeights<Scalar>& w = params_.weights;
    const detail::KnotScale<Scalar> scale(dt);
    // Every term writes into every column; the fixed ones are cleared once at the end, which
    // gives the same free columns as the terms' own free-range checks.
    const detail::FreeRange all{0, n};
    CostBreakdown<Scalar> terms;
    terms.smoothness = JerkCost<Scalar>::accumulate(q, all, gradient, w.smoothness);
    terms.feasibility =
        FeasibilityCost<Scalar>::velocity_terms(q, scale, params_, all, gradient, w.feasibility);
    // One pass over knots 1..n-2: the knot's p, v, a once; J_d's A_{i-1} = a_i; from knot 3 on
    // J_c at q_i and one field query at p_i (with the Hessian where J_e needs it) shared by
    // J_e and J_ea; one scatter of the summed knot adjoint.
    Vector3<Scalar> g;
    Matrix3<Scalar> h = Matrix3<Scalar>::Zero();  // stored by the memory even where unread
    // A knot's query may be skipped only where every knot term is proven d-independent: above
    // d_thr0 for J_e and J_ea, and above J_l's activation distance when J_l is on.
    const Scalar knot_activation =
        w.speed_limit != Scalar(0)
            ? std::max(params_.speed_distance, params_.speed_limit.activation_distance())
            : params_.speed_distance;
    for (Eigen::Index i = 1; i + 1 < n; ++i) {
      const detail::Knot<Scalar> knot = detail::knot_at(q, i, scale);
      detail::KnotAdjoint<Scalar> adj;
      terms.feasibility += detail::limit_penalty(knot.a, params_.a_max, w.feasibility, adj.d_a);
      if (i >= 3) {
        const Vector3<Scalar> q_i = q.col(i);
        // The knot first: its distance, when known at this position, also bounds d(q_i).
        Scalar knot_d_now = -std::numeric_limits<Scalar>::infinity();
        if (memory && memory->clears(memory->knot_at, memory->knot_d, i, knot.p, knot_activation)) {
          ++memory->skipped_knots;
          knot_d_now =
              memory->knot_d[i] - memory->lipschitz * (knot.p - memory->knot_at.col(i)).norm();
          // Beyond J_l's activation distance its value depends on knot.v alone (d = +inf).
          if (w.speed_limit != Scalar(0))
            terms.speed_limit += SpeedLimitCost<Scalar>::knot_term(
                knot, params_, std::numeric_limits<Scalar>::infinity(), Vector3<Scalar>::Zero(),
                w.speed_limit, adj);
        } else {
          Scalar d;
          const bool reuse =
              memory && memory->same_point(memory->knot_at, memory->knot_d, i, knot.p);
          if (reuse) {
            ++memory->skipped_knots;
            ++memory->reused_knots;
            d = memory->knot_d[i];
            g = memory->knot_g.col(i);
            h = Eigen::Map<const Matrix3<Scalar>>(memory->knot_h.col(i).data());
          } else {
            const Scalar t = detail::knot_field_time(params_, i, dt);
            d = detail::distance_with_hessian_at(field, knot.p, t, params_.speed_distance, g, h);
          }
          knot_d_now = d;
          terms.speed += SpeedCost<Scalar>::knot_term(knot, params_, d, g, h, w.speed, adj);
          terms.acceleration +=
              AccelerationCost<Scalar>::knot_term(knot, params_, d, g, w.acceleration, adj);
          // J_l reads d only below params_.speed_limit.activation_distance() (knot_activation).
          if (w.speed_limit != Scalar(0))
            terms.speed_limit +=
                SpeedLimitCost<Scalar>::knot_term(knot, params_, d, g, w.speed_limit, adj);
          if (memory && !reuse) {
            memory->knot_at.col(i) = knot.p;
            memory->knot_d[i] = d;
            memory->knot_g.col(i) = g;
            Eigen::Map<Matrix3<Scalar>>(memory->knot_h.col(i).data()) = h;
          }
        }
        if (memory &&
            memory->clears(memory->point_at, memory->point_d, i, q_i, params_.collision_distance)) {
          ++memory->skipped_points;
        } else if (memory && memory->lipschitz > Scalar(0) &&
                   knot_d_now - memory->lipschitz * (q_i - knot.p).norm() >
                       params_.collision_distance + Scalar(1e-9)) {
          // The knot's distance, just queried at the same field time, proves d(q_i) above
          // d_thr1: J_c is zero there (|q_i - p_i| = dt^2 |a_i| / 6, centimetres).
          ++memory->skipped_points;
          ++memory->cross_points;
        } else if (memory && memory->same_point(memory->point_at, memory->point_d, i, q_i)) {
          ++memory->skipped_points;
          ++memory->reused_points;
          terms.collision += CollisionCost<Scalar>::point_term_from(
              memory->point_d[i], memory->point_g.col(i), i, params_, all, gradient, w.collision);
        } else {
          Scalar d_point;
          Vector3<Scalar> g_point;
          terms.collision += CollisionCost<Scalar>::point_term(
              field, q, i, dt, params_, all, gradient, w.collision, &d_point, &g_point);
          if (memory) {
            memory->point_at.col(i) = q_i;
            memory->point_d[i] = d_point;
            memory->point_g.col(i) = g_point;
          }
        }
      }
      detail::scatter_knot(adj, i, scale, all, gradient);
    }
    if (curve != nullptr && !curve->empty())
      terms.collision += curve->evaluate(field, q, dt, params_, all, gradient, w.collision,
                                         memory != nullptr ? memory->lipschitz : Scalar(0));
    const detail::FreeRange free = detail::free_range(n, params_);
    for (Eigen::Index j = 0; j < n; ++j) {
      if (!free.contains(j)) gradient.col(j).setZero();
    }
    terms.total = w.smoothness * terms.smoothness + w.collision * terms.collision +
                  w.feasibility * terms.feasibility + w.speed * terms.speed +
                  w.acceleration * terms.acceleration + w.speed_limit * terms.speed_limit;
    if (breakdown) *breakdown = terms;
    return terms.total;
  }

 private:
  CostParams<Scalar> params_;
};

}  // namespace understory
