#include "slam/sequence/mask_codec.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <opencv2/imgproc.hpp>

#include "graph/util/error.h"

namespace mcoo {

cv::Mat DecodeRleMask(const RleMask& mask) {
  if (mask.height <= 0 || mask.width <= 0) {
    ThrowInputError("RLE mask", "height and width must be positive");
  }
  const uint64_t total = static_cast<uint64_t>(mask.height) * static_cast<uint64_t>(mask.width);
  uint64_t sum = 0;
  for (const uint32_t run : mask.counts) sum += run;
  if (sum != total) {
    ThrowInputError("RLE mask", "runs sum to " + std::to_string(sum) + " pixels, expected " +
                                    std::to_string(total));
  }
  // COCO runs are column-major: decode into the transposed image, then transpose.
  cv::Mat transposed(mask.width, mask.height, CV_8UC1, cv::Scalar(0));
  uint8_t* data = transposed.ptr<uint8_t>();
  uint64_t offset = 0;
  for (size_t i = 0; i < mask.counts.size(); ++i) {
    const uint32_t run = mask.counts[i];
    if (i % 2 == 1) std::fill(data + offset, data + offset + run, uint8_t{255});
    offset += run;
  }
  cv::Mat image;
  cv::transpose(transposed, image);
  return image;
}

RleMask EncodeRleMask(const cv::Mat& mask) {
  if (mask.empty() || mask.type() != CV_8UC1) {
    ThrowInputError("mask image", "expected a non-empty 8-bit single-channel image");
  }
  cv::Mat transposed;
  cv::transpose(mask, transposed);  // continuous, column-major order of `mask`
  RleMask rle;
  rle.height = mask.rows;
  rle.width = mask.cols;
  const uint8_t* data = transposed.ptr<uint8_t>();
  const size_t total = transposed.total();
  bool foreground = false;
  uint32_t run = 0;
  for (size_t i = 0; i < total; ++i) {
    const bool pixel = data[i] != 0;
    if (pixel != foreground) {
      rle.counts.push_back(run);
      run = 0;
      foreground = pixel;
    }
    ++run;
  }
  rle.counts.push_back(run);
  return rle;
}

std::vector<Polygon2d> MaskToContours(const cv::Mat& mask) {
  if (mask.empty() || mask.type() != CV_8UC1) {
    ThrowInputError("mask image", "expected a non-empty 8-bit single-channel image");
  }
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
  std::vector<std::pair<double, size_t>> by_area;
  for (size_t i = 0; i < contours.size(); ++i) {
    if (contours[i].size() >= 3) by_area.emplace_back(cv::contourArea(contours[i]), i);
  }
  std::stable_sort(by_area.begin(), by_area.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<Polygon2d> polygons;
  polygons.reserve(by_area.size());
  for (const auto& [area, index] : by_area) {
    Polygon2d polygon;
    polygon.reserve(contours[index].size());
    for (const cv::Point& point : contours[index]) polygon.emplace_back(point.x, point.y);
    polygons.push_back(std::move(polygon));
  }
  return polygons;
}

Polygon2d MaskToContour(const cv::Mat& mask) {
  std::vector<Polygon2d> contours = MaskToContours(mask);
  return contours.empty() ? Polygon2d() : std::move(contours.front());
}

cv::Mat ContourToMask(const Polygon2d& contour, int height, int width) {
  if (height <= 0 || width <= 0) ThrowInputError("contour mask", "size must be positive");
  cv::Mat mask(height, width, CV_8UC1, cv::Scalar(0));
  if (contour.size() < 3) return mask;
  constexpr int kShift = 8;  // sub-pixel vertices in 1/256 pixel
  std::vector<cv::Point> points;
  points.reserve(contour.size());
  // Clamped so that far-away vertices cannot overflow the fixed-point ints.
  constexpr double kLimit = 1 << 20;
  for (const Eigen::Vector2d& vertex : contour) {
    if (!vertex.allFinite()) continue;
    const double x = std::clamp(vertex.x(), -kLimit, kLimit);
    const double y = std::clamp(vertex.y(), -kLimit, kLimit);
    points.emplace_back(static_cast<int>(std::lround(x * (1 << kShift))),
                        static_cast<int>(std::lround(y * (1 << kShift))));
  }
  const cv::Point* polygon = points.data();
  const int count = static_cast<int>(points.size());
  if (count < 3) return mask;
  cv::fillPoly(mask, &polygon, &count, 1, cv::Scalar(255), cv::LINE_8, kShift);
  return mask;
}

}  // namespace mcoo
