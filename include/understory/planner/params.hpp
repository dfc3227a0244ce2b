#pragma once
// Every parameter of the planner, in one struct. Defaults are the paper's Table 1 where the
// paper gives a value; the rest are documented with their reason (docs/planner.md).

#include <cstddef>

#include "understory/cost/cost_params.hpp"
#include "understory/cost/speed_limit.hpp"
#include "understory/optim/lbfgs.hpp"

/// s, the default of PlannerParams::time_budget; define it before including understory to
/// change the default of a whole program.
#ifndef UNDERSTORY_DEFAULT_TIME_BUDGET
#define UNDERSTORY_DEFAULT_TIME_BUDGET 0.05
#endif

namespace understory {

/// How the planner chooses speeds near obstacles (docs/speed_limit.md).
enum class SpeedPolicy {
  /// The paper's speed adaptation only: the goal extension's eta-weighted step and J_e, J_ea.
  /// What the reproduction tables measure.
  paper,
  /// The paper's terms plus the limit v_limit(d) of PlannerParams::speed_limit, respected by
  /// the goal extension's steps (step <= v_plan(d) dt), the back end's J_l, and the post-check
  /// (|v| <= (1 + limit_tolerance) v_limit(d) at every sample, else a time stretch, and
  /// speed_limit_exceeded after the last one).
  clearance_bounded,
};

struct PlannerParams {
  // ---- paper Table 1 ----
  double dt = 0.3;                  ///< knot spacing (s)
  double resolution = 0.1;          ///< A* lattice spacing (m), the paper's map resolution
  double s_min = 0.8;               ///< lower step speed of the goal extension (m/s)
  double s_max = 2.0;               ///< upper step speed (m/s); 3.0 in the high-speed tests
  double v_max = 2.0;               ///< velocity limit (m/s); the paper sets it to S_max
  double a_max = 2.0;               ///< acceleration limit (m/s^2)
  double collision_distance = 0.5;  ///< d_thr1 (m), the "obstacle collision radius"
  double speed_distance = 1.0;      ///< l_reduce = d_thr0 (m), speed-regulation distance
  /// Distance (m) at which the goal extension's speed reduction is complete (erratum 2: it
  /// ramps in linearly from l_reduce down to here, docs/frontend.md).
  double full_reduction_distance = 0.5;
  /// lambda1..4, lambda_a. The paper's lambda3 = 1e-5 cannot enforce the limits on a penalty
  /// of order 1 (design erratum 4); the default here is the value that keeps |v| and |a|
  /// within 5% of the limits over the planner tests and benchmarks (docs/planner.md).
  /// `CostWeights<double>{}` holds the paper's values unchanged.
  CostWeights<double> weights = paper_weights_with_feasibility(10.0);

  // ---- not in the paper ----
  double alpha = 3.0;         ///< eta steepness; EVA-planner's value
  double v_thr = 0.1;         ///< J_e's speed floor (m/s); EVA-planner's value
  double drone_radius = 0.2;  ///< hard clearance of the post-check (m)
  double horizon = 7.0;       ///< local planning horizon (m): the local goal is at most this far
  double box_margin = 1.5;    ///< A* box padding around start and local goal in x and y (m)
  /// The A* box's height band, relative to the plan (not world z): from box_below metres under
  /// the lower of start and local goal z to box_above metres over the higher one. The same
  /// box at z = 0 as at z = 10 m; box_below + box_above must be at least one resolution step
  /// (a flat band is refused by check_params, never searched as a plane).
  double box_below = 1.5;                ///< m under min(start z, local goal z)
  double box_above = 1.0;                ///< m over max(start z, local goal z)
  std::size_t astar_max_nodes = 200000;  ///< A* node budget (expanded nodes)
  double min_dt_fraction = 0.25;         ///< erratum 3: dt may shrink to this fraction of dt
  double dt_shrink = 0.8;                ///< factor per step when q0..q2 are not free
  int max_retries = 3;  ///< post-check retries (collision weight raise or time stretch)
  double collision_weight_raise = 4.0;  ///< factor on lambda2 per collision retry
  double time_stretch = 1.25;           ///< factor on dt per limit retry
  double limit_tolerance = 0.05;        ///< post-check accepts |v| <= (1+tol) v_max, same for a
  double check_step = 0.01;             ///< post-check sampling period (s)
  /// s, slack on the latest time A* and the key waypoints assume the drone reaches a point
  /// with a time-aware field (search/arrival_window.hpp, docs/moving_obstacles.md).
  double arrival_slack = 0.5;
  /// s, wall-clock budget of one plan() call, in (0, 3600]: plan() returns within it plus a
  /// small overshoot (docs/robustness.md, "Time budget") with Status::deadline_exceeded and no
  /// trajectory when it runs out. 0.05 s is half the period of a 10 Hz replanning loop,
  /// leaving the other half for the map update and control; a typical plan takes ~0.5 ms
  /// (Release). Offline and test callers that plan hard problems, or run under sanitizers,
  /// raise it so that the result does not depend on the machine's load (the test suite
  /// compiles with UNDERSTORY_DEFAULT_TIME_BUDGET=60 for that reason; the tests of the budget
  /// set it explicitly).
  double time_budget = UNDERSTORY_DEFAULT_TIME_BUDGET;
  LbfgsParameters<double> solver = default_solver_parameters();
  /// Bound L on |grad d| of the caller's field (1 for a true distance, the contract): the A*
  /// infers free nodes from it, the back end skips queries whose cost terms it proves zero
  /// and the post-check certifies samples without a query (docs/planner.md, "Field queries").
  /// Results are those of querying everywhere for any field within the bound; 0 queries
  /// every node, knot and sample. A field that breaks the bound (NaN or a jump in a patch) is
  /// not asked where the bound certifies clearance: use 0 for a field you cannot vouch for.
  double field_lipschitz = 1.0;
  /// m, in [0, 0.1]: while a control point or knot lies within this distance of its last
  /// query, the unpreconditioned back end reads its distance from the second-order Taylor
  /// model of that query (d, grad d and the Hessian, where the field gives one) instead of the
  /// field (cost/total_cost.hpp, "Field model"; docs/planner.md, "Field model"). The solver
  /// then minimises a model of J; where it stops, every modelled distance is compared with
  /// the field once, and a point where the nearest obstacle changed inside its model's ball
  /// reads the field for the rest of the optimisation ("Checked at the end"). The post-check
  /// still reads the field itself, so a success is verified exactly as without it. At the
  /// default 0.01 m, on BM_PlanBruteForce at 1000 trees/ha: field queries per plan p50 / p99
  /// 790 / 7,302 -> 360 / 1,509, CPU p50 0.27x -> 0.19x and p99 0.33x -> 0.15x of b60488f;
  /// over 830 simulated flights 827 successes against 826 without it, 2 grazes against 2,
  /// and no drift towards the trunks (per flight 443 further, 381 closer; docs/planner.md,
  /// "Field model"). 0: off, every evaluation reads the field wherever the bound does not
  /// prove a term zero. Ignored with field_lipschitz = 0 (a field not vouched for).
  double field_model_radius = 0.01;
  /// A* line of sight (static fields): when the straight segment start -> local goal passes
  /// the key waypoints' sampled test (AStarParams::line_of_sight_step = resolution / 2), it is
  /// the front end's path, without a lattice search or pruning (docs/frontend.md, "Line of
  /// sight"). CPU per plan 0.80x at 600 trees/ha, 0.90x at 1000, 0.98x at 1400 on
  /// BM_PlanBruteForce (the clear share of the problems falls with density), same exact
  /// successes; plans change where the pruned lattice path kept a bend. Off by default: the
  /// paper cells fly 300/300 with it, lengths as short or shorter, but smoothness medians
  /// 0.5% higher in two of six cells (docs/performance.md, "The front half").
  bool astar_line_of_sight = false;
  /// Warm start across replans: when the start of plan() lies within `resolution` of the
  /// previous successful plan of this Planner at start_time (a replanning loop that plans
  /// from its committed reference, as FlightManager does), the first optimisation starts
  /// from that plan's remainder, resampled at this plan's knots and continued at its end
  /// velocity as far as this plan's own extended points reach. If that candidate fails its
  /// post-check, the plan goes on from the initial fit exactly as without a warm start
  /// (PlanResult::warm_start says which). The front end still runs: it decides whether the
  /// previous plan still goes this plan's way, how far the plan reaches, and the fallback.
  /// BM_ReplanBruteForce (10 replans 0.1 s apart per problem) at 600 / 1000 / 1400 trees/ha:
  /// CPU per replan p50 0.56x / 0.53x / 0.52x, p99 0.72x / 0.98x / 0.98x, evaluations p50
  /// 105 -> 22 / 123 -> 26 / 149 -> 36, same or more exact successes. Off by default: over
  /// 830 simulated flights, 826 successes against 827, 4 grazes against 2 and 17 passes within
  /// 0.25 m of a trunk against 13, lengths 0.02-0.5% longer, integrated jerk 0.54-0.87x in the
  /// paper cells' full variant but 0.93-1.21x in the survey variant (docs/planner.md, "Warm
  /// start").
  bool warm_start = false;
  /// With warm_start: after a plan that did not continue the previous one (its candidate
  /// failed the post-check, or the path went another way), this many plans start cold before
  /// the warm start applies again, in [0, 1e6]. A map update that blocks the previous plan
  /// then gives one switch to the fresh plans, not an alternation between them and plans
  /// continued from the previous one (docs/planner.md, "Warm start"). 5 plans are 0.5 s at
  /// FlightManager's 10 Hz.
  int warm_start_cold_plans = 5;
  /// Back end on y = L^T x, L L^T = J_s's Hessian + Planner::kPreconditionerShift I
  /// (cost/jerk_preconditioner.hpp): about 5x fewer cost evaluations and field queries per
  /// plan (docs/performance.md, "Query economy"), with different plans (it goes further along
  /// the same cost). Its collision retries also read J_c at the point of the curve where the
  /// post-check found the curve inside an obstacle (cost/curve_collision_cost.hpp: its long
  /// steps can cross a trunk between control points), and a plan whose retries still leave the
  /// curve inside one is planned again by the unpreconditioned back end from the initial fit
  /// (PlanResult::unpreconditioned_fallback). Off by default: over the 300 paper-cell flights
  /// (300/300 both ways) its paths are 0.13-0.35% longer in every cell, as are those of the
  /// unpreconditioned back end run to a tighter plateau, and the issue asks for the same or
  /// better; with the ground mapped one of them stops after 1.5 m (docs/planner.md,
  /// "Preconditioned back end").
  bool precondition_back_end = false;
  /// The back end's first optimisation unpreconditioned, its post-check retries (the
  /// optimisations after the first) preconditioned as with precondition_back_end, with the
  /// same second pass (PlanResult::unpreconditioned_fallback). A plan that passes its first
  /// post-check is the unpreconditioned back end's, bit for bit; only plans that need a retry
  /// change (docs/planner.md, "Preconditioned retries"). No effect with precondition_back_end.
  bool precondition_retries = false;
  SpeedPolicy speed_policy = SpeedPolicy::paper;  ///< see SpeedPolicy
  /// v_limit(d) of the clearance_bounded policy (cost/speed_limit.hpp); unused by `paper`.
  /// The planner completes it with s_max, speed_distance, drone_radius and a_max.
  SpeedLimitParams speed_limit;

  /// A survey flight whose speed a user can state as a bound (docs/speed_limit.md): the
  /// clearance_bounded policy with the camera-derived limit at its defaults (a RealSense
  /// D435-like depth imager, 1/500 s exposure, 447 px focal length, 2 px of allowed blur;
  /// stopping from a 0.25 s reaction at a_max = 2 m/s^2 before the 0.2 m drone radius),
  /// capped at S_max = 2 m/s, the rest of the paper's Table 1 unchanged.
  /// Guarantees, for every trajectory plan() returns as a success: |v(t)| <= 1.05 v_limit(d)
  /// at every post-check sample (0.01 s), with d the planner's distance field (its map), after
  /// the braking allowance from a start already above the limit; with
  /// speed_limit.field_error set to what the field can over-read, the same of the true
  /// distance. It does not guarantee the bound for the flown state (a tracking error moves
  /// it; the planning margin is there for that and is measured, not proven, in
  /// docs/speed_limit.md), nor between samples, nor for surfaces the field does not hold.
  static PlannerParams survey() {
    PlannerParams p;
    p.speed_policy = SpeedPolicy::clearance_bounded;
    p.speed_limit.form = SpeedLimitForm::camera;
    // 0.2 below the limit where it is 0 (docs/speed_limit.md: chosen on seeds 1-25 of the
    // paper cells, checked on seeds 26-50).
    p.speed_limit.speed_margin = 0.2;
    return p;
  }

  /// v_limit(d) of the true distance d: speed_limit completed with s_max, speed_distance,
  /// drone_radius and a_max, no margins. What a flight is judged against.
  SpeedLimit<double> resolved_speed_limit() const {
    return make_speed_limit<double>(speed_limit, s_max, speed_distance, drone_radius, a_max);
  }
  /// v_limit(d - field_error) of the field's distance d: what the post-check holds every
  /// sample to.
  SpeedLimit<double> checked_speed_limit() const {
    SpeedLimit<double> s = resolved_speed_limit();
    s.shift = speed_limit.field_error;
    return s;
  }
  /// v_plan(d): checked_speed_limit() with the planning margins, what the goal extension
  /// and J_l aim at.
  SpeedLimit<double> planning_speed_limit() const {
    return checked_speed_limit().planning(speed_limit);
  }

  /// The paper's weights with lambda3 = feasibility, and lambda_l = feasibility for J_l
  /// (used only by the clearance_bounded policy; the same penalty form as J_d).
  static CostWeights<double> paper_weights_with_feasibility(double feasibility) {
    CostWeights<double> w;
    w.feasibility = feasibility;
    w.speed_limit = feasibility;
    return w;
  }
  static LbfgsParameters<double> default_solver_parameters() {
    LbfgsParameters<double> p;
    // Planning asks for the plateau stop (stopped_on_plateau, which the planner accepts and
    // then post-checks) on a 1e-4 relative plateau over 3 steps: over the 230 dense local problems
    // of docs/planner.md it cut cost evaluations from 276 to 169 per plan with the same success and
    // a slightly lower mean cost than the solver's default 1e-10 (docs/planner.md).
    p.max_iterations = 200;
    p.past = 3;
    p.delta = 1e-4;
    return p;
  }
};

}  // namespace understory
