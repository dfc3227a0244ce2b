#pragma once
// The moving-obstacle scenario of paper 4.5 (issue 9): a straight flight along +x with a cube
// crossing the straight line perpendicular to it (along y), timed to hit a drone that flies
// the straight line at its cruise speed.
//
// Timing: the ideal straight-line flight accelerates at a_max to the cruise speed S and then
// cruises, so it reaches x (>= S^2 / (2 a_max)) at t_arrive(x) = S / (2 a_max) + x / S. The
// cube's centre crosses y = 0 at t_cross = t_arrive(x_c) + offset. With h the cube's half
// extent, the drone's centre (x = S tau around x_c) and the cube's (y = v (tau - offset)) are
// both within h of the crossing point for some tau iff |offset| <= h / S + h / v, so drawing
// offset in [-1, 1] (h / S + h / v) puts every seed on a collision course with the ideal
// flight: its centre passes through the cube. What a seed draws, in this order: the crossing
// x_c, the offset fraction, the side the cube comes from.
//
// On a collision course the cube's bearing from the drone is constant, atan(v / S) off the
// flight direction: for v / S > tan(h_fov / 2) (0.95 for the D435's 87 deg) the cube stays
// outside the camera's view until the drone turns. docs/reproduction.md discusses what that
// does to the table.

#include <cmath>
#include <cstdint>
#include <optional>
#include <random>
#include <vector>

#include "understory/core/status.hpp"
#include "understory/field/trunk.hpp"
#include "understory/sim/forest.hpp"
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
  double crossing_x_m = 0.0;    ///< where the cube crosses the line (m)
  double arrival_time_s = 0.0;  ///< t_arrive(crossing_x_m) of the ideal flight (s)
  double offset_s = 0.0;        ///< t_cross - t_arrive (s)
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

/// The scenario of one seed (deterministic: std::mt19937_64 and forest.hpp's uniform_real).
inline CrossingScenario make_crossing_scenario(const CrossingScenarioParams& p) {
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

}  // namespace understory
