#pragma once
// Seeded random stands of vertical trunks for the planner tests.
#include <random>
#include <vector>

#include <Eigen/Core>

#include "understory/field/trunk.hpp"

namespace understory_test {

/// Non-overlapping trunks (radius 0.1-0.2 m, centres >= 1.2 m apart, z from -2 to 10 m) at
/// `density_per_ha` over x in [x_min, x_max] m, |y| <= 6 m, none within 1.5 m (horizontally)
/// of any point of `keep_clear`. Draws x, y, r per candidate from `rng`, up to 100,000 tries.
inline std::vector<understory::Trunk<double>> random_trunks(
    std::mt19937_64& rng, double density_per_ha, double x_min, double x_max,
    const std::vector<Eigen::Vector3d>& keep_clear) {
  std::uniform_real_distribution<double> ux(x_min, x_max), uy(-6.0, 6.0), ur(0.1, 0.2);
  const int count = static_cast<int>(density_per_ha * (x_max - x_min) * 12.0 / 10000.0);
  std::vector<understory::Trunk<double>> trunks;
  int tries = 0;
  while (static_cast<int>(trunks.size()) < count && tries++ < 100000) {
    understory::Trunk<double> t;
    t.center = Eigen::Vector2d(ux(rng), uy(rng));
    t.radius = ur(rng);
    t.base = -2.0;
    t.top = 10.0;
    bool clear = true;
    for (const auto& p : keep_clear) clear = clear && (t.center - p.head<2>()).norm() >= 1.5;
    if (!clear) continue;
    bool overlaps = false;
    for (const auto& o : trunks) overlaps |= (o.center - t.center).norm() < 1.2;
    if (!overlaps) trunks.push_back(t);
  }
  return trunks;
}

}  // namespace understory_test
