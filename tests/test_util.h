#pragma once

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace mcoo::testing {

// The third-party data folder (../shared/data), or MCOO_SHARED_DATA from the
// environment. Empty when it is absent: tests that need it skip.
inline std::filesystem::path SharedDataDir() {
  if (const char* env = std::getenv("MCOO_SHARED_DATA"); env != nullptr && *env != '\0') {
    return env;
  }
  return MCOO_SHARED_DATA_DIR;
}

inline std::filesystem::path SourceDir() { return MCOO_SOURCE_DIR; }
inline std::filesystem::path McooBinary() { return MCOO_BINARY; }

// A fresh directory under the system temp folder, removed on destruction.
class TempDir {
 public:
  TempDir() {
    std::random_device device;
    const auto base = std::filesystem::temp_directory_path();
    for (int attempt = 0; attempt < 100; ++attempt) {
      path_ = base / ("mcoo_test_" + std::to_string(device()));
      if (std::filesystem::create_directory(path_)) return;
    }
    throw std::runtime_error("cannot create a temporary directory");
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

inline void WriteFile(const std::filesystem::path& path, const std::string& contents) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream file(path, std::ios::binary);
  file << contents;
}

inline std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::stringstream buffer;
  buffer << file.rdbuf();
  return buffer.str();
}

// Leaves holes of assorted sizes in the heap (freed while the returned blocks
// hold their neighbours), different for each `seed`: the allocations that
// follow land in them in an order that changes with the seed, as threads
// and earlier work leave a real process's heap. For tests of results that
// must not depend on where the heap puts things.
inline std::vector<std::vector<char>> HeapHoles(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<size_t> size(16, 4096);
  std::vector<std::vector<char>> blocks;
  for (int i = 0; i < 64; ++i) blocks.emplace_back(size(rng));
  for (size_t i = seed % 2; i < blocks.size(); i += 2) std::vector<char>().swap(blocks[i]);
  return blocks;
}

}  // namespace mcoo::testing

// Skips the current test when a folder under the shared data dir is absent.
#define MCOO_REQUIRE_SHARED_DATA(relative)                                         \
  do {                                                                             \
    if (!std::filesystem::exists(::mcoo::testing::SharedDataDir() / (relative))) { \
      GTEST_SKIP() << "shared data not found: "                                    \
                   << (::mcoo::testing::SharedDataDir() / (relative)).string();    \
    }                                                                              \
  } while (0)
