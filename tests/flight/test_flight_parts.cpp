#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <sstream>

#include "understory/field/cylinder_forest.hpp"
#include "understory/flight/setpoint.hpp"
#include "understory/flight/stop_trajectory.hpp"
#include "understory/flight/timed_trajectory.hpp"
#include "understory/flight/trajectory_io.hpp"
#include "understory/flight/yaw.hpp"

using namespace understory;

namespace {

struct OpenSpace {
  double operator()(const Eigen::Vector3d&, Eigen::Vector3d* g) const {
    if (g) g->setZero();
    return 100.0;
  }
};

CylinderForest<double> one_trunk(double x, double y) {
  Trunk<double> t;
  t.center = Eigen::Vector2d(x, y);
  t.radius = 0.15;
  t.base = -5.0;
  t.top = 20.0;
  return CylinderForest<double>({t});
}

// A free-end spline along x at `speed` (m/s), `n` control points, spacing dt.
UniformBSpline<double, 3> cruise(double speed, int n, double dt) {
  Eigen::Matrix3Xd q(3, n);
  for (int i = 0; i < n; ++i) q.col(i) << speed * dt * (i - 1), 0.0, 1.0;
  return UniformBSpline<double, 3>(q, dt);
}

}  // namespace

TEST_CASE("past its end a TimedTrajectory holds its final position at rest", "[flight]") {
  const TimedTrajectory t{cruise(1.0, 8, 0.3), 5.0};  // 1.5 s at 1 m/s from t = 5 s
  REQUIRE(t.end_time() == Approx(6.5));
  const Kinematics mid = t.at(5.75);
  CHECK(mid.velocity.x() == Approx(1.0));
  const Kinematics after = t.at(7.0);
  CHECK(after.position.isApprox(t.spline.position(t.spline.duration())));
  CHECK(after.velocity.norm() == 0.0);
  CHECK(after.acceleration.norm() == 0.0);
  CHECK(after.jerk.norm() == 0.0);
  // UniformBSpline itself clamps its derivatives (documented): the end velocity stays.
  CHECK(t.spline.velocity(10.0).x() == Approx(1.0));
  // Before its start: the start state.
  CHECK(t.at(0.0).velocity.x() == Approx(1.0));
  CHECK(std::isnan(TimedTrajectory{}.at(1.0).position.x()));
}

TEST_CASE("a stop leaves its state exactly, brakes along the path and ends at rest",
          "[flight][stop]") {
  const StopParams params;
  TrajectoryCheckParams check;
  State<double> start;
  start.position << 1.0, 2.0, 3.0;
  start.velocity << 3.0, 0.0, 0.0;
  start.acceleration << 1.5, 0.5, 0.0;  // speeding up and turning when the stop begins
  const StopResult s = make_stop_trajectory(OpenSpace{}, start, nullptr, 4.0, params, check);
  INFO(s.message);
  REQUIRE(s.status == Status::success);
  const Kinematics k0 = s.trajectory.at(4.0);
  CHECK((k0.position - start.position).norm() < 1e-12);
  CHECK((k0.velocity - start.velocity).norm() < 1e-12);
  CHECK((k0.acceleration - start.acceleration).norm() < 1e-12);
  const double end = s.trajectory.end_time();
  CHECK(s.trajectory.spline.velocity(s.trajectory.spline.duration()).norm() < 1e-12);
  CHECK(s.trajectory.spline.acceleration(s.trajectory.spline.duration()).norm() < 1e-12);
  const double distance = (s.trajectory.at(end).position - start.position).norm();
  // v^2 / (2 D) = 2.25 m at 2 m/s^2; the start acceleration and the jerk-limited ramp
  // (1.5 -> -2 m/s^2 at 50 m/s^3) carry it a little further.
  CHECK(distance > 2.25);
  CHECK(distance < 2.25 + 3.0 * 0.07 + 0.2);
  CHECK(s.check.max_acceleration <= params.max_acceleration * 1.05);
  CHECK(end - 4.0 < 3.0 / params.min_deceleration);
  // Never reverses: the velocity stays in the start's half-space until rest.
  for (double t = 4.0; t <= end; t += 0.005)
    CHECK(s.trajectory.at(t).velocity.dot(start.velocity) >= -1e-9);
}

TEST_CASE("a stop follows a curved trajectory and is refused where it would collide",
          "[flight][stop]") {
  // A quarter circle of radius 3 m flown at 2 m/s.
  const int n = 30;
  const double dt = 0.1;
  Eigen::Matrix3Xd q(3, n);
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 / 3.0 * dt * (i - 1);
    q.col(i) << 3.0 * std::sin(a), 3.0 * (1.0 - std::cos(a)), 1.0;
  }
  const TimedTrajectory arc{UniformBSpline<double, 3>(q, dt), 0.0};
  const State<double> branch = arc.state_at(0.5);
  const StopResult s =
      make_stop_trajectory(OpenSpace{}, branch, &arc, 0.5, StopParams{}, TrajectoryCheckParams{});
  REQUIRE(s.status == Status::success);
  for (double t = 0.5; t <= s.trajectory.end_time(); t += 0.01) {
    const Eigen::Vector3d p = s.trajectory.at(t).position;
    const double off = std::abs(Eigen::Vector2d(p.x(), p.y() - 3.0).norm() - 3.0);
    CHECK(off < 0.05);  // within 5 cm of the circle
  }
  // A trunk 0.6 m ahead on the path: no stop from 2 m/s fits before it.
  const Eigen::Vector3d ahead = arc.at(0.8).position;
  const StopResult blocked = make_stop_trajectory(one_trunk(ahead.x(), ahead.y()), branch, &arc,
                                                  0.5, StopParams{}, TrajectoryCheckParams{});
  CHECK(blocked.status == Status::unsafe_after_retries);
  CHECK_FALSE(blocked);
  CHECK(blocked.trajectory.valid());  // still returned, to brake with
  // Bad parameters are named.
  StopParams bad;
  bad.deceleration = 10.0;  // above max_deceleration
  CHECK(make_stop_trajectory(OpenSpace{}, branch, &arc, 0.5, bad, TrajectoryCheckParams{}).status ==
        Status::invalid_parameters);
  bad = StopParams{};
  bad.repair_passes = -1;
  CHECK(make_stop_trajectory(OpenSpace{}, branch, &arc, 0.5, bad, TrajectoryCheckParams{}).status ==
        Status::invalid_parameters);
  bad = StopParams{};
  bad.repair_margin = std::nan("");
  const StopResult nan_margin =
      make_stop_trajectory(OpenSpace{}, branch, &arc, 0.5, bad, TrajectoryCheckParams{});
  CHECK(nan_margin.status == Status::non_finite_input);
  CHECK_FALSE(nan_margin.message.empty());
  State<double> nan_state = branch;
  nan_state.velocity.x() = std::nan("");
  CHECK(
      make_stop_trajectory(OpenSpace{}, nan_state, &arc, 0.5, StopParams{}, TrajectoryCheckParams{})
          .status == Status::non_finite_input);
}

TEST_CASE("a stop that would graze a trunk beside the path moves away from it", "[flight][stop]") {
  // 2 m/s along y = 0; a trunk beside the path 0.6 m ahead, its surface 0.18 m from the path:
  // braking along the path passes it inside the drone radius at every deceleration (it is
  // closer than the hardest stop's distance), a stop moved away along the gradient clears it.
  const TimedTrajectory line{cruise(2.0, 40, 0.1), 0.0};
  const State<double> start = line.state_at(0.5);
  const CylinderForest<double> beside = one_trunk(start.position.x() + 0.6, 0.33);
  StopParams plain;
  plain.repair_passes = 0;
  const StopResult along = make_stop_trajectory(beside, start, &line, 0.5, plain, {});
  CHECK(along.status == Status::unsafe_after_retries);
  const StopResult s = make_stop_trajectory(beside, start, &line, 0.5, StopParams{}, {});
  INFO(s.message);
  REQUIRE(s.status == Status::success);
  const Kinematics k0 = s.trajectory.at(0.5);
  CHECK((k0.position - start.position).norm() < 1e-12);
  CHECK((k0.velocity - start.velocity).norm() < 1e-12);
  CHECK((k0.acceleration - start.acceleration).norm() < 1e-12);
  const Kinematics end = s.trajectory.at(s.trajectory.end_time());
  CHECK(end.velocity.norm() == 0.0);
  CHECK(s.check.max_acceleration <= StopParams{}.max_acceleration * 1.05);
  for (double t = 0.5; t <= s.trajectory.end_time(); t += 0.005)
    CHECK(beside(s.trajectory.at(t).position, nullptr) >= 0.2);
}

TEST_CASE("from rest inside the drone radius the stop backs out along the gradient",
          "[flight][stop]") {
  State<double> rest;
  rest.position << 0.0, 0.0, 1.0;
  const CylinderForest<double> near = one_trunk(0.0, 0.25);  // surface 0.1 m away
  const StopResult s = make_stop_trajectory(near, rest, nullptr, 0.0, StopParams{}, {});
  // The start itself is inside the radius: no stop from it can be verified, but the one
  // returned to fly ends at rest at the radius plus repair_margin (0.25 m).
  CHECK(s.status == Status::unsafe_after_retries);
  REQUIRE(s.trajectory.valid());
  const Kinematics end = s.trajectory.at(s.trajectory.end_time());
  CHECK(end.velocity.norm() == 0.0);
  CHECK(near(end.position, nullptr) == Approx(0.25).margin(1e-3));
  CHECK(s.check.within_limits);
  CHECK((s.trajectory.at(0.0).position - rest.position).norm() < 1e-12);
  // It moves out: never closer than at the start, and (up to the fit's 1 mm rounding)
  // never back in by more than that once out.
  double most = 0.0;
  for (double t = 0.0; t <= s.trajectory.end_time(); t += 0.01) {
    const double d = near(s.trajectory.at(t).position, nullptr);
    CHECK(d >= 0.1 - 1e-9);
    CHECK(d >= most - 1e-3);
    most = std::max(most, d);
  }
  StopParams plain;
  plain.repair_passes = 0;
  const StopResult held = make_stop_trajectory(near, rest, nullptr, 0.0, plain, {});
  CHECK(near(held.trajectory.at(held.trajectory.end_time()).position, nullptr) ==
        Approx(0.1).margin(1e-9));
}

TEST_CASE("the stop's banded fit is fit_bspline's least-squares fit", "[flight][stop]") {
  // detail::fit_stop solves the normal equations of fit_bspline's stop-end rows by a banded
  // Cholesky factorisation instead of its sparse QR: the same control points up to rounding.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  detail::StopBuffers buffers;
  for (int trial = 0; trial < 60; ++trial) {
    const int m = 4 + (trial / 2) % 30;  // pairs of fits with as many targets: the cached factor
    State<double> s;
    s.position = Eigen::Vector3d(u(rng), u(rng), u(rng));
    s.velocity = 3.0 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    s.acceleration = 2.0 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    std::vector<Eigen::Vector3d> points(static_cast<std::size_t>(m));
    for (int k = 0; k < m; ++k)
      points[static_cast<std::size_t>(k)] = s.position + 0.2 * k * Eigen::Vector3d(1, 0.3, 0) +
                                            0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    const FitResult<double> qr = fit_bspline(points, s, 0.1, EndCondition::stop);
    Status status;
    const TimedTrajectory banded = detail::fit_stop(points, s, 0.1, 2.0, status, buffers);
    REQUIRE(qr.status == Status::success);
    REQUIRE(status == Status::success);
    CHECK(banded.start_time == 2.0);
    CHECK((qr.spline.control_points() - banded.spline.control_points()).cwiseAbs().maxCoeff() <
          1e-9);
    // The factor of the normal matrix is reused for as many targets: bit for bit the fit
    // with fresh buffers (which factorises again).
    detail::StopBuffers fresh;
    Status fresh_status;
    const TimedTrajectory again = detail::fit_stop(points, s, 0.1, 2.0, fresh_status, fresh);
    REQUIRE(fresh_status == Status::success);
    CHECK(again.spline.control_points() == banded.spline.control_points());
  }
}

TEST_CASE("the braking profile switches exactly and ends at rest with zero acceleration",
          "[flight][stop]") {
  // 3.757 m/s while speeding up at 1.006 m/s^2, braking at 3.864 m/s^2 with jerk 50 m/s^3:
  // jerk -J to -D, then -D, then +J from the speed D^2 / (2 J) on, so that the acceleration
  // and the speed reach 0 together. The old per-5 ms integration switched up to a step late
  // and came to rest 22 ms early with -1.36 m/s^2 left.
  const double v0 = 3.757, a0 = 1.006, D = 3.864, J = 50.0;
  const double t1 = (a0 + D) / J;
  const double v1 = v0 + a0 * t1 - J * t1 * t1 / 2.0;
  const double s1 = v0 * t1 + a0 * t1 * t1 / 2.0 - J * t1 * t1 * t1 / 6.0;
  const double v2 = D * D / (2.0 * J), t2 = t1 + (v1 - v2) / D;
  const double s2 = s1 + (v1 * v1 - v2 * v2) / (2.0 * D);
  const double t3 = t2 + D / J;
  const double s3 = s2 + v2 * (D / J) - D * (D / J) * (D / J) / 2.0 + J * std::pow(D / J, 3) / 6.0;
  const detail::BrakingProfile p(v0, a0, D, J);
  CHECK(p.duration() == Approx(t3).epsilon(1e-12));
  CHECK(p.at(t1) == Approx(s1).epsilon(1e-12));
  CHECK(p.at(t2) == Approx(s2).epsilon(1e-12));
  CHECK(p.at(t3) == Approx(s3).epsilon(1e-12));
  CHECK(p.at(t3 + 1.0) == p.at(t3));
  // Speed and acceleration by central differences: within [0, v0 + a0^2 / 2J], the
  // acceleration within [-D, a0], both continuous, and both ~0 just before rest.
  const double e = 1e-5;
  double a_prev = a0;
  for (double t = e; t < t3 - e; t += 0.001) {
    const double v = (p.at(t + e) - p.at(t - e)) / (2.0 * e);
    const double a = (p.at(t + e) - 2.0 * p.at(t) + p.at(t - e)) / (e * e);
    CHECK(v >= -1e-6);
    CHECK(v <= v0 + a0 * a0 / (2.0 * J) + 1e-6);
    CHECK(a >= -D - 1e-3);
    CHECK(std::abs(a - a_prev) <= J * 0.001 + 2e-3);  // jerk-limited: no step
    a_prev = a;
  }
  const double tl = t3 - 2e-3;
  CHECK((p.at(tl + e) - p.at(tl - e)) / (2.0 * e) < J * 2e-3 * 2e-3);  // v ~ J t^2 / 2
  CHECK(std::abs((p.at(tl + e) - 2.0 * p.at(tl) + p.at(tl - e)) / (e * e)) < J * 2e-3 + 1e-2);
  // Slow: the ramp back begins while the acceleration is still on its way down (no -D phase);
  // braking harder than D already is taken as D; at rest there is no profile.
  const detail::BrakingProfile slow(0.05, 0.0, 5.0, 50.0);
  CHECK(slow.duration() > 0.0);
  CHECK(slow.duration() < 2.0 * std::sqrt(2.0 * 0.05 / 50.0) + 1e-9);
  const detail::BrakingProfile hard(2.0, -8.0, 4.0, 50.0);
  CHECK(hard.duration() == Approx(2.0 / 4.0 + 4.0 / (2.0 * 50.0)).epsilon(1e-9));
  CHECK(detail::BrakingProfile(0.0, 0.0, 2.0, 50.0).duration() == 0.0);
  CHECK(detail::BrakingProfile(0.0, 0.0, 2.0, 50.0).at(1.0) == 0.0);
}

TEST_CASE("a stop along a stop that overshoots its rest point goes on forwards", "[flight][stop]") {
  // A short hard stop along x from 2 m/s whose end overshoots by 1 cm and comes back (as a
  // stop's fit does); a softer stop from its start needs more room than it has. The path
  // used to continue along its last chord, backwards: the stop then braked through its own
  // start to x = -0.25 m with |a| 35 m/s^2.
  const double xs[8] = {-0.2, 0.0, 0.2, 0.34, 0.40, 0.39, 0.39, 0.39};
  Eigen::Matrix3Xd q(3, 8);
  for (int i = 0; i < 8; ++i) q.col(i) << xs[i], 0.0, 1.0;
  const TimedTrajectory along{UniformBSpline<double, 3>(q, 0.1), 0.0};
  REQUIRE(along.at(along.end_time() - 0.05).velocity.x() < 0.0);  // it does turn back
  const State<double> start = along.at(0.0).state();
  const StopResult s =
      make_stop_trajectory(OpenSpace{}, start, &along, 0.0, StopParams{}, TrajectoryCheckParams{});
  INFO(s.message);
  CHECK(s.status == Status::success);
  CHECK(s.check.max_acceleration <= StopParams{}.max_acceleration);
  for (double t = 0.0; t <= s.trajectory.end_time(); t += 0.005)
    CHECK(s.trajectory.at(t).velocity.dot(start.velocity) >= -1e-9);
  // v^2 / (2 D) = 1 m at 2 m/s^2, along +x.
  CHECK(s.trajectory.at(s.trajectory.end_time()).position.x() > 0.9);
}

TEST_CASE("a stop from rest holds the position", "[flight][stop]") {
  State<double> rest;
  rest.position << 2.0, -1.0, 1.5;
  const StopResult s =
      make_stop_trajectory(OpenSpace{}, rest, nullptr, 0.0, StopParams{}, TrajectoryCheckParams{});
  REQUIRE(s);
  for (double t = 0.0; t <= 1.0; t += 0.01)
    CHECK((s.trajectory.at(t).position - rest.position).norm() < 1e-12);
}

TEST_CASE("wrap_angle maps into (-pi, pi]", "[flight][yaw]") {
  CHECK(wrap_angle(0.0) == 0.0);
  CHECK(wrap_angle(M_PI) == Approx(M_PI));
  CHECK(wrap_angle(-M_PI) == Approx(M_PI));
  CHECK(wrap_angle(3.0 * M_PI / 2.0) == Approx(-M_PI / 2.0));
  CHECK(wrap_angle(-7.0) == Approx(-7.0 + 2.0 * M_PI));
  CHECK(wrap_angle(1e6) > -M_PI);
  CHECK(wrap_angle(1e6) <= M_PI);
}

TEST_CASE("the yaw filter turns the short way round within its rate and acceleration limits",
          "[flight][yaw]") {
  YawParams p;
  YawFilter f(p);
  f.reset(3.0);  // just left of +pi; the target -3.0 is 0.28 rad away across the wrap
  const Eigen::Vector3d v(std::cos(-3.0), std::sin(-3.0), 0.0);
  const double dt = 0.01;
  double previous_rate = 0.0, previous_yaw = f.yaw();
  bool reached = false;
  for (int k = 0; k < 300; ++k) {
    f.step(Eigen::Vector3d::Zero(), v, dt);
    CHECK(std::abs(f.yaw_rate()) <= p.max_rate);
    CHECK(std::abs(f.yaw_rate() - previous_rate) <= p.max_acceleration * dt + 1e-12);
    CHECK(std::abs(wrap_angle(f.yaw() - previous_yaw)) <= p.max_rate * dt + 1e-12);
    if (k < 5) CHECK(f.yaw_rate() > 0.0);  // counter-clockwise through pi, not back through 0
    previous_rate = f.yaw_rate();
    previous_yaw = f.yaw();
    if (std::abs(wrap_angle(f.yaw() + 3.0)) < 1e-3 && std::abs(f.yaw_rate()) < 1e-3) reached = true;
  }
  CHECK(reached);
  // A half turn is limited by the rate: pi / 1.5 rad/s plus the ramps, about 2.5 s.
  f.reset(0.0);
  int steps = 0;
  const Eigen::Vector3d back(-1.0, -1e-3, 0.0);
  while (std::abs(wrap_angle(f.yaw() - std::atan2(back.y(), back.x()))) > 1e-3 && steps < 1000) {
    f.step(Eigen::Vector3d::Zero(), back, dt);
    ++steps;
  }
  CHECK(steps * dt > M_PI / p.max_rate);
  CHECK(steps * dt < M_PI / p.max_rate + 1.0);
}

TEST_CASE("yaw holds below the speed threshold and looks at a point", "[flight][yaw]") {
  YawFilter f;
  f.reset(1.0);
  for (int k = 0; k < 200; ++k)
    f.step(Eigen::Vector3d::Zero(), Eigen::Vector3d(0.0, -0.2, 0), 0.01);
  CHECK(f.yaw() == Approx(1.0));  // 0.2 m/s is below hold_speed: held
  YawParams look;
  look.mode = YawMode::look_at;
  look.look_at << 0.0, 10.0, 0.0;
  YawFilter g(look);
  g.reset(0.0);
  for (int k = 0; k < 300; ++k) g.step(Eigen::Vector3d::Zero(), Eigen::Vector3d(5, 0, 0), 0.01);
  CHECK(g.yaw() == Approx(M_PI / 2.0).margin(1e-3));
}

TEST_CASE("trajectories round-trip through the text format bit for bit", "[flight][io]") {
  std::mt19937_64 rng(18);
  std::normal_distribution<double> normal(0.0, 10.0);
  std::stringstream log;
  std::vector<TimedTrajectory> written;
  for (int k = 0; k < 5; ++k) {
    Eigen::Matrix3Xd q(3, 4 + k * 7);
    for (Eigen::Index i = 0; i < q.size(); ++i) q.data()[i] = normal(rng) * std::pow(10.0, k - 2);
    written.push_back(TimedTrajectory{UniformBSpline<double, 3>(q, 0.1 + 0.37 * k), 1e3 * k + 0.1});
    REQUIRE(save_trajectory(log, written.back()) == Status::success);
  }
  for (const auto& w : written) {
    const LoadedTrajectory r = load_trajectory(log);
    INFO(r.message);
    REQUIRE(r.status == Status::success);
    CHECK(std::memcmp(&r.trajectory.start_time, &w.start_time, sizeof(double)) == 0);
    const double dt_in = r.trajectory.spline.dt(), dt_out = w.spline.dt();
    CHECK(std::memcmp(&dt_in, &dt_out, sizeof(double)) == 0);
    REQUIRE(r.trajectory.spline.control_points().cols() == w.spline.control_points().cols());
    CHECK(std::memcmp(
              r.trajectory.spline.control_points().data(), w.spline.control_points().data(),
              sizeof(double) * static_cast<std::size_t>(w.spline.control_points().size())) == 0);
  }
  const LoadedTrajectory none = load_trajectory(log);
  CHECK(none.status == Status::invalid_parameters);
  CHECK(none.message.empty());  // end of stream, not an error
}

TEST_CASE("loading names what is wrong with a malformed record", "[flight][io]") {
  std::stringstream decimal(
      "# hand-written\nunderstory_trajectory 1\nstart_time 2.5\ndt 0.3\ncontrol_points 4\n"
      "0 0 0\n1 0 0\n2 0 0\n3 0 0\nend\n");
  const LoadedTrajectory ok = load_trajectory(decimal);
  REQUIRE(ok);
  CHECK(ok.trajectory.start_time == 2.5);
  CHECK(ok.trajectory.at(2.5 + 0.3).position.x() == Approx(2.0));
  for (const char* text :
       {"understory_trajectory 2\n", "understory_trajectory 1\nstart_time nan\n",
        "understory_trajectory 1\nstart_time 0\ndt -1\ncontrol_points 4\n0 0 0\n0 0 0\n0 0 0\n0 0 "
        "0\nend\n",
        "understory_trajectory 1\nstart_time 0\ndt 0.1\ncontrol_points 3\n",
        "understory_trajectory 1\nstart_time 0\ndt 0.1\ncontrol_points 4\n0 0 0\n0 0\n",
        "understory_trajectory 1\nstart_time 0\ndt 0.1\ncontrol_points 4\n0 0 0\n0 0 0\n0 0 0\n0 0 "
        "0\n"}) {
    std::stringstream in(text);
    const LoadedTrajectory r = load_trajectory(in);
    INFO(text);
    CHECK(r.status == Status::invalid_parameters);
    CHECK_FALSE(r.message.empty());
    CHECK_FALSE(r.trajectory.valid());
  }
  std::stringstream out;
  CHECK(save_trajectory(out, TimedTrajectory{}) == Status::invalid_parameters);
  CHECK(out.str().empty());
}

TEST_CASE("a setpoint stream samples at its fixed rate and carries the heading",
          "[flight][setpoint]") {
  const TimedTrajectory t{cruise(2.0, 20, 0.3), 0.0};
  SetpointStreamParams p;
  SetpointStream stream(p, 0.0, 0.0);
  REQUIRE(stream.valid());
  for (int k = 0; k < 600; ++k) {
    const Setpoint s = stream.next(t);
    CHECK(s.t == Approx(k * 0.01).margin(1e-12));
    CHECK(s.position == t.at(s.t).position);
    CHECK(s.yaw == Approx(0.0).margin(1e-12));  // along +x
    if (s.t > t.end_time()) CHECK(s.velocity.norm() == 0.0);
  }
  p.rate_hz = 0.0;
  SetpointStream bad(p, 0.0, 0.0);
  CHECK_FALSE(bad.valid());
  CHECK(std::isnan(bad.next(t).position.x()));
}

TEST_CASE("a stop that keeps a margin still verifies when the map moves a surface by a voxel",
          "[flight][stop]") {
  // At 3 m/s along x, a trunk's surface 0.27 m beside the path 1.8 m ahead: the 2 m/s^2 stop
  // passes it at 0.27 m and verifies against the 0.2 m drone radius. Then the map moves the
  // surface 0.1 m towards the path (a voxel of bark observed free turns occupied, as in the
  // presets campaign C, docs/flight.md): that stop no longer verifies, so no verified stop is
  // held. With preferred_margin = 0.1 m the held stop is the harder one that keeps 0.3 m, and
  // it still verifies after the move.
  auto trunk_at = [](double x, double y, double r) {
    Trunk<double> t;
    t.center = Eigen::Vector2d(x, y);
    t.radius = r;
    t.base = -5.0;
    t.top = 20.0;
    return CylinderForest<double>({t});
  };
  const CylinderForest<double> seen = trunk_at(1.8, 0.42, 0.15);
  const CylinderForest<double> moved = trunk_at(1.8, 0.42, 0.25);  // the surface a voxel nearer
  State<double> start;
  start.position << 0.0, 0.0, 1.0;
  start.velocity << 3.0, 0.0, 0.0;
  TrajectoryCheckParams check;  // as the flight manager's re-check
  check.v_max = check.a_max = std::numeric_limits<double>::infinity();
  check.check_step = 0.02;
  check.lipschitz = 1.0;
  check.evaluate_all_samples = false;
  auto recheck = [&](const CylinderForest<double>& field, const StopResult& s) {
    TrajectoryCheckParams c = check;
    c.start_time = s.trajectory.start_time;
    return check_trajectory(field, s.trajectory.spline, c).passed();
  };
  StopParams margin;
  margin.preferred_margin = 0.1;
  const StopResult plain = make_stop_trajectory(seen, start, nullptr, 0.0, StopParams{}, check);
  const StopResult kept = make_stop_trajectory(seen, start, nullptr, 0.0, margin, check);
  REQUIRE(plain.status == Status::success);
  REQUIRE(kept.status == Status::success);
  CHECK(plain.deceleration == 2.0);
  CHECK(kept.deceleration > plain.deceleration);
  CHECK(recheck(seen, plain));
  CHECK(recheck(seen, kept));
  CHECK_FALSE(recheck(moved, plain));  // the violation of campaign C
  CHECK(recheck(moved, kept));
  // The stop leaves the start exactly and ends at rest either way.
  CHECK((kept.trajectory.at(0.0).velocity - start.velocity).norm() < 1e-9);
  CHECK(kept.trajectory.at(kept.trajectory.end_time()).velocity.norm() == 0.0);
  // Where no stop keeps the margin (a wall-like trunk 0.27 m beside the whole stop), the stop
  // is the one made without it, bit for bit.
  const CylinderForest<double> wall = trunk_at(1.0, 5.27, 5.0);
  const StopResult wall_plain =
      make_stop_trajectory(wall, start, nullptr, 0.0, StopParams{}, check);
  const StopResult wall_kept = make_stop_trajectory(wall, start, nullptr, 0.0, margin, check);
  REQUIRE(wall_plain.status == Status::success);
  REQUIRE(wall_kept.status == Status::success);
  CHECK(wall_kept.deceleration == wall_plain.deceleration);
  CHECK(wall_kept.trajectory.spline.control_points() ==
        wall_plain.trajectory.spline.control_points());
  CHECK(wall_kept.trajectory.spline.dt() == wall_plain.trajectory.spline.dt());
  // A NaN or negative margin is refused by name.
  margin.preferred_margin = -0.1;
  CHECK(make_stop_trajectory(seen, start, nullptr, 0.0, margin, check).status ==
        Status::invalid_parameters);
  margin.preferred_margin = std::nan("");
  CHECK(make_stop_trajectory(seen, start, nullptr, 0.0, margin, check).status ==
        Status::non_finite_input);
}
