#pragma once

#include <cstdint>
#include <map>

#include "graph/scene/node.h"
#include "graph/scene/scene_graph.h"
#include "slam/objects/object_mapper.h"

namespace mcoo::objects {

struct ObjectGraphOptions {
  // Objects with fewer observations (or not initialized) are not written.
  int min_observations = 4;
  // Also write the per-observation list into the node's metadata
  // ("observations": [{keyframe, camera, timestamp_ns, track_id, label, score}]).
  bool write_observations = true;
  // Also write the associated map point ids ("point_ids").
  bool write_point_ids = true;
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
// from `ids`. Returns the number of object nodes written.
size_t WriteObjectsToSceneGraph(const ObjectMapper& mapper,
                                const std::map<int64_t, NodeId>& keyframe_nodes, NodeId session,
                                IdGenerator& ids, ObjectNodeIds* object_nodes, SceneGraph* graph,
                                const ObjectGraphOptions& options = {});

}  // namespace mcoo::objects
