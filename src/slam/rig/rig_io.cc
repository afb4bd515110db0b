#include "slam/rig/rig_io.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include <yaml-cpp/yaml.h>
#include <opencv2/core.hpp>

#include "graph/util/error.h"
#include "graph/util/string_util.h"

namespace mcoo {
namespace {

namespace fs = std::filesystem;

// Error context while parsing one file: "rig.yaml: cam1.intrinsics: ...".
struct YamlContext {
  std::string source;
  [[noreturn]] void Fail(const std::string& field, const std::string& problem) const {
    ThrowInputError(source, field.empty() ? problem : field + ": " + problem);
  }
};

double ReadNumber(const YAML::Node& node, const YamlContext& context, const std::string& field) {
  if (!node.IsScalar()) context.Fail(field, "expected a number");
  const std::optional<double> value = ParseDouble(node.Scalar());
  if (!value) context.Fail(field, "'" + node.Scalar() + "' is not a finite number");
  return *value;
}

std::vector<double> ReadNumberList(const YAML::Node& node, const YamlContext& context,
                                   const std::string& field) {
  if (!node.IsSequence()) context.Fail(field, "expected a list of numbers");
  std::vector<double> values;
  for (size_t i = 0; i < node.size(); ++i) {
    values.push_back(ReadNumber(node[i], context, field + "[" + std::to_string(i) + "]"));
  }
  return values;
}

std::string ReadString(const YAML::Node& node, const YamlContext& context,
                       const std::string& field) {
  if (!node.IsScalar()) context.Fail(field, "expected a string");
  return node.Scalar();
}

// A 4x4 transform as Kalibr writes it (list of 4 rows), a flat list of 16, or
// EuRoC's {rows, cols, data}.
Rigid3d ReadTransform(const YAML::Node& node, const YamlContext& context,
                      const std::string& field) {
  std::vector<double> values;
  int rows = 4;
  int cols = 4;
  if (node.IsMap()) {
    if (!node["data"]) context.Fail(field, "missing 'data'");
    if (node["rows"]) rows = static_cast<int>(ReadNumber(node["rows"], context, field + ".rows"));
    if (node["cols"]) cols = static_cast<int>(ReadNumber(node["cols"], context, field + ".cols"));
    values = ReadNumberList(node["data"], context, field + ".data");
  } else if (node.IsSequence() && node.size() > 0 && node[0].IsSequence()) {
    rows = static_cast<int>(node.size());
    cols = -1;
    for (size_t r = 0; r < node.size(); ++r) {
      const std::vector<double> row =
          ReadNumberList(node[r], context, field + "[" + std::to_string(r) + "]");
      if (cols >= 0 && static_cast<int>(row.size()) != cols) {
        context.Fail(field, "rows have different lengths");
      }
      cols = static_cast<int>(row.size());
      values.insert(values.end(), row.begin(), row.end());
    }
  } else if (node.IsSequence()) {
    values = ReadNumberList(node, context, field);
    if (values.size() == 12) rows = 3;
  } else {
    context.Fail(field, "expected a 4x4 matrix (list of 4 rows of 4 numbers)");
  }
  if (!((rows == 3 || rows == 4) && cols == 4) ||
      values.size() != static_cast<size_t>(rows * cols)) {
    context.Fail(
        field, "expected a 4x4 (or 3x4) matrix, got " + std::to_string(values.size()) + " values");
  }
  Eigen::MatrixXd matrix(rows, cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) matrix(r, c) = values[r * cols + c];
  }
  std::string error;
  const std::optional<Rigid3d> transform = Rigid3dFromMatrix(matrix, &error, 1e-5);
  if (!transform) context.Fail(field, error);
  return *transform;
}

// Maps the distortion names used by EuRoC and others onto ours.
std::string NormalizeDistortionName(const std::string& name) {
  const std::string lower = ToLower(name);
  if (lower == "radial-tangential" || lower == "radial_tangential") return "radtan";
  return lower;
}

std::shared_ptr<const CameraModel> ReadCameraModel(const YAML::Node& node,
                                                   const YamlContext& context,
                                                   const std::string& prefix,
                                                   const char* distortion_key) {
  if (!node["camera_model"]) context.Fail(prefix + "camera_model", "missing");
  const std::string projection_name =
      ReadString(node["camera_model"], context, prefix + "camera_model");
  const std::optional<ProjectionType> projection = ParseProjection(ToLower(projection_name));
  if (!projection) {
    context.Fail(prefix + "camera_model", "unknown camera model '" + projection_name +
                                              "' (expected pinhole, omni, ds or eucm)");
  }
  std::string distortion_name = "none";
  if (node["distortion_model"]) {
    distortion_name = ReadString(node["distortion_model"], context, prefix + "distortion_model");
  }
  const std::optional<DistortionType> distortion =
      ParseDistortion(NormalizeDistortionName(distortion_name));
  if (!distortion) {
    context.Fail(prefix + "distortion_model", "unknown distortion model '" + distortion_name +
                                                  "' (expected none, radtan or equidistant)");
  }
  if (!IsSupportedCombination(*projection, *distortion)) {
    context.Fail(prefix + "distortion_model", "camera model '" + projection_name +
                                                  "' does not support distortion '" +
                                                  distortion_name + "'");
  }
  if (!node["intrinsics"]) context.Fail(prefix + "intrinsics", "missing");
  const std::vector<double> intrinsics =
      ReadNumberList(node["intrinsics"], context, prefix + "intrinsics");
  std::vector<double> distortion_coeffs;
  if (node[distortion_key]) {
    distortion_coeffs = ReadNumberList(node[distortion_key], context, prefix + distortion_key);
  }
  // "none" with no coefficients is fine; other models need theirs.
  if (*distortion == DistortionType::kNone && !distortion_coeffs.empty()) {
    bool all_zero = true;
    for (double value : distortion_coeffs) all_zero = all_zero && value == 0.0;
    if (!all_zero) {
      context.Fail(prefix + distortion_key,
                   "distortion_model is 'none' but non-zero coefficients are given");
    }
    distortion_coeffs.clear();
  }
  if (!node["resolution"]) context.Fail(prefix + "resolution", "missing");
  const std::vector<double> resolution =
      ReadNumberList(node["resolution"], context, prefix + "resolution");
  if (resolution.size() != 2) context.Fail(prefix + "resolution", "expected [width, height]");
  for (double value : resolution) {
    if (value <= 0 || value != std::floor(value) || value > 1e6) {
      context.Fail(prefix + "resolution", "width and height must be positive integers");
    }
  }
  try {
    return CreateCameraModel(*projection, *distortion, static_cast<int>(resolution[0]),
                             static_cast<int>(resolution[1]), intrinsics, distortion_coeffs);
  } catch (const InputError& error) {
    context.Fail(prefix.empty() ? "" : prefix.substr(0, prefix.size() - 1), error.what());
  }
}

YAML::Node LoadYaml(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& error) {
    ThrowInputError(source, std::string("malformed YAML: ") + error.what());
  }
}

std::string ReadTextFile(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path.string(), "cannot open file");
  std::stringstream buffer;
  buffer << file.rdbuf();
  return buffer.str();
}

// Shortest decimal text that reads back to exactly the same double.
std::string FormatNumber(double value) {
  char buffer[64];
  for (int precision = 6; precision <= 17; ++precision) {
    std::snprintf(buffer, sizeof(buffer), "%.*g", precision, value);
    if (std::strtod(buffer, nullptr) == value) break;
  }
  std::string text(buffer);
  // YAML reads "1e-05" fine; make integers look like floats for clarity.
  if (text.find_first_of(".eEn") == std::string::npos) text += ".0";
  return text;
}

std::string FormatList(const std::vector<double>& values) {
  std::string text = "[";
  for (size_t i = 0; i < values.size(); ++i) {
    if (i > 0) text += ", ";
    text += FormatNumber(values[i]);
  }
  return text + "]";
}

std::string FormatMatrix(const Eigen::Matrix4d& matrix, const std::string& indent) {
  std::string text;
  for (int r = 0; r < 4; ++r) {
    text +=
        indent + "- " + FormatList({matrix(r, 0), matrix(r, 1), matrix(r, 2), matrix(r, 3)}) + "\n";
  }
  return text;
}

// Rotations read from text are orthonormal to ~1e-9; clean the matrix so that
// written transforms are exactly what the quaternion says.
Eigen::Matrix4d CleanMatrix(const Rigid3d& transform) {
  Eigen::Matrix4d matrix = transform.ToMatrix();
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      if (std::abs(matrix(r, c)) < 1e-15) matrix(r, c) = 0.0;
    }
  }
  return matrix;
}

bool NeedsQuotes(const std::string& text) {
  return text.empty() || text.find_first_of(":#'\"{}[],&*!|>%@`") != std::string::npos ||
         text.front() == ' ' || text.back() == ' ' || text.front() == '-';
}

std::string QuoteIfNeeded(const std::string& text) {
  if (!NeedsQuotes(text)) return text;
  std::string quoted = "'";
  for (char c : text) {
    if (c == '\'')
      quoted += "''";
    else
      quoted += c;
  }
  return quoted + "'";
}

}  // namespace

Rig ParseRigYaml(const std::string& yaml_text, const std::string& source,
                 const std::filesystem::path& base_dir) {
  const YamlContext context{source};
  const YAML::Node root = LoadYaml(yaml_text, source);
  if (!root.IsMap()) context.Fail("", "expected a map with keys cam0, cam1, ...");

  // Collect camK keys; they must be cam0..camN-1 without gaps.
  std::map<int, YAML::Node> camera_nodes;
  for (const auto& entry : root) {
    const std::string key = entry.first.as<std::string>();
    if (StartsWith(key, "cam")) {
      const std::optional<long long> index = ParseInt(key.substr(3));
      if (!index || *index < 0 || *index > 1000)
        context.Fail(key, "camera keys must be cam0, cam1, ...");
      camera_nodes[static_cast<int>(*index)] = entry.second;
    }
  }
  if (camera_nodes.empty()) context.Fail("", "no cameras (expected keys cam0, cam1, ...)");
  if (camera_nodes.rbegin()->first != static_cast<int>(camera_nodes.size()) - 1) {
    context.Fail("", "camera keys must be cam0..cam" + std::to_string(camera_nodes.size() - 1) +
                         " without gaps");
  }

  std::vector<RigCamera> cameras;
  std::vector<std::optional<Rigid3d>> explicit_body_from_cam;
  std::vector<std::optional<Rigid3d>> cam_from_previous;
  for (const auto& [index, node] : camera_nodes) {
    const std::string key = "cam" + std::to_string(index);
    if (!node.IsMap()) context.Fail(key, "expected a map");
    RigCamera camera;
    camera.name = key;
    if (node["name"]) camera.name = ReadString(node["name"], context, key + ".name");
    camera.model = ReadCameraModel(node, context, key + ".", "distortion_coeffs");
    if (node["rostopic"])
      camera.rostopic = ReadString(node["rostopic"], context, key + ".rostopic");
    if (node["mask"]) {
      const fs::path mask = ReadString(node["mask"], context, key + ".mask");
      camera.mask_path = mask.is_absolute() || base_dir.empty() ? mask : base_dir / mask;
    }
    if (node["T_cam_imu"])
      camera.cam_from_imu = ReadTransform(node["T_cam_imu"], context, key + ".T_cam_imu");
    explicit_body_from_cam.push_back(node["T_body_cam"]
                                         ? std::optional<Rigid3d>(ReadTransform(
                                               node["T_body_cam"], context, key + ".T_body_cam"))
                                         : std::nullopt);
    cam_from_previous.push_back(
        node["T_cn_cnm1"]
            ? std::optional<Rigid3d>(ReadTransform(node["T_cn_cnm1"], context, key + ".T_cn_cnm1"))
            : std::nullopt);
    if (index > 0 && !explicit_body_from_cam.back() && !cam_from_previous.back() &&
        !(camera.cam_from_imu && cameras.front().cam_from_imu)) {
      context.Fail(key, "no extrinsics: give T_body_cam, T_cn_cnm1 or T_cam_imu");
    }
    cameras.push_back(std::move(camera));
  }

  // Resolve body_from_cam (see the header for the precedence).
  const bool body_is_imu = cameras.front().cam_from_imu.has_value();
  for (size_t i = 0; i < cameras.size(); ++i) {
    RigCamera& camera = cameras[i];
    if (explicit_body_from_cam[i]) {
      camera.body_from_cam = *explicit_body_from_cam[i];
    } else if (body_is_imu && camera.cam_from_imu) {
      camera.body_from_cam = camera.cam_from_imu->Inverse();
    } else if (i == 0) {
      camera.body_from_cam = Rigid3d::Identity();
    } else {
      camera.body_from_cam = cameras[i - 1].body_from_cam * cam_from_previous[i]->Inverse();
    }
  }
  Rig rig(std::move(cameras));
  // `body_up: null` (or `~`, as `mcoo rig check --json` writes "not given"):
  // the rig does not say.
  if (root["body_up"] && !root["body_up"].IsNull()) {
    const std::vector<double> up = ReadNumberList(root["body_up"], context, "body_up");
    if (up.size() != 3) {
      context.Fail("body_up", "expected 3 numbers [x, y, z], got " + std::to_string(up.size()));
    }
    try {
      rig.set_body_up(Eigen::Vector3d(up[0], up[1], up[2]));
    } catch (const InputError& error) {
      ThrowInputError(source, error.what());  // "body_up: must be ..."
    }
  }
  rig.Check(source);
  return rig;
}

Rig ReadRigYaml(const std::filesystem::path& path) {
  return ParseRigYaml(ReadTextFile(path), path.string(), path.parent_path());
}

std::string RigToYaml(const Rig& rig, const std::filesystem::path& base_dir) {
  std::string text =
      "# mcoo rig (Kalibr camchain format; T_body_cam = body_from_cam, T_cn_cnm1 = "
      "cam_n_from_cam_n-1)\n";
  for (size_t i = 0; i < rig.size(); ++i) {
    const RigCamera& camera = rig.camera(i);
    const CameraModel& model = *camera.model;
    text += "cam" + std::to_string(i) + ":\n";
    text += "  name: " + QuoteIfNeeded(camera.name) + "\n";
    text += "  camera_model: " + std::string(ProjectionName(model.projection())) + "\n";
    text += "  intrinsics: " + FormatList(model.intrinsics()) + "\n";
    text += "  distortion_model: " + std::string(DistortionName(model.distortion())) + "\n";
    text += "  distortion_coeffs: " + FormatList(model.distortion_coeffs()) + "\n";
    text += "  resolution: [" + std::to_string(model.width()) + ", " +
            std::to_string(model.height()) + "]\n";
    text += "  T_body_cam:\n" + FormatMatrix(CleanMatrix(camera.body_from_cam), "  ");
    if (i > 0) {
      const Rigid3d cam_from_previous =
          camera.body_from_cam.Inverse() * rig.camera(i - 1).body_from_cam;
      text += "  T_cn_cnm1:\n" + FormatMatrix(CleanMatrix(cam_from_previous), "  ");
    }
    if (camera.cam_from_imu) {
      text += "  T_cam_imu:\n" + FormatMatrix(CleanMatrix(*camera.cam_from_imu), "  ");
    }
    if (!camera.mask_path.empty()) {
      fs::path mask = camera.mask_path;
      if (!base_dir.empty() && mask.is_absolute()) {
        std::error_code ignored;
        const fs::path relative = fs::relative(mask, base_dir, ignored);
        if (!relative.empty()) mask = relative;
      }
      text += "  mask: " + QuoteIfNeeded(mask.string()) + "\n";
    }
    if (!camera.rostopic.empty()) text += "  rostopic: " + QuoteIfNeeded(camera.rostopic) + "\n";
  }
  if (rig.body_up()) {
    const Eigen::Vector3d& up = *rig.body_up();
    text += "# mcoo: the body frame's up\nbody_up: " + FormatList({up.x(), up.y(), up.z()}) + "\n";
  }
  return text;
}

void WriteRigYaml(const Rig& rig, const std::filesystem::path& path) {
  const fs::path absolute = fs::absolute(path);
  const std::string text = RigToYaml(rig, absolute.parent_path());
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) ThrowInputError(path.string(), "cannot open for writing");
  file << text;
  if (!file) ThrowInputError(path.string(), "write failed");
}

RigCamera ReadEurocSensorYaml(const std::filesystem::path& path, const std::string& name) {
  const std::string source = path.string();
  const YamlContext context{source};
  const YAML::Node root = LoadYaml(ReadTextFile(path), source);
  if (!root.IsMap()) context.Fail("", "expected a map");
  if (root["sensor_type"] && ToLower(root["sensor_type"].Scalar()) != "camera") {
    context.Fail("sensor_type", "expected 'camera', got '" + root["sensor_type"].Scalar() + "'");
  }
  RigCamera camera;
  camera.name = name;
  camera.model = ReadCameraModel(root, context, "", "distortion_coefficients");
  if (!root["T_BS"]) context.Fail("T_BS", "missing");
  camera.body_from_cam = ReadTransform(root["T_BS"], context, "T_BS");
  return camera;
}

}  // namespace mcoo

namespace mcoo {

RigCamera ReadOpenCvCameraYaml(const std::filesystem::path& path, const std::string& name,
                               std::optional<DistortionType> distortion_model) {
  const std::string source = path.string();
  cv::FileStorage storage;
  try {
    if (!storage.open(source, cv::FileStorage::READ)) ThrowInputError(source, "cannot open file");
  } catch (const cv::Exception& error) {
    ThrowInputError(source, "malformed OpenCV calibration file: " + error.msg);
  }
  auto read_matrix = [&](const char* key) {
    cv::Mat matrix;
    try {
      storage[key] >> matrix;
    } catch (const cv::Exception& error) {
      ThrowInputError(source, std::string(key) + ": " + error.msg);
    }
    if (!matrix.empty()) matrix.convertTo(matrix, CV_64F);
    return matrix;
  };
  const cv::Mat camera_matrix = read_matrix("camera_matrix");
  if (camera_matrix.rows != 3 || camera_matrix.cols != 3) {
    ThrowInputError(source, "camera_matrix: expected a 3x3 matrix");
  }
  const cv::Mat dist = read_matrix("dist_coeffs");
  std::vector<double> coeffs(dist.begin<double>(), dist.end<double>());
  int width = 0;
  int height = 0;
  const cv::Mat resolution = read_matrix("resolution");
  if (resolution.total() == 2) {
    width = static_cast<int>(resolution.at<double>(0));
    height = static_cast<int>(resolution.at<double>(1));
  } else if (!storage["image_width"].empty() && !storage["image_height"].empty()) {
    width = static_cast<int>(storage["image_width"]);
    height = static_cast<int>(storage["image_height"]);
  } else {
    ThrowInputError(source,
                    "resolution: missing (expected resolution or image_width/image_height)");
  }
  const double fx = camera_matrix.at<double>(0, 0);
  const double fy = camera_matrix.at<double>(1, 1);
  const double cx = camera_matrix.at<double>(0, 2);
  const double cy = camera_matrix.at<double>(1, 2);
  if (std::abs(camera_matrix.at<double>(0, 1)) > 1e-9) {
    ThrowInputError(source, "camera_matrix: non-zero skew is not supported");
  }
  RigCamera camera;
  camera.name = name;
  const cv::FileNode xi_node = storage["xi"];
  try {
    if (!xi_node.empty()) {
      cv::Mat xi_matrix;
      xi_node >> xi_matrix;
      const double xi = xi_matrix.empty() ? static_cast<double>(xi_node) : xi_matrix.at<double>(0);
      coeffs.resize(4, 0.0);
      camera.model = CreateCameraModel(ProjectionType::kUnified, DistortionType::kRadtan, width,
                                       height, {xi, fx, fy, cx, cy}, coeffs);
      return camera;
    }
    DistortionType distortion =
        coeffs.size() == 4 ? DistortionType::kEquidistant : DistortionType::kRadtan;
    if (distortion_model) distortion = *distortion_model;
    if (coeffs.empty()) distortion = DistortionType::kNone;
    if (distortion == DistortionType::kRadtan && coeffs.size() > 4) {
      for (size_t i = 4; i < coeffs.size(); ++i) {
        if (coeffs[i] != 0.0) {
          ThrowInputError(source,
                          "dist_coeffs: k3 and higher terms are not supported (coefficient " +
                              std::to_string(i) + " is non-zero)");
        }
      }
      coeffs.resize(4);
    }
    camera.model = CreateCameraModel(ProjectionType::kPinhole, distortion, width, height,
                                     {fx, fy, cx, cy}, coeffs);
  } catch (const InputError& error) {
    ThrowInputError(source, error.what());
  }
  return camera;
}

Rig LoadRig(const std::filesystem::path& path) {
  namespace fs = std::filesystem;
  if (!fs::exists(path)) ThrowInputError(path.string(), "no such file or directory");
  if (fs::is_directory(path)) {
    if (fs::exists(path / "rig.yaml")) return ReadRigYaml(path / "rig.yaml");
    const fs::path mav0 = fs::exists(path / "mav0") ? path / "mav0" : path;
    std::vector<RigCamera> cameras;
    for (int k = 0; fs::exists(mav0 / ("cam" + std::to_string(k)) / "sensor.yaml"); ++k) {
      cameras.push_back(ReadEurocSensorYaml(mav0 / ("cam" + std::to_string(k)) / "sensor.yaml",
                                            "cam" + std::to_string(k)));
    }
    if (cameras.empty()) {
      ThrowInputError(path.string(),
                      "no rig found (expected rig.yaml or EuRoC mav0/camK/sensor.yaml)");
    }
    Rig rig(std::move(cameras));
    rig.Check(path.string());
    return rig;
  }
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowInputError(path.string(), "cannot open file");
  std::stringstream buffer;
  buffer << file.rdbuf();
  const std::string text = buffer.str();
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& error) {
    ThrowInputError(path.string(), std::string("malformed YAML: ") + error.what());
  }
  if (StartsWith(text, "%YAML:1.0") || StartsWith(text, "<?xml")) {
    Rig rig({ReadOpenCvCameraYaml(path, path.stem().string())});
    rig.Check(path.string());
    return rig;
  }
  if (root.IsMap() && root["T_BS"]) {
    Rig rig({ReadEurocSensorYaml(path, "cam0")});
    rig.Check(path.string());
    return rig;
  }
  return ParseRigYaml(text, path.string(), path.parent_path());
}

}  // namespace mcoo
