#pragma once

// Turns the result of a SLAM session (keyframes, map points, covisibility)
// into scene-graph nodes and edges and commits them as one new map version.

#include <cstdint>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

#include "graph/scene/scene_graph.h"
#include "graph/store/map_store.h"
#include "slam/map/slam_map.h"
#include "slam/objects/object_graph.h"
#include "slam/objects/object_mapper.h"

namespace mcoo {

struct SessionWriteOptions {
  std::string session_name;  // unique within the map; "" = "session-<N>"
  std::string sequence;      // where the session came from
  std::string rig;           // rig file or description
  // Covisibility edges are written for keyframe pairs sharing at least this
  // many points.
  int min_covisibility_weight = 15;
  // Stored as the session node's metadata (config, summary, ...).
  nlohmann::json metadata = nlohmann::json::object();
  // Seeds node ids (0 = random, as for real sessions).
  uint64_t id_seed = 0;
  // The model of the detections' embeddings (FramePerception::embedding_model,
  // "unspecified" when the perception names none): objects get fused
  // embeddings in it. "" = write no object embeddings.
  std::string embedding_model;
};

struct SessionWriteResult {
  MapVersion version = 0;
  NodeId session = kInvalidNodeId;
  std::string session_name;
  size_t keyframes = 0;
  size_t points = 0;
  size_t objects = 0;  // object nodes written
  size_t object_embeddings = 0;   // ... of which with an embedding
  std::string embedding_problem;  // why they have none (ObjectWriteStats)
  size_t nodes = 0;  // in the map after the commit
  size_t edges = 0;
};

// Adds the session to `graph`: an environment root when the graph has none,
// a session node under it, one keyframe node per keyframe (children of the
// session, odometry edges in time order, covisibility edges) and one point
// chunk per keyframe holding the points it created. `keyframe_frames` maps
// keyframes to their frame numbers. Returns the session node's id.
// `objects`, when given, are written into the object layer (children of
// the environment, observation edges from their keyframes, embeddings in
// options.embedding_model); what was written goes to `object_stats`.
NodeId AddSlamSession(const SlamMap& map, const std::map<KeyframeId, int64_t>& keyframe_frames,
                      const SessionWriteOptions& options, SceneGraph* graph,
                      std::string* session_name = nullptr,
                      const objects::ObjectMapper* objects = nullptr,
                      objects::ObjectWriteStats* object_stats = nullptr);

// Opens (or creates) the map at `map_dir`, adds the session to its latest
// version and commits it as one version (command "run").
SessionWriteResult WriteSlamSession(const std::string& map_dir, const SlamMap& map,
                                    const std::map<KeyframeId, int64_t>& keyframe_frames,
                                    const SessionWriteOptions& options,
                                    const objects::ObjectMapper* objects = nullptr);

}  // namespace mcoo
