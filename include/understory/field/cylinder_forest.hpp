#pragma once
// An analytic forest: vertical capped cylinders (trunks) plus an optional ground plane, with
// the exact signed distance, its gradient and its Hessian, and a 2-D uniform hash grid that
// makes a query O(1) in the number of trunks. Definitions and the kink conventions are in
// docs/fields.md.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include "understory/core/status.hpp"
#include "understory/core/types.hpp"
#include "understory/field/trunk.hpp"

namespace understory {

/// Signed distance (m) from p to one capped vertical cylinder, with optional gradient and
/// Hessian of the active piece. With rho = |p_xy - c|, radial r = rho - R and axial
/// a = max(base - z, z - top):
///   inside  (r <= 0 and a <= 0): d = max(r, a)                       (ties: radial)
///   outside:                     d = sqrt(max(r,0)^2 + max(a,0)^2)
/// Pieces: radial d = r, grad (n, 0), H = (I2 - n n^T) / rho in the xy block (n the unit
/// horizontal direction from the axis); axial d = a, grad (0, 0, +-1), H = 0; rim
/// d = |(r, a)|, grad = (r e_r + a e_a) / d, H = (e_r e_r^T + e_a e_a^T - g g^T) / d + (r/d) H_r.
/// On the axis (rho = 0) n is taken as +x and the radial curvature term is dropped (the
/// distance has a ridge there and no Hessian exists).
template <typename Scalar>
Scalar cylinder_signed_distance(const Trunk<Scalar>& trunk, const Vector3<Scalar>& p,
                                Vector3<Scalar>* gradient = nullptr,
                                Matrix3<Scalar>* hessian = nullptr) {
  const Scalar dx = p.x() - trunk.center.x();
  const Scalar dy = p.y() - trunk.center.y();
  const Scalar rho = std::sqrt(dx * dx + dy * dy);
  const Scalar r = rho - trunk.radius;
  const Scalar below = trunk.base - p.z();
  const Scalar above = p.z() - trunk.top;
  const Scalar a = std::max(below, above);
  const Scalar axial_sign = above >= below ? Scalar(1) : Scalar(-1);

  enum class Piece { radial, axial, rim };
  Piece piece;
  Scalar d;
  if (r <= Scalar(0) && a <= Scalar(0)) {
    piece = r >= a ? Piece::radial : Piece::axial;
    d = std::max(r, a);
  } else if (a <= Scalar(0)) {
    piece = Piece::radial;
    d = r;
  } else if (r <= Scalar(0)) {
    piece = Piece::axial;
    d = a;
  } else {
    piece = Piece::rim;
    d = std::sqrt(r * r + a * a);
  }
  if (!gradient && !hessian) return d;

  const bool on_axis = !(rho > Scalar(0));
  const Scalar inv_rho = on_axis ? Scalar(0) : Scalar(1) / rho;
  const Scalar nx = on_axis ? Scalar(1) : dx * inv_rho;
  const Scalar ny = on_axis ? Scalar(0) : dy * inv_rho;
  const Vector3<Scalar> e_r(nx, ny, Scalar(0));
  const Vector3<Scalar> e_a(Scalar(0), Scalar(0), axial_sign);
  Matrix3<Scalar> h_r = Matrix3<Scalar>::Zero();
  if (hessian && !on_axis && piece != Piece::axial) {
    h_r(0, 0) = (Scalar(1) - nx * nx) * inv_rho;
    h_r(0, 1) = h_r(1, 0) = -nx * ny * inv_rho;
    h_r(1, 1) = (Scalar(1) - ny * ny) * inv_rho;
  }
  Vector3<Scalar> g;
  switch (piece) {
    case Piece::radial:
      g = e_r;
      break;
    case Piece::axial:
      g = e_a;
      break;
    case Piece::rim:
      g = (r * e_r + a * e_a) / d;
      break;
  }
  if (gradient) *gradient = g;
  if (hessian) {
    switch (piece) {
      case Piece::radial:
        *hessian = h_r;
        break;
      case Piece::axial:
        hessian->setZero();
        break;
      case Piece::rim:
        *hessian =
            (e_r * e_r.transpose() + e_a * e_a.transpose() - g * g.transpose()) / d + (r / d) * h_r;
        break;
    }
  }
  return d;
}

/// Status of a trunk list and forest parameters: invalid_parameters for radius <= 0,
/// top < base, cell_size <= 0 or max_distance <= 0; non_finite_input for NaN/inf anywhere
/// (max_distance may be +inf).
template <typename Scalar, typename Params>
Status validate_forest(const std::vector<Trunk<Scalar>>& trunks, const Params& params) {
  using std::isfinite;
  if (!isfinite(params.cell_size) || std::isnan(params.max_distance) ||
      (params.ground_height && !isfinite(*params.ground_height)))
    return Status::non_finite_input;
  if (!(params.cell_size > Scalar(0)) || !(params.max_distance > Scalar(0)))
    return Status::invalid_parameters;
  for (const Trunk<Scalar>& t : trunks) {
    if (!isfinite(t.center.x()) || !isfinite(t.center.y()) || !isfinite(t.radius) ||
        !isfinite(t.base) || !isfinite(t.top))
      return Status::non_finite_input;
    if (!(t.radius > Scalar(0)) || t.top < t.base) return Status::invalid_parameters;
  }
  return Status::success;
}

template <typename Scalar = double>
class CylinderForest {
 public:
  struct Params {
    /// Minimum hash-grid cell edge (m). The edge used (cell_size()) is the largest of this,
    /// the mean spacing s = sqrt(area / N) of the trunks' bounding box, and whatever keeps
    /// the grid within max(2^16, 16 N) cells: about one trunk per cell. Each cell lists the
    /// trunks within 0.75 min(s, edge) of it, so most queries read one cell whatever the
    /// density. The floor bounds memory in very dense stands (~7 listed copies per trunk
    /// at the default).
    Scalar cell_size = Scalar(1.0);
    /// z (m) of a ground plane (the half-space below it is solid); none = no ground.
    std::optional<Scalar> ground_height;
    /// Distance cap (m). The field returned is min(d, max_distance): exact wherever the true
    /// distance is at most the cap; farther queries return max_distance with zero gradient
    /// and Hessian. It bounds the ring search in empty regions, and keeps the value finite in
    /// a world without obstacles. 100 m is far beyond any clearance or sensing range the
    /// planner uses; +inf is allowed (then an empty world returns +inf).
    Scalar max_distance = Scalar(100.0);
  };

  /// Builds the hash grid. Invalid trunks or parameters leave the forest empty (no trunks,
  /// no ground, every query returns max_distance or, if that is invalid, 100 m) and set
  /// status(); see validate_forest.
  explicit CylinderForest(std::vector<Trunk<Scalar>> trunks, Params params = {})
      : trunks_(std::move(trunks)), params_(params) {
    status_ = validate_forest(trunks_, params_);
    if (status_ != Status::success) {
      trunks_.clear();
      params_ = Params{};
      return;
    }
    build_grid();
  }

  Status status() const { return status_; }
  const std::vector<Trunk<Scalar>>& trunks() const { return trunks_; }
  const Params& params() const { return params_; }
  /// Hash-grid cell edge actually used (m), >= params().cell_size.
  Scalar cell_size() const { return cell_; }

  /// Exact signed distance (m) to the union of trunks and ground (min over pieces), capped
  /// at max_distance; gradient of the active piece when gradient != nullptr.
  Scalar operator()(const Vector3<Scalar>& p, Vector3<Scalar>* gradient) const {
    return (*this)(p, gradient, nullptr);
  }

  /// As above, plus the analytic Hessian of the active piece (cylinder_signed_distance; the
  /// ground and the cap have zero Hessian). On a kink (two pieces equally near) the first
  /// found is used: the one-sided derivatives of that piece.
  Scalar operator()(const Vector3<Scalar>& p, Vector3<Scalar>* gradient,
                    Matrix3<Scalar>* hessian) const {
    if (std::isnan(p.x()) || std::isnan(p.y()) || std::isnan(p.z())) {
      // A NaN query is answered with NaN (value, gradient, Hessian) so the caller can name
      // it (the planner reports Status::field_non_finite); O(1), no grid access.
      constexpr Scalar nan = std::numeric_limits<Scalar>::quiet_NaN();
      if (gradient) gradient->setConstant(nan);
      if (hessian) hessian->setConstant(nan);
      return nan;
    }
    const Nearest n = nearest(p, true);
    if (n.cell_entry != kNone) {
      return cylinder_signed_distance(cell_trunks_[n.cell_entry].trunk, p, gradient, hessian);
    }
    if (gradient) {
      *gradient = Vector3<Scalar>::Zero();
      if (n.ground) gradient->z() = Scalar(1);
    }
    if (hessian) hessian->setZero();
    return n.distance;
  }

  /// Index into trunks() of the nearest trunk (ignoring the ground), or none when no trunk
  /// is within max_distance (none for a NaN query).
  std::optional<std::size_t> nearest_trunk(const Vector3<Scalar>& p) const {
    if (std::isnan(p.x()) || std::isnan(p.y()) || std::isnan(p.z())) return std::nullopt;
    const Nearest n = nearest(p, false);
    if (n.cell_entry == kNone) return std::nullopt;
    return static_cast<std::size_t>(cell_trunk_index_[n.cell_entry]);
  }

 private:
  static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  // Grid shape, in units of the mean trunk spacing s = sqrt(area / N) (chosen by measurement,
  // docs/fields.md): cells of edge s, lists reaching 0.75 s beyond each cell. For uniformly
  // scattered trunks the nearest is then usually within the margin and the query ends after
  // p's own cell (1.2 cells read per query on average); ~7 listed copies per trunk.
  static constexpr double kCellPerSpacing = 1.0;
  static constexpr double kMarginPerSpacing = 0.75;

  struct Nearest {
    Scalar distance;
    std::uint32_t cell_entry;  // index into cell_trunks_, kNone if the ground or cap won
    bool ground;
  };

  void build_grid() {
    if (trunks_.empty()) {
      nx_ = ny_ = 0;
      cell_ = params_.cell_size;
      margin_ = Scalar(0);
      return;
    }
    Scalar x_min = std::numeric_limits<Scalar>::max(), y_min = x_min;
    Scalar x_max = std::numeric_limits<Scalar>::lowest(), y_max = x_max;
    for (const Trunk<Scalar>& t : trunks_) {
      x_min = std::min(x_min, t.center.x() - t.radius);
      y_min = std::min(y_min, t.center.y() - t.radius);
      x_max = std::max(x_max, t.center.x() + t.radius);
      y_max = std::max(y_max, t.center.y() + t.radius);
    }
    const double max_cells = std::max(65536.0, 16.0 * static_cast<double>(trunks_.size()));
    const double area = static_cast<double>(x_max - x_min) * static_cast<double>(y_max - y_min);
    // At least the mean area per trunk, so a sparse forest still finds a trunk within the
    // first ring or two instead of scanning many empty cells.
    const double per_trunk = std::sqrt(area / static_cast<double>(trunks_.size()));
    cell_ = std::max({params_.cell_size, static_cast<Scalar>(std::sqrt(area / max_cells)),
                      static_cast<Scalar>(kCellPerSpacing * per_trunk)});
    // Grow further if a thin, long extent still overflows the budget.
    for (;;) {
      nx_ = static_cast<int>(std::floor((x_max - x_min) / cell_)) + 1;
      ny_ = static_cast<int>(std::floor((y_max - y_min) / cell_)) + 1;
      if (static_cast<double>(nx_) * ny_ <= max_cells) break;
      cell_ *= Scalar(1.5);
    }
    x0_ = x_min;
    y0_ = y_min;
    x1_ = x0_ + cell_ * static_cast<Scalar>(nx_);
    y1_ = y0_ + cell_ * static_cast<Scalar>(ny_);
    inv_cell_ = Scalar(1) / cell_;
    // Lists are padded by the margin (Chebyshev) and queries trust a margin a hair smaller,
    // so rounding in the cell arithmetic cannot lose a trunk.
    const Scalar list_margin =
        static_cast<Scalar>(kMarginPerSpacing * std::min(per_trunk, static_cast<double>(cell_)));
    margin_ = list_margin * Scalar(0.999);

    // Counting sort of (cell, trunk) pairs into CSR: each trunk is listed in every cell that
    // its disk's bounding square, grown by list_margin on each side, touches. So a trunk
    // absent from a block of cells has its whole disk more than margin_ (Chebyshev) outside
    // that block; the search bounds in nearest() rely on it.
    const std::size_t cells = static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_);
    cell_start_.assign(cells + 1, 0);
    auto span = [&](const Trunk<Scalar>& t, int& i0, int& i1, int& j0, int& j1) {
      const Scalar reach = t.radius + list_margin;
      i0 = clamp_x(t.center.x() - reach);
      i1 = clamp_x(t.center.x() + reach);
      j0 = clamp_y(t.center.y() - reach);
      j1 = clamp_y(t.center.y() + reach);
    };
    int i0, i1, j0, j1;
    for (const Trunk<Scalar>& t : trunks_) {
      span(t, i0, i1, j0, j1);
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i) ++cell_start_[cell_id(i, j) + 1];
    }
    for (std::size_t c = 0; c < cells; ++c) cell_start_[c + 1] += cell_start_[c];
    cell_trunks_.resize(cell_start_[cells]);
    cell_trunk_index_.resize(cell_start_[cells]);
    std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
    for (std::size_t k = 0; k < trunks_.size(); ++k) {
      const Trunk<Scalar>& t = trunks_[k];
      span(t, i0, i1, j0, j1);
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i) {
          const std::uint32_t slot = fill[cell_id(i, j)]++;
          // Horizontal distance from the cell's rectangle to the disk (0 if they overlap).
          const Scalar cx0 = x0_ + cell_ * static_cast<Scalar>(i);
          const Scalar cy0 = y0_ + cell_ * static_cast<Scalar>(j);
          const Scalar gx = std::max({cx0 - t.center.x(), t.center.x() - (cx0 + cell_), Scalar(0)});
          const Scalar gy = std::max({cy0 - t.center.y(), t.center.y() - (cy0 + cell_), Scalar(0)});
          const Scalar gap = std::max(std::sqrt(gx * gx + gy * gy) - t.radius, Scalar(0));
          cell_trunks_[slot] = CellEntry{t, gap * Scalar(0.999)};  // rounded down: a bound
          cell_trunk_index_[slot] = static_cast<std::uint32_t>(k);
        }
    }
    // Each cell's list in increasing gap, so a query inside the cell stops at the first
    // entry whose gap reaches the best distance (scan_cell). Scratch sized once for the
    // longest list.
    std::uint32_t longest = 0;
    for (std::size_t c = 0; c < cells; ++c)
      longest = std::max(longest, cell_start_[c + 1] - cell_start_[c]);
    std::vector<std::uint32_t> order(longest);
    std::vector<CellEntry> entries(longest);
    std::vector<std::uint32_t> indices(longest);
    for (std::size_t c = 0; c < cells; ++c) {
      const std::uint32_t b = cell_start_[c], count = cell_start_[c + 1] - b;
      if (count < 2) continue;
      for (std::uint32_t k = 0; k < count; ++k) order[k] = k;
      std::sort(order.begin(), order.begin() + count, [&](std::uint32_t l, std::uint32_t r) {
        return cell_trunks_[b + l].gap < cell_trunks_[b + r].gap;
      });
      for (std::uint32_t k = 0; k < count; ++k) {
        entries[k] = cell_trunks_[b + order[k]];
        indices[k] = cell_trunk_index_[b + order[k]];
      }
      std::copy(entries.begin(), entries.begin() + count, cell_trunks_.begin() + b);
      std::copy(indices.begin(), indices.begin() + count, cell_trunk_index_.begin() + b);
    }
  }

  std::size_t cell_id(int i, int j) const {
    return static_cast<std::size_t>(j) * static_cast<std::size_t>(nx_) +
           static_cast<std::size_t>(i);
  }
  // Cell coordinate of x, clamped to the grid (the clamp happens in floating point so far
  // points cannot overflow the int conversion).
  int clamp_x(Scalar x) const { return clamp_cell((x - x0_) * inv_cell_, nx_); }
  int clamp_y(Scalar y) const { return clamp_cell((y - y0_) * inv_cell_, ny_); }
  static int clamp_cell(Scalar f, int n) {
    const Scalar c = std::floor(f);
    if (!(c >= Scalar(0))) return 0;  // also catches NaN
    if (c >= static_cast<Scalar>(n - 1)) return n - 1;
    return static_cast<int>(c);
  }

  // Evaluates every trunk listed in cell c that could beat the best. in_cell: p lies in the
  // cell, so an entry's gap bounds its distance from below and the sorted scan can stop.
  template <bool in_cell>
  void scan_cell(std::size_t c, const Vector3<Scalar>& p, Nearest& best) const {
    for (std::uint32_t e = cell_start_[c], end = cell_start_[c + 1]; e < end; ++e) {
      // Sorted by gap: the rest are no nearer. A zero gap never stops the scan: such a
      // trunk may contain p and beat a negative best.
      const Scalar gap = cell_trunks_[e].gap;
      if (in_cell && gap > Scalar(0) && gap >= best.distance) break;
      const Trunk<Scalar>& t = cell_trunks_[e].trunk;
      // Cheap reject without a square root: the distance is at least rho - R, so skip when
      // rho >= best + R.
      const Scalar dx = p.x() - t.center.x(), dy = p.y() - t.center.y();
      const Scalar reach = best.distance + t.radius;
      if (reach <= Scalar(0) || dx * dx + dy * dy >= reach * reach) continue;
      const Scalar d = cylinder_signed_distance<Scalar>(t, p);
      if (d < best.distance) best = Nearest{d, e, false};
    }
  }

  // A cell of ring k >= 1 whose rectangle is at least `skip` (horizontally) from p holds no
  // trunk that can beat the best and is not also listed in a nearer cell (see nearest()).
  void visit_cell(int i, int j, const Vector3<Scalar>& p, Scalar skip, Nearest& best) const {
    const Scalar cx0 = x0_ + cell_ * static_cast<Scalar>(i);
    const Scalar cy0 = y0_ + cell_ * static_cast<Scalar>(j);
    const Scalar gx = std::max({cx0 - p.x(), p.x() - (cx0 + cell_), Scalar(0)});
    const Scalar gy = std::max({cy0 - p.y(), p.y() - (cy0 + cell_), Scalar(0)});
    if (gx * gx + gy * gy >= skip * skip) return;
    scan_cell<false>(cell_id(i, j), p, best);
  }

  // Ring search outwards from p's (clamped) cell. With p inside the grid rectangle and
  // m = margin_: a trunk not listed in the block of rings 0..k has its disk more than m
  // outside the block, so its distance is at least m plus the gap from p to the nearest block
  // side that still has grid beyond it; the search stops when that bound reaches the best
  // distance (ground and cap included). Usually that happens after p's own cell. In ring
  // k >= 1 (where best > m) a cell at gap >= best - m from p is skipped: a trunk nearer than
  // best has a point within Chebyshev distance m of its disk at distance < best - m from p,
  // in a cell that lists it (inside the block, or the bound would not have failed). Ring 0
  // holds every trunk whose disk contains p, the only ones that can beat a negative best.
  // Outside the grid rectangle the same holds with m = 0 (no trunk contains p there).
  Nearest nearest(const Vector3<Scalar>& p, bool with_ground) const {
    Nearest best{params_.max_distance, kNone, false};
    if (with_ground && params_.ground_height) {
      const Scalar dg = p.z() - *params_.ground_height;
      if (dg < best.distance) best = Nearest{dg, kNone, true};
    }
    if (nx_ == 0) return best;
    const bool in_rect = p.x() >= x0_ && p.x() <= x1_ && p.y() >= y0_ && p.y() <= y1_;
    Scalar margin = margin_;
    if (!in_rect) {
      // Outside the grid rectangle no trunk contains p, so its horizontal distance to the
      // rectangle bounds every trunk distance from below. (Inside it the bound is void: a
      // trunk containing p may be nearer than a negative ground distance.)
      const Scalar gx = std::max({x0_ - p.x(), p.x() - x1_, Scalar(0)});
      const Scalar gy = std::max({y0_ - p.y(), p.y() - y1_, Scalar(0)});
      if (!(best.distance > Scalar(0)) || gx * gx + gy * gy >= best.distance * best.distance)
        return best;
      margin = Scalar(0);
    }

    const int ci = clamp_x(p.x());
    const int cj = clamp_y(p.y());
    constexpr Scalar inf = std::numeric_limits<Scalar>::infinity();
    if (in_rect) {
      scan_cell<true>(cell_id(ci, cj), p, best);
    } else {
      scan_cell<false>(cell_id(ci, cj), p, best);
    }
    for (int k = 0;; ++k) {
      if (k > 0) {
        const Scalar skip = best.distance - margin;
        const int i_lo = std::max(ci - k, 0), i_hi = std::min(ci + k, nx_ - 1);
        if (cj - k >= 0)
          for (int i = i_lo; i <= i_hi; ++i) visit_cell(i, cj - k, p, skip, best);
        if (cj + k < ny_)
          for (int i = i_lo; i <= i_hi; ++i) visit_cell(i, cj + k, p, skip, best);
        const int j_lo = std::max(cj - k + 1, 0), j_hi = std::min(cj + k - 1, ny_ - 1);
        if (ci - k >= 0)
          for (int j = j_lo; j <= j_hi; ++j) visit_cell(ci - k, j, p, skip, best);
        if (ci + k < nx_)
          for (int j = j_lo; j <= j_hi; ++j) visit_cell(ci + k, j, p, skip, best);
      }
      const Scalar left = ci - k > 0 ? p.x() - (x0_ + cell_ * static_cast<Scalar>(ci - k)) : inf;
      const Scalar right =
          ci + k < nx_ - 1 ? (x0_ + cell_ * static_cast<Scalar>(ci + k + 1)) - p.x() : inf;
      const Scalar down = cj - k > 0 ? p.y() - (y0_ + cell_ * static_cast<Scalar>(cj - k)) : inf;
      const Scalar up =
          cj + k < ny_ - 1 ? (y0_ + cell_ * static_cast<Scalar>(cj + k + 1)) - p.y() : inf;
      const Scalar bound = std::min({left, right, down, up});
      if (bound == inf || bound + margin >= best.distance) break;
    }
    return best;
  }

  std::vector<Trunk<Scalar>> trunks_;
  Params params_;
  Status status_ = Status::success;
  Scalar cell_ = Scalar(2);
  Scalar inv_cell_ = Scalar(0.5);
  Scalar x0_ = Scalar(0), y0_ = Scalar(0);
  Scalar x1_ = Scalar(0), y1_ = Scalar(0);  // far corner of the grid rectangle (m)
  Scalar margin_ = Scalar(0);               // m, how far beyond a cell its list reaches
  int nx_ = 0, ny_ = 0;
  std::vector<std::uint32_t> cell_start_;  // CSR offsets, size nx*ny + 1
  struct CellEntry {
    Trunk<Scalar> trunk;  // a copy, in cell order (no indirection)
    Scalar gap;           // m, lower bound of the horizontal distance from the cell to the disk
  };
  std::vector<CellEntry> cell_trunks_;
  std::vector<std::uint32_t> cell_trunk_index_;  // index into trunks_ of each copy
};

}  // namespace understory
