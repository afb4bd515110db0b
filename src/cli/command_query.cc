// `mcoo query`: search a map by text or embedding, ask relational queries,
// look up or list nodes, from the map directory or from a running
// `mcoo serve` (--server). Both paths build the same JSON request as the
// HTTP API (docs/http_api.md) and print the same answer.

#include <cstdio>
#include <fstream>
#include <iomanip>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/app.h"
#include "graph/store/map_store.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "query/query_api.h"
#include "query/query_client.h"
#include "query/query_engine.h"

namespace mcoo::cli {
namespace {

using nlohmann::json;

// Raw flag values; numbers are parsed in the callback so that bad values get
// messages naming the flag.
struct QueryFlags {
  std::string map;
  std::string text;
  std::string embedding_file;
  std::string model;
  std::string k;
  std::string layer;
  std::string min_score;
  std::vector<std::string> labels;
  std::string session;
  std::string near;
  std::string radius;
  std::string box;
  std::string road;
  std::string road_margin;
  std::string max_sigma;
  std::string relation;
  std::string near_label;
  std::string distance;
  std::string from;
  std::string to;
  std::string width;
  std::string node;
  bool list = false;
  std::string type;
  std::string offset;
  std::string limit;
  std::string cursor;
  bool attributes = false;
  bool embedding_values = false;
  std::string version;
  std::string server;
  std::string token;
};

double NumberFlag(const std::string& text, const std::string& flag) {
  const std::optional<double> value = ParseDouble(text);
  if (!value) ThrowInputError(flag, "must be a number, got '" + text + "'");
  return *value;
}

size_t CountFlag(const std::string& text, const std::string& flag) {
  const std::optional<long long> value = ParseInt(text);
  if (!value || *value < 0) {
    ThrowInputError(flag, "must be a non-negative integer, got '" + text + "'");
  }
  return static_cast<size_t>(*value);
}

// "x,y,z" -> [x,y,z]; "123" -> 123.
json AnchorFlag(const std::string& text, const std::string& flag) {
  if (text.find(',') != std::string::npos) {
    const std::vector<double> values = ParseNumberList(text, 3, flag);
    return json::array({values[0], values[1], values[2]});
  }
  return query::ParseNodeId(text, flag);
}

// An embedding file: a JSON array of numbers, or plain text numbers
// separated by whitespace and/or commas.
std::vector<float> ReadEmbeddingFile(const std::string& path) {
  std::ifstream file(path);
  if (!file) ThrowInputError(path, "cannot open the embedding file");
  std::stringstream buffer;
  buffer << file.rdbuf();
  const std::string text = Trim(buffer.str());
  if (text.empty()) ThrowInputError(path, "the embedding file is empty");
  std::vector<float> values;
  if (text.front() == '[') {
    json array;
    try {
      array = json::parse(text);
    } catch (const json::parse_error& error) {
      ThrowInputError(path, std::string("malformed JSON: ") + error.what());
    }
    if (!array.is_array()) ThrowInputError(path, "must hold a JSON array of numbers");
    for (size_t i = 0; i < array.size(); ++i) {
      if (!array[i].is_number()) {
        ThrowInputError(path, "element " + std::to_string(i) + " is not a number");
      }
      values.push_back(array[i].get<float>());
    }
  } else {
    std::string spaced = text;
    for (char& c : spaced) {
      if (c == ',') c = ' ';
    }
    size_t index = 0;
    for (const std::string& token : SplitWhitespace(spaced)) {
      const std::optional<double> value = ParseDouble(token);
      if (!value) {
        ThrowInputError(path,
                        "value " + std::to_string(index) + " ('" + token + "') is not a number");
      }
      values.push_back(static_cast<float>(*value));
      ++index;
    }
  }
  if (values.empty()) ThrowInputError(path, "holds no numbers");
  return values;
}

json FiltersFromFlags(const QueryFlags& flags, bool near_is_filter, bool road_is_filter,
                      bool labels_are_filter) {
  json filters = json::object();
  if (labels_are_filter && !flags.labels.empty()) filters["label"] = flags.labels;
  if (!flags.session.empty()) filters["session"] = flags.session;
  if (near_is_filter && !flags.near.empty()) {
    if (flags.radius.empty()) ThrowInputError("--near", "needs --radius");
    filters["near"] = AnchorFlag(flags.near, "--near");
    filters["radius"] = NumberFlag(flags.radius, "--radius");
  } else if (near_is_filter && !flags.radius.empty()) {
    ThrowInputError("--radius", "needs --near");
  }
  if (!flags.box.empty()) filters["box"] = ParseNumberList(flags.box, 6, "--box");
  if (road_is_filter && !flags.road.empty()) {
    filters["road"] = query::ParseNodeId(flags.road, "--road");
    if (!flags.road_margin.empty()) {
      filters["road_margin"] = NumberFlag(flags.road_margin, "--road-margin");
    }
  }
  if (!flags.max_sigma.empty()) filters["max_sigma"] = NumberFlag(flags.max_sigma, "--max-sigma");
  return filters;
}

std::string FormatNumber(double value, int precision) {
  std::ostringstream text;
  text << std::fixed << std::setprecision(precision) << value;
  return text.str();
}

std::string FormatPosition(const json& position) {
  if (!position.is_array()) return "-";
  return FormatNumber(position[0].get<double>(), 2) + "," +
         FormatNumber(position[1].get<double>(), 2) + "," +
         FormatNumber(position[2].get<double>(), 2);
}

// A readable table of hits: columns present in any row are shown.
void PrintHits(std::ostream& out, const json& hits) {
  if (hits.empty()) {
    out << "no results\n";
    return;
  }
  bool score = false;
  bool distance = false;
  bool related = false;
  bool along = false;
  for (const json& hit : hits) {
    score |= hit.contains("score");
    distance |= hit.contains("distance");
    related |= hit.contains("related");
    along |= hit.contains("along");
  }
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> header = {"#", "id", "type", "label"};
  if (score) header.push_back("score");
  if (distance) header.push_back("distance_m");
  if (along) header.push_back("along");
  if (related) header.push_back("near_id");
  header.push_back("position");
  rows.push_back(header);
  size_t rank = 0;
  for (const json& hit : hits) {
    std::vector<std::string> row = {
        std::to_string(++rank), std::to_string(hit["id"].get<uint64_t>()),
        hit["type"].get<std::string>(), hit["label"].get<std::string>()};
    if (score) row.push_back(hit.contains("score") ? FormatNumber(hit["score"], 3) : "-");
    if (distance) row.push_back(hit.contains("distance") ? FormatNumber(hit["distance"], 2) : "-");
    if (along) row.push_back(hit.contains("along") ? FormatNumber(hit["along"], 2) : "-");
    if (related) {
      row.push_back(hit.contains("related") ? std::to_string(hit["related"].get<uint64_t>()) : "-");
    }
    row.push_back(FormatPosition(hit["position"]));
    rows.push_back(row);
  }
  std::vector<size_t> widths(header.size(), 0);
  for (const auto& row : rows) {
    for (size_t c = 0; c < row.size(); ++c) widths[c] = std::max(widths[c], row[c].size());
  }
  for (const auto& row : rows) {
    std::string line;
    for (size_t c = 0; c < row.size(); ++c) {
      line += row[c];
      if (c + 1 < row.size()) line += std::string(widths[c] - row[c].size() + 2, ' ');
    }
    out << line << "\n";
  }
}

void PrintLookup(std::ostream& out, const json& answer) {
  const json& node = answer["node"];
  out << "node " << node["id"].get<uint64_t>() << " (" << node["type"].get<std::string>()
      << ", layer " << node["layer"].get<std::string>() << ", version "
      << answer["version"].get<uint64_t>() << ")\n";
  if (!node["label"].get<std::string>().empty()) {
    out << "  label     " << node["label"].get<std::string>() << "\n";
  }
  out << "  position  " << FormatPosition(node["position"]) << "\n";
  for (const auto& item : node["attributes"].items()) {
    std::string value = item.value().dump();
    if (value.size() > 100) value = value.substr(0, 97) + "...";
    out << "  " << std::left << std::setw(10) << item.key() << std::right << value << "\n";
  }
  if (node.contains("metadata")) out << "  metadata  " << node["metadata"].dump() << "\n";
  const json& parent = answer["parent"];
  out << "  parent    "
      << (parent.is_null() ? std::string("none")
                           : std::to_string(parent["id"].get<uint64_t>()) + " (" +
                                 parent["type"].get<std::string>() + ")")
      << "\n";
  out << "  children  " << answer["children_total"].get<size_t>() << "\n";
  for (const json& child : answer["children"]) {
    out << "    " << child["id"].get<uint64_t>() << "  " << child["type"].get<std::string>()
        << (child["label"].get<std::string>().empty() ? ""
                                                      : "  " + child["label"].get<std::string>())
        << "\n";
  }
  out << "  edges     " << answer["edges_total"].get<size_t>() << "\n";
  for (const json& edge : answer["edges"]) {
    out << "    " << edge["type"].get<std::string>() << "  " << edge["source"].get<uint64_t>()
        << " -> " << edge["target"].get<uint64_t>() << "  weight "
        << FormatNumber(edge["weight"].get<double>(), 2) << "\n";
  }
}

}  // namespace

void RegisterQueryCommand(CLI::App& app, CommandContext& context) {
  auto flags = std::make_shared<QueryFlags>();
  CLI::App* command = app.add_subcommand(
      "query", "Search a map by text or embedding, ask relational queries, look up nodes");
  AddCommonFlags(command, &context);
  command->add_option("--map", flags->map, "Map directory (or use --server)");
  command->add_option("text", flags->text, "Text to search for (e.g. \"fire hydrant\")");
  command->add_option("--embedding", flags->embedding_file,
                      "Search by this vector: a file with a JSON array or plain numbers");
  command->add_option("--model", flags->model, "Embedding model of --embedding (checked)");
  command->add_option("--k", flags->k, "Results of a search / nearest query (default 10)");
  command->add_option("--layer", flags->layer,
                      "object or segment (search, relations); with --list any layer");
  command->add_option("--min-score", flags->min_score, "Drop search results scoring below");
  command->add_option("--label", flags->labels,
                      "Only these labels (repeat); class-near: the class to find");
  command->add_option("--session", flags->session, "Only nodes of this session (name or id)");
  command->add_option("--near", flags->near,
                      "X,Y,Z or a node id: with --radius a filter; the anchor of near/nearest");
  command->add_option("--radius", flags->radius, "Radius in metres around --near");
  command->add_option("--box", flags->box, "Only inside MINX,MINY,MINZ,MAXX,MAXY,MAXZ");
  command->add_option("--road", flags->road,
                      "Road segment or intersection id: a filter, or the road of on-road");
  command->add_option("--road-margin", flags->road_margin,
                      "Metres beyond the road's half width / intersection radius (default 0)");
  command->add_option("--max-sigma", flags->max_sigma,
                      "Only objects whose centre sigma (the estimator's uncertainty) is at most "
                      "this many metres");
  command->add_option("--relation", flags->relation,
                      "near, nearest, on-road, class-near or between");
  command->add_option("--near-label", flags->near_label, "class-near: the other class");
  command->add_option("--distance", flags->distance, "class-near: metres between the classes");
  command->add_option("--from", flags->from, "between: X,Y,Z or node id");
  command->add_option("--to", flags->to, "between: X,Y,Z or node id");
  command->add_option("--width", flags->width, "between: corridor width in metres");
  command->add_option("--node", flags->node, "Look up this node id");
  command->add_flag("--embedding-values", flags->embedding_values,
                    "--node: include the embedding vector");
  command->add_flag("--list", flags->list, "List nodes (filters apply) in id order, paged");
  command->add_option("--type", flags->type, "--list: node type (object, keyframe, ...)");
  command->add_option("--offset", flags->offset, "--list: skip this many");
  command->add_option("--limit", flags->limit, "--list: page size");
  command->add_option("--cursor", flags->cursor, "--list: only ids after this (next_cursor)");
  command->add_flag("--attributes", flags->attributes, "--list: include node attributes (JSON)");
  command->add_option("--version", flags->version, "Map version (default: the latest)");
  command->add_option("--server", flags->server,
                      "Ask a running mcoo serve at this URL instead of opening --map");
  command->add_option("--token", flags->token, "--server: bearer token");

  command->callback([flags, &context]() {
    const bool remote = !flags->server.empty();
    if (remote == !flags->map.empty()) {
      ThrowInputError("--map", remote ? "give --map or --server, not both"
                                      : "missing: give --map DIR (or --server URL)");
    }
    const int modes =
        (flags->list ? 1 : 0) + (!flags->node.empty() ? 1 : 0) + (!flags->relation.empty() ? 1 : 0);
    if (modes > 1) ThrowInputError("query", "give one of --list, --node and --relation");
    const bool search = modes == 0;
    if (search && flags->text.empty() && flags->embedding_file.empty()) {
      ThrowInputError("query", "give TEXT, --embedding, --relation, --node or --list");
    }

    // Open the map (local) and pin the version.
    std::unique_ptr<MapStore> store;
    std::unique_ptr<query::QueryEngine> engine;
    std::unique_ptr<query::QueryClient> client;
    MapVersion version = 0;
    if (remote) {
      query::QueryClientOptions options;
      options.token = flags->token;
      client = std::make_unique<query::QueryClient>(flags->server, options);
      if (!flags->version.empty()) version = CountFlag(flags->version, "--version");
      if (!flags->version.empty() && version == 0) ThrowInputError("--version", "must be >= 1");
    } else {
      store = MapStore::Open(flags->map);
      const MapVersion latest = store->latest_version();
      if (latest == 0) ThrowInputError(flags->map, "the map is empty (nothing committed yet)");
      version =
          flags->version.empty() ? latest : ParseMapVersion(flags->version, latest, "--version");
      // One query: an exact scan (~8 ms at 1e5 x 512) beats building any
      // index first (seconds).
      EmbeddingIndexOptions index_options;
      index_options.exact_below = std::numeric_limits<size_t>::max();
      engine = std::make_unique<query::QueryEngine>(
          std::make_shared<const SceneGraph>(store->Load(version)), version, query::QueryLimits{},
          index_options);
    }

    json answer;
    enum class Kind { kHits, kList, kNode } kind = Kind::kHits;
    if (search) {
      json body = json::object();
      if (!flags->text.empty()) body["text"] = flags->text;
      if (!flags->embedding_file.empty())
        body["embedding"] = ReadEmbeddingFile(flags->embedding_file);
      if (!flags->model.empty()) body["model"] = flags->model;
      if (!flags->k.empty()) body["k"] = CountFlag(flags->k, "--k");
      if (!flags->layer.empty()) body["layer"] = flags->layer;
      if (!flags->min_score.empty())
        body["min_score"] = NumberFlag(flags->min_score, "--min-score");
      const json filters = FiltersFromFlags(*flags, true, true, true);
      if (!filters.empty()) body["filters"] = filters;
      if (remote) {
        if (version != 0) body["version"] = version;
        answer = client->Post("search", body);
      } else {
        answer = query::RunSearch(*engine, body);
      }
    } else if (!flags->relation.empty()) {
      if (!query::IsRelationName(flags->relation)) {
        ThrowInputError("--relation", "unknown relation '" + flags->relation +
                                          "' (near, nearest, on-road, class-near or between)");
      }
      std::string relation = ToLower(flags->relation);
      std::replace(relation.begin(), relation.end(), '-', '_');
      json body = {{"relation", relation}};
      if (!flags->layer.empty()) body["layer"] = flags->layer;
      const auto need = [&](const std::string& value, const std::string& flag) {
        if (value.empty())
          ThrowInputError(flag, "missing (needed by --relation " + flags->relation + ")");
        return value;
      };
      json filters;
      if (relation == "near" || relation == "within") {
        body["anchor"] = AnchorFlag(need(flags->near, "--near"), "--near");
        body["radius"] = NumberFlag(need(flags->radius, "--radius"), "--radius");
        filters = FiltersFromFlags(*flags, false, true, true);
      } else if (relation == "nearest") {
        body["anchor"] = AnchorFlag(need(flags->near, "--near"), "--near");
        if (!flags->k.empty()) body["k"] = CountFlag(flags->k, "--k");
        filters = FiltersFromFlags(*flags, false, true, true);
      } else if (relation == "on_road") {
        body["road"] = query::ParseNodeId(need(flags->road, "--road"), "--road");
        if (!flags->road_margin.empty()) {
          body["margin"] = NumberFlag(flags->road_margin, "--road-margin");
        }
        filters = FiltersFromFlags(*flags, true, false, true);
      } else if (relation == "class_near") {
        if (flags->labels.size() != 1) {
          ThrowInputError("--label", "class-near needs exactly one --label (the class to find)");
        }
        body["label"] = flags->labels.front();
        body["near_label"] = need(flags->near_label, "--near-label");
        body["distance"] = NumberFlag(need(flags->distance, "--distance"), "--distance");
        filters = FiltersFromFlags(*flags, true, true, false);
      } else {
        body["from"] = AnchorFlag(need(flags->from, "--from"), "--from");
        body["to"] = AnchorFlag(need(flags->to, "--to"), "--to");
        body["width"] = NumberFlag(need(flags->width, "--width"), "--width");
        filters = FiltersFromFlags(*flags, true, true, true);
      }
      if (!filters.empty()) body["filters"] = filters;
      if (remote) {
        if (version != 0) body["version"] = version;
        answer = client->Post("query", body);
      } else {
        answer = query::RunRelation(*engine, body);
      }
    } else if (!flags->node.empty()) {
      kind = Kind::kNode;
      const NodeId id = query::ParseNodeId(flags->node, "--node");
      if (remote) {
        query::QueryParams params;
        if (version != 0) params.emplace("version", std::to_string(version));
        if (flags->embedding_values) params.emplace("embedding", "true");
        answer = client->Get("nodes/" + std::to_string(id), params);
      } else {
        answer = query::RunLookup(*engine, id, flags->embedding_values);
      }
    } else {
      kind = Kind::kList;
      query::QueryParams params;
      const auto put = [&](const char* name, const std::string& value) {
        if (!value.empty()) params.emplace(name, value);
      };
      put("layer", flags->layer);
      put("type", flags->type);
      for (const std::string& label : flags->labels) params.emplace("label", label);
      put("session", flags->session);
      put("near", flags->near);
      put("radius", flags->radius);
      put("box", flags->box);
      put("road", flags->road);
      put("road_margin", flags->road_margin);
      put("offset", flags->offset);
      put("limit", flags->limit);
      put("cursor", flags->cursor);
      if (flags->attributes) params.emplace("attributes", "true");
      if (remote) {
        if (version != 0) params.emplace("version", std::to_string(version));
        answer = client->Get("nodes", params);
      } else {
        answer = query::RunList(*engine, params);
      }
    }

    if (context.json) {
      context.PrintJson(answer);
      return;
    }
    std::ostream& out = context.Out();
    switch (kind) {
      case Kind::kNode:
        PrintLookup(out, answer);
        break;
      case Kind::kList:
        PrintHits(out, answer["nodes"]);
        out << answer["count"].get<size_t>() << " of " << answer["total"].get<size_t>()
            << " nodes (version " << answer["version"].get<uint64_t>() << ")";
        if (!answer["next_cursor"].is_null()) {
          out << "; next page: --cursor " << answer["next_cursor"].get<uint64_t>();
        }
        out << "\n";
        break;
      case Kind::kHits:
        PrintHits(out, answer["results"]);
        out << answer["count"].get<size_t>() << " result"
            << (answer["count"].get<size_t>() == 1 ? "" : "s");
        if (answer.contains("method")) out << " (method " << answer["method"].get<std::string>();
        if (answer.contains("relation")) {
          out << " (relation " << answer["relation"].get<std::string>();
        }
        out << ", " << answer["layer"].get<std::string>() << " layer, version "
            << answer["version"].get<uint64_t>() << ")\n";
        break;
    }
  });
}

}  // namespace mcoo::cli
