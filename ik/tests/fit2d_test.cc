// Fit to 2D (fit2d.h) on the leg fixture seen by a synthetic ring of 4 distorted cameras.
#include "muybridge/ik/fit2d.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>
#include <set>

#include "leg_fixture.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "solver_internal.h"

namespace muybridge::ik {
namespace {

using testing::Deg;
using testing::GaitPoses;
using testing::MakeLeg;
using testing::Synthesize;

// 4 cameras 1280×720 (f = 900 px, mild barrel distortion) on a circle of 3.5 m at 1.4 m
// height, looking at (0, 0.9, 0.6), the middle of the gait's path.
Rig MakeRig() {
  Rig rig;
  const Eigen::Vector3d target(0, 0.9, 0.6);
  for (int c = 0; c < 4; ++c) {
    const double a = M_PI / 4 + c * M_PI / 2;
    const Eigen::Vector3d centre =
        target + Eigen::Vector3d(3.5 * std::cos(a), 0.5, 3.5 * std::sin(a));
    const Eigen::Vector3d z = (target - centre).normalized();
    const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitY()).normalized();  // image right
    const Eigen::Vector3d y = z.cross(x);                                      // image down
    Camera cam;
    cam.name = "cam" + std::to_string(c);
    cam.width = 1280;
    cam.height = 720;
    cam.K << 900, 0, 640, 0, 900, 360, 0, 0, 1;
    cam.dist = {-0.12, 0.03, 0.0005, -0.0003, 0};
    cam.R.row(0) = x.transpose();
    cam.R.row(1) = y.transpose();
    cam.R.row(2) = z.transpose();
    cam.t = -cam.R * centre;
    rig.cameras.push_back(cam);
  }
  return rig;
}

// Every corner of every tag whose face looks towards a camera (and projects inside its
// image), with sigma_px noise. `one_camera`: each tag only in the first camera (in the order
// tag index + frame, round robin) that sees it.
FrameObservations2d Project(const Skeleton& s, const Rig& rig, const Eigen::VectorXd& pose,
                            int frame, double sigma_px, std::mt19937* rng, bool one_camera) {
  std::normal_distribution<double> n(0, sigma_px);
  FrameObservations2d obs;
  obs.frame = frame;
  const auto frames = ComputeWorldFrames(s, pose);
  const int nc = static_cast<int>(rig.cameras.size());
  for (size_t m = 0; m < s.markers.size(); ++m) {
    const Marker& mk = s.markers[m];
    const Eigen::Vector3d centre = frames[mk.segment] * mk.position;
    const Eigen::Vector3d normal = frames[mk.segment].R * (mk.rotation * Eigen::Vector3d::UnitZ());
    for (int k = 0; k < nc; ++k) {
      const int c = one_camera ? (k + static_cast<int>(m) + frame) % nc : k;
      const Camera& cam = rig.cameras[c];
      if (normal.dot(cam.center_in_world() - centre) <=
          0.2 * (cam.center_in_world() - centre).norm())
        continue;  // seen edge-on or from behind
      std::vector<Eigen::Vector2d> px(4);
      bool inside = true;
      for (int q = 0; q < 4; ++q) {
        inside = inside && cam.Project(frames[mk.segment] * mk.CornerInSegment(q), &px[q]) &&
                 px[q].x() >= 0 && px[q].y() >= 0 && px[q].x() < 1280 && px[q].y() < 720;
      }
      if (!inside) continue;
      for (int q = 0; q < 4; ++q)
        obs.corners.push_back(
            {c, static_cast<int>(m), q, px[q] + Eigen::Vector2d(n(*rng), n(*rng))});
      if (one_camera) break;
    }
  }
  return obs;
}

// RMS over frames and joints (root included) of the angle between solved and true joint
// rotations, degrees: the report's joint_angle_rmse_deg.
double JointAngleRmseDeg(const Skeleton& s, const std::vector<FrameResult>& res,
                         const std::vector<Eigen::VectorXd>& truth) {
  double sum = 0;
  int n = 0;
  for (size_t f = 0; f < res.size(); ++f) {
    if (res[f].flagged) continue;
    for (size_t j = 0; j < s.joints.size(); ++j) {
      const int o = s.dof_offset(static_cast<int>(j));
      const double e =
          RotationAngleBetween(JointMotion<double>(s.joints[j], res[f].pose.data() + o),
                               JointMotion<double>(s.joints[j], truth[f].data() + o));
      sum += e * e;
      ++n;
    }
  }
  return n ? std::sqrt(sum / n) * 180 / M_PI : 1e9;
}

struct Fixture {
  Skeleton s = MakeLeg();
  Rig rig = MakeRig();
  std::vector<Eigen::VectorXd> truth = GaitPoses(s, 60);
  std::vector<FrameObservations2d> obs2d;
  std::vector<FrameObservations> obs3d;  // only frame 0's, for the start
  Fixture(bool one_camera, unsigned seed) {
    std::mt19937 rng(seed);
    for (size_t f = 0; f < truth.size(); ++f) {
      obs2d.push_back(Project(s, rig, truth[f], static_cast<int>(f), 0.3, &rng, one_camera));
      FrameObservations o;
      o.frame = static_cast<int>(f);
      if (f == 0) {
        o = Synthesize(s, truth[f], 0);
        testing::AddNoise(&o, 0.003, &rng);
      }
      obs3d.push_back(o);
    }
  }
};

TEST(Fit2d, FourCamerasRecoverTheGait) {
  Fixture fx(false, 1);
  auto solver = MakeReprojectionSolver(fx.s, fx.rig, Fit2dOptions{});
  IkSummary sum;
  const auto res = SolveSequence2d(fx.s, *solver, fx.obs2d, &fx.obs3d, &sum);
  EXPECT_EQ(sum.solved, 60);
  // 0.3 px noise at ~3.5 m with f = 900 px is ~1.2 mm per corner: well under 0.5° RMS.
  const double rmse = JointAngleRmseDeg(fx.s, res, fx.truth);
  EXPECT_LT(rmse, 0.5);
  for (const auto& r : res) {
    EXPECT_LT(r.rms_m, 1.0) << "frame " << r.frame;  // pixels here
    // No solved frame breaks a limit.
    for (size_t j = 1; j < fx.s.joints.size(); ++j)
      for (int k = 0; k < RotationDofs(fx.s.joints[j].type); ++k) {
        const double v = r.pose[fx.s.dof_offset(static_cast<int>(j)) + k];
        EXPECT_GE(v, fx.s.joints[j].limits[k].lower - 1e-12);
        EXPECT_LE(v, fx.s.joints[j].limits[k].upper + 1e-12);
      }
  }
}

TEST(Fit2d, TagsSeenByOneCameraStillSolve) {
  Fixture fx(true, 2);
  // No tag is seen by two cameras: triangulation would have nothing.
  for (const auto& f : fx.obs2d) {
    std::map<int, std::set<int>> cams;
    for (const auto& c : f.corners) cams[c.marker].insert(c.camera);
    for (const auto& [m, cs] : cams) ASSERT_EQ(cs.size(), 1u);
  }
  auto solver = MakeReprojectionSolver(fx.s, fx.rig, Fit2dOptions{});
  IkSummary sum;
  const auto res = SolveSequence2d(fx.s, *solver, fx.obs2d, &fx.obs3d, &sum);
  EXPECT_EQ(sum.solved, 60);
  // One view per tag: depth comes from the tags' size and the other tags only; within 1°.
  EXPECT_LT(JointAngleRmseDeg(fx.s, res, fx.truth), 1.0);
}

TEST(Fit2d, UnobservedLimbsInterpolateBetweenObservedFrames) {
  Fixture fx(false, 4);
  for (int f : {19, 20, 21}) {  // the foot unseen by every camera where the ankle moves fastest
    auto& c = fx.obs2d[f].corners;
    c.erase(std::remove_if(
                c.begin(), c.end(),
                [&](const CornerObservation2d& o) { return fx.s.markers[o.marker].segment >= 3; }),
            c.end());
  }
  auto solver = MakeReprojectionSolver(fx.s, fx.rig, Fit2dOptions{});
  const auto res = SolveSequence2d(fx.s, *solver, fx.obs2d, &fx.obs3d, nullptr);
  const int ankle = fx.s.dof_offset(3);
  auto foot = [&](int f) { return ComputeWorldFrames(fx.s, res[f].pose)[3].R; };
  for (int f : {19, 20, 21}) {
    ASSERT_FALSE(res[f].flagged) << res[f].flag_reason;
    // The ankle follows the Catmull-Rom of its angle or of the foot's world rotation, whichever
    // the solved frames show the smoother
    // (SolveSequence.UnobservedJointsAreFilledWhereTheirMotionIsSmoother).
    const bool angle_fill =
        std::abs(res[f].pose[ankle] -
                 testing::CatmullRomFill(f, 17, res[17].pose[ankle], 18, res[18].pose[ankle], 22,
                                         res[22].pose[ankle], 23, res[23].pose[ankle])) < 1e-9;
    const Eigen::Matrix3d want =
        testing::RotationCatmullRomFill(f, 17, foot(17), 18, foot(18), 22, foot(22), 23, foot(23));
    const bool world_fill =
        std::abs(testing::TwistAngle(foot(f).transpose() * want, fx.s.joints[3].axis)) < 1e-9;
    EXPECT_TRUE(angle_fill || world_fill) << f;
  }
  // Held at frame 18's angle the ankle would be 2.4° off at frame 20; the interpolation lands
  // within 0.5° (0.3 px noise).
  EXPECT_LT(std::abs(res[20].pose[ankle] - fx.truth[20][ankle]), Deg(0.5));
  EXPECT_GT(std::abs(fx.truth[20][ankle] - fx.truth[18][ankle]), Deg(2));
}

// The hybrid fit: the root segment's markers triangulated, every other tag seen by a single
// camera and given to the marker solver as rays (AddRays).
TEST(Hybrid, RaysOfTagsOneCameraSawSolveTheLimbs) {
  Fixture fx(true, 5);
  std::mt19937 rng(6);
  std::vector<FrameObservations> points, hybrid;
  std::vector<FrameObservations2d> single(fx.obs2d.size());
  for (size_t f = 0; f < fx.truth.size(); ++f) {
    FrameObservations o = Synthesize(fx.s, fx.truth[f], static_cast<int>(f));
    testing::AddNoise(&o, 0.001, &rng);  // 1 mm, a triangulated marker's error
    auto& m = o.markers;
    m.erase(std::remove_if(
                m.begin(), m.end(),
                [&](const MarkerObservation& x) { return fx.s.markers[x.marker].segment != 0; }),
            m.end());
    points.push_back(o);
    single[f].frame = static_cast<int>(f);
    for (const auto& c : fx.obs2d[f].corners)
      if (fx.s.markers[c.marker].segment != 0) single[f].corners.push_back(c);
  }
  hybrid = points;
  AddRays(fx.rig, single, 1.0, &hybrid);
  size_t rays = 0;
  for (const auto& f : hybrid) rays += f.rays.size();
  ASSERT_GT(rays, 60u * 8);
  auto solver = MakeCeresSolver(fx.s, IkOptions{});
  IkSummary sum;
  const auto with = SolveSequence(fx.s, *solver, hybrid, &sum);
  EXPECT_EQ(sum.solved, 60);
  const auto without = SolveSequence(fx.s, *solver, points, nullptr);
  const double e_with = JointAngleRmseDeg(fx.s, with, fx.truth);
  const double e_without = JointAngleRmseDeg(fx.s, without, fx.truth);
  // Rays alone place the limbs within 1° (0.3 px noise, one view per tag); without them the
  // limbs are never observed and stay at rest, tens of degrees off.
  EXPECT_LT(e_with, 1.0);
  EXPECT_GT(e_without, 5.0);
  // The rays do not pull the triangulated root markers off (rms_m is over those: 1 mm
  // noise, 4 mm allowed).
  for (const auto& r : with) EXPECT_LT(r.rms_m, 0.004) << r.frame;
}

TEST(Fit2d, OneWrongTagDoesNotThrowThePose) {
  Fixture fx(false, 3);
  std::vector<FrameObservations2d> bad = fx.obs2d;
  for (auto& f : bad)
    for (auto& c : f.corners)
      if (c.marker == 4 && c.camera == 1) c.px += Eigen::Vector2d(40, -25);
  auto solver = MakeReprojectionSolver(fx.s, fx.rig, Fit2dOptions{});
  IkSummary sum;
  const auto res = SolveSequence2d(fx.s, *solver, bad, &fx.obs3d, &sum);
  EXPECT_EQ(sum.solved, 60);
  EXPECT_LT(JointAngleRmseDeg(fx.s, res, fx.truth), 0.6);
}

TEST(Fit2d, FlagsFramesItCannotDetermine) {
  Fixture fx(false, 4);
  auto solver = MakeReprojectionSolver(fx.s, fx.rig, Fit2dOptions{});
  FrameObservations2d few;
  for (const auto& c : fx.obs2d[0].corners)
    if (c.marker < 2) few.corners.push_back(c);
  const FrameResult r = solver->Solve(few, fx.truth[0], fx.truth[0]);
  EXPECT_TRUE(r.flagged);
  EXPECT_EQ(r.pose, fx.truth[0]);
  // No start at all: flagged, not invented.
  IkSummary sum;
  const auto res = SolveSequence2d(fx.s, *solver, fx.obs2d, nullptr, &sum);
  EXPECT_EQ(sum.solved, 0);
  const std::vector<FrameObservations> short_init(2);
  EXPECT_THROW(SolveSequence2d(fx.s, *solver, fx.obs2d, &short_init, nullptr), Error);
  Fit2dOptions bad;
  bad.robust_scale_px = 0;
  std::string err;
  EXPECT_FALSE(bad.IsValid(&err));
  EXPECT_THROW(MakeReprojectionSolver(fx.s, fx.rig, bad), Error);
}

// The reprojection cost (automatic derivatives through the camera's distortion) against
// ceres::GradientChecker's numeric derivatives, compared in the manifolds' tangent spaces
// relative to each block's size (the checker's own entry-by-entry verdict fails on structural
// zeros; ik_test.cc), and its residuals against forward kinematics and Camera::Project.
TEST(CostFunctions, ReprojectionCostPassesTheGradientChecker) {
  const Skeleton s = testing::MakeMixedLeg();
  const Rig rig = MakeRig();
  const int mi = 7;  // a foot tag: chain free, socket, saddle, hinge
  const Marker& mk = s.markers[mi];
  const internal::BlockLayout layout(s);
  ceres::EigenQuaternionManifold quat;
  const std::vector<const ceres::Manifold*> manifolds = {nullptr, &quat, &quat, nullptr, nullptr};
  ceres::NumericDiffOptions nd;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  const std::vector<double> weights = {1.0, 0.5, 2.0, 0.25};
  double worst = 0;
  for (int t = 0; t < 12; ++t) {
    const Eigen::VectorXd pose = testing::RandomPose(s, &rng);
    std::vector<double> blocks(layout.size);
    internal::PoseToBlocks(s, layout, pose, blocks.data());
    const Camera& cam = rig.cameras[t % 4];
    std::vector<Eigen::Vector3d> corners;
    std::vector<Eigen::Vector2d> px;
    for (int k = 0; k < 4; ++k) {
      corners.push_back(mk.CornerInSegment(k));
      px.push_back(Eigen::Vector2d(640 + 300 * u(rng), 360 + 200 * u(rng)));
    }
    std::unique_ptr<ceres::CostFunction> cost(internal::NewReprojectionCost(
        internal::MakeChain(s, mk.segment), &cam, corners, px, weights));
    ASSERT_EQ(cost->parameter_block_sizes().size(), 5u);
    ceres::GradientChecker checker(cost.get(), &manifolds, nd);
    std::vector<const double*> params{blocks.data()};
    for (int ji : s.Chain(mk.segment)) params.push_back(blocks.data() + layout.offset[ji]);
    ceres::GradientChecker::ProbeResults r;
    checker.Probe(params.data(), 1e-6, &r);
    ASSERT_TRUE(r.return_value);
    for (size_t b = 0; b < r.local_jacobians.size(); ++b)
      worst = std::max(worst, (r.local_jacobians[b] - r.local_numeric_jacobians[b]).norm() /
                                  std::max(1.0, r.local_numeric_jacobians[b].norm()));
    const auto frames = ComputeWorldFrames(s, pose);
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d uv;
      ASSERT_TRUE(cam.Project(frames[mk.segment] * corners[k], &uv));
      EXPECT_LT((r.residuals.segment<2>(2 * k) - std::sqrt(weights[k]) * (uv - px[k])).norm(), 1e-6)
          << "trial " << t << " corner " << k;  // pixels; cv::projectPoints against the template
    }
  }
  // Automatic derivatives against Ridders' differences: ~1e-10 of the Jacobian's size.
  EXPECT_LT(worst, 1e-7);
}

}  // namespace
}  // namespace muybridge::ik
