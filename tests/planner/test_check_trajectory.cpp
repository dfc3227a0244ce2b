#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

#include "understory/planner/check_trajectory.hpp"

using understory::check_trajectory;
using understory::TrajectoryCheckParams;
using understory::UniformBSpline;

namespace {

// One vertical trunk of radius 0.15 m at (3, y0).
struct OneTrunk {
  double y0 = 0.0;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    const Eigen::Vector2d r = p.head<2>() - Eigen::Vector2d(3.0, y0);
    if (g) *g << r.normalized(), 0.0;
    return r.norm() - 0.15;
  }
};

// A straight line along x from 0 to `length` m at constant speed `length / (n - 3) / dt`.
UniformBSpline<double, 3> straight_line(double length, int n, double dt) {
  Eigen::Matrix3Xd q(3, n);
  for (int i = 0; i < n; ++i) q.col(i) << length * (i - 1) / (n - 3), 0.0, 0.0;
  return UniformBSpline<double, 3>(q, dt);
}

}  // namespace

TEST_CASE("check_trajectory passes a clear line and fails one through a trunk") {
  const UniformBSpline<double, 3> line = straight_line(6.0, 13, 0.3);  // 6 m in 3 s, 2 m/s
  TrajectoryCheckParams params;
  const auto clear = check_trajectory(OneTrunk{1.0}, line, params);
  CHECK(clear.passed());
  CHECK(clear.min_clearance == Approx(0.85).margin(1e-4));  // samples 2 cm apart
  CHECK(clear.max_speed == Approx(2.0).epsilon(1e-9));
  CHECK(clear.samples > 300);
  const auto hit = check_trajectory(OneTrunk{0.0}, line, params);
  CHECK_FALSE(hit.passed());
  CHECK_FALSE(hit.collision_free);
  CHECK(hit.min_clearance < 0.0);
  // Where: the sample of least certified clearance, at the trunk's axis x = 3 m (t = 1.5 s),
  // to within a sample (3 s / 301 samples); the clear line's worst is its nearest approach too.
  CHECK(hit.worst_time == Approx(1.5).margin(0.011));
  CHECK(line.position(hit.worst_time).x() == Approx(3.0).margin(0.021));
  CHECK(clear.worst_time == Approx(1.5).margin(0.011));
  // Limits: a lower v_max fails the limits, not the clearance.
  params.v_max = 1.5;
  const auto fast = check_trajectory(OneTrunk{1.0}, line, params);
  CHECK(fast.collision_free);
  CHECK_FALSE(fast.within_limits);
  CHECK_FALSE(fast.passed());
}

TEST_CASE("check_trajectory certifies between samples: a coarse step fails a near pass") {
  // Passes the trunk at 0.25 m from its surface; the drone radius is 0.2 m. With 0.5 s
  // between samples the margin (h/2)|v| = 0.5 m cannot certify it, with 10 ms it can.
  const UniformBSpline<double, 3> line = straight_line(6.0, 13, 0.3);
  TrajectoryCheckParams params;
  const auto fine = check_trajectory(OneTrunk{0.4}, line, params);
  CHECK(fine.passed());
  params.check_step = 0.5;
  const auto coarse = check_trajectory(OneTrunk{0.4}, line, params);
  CHECK_FALSE(coarse.collision_free);
  CHECK(coarse.certified_clearance < params.drone_radius);
}

TEST_CASE("check_trajectory refuses what it cannot check instead of passing it") {
  const UniformBSpline<double, 3> line = straight_line(6.0, 13, 0.3);
  TrajectoryCheckParams params;
  params.check_step = 1e-300;  // 3e300 samples: must not overflow into "no sample"
  const auto tiny = check_trajectory(OneTrunk{0.0}, line, params);
  CHECK(tiny.sample_limit_exceeded);
  CHECK_FALSE(tiny.passed());
  CHECK(tiny.samples == 0);
  params.check_step = std::numeric_limits<double>::quiet_NaN();
  CHECK(check_trajectory(OneTrunk{1.0}, line, params).invalid_input);
  params = TrajectoryCheckParams{};
  CHECK(check_trajectory(OneTrunk{1.0}, UniformBSpline<double, 3>(), params).invalid_input);
  struct NanField {
    double operator()(const Eigen::Vector3d&, Eigen::Vector3d* g) const {
      if (g) g->setZero();
      return std::numeric_limits<double>::quiet_NaN();
    }
  };
  const auto nan = check_trajectory(NanField{}, line, params);
  CHECK(nan.non_finite);
  CHECK_FALSE(nan.passed());
}

TEST_CASE("check_trajectory checks only its time window [t_begin, t_end]") {
  // 6 m in 3 s along x; the trunk at x = 3 (t = 1.5 s) blocks the line.
  const UniformBSpline<double, 3> line = straight_line(6.0, 13, 0.3);
  TrajectoryCheckParams params;
  REQUIRE_FALSE(check_trajectory(OneTrunk{0.0}, line, params).passed());
  params.t_begin = 2.0;  // the part still ahead after the trunk: x in [4, 6]
  const auto ahead = check_trajectory(OneTrunk{0.0}, line, params);
  CHECK(ahead.passed());
  CHECK(ahead.min_clearance == Approx(0.85).margin(1e-9));  // at x = 4 exactly (first sample)
  CHECK(ahead.samples == 102);
  params.t_begin = 0.0;
  params.t_end = 1.0;  // before the trunk: x in [0, 2]
  CHECK(check_trajectory(OneTrunk{0.0}, line, params).passed());
  params.t_end = 1.5;  // up to the trunk's centre
  CHECK_FALSE(check_trajectory(OneTrunk{0.0}, line, params).passed());
  // Past the end: the end point, where the trajectory holds, is what is left to check.
  params.t_begin = 10.0;
  params.t_end = 20.0;
  const auto after = check_trajectory(OneTrunk{0.0}, line, params);
  CHECK(after.passed());
  CHECK(after.min_clearance == Approx(2.85).margin(1e-9));
  params.t_end = 5.0;  // inverted window
  CHECK(check_trajectory(OneTrunk{0.0}, line, params).invalid_input);
  params.t_end = std::numeric_limits<double>::quiet_NaN();
  CHECK(check_trajectory(OneTrunk{0.0}, line, params).invalid_input);
}

TEST_CASE("check_trajectory's maximum acceleration is exact over a window") {
  // Accelerate from rest (q0 = q1 = q2) then cruise: |a| is nonzero only near the start.
  Eigen::Matrix3Xd q(3, 10);
  const double x[10] = {0.0, 0.0, 0.0, 0.1, 0.4,
                        0.9, 1.4, 1.9, 2.4, 2.9};  // peak |a| at t = 1, 1.5 s
  for (int i = 0; i < 10; ++i) q.col(i) << x[i], 0, 0;
  const UniformBSpline<double, 3> s(q, 0.5);
  TrajectoryCheckParams params;
  params.a_max = 100.0;
  params.v_max = 100.0;
  const auto all = check_trajectory(OneTrunk{5.0}, s, params);
  double brute_all = 0.0, brute_tail = 0.0;
  for (int k = 0; k <= 35000; ++k) {
    const double t = 3.5 * k / 35000;
    brute_all = std::max(brute_all, s.acceleration(t).norm());
    if (t >= 1.8) brute_tail = std::max(brute_tail, s.acceleration(t).norm());
  }
  CHECK(all.max_acceleration == Approx(brute_all).epsilon(1e-9));
  params.t_begin = 1.8;  // between knots: the window's end value counts, earlier knots do not
  const auto tail = check_trajectory(OneTrunk{5.0}, s, params);
  CHECK(tail.max_acceleration == Approx(brute_tail).epsilon(1e-6));
  CHECK(tail.max_acceleration < all.max_acceleration);
}

TEST_CASE("check_trajectory without evaluating certified samples: the same verdict and queries",
          "[planner][check]") {
  // evaluate_all_samples = false skips the samples a bound on the speed certifies from the
  // last queried one. The samples it queries are those of the full check (a sample the speed
  // bound certifies is one the exact bound certifies too), so the verdict, the query count and
  // a failing check's certified clearance are the same; the other clearances are lower bounds.
  struct Counting {
    OneTrunk trunk;
    mutable int queries = 0;
    double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
      ++queries;
      return trunk(p, g);
    }
  };
  Eigen::Matrix3Xd q(3, 14);
  for (int i = 0; i < 14; ++i) q.col(i) << 0.5 * i, 0.3 * std::sin(0.7 * i), 0.02 * i * i;
  const UniformBSpline<double, 3> spline(q, 0.25);  // ~2 m/s, curved, past x = 3
  int passes = 0, failures = 0, skipped = 0;
  for (const double y0 : {2.0, 0.9, 0.6, 0.45, 0.35, 0.3, 0.1, -0.2}) {
    for (const double t_begin : {0.0, 0.37}) {
      INFO("trunk at y " << y0 << ", window from " << t_begin << " s");
      TrajectoryCheckParams params;
      params.v_max = params.a_max = 100.0;
      params.lipschitz = 1.0;
      params.check_step = 0.02;
      params.t_begin = t_begin;
      Counting all{OneTrunk{y0}}, bounded{OneTrunk{y0}};
      const auto a = check_trajectory(all, spline, params);
      params.evaluate_all_samples = false;
      const auto b = check_trajectory(bounded, spline, params);
      CHECK(a.passed() == b.passed());
      CHECK(a.collision_free == b.collision_free);
      CHECK(a.within_limits == b.within_limits);
      CHECK(a.samples == b.samples);
      CHECK(all.queries == bounded.queries);
      CHECK(a.max_acceleration == b.max_acceleration);
      CHECK(b.max_speed <= a.max_speed);
      CHECK(b.min_clearance <= a.min_clearance);
      CHECK(b.certified_clearance <= a.certified_clearance);
      if (!a.collision_free) {
        CHECK(b.certified_clearance == a.certified_clearance);
        CHECK(b.worst_time == a.worst_time);
      }
      passes += a.passed();
      failures += !a.passed();
      skipped += b.max_speed < a.max_speed || b.min_clearance < a.min_clearance;
      // A speed limit below the speed bound needs every speed: nothing is skipped.
      params.v_max = 0.5 * a.max_speed;
      const auto c = check_trajectory(OneTrunk{y0}, spline, params);
      params.evaluate_all_samples = true;
      const auto d = check_trajectory(OneTrunk{y0}, spline, params);
      CHECK_FALSE(c.within_limits);
      CHECK(c.max_speed == d.max_speed);
      CHECK(c.min_clearance == d.min_clearance);
      CHECK(c.certified_clearance == d.certified_clearance);
    }
  }
  CHECK(passes >= 4);
  CHECK(failures >= 4);
  CHECK(skipped >= 4);  // the bound did skip samples
}
