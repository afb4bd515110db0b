#pragma once

#include <array>
#include <cstddef>
#include <map>
#include <optional>
#include <unordered_map>
#include <vector>

#include "graph/scene/node.h"
#include "graph/scene/scene_types.h"

namespace mcoo {

// The in-memory hierarchical scene graph: nodes in four layers (root, road,
// object, point), typed edges, and the embedding model of the map. This is
// the state a MapStore version holds; SLAM builds one, the store commits it,
// queries and exporters read it.
//
// Invariants kept by every mutation (violations throw InputError naming the
// node or edge, and leave the graph unchanged):
//  - ids are non-zero, at most kMaxNodeId, and unique;
//  - edges join existing nodes, of types the relation allows (see
//    CheckEdgeEndpoints); removing a node removes its edges;
//  - a node has at most one parent, in the same or a higher layer, and the
//    hierarchy has no cycles;
//  - embeddings are finite, non-zero, of the model's dimension, and stored
//    L2-normalized (normalized on the way in).
// Iteration is in increasing id order, so outputs are deterministic.
class SceneGraph {
 public:
  SceneGraph() = default;

  // --- Embedding model -----------------------------------------------------
  // Declares which model made the embeddings. Changing the model of a graph
  // that already holds embeddings is refused (vectors of two models cannot
  // be compared).
  void SetEmbeddingModel(const EmbeddingModel& model);
  const std::optional<EmbeddingModel>& embedding_model() const { return embedding_model_; }
  // Throws InputError unless `model` is the graph's model (`what` names the
  // caller's input, e.g. "query").
  void CheckEmbeddingModel(const EmbeddingModel& model, const std::string& what) const;

  // --- Nodes ---------------------------------------------------------------
  // Adds a node; throws InputError on a duplicate or invalid id, invalid
  // attributes, or an embedding that does not fit the model.
  const Node& AddNode(Node node);
  // Replaces an existing node of the same type (edges are kept).
  const Node& UpdateNode(Node node);
  // Adds or replaces.
  const Node& UpsertNode(Node node);
  // Removes a node and every edge that touches it; false when absent.
  bool RemoveNode(NodeId id);

  bool HasNode(NodeId id) const { return nodes_.count(id) != 0; }
  // nullptr when absent.
  const Node* FindNode(NodeId id) const;
  // Throws InputError when absent.
  const Node& GetNode(NodeId id) const;
  // Ids in increasing order.
  std::vector<NodeId> NodesOfType(NodeType type) const;
  std::vector<NodeId> NodesInLayer(Layer layer) const;
  size_t CountOfType(NodeType type) const;
  size_t num_nodes() const { return nodes_.size(); }
  const std::map<NodeId, Node>& nodes() const { return nodes_; }
  // Draws ids from `ids` until one is unused in this graph.
  NodeId NewNodeId(IdGenerator& ids) const;

  // --- Edges ---------------------------------------------------------------
  // Adds an edge, or replaces the edge with the same key. Undirected types
  // are normalized to source < target.
  const Edge& AddEdge(Edge edge);
  // False when absent (undirected keys are normalized first).
  bool RemoveEdge(const EdgeKey& key);
  const Edge* FindEdge(const EdgeKey& key) const;
  // Edges with `id` as source or target, in key order.
  std::vector<const Edge*> EdgesOf(NodeId id) const;
  // Edges of one type with `id` at either end.
  std::vector<const Edge*> EdgesOf(NodeId id, EdgeType type) const;
  size_t CountOfEdgeType(EdgeType type) const;
  size_t num_edges() const { return edges_.size(); }
  const std::map<EdgeKey, Edge>& edges() const { return edges_; }

  // --- Hierarchy -----------------------------------------------------------
  std::optional<NodeId> Parent(NodeId id) const;
  // Children in increasing id order.
  std::vector<NodeId> Children(NodeId id) const;

  // Removes everything.
  void Clear();

 private:
  void Index(const Node& node);
  void Unindex(const Node& node);
  // Checks `node` and normalizes its embedding; throws InputError.
  void Prepare(Node* node) const;

  std::optional<EmbeddingModel> embedding_model_;
  std::map<NodeId, Node> nodes_;
  std::map<EdgeKey, Edge> edges_;
  std::array<size_t, kNumNodeTypes> type_counts_{};
  std::array<size_t, kNumEdgeTypes> edge_type_counts_{};
  size_t embedded_nodes_ = 0;
  // Keys of the edges incident to each node.
  std::unordered_map<NodeId, std::vector<EdgeKey>> incident_;
  std::unordered_map<NodeId, NodeId> parent_;
};

// Throws InputError unless an edge of `type` may join a `source` node to a
// `target` node (e.g. observation: keyframe -> object or segment; hierarchy:
// parent layer at or above the child's, never into an environment).
void CheckEdgeEndpoints(EdgeType type, NodeType source, NodeType target, const EdgeKey& key);

// Checks the attribute values of a node (finite numbers, positive semi-axes,
// unit-normable rotations, point labels inside the chunk's label table);
// throws InputError naming the node. Quaternions are normalized in place.
void CheckNodeAttributes(Node* node);

// Checks and L2-normalizes an embedding of `model`; throws InputError naming
// `what` when the dimension differs, a value is not finite or the vector is 0.
void NormalizeEmbedding(std::vector<float>* embedding, const EmbeddingModel& model,
                        const std::string& what);

}  // namespace mcoo
