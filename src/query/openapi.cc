// The OpenAPI 3 description of /api/v1 (served at /api/v1/openapi.json).
// It mirrors docs/http_api.md; http_server_test checks that every served
// route is listed here.

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "query/http_server.h"

namespace mcoo::query {
namespace {

using nlohmann::json;

json Ref(const std::string& name) { return {{"$ref", "#/components/schemas/" + name}}; }

json QueryParam(const std::string& name, const std::string& type, const std::string& description,
                bool required = false) {
  return {{"name", name},
          {"in", "query"},
          {"required", required},
          {"description", description},
          {"schema", {{"type", type}}}};
}

json JsonResponse(const std::string& description, const json& schema) {
  return {{"description", description}, {"content", {{"application/json", {{"schema", schema}}}}}};
}

// The error responses every endpoint can give.
json WithErrors(json responses) {
  for (const char* status : {"400", "401", "404", "413", "500", "503"}) {
    responses[status] = {{"$ref", std::string("#/components/responses/Error")}};
  }
  return responses;
}

json VersionParam() {
  return QueryParam("version", "integer", "Map version to answer from (default: the latest)");
}

std::vector<json> FilterParams() {
  return {
      QueryParam("label", "string", "Only these class labels (repeat or comma-separate)"),
      QueryParam("session", "string", "Only nodes of this session (name or id)"),
      QueryParam("near", "string", "Anchor 'x,y,z' or a node id; with radius"),
      QueryParam("radius", "number", "Radius in metres around near"),
      QueryParam("box", "string", "Axis-aligned box 'minx,miny,minz,maxx,maxy,maxz'"),
      QueryParam("road", "integer", "On or near this road segment or intersection"),
      QueryParam("road_margin", "number", "Metres beyond the road's half width / radius"),
      QueryParam("max_sigma", "number",
                 "Only objects whose centre sigma (metadata centre_sigma_m) is at most this"),
  };
}

json Schemas() {
  const json vec3 = {
      {"type", "array"}, {"items", {{"type", "number"}}}, {"minItems", 3}, {"maxItems", 3}};
  json schemas;
  schemas["Vec3"] = vec3;
  schemas["Anchor"] = {
      {"description", "A point [x,y,z], a node id, {\"point\":[x,y,z]} or {\"node\":id}"},
      {"oneOf",
       {Ref("Vec3"),
        {{"type", "integer"}},
        {{"type", "object"}, {"properties", {{"point", Ref("Vec3")}}}, {"required", {"point"}}},
        {{"type", "object"},
         {"properties", {{"node", {{"type", "integer"}}}}},
         {"required", {"node"}}}}}};
  schemas["Filters"] = {
      {"type", "object"},
      {"additionalProperties", false},
      {"properties",
       {{"label",
         {{"oneOf", {{{"type", "string"}}, {{"type", "array"}, {"items", {{"type", "string"}}}}}}}},
        {"session", {{"type", "string"}, {"description", "session name or id"}}},
        {"near", Ref("Anchor")},
        {"radius", {{"type", "number"}, {"minimum", 0}}},
        {"box",
         {{"type", "object"},
          {"properties", {{"min", Ref("Vec3")}, {"max", Ref("Vec3")}}},
          {"required", {"min", "max"}}}},
        {"road", {{"type", "integer"}}},
        {"road_margin", {{"type", "number"}, {"minimum", 0}}},
        {"max_sigma", {{"type", "number"}, {"minimum", 0}}}}}};
  schemas["Hit"] = {
      {"type", "object"},
      {"required", {"id", "layer", "type", "label", "position"}},
      {"properties",
       {{"id", {{"type", "integer"}}},
        {"layer", {{"type", "string"}}},
        {"type", {{"type", "string"}}},
        {"label", {{"type", "string"}}},
        {"position", {{"oneOf", {Ref("Vec3"), {{"type", "null"}}}}}},
        {"score", {{"type", "number"}, {"description", "search similarity"}}},
        {"distance", {{"type", "number"}, {"description", "metres (relational queries)"}}},
        {"related", {{"type", "integer"}, {"description", "class_near: the nearest other node"}}},
        {"along", {{"type", "number"}, {"description", "between: position along 0..1"}}},
        {"attributes", {{"type", "object"}, {"description", "nodes?attributes=true"}}}}}};
  schemas["SearchRequest"] = {
      {"type", "object"},
      {"additionalProperties", false},
      {"properties",
       {{"text", {{"type", "string"}}},
        {"embedding", {{"type", "array"}, {"items", {{"type", "number"}}}}},
        {"model", {{"type", "string"}}},
        {"k", {{"type", "integer"}, {"minimum", 1}, {"default", 10}}},
        {"layer", {{"type", "string"}, {"enum", {"object", "segment"}}, {"default", "object"}}},
        {"min_score", {{"type", "number"}}},
        {"filters", Ref("Filters")},
        {"version", {{"type", "integer"}, {"minimum", 1}}}}}};
  schemas["SearchResponse"] = {{"type", "object"},
                               {"required", {"results", "method", "version", "took_ms"}},
                               {"properties",
                                {{"results", {{"type", "array"}, {"items", Ref("Hit")}}},
                                 {"count", {{"type", "integer"}}},
                                 {"method", {{"type", "string"}, {"enum", {"embedding", "label"}}}},
                                 {"layer", {{"type", "string"}}},
                                 {"version", {{"type", "integer"}}},
                                 {"took_ms", {{"type", "number"}}}}}};
  schemas["QueryRequest"] = {
      {"type", "object"},
      {"required", {"relation"}},
      {"properties",
       {{"relation",
         {{"type", "string"},
          {"enum", {"near", "within", "nearest", "on_road", "class_near", "between"}}}},
        {"layer", {{"type", "string"}, {"enum", {"object", "segment"}}}},
        {"filters", Ref("Filters")},
        {"version", {{"type", "integer"}}},
        {"anchor", Ref("Anchor")},
        {"radius", {{"type", "number"}}},
        {"k", {{"type", "integer"}}},
        {"road", {{"type", "integer"}}},
        {"margin", {{"type", "number"}}},
        {"label", {{"type", "string"}}},
        {"near_label", {{"type", "string"}}},
        {"distance", {{"type", "number"}}},
        {"from", Ref("Anchor")},
        {"to", Ref("Anchor")},
        {"width", {{"type", "number"}}}}}};
  schemas["QueryResponse"] = {{"type", "object"},
                              {"properties",
                               {{"relation", {{"type", "string"}}},
                                {"layer", {{"type", "string"}}},
                                {"results", {{"type", "array"}, {"items", Ref("Hit")}}},
                                {"count", {{"type", "integer"}}},
                                {"version", {{"type", "integer"}}},
                                {"took_ms", {{"type", "number"}}}}}};
  schemas["NodeList"] = {{"type", "object"},
                         {"properties",
                          {{"nodes", {{"type", "array"}, {"items", Ref("Hit")}}},
                           {"count", {{"type", "integer"}}},
                           {"total", {{"type", "integer"}}},
                           {"offset", {{"type", "integer"}}},
                           {"limit", {{"type", "integer"}}},
                           {"next_cursor", {{"type", {"integer", "null"}}}},
                           {"next_offset", {{"type", {"integer", "null"}}}},
                           {"version", {{"type", "integer"}}},
                           {"took_ms", {{"type", "number"}}}}}};
  schemas["NodeDetails"] = {{"type", "object"},
                            {"properties",
                             {{"node",
                               {{"type", "object"},
                                {"description",
                                 "id, layer, type, label, position, attributes, has_embedding "
                                 "[, embedding][, metadata]"}}},
                              {"parent", {{"oneOf", {Ref("Hit"), {{"type", "null"}}}}}},
                              {"children", {{"type", "array"}, {"items", Ref("Hit")}}},
                              {"children_total", {{"type", "integer"}}},
                              {"edges_total", {{"type", "integer"}}},
                              {"edges",
                               {{"type", "array"},
                                {"items",
                                 {{"type", "object"},
                                  {"properties",
                                   {{"source", {{"type", "integer"}}},
                                    {"target", {{"type", "integer"}}},
                                    {"type", {{"type", "string"}}},
                                    {"weight", {{"type", "number"}}}}}}}}},
                              {"version", {{"type", "integer"}}}}}};
  schemas["MapInfo"] = {{"type", "object"},
                        {"properties",
                         {{"path", {{"type", "string"}}},
                          {"format_version", {{"type", "integer"}}},
                          {"version", {{"type", "integer"}}},
                          {"latest_version", {{"type", "integer"}}},
                          {"environment", {{"type", {"object", "null"}}}},
                          {"summary", {{"type", "object"}}},
                          {"embedding_model", {{"type", {"object", "null"}}}},
                          {"labels", {{"type", "array"}}},
                          {"versions", {{"type", "array"}}},
                          {"search", {{"type", "object"}}},
                          {"limits", {{"type", "object"}}}}}};
  schemas["Health"] = {{"type", "object"},
                       {"properties",
                        {{"status", {{"type", "string"}}},
                         {"latest_version", {{"type", "integer"}}},
                         {"uptime_s", {{"type", "number"}}}}}};
  schemas["Error"] = {{"type", "object"},
                      {"required", {"error"}},
                      {"properties",
                       {{"error",
                         {{"type", "object"},
                          {"required", {"code", "message", "status"}},
                          {"properties",
                           {{"code", {{"type", "string"}}},
                            {"message", {{"type", "string"}}},
                            {"status", {{"type", "integer"}}}}}}}}}};
  return schemas;
}

}  // namespace

nlohmann::json OpenApiDocument() {
  json paths;
  paths["/health"]["get"] = {
      {"summary", "Liveness and the latest map version"},
      {"operationId", "health"},
      {"responses", WithErrors({{"200", JsonResponse("OK", Ref("Health"))}})}};
  paths["/map"]["get"] = {
      {"summary", "Map metadata: layers, counts, versions, labels, embedding model"},
      {"operationId", "map"},
      {"parameters", {VersionParam()}},
      {"responses", WithErrors({{"200", JsonResponse("OK", Ref("MapInfo"))}})}};
  json list_params = {
      QueryParam("layer", "string", "root, road, object or point"),
      QueryParam("type", "string",
                 "environment, session, road_segment, intersection, object, segment, keyframe, "
                 "point_chunk"),
      QueryParam("offset", "integer", "Skip this many matches"),
      QueryParam("limit", "integer", "Page size (default 100, at most the server's limit)"),
      QueryParam("cursor", "integer", "Only ids greater than this (next_cursor of a page)"),
      QueryParam("attributes", "boolean", "Include each node's attributes"),
      VersionParam()};
  for (const json& param : FilterParams()) list_params.push_back(param);
  paths["/nodes"]["get"] = {
      {"summary", "List nodes in id order, filtered and paged"},
      {"operationId", "listNodes"},
      {"parameters", list_params},
      {"responses", WithErrors({{"200", JsonResponse("A page of nodes", Ref("NodeList"))}})}};
  paths["/nodes/{id}"]["get"] = {
      {"summary", "One node with attributes, parent, children and edges"},
      {"operationId", "getNode"},
      {"parameters",
       {{{"name", "id"}, {"in", "path"}, {"required", true}, {"schema", {{"type", "integer"}}}},
        QueryParam("embedding", "boolean", "Include the embedding vector"),
        VersionParam()}},
      {"responses", WithErrors({{"200", JsonResponse("The node", Ref("NodeDetails"))}})}};
  json search_params = {QueryParam("q", "string", "Text to search for (alias: text)"),
                        QueryParam("embedding", "string", "Query vector, comma-separated numbers"),
                        QueryParam("model", "string", "Embedding model of the query vector"),
                        QueryParam("k", "integer", "Number of results (default 10)"),
                        QueryParam("layer", "string", "object (default) or segment"),
                        QueryParam("min_score", "number", "Drop results scoring below"),
                        VersionParam()};
  for (const json& param : FilterParams()) search_params.push_back(param);
  paths["/search"]["get"] = {
      {"summary", "Similarity search by text or embedding (query parameters)"},
      {"operationId", "searchGet"},
      {"parameters", search_params},
      {"responses", WithErrors({{"200", JsonResponse("Results", Ref("SearchResponse"))}})}};
  paths["/search"]["post"] = {
      {"summary", "Similarity search by text or embedding (JSON body)"},
      {"operationId", "searchPost"},
      {"parameters", {VersionParam()}},
      {"requestBody",
       {{"required", true},
        {"content", {{"application/json", {{"schema", Ref("SearchRequest")}}}}}}},
      {"responses", WithErrors({{"200", JsonResponse("Results", Ref("SearchResponse"))}})}};
  paths["/query"]["post"] = {
      {"summary", "Relational query: near, nearest, on_road, class_near, between"},
      {"operationId", "query"},
      {"parameters", {VersionParam()}},
      {"requestBody",
       {{"required", true},
        {"content", {{"application/json", {{"schema", Ref("QueryRequest")}}}}}}},
      {"responses", WithErrors({{"200", JsonResponse("Results", Ref("QueryResponse"))}})}};
  paths["/export"]["get"] = {
      {"summary", "Download the map version as a file"},
      {"operationId", "export"},
      {"parameters",
       {QueryParam("format", "string", "json, ply, glb, tum or kitti", true),
        QueryParam("layer", "string", "Only these layers (comma-separated)"),
        QueryParam("session", "string", "tum/kitti: the session when the map has several"),
        QueryParam("ellipsoids", "boolean", "ply: also object ellipsoid meshes"),
        QueryParam("embeddings", "boolean", "json: include embeddings"),
        QueryParam("points", "boolean", "json: include point chunk points"), VersionParam()}},
      {"responses",
       WithErrors({{"200",
                    {{"description", "The exported file (Content-Disposition: attachment)"},
                     {"content",
                      {{"application/json", json::object()},
                       {"application/octet-stream", json::object()},
                       {"model/gltf-binary", json::object()},
                       {"text/plain", json::object()}}}}}})}};
  paths["/openapi.json"]["get"] = {
      {"summary", "This document"},
      {"operationId", "openapi"},
      {"responses", {{"200", {{"description", "OpenAPI 3 document"}}}}}};

  return {{"openapi", "3.0.3"},
          {"info",
           {{"title", "mcoo query API"},
            {"version", "1"},
            {"description",
             "Search and relational queries over an mcoo scene-graph map. Errors are "
             "{\"error\":{\"code\",\"message\",\"status\"}}; a query still running at the "
             "server's compute deadline (--deadline-ms) is answered 503 deadline_exceeded. "
             "When the server has a token, "
             "every request needs 'Authorization: Bearer <token>'."}}},
          {"servers", {{{"url", "/api/v1"}}}},
          {"components",
           {{"schemas", Schemas()},
            {"responses", {{"Error", JsonResponse("An error", Ref("Error"))}}},
            {"securitySchemes", {{"bearer", {{"type", "http"}, {"scheme", "bearer"}}}}}}},
          // Optional: the token is required only when the server was given one.
          {"security", json::array({{{"bearer", json::array()}}, json::object()})},
          {"paths", paths}};
}

}  // namespace mcoo::query
