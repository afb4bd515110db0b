#include "slam/synthetic/road_network.h"

#include <cmath>
#include <limits>
#include <random>

#include "graph/util/error.h"
#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {

void RoadNetworkOptions::Check() const {
  if (columns < 3 || columns > 20) ThrowInputError("columns", "must be in [3, 20]");
  if (rows < 3 || rows > 20) ThrowInputError("rows", "must be in [3, 20]");
  if (!(road_width_m >= 6.0 && road_width_m <= 30.0)) {
    ThrowInputError("road_width_m", "must be in [6, 30]");
  }
  if (!(lane_width_m >= 2.5 && 2.0 * lane_width_m <= road_width_m)) {
    ThrowInputError("lane_width_m", "must be at least 2.5 and fit twice into road_width_m");
  }
  if (!(sidewalk_width_m >= 1.0 && sidewalk_width_m <= 10.0)) {
    ThrowInputError("sidewalk_width_m", "must be in [1, 10]");
  }
  if (!(kerb_height_m >= 0.0 && kerb_height_m <= 0.5)) {
    ThrowInputError("kerb_height_m", "must be in [0, 0.5]");
  }
  const double min_spacing = road_width_m + 2.0 * sidewalk_width_m + 10.0;
  if (!(min_spacing_m >= min_spacing)) {
    ThrowInputError("min_spacing_m",
                    "must leave a block of at least 10 m between the sidewalks (>= " +
                        std::to_string(min_spacing) + ")");
  }
  if (!(max_spacing_m >= min_spacing_m && max_spacing_m <= 500.0)) {
    ThrowInputError("max_spacing_m", "must be in [min_spacing_m, 500]");
  }
}

std::string_view IntersectionTypeName(IntersectionType type) {
  switch (type) {
    case IntersectionType::kFourWay:
      return "4-way";
    case IntersectionType::kT:
      return "T";
    case IntersectionType::kBend:
      return "L";
  }
  return "4-way";
}

RoadNetwork::RoadNetwork(const RoadNetworkOptions& options, uint64_t seed) : options_(options) {
  options_.Check();
  std::mt19937_64 rng(Mix64(seed, 0x726f616473ULL));  // "roads"
  std::uniform_real_distribution<double> spacing(options_.min_spacing_m, options_.max_spacing_m);
  double x = 0.0;
  for (int i = 0; i < options_.columns; ++i) {
    column_x_.push_back(x);
    x += spacing(rng);
  }
  double y = 0.0;
  for (int j = 0; j < options_.rows; ++j) {
    row_y_.push_back(y);
    y += spacing(rng);
  }

  for (int j = 0; j < options_.rows; ++j) {
    for (int i = 0; i < options_.columns; ++i) {
      Intersection node;
      node.id = static_cast<int>(intersections_.size());
      node.position = Eigen::Vector2d(column_x_[i], row_y_[j]);
      node.column = i;
      node.row = j;
      const bool boundary_x = i == 0 || i == options_.columns - 1;
      const bool boundary_y = j == 0 || j == options_.rows - 1;
      node.type = boundary_x && boundary_y   ? IntersectionType::kBend
                  : boundary_x || boundary_y ? IntersectionType::kT
                                             : IntersectionType::kFourWay;
      intersections_.push_back(node);
    }
  }

  static const char* kEastWestNames[] = {"Harbour Road", "Mill Street", "King Street",
                                         "Station Road", "Church Lane", "Park Avenue"};
  static const char* kNorthSouthNames[] = {"Elm Street", "Oak Avenue", "Maple Street",
                                           "Cedar Road", "Birch Lane", "Ash Grove"};
  auto add_segment = [&](int from, int to, bool east_west, const std::string& name) {
    RoadSegment segment;
    segment.id = static_cast<int>(segments_.size());
    segment.name = name;
    segment.from = from;
    segment.to = to;
    segment.east_west = east_west;
    segment.polyline = {intersections_[from].position, intersections_[to].position};
    segment.width_m = options_.road_width_m;
    intersections_[from].segments.push_back(segment.id);
    intersections_[to].segments.push_back(segment.id);
    segments_.push_back(std::move(segment));
  };
  auto street_name = [](const char* const* names, int index) {
    return index < 6 ? std::string(names[index])
                     : std::string(names[index % 6]) + " " + std::to_string(index / 6 + 1);
  };
  for (int j = 0; j < options_.rows; ++j) {
    for (int i = 0; i + 1 < options_.columns; ++i) {
      add_segment(IntersectionAt(i, j), IntersectionAt(i + 1, j), true,
                  street_name(kEastWestNames, j));
    }
  }
  for (int i = 0; i < options_.columns; ++i) {
    for (int j = 0; j + 1 < options_.rows; ++j) {
      add_segment(IntersectionAt(i, j), IntersectionAt(i, j + 1), false,
                  street_name(kNorthSouthNames, i));
    }
  }
}

int RoadNetwork::SegmentBetween(int a, int b) const {
  for (const int id : intersections_.at(a).segments) {
    const RoadSegment& segment = segments_[id];
    if ((segment.from == a && segment.to == b) || (segment.from == b && segment.to == a)) {
      return id;
    }
  }
  return -1;
}

std::vector<int> RoadNetwork::Neighbors(int id) const {
  std::vector<int> neighbors;
  for (const int segment_id : intersections_.at(id).segments) {
    const RoadSegment& segment = segments_[segment_id];
    neighbors.push_back(segment.from == id ? segment.to : segment.from);
  }
  return neighbors;
}

int RoadNetwork::NearestSegment(const Eigen::Vector2d& point, double* distance_m) const {
  int best = -1;
  double best_distance = std::numeric_limits<double>::infinity();
  for (const RoadSegment& segment : segments_) {
    const Eigen::Vector2d a = segment.polyline.front();
    const Eigen::Vector2d ab = segment.polyline.back() - a;
    const double t = std::clamp((point - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
    const double distance = (a + t * ab - point).norm();
    if (distance < best_distance) {
      best_distance = distance;
      best = segment.id;
    }
  }
  if (distance_m != nullptr) *distance_m = best_distance;
  return best;
}

}  // namespace mcoo::synthetic
