#include "graph/scene/graph_summary.h"

#include <algorithm>
#include <array>
#include <cstddef>
#include <map>
#include <vector>

#include "graph/scene/node_json.h"

namespace mcoo {

nlohmann::json GraphSummary::ToJson() const {
  nlohmann::json layers = nlohmann::json::object();
  for (int layer = 0; layer < kNumLayers; ++layer) {
    nlohmann::json types = nlohmann::json::object();
    for (int i = 0; i < kNumNodeTypes; ++i) {
      const NodeType type = NodeTypeFromIndex(i);
      if (static_cast<int>(LayerOf(type)) == layer) types[NodeTypeName(type)] = node_type_counts[i];
    }
    layers[LayerName(static_cast<Layer>(layer))] = {{"count", layer_counts[layer]},
                                                    {"types", types}};
  }
  nlohmann::json node_types = nlohmann::json::object();
  for (int i = 0; i < kNumNodeTypes; ++i) {
    node_types[NodeTypeName(NodeTypeFromIndex(i))] = node_type_counts[i];
  }
  nlohmann::json edge_types = nlohmann::json::object();
  for (int i = 0; i < kNumEdgeTypes; ++i) {
    edge_types[EdgeTypeName(EdgeTypeFromIndex(i))] = edge_type_counts[i];
  }
  nlohmann::json session_list = nlohmann::json::array();
  for (const SessionSummary& session : sessions) {
    session_list.push_back({{"id", session.id},
                            {"name", session.name},
                            {"keyframes", session.keyframes},
                            {"objects", session.objects},
                            {"first_keyframe_ns", session.first_keyframe_ns},
                            {"last_keyframe_ns", session.last_keyframe_ns}});
  }
  nlohmann::json json = {{"node_count", node_count}, {"edge_count", edge_count},
                         {"layers", layers},         {"node_types", node_types},
                         {"edge_types", edge_types}, {"map_points", map_points},
                         {"embeddings", embeddings}, {"sessions", session_list}};
  json["embedding_model"] = embedding_model
                                ? nlohmann::json{{"name", embedding_model->name},
                                                 {"dimension", embedding_model->dimension}}
                                : nlohmann::json(nullptr);
  const auto bounds_json = [](const auto& b) {
    return b ? nlohmann::json{{"min", VectorToJson(b->first)}, {"max", VectorToJson(b->second)}}
             : nlohmann::json(nullptr);
  };
  json["bounds"] = bounds_json(bounds);
  json["core_bounds"] = bounds_json(core_bounds);
  return json;
}

GraphSummary SummarizeGraph(const SceneGraph& graph) {
  GraphSummary summary;
  summary.node_count = graph.num_nodes();
  summary.edge_count = graph.num_edges();
  summary.embedding_model = graph.embedding_model();
  std::map<NodeId, SessionSummary> sessions;
  const auto session_of = [&](NodeId id) -> SessionSummary& {
    SessionSummary& session = sessions[id];
    session.id = id;
    return session;
  };
  using Bounds = std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>>;
  const auto grow = [](const Eigen::Vector3d& p, Bounds* b) {
    if (!*b) {
      *b = std::make_pair(p, p);
    } else {
      (*b)->first = (*b)->first.cwiseMin(p);
      (*b)->second = (*b)->second.cwiseMax(p);
    }
  };
  // Placed nodes (not map points) go into both bounds.
  const auto extend = [&](const Eigen::Vector3d& p) {
    grow(p, &summary.bounds);
    grow(p, &summary.core_bounds);
  };
  // Map point coordinates per axis, for the core bounds' percentiles: every
  // point up to kMaxSamples, beyond that an even subsample (a large map's
  // summary stays cheap in memory).
  constexpr size_t kMaxSamples = size_t{1} << 20;
  size_t total_points = 0;
  for (const auto& [id, node] : graph.nodes()) {
    if (node.type() == NodeType::kPointChunk) {
      total_points += node.As<PointChunkAttributes>().points.size();
    }
  }
  const size_t stride = std::max<size_t>(1, (total_points + kMaxSamples - 1) / kMaxSamples);
  size_t point_index = 0;
  std::array<std::vector<float>, 3> point_axes;
  for (std::vector<float>& values : point_axes) values.reserve(total_points / stride + 1);
  for (const auto& [id, node] : graph.nodes()) {
    ++summary.layer_counts[static_cast<int>(node.layer())];
    ++summary.node_type_counts[NodeTypeIndex(node.type())];
    if (!node.embedding.empty()) ++summary.embeddings;
    switch (node.type()) {
      case NodeType::kSession:
        session_of(id).name = node.As<SessionAttributes>().name;
        break;
      case NodeType::kObject:
        extend(node.As<ObjectAttributes>().center);
        if (node.As<ObjectAttributes>().session != kInvalidNodeId) {
          ++session_of(node.As<ObjectAttributes>().session).objects;
        }
        break;
      case NodeType::kKeyframe: {
        const auto& keyframe = node.As<KeyframeAttributes>();
        extend(keyframe.map_from_body.translation);
        SessionSummary& session = session_of(keyframe.session);
        if (session.keyframes == 0 || keyframe.timestamp_ns < session.first_keyframe_ns) {
          session.first_keyframe_ns = keyframe.timestamp_ns;
        }
        if (session.keyframes == 0 || keyframe.timestamp_ns > session.last_keyframe_ns) {
          session.last_keyframe_ns = keyframe.timestamp_ns;
        }
        ++session.keyframes;
        break;
      }
      case NodeType::kPointChunk:
        for (const MapPoint& point : node.As<PointChunkAttributes>().points) {
          grow(point.position.cast<double>(), &summary.bounds);
          if (point_index++ % stride != 0) continue;  // (the graph holds finite points only)
          for (int axis = 0; axis < 3; ++axis) point_axes[axis].push_back(point.position[axis]);
        }
        summary.map_points += node.As<PointChunkAttributes>().points.size();
        break;
      case NodeType::kRoadSegment:
        for (const Eigen::Vector3d& p : node.As<RoadSegmentAttributes>().centerline) extend(p);
        break;
      default:
        if (const auto position = node.Position()) extend(*position);
        break;
    }
  }
  if (!point_axes[0].empty()) {
    // The 1st and 99th percentiles (nearest rank) of each axis.
    const size_t n = point_axes[0].size();
    const size_t low = n / 100;
    const size_t high = n - 1 - n / 100;
    Eigen::Vector3d lo;
    Eigen::Vector3d hi;
    for (int axis = 0; axis < 3; ++axis) {
      std::vector<float>& values = point_axes[axis];
      std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(low),
                       values.end());
      lo[axis] = values[low];
      std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(high),
                       values.end());
      hi[axis] = values[high];
    }
    grow(lo, &summary.core_bounds);
    grow(hi, &summary.core_bounds);
  }
  for (int i = 0; i < kNumEdgeTypes; ++i) {
    summary.edge_type_counts[i] = graph.CountOfEdgeType(EdgeTypeFromIndex(i));
  }
  for (auto& [id, session] : sessions) summary.sessions.push_back(session);
  return summary;
}

}  // namespace mcoo
