#pragma once

// The JSON face of the query engine, shared by the HTTP server (/api/v1),
// `mcoo query --json` and `mcoo query --server`, so that all three accept
// and answer the same documents (docs/http_api.md).
//
// Requests are parsed strictly: unknown fields, wrong types and values out
// of range throw InputError naming the field ("filters.radius: must be a
// number"); unknown node ids throw NotFoundError.

#include <map>
#include <string>

#include <nlohmann/json.hpp>

#include "graph/store/map_store.h"
#include "query/query_engine.h"

namespace mcoo::query {

// Query-string parameters (the same type as httplib::Params).
using QueryParams = std::multimap<std::string, std::string>;

// {"id", "layer", "type", "label", "position": [x,y,z] | null} plus "score",
// "distance", "related", "along" when the hit has them.
nlohmann::json HitToJson(const QueryHit& hit);
// A node in brief: {"id", "layer", "type", "label", "position"}.
nlohmann::json BriefNodeJson(const Node& node);

// --- Parsing ------------------------------------------------------------------
// An anchor: [x,y,z], a node id (number or digit string), {"point":[x,y,z]}
// or {"node": id}.
Anchor ParseAnchor(const nlohmann::json& value, const std::string& what);
// {"label": "car" | ["car", ...], "session", "near", "radius", "box":
// {"min":[..],"max":[..]} | [6 numbers], "road", "road_margin"}.
QueryFilter ParseFilter(const nlohmann::json& value, const std::string& what);
// The POST /search body: {"text" | "embedding", "model", "k", "layer",
// "min_score", "filters", "version"}.
SearchRequest ParseSearchRequest(const nlohmann::json& body);
// GET /search parameters -> the equivalent POST body (numbers parsed, lists
// split on commas). Throws InputError naming the parameter.
nlohmann::json SearchParamsToJson(const QueryParams& params);
// GET /nodes parameters -> a listing request.
ListRequest ParseListParams(const QueryParams& params);
// The map version a request pins: "version" of a body or parameter, 0 for
// the latest. Throws InputError for a non-integer or a value < 1.
MapVersion ParseVersionField(const nlohmann::json& body);
MapVersion ParseVersionParam(const QueryParams& params);
// A node id from a path segment or parameter ("123"); throws InputError.
NodeId ParseNodeId(const std::string& text, const std::string& what);

// --- Answers (without "took_ms", which the caller adds) ----------------------
// {"results": [hit...], "method", "layer", "version", "count"}.
nlohmann::json RunSearch(const QueryEngine& engine, const nlohmann::json& body,
                         const Deadline& deadline = {});
// The POST /query body: {"relation": "near" | "within" | "nearest" |
// "on_road" | "class_near" | "between", "layer", "filters", ...}; answers
// {"relation", "results", "count", "version"}.
nlohmann::json RunRelation(const QueryEngine& engine, const nlohmann::json& body,
                           const Deadline& deadline = {});
// {"nodes": [...], "total", "offset", "limit", "next_cursor", "next_offset",
// "version"}; `attributes` adds each node's full attributes.
nlohmann::json RunList(const QueryEngine& engine, const QueryParams& params,
                       const Deadline& deadline = {});
// {"node": {...NodeToJson, "label"}, "parent", "children", "children_total",
// "edges", "edges_total", "version"}.
nlohmann::json RunLookup(const QueryEngine& engine, NodeId id, bool embedding);
// Map metadata: {"path", "format_version", "version", "latest_version",
// "environment", "summary", "embedding_model", "labels", "versions",
// "search", "limits"}.
nlohmann::json MapInfoJson(const MapStore& store, const QueryEngine& engine);

// True for the relation names RunRelation accepts (with - or _).
bool IsRelationName(const std::string& name);

}  // namespace mcoo::query
