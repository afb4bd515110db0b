#include "slam/eval/trajectory_eval.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "graph/util/error.h"
#include "test_util.h"

namespace mcoo {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegrees = kPi / 180.0;

void ExpectInputError(const std::function<void()>& action, const std::string& needle) {
  try {
    action();
    ADD_FAILURE() << "expected an InputError containing '" << needle << "'";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find(needle), std::string::npos)
        << "message: " << error.what() << "\nexpected to contain: " << needle;
  }
}

TimestampNs Seconds(double seconds) { return std::llround(seconds * 1e9); }

Trajectory FromPoses(const std::vector<Rigid3d>& poses, double period_s = 0.1,
                     const std::string& source = "memory") {
  Trajectory trajectory;
  trajectory.source = source;
  for (size_t i = 0; i < poses.size(); ++i) {
    trajectory.poses.push_back({Seconds(period_s * static_cast<double>(i)), poses[i]});
  }
  return trajectory;
}

Trajectory FromPositions(const std::vector<Eigen::Vector3d>& positions) {
  std::vector<Rigid3d> poses;
  for (const Eigen::Vector3d& p : positions) poses.emplace_back(Eigen::Quaterniond::Identity(), p);
  return FromPoses(poses);
}

// A 3D, non-planar trajectory with turning orientation.
Trajectory WigglyTrajectory(size_t count) {
  std::vector<Rigid3d> poses;
  for (size_t i = 0; i < count; ++i) {
    const double s = 0.2 * static_cast<double>(i);
    poses.emplace_back(
        Eigen::Quaterniond(Eigen::AngleAxisd(0.4 * s, Eigen::Vector3d::UnitZ()) *
                           Eigen::AngleAxisd(0.1 * std::sin(s), Eigen::Vector3d::UnitX())),
        Eigen::Vector3d(4.0 * std::cos(0.5 * s), 3.0 * std::sin(0.7 * s), 0.5 * s));
  }
  return FromPoses(poses);
}

// Applies `transform` (a_from_b) to every pose of `trajectory` (in b).
Trajectory Transformed(const Trajectory& trajectory, const Sim3d& transform) {
  Trajectory result = trajectory;
  for (StampedPose& pose : result.poses) pose.world_from_body = transform * pose.world_from_body;
  return result;
}

Sim3d MakeSim3(double scale, const Eigen::Quaterniond& rotation,
               const Eigen::Vector3d& translation) {
  Sim3d sim;
  sim.scale = scale;
  sim.rotation = rotation.normalized();
  sim.translation = translation;
  return sim;
}

void ExpectSim3Near(const Sim3d& actual, const Sim3d& expected, double tolerance) {
  EXPECT_NEAR(actual.scale, expected.scale, tolerance);
  EXPECT_LE(actual.rotation.angularDistance(expected.rotation), tolerance);
  EXPECT_LE((actual.translation - expected.translation).norm(), tolerance)
      << actual.translation.transpose() << " vs " << expected.translation.transpose();
}

// Horn (1987): the rotation maximizing sum y_i . R x_i is the eigenvector of
// the largest eigenvalue of a symmetric 4x4 matrix built from the centred
// cross-covariance. Independent of the SVD route Umeyama takes.
Eigen::Quaterniond HornRotation(const std::vector<Eigen::Vector3d>& source,
                                const std::vector<Eigen::Vector3d>& target) {
  Eigen::Vector3d source_mean = Eigen::Vector3d::Zero();
  Eigen::Vector3d target_mean = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < source.size(); ++k) {
    source_mean += source[k];
    target_mean += target[k];
  }
  source_mean /= static_cast<double>(source.size());
  target_mean /= static_cast<double>(source.size());
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();  // sum x y^T
  for (size_t k = 0; k < source.size(); ++k) {
    m += (source[k] - source_mean) * (target[k] - target_mean).transpose();
  }
  const double sxx = m(0, 0), sxy = m(0, 1), sxz = m(0, 2);
  const double syx = m(1, 0), syy = m(1, 1), syz = m(1, 2);
  const double szx = m(2, 0), szy = m(2, 1), szz = m(2, 2);
  Eigen::Matrix4d n;
  n << sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,  //
      syz - szy, sxx - syy - szz, sxy + syx, szx + sxz,   //
      szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy,  //
      sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> solver(n);
  const Eigen::Vector4d q = solver.eigenvectors().col(3);  // largest eigenvalue
  return Eigen::Quaterniond(q(0), q(1), q(2), q(3)).normalized();
}

TEST(ErrorStats, MatchesHandComputedValues) {
  const ErrorStats stats = ComputeErrorStats({4.0, 1.0, 3.0, 2.0});
  EXPECT_EQ(stats.count, 4u);
  EXPECT_DOUBLE_EQ(stats.mean, 2.5);
  EXPECT_DOUBLE_EQ(stats.median, 2.5);
  EXPECT_DOUBLE_EQ(stats.rmse, std::sqrt(7.5));
  EXPECT_DOUBLE_EQ(stats.std_dev, std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(stats.min, 1.0);
  EXPECT_DOUBLE_EQ(stats.max, 4.0);
  EXPECT_DOUBLE_EQ(ComputeErrorStats({5.0, 1.0, 3.0}).median, 3.0);
  EXPECT_EQ(ComputeErrorStats({}).count, 0u);
  const nlohmann::json json = stats.ToJson("pairs");
  for (const char* key : {"rmse", "mean", "median", "std", "min", "max", "pairs"}) {
    EXPECT_TRUE(json.contains(key)) << key;
  }
}

TEST(AlignmentMode, NamesParseBack) {
  for (AlignmentMode mode : {AlignmentMode::kNone, AlignmentMode::kSe3, AlignmentMode::kSim3}) {
    EXPECT_EQ(ParseAlignmentMode(AlignmentModeName(mode), "--align"), mode);
  }
  ExpectInputError([] { ParseAlignmentMode("affine", "--align"); },
                   "--align: unknown alignment 'affine'");
}

TEST(Umeyama, AgreesWithEigenAndHornOnRandomData) {
  std::mt19937 random(7);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const Sim3d truth =
        MakeSim3(std::exp(normal(random)),
                 Eigen::Quaterniond(normal(random), normal(random), normal(random), normal(random)),
                 Eigen::Vector3d(normal(random), normal(random), normal(random)) * 10.0);
    const int count = 5 + trial * 3;
    std::vector<Eigen::Vector3d> source;
    std::vector<Eigen::Vector3d> target;
    Eigen::Matrix3Xd source_matrix(3, count);
    Eigen::Matrix3Xd target_matrix(3, count);
    for (int k = 0; k < count; ++k) {
      const Eigen::Vector3d x(normal(random) * 5, normal(random) * 2, normal(random));
      const Eigen::Vector3d noise(normal(random), normal(random), normal(random));
      source.push_back(x);
      target.push_back(truth * x + 0.3 * noise);
      source_matrix.col(k) = source.back();
      target_matrix.col(k) = target.back();
    }
    const Sim3d ours = UmeyamaAlignment(source, target, true);
    const Eigen::Matrix4d eigen = Eigen::umeyama(source_matrix, target_matrix, true);
    const double eigen_scale = eigen.topLeftCorner<3, 3>().determinant() > 0
                                   ? std::cbrt(eigen.topLeftCorner<3, 3>().determinant())
                                   : 0.0;
    EXPECT_NEAR(ours.scale, eigen_scale, 1e-9 * eigen_scale) << trial;
    const Eigen::Matrix3d eigen_rotation = eigen.topLeftCorner<3, 3>() / eigen_scale;
    EXPECT_LE((ours.rotation.toRotationMatrix() - eigen_rotation).cwiseAbs().maxCoeff(), 1e-9)
        << trial;
    EXPECT_LE((ours.translation - eigen.topRightCorner<3, 1>()).norm(), 1e-8) << trial;
    EXPECT_LE(ours.rotation.angularDistance(HornRotation(source, target)), 1e-9) << trial;

    const Sim3d rigid = UmeyamaAlignment(source, target, false);
    const Eigen::Matrix4d eigen_rigid = Eigen::umeyama(source_matrix, target_matrix, false);
    EXPECT_EQ(rigid.scale, 1.0);
    EXPECT_LE((rigid.rotation.toRotationMatrix() - eigen_rigid.topLeftCorner<3, 3>())
                  .cwiseAbs()
                  .maxCoeff(),
              1e-9);
    EXPECT_LE((rigid.translation - eigen_rigid.topRightCorner<3, 1>()).norm(), 1e-8);
  }
}

TEST(Umeyama, HandlesPlanarPointsAndRejectsDegenerateOnes) {
  // Planar points still determine the rotation (rank 2 covariance).
  const Sim3d truth = MakeSim3(
      2.0, Eigen::Quaterniond(Eigen::AngleAxisd(2.5, Eigen::Vector3d(1, -1, 2).normalized())),
      Eigen::Vector3d(1, 2, 3));
  std::vector<Eigen::Vector3d> planar = {{0, 0, 0}, {1, 0, 0}, {0, 2, 0}, {3, 1, 0}};
  std::vector<Eigen::Vector3d> moved;
  for (const Eigen::Vector3d& p : planar) moved.push_back(truth * p);
  ExpectSim3Near(UmeyamaAlignment(planar, moved, true), truth, 1e-12);

  const std::vector<Eigen::Vector3d> line = {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {5, 5, 5}};
  ExpectInputError([&] { UmeyamaAlignment(line, line, true); }, "collinear");
  const std::vector<Eigen::Vector3d> point(4, Eigen::Vector3d(1e6, 2e6, 3e6));
  ExpectInputError([&] { UmeyamaAlignment(point, line, false); }, "coincide");
  ExpectInputError(
      [&] {
        UmeyamaAlignment({line[0], line[1]}, {line[0], line[1]}, false);
      },
      "needs at least 3 associated poses, got 2");
}

TEST(EvaluateTrajectory, Sim3AlignmentRecoversAKnownSimilarity) {
  const Trajectory gt = WigglyTrajectory(60);
  const Sim3d gt_from_est = MakeSim3(
      0.37, Eigen::Quaterniond(Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.2, 1, -0.5).normalized())),
      Eigen::Vector3d(-3, 12.5, 0.7));
  const Trajectory est = Transformed(gt, gt_from_est.Inverse());

  TrajectoryEvalOptions options;
  options.alignment = AlignmentMode::kSim3;
  const TrajectoryEvaluation result = EvaluateTrajectory(gt, est, options);
  ExpectSim3Near(result.alignment, gt_from_est, 1e-9);
  EXPECT_EQ(result.association.pairs.size(), 60u);
  EXPECT_EQ(result.alignment_pairs, 60u);
  EXPECT_LT(result.ate.rmse, 1e-9);
  EXPECT_LT(result.ate.max, 1e-9);
  EXPECT_LT(result.rpe_frames.translation_m.max, 1e-9);
  EXPECT_LT(result.rpe_frames.rotation_deg.max, 1e-5);

  // se3 cannot undo the scale: the error stays large.
  options.alignment = AlignmentMode::kSe3;
  EXPECT_GT(EvaluateTrajectory(gt, est, options).ate.rmse, 1.0);
}

TEST(EvaluateTrajectory, Se3AlignmentOfAScaledCopyGivesTheAnalyticAte) {
  // Points with centroid 0; est = 3 * gt. The best rigid fit is the identity
  // rotation with translation mean_gt - mean_est = 0, leaving errors
  // |1 - 3| * |x_i| = {2, 2, 4, 4, 6, 6}.
  const std::vector<Eigen::Vector3d> points = {{1, 0, 0},  {-1, 0, 0}, {0, 2, 0},
                                               {0, -2, 0}, {0, 0, 3},  {0, 0, -3}};
  std::vector<Eigen::Vector3d> scaled;
  for (const Eigen::Vector3d& p : points) scaled.push_back(3.0 * p);
  TrajectoryEvalOptions options;
  options.alignment = AlignmentMode::kSe3;
  const TrajectoryEvaluation result =
      EvaluateTrajectory(FromPositions(points), FromPositions(scaled), options);
  EXPECT_NEAR(result.alignment.rotation.angularDistance(Eigen::Quaterniond::Identity()), 0.0,
              1e-12);
  EXPECT_NEAR(result.alignment.translation.norm(), 0.0, 1e-12);
  EXPECT_EQ(result.alignment.scale, 1.0);
  EXPECT_NEAR(result.ate.rmse, std::sqrt((4.0 + 4 + 16 + 16 + 36 + 36) / 6.0), 1e-12);
  EXPECT_NEAR(result.ate.rmse, 2.0 * std::sqrt(28.0 / 6.0), 1e-12);
  EXPECT_NEAR(result.ate.mean, 4.0, 1e-12);
  EXPECT_NEAR(result.ate.median, 4.0, 1e-12);
  EXPECT_NEAR(result.ate.std_dev, std::sqrt(112.0 / 6.0 - 16.0), 1e-12);
  EXPECT_NEAR(result.ate.min, 2.0, 1e-12);
  EXPECT_NEAR(result.ate.max, 6.0, 1e-12);
  EXPECT_EQ(result.ate.count, 6u);

  // With sim3 the scale 1/3 is recovered and the error vanishes.
  options.alignment = AlignmentMode::kSim3;
  const TrajectoryEvaluation sim3 =
      EvaluateTrajectory(FromPositions(points), FromPositions(scaled), options);
  EXPECT_NEAR(sim3.alignment.scale, 1.0 / 3.0, 1e-12);
  EXPECT_LT(sim3.ate.rmse, 1e-12);
}

TEST(EvaluateTrajectory, ConstantOffsetWithoutAlignmentIsTheOffsetNorm) {
  const Trajectory gt = WigglyTrajectory(30);
  Trajectory est = gt;
  const Eigen::Vector3d offset(0.3, -0.4, 1.2);  // norm 1.3
  for (StampedPose& pose : est.poses) pose.world_from_body.translation += offset;
  TrajectoryEvalOptions options;
  options.alignment = AlignmentMode::kNone;
  const TrajectoryEvaluation result = EvaluateTrajectory(gt, est, options);
  EXPECT_NEAR(result.ate.rmse, 1.3, 1e-12);
  EXPECT_NEAR(result.ate.mean, 1.3, 1e-12);
  EXPECT_NEAR(result.ate.min, 1.3, 1e-12);
  EXPECT_NEAR(result.ate.max, 1.3, 1e-12);
  EXPECT_NEAR(result.ate.std_dev, 0.0, 1e-12);
  EXPECT_EQ(result.alignment_pairs, 0u);
  EXPECT_EQ(result.alignment.scale, 1.0);
  // A world-frame offset cancels in P_i^-1 P_j.
  EXPECT_LT(result.rpe_frames.translation_m.max, 1e-12);
  const std::optional<double> percent = result.AtePercentOfPath();
  ASSERT_TRUE(percent.has_value());
  EXPECT_NEAR(*percent, 100.0 * 1.3 / result.path_length_m, 1e-12);
}

TEST(EvaluateTrajectory, RpeOfAConstantPerStepDrift) {
  // gt_{k+1} = gt_k * G, est_{k+1} = est_k * G * D: every relative error is D.
  const Rigid3d step(Eigen::Quaterniond(Eigen::AngleAxisd(5 * kDegrees, Eigen::Vector3d::UnitZ())),
                     Eigen::Vector3d(1, 0, 0.1));
  const Rigid3d drift(Eigen::Quaterniond(Eigen::AngleAxisd(2 * kDegrees, Eigen::Vector3d::UnitX())),
                      Eigen::Vector3d(0.05, 0.02, 0));
  std::vector<Rigid3d> gt_poses = {Rigid3d()};
  std::vector<Rigid3d> est_poses = {Rigid3d()};
  for (int k = 0; k < 40; ++k) {
    gt_poses.push_back(gt_poses.back() * step);
    est_poses.push_back(est_poses.back() * step * drift);
  }
  for (AlignmentMode mode : {AlignmentMode::kNone, AlignmentMode::kSe3}) {
    TrajectoryEvalOptions options;
    options.alignment = mode;
    const TrajectoryEvaluation result =
        EvaluateTrajectory(FromPoses(gt_poses), FromPoses(est_poses), options);
    const RpeResult& rpe = result.rpe_frames;
    EXPECT_EQ(rpe.translation_m.count, 40u);
    EXPECT_NEAR(rpe.translation_m.min, std::sqrt(0.05 * 0.05 + 0.02 * 0.02), 1e-9);
    EXPECT_NEAR(rpe.translation_m.max, std::sqrt(0.05 * 0.05 + 0.02 * 0.02), 1e-9);
    EXPECT_NEAR(rpe.translation_m.rmse, std::sqrt(0.05 * 0.05 + 0.02 * 0.02), 1e-9);
    EXPECT_NEAR(rpe.rotation_deg.min, 2.0, 1e-7);
    EXPECT_NEAR(rpe.rotation_deg.max, 2.0, 1e-7);
    EXPECT_NEAR(rpe.rotation_deg.median, 2.0, 1e-7);
    EXPECT_FALSE(result.rpe_distance.has_value());
  }
}

TEST(EvaluateTrajectory, RpeByFramesAndByDistanceOnAStretchedLine) {
  // gt moves 1 m per frame, est 1.1 m: 0.1 m error per frame of separation.
  std::vector<Eigen::Vector3d> gt_points;
  std::vector<Eigen::Vector3d> est_points;
  for (int k = 0; k < 21; ++k) {
    gt_points.emplace_back(k, 0, 0);
    est_points.emplace_back(1.1 * k, 0, 0);
  }
  TrajectoryEvalOptions options;
  options.alignment = AlignmentMode::kNone;
  options.rpe_delta_frames = 3;
  options.rpe_distance_m = 5.0;
  const TrajectoryEvaluation result =
      EvaluateTrajectory(FromPositions(gt_points), FromPositions(est_points), options);
  EXPECT_NEAR(result.path_length_m, 20.0, 1e-12);
  EXPECT_EQ(result.rpe_frames.translation_m.count, 18u);
  EXPECT_NEAR(result.rpe_frames.translation_m.mean, 0.3, 1e-12);
  EXPECT_NEAR(result.rpe_frames.translation_m.std_dev, 0.0, 1e-12);
  ASSERT_TRUE(result.rpe_distance.has_value());
  EXPECT_EQ(result.rpe_distance->translation_m.count, 16u);  // starts 0..15
  EXPECT_NEAR(result.rpe_distance->translation_m.max, 0.5, 1e-12);
  EXPECT_NEAR(result.rpe_distance->translation_m.min, 0.5, 1e-12);
  EXPECT_NEAR(result.rpe_distance->translation_drift_percent, 10.0, 1e-9);
  EXPECT_NEAR(result.rpe_distance->rotation_deg.max, 0.0, 1e-12);

  options.rpe_distance_m = 25.0;
  ExpectInputError(
      [&] { EvaluateTrajectory(FromPositions(gt_points), FromPositions(est_points), options); },
      "RPE over 25 m needs a longer ground-truth path; the associated poses cover only 20 m");
  options.rpe_distance_m = 0.0;
  options.rpe_delta_frames = 21;
  ExpectInputError(
      [&] { EvaluateTrajectory(FromPositions(gt_points), FromPositions(est_points), options); },
      "RPE with a delta of 21 frames needs more than 21 associated poses, got 21");
}

// A transliteration of associate.py from the TUM RGB-D benchmark tools, on
// nanosecond stamps: all candidates within max_dt, sorted, taken greedily.
std::vector<std::pair<size_t, size_t>> ReferenceAssociate(const Trajectory& gt,
                                                          const Trajectory& est,
                                                          TimestampNs max_dt_ns) {
  std::vector<std::tuple<TimestampNs, size_t, size_t>> candidates;
  for (size_t i = 0; i < gt.size(); ++i) {
    for (size_t j = 0; j < est.size(); ++j) {
      const TimestampNs diff = std::abs(gt.poses[i].timestamp_ns - est.poses[j].timestamp_ns);
      if (diff <= max_dt_ns) candidates.emplace_back(diff, i, j);
    }
  }
  std::sort(candidates.begin(), candidates.end());
  std::vector<bool> gt_used(gt.size(), false);
  std::vector<bool> est_used(est.size(), false);
  std::vector<std::pair<size_t, size_t>> matches;
  for (const auto& [diff, i, j] : candidates) {
    if (gt_used[i] || est_used[j]) continue;
    gt_used[i] = est_used[j] = true;
    matches.emplace_back(i, j);
  }
  std::sort(matches.begin(), matches.end());
  return matches;
}

std::vector<std::pair<size_t, size_t>> PairsOf(const Association& association) {
  std::vector<std::pair<size_t, size_t>> pairs;
  for (const AssociatedPair& pair : association.pairs) {
    pairs.emplace_back(pair.gt_index, pair.est_index);
  }
  return pairs;
}

Trajectory Stamps(const std::vector<TimestampNs>& stamps) {
  Trajectory trajectory;
  for (TimestampNs t : stamps) trajectory.poses.push_back({t, Rigid3d()});
  return trajectory;
}

TEST(AssociateTrajectories, MatchesJitteredTimestampsToTheNearestPose) {
  // gt at 100 Hz, est at 20 Hz with up to 4 ms of jitter.
  std::vector<TimestampNs> gt_stamps;
  for (int k = 0; k <= 200; ++k) gt_stamps.push_back(Seconds(0.01 * k));
  std::vector<TimestampNs> est_stamps;
  std::vector<TimestampNs> jitter;
  for (int k = 0; k < 40; ++k) {
    jitter.push_back(Seconds(0.001 * ((k * 7) % 9 - 4)));
    est_stamps.push_back(Seconds(0.05 * k) + jitter.back());
  }
  const Association association =
      AssociateTrajectories(Stamps(gt_stamps), Stamps(est_stamps), 0.02);
  EXPECT_FALSE(association.by_index);
  ASSERT_EQ(association.pairs.size(), 40u);
  for (size_t k = 0; k < 40; ++k) {
    EXPECT_EQ(association.pairs[k].est_index, k);
    EXPECT_EQ(association.pairs[k].gt_index, 5 * k);
    EXPECT_EQ(association.pairs[k].dt_ns, jitter[k]);
  }
  EXPECT_NEAR(association.max_abs_dt_s, 0.004, 1e-12);
}

TEST(AssociateTrajectories, SkipsPosesWithoutAPartnerWithinMaxDt) {
  // gt has a gap between 1.0 s and 2.0 s; est is offset by 5 ms.
  std::vector<TimestampNs> gt_stamps;
  std::vector<TimestampNs> est_stamps;
  for (int k = 0; k < 30; ++k) {
    if (k <= 10 || k >= 20) gt_stamps.push_back(Seconds(0.1 * k));
    est_stamps.push_back(Seconds(0.1 * k + 0.005));
  }
  const Association association =
      AssociateTrajectories(Stamps(gt_stamps), Stamps(est_stamps), 0.02);
  EXPECT_EQ(association.pairs.size(), gt_stamps.size());
  for (const AssociatedPair& pair : association.pairs) EXPECT_EQ(pair.dt_ns, Seconds(0.005));
  // A tight max_dt rejects them all.
  EXPECT_TRUE(AssociateTrajectories(Stamps(gt_stamps), Stamps(est_stamps), 0.004).pairs.empty());
}

TEST(AssociateTrajectories, MaxDtIsInclusiveToTheNanosecond) {
  const Trajectory gt = Stamps({0, Seconds(1.0)});
  EXPECT_EQ(AssociateTrajectories(gt, Stamps({Seconds(0.02)}), 0.02).pairs.size(), 1u);
  EXPECT_EQ(AssociateTrajectories(gt, Stamps({Seconds(0.02) + 1}), 0.02).pairs.size(), 0u);
  EXPECT_EQ(AssociateTrajectories(gt, Stamps({Seconds(1.0) - Seconds(0.02)}), 0.02).pairs.size(),
            1u);
}

TEST(AssociateTrajectories, UsesEachPoseAtMostOnceGreedily) {
  using Pairs = std::vector<std::pair<size_t, size_t>>;
  // Two estimates near one gt pose: the closer one wins, the other is left.
  EXPECT_EQ(PairsOf(AssociateTrajectories(Stamps({Seconds(0.0025), Seconds(1)}),
                                          Stamps({Seconds(0.001), Seconds(0.002)}), 0.01)),
            (Pairs{{0, 1}}));
  // An estimate takes the nearer of two gt poses.
  EXPECT_EQ(
      PairsOf(AssociateTrajectories(Stamps({0, Seconds(0.010)}), Stamps({Seconds(0.006)}), 0.01)),
      (Pairs{{1, 0}}));
  // The closest pair (gt 1, est 1) goes first; gt 0 then takes est 0 although
  // est 0 is nearer to gt 1.
  EXPECT_EQ(PairsOf(AssociateTrajectories(Stamps({0, Seconds(0.010)}),
                                          Stamps({Seconds(0.006), Seconds(0.0105)}), 0.01)),
            (Pairs{{0, 0}, {1, 1}}));
}

TEST(AssociateTrajectories, AgreesWithTheTumReferenceOnRandomStamps) {
  std::mt19937 random(11);
  for (int trial = 0; trial < 30; ++trial) {
    std::uniform_int_distribution<TimestampNs> step(1, Seconds(0.03));
    std::vector<TimestampNs> gt_stamps{Seconds(1000.0)};
    std::vector<TimestampNs> est_stamps{Seconds(1000.0) + step(random) - Seconds(0.015)};
    const int gt_count = 20 + trial * 5;
    const int est_count = 10 + trial * 7;
    while (static_cast<int>(gt_stamps.size()) < gt_count) {
      gt_stamps.push_back(gt_stamps.back() + step(random));
    }
    while (static_cast<int>(est_stamps.size()) < est_count) {
      est_stamps.push_back(est_stamps.back() + step(random));
    }
    const double max_dt = 0.002 + 0.001 * (trial % 10);
    const Trajectory gt = Stamps(gt_stamps);
    const Trajectory est = Stamps(est_stamps);
    EXPECT_EQ(PairsOf(AssociateTrajectories(gt, est, max_dt)),
              ReferenceAssociate(gt, est, Seconds(max_dt)))
        << "trial " << trial;
  }
}

TEST(AssociateTrajectories, FallsBackToIndicesWithoutTimestamps) {
  Trajectory gt = Stamps({0, 1, 2, 3, 4});
  Trajectory est = Stamps({100, 200, 300});
  est.has_timestamps = false;
  const Association association = AssociateTrajectories(gt, est, 0.02);
  EXPECT_TRUE(association.by_index);
  EXPECT_EQ(PairsOf(association), (std::vector<std::pair<size_t, size_t>>{{0, 0}, {1, 1}, {2, 2}}));
  ExpectInputError([&] { AssociateTrajectories(gt, est, 0.0); }, "max_dt");
  ExpectInputError([&] { AssociateTrajectories(gt, est, std::nan("")); }, "max_dt");
}

TEST(AssociateTrajectories, KeepsNanosecondPrecisionAcrossFormats) {
  // EuRoC ground truth in ns against a TUM estimate in seconds.
  const Trajectory gt =
      ParseTrajectory("1403636579763555584,0,0,0,1,0,0,0\n1403636579768555520,1,0,0,1,0,0,0\n",
                      TrajectoryFormat::kEuroc, "gt.csv");
  const Trajectory est =
      ParseTrajectory("1403636579.763555585 0 0 0 0 0 0 1\n1403636579.768555520 1 0 0 0 0 0 1\n",
                      TrajectoryFormat::kTum, "est.txt");
  const Association association = AssociateTrajectories(gt, est, 1e-9);
  ASSERT_EQ(association.pairs.size(), 2u);
  EXPECT_EQ(association.pairs[0].dt_ns, 1);
  EXPECT_EQ(association.pairs[1].dt_ns, 0);
}

TEST(EvaluateTrajectory, ReportsWhyItCannotEvaluate) {
  const Trajectory gt = WigglyTrajectory(10);
  Trajectory late = gt;
  for (StampedPose& pose : late.poses) pose.timestamp_ns += Seconds(100.0);
  late.source = "late.txt";
  ExpectInputError([&] { EvaluateTrajectory(gt, late); },
                   "no poses associated within max_dt 0.02 s");
  ExpectInputError([&] { EvaluateTrajectory(gt, late); }, "late.txt spans [100.000000000");

  Trajectory empty;
  empty.source = "empty.txt";
  ExpectInputError([&] { EvaluateTrajectory(gt, empty); }, "empty.txt: has no poses");

  Trajectory two = gt;
  two.poses.resize(2);
  ExpectInputError([&] { EvaluateTrajectory(gt, two); },
                   "only 2 pose pairs associated; se3 alignment needs at least 3");

  std::vector<Eigen::Vector3d> line;
  for (int k = 0; k < 10; ++k) line.emplace_back(k, 2 * k, 0);
  ExpectInputError([&] { EvaluateTrajectory(FromPositions(line), FromPositions(line)); },
                   "collinear");

  TrajectoryEvalOptions options;
  options.max_dt_s = -1;
  ExpectInputError([&] { EvaluateTrajectory(gt, gt, options); }, "max_dt_s: must be");
  options = {};
  options.rpe_delta_frames = 0;
  ExpectInputError([&] { EvaluateTrajectory(gt, gt, options); }, "rpe_delta_frames");
  options = {};
  options.rpe_distance_m = std::nan("");
  ExpectInputError([&] { EvaluateTrajectory(gt, gt, options); }, "rpe_distance_m");
  options = {};
  options.align_first_n = 2;
  ExpectInputError([&] { EvaluateTrajectory(gt, gt, options); }, "align_first_n");
}

TEST(EvaluateTrajectory, AlignsOnTheFirstPosesOnly) {
  const Trajectory gt = WigglyTrajectory(40);
  Trajectory est = gt;
  // The second half drifts away; aligning on the first 20 ignores it.
  for (size_t k = 20; k < est.size(); ++k) {
    est.poses[k].world_from_body.translation += Eigen::Vector3d(0.1 * (k - 19.0), 0, 0);
  }
  TrajectoryEvalOptions options;
  options.align_first_n = 20;
  const TrajectoryEvaluation result = EvaluateTrajectory(gt, est, options);
  EXPECT_EQ(result.alignment_pairs, 20u);
  ExpectSim3Near(result.alignment, Sim3d(), 1e-9);
  EXPECT_NEAR(result.ate.max, 2.0, 1e-9);
  EXPECT_NEAR(result.ate.min, 0.0, 1e-9);
}

TEST(EvaluateTrajectory, JsonHasTheDocumentedKeys) {
  const Trajectory gt = WigglyTrajectory(20);
  TrajectoryEvalOptions options;
  options.rpe_distance_m = 2.0;
  const nlohmann::json json = EvaluateTrajectory(gt, gt, options).ToJson();
  for (const char* key : {"rmse", "mean", "median", "std", "min", "max", "pairs"}) {
    EXPECT_TRUE(json["ate"].contains(key)) << key;
  }
  for (const char* key : {"rotation", "rotation_matrix", "translation", "scale", "mode", "pairs"}) {
    EXPECT_TRUE(json["alignment"].contains(key)) << key;
  }
  EXPECT_EQ(json["alignment"]["rotation"].size(), 4u);
  EXPECT_NEAR(json["alignment"]["rotation"][3].get<double>(), 1.0, 1e-12);  // qw
  EXPECT_EQ(json["alignment"]["rotation_matrix"].size(), 3u);
  EXPECT_EQ(json["association"]["method"], "timestamp");
  EXPECT_EQ(json["association"]["pairs"], 20);
  EXPECT_EQ(json["association"]["max_dt_s"], 0.02);
  EXPECT_EQ(json["rpe"]["frames"]["delta"], 1);
  EXPECT_EQ(json["rpe"]["frames"]["translation_m"]["count"], 19);
  EXPECT_TRUE(json["rpe"]["frames"]["rotation_deg"].contains("median"));
  EXPECT_EQ(json["rpe"]["distance"]["delta_m"], 2.0);
  EXPECT_TRUE(json["rpe"]["distance"].contains("translation_drift_percent"));
  EXPECT_TRUE(json.contains("path_length_m"));
  EXPECT_TRUE(json["ate_percent_of_path"].is_number());
  EXPECT_EQ(json["gt"]["poses"], 20);
}

TEST(EvaluateTrajectory, RecoversASimilarityOnKitti07) {
  MCOO_REQUIRE_SHARED_DATA("kitti07_mono");
  const std::filesystem::path dir = testing::SharedDataDir() / "kitti07_mono";
  TrajectoryReadOptions read_options;
  read_options.times_path = (dir / "times.txt").string();
  const Trajectory gt = ReadTrajectory((dir / "poses.txt").string(), read_options);
  ASSERT_EQ(gt.format, TrajectoryFormat::kKitti);
  ASSERT_EQ(gt.size(), 160u);
  ASSERT_TRUE(gt.has_timestamps);

  // est = S^-1 * (gt + noise): a monocular-like estimate in another frame.
  const Sim3d gt_from_est = MakeSim3(
      2.5, Eigen::Quaterniond(Eigen::AngleAxisd(0.8, Eigen::Vector3d(0.3, -1.0, 0.4).normalized())),
      Eigen::Vector3d(12.0, -4.0, 7.5));
  std::mt19937 random(2024);
  std::normal_distribution<double> normal(0.0, 0.05);
  Trajectory noisy = gt;
  double noise_squares = 0.0;
  for (StampedPose& pose : noisy.poses) {
    const Eigen::Vector3d noise(normal(random), normal(random), normal(random));
    noise_squares += noise.squaredNorm();
    pose.world_from_body.translation += noise;
  }
  const double noise_rms = std::sqrt(noise_squares / static_cast<double>(noisy.size()));
  testing::TempDir temp;
  const std::string est_path = (temp / "est_tum.txt").string();
  WriteTrajectory(est_path, Transformed(noisy, gt_from_est.Inverse()), TrajectoryFormat::kTum);
  const Trajectory est = ReadTrajectory(est_path);
  ASSERT_EQ(est.format, TrajectoryFormat::kTum);

  TrajectoryEvalOptions options;
  options.alignment = AlignmentMode::kSim3;
  options.rpe_distance_m = 10.0;
  const TrajectoryEvaluation result = EvaluateTrajectory(gt, est, options);
  EXPECT_EQ(result.association.pairs.size(), 160u);
  EXPECT_EQ(result.association.max_abs_dt_s, 0.0);
  EXPECT_NEAR(result.alignment.scale, 2.5, 2.5 * 2e-3);
  EXPECT_LT(result.alignment.rotation.angularDistance(gt_from_est.rotation), 2e-3);
  EXPECT_LT((result.alignment.translation - gt_from_est.translation).norm(), 0.05);
  // The fit absorbs 7 of the 480 degrees of freedom of the noise.
  EXPECT_NEAR(result.ate.rmse, noise_rms, 0.05 * noise_rms);
  EXPECT_NEAR(result.path_length_m, 90.6, 0.5);
  ASSERT_TRUE(result.rpe_distance.has_value());
  EXPECT_GT(result.rpe_distance->translation_m.count, 50u);
}

}  // namespace
}  // namespace mcoo
