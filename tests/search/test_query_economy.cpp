// Query economy of the front end (issue 16): the A* and the key waypoints read the field
// less than the plain methods while returning exactly what those return.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstddef>
#include <limits>
#include <random>
#include <utility>
#include <vector>

#include "understory/field/moving_obstacles.hpp"
#include "understory/search/astar.hpp"
#include "understory/search/key_waypoints.hpp"

using understory::AStar;
using understory::DynamicField;
using understory::Status;
using Vec = Eigen::Vector3d;

namespace {

// Vertical trunks over a ground plane at z = -10, counting every call.
struct CountedTrunks {
  std::vector<Eigen::Vector2d> trunks;
  std::size_t* calls;
  double operator()(const Vec& p, Vec* g) const {
    ++*calls;
    double d = p.z() + 10.0;
    if (g) *g = Vec::UnitZ();
    for (const Eigen::Vector2d& c : trunks) {
      const Eigen::Vector2d e = p.head<2>() - c;
      const double dt = e.norm() - 0.2;
      if (dt < d) {
        d = dt;
        if (g) *g << e / std::max(e.norm(), 1e-12), 0.0;
      }
    }
    return d;
  }
};

// The greedy line-of-sight pruning with one independent segment_is_free per test: what
// key_waypoints returned before its tests reused each other's samples.
std::vector<Vec> plain_key_waypoints(const CountedTrunks& f, const std::vector<Vec>& path,
                                     double clearance, double step) {
  std::vector<Vec> kept{path.front()};
  std::size_t anchor = 0;
  for (std::size_t i = 1; i + 1 < path.size(); ++i) {
    Status s = Status::success;
    if (!understory::segment_is_free(f, path[anchor], path[i + 1], clearance, step, s)) {
      kept.push_back(path[i]);
      anchor = i;
    }
  }
  kept.push_back(path.back());
  return kept;
}

}  // namespace

TEST_CASE(
    "A* on a static field tests nodes when popped: the path of testing at touch, fewer "
    "queries",
    "[search][astar]") {
  std::mt19937 rng(1616);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::size_t lazy_calls = 0, eager_calls = 0;
  int compared = 0;
  for (int trial = 0; trial < 30; ++trial) {
    std::size_t calls = 0;
    CountedTrunks world{{}, &calls};
    for (int k = 0; k < 25; ++k) world.trunks.emplace_back(0.5 + 5.5 * u(rng), -2 + 4 * u(rng));
    const Vec start(0, 0, 1), goal(6.5, 0.3, 1.2);
    const Vec box_min(-1, -2.5, 0), box_max(7.5, 2.5, 2);
    AStar<double> lazy, eager;
    calls = 0;
    const auto& rl = lazy.search(world, start, goal, box_min, box_max);
    lazy_calls += calls;
    // Behind DynamicField the search decides freeness at first touch (its windows depend on
    // the path that first reaches a node); with no obstacle the field is the static one.
    const DynamicField<CountedTrunks> dynamic(world, {});
    calls = 0;
    const auto& re = eager.search(dynamic, start, goal, box_min, box_max, 0.0);
    eager_calls += calls;
    REQUIRE(rl.status == re.status);
    if (rl.status != Status::success) continue;
    REQUIRE(rl.path == re.path);
    REQUIRE(rl.expanded_nodes == re.expanded_nodes);
    ++compared;
  }
  CHECK(compared >= 15);
  CHECK(lazy_calls * 2 < eager_calls);
}

TEST_CASE(
    "A* goal selection rules out candidates by the Lipschitz bound: the same moved goal, "
    "fewer queries",
    "[search][astar]") {
  // A goal inside a trunk's clearance: the search scans shells around it for the nearest free
  // node. With lipschitz = 1 a queried distance d < clearance proves every point within
  // clearance - d of it not free, so those candidates need no query; with lipschitz = 0 each
  // is queried. max_nodes = 1 stops the search after one expansion, so its queries are the
  // goal selection's (plus at most two).
  std::mt19937 rng(1617);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::size_t bounded = 0, plain = 0;
  int moved = 0;
  // One searcher of each kind for every world: a new one would allocate its node table again.
  understory::AStarParams<double> stop_early, no_bound, full_bound, full_plain;
  stop_early.max_nodes = 1;
  no_bound = stop_early;
  no_bound.lipschitz = 0.0;
  full_plain.lipschitz = 0.0;
  AStar<double> with_bound(stop_early), without(no_bound), s1(full_bound), s0(full_plain);
  for (int trial = 0; trial < 20; ++trial) {
    std::size_t calls = 0;
    CountedTrunks world{{}, &calls};
    for (int k = 0; k < 6; ++k) world.trunks.emplace_back(2.0 + 4.0 * u(rng), -2 + 4 * u(rng));
    const double angle = 6.283185307179586 * u(rng), r = 0.2 + 0.25 * u(rng);
    const Vec goal(world.trunks[0].x() + r * std::cos(angle),
                   world.trunks[0].y() + r * std::sin(angle), 1.0 + 0.5 * u(rng));
    const Vec start(0, 0, 1), box_min(-1, -3, 0), box_max(7.5, 3, 2);
    if (world(start, nullptr) < 0.5) continue;
    calls = 0;
    const auto& a = with_bound.search(world, start, goal, box_min, box_max);
    bounded += calls;
    calls = 0;
    const auto& b = without.search(world, start, goal, box_min, box_max);
    plain += calls;
    REQUIRE(a.status == b.status);
    REQUIRE(a.goal_moved == b.goal_moved);
    REQUIRE(a.reached_goal == b.reached_goal);
    moved += a.goal_moved ? 1 : 0;
    // The whole search, in every fourth world (the unbounded one queries every node): the same
    // path with and without the bound.
    if (trial % 4 != 0) continue;
    const auto& p1 = s1.search(world, start, goal, box_min, box_max);
    const auto& p0 = s0.search(world, start, goal, box_min, box_max);
    REQUIRE(p1.status == p0.status);
    REQUIRE(p1.path == p0.path);
  }
  CHECK(moved >= 15);
  CHECK(bounded * 3 < plain);
}

TEST_CASE("A* does not query a node that a blocked neighbour's distance already proves blocked",
          "[search][astar]") {
  // A node found blocked with d < clearance bounds each neighbour m: d(m) <= d + L |m - q|.
  // Every query of the search is recorded; none may be of a blocked node that an earlier
  // blocked lattice neighbour's bound had already decided. The path is that of lipschitz = 0.
  struct Recorded {
    std::vector<Eigen::Vector2d> trunks;
    std::vector<std::pair<Vec, double>>* log;
    double operator()(const Vec& p, Vec* g) const {
      std::size_t unused = 0;
      const double d = CountedTrunks{trunks, &unused}(p, g);
      log->emplace_back(p, d);
      return d;
    }
  };
  std::mt19937 rng(1618);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<std::pair<Vec, double>> log;
  int searched = 0, blocked_queries = 0, ruled_out = 0;
  for (int trial = 0; trial < 6; ++trial) {
    Recorded world{{}, &log};
    for (int k = 0; k < 10; ++k) world.trunks.emplace_back(0.8 + 5.0 * u(rng), -2 + 4 * u(rng));
    const Vec start(0, 0, 1), goal(6.5, 0.3, 1.2), box_min(-1, -3, 0), box_max(7.5, 3, 2);
    std::size_t unused = 0;
    const CountedTrunks plain_world{world.trunks, &unused};
    if (plain_world(start, nullptr) < 0.5 || plain_world(goal, nullptr) < 0.5) continue;
    AStar<double> bounded;
    log.clear();
    const auto& r = bounded.search(world, start, goal, box_min, box_max);
    REQUIRE(r.status == Status::success);
    std::vector<std::pair<Vec, double>> blocked;  // the blocked queries so far
    for (const auto& q : log) {
      if (q.second >= 0.5) continue;
      ++blocked_queries;
      for (const auto& earlier : blocked) {
        const double gap = (q.first - earlier.first).norm();
        if (gap < 0.18 && earlier.second + gap < 0.5 - 1e-6) ++ruled_out;
      }
      blocked.push_back(q);
    }
    understory::AStarParams<double> no_bound;
    no_bound.lipschitz = 0.0;
    AStar<double> plain(no_bound);
    const std::vector<Vec> path = r.path;
    REQUIRE(plain.search(plain_world, start, goal, box_min, box_max).path == path);
    ++searched;
  }
  CHECK(searched >= 4);
  CHECK(blocked_queries > 0);
  CHECK(ruled_out == 0);
}

TEST_CASE(
    "A* line of sight: a clear straight segment is the path without a search, else the "
    "search's own path",
    "[search][astar]") {
  std::size_t calls = 0;
  CountedTrunks world{{Eigen::Vector2d(2.0, 1.5), Eigen::Vector2d(4.0, -1.2)}, &calls};
  const Vec start(0, 0, 1), goal(6.0, 0.3, 1.2), box_min(-1, -3, 0), box_max(7, 3, 2);
  understory::AStarParams<double> lattice_only, with_line;
  with_line.line_of_sight_step = 0.05;
  AStar<double> plain(lattice_only), sight(with_line);
  calls = 0;
  const auto& searched = plain.search(world, start, goal, box_min, box_max);
  const std::size_t search_calls = calls;
  REQUIRE(searched.status == Status::success);
  CHECK_FALSE(searched.line_of_sight);
  CHECK(searched.path.size() > 2);
  calls = 0;
  const auto& r = sight.search(world, start, goal, box_min, box_max);
  REQUIRE(r.status == Status::success);
  CHECK(r.line_of_sight);
  CHECK(r.path == std::vector<Vec>{start, goal});
  CHECK(r.expanded_nodes == 0);
  CHECK(r.cost == (goal - start).norm());
  // The work saved is the search's (its expansions; the inference already spares most of its
  // queries in the open) and the pruning of its path, which reads the field again.
  CHECK(calls <= search_calls);
  CHECK(searched.expanded_nodes > 50);
  Status status = Status::success;
  CHECK(understory::segment_is_free(world, start, goal, 0.5, 0.05, status));

  SECTION("a trunk on the line: the lattice search, its path unchanged") {
    world.trunks.emplace_back(3.0, 0.15);
    const auto& expected = plain.search(world, start, goal, box_min, box_max);
    const std::vector<Vec> path = expected.path;
    const std::size_t expanded = expected.expanded_nodes;
    const auto& blocked = sight.search(world, start, goal, box_min, box_max);
    REQUIRE(blocked.status == Status::success);
    CHECK_FALSE(blocked.line_of_sight);
    CHECK(blocked.path == path);
    CHECK(blocked.expanded_nodes == expanded);
  }
  SECTION("a start inside the clearance escapes by the lattice") {
    world.trunks.emplace_back(0.0, 0.55);  // d(start) = 0.35
    const auto& escape = sight.search(world, start, goal, box_min, box_max);
    REQUIRE(escape.status == Status::success);
    CHECK_FALSE(escape.line_of_sight);
  }
  SECTION("a bad step is refused") {
    with_line.line_of_sight_step = -0.05;
    sight.set_params(with_line);
    CHECK(sight.search(world, start, goal, box_min, box_max).status == Status::invalid_parameters);
    with_line.line_of_sight_step = std::numeric_limits<double>::quiet_NaN();
    sight.set_params(with_line);
    CHECK(sight.search(world, start, goal, box_min, box_max).status == Status::non_finite_input);
  }
}

TEST_CASE(
    "key waypoints reuse the previous test's samples: the plain result's guarantee, fewer "
    "queries",
    "[search][key_waypoints]") {
  std::mt19937 rng(2016);
  std::uniform_real_distribution<double> u(0.5, 6.5);
  AStar<double> astar;
  const double clearance = astar.params().clearance, step = astar.params().resolution / 2;
  std::size_t reusing = 0, plain = 0;
  int checked = 0, same = 0;
  for (int world = 0; world < 40; ++world) {
    std::size_t calls = 0;
    CountedTrunks f{{}, &calls};
    for (int i = 0; i < 12; ++i) f.trunks.push_back(Eigen::Vector2d(u(rng), u(rng) - 3.5));
    const Vec start(0, 0, 1), goal(7, 0.2, 1.2);
    if (f(start, nullptr) < clearance || f(goal, nullptr) < clearance) continue;
    const auto& r = astar.search(f, start, goal, Vec(-0.5, -3.5, 0.5), Vec(7.5, 3.5, 2));
    if (r.status != Status::success) continue;
    std::vector<Vec> wps;
    calls = 0;
    REQUIRE(understory::key_waypoints(f, r.path, clearance, step, wps) == Status::success);
    reusing += calls;
    calls = 0;
    const std::vector<Vec> expected = plain_key_waypoints(f, r.path, clearance, step);
    plain += calls;
    // The walks sample different points, so where a segment grazes the clearance between
    // two samples the two can differ (seen: the plain walk passed a segment whose finely
    // sampled minimum is 0.4997 m); both keep the guarantee of a sampled test: every kept
    // segment has d >= clearance - step / 2 between its ends, or is a step of the path.
    same += wps == expected;
    REQUIRE(wps.front() == r.path.front());
    REQUIRE(wps.back() == r.path.back());
    for (std::size_t k = 1; k < wps.size(); ++k) {
      if ((wps[k] - wps[k - 1]).norm() < 0.18) continue;  // a lattice step of the path
      for (int i = 0; i <= 400; ++i)
        CHECK(f(wps[k - 1] + (wps[k] - wps[k - 1]) * (i / 400.0), nullptr) >= clearance - step / 2);
    }
    ++checked;
  }
  CHECK(checked >= 20);
  CHECK(same >= 0.8 * checked);
  CHECK(reusing * 2 < plain);
}
