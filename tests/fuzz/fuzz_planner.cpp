// libFuzzer harness: Planner::plan over random forests, start states, goals and parameters,
// through the exact CylinderForest or a defective wrapper of it (NaN/inf patches, a wrong-signed
// or noisy gradient). Invariants (tests/fuzz/plan_invariants.hpp): a named status; success
// implies a finite trajectory continuous with the start state, collision-free by the brute-force
// clearance against the analytic trunks at the drone radius, and within the limits (5%).
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "fuzz_common.hpp"
#include "plan_invariants.hpp"
#include "understory/field/cylinder_forest.hpp"
#include "understory/planner/planner.hpp"

using namespace understory;
using understory_fuzz::value;

namespace {

struct DefectiveField {
  const CylinderForest<double>* base;
  int defect;  // 0 none, 1 NaN distance, 2 inf distance, 3 NaN gradient, 4 flipped, 5 noise
  double x_lo, x_hi;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    double d = (*base)(p, g);
    if (defect == 0 || !(p.x() > x_lo && p.x() < x_hi)) return d;
    switch (defect) {
      case 1:
        return std::numeric_limits<double>::quiet_NaN();
      case 2:
        return std::numeric_limits<double>::infinity();
      case 3:
        if (g) g->setConstant(std::numeric_limits<double>::quiet_NaN());
        return d;
      case 4:
        if (g) *g = -*g;
        return d;
      default:
        if (g) *g = Eigen::Vector3d(std::sin(1e3 * p.x()), std::cos(7e2 * p.y()), 0.3);
        return d;
    }
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  // World, optionally far from the origin.
  const double offset = in.ConsumeBool() ? 0.0 : (in.ConsumeBool() ? 1e6 : -1e6);
  const int count = in.ConsumeIntegralInRange<int>(0, 24);
  std::vector<Trunk<double>> trunks;
  for (int k = 0; k < count; ++k) {
    Trunk<double> t;
    t.center = Eigen::Vector2d(offset + in.ConsumeFloatingPointInRange<double>(-2.0, 10.0),
                               offset + in.ConsumeFloatingPointInRange<double>(-5.0, 5.0));
    t.radius = in.ConsumeFloatingPointInRange<double>(0.05, 0.6);
    t.base = in.ConsumeBool() ? -2.0 : in.ConsumeFloatingPointInRange<double>(-2.0, 3.0);
    t.top = t.base + in.ConsumeFloatingPointInRange<double>(0.1, 12.0);
    trunks.push_back(t);
  }
  std::optional<double> ground;
  if (in.ConsumeBool()) ground = in.ConsumeFloatingPointInRange<double>(-2.0, 0.5);
  CylinderForest<double>::Params fp;
  fp.ground_height = ground;
  const CylinderForest<double> forest(trunks, fp);

  State<double> start;
  start.position = Eigen::Vector3d(offset + value(in, -1.0, 2.0, 2), offset + value(in, -3, 3, 2),
                                   value(in, -0.5, 3.0, 2));
  const double speed = in.ConsumeFloatingPointInRange<double>(0.0, 3.0);
  start.velocity = speed * Eigen::Vector3d(value(in, -1, 1, 2), value(in, -1, 1, 2),
                                           in.ConsumeFloatingPointInRange<double>(-0.3, 0.3));
  start.acceleration = Eigen::Vector3d(value(in, -3, 3, 2), value(in, -3, 3, 2), 0.0);
  Eigen::Vector3d goal(offset + value(in, -2.0, 14.0, 2), offset + value(in, -5, 5, 2),
                       value(in, -0.5, 3.5, 2));
  if (in.ConsumeIntegral<std::uint8_t>() < 8) goal = start.position;

  PlannerParams p;
  // Parameters: mostly near the defaults, sometimes hostile. The resolution and node budget
  // are bounded below so that one input runs in milliseconds.
  p.dt = value(in, 0.05, 0.6, 4);
  p.resolution = in.ConsumeFloatingPointInRange<double>(0.1, 0.3);
  p.s_min = value(in, 0.2, 2.0, 4);
  p.s_max = p.s_min + value(in, 0.0, 2.0, 4);
  p.v_max = value(in, 0.5, 4.0, 4);
  p.a_max = value(in, 0.5, 4.0, 4);
  p.drone_radius = value(in, 0.0, 0.4, 4);
  p.collision_distance = p.drone_radius + value(in, 0.0, 0.5, 4);
  p.speed_distance = value(in, 0.2, 2.0, 4);
  p.horizon = in.ConsumeFloatingPointInRange<double>(1.0, 9.0);
  p.astar_max_nodes = in.ConsumeIntegralInRange<std::size_t>(1, 60000);
  p.max_retries = in.ConsumeBool() ? in.ConsumeIntegralInRange<int>(-1, 3)
                                   : in.ConsumeIntegralInRange<int>(-1, 1200);  // > 1000 invalid
  p.solver.max_iterations = in.ConsumeIntegralInRange<int>(1, 200);
  p.solver.memory = in.ConsumeIntegralInRange<int>(0, 12);  // 0 is invalid
  // Issue 15: the parameters whose size drives work or memory, near their defaults or hostile
  // (the special values include 1e300, 1e6, 0, -1, NaN, inf), and small time budgets.
  p.check_step = value(in, 0.002, 0.05, 4);
  p.dt_shrink = value(in, 0.5, 0.995, 4);  // > 0.99 invalid
  p.min_dt_fraction = value(in, 0.05, 1.0, 4);
  p.collision_weight_raise = value(in, 1.0, 8.0, 4);
  p.time_stretch = value(in, 1.05, 2.0, 4);
  p.time_budget = in.ConsumeBool() ? 60.0 : value(in, 0.001, 0.05, 4);
  if (in.ConsumeIntegral<std::uint8_t>() < 8) p.solver.memory = in.ConsumeIntegral<int>();
  if (in.ConsumeIntegral<std::uint8_t>() < 8) p.solver.past = in.ConsumeIntegral<int>();
  if (in.ConsumeIntegral<std::uint8_t>() < 8) p.a_max = value(in, 1e-6, 0.01, 64);
  if (in.ConsumeBool()) p.solver.line_search = LineSearch::lewis_overton;
  p.weights.collision = value(in, 0.0, 10.0, 2);
  p.weights.speed = value(in, 0.0, 1.0, 2);

  DefectiveField field{&forest, in.ConsumeIntegralInRange<int>(0, 5),
                       offset + in.ConsumeFloatingPointInRange<double>(-2.0, 10.0), 0.0};
  field.x_hi = field.x_lo + in.ConsumeFloatingPointInRange<double>(0.05, 4.0);
  if (in.ConsumeIntegral<std::uint8_t>() < 64) field.defect = 0;

  // Half the inputs query every sample (field_lipschitz 0); the others certify samples from
  // the 1-Lipschitz bound, which a NaN patch breaks unseen where the bound certifies (the
  // field contract; found by a 300 s run in session 7). Drawn last, so that the earlier
  // bytes of the corpus decode as before.
  const bool query_every_sample = in.ConsumeBool();
  if (query_every_sample) p.field_lipschitz = 0.0;
  // Issue 16: the field model off, at its default, or anywhere in (and beyond) its range.
  const std::uint8_t model = in.ConsumeIntegral<std::uint8_t>();
  if (model < 64)
    p.field_model_radius = 0.0;
  else if (model < 96)
    p.field_model_radius = value(in, 0.0, 0.1, 4);
  // PlannerParams::warm_start: half the inputs plan again from the first plan's state at a
  // drawn time on it (possibly moved off it), which seeds from the first plan.
  const bool warm = in.ConsumeBool();
  p.warm_start = warm;
  p.warm_start_cold_plans = in.ConsumeIntegralInRange<int>(-1, 6);  // -1 invalid
  Planner planner(p);
  const auto t0 = std::chrono::steady_clock::now();
  const PlanResult r = planner.plan(field, start, goal);
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Within its budget plus a generous allowance for the sanitizers' slowdown.
  if (Planner::check_params(p).empty())
    UNDERSTORY_FUZZ_ASSERT(wall_s <= p.time_budget + 2.0, r.message.c_str());
  const auto check = understory_test::check_plan(r, forest.trunks(), forest.params().ground_height,
                                                 start, planner.params());
  UNDERSTORY_FUZZ_ASSERT(check.error.empty(), check.error.c_str());
  // The status is consistent with what was asked.
  const bool finite_input = start.position.allFinite() && start.velocity.allFinite() &&
                            start.acceleration.allFinite() && goal.allFinite();
  // Unusable parameters: invalid_parameters, or non_finite_input when one is NaN/inf.
  if (!Planner::check_params(p).empty())
    UNDERSTORY_FUZZ_ASSERT(
        r.status == Status::invalid_parameters || r.status == Status::non_finite_input,
        to_string(r.status));
  else if (!finite_input)
    UNDERSTORY_FUZZ_ASSERT(r.status == Status::non_finite_input, to_string(r.status));
  if (r.status == Status::success && field.defect >= 1 && field.defect <= 3 && query_every_sample) {
    // A success under NaN/inf patches never touched them at the post-check samples (every
    // sample is queried when field_lipschitz is 0).
    const double duration = r.trajectory.duration();
    for (double t = 0; t <= duration; t += p.check_step)
      UNDERSTORY_FUZZ_ASSERT(std::isfinite(field(r.trajectory.position(t), nullptr)), "");
  }
  if (warm && r.status == Status::success) {
    const double tau = r.trajectory.duration() * in.ConsumeFloatingPointInRange<double>(0.0, 1.2);
    State<double> next;
    next.position = r.trajectory.position(tau) +
                    Eigen::Vector3d::Constant(in.ConsumeFloatingPointInRange<double>(-0.2, 0.2));
    next.velocity = r.trajectory.velocity(tau);
    next.acceleration = r.trajectory.acceleration(tau);
    const PlanResult again = planner.plan(field, next, goal, tau);
    const auto second = understory_test::check_plan(
        again, forest.trunks(), forest.params().ground_height, next, planner.params());
    UNDERSTORY_FUZZ_ASSERT(second.error.empty(), second.error.c_str());
    // A seeded plan is one whose warm candidate passed the post-check.
    UNDERSTORY_FUZZ_ASSERT(again.warm_start != WarmStart::seeded || again.status == Status::success,
                           to_string(again.status));
  }
  return 0;
}
