#include "graph/scene/scene_graph.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "graph/util/error.h"

namespace mcoo {
namespace {

std::string NodeName(const Node& node) {
  return "node " + std::to_string(node.id) + " (" + NodeTypeName(node.type()) + ")";
}

bool Finite(const Eigen::Vector3d& v) { return v.allFinite(); }

void CheckFinite(const Eigen::Vector3d& v, const Node& node, const std::string& field) {
  if (!Finite(v)) ThrowInputError(NodeName(node), field + " has a non-finite value");
}

void CheckRotation(Eigen::Quaterniond* rotation, const Node& node, const std::string& field) {
  const double norm = rotation->norm();
  if (!std::isfinite(norm) || norm < 1e-9) {
    ThrowInputError(NodeName(node), field + " is not a valid rotation (quaternion norm " +
                                        std::to_string(norm) + ")");
  }
  // Leave unit quaternions bit for bit as they are, so that a graph read back
  // from a store compares equal to the one committed.
  if (std::abs(norm - 1.0) > 1e-12) rotation->normalize();
}

void CheckScore(double score, const Node& node, const std::string& field) {
  if (!std::isfinite(score)) ThrowInputError(NodeName(node), field + " is not finite");
}

bool OneOf(NodeType type, std::initializer_list<NodeType> allowed) {
  return std::find(allowed.begin(), allowed.end(), type) != allowed.end();
}

void RemoveKey(std::vector<EdgeKey>* keys, const EdgeKey& key) {
  const auto it = std::find(keys->begin(), keys->end(), key);
  if (it != keys->end()) {
    *it = keys->back();
    keys->pop_back();
  }
}

}  // namespace

void NormalizeEmbedding(std::vector<float>* embedding, const EmbeddingModel& model,
                        const std::string& what) {
  if (static_cast<int>(embedding->size()) != model.dimension) {
    ThrowInputError(what, "embedding has " + std::to_string(embedding->size()) +
                              " dimensions, but the map's model " + model.ToString() + " has " +
                              std::to_string(model.dimension));
  }
  double squared = 0.0;
  for (float value : *embedding) {
    if (!std::isfinite(value)) ThrowInputError(what, "embedding has a non-finite value");
    squared += static_cast<double>(value) * value;
  }
  if (squared <= 1e-24) ThrowInputError(what, "embedding is the zero vector");
  // Already unit length within float precision: keep the stored bits (a
  // second normalization could flip last bits and make a reload look changed).
  if (std::abs(squared - 1.0) < 1e-6) return;
  const float inverse = static_cast<float>(1.0 / std::sqrt(squared));
  for (float& value : *embedding) value *= inverse;
}

void CheckNodeAttributes(Node* node) {
  if (node->id == kInvalidNodeId || node->id > kMaxNodeId) {
    ThrowInputError("node " + std::to_string(node->id),
                    "ids must be in [1, 2^53 - 1] (use IdGenerator)");
  }
  if (!node->metadata.is_null() && !node->metadata.is_object()) {
    ThrowInputError(NodeName(*node), "metadata must be a JSON object or null");
  }
  switch (node->type()) {
    case NodeType::kEnvironment:
    case NodeType::kSession:
      break;
    case NodeType::kRoadSegment: {
      auto& road = node->As<RoadSegmentAttributes>();
      if (road.centerline.empty()) ThrowInputError(NodeName(*node), "centerline is empty");
      for (const Eigen::Vector3d& point : road.centerline) CheckFinite(point, *node, "centerline");
      if (!std::isfinite(road.width_m) || road.width_m < 0) {
        ThrowInputError(NodeName(*node), "width_m must be finite and >= 0");
      }
      break;
    }
    case NodeType::kIntersection: {
      auto& intersection = node->As<IntersectionAttributes>();
      CheckFinite(intersection.position, *node, "position");
      if (!std::isfinite(intersection.radius_m) || intersection.radius_m < 0) {
        ThrowInputError(NodeName(*node), "radius_m must be finite and >= 0");
      }
      break;
    }
    case NodeType::kObject: {
      auto& object = node->As<ObjectAttributes>();
      CheckFinite(object.center, *node, "center");
      CheckFinite(object.semi_axes, *node, "semi_axes");
      if ((object.semi_axes.array() <= 0.0).any()) {
        ThrowInputError(NodeName(*node), "semi_axes must be > 0");
      }
      CheckRotation(&object.rotation, *node, "rotation");
      CheckScore(object.label_score, *node, "label_score");
      break;
    }
    case NodeType::kSegment: {
      auto& segment = node->As<SegmentAttributes>();
      CheckFinite(segment.center, *node, "center");
      CheckFinite(segment.half_extent, *node, "half_extent");
      if ((segment.half_extent.array() < 0.0).any()) {
        ThrowInputError(NodeName(*node), "half_extent must be >= 0");
      }
      CheckScore(segment.label_score, *node, "label_score");
      break;
    }
    case NodeType::kKeyframe: {
      auto& keyframe = node->As<KeyframeAttributes>();
      CheckFinite(keyframe.map_from_body.translation, *node, "map_from_body.translation");
      CheckRotation(&keyframe.map_from_body.rotation, *node, "map_from_body.rotation");
      break;
    }
    case NodeType::kPointChunk: {
      const auto& chunk = node->As<PointChunkAttributes>();
      if (chunk.labels.size() >= MapPoint::kNoLabel) {
        ThrowInputError(NodeName(*node), "too many labels (at most 65534 per chunk)");
      }
      for (size_t i = 0; i < chunk.points.size(); ++i) {
        const MapPoint& point = chunk.points[i];
        if (!point.position.allFinite()) {
          ThrowInputError(NodeName(*node), "point " + std::to_string(i) + " is not finite");
        }
        if (point.label != MapPoint::kNoLabel && point.label >= chunk.labels.size()) {
          ThrowInputError(NodeName(*node), "point " + std::to_string(i) + " has label index " +
                                               std::to_string(point.label) + " but the chunk has " +
                                               std::to_string(chunk.labels.size()) + " labels");
        }
      }
      break;
    }
  }
}

void CheckEdgeEndpoints(EdgeType type, NodeType source, NodeType target, const EdgeKey& key) {
  const auto refuse = [&](const std::string& rule) {
    ThrowInputError("edge " + key.ToString(), "a " + EdgeTypeName(type) + " edge " + rule +
                                                  " (got " + NodeTypeName(source) + " -> " +
                                                  NodeTypeName(target) + ")");
  };
  if (key.source == key.target) refuse("cannot join a node to itself");
  switch (type) {
    case EdgeType::kHierarchy:
      if (target == NodeType::kEnvironment) refuse("cannot have an environment as child");
      if (source == NodeType::kPointChunk) refuse("cannot have a point chunk as parent");
      if (static_cast<int>(LayerOf(source)) > static_cast<int>(LayerOf(target))) {
        refuse("must point from a layer down to the same or a lower layer");
      }
      break;
    case EdgeType::kOdometry:
    case EdgeType::kCovisibility:
    case EdgeType::kLoop:
      if (source != NodeType::kKeyframe || target != NodeType::kKeyframe) {
        refuse("joins two keyframes");
      }
      break;
    case EdgeType::kObjectOnRoad:
      if (source != NodeType::kObject ||
          !OneOf(target, {NodeType::kRoadSegment, NodeType::kIntersection})) {
        refuse("joins an object to a road segment or intersection");
      }
      break;
    case EdgeType::kObjectNearObject:
      if (!OneOf(source, {NodeType::kObject, NodeType::kSegment}) ||
          !OneOf(target, {NodeType::kObject, NodeType::kSegment})) {
        refuse("joins two objects or segments");
      }
      break;
    case EdgeType::kObservation:
      if (source != NodeType::kKeyframe ||
          !OneOf(target, {NodeType::kObject, NodeType::kSegment})) {
        refuse("joins a keyframe to an object or segment");
      }
      break;
  }
}

void SceneGraph::SetEmbeddingModel(const EmbeddingModel& model) {
  model.Check();
  if (embedding_model_ && *embedding_model_ == model) return;
  if (embedding_model_ && embedded_nodes_ > 0) {
    ThrowInputError("embedding model " + model.ToString(),
                    "the map already holds " + std::to_string(embedded_nodes_) +
                        " embeddings of model " + embedding_model_->ToString() +
                        "; vectors of different models cannot be mixed");
  }
  embedding_model_ = model;
}

void SceneGraph::CheckEmbeddingModel(const EmbeddingModel& model, const std::string& what) const {
  if (!embedding_model_) {
    ThrowInputError(what, "the map has no embedding model (it holds no embeddings)");
  }
  if (model != *embedding_model_) {
    ThrowInputError(what, "embedding model " + model.ToString() + " does not match the map's " +
                              embedding_model_->ToString());
  }
}

void SceneGraph::Prepare(Node* node) const {
  CheckNodeAttributes(node);
  if (!node->embedding.empty()) {
    if (!embedding_model_) {
      ThrowInputError(NodeName(*node),
                      "has an embedding but the map has no embedding model "
                      "(SetEmbeddingModel first)");
    }
    NormalizeEmbedding(&node->embedding, *embedding_model_, NodeName(*node));
  }
}

void SceneGraph::Index(const Node& node) {
  ++type_counts_[NodeTypeIndex(node.type())];
  if (!node.embedding.empty()) ++embedded_nodes_;
}

void SceneGraph::Unindex(const Node& node) {
  --type_counts_[NodeTypeIndex(node.type())];
  if (!node.embedding.empty()) --embedded_nodes_;
}

const Node& SceneGraph::AddNode(Node node) {
  if (nodes_.count(node.id) != 0) {
    ThrowInputError(NodeName(node),
                    "a node with this id already exists (" + NodeName(nodes_.at(node.id)) + ")");
  }
  Prepare(&node);
  const NodeId id = node.id;
  auto [it, inserted] = nodes_.emplace(id, std::move(node));
  Index(it->second);
  return it->second;
}

const Node& SceneGraph::UpdateNode(Node node) {
  const auto it = nodes_.find(node.id);
  if (it == nodes_.end()) ThrowInputError(NodeName(node), "no such node to update");
  if (it->second.type() != node.type()) {
    ThrowInputError(NodeName(node), "cannot change the type of " + NodeName(it->second));
  }
  Prepare(&node);
  Unindex(it->second);
  it->second = std::move(node);
  Index(it->second);
  return it->second;
}

const Node& SceneGraph::UpsertNode(Node node) {
  if (HasNode(node.id)) return UpdateNode(std::move(node));
  return AddNode(std::move(node));
}

bool SceneGraph::RemoveNode(NodeId id) {
  const auto it = nodes_.find(id);
  if (it == nodes_.end()) return false;
  const auto incident = incident_.find(id);
  if (incident != incident_.end()) {
    const std::vector<EdgeKey> keys = incident->second;
    for (const EdgeKey& key : keys) RemoveEdge(key);
    incident_.erase(id);
  }
  Unindex(it->second);
  nodes_.erase(it);
  return true;
}

const Node* SceneGraph::FindNode(NodeId id) const {
  const auto it = nodes_.find(id);
  return it == nodes_.end() ? nullptr : &it->second;
}

const Node& SceneGraph::GetNode(NodeId id) const {
  const Node* node = FindNode(id);
  if (node == nullptr) ThrowInputError("node " + std::to_string(id), "no such node");
  return *node;
}

std::vector<NodeId> SceneGraph::NodesOfType(NodeType type) const {
  std::vector<NodeId> ids;
  ids.reserve(CountOfType(type));
  for (const auto& [id, node] : nodes_) {
    if (node.type() == type) ids.push_back(id);
  }
  return ids;
}

std::vector<NodeId> SceneGraph::NodesInLayer(Layer layer) const {
  std::vector<NodeId> ids;
  for (const auto& [id, node] : nodes_) {
    if (node.layer() == layer) ids.push_back(id);
  }
  return ids;
}

size_t SceneGraph::CountOfType(NodeType type) const { return type_counts_[NodeTypeIndex(type)]; }

NodeId SceneGraph::NewNodeId(IdGenerator& ids) const {
  while (true) {
    const NodeId id = ids.Next();
    if (!HasNode(id)) return id;
  }
}

const Edge& SceneGraph::AddEdge(Edge edge) {
  if (IsUndirected(edge.type) && edge.source > edge.target) std::swap(edge.source, edge.target);
  const EdgeKey key = edge.key();
  const Node* source = FindNode(edge.source);
  const Node* target = FindNode(edge.target);
  if (source == nullptr || target == nullptr) {
    ThrowInputError("edge " + key.ToString(),
                    "node " + std::to_string(source == nullptr ? edge.source : edge.target) +
                        " does not exist");
  }
  CheckEdgeEndpoints(edge.type, source->type(), target->type(), key);
  if (!std::isfinite(edge.weight))
    ThrowInputError("edge " + key.ToString(), "weight is not finite");
  if (edge.target_from_source && (!edge.target_from_source->translation.allFinite() ||
                                  !edge.target_from_source->rotation.coeffs().allFinite())) {
    ThrowInputError("edge " + key.ToString(), "target_from_source is not finite");
  }
  if (!edge.metadata.is_null() && !edge.metadata.is_object()) {
    ThrowInputError("edge " + key.ToString(), "metadata must be a JSON object or null");
  }
  const auto existing = edges_.find(key);
  if (edge.type == EdgeType::kHierarchy && existing == edges_.end()) {
    const auto parent = parent_.find(edge.target);
    if (parent != parent_.end()) {
      ThrowInputError("edge " + key.ToString(), "node " + std::to_string(edge.target) +
                                                    " already has parent " +
                                                    std::to_string(parent->second));
    }
    for (NodeId up = edge.source;;) {
      if (up == edge.target) ThrowInputError("edge " + key.ToString(), "would make a cycle");
      const auto next = parent_.find(up);
      if (next == parent_.end()) break;
      up = next->second;
    }
  }
  if (existing != edges_.end()) {
    existing->second = std::move(edge);
    return existing->second;
  }
  if (edge.type == EdgeType::kHierarchy) parent_[edge.target] = edge.source;
  incident_[edge.source].push_back(key);
  incident_[edge.target].push_back(key);
  ++edge_type_counts_[EdgeTypeIndex(edge.type)];
  return edges_.emplace(key, std::move(edge)).first->second;
}

bool SceneGraph::RemoveEdge(const EdgeKey& key_in) {
  EdgeKey key = key_in;
  if (IsUndirected(key.type) && key.source > key.target) std::swap(key.source, key.target);
  const auto it = edges_.find(key);
  if (it == edges_.end()) return false;
  if (key.type == EdgeType::kHierarchy) parent_.erase(key.target);
  for (NodeId end : {key.source, key.target}) {
    const auto incident = incident_.find(end);
    if (incident != incident_.end()) RemoveKey(&incident->second, key);
  }
  --edge_type_counts_[EdgeTypeIndex(key.type)];
  edges_.erase(it);
  return true;
}

const Edge* SceneGraph::FindEdge(const EdgeKey& key_in) const {
  EdgeKey key = key_in;
  if (IsUndirected(key.type) && key.source > key.target) std::swap(key.source, key.target);
  const auto it = edges_.find(key);
  return it == edges_.end() ? nullptr : &it->second;
}

std::vector<const Edge*> SceneGraph::EdgesOf(NodeId id) const {
  std::vector<const Edge*> result;
  const auto incident = incident_.find(id);
  if (incident == incident_.end()) return result;
  std::vector<EdgeKey> keys = incident->second;
  std::sort(keys.begin(), keys.end());
  for (const EdgeKey& key : keys) result.push_back(&edges_.at(key));
  return result;
}

std::vector<const Edge*> SceneGraph::EdgesOf(NodeId id, EdgeType type) const {
  std::vector<const Edge*> result;
  for (const Edge* edge : EdgesOf(id)) {
    if (edge->type == type) result.push_back(edge);
  }
  return result;
}

size_t SceneGraph::CountOfEdgeType(EdgeType type) const {
  return edge_type_counts_[EdgeTypeIndex(type)];
}

std::optional<NodeId> SceneGraph::Parent(NodeId id) const {
  const auto it = parent_.find(id);
  if (it == parent_.end()) return std::nullopt;
  return it->second;
}

std::vector<NodeId> SceneGraph::Children(NodeId id) const {
  std::vector<NodeId> children;
  const auto incident = incident_.find(id);
  if (incident == incident_.end()) return children;
  for (const EdgeKey& key : incident->second) {
    if (key.type == EdgeType::kHierarchy && key.source == id) children.push_back(key.target);
  }
  std::sort(children.begin(), children.end());
  return children;
}

void SceneGraph::Clear() { *this = SceneGraph(); }

}  // namespace mcoo
