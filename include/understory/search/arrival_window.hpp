#pragma once
// When can the drone be at a point? The front end's conservative answer for time-aware fields
// (docs/moving_obstacles.md, "conservative windows"): a point at straight-line distance r (m)
// from the start, reached along a path of length g (m), is occupied no earlier than
//   t_early = start_time + r / v_fast          (no path is shorter than r, no flight faster)
// and, the drone averaging at least v_slow along the path, no later than
//   t_late  = start_time + g / v_slow + slack.
// A node is free iff the field's lower bound over [t_early, t_late] clears the clearance.
// t_early uses r rather than g so that it does not depend on which path reached the point
// first: a later, shorter path can only move t_late earlier, i.e. shrink the window, so a
// freeness decided on the first window stays conservative.

#include <algorithm>
#include <cmath>

#include "understory/core/status.hpp"

namespace understory {

template <typename Scalar = double>
struct ArrivalWindowParams {
  /// m/s, the fastest the drone flies; the planner sets its v_max.
  Scalar v_fast = Scalar(2.0);
  /// m/s, the slowest average speed assumed along the front-end path. The planner sets
  /// (S_min + S_max) / 2 = 1.4 m/s at the defaults: the goal extension steps at S_max beyond
  /// l_reduce and at no less than S_min near trunks, and the paths are mostly in the open.
  /// S_min itself (0.8 m/s, a guarantee for the extension's speeds) walls the drone in too
  /// often: 15 of 94 random crossings found no path against 1 of 94 at 1.4 m/s
  /// (docs/moving_obstacles.md, section 5).
  Scalar v_slow = Scalar(1.4);
  /// s added to t_late: the start-up from rest (v0 = 0 to S_min at a_max = 2 m/s^2 loses
  /// 0.2 s) and the optimiser's local slow-downs near obstacles (J_e pulls towards v_thr);
  /// measured against blocking in docs/moving_obstacles.md.
  Scalar slack = Scalar(0.5);
};

template <typename Scalar>
struct TimeInterval {
  Scalar begin;  ///< s
  Scalar end;    ///< s
};

/// success, non_finite_input, or invalid_parameters (v_fast or v_slow <= 0, v_slow > v_fast,
/// slack < 0).
template <typename Scalar>
Status check_arrival_window(const ArrivalWindowParams<Scalar>& w) {
  if (!std::isfinite(w.v_fast) || !std::isfinite(w.v_slow) || !std::isfinite(w.slack))
    return Status::non_finite_input;
  if (!(w.v_fast > Scalar(0)) || !(w.v_slow > Scalar(0)) || w.v_slow > w.v_fast ||
      w.slack < Scalar(0))
    return Status::invalid_parameters;
  return Status::success;
}

/// The window of the header comment, widened by `margin` (m) of travel on both sides: it then
/// also covers every point within `margin` of this one reached along a path at most `margin`
/// longer (what a Lipschitz inference from this point to a neighbour needs).
template <typename Scalar>
TimeInterval<Scalar> arrival_window(const ArrivalWindowParams<Scalar>& w, Scalar start_time,
                                    Scalar straight_distance, Scalar path_length,
                                    Scalar margin = Scalar(0)) {
  return TimeInterval<Scalar>{
      start_time + std::max(straight_distance - margin, Scalar(0)) / w.v_fast,
      start_time + (path_length + margin) / w.v_slow + w.slack};
}

}  // namespace understory
