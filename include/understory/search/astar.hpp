#pragma once
// A* over an implicit 26-connected 3-D lattice inside an axis-aligned box (paper section 3.1,
// front end). The lattice is anchored at the start, so the start is a node; a node is free iff
// the caller's distance field gives d >= clearance there (one world model: no occupancy grid).
// The rules for a start inside the clearance, a goal in an obstacle or outside the box, and the
// tie-breaking are derived in docs/frontend.md.
//
// Time-aware fields (docs/moving_obstacles.md): a node reached along a lattice path of length g
// is free iff field_lower_bound(p, t_early, t_late) >= clearance over its arrival window
// (search/arrival_window.hpp) widened by one lattice step, t_early = start_time + r / v_fast
// (r = |p - start|), t_late = start_time + g / v_slow + slack. The freeness is decided once, at
// the node's first touch; a later, shorter path only shrinks its window, so the decision stays
// conservative. The Lipschitz inference stays valid: a queried node's bound covers (one step
// widening) the window of every neighbour first reached from it, and the bound is 1-Lipschitz
// in p for that fixed window; inferred nodes do not pass their bound on (their window is not
// covered by the queried one), and neither does the start (d(start) is at one instant). Static
// fields: exactly the code and the result as before.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <new>
#include <vector>

#include "understory/core/deadline.hpp"
#include "understory/core/status.hpp"
#include "understory/core/types.hpp"
#include "understory/field/distance_field.hpp"
#include "understory/search/arrival_window.hpp"
#include "understory/search/key_waypoints.hpp"

namespace understory {

template <typename Scalar = double>
struct AStarParams {
  /// m, lattice spacing (paper Table 1 map resolution).
  Scalar resolution = Scalar(0.1);
  /// m, a node is free iff d >= clearance (paper d_thr1, "obstacle collision radius").
  Scalar clearance = Scalar(0.5);
  /// m, hard floor: a start with d < min_clearance is Status::start_in_collision. A start with
  /// min_clearance <= d(start) < clearance may escape: nodes within escape_radius of the start
  /// are also free when d >= d(start) (docs/frontend.md, "start escape").
  Scalar min_clearance = Scalar(0.2);
  /// m, radius of the ball around the start where the relaxed escape rule applies. Reaching
  /// d = clearance from d >= min_clearance takes at most clearance - min_clearance = 0.3 m of
  /// radial motion; 1 m leaves room to go around the trunk while keeping the relaxation local.
  Scalar escape_radius = Scalar(1.0);
  /// Node budget: at most this many expansions per search, then Status::no_path. 7 m
  /// dense-forest problems at 0.1 m take ~300 on average and ~1300 at worst with the default
  /// tie_breaker (benchmarks/bench_search.cpp); the budget only stops pathological searches.
  std::size_t max_nodes = 100000;
  /// Heuristic scale w >= 1: f = g + w h. Trunks are vertical, so going around one leaves
  /// near-equal f across every z layer of the box and plain A* (w = 1) floods them; w > 1
  /// breaks those near-ties toward the goal at a bounded cost: weighted A* with a consistent h,
  /// even without re-expanding closed nodes (as here), returns a path at most w times the
  /// optimal lattice length (Likhachev et al., ARA*, NIPS 2003; docs/frontend.md). Exact f ties
  /// are further broken toward larger g, which costs nothing. 1.2 is measured (docs/frontend.md,
  /// bench_search): on 7 m dense-forest problems it cuts the p90 search time ~6x against
  /// w = 1 for a median excess length of 0.12% (max 5.1%) before key-waypoint pruning.
  Scalar tie_breaker = Scalar(1.2);
  /// m, how far from the goal to look for a free lattice node when the goal is not free.
  Scalar goal_search_radius = Scalar(1.0);
  /// Bound L on |grad d| (1 for a true distance, as the field contract promises). A node is
  /// then known free without a query when a neighbour's distance d_n (or lower bound) gives
  /// d_n - L * step >= clearance, since d >= d_n - L |p - p_n|; in the open this saves most
  /// field queries. The free set, and so the path, is unchanged for any field that respects
  /// the bound. 0 disables the inference (every node is queried), for fields with no bound.
  Scalar lipschitz = Scalar(1);
  /// Largest lattice (node count of the box) accepted; larger boxes are invalid_parameters.
  /// The default, 2^22 nodes, is a 16 m x 16 m x 16 m box at 0.1 m and about 100 MB of buffers.
  std::size_t max_box_nodes = std::size_t(1) << 22;
  /// Largest memory (bytes) of the node table and heap of one search (bytes_per_node() per
  /// lattice node of the box), 1 GiB: a larger box is invalid_parameters with
  /// AStarResult::message, as is a failed allocation below it (never std::bad_alloc).
  double max_bytes = 1073741824.0;
  /// m, > 0: before searching, test the straight segment start -> goal (the clipped goal)
  /// with segment_is_free (search/key_waypoints.hpp: d >= clearance at samples at most this
  /// far apart, or certified by the Lipschitz bound between them); when it passes, the result
  /// is the two-point path {start, goal} without a lattice search
  /// (AStarResult::line_of_sight). That is the polyline line-of-sight pruning would keep if it
  /// tested the whole segment; pruning a lattice path often keeps more (the path leaves the
  /// line, and the greedy pruning keeps one of its bends). Static fields only (a time-aware
  /// field always searches). 0 (the default): always search the lattice. The planner sets
  /// resolution / 2, its key waypoints' sample step (docs/frontend.md, "line of sight").
  Scalar line_of_sight_step = Scalar(0);
  /// Time-aware fields only: the speeds and slack of the arrival windows (the planner sets
  /// v_fast = v_max, v_slow = S_min).
  ArrivalWindowParams<Scalar> window;
};

template <typename Scalar = double>
struct AStarResult {
  Status status = Status::invalid_parameters;
  /// start .. reached_goal: lattice points, with the exact start first and the exact goal last
  /// (the moved goal when goal_moved, which is a lattice node). Empty unless success.
  std::vector<Vector3<Scalar>> path;
  /// The point the path ends at: the goal, its box-boundary replacement, or the free node that
  /// replaced it.
  Vector3<Scalar> reached_goal = Vector3<Scalar>::Zero();
  std::size_t expanded_nodes = 0;
  /// The goal (after clipping to the box) was not free and was moved to the nearest free node.
  bool goal_moved = false;
  /// The goal was outside the box and was replaced by the box-boundary point on start->goal.
  bool goal_clipped = false;
  /// no_path because max_nodes expansions were spent (rather than the free set being exhausted).
  bool budget_exhausted = false;
  /// The straight segment start -> goal passed the line-of-sight test
  /// (AStarParams::line_of_sight_step): path is {start, goal}, no node was expanded.
  bool line_of_sight = false;
  /// m, lattice length of the path from the start node to the goal node (sum of 0.1, 0.1 sqrt2,
  /// 0.1 sqrt3 steps at 0.1 m); the exact goal endpoint does not enter it.
  Scalar cost = Scalar(0);
  /// m, d(start).
  Scalar start_distance = Scalar(0);
  /// Why the search failed, when it can say more than the status (the box's buffers); ""
  /// otherwise.
  const char* message = "";
  /// m, the clearance that applies inside the escape ball: clearance, or d(start) when the
  /// start is inside the clearance (docs/frontend.md, "start escape").
  Scalar escape_clearance = Scalar(0);
};

template <typename Scalar = double>
class AStar {
 public:
  explicit AStar(AStarParams<Scalar> params = {}) : params_(params) { init_neighbours(); }

  const AStarParams<Scalar>& params() const { return params_; }
  void set_params(const AStarParams<Scalar>& params) { params_ = params; }
  const AStarResult<Scalar>& result() const { return result_; }

  /// Bytes of node table and heap per lattice node of the box (48 for double).
  static constexpr std::size_t bytes_per_node() { return sizeof(Node) + sizeof(HeapEntry); }

  /// Sizes the node table and the heap for boxes of up to `box_nodes` lattice nodes now, so
  /// that searches in such boxes never grow them. Both are written once here, so their pages
  /// are resident from the start: a long-running caller's memory does not step up with the
  /// largest box or open list seen, and no search page-faults on first touch. Capped at
  /// max_box_nodes and max_bytes; costs bytes_per_node() per node. The heap sheds stale
  /// entries before it would grow (compact_heap), so it holds at most one entry per open node.
  /// False when the allocation failed (the buffers keep their former size; a search that
  /// needs more tries again and reports a failure in its result). Never throws.
  bool reserve(std::size_t box_nodes) {
    box_nodes = std::min(box_nodes, params_.max_box_nodes);
    if (!(double(box_nodes) * double(bytes_per_node()) <= params_.max_bytes)) return false;
    try {
      if (nodes_.size() < box_nodes) nodes_.resize(box_nodes);
      if (heap_.capacity() < box_nodes) {
        heap_.resize(box_nodes);  // value-initialises, i.e. touches, every entry
        heap_.clear();
      }
    } catch (const std::bad_alloc&) {
      heap_.clear();
      return false;
    }
    return true;
  }

  /// Searches from start to goal inside [box_min, box_max] (m). The returned reference stays
  /// valid until the next call. Buffers (node table, heap, path) are kept between calls, so once
  /// they have grown to the largest box and path seen (or to reserve()), a search does not
  /// allocate.
  /// start_time (s, the field's clock) is when the drone is at `start`; only time-aware fields
  /// read it (non_finite_input if NaN/inf, and the window is checked, for them).
  /// `deadline` is polled once per field query and per expansion (Deadline::poll); when it
  /// expires the search stops with deadline_exceeded or cancelled and no path. It must
  /// outlive the call.
  /// A box whose buffers would exceed max_bytes, or whose allocation fails, is
  /// invalid_parameters with `message` saying so; the search never throws std::bad_alloc.
  template <typename Field>
  const AStarResult<Scalar>& search(const Field& field, const Vector3<Scalar>& start,
                                    const Vector3<Scalar>& goal, const Vector3<Scalar>& box_min,
                                    const Vector3<Scalar>& box_max, Scalar start_time = Scalar(0),
                                    const Deadline& deadline = no_deadline()) {
    UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar);
    try {
      return search_unguarded(field, start, goal, box_min, box_max, start_time, deadline);
    } catch (const std::bad_alloc&) {
      // std::vector growth has the strong guarantee: the buffers are as before the call.
      heap_.clear();
      result_.message =
          "allocation of the A* node table, heap or path failed: raise resolution or shrink "
          "the box (box_margin, z band, horizon)";
      return fail(Status::invalid_parameters);
    }
  }

 private:
  template <typename Field>
  const AStarResult<Scalar>& search_unguarded(const Field& field, const Vector3<Scalar>& start,
                                              const Vector3<Scalar>& goal,
                                              const Vector3<Scalar>& box_min,
                                              const Vector3<Scalar>& box_max, Scalar start_time,
                                              const Deadline& deadline) {
    reset_result();
    deadline_ = &deadline;
    const Status setup = prepare(start, goal, box_min, box_max);
    if (setup != Status::success) return fail(setup);
    if constexpr (is_time_aware_field_v<Field, Scalar>) {
      if (!std::isfinite(start_time)) return fail(Status::non_finite_input);
      const Status window = check_arrival_window(params_.window);
      if (window != Status::success) return fail(window);
      start_time_ = start_time;
    }

    const Scalar d_start = field_distance_at<Scalar>(field, start, start_time);
    if (!std::isfinite(d_start)) return fail(Status::field_non_finite);
    result_.start_distance = d_start;
    if (d_start < params_.min_clearance) return fail(Status::start_in_collision);
    escape_clearance_ = std::min(d_start, params_.clearance);
    result_.escape_clearance = escape_clearance_;
    if constexpr (!is_time_aware_field_v<Field, Scalar>) {
      // A start inside the clearance fails the test at its first sample: search at once.
      if (params_.line_of_sight_step > Scalar(0) && d_start >= params_.clearance) {
        Status status = Status::success;
        const Vector3<Scalar> goal_point = result_.reached_goal;  // clipped goal
        const bool clear =
            segment_is_free(field, start, goal_point, params_.clearance, params_.line_of_sight_step,
                            status, params_.lipschitz, deadline);
        if (status != Status::success) return fail(status);
        if (clear) {
          result_.path.push_back(start);
          result_.path.push_back(goal_point);
          result_.cost = (goal_point - start).norm();
          result_.line_of_sight = true;
          result_.status = Status::success;
          return result_;
        }
      }
    }
    {
      Node& s = touch(start_idx_);
      s.flags = kKnown | kFree;
      if constexpr (is_time_aware_field_v<Field, Scalar>) s.flags |= kInferred;
      s.d_lower = lower_float(d_start);
    }

    Status status = Status::success;
    const Vector3<Scalar> goal_point = result_.reached_goal;  // clipped goal
    Index goal_idx = nearest_node(goal_point);
    blocker_count_ = 0;
    Scalar d_goal_node = Scalar(0), d_goal_point = Scalar(0);
    bool goal_free = is_free(field, goal_idx, status, -std::numeric_limits<Scalar>::infinity(),
                             Scalar(-1), &d_goal_node);
    if (status == Status::success && !goal_free)
      add_blocker<Field>(position(goal_idx), d_goal_node);
    if (status == Status::success && goal_free) {
      goal_free = point_is_free(field, goal_point, status, &d_goal_point);
      if (status == Status::success && !goal_free) add_blocker<Field>(goal_point, d_goal_point);
    }
    if (status != Status::success) return fail(status);
    if (!goal_free) {
      goal_idx = nearest_free_node(field, goal_point, status);
      if (status != Status::success) return fail(status);
      if (goal_idx < 0) return fail(Status::goal_in_collision);
      result_.goal_moved = true;
      result_.reached_goal = position(goal_idx);
    }
    goal_i_ = coords(goal_idx);
    if constexpr (is_time_aware_field_v<Field, Scalar>) {
      // The goal selection judged nodes on straight-line windows (g = r): forget them, so the
      // search judges each node on the window of the path that reaches it. The goal's own
      // decision is kept (docs/moving_obstacles.md: it assumes a straight approach).
      next_stamp();
      Node& s = touch(start_idx_);
      s.flags = kKnown | kFree | kInferred;
      s.d_lower = lower_float(d_start);
      Node& gnode = touch(goal_idx);
      gnode.flags = kKnown | kFree | kInferred;
      gnode.d_lower = -std::numeric_limits<float>::infinity();
    }

    status = run(field, goal_idx);
    if (status != Status::success) return fail(status);
    build_path(goal_idx);
    result_.status = Status::success;
    return result_;
  }

 private:
  using Index = std::int64_t;
  using Coords = Eigen::Matrix<Index, 3, 1>;

  static constexpr std::uint8_t kKnown = 1;      // freeness evaluated this search
  static constexpr std::uint8_t kFree = 2;       // d >= the applicable clearance
  static constexpr std::uint8_t kOpen = 4;       // g and parent are valid
  static constexpr std::uint8_t kClosed = 8;     // expanded
  static constexpr std::uint8_t kInferred = 16;  // time-aware: d_lower must not be passed on

  // Per-node record, valid only when stamp == stamp_: bumping stamp_ clears the whole table in
  // O(1), so a search costs what it touches, not the box volume.
  // 24 bytes for double: the table is touched at random, so its size is its cache cost.
  struct Node {
    std::uint32_t stamp = 0;
    std::int32_t parent = -1;
    Scalar g = Scalar(0);
    // m, d or a lower bound of it (rounded down) with kKnown; without it (static fields), the
    // best bound inferred so far from expanded neighbours, -inf when none.
    float d_lower = 0.f;
    std::uint8_t flags = 0;
  };

  struct HeapEntry {
    Scalar f;
    Scalar g;
    std::int32_t idx;
  };

  // std::push_heap builds a max-heap on this order, so "a < b" means a is popped later:
  // larger f, or equal f and smaller g (i.e. larger h, the same f being g + w h).
  struct Later {
    bool operator()(const HeapEntry& a, const HeapEntry& b) const {
      // A strict total order (f, then larger g, then node index): the pop sequence is the
      // same whatever the heap's layout, so compact_heap() cannot change a path.
      if (a.f != b.f) return a.f > b.f;
      if (a.g != b.g) return a.g < b.g;
      return a.idx > b.idx;
    }
  };

  // float lower bound of d: rounding toward -inf keeps the Lipschitz inference conservative.
  static float lower_float(Scalar d) {
    float f = static_cast<float>(d);
    if (static_cast<Scalar>(f) > d) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
    return f;
  }

  // Index 0, 1, 2 of neighbour k's step length: 1, sqrt2 or sqrt3 cells.
  static int step_class(const Coords& offset) { return int(offset.cwiseAbs().sum()) - 1; }

  void init_neighbours() {
    int n = 0;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          offsets_[n] = Coords(dx, dy, dz);
          step_cells_[n] = std::sqrt(Scalar(dx * dx + dy * dy + dz * dz));
          step_class_[n] = std::uint8_t(step_class(offsets_[n]));
          ++n;
        }
  }

  void reset_result() {
    result_.status = Status::invalid_parameters;
    result_.path.clear();
    result_.expanded_nodes = 0;
    result_.goal_moved = false;
    result_.goal_clipped = false;
    result_.budget_exhausted = false;
    result_.line_of_sight = false;
    result_.cost = Scalar(0);
    result_.start_distance = Scalar(0);
    result_.escape_clearance = params_.clearance;
    result_.message = "";
    heap_.clear();
  }

  const AStarResult<Scalar>& fail(Status status) {
    result_.status = status;
    result_.path.clear();
    return result_;
  }

  Status check_params() const {
    const AStarParams<Scalar>& p = params_;
    const Scalar values[] = {p.resolution,         p.clearance,         p.min_clearance,
                             p.escape_radius,      p.tie_breaker,       p.lipschitz,
                             p.goal_search_radius, p.line_of_sight_step};
    for (Scalar v : values)
      if (!std::isfinite(v)) return Status::non_finite_input;
    if (!(p.resolution > Scalar(0)) || p.min_clearance > p.clearance || p.escape_radius < 0 ||
        p.max_nodes == 0 || p.tie_breaker < Scalar(1) || p.lipschitz < Scalar(0) ||
        p.goal_search_radius < Scalar(0) || p.line_of_sight_step < Scalar(0) ||
        p.max_box_nodes == 0 ||
        p.max_box_nodes > std::size_t(std::numeric_limits<std::int32_t>::max()) ||
        !(p.max_bytes > 0.0) || !std::isfinite(p.max_bytes))
      return Status::invalid_parameters;
    return Status::success;
  }

  // Validates the inputs, sizes the lattice over the box, clips the goal into the box.
  Status prepare(const Vector3<Scalar>& start, const Vector3<Scalar>& goal,
                 const Vector3<Scalar>& box_min, const Vector3<Scalar>& box_max) {
    const Status p = check_params();
    if (p != Status::success) return p;
    if (!start.allFinite() || !goal.allFinite() || !box_min.allFinite() || !box_max.allFinite())
      return Status::non_finite_input;
    if ((box_min.array() > box_max.array()).any()) return Status::invalid_parameters;
    if ((start.array() < box_min.array()).any() || (start.array() > box_max.array()).any())
      return Status::invalid_parameters;

    const Scalar res = params_.resolution;
    double count = 1.0;
    for (int a = 0; a < 3; ++a) {
      // Node a-coordinates start + res * m for integer m in [lo, hi]; lo <= 0 <= hi.
      const double lo = std::ceil(double(box_min[a] - start[a]) / double(res));
      const double hi = std::floor(double(box_max[a] - start[a]) / double(res));
      const double n = std::max(hi - lo + 1.0, 1.0);
      count *= n;
      if (count > double(params_.max_box_nodes)) return Status::invalid_parameters;
      if (!(count * double(bytes_per_node()) <= params_.max_bytes)) {
        result_.message =
            "the A* box needs more than AStarParams::max_bytes for its node table and heap "
            "(bytes_per_node() per lattice node): raise resolution or shrink the box";
        return Status::invalid_parameters;
      }
      lo_[a] = Index(std::min(lo, 0.0));
      size_[a] = Index(n);
    }
    start_ = start;
    start_i_ = -lo_;
    start_idx_ = linear(start_i_);
    for (int k = 0; k < 26; ++k) {
      linear_offsets_[k] = (offsets_[k][2] * size_[1] + offsets_[k][1]) * size_[0] + offsets_[k][0];
      // The very products run() used to form per neighbour, so g and the bounds are unchanged.
      step_length_[k] = res * step_cells_[k];
      bound_drop_[k] = params_.lipschitz * res * step_cells_[k];
      class_drop_[step_class(offsets_[k])] = bound_drop_[k];
    }
    const std::size_t total = std::size_t(size_.prod());
    if (nodes_.size() < total) nodes_.resize(total);
    next_stamp();

    result_.reached_goal = goal;
    if ((goal.array() < box_min.array()).any() || (goal.array() > box_max.array()).any()) {
      // Slab clip of start + t (goal - start), t in [0, 1]: the start is inside, so the exit
      // parameter is the smallest t at which a coordinate reaches its bound.
      const Vector3<Scalar> dir = goal - start;
      Scalar t_exit = Scalar(1);
      for (int a = 0; a < 3; ++a) {
        if (dir[a] > Scalar(0)) t_exit = std::min(t_exit, (box_max[a] - start[a]) / dir[a]);
        if (dir[a] < Scalar(0)) t_exit = std::min(t_exit, (box_min[a] - start[a]) / dir[a]);
      }
      result_.reached_goal =
          (start + t_exit * dir).cwiseMax(box_min).cwiseMin(box_max);  // rounding guard
      result_.goal_clipped = true;
    }
    return Status::success;
  }

  void next_stamp() {
    if (++stamp_ == 0) {  // wrapped after 2^32 searches: clear for real once
      for (Node& n : nodes_) n.stamp = 0;
      stamp_ = 1;
    }
  }

  Index linear(const Coords& c) const { return (c[2] * size_[1] + c[1]) * size_[0] + c[0]; }

  Coords coords(Index idx) const {
    const Index i = idx % size_[0];
    const Index rest = idx / size_[0];
    return Coords(i, rest % size_[1], rest / size_[1]);
  }

  bool in_box(const Coords& c) const {
    return (c.array() >= 0).all() && (c.array() < size_.array()).all();
  }

  Vector3<Scalar> position(const Coords& c) const {
    return start_ + params_.resolution * (c - start_i_).template cast<Scalar>();
  }
  Vector3<Scalar> position(Index idx) const { return position(coords(idx)); }

  Index nearest_node(const Vector3<Scalar>& p) const {
    Coords c;
    for (int a = 0; a < 3; ++a) {
      const Index m = Index(std::llround((p[a] - start_[a]) / params_.resolution));
      c[a] = std::clamp<Index>(m + start_i_[a], 0, size_[a] - 1);
    }
    return linear(c);
  }

  Node& touch(Index idx) {
    Node& n = nodes_[std::size_t(idx)];
    if (n.stamp != stamp_) {
      n.stamp = stamp_;
      n.flags = 0;
      n.parent = -1;
      n.d_lower = -std::numeric_limits<float>::infinity();
    }
    return n;
  }

  // The free set, one rule for goal and search: d >= clearance, or, inside the escape ball,
  // d >= escape_clearance_ (= d(start) when the start is inside the clearance). For a
  // time-aware field d is the lower bound over the arrival window for a path of length
  // path_length (m; < 0: unknown, the straight line r), widened by one diagonal step.
  template <typename Field>
  bool point_is_free(const Field& field, const Vector3<Scalar>& p, Status& status,
                     Scalar* distance = nullptr, Scalar path_length = Scalar(-1)) const {
    if (deadline_->poll()) {
      status = deadline_status(*deadline_);
      if (distance) *distance = -std::numeric_limits<Scalar>::infinity();
      return false;
    }
    Scalar d;
    if constexpr (is_time_aware_field_v<Field, Scalar>) {
      const Scalar r = (p - start_).norm();
      const TimeInterval<Scalar> w =
          arrival_window(params_.window, start_time_, r, path_length < Scalar(0) ? r : path_length,
                         params_.resolution * std::sqrt(Scalar(3)));
      d = field_lower_bound<Scalar>(field, p, w.begin, w.end);
    } else {
      (void)path_length;
      d = field_distance<Scalar>(field, p);
    }
    if (distance) *distance = d;
    if (!std::isfinite(d)) {
      status = Status::field_non_finite;
      return false;
    }
    if (d >= params_.clearance) return true;
    return d >= escape_clearance_ &&
           (p - start_).squaredNorm() <= params_.escape_radius * params_.escape_radius;
  }

  // Freeness of node idx, cached. `bound` is a lower bound of d at the node inferred from a
  // neighbour (or -inf): when it already clears the clearance the field is not queried.
  // path_length: g of the path reaching the node (time-aware fields; < 0 unknown).
  // queried: set to d (or the time-aware lower bound) when this call queried the field, else
  // left alone.
  template <typename Field>
  bool is_free(const Field& field, Index idx, Status& status,
               Scalar bound = -std::numeric_limits<Scalar>::infinity(),
               Scalar path_length = Scalar(-1), Scalar* queried = nullptr) {
    Node& n = touch(idx);
    if (!(n.flags & kKnown)) {
      n.flags |= kKnown;
      Scalar d = bound;
      if (bound >= params_.clearance) {
        n.flags |= kFree;
        if constexpr (is_time_aware_field_v<Field, Scalar>) n.flags |= kInferred;
      } else {
        if (point_is_free(field, position(idx), status, &d, path_length)) n.flags |= kFree;
        if (queried) *queried = d;
      }
      n.d_lower = lower_float(d);
    }
    return (n.flags & kFree) != 0;
  }

  // A point q whose distance d_q is below the clearance proves, by the Lipschitz bound
  // d(c) <= d_q + L |c - q|, that no point within (clearance - d_q) / L of it is free (the
  // mirror of the lower-bound inference): nearest_free_node skips such candidates without a
  // query. radius2[0] applies outside the escape ball (clearance), radius2[1] inside it
  // (escape_clearance_). kBlockerMargin (m) keeps the exclusion strict under rounding.
  struct Blocker {
    Vector3<Scalar> p;
    Scalar radius2[2];
  };
  static constexpr int kMaxBlockers = 32;
  static constexpr Scalar kBlockerMargin = Scalar(1e-9);
  static constexpr Scalar kUpperBoundFloor = Scalar(0);  // m, see add_blocker

  // Static fields with lipschitz > 0 only: a time-aware field's lower bounds are over windows
  // that differ from point to point, so one point's value does not bound another's. Only
  // distances > 0 bound upwards (kUpperBoundFloor): a field that reads a negative constant in
  // unknown space (VoxelEsdf's OutsidePolicy::occupied, EsdfMap's UnknownPolicy::occupied)
  // jumps down at the map's face, and a bound taken out there would wall in the free nodes
  // inside (tests/robustness: a goal just outside the map).
  template <typename Field>
  void add_blocker(const Vector3<Scalar>& q, Scalar d_q) {
    if constexpr (is_time_aware_field_v<Field, Scalar>) {
      (void)q;
      (void)d_q;
    } else {
      const Scalar L = params_.lipschitz;
      if (!(L > Scalar(0)) || !std::isfinite(d_q) || !(d_q > kUpperBoundFloor)) return;
      const Scalar thresholds[2] = {params_.clearance, escape_clearance_};
      Blocker b{q, {Scalar(0), Scalar(0)}};
      for (int t = 0; t < 2; ++t) {
        const Scalar r = (thresholds[t] - kBlockerMargin - d_q) / L;
        b.radius2[t] = r > Scalar(0) ? r * r : Scalar(-1);
      }
      if (!(b.radius2[0] > Scalar(0))) return;  // excludes nothing (radius2[1] <= radius2[0])
      if (blocker_count_ < kMaxBlockers) {
        blockers_[blocker_count_++] = b;
        return;
      }
      int weakest = 0;  // full: replace the one that excludes the smallest ball
      for (int k = 1; k < kMaxBlockers; ++k)
        if (blockers_[k].radius2[0] < blockers_[weakest].radius2[0]) weakest = k;
      if (blockers_[weakest].radius2[0] < b.radius2[0]) blockers_[weakest] = b;
    }
  }

  // True when a blocker proves the point at pc not free (point_is_free's rule: d >= clearance,
  // or d >= escape_clearance_ inside the escape ball).
  bool blocked(const Vector3<Scalar>& pc) const {
    const int t =
        (pc - start_).squaredNorm() <= params_.escape_radius * params_.escape_radius ? 1 : 0;
    for (int k = 0; k < blocker_count_; ++k)
      if ((pc - blockers_[k].p).squaredNorm() < blockers_[k].radius2[t]) return true;
    return false;
  }

  // Static fields: a node found blocked with distance d bounds its neighbours from above,
  // d(m) <= d + L * step. The neighbours this proves blocked (below the clearance, or below
  // escape_clearance_ inside the escape ball) are decided now and never queried (is_free keeps
  // the decision): the query would give the same for any field within the bound, so the
  // expansions and the path are unchanged. d is NaN when the node was not queried here; a
  // d <= 0 bounds nothing (add_blocker: a field's jump down at a map face).
  void rule_out_neighbours(Index idx, Scalar d) {
    if (!(params_.lipschitz > Scalar(0)) || !std::isfinite(d) || !(d > kUpperBoundFloor)) return;
    const Scalar below = params_.clearance - kBlockerMargin;
    if (!(d + class_drop_[0] < below)) return;  // not even the nearest neighbours
    const Coords c = coords(idx);
    const bool interior = (c.array() > 0).all() && (c.array() < size_.array() - 1).all();
    const Scalar r2 = params_.escape_radius * params_.escape_radius;
    for (int k = 0; k < 26; ++k) {
      const Scalar up = d + bound_drop_[k];
      if (!(up < below)) continue;
      if (!interior && !in_box(c + offsets_[k])) continue;
      const Index nidx = idx + linear_offsets_[k];
      Node& m = touch(nidx);
      if (m.flags & kKnown) continue;
      // Inside the escape ball a node is free down to escape_clearance_ (<= clearance).
      if (!(up < escape_clearance_ - kBlockerMargin) &&
          (position(c + offsets_[k]) - start_).squaredNorm() <= r2)
        continue;
      m.flags |= kKnown;  // blocked: kFree stays clear
    }
  }

  // Nearest free node to p within goal_search_radius, by Chebyshev shells around p's node; -1
  // if none. p may sit up to one cell from its (clamped) node, so every node of shell k + 1 is
  // farther than k * res from p, and the scan stops once the best distance is <= k * res.
  // Only the shell's surface is visited (in the order of the full cube scan, so ties resolve
  // as before), and a candidate a blocker proves not free is skipped without a query: the
  // result is that of querying every candidate, for any field within the Lipschitz bound.
  template <typename Field>
  Index nearest_free_node(const Field& field, const Vector3<Scalar>& p, Status& status) {
    const Coords center = coords(nearest_node(p));
    const Scalar res = params_.resolution;
    const Scalar r2 = params_.goal_search_radius * params_.goal_search_radius;
    const Index shells = Index(std::ceil(params_.goal_search_radius / res)) + 1;
    Index best = -1;
    Scalar best_d2 = std::numeric_limits<Scalar>::infinity();
    for (Index k = 0; k <= shells; ++k) {
      for (Index dz = -k; dz <= k; ++dz)
        for (Index dy = -k; dy <= k; ++dy) {
          // Inside the cube's faces in z and y only dx = -k and dx = k are on the shell.
          const Index step = (k == 0 || std::abs(dz) == k || std::abs(dy) == k) ? 1 : 2 * k;
          for (Index dx = -k; dx <= k; dx += step) {
            const Coords c = center + Coords(dx, dy, dz);
            if (deadline_->poll()) {
              status = deadline_status(*deadline_);
              return -1;
            }
            if (!in_box(c)) continue;
            const Vector3<Scalar> pc = position(c);
            const Scalar d2 = (pc - p).squaredNorm();
            if (d2 > r2 || d2 >= best_d2) continue;
            const Index idx = linear(c);
            const Node& n = nodes_[std::size_t(idx)];
            if (!(n.stamp == stamp_ && (n.flags & kKnown)) && blocked(pc)) continue;
            Scalar d = std::numeric_limits<Scalar>::quiet_NaN();
            const bool free = is_free(field, idx, status, -std::numeric_limits<Scalar>::infinity(),
                                      Scalar(-1), &d);
            if (status != Status::success) return -1;
            if (free) {
              best = idx;
              best_d2 = d2;
            } else {
              add_blocker<Field>(pc, d);
            }
          }
        }
      if (best >= 0 && best_d2 <= Scalar(k * k) * res * res) break;
    }
    return best;
  }

  // Octile distance on the 26-connected lattice, in cells: with sorted |delta| a >= b >= c,
  // sqrt3 c + sqrt2 (b - c) + (a - b), the exact obstacle-free lattice distance, hence
  // admissible and consistent.
  Scalar heuristic(const Coords& c) const {
    Index a = std::abs(c[0] - goal_i_[0]);
    Index b = std::abs(c[1] - goal_i_[1]);
    Index e = std::abs(c[2] - goal_i_[2]);
    if (a < b) std::swap(a, b);
    if (b < e) std::swap(b, e);
    if (a < b) std::swap(a, b);
    const Scalar sqrt2 = std::sqrt(Scalar(2));
    const Scalar sqrt3 = std::sqrt(Scalar(3));
    return params_.resolution *
           (Scalar(a) + (sqrt2 - Scalar(1)) * Scalar(b) + (sqrt3 - sqrt2) * Scalar(e));
  }

  // The open list is the heap plus one held entry, the first in Later's order of the
  // entries pushed since the last pop: in the open the next node expanded is nearly always a
  // child of the last one, and that child then neither climbs the heap nor is sifted out of
  // it. pop() takes the first of the held entry and the heap's top, so the pop sequence (a
  // strict total order) is exactly that of one heap holding every entry.
  void push(Index idx, Scalar g, const Coords& c) {
    const Scalar h = heuristic(c);
    HeapEntry e{g + params_.tie_breaker * h, g, std::int32_t(idx)};
    if (!has_held_) {
      held_ = e;
      has_held_ = true;
      return;
    }
    if (Later{}(held_, e)) std::swap(held_, e);  // e is popped first: hold it
    if (heap_.size() == heap_.capacity()) compact_heap();
    heap_.push_back(e);
    std::push_heap(heap_.begin(), heap_.end(), Later{});
  }

  bool pop(HeapEntry& out) {
    if (has_held_ && (heap_.empty() || Later{}(heap_.front(), held_))) {
      out = held_;
      has_held_ = false;
      return true;
    }
    if (heap_.empty()) return false;
    std::pop_heap(heap_.begin(), heap_.end(), Later{});
    out = heap_.back();
    heap_.pop_back();
    return true;
  }

  // Drops the stale duplicates of lazy deletion (entries of closed nodes, or superseded by a
  // smaller g) before the heap would reallocate. The live entries are at most one per open
  // node, so a heap reserved for the box never grows; without this, a search that re-opens
  // many nodes doubled a box-sized heap (+7 MB peak memory in the soak, docs/robustness.md).
  void compact_heap() {
    const auto stale = [this](const HeapEntry& e) {
      const Node& n = nodes_[std::size_t(e.idx)];
      return (n.flags & kClosed) || e.g > n.g;
    };
    heap_.erase(std::remove_if(heap_.begin(), heap_.end(), stale), heap_.end());
    std::make_heap(heap_.begin(), heap_.end(), Later{});
  }

  template <typename Field>
  Status run(const Field& field, Index goal_idx) {
    Node& s = touch(start_idx_);
    s.flags |= kOpen;
    s.g = Scalar(0);
    s.parent = -1;
    has_held_ = false;
    push(start_idx_, Scalar(0), start_i_);
    Status status = Status::success;
    HeapEntry top;
    while (pop(top)) {
      Node& n = nodes_[std::size_t(top.idx)];
      if ((n.flags & kClosed) || top.g > n.g) continue;  // stale duplicate (lazy deletion)
      if constexpr (!is_time_aware_field_v<Field, Scalar>) {
        // Static fields decide freeness when a node is first popped, not when first touched
        // (is_free's decision is a function of the node alone, so the expanded nodes, their
        // order and the path are those of testing at touch): the many touched nodes the
        // search never pops are never queried. d_lower holds the best neighbour bound.
        Scalar queried = std::numeric_limits<Scalar>::quiet_NaN();
        if (!is_free(field, top.idx, status, Scalar(n.d_lower), Scalar(-1), &queried)) {
          if (status != Status::success) return status;
          n.flags |= kClosed;
          rule_out_neighbours(top.idx, queried);
          continue;
        }
      }
      n.flags |= kClosed;
      if (top.idx == goal_idx) {
        result_.cost = n.g;
        return Status::success;
      }
      if (result_.expanded_nodes >= params_.max_nodes) {
        result_.budget_exhausted = true;
        return Status::no_path;
      }
      if (deadline_->poll()) return deadline_status(*deadline_);
      ++result_.expanded_nodes;
      const Coords c = coords(top.idx);
      const Scalar g = n.g;
      const Scalar d_lower = Scalar(n.d_lower);
      // Static fields: the bound d_lower - L * step passed to a neighbour takes three values
      // (step 1, sqrt2, sqrt3 cells); round each to float once, not once per neighbour.
      float passed[3] = {-std::numeric_limits<float>::infinity(),
                         -std::numeric_limits<float>::infinity(),
                         -std::numeric_limits<float>::infinity()};
      if constexpr (!is_time_aware_field_v<Field, Scalar>) {
        if (params_.lipschitz > Scalar(0))
          for (int k = 0; k < 3; ++k) passed[k] = lower_float(d_lower - class_drop_[k]);
      }
      // Away from the box faces every neighbour exists: skip the per-neighbour bound test.
      const bool interior = (c.array() > 0).all() && (c.array() < size_.array() - 1).all();
      for (int k = 0; k < 26; ++k) {
        const Coords nc = c + offsets_[k];
        if (!interior && !in_box(nc)) continue;
        const Index nidx = top.idx + linear_offsets_[k];
        Node& m = touch(nidx);
        if (m.flags & kClosed) continue;
        const Scalar ng = g + step_length_[k];
        if constexpr (is_time_aware_field_v<Field, Scalar>) {
          Scalar bound = params_.lipschitz > Scalar(0) ? d_lower - bound_drop_[k]
                                                       : -std::numeric_limits<Scalar>::infinity();
          if (n.flags & kInferred) bound = -std::numeric_limits<Scalar>::infinity();
          if (!is_free(field, nidx, status, bound, ng)) {
            if (status != Status::success) return status;
            continue;
          }
        } else {
          if (m.flags & kKnown) {
            if (!(m.flags & kFree)) continue;
          } else {
            m.d_lower = std::max(m.d_lower, passed[step_class_[k]]);
          }
        }
        if (!(m.flags & kOpen) || ng < m.g) {
          m.flags |= kOpen;
          m.g = ng;
          m.parent = std::int32_t(top.idx);
          push(nidx, ng, nc);
        }
      }
    }
    return Status::no_path;
  }

  void build_path(Index goal_idx) {
    std::vector<Vector3<Scalar>>& path = result_.path;
    path.clear();
    for (Index idx = goal_idx; idx >= 0; idx = nodes_[std::size_t(idx)].parent)
      path.push_back(position(idx));
    std::reverse(path.begin(), path.end());
    path.front() = start_;
    if (!result_.goal_moved) {
      if (path.size() == 1)
        path.push_back(result_.reached_goal);
      else
        path.back() = result_.reached_goal;
    }
  }

  AStarParams<Scalar> params_;
  AStarResult<Scalar> result_;
  std::vector<Node> nodes_;
  std::vector<HeapEntry> heap_;
  HeapEntry held_{Scalar(0), Scalar(0), 0};  // see push(): valid when has_held_
  bool has_held_ = false;
  std::uint32_t stamp_ = 0;
  Coords offsets_[26];
  Index linear_offsets_[26];
  Scalar step_cells_[26];
  Scalar step_length_[26];       // m, res * step_cells_
  Scalar bound_drop_[26];        // m, lipschitz * res * step_cells_
  std::uint8_t step_class_[26];  // step_class(offsets_[k])
  Scalar class_drop_[3];         // bound_drop_ of step class 0, 1, 2
  Coords lo_ = Coords::Zero();
  Coords size_ = Coords::Ones();
  Coords start_i_ = Coords::Zero();
  Coords goal_i_ = Coords::Zero();
  Index start_idx_ = 0;
  Vector3<Scalar> start_ = Vector3<Scalar>::Zero();
  Scalar escape_clearance_ = Scalar(0);
  Blocker blockers_[kMaxBlockers];  // of the running goal selection (nearest_free_node)
  int blocker_count_ = 0;
  Scalar start_time_ = Scalar(0);              // s, time-aware fields only
  const Deadline* deadline_ = &no_deadline();  // of the running search
};

}  // namespace understory
