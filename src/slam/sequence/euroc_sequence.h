#pragma once

#include <filesystem>

#include "slam/sequence/sequence.h"

namespace mcoo {

// EuRoC/ASL folders: mav0/camK/data.csv (`#timestamp [ns],filename`),
// mav0/camK/sensor.yaml and mav0/camK/data/<filename>, for K = 0, 1, ...
// while camK/data.csv exists; camK becomes rig camera K (named "camK"). The
// root may be the dataset folder or mav0 itself.
//
// cam0 is the reference stream: each cam0 image makes one multi-frame (frame
// number = its data row, counted from 0) and every other camera contributes
// its image nearest in time when within options.max_timestamp_skew_ns. cam0
// images with no partner and camK images matched to no cam0 image are
// reported; the policy applies (skip_frame drops the multi-frame, fail
// throws, allow_partial keeps it with that camera empty). Ground truth is
// mav0/state_groundtruth_estimate0/data.csv when present; perception files
// are read from perception/ beside mav0 or inside it.
class EurocSequenceReader : public SequenceReader {
 public:
  EurocSequenceReader(const std::filesystem::path& root, const SequenceOptions& options);

  SequenceFormat format() const override { return SequenceFormat::kEuroc; }
};

}  // namespace mcoo
