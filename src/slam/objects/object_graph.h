#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "graph/scene/node.h"
#include "graph/scene/scene_graph.h"
#include "slam/objects/object_mapper.h"

namespace mcoo::objects {

struct ObjectGraphOptions {
  // Objects with fewer observations (or not initialized) are not written.
  int min_observations = 4;
  // Also write the per-observation list into the node's metadata
  // ("observations": [{keyframe, camera, detection, timestamp_ns, track_id,
  // label, score, truncated, outlier}]).
  bool write_observations = true;
  // Also write the associated map point ids ("point_ids").
  bool write_point_ids = true;
  // Give each object the embedding fused from its detections'
  // (ObjectMapper::ObjectEmbedding), in the model of this name; the map's
  // embedding model becomes (name, the detections' dimension). "" = none.
  std::string embedding_model;
};

// What WriteObjectsToSceneGraph wrote.
struct ObjectWriteStats {
  size_t objects = 0;     // object nodes written
  size_t embeddings = 0;  // ... of which with an embedding
  // Why objects whose detections carry embeddings got none (the map holds
  // embeddings of another model); empty when they did.
  std::string embedding_problem;
};

// Node ids given to objects so far: kept by the caller between commits so an
// object keeps its node id across versions.
using ObjectNodeIds = std::map<ObjectId, NodeId>;

// The ObjectAttributes of a landmark (session left 0).
ObjectAttributes ToObjectAttributes(const ObjectLandmark& object);

// Writes the mapper's objects into the scene graph's object layer: upserts
// one object node per landmark (attributes, label votes and the lists above
// in metadata, "mcoo_object_id"), replaces its keyframe -> object
// observation edges (weight = detections in that keyframe; keyframes
// missing from `keyframe_nodes` are skipped) and removes the nodes of
// objects that were pruned or merged since the last call. New node ids come
// from `ids`. With options.embedding_model set and embeddings in the
// detections, sets the graph's embedding model (unless it holds vectors of
// another model: then no object gets one, and `stats` says why) and gives
// each object its fused embedding, with "embedding_observations",
// "embedding_outliers" and "embedding_consistency" (mean cosine of the
// fused detections to it) in its metadata. Returns the number of object
// nodes written.
size_t WriteObjectsToSceneGraph(const ObjectMapper& mapper,
                                const std::map<int64_t, NodeId>& keyframe_nodes, NodeId session,
                                IdGenerator& ids, ObjectNodeIds* object_nodes, SceneGraph* graph,
                                const ObjectGraphOptions& options = {},
                                ObjectWriteStats* stats = nullptr);

}  // namespace mcoo::objects
