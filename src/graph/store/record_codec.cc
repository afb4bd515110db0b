#include "graph/store/record_codec.h"

#include <cstring>
#include <limits>
#include <type_traits>

#include "graph/util/error.h"

namespace mcoo::store {
namespace {

static_assert(sizeof(float) == 4 && sizeof(double) == 8, "IEEE-754 floats expected");

void PutBigEndian64(std::string* out, uint64_t value) {
  for (int shift = 56; shift >= 0; shift -= 8) {
    out->push_back(static_cast<char>((value >> shift) & 0xFF));
  }
}

uint64_t GetBigEndian64(const char* data) {
  uint64_t value = 0;
  for (int i = 0; i < 8; ++i) value = (value << 8) | static_cast<uint8_t>(data[i]);
  return value;
}

// Little-endian writer (x86/ARM hosts are little-endian; values are copied
// byte for byte).
class Writer {
 public:
  explicit Writer(std::string* out) : out_(out) {}

  template <typename T>
  void Put(T value) {
    static_assert(std::is_arithmetic_v<T>);
    char bytes[sizeof(T)];
    std::memcpy(bytes, &value, sizeof(T));
    out_->append(bytes, sizeof(T));
  }
  void PutString(std::string_view text) {
    Put<uint32_t>(static_cast<uint32_t>(text.size()));
    out_->append(text.data(), text.size());
  }
  void PutVector3(const Eigen::Vector3d& v) {
    for (int i = 0; i < 3; ++i) Put<double>(v[i]);
  }
  void PutQuaternion(const Eigen::Quaterniond& q) {
    Put<double>(q.x());
    Put<double>(q.y());
    Put<double>(q.z());
    Put<double>(q.w());
  }
  void PutRaw(const void* data, size_t bytes) {
    out_->append(static_cast<const char*>(data), bytes);
  }
  void PutJson(const nlohmann::json& value) {
    if (value.is_null()) {
      Put<uint32_t>(0);
      return;
    }
    const std::vector<uint8_t> cbor = nlohmann::json::to_cbor(value);
    Put<uint32_t>(static_cast<uint32_t>(cbor.size()));
    PutRaw(cbor.data(), cbor.size());
  }

 private:
  std::string* out_;
};

class Reader {
 public:
  Reader(std::string_view data, const std::string& what) : data_(data), what_(what) {}

  template <typename T>
  T Get() {
    static_assert(std::is_arithmetic_v<T>);
    T value;
    std::memcpy(&value, Take(sizeof(T)), sizeof(T));
    return value;
  }
  std::string GetString() {
    const uint32_t size = Get<uint32_t>();
    return std::string(Take(size), size);
  }
  Eigen::Vector3d GetVector3() {
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) v[i] = Get<double>();
    return v;
  }
  Eigen::Quaterniond GetQuaternion() {
    const double x = Get<double>();
    const double y = Get<double>();
    const double z = Get<double>();
    const double w = Get<double>();
    return Eigen::Quaterniond(w, x, y, z);
  }
  void GetRaw(void* out, size_t bytes) { std::memcpy(out, Take(bytes), bytes); }
  nlohmann::json GetJson() {
    const uint32_t size = Get<uint32_t>();
    if (size == 0) return nullptr;
    const char* bytes = Take(size);
    try {
      return nlohmann::json::from_cbor(bytes, bytes + size);
    } catch (const nlohmann::json::exception& e) {
      Fail(std::string("bad metadata: ") + e.what());
    }
  }
  // Checks that a count of items of `item_bytes` each fits in what is left.
  size_t GetCount(size_t item_bytes) {
    const uint32_t count = Get<uint32_t>();
    if (item_bytes > 0 && count > (data_.size() - position_) / item_bytes) {
      Fail("count " + std::to_string(count) + " exceeds the record size");
    }
    return count;
  }
  void ExpectEnd() {
    if (position_ != data_.size()) {
      Fail(std::to_string(data_.size() - position_) + " trailing bytes");
    }
  }
  [[noreturn]] void Fail(const std::string& problem) const {
    ThrowInputError(what_, "corrupt record: " + problem);
  }

 private:
  const char* Take(size_t bytes) {
    if (bytes > data_.size() - position_) Fail("truncated");
    const char* at = data_.data() + position_;
    position_ += bytes;
    return at;
  }

  std::string_view data_;
  size_t position_ = 0;
  const std::string& what_;
};

constexpr uint8_t kNodeEncoding = 1;
constexpr uint8_t kEdgeEncoding = 1;

void EncodeAttributes(const Node& node, Writer* w) {
  switch (node.type()) {
    case NodeType::kEnvironment: {
      const auto& a = node.As<EnvironmentAttributes>();
      w->PutString(a.name);
      w->PutString(a.frame);
      break;
    }
    case NodeType::kSession: {
      const auto& a = node.As<SessionAttributes>();
      w->PutString(a.name);
      w->Put<int64_t>(a.start_ns);
      w->Put<int64_t>(a.end_ns);
      w->PutString(a.sequence);
      w->PutString(a.rig);
      break;
    }
    case NodeType::kRoadSegment: {
      const auto& a = node.As<RoadSegmentAttributes>();
      w->Put<uint32_t>(static_cast<uint32_t>(a.centerline.size()));
      for (const Eigen::Vector3d& p : a.centerline) w->PutVector3(p);
      w->Put<double>(a.width_m);
      w->PutString(a.name);
      break;
    }
    case NodeType::kIntersection: {
      const auto& a = node.As<IntersectionAttributes>();
      w->PutVector3(a.position);
      w->Put<double>(a.radius_m);
      w->PutString(a.name);
      break;
    }
    case NodeType::kObject: {
      const auto& a = node.As<ObjectAttributes>();
      w->PutVector3(a.center);
      w->PutVector3(a.semi_axes);
      w->PutQuaternion(a.rotation);
      w->PutString(a.label);
      w->Put<double>(a.label_score);
      w->Put<int64_t>(a.observation_count);
      w->Put<int64_t>(a.first_seen_ns);
      w->Put<int64_t>(a.last_seen_ns);
      w->Put<uint64_t>(a.session);
      break;
    }
    case NodeType::kSegment: {
      const auto& a = node.As<SegmentAttributes>();
      w->PutVector3(a.center);
      w->PutVector3(a.half_extent);
      w->PutString(a.label);
      w->Put<double>(a.label_score);
      w->Put<int64_t>(a.observation_count);
      w->Put<int64_t>(a.point_count);
      w->Put<uint64_t>(a.session);
      break;
    }
    case NodeType::kKeyframe: {
      const auto& a = node.As<KeyframeAttributes>();
      w->PutQuaternion(a.map_from_body.rotation);
      w->PutVector3(a.map_from_body.translation);
      w->Put<int64_t>(a.timestamp_ns);
      w->Put<uint64_t>(a.session);
      w->Put<int64_t>(a.frame_index);
      break;
    }
    case NodeType::kPointChunk: {
      // Columnar: positions, colours, labels, segments (compresses better).
      const auto& a = node.As<PointChunkAttributes>();
      w->Put<uint64_t>(a.keyframe);
      w->Put<uint8_t>(a.tile ? 1 : 0);
      if (a.tile) {
        for (int i = 0; i < 3; ++i) w->Put<int32_t>((*a.tile)[i]);
      }
      w->Put<uint32_t>(static_cast<uint32_t>(a.labels.size()));
      for (const std::string& label : a.labels) w->PutString(label);
      const size_t n = a.points.size();
      w->Put<uint32_t>(static_cast<uint32_t>(n));
      std::vector<float> positions(3 * n);
      std::vector<uint8_t> colours(3 * n);
      std::vector<uint16_t> labels(n);
      std::vector<uint64_t> segments(n);
      for (size_t i = 0; i < n; ++i) {
        const MapPoint& p = a.points[i];
        for (int k = 0; k < 3; ++k) {
          positions[3 * i + k] = p.position[k];
          colours[3 * i + k] = p.rgb[k];
        }
        labels[i] = p.label;
        segments[i] = p.segment;
      }
      w->PutRaw(positions.data(), positions.size() * sizeof(float));
      w->PutRaw(colours.data(), colours.size());
      w->PutRaw(labels.data(), labels.size() * sizeof(uint16_t));
      w->PutRaw(segments.data(), segments.size() * sizeof(uint64_t));
      break;
    }
  }
}

NodeAttributes DecodeAttributes(NodeType type, Reader* r) {
  switch (type) {
    case NodeType::kEnvironment: {
      EnvironmentAttributes a;
      a.name = r->GetString();
      a.frame = r->GetString();
      return a;
    }
    case NodeType::kSession: {
      SessionAttributes a;
      a.name = r->GetString();
      a.start_ns = r->Get<int64_t>();
      a.end_ns = r->Get<int64_t>();
      a.sequence = r->GetString();
      a.rig = r->GetString();
      return a;
    }
    case NodeType::kRoadSegment: {
      RoadSegmentAttributes a;
      const size_t n = r->GetCount(24);
      a.centerline.reserve(n);
      for (size_t i = 0; i < n; ++i) a.centerline.push_back(r->GetVector3());
      a.width_m = r->Get<double>();
      a.name = r->GetString();
      return a;
    }
    case NodeType::kIntersection: {
      IntersectionAttributes a;
      a.position = r->GetVector3();
      a.radius_m = r->Get<double>();
      a.name = r->GetString();
      return a;
    }
    case NodeType::kObject: {
      ObjectAttributes a;
      a.center = r->GetVector3();
      a.semi_axes = r->GetVector3();
      a.rotation = r->GetQuaternion();
      a.label = r->GetString();
      a.label_score = r->Get<double>();
      a.observation_count = r->Get<int64_t>();
      a.first_seen_ns = r->Get<int64_t>();
      a.last_seen_ns = r->Get<int64_t>();
      a.session = r->Get<uint64_t>();
      return a;
    }
    case NodeType::kSegment: {
      SegmentAttributes a;
      a.center = r->GetVector3();
      a.half_extent = r->GetVector3();
      a.label = r->GetString();
      a.label_score = r->Get<double>();
      a.observation_count = r->Get<int64_t>();
      a.point_count = r->Get<int64_t>();
      a.session = r->Get<uint64_t>();
      return a;
    }
    case NodeType::kKeyframe: {
      KeyframeAttributes a;
      const Eigen::Quaterniond rotation = r->GetQuaternion();
      const Eigen::Vector3d translation = r->GetVector3();
      a.map_from_body.rotation = rotation;
      a.map_from_body.translation = translation;
      a.timestamp_ns = r->Get<int64_t>();
      a.session = r->Get<uint64_t>();
      a.frame_index = r->Get<int64_t>();
      return a;
    }
    case NodeType::kPointChunk: {
      PointChunkAttributes a;
      a.keyframe = r->Get<uint64_t>();
      if (r->Get<uint8_t>() != 0) {
        Eigen::Vector3i tile;
        for (int i = 0; i < 3; ++i) tile[i] = r->Get<int32_t>();
        a.tile = tile;
      }
      const size_t label_count = r->GetCount(4);
      a.labels.reserve(label_count);
      for (size_t i = 0; i < label_count; ++i) a.labels.push_back(r->GetString());
      // 12 + 3 + 2 + 8 bytes per point.
      const size_t n = r->GetCount(25);
      std::vector<float> positions(3 * n);
      std::vector<uint8_t> colours(3 * n);
      std::vector<uint16_t> labels(n);
      std::vector<uint64_t> segments(n);
      r->GetRaw(positions.data(), positions.size() * sizeof(float));
      r->GetRaw(colours.data(), colours.size());
      r->GetRaw(labels.data(), labels.size() * sizeof(uint16_t));
      r->GetRaw(segments.data(), segments.size() * sizeof(uint64_t));
      a.points.resize(n);
      for (size_t i = 0; i < n; ++i) {
        MapPoint& p = a.points[i];
        for (int k = 0; k < 3; ++k) {
          p.position[k] = positions[3 * i + k];
          p.rgb[k] = colours[3 * i + k];
        }
        p.label = labels[i];
        p.segment = segments[i];
      }
      return a;
    }
  }
  r->Fail("unknown node type");
}

}  // namespace

std::string NodeKey(NodeId id, Version version) {
  std::string key;
  key.reserve(16);
  PutBigEndian64(&key, id);
  PutBigEndian64(&key, ~version);
  return key;
}

std::string EdgeKey(const mcoo::EdgeKey& edge, Version version) {
  std::string key;
  key.reserve(25);
  PutBigEndian64(&key, edge.source);
  PutBigEndian64(&key, edge.target);
  key.push_back(static_cast<char>(static_cast<uint8_t>(edge.type)));
  PutBigEndian64(&key, ~version);
  return key;
}

std::string VersionKey(Version version) {
  std::string key;
  PutBigEndian64(&key, version);
  return key;
}

bool DecodeNodeKey(std::string_view key, NodeId* id, Version* version) {
  if (key.size() != 16) return false;
  *id = GetBigEndian64(key.data());
  *version = ~GetBigEndian64(key.data() + 8);
  return true;
}

bool DecodeEdgeKey(std::string_view key, mcoo::EdgeKey* edge, Version* version) {
  if (key.size() != 25) return false;
  const std::optional<EdgeType> type = EdgeTypeFromCode(static_cast<uint8_t>(key[16]));
  if (!type) return false;
  edge->source = GetBigEndian64(key.data());
  edge->target = GetBigEndian64(key.data() + 8);
  edge->type = *type;
  *version = ~GetBigEndian64(key.data() + 17);
  return true;
}

bool DecodeVersionKey(std::string_view key, Version* version) {
  if (key.size() != 8) return false;
  *version = GetBigEndian64(key.data());
  return true;
}

std::string EncodeNodeValue(const Node& node) {
  std::string out;
  Writer w(&out);
  w.Put<uint8_t>(static_cast<uint8_t>(RecordKind::kPut));
  w.Put<uint8_t>(kNodeEncoding);
  w.Put<uint8_t>(static_cast<uint8_t>(node.type()));
  EncodeAttributes(node, &w);
  w.Put<uint32_t>(static_cast<uint32_t>(node.embedding.size()));
  w.PutRaw(node.embedding.data(), node.embedding.size() * sizeof(float));
  w.PutJson(node.metadata);
  return out;
}

std::string EncodeEdgeValue(const Edge& edge) {
  std::string out;
  Writer w(&out);
  w.Put<uint8_t>(static_cast<uint8_t>(RecordKind::kPut));
  w.Put<uint8_t>(kEdgeEncoding);
  w.Put<double>(edge.weight);
  w.Put<uint8_t>(edge.target_from_source ? 1 : 0);
  if (edge.target_from_source) {
    w.PutQuaternion(edge.target_from_source->rotation);
    w.PutVector3(edge.target_from_source->translation);
  }
  w.PutJson(edge.metadata);
  return out;
}

std::string TombstoneValue() { return std::string(1, static_cast<char>(RecordKind::kTombstone)); }

RecordKind ValueKind(std::string_view value) {
  if (!value.empty() && static_cast<uint8_t>(value[0]) == static_cast<uint8_t>(RecordKind::kPut)) {
    return RecordKind::kPut;
  }
  return RecordKind::kTombstone;
}

Node DecodeNodeValue(std::string_view value, NodeId id, const std::string& what) {
  Reader r(value, what);
  if (r.Get<uint8_t>() != static_cast<uint8_t>(RecordKind::kPut)) r.Fail("not a node value");
  if (r.Get<uint8_t>() != kNodeEncoding) r.Fail("unknown node encoding");
  const std::optional<NodeType> type = NodeTypeFromCode(r.Get<uint8_t>());
  if (!type) r.Fail("unknown node type");
  Node node(id, DecodeAttributes(*type, &r));
  const size_t dimension = r.GetCount(sizeof(float));
  node.embedding.resize(dimension);
  r.GetRaw(node.embedding.data(), dimension * sizeof(float));
  node.metadata = r.GetJson();
  r.ExpectEnd();
  return node;
}

Edge DecodeEdgeValue(std::string_view value, const mcoo::EdgeKey& key, const std::string& what) {
  Reader r(value, what);
  if (r.Get<uint8_t>() != static_cast<uint8_t>(RecordKind::kPut)) r.Fail("not an edge value");
  if (r.Get<uint8_t>() != kEdgeEncoding) r.Fail("unknown edge encoding");
  Edge edge(key.source, key.target, key.type, r.Get<double>());
  if (r.Get<uint8_t>() != 0) {
    const Eigen::Quaterniond rotation = r.GetQuaternion();
    const Eigen::Vector3d translation = r.GetVector3();
    Rigid3d pose;
    pose.rotation = rotation;
    pose.translation = translation;
    edge.target_from_source = pose;
  }
  edge.metadata = r.GetJson();
  r.ExpectEnd();
  return edge;
}

}  // namespace mcoo::store
