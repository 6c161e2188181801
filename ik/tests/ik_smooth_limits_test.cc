// Tests of socket swing/twist limits, temporal smoothing, robustness to a wrong marker and
// to dropped detections, and ceres::GradientChecker on the limit and acceleration costs.
#include <gtest/gtest.h>

#include <filesystem>
#include <iostream>
#include <memory>
#include <random>

#include "leg_fixture.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/skeleton.h"
#include "muybridge/ik/smoothing.h"
#include "muybridge/ik/solver.h"
#include "solver_internal.h"

namespace muybridge::ik {
namespace {

using testing::AddNoise;
using testing::Deg;
using testing::GaitPoses;
using testing::MakeLeg;
using testing::Synthesize;

// RMS over frames and joints of the geodesic angle between solved and true local rotations
// (what report.json's joint_angle_rmse_deg measures), radians; flagged frames left out.
double JointRmse(const Skeleton& s, const std::vector<FrameResult>& r,
                 const std::vector<Eigen::VectorXd>& truth, int* used = nullptr) {
  double sum = 0;
  int n = 0, frames = 0;
  for (size_t f = 0; f < r.size(); ++f) {
    if (r[f].flagged) continue;
    ++frames;
    for (size_t ji = 1; ji < s.joints.size(); ++ji) {
      const int o = s.dof_offset(static_cast<int>(ji));
      const double e = RotationAngleBetween(JointMotion<double>(s.joints[ji], r[f].pose.data() + o),
                                            JointMotion<double>(s.joints[ji], truth[f].data() + o));
      sum += e * e;
      ++n;
    }
  }
  if (used) *used = frames;
  return n ? std::sqrt(sum / n) : 0.0;
}

// The largest amount (radians) by which a pose breaks any limit of the skeleton.
double LimitViolation(const Skeleton& s, const Eigen::VectorXd& pose) {
  double v = 0;
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    const Joint& j = s.joints[ji];
    const int o = s.dof_offset(static_cast<int>(ji));
    for (int k = 0; k < RotationDofs(j.type); ++k)
      v = std::max({v, pose[o + k] - j.limits[k].upper, j.limits[k].lower - pose[o + k]});
    v = std::max(v, internal::SwingTwistViolation(j, BoneAxis(s, static_cast<int>(ji)),
                                                  pose.data() + o));
  }
  return v;
}

// The leg with a 20° swing cone and a 8° twist limit on the hip. The gait's hip flexion
// reaches 0.5 rad (29°), so the cone cuts it.
Skeleton ConedLeg() {
  Skeleton s = MakeLeg();
  s.joints[1].swing_limit = Deg(20);
  s.joints[1].twist_limit = Deg(8);
  s.Validate("coned leg");
  return s;
}

std::vector<FrameObservations> NoisyTake(const Skeleton& s, const std::vector<Eigen::VectorXd>& truth,
                                         double sigma_m, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<FrameObservations> frames;
  for (size_t f = 0; f < truth.size(); ++f) {
    frames.push_back(Synthesize(s, truth[f], static_cast<int>(f)));
    AddNoise(&frames.back(), sigma_m, &rng);
  }
  return frames;
}

std::vector<FrameResult> Smoothed(const Skeleton& s, const std::vector<FrameObservations>& frames,
                                  SmoothingOptions so = {}) {
  auto solver = MakeCeresSolver(s, IkOptions{});
  const auto per_frame = SolveSequence(s, *solver, frames, nullptr);
  return SmoothSequence(s, IkOptions{}, so, frames, per_frame, nullptr);
}

TEST(SwingTwist, DecompositionAndClamp) {
  const Eigen::Vector3d axis = -Eigen::Vector3d::UnitY();
  const Eigen::Quaterniond swing(Eigen::AngleAxisd(Deg(30), Eigen::Vector3d(1, 0, 1).normalized()));
  const Eigen::Quaterniond twist(Eigen::AngleAxisd(Deg(-20), axis));
  double sw, tw;
  SwingTwistAngles(swing * twist, axis, &sw, &tw);
  EXPECT_NEAR(sw, Deg(30), 1e-12);
  EXPECT_NEAR(tw, Deg(-20), 1e-12);
  const Eigen::Quaterniond c = ClampSwingTwist(swing * twist, axis, Deg(10), Deg(5));
  SwingTwistAngles(c, axis, &sw, &tw);
  EXPECT_NEAR(sw, Deg(10), 1e-9);
  EXPECT_NEAR(tw, Deg(-5), 1e-9);
  // The clamped swing keeps its direction: the bone axis swings about the same axis.
  const Eigen::Vector3d dir0 = axis.cross(swing * axis).normalized();
  const Eigen::Vector3d dir1 = axis.cross(c * axis).normalized();
  EXPECT_GT(dir0.dot(dir1), 1 - 1e-9);
  // Inside the limits nothing changes.
  EXPECT_TRUE(ClampSwingTwist(swing * twist, axis, Deg(40), Deg(25)).isApprox(swing * twist, 1e-12));
  // The leg's hip: the bone axis points at the knee.
  const Skeleton s = MakeLeg();
  EXPECT_TRUE(BoneAxis(s, 1).isApprox(-Eigen::Vector3d::UnitY()));
}

TEST(SwingTwist, SubjectJsonRoundTripKeepsOldFilesValid) {
  const auto dir = std::filesystem::temp_directory_path() / "muybridge_ik_swing_test";
  std::filesystem::create_directories(dir);
  Skeleton s = ConedLeg();
  WriteSubject(dir / "coned.json", s);
  const Skeleton r = ReadSubject(dir / "coned.json");
  EXPECT_NEAR(r.joints[1].swing_limit, Deg(20), 1e-12);
  EXPECT_NEAR(r.joints[1].twist_limit, Deg(8), 1e-12);
  EXPECT_LT(r.joints[2].swing_limit, 0);  // none on the knee
  WriteSubject(dir / "plain.json", MakeLeg());
  const Skeleton p = ReadSubject(dir / "plain.json");
  EXPECT_FALSE(p.joints[1].has_swing_twist_limit());
  // A swing limit on a hinge is refused.
  s.joints[2].swing_limit = 0.1;
  EXPECT_THROW(s.Validate("bad"), Error);
  std::filesystem::remove_all(dir);
}

TEST(SwingTwist, TargetBeyondTheConeGivesAPoseOnItsEdge) {
  const Skeleton s = ConedLeg();
  IkOptions o;
  o.flag_rms_m = 1.0;  // a pose held at its limits fits badly; keep it rather than flag it
  auto solver = MakeCeresSolver(s, o);
  Eigen::VectorXd truth = Eigen::VectorXd::Zero(s.num_dofs());
  truth[1] = 1.0;
  truth[7] = Deg(-45);  // hip flexion 45°, 25° beyond the cone
  truth[9] = Deg(30);
  const FrameObservations obs = Synthesize(s, truth);
  Eigen::VectorXd warm = truth;
  warm[7] = Deg(-15);
  const FrameResult r = solver->Solve(obs, warm, warm);
  ASSERT_FALSE(r.flagged) << r.flag_reason;
  double sw, tw;
  SwingTwistAngles(Eigen::Quaterniond(JointMotion<double>(s.joints[1], r.pose.data() + 6)),
                   BoneAxis(s, 1), &sw, &tw);
  // On the edge: within 0.1° of the 20° cone (the penalty stops short by < 0.1° before
  // the final projection), never beyond it.
  EXPECT_LE(sw, Deg(20) + 1e-9);
  EXPECT_GT(sw, Deg(19.9));
  EXPECT_LE(std::abs(tw), Deg(8) + 1e-9);
  EXPECT_LE(LimitViolation(s, r.pose), 1e-9);
}

TEST(SwingTwist, NoSolvedFrameOfASequenceBreaksALimit) {
  const Skeleton s = ConedLeg();
  const auto truth = GaitPoses(s, 90);
  const auto frames = NoisyTake(s, truth, 0.001, 5);
  IkOptions o;
  o.flag_rms_m = 1.0;
  auto solver = MakeCeresSolver(s, o);
  const auto per_frame = SolveSequence(s, *solver, frames, nullptr);
  const auto smooth = SmoothSequence(s, o, SmoothingOptions{}, frames, per_frame, nullptr);
  int solved = 0, on_edge = 0;
  for (const auto* res : {&per_frame, &smooth}) {
    for (const auto& r : *res) {
      if (r.flagged) continue;
      ++solved;
      EXPECT_LE(LimitViolation(s, r.pose), 1e-9) << "frame " << r.frame;
      double sw;
      SwingTwistAngles(Eigen::Quaterniond(JointMotion<double>(s.joints[1], r.pose.data() + 6)),
                       BoneAxis(s, 1), &sw, nullptr);
      on_edge += sw > Deg(19.5);
    }
  }
  EXPECT_EQ(solved, 180);
  EXPECT_GT(on_edge, 20);  // the cone was active, not idle
}

TEST(CostFunctions, SwingTwistAndAccelerationCostsPassTheGradientChecker) {
  ceres::EigenQuaternionManifold quat;
  ceres::NumericDiffOptions nd;
  nd.ridders_relative_initial_step_size = 1e-4;  // the penalty is piecewise (see ik_test.cc)
  const Eigen::Vector3d axis = Eigen::Vector3d(0.2, -1, 0.1).normalized();
  std::unique_ptr<ceres::CostFunction> limit(
      internal::NewSwingTwistLimitCost(axis, Deg(20), Deg(10), 10.0));
  const std::vector<const ceres::Manifold*> m1 = {&quat};
  ceres::GradientChecker lcheck(limit.get(), &m1, nd);
  std::unique_ptr<ceres::CostFunction> qacc(internal::NewQuaternionAccelerationCost(0.7));
  const std::vector<const ceres::Manifold*> m3 = {&quat, &quat, &quat};
  ceres::GradientChecker qcheck(qacc.get(), &m3, nd);
  std::unique_ptr<ceres::CostFunction> lacc(internal::NewLinearAccelerationCost(2, 0.7));
  const std::vector<const ceres::Manifold*> none = {nullptr, nullptr, nullptr};
  ceres::GradientChecker lacheck(lacc.get(), &none, nd);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  int active = 0;
  auto worst = [](const ceres::GradientChecker::ProbeResults& r) {
    double w = 0;
    for (size_t b = 0; b < r.local_jacobians.size(); ++b)
      w = std::max(w, (r.local_jacobians[b] - r.local_numeric_jacobians[b]).norm() /
                          std::max(1.0, r.local_numeric_jacobians[b].norm()));
    return w;
  };
  for (int t = 0; t < 30; ++t) {
    const Eigen::Quaterniond q(
        Eigen::AngleAxisd(1.2 * (t + 1) / 30.0, Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()));
    const double* p[1] = {q.coeffs().data()};
    ceres::GradientChecker::ProbeResults r;
    ASSERT_TRUE(lcheck.Probe(p, 1e-6, &r));
    EXPECT_LT(worst(r), 1e-7) << r.error_log;
    double sw, tw;
    SwingTwistAngles(q, axis, &sw, &tw);
    EXPECT_NEAR(r.residuals[0], 10 * std::max(0.0, sw - Deg(20)), 1e-9);
    EXPECT_NEAR(r.residuals[1], 10 * std::max(0.0, std::abs(tw) - Deg(10)) * (tw < 0 ? -1 : 1),
                1e-9);
    active += r.residuals.norm() > 0;
    // Three rotations a frame step apart, with a changing angular velocity.
    const Eigen::Quaterniond q0 = q;
    const Eigen::Quaterniond q1 = q0 * Eigen::Quaterniond(Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()));
    const Eigen::Quaterniond q2 = q1 * Eigen::Quaterniond(Eigen::AngleAxisd(0.12, Eigen::Vector3d(0, 0.6, 0.8)));
    const double* pq[3] = {q0.coeffs().data(), q1.coeffs().data(), q2.coeffs().data()};
    ASSERT_TRUE(qcheck.Probe(pq, 1e-6, &r));
    EXPECT_LT(worst(r), 1e-7) << r.error_log;
    const Eigen::Vector3d expected =
        0.7 * (0.12 * Eigen::Vector3d(0, 0.6, 0.8) - 0.1 * Eigen::Vector3d::UnitX());
    EXPECT_LT((r.residuals - expected).norm(), 1e-9);
    const double a[2] = {u(rng), u(rng)}, b[2] = {u(rng), u(rng)}, c[2] = {u(rng), u(rng)};
    const double* pl[3] = {a, b, c};
    ASSERT_TRUE(lacheck.Probe(pl, 1e-6, &r));
    EXPECT_LT(worst(r), 1e-7) << r.error_log;
    EXPECT_NEAR(r.residuals[1], 0.7 * (a[1] - 2 * b[1] + c[1]), 1e-12);
  }
  EXPECT_GT(active, 10);
}

TEST(Smoothing, LowersTheJointErrorOfANoisyTake) {
  const Skeleton s = MakeLeg();
  const auto truth = GaitPoses(s, 120);
  // 3 mm of noise per coordinate: worse than the pipeline's markers, so that the per-frame
  // error is well above the smoothing's bias.
  const auto frames = NoisyTake(s, truth, 0.003, 21);
  auto solver = MakeCeresSolver(s, IkOptions{});
  const auto per_frame = SolveSequence(s, *solver, frames, nullptr);
  IkSummary summary;
  const auto smooth = SmoothSequence(s, IkOptions{}, SmoothingOptions{}, frames, per_frame, &summary);
  int used = 0;
  const double e0 = JointRmse(s, per_frame, truth), e1 = JointRmse(s, smooth, truth, &used);
  EXPECT_EQ(used, 120);
  EXPECT_EQ(summary.solved, 120);
  // Measured: per-frame ~0.5°, smoothed ~0.3°; require a 20 % gain.
  std::cout << "per-frame " << e0 * 180 / M_PI << " deg, smoothed " << e1 * 180 / M_PI << " deg\n";
  EXPECT_LT(e1, 0.8 * e0) << "per-frame " << e0 * 180 / M_PI << "°, smoothed " << e1 * 180 / M_PI;
}

TEST(Smoothing, BridgesShortGapsAndKeepsLongOnesFlagged) {
  const Skeleton s = MakeLeg();
  const auto truth = GaitPoses(s, 100);
  auto frames = NoisyTake(s, truth, 0.001, 8);
  for (int f = 30; f < 33; ++f) frames[f].markers.clear();  // 3 frames: bridged
  for (int f = 60; f < 75; ++f) frames[f].markers.clear();  // 15 frames: flagged
  const auto r = Smoothed(s, frames);
  for (int f = 30; f < 33; ++f) {
    EXPECT_FALSE(r[f].flagged) << f;
    // Interpolated by the smoothness term through a 50 ms gap of a 1 Hz gait: within 3°.
    int used;
    EXPECT_LT(JointRmse(s, {r[f]}, {truth[f]}, &used), Deg(3)) << f;
  }
  for (int f = 60; f < 75; ++f) EXPECT_TRUE(r[f].flagged) << f;
  for (int f : {0, 29, 33, 59, 75, 99}) EXPECT_FALSE(r[f].flagged) << f;
}

TEST(Robustness, OneMarkerDisplaced20CmLeavesTheRestFitted) {
  const Skeleton s = MakeLeg();
  const auto truth = GaitPoses(s, 60);
  auto frames = NoisyTake(s, truth, 0.0005, 13);
  const int tags = static_cast<int>(s.markers.size());
  for (int f = 0; f < 60; ++f)
    for (auto& o : frames[f].markers)
      if (o.marker == f % tags) o.x_in_world += Eigen::Vector3d(0, 0.2, 0);  // 20 cm up
  for (const bool smooth : {false, true}) {
    auto solver = MakeCeresSolver(s, IkOptions{});
    auto r = SolveSequence(s, *solver, frames, nullptr);
    if (smooth) r = SmoothSequence(s, IkOptions{}, SmoothingOptions{}, frames, r, nullptr);
    for (int f = 0; f < 60; ++f) {
      ASSERT_FALSE(r[f].flagged) << r[f].flag_reason;
      EXPECT_EQ(r[f].outliers, 4) << f;
      // The other tags' corners stay within noise: RMS under 1.5 mm (noise 0.87 mm per
      // corner), and no joint rotation more than 1° off.
      const auto world = MarkerCornersInWorld(s, ComputeWorldFrames(s, r[f].pose));
      double sum = 0;
      int n = 0;
      for (const auto& o : frames[f].markers) {
        if (o.marker == f % tags) continue;
        sum += (world[o.marker][o.corner] - o.x_in_world).squaredNorm();
        ++n;
      }
      EXPECT_LT(std::sqrt(sum / n), 0.0015) << f;
      EXPECT_LT(JointRmse(s, {r[f]}, {truth[f]}), Deg(1)) << f;
    }
  }
}

TEST(Robustness, ThirtyPercentDropoutStaysWithin1Point5TimesTheFullDataError) {
  const Skeleton s = MakeLeg();
  const auto truth = GaitPoses(s, 120);
  const auto full = NoisyTake(s, truth, 0.001, 3);
  // 30 % of the tag detections removed at random (whole tags, as a lost detection is).
  auto dropped = full;
  std::mt19937 rng(30);
  std::bernoulli_distribution drop(0.3);
  int kept = 0, total = 0;
  for (auto& f : dropped) {
    std::vector<char> lost(s.markers.size());
    for (auto& l : lost) l = drop(rng);
    std::vector<MarkerObservation> keep;
    for (const auto& o : f.markers)
      if (!lost[o.marker]) keep.push_back(o);
    kept += static_cast<int>(keep.size());
    total += static_cast<int>(f.markers.size());
    f.markers = keep;
  }
  EXPECT_NEAR(static_cast<double>(kept) / total, 0.7, 0.03);
  int used_full = 0, used_dropped = 0;
  const double e_full = JointRmse(s, Smoothed(s, full), truth, &used_full);
  const double e_drop = JointRmse(s, Smoothed(s, dropped), truth, &used_dropped);
  EXPECT_EQ(used_full, 120);
  EXPECT_GE(used_dropped, 118);  // a frame may lose too many tags to be determined
  std::cout << "full " << e_full * 180 / M_PI << " deg, 30 % dropped " << e_drop * 180 / M_PI
            << " deg\n";
  EXPECT_LT(e_drop, 1.5 * e_full) << "full " << e_full * 180 / M_PI << "°, 30 % dropped "
                                  << e_drop * 180 / M_PI << "°";
}

}  // namespace
}  // namespace muybridge::ik
