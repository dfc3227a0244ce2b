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
//
// Field model (issue 16, DistanceMemory::model_radius r > 0; off at 0): a point or knot that
// the bound does not clear and that lies within r of its last query x0 reads the second-order
// Taylor model there instead of the field,
//   d(x) ~ d0 + g0 . e + e^T H0 e / 2,   grad d(x) ~ g0 + H0 e,   e = x - x0,
// with g0, H0 the gradient and Hessian the query returned (H0 = 0 where the field gave none:
// a control point of a field without a Hessian overload, or a knot beyond J_e's and J_l's
// activation distances, where the terms read d alone). On a smooth patch the error is the
// Taylor remainder: for a trunk (d = rho - R, rho the distance to its axis, whose third
// directional derivative is at most 3 / rho^2) at most |e|^3 / (2 rho^2) in d and
// 3 |e|^2 / (2 rho^2) in grad d, ~4e-6 m and ~1e-3 at |e| = 1 cm, rho = 0.35 m. Where the
// nearest obstacle changes within r it can over-read d by up to 2 r (d is the minimum of the
// obstacles' distances and 1-Lipschitz). The cost is then a model of J, not J, with the
// model's value and gradient (consistent with each other); the post-check reads the field, so
// nothing the planner returns rests on the model.
//
// One function per line search: with the model on, the queries of an evaluation are pending
// until the caller commit()s them (the planner: at the solver's first evaluation and at each
// new iterate, which is its last evaluation), and the model reads only committed queries.
// Re-centring a model at a trial point would change f at the points already tried by the
// model's error, which near the plateau exceeds the decrease a line search asks for (on
// BM_PlanBruteForce at 1400 trees/ha, 30 of 200 optimisations ended in a failed line search
// that way; none with the commit). At the iterate each re-queried column
// has e = 0, so the commit leaves its value and gradient as the solver holds them.
//
// Checked at the end (check_models): where the solver stops, the planner evaluates once more
// with the check on. Each point or knot the model would serve is queried instead, and the
// model compared with the field there. A column whose model is off by more than 0.1 r in d or
// 0.25 in grad d is one where the nearest obstacle changed inside its ball (the Taylor
// remainder at |e| = r and rho = 0.1 m is a twentieth of either; a linear model's error,
// H0 = 0, half): it is exact-only for the rest of the optimisation, and the solver goes on
// from there. The point it returns is then one where the model agrees with the field at every
// column that reads it.

#include <algorithm>
#include <cmath>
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
  /// m: a point or knot within this distance of its last query reads the field model there
  /// (header comment) instead of the field; 0 (the default here): off. Needs lipschitz > 0.
  Scalar model_radius = Scalar(0);
  Eigen::Matrix<Scalar, 9, Eigen::Dynamic> point_h;  ///< Hessian at point_at (0: none read)
  /// Of skipped_points and skipped_knots, those read from the field model.
  std::size_t modelled_points = 0, modelled_knots = 0;
  /// With the field model on, an evaluation's queries wait here until commit() makes them the
  /// remembered ones (header comment, "One function per line search"); column i is waiting
  /// iff pending_*_flag[i] != 0. Unused with model_radius = 0, where a query is remembered at
  /// once.
  ControlPoints<Scalar, 3> pending_point_at, pending_knot_at, pending_point_g, pending_knot_g;
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> pending_point_d, pending_knot_d;
  Eigen::Matrix<Scalar, 9, Eigen::Dynamic> pending_point_h, pending_knot_h;
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> pending_point_flag, pending_knot_flag;
  /// Model check (header comment, "Checked at the end"): while true, a point or knot the model
  /// would serve is queried instead and the model compared with the field there; where they
  /// disagree (model_disagrees) the column is marked exact-only until reset().
  bool check_models = false;
  /// Column i is never modelled again in this optimisation iff *_exact_only[i] != 0.
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> point_exact_only, knot_exact_only;
  std::size_t model_disagreements = 0;  ///< columns marked exact-only, since reset()

  /// Forgets every distance and sizes the memory for n control points (allocates only when
  /// n changes). A failed allocation (std::bad_alloc, propagated) leaves the memory empty
  /// and valid (resize_buffer), so the next reset() works.
  void reset(Eigen::Index n) {
    skipped_points = skipped_knots = reused_points = reused_knots = cross_points = 0;
    modelled_points = modelled_knots = model_disagreements = 0;
    check_models = false;
    resize_buffer(point_at, 3, n);
    resize_buffer(knot_at, 3, n);
    resize_buffer(point_g, 3, n);
    resize_buffer(knot_g, 3, n);
    resize_buffer(knot_h, 9, n);
    resize_buffer(point_h, 9, n);
    resize_buffer(pending_point_at, 3, n);
    resize_buffer(pending_knot_at, 3, n);
    resize_buffer(pending_point_g, 3, n);
    resize_buffer(pending_knot_g, 3, n);
    resize_buffer(pending_point_d, n);
    resize_buffer(pending_knot_d, n);
    resize_buffer(pending_point_h, 9, n);
    resize_buffer(pending_knot_h, 9, n);
    resize_buffer(pending_point_flag, n);
    resize_buffer(pending_knot_flag, n);
    pending_point_flag.setZero();
    pending_knot_flag.setZero();
    resize_buffer(point_exact_only, n);
    resize_buffer(knot_exact_only, n);
    point_exact_only.setZero();
    knot_exact_only.setZero();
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

  bool deferred() const { return model_radius > Scalar(0); }
  /// True iff the field model can serve a column (model_radius > 0 and lipschitz > 0).
  bool modelling() const { return model_radius > Scalar(0) && lipschitz > Scalar(0); }

  /// Remembers a query of column i: at once, or (field model on) pending until commit().
  void record_point(Eigen::Index i, const Vector3<Scalar>& x, Scalar d, const Vector3<Scalar>& g,
                    const Matrix3<Scalar>& h) {
    record(deferred() ? pending_point_at : point_at, deferred() ? pending_point_d : point_d,
           deferred() ? pending_point_g : point_g, deferred() ? pending_point_h : point_h, i, x, d,
           g, h);
    if (deferred()) pending_point_flag[i] = Scalar(1);
  }
  void record_knot(Eigen::Index i, const Vector3<Scalar>& x, Scalar d, const Vector3<Scalar>& g,
                   const Matrix3<Scalar>& h) {
    record(deferred() ? pending_knot_at : knot_at, deferred() ? pending_knot_d : knot_d,
           deferred() ? pending_knot_g : knot_g, deferred() ? pending_knot_h : knot_h, i, x, d, g,
           h);
    if (deferred()) pending_knot_flag[i] = Scalar(1);
  }

  /// Makes the queries of the last evaluation the remembered ones. The solver calls it where
  /// that evaluation's point is its new iterate: there each re-queried column's model equals
  /// the field (e = 0), so the iterate's value and gradient stay what the solver holds.
  void commit() {
    for (Eigen::Index i = 0; i < pending_point_flag.size(); ++i) {
      if (pending_point_flag[i] != Scalar(0))
        record(point_at, point_d, point_g, point_h, i, pending_point_at.col(i), pending_point_d[i],
               pending_point_g.col(i),
               Eigen::Map<const Matrix3<Scalar>>(pending_point_h.col(i).data()));
      if (pending_knot_flag[i] != Scalar(0))
        record(knot_at, knot_d, knot_g, knot_h, i, pending_knot_at.col(i), pending_knot_d[i],
               pending_knot_g.col(i),
               Eigen::Map<const Matrix3<Scalar>>(pending_knot_h.col(i).data()));
    }
    discard_pending();
  }
  void discard_pending() {
    pending_point_flag.setZero();
    pending_knot_flag.setZero();
  }

  /// True iff column i of `at`/`d` holds a query within model_radius of x and the column is
  /// not exact-only (never with model_radius = 0 or lipschitz = 0).
  bool models(const ControlPoints<Scalar, 3>& at, const Eigen::Matrix<Scalar, 1, Eigen::Dynamic>& d,
              const Eigen::Matrix<Scalar, 1, Eigen::Dynamic>& exact_only, Eigen::Index i,
              const Vector3<Scalar>& x) const {
    return model_radius > Scalar(0) && lipschitz > Scalar(0) && exact_only[i] == Scalar(0) &&
           d[i] != -std::numeric_limits<Scalar>::infinity() &&
           (x - at.col(i)).squaredNorm() <= model_radius * model_radius;
  }

  /// The model check's test (header comment): the model's d or grad d is off the field's by
  /// more than kModelDistanceTolerance r or kModelGradientTolerance. A NaN disagrees.
  static constexpr double kModelDistanceTolerance = 0.1;
  static constexpr double kModelGradientTolerance = 0.25;
  bool model_disagrees(Scalar d_model, const Vector3<Scalar>& g_model, Scalar d,
                       const Vector3<Scalar>& g) const {
    return !(std::abs(d_model - d) <= Scalar(kModelDistanceTolerance) * model_radius &&
             (g_model - g).norm() <= Scalar(kModelGradientTolerance));
  }

  /// The model check at column i of a point or knot memory (at/d/g/h, exact_only): compares
  /// its model at x with the field's d and g just queried there, and marks the column
  /// exact-only where they disagree.
  void check_model(const ControlPoints<Scalar, 3>& at,
                   const Eigen::Matrix<Scalar, 1, Eigen::Dynamic>& d_at,
                   const ControlPoints<Scalar, 3>& g_at,
                   const Eigen::Matrix<Scalar, 9, Eigen::Dynamic>& h_at,
                   Eigen::Matrix<Scalar, 1, Eigen::Dynamic>& exact_only, Eigen::Index i,
                   const Vector3<Scalar>& x, Scalar d, const Vector3<Scalar>& g) {
    Vector3<Scalar> g_model;
    const Scalar d_model = model(at, d_at, g_at, h_at, i, x, g_model);
    if (model_disagrees(d_model, g_model, d, g)) {
      exact_only[i] = Scalar(1);
      ++model_disagreements;
    }
  }

  /// The field model at x from column i of at/d/g/h (header comment): returns d(x), sets
  /// grad d(x) and, when given, the Hessian (H0).
  static Scalar model(const ControlPoints<Scalar, 3>& at,
                      const Eigen::Matrix<Scalar, 1, Eigen::Dynamic>& d,
                      const ControlPoints<Scalar, 3>& g,
                      const Eigen::Matrix<Scalar, 9, Eigen::Dynamic>& h, Eigen::Index i,
                      const Vector3<Scalar>& x, Vector3<Scalar>& gradient,
                      Matrix3<Scalar>* hessian = nullptr) {
    const Eigen::Map<const Matrix3<Scalar>> h0(h.col(i).data());
    const Vector3<Scalar> e = x - at.col(i);
    const Vector3<Scalar> h0e = h0 * e;
    gradient = g.col(i) + h0e;
    if (hessian) *hessian = h0;
    return d[i] + g.col(i).dot(e) + Scalar(0.5) * e.dot(h0e);
  }

  template <typename X, typename G, typename H>
  static void record(ControlPoints<Scalar, 3>& at, Eigen::Matrix<Scalar, 1, Eigen::Dynamic>& d,
                     ControlPoints<Scalar, 3>& g, Eigen::Matrix<Scalar, 9, Eigen::Dynamic>& h,
                     Eigen::Index i, const X& x, Scalar d_x, const G& g_x, const H& h_x) {
    at.col(i) = x;
    d[i] = d_x;
    g.col(i) = g_x;
    Eigen::Map<Matrix3<Scalar>>(h.col(i).data()) = h_x;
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
    // The pending queries are those of this evaluation only (commit()).
    if (memory && memory->deferred()) memory->discard_pending();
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
          bool modelled =
              !reuse && memory &&
              memory->models(memory->knot_at, memory->knot_d, memory->knot_exact_only, i, knot.p);
          // The model check queries the field where the model would serve, and compares.
          const bool check = modelled && memory->check_models;
          if (check) modelled = false;
          if (reuse) {
            ++memory->skipped_knots;
            ++memory->reused_knots;
            d = memory->knot_d[i];
            g = memory->knot_g.col(i);
            h = Eigen::Map<const Matrix3<Scalar>>(memory->knot_h.col(i).data());
          } else if (modelled) {
            ++memory->skipped_knots;
            ++memory->modelled_knots;
            d = DistanceMemory<Scalar>::model(memory->knot_at, memory->knot_d, memory->knot_g,
                                              memory->knot_h, i, knot.p, g, &h);
          } else {
            const Scalar t = detail::knot_field_time(params_, i, dt);
            // A field without a Hessian overload gives none beyond the activation distance;
            // the field model then reads H0 = 0, not the previous knot's.
            h.setZero();
            d = detail::distance_with_hessian_at(field, knot.p, t, params_.speed_distance, g, h);
            if (check)
              memory->check_model(memory->knot_at, memory->knot_d, memory->knot_g, memory->knot_h,
                                  memory->knot_exact_only, i, knot.p, d, g);
          }
          // A modelled d is not a distance the field gave: J_c's cross bound below takes the
          // Lipschitz bound from the knot's last query instead.
          knot_d_now = modelled ? memory->knot_d[i] -
                                      memory->lipschitz * (knot.p - memory->knot_at.col(i)).norm()
                                : d;
          terms.speed += SpeedCost<Scalar>::knot_term(knot, params_, d, g, h, w.speed, adj);
          terms.acceleration +=
              AccelerationCost<Scalar>::knot_term(knot, params_, d, g, w.acceleration, adj);
          // J_l reads d only below params_.speed_limit.activation_distance() (knot_activation).
          if (w.speed_limit != Scalar(0))
            terms.speed_limit +=
                SpeedLimitCost<Scalar>::knot_term(knot, params_, d, g, w.speed_limit, adj);
          if (memory && !reuse && !modelled) memory->record_knot(i, knot.p, d, g, h);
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
        } else if (memory && !memory->check_models &&
                   memory->models(memory->point_at, memory->point_d, memory->point_exact_only, i,
                                  q_i)) {
          ++memory->skipped_points;
          ++memory->modelled_points;
          Vector3<Scalar> g_point;
          const Scalar d_point = DistanceMemory<Scalar>::model(
              memory->point_at, memory->point_d, memory->point_g, memory->point_h, i, q_i, g_point);
          terms.collision += CollisionCost<Scalar>::point_term_from(d_point, g_point, i, params_,
                                                                    all, gradient, w.collision);
        } else if (memory && memory->model_radius > Scalar(0)) {
          // Queried for the model: with the Hessian where the field has an overload for it (the
          // same one call), else the gradient alone and H0 = 0.
          Scalar d_point;
          Vector3<Scalar> g_point;
          Matrix3<Scalar> h_point = Matrix3<Scalar>::Zero();
          if constexpr (detail::has_analytic_hessian_v<Field, Scalar>) {
            d_point = detail::distance_with_hessian_at(
                field, q_i, detail::knot_field_time(params_, i, dt), params_.collision_distance,
                g_point, h_point);
            terms.collision += CollisionCost<Scalar>::point_term_from(d_point, g_point, i, params_,
                                                                      all, gradient, w.collision);
          } else {
            terms.collision += CollisionCost<Scalar>::point_term(
                field, q, i, dt, params_, all, gradient, w.collision, &d_point, &g_point);
          }
          if (memory->check_models &&
              memory->models(memory->point_at, memory->point_d, memory->point_exact_only, i, q_i))
            memory->check_model(memory->point_at, memory->point_d, memory->point_g, memory->point_h,
                                memory->point_exact_only, i, q_i, d_point, g_point);
          memory->record_point(i, q_i, d_point, g_point, h_point);
        } else {
          Scalar d_point;
          Vector3<Scalar> g_point;
          terms.collision += CollisionCost<Scalar>::point_term(
              field, q, i, dt, params_, all, gradient, w.collision, &d_point, &g_point);
          if (memory) memory->record_point(i, q_i, d_point, g_point, Matrix3<Scalar>::Zero());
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
