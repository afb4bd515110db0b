#include "query/map_service.h"

#include <cmath>
#include <exception>

#include <spdlog/spdlog.h>

#include "graph/util/error.h"

namespace mcoo::query {

void MapServiceOptions::Check() const {
  if (!(refresh_interval_s >= 0.0) || !std::isfinite(refresh_interval_s)) {
    ThrowInputError("MapServiceOptions.refresh_interval_s", "must be finite and >= 0");
  }
  if (cached_versions < 1) ThrowInputError("MapServiceOptions.cached_versions", "must be >= 1");
  limits.Check();
  index.Check();
}

MapService::MapService(std::unique_ptr<MapStore> store, MapServiceOptions options)
    : store_(std::move(store)), options_(std::move(options)) {
  if (!store_) ThrowInputError("MapService", "no map store given");
  options_.Check();
  latest_ = store_->latest_version();
  if (options_.refresh_interval_s > 0.0) refresher_ = std::thread([this] { RefreshLoop(); });
}

MapService::~MapService() {
  {
    std::lock_guard<std::mutex> lock(refresh_mutex_);
    stopping_ = true;
  }
  refresh_wake_.notify_all();
  if (refresher_.joinable()) refresher_.join();
  for (auto& [thread, done] : warmers_) thread.join();
}

std::unique_ptr<MapService> MapService::Open(const std::string& map_dir,
                                             MapServiceOptions options) {
  MapStoreOptions store_options;
  store_options.mode = MapOpenMode::kReadOnly;
  return std::make_unique<MapService>(MapStore::Open(map_dir, store_options), std::move(options));
}

void MapService::Refresh() {
  store_->Refresh();
  // Two refreshes may race (the thread, a request for a newer version):
  // keep the newer.
  const MapVersion latest = store_->latest_version();
  MapVersion known = latest_;
  while (known < latest && !latest_.compare_exchange_weak(known, latest)) {
  }
}

void MapService::RefreshIfEveryRequest() {
  if (options_.refresh_interval_s == 0.0) Refresh();
}

void MapService::RefreshLoop() {
  const auto interval = std::chrono::duration<double>(options_.refresh_interval_s);
  std::unique_lock<std::mutex> lock(refresh_mutex_);
  while (!refresh_wake_.wait_for(lock, interval, [this] { return stopping_; })) {
    lock.unlock();
    try {
      Refresh();
    } catch (const std::exception& error) {
      // The store stays at the last version it read; try again later.
      spdlog::warn("map refresh failed: {}", error.what());
    }
    lock.lock();
  }
}

MapVersion MapService::Latest() {
  RefreshIfEveryRequest();
  return latest_;
}

bool MapService::Ready(MapVersion version, bool with_indexes) {
  RefreshIfEveryRequest();
  const MapVersion latest = latest_;
  if (version == 0) {
    version = latest;
    if (version == 0) return true;
  } else if (version > latest) {
    return false;  // Engine() refreshes the store first
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [cached, engine] : cache_) {
    if (cached == version) return !with_indexes || engine->IndexesReady();
  }
  return false;
}

std::shared_ptr<const QueryEngine> MapService::Engine(MapVersion version) {
  RefreshIfEveryRequest();
  if (version == 0) {
    version = latest_;
    if (version == 0) ThrowInputError(store_->path(), "the map is empty (nothing committed yet)");
  } else if (version > latest_) {
    Refresh();  // maybe committed since the last refresh
  }
  const MapVersion latest = latest_;
  if (version > latest) {
    throw NotFoundError(InputMessage("version", "no version " + std::to_string(version) +
                                                    " (the map has versions 1.." +
                                                    std::to_string(latest) + ")"));
  }
  std::unique_lock<std::mutex> lock(mutex_);
  for (auto it = cache_.begin(); it != cache_.end(); ++it) {
    if (it->first == version) {
      cache_.splice(cache_.begin(), cache_, it);
      return cache_.front().second;
    }
  }
  const auto pending = loading_.find(version);
  if (pending != loading_.end()) {
    // Another request is loading it: wait for that load, unlocked.
    const auto future = pending->second;
    lock.unlock();
    return future.get();
  }
  std::promise<std::shared_ptr<const QueryEngine>> promise;
  loading_.emplace(version, promise.get_future().share());
  lock.unlock();
  // Load unlocked (MapStore is thread-safe): a large version takes seconds.
  std::shared_ptr<const QueryEngine> engine;
  try {
    auto graph = std::make_shared<const SceneGraph>(store_->Load(version));
    engine = std::make_shared<const QueryEngine>(std::move(graph), version, options_.limits,
                                                 options_.index, options_.index_cache_dir);
  } catch (...) {
    promise.set_exception(std::current_exception());
    lock.lock();
    loading_.erase(version);
    throw;
  }
  promise.set_value(engine);
  lock.lock();
  loading_.erase(version);
  Insert(version, engine);
  return engine;
}

void MapService::Insert(MapVersion version, const std::shared_ptr<const QueryEngine>& engine) {
  cache_.emplace_front(version, engine);
  if (options_.warm_up && version == latest_) {
    // The thread shares the engine; an index build in progress only makes
    // a concurrent first search wait for it (up to its deadline).
    for (auto it = warmers_.begin(); it != warmers_.end();) {
      if (it->second->load()) {
        it->first.join();
        it = warmers_.erase(it);
      } else {
        ++it;
      }
    }
    auto done = std::make_shared<std::atomic<bool>>(false);
    warmers_.emplace_back(std::thread([engine, done] {
                            try {
                              engine->WarmUp();
                            } catch (const std::exception& error) {
                              // The first embedding search will report it.
                              spdlog::warn("embedding index warm-up failed: {}", error.what());
                            }
                            done->store(true);
                          }),
                          done);
  }
  while (cache_.size() > options_.cached_versions) cache_.pop_back();
}

}  // namespace mcoo::query
