// The expensive-field problems of issue 16 (bench_planner's BM_PlanBruteForce), shared with
// bench_search's front-half benchmark: 200 seeded local problems per density in a Poisson-disk
// stand (100 m x 60 m, seed 16), start 0-2 m/s within +-23 deg of the goal direction, goals
// 6-9 m away (even problems: the plan stops there) or 36 m away (odd: a local plan to the
// horizon); the field scans the 100 trunks nearest to the start plus the ground.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include <understory/sim/forest.hpp>
#include <understory/understory.hpp>

namespace bench {

// The signed distance to the nearest of `trunks` (capped vertical cylinders) and to the
// ground, by scanning every trunk (~0.3-0.4 us a query for 100 trunks).
struct BruteForceTrunks {
  std::vector<understory::Trunk<double>> trunks;
  double ground_z = -1.5;  // m

  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient) const {
    return (*this)(p, gradient, nullptr);
  }
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* gradient,
                    Eigen::Matrix3d* hessian) const {
    double best = p.z() - ground_z;
    std::size_t nearest = trunks.size();
    for (std::size_t k = 0; k < trunks.size(); ++k) {
      const double d = understory::cylinder_signed_distance(trunks[k], p);
      if (d < best) {
        best = d;
        nearest = k;
      }
    }
    if (nearest < trunks.size())
      return understory::cylinder_signed_distance(trunks[nearest], p, gradient, hessian);
    if (gradient) *gradient = Eigen::Vector3d::UnitZ();
    if (hessian) hessian->setZero();
    return best;
  }
};

struct BruteForceProblem {
  understory::State<double> start;
  Eigen::Vector3d goal;
  BruteForceTrunks field;  // the 100 trunks nearest to the start
};

inline std::vector<BruteForceProblem> make_brute_force_problems(double density_per_ha) {
  understory::ForestParams forest_params;
  forest_params.density_per_ha = density_per_ha;
  forest_params.region_min = Eigen::Vector2d(-30.0, -30.0);
  forest_params.region_max = Eigen::Vector2d(70.0, 30.0);
  forest_params.seed = 16;
  // The clear discs of generate_forest are put outside the stand: every start is drawn below.
  const auto trunks = understory::generate_forest(forest_params, Eigen::Vector3d(-100, -100, 0),
                                                  Eigen::Vector3d(-100, 100, 0));
  const understory::CylinderForest<double> forest(trunks);
  std::mt19937_64 rng(1600 + static_cast<std::uint64_t>(density_per_ha));
  auto unit = [&] { return understory::uniform_unit(rng); };
  std::vector<BruteForceProblem> problems;
  while (problems.size() < 200) {
    BruteForceProblem p;
    p.start.position = Eigen::Vector3d(40.0 * unit(), 10.0 * (unit() - 0.5), 0.5 + 2.5 * unit());
    const double heading = 2.0 * 3.14159265358979 * unit();
    const bool near_goal = problems.size() % 2 == 0;
    const double distance = near_goal ? 6.0 + 3.0 * unit() : 36.0;
    const Eigen::Vector3d direction(std::cos(heading), std::sin(heading), 0.0);
    p.goal = p.start.position + distance * direction;
    p.goal.z() = 0.5 + 2.5 * unit();
    const double speed = 2.0 * unit(), turn = 0.8 * (unit() - 0.5);
    p.start.velocity =
        speed * Eigen::Vector3d(std::cos(heading + turn), std::sin(heading + turn), 0.0);
    if (forest(p.start.position, nullptr) < 0.6) continue;
    if (near_goal && forest(p.goal, nullptr) < 0.6) continue;
    std::vector<std::pair<double, std::size_t>> by_distance;
    for (std::size_t k = 0; k < trunks.size(); ++k)
      by_distance.emplace_back((trunks[k].center - p.start.position.head<2>()).norm(), k);
    std::partial_sort(by_distance.begin(), by_distance.begin() + 100, by_distance.end());
    for (std::size_t k = 0; k < 100; ++k) p.field.trunks.push_back(trunks[by_distance[k].second]);
    problems.push_back(std::move(p));
  }
  return problems;
}

}  // namespace bench
