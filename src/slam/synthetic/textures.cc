#include "slam/synthetic/textures.h"

#include <algorithm>
#include <cmath>

namespace mcoo::synthetic {
namespace {

constexpr float kPi = 3.14159265358979f;

// Palette entries are linear albedos.
Rgb Pick(const Rgb* palette, int count, uint32_t h) { return palette[h % count]; }

// Coverage of a disc of `radius` at distance `distance` from its centre,
// box-filtered across the edge.
float DiscCoverage(float distance, float radius, float fw) {
  const float width = std::max(fw, 1e-4f);
  return std::clamp((radius - distance) / width + 0.5f, 0.0f, 1.0f);
}

// 3 x 5 pixel glyph bitmaps that read like letters and digits.
constexpr uint16_t kGlyphs[] = {
    0x7b6f, 0x2c97, 0x73e7, 0x79e7, 0x49ed, 0x79cf, 0x7bcf, 0x4927, 0x7bef, 0x79ef,
    0x5bea, 0x3aeb, 0x624e, 0x3b6b, 0x72cf, 0x12cf, 0x7a4f, 0x5bed, 0x7497, 0x2b24,
    0x5aed, 0x7249, 0x5b7d, 0x5b6b, 0x2b6a, 0x12eb, 0x4eea, 0x5aeb, 0x388e, 0x2497,
};
constexpr int kGlyphCount = sizeof(kGlyphs) / sizeof(kGlyphs[0]);

// Filtered glyph ink at (x, y) in [0, 1]^2 of the glyph box (y up). Beyond
// the resolvable size the ink fades to the mean density.
float GlyphInk(uint32_t glyph, float x, float y, float fw_in_box) {
  if (x < 0.0f || x >= 1.0f || y < 0.0f || y >= 1.0f) return 0.0f;
  const float detail = Detail(0.2f, fw_in_box);
  const int cx = std::min(2, static_cast<int>(x * 3.0f));
  const int cy = std::min(4, static_cast<int>((1.0f - y) * 5.0f));
  const float on = static_cast<float>((kGlyphs[glyph % kGlyphCount] >> (cy * 3 + cx)) & 1u);
  return 0.55f + (on - 0.55f) * detail;
}

// Text made of glyphs along x in [x0, x1] with glyph boxes `glyph_w` x `glyph_h`.
float TextInk(uint32_t seed, float x, float y, float x0, float y0, float glyph_w, float glyph_h,
              int count, float fw) {
  const float pitch = glyph_w * 1.3f;
  const float lx = x - x0;
  if (lx < 0.0f || y < y0 || y > y0 + glyph_h) return 0.0f;
  const int index = static_cast<int>(lx / pitch);
  if (index >= count) return 0.0f;
  const float gx = (lx - index * pitch) / glyph_w;
  if (gx >= 1.0f) return 0.0f;
  return GlyphInk(Hash(seed, static_cast<uint32_t>(index)), gx, (y - y0) / glyph_h, fw / glyph_w);
}

Rgb Asphalt(float x, float y, float fw, uint32_t seed) {
  // Octaves from 6 m down to 0.4 m; the aggregate speckle carries the finest detail.
  const float noise = FilteredFractal(x, y, fw, 6.0f, 5, seed);
  const float bright = FilteredSpeckle(x, y, fw, 0.022f, 0.16f, seed + 31u);
  const float dark = FilteredSpeckle(x + 0.011f, y + 0.007f, fw, 0.03f, 0.12f, seed + 47u);
  float g = 0.10f + 0.16f * noise + 0.10f * bright - 0.05f * dark;
  // Repaired patches: darker rectangles in some 7 m cells.
  const int cx = FloorInt(x / 7.0f);
  const int cy = FloorInt(y / 7.0f);
  const uint32_t h = Hash(seed + 5u, static_cast<uint32_t>(cx), static_cast<uint32_t>(cy));
  if (Unit(h) < 0.18f) {
    const float px = cx * 7.0f + 1.0f + 2.0f * Unit(HashU32(h));
    const float py = cy * 7.0f + 1.0f + 2.0f * Unit(HashU32(h + 1u));
    const float w = 1.5f + 2.5f * Unit(HashU32(h + 2u));
    const float l = 1.5f + 2.5f * Unit(HashU32(h + 3u));
    g -= 0.045f * RectCoverage(x, y, fw, px, px + w, py, py + l);
  }
  return Rgb(g, g, g * 1.04f);
}

Rgb Grass(float x, float y, float fw, uint32_t seed) {
  const float n = FilteredFractal(x, y, fw, 3.0f, 5, seed + 101u);
  const float blades = FilteredSpeckle(x, y, fw, 0.03f, 0.3f, seed + 103u);
  return Rgb(0.10f, 0.20f, 0.06f) * (0.7f + 0.6f * n) + Rgb(0.05f, 0.06f, 0.02f) * blades;
}

// Cast-iron cover: a rim and a grid of slots.
Rgb MetalCover(float lx, float ly, float fw) {
  const float slots = FilteredPulse(lx, fw, 0.07f, 0.03f) * FilteredPulse(ly, fw, 0.07f, 0.05f);
  return Rgb(0.10f, 0.10f, 0.10f) + Rgb(0.12f, 0.11f, 0.10f) * (1.0f - slots);
}

}  // namespace

Rgb Irradiance(const Lighting& lighting, const Eigen::Vector3f& normal) {
  const float sun = std::max(0.0f, normal.dot(lighting.sun_direction));
  return lighting.ambient * (0.7f + 0.3f * normal.z()) + lighting.sun * sun;
}

Rgb SkyRadiance(const Lighting& lighting, const Eigen::Vector3f& direction, uint32_t seed) {
  const float elevation = std::max(direction.z(), 0.0f);
  Rgb sky = Mix(lighting.sky_horizon, lighting.sky_zenith, std::sqrt(elevation));
  if (direction.z() > 0.03f) {
    // Clouds on a plane 800 m up; low contrast so they add few corners.
    const float scale = 800.0f / direction.z();
    const float cx = direction.x() * scale;
    const float cy = direction.y() * scale;
    const float n = FilteredFractal(cx, cy, 0.0f, 900.0f, 3, seed + 211u);
    const float cloud = Smoothstep(0.52f, 0.75f, n) * std::min(1.0f, direction.z() * 6.0f);
    sky = Mix(sky, Rgb(0.90f, 0.91f, 0.93f), 0.7f * cloud);
  }
  return sky;
}

FacadeStyle MakeFacadeStyle(uint32_t seed) {
  static const Rgb kBricks[] = {{0.42f, 0.16f, 0.10f},
                                {0.50f, 0.24f, 0.14f},
                                {0.58f, 0.46f, 0.30f},
                                {0.35f, 0.15f, 0.12f},
                                {0.46f, 0.30f, 0.22f}};
  static const Rgb kPlaster[] = {{0.78f, 0.72f, 0.60f}, {0.70f, 0.74f, 0.72f},
                                 {0.82f, 0.62f, 0.48f}, {0.62f, 0.66f, 0.74f},
                                 {0.86f, 0.84f, 0.78f}, {0.74f, 0.56f, 0.54f}};
  static const Rgb kConcrete[] = {
      {0.55f, 0.55f, 0.53f}, {0.45f, 0.46f, 0.47f}, {0.62f, 0.60f, 0.56f}};
  static const Rgb kFrames[] = {
      {0.85f, 0.85f, 0.83f}, {0.12f, 0.12f, 0.13f}, {0.30f, 0.20f, 0.12f}, {0.20f, 0.28f, 0.22f}};
  FacadeStyle style;
  style.seed = seed;
  uint32_t h = HashU32(seed);
  auto next = [&h]() {
    h = HashU32(h + 0x632be5abU);
    return h;
  };
  const float kind = Unit(next());
  style.wall = kind < 0.38f ? 0 : kind < 0.72f ? 1 : kind < 0.9f ? 2 : 3;
  switch (style.wall) {
    case 0:
      style.wall_color = Pick(kBricks, 5, next());
      break;
    case 1:
      style.wall_color = Pick(kPlaster, 6, next());
      break;
    case 2:
      style.wall_color = Pick(kConcrete, 3, next());
      break;
    default:
      style.wall_color = Rgb(0.30f, 0.34f, 0.38f);
      break;
  }
  style.wall_color *= 0.9f + 0.2f * Unit(next());
  style.trim_color = style.wall == 0 ? Rgb(0.70f, 0.68f, 0.62f) : style.wall_color * 0.75f;
  style.frame_color = Pick(kFrames, 4, next());
  style.floor_height_m = 3.0f + 0.6f * Unit(next());
  style.window_width_m = 0.9f + 0.8f * Unit(next());
  style.window_height_m = 1.3f + 0.5f * Unit(next());
  style.sill_m = std::min(0.9f, style.floor_height_m - style.window_height_m - 0.3f);
  style.spacing_m = style.window_width_m + 0.9f + 1.4f * Unit(next());
  style.shop = Unit(next()) < 0.6f;
  style.ground_height_m = style.shop ? 4.2f : style.floor_height_m;
  style.shop_width_m = 5.0f + 3.5f * Unit(next());
  style.string_courses = Unit(next()) < 0.4f;
  // Mean of a window cell: wall, frame ring and dark glass by area.
  const float cell = style.spacing_m * style.floor_height_m;
  const float glass = style.window_width_m * style.window_height_m;
  const float frame = (style.window_width_m + 0.16f) * (style.window_height_m + 0.16f) - glass;
  const Rgb glass_mean(0.12f, 0.13f, 0.15f);
  style.window_average =
      (style.wall_color * (cell - glass - frame) + style.frame_color * frame + glass_mean * glass) /
      cell;
  return style;
}

Rgb GroundAlbedo(const RoadNetwork& roads, float x, float y, float fw, uint32_t seed) {
  const float hw = static_cast<float>(roads.half_width());
  const std::vector<double>& xs = roads.column_x();
  const std::vector<double>& ys = roads.row_y();
  const float x_lo = static_cast<float>(xs.front()) - hw;
  const float x_hi = static_cast<float>(xs.back()) + hw;
  const float y_lo = static_cast<float>(ys.front()) - hw;
  const float y_hi = static_cast<float>(ys.back()) + hw;
  int column = -1;
  for (size_t i = 0; i < xs.size(); ++i) {
    if (std::abs(x - static_cast<float>(xs[i])) <= hw) column = static_cast<int>(i);
  }
  int row = -1;
  for (size_t j = 0; j < ys.size(); ++j) {
    if (std::abs(y - static_cast<float>(ys[j])) <= hw) row = static_cast<int>(j);
  }
  const bool on_east_west = row >= 0 && x >= x_lo && x <= x_hi;
  const bool on_north_south = column >= 0 && y >= y_lo && y <= y_hi;
  if (!on_east_west && !on_north_south) return Grass(x, y, fw, seed);

  Rgb color = Asphalt(x, y, fw, seed);
  if (on_east_west && on_north_south) {
    // Intersection: a manhole south-west of the centre.
    const float mx = x - static_cast<float>(xs[column]) + 2.2f;
    const float my = y - static_cast<float>(ys[row]) + 1.6f;
    const float r = std::sqrt(mx * mx + my * my);
    const float cover = DiscCoverage(r, 0.36f, fw);
    if (cover > 0.0f) {
      const float rim = DiscCoverage(r, 0.30f, fw);
      const Rgb iron = Mix(Rgb(0.20f, 0.19f, 0.18f), MetalCover(mx, my, fw), rim);
      color = Mix(color, iron, cover);
    }
    return color;
  }

  // On one street, outside the intersection boxes.
  const float along = on_east_west ? x : y;
  const float across =
      on_east_west ? y - static_cast<float>(ys[row]) : x - static_cast<float>(xs[column]);
  const std::vector<double>& nodes = on_east_west ? xs : ys;
  int nearest = 0;
  for (size_t k = 1; k < nodes.size(); ++k) {
    if (std::abs(along - static_cast<float>(nodes[k])) <
        std::abs(along - static_cast<float>(nodes[nearest]))) {
      nearest = static_cast<int>(k);
    }
  }
  const float node_along = static_cast<float>(nodes[nearest]);
  const float d = std::abs(along - node_along) - hw;  // from the intersection box edge
  const bool heading_positive = along < node_along;   // travel towards the node in +along
  const int node_id =
      on_east_west ? roads.IntersectionAt(nearest, row) : roads.IntersectionAt(column, nearest);
  const IntersectionType type = roads.intersections()[node_id].type;
  const float lane = static_cast<float>(roads.options().lane_width_m);
  // Worn paint: a little darker in patches (computed only where paint is).
  auto wear = [&]() {
    return 0.8f + 0.2f * FilteredFractal(x * 2.0f, y * 2.0f, fw * 2.0f, 1.0f, 3, seed + 7u);
  };
  const Rgb white_paint(0.80f, 0.80f, 0.76f);
  const Rgb yellow_paint(0.80f, 0.60f, 0.12f);

  if (type == IntersectionType::kFourWay && d < 3.6f) {
    // Zebra crossing in front of a 4-way intersection.
    const float zebra = BoxCoverage(d, fw, 0.6f, 3.6f) *
                        FilteredPulse(across, fw, 1.0f, 0.55f, 0.225f) *
                        BoxCoverage(across, fw, -hw + 0.6f, hw - 0.6f);
    return zebra > 0.0f ? Mix(color, white_paint * wear(), zebra) : color;
  }
  float white = 0.0f;  // coverage by white paint
  float yellow = 0.0f;
  const bool stem = type == IntersectionType::kT &&
                    (nearest == 0 || nearest == static_cast<int>(nodes.size()) - 1);
  if (stem) {
    // Stop line across the lane that runs into the T.
    const bool lane_positive_across = on_east_west ? !heading_positive : heading_positive;
    const float lane_lo = lane_positive_across ? 0.15f : -lane;
    const float lane_hi = lane_positive_across ? lane : -0.15f;
    white += BoxCoverage(d, fw, 0.8f, 1.3f) * BoxCoverage(across, fw, lane_lo, lane_hi);
  }
  const float marked = BoxCoverage(d, fw, 1.5f, 1e6f);
  if (on_east_west) {
    // Dashed white centre line.
    white += marked * BoxCoverage(across, fw, -0.075f, 0.075f) *
             FilteredPulse(along, fw, 9.0f, 3.0f, static_cast<float>(row) * 2.3f);
  } else {
    // Double yellow centre line.
    yellow +=
        marked * (BoxCoverage(across, fw, -0.20f, -0.08f) + BoxCoverage(across, fw, 0.08f, 0.20f));
  }
  // Lane edge lines between driving lanes and parking strips.
  white += marked * (BoxCoverage(across, fw, lane - 0.06f, lane + 0.06f) +
                     BoxCoverage(across, fw, -lane - 0.06f, -lane + 0.06f));
  // Parking bay ticks every 6 m.
  const float parking_zone = BoxCoverage(d, fw, 7.0f, 1e6f);
  if (parking_zone > 0.0f && std::abs(across) > lane - fw) {
    white +=
        parking_zone * FilteredPulse(along, fw, 6.0f, 0.12f) *
        (BoxCoverage(across, fw, lane, hw - 0.25f) + BoxCoverage(across, fw, -hw + 0.25f, -lane));
  }
  if (white > 0.0f || yellow > 0.0f) {
    const float worn = wear();
    color = Mix(color, white_paint * worn, std::min(white, 1.0f));
    color = Mix(color, yellow_paint * worn, std::min(yellow, 1.0f));
  }
  // Drain grates by the kerb every 18 m.
  const float grate_along = along - std::floor(along / 18.0f) * 18.0f - 9.0f;
  const float grate_across = std::abs(across) - (hw - 0.35f);
  const float grate = RectCoverage(grate_along, grate_across, fw, -0.3f, 0.3f, -0.2f, 0.2f);
  if (grate > 0.0f && d > 2.0f) {
    const float slots = FilteredPulse(grate_along, fw, 0.06f, 0.03f);
    color = Mix(color, Rgb(0.05f, 0.05f, 0.05f) + Rgb(0.20f, 0.19f, 0.18f) * (1.0f - slots), grate);
  }
  return color;
}

namespace {

Rgb WallPattern(const FacadeStyle& s, float u, float v, float fw) {
  const uint32_t seed = s.seed;
  const float weather = 0.9f + 0.2f * FilteredFractal(u, v, fw, 4.0f, 3, seed + 3u);
  switch (s.wall) {
    case 0: {  // brick, running bond
      const float course = 0.075f;
      const float brick = 0.225f;
      const int row = FloorInt(v / course);
      const float offset = (row & 1) ? 0.5f * brick : 0.0f;
      const float mortar_h = FilteredPulse(v, fw, course, 0.011f);
      const float mortar_v = FilteredPulse(u + offset, fw, brick, 0.011f);
      const float mortar = 1.0f - (1.0f - mortar_h) * (1.0f - mortar_v * Detail(course, fw));
      const int column = FloorInt((u + offset) / brick);
      const float tint =
          1.0f + 0.16f *
                     Signed(Hash(seed, static_cast<uint32_t>(row), static_cast<uint32_t>(column))) *
                     Detail(brick, fw);
      return Mix(s.wall_color * tint, Rgb(0.62f, 0.60f, 0.56f), mortar) * weather;
    }
    case 1: {  // plaster with fine grain
      const float grain = FilteredFractal(u, v, fw, 0.5f, 4, seed + 11u);
      const float speck = FilteredSpeckle(u, v, fw, 0.02f, 0.2f, seed + 13u);
      return s.wall_color * weather * (0.9f + 0.2f * grain - 0.08f * speck);
    }
    case 2: {  // concrete panels
      const float joint_u = FilteredPulse(u, fw, 1.8f, 0.025f);
      const float joint_v = FilteredPulse(v, fw, s.floor_height_m, 0.025f);
      const float joint = 1.0f - (1.0f - joint_u) * (1.0f - joint_v);
      const int pu = FloorInt(u / 1.8f);
      const int pv = FloorInt(v / s.floor_height_m);
      const float tint =
          1.0f + 0.1f * Signed(Hash(seed, static_cast<uint32_t>(pu), static_cast<uint32_t>(pv))) *
                     Detail(1.8f, fw);
      const float grain = FilteredFractal(u, v, fw, 0.3f, 3, seed + 19u);
      return Mix(s.wall_color * tint * (0.92f + 0.16f * grain), Rgb(0.18f, 0.18f, 0.18f), joint) *
             weather;
    }
    default: {  // glass curtain wall: mullions and spandrel panels
      const float mullion = FilteredPulse(u, fw, 1.5f, 0.09f);
      const float spandrel = FilteredPulse(v, fw, s.floor_height_m, 0.9f);
      const int pu = FloorInt(u / 1.5f);
      const int pv = FloorInt(v / s.floor_height_m);
      const uint32_t h = Hash(seed, static_cast<uint32_t>(pu), static_cast<uint32_t>(pv));
      const float pane_v = (v - pv * s.floor_height_m) / s.floor_height_m;
      Rgb glass = Rgb(0.10f, 0.14f, 0.18f) + Rgb(0.14f, 0.16f, 0.18f) * pane_v;
      glass *= 0.8f + 0.4f * Unit(h) * Detail(1.5f, fw) + 0.2f * (1.0f - Detail(1.5f, fw));
      Rgb color = Mix(glass, Rgb(0.22f, 0.24f, 0.26f), spandrel);
      return Mix(color, Rgb(0.55f, 0.56f, 0.58f), mullion);
    }
  }
}

Rgb WindowCell(const FacadeStyle& s, const Rgb& wall, float x, float y, uint32_t h, float fw) {
  const float ww = 0.5f * s.window_width_m;
  const float y0 = s.sill_m;
  const float y1 = s.sill_m + s.window_height_m;
  const float fr = 0.08f;
  const float ledge = RectCoverage(x, y, fw, -ww - 0.12f, ww + 0.12f, y0 - fr - 0.1f, y0 - fr);
  const float frame = RectCoverage(x, y, fw, -ww - fr, ww + fr, y0 - fr, y1 + fr);
  const float glass = RectCoverage(x, y, fw, -ww, ww, y0, y1);
  Rgb color = Mix(wall, s.trim_color, ledge);
  color = Mix(color, s.frame_color, frame);
  if (glass <= 0.0f) return color;
  const float kind = Unit(h);
  const float ry = (y - y0) / s.window_height_m;
  Rgb pane = Rgb(0.06f, 0.08f, 0.11f) + Rgb(0.12f, 0.14f, 0.17f) * ry;  // sky reflection
  if (kind < 0.08f) {
    pane = Rgb(0.62f, 0.50f, 0.30f);  // lit room
  } else if (kind < 0.38f) {
    // Curtain or blind over the upper part.
    const float drop = 0.35f + 0.5f * Unit(HashU32(h));
    const float blind = BoxCoverage(ry, fw / s.window_height_m, 1.0f - drop, 2.0f);
    const Rgb cloth = kind < 0.25f ? Rgb(0.62f, 0.56f, 0.46f) : Rgb(0.70f, 0.70f, 0.68f);
    const float slats = kind < 0.25f ? 0.0f : FilteredPulse(y, fw, 0.05f, 0.012f);
    pane = Mix(pane, cloth * (1.0f - 0.4f * slats), blind);
  } else if (kind < 0.46f) {
    pane = Rgb(0.025f, 0.025f, 0.03f);  // open, dark inside
  }
  // Mullion and transom.
  const float bars = 1.0f - (1.0f - BoxCoverage(x, fw, -0.03f, 0.03f)) *
                                (1.0f - BoxCoverage(y, fw, y0 + 0.68f * s.window_height_m - 0.03f,
                                                    y0 + 0.68f * s.window_height_m + 0.03f));
  pane = Mix(pane, s.frame_color, bars);
  return Mix(color, pane, glass);
}

Rgb ShopFront(const FacadeStyle& s, const Rgb& wall, float u, float v, float fw) {
  static const Rgb kSigns[] = {{0.60f, 0.06f, 0.05f}, {0.05f, 0.20f, 0.50f}, {0.08f, 0.35f, 0.12f},
                               {0.08f, 0.08f, 0.08f}, {0.80f, 0.62f, 0.10f}, {0.85f, 0.85f, 0.82f},
                               {0.45f, 0.10f, 0.40f}};
  const float unit = s.shop_width_m;
  const int k = FloorInt(u / unit);
  const float x = u - k * unit;
  const uint32_t shop = Hash(s.seed, static_cast<uint32_t>(k), 0x5109u);
  Rgb color = wall;
  // Sign band with lettering.
  const float sign = RectCoverage(x, v, fw, 0.25f, unit - 0.25f, 3.2f, 3.95f);
  if (sign > 0.0f) {
    const Rgb background = Pick(kSigns, 7, shop);
    const Rgb ink_color =
        background.mean() > 0.45f ? Rgb(0.06f, 0.06f, 0.06f) : Rgb(0.92f, 0.90f, 0.84f);
    const int count =
        std::max(2, static_cast<int>((unit - 1.2f) / 0.42f) - static_cast<int>(HashU32(shop) % 4u));
    const float ink = TextInk(shop, x, v, 0.6f, 3.33f, 0.32f, 0.5f, count, fw);
    color = Mix(color, Mix(background, ink_color, ink), sign);
  }
  // Display window with goods, and a door.
  const float door_x0 = unit - 1.45f;
  const float frame = RectCoverage(x, v, fw, 0.22f, door_x0 - 0.12f, 0.35f, 3.0f) +
                      RectCoverage(x, v, fw, door_x0 - 0.08f, unit - 0.22f, 0.0f, 2.5f);
  color = Mix(color, Rgb(0.10f, 0.10f, 0.11f), std::min(frame, 1.0f));
  const float window = RectCoverage(x, v, fw, 0.3f, door_x0 - 0.2f, 0.45f, 2.9f);
  if (window > 0.0f) {
    Rgb pane = Rgb(0.07f, 0.08f, 0.10f) + Rgb(0.10f, 0.11f, 0.13f) * ((v - 0.45f) / 2.45f);
    // Goods on shelves: coloured boxes in 0.35 x 0.3 m cells.
    const int gx = FloorInt(x / 0.35f);
    const int gy = FloorInt(v / 0.3f);
    const uint32_t g = Hash(shop, static_cast<uint32_t>(gx), static_cast<uint32_t>(gy));
    if (v < 1.9f && Unit(g) < 0.45f) {
      const float lx = x - gx * 0.35f;
      const float ly = v - gy * 0.3f;
      const float box =
          RectCoverage(lx, ly, fw, 0.05f, 0.30f, 0.0f, 0.18f + 0.1f * Unit(HashU32(g)));
      const Rgb goods = Rgb(Unit(g * 3u), Unit(g * 5u), Unit(g * 7u)) * 0.6f + 0.1f;
      pane = Mix(pane, goods, box * Detail(0.3f, fw) + 0.2f * (1.0f - Detail(0.3f, fw)));
    }
    color = Mix(color, pane, window);
  }
  const float door = RectCoverage(x, v, fw, door_x0, unit - 0.3f, 0.0f, 2.4f);
  if (door > 0.0f) {
    const float glass = RectCoverage(x, v, fw, door_x0 + 0.12f, unit - 0.42f, 0.9f, 2.25f);
    color = Mix(color, Mix(Rgb(0.25f, 0.15f, 0.08f), Rgb(0.08f, 0.09f, 0.11f), glass), door);
  }
  return color;
}

Rgb Facade(const FacadeStyle& s, float u, float v, float width, float height, float fw) {
  const Rgb wall = WallPattern(s, u, v, fw);
  Rgb color = wall;
  if (s.wall != 3) {
    const float ground = s.ground_height_m;
    if (v < ground && s.shop) {
      color = ShopFront(s, wall, u, v, fw);
    } else if (v < height - 0.7f) {
      const bool on_ground = v < ground;
      const int floor = on_ground ? 0 : 1 + FloorInt((v - ground) / s.floor_height_m);
      const float y = on_ground ? v : v - ground - (floor - 1) * s.floor_height_m;
      const int columns = std::max(1, static_cast<int>((width - 1.0f) / s.spacing_m));
      const float margin = 0.5f * (width - columns * s.spacing_m);
      const int column = FloorInt((u - margin) / s.spacing_m);
      const float detail = Detail(0.6f * s.window_width_m, fw);
      if (column >= 0 && column < columns && detail > 0.0f) {
        const float x = u - margin - (column + 0.5f) * s.spacing_m;
        const uint32_t h =
            Hash(s.seed, static_cast<uint32_t>(column), static_cast<uint32_t>(floor));
        Rgb cell;
        if (on_ground && column == columns / 2) {
          // Entrance door instead of a window.
          const float door = RectCoverage(x, y, fw, -0.6f, 0.6f, 0.0f, 2.3f);
          cell = Mix(wall, Rgb(0.22f, 0.13f, 0.07f), door);
        } else {
          cell = WindowCell(s, wall, x, y, h, fw);
        }
        color = Mix(s.window_average, cell, detail);
      } else if (column >= 0 && column < columns) {
        color = s.window_average;
      }
    }
    if (s.string_courses && v > ground - 0.2f) {
      const float band = FilteredPulse(v - ground + 0.15f, fw, s.floor_height_m, 0.15f);
      color = Mix(color, s.trim_color, band);
    }
  }
  // Plinth and cornice.
  color = Mix(color, s.trim_color * 0.55f, BoxCoverage(v, fw, -1.0f, 0.35f));
  color = Mix(color, s.trim_color, BoxCoverage(v, fw, height - 0.45f, height + 1.0f));
  return color;
}

Rgb Roof(float x, float y, float hx, float hy, float fw, uint32_t seed) {
  const float gravel = FilteredFractal(x, y, fw, 1.0f, 5, seed + 29u);
  const float edge = std::min(hx - std::abs(x), hy - std::abs(y));
  const Rgb roof = Rgb(0.25f, 0.24f, 0.23f) * (0.8f + 0.4f * gravel);
  return Mix(roof, Rgb(0.55f, 0.54f, 0.52f), BoxCoverage(edge, fw, -1.0f, 0.35f));
}

Rgb Platform(const Primitive& p, const Hit& hit, float fw, const TextureContext& context) {
  const Eigen::Vector3f& q = hit.local_point;
  const float hx = p.size.x();
  const float hy = p.size.y();
  const float wx = q.x() + p.center.x();  // world position: blocks are axis-aligned
  const float wy = q.y() + p.center.y();
  if (hit.part != 4) {
    // Kerb face: concrete with joints every metre.
    const float along = hit.part < 2 ? wy : wx;
    const float joint = FilteredPulse(along, fw, 1.0f, 0.015f);
    return Mix(Rgb(0.52f, 0.52f, 0.50f), Rgb(0.25f, 0.25f, 0.24f), joint);
  }
  const float edge = std::min(hx - std::abs(q.x()), hy - std::abs(q.y()));
  const float sidewalk = context.sidewalk_width_m;
  if (edge < sidewalk + fw) {
    // Kerb stones, then paving slabs.
    const float kerb = BoxCoverage(edge, fw, -1.0f, 0.25f);
    const float joints = 1.0f - (1.0f - FilteredPulse(wx, fw, 0.6f, 0.012f)) *
                                    (1.0f - FilteredPulse(wy, fw, 0.6f, 0.012f));
    const uint32_t h = Hash(context.seed + 71u, static_cast<uint32_t>(FloorInt(wx / 0.6f)),
                            static_cast<uint32_t>(FloorInt(wy / 0.6f)));
    const float tint = 1.0f + 0.12f * Signed(h) * Detail(0.6f, fw);
    const float grain = FilteredFractal(wx, wy, fw, 0.2f, 3, context.seed + 73u);
    Rgb paving = Mix(Rgb(0.46f, 0.44f, 0.41f) * tint * (0.9f + 0.2f * grain),
                     Rgb(0.22f, 0.21f, 0.20f), joints);
    const float kerb_joint =
        FilteredPulse(std::abs(q.x()) > std::abs(q.y()) ? wy : wx, fw, 1.0f, 0.015f);
    paving = Mix(paving, Mix(Rgb(0.58f, 0.58f, 0.56f), Rgb(0.3f, 0.3f, 0.3f), kerb_joint), kerb);
    const float grass = BoxCoverage(edge, fw, sidewalk, 1e6f);
    return Mix(paving, Grass(wx, wy, fw, context.seed), grass);
  }
  return Grass(wx, wy, fw, context.seed);
}

Rgb Paint(const Primitive& p, const Hit& hit, float fw) {
  const Eigen::Vector3f& q = hit.local_point;
  const float n = FilteredFractal(q.x() + q.z(), q.y() + q.z(), fw, 0.8f, 3, p.param + 3u);
  return p.color * (0.94f + 0.12f * n);
}

Rgb Glass(const Hit& hit, float height) {
  const float ry =
      std::clamp(hit.local_point.z() / std::max(height, 1e-3f) * 0.5f + 0.5f, 0.0f, 1.0f);
  return Rgb(0.05f, 0.06f, 0.08f) + Rgb(0.14f, 0.16f, 0.19f) * ry;
}

Rgb Cabin(const Primitive& p, const Hit& hit, float fw) {
  const Eigen::Vector3f& q = hit.local_point;
  if (hit.part >= 4) return p.color;  // roof
  const Rgb glass = Glass(hit, p.size.z());
  const float hx = p.size.x();
  const float hy = p.size.y();
  const float hz = p.size.z();
  // Window area inside a painted border; pillars split the side windows.
  const float sill = BoxCoverage(q.z(), fw, -hz + 0.08f, hz - 0.06f);
  float window;
  if (hit.part < 2) {
    window = BoxCoverage(q.y(), fw, -hy + 0.1f, hy - 0.1f) * sill;
  } else {
    const float pillars = BoxCoverage(q.x(), fw, -hx, -hx + 0.18f) +
                          BoxCoverage(q.x(), fw, -0.06f, 0.06f) +
                          BoxCoverage(q.x(), fw, hx - 0.22f, hx);
    window = (1.0f - std::min(pillars, 1.0f)) * sill;
  }
  return Mix(p.color, glass, window);
}

Rgb BusBody(const Primitive& p, const Hit& hit, float fw) {
  const Eigen::Vector3f& q = hit.local_point;
  const float hx = p.size.x();
  const float hz = p.size.z();
  const float z = q.z() + hz;  // height above the body bottom
  if (hit.part >= 4) return p.color * 0.9f;
  Rgb color = Mix(p.color, Rgb(0.85f, 0.85f, 0.82f), BoxCoverage(z, fw, 0.35f, 0.55f));
  if (hit.part >= 2) {
    // Side: window band with pillars and a door near the front.
    const float band = BoxCoverage(z, fw, 1.15f, 2.45f);
    const float pillars = FilteredPulse(q.x(), fw, 1.3f, 0.16f, 0.3f);
    color = Mix(color, Glass(hit, hz), band * (1.0f - pillars));
    const float door = RectCoverage(q.x(), z, fw, hx - 2.6f, hx - 1.5f, 0.1f, 2.45f);
    color = Mix(color, Rgb(0.08f, 0.09f, 0.10f), door * 0.9f);
  } else if (hit.part == 0) {
    // Front: windscreen and destination display.
    color = Mix(color, Glass(hit, hz), RectCoverage(q.y(), z, fw, -1.1f, 1.1f, 1.0f, 2.35f));
    const float display = RectCoverage(q.y(), z, fw, -0.9f, 0.9f, 2.45f, 2.75f);
    if (display > 0.0f) {
      const float ink = TextInk(p.param, q.y(), z, -0.8f, 2.5f, 0.14f, 0.2f, 8, fw);
      color = Mix(color, Mix(Rgb(0.03f, 0.03f, 0.03f), Rgb(0.95f, 0.55f, 0.05f), ink), display);
    }
  } else {
    color = Mix(color, Glass(hit, hz), RectCoverage(q.y(), z, fw, -1.0f, 1.0f, 1.5f, 2.4f));
  }
  return color;
}

Rgb Rubber(const Primitive& p, const Hit& hit, float fw) {
  if (hit.part == 0) {
    const float tread = FilteredPulse(
        std::atan2(hit.local_point.y(), hit.local_point.x()) * p.size.x(), fw, 0.04f, 0.015f);
    return Rgb(0.04f, 0.04f, 0.04f) * (1.0f + 0.5f * tread);
  }
  // Cap: tyre ring, rim, and hub with bolt holes.
  const float r = std::sqrt(hit.local_point.x() * hit.local_point.x() +
                            hit.local_point.y() * hit.local_point.y()) /
                  p.size.x();
  const float rim = DiscCoverage(r, 0.62f, fw / p.size.x());
  const float hub = DiscCoverage(r, 0.22f, fw / p.size.x());
  const float angle = std::atan2(hit.local_point.y(), hit.local_point.x());
  const float spokes =
      FilteredPulse(angle, fw / (p.size.x() * std::max(r, 0.1f)), 2.0f * kPi / 5.0f, 0.6f);
  Rgb color = Rgb(0.04f, 0.04f, 0.04f);
  const Rgb metal = Mix(Rgb(0.08f, 0.08f, 0.09f), Rgb(0.55f, 0.56f, 0.58f), spokes);
  color = Mix(color, metal, rim);
  return Mix(color, Rgb(0.40f, 0.40f, 0.42f), hub);
}

Rgb Foliage(const Primitive& p, const Hit& hit, float fw) {
  const Eigen::Vector3f& q = hit.local_point;
  const uint32_t seed = p.param;
  float n = 0.0f;
  float norm = 0.0f;
  float amplitude = 1.0f;
  for (float wavelength = 0.8f; wavelength > 0.09f; wavelength *= 0.5f) {
    const float detail = Detail(wavelength, fw);
    const float v = detail > 0.0f ? ValueNoise3(q.x() / wavelength, q.y() / wavelength,
                                                q.z() / wavelength, seed)
                                  : 0.5f;
    n += (0.5f + (v - 0.5f) * detail) * amplitude;
    norm += amplitude;
    amplitude *= 0.6f;
  }
  n /= norm;
  const float holes = FilteredSpeckle(q.x() + q.z(), q.y() - q.z(), fw, 0.07f, 0.22f, seed + 5u);
  return p.color * (0.45f + 1.1f * n) * (1.0f - 0.55f * holes);
}

Rgb Bark(const Primitive& p, const Hit& hit, float fw) {
  const Eigen::Vector3f& q = hit.local_point;
  const float angle = std::atan2(q.y(), q.x()) * p.size.x();
  const float grain = FilteredFractal(angle * 8.0f, q.z() * 0.8f, fw * 8.0f, 1.0f, 4, p.param);
  return p.color * (0.6f + 0.8f * grain);
}

Rgb SignPlate(const Primitive& p, const Hit& hit, float fw) {
  const Eigen::Vector3f& q = hit.local_point;
  const bool disc = p.shape == ShapeType::kCylinder;
  const bool front = disc ? hit.part == 1 : hit.part == 0;
  if (!front) return Rgb(0.45f, 0.46f, 0.47f);
  // Face coordinates normalized to [-1, 1].
  const float fx = disc ? q.x() / p.size.x() : q.y() / p.size.y();
  const float fy = disc ? q.y() / p.size.x() : q.z() / p.size.z();
  const float scale = disc ? p.size.x() : p.size.y();
  const float f = fw / scale;
  const float r = std::sqrt(fx * fx + fy * fy);
  const Rgb red(0.62f, 0.05f, 0.05f);
  const Rgb white(0.88f, 0.88f, 0.86f);
  const Rgb blue(0.04f, 0.18f, 0.55f);
  const Rgb yellow(0.85f, 0.65f, 0.05f);
  const Rgb black(0.04f, 0.04f, 0.04f);
  switch (p.param % 6u) {
    case 0: {  // stop: red disc, white ring and lettering
      Rgb color = Mix(red, white, DiscCoverage(r, 0.97f, f) - DiscCoverage(r, 0.88f, f));
      const float ink = TextInk(17u, fx, fy, -0.62f, -0.22f, 0.28f, 0.44f, 4, f);
      return Mix(color, white, ink);
    }
    case 1: {  // no entry: red disc with a white bar
      return Mix(red, white, RectCoverage(fx, fy, f, -0.7f, 0.7f, -0.18f, 0.18f));
    }
    case 2: {  // mandatory direction: blue disc with a white arrow
      const float shaft = RectCoverage(fx, fy, f, -0.12f, 0.12f, -0.6f, 0.15f);
      const float head =
          std::clamp((0.6f - fy - 1.3f * std::abs(fx)) / std::max(f, 1e-3f) + 0.5f, 0.0f, 1.0f) *
          BoxCoverage(fy, f, 0.1f, 0.6f);
      return Mix(blue, white, std::min(1.0f, shaft + head));
    }
    case 3: {  // speed limit: white disc, red ring, black digits
      Rgb color = Mix(white, red, 1.0f - DiscCoverage(r, 0.78f, f));
      const float ink = TextInk(3u + p.param / 6u, fx, fy, -0.5f, -0.35f, 0.4f, 0.7f, 2, f);
      return Mix(color, black, ink);
    }
    case 4: {  // warning: yellow diamond with a black border and symbol
      const float border = 1.0f - RectCoverage(fx, fy, f, -0.82f, 0.82f, -0.82f, 0.82f);
      const float symbol = RectCoverage(fx, fy, f, -0.1f, 0.1f, -0.1f, 0.5f) +
                           RectCoverage(fx, fy, f, -0.1f, 0.1f, -0.45f, -0.25f);
      return Mix(yellow, black, std::min(1.0f, border + symbol));
    }
    default: {  // information: blue square with a white letter
      const float ink = GlyphInk(15u, (fx + 0.45f) / 0.9f, (fy + 0.6f) / 1.2f, f / 0.9f);
      const float border = 1.0f - RectCoverage(fx, fy, f, -0.88f, 0.88f, -0.88f, 0.88f);
      return Mix(blue, white, std::min(1.0f, ink + border));
    }
  }
}

Rgb Stripes(const Primitive& p, const Hit& hit, float fw) {
  // White retro-reflective bands at fixed fractions of the height.
  const float h = p.size.z();
  const float z = (hit.local_point.z() + h) / (2.0f * h);
  const float f = fw / (2.0f * h);
  const float bands = p.param == 1
                          ? BoxCoverage(z, f, 0.78f, 0.88f)
                          : BoxCoverage(z, f, 0.40f, 0.55f) + BoxCoverage(z, f, 0.68f, 0.80f);
  return Mix(p.color, Rgb(0.90f, 0.90f, 0.88f), bands);
}

Rgb Wood(const Primitive& p, const Hit& hit, float fw) {
  const Eigen::Vector3f& q = hit.local_point;
  const float slats = FilteredPulse(hit.part >= 4 ? q.y() : q.z(), fw, 0.11f, 0.02f);
  const float grain =
      FilteredFractal(q.x() * 0.2f, (q.y() + q.z()) * 6.0f, fw * 3.0f, 1.0f, 3, p.param);
  return Mix(p.color * (0.8f + 0.4f * grain), Rgb(0.05f, 0.04f, 0.03f), slats);
}

Rgb Concrete(const Primitive& p, const Hit& hit, float fw) {
  const Eigen::Vector3f& q = hit.local_point;
  const float grain = FilteredFractal(q.x() + q.z(), q.y() + 0.7f * q.z(), fw, 0.3f, 3, p.param);
  const float speck = FilteredSpeckle(q.x() + q.z(), q.y(), fw, 0.015f, 0.2f, p.param + 1u);
  return p.color * (0.85f + 0.3f * grain - 0.15f * speck);
}

Rgb LicensePlate(const Primitive& p, const Hit& hit, float fw) {
  if (hit.part >= 2) return Rgb(0.2f, 0.2f, 0.2f);
  const Eigen::Vector3f& q = hit.local_point;
  const float w = p.size.y();
  const float h = p.size.z();
  const float ink =
      TextInk(p.param, q.y(), q.z(), -0.85f * w, -0.6f * h, 0.22f * w, 1.2f * h, 6, fw);
  const float border =
      1.0f - RectCoverage(q.y(), q.z(), fw, -0.95f * w, 0.95f * w, -0.85f * h, 0.85f * h);
  return Mix(Rgb(0.85f, 0.82f, 0.55f), Rgb(0.05f, 0.05f, 0.05f), std::min(1.0f, ink + border));
}

}  // namespace

Rgb SurfaceAlbedo(const Primitive& p, const Hit& hit, float fw, const TextureContext& context) {
  switch (p.material) {
    case Material::kFacade: {
      if (hit.part == 4) {
        return Roof(hit.local_point.x(), hit.local_point.y(), p.size.x(), p.size.y(), fw,
                    context.seed + p.param);
      }
      const FacadeStyle& style =
          context.facades[p.param % std::max<size_t>(1, context.facades.size())];
      const bool x_face = hit.part < 2;
      const float width = 2.0f * (x_face ? p.size.y() : p.size.x());
      const float u =
          (x_face ? hit.local_point.y() + p.size.y() : hit.local_point.x() + p.size.x());
      const float v = hit.local_point.z() + p.size.z();
      return Facade(style, u, v, width, 2.0f * p.size.z(), fw);
    }
    case Material::kRoof:
      return Roof(hit.local_point.x(), hit.local_point.y(), p.size.x(), p.size.y(), fw, p.param);
    case Material::kPlatform:
      return Platform(p, hit, fw, context);
    case Material::kPaint:
      return Paint(p, hit, fw);
    case Material::kCabin:
      return Cabin(p, hit, fw);
    case Material::kBusBody:
      return BusBody(p, hit, fw);
    case Material::kGlass:
      return Glass(hit, p.size.z());
    case Material::kRubber:
      return Rubber(p, hit, fw);
    case Material::kMetal: {
      const float brushed = FilteredFractal(
          hit.local_point.z() * 0.2f, hit.local_point.x() * 20.0f + hit.local_point.y() * 20.0f,
          fw * 20.0f, 1.0f, 3, p.param);
      return p.color * (0.85f + 0.3f * brushed);
    }
    case Material::kFoliage:
      return Foliage(p, hit, fw);
    case Material::kBark:
      return Bark(p, hit, fw);
    case Material::kSignPlate:
      return SignPlate(p, hit, fw);
    case Material::kConeStripes:
      return Stripes(p, hit, fw);
    case Material::kWood:
      return Wood(p, hit, fw);
    case Material::kConcrete:
      return Concrete(p, hit, fw);
    case Material::kLamp:
      return p.color;
    case Material::kLicensePlate:
      return LicensePlate(p, hit, fw);
  }
  return p.color;
}

}  // namespace mcoo::synthetic
