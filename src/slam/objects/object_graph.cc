#include "slam/objects/object_graph.h"

#include <set>

#include "graph/util/error.h"
#include "slam/objects/ellipsoid_estimation.h"

namespace mcoo::objects {

ObjectAttributes ToObjectAttributes(const ObjectLandmark& object) {
  ObjectAttributes attributes;
  attributes.center = object.ellipsoid.center;
  attributes.semi_axes = object.ellipsoid.semi_axes;
  attributes.rotation = object.ellipsoid.rotation.normalized();
  attributes.label = object.label;
  attributes.label_score = object.label_score;
  attributes.observation_count = object.observation_count();
  attributes.first_seen_ns = object.first_seen_ns;
  attributes.last_seen_ns = object.last_seen_ns;
  return attributes;
}

size_t WriteObjectsToSceneGraph(const ObjectMapper& mapper,
                                const std::map<int64_t, NodeId>& keyframe_nodes, NodeId session,
                                IdGenerator& ids, ObjectNodeIds* object_nodes, SceneGraph* graph,
                                const ObjectGraphOptions& options, ObjectWriteStats* stats) {
  const auto written_out = [&](const ObjectLandmark& object) {
    return object.initialized && object.observation_count() >= options.min_observations;
  };
  ObjectWriteStats counts;
  // The fused embeddings, and whether the map can take them.
  std::map<ObjectId, FusedEmbedding> embeddings;
  if (!options.embedding_model.empty() && mapper.embedding_dimension() > 0) {
    for (const auto& [id, object] : mapper.objects()) {
      if (!written_out(object)) continue;
      FusedEmbedding fused = mapper.ObjectEmbedding(object);
      if (!fused.embedding.empty()) embeddings.emplace(id, std::move(fused));
    }
    if (!embeddings.empty()) {
      const EmbeddingModel model{options.embedding_model, mapper.embedding_dimension()};
      try {
        graph->SetEmbeddingModel(model);  // refused when the map holds another model's vectors
      } catch (const InputError& error) {
        counts.embedding_problem = error.what();
        embeddings.clear();
      }
    }
  }
  std::set<ObjectId> written;
  for (const auto& [id, object] : mapper.objects()) {
    if (!written_out(object)) continue;
    NodeId node_id = kInvalidNodeId;
    const auto known = object_nodes->find(id);
    if (known != object_nodes->end() && graph->HasNode(known->second)) {
      node_id = known->second;
    } else {
      node_id = graph->NewNodeId(ids);
      (*object_nodes)[id] = node_id;
    }
    ObjectAttributes attributes = ToObjectAttributes(object);
    attributes.session = session;
    Node node(node_id, attributes);
    nlohmann::json metadata = nlohmann::json::object();
    metadata["mcoo_object_id"] = id;
    nlohmann::json votes = nlohmann::json::object();
    for (const auto& [label, value] : object.label_votes) votes[label] = value;
    metadata["label_votes"] = votes;
    metadata["rms_wasserstein"] = object.rms_wasserstein;
    if (object.centre_covariance) {
      const Eigen::Matrix3d& c = *object.centre_covariance;
      nlohmann::json rows = nlohmann::json::array();
      for (int r = 0; r < 3; ++r) rows.push_back({c(r, 0), c(r, 1), c(r, 2)});
      metadata["centre_covariance"] = std::move(rows);
      metadata["centre_sigma_m"] = LargestSigma(c);
    }
    if (options.write_observations) {
      nlohmann::json list = nlohmann::json::array();
      for (const ObjectObservation& o : object.observations) {
        nlohmann::json entry = {{"keyframe", o.keyframe_id}, {"camera", o.camera},
                                {"detection", o.detection},  {"timestamp_ns", o.timestamp_ns},
                                {"label", o.label},          {"score", o.score},
                                {"truncated", o.truncated},  {"outlier", o.outlier}};
        if (o.track_id) entry["track_id"] = *o.track_id;
        list.push_back(std::move(entry));
      }
      metadata["observations"] = std::move(list);
    }
    if (options.write_point_ids) {
      nlohmann::json point_ids = nlohmann::json::array();
      for (const auto& [point, position] : object.points) point_ids.push_back(point);
      metadata["point_ids"] = std::move(point_ids);
    }
    if (const auto fused = embeddings.find(id); fused != embeddings.end()) {
      metadata["embedding_observations"] = fused->second.used;
      metadata["embedding_outliers"] = fused->second.outliers;
      metadata["embedding_consistency"] = fused->second.mean_cosine;
      node.embedding = fused->second.embedding;
      ++counts.embeddings;
    }
    node.metadata = std::move(metadata);
    graph->UpsertNode(std::move(node));
    written.insert(id);

    // Observation edges: drop the old ones, add the current counts.
    std::vector<EdgeKey> stale;
    for (const Edge* edge : graph->EdgesOf(node_id, EdgeType::kObservation)) {
      stale.push_back(edge->key());
    }
    for (const EdgeKey& key : stale) graph->RemoveEdge(key);
    std::map<int64_t, int> per_keyframe;
    for (const ObjectObservation& o : object.observations) ++per_keyframe[o.keyframe_id];
    for (const auto& [keyframe, count] : per_keyframe) {
      const auto keyframe_node = keyframe_nodes.find(keyframe);
      if (keyframe_node == keyframe_nodes.end() || !graph->HasNode(keyframe_node->second)) {
        continue;
      }
      graph->AddEdge(Edge(keyframe_node->second, node_id, EdgeType::kObservation, count));
    }
  }
  // Objects gone from the mapper (pruned, merged) leave the graph.
  for (auto it = object_nodes->begin(); it != object_nodes->end();) {
    if (written.count(it->first) == 0) {
      graph->RemoveNode(it->second);
      it = object_nodes->erase(it);
    } else {
      ++it;
    }
  }
  counts.objects = written.size();
  if (stats != nullptr) *stats = counts;
  return written.size();
}

}  // namespace mcoo::objects
