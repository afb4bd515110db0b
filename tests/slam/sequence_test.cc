#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "graph/util/error.h"
#include "slam/sequence/euroc_sequence.h"
#include "slam/sequence/kitti_sequence.h"
#include "slam/sequence/native_sequence.h"
#include "slam/sequence/perception.h"
#include "slam/sequence/sequence.h"
#include "test_util.h"

namespace mcoo {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;
using testing::WriteFile;

constexpr int kWidth = 32;
constexpr int kHeight = 24;

template <typename Function>
std::string InputErrorOf(Function&& function) {
  try {
    function();
  } catch (const InputError& error) {
    return error.what();
  }
  return "";
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// True when some reported issue contains every part.
bool HasIssue(const SequenceReader& reader, const std::vector<std::string>& parts) {
  for (const SequenceIssue& issue : reader.issues()) {
    bool all = true;
    for (const std::string& part : parts) all = all && Contains(issue.ToString(), part);
    if (all) return true;
  }
  return false;
}

std::string IssueList(const SequenceReader& reader) {
  std::string text;
  for (const SequenceIssue& issue : reader.issues()) text += issue.ToString() + "\n";
  return text;
}

// A uniform gray image whose value identifies frame and camera.
uint8_t PixelValue(int64_t frame, size_t camera) {
  return static_cast<uint8_t>(10 * frame + camera + 1);
}

void WriteImage(const fs::path& path, uint8_t value, int width = kWidth, int height = kHeight) {
  fs::create_directories(path.parent_path());
  ASSERT_TRUE(cv::imwrite(path.string(), cv::Mat(height, width, CV_8UC1, cv::Scalar(value))));
}

std::vector<int64_t> FramesOf(SequenceReader& reader) {
  std::vector<int64_t> frames;
  while (std::optional<MultiFrame> frame = reader.Next()) frames.push_back(frame->frame);
  return frames;
}

// A Kalibr camchain with two pinhole cameras named front and back.
std::string RigYaml() {
  return R"(cam0:
  name: front
  camera_model: pinhole
  intrinsics: [20.0, 20.0, 16.0, 12.0]
  distortion_model: radtan
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  resolution: [32, 24]
cam1:
  name: back
  camera_model: pinhole
  intrinsics: [20.0, 20.0, 16.0, 12.0]
  distortion_model: radtan
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  resolution: [32, 24]
  T_cn_cnm1:
  - [1.0, 0.0, 0.0, -0.2]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
)";
}

int64_t NativeTimestamp(int64_t frame) { return 1'000'000'000 + frame * 100'000'000; }

// A native sequence of `num_frames` two-camera frames; frames.csv written by hand
// when `csv` is given.
void MakeNative(const fs::path& root, int num_frames = 5, const std::string& csv = "") {
  WriteFile(root / "rig.yaml", RigYaml());
  std::string text = "frame,timestamp_ns,front,back\n";
  for (int frame = 0; frame < num_frames; ++frame) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", frame);
    WriteImage(root / "images" / "front" / name, PixelValue(frame, 0));
    WriteImage(root / "images" / "back" / name, PixelValue(frame, 1));
    text += std::to_string(frame) + "," + std::to_string(NativeTimestamp(frame)) +
            ",images/front/" + name + ",images/back/" + name + "\n";
  }
  WriteFile(root / "frames.csv", csv.empty() ? text : csv);
}

std::string ImageName(int frame) {
  char name[32];
  std::snprintf(name, sizeof(name), "%06d.png", frame);
  return name;
}

SequenceOptions WithPolicy(MissingImagePolicy policy) {
  SequenceOptions options;
  options.missing_image = policy;
  return options;
}

// ---------------------------------------------------------------- options

TEST(SequenceOptions, CheckNamesTheField) {
  EXPECT_NO_THROW(SequenceOptions().Check());
  SequenceOptions options;
  options.max_timestamp_skew_ns = -1;
  EXPECT_TRUE(Contains(InputErrorOf([&] { options.Check(); }), "max_timestamp_skew_ns"));
  options.max_timestamp_skew_ns = 2'000'000'000;
  EXPECT_TRUE(Contains(InputErrorOf([&] { options.Check(); }), "at most 1 s"));
}

TEST(SequenceOptions, PolicyAndModeNamesRoundTrip) {
  for (const MissingImagePolicy policy : {MissingImagePolicy::kSkipFrame, MissingImagePolicy::kFail,
                                          MissingImagePolicy::kAllowPartial}) {
    EXPECT_EQ(ParseMissingImagePolicy(MissingImagePolicyName(policy)), policy);
  }
  for (const ImageReadMode mode :
       {ImageReadMode::kGrayscale, ImageReadMode::kColor, ImageReadMode::kUnchanged}) {
    EXPECT_EQ(ParseImageReadMode(ImageReadModeName(mode)), mode);
  }
  for (const SequenceFormat format :
       {SequenceFormat::kNative, SequenceFormat::kEuroc, SequenceFormat::kKitti}) {
    EXPECT_EQ(ParseSequenceFormat(SequenceFormatName(format)), format);
  }
  EXPECT_FALSE(ParseMissingImagePolicy("skip").has_value());
}

TEST(SequenceIssue, FormatsFileLineFrameAndProblem) {
  EXPECT_EQ((SequenceIssue{"a/frames.csv", 12, 7, "bad"}).ToString(),
            "a/frames.csv:12: frame 7: bad");
  EXPECT_EQ((SequenceIssue{"x.png", 0, std::nullopt, "bad"}).ToString(), "x.png: bad");
}

// ---------------------------------------------------------------- detection

TEST(OpenSequence, NamesThePathWhenNothingMatches) {
  TempDir dir;
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir / "missing"); }),
                       (dir / "missing").string() + ": does not exist"));
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path()); }),
                       dir.path().string() + ": not a recognised sequence folder"));
  WriteFile(dir / "rig.yaml", RigYaml());
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), "no frames.csv"));
  WriteFile(dir / "file.txt", "x");
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir / "file.txt"); }), "not a directory"));
  EXPECT_FALSE(DetectSequenceFormat(dir.path()).has_value());
}

// ---------------------------------------------------------------- native

TEST(NativeSequence, StreamsFramesWithRigPerceptionAndGroundTruth) {
  TempDir dir;
  MakeNative(dir.path());
  WriteFile(dir / "groundtruth.tum", "1.0 0 0 0 0 0 0 1\n");
  WriteFile(dir / "perception" / "000002.json",
            R"({"frame": 2, "timestamp_ns": 1200000000, "cameras": [{"camera": "back",
                "detections": [{"label": "car", "score": 0.9, "bbox": [1, 2, 3, 4]}]}]})");
  WriteFile(dir / "perception" / "3.json", R"({"frame": 3, "cameras": [{"camera": 0}]})");

  EXPECT_EQ(DetectSequenceFormat(dir.path()), SequenceFormat::kNative);
  const std::unique_ptr<SequenceReader> reader = OpenSequence(dir.path());
  EXPECT_EQ(reader->format(), SequenceFormat::kNative);
  ASSERT_EQ(reader->rig().size(), 2u);
  EXPECT_EQ(reader->rig().camera(1).name, "back");
  EXPECT_EQ(reader->size(), 5u);
  EXPECT_EQ(reader->timestamp_ns(4), NativeTimestamp(4));
  ASSERT_TRUE(reader->ground_truth().has_value());
  EXPECT_EQ(reader->ground_truth()->format, GroundTruthFormat::kTum);
  EXPECT_EQ(reader->ground_truth()->path, dir / "groundtruth.tum");

  for (int64_t expected = 0; expected < 5; ++expected) {
    const std::optional<MultiFrame> frame = reader->Next();
    ASSERT_TRUE(frame.has_value());
    EXPECT_EQ(frame->index, static_cast<size_t>(expected));
    EXPECT_EQ(frame->frame, expected);
    EXPECT_EQ(frame->timestamp_ns, NativeTimestamp(expected));
    ASSERT_EQ(frame->images.size(), 2u);
    EXPECT_TRUE(frame->complete());
    for (size_t camera = 0; camera < 2; ++camera) {
      const cv::Mat& image = frame->images[camera];
      EXPECT_EQ(image.type(), CV_8UC1);
      EXPECT_EQ(image.cols, kWidth);
      EXPECT_EQ(image.rows, kHeight);
      EXPECT_EQ(image.at<uint8_t>(5, 5), PixelValue(expected, camera));
      EXPECT_EQ(frame->camera_timestamps_ns[camera], frame->timestamp_ns);
    }
    EXPECT_EQ(frame->image_paths[1], dir / "images" / "back" / ImageName(expected));
    EXPECT_EQ(frame->perception.has_value(), expected == 2 || expected == 3) << expected;
    if (expected == 2) {
      ASSERT_EQ(frame->perception->cameras.size(), 1u);
      EXPECT_EQ(frame->perception->cameras[0].camera_index, 1);
      ASSERT_NE(frame->perception->FindCamera(1), nullptr);
      EXPECT_EQ(frame->perception->FindCamera(1)->detections[0].label, "car");
    }
    if (expected == 3) {
      EXPECT_EQ(frame->perception->cameras[0].camera, "front");
    }
  }
  EXPECT_FALSE(reader->Next().has_value());
  EXPECT_TRUE(reader->issues().empty()) << IssueList(*reader);
}

TEST(NativeSequence, DecodesImagesOnlyWhenReached) {
  TempDir dir;
  MakeNative(dir.path());
  const std::unique_ptr<SequenceReader> reader = OpenSequence(dir.path());
  // Replacing an image after opening changes what Next() returns: nothing was preloaded.
  WriteImage(dir / "images" / "front" / ImageName(1), 200);
  reader->Seek(1);
  EXPECT_EQ(reader->Next()->images[0].at<uint8_t>(0, 0), 200);
}

TEST(NativeSequence, SeekResetAndFrameWindow) {
  TempDir dir;
  MakeNative(dir.path());
  SequenceOptions options;
  options.start_frame = 1;
  options.max_frames = 2;
  const std::unique_ptr<SequenceReader> reader = OpenSequence(dir.path(), options);
  EXPECT_EQ(reader->size(), 2u);
  EXPECT_EQ(FramesOf(*reader), (std::vector<int64_t>{1, 2}));
  reader->Reset();
  EXPECT_EQ(reader->position(), 0u);
  reader->Seek(1);
  EXPECT_EQ(reader->Next()->frame, 2);
  reader->Seek(2);
  EXPECT_FALSE(reader->Next().has_value());
  EXPECT_THROW(reader->Seek(3), std::out_of_range);

  options.start_frame = 5;
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path(), options); }),
                       "SequenceOptions.start_frame: 5 is beyond the 5 frames listed"));
}

TEST(NativeSequence, ImageReadModes) {
  TempDir dir;
  MakeNative(dir.path(), 1);
  SequenceOptions options;
  options.image_mode = ImageReadMode::kColor;
  EXPECT_EQ(OpenSequence(dir.path(), options)->Next()->images[0].type(), CV_8UC3);
  options.image_mode = ImageReadMode::kUnchanged;
  EXPECT_EQ(OpenSequence(dir.path(), options)->Next()->images[0].type(), CV_8UC1);
}

TEST(NativeSequence, MissingImageFollowsThePolicy) {
  TempDir dir;
  MakeNative(dir.path());
  const fs::path missing = dir / "images" / "back" / ImageName(2);
  fs::remove(missing);

  auto skip = OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kSkipFrame));
  EXPECT_EQ(FramesOf(*skip), (std::vector<int64_t>{0, 1, 3, 4}));
  EXPECT_TRUE(HasIssue(*skip, {missing.string(), "frame 2", "not found", "frame skipped"}))
      << IssueList(*skip);
  // Reading again reports nothing new.
  skip->Reset();
  FramesOf(*skip);
  EXPECT_EQ(skip->issues().size(), 1u);

  auto partial = OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kAllowPartial));
  partial->Seek(2);
  const std::optional<MultiFrame> frame = partial->Next();
  ASSERT_TRUE(frame.has_value());
  EXPECT_EQ(frame->frame, 2);
  EXPECT_FALSE(frame->images[0].empty());
  EXPECT_TRUE(frame->images[1].empty());
  EXPECT_FALSE(frame->complete());
  EXPECT_EQ(frame->NumImages(), 1u);
  EXPECT_TRUE(HasIssue(*partial, {missing.string(), "camera left empty"}));

  auto fail = OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kFail));
  EXPECT_TRUE(fail->Next().has_value());
  EXPECT_TRUE(fail->Next().has_value());
  const std::string message = InputErrorOf([&] { fail->Next(); });
  EXPECT_TRUE(Contains(message, missing.string() + ": frame 2: image of camera back not found"))
      << message;
}

TEST(NativeSequence, CorruptAndWrongSizeImagesAreReported) {
  TempDir dir;
  MakeNative(dir.path());
  const fs::path corrupt = dir / "images" / "front" / ImageName(1);
  const char kGarbage[] =
      "\x89PNG\r\n\x1a\n garbage bytes, not an image";  // a PNG signature, then junk
  WriteFile(corrupt, std::string(kGarbage, sizeof(kGarbage) - 1));
  const fs::path small = dir / "images" / "back" / ImageName(3);
  WriteImage(small, 7, 10, 10);

  auto skip = OpenSequence(dir.path());
  EXPECT_EQ(FramesOf(*skip), (std::vector<int64_t>{0, 2, 4}));
  EXPECT_TRUE(HasIssue(*skip, {corrupt.string(), "frame 1", "cannot decode"})) << IssueList(*skip);
  EXPECT_TRUE(HasIssue(*skip, {small.string(), "frame 3", "10x10", "calibrated for 32x24"}))
      << IssueList(*skip);

  auto fail = OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kFail));
  fail->Seek(1);
  EXPECT_TRUE(Contains(InputErrorOf([&] { fail->Next(); }), corrupt.string() + ": frame 1"));
}

TEST(NativeSequence, EmptyFramesCsvIsAnError) {
  TempDir dir;
  MakeNative(dir.path(), 1, "\n\n");
  const std::string csv = (dir / "frames.csv").string();
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path()); }),
                       csv + ": empty; expected a header line"));
  WriteFile(dir / "frames.csv", "frame,timestamp_ns,cam0,cam1\n");
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), csv + ": lists no frames"));
}

TEST(NativeSequence, HeaderIsRequiredAndMatchesTheRig) {
  TempDir dir;
  MakeNative(dir.path(), 2);
  const std::string csv = (dir / "frames.csv").string();
  const std::string row = "0,100,images/front/000000.png,images/back/000000.png\n";
  WriteFile(dir / "frames.csv", row);
  EXPECT_TRUE(
      Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), csv + ":1: header required"));
  WriteFile(dir / "frames.csv", "frame,timestamp_ns,front\n0,100,a.png\n");
  EXPECT_TRUE(
      Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), "header has 1 camera columns but"));
  WriteFile(dir / "frames.csv", "frame,timestamp_ns,front,left\n" + row);
  EXPECT_TRUE(
      Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), "column 'left' names no camera"));
  WriteFile(dir / "frames.csv", "frame,timestamp_ns,front,cam0\n" + row);
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path()); }),
                       "column 'cam0' repeats camera front"));

  // Columns may come in any order and be named camK; "# " starts a commented header.
  WriteFile(dir / "frames.csv",
            "# frame, timestamp_ns, cam1, cam0\n0,100,images/back/000000.png,"
            "images/front/000000.png\r\n");
  const std::optional<MultiFrame> frame = OpenSequence(dir.path())->Next();
  ASSERT_TRUE(frame.has_value());
  EXPECT_EQ(frame->images[0].at<uint8_t>(0, 0), PixelValue(0, 0));
  EXPECT_EQ(frame->images[1].at<uint8_t>(0, 0), PixelValue(0, 1));
}

TEST(NativeSequence, BadLinesAreReportedWithFileLineAndFrame) {
  TempDir dir;
  MakeNative(dir.path(), 5);
  const std::string csv = (dir / "frames.csv").string();
  auto row = [](int frame, int64_t timestamp) {
    return std::to_string(frame) + "," + std::to_string(timestamp) + ",images/front/" +
           ImageName(frame) + ",images/back/" + ImageName(frame) + "\n";
  };
  const std::string text = "frame,timestamp_ns,front,back\n" + row(0, 100) +
                           "1,abc,images/front/000001.png,images/back/000001.png\n" +  // line 3
                           "2,300,images/front/000002.png\n" +                         // line 4
                           row(0, 400) +                                               // line 5
                           row(3, 50) +                                                // line 6
                           "# a comment\n\n" + row(4, 500) +                           // line 9
                           "x,600,a.png,b.png\n";                                      // line 10
  WriteFile(dir / "frames.csv", text);

  auto skip = OpenSequence(dir.path());
  EXPECT_EQ(skip->size(), 2u);
  EXPECT_EQ(FramesOf(*skip), (std::vector<int64_t>{0, 4}));
  EXPECT_TRUE(HasIssue(*skip, {csv + ":3: frame 1: timestamp_ns 'abc' is not an integer"}))
      << IssueList(*skip);
  EXPECT_TRUE(HasIssue(*skip, {csv + ":4: frame 2: expected 4 fields, got 3"}));
  EXPECT_TRUE(HasIssue(*skip, {csv + ":5: frame 0: duplicate frame number"}));
  EXPECT_TRUE(HasIssue(*skip, {csv + ":6: frame 3: timestamp_ns 50 is not after"}));
  EXPECT_TRUE(HasIssue(*skip, {csv + ":10: frame 'x' is not a non-negative integer"}));
  EXPECT_EQ(skip->issues().size(), 5u) << IssueList(*skip);

  const std::string message =
      InputErrorOf([&] { OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kFail)); });
  EXPECT_TRUE(Contains(message, csv + ":3: frame 1:")) << message;

  WriteFile(dir / "frames.csv", "frame,timestamp_ns,front,back\nx,1,a,b\n");
  EXPECT_TRUE(
      Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), csv + ": lists no usable frames"));
}

TEST(NativeSequence, EmptyImageFieldIsAMissingImage) {
  TempDir dir;
  MakeNative(dir.path(), 3);
  const std::string csv = (dir / "frames.csv").string();
  WriteFile(dir / "frames.csv",
            "frame,timestamp_ns,front,back\n"
            "0,100,images/front/000000.png,images/back/000000.png\n"
            "1,200,images/front/000001.png,\n"
            "2,300,,\n");
  auto skip = OpenSequence(dir.path());
  EXPECT_EQ(skip->size(), 1u);
  EXPECT_TRUE(HasIssue(*skip, {csv + ":3: frame 1: no image listed for camera back"}));

  auto partial = OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kAllowPartial));
  EXPECT_EQ(partial->size(), 2u);  // frame 2 lists no image at all
  partial->Seek(1);
  const std::optional<MultiFrame> frame = partial->Next();
  ASSERT_TRUE(frame.has_value());
  EXPECT_TRUE(frame->image_paths[1].empty());
  EXPECT_TRUE(frame->images[1].empty());
  EXPECT_FALSE(frame->images[0].empty());
  EXPECT_TRUE(HasIssue(*partial, {"frame 2", "no image listed for any camera"}));

  EXPECT_TRUE(Contains(
      InputErrorOf([&] { OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kFail)); }),
      csv + ":3: frame 1: no image listed for camera back"));
}

TEST(NativeSequence, BadPerceptionIsReportedAndDropped) {
  TempDir dir;
  MakeNative(dir.path(), 3);
  const fs::path bad = dir / "perception" / "000001.json";
  WriteFile(bad, R"({"frame": 1, "cameras": [{"camera": "front", "detections": [
                    {"label": "car", "score": 0.5, "bbox": [9, 0, 1, 1]}]}]})");
  const fs::path wrong_frame = dir / "perception" / "000002.json";
  WriteFile(wrong_frame, R"({"frame": 7, "cameras": []})");

  auto skip = OpenSequence(dir.path());
  EXPECT_EQ(skip->perception_dir(), dir / "perception");
  EXPECT_EQ(FramesOf(*skip), (std::vector<int64_t>{0, 1, 2}));  // images are kept
  EXPECT_TRUE(HasIssue(*skip, {bad.string() + ": frame 1: cameras[0].detections[0].bbox: "
                                              "x_max < x_min; perception ignored"}))
      << IssueList(*skip);
  EXPECT_TRUE(HasIssue(*skip, {wrong_frame.string(), "frame: 7 but the file belongs to frame 2"}));

  auto fail = OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kFail));
  fail->Next();
  EXPECT_TRUE(Contains(InputErrorOf([&] { fail->Next(); }), bad.string()));

  SequenceOptions no_perception;
  no_perception.read_perception = false;
  auto ignore = OpenSequence(dir.path(), no_perception);
  FramesOf(*ignore);
  EXPECT_TRUE(ignore->issues().empty());
}

TEST(NativeSequence, WriteFramesCsvRoundTrips) {
  TempDir dir;
  MakeNative(dir.path(), 2);
  const std::unique_ptr<SequenceReader> reader = OpenSequence(dir.path());
  WriteFramesCsv(dir / "frames.csv", reader->rig(),
                 {{0, 10, {"images/front/000000.png", "images/back/000000.png"}},
                  {5, 20, {"images/front/000001.png", ""}}});
  auto partial = OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kAllowPartial));
  EXPECT_EQ(FramesOf(*partial), (std::vector<int64_t>{0, 5}));
  EXPECT_TRUE(Contains(InputErrorOf([&] {
                         WriteFramesCsv(dir / "x.csv", reader->rig(), {{0, 1, {"a,b", "c"}}});
                       }),
                       "contains a comma"));
  EXPECT_TRUE(Contains(InputErrorOf([&] {
                         WriteFramesCsv(dir / "x.csv", reader->rig(), {{0, 1, {"a"}}});
                       }),
                       "1 image paths for a rig of 2 cameras"));
}

// ---------------------------------------------------------------- EuRoC/ASL

std::string SensorYaml(double x_offset) {
  return "sensor_type: camera\n"
         "comment: test camera\n"
         "T_BS:\n"
         "  cols: 4\n"
         "  rows: 4\n"
         "  data: [1.0, 0.0, 0.0, " +
         std::to_string(x_offset) +
         ",\n"
         "         0.0, 1.0, 0.0, 0.0,\n"
         "         0.0, 0.0, 1.0, 0.0,\n"
         "         0.0, 0.0, 0.0, 1.0]\n"
         "rate_hz: 20\n"
         "resolution: [32, 24]\n"
         "camera_model: pinhole\n"
         "intrinsics: [20.0, 20.0, 16.0, 12.0]\n"
         "distortion_model: radial-tangential\n"
         "distortion_coefficients: [0.0, 0.0, 0.0, 0.0]\n";
}

int64_t EurocTimestamp(int frame) { return 1'403'636'579'763'555'584 + frame * 50'000'000LL; }

// Writes mav0/camK with the given timestamps (one image each).
void MakeEurocCamera(const fs::path& mav0, int camera, const std::vector<int64_t>& timestamps,
                     double x_offset, const std::string& extra_rows = "") {
  const fs::path dir = mav0 / ("cam" + std::to_string(camera));
  WriteFile(dir / "sensor.yaml", SensorYaml(x_offset));
  std::string csv = "#timestamp [ns],filename\n";
  for (size_t i = 0; i < timestamps.size(); ++i) {
    const std::string name = std::to_string(timestamps[i]) + ".png";
    WriteImage(dir / "data" / name, PixelValue(static_cast<int64_t>(i), camera));
    csv += std::to_string(timestamps[i]) + "," + name + "\r\n";
  }
  WriteFile(dir / "data.csv", csv + extra_rows);
}

std::vector<int64_t> EurocTimes(int count, int64_t offset_ns) {
  std::vector<int64_t> times;
  for (int i = 0; i < count; ++i) times.push_back(EurocTimestamp(i) + offset_ns);
  return times;
}

TEST(EurocSequence, MatchesStreamsWithinTheSkew) {
  TempDir dir;
  const fs::path mav0 = dir / "mav0";
  MakeEurocCamera(mav0, 0, EurocTimes(4, 0), 0.0);
  MakeEurocCamera(mav0, 1, EurocTimes(4, 300'000), 0.11);  // 0.3 ms late
  WriteFile(mav0 / "state_groundtruth_estimate0" / "data.csv", "#timestamp\n");

  for (const fs::path& root : {dir.path(), mav0}) {
    EXPECT_EQ(DetectSequenceFormat(root), SequenceFormat::kEuroc);
    const std::unique_ptr<SequenceReader> reader = OpenSequence(root);
    EXPECT_EQ(reader->format(), SequenceFormat::kEuroc);
    ASSERT_EQ(reader->rig().size(), 2u);
    EXPECT_EQ(reader->rig().camera(1).name, "cam1");
    EXPECT_NEAR(reader->rig().camera(1).body_from_cam.translation.x(), 0.11, 1e-12);
    EXPECT_EQ(reader->size(), 4u);
    ASSERT_TRUE(reader->ground_truth().has_value());
    EXPECT_EQ(reader->ground_truth()->format, GroundTruthFormat::kEurocCsv);
    reader->Seek(2);
    const std::optional<MultiFrame> frame = reader->Next();
    ASSERT_TRUE(frame.has_value());
    EXPECT_EQ(frame->frame, 2);
    EXPECT_EQ(frame->timestamp_ns, EurocTimestamp(2));
    EXPECT_EQ(frame->camera_timestamps_ns[1], EurocTimestamp(2) + 300'000);
    EXPECT_EQ(frame->images[0].at<uint8_t>(0, 0), PixelValue(2, 0));
    EXPECT_EQ(frame->images[1].at<uint8_t>(0, 0), PixelValue(2, 1));
    EXPECT_TRUE(reader->issues().empty()) << IssueList(*reader);
  }

  SequenceOptions strict;
  strict.max_timestamp_skew_ns = 100'000;  // 0.1 ms: nothing matches
  strict.missing_image = MissingImagePolicy::kAllowPartial;
  const std::unique_ptr<SequenceReader> reader = OpenSequence(dir.path(), strict);
  EXPECT_EQ(reader->size(), 4u);
  EXPECT_TRUE(reader->Next()->images[1].empty());
  EXPECT_TRUE(HasIssue(*reader, {"cam1", "frame 0", "no cam1 image within 0.100 ms"}))
      << IssueList(*reader);
}

TEST(EurocSequence, UnsynchronizedStreamsFollowThePolicy) {
  TempDir dir;
  const fs::path mav0 = dir / "mav0";
  MakeEurocCamera(mav0, 0, EurocTimes(5, 0), 0.0);
  std::vector<int64_t> cam1 = EurocTimes(5, 0);
  cam1[2] += 20'000'000;  // 20 ms off: frame 2 has no partner, this image none either
  MakeEurocCamera(mav0, 1, cam1, 0.11);
  const std::string cam1_csv = (mav0 / "cam1" / "data.csv").string();
  const std::string stray = (mav0 / "cam1" / "data" / (std::to_string(cam1[2]) + ".png")).string();

  auto skip = OpenSequence(dir.path());
  EXPECT_EQ(skip->size(), 4u);
  EXPECT_EQ(FramesOf(*skip), (std::vector<int64_t>{0, 1, 3, 4}));
  EXPECT_TRUE(HasIssue(*skip, {cam1_csv + ": frame 2: no cam1 image within 1.000 ms",
                               "nearest unmatched is 20.000 ms away", "frame skipped"}))
      << IssueList(*skip);
  EXPECT_TRUE(HasIssue(*skip, {stray, "matches no cam0 image"})) << IssueList(*skip);

  auto partial = OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kAllowPartial));
  EXPECT_EQ(partial->size(), 5u);
  partial->Seek(2);
  const std::optional<MultiFrame> frame = partial->Next();
  ASSERT_TRUE(frame.has_value());
  EXPECT_TRUE(frame->images[1].empty());
  EXPECT_FALSE(frame->images[0].empty());

  const std::string message =
      InputErrorOf([&] { OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kFail)); });
  EXPECT_TRUE(Contains(message, cam1_csv + ": frame 2: no cam1 image")) << message;
}

TEST(EurocSequence, BadRowsAndMissingCalibration) {
  TempDir dir;
  const fs::path mav0 = dir / "mav0";
  MakeEurocCamera(mav0, 0, EurocTimes(3, 0), 0.0, "notanumber,x.png\n\n");
  const std::string csv = (mav0 / "cam0" / "data.csv").string();
  auto reader = OpenSequence(dir.path());
  EXPECT_EQ(reader->size(), 3u);
  EXPECT_TRUE(HasIssue(*reader, {csv + ":5: timestamp 'notanumber' is not an integer"}))
      << IssueList(*reader);
  EXPECT_TRUE(Contains(
      InputErrorOf([&] { OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kFail)); }),
      csv + ":5"));

  fs::remove(mav0 / "cam0" / "data" / (std::to_string(EurocTimestamp(1)) + ".png"));
  EXPECT_EQ(FramesOf(*reader), (std::vector<int64_t>{0, 2}));

  fs::remove(mav0 / "cam0" / "sensor.yaml");
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path()); }),
                       (mav0 / "cam0" / "sensor.yaml").string() + ": missing camera calibration"));
}

// ---------------------------------------------------------------- KITTI

const char* kKittiCalib =
    "P0: 7.070912e+02 0 6.018873e+02 0 0 7.070912e+02 1.831104e+02 0 0 0 1 0\n"
    "P1: 7.070912e+02 0 6.018873e+02 -3.798145e+02 0 7.070912e+02 1.831104e+02 0 0 0 1 0\n"
    "P2: 7.070912e+02 0 6.018873e+02 4.688783e+01 0 7.070912e+02 1.831104e+02 1.178601e-01 "
    "0 0 1 6.203223e-03\n"
    "P3: 7.070912e+02 0 6.018873e+02 -3.334597e+02 0 7.070912e+02 1.831104e+02 1.930130e+00 "
    "0 0 1 3.318498e-03\n"
    "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\n";

void MakeKitti(const fs::path& root, int num_frames) {
  WriteFile(root / "calib.txt", kKittiCalib);
  std::string times;
  std::string poses;
  for (int frame = 0; frame < num_frames; ++frame) {
    times += std::to_string(0.1 * frame) + "\n";
    poses += "1 0 0 0 0 1 0 0 0 0 1 " + std::to_string(frame) + "\n";
    WriteImage(root / "image_0" / ImageName(frame), PixelValue(frame, 0), 40, 12);
    WriteImage(root / "image_1" / ImageName(frame), PixelValue(frame, 1), 40, 12);
  }
  WriteFile(root / "times.txt", times);
  WriteFile(root / "poses.txt", poses);
}

TEST(KittiSequence, StereoRigFromCalibAndImages) {
  TempDir dir;
  MakeKitti(dir.path(), 4);
  EXPECT_EQ(DetectSequenceFormat(dir.path()), SequenceFormat::kKitti);
  const std::unique_ptr<SequenceReader> reader = OpenSequence(dir.path());
  EXPECT_EQ(reader->format(), SequenceFormat::kKitti);
  ASSERT_EQ(reader->rig().size(), 2u);  // image_2/3 are absent, so P2/P3 make no cameras
  const RigCamera& right = reader->rig().camera(1);
  EXPECT_EQ(right.name, "cam1");
  EXPECT_EQ(right.model->width(), 40);
  EXPECT_EQ(right.model->height(), 12);
  EXPECT_EQ(right.model->projection(), ProjectionType::kPinhole);
  EXPECT_EQ(right.model->distortion(), DistortionType::kNone);
  EXPECT_NEAR(right.model->intrinsics()[0], 707.0912, 1e-9);
  EXPECT_NEAR(right.body_from_cam.translation.x(), 379.8145 / 707.0912, 1e-9);
  EXPECT_NEAR(right.body_from_cam.translation.norm(), 379.8145 / 707.0912, 1e-9);
  EXPECT_TRUE(reader->rig().camera(0).body_from_cam.translation.isZero());
  // The body frame is cam0's (x right, y down, z forward): up is -y.
  EXPECT_EQ(reader->rig().body_up(), Eigen::Vector3d(0.0, -1.0, 0.0));
  ASSERT_TRUE(reader->ground_truth().has_value());
  EXPECT_EQ(reader->ground_truth()->format, GroundTruthFormat::kKittiPoses);

  EXPECT_EQ(reader->size(), 4u);
  EXPECT_EQ(reader->timestamp_ns(3), 300'000'000);
  reader->Seek(3);
  const std::optional<MultiFrame> frame = reader->Next();
  ASSERT_TRUE(frame.has_value());
  EXPECT_EQ(frame->frame, 3);
  EXPECT_EQ(frame->images[1].at<uint8_t>(0, 0), PixelValue(3, 1));

  // All four colour/gray cameras when every folder exists; P2 has a small y/z offset too.
  for (int frame_index = 0; frame_index < 4; ++frame_index) {
    WriteImage(dir / "image_2" / ImageName(frame_index), 1, 40, 12);
  }
  const std::unique_ptr<SequenceReader> three = OpenSequence(dir.path());
  ASSERT_EQ(three->rig().size(), 3u);
  EXPECT_EQ(three->rig().camera(2).name, "cam2");
  EXPECT_NEAR(three->rig().camera(2).body_from_cam.translation.z(), -6.203223e-03, 1e-9);
  EXPECT_NEAR(three->rig().camera(2).body_from_cam.translation.x(),
              -(4.688783e+01 - 6.018873e+02 * 6.203223e-03) / 707.0912, 1e-9);
}

TEST(KittiSequence, MissingImagesAndBadTimes) {
  TempDir dir;
  MakeKitti(dir.path(), 4);
  fs::remove(dir / "image_1" / ImageName(2));
  auto skip = OpenSequence(dir.path());
  EXPECT_EQ(FramesOf(*skip), (std::vector<int64_t>{0, 1, 3}));
  EXPECT_TRUE(HasIssue(*skip, {(dir / "image_1" / ImageName(2)).string(), "frame 2"}));

  const std::string times = (dir / "times.txt").string();
  WriteFile(dir / "times.txt", "0.0\n0.1\nabc\n0.05\n");
  auto bad = OpenSequence(dir.path());
  EXPECT_EQ(bad->size(), 2u);
  EXPECT_TRUE(HasIssue(*bad, {times + ":3: frame 2: 'abc' is not a time in seconds"}))
      << IssueList(*bad);
  EXPECT_TRUE(
      HasIssue(*bad, {times + ":4: frame 3: time 0.05 s is not after the previous frame's 0.1 s"}));
  EXPECT_TRUE(Contains(
      InputErrorOf([&] { OpenSequence(dir.path(), WithPolicy(MissingImagePolicy::kFail)); }),
      times + ":3"));

  WriteFile(dir / "times.txt", "");
  EXPECT_TRUE(
      Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), times + ": lists no frames"));
  WriteFile(dir / "times.txt", "0.0\n");
  fs::remove(dir / "image_0" / ImageName(0));
  EXPECT_TRUE(
      Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), "cannot read the first image"));
}

TEST(KittiSequence, CalibErrorsNameTheLine) {
  EXPECT_TRUE(Contains(InputErrorOf([] { ParseKittiCalib("P0: 1 2 3\n", "calib.txt"); }),
                       "calib.txt:1: P0: expected 12 numbers, got 3"));
  EXPECT_TRUE(Contains(
      InputErrorOf([] { ParseKittiCalib("\nP1: 1 0 0 0 0 1 0 0 0 0 1 x\n", "calib.txt"); }),
      "calib.txt:2: P1: 'x' is not a finite number"));
  EXPECT_EQ(ParseKittiCalib(kKittiCalib, "calib.txt").size(), 4u);

  TempDir dir;
  MakeKitti(dir.path(), 1);
  WriteFile(dir / "calib.txt",
            "P0: 7.070912e+02 0 6.018873e+02 0 0 7.070912e+02 1.83e+02 0 0 0 1 0\n");
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), "no P1 line for image_1/"));
  WriteFile(dir / "calib.txt",
            "P0: 7.070912e+02 3 6.018873e+02 0 0 7.070912e+02 1.83e+02 0 0 0 1 0\n"
            "P1: 7.070912e+02 0 6.018873e+02 0 0 7.070912e+02 1.83e+02 0 0 0 1 0\n");
  EXPECT_TRUE(Contains(InputErrorOf([&] { OpenSequence(dir.path()); }), "P0: not a rectified"));
}

TEST(KittiSequence, ReadsTheRealKitti07Sequence) {
  MCOO_REQUIRE_SHARED_DATA("kitti07_mono");
  const fs::path root = testing::SharedDataDir() / "kitti07_mono";
  const std::unique_ptr<SequenceReader> reader = OpenSequence(root);
  EXPECT_EQ(reader->format(), SequenceFormat::kKitti);
  EXPECT_EQ(reader->size(), 160u);
  ASSERT_EQ(reader->rig().size(), 1u);
  const CameraModel& model = *reader->rig().camera(0).model;
  EXPECT_EQ(model.projection(), ProjectionType::kPinhole);
  EXPECT_EQ(model.width(), 1226);
  EXPECT_EQ(model.height(), 370);
  EXPECT_NEAR(model.intrinsics()[0], 707.0912, 1e-9);
  EXPECT_NEAR(model.intrinsics()[1], 707.0912, 1e-9);
  EXPECT_NEAR(model.intrinsics()[2], 601.8873, 1e-9);
  EXPECT_NEAR(model.intrinsics()[3], 183.1104, 1e-9);
  ASSERT_TRUE(reader->ground_truth().has_value());
  EXPECT_EQ(reader->ground_truth()->path, root / "poses.txt");
  EXPECT_EQ(reader->timestamp_ns(0), 0);
  EXPECT_EQ(reader->timestamp_ns(1), 103'875'200);
  EXPECT_EQ(reader->timestamp_ns(2), 207'894'100);

  for (const size_t index : {size_t{0}, size_t{1}, size_t{159}}) {
    reader->Seek(index);
    const std::optional<MultiFrame> frame = reader->Next();
    ASSERT_TRUE(frame.has_value());
    EXPECT_EQ(frame->frame, static_cast<int64_t>(index));
    ASSERT_EQ(frame->images.size(), 1u);
    EXPECT_EQ(frame->images[0].cols, 1226);
    EXPECT_EQ(frame->images[0].rows, 370);
    EXPECT_EQ(frame->images[0].type(), CV_8UC1);
    EXPECT_GT(cv::mean(frame->images[0])[0], 10.0);  // a real, non-black image
  }
  EXPECT_FALSE(reader->Next().has_value());
  EXPECT_TRUE(reader->issues().empty()) << IssueList(*reader);
}

}  // namespace
}  // namespace mcoo
