#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "slam/synthetic/road_network.h"
#include "slam/synthetic/shapes.h"
#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {

// Procedural textures of the synthetic world. Every function takes the pixel
// footprint (the width, in metres on the surface, that one pixel covers) and
// returns the box-filtered albedo over that footprint: edges of windows,
// bricks and lane markings are integrated exactly, and details smaller than
// the footprint fade to their mean. This anti-aliases textures at any
// distance with one ray per pixel; geometric edges are handled by the
// renderer's supersampling.

// Sun and sky. Radiance = albedo * (ambient * (0.7 + 0.3 n_z) + sun * max(0, n.l)),
// then mixed towards the horizon colour with distance (haze).
struct Lighting {
  Eigen::Vector3f sun_direction =
      Eigen::Vector3f(0.5f, 0.3f, 0.8f).normalized();  // towards the sun
  Rgb sun = Rgb(0.66f, 0.63f, 0.57f);                  // direct light on a surface facing the sun
  Rgb ambient = Rgb(0.40f, 0.43f, 0.48f);              // sky light on an upward-facing surface
  Rgb sky_horizon = Rgb(0.78f, 0.82f, 0.88f);
  Rgb sky_zenith = Rgb(0.30f, 0.47f, 0.78f);
  float haze_distance_m = 800.0f;  // e-folding distance of the haze
};

// Irradiance factor for a surface with unit world normal `normal`.
Rgb Irradiance(const Lighting& lighting, const Eigen::Vector3f& normal);
// Radiance of the sky along a unit direction (gradient plus soft clouds).
Rgb SkyRadiance(const Lighting& lighting, const Eigen::Vector3f& direction, uint32_t seed);

// The appearance of one building, drawn from its seed once per world.
struct FacadeStyle {
  int wall = 0;  // 0 brick, 1 plaster, 2 concrete panels, 3 glass curtain wall
  Rgb wall_color;
  Rgb trim_color;   // plinth, cornice, window ledges
  Rgb frame_color;  // window frames
  float floor_height_m = 3.2f;
  float window_width_m = 1.2f;
  float window_height_m = 1.5f;
  float sill_m = 0.9f;           // window bottom above the floor
  float spacing_m = 2.8f;        // window pitch along the facade
  bool shop = false;             // ground floor with shop windows and signs
  float ground_height_m = 3.2f;  // height of the ground floor
  float shop_width_m = 6.0f;     // width of one shop unit
  bool string_courses = false;   // horizontal bands between floors
  uint32_t seed = 0;
  Rgb window_average;  // mean colour of a window cell (for far views)
};
FacadeStyle MakeFacadeStyle(uint32_t seed);

// Per-world data the surface textures look up.
struct TextureContext {
  std::vector<FacadeStyle> facades;  // indexed by a kFacade primitive's param
  float sidewalk_width_m = 4.0f;
  uint32_t seed = 0;
};

// Albedo of the road surface (z = 0) at world (x, y): asphalt with lane
// markings, crossings, stop lines and drain covers on streets, plain asphalt
// with manholes in intersections, grass off the streets. Tests compute the
// expected colour of a rendered ground pixel from this function.
Rgb GroundAlbedo(const RoadNetwork& roads, float x, float y, float footprint_m, uint32_t seed);

// Albedo of a primitive's surface at a hit.
Rgb SurfaceAlbedo(const Primitive& primitive, const Hit& hit, float footprint_m,
                  const TextureContext& context);

}  // namespace mcoo::synthetic
