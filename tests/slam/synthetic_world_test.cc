#include <cmath>
#include <limits>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "graph/util/error.h"
#include "slam/synthetic/bvh.h"
#include "slam/synthetic/object_catalog.h"
#include "slam/synthetic/synthetic_math.h"
#include "slam/synthetic/textures.h"
#include "slam/synthetic/world.h"

namespace mcoo::synthetic {
namespace {

Primitive MakePrimitive(ShapeType shape, const Eigen::Vector3f& center, const Eigen::Vector3f& size,
                        const Eigen::Matrix3f& rotation = Eigen::Matrix3f::Identity()) {
  Primitive p;
  p.shape = shape;
  p.center = center;
  p.size = size;
  p.world_from_local = rotation;
  return p;
}

TEST(SyntheticShapesTest, RaysHitShapesWhereGeometrySaysSo) {
  const Ray ray{Eigen::Vector3f(-10, 0, 0), Eigen::Vector3f(1, 0, 0)};
  Hit hit;
  ASSERT_TRUE(
      IntersectPrimitive(MakePrimitive(ShapeType::kBox, {0, 0, 0}, {1, 2, 3}), ray, 100, &hit));
  EXPECT_NEAR(hit.t, 9.0f, 1e-5f);
  EXPECT_EQ(hit.part, 1);  // the -x face
  EXPECT_NEAR(hit.local_normal.x(), -1.0f, 1e-6f);

  ASSERT_TRUE(IntersectPrimitive(MakePrimitive(ShapeType::kCylinder, {0, 0, 0}, {0.5f, 0.5f, 1}),
                                 ray, 100, &hit));
  EXPECT_NEAR(hit.t, 9.5f, 1e-5f);
  EXPECT_EQ(hit.part, 0);  // the side

  ASSERT_TRUE(IntersectPrimitive(MakePrimitive(ShapeType::kEllipsoid, {0, 0, 0}, {2, 1, 1}), ray,
                                 100, &hit));
  EXPECT_NEAR(hit.t, 8.0f, 1e-5f);

  // Cone of radius 1 at z = -1 and 0 at z = +1: at z = 0 the radius is 0.5.
  ASSERT_TRUE(
      IntersectPrimitive(MakePrimitive(ShapeType::kCone, {0, 0, 0}, {1, 0, 1}), ray, 100, &hit));
  EXPECT_NEAR(hit.t, 9.5f, 1e-4f);
  EXPECT_GT(hit.local_normal.z(), 0.0f);  // the mantle leans inwards

  // From above onto the cylinder's top cap, rotated to lie along y.
  const Eigen::Matrix3f along_y =
      Eigen::AngleAxisf(-1.5707963f, Eigen::Vector3f::UnitX()).toRotationMatrix();
  const Ray down{Eigen::Vector3f(0, 0, 10), Eigen::Vector3f(0, 0, -1)};
  ASSERT_TRUE(IntersectPrimitive(
      MakePrimitive(ShapeType::kCylinder, {0, 0, 0}, {0.5f, 0.5f, 2}, along_y), down, 100, &hit));
  EXPECT_NEAR(hit.t, 9.5f, 1e-5f);

  // A miss and a hit beyond t_max.
  EXPECT_FALSE(
      IntersectPrimitive(MakePrimitive(ShapeType::kBox, {0, 5, 0}, {1, 1, 1}), ray, 100, &hit));
  EXPECT_FALSE(
      IntersectPrimitive(MakePrimitive(ShapeType::kBox, {0, 0, 0}, {1, 1, 1}), ray, 5, &hit));
}

TEST(SyntheticShapesTest, BoundsContainTheShape) {
  Random rng(3);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Matrix3f rotation =
        Eigen::Quaternionf(Eigen::Vector4f::Random().normalized()).toRotationMatrix();
    const ShapeType shape = static_cast<ShapeType>(trial % 4);
    const Primitive p = MakePrimitive(shape, {1, 2, 3}, {0.5f, 0.3f, 0.8f}, rotation);
    const Aabb box = PrimitiveBounds(p);
    // Rays from far away towards random points: every hit lies in the box.
    for (int k = 0; k < 20; ++k) {
      const Eigen::Vector3f origin =
          Eigen::Vector3f(1, 2, 3) + 5.0f * Eigen::Vector3f::Random().normalized();
      const Eigen::Vector3f target = Eigen::Vector3f(1, 2, 3) + 0.3f * Eigen::Vector3f::Random();
      Hit hit;
      if (!IntersectPrimitive(p, {origin, (target - origin).normalized()}, 100, &hit)) continue;
      const Eigen::Vector3f point = origin + hit.t * (target - origin).normalized();
      EXPECT_TRUE((point.array() >= box.min.array() - 1e-4f).all() &&
                  (point.array() <= box.max.array() + 1e-4f).all())
          << "shape " << trial % 4;
    }
  }
}

TEST(SyntheticBvhTest, MatchesBruteForce) {
  WorldOptions options;
  options.seed = 5;
  const SyntheticWorld world(options);
  const std::vector<Primitive>& primitives = world.primitives();
  const Bvh bvh(primitives);
  EXPECT_GT(bvh.node_count(), 100u);
  EXPECT_LT(bvh.depth(), 40);
  Random rng(11);
  int hits = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const Eigen::Vector3f origin(static_cast<float>(rng.Uniform(-20, 160)),
                                 static_cast<float>(rng.Uniform(-20, 110)),
                                 static_cast<float>(rng.Uniform(0.5, 4)));
    const Eigen::Vector3f direction =
        Eigen::Vector3f(static_cast<float>(rng.Normal()), static_cast<float>(rng.Normal()),
                        static_cast<float>(0.3 * rng.Normal()))
            .normalized();
    const Ray ray{origin, direction};
    Hit fast;
    const bool found = bvh.Intersect(primitives, ray, 500.0f, &fast);
    float best = 500.0f;
    int best_index = -1;
    for (size_t i = 0; i < primitives.size(); ++i) {
      Hit hit;
      if (IntersectPrimitive(primitives[i], ray, best, &hit)) {
        best = hit.t;
        best_index = static_cast<int>(i);
      }
    }
    ASSERT_EQ(found, best_index >= 0) << "trial " << trial;
    if (found) {
      ++hits;
      EXPECT_NEAR(fast.t, best, 1e-4f * best);
    }
  }
  EXPECT_GT(hits, 1000);
}

TEST(SyntheticMathTest, FilteredPulseIsTheBoxFilterOfThePulse) {
  Random rng(7);
  for (int trial = 0; trial < 500; ++trial) {
    const float period = static_cast<float>(rng.Uniform(0.1, 3.0));
    const float width = static_cast<float>(rng.Uniform(0.05, 0.95)) * period;
    const float offset = static_cast<float>(rng.Uniform(-1, 1));
    const float x = static_cast<float>(rng.Uniform(-50, 150));
    const float fw = static_cast<float>(rng.Uniform(0.001, 4.0));
    // Numerical average of the pulse over the footprint.
    const int steps = 4000;
    double sum = 0.0;
    for (int i = 0; i < steps; ++i) {
      const double v = x - 0.5 * fw + (i + 0.5) * fw / steps - offset;
      const double r = v - std::floor(v / period) * period;
      sum += r < width ? 1.0 : 0.0;
    }
    EXPECT_NEAR(FilteredPulse(x, fw, period, width, offset), sum / steps, 2e-3)
        << "trial " << trial;
  }
  EXPECT_FLOAT_EQ(BoxCoverage(0.0f, 1.0f, 0.0f, 10.0f), 0.5f);
  EXPECT_FLOAT_EQ(BoxCoverage(5.0f, 0.0f, 0.0f, 10.0f), 1.0f);
}

TEST(SyntheticWorldTest, DeterministicFromSeed) {
  WorldOptions options;
  options.seed = 42;
  const SyntheticWorld a(options);
  const SyntheticWorld b(options);
  ASSERT_EQ(a.objects().size(), b.objects().size());
  ASSERT_EQ(a.primitives().size(), b.primitives().size());
  for (size_t i = 0; i < a.objects().size(); ++i) {
    EXPECT_EQ(a.objects()[i].class_name, b.objects()[i].class_name);
    EXPECT_EQ(a.objects()[i].center, b.objects()[i].center);
  }
  options.seed = 43;
  const SyntheticWorld c(options);
  bool differs = c.objects().size() != a.objects().size();
  for (size_t i = 0; !differs && i < a.objects().size(); ++i) {
    differs = a.objects()[i].center != c.objects()[i].center;
  }
  EXPECT_TRUE(differs);
}

TEST(SyntheticWorldTest, RichStreetScene) {
  const SyntheticWorld world(WorldOptions{});
  std::set<std::string> classes;
  for (const WorldObject& object : world.objects()) classes.insert(object.class_name);
  EXPECT_GE(classes.size(), 12u);
  EXPECT_GE(world.objects().size(), 150u);
  EXPECT_GE(world.buildings().size(), 30u);
  std::set<IntersectionType> types;
  for (const Intersection& node : world.roads().intersections()) types.insert(node.type);
  EXPECT_TRUE(types.count(IntersectionType::kFourWay));
  EXPECT_TRUE(types.count(IntersectionType::kT));

  // Some objects stand close together (and so occlude each other).
  int close_pairs = 0;
  for (size_t i = 0; i < world.objects().size(); ++i) {
    for (size_t j = i + 1; j < world.objects().size(); ++j) {
      if ((world.objects()[i].base - world.objects()[j].base).head<2>().norm() < 1.0) ++close_pairs;
    }
  }
  EXPECT_GE(close_pairs, 5);
}

TEST(SyntheticWorldTest, NothingStandsInTheDrivingLanes) {
  const SyntheticWorld world(WorldOptions{});
  const double lane = world.roads().options().lane_width_m;
  for (const WorldObject& object : world.objects()) {
    const RoadSegment& segment = world.roads().segments()[object.road_segment];
    const Eigen::Vector2d d = segment.direction();
    const Eigen::Vector2d offset = object.center.head<2>() - segment.polyline.front();
    const double lateral = std::abs(d.x() * offset.y() - d.y() * offset.x());
    // Half extent of the rotated box across the street.
    const Eigen::Matrix3d rotation = object.rotation.toRotationMatrix();
    const Eigen::Vector2d across(-d.y(), d.x());
    double half = 0.0;
    for (int k = 0; k < 3; ++k) {
      half += std::abs(across.dot(rotation.col(k).head<2>())) * object.semi_axes[k];
    }
    // Tree crowns and lamp arms reach over the street above the vehicle.
    if (object.class_name == "tree" || object.class_name == "street lamp") continue;
    EXPECT_GE(lateral - half, lane - 0.05) << object.class_name << " " << object.id;
  }
}

TEST(SyntheticWorldTest, ObjectGroundTruthMatchesItsParts) {
  const SyntheticWorld world(WorldOptions{});
  for (const WorldObject& object : world.objects()) {
    ASSERT_GT(object.primitive_count, 0u);
    // Every part lies inside the box of the ground-truth ellipsoid.
    const Eigen::Matrix3d object_from_world = object.rotation.toRotationMatrix().transpose();
    for (size_t i = 0; i < object.primitive_count; ++i) {
      const Primitive& part = world.primitives()[object.first_primitive + i];
      EXPECT_EQ(part.object_id, object.id);
      const Eigen::Vector3d local =
          object_from_world * (part.center.cast<double>() - object.center);
      EXPECT_TRUE((local.cwiseAbs().array() <= object.semi_axes.array() + 1e-3).all())
          << object.class_name;
    }
    EXPECT_EQ(world.FindObject(object.id), &object);
  }
}

TEST(SyntheticCatalogTest, EveryClassBuildsWithVariation) {
  for (const ObjectClass& object_class : ObjectClasses()) {
    std::set<float> lengths;
    for (uint64_t seed = 1; seed <= 6; ++seed) {
      const ObjectModel model = BuildObjectModel(object_class.name, seed);
      EXPECT_EQ(model.class_name, object_class.name);
      ASSERT_FALSE(model.parts.empty());
      const Eigen::Vector3f size = model.box_max - model.box_min;
      EXPECT_GT(size.minCoeff(), 0.05f) << object_class.name;
      EXPECT_LT(size.maxCoeff(), 13.0f) << object_class.name;
      EXPECT_NEAR(model.box_min.z(), 0.0f, 0.05f) << object_class.name << " stands on the ground";
      lengths.insert(size.x() + size.y() + size.z());
    }
    EXPECT_GT(lengths.size(), 1u) << object_class.name << " has no size variation";
    EXPECT_FALSE(object_class.similar.empty());
  }
  EXPECT_GE(ObjectClasses().size(), 12u);
  EXPECT_THROW(BuildObjectModel("unicorn", 1), std::invalid_argument);
}

TEST(SyntheticTextureTest, RoadHasLaneMarkings) {
  const SyntheticWorld world(WorldOptions{});
  const RoadNetwork& roads = world.roads();
  const float x = static_cast<float>(roads.column_x()[1]);
  const float y = static_cast<float>(0.5 * (roads.row_y()[0] + roads.row_y()[1]));
  const uint32_t seed = world.texture_seed();
  // Double yellow centre line on north-south streets.
  const Rgb paint = GroundAlbedo(roads, x + 0.14f, y, 0.0f, seed);
  EXPECT_GT(paint[0], 0.4f);
  EXPECT_GT(paint[0], 2.0f * paint[2]);
  // Asphalt in the lane, grey and dark.
  const Rgb asphalt = GroundAlbedo(roads, x + 1.75f, y + 0.3f, 0.01f, seed);
  EXPECT_LT(asphalt.maxCoeff(), 0.4f);
  EXPECT_LT(std::abs(asphalt[0] - asphalt[1]), 0.02f);
  // Far away (a footprint of metres) the pattern fades to its mean: smooth.
  const Rgb far1 = GroundAlbedo(roads, x + 1.75f, y, 3.0f, seed);
  const Rgb far2 = GroundAlbedo(roads, x + 1.80f, y + 0.05f, 3.0f, seed);
  EXPECT_LT((far1 - far2).abs().maxCoeff(), 0.01f);
}

TEST(SyntheticWorldTest, OptionsAreChecked) {
  WorldOptions options;
  options.object_density = -1;
  EXPECT_THROW(options.Check(), InputError);
  options = WorldOptions{};
  options.roads.columns = 2;
  try {
    options.Check();
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("columns"), std::string::npos);
  }
}

}  // namespace
}  // namespace mcoo::synthetic
