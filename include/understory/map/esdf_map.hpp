#pragma once
// A truncated signed Euclidean distance field over an OccupancyMap, updated incrementally and
// exactly. The separable EDT (detail::SignedEdt, shared with VoxelEsdf) keeps its two
// intermediate results (after the x pass and after the y pass); an update reruns each pass
// only on the lines, and the parts of lines, whose input changed, and passes on only the
// outputs that did change. With every squared distance capped at the truncation, an output
// depends on inputs less than `reach` voxels away along its line, which bounds each rerun. Queries
// meet the distance-field contract (field/distance_field.hpp), with the Hessian overload, so
// Planner::plan takes an EsdfMap as it takes a VoxelEsdf. docs/map.md is the user documentation
// (the unknown-space policy and what it means for safety is its central section).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <new>
#include <string>
#include <vector>

#include "understory/core/status.hpp"
#include "understory/core/types.hpp"
#include "understory/field/lipschitz_extension.hpp"
#include "understory/field/signed_edt.hpp"
#include "understory/map/occupancy_map.hpp"

namespace understory {

/// Which voxels the distance field treats as obstacles, besides VoxelState::occupied.
enum class UnknownPolicy {
  /// Unknown and occluded voxels are free. Optimistic: the inside of a trunk seen only from
  /// outside reads as free space. Only for maps known to be complete.
  free,
  /// Occluded voxels (unknown, within OccupancyMap::Params::occlusion_depth behind an observed
  /// surface) are obstacles; never-observed voxels elsewhere are free. The inside of any solid
  /// whose chord along the viewing rays is at most occlusion_depth reads as obstacle.
  occluded_as_occupied,
  /// Every voxel not observed free is an obstacle, and so is everything outside the window:
  /// the planner only ever flies through space it has seen free.
  occupied,
};

class EsdfMap {
 public:
  struct Params {
    /// Truncation (m): distances are exact up to it and read +-max_distance beyond. Above
    /// the planner's largest threshold (speed_distance, 1 m) plus one voxel diagonal, so no
    /// cost term nor its interpolated gradient sees the truncation.
    double max_distance = 1.5;
    UnknownPolicy unknown = UnknownPolicy::occluded_as_occupied;
    /// Queries read the distance to the obstacle voxels' cubes, not their centres: the
    /// voxel-centre EDT minus half a voxel diagonal (resolution sqrt(3) / 2, 0.087 m at 0.1 m).
    /// A surface inside the obstacle voxels is then never nearer to a voxel centre than the
    /// value there (the centre distance alone reads up to 0.087 m more). docs/map.md,
    /// "Distances: centres or cubes". voxel_distance() stays the centre-to-centre EDT.
    bool conservative = true;
    /// The field's buffers may not need more than this many bytes (memory_bytes()).
    std::size_t max_bytes = std::size_t(512) << 20;
  };

  /// Update statistics: how much work the last update() did.
  struct UpdateStats {
    std::size_t seeds = 0;     ///< voxels whose obstacle flag changed, or exposed by a recenter
    std::size_t rows = 0;      ///< x lines rerun (in parts)
    std::size_t x_voxels = 0;  ///< voxels of x line parts rerun
    std::size_t y_voxels = 0;  ///< voxels of y line parts rerun
    std::size_t columns = 0;   ///< z lines rerun (in parts)
    std::size_t z_voxels = 0;  ///< voxels of z line parts rerun
    bool full = false;         ///< the whole window was recomputed
  };

  static double bytes_for(const Eigen::Vector3i& size) {
    if ((size.array() < 1).any()) return 0.0;
    // Per voxel: x-pass and y-pass results (int32), distance (float), obstacle and mark
    // (bytes), seed list (uint32); per x row its seeds' range (2 int32) and a list entry,
    // per y line and per z column the range of changed inputs (2 int32); the tiles.
    const double nx = size.x(), ny = size.y(), nz = size.z();
    const double longest = std::max({nx, ny, nz});
    return nx * ny * nz * (4 + 4 + 4 + 1 + 1 + 4) + ny * nz * 12 + nx * nz * 8 + nx * ny * 8 + ny +
           nz + longest * (4 + std::min<double>(nx, kTileLines) * 5 + 2 * (4 + 4 + 8 + 8));
  }

  /// The field of `map` (which must outlive it), sized to its window. Every buffer is
  /// allocated here. Reads +-max_distance everywhere (by the policy for unknown space) until
  /// the first update(). invalid_parameters for max_distance <= 0, a map that is not
  /// valid, or more than max_bytes; non_finite_input for NaN/inf.
  EsdfMap(OccupancyMap& map, const Params& params) : map_(&map), params_(params) {
    status_ = validate();
    if (status_ != Status::success) {
      size_ = Eigen::Vector3i::Zero();
      if (!(params_.max_distance > 0.0 && params_.max_distance <= kMaxReach * map.resolution()))
        params_.max_distance = 1.5;  // also NaN; the empty window needs only a small table
    } else {
      size_ = map.size();
    }
    resolution_ = map.resolution();
    origin_ = map.origin();
    // A voxel k voxels away along a line adds at least k^2 to a squared distance: once
    // k * resolution >= max_distance it cannot lower a value capped there.
    reach_ = std::max(1, static_cast<int>(std::ceil(params_.max_distance / resolution_)));
    while (reach_ > 1 && resolution_ * (reach_ - 1) >= params_.max_distance) --reach_;
    while (resolution_ * reach_ < params_.max_distance) ++reach_;
    cap_ = reach_ * reach_;
    margin_ = params_.conservative ? 0.5 * std::sqrt(3.0) * resolution_ : 0.0;
    try {
      allocate();
    } catch (const std::bad_alloc&) {
      // std::vector keeps its former (empty) state on a failed growth; drop what was sized.
      size_ = Eigen::Vector3i::Zero();
      for (auto* v : {&root_, &distance_}) std::vector<float>().swap(*v);
      for (auto* v :
           {&x_pass32_, &y_pass32_, &line_, &x_lo_, &x_hi_, &y_lo_, &y_hi_, &z_lo_, &z_hi_, &tile_})
        std::vector<std::int32_t>().swap(*v);
      for (auto* v : {&obstacle_, &mark_, &slab_flag_, &column_row_flag_, &tile_obstacle_})
        std::vector<std::uint8_t>().swap(*v);
      for (auto* v : {&seeds_, &rows_}) std::vector<std::uint32_t>().swap(*v);
      for (auto* v : {&x_pass16_, &y_pass16_}) std::vector<std::uint16_t>().swap(*v);
      std::vector<int>().swap(site_);
      std::vector<std::int32_t>().swap(site_g_);
      for (auto* v : {&site_num_, &site_den_}) std::vector<std::int64_t>().swap(*v);
      status_ = Status::invalid_parameters;
      message_ = "EsdfMap: allocating the window's buffers failed: shrink the map";
      return;
    }
    const std::uint8_t unknown_obstacle = params_.unknown == UnknownPolicy::occupied ? 1 : 0;
    obstacle_of_state_[static_cast<int>(VoxelState::unknown)] = unknown_obstacle;
    obstacle_of_state_[static_cast<int>(VoxelState::occluded)] =
        params_.unknown == UnknownPolicy::free ? 0 : 1;
    obstacle_of_state_[static_cast<int>(VoxelState::free)] = 0;
    obstacle_of_state_[static_cast<int>(VoxelState::occupied)] = 1;
  }

 private:
  // Every buffer, once (the constructor catches std::bad_alloc).
  void allocate() {
    root_.resize(static_cast<std::size_t>(cap_) + 1);
    for (std::size_t q = 0; q < root_.size(); ++q)
      root_[q] = static_cast<float>(
          std::min(params_.max_distance, resolution_ * std::sqrt(static_cast<double>(q))));
    const std::size_t n = voxel_count();
    const float initial = static_cast<float>(outside_value());
    distance_.assign(n, initial);
    narrow_ = cap_ <= std::numeric_limits<std::uint16_t>::max();
    if (narrow_) {
      x_pass16_.assign(n, static_cast<std::uint16_t>(cap_));
      y_pass16_.assign(n, static_cast<std::uint16_t>(cap_));
    } else {
      x_pass32_.assign(n, cap_);
      y_pass32_.assign(n, cap_);
    }
    obstacle_.assign(n, 0);
    mark_.assign(n, 0);
    seeds_.reserve(n);
    const std::size_t nx = static_cast<std::size_t>(size_.x()),
                      ny = static_cast<std::size_t>(size_.y()),
                      nz = static_cast<std::size_t>(size_.z());
    x_lo_.assign(ny * nz, kClean);
    x_hi_.assign(ny * nz, kClean);
    rows_.reserve(ny * nz);
    y_lo_.assign(nx * nz, kClean);
    y_hi_.assign(nx * nz, kClean);
    slab_flag_.assign(nz, 0);
    z_lo_.assign(nx * ny, kClean);
    z_hi_.assign(nx * ny, -1);
    column_row_flag_.assign(ny, 0);
    const std::size_t longest = std::max({nx, ny, nz, std::size_t(1)});
    line_.assign(longest, 0);
    const std::size_t tile = std::min(nx, static_cast<std::size_t>(kTileLines)) * longest;
    tile_.assign(tile, 0);
    tile_obstacle_.assign(tile, 0);
    site_.assign(2 * longest, 0);  // capped_line: one envelope per kind
    site_g_.assign(2 * longest, 0);
    site_num_.assign(2 * longest, 0);
    site_den_.assign(2 * longest, 1);
  }

 public:
  Status status() const { return status_; }
  const std::string& message() const { return message_; }
  const Params& params() const { return params_; }
  double memory_bytes() const {
    // bytes_for() counts 32-bit pass results; 16 bits when the cap fits (at most 255 voxels).
    const double n = static_cast<double>(voxel_count());
    return bytes_for(size_) - (narrow_ ? 4.0 * n : 0.0);
  }
  /// Corner (m) of voxel (0,0,0) as of the last update().
  const Eigen::Vector3d& origin() const { return origin_; }
  const Eigen::Vector3i& size() const { return size_; }
  const UpdateStats& last_update() const { return stats_; }

  /// True iff a voxel in this state is an obstacle under the policy.
  bool is_obstacle(VoxelState s) const { return obstacle_of_state_[static_cast<int>(s)] != 0; }

  /// Brings the field up to date with the map: follows its recentering and reruns the EDT's
  /// passes where the map's changes reach (map.changes(), then map.clear_changes()). The
  /// result equals rebuild() exactly. No allocation.
  void update() {
    stats_ = UpdateStats{};
    if (status_ != Status::success) return;
    const OccupancyMap::Changes changes = map_->changes();
    origin_ = map_->origin();
    if (!built_ || changes.full) {
      narrow_ ? recompute_full<std::uint16_t>() : recompute_full<std::int32_t>();
      map_->clear_changes();
      return;
    }
    if (!changes.shift.isZero())
      narrow_ ? follow_shift<std::uint16_t>(changes.shift)
              : follow_shift<std::int32_t>(changes.shift);
    const std::uint8_t* states = map_->states();
    for (std::size_t k = 0; k < changes.count; ++k) {
      const std::size_t i = changes.voxels[k];
      const std::uint8_t o = obstacle_of_state_[states[i] & 3];
      if (o != obstacle_[i]) {
        obstacle_[i] = o;
        add_seed(i);
      }
    }
    map_->clear_changes();
    narrow_ ? run_passes<std::uint16_t>() : run_passes<std::int32_t>();
  }

  /// Recomputes the whole window from the map.
  void rebuild() {
    stats_ = UpdateStats{};
    if (status_ != Status::success) return;
    origin_ = map_->origin();
    narrow_ ? recompute_full<std::uint16_t>() : recompute_full<std::int32_t>();
    map_->clear_changes();
  }

  /// Signed distance (m) stored at a voxel centre, truncated to +-max_distance; the outside
  /// value for voxels outside the window. The centre-to-centre EDT: queries subtract margin().
  float voxel_distance(const Eigen::Vector3i& v) const {
    if (!in_window(v)) return static_cast<float>(outside_value());
    return distance_[index(v.x(), v.y(), v.z())];
  }

  /// What queries subtract from the voxel-centre EDT inside the window (m): resolution
  /// sqrt(3) / 2 with Params::conservative, else 0.
  double margin() const { return margin_; }

  /// Trilinear interpolation of the voxel-centre distances minus margin() and the exact
  /// gradient of the interpolant, as VoxelEsdf (docs/fields.md): held constant between the
  /// outermost centres and the window faces; outside the window -max_distance with zero
  /// gradient under UnknownPolicy::occupied, else the Lipschitz extension capped at
  /// +max_distance (field/lipschitz_extension.hpp); NaN in, NaN out.
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
    return (*this)(p, gradient, nullptr);
  }

  /// As above with the Hessian of the interpolant (zero diagonal, trilinear mixed terms).
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient,
                    Eigen::Matrix3d* hessian) const {
    if (std::isnan(p.x()) || std::isnan(p.y()) || std::isnan(p.z())) {
      constexpr double nan = std::numeric_limits<double>::quiet_NaN();
      if (gradient) gradient->setConstant(nan);
      if (hessian) hessian->setConstant(nan);
      return nan;
    }
    const double inv_res = 1.0 / resolution_;
    const Eigen::Vector3d lo = origin_;
    const Eigen::Vector3d hi = lo + size_.cast<double>() * resolution_;
    if ((size_.array() == 0).any() ||
        !((p.array() >= lo.array()).all() && (p.array() <= hi.array()).all())) {
      if (params_.unknown == UnknownPolicy::occupied || (size_.array() == 0).any()) {
        if (gradient) gradient->setZero();
        if (hessian) hessian->setZero();
        return outside_value();
      }
      // Unknown space outside is free: the Lipschitz extension (field/lipschitz_extension.hpp),
      // so a planner's Lipschitz certificates hold across the window's faces.
      auto inside = [this](const Eigen::Vector3d& c, Eigen::Vector3d* g, Eigen::Matrix3d* h) {
        return (*this)(c, g, h);
      };
      return lipschitz_extension(p, lo, hi, params_.max_distance, inside, gradient, hessian);
    }
    int i0[3], i1[3];
    double t[3];
    bool inner[3];
    for (int a = 0; a < 3; ++a) {
      const double u =
          std::clamp((p[a] - origin_[a]) * inv_res, 0.0, static_cast<double>(size_[a]));
      const int n = size_[a];
      const double c = u - 0.5;
      const double hi = static_cast<double>(n - 1);
      if (c <= 0.0 || c >= hi) {
        i0[a] = i1[a] = c <= 0.0 ? 0 : n - 1;
        t[a] = 0.0;
        inner[a] = false;
      } else {
        const int k = std::min(static_cast<int>(c), n - 2);
        i0[a] = k;
        i1[a] = k + 1;
        t[a] = c - static_cast<double>(k);
        inner[a] = true;
      }
    }
    auto at = [&](int x, int y, int z) { return static_cast<double>(distance_[index(x, y, z)]); };
    const double c000 = at(i0[0], i0[1], i0[2]), c100 = at(i1[0], i0[1], i0[2]);
    const double c010 = at(i0[0], i1[1], i0[2]), c110 = at(i1[0], i1[1], i0[2]);
    const double c001 = at(i0[0], i0[1], i1[2]), c101 = at(i1[0], i0[1], i1[2]);
    const double c011 = at(i0[0], i1[1], i1[2]), c111 = at(i1[0], i1[1], i1[2]);
    const double tx = t[0], ty = t[1], tz = t[2];
    const double c00 = c000 + tx * (c100 - c000), c10 = c010 + tx * (c110 - c010);
    const double c01 = c001 + tx * (c101 - c001), c11 = c011 + tx * (c111 - c011);
    const double c0 = c00 + ty * (c10 - c00), c1 = c01 + ty * (c11 - c01);
    const double d = c0 + tz * (c1 - c0) - margin_;
    if (gradient || hessian) {
      const double dx00 = c100 - c000, dx10 = c110 - c010, dx01 = c101 - c001, dx11 = c111 - c011;
      const double dy0 = c10 - c00, dy1 = c11 - c01;
      if (gradient) {
        const double dx0 = dx00 + ty * (dx10 - dx00), dx1 = dx01 + ty * (dx11 - dx01);
        (*gradient)[0] = inner[0] ? (dx0 + tz * (dx1 - dx0)) * inv_res : 0.0;
        (*gradient)[1] = inner[1] ? (dy0 + tz * (dy1 - dy0)) * inv_res : 0.0;
        (*gradient)[2] = inner[2] ? (c1 - c0) * inv_res : 0.0;
      }
      if (hessian) {
        const double inv_res2 = inv_res * inv_res;
        const double hxy0 = dx10 - dx00, hxy1 = dx11 - dx01;
        const double hxy = inner[0] && inner[1] ? (hxy0 + tz * (hxy1 - hxy0)) * inv_res2 : 0.0;
        const double dxz0 = dx01 - dx00, dxz1 = dx11 - dx10;
        const double hxz = inner[0] && inner[2] ? (dxz0 + ty * (dxz1 - dxz0)) * inv_res2 : 0.0;
        const double hyz = inner[1] && inner[2] ? (dy1 - dy0) * inv_res2 : 0.0;
        *hessian << 0.0, hxy, hxz, hxy, 0.0, hyz, hxz, hyz, 0.0;
      }
    }
    return d;
  }

 private:
  Status validate() {
    if (!std::isfinite(params_.max_distance)) {
      message_ = "EsdfMap: max_distance is NaN/inf";
      return Status::non_finite_input;
    }
    if (!(params_.max_distance > 0.0)) {
      message_ = "EsdfMap: max_distance must be > 0 m";
      return Status::invalid_parameters;
    }
    if (map_->status() != Status::success) {
      message_ = "EsdfMap: the OccupancyMap is not valid: " + map_->message();
      return Status::invalid_parameters;
    }
    // The squared-distance cap (reach^2, int32) and its root table (4 reach^2 bytes).
    if (!(params_.max_distance <= kMaxReach * map_->resolution())) {
      message_ = "EsdfMap: max_distance must be <= " + std::to_string(kMaxReach) + " voxels (" +
                 std::to_string(kMaxReach * map_->resolution()) +
                 " m at this resolution): lower max_distance";
      return Status::invalid_parameters;
    }
    if (bytes_for(map_->size()) > static_cast<double>(params_.max_bytes)) {
      message_ = "EsdfMap: the window needs " +
                 std::to_string(bytes_for(map_->size()) / 1048576.0) + " MiB, above max_bytes (" +
                 std::to_string(params_.max_bytes / 1048576.0) +
                 " MiB): shrink the map or raise max_bytes";
      return Status::invalid_parameters;
    }
    return Status::success;
  }

  std::size_t voxel_count() const {
    return static_cast<std::size_t>(size_.x()) * static_cast<std::size_t>(size_.y()) *
           static_cast<std::size_t>(size_.z());
  }
  std::size_t index(int x, int y, int z) const {
    return static_cast<std::size_t>(x) +
           static_cast<std::size_t>(size_.x()) *
               (static_cast<std::size_t>(y) +
                static_cast<std::size_t>(size_.y()) * static_cast<std::size_t>(z));
  }
  bool in_window(const Eigen::Vector3i& v) const {
    return (v.array() >= 0).all() && (v.array() < size_.array()).all();
  }
  double outside_value() const {
    return params_.unknown == UnknownPolicy::occupied ? -params_.max_distance
                                                      : params_.max_distance;
  }

  static constexpr std::uint8_t kSeed = 1;  // the voxel's obstacle flag changed
  // y lines, z columns: at most this many neighbouring lines are gathered into one tile.
  static constexpr int kTileLines = 32;
  static constexpr std::int32_t kClean = std::numeric_limits<std::int32_t>::max();

  void add_seed(std::size_t i) {
    if (mark_[i] & kSeed) return;
    mark_[i] |= kSeed;
    seeds_.push_back(static_cast<std::uint32_t>(i));
  }

  // x pass of one row: squared distance along x to the other kind, capped.
  void x_pass_row(std::size_t row, std::int32_t* out) const {
    const std::size_t nx = static_cast<std::size_t>(size_.x());
    detail::SignedEdt<double>::scan_line(obstacle_.data() + row * nx, out, size_.x());
    for (int x = 0; x < size_.x(); ++x) out[x] = std::min(out[x], cap_);
  }

  // The 1-D pass of the y and z passes on one gathered line of n capped squared distances,
  // in place for the outputs out_lo .. out_hi: f[q] = min(cap, min over p of (q - p)^2 + g(p)),
  // g(p) = f[p] for voxels of q's kind and 0 for the other kind's. Only sites below the cap take
  // part (a value at the cap cannot lower anything below it), and of the other kind only the voxels
  // next to one of q's kind (the nearest voxel of a run is one of its ends). A line far from
  // obstacles costs one scan. Exact: the lower envelope of each kind's parabolas in integers (F&H,
  // as detail::SignedEdt), both kinds built in one scan and read in another.
  void capped_line(std::int32_t* f, const std::uint8_t* occ, int n, int out_lo, int out_hi) {
    const std::int32_t cap = cap_;
    const std::size_t half = site_.size() / 2;
    Envelope kinds[2] = {{site_.data(), site_g_.data(), site_num_.data(), site_den_.data(), -1},
                         {site_.data() + half, site_g_.data() + half, site_num_.data() + half,
                          site_den_.data() + half, -1}};
    for (int q = 0; q < n; ++q) {
      const int o = occ[q];  // 0 or 1
      const std::int32_t fq = f[q];
      if (fq < cap) kinds[o].push(q, fq);
      const bool border = (q > 0 && occ[q - 1] != o) || (q + 1 < n && occ[q + 1] != o);
      if (border) kinds[1 - o].push(q, 0);
    }
    const int r = reach_ - 1;
    for (int o = 0; o < 2; ++o) {
      const Envelope& e = kinds[o];
      if (e.top < 0) continue;  // no site: this kind's outputs stay at the cap
      // Parabola j is lowest for q in (z_j, z_{j+1}] (F&H): q > z_{j+1} iff q den > num. No
      // output farther than r from every site can change (it is at the cap).
      int j = 0;
      const int last = std::min(out_hi, e.site[e.top] + r);
      for (int q = std::max(out_lo, e.site[0] - r); q <= last; ++q) {
        while (j<e.top&& static_cast<std::int64_t>(q) * e.den[j + 1]> e.num[j + 1]) ++j;
        const std::int32_t d = q - e.site[j];
        const std::int32_t value = std::min(cap, d * d + e.g[j]);
        f[q] = occ[q] == o ? value : f[q];
      }
    }
  }

  // One kind's lower envelope of parabolas (q - site)^2 + g, sites pushed in increasing order;
  // the boundaries z[k] = num[k] / den[k] (den > 0) kept as exact fractions (F&H in integers:
  // the intersection (a_q - a_p) / (2 (q - p)), a = g + site^2, compared by cross products).
  struct Envelope {
    int* site;
    std::int32_t* g;
    std::int64_t* num;
    std::int64_t* den;
    int top;  // index of the last parabola, -1 when empty
    void push(int q, std::int32_t gq) {
      const std::int64_t a_q = static_cast<std::int64_t>(gq) + static_cast<std::int64_t>(q) * q;
      std::int64_t s_num = 0, s_den = 1;
      while (top >= 0) {
        const std::int64_t v = site[top];
        s_num = a_q - (static_cast<std::int64_t>(g[top]) + v * v);
        s_den = 2 * (q - v);
        // Pop parabola top if the new one overtakes it before its interval starts.
        if (top > 0 && s_num * den[top] <= num[top] * s_den) {
          --top;
        } else {
          break;
        }
      }
      ++top;
      site[top] = q;
      g[top] = gq;
      num[top] = s_num;  // unused for the first (its interval starts at -inf)
      den[top] = s_den;
    }
  };

  // Gathers `width` neighbouring lines of `len` inputs each (line x starts at first + x and
  // steps by `stride`: a y line or a z column of the pass `src` and of obstacle_) into tile_
  // and tile_obstacle_, one contiguous line per x, and runs the capped transform on each for
  // the outputs [out_lo, out_hi] of the line.
  template <typename T>
  void transform_tile(const T* src, std::size_t first, std::size_t stride, int len, int width,
                      int out_lo, int out_hi) {
    const std::size_t ulen = static_cast<std::size_t>(len);
    std::int32_t* const tile = tile_.data();
    std::uint8_t* const tile_obstacle = tile_obstacle_.data();
    for (std::size_t q = 0; q < ulen; ++q) {
      const std::size_t i = first + q * stride;
      const T* line_src = src + i;
      const std::uint8_t* osrc = obstacle_.data() + i;
      for (int x = 0; x < width; ++x) {
        tile[static_cast<std::size_t>(x) * ulen + q] = line_src[x];
        tile_obstacle[static_cast<std::size_t>(x) * ulen + q] = osrc[x];
      }
    }
    for (int x = 0; x < width; ++x)
      capped_line(tile + static_cast<std::size_t>(x) * ulen,
                  tile_obstacle + static_cast<std::size_t>(x) * ulen, len, out_lo, out_hi);
  }

  // Reruns the y pass on the y lines x0 .. x1 - 1 of slab z for the outputs within reach of
  // the changed inputs [lo, hi]: gathered as a tile (contiguous x runs of each row), each line
  // transformed, the outputs that changed (or whose voxel is a seed) written back and their
  // z columns marked.
  template <typename T>
  void rerun_y_tile(int z, int x0, int x1, int lo, int hi) {
    const int r = reach_ - 1, ny = size_.y();
    const int a = std::max(0, lo - r), b = std::min(ny - 1, hi + r);    // outputs
    const int from = std::max(0, a - r), to = std::min(ny - 1, b + r);  // inputs
    const int len = to - from + 1, width = x1 - x0;
    const std::size_t ulen = static_cast<std::size_t>(len);
    std::int32_t* const tile = tile_.data();
    transform_tile(x_pass(T{}).data(), index(x0, from, z), index(0, 1, 0), len, width, a - from,
                   b - from);
    stats_.y_voxels += static_cast<std::size_t>(width) * ulen;
    const std::size_t unx = static_cast<std::size_t>(size_.x());
    for (int y = a; y <= b; ++y) {
      const std::size_t i = index(x0, y, z);
      T* dst = y_pass(T{}).data() + i;
      const std::uint8_t* mark = mark_.data() + i;
      const std::size_t q = static_cast<std::size_t>(y - from);
      const std::size_t column = static_cast<std::size_t>(y) * unx + static_cast<std::size_t>(x0);
      std::int32_t* z_lo = z_lo_.data() + column;
      std::int32_t* z_hi = z_hi_.data() + column;
      bool any = false;
      for (int x = 0; x < width; ++x) {
        const std::int32_t value = tile[static_cast<std::size_t>(x) * ulen + q];
        if (value == static_cast<std::int32_t>(dst[x]) && !(mark[x] & kSeed)) continue;
        dst[x] = static_cast<T>(value);
        // z_lo is kClean (above any z) for an unmarked column, z_hi then below any z.
        z_lo[x] = std::min(z_lo[x], z);
        z_hi[x] = std::max(z_hi[x], z);
        any = true;
      }
      if (any) column_row_flag_[static_cast<std::size_t>(y)] = 1;
    }
  }

  // Reruns the z pass on the columns x0 .. x1 - 1 of row y for the outputs within reach of
  // the changed inputs [lo, hi], written as signed metres into distance_.
  template <typename T>
  void rerun_z_tile(int y, int x0, int x1, int lo, int hi) {
    const int r = reach_ - 1, nz = size_.z();
    const int a = std::max(0, lo - r), b = std::min(nz - 1, hi + r);    // outputs
    const int from = std::max(0, a - r), to = std::min(nz - 1, b + r);  // inputs
    const int len = to - from + 1, width = x1 - x0;
    const std::size_t ulen = static_cast<std::size_t>(len);
    std::int32_t* const tile = tile_.data();
    transform_tile(y_pass(T{}).data(), index(x0, y, from), index(0, 0, 1), len, width, a - from,
                   b - from);
    const std::uint8_t* const tile_obstacle = tile_obstacle_.data();
    const float* const root = root_.data();
    for (int z = a; z <= b; ++z) {
      float* dst = distance_.data() + index(x0, y, z);
      const std::size_t q = static_cast<std::size_t>(z - from);
      for (int x = 0; x < width; ++x) {
        const std::size_t t = static_cast<std::size_t>(x) * ulen + q;
        const float d = root[static_cast<std::size_t>(tile[t])];
        dst[x] = tile_obstacle[t] ? -d : d;
      }
    }
    stats_.columns += static_cast<std::size_t>(width);
    stats_.z_voxels += static_cast<std::size_t>(width) * ulen;
  }

  // The y pass on every y line with a changed input (y_lo_ / y_hi_), slab by slab, runs of
  // neighbouring lines as one tile; the z pass on every marked column, row by row, likewise.
  template <typename T>
  void run_y_and_z_passes() {
    const int nx = size_.x(), ny = size_.y(), nz = size_.z();
    const std::size_t unx = static_cast<std::size_t>(nx);
    for (int z = 0; z < nz; ++z) {
      if (!slab_flag_[static_cast<std::size_t>(z)]) continue;
      slab_flag_[static_cast<std::size_t>(z)] = 0;
      std::int32_t* lo = y_lo_.data() + static_cast<std::size_t>(z) * unx;
      std::int32_t* hi = y_hi_.data() + static_cast<std::size_t>(z) * unx;
      for (int x = 0; x < nx;) {
        if (lo[x] == kClean) {
          ++x;
          continue;
        }
        const int x0 = x;
        int a = lo[x0], b = hi[x0];
        for (; x < nx && x - x0 < kTileLines && lo[x] != kClean; ++x) {
          a = std::min(a, lo[x]);
          b = std::max(b, hi[x]);
          lo[x] = kClean;
        }
        rerun_y_tile<T>(z, x0, x, a, b);
      }
    }
    for (int y = 0; y < ny; ++y) {
      if (!column_row_flag_[static_cast<std::size_t>(y)]) continue;
      column_row_flag_[static_cast<std::size_t>(y)] = 0;
      std::int32_t* lo = z_lo_.data() + static_cast<std::size_t>(y) * unx;
      std::int32_t* hi = z_hi_.data() + static_cast<std::size_t>(y) * unx;
      for (int x = 0; x < nx;) {
        if (lo[x] == kClean) {
          ++x;
          continue;
        }
        const int x0 = x;
        int a = lo[x0], b = hi[x0];
        for (; x < nx && x - x0 < kTileLines && lo[x] != kClean; ++x) {
          a = std::min(a, lo[x]);
          b = std::max(b, hi[x]);
          lo[x] = kClean;
          hi[x] = -1;
        }
        rerun_z_tile<T>(y, x0, x, a, b);
      }
    }
  }

  // Marks output y of y line (x, z) as changed (its y pass reruns).
  void mark_y(int x, int y, int z) {
    const std::size_t line = static_cast<std::size_t>(x) +
                             static_cast<std::size_t>(size_.x()) * static_cast<std::size_t>(z);
    if (y_lo_[line] == kClean) {
      y_lo_[line] = y_hi_[line] = y;
    } else {
      y_lo_[line] = std::min(y_lo_[line], y);
      y_hi_[line] = std::max(y_hi_[line], y);
    }
    slab_flag_[static_cast<std::size_t>(z)] = 1;
  }

  template <typename T>
  void recompute_full() {
    const int nx = size_.x(), ny = size_.y(), nz = size_.z();
    const std::uint8_t* states = map_->states();
    for (std::size_t i = 0; i < voxel_count(); ++i)
      obstacle_[i] = obstacle_of_state_[states[i] & 3];
    T* const x_pass_out = x_pass(T{}).data();
    for (std::size_t row = 0; row < static_cast<std::size_t>(ny) * nz; ++row) {
      x_pass_row(row, line_.data());
      T* const out = x_pass_out + row * static_cast<std::size_t>(nx);
      for (int x = 0; x < nx; ++x) out[x] = static_cast<T>(line_[static_cast<std::size_t>(x)]);
    }
    for (int z = 0; z < nz; ++z)
      for (int x = 0; x < nx; x += kTileLines)
        rerun_y_tile<T>(z, x, std::min(nx, x + kTileLines), 0, ny - 1);
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; x += kTileLines)
        rerun_z_tile<T>(y, x, std::min(nx, x + kTileLines), 0, nz - 1);
    std::fill(z_lo_.begin(), z_lo_.end(), kClean);
    std::fill(z_hi_.begin(), z_hi_.end(), -1);
    std::fill(column_row_flag_.begin(), column_row_flag_.end(), std::uint8_t(0));
    for (const std::uint32_t i : seeds_) mark_[i] = 0;
    seeds_.clear();
    built_ = true;
    stats_ = UpdateStats{};
    stats_.full = true;
  }

  // The window moved (new index = old index - shift): move every stored array with it;
  // the exposed slabs and the face layers opposite them (whose neighbours beyond the face
  // left) become seeds, so every line that reaches them is rerun.
  template <typename T>
  void follow_shift(const Eigen::Vector3i& shift) {
    shift_grid(distance_, shift, static_cast<float>(outside_value()));
    shift_grid(x_pass(T{}), shift, static_cast<T>(cap_));
    shift_grid(y_pass(T{}), shift, static_cast<T>(cap_));
    shift_grid(obstacle_, shift, std::uint8_t(0));
    const std::uint8_t* states = map_->states();
    const Eigen::Vector3i n = size_;
    for (int a = 0; a < 3; ++a) {
      const int s = shift[a];
      if (s == 0) continue;
      int lo = s > 0 ? n[a] - s : 0, hi = s > 0 ? n[a] - 1 : -s - 1;  // exposed slab
      const int face = s > 0 ? 0 : n[a] - 1;
      for (int pass = 0; pass < 2; ++pass) {
        if (pass == 1) lo = hi = face;
        Eigen::Vector3i from = Eigen::Vector3i::Zero(), to = n - Eigen::Vector3i::Ones();
        from[a] = lo;
        to[a] = hi;
        for (int z = from.z(); z <= to.z(); ++z)
          for (int y = from.y(); y <= to.y(); ++y)
            for (int x = from.x(); x <= to.x(); ++x) {
              const std::size_t i = index(x, y, z);
              obstacle_[i] = obstacle_of_state_[states[i] & 3];
              add_seed(i);
            }
      }
    }
  }

  template <typename T>
  void run_passes() {
    const int nx = size_.x(), ny = size_.y();
    const std::size_t unx = static_cast<std::size_t>(nx);
    stats_.seeds = seeds_.size();
    // x pass: on the rows that hold a seed, the outputs within reach of the seeds; outputs
    // that changed (or seeds) go on.
    for (const std::uint32_t i : seeds_) {
      const std::size_t row = i / unx;
      const int x = static_cast<int>(i - row * unx);
      if (x_lo_[row] == kClean) {
        x_lo_[row] = x_hi_[row] = x;
        rows_.push_back(static_cast<std::uint32_t>(row));
      } else {
        x_lo_[row] = std::min(x_lo_[row], x);
        x_hi_[row] = std::max(x_hi_[row], x);
      }
    }
    const int r = reach_ - 1;
    for (const std::uint32_t row : rows_) {
      const int a = std::max(0, x_lo_[row] - r), b = std::min(nx - 1, x_hi_[row] + r);  // outputs
      const int from = std::max(0, a - r), to = std::min(nx - 1, b + r);                // inputs
      x_lo_[row] = kClean;
      const std::size_t base = static_cast<std::size_t>(row) * unx;
      std::int32_t* const line = line_.data();
      detail::SignedEdt<double>::scan_line(obstacle_.data() + base + from, line, to - from + 1);
      const int y = static_cast<int>(row % static_cast<std::size_t>(ny)),
                z = static_cast<int>(row / static_cast<std::size_t>(ny));
      T* stored = x_pass(T{}).data() + base;
      const std::uint8_t* mark = mark_.data() + base;
      for (int x = a; x <= b; ++x) {
        const std::int32_t value = std::min(line[x - from], cap_);
        if (value == static_cast<std::int32_t>(stored[x]) && !(mark[x] & kSeed)) continue;
        stored[x] = static_cast<T>(value);
        mark_y(x, y, z);
      }
      stats_.x_voxels += static_cast<std::size_t>(to - from + 1);
    }
    stats_.rows = rows_.size();
    rows_.clear();
    run_y_and_z_passes<T>();
    for (const std::uint32_t i : seeds_) mark_[i] = 0;
    seeds_.clear();
  }

  // Shifts a window-shaped array so that new element (i,j,k) = old element (i,j,k) + shift,
  // filling exposed elements; axis by axis, in place.
  template <typename T>
  void shift_grid(std::vector<T>& data, const Eigen::Vector3i& shift, T fill) {
    const std::size_t nx = static_cast<std::size_t>(size_.x()),
                      ny = static_cast<std::size_t>(size_.y()),
                      nz = static_cast<std::size_t>(size_.z());
    auto shift_blocks = [&](std::size_t outer, std::size_t outer_stride, std::size_t count,
                            std::size_t unit, int s) {
      if (s == 0) return;
      const std::size_t k = static_cast<std::size_t>(s > 0 ? s : -s);
      for (std::size_t o = 0; o < outer; ++o) {
        T* b = data.data() + o * outer_stride;
        if (k >= count) {
          std::fill(b, b + count * unit, fill);
        } else if (s > 0) {
          std::copy(b + k * unit, b + count * unit, b);
          std::fill(b + (count - k) * unit, b + count * unit, fill);
        } else {
          std::copy_backward(b, b + (count - k) * unit, b + count * unit);
          std::fill(b, b + k * unit, fill);
        }
      }
    };
    shift_blocks(ny * nz, nx, nx, 1, shift.x());
    shift_blocks(nz, nx * ny, ny, nx, shift.y());
    shift_blocks(1, 0, nz, nx * ny, shift.z());
  }

  OccupancyMap* map_;
  Params params_;
  Status status_ = Status::success;
  std::string message_;
  Eigen::Vector3i size_ = Eigen::Vector3i::Zero();
  double resolution_ = 0.1;                           // m
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();  // m, as of the last update()
  double margin_ = 0.0;                               // m, subtracted by queries inside the window
  // Largest max_distance in voxels: reach^2 fits int32 and the root table stays <= 64 MiB.
  static constexpr int kMaxReach = 4096;
  int reach_ = 1;         // voxels: the smallest k with k * resolution >= max_distance
  std::int32_t cap_ = 1;  // reach^2: every squared distance (voxels^2) is capped here
  bool built_ = false;
  std::uint8_t obstacle_of_state_[4] = {0, 0, 0, 1};
  std::vector<float> root_;      // root_[q] = min(max_distance, res * sqrt(q)) (m)
  std::vector<float> distance_;  // truncated signed distance (m), x fastest, then y, then z
  // Squared distance along x to the other kind, capped, and the same after the y pass (the
  // xy-plane EDT): 16 bits when the cap fits (narrow_; half the memory traffic of the
  // strided gathers), else 32. Only one pair is sized.
  std::vector<std::uint16_t> x_pass16_, y_pass16_;
  std::vector<std::int32_t> x_pass32_, y_pass32_;
  bool narrow_ = true;
  std::vector<std::uint16_t>& x_pass(std::uint16_t) { return x_pass16_; }
  std::vector<std::uint16_t>& y_pass(std::uint16_t) { return y_pass16_; }
  std::vector<std::int32_t>& x_pass(std::int32_t) { return x_pass32_; }
  std::vector<std::int32_t>& y_pass(std::int32_t) { return y_pass32_; }
  std::vector<std::uint8_t> obstacle_;  // 1 = obstacle under the policy
  std::vector<std::uint8_t> mark_;      // kSeed during an update, else 0
  std::vector<std::uint32_t> seeds_;
  std::vector<std::int32_t> x_lo_, x_hi_;      // per x row (y, z): seeds (kClean if none)
  std::vector<std::uint32_t> rows_;            // the rows with seeds
  std::vector<std::int32_t> y_lo_, y_hi_;      // per y line (x, z): changed inputs, kClean if none
  std::vector<std::uint8_t> slab_flag_;        // per z: some y line of the slab has changed inputs
  std::vector<std::int32_t> z_lo_, z_hi_;      // per z column (x, y): changed inputs (kClean, -1)
  std::vector<std::uint8_t> column_row_flag_;  // per y: some column of the row is marked
  std::vector<std::int32_t> line_;             // one x row
  std::vector<std::int32_t> tile_;             // up to kTileLines gathered lines, contiguous
  std::vector<std::uint8_t> tile_obstacle_;
  std::vector<int> site_;  // capped_line: the lower envelopes' parabolas (two kinds)
  std::vector<std::int32_t> site_g_;
  std::vector<std::int64_t> site_num_, site_den_;
  UpdateStats stats_;
};

}  // namespace understory
