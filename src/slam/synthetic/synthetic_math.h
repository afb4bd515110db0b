#pragma once

// Small inline helpers shared by the synthetic world: counter-based hashing
// (so that every random value depends only on the seed and on what it is for,
// never on thread scheduling or evaluation order), procedural noise, and
// box-filtered pattern primitives used to anti-alias textures by the pixel
// footprint.

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <Eigen/Core>

namespace mcoo::synthetic {

using Rgb = Eigen::Array3f;

// A well-mixing 32-bit integer hash (lowbias32 by C. Wellons).
inline uint32_t HashU32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

inline uint32_t Hash(uint32_t a, uint32_t b) { return HashU32(a ^ HashU32(b + 0x9e3779b9U)); }
inline uint32_t Hash(uint32_t a, uint32_t b, uint32_t c) { return Hash(Hash(a, b), c); }
inline uint32_t Hash(uint32_t a, uint32_t b, uint32_t c, uint32_t d) {
  return Hash(Hash(a, b, c), d);
}

// SplitMix64: expands a 64-bit seed into independent streams.
inline uint64_t Mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}
inline uint64_t Mix64(uint64_t a, uint64_t b) { return Mix64(a ^ Mix64(b)); }

// A small deterministic random generator (SplitMix64) whose sequence is the
// same on every platform, unlike the standard distributions.
class Random {
 public:
  explicit Random(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    uint64_t z = state_;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  // Uniform in [0, 1).
  double Uniform() { return static_cast<double>(Next() >> 11) * (1.0 / 9007199254740992.0); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform integer in [0, n).
  int Index(int n) { return static_cast<int>(Uniform() * n); }
  bool Chance(double probability) { return Uniform() < probability; }
  // Standard normal (Box-Muller).
  double Normal() {
    const double u1 = std::max(Uniform(), 1e-300);
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  uint32_t NextU32() { return static_cast<uint32_t>(Next() >> 32); }

 private:
  uint64_t state_;
};

// A hash as a float in [0, 1).
inline float Unit(uint32_t h) { return static_cast<float>(h >> 8) * (1.0f / 16777216.0f); }
// A hash as a float in [-1, 1).
inline float Signed(uint32_t h) { return 2.0f * Unit(h) - 1.0f; }

inline int FloorInt(float x) { return static_cast<int>(std::floor(x)); }

inline float Smoothstep(float edge0, float edge1, float x) {
  const float t = std::clamp((x - edge0) / (edge1 - edge0), 0.0f, 1.0f);
  return t * t * (3.0f - 2.0f * t);
}

inline Rgb Mix(const Rgb& a, const Rgb& b, float t) { return a + (b - a) * t; }

// How much of a pattern with feature size `feature_m` survives a filter of
// width `footprint_m`: 1 while the feature spans several footprints, fading
// to 0 (the pattern's mean) once the footprint reaches the feature size. This
// is frequency clamping: details the pixel cannot resolve are replaced by
// their average instead of aliasing.
inline float Detail(float feature_m, float footprint_m) {
  return 1.0f - Smoothstep(0.25f * feature_m, 0.8f * feature_m, footprint_m);
}

// Fraction of the box [x - fw/2, x + fw/2] inside [a, b]: the exact box
// filter of an interval's indicator.
inline float BoxCoverage(float x, float fw, float a, float b) {
  if (fw <= 1e-6f) return (x >= a && x < b) ? 1.0f : 0.0f;
  const float lo = std::max(x - 0.5f * fw, a);
  const float hi = std::min(x + 0.5f * fw, b);
  return std::clamp((hi - lo) / fw, 0.0f, 1.0f);
}

// Fraction of the box [x - fw/2, x + fw/2] covered by the periodic pulse that
// is on over [offset, offset + width) of every `period`. Exact box filter.
inline float FilteredPulse(float x, float fw, float period, float width, float offset = 0.0f) {
  float local = x - offset;
  local -= std::floor(local / period) * period;  // in [0, period): keeps precision far out
  if (fw <= 1e-6f) return local < width ? 1.0f : 0.0f;
  // The integral of the pulse from 0 to v, for any v.
  auto integral = [&](float v) {
    const float n = std::floor(v / period);
    return n * width + std::min(v - n * period, width);
  };
  return std::clamp((integral(local + 0.5f * fw) - integral(local - 0.5f * fw)) / fw, 0.0f, 1.0f);
}

// Filtered coverage of an axis-aligned rectangle [x0, x1] x [y0, y1] by a
// square footprint (separable box filter).
inline float RectCoverage(float x, float y, float fw, float x0, float x1, float y0, float y1) {
  return BoxCoverage(x, fw, x0, x1) * BoxCoverage(y, fw, y0, y1);
}

// Hash of a 2D lattice point (one mixing round: cheap enough for noise).
inline uint32_t LatticeHash(int ix, int iy, uint32_t seed) {
  return HashU32((static_cast<uint32_t>(ix) * 0x8da6b343U) ^
                 (static_cast<uint32_t>(iy) * 0xd8163841U) ^ seed);
}

// 2D value noise in [0, 1): smooth interpolation of hashed lattice values.
inline float ValueNoise(float x, float y, uint32_t seed) {
  const float fx0 = std::floor(x);
  const float fy0 = std::floor(y);
  const int ix = static_cast<int>(fx0);
  const int iy = static_cast<int>(fy0);
  const float fx = x - fx0;
  const float fy = y - fy0;
  const float ux = fx * fx * (3.0f - 2.0f * fx);
  const float uy = fy * fy * (3.0f - 2.0f * fy);
  const float v00 = Unit(LatticeHash(ix, iy, seed));
  const float v10 = Unit(LatticeHash(ix + 1, iy, seed));
  const float v01 = Unit(LatticeHash(ix, iy + 1, seed));
  const float v11 = Unit(LatticeHash(ix + 1, iy + 1, seed));
  const float a = v00 + (v10 - v00) * ux;
  const float b = v01 + (v11 - v01) * ux;
  return a + (b - a) * uy;
}

// 3D value noise in [0, 1).
inline float ValueNoise3(float x, float y, float z, uint32_t seed) {
  const int ix = FloorInt(x);
  const int iy = FloorInt(y);
  const int iz = FloorInt(z);
  const float fx = x - static_cast<float>(ix);
  const float fy = y - static_cast<float>(iy);
  const float fz = z - static_cast<float>(iz);
  const float ux = fx * fx * (3.0f - 2.0f * fx);
  const float uy = fy * fy * (3.0f - 2.0f * fy);
  const float uz = fz * fz * (3.0f - 2.0f * fz);
  float corner[2][2][2];
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      const uint32_t h = Hash(seed, static_cast<uint32_t>(iy + dy), static_cast<uint32_t>(iz + dz));
      corner[dz][dy][0] = Unit(Hash(h, static_cast<uint32_t>(ix)));
      corner[dz][dy][1] = Unit(Hash(h, static_cast<uint32_t>(ix + 1)));
    }
  }
  float plane[2];
  for (int dz = 0; dz < 2; ++dz) {
    const float a = corner[dz][0][0] + (corner[dz][0][1] - corner[dz][0][0]) * ux;
    const float b = corner[dz][1][0] + (corner[dz][1][1] - corner[dz][1][0]) * ux;
    plane[dz] = a + (b - a) * uy;
  }
  return plane[0] + (plane[1] - plane[0]) * uz;
}

// Fractal value noise with octaves from `wavelength_m` down by halves; each
// octave fades to its mean (0.5) as the footprint approaches its wavelength.
// Returns a value around 0.5 (in [0, 1)).
inline float FilteredFractal(float x, float y, float footprint_m, float wavelength_m, int octaves,
                             uint32_t seed) {
  float sum = 0.0f;
  float norm = 0.0f;
  float amplitude = 1.0f;
  float wavelength = wavelength_m;
  for (int octave = 0; octave < octaves; ++octave) {
    const float detail = Detail(wavelength, footprint_m);
    if (detail <= 0.0f) {
      sum += 0.5f * amplitude;
    } else {
      const float n = ValueNoise(x / wavelength, y / wavelength, seed + 977u * octave);
      sum += (0.5f + (n - 0.5f) * detail) * amplitude;
    }
    norm += amplitude;
    amplitude *= 0.55f;
    wavelength *= 0.5f;
  }
  return sum / norm;
}

// Filtered random speckle: small square cells of size `cell_m` of which a
// fraction `density` is on (value 1); returns the filtered on-fraction.
inline float FilteredSpeckle(float x, float y, float footprint_m, float cell_m, float density,
                             uint32_t seed) {
  const float detail = Detail(cell_m, footprint_m);
  if (detail <= 0.0f) return density;
  const int ix = FloorInt(x / cell_m);
  const int iy = FloorInt(y / cell_m);
  const float on = Unit(LatticeHash(ix, iy, seed)) < density ? 1.0f : 0.0f;
  return density + (on - density) * detail;
}

}  // namespace mcoo::synthetic
