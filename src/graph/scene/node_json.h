#pragma once

// JSON views of nodes and edges, shared by the node-link export, `mcoo info`
// and the query server, so that every JSON output names fields the same way
// (see docs/map_format.md).

#include <nlohmann/json.hpp>

#include "graph/scene/node.h"

namespace mcoo {

struct NodeJsonOptions {
  // Include the embedding vector (large: dimension floats).
  bool embedding = false;
  // Include the points of point chunks as flat arrays (large).
  bool points = false;
};

// The typed attributes of a node: objects give label, label_score, center
// [x,y,z], semi_axes [a,b,c], rotation [qx,qy,qz,qw] (map_from_object), ...
nlohmann::json NodeAttributesToJson(const Node& node, const NodeJsonOptions& options = {});

// {"id", "layer", "type", "attributes", "has_embedding"[, "embedding"]
//  [, "metadata"]}.
nlohmann::json NodeToJson(const Node& node, const NodeJsonOptions& options = {});

// {"source", "target", "type", "weight"[, "target_from_source"][, "metadata"]}.
nlohmann::json EdgeToJson(const Edge& edge);

// [x, y, z] and [qx, qy, qz, qw].
nlohmann::json VectorToJson(const Eigen::Vector3d& v);
nlohmann::json QuaternionToJson(const Eigen::Quaterniond& q);

}  // namespace mcoo
