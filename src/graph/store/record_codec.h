#pragma once

// Binary encodings of the records a MapStore writes (see docs/map_format.md).
// Keys are big-endian so that RocksDB's bytewise order sorts them by id and
// then by version, newest first; values are little-endian. Exposed for the
// store and its tests; other modules use MapStore.

#include <cstdint>
#include <string>
#include <string_view>

#include "graph/scene/node.h"

namespace mcoo::store {

// The version every record key carries: 1..2^64-1.
using Version = uint64_t;

// First byte of every node and edge value.
enum class RecordKind : uint8_t {
  kPut = 1,        // the node/edge exists from this version on, with this value
  kTombstone = 2,  // the node/edge was removed at this version
};

// nodes column family: BE64(id) BE64(~version): 16 bytes.
std::string NodeKey(NodeId id, Version version);
// edges column family: BE64(source) BE64(target) u8(type) BE64(~version): 25 bytes.
std::string EdgeKey(const mcoo::EdgeKey& key, Version version);
// versions column family: BE64(version).
std::string VersionKey(Version version);

// Decoders return false for a key of the wrong size.
bool DecodeNodeKey(std::string_view key, NodeId* id, Version* version);
bool DecodeEdgeKey(std::string_view key, mcoo::EdgeKey* edge, Version* version);
bool DecodeVersionKey(std::string_view key, Version* version);

// Values: RecordKind then, for kPut, the encoded node/edge.
std::string EncodeNodeValue(const Node& node);
std::string EncodeEdgeValue(const Edge& edge);
std::string TombstoneValue();

RecordKind ValueKind(std::string_view value);

// Decode a kPut value; throw InputError("<what>: corrupt record: ...") on
// malformed input, naming `what` (e.g. the map path and key).
Node DecodeNodeValue(std::string_view value, NodeId id, const std::string& what);
Edge DecodeEdgeValue(std::string_view value, const mcoo::EdgeKey& key, const std::string& what);

}  // namespace mcoo::store
