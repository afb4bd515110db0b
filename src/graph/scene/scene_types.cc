#include "graph/scene/scene_types.h"

#include <array>

#include "graph/util/error.h"

namespace mcoo {
namespace {

constexpr std::array<NodeType, kNumNodeTypes> kNodeTypes = {
    NodeType::kEnvironment, NodeType::kSession, NodeType::kRoadSegment, NodeType::kIntersection,
    NodeType::kObject,      NodeType::kSegment, NodeType::kKeyframe,    NodeType::kPointChunk};
constexpr std::array<const char*, kNumNodeTypes> kNodeTypeNames = {
    "environment", "session", "road_segment", "intersection",
    "object",      "segment", "keyframe",     "point_chunk"};
constexpr std::array<Layer, kNumNodeTypes> kNodeTypeLayers = {
    Layer::kRoot,   Layer::kRoot,  Layer::kRoad,  Layer::kRoad,
    Layer::kObject, Layer::kPoint, Layer::kPoint, Layer::kPoint};

constexpr std::array<EdgeType, kNumEdgeTypes> kEdgeTypes = {
    EdgeType::kHierarchy,    EdgeType::kOdometry,         EdgeType::kCovisibility, EdgeType::kLoop,
    EdgeType::kObjectOnRoad, EdgeType::kObjectNearObject, EdgeType::kObservation};
constexpr std::array<const char*, kNumEdgeTypes> kEdgeTypeNames = {
    "hierarchy",      "odometry",           "covisibility", "loop",
    "object_on_road", "object_near_object", "observation"};

constexpr std::array<const char*, kNumLayers> kLayerNames = {"root", "road", "object", "point"};

}  // namespace

int NodeTypeIndex(NodeType type) {
  for (int i = 0; i < kNumNodeTypes; ++i) {
    if (kNodeTypes[i] == type) return i;
  }
  return 0;
}

int EdgeTypeIndex(EdgeType type) {
  for (int i = 0; i < kNumEdgeTypes; ++i) {
    if (kEdgeTypes[i] == type) return i;
  }
  return 0;
}

NodeType NodeTypeFromIndex(int index) { return kNodeTypes.at(static_cast<size_t>(index)); }
EdgeType EdgeTypeFromIndex(int index) { return kEdgeTypes.at(static_cast<size_t>(index)); }

Layer LayerOf(NodeType type) { return kNodeTypeLayers[NodeTypeIndex(type)]; }

bool IsUndirected(EdgeType type) {
  return type == EdgeType::kCovisibility || type == EdgeType::kObjectNearObject;
}

std::string LayerName(Layer layer) { return kLayerNames.at(static_cast<size_t>(layer)); }
std::string NodeTypeName(NodeType type) { return kNodeTypeNames[NodeTypeIndex(type)]; }
std::string EdgeTypeName(EdgeType type) { return kEdgeTypeNames[EdgeTypeIndex(type)]; }

std::optional<Layer> ParseLayer(std::string_view name) {
  for (int i = 0; i < kNumLayers; ++i) {
    if (name == kLayerNames[i]) return static_cast<Layer>(i);
  }
  return std::nullopt;
}

std::optional<NodeType> ParseNodeType(std::string_view name) {
  for (int i = 0; i < kNumNodeTypes; ++i) {
    if (name == kNodeTypeNames[i]) return kNodeTypes[i];
  }
  return std::nullopt;
}

std::optional<EdgeType> ParseEdgeType(std::string_view name) {
  for (int i = 0; i < kNumEdgeTypes; ++i) {
    if (name == kEdgeTypeNames[i]) return kEdgeTypes[i];
  }
  return std::nullopt;
}

std::optional<NodeType> NodeTypeFromCode(uint8_t code) {
  for (NodeType type : kNodeTypes) {
    if (static_cast<uint8_t>(type) == code) return type;
  }
  return std::nullopt;
}

std::optional<EdgeType> EdgeTypeFromCode(uint8_t code) {
  for (EdgeType type : kEdgeTypes) {
    if (static_cast<uint8_t>(type) == code) return type;
  }
  return std::nullopt;
}

std::string EmbeddingModel::ToString() const {
  return name + " (" + std::to_string(dimension) + "-d)";
}

void EmbeddingModel::Check() const {
  if (name.empty()) ThrowInputError("embedding model", "the name must not be empty");
  if (dimension < 1 || dimension > 65536) {
    ThrowInputError("embedding model '" + name + "'",
                    "dimension must be in [1, 65536], got " + std::to_string(dimension));
  }
}

}  // namespace mcoo
