#include "slam/synthetic/shapes.h"

#include <cmath>
#include <limits>

namespace mcoo::synthetic {
namespace {

constexpr float kEpsilon = 1e-4f;

// Solves a t^2 + b t + c = 0; returns false without real roots. t0 <= t1.
bool SolveQuadratic(float a, float b, float c, float* t0, float* t1) {
  if (std::abs(a) < 1e-12f) {
    if (std::abs(b) < 1e-12f) return false;
    *t0 = *t1 = -c / b;
    return true;
  }
  const float discriminant = b * b - 4.0f * a * c;
  if (discriminant < 0.0f) return false;
  const float root = std::sqrt(discriminant);
  // Numerically stable form.
  const float q = -0.5f * (b + (b >= 0.0f ? root : -root));
  float r0 = q / a;
  float r1 = q != 0.0f ? c / q : r0;
  if (r0 > r1) std::swap(r0, r1);
  *t0 = r0;
  *t1 = r1;
  return true;
}

bool IntersectBox(const Eigen::Vector3f& o, const Eigen::Vector3f& d, const Eigen::Vector3f& h,
                  float t_max, Hit* hit) {
  float t_near = -std::numeric_limits<float>::infinity();
  float t_far = std::numeric_limits<float>::infinity();
  int near_axis = 0;
  for (int axis = 0; axis < 3; ++axis) {
    if (std::abs(d[axis]) < 1e-12f) {
      if (o[axis] < -h[axis] || o[axis] > h[axis]) return false;
      continue;
    }
    const float inv = 1.0f / d[axis];
    float t0 = (-h[axis] - o[axis]) * inv;
    float t1 = (h[axis] - o[axis]) * inv;
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_near) {
      t_near = t0;
      near_axis = axis;
    }
    t_far = std::min(t_far, t1);
    if (t_near > t_far) return false;
  }
  if (t_near < kEpsilon || t_near >= t_max) return false;
  hit->t = t_near;
  hit->local_point = o + t_near * d;
  hit->local_normal = Eigen::Vector3f::Zero();
  const float sign = d[near_axis] > 0.0f ? -1.0f : 1.0f;
  hit->local_normal[near_axis] = sign;
  hit->part = 2 * near_axis + (sign > 0.0f ? 0 : 1);
  return true;
}

bool IntersectCylinder(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float r, float h,
                       float t_max, Hit* hit) {
  float best = t_max;
  bool found = false;
  float t0;
  float t1;
  const float a = d.x() * d.x() + d.y() * d.y();
  if (a > 1e-12f && SolveQuadratic(a, 2.0f * (o.x() * d.x() + o.y() * d.y()),
                                   o.x() * o.x() + o.y() * o.y() - r * r, &t0, &t1)) {
    for (const float t : {t0, t1}) {
      if (t < kEpsilon || t >= best) continue;
      const float z = o.z() + t * d.z();
      if (z < -h || z > h) continue;
      best = t;
      found = true;
      hit->part = 0;
      hit->local_point = o + t * d;
      hit->local_normal = Eigen::Vector3f(hit->local_point.x(), hit->local_point.y(), 0.0f) / r;
      break;
    }
  }
  if (std::abs(d.z()) > 1e-12f) {
    for (const float cap : {h, -h}) {
      const float t = (cap - o.z()) / d.z();
      if (t < kEpsilon || t >= best) continue;
      const float x = o.x() + t * d.x();
      const float y = o.y() + t * d.y();
      if (x * x + y * y > r * r) continue;
      best = t;
      found = true;
      hit->part = cap > 0.0f ? 1 : 2;
      hit->local_point = Eigen::Vector3f(x, y, cap);
      hit->local_normal = Eigen::Vector3f(0.0f, 0.0f, cap > 0.0f ? 1.0f : -1.0f);
    }
  }
  if (found) hit->t = best;
  return found;
}

bool IntersectEllipsoid(const Eigen::Vector3f& o, const Eigen::Vector3f& d,
                        const Eigen::Vector3f& s, float t_max, Hit* hit) {
  const Eigen::Vector3f os = o.cwiseQuotient(s);
  const Eigen::Vector3f ds = d.cwiseQuotient(s);
  float t0;
  float t1;
  if (!SolveQuadratic(ds.squaredNorm(), 2.0f * os.dot(ds), os.squaredNorm() - 1.0f, &t0, &t1)) {
    return false;
  }
  const float t = t0 >= kEpsilon ? t0 : t1;
  if (t < kEpsilon || t >= t_max) return false;
  hit->t = t;
  hit->part = 0;
  hit->local_point = o + t * d;
  hit->local_normal = hit->local_point.cwiseQuotient(s.cwiseProduct(s)).normalized();
  return true;
}

bool IntersectCone(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float r_bottom, float r_top,
                   float h, float t_max, Hit* hit) {
  // Radius as a function of z: r(z) = mid + k z.
  const float mid = 0.5f * (r_bottom + r_top);
  const float k = (r_top - r_bottom) / (2.0f * h);
  const float base = mid + k * o.z();
  float best = t_max;
  bool found = false;
  float t0;
  float t1;
  if (SolveQuadratic(d.x() * d.x() + d.y() * d.y() - k * k * d.z() * d.z(),
                     2.0f * (o.x() * d.x() + o.y() * d.y() - k * d.z() * base),
                     o.x() * o.x() + o.y() * o.y() - base * base, &t0, &t1)) {
    for (const float t : {t0, t1}) {
      if (t < kEpsilon || t >= best) continue;
      const float z = o.z() + t * d.z();
      if (z < -h || z > h || mid + k * z < 0.0f) continue;
      best = t;
      found = true;
      hit->part = 0;
      hit->local_point = o + t * d;
      hit->local_normal =
          Eigen::Vector3f(hit->local_point.x(), hit->local_point.y(), -k * (mid + k * z))
              .normalized();
      break;
    }
  }
  if (std::abs(d.z()) > 1e-12f) {
    for (const float cap : {h, -h}) {
      const float radius = cap > 0.0f ? r_top : r_bottom;
      if (radius <= 0.0f) continue;
      const float t = (cap - o.z()) / d.z();
      if (t < kEpsilon || t >= best) continue;
      const float x = o.x() + t * d.x();
      const float y = o.y() + t * d.y();
      if (x * x + y * y > radius * radius) continue;
      best = t;
      found = true;
      hit->part = cap > 0.0f ? 1 : 2;
      hit->local_point = Eigen::Vector3f(x, y, cap);
      hit->local_normal = Eigen::Vector3f(0.0f, 0.0f, cap > 0.0f ? 1.0f : -1.0f);
    }
  }
  if (found) hit->t = best;
  return found;
}

}  // namespace

Eigen::Vector3f PrimitiveHalfExtents(const Primitive& primitive) {
  const Eigen::Matrix3f& r = primitive.world_from_local;
  const Eigen::Vector3f& s = primitive.size;
  Eigen::Vector3f half;
  for (int i = 0; i < 3; ++i) {
    switch (primitive.shape) {
      case ShapeType::kBox:
        half[i] = std::abs(r(i, 0)) * s.x() + std::abs(r(i, 1)) * s.y() + std::abs(r(i, 2)) * s.z();
        break;
      case ShapeType::kEllipsoid:
        half[i] = std::sqrt(r(i, 0) * r(i, 0) * s.x() * s.x() + r(i, 1) * r(i, 1) * s.y() * s.y() +
                            r(i, 2) * r(i, 2) * s.z() * s.z());
        break;
      case ShapeType::kCylinder:
      case ShapeType::kCone: {
        const float radius =
            primitive.shape == ShapeType::kCylinder ? s.x() : std::max(s.x(), s.y());
        const float axis = std::abs(r(i, 2));
        half[i] = axis * s.z() + radius * std::sqrt(std::max(0.0f, 1.0f - axis * axis));
        break;
      }
    }
  }
  return half;
}

Aabb PrimitiveBounds(const Primitive& primitive) {
  const Eigen::Vector3f half = PrimitiveHalfExtents(primitive);
  Aabb box;
  box.min = primitive.center - half;
  box.max = primitive.center + half;
  return box;
}

bool IntersectPrimitive(const Primitive& primitive, const Ray& ray, float t_max, Hit* hit) {
  const Eigen::Matrix3f local_from_world = primitive.world_from_local.transpose();
  const Eigen::Vector3f o = local_from_world * (ray.origin - primitive.center);
  const Eigen::Vector3f d = local_from_world * ray.direction;
  const Eigen::Vector3f& s = primitive.size;
  switch (primitive.shape) {
    case ShapeType::kBox:
      return IntersectBox(o, d, s, t_max, hit);
    case ShapeType::kCylinder:
      return IntersectCylinder(o, d, s.x(), s.z(), t_max, hit);
    case ShapeType::kEllipsoid:
      return IntersectEllipsoid(o, d, s, t_max, hit);
    case ShapeType::kCone:
      return IntersectCone(o, d, s.x(), s.y(), s.z(), t_max, hit);
  }
  return false;
}

}  // namespace mcoo::synthetic
