#include "slam/pipeline/map_writer.h"

#include <algorithm>
#include <memory>
#include <set>

#include "graph/util/error.h"
#include "slam/objects/object_graph.h"

namespace mcoo {

NodeId AddSlamSession(const SlamMap& map, const std::map<KeyframeId, int64_t>& keyframe_frames,
                      const SessionWriteOptions& options, SceneGraph* graph,
                      std::string* session_name, const objects::ObjectMapper* objects,
                      objects::ObjectWriteStats* object_stats) {
  std::unique_ptr<IdGenerator> ids = options.id_seed != 0
                                         ? std::make_unique<IdGenerator>(options.id_seed)
                                         : std::make_unique<IdGenerator>();
  NodeId environment = kInvalidNodeId;
  const std::vector<NodeId> environments = graph->NodesOfType(NodeType::kEnvironment);
  if (environments.empty()) {
    environment = graph->AddNode(Node(graph->NewNodeId(*ids), EnvironmentAttributes{"map", "map"}))
                      .id;
  } else {
    environment = environments.front();
  }

  std::set<std::string> taken;
  for (const NodeId id : graph->NodesOfType(NodeType::kSession)) {
    taken.insert(graph->GetNode(id).As<SessionAttributes>().name);
  }
  SessionAttributes session;
  session.name = options.session_name;
  if (session.name.empty()) {
    for (size_t n = taken.size() + 1;; ++n) {
      session.name = "session-" + std::to_string(n);
      if (taken.count(session.name) == 0) break;
    }
  } else if (taken.count(session.name) > 0) {
    ThrowInputError("--session", "the map already has a session named '" + session.name + "'");
  }
  if (session_name != nullptr) *session_name = session.name;
  session.sequence = options.sequence;
  session.rig = options.rig;
  if (!map.keyframes().empty()) {
    session.start_ns = map.keyframes().begin()->second.timestamp_ns;
    session.end_ns = session.start_ns;
    for (const auto& [id, keyframe] : map.keyframes()) {
      session.start_ns = std::min(session.start_ns, keyframe.timestamp_ns);
      session.end_ns = std::max(session.end_ns, keyframe.timestamp_ns);
    }
  }
  Node session_node(graph->NewNodeId(*ids), session);
  session_node.metadata = options.metadata;
  const NodeId session_id = graph->AddNode(session_node).id;
  graph->AddEdge(Edge(environment, session_id, EdgeType::kHierarchy));

  // Keyframes in time order, with odometry between consecutive ones.
  std::vector<const Keyframe*> ordered;
  for (const auto& [id, keyframe] : map.keyframes()) ordered.push_back(&keyframe);
  std::stable_sort(ordered.begin(), ordered.end(), [](const Keyframe* a, const Keyframe* b) {
    return a->timestamp_ns < b->timestamp_ns;
  });
  std::map<KeyframeId, NodeId> node_of;
  const Keyframe* previous = nullptr;
  for (const Keyframe* keyframe : ordered) {
    KeyframeAttributes attributes;
    attributes.map_from_body = keyframe->world_from_body;
    attributes.timestamp_ns = keyframe->timestamp_ns;
    attributes.session = session_id;
    const auto frame = keyframe_frames.find(keyframe->id);
    attributes.frame_index = frame != keyframe_frames.end() ? frame->second : -1;
    Node node(graph->NewNodeId(*ids), attributes);
    size_t observations = 0;
    for (const auto& camera_ids : keyframe->point_ids) {
      for (const MapPointId id : camera_ids) observations += id != kNoMapPoint ? 1 : 0;
    }
    node.metadata = {{"slam_keyframe", keyframe->id},
                     {"keypoints", keyframe->features.num_keypoints()},
                     {"point_observations", observations}};
    const NodeId id = graph->AddNode(node).id;
    node_of[keyframe->id] = id;
    graph->AddEdge(Edge(session_id, id, EdgeType::kHierarchy));
    if (previous != nullptr) {
      Edge odometry(node_of.at(previous->id), id, EdgeType::kOdometry);
      odometry.target_from_source = keyframe->world_from_body.Inverse() * previous->world_from_body;
      graph->AddEdge(odometry);
    }
    previous = keyframe;
  }
  for (const auto& [id, keyframe] : map.keyframes()) {
    for (const auto& [other, weight] : map.Covisible(id, options.min_covisibility_weight)) {
      if (other > id) {
        graph->AddEdge(Edge(node_of.at(id), node_of.at(other), EdgeType::kCovisibility, weight));
      }
    }
  }

  // Points, chunked by the keyframe that created them (or, when it is gone,
  // the first keyframe observing them).
  std::map<KeyframeId, PointChunkAttributes> chunks;
  for (const auto& [id, point] : map.points()) {
    if (point.observations.empty()) continue;
    KeyframeId owner = point.first_keyframe;
    if (!map.HasKeyframe(owner)) owner = point.observations.front().keyframe;
    MapPoint stored;
    stored.position = point.position_world.cast<float>();
    chunks[owner].points.push_back(stored);
  }
  for (auto& [keyframe, chunk] : chunks) {
    chunk.keyframe = node_of.at(keyframe);
    const NodeId chunk_id = graph->AddNode(Node(graph->NewNodeId(*ids), chunk)).id;
    graph->AddEdge(Edge(chunk.keyframe, chunk_id, EdgeType::kHierarchy));
  }

  if (objects != nullptr) {
    std::map<int64_t, NodeId> keyframe_nodes;
    for (const auto& [keyframe, node] : node_of) {
      keyframe_nodes[static_cast<int64_t>(keyframe)] = node;
    }
    objects::ObjectNodeIds object_nodes;
    objects::ObjectGraphOptions object_options;
    object_options.embedding_model = options.embedding_model;
    objects::ObjectWriteStats stats;
    objects::WriteObjectsToSceneGraph(*objects, keyframe_nodes, session_id, *ids, &object_nodes,
                                      graph, object_options, &stats);
    for (const auto& [object, node] : object_nodes) {
      if (graph->HasNode(node) && !graph->Parent(node)) {
        graph->AddEdge(Edge(environment, node, EdgeType::kHierarchy));
      }
    }
    if (object_stats != nullptr) *object_stats = stats;
  }
  return session_id;
}

SessionWriteResult WriteSlamSession(const std::string& map_dir, const SlamMap& map,
                                    const std::map<KeyframeId, int64_t>& keyframe_frames,
                                    const SessionWriteOptions& options,
                                    const objects::ObjectMapper* objects) {
  std::unique_ptr<MapStore> store = MapStore::OpenOrCreate(map_dir);
  SceneGraph graph = store->LoadLatest();
  SessionWriteResult result;
  objects::ObjectWriteStats object_stats;
  result.session = AddSlamSession(map, keyframe_frames, options, &graph, &result.session_name,
                                  objects, &object_stats);
  result.objects = object_stats.objects;
  result.object_embeddings = object_stats.embeddings;
  result.embedding_problem = object_stats.embedding_problem;
  result.version = store->Commit(graph, CommitInfo("run", result.session_name));
  result.keyframes = map.keyframes().size();
  result.points = map.points().size();
  result.nodes = graph.num_nodes();
  result.edges = graph.num_edges();
  return result;
}

}  // namespace mcoo
