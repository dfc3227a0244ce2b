#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "understory/sim/flight.hpp"
#include "understory/sim/forest.hpp"

using understory::FlightParams;
using understory::FlightResult;
using understory::ForestParams;

namespace {

// Short flights (12 m) keep the smoke test within seconds, also under the sanitizers.
const Eigen::Vector3d kStart(0.0, 0.0, 0.0);
const Eigen::Vector3d kGoal(12.0, 1.0, 1.5);

FlightResult fly_preset(ForestParams forest, std::uint64_t seed) {
  forest.seed = seed;
  forest.region_max = Eigen::Vector2d(16.0, 8.0);
  forest.region_min = Eigen::Vector2d(-4.0, -8.0);
  const auto trunks = understory::generate_forest(forest, kStart, kGoal);
  REQUIRE(trunks.size() > 5);
  return understory::fly(trunks, forest.ground_height, kStart, kGoal, FlightParams{});
}

}  // namespace

TEST_CASE("short flights in both presets reach the goal without touching a trunk",
          "[sim][flight]") {
  for (const auto& [name, preset] :
       {std::pair{"sparse", ForestParams::sparse()}, std::pair{"dense", ForestParams::dense()}}) {
    for (std::uint64_t seed : {1u, 2u, 3u}) {
      const FlightResult r = fly_preset(preset, seed);
      INFO(name << " seed " << seed << ": min clearance " << r.metrics.min_clearance_m
                << " m, goal distance " << r.metrics.final_goal_distance_m << " m");
      CHECK(r.status == understory::Status::success);
      CHECK_FALSE(r.crashed);
      CHECK(r.metrics.collision_free);
      CHECK(r.metrics.reached_goal);
      CHECK(r.metrics.success);
      CHECK(r.metrics.replan_count > 10);
    }
  }
}

TEST_CASE("a short dense flight on the noisy camera and the occupancy map reaches the goal",
          "[sim][flight][map]") {
  ForestParams forest = ForestParams::dense();
  forest.seed = 2;
  forest.region_max = Eigen::Vector2d(16.0, 8.0);
  forest.region_min = Eigen::Vector2d(-4.0, -8.0);
  const auto trunks = understory::generate_forest(forest, kStart, kGoal);
  FlightParams params;
  params.map_source = understory::MapSource::occupancy_map;
  params.depth_noise.seed = 2;
  const FlightResult r = understory::fly(trunks, forest.ground_height, kStart, kGoal, params);
  INFO("min clearance " << r.metrics.min_clearance_m << " m, goal distance "
                        << r.metrics.final_goal_distance_m << " m");
  CHECK(r.status == understory::Status::success);
  CHECK(r.metrics.success);
  CHECK(r.stop_guarantee_violations == 0);
  // The noise reached the planner: the flight differs from the one on perfect hits.
  const FlightResult perfect =
      understory::fly(trunks, forest.ground_height, kStart, kGoal, FlightParams{});
  CHECK(r.metrics.length_m != perfect.metrics.length_m);
}

TEST_CASE("depth outliers inside the drone radius never become an obstacle at the drone",
          "[sim][flight][map]") {
  // An empty world, a camera with 5% outliers (uniform in (0, range]) and a slow drone: outliers
  // within the camera's own voxel used to be inserted as hits, made it occupied and the next
  // plan start_in_collision (the drone stopped where nothing was).
  const understory::World open({}, -1.5);
  FlightParams params;
  params.map_source = understory::MapSource::occupancy_map;
  params.depth_noise.outlier_probability = 0.05;
  params.depth_noise.seed = 3;
  params.planner.s_max = params.planner.v_max = 1.0;
  params.time_limit_s = 6.0;
  int in_collision = 0;
  params.cycle_observer =
      [&](double, const understory::CycleReport& report, const understory::FlightManager&,
          const std::function<double(const Eigen::Vector3d&)>&, const understory::State<double>&) {
        in_collision += report.plan_status == understory::Status::start_in_collision;
      };
  const FlightResult r = understory::fly(open, kStart, Eigen::Vector3d(2.0, 0.0, 0.0), params);
  CHECK(r.status == understory::Status::success);
  CHECK(in_collision == 0);
  CHECK(r.stop_guarantee_violations == 0);
}

TEST_CASE("the local map holds the ground the camera sees, on both map sources",
          "[sim][flight][map]") {
  // The window's default floor (map_min_z = -1 m) lies above the presets' ground (-1.5 m):
  // with ground_margin_m >= 0 fly() lowers it to that margin under the ground. A window that stops
  // above the ground reads the space down to it as free, and a plan that went under an obstacle
  // flew into the ground (tests/sim/test_moving_flight.cpp, the predictive crossing, with the
  // preconditioned back end: z = -1.3 m and falling at 5.5 s).
  const understory::World open({}, -1.5);
  for (const auto source :
       {understory::MapSource::perfect_hits, understory::MapSource::occupancy_map}) {
    for (const double margin : {0.5, -1.0}) {
      FlightParams params;
      params.map_source = source;
      params.ground_margin_m = margin;
      params.planner.s_max = params.planner.v_max = 1.0;
      params.time_limit_s = 3.0;
      // The map's distance at the ground 4 m ahead of the drone (the camera, 1.5 m above the
      // ground with a 58 deg vertical view, sees it from 2.7 m on), after the first second.
      double worst = -1.0;
      params.cycle_observer = [&](double t, const understory::CycleReport&,
                                  const understory::FlightManager&,
                                  const std::function<double(const Eigen::Vector3d&)>& map_distance,
                                  const understory::State<double>& state) {
        if (t < 1.0) return;
        const Eigen::Vector3d ground(state.position.x() + 4.0, state.position.y(), -1.45);
        worst = std::max(worst, map_distance(ground));
      };
      const FlightResult r = understory::fly(open, kStart, Eigen::Vector3d(8.0, 0.0, 0.0), params);
      INFO("source " << static_cast<int>(source) << ", margin " << margin << " m: map distance "
                     << worst << " m at the ground");
      REQUIRE(r.status == understory::Status::success);
      REQUIRE(worst >= 0.0);
      if (margin >= 0.0)
        CHECK(worst <= params.planner.drone_radius);  // the ground is an obstacle in the map
      else
        CHECK(worst > 1.0);  // the window as given: free space down to the ground and below
    }
  }
  // Parameters: a NaN or infinite margin is refused, not flown.
  FlightParams bad;
  bad.ground_margin_m = std::nan("");
  CHECK(understory::fly(open, kStart, Eigen::Vector3d(8.0, 0.0, 0.0), bad).status ==
        understory::Status::invalid_parameters);
  bad.ground_margin_m = std::numeric_limits<double>::infinity();
  CHECK(understory::fly(open, kStart, Eigen::Vector3d(8.0, 0.0, 0.0), bad).status ==
        understory::Status::invalid_parameters);
}

TEST_CASE("the same seed flies the same flight", "[sim][flight]") {
  const FlightResult a = fly_preset(ForestParams::dense(), 7);
  const FlightResult b = fly_preset(ForestParams::dense(), 7);
  REQUIRE(a.samples.size() == b.samples.size());
  for (std::size_t k = 0; k < a.samples.size(); ++k)
    REQUIRE(a.samples[k].state.position == b.samples[k].state.position);
  CHECK(a.metrics.length_m == b.metrics.length_m);
  CHECK(a.metrics.smoothness == b.metrics.smoothness);
  CHECK(a.metrics.min_clearance_m == b.metrics.min_clearance_m);
}

TEST_CASE("the checker catches a planted trunk when planning is disabled", "[sim][flight]") {
  understory::Trunk<double> planted;
  planted.center = Eigen::Vector2d(6.0, 0.5);  // on the straight line start -> goal
  planted.radius = 0.15;
  planted.base = -1.5;
  planted.top = 10.0;
  FlightParams params;
  params.planning_enabled = false;
  const FlightResult blind = understory::fly({planted}, -1.5, kStart, kGoal, params);
  CHECK(blind.crashed);
  CHECK_FALSE(blind.metrics.collision_free);
  CHECK_FALSE(blind.metrics.success);
  CHECK(blind.metrics.min_clearance_m < 0.2);
  // With planning the same world is flown safely.
  const FlightResult planned = understory::fly({planted}, -1.5, kStart, kGoal, FlightParams{});
  CHECK(planned.metrics.success);
  CHECK(planned.metrics.min_clearance_m >= 0.2);
}

TEST_CASE("the flight keeps the stop guarantee, the yaw limits and continuous setpoints",
          "[sim][flight]") {
  for (const auto& preset : {ForestParams::sparse(), ForestParams::dense()}) {
    const FlightResult r = fly_preset(preset, 4);
    CHECK(r.metrics.success);
    CHECK(r.stop_guarantee_violations == 0);
    CHECK(r.cycles.stop_guarantee_violations == 0);
    CHECK(r.cycles.planned > 10);
    CHECK(r.max_yaw_rate <= FlightParams{}.yaw.max_rate);
    // Per 10 ms step: at most v_max (1 + 5%) of position, the stop's 6 m/s^2 of velocity, the
    // yaw rate limit of heading.
    CHECK(r.max_setpoint_position_step <= 2.0 * 1.05 * 0.01);
    CHECK(r.max_setpoint_velocity_step <= 6.0 * 0.01);
    CHECK(r.max_setpoint_yaw_step <= FlightParams{}.yaw.max_rate * 0.01 + 1e-12);
    REQUIRE(r.setpoints.size() + 1 == r.samples.size());
  }
}
