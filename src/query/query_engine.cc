#include "query/query_engine.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <sstream>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include <spdlog/spdlog.h>

#include "graph/util/hash.h"
#include "graph/util/string_util.h"
#include "query/text_match.h"

namespace mcoo::query {
namespace {

// Above this many filter candidates an embedding search asks the index for
// growing k instead of scoring every candidate exactly.
constexpr size_t kExactCandidateLimit = 4096;

std::string NormalizedLabel(std::string_view label) {
  std::string joined;
  for (const std::string& token : LabelTokens(label)) {
    if (!joined.empty()) joined += ' ';
    joined += token;
  }
  return joined;
}

double GroundDistanceToSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                               const Eigen::Vector2d& b) {
  const Eigen::Vector2d d = b - a;
  const double length2 = d.squaredNorm();
  const double t = length2 > 0.0 ? std::clamp((p - a).dot(d) / length2, 0.0, 1.0) : 0.0;
  return (p - (a + t * d)).norm();
}

NodeId SessionOf(const Node& node) {
  if (node.Is<ObjectAttributes>()) return node.As<ObjectAttributes>().session;
  if (node.Is<SegmentAttributes>()) return node.As<SegmentAttributes>().session;
  if (node.Is<KeyframeAttributes>()) return node.As<KeyframeAttributes>().session;
  return kInvalidNodeId;
}

std::string FormatNumber(double value) {
  std::ostringstream text;
  text << value;
  return text.str();
}

bool CloserFirst(const QueryHit& a, const QueryHit& b) {
  if (*a.distance_m != *b.distance_m) return *a.distance_m < *b.distance_m;
  return a.node->id < b.node->id;
}

}  // namespace

void QueryLimits::Check() const {
  const auto require = [](bool ok, const char* field, const std::string& rule) {
    if (!ok) ThrowInputError(std::string("QueryLimits.") + field, rule);
  };
  require(max_k >= 1, "max_k", "must be >= 1");
  require(max_page_size >= 1, "max_page_size", "must be >= 1");
  require(default_page_size >= 1 && default_page_size <= max_page_size, "default_page_size",
          "must be in [1, max_page_size]");
  require(max_distance_m > 0.0 && std::isfinite(max_distance_m), "max_distance_m",
          "must be finite and > 0");
  require(max_children >= 1, "max_children", "must be >= 1");
  require(max_edges >= 1, "max_edges", "must be >= 1");
}

std::string SearchLayerName(SearchLayer layer) {
  return layer == SearchLayer::kObject ? "object" : "segment";
}

SearchLayer ParseSearchLayer(const std::string& name, const std::string& what) {
  const std::string lower = ToLower(Trim(name));
  if (lower == "object" || lower == "objects") return SearchLayer::kObject;
  if (lower == "segment" || lower == "segments") return SearchLayer::kSegment;
  ThrowInputError(what, "unknown searchable layer '" + name + "' (expected object or segment)");
}

NodeType SearchLayerType(SearchLayer layer) {
  return layer == SearchLayer::kObject ? NodeType::kObject : NodeType::kSegment;
}

namespace {

// The detector's confidence in a node's label (ties in text search).
double LabelConfidence(const Node& node) {
  return node.Is<ObjectAttributes>() ? node.As<ObjectAttributes>().label_score
                                     : node.As<SegmentAttributes>().label_score;
}

}  // namespace

std::string SearchMethodName(SearchMethod method) {
  return method == SearchMethod::kEmbedding ? "embedding" : "label";
}

// The searchable nodes of one layer, flattened for fast scans.
struct QueryEngine::LayerTable {
  std::vector<const Node*> nodes;
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::string> labels;  // normalized (singular tokens)
  // Raw label -> row indices, so that text is scored once per distinct
  // label; each list in answer order (label confidence descending, then id),
  // so that a text search reads only the first k rows of each label.
  std::map<std::string, std::vector<size_t>> rows_by_label;
  // Raw label -> its LabelTokenSet, computed once per engine.
  std::map<std::string, std::vector<std::string>> label_tokens;
  // Road segments / intersections each row stands on (object_on_road edges;
  // for segments, those of their parent object).
  std::vector<std::vector<NodeId>> roads;
};

struct QueryEngine::ResolvedFilter {
  std::unordered_set<std::string> labels;
  NodeId session = kInvalidNodeId;
  bool has_near = false;
  Eigen::Vector3d near = Eigen::Vector3d::Zero();
  double radius_m = 0.0;
  std::optional<Box> box;
  const Node* road = nullptr;
  double road_margin_m = 0.0;
  std::optional<double> max_sigma_m;
  bool empty = true;
};

QueryEngine::QueryEngine(std::shared_ptr<const SceneGraph> graph, uint64_t version,
                         QueryLimits limits, EmbeddingIndexOptions index_options,
                         std::string index_cache_dir)
    : graph_(std::move(graph)),
      version_(version),
      limits_(limits),
      index_options_(index_options),
      index_cache_dir_(std::move(index_cache_dir)) {
  if (!graph_) ThrowInputError("QueryEngine", "no graph given");
  limits_.Check();
  index_options_.Check();
  for (const SearchLayer layer : {SearchLayer::kObject, SearchLayer::kSegment}) {
    auto table = std::make_unique<LayerTable>();
    for (const NodeId id : graph_->NodesOfType(SearchLayerType(layer))) {
      const Node& node = graph_->GetNode(id);
      const size_t row = table->nodes.size();
      table->nodes.push_back(&node);
      table->positions.push_back(node.Position().value_or(Eigen::Vector3d::Zero()));
      table->labels.push_back(NormalizedLabel(LabelOf(node)));
      table->rows_by_label[LabelOf(node)].push_back(row);
      std::vector<NodeId> roads;
      NodeId owner = id;
      if (layer == SearchLayer::kSegment) owner = graph_->Parent(id).value_or(kInvalidNodeId);
      if (owner != kInvalidNodeId) {
        for (const Edge* edge : graph_->EdgesOf(owner, EdgeType::kObjectOnRoad)) {
          if (edge->source == owner) roads.push_back(edge->target);
        }
      }
      table->roads.push_back(std::move(roads));
    }
    for (auto& [label, rows] : table->rows_by_label) {
      table->label_tokens.emplace(label, LabelTokenSet(label));
      std::sort(rows.begin(), rows.end(), [&](size_t a, size_t b) {
        const double ca = LabelConfidence(*table->nodes[a]);
        const double cb = LabelConfidence(*table->nodes[b]);
        if (ca != cb) return ca > cb;
        return table->nodes[a]->id < table->nodes[b]->id;
      });
    }
    tables_[static_cast<size_t>(layer)] = std::move(table);
  }
}

QueryEngine::~QueryEngine() = default;

const std::string& QueryEngine::LabelOf(const Node& node) {
  static const std::string kNone;
  if (node.Is<ObjectAttributes>()) return node.As<ObjectAttributes>().label;
  if (node.Is<SegmentAttributes>()) return node.As<SegmentAttributes>().label;
  if (node.Is<RoadSegmentAttributes>()) return node.As<RoadSegmentAttributes>().name;
  if (node.Is<IntersectionAttributes>()) return node.As<IntersectionAttributes>().name;
  if (node.Is<SessionAttributes>()) return node.As<SessionAttributes>().name;
  if (node.Is<EnvironmentAttributes>()) return node.As<EnvironmentAttributes>().name;
  return kNone;
}

const QueryEngine::LayerTable& QueryEngine::Table(SearchLayer layer) const {
  return *tables_[static_cast<size_t>(layer)];
}

const EmbeddingIndex& QueryEngine::Index(SearchLayer layer, const Deadline& deadline) const {
  const auto slot = static_cast<size_t>(layer);
  std::unique_lock<std::mutex> lock(index_mutex_);
  while (!indexes_[slot] && index_building_[slot]) {
    if (!deadline.at()) {
      index_cv_.wait(lock);
    } else if (index_cv_.wait_until(lock, *deadline.at()) == std::cv_status::timeout &&
               !indexes_[slot]) {
      throw DeadlineExceededError("search: the embedding index of map version " +
                                  std::to_string(version_) +
                                  " is still being built (seconds at 1e5 vectors); retry shortly");
    }
  }
  if (indexes_[slot]) return *indexes_[slot];
  // Build it here, unlocked (other layers and label searches go on).
  index_building_[slot] = true;
  lock.unlock();
  std::unique_ptr<EmbeddingIndex> built;
  try {
    built = BuildOrLoadIndex(layer);
  } catch (...) {
    lock.lock();
    index_building_[slot] = false;
    index_cv_.notify_all();  // a waiter retries the build and reports its error
    throw;
  }
  lock.lock();
  indexes_[slot] = std::move(built);
  index_building_[slot] = false;
  index_cv_.notify_all();
  return *indexes_[slot];
}

std::unique_ptr<EmbeddingIndex> QueryEngine::BuildOrLoadIndex(SearchLayer layer) const {
  const NodeType type = SearchLayerType(layer);
  if (index_cache_dir_.empty() || !graph_->embedding_model()) {
    return std::make_unique<EmbeddingIndex>(
        EmbeddingIndex::FromGraph(*graph_, index_options_, {type}));
  }
  // The key: the model, the options that shape the index, and every (id,
  // vector) of the layer in id order.
  const EmbeddingModel& model = *graph_->embedding_model();
  uint64_t hash = kHashSeed;
  hash = HashBytes(hash, model.name.data(), model.name.size());
  const int32_t shape[] = {model.dimension,
                           static_cast<int32_t>(index_options_.algorithm),
                           index_options_.kmeans_branching,
                           index_options_.kmeans_iterations,
                           index_options_.kdtree_trees,
                           index_options_.hnsw_m,
                           index_options_.hnsw_ef_construction,
                           index_options_.hnsw_int8 ? 1 : 0,
                           static_cast<int32_t>(index_options_.exact_below)};
  hash = HashBytes(hash, shape, sizeof(shape));
  size_t count = 0;
  for (const auto& [id, node] : graph_->nodes()) {
    if (node.embedding.empty() || node.type() != type) continue;
    hash = HashBytes(hash, &id, sizeof(id));
    hash = HashBytes(hash, node.embedding.data(), node.embedding.size() * sizeof(float));
    ++count;
  }
  const std::string prefix = SearchLayerName(layer) + "-";
  char name[64];
  std::snprintf(name, sizeof(name), "%s%016llx.idx", prefix.c_str(),
                static_cast<unsigned long long>(hash));
  const std::filesystem::path path = std::filesystem::path(index_cache_dir_) / name;
  std::error_code error;
  if (std::filesystem::exists(path, error)) {
    try {
      auto loaded = std::make_unique<EmbeddingIndex>(EmbeddingIndex::Load(path.string()));
      if (loaded->size() == count && loaded->model() == model) return loaded;
      spdlog::warn("embedding index cache {}: not this layer's index; rebuilding", path.string());
    } catch (const std::exception& e) {
      spdlog::warn("embedding index cache {}: {}; rebuilding", path.string(), e.what());
    }
  }
  auto built =
      std::make_unique<EmbeddingIndex>(EmbeddingIndex::FromGraph(*graph_, index_options_, {type}));
  try {
    std::filesystem::create_directories(index_cache_dir_);
    // One index per layer: drop those of earlier embeddings (hundreds of MB
    // each at 1e5 vectors).
    for (const auto& entry : std::filesystem::directory_iterator(index_cache_dir_)) {
      const std::string file = entry.path().filename().string();
      // The layer's other vector files and their .flann / .hnsw companions.
      if (file.rfind(prefix, 0) == 0 && file.rfind(path.filename().string(), 0) != 0) {
        std::filesystem::remove(entry.path(), error);
      }
    }
    built->Save(path.string(), version_);
  } catch (const std::exception& e) {
    spdlog::warn("embedding index cache {}: cannot save ({})", index_cache_dir_, e.what());
  }
  return built;
}

bool QueryEngine::IndexesReady() const {
  if (!graph_->embedding_model()) return true;
  std::lock_guard<std::mutex> lock(index_mutex_);
  return indexes_[0] != nullptr && indexes_[1] != nullptr;
}

void QueryEngine::WarmUp() const {
  if (!graph_->embedding_model()) return;
  for (const SearchLayer layer : {SearchLayer::kObject, SearchLayer::kSegment}) Index(layer);
}

Eigen::Vector3d QueryEngine::Resolve(const Anchor& anchor, const std::string& what) const {
  if (anchor.point) {
    if (!anchor.point->allFinite()) ThrowInputError(what, "the point is not finite");
    return *anchor.point;
  }
  const Node* node = graph_->FindNode(anchor.node);
  if (node == nullptr) {
    throw NotFoundError(
        InputMessage(what, "no node " + std::to_string(anchor.node) + " in this map version"));
  }
  const std::optional<Eigen::Vector3d> position = node->Position();
  if (!position) {
    ThrowInputError(what, "node " + std::to_string(anchor.node) + " (" +
                              NodeTypeName(node->type()) + ") has no position");
  }
  return *position;
}

NodeId QueryEngine::ResolveSession(const std::string& session) const {
  const std::vector<NodeId> sessions = graph_->NodesOfType(NodeType::kSession);
  for (const NodeId id : sessions) {
    if (graph_->GetNode(id).As<SessionAttributes>().name == session) return id;
  }
  if (const std::optional<long long> id = ParseInt(session); id && *id > 0) {
    const Node* node = graph_->FindNode(static_cast<NodeId>(*id));
    if (node != nullptr && node->Is<SessionAttributes>()) return node->id;
  }
  std::string names;
  for (const NodeId id : sessions) {
    names += (names.empty() ? "" : ", ") + graph_->GetNode(id).As<SessionAttributes>().name;
  }
  throw NotFoundError(InputMessage("session", "no session '" + session + "' (sessions: " +
                                                  (names.empty() ? "none" : names) + ")"));
}

void QueryEngine::CheckDistance(double value, const std::string& what, bool allow_zero) const {
  if (!std::isfinite(value) || value < 0.0 || (!allow_zero && value == 0.0) ||
      value > limits_.max_distance_m) {
    ThrowInputError(what, "must be a distance in " + std::string(allow_zero ? "[0, " : "(0, ") +
                              FormatNumber(limits_.max_distance_m) + "] metres");
  }
}

QueryEngine::ResolvedFilter QueryEngine::ResolveFilter(const QueryFilter& filter) const {
  ResolvedFilter resolved;
  for (const std::string& label : filter.labels) {
    resolved.labels.insert(NormalizedLabel(label));
  }
  if (!filter.session.empty()) resolved.session = ResolveSession(filter.session);
  if (filter.near) {
    CheckDistance(filter.radius_m, "radius", true);
    resolved.has_near = true;
    resolved.near = Resolve(*filter.near, "near");
    resolved.radius_m = filter.radius_m;
  }
  if (filter.box) {
    if (!filter.box->min.allFinite() || !filter.box->max.allFinite() ||
        (filter.box->min.array() > filter.box->max.array()).any()) {
      ThrowInputError("box", "needs finite min <= max on every axis");
    }
    resolved.box = filter.box;
  }
  if (filter.road != kInvalidNodeId) {
    const Node* road = graph_->FindNode(filter.road);
    if (road == nullptr) {
      throw NotFoundError(
          InputMessage("road", "no node " + std::to_string(filter.road) + " in this map version"));
    }
    if (!road->Is<RoadSegmentAttributes>() && !road->Is<IntersectionAttributes>()) {
      ThrowInputError("road", "node " + std::to_string(filter.road) + " is a " +
                                  NodeTypeName(road->type()) +
                                  ", not a road_segment or intersection");
    }
    CheckDistance(filter.road_margin_m, "road_margin", true);
    resolved.road = road;
    resolved.road_margin_m = filter.road_margin_m;
  }
  if (filter.max_sigma_m) {
    CheckDistance(*filter.max_sigma_m, "max_sigma", true);
    resolved.max_sigma_m = filter.max_sigma_m;
  }
  resolved.empty = resolved.labels.empty() && resolved.session == kInvalidNodeId &&
                   !resolved.has_near && !resolved.box && resolved.road == nullptr &&
                   !resolved.max_sigma_m;
  return resolved;
}

double QueryEngine::GroundDistanceToRoad(const Node& road, const Eigen::Vector3d& position) const {
  const Eigen::Vector2d p = position.head<2>();
  if (road.Is<IntersectionAttributes>()) {
    return (p - road.As<IntersectionAttributes>().position.head<2>()).norm();
  }
  const std::vector<Eigen::Vector3d>& line = road.As<RoadSegmentAttributes>().centerline;
  if (line.size() == 1) return (p - line.front().head<2>()).norm();
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i + 1 < line.size(); ++i) {
    best = std::min(best, GroundDistanceToSegment(p, line[i].head<2>(), line[i + 1].head<2>()));
  }
  return best;
}

namespace {

// Half the road's extent across: half the width, or an intersection's radius.
double RoadReach(const Node& road) {
  return road.Is<IntersectionAttributes>() ? road.As<IntersectionAttributes>().radius_m
                                           : 0.5 * road.As<RoadSegmentAttributes>().width_m;
}

}  // namespace

bool QueryEngine::Matches(const Node& node, const Eigen::Vector3d* position,
                          const ResolvedFilter& filter) const {
  if (filter.empty) return true;
  if (!filter.labels.empty() && filter.labels.count(NormalizedLabel(LabelOf(node))) == 0) {
    return false;
  }
  if (filter.session != kInvalidNodeId && SessionOf(node) != filter.session) return false;
  if (filter.max_sigma_m) {
    const auto sigma =
        node.metadata.is_object() ? node.metadata.find("centre_sigma_m") : node.metadata.end();
    if (sigma == node.metadata.end() || !sigma->is_number() ||
        !(sigma->get<double>() <= *filter.max_sigma_m)) {
      return false;
    }
  }
  std::optional<Eigen::Vector3d> own_position;
  if (filter.has_near || filter.box || filter.road != nullptr) {
    if (position == nullptr) {
      own_position = node.Position();
      if (!own_position) return false;
      position = &*own_position;
    }
  }
  if (filter.has_near && (*position - filter.near).norm() > filter.radius_m) return false;
  if (filter.box && !filter.box->Contains(*position)) return false;
  if (filter.road != nullptr) {
    bool on_road = GroundDistanceToRoad(*filter.road, *position) <=
                   RoadReach(*filter.road) + filter.road_margin_m;
    if (!on_road) {
      // A joining edge (of the node, or for a segment of its parent object).
      NodeId owner = node.id;
      if (node.Is<SegmentAttributes>()) owner = graph_->Parent(node.id).value_or(kInvalidNodeId);
      on_road = owner != kInvalidNodeId &&
                graph_->FindEdge({owner, filter.road->id, EdgeType::kObjectOnRoad}) != nullptr;
    }
    if (!on_road) return false;
  }
  return true;
}

SearchResponse QueryEngine::Search(const SearchRequest& request, const Deadline& deadline) const {
  const bool has_text = !Trim(request.text).empty();
  const bool has_embedding = !request.embedding.empty();
  if (has_text == has_embedding) {
    ThrowInputError("search", has_text ? "give text or an embedding, not both"
                                       : "give a text or an embedding to search for");
  }
  if (request.k < 1 || request.k > limits_.max_k) {
    ThrowInputError("k", "must be in [1, " + std::to_string(limits_.max_k) + "], got " +
                             std::to_string(request.k));
  }
  if (!std::isfinite(request.min_score)) ThrowInputError("min_score", "must be finite");
  const ResolvedFilter filter = ResolveFilter(request.filter);
  return has_embedding ? SearchEmbedding(request, filter, deadline)
                       : SearchLabel(request, filter, deadline);
}

SearchResponse QueryEngine::SearchEmbedding(const SearchRequest& request,
                                            const ResolvedFilter& filter,
                                            const Deadline& deadline) const {
  DeadlineTicker tick(deadline, "search");
  const std::optional<EmbeddingModel>& model = graph_->embedding_model();
  if (!model) ThrowInputError("embedding", "this map has no embeddings (no embedding model)");
  if (request.model && *request.model != model->name) {
    ThrowInputError("model", "the query embedding comes from '" + *request.model +
                                 "' but this map's vectors come from " + model->ToString());
  }
  if (static_cast<int>(request.embedding.size()) != model->dimension) {
    ThrowInputError("embedding", "has " + std::to_string(request.embedding.size()) +
                                     " values, but this map's model " + model->ToString() +
                                     " needs " + std::to_string(model->dimension));
  }
  std::vector<float> query = request.embedding;
  NormalizeEmbedding(&query, *model, "embedding");

  SearchResponse response;
  response.method = SearchMethod::kEmbedding;
  const LayerTable& table = Table(request.layer);
  const auto accept = [&](const Node& node, double score) {
    if (score < request.min_score) return;
    QueryHit hit;
    hit.node = &node;
    hit.score = score;
    response.hits.push_back(hit);
  };

  // A restrictive filter: score its candidates exactly (cheaper and exact).
  std::vector<size_t> candidates;
  bool exact = false;
  if (!filter.empty) {
    for (size_t row = 0; row < table.nodes.size(); ++row) {
      tick();
      if (!table.nodes[row]->embedding.empty() &&
          Matches(*table.nodes[row], &table.positions[row], filter)) {
        candidates.push_back(row);
      }
    }
    exact = candidates.size() <= kExactCandidateLimit;
  }
  if (exact) {
    for (const size_t row : candidates) {
      const std::vector<float>& vector = table.nodes[row]->embedding;
      double dot = 0.0;
      for (size_t i = 0; i < vector.size(); ++i) dot += double{vector[i]} * query[i];
      accept(*table.nodes[row], dot);
    }
    std::sort(response.hits.begin(), response.hits.end(), [](const QueryHit& a, const QueryHit& b) {
      if (*a.score != *b.score) return *a.score > *b.score;
      return a.node->id < b.node->id;
    });
    if (response.hits.size() > request.k) response.hits.resize(request.k);
    return response;
  }

  const EmbeddingIndex& index = Index(request.layer, deadline);
  if (index.size() == 0) return response;
  // Ask for more than k while the filter throws results away, doubling until
  // k pass or the whole index was returned.
  size_t ask = filter.empty ? request.k : std::min(index.size(), request.k * 4);
  while (true) {
    response.hits.clear();
    const std::vector<EmbeddingHit> hits = index.Search(query, std::min(ask, index.size()));
    for (const EmbeddingHit& hit : hits) {
      tick();
      const Node* node = graph_->FindNode(hit.id);
      if (node == nullptr || !Matches(*node, nullptr, filter)) continue;
      accept(*node, hit.score);
      if (response.hits.size() == request.k) break;
    }
    const bool scores_exhausted = !hits.empty() && hits.back().score < request.min_score;
    if (response.hits.size() >= request.k || ask >= index.size() || scores_exhausted) break;
    ask = std::min(index.size(), ask * 2);
  }
  return response;
}

SearchResponse QueryEngine::SearchLabel(const SearchRequest& request, const ResolvedFilter& filter,
                                        const Deadline& deadline) const {
  DeadlineTicker tick(deadline, "search");
  SearchResponse response;
  response.method = SearchMethod::kLabel;
  const LayerTable& table = Table(request.layer);
  // Matching labels, best score first. Results rank by (score, label
  // confidence, id): labels of one score form a group whose rows merge by
  // (confidence, id); each label's rows are stored in that order, so the
  // first `need` passing rows of each label of a group hold the group's top.
  std::vector<std::pair<double, const std::vector<size_t>*>> matching;
  const LabelMatcher matcher(request.text);
  for (const auto& [label, rows] : table.rows_by_label) {
    tick();
    const double score = matcher.Score(table.label_tokens.at(label));
    if (score > 0.0 && score >= request.min_score) matching.emplace_back(score, &rows);
  }
  std::stable_sort(matching.begin(), matching.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  const auto better = [](const QueryHit& a, const QueryHit& b) {
    const double ca = LabelConfidence(*a.node);
    const double cb = LabelConfidence(*b.node);
    if (ca != cb) return ca > cb;
    return a.node->id < b.node->id;
  };
  for (size_t group = 0; group < matching.size() && response.hits.size() < request.k;) {
    size_t group_end = group;
    while (group_end < matching.size() && matching[group_end].first == matching[group].first) {
      ++group_end;
    }
    const size_t need = request.k - response.hits.size();
    std::vector<QueryHit> hits;
    for (size_t m = group; m < group_end; ++m) {
      size_t taken = 0;
      for (const size_t row : *matching[m].second) {
        if (taken == need) break;
        tick();
        if (!Matches(*table.nodes[row], &table.positions[row], filter)) continue;
        QueryHit hit;
        hit.node = table.nodes[row];
        hit.score = matching[m].first;
        hits.push_back(hit);
        ++taken;
      }
    }
    if (group_end - group > 1) std::sort(hits.begin(), hits.end(), better);
    if (hits.size() > need) hits.resize(need);
    response.hits.insert(response.hits.end(), hits.begin(), hits.end());
    group = group_end;
  }
  return response;
}

std::vector<QueryHit> QueryEngine::Within(const Anchor& anchor, double radius_m,
                                          const QueryFilter& filter, SearchLayer layer,
                                          const Deadline& deadline) const {
  DeadlineTicker tick(deadline, "within");
  CheckDistance(radius_m, "radius", true);
  const Eigen::Vector3d centre = Resolve(anchor, "anchor");
  const ResolvedFilter resolved = ResolveFilter(filter);
  const LayerTable& table = Table(layer);
  std::vector<QueryHit> hits;
  for (size_t row = 0; row < table.nodes.size(); ++row) {
    tick();
    if (table.nodes[row]->id == anchor.node) continue;
    const double distance = (table.positions[row] - centre).norm();
    if (distance > radius_m || !Matches(*table.nodes[row], &table.positions[row], resolved)) {
      continue;
    }
    QueryHit hit;
    hit.node = table.nodes[row];
    hit.distance_m = distance;
    hits.push_back(hit);
  }
  std::sort(hits.begin(), hits.end(), CloserFirst);
  if (hits.size() > limits_.max_page_size) hits.resize(limits_.max_page_size);
  return hits;
}

std::vector<QueryHit> QueryEngine::Nearest(const Anchor& anchor, size_t k,
                                           const QueryFilter& filter, SearchLayer layer,
                                           const Deadline& deadline) const {
  DeadlineTicker tick(deadline, "nearest");
  if (k < 1 || k > limits_.max_k) {
    ThrowInputError(
        "k", "must be in [1, " + std::to_string(limits_.max_k) + "], got " + std::to_string(k));
  }
  const Eigen::Vector3d centre = Resolve(anchor, "anchor");
  const ResolvedFilter resolved = ResolveFilter(filter);
  const LayerTable& table = Table(layer);
  // (squared distance, id, row): sorted as (distance, id) without touching
  // the nodes, then only the k kept become hits.
  struct Candidate {
    double distance2;
    NodeId id;
    size_t row;
    bool operator<(const Candidate& other) const {
      return distance2 != other.distance2 ? distance2 < other.distance2 : id < other.id;
    }
  };
  std::vector<Candidate> candidates;
  candidates.reserve(table.nodes.size());
  for (size_t row = 0; row < table.nodes.size(); ++row) {
    tick();
    const NodeId id = table.nodes[row]->id;
    if (id == anchor.node || !Matches(*table.nodes[row], &table.positions[row], resolved)) {
      continue;
    }
    candidates.push_back({(table.positions[row] - centre).squaredNorm(), id, row});
  }
  const size_t keep = std::min(k, candidates.size());
  std::partial_sort(candidates.begin(), candidates.begin() + static_cast<long>(keep),
                    candidates.end());
  std::vector<QueryHit> hits;
  for (size_t i = 0; i < keep; ++i) {
    QueryHit hit;
    hit.node = table.nodes[candidates[i].row];
    hit.distance_m = std::sqrt(candidates[i].distance2);
    hits.push_back(hit);
  }
  return hits;
}

std::vector<QueryHit> QueryEngine::OnRoad(NodeId road_id, double margin_m,
                                          const QueryFilter& filter, SearchLayer layer,
                                          const Deadline& deadline) const {
  DeadlineTicker tick(deadline, "on_road");
  QueryFilter with_road = filter;
  with_road.road = road_id;
  with_road.road_margin_m = margin_m;
  const ResolvedFilter resolved = ResolveFilter(with_road);
  const LayerTable& table = Table(layer);
  std::vector<QueryHit> hits;
  for (size_t row = 0; row < table.nodes.size(); ++row) {
    tick();
    if (!Matches(*table.nodes[row], &table.positions[row], resolved)) continue;
    QueryHit hit;
    hit.node = table.nodes[row];
    hit.distance_m = GroundDistanceToRoad(*resolved.road, table.positions[row]);
    hits.push_back(hit);
  }
  std::sort(hits.begin(), hits.end(), CloserFirst);
  if (hits.size() > limits_.max_page_size) hits.resize(limits_.max_page_size);
  return hits;
}

std::vector<QueryHit> QueryEngine::ClassNear(const std::string& label,
                                             const std::string& near_label, double distance_m,
                                             const QueryFilter& filter, SearchLayer layer,
                                             const Deadline& deadline) const {
  DeadlineTicker tick(deadline, "class_near");
  if (Trim(label).empty()) ThrowInputError("label", "must name a class");
  if (Trim(near_label).empty()) ThrowInputError("near_label", "must name a class");
  CheckDistance(distance_m, "distance", false);
  QueryFilter with_label = filter;
  with_label.labels = {label};
  const ResolvedFilter resolved = ResolveFilter(with_label);
  const std::string other = NormalizedLabel(near_label);
  const LayerTable& table = Table(layer);

  // Bucket the other class on a grid of cell size distance_m: a neighbour
  // within distance_m lies in one of the 27 cells around a node's cell.
  struct CellHash {
    size_t operator()(const Eigen::Vector3i& c) const {
      return static_cast<size_t>(c.x()) * 73856093u ^ static_cast<size_t>(c.y()) * 19349663u ^
             static_cast<size_t>(c.z()) * 83492791u;
    }
  };
  struct CellEqual {
    bool operator()(const Eigen::Vector3i& a, const Eigen::Vector3i& b) const { return a == b; }
  };
  const auto cell_of = [&](const Eigen::Vector3d& p) {
    return Eigen::Vector3i((p / distance_m).array().floor().cast<int>());
  };
  std::unordered_map<Eigen::Vector3i, std::vector<size_t>, CellHash, CellEqual> grid;
  for (size_t row = 0; row < table.nodes.size(); ++row) {
    if (table.labels[row] == other) grid[cell_of(table.positions[row])].push_back(row);
  }
  std::vector<QueryHit> hits;
  for (size_t row = 0; row < table.nodes.size(); ++row) {
    if (!Matches(*table.nodes[row], &table.positions[row], resolved)) continue;
    const Eigen::Vector3i cell = cell_of(table.positions[row]);
    double best = std::numeric_limits<double>::infinity();
    NodeId best_id = kInvalidNodeId;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto found = grid.find(cell + Eigen::Vector3i(dx, dy, dz));
          if (found == grid.end()) continue;
          for (const size_t other_row : found->second) {
            tick();
            if (other_row == row) continue;
            const double d = (table.positions[other_row] - table.positions[row]).norm();
            const NodeId id = table.nodes[other_row]->id;
            if (d < best || (d == best && id < best_id)) {
              best = d;
              best_id = id;
            }
          }
        }
      }
    }
    if (best_id == kInvalidNodeId || best > distance_m) continue;
    QueryHit hit;
    hit.node = table.nodes[row];
    hit.distance_m = best;
    hit.related = best_id;
    hits.push_back(hit);
  }
  std::sort(hits.begin(), hits.end(), CloserFirst);
  if (hits.size() > limits_.max_page_size) hits.resize(limits_.max_page_size);
  return hits;
}

std::vector<QueryHit> QueryEngine::Between(const Anchor& from, const Anchor& to, double width_m,
                                           const QueryFilter& filter, SearchLayer layer,
                                           const Deadline& deadline) const {
  DeadlineTicker tick(deadline, "between");
  CheckDistance(width_m, "width", false);
  const Eigen::Vector2d a = Resolve(from, "from").head<2>();
  const Eigen::Vector2d b = Resolve(to, "to").head<2>();
  const Eigen::Vector2d axis = b - a;
  const double length2 = axis.squaredNorm();
  if (!(length2 > 1e-12)) ThrowInputError("between", "'from' and 'to' are the same place");
  const ResolvedFilter resolved = ResolveFilter(filter);
  const LayerTable& table = Table(layer);
  std::vector<QueryHit> hits;
  for (size_t row = 0; row < table.nodes.size(); ++row) {
    tick();
    const NodeId id = table.nodes[row]->id;
    if (id == from.node || id == to.node) continue;
    const Eigen::Vector2d p = table.positions[row].head<2>();
    const double t = (p - a).dot(axis) / length2;
    if (t < 0.0 || t > 1.0) continue;
    const double offset = (p - (a + t * axis)).norm();
    if (offset > 0.5 * width_m || !Matches(*table.nodes[row], &table.positions[row], resolved)) {
      continue;
    }
    QueryHit hit;
    hit.node = table.nodes[row];
    hit.distance_m = offset;
    hit.along = t;
    hits.push_back(hit);
  }
  std::sort(hits.begin(), hits.end(), [](const QueryHit& x, const QueryHit& y) {
    if (*x.along != *y.along) return *x.along < *y.along;
    return x.node->id < y.node->id;
  });
  if (hits.size() > limits_.max_page_size) hits.resize(limits_.max_page_size);
  return hits;
}

NodeDetails QueryEngine::Lookup(NodeId id) const {
  const Node* node = graph_->FindNode(id);
  if (node == nullptr) {
    throw NotFoundError(InputMessage("node " + std::to_string(id),
                                     "not in map version " + std::to_string(version_)));
  }
  NodeDetails details;
  details.node = node;
  if (const std::optional<NodeId> parent = graph_->Parent(id)) {
    details.parent = graph_->FindNode(*parent);
  }
  const std::vector<NodeId> children = graph_->Children(id);
  details.children_total = children.size();
  for (size_t i = 0; i < children.size() && i < limits_.max_children; ++i) {
    details.children.push_back(&graph_->GetNode(children[i]));
  }
  details.edges = graph_->EdgesOf(id);
  details.edges_total = details.edges.size();
  if (details.edges.size() > limits_.max_edges) details.edges.resize(limits_.max_edges);
  return details;
}

ListResponse QueryEngine::List(const ListRequest& request, const Deadline& deadline) const {
  DeadlineTicker tick(deadline, "nodes");
  const size_t limit = request.limit == 0 ? limits_.default_page_size : request.limit;
  if (limit > limits_.max_page_size) {
    ThrowInputError("limit", "must be in [1, " + std::to_string(limits_.max_page_size) + "], got " +
                                 std::to_string(limit));
  }
  if (request.type && request.layer && LayerOf(*request.type) != *request.layer) {
    ThrowInputError("type", NodeTypeName(*request.type) + " nodes are not in the " +
                                LayerName(*request.layer) + " layer");
  }
  const ResolvedFilter filter = ResolveFilter(request.filter);
  ListResponse response;
  response.limit = limit;
  size_t skipped = 0;
  bool more = false;
  // Takes a match (in id order) into the page; false once the page is full
  // and one more match proved that another page follows.
  const auto take = [&](const Node& node) {
    if (node.id <= request.after) return true;
    if (skipped < request.offset) {
      ++skipped;
      return true;
    }
    if (response.hits.size() < limit) {
      QueryHit hit;
      hit.node = &node;
      response.hits.push_back(hit);
      return true;
    }
    more = true;
    return false;
  };
  const std::optional<SearchLayer> searchable =
      request.type == NodeType::kObject || (!request.type && request.layer == Layer::kObject)
          ? std::optional<SearchLayer>(SearchLayer::kObject)
      : request.type == NodeType::kSegment ? std::optional<SearchLayer>(SearchLayer::kSegment)
                                           : std::nullopt;
  if (searchable) {
    // Objects or segments: scan the flat table (rows in id order) with its
    // cached positions; the total needs every row checked.
    const LayerTable& table = Table(*searchable);
    if (filter.empty) {
      // Every row matches: the total is the table size and the page starts
      // at the first id after the cursor (rows are in id order).
      response.total = table.nodes.size();
      auto row = std::upper_bound(table.nodes.begin(), table.nodes.end(), request.after,
                                  [](NodeId after, const Node* node) { return after < node->id; });
      row += static_cast<long>(
          std::min<size_t>(request.offset, static_cast<size_t>(table.nodes.end() - row)));
      skipped = request.offset;
      for (; row != table.nodes.end() && take(**row); ++row) tick();
    } else {
      for (size_t row = 0; row < table.nodes.size(); ++row) {
        tick();
        if (!Matches(*table.nodes[row], &table.positions[row], filter)) continue;
        ++response.total;
        if (!more) take(*table.nodes[row]);
      }
    }
  } else if (filter.empty) {
    // Counts come from the graph's per-type tallies; the scan stops at the
    // end of the page.
    for (int t = 0; t < kNumNodeTypes; ++t) {
      const NodeType type = NodeTypeFromIndex(t);
      if ((request.type && type != *request.type) ||
          (request.layer && LayerOf(type) != *request.layer)) {
        continue;
      }
      response.total += graph_->CountOfType(type);
    }
    for (auto it = graph_->nodes().upper_bound(request.after); it != graph_->nodes().end(); ++it) {
      const Node& node = it->second;
      if (request.type && node.type() != *request.type) continue;
      if (request.layer && node.layer() != *request.layer) continue;
      if (!take(node)) break;
    }
  } else {
    for (const auto& [id, node] : graph_->nodes()) {
      tick();
      if (request.type && node.type() != *request.type) continue;
      if (request.layer && node.layer() != *request.layer) continue;
      if (!Matches(node, nullptr, filter)) continue;
      ++response.total;
      if (!more) take(node);
    }
  }
  if (more) {
    response.next_after = response.hits.back().node->id;
    response.next_offset = request.offset + response.hits.size();
  }
  return response;
}

}  // namespace mcoo::query
