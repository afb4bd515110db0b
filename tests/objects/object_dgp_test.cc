// The object observation model and the geometric association check on real
// multi-camera annotations: the DGP test scenes (../shared/data/dgp_multicam,
// two scenes of 3 and 6 pinhole cameras, 1936x1216, per-image world poses,
// per-camera 3-D boxes and 2-D boxes). The dataset's 2-D boxes are its own
// projections of its 3-D boxes, so they test our camera model, poses, local
// planes and box-extent prediction against an independent implementation.

#include <algorithm>
#include <array>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "graph/geometry/rigid3.h"
#include "slam/camera/camera_model.h"
#include "slam/eval/trajectory_eval.h"
#include "slam/objects/ellipse.h"
#include "slam/objects/ellipsoid.h"
#include "slam/objects/object_mapper.h"
#include "slam/objects/object_observation.h"
#include "test_util.h"

namespace mcoo::objects {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kDgp = "dgp_multicam/test_scene";

json ReadJson(const fs::path& path) { return json::parse(testing::ReadFile(path)); }

Eigen::Quaterniond Quaternion(const json& rotation) {
  return Eigen::Quaterniond(rotation.at("qw").get<double>(), rotation.at("qx").get<double>(),
                            rotation.at("qy").get<double>(), rotation.at("qz").get<double>())
      .normalized();
}

Rigid3d Pose(const json& pose) {
  const json& t = pose.at("translation");
  return Rigid3d(
      Quaternion(pose.at("rotation")),
      Eigen::Vector3d(t.at("x").get<double>(), t.at("y").get<double>(), t.at("z").get<double>()));
}

// One annotated object in one image.
struct DgpBox {
  int64_t instance = 0;
  std::array<double, 4> bbox{};  // x_min, y_min, x_max, y_max
  Ellipsoid box3d;               // world frame: the box's centre, rotation, half sizes
  double truncation = 0.0;
};

// One image.
struct DgpView {
  std::string scene;
  std::string camera;
  Rigid3d world_from_cam;
  std::shared_ptr<const CameraModel> model;
  std::vector<DgpBox> boxes;  // those with both a 2-D and a 3-D annotation
};

std::vector<DgpView> LoadScene(const fs::path& dir) {
  fs::path scene_file;
  fs::path calibration_file;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("scene_", 0) == 0 && entry.path().extension() == ".json") {
      scene_file = entry.path();
    }
  }
  for (const auto& entry : fs::directory_iterator(dir / "calibration")) {
    calibration_file = entry.path();
  }
  const json scene = ReadJson(scene_file);
  const json calibration = ReadJson(calibration_file);
  std::map<std::string, json> intrinsics;
  for (size_t i = 0; i < calibration.at("names").size(); ++i) {
    intrinsics[calibration["names"][i].get<std::string>()] = calibration.at("intrinsics")[i];
  }
  std::map<std::string, json> data;
  for (const json& datum : scene.at("data")) data[datum.at("key").get<std::string>()] = datum;

  std::vector<DgpView> views;
  for (const json& sample : scene.at("samples")) {
    for (const json& key : sample.at("datum_keys")) {
      const json& datum = data.at(key.get<std::string>());
      if (!datum.at("datum").contains("image")) continue;
      const json& image = datum["datum"]["image"];
      DgpView view;
      view.scene = dir.filename().string();
      view.camera = datum.at("id").at("name").get<std::string>();
      view.world_from_cam = Pose(image.at("pose"));
      const json& k = intrinsics.at(view.camera);
      view.model = CreateCameraModel(ProjectionType::kPinhole, DistortionType::kNone,
                                     image.at("width").get<int>(), image.at("height").get<int>(),
                                     {k.at("fx").get<double>(), k.at("fy").get<double>(),
                                      k.at("cx").get<double>(), k.at("cy").get<double>()},
                                     {});
      const json& annotations = image.at("annotations");
      std::map<int64_t, std::array<double, 4>> boxes_2d;
      const json file_2d = ReadJson(dir / annotations.at("0").get<std::string>());
      for (const json& a : file_2d.at("annotations")) {
        const json& b = a.at("box");
        const double x = b.at("x").get<double>();
        const double y = b.at("y").get<double>();
        boxes_2d[a.at("instance_id").get<int64_t>()] = {x, y, x + b.at("w").get<double>(),
                                                        y + b.at("h").get<double>()};
      }
      const json file_3d = ReadJson(dir / annotations.at("1").get<std::string>());
      for (const json& a : file_3d.at("annotations")) {
        const auto box_2d = boxes_2d.find(a.at("instance_id").get<int64_t>());
        if (box_2d == boxes_2d.end()) continue;
        const json& b = a.at("box");
        DgpBox box;
        box.instance = box_2d->first;
        box.bbox = box_2d->second;
        // DGP boxes: length along the box's x, width along y, height along z.
        const Rigid3d world_from_box = view.world_from_cam * Pose(b.at("pose"));
        box.box3d.center = world_from_box.translation;
        box.box3d.rotation = world_from_box.rotation;
        box.box3d.semi_axes =
            0.5 * Eigen::Vector3d(b.at("length").get<double>(), b.at("width").get<double>(),
                                  b.at("height").get<double>());
        box.truncation = b.at("truncation").get<double>();
        view.boxes.push_back(box);
      }
      views.push_back(std::move(view));
    }
  }
  return views;
}

std::vector<DgpView> LoadAll() {
  std::vector<DgpView> views;
  for (const char* scene : {"scene_01", "scene_02"}) {
    std::vector<DgpView> more = LoadScene(testing::SharedDataDir() / kDgp / scene);
    views.insert(views.end(), more.begin(), more.end());
  }
  return views;
}

// A box wholly inside the image (its 2-D annotation is not clipped) and
// large enough that integer pixel edges do not dominate.
bool Clear(const DgpBox& box, const CameraModel& model) {
  return box.truncation == 0.0 && box.bbox[0] >= 2.0 && box.bbox[1] >= 2.0 &&
         box.bbox[2] <= model.width() - 3.0 && box.bbox[3] <= model.height() - 3.0 &&
         box.bbox[2] - box.bbox[0] >= 16.0 && box.bbox[3] - box.bbox[1] >= 16.0;
}

std::optional<ObjectObservation> Observe(const DgpView& view, const DgpBox& box) {
  Detection detection;
  detection.label = "car";
  detection.score = 0.9;
  detection.bbox = box.bbox;  // box only: the ellipse inscribed in it
  return MakeObservation(detection, *view.model, view.world_from_cam, Rigid3d::Identity());
}

ObjectLandmark Landmark(const Ellipsoid& ellipsoid, const std::string& label) {
  ObjectLandmark landmark;
  landmark.initialized = true;
  landmark.label = label;
  landmark.ellipsoid = ellipsoid;
  return landmark;
}

double Median(const std::vector<double>& values) { return ComputeErrorStats(values).median; }

double Quantile(std::vector<double> values, double q) {
  std::sort(values.begin(), values.end());
  return values[static_cast<size_t>(q * static_cast<double>(values.size() - 1))];
}

TEST(ObjectDgpTest, BoxExtentPredictsTheAnnotatedBoxesOfRealCameras) {
  MCOO_REQUIRE_SHARED_DATA(kDgp);
  const std::vector<DgpView> views = LoadAll();
  ASSERT_EQ(views.size(), 27u);  // 3 samples x (3 + 6) cameras

  // The box-like model at weight 1 predicts the extent of the 3-D box's
  // projection (a true box), at 0 the inscribed ellipsoid's outline.
  ObjectMapperOptions box_options;
  box_options.box_silhouette_weight = 1.0;
  const ObjectMapper box_model(box_options);
  ObjectMapperOptions blend_options;  // the default blend, 0.5
  const ObjectMapper blend_model(blend_options);
  std::vector<double> box_iou;
  std::vector<double> blend_iou;
  std::vector<double> outline_iou;
  std::vector<double> width_ratio;  // observed over the ellipsoid outline's, on the plane
  std::set<std::string> cameras;
  for (const DgpView& view : views) {
    for (const DgpBox& box : view.boxes) {
      if (!Clear(box, *view.model)) continue;
      const std::optional<ObjectObservation> observation = Observe(view, box);
      ASSERT_TRUE(observation) << view.scene << " " << view.camera << " " << box.instance;
      const ObjectLandmark car = Landmark(box.box3d, "car");
      const ObjectLandmark round = Landmark(box.box3d, "tree");  // not box-like
      const std::optional<Ellipse2d> as_box = box_model.PredictEllipse(car, *observation);
      const std::optional<Ellipse2d> blended = blend_model.PredictEllipse(car, *observation);
      const std::optional<Ellipse2d> outline = blend_model.PredictEllipse(round, *observation);
      ASSERT_TRUE(as_box && blended && outline) << view.camera << " " << box.instance;
      box_iou.push_back(EllipseIoU(*as_box, observation->ellipse));
      blend_iou.push_back(EllipseIoU(*blended, observation->ellipse));
      outline_iou.push_back(EllipseIoU(*outline, observation->ellipse));
      const Gaussian2d g = EllipseToGaussian(*outline);
      width_ratio.push_back(observation->ellipse.semi_axes.x() / std::sqrt(g.covariance(0, 0)));
      cameras.insert(view.scene + "/" + view.camera);
    }
  }
  ASSERT_GE(box_iou.size(), 100u);
  EXPECT_GE(cameras.size(), 8u);  // of the 9 cameras of the two rigs
  // Our projection of the 3-D boxes through the calibration and the poses
  // lands on the dataset's own 2-D boxes.
  EXPECT_GT(Median(box_iou), 0.95);
  EXPECT_GT(Quantile(box_iou, 0.1), 0.85);
  // The inscribed ellipsoid's outline is narrower than a box's silhouette
  // (the reason for the box-like model), and the blend lies between.
  EXPECT_GT(Median(width_ratio), 1.1);
  EXPECT_LT(Median(outline_iou), Median(blend_iou));
  EXPECT_LT(Median(blend_iou), Median(box_iou));
}

TEST(ObjectDgpTest, TheGeometricCheckPicksTheAnnotatedObject) {
  MCOO_REQUIRE_SHARED_DATA(kDgp);
  // Every annotated object of an image is a candidate for each of that
  // image's boxes; the association score (IoU x exp(-sqrt(W2)/C), box-like)
  // must rank the true one first and keep the tracker's link to it. With
  // the box silhouette exact (weight 1: these boxes are projected boxes)
  // the true object also clears the bar of the Hungarian re-assignment.
  const ObjectMapper mapper{ObjectMapperOptions{}};
  ObjectMapperOptions box_options;
  box_options.box_silhouette_weight = 1.0;
  const ObjectMapper box_mapper(box_options);
  const AssociationOptions& association = mapper.options().association;
  size_t boxes = 0;
  size_t ranked_first = 0;
  size_t linked = 0;
  size_t assignable = 0;
  size_t contested = 0;  // boxes with another candidate scoring above zero
  for (const DgpView& view : LoadAll()) {
    for (const DgpBox& box : view.boxes) {
      if (!Clear(box, *view.model)) continue;
      const std::optional<ObjectObservation> observation = Observe(view, box);
      ASSERT_TRUE(observation);
      double true_score = 0.0;
      double best_other = 0.0;
      for (const DgpBox& other : view.boxes) {
        const double score = mapper.Score(Landmark(other.box3d, "car"), *observation);
        if (other.instance == box.instance) {
          true_score = score;
        } else {
          best_other = std::max(best_other, score);
        }
      }
      ++boxes;
      if (true_score > best_other) ++ranked_first;
      if (true_score >= association.accept_score) ++linked;
      if (box_mapper.Score(Landmark(box.box3d, "car"), *observation) >= association.assign_score) {
        ++assignable;
      }
      if (best_other > 0.0) ++contested;
    }
  }
  ASSERT_GE(boxes, 100u);
  EXPECT_GT(contested, 10u);  // overlapping boxes: a real test of the ranking
  EXPECT_EQ(ranked_first, boxes);
  EXPECT_EQ(linked, boxes);
  EXPECT_GE(static_cast<double>(assignable), 0.95 * static_cast<double>(boxes));
}

}  // namespace
}  // namespace mcoo::objects
