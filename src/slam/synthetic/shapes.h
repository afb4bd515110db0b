#pragma once

#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {

// The canonical shapes the synthetic world is composed of. Each is defined in
// its own local frame (z up) and placed by a rigid transform, so a handful of
// closed-form ray tests covers cars, trees, lamps and buildings alike.
enum class ShapeType : uint8_t {
  kBox,        // size = half extents (x, y, z)
  kCylinder,   // axis z; size = (radius, unused, half height)
  kEllipsoid,  // size = semi-axes (x, y, z)
  kCone,       // truncated cone along z; size = (radius at -h, radius at +h, half height h)
};

// Surface appearance; the texture functions in textures.h interpret `color`
// and `param` per material.
enum class Material : uint8_t {
  kFacade,        // building walls: windows, bricks, shop signs; param = style seed
  kRoof,          // gravel roof
  kPlatform,      // city block: kerb stones, paved sidewalk band, grass inside
  kPaint,         // painted metal/plastic with slight noise
  kCabin,         // car cabin: glass sides with pillars, painted roof
  kBusBody,       // bus body: paint with a band of windows
  kGlass,         // dark reflective glass
  kRubber,        // tyres: black with a grey rim on the caps
  kMetal,         // brushed grey metal
  kFoliage,       // leaves: green noise and speckle
  kBark,          // tree trunk: brown vertical grain
  kSignPlate,     // traffic-sign face; param = sign pattern
  kConeStripes,   // traffic cone: orange with white bands
  kWood,          // bench slats
  kConcrete,      // light concrete with fine noise
  kLamp,          // bright lamp cover
  kLicensePlate,  // white plate with dark glyphs
};

// A placed shape with its appearance and the object instance it belongs to.
struct Primitive {
  ShapeType shape = ShapeType::kBox;
  Material material = Material::kPaint;
  Eigen::Matrix3f world_from_local = Eigen::Matrix3f::Identity();  // rotation
  Eigen::Vector3f center = Eigen::Vector3f::Zero();                // local origin in the world
  Eigen::Vector3f size = Eigen::Vector3f::Ones();                  // see ShapeType
  Rgb color = Rgb(0.5f, 0.5f, 0.5f);                               // base colour (linear albedo)
  uint32_t param = 0;                                              // material-specific
  int32_t object_id = -1;                                          // instance id; -1 for scenery
};

struct Ray {
  Eigen::Vector3f origin;
  Eigen::Vector3f direction;  // unit length
};

// The nearest intersection found so far.
struct Hit {
  float t = 0.0f;                // distance along the ray
  int primitive = -1;            // index into the world's primitives; -1 = ground
  int part = 0;                  // face/cap index (box faces 0..5, caps 1/2)
  Eigen::Vector3f local_point;   // hit point in the primitive's local frame
  Eigen::Vector3f local_normal;  // outward unit normal in the local frame
};

struct Aabb {
  Eigen::Vector3f min = Eigen::Vector3f::Constant(1e30f);
  Eigen::Vector3f max = Eigen::Vector3f::Constant(-1e30f);

  void Extend(const Aabb& other) {
    min = min.cwiseMin(other.min);
    max = max.cwiseMax(other.max);
  }
  void Extend(const Eigen::Vector3f& point) {
    min = min.cwiseMin(point);
    max = max.cwiseMax(point);
  }
  Eigen::Vector3f Center() const { return 0.5f * (min + max); }
  float SurfaceArea() const {
    const Eigen::Vector3f d = (max - min).cwiseMax(0.0f);
    return 2.0f * (d.x() * d.y() + d.y() * d.z() + d.z() * d.x());
  }
};

// Half extents, along the axes of the frame the primitive is placed in, of
// the primitive's tight axis-aligned box (exact for boxes, cylinders and
// ellipsoids; cones use their larger radius).
Eigen::Vector3f PrimitiveHalfExtents(const Primitive& primitive);
Aabb PrimitiveBounds(const Primitive& primitive);

// Intersects a ray with one primitive. On a hit nearer than `t_max` (and
// beyond a small epsilon) fills `hit` (primitive index left unchanged) and
// returns true.
bool IntersectPrimitive(const Primitive& primitive, const Ray& ray, float t_max, Hit* hit);

}  // namespace mcoo::synthetic
