#include "slam/synthetic/world.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "graph/util/error.h"
#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Intervals along a street side already taken in one zone.
class Occupancy {
 public:
  bool Free(double from, double to) const {
    for (const auto& [a, b] : taken_) {
      if (from < b && to > a) return false;
    }
    return true;
  }
  void Take(double from, double to) { taken_.emplace_back(from, to); }

 private:
  std::vector<std::pair<double, double>> taken_;
};

// A raised block between streets; `faces` says which sides (west, east,
// south, north) front a street and get buildings.
struct BlockRect {
  double x0, x1, y0, y1;
  bool faces[4];
};

}  // namespace

void WorldOptions::Check() const {
  roads.Check();
  if (!(object_density >= 0.0 && object_density <= 3.0)) {
    ThrowInputError("object_density", "must be in [0, 3]");
  }
  if (!(sun_elevation_deg >= 5.0 && sun_elevation_deg <= 90.0)) {
    ThrowInputError("sun_elevation_deg", "must be in [5, 90]");
  }
  if (!std::isfinite(sun_azimuth_deg) || sun_azimuth_deg >= 360.0) {
    ThrowInputError("sun_azimuth_deg", "must be below 360 (negative = drawn from the seed)");
  }
  if (!(outer_depth_m >= 10.0 && outer_depth_m <= 200.0)) {
    ThrowInputError("outer_depth_m", "must be in [10, 200]");
  }
}

SyntheticWorld::SyntheticWorld(const WorldOptions& options)
    : options_(options), roads_(options.roads, options.seed) {
  options_.Check();
  Random rng(Mix64(options_.seed, 0x776f726c64ULL));  // "world"
  textures_.seed = static_cast<uint32_t>(Mix64(options_.seed, 0x746578ULL));
  textures_.sidewalk_width_m = static_cast<float>(options_.roads.sidewalk_width_m);

  const double azimuth = options_.sun_azimuth_deg >= 0.0 ? options_.sun_azimuth_deg * kPi / 180.0
                                                         : rng.Uniform(0.0, 2.0 * kPi);
  const double elevation = options_.sun_elevation_deg * kPi / 180.0;
  lighting_.sun_direction =
      Eigen::Vector3f(static_cast<float>(std::cos(elevation) * std::cos(azimuth)),
                      static_cast<float>(std::cos(elevation) * std::sin(azimuth)),
                      static_cast<float>(std::sin(elevation)));

  BuildBlocksAndBuildings(rng);
  PlaceStreetObjects(rng);
  bvh_ = Bvh(primitives_);
}

const WorldObject* SyntheticWorld::FindObject(int64_t id) const {
  if (id < 1 || id > static_cast<int64_t>(objects_.size())) return nullptr;
  return &objects_[static_cast<size_t>(id - 1)];
}

void SyntheticWorld::BuildBlocksAndBuildings(Random& rng) {
  const std::vector<double>& xs = roads_.column_x();
  const std::vector<double>& ys = roads_.row_y();
  const double hw = roads_.half_width();
  const double sidewalk = options_.roads.sidewalk_width_m;
  const double kerb = options_.roads.kerb_height_m;
  const double outer = options_.outer_depth_m;

  std::vector<BlockRect> blocks;
  for (size_t j = 0; j + 1 < ys.size(); ++j) {
    for (size_t i = 0; i + 1 < xs.size(); ++i) {
      blocks.push_back(
          {xs[i] + hw, xs[i + 1] - hw, ys[j] + hw, ys[j + 1] - hw, {true, true, true, true}});
    }
  }
  const double x_lo = xs.front() - hw;
  const double x_hi = xs.back() + hw;
  const double y_lo = ys.front() - hw;
  const double y_hi = ys.back() + hw;
  blocks.push_back({x_lo - outer, x_lo, y_lo - outer, y_hi + outer, {false, true, false, false}});
  blocks.push_back({x_hi, x_hi + outer, y_lo - outer, y_hi + outer, {true, false, false, false}});
  blocks.push_back({x_lo, x_hi, y_lo - outer, y_lo, {false, false, false, true}});
  blocks.push_back({x_lo, x_hi, y_hi, y_hi + outer, {false, false, true, false}});

  for (const BlockRect& block : blocks) {
    Primitive platform;
    platform.shape = ShapeType::kBox;
    platform.material = Material::kPlatform;
    platform.center = Eigen::Vector3f(static_cast<float>(0.5 * (block.x0 + block.x1)),
                                      static_cast<float>(0.5 * (block.y0 + block.y1)),
                                      static_cast<float>(0.5 * kerb));
    platform.size = Eigen::Vector3f(static_cast<float>(0.5 * (block.x1 - block.x0)),
                                    static_cast<float>(0.5 * (block.y1 - block.y0)),
                                    static_cast<float>(std::max(0.5 * kerb, 0.005)));
    primitives_.push_back(platform);

    // Building depths per face; opposite faces leave a courtyard between them.
    const double width = block.x1 - block.x0;
    const double height = block.y1 - block.y0;
    double depth[4];
    for (int face = 0; face < 4; ++face) {
      const double span = face < 2 ? width : height;
      const bool both = block.faces[face < 2 ? 0 : 2] && block.faces[face < 2 ? 1 : 3];
      const double limit = both ? 0.5 * (span - 2.0 * sidewalk) - 1.0 : span - sidewalk - 2.0;
      depth[face] = std::min(limit, rng.Uniform(7.0, 13.0));
    }
    for (int face = 0; face < 4; ++face) {
      if (!block.faces[face] || depth[face] < 4.0) continue;
      const bool x_face = face < 2;  // west/east faces run along y
      // Along-range; west/east rows stop short of the south/north rows.
      double from = (x_face ? block.y0 : block.x0) + sidewalk;
      double to = (x_face ? block.y1 : block.x1) - sidewalk;
      if (x_face) {
        if (block.faces[2]) from += depth[2] + 1.0;
        if (block.faces[3]) to -= depth[3] + 1.0;
      }
      double a = from;
      while (to - a > 4.0) {
        if (rng.Chance(0.15)) a += rng.Uniform(1.5, 3.0);  // an alley
        double lot = rng.Uniform(7.0, 16.0);
        if (to - a < lot + 4.0) lot = to - a;
        if (lot < 4.0) break;
        const int style_index = static_cast<int>(textures_.facades.size());
        const FacadeStyle style = MakeFacadeStyle(
            static_cast<uint32_t>(Mix64(options_.seed, 0xfacade00ULL + style_index)));
        textures_.facades.push_back(style);
        const int floors = 2 + rng.Index(6);
        const double building_h = style.ground_height_m + (floors - 1) * style.floor_height_m + 0.6;
        const double setback = rng.Chance(0.4) ? rng.Uniform(0.0, 0.8) : 0.0;
        const double d = std::max(4.0, depth[face] - setback - rng.Uniform(0.0, 2.0));
        // Front line of this face, inset by the sidewalk and setback.
        double cx;
        double cy;
        double hx;
        double hy;
        const double front_offset = sidewalk + setback;
        if (x_face) {
          hx = 0.5 * d;
          hy = 0.5 * lot;
          cy = a + hy;
          cx = face == 0 ? block.x0 + front_offset + hx : block.x1 - front_offset - hx;
        } else {
          hx = 0.5 * lot;
          hy = 0.5 * d;
          cx = a + hx;
          cy = face == 2 ? block.y0 + front_offset + hy : block.y1 - front_offset - hy;
        }
        Building building;
        building.id = static_cast<int>(buildings_.size());
        building.center = Eigen::Vector3d(cx, cy, kerb + 0.5 * building_h);
        building.half_extents = Eigen::Vector3d(hx, hy, 0.5 * building_h);
        building.style = style_index;
        buildings_.push_back(building);

        Primitive box;
        box.shape = ShapeType::kBox;
        box.material = Material::kFacade;
        box.center = building.center.cast<float>();
        box.size = building.half_extents.cast<float>();
        box.param = static_cast<uint32_t>(style_index);
        primitives_.push_back(box);
        a += lot;
      }
    }
  }
}

int64_t SyntheticWorld::AddObject(const ObjectModel& model, const Eigen::Vector3d& base, double yaw,
                                  int segment, bool on_road) {
  WorldObject object;
  object.id = static_cast<int64_t>(objects_.size()) + 1;
  object.class_name = model.class_name;
  object.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  object.base = base;
  const Eigen::Vector3d box_center = 0.5 * (model.box_min + model.box_max).cast<double>();
  object.center = base + object.rotation * box_center;
  object.semi_axes = 0.5 * (model.box_max - model.box_min).cast<double>();
  object.road_segment = segment;
  object.on_road = on_road;
  object.first_primitive = primitives_.size();
  object.primitive_count = model.parts.size();
  const Eigen::Matrix3f world_from_object = object.rotation.toRotationMatrix().cast<float>();
  const Eigen::Vector3f translation = base.cast<float>();
  for (Primitive part : model.parts) {
    part.world_from_local = world_from_object * part.world_from_local;
    part.center = world_from_object * part.center + translation;
    part.object_id = static_cast<int32_t>(object.id);
    primitives_.push_back(part);
  }
  objects_.push_back(std::move(object));
  return objects_.back().id;
}

void SyntheticWorld::PlaceStreetObjects(Random& rng) {
  const double density = options_.object_density;
  if (density <= 0.0) return;
  const double hw = roads_.half_width();
  const double sidewalk = options_.roads.sidewalk_width_m;
  const double kerb = options_.roads.kerb_height_m;
  auto build = [&rng](const char* name) { return BuildObjectModel(name, rng.Next()); };

  for (const RoadSegment& segment : roads_.segments()) {
    for (const int side : {-1, 1}) {
      const Eigen::Vector2d a = segment.polyline.front();
      const Eigen::Vector2d d = segment.direction();
      const Eigen::Vector2d e = static_cast<double>(side) * Eigen::Vector2d(-d.y(), d.x());
      const double length = segment.length();
      const double clear = hw + 4.0;  // keep intersections and crossings free
      // Right-hand traffic: on the side right of d (side -1) traffic moves along +d.
      const double traffic_yaw = side < 0 ? std::atan2(d.y(), d.x()) : std::atan2(-d.y(), -d.x());
      const double towards_road = std::atan2(-e.y(), -e.x());
      Occupancy kerb_zone;
      Occupancy middle_zone;
      Occupancy inner_zone;
      auto place = [&](const ObjectModel& model, double s, double lateral, double yaw,
                       bool on_road) {
        const Eigen::Vector2d p = a + s * d + lateral * e;
        AddObject(model, Eigen::Vector3d(p.x(), p.y(), on_road ? 0.0 : kerb), yaw, segment.id,
                  on_road);
      };
      auto random_yaw = [&rng]() { return rng.Uniform(-kPi, kPi); };

      // A sign facing the traffic that approaches the next intersection.
      if (rng.Chance(0.8)) {
        const double s = side < 0 ? length - clear + 2.5 : clear - 2.5;
        place(build("traffic sign"), s, hw + 0.45, traffic_yaw + kPi, false);
        kerb_zone.Take(s - 0.7, s + 0.7);
      }
      // Trees and street lamps in the kerb zone.
      for (double s = clear + rng.Uniform(0.0, 4.0); s < length - clear;
           s += rng.Uniform(9.0, 14.0)) {
        if (!rng.Chance(std::min(1.0, 0.75 * density)) || !kerb_zone.Free(s - 1.2, s + 1.2)) {
          continue;
        }
        place(build("tree"), s, hw + 1.1, random_yaw(), false);
        kerb_zone.Take(s - 1.3, s + 1.3);
      }
      for (double s = clear + rng.Uniform(2.0, 8.0); s < length - clear;
           s += rng.Uniform(18.0, 26.0)) {
        if (!kerb_zone.Free(s - 0.8, s + 0.8)) s += 1.6;
        if (s >= length - clear || !kerb_zone.Free(s - 0.8, s + 0.8)) continue;
        place(build("street lamp"), s, hw + 0.45, towards_road, false);
        kerb_zone.Take(s - 0.8, s + 0.8);
      }

      // Parked vehicles (and the odd group of cones) in the parking strip.
      double s = clear + 3.0 + rng.Uniform(0.0, 4.0);
      while (s < length - clear - 3.0) {
        const double pick = rng.Uniform();
        if (pick >= 0.92 || !rng.Chance(std::min(1.0, density))) {
          s += rng.Uniform(3.0, 9.0);  // free parking space
          continue;
        }
        if (pick >= 0.86) {
          // Cones in a row along the strip.
          const int count = 3 + rng.Index(3);
          if (s + 1.1 * count > length - clear - 3.0) break;
          for (int k = 0; k < count; ++k) {
            place(build("traffic cone"), s + 1.1 * k + 0.3, hw - 0.8, random_yaw(), true);
          }
          s += 1.1 * count + rng.Uniform(1.0, 4.0);
          continue;
        }
        const char* name = pick < 0.66   ? "car"
                           : pick < 0.76 ? "truck"
                           : pick < 0.80 ? "bus"
                                         : "motorcycle";
        const ObjectModel model = build(name);
        const double object_length = model.box_max.x() - model.box_min.x();
        const double object_width = model.box_max.y() - model.box_min.y();
        if (s + object_length > length - clear - 3.0) break;
        const double yaw = traffic_yaw + (rng.Chance(0.1) ? kPi : 0.0);
        // As close to the kerb as leaves the driving lane free.
        const double kerb_gap =
            std::clamp(hw - roads_.options().lane_width_m - object_width, 0.02, 0.25);
        place(model, s + 0.5 * object_length, hw - kerb_gap - 0.5 * object_width, yaw, true);
        s += object_length + (rng.Chance(0.4) ? rng.Uniform(0.5, 1.5) : rng.Uniform(2.0, 8.0));
      }

      // Street furniture, some of it in tight groups that occlude each other.
      for (double t = clear + rng.Uniform(0.0, 3.0); t < length - clear;
           t += rng.Uniform(2.5, 6.0)) {
        if (!rng.Chance(std::min(1.0, 0.8 * density))) continue;
        const double pick = rng.Uniform();
        if (pick < 0.13) {
          if (!kerb_zone.Free(t - 0.4, t + 0.4)) continue;
          place(build("fire hydrant"), t, hw + 0.5, random_yaw(), false);
          kerb_zone.Take(t - 0.4, t + 0.4);
        } else if (pick < 0.28) {
          if (!kerb_zone.Free(t - 0.5, t + 0.5)) continue;
          place(build("trash bin"), t, hw + 0.65, random_yaw(), false);
          kerb_zone.Take(t - 0.5, t + 0.5);
        } else if (pick < 0.37) {
          if (!kerb_zone.Free(t - 0.5, t + 0.5)) continue;
          place(build("mailbox"), t, hw + 0.65, towards_road, false);
          kerb_zone.Take(t - 0.5, t + 0.5);
        } else if (pick < 0.45) {
          // A bin right next to a mailbox.
          if (!kerb_zone.Free(t - 0.5, t + 1.3)) continue;
          place(build("trash bin"), t, hw + 0.65, random_yaw(), false);
          place(build("mailbox"), t + 0.8, hw + 0.7, towards_road, false);
          kerb_zone.Take(t - 0.5, t + 1.3);
        } else if (pick < 0.55) {
          const int count = 3 + rng.Index(2);
          if (!kerb_zone.Free(t - 0.3, t + 1.3 * count)) continue;
          for (int k = 0; k < count; ++k) {
            place(build("bollard"), t + 1.3 * k, hw + 0.3, random_yaw(), false);
          }
          kerb_zone.Take(t - 0.3, t + 1.3 * count);
        } else if (pick < 0.68) {
          // Parked bicycles, sometimes two side by side.
          if (!middle_zone.Free(t - 1.0, t + 1.0)) continue;
          const double yaw = std::atan2(d.y(), d.x()) + (rng.Chance(0.5) ? kPi : 0.0);
          place(build("bicycle"), t, hw + 1.9, yaw, false);
          if (rng.Chance(0.4)) place(build("bicycle"), t + 0.2, hw + 2.45, yaw, false);
          middle_zone.Take(t - 1.0, t + 1.0);
        } else if (pick < 0.8) {
          if (!middle_zone.Free(t - 1.1, t + 1.1)) continue;
          place(build("bench"), t, hw + 2.1, towards_road - 0.5 * kPi, false);
          middle_zone.Take(t - 1.1, t + 1.1);
        } else if (pick < 0.92) {
          if (!inner_zone.Free(t - 0.5, t + 0.5)) continue;
          place(build("potted plant"), t, hw + sidewalk - 0.5, random_yaw(), false);
          inner_zone.Take(t - 0.5, t + 0.5);
        } else {
          if (!middle_zone.Free(t - 1.2, t + 1.2)) continue;
          place(build("motorcycle"), t, hw + 2.0, towards_road + 0.5 * kPi, false);
          middle_zone.Take(t - 1.2, t + 1.2);
        }
      }
    }
  }
}

bool SyntheticWorld::Intersect(const Ray& ray, float t_max, Hit* hit, int hint) const {
  float ground_t = t_max;
  if (ray.direction.z() < -1e-7f && ray.origin.z() > 0.0f) {
    ground_t = std::min(t_max, -ray.origin.z() / ray.direction.z());
  }
  if (hint >= 0 && hint < static_cast<int>(primitives_.size()) &&
      IntersectPrimitive(primitives_[hint], ray, ground_t, hit)) {
    // Only something nearer than the hinted hit can replace it. Ties keep
    // the hint: the BVH only reports hits strictly nearer.
    hit->primitive = hint;
    Hit nearer;
    if (bvh_.Intersect(primitives_, ray, hit->t, &nearer)) *hit = nearer;
    return true;
  }
  if (bvh_.Intersect(primitives_, ray, ground_t, hit)) return true;
  if (ground_t < t_max) {
    hit->t = ground_t;
    hit->primitive = -1;
    hit->part = 0;
    hit->local_point = ray.origin + ground_t * ray.direction;
    hit->local_point.z() = 0.0f;
    hit->local_normal = Eigen::Vector3f::UnitZ();
    return true;
  }
  return false;
}

Eigen::Vector3f SyntheticWorld::Normal(const Hit& hit) const {
  if (hit.primitive < 0) return Eigen::Vector3f::UnitZ();
  return primitives_[hit.primitive].world_from_local * hit.local_normal;
}

Rgb SyntheticWorld::Albedo(const Hit& hit, float footprint_m) const {
  if (hit.primitive < 0) {
    return GroundAlbedo(roads_, hit.local_point.x(), hit.local_point.y(), footprint_m,
                        textures_.seed);
  }
  return SurfaceAlbedo(primitives_[hit.primitive], hit, footprint_m, textures_);
}

}  // namespace mcoo::synthetic
