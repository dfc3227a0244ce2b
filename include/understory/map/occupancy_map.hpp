#pragma once
// A probabilistic occupancy map in a rolling voxel window: log-odds per voxel with OctoMap's
// sensor model (Hornung et al. 2013) and its defaults, unknown / occluded / free / occupied
// states, insertion of point clouds and depth images by exact ray casting (map/ray_cast.hpp),
// and a record of the voxels whose state changed, which map/esdf_map.hpp turns into
// incremental distance updates. docs/map.md is the user documentation.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <new>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "understory/core/status.hpp"
#include "understory/core/types.hpp"
#include "understory/map/ray_cast.hpp"

namespace understory {

/// What the map knows about a voxel.
enum class VoxelState : std::uint8_t {
  unknown = 0,   ///< never observed
  occluded = 1,  ///< never observed, but within occlusion_depth behind an observed surface
  free = 2,      ///< observed, occupancy probability below the threshold
  occupied = 3,  ///< observed, occupancy probability at or above the threshold
};

/// Pinhole camera intrinsics (pixels), OpenCV convention: pixel (u, v) (column, row) has its
/// centre at (u, v); the camera frame has x right, y down, z forward (the optical axis).
struct PinholeIntrinsics {
  double fx = 0.0, fy = 0.0;  ///< focal lengths (pixels), > 0
  double cx = 0.0, cy = 0.0;  ///< principal point (pixels)
};

/// What one insertion did. Counts are of input points (pixels for a depth image).
struct InsertResult {
  Status status = Status::success;
  std::string message;       ///< empty on success; says what to change otherwise
  std::size_t inserted = 0;  ///< points used (a hit, a max-range free ray or a no-return ray)
  std::size_t skipped_non_finite = 0;    ///< NaN/inf coordinates or depths
  std::size_t skipped_no_return = 0;     ///< depth pixels equal to 0 (the sensor's "no data")
  std::size_t no_return_rays = 0;        ///< depth pixels equal to 0 cleared up to no_return_range
  std::size_t skipped_out_of_range = 0;  ///< depth pixels outside [min_range, max_range]
  std::size_t rays_cast = 0;             ///< rays traversed (one per distinct end voxel)
  std::size_t voxels_updated = 0;        ///< voxels whose log-odds changed
  std::size_t state_changes = 0;         ///< voxels whose VoxelState changed
};

class OccupancyMap {
 public:
  struct Params {
    /// Corner (m) of voxel (0,0,0); voxel (i,j,k) spans origin + resolution * [i, i+1) x ...
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    double resolution = 0.1;                               ///< voxel edge (m)
    Eigen::Vector3i size = Eigen::Vector3i(200, 200, 50);  ///< voxels per axis (20 x 20 x 5 m)
    /// Sensor model (OctoMap's defaults): probability that a voxel holding an end point is
    /// occupied, that a voxel a ray passes through is, the clamping bounds of a voxel's
    /// probability (so it can change its mind within a few scans) and the probability at or
    /// above which a voxel counts as occupied.
    double prob_hit = 0.7;
    double prob_miss = 0.4;
    double clamp_min = 0.1192;
    double clamp_max = 0.971;
    double occupancy_threshold = 0.5;
    /// Points farther than this from the sensor (m) are not hits: their rays mark free space
    /// up to max_range only. +inf: no limit.
    double max_range = std::numeric_limits<double>::infinity();
    /// Depth pixels below this depth (m) are skipped (a camera's minimum range).
    double min_range = 0.0;
    /// Depth pixels at 0 (no return) clear free space along their ray up to this range (m,
    /// Euclidean from the camera, at most max_range), as a max-range point does; 0 skips them. A
    /// stereo camera reports 0 both where nothing is in range and where matching failed (dropouts),
    /// so this is a statement about the sensor: docs/map.md, "Noisy depth cameras".
    double no_return_range = 0.0;
    /// Unknown voxels up to this distance (m) behind a hit along its ray become
    /// VoxelState::occluded (the inside of a trunk seen from outside); 0 disables.
    double occlusion_depth = 1.0;
    /// The window's buffers may not need more than this many bytes (memory_bytes()).
    std::size_t max_bytes = std::size_t(512) << 20;
  };

  /// Bytes the map's buffers need for a window of `size` voxels (0 for a size < 1).
  static double bytes_for(const Eigen::Vector3i& size) {
    if ((size.array() < 1).any()) return 0.0;
    // log-odds (float), state, listed, scan flags (bytes), touched and changed lists (uint32).
    return static_cast<double>(size.x()) * size.y() * size.z() * (4 + 1 + 1 + 1 + 4 + 4);
  }

  /// Allocates every buffer once; no later call allocates. Invalid parameters set status()
  /// and message() and give an empty window (every insertion is refused, every voxel is
  /// unknown).
  explicit OccupancyMap(const Params& params) : params_(params) {
    status_ = validate(params_, message_);
    if (status_ != Status::success) {
      params_.size = Eigen::Vector3i::Zero();
      if (!params_.origin.allFinite()) params_.origin.setZero();
      if (!(params_.resolution > 0.0) || !std::isfinite(params_.resolution))
        params_.resolution = 0.1;
    }
    nx_ = std::max(params_.size.x(), 0);
    ny_ = std::max(params_.size.y(), 0);
    nz_ = std::max(params_.size.z(), 0);
    try {
      const std::size_t n = voxel_count();
      log_odds_.assign(n, 0.0f);
      state_.assign(n, static_cast<std::uint8_t>(VoxelState::unknown));
      flags_.assign(n, 0);
      touched_.reserve(n);
      changed_list_.reserve(n);
      listed_.assign(n, 0);
    } catch (const std::bad_alloc&) {
      // A failed growth leaves each vector as it was; drop those already sized.
      status_ = Status::invalid_parameters;
      message_ = "allocating the window's buffers failed: shrink size";
      params_.size = Eigen::Vector3i::Zero();
      nx_ = ny_ = nz_ = 0;
      std::vector<float>().swap(log_odds_);
      for (auto* v : {&state_, &flags_, &listed_}) std::vector<std::uint8_t>().swap(*v);
      for (auto* v : {&touched_, &changed_list_}) std::vector<std::uint32_t>().swap(*v);
    }
    base_origin_ = params_.origin;
    log_hit_ = logit(params_.prob_hit);
    log_miss_ = logit(params_.prob_miss);
    log_min_ = logit(params_.clamp_min);
    log_max_ = logit(params_.clamp_max);
    log_threshold_ = logit(params_.occupancy_threshold);
  }

  Status status() const { return status_; }
  /// Why status() is not success (names the parameter and its valid range).
  const std::string& message() const { return message_; }
  const Params& params() const { return params_; }
  const Eigen::Vector3i& size() const { return params_.size; }
  double resolution() const { return params_.resolution; }
  /// Corner (m) of voxel (0,0,0), after every recenter().
  const Eigen::Vector3d& origin() const { return params_.origin; }
  /// Bytes held by the map's buffers.
  double memory_bytes() const { return bytes_for(params_.size); }
  std::size_t voxel_count() const {
    return static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_) *
           static_cast<std::size_t>(nz_);
  }

  bool in_window(const Eigen::Vector3i& v) const {
    return v.x() >= 0 && v.y() >= 0 && v.z() >= 0 && v.x() < nx_ && v.y() < ny_ && v.z() < nz_;
  }
  /// Voxel containing p (m); false when p is outside the window or not finite.
  bool voxel_of(const Eigen::Vector3d& p, Eigen::Vector3i& v) const {
    const Eigen::Vector3d u = to_grid(p);
    for (int a = 0; a < 3; ++a) {
      const double f = std::floor(u[a]);
      if (!(f >= 0.0 && f < static_cast<double>(params_.size[a]))) return false;
      v[a] = static_cast<int>(f);
    }
    return true;
  }
  /// Centre (m) of a voxel.
  Eigen::Vector3d voxel_center(const Eigen::Vector3i& v) const {
    return params_.origin +
           params_.resolution * (v.cast<double>() + Eigen::Vector3d::Constant(0.5));
  }
  /// State of a voxel; unknown outside the window.
  VoxelState state(const Eigen::Vector3i& v) const {
    return in_window(v) ? static_cast<VoxelState>(state_[index(v)]) : VoxelState::unknown;
  }
  /// State of the voxel containing p (m); unknown outside the window or for NaN.
  VoxelState state_at(const Eigen::Vector3d& p) const {
    Eigen::Vector3i v;
    return voxel_of(p, v) ? state(v) : VoxelState::unknown;
  }
  /// Log-odds of a voxel (0 when unknown, occluded or outside the window).
  float log_odds(const Eigen::Vector3i& v) const {
    return in_window(v) ? log_odds_[index(v)] : 0.0f;
  }
  /// Occupancy probability of a voxel (0.5 when never observed).
  double probability(const Eigen::Vector3i& v) const {
    return 1.0 / (1.0 + std::exp(-static_cast<double>(log_odds(v))));
  }
  /// Raw state array (x fastest, then y, then z), for the distance field.
  const std::uint8_t* states() const { return state_.data(); }

  /// Integrates one scan: for each point, the voxels its ray from sensor_origin (m) passes
  /// through get a miss and its end voxel a hit (points beyond max_range: misses up to
  /// max_range, no hit). Per scan, as OctoMap's computeUpdate: each voxel is updated at most
  /// once and a hit wins over a miss. One ray is cast per distinct end voxel (to the first
  /// point that fell in it), and for points outside the window one per voxel through which
  /// rays leave it (the first such point's ray): later points only add their hit. Rays are
  /// clipped to the window; points outside it still clear the part of their ray inside it. NaN/inf
  /// points are skipped and counted; a non-finite origin refuses the scan (non_finite_input). No
  /// allocation.
  template <typename PointRange>
  InsertResult insert_point_cloud(const PointRange& points, const Eigen::Vector3d& sensor_origin) {
    InsertResult r;
    if (!begin_scan(r, sensor_origin.allFinite(), "insert_point_cloud: the sensor origin"))
      return r;
    const Eigen::Vector3d sensor = to_grid(sensor_origin);
    scan_sensor_ = sensor;
    const double max_range2 = params_.max_range * params_.max_range;
    const EndVoxels ends = end_voxels();
    std::size_t hits = 0;  // points ending inside the window in a voxel reached already
    for (const auto& p_in : points) {
      const Eigen::Vector3d p = p_in.template cast<double>();
      if (!p.allFinite()) {
        ++r.skipped_non_finite;
        continue;
      }
      const Eigen::Vector3d ray = p - sensor_origin;
      const double range2 = ray.squaredNorm();
      if (range2 > max_range2) {  // free up to max_range, no hit
        integrate_ray(sensor,
                      to_grid(sensor_origin + ray * (params_.max_range / std::sqrt(range2))), false,
                      r);
      } else {
        const Eigen::Vector3d end = to_grid(p);
        const std::ptrdiff_t e = ends.index(end);
        if (e >= 0 && ends.reached(e)) {
          ++hits;
          continue;
        }
        integrate_ray(sensor, end, true, r);
      }
    }
    r.inserted += hits;
    end_scan(r);
    return r;
  }

  /// Integrates a depth image: depth[v * width + u] is the z-depth (m, along the optical
  /// axis) of pixel (u, v); camera_pose maps camera-frame points (x right, y down, z forward)
  /// to the world. Pixels at 0 (no return), NaN/inf, or outside [min_range, max_range] are
  /// skipped and counted; the rest are back-projected and inserted as insert_point_cloud
  /// does. invalid_parameters for a non-positive width/height or focal length, or a null
  /// image; non_finite_input for a NaN/inf pose or intrinsics. No allocation.
  InsertResult insert_depth_image(const float* depth, int width, int height,
                                  const PinholeIntrinsics& intrinsics,
                                  const Eigen::Isometry3d& camera_pose) {
    InsertResult r;
    const bool finite = camera_pose.matrix().allFinite() && std::isfinite(intrinsics.fx) &&
                        std::isfinite(intrinsics.fy) && std::isfinite(intrinsics.cx) &&
                        std::isfinite(intrinsics.cy);
    if (!begin_scan(r, finite, "insert_depth_image: the camera pose or the intrinsics")) return r;
    if (depth == nullptr || width < 1 || height < 1 || !(intrinsics.fx > 0.0) ||
        !(intrinsics.fy > 0.0)) {
      r.status = Status::invalid_parameters;
      r.message = "insert_depth_image: needs an image, width >= 1, height >= 1, fx > 0, fy > 0";
      return r;
    }
    // In grid units (voxels from the window's corner): pixel (u, v) at depth z lands at
    // sensor + z * (row_direction(v) + u * column_step).
    const double inv_res = 1.0 / params_.resolution;
    const Eigen::Matrix3d to_grid_rotation = camera_pose.linear() * inv_res;
    const Eigen::Vector3d sensor = to_grid(camera_pose.translation());
    scan_sensor_ = sensor;
    const double inv_fx = 1.0 / intrinsics.fx, inv_fy = 1.0 / intrinsics.fy;
    const Eigen::Vector3d column_step = to_grid_rotation.col(0) * inv_fx;
    const double no_return_range_grid =
        std::min(params_.no_return_range, params_.max_range) * inv_res;
    const double min_range = params_.min_range, max_range = params_.max_range;
    const EndVoxels ends = end_voxels();
    std::size_t hits = 0;  // pixels ending inside the window in a voxel reached already
    for (int v = 0; v < height; ++v) {
      const Eigen::Vector3d row_direction =
          to_grid_rotation *
          Eigen::Vector3d(-intrinsics.cx * inv_fx, (v - intrinsics.cy) * inv_fy, 1.0);
      const float* row = depth + static_cast<std::size_t>(v) * static_cast<std::size_t>(width);
      for (int u = 0; u < width; ++u) {
        const double z = row[u];
        if (!std::isfinite(z)) {
          ++r.skipped_non_finite;
          continue;
        }
        if (z == 0.0) {
          if (no_return_range_grid > 0.0) {
            const Eigen::Vector3d direction = row_direction + u * column_step;
            ++r.no_return_rays;
            integrate_ray(sensor, sensor + direction * (no_return_range_grid / direction.norm()),
                          false, r);
          } else {
            ++r.skipped_no_return;
          }
          continue;
        }
        if (z < min_range || z > max_range) {
          ++r.skipped_out_of_range;
          continue;
        }
        const Eigen::Vector3d end = sensor + z * (row_direction + u * column_step);
        // Most pixels end in a voxel that a ray of this scan reached already: only the hit to
        // add, inline, with the window's constants in locals.
        const std::ptrdiff_t e = ends.index(end);
        if (e >= 0 && ends.reached(e)) {
          ++hits;
          continue;
        }
        integrate_ray(sensor, end, true, r);
      }
    }
    r.inserted += hits;
    end_scan(r);
    return r;
  }

  /// Rolling window: moves the window so its origin is new_origin (m) rounded to a whole
  /// number of voxels from the construction origin (the lattice never drifts). Voxels that
  /// stay keep their state; voxels that leave are forgotten; newly exposed ones are unknown.
  /// non_finite_input for NaN/inf, invalid_parameters for an origin beyond 1e7 m (voxel
  /// indices would lose precision); the map is left exactly as it was in both cases. No
  /// allocation.
  Status recenter(const Eigen::Vector3d& new_origin) {
    if (!new_origin.allFinite()) return Status::non_finite_input;
    if (voxel_count() == 0) return status_;
    if ((new_origin.array().abs() > 1e7).any()) return Status::invalid_parameters;
    Eigen::Vector3i shift;
    Eigen::Vector3d origin;
    for (int a = 0; a < 3; ++a) {
      const double lattice = std::round((new_origin[a] - base_origin_[a]) / params_.resolution);
      origin[a] = base_origin_[a] + params_.resolution * lattice;
      const double s = std::round((origin[a] - params_.origin[a]) / params_.resolution);
      const double limit = static_cast<double>(params_.size[a]);
      shift[a] = static_cast<int>(std::max(-limit, std::min(limit, s)));
    }
    params_.origin = origin;
    if (shift.isZero()) return Status::success;
    shift_grid(log_odds_, shift, 0.0f);
    shift_grid(state_, shift, static_cast<std::uint8_t>(VoxelState::unknown));
    if (!pending_shift_.isZero() || (shift.array().abs() >= params_.size.array()).any())
      full_change_ = true;
    pending_shift_ += shift;
    // Listed changes move with the window; those that left it are dropped.
    shift_grid(listed_, shift, std::uint8_t(0));
    std::size_t kept = 0;
    for (const std::uint32_t i : changed_list_) {
      const Eigen::Vector3i v = voxel_at(i) - shift;
      if (in_window(v)) changed_list_[kept++] = static_cast<std::uint32_t>(index(v));
    }
    changed_list_.resize(kept);
    return Status::success;
  }

  /// What changed since the last clear_changes(): the voxel shift of recenter() (new index
  /// = old index - shift; `full` when there were several, or one as large as the window, or
  /// a clear()) and the voxels whose state changed (current indices, x fastest, each once;
  /// the slabs a recenter exposed are not listed: a consumer knows them from the shift).
  struct Changes {
    Eigen::Vector3i shift = Eigen::Vector3i::Zero();
    bool full = false;                      ///< treat every voxel as changed
    const std::uint32_t* voxels = nullptr;  ///< valid until the map is modified
    std::size_t count = 0;
  };
  Changes changes() const {
    Changes c;
    c.shift = pending_shift_;
    c.full = full_change_;
    c.voxels = changed_list_.data();
    c.count = changed_list_.size();
    return c;
  }
  void clear_changes() {
    for (const std::uint32_t i : changed_list_) listed_[i] = 0;
    changed_list_.clear();
    pending_shift_.setZero();
    full_change_ = false;
  }

  /// Marks every voxel unknown (a full change).
  void clear() {
    std::fill(log_odds_.begin(), log_odds_.end(), 0.0f);
    std::fill(state_.begin(), state_.end(), static_cast<std::uint8_t>(VoxelState::unknown));
    full_change_ = true;
  }

  /// Sets one voxel's state directly (log-odds to the matching clamp bound, 0 for unknown
  /// and occluded), e.g. to declare the vehicle's own volume free at start-up. False outside
  /// the window.
  bool set_state(const Eigen::Vector3i& v, VoxelState s) {
    if (!in_window(v)) return false;
    const std::size_t i = index(v);
    log_odds_[i] = s == VoxelState::occupied ? log_max_ : s == VoxelState::free ? log_min_ : 0.0f;
    if (state_[i] != static_cast<std::uint8_t>(s)) {
      state_[i] = static_cast<std::uint8_t>(s);
      record_change(i);
    }
    return true;
  }

  /// Sets one voxel's log-odds (clamped to the clamping bounds) and its state by the
  /// threshold, as if observed (importing a map). Returns the new state; unknown (and
  /// nothing done) outside the window or for a NaN.
  VoxelState set_log_odds(const Eigen::Vector3i& v, float log_odds) {
    if (!in_window(v) || std::isnan(log_odds)) return VoxelState::unknown;
    const std::size_t i = index(v);
    log_odds_[i] = std::min(std::max(log_odds, log_min_), log_max_);
    const VoxelState s = log_odds_[i] >= log_threshold_ ? VoxelState::occupied : VoxelState::free;
    if (state_[i] != static_cast<std::uint8_t>(s)) {
      state_[i] = static_cast<std::uint8_t>(s);
      record_change(i);
    }
    return s;
  }

  /// Sets one voxel occupied with the given log-odds (raised to at least the threshold,
  /// clamped to the bounds), as an import does for a cell another map calls occupied. False
  /// outside the window or for a NaN.
  bool set_occupied_log_odds(const Eigen::Vector3i& v, float log_odds) {
    if (!in_window(v) || std::isnan(log_odds)) return false;
    const std::size_t i = index(v);
    log_odds_[i] = std::min(std::max(log_odds, log_threshold_), log_max_);
    if (state_[i] != static_cast<std::uint8_t>(VoxelState::occupied)) {
      state_[i] = static_cast<std::uint8_t>(VoxelState::occupied);
      record_change(i);
    }
    return true;
  }

  /// Declares every voxel whose centre is within radius (m) of center free (the space the
  /// vehicle occupies is free of obstacles). Returns the number of voxels set.
  std::size_t set_free_sphere(const Eigen::Vector3d& center, double radius) {
    if (!center.allFinite() || !(radius >= 0.0) || !std::isfinite(radius)) return 0;
    const Eigen::Vector3d u = to_grid(center);
    const double rv = radius / params_.resolution;
    std::size_t count = 0;
    Eigen::Vector3i lo, hi;
    for (int a = 0; a < 3; ++a) {
      lo[a] = static_cast<int>(std::max(0.0, std::floor(u[a] - rv)));
      hi[a] = static_cast<int>(std::min(params_.size[a] - 1.0, std::floor(u[a] + rv)));
    }
    for (int z = lo.z(); z <= hi.z(); ++z)
      for (int y = lo.y(); y <= hi.y(); ++y)
        for (int x = lo.x(); x <= hi.x(); ++x) {
          const Eigen::Vector3i v(x, y, z);
          if ((v.cast<double>() + Eigen::Vector3d::Constant(0.5) - u).squaredNorm() <= rv * rv) {
            set_state(v, VoxelState::free);
            ++count;
          }
        }
    return count;
  }

 private:
  static constexpr std::uint8_t kHit = 1, kMiss = 2, kRayEnd = 8;

  static float logit(double p) { return static_cast<float>(std::log(p / (1.0 - p))); }

  static Status validate(const Params& p, std::string& message) {
    const bool finite = p.origin.allFinite() && std::isfinite(p.resolution) &&
                        std::isfinite(p.prob_hit) && std::isfinite(p.prob_miss) &&
                        std::isfinite(p.clamp_min) && std::isfinite(p.clamp_max) &&
                        std::isfinite(p.occupancy_threshold) && !std::isnan(p.max_range) &&
                        std::isfinite(p.min_range) && std::isfinite(p.occlusion_depth) &&
                        std::isfinite(p.no_return_range);
    if (!finite) {
      message = "OccupancyMap: a parameter is NaN/inf (only max_range may be +inf)";
      return Status::non_finite_input;
    }
    auto fail = [&](const char* what) {
      message = what;
      return Status::invalid_parameters;
    };
    if (!(p.resolution > 0.0)) return fail("OccupancyMap: resolution must be > 0 m");
    if ((p.size.array() < 1).any()) return fail("OccupancyMap: every size must be >= 1 voxel");
    if (p.size.template cast<double>().squaredNorm() >= 1073741824.0)
      return fail("OccupancyMap: the window diagonal must be below 32768 voxels");
    if (bytes_for(p.size) > static_cast<double>(p.max_bytes)) {
      message = "OccupancyMap: the window needs " + std::to_string(bytes_for(p.size) / 1048576.0) +
                " MiB, above max_bytes (" + std::to_string(p.max_bytes / 1048576.0) +
                " MiB): shrink size or raise max_bytes";
      return Status::invalid_parameters;
    }
    if (!(p.prob_miss > 0.0 && p.prob_miss < 0.5 && p.prob_hit > 0.5 && p.prob_hit < 1.0))
      return fail("OccupancyMap: needs 0 < prob_miss < 0.5 < prob_hit < 1");
    if (!(p.clamp_min > 0.0 && p.clamp_min < p.occupancy_threshold &&
          p.occupancy_threshold < p.clamp_max && p.clamp_max < 1.0))
      return fail("OccupancyMap: needs 0 < clamp_min < occupancy_threshold < clamp_max < 1");
    if (!(p.max_range > 0.0) || p.min_range < 0.0 || p.min_range >= p.max_range)
      return fail("OccupancyMap: needs 0 <= min_range < max_range, max_range > 0");
    if (p.occlusion_depth < 0.0) return fail("OccupancyMap: occlusion_depth must be >= 0 m");
    if (p.no_return_range < 0.0) return fail("OccupancyMap: no_return_range must be >= 0 m");
    return Status::success;
  }

  std::size_t index(const Eigen::Vector3i& v) const {
    return static_cast<std::size_t>(v.x()) +
           static_cast<std::size_t>(nx_) *
               (static_cast<std::size_t>(v.y()) +
                static_cast<std::size_t>(ny_) * static_cast<std::size_t>(v.z()));
  }
  Eigen::Vector3i voxel_at(std::size_t i) const {
    const std::size_t x = i % static_cast<std::size_t>(nx_), yz = i / static_cast<std::size_t>(nx_);
    return Eigen::Vector3i(static_cast<int>(x),
                           static_cast<int>(yz % static_cast<std::size_t>(ny_)),
                           static_cast<int>(yz / static_cast<std::size_t>(ny_)));
  }
  void record_change(std::size_t i) {
    if (listed_[i]) return;
    listed_[i] = 1;
    changed_list_.push_back(static_cast<std::uint32_t>(i));
  }
  Eigen::Vector3d to_grid(const Eigen::Vector3d& p) const {
    return (p - params_.origin) * (1.0 / params_.resolution);
  }

  bool begin_scan(InsertResult& r, bool finite, const char* what) {
    if (status_ != Status::success) {
      r.status = status_;
      r.message = "the map was constructed with invalid parameters: " + message_;
      return false;
    }
    if (!finite) {
      r.status = Status::non_finite_input;
      r.message = std::string(what) + " is NaN/inf; the scan was not inserted";
      return false;
    }
    touched_.clear();
    return true;
  }

  // The end-voxel test of integrate_ray() with the window's constants in locals (a byte store
  // may alias any member, so members would be reloaded after each one).
  struct EndVoxels {
    double ex, ey, ez;
    std::size_t stride_y, stride_z;
    std::uint8_t* flags;
    // Linear index of the voxel holding `end` (grid units), -1 outside the window.
    std::ptrdiff_t index(const Eigen::Vector3d& end) const {
      // Truncation is floor for the non-negative coordinates this test lets through.
      if (!(end.x() >= 0.0 && end.y() >= 0.0 && end.z() >= 0.0 && end.x() < ex && end.y() < ey &&
            end.z() < ez))
        return -1;
      return static_cast<std::ptrdiff_t>(
          static_cast<std::size_t>(static_cast<int>(end.x())) +
          stride_y * static_cast<std::size_t>(static_cast<int>(end.y())) +
          stride_z * static_cast<std::size_t>(static_cast<int>(end.z())));
    }
    // True (and the hit added) when a ray of this scan was cast to voxel e already.
    bool reached(std::ptrdiff_t e) const {
      const std::uint8_t f = flags[e];
      if (!(f & kRayEnd)) return false;
      flags[e] = static_cast<std::uint8_t>(f | kHit);
      return true;
    }
  };
  EndVoxels end_voxels() {
    return EndVoxels{static_cast<double>(nx_),
                     static_cast<double>(ny_),
                     static_cast<double>(nz_),
                     static_cast<std::size_t>(nx_),
                     static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_),
                     flags_.data()};
  }

  // Flags of voxel i in this scan (0 if untouched; end_scan() resets them to 0).
  std::uint8_t flags(std::size_t i) const { return flags_[i]; }
  void touch(std::size_t i, std::uint8_t flag) {
    if (flags_[i] == 0) touched_.push_back(static_cast<std::uint32_t>(i));
    flags_[i] = static_cast<std::uint8_t>(flags_[i] | flag);
  }

  // One ray from `sensor` to `end` (grid units); `hit`: end is a return (else the free end
  // of a max-range ray). The per-point part, kept small and inline: most points end in a
  // voxel that a ray of this scan already reached.
  void integrate_ray(const Eigen::Vector3d& sensor, const Eigen::Vector3d& end, bool hit,
                     InsertResult& r) {
    ++r.inserted;
    // Truncation is floor for the non-negative coordinates this test lets through.
    const bool end_inside =
        end.x() >= 0.0 && end.y() >= 0.0 && end.z() >= 0.0 && end.x() < static_cast<double>(nx_) &&
        end.y() < static_cast<double>(ny_) && end.z() < static_cast<double>(nz_);
    Eigen::Vector3i end_key = Eigen::Vector3i::Constant(-1);  // outside: never visited
    if (end_inside) {
      end_key = Eigen::Vector3i(static_cast<int>(end.x()), static_cast<int>(end.y()),
                                static_cast<int>(end.z()));
      const std::size_t e = index(end_key);
      const std::uint8_t f = flags_[e];
      if (f == 0) touched_.push_back(static_cast<std::uint32_t>(e));
      flags_[e] = static_cast<std::uint8_t>(f | (hit ? kHit : 0) | kRayEnd);
      if (f & kRayEnd) return;  // a ray to this voxel was cast already in this scan
    }
    cast_ray(sensor, end, end_inside, end_key, r);
  }

  void cast_ray(const Eigen::Vector3d& sensor, const Eigen::Vector3d& end, bool end_inside,
                const Eigen::Vector3i& end_key, InsertResult& r) {
    // Misses from the sensor up to the end voxel (which is not one of them). Occlusion marks
    // behind it wait for end_scan(): only a voxel occupied after the scan hides anything.
    Eigen::Vector3d a = sensor, b = end;
    if (clip_segment_to_grid(a, b, params_.size)) {
      if (!end_inside) {
        // The ray leaves the window: one ray per voxel it leaves through, as for end voxels.
        const std::size_t x = index(Eigen::Vector3i(b.array().floor().cast<int>()));
        if (flags(x) & kRayEnd) return;
        touch(x, kRayEnd);
      }
      ++r.rays_cast;
      const std::ptrdiff_t end_linear =
          end_inside ? static_cast<std::ptrdiff_t>(index(end_key)) : std::ptrdiff_t(-1);
      std::uint8_t* const flags = flags_.data();
      traverse_voxels_linear(a, b, nx_, static_cast<std::ptrdiff_t>(nx_) * ny_,
                             [&](const Eigen::Vector3i&, std::ptrdiff_t i) {
                               if (i != end_linear && !(flags[i] & kMiss))
                                 touch(static_cast<std::size_t>(i), kMiss);
                               return true;
                             });
    }
  }

  // Occlusion marks behind an occupied end voxel's centre `end` (grid units) along `ray` (grid
  // units, from the sensor): one ray per
  // end voxel leaves gaps between the lines behind neighbouring end voxels (they start at
  // different points of their voxels and diverge from the sensor), so the line is marked as
  // a 3 x 3 voxel band across the ray's dominant axis, stepping one voxel along that axis at
  // a time, which closes gaps of up to two voxels. Only unknown voxels are marked.
  void occlude_behind(const Eigen::Vector3d& end, const Eigen::Vector3d& ray, InsertResult& r) {
    int dominant = 0;
    const double along = ray.cwiseAbs().maxCoeff(&dominant);
    if (!(along > 0.0)) return;
    const int across0 = (dominant + 1) % 3, across1 = (dominant + 2) % 3;
    const Eigen::Vector3d step = ray / along;  // +-1 along the dominant axis
    const double length = ray.norm();
    const int steps =
        static_cast<int>(std::ceil(params_.occlusion_depth / params_.resolution * along / length));
    const std::size_t stride[3] = {1, static_cast<std::size_t>(nx_),
                                   static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_)};
    const int n[3] = {nx_, ny_, nz_};
    const std::size_t s0 = stride[across0], s1 = stride[across1];
    std::uint8_t* const state = state_.data();
    auto occlude = [&](std::size_t i) {
      if (state[i] == static_cast<std::uint8_t>(VoxelState::unknown)) {
        state[i] = static_cast<std::uint8_t>(VoxelState::occluded);
        ++r.state_changes;
        record_change(i);
      }
    };
    for (int k = 1; k <= steps; ++k) {
      const Eigen::Vector3d p = end + k * step;
      const double d = std::floor(p[dominant]);
      if (!(d >= 0.0 && d < n[dominant])) continue;  // outside the window (hits outside it too)
      const double c0 = std::floor(p[across0]), c1 = std::floor(p[across1]);
      if (!(c0 >= -1.0 && c0 <= n[across0] && c1 >= -1.0 && c1 <= n[across1])) continue;
      const int i0 = static_cast<int>(c0), i1 = static_cast<int>(c1);
      const std::size_t base = static_cast<std::size_t>(d) * stride[dominant];
      if (i0 >= 1 && i0 + 1 < n[across0] && i1 >= 1 && i1 + 1 < n[across1]) {
        // The whole band inside the window (the common case): no clamping.
        const std::size_t c =
            base + static_cast<std::size_t>(i0 - 1) * s0 + static_cast<std::size_t>(i1 - 1) * s1;
        for (std::size_t a = 0; a < 3; ++a)
          for (std::size_t b = 0; b < 3; ++b) occlude(c + a * s0 + b * s1);
        continue;
      }
      for (int a = std::max(i0 - 1, 0); a <= std::min(i0 + 1, n[across0] - 1); ++a)
        for (int b = std::max(i1 - 1, 0); b <= std::min(i1 + 1, n[across1] - 1); ++b)
          occlude(base + static_cast<std::size_t>(a) * s0 + static_cast<std::size_t>(b) * s1);
    }
  }

  // Applies the scan: every touched voxel's log-odds once (a hit wins over a miss), then the
  // occlusion marks behind the end voxels that are occupied after it. Only a confirmed
  // surface hides what is behind it: a single outlier hit that leaves its voxel below the
  // threshold (occupancy_threshold above prob_hit) marks nothing.
  void end_scan(InsertResult& r) {
    std::size_t hits = 0;
    for (const std::uint32_t i : touched_) {
      const std::uint8_t f = flags_[i];
      flags_[i] = 0;
      if (!(f & (kHit | kMiss))) continue;
      const std::uint8_t before = state_[i];
      float& l = log_odds_[i];
      l = (f & kHit) ? std::min(l + log_hit_, log_max_) : std::max(l + log_miss_, log_min_);
      ++r.voxels_updated;
      const std::uint8_t after =
          static_cast<std::uint8_t>(l >= log_threshold_ ? VoxelState::occupied : VoxelState::free);
      if (after != before) {
        state_[i] = after;
        ++r.state_changes;
        record_change(i);
      }
      if ((f & kHit) && after == static_cast<std::uint8_t>(VoxelState::occupied))
        touched_[hits++] = i;  // kept for the occlusion pass (hits <= the loop's position)
    }
    if (params_.occlusion_depth > 0.0) {
      for (std::size_t k = 0; k < hits; ++k) {
        const Eigen::Vector3d centre =
            voxel_at(touched_[k]).cast<double>() + Eigen::Vector3d::Constant(0.5);
        occlude_behind(centre, centre - scan_sensor_, r);
      }
    }
    touched_.clear();
  }

  // Shifts a window-shaped array so that new element (i,j,k) = old element (i,j,k) + shift,
  // filling exposed elements; axis by axis, in place.
  template <typename T>
  void shift_grid(std::vector<T>& data, const Eigen::Vector3i& shift, T fill) {
    const std::size_t nx = static_cast<std::size_t>(nx_), ny = static_cast<std::size_t>(ny_),
                      nz = static_cast<std::size_t>(nz_);
    auto shift_blocks = [&](std::size_t outer, std::size_t outer_stride, std::size_t count,
                            std::size_t unit, int s) {
      if (s == 0) return;
      const std::size_t m = static_cast<std::size_t>(s > 0 ? s : -s);
      for (std::size_t o = 0; o < outer; ++o) {
        T* b = data.data() + o * outer_stride;
        if (m >= count) {
          std::fill(b, b + count * unit, fill);
        } else if (s > 0) {
          std::copy(b + m * unit, b + count * unit, b);
          std::fill(b + (count - m) * unit, b + count * unit, fill);
        } else {
          std::copy_backward(b, b + (count - m) * unit, b + count * unit);
          std::fill(b, b + m * unit, fill);
        }
      }
    };
    shift_blocks(ny * nz, nx, nx, 1, shift.x());
    shift_blocks(nz, nx * ny, ny, nx, shift.y());
    shift_blocks(1, 0, nz, nx * ny, shift.z());
  }

  Params params_;
  Status status_ = Status::success;
  std::string message_;
  int nx_ = 0, ny_ = 0, nz_ = 0;
  Eigen::Vector3d base_origin_ = Eigen::Vector3d::Zero();  // m, the lattice's anchor
  float log_hit_ = 0, log_miss_ = 0, log_min_ = 0, log_max_ = 0, log_threshold_ = 0;
  std::vector<float> log_odds_;         // x fastest, then y, then z; 0 = probability 0.5
  std::vector<std::uint8_t> state_;     // VoxelState
  std::vector<std::uint8_t> flags_;     // kHit | kMiss | kRayEnd in this scan
  std::vector<std::uint32_t> touched_;  // voxels stamped in the current scan (capacity: all)
  Eigen::Vector3d scan_sensor_ = Eigen::Vector3d::Zero();  // grid units, the current scan's
  Eigen::Vector3i pending_shift_ = Eigen::Vector3i::Zero();
  std::vector<std::uint32_t> changed_list_;  // voxels whose state changed (capacity: all)
  std::vector<std::uint8_t> listed_;         // 1 = in changed_list_
  bool full_change_ = false;
};

}  // namespace understory
