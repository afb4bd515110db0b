// Object landmark benchmark: the ObjectMapper over the rendered synthetic
// stream (surround4 MEI rig, 640x480, simulated Grounding DINO + SAM2
// detections with the default error rates, ground-truth poses, map points
// inside each detection), timing AddKeyframe per keyframe and the final
// Optimize + Prune, and scoring the objects against the ground truth.
//
//   object_bench [--frames 80] [--keyframe-every 2] [--no-points]
//                [--score weighted|iou|wasserstein|all] [--diagnostics] [--per-object]
//                [--cache FILE]
//
// Prints per association score: ms per keyframe (mean, p50, p90, max) of
// AddKeyframe, ms of the final Optimize and Prune, and object recall,
// precision, centre error, 3D IoU and pairwise association P/R/F1.

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "objects/object_eval.h"
#include "objects/object_rendered_stream.h"
#include "slam/objects/object_mapper.h"

namespace mcoo::bench {
namespace {

int Main(int argc, char** argv) {
  objects::testing::RenderedStreamOptions stream_options;
  stream_options.frames = std::atoi(Flag(argc, argv, "--frames", "80").c_str());
  stream_options.keyframe_every = std::atoi(Flag(argc, argv, "--keyframe-every", "2").c_str());
  if (HasFlag(argc, argv, "--no-points")) stream_options.max_points = 0;
  const std::string score_flag = Flag(argc, argv, "--score", "all");
  const bool diagnostics = HasFlag(argc, argv, "--diagnostics");
  const bool per_object = HasFlag(argc, argv, "--per-object");
  if (stream_options.frames < 1 || stream_options.keyframe_every < 1) {
    std::fprintf(stderr, "object_bench: --frames and --keyframe-every must be >= 1\n");
    return 2;
  }
  std::vector<objects::AssociationScore> scores;
  if (score_flag == "all") {
    scores = {objects::AssociationScore::kWeighted, objects::AssociationScore::kIoU,
              objects::AssociationScore::kWasserstein};
  } else if (const auto score = objects::ParseAssociationScore(score_flag)) {
    scores = {*score};
  } else {
    std::fprintf(stderr, "object_bench: --score: unknown score '%s'\n", score_flag.c_str());
    return 2;
  }

  // --cache FILE: load the stream from FILE, or render it and save it there.
  const std::string cache = Flag(argc, argv, "--cache", "");
  Stopwatch render_watch;
  objects::testing::Stream stream;
  if (cache.empty() || !objects::testing::LoadStream(cache, &stream)) {
    stream = objects::testing::MakeRenderedStream(stream_options);
    if (!cache.empty()) objects::testing::SaveStream(stream, cache);
  }
  if (stream_options.max_points == 0) {
    for (auto& kf : stream.keyframes) kf.points.clear();
  }
  size_t points = 0;
  for (const auto& kf : stream.keyframes) {
    for (const auto& camera : kf.points) {
      for (const auto& detection : camera) points += detection.ids.size();
    }
  }
  std::printf(
      "stream: %d frames, %zu keyframes, %d detections (%.1f per keyframe), %zu map points in "
      "detections, rendered in %.1f s\n",
      stream_options.frames, stream.keyframes.size(), stream.detections,
      static_cast<double>(stream.detections) / std::max<size_t>(1, stream.keyframes.size()), points,
      render_watch.Seconds());

  for (const objects::AssociationScore score : scores) {
    objects::ObjectMapperOptions options;
    options.association.score = score;
    const std::string model = Flag(argc, argv, "--ellipse", "");
    if (model == "extent") options.observation.ellipse_model = objects::EllipseModel::kExtent;
    if (model == "moments") options.observation.ellipse_model = objects::EllipseModel::kMoments;
    if (model == "fit") options.observation.ellipse_model = objects::EllipseModel::kOutlineFit;
    // Option overrides for experiments.
    const std::string relative_sigma = Flag(argc, argv, "--relative-sigma", "");
    if (!relative_sigma.empty()) options.refine.relative_sigma = std::atof(relative_sigma.c_str());
    const std::string assign = Flag(argc, argv, "--assign-score", "");
    if (!assign.empty()) options.association.assign_score = std::atof(assign.c_str());
    const std::string accept = Flag(argc, argv, "--accept-score", "");
    if (!accept.empty()) options.association.accept_score = std::atof(accept.c_str());
    const std::string ratio = Flag(argc, argv, "--max-axis-ratio", "");
    if (!ratio.empty()) options.max_axis_ratio = std::atof(ratio.c_str());
    const std::string relative_c = Flag(argc, argv, "--relative-c", "");
    if (!relative_c.empty()) {
      options.association.relative_wasserstein_scale = std::atof(relative_c.c_str());
    }
    if (HasFlag(argc, argv, "--reset-degenerate")) options.reset_degenerate = true;
    const std::string merge = Flag(argc, argv, "--merge-centre-factor", "");
    if (!merge.empty()) options.merge_centre_factor = std::atof(merge.c_str());
    const std::string max_rms = Flag(argc, argv, "--max-relative-rms", "");
    if (!max_rms.empty()) options.max_relative_rms = std::atof(max_rms.c_str());
    const std::string max_median = Flag(argc, argv, "--max-relative-median", "");
    if (!max_median.empty()) options.max_relative_median = std::atof(max_median.c_str());
    objects::ObjectMapper mapper(options);
    std::vector<double> add_ms;
    for (const auto& kf : stream.keyframes) {
      Stopwatch watch;
      mapper.AddKeyframe(kf.id, kf.timestamp_ns, kf.world_from_body, stream.rig, kf.cameras,
                         kf.points.empty() ? nullptr : &kf.points);
      add_ms.push_back(watch.Milliseconds());
    }
    Stopwatch optimize_watch;
    mapper.Optimize();
    const double optimize_ms = optimize_watch.Milliseconds();
    if (diagnostics) {
      // What the final prune will remove, and why.
      int uninitialized = 0, few = 0, large = 0, thin = 0, poor = 0;
      for (const auto& [id, object] : mapper.objects()) {
        if (!object.initialized) {
          ++uninitialized;
          continue;
        }
        const Eigen::Vector3d& axes = object.ellipsoid.semi_axes;
        if (axes.maxCoeff() > options.max_semi_axis_m)
          ++large;
        else if (axes.maxCoeff() > options.max_axis_ratio * axes.minCoeff())
          ++thin;
        else if (object.relative_median > options.max_relative_median)
          ++poor;
        else if (object.observation_count() < options.min_observations)
          ++few;
      }
      // Why objects with many observations never initialized.
      for (const auto& [id, object] : mapper.objects()) {
        if (object.initialized || object.observation_count() < 10) continue;
        std::vector<const objects::ObjectObservation*> usable;
        for (const auto& o : object.observations) {
          if (!o.truncated) usable.push_back(&o);
        }
        const auto rays = objects::InitializeEllipsoidFromRays(usable, options.init);
        const auto conics = objects::InitializeEllipsoidFromConics(usable, options.init);
        std::printf(
            "    uninitialized %lld (%s): %lld observations, %zu usable, rays %d conics %d\n",
            static_cast<long long>(id), object.label.c_str(),
            static_cast<long long>(object.observation_count()), usable.size(), rays ? 1 : 0,
            conics ? 1 : 0);
      }
      std::printf(
          "  before the final prune: %zu objects, %d uninitialized, %d too large, %d too thin, %d "
          "poor fit, %d under-observed\n",
          mapper.objects().size(), uninitialized, large, thin, poor, few);
    }
    Stopwatch prune_watch;
    mapper.Prune(true);
    const double prune_ms = prune_watch.Milliseconds();
    double total = 0.0;
    for (const double ms : add_ms) total += ms;
    const double mean = total / std::max<size_t>(1, add_ms.size());
    std::printf(
        "%-12s AddKeyframe ms/keyframe: mean %.2f p50 %.2f p90 %.2f max %.2f | Optimize %.1f ms "
        "| Prune %.1f ms | total %.1f ms = %.2f ms/keyframe\n",
        objects::AssociationScoreName(score).c_str(), mean, Percentile(add_ms, 0.5),
        Percentile(add_ms, 0.9), Percentile(add_ms, 1.0), optimize_ms, prune_ms,
        total + optimize_ms + prune_ms,
        (total + optimize_ms + prune_ms) / std::max<size_t>(1, add_ms.size()));
    const objects::testing::Evaluation ev = objects::testing::Evaluate(stream, mapper);
    objects::testing::Print(objects::AssociationScoreName(score).c_str(), ev);
    if (diagnostics) objects::testing::PrintDiagnostics(stream, mapper, per_object);
  }
  return 0;
}

}  // namespace
}  // namespace mcoo::bench

int main(int argc, char** argv) { return mcoo::bench::Main(argc, argv); }
