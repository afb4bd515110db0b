#pragma once

#include <filesystem>
#include <map>
#include <string>

#include <Eigen/Core>

#include "slam/sequence/sequence.h"

namespace mcoo {

// KITTI odometry sequences (dataset/sequences/NN): calib.txt, times.txt
// (seconds, one line per frame), image_K/NNNNNN.png for K in 0..3, optional
// poses.txt (or ../../poses/NN.txt) as ground truth.
//
// Every image_K folder present becomes a rig camera named "camK" (in K
// order), a pinhole camera without distortion whose intrinsics come from the
// rectified projection P_K = K_K [I | t_K] and whose resolution is that of its
// first image. The body frame is KITTI's cam0 (the frame of poses.txt), so
// body_from_camK is a pure translation by -t_K = -K_K^-1 P_K(:, 3) (cam1 sits
// +0.54 m along x). Frame numbers are times.txt line indices from 0.
class KittiSequenceReader : public SequenceReader {
 public:
  KittiSequenceReader(const std::filesystem::path& root, const SequenceOptions& options);

  SequenceFormat format() const override { return SequenceFormat::kKitti; }
};

// Parses the P0..P3 lines of a KITTI calib.txt ("P0: 12 numbers", row-major
// 3x4); other keys (Tr, Tr_velo_to_cam, ...) are ignored. Throws InputError
// naming `source` and the line on a malformed P line.
std::map<int, Eigen::Matrix<double, 3, 4>> ParseKittiCalib(const std::string& text,
                                                           const std::string& source);

}  // namespace mcoo
