#pragma once
// The moving-obstacle scenario of paper 4.5 (issue 9): a straight flight along +x with a cube
// crossing the straight line perpendicular to it (along y), timed to hit a drone that flies
// the straight line at its cruise speed.
//
// Timing: t_arrive(x_c) is the time at which the drone, flying without the cube, reaches the
// crossing point. Given a reference flight (the same flight without the cube: in the open
// world that is the straight line at cruise speed, fly_without_cube below), it is read off
// that flight (linear interpolation between its samples); without one, the ideal profile
// (accelerate at a_max to S, then cruise) gives t_arrive(x) = S / (2 a_max) + x / S for
// x >= S^2 / (2 a_max). Our planner starts later than the ideal profile (the reference
// reaches x = 10 m 0.4, 1.1 and 2.7 s later at S = 1, 2, 3 m/s), so the bench uses the
// reference. The cube's centre crosses y = 0 at t_cross = t_arrive(x_c) + offset. With h the
// cube's half extent and the drone at cruise speed S near x_c, the drone's centre
// (x = S tau) and the cube's (y = v (tau - offset)) are both within h of the crossing point for
// some tau iff |offset| <= h / S + h / v, so drawing offset in [-1, 1] (h / S + h / v) puts
// every seed on a collision course with the reference: its centre passes through the cube.
// What a seed draws, in this order: the crossing x_c, the offset fraction, the side the cube
// comes from.
//
// On a collision course the cube's bearing from the drone is constant, atan(v / S) off the
// flight direction: for v / S > tan(h_fov / 2) (0.95 for the D435's 87 deg) the cube stays
// outside the camera's view until the drone turns. docs/reproduction.md discusses what that
// does to the table.

#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <vector>

#include "understory/core/status.hpp"
#include "understory/field/trunk.hpp"
#include "understory/sim/flight.hpp"
#include "understory/sim/forest.hpp"
#include "understory/sim/metrics.hpp"
#include "understory/sim/moving_box.hpp"

namespace understory {

/// Which static world the crossing happens in.
enum class CrossingWorld {
  open,    ///< ground plane only: every failure is the moving obstacle's
  sparse,  ///< ForestParams::sparse() trunks around the line (same seed)
};

struct CrossingScenarioParams {
  CrossingWorld world = CrossingWorld::open;
  double length_m = 25.0;            ///< start (0,0,0), goal (length, 0, 0) (m)
  double cube_size_m = 0.5;          ///< edge of the cube (m), paper 4.5
  double obstacle_speed = 1.0;       ///< m/s, along +y or -y
  double cruise_speed = 2.0;         ///< the drone's S_max (m/s)
  double a_max = 2.0;                ///< the ramp of the ideal flight (m/s^2), paper Table 1
  double crossing_min_m = 10.0;      ///< x of the crossing point, drawn in [min, max] (m)
  double crossing_max_m = 16.0;      ///< m
  double offset_fraction_max = 1.0;  ///< offset drawn in +-this x (h / S + h / v)
  std::optional<double> ground_height = -1.5;  ///< m, as the forest presets
  std::uint64_t seed = 1;
};

struct CrossingScenario {
  Status status = Status::success;  ///< invalid_parameters / non_finite_input for bad params
  Eigen::Vector3d start = Eigen::Vector3d::Zero();
  Eigen::Vector3d goal = Eigen::Vector3d::Zero();
  std::vector<Trunk<double>> trunks;
  std::optional<double> ground_height;
  MovingBox<double> cube;
  double crossing_x_m = 0.0;        ///< where the cube crosses the line (m)
  double arrival_time_s = 0.0;      ///< t_arrive(crossing_x_m) of the ideal flight (s)
  double offset_s = 0.0;            ///< t_cross - t_arrive (s)
  bool timed_by_reference = false;  ///< t_arrive from the reference flight (else ideal)
};

/// invalid_parameters or non_finite_input when the scenario cannot be built as asked.
inline Status validate(const CrossingScenarioParams& p) {
  if (!std::isfinite(p.length_m) || !std::isfinite(p.cube_size_m) ||
      !std::isfinite(p.obstacle_speed) || !std::isfinite(p.cruise_speed) ||
      !std::isfinite(p.a_max) || !std::isfinite(p.crossing_min_m) ||
      !std::isfinite(p.crossing_max_m) || !std::isfinite(p.offset_fraction_max) ||
      (p.ground_height && !std::isfinite(*p.ground_height))) {
    return Status::non_finite_input;
  }
  const double ramp = p.cruise_speed * p.cruise_speed / (2.0 * p.a_max);
  if (!(p.cube_size_m > 0) || !(p.obstacle_speed > 0) || !(p.cruise_speed > 0) || !(p.a_max > 0) ||
      !(p.crossing_min_m >= ramp) || !(p.crossing_max_m >= p.crossing_min_m) ||
      !(p.length_m > p.crossing_max_m) || !(p.offset_fraction_max >= 0)) {
    return Status::invalid_parameters;
  }
  return Status::success;
}

/// t_arrive(x) of the file comment (s): the ideal flight's time at distance x >= S^2/(2 a).
inline double ideal_arrival_time(double x_m, double cruise_speed, double a_max) {
  return cruise_speed / (2.0 * a_max) + x_m / cruise_speed;
}

/// First time (s) at which the samples reach x >= x_m, interpolated linearly in x between the
/// two samples around it; NaN if they never do.
inline double time_reaching_x(const std::vector<FlightSample>& samples, double x_m) {
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const double x1 = samples[i].state.position.x();
    if (x1 < x_m) continue;
    if (i == 0) return samples[0].time_s;
    const double x0 = samples[i - 1].state.position.x();
    const double t0 = samples[i - 1].time_s, t1 = samples[i].time_s;
    return x1 > x0 ? t0 + (t1 - t0) * (x_m - x0) / (x1 - x0) : t1;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

/// The scenario of one seed (deterministic: std::mt19937_64 and forest.hpp's uniform_real).
/// `reference`: the samples of the flight without the cube (file comment); when null, or
/// when it never reaches the crossing point, the ideal profile times the crossing.
inline CrossingScenario make_crossing_scenario(
    const CrossingScenarioParams& p, const std::vector<FlightSample>* reference = nullptr) {
  CrossingScenario s;
  s.status = validate(p);
  if (s.status != Status::success) return s;
  s.start = Eigen::Vector3d::Zero();
  s.goal = Eigen::Vector3d(p.length_m, 0.0, 0.0);
  s.ground_height = p.ground_height;

  std::mt19937_64 rng(p.seed);
  // One statement per draw (argument evaluation order is unspecified).
  s.crossing_x_m = uniform_real(rng, p.crossing_min_m, p.crossing_max_m);
  const double fraction = uniform_real(rng, -p.offset_fraction_max, p.offset_fraction_max);
  const double side = uniform_unit(rng) < 0.5 ? -1.0 : 1.0;  // +1: the cube moves along +y
  const double h = 0.5 * p.cube_size_m;
  s.offset_s = fraction * (h / p.cruise_speed + h / p.obstacle_speed);
  s.arrival_time_s = ideal_arrival_time(s.crossing_x_m, p.cruise_speed, p.a_max);
  if (reference) {
    const double t = time_reaching_x(*reference, s.crossing_x_m);
    if (std::isfinite(t)) {
      s.arrival_time_s = t;
      s.timed_by_reference = true;
    }
  }
  const double t_cross = s.arrival_time_s + s.offset_s;
  s.cube.half_extents = Eigen::Vector3d::Constant(h);
  s.cube.velocity = Eigen::Vector3d(0.0, side * p.obstacle_speed, 0.0);
  s.cube.time = t_cross;
  s.cube.position = Eigen::Vector3d(s.crossing_x_m, 0.0, 0.0);

  if (p.world == CrossingWorld::sparse) {
    ForestParams forest = ForestParams::sparse();
    forest.seed = p.seed;
    forest.ground_height = p.ground_height;
    forest.region_min = Eigen::Vector2d(-5.0, -10.0);
    forest.region_max = Eigen::Vector2d(p.length_m + 5.0, 10.0);
    s.trunks = generate_forest(forest, s.start, s.goal);
  }
  return s;
}

/// The reference flight of a scenario: its start, goal and static world flown without the cube
/// (the static world does not depend on the timing, so any seed's scenario gives it).
inline FlightResult fly_without_cube(const CrossingScenarioParams& p, const FlightParams& flight) {
  const CrossingScenario s = make_crossing_scenario(p);
  if (s.status != Status::success) {
    FlightResult r;
    r.status = s.status;
    return r;
  }
  return fly(s.trunks, s.ground_height, s.start, s.goal, flight);
}

}  // namespace understory
