#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <random>
#include <vector>

#include "random_trunks.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/field/voxel_esdf.hpp"
#include "understory/planner/planner.hpp"

using understory::Planner;
using understory::PlannerParams;
using understory::PlanResult;
using understory::State;
using understory::Status;
using understory::Trunk;

namespace {

// Independent exact clearance: brute force over every trunk (vertical cylinder, capped at
// base/top), written here rather than taken from CylinderForest.
double exact_clearance(const std::vector<Trunk<double>>& trunks, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& t : trunks) {
    const double radial = (p.head<2>() - t.center).norm() - t.radius;
    const double axial = std::max(t.base - p.z(), p.z() - t.top);
    const double d = (radial <= 0 && axial <= 0)
                         ? std::max(radial, axial)
                         : std::hypot(std::max(radial, 0.0), std::max(axial, 0.0));
    best = std::min(best, d);
  }
  return best;
}

struct OpenSpace {
  double operator()(const Eigen::Vector3d&, Eigen::Vector3d* g) const {
    if (g) g->setZero();
    return 100.0;
  }
};

struct NanField {
  double operator()(const Eigen::Vector3d&, Eigen::Vector3d* g) const {
    if (g) g->setZero();
    return std::numeric_limits<double>::quiet_NaN();
  }
};

// NaN only in a slab the trajectory must cross.
struct NanSlabField {
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    if (g) g->setZero();
    return (p.x() > 2.0 && p.x() < 2.5) ? std::numeric_limits<double>::quiet_NaN() : 100.0;
  }
};

void require_continuous_with_start(const PlanResult& r, const State<double>& s) {
  REQUIRE((r.trajectory.position(0.0) - s.position).norm() < 1e-9);
  REQUIRE((r.trajectory.velocity(0.0) - s.velocity).norm() < 1e-9);
  REQUIRE((r.trajectory.acceleration(0.0) - s.acceleration).norm() < 1e-9);
}

}  // namespace

TEST_CASE("plans in open space, continuous with the start state and within limits", "[planner]") {
  Planner planner;
  State<double> start;
  start.velocity = Eigen::Vector3d(1.0, 0.2, 0.0);
  start.acceleration = Eigen::Vector3d(0.1, -0.2, 0.0);
  const PlanResult r = planner.plan(OpenSpace{}, start, Eigen::Vector3d(5.0, 1.0, 1.0));
  INFO(r.message);
  REQUIRE(r);
  require_continuous_with_start(r, start);
  REQUIRE(r.stops_at_goal);
  const double T = r.trajectory.duration();
  CHECK((r.trajectory.position(T) - Eigen::Vector3d(5.0, 1.0, 1.0)).norm() < 1e-9);
  CHECK(r.trajectory.velocity(T).norm() < 1e-9);
  for (double t = 0; t <= T; t += 0.01) {
    CHECK(r.trajectory.velocity(t).norm() <= 2.0 * 1.05);
    CHECK(r.trajectory.acceleration(t).norm() <= 2.0 * 1.05);
  }
  CHECK(r.timings.total_ms > 0.0);
  CHECK(r.solver_evaluations > 0);
}

TEST_CASE("a goal beyond the horizon gives a local plan of about the horizon", "[planner]") {
  Planner planner;
  const PlanResult r = planner.plan(OpenSpace{}, State<double>{}, Eigen::Vector3d(30.0, 0.0, 0.0));
  INFO(r.message);
  REQUIRE(r);
  CHECK_FALSE(r.stops_at_goal);
  CHECK((r.local_goal - Eigen::Vector3d(7.0, 0.0, 0.0)).norm() < 1e-9);
  const Eigen::Vector3d end = r.trajectory.position(r.trajectory.duration());
  CHECK(end.x() > 5.5);
  CHECK(end.x() < 8.0);
}

TEST_CASE("bad input gets a named status and a message", "[planner]") {
  const Eigen::Vector3d goal(5.0, 0.0, 0.0);
  SECTION("NaN in the start state") {
    State<double> s;
    s.velocity.x() = std::numeric_limits<double>::quiet_NaN();
    const PlanResult r = Planner().plan(OpenSpace{}, s, goal);
    CHECK(r.status == Status::non_finite_input);
    CHECK_FALSE(r);
    CHECK_FALSE(r.message.empty());
  }
  SECTION("inf in the goal") {
    const PlanResult r =
        Planner().plan(OpenSpace{}, State<double>{},
                       Eigen::Vector3d(std::numeric_limits<double>::infinity(), 0, 0));
    CHECK(r.status == Status::non_finite_input);
  }
  SECTION("zero dt, inverted speeds, non-positive limits") {
    PlannerParams p;
    p.dt = 0.0;
    CHECK(Planner(p).plan(OpenSpace{}, State<double>{}, goal).status == Status::invalid_parameters);
    p = PlannerParams{};
    p.s_min = 3.0;
    CHECK(Planner(p).plan(OpenSpace{}, State<double>{}, goal).status == Status::invalid_parameters);
    p = PlannerParams{};
    p.v_max = -1.0;
    CHECK(Planner(p).plan(OpenSpace{}, State<double>{}, goal).status == Status::invalid_parameters);
    p = PlannerParams{};
    p.alpha = std::numeric_limits<double>::quiet_NaN();
    const PlanResult r = Planner(p).plan(OpenSpace{}, State<double>{}, goal);
    CHECK(r.status == Status::non_finite_input);
    CHECK(r.message.find("NaN") != std::string::npos);
  }
  SECTION("a field that returns NaN") {
    CHECK(Planner().plan(NanField{}, State<double>{}, goal).status == Status::field_non_finite);
    const PlanResult r = Planner().plan(NanSlabField{}, State<double>{}, goal);
    CHECK(r.status != Status::success);
  }
  SECTION("start inside a trunk") {
    Trunk<double> t;
    t.center = Eigen::Vector2d(0.05, 0.0);
    const understory::CylinderForest<double> forest({t});
    const PlanResult r = Planner().plan(forest, State<double>{}, goal);
    CHECK(r.status == Status::start_in_collision);
  }
  SECTION("goal inside a trunk is moved to a free point") {
    Trunk<double> t;
    t.center = Eigen::Vector2d(5.0, 0.0);
    t.radius = 0.2;
    const understory::CylinderForest<double> forest({t});
    const PlanResult r = Planner().plan(forest, State<double>{}, goal);
    INFO(r.message);
    REQUIRE(r);
    CHECK(r.goal_moved);
    CHECK(forest(r.local_goal, nullptr) >= 0.5 - 1e-9);
  }
  SECTION("an enclosed goal is unreachable") {
    // A ring of touching trunks around the goal.
    std::vector<Trunk<double>> ring;
    for (int k = 0; k < 40; ++k) {
      Trunk<double> t;
      const double a = 2.0 * M_PI * k / 40.0;
      t.center = Eigen::Vector2d(5.0 + 1.5 * std::cos(a), 1.5 * std::sin(a));
      t.radius = 0.2;
      t.base = -10.0;
      t.top = 10.0;
      ring.push_back(t);
    }
    PlannerParams p;
    p.box_below = 1.0;  // start and goal at z = 0: the band [-1, 1] m
    p.box_above = 1.0;
    const PlanResult r =
        Planner(p).plan(understory::CylinderForest<double>(ring), State<double>{}, goal);
    CHECK(r.status != Status::success);
    CHECK((r.status == Status::no_path || r.status == Status::goal_in_collision));
  }
}

TEST_CASE("200 seeded random forests: every success is safe, continuous and within limits",
          "[planner]") {
  std::mt19937_64 rng(20261213);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  PlannerParams params;
  Planner planner(params);
  std::map<Status, int> counts;
  int successes = 0;
  const int worlds = 200;
  for (int w = 0; w < worlds; ++w) {
    const double density = 200.0 + 1000.0 * unit(rng);  // trees/ha, sparse to dense
    State<double> start;
    start.position = Eigen::Vector3d(0.0, 0.0, 1.0);
    const double speed = params.v_max * unit(rng);
    const double heading = 0.6 * (unit(rng) - 0.5);
    start.velocity = speed * Eigen::Vector3d(std::cos(heading), std::sin(heading), 0.0);
    const Eigen::Vector3d goal(5.0 + 4.0 * unit(rng), 4.0 * (unit(rng) - 0.5), 0.5 + unit(rng));
    const auto trunks =
        understory_test::random_trunks(rng, density, -3.0, 12.0, {start.position, goal});
    const understory::CylinderForest<double> forest(trunks);
    const PlanResult r = planner.plan(forest, start, goal);
    ++counts[r.status];
    if (!r) {
      CHECK_FALSE(r.message.empty());
      continue;
    }
    ++successes;
    require_continuous_with_start(r, start);
    const double T = r.trajectory.duration();
    double min_clearance = std::numeric_limits<double>::infinity();
    for (double t = 0.0; t <= T; t += 0.002)
      min_clearance = std::min(min_clearance, exact_clearance(trunks, r.trajectory.position(t)));
    INFO("world " << w << " min clearance " << min_clearance);
    REQUIRE(min_clearance >= params.drone_radius);
    for (double t = 0.0; t <= T; t += 0.01) {
      REQUIRE(r.trajectory.velocity(t).norm() <= std::max(params.v_max, speed) * 1.05 + 1e-9);
      REQUIRE(r.trajectory.acceleration(t).norm() <= params.a_max * 1.05 + 1e-9);
    }
  }
  std::printf("planner: %d / %d random forests planned successfully\n", successes, worlds);
  for (const auto& [status, count] : counts)
    std::printf("  %-26s %d\n", understory::to_string(status), count);
  CHECK(successes >= 0.99 * worlds);
}

namespace {
// A horizontal bar (radius 0.3 m) across the corridor at x = 3 m, z = `height`, between two
// walls at |y| = 1.2 m: the only ways past are over or under the bar.
struct BarInCorridor {
  double height = 10.0;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    const Eigen::Vector2d r(p.x() - 3.0, p.z() - height);
    const double bar = r.norm() - 0.3;
    const double wall = 1.2 - std::abs(p.y());
    if (bar < wall) {
      if (g) *g << r.x() / r.norm(), 0.0, r.y() / r.norm();
      return bar;
    }
    if (g) *g << 0.0, p.y() > 0 ? -1.0 : 1.0, 0.0;
    return wall;
  }
};
}  // namespace

TEST_CASE("the A* height band follows the start and goal: at z = 10 m it is not a plane",
          "[planner]") {
  // With the band in world z ([-0.5, 4] m) the box at z = 10 m was the plane z = 10 and this
  // problem had no path. Relative to the plan, the drone climbs or dips past the bar.
  for (double height : {1.0, 10.0, 250.0}) {
    const BarInCorridor field{height};
    State<double> start;
    start.position << 0.0, 0.0, height;
    const PlanResult r = Planner().plan(field, start, Eigen::Vector3d(6.0, 0.0, height));
    INFO("z = " << height << ": " << understory::to_string(r.status) << " " << r.message);
    REQUIRE(r.status == Status::success);
    double max_dz = 0.0;
    for (double t = 0.0; t <= r.trajectory.duration(); t += 0.01)
      max_dz = std::max(max_dz, std::abs(r.trajectory.position(t).z() - height));
    CHECK(max_dz > 0.5);         // around the bar (0.3 m radius + 0.2 m drone radius)
    CHECK(max_dz < 1.5 + 1e-9);  // inside the band
  }
}

namespace {
// The voxels of the simulated flight's map (bench_reproduction, dense 3 m/s, seed 44, with
// precondition_back_end, 1b4f12d) at its first plan that failed, t = 9.4 s: runs {x, y, z0, z1}
// of occupied voxels (z0..z1 inclusive) of the 100 x 100 x 45 window at 0.1 m.
constexpr int kSeed44Voxels[][4] = {
    {0, 15, 9, 10},   {0, 15, 12, 14},  {0, 15, 16, 18},  {0, 16, 0, 34},   {0, 56, 8, 25},
    {1, 16, 0, 35},   {18, 6, 10, 11},  {18, 6, 13, 16},  {18, 6, 18, 21},  {18, 7, 2, 3},
    {18, 7, 5, 9},    {18, 7, 11, 16},  {18, 7, 18, 22},  {18, 7, 24, 29},  {38, 18, 0, 40},
    {38, 19, 0, 42},  {38, 20, 0, 42},  {38, 43, 0, 44},  {38, 44, 0, 43},  {39, 20, 0, 37},
    {39, 21, 0, 42},  {39, 42, 0, 39},  {39, 42, 41, 42}, {39, 42, 44, 44}, {39, 43, 0, 41},
    {39, 44, 0, 42},  {39, 45, 0, 42},  {39, 45, 44, 44}, {40, 21, 0, 40},  {58, 52, 0, 44},
    {58, 53, 0, 44},  {58, 54, 0, 44},  {58, 55, 0, 43},  {59, 52, 0, 44},  {59, 55, 0, 44},
    {60, 35, 0, 4},   {60, 35, 6, 25},  {60, 35, 27, 42}, {60, 35, 44, 44}, {60, 36, 0, 25},
    {60, 36, 27, 44}, {60, 37, 0, 25},  {60, 37, 27, 44}, {60, 38, 1, 2},   {60, 38, 4, 6},
    {60, 38, 8, 10},  {60, 38, 12, 14}, {60, 38, 16, 17}, {60, 38, 19, 21}, {60, 38, 23, 25},
    {60, 38, 27, 29}, {60, 38, 31, 32}, {60, 38, 34, 36}, {60, 38, 38, 40}, {60, 38, 42, 44},
    {60, 52, 0, 2},   {60, 52, 4, 7},   {60, 52, 9, 11},  {60, 52, 13, 16}, {60, 52, 18, 20},
    {60, 52, 22, 25}, {60, 52, 27, 29}, {60, 52, 31, 34}, {60, 52, 36, 38}, {60, 52, 40, 43},
    {61, 35, 0, 3},   {61, 35, 5, 10},  {61, 35, 12, 17}, {61, 35, 19, 25}, {61, 35, 27, 32},
    {61, 35, 34, 39}, {61, 35, 41, 43}, {61, 38, 0, 28},  {61, 38, 30, 31}, {61, 38, 33, 34},
    {61, 38, 36, 37}, {61, 38, 39, 40}, {61, 38, 42, 42}, {80, 46, 4, 4},   {80, 46, 6, 7},
    {80, 46, 9, 15},  {80, 46, 17, 18}, {80, 46, 20, 23}, {80, 46, 25, 26}, {80, 46, 28, 28},
    {80, 46, 30, 31}, {80, 46, 33, 34}, {80, 46, 36, 36}, {80, 46, 38, 38}, {80, 48, 6, 7},
    {80, 48, 9, 9},   {80, 48, 11, 15}, {80, 48, 17, 18}, {80, 48, 20, 20}, {80, 48, 22, 23},
    {80, 48, 25, 26}, {80, 48, 28, 28}, {80, 48, 30, 31}, {80, 48, 33, 34}, {80, 48, 36, 36},
};

// A 100 x 100 x `height` window at 0.1 m from `origin` (m) with the voxel runs {x, y, z0, z1}
// (z0..z1 inclusive) occupied.
template <std::size_t N>
understory::VoxelEsdf<double> map_from_runs(const Eigen::Vector3d& origin, int height,
                                            const int (&runs)[N][4]) {
  understory::VoxelEsdf<double>::Params params;
  params.origin = origin;
  params.resolution = 0.1;
  params.size = Eigen::Vector3i(100, 100, height);
  understory::VoxelEsdf<double> map(params);
  REQUIRE(map.status() == Status::success);
  for (const auto& run : runs)
    for (int z = run[2]; z <= run[3]; ++z)
      REQUIRE(map.set_occupied(Eigen::Vector3i(run[0], run[1], z)));
  map.update();
  return map;
}

// Least d of `map` along `trajectory`, sampled every 2 ms (m).
double sampled_clearance(const understory::VoxelEsdf<double>& map,
                         const understory::UniformBSpline<double, 3>& trajectory) {
  double clearance = std::numeric_limits<double>::infinity();
  for (double t = 0.0; t <= trajectory.duration(); t += 0.002)
    clearance = std::min(clearance, map(trajectory.position(t), nullptr));
  return clearance;
}
}  // namespace

TEST_CASE("a preconditioned plan that crossed a trunk between control points now flies around it",
          "[planner]") {
  // Issue 16 (session 8): on this map the preconditioned back end's optimum passes through the
  // front of a trunk (the camera's hits at x = 15.75 m) 0.1 m deep, between control points 0.7
  // m apart; every retry with the raised collision weight came back through it (-0.096 m after
  // 4 optimisations) until the retries read J_c at the point of the curve where the post-check
  // found the collision (cost/curve_collision_cost.hpp).
  const understory::VoxelEsdf<double> map = map_from_runs(
      Eigen::Vector3d(9.8999999999999986, -4.3000000000000025, -1.0), 45, kSeed44Voxels);
  State<double> start;
  start.position = Eigen::Vector3d(12.285379806267319, 0.60842444313233135, 1.1477413996459489);
  start.velocity = Eigen::Vector3d(2.1857884421565488, 0.060489160224129847, 0.29698525734132647);
  start.acceleration =
      Eigen::Vector3d(-0.41142605146510031, -0.23218352168732562, -0.084448656101821604);
  PlannerParams params;
  params.s_max = params.v_max = 3.0;
  params.precondition_back_end = true;
  const PlanResult r = Planner(params).plan(map, start, Eigen::Vector3d(36.0, 1.0, 3.0));
  INFO(r.message << " after " << r.retries << " retries, " << r.solver_evaluations
                 << " evaluations");
  REQUIRE(r);
  CHECK(r.retries >= 1);  // the first candidate crosses the trunk
  require_continuous_with_start(r, start);
  CHECK(sampled_clearance(map, r.trajectory) >= params.drone_radius);
}

namespace {
// The seed-44 flight again (dense 3 m/s, ground_margin_m = 0.5: a 100 x 100 x 55 window from
// z = -2 m), at rest at t = 30 s where every plan of the preconditioned back end had failed
// since 9.3 s: runs {x, y, z0, z1} of its occupied voxels above the ground (the ground voxels,
// z index 4-5, change nothing in this plan and are left out).
constexpr int kSeed44AtRestVoxels[][4] = {
    {8, 6, 20, 21},   {8, 6, 23, 26},   {8, 6, 28, 31},   {8, 7, 12, 13},   {8, 7, 15, 19},
    {8, 7, 21, 26},   {8, 7, 28, 32},   {8, 7, 34, 39},   {28, 18, 6, 6},   {28, 18, 8, 18},
    {28, 18, 20, 30}, {28, 18, 32, 41}, {28, 18, 43, 49}, {28, 19, 6, 52},  {28, 20, 6, 52},
    {28, 43, 6, 53},  {28, 44, 6, 54},  {29, 21, 6, 53},  {29, 42, 6, 50},  {29, 43, 6, 7},
    {29, 43, 9, 49},  {29, 43, 51, 53}, {29, 44, 6, 48},  {29, 44, 50, 51}, {29, 45, 6, 54},
    {30, 21, 6, 51},  {30, 45, 21, 40}, {48, 52, 7, 53},  {48, 53, 6, 54},  {48, 54, 6, 54},
    {48, 55, 7, 53},  {49, 52, 8, 53},  {49, 55, 7, 10},  {49, 55, 12, 54}, {50, 35, 7, 10},
    {50, 35, 12, 54}, {50, 36, 6, 54},  {50, 37, 6, 54},  {50, 38, 6, 8},   {50, 38, 10, 54},
    {51, 35, 6, 6},   {51, 35, 8, 52},  {51, 35, 54, 54}, {51, 38, 6, 6},   {51, 38, 8, 52},
    {51, 38, 54, 54}, {52, 38, 13, 50}, {70, 46, 6, 54},  {70, 47, 6, 54},  {70, 48, 6, 54},
    {71, 45, 8, 10},  {71, 45, 12, 19}, {71, 45, 21, 24}, {71, 45, 26, 49}, {71, 45, 51, 54},
    {71, 48, 6, 9},   {71, 48, 11, 54}, {75, 30, 10, 16}, {75, 30, 18, 20}, {75, 30, 22, 34},
    {75, 30, 36, 47}, {75, 30, 49, 54}, {75, 31, 9, 10},  {75, 31, 12, 53}, {75, 32, 9, 54},
    {76, 33, 8, 54},  {77, 33, 10, 54},
};
}  // namespace

TEST_CASE("a preconditioned plan left inside a trunk is planned again without the preconditioner",
          "[planner]") {
  // From rest at (13.39, 0.75, 1.30) the preconditioned back end ends unsafe_after_retries with
  // its curve 0.093 m inside a trunk (4 optimisations, the curve samples of
  // cost/curve_collision_cost.hpp included); the unpreconditioned back end, from the same
  // initial fit, flies round it after one retry. The second pass makes that plan a success.
  const understory::VoxelEsdf<double> map = map_from_runs(
      Eigen::Vector3d(10.899999999999999, -4.3000000000000025, -2.0), 55, kSeed44AtRestVoxels);
  State<double> start;
  start.position = Eigen::Vector3d(13.393695759436095, 0.75208391763657823, 1.3023574572339116);
  PlannerParams params;
  params.s_max = params.v_max = 3.0;
  params.precondition_back_end = true;
  Planner planner(params);
  const PlanResult r = planner.plan(map, start, Eigen::Vector3d(36.0, 1.0, 3.0));
  INFO(r.message << " after " << r.retries << " retries, " << r.solver_evaluations
                 << " evaluations");
  REQUIRE(r);
  CHECK(r.unpreconditioned_fallback);
  require_continuous_with_start(r, start);
  CHECK(sampled_clearance(map, r.trajectory) >= params.drone_radius);
  // The unpreconditioned back end alone: the same plan as the second pass.
  params.precondition_back_end = false;
  const PlanResult plain = Planner(params).plan(map, start, Eigen::Vector3d(36.0, 1.0, 3.0));
  REQUIRE(plain);
  CHECK_FALSE(plain.unpreconditioned_fallback);
  CHECK(plain.trajectory.control_points() == r.trajectory.control_points());
}
