#pragma once

// The versioned, persistent map: a directory holding a RocksDB database (see
// docs/map_format.md for the key schema).
//
// Writing (mcoo run, synth --gt-map, merge, edits):
//
//   auto store = MapStore::OpenOrCreate("maps/demo");
//   SceneGraph graph = store->LoadLatest();        // empty for a new map
//   ... add / update / remove nodes and edges ...
//   MapVersion v = store->Commit(graph, {"run", "drive-01"});
//
// Commit writes only the nodes and edges that differ from the latest
// version, plus one version record, in a single atomic RocksDB WriteBatch
// (synced to disk): a crash at any point leaves the previous version intact,
// and the new one either fully present or absent. Every earlier version stays
// readable: Load(n) returns exactly the graph committed as version n.
//
// Reading while another process writes (mcoo serve): open kReadOnly (a
// RocksDB secondary instance, which never blocks the writer) and call
// Refresh() to see versions committed since.
//
// A MapStore is safe to use from several threads; a process may hold many
// readers, but only one writer per map exists at a time (a second writer is
// refused with a clear message).

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "graph/scene/scene_graph.h"
#include "graph/trajectory/trajectory_io.h"

namespace mcoo {

// Map versions count from 1; 0 means "nothing committed yet".
using MapVersion = uint64_t;

// The on-disk format this build writes and the newest it reads.
constexpr int kMapFormatVersion = 1;

// Why a version was made; recorded with it and listed by `mcoo log`.
struct CommitInfo {
  CommitInfo() = default;
  // Allows CommitInfo{"run", "drive-01"} (the other fields defaulted).
  CommitInfo(std::string command_in, std::string session_in = "", TimestampNs time_ns_in = 0,
             std::string message_in = "")
      : command(std::move(command_in)),
        session(std::move(session_in)),
        time_ns(time_ns_in),
        message(std::move(message_in)) {}

  // The command that made the version: "run", "merge", "synth", "edit", ...
  std::string command;
  // The session the version came from (its name), or "".
  std::string session;
  // Commit time; 0 means now.
  TimestampNs time_ns = 0;
  // Optional free text.
  std::string message;
};

// One entry of the version history.
struct VersionInfo {
  MapVersion version = 0;
  TimestampNs time_ns = 0;
  std::string command;
  std::string session;
  std::string message;
  // Size of the graph at this version.
  size_t node_count = 0;
  size_t edge_count = 0;
  // What the commit wrote (the delta).
  size_t nodes_written = 0;
  size_t nodes_removed = 0;
  size_t edges_written = 0;
  size_t edges_removed = 0;
  // Node counts by type name ("object": 12, ...), types with 0 omitted.
  std::vector<std::pair<std::string, size_t>> node_type_counts;
  std::optional<EmbeddingModel> embedding_model;

  nlohmann::json ToJson() const;
  static VersionInfo FromJson(const nlohmann::json& json);
};

// An edit of the latest version: what to add or replace and what to remove.
// Removing a node removes its edges too.
struct ChangeSet {
  std::vector<Node> upsert_nodes;
  std::vector<NodeId> remove_nodes;
  std::vector<Edge> upsert_edges;
  std::vector<EdgeKey> remove_edges;
  // Sets the embedding model (refused if it differs while embeddings exist).
  std::optional<EmbeddingModel> embedding_model;

  bool empty() const {
    return upsert_nodes.empty() && remove_nodes.empty() && upsert_edges.empty() &&
           remove_edges.empty() && !embedding_model;
  }
};

// Applies `changes` to `graph` in order: model, node removals, node upserts,
// edge removals, edge upserts. Throws InputError (graph partly changed) when
// a change is invalid.
void ApplyChangeSet(const ChangeSet& changes, SceneGraph* graph);

enum class MapOpenMode {
  kReadOnly,   // a secondary instance: sees the writer's commits after Refresh()
  kReadWrite,  // the one writer
};

struct MapStoreOptions {
  // How to open an existing map.
  MapOpenMode mode = MapOpenMode::kReadOnly;
  // fsync the write-ahead log at every commit, so that a committed version
  // survives a power loss, not only a process crash. Tests may turn it off.
  bool sync = true;
  // RocksDB memtable size in MiB (large commits: bigger is faster); [1, 4096].
  int write_buffer_mib = 64;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

class MapStore {
 public:
  // Creates a new, empty map (no versions) in `dir`, which must not exist or
  // be an empty directory. Opens it for writing.
  static std::unique_ptr<MapStore> Create(const std::string& dir,
                                          MapStoreOptions options = WriteOptions());
  // Opens an existing map. Throws InputError naming `dir` when it does not
  // exist, is not an mcoo map, has a newer format, is corrupt, or (kReadWrite)
  // is already open for writing by another process.
  static std::unique_ptr<MapStore> Open(const std::string& dir, MapStoreOptions options = {});
  // Opens `dir` for writing, creating the map when `dir` is absent or empty.
  static std::unique_ptr<MapStore> OpenOrCreate(const std::string& dir,
                                                MapStoreOptions options = WriteOptions());
  // True when `dir` holds a map header (a cheap check; Open validates fully).
  static bool IsMap(const std::string& dir);
  // Default options with mode kReadWrite.
  static MapStoreOptions WriteOptions();

  ~MapStore();
  MapStore(const MapStore&) = delete;
  MapStore& operator=(const MapStore&) = delete;

  const std::string& path() const;
  bool read_only() const;
  // The format version in the map's header.
  int format_version() const;

  // The newest committed version (0 for a new map). For readers, as of the
  // last Refresh().
  MapVersion latest_version() const;
  // All versions, oldest first.
  std::vector<VersionInfo> Log() const;
  // Throws InputError when `version` is not in [1, latest_version()].
  VersionInfo GetVersionInfo(MapVersion version) const;

  // The graph exactly as committed in `version` (1..latest_version()).
  // Throws InputError for other versions or corrupt records.
  SceneGraph Load(MapVersion version) const;
  // Load(latest_version()), or an empty graph for a map without versions.
  SceneGraph LoadLatest() const;

  // Commits `state` as the next version: writes the nodes and edges that
  // differ from the latest version and tombstones for those that are gone.
  // Returns the new version. Throws InputError when opened read-only.
  MapVersion Commit(const SceneGraph& state, const CommitInfo& info);
  // Commits the latest version with `changes` applied. Throws InputError
  // (nothing written) when a change is invalid.
  MapVersion Commit(const ChangeSet& changes, const CommitInfo& info);

  // Readers: catch up with the writer. Returns true when new versions became
  // visible. Writers: no-op, false.
  bool Refresh();

  // Bytes the map directory takes on disk.
  uint64_t SizeOnDisk() const;

 private:
  struct Impl;
  explicit MapStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Parses a --version argument against a map: an integer in [1, latest].
// Throws InputError naming `what` (the flag) and the valid range otherwise.
MapVersion ParseMapVersion(const std::string& text, MapVersion latest, const std::string& what);

}  // namespace mcoo
