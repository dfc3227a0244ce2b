#pragma once
// How well a flight kept a clearance-bounded speed limit (issue 19), judged on the flown (true)
// states against the true obstacles, not on the plan against the map:
//   ratio(t) = |v(t)| / v_limit(d_true(t)),  d_true = distance to the nearest trunk surface or
//   the ground plane (m), v_limit the raw limit (no planning margins, no tolerance);
//   blur(t)  = |v(t)| t_exp f / d_true(t)  (px), the motion-blur bound of cost/speed_limit.hpp.

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "understory/cost/speed_limit.hpp"
#include "understory/sim/flight.hpp"
#include "understory/sim/metrics.hpp"

namespace understory {

/// SpeedLimitParams::field_error (m) for the simulation's map (fly(): a VoxelEsdf at
/// `resolution_m` whose occupied voxels hold the camera's surface hits; distances between voxel
/// centres, trilinearly interpolated). A hit lies anywhere in its voxel, up to half a voxel
/// diagonal from the centre the map measures to; that is the over-read this returns. The
/// interpolation can add up to as much again in the worst case (speed_limit.hpp); the flights of
/// docs/speed_limit.md measure how much of it shows.
inline double sim_map_field_error(double resolution_m) {
  return 0.5 * std::sqrt(3.0) * resolution_m;
}

/// Lowers the floor of fly()'s map window to 0.5 m below a flat ground at `ground_z` (m),
/// keeping its top, so that the map holds the ground (map_window_floor with a 0.5 m margin).
/// fly() does the same itself by default (FlightParams::ground_margin_m); this makes it
/// explicit in the parameters, e.g. for a flight with ground_margin_m < 0 or a ground the
/// world does not have.
inline void map_the_ground(FlightParams& params, double ground_z) {
  map_window_floor(ground_z, 0.5, params.planner.resolution, params.map_min_z, params.map_size.z());
}

struct SpeedLimitFlightMetrics {
  double max_ratio =
      0.0;  ///< max |v| / v_limit(d_true) over the samples (+inf: v > 0 at v_limit 0)
  double max_ratio_time_s = 0.0;       ///< s, where it was reached
  double max_ratio_clearance_m = 0.0;  ///< m, d_true there
  double max_blur_px = 0.0;  ///< max |v| t_exp f / d_true (px); 0 without exposure and focal
  int samples_over = 0;      ///< samples with ratio > 1 + tolerance
};

/// Over every sample; tolerance only sets samples_over. `truth(p)` is d_true (m) at p.
/// exposure_s, focal_px (s, px) > 0 give the blur column; 0 leaves it 0.
template <typename Truth>
SpeedLimitFlightMetrics speed_limit_metrics(const std::vector<FlightSample>& samples,
                                            const Truth& truth, const SpeedLimit<double>& limit,
                                            double tolerance = 0.05, double exposure_s = 0.0,
                                            double focal_px = 0.0) {
  SpeedLimitFlightMetrics m;
  for (const FlightSample& s : samples) {
    const double d = truth(s.state.position);
    const double speed = s.state.velocity.norm();
    const double v_limit = limit(d);
    const double ratio = speed > 0.0 ? speed / v_limit : 0.0;
    if (ratio > m.max_ratio) {
      m.max_ratio = ratio;
      m.max_ratio_time_s = s.time_s;
      m.max_ratio_clearance_m = d;
    }
    if (ratio > 1.0 + tolerance) ++m.samples_over;
    if (exposure_s > 0.0 && focal_px > 0.0 && speed > 0.0)
      m.max_blur_px = std::max(m.max_blur_px, d > 0.0 ? speed * exposure_s * focal_px / d
                                                      : std::numeric_limits<double>::infinity());
  }
  return m;
}

/// The same with d_true = the distance to the nearest trunk surface or the ground plane.
inline SpeedLimitFlightMetrics speed_limit_metrics(const std::vector<FlightSample>& samples,
                                                   const std::vector<Trunk<double>>& trunks,
                                                   std::optional<double> ground_height,
                                                   const SpeedLimit<double>& limit,
                                                   double tolerance = 0.05, double exposure_s = 0.0,
                                                   double focal_px = 0.0) {
  auto truth = [&](const Eigen::Vector3d& p) {
    double d = nearest_trunk_distance(trunks, p);
    if (ground_height) d = std::min(d, p.z() - *ground_height);
    return d;
  };
  return speed_limit_metrics(samples, truth, limit, tolerance, exposure_s, focal_px);
}

}  // namespace understory
