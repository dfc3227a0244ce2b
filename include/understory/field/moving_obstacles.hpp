#pragma once
// Moving obstacles beyond the paper's static map (paper 4.5 limits avoidance to obstacles
// slower than 0.5 m/s with a static map): axis-aligned boxes on a constant-velocity model,
// a per-obstacle Kalman track, and DynamicField, the time-aware field that composes the boxes
// with a static field by min. Contract, time convention and the math: docs/moving_obstacles.md.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "understory/core/status.hpp"
#include "understory/core/types.hpp"
#include "understory/field/distance_field.hpp"

namespace understory {

template <typename Scalar = double>
struct MovingObstacle {
  Vector3<Scalar> position = Vector3<Scalar>::Zero();      ///< m, box centre at time `time`
  Vector3<Scalar> velocity = Vector3<Scalar>::Zero();      ///< m/s, constant-velocity model
  Vector3<Scalar> half_extents = Vector3<Scalar>::Zero();  ///< m, axis-aligned (0.25: 0.5 m cube)
  Scalar time = Scalar(0);                                 ///< s, time of `position`

  /// Centre (m) at time t (s): position + velocity (t - time).
  Vector3<Scalar> position_at(Scalar t) const { return position + velocity * (t - time); }
};

/// Exact signed distance (m) from centre + q to the axis-aligned box of half extents h >= 0
/// centred at the origin of q, with its gradient and Hessian (docs/moving_obstacles.md, "box
/// distance"). With a = |q| - h (componentwise):
///   outside (some a_k > 0): d = |max(a, 0)|, grad_k = sign(q_k) max(a_k, 0) / d,
///     H = (I_S - n n^T) / d on the active set S = {k : a_k > 0}, 0 elsewhere: zero on a face
///     (|S| = 1), the cylinder curvature 1/d across an edge (|S| = 2), the sphere's at a corner;
///   inside or on the surface: d = max_k a_k, grad = sign(q_k) e_k of the maximising k, H = 0.
/// The inside distance is piecewise linear, so d is C1 only off the medial planes inside the
/// box, which is the collision region where J_c dominates anyway.
template <typename Scalar>
Scalar box_signed_distance(const Vector3<Scalar>& q, const Vector3<Scalar>& half_extents,
                           Vector3<Scalar>* gradient, Matrix3<Scalar>* hessian = nullptr) {
  const Vector3<Scalar> a = q.cwiseAbs() - half_extents;
  const Vector3<Scalar> outside = a.cwiseMax(Scalar(0));
  const Scalar r = outside.norm();
  auto sign = [](Scalar x) { return x < Scalar(0) ? Scalar(-1) : Scalar(1); };
  if (r > Scalar(0)) {
    if (gradient || hessian) {
      Vector3<Scalar> n;
      for (int k = 0; k < 3; ++k) n[k] = sign(q[k]) * outside[k] / r;
      if (gradient) *gradient = n;
      if (hessian) {
        hessian->setZero();
        for (int j = 0; j < 3; ++j) {
          if (!(a[j] > Scalar(0))) continue;
          for (int k = 0; k < 3; ++k) {
            if (!(a[k] > Scalar(0))) continue;
            (*hessian)(j, k) = ((j == k ? Scalar(1) : Scalar(0)) - n[j] * n[k]) / r;
          }
        }
      }
    }
    return r;
  }
  int k_max = 0;
  for (int k = 1; k < 3; ++k) {
    if (a[k] > a[k_max]) k_max = k;
  }
  if (gradient) {
    *gradient = Vector3<Scalar>::Zero();
    (*gradient)[k_max] = sign(q[k_max]);
  }
  if (hessian) hessian->setZero();
  // A NaN in q makes r NaN, which fails r > 0 and lands here: keep it NaN.
  return std::isnan(r) ? r : a[k_max];
}

/// Constant-velocity Kalman filter for one obstacle's centre. The three axes are independent
/// with the same model and the same measurement times, so they share one 2 x 2 covariance of
/// (position, velocity) and one gain; the state is 3 x 2 (column 0 position m, 1 velocity m/s).
/// Model (discrete white-noise acceleration, Bar-Shalom et al., Estimation with Applications
/// to Tracking and Navigation, 6.3.2): x_{k+1} = F x_k + w, F = [1 dt; 0 1],
///   Q = sigma_a^2 [dt^4/4, dt^3/2; dt^3/2, dt^2],  measurement z = position + v, R = sigma_z^2.
/// The first measurement initialises position = z, velocity = 0 with covariance
/// diag(sigma_z^2, initial_velocity_std^2). Covariance updates use the Joseph form.
template <typename Scalar = double>
class ConstantVelocityFilter {
 public:
  struct Params {
    /// m/s^2, sigma_a: 1-sigma of the unmodelled acceleration. 1 m/s^2 lets a walking person
    /// or a swinging branch change speed by 1 m/s within a second without the filter lagging.
    Scalar process_noise = Scalar(1.0);
    /// m, sigma_z: 1-sigma of one measured centre. 0.05 m: a depth-point centroid of a
    /// 0.5 m box at 0.1 m map resolution.
    Scalar measurement_noise = Scalar(0.05);
    /// m/s, 1-sigma of the velocity before the second measurement: a fast pedestrian/cyclist.
    Scalar initial_velocity_std = Scalar(3.0);
  };

  explicit ConstantVelocityFilter(Params params = {}) : params_(params) {}

  /// Fuse a measured centre (m) taken at `time` (s, the field's clock). A measurement with a
  /// NaN/inf, or older than the last one, is ignored and counted in rejected_updates(); a
  /// repeated time is fused without prediction.
  void update(const Vector3<Scalar>& measured_centre, Scalar time) {
    if (!measured_centre.allFinite() || !std::isfinite(time) || (initialized_ && time < time_)) {
      ++rejected_;
      return;
    }
    const Scalar r2 = params_.measurement_noise * params_.measurement_noise;
    if (!initialized_) {
      state_.col(0) = measured_centre;
      state_.col(1).setZero();
      covariance_ << r2, Scalar(0), Scalar(0),
          params_.initial_velocity_std * params_.initial_velocity_std;
      time_ = time;
      initialized_ = true;
      return;
    }
    predict_to(time);
    // Gain K = P H^T / (H P H^T + R) with H = [1 0]; Joseph form keeps P symmetric PSD.
    const Scalar innovation_var = covariance_(0, 0) + r2;
    const Eigen::Matrix<Scalar, 2, 1> gain = covariance_.col(0) / innovation_var;
    const Vector3<Scalar> innovation = measured_centre - state_.col(0);
    state_ += innovation * gain.transpose();
    Eigen::Matrix<Scalar, 2, 2> i_kh = Eigen::Matrix<Scalar, 2, 2>::Identity();
    i_kh.col(0) -= gain;
    covariance_ = (i_kh * covariance_ * i_kh.transpose() + r2 * gain * gain.transpose()).eval();
    time_ = time;
  }

  bool initialized() const { return initialized_; }
  /// m, estimated centre at time() (zero before the first update).
  Vector3<Scalar> position() const { return state_.col(0); }
  /// m/s, estimated velocity.
  Vector3<Scalar> velocity() const { return state_.col(1); }
  /// s, time of the last fused measurement.
  Scalar time() const { return time_; }
  /// m, 1-sigma of the centre estimate per axis (for inflation; equal on the three axes).
  Vector3<Scalar> position_std() const {
    return Vector3<Scalar>::Constant(std::sqrt(std::max(covariance_(0, 0), Scalar(0))));
  }
  /// m/s, 1-sigma of the velocity estimate per axis.
  Vector3<Scalar> velocity_std() const {
    return Vector3<Scalar>::Constant(std::sqrt(std::max(covariance_(1, 1), Scalar(0))));
  }
  /// The track as a MovingObstacle with the given half extents (m).
  MovingObstacle<Scalar> obstacle(const Vector3<Scalar>& half_extents) const {
    MovingObstacle<Scalar> o;
    o.position = position();
    o.velocity = velocity();
    o.half_extents = half_extents;
    o.time = time_;
    return o;
  }
  std::size_t rejected_updates() const { return rejected_; }
  const Params& params() const { return params_; }

 private:
  void predict_to(Scalar time) {
    const Scalar dt = time - time_;
    if (!(dt > Scalar(0))) return;
    state_.col(0) += dt * state_.col(1);
    Eigen::Matrix<Scalar, 2, 2> f;
    f << Scalar(1), dt, Scalar(0), Scalar(1);
    const Scalar s2 = params_.process_noise * params_.process_noise;
    const Scalar dt2 = dt * dt;
    Eigen::Matrix<Scalar, 2, 2> q;
    q << dt2 * dt2 / Scalar(4), dt2 * dt / Scalar(2), dt2 * dt / Scalar(2), dt2;
    covariance_ = (f * covariance_ * f.transpose() + s2 * q).eval();
  }

  Params params_;
  Eigen::Matrix<Scalar, 3, 2> state_ = Eigen::Matrix<Scalar, 3, 2>::Zero();
  Eigen::Matrix<Scalar, 2, 2> covariance_ = Eigen::Matrix<Scalar, 2, 2>::Zero();
  Scalar time_ = Scalar(0);
  bool initialized_ = false;
  std::size_t rejected_ = 0;
};

/// Time-aware field: d(p, t) = min(d_static(p), min_k d_box_k(p, t)), where box k has centre
/// position_at(t) and half extents half_extents + inflation + uncertainty_growth |t - time_k|.
/// Also a static field: d(p) = d(p, reference_time()), the obstacles' newest time, for
/// callers without a clock. Holds a reference to the static field, which must outlive it.
/// Queries do not allocate. NaN/inf in an obstacle propagates into d (the planner then
/// reports field_non_finite); validate() names it up front.
template <typename StaticField, typename Scalar = double>
class DynamicField {
 public:
  struct Params {
    /// m added to every half extent: the drone's tracking error and the centroid's bias
    /// (a depth camera sees only the near faces, so the centroid sits ~1/4 size too close).
    Scalar inflation = Scalar(0.1);
    /// m/s: the inflation grows by this per second of prediction |t - time_k|, covering a
    /// velocity error of this size (about 2 sigma of a converged ConstantVelocityFilter).
    Scalar uncertainty_growth = Scalar(0.1);
  };

  DynamicField(const StaticField& static_field, std::vector<MovingObstacle<Scalar>> obstacles,
               Params params = {})
      : static_(&static_field), obstacles_(std::move(obstacles)), params_(params) {
    UNDERSTORY_REQUIRE_DISTANCE_FIELD(StaticField, Scalar);
    if (!obstacles_.empty()) {
      reference_time_ = obstacles_.front().time;
      for (const MovingObstacle<Scalar>& o : obstacles_)
        reference_time_ = std::max(reference_time_, o.time);
    }
  }

  /// success; non_finite_input for a NaN/inf in an obstacle or parameter; invalid_parameters
  /// for a negative half extent, inflation or growth.
  Status validate() const {
    if (!std::isfinite(params_.inflation) || !std::isfinite(params_.uncertainty_growth))
      return Status::non_finite_input;
    for (const MovingObstacle<Scalar>& o : obstacles_) {
      if (!o.position.allFinite() || !o.velocity.allFinite() || !o.half_extents.allFinite() ||
          !std::isfinite(o.time))
        return Status::non_finite_input;
      if ((o.half_extents.array() < Scalar(0)).any()) return Status::invalid_parameters;
    }
    if (params_.inflation < Scalar(0) || params_.uncertainty_growth < Scalar(0))
      return Status::invalid_parameters;
    return Status::success;
  }

  /// Signed distance (m) at p and time t (s) and its spatial gradient.
  Scalar operator()(const Vector3<Scalar>& p, Scalar t, Vector3<Scalar>* gradient) const {
    return evaluate(p, t, gradient, nullptr);
  }
  /// As above, plus the spatial Hessian (the box's exact one, or the static field's).
  Scalar operator()(const Vector3<Scalar>& p, Scalar t, Vector3<Scalar>* gradient,
                    Matrix3<Scalar>* hessian) const {
    return evaluate(p, t, gradient, hessian);
  }
  /// Static view at reference_time().
  Scalar operator()(const Vector3<Scalar>& p, Vector3<Scalar>* gradient) const {
    return evaluate(p, reference_time_, gradient, nullptr);
  }
  Scalar operator()(const Vector3<Scalar>& p, Vector3<Scalar>* gradient,
                    Matrix3<Scalar>* hessian) const {
    return evaluate(p, reference_time_, gradient, hessian);
  }

  /// <= d(p, t) for every t in [t0, t1] (s; swapped if t1 < t0). Box k over the window lies
  /// inside the axis-aligned hull of its two end boxes, each with the window's largest
  /// inflation, and the signed distance to a superset is no larger (docs/moving_obstacles.md).
  /// Exact for motion along one axis. 1-Lipschitz in p, like d.
  Scalar lower_bound(const Vector3<Scalar>& p, Scalar t0, Scalar t1) const {
    if (t1 < t0) std::swap(t0, t1);
    Scalar d = field_distance<Scalar>(*static_, p, nullptr);
    for (const MovingObstacle<Scalar>& o : obstacles_) {
      const Scalar grow = std::max(std::abs(t0 - o.time), std::abs(t1 - o.time));
      const Vector3<Scalar> c0 = o.position_at(t0), c1 = o.position_at(t1);
      const Vector3<Scalar> half = o.half_extents.array() +
                                   (params_.inflation + params_.uncertainty_growth * grow) +
                                   (Scalar(0.5) * (c1 - c0)).cwiseAbs().array();
      const Scalar db =
          box_signed_distance<Scalar>(Vector3<Scalar>(p - Scalar(0.5) * (c0 + c1)), half, nullptr);
      if (!(db >= d)) d = db;  // NaN from an obstacle propagates
    }
    return d;
  }

  /// min over the moving boxes only (+inf without obstacles), with gradient/Hessian.
  Scalar moving_distance(const Vector3<Scalar>& p, Scalar t, Vector3<Scalar>* gradient = nullptr,
                         Matrix3<Scalar>* hessian = nullptr) const {
    std::size_t best = obstacles_.size();
    Scalar d = std::numeric_limits<Scalar>::infinity();
    for (std::size_t k = 0; k < obstacles_.size(); ++k) {
      const Scalar dk = box_distance(k, p, t, nullptr, nullptr);
      if (!(dk >= d)) {
        d = dk;
        best = k;
      }
    }
    if (best < obstacles_.size() && (gradient || hessian)) {
      box_distance(best, p, t, gradient, hessian);
    } else if (best == obstacles_.size()) {
      if (gradient) gradient->setZero();
      if (hessian) hessian->setZero();
    }
    return d;
  }

  /// s, the newest obstacle time (0 without obstacles).
  Scalar reference_time() const { return reference_time_; }
  const std::vector<MovingObstacle<Scalar>>& obstacles() const { return obstacles_; }
  const Params& params() const { return params_; }
  const StaticField& static_field() const { return *static_; }

 private:
  Scalar box_distance(std::size_t k, const Vector3<Scalar>& p, Scalar t, Vector3<Scalar>* gradient,
                      Matrix3<Scalar>* hessian) const {
    const MovingObstacle<Scalar>& o = obstacles_[k];
    const Scalar grow = params_.inflation + params_.uncertainty_growth * std::abs(t - o.time);
    const Vector3<Scalar> half = o.half_extents.array() + grow;
    return box_signed_distance<Scalar>(Vector3<Scalar>(p - o.position_at(t)), half, gradient,
                                       hessian);
  }

  Scalar evaluate(const Vector3<Scalar>& p, Scalar t, Vector3<Scalar>* gradient,
                  Matrix3<Scalar>* hessian) const {
    Vector3<Scalar> g_box;
    Matrix3<Scalar> h_box;
    const Scalar d_box =
        moving_distance(p, t, gradient ? &g_box : nullptr, hessian ? &h_box : nullptr);
    if constexpr (has_hessian_v<StaticField, Scalar>) {
      Vector3<Scalar> g_static;
      Matrix3<Scalar> h_static;
      const Scalar d_static =
          hessian ? field_distance_hessian<Scalar>(*static_, p, &g_static, &h_static)
                  : field_distance<Scalar>(*static_, p, gradient ? &g_static : nullptr);
      return pick(d_static, g_static, h_static, d_box, g_box, h_box, gradient, hessian);
    } else {
      Vector3<Scalar> g_static;
      Matrix3<Scalar> h_static;
      Scalar d_static =
          field_distance<Scalar>(*static_, p, gradient || hessian ? &g_static : nullptr);
      // The fallback Hessian costs six gradient queries: only when the static field wins.
      if (hessian && !(d_box < d_static))
        d_static = field_distance_hessian<Scalar>(*static_, p, &g_static, &h_static);
      return pick(d_static, g_static, h_static, d_box, g_box, h_box, gradient, hessian);
    }
  }

  static Scalar pick(Scalar d_static, const Vector3<Scalar>& g_static,
                     const Matrix3<Scalar>& h_static, Scalar d_box, const Vector3<Scalar>& g_box,
                     const Matrix3<Scalar>& h_box, Vector3<Scalar>* gradient,
                     Matrix3<Scalar>* hessian) {
    // Ties go to the static field; a NaN from either side propagates.
    if (d_box < d_static || std::isnan(d_box)) {
      if (gradient) *gradient = g_box;
      if (hessian) *hessian = h_box;
      return d_box;
    }
    if (gradient) *gradient = g_static;
    if (hessian) *hessian = h_static;
    return d_static;
  }

  const StaticField* static_;
  std::vector<MovingObstacle<Scalar>> obstacles_;
  Params params_;
  Scalar reference_time_ = Scalar(0);
};

}  // namespace understory
