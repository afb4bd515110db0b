#pragma once

// A map opened for serving: the store (a read-only secondary instance) and
// query engines for the versions asked for, cached, so that requests share
// one loaded graph and its indexes. Versions committed by a writer while the
// service runs become visible at the next refresh: a background thread
// catches the store up every refresh_interval_s (a RocksDB catch-up reads
// the writer's MANIFEST and log, ~20 ms for a 1e5-object map, which must
// not stall requests), and a request naming a version newer than the last
// refresh catches up at once.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <future>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "graph/index/embedding_index.h"
#include "graph/store/map_store.h"
#include "query/query_engine.h"

namespace mcoo::query {

struct MapServiceOptions {
  // Seconds between MapStore::Refresh calls on the background thread (>= 0;
  // 0: no thread, a refresh at every request for the latest version).
  double refresh_interval_s = 1.0;
  // Loaded versions kept in memory, most recently used first (>= 1).
  size_t cached_versions = 4;
  // Build a newly loaded latest version's embedding indexes on a background
  // thread, so that the first embedding search does not wait for them.
  bool warm_up = false;
  // Bounds applied by every engine.
  QueryLimits limits;
  // Embedding index options of every engine.
  EmbeddingIndexOptions index;
  // Where engines keep built embedding indexes for the next start (empty:
  // nowhere; see QueryEngine).
  std::string index_cache_dir;

  // Throws InputError naming the violated constraint.
  void Check() const;
};

class MapService {
 public:
  MapService(std::unique_ptr<MapStore> store, MapServiceOptions options = {});
  // Stops the refresh thread; waits for warm-up threads.
  ~MapService();
  MapService(const MapService&) = delete;
  MapService& operator=(const MapService&) = delete;
  // Opens `map_dir` read-only.
  static std::unique_ptr<MapService> Open(const std::string& map_dir,
                                          MapServiceOptions options = {});

  // The engine of `version` (0: the latest known). Throws
  // InputError for an empty map and NotFoundError for a version the map
  // does not have. A version not in the cache is loaded without holding
  // the service's lock, so requests for cached versions are answered
  // meanwhile; concurrent requests for the same version share one load.
  std::shared_ptr<const QueryEngine> Engine(MapVersion version = 0);
  // Whether Engine(version) would answer at once: the version (0: the
  // latest known) is loaded, or does not exist (an error is
  // quick too). False while it still has to be loaded, and with
  // `with_indexes` also while its embedding indexes are being built.
  bool Ready(MapVersion version = 0, bool with_indexes = false);
  // The latest version known (as of the last refresh).
  MapVersion Latest();
  const MapStore& store() const { return *store_; }
  const MapServiceOptions& options() const { return options_; }

 private:
  // Catches the store up (lock not held: it takes milliseconds) and
  // publishes its latest version.
  void Refresh();
  // refresh_interval_s == 0: Refresh() now.
  void RefreshIfEveryRequest();
  void RefreshLoop();
  // Caches a loaded engine (lock held) and starts its warm-up.
  void Insert(MapVersion version, const std::shared_ptr<const QueryEngine>& engine);

  std::unique_ptr<MapStore> store_;
  MapServiceOptions options_;
  std::mutex mutex_;
  // The store's latest version as of the last refresh (read without
  // touching the store, whose lock a refresh holds).
  std::atomic<MapVersion> latest_{0};
  // The refresh thread and its stop signal.
  std::mutex refresh_mutex_;
  std::condition_variable refresh_wake_;
  bool stopping_ = false;
  std::thread refresher_;
  // Most recently used first.
  std::list<std::pair<MapVersion, std::shared_ptr<const QueryEngine>>> cache_;
  // Loads in progress, by version.
  std::map<MapVersion, std::shared_future<std::shared_ptr<const QueryEngine>>> loading_;
  // Warm-up threads and whether each has finished (finished ones are
  // joined when the next starts, so threads do not pile up per version).
  std::vector<std::pair<std::thread, std::shared_ptr<std::atomic<bool>>>> warmers_;
};

}  // namespace mcoo::query
