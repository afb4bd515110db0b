#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "slam/sequence/sequence.h"

namespace mcoo {

// The native layout: rig.yaml (Kalibr camchain, see rig_io.h), frames.csv
// (`frame,timestamp_ns,<camera columns>`, image paths relative to the folder),
// optional perception/<frame>.json and groundtruth.tum. docs/sequences.md
// gives the validation rules.
class NativeSequenceReader : public SequenceReader {
 public:
  // Reads rig.yaml and frames.csv. Throws InputError naming the file (and line)
  // on a malformed header, an empty listing, or a bad line under kFail; bad
  // lines are reported and skipped otherwise.
  NativeSequenceReader(const std::filesystem::path& root, const SequenceOptions& options);

  SequenceFormat format() const override { return SequenceFormat::kNative; }
};

// One row of frames.csv.
struct NativeFrameRow {
  int64_t frame = 0;
  int64_t timestamp_ns = 0;
  std::vector<std::string> image_paths;  // one per rig camera, relative to the folder; "" = missing
};

// Writes frames.csv with a header naming the rig's cameras. Throws InputError
// when a row does not have one path per camera or a path contains a comma or newline.
void WriteFramesCsv(const std::filesystem::path& path, const Rig& rig,
                    const std::vector<NativeFrameRow>& rows);

}  // namespace mcoo
