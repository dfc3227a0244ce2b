// Issue 15: a size taken from the input never reaches an allocation that could throw
// std::bad_alloc. Each class is refused, before anything is allocated, by a byte estimate
// against a documented limit, with invalid_parameters and a message that says what to change.
// The failed-allocation paths below those limits are tested by fault injection in
// tests/robustness/faults/test_alloc_faults.cpp. Table: docs/robustness.md.
#include <catch2/catch.hpp>

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "understory/bspline/fitting.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/map/esdf_map.hpp"
#include "understory/map/occupancy_map.hpp"
#include "understory/search/astar.hpp"

using namespace understory;

namespace {

Trunk<double> trunk_at(double x, double y, double radius) {
  Trunk<double> t;
  t.center = Eigen::Vector2d(x, y);
  t.radius = radius;
  return t;
}

bool mentions(const char* message, const char* word) {
  return std::string(message).find(word) != std::string::npos;
}

// A line of points 0.3 m apart along x, one per knot at dt = 0.3 s (1 m/s).
std::vector<Eigen::Vector3d> line_points(int m) {
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < m; ++k) points.emplace_back(0.3 * k, 0.0, 1.0);
  return points;
}

}  // namespace

TEST_CASE("robust alloc: a CylinderForest grid beyond max_bytes is refused before allocating",
          "[robustness][alloc]") {
  // 6000 trunks of radius 1e4 m (in range) 1 m apart: every trunk's disk covers every cell of
  // the grid, ~3.6e7 entries of 52 bytes (1.9 GB) before this check.
  std::vector<Trunk<double>> huge;
  for (int k = 0; k < 6000; ++k) huge.push_back(trunk_at(k % 100, k / 100, 1e4));
  const CylinderForest<double> refused(huge);
  CHECK(refused.status() == Status::invalid_parameters);
  CHECK(mentions(refused.message(), "max_bytes"));
  CHECK(refused.trunks().empty());
  CHECK(refused.memory_bytes() == 0);
  CHECK(refused(Eigen::Vector3d(0, 0, 1), nullptr) == 100.0);  // empty forest: the cap

  // The same limit, lowered, refuses an ordinary forest; the default builds it.
  const std::vector<Trunk<double>> small = {trunk_at(1, 0, 0.2), trunk_at(3, 1, 0.3)};
  CylinderForest<double>::Params tight;
  tight.max_bytes = 1000.0;
  const CylinderForest<double> tight_forest(small, tight);
  CHECK(tight_forest.status() == Status::invalid_parameters);
  CHECK(mentions(tight_forest.message(), "max_bytes"));
  const CylinderForest<double> built(small);
  REQUIRE(built.status() == Status::success);
  CHECK(built(Eigen::Vector3d(1, 0, 1), nullptr) == Approx(-0.2));
  tight.max_bytes = 0.0;
  CHECK(CylinderForest<double>(small, tight).status() == Status::invalid_parameters);
  // validate_forest reports an unusable limit itself (it used to pass it to the constructor).
  CHECK(understory::validate_forest(small, tight) == Status::invalid_parameters);
  tight.max_bytes = std::numeric_limits<double>::quiet_NaN();
  CHECK(understory::validate_forest(small, tight) == Status::invalid_parameters);
  CHECK(understory::validate_forest(small, CylinderForest<double>::Params{}) == Status::success);
}

TEST_CASE("robust alloc: an A* box whose buffers exceed max_bytes is refused with a message",
          "[robustness][alloc]") {
  const CylinderForest<double> open_space(std::vector<Trunk<double>>{});
  const Eigen::Vector3d start(0, 0, 0);
  // max_box_nodes at its largest accepted value and a 100 m box at 0.1 m: 1e9 nodes, which
  // sized a 24 GB node table before the byte check.
  AStarParams<double> p;
  p.max_box_nodes = std::size_t(std::numeric_limits<std::int32_t>::max());
  AStar<double> astar(p);
  const AStarResult<double>& r =
      astar.search(open_space, start, Eigen::Vector3d(50, 0, 0), Eigen::Vector3d(-50, -50, -50),
                   Eigen::Vector3d(50, 50, 50));
  CHECK(r.status == Status::invalid_parameters);
  CHECK(mentions(r.message, "max_bytes"));
  CHECK(r.path.empty());

  // A 2 m cube at 0.1 m is 9261 nodes: within 1 MB, not within 100 kB.
  const Eigen::Vector3d lo(-1, -1, -1), hi(1, 1, 1), goal(0.8, 0.5, 0.2);
  p = AStarParams<double>{};
  p.clearance = 0.3;
  p.min_clearance = 0.2;
  p.max_bytes = 1e5;
  astar.set_params(p);
  CHECK(astar.search(open_space, start, goal, lo, hi).status == Status::invalid_parameters);
  CHECK(mentions(astar.result().message, "max_bytes"));
  CHECK_FALSE(astar.reserve(9261));
  p.max_bytes = 1e6;
  astar.set_params(p);
  CHECK(astar.reserve(9261));
  CHECK(astar.search(open_space, start, goal, lo, hi).status == Status::success);
  CHECK(std::string(astar.result().message).empty());
  p.max_bytes = -1.0;
  astar.set_params(p);
  CHECK(astar.search(open_space, start, goal, lo, hi).status == Status::invalid_parameters);
}

TEST_CASE("robust alloc: a fit_bspline call beyond FitOptions::max_bytes is refused",
          "[robustness][alloc]") {
  State<double> start;
  start.position = Eigen::Vector3d(0, 0, 1);
  start.velocity = Eigen::Vector3d(1, 0, 0);
  // 20,000 points: the sparse QR's fill-in (20 m^2 bytes) was 8 GB, beyond the 1 GiB
  // default; the banded QR needs fit_bytes = 96 m + 1024 bytes (1.9 MB), so the default fits
  // them, and a limit below that refuses them before allocating.
  const std::vector<Eigen::Vector3d> many = line_points(20000);
  CHECK(fit_bytes(many.size()) < 2e6);
  FitOptions<double> below;
  below.max_bytes = fit_bytes(many.size()) - 1.0;
  for (EndCondition end : {EndCondition::free, EndCondition::stop}) {
    const FitResult<double> r = fit_bspline(many, start, 0.3, end, below);
    CHECK(r.status == Status::invalid_parameters);
    CHECK(mentions(r.message, "max_bytes"));
    CHECK_FALSE(r.spline.valid());
    CHECK(fit_bspline(many, start, 0.3, end).status == Status::success);
  }
  // The limit, lowered below what 100 points need, refuses them; the default fits them.
  const std::vector<Eigen::Vector3d> few = line_points(100);
  FitOptions<double> tight;
  tight.max_bytes = fit_bytes(100) - 1.0;
  CHECK(fit_bspline(few, start, 0.3, EndCondition::stop, tight).status ==
        Status::invalid_parameters);
  const FitResult<double> fitted = fit_bspline(few, start, 0.3, EndCondition::stop);
  REQUIRE(fitted.status == Status::success);
  CHECK(std::string(fitted.message).empty());
  CHECK(fitted.spline.num_control_points() == 102);
}

TEST_CASE("robust alloc: an EsdfMap max_distance beyond its distance table is refused",
          "[robustness][alloc]") {
  OccupancyMap::Params mp;
  mp.size = Eigen::Vector3i(20, 20, 10);
  OccupancyMap map(mp);
  REQUIRE(map.status() == Status::success);
  // 1e6 m at 0.1 m is 1e7 voxels: its square overflowed the int32 cap and the root table
  // asked for 4e14 bytes.
  EsdfMap::Params ep;
  ep.max_distance = 1e6;
  const EsdfMap refused(map, ep);
  CHECK(refused.status() == Status::invalid_parameters);
  CHECK(refused.message().find("max_distance") != std::string::npos);
  ep.max_distance = 410.0;  // 4100 voxels, above the 4096 accepted
  CHECK(EsdfMap(map, ep).status() == Status::invalid_parameters);
  ep.max_distance = 100.0;
  CHECK(EsdfMap(map, ep).status() == Status::success);
}
