#pragma once
// Seeded forest worlds for the simulation: vertical trunks placed by Poisson-disk dart throwing.
//
// World frame (docs/simulation.md): x forward along the mission, y left, z up, metres. The
// paper's Table 1 start (0,0,0) and goal (36,1,3) are flight positions, so the ground plane sits
// below both at z = -1.5 m and every trunk spans [ground, 10 m], i.e. the whole 0..3 m band the
// mission flies in. A seed gives the same forest with any standard library: std::mt19937_64's
// output sequence is fixed by the standard, and the mapping to reals below is our own.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <new>
#include <optional>
#include <random>
#include <utility>
#include <vector>

#include "understory/core/status.hpp"
#include "understory/core/types.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/field/trunk.hpp"

namespace understory {

/// Parameters of a generated forest. Defaults are the dense preset.
struct ForestParams {
  double density_per_ha = 1000.0;  ///< trunks per hectare of placement area (1 ha = 10^4 m^2)
  double radius_min = 0.10;        ///< trunk radius range (m), drawn uniformly
  double radius_max = 0.20;        ///< m
  /// Minimum centre-to-centre spacing (m) of the Poisson-disk process. Must exceed
  /// 2 radius_max; 1.5 m leaves a gap of at least 1.1 m between any two trunk surfaces, wide
  /// enough for a 0.2 m drone radius plus the planner's 0.5 m clearance on both sides.
  double min_spacing = 1.5;
  Eigen::Vector2d region_min{-5.0, -10.0};  ///< placement rectangle, lower corner (x, y) (m)
  Eigen::Vector2d region_max{41.0, 11.0};   ///< upper corner (x, y) (m)
  /// No trunk surface comes closer than this (m, horizontal) to the start or the goal.
  double clear_radius = 2.0;
  std::optional<double> ground_height = -1.5;  ///< z of the ground plane (m); nullopt: no ground
  double trunk_base = -1.5;                    ///< z of every trunk's bottom (m)
  double trunk_top = 10.0;                     ///< z of every trunk's top (m)
  std::uint64_t seed = 1;                      ///< seed of std::mt19937_64
  /// Dart-throwing budget: give up after max_attempts_per_trunk * target count rejections.
  /// The product is bounded by kMaxDartAttempts (validate).
  int max_attempts_per_trunk = 1000;
  /// Largest memory (bytes) generate_forest may allocate (forest_bytes: the trunks of the
  /// target count and the dart grid), 1 GiB. A larger forest is invalid_parameters with a
  /// message (forest_params_problem), not a std::bad_alloc: a density of 1e12 per ha, or a
  /// region 1e6 m wide (a 1e12-cell dart grid), would ask for terabytes.
  double max_bytes = 1073741824.0;

  /// About 400 trunks/ha: the open end of boreal plot densities (docs/simulation.md).
  static ForestParams sparse() {
    ForestParams p;
    p.density_per_ha = 400.0;
    p.min_spacing = 2.5;
    return p;
  }
  /// About 1000 trunks/ha: a dense managed stand (docs/simulation.md).
  static ForestParams dense() { return ForestParams{}; }
};

/// Uniform real in [0, 1) from the top 53 bits of one 64-bit draw: (x >> 11) * 2^-53. Exact in
/// double and independent of the standard library, unlike std::uniform_real_distribution.
inline double uniform_unit(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

/// Uniform real lo + (hi - lo) u. Written as one explicit fused multiply-add, correctly rounded
/// everywhere, so that no compiler's floating-point contraction (GCC contracts a*b+c by
/// default where the target has FMA, e.g. AArch64) can change the bits between platforms.
/// The result lies in [lo, hi] (hi itself only through rounding, with probability ~2^-53).
inline double uniform_real(std::mt19937_64& rng, double lo, double hi) {
  return std::fma(hi - lo, uniform_unit(rng), lo);
}

/// Cells of placement_area_m2's 0.05 m midpoint grid over the region (its running time).
inline double placement_cells(const ForestParams& p) {
  const Eigen::Vector2d extent = p.region_max - p.region_min;
  return std::ceil(extent.x() / 0.05) * std::ceil(extent.y() / 0.05);
}

/// Most placement cells validate() accepts: 4e8 (a 1 km x 1 km region; about a second of
/// placement_area_m2). Beyond it the area's loop runs for minutes and its cell counts
/// overflow int.
constexpr double kMaxPlacementCells = 4e8;

/// Most darts generate_forest may throw (max_attempts_per_trunk x the largest target count,
/// dart_attempts_bound): 2e8, seconds at tens of ns a dart. A jammed forest (more trunks asked
/// for than fit at min_spacing) rejects darts until this budget runs out, so it bounds the
/// running time whatever the parameters.
constexpr double kMaxDartAttempts = 2e8;

/// Upper bound of the darts generate_forest throws for p: max_attempts_per_trunk times the
/// largest target count (density times the whole region). Counted in double: no overflow.
inline double dart_attempts_bound(const ForestParams& p) {
  const Eigen::Vector2d extent = p.region_max - p.region_min;
  const double target = std::ceil(std::max(p.density_per_ha, 0.0) * extent.x() * extent.y() / 1e4);
  return double(p.max_attempts_per_trunk) * target;
}

/// Upper bound (bytes) of what generate_forest allocates for p: the trunks of the largest
/// target count, density times the whole region (the clear discs only lower it), and the dart
/// grid, one int per cell of edge min_spacing / sqrt(2). Counted in double: no overflow.
/// Meaningful for parameters whose ranges validate() accepts apart from the byte limit.
inline double forest_bytes(const ForestParams& p) {
  const Eigen::Vector2d extent = p.region_max - p.region_min;
  const double trunks = std::ceil(std::max(p.density_per_ha, 0.0) * extent.x() * extent.y() / 1e4);
  const double cell = p.min_spacing / std::sqrt(2.0);
  const double cells = std::ceil(extent.x() / cell) * std::ceil(extent.y() / cell);
  return trunks * double(sizeof(Trunk<double>)) + cells * double(sizeof(int)) + 1024.0;
}

/// Null when the forest can be generated as asked, else what is wrong: the parameter and its
/// valid range, with *status (when given) non_finite_input or invalid_parameters.
inline const char* forest_params_problem(const ForestParams& p, Status* status = nullptr) {
  auto fail = [&](Status s, const char* why) {
    if (status) *status = s;
    return why;
  };
  const bool finite =
      std::isfinite(p.density_per_ha) && std::isfinite(p.radius_min) &&
      std::isfinite(p.radius_max) && std::isfinite(p.min_spacing) && p.region_min.allFinite() &&
      p.region_max.allFinite() && std::isfinite(p.clear_radius) && std::isfinite(p.trunk_base) &&
      std::isfinite(p.trunk_top) && (!p.ground_height || std::isfinite(*p.ground_height)) &&
      std::isfinite(p.max_bytes);
  if (!finite) return fail(Status::non_finite_input, "a forest parameter is NaN or inf");
  const Status bad = Status::invalid_parameters;
  if (p.density_per_ha < 0.0) return fail(bad, "density_per_ha must be >= 0");
  if (p.radius_min <= 0.0 || p.radius_max < p.radius_min)
    return fail(bad, "need 0 < radius_min <= radius_max");
  if (p.min_spacing < 2.0 * p.radius_max)
    return fail(bad, "min_spacing must be >= 2 radius_max (trunks would overlap)");
  if (p.clear_radius < 0.0) return fail(bad, "clear_radius must be >= 0");
  if (p.trunk_top <= p.trunk_base) return fail(bad, "need trunk_base < trunk_top");
  if (p.max_attempts_per_trunk < 1) return fail(bad, "max_attempts_per_trunk must be >= 1");
  if ((p.region_max.array() <= p.region_min.array()).any())
    return fail(bad, "need region_min < region_max on both axes");
  if (!(placement_cells(p) <= kMaxPlacementCells))
    return fail(bad,
                "the region has more than 4e8 cells of 0.05 m (about 1 km x 1 km): generate "
                "smaller regions");
  if (!(p.max_bytes > 0.0)) return fail(bad, "max_bytes must be > 0");
  if (!(forest_bytes(p) <= p.max_bytes))
    return fail(bad,
                "the forest needs more than ForestParams::max_bytes (forest_bytes: its trunks and "
                "dart grid): lower density_per_ha or the region, raise min_spacing or max_bytes");
  if (!(dart_attempts_bound(p) <= kMaxDartAttempts))
    return fail(bad,
                "max_attempts_per_trunk x the target trunk count exceeds 2e8 darts "
                "(kMaxDartAttempts, seconds of dart throwing): lower max_attempts_per_trunk, "
                "density_per_ha or the region");
  if (status) *status = Status::success;
  return nullptr;
}

/// invalid_parameters or non_finite_input when the forest cannot be generated as asked
/// (forest_params_problem says why).
inline Status validate(const ForestParams& p) {
  Status s = Status::success;
  forest_params_problem(p, &s);
  return s;
}

namespace detail {
/// True iff a trunk of radius r at c keeps its surface clear_radius from start and goal.
inline bool outside_clear_discs(const Eigen::Vector2d& c, double r, double clear_radius,
                                const Eigen::Vector2d& start, const Eigen::Vector2d& goal) {
  const double need = clear_radius + r;
  return (c - start).squaredNorm() >= need * need && (c - goal).squaredNorm() >= need * need;
}
}  // namespace detail

/// Area (m^2) of the placement rectangle outside both clear discs, by the midpoint rule on a
/// 0.05 m grid (error well under 1% for discs of radius >= 1 m). The target trunk count is
/// density * this area; a disc is cleared of trunk *centres* within clear_radius + radius_max.
/// NaN, at once, for a region that is not finite and ordered or has more than
/// kMaxPlacementCells cells, or a non-finite start or goal (its running time is the cell
/// count).
inline double placement_area_m2(const ForestParams& p, const Eigen::Vector3d& start,
                                const Eigen::Vector3d& goal) {
  const double h = 0.05;
  const Eigen::Vector2d extent = p.region_max - p.region_min;
  if (!p.region_min.allFinite() || !p.region_max.allFinite() || !(extent.array() > 0.0).all() ||
      !(placement_cells(p) <= kMaxPlacementCells) || !start.head<2>().allFinite() ||
      !goal.head<2>().allFinite() || !std::isfinite(p.radius_max) || !std::isfinite(p.clear_radius))
    return std::numeric_limits<double>::quiet_NaN();
  const int nx = static_cast<int>(std::ceil(extent.x() / h));
  const int ny = static_cast<int>(std::ceil(extent.y() / h));
  const double hx = extent.x() / nx, hy = extent.y() / ny;
  const Eigen::Vector2d s = start.head<2>(), g = goal.head<2>();
  long inside = 0;
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      const Eigen::Vector2d c = p.region_min + Eigen::Vector2d((i + 0.5) * hx, (j + 0.5) * hy);
      if (detail::outside_clear_discs(c, p.radius_max, p.clear_radius, s, g)) ++inside;
    }
  }
  return static_cast<double>(inside) * hx * hy;
}

/// Trunks of a seeded Poisson-disk forest: dart throwing with a target count
/// round(density * placement area), a background grid of cell min_spacing/sqrt(2) (at most one
/// centre per cell) making each rejection test O(1). Each dart draws x, y, radius in that order.
/// Returns an empty vector when validate(p) fails or a start/goal is non-finite; fewer trunks
/// than the target only if the attempt budget runs out (far from the case for the presets,
/// whose disc coverage is ~0.2 against the ~0.55 jamming limit of random sequential adsorption).
/// A failed allocation below max_bytes also gives an empty vector (std::bad_alloc is caught,
/// never thrown).
inline std::vector<Trunk<double>> generate_forest(const ForestParams& p,
                                                  const Eigen::Vector3d& start,
                                                  const Eigen::Vector3d& goal);

namespace detail {
inline std::vector<Trunk<double>> generate_forest_unguarded(const ForestParams& p,
                                                            const Eigen::Vector3d& start,
                                                            const Eigen::Vector3d& goal) {
  std::vector<Trunk<double>> trunks;

  const double area = placement_area_m2(p, start, goal);
  const long target = std::lround(p.density_per_ha * area / 1.0e4);
  if (target <= 0) return trunks;
  trunks.reserve(static_cast<std::size_t>(target));

  const double cell = p.min_spacing / std::sqrt(2.0);
  const Eigen::Vector2d extent = p.region_max - p.region_min;
  const int gx = static_cast<int>(std::ceil(extent.x() / cell));
  const int gy = static_cast<int>(std::ceil(extent.y() / cell));
  std::vector<int> grid(static_cast<std::size_t>(gx) * static_cast<std::size_t>(gy), -1);
  auto cell_of = [&](const Eigen::Vector2d& c, int& ix, int& iy) {
    ix = std::min(gx - 1, static_cast<int>((c.x() - p.region_min.x()) / cell));
    iy = std::min(gy - 1, static_cast<int>((c.y() - p.region_min.y()) / cell));
  };

  std::mt19937_64 rng(p.seed);
  const Eigen::Vector2d s = start.head<2>(), g = goal.head<2>();
  const double spacing2 = p.min_spacing * p.min_spacing;
  const long budget = static_cast<long>(p.max_attempts_per_trunk) * target;
  for (long attempt = 0; attempt < budget && static_cast<long>(trunks.size()) < target; ++attempt) {
    // One statement per draw: the order of evaluation of function arguments is unspecified,
    // and compilers differ (GCC right to left, Clang left to right).
    const double x = uniform_real(rng, p.region_min.x(), p.region_max.x());
    const double y = uniform_real(rng, p.region_min.y(), p.region_max.y());
    const double r = uniform_real(rng, p.radius_min, p.radius_max);
    const Eigen::Vector2d c(x, y);
    // The disc test uses radius_max so that the cleared area is exactly placement_area_m2.
    if (!detail::outside_clear_discs(c, p.radius_max, p.clear_radius, s, g)) continue;
    int ix = 0, iy = 0;
    cell_of(c, ix, iy);
    // Cells are min_spacing/sqrt(2) wide, so a conflicting centre lies within two cells.
    bool free = true;
    for (int jx = std::max(0, ix - 2); free && jx <= std::min(gx - 1, ix + 2); ++jx) {
      for (int jy = std::max(0, iy - 2); jy <= std::min(gy - 1, iy + 2); ++jy) {
        const int k = grid[static_cast<std::size_t>(jx) * gy + jy];
        if (k >= 0 && (trunks[static_cast<std::size_t>(k)].center - c).squaredNorm() < spacing2) {
          free = false;
          break;
        }
      }
    }
    if (!free) continue;
    grid[static_cast<std::size_t>(ix) * gy + iy] = static_cast<int>(trunks.size());
    Trunk<double> t;
    t.center = c;
    t.radius = r;
    t.base = p.trunk_base;
    t.top = p.trunk_top;
    trunks.push_back(t);
  }
  return trunks;
}
}  // namespace detail

inline std::vector<Trunk<double>> generate_forest(const ForestParams& p,
                                                  const Eigen::Vector3d& start,
                                                  const Eigen::Vector3d& goal) {
  if (validate(p) != Status::success || !start.allFinite() || !goal.allFinite()) return {};
  try {
    return detail::generate_forest_unguarded(p, start, goal);
  } catch (const std::bad_alloc&) {
    return {};
  }
}

/// The true world of a generated forest as an analytic distance field: the trunks plus the
/// preset's ground plane. Used for checks and tests; the planner sees only sensed maps.
inline CylinderForest<double> make_true_forest(std::vector<Trunk<double>> trunks,
                                               const ForestParams& p) {
  CylinderForest<double>::Params params;
  params.ground_height = p.ground_height;
  return CylinderForest<double>(std::move(trunks), params);
}

}  // namespace understory
