#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>

#include "understory/sim/depth_sensor.hpp"
#include "understory/sim/moving_box.hpp"

using understory::aabb_signed_distance;
using understory::MovingBox;
using understory::ray_box_distance;

namespace {

double uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

Eigen::Vector3d uniform_vec(std::mt19937_64& rng, double lo, double hi) {
  return Eigen::Vector3d(uniform(rng, lo, hi), uniform(rng, lo, hi), uniform(rng, lo, hi));
}

// Brute-force signed distance: outside, the distance to the clamped point; inside, minus the
// distance to the nearest face.
double brute_box_distance(const Eigen::Vector3d& c, const Eigen::Vector3d& h,
                          const Eigen::Vector3d& p) {
  const Eigen::Vector3d lo = c - h, hi = c + h;
  const Eigen::Vector3d clamped = p.cwiseMax(lo).cwiseMin(hi);
  if ((clamped - p).norm() > 0.0) return (clamped - p).norm();
  double face = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) face = std::min({face, p[k] - lo[k], hi[k] - p[k]});
  return -face;
}

bool inside(const Eigen::Vector3d& c, const Eigen::Vector3d& h, const Eigen::Vector3d& p) {
  return ((p - c).cwiseAbs() - h).maxCoeff() <= 0.0;
}

}  // namespace

TEST_CASE("box signed distance matches the clamped-point brute force", "[sim][moving_box]") {
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 2000; ++trial) {
    const Eigen::Vector3d c = uniform_vec(rng, -3, 3);
    const Eigen::Vector3d h = uniform_vec(rng, 0.05, 1.0);
    const Eigen::Vector3d p = c + uniform_vec(rng, -2, 2);
    INFO("trial " << trial);
    CHECK(aabb_signed_distance(c, h, p) == Approx(brute_box_distance(c, h, p)).margin(1e-12));
  }
}

TEST_CASE("ray/box entry distance agrees with marching the ray", "[sim][moving_box]") {
  std::mt19937_64 rng(12);
  const double step = 1e-3;  // m, marching step of the brute force
  int hits = 0, misses = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const Eigen::Vector3d c = uniform_vec(rng, -2, 2);
    const Eigen::Vector3d h = uniform_vec(rng, 0.1, 0.6);
    const Eigen::Vector3d o = uniform_vec(rng, -5, 5);
    // Aim at a point near the box so that about half the rays hit it.
    Eigen::Vector3d d = (c + uniform_vec(rng, -0.8, 0.8) - o).normalized();
    if (trial % 10 == 0) d[trial / 10 % 3] = 0.0;  // rays parallel to a slab
    if (d.norm() == 0.0) continue;
    d.normalize();
    const double s = ray_box_distance(c, h, o, d);
    INFO("trial " << trial << " s " << s);
    if (inside(c, h, o)) {
      CHECK(std::isinf(s));
      continue;
    }
    double first = std::numeric_limits<double>::infinity();
    for (double t = 0.0; t < 20.0; t += step) {
      if (inside(c, h, o + t * d)) {
        first = t;
        break;
      }
    }
    if (std::isfinite(first)) {
      ++hits;
      REQUIRE(std::isfinite(s));
      // The marched first inside sample is at most one step past the entry.
      CHECK(s <= first + 1e-12);
      CHECK(s >= first - step - 1e-12);
      CHECK(std::abs(aabb_signed_distance(c, h, Eigen::Vector3d(o + s * d))) < 1e-9);
    } else if (std::isfinite(s)) {
      // Only a graze the march stepped over: the entry is on the surface and the ray stays
      // within a step of the box right after it.
      CHECK(std::abs(aabb_signed_distance(c, h, Eigen::Vector3d(o + s * d))) < 1e-9);
      CHECK(aabb_signed_distance(c, h, Eigen::Vector3d(o + (s + 0.5 * step) * d)) < step);
    } else {
      ++misses;
    }
  }
  CHECK(hits > 100);
  CHECK(misses > 50);
}

TEST_CASE("segment clearance to a moving box matches dense sampling", "[sim][moving_box]") {
  std::mt19937_64 rng(13);
  for (int trial = 0; trial < 300; ++trial) {
    MovingBox<double> box;
    box.position = uniform_vec(rng, -1, 1);
    box.velocity = uniform_vec(rng, -3, 3);
    box.half_extents = uniform_vec(rng, 0.1, 0.5);
    box.time = uniform(rng, -1, 1);
    const Eigen::Vector3d p0 = uniform_vec(rng, -2, 2), p1 = p0 + uniform_vec(rng, -1, 1);
    const double t0 = uniform(rng, 0, 1), t1 = t0 + uniform(rng, 0.01, 0.5);
    const double analytic = understory::segment_moving_box_clearance(box, p0, t0, p1, t1);
    double sampled = std::numeric_limits<double>::infinity();
    for (int k = 0; k <= 20000; ++k) {
      const double u = k / 20000.0;
      sampled =
          std::min(sampled, understory::moving_box_distance(
                                box, Eigen::Vector3d(p0 + u * (p1 - p0)), t0 + u * (t1 - t0)));
    }
    INFO("trial " << trial);
    // The search cannot be above the sampled minimum (beyond rounding), nor far below it: the
    // relative speed is < 10 m/s over < 0.5 s, so adjacent samples are < 3e-4 m apart.
    CHECK(analytic <= sampled + 1e-9);
    CHECK(analytic >= sampled - 3e-4);
  }
}

TEST_CASE("the camera labels hits on a moving box and leaves the rest as before",
          "[sim][moving_box][depth]") {
  understory::DepthCamera<double> camera;
  understory::Trunk<double> trunk;
  trunk.center = Eigen::Vector2d(5.0, 0.0);
  trunk.radius = 0.2;
  trunk.base = -1.5;
  trunk.top = 10.0;
  const std::vector<understory::Trunk<double>> trunks{trunk};
  const Eigen::Vector3d eye(0.0, 0.0, 0.0);
  std::vector<Eigen::Vector3d> plain, with_none, with_box;
  std::vector<int> labels_none, labels_box;
  REQUIRE(camera.scan(trunks, -1.5, eye, 0.0, plain) == understory::Status::success);
  REQUIRE(camera.scan(trunks, -1.5, {}, 0.0, eye, 0.0, with_none, &labels_none) ==
          understory::Status::success);
  CHECK(with_none == plain);
  REQUIRE(labels_none.size() == plain.size());
  for (int l : labels_none) CHECK(l == -1);

  // A cube moving along +y, at t = 2 s centred at (3, 0, 0): between the camera and the trunk.
  MovingBox<double> cube;
  cube.position = Eigen::Vector3d(3.0, -2.0, 0.0);
  cube.velocity = Eigen::Vector3d(0.0, 1.0, 0.0);
  REQUIRE(camera.scan(trunks, -1.5, {cube}, 2.0, eye, 0.0, with_box, &labels_box) ==
          understory::Status::success);
  REQUIRE(labels_box.size() == with_box.size());
  int on_cube = 0;
  const Eigen::Vector3d centre = cube.position_at(2.0);
  for (std::size_t k = 0; k < with_box.size(); ++k) {
    const double d_cube = aabb_signed_distance(centre, cube.half_extents, with_box[k]);
    if (labels_box[k] == 0) {
      ++on_cube;
      CHECK(std::abs(d_cube) < 1e-9);
      CHECK(with_box[k].x() == Approx(2.75));  // the near face
    } else {
      CHECK(labels_box[k] == -1);
      CHECK(d_cube > 1e-9);
    }
  }
  // Pinhole count: a ray (1, y, z)/n hits the near face x = 2.75 iff 2.75 |y|, 2.75 |z| <= 0.25
  // (6 x 6 rays of the default 64 x 40 grid).
  int expected = 0;
  for (const Eigen::Vector3d& dc : camera.ray_directions())
    expected +=
        2.75 * std::abs(dc.y() / dc.x()) <= 0.25 && 2.75 * std::abs(dc.z() / dc.x()) <= 0.25;
  CHECK(expected == 36);
  CHECK(on_cube == expected);
  // The same hit count (every ray still ends on something within range) and fewer trunk hits.
  const auto trunk_hits = [&](const std::vector<Eigen::Vector3d>& hits) {
    int n = 0;
    for (const auto& h : hits) n += std::abs(understory::trunk_distance(trunk, h)) < 1e-9;
    return n;
  };
  CHECK(trunk_hits(with_box) < trunk_hits(plain));

  // Bad boxes are named, not cast.
  MovingBox<double> bad = cube;
  bad.half_extents.x() = 0.0;
  CHECK(camera.scan(trunks, -1.5, {bad}, 2.0, eye, 0.0, with_box, &labels_box) ==
        understory::Status::invalid_parameters);
  bad = cube;
  bad.velocity.y() = std::numeric_limits<double>::quiet_NaN();
  CHECK(camera.scan(trunks, -1.5, {bad}, 2.0, eye, 0.0, with_box, &labels_box) ==
        understory::Status::non_finite_input);
  CHECK(camera.scan(trunks, -1.5, {cube}, std::numeric_limits<double>::infinity(), eye, 0.0,
                    with_box, &labels_box) == understory::Status::non_finite_input);
  CHECK(with_box.empty());
}

TEST_CASE("moving boxes and the labelled scan compile and agree in float", "[sim][moving_box]") {
  understory::DepthCamera<float> camera;
  MovingBox<float> cube;
  cube.position = Eigen::Vector3f(3.0f, 0.0f, 0.0f);
  std::vector<Eigen::Vector3f> hits;
  std::vector<int> labels;
  REQUIRE(camera.scan({}, std::optional<float>(-1.5f), {cube}, 0.0f, Eigen::Vector3f::Zero(), 0.0f,
                      hits, &labels) == understory::Status::success);
  int on_cube = 0;
  for (int l : labels) on_cube += l == 0;
  CHECK(on_cube == 36);  // as in double: 6 x 6 rays on the near face
  CHECK(ray_box_distance<float>(cube.position, cube.half_extents, Eigen::Vector3f::Zero(),
                                Eigen::Vector3f(1.0f, 0.0f, 0.0f)) == 2.75f);
  CHECK(understory::moving_box_distance(cube, Eigen::Vector3f(0.0f, 0.0f, 0.0f), 0.0f) ==
        Approx(2.75f));
}
