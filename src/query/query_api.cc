#include "query/query_api.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <utility>
#include <vector>

#include "graph/scene/graph_summary.h"
#include "graph/scene/node_json.h"
#include "graph/util/string_util.h"

namespace mcoo::query {
namespace {

using nlohmann::json;

std::string Join(const std::string& parent, const std::string& key) {
  return parent.empty() ? key : parent + "." + key;
}

// Throws unless `value` is an object whose keys are all in `allowed`.
void CheckObject(const json& value, const std::set<std::string>& allowed, const std::string& what) {
  if (!value.is_object()) ThrowInputError(what.empty() ? "body" : what, "must be a JSON object");
  for (const auto& item : value.items()) {
    if (allowed.count(item.key()) == 0) {
      std::string names;
      for (const std::string& name : allowed) names += (names.empty() ? "" : ", ") + name;
      ThrowInputError(Join(what, item.key()), "unknown field (expected one of: " + names + ")");
    }
  }
}

const json* Find(const json& object, const std::string& key) {
  const auto found = object.find(key);
  return found == object.end() || found->is_null() ? nullptr : &*found;
}

double NumberValue(const json& value, const std::string& what) {
  if (!value.is_number()) ThrowInputError(what, "must be a number, got " + value.dump());
  const double number = value.get<double>();
  if (!std::isfinite(number)) ThrowInputError(what, "must be finite");
  return number;
}

size_t CountValue(const json& value, const std::string& what) {
  if (value.is_number_unsigned()) return value.get<size_t>();
  if (value.is_number_integer()) {
    ThrowInputError(what, "must be >= 0, got " + value.dump());
  }
  ThrowInputError(what, "must be a non-negative integer, got " + value.dump());
}

std::string StringValue(const json& value, const std::string& what) {
  if (!value.is_string()) ThrowInputError(what, "must be a string, got " + value.dump());
  return value.get<std::string>();
}

NodeId IdValue(const json& value, const std::string& what) {
  if (value.is_string()) return ParseNodeId(value.get<std::string>(), what);
  if (value.is_number_unsigned()) {
    const auto id = value.get<uint64_t>();
    if (id >= 1 && id <= kMaxNodeId) return id;
  }
  ThrowInputError(what, "must be a node id (an integer in [1, 2^53)), got " + value.dump());
}

Eigen::Vector3d PointValue(const json& value, const std::string& what) {
  if (!value.is_array() || value.size() != 3) {
    ThrowInputError(what, "must be an array of 3 numbers [x, y, z], got " + value.dump());
  }
  Eigen::Vector3d point;
  for (int i = 0; i < 3; ++i) {
    point[i] = NumberValue(value[static_cast<size_t>(i)], what + "[" + std::to_string(i) + "]");
  }
  return point;
}

std::string RelationKey(std::string name) {
  name = ToLower(Trim(name));
  std::replace(name.begin(), name.end(), '-', '_');
  return name;
}

Box BoxValue(const json& value, const std::string& what) {
  Box box;
  if (value.is_array() && value.size() == 6) {
    for (int i = 0; i < 3; ++i) {
      box.min[i] = NumberValue(value[static_cast<size_t>(i)], what);
      box.max[i] = NumberValue(value[static_cast<size_t>(i + 3)], what);
    }
  } else if (value.is_object()) {
    CheckObject(value, {"min", "max"}, what);
    const json* min = Find(value, "min");
    const json* max = Find(value, "max");
    if (min == nullptr || max == nullptr) ThrowInputError(what, "needs both min and max");
    box.min = PointValue(*min, what + ".min");
    box.max = PointValue(*max, what + ".max");
  } else {
    ThrowInputError(what,
                    "must be {\"min\":[x,y,z],\"max\":[x,y,z]} or 6 numbers, got " + value.dump());
  }
  if ((box.min.array() > box.max.array()).any()) ThrowInputError(what, "min must be <= max");
  return box;
}

SearchLayer LayerField(const json& body, const std::string& what) {
  const json* layer = Find(body, "layer");
  return layer == nullptr ? SearchLayer::kObject
                          : ParseSearchLayer(StringValue(*layer, what), what);
}

QueryFilter FilterField(const json& body) {
  const json* filters = Find(body, "filters");
  return filters == nullptr ? QueryFilter{} : ParseFilter(*filters, "filters");
}

json HitsToJson(const std::vector<QueryHit>& hits) {
  json results = json::array();
  for (const QueryHit& hit : hits) results.push_back(HitToJson(hit));
  return results;
}

// Parameter helpers: one value per name (the last wins is surprising; a
// repeated scalar is refused).
const std::string* Param(const QueryParams& params, const std::string& name) {
  const auto range = params.equal_range(name);
  if (range.first == range.second) return nullptr;
  if (std::next(range.first) != range.second && name != "label") {
    ThrowInputError(name, "given more than once");
  }
  return &range.first->second;
}

double NumberParam(const std::string& text, const std::string& name) {
  const std::optional<double> value = ParseDouble(text);
  if (!value) ThrowInputError(name, "must be a number, got '" + text + "'");
  return *value;
}

size_t CountParam(const std::string& text, const std::string& name) {
  const std::optional<long long> value = ParseInt(text);
  if (!value || *value < 0) {
    ThrowInputError(name, "must be a non-negative integer, got '" + text + "'");
  }
  return static_cast<size_t>(*value);
}

bool BoolParam(const std::string& text, const std::string& name) {
  const std::string lower = ToLower(Trim(text));
  if (lower == "1" || lower == "true" || lower == "yes" || lower.empty()) return true;
  if (lower == "0" || lower == "false" || lower == "no") return false;
  ThrowInputError(name, "must be true or false, got '" + text + "'");
}

// "x,y,z" -> [x,y,z]; "123" -> 123 (an anchor as JSON).
json AnchorParam(const std::string& text, const std::string& name) {
  if (text.find(',') != std::string::npos) {
    const std::vector<double> values = ParseNumberList(text, 3, name);
    return json::array({values[0], values[1], values[2]});
  }
  return ParseNodeId(text, name);
}

void CheckParams(const QueryParams& params, const std::set<std::string>& allowed) {
  for (const auto& [name, value] : params) {
    if (allowed.count(name) == 0) {
      std::string names;
      for (const std::string& known : allowed) names += (names.empty() ? "" : ", ") + known;
      ThrowInputError(name, "unknown parameter (expected one of: " + names + ")");
    }
  }
}

// Filter parameters shared by GET /search and GET /nodes, as a filter body.
json FilterParamsToJson(const QueryParams& params) {
  json filters = json::object();
  json labels = json::array();
  const auto range = params.equal_range("label");
  for (auto it = range.first; it != range.second; ++it) {
    for (const std::string& label : Split(it->second, ',')) {
      if (!Trim(label).empty()) labels.push_back(Trim(label));
    }
  }
  if (!labels.empty()) filters["label"] = labels;
  if (const std::string* session = Param(params, "session")) filters["session"] = *session;
  if (const std::string* near = Param(params, "near")) filters["near"] = AnchorParam(*near, "near");
  if (const std::string* radius = Param(params, "radius")) {
    filters["radius"] = NumberParam(*radius, "radius");
  }
  if (const std::string* box = Param(params, "box")) {
    const std::vector<double> values = ParseNumberList(*box, 6, "box");
    filters["box"] = values;
  }
  if (const std::string* road = Param(params, "road")) filters["road"] = ParseNodeId(*road, "road");
  if (const std::string* margin = Param(params, "road_margin")) {
    filters["road_margin"] = NumberParam(*margin, "road_margin");
  }
  if (const std::string* sigma = Param(params, "max_sigma")) {
    filters["max_sigma"] = NumberParam(*sigma, "max_sigma");
  }
  return filters;
}

}  // namespace

NodeId ParseNodeId(const std::string& text, const std::string& what) {
  const std::string trimmed = Trim(text);
  const bool digits =
      !trimmed.empty() && trimmed.size() <= 16 &&
      std::all_of(trimmed.begin(), trimmed.end(), [](char c) { return c >= '0' && c <= '9'; });
  if (digits) {
    const auto id = static_cast<NodeId>(std::stoull(trimmed));
    if (id >= 1 && id <= kMaxNodeId) return id;
  }
  ThrowInputError(what, "must be a node id (an integer in [1, 2^53)), got '" + text + "'");
}

json BriefNodeJson(const Node& node) {
  json brief = {{"id", node.id},
                {"layer", LayerName(node.layer())},
                {"type", NodeTypeName(node.type())},
                {"label", QueryEngine::LabelOf(node)}};
  const std::optional<Eigen::Vector3d> position = node.Position();
  brief["position"] = position ? VectorToJson(*position) : json(nullptr);
  return brief;
}

json HitToJson(const QueryHit& hit) {
  json result = BriefNodeJson(*hit.node);
  if (hit.score) result["score"] = *hit.score;
  if (hit.distance_m) result["distance"] = *hit.distance_m;
  if (hit.related != kInvalidNodeId) result["related"] = hit.related;
  if (hit.along) result["along"] = *hit.along;
  return result;
}

Anchor ParseAnchor(const json& value, const std::string& what) {
  if (value.is_array()) return Anchor::Point(PointValue(value, what));
  if (value.is_number() || value.is_string()) return Anchor::Node(IdValue(value, what));
  if (value.is_object()) {
    CheckObject(value, {"point", "node"}, what);
    const json* point = Find(value, "point");
    const json* node = Find(value, "node");
    if ((point == nullptr) == (node == nullptr)) {
      ThrowInputError(what, "needs exactly one of point and node");
    }
    return point != nullptr ? Anchor::Point(PointValue(*point, what + ".point"))
                            : Anchor::Node(IdValue(*node, what + ".node"));
  }
  ThrowInputError(what, "must be [x,y,z], a node id, {\"point\":[x,y,z]} or {\"node\":id}, got " +
                            value.dump());
}

QueryFilter ParseFilter(const json& value, const std::string& what) {
  CheckObject(value,
              {"label", "session", "near", "radius", "box", "road", "road_margin", "max_sigma"},
              what);
  QueryFilter filter;
  if (const json* label = Find(value, "label")) {
    if (label->is_string()) {
      filter.labels.push_back(label->get<std::string>());
    } else if (label->is_array()) {
      for (size_t i = 0; i < label->size(); ++i) {
        filter.labels.push_back(
            StringValue((*label)[i], Join(what, "label") + "[" + std::to_string(i) + "]"));
      }
    } else {
      ThrowInputError(Join(what, "label"), "must be a string or an array of strings");
    }
  }
  if (const json* session = Find(value, "session")) {
    filter.session = session->is_number_unsigned() ? std::to_string(session->get<uint64_t>())
                                                   : StringValue(*session, Join(what, "session"));
  }
  const json* near = Find(value, "near");
  const json* radius = Find(value, "radius");
  if ((near == nullptr) != (radius == nullptr)) {
    ThrowInputError(Join(what, near == nullptr ? "radius" : "near"), "near and radius go together");
  }
  if (near != nullptr) {
    filter.near = ParseAnchor(*near, Join(what, "near"));
    filter.radius_m = NumberValue(*radius, Join(what, "radius"));
  }
  if (const json* box = Find(value, "box")) filter.box = BoxValue(*box, Join(what, "box"));
  if (const json* road = Find(value, "road")) filter.road = IdValue(*road, Join(what, "road"));
  if (const json* margin = Find(value, "road_margin")) {
    if (filter.road == kInvalidNodeId) {
      ThrowInputError(Join(what, "road_margin"), "needs a road");
    }
    filter.road_margin_m = NumberValue(*margin, Join(what, "road_margin"));
  }
  if (const json* sigma = Find(value, "max_sigma")) {
    filter.max_sigma_m = NumberValue(*sigma, Join(what, "max_sigma"));
  }
  return filter;
}

SearchRequest ParseSearchRequest(const json& body) {
  CheckObject(body, {"text", "embedding", "model", "k", "layer", "min_score", "filters", "version"},
              "");
  SearchRequest request;
  if (const json* text = Find(body, "text")) request.text = StringValue(*text, "text");
  if (const json* embedding = Find(body, "embedding")) {
    if (!embedding->is_array()) ThrowInputError("embedding", "must be an array of numbers");
    if (embedding->size() > 65536) ThrowInputError("embedding", "has more than 65536 values");
    request.embedding.reserve(embedding->size());
    for (size_t i = 0; i < embedding->size(); ++i) {
      const json& value = (*embedding)[i];
      // The field name only when it is needed (512 strings per search).
      const double number = value.is_number_float() && std::isfinite(value.get<double>())
                                ? value.get<double>()
                                : NumberValue(value, "embedding[" + std::to_string(i) + "]");
      request.embedding.push_back(static_cast<float>(number));
    }
    if (request.embedding.empty()) ThrowInputError("embedding", "is empty");
  }
  if (const json* model = Find(body, "model")) request.model = StringValue(*model, "model");
  if (const json* k = Find(body, "k")) request.k = CountValue(*k, "k");
  request.layer = LayerField(body, "layer");
  if (const json* min_score = Find(body, "min_score")) {
    request.min_score = NumberValue(*min_score, "min_score");
  }
  request.filter = FilterField(body);
  return request;
}

MapVersion ParseVersionField(const json& body) {
  if (!body.is_object()) return 0;
  const json* version = Find(body, "version");
  if (version == nullptr) return 0;
  if (version->is_number_unsigned() && version->get<uint64_t>() >= 1) {
    return version->get<uint64_t>();
  }
  ThrowInputError("version", "must be an integer >= 1, got " + version->dump());
}

MapVersion ParseVersionParam(const QueryParams& params) {
  const std::string* version = Param(params, "version");
  if (version == nullptr) return 0;
  const std::optional<long long> value = ParseInt(*version);
  if (!value || *value < 1)
    ThrowInputError("version", "must be an integer >= 1, got '" + *version + "'");
  return static_cast<MapVersion>(*value);
}

json SearchParamsToJson(const QueryParams& params) {
  CheckParams(params,
              {"q", "text", "embedding", "model", "k", "layer", "min_score", "label", "session",
               "near", "radius", "box", "road", "road_margin", "max_sigma", "version"});
  json body = json::object();
  const std::string* q = Param(params, "q");
  const std::string* text = Param(params, "text");
  if (q != nullptr && text != nullptr) ThrowInputError("q", "give q or text, not both");
  if (q != nullptr || text != nullptr) body["text"] = q != nullptr ? *q : *text;
  if (const std::string* embedding = Param(params, "embedding")) {
    json values = json::array();
    for (const std::string& value : Split(*embedding, ',')) {
      values.push_back(NumberParam(value, "embedding"));
    }
    body["embedding"] = values;
  }
  if (const std::string* model = Param(params, "model")) body["model"] = *model;
  if (const std::string* k = Param(params, "k")) body["k"] = CountParam(*k, "k");
  if (const std::string* layer = Param(params, "layer")) body["layer"] = *layer;
  if (const std::string* min_score = Param(params, "min_score")) {
    body["min_score"] = NumberParam(*min_score, "min_score");
  }
  const json filters = FilterParamsToJson(params);
  if (!filters.empty()) body["filters"] = filters;
  if (const std::string* version = Param(params, "version")) {
    body["version"] = CountParam(*version, "version");
  }
  return body;
}

ListRequest ParseListParams(const QueryParams& params) {
  CheckParams(params,
              {"layer", "type", "label", "session", "near", "radius", "box", "road", "road_margin",
               "max_sigma", "offset", "limit", "cursor", "version", "attributes"});
  ListRequest request;
  if (const std::string* layer = Param(params, "layer")) {
    request.layer = ParseLayer(ToLower(Trim(*layer)));
    if (!request.layer) {
      ThrowInputError("layer", "unknown layer '" + *layer + "' (root, road, object or point)");
    }
  }
  if (const std::string* type = Param(params, "type")) {
    request.type = ParseNodeType(ToLower(Trim(*type)));
    if (!request.type) {
      ThrowInputError("type", "unknown node type '" + *type +
                                  "' (environment, session, road_segment, intersection, object, "
                                  "segment, keyframe, point_chunk)");
    }
  }
  request.filter = ParseFilter(FilterParamsToJson(params), "");
  if (const std::string* offset = Param(params, "offset")) {
    request.offset = CountParam(*offset, "offset");
  }
  if (const std::string* limit = Param(params, "limit")) {
    request.limit = CountParam(*limit, "limit");
    if (request.limit == 0) ThrowInputError("limit", "must be >= 1");
  }
  if (const std::string* cursor = Param(params, "cursor")) {
    request.after = ParseNodeId(*cursor, "cursor");
  }
  return request;
}

json RunSearch(const QueryEngine& engine, const json& body, const Deadline& deadline) {
  const SearchRequest request = ParseSearchRequest(body);
  const SearchResponse response = engine.Search(request, deadline);
  return {{"results", HitsToJson(response.hits)},
          {"count", response.hits.size()},
          {"method", SearchMethodName(response.method)},
          {"layer", SearchLayerName(request.layer)},
          {"version", engine.version()}};
}

bool IsRelationName(const std::string& name) {
  static const std::set<std::string> kNames = {"near",    "within",     "nearest",
                                               "on_road", "class_near", "between"};
  return kNames.count(RelationKey(name)) != 0;
}

json RunRelation(const QueryEngine& engine, const json& body, const Deadline& deadline) {
  if (!body.is_object()) ThrowInputError("body", "must be a JSON object");
  const json* relation_field = Find(body, "relation");
  if (relation_field == nullptr) {
    ThrowInputError("relation", "missing (near, within, nearest, on_road, class_near or between)");
  }
  const std::string relation = RelationKey(StringValue(*relation_field, "relation"));
  const std::set<std::string> common = {"relation", "layer", "filters", "version"};
  const auto allow = [&](std::set<std::string> extra) {
    extra.insert(common.begin(), common.end());
    CheckObject(body, extra, "");
  };
  const auto required = [&](const char* key) -> const json& {
    const json* value = Find(body, key);
    if (value == nullptr) ThrowInputError(key, "missing (needed by relation " + relation + ")");
    return *value;
  };
  std::vector<QueryHit> hits;
  const SearchLayer layer = LayerField(body, "layer");
  if (relation == "near" || relation == "within") {
    allow({"anchor", "radius"});
    hits = engine.Within(ParseAnchor(required("anchor"), "anchor"),
                         NumberValue(required("radius"), "radius"), FilterField(body), layer,
                         deadline);
  } else if (relation == "nearest") {
    allow({"anchor", "k"});
    const json* k = Find(body, "k");
    hits = engine.Nearest(ParseAnchor(required("anchor"), "anchor"),
                          k == nullptr ? 10 : CountValue(*k, "k"), FilterField(body), layer,
                          deadline);
  } else if (relation == "on_road") {
    allow({"road", "margin"});
    const json* margin = Find(body, "margin");
    hits = engine.OnRoad(IdValue(required("road"), "road"),
                         margin == nullptr ? 0.0 : NumberValue(*margin, "margin"),
                         FilterField(body), layer, deadline);
  } else if (relation == "class_near") {
    allow({"label", "near_label", "distance"});
    hits = engine.ClassNear(
        StringValue(required("label"), "label"), StringValue(required("near_label"), "near_label"),
        NumberValue(required("distance"), "distance"), FilterField(body), layer,
        deadline);
  } else if (relation == "between") {
    allow({"from", "to", "width"});
    hits = engine.Between(ParseAnchor(required("from"), "from"), ParseAnchor(required("to"), "to"),
                          NumberValue(required("width"), "width"), FilterField(body), layer,
                          deadline);
  } else {
    ThrowInputError("relation", "unknown relation '" + relation +
                                    "' (near, within, nearest, on_road, class_near or between)");
  }
  return {{"relation", relation == "within" ? "near" : relation},
          {"layer", SearchLayerName(layer)},
          {"results", HitsToJson(hits)},
          {"count", hits.size()},
          {"version", engine.version()}};
}

json RunList(const QueryEngine& engine, const QueryParams& params, const Deadline& deadline) {
  const ListRequest request = ParseListParams(params);
  bool attributes = false;
  if (const std::string* value = Param(params, "attributes")) {
    attributes = BoolParam(*value, "attributes");
  }
  const ListResponse response = engine.List(request, deadline);
  json nodes = json::array();
  for (const QueryHit& hit : response.hits) {
    json node = HitToJson(hit);
    if (attributes) node["attributes"] = NodeAttributesToJson(*hit.node);
    nodes.push_back(std::move(node));
  }
  return {{"nodes", std::move(nodes)},
          {"count", response.hits.size()},
          {"total", response.total},
          {"offset", request.offset},
          {"limit", response.limit},
          {"next_cursor",
           response.next_after == kInvalidNodeId ? json(nullptr) : json(response.next_after)},
          {"next_offset",
           response.next_after == kInvalidNodeId ? json(nullptr) : json(response.next_offset)},
          {"version", engine.version()}};
}

json RunLookup(const QueryEngine& engine, NodeId id, bool embedding) {
  const NodeDetails details = engine.Lookup(id);
  NodeJsonOptions options;
  options.embedding = embedding;
  json node = NodeToJson(*details.node, options);
  node["label"] = QueryEngine::LabelOf(*details.node);
  const std::optional<Eigen::Vector3d> position = details.node->Position();
  node["position"] = position ? VectorToJson(*position) : json(nullptr);
  json children = json::array();
  for (const Node* child : details.children) children.push_back(BriefNodeJson(*child));
  json edges = json::array();
  for (const Edge* edge : details.edges) edges.push_back(EdgeToJson(*edge));
  return {{"node", std::move(node)},
          {"parent", details.parent != nullptr ? BriefNodeJson(*details.parent) : json(nullptr)},
          {"children", std::move(children)},
          {"children_total", details.children_total},
          {"edges", std::move(edges)},
          {"edges_total", details.edges_total},
          {"version", engine.version()}};
}

json MapInfoJson(const MapStore& store, const QueryEngine& engine) {
  const SceneGraph& graph = engine.graph();
  json environment = nullptr;
  for (const NodeId id : graph.NodesOfType(NodeType::kEnvironment)) {
    const auto& attributes = graph.GetNode(id).As<EnvironmentAttributes>();
    environment = {{"id", id}, {"name", attributes.name}, {"frame", attributes.frame}};
    break;
  }
  // Labels per searchable layer with their counts, most frequent first.
  json labels = json::array();
  for (const NodeType type : {NodeType::kObject, NodeType::kSegment}) {
    std::map<std::string, size_t> counts;
    for (const NodeId id : graph.NodesOfType(type)) {
      ++counts[QueryEngine::LabelOf(graph.GetNode(id))];
    }
    std::vector<std::pair<std::string, size_t>> sorted(counts.begin(), counts.end());
    std::stable_sort(sorted.begin(), sorted.end(),
                     [](const auto& a, const auto& b) { return a.second > b.second; });
    for (const auto& [label, count] : sorted) {
      labels.push_back({{"label", label},
                        {"layer", LayerName(LayerOf(type))},
                        {"type", NodeTypeName(type)},
                        {"count", count}});
    }
  }
  json versions = json::array();
  for (const VersionInfo& info : store.Log()) versions.push_back(info.ToJson());
  const std::optional<EmbeddingModel>& model = graph.embedding_model();
  const QueryLimits& limits = engine.limits();
  return {{"path", store.path()},
          {"format_version", store.format_version()},
          {"version", engine.version()},
          {"latest_version", store.latest_version()},
          {"environment", environment},
          {"summary", SummarizeGraph(graph).ToJson()},
          {"embedding_model",
           model ? json{{"name", model->name}, {"dimension", model->dimension}} : json(nullptr)},
          {"labels", labels},
          {"versions", versions},
          {"search",
           {{"layers", {"object", "segment"}},
            {"text_method", "label"},
            {"embedding", model.has_value()},
            {"relations", {"near", "nearest", "on_road", "class_near", "between"}}}},
          {"limits",
           {{"max_k", limits.max_k},
            {"max_page_size", limits.max_page_size},
            {"default_page_size", limits.default_page_size},
            {"max_distance_m", limits.max_distance_m}}}};
}

}  // namespace mcoo::query
