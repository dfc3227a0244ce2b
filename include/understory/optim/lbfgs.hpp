#pragma once
// Bundled limited-memory BFGS for the back end (paper sec. 3.2). The two-loop recursion is
// Nocedal & Wright, "Numerical Optimization", 2nd ed., Alg. 7.4, with H0 = gamma I,
// gamma = s'y / y'y of the newest pair (eq. 7.20). Robustness rules, each because an
// established solver fails without it (docs/optimizer.md lists the issue-tracker cases):
// * a non-finite f or gradient inside a line search shrinks the step (line_search.hpp);
//   non-finite at the start is the status non_finite_input;
// * a curvature pair is stored only if s'y > curvature_epsilon |s| |y|, i.e. the angle
//   between s and y is safely below 90 degrees, which keeps H positive definite and
//   bounded independently of how small the gradient is;
// * the first step and every restart try x - g / |g| (a unit-length steepest-descent step),
//   since no curvature is known yet to scale it (alternatives measured and rejected:
//   docs/optimizer.md, "What was tried"); the first line search uses the tighter curvature
//   constant first_wolfe, so the first pair measures curvature near the minimiser along -g;
// * a failed line search clears the memory and retries once from steepest descent;
// * no exceptions, no heap allocation after the buffers are sized for a dimension.

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>
#include <utility>

#include <Eigen/Core>

#include "understory/optim/line_search.hpp"

namespace understory {

/// How minimize() ended and what it showed. Only converged_gradient is convergence (a
/// first-order certificate at the returned x); every other status says only what it names.
enum class LbfgsStatus {
  /// |g(x)| <= max(gradient_tolerance, relative_tolerance |x|) at the returned x: the one
  /// status that certifies a (first-order) stationary point.
  converged_gradient,
  /// Asked for (past > 0): f fell by at most delta max(1, |f|) over the last `past` accepted
  /// steps. Shows that progress slowed, not that x is near a minimiser (Meyer's function with
  /// past 3, delta 1e-4 stops here after 6 evaluations at f = 7.0e6; its minimum is 87.95,
  /// which the defaults reach with converged_gradient). Not converged().
  stopped_on_plateau,
  max_iterations,      ///< max_iterations accepted steps, none passing the gradient test
  line_search_failed,  ///< no decrease along the L-BFGS direction nor along steepest descent
  non_finite_input,    ///< x, f(x) or grad f(x) at the start is NaN or inf
  cancelled,  ///< the progress callback returned false, or the Deadline's cancel flag was set
  /// a LbfgsParameters field is out of range (invalid_reason() names it), or the solver's
  /// buffers for this dimension would exceed max_buffer_bytes or could not be allocated
  /// (std::bad_alloc, caught); x untouched, f not evaluated
  invalid_parameters,
  stalled,  ///< f did not improve for max_stalled_iterations steps: changes are rounding noise
  /// the Deadline's time ran out; x is the best point evaluated (f(x) <= f(x0))
  deadline_exceeded,
};

constexpr const char* to_string(LbfgsStatus status) {
  switch (status) {
    case LbfgsStatus::converged_gradient:
      return "converged_gradient";
    case LbfgsStatus::stopped_on_plateau:
      return "stopped_on_plateau";
    case LbfgsStatus::max_iterations:
      return "max_iterations";
    case LbfgsStatus::line_search_failed:
      return "line_search_failed";
    case LbfgsStatus::non_finite_input:
      return "non_finite_input";
    case LbfgsStatus::cancelled:
      return "cancelled";
    case LbfgsStatus::invalid_parameters:
      return "invalid_parameters";
    case LbfgsStatus::stalled:
      return "stalled";
    case LbfgsStatus::deadline_exceeded:
      return "deadline_exceeded";
  }
  return "unknown";
}

/// Solver parameters. Tolerances, the Armijo constant and step bounds are LBFGSpp and
/// liblbfgs defaults, so results compare directly, and the 40-trial line-search budget is
/// liblbfgs'; memory is 8 (theirs: 6). As in theirs, the plateau test is off by default: the
/// solver stops on the gradient test, and a caller on a budget (the planner) asks for the
/// plateau stop with past > 0. The curvature constants differ from theirs (0.9), see below.
/// Upper bounds keep the work and memory of one call bounded (invalid_reason()).
template <typename Scalar = double>
struct LbfgsParameters {
  static constexpr int kMaxMemory = 256;             ///< largest memory accepted
  static constexpr int kMaxPast = 10000;             ///< largest past accepted
  static constexpr int kMaxIterations = 10000000;    ///< largest max_iterations accepted
  static constexpr int kMaxLineSearchTrials = 1000;  ///< largest max_line_search_trials

  int memory = 8;  ///< curvature pairs kept, in [1, kMaxMemory]
  /// Converged when |g|_2 <= max(gradient_tolerance, relative_tolerance |x|_2) (units of
  /// f per unit of x). Both >= 0.
  Scalar gradient_tolerance = Scalar(1e-5);
  Scalar relative_tolerance = Scalar(1e-5);
  /// Plateau stop (status stopped_on_plateau, not convergence): when
  /// |f_{k-past} - f_k| <= delta max(1, |f_k|, |f_{k-past}|). past = 0 (the default) disables
  /// it. past in [0, kMaxPast], delta >= 0.
  int past = 0;
  Scalar delta = Scalar(1e-10);
  /// Accepted steps, in [1, kMaxIterations]. There is no unlimited setting: on a cost with a
  /// non-finite region the iterates can creep along its border for ever (docs/robustness.md,
  /// the NaN-wall finding), and a planner must return on time.
  int max_iterations = 1000;
  /// trial points per line search (evaluations, minus trials that round to the start), in
  /// [1, kMaxLineSearchTrials]
  int max_line_search_trials = 40;
  Scalar armijo = Scalar(1e-4);  ///< c1, sufficient decrease, in (0, 1/2]
  /// c2 of the strong-Wolfe (More-Thuente) search, in (armijo, 1), for every search after the
  /// first. At 0.9999 a unit quasi-Newton step with sufficient decrease is kept unless |phi'|
  /// did not shrink; at 0.9 (LBFGSpp, liblbfgs) the search refines it until |phi'| drops by
  /// 10%, which on the planner's cost buys no progress: voxel field 180 -> 141 evaluations per
  /// plan, 97 -> 99/100 successes; MGH 1768 -> 1745 evaluations (docs/optimizer.md).
  Scalar wolfe = Scalar(0.9999);
  /// c2 of the weak-Wolfe (Lewis-Overton) search, in (armijo, 1). Stays 0.9: from 0.95 up the
  /// float Watson problem ends line_search_failed at |g| 2.7e-4 > 1e-4 (tests/optim/test_mgh).
  Scalar weak_wolfe = Scalar(0.9);
  /// c2 of the first line search only (either search), in (armijo, 1); wolfe or weak_wolfe
  /// to disable. Its direction is -g and its first trial a unit-length guess with no
  /// curvature behind it, and the pair it produces sets the scaling gamma = s'y / y'y of every
  /// later step until newer pairs arrive. 0.1 is the value Nocedal & Wright (sec. 3.1) give
  /// for directions that are not quasi-Newton (nonlinear CG). Restarts keep wolfe or
  /// weak_wolfe: they follow a failed search, usually at the rounding floor, where a tight
  /// search spends trials on differences f cannot resolve (docs/optimizer.md).
  Scalar first_wolfe = Scalar(0.1);
  Scalar min_step = Scalar(1e-20);  ///< line-search step bounds, 0 < min_step < max_step
  Scalar max_step = Scalar(1e20);
  /// Pair acceptance s'y > curvature_epsilon |s| |y|, i.e. cos(s, y) above rounding; default
  /// machine epsilon. Larger values discard the nearly orthogonal pairs that badly scaled
  /// problems depend on (Powell badly scaled needs 20x more evaluations at 1.5e-8).
  Scalar curvature_epsilon = std::numeric_limits<Scalar>::epsilon();
  /// Relative rounding level of f: a trial within value_noise |f| above the start counts as
  /// "no change" and the slope test alone decides (line_search.hpp). >= 0; 0 disables.
  Scalar value_noise = Scalar(10) * std::numeric_limits<Scalar>::epsilon();
  /// Steps accepted on rounding noise (value_noise) can wander without lowering f; after this
  /// many consecutive steps without a new best f the solver stops with status stalled. >= 1.
  int max_stalled_iterations = 10;
  LineSearch line_search = LineSearch::more_thuente;
  /// Bytes of solver buffers (2 (memory + 1) + 8 vectors of the dimension) above which a
  /// call is refused with invalid_parameters instead of risking std::bad_alloc. 1 GiB.
  double max_buffer_bytes = 1073741824.0;

  /// Null when every field is in range, else a sentence naming the first bad field and its
  /// valid range.
  const char* invalid_reason() const {
    using std::isfinite;
    const Scalar reals[] = {
        gradient_tolerance, relative_tolerance, delta,    armijo,   wolfe,
        weak_wolfe,         first_wolfe,        min_step, max_step, curvature_epsilon,
        value_noise};
    for (Scalar v : reals)
      if (!isfinite(v)) return "a solver parameter is NaN or inf";
    if (!(memory >= 1 && memory <= kMaxMemory)) return "solver.memory must be in [1, 256]";
    if (!(past >= 0 && past <= kMaxPast)) return "solver.past must be in [0, 10000]";
    if (!(max_iterations >= 1 && max_iterations <= kMaxIterations))
      return "solver.max_iterations must be in [1, 1e7]";
    if (!(max_line_search_trials >= 1 && max_line_search_trials <= kMaxLineSearchTrials))
      return "solver.max_line_search_trials must be in [1, 1000]";
    if (!(max_stalled_iterations >= 1)) return "solver.max_stalled_iterations must be >= 1";
    if (!(gradient_tolerance >= Scalar(0) && relative_tolerance >= Scalar(0)))
      return "solver.gradient_tolerance and relative_tolerance must be >= 0";
    if (!(delta >= Scalar(0))) return "solver.delta must be >= 0";
    if (!(armijo > Scalar(0) && armijo <= Scalar(0.5))) return "solver.armijo must be in (0, 0.5]";
    if (!(wolfe > armijo && wolfe < Scalar(1))) return "solver.wolfe must be in (armijo, 1)";
    if (!(weak_wolfe > armijo && weak_wolfe < Scalar(1)))
      return "solver.weak_wolfe must be in (armijo, 1)";
    if (!(first_wolfe > armijo && first_wolfe < Scalar(1)))
      return "solver.first_wolfe must be in (armijo, 1)";
    if (!(min_step > Scalar(0) && max_step > min_step))
      return "need 0 < solver.min_step < solver.max_step (finite)";
    if (!(curvature_epsilon >= Scalar(0) && value_noise >= Scalar(0)))
      return "solver.curvature_epsilon and value_noise must be >= 0";
    if (!(max_buffer_bytes > 0.0) || !std::isfinite(max_buffer_bytes))
      return "solver.max_buffer_bytes must be > 0 and finite";
    return nullptr;
  }
  bool valid() const { return invalid_reason() == nullptr; }

  /// Bytes minimize() allocates for dimension n (its buffers).
  double buffer_bytes(Eigen::Index n) const {
    return double(sizeof(Scalar)) * double(n) * (2.0 * (double(memory) + 1.0) + 8.0);
  }
};

template <typename Scalar = double>
struct LbfgsResult {
  LbfgsStatus status = LbfgsStatus::invalid_parameters;
  Scalar f = std::numeric_limits<Scalar>::quiet_NaN();  ///< f at the returned x (best seen)
  int iterations = 0;                                   ///< accepted steps
  int evaluations = 0;  ///< calls of the objective, line searches included
  Scalar gradient_norm = std::numeric_limits<Scalar>::quiet_NaN();  ///< |g|_2 at x
  int restarts = 0;  ///< line-search failures recovered by a steepest-descent retry

  /// The gradient test passed at x (stopped_on_plateau is not convergence).
  bool converged() const { return status == LbfgsStatus::converged_gradient; }
  explicit operator bool() const { return converged(); }
};

template <typename Scalar = double>
class Lbfgs {
 public:
  using VectorX = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  using MatrixX = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;

  explicit Lbfgs(LbfgsParameters<Scalar> params = {}) : params_(params) {}

  const LbfgsParameters<Scalar>& parameters() const { return params_; }

  /// Minimises f from x. f: Scalar f(const VectorX& x, VectorX& grad), grad already sized.
  /// On return x holds the best point seen; on converged_gradient, the point that passed the
  /// test (its f is within value_noise |f| of the lowest seen).
  template <typename Objective>
  LbfgsResult<Scalar> minimize(Objective&& f, VectorX& x) {
    return minimize(std::forward<Objective>(f), x,
                    [](int, const VectorX&, Scalar, const VectorX&) { return true; });
  }

  /// As above; progress(iteration, x, f, grad) -> bool is called after every accepted step,
  /// and returning false stops with status cancelled. `deadline` is read (Deadline::expired)
  /// before every evaluation, line-search trials included: on expiry the status is
  /// deadline_exceeded (or cancelled, for its flag) and x the best point evaluated; expired
  /// before the first evaluation, x is untouched and f not evaluated. An objective may poll
  /// the same deadline itself and return NaN once it has expired (the planner's does, once
  /// per field query): that ends as deadline_exceeded (or cancelled), not non_finite_input.
  template <typename Objective, typename Callback>
  LbfgsResult<Scalar> minimize(Objective&& f, VectorX& x, Callback&& progress,
                               const Deadline& deadline = no_deadline()) {
    LbfgsResult<Scalar> result;
    if (!params_.valid()) return result;
    const Eigen::Index n = x.size();
    if (!(params_.buffer_bytes(n) <= params_.max_buffer_bytes)) return result;
    if (!resize(n)) return result;  // allocation failed: invalid_parameters, x untouched
    if (!x.allFinite()) {
      result.status = LbfgsStatus::non_finite_input;
      return result;
    }
    const Deadline* watch = deadline.active() ? &deadline : nullptr;
    auto stop_status = [&]() {
      return deadline.state() == DeadlineState::cancelled ? LbfgsStatus::cancelled
                                                          : LbfgsStatus::deadline_exceeded;
    };
    if (watch != nullptr && watch->expired()) {
      result.status = stop_status();
      return result;
    }

    Scalar fx = f(static_cast<const VectorX&>(x), grad_);
    result.evaluations = 1;
    result.f = fx;
    if (!std::isfinite(fx) || !grad_.allFinite()) {
      // An objective that polls the deadline itself may end an evaluation early with NaN
      // (the planner's does): then the deadline, not the input, is what happened.
      result.status = expired_now(watch) ? stop_status() : LbfgsStatus::non_finite_input;
      return result;
    }
    Scalar gnorm = grad_.norm();
    result.gradient_norm = gnorm;
    if (gradient_converged(gnorm, x)) {
      result.status = LbfgsStatus::converged_gradient;
      return result;
    }

    const int m = params_.memory;
    const int ring = m + 1;  // one spare column receives the candidate pair
    int stored = 0;          // pairs in memory
    int newest = -1;         // column of the newest pair
    Scalar gamma = Scalar(1);
    if (params_.past > 0) past_f_(0) = fx;

    LineSearchSettings<Scalar> ls;
    ls.armijo = params_.armijo;
    ls.min_step = params_.min_step;
    ls.max_step = params_.max_step;
    ls.max_trials = params_.max_line_search_trials;
    ls.value_noise = params_.value_noise;
    ls.deadline = watch;
    // The line search may accept a point above f by rounding noise; keep the best point.
    Scalar best_f = fx;
    int stalled = 0;  // consecutive steps without a new best f
    best_x_ = x;
    best_grad_ = grad_;

    direction_ = -grad_;
    Scalar step = steepest_step();
    bool steepest = true;

    for (;;) {
      if (!(grad_.dot(direction_) < Scalar(0))) {
        // Rounding made the quasi-Newton direction non-descent: restart.
        if (steepest) {
          result.status = expired_now(watch) ? stop_status() : LbfgsStatus::line_search_failed;
          break;
        }
        stored = 0;
        direction_ = -grad_;
        step = steepest_step();
        steepest = true;
        continue;
      }
      step = std::max(ls.min_step, std::min(ls.max_step, step));
      ls.wolfe = result.iterations == 0                            ? params_.first_wolfe
                 : params_.line_search == LineSearch::more_thuente ? params_.wolfe
                                                                   : params_.weak_wolfe;
      x_previous_ = x;
      grad_previous_ = grad_;
      const Scalar f_previous = fx;
      const LineSearchResult<Scalar> search =
          params_.line_search == LineSearch::more_thuente
              ? more_thuente_search(f, x_previous_, f_previous, grad_previous_, direction_, step,
                                    ls, x, grad_, fx, ls_buffers_)
              : lewis_overton_search(f, x_previous_, f_previous, grad_previous_, direction_, step,
                                     ls, x, grad_, fx, ls_buffers_);
      result.evaluations += search.evaluations;
      if (search.status == LineSearchStatus::stopped) {
        // x is the best trial (or the start); the best-point logic below keeps the lowest.
        if (search.step > Scalar(0)) ++result.iterations;
        if (fx < best_f) {
          best_f = fx;
          best_x_ = x;
          best_grad_ = grad_;
        }
        result.status = stop_status();
        break;
      }
      if (search.status == LineSearchStatus::no_decrease) {
        // x, grad_, fx are back at the start of the search.
        if (!steepest) {
          ++result.restarts;
          stored = 0;
          direction_ = -grad_;
          step = steepest_step();
          steepest = true;
          continue;
        }
        result.status = expired_now(watch) ? stop_status() : LbfgsStatus::line_search_failed;
        break;
      }
      ++result.iterations;
      gnorm = grad_.norm();
      if (fx < best_f) {
        best_f = fx;
        best_x_ = x;
        best_grad_ = grad_;
        stalled = 0;
      } else {
        ++stalled;
      }

      if (!progress(result.iterations, static_cast<const VectorX&>(x), fx,
                    static_cast<const VectorX&>(grad_))) {
        result.status = LbfgsStatus::cancelled;
        break;
      }
      if (gradient_converged(gnorm, x)) {
        result.status = LbfgsStatus::converged_gradient;
        break;
      }
      if (params_.past > 0) {
        const int slot = result.iterations % params_.past;
        if (result.iterations >= params_.past) {
          const Scalar f_past = past_f_(slot);
          using std::abs;
          const Scalar scale = std::max({Scalar(1), abs(fx), abs(f_past)});
          if (abs(f_past - fx) <= params_.delta * scale) {
            result.status = LbfgsStatus::stopped_on_plateau;
            break;
          }
        }
        past_f_(slot) = fx;
      }
      if (stalled >= params_.max_stalled_iterations) {
        result.status = LbfgsStatus::stalled;
        break;
      }
      if (result.iterations >= params_.max_iterations) {
        result.status = LbfgsStatus::max_iterations;
        break;
      }

      // Candidate pair, written into the spare column; it becomes the newest pair only if
      // accepted, so a rejected pair never overwrites a stored one.
      const int slot = (newest + 1 + ring) % ring;
      s_.col(slot) = x - x_previous_;
      y_.col(slot) = grad_ - grad_previous_;
      const Scalar sy = s_.col(slot).dot(y_.col(slot));
      const Scalar yy = y_.col(slot).squaredNorm();
      const Scalar ss = s_.col(slot).squaredNorm();
      using std::sqrt;
      if (sy > params_.curvature_epsilon * sqrt(ss * yy) && std::isfinite(sy) && yy > Scalar(0)) {
        newest = slot;
        rho_(slot) = Scalar(1) / sy;
        gamma = sy / yy;
        stored = std::min(stored + 1, m);
      }

      if (stored == 0) {
        direction_ = -grad_;
        step = steepest_step();
        steepest = true;
        continue;
      }
      two_loop(stored, newest, ring, gamma);
      step = Scalar(1);
      steepest = false;
    }
    // A point that passed the gradient test is returned even if an earlier point was lower
    // by rounding noise: its gradient is the better certificate.
    if (best_f < fx && result.status != LbfgsStatus::converged_gradient) {
      x = best_x_;
      grad_ = best_grad_;
      fx = best_f;
    }
    result.f = fx;
    result.gradient_norm = grad_.norm();
    return result;
  }

 private:
  // First trial step along -grad_ when no curvature is known: a unit-length move, 1 / |g|_2.
  // grad_ is nonzero here (the gradient test has failed).
  Scalar steepest_step() const { return Scalar(1) / grad_.norm(); }

  // True when the deadline has already been seen expired (by this solver or by an objective
  // that polls it): reads no clock, so it never turns a finished run into a late one.
  static bool expired_now(const Deadline* watch) {
    return watch != nullptr && watch->state() != DeadlineState::running;
  }

  bool gradient_converged(Scalar gnorm, const VectorX& x) const {
    return gnorm <= std::max(params_.gradient_tolerance, params_.relative_tolerance * x.norm());
  }

  // Sizes every buffer once per dimension; a call with the same n allocates nothing.
  // False when an allocation failed; the buffers are then all empty, never half-resized.
  // Eigen's resize of a non-empty matrix frees its storage before allocating the new one and
  // keeps the freed pointer if that allocation throws (a double free at destruction), so
  // every buffer is emptied first (which frees without allocating) and then sized.
  bool resize(Eigen::Index n) {
    if (grad_.size() == n && s_.cols() == params_.memory + 1 &&
        past_f_.size() == std::max(params_.past, 1)) {
      return true;
    }
    VectorX* vectors[] = {&grad_,
                          &grad_previous_,
                          &x_previous_,
                          &direction_,
                          &best_x_,
                          &best_grad_,
                          &rho_,
                          &alpha_,
                          &past_f_,
                          &ls_buffers_.best_x,
                          &ls_buffers_.best_grad};
    for (VectorX* v : vectors) v->resize(0);
    s_.resize(0, 0);
    y_.resize(0, 0);
    try {
      grad_.resize(n);
      grad_previous_.resize(n);
      x_previous_.resize(n);
      direction_.resize(n);
      best_x_.resize(n);
      best_grad_.resize(n);
      s_.resize(n, params_.memory + 1);
      y_.resize(n, params_.memory + 1);
      rho_.resize(params_.memory + 1);
      alpha_.resize(params_.memory + 1);
      past_f_.resize(std::max(params_.past, 1));
      ls_buffers_.resize(n);
    } catch (const std::bad_alloc&) {
      for (VectorX* v : vectors) v->resize(0);
      s_.resize(0, 0);
      y_.resize(0, 0);
      return false;
    }
    return true;
  }

  // direction_ = -H grad_ by the two-loop recursion (Nocedal & Wright Alg. 7.4).
  void two_loop(int stored, int newest, int ring, Scalar gamma) {
    const int m = ring;
    direction_ = -grad_;
    for (int k = 0; k < stored; ++k) {
      const int i = (newest - k + m) % m;
      alpha_(i) = rho_(i) * s_.col(i).dot(direction_);
      direction_ -= alpha_(i) * y_.col(i);
    }
    direction_ *= gamma;
    for (int k = stored - 1; k >= 0; --k) {
      const int i = (newest - k + m) % m;
      const Scalar beta = rho_(i) * y_.col(i).dot(direction_);
      direction_ += (alpha_(i) - beta) * s_.col(i);
    }
  }

  LbfgsParameters<Scalar> params_;
  VectorX grad_, grad_previous_, x_previous_, direction_, best_x_, best_grad_;
  MatrixX s_, y_;  // column i: pair i of the ring buffer, n x (memory + 1)
  VectorX rho_, alpha_;
  VectorX past_f_;  // f of the last `past` iterations, ring buffer
  LineSearchBuffers<Scalar> ls_buffers_;
};

}  // namespace understory
