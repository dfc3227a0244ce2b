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
#include <new>
#include <optional>
#include <type_traits>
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

/// Ranges a forest must lie in (m). Outside them the hash grids cannot be built in bounded
/// time and memory: a radius below the rounding of its centre, or a forest so far from the
/// origin that its extent rounds to 0, gives a cell edge of 0 (the build's growth loop
/// never ends); a cell edge of 1e-300 m over 100 m gives 1e302 cells.
struct ForestLimits {
  static constexpr double min_radius = 1e-6;     ///< smallest trunk radius (m)
  static constexpr double max_radius = 1e4;      ///< largest trunk radius (m)
  static constexpr double max_coordinate = 1e9;  ///< largest |x|, |y|, |base|, |top|, |ground|
  static constexpr double min_cell_size = 1e-3;  ///< Params::cell_size range (m)
  static constexpr double max_cell_size = 1e4;
};

namespace detail {
template <typename Params, typename = void>
struct has_max_bytes : std::false_type {};
template <typename Params>
struct has_max_bytes<Params, std::void_t<decltype(std::declval<const Params&>().max_bytes)>>
    : std::true_type {};
}  // namespace detail

/// Null when a trunk list and forest parameters are usable, else what is wrong, naming the
/// parameter and its valid range. Statuses: see validate_forest.
template <typename Scalar, typename Params>
const char* forest_problem(const std::vector<Trunk<Scalar>>& trunks, const Params& params,
                           Status* status = nullptr) {
  using std::isfinite;
  using L = ForestLimits;
  auto fail = [&](Status s, const char* why) {
    if (status) *status = s;
    return why;
  };
  if (!isfinite(params.cell_size) || std::isnan(params.max_distance) ||
      (params.ground_height && !isfinite(*params.ground_height)))
    return fail(Status::non_finite_input, "cell_size, max_distance or ground_height is NaN or inf");
  if (!(params.cell_size >= Scalar(L::min_cell_size) &&
        params.cell_size <= Scalar(L::max_cell_size)))
    return fail(Status::invalid_parameters, "cell_size must be in [1e-3, 1e4] m");
  if (!(params.max_distance > Scalar(0)))
    return fail(Status::invalid_parameters, "max_distance must be > 0 m (+inf allowed)");
  if (params.ground_height && !(std::abs(*params.ground_height) <= Scalar(L::max_coordinate)))
    return fail(Status::invalid_parameters, "|ground_height| must be <= 1e9 m");
  if constexpr (detail::has_max_bytes<Params>::value) {
    if (!(params.max_bytes > 0.0 && std::isfinite(params.max_bytes)))
      return fail(Status::invalid_parameters, "max_bytes must be > 0 and finite");
  }
  for (const Trunk<Scalar>& t : trunks) {
    if (!isfinite(t.center.x()) || !isfinite(t.center.y()) || !isfinite(t.radius) ||
        !isfinite(t.base) || !isfinite(t.top))
      return fail(Status::non_finite_input, "a trunk has a NaN or inf centre, radius, base or top");
    if (!(t.radius > Scalar(0))) return fail(Status::invalid_parameters, "a trunk radius is <= 0");
    if (t.top < t.base) return fail(Status::invalid_parameters, "a trunk has top < base");
    if (!(t.radius >= Scalar(L::min_radius) && t.radius <= Scalar(L::max_radius)))
      return fail(Status::invalid_parameters, "a trunk radius is outside [1e-6, 1e4] m");
    using std::abs;
    if (!(abs(t.center.x()) <= Scalar(L::max_coordinate) &&
          abs(t.center.y()) <= Scalar(L::max_coordinate) &&
          abs(t.base) <= Scalar(L::max_coordinate) && abs(t.top) <= Scalar(L::max_coordinate)))
      return fail(Status::invalid_parameters,
                  "a trunk coordinate is beyond 1e9 m from the origin: use a local frame");
  }
  if (status) *status = Status::success;
  return nullptr;
}

/// Status of a trunk list and forest parameters: invalid_parameters for a radius <= 0 or
/// outside ForestLimits, top < base, cell_size outside [1e-3, 1e4] m, max_distance <= 0,
/// coordinates beyond 1e9 m, max_bytes (where Params has it) <= 0 or not finite;
/// non_finite_input for NaN/inf anywhere (max_distance may be +inf). Whether the hash grid
/// fits in max_bytes depends on the grid's layout, which only the constructor computes (in
/// O(N), before it allocates): a forest that passes here can still be refused there, with
/// status() invalid_parameters and a message that says what to change.
template <typename Scalar, typename Params>
Status validate_forest(const std::vector<Trunk<Scalar>>& trunks, const Params& params) {
  Status s = Status::success;
  forest_problem(trunks, params, &s);
  return s;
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
    /// Largest memory (bytes) the hash grids may take, 1 GiB. Each trunk is listed in every
    /// cell its disk touches, so huge radii times many trunks need N^2 entries (3000 trunks
    /// of radius 1e4 m: ~10 GB): such a forest is invalid_parameters, not a std::bad_alloc.
    double max_bytes = 1073741824.0;
  };

  /// Builds the hash grid. Invalid trunks or parameters leave the forest empty (no trunks,
  /// no ground, every query returns max_distance or, if that is invalid, 100 m) and set
  /// status(); see validate_forest. So does a grid that would need more than
  /// Params::max_bytes, or whose allocation fails (invalid_parameters, message() says what
  /// to change). Never throws std::bad_alloc.
  explicit CylinderForest(std::vector<Trunk<Scalar>> trunks, Params params = {})
      : trunks_(std::move(trunks)), params_(params) {
    if (const char* why = forest_problem(trunks_, params_, &status_)) message_ = why;
    if (status_ != Status::success) {
      make_empty();
      return;
    }
    const char* why = nullptr;
    try {
      why = build_grid();
    } catch (const std::bad_alloc&) {
      why =
          "allocation of the hash grid failed: fewer trunks or smaller radii (each trunk is "
          "listed in every cell its disk touches), or a larger cell_size";
    }
    if (why != nullptr) {
      status_ = Status::invalid_parameters;
      message_ = why;
      make_empty();
    }
  }

  Status status() const { return status_; }
  /// Why status() is not success (names the parameter and its range); empty on success.
  const char* message() const { return message_; }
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
    if (fast_nx_ > 0) {
      Scalar d;
      if (fast_query(p, gradient, hessian, d)) return d;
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

  /// Heap memory (bytes) held by the forest: trunks, the general grid and the candidate
  /// grid (capacities, so what is resident once touched).
  std::size_t memory_bytes() const {
    return trunks_.capacity() * sizeof(Trunk<Scalar>) +
           cell_start_.capacity() * sizeof(std::uint32_t) +
           cell_trunks_.capacity() * sizeof(CellEntry) +
           cell_trunk_index_.capacity() * sizeof(std::uint32_t) +
           fast_start_.capacity() * sizeof(std::uint32_t) +
           fast_index_.capacity() * sizeof(std::uint32_t) +
           fast_trunks_.capacity() * sizeof(FastTrunk);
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
  static constexpr double kMarginPerSpacing = 0.0;
  // Candidate grid (fast_query): cell edge as a fraction of the mean spacing, subcells per
  // edge for the per-cell filter, rings searched at build before a cell is left to the
  // general search, and the cell budget per trunk. Chosen by measurement (docs/fields.md).
  static constexpr double kFastCellPerSpacing = 0.5;
  static constexpr int kFastSubcells = 4;
  static constexpr int kFastMaxRings = 6;
  static constexpr double kFastCellsPerTrunk = 8.0;

  struct Nearest {
    Scalar distance;
    std::uint32_t cell_entry;  // index into cell_trunks_, kNone if the ground or cap won
    bool ground;
  };

  // The state of a forest without trunks (also after a failed build: no partial grid).
  void make_empty() {
    std::vector<Trunk<Scalar>>().swap(trunks_);
    params_ = Params{};
    nx_ = ny_ = fast_nx_ = fast_ny_ = 0;
    cell_ = params_.cell_size;
    margin_ = Scalar(0);
    std::vector<std::uint32_t>().swap(cell_start_);
    std::vector<CellEntry>().swap(cell_trunks_);
    std::vector<std::uint32_t>().swap(cell_trunk_index_);
    std::vector<std::uint32_t>().swap(fast_start_);
    std::vector<std::uint32_t>().swap(fast_index_);
    std::vector<FastTrunk>().swap(fast_trunks_);
  }

  // Null on success, else why the grid was not built (it is then left to make_empty()).
  const char* build_grid() {
    if (trunks_.empty()) {
      nx_ = ny_ = 0;
      cell_ = params_.cell_size;
      margin_ = Scalar(0);
      return nullptr;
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
    // Counts in double: at a small cell edge they exceed int. cell_ >= cell_size > 0, so
    // the loop ends.
    for (;;) {
      const double cx = std::floor(static_cast<double>((x_max - x_min) / cell_)) + 1.0;
      const double cy = std::floor(static_cast<double>((y_max - y_min) / cell_)) + 1.0;
      if (cx * cy <= max_cells) {
        nx_ = static_cast<int>(cx);
        ny_ = static_cast<int>(cy);
        break;
      }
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
    auto span = [&](const Trunk<Scalar>& t, int& i0, int& i1, int& j0, int& j1) {
      const Scalar reach = t.radius + list_margin;
      i0 = clamp_x(t.center.x() - reach);
      i1 = clamp_x(t.center.x() + reach);
      j0 = clamp_y(t.center.y() - reach);
      j1 = clamp_y(t.center.y() + reach);
    };
    int i0, i1, j0, j1;
    // Entries and bytes before anything is allocated: the counting loop below visits every
    // (trunk, cell) pair, so an oversized grid must be refused here, in O(N).
    double listed = 0.0;
    for (const Trunk<Scalar>& t : trunks_) {
      span(t, i0, i1, j0, j1);
      listed += (double(i1) - double(i0) + 1.0) * (double(j1) - double(j0) + 1.0);
    }
    if (!(grid_bytes(double(cells), listed) <= params_.max_bytes) || !(listed < double(kNone)))
      return "the hash grid needs more than Params::max_bytes (1 GiB by default): fewer or "
             "thinner trunks (each trunk is listed in every cell its disk touches), or raise "
             "max_bytes";
    cell_start_.assign(cells + 1, 0);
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
    build_fast_grid(static_cast<double>(x_max), static_cast<double>(y_max), per_trunk);
    return nullptr;
  }

  // Bytes of the general grid (offsets, entries, their indices, the fill and sort scratch)
  // plus the candidate grid's fixed part; its candidate lists grow as built (a failed
  // allocation there is caught by the constructor).
  double grid_bytes(double cells, double listed) const {
    const double n = double(trunks_.size());
    const double fast_cells = std::max(65536.0, kFastCellsPerTrunk * n);
    return 2.0 * (cells + 1.0) * sizeof(std::uint32_t) +
           listed * double(sizeof(CellEntry) + sizeof(std::uint32_t)) +
           2.0 * (fast_cells + 1.0) * sizeof(std::uint32_t) + n * double(sizeof(FastTrunk)) +
           4.0 * n * sizeof(std::uint32_t);
  }

  // ---- Candidate grid (the fast path) -------------------------------------------------
  //
  // Every trunk satisfies d >= r = rho - R (all three pieces of cylinder_signed_distance).
  // For a cell C let U = min_j max_{q in C} r_j(q). A trunk i with min_{q in C} r_i(q) > U
  // is beaten everywhere in C by the trunk attaining U, so the minimiser of r over all trunks
  // at any p in C is among the cell's candidates {i : min_C r_i <= U}; the filter is applied
  // per subcell (kFastSubcells^2 of them) and the cell keeps the union, a tighter set. If the
  // winner w also has its axial term a_w <= min(0, r_w) (p within its height, and on the
  // radial piece if inside), then d_w = r_w <= r_j <= d_j for every trunk j: w is the exact
  // nearest trunk. Otherwise (above or below the winner, inside near a cap, outside the
  // grid rectangle, or a cell whose neighbourhood was too empty to bound at build) the
  // general search answers. All arithmetic of the build is in double on cells padded by a
  // rounding allowance, so the filter only ever keeps too many.
  struct alignas(sizeof(Scalar) == 8 ? 32 : 16) FastTrunk {
    Scalar cx, cy, radius;  // m
    float base_up;          // base rounded up to float (m): a conservative z test
    float top_down;         // top rounded down to float (m)
  };

  // True when the candidate grid settles the query (d and derivatives written).
  bool fast_query(const Vector3<Scalar>& p, Vector3<Scalar>* gradient, Matrix3<Scalar>* hessian,
                  Scalar& d) const {
    const Scalar u = (p.x() - x0_) * fast_inv_cell_;
    const Scalar v = (p.y() - y0_) * fast_inv_cell_;
    if (!(u >= Scalar(0) && u <= fast_extent_x_ && v >= Scalar(0) && v <= fast_extent_y_))
      return false;
    const int i = std::min(static_cast<int>(u), fast_nx_ - 1);
    const int j = std::min(static_cast<int>(v), fast_ny_ - 1);
    const std::size_t c = static_cast<std::size_t>(j) * static_cast<std::size_t>(fast_nx_) +
                          static_cast<std::size_t>(i);
    const std::uint32_t b = fast_start_[c], e = fast_start_[c + 1];
    if (b == e) return false;  // left to the general search at build
    const std::uint32_t* ids = fast_index_.data();
    const FastTrunk* ft = fast_trunks_.data();
    // Branch-free minimum of r over the candidates (all are read: ~3 on average).
    std::uint32_t w = ids[b];
    Scalar dx = p.x() - ft[w].cx, dy = p.y() - ft[w].cy;
    Scalar rho = std::sqrt(dx * dx + dy * dy);
    Scalar r = rho - ft[w].radius;
    for (std::uint32_t k = b + 1; k < e; ++k) {
      const std::uint32_t id = ids[k];
      const Scalar dxk = p.x() - ft[id].cx, dyk = p.y() - ft[id].cy;
      const Scalar rhok = std::sqrt(dxk * dxk + dyk * dyk);
      const Scalar rk = rhok - ft[id].radius;
      const bool better = rk < r;
      w = better ? id : w;
      dx = better ? dxk : dx;
      dy = better ? dyk : dy;
      rho = better ? rhok : rho;
      r = better ? rk : r;
    }
    const Scalar z = p.z();
    const Scalar a =
        std::max(static_cast<Scalar>(ft[w].base_up) - z, z - static_cast<Scalar>(ft[w].top_down));
    if (!(a <= std::min(Scalar(0), r))) return false;
    // The same order as nearest(): cap, then ground, then trunks, each winning only when
    // strictly nearer.
    Scalar best = params_.max_distance;
    bool ground = false;
    if (params_.ground_height) {
      const Scalar dg = z - *params_.ground_height;
      if (dg < best) {
        best = dg;
        ground = true;
      }
    }
    if (r < best) {
      // Radial piece of cylinder_signed_distance, same arithmetic (bit-identical result).
      d = r;
      if (!gradient && !hessian) return true;
      const bool on_axis = !(rho > Scalar(0));
      const Scalar inv_rho = on_axis ? Scalar(0) : Scalar(1) / rho;
      const Scalar nx = on_axis ? Scalar(1) : dx * inv_rho;
      const Scalar ny = on_axis ? Scalar(0) : dy * inv_rho;
      if (gradient) *gradient = Vector3<Scalar>(nx, ny, Scalar(0));
      if (hessian) {
        hessian->setZero();
        if (!on_axis) {
          (*hessian)(0, 0) = (Scalar(1) - nx * nx) * inv_rho;
          (*hessian)(0, 1) = (*hessian)(1, 0) = -nx * ny * inv_rho;
          (*hessian)(1, 1) = (Scalar(1) - ny * ny) * inv_rho;
        }
      }
      return true;
    }
    d = best;
    if (gradient) *gradient = Vector3<Scalar>(Scalar(0), Scalar(0), ground ? Scalar(1) : Scalar(0));
    if (hessian) hessian->setZero();
    return true;
  }

  void build_fast_grid(double x_max, double y_max, double per_trunk) {
    const std::size_t n = trunks_.size();
    const double x0 = static_cast<double>(x0_), y0 = static_cast<double>(y0_);
    const double width = x_max - x0, height = y_max - y0;
    const double max_cells = std::max(65536.0, kFastCellsPerTrunk * static_cast<double>(n));
    double h = kFastCellPerSpacing * std::min(per_trunk, static_cast<double>(cell_));
    h = std::max(h, std::sqrt(width * height / max_cells));
    // An extent that rounds to 0 (one thin trunk, or coordinates far from the origin) gives
    // h = 0, and the growth loop below would never end: any positive edge will do there.
    if (!(h > 0.0) || !std::isfinite(h)) h = std::max({width, height, 1.0});
    long long fnx = 0, fny = 0;
    for (;;) {
      fnx = static_cast<long long>(std::floor(width / h)) + 1;
      fny = static_cast<long long>(std::floor(height / h)) + 1;
      if (static_cast<double>(fnx) * static_cast<double>(fny) <= max_cells) break;
      h *= 1.5;
    }
    fast_nx_ = static_cast<int>(fnx);
    fast_ny_ = static_cast<int>(fny);
    fast_cell_ = static_cast<Scalar>(h);
    fast_inv_cell_ = Scalar(1) / fast_cell_;
    fast_extent_x_ = static_cast<Scalar>(fast_nx_);
    fast_extent_y_ = static_cast<Scalar>(fast_ny_);

    fast_trunks_.resize(n);
    double r_max = 0.0;
    for (std::size_t k = 0; k < n; ++k) {
      const Trunk<Scalar>& t = trunks_[k];
      float base_up = static_cast<float>(t.base), top_down = static_cast<float>(t.top);
      if (static_cast<double>(base_up) < static_cast<double>(t.base))
        base_up = std::nextafter(base_up, std::numeric_limits<float>::infinity());
      if (static_cast<double>(top_down) > static_cast<double>(t.top))
        top_down = std::nextafter(top_down, -std::numeric_limits<float>::infinity());
      fast_trunks_[k] = FastTrunk{t.center.x(), t.center.y(), t.radius, base_up, top_down};
      r_max = std::max(r_max, static_cast<double>(t.radius));
    }

    // Home lists: each trunk in the cell of its centre (CSR).
    const std::size_t cells =
        static_cast<std::size_t>(fast_nx_) * static_cast<std::size_t>(fast_ny_);
    auto home = [&](const Trunk<Scalar>& t, int& i, int& j) {
      i = clamp_index((static_cast<double>(t.center.x()) - x0) / h, fast_nx_);
      j = clamp_index((static_cast<double>(t.center.y()) - y0) / h, fast_ny_);
    };
    std::vector<std::uint32_t> home_start(cells + 1, 0), home_list(n);
    int hi, hj;
    for (const Trunk<Scalar>& t : trunks_) {
      home(t, hi, hj);
      ++home_start[static_cast<std::size_t>(hj) * fast_nx_ + hi + 1];
    }
    for (std::size_t c = 0; c < cells; ++c) home_start[c + 1] += home_start[c];
    {
      std::vector<std::uint32_t> fill(home_start.begin(), home_start.end() - 1);
      for (std::size_t k = 0; k < n; ++k) {
        home(trunks_[k], hi, hj);
        home_list[fill[static_cast<std::size_t>(hj) * fast_nx_ + hi]++] =
            static_cast<std::uint32_t>(k);
      }
    }

    // Rounding allowance (m): query-side cell arithmetic in Scalar and build-side in double.
    const double coord =
        std::max({std::fabs(x0), std::fabs(y0), std::fabs(x_max), std::fabs(y_max)});
    const double pad =
        64.0 * static_cast<double>(std::numeric_limits<Scalar>::epsilon()) * (coord + h) + 1e-12;
    struct Rect {
      double x0, y0, x1, y1;
    };
    // Lower and upper bounds of r_t over a rectangle: nearest and farthest point of it.
    auto lower = [&](const FastTrunk& t, const Rect& q) {
      const double cx = static_cast<double>(t.cx), cy = static_cast<double>(t.cy);
      const double gx = std::max({q.x0 - cx, cx - q.x1, 0.0});
      const double gy = std::max({q.y0 - cy, cy - q.y1, 0.0});
      return std::sqrt(gx * gx + gy * gy) - static_cast<double>(t.radius);
    };
    auto upper = [&](const FastTrunk& t, const Rect& q) {
      const double cx = static_cast<double>(t.cx), cy = static_cast<double>(t.cy);
      const double fx = std::max(std::fabs(cx - q.x0), std::fabs(cx - q.x1));
      const double fy = std::max(std::fabs(cy - q.y0), std::fabs(cy - q.y1));
      return std::sqrt(fx * fx + fy * fy) - static_cast<double>(t.radius);
    };
    auto visit_cell = [&](int i, int j, auto&& visit) {
      const std::size_t c = static_cast<std::size_t>(j) * fast_nx_ + i;
      for (std::uint32_t e = home_start[c]; e < home_start[c + 1]; ++e) visit(home_list[e]);
    };
    auto for_ring = [&](int ci, int cj, int k, auto&& visit) {
      const int i0 = std::max(ci - k, 0), i1 = std::min(ci + k, fast_nx_ - 1);
      for (int j = std::max(cj - k, 0); j <= std::min(cj + k, fast_ny_ - 1); ++j) {
        if (j == cj - k || j == cj + k) {
          for (int i = i0; i <= i1; ++i) visit_cell(i, j, visit);
        } else {
          if (ci - k >= 0) visit_cell(ci - k, j, visit);
          if (k > 0 && ci + k < fast_nx_) visit_cell(ci + k, j, visit);
        }
      }
    };
    auto for_square = [&](int ci, int cj, int k, auto&& visit) {
      for (int j = std::max(cj - k, 0); j <= std::min(cj + k, fast_ny_ - 1); ++j)
        for (int i = std::max(ci - k, 0); i <= std::min(ci + k, fast_nx_ - 1); ++i)
          visit_cell(i, j, visit);
    };

    fast_start_.assign(cells + 1, 0);
    fast_index_.clear();
    fast_index_.reserve(4 * n);
    std::vector<std::uint32_t> gathered, kept;
    std::vector<double> gathered_lower;
    std::vector<char> keep;
    const double sub = h / kFastSubcells;
    for (int cj = 0; cj < fast_ny_; ++cj) {
      for (int ci = 0; ci < fast_nx_; ++ci) {
        const std::size_t c = static_cast<std::size_t>(cj) * fast_nx_ + ci;
        fast_start_[c] = static_cast<std::uint32_t>(fast_index_.size());
        const Rect cell{x0 + h * ci - pad, y0 + h * cj - pad, x0 + h * (ci + 1) + pad,
                        y0 + h * (cj + 1) + pad};
        // An upper bound U0 >= U from the trunks of the first non-empty ring and the next.
        double u0 = std::numeric_limits<double>::infinity();
        int first = -1;
        for (int k = 0; k <= kFastMaxRings && (first < 0 || k <= first + 1); ++k) {
          for_ring(ci, cj, k, [&](std::uint32_t t) {
            u0 = std::min(u0, upper(fast_trunks_[t], cell));
            if (first < 0) first = k;
          });
        }
        if (first < 0) continue;  // empty neighbourhood: general search
        // Every trunk with lower bound <= U0 has its centre within D = U0 + r_max of the
        // cell, so its home cell is at most floor(D / h) + 1 rings away (the + 1 for a centre
        // on a cell boundary; 1e-9 for the rounding of home()).
        const double reach_m = std::max(u0 + r_max + pad, 0.0);
        const int reach = static_cast<int>(std::floor(reach_m / h + 1e-9)) + 1;
        if (reach > kFastMaxRings) continue;
        gathered.clear();
        gathered_lower.clear();
        double u = std::numeric_limits<double>::infinity();
        for_square(ci, cj, reach, [&](std::uint32_t t) {
          const double lo = lower(fast_trunks_[t], cell);
          if (lo > u0) return;
          gathered.push_back(t);
          gathered_lower.push_back(lo);
          u = std::min(u, upper(fast_trunks_[t], cell));
        });
        // Cell filter, then the union of the subcell filters (each subcell's U over the
        // cell's survivors is exact: the trunk attaining it survives the cell filter).
        kept.clear();
        const double tol = 1e-12 * (1.0 + coord + std::fabs(u));
        for (std::size_t g = 0; g < gathered.size(); ++g)
          if (gathered_lower[g] <= u + tol) kept.push_back(gathered[g]);
        if (kept.size() == 1) {
          fast_index_.push_back(kept[0]);
          continue;
        }
        keep.assign(kept.size(), 0);
        for (int sj = 0; sj < kFastSubcells; ++sj)
          for (int si = 0; si < kFastSubcells; ++si) {
            const Rect q{x0 + h * ci + sub * si - pad, y0 + h * cj + sub * sj - pad,
                         x0 + h * ci + sub * (si + 1) + pad, y0 + h * cj + sub * (sj + 1) + pad};
            double us = std::numeric_limits<double>::infinity();
            for (const std::uint32_t t : kept) us = std::min(us, upper(fast_trunks_[t], q));
            const double tol_s = 1e-12 * (1.0 + coord + std::fabs(us));
            for (std::size_t g = 0; g < kept.size(); ++g) {
              // lower <= us + tol_s without the square root: |gap| <= us + tol_s + R.
              if (keep[g]) continue;
              const FastTrunk& t = fast_trunks_[kept[g]];
              const double reach_s = us + tol_s + static_cast<double>(t.radius);
              if (reach_s < 0.0) continue;
              const double cx = static_cast<double>(t.cx), cy = static_cast<double>(t.cy);
              const double gx = std::max({q.x0 - cx, cx - q.x1, 0.0});
              const double gy = std::max({q.y0 - cy, cy - q.y1, 0.0});
              if (gx * gx + gy * gy <= reach_s * reach_s * (1.0 + 1e-12)) keep[g] = 1;
            }
          }
        for (std::size_t g = 0; g < kept.size(); ++g)
          if (keep[g]) fast_index_.push_back(kept[g]);
      }
    }
    fast_start_[cells] = static_cast<std::uint32_t>(fast_index_.size());
    fast_index_.shrink_to_fit();
  }

  static int clamp_index(double f, int n) {
    const double c = std::floor(f);
    if (!(c >= 0.0)) return 0;
    if (c >= static_cast<double>(n - 1)) return n - 1;
    return static_cast<int>(c);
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
  const char* message_ = "";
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
  // Candidate grid (fast_query): same origin (x0_, y0_), its own edge.
  int fast_nx_ = 0, fast_ny_ = 0;
  Scalar fast_cell_ = Scalar(1), fast_inv_cell_ = Scalar(1);      // m, 1/m
  Scalar fast_extent_x_ = Scalar(0), fast_extent_y_ = Scalar(0);  // grid size in cells
  std::vector<std::uint32_t> fast_start_;  // CSR offsets, size fast_nx * fast_ny + 1
  std::vector<std::uint32_t> fast_index_;  // candidate trunks of each cell (index into trunks_)
  std::vector<FastTrunk> fast_trunks_;     // trunks_ in query layout
};

}  // namespace understory
