#include <catch2/catch.hpp>

#include <cstddef>
#include <random>

#include "sphere_field.hpp"
#include "understory/cost/curve_collision_cost.hpp"
#include "understory/cost/jerk_cost.hpp"
#include "understory/cost/jerk_preconditioner.hpp"
#include "understory/cost/total_cost.hpp"

using understory::ControlPoints;
using understory::CostParams;
using understory::DistanceMemory;
using understory::TotalCost;
using understory_test::PrimitiveField;

namespace {

// A field that counts its calls, with or without the Hessian overload of the wrapped field.
struct Counted {
  const PrimitiveField<double>* field;
  std::size_t* calls;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    ++*calls;
    return (*field)(p, g);
  }
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g, Eigen::Matrix3d* h) const {
    ++*calls;
    return (*field)(p, g, h);
  }
};
struct CountedNoHessian {
  const PrimitiveField<double>* field;
  std::size_t* calls;
  double operator()(const Eigen::Vector3d& p, Eigen::Vector3d* g) const {
    ++*calls;
    return (*field)(p, g);
  }
};

PrimitiveField<double> trunks() {
  PrimitiveField<double> f;
  f.primitives.push_back({Eigen::Vector3d(2.0, 0.6, 0.0), 0.15, true});
  f.primitives.push_back({Eigen::Vector3d(4.5, -0.5, 0.0), 0.2, true});
  f.primitives.push_back({Eigen::Vector3d(6.0, 1.8, 1.0), 0.3, false});
  return f;
}

// An optimiser-like walk: q moves by shrinking random steps around a line through the
// trunks, so that points cross the thresholds both ways. Every evaluation with memory must
// give exactly (bit for bit) the value and gradient of the evaluation without it.
template <typename Field>
void walk(const Field& with, const Field& without, const std::size_t& calls_with,
          const std::size_t& calls_without, double lipschitz, bool curve_samples = false) {
  std::mt19937_64 rng(16);
  std::normal_distribution<double> normal(0.0, 1.0);
  const int n = 24;
  ControlPoints<double, 3> q(3, n);
  for (int i = 0; i < n; ++i) q.col(i) << 0.35 * i, 0.3 * normal(rng), 1.0 + 0.2 * normal(rng);
  CostParams<double> params;
  params.fixed_end = 3;
  const TotalCost<double> cost(params);
  DistanceMemory<double> memory;
  memory.lipschitz = lipschitz;
  ControlPoints<double, 3> g_with, g_without;
  understory::CostBreakdown<double> b_with, b_without;
  // J_c at points of the curve (issue 16), one set per evaluation path: the one beside the
  // memory skips with the same bound, the other queries every sample.
  understory::CurveCollisionCost<double> curve_with, curve_without;
  if (curve_samples) {
    for (const double t : {0.4, 1.3, 2.2, 2.9, 3.7, 4.6, 5.4}) {
      REQUIRE(curve_with.add(t, 0.3, n));
      REQUIRE(curve_without.add(t, 0.3, n));
    }
  }
  understory::CurveCollisionCost<double>* with_curve = curve_samples ? &curve_with : nullptr;
  understory::CurveCollisionCost<double>* without_curve = curve_samples ? &curve_without : nullptr;
  bool curve_active = false;
  for (int k = 0; k < 60; ++k) {
    const double scale = 0.3 / (1 + k);
    for (int i = 3; i < n - 3; ++i)
      q.col(i) += scale * Eigen::Vector3d(normal(rng), normal(rng), 0.3 * normal(rng));
    const double f_with = cost.evaluate(with, q, 0.3, g_with, &b_with, &memory, with_curve);
    const double f_without =
        cost.evaluate(without, q, 0.3, g_without, &b_without, nullptr, without_curve);
    REQUIRE(f_with == f_without);
    REQUIRE(b_with.collision == b_without.collision);
    REQUIRE(b_with.speed == b_without.speed);
    REQUIRE(b_with.acceleration == b_without.acceleration);
    REQUIRE((g_with.array() == g_without.array()).all());
    for (std::size_t s = 0; s < curve_without.size(); ++s)
      curve_active = curve_active || curve_without.sample(s).d <= params.collision_distance;
  }
  if (curve_samples) {
    CHECK(curve_active);  // some sample was within d_thr1 of a trunk: its term was active
    CHECK(curve_without.skipped() == 0);
    CHECK((curve_with.skipped() > 0) == (lipschitz > 0));
  }
  if (lipschitz > 0) {
    CHECK(memory.skipped_points > 0);
    CHECK(memory.skipped_knots > 0);
    CHECK(calls_with < calls_without);
  } else {
    CHECK(memory.skipped_points == 0);
    CHECK(memory.skipped_knots == 0);
    CHECK(calls_with == calls_without);
  }
}

}  // namespace

TEST_CASE("TotalCost with a DistanceMemory: exactly the value and gradient, fewer queries",
          "[cost]") {
  const PrimitiveField<double> field = trunks();
  std::size_t calls_with = 0, calls_without = 0;
  SECTION("field with a Hessian") {
    walk(Counted{&field, &calls_with}, Counted{&field, &calls_without}, calls_with, calls_without,
         1.0);
  }
  SECTION("finite-difference Hessian") {
    walk(CountedNoHessian{&field, &calls_with}, CountedNoHessian{&field, &calls_without},
         calls_with, calls_without, 1.0);
  }
  SECTION("lipschitz = 0 queries everything") {
    walk(Counted{&field, &calls_with}, Counted{&field, &calls_without}, calls_with, calls_without,
         0.0);
  }
  SECTION("with J_c at curve samples") {
    walk(Counted{&field, &calls_with}, Counted{&field, &calls_without}, calls_with, calls_without,
         1.0, true);
  }
  SECTION("with J_c at curve samples, lipschitz = 0") {
    walk(Counted{&field, &calls_with}, Counted{&field, &calls_without}, calls_with, calls_without,
         0.0, true);
  }
}

TEST_CASE("DistanceMemory: a NaN distance is never used to skip", "[cost]") {
  DistanceMemory<double> memory;
  memory.reset(5);
  ControlPoints<double, 3> at = ControlPoints<double, 3>::Zero(3, 5);
  Eigen::Matrix<double, 1, Eigen::Dynamic> d(1, 5);
  d.setConstant(std::numeric_limits<double>::quiet_NaN());
  CHECK_FALSE(memory.clears(at, d, 2, Eigen::Vector3d::Zero(), 0.5));
  d[2] = 3.0;
  CHECK(memory.clears(at, d, 2, Eigen::Vector3d(1.0, 0.0, 0.0), 0.5));        // 3 - 1 > 0.5
  CHECK_FALSE(memory.clears(at, d, 2, Eigen::Vector3d(2.5, 0.0, 0.0), 0.5));  // exactly 0.5
  CHECK_FALSE(memory.clears(memory.point_at, memory.point_d, 2, Eigen::Vector3d::Zero(), 0.5));
}

TEST_CASE("DistanceMemory: a point at exactly its last query's position is not queried again",
          "[cost]") {
  // Control points between the trunks, where every J_c, J_e and J_ea term is active, so that
  // the Lipschitz bound cannot skip them: a second evaluation at the same q (a retry's first,
  // the fixed end points) needs no query, with the identical value and gradient.
  const PrimitiveField<double> field = trunks();
  ControlPoints<double, 3> q(3, 16);
  for (int i = 0; i < 16; ++i) q.col(i) << 1.5 + 0.25 * i, 0.05 * (i % 3), 0.5;
  CostParams<double> params;
  params.fixed_end = 3;
  const TotalCost<double> cost(params);
  auto run = [&](auto counted, const std::size_t& calls) {
    DistanceMemory<double> memory;
    ControlPoints<double, 3> g1, g2;
    const double f1 = cost.evaluate(counted, q, 0.3, g1, nullptr, &memory);
    const std::size_t first = calls;
    REQUIRE(first > 0);
    const double f2 = cost.evaluate(counted, q, 0.3, g2, nullptr, &memory);
    CHECK(calls == first);  // the second evaluation asked the field nothing
    CHECK(memory.reused_points + memory.reused_knots > 0);
    CHECK(f1 == f2);
    CHECK((g1.array() == g2.array()).all());
    // Moved by 1e-9 m, a point is queried again (one rounding unit can vanish in a knot's
    // (q_{i-1} + 4 q_i + q_{i+1}) / 6).
    q(0, 8) += 1e-9;
    cost.evaluate(counted, q, 0.3, g2, nullptr, &memory);
    CHECK(calls > first);
  };
  SECTION("field with a Hessian") {
    std::size_t calls = 0;
    run(Counted{&field, &calls}, calls);
  }
  SECTION("finite-difference Hessian") {
    std::size_t calls = 0;
    run(CountedNoHessian{&field, &calls}, calls);
  }
}

TEST_CASE("DistanceMemory: a control point its knot's distance proves clear is not queried",
          "[cost]") {
  // Evenly spaced control points on a line 0.75 m from a trunk's surface at the closest: every
  // knot within d_thr0 = 1 m is active for J_e and J_ea (queried), every control point is
  // beyond d_thr1 = 0.5 m. The knot p_i = (q_{i-1} + 4 q_i + q_{i+1}) / 6 is q_i here, so its
  // fresh distance proves d(q_i) >= d(p_i) - |q_i - p_i| > 0.5 and J_c's query is saved, from
  // the first evaluation on (before: one query per control point and one per knot).
  PrimitiveField<double> field;
  field.primitives.push_back({Eigen::Vector3d(2.0, 0.9, 0.0), 0.15, true});
  ControlPoints<double, 3> q(3, 16);
  for (int i = 0; i < 16; ++i) q.col(i) << 0.25 * i, 0.0, 0.5;
  CostParams<double> params;
  params.fixed_end = 3;
  const TotalCost<double> cost(params);
  std::size_t calls_with = 0, calls_without = 0;
  DistanceMemory<double> memory;
  ControlPoints<double, 3> g_with, g_without;
  const double f_with =
      cost.evaluate(Counted{&field, &calls_with}, q, 0.3, g_with, nullptr, &memory);
  const double f_without = cost.evaluate(Counted{&field, &calls_without}, q, 0.3, g_without);
  CHECK(f_with == f_without);
  CHECK((g_with.array() == g_without.array()).all());
  CHECK(memory.cross_points == 16 - 4);  // control points 3 .. n - 2
  CHECK(2 * calls_with == calls_without);
  // Moved to 0.3 m from the trunk, the control points near it are queried again (J_c active).
  std::size_t calls_near = 0;
  ControlPoints<double, 3> q_near = q;
  q_near.row(1).setConstant(0.45);
  DistanceMemory<double> fresh;
  cost.evaluate(Counted{&field, &calls_near}, q_near, 0.3, g_with, nullptr, &fresh);
  CHECK(fresh.cross_points < 16 - 4);
  CHECK(2 * calls_near > calls_without);
}

TEST_CASE("JerkPreconditioner: L L^T is J_s's Hessian plus mu I, and its solves invert it",
          "[cost]") {
  const Eigen::Index n = 14, first = 3, m = n - 6;
  const double w_s = 10.0, mu = 1.0;
  understory::JerkPreconditioner pre;
  REQUIRE(pre.factor(first, m, n, w_s, mu));
  // J_s's Hessian on the free block, column by column from JerkCost's (exact, linear)
  // gradient: H e_j = grad(e_j) - grad(0) for the x coordinate.
  CostParams<double> params;
  params.fixed_end = 3;
  Eigen::MatrixXd hessian(m, m);
  for (Eigen::Index j = 0; j < m; ++j) {
    ControlPoints<double, 3> e = ControlPoints<double, 3>::Zero(3, n), g0, g1;
    g0.setZero(3, n);
    g1.setZero(3, n);
    understory::JerkCost<double>().evaluate(e, params, g0, w_s);
    e(0, first + j) = 1.0;
    understory::JerkCost<double>().evaluate(e, params, g1, w_s);
    for (Eigen::Index i = 0; i < m; ++i) hessian(i, j) = g1(0, first + i) - g0(0, first + i);
  }
  Eigen::MatrixXd l = Eigen::MatrixXd::Zero(m, m);
  for (Eigen::Index i = 0; i < m; ++i)
    for (Eigen::Index j = 0; j <= i; ++j) l(i, j) = pre.factor_at(i, j);
  const Eigen::MatrixXd expected = hessian + mu * Eigen::MatrixXd::Identity(m, m);
  CHECK((l * l.transpose() - expected).cwiseAbs().maxCoeff() <= 1e-12 * expected.norm());
  // The three operations per coordinate: multiply by L^T, solve with L^T and with L.
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::VectorXd x(3 * m), y(3 * m), back(3 * m), z(3 * m);
  for (Eigen::Index k = 0; k < 3 * m; ++k) x[k] = normal(rng);
  pre.multiply_lt(x.data(), y.data());
  pre.solve_lt(y.data(), back.data());
  CHECK((back - x).cwiseAbs().maxCoeff() <= 1e-12);
  pre.solve_l(x.data(), z.data());
  for (int c = 0; c < 3; ++c) {
    Eigen::VectorXd xc(m), yc(m), zc(m);
    for (Eigen::Index i = 0; i < m; ++i) {
      xc[i] = x[3 * i + c];
      yc[i] = y[3 * i + c];
      zc[i] = z[3 * i + c];
    }
    CHECK((l.transpose() * xc - yc).cwiseAbs().maxCoeff() <= 1e-12 * yc.norm());
    CHECK((l * zc - xc).cwiseAbs().maxCoeff() <= 1e-12 * xc.norm());
  }
  // The planner's objective in y, J(L^-T y) with gradient L^-1 grad_x J, against central
  // differences of J along random directions (J_s with the forest's terms).
  const PrimitiveField<double> field = trunks();
  ControlPoints<double, 3> q(3, n);
  for (Eigen::Index i = 0; i < n; ++i) q.col(i) << 1.5 + 0.4 * i, 0.1 * normal(rng), 0.5;
  const TotalCost<double> cost(params);
  auto f_of_y = [&](const Eigen::VectorXd& yv, Eigen::VectorXd* grad) {
    ControlPoints<double, 3> qq = q, g;
    pre.solve_lt(yv.data(), qq.col(first).data());
    const double f = cost.evaluate(field, qq, 0.3, g);
    if (grad) {
      grad->resize(3 * m);
      pre.solve_l(g.col(first).data(), grad->data());
    }
    return f;
  };
  Eigen::VectorXd y0(3 * m), grad;
  pre.multiply_lt(q.col(first).data(), y0.data());
  f_of_y(y0, &grad);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd dir(3 * m);
    for (Eigen::Index k = 0; k < 3 * m; ++k) dir[k] = normal(rng);
    dir.normalize();
    const double h = 1e-6;
    const double fd = (f_of_y(y0 + h * dir, nullptr) - f_of_y(y0 - h * dir, nullptr)) / (2 * h);
    CHECK(fd == Approx(grad.dot(dir)).epsilon(1e-5).margin(1e-7));
  }
  // Without a shift and without J_s there is nothing to factor.
  CHECK_FALSE(pre.factor(first, m, n, 0.0, 0.0));
}

TEST_CASE("DistanceMemory field model: within its Taylor bound of the field", "[cost]") {
  // One trunk (no kink): d = rho - R with rho the distance to the axis, whose third
  // directional derivative is at most 3 / rho^2, so the second-order model at x0 is within
  // |e|^3 / (2 rho_min^2) of d at x0 + e, and its gradient within 3 |e|^2 / (2 rho_min^2),
  // rho_min the least rho on the segment (>= rho(x0) - |e|).
  PrimitiveField<double> field;
  field.primitives.push_back({Eigen::Vector3d(2.0, 0.6, 0.0), 0.15, true});
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const double radius = 0.01;  // m, PlannerParams' default
  DistanceMemory<double> memory;
  memory.reset(1);
  memory.model_radius = radius;
  double worst_d = 0.0, worst_g = 0.0;  // error / bound
  for (int k = 0; k < 2000; ++k) {
    // x0 between 0.03 m and 1 m from the surface, e anywhere in the model's ball.
    const double s = 0.03 + 0.97 * (0.5 + 0.5 * uniform(rng));
    const double angle = 3.14159 * uniform(rng);
    const Eigen::Vector3d x0 = Eigen::Vector3d(2.0, 0.6, 0.0) +
                               (0.15 + s) * Eigen::Vector3d(std::cos(angle), std::sin(angle), 0.0) +
                               Eigen::Vector3d(0.0, 0.0, 1.0 + uniform(rng));
    Eigen::Vector3d e(uniform(rng), uniform(rng), uniform(rng));
    e *= radius * std::abs(uniform(rng)) / e.norm();
    Eigen::Vector3d g0, g;
    Eigen::Matrix3d h0;
    const double d0 = field(x0, &g0, &h0);
    memory.record_point(0, x0, d0, g0, h0);
    memory.commit();
    REQUIRE(memory.models(memory.point_at, memory.point_d, memory.point_exact_only, 0, x0 + e));
    Eigen::Vector3d g_model;
    const double d_model = DistanceMemory<double>::model(
        memory.point_at, memory.point_d, memory.point_g, memory.point_h, 0, x0 + e, g_model);
    const double d = field(Eigen::Vector3d(x0 + e), &g);
    const double rho_min = 0.15 + s - e.norm();
    const double e3 = std::pow(e.norm(), 3), e2 = e.squaredNorm();
    worst_d = std::max(worst_d, std::abs(d_model - d) / (e3 / (2 * rho_min * rho_min) + 1e-15));
    worst_g = std::max(worst_g, (g_model - g).norm() / (3 * e2 / (2 * rho_min * rho_min) + 1e-14));
  }
  CHECK(worst_d <= 1.0);
  CHECK(worst_g <= 1.0);
  // Beyond the radius, or with the model off, no model.
  memory.model_radius = radius;
  CHECK_FALSE(memory.models(memory.point_at, memory.point_d, memory.point_exact_only, 0,
                            memory.point_at.col(0) + Eigen::Vector3d(0.0, 0.0, 1.01 * radius)));
  memory.model_radius = 0.0;
  CHECK_FALSE(memory.models(memory.point_at, memory.point_d, memory.point_exact_only, 0,
                            memory.point_at.col(0)));
}

namespace {

// Control points between the trunks, every J_c, J_e and J_ea term active.
ControlPoints<double, 3> between_the_trunks() {
  ControlPoints<double, 3> q(3, 16);
  for (int i = 0; i < 16; ++i) q.col(i) << 1.5 + 0.25 * i, 0.05 * (i % 3), 0.5;
  return q;
}

}  // namespace

TEST_CASE("DistanceMemory field model: queries wait for commit(), then the model serves them",
          "[cost]") {
  const PrimitiveField<double> field = trunks();
  ControlPoints<double, 3> q = between_the_trunks();
  CostParams<double> params;
  params.fixed_end = 3;
  const TotalCost<double> cost(params);
  std::size_t calls = 0;
  const Counted counted{&field, &calls};
  DistanceMemory<double> memory;
  memory.model_radius = 0.01;
  ControlPoints<double, 3> g;
  cost.evaluate(counted, q, 0.3, g, nullptr, &memory);
  const std::size_t first = calls;
  REQUIRE(first > 0);
  // Nothing is remembered before commit(): the same evaluation queries the same again.
  CHECK_FALSE(memory.knot_d.array().isFinite().any());
  cost.evaluate(counted, q, 0.3, g, nullptr, &memory);
  CHECK(calls == 2 * first);
  memory.commit();
  CHECK(memory.knot_d.array().isFinite().any());
  // Moved by up to 5 mm (knots by as much at most), every active term reads the model.
  std::mt19937_64 rng(18);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  ControlPoints<double, 3> moved = q;
  for (int i = 3; i < 13; ++i)
    moved.col(i) +=
        0.005 / std::sqrt(3.0) * Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng));
  understory::CostBreakdown<double> b_model, b_exact;
  ControlPoints<double, 3> g_exact;
  const double f_model = cost.evaluate(counted, moved, 0.3, g, &b_model, &memory);
  CHECK(calls == 2 * first);
  CHECK(memory.modelled_points > 0);
  CHECK(memory.modelled_knots > 0);
  const double f_exact = cost.evaluate(field, moved, 0.3, g_exact, &b_exact);
  // A model, not the field: close (d within ~1e-7 m here), not equal.
  CHECK(f_model != f_exact);
  CHECK(std::abs(f_model - f_exact) <= 1e-5 * std::abs(f_exact));
  CHECK((g - g_exact).norm() <= 1e-3 * g_exact.norm());
}

TEST_CASE("DistanceMemory field model: the modelled cost's gradient matches central differences",
          "[cost][gradient]") {
  // Between commits the model is one smooth function of q (the queries the line search relies
  // on): its analytic gradient, term by term and summed, against central differences at
  // random points inside the model's ball, where no evaluation queries the field.
  const PrimitiveField<double> field = trunks();
  const ControlPoints<double, 3> q = between_the_trunks();
  std::mt19937_64 rng(19);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  struct Term {
    const char* name;
    double understory::CostWeights<double>::*weight;
  };
  const Term terms[] = {{"collision", &understory::CostWeights<double>::collision},
                        {"speed", &understory::CostWeights<double>::speed},
                        {"acceleration", &understory::CostWeights<double>::acceleration},
                        {"sum", nullptr}};
  for (const Term& term : terms) {
    CostParams<double> params;
    params.fixed_end = 3;
    if (term.weight != nullptr) {
      const double keep = params.weights.*term.weight;
      params.weights = understory::CostWeights<double>{};
      params.weights.smoothness = params.weights.collision = params.weights.feasibility = 0.0;
      params.weights.speed = params.weights.acceleration = params.weights.speed_limit = 0.0;
      params.weights.*term.weight = keep;
    }
    const TotalCost<double> cost(params);
    for (int trial = 0; trial < 5; ++trial) {
      std::size_t calls = 0;
      const Counted counted{&field, &calls};
      DistanceMemory<double> memory;
      memory.model_radius = 0.01;
      ControlPoints<double, 3> g;
      cost.evaluate(counted, q, 0.3, g, nullptr, &memory);
      memory.commit();
      const std::size_t anchored = calls;
      ControlPoints<double, 3> x = q;
      for (int i = 3; i < 13; ++i)
        x.col(i) +=
            0.004 / std::sqrt(3.0) * Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng));
      cost.evaluate(counted, x, 0.3, g, nullptr, &memory);
      const double step = 1e-6;
      ControlPoints<double, 3> fd = ControlPoints<double, 3>::Zero(3, x.cols()), unused;
      for (int i = 3; i < 13; ++i) {
        for (int c = 0; c < 3; ++c) {
          ControlPoints<double, 3> plus = x, minus = x;
          plus(c, i) += step;
          minus(c, i) -= step;
          fd(c, i) = (cost.evaluate(counted, plus, 0.3, unused, nullptr, &memory) -
                      cost.evaluate(counted, minus, 0.3, unused, nullptr, &memory)) /
                     (2 * step);
        }
      }
      INFO(term.name << " trial " << trial);
      CHECK(calls == anchored);  // every evaluation after the first read the model
      const double scale = std::max(fd.norm(), 1e-6);
      CHECK((g.middleCols(3, 10) - fd.middleCols(3, 10)).norm() <= 1e-6 * scale);
      CHECK(fd.norm() > 0.0);
    }
  }
}

TEST_CASE("DistanceMemory model check: where the nearest trunk changes, the field, then no model",
          "[cost]") {
  // Two trunks 1 m apart, the points 4 mm on one side of the plane between them: their models
  // are anchored on the nearer trunk. 4 mm across the plane the other trunk is nearer: the
  // model over-reads d by ~8 mm there, and its gradient points the wrong way in y.
  PrimitiveField<double> field;
  field.primitives.push_back({Eigen::Vector3d(2.5, 0.5, 0.0), 0.15, true});
  field.primitives.push_back({Eigen::Vector3d(2.5, -0.5, 0.0), 0.15, true});
  CostParams<double> params;
  params.fixed_end = 3;
  const TotalCost<double> cost(params);
  auto line_at = [](double y) {
    ControlPoints<double, 3> q(3, 16);
    for (int i = 0; i < 16; ++i) q.col(i) << 0.6 + 0.25 * i, y, 0.5;
    return q;
  };
  for (const bool across : {false, true}) {
    INFO((across ? "across the plane" : "on the same side"));
    std::size_t calls = 0;
    const Counted counted{&field, &calls};
    DistanceMemory<double> memory;
    memory.model_radius = 0.01;
    ControlPoints<double, 3> g, g_exact;
    cost.evaluate(counted, line_at(0.004), 0.3, g, nullptr, &memory);
    memory.commit();
    // Same side: 4 mm further from the plane, where the models are within their Taylor bound.
    const ControlPoints<double, 3> moved = line_at(across ? -0.004 : 0.008);
    const double f_exact = cost.evaluate(field, moved, 0.3, g_exact);
    const std::size_t anchored = calls;
    const double f_model = cost.evaluate(counted, moved, 0.3, g, nullptr, &memory);
    CHECK(calls == anchored);
    REQUIRE(memory.modelled_points > 0);
    REQUIRE(memory.modelled_knots > 0);
    CHECK((std::abs(f_model - f_exact) > 1e-3 * std::abs(f_exact)) == across);
    // The check queries every column the model would serve: the exact cost, bit for bit.
    memory.check_models = true;
    const std::size_t modelled = memory.modelled_points + memory.modelled_knots;
    const double f_checked = cost.evaluate(counted, moved, 0.3, g, nullptr, &memory);
    memory.check_models = false;
    memory.commit();
    CHECK(calls - anchored == modelled);
    CHECK(f_checked == f_exact);
    CHECK((g.array() == g_exact.array()).all());
    const double exact_only = memory.point_exact_only.sum() + memory.knot_exact_only.sum();
    CHECK(static_cast<double>(memory.model_disagreements) == exact_only);
    if (!across) {
      CHECK(memory.model_disagreements == 0);
      continue;
    }
    // Every modelled column disagreed (the points' and knots' y flips sign across the plane).
    CHECK(memory.model_disagreements == modelled);
    // Exact-only until reset(): within 1 mm of the new queries the columns read the field.
    const std::size_t before = calls, modelled_before = memory.modelled_points;
    const ControlPoints<double, 3> nudged = line_at(-0.0045);
    const double f_nudged = cost.evaluate(counted, nudged, 0.3, g, nullptr, &memory);
    CHECK(calls - before == modelled);
    CHECK(memory.modelled_points == modelled_before);
    CHECK(f_nudged == cost.evaluate(field, nudged, 0.3, g_exact));
    memory.reset(16);
    CHECK(memory.point_exact_only.sum() == 0.0);
    CHECK(memory.model_disagreements == 0);
  }
}
