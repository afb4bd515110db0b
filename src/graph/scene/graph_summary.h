#pragma once

// Counts, sessions and extent of a scene graph: what `mcoo info` prints and
// the server's map endpoint reports.

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "graph/scene/scene_graph.h"

namespace mcoo {

struct SessionSummary {
  NodeId id = kInvalidNodeId;
  std::string name;
  size_t keyframes = 0;
  size_t objects = 0;
  // Time span of the session's keyframes (0 when it has none).
  TimestampNs first_keyframe_ns = 0;
  TimestampNs last_keyframe_ns = 0;
};

struct GraphSummary {
  size_t node_count = 0;
  size_t edge_count = 0;
  std::array<size_t, kNumLayers> layer_counts{};
  std::array<size_t, kNumNodeTypes> node_type_counts{};  // by NodeTypeIndex
  std::array<size_t, kNumEdgeTypes> edge_type_counts{};  // by EdgeTypeIndex
  size_t map_points = 0;
  size_t embeddings = 0;
  std::optional<EmbeddingModel> embedding_model;
  std::vector<SessionSummary> sessions;
  // Axis-aligned bounds of every position in the map (nullopt when empty).
  std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> bounds;
  // What a viewer frames: the bounds of every placed node but the map
  // points (keyframes, objects, roads, ...) joined with those of the
  // points between the 1st and the 99th percentile along each axis. A SLAM
  // map's few points triangulated near the horizon, hundreds of metres off,
  // set `bounds` but not these. Nullopt when the map has no position. (Maps
  // of over 2^20 points take the percentiles of an even subsample.)
  std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> core_bounds;

  // {"node_count", "edge_count", "layers": {"root": {"count", "types": {...}}},
  //  "node_types", "edge_types", "map_points", "embeddings",
  //  "embedding_model", "sessions": [...], "bounds": {"min", "max"} | null,
  //  "core_bounds": {"min", "max"} | null}.
  nlohmann::json ToJson() const;
};

GraphSummary SummarizeGraph(const SceneGraph& graph);

}  // namespace mcoo
