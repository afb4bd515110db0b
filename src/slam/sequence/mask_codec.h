#pragma once

#include <vector>

#include <opencv2/core/mat.hpp>

#include "slam/sequence/perception.h"

namespace mcoo {

// Conversions between perception masks (COCO RLE), images and contours.
// Mask images are CV_8UC1 with 255 for foreground and 0 for background; any
// non-zero pixel of an input mask counts as foreground.

// Decodes an RLE mask to a height x width image. Throws InputError when the
// runs do not sum to height * width.
cv::Mat DecodeRleMask(const RleMask& mask);

// Encodes a single-channel 8-bit mask image (non-zero = foreground). Throws
// InputError for any other image type or an empty image.
RleMask EncodeRleMask(const cv::Mat& mask);

// The outer boundaries of the mask's connected regions (cv::findContours,
// external contours only, no approximation beyond collinear points), largest
// area first. Points are pixel centres.
std::vector<Polygon2d> MaskToContours(const cv::Mat& mask);

// The outer boundary of the largest region; empty when the mask is empty.
Polygon2d MaskToContour(const cv::Mat& mask);

// Fills a polygon (sub-pixel vertices) into a new height x width mask image.
cv::Mat ContourToMask(const Polygon2d& contour, int height, int width);

}  // namespace mcoo
