#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "slam/rig/rig.h"
#include "slam/sequence/perception.h"

namespace mcoo::synthetic {

// The mistakes of a Grounding DINO + SAM2 style stage, injected on top of
// perfect detections derived from rendered instance ids. Every rate is
// realised statistically (tests check the produced rates against these).
struct PerceptionErrorOptions {
  double miss_rate = 0.08;             // P(a detectable object is not detected in one image)
  double false_positive_rate = 0.3;    // mean number of false detections per image (Poisson)
  double label_confusion_rate = 0.05;  // P(a detection carries the label of a similar class)
  double track_switch_rate = 0.01;     // P(per detection of a continued track) of a new track id
  // P(per image) that two tracked objects of one class whose visible boxes
  // overlap (by at least a quarter of the smaller box) exchange their track
  // ids, the identity swap of a tracker at an occlusion; kept from then on.
  double track_swap_rate = 0.0;
  double contour_noise_px = 0.8;       // std-dev of Gaussian noise on each contour vertex, pixels
  double bbox_noise_px = 0.5;          // std-dev of Gaussian noise on each box edge, pixels
  // P(a detection whose mask touches the image border is cut back from that
  // border by 15-45% of its extent), like masks that stop short at the edge.
  double truncation_rate = 0.3;

  // No errors at all (mcoo synth --perfect).
  static PerceptionErrorOptions None();

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// Parses rates from YAML or JSON: a mapping of the field names above to
// numbers, e.g. {"miss_rate": 0.1, "false_positive_rate": 0.5}. Rates not
// listed are zero, so a file describes all the errors it wants. Unknown keys
// and non-numbers are errors naming `source` and the key.
PerceptionErrorOptions ParsePerceptionErrorOptions(const std::string& text,
                                                   const std::string& source);
PerceptionErrorOptions ReadPerceptionErrorOptions(const std::filesystem::path& path);

// Per-detection embeddings in the synthetic embedding model
// (mcoo-synthetic-class-v1, see gt_scene_graph.h), standing in for the CLIP
// features of each detection's crop. A true detection carries its object's
// instance embedding (SyntheticInstanceEmbedding with `world_seed`, the
// vector the ground-truth map gives that object) plus per-view Gaussian
// noise of norm ~`view_spread` for a large detection, up to 2.5 times that
// for the smallest (small crops give noisier features), renormalized; a
// label confusion keeps the embedding of what the crop shows. A false
// positive carries the embedding of a background class (building, road,
// sidewalk, grass: unrelated to every object class). Drawn from their own
// random streams, so turning embeddings on changes nothing else.
struct DetectionEmbeddingOptions {
  int dimension = 0;              // 0 = no embeddings
  double instance_spread = 0.35;  // as GtSceneGraphOptions::embedding_spread
  double view_spread = 0.25;
  uint64_t world_seed = 1;  // the synth seed (the ground-truth map's instance embeddings)

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

struct PerceptionSimOptions {
  PerceptionErrorOptions errors;  // what goes wrong
  DetectionEmbeddingOptions embeddings;
  int min_area_px = 40;      // objects with fewer visible pixels in an image are not detectable
  bool write_masks = false;  // also attach each detection's RLE mask
  uint64_t seed = 1;         // all random decisions derive from it (and frame, camera, object)

  // Throws InputError naming the field that is out of range.
  void Check() const;
};

// Counts of what the simulator produced, per configured error.
struct PerceptionStats {
  int64_t images = 0;
  int64_t detectable = 0;  // objects with >= min_area_px visible pixels, per image
  int64_t missed = 0;
  int64_t detections = 0;  // detections written, false positives included
  int64_t false_positives = 0;
  int64_t label_confusions = 0;
  int64_t track_continuations = 0;  // detections of objects already tracked in that camera
  int64_t track_switches = 0;
  int64_t swap_candidates = 0;  // per image, pairs of continued same-class tracks that overlap
  int64_t track_swaps = 0;
  int64_t border_touching = 0;  // true detections whose mask touches the image border
  int64_t truncated = 0;
  int64_t embeddings = 0;  // detections given an embedding
};

// Turns per-camera instance-id images (CV_32SC1, object id >= 1, anything
// else = no object) into perception the way a detector + segmenter + tracker
// would report it: label, score, box, outer contour of the visible mask
// (cv::findContours), per-camera track ids that persist while the object
// stays visible, and a view group shared by the detections of one object
// across the cameras of a frame. The ground-truth instance and class go into
// the separate `gt` field that the SLAM never reads.
class PerceptionSimulator {
 public:
  // `labels[id - 1]` is the class of instance `id`; `rig` gives the image
  // sizes, camera names and valid lens regions (for false positives).
  PerceptionSimulator(const Rig& rig, std::vector<std::string> labels,
                      const PerceptionSimOptions& options);

  // Detections of one multi-frame; frames must come in increasing order.
  FramePerception Process(int64_t frame, int64_t timestamp_ns,
                          const std::vector<cv::Mat>& instance_ids);

  const PerceptionStats& stats() const { return stats_; }

 private:
  struct Track {
    int64_t track_id = 0;
    int64_t last_visible_frame = -1;
  };
  struct CameraState {
    std::map<int64_t, Track> tracks;  // by instance id
    int64_t next_track_id = 1;
  };

  // Visible pixels of one instance in one image.
  struct Footprint {
    int64_t area = 0;
    int x0 = 0;
    int y0 = 0;
    int x1 = -1;  // inclusive
    int y1 = -1;
  };

  // Identity swaps (track_swap_rate) among the continued tracks of `order`
  // (the image's detectable objects), from the footprints of this image.
  void SwapTracks(int64_t frame, size_t camera, int64_t previous_frame,
                  const std::vector<int64_t>& order, CameraState* state);

  // The embedding of a detection of instance `id` (0: a false positive)
  // with `area_term` in (0, 1] (1 for large detections).
  std::vector<float> DetectionEmbedding(int64_t frame, size_t camera, int64_t id, int64_t k,
                                        double area_term);

  const Rig& rig_;
  std::vector<std::string> labels_;
  std::vector<Footprint> footprints_;  // scratch, per image
  PerceptionSimOptions options_;
  std::vector<CameraState> cameras_;
  int64_t last_frame_ = -1;
  PerceptionStats stats_;
  std::map<int64_t, std::vector<float>> instance_embeddings_;  // by instance id
};

}  // namespace mcoo::synthetic
