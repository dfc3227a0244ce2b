#pragma once
// Exact voxel traversal of a segment (Amanatides & Woo 1987, "A fast voxel traversal
// algorithm for ray tracing"), in grid coordinates: voxel (i, j, k) is the unit cell
// [i, i+1) x [j, j+1) x [k, k+1). docs/map.md describes how the map uses it.

#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <limits>

#include "understory/core/types.hpp"

namespace understory {

/// Clips the segment a -> b (grid coordinates) to the box [0, size) per axis. On return
/// a and b are the clipped end points; false when the segment misses the box or a
/// coordinate is not finite. Slab method: t in [0, 1] restricted axis by axis.
inline bool clip_segment_to_grid(Eigen::Vector3d& a, Eigen::Vector3d& b,
                                 const Eigen::Vector3i& size) {
  if (!a.allFinite() || !b.allFinite()) return false;
  const Eigen::Vector3d d = b - a;
  double t0 = 0.0, t1 = 1.0;
  for (int axis = 0; axis < 3; ++axis) {
    const double lo = 0.0, hi = static_cast<double>(size[axis]);
    if (d[axis] == 0.0) {
      if (a[axis] < lo || a[axis] >= hi) return false;
      continue;
    }
    double ta = (lo - a[axis]) / d[axis], tb = (hi - a[axis]) / d[axis];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  const Eigen::Vector3d a0 = a;
  a = a0 + t0 * d;
  b = a0 + t1 * d;
  // The far face hi is outside the half-open box: pull clipped ends onto the last voxel.
  for (int axis = 0; axis < 3; ++axis) {
    const double top = std::nextafter(static_cast<double>(size[axis]), 0.0);
    a[axis] = std::min(std::max(a[axis], 0.0), top);
    b[axis] = std::min(std::max(b[axis], 0.0), top);
  }
  return true;
}

/// Visits, in order, the voxels that the segment a -> b (grid coordinates, finite) passes
/// through: first the voxel containing a, last the one containing b, each next voxel a face
/// neighbour of the previous one (where the segment crosses an edge or a corner exactly, the
/// voxels sharing it are visited one axis at a time, lowest axis first). `visit(const
/// Eigen::Vector3i& voxel, std::ptrdiff_t linear)` returns false to stop early; `linear` is
/// x + stride_y y + stride_z z (pass the grid's strides, or any values if unused). Returns the
/// number of voxels visited. The step count is |floor(b) - floor(a)|_1 exactly, so rounding
/// cannot make the walk miss its last voxel or run past it. No allocation.
template <typename Visit>
int traverse_voxels_linear(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           std::ptrdiff_t stride_y, std::ptrdiff_t stride_z, Visit&& visit) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  Eigen::Vector3i voxel;
  int remaining[3], step[3];
  double t_max[3], t_delta[3];
  const Eigen::Vector3d d = b - a;
  for (int axis = 0; axis < 3; ++axis) {
    voxel[axis] = static_cast<int>(std::floor(a[axis]));
    const int last = static_cast<int>(std::floor(b[axis]));
    step[axis] = last > voxel[axis] ? 1 : (last < voxel[axis] ? -1 : 0);
    remaining[axis] = std::abs(last - voxel[axis]);
    if (step[axis] == 0) {
      t_max[axis] = t_delta[axis] = inf;
    } else {
      // t (fraction of the segment) at which the segment leaves the voxel along this axis.
      const double boundary = step[axis] > 0 ? voxel[axis] + 1.0 : static_cast<double>(voxel[axis]);
      t_delta[axis] = 1.0 / std::abs(d[axis]);
      t_max[axis] = (boundary - a[axis]) / d[axis];
    }
  }
  // The walk in scalars (no array indexed by the chosen axis: that would keep the state in
  // memory); an axis whose remaining count reaches 0 never steps again (t = inf).
  double tx = t_max[0], ty = t_max[1], tz = t_max[2];
  const double dx = t_delta[0], dy = t_delta[1], dz = t_delta[2];
  int rx = remaining[0], ry = remaining[1], rz = remaining[2];
  const int sx = step[0], sy = step[1], sz = step[2];
  const std::ptrdiff_t lx = sx, ly = sy * stride_y, lz = sz * stride_z;
  std::ptrdiff_t linear = voxel.x() + stride_y * voxel.y() + stride_z * voxel.z();
  int x = voxel.x(), y = voxel.y(), z = voxel.z();
  int steps = rx + ry + rz;
  int visited = 1;
  if (!visit(static_cast<const Eigen::Vector3i&>(voxel), linear)) return visited;
  for (; steps > 0; --steps) {
    if (tx <= ty && tx <= tz) {
      x += sx;
      linear += lx;
      tx = --rx == 0 ? inf : tx + dx;
    } else if (ty <= tz) {
      y += sy;
      linear += ly;
      ty = --ry == 0 ? inf : ty + dy;
    } else {
      z += sz;
      linear += lz;
      tz = --rz == 0 ? inf : tz + dz;
    }
    voxel = Eigen::Vector3i(x, y, z);
    ++visited;
    if (!visit(static_cast<const Eigen::Vector3i&>(voxel), linear)) return visited;
  }
  return visited;
}

/// traverse_voxels_linear without the linear index: `visit(const Eigen::Vector3i& voxel)`.
template <typename Visit>
int traverse_voxels(const Eigen::Vector3d& a, const Eigen::Vector3d& b, Visit&& visit) {
  return traverse_voxels_linear(a, b, 0, 0,
                                [&](const Eigen::Vector3i& v, std::ptrdiff_t) { return visit(v); });
}

}  // namespace understory
