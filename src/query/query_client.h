#pragma once

// A small client for a running `mcoo serve` (used by `mcoo query --server`):
// JSON in, JSON out, server errors turned into InputError carrying the
// server's message. cpp-httplib stays behind the pimpl.

#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "query/query_api.h"

namespace mcoo::query {

struct QueryClientOptions {
  // Bearer token sent with every request ("" for none).
  std::string token;
  // Connect and read timeouts in seconds (>= 1).
  int connect_timeout_s = 5;
  int read_timeout_s = 30;
};

class QueryClient {
 public:
  // `url`: "http://host:port" (a trailing "/" or "/api/v1" is accepted).
  // Throws InputError for a malformed URL.
  explicit QueryClient(const std::string& url, QueryClientOptions options = {});
  ~QueryClient();

  // GET /api/v1/<path>?params, answering the JSON document.
  nlohmann::json Get(const std::string& path, const QueryParams& params = {}) const;
  // POST /api/v1/<path> with a JSON body.
  nlohmann::json Post(const std::string& path, const nlohmann::json& body) const;

  const std::string& url() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mcoo::query
