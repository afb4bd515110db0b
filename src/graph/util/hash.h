#pragma once

// A fast, stable 64-bit hash of bytes (FNV-1a style, taken 8 bytes at a
// time, with a shift to mix the high bits down): for cache keys and file
// checks, not for security. Stable across runs and builds, unlike std::hash.

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace mcoo {

inline constexpr uint64_t kHashSeed = 1469598103934665603ULL;

// Continues `hash` over `size` bytes at `data`. Hashing in pieces gives the
// whole's value when every piece but the last is a multiple of 8 bytes.
inline uint64_t HashBytes(uint64_t hash, const void* data, size_t size) {
  const auto* bytes = static_cast<const unsigned char*>(data);
  size_t i = 0;
  for (; i + 8 <= size; i += 8) {
    uint64_t word;
    std::memcpy(&word, bytes + i, sizeof(word));
    hash = (hash ^ word) * 1099511628211ULL;
    hash ^= hash >> 29;
  }
  for (; i < size; ++i) hash = (hash ^ bytes[i]) * 1099511628211ULL;
  return hash;
}

}  // namespace mcoo
