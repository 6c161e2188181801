// In-betweening (ik/inbetween.h): the natural cubic spline, the keyframe file, and the
// minimal-motion IK along keyframed effector paths on the notes' leg and on a copy of the
// synthetic human's legs.
#include "muybridge/ik/inbetween.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <string>

#include "leg_fixture.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"

namespace muybridge::ik {
namespace {

namespace fs = std::filesystem;
using testing::Deg;
using testing::MakeLeg;

constexpr double kMm = 1e-3;

Eigen::Vector3d JointPosition(const Skeleton& s, const Eigen::VectorXd& pose,
                              const std::string& j) {
  return ComputeWorldFrames(s, pose)[s.Find(j)].p;
}

Eigen::Vector3d PointPosition(const Skeleton& s, const Eigen::VectorXd& pose, const std::string& j,
                              const Eigen::Vector3d& point) {
  return ComputeWorldFrames(s, pose)[s.Find(j)] * point;
}

// The leg standing with its pelvis at (0, 1, 0), the knee bent 30° (a straight knee is on its
// limit and singular), every other DOF 0.
Eigen::VectorXd LegStart(const Skeleton& s) {
  Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
  q.head<3>() = Eigen::Vector3d(0, 1, 0);
  q[s.dof_offset(s.Find("knee"))] = Deg(30);
  return q;
}

Effector MakeEffector(const Skeleton& s, const std::string& joint,
                      const std::vector<std::pair<double, Eigen::Vector3d>>& keys,
                      const Eigen::Vector3d& point = Eigen::Vector3d::Zero()) {
  Effector e;
  e.joint = joint;
  e.joint_index = s.Find(joint);
  e.point_in_link = point;
  for (const auto& [t, x] : keys) e.keys.push_back({t, x});
  return e;
}

bool WithinLimits(const Skeleton& s, const Eigen::VectorXd& q) {
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    const Joint& j = s.joints[ji];
    const int o = s.dof_offset(static_cast<int>(ji));
    for (int k = 0; k < RotationDofs(j.type); ++k)
      if (q[o + k] < j.limits[k].lower - 1e-12 || q[o + k] > j.limits[k].upper + 1e-12)
        return false;
  }
  return true;
}

// A copy of the synthetic human's pelvis, lumbar spine and legs (datasets-synthetic
// human.cc: the same joint types, Euler orders, offsets and limits; no tags, which IK on
// effectors does not need). The ik tests cannot link the scenes.
Skeleton MakeHumanLegs() {
  auto limit = [](double lo, double hi) { return DofLimit{Deg(lo), Deg(hi)}; };
  auto mirror = [&](double side, double lo, double hi) {
    return side > 0 ? limit(lo, hi) : limit(-hi, -lo);
  };
  Skeleton s;
  s.name = "human-legs";
  Joint pelvis;
  pelvis.name = "pelvis";
  pelvis.type = JointType::kFree;
  pelvis.order = "yxz";
  pelvis.limits = {limit(-180, 180), limit(-45, 60), limit(-30, 30)};
  s.joints.push_back(pelvis);
  Joint spine;
  spine.name = "spine";
  spine.parent = 0;
  spine.type = JointType::kSocket;
  spine.order = "zxy";
  spine.offset = {0, 0.1, 0};
  spine.limits = {limit(-30, 30), limit(-30, 45), limit(-30, 30)};
  s.joints.push_back(spine);
  for (double side : {1.0, -1.0}) {
    const std::string sfx = side > 0 ? "_l" : "_r";
    const int hip = static_cast<int>(s.joints.size());
    Joint h;
    h.name = "hip" + sfx;
    h.parent = 0;
    h.type = JointType::kSocket;
    h.order = "zxy";
    h.offset = {side * 0.09, -0.07, 0};
    h.limits = {mirror(side, -30, 45), limit(-120, 30), limit(-45, 45)};
    Joint knee;
    knee.name = "knee" + sfx;
    knee.parent = hip;
    knee.type = JointType::kHinge;
    knee.axis = Eigen::Vector3d::UnitX();
    knee.offset = {0, -0.43, 0};
    knee.limits = {limit(0, 150)};
    Joint ankle;
    ankle.name = "ankle" + sfx;
    ankle.parent = hip + 1;
    ankle.type = JointType::kSaddle;
    ankle.order = "xz";
    ankle.offset = {0, -0.43, 0};
    ankle.limits = {limit(-30, 50), mirror(side, -25, 25)};
    Joint toe;
    toe.name = "toe" + sfx;
    toe.parent = hip + 2;
    toe.type = JointType::kHinge;
    toe.axis = -Eigen::Vector3d::UnitX();
    toe.offset = {0, -0.07, 0.16};
    toe.limits = {limit(-20, 70)};
    for (const Joint& j : {h, knee, ankle, toe}) s.joints.push_back(j);
  }
  s.Validate("human legs");
  return s;
}

// The human standing, pelvis 0.92 m up, knees bent 10°.
Eigen::VectorXd HumanStart(const Skeleton& s) {
  Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
  q.head<3>() = Eigen::Vector3d(0, 0.92, 0);
  q[s.dof_offset(s.Find("knee_l"))] = Deg(10);
  q[s.dof_offset(s.Find("knee_r"))] = Deg(10);
  return q;
}

// ---------------------------------------------------------------------------------------

TEST(CubicSplinePathTest, InterpolatesKeysAndIsC2WithNaturalEnds) {
  const std::vector<double> t = {0.0, 0.3, 0.5, 1.1, 1.6};
  const std::vector<Eigen::Vector3d> x = {
      {0, 0, 0}, {0.1, 0.2, -0.1}, {0.3, 0.1, 0.0}, {0.2, -0.2, 0.4}, {0.0, 0.0, 0.1}};
  const CubicSplinePath p(t, x);
  for (size_t i = 0; i < t.size(); ++i)  // through every key (to rounding)
    EXPECT_LT((p.Evaluate(t[i]) - x[i]).norm(), 1e-12) << "key " << i;
  const double e = 1e-7;
  for (size_t i = 1; i + 1 < t.size(); ++i) {  // C2 at the inner knots: left = right
    for (int d = 0; d <= 2; ++d)
      EXPECT_LT((p.Evaluate(t[i] - e, d) - p.Evaluate(t[i] + e, d)).norm(), 1e-4)
          << "knot " << i << " derivative " << d;
  }
  // Natural ends: no acceleration at the first and last key.
  EXPECT_LT(p.Evaluate(t.front() + 1e-12, 2).norm(), 1e-6);
  EXPECT_LT(p.Evaluate(t.back() - 1e-12, 2).norm(), 1e-6);
  // The velocity is the derivative of the position (central differences, 1e-6 s).
  for (double tt : {0.1, 0.42, 0.8, 1.3}) {
    const Eigen::Vector3d fd = (p.Evaluate(tt + 1e-6) - p.Evaluate(tt - 1e-6)) / 2e-6;
    EXPECT_LT((fd - p.Evaluate(tt, 1)).norm(), 1e-6) << tt;
    const Eigen::Vector3d fd2 = (p.Evaluate(tt + 1e-5, 1) - p.Evaluate(tt - 1e-5, 1)) / 2e-5;
    EXPECT_LT((fd2 - p.Evaluate(tt, 2)).norm(), 1e-5) << tt;
  }
  // Outside the keys the path holds its ends.
  EXPECT_LT((p.Evaluate(-1) - x.front()).norm(), 1e-15);
  EXPECT_LT((p.Evaluate(9) - x.back()).norm(), 1e-15);
  // Points on a line with uneven spacing in time: a natural spline of collinear points at
  // times proportional to their arc length is that line travelled at constant speed.
  const CubicSplinePath line({0, 1, 3, 4}, {{0, 0, 0}, {1, 2, 3}, {3, 6, 9}, {4, 8, 12}});
  EXPECT_LT((line.Evaluate(2.2) - Eigen::Vector3d(2.2, 4.4, 6.6)).norm(), 1e-12);
  // Two keys: the straight line between them.
  const CubicSplinePath two({1, 3}, {{0, 0, 0}, {2, 0, -2}});
  EXPECT_LT((two.Evaluate(1.5) - Eigen::Vector3d(0.5, 0, -0.5)).norm(), 1e-15);
}

TEST(InbetweenTest, LegAnkleFollowsAReachablePathWithinOneMillimetre) {
  const Skeleton s = MakeLeg();
  Keyframes k;
  k.fps = 60;
  k.initial_pose = LegStart(s);
  const Eigen::Vector3d p0 = JointPosition(s, k.initial_pose, "ankle");
  k.effectors.push_back(MakeEffector(s, "ankle",
                                     {{0.0, p0},
                                      {0.3, p0 + Eigen::Vector3d(0, 0.10, 0.15)},
                                      {0.6, p0 + Eigen::Vector3d(0.05, 0.05, 0.30)},
                                      {1.0, p0 + Eigen::Vector3d(0, 0, 0.10)}}));
  const InbetweenResult r = Inbetween(s, k);
  ASSERT_EQ(r.frames.size(), 61u);  // frames 0..60 at 1/60 s
  EXPECT_TRUE(r.unreachable.empty());
  // The issue's figure: the foot within 1 mm of the path where it is reachable; the solve
  // gets to micrometres (the proximal rounds below 10 µm).
  EXPECT_LE(r.max_error_m, 1 * kMm);
  EXPECT_LE(r.max_reachable_error_m, 0.02 * kMm);
  const CubicSplinePath path(k.effectors[0].keys);
  for (const auto& f : r.frames) {
    // The path is the spline, and the reported error is the error of the written pose.
    EXPECT_LT((f.target[0] - path.Evaluate(f.frame / 60.0)).norm(), 1e-12);
    const Eigen::VectorXd& q = r.motion.poses[f.frame];
    EXPECT_NEAR((JointPosition(s, q, "ankle") - f.target[0]).norm(), f.error_m[0], 1e-12);
    EXPECT_TRUE(WithinLimits(s, q)) << "frame " << f.frame;
    // Not involved: the root (held) and the ankle's own rotation (it moves no ankle point).
    EXPECT_EQ(q.head<6>(), k.initial_pose.head<6>()) << "frame " << f.frame;
    EXPECT_NEAR(q[s.dof_offset(s.Find("ankle"))], 0.0, 1e-9) << "frame " << f.frame;
  }
  // At the keys' times the ankle is on the keys.
  EXPECT_LT(
      (JointPosition(s, r.motion.poses[18], "ankle") - k.effectors[0].keys[1].position).norm(),
      1 * kMm);
  EXPECT_LT(
      (JointPosition(s, r.motion.poses[36], "ankle") - k.effectors[0].keys[2].position).norm(),
      1 * kMm);
}

TEST(InbetweenTest, MinimalMotionStillTargetNoMotionAndPlanarPathStaysPlanar) {
  const Skeleton s = MakeLeg();
  Keyframes k;
  k.fps = 30;
  k.initial_pose = LegStart(s);
  const Eigen::Vector3d p0 = JointPosition(s, k.initial_pose, "ankle");
  // A target that holds still: nothing moves at all.
  k.effectors.push_back(MakeEffector(s, "ankle", {{0.0, p0}, {0.5, p0}}));
  InbetweenResult r = Inbetween(s, k);
  for (const auto& q : r.motion.poses) EXPECT_LT((q - k.initial_pose).norm(), 1e-12);
  // A path in the leg's sagittal plane (x = the hip's x) from a sagittal pose: the hip's
  // two out-of-plane DOFs (z, y) and the ankle stay where they were. The redundant swivel
  // about the hip–ankle line is free for the position term; only the minimal-motion term
  // holds it.
  k.effectors[0] = MakeEffector(s, "ankle",
                                {{0.0, p0},
                                 {0.4, p0 + Eigen::Vector3d(0, 0.15, 0.25)},
                                 {0.8, p0 + Eigen::Vector3d(0, 0.05, -0.10)}});
  r = Inbetween(s, k);
  EXPECT_TRUE(r.unreachable.empty());
  EXPECT_LE(r.max_error_m, 1 * kMm);
  const int hip = s.dof_offset(s.Find("hip")), ankle = s.dof_offset(s.Find("ankle"));
  double swing = 0;  // the largest hip flexion reached, to show the leg did move
  for (const auto& q : r.motion.poses) {
    EXPECT_NEAR(q[hip + 0], 0.0, 1e-6);  // hip.z
    EXPECT_NEAR(q[hip + 2], 0.0, 1e-6);  // hip.y
    EXPECT_NEAR(q[ankle], 0.0, 1e-9);
    swing = std::max(swing, std::abs(q[hip + 1]));
  }
  EXPECT_GT(swing, Deg(10));
}

TEST(InbetweenTest, LegToePointUsesTheAnkleToo) {
  const Skeleton s = MakeLeg();
  Keyframes k;
  k.initial_pose = LegStart(s);
  const Eigen::Vector3d toe(0, -0.05, 0.15);  // a toe point in the ankle's link frame
  const Eigen::Vector3d p0 = PointPosition(s, k.initial_pose, "ankle", toe);
  k.effectors.push_back(MakeEffector(
      s, "ankle", {{0.0, p0}, {0.25, p0 + Eigen::Vector3d(-0.05, 0.12, 0.1)}, {0.5, p0}}, toe));
  const InbetweenResult r = Inbetween(s, k);
  EXPECT_TRUE(r.unreachable.empty());
  EXPECT_LE(r.max_error_m, 1 * kMm);
  for (const auto& f : r.frames)
    EXPECT_LT((PointPosition(s, r.motion.poses[f.frame], "ankle", toe) - f.target[0]).norm(),
              1 * kMm);
}

TEST(InbetweenTest, UnreachableKeyIsReportedWithTheRightInterval) {
  const Skeleton s = MakeLeg();
  Keyframes k;
  k.fps = 60;
  k.initial_pose = LegStart(s);
  const Eigen::Vector3d hip = JointPosition(s, k.initial_pose, "hip");  // (0.1, 0.92, 0)
  const double reach = 0.45 + 0.42;                                     // thigh + shank
  const Eigen::Vector3d p0 = JointPosition(s, k.initial_pose, "ankle");
  // Down to 1.0 m straight below the hip at 0.5 s (13 cm out of reach), then back.
  const Eigen::Vector3d far = hip - Eigen::Vector3d(0, 1.0, 0);
  k.effectors.push_back(MakeEffector(s, "ankle", {{0.0, p0}, {0.5, far}, {1.0, p0}}));
  const InbetweenResult r = Inbetween(s, k);
  // Expected: the frames whose target is farther than the stretched leg by > 1 mm (there the
  // leg points straight at the target and the error is the distance beyond its reach).
  const CubicSplinePath path(k.effectors[0].keys);
  int first = -1, last = -1;
  for (int f = 0; f <= 60; ++f) {
    const double beyond = (path.Evaluate(f / 60.0) - hip).norm() - reach;
    ASSERT_GT(std::abs(beyond - kMm), 1e-5) << "frame " << f << " sits on the tolerance";
    if (beyond > kMm) {
      if (first < 0) first = f;
      last = f;
    }
    if (beyond > 0) {
      EXPECT_NEAR(r.frames[f].error_m[0], beyond, 1e-5) << "frame " << f;
    } else {
      EXPECT_LE(r.frames[f].error_m[0], 0.02 * kMm) << "frame " << f;
    }
    EXPECT_TRUE(WithinLimits(s, r.motion.poses[f])) << "frame " << f;
  }
  ASSERT_GT(first, 0);
  ASSERT_EQ(r.unreachable.size(), 1u);
  EXPECT_EQ(r.unreachable[0].effector, 0);
  EXPECT_EQ(r.unreachable[0].first_frame, first);
  EXPECT_EQ(r.unreachable[0].last_frame, last);
  EXPECT_NEAR(r.unreachable[0].max_error_m, 1.0 - reach, 1e-5);
  // At the far key the knee is straight (on its limit) and the reachable frames are on the
  // path again afterwards.
  EXPECT_NEAR(r.motion.poses[30][s.dof_offset(s.Find("knee"))], 0.0, 1e-9);
  EXPECT_LE(r.frames[60].error_m[0], 0.02 * kMm);
  EXPECT_LE(r.max_reachable_error_m, 1 * kMm);
}

TEST(InbetweenTest, HumanFootStepsWhileTheRestStaysStill) {
  const Skeleton s = MakeHumanLegs();
  Keyframes k;
  k.fps = 60;
  k.initial_pose = HumanStart(s);
  // The right foot's toe line at the sole (the toe joint's origin in the ankle frame).
  const Eigen::Vector3d sole(0, -0.07, 0.16);
  const Eigen::Vector3d p0 = PointPosition(s, k.initial_pose, "ankle_r", sole);
  // A step: lift 10 cm while swinging 15 cm forward, set down 30 cm ahead.
  k.effectors.push_back(MakeEffector(s, "ankle_r",
                                     {{0.0, p0},
                                      {0.2, p0 + Eigen::Vector3d(0, 0.10, 0.15)},
                                      {0.4, p0 + Eigen::Vector3d(0, 0.02, 0.30)},
                                      {0.5, p0 + Eigen::Vector3d(0, 0, 0.30)}},
                                     sole));
  const InbetweenResult r = Inbetween(s, k);
  ASSERT_EQ(r.frames.size(), 31u);
  EXPECT_TRUE(r.unreachable.empty());
  EXPECT_LE(r.max_error_m, 1 * kMm);
  const int left = s.dof_offset(s.Find("hip_l")), spine = s.dof_offset(s.Find("spine"));
  for (const auto& q : r.motion.poses) {
    EXPECT_TRUE(WithinLimits(s, q));
    // Not on the right foot's chain: exactly as they were.
    EXPECT_EQ(q.head<6>(), k.initial_pose.head<6>());
    EXPECT_EQ(q.segment<3>(spine), k.initial_pose.segment<3>(spine));
    EXPECT_EQ(q.segment(left, 7), k.initial_pose.segment(left, 7));  // hip 3, knee, ankle 2, toe
    EXPECT_EQ(q[s.num_dofs() - 1], 0.0);  // toe_r: after the effector's segment
  }
}

TEST(InbetweenTest, HumanBothFeetWithAFreeRoot) {
  const Skeleton s = MakeHumanLegs();
  Keyframes k;
  k.fps = 50;
  k.root_free = true;
  k.initial_pose = HumanStart(s);
  const Eigen::Vector3d pl = JointPosition(s, k.initial_pose, "ankle_l");
  const Eigen::Vector3d pr = JointPosition(s, k.initial_pose, "ankle_r");
  // The left foot planted, the right one stepping 40 cm forward: out of the fixed pelvis's
  // reach at the end (knees bent 10°, the legs reach 0.86 m), so the pelvis must move.
  k.effectors.push_back(MakeEffector(s, "ankle_l", {{0.0, pl}, {0.6, pl}}));
  k.effectors.push_back(MakeEffector(s, "ankle_r",
                                     {{0.0, pr},
                                      {0.3, pr + Eigen::Vector3d(0, 0.08, 0.2)},
                                      {0.6, pr + Eigen::Vector3d(0, 0, 0.4)}}));
  const InbetweenResult r = Inbetween(s, k);
  EXPECT_TRUE(r.unreachable.empty());
  EXPECT_LE(r.max_error_m, 1 * kMm);
  EXPECT_EQ(r.reachable_samples, 2 * 31);
  EXPECT_GT((r.motion.poses.back().head<3>() - k.initial_pose.head<3>()).norm(), 0.01);
  // The same keys with the root held: the end of the step is out of reach, and said so.
  k.root_free = false;
  const InbetweenResult held = Inbetween(s, k);
  ASSERT_FALSE(held.unreachable.empty());
  EXPECT_EQ(held.unreachable.back().effector, 1);
  EXPECT_EQ(held.unreachable.back().last_frame, 30);
}

TEST(InbetweenTest, EffectorsHoldTheirEndKeysOutsideTheirKeyedSpans) {
  const Skeleton s = MakeHumanLegs();
  Keyframes k;
  k.fps = 20;
  k.initial_pose = HumanStart(s);
  const Eigen::Vector3d pl = JointPosition(s, k.initial_pose, "ankle_l");
  const Eigen::Vector3d pr = JointPosition(s, k.initial_pose, "ankle_r");
  const Eigen::Vector3d up(0, 0.1, 0);
  // The left foot keyed from 0.2 s to 0.5 s, the right one from 0 to 1 s: 21 frames.
  k.effectors.push_back(MakeEffector(s, "ankle_l", {{0.2, pl}, {0.5, pl + up}}));
  k.effectors.push_back(MakeEffector(s, "ankle_r", {{0.0, pr}, {1.0, pr + up}}));
  const InbetweenResult r = Inbetween(s, k);
  ASSERT_EQ(r.frames.size(), 21u);
  EXPECT_TRUE(r.unreachable.empty());
  for (const auto& f : r.frames) {
    const Eigen::Vector3d left = f.time <= 0.2   ? pl
                                 : f.time >= 0.5 ? Eigen::Vector3d(pl + up)
                                                 : f.target[0];
    EXPECT_LT((f.target[0] - left).norm(), 1e-12) << "frame " << f.frame;
    EXPECT_LT((f.target[1] - (pr + f.time * up)).norm(), 1e-12) << "frame " << f.frame;
    EXPECT_LE(f.error_m[0], 1 * kMm);
    EXPECT_LE(f.error_m[1], 1 * kMm);
  }
}

// ---------------------------------------------------------------------------------------
// The keyframe file.

class KeyframeFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("muybridge_keys_test_" +
            std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path Write(const std::string& text) {
    const fs::path p = dir_ / ("keys" + std::to_string(n_++) + ".json");
    std::ofstream(p) << text;
    return p;
  }
  // The message of the Error ReadKeyframes throws ("" when it does not).
  std::string ErrorOf(const std::string& text) {
    const fs::path p = Write(text);
    try {
      ReadKeyframes(p, s_);
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind(p.string() + ": ", 0), 0u) << m;  // names the file first
      EXPECT_EQ(m.find('\n'), std::string::npos) << m;    // one line
      return m;
    }
    return "";
  }
  Skeleton s_ = MakeLeg();
  fs::path dir_;
  int n_ = 0;
};

constexpr char kGood[] = R"({"schema": "muybridge.keys/1", "fps": 30, "root": "fixed",
  "pose": {"pelvis.ty": 1.0, "knee.angle": 30},
  "effectors": [{"joint": "ankle", "point": [0, -0.05, 0.1],
                 "keys": [{"t": 0, "position": [0.1, 0.2, 0.0]},
                          {"t": 0.5, "position": [0.1, 0.3, 0.1]}]}]})";

TEST_F(KeyframeFileTest, ReadsAGoodFile) {
  const Keyframes k = ReadKeyframes(Write(kGood), s_);
  EXPECT_EQ(k.fps, 30);
  EXPECT_FALSE(k.root_free);
  ASSERT_EQ(k.initial_pose.size(), s_.num_dofs());
  EXPECT_EQ(k.initial_pose[0], 0.0);  // the leg's root offset is 0
  EXPECT_EQ(k.initial_pose[1], 1.0);
  EXPECT_NEAR(k.initial_pose[s_.dof_offset(s_.Find("knee"))], Deg(30), 1e-15);
  ASSERT_EQ(k.effectors.size(), 1u);
  EXPECT_EQ(k.effectors[0].joint_index, s_.Find("ankle"));
  EXPECT_EQ(k.effectors[0].point_in_link, Eigen::Vector3d(0, -0.05, 0.1));
  ASSERT_EQ(k.effectors[0].keys.size(), 2u);
  EXPECT_EQ(k.effectors[0].keys[1].t, 0.5);
  EXPECT_EQ(k.effectors[0].keys[1].position, Eigen::Vector3d(0.1, 0.3, 0.1));
  EXPECT_EQ(k.EffectorLabel(0), "ankle+[0, -0.05, 0.1]");
}

TEST_F(KeyframeFileTest, BadFilesAreOneLineErrorsNamingTheProblem) {
  const std::string keys2 =
      R"("keys": [{"t": 0, "position": [0, 0, 0]}, {"t": 1, "position": [0, 0, 0]}])";
  auto with_effector = [&](const std::string& eff) {
    return std::string(R"({"schema": "muybridge.keys/1", "effectors": [)") + eff + "]}";
  };
  EXPECT_NE(ErrorOf("{ not json").find("malformed JSON"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"effectors": []})").find("missing key 'schema'"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"schema": "muybridge.keys/2"})").find("is not \"muybridge.keys/1\""),
            std::string::npos);
  EXPECT_NE(ErrorOf(R"({"schema": "muybridge.keys/1", "effectors": []})").find("non-empty"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf(with_effector(R"({"joint": "elbow", )" + keys2 + "}")).find("unknown joint 'elbow'"),
      std::string::npos);
  EXPECT_NE(
      ErrorOf(with_effector(R"({"joint": "ankle", "keys": [{"t": 0, "position": [0, 0, 0]}]})"))
          .find("at least 2 keys"),
      std::string::npos);
  EXPECT_NE(ErrorOf(with_effector(R"({"joint": "ankle", "keys": [{"t": 0.5, "position": [0, 0, 0]},
                                      {"t": 0.2, "position": [0, 0, 0]}]})"))
                .find("times must increase"),
            std::string::npos);
  EXPECT_NE(ErrorOf(with_effector(R"({"joint": "ankle", "keys": [{"t": 0, "position": [0, 0, 0]},
                                      {"t": 0, "position": [1, 0, 0]}]})"))
                .find("times must increase"),
            std::string::npos);
  EXPECT_NE(ErrorOf(with_effector(R"({"joint": "ankle", "keys": [{"t": 0, "position": [0, "a", 0]},
                                      {"t": 1, "position": [0, 0, 0]}]})"))
                .find("keys[0].position[1] must be a number"),
            std::string::npos);
  EXPECT_NE(ErrorOf(with_effector(R"({"joint": "ankle", "keys": [{"t": 0, "position": [0, 0]},
                                      {"t": 1, "position": [0, 0, 0]}]})"))
                .find("array of 3 numbers"),
            std::string::npos);
  EXPECT_NE(ErrorOf(with_effector(R"({"joint": "ankle", "keys": [{"t": -1, "position": [0, 0, 0]},
                                      {"t": 1, "position": [0, 0, 0]}]})"))
                .find(">= 0"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf(with_effector(R"({"joint": "ankle", "keys": [{"t": 0, "position": [0, 0, 1e999]},
                                      {"t": 1, "position": [0, 0, 0]}]})")),
      "");  // an overflowing number: refused either by the parser or as not finite
  EXPECT_NE(
      ErrorOf(R"({"schema": "muybridge.keys/1", "fps": 0, "effectors": [{"joint": "ankle", )" +
              keys2 + "}]}")
          .find("fps must be > 0"),
      std::string::npos);
  EXPECT_NE(
      ErrorOf(R"({"schema": "muybridge.keys/1", "fps": "60", "effectors": [{"joint": "ankle", )" +
              keys2 + "}]}")
          .find("fps must be a number"),
      std::string::npos);
  EXPECT_NE(
      ErrorOf(
          R"({"schema": "muybridge.keys/1", "root": "loose", "effectors": [{"joint": "ankle", )" +
          keys2 + "}]}")
          .find("root must be"),
      std::string::npos);
  EXPECT_NE(
      ErrorOf(
          R"({"schema": "muybridge.keys/1", "pose": {"hip.q": 1}, "effectors": [{"joint": "ankle", )" +
          keys2 + "}]}")
          .find("unknown DOF 'hip.q'"),
      std::string::npos);
  EXPECT_NE(
      ErrorOf(
          R"({"schema": "muybridge.keys/1", "pose": {"knee.angle": -10}, "effectors": [{"joint": "ankle", )" +
          keys2 + "}]}")
          .find("outside its limits"),
      std::string::npos);
  EXPECT_NE(
      ErrorOf(R"({"schema": "muybridge.keys/1", "efectors": []})").find("unknown key 'efectors'"),
      std::string::npos);
  EXPECT_NE(ErrorOf(with_effector(R"({"joint": "ankle", "weight": 2, )" + keys2 + "}"))
                .find("unknown key 'weight'"),
            std::string::npos);
  // A missing file.
  try {
    ReadKeyframes(dir_ / "absent.json", s_);
    ADD_FAILURE() << "no error for a missing file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("absent.json"), std::string::npos);
  }
}

TEST_F(KeyframeFileTest, EffectorsCsvHasOneRowPerFrameAndEffector) {
  Keyframes k = ReadKeyframes(Write(kGood), s_);
  // Put the keys on the leg's reach: the toe point at the initial pose, then 5 cm higher.
  const Eigen::Vector3d p0 =
      PointPosition(s_, k.initial_pose, "ankle", k.effectors[0].point_in_link);
  k.effectors[0].keys[0].position = p0;
  k.effectors[0].keys[1].position = p0 + Eigen::Vector3d(0, 0.05, 0);
  const InbetweenResult r = Inbetween(s_, k);
  const fs::path csv = dir_ / "effectors.csv";
  WriteEffectorsCsv(csv, k, r, 1e-3);
  const CsvTable t = ReadCsvFile(csv);
  ASSERT_EQ(t.rows.size(), 16u);  // frames 0..15 at 30 fps, one effector
  const int err = t.Column("error_mm", csv), reached = t.Column("reached", csv);
  for (const auto& row : t.rows) {
    EXPECT_LE(ParseDouble(row[err], csv), 1.0);
    EXPECT_EQ(row[reached], "1");
  }
  EXPECT_EQ(t.rows[15][t.Column("frame", csv)], "15");
  EXPECT_EQ(t.rows[15][t.Column("joint", csv)], "ankle");
}

}  // namespace
}  // namespace muybridge::ik
