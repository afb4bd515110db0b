#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace mcoo {

// Node ids are stable 64-bit integers: an id never changes once a node is
// committed, and ids from different sessions do not collide, so maps can be
// merged without renumbering (see IdGenerator). 0 means "no node".
using NodeId = uint64_t;
constexpr NodeId kInvalidNodeId = 0;

// Ids are kept below 2^53 so that they survive JSON readers that parse
// numbers as doubles (JavaScript, the web viewer) without losing digits.
constexpr NodeId kMaxNodeId = (NodeId{1} << 53) - 1;

// The four layers of the hierarchy, top to bottom. A hierarchy edge points
// from a parent to a child in the same or a lower layer.
enum class Layer : uint8_t {
  kRoot = 0,    // the environment and its sessions
  kRoad = 1,    // road segments and intersections
  kObject = 2,  // object landmarks (ellipsoids)
  kPoint = 3,   // keyframes (pose graph), open-vocabulary segments, map points
};
constexpr int kNumLayers = 4;

// Node types. The numeric values are written to disk: never renumber.
enum class NodeType : uint8_t {
  kEnvironment = 1,
  kSession = 2,
  kRoadSegment = 10,
  kIntersection = 11,
  kObject = 20,
  kSegment = 30,
  kKeyframe = 31,
  kPointChunk = 32,
};
constexpr int kNumNodeTypes = 8;

// Edge (relation) types. The numeric values are written to disk.
enum class EdgeType : uint8_t {
  kHierarchy = 1,         // parent -> child across (or within) layers
  kOdometry = 2,          // keyframe -> next keyframe of the same session
  kCovisibility = 3,      // keyframe <-> keyframe sharing map points (undirected)
  kLoop = 4,              // keyframe -> keyframe, a verified loop closure
  kObjectOnRoad = 5,      // object -> road segment or intersection it stands on
  kObjectNearObject = 6,  // object/segment <-> object/segment (undirected)
  kObservation = 7,       // keyframe -> object or segment it observed
};
constexpr int kNumEdgeTypes = 7;

// Dense 0-based positions for arrays indexed by type.
int NodeTypeIndex(NodeType type);
int EdgeTypeIndex(EdgeType type);
NodeType NodeTypeFromIndex(int index);
EdgeType EdgeTypeFromIndex(int index);

// The layer every node of a type belongs to.
Layer LayerOf(NodeType type);

// Undirected relations are stored with source < target.
bool IsUndirected(EdgeType type);

// Snake-case names used in JSON, exports and CLI flags ("road_segment").
std::string LayerName(Layer layer);
std::string NodeTypeName(NodeType type);
std::string EdgeTypeName(EdgeType type);
std::optional<Layer> ParseLayer(std::string_view name);
std::optional<NodeType> ParseNodeType(std::string_view name);
std::optional<EdgeType> ParseEdgeType(std::string_view name);

// From the on-disk codes; nullopt for unknown codes (a newer or corrupt map).
std::optional<NodeType> NodeTypeFromCode(uint8_t code);
std::optional<EdgeType> EdgeTypeFromCode(uint8_t code);

// The embedding model whose vectors a map holds. Vectors and queries from a
// different model (name or dimension) are meaningless against the map and
// are refused.
struct EmbeddingModel {
  // Model name as the encoder reports it, e.g. "clip-vit-b32".
  std::string name;
  // Vector length; must be in [1, 65536].
  int dimension = 0;

  bool operator==(const EmbeddingModel& other) const {
    return name == other.name && dimension == other.dimension;
  }
  bool operator!=(const EmbeddingModel& other) const { return !(*this == other); }
  // "clip-vit-b32 (512-d)".
  std::string ToString() const;
  // Throws InputError naming the violated constraint.
  void Check() const;
};

}  // namespace mcoo
