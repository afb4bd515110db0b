#include "query/query_client.h"

#include <httplib.h>

#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo::query {
namespace {

using nlohmann::json;

// The answer's JSON, or an InputError naming the request and what the
// server (or the connection) said.
json Answer(const httplib::Result& result, const std::string& what) {
  if (!result) {
    ThrowInputError(what, "no answer from the server (" + httplib::to_string(result.error()) + ")");
  }
  json body;
  try {
    body = json::parse(result->body);
  } catch (const json::parse_error&) {
    ThrowInputError(what, "HTTP " + std::to_string(result->status) + " with a non-JSON body");
  }
  if (result->status != 200) {
    std::string message = "HTTP " + std::to_string(result->status);
    if (body.contains("error") && body["error"].is_object() &&
        body["error"].value("message", std::string()) != "") {
      message = body["error"]["message"].get<std::string>() + " (" + message + ")";
    }
    throw InputError(what + ": " + message);
  }
  return body;
}

}  // namespace

struct QueryClient::Impl {
  std::string url;
  std::string prefix = "/api/v1/";
  std::unique_ptr<httplib::Client> client;
  QueryClientOptions options;
};

QueryClient::QueryClient(const std::string& url, QueryClientOptions options)
    : impl_(std::make_unique<Impl>()) {
  std::string base = Trim(url);
  if (EndsWith(base, "/")) base.pop_back();
  if (EndsWith(base, "/api/v1")) base.resize(base.size() - 7);
  if (!StartsWith(base, "http://") && !StartsWith(base, "https://")) {
    ThrowInputError("--server", "must be an http:// URL, got '" + url + "'");
  }
  if (base.find('/', base.find("//") + 2) != std::string::npos) {
    ThrowInputError("--server", "must be http://host:port (optionally /api/v1), got '" + url + "'");
  }
  impl_->url = base;
  impl_->options = options;
  impl_->client = std::make_unique<httplib::Client>(base);
  if (!impl_->client->is_valid()) ThrowInputError("--server", "cannot use URL '" + url + "'");
  impl_->client->set_connection_timeout(options.connect_timeout_s, 0);
  impl_->client->set_read_timeout(options.read_timeout_s, 0);
  impl_->client->set_tcp_nodelay(true);
  if (!options.token.empty()) impl_->client->set_bearer_token_auth(options.token);
}

QueryClient::~QueryClient() = default;

const std::string& QueryClient::url() const { return impl_->url; }

json QueryClient::Get(const std::string& path, const QueryParams& params) const {
  const std::string full = impl_->prefix + path;
  return Answer(
      impl_->client->Get(full, httplib::Params(params.begin(), params.end()), httplib::Headers()),
      impl_->url + full);
}

json QueryClient::Post(const std::string& path, const json& body) const {
  const std::string full = impl_->prefix + path;
  return Answer(impl_->client->Post(full, body.dump(), "application/json"), impl_->url + full);
}

}  // namespace mcoo::query
