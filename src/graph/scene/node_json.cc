#include "graph/scene/node_json.h"

#include <limits>

namespace mcoo {
namespace {

nlohmann::json ChunkToJson(const PointChunkAttributes& chunk, const NodeJsonOptions& options) {
  nlohmann::json json = {
      {"keyframe", chunk.keyframe}, {"point_count", chunk.points.size()}, {"labels", chunk.labels}};
  if (chunk.tile) json["tile"] = {(*chunk.tile)[0], (*chunk.tile)[1], (*chunk.tile)[2]};
  if (!chunk.points.empty()) {
    Eigen::Vector3f low = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
    Eigen::Vector3f high = -low;
    for (const MapPoint& point : chunk.points) {
      low = low.cwiseMin(point.position);
      high = high.cwiseMax(point.position);
    }
    json["bounds"] = {{"min", VectorToJson(low.cast<double>())},
                      {"max", VectorToJson(high.cast<double>())}};
  }
  if (options.points) {
    std::vector<float> positions;
    std::vector<int> colors;
    std::vector<int> labels;
    std::vector<NodeId> segments;
    positions.reserve(3 * chunk.points.size());
    colors.reserve(3 * chunk.points.size());
    for (const MapPoint& point : chunk.points) {
      for (int k = 0; k < 3; ++k) {
        positions.push_back(point.position[k]);
        colors.push_back(point.rgb[k]);
      }
      labels.push_back(point.label == MapPoint::kNoLabel ? -1 : point.label);
      segments.push_back(point.segment);
    }
    json["points"] = {
        {"positions", positions}, {"colors", colors}, {"labels", labels}, {"segments", segments}};
  }
  return json;
}

}  // namespace

nlohmann::json VectorToJson(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::json QuaternionToJson(const Eigen::Quaterniond& q) {
  return {q.x(), q.y(), q.z(), q.w()};
}

nlohmann::json NodeAttributesToJson(const Node& node, const NodeJsonOptions& options) {
  switch (node.type()) {
    case NodeType::kEnvironment: {
      const auto& a = node.As<EnvironmentAttributes>();
      return {{"name", a.name}, {"frame", a.frame}};
    }
    case NodeType::kSession: {
      const auto& a = node.As<SessionAttributes>();
      return {{"name", a.name},
              {"start_ns", a.start_ns},
              {"end_ns", a.end_ns},
              {"sequence", a.sequence},
              {"rig", a.rig}};
    }
    case NodeType::kRoadSegment: {
      const auto& a = node.As<RoadSegmentAttributes>();
      nlohmann::json centerline = nlohmann::json::array();
      for (const Eigen::Vector3d& p : a.centerline) centerline.push_back(VectorToJson(p));
      return {{"name", a.name}, {"centerline", centerline}, {"width_m", a.width_m}};
    }
    case NodeType::kIntersection: {
      const auto& a = node.As<IntersectionAttributes>();
      return {{"name", a.name}, {"position", VectorToJson(a.position)}, {"radius_m", a.radius_m}};
    }
    case NodeType::kObject: {
      const auto& a = node.As<ObjectAttributes>();
      return {{"label", a.label},
              {"label_score", a.label_score},
              {"center", VectorToJson(a.center)},
              {"semi_axes", VectorToJson(a.semi_axes)},
              {"rotation", QuaternionToJson(a.rotation)},
              {"observation_count", a.observation_count},
              {"first_seen_ns", a.first_seen_ns},
              {"last_seen_ns", a.last_seen_ns},
              {"session", a.session}};
    }
    case NodeType::kSegment: {
      const auto& a = node.As<SegmentAttributes>();
      return {{"label", a.label},
              {"label_score", a.label_score},
              {"center", VectorToJson(a.center)},
              {"half_extent", VectorToJson(a.half_extent)},
              {"observation_count", a.observation_count},
              {"point_count", a.point_count},
              {"session", a.session}};
    }
    case NodeType::kKeyframe: {
      const auto& a = node.As<KeyframeAttributes>();
      return {{"timestamp_ns", a.timestamp_ns},
              {"session", a.session},
              {"frame_index", a.frame_index},
              {"position", VectorToJson(a.map_from_body.translation)},
              {"rotation", QuaternionToJson(a.map_from_body.rotation)}};
    }
    case NodeType::kPointChunk:
      return ChunkToJson(node.As<PointChunkAttributes>(), options);
  }
  return nlohmann::json::object();
}

nlohmann::json NodeToJson(const Node& node, const NodeJsonOptions& options) {
  nlohmann::json json = {{"id", node.id},
                         {"layer", LayerName(node.layer())},
                         {"type", NodeTypeName(node.type())},
                         {"attributes", NodeAttributesToJson(node, options)},
                         {"has_embedding", !node.embedding.empty()}};
  if (options.embedding && !node.embedding.empty()) json["embedding"] = node.embedding;
  if (!node.metadata.is_null()) json["metadata"] = node.metadata;
  return json;
}

nlohmann::json EdgeToJson(const Edge& edge) {
  nlohmann::json json = {{"source", edge.source},
                         {"target", edge.target},
                         {"type", EdgeTypeName(edge.type)},
                         {"weight", edge.weight}};
  if (edge.target_from_source) {
    json["target_from_source"] = {
        {"translation", VectorToJson(edge.target_from_source->translation)},
        {"rotation", QuaternionToJson(edge.target_from_source->rotation)}};
  }
  if (!edge.metadata.is_null()) json["metadata"] = edge.metadata;
  return json;
}

}  // namespace mcoo
