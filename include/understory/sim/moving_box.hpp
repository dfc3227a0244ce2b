#pragma once
// A moving obstacle of the true world (issue 9, paper 4.5): an axis-aligned box translating at
// constant velocity, e.g. the paper's 0.5 m cube crossing the drone's path. This is the
// simulation's ground truth, seen by the DepthCamera and used by the crash check; the planner
// never sees it (in predictive mode it sees a track estimated from the camera's hits).
//
// Geometry (box B(t) = {x : |x - c(t)|_i <= h_i}, c(t) = position + velocity (t - time)):
//   signed distance   d(p, t) = |max(|p - c(t)| - h, 0)| + min(max_i (|p - c(t)|_i - h_i), 0)
//   ray entry         slab method: t_near = max_i min(t_i-, t_i+), t_far = min_i max(t_i-, t_i+)
//   segment clearance a sample segment [p0, p1] over [t0, t1], in the box's frame, is the
//                     straight segment [p0 - c(t0), p1 - c(t1)] (c is linear in t); the signed
//                     distance to a convex set is convex along a segment, so a ternary search
//                     finds its minimum (as metrics.hpp does for trunks).

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "understory/core/types.hpp"
#include "understory/sim/metrics.hpp"

namespace understory {

/// A box translating at constant velocity. Defaults: the paper's 0.5 m cube at rest at the
/// origin.
template <typename Scalar = double>
struct MovingBox {
  Vector3<Scalar> position = Vector3<Scalar>::Zero();  ///< m, centre at time `time`
  Vector3<Scalar> velocity = Vector3<Scalar>::Zero();  ///< m/s
  Vector3<Scalar> half_extents = Vector3<Scalar>::Constant(Scalar(0.25));  ///< m, > 0
  Scalar time = Scalar(0);                                                 ///< s

  /// Centre at time t (s).
  Vector3<Scalar> position_at(Scalar t) const { return position + (t - time) * velocity; }

  /// False for NaN/inf members or a non-positive half extent.
  bool valid() const {
    using std::isfinite;
    return position.allFinite() && velocity.allFinite() && half_extents.allFinite() &&
           isfinite(time) && (half_extents.array() > Scalar(0)).all();
  }
};

/// Signed distance (m) from p to the box with the given centre and half extents, negative
/// inside (the formula in the file comment).
template <typename Scalar>
Scalar aabb_signed_distance(const Vector3<Scalar>& centre, const Vector3<Scalar>& half_extents,
                            const Vector3<Scalar>& p) {
  const Vector3<Scalar> q = (p - centre).cwiseAbs() - half_extents;
  return q.cwiseMax(Scalar(0)).norm() + std::min(q.maxCoeff(), Scalar(0));
}

/// Signed distance (m) from p to the moving box at time t (s).
template <typename Scalar>
Scalar moving_box_distance(const MovingBox<Scalar>& box, const Vector3<Scalar>& p, Scalar t) {
  return aabb_signed_distance(box.position_at(t), box.half_extents, p);
}

/// Distance s >= 0 along the ray o + s d to the first point of the solid box, or +inf when the
/// ray misses it or starts inside it (as ray_trunk_distance: a camera inside an obstacle sees
/// nothing of it). Slab method; a zero direction component is handled as "inside the slab or
/// never": its bounds become -inf/+inf (or the ray misses) without dividing by zero.
template <typename Scalar>
Scalar ray_box_distance(const Vector3<Scalar>& centre, const Vector3<Scalar>& half_extents,
                        const Vector3<Scalar>& o, const Vector3<Scalar>& d) {
  constexpr Scalar inf = std::numeric_limits<Scalar>::infinity();
  Scalar t_near = -inf, t_far = inf;
  bool inside = true;
  for (int k = 0; k < 3; ++k) {
    const Scalar lo = centre[k] - half_extents[k] - o[k];
    const Scalar hi = centre[k] + half_extents[k] - o[k];
    if (lo > Scalar(0) || hi < Scalar(0)) inside = false;
    if (d[k] == Scalar(0)) {
      if (lo > Scalar(0) || hi < Scalar(0)) return inf;  // parallel to the slab, outside it
      continue;
    }
    Scalar a = lo / d[k], b = hi / d[k];
    if (a > b) std::swap(a, b);
    t_near = std::max(t_near, a);
    t_far = std::min(t_far, b);
  }
  if (inside || t_near > t_far || t_near < Scalar(0)) return inf;
  return t_near;
}

/// Minimum over a sample segment (p0 at t0, p1 at t1) of the signed distance to the moving box
/// (m): the relative segment of the file comment, closed form at the ends plus a 100-step
/// ternary search (bracket shrinks by (2/3)^100).
inline double segment_moving_box_clearance(const MovingBox<double>& box, const Eigen::Vector3d& p0,
                                           double t0, const Eigen::Vector3d& p1, double t1) {
  const Eigen::Vector3d a = p0 - box.position_at(t0);
  const Eigen::Vector3d b = p1 - box.position_at(t1);
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  auto d = [&](double s) {
    return aabb_signed_distance<double>(zero, box.half_extents, Eigen::Vector3d(a + s * (b - a)));
  };
  double lo = 0.0, hi = 1.0;
  for (int k = 0; k < 100; ++k) {
    const double m1 = lo + (hi - lo) / 3.0, m2 = hi - (hi - lo) / 3.0;
    if (d(m1) <= d(m2)) {
      hi = m2;
    } else {
      lo = m1;
    }
  }
  return std::min({d(0.0), d(1.0), d(0.5 * (lo + hi))});
}

/// Minimum over the flown polyline of the distance to every moving box (m), and the start time
/// of the segment where it occurs; +inf without boxes. A single sample is checked as a point.
inline double min_moving_box_clearance(const std::vector<FlightSample>& samples,
                                       const std::vector<MovingBox<double>>& boxes,
                                       double* at_time_s = nullptr) {
  double best = std::numeric_limits<double>::infinity(), when = 0.0;
  for (const auto& box : boxes) {
    if (samples.size() == 1) {
      const double c = moving_box_distance(box, samples[0].state.position, samples[0].time_s);
      if (c < best) {
        best = c;
        when = samples[0].time_s;
      }
    }
    for (std::size_t i = 0; i + 1 < samples.size(); ++i) {
      const double c =
          segment_moving_box_clearance(box, samples[i].state.position, samples[i].time_s,
                                       samples[i + 1].state.position, samples[i + 1].time_s);
      if (c < best) {
        best = c;
        when = samples[i].time_s;
      }
    }
  }
  if (at_time_s) *at_time_s = when;
  return best;
}

}  // namespace understory
