#include "graph/scene/node.h"

#include <random>

namespace mcoo {
namespace {

constexpr uint64_t kIdMask = kMaxNodeId;

// An invertible mix of 53-bit integers: xor-shifts and multiplications by odd
// constants, all modulo 2^53.
uint64_t Mix53(uint64_t x) {
  x &= kIdMask;
  x ^= x >> 27;
  x = (x * 0x9E3779B97F4A7C15ULL) & kIdMask;
  x ^= x >> 31;
  x = (x * 0xBF58476D1CE4E5B9ULL) & kIdMask;
  x ^= x >> 29;
  return x;
}

}  // namespace

const std::string& PointChunkAttributes::LabelOf(const MapPoint& point) const {
  static const std::string kEmpty;
  if (point.label == MapPoint::kNoLabel || point.label >= labels.size()) return kEmpty;
  return labels[point.label];
}

uint16_t PointChunkAttributes::LabelIndex(const std::string& name) {
  for (size_t i = 0; i < labels.size(); ++i) {
    if (labels[i] == name) return static_cast<uint16_t>(i);
  }
  labels.push_back(name);
  return static_cast<uint16_t>(labels.size() - 1);
}

std::optional<Eigen::Vector3d> Node::Position() const {
  switch (type()) {
    case NodeType::kEnvironment:
    case NodeType::kSession:
      return std::nullopt;
    case NodeType::kRoadSegment: {
      const auto& road = As<RoadSegmentAttributes>();
      if (road.centerline.empty()) return std::nullopt;
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (const Eigen::Vector3d& point : road.centerline) sum += point;
      return sum / static_cast<double>(road.centerline.size());
    }
    case NodeType::kIntersection:
      return As<IntersectionAttributes>().position;
    case NodeType::kObject:
      return As<ObjectAttributes>().center;
    case NodeType::kSegment:
      return As<SegmentAttributes>().center;
    case NodeType::kKeyframe:
      return As<KeyframeAttributes>().map_from_body.translation;
    case NodeType::kPointChunk: {
      const auto& chunk = As<PointChunkAttributes>();
      if (chunk.points.empty()) return std::nullopt;
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (const MapPoint& point : chunk.points) sum += point.position.cast<double>();
      return sum / static_cast<double>(chunk.points.size());
    }
  }
  return std::nullopt;
}

std::string EdgeKey::ToString() const {
  return EdgeTypeName(type) + " " + std::to_string(source) + " -> " + std::to_string(target);
}

IdGenerator::IdGenerator() {
  std::random_device device;
  seed_ = (static_cast<uint64_t>(device()) << 32) ^ device();
}

IdGenerator::IdGenerator(uint64_t seed) : seed_(seed) {}

NodeId IdGenerator::Next() {
  // The step is odd, so seed + k * step visits every 53-bit value once per
  // period; Mix53 is a bijection. Only one k maps to 0, which is skipped.
  constexpr uint64_t kStep = 0x5851F42D4C957F2DULL;
  while (true) {
    const NodeId id = Mix53(seed_ + counter_ * kStep);
    ++counter_;
    if (id != kInvalidNodeId) return id;
  }
}

}  // namespace mcoo
