// Tests of RetargetMotion: identity and scaled targets, rest-pose alignment (T-pose onto an
// A-pose), maps, contacts and foot planting.
#include "muybridge/retarget/retarget.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "test_skeleton.h"

namespace muybridge::retarget {
namespace {

ik::Skeleton Scaled(ik::Skeleton s, double k) {
  for (auto& j : s.joints) {
    j.offset *= k;
    j.body.center *= k;
    j.body.size *= k;
  }
  return s;
}

JointMap Identity(const ik::Skeleton& s) { return MatchByName(s, s); }

// Onto the same skeleton without planting: the same DOFs (1e-6 rad, 1e-9 m) — including
// the root's yaw that turns 1.28 times round and the hinges.
TEST(Retarget, SameSkeletonReproducesTheMotion) {
  const ik::Skeleton s = testing::TestSkeleton();
  const ik::Motion m = testing::TestMotion(s);
  RetargetOptions options;
  options.plant = false;
  RetargetSummary summary;
  const ik::Motion out = RetargetMotion(s, m, s, Identity(s), options, &summary);
  ASSERT_EQ(out.poses.size(), m.poses.size());
  EXPECT_EQ(out.frames, m.frames);
  EXPECT_EQ(out.fps, m.fps);
  EXPECT_NEAR(summary.root_scale, 1.0, 1e-12);
  double worst = 0;
  for (size_t i = 0; i < m.poses.size(); ++i) {
    EXPECT_LT((out.poses[i].head<3>() - m.poses[i].head<3>()).norm(), 1e-9);
    worst =
        std::max(worst, (out.poses[i].tail(s.num_dofs() - 3) - m.poses[i].tail(s.num_dofs() - 3))
                            .cwiseAbs()
                            .maxCoeff());
  }
  EXPECT_LT(worst, 1e-6);
}

// Onto a copy 1.5 times as large: the same angles, root translation times 1.5.
TEST(Retarget, ScaledCopyKeepsAnglesAndScalesRootMotion) {
  const ik::Skeleton s = testing::TestSkeleton();
  const ik::Skeleton big = Scaled(s, 1.5);
  const ik::Motion m = testing::TestMotion(s);
  RetargetOptions options;
  options.plant = false;
  RetargetSummary summary;
  const ik::Motion out = RetargetMotion(s, m, big, Identity(s), options, &summary);
  EXPECT_NEAR(summary.root_scale, 1.5, 1e-9);
  for (size_t i = 0; i < m.poses.size(); ++i) {
    EXPECT_LT((out.poses[i].head<3>() - 1.5 * m.poses[i].head<3>()).norm(), 1e-9);
    EXPECT_LT((out.poses[i].tail(s.num_dofs() - 3) - m.poses[i].tail(s.num_dofs() - 3))
                  .cwiseAbs()
                  .maxCoeff(),
              1e-6);
  }
  options.in_place = true;
  const ik::Motion still = RetargetMotion(s, m, big, Identity(s), options, &summary);
  for (const auto& q : still.poses) {
    const auto w = ik::ComputeWorldFrames(big, q);
    EXPECT_NEAR(w[0].p.x(), 0, 1e-9);
    EXPECT_NEAR(w[0].p.z(), 0, 1e-9);
  }
}

// An arm held along x at rest (T-pose) drives an arm that hangs 45° down at rest (A-pose),
// with other names and another bone length: the target's bone points where the source's
// does in every frame (1e-9), so the A-pose arm is lifted to the T-pose at rest.
TEST(Retarget, TPoseDrivesAPoseByBoneDirection) {
  auto arm = [](const std::string& prefix, const Eigen::Vector3d& bone) {
    ik::Skeleton s;
    s.name = prefix;
    ik::Joint root;
    root.name = prefix + "root";
    root.type = ik::JointType::kFree;
    root.order = "zxy";
    root.limits.resize(3);
    ik::Joint shoulder = root;
    shoulder.name = prefix + "shoulder";
    shoulder.type = ik::JointType::kSocket;
    shoulder.parent = 0;
    shoulder.offset = {0.2, 0.3, 0};
    ik::Joint hand = shoulder;
    hand.name = prefix + "hand";
    hand.parent = 1;
    hand.offset = bone;
    s.joints = {root, shoulder, hand};
    return s;
  };
  const ik::Skeleton source = arm("s_", {0.3, 0, 0});
  const ik::Skeleton target = arm("t_", 0.5 * Eigen::Vector3d(1, -1, 0).normalized());
  ik::Motion m;
  m.fps = 30;
  for (int f = 0; f < 10; ++f) {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(source.num_dofs());
    q[1] = 1.0;
    q[source.dof_offset(0) + 2] = 0.1 * f;    // root yaw
    q[source.dof_offset(1) + 0] = 0.15 * f;   // shoulder z
    q[source.dof_offset(1) + 1] = -0.05 * f;  // shoulder x
    m.frames.push_back(f);
    m.poses.push_back(q);
  }
  JointMap map;
  map.joints = {{"s_root", "t_root"}, {"s_shoulder", "t_shoulder"}, {"s_hand", "t_hand"}};
  RetargetOptions options;
  const ik::Motion out = RetargetMotion(source, m, target, map, options, nullptr);
  for (size_t i = 0; i < m.poses.size(); ++i) {
    const auto ws = ik::ComputeWorldFrames(source, m.poses[i]);
    const auto wt = ik::ComputeWorldFrames(target, out.poses[i]);
    const Eigen::Vector3d ds = (ws[2].p - ws[1].p).normalized();
    const Eigen::Vector3d dt = (wt[2].p - wt[1].p).normalized();
    EXPECT_LT((ds - dt).norm(), 1e-9) << "frame " << i;
  }
}

TEST(Retarget, MapsNamingMissingJointsAreRejected) {
  const ik::Skeleton s = testing::TestSkeleton();
  JointMap map = Identity(s);
  map.joints["wing"] = "knee";
  map.joints["hip"] = "tail";
  try {
    map.Validate(s, s, "horse_to_fox.json");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_EQ(what.rfind("horse_to_fox.json: ", 0), 0u) << what;
    EXPECT_NE(what.find("source joint 'wing'"), std::string::npos) << what;
    EXPECT_NE(what.find("target joint 'tail'"), std::string::npos) << what;
  }
  RetargetOptions options;
  EXPECT_THROW(RetargetMotion(s, testing::TestMotion(s), s, map, options, nullptr), Error);
  options.contact_speed = -1;
  std::string error;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_FALSE(error.empty());
}

// A leg whose ankle stands still on (0.1, 0, 0) for frames 0-19 while the hip moves over
// it (knee bent 0.4 rad), then swings forward: a 20-frame contact.
struct PlantedLeg {
  ik::Skeleton s;
  ik::Motion m;
};

PlantedLeg MakePlantedLeg() {
  PlantedLeg out;
  ik::Skeleton& s = out.s;
  s.name = "leg";
  ik::Joint pelvis;
  pelvis.name = "pelvis";
  pelvis.type = ik::JointType::kFree;
  pelvis.order = "zxy";
  pelvis.limits.resize(3);
  ik::Joint hip = pelvis;
  hip.name = "hip";
  hip.type = ik::JointType::kSocket;
  hip.parent = 0;
  hip.offset = {0.1, 0, 0};
  ik::Joint knee;
  knee.name = "knee";
  knee.type = ik::JointType::kHinge;
  knee.parent = 1;
  knee.offset = {0, -0.4, 0};
  knee.limits = {ik::DofLimit{0, 2.5}};
  ik::Joint ankle = knee;
  ankle.name = "ankle";
  ankle.parent = 2;
  ankle.limits = {ik::DofLimit{-1, 1}};
  s.joints = {pelvis, hip, knee, ankle};
  ik::Motion& m = out.m;
  m.fps = 30;
  const double knee_angle = 0.4;
  for (int f = 0; f < 30; ++f) {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
    const double z = -0.2 + 0.02 * f;
    q[s.dof_offset(2)] = knee_angle;
    if (f < 20) {
      // Hip-to-ankle distance with the knee bent, and the hip angle that keeps the ankle at
      // (0.1, 0, 0): the ankle is the hip + Rx(θ)·(thigh + Rx(knee)·shank).
      const Eigen::Vector3d leg =
          Eigen::Vector3d(0, -0.4, 0) +
          Eigen::AngleAxisd(knee_angle, Eigen::Vector3d::UnitX()) * Eigen::Vector3d(0, -0.4, 0);
      const double length = leg.norm();
      const double rest_angle = std::atan2(leg.z(), -leg.y());  // leg's angle at θ = 0
      const double theta = std::asin(z / length) + rest_angle;
      const Eigen::Vector3d a = Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitX()) * leg;
      // The ankle exactly on (0.1, 0, 0): the hip is at pelvis + (0.1, 0, 0).
      q[0] = 0;
      q[1] = -a.y();
      q[2] = -a.z();
      q[s.dof_offset(1) + 1] = theta;  // hip x
    } else {
      q[1] = 0.78;
      q[2] = z;
      q[s.dof_offset(1) + 1] = -0.5 + 0.05 * (f - 20);
      q[s.dof_offset(2)] = 1.0;
    }
    m.frames.push_back(f);
    m.poses.push_back(q);
  }
  return out;
}

// A leg whose foot stays on the ground while the pelvis passes over it (frames 0-19), then
// swings. Retargeted with a deliberately wrong root scale (1.3) the foot skates; planting
// holds it (skate < 1 mm) and moves only the leg.
TEST(Retarget, PlantingRemovesFootSkate) {
  const PlantedLeg leg = MakePlantedLeg();
  const ik::Skeleton& s = leg.s;
  const ik::Motion& m = leg.m;
  JointMap map = MatchByName(s, s);
  map.feet = {{"ankle", "ankle"}};
  RetargetOptions options;
  options.root_scale = 1.3;
  options.plant = false;
  RetargetSummary loose;
  const ik::Motion skating = RetargetMotion(s, m, s, map, options, &loose);
  EXPECT_EQ(loose.contact_intervals, 1);
  EXPECT_GE(loose.contact_frames, 18);
  EXPECT_GT(loose.foot_skate_mm, 10);
  options.plant = true;
  RetargetSummary planted;
  const ik::Motion out = RetargetMotion(s, m, s, map, options, &planted);
  EXPECT_LT(planted.foot_skate_mm, 1.0);
  EXPECT_NEAR(planted.foot_skate_unplanted_mm, loose.foot_skate_mm, 1e-9);
  EXPECT_EQ(planted.joint_limit_violations.value_or(-1), 0);
  for (size_t i = 0; i < out.poses.size(); ++i)
    EXPECT_LT((out.poses[i].head<6>() - skating.poses[i].head<6>()).norm(), 1e-12);

  // The same motion on a treadmill (the ground, and the planted foot, moving at -1 m/s in
  // z): it is taken into the ground's frame, so the contact is still found and planted.
  ik::Motion treadmill = m;
  for (size_t i = 0; i < treadmill.poses.size(); ++i) treadmill.poses[i][2] -= i / m.fps;
  RetargetSummary moving;
  RetargetMotion(s, treadmill, s, map, options, &moving);
  EXPECT_NEAR(moving.source_ground_velocity.z(), -1.0, 1e-6);
  EXPECT_EQ(moving.contact_intervals, 1);
  EXPECT_LT(moving.foot_skate_mm, 1.0);
}

// A target whose planted joint is a toe 8 cm below and 10 cm ahead of the ankle the source
// plants (a fox's paw for a horse's fetlock): mapped bone for bone, the toe stands off the
// ground during the contact. Ground alignment shifts the root once so that the toe is at
// its rest height (0: the lowest joint of the rest pose) on average over the contact,
// within 1 mm, without planting; planting then holds it there in every contact frame
// (1 mm).
TEST(Retarget, GroundAlignmentSetsATargetOnItsFeet) {
  const PlantedLeg leg = MakePlantedLeg();
  ik::Skeleton target = leg.s;
  ik::Joint toe;
  toe.name = "toe";
  toe.type = ik::JointType::kHinge;
  toe.parent = 3;
  toe.offset = {0, -0.08, 0.1};
  toe.limits = {ik::DofLimit{-1, 1}};
  target.joints.push_back(toe);
  JointMap map = MatchByName(leg.s, target);
  map.feet = {{"ankle", "toe"}};
  const int toe_index = target.Find("toe");
  RetargetOptions options;
  const auto contacts = DetectContacts(leg.s, leg.m, leg.s.Find("ankle"), options);
  ASSERT_EQ(contacts.size(), 1u);
  ASSERT_GE(contacts[0].second - contacts[0].first, 15);

  // Mean and largest |height| of the toe over the contact's frames.
  auto toe_heights = [&](const ik::Motion& out) {
    double sum = 0, worst = 0;
    for (int i = contacts[0].first; i <= contacts[0].second; ++i) {
      const double y = ik::ComputeWorldFrames(target, out.poses[i])[toe_index].p.y();
      sum += y;
      worst = std::max(worst, std::abs(y));
    }
    return std::make_pair(sum / (contacts[0].second - contacts[0].first + 1), worst);
  };
  options.plant = false;
  options.align_ground = false;
  RetargetSummary off_summary;
  const auto off = toe_heights(RetargetMotion(leg.s, leg.m, target, map, options, &off_summary));
  EXPECT_GT(std::abs(off.first), 0.02);  // 2 cm or more off the ground
  EXPECT_EQ(off_summary.ground_offset_m, 0);

  options.align_ground = true;
  RetargetSummary aligned_summary;
  const auto aligned =
      toe_heights(RetargetMotion(leg.s, leg.m, target, map, options, &aligned_summary));
  EXPECT_NEAR(aligned.first, 0, 1e-3);
  EXPECT_NEAR(aligned_summary.ground_offset_m, -off.first, 1e-9);

  options.plant = true;
  RetargetSummary planted_summary;
  const auto planted =
      toe_heights(RetargetMotion(leg.s, leg.m, target, map, options, &planted_summary));
  EXPECT_LT(planted.second, 1e-3);
  EXPECT_LT(planted_summary.foot_skate_mm, 1.0);
}

// The planted ankle of the leg above tilts with the shank as the hip passes over it (about
// ±15°). Planting turns it level during the contact (its up direction within 1° of world
// up), and keeps a sole point 5 cm below and 12 cm ahead of the ankle (a paw's toes, the
// rest pose's lowest point: target_ground_y) above the ground in every frame (1 mm);
// without levelling and soles the ankle tilts more than 5° and the toes dig in.
TEST(Retarget, PlantedFeetStandLevelAndAboveTheGround) {
  const PlantedLeg leg = MakePlantedLeg();
  JointMap map = MatchByName(leg.s, leg.s);
  map.feet = {{"ankle", "ankle"}};
  const int ankle = leg.s.Find("ankle");
  const Eigen::Vector3d toes(0, -0.05, 0.12);
  const auto contacts = DetectContacts(leg.s, leg.m, ankle, RetargetOptions{});
  ASSERT_EQ(contacts.size(), 1u);
  // Largest tilt of the ankle over the contact (degrees) and lowest toe height (metres).
  auto measure = [&](const ik::Motion& out) {
    double tilt = 0, lowest = 1e300;
    for (size_t i = 0; i < out.poses.size(); ++i) {
      const ik::Frame<double> f = ik::ComputeWorldFrames(leg.s, out.poses[i])[ankle];
      lowest = std::min(lowest, (f.p + f.R * toes).y());
      if (static_cast<int>(i) >= contacts[0].first && static_cast<int>(i) <= contacts[0].second)
        tilt =
            std::max(tilt, std::acos(std::clamp((f.R * Eigen::Vector3d::UnitY()).y(), -1.0, 1.0)) *
                               180 / M_PI);
    }
    return std::make_pair(tilt, lowest);
  };
  RetargetOptions options;
  // The rest pose (every DOF zero, the ankle 0.8 m below the pelvis, unrotated) stands on
  // its toes.
  options.target_ground_y =
      ik::ComputeWorldFrames(leg.s, Eigen::VectorXd::Zero(leg.s.num_dofs()))[ankle].p.y() +
      toes.y();
  options.level_weight = 0;
  const auto loose = measure(RetargetMotion(leg.s, leg.m, leg.s, map, options, nullptr));
  EXPECT_GT(loose.first, 5.0);
  EXPECT_LT(loose.second, -0.01);

  options.level_weight = RetargetOptions{}.level_weight;
  options.target_soles.assign(leg.s.joints.size(), {});
  options.target_soles[ankle] = {toes};
  RetargetSummary summary;
  const auto level = measure(RetargetMotion(leg.s, leg.m, leg.s, map, options, &summary));
  EXPECT_LT(level.first, 1.0);
  EXPECT_GT(level.second, -1e-3);
  EXPECT_LT(summary.foot_skate_mm, 1.0);
  EXPECT_EQ(summary.joint_limit_violations.value_or(-1), 0);
}

// Resampled from 30 to 60 fps onto the same skeleton: every second output frame is a
// source frame (1e-6 rad), the others lie between their neighbours.
TEST(Retarget, ResamplingKeepsTheSourceFrames) {
  const ik::Skeleton s = testing::TestSkeleton();
  ik::Motion m = testing::TestMotion(s);
  RetargetOptions options;
  options.plant = false;
  options.fps = 60;
  const ik::Motion out = RetargetMotion(s, m, s, Identity(s), options, nullptr);
  EXPECT_EQ(out.fps, 60);
  EXPECT_EQ(out.frames.front(), 0);
  EXPECT_EQ(out.frames.back(), 62);
  for (size_t k = 0; k < m.frames.size(); ++k) {
    const int i = out.IndexOf(2 * m.frames[k]);
    ASSERT_GE(i, 0);
    EXPECT_LT((out.poses[i] - m.poses[k]).cwiseAbs().maxCoeff(), 1e-6) << m.frames[k];
  }
}

}  // namespace
}  // namespace muybridge::retarget
