#include "slam/synthetic/object_catalog.h"

#include <cmath>
#include <stdexcept>

#include <Eigen/Geometry>

#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {
namespace {

constexpr float kPi = 3.14159265358979f;

Eigen::Matrix3f RotX(float angle) {
  return Eigen::AngleAxisf(angle, Eigen::Vector3f::UnitX()).toRotationMatrix();
}
Eigen::Matrix3f RotZ(float angle) {
  return Eigen::AngleAxisf(angle, Eigen::Vector3f::UnitZ()).toRotationMatrix();
}

// Rotation taking a local z axis onto object x, y or z.
Eigen::Matrix3f AxisRotation(char axis) {
  if (axis == 'x') {
    // local x -> +y, local y -> +z, local z -> +x: cap faces read upright from +x.
    Eigen::Matrix3f r;
    r << 0, 0, 1, 1, 0, 0, 0, 1, 0;
    return r;
  }
  if (axis == 'y') return RotX(-0.5f * kPi);
  return Eigen::Matrix3f::Identity();
}

// Collects parts in the object frame.
class ModelBuilder {
 public:
  ModelBuilder(std::string class_name, uint64_t seed) : rng_(seed) {
    model_.class_name = std::move(class_name);
  }

  Random& rng() { return rng_; }
  float U(float lo, float hi) { return static_cast<float>(rng_.Uniform(lo, hi)); }
  bool Chance(double p) { return rng_.Chance(p); }
  // A palette colour with a small brightness variation.
  Rgb Color(std::initializer_list<Rgb> palette) {
    const Rgb* begin = palette.begin();
    return begin[rng_.Index(static_cast<int>(palette.size()))] * U(0.88f, 1.1f);
  }

  Primitive& Add(ShapeType shape, const Eigen::Vector3f& center, const Eigen::Vector3f& size,
                 Material material, const Rgb& color,
                 const Eigen::Matrix3f& rotation = Eigen::Matrix3f::Identity()) {
    Primitive p;
    p.shape = shape;
    p.material = material;
    p.world_from_local = rotation;
    p.center = center;
    p.size = size;
    p.color = color;
    p.param = rng_.NextU32();
    model_.parts.push_back(p);
    return model_.parts.back();
  }
  Primitive& Box(const Eigen::Vector3f& center, const Eigen::Vector3f& half, Material material,
                 const Rgb& color, const Eigen::Matrix3f& rotation = Eigen::Matrix3f::Identity()) {
    return Add(ShapeType::kBox, center, half, material, color, rotation);
  }
  Primitive& Cylinder(const Eigen::Vector3f& center, float radius, float half_height, char axis,
                      Material material, const Rgb& color) {
    return Add(ShapeType::kCylinder, center, Eigen::Vector3f(radius, radius, half_height), material,
               color, AxisRotation(axis));
  }
  Primitive& Ellipsoid(const Eigen::Vector3f& center, const Eigen::Vector3f& semi_axes,
                       Material material, const Rgb& color) {
    return Add(ShapeType::kEllipsoid, center, semi_axes, material, color);
  }
  Primitive& Cone(const Eigen::Vector3f& center, float r_bottom, float r_top, float half_height,
                  Material material, const Rgb& color) {
    return Add(ShapeType::kCone, center, Eigen::Vector3f(r_bottom, r_top, half_height), material,
               color);
  }
  // A square bar from p0 to p1.
  Primitive& Bar(const Eigen::Vector3f& p0, const Eigen::Vector3f& p1, float half_thickness,
                 Material material, const Rgb& color) {
    const Eigen::Vector3f axis = p1 - p0;
    const Eigen::Matrix3f rotation =
        Eigen::Quaternionf::FromTwoVectors(Eigen::Vector3f::UnitX(), axis.normalized())
            .toRotationMatrix();
    return Box(0.5f * (p0 + p1),
               Eigen::Vector3f(0.5f * axis.norm(), half_thickness, half_thickness), material, color,
               rotation);
  }

  ObjectModel Finish() {
    Aabb box;
    for (const Primitive& part : model_.parts) box.Extend(PrimitiveBounds(part));
    model_.box_min = box.min;
    model_.box_max = box.max;
    return std::move(model_);
  }

 private:
  ObjectModel model_;
  Random rng_;
};

using V = Eigen::Vector3f;

const Rgb kBlack(0.03f, 0.03f, 0.03f);
const Rgb kTyre(0.04f, 0.04f, 0.04f);
const Rgb kHeadlight(1.0f, 0.97f, 0.86f);
const Rgb kTailLight(0.55f, 0.02f, 0.02f);

void AddLightsAndPlates(ModelBuilder& b, float length, float width, float z) {
  const float hl = 0.5f * length;
  for (const float side : {1.0f, -1.0f}) {
    b.Box(V(hl + 0.005f, side * (0.5f * width - 0.3f), z), V(0.02f, 0.15f, 0.05f), Material::kLamp,
          kHeadlight);
    b.Box(V(-hl - 0.005f, side * (0.5f * width - 0.22f), z + 0.02f), V(0.02f, 0.13f, 0.05f),
          Material::kPaint, kTailLight);
  }
  const Rgb plate(0.85f, 0.82f, 0.55f);
  b.Box(V(hl + 0.012f, 0.0f, z - 0.22f), V(0.012f, 0.26f, 0.06f), Material::kLicensePlate, plate);
  b.Box(V(-hl - 0.012f, 0.0f, z - 0.18f), V(0.012f, 0.26f, 0.06f), Material::kLicensePlate, plate);
}

ObjectModel Car(uint64_t seed) {
  ModelBuilder b("car", seed);
  const float length = b.U(3.9f, 4.8f);
  const float width = b.U(1.70f, 1.90f);
  const float radius = b.U(0.30f, 0.34f);
  const float z0 = 0.25f;
  const float body_h = b.U(0.62f, 0.78f);
  const Rgb paint = b.Color({{0.80f, 0.80f, 0.78f},
                             {0.04f, 0.04f, 0.05f},
                             {0.50f, 0.51f, 0.53f},
                             {0.18f, 0.19f, 0.20f},
                             {0.55f, 0.05f, 0.04f},
                             {0.05f, 0.14f, 0.45f},
                             {0.08f, 0.26f, 0.14f},
                             {0.75f, 0.55f, 0.08f},
                             {0.60f, 0.52f, 0.40f}});
  b.Box(V(0, 0, z0 + 0.5f * body_h), V(0.5f * length, 0.5f * width, 0.5f * body_h),
        Material::kPaint, paint);
  const float cabin_l = length * b.U(0.46f, 0.58f);
  const float cabin_h = b.U(0.44f, 0.58f);
  const float cabin_x = -length * b.U(0.02f, 0.10f);
  b.Box(V(cabin_x, 0, z0 + body_h + 0.5f * cabin_h),
        V(0.5f * cabin_l, 0.5f * width - 0.08f, 0.5f * cabin_h), Material::kCabin, paint);
  for (const float x : {0.5f * length - 0.8f, -0.5f * length + 0.75f}) {
    for (const float side : {1.0f, -1.0f}) {
      b.Cylinder(V(x, side * (0.5f * width - 0.12f), radius), radius, 0.11f, 'y', Material::kRubber,
                 kTyre);
    }
  }
  for (const float side : {1.0f, -1.0f}) {
    b.Box(V(cabin_x + 0.5f * cabin_l - 0.05f, side * (0.5f * width + 0.07f), z0 + body_h + 0.06f),
          V(0.06f, 0.07f, 0.05f), Material::kPaint, paint);
  }
  AddLightsAndPlates(b, length, width, z0 + 0.72f * body_h);
  return b.Finish();
}

ObjectModel Truck(uint64_t seed) {
  ModelBuilder b("truck", seed);
  const float cab_l = b.U(1.8f, 2.2f);
  const float width = 2.35f;
  const float z0 = 0.55f;
  const float cab_h = b.U(2.1f, 2.5f);
  const float cargo_l = b.U(4.5f, 6.5f);
  const float cargo_h = b.U(2.6f, 3.1f);
  const float length = cab_l + 0.15f + cargo_l;
  const Rgb cab = b.Color({{0.80f, 0.80f, 0.78f},
                           {0.55f, 0.06f, 0.04f},
                           {0.06f, 0.16f, 0.45f},
                           {0.75f, 0.55f, 0.06f},
                           {0.12f, 0.30f, 0.14f}});
  const Rgb cargo = b.Color(
      {{0.82f, 0.82f, 0.80f}, {0.55f, 0.56f, 0.57f}, {0.60f, 0.30f, 0.08f}, {0.10f, 0.22f, 0.40f}});
  const float front = 0.5f * length;
  b.Box(V(front - 0.5f * cab_l, 0, z0 + 0.3f * cab_h), V(0.5f * cab_l, 0.5f * width, 0.3f * cab_h),
        Material::kPaint, cab);
  b.Box(V(front - 0.5f * cab_l - 0.05f, 0, z0 + 0.8f * cab_h),
        V(0.5f * cab_l - 0.05f, 0.5f * width - 0.05f, 0.2f * cab_h), Material::kCabin, cab);
  const float cargo_x = -0.5f * length + 0.5f * cargo_l;
  b.Box(V(cargo_x, 0, z0 + 0.15f + 0.5f * cargo_h), V(0.5f * cargo_l, 1.2f, 0.5f * cargo_h),
        Material::kPaint, cargo);
  // Company lettering on both sides of the box.
  for (const float side : {1.0f, -1.0f}) {
    b.Box(V(cargo_x, side * 1.206f, z0 + 0.15f + 0.6f * cargo_h), V(0.006f, 0.4f * cargo_l, 0.3f),
          Material::kLicensePlate, Rgb(0.8f, 0.8f, 0.7f), RotZ(0.5f * kPi));
  }
  b.Box(V(0, 0, z0 - 0.1f), V(0.5f * length - 0.3f, 0.6f, 0.15f), Material::kMetal,
        Rgb(0.08f, 0.08f, 0.08f));
  const float radius = 0.5f;
  for (const float x : {front - 0.55f * cab_l, -0.5f * length + 1.2f, -0.5f * length + 2.3f}) {
    for (const float side : {1.0f, -1.0f}) {
      b.Cylinder(V(x, side * (0.5f * width - 0.15f), radius), radius, 0.15f, 'y', Material::kRubber,
                 kTyre);
    }
  }
  AddLightsAndPlates(b, length, width, z0 + 0.35f);
  return b.Finish();
}

ObjectModel Bus(uint64_t seed) {
  ModelBuilder b("bus", seed);
  const float length = b.U(10.5f, 12.0f);
  const float width = 2.5f;
  const float height = b.U(2.9f, 3.1f);
  const float z0 = 0.35f;
  const Rgb paint = b.Color({{0.80f, 0.62f, 0.06f},
                             {0.60f, 0.06f, 0.05f},
                             {0.06f, 0.20f, 0.50f},
                             {0.82f, 0.82f, 0.80f},
                             {0.10f, 0.40f, 0.18f}});
  b.Box(V(0, 0, z0 + 0.5f * height), V(0.5f * length, 0.5f * width, 0.5f * height),
        Material::kBusBody, paint);
  b.Box(V(-0.1f * length, 0, z0 + height + 0.15f), V(1.2f, 0.8f, 0.15f), Material::kMetal,
        Rgb(0.6f, 0.6f, 0.6f));
  const float radius = 0.5f;
  for (const float x : {0.5f * length - 2.4f, -0.5f * length + 2.8f}) {
    for (const float side : {1.0f, -1.0f}) {
      b.Cylinder(V(x, side * (0.5f * width - 0.15f), radius), radius, 0.15f, 'y', Material::kRubber,
                 kTyre);
    }
  }
  AddLightsAndPlates(b, length, width, z0 + 0.45f);
  return b.Finish();
}

ObjectModel Bicycle(uint64_t seed) {
  ModelBuilder b("bicycle", seed);
  const float r = b.U(0.32f, 0.36f);
  const float wheelbase = b.U(1.0f, 1.1f);
  const Rgb frame = b.Color({{0.60f, 0.05f, 0.05f},
                             {0.05f, 0.05f, 0.05f},
                             {0.10f, 0.25f, 0.55f},
                             {0.80f, 0.80f, 0.78f},
                             {0.10f, 0.40f, 0.20f}});
  const float t = 0.018f;
  const V rear(-0.5f * wheelbase, 0, r);
  const V front(0.5f * wheelbase, 0, r);
  const V bracket(-0.08f, 0, r - 0.04f);
  const V seat(-0.26f, 0, r + 0.55f);
  const V head_top(0.5f * wheelbase - 0.14f, 0, r + 0.56f);
  const V head_bottom(0.5f * wheelbase - 0.10f, 0, r + 0.42f);
  b.Cylinder(rear, r, 0.018f, 'y', Material::kRubber, kTyre);
  b.Cylinder(front, r, 0.018f, 'y', Material::kRubber, kTyre);
  b.Bar(bracket, seat, t, Material::kPaint, frame);
  b.Bar(seat + V(0.02f, 0, -0.05f), head_top, t, Material::kPaint, frame);
  b.Bar(bracket, head_bottom, t, Material::kPaint, frame);
  b.Bar(bracket, rear, 0.8f * t, Material::kPaint, frame);
  b.Bar(seat + V(0.03f, 0, -0.08f), rear, 0.8f * t, Material::kPaint, frame);
  b.Bar(head_bottom, front, t, Material::kMetal, Rgb(0.5f, 0.5f, 0.52f));
  b.Bar(head_bottom, head_top + V(-0.02f, 0, 0.12f), t, Material::kPaint, frame);
  const V bar_centre = head_top + V(-0.02f, 0, 0.12f);
  b.Bar(bar_centre + V(0, -0.28f, 0), bar_centre + V(0, 0.28f, 0), 0.013f, Material::kMetal,
        Rgb(0.15f, 0.15f, 0.15f));
  b.Box(seat + V(-0.02f, 0, 0.05f), V(0.13f, 0.07f, 0.03f), Material::kPaint, kBlack);
  return b.Finish();
}

ObjectModel Motorcycle(uint64_t seed) {
  ModelBuilder b("motorcycle", seed);
  const float r = 0.3f;
  const float wheelbase = b.U(1.35f, 1.5f);
  const Rgb paint = b.Color({{0.60f, 0.05f, 0.05f},
                             {0.05f, 0.05f, 0.05f},
                             {0.10f, 0.20f, 0.55f},
                             {0.80f, 0.55f, 0.05f},
                             {0.75f, 0.75f, 0.73f}});
  const Rgb chrome(0.6f, 0.6f, 0.62f);
  b.Cylinder(V(-0.5f * wheelbase, 0, r), r, 0.06f, 'y', Material::kRubber, kTyre);
  b.Cylinder(V(0.5f * wheelbase, 0, r), r, 0.055f, 'y', Material::kRubber, kTyre);
  b.Box(V(0.0f, 0, 0.42f), V(0.25f, 0.15f, 0.15f), Material::kMetal, Rgb(0.12f, 0.12f, 0.12f));
  b.Ellipsoid(V(0.05f, 0, 0.62f), V(0.55f, 0.17f, 0.2f), Material::kPaint, paint);
  b.Ellipsoid(V(0.25f, 0, 0.82f), V(0.28f, 0.16f, 0.12f), Material::kPaint, paint);
  b.Box(V(-0.3f, 0, 0.82f), V(0.3f, 0.14f, 0.05f), Material::kPaint, kBlack);
  const V fork_top(0.5f * wheelbase - 0.2f, 0, 1.0f);
  b.Bar(V(0.5f * wheelbase, 0, r), fork_top, 0.025f, Material::kMetal, chrome);
  b.Bar(fork_top + V(0, -0.35f, 0.02f), fork_top + V(0, 0.35f, 0.02f), 0.015f, Material::kMetal,
        Rgb(0.1f, 0.1f, 0.1f));
  b.Cylinder(V(0.5f * wheelbase - 0.1f, 0, 0.9f), 0.09f, 0.04f, 'x', Material::kLamp, kHeadlight);
  b.Cylinder(V(-0.3f, -0.2f, 0.33f), 0.05f, 0.4f, 'x', Material::kMetal, chrome);
  return b.Finish();
}

ObjectModel Tree(uint64_t seed) {
  ModelBuilder b("tree", seed);
  const Rgb bark = b.Color({{0.22f, 0.15f, 0.09f}, {0.28f, 0.22f, 0.16f}, {0.18f, 0.16f, 0.14f}});
  if (b.Chance(0.3)) {
    // Conifer.
    const float trunk_h = b.U(1.0f, 1.5f);
    const float crown_h = b.U(4.0f, 6.0f);
    b.Cylinder(V(0, 0, 0.5f * (trunk_h + 0.5f)), b.U(0.1f, 0.16f), 0.5f * (trunk_h + 0.5f), 'z',
               Material::kBark, bark);
    b.Cone(V(0, 0, trunk_h + 0.5f * crown_h), b.U(1.2f, 1.8f), 0.05f, 0.5f * crown_h,
           Material::kFoliage, b.Color({{0.05f, 0.16f, 0.05f}, {0.07f, 0.20f, 0.08f}}));
    return b.Finish();
  }
  const float trunk_h = b.U(2.0f, 3.0f);
  const float a = b.U(1.5f, 2.4f);
  const float c = a * b.U(0.8f, 1.1f);
  b.Cylinder(V(0, 0, 0.5f * (trunk_h + c)), b.U(0.12f, 0.22f), 0.5f * (trunk_h + c), 'z',
             Material::kBark, bark);
  const Rgb leaves = b.Color(
      {{0.11f, 0.25f, 0.06f}, {0.15f, 0.30f, 0.08f}, {0.20f, 0.29f, 0.06f}, {0.34f, 0.24f, 0.06f}});
  b.Ellipsoid(V(0, 0, trunk_h + 0.85f * c), V(a, a * b.U(0.85f, 1.1f), c), Material::kFoliage,
              leaves);
  if (b.Chance(0.5)) {
    const float angle = b.U(0.0f, 2.0f * kPi);
    b.Ellipsoid(V(0.4f * a * std::cos(angle), 0.4f * a * std::sin(angle), trunk_h + 1.3f * c),
                V(0.6f * a, 0.6f * a, 0.6f * c), Material::kFoliage, leaves * 1.1f);
  }
  return b.Finish();
}

ObjectModel Bench(uint64_t seed) {
  ModelBuilder b("bench", seed);
  const float length = b.U(1.5f, 2.0f);
  const Rgb seat = b.Color({{0.35f, 0.20f, 0.10f}, {0.45f, 0.30f, 0.16f}, {0.10f, 0.28f, 0.14f}});
  const Rgb metal = b.Color({{0.08f, 0.08f, 0.08f}, {0.30f, 0.30f, 0.32f}});
  b.Box(V(0, 0, 0.45f), V(0.5f * length, 0.22f, 0.025f), Material::kWood, seat);
  b.Box(V(0, -0.21f, 0.72f), V(0.5f * length, 0.025f, 0.2f), Material::kWood, seat, RotX(0.17f));
  for (const float side : {1.0f, -1.0f}) {
    b.Box(V(side * (0.5f * length - 0.15f), 0, 0.22f), V(0.03f, 0.22f, 0.22f), Material::kMetal,
          metal);
    b.Box(V(side * (0.5f * length - 0.05f), 0, 0.62f), V(0.03f, 0.22f, 0.02f), Material::kMetal,
          metal);
  }
  return b.Finish();
}

ObjectModel FireHydrant(uint64_t seed) {
  ModelBuilder b("fire hydrant", seed);
  const Rgb paint = b.Color(
      {{0.60f, 0.05f, 0.04f}, {0.80f, 0.60f, 0.05f}, {0.10f, 0.35f, 0.12f}, {0.55f, 0.56f, 0.58f}});
  const Rgb cap = b.Chance(0.4) ? Rgb(0.85f, 0.85f, 0.82f) : paint;
  const float s = b.U(0.9f, 1.15f);
  b.Cylinder(V(0, 0, 0.03f), 0.16f * s, 0.03f, 'z', Material::kPaint, paint * 0.8f);
  b.Cylinder(V(0, 0, 0.33f * s), 0.11f * s, 0.28f * s, 'z', Material::kPaint, paint);
  b.Ellipsoid(V(0, 0, 0.61f * s), V(0.115f * s, 0.115f * s, 0.09f * s), Material::kPaint, cap);
  b.Cylinder(V(0, 0, 0.71f * s), 0.03f * s, 0.025f * s, 'z', Material::kPaint, cap);
  for (const float side : {1.0f, -1.0f}) {
    b.Cylinder(V(0, side * 0.14f * s, 0.45f * s), 0.045f * s, 0.05f * s, 'y', Material::kPaint,
               cap);
  }
  b.Cylinder(V(0.15f * s, 0, 0.42f * s), 0.06f * s, 0.05f * s, 'x', Material::kPaint, cap);
  return b.Finish();
}

ObjectModel TrafficCone(uint64_t seed) {
  ModelBuilder b("traffic cone", seed);
  const float height = b.U(0.5f, 0.9f);
  const Rgb orange = b.Color({{0.85f, 0.30f, 0.03f}, {0.90f, 0.40f, 0.05f}});
  b.Box(V(0, 0, 0.015f), V(0.2f * height / 0.7f, 0.2f * height / 0.7f, 0.015f), Material::kPaint,
        b.Chance(0.5) ? kBlack : orange * 0.9f);
  b.Cone(V(0, 0, 0.03f + 0.5f * height), 0.16f * height / 0.7f, 0.025f, 0.5f * height,
         Material::kConeStripes, orange)
      .param = 0;
  return b.Finish();
}

ObjectModel TrashBin(uint64_t seed) {
  ModelBuilder b("trash bin", seed);
  const Rgb paint = b.Color({{0.08f, 0.30f, 0.10f},
                             {0.35f, 0.35f, 0.36f},
                             {0.05f, 0.05f, 0.05f},
                             {0.06f, 0.16f, 0.45f},
                             {0.30f, 0.18f, 0.08f}});
  if (b.Chance(0.5)) {
    const float r = b.U(0.25f, 0.3f);
    b.Cylinder(V(0, 0, 0.45f), r, 0.45f, 'z', Material::kPaint, paint);
    b.Cylinder(V(0, 0, 0.925f), r + 0.02f, 0.025f, 'z', Material::kPaint, paint * 0.7f);
    b.Cylinder(V(0, 0, 0.7f), r + 0.006f, 0.03f, 'z', Material::kMetal, Rgb(0.55f, 0.55f, 0.57f));
  } else {
    b.Box(V(0, 0, 0.5f), V(0.29f, 0.36f, 0.46f), Material::kPaint, paint);
    b.Box(V(-0.02f, 0, 0.975f), V(0.32f, 0.38f, 0.025f), Material::kPaint, paint * 0.75f);
    b.Bar(V(-0.33f, -0.25f, 0.92f), V(-0.33f, 0.25f, 0.92f), 0.02f, Material::kPaint, paint * 0.6f);
    for (const float side : {1.0f, -1.0f}) {
      b.Cylinder(V(-0.25f, side * 0.3f, 0.1f), 0.1f, 0.03f, 'y', Material::kRubber, kTyre);
    }
  }
  return b.Finish();
}

ObjectModel StreetLamp(uint64_t seed) {
  ModelBuilder b("street lamp", seed);
  const float height = b.U(5.5f, 7.0f);
  const Rgb metal = b.Color({{0.10f, 0.18f, 0.12f}, {0.30f, 0.30f, 0.32f}, {0.06f, 0.06f, 0.06f}});
  b.Cylinder(V(0, 0, 0.35f), 0.14f, 0.35f, 'z', Material::kMetal, metal);
  b.Cylinder(V(0, 0, 0.5f * height), 0.07f, 0.5f * height, 'z', Material::kMetal, metal);
  if (b.Chance(0.35)) {
    b.Ellipsoid(V(0, 0, height + 0.22f), V(0.25f, 0.25f, 0.25f), Material::kLamp,
                Rgb(1.0f, 0.98f, 0.92f));
    return b.Finish();
  }
  const float arm = b.U(1.2f, 1.8f);
  b.Box(V(0.5f * arm, 0, height - 0.1f), V(0.5f * arm, 0.04f, 0.04f), Material::kMetal, metal);
  b.Box(V(arm, 0, height - 0.2f), V(0.3f, 0.14f, 0.07f), Material::kMetal, metal);
  b.Box(V(arm, 0, height - 0.275f), V(0.25f, 0.1f, 0.01f), Material::kLamp,
        Rgb(1.1f, 1.05f, 0.95f));
  return b.Finish();
}

ObjectModel TrafficSign(uint64_t seed) {
  ModelBuilder b("traffic sign", seed);
  const float height = b.U(2.0f, 2.6f);
  b.Cylinder(V(0, 0, 0.5f * height), 0.035f, 0.5f * height, 'z', Material::kMetal,
             Rgb(0.5f, 0.5f, 0.52f));
  const uint32_t pattern = static_cast<uint32_t>(b.rng().Index(6));
  const V plate(0.05f, 0, height + 0.3f);
  if (pattern == 4) {
    b.Box(plate, V(0.012f, 0.32f, 0.32f), Material::kSignPlate, Rgb(0.85f, 0.65f, 0.05f),
          RotX(0.25f * kPi))
        .param = pattern;
  } else if (pattern == 5) {
    b.Box(plate, V(0.012f, 0.3f, 0.3f), Material::kSignPlate, Rgb(0.04f, 0.18f, 0.55f)).param =
        pattern;
  } else {
    b.Cylinder(plate, 0.32f, 0.012f, 'x', Material::kSignPlate, Rgb(0.6f, 0.1f, 0.1f)).param =
        pattern + 6u * static_cast<uint32_t>(b.rng().Index(20));
  }
  return b.Finish();
}

ObjectModel Mailbox(uint64_t seed) {
  ModelBuilder b("mailbox", seed);
  const int variant = b.rng().Index(3);
  if (variant == 0) {
    const Rgb blue = b.Color({{0.05f, 0.15f, 0.45f}});
    b.Box(V(0, 0, 0.6f), V(0.25f, 0.23f, 0.35f), Material::kPaint, blue);
    b.Cylinder(V(0, 0, 0.95f), 0.23f, 0.25f, 'x', Material::kPaint, blue);
    for (const float x : {0.2f, -0.2f}) {
      for (const float y : {0.18f, -0.18f}) {
        b.Box(V(x, y, 0.125f), V(0.025f, 0.025f, 0.125f), Material::kPaint, blue * 0.6f);
      }
    }
    b.Box(V(0.255f, 0, 0.85f), V(0.01f, 0.12f, 0.02f), Material::kPaint, kBlack);
  } else if (variant == 1) {
    const Rgb red = b.Color({{0.62f, 0.04f, 0.03f}});
    b.Cylinder(V(0, 0, 0.7f), 0.24f, 0.7f, 'z', Material::kPaint, red);
    b.Ellipsoid(V(0, 0, 1.4f), V(0.27f, 0.27f, 0.12f), Material::kPaint, red);
    b.Box(V(0.235f, 0, 1.15f), V(0.02f, 0.1f, 0.015f), Material::kPaint, kBlack);
    b.Cylinder(V(0, 0, 0.05f), 0.26f, 0.05f, 'z', Material::kPaint, kBlack);
  } else {
    const Rgb yellow = b.Color({{0.85f, 0.65f, 0.05f}});
    b.Cylinder(V(0, 0, 0.55f), 0.04f, 0.55f, 'z', Material::kMetal, Rgb(0.4f, 0.4f, 0.42f));
    b.Box(V(0, 0, 1.3f), V(0.15f, 0.22f, 0.25f), Material::kPaint, yellow);
    b.Box(V(0.155f, 0, 1.42f), V(0.01f, 0.12f, 0.015f), Material::kPaint, kBlack);
  }
  return b.Finish();
}

ObjectModel Bollard(uint64_t seed) {
  ModelBuilder b("bollard", seed);
  const float r = b.U(0.08f, 0.12f);
  const float height = b.U(0.8f, 1.0f);
  const Rgb paint = b.Color({{0.08f, 0.08f, 0.08f}, {0.30f, 0.30f, 0.31f}, {0.55f, 0.06f, 0.05f}});
  b.Cylinder(V(0, 0, 0.5f * height), r, 0.5f * height, 'z', Material::kConeStripes, paint).param =
      1;
  b.Ellipsoid(V(0, 0, height), V(r, r, 0.6f * r), Material::kPaint, paint);
  return b.Finish();
}

ObjectModel PottedPlant(uint64_t seed) {
  ModelBuilder b("potted plant", seed);
  const Rgb pot = b.Color({{0.55f, 0.28f, 0.15f}, {0.45f, 0.45f, 0.44f}, {0.12f, 0.12f, 0.12f}});
  const float s = b.U(0.8f, 1.2f);
  b.Cone(V(0, 0, 0.25f * s), b.U(0.2f, 0.25f) * s, b.U(0.28f, 0.35f) * s, 0.25f * s,
         Material::kConcrete, pot);
  b.Ellipsoid(V(0, 0, 0.75f * s), V(0.38f, 0.38f, 0.45f) * s, Material::kFoliage,
              b.Color({{0.10f, 0.28f, 0.07f}, {0.16f, 0.32f, 0.10f}}));
  return b.Finish();
}

}  // namespace

const std::vector<ObjectClass>& ObjectClasses() {
  static const std::vector<ObjectClass> kClasses = {
      {"car", {"truck", "van"}},
      {"truck", {"bus", "car"}},
      {"bus", {"truck"}},
      {"bicycle", {"motorcycle"}},
      {"motorcycle", {"bicycle", "scooter"}},
      {"tree", {"potted plant", "bush"}},
      {"bench", {"chair"}},
      {"fire hydrant", {"bollard", "trash bin"}},
      {"traffic cone", {"bollard"}},
      {"trash bin", {"mailbox", "fire hydrant"}},
      {"street lamp", {"traffic sign", "pole"}},
      {"traffic sign", {"street lamp"}},
      {"mailbox", {"trash bin"}},
      {"bollard", {"fire hydrant", "traffic cone"}},
      {"potted plant", {"tree", "trash bin"}},
  };
  return kClasses;
}

const ObjectClass* FindObjectClass(std::string_view name) {
  for (const ObjectClass& object_class : ObjectClasses()) {
    if (object_class.name == name) return &object_class;
  }
  return nullptr;
}

ObjectModel BuildObjectModel(std::string_view class_name, uint64_t seed) {
  if (class_name == "car") return Car(seed);
  if (class_name == "truck") return Truck(seed);
  if (class_name == "bus") return Bus(seed);
  if (class_name == "bicycle") return Bicycle(seed);
  if (class_name == "motorcycle") return Motorcycle(seed);
  if (class_name == "tree") return Tree(seed);
  if (class_name == "bench") return Bench(seed);
  if (class_name == "fire hydrant") return FireHydrant(seed);
  if (class_name == "traffic cone") return TrafficCone(seed);
  if (class_name == "trash bin") return TrashBin(seed);
  if (class_name == "street lamp") return StreetLamp(seed);
  if (class_name == "traffic sign") return TrafficSign(seed);
  if (class_name == "mailbox") return Mailbox(seed);
  if (class_name == "bollard") return Bollard(seed);
  if (class_name == "potted plant") return PottedPlant(seed);
  throw std::invalid_argument("unknown object class '" + std::string(class_name) + "'");
}

}  // namespace mcoo::synthetic
