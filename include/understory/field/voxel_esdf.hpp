#pragma once
// A voxel occupancy grid and its exact signed Euclidean distance transform, queried by
// trilinear interpolation with the analytic gradient and Hessian of the interpolant.
// Conventions (signs, the outside policy, the rolling window) are in docs/fields.md.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "understory/core/status.hpp"
#include "understory/core/types.hpp"

namespace understory {

/// What a query outside the grid's box returns.
enum class OutsidePolicy {
  free,     ///< +outside_distance: unknown space is assumed clear
  occupied  ///< -outside_distance: unknown space is assumed solid (the planner stays inside)
};

template <typename Scalar = double>
class VoxelEsdf {
 public:
  struct Params {
    /// Corner (m) of voxel (0,0,0); voxel (i,j,k) spans origin + res * [i, i+1) x ...
    Vector3<Scalar> origin = Vector3<Scalar>::Zero();
    Scalar resolution = Scalar(0.1);                       ///< voxel edge (m)
    Eigen::Vector3i size = Eigen::Vector3i(100, 100, 45);  ///< voxels per axis (10 x 10 x 4.5 m)
    OutsidePolicy outside = OutsidePolicy::free;
    /// Magnitude (m) of what a query outside the box returns: +outside_distance under
    /// OutsidePolicy::free, -outside_distance under OutsidePolicy::occupied, with zero
    /// gradient and Hessian. 2 m: beyond the planner's clearance, so outside reads as clear
    /// (free) or as a collision (occupied) rather than as "near an obstacle".
    Scalar outside_distance = Scalar(2.0);
  };

  /// Allocates every buffer once; no later call allocates. Invalid parameters (resolution
  /// <= 0, a size < 1, more than 2^31 voxels or a diagonal of 2^15 voxels or more, NaN/inf)
  /// set status() and give an empty grid whose every query is outside.
  explicit VoxelEsdf(Params params) : params_(params) {
    status_ = validate(params_);
    if (status_ != Status::success) {
      params_.size = Eigen::Vector3i::Zero();
      if (!(std::isfinite(params_.outside_distance))) params_.outside_distance = Scalar(2.0);
      if (!(params_.resolution > Scalar(0)) || !std::isfinite(params_.resolution))
        params_.resolution = Scalar(0.1);
      if (!params_.origin.allFinite()) params_.origin.setZero();
    }
    nx_ = params_.size.x();
    ny_ = params_.size.y();
    nz_ = params_.size.z();
    const std::size_t n = voxel_count();
    occupied_.assign(n, 0);
    squared_.assign(n, 0);
    distance_.assign(n, Scalar(0));
    const int longest = std::max({nx_, ny_, nz_, 1});
    envelope_sites_.assign(static_cast<std::size_t>(longest), 0);
    envelope_apex_.assign(static_cast<std::size_t>(longest), 0);
    envelope_num_.assign(static_cast<std::size_t>(longest), 0);
    envelope_den_.assign(static_cast<std::size_t>(longest), 1);
    shift_line_.assign(static_cast<std::size_t>(longest) + 2 * kMaxShifts, 0);
    std::fill(shift_line_.begin(), shift_line_.begin() + kMaxShifts, std::int32_t(1) << 30);
    shift_out_.assign(static_cast<std::size_t>(longest), 0);
    const std::size_t tile =
        static_cast<std::size_t>(nx_) * static_cast<std::size_t>(std::max(ny_, nz_));
    tile_.assign(tile, 0);
    tile_occupied_.assign(tile, 0);
    empty_distance_ = params_.resolution *
                      std::sqrt(static_cast<Scalar>(nx_) * nx_ + static_cast<Scalar>(ny_) * ny_ +
                                static_cast<Scalar>(nz_) * nz_);
    // res * sqrt(s) for every squared distance the grid can hold (up to its squared
    // diagonal), when that is at most 2^20 entries: a lookup instead of a sqrt per voxel.
    const double diag2 = params_.size.template cast<double>().squaredNorm();
    if (n > 0 && diag2 < 1048576.0) {
      root_table_.resize(static_cast<std::size_t>(diag2) + 1);
      for (std::size_t s = 0; s < root_table_.size(); ++s)
        root_table_[s] = params_.resolution * std::sqrt(static_cast<Scalar>(s));
    }
    clear();
    update();
  }

  Status status() const { return status_; }
  const Params& params() const { return params_; }

  /// Marks every voxel free (distances are stale until update()).
  void clear() { std::fill(occupied_.begin(), occupied_.end(), std::uint8_t(0)); }

  /// Sets one voxel; returns false (and does nothing) when it is outside the grid.
  bool set_occupied(const Eigen::Vector3i& voxel, bool occupied = true) {
    if (!in_grid(voxel)) return false;
    occupied_[index(voxel.x(), voxel.y(), voxel.z())] = occupied ? 1 : 0;
    return true;
  }

  /// Marks the voxel containing p (m); returns false for points outside the grid or NaN.
  bool insert_point(const Vector3<Scalar>& p) {
    Eigen::Vector3i v;
    if (!voxel_of(p, v)) return false;
    occupied_[index(v.x(), v.y(), v.z())] = 1;
    return true;
  }

  bool occupied(const Eigen::Vector3i& voxel) const {
    return in_grid(voxel) && occupied_[index(voxel.x(), voxel.y(), voxel.z())] != 0;
  }

  /// Voxel containing p; false when p is outside the grid (v is then unspecified).
  bool voxel_of(const Vector3<Scalar>& p, Eigen::Vector3i& v) const {
    const Vector3<Scalar> u = (p - params_.origin) / params_.resolution;
    for (int a = 0; a < 3; ++a) {
      const Scalar f = std::floor(u[a]);
      if (!(f >= Scalar(0) && f < static_cast<Scalar>(params_.size[a]))) return false;
      v[a] = static_cast<int>(f);
    }
    return true;
  }

  /// Centre (m) of a voxel.
  Vector3<Scalar> voxel_center(const Eigen::Vector3i& voxel) const {
    return params_.origin +
           params_.resolution * (voxel.cast<Scalar>() + Vector3<Scalar>::Constant(Scalar(0.5)));
  }

  /// Signed distance (m) stored at a voxel centre by the last update(); the outside value
  /// for voxels outside the grid.
  Scalar voxel_distance(const Eigen::Vector3i& voxel) const {
    if (!in_grid(voxel)) return outside_value();
    return distance_[index(voxel.x(), voxel.y(), voxel.z())];
  }

  /// Recomputes the signed EDT from the occupancy. At a free voxel centre: the distance
  /// (m) to the nearest occupied voxel centre; at an occupied one: minus the distance to the
  /// nearest free voxel centre (so the field jumps from +res to -res across a boundary
  /// face). Only the grid's voxels count; a grid with no occupied (free) voxel reads
  /// +(-) the grid diagonal everywhere. Exact squared EDT (Felzenszwalb & Huttenlocher 2012,
  /// "Distance transforms of sampled functions"), separable: a two-sided scan along x, then
  /// the lower envelope of parabolas along y and z; both signs share one buffer because each
  /// voxel needs only one of them (the other is 0 there).
  void update() {
    if (voxel_count() == 0) return;
    // Pass order keeps each slab cache-resident: the x scan of a slab's rows, then its y
    // lines; the z lines last, converted to signed metres as they are written back.
    const std::size_t slab = static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_);
    for (int z = 0; z < nz_; ++z) {
      const std::size_t base = static_cast<std::size_t>(z) * slab;
      scan_rows(base / static_cast<std::size_t>(nx_), static_cast<std::size_t>(ny_));
      transform_tile<false>(base, ny_, static_cast<std::size_t>(nx_));  // y lines
    }
    for (int y = 0; y < ny_; ++y)  // z lines: tiles are y-rows across all slabs
      transform_tile<true>(static_cast<std::size_t>(y) * nx_, nz_, slab);
  }

  /// Rolling window: moves the grid so its origin is new_origin rounded to a whole number
  /// of voxels (the lattice never drifts), keeps occupancy and distances of the voxels that
  /// stay inside, marks the newly exposed ones free (distance: the grid diagonal). No
  /// reallocation. Call update() before relying on distances near the exposed faces.
  void recenter(const Vector3<Scalar>& new_origin) {
    if (voxel_count() == 0 || !new_origin.allFinite()) return;
    const Vector3<Scalar> shift_f = (new_origin - params_.origin) / params_.resolution;
    Eigen::Vector3i shift;
    for (int a = 0; a < 3; ++a) {
      const Scalar s = std::round(shift_f[a]);
      const Scalar limit = static_cast<Scalar>(params_.size[a]);
      shift[a] = static_cast<int>(std::max(-limit, std::min(limit, s)));
      params_.origin[a] += params_.resolution * s;
    }
    shift_grid(occupied_, shift, std::uint8_t(0));
    shift_grid(distance_, shift, empty_distance_);
  }

  /// Trilinear interpolation of the voxel-centre distances, and the exact gradient of the
  /// interpolant (C0 across cell faces: one-sided there). Between the outermost centres and
  /// the grid faces the value is held constant along that axis (zero derivative); outside
  /// the grid box (including +-inf) the policy value with zero gradient. A NaN coordinate
  /// gives NaN value, gradient and Hessian.
  Scalar operator()(const Vector3<Scalar>& p, Vector3<Scalar>* gradient) const {
    return (*this)(p, gradient, nullptr);
  }

  /// As above with the Hessian of the interpolant: zero diagonal (it is linear along each
  /// axis within a cell) and the mixed terms of the trilinear form.
  Scalar operator()(const Vector3<Scalar>& p, Vector3<Scalar>* gradient,
                    Matrix3<Scalar>* hessian) const {
    if (std::isnan(p.x()) || std::isnan(p.y()) || std::isnan(p.z())) {
      // NaN in, NaN out (value, gradient, Hessian): the caller can name the bad query (the
      // planner reports Status::field_non_finite) instead of reading the outside value.
      constexpr Scalar nan = std::numeric_limits<Scalar>::quiet_NaN();
      if (gradient) gradient->setConstant(nan);
      if (hessian) hessian->setConstant(nan);
      return nan;
    }
    if (distance_.empty()) {  // invalid parameters: no voxels, everything is outside
      if (gradient) gradient->setZero();
      if (hessian) hessian->setZero();
      return outside_value();
    }
    int i0[3], i1[3];
    Scalar t[3];
    bool inner[3];  // false where the coordinate is clamped (derivative 0 along it)
    const Scalar inv_res = Scalar(1) / params_.resolution;
    for (int a = 0; a < 3; ++a) {
      const Scalar u = (p[a] - params_.origin[a]) * inv_res;
      const int n = params_.size[a];
      if (!(u >= Scalar(0) && u <= static_cast<Scalar>(n))) {  // outside, or NaN
        if (gradient) gradient->setZero();
        if (hessian) hessian->setZero();
        return outside_value();
      }
      const Scalar c = u - Scalar(0.5);  // coordinate in voxel-centre units
      const Scalar hi = static_cast<Scalar>(n - 1);
      if (c <= Scalar(0) || c >= hi) {
        i0[a] = i1[a] = c <= Scalar(0) ? 0 : n - 1;
        t[a] = Scalar(0);
        inner[a] = false;
      } else {
        const int k = std::min(static_cast<int>(c), n - 2);
        i0[a] = k;
        i1[a] = k + 1;
        t[a] = c - static_cast<Scalar>(k);
        inner[a] = true;
      }
    }
    const std::size_t sx0 = static_cast<std::size_t>(i0[0]), sx1 = static_cast<std::size_t>(i1[0]);
    const std::size_t sy0 = static_cast<std::size_t>(i0[1]) * nx_,
                      sy1 = static_cast<std::size_t>(i1[1]) * nx_;
    const std::size_t slab = static_cast<std::size_t>(nx_) * ny_;
    const std::size_t sz0 = static_cast<std::size_t>(i0[2]) * slab,
                      sz1 = static_cast<std::size_t>(i1[2]) * slab;
    const Scalar c000 = distance_[sx0 + sy0 + sz0], c100 = distance_[sx1 + sy0 + sz0];
    const Scalar c010 = distance_[sx0 + sy1 + sz0], c110 = distance_[sx1 + sy1 + sz0];
    const Scalar c001 = distance_[sx0 + sy0 + sz1], c101 = distance_[sx1 + sy0 + sz1];
    const Scalar c011 = distance_[sx0 + sy1 + sz1], c111 = distance_[sx1 + sy1 + sz1];
    const Scalar tx = t[0], ty = t[1], tz = t[2];
    // Interpolate along x, then y, then z.
    const Scalar c00 = c000 + tx * (c100 - c000), c10 = c010 + tx * (c110 - c010);
    const Scalar c01 = c001 + tx * (c101 - c001), c11 = c011 + tx * (c111 - c011);
    const Scalar c0 = c00 + ty * (c10 - c00), c1 = c01 + ty * (c11 - c01);
    const Scalar d = c0 + tz * (c1 - c0);
    if (gradient || hessian) {
      // Differences along x at the four (y, z) corners, and their mixed differences.
      const Scalar dx00 = c100 - c000, dx10 = c110 - c010, dx01 = c101 - c001, dx11 = c111 - c011;
      const Scalar dy0 = c10 - c00, dy1 = c11 - c01;
      if (gradient) {
        const Scalar dx0 = dx00 + ty * (dx10 - dx00), dx1 = dx01 + ty * (dx11 - dx01);
        (*gradient)[0] = inner[0] ? (dx0 + tz * (dx1 - dx0)) * inv_res : Scalar(0);
        (*gradient)[1] = inner[1] ? (dy0 + tz * (dy1 - dy0)) * inv_res : Scalar(0);
        (*gradient)[2] = inner[2] ? (c1 - c0) * inv_res : Scalar(0);
      }
      if (hessian) {
        const Scalar inv_res2 = inv_res * inv_res;
        const Scalar hxy0 = dx10 - dx00, hxy1 = dx11 - dx01;
        const Scalar hxy =
            inner[0] && inner[1] ? (hxy0 + tz * (hxy1 - hxy0)) * inv_res2 : Scalar(0);
        const Scalar dxz0 = dx01 - dx00, dxz1 = dx11 - dx10;
        const Scalar hxz =
            inner[0] && inner[2] ? (dxz0 + ty * (dxz1 - dxz0)) * inv_res2 : Scalar(0);
        const Scalar hyz = inner[1] && inner[2] ? (dy1 - dy0) * inv_res2 : Scalar(0);
        *hessian << Scalar(0), hxy, hxz,  //
            hxy, Scalar(0), hyz,          //
            hxz, hyz, Scalar(0);
      }
    }
    return d;
  }

 private:
  static constexpr std::int32_t kInf = std::numeric_limits<std::int32_t>::max();
  static constexpr int kMaxShifts = 8;  // shift_pass gives up beyond 8 voxels

  static Status validate(const Params& p) {
    if (!p.origin.allFinite() || !std::isfinite(p.resolution) || !std::isfinite(p.outside_distance))
      return Status::non_finite_input;
    if (!(p.resolution > Scalar(0)) || (p.size.array() < 1).any() ||
        static_cast<double>(p.size.x()) * p.size.y() * p.size.z() > 2147483647.0 ||
        p.size.template cast<double>().squaredNorm() >= 1073741824.0)  // squared EDT fits int32
      return Status::invalid_parameters;
    return Status::success;
  }

  std::size_t voxel_count() const {
    return static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_) *
           static_cast<std::size_t>(nz_);
  }
  std::size_t index(int x, int y, int z) const {
    return static_cast<std::size_t>(x) +
           static_cast<std::size_t>(nx_) *
               (static_cast<std::size_t>(y) +
                static_cast<std::size_t>(ny_) * static_cast<std::size_t>(z));
  }
  bool in_grid(const Eigen::Vector3i& v) const {
    return v.x() >= 0 && v.y() >= 0 && v.z() >= 0 && v.x() < nx_ && v.y() < ny_ && v.z() < nz_;
  }
  Scalar outside_value() const {
    return params_.outside == OutsidePolicy::free ? params_.outside_distance
                                                  : -params_.outside_distance;
  }

  // Pass 1, along x (contiguous): distance in voxels to the nearest voxel of the other kind
  // in the same row by a forward and a backward scan; stored squared, kInf if none.
  // Rows first_row .. first_row + rows - 1 (row r starts at voxel r * nx).
  void scan_rows(std::size_t first_row, std::size_t rows) {
    const int n = nx_;
    constexpr int kFar = 1 << 29;
    for (std::size_t r = first_row; r < first_row + rows; ++r) {
      const std::uint8_t* occ = occupied_.data() + r * n;
      std::int32_t* out = squared_.data() + r * n;
      // A row of one kind has no site for its voxels along x: no scan needed.
      const std::uint8_t first = occ[0];
      if (std::all_of(occ + 1, occ + n, [first](std::uint8_t o) { return o == first; })) {
        std::fill(out, out + n, kInf);
        continue;
      }
      int last_occupied = -kFar, last_free = -kFar;
      // Selects rather than a store through a chosen reference: no branches.
      for (int i = 0; i < n; ++i) {
        const bool o = occ[i] != 0;
        last_occupied = o ? i : last_occupied;
        last_free = o ? last_free : i;
        out[i] = i - (o ? last_free : last_occupied);  // provisional: unsquared forward gap
      }
      last_occupied = last_free = 2 * kFar;
      for (int i = n - 1; i >= 0; --i) {
        const bool o = occ[i] != 0;
        last_occupied = o ? i : last_occupied;
        last_free = o ? last_free : i;
        const std::int32_t g = std::min(out[i], (o ? last_free : last_occupied) - i);
        out[i] = g >= n ? kInf : g * g;
      }
    }
  }

  // Gathers nx lines of length `len` starting at base + x with element stride `stride` into
  // a contiguous tile (reading whole x-rows at a time), transforms each line, scatters the
  // results back.
  // to_distance: write signed metres into distance_ instead of squared voxels (last pass).
  template <bool to_distance>
  void transform_tile(std::size_t base, int len, std::size_t stride) {
    const int lines = nx_;
    const std::size_t ulen = static_cast<std::size_t>(len);
    // Raw pointers: the byte stores below may alias anything, so the compiler would reload
    // the vectors' data pointers on every element otherwise.
    std::int32_t* const tile = tile_.data();
    std::uint8_t* const tile_occ = tile_occupied_.data();
    const std::int32_t* const squared = squared_.data();
    const std::uint8_t* const occupied = occupied_.data();
    for (int q = 0; q < len; ++q) {
      const std::size_t offset = base + static_cast<std::size_t>(q) * stride;
      const std::int32_t* src = squared + offset;
      const std::uint8_t* osrc = occupied + offset;
      for (int x = 0; x < lines; ++x) {
        tile[static_cast<std::size_t>(x) * ulen + q] = src[x];
        tile_occ[static_cast<std::size_t>(x) * ulen + q] = osrc[x];
      }
    }
    Backoff free_backoff, occupied_backoff;
    for (int x = 0; x < lines; ++x) {
      std::int32_t* f = tile + static_cast<std::size_t>(x) * ulen;
      const std::uint8_t* occ = tile_occ + static_cast<std::size_t>(x) * ulen;
      int n_occupied = 0;
      for (int q = 0; q < len; ++q) n_occupied += occ[q];
      // The outputs of one sign are the voxels of that kind; a line needs no pass for a
      // kind it lacks. Outputs reading f of their own kind are unaffected by the other
      // sign's pass, so the order does not matter. Few outputs: local scans are cheaper.
      const int n_free = len - n_occupied;
      if (n_free > 0) transform_kind<false>(f, occ, len, n_free, free_backoff);
      if (n_occupied > 0) transform_kind<true>(f, occ, len, n_occupied, occupied_backoff);
    }
    if (!to_distance) {
      for (int q = 0; q < len; ++q) {
        std::int32_t* dst = squared_.data() + base + static_cast<std::size_t>(q) * stride;
        for (int x = 0; x < lines; ++x) dst[x] = tile[static_cast<std::size_t>(x) * ulen + q];
      }
      return;
    }
    const Scalar res = params_.resolution;
    const std::size_t table = root_table_.size();
    const Scalar* const root = root_table_.data();
    Scalar* const distance = distance_.data();
    for (int q = 0; q < len; ++q) {
      const std::size_t offset = base + static_cast<std::size_t>(q) * stride;
      Scalar* dst = distance + offset;
      const std::uint8_t* osrc = occupied + offset;
      for (int x = 0; x < lines; ++x) {
        const std::int32_t sq = tile[static_cast<std::size_t>(x) * ulen + q];
        const std::size_t su = static_cast<std::size_t>(sq);
        const Scalar d = su < table  ? root[su]
                         : sq < kInf ? res * std::sqrt(static_cast<Scalar>(sq))
                                     : empty_distance_;
        dst[x] = osrc[x] ? -d : d;
      }
    }
  }

  // Neighbouring lines look alike: after shift_pass fails on a line, the next `skip` lines
  // go straight to the envelope, skip doubling (1, 2, 4, .. 16) while failures repeat.
  struct Backoff {
    int skip = 0;
    int after_failure = 1;
  };

  // One kind's pass over one line: local scans when the kind has few voxels in the line;
  // otherwise shifted minima (cheap where every output is near the other kind), falling back
  // to the lower envelope when they would need too many shifts (see Backoff).
  template <bool inside>
  void transform_kind(std::int32_t* f, const std::uint8_t* occ, int len, int outputs,
                      Backoff& backoff) {
    if (8 * outputs <= len) {
      local_pass<inside>(f, occ, len);
      return;
    }
    if (backoff.skip > 0) {
      --backoff.skip;
    } else if (shift_pass<inside>(f, occ, len)) {
      backoff.after_failure = 1;
      return;
    } else {
      backoff.skip = backoff.after_failure;
      backoff.after_failure = std::min(2 * backoff.after_failure, 16);
    }
    envelope_pass<inside>(f, occ, len);
  }

  // The 1-D transform as out(q) = min over d of d^2 + g(q -+ d), with g the line with the
  // other kind's voxels at 0, for d = 1, 2, ... as whole-line passes (branch-free and
  // vectorisable); out(q) is final once (d + 1)^2 >= out(q), so the line is done when that
  // holds for its largest output. Gives up (false, line untouched) after kMaxShifts shifts.
  // int32 with kInf as kBig = 2^30 (above any real squared distance: validate() keeps the
  // squared diagonal below it), so d^2 + g stays within int32. Exact.
  template <bool inside>
  bool shift_pass(std::int32_t* f, const std::uint8_t* occ, int n) {
    constexpr std::int32_t kBig = std::int32_t(1) << 30;
    // g padded by kMaxShifts values of kBig on each side, so no shift reads out of the line.
    std::int32_t* g = shift_line_.data() + kMaxShifts;
    std::int32_t* out = shift_out_.data();
    std::int32_t top = 0;
    for (int q = 0; q < n; ++q) {
      const std::int32_t fq = f[q] == kInf ? kBig : f[q];
      const std::int32_t gq = (occ[q] != 0) == inside ? fq : 0;
      g[q] = gq;
      out[q] = gq;
      top = std::max(top, gq);
    }
    std::fill(g + n, g + n + kMaxShifts, kBig);
    for (int d = 1; static_cast<std::int64_t>(d) * d < top; ++d) {
      if (d > kMaxShifts || d >= n) {
        // d >= n: no voxel of the line is left to reach; the rest have no site.
        if (d < n) return false;
        break;
      }
      const std::int32_t d2 = d * d;
      top = 0;
      for (int q = 0; q < n; ++q) {
        const std::int32_t m = d2 + std::min(g[q - d], g[q + d]);
        const std::int32_t o = std::min(out[q], m);
        out[q] = o;
        top = std::max(top, o);
      }
    }
    for (int q = 0; q < n; ++q) {  // a select, not a branch: vectorises
      const std::int32_t v = out[q] >= kBig ? kInf : out[q];
      f[q] = (occ[q] != 0) == inside ? v : f[q];
    }
    return true;
  }

  // One 1-D squared distance transform (F&H, lower envelope of the parabolas
  // (x - p)^2 + f(p)) of the field for one sign. inside = false: sites are occupied voxels
  // (value 0) and free voxels carry their partial distance; outputs go to free voxels.
  // inside = true: the roles swap. Integer arithmetic throughout: the intersection
  // s = (a_q - a_p) / (2 (q - p)), a = f + x^2, is kept as a fraction and compared by cross
  // multiplication, so the transform is exact and division-free.
  template <bool inside>
  void envelope_pass(std::int32_t* f, const std::uint8_t* occ, int n) {
    int* v = envelope_sites_.data();
    std::int64_t* apex = envelope_apex_.data();  // a = f(v) + v^2 of each parabola
    std::int64_t* num = envelope_num_.data();    // boundary z[k] = num[k] / den[k], den > 0
    std::int64_t* den = envelope_den_.data();
    int k = -1;
    for (int q = 0; q < n; ++q) {
      const std::int32_t fq = (occ[q] != 0) == inside ? f[q] : 0;
      if (fq == kInf) continue;
      const std::int64_t a_q = static_cast<std::int64_t>(fq) + static_cast<std::int64_t>(q) * q;
      std::int64_t s_num = 0, s_den = 1;
      while (k >= 0) {
        s_num = a_q - apex[k];
        s_den = 2 * static_cast<std::int64_t>(q - v[k]);
        // Pop parabola k if the new one overtakes it before its interval starts.
        if (k > 0 && s_num * den[k] <= num[k] * s_den) {
          --k;
        } else {
          break;
        }
      }
      ++k;
      v[k] = q;
      apex[k] = a_q;
      num[k] = s_num;  // unused for k = 0 (its interval starts at -inf)
      den[k] = s_den;
    }
    if (k < 0) return;  // no site: values stay kInf
    // Parabola j is lowest for q in (z_j, z_{j+1}]: an integer range from floor(z_j) + 1
    // to floor(z_{j+1}), filled by a branch-free loop over the line's outputs.
    int q = 0;
    for (int j = 0; j <= k && q < n; ++j) {
      int end = n - 1;
      if (j < k) {
        const std::int64_t a = num[j + 1], b = den[j + 1];             // b > 0
        const std::int64_t fl = a >= 0 ? a / b : -((-a + b - 1) / b);  // floor(a / b)
        end = static_cast<int>(std::min<std::int64_t>(fl, n - 1));
      }
      const std::int64_t vj = v[j], aj = apex[j];
      for (; q <= end; ++q) {
        // (q - v)^2 + f(v) = q^2 - 2 q v + a(v): needs no copy of the input line.
        const std::int64_t q64 = q;
        const std::int32_t value = static_cast<std::int32_t>(q64 * q64 - 2 * q64 * vj + aj);
        f[q] = (occ[q] != 0) == inside ? value : f[q];
      }
    }
  }

  // The same transform for a line with few outputs: each output scans outwards only while
  // the squared offset is below its best value; a voxel of the other kind (value 0) ends
  // the scan, so the cost is the length of the run around it. Results wait in a side list
  // until every scan has read the unmodified input. Exact, like envelope_pass.
  template <bool inside>
  void local_pass(std::int32_t* f, const std::uint8_t* occ, int n) {
    int* where = envelope_sites_.data();
    std::int64_t* value = envelope_apex_.data();
    int count = 0;
    for (int q = 0; q < n; ++q) {
      if ((occ[q] != 0) != inside) continue;
      std::int32_t best = f[q];
      for (int d = 1; d < n && d * d < best; ++d) {
        const std::int32_t d2 = d * d;
        const int lo = q - d, hi = q + d;
        if (lo >= 0) {
          const std::int32_t fl = (occ[lo] != 0) == inside ? f[lo] : 0;
          if (fl != kInf) best = std::min(best, d2 + fl);
        }
        if (hi < n) {
          const std::int32_t fh = (occ[hi] != 0) == inside ? f[hi] : 0;
          if (fh != kInf) best = std::min(best, d2 + fh);
        }
        if (lo < 0 && hi >= n) break;
      }
      where[count] = q;
      value[count++] = best;
    }
    for (int i = 0; i < count; ++i) f[where[i]] = static_cast<std::int32_t>(value[i]);
  }

  // Shifts a grid-shaped array so that new element (i,j,k) = old element (i,j,k) + shift,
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
    shift_blocks(ny * nz, nx, nx, 1, shift.x());   // along x within each row
    shift_blocks(nz, nx * ny, ny, nx, shift.y());  // rows within each slab
    shift_blocks(1, 0, nz, nx * ny, shift.z());    // whole slabs
  }

  Params params_;
  Status status_ = Status::success;
  int nx_ = 0, ny_ = 0, nz_ = 0;
  Scalar empty_distance_ = Scalar(0);   // m, grid diagonal: the value with no site at all
  std::vector<std::uint8_t> occupied_;  // 1 = occupied, x fastest, then y, then z
  std::vector<std::int32_t> squared_;   // squared EDT in voxels after x and y (one sign each)
  std::vector<Scalar> root_table_;      // root_table_[s] = res * sqrt(s) (m)
  std::vector<Scalar> distance_;        // signed distance (m) at voxel centres
  std::vector<int> envelope_sites_;     // F&H: parabola apexes
  std::vector<std::int64_t> envelope_apex_, envelope_num_, envelope_den_;  // F&H envelope
  std::vector<std::int32_t> shift_line_, shift_out_;  // shift_pass: padded line, output
  std::vector<std::int32_t> tile_;                    // gathered lines, contiguous
  std::vector<std::uint8_t> tile_occupied_;
};

}  // namespace understory
