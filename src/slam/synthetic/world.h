#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "slam/synthetic/bvh.h"
#include "slam/synthetic/object_catalog.h"
#include "slam/synthetic/road_network.h"
#include "slam/synthetic/shapes.h"
#include "slam/synthetic/textures.h"

namespace mcoo::synthetic {

// Options of the procedural street scene. Everything (street spacing,
// buildings, their facades, every object's class, size, colour and place) is
// drawn from `seed`: one seed, one town.
struct WorldOptions {
  uint64_t seed = 1;                // the town
  RoadNetworkOptions roads;         // street grid
  double object_density = 1.0;      // scales how many street objects are placed (0 = none)
  double sun_elevation_deg = 42.0;  // sun above the horizon
  double sun_azimuth_deg =
      -1.0;                     // counter-clockwise from +x (east); negative = drawn from the seed
  double outer_depth_m = 30.0;  // depth of the ring of blocks around the grid

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// An object instance with its ground-truth bounding ellipsoid: the ellipsoid
// inscribed in the object's tight oriented box (semi-axes = the box's half
// extents), the convention of dual-quadric object SLAM, whose landmarks are
// fitted to ellipses inscribed in detection boxes.
struct WorldObject {
  int64_t id = 0;          // instance id, 1-based; detections carry it as gt.instance_id
  std::string class_name;  // see ObjectClasses()
  Eigen::Vector3d center = Eigen::Vector3d::Zero();     // ellipsoid centre, world
  Eigen::Vector3d semi_axes = Eigen::Vector3d::Zero();  // along the object's x (length), y, z
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // world_from_object (yaw only)
  Eigen::Vector3d base = Eigen::Vector3d::Zero();  // origin of the object frame (on its ground)
  int road_segment = -1;                           // the street segment it stands along
  bool on_road = false;        // parked in the street rather than on the sidewalk
  size_t first_primitive = 0;  // its parts in SyntheticWorld::primitives()
  size_t primitive_count = 0;
};

// A building: an axis-aligned box standing on a block.
struct Building {
  int id = 0;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();
  int style = 0;  // index into TextureContext::facades
};

// The town: streets, raised blocks with sidewalks, buildings and street
// objects, as primitives in a BVH above the ground plane z = 0.
class SyntheticWorld {
 public:
  explicit SyntheticWorld(const WorldOptions& options);
  SyntheticWorld(const SyntheticWorld&) = delete;
  SyntheticWorld& operator=(const SyntheticWorld&) = delete;
  SyntheticWorld(SyntheticWorld&&) = default;
  SyntheticWorld& operator=(SyntheticWorld&&) = default;

  const WorldOptions& options() const { return options_; }
  const RoadNetwork& roads() const { return roads_; }
  const std::vector<WorldObject>& objects() const { return objects_; }
  const std::vector<Building>& buildings() const { return buildings_; }
  const std::vector<Primitive>& primitives() const { return primitives_; }
  const Lighting& lighting() const { return lighting_; }
  const TextureContext& textures() const { return textures_; }
  uint32_t texture_seed() const { return textures_.seed; }

  // The object with this instance id, or null.
  const WorldObject* FindObject(int64_t id) const;

  // The nearest surface along a ray closer than `t_max`, the ground plane
  // included (hit->primitive = -1 there). False when the ray escapes.
  // `hint` (a primitive index, e.g. the one a neighbouring ray hit) is tested
  // first: it shortens the search when rays are coherent; the result does
  // not depend on it.
  bool Intersect(const Ray& ray, float t_max, Hit* hit, int hint = -1) const;

  // Albedo of the surface at a hit for a pixel footprint (metres).
  Rgb Albedo(const Hit& hit, float footprint_m) const;

  // World normal of the surface at a hit.
  Eigen::Vector3f Normal(const Hit& hit) const;

 private:
  void BuildBlocksAndBuildings(Random& rng);
  void PlaceStreetObjects(Random& rng);
  int64_t AddObject(const ObjectModel& model, const Eigen::Vector3d& base, double yaw, int segment,
                    bool on_road);

  WorldOptions options_;
  RoadNetwork roads_;
  std::vector<WorldObject> objects_;
  std::vector<Building> buildings_;
  std::vector<Primitive> primitives_;
  Bvh bvh_;
  Lighting lighting_;
  TextureContext textures_;
};

}  // namespace mcoo::synthetic
