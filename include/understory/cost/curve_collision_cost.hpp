#pragma once
// Collision term on points of the curve (issue 16): J_c read where the post-check found a
// collision, not only at the control points.
//
//   J_cc = sum_s F_c(d(p_s), d_thr1),   p_s = sum_{j=0..3} B_j(u_s) q_{k_s + j},
//   dJ_cc/dq_{k_s + j} = B_j(u_s) 2 (d(p_s) - d_thr1) grad d(p_s)   when d(p_s) <= d_thr1,
//
// with F_c the control-point term's penalty (collision_cost.hpp) and B_j the uniform cubic
// B-spline basis at the sample's fixed parameter u_s in segment k_s (trajectory time
// (k_s + u_s) dt). J_c alone reads d at q_3..q_{n-2}; a spline whose control points all clear
// d_thr1 can still pass through a trunk between two of them (0.9 m apart at 3 m/s and dt =
// 0.3 s), where J_c is zero and no collision weight can pull it out. The planner adds a
// sample at the worst point of each failed post-check and keeps it for the retries of that
// plan (planner.hpp), so the retry's objective sees the collision it has to remove.
//
// A sample moves with the curve (its parameter is fixed, not its position). A time-aware field
// is read at params.start_time + (k_s + u_s) dt. With lipschitz > 0 a sample whose last
// queried distance proves d(p_s) > d_thr1 is exactly zero and not queried (as DistanceMemory
// does for J_c, total_cost.hpp). The samples live in a buffer reserved by reserve(): add()
// allocates only beyond that capacity, evaluate() never.

#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "understory/core/types.hpp"
#include "understory/cost/cost_params.hpp"
#include "understory/field/distance_field.hpp"

namespace understory {

template <typename Scalar = double>
class CurveCollisionCost {
 public:
  /// One point of the curve: segment k (control points q_k..q_{k+3}) at parameter u in [0, 1],
  /// and the memory of its last query (m; d = -inf: not queried yet).
  struct Sample {
    Eigen::Index segment = 0;
    Scalar u = Scalar(0);
    Vector3<Scalar> at = Vector3<Scalar>::Zero();
    Scalar d = -std::numeric_limits<Scalar>::infinity();
  };

  /// Uniform cubic B-spline basis at u (the weights of q_k..q_{k+3}; they sum to 1).
  static void basis(Scalar u, Scalar b[4]) {
    const Scalar u2 = u * u, u3 = u2 * u, w = Scalar(1) - u;
    b[0] = w * w * w / Scalar(6);
    b[1] = (Scalar(3) * u3 - Scalar(6) * u2 + Scalar(4)) / Scalar(6);
    b[2] = (-Scalar(3) * u3 + Scalar(3) * u2 + Scalar(3) * u + Scalar(1)) / Scalar(6);
    b[3] = u3 / Scalar(6);
  }

  /// Room for `capacity` samples without a later allocation (std::bad_alloc propagates).
  void reserve(std::size_t capacity) { samples_.reserve(capacity); }
  std::size_t capacity() const { return samples_.capacity(); }
  void clear() { samples_.clear(); }
  std::size_t size() const { return samples_.size(); }
  bool empty() const { return samples_.empty(); }
  const Sample& sample(std::size_t s) const { return samples_[s]; }

  /// Adds the point at trajectory time t (s) of a spline with n control points and knot
  /// spacing dt: segment floor(t / dt) clamped to [0, n - 4], u = t / dt - segment (the
  /// parametrisation of UniformBSpline::position). A point already sampled (same segment and
  /// u) is not added twice. Returns false, adding nothing, for n < 4, a non-finite t or
  /// dt <= 0.
  bool add(Scalar t, Scalar dt, Eigen::Index n) {
    if (n < 4 || !std::isfinite(t) || !(dt > Scalar(0)) || !std::isfinite(dt)) return false;
    const Eigen::Index segments = n - 3;
    Scalar s = t / dt;
    if (!(s > Scalar(0))) s = Scalar(0);
    if (s > Scalar(segments)) s = Scalar(segments);
    Eigen::Index k = static_cast<Eigen::Index>(std::floor(s));
    if (k > segments - 1) k = segments - 1;
    Sample sample;
    sample.segment = k;
    sample.u = s - Scalar(k);
    for (const Sample& other : samples_)
      if (other.segment == sample.segment && other.u == sample.u) return true;
    samples_.push_back(sample);
    return true;
  }

  /// Forgets the remembered distances (a new field, or a time-aware field at a new dt).
  void forget() {
    for (Sample& s : samples_) s.d = -std::numeric_limits<Scalar>::infinity();
  }
  /// Moves the remembered positions by `shift` (m): the cost's frame moved by -shift.
  void shift_memory(const Vector3<Scalar>& shift) {
    for (Sample& s : samples_) s.at += shift;
  }

  /// Queries saved by the Lipschitz bound since the last reset_counters().
  std::size_t skipped() const { return skipped_; }
  void reset_counters() { skipped_ = 0; }

  /// Returns J_cc (m^2) and adds gradient_scale * dJ_cc/dq into the free columns of gradient
  /// (3 x n). A sample whose segment does not fit q (k + 3 >= n) is ignored. lipschitz: the
  /// field's bound on |grad d| for the skip (0: every sample is queried). NaN from the field
  /// makes J_cc NaN.
  template <typename Field>
  Scalar evaluate(const Field& field, const ControlPoints<Scalar, 3>& q, Scalar dt,
                  const CostParams<Scalar>& params, const detail::FreeRange& free,
                  ControlPoints<Scalar, 3>& gradient, Scalar gradient_scale,
                  Scalar lipschitz = Scalar(0)) {
    UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar);
    const Eigen::Index n = q.cols();
    Scalar cost = Scalar(0);
    for (Sample& s : samples_) {
      if (s.segment < 0 || s.segment + 3 >= n) continue;
      Scalar b[4];
      basis(s.u, b);
      const Vector3<Scalar> p = b[0] * q.col(s.segment) + b[1] * q.col(s.segment + 1) +
                                b[2] * q.col(s.segment + 2) + b[3] * q.col(s.segment + 3);
      // The bound: d(p) >= d(at) - L |p - at| > d_thr1 makes the term and its gradient zero.
      if (lipschitz > Scalar(0) &&
          s.d - lipschitz * (p - s.at).norm() > params.collision_distance + Scalar(1e-9)) {
        ++skipped_;
        continue;
      }
      Vector3<Scalar> grad_d;
      const Scalar t = params.start_time + (Scalar(s.segment) + s.u) * dt;
      const Scalar d = field_distance_at<Scalar>(field, p, t, &grad_d);
      s.at = p;
      s.d = d;
      Scalar d_penalty;
      cost += detail::threshold_penalty(d, params.collision_distance, &d_penalty);
      if (d_penalty == Scalar(0)) continue;
      for (int j = 0; j < 4; ++j) {
        if (free.contains(s.segment + j))
          gradient.col(s.segment + j) += (gradient_scale * d_penalty * b[j]) * grad_d;
      }
    }
    return cost;
  }

 private:
  std::vector<Sample> samples_;
  std::size_t skipped_ = 0;
};

}  // namespace understory
