#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

namespace mcoo::synthetic {

// The street layout of the synthetic town: `columns` north-south streets and
// `rows` east-west streets on an irregular grid (spacings drawn from the
// seed). Interior crossings are 4-way intersections, crossings on the
// boundary are T junctions, the four corners are bends. World frame: x east,
// y north, z up, metres; the road surface is z = 0.
struct RoadNetworkOptions {
  int columns = 4;                // north-south streets (>= 3)
  int rows = 3;                   // east-west streets (>= 3)
  double min_spacing_m = 38.0;    // shortest distance between parallel street centrelines
  double max_spacing_m = 46.0;    // longest distance between parallel street centrelines
  double road_width_m = 12.0;     // kerb to kerb: two driving lanes and two parking strips
  double lane_width_m = 3.5;      // one driving lane; the rest up to the kerb is parking
  double sidewalk_width_m = 4.0;  // kerb to building line
  double kerb_height_m = 0.15;    // sidewalks and blocks are raised by this much

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

enum class IntersectionType {
  kFourWay,  // "4-way"
  kT,        // "T"
  kBend,     // "L": two streets meeting at a corner of the grid
};
std::string_view IntersectionTypeName(IntersectionType type);

struct Intersection {
  int id = 0;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // centre, world x/y
  IntersectionType type = IntersectionType::kFourWay;
  int column = 0;             // index of the north-south street
  int row = 0;                // index of the east-west street
  std::vector<int> segments;  // ids of the segments that end here
};

// A street between two neighbouring intersections (centreline polyline).
struct RoadSegment {
  int id = 0;
  std::string name;                       // street name, shared by the segments of one street
  int from = 0;                           // intersection id (west or south end)
  int to = 0;                             // intersection id (east or north end)
  bool east_west = true;                  // direction of the street
  std::vector<Eigen::Vector2d> polyline;  // centreline from `from` to `to`
  double width_m = 0.0;                   // kerb to kerb

  double length() const { return (polyline.back() - polyline.front()).norm(); }
  // Unit direction from `from` to `to`.
  Eigen::Vector2d direction() const { return (polyline.back() - polyline.front()).normalized(); }
};

class RoadNetwork {
 public:
  RoadNetwork() = default;
  RoadNetwork(const RoadNetworkOptions& options, uint64_t seed);

  const RoadNetworkOptions& options() const { return options_; }
  const std::vector<double>& column_x() const { return column_x_; }  // x of north-south streets
  const std::vector<double>& row_y() const { return row_y_; }        // y of east-west streets
  const std::vector<Intersection>& intersections() const { return intersections_; }
  const std::vector<RoadSegment>& segments() const { return segments_; }
  double half_width() const { return 0.5 * options_.road_width_m; }

  // The intersection at grid position (column, row).
  int IntersectionAt(int column, int row) const { return row * options_.columns + column; }
  // The segment joining two neighbouring intersections, or -1.
  int SegmentBetween(int a, int b) const;
  // The intersections one segment away from `id`.
  std::vector<int> Neighbors(int id) const;
  // The segment whose centreline is nearest to a point; its distance in
  // `distance_m` when not null.
  int NearestSegment(const Eigen::Vector2d& point, double* distance_m = nullptr) const;

 private:
  RoadNetworkOptions options_;
  std::vector<double> column_x_;
  std::vector<double> row_y_;
  std::vector<Intersection> intersections_;
  std::vector<RoadSegment> segments_;
};

}  // namespace mcoo::synthetic
