// Robustness of the world and simulation entry points: VoxelEsdf, CylinderForest,
// generate_forest, DepthCamera::scan, Tracker::step, compute_metrics, fly. Table:
// docs/robustness.md.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "understory/field/cylinder_forest.hpp"
#include "understory/field/voxel_esdf.hpp"
#include "understory/sim/depth_sensor.hpp"
#include "understory/sim/flight.hpp"
#include "understory/sim/forest.hpp"
#include "understory/sim/metrics.hpp"
#include "understory/sim/tracker.hpp"

using namespace understory;
using V3 = Eigen::Vector3d;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

Trunk<double> trunk(double x, double y, double r = 0.15) {
  Trunk<double> t;
  t.center = Eigen::Vector2d(x, y);
  t.radius = r;
  t.base = -2.0;
  t.top = 10.0;
  return t;
}

}  // namespace

TEST_CASE("robust VoxelEsdf: construction with bad parameters", "[robustness][esdf]") {
  auto status_with = [](auto mutate) {
    VoxelEsdf<double>::Params p;
    mutate(p);
    VoxelEsdf<double> map(p);
    // Whatever the status, queries and updates are safe and finite.
    V3 g;
    const double d = map(V3(0.5, 0.5, 0.5), &g);
    CHECK(std::isfinite(d));
    CHECK(g.allFinite());
    map.insert_point(V3(0.5, 0.5, 0.5));
    map.update();
    map.recenter(V3(1, 1, 1));
    return map.status();
  };
  CHECK(status_with([](auto& p) { p.resolution = 0; }) == Status::invalid_parameters);
  CHECK(status_with([](auto& p) { p.resolution = -0.1; }) == Status::invalid_parameters);
  CHECK(status_with([](auto& p) { p.size = Eigen::Vector3i(0, 10, 10); }) ==
        Status::invalid_parameters);
  CHECK(status_with([](auto& p) { p.size = Eigen::Vector3i(-5, 10, 10); }) ==
        Status::invalid_parameters);
  CHECK(status_with([](auto& p) { p.size = Eigen::Vector3i(40000, 40000, 40000); }) ==
        Status::invalid_parameters);
  CHECK(status_with([](auto& p) { p.resolution = kNaN; }) == Status::non_finite_input);
  CHECK(status_with([](auto& p) { p.origin.x() = kInf; }) == Status::non_finite_input);
  CHECK(status_with([](auto& p) { p.outside_distance = kNaN; }) == Status::non_finite_input);
  CHECK(status_with([](auto& p) { p.size = Eigen::Vector3i(1, 1, 1); }) == Status::success);
  CHECK(status_with([](auto& p) { p.origin = V3(1e6, -1e6, 1e6); }) == Status::success);
}

TEST_CASE("robust VoxelEsdf: insert, update, recenter and query with bad input",
          "[robustness][esdf]") {
  VoxelEsdf<double>::Params p;
  p.size = Eigen::Vector3i(20, 20, 10);
  VoxelEsdf<double> map(p);
  REQUIRE(map.status() == Status::success);
  SECTION("insert: NaN, inf, outside, huge points are rejected") {
    for (const V3& q : {V3(kNaN, 0.5, 0.5), V3(0.5, kInf, 0.5), V3(-0.01, 0.5, 0.5),
                        V3(2.0, 0.5, 0.5), V3(1e6, 1e6, 1e6), V3(-1e300, 0, 0)})
      CHECK_FALSE(map.insert_point(q));
    CHECK_FALSE(map.set_occupied(Eigen::Vector3i(-1, 0, 0)));
    CHECK_FALSE(map.set_occupied(Eigen::Vector3i(20, 0, 0)));
  }
  SECTION("update on an empty and on a full grid: +- the diagonal, finite") {
    map.update();
    const double diag = 0.1 * std::sqrt(20.0 * 20 + 20 * 20 + 10 * 10);
    CHECK(map(V3(1, 1, 0.5), nullptr) == Approx(diag));
    for (int x = 0; x < 20; ++x)
      for (int y = 0; y < 20; ++y)
        for (int z = 0; z < 10; ++z) map.set_occupied(Eigen::Vector3i(x, y, z));
    map.update();
    CHECK(map(V3(1, 1, 0.5), nullptr) == Approx(-diag));
  }
  SECTION("queries: inf and far points give the outside value with zero derivatives") {
    map.insert_point(V3(1, 1, 0.5));
    map.update();
    V3 g;
    Matrix3<double> h;
    for (const V3& q : {V3(1, kInf, 1), V3(1, 1, -kInf), V3(1e6, 1e6, 1e6), V3(-1e300, 0, 0)}) {
      CHECK(map(q, &g, &h) == p.outside_distance);
      CHECK(g.isZero());
      CHECK(h.isZero());
    }
  }
  SECTION("queries: NaN in, NaN out (value, gradient, Hessian), for both policies") {
    // A NaN query is the caller's bug; a NaN distance lets the planner name it
    // (field_non_finite) instead of reading clear space.
    map.insert_point(V3(1, 1, 0.5));
    map.update();
    VoxelEsdf<double>::Params occ = p;
    occ.outside = OutsidePolicy::occupied;
    VoxelEsdf<double> solid(occ);
    for (const V3& q : {V3(kNaN, 1, 1), V3(1, kNaN, 1), V3(1, 1, kNaN)}) {
      for (const VoxelEsdf<double>* m : {&map, &solid}) {
        V3 g;
        Matrix3<double> h;
        CHECK(std::isnan((*m)(q, &g, &h)));
        CHECK(g.array().isNaN().all());
        CHECK(h.array().isNaN().all());
        CHECK(std::isnan((*m)(q, nullptr)));
      }
    }
  }
  SECTION("recenter: NaN is ignored, a huge shift clears the grid, no reallocation") {
    map.insert_point(V3(1, 1, 0.5));
    map.update();
    const V3 before = map.params().origin;
    map.recenter(V3(kNaN, 0, 0));
    CHECK(map.params().origin == before);
    map.recenter(V3(1e6, 1e6, 1e6));
    CHECK(map.params().origin.allFinite());
    CHECK(map.params().origin.x() == Approx(1e6));
    map.update();
    CHECK(map(map.params().origin + V3(1, 1, 0.5), nullptr) > 0.0);
    CHECK(map.insert_point(map.params().origin + V3(1, 1, 0.5)));
    map.update();
    CHECK(map(map.params().origin + V3(1.05, 1.05, 0.55), nullptr) < 0.0);
  }
}

TEST_CASE("robust CylinderForest: bad trunks, empty forest, bad queries",
          "[robustness][forest_field]") {
  SECTION("bad trunks or parameters set the status and leave an empty forest") {
    auto status_of = [](Trunk<double> t, CylinderForest<double>::Params p = {}) {
      CylinderForest<double> f({trunk(1, 1), t}, p);
      CHECK(f.trunks().empty());
      CHECK(f(V3(1, 1, 0), nullptr) == 100.0);
      return f.status();
    };
    Trunk<double> t = trunk(0, 0);
    t.radius = 0;
    CHECK(status_of(t) == Status::invalid_parameters);
    t.radius = -0.1;
    CHECK(status_of(t) == Status::invalid_parameters);
    t = trunk(0, 0);
    t.top = t.base - 1;
    CHECK(status_of(t) == Status::invalid_parameters);
    CHECK(status_of(trunk(kNaN, 0)) == Status::non_finite_input);
    CHECK(status_of(trunk(0, kInf)) == Status::non_finite_input);
    CylinderForest<double>::Params p;
    p.cell_size = 0;
    CHECK(status_of(trunk(0, 0), p) == Status::invalid_parameters);
    p = {};
    p.max_distance = -1;
    CHECK(status_of(trunk(0, 0), p) == Status::invalid_parameters);
    p = {};
    p.ground_height = kNaN;
    CHECK(status_of(trunk(0, 0), p) == Status::non_finite_input);
  }
  SECTION("empty forest: the cap everywhere; +inf cap allowed") {
    CylinderForest<double> empty({});
    CHECK(empty.status() == Status::success);
    CHECK(empty(V3(1, 2, 3), nullptr) == 100.0);
    CylinderForest<double>::Params p;
    p.max_distance = kInf;
    CylinderForest<double> open({}, p);
    CHECK(open.status() == Status::success);
    CHECK(open(V3(1, 2, 3), nullptr) == kInf);
  }
  SECTION("queries at NaN, inf and 1e6 m: no crash, finite derivatives") {
    CylinderForest<double> f({trunk(0, 0), trunk(3, 1)});
    V3 g;
    Matrix3<double> h;
    for (const V3& q : {V3(0, kInf, 0), V3(-kInf, 0, 1), V3(1e6, 1e6, 1)}) {
      const double d = f(q, &g, &h);
      CHECK_FALSE(std::isnan(g.sum()));
      CHECK(d >= 0.0);
    }
    // NaN in, NaN out (docs/fields.md since dd84bb7): a caller that does not check its input
    // gets a value the planner names (field_non_finite), never clear space.
    CHECK(std::isnan(f(V3(kNaN, 0, 0), &g, &h)));
    CHECK(g.array().isNaN().all());
    CHECK(h.array().isNaN().all());
    CHECK(std::isnan(f(V3(0, 0, kNaN), nullptr)));
    // Trunks at 1e6 m.
    CylinderForest<double> far({trunk(1e6, 1e6), trunk(1e6 + 3, 1e6 + 1)});
    CHECK(far(V3(1e6 + 1, 1e6, 1), &g) == Approx(1.0 - 0.15).epsilon(1e-9));
    CHECK(g.isApprox(V3(1, 0, 0)));
    // Trunks spread over 2e6 m: the hash grid stays bounded.
    CylinderForest<double> spread({trunk(-1e6, -1e6), trunk(1e6, 1e6)});
    CHECK(spread(V3(0, 0, 1), nullptr) == 100.0);
    CHECK(spread(V3(1e6, 1e6 + 1, 1), nullptr) == Approx(0.85));
  }
}

TEST_CASE("robust generate_forest: bad parameters give no trunks and a status",
          "[robustness][generate]") {
  const V3 s(0, 0, 1), g(36, 1, 3);
  auto check = [&](auto mutate, Status expected) {
    ForestParams p;
    mutate(p);
    CHECK(validate(p) == expected);
    CHECK(generate_forest(p, s, g).empty());
  };
  check([](auto& p) { p.density_per_ha = kNaN; }, Status::non_finite_input);
  check([](auto& p) { p.region_min.x() = -kInf; }, Status::non_finite_input);
  check([](auto& p) { p.density_per_ha = -1; }, Status::invalid_parameters);
  check([](auto& p) { p.radius_min = 0; }, Status::invalid_parameters);
  check([](auto& p) { p.radius_max = 0.05; }, Status::invalid_parameters);  // < radius_min
  check([](auto& p) { p.min_spacing = 0.3; }, Status::invalid_parameters);  // < 2 radius_max
  check([](auto& p) { p.region_max.x() = -6; }, Status::invalid_parameters);
  check([](auto& p) { p.trunk_top = p.trunk_base; }, Status::invalid_parameters);
  check([](auto& p) { p.max_attempts_per_trunk = 0; }, Status::invalid_parameters);
  ForestParams p;
  CHECK(generate_forest(p, V3(kNaN, 0, 0), g).empty());
  CHECK(generate_forest(p, s, V3(0, kInf, 0)).empty());
  p.density_per_ha = 0;
  CHECK(generate_forest(p, s, g).empty());
  // Start and goal far outside the region: every dart is legal, the count is the target.
  ForestParams q;
  q.region_min = Eigen::Vector2d(1e6, 1e6);
  q.region_max = Eigen::Vector2d(1e6 + 20, 1e6 + 20);
  const auto trunks = generate_forest(q, s, g);
  CHECK(trunks.size() == 40);  // 1000 / ha * 400 m^2
  for (const auto& t : trunks) CHECK(t.center.allFinite());
}

TEST_CASE("robust generate_forest: forests beyond max_bytes or the placement grid are refused",
          "[robustness][generate][alloc]") {
  // Issue 15: sizes that passed validate() and then threw std::bad_alloc (a density of 1e12
  // per ha: 9.7e10 trunks, 3.9 TB reserved) or ran for hours (a 20 km region: 1.6e11 cells
  // of placement_area_m2's 0.05 m grid, int cell counts overflowed beyond 1e8 m).
  const V3 s(0, 0, 1), g(36, 1, 3);
  auto refused = [&](const ForestParams& p, const char* word) {
    Status status = Status::success;
    const char* why = forest_params_problem(p, &status);
    INFO((why ? why : "(null)"));
    CHECK(status == Status::invalid_parameters);
    CHECK(validate(p) == Status::invalid_parameters);
    CHECK((why != nullptr && std::string(why).find(word) != std::string::npos));
    CHECK(generate_forest(p, s, g).empty());  // at once, no exception
  };
  ForestParams dense;
  dense.density_per_ha = 1e12;
  CHECK(forest_bytes(dense) > dense.max_bytes);
  refused(dense, "max_bytes");
  ForestParams fine;  // radii 1e-4 m, 2e-4 m apart over 500 m: a 1.3e13-cell dart grid
  fine.radius_min = fine.radius_max = 1e-4;
  fine.min_spacing = 2e-4;
  fine.region_min = Eigen::Vector2d(0, 0);
  fine.region_max = Eigen::Vector2d(500, 500);
  fine.density_per_ha = 1.0;
  CHECK(placement_cells(fine) <= kMaxPlacementCells);
  refused(fine, "max_bytes");
  ForestParams wide;
  wide.region_min = Eigen::Vector2d(-1e4, -1e4);
  wide.region_max = Eigen::Vector2d(1e4, 1e4);
  refused(wide, "4e8 cells");
  ForestParams thin;  // 2e8 m x 1 mm: one row of 4e9 cells
  thin.region_min = Eigen::Vector2d(0, 0);
  thin.region_max = Eigen::Vector2d(2e8, 1e-3);
  refused(thin, "4e8 cells");
  // The limit itself: the default forest needs ~10 kB; a limit below that refuses it.
  ForestParams tight;
  CHECK(forest_bytes(tight) < 20000.0);
  tight.max_bytes = forest_bytes(tight) - 1.0;
  refused(tight, "max_bytes");
  tight.max_bytes = forest_bytes(tight);
  CHECK(forest_params_problem(tight) == nullptr);
  CHECK(!generate_forest(tight, s, g).empty());
  ForestParams nan_limit;
  nan_limit.max_bytes = kNaN;
  CHECK(validate(nan_limit) == Status::non_finite_input);
  // placement_area_m2 called on its own with a region validate() refuses: NaN at once (it
  // looped over 1.6e11 cells of the 20 km region, and its int cell counts overflowed).
  CHECK(std::isnan(placement_area_m2(wide, s, g)));
  CHECK(std::isnan(placement_area_m2(thin, s, g)));
  ForestParams nan_region;
  nan_region.region_max.x() = kNaN;
  CHECK(std::isnan(placement_area_m2(nan_region, s, g)));
  CHECK(std::isnan(placement_area_m2(ForestParams{}, V3(kNaN, 0, 0), g)));
  CHECK(placement_area_m2(ForestParams{}, s, g) > 0.0);
}

TEST_CASE("robust generate_forest: the dart-throwing budget is bounded in time",
          "[robustness][generate]") {
  // A jammed forest (more trunks asked for than fit at min_spacing) rejects every dart
  // until the budget runs out: max_attempts_per_trunk x target darts, each tens of ns.
  // INT_MAX per trunk made that hours; the product is bounded by kMaxDartAttempts.
  const V3 s(0, 0, 1), g(36, 1, 3);
  ForestParams p;
  p.max_attempts_per_trunk = std::numeric_limits<int>::max();
  Status status = Status::success;
  const char* why = forest_params_problem(p, &status);
  INFO((why ? why : "(null)"));
  CHECK(status == Status::invalid_parameters);
  CHECK((why != nullptr && std::string(why).find("max_attempts_per_trunk") != std::string::npos));
  CHECK(generate_forest(p, s, g).empty());
  CHECK(dart_attempts_bound(p) > kMaxDartAttempts);
  // The default forest is far inside the bound, and a jammed one within it ends: 10,000
  // trunks/ha at 1.5 m spacing asks ~9,700 trunks of which ~500 fit.
  CHECK(dart_attempts_bound(ForestParams{}) < 1e6);
  ForestParams jammed;
  jammed.density_per_ha = 1e5;
  jammed.max_attempts_per_trunk = 10;
  REQUIRE(forest_params_problem(jammed) == nullptr);
  const auto trunks = generate_forest(jammed, s, g);
  CHECK(trunks.size() > 100);
  CHECK(static_cast<double>(trunks.size()) < 0.2 * 1e5 * placement_area_m2(jammed, s, g) / 1e4);
}

TEST_CASE("robust DepthCamera::scan: bad parameters and inputs", "[robustness][camera]") {
  std::vector<V3> hits(3, V3::Zero());
  const std::vector<Trunk<double>> trunks = {trunk(3, 0)};
  auto param_status = [&](auto mutate) {
    DepthCameraParams p;
    mutate(p);
    DepthCamera<double> cam(p);
    const Status s = cam.scan(trunks, -1.5, V3(0, 0, 1), 0.0, hits);
    CHECK(hits.empty());
    return s;
  };
  CHECK(param_status([](auto& p) { p.h_fov_deg = 0; }) == Status::invalid_parameters);
  CHECK(param_status([](auto& p) { p.v_fov_deg = 180; }) == Status::invalid_parameters);
  CHECK(param_status([](auto& p) { p.range = -1; }) == Status::invalid_parameters);
  CHECK(param_status([](auto& p) { p.width = 0; }) == Status::invalid_parameters);
  CHECK(param_status([](auto& p) { p.rate_hz = 0; }) == Status::invalid_parameters);
  CHECK(param_status([](auto& p) { p.range = kNaN; }) == Status::non_finite_input);
  CHECK(param_status([](auto& p) { p.h_fov_deg = kInf; }) == Status::non_finite_input);
  DepthCamera<double> cam;
  CHECK(cam.scan(trunks, -1.5, V3(kNaN, 0, 1), 0.0, hits) == Status::non_finite_input);
  CHECK(cam.scan(trunks, -1.5, V3(0, 0, 1), kInf, hits) == Status::non_finite_input);
  CHECK(cam.scan(trunks, kNaN, V3(0, 0, 1), 0.0, hits) == Status::non_finite_input);
  CHECK(hits.empty());
  // Empty world, camera inside a trunk, and 1e6 m coordinates.
  CHECK(cam.scan({}, std::nullopt, V3(0, 0, 1), 0.0, hits) == Status::success);
  CHECK(hits.empty());
  CHECK(cam.scan(trunks, std::nullopt, V3(3, 0, 1), 0.0, hits) == Status::success);
  for (const V3& h : hits) CHECK(h.allFinite());
  const std::vector<Trunk<double>> far = {trunk(1e6 + 3, 1e6)};
  REQUIRE(cam.scan(far, std::nullopt, V3(1e6, 1e6, 1), 0.0, hits) == Status::success);
  REQUIRE_FALSE(hits.empty());
  for (const V3& h : hits) CHECK(std::abs((h.head<2>() - far[0].center).norm() - 0.15) < 1e-6);
}

TEST_CASE("robust Tracker::step: bad dt, references and parameters", "[robustness][tracker]") {
  Tracker<double> tracker;
  State<double> s0;
  s0.position = V3(1, 2, 3);
  tracker.reset(s0);
  State<double> ref;
  for (double dt : {0.0, -0.01}) {
    CHECK(tracker.step(ref, dt).position == s0.position);
    CHECK(tracker.status() == Status::invalid_parameters);
  }
  CHECK(tracker.step(ref, kNaN).position == s0.position);
  CHECK(tracker.status() == Status::non_finite_input);
  ref.velocity.x() = kInf;
  CHECK(tracker.step(ref, 0.01).position == s0.position);
  CHECK(tracker.status() == Status::non_finite_input);
  TrackerParams<double> bad;
  bad.kd = bad.acceleration_lag_s * bad.kp;  // unstable loop
  Tracker<double> unstable(bad);
  CHECK(unstable.status() == Status::invalid_parameters);
  unstable.step(State<double>{}, 0.01);
  CHECK(unstable.status() == Status::invalid_parameters);
  bad.kp = kNaN;
  CHECK(Tracker<double>(bad).status() == Status::non_finite_input);
  // A reference 1e6 m away: the acceleration limit keeps every state finite.
  State<double> far;
  far.position = V3(1e6, 1e6, 1e6);
  for (int k = 0; k < 100; ++k) tracker.step(far, 0.01);
  CHECK(tracker.status() == Status::success);
  CHECK(tracker.state().acceleration.norm() <= TrackerParams<double>{}.a_limit + 1e-9);
  CHECK(tracker.state().position.allFinite());
}

TEST_CASE("robust compute_metrics: bad samples and parameters", "[robustness][metrics]") {
  const std::vector<Trunk<double>> trunks = {trunk(3, 0)};
  std::vector<FlightSample> samples;
  for (int k = 0; k < 10; ++k) {
    FlightSample s;
    s.time_s = 0.1 * k;
    s.state.position = V3(0.1 * k, 1, 1);
    samples.push_back(s);
  }
  const V3 goal(1, 1, 1);
  CHECK(compute_metrics(samples, trunks, -1.5, goal).status == Status::success);
  CHECK(compute_metrics({}, trunks, -1.5, goal).status == Status::invalid_parameters);
  CHECK(compute_metrics(samples, trunks, -1.5, V3(kNaN, 0, 0)).status == Status::non_finite_input);
  CHECK(compute_metrics(samples, trunks, kInf, goal).status == Status::non_finite_input);
  auto bad = samples;
  bad[4].state.velocity.y() = kNaN;
  CHECK(compute_metrics(bad, trunks, -1.5, goal).status == Status::non_finite_input);
  bad = samples;
  bad[5].time_s = bad[4].time_s;  // not strictly increasing
  const FlightMetrics m = compute_metrics(bad, trunks, -1.5, goal);
  CHECK(m.status == Status::invalid_parameters);
  CHECK_FALSE(m.success);
  MetricsParams p;
  p.drone_radius_m = -1;
  CHECK(compute_metrics(samples, trunks, -1.5, goal, {}, p).status == Status::invalid_parameters);
  std::vector<Trunk<double>> nan_trunks = {trunk(kNaN, 0)};
  CHECK(compute_metrics(samples, nan_trunks, -1.5, goal).status == Status::non_finite_input);
  // One sample (no segment) and 1e6 m coordinates.
  CHECK(compute_metrics({samples[0]}, trunks, -1.5, goal).status == Status::success);
  auto far = samples;
  for (auto& s : far) s.state.position += V3(1e6, 1e6, 0);
  const FlightMetrics mf = compute_metrics(far, trunks, -1.5, V3(goal + V3(1e6, 1e6, 0)));
  CHECK(mf.status == Status::success);
  CHECK(std::isfinite(mf.length_m));
}

TEST_CASE("robust fly: bad inputs are named, nothing crashes", "[robustness][fly]") {
  const std::vector<Trunk<double>> trunks = {trunk(3, 0.3), trunk(5, -0.5)};
  FlightParams fp;
  fp.time_limit_s = 1.0;
  fp.map_size = Eigen::Vector3i(60, 60, 30);
  SECTION("NaN/inf start or goal: non_finite_input") {
    CHECK(fly(trunks, -1.5, V3(kNaN, 0, 1), V3(8, 0, 1), fp).status == Status::non_finite_input);
    CHECK(fly(trunks, -1.5, V3(0, 0, 1), V3(8, kInf, 1), fp).status == Status::non_finite_input);
  }
  SECTION("sim_step, replan rate or time limit <= 0: invalid_parameters") {
    for (int which = 0; which < 3; ++which) {
      FlightParams p = fp;
      (which == 0 ? p.sim_step_s : which == 1 ? p.replan_rate_hz : p.time_limit_s) = 0.0;
      CHECK(fly(trunks, -1.5, V3(0, 0, 1), V3(8, 0, 1), p).status == Status::invalid_parameters);
    }
  }
  SECTION("start equal to the goal and start inside a trunk: finite, named plan statuses") {
    const FlightResult same = fly(trunks, -1.5, V3(0, 0, 1), V3(0, 0, 1), fp);
    CHECK(same.status == Status::success);
    CHECK(same.metrics.status == Status::success);
    const FlightResult inside = fly(trunks, -1.5, V3(3, 0.3, 1), V3(8, 0, 1), fp);
    CHECK(inside.status == Status::success);
    CHECK(inside.crashed);
  }
}

// Was a BUG, fixed in 61c297f: fly() validated only the start, the goal and its three timing
// fields. Invalid planner, camera, tracker or map parameters are not reported as a status of the
// flight: with camera.rate_hz = 0 every scan() returns invalid_parameters, which fly() ignores, so
// the map stays empty and the plans go straight through the trunks; with planner.dt = 0 every
// plan() is invalid_parameters and the flight still reports success (hovering at the start). Input:
// FlightParams{} with camera.rate_hz = 0 (or planner.dt = 0), trunks (3,0.3) and (5,-0.5), start
// (0,0,1), goal (8,0,1). Expected: invalid_parameters. (sim/, lead.)
TEST_CASE("robust fly: invalid component parameters should be invalid_parameters",
          "[robustness][fly]") {
  const std::vector<Trunk<double>> trunks = {trunk(3, 0.3), trunk(5, -0.5)};
  FlightParams fp;
  fp.time_limit_s = 1.0;
  fp.map_size = Eigen::Vector3i(60, 60, 30);
  FlightParams p = fp;
  p.camera.rate_hz = 0;
  CHECK(fly(trunks, -1.5, V3(0, 0, 1), V3(8, 0, 1), p).status == Status::invalid_parameters);
  p = fp;
  p.planner.dt = 0;
  CHECK(fly(trunks, -1.5, V3(0, 0, 1), V3(8, 0, 1), p).status == Status::invalid_parameters);
  p = fp;
  p.map_size = Eigen::Vector3i(0, 0, 0);
  CHECK(fly(trunks, -1.5, V3(0, 0, 1), V3(8, 0, 1), p).status == Status::invalid_parameters);
}

// Found by fuzz_esdf, fixed in 3c410a5: a VoxelEsdf built from invalid parameters has an empty
// grid, but a query exactly at its origin passed the "inside" test (0 <= u <= size = 0 on
// every axis) and read distance_[0] of an empty vector (SIGSEGV without sanitizers).
// Input: Params{} with size = (0, 10, 10), query (0, 0, 0). Expected: the outside value.
TEST_CASE("robust VoxelEsdf: a query at the origin of an empty grid is the outside value",
          "[robustness][esdf]") {
  VoxelEsdf<double>::Params p;
  p.size = Eigen::Vector3i(0, 10, 10);
  VoxelEsdf<double> map(p);
  REQUIRE(map.status() == Status::invalid_parameters);
  V3 g;
  Matrix3<double> h;
  CHECK(map(map.params().origin, &g, &h) == p.outside_distance);
  CHECK(g.isZero());
  CHECK(h.isZero());
}
