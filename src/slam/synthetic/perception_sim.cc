#include "slam/synthetic/perception_sim.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <yaml-cpp/yaml.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "graph/util/error.h"
#include "slam/sequence/mask_codec.h"
#include "slam/synthetic/gt_scene_graph.h"
#include "slam/synthetic/object_catalog.h"
#include "slam/synthetic/synthetic_math.h"

namespace mcoo::synthetic {
namespace {

constexpr double kPi = 3.14159265358979323846;

int64_t Poisson(Random& rng, double mean) {
  if (mean <= 0.0) return 0;
  // Knuth's method; means here are small.
  const double limit = std::exp(-mean);
  int64_t count = 0;
  double product = rng.Uniform();
  while (product > limit) {
    ++count;
    product *= rng.Uniform();
  }
  return count;
}

// Douglas-Peucker simplification (tolerance 0.5 px), shifted by (dx, dy).
Polygon2d SimplifyContour(const Polygon2d& contour, int dx, int dy) {
  std::vector<cv::Point2f> points;
  points.reserve(contour.size());
  for (const Eigen::Vector2d& p : contour) {
    points.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
  }
  std::vector<cv::Point2f> simplified;
  if (points.size() > 3) {
    cv::approxPolyDP(points, simplified, 0.5, true);
  } else {
    simplified = points;
  }
  Polygon2d result;
  result.reserve(simplified.size());
  for (const cv::Point2f& p : simplified) result.emplace_back(p.x + dx, p.y + dy);
  return result;
}

// Rounds to 1/1000 pixel: keeps files small without changing anything measurable.
double Round3(double value) { return std::round(value * 1000.0) / 1000.0; }

Polygon2d BoxPolygon(double x0, double y0, double x1, double y1) {
  return {Eigen::Vector2d(x0, y0), Eigen::Vector2d(x1, y0), Eigen::Vector2d(x1, y1),
          Eigen::Vector2d(x0, y1)};
}

}  // namespace

PerceptionErrorOptions PerceptionErrorOptions::None() {
  PerceptionErrorOptions none;
  none.miss_rate = 0.0;
  none.false_positive_rate = 0.0;
  none.label_confusion_rate = 0.0;
  none.track_switch_rate = 0.0;
  none.track_swap_rate = 0.0;
  none.contour_noise_px = 0.0;
  none.bbox_noise_px = 0.0;
  none.truncation_rate = 0.0;
  return none;
}

void PerceptionErrorOptions::Check() const {
  auto probability = [](double value, const char* name) {
    if (!(value >= 0.0 && value <= 1.0)) ThrowInputError(name, "must be a probability in [0, 1]");
  };
  probability(miss_rate, "miss_rate");
  probability(label_confusion_rate, "label_confusion_rate");
  probability(track_switch_rate, "track_switch_rate");
  probability(track_swap_rate, "track_swap_rate");
  probability(truncation_rate, "truncation_rate");
  if (!(false_positive_rate >= 0.0 && false_positive_rate <= 50.0)) {
    ThrowInputError("false_positive_rate", "must be in [0, 50] detections per image");
  }
  if (!(contour_noise_px >= 0.0 && contour_noise_px <= 50.0)) {
    ThrowInputError("contour_noise_px", "must be in [0, 50]");
  }
  if (!(bbox_noise_px >= 0.0 && bbox_noise_px <= 50.0)) {
    ThrowInputError("bbox_noise_px", "must be in [0, 50]");
  }
}

PerceptionErrorOptions ParsePerceptionErrorOptions(const std::string& text,
                                                   const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    ThrowInputError(source, std::string("not valid YAML or JSON: ") + e.what());
  }
  if (!root.IsMap()) {
    ThrowInputError(source,
                    "expected a mapping of error names to rates, e.g. {\"miss_rate\": 0.1}");
  }
  PerceptionErrorOptions options = PerceptionErrorOptions::None();
  const std::map<std::string, double*> fields = {
      {"miss_rate", &options.miss_rate},
      {"false_positive_rate", &options.false_positive_rate},
      {"label_confusion_rate", &options.label_confusion_rate},
      {"track_switch_rate", &options.track_switch_rate},
      {"track_swap_rate", &options.track_swap_rate},
      {"contour_noise_px", &options.contour_noise_px},
      {"bbox_noise_px", &options.bbox_noise_px},
      {"truncation_rate", &options.truncation_rate},
  };
  for (const auto& entry : root) {
    const std::string key = entry.first.as<std::string>("");
    const auto field = fields.find(key);
    if (field == fields.end()) {
      std::string message = key + ": unknown error rate (known:";
      for (const auto& [name, unused] : fields) message.append(" ").append(name);
      ThrowInputError(source, message + ")");
    }
    double value = 0.0;
    try {
      if (!entry.second.IsScalar()) throw YAML::Exception(YAML::Mark(), "");
      value = entry.second.as<double>();
    } catch (const YAML::Exception&) {
      ThrowInputError(source, key + ": expected a number");
    }
    *field->second = value;
  }
  try {
    options.Check();
  } catch (const InputError& e) {
    ThrowInputError(source, e.what());
  }
  return options;
}

PerceptionErrorOptions ReadPerceptionErrorOptions(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path.string(), "cannot open file");
  std::stringstream text;
  text << file.rdbuf();
  return ParsePerceptionErrorOptions(text.str(), path.string());
}

void DetectionEmbeddingOptions::Check() const {
  if (dimension < 0 || dimension > 65536) {
    ThrowInputError("embedding dimension",
                    "must be in [0, 65536] (0 = no embeddings), got " + std::to_string(dimension));
  }
  if (!(instance_spread >= 0.0 && instance_spread <= 100.0)) {
    ThrowInputError("embedding instance_spread", "must be in [0, 100]");
  }
  if (!(view_spread >= 0.0 && view_spread <= 100.0)) {
    ThrowInputError("embedding view_spread", "must be in [0, 100]");
  }
}

void PerceptionSimOptions::Check() const {
  errors.Check();
  embeddings.Check();
  if (min_area_px < 1 || min_area_px > 1000000) {
    ThrowInputError("min_area_px", "must be in [1, 1e6]");
  }
}

PerceptionSimulator::PerceptionSimulator(const Rig& rig, std::vector<std::string> labels,
                                         const PerceptionSimOptions& options)
    : rig_(rig), labels_(std::move(labels)), options_(options), cameras_(rig.size()) {
  options_.Check();
}

void PerceptionSimulator::SwapTracks(int64_t frame, size_t camera, int64_t previous_frame,
                                     const std::vector<int64_t>& order, CameraState* state) {
  const double rate = options_.errors.track_swap_rate;
  auto tracked = [&](int64_t id) {
    const auto it = state->tracks.find(id);
    return it != state->tracks.end() && it->second.track_id != 0 &&
           it->second.last_visible_frame == previous_frame && previous_frame >= 0;
  };
  std::set<int64_t> swapped;  // one swap per object and image
  for (size_t i = 0; i < order.size(); ++i) {
    const int64_t a = order[i];
    if (!tracked(a)) continue;
    const Footprint& fa = footprints_[a];
    for (size_t j = i + 1; j < order.size(); ++j) {
      const int64_t b = order[j];
      if (labels_[a - 1] != labels_[b - 1] || !tracked(b)) continue;
      const Footprint& fb = footprints_[b];
      const int64_t w = std::min(fa.x1, fb.x1) - std::max(fa.x0, fb.x0) + 1;
      const int64_t h = std::min(fa.y1, fb.y1) - std::max(fa.y0, fb.y0) + 1;
      if (w <= 0 || h <= 0) continue;
      const int64_t box_a = static_cast<int64_t>(fa.x1 - fa.x0 + 1) * (fa.y1 - fa.y0 + 1);
      const int64_t box_b = static_cast<int64_t>(fb.x1 - fb.x0 + 1) * (fb.y1 - fb.y0 + 1);
      if (4 * w * h < std::min(box_a, box_b)) continue;
      ++stats_.swap_candidates;
      // The pair's own stream, so that other decisions do not move it.
      Random rng(Mix64(
          Mix64(Mix64(Mix64(options_.seed ^ 0x5a17c0ffeeULL, static_cast<uint64_t>(frame)), camera),
                static_cast<uint64_t>(a)),
          static_cast<uint64_t>(b)));
      if (rng.Uniform() >= rate || swapped.count(a) != 0 || swapped.count(b) != 0) continue;
      std::swap(state->tracks[a].track_id, state->tracks[b].track_id);
      swapped.insert(a);
      swapped.insert(b);
      ++stats_.track_swaps;
    }
  }
}

std::vector<float> PerceptionSimulator::DetectionEmbedding(int64_t frame, size_t camera, int64_t id,
                                                           int64_t k, double area_term) {
  const DetectionEmbeddingOptions& options = options_.embeddings;
  // Its own stream per detection: nothing else draws from it.
  Random rng(
      Mix64(Mix64(Mix64(Mix64(options_.seed, 0x656d62ULL), static_cast<uint64_t>(frame)), camera),
            static_cast<uint64_t>(id != 0 ? id : -1 - k)));
  // A true detection shows its instance (computed once per instance); a
  // false positive, a background crop.
  std::vector<float> background;
  const std::vector<float>* base = &background;
  if (id == 0) {
    static const char* const kBackground[] = {"building", "road", "sidewalk", "grass"};
    const char* name = kBackground[rng.Index(4)];
    background =
        SyntheticInstanceEmbedding(name, static_cast<int64_t>(rng.Next() >> 2), options.world_seed,
                                   options.dimension, options.instance_spread);
  } else {
    auto [instance, added] = instance_embeddings_.try_emplace(id);
    if (added) {
      instance->second =
          SyntheticInstanceEmbedding(labels_[static_cast<size_t>(id - 1)], id, options.world_seed,
                                     options.dimension, options.instance_spread);
    }
    base = &instance->second;
  }
  const double spread = options.view_spread * (1.0 + 1.5 * (1.0 - std::clamp(area_term, 0.0, 1.0)));
  std::vector<float> embedding = PerturbedEmbedding(*base, spread, rng);
  // Four decimals keep the JSON small and lose nothing a cosine notices.
  for (float& value : embedding) value = static_cast<float>(std::round(value * 1e4) / 1e4);
  ++stats_.embeddings;
  return embedding;
}

FramePerception PerceptionSimulator::Process(int64_t frame, int64_t timestamp_ns,
                                             const std::vector<cv::Mat>& instance_ids) {
  if (instance_ids.size() != rig_.size()) {
    throw std::invalid_argument("PerceptionSimulator::Process: one instance image per camera");
  }
  const PerceptionErrorOptions& errors = options_.errors;
  const int64_t previous_frame = last_frame_;
  last_frame_ = frame;
  FramePerception perception;
  perception.frame = frame;
  perception.timestamp_ns = timestamp_ns;
  if (options_.embeddings.dimension > 0) perception.embedding_model = kSyntheticEmbeddingModelName;
  // Detection -> instance (0 for false positives), for view groups.
  std::vector<std::vector<int64_t>> instances(rig_.size());
  const std::vector<ObjectClass>& classes = ObjectClasses();

  for (size_t c = 0; c < rig_.size(); ++c) {
    const cv::Mat& ids = instance_ids[c];
    const int width = ids.cols;
    const int height = ids.rows;
    CameraPerception camera;
    camera.camera = rig_.camera(c).name;
    camera.camera_index = static_cast<int>(c);
    ++stats_.images;

    // Visible area and box of every instance (indexed by id).
    std::vector<Footprint>& visible = footprints_;
    visible.assign(labels_.size() + 1, Footprint{});
    const int32_t max_id = static_cast<int32_t>(labels_.size());
    for (int y = 0; y < height; ++y) {
      const int32_t* row = ids.ptr<int32_t>(y);
      for (int x = 0; x < width; ++x) {
        const int32_t id = row[x];
        if (id < 1 || id > max_id) continue;
        Footprint& f = visible[id];
        if (f.area == 0) {
          f.x0 = f.x1 = x;
          f.y0 = f.y1 = y;
        }
        ++f.area;
        f.x0 = std::min(f.x0, x);
        f.x1 = std::max(f.x1, x);
        f.y1 = y;  // rows come in order
      }
    }
    std::vector<int64_t> order;
    for (int32_t id = 1; id <= max_id; ++id) {
      if (visible[id].area >= options_.min_area_px) order.push_back(id);
    }

    CameraState& state = cameras_[c];
    SwapTracks(frame, c, previous_frame, order, &state);
    for (const int64_t id : order) {
      Footprint f = visible[id];
      ++stats_.detectable;
      // Every decision about this object in this image comes from its own stream.
      Random rng(Mix64(Mix64(Mix64(options_.seed, static_cast<uint64_t>(frame)), c),
                       static_cast<uint64_t>(id)));
      const double u_miss = rng.Uniform();
      const double u_switch = rng.Uniform();
      const double u_label = rng.Uniform();
      const double u_truncate = rng.Uniform();

      // Tracks live while the object stays visible, detected or not.
      Track& track = state.tracks[id];
      const bool continued =
          track.track_id != 0 && track.last_visible_frame == previous_frame && previous_frame >= 0;
      if (!continued) track.track_id = state.next_track_id++;
      track.last_visible_frame = frame;
      if (u_miss < errors.miss_rate) {
        ++stats_.missed;
        continue;
      }
      if (continued) {
        ++stats_.track_continuations;
        if (u_switch < errors.track_switch_rate) {
          track.track_id = state.next_track_id++;
          ++stats_.track_switches;
        }
      }

      // The visible mask, cropped to its box.
      cv::Rect box(f.x0, f.y0, f.x1 - f.x0 + 1, f.y1 - f.y0 + 1);
      cv::Mat mask = (ids(box) == static_cast<int32_t>(id));
      const bool touches = f.x0 == 0 || f.y0 == 0 || f.x1 == width - 1 || f.y1 == height - 1;
      if (touches) {
        ++stats_.border_touching;
        if (u_truncate < errors.truncation_rate) {
          ++stats_.truncated;
          std::vector<int> sides;  // 0 left, 1 top, 2 right, 3 bottom
          if (f.x0 == 0) sides.push_back(0);
          if (f.y0 == 0) sides.push_back(1);
          if (f.x1 == width - 1) sides.push_back(2);
          if (f.y1 == height - 1) sides.push_back(3);
          const int side = sides[rng.Index(static_cast<int>(sides.size()))];
          const double fraction = rng.Uniform(0.15, 0.45);
          const int extent = side % 2 == 0 ? box.width : box.height;
          const int cut = std::max(1, static_cast<int>(std::lround(fraction * extent)));
          cv::Rect band = side == 0   ? cv::Rect(0, 0, cut, box.height)
                          : side == 1 ? cv::Rect(0, 0, box.width, cut)
                          : side == 2 ? cv::Rect(box.width - cut, 0, cut, box.height)
                                      : cv::Rect(0, box.height - cut, box.width, cut);
          band &= cv::Rect(0, 0, box.width, box.height);
          mask(band).setTo(0);
          // Shrink the box to what is left.
          std::vector<cv::Point> points;
          cv::findNonZero(mask, points);
          if (points.empty()) continue;
          const cv::Rect left = cv::boundingRect(points);
          mask = mask(left).clone();
          box = cv::Rect(box.x + left.x, box.y + left.y, left.width, left.height);
        }
      }

      Detection detection;
      const std::string& truth = labels_[static_cast<size_t>(id - 1)];
      detection.label = truth;
      if (u_label < errors.label_confusion_rate) {
        const ObjectClass* object_class = FindObjectClass(truth);
        if (object_class != nullptr && !object_class->similar.empty()) {
          detection.label =
              object_class->similar[rng.Index(static_cast<int>(object_class->similar.size()))];
        } else {
          detection.label = classes[rng.Index(static_cast<int>(classes.size()))].name;
        }
        ++stats_.label_confusions;
      }
      const double area_term = std::pow(std::min(1.0, static_cast<double>(f.area) / 4000.0), 0.3);
      double score = 0.5 + 0.45 * area_term + 0.04 * rng.Normal();
      if (detection.label != truth) score *= 0.85;
      detection.score = Round3(std::clamp(score, 0.3, 0.99));

      // Box around the mask's pixels (pixel centres are integers).
      double x0 = box.x - 0.5;
      double y0 = box.y - 0.5;
      double x1 = box.x + box.width - 0.5;
      double y1 = box.y + box.height - 0.5;
      if (errors.bbox_noise_px > 0.0) {
        x0 += errors.bbox_noise_px * rng.Normal();
        y0 += errors.bbox_noise_px * rng.Normal();
        x1 += errors.bbox_noise_px * rng.Normal();
        y1 += errors.bbox_noise_px * rng.Normal();
        x0 = std::clamp(x0, -0.5, width - 0.5);
        x1 = std::clamp(x1, -0.5, width - 0.5);
        y0 = std::clamp(y0, -0.5, height - 0.5);
        y1 = std::clamp(y1, -0.5, height - 0.5);
        if (x1 < x0) std::swap(x0, x1);
        if (y1 < y0) std::swap(y0, y1);
      }
      detection.bbox = {Round3(x0), Round3(y0), Round3(x1), Round3(y1)};

      // Outer boundary, simplified within half a pixel (as SAM2 pipelines
      // store polygons), in image pixels.
      Polygon2d contour = SimplifyContour(MaskToContour(mask), box.x, box.y);
      if (contour.size() < 3) {
        contour = BoxPolygon(box.x, box.y, box.x + box.width - 1, box.y + box.height - 1);
      }
      if (errors.contour_noise_px > 0.0) {
        for (Eigen::Vector2d& point : contour) {
          point.x() =
              std::clamp(point.x() + errors.contour_noise_px * rng.Normal(), -0.5, width - 0.5);
          point.y() =
              std::clamp(point.y() + errors.contour_noise_px * rng.Normal(), -0.5, height - 0.5);
        }
      }
      for (Eigen::Vector2d& point : contour) {
        point = Eigen::Vector2d(Round3(point.x()), Round3(point.y()));
      }
      detection.contour = std::move(contour);
      if (options_.write_masks) {
        cv::Mat full = cv::Mat::zeros(height, width, CV_8UC1);
        mask.copyTo(full(box));
        detection.mask = EncodeRleMask(full);
      }
      detection.track_id = track.track_id;
      detection.gt = DetectionGroundTruth{id, truth};
      if (options_.embeddings.dimension > 0) {
        detection.embedding = DetectionEmbedding(frame, c, id, 0, area_term);
      }
      camera.detections.push_back(std::move(detection));
      instances[c].push_back(id);
    }

    // False positives: boxes on background or clutter with a random class.
    Random fp_rng(Mix64(Mix64(Mix64(options_.seed, static_cast<uint64_t>(frame)), c), 0x6670ULL));
    const int64_t false_count = Poisson(fp_rng, errors.false_positive_rate);
    const CameraModel& model = *rig_.camera(c).model;
    for (int64_t k = 0; k < false_count; ++k) {
      // A box centre inside the lens's valid region.
      double cx = 0.0;
      double cy = 0.0;
      for (int attempt = 0; attempt < 20; ++attempt) {
        cx = fp_rng.Uniform(0.0, width - 1.0);
        cy = fp_rng.Uniform(0.0, height - 1.0);
        if (model.Unproject(Eigen::Vector2d(cx, cy))) break;
      }
      const double w = fp_rng.Uniform(12.0, std::max(14.0, 0.2 * width));
      const double h = w * fp_rng.Uniform(0.5, 2.0);
      const double x0 = std::clamp(cx - 0.5 * w, -0.5, width - 1.5);
      const double y0 = std::clamp(cy - 0.5 * h, -0.5, height - 1.5);
      const double x1 = std::clamp(cx + 0.5 * w, x0 + 1.0, width - 0.5);
      const double y1 = std::clamp(cy + 0.5 * h, y0 + 1.0, height - 0.5);
      Detection detection;
      detection.label = classes[fp_rng.Index(static_cast<int>(classes.size()))].name;
      detection.score = Round3(fp_rng.Uniform(0.3, 0.6));
      detection.bbox = {Round3(x0), Round3(y0), Round3(x1), Round3(y1)};
      // An irregular blob inscribed in the box.
      const int vertices = 12;
      for (int v = 0; v < vertices; ++v) {
        const double angle = 2.0 * kPi * v / vertices;
        const double radius = fp_rng.Uniform(0.75, 1.0);
        detection.contour.emplace_back(
            Round3(0.5 * (x0 + x1) + 0.5 * (x1 - x0) * radius * std::cos(angle)),
            Round3(0.5 * (y0 + y1) + 0.5 * (y1 - y0) * radius * std::sin(angle)));
      }
      if (options_.write_masks) {
        detection.mask = EncodeRleMask(ContourToMask(detection.contour, height, width));
      }
      detection.track_id = state.next_track_id++;
      detection.gt = DetectionGroundTruth{std::nullopt, ""};
      if (options_.embeddings.dimension > 0) {
        detection.embedding = DetectionEmbedding(frame, c, 0, k, 0.5);
      }
      camera.detections.push_back(std::move(detection));
      instances[c].push_back(0);
      ++stats_.false_positives;
    }
    stats_.detections += static_cast<int64_t>(camera.detections.size());
    perception.cameras.push_back(std::move(camera));
  }

  // View groups: one number per physical object seen in this frame, in order
  // of first appearance; every false positive is its own group.
  std::map<int64_t, int64_t> groups;
  int64_t next_group = 0;
  for (size_t c = 0; c < perception.cameras.size(); ++c) {
    std::vector<Detection>& detections = perception.cameras[c].detections;
    for (size_t k = 0; k < detections.size(); ++k) {
      const int64_t id = instances[c][k];
      if (id == 0) {
        detections[k].view_group = next_group++;
        continue;
      }
      const auto [it, inserted] = groups.emplace(id, next_group);
      if (inserted) ++next_group;
      detections[k].view_group = it->second;
    }
    // Detectors report by confidence.
    std::stable_sort(detections.begin(), detections.end(),
                     [](const Detection& a, const Detection& b) { return a.score > b.score; });
  }
  return perception;
}

}  // namespace mcoo::synthetic
