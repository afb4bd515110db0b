#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "graph/util/error.h"
#include "slam/objects/object_embedding.h"
#include "slam/rig/rig_presets.h"
#include "slam/sequence/perception.h"
#include "slam/synthetic/gt_scene_graph.h"
#include "slam/synthetic/object_catalog.h"
#include "slam/synthetic/perception_sim.h"
#include "slam/synthetic/synthetic_math.h"
#include "test_util.h"

namespace mcoo::synthetic {
namespace {

using ::mcoo::objects::EmbeddingCosine;

constexpr int kWidth = 160;
constexpr int kHeight = 120;
constexpr int kObjects = 30;

// Ground truth independent of the renderer: discs and boxes that drift
// through two cameras, leaving and re-entering the images, overlapping.
class MovingShapes {
 public:
  explicit MovingShapes(uint64_t seed) {
    Random rng(seed);
    for (int i = 0; i < kObjects; ++i) {
      Shape shape;
      shape.x = rng.Uniform(-20, kWidth + 20);
      shape.y = rng.Uniform(-10, kHeight + 10);
      shape.vx = rng.Uniform(-2.5, 2.5);
      shape.vy = rng.Uniform(-1.0, 1.0);
      shape.radius = rng.Uniform(5, 18);
      shape.box = rng.Chance(0.5);
      shapes_.push_back(shape);
    }
  }

  // Instance ids 1..kObjects (later ones in front), -1 elsewhere.
  cv::Mat Render(int frame, int camera) const {
    cv::Mat ids(kHeight, kWidth, CV_32SC1, cv::Scalar(-1));
    for (int i = 0; i < kObjects; ++i) {
      const Shape& s = shapes_[i];
      const double span_x = kWidth + 60.0;
      const double span_y = kHeight + 40.0;
      double x = s.x + s.vx * frame + camera * 40.0;
      double y = s.y + s.vy * frame;
      x = std::fmod(std::fmod(x + 30.0, span_x) + span_x, span_x) - 30.0;
      y = std::fmod(std::fmod(y + 20.0, span_y) + span_y, span_y) - 20.0;
      if (s.box) {
        cv::rectangle(
            ids, cv::Point(static_cast<int>(x - s.radius), static_cast<int>(y - 0.6 * s.radius)),
            cv::Point(static_cast<int>(x + s.radius), static_cast<int>(y + 0.6 * s.radius)),
            cv::Scalar(i + 1), cv::FILLED);
      } else {
        cv::circle(ids, cv::Point(static_cast<int>(x), static_cast<int>(y)),
                   static_cast<int>(s.radius), cv::Scalar(i + 1), cv::FILLED);
      }
    }
    return ids;
  }

 private:
  struct Shape {
    double x, y, vx, vy, radius;
    bool box;
  };
  std::vector<Shape> shapes_;
};

struct Visible {
  int64_t area = 0;
  bool left = false, top = false, right = false, bottom = false;
  int x0 = 1 << 30, y0 = 1 << 30, x1 = -1, y1 = -1;  // box of the visible pixels, inclusive
};

std::map<int64_t, Visible> VisibleObjects(const cv::Mat& ids) {
  std::map<int64_t, Visible> visible;
  for (int y = 0; y < ids.rows; ++y) {
    for (int x = 0; x < ids.cols; ++x) {
      const int id = ids.at<int32_t>(y, x);
      if (id < 1) continue;
      Visible& v = visible[id];
      ++v.area;
      v.x0 = std::min(v.x0, x);
      v.y0 = std::min(v.y0, y);
      v.x1 = std::max(v.x1, x);
      v.y1 = std::max(v.y1, y);
      v.left |= x == 0;
      v.top |= y == 0;
      v.right |= x == ids.cols - 1;
      v.bottom |= y == ids.rows - 1;
    }
  }
  return visible;
}

std::vector<std::string> Labels() {
  std::vector<std::string> labels;
  for (int i = 0; i < kObjects; ++i) {
    labels.push_back(ObjectClasses()[i % ObjectClasses().size()].name);
  }
  return labels;
}

Rig TwoCameras() {
  RigPresetOptions options;
  options.preset = "stereo";
  options.width = kWidth;
  options.height = kHeight;
  return MakeRigPreset(options);
}

// Runs the simulator over the moving shapes and keeps all output.
std::vector<FramePerception> Simulate(const PerceptionSimOptions& options, int frames,
                                      std::vector<std::string> labels = Labels(),
                                      PerceptionStats* stats = nullptr) {
  const Rig rig = TwoCameras();
  const MovingShapes shapes(17);
  PerceptionSimulator simulator(rig, std::move(labels), options);
  std::vector<FramePerception> output;
  for (int f = 0; f < frames; ++f) {
    output.push_back(
        simulator.Process(f, f * 100'000'000LL, {shapes.Render(f, 0), shapes.Render(f, 1)}));
  }
  if (stats != nullptr) *stats = simulator.stats();
  return output;
}

TEST(SyntheticPerceptionTest, ProducedErrorRatesMatchTheConfiguredOnes) {
  PerceptionSimOptions options;
  options.errors = PerceptionErrorOptions::None();
  options.errors.miss_rate = 0.15;
  options.errors.false_positive_rate = 0.5;
  options.errors.label_confusion_rate = 0.1;
  options.errors.track_switch_rate = 0.05;
  options.errors.truncation_rate = 0.4;
  options.seed = 5;
  const int frames = 400;
  const std::vector<FramePerception> output = Simulate(options, frames);
  const MovingShapes shapes(17);

  int64_t detectable = 0;
  int64_t missed = 0;
  int64_t true_detections = 0;
  int64_t confused = 0;
  int64_t false_positives = 0;
  int64_t border = 0;
  int64_t truncated = 0;
  int64_t pairs = 0;
  int64_t switches = 0;
  // (camera, instance) -> (frame, track id) of the last detection.
  std::map<std::pair<int, int64_t>, std::pair<int, int64_t>> last;
  for (int f = 0; f < frames; ++f) {
    ASSERT_EQ(output[f].cameras.size(), 2u);
    for (int c = 0; c < 2; ++c) {
      const std::map<int64_t, Visible> visible = VisibleObjects(shapes.Render(f, c));
      std::map<int64_t, const Detection*> found;
      for (const Detection& detection : output[f].cameras[c].detections) {
        ASSERT_TRUE(detection.gt.has_value());
        EXPECT_GE(detection.score, 0.0);
        EXPECT_LE(detection.score, 1.0);
        if (!detection.gt->instance_id) {
          ++false_positives;
          continue;
        }
        found[*detection.gt->instance_id] = &detection;
      }
      for (const auto& [id, v] : visible) {
        if (v.area < options.min_area_px) {
          EXPECT_EQ(found.count(id), 0u) << "undetectable object " << id << " was detected";
          continue;
        }
        ++detectable;
        const auto it = found.find(id);
        if (it == found.end()) {
          ++missed;
          continue;
        }
        const Detection& d = *it->second;
        ++true_detections;
        if (d.label != d.gt->label) {
          ++confused;
          const ObjectClass* object_class = FindObjectClass(d.gt->label);
          ASSERT_NE(object_class, nullptr);
          EXPECT_NE(std::find(object_class->similar.begin(), object_class->similar.end(), d.label),
                    object_class->similar.end())
              << d.label << " is not similar to " << d.gt->label;
        }
        if (v.left || v.top || v.right || v.bottom) {
          ++border;
          const bool reaches = (!v.left || d.bbox[0] <= -0.5) && (!v.top || d.bbox[1] <= -0.5) &&
                               (!v.right || d.bbox[2] >= kWidth - 0.5) &&
                               (!v.bottom || d.bbox[3] >= kHeight - 0.5);
          if (!reaches) ++truncated;
        }
        const auto key = std::make_pair(c, id);
        const auto previous = last.find(key);
        if (previous != last.end() && previous->second.first == f - 1) {
          ++pairs;
          if (previous->second.second != *d.track_id) ++switches;
        }
        last[key] = {f, *d.track_id};
      }
    }
  }
  auto check_rate = [](int64_t count, int64_t total, double expected, const char* name) {
    ASSERT_GT(total, 200) << name;
    const double rate = static_cast<double>(count) / static_cast<double>(total);
    const double sigma = std::sqrt(expected * (1.0 - expected) / static_cast<double>(total));
    EXPECT_NEAR(rate, expected, 4.0 * sigma + 0.002) << name << ": " << count << " / " << total;
  };
  check_rate(missed, detectable, 0.15, "miss rate");
  check_rate(confused, true_detections, 0.1, "label confusion rate");
  check_rate(switches, pairs, 0.05, "track switch rate");
  check_rate(truncated, border, 0.4, "truncation rate");
  const double images = 2.0 * frames;
  EXPECT_NEAR(false_positives / images, 0.5, 4.0 * std::sqrt(0.5 / images)) << false_positives;
}

// Identity swaps: two tracked objects of one class whose visible boxes
// overlap exchange their track ids, at the configured rate per such pair and
// image, and keep the exchanged ids.
TEST(SyntheticPerceptionTest, IdentitySwapsExchangeTheIdsOfOverlappingSameClassTracks) {
  PerceptionSimOptions options;
  options.errors = PerceptionErrorOptions::None();
  options.errors.track_swap_rate = 0.3;
  options.seed = 9;
  const int frames = 300;
  const std::vector<std::string> cars(kObjects, "car");
  PerceptionStats stats;
  const std::vector<FramePerception> output = Simulate(options, frames, cars, &stats);
  const MovingShapes shapes(17);

  // The detectable objects of an image, with their boxes.
  auto boxes_of = [&](int f, int c) {
    std::map<int64_t, Visible> boxes = VisibleObjects(shapes.Render(f, c));
    for (auto it = boxes.begin(); it != boxes.end();) {
      it = it->second.area < options.min_area_px ? boxes.erase(it) : std::next(it);
    }
    return boxes;
  };
  auto overlap = [](const Visible& a, const Visible& b) {
    const int64_t w = std::min(a.x1, b.x1) - std::max(a.x0, b.x0) + 1;
    const int64_t h = std::min(a.y1, b.y1) - std::max(a.y0, b.y0) + 1;
    const int64_t box_a = static_cast<int64_t>(a.x1 - a.x0 + 1) * (a.y1 - a.y0 + 1);
    const int64_t box_b = static_cast<int64_t>(b.x1 - b.x0 + 1) * (b.y1 - b.y0 + 1);
    return w > 0 && h > 0 && 4 * w * h >= std::min(box_a, box_b);
  };

  // Checks every changed id of `out` against the rendered shapes; counts
  // the overlapping same-class pairs of tracked objects and the swaps.
  auto check = [&](const std::vector<FramePerception>& out, const std::vector<std::string>& labels,
                   int64_t* candidates, int64_t* swaps) {
    *candidates = 0;
    *swaps = 0;
    for (int c = 0; c < 2; ++c) {
      std::map<int64_t, int64_t> previous_ids;  // instance -> track id in the last frame
      std::map<int64_t, Visible> previous_boxes;
      for (int f = 0; f < frames; ++f) {
        const std::map<int64_t, Visible> boxes = boxes_of(f, c);
        std::map<int64_t, int64_t> ids;
        for (const Detection& d : out[f].cameras[c].detections) {
          ASSERT_TRUE(d.gt && d.gt->instance_id && d.track_id);  // no other errors
          ids[*d.gt->instance_id] = *d.track_id;
        }
        ASSERT_EQ(ids.size(), boxes.size());
        std::vector<int64_t> tracked;  // detected here and in the last frame
        for (const auto& [id, box] : boxes) {
          if (previous_boxes.count(id) != 0) tracked.push_back(id);
        }
        for (size_t i = 0; i < tracked.size(); ++i) {
          for (size_t j = i + 1; j < tracked.size(); ++j) {
            if (labels[tracked[i] - 1] == labels[tracked[j] - 1] &&
                overlap(boxes.at(tracked[i]), boxes.at(tracked[j]))) {
              ++*candidates;
            }
          }
        }
        for (const int64_t a : tracked) {
          const int64_t now = ids.at(a);
          if (now == previous_ids.at(a)) continue;
          // Not a new id: the one another tracked object had, which took a's.
          int64_t from = -1;
          for (const int64_t b : tracked) {
            if (b != a && previous_ids.at(b) == now) from = b;
          }
          ASSERT_GE(from, 0) << "frame " << f << " instance " << a << ": id " << now
                             << " is nobody's";
          EXPECT_EQ(ids.at(from), previous_ids.at(a)) << "frame " << f << ": not an exchange";
          EXPECT_TRUE(overlap(boxes.at(a), boxes.at(from)))
              << "frame " << f << ": " << a << " and " << from << " swapped without overlapping";
          EXPECT_EQ(labels[a - 1], labels[from - 1]) << "frame " << f << ": classes differ";
          if (a < from) ++*swaps;
        }
        previous_ids = ids;
        previous_boxes = boxes;
      }
    }
  };
  int64_t candidates = 0;
  int64_t swaps = 0;
  check(output, cars, &candidates, &swaps);
  EXPECT_EQ(stats.swap_candidates, candidates);
  EXPECT_EQ(stats.track_swaps, swaps);
  ASSERT_GT(candidates, 300);
  // At most one swap per object and image, so slightly below the rate.
  const double rate = static_cast<double>(swaps) / static_cast<double>(candidates);
  const double sigma = std::sqrt(0.3 * 0.7 / static_cast<double>(candidates));
  EXPECT_LE(rate, 0.3 + 4.0 * sigma) << swaps << " / " << candidates;
  EXPECT_GE(rate, 0.22) << swaps << " / " << candidates;

  // Objects of different classes never swap.
  std::vector<std::string> alternating;
  for (int i = 0; i < kObjects; ++i) alternating.push_back(i % 2 == 0 ? "car" : "tree");
  PerceptionStats two_classes;
  const std::vector<FramePerception> two_output =
      Simulate(options, frames, alternating, &two_classes);
  int64_t two_candidates = 0;
  int64_t two_swaps = 0;
  check(two_output, alternating, &two_candidates, &two_swaps);
  EXPECT_EQ(two_classes.swap_candidates, two_candidates);
  EXPECT_EQ(two_classes.track_swaps, two_swaps);
  EXPECT_LT(two_candidates, candidates);
  EXPECT_GT(two_swaps, 0);

  // Swaps draw from their own streams: the misses, labels and boxes of the
  // other errors are the same with and without them.
  PerceptionSimOptions with_misses;
  with_misses.errors = PerceptionErrorOptions::None();
  with_misses.errors.miss_rate = 0.2;
  with_misses.errors.label_confusion_rate = 0.2;
  with_misses.seed = 9;
  const std::vector<FramePerception> plain = Simulate(with_misses, 60, cars);
  with_misses.errors.track_swap_rate = 0.5;
  PerceptionStats swapped_stats;
  const std::vector<FramePerception> swapped = Simulate(with_misses, 60, cars, &swapped_stats);
  EXPECT_GT(swapped_stats.track_swaps, 0);
  for (int f = 0; f < 60; ++f) {
    for (int c = 0; c < 2; ++c) {
      const auto& x = plain[f].cameras[c].detections;
      const auto& y = swapped[f].cameras[c].detections;
      ASSERT_EQ(x.size(), y.size()) << "frame " << f;
      for (size_t k = 0; k < x.size(); ++k) {
        EXPECT_EQ(x[k].gt->instance_id, y[k].gt->instance_id);
        EXPECT_EQ(x[k].label, y[k].label);
        EXPECT_EQ(x[k].bbox, y[k].bbox);
      }
    }
  }
}

TEST(SyntheticPerceptionTest, ContourNoiseHasTheConfiguredSpread) {
  PerceptionSimOptions perfect;
  perfect.errors = PerceptionErrorOptions::None();
  PerceptionSimOptions noisy = perfect;
  noisy.errors.contour_noise_px = 1.5;
  const std::vector<FramePerception> a = Simulate(perfect, 60);
  const std::vector<FramePerception> b = Simulate(noisy, 60);
  double sum = 0.0;
  int64_t count = 0;
  for (size_t f = 0; f < a.size(); ++f) {
    for (size_t c = 0; c < 2; ++c) {
      std::map<int64_t, const Detection*> clean;
      for (const Detection& d : a[f].cameras[c].detections) clean[*d.gt->instance_id] = &d;
      for (const Detection& d : b[f].cameras[c].detections) {
        const Detection& reference = *clean.at(*d.gt->instance_id);
        ASSERT_EQ(d.contour.size(), reference.contour.size());
        EXPECT_EQ(d.bbox, reference.bbox);  // only the contour is noisy
        for (size_t k = 0; k < d.contour.size(); ++k) {
          const Eigen::Vector2d delta = d.contour[k] - reference.contour[k];
          // Vertices clamped at the image border are biased; skip them.
          if (d.contour[k].x() <= -0.5 || d.contour[k].x() >= kWidth - 0.5 ||
              d.contour[k].y() <= -0.5 || d.contour[k].y() >= kHeight - 0.5) {
            continue;
          }
          sum += delta.squaredNorm();
          count += 2;
        }
      }
    }
  }
  ASSERT_GT(count, 1000);
  EXPECT_NEAR(std::sqrt(sum / count), 1.5, 0.1);
}

TEST(SyntheticPerceptionTest, PerfectModeIsExact) {
  PerceptionSimOptions options;
  options.errors = PerceptionErrorOptions::None();
  const std::vector<FramePerception> output = Simulate(options, 40);
  const MovingShapes shapes(17);
  const std::vector<std::string> labels = Labels();
  for (int f = 0; f < 40; ++f) {
    for (int c = 0; c < 2; ++c) {
      const cv::Mat ids = shapes.Render(f, c);
      const std::map<int64_t, Visible> visible = VisibleObjects(ids);
      size_t expected = 0;
      for (const auto& [id, v] : visible) expected += v.area >= options.min_area_px ? 1 : 0;
      const std::vector<Detection>& detections = output[f].cameras[c].detections;
      ASSERT_EQ(detections.size(), expected) << "frame " << f << " camera " << c;
      for (const Detection& d : detections) {
        const int64_t id = *d.gt->instance_id;
        EXPECT_EQ(d.label, labels[id - 1]);
        // The box encloses exactly the mask's pixels.
        cv::Mat mask = ids == static_cast<int32_t>(id);
        std::vector<cv::Point> points;
        cv::findNonZero(mask, points);
        const cv::Rect box = cv::boundingRect(points);
        EXPECT_DOUBLE_EQ(d.bbox[0], box.x - 0.5);
        EXPECT_DOUBLE_EQ(d.bbox[1], box.y - 0.5);
        EXPECT_DOUBLE_EQ(d.bbox[2], box.x + box.width - 0.5);
        EXPECT_DOUBLE_EQ(d.bbox[3], box.y + box.height - 0.5);
        // The contour hugs the mask: its vertices are mask pixels on the boundary.
        ASSERT_GE(d.contour.size(), 3u);
        for (const Eigen::Vector2d& p : d.contour) {
          EXPECT_EQ(ids.at<int32_t>(static_cast<int>(p.y()), static_cast<int>(p.x())), id);
        }
      }
    }
  }
}

TEST(SyntheticPerceptionTest, TracksPersistWhileVisibleAndViewGroupsLinkCameras) {
  const Rig rig = TwoCameras();
  PerceptionSimOptions options;
  options.errors = PerceptionErrorOptions::None();
  PerceptionSimulator simulator(rig, {"car", "tree"}, options);
  auto image = [](bool car, bool tree) {
    cv::Mat ids(kHeight, kWidth, CV_32SC1, cv::Scalar(-1));
    if (car) cv::rectangle(ids, cv::Rect(20, 20, 30, 20), cv::Scalar(1), cv::FILLED);
    if (tree) cv::circle(ids, cv::Point(100, 60), 12, cv::Scalar(2), cv::FILLED);
    return ids;
  };
  std::vector<int64_t> car_tracks;
  for (int f = 0; f < 12; ++f) {
    const bool car_visible = f < 5 || f >= 8;  // hidden in frames 5..7
    const FramePerception p =
        simulator.Process(f, f, {image(car_visible, true), image(true, true)});
    // The car in camera 1 and camera 0 share a view group; the tree has its own.
    std::map<std::string, std::set<int64_t>> groups;
    for (const CameraPerception& camera : p.cameras) {
      for (const Detection& d : camera.detections) groups[d.label].insert(*d.view_group);
    }
    EXPECT_EQ(groups["car"].size(), 1u);
    EXPECT_EQ(groups["tree"].size(), 1u);
    EXPECT_NE(*groups["car"].begin(), *groups["tree"].begin());
    for (const Detection& d : p.cameras[0].detections) {
      if (d.label == "car") car_tracks.push_back(*d.track_id);
    }
  }
  ASSERT_EQ(car_tracks.size(), 9u);
  for (int k = 1; k < 5; ++k) EXPECT_EQ(car_tracks[k], car_tracks[0]);
  EXPECT_NE(car_tracks[5], car_tracks[4]);  // a new track after the object was gone
  for (int k = 6; k < 9; ++k) EXPECT_EQ(car_tracks[k], car_tracks[5]);
}

// Detection embeddings: the instance's ground-truth embedding (the one the
// ground-truth map holds) plus view noise, background classes for false
// positives, and nothing else of the perception changes.
TEST(SyntheticPerceptionTest, DetectionEmbeddingsFollowTheInstanceAndChangeNothingElse) {
  PerceptionSimOptions plain;  // default errors, false positives included
  PerceptionStats plain_stats;
  const std::vector<FramePerception> without = Simulate(plain, 30, Labels(), &plain_stats);
  PerceptionSimOptions options = plain;
  options.embeddings.dimension = 48;
  options.embeddings.world_seed = 5;
  PerceptionStats stats;
  const std::vector<FramePerception> with = Simulate(options, 30, Labels(), &stats);
  const std::vector<std::string> labels = Labels();
  ASSERT_EQ(with.size(), without.size());
  std::vector<double> true_cosines;
  int false_positives = 0;
  for (size_t f = 0; f < with.size(); ++f) {
    EXPECT_TRUE(without[f].embedding_model.empty());
    EXPECT_EQ(with[f].embedding_model, kSyntheticEmbeddingModelName);
    for (size_t c = 0; c < with[f].cameras.size(); ++c) {
      const std::vector<Detection>& a = with[f].cameras[c].detections;
      const std::vector<Detection>& b = without[f].cameras[c].detections;
      ASSERT_EQ(a.size(), b.size()) << "frame " << f;
      for (size_t k = 0; k < a.size(); ++k) {
        // Everything but the embedding is what the simulator gives without.
        EXPECT_EQ(a[k].label, b[k].label);
        EXPECT_EQ(a[k].score, b[k].score);
        EXPECT_EQ(a[k].bbox, b[k].bbox);
        EXPECT_EQ(a[k].contour, b[k].contour);
        EXPECT_EQ(a[k].track_id, b[k].track_id);
        EXPECT_EQ(a[k].view_group, b[k].view_group);
        EXPECT_TRUE(b[k].embedding.empty());
        ASSERT_EQ(a[k].embedding.size(), 48u);
        EXPECT_NEAR(EmbeddingCosine(a[k].embedding, a[k].embedding), 1.0, 1e-6);
        double norm2 = 0.0;
        for (const float v : a[k].embedding) norm2 += static_cast<double>(v) * v;
        EXPECT_NEAR(norm2, 1.0, 1e-3);
        if (const std::optional<int64_t> id = a[k].gt->instance_id) {
          const std::string& truth = labels[static_cast<size_t>(*id - 1)];
          const std::vector<float> instance =
              SyntheticInstanceEmbedding(truth, *id, 5, 48, options.embeddings.instance_spread);
          true_cosines.push_back(EmbeddingCosine(a[k].embedding, instance));
        } else {
          ++false_positives;
          // A background crop: unrelated to every object class.
          for (const ObjectClass& object_class : ObjectClasses()) {
            EXPECT_LT(
                EmbeddingCosine(a[k].embedding, SyntheticClassEmbedding(object_class.name, 48)),
                0.6)
                << object_class.name;
          }
        }
      }
    }
  }
  EXPECT_EQ(stats.embeddings, stats.detections);
  EXPECT_EQ(stats.detections, plain_stats.detections);
  EXPECT_EQ(plain_stats.embeddings, 0);
  ASSERT_GT(false_positives, 5);
  ASSERT_GT(true_cosines.size(), 200u);
  // View noise of norm 0.25-0.625: cosine 1/sqrt(1 + s^2) = 0.85-0.97 to the instance.
  std::sort(true_cosines.begin(), true_cosines.end());
  EXPECT_GT(true_cosines.front(), 0.75);
  EXPECT_LT(true_cosines.back(), 0.995);
  const double median = true_cosines[true_cosines.size() / 2];
  EXPECT_GT(median, 0.85);
  EXPECT_LT(median, 0.98);
  // Reproducible, and the JSON keeps the model and the vectors.
  EXPECT_EQ(Simulate(options, 3)[2].cameras[1].detections.front().embedding,
            with[2].cameras[1].detections.front().embedding);
  const FramePerception parsed = ParsePerceptionJson(PerceptionToJson(with[4]), "test");
  EXPECT_EQ(parsed.embedding_model, kSyntheticEmbeddingModelName);
  EXPECT_EQ(parsed.cameras[0].detections.front().embedding,
            with[4].cameras[0].detections.front().embedding);
}

TEST(SyntheticPerceptionTest, OutputIsValidPerceptionJson) {
  PerceptionSimOptions options;  // default errors
  options.write_masks = true;
  const std::vector<FramePerception> output = Simulate(options, 5);
  for (const FramePerception& p : output) {
    EXPECT_TRUE(ValidateFramePerception(p).empty());
    const FramePerception parsed = ParsePerceptionJson(PerceptionToJson(p), "test");
    ASSERT_EQ(parsed.cameras.size(), p.cameras.size());
    for (size_t c = 0; c < p.cameras.size(); ++c) {
      ASSERT_EQ(parsed.cameras[c].detections.size(), p.cameras[c].detections.size());
      for (const Detection& d : parsed.cameras[c].detections) {
        EXPECT_TRUE(d.mask.has_value());
        EXPECT_TRUE(d.track_id.has_value());
        EXPECT_TRUE(d.view_group.has_value());
      }
    }
  }
}

TEST(SyntheticPerceptionTest, ErrorFilesInYamlOrJson) {
  const PerceptionErrorOptions yaml =
      ParsePerceptionErrorOptions("miss_rate: 0.2\nfalse_positive_rate: 1.5\n", "errors.yaml");
  EXPECT_DOUBLE_EQ(yaml.miss_rate, 0.2);
  EXPECT_DOUBLE_EQ(yaml.false_positive_rate, 1.5);
  EXPECT_DOUBLE_EQ(yaml.label_confusion_rate, 0.0);  // unlisted rates are zero
  const PerceptionErrorOptions json = ParsePerceptionErrorOptions(
      R"({"track_switch_rate": 0.03, "contour_noise_px": 2, "truncation_rate": 0.5,
          "track_swap_rate": 0.02})",
      "errors.json");
  EXPECT_DOUBLE_EQ(json.track_switch_rate, 0.03);
  EXPECT_DOUBLE_EQ(json.track_swap_rate, 0.02);
  EXPECT_DOUBLE_EQ(json.contour_noise_px, 2.0);
  EXPECT_DOUBLE_EQ(json.truncation_rate, 0.5);
  EXPECT_DOUBLE_EQ(json.miss_rate, 0.0);

  auto message = [](const std::string& text) {
    try {
      ParsePerceptionErrorOptions(text, "bad.yaml");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("miss_rat: 0.1").find("bad.yaml: miss_rat: unknown"), std::string::npos)
      << message("miss_rat: 0.1");
  EXPECT_NE(message("miss_rate: lots").find("miss_rate: expected a number"), std::string::npos);
  EXPECT_NE(message("miss_rate: 1.5").find("miss_rate"), std::string::npos);
  EXPECT_NE(message("track_swap_rate: -0.1").find("track_swap_rate"), std::string::npos);
  EXPECT_NE(message("[1, 2]").find("expected a mapping"), std::string::npos);
  EXPECT_NE(message("{").find("bad.yaml"), std::string::npos);

  testing::TempDir dir;
  testing::WriteFile(dir / "e.yaml", "miss_rate: 0.25\n");
  EXPECT_DOUBLE_EQ(ReadPerceptionErrorOptions(dir / "e.yaml").miss_rate, 0.25);
  EXPECT_THROW(ReadPerceptionErrorOptions(dir / "missing.yaml"), InputError);
}

}  // namespace
}  // namespace mcoo::synthetic
