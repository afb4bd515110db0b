#pragma once

// The query engine: answers search, relational and lookup queries over one
// pinned version of a map (a SceneGraph that never changes under it).
//
//   QueryEngine engine(std::make_shared<const SceneGraph>(store->Load(v)), v);
//   SearchRequest request;
//   request.text = "fire hydrant";
//   SearchResponse response = engine.Search(request);   // method: label
//
// Searchable nodes are objects and open-vocabulary segments. Search goes by
// embedding (cosine similarity through an EmbeddingIndex built lazily per
// layer on first use) or by text; while the map has no text encoder, text is
// matched against class labels and a synonym table (text_match.h) and the
// response says so (SearchMethod::kLabel). Relational queries measure
// Euclidean distances in the map frame between node positions (object and
// segment centres, intersection positions, node positions of anchors); road
// and corridor geometry is measured in the ground plane (x, y), because
// objects stand above the road surface.
//
// A QueryEngine is immutable after construction except for its lazily built
// indexes, each built once by its first user while others wait: any number
// of threads may query one engine at once. Every query takes an optional
// Deadline (the HTTP server's per-request time limit); scans and waits for
// an index build check it and throw DeadlineExceededError once it passed.

#include <array>
#include <condition_variable>
#include <cstddef>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "graph/index/embedding_index.h"
#include "graph/scene/scene_graph.h"
#include "graph/util/error.h"
#include "query/deadline.h"

namespace mcoo::query {

// An id that names no node of the queried version (HTTP 404).
class NotFoundError : public InputError {
 public:
  explicit NotFoundError(const std::string& message) : InputError(message) {}
};

// Bounds on what one query may ask for, so that a request cannot make the
// engine (or the server) do unbounded work or return unbounded answers.
struct QueryLimits {
  // Largest k of a search or nearest query (>= 1).
  size_t max_k = 1000;
  // Largest page of a node listing and largest result list of a relational
  // query (>= 1).
  size_t max_page_size = 1000;
  // Page size when a listing does not give one (1..max_page_size).
  size_t default_page_size = 100;
  // Largest radius, corridor width or class distance in metres (> 0).
  double max_distance_m = 1e6;
  // Children and edges listed by a node lookup (the rest are counted) (>= 1).
  size_t max_children = 1000;
  size_t max_edges = 1000;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

// Which searchable layer a search covers.
enum class SearchLayer {
  kObject,   // object landmarks (NodeType::kObject)
  kSegment,  // open-vocabulary segments (NodeType::kSegment)
};
// "object", "segment".
std::string SearchLayerName(SearchLayer layer);
// Accepts "object(s)" and "segment(s)"; throws InputError naming `what`.
SearchLayer ParseSearchLayer(const std::string& name, const std::string& what);
NodeType SearchLayerType(SearchLayer layer);

// How a search was answered.
enum class SearchMethod {
  kEmbedding,  // cosine similarity of embeddings
  kLabel,      // text matched against labels and synonyms (no text encoder)
};
// "embedding", "label".
std::string SearchMethodName(SearchMethod method);

// A place: a point in the map frame, or a node (its position).
struct Anchor {
  std::optional<Eigen::Vector3d> point;
  NodeId node = kInvalidNodeId;

  static Anchor Point(const Eigen::Vector3d& point) { return {point, kInvalidNodeId}; }
  static Anchor Node(NodeId id) { return {std::nullopt, id}; }
};

// An axis-aligned box in the map frame (min <= max per axis).
struct Box {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
  bool Contains(const Eigen::Vector3d& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
};

// Conditions a result must meet; every given condition applies (AND).
struct QueryFilter {
  // Any of these labels, compared case-insensitively and singular/plural
  // alike ("Cars" matches "car"); empty: any label.
  std::vector<std::string> labels;
  // The session that created the node, by session name or id ("" = any).
  std::string session;
  // Within `radius_m` (3D) of `near`.
  std::optional<Anchor> near;
  double radius_m = 0.0;
  // Inside this box.
  std::optional<Box> box;
  // On or near this road segment or intersection (see QueryEngine::OnRoad).
  NodeId road = kInvalidNodeId;
  double road_margin_m = 0.0;
  // Objects whose centre sigma (metadata `centre_sigma_m`, the estimator's
  // uncertainty of the centre) is at most this many metres; nodes without
  // one do not match.
  std::optional<double> max_sigma_m;

  bool empty() const {
    return labels.empty() && session.empty() && !near && !box && road == kInvalidNodeId &&
           !max_sigma_m;
  }
};

// One result. `node` points into the engine's graph (valid while the engine
// lives).
struct QueryHit {
  const Node* node = nullptr;
  // Search: similarity (cosine for embeddings, label match in [0, 1]).
  std::optional<double> score;
  // Relational queries: distance in metres to the anchor / the road / the
  // nearest object of the other class / the corridor axis.
  std::optional<double> distance_m;
  // class_near: the nearest node of the other class. between: position
  // along the corridor in [0, 1].
  NodeId related = kInvalidNodeId;
  std::optional<double> along;
};

struct SearchRequest {
  // Free text ("fire hydrant"). Exactly one of text and embedding.
  std::string text;
  // A query vector of the map's embedding model (any norm but zero).
  std::vector<float> embedding;
  // The model that made `embedding`; when given, it must be the map's.
  std::optional<std::string> model;
  SearchLayer layer = SearchLayer::kObject;
  // Number of results, 1..limits.max_k.
  size_t k = 10;
  // Results scoring below this are dropped (label scores are > 0 whenever
  // any word matches, cosines may be negative).
  double min_score = -1.0;
  QueryFilter filter;
};

struct SearchResponse {
  SearchMethod method = SearchMethod::kLabel;
  std::vector<QueryHit> hits;
};

// A page of a listing. Listings run in increasing id order; `after` (a
// cursor) skips to ids greater than it, `offset` skips that many matches.
struct ListRequest {
  std::optional<Layer> layer;
  std::optional<NodeType> type;
  QueryFilter filter;
  size_t offset = 0;
  NodeId after = kInvalidNodeId;
  // 0: limits.default_page_size.
  size_t limit = 0;
};

struct ListResponse {
  std::vector<QueryHit> hits;
  // Matches in the whole listing (before offset/limit).
  size_t total = 0;
  // The id to pass as `after` for the next page, 0 on the last page.
  NodeId next_after = kInvalidNodeId;
  // The offset of the next page (offset + hits.size()), or 0 on the last.
  size_t next_offset = 0;
  size_t limit = 0;
};

// A node and its neighbourhood.
struct NodeDetails {
  const Node* node = nullptr;
  const Node* parent = nullptr;
  std::vector<const Node*> children;  // at most limits.max_children
  size_t children_total = 0;
  std::vector<const Edge*> edges;  // at most limits.max_edges, key order
  size_t edges_total = 0;
};

class QueryEngine {
 public:
  // `graph` is the version to answer from; `version` is reported back.
  // With `index_cache_dir`, built embedding indexes are saved there, keyed
  // by a hash of the layer's ids and vectors and of the index options, and
  // loaded instead of built when the same embeddings come again (a restart,
  // or a later version that did not change them): ~1 s instead of ~25 s at
  // 1e5 x 512. A cache that cannot be read or written is only warned about.
  QueryEngine(std::shared_ptr<const SceneGraph> graph, uint64_t version, QueryLimits limits = {},
              EmbeddingIndexOptions index_options = {}, std::string index_cache_dir = "");
  ~QueryEngine();
  QueryEngine(const QueryEngine&) = delete;
  QueryEngine& operator=(const QueryEngine&) = delete;

  const SceneGraph& graph() const { return *graph_; }
  uint64_t version() const { return version_; }
  const QueryLimits& limits() const { return limits_; }

  // Builds the embedding indexes now instead of at the first embedding
  // search (which would otherwise wait for it: seconds at 1e5 vectors).
  void WarmUp() const;
  // True when embedding searches would not wait for an index build: the
  // map has no embedding model, or the indexes of both layers are built.
  bool IndexesReady() const;

  // --- Search --------------------------------------------------------------
  // Most similar first, at most k. Throws InputError for a request without
  // (or with both) text and embedding, a k out of range, an embedding of the
  // wrong dimension or model, or a map without embeddings; NotFoundError
  // for unknown nodes in filters.
  SearchResponse Search(const SearchRequest& request, const Deadline& deadline = {}) const;

  // --- Relational queries (objects and segments; `filter` narrows) ----------
  // Nodes within `radius_m` of the anchor, nearest first (at most
  // limits.max_page_size). The anchor node itself is not a result.
  std::vector<QueryHit> Within(const Anchor& anchor, double radius_m, const QueryFilter& filter,
                               SearchLayer layer = SearchLayer::kObject,
                               const Deadline& deadline = {}) const;
  // The k nodes nearest to the anchor, nearest first.
  std::vector<QueryHit> Nearest(const Anchor& anchor, size_t k, const QueryFilter& filter,
                                SearchLayer layer = SearchLayer::kObject,
                                const Deadline& deadline = {}) const;
  // Nodes on a road segment or at an intersection: joined to it by an
  // object_on_road edge (segments: their parent object is), or within
  // width/2 + margin of a road segment's centre line, or within radius +
  // margin of an intersection, in the ground plane. Sorted by that ground
  // distance. Throws NotFoundError / InputError when `road` is not a road
  // segment or intersection.
  std::vector<QueryHit> OnRoad(NodeId road, double margin_m, const QueryFilter& filter,
                               SearchLayer layer = SearchLayer::kObject,
                               const Deadline& deadline = {}) const;
  // Nodes labelled `label` (plus `filter`) within `distance_m` of some node
  // labelled `near_label`; each hit names the nearest such node (`related`)
  // and its distance. Nearest first.
  std::vector<QueryHit> ClassNear(const std::string& label, const std::string& near_label,
                                  double distance_m, const QueryFilter& filter,
                                  SearchLayer layer = SearchLayer::kObject,
                                  const Deadline& deadline = {}) const;
  // Nodes inside the corridor between two anchors: projecting onto the
  // segment from -> to (ground plane) between its ends, at most width/2
  // from it. Ordered from `from` to `to` (`along` in [0, 1]; `distance_m`
  // from the axis).
  std::vector<QueryHit> Between(const Anchor& from, const Anchor& to, double width_m,
                                const QueryFilter& filter, SearchLayer layer = SearchLayer::kObject,
                                const Deadline& deadline = {}) const;

  // --- Lookup and listing --------------------------------------------------
  // Throws NotFoundError for an unknown id.
  NodeDetails Lookup(NodeId id) const;
  ListResponse List(const ListRequest& request, const Deadline& deadline = {}) const;

  // The position of an anchor; throws NotFoundError for an unknown node and
  // InputError for a node without a position.
  Eigen::Vector3d Resolve(const Anchor& anchor, const std::string& what) const;
  // The session id a filter's session names; throws NotFoundError.
  NodeId ResolveSession(const std::string& session) const;
  // Label of a node ("" for types without one).
  static const std::string& LabelOf(const Node& node);

 private:
  // Builds the index of `layer`, or loads it from the cache (see the
  // constructor).
  std::unique_ptr<EmbeddingIndex> BuildOrLoadIndex(SearchLayer layer) const;

  struct LayerTable;
  struct ResolvedFilter;

  const LayerTable& Table(SearchLayer layer) const;
  // The layer's embedding index, built on first use. While another thread
  // builds it (the server's warm-up), waits at most until `deadline`, then
  // throws DeadlineExceededError ("still being built").
  const EmbeddingIndex& Index(SearchLayer layer, const Deadline& deadline = {}) const;
  ResolvedFilter ResolveFilter(const QueryFilter& filter) const;
  bool Matches(const Node& node, const Eigen::Vector3d* position,
               const ResolvedFilter& filter) const;
  SearchResponse SearchEmbedding(const SearchRequest& request, const ResolvedFilter& filter,
                                 const Deadline& deadline) const;
  SearchResponse SearchLabel(const SearchRequest& request, const ResolvedFilter& filter,
                             const Deadline& deadline) const;
  double GroundDistanceToRoad(const Node& road, const Eigen::Vector3d& position) const;
  void CheckDistance(double value, const std::string& what, bool allow_zero) const;

  std::shared_ptr<const SceneGraph> graph_;
  uint64_t version_ = 0;
  QueryLimits limits_;
  EmbeddingIndexOptions index_options_;
  std::string index_cache_dir_;
  std::array<std::unique_ptr<LayerTable>, 2> tables_;
  mutable std::mutex index_mutex_;
  mutable std::condition_variable index_cv_;
  mutable std::array<bool, 2> index_building_{};
  mutable std::array<std::unique_ptr<EmbeddingIndex>, 2> indexes_;
};

}  // namespace mcoo::query
