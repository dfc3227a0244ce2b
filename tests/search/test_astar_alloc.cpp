// After warm-up, A* search and key-waypoint pruning do not allocate: the global operator new of
// this test executable counts allocations while `counting` is set.

#include <catch2/catch.hpp>

#include <cstdlib>
#include <new>
#include <vector>

#include "understory/search/astar.hpp"
#include "understory/search/key_waypoints.hpp"

namespace {
bool counting = false;
std::size_t allocations = 0;

void* counted_alloc(std::size_t size) {
  if (counting) ++allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
}  // namespace

// Every replaceable form, so that no pairing mixes ours with the runtime's (ASan checks it).
void* operator new(std::size_t size) {
  return counted_alloc(size);
}
void* operator new[](std::size_t size) {
  return counted_alloc(size);
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  if (counting) ++allocations;
  return std::malloc(size ? size : 1);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  if (counting) ++allocations;
  return std::malloc(size ? size : 1);
}
void* operator new(std::size_t size, std::align_val_t align) {
  if (counting) ++allocations;
  const std::size_t a = static_cast<std::size_t>(align);
  if (void* p = std::aligned_alloc(a, (size + a - 1) / a * a)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size, std::align_val_t align) {
  return operator new(size, align);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}

using understory::AStar;
using understory::Status;
using Vec = understory::Vector3<double>;

namespace {
struct Trunks {
  std::vector<Eigen::Vector2d> xy;
  double operator()(const Vec& p, Vec* grad) const {
    double best = 100.0;
    if (grad) grad->setZero();
    for (const auto& c : xy) best = std::min(best, (p.head<2>() - c).norm() - 0.15);
    return best;
  }
};
}  // namespace

TEST_CASE("A* and key waypoints do not allocate after warm-up", "[search][astar][alloc]") {
  Trunks f;
  f.xy = {Eigen::Vector2d(1.5, 0.1), Eigen::Vector2d(3, -0.4), Eigen::Vector2d(4.2, 0.5),
          Eigen::Vector2d(5.5, -0.1)};
  AStar<double> astar;
  std::vector<Vec> wps;
  const Vec bmin(-0.5, -3, 0), bmax(7, 3, 2);
  const Vec start(0, 0, 1), goal(6.8, 0.3, 1.2), other_goal(6.0, -1.5, 0.8);
  // Warm-up: the largest problem of the sequence first.
  REQUIRE(astar.search(f, start, goal, bmin, bmax).status == Status::success);
  REQUIRE(understory::key_waypoints(f, astar.result().path, 0.5, 0.05, wps) == Status::success);
  REQUIRE(astar.search(f, start, other_goal, bmin, bmax).status == Status::success);
  REQUIRE(understory::key_waypoints(f, astar.result().path, 0.5, 0.05, wps) == Status::success);

  allocations = 0;
  counting = true;
  Status s1 = astar.search(f, start, goal, bmin, bmax).status;
  Status s2 = understory::key_waypoints(f, astar.result().path, 0.5, 0.05, wps);
  Status s3 = astar.search(f, start, other_goal, bmin, bmax).status;
  Status s4 = astar.search(f, start, goal, bmin, Vec(6.9, 2.5, 2)).status;  // smaller box
  counting = false;
  CHECK(s1 == Status::success);
  CHECK(s2 == Status::success);
  CHECK(s3 == Status::success);
  CHECK(s4 == Status::success);
  CHECK(allocations == 0);

  // The counter works: a fresh searcher does allocate.
  allocations = 0;
  counting = true;
  AStar<double> fresh;
  const Status s5 = fresh.search(f, start, goal, bmin, bmax).status;
  counting = false;
  CHECK(s5 == Status::success);
  CHECK(allocations > 0);
}

TEST_CASE("A* reserve: a larger box within the reservation does not allocate",
          "[search][astar][alloc]") {
  Trunks f;
  f.xy = {Eigen::Vector2d(1.5, 0.1), Eigen::Vector2d(3, -0.4), Eigen::Vector2d(4.2, 0.5)};
  const Vec start(0, 0, 1), goal(5.5, 0.3, 1.2);
  const Vec small_min(-0.5, -1.5, 0.5), small_max(6, 1.5, 1.5);
  const Vec big_min(-1.5, -3, 0), big_max(7, 3, 2.5);  // ~3.3x the nodes of the small box
  const std::size_t big_nodes = 86 * 61 * 26;          // its lattice at 0.1 m, rounded up

  AStar<double> reserved, plain;
  reserved.reserve(big_nodes);
  for (AStar<double>* a : {&reserved, &plain})  // warm-up: node table, heap and path
    REQUIRE(a->search(f, start, goal, small_min, small_max).status == Status::success);

  allocations = 0;
  counting = true;
  const Status s = reserved.search(f, start, goal, big_min, big_max).status;
  counting = false;
  CHECK(s == Status::success);
  CHECK(allocations == 0);

  // Without the reservation the same search grows the node table (the test can fail).
  allocations = 0;
  counting = true;
  const Status t = plain.search(f, start, goal, big_min, big_max).status;
  counting = false;
  CHECK(t == Status::success);
  CHECK(allocations > 0);
}
