#include <algorithm>
#include <cmath>
#include <set>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "slam/features/feature_extractor.h"
#include "slam/rig/rig_presets.h"
#include "slam/synthetic/drive.h"
#include "slam/synthetic/renderer.h"
#include "slam/synthetic/textures.h"
#include "slam/synthetic/world.h"

namespace mcoo::synthetic {
namespace {

// A renderer without photometric effects: output = gamma(radiance).
RenderOptions CleanOptions() {
  RenderOptions options;
  options.read_noise_dn = 0.0;
  options.shot_noise = 0.0;
  options.gain_spread = 0.0;
  options.exposure_drift = 0.0;
  options.vignetting = 0.0;
  options.threads = 2;
  return options;
}

class SyntheticRenderTest : public ::testing::Test {
 protected:
  SyntheticRenderTest() : world_(WorldOptions{}), drive_(world_.roads(), DriveOptions{}) {}

  Rig MakeRig(const std::string& preset, int width, int height, const std::string& model = "") {
    RigPresetOptions options;
    options.preset = preset;
    options.model = model;
    options.width = width;
    options.height = height;
    return MakeRigPreset(options);
  }

  SyntheticWorld world_;
  Drive drive_;
};

// The colour of ground pixels, computed without the renderer: unproject with
// the camera model, intersect the plane z = 0, evaluate the world's ground
// texture there and apply the documented shading and 8-bit encoding.
TEST_F(SyntheticRenderTest, GroundPixelsHaveTheTextureColour) {
  const Rig rig = MakeRig("surround4", 160, 120);
  const Renderer renderer(world_, rig, CleanOptions(), 1);
  const Rigid3d world_from_body = drive_.frames()[0].world_from_body;
  std::vector<CameraImage> images;
  renderer.Render(0, 0.0, {world_from_body}, &images);
  const Lighting& lighting = world_.lighting();
  int checked = 0;
  double worst = 0.0;
  for (size_t c = 0; c < rig.size(); ++c) {
    const CameraModel& model = *rig.camera(c).model;
    const Rigid3d world_from_cam = world_from_body * rig.camera(c).body_from_cam;
    auto ground_point = [&](double u, double v, Eigen::Vector3d* point, Eigen::Vector3d* ray) {
      const auto bearing = model.Unproject(Eigen::Vector2d(u, v));
      if (!bearing) return false;
      *ray = world_from_cam.rotation * *bearing;
      if (ray->z() > -0.05) return false;
      *point = world_from_cam.translation - world_from_cam.translation.z() / ray->z() * *ray;
      return true;
    };
    for (int v = 0; v < model.height(); v += 3) {
      for (int u = 0; u < model.width(); u += 3) {
        Eigen::Vector3d point;
        Eigen::Vector3d ray;
        if (!ground_point(u, v, &point, &ray)) continue;
        // The pixel and its neighbours must see bare road: nothing in front.
        bool clear = true;
        for (const auto& [du, dv] : {std::pair{0, 0}, {1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
          Eigen::Vector3d p;
          Eigen::Vector3d r;
          Hit hit;
          if (!ground_point(u + du, v + dv, &p, &r) ||
              !world_.Intersect({world_from_cam.translation.cast<float>(), r.cast<float>()}, 1e4f,
                                &hit) ||
              hit.primitive != -1) {
            clear = false;
          }
        }
        if (!clear) continue;
        // The texture is filtered over the pixel footprint: the angular pixel
        // size (to the right and lower neighbours) times the range, widened
        // by 1/sqrt(cos) at grazing incidence (see docs/synthetic.md).
        const double range = (point - world_from_cam.translation).norm();
        const auto centre = model.Unproject(Eigen::Vector2d(u, v));
        const auto right =
            model.Unproject(Eigen::Vector2d(u + 1 < model.width() ? u + 1 : u - 1, v));
        const auto below =
            model.Unproject(Eigen::Vector2d(u, v + 1 < model.height() ? v + 1 : v - 1));
        ASSERT_TRUE(centre && right && below);
        const double pixel_angle =
            0.5 * (std::atan2(centre->cross(*right).norm(), centre->dot(*right)) +
                   std::atan2(centre->cross(*below).norm(), centre->dot(*below)));
        const double footprint = range * pixel_angle / std::sqrt(std::max(-ray.z(), 0.05));
        const Rgb albedo = GroundAlbedo(world_.roads(), static_cast<float>(point.x()),
                                        static_cast<float>(point.y()),
                                        static_cast<float>(footprint), world_.texture_seed());
        // Shading of an upward surface, haze, gamma 2.2.
        const double sun = std::max(0.0f, lighting.sun_direction.z());
        const double haze = 1.0 - std::exp(-range / lighting.haze_distance_m);
        const cv::Vec3b pixel = images[c].color.at<cv::Vec3b>(v, u);
        for (int channel = 0; channel < 3; ++channel) {
          const double radiance =
              albedo[channel] * (lighting.ambient[channel] + lighting.sun[channel] * sun);
          const double hazy = radiance + (lighting.sky_horizon[channel] - radiance) * haze;
          const double expected = 255.0 * std::pow(std::min(1.0, hazy), 1.0 / 2.2);
          const double error = std::abs(expected - pixel[2 - channel]);  // BGR
          worst = std::max(worst, error);
          EXPECT_LE(error, 2.0) << "camera " << c << " pixel " << u << "," << v;
        }
        EXPECT_EQ(images[c].instance_ids.at<int32_t>(v, u), -1);
        ++checked;
      }
    }
  }
  EXPECT_GE(checked, 100);
  RecordProperty("worst_error_dn", std::to_string(worst));
}

TEST_F(SyntheticRenderTest, PixelsOutsideTheLensAreBlack) {
  // A unified camera with xi > 1 images only a disc: the corners are invalid.
  std::vector<RigCamera> cameras(1);
  cameras[0].name = "disc";
  cameras[0].model = CreateCameraModel(ProjectionType::kUnified, DistortionType::kNone, 64, 48,
                                       {2.0, 30.0, 30.0, 31.5, 23.5}, {});
  Eigen::Matrix3d body_from_cam;
  body_from_cam << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  cameras[0].body_from_cam = Rigid3d(Eigen::Quaterniond(body_from_cam), Eigen::Vector3d::Zero());
  const Rig rig(cameras);
  const Renderer renderer(world_, rig, RenderOptions{}, 1);
  std::vector<CameraImage> images;
  renderer.Render(0, 0.0, {drive_.frames()[0].world_from_body}, &images);
  const cv::Mat& image = images[0].color;
  int black = 0;
  int lit = 0;
  for (int v = 0; v < image.rows; ++v) {
    for (int u = 0; u < image.cols; ++u) {
      const bool valid = cameras[0].model->Unproject(Eigen::Vector2d(u, v)).has_value();
      const cv::Vec3b pixel = image.at<cv::Vec3b>(v, u);
      if (!valid) {
        EXPECT_EQ(pixel, cv::Vec3b(0, 0, 0)) << u << "," << v;
        EXPECT_EQ(images[0].instance_ids.at<int32_t>(v, u), -1);
        ++black;
      } else if (pixel[0] + pixel[1] + pixel[2] > 30) {
        ++lit;
      }
    }
  }
  EXPECT_GT(black, 100);
  EXPECT_GT(lit, 500);
}

TEST_F(SyntheticRenderTest, DeterministicAcrossThreadCounts) {
  const Rig rig = MakeRig("surround4", 96, 72);
  RenderOptions one = RenderOptions{};
  one.threads = 1;
  RenderOptions two = one;
  two.threads = 2;
  const Renderer a(world_, rig, one, 9);
  const Renderer b(world_, rig, two, 9);
  const Renderer other_seed(world_, rig, two, 10);
  std::vector<CameraImage> ia;
  std::vector<CameraImage> ib;
  std::vector<CameraImage> ic;
  const std::vector<Rigid3d> pose = {drive_.frames()[30].world_from_body};
  a.Render(30, 3.0, pose, &ia);
  b.Render(30, 3.0, pose, &ib);
  other_seed.Render(30, 3.0, pose, &ic);
  for (size_t c = 0; c < rig.size(); ++c) {
    EXPECT_EQ(cv::norm(ia[c].color, ib[c].color, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(ia[c].instance_ids, ib[c].instance_ids, cv::NORM_INF), 0.0);
    // Another seed changes the noise and gains, not the geometry.
    EXPECT_GT(cv::norm(ia[c].color, ic[c].color, cv::NORM_L1), 0.0);
    EXPECT_EQ(cv::norm(ia[c].instance_ids, ic[c].instance_ids, cv::NORM_INF), 0.0);
  }
  // Noise differs between frames too.
  std::vector<CameraImage> next;
  a.Render(31, 3.0, pose, &next);
  EXPECT_GT(cv::norm(ia[0].color, next[0].color, cv::NORM_L1), 0.0);
}

TEST_F(SyntheticRenderTest, CamerasDifferInExposure) {
  const Rig rig = MakeRig("surround4", 32, 24);
  const Renderer renderer(world_, rig, RenderOptions{}, 1);
  std::vector<double> gains;
  for (size_t c = 0; c < rig.size(); ++c) gains.push_back(renderer.CameraGain(c, 0.0));
  EXPECT_GT(
      *std::max_element(gains.begin(), gains.end()) - *std::min_element(gains.begin(), gains.end()),
      0.02);
  // The auto-exposure drifts slowly.
  EXPECT_NE(renderer.CameraGain(0, 0.0), renderer.CameraGain(0, 10.0));
  EXPECT_NEAR(renderer.CameraGain(0, 0.0), renderer.CameraGain(0, 0.1), 0.01);
  // Vignetting darkens towards the edge of the fisheye.
  EXPECT_GT(renderer.Vignetting(0, 16, 12), renderer.Vignetting(0, 0, 0));
}

// The project's ORB front end finds features spread over every image, on
// surfaces near and far (the depth of each keypoint from the world).
TEST_F(SyntheticRenderTest, OrbFindsFeaturesAtEveryDistance) {
  const Rig rig = MakeRig("surround4", 640, 480);
  const Renderer renderer(world_, rig, RenderOptions{}, 1);
  const Rigid3d world_from_body = drive_.frames()[40].world_from_body;
  std::vector<CameraImage> images;
  renderer.Render(40, 4.0, {world_from_body}, &images);
  int near = 0;
  int middle = 0;
  int far = 0;
  for (size_t c = 0; c < rig.size(); ++c) {
    cv::Mat gray;
    cv::cvtColor(images[c].color, gray, cv::COLOR_BGR2GRAY);
    const CameraFeatures features = ExtractFeatures(gray, cv::Mat(), *rig.camera(c).model);
    EXPECT_GE(features.size(), 800u) << "camera " << c;
    // Spread over the image: most cells of a 4 x 4 grid have features.
    std::vector<int> cells(16, 0);
    std::set<int> octaves;
    for (const cv::KeyPoint& keypoint : features.keypoints) {
      ++cells[std::min(3, static_cast<int>(4 * keypoint.pt.y / gray.rows)) * 4 +
              std::min(3, static_cast<int>(4 * keypoint.pt.x / gray.cols))];
      octaves.insert(keypoint.octave);
    }
    EXPECT_GE(std::count_if(cells.begin(), cells.end(), [](int n) { return n > 0; }), 12)
        << "camera " << c;
    EXPECT_GE(octaves.size(), 4u) << "camera " << c;
    const Rigid3d world_from_cam = world_from_body * rig.camera(c).body_from_cam;
    for (const Eigen::Vector3d& bearing : features.bearings) {
      Hit hit;
      const Ray ray{world_from_cam.translation.cast<float>(),
                    (world_from_cam.rotation * bearing).cast<float>()};
      if (!world_.Intersect(ray, 1e4f, &hit)) continue;
      (hit.t < 5.0f ? near : hit.t < 20.0f ? middle : far)++;
    }
  }
  const int total = near + middle + far;
  EXPECT_GE(near, total / 20) << near << " " << middle << " " << far;
  EXPECT_GE(middle, total / 20) << near << " " << middle << " " << far;
  EXPECT_GE(far, total / 20) << near << " " << middle << " " << far;
}

TEST_F(SyntheticRenderTest, MotionBlurSmearsButStaysDeterministic) {
  // Side cameras see the street sweep past: the most blur.
  const Rig rig = MakeRig("surround4", 160, 120);
  RenderOptions options = CleanOptions();
  options.motion_blur = true;
  options.exposure_s = 0.05;
  const Renderer blurred(world_, rig, options, 1);
  ASSERT_EQ(blurred.ShutterSamples(), 4);
  const int samples = blurred.ShutterSamples();
  std::vector<Rigid3d> shutter;
  for (int i = 0; i < samples; ++i) {
    shutter.push_back(drive_.PoseAt(2.0 + 0.05 * ((i + 0.5) / samples - 0.5)));
  }
  std::vector<CameraImage> a;
  std::vector<CameraImage> b;
  blurred.Render(20, 2.0, shutter, &a);
  blurred.Render(20, 2.0, shutter, &b);
  // The blurred image is the average of sharp images across the exposure.
  const Renderer sharp(world_, rig, CleanOptions(), 1);
  std::vector<CameraImage> middle;
  sharp.Render(20, 2.0, {drive_.PoseAt(2.0)}, &middle);
  std::vector<cv::Mat> average(rig.size());
  for (const Rigid3d& pose : shutter) {
    std::vector<CameraImage> instant;
    sharp.Render(20, 2.0, {pose}, &instant);
    for (size_t c = 0; c < rig.size(); ++c) {
      cv::Mat as_float;
      instant[c].color.convertTo(as_float, CV_32FC3, 1.0 / shutter.size());
      if (average[c].empty()) {
        average[c] = as_float;
      } else {
        average[c] += as_float;
      }
    }
  }
  for (const size_t c : {size_t{1}, size_t{3}}) {
    EXPECT_EQ(cv::norm(a[c].color, b[c].color, cv::NORM_INF), 0.0);
    cv::Mat blurred_float;
    cv::Mat middle_float;
    a[c].color.convertTo(blurred_float, CV_32FC3);
    middle[c].color.convertTo(middle_float, CV_32FC3);
    // Compare where the motion matters: pixels whose instantaneous image
    // differs clearly from the exposure average.
    cv::Mat moving;
    cv::cvtColor(cv::abs(middle_float - average[c]), moving, cv::COLOR_BGR2GRAY);
    const cv::Mat mask = moving > 12.0f;
    ASSERT_GT(cv::countNonZero(mask), 100) << "camera " << c;
    const double to_average = cv::norm(blurred_float, average[c], cv::NORM_L1, mask);
    const double to_middle = cv::norm(blurred_float, middle_float, cv::NORM_L1, mask);
    EXPECT_LT(to_average, 0.65 * to_middle) << "camera " << c;
  }
}

}  // namespace
}  // namespace mcoo::synthetic
