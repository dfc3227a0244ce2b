// A* and key waypoints with a time-aware field (docs/moving_obstacles.md): nodes are judged on
// the lower bound over their arrival windows, static fields (and boxes elsewhere in time) give
// exactly the static result, and the Lipschitz inference stays valid.

#include <catch2/catch.hpp>

#include <cmath>
#include <random>
#include <vector>

#include "understory/field/moving_obstacles.hpp"
#include "understory/search/astar.hpp"
#include "understory/search/key_waypoints.hpp"

using understory::ArrivalWindowParams;
using understory::AStar;
using understory::AStarParams;
using understory::DynamicField;
using understory::MovingObstacle;
using understory::Status;
using Vec = Eigen::Vector3d;

namespace {

// Open space over a ground plane at z = -10 (d = z + 10), with optional vertical trunks.
struct World {
  std::vector<Eigen::Vector2d> trunks;
  double radius = 0.2;
  double operator()(const Vec& p, Vec* g) const {
    double d = p.z() + 10.0;
    if (g) *g = Vec::UnitZ();
    for (const Eigen::Vector2d& c : trunks) {
      const Eigen::Vector2d e = p.head<2>() - c;
      const double dt = e.norm() - radius;
      if (dt < d) {
        d = dt;
        if (g) *g << e / std::max(e.norm(), 1e-12), 0.0;
      }
    }
    return d;
  }
};

// A 0.5 m cube moving along +y through (x_cross, 0, 1) at time t_cross, speed (m/s).
MovingObstacle<double> crossing_cube(double x_cross, double t_cross, double speed) {
  MovingObstacle<double> o;
  o.position = Vec(x_cross, 0.0, 1.0);
  o.velocity = Vec(0.0, speed, 0.0);
  o.half_extents = Vec::Constant(0.25);
  o.time = t_cross;
  return o;
}

// Lattice path length up to each path point (the first and last points are the exact start
// and goal, the rest lattice nodes).
std::vector<double> prefix_lengths(const std::vector<Vec>& path) {
  std::vector<double> g(path.size(), 0.0);
  for (std::size_t k = 1; k < path.size(); ++k) g[k] = g[k - 1] + (path[k] - path[k - 1]).norm();
  return g;
}

// The invariant the search promises: every interior path node clears the clearance over the
// arrival window of the path that reaches it (its final g is <= the g it was judged on).
void require_path_clears_windows(const DynamicField<World>& field,
                                 const AStarParams<double>& params, const std::vector<Vec>& path,
                                 double start_time) {
  const std::vector<double> g = prefix_lengths(path);
  for (std::size_t k = 1; k + 1 < path.size(); ++k) {
    const understory::TimeInterval<double> w = understory::arrival_window(
        params.window, start_time, (path[k] - path.front()).norm(), g[k]);
    INFO("node " << k << " at " << path[k].transpose() << " window " << w.begin << " .. " << w.end);
    REQUIRE(field.lower_bound(path[k], w.begin, w.end) >= params.clearance);
  }
}

}  // namespace

TEST_CASE("arrival windows", "[search][time]") {
  ArrivalWindowParams<double> w;
  w.v_fast = 2.0;
  w.v_slow = 0.8;
  w.slack = 0.5;
  const auto i = understory::arrival_window(w, 10.0, 3.0, 4.0);
  CHECK(i.begin == Approx(11.5));
  CHECK(i.end == Approx(10.0 + 5.0 + 0.5));
  const auto widened = understory::arrival_window(w, 10.0, 3.0, 4.0, 0.2);
  CHECK(widened.begin < i.begin);
  CHECK(widened.end > i.end);
  CHECK(understory::check_arrival_window(w) == Status::success);
  w.v_slow = 3.0;
  CHECK(understory::check_arrival_window(w) == Status::invalid_parameters);
  w.v_slow = NAN;
  CHECK(understory::check_arrival_window(w) == Status::non_finite_input);
}

TEST_CASE("A*: a static field behind DynamicField (or a box elsewhere in time) is unchanged",
          "[search][time]") {
  std::mt19937 rng(41);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int compared = 0;
  for (int trial = 0; trial < 30; ++trial) {
    World world;
    for (int k = 0; k < 25; ++k) world.trunks.emplace_back(0.5 + 5.5 * u(rng), -2 + 4 * u(rng));
    const Vec start(0, 0, 1), goal(6.5, 0.3, 1.2);
    const Vec box_min(-1, -2.5, 0), box_max(7.5, 2.5, 2);
    AStar<double> a, b, c;
    const auto& rs = a.search(world, start, goal, box_min, box_max);
    const DynamicField<World> empty(world, {});
    const auto& re = b.search(empty, start, goal, box_min, box_max, 42.0);
    const DynamicField<World> late(world, {crossing_cube(3.0, 500.0, 1.0)});
    const auto& rl = c.search(late, start, goal, box_min, box_max, 0.0);
    REQUIRE(re.status == rs.status);
    REQUIRE(rl.status == rs.status);
    if (rs.status != Status::success) continue;
    REQUIRE(re.path == rs.path);
    REQUIRE(rl.path == rs.path);
    REQUIRE(re.expanded_nodes == rs.expanded_nodes);
    ++compared;
  }
  CHECK(compared >= 15);
}

TEST_CASE("A*: a crossing cube blocks the straight line at the time the drone gets there",
          "[search][time]") {
  const World world;
  const Vec start(0, 0, 1), goal(6, 0, 1);
  const Vec box_min(-1, -2.5, 0), box_max(7, 2.5, 2.5);
  AStar<double> astar;
  // Static: the straight line.
  const auto& rs = astar.search(world, start, goal, box_min, box_max);
  REQUIRE(rs.status == Status::success);
  for (const Vec& p : rs.path) REQUIRE(std::abs(p.y()) + std::abs(p.z() - 1.0) < 1e-9);
  // The cube crosses x = 3 at t = 1.5 s + 10 s, when a drone at 2 m/s is there.
  const DynamicField<World> field(world, {crossing_cube(3.0, 11.5, 1.0)});
  const auto& rd = astar.search(field, start, goal, box_min, box_max, 10.0);
  REQUIRE(rd.status == Status::success);
  double max_offset = 0.0;
  for (const Vec& p : rd.path)
    max_offset = std::max(max_offset, std::abs(p.y()) + std::abs(p.z() - 1.0));
  CHECK(max_offset > 0.5);
  require_path_clears_windows(field, astar.params(), rd.path, 10.0);
  // With the cube gone before the drone arrives, the straight line again.
  const DynamicField<World> gone(world, {crossing_cube(3.0, 1.0, 1.0)});
  const auto& rg = astar.search(gone, start, goal, box_min, box_max, 10.0);
  REQUIRE(rg.status == Status::success);
  CHECK(rg.path == rs.path);
}

TEST_CASE("A*: Lipschitz inference with windows keeps every path node clear (random crossings)",
          "[search][time]") {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int solved = 0, blocked = 0;
  const int trials = 100;
  for (int trial = 0; trial < trials; ++trial) {
    World world;
    for (int k = 0; k < 6; ++k) world.trunks.emplace_back(0.5 + 5.5 * u(rng), -2 + 4 * u(rng));
    const double speed = 0.5 + 1.5 * u(rng);
    const double x_cross = 1.5 + 4.0 * u(rng);
    const double t_cross = x_cross / 2.0 + 3.0 * (u(rng) - 0.5);
    std::vector<MovingObstacle<double>> cubes = {crossing_cube(x_cross, t_cross, speed)};
    const DynamicField<World> field(world, cubes);
    const Vec start(0, 0, 1), goal(6.5, 0.2 * (u(rng) - 0.5), 1.0);
    if (world(start, nullptr) < 0.5 || world(goal, nullptr) < 0.5) continue;
    if (field(start, 0.0, nullptr) < 0.5) continue;
    const Vec box_min(-1, -2.5, -0.5), box_max(8, 2.5, 3.0);
    {
      AStar<double> plain;
      if (plain.search(world, start, goal, box_min, box_max).status != Status::success) continue;
    }
    for (const double lipschitz : {1.0, 0.0}) {
      AStarParams<double> params;
      params.lipschitz = lipschitz;
      AStar<double> astar(params);
      const auto& r = astar.search(field, start, goal, box_min, box_max, 0.0);
      if (r.status != Status::success) {
        blocked += lipschitz == 1.0;
        continue;
      }
      solved += lipschitz == 1.0;
      require_path_clears_windows(field, params, r.path, 0.0);
    }
  }
  INFO("solved " << solved << " blocked " << blocked);
  CHECK(solved > 80);
  // The default windows (v_slow = 1.4 m/s, slack 0.5 s) do not wall the drone in where the
  // static forest alone has a path: at most 5% (measured 1 of 94; 15 of 94 at v_slow = 0.8).
  CHECK(blocked <= solved / 20);
}

TEST_CASE("key waypoints: time-aware pruning keeps a bend the moving box forces",
          "[search][time]") {
  const World world;
  // A detour over the cube's crossing at x = 4.5 (as A* would give with the cube there): up to
  // z = 3, across, down to the goal at z = 1.
  std::vector<Vec> path;
  for (int k = 0; k < 20; ++k) path.emplace_back(0.1 * k, 0.0, 1.0 + 0.1 * k);
  for (int k = 0; k < 50; ++k) path.emplace_back(2.0 + 0.1 * k, 0.0, 3.0);
  for (int k = 0; k <= 20; ++k) path.emplace_back(7.0, 0.0, 3.0 - 0.1 * k);
  ArrivalWindowParams<double> window;
  std::vector<Vec> w_static, w_late, w_crossing;
  REQUIRE(understory::key_waypoints(world, path, 0.5, 0.05, w_static) == Status::success);
  CHECK(w_static.size() == 2);  // open space: start and end only
  const DynamicField<World> late(world, {crossing_cube(4.5, 500.0, 1.0)});
  REQUIRE(understory::key_waypoints(late, path, 0.5, 0.05, w_late, window, 0.0) == Status::success);
  CHECK(w_late == w_static);
  // A cube sweeping through (4.5, 0, 1) around t = 2.5 s: the straight shortcut at z = 1 passes
  // through its sweep, the drone's path over it at z = 3 does not.
  const DynamicField<World> crossing(world, {crossing_cube(4.5, 2.5, 0.5)});
  REQUIRE(understory::key_waypoints(crossing, path, 0.5, 0.05, w_crossing, window, 0.0) ==
          Status::success);
  CHECK(w_crossing.size() > 2);
  // Each kept segment passes the time-aware test itself.
  double length = 0.0;
  for (std::size_t k = 0; k + 1 < w_crossing.size(); ++k) {
    Status status = Status::success;
    const bool on_path = [&] {
      for (std::size_t j = 0; j + 1 < path.size(); ++j)
        if (path[j] == w_crossing[k] && path[j + 1] == w_crossing[k + 1]) return true;
      return false;
    }();
    if (!on_path) {
      CHECK(understory::segment_is_free(crossing, w_crossing[k], w_crossing[k + 1], 0.5, 0.05,
                                        status, window, 0.0, path.front(), length));
    }
    length += (w_crossing[k + 1] - w_crossing[k]).norm();
  }
  // Statuses.
  std::vector<Vec> out;
  ArrivalWindowParams<double> bad;
  bad.v_slow = -1.0;
  CHECK(understory::key_waypoints(crossing, path, 0.5, 0.05, out, bad, 0.0) ==
        Status::invalid_parameters);
  CHECK(understory::key_waypoints(crossing, path, 0.5, 0.05, out, window, std::nan("")) ==
        Status::non_finite_input);
}
