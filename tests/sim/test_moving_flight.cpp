#include <catch2/catch.hpp>

#include <cmath>

#include "understory/sim/dynamic_scenario.hpp"
#include "understory/sim/flight.hpp"

using understory::CrossingScenario;
using understory::CrossingScenarioParams;
using understory::FlightParams;
using understory::FlightResult;
using understory::MovingBox;

namespace {

// Short flights (14 m, crossing 8-9 m) keep these within seconds, also under the sanitizers.
CrossingScenarioParams short_scenario(double obstacle_speed, double s_max, std::uint64_t seed) {
  CrossingScenarioParams p;
  p.length_m = 14.0;
  p.crossing_min_m = 8.0;
  p.crossing_max_m = 9.0;
  p.obstacle_speed = obstacle_speed;
  p.cruise_speed = s_max;
  p.seed = seed;
  return p;
}

FlightParams flight_params(double s_max) {
  FlightParams f;
  f.planner.s_max = s_max;
  f.planner.v_max = s_max;
  return f;
}

// The scenario of a seed, timed by the flight without the cube.
CrossingScenario timed_scenario(const CrossingScenarioParams& p, const FlightParams& f) {
  const FlightResult reference = understory::fly_without_cube(p, f);
  REQUIRE(reference.metrics.success);
  const CrossingScenario s = understory::make_crossing_scenario(p, &reference.samples);
  REQUIRE(s.status == understory::Status::success);
  REQUIRE(s.timed_by_reference);
  return s;
}

FlightResult fly_scenario(const CrossingScenario& s, const FlightParams& f) {
  return understory::fly(s.trunks, s.ground_height, {s.cube}, s.start, s.goal, f);
}

}  // namespace

TEST_CASE("every seed puts the ideal straight flight through the cube", "[sim][moving]") {
  for (double v : {0.5, 1.0, 1.5, 2.0}) {
    for (double s_max : {1.0, 2.0, 3.0}) {
      for (std::uint64_t seed = 1; seed <= 50; ++seed) {
        CrossingScenarioParams p;
        p.obstacle_speed = v;
        p.cruise_speed = s_max;
        p.seed = seed;
        const CrossingScenario s = understory::make_crossing_scenario(p);
        REQUIRE(s.status == understory::Status::success);
        CHECK_FALSE(s.timed_by_reference);
        CHECK(s.crossing_x_m >= p.crossing_min_m);
        CHECK(s.crossing_x_m <= p.crossing_max_m);
        // The ideal profile: accelerate at a_max to S_max, then cruise.
        const double ramp_s = s_max / p.a_max;
        double deepest = std::numeric_limits<double>::infinity();
        for (double t = s.cube.time - 3.0; t < s.cube.time + 3.0; t += 1e-3) {
          const double x = t < ramp_s ? 0.5 * p.a_max * t * t
                                      : 0.5 * p.a_max * ramp_s * ramp_s + s_max * (t - ramp_s);
          deepest = std::min(deepest,
                             understory::moving_box_distance(s.cube, Eigen::Vector3d(x, 0, 0), t));
        }
        INFO("v " << v << " S_max " << s_max << " seed " << seed << " offset " << s.offset_s);
        CHECK(deepest < 0.0);  // the drone's centre inside the cube
      }
    }
  }
}

TEST_CASE("the crossing is timed by the reference flight when one is given", "[sim][moving]") {
  const CrossingScenarioParams p = short_scenario(1.0, 2.0, 3);
  std::vector<understory::FlightSample> reference;
  for (int k = 0; k <= 1000; ++k) {  // a made-up flight at 1 m/s starting 2 s late
    understory::FlightSample sample;
    sample.time_s = 0.05 * k;
    sample.state.position.x() = std::max(0.0, sample.time_s - 2.0);
    reference.push_back(sample);
  }
  const CrossingScenario s = understory::make_crossing_scenario(p, &reference);
  REQUIRE(s.timed_by_reference);
  CHECK(s.arrival_time_s == Approx(s.crossing_x_m + 2.0).margin(1e-9));
  CHECK(s.cube.time == Approx(s.arrival_time_s + s.offset_s).margin(1e-12));
  CHECK(s.cube.position_at(s.cube.time).y() == 0.0);
  // A reference that never gets there falls back to the ideal profile.
  reference.resize(10);
  const CrossingScenario fallback = understory::make_crossing_scenario(p, &reference);
  CHECK_FALSE(fallback.timed_by_reference);
  CHECK(fallback.arrival_time_s ==
        Approx(understory::ideal_arrival_time(fallback.crossing_x_m, 2.0, p.a_max)));
  // Bad parameters are named.
  CrossingScenarioParams bad = p;
  bad.obstacle_speed = 0.0;
  CHECK(understory::make_crossing_scenario(bad).status == understory::Status::invalid_parameters);
  bad = p;
  bad.cube_size_m = std::numeric_limits<double>::quiet_NaN();
  CHECK(understory::make_crossing_scenario(bad).status == understory::Status::non_finite_input);
  bad = p;
  bad.crossing_max_m = bad.length_m + 1.0;
  CHECK(understory::make_crossing_scenario(bad).status == understory::Status::invalid_parameters);
}

TEST_CASE("the crash check catches the cube on the blind straight line", "[sim][moving]") {
  FlightParams f = flight_params(2.0);
  f.planning_enabled = false;  // fly the straight line, see nothing
  const CrossingScenarioParams p = short_scenario(1.0, 2.0, 1);
  const CrossingScenario s = timed_scenario(p, f);
  const FlightResult blind = fly_scenario(s, f);
  CHECK(blind.status == understory::Status::success);
  CHECK(blind.crashed);
  CHECK(blind.crashed_into_moving);
  CHECK(blind.min_moving_clearance_m < f.metrics.drone_radius_m);
  CHECK_FALSE(blind.metrics.collision_free);
  CHECK_FALSE(blind.metrics.success);
  CHECK(blind.metrics.min_clearance_m > 1.0);  // trunks and ground: nowhere near
  // The crash is at the cube, at the time it crosses the line.
  const auto& last = blind.samples.back();
  CHECK(std::abs(last.state.position.x() - s.crossing_x_m) < 0.5);
  CHECK(understory::moving_box_distance(s.cube, last.state.position, last.time_s) < 0.2);

  // The same cube 3 s later: the straight line passes in front of it.
  CrossingScenario late = s;
  late.cube.time += 3.0;
  const FlightResult lucky = fly_scenario(late, f);
  CHECK_FALSE(lucky.crashed);
  CHECK(lucky.min_moving_clearance_m > 1.0);
  CHECK(lucky.metrics.success);
  const FlightResult none = understory::fly(s.trunks, s.ground_height, s.start, s.goal, f);
  REQUIRE(none.samples.size() == lucky.samples.size());
  for (std::size_t k = 0; k < none.samples.size(); ++k)
    REQUIRE(none.samples[k].state.position == lucky.samples[k].state.position);

  // Bad boxes are named.
  MovingBox<double> bad = s.cube;
  bad.half_extents.z() = -0.1;
  CHECK(understory::fly(s.trunks, s.ground_height, {bad}, s.start, s.goal, f).status ==
        understory::Status::invalid_parameters);
  bad = s.cube;
  bad.time = std::numeric_limits<double>::infinity();
  CHECK(understory::fly(s.trunks, s.ground_height, {bad}, s.start, s.goal, f).status ==
        understory::Status::non_finite_input);
}

TEST_CASE("a moving box the camera never sees leaves the flight bit-identical", "[sim][moving]") {
  const FlightParams f = flight_params(2.0);
  const CrossingScenarioParams p = short_scenario(1.0, 2.0, 2);
  const CrossingScenario s = understory::make_crossing_scenario(p);
  MovingBox<double> behind;  // behind the start, moving away from it
  behind.position = Eigen::Vector3d(-10.0, 0.0, 0.0);
  behind.velocity = Eigen::Vector3d(-1.0, 0.0, 0.0);
  const FlightResult with =
      understory::fly(s.trunks, s.ground_height, {behind}, s.start, s.goal, f);
  const FlightResult without = understory::fly(s.trunks, s.ground_height, s.start, s.goal, f);
  CHECK(with.moving_hits == 0);
  CHECK(with.frames_seeing_moving == 0);
  CHECK(std::isnan(with.first_moving_seen_s));
  CHECK(with.min_moving_clearance_m > 9.0);
  CHECK(std::isinf(without.min_moving_clearance_m));
  REQUIRE(with.samples.size() == without.samples.size());
  for (std::size_t k = 0; k < with.samples.size(); ++k)
    REQUIRE(with.samples[k].state.position == without.samples[k].state.position);
  CHECK(with.metrics.success);
}

TEST_CASE("the baseline sees the cube and puts it in its static map", "[sim][moving]") {
  const FlightParams f = flight_params(2.0);
  for (std::uint64_t seed : {1u, 2u}) {
    const CrossingScenario s = timed_scenario(short_scenario(1.0, 2.0, seed), f);
    const FlightResult r = fly_scenario(s, f);
    const FlightResult without = understory::fly(s.trunks, s.ground_height, s.start, s.goal, f);
    INFO("seed " << seed << ": crossing x " << s.crossing_x_m << " at " << s.cube.time
                 << " s, first seen " << r.first_moving_seen_s << " s, " << r.frames_seeing_moving
                 << " frames, min cube clearance " << r.min_moving_clearance_m << " m, success "
                 << r.metrics.success);
    CHECK(r.status == understory::Status::success);
    // On the collision course the cube's bearing is atan(1 / 2) = 27 deg, inside the camera's
    // 43.5 deg half-FOV from the moment it is within range.
    CHECK(r.frames_seeing_moving > 10);
    CHECK(r.moving_hits > 100);
    CHECK(r.first_moving_seen_s < s.cube.time - 1.0);
    // The cube's points reached the planner: the flight leaves the straight line it flies
    // without the cube (exactly: y = z = 0). Sometimes only by a centimetre before the cube
    // reaches it (seed 2: the trail in the static map lies beside the line until the end).
    double max_lateral = 0.0;
    for (const auto& sample : r.samples)
      max_lateral = std::max(
          max_lateral, std::abs(sample.state.position.y()) + std::abs(sample.state.position.z()));
    double max_lateral_without = 0.0;
    for (const auto& sample : without.samples)
      max_lateral_without = std::max(max_lateral_without, std::abs(sample.state.position.y()) +
                                                              std::abs(sample.state.position.z()));
    CHECK(max_lateral_without < 1e-6);
    CHECK(max_lateral > 1e-3);
  }
}

TEST_CASE("the same moving-obstacle scenario flies the same flight", "[sim][moving]") {
  const FlightParams f = flight_params(2.0);
  const CrossingScenario s = timed_scenario(short_scenario(1.0, 2.0, 4), f);
  const FlightResult a = fly_scenario(s, f);
  const FlightResult b = fly_scenario(s, f);
  REQUIRE(a.samples.size() == b.samples.size());
  for (std::size_t k = 0; k < a.samples.size(); ++k)
    REQUIRE(a.samples[k].state.position == b.samples[k].state.position);
  CHECK(a.min_moving_clearance_m == b.min_moving_clearance_m);
  CHECK(a.moving_hits == b.moving_hits);
}

TEST_CASE("a predictive flight at 1 m/s obstacle, S_max 2 m/s avoids the cube", "[sim][moving]") {
  FlightParams f = flight_params(2.0);
  const CrossingScenario s = timed_scenario(short_scenario(1.0, 2.0, 1), f);
  f.moving_obstacle_mode = understory::MovingObstacleMode::predictive;
  const FlightResult r = fly_scenario(s, f);
  INFO("first seen " << r.first_moving_seen_s << " s, tracked replans " << r.tracked_replans
                     << ", min cube clearance " << r.min_moving_clearance_m << " m");
  CHECK(r.status == understory::Status::success);
  CHECK(r.frames_seeing_moving > 10);
  CHECK(r.tracked_replans > 10);
  CHECK_FALSE(r.crashed);
  CHECK(r.min_moving_clearance_m >= f.metrics.drone_radius_m);
  CHECK(r.metrics.success);
  // The track converges while the whole cube is in view (0.6-1.5 s after it is first seen; the
  // filter starts from a 3 m/s velocity sigma and takes about 0.6 s, 9 frames, to settle):
  // velocity within 0.15 m/s, centre within the half extent (the centroid of the visible faces
  // lies inside the cube, biased towards the camera). Later, when the cube reaches the edge of
  // the view, the centroid of its visible part drifts and so does the estimate (in this flight
  // to 0.76 m/s off after the drone has passed; docs/reproduction.md).
  int converged_records = 0;
  for (const auto& record : r.replan_log) {
    if (record.tracks == 0 || record.time_s < r.first_moving_seen_s + 0.6 ||
        record.time_s > r.first_moving_seen_s + 1.5)
      continue;
    ++converged_records;
    INFO("replan at " << record.time_s << " s");
    CHECK((record.track_velocity - s.cube.velocity).norm() < 0.15);
    CHECK((record.track_position - s.cube.position_at(record.time_s)).norm() < 0.25);
  }
  CHECK(converged_records >= 8);
  // Deterministic as the baseline.
  const FlightResult again = fly_scenario(s, f);
  REQUIRE(again.samples.size() == r.samples.size());
  for (std::size_t k = 0; k < r.samples.size(); ++k)
    REQUIRE(again.samples[k].state.position == r.samples[k].state.position);
}

TEST_CASE("the preconditioned back end crosses under the cube without touching the ground",
          "[sim][moving]") {
  // PlannerParams::precondition_back_end dodges the cube by going under it. While the map
  // window's floor (-1 m) lay above the ground (-1.5 m) the ground was never mapped and this
  // flight went down to z = -1.30 m at 5.49 s and crashed into it (ground_margin_m < 0, the
  // default); with the ground in the map (ground_margin_m = 0.5) it passes 1.5 m above it.
  FlightParams f = flight_params(2.0);
  f.planner.precondition_back_end = true;
  f.ground_margin_m = 0.5;
  const CrossingScenario s = timed_scenario(short_scenario(1.0, 2.0, 1), f);
  f.moving_obstacle_mode = understory::MovingObstacleMode::predictive;
  const FlightResult r = fly_scenario(s, f);
  INFO("min clearance to trunks and ground " << r.metrics.min_clearance_m << " m, to the cube "
                                             << r.min_moving_clearance_m << " m");
  CHECK_FALSE(r.crashed);
  CHECK(r.metrics.success);
  CHECK(r.metrics.min_clearance_m >= f.metrics.drone_radius_m);
  CHECK(r.min_moving_clearance_m >= f.metrics.drone_radius_m);
}
