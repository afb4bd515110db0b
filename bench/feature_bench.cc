// ORB front-end cost per camera image on a rendered sequence: thread CPU
// time (insensitive to other load on the machine) of ExtractFeatures and of
// its parts, for the default options and variants given on the command line.
//
//   feature_bench --sequence DIR [--frames 20] [--factors 10,4,2]
//
// Prints, per candidates_factor: ms per image (median) for the whole
// extraction, keypoints kept of the valid candidates, and the parts: ORB
// detection, the bearing check of the candidates, the descriptors.

#include <ctime>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bench/bench_util.h"
#include "slam/features/feature_extractor.h"
#include "slam/rig/rig_io.h"

namespace {

double ThreadCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace mcoo;
  const std::string sequence = bench::Flag(argc, argv, "--sequence", "");
  const int frames = std::stoi(bench::Flag(argc, argv, "--frames", "20"));
  std::vector<int> factors;
  std::stringstream list(bench::Flag(argc, argv, "--factors", "10,4,2"));
  for (std::string item; std::getline(list, item, ',');) factors.push_back(std::stoi(item));
  if (sequence.empty()) {
    std::cerr << "usage: feature_bench --sequence DIR [--frames N] [--factors 10,4,2]\n";
    return 2;
  }
  cv::setNumThreads(1);
  const Rig rig = LoadRig(sequence + "/rig.yaml");
  std::vector<cv::Mat> images;
  std::vector<size_t> cameras;
  for (int f = 0; f < frames; ++f) {
    for (size_t c = 0; c < rig.size(); ++c) {
      char name[32];
      std::snprintf(name, sizeof(name), "%06d.png", f * 10);
      const cv::Mat image =
          cv::imread(sequence + "/images/" + rig.camera(c).name + "/" + name, cv::IMREAD_GRAYSCALE);
      if (image.empty()) continue;
      images.push_back(image);
      cameras.push_back(c);
    }
  }
  std::cout << "feature_bench: " << images.size() << " images of " << sequence
            << " (thread CPU time, one OpenCV thread)\n";
  FeatureExtractorOptions options;
  if (rig.size() >= 3) {
    options.max_features = 800;
    options.pyramid_levels = 5;
  }
  for (const int factor : factors) {
    options.candidates_factor = factor;
    std::vector<double> total;
    std::vector<double> detect;
    std::vector<double> bearings;
    std::vector<double> describe;
    double keypoints = 0.0;
    double candidates = 0.0;
    for (size_t i = 0; i < images.size(); ++i) {
      const CameraModel& camera = *rig.camera(cameras[i]).model;
      double start = ThreadCpuMs();
      const CameraFeatures features = ExtractFeatures(images[i], cv::Mat(), camera, options);
      total.push_back(ThreadCpuMs() - start);
      keypoints += static_cast<double>(features.size());
      // The parts, as ExtractFeatures does them.
      cv::Ptr<cv::ORB> orb = cv::ORB::create(options.max_features * factor,
                                             static_cast<float>(options.scale_factor),
                                             options.pyramid_levels, options.edge_threshold_px, 0,
                                             2, cv::ORB::HARRIS_SCORE, 31, options.fast_threshold);
      std::vector<cv::KeyPoint> detected;
      start = ThreadCpuMs();
      orb->detect(images[i], detected);
      detect.push_back(ThreadCpuMs() - start);
      start = ThreadCpuMs();
      size_t valid = 0;
      for (const cv::KeyPoint& k : detected) {
        valid += camera.Unproject(Eigen::Vector2d(k.pt.x, k.pt.y)).has_value() ? 1 : 0;
      }
      bearings.push_back(ThreadCpuMs() - start);
      std::vector<cv::KeyPoint> kept(features.keypoints);
      cv::Mat descriptors;
      start = ThreadCpuMs();
      orb->compute(images[i], kept, descriptors);
      describe.push_back(ThreadCpuMs() - start);
      candidates += static_cast<double>(valid);
    }
    std::cout << "  candidates_factor " << factor << ": " << bench::Percentile(total, 0.5)
              << " ms per image, " << keypoints / static_cast<double>(images.size())
              << " keypoints of " << candidates / static_cast<double>(images.size())
              << " valid candidates | detect " << bench::Percentile(detect, 0.5) << " ms, bearing check "
              << bench::Percentile(bearings, 0.5) << " ms, descriptors "
              << bench::Percentile(describe, 0.5) << " ms\n";
  }
  return 0;
}
