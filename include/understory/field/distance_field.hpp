#pragma once
// The distance-field contract: the planner's only view of the world.
//
// A distance field is any copyable or referenced object `field` with
//   Scalar field(const Vector3<Scalar>& p, Vector3<Scalar>* gradient) const;
// returning the signed distance (m) from p to the nearest obstacle surface (negative inside)
// and writing grad d(p) when gradient != nullptr. It may also provide
//   Scalar field(const Vector3<Scalar>& p, Vector3<Scalar>* gradient,
//                Matrix3<Scalar>* hessian) const;
// which the speed cost J_e uses for its exact gradient (paper erratum 5, docs/math.md);
// without it, the Hessian is taken by central differences of the gradient.
// docs/fields.md documents the contract with an example.
//
// A time-aware field (moving obstacles, docs/moving_obstacles.md) provides instead, or as well,
//   Scalar field(const Vector3<Scalar>& p, Scalar t, Vector3<Scalar>* gradient) const;
//   Scalar field.lower_bound(const Vector3<Scalar>& p, Scalar t0, Scalar t1) const;
// and optionally the Hessian overload field(p, t, gradient, hessian). t is seconds on the
// field's own clock; lower_bound must be <= d(p, t) for every t in [t0, t1]. The gradient
// and Hessian are spatial (d/dp at fixed t). The *_at functions below take either kind: a
// static field ignores t, at zero cost (they forward to field_distance / field_distance_hessian).

#include <type_traits>
#include <utility>

#include "understory/core/types.hpp"

namespace understory {

namespace detail {
template <typename Field, typename Scalar, typename = void>
struct has_distance_gradient : std::false_type {};
template <typename Field, typename Scalar>
struct has_distance_gradient<
    Field, Scalar,
    std::enable_if_t<std::is_convertible_v<decltype(std::declval<const Field&>()(
                                               std::declval<const Vector3<Scalar>&>(),
                                               std::declval<Vector3<Scalar>*>())),
                                           Scalar>>> : std::true_type {};

template <typename Field, typename Scalar, typename = void>
struct has_distance_hessian : std::false_type {};
template <typename Field, typename Scalar>
struct has_distance_hessian<
    Field, Scalar,
    std::enable_if_t<std::is_convertible_v<decltype(std::declval<const Field&>()(
                                               std::declval<const Vector3<Scalar>&>(),
                                               std::declval<Vector3<Scalar>*>(),
                                               std::declval<Matrix3<Scalar>*>())),
                                           Scalar>>> : std::true_type {};

template <typename Field, typename Scalar, typename = void>
struct has_time_distance_gradient : std::false_type {};
template <typename Field, typename Scalar>
struct has_time_distance_gradient<
    Field, Scalar,
    std::enable_if_t<
        std::is_convertible_v<decltype(std::declval<const Field&>()(
                                  std::declval<const Vector3<Scalar>&>(), std::declval<Scalar>(),
                                  std::declval<Vector3<Scalar>*>())),
                              Scalar>>> : std::true_type {};

template <typename Field, typename Scalar, typename = void>
struct has_time_distance_hessian : std::false_type {};
template <typename Field, typename Scalar>
struct has_time_distance_hessian<
    Field, Scalar,
    std::enable_if_t<std::is_convertible_v<
        decltype(std::declval<const Field&>()(
            std::declval<const Vector3<Scalar>&>(), std::declval<Scalar>(),
            std::declval<Vector3<Scalar>*>(), std::declval<Matrix3<Scalar>*>())),
        Scalar>>> : std::true_type {};

template <typename Field, typename Scalar, typename = void>
struct has_time_lower_bound : std::false_type {};
template <typename Field, typename Scalar>
struct has_time_lower_bound<
    Field, Scalar,
    std::enable_if_t<std::is_convertible_v<decltype(std::declval<const Field&>().lower_bound(
                                               std::declval<const Vector3<Scalar>&>(),
                                               std::declval<Scalar>(), std::declval<Scalar>())),
                                           Scalar>>> : std::true_type {};
}  // namespace detail

/// True iff Field meets the distance-field contract for Scalar.
template <typename Field, typename Scalar = double>
inline constexpr bool is_distance_field_v = detail::has_distance_gradient<Field, Scalar>::value;

/// True iff Field also provides the Hessian overload.
template <typename Field, typename Scalar = double>
inline constexpr bool has_hessian_v = detail::has_distance_hessian<Field, Scalar>::value;

/// True iff Field meets the time-aware contract: field(p, t, gradient) and
/// field.lower_bound(p, t0, t1). Such a field may also meet the static contract (DynamicField
/// does, as a view at its newest time); every *_at function prefers the time-aware one.
template <typename Field, typename Scalar = double>
inline constexpr bool is_time_aware_field_v =
    detail::has_time_distance_gradient<Field, Scalar>::value&&
        detail::has_time_lower_bound<Field, Scalar>::value;

/// True iff a time-aware Field also provides field(p, t, gradient, hessian).
template <typename Field, typename Scalar = double>
inline constexpr bool has_time_hessian_v =
    is_time_aware_field_v<Field, Scalar>&& detail::has_time_distance_hessian<Field, Scalar>::value;

/// True iff Field can be used by the planner: static or time-aware.
template <typename Field, typename Scalar = double>
inline constexpr bool is_any_distance_field_v =
    is_distance_field_v<Field, Scalar> || is_time_aware_field_v<Field, Scalar>;

#define UNDERSTORY_REQUIRE_DISTANCE_FIELD(Field, Scalar)                                      \
  static_assert(::understory::is_distance_field_v<Field, Scalar>,                             \
                "understory: the distance field must be callable as "                         \
                "`Scalar field(const Vector3<Scalar>& p, Vector3<Scalar>* gradient) const`, " \
                "returning the signed distance in metres (see docs/fields.md)")

// The two asserts are separate so that a field with field(p, t, gradient) but no lower_bound
// is told exactly what it lacks instead of being reported as no field at all.
#define UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar)                                     \
  static_assert(!::understory::detail::has_time_distance_gradient<Field, Scalar>::value ||       \
                    ::understory::detail::has_time_lower_bound<Field, Scalar>::value ||          \
                    ::understory::is_distance_field_v<Field, Scalar>,                            \
                "understory: a time-aware distance field (callable as `Scalar field(p, t, "      \
                "gradient) const`) must also provide `Scalar lower_bound(const "                 \
                "Vector3<Scalar>& p, Scalar t0, Scalar t1) const`, a lower bound on d(p, t) "    \
                "over [t0, t1] (see docs/moving_obstacles.md)");                                 \
  static_assert(::understory::is_any_distance_field_v<Field, Scalar>,                            \
                "understory: the distance field must be callable as "                            \
                "`Scalar field(const Vector3<Scalar>& p, Vector3<Scalar>* gradient) const` "     \
                "(static, docs/fields.md) or as `Scalar field(const Vector3<Scalar>& p, Scalar " \
                "t, Vector3<Scalar>* gradient) const` with `lower_bound(p, t0, t1)` "            \
                "(time-aware, docs/moving_obstacles.md), returning the signed distance in metres")

/// Signed distance and (optionally) gradient through the contract.
template <typename Scalar, typename Field>
Scalar field_distance(const Field& field, const Vector3<Scalar>& p,
                      Vector3<Scalar>* gradient = nullptr) {
  UNDERSTORY_REQUIRE_DISTANCE_FIELD(Field, Scalar);
  return static_cast<Scalar>(field(p, gradient));
}

/// Default step (m) of the central-difference Hessian fallback: small against trunk radii
/// (0.1 m) yet far above the noise of a double-precision gradient.
template <typename Scalar>
constexpr Scalar default_hessian_step() {
  return std::is_same_v<Scalar, float> ? Scalar(1e-2) : Scalar(1e-4);
}

/// Signed distance, gradient and Hessian. Uses the field's Hessian overload when it has one;
/// otherwise H = symmetrised central differences of the gradient with step `step` (m),
/// six extra gradient queries.
template <typename Scalar, typename Field>
Scalar field_distance_hessian(const Field& field, const Vector3<Scalar>& p,
                              Vector3<Scalar>* gradient, Matrix3<Scalar>* hessian,
                              Scalar step = default_hessian_step<Scalar>()) {
  UNDERSTORY_REQUIRE_DISTANCE_FIELD(Field, Scalar);
  if constexpr (has_hessian_v<Field, Scalar>) {
    return static_cast<Scalar>(field(p, gradient, hessian));
  } else {
    const Scalar d = static_cast<Scalar>(field(p, gradient));
    if (hessian) {
      Vector3<Scalar> g_plus, g_minus;
      for (int k = 0; k < 3; ++k) {
        Vector3<Scalar> offset = Vector3<Scalar>::Zero();
        offset[k] = step;
        field(Vector3<Scalar>(p + offset), &g_plus);
        field(Vector3<Scalar>(p - offset), &g_minus);
        hessian->col(k) = (g_plus - g_minus) / (Scalar(2) * step);
      }
      *hessian = (Scalar(0.5) * (*hessian + hessian->transpose())).eval();
    }
    return d;
  }
}

/// Signed distance (m) and optional spatial gradient at p and time t (s, the field's clock).
/// A static field ignores t: this is then exactly field_distance.
template <typename Scalar, typename Field>
Scalar field_distance_at(const Field& field, const Vector3<Scalar>& p, Scalar t,
                         Vector3<Scalar>* gradient = nullptr) {
  UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar);
  if constexpr (is_time_aware_field_v<Field, Scalar>) {
    return static_cast<Scalar>(field(p, t, gradient));
  } else {
    (void)t;
    return field_distance<Scalar>(field, p, gradient);
  }
}

/// Signed distance, gradient and spatial Hessian at (p, t). A time-aware field's Hessian
/// overload when it has one, else the central-difference fallback of field_distance_hessian
/// at fixed t; a static field: exactly field_distance_hessian.
template <typename Scalar, typename Field>
Scalar field_distance_hessian_at(const Field& field, const Vector3<Scalar>& p, Scalar t,
                                 Vector3<Scalar>* gradient, Matrix3<Scalar>* hessian,
                                 Scalar step = default_hessian_step<Scalar>()) {
  UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar);
  if constexpr (has_time_hessian_v<Field, Scalar>) {
    (void)step;
    return static_cast<Scalar>(field(p, t, gradient, hessian));
  } else if constexpr (is_time_aware_field_v<Field, Scalar>) {
    const Scalar d = static_cast<Scalar>(field(p, t, gradient));
    if (hessian) {
      Vector3<Scalar> g_plus, g_minus;
      for (int k = 0; k < 3; ++k) {
        Vector3<Scalar> offset = Vector3<Scalar>::Zero();
        offset[k] = step;
        field(Vector3<Scalar>(p + offset), t, &g_plus);
        field(Vector3<Scalar>(p - offset), t, &g_minus);
        hessian->col(k) = (g_plus - g_minus) / (Scalar(2) * step);
      }
      *hessian = (Scalar(0.5) * (*hessian + hessian->transpose())).eval();
    }
    return d;
  } else {
    (void)t;
    return field_distance_hessian<Scalar>(field, p, gradient, hessian, step);
  }
}

/// A lower bound (m) on d(p, t) over t in [min(t0, t1), max(t0, t1)] (s). Static fields:
/// d(p), which is exact.
template <typename Scalar, typename Field>
Scalar field_lower_bound(const Field& field, const Vector3<Scalar>& p, Scalar t0, Scalar t1) {
  UNDERSTORY_REQUIRE_ANY_DISTANCE_FIELD(Field, Scalar);
  if constexpr (is_time_aware_field_v<Field, Scalar>) {
    return static_cast<Scalar>(t0 <= t1 ? field.lower_bound(p, t0, t1)
                                        : field.lower_bound(p, t1, t0));
  } else {
    (void)t0;
    (void)t1;
    return field_distance<Scalar>(field, p, nullptr);
  }
}

}  // namespace understory
