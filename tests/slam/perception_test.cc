#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "graph/util/error.h"
#include "slam/camera/camera_model.h"
#include "slam/rig/rig.h"
#include "slam/sequence/grounded_sam.h"
#include "slam/sequence/mask_codec.h"
#include "slam/sequence/perception.h"
#include "test_util.h"

namespace mcoo {
namespace {

using Json = nlohmann::json;

// The message of the InputError `function` throws, or "" when it does not throw.
template <typename Function>
std::string InputErrorOf(Function&& function) {
  try {
    function();
  } catch (const InputError& error) {
    return error.what();
  }
  return "";
}

Json ValidDetection() {
  return Json{{"label", "car"}, {"score", 0.9}, {"bbox", {10.0, 20.0, 30.0, 40.0}}};
}

// Two cameras, the second with four detections.
Json ValidFrame() {
  Json frame = {{"frame", 12}, {"timestamp_ns", 1200}, {"cameras", Json::array()}};
  frame["cameras"].push_back({{"camera", "cam0"}, {"detections", {ValidDetection()}}});
  Json second = {{"camera", 1}, {"detections", Json::array()}};
  for (int i = 0; i < 4; ++i) second["detections"].push_back(ValidDetection());
  frame["cameras"].push_back(second);
  return frame;
}

std::shared_ptr<const CameraModel> Pinhole(int width, int height) {
  return CreateCameraModel(ProjectionType::kPinhole, DistortionType::kNone, width, height,
                           {100.0, 100.0, width / 2.0, height / 2.0}, {});
}

TEST(Perception, ParsesEveryField) {
  const std::string text = R"({
    "version": 1, "frame": 7, "timestamp_ns": 700, "embedding_model": "clip-vit-b32",
    "cameras": [
      {"camera": "front", "image_embedding": [0.5, 0.25],
       "detections": [
         {"label": "traffic light", "score": 0.75, "bbox": [1, 2, 5, 9],
          "contour": [[1, 2], [5, 2], [5, 9]],
          "mask": {"size": [2, 3], "counts": [1, 2, 3]},
          "track_id": 4, "view_group": 2, "embedding": [1, 0, 0],
          "crop_embeddings": {"full": [0, 1, 0], "masked_no_bg": [0, 0, 1]},
          "gt": {"instance_id": 99, "label": "traffic_light"},
          "area": 12}]},
      {"camera": 2, "detections": [
         {"label": "car", "score": 1, "bbox": [0, 0, 0, 0],
          "mask": {"size": [2, 3], "counts": "123"}}]},
      {"camera": "cam1"}]})";
  const FramePerception perception = ParsePerceptionJson(text, "p.json");
  EXPECT_EQ(perception.frame, 7);
  EXPECT_EQ(perception.timestamp_ns, 700);
  EXPECT_EQ(perception.embedding_model, "clip-vit-b32");
  EXPECT_TRUE(ParsePerceptionJson(ValidFrame().dump(), "p.json").embedding_model.empty());
  ASSERT_EQ(perception.cameras.size(), 3u);
  const CameraPerception& front = perception.cameras[0];
  EXPECT_EQ(front.camera, "front");
  EXPECT_EQ(front.camera_index, -1);
  EXPECT_EQ(front.image_embedding, (std::vector<float>{0.5f, 0.25f}));
  ASSERT_EQ(front.detections.size(), 1u);
  const Detection& light = front.detections[0];
  EXPECT_EQ(light.label, "traffic light");
  EXPECT_DOUBLE_EQ(light.score, 0.75);
  EXPECT_EQ(light.bbox, (std::array<double, 4>{1, 2, 5, 9}));
  ASSERT_EQ(light.contour.size(), 3u);
  EXPECT_EQ(light.contour[1], Eigen::Vector2d(5, 2));
  ASSERT_TRUE(light.mask.has_value());
  EXPECT_EQ(light.mask->height, 2);
  EXPECT_EQ(light.mask->width, 3);
  EXPECT_EQ(light.mask->counts, (std::vector<uint32_t>{1, 2, 3}));
  EXPECT_EQ(light.mask->Area(), 2u);
  EXPECT_EQ(light.track_id, 4);
  EXPECT_EQ(light.view_group, 2);
  EXPECT_EQ(light.embedding.size(), 3u);
  ASSERT_TRUE(light.crop_embeddings.has_value());
  EXPECT_EQ(light.crop_embeddings->full.size(), 3u);
  EXPECT_TRUE(light.crop_embeddings->masked.empty());
  ASSERT_TRUE(light.gt.has_value());
  EXPECT_EQ(light.gt->instance_id, 99);
  EXPECT_EQ(light.gt->label, "traffic_light");
  EXPECT_EQ(perception.cameras[1].camera_index, 2);
  EXPECT_TRUE(perception.cameras[1].camera.empty());
  // The compressed string "123" decodes to the same runs as [1, 2, 3].
  EXPECT_EQ(perception.cameras[1].detections[0].mask->counts, (std::vector<uint32_t>{1, 2, 3}));
  EXPECT_FALSE(perception.cameras[1].detections[0].track_id.has_value());
  EXPECT_TRUE(perception.cameras[2].detections.empty());
}

TEST(Perception, WriteThenReadRoundTrips) {
  FramePerception perception;
  perception.frame = 3;
  perception.timestamp_ns = 123456789;
  perception.embedding_model = "clip-vit-l14";
  CameraPerception camera;
  camera.camera = "cam1";
  camera.image_embedding = {0.1f, 0.2f, 0.3f};
  Detection detection;
  detection.label = "person";
  detection.score = 0.5;
  detection.bbox = {1.5, 2.5, 10.25, 20.0};
  detection.contour = {{1.5, 2.5}, {10.25, 2.5}, {10.25, 20.0}, {1.5, 20.0}};
  detection.mask = RleMask{4, 5, {3, 4, 0, 2, 11}};
  detection.track_id = 17;
  detection.view_group = 1;
  detection.embedding = {0.6f, 0.8f};
  detection.crop_embeddings = CropEmbeddings{{1.0f, 0.0f}, {0.0f, 1.0f}, {0.7f, 0.7f}};
  detection.gt = DetectionGroundTruth{42, "pedestrian"};
  camera.detections.push_back(detection);
  perception.cameras.push_back(camera);

  for (const bool compress : {true, false}) {
    PerceptionWriteOptions options;
    options.compress_masks = compress;
    const std::string text = PerceptionToJson(perception, options);
    EXPECT_EQ(Json::parse(text)["cameras"][0]["detections"][0]["mask"]["counts"].is_string(),
              compress);
    // Floats are written in their shortest form, not as 0.10000000149011612.
    EXPECT_NE(text.find("0.1,"), std::string::npos) << text;
    const FramePerception back = ParsePerceptionJson(text, "round trip");
    EXPECT_EQ(back.frame, 3);
    EXPECT_EQ(back.timestamp_ns, 123456789);
    EXPECT_EQ(back.embedding_model, "clip-vit-l14");
    ASSERT_EQ(back.cameras.size(), 1u);
    EXPECT_EQ(back.cameras[0].camera, "cam1");
    EXPECT_EQ(back.cameras[0].image_embedding, camera.image_embedding);
    const Detection& read = back.cameras[0].detections.at(0);
    EXPECT_EQ(read.label, "person");
    EXPECT_EQ(read.bbox, detection.bbox);
    EXPECT_EQ(read.contour, detection.contour);
    EXPECT_EQ(read.mask->counts, detection.mask->counts);
    EXPECT_EQ(read.track_id, 17);
    EXPECT_EQ(read.view_group, 1);
    EXPECT_EQ(read.embedding, detection.embedding);
    EXPECT_EQ(read.crop_embeddings->masked_no_bg, detection.crop_embeddings->masked_no_bg);
    EXPECT_EQ(read.gt->instance_id, 42);
  }

  testing::TempDir dir;
  const auto path = dir / "perception" / PerceptionFileName(3);
  WritePerceptionJson(perception, path);
  EXPECT_EQ(ReadPerceptionJson(path).cameras[0].detections[0].label, "person");
  EXPECT_FALSE(std::filesystem::exists(path.string() + ".tmp"));
}

TEST(Perception, WriterRefusesInvalidData) {
  FramePerception perception;
  perception.frame = 1;
  CameraPerception camera;
  camera.camera = "cam0";
  Detection detection;
  detection.label = "car";
  detection.score = 2.0;
  camera.detections.push_back(detection);
  perception.cameras.push_back(camera);
  EXPECT_NE(InputErrorOf([&] {
              PerceptionToJson(perception);
            }).find("cameras[0].detections[0].score: must be a number in [0, 1]"),
            std::string::npos);
}

TEST(Perception, ErrorsNameTheFileAndJsonPath) {
  struct Case {
    std::string name;
    std::function<void(Json&)> edit;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"bbox order",
       [](Json& j) {
         j["cameras"][1]["detections"][3]["bbox"] = {5, 0, 4, 1};
       },
       "perception/000012.json: cameras[1].detections[3].bbox: x_max < x_min"},
      {"bbox y order",
       [](Json& j) {
         j["cameras"][0]["detections"][0]["bbox"] = {0, 5, 4, 1};
       },
       "cameras[0].detections[0].bbox: y_max < y_min"},
      {"bbox size",
       [](Json& j) {
         j["cameras"][0]["detections"][0]["bbox"] = {0, 5, 4};
       },
       "cameras[0].detections[0].bbox: expected [x_min, y_min, x_max, y_max]"},
      {"bbox type", [](Json& j) { j["cameras"][0]["detections"][0]["bbox"][2] = "4"; },
       "cameras[0].detections[0].bbox[2]: expected a number, got a string"},
      {"score range", [](Json& j) { j["cameras"][1]["detections"][0]["score"] = 1.5; },
       "cameras[1].detections[0].score: must be a number in [0, 1]"},
      {"negative score", [](Json& j) { j["cameras"][1]["detections"][0]["score"] = -0.1; },
       "cameras[1].detections[0].score: must be a number in [0, 1]"},
      {"missing label", [](Json& j) { j["cameras"][0]["detections"][0].erase("label"); },
       "cameras[0].detections[0].label: missing required field"},
      {"label type", [](Json& j) { j["cameras"][0]["detections"][0]["label"] = 3; },
       "cameras[0].detections[0].label: expected a string, got an integer"},
      {"empty label", [](Json& j) { j["cameras"][0]["detections"][0]["label"] = ""; },
       "cameras[0].detections[0].label: empty label"},
      {"short polygon",
       [](Json& j) {
         j["cameras"][1]["detections"][2]["contour"] = {{0, 0}, {1, 1}};
       },
       "cameras[1].detections[2].contour: a polygon needs at least 3 points, got 2"},
      {"polygon point",
       [](Json& j) {
         j["cameras"][1]["detections"][2]["contour"] = {{0, 0}, {1, 1}, {2}};
       },
       "cameras[1].detections[2].contour[2]: expected [x, y]"},
      {"mask sum",
       [](Json& j) {
         j["cameras"][0]["detections"][0]["mask"] = {{"size", {2, 2}}, {"counts", {1, 2}}};
       },
       "cameras[0].detections[0].mask.counts: runs sum to 3 pixels but size is 2x2 = 4"},
      {"compressed mask sum",
       [](Json& j) {
         j["cameras"][0]["detections"][0]["mask"] = {{"size", {2, 2}}, {"counts", "12"}};
       },
       "cameras[0].detections[0].mask.counts: runs sum to 3 pixels"},
      {"bad compressed mask",
       [](Json& j) {
         j["cameras"][0]["detections"][0]["mask"] = {{"size", {2, 2}}, {"counts", "1 2"}};
       },
       "cameras[0].detections[0].mask.counts: malformed compressed RLE: invalid character"},
      {"negative run",
       [](Json& j) {
         j["cameras"][0]["detections"][0]["mask"] = {{"size", {2, 2}}, {"counts", {5, -1}}};
       },
       "cameras[0].detections[0].mask.counts[1]: run length must be in [0, 2^32)"},
      {"mask size",
       [](Json& j) {
         j["cameras"][0]["detections"][0]["mask"] = {{"size", {0, 2}}, {"counts", Json::array()}};
       },
       "cameras[0].detections[0].mask.size: height and width must be in [1, 2^20]"},
      {"embedding dims",
       [](Json& j) {
         j["cameras"][1]["detections"][0]["embedding"] = {1, 0, 0, 0};
         j["cameras"][1]["detections"][1]["embedding"] = {1, 0, 0};
       },
       "cameras[1].detections[1].embedding: embedding has 3 dimensions but "
       "cameras[1].detections[0].embedding has 4"},
      {"crop embedding dims",
       [](Json& j) {
         j["cameras"][0]["detections"][0]["embedding"] = {1, 0};
         j["cameras"][1]["detections"][0]["crop_embeddings"] = {{"masked", {1, 0, 0}}};
       },
       "cameras[1].detections[0].crop_embeddings.masked: embedding has 3 dimensions"},
      {"image embedding dims",
       [](Json& j) {
         j["cameras"][0]["image_embedding"] = {1, 0};
         j["cameras"][1]["image_embedding"] = {1};
       },
       "cameras[1].image_embedding: image_embedding has 1 dimensions"},
      {"empty embedding",
       [](Json& j) { j["cameras"][0]["detections"][0]["embedding"] = Json::array(); },
       "cameras[0].detections[0].embedding: empty array"},
      {"track id type", [](Json& j) { j["cameras"][0]["detections"][0]["track_id"] = 1.5; },
       "cameras[0].detections[0].track_id: expected an integer, got a number"},
      {"duplicate camera", [](Json& j) { j["cameras"][1]["camera"] = "cam0"; },
       "cameras[1].camera: camera 'cam0' listed twice"},
      {"camera type", [](Json& j) { j["cameras"][1]["camera"] = true; },
       "cameras[1].camera: expected a camera name or index, got a boolean"},
      {"negative camera", [](Json& j) { j["cameras"][1]["camera"] = -1; },
       "cameras[1].camera: camera index must be non-negative"},
      {"missing frame", [](Json& j) { j.erase("frame"); }, "frame: missing required field"},
      {"null frame", [](Json& j) { j["frame"] = nullptr; }, "frame: missing required field"},
      {"frame type", [](Json& j) { j["frame"] = "12"; }, "frame: expected an integer"},
      {"cameras type", [](Json& j) { j["cameras"] = Json::object(); },
       "cameras: expected an array, got an object"},
      {"version", [](Json& j) { j["version"] = 2; }, "version: unsupported version"},
      {"embedding model", [](Json& j) { j["embedding_model"] = ""; },
       "embedding_model: empty name"},
      {"embedding model type", [](Json& j) { j["embedding_model"] = 3; },
       "embedding_model: expected a string"},
  };
  for (const Case& test_case : cases) {
    Json document = ValidFrame();
    test_case.edit(document);
    const std::string message =
        InputErrorOf([&] { ParsePerceptionJson(document.dump(), "perception/000012.json"); });
    EXPECT_NE(message.find(test_case.expected), std::string::npos)
        << test_case.name << ": got '" << message << "'";
    EXPECT_EQ(message.rfind("perception/000012.json: ", 0), 0u) << test_case.name;
  }
  EXPECT_NO_THROW(ParsePerceptionJson(ValidFrame().dump(), "valid"));
  Json nulls = ValidFrame();  // null means absent for optional fields (Python's None)
  nulls["timestamp_ns"] = nullptr;
  nulls["cameras"][0]["detections"][0]["embedding"] = nullptr;
  nulls["cameras"][0]["detections"][0]["track_id"] = nullptr;
  nulls["cameras"][0]["detections"][0]["mask"] = nullptr;
  const FramePerception parsed = ParsePerceptionJson(nulls.dump(), "nulls");
  EXPECT_FALSE(parsed.timestamp_ns.has_value());
  EXPECT_FALSE(parsed.cameras[0].detections[0].mask.has_value());
}

TEST(Perception, RejectsMalformedJson) {
  EXPECT_NE(InputErrorOf([] {
              ParsePerceptionJson("{\"frame\": 1,", "f.json");
            }).find("f.json: invalid JSON"),
            std::string::npos);
  // Python's json.dump writes NaN for a NaN score; JSON has no such literal.
  EXPECT_NE(InputErrorOf([] {
              ParsePerceptionJson(R"({"frame": 1, "cameras": [{"camera": 0, "detections":
                  [{"label": "a", "score": NaN, "bbox": [0, 0, 1, 1]}]}]})",
                                  "f.json");
            }).find("invalid JSON"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([] {
              ParsePerceptionJson("[]", "f.json");
            }).find("f.json: expected an object, got an array"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([] {
              ReadPerceptionJson("/nonexistent/000001.json");
            }).find("/nonexistent/000001.json: cannot open"),
            std::string::npos);
}

TEST(Perception, ReportsHowManyProblemsFollowTheFirst) {
  Json document = ValidFrame();
  document["cameras"][0]["detections"][0]["score"] = 3;
  document["cameras"][1]["detections"][1]["score"] = 3;
  const std::string message = InputErrorOf([&] { ParsePerceptionJson(document.dump(), "f"); });
  EXPECT_NE(message.find("(and 1 more problems)"), std::string::npos) << message;
}

TEST(Perception, ResolvesCamerasAgainstTheRig) {
  Rig rig;
  rig.AddCamera(RigCamera{"front", Pinhole(3, 2), Rigid3d(), {}, std::nullopt, ""});
  rig.AddCamera(RigCamera{"back", Pinhole(3, 2), Rigid3d(), {}, std::nullopt, ""});

  FramePerception perception = ParsePerceptionJson(
      R"({"frame": 0, "cameras": [{"camera": "back"}, {"camera": 0,
          "detections": [{"label": "a", "score": 0.5, "bbox": [0, 0, 1, 1],
                          "mask": {"size": [2, 3], "counts": [6]}}]}]})",
      "f.json");
  ResolvePerceptionCameras(&perception, rig, "f.json");
  EXPECT_EQ(perception.cameras[0].camera_index, 1);
  EXPECT_EQ(perception.cameras[1].camera_index, 0);
  EXPECT_EQ(perception.cameras[1].camera, "front");
  ASSERT_NE(perception.FindCamera(1), nullptr);
  EXPECT_EQ(perception.FindCamera(1)->camera, "back");
  EXPECT_EQ(perception.FindCamera(2), nullptr);

  FramePerception unknown =
      ParsePerceptionJson(R"({"frame": 0, "cameras": [{"camera": "left"}]})", "f.json");
  EXPECT_NE(InputErrorOf([&] {
              ResolvePerceptionCameras(&unknown, rig, "f.json");
            }).find("f.json: cameras[0].camera: no rig camera named 'left'"),
            std::string::npos);
  FramePerception out_of_range =
      ParsePerceptionJson(R"({"frame": 0, "cameras": [{"camera": 5}]})", "f.json");
  EXPECT_NE(InputErrorOf([&] {
              ResolvePerceptionCameras(&out_of_range, rig, "f.json");
            }).find("camera index 5 out of range for a rig of 2 cameras"),
            std::string::npos);
  // The same camera by name and by index.
  FramePerception twice = ParsePerceptionJson(
      R"({"frame": 0, "cameras": [{"camera": "front"}, {"camera": 0}]})", "f.json");
  EXPECT_NE(InputErrorOf([&] {
              ResolvePerceptionCameras(&twice, rig, "f.json");
            }).find("cameras[1].camera: camera 'front' listed twice"),
            std::string::npos);
  FramePerception wrong_size = ParsePerceptionJson(
      R"({"frame": 0, "cameras": [{"camera": 1, "detections": [{"label": "a", "score": 0.5,
          "bbox": [0, 0, 1, 1], "mask": {"size": [3, 2], "counts": [6]}}]}]})",
      "f.json");
  EXPECT_NE(InputErrorOf([&] {
              ResolvePerceptionCameras(&wrong_size, rig, "f.json");
            }).find("cameras[0].detections[0].mask.size: mask is 3x2"),
            std::string::npos);
}

TEST(Perception, FileNamesArePaddedButPlainNamesAreFound) {
  EXPECT_EQ(PerceptionFileName(12), "000012.json");
  EXPECT_EQ(PerceptionFileName(1234567), "1234567.json");
  testing::TempDir dir;
  testing::WriteFile(dir / "000012.json", "{}");
  testing::WriteFile(dir / "7.json", "{}");
  EXPECT_EQ(FindPerceptionFile(dir.path(), 12), dir / "000012.json");
  EXPECT_EQ(FindPerceptionFile(dir.path(), 7), dir / "7.json");
  EXPECT_FALSE(FindPerceptionFile(dir.path(), 8).has_value());
}

TEST(RleCounts, MatchesCocoCompressedStrings) {
  // Hand-encoded with pycocotools' rule (5-bit groups + 48, 0x20 = more, delta for i > 2).
  EXPECT_EQ(EncodeRleCounts({0, 5, 3}), "053");
  EXPECT_EQ(EncodeRleCounts({100}), "T3");
  EXPECT_EQ(EncodeRleCounts({1, 10, 3, 2}), "1:3H");  // counts[3] - counts[1] = -8 -> 'H'
  std::string error;
  EXPECT_EQ(DecodeRleCounts("T3", &error), (std::vector<uint32_t>{100}));
  EXPECT_EQ(DecodeRleCounts("1:3H", &error), (std::vector<uint32_t>{1, 10, 3, 2}));
  EXPECT_EQ(DecodeRleCounts("", &error), (std::vector<uint32_t>{}));

  std::mt19937 random(7);
  std::uniform_int_distribution<uint32_t> run(0, 5000);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<uint32_t> counts(1 + trial);
    for (uint32_t& count : counts) count = run(random);
    if (trial == 0) counts = {4000000000u};
    const std::optional<std::vector<uint32_t>> decoded =
        DecodeRleCounts(EncodeRleCounts(counts), &error);
    ASSERT_TRUE(decoded.has_value()) << error;
    EXPECT_EQ(*decoded, counts);
  }
}

TEST(RleCounts, RejectsMalformedStrings) {
  std::string error;
  EXPECT_FALSE(DecodeRleCounts("T", &error).has_value());  // continuation bit at the end
  EXPECT_NE(error.find("ends inside a run"), std::string::npos);
  EXPECT_FALSE(DecodeRleCounts("1 2", &error).has_value());
  EXPECT_NE(error.find("invalid character at offset 1"), std::string::npos);
  EXPECT_FALSE(DecodeRleCounts("H", &error).has_value());  // a negative first run
  EXPECT_NE(error.find("outside [0, 2^32)"), std::string::npos);
  EXPECT_FALSE(DecodeRleCounts("ooooooooo0", &error).has_value());
  EXPECT_NE(error.find("too long"), std::string::npos);
}

TEST(MaskCodec, EncodesColumnMajorFromBackground) {
  cv::Mat mask(2, 2, CV_8UC1, cv::Scalar(0));
  mask.at<uint8_t>(0, 1) = 1;  // row 0, column 1: pixel 2 in column-major order
  const RleMask rle = EncodeRleMask(mask);
  EXPECT_EQ(rle.height, 2);
  EXPECT_EQ(rle.width, 2);
  EXPECT_EQ(rle.counts, (std::vector<uint32_t>{2, 1, 1}));
  cv::Mat full(2, 2, CV_8UC1, cv::Scalar(9));
  EXPECT_EQ(EncodeRleMask(full).counts, (std::vector<uint32_t>{0, 4}));

  const cv::Mat decoded = DecodeRleMask(rle);
  EXPECT_EQ(decoded.at<uint8_t>(0, 1), 255);
  EXPECT_EQ(cv::countNonZero(decoded), 1);

  cv::Mat random_mask(37, 53, CV_8UC1);
  cv::randu(random_mask, 0, 2);
  const cv::Mat round_trip = DecodeRleMask(EncodeRleMask(random_mask));
  EXPECT_EQ(cv::countNonZero(round_trip != (random_mask * 255)), 0);

  EXPECT_NE(InputErrorOf([] {
              DecodeRleMask(RleMask{2, 2, {1, 1}});
            }).find("runs sum to 2"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([] { EncodeRleMask(cv::Mat(2, 2, CV_32F)); }).find("8-bit"),
            std::string::npos);
}

TEST(MaskCodec, MasksAndContoursInterconvert) {
  cv::Mat rectangle(40, 60, CV_8UC1, cv::Scalar(0));
  rectangle(cv::Rect(10, 5, 20, 15)).setTo(255);
  const Polygon2d contour = MaskToContour(rectangle);
  ASSERT_EQ(contour.size(), 4u);  // collinear points are compressed away
  EXPECT_EQ(cv::countNonZero(ContourToMask(contour, 40, 60) != rectangle), 0);

  cv::Mat blobs(80, 80, CV_8UC1, cv::Scalar(0));
  cv::circle(blobs, {25, 30}, 15, cv::Scalar(255), cv::FILLED);
  cv::circle(blobs, {65, 65}, 5, cv::Scalar(255), cv::FILLED);
  const std::vector<Polygon2d> contours = MaskToContours(blobs);
  ASSERT_EQ(contours.size(), 2u);
  const cv::Mat large = ContourToMask(contours[0], 80, 80);  // largest first
  cv::Mat big_circle = blobs.clone();
  big_circle(cv::Rect(50, 50, 30, 30)).setTo(0);
  const double iou = static_cast<double>(cv::countNonZero(large & big_circle)) /
                     cv::countNonZero(large | big_circle);
  EXPECT_GT(iou, 0.97);
  EXPECT_EQ(large.at<uint8_t>(65, 65), 0);

  // Through RLE: a perception mask yields a polygon and back.
  const RleMask rle = EncodeRleMask(rectangle);
  EXPECT_EQ(rle.Area(), 300u);
  EXPECT_EQ(MaskToContour(DecodeRleMask(rle)), contour);
  EXPECT_TRUE(MaskToContour(cv::Mat(5, 5, CV_8UC1, cv::Scalar(0))).empty());
  EXPECT_EQ(cv::countNonZero(ContourToMask({{0, 0}, {1, 1}}, 4, 4)), 0);
}

TEST(GroundedSam, ConvertsTheRealOutput) {
  MCOO_REQUIRE_SHARED_DATA("grounded_sam_output/mask.json");
  const auto path = testing::SharedDataDir() / "grounded_sam_output" / "mask.json";
  const FramePerception perception = ConvertGroundedSamJson(path, "cam0", 5, 1000);
  EXPECT_EQ(perception.frame, 5);
  EXPECT_EQ(perception.timestamp_ns, 1000);
  ASSERT_EQ(perception.cameras.size(), 1u);
  EXPECT_EQ(perception.cameras[0].camera, "cam0");
  const std::vector<Detection>& detections = perception.cameras[0].detections;
  ASSERT_EQ(detections.size(), 3u);  // the background entry is skipped
  EXPECT_EQ(detections[0].label, "dog");
  EXPECT_DOUBLE_EQ(detections[0].score, 0.78);
  EXPECT_NEAR(detections[0].bbox[0], 619.9028, 1e-3);
  EXPECT_NEAR(detections[0].bbox[1], 297.8216, 1e-3);
  EXPECT_NEAR(detections[0].bbox[2], 804.3286, 1e-3);
  EXPECT_NEAR(detections[0].bbox[3], 583.1499, 1e-3);
  EXPECT_EQ(detections[1].label, "horse");
  EXPECT_DOUBLE_EQ(detections[1].score, 0.72);
  EXPECT_NEAR(detections[1].bbox[0], 205.4993, 1e-3);
  EXPECT_NEAR(detections[1].bbox[3], 577.1692, 1e-3);
  EXPECT_EQ(detections[2].label, "woman");
  EXPECT_DOUBLE_EQ(detections[2].score, 0.71);
  EXPECT_NEAR(detections[2].bbox[2], 707.5524, 1e-3);
  // Boxes lie inside the 1050x700 raw image.
  for (const Detection& detection : detections) {
    EXPECT_GE(detection.bbox[0], 0.0);
    EXPECT_LE(detection.bbox[2], 1050.0);
    EXPECT_LE(detection.bbox[3], 700.0);
  }
  // The converted frame is valid perception JSON.
  EXPECT_EQ(ParsePerceptionJson(PerceptionToJson(perception), "x").cameras[0].detections.size(),
            3u);
}

TEST(GroundedSam, AcceptsScoresInLabelsAndReportsBadEntries) {
  const CameraPerception camera = ParseGroundedSamJson(
      R"json([{"value": 0, "label": "background"},
          {"value": 1, "label": "cat(0.52)", "box": [1, 2, 3, 4]},
          {"value": 2, "label": "traffic light (0.4)", "box": [0, 0, 9, 9]}])json",
      "mask.json", "front");
  ASSERT_EQ(camera.detections.size(), 2u);
  EXPECT_EQ(camera.detections[0].label, "cat");
  EXPECT_DOUBLE_EQ(camera.detections[0].score, 0.52);
  EXPECT_EQ(camera.detections[1].label, "traffic light");
  EXPECT_DOUBLE_EQ(camera.detections[1].score, 0.4);

  EXPECT_NE(InputErrorOf([] {
              ParseGroundedSamJson(R"([{"value": 1, "label": "dog", "logit": 0.5}])", "mask.json",
                                   "cam0");
            }).find("mask.json: [0].box: missing"),
            std::string::npos);
  EXPECT_NE(InputErrorOf([] {
              ParseGroundedSamJson(R"([{"value": 1, "label": "dog", "box": [0, 0, 1, 1]}])",
                                   "mask.json", "cam0");
            }).find("[0]: no logit field"),
            std::string::npos);
  EXPECT_NE(
      InputErrorOf([] {
        ParseGroundedSamJson(
            R"([{"label": "background"}, {"label": "dog", "logit": 0.5, "box": [5, 0, 1, 1]}])",
            "mask.json", "cam0");
      }).find("[1].box: x1 < x0"),
      std::string::npos);
  EXPECT_NE(
      InputErrorOf([] { ParseGroundedSamJson("{}", "mask.json", "cam0"); }).find("expected a list"),
      std::string::npos);
}

}  // namespace
}  // namespace mcoo
