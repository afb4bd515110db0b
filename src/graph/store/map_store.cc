#include "graph/store/map_store.h"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>

#include <rocksdb/convenience.h>
#include <rocksdb/db.h>
#include <rocksdb/options.h>
#include <rocksdb/write_batch.h>
#include <nlohmann/json.hpp>

#include "graph/store/record_codec.h"
#include "graph/util/error.h"
#include "graph/util/string_util.h"
#include "graph/util/time_format.h"

namespace mcoo {
namespace {

namespace fs = std::filesystem;

// The plain-text header next to the database: lets `mcoo` recognise a map
// (and refuse a newer format) before RocksDB opens anything.
constexpr const char* kHeaderFile = "MCOO_MAP";
constexpr const char* kFormatName = "mcoo-map";

// Column families (see docs/map_format.md).
constexpr const char* kVersionsFamily = "versions";
constexpr const char* kNodesFamily = "nodes";
constexpr const char* kEdgesFamily = "edges";
// Keys in the default column family.
constexpr const char* kFormatKey = "format";
constexpr const char* kLatestKey = "latest";

enum Family { kMeta = 0, kVersions = 1, kNodes = 2, kEdges = 3 };

// Commits larger than this are flushed to table files right away.
constexpr size_t kFlushAfterBytes = 8u << 20;

[[noreturn]] void Refuse(const std::string& dir, const std::string& problem) {
  ThrowInputError(dir, problem);
}

std::string EncodeU64(uint64_t value) { return store::VersionKey(value); }

uint64_t DecodeU64(const std::string& bytes, const std::string& dir) {
  store::Version value = 0;
  if (!store::DecodeVersionKey(bytes, &value))
    Refuse(dir, "corrupt map store: bad 'latest' record");
  return value;
}

nlohmann::json HeaderJson() {
  return {{"format", kFormatName},
          {"format_version", kMapFormatVersion},
          {"created_ns", NowNs()},
          {"created_by", std::string("mcoo ") + MCOO_GRAPH_VERSION}};
}

// Parses and checks a header document; returns its format version.
int CheckHeader(const std::string& text, const std::string& dir, const std::string& where) {
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception&) {
    Refuse(dir, "corrupt map header (" + where + " is not valid JSON)");
  }
  if (!header.is_object() || !header.contains("format") || !header["format"].is_string() ||
      !header.contains("format_version") || !header["format_version"].is_number_integer()) {
    Refuse(dir, "corrupt map header (" + where + " lacks 'format' or 'format_version')");
  }
  if (header["format"].get<std::string>() != kFormatName) {
    Refuse(dir, "not an mcoo map (" + where + " has format '" +
                    header["format"].get<std::string>() + "')");
  }
  const int64_t version = header["format_version"].get<int64_t>();
  if (version < 1)
    Refuse(dir, "corrupt map header (format_version " + std::to_string(version) + ")");
  if (version > kMapFormatVersion) {
    Refuse(dir, "map format version " + std::to_string(version) +
                    " is newer than this mcoo reads (up to " + std::to_string(kMapFormatVersion) +
                    "); use a newer mcoo");
  }
  return static_cast<int>(version);
}

// Validates the directory and its header file; returns the format version.
int CheckMapDirectory(const std::string& dir) {
  std::error_code error;
  const fs::file_status status = fs::status(dir, error);
  if (error || !fs::exists(status)) Refuse(dir, "no such map directory");
  if (!fs::is_directory(status)) Refuse(dir, "not a map directory (it is a file)");
  const fs::path header = fs::path(dir) / kHeaderFile;
  if (!fs::exists(header)) {
    if (fs::is_empty(dir, error)) Refuse(dir, "not an mcoo map (the directory is empty)");
    if (fs::exists(fs::path(dir) / "CURRENT")) {
      Refuse(dir, "not an mcoo map (a RocksDB database without the MCOO_MAP header)");
    }
    Refuse(dir, "not an mcoo map (no MCOO_MAP header)");
  }
  std::ifstream file(header, std::ios::binary);
  std::stringstream text;
  text << file.rdbuf();
  if (!file) Refuse(dir, "cannot read the map header MCOO_MAP");
  return CheckHeader(text.str(), dir, "MCOO_MAP");
}

void WriteHeaderFile(const std::string& dir, const std::string& text) {
  const fs::path final_path = fs::path(dir) / kHeaderFile;
  const fs::path temporary = fs::path(dir) / (std::string(kHeaderFile) + ".tmp");
  {
    std::ofstream file(temporary, std::ios::binary | std::ios::trunc);
    file << text << "\n";
    file.flush();
    if (!file) Refuse(dir, "cannot write the map header");
  }
  std::error_code error;
  fs::rename(temporary, final_path, error);
  if (error) Refuse(dir, "cannot write the map header: " + error.message());
}

rocksdb::Options MakeDbOptions(const MapStoreOptions& options) {
  rocksdb::Options db;
  db.paranoid_checks = true;
  db.write_buffer_size = static_cast<size_t>(options.write_buffer_mib) << 20;
  db.keep_log_file_num = 2;
  db.info_log_level = rocksdb::InfoLogLevel::WARN_LEVEL;
  db.wal_recovery_mode = rocksdb::WALRecoveryMode::kPointInTimeRecovery;
  db.max_background_jobs = 2;
  // Flush all column families together, so table files never hold one
  // family's part of a commit without the others'.
  db.atomic_flush = true;
  const std::vector<rocksdb::CompressionType> supported = rocksdb::GetSupportedCompressions();
  if (std::find(supported.begin(), supported.end(), rocksdb::kLZ4Compression) != supported.end()) {
    db.compression = rocksdb::kLZ4Compression;
  }
  return db;
}

std::vector<rocksdb::ColumnFamilyDescriptor> FamilyDescriptors(const rocksdb::Options& db) {
  const rocksdb::ColumnFamilyOptions family(db);
  return {{rocksdb::kDefaultColumnFamilyName, family},
          {kVersionsFamily, family},
          {kNodesFamily, family},
          {kEdgesFamily, family}};
}

std::string StatusText(const rocksdb::Status& status) { return status.ToString(); }

// The first key after every key starting with `prefix`, or "" when none.
std::string PrefixSuccessor(std::string prefix) {
  while (!prefix.empty()) {
    unsigned char& last = reinterpret_cast<unsigned char&>(prefix.back());
    if (last != 0xFF) {
      ++last;
      return prefix;
    }
    prefix.pop_back();
  }
  return prefix;
}

std::string ReadSecondaryDirName() {
  std::random_device device;
  return "mcoo-reader-" + std::to_string(::getpid()) + "-" + std::to_string(device());
}

}  // namespace

void MapStoreOptions::Check() const {
  if (write_buffer_mib < 1 || write_buffer_mib > 4096) {
    ThrowInputError("MapStoreOptions.write_buffer_mib",
                    "must be in [1, 4096], got " + std::to_string(write_buffer_mib));
  }
}

nlohmann::json VersionInfo::ToJson() const {
  nlohmann::json counts = nlohmann::json::object();
  for (const auto& [type, count] : node_type_counts) counts[type] = count;
  nlohmann::json json = {{"version", version},
                         {"time_ns", time_ns},
                         {"time", FormatUtcTime(time_ns)},
                         {"command", command},
                         {"session", session},
                         {"message", message},
                         {"node_count", node_count},
                         {"edge_count", edge_count},
                         {"nodes_written", nodes_written},
                         {"nodes_removed", nodes_removed},
                         {"edges_written", edges_written},
                         {"edges_removed", edges_removed},
                         {"node_type_counts", counts}};
  json["embedding_model"] = embedding_model
                                ? nlohmann::json{{"name", embedding_model->name},
                                                 {"dimension", embedding_model->dimension}}
                                : nlohmann::json(nullptr);
  return json;
}

VersionInfo VersionInfo::FromJson(const nlohmann::json& json) {
  VersionInfo info;
  info.version = json.at("version").get<MapVersion>();
  info.time_ns = json.at("time_ns").get<TimestampNs>();
  info.command = json.at("command").get<std::string>();
  info.session = json.at("session").get<std::string>();
  info.message = json.value("message", "");
  info.node_count = json.at("node_count").get<size_t>();
  info.edge_count = json.at("edge_count").get<size_t>();
  info.nodes_written = json.value("nodes_written", size_t{0});
  info.nodes_removed = json.value("nodes_removed", size_t{0});
  info.edges_written = json.value("edges_written", size_t{0});
  info.edges_removed = json.value("edges_removed", size_t{0});
  // Keep the node type order of the schema, not JSON's alphabetical order.
  const nlohmann::json& counts = json.at("node_type_counts");
  for (int i = 0; i < kNumNodeTypes; ++i) {
    const std::string name = NodeTypeName(NodeTypeFromIndex(i));
    if (counts.contains(name)) info.node_type_counts.emplace_back(name, counts[name].get<size_t>());
  }
  const nlohmann::json& model = json.at("embedding_model");
  if (!model.is_null()) {
    info.embedding_model =
        EmbeddingModel{model.at("name").get<std::string>(), model.at("dimension").get<int>()};
  }
  return info;
}

void ApplyChangeSet(const ChangeSet& changes, SceneGraph* graph) {
  if (changes.embedding_model) graph->SetEmbeddingModel(*changes.embedding_model);
  for (NodeId id : changes.remove_nodes) {
    if (!graph->RemoveNode(id))
      ThrowInputError("node " + std::to_string(id), "no such node to remove");
  }
  for (const Node& node : changes.upsert_nodes) graph->UpsertNode(node);
  for (const EdgeKey& key : changes.remove_edges) {
    if (!graph->RemoveEdge(key))
      ThrowInputError("edge " + key.ToString(), "no such edge to remove");
  }
  for (const Edge& edge : changes.upsert_edges) graph->AddEdge(edge);
}

MapVersion ParseMapVersion(const std::string& text, MapVersion latest, const std::string& what) {
  const std::optional<long long> value = ParseInt(text);
  const std::string range =
      latest == 0 ? "the map has no versions yet" : "versions are 1 to " + std::to_string(latest);
  if (!value) {
    ThrowInputError(what, "must be a version number (" + range + "), got '" + text + "'");
  }
  if (*value < 1 || static_cast<unsigned long long>(*value) > latest) {
    ThrowInputError(what, "no version " + std::to_string(*value) + " in this map (" + range + ")");
  }
  return static_cast<MapVersion>(*value);
}

struct MapStore::Impl {
  std::string path;
  MapStoreOptions options;
  int format_version = kMapFormatVersion;
  rocksdb::DB* db = nullptr;
  std::vector<rocksdb::ColumnFamilyHandle*> families;
  std::string secondary_path;

  mutable std::mutex mutex;
  MapVersion latest = 0;
  // Writer only: the latest committed graph, loaded on the first commit.
  bool head_loaded = false;
  SceneGraph head;
  std::optional<EmbeddingModel> head_model;

  ~Impl() {
    if (db != nullptr && !read_only()) {
      // Leave the data in table files, not only in the write-ahead log: the
      // next open (and every reader) would otherwise replay the whole log.
      rocksdb::FlushOptions flush;
      flush.wait = true;
      db->Flush(flush, families).PermitUncheckedError();
    }
    if (db != nullptr) {
      for (rocksdb::ColumnFamilyHandle* family : families) db->DestroyColumnFamilyHandle(family);
      db->Close().PermitUncheckedError();
      delete db;
    }
    if (!secondary_path.empty()) {
      std::error_code ignored;
      fs::remove_all(secondary_path, ignored);
    }
  }

  bool read_only() const { return options.mode == MapOpenMode::kReadOnly; }

  std::string Describe(const std::string& what) const { return path + ": " + what; }

  [[noreturn]] void Corrupt(const std::string& problem) const {
    Refuse(path, "corrupt map store: " + problem);
  }

  void CheckStatus(const rocksdb::Status& status, const std::string& doing) const {
    if (status.ok()) return;
    if (status.IsCorruption()) Corrupt(doing + ": " + StatusText(status));
    Refuse(path, doing + " failed: " + StatusText(status));
  }

  MapVersion ReadLatest() const {
    std::string value;
    const rocksdb::Status status =
        db->Get(rocksdb::ReadOptions(), families[kMeta], kLatestKey, &value);
    if (status.IsNotFound()) Corrupt("no 'latest' record");
    CheckStatus(status, "reading the latest version");
    return DecodeU64(value, path);
  }

  // Checks the format record inside the database against the header file.
  void CheckFormatRecord() const {
    std::string value;
    const rocksdb::Status status =
        db->Get(rocksdb::ReadOptions(), families[kMeta], kFormatKey, &value);
    if (status.IsNotFound()) Corrupt("no format record in the database");
    CheckStatus(status, "reading the format record");
    const int inner = CheckHeader(value, path, "the database's format record");
    if (inner != format_version) {
      Corrupt("MCOO_MAP says format " + std::to_string(format_version) + " but the database says " +
              std::to_string(inner));
    }
  }

  VersionInfo ReadVersionInfo(MapVersion version) const {
    if (version < 1 || version > latest) {
      Refuse(path, "no version " + std::to_string(version) + " (versions are 1 to " +
                       std::to_string(latest) + ")");
    }
    std::string value;
    const rocksdb::Status status =
        db->Get(rocksdb::ReadOptions(), families[kVersions], store::VersionKey(version), &value);
    if (status.IsNotFound()) Corrupt("no record for version " + std::to_string(version));
    CheckStatus(status, "reading version " + std::to_string(version));
    try {
      return VersionInfo::FromJson(nlohmann::json::parse(value));
    } catch (const nlohmann::json::exception& e) {
      Corrupt("bad record for version " + std::to_string(version) + ": " + e.what());
    }
  }

  std::vector<VersionInfo> ReadLog() const {
    std::vector<VersionInfo> log;
    std::unique_ptr<rocksdb::Iterator> it(
        db->NewIterator(rocksdb::ReadOptions(), families[kVersions]));
    for (it->SeekToFirst(); it->Valid(); it->Next()) {
      store::Version version = 0;
      if (!store::DecodeVersionKey(it->key().ToStringView(), &version)) Corrupt("bad version key");
      if (version > latest) break;
      try {
        log.push_back(VersionInfo::FromJson(nlohmann::json::parse(it->value().ToStringView())));
      } catch (const nlohmann::json::exception& e) {
        Corrupt("bad record for version " + std::to_string(version) + ": " + e.what());
      }
    }
    CheckStatus(it->status(), "reading the version log");
    return log;
  }

  // Calls on_record(key, value) for the newest record of every id (the first
  // `id_bytes` of the key) at or before `version`, in key order.
  template <typename OnRecord>
  void ScanAt(Family family, size_t id_bytes, MapVersion version, OnRecord on_record) const {
    rocksdb::ReadOptions read;
    read.fill_cache = false;
    read.readahead_size = 4 << 20;
    std::unique_ptr<rocksdb::Iterator> it(db->NewIterator(read, families[family]));
    // Records of one id come newest first. A few records are stepped over
    // with Next(); a longer run is jumped over with one Seek (seeks restart
    // the read-ahead of every table file, so they cost more than a few Next()).
    constexpr int kStepsBeforeSeek = 8;
    std::string prefix;
    bool taken = false;
    int skipped = 0;
    it->SeekToFirst();
    while (it->Valid()) {
      const rocksdb::Slice key = it->key();
      if (key.size() != id_bytes + 8) Corrupt("bad key size " + std::to_string(key.size()));
      const std::string_view key_prefix(key.data(), id_bytes);
      store::Version record_version = 0;
      store::DecodeVersionKey(std::string_view(key.data() + id_bytes, 8), &record_version);
      record_version = ~record_version;
      if (key_prefix != prefix) {
        prefix.assign(key_prefix);
        taken = false;
        skipped = 0;
      }
      if (record_version > version) {
        // Newer than wanted.
        if (++skipped > kStepsBeforeSeek) {
          it->Seek(prefix + store::VersionKey(~version));
          skipped = 0;
          continue;
        }
      } else if (!taken) {
        taken = true;
        skipped = 0;
        on_record(key.ToStringView(), it->value().ToStringView());
      } else if (++skipped > kStepsBeforeSeek) {
        // Older than the one taken: jump to the next id.
        const std::string next = PrefixSuccessor(prefix);
        if (next.empty()) break;
        it->Seek(next);
        continue;
      }
      it->Next();
    }
    CheckStatus(it->status(), "reading the map");
  }

  SceneGraph LoadGraph(MapVersion version) const {
    const VersionInfo info = ReadVersionInfo(version);
    SceneGraph graph;
    if (info.embedding_model) graph.SetEmbeddingModel(*info.embedding_model);
    const std::string what = path + " version " + std::to_string(version);
    ScanAt(kNodes, 8, version, [&](std::string_view key, std::string_view value) {
      if (store::ValueKind(value) != store::RecordKind::kPut) return;
      NodeId id = 0;
      store::Version record_version = 0;
      store::DecodeNodeKey(key, &id, &record_version);
      graph.AddNode(store::DecodeNodeValue(value, id, what));
    });
    ScanAt(kEdges, 17, version, [&](std::string_view key, std::string_view value) {
      if (store::ValueKind(value) != store::RecordKind::kPut) return;
      EdgeKey edge_key;
      store::Version record_version = 0;
      if (!store::DecodeEdgeKey(key, &edge_key, &record_version)) Corrupt("bad edge key");
      graph.AddEdge(store::DecodeEdgeValue(value, edge_key, what));
    });
    if (graph.num_nodes() != info.node_count || graph.num_edges() != info.edge_count) {
      Corrupt("version " + std::to_string(version) + " records " + std::to_string(info.node_count) +
              " nodes and " + std::to_string(info.edge_count) + " edges, but " +
              std::to_string(graph.num_nodes()) + " and " + std::to_string(graph.num_edges()) +
              " were found");
    }
    return graph;
  }

  void EnsureHead() {
    if (head_loaded) return;
    head = latest == 0 ? SceneGraph() : LoadGraph(latest);
    head_model = head.embedding_model();
    head_loaded = true;
  }

  void DropHead() {
    head_loaded = false;
    head.Clear();
  }

  void RequireWriter() const {
    if (read_only()) Refuse(path, "opened read-only; cannot commit");
  }

  // Writes the batch with the version record; returns the new version.
  MapVersion WriteVersion(rocksdb::WriteBatch* batch, VersionInfo info, const CommitInfo& commit,
                          const SceneGraph& state) {
    const MapVersion version = latest + 1;
    info.version = version;
    info.time_ns = commit.time_ns != 0 ? commit.time_ns : NowNs();
    info.command = commit.command;
    info.session = commit.session;
    info.message = commit.message;
    info.node_count = state.num_nodes();
    info.edge_count = state.num_edges();
    for (int i = 0; i < kNumNodeTypes; ++i) {
      const NodeType type = NodeTypeFromIndex(i);
      if (state.CountOfType(type) > 0) {
        info.node_type_counts.emplace_back(NodeTypeName(type), state.CountOfType(type));
      }
    }
    info.embedding_model = state.embedding_model();
    CheckStatus(batch->Put(families[kVersions], store::VersionKey(version), info.ToJson().dump()),
                "building the commit");
    CheckStatus(batch->Put(families[kMeta], kLatestKey, EncodeU64(version)), "building the commit");
    rocksdb::WriteOptions write;
    write.sync = options.sync;
    CheckStatus(db->Write(write, batch), "committing version " + std::to_string(version));
    latest = version;
    if (batch->GetDataSize() > kFlushAfterBytes) {
      // A large commit: move it to table files in the background, so that
      // readers opening the map need not replay it from the log.
      rocksdb::FlushOptions flush;
      flush.wait = false;
      flush.allow_write_stall = true;
      db->Flush(flush, families).PermitUncheckedError();
    }
    return version;
  }

  void CheckModel(const SceneGraph& state) const {
    if (head_model && state.embedding_model() && *head_model != *state.embedding_model()) {
      Refuse(path, "the map's embedding model is " + head_model->ToString() +
                       "; refusing a graph with model " + state.embedding_model()->ToString());
    }
  }

  MapVersion CommitState(const SceneGraph& state, const CommitInfo& commit) {
    RequireWriter();
    EnsureHead();
    CheckModel(state);
    const SceneGraph* effective = &state;
    SceneGraph with_model;
    if (head_model && !state.embedding_model()) {
      // Keep the map's model when the caller did not set one.
      with_model = state;
      with_model.SetEmbeddingModel(*head_model);
      effective = &with_model;
    }
    rocksdb::WriteBatch batch;
    VersionInfo info;
    const MapVersion version = latest + 1;
    const auto& old_nodes = head.nodes();
    const auto& new_nodes = effective->nodes();
    auto old_it = old_nodes.begin();
    auto new_it = new_nodes.begin();
    while (old_it != old_nodes.end() || new_it != new_nodes.end()) {
      if (new_it == new_nodes.end() ||
          (old_it != old_nodes.end() && old_it->first < new_it->first)) {
        CheckStatus(batch.Put(families[kNodes], store::NodeKey(old_it->first, version),
                              store::TombstoneValue()),
                    "building the commit");
        ++info.nodes_removed;
        ++old_it;
        continue;
      }
      std::string value = store::EncodeNodeValue(new_it->second);
      const bool same = old_it != old_nodes.end() && old_it->first == new_it->first &&
                        store::EncodeNodeValue(old_it->second) == value;
      if (!same) {
        CheckStatus(batch.Put(families[kNodes], store::NodeKey(new_it->first, version), value),
                    "building the commit");
        ++info.nodes_written;
      }
      if (old_it != old_nodes.end() && old_it->first == new_it->first) ++old_it;
      ++new_it;
    }
    const auto& old_edges = head.edges();
    const auto& new_edges = effective->edges();
    auto old_edge = old_edges.begin();
    auto new_edge = new_edges.begin();
    while (old_edge != old_edges.end() || new_edge != new_edges.end()) {
      if (new_edge == new_edges.end() ||
          (old_edge != old_edges.end() && old_edge->first < new_edge->first)) {
        CheckStatus(batch.Put(families[kEdges], store::EdgeKey(old_edge->first, version),
                              store::TombstoneValue()),
                    "building the commit");
        ++info.edges_removed;
        ++old_edge;
        continue;
      }
      std::string value = store::EncodeEdgeValue(new_edge->second);
      const bool same = old_edge != old_edges.end() && old_edge->first == new_edge->first &&
                        store::EncodeEdgeValue(old_edge->second) == value;
      if (!same) {
        CheckStatus(batch.Put(families[kEdges], store::EdgeKey(new_edge->first, version), value),
                    "building the commit");
        ++info.edges_written;
      }
      if (old_edge != old_edges.end() && old_edge->first == new_edge->first) ++old_edge;
      ++new_edge;
    }
    try {
      WriteVersion(&batch, info, commit, *effective);
    } catch (...) {
      DropHead();
      throw;
    }
    head = *effective;
    head_model = head.embedding_model();
    return version;
  }

  MapVersion CommitChanges(const ChangeSet& changes, const CommitInfo& commit) {
    RequireWriter();
    EnsureHead();
    // The records the change can touch, with their values before it.
    std::map<NodeId, std::optional<std::string>> touched_nodes;
    std::map<EdgeKey, std::optional<std::string>> touched_edges;
    const auto remember_node = [&](NodeId id) {
      if (touched_nodes.count(id) != 0) return;
      const Node* node = head.FindNode(id);
      touched_nodes[id] = node == nullptr
                              ? std::nullopt
                              : std::optional<std::string>(store::EncodeNodeValue(*node));
    };
    const auto remember_edge = [&](EdgeKey key) {
      if (IsUndirected(key.type) && key.source > key.target) std::swap(key.source, key.target);
      if (touched_edges.count(key) != 0) return;
      const Edge* edge = head.FindEdge(key);
      touched_edges[key] = edge == nullptr
                               ? std::nullopt
                               : std::optional<std::string>(store::EncodeEdgeValue(*edge));
    };
    for (NodeId id : changes.remove_nodes) {
      remember_node(id);
      for (const Edge* edge : head.EdgesOf(id)) remember_edge(edge->key());
    }
    for (const Node& node : changes.upsert_nodes) remember_node(node.id);
    for (const EdgeKey& key : changes.remove_edges) remember_edge(key);
    for (const Edge& edge : changes.upsert_edges) remember_edge(edge.key());

    rocksdb::WriteBatch batch;
    VersionInfo info;
    const MapVersion version = latest + 1;
    try {
      ApplyChangeSet(changes, &head);
      for (const auto& [id, before] : touched_nodes) {
        const Node* node = head.FindNode(id);
        if (node == nullptr) {
          if (!before) continue;
          CheckStatus(
              batch.Put(families[kNodes], store::NodeKey(id, version), store::TombstoneValue()),
              "building the commit");
          ++info.nodes_removed;
          continue;
        }
        std::string value = store::EncodeNodeValue(*node);
        if (before && *before == value) continue;
        CheckStatus(batch.Put(families[kNodes], store::NodeKey(id, version), value),
                    "building the commit");
        ++info.nodes_written;
      }
      for (const auto& [key, before] : touched_edges) {
        const Edge* edge = head.FindEdge(key);
        if (edge == nullptr) {
          if (!before) continue;
          CheckStatus(
              batch.Put(families[kEdges], store::EdgeKey(key, version), store::TombstoneValue()),
              "building the commit");
          ++info.edges_removed;
          continue;
        }
        std::string value = store::EncodeEdgeValue(*edge);
        if (before && *before == value) continue;
        CheckStatus(batch.Put(families[kEdges], store::EdgeKey(key, version), value),
                    "building the commit");
        ++info.edges_written;
      }
      WriteVersion(&batch, info, commit, head);
    } catch (...) {
      // The cached head may be half changed: reload it on the next commit.
      DropHead();
      throw;
    }
    head_model = head.embedding_model();
    return version;
  }
};

MapStore::MapStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
MapStore::~MapStore() = default;

MapStoreOptions MapStore::WriteOptions() {
  MapStoreOptions options;
  options.mode = MapOpenMode::kReadWrite;
  return options;
}

bool MapStore::IsMap(const std::string& dir) {
  std::error_code error;
  return fs::is_regular_file(fs::path(dir) / kHeaderFile, error);
}

std::unique_ptr<MapStore> MapStore::Create(const std::string& dir, MapStoreOptions options) {
  options.Check();
  options.mode = MapOpenMode::kReadWrite;
  std::error_code error;
  if (fs::exists(dir, error)) {
    if (!fs::is_directory(dir, error)) Refuse(dir, "cannot create a map: it is a file");
    if (!fs::is_empty(dir, error)) {
      Refuse(dir, IsMap(dir) ? "a map already exists here"
                             : "cannot create a map: the directory is not empty");
    }
  }
  fs::create_directories(dir, error);
  if (error) Refuse(dir, "cannot create the map directory: " + error.message());

  auto impl = std::make_unique<Impl>();
  impl->path = dir;
  impl->options = options;
  rocksdb::Options db_options = MakeDbOptions(options);
  db_options.create_if_missing = true;
  db_options.create_missing_column_families = true;
  db_options.error_if_exists = true;
  const rocksdb::Status status =
      rocksdb::DB::Open(db_options, dir, FamilyDescriptors(db_options), &impl->families, &impl->db);
  impl->CheckStatus(status, "creating the map store");
  const std::string header = HeaderJson().dump();
  rocksdb::WriteBatch batch;
  impl->CheckStatus(batch.Put(impl->families[kMeta], kFormatKey, header), "creating the map");
  impl->CheckStatus(batch.Put(impl->families[kMeta], kLatestKey, EncodeU64(0)), "creating the map");
  rocksdb::WriteOptions write;
  write.sync = true;
  impl->CheckStatus(impl->db->Write(write, &batch), "creating the map");
  // The header file comes last: a crash before it leaves a directory that is
  // refused as "not an mcoo map", never a half-made map.
  WriteHeaderFile(dir, header);
  impl->head_loaded = true;
  return std::unique_ptr<MapStore>(new MapStore(std::move(impl)));
}

std::unique_ptr<MapStore> MapStore::Open(const std::string& dir, MapStoreOptions options) {
  options.Check();
  auto impl = std::make_unique<Impl>();
  impl->path = dir;
  impl->options = options;
  impl->format_version = CheckMapDirectory(dir);

  rocksdb::Options db_options = MakeDbOptions(options);
  std::vector<std::string> names;
  rocksdb::Status status = rocksdb::DB::ListColumnFamilies(db_options, dir, &names);
  if (!status.ok()) {
    if (status.IsPathNotFound() || status.IsNotFound()) {
      Refuse(dir,
             "corrupt map store: the RocksDB database is missing (" + StatusText(status) + ")");
    }
    Refuse(dir, "corrupt map store: " + StatusText(status));
  }
  for (const char* family : {kVersionsFamily, kNodesFamily, kEdgesFamily}) {
    if (std::find(names.begin(), names.end(), family) == names.end()) {
      Refuse(dir, std::string("corrupt map store: no column family '") + family + "'");
    }
  }
  if (options.mode == MapOpenMode::kReadWrite) {
    status = rocksdb::DB::Open(db_options, dir, FamilyDescriptors(db_options), &impl->families,
                               &impl->db);
    if (status.IsIOError() && ToLower(StatusText(status)).find("lock") != std::string::npos) {
      Refuse(dir, "the map is open for writing by another process (" + StatusText(status) + ")");
    }
  } else {
    db_options.max_open_files = -1;
    impl->secondary_path = (fs::temp_directory_path() / ReadSecondaryDirName()).string();
    status =
        rocksdb::DB::OpenAsSecondary(db_options, dir, impl->secondary_path,
                                     FamilyDescriptors(db_options), &impl->families, &impl->db);
  }
  if (!status.ok()) {
    impl->db = nullptr;
    Refuse(dir, (status.IsCorruption() ? "corrupt map store: " : "cannot open the map store: ") +
                    StatusText(status));
  }
  impl->CheckFormatRecord();
  impl->latest = impl->ReadLatest();
  return std::unique_ptr<MapStore>(new MapStore(std::move(impl)));
}

std::unique_ptr<MapStore> MapStore::OpenOrCreate(const std::string& dir, MapStoreOptions options) {
  std::error_code error;
  if (!fs::exists(dir, error) || (fs::is_directory(dir, error) && fs::is_empty(dir, error))) {
    return Create(dir, options);
  }
  options.mode = MapOpenMode::kReadWrite;
  return Open(dir, options);
}

const std::string& MapStore::path() const { return impl_->path; }
bool MapStore::read_only() const { return impl_->read_only(); }
int MapStore::format_version() const { return impl_->format_version; }

MapVersion MapStore::latest_version() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->latest;
}

std::vector<VersionInfo> MapStore::Log() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->ReadLog();
}

VersionInfo MapStore::GetVersionInfo(MapVersion version) const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->ReadVersionInfo(version);
}

SceneGraph MapStore::Load(MapVersion version) const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  if (!impl_->read_only() && impl_->head_loaded && version == impl_->latest && version > 0) {
    return impl_->head;
  }
  return impl_->LoadGraph(version);
}

SceneGraph MapStore::LoadLatest() const {
  MapVersion latest = latest_version();
  if (latest == 0) {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    SceneGraph empty;
    if (impl_->head_model) empty.SetEmbeddingModel(*impl_->head_model);
    return empty;
  }
  return Load(latest);
}

MapVersion MapStore::Commit(const SceneGraph& state, const CommitInfo& info) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->CommitState(state, info);
}

MapVersion MapStore::Commit(const ChangeSet& changes, const CommitInfo& info) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->CommitChanges(changes, info);
}

bool MapStore::Refresh() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  if (!impl_->read_only()) return false;
  rocksdb::Status status;
  // The writer may delete files while we catch up; a retry picks up the new
  // file set.
  for (int attempt = 0; attempt < 3; ++attempt) {
    status = impl_->db->TryCatchUpWithPrimary();
    if (status.ok()) break;
  }
  impl_->CheckStatus(status, "catching up with the writer");
  const MapVersion before = impl_->latest;
  impl_->latest = impl_->ReadLatest();
  return impl_->latest != before;
}

uint64_t MapStore::SizeOnDisk() const {
  uint64_t bytes = 0;
  std::error_code error;
  for (fs::recursive_directory_iterator it(impl_->path, error), end; !error && it != end;
       it.increment(error)) {
    if (it->is_regular_file(error)) bytes += it->file_size(error);
  }
  return bytes;
}

}  // namespace mcoo
