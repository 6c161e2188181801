// The human scenes (human.h), the perturbed subject of --subject-error (scene_building.h)
// and the BVH-driven human.
#include "../src/human.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>

#include "../src/scene_building.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/synth/synth.h"
#include "ring_views.h"

namespace muybridge::synth {
namespace {

namespace fs = std::filesystem;

// The lowest corner height of a joint's box.
double Lowest(const std::vector<ik::Frame<double>>& frames, const ik::Skeleton& s, int j) {
  double lo = 1e9;
  for (const auto& c : s.joints[j].body.Corners()) lo = std::min(lo, (frames[j] * c).y());
  return lo;
}

TEST(HumanTest, SkeletonHasTheAgreedJointsBoxesAndTags) {
  const ik::Skeleton s = HumanSkeleton("human-walk");
  using T = ik::JointType;
  const std::vector<std::pair<std::string, T>> want = {
      {"pelvis", T::kFree},       {"spine", T::kSocket},      {"chest", T::kSocket},
      {"neck", T::kSocket},       {"head", T::kSaddle},       {"clavicle_l", T::kSaddle},
      {"shoulder_l", T::kSocket}, {"elbow_l", T::kHinge},     {"wrist_l", T::kSaddle},
      {"clavicle_r", T::kSaddle}, {"shoulder_r", T::kSocket}, {"elbow_r", T::kHinge},
      {"wrist_r", T::kSaddle},    {"hip_l", T::kSocket},      {"knee_l", T::kHinge},
      {"ankle_l", T::kSaddle},    {"toe_l", T::kHinge},       {"hip_r", T::kSocket},
      {"knee_r", T::kHinge},      {"ankle_r", T::kSaddle},    {"toe_r", T::kHinge}};
  ASSERT_EQ(s.joints.size(), want.size());
  for (const auto& [name, type] : want) {
    const int j = s.Find(name);
    ASSERT_GE(j, 0) << name;
    EXPECT_EQ(s.joints[j].type, type) << name;
    EXPECT_FALSE(s.joints[j].body.empty()) << name;
    // Cardan orders only (no repeated axis: not singular at the rest pose).
    const std::string& o = s.joints[j].order;
    if (type != T::kHinge) {
      EXPECT_EQ(std::set<char>(o.begin(), o.end()).size(), o.size()) << name;
    }
  }
  EXPECT_NO_THROW(s.Validate("test"));
  // Knee and elbow bend 0..150°.
  for (const char* n : {"knee_l", "knee_r", "elbow_l", "elbow_r"}) {
    EXPECT_NEAR(s.joints[s.Find(n)].limits[0].lower, 0, 1e-12) << n;
    EXPECT_NEAR(s.joints[s.Find(n)].limits[0].upper, 150 * kDeg, 1e-12) << n;
  }
  // Tags: ids 0.. in order, on every segment, 6-13 cm (at least 7 cm off hands and toes).
  std::map<int, int> per_segment;
  for (size_t i = 0; i < s.markers.size(); ++i) {
    const ik::Marker& m = s.markers[i];
    EXPECT_EQ(m.tag_id, static_cast<int>(i));
    EXPECT_GE(m.size, 0.06);
    EXPECT_LE(m.size, 0.13);
    ++per_segment[m.segment];
  }
  for (size_t j = 0; j < s.joints.size(); ++j) EXPECT_GE(per_segment[j], 1) << s.joints[j].name;
  // An adult's height standing (rest pose, soles on the ground): 1.70-1.80 m.
  Eigen::Vector3d lo, hi;
  BodyExtent(s, {Eigen::VectorXd::Zero(s.num_dofs())}, &lo, &hi);
  EXPECT_GT(hi.y() - lo.y(), 1.70);
  EXPECT_LT(hi.y() - lo.y(), 1.80);
  // Symmetric: the right side mirrors the left.
  EXPECT_TRUE(s.joints[s.Find("hip_r")].offset.isApprox(
      s.joints[s.Find("hip_l")].offset.cwiseProduct(Eigen::Vector3d(-1, 1, 1))));
}

struct GaitStats {
  bool double_support = false;  // a 60 fps frame with both feet down
  bool flight = false;          // a 60 fps frame with neither
  double lowest = 1e9;          // lowest body corner over the samples
  double max_drift = 0;         // of a body corner of the feet while it stays on the ground
  std::vector<int> touchdowns;  // feet (0 left, 1 right) in touchdown order
  double worst_limit = 0;       // radians outside a limit (0: all within)
};

GaitStats Measure(const Scene& scene, double duration) {
  const ik::Skeleton& s = scene.subject;
  GaitStats st;
  const int feet[2] = {s.Find("ankle_l"), s.Find("ankle_r")};
  // 60 fps: contacts and limits.
  int prev[2] = {-1, -1};
  for (int f = 0; f <= static_cast<int>(duration * 60); ++f) {
    const Eigen::VectorXd q = scene.pose_at(f / 60.0);
    const auto frames = ik::ComputeWorldFrames(s, q);
    int down[2];
    for (int k = 0; k < 2; ++k) {
      down[k] = Lowest(frames, s, feet[k]) <= scene.contact_height_m;
      if (prev[k] == 0 && down[k] == 1) st.touchdowns.push_back(k);
      prev[k] = down[k];
    }
    if (down[0] && down[1]) st.double_support = true;
    if (!down[0] && !down[1]) st.flight = true;
    for (size_t j = 0; j < s.joints.size(); ++j) {
      const auto& lim = s.joints[j].limits;
      for (size_t d = 0; d < lim.size(); ++d) {
        const double v = q[s.dof_offset(static_cast<int>(j)) + static_cast<int>(d)];
        st.worst_limit = std::max({st.worst_limit, lim[d].lower - v, v - lim[d].upper});
      }
    }
  }
  // 480 Hz: ground penetration and sliding. A corner of a foot or toe box within 2 mm of
  // the ground must not move horizontally by more than the drift it is allowed.
  std::map<std::pair<int, int>, Eigen::Vector3d> since;  // (joint, corner) -> first on-ground
  for (int i = 0; i <= static_cast<int>(duration * 480); ++i) {
    const auto frames = ik::ComputeWorldFrames(s, scene.pose_at(i / 480.0));
    for (size_t j = 0; j < s.joints.size(); ++j)
      for (const auto& c : s.joints[j].body.Corners())
        st.lowest = std::min(st.lowest, (frames[j] * c).y());
    for (const char* n : {"ankle_l", "ankle_r", "toe_l", "toe_r"}) {
      const int j = s.Find(n);
      const auto corners = s.joints[j].body.Corners();
      for (int c = 0; c < 8; ++c) {
        const Eigen::Vector3d p = frames[j] * corners[c];
        const auto key = std::make_pair(j, c);
        if (p.y() > 0.002) {
          since.erase(key);
          continue;
        }
        auto it = since.emplace(key, p).first;
        st.max_drift = std::max(
            st.max_drift, Eigen::Vector2d(p.x() - it->second.x(), p.z() - it->second.z()).norm());
      }
    }
  }
  return st;
}

class HumanGaitTest : public ::testing::TestWithParam<HumanGait> {};

TEST_P(HumanGaitTest, TravellingGaitIsPlausible) {
  const HumanGait gait = GetParam();
  const HumanGaitInfo info = GaitInfo(gait);
  const Scene scene = MakeHumanScene(gait, /*travel=*/true);
  const GaitStats st = Measure(scene, 2 * info.period_s);
  EXPECT_LE(st.worst_limit, 1e-9);  // every DOF within its limits
  EXPECT_GE(st.lowest, -0.002);     // nothing more than 2 mm below the ground
  EXPECT_LT(st.max_drift, 0.005);   // stance feet do not slide (5 mm)
  if (gait == HumanGait::kWalk) {
    EXPECT_TRUE(st.double_support);
    EXPECT_FALSE(st.flight);
  } else {
    EXPECT_TRUE(st.flight);
    EXPECT_FALSE(st.double_support);
  }
  // Left and right alternate: at least three touchdowns in two strides, never the same
  // foot twice in a row.
  ASSERT_GE(st.touchdowns.size(), 3u);
  for (size_t i = 1; i < st.touchdowns.size(); ++i)
    EXPECT_NE(st.touchdowns[i], st.touchdowns[i - 1]) << i;
  // The pelvis advances at the gait's speed.
  const double dz = scene.pose_at(info.period_s)[2] - scene.pose_at(0)[2];
  EXPECT_NEAR(dz / info.period_s, info.speed, 1e-9);
}

TEST_P(HumanGaitTest, InPlaceGaitRepeatsAndStaysFramed) {
  const HumanGait gait = GetParam();
  const Scene scene = MakeHumanScene(gait, /*travel=*/false);
  ASSERT_GT(scene.period_s, 0.5);
  for (double t : {0.0, 0.13, 0.41})
    EXPECT_LT((scene.pose_at(t) - scene.pose_at(t + scene.period_s)).cwiseAbs().maxCoeff(), 1e-9);
  const GaitStats st = Measure(scene, scene.period_s);
  EXPECT_LE(st.worst_limit, 1e-9);
  EXPECT_GE(st.lowest, -0.002);
  // The ring stands a few metres off: a volume of about a person.
  EXPECT_GT(scene.volume_radius, 0.7);
  EXPECT_LT(scene.volume_radius, 1.3);
  EXPECT_EQ(scene.feet, (std::vector<std::string>{"ankle_l", "ankle_r"}));
}

INSTANTIATE_TEST_SUITE_P(Gaits, HumanGaitTest, ::testing::Values(HumanGait::kWalk, HumanGait::kRun),
                         [](const auto& info) {
                           return info.param == HumanGait::kWalk ? "Walk" : "Run";
                         });

TEST(HumanTest, MakeSceneKnowsTheHumans) {
  const auto names = AvailableScenes();
  EXPECT_NE(std::find(names.begin(), names.end(), "human-walk"), names.end());
  EXPECT_NE(std::find(names.begin(), names.end(), "human-run"), names.end());
  EXPECT_EQ(MakeScene("human-run").subject.name, "human-run");
  SceneOptions travel;
  travel.travel = true;
  EXPECT_EQ(MakeScene("human-walk", travel).period_s, 0);
}

// ---- Marker layout ------------------------------------------------------------------

// Per segment, the fraction of frames in which at least two cameras of an 8-camera ring
// (1280 x 720) see one of its tags well enough to detect it: visible (DESIGN.md §4) with a
// black square of at least 18 px and within 70° of face-on (the sizes and angles where the
// detector finds nearly every view; tracking/bench/classify_misses.py on the horse ring).
std::map<std::string, double> TwoCameraFractions(const Scene& scene, double duration, int frames) {
  const ik::Skeleton& s = scene.subject;
  const std::vector<int> good = FramesSeenByTwoCameras(
      scene, MakeRig("ring", 8, 1280, 720, scene, 0), duration, frames,
      [](const TagView& t) { return t.visible && t.min_edge_px >= 18 && t.view_angle_deg <= 70; });
  std::map<std::string, double> out;
  for (size_t j = 0; j < good.size(); ++j)
    out[s.joints[j].name] = static_cast<double>(good[j]) / frames;
  return out;
}

// The clavicles included: their pads stand proud of the chest's front and back (inside the
// chest box, as they were, no camera saw their tags, and subject calibration traded their
// angles against the chest's length: 8° at the clavicle and shoulder).
void ExpectEverySegmentSeen(const Scene& scene, double duration, double least,
                            const std::string& what) {
  const auto fractions = TwoCameraFractions(scene, duration, 8);
  std::string table;
  for (const auto& [name, f] : fractions) table += " " + name + " " + std::to_string(f);
  for (const auto& [name, f] : fractions) EXPECT_GE(f, least) << what << " " << name << table;
  std::cout << what << ":" << table << "\n";
}

// Every segment, hands, toes and neck included, shows a detectable tag to two cameras of
// the ring in most frames: 80 % of 8 frames over a stride for the closed-form gaits (the
// layout before this test: toes and neck in none, hands in about 60 %).
TEST(HumanLayoutTest, RingSeesEverySegmentWithTwoCameras) {
  for (HumanGait gait : {HumanGait::kWalk, HumanGait::kRun}) {
    const Scene scene = MakeHumanScene(gait, /*travel=*/false);
    ExpectEverySegmentSeen(scene, scene.period_s, 0.8,
                           gait == HumanGait::kWalk ? "human-walk" : "human-run");
  }
}

// The clavicle pads stay proud of the chest for a subject 10 % off the template (the chest
// larger, the pads smaller), as `synth --subject-error 10` renders it (seed 0).
TEST(HumanLayoutTest, RingSeesTheClaviclesOfASubjectTenPercentOff) {
  Scene scene = MakeHumanScene(HumanGait::kWalk, /*travel=*/false);
  scene.subject = PerturbSubject(scene.subject, 10, 0);
  const auto fractions = TwoCameraFractions(scene, scene.period_s, 8);
  for (const char* name : {"clavicle_l", "clavicle_r", "neck"})
    EXPECT_GE(fractions.at(name), 0.8) << name;
}

// ---- --subject-error -----------------------------------------------------------------

TEST(PerturbSubjectTest, ZeroIsTheSameSubject) {
  const ik::Skeleton s = HumanSkeleton("human-walk");
  const ik::Skeleton p = PerturbSubject(s, 0, 7);
  ASSERT_EQ(p.joints.size(), s.joints.size());
  for (size_t j = 0; j < s.joints.size(); ++j) {
    EXPECT_EQ(p.joints[j].offset, s.joints[j].offset);
    EXPECT_EQ(p.joints[j].body.size, s.joints[j].body.size);
  }
  for (size_t i = 0; i < s.markers.size(); ++i)
    EXPECT_EQ(p.markers[i].position, s.markers[i].position);
  EXPECT_THROW(PerturbSubject(s, 100, 0), Error);
  EXPECT_THROW(PerturbSubject(s, -1, 0), Error);
}

TEST(PerturbSubjectTest, TenPercentStaysWithinTenPercentAndValid) {
  for (const char* scene : {"human-walk", "leg", "horse-gallop"}) {
    const ik::Skeleton s = MakeScene(scene).subject;
    const ik::Skeleton p = PerturbSubject(s, 10, 3);
    EXPECT_NO_THROW(p.Validate("test")) << scene;
    double most = 0;
    std::map<int, double> factor;  // per parent segment
    for (size_t j = 1; j < s.joints.size(); ++j) {
      const double a = s.joints[j].offset.norm();
      if (a < 1e-9) continue;
      const double r = p.joints[j].offset.norm() / a;
      EXPECT_GE(r, 0.9 - 1e-12) << scene << " " << s.joints[j].name;
      EXPECT_LE(r, 1.1 + 1e-12) << scene << " " << s.joints[j].name;
      // The offset is scaled, not turned.
      EXPECT_NEAR(p.joints[j].offset.normalized().dot(s.joints[j].offset.normalized()), 1, 1e-12);
      most = std::max(most, std::abs(r - 1));
    }
    EXPECT_GT(most, 0.01) << scene;  // it did change something
    // Markers: scaled with their segment, then moved by at most 10 % of its size.
    for (size_t i = 0; i < s.markers.size(); ++i) {
      const ik::Marker& a = s.markers[i];
      const ik::Marker& b = p.markers[i];
      const double f = p.joints[a.segment].body.size.x() / s.joints[a.segment].body.size.x();
      const double size = s.joints[a.segment].body.size.maxCoeff();
      EXPECT_LE((b.position - f * a.position).norm(), 0.1 * size + 1e-12) << scene << " tag " << i;
      // In the tag's plane: the tag stays on its face.
      EXPECT_NEAR((b.position - f * a.position).dot(a.rotation * Eigen::Vector3d::UnitZ()), 0,
                  1e-12);
      EXPECT_TRUE(b.rotation.isApprox(a.rotation));
      EXPECT_EQ(b.size, a.size);
    }
  }
  // Mirror pairs share a factor; the same seed gives the same subject, another seed not.
  const ik::Skeleton s = HumanSkeleton("human-walk");
  const ik::Skeleton p = PerturbSubject(s, 10, 3);
  const double kl =
      p.joints[s.Find("knee_l")].offset.norm() / s.joints[s.Find("knee_l")].offset.norm();
  const double kr =
      p.joints[s.Find("knee_r")].offset.norm() / s.joints[s.Find("knee_r")].offset.norm();
  EXPECT_NEAR(kl, kr, 1e-12);
  EXPECT_EQ(PerturbSubject(s, 10, 3).joints[5].offset, p.joints[5].offset);
  EXPECT_NE(PerturbSubject(s, 10, 4).joints[5].offset, p.joints[5].offset);
}

// The lowest world height of joint j's box in `pose`.
double Sole(const ik::Skeleton& s, const Eigen::VectorXd& pose, int j) {
  return LowestBoxCorner(s.joints[j].body, ik::ComputeWorldFrames(s, pose)[j]);
}

// A subject 10 % off the template, posed by AdaptMotionToSubject, keeps each planted foot's
// sole within 2 mm of the template's and its root where the template's is, over a stride;
// posed with the template's DOFs (the rendering before it) its soles were 2-6 cm off.
TEST(PerturbSubjectTest, AdaptedMotionKeepsTheFeetOnTheGround) {
  for (const char* name : {"horse-gallop", "human-walk"}) {
    const Scene scene = MakeScene(name);
    const ik::Skeleton p = PerturbSubject(scene.subject, 10, 0);
    const auto adapted = AdaptMotionToSubject(scene.subject, p, scene.feet, scene.pose_at);
    double worst_adapted = 0, worst_unadapted = 0;
    for (int i = 0; i < 12; ++i) {
      const double t = scene.period_s * i / 12;
      const Eigen::VectorXd a = scene.pose_at(t), b = adapted(t);
      EXPECT_LT((a.head<3>() - b.head<3>()).norm(), 1e-3) << name << " t " << t;
      for (const std::string& foot : scene.feet) {
        const int j = p.Find(foot);
        const double truth = Sole(scene.subject, a, j);
        if (truth > scene.contact_height_m) continue;  // stance only: swing feet may not reach
        worst_adapted = std::max(worst_adapted, std::abs(Sole(p, b, j) - truth));
        worst_unadapted = std::max(worst_unadapted, std::abs(Sole(p, a, j) - truth));
      }
    }
    std::cout << name << ": worst planted sole " << worst_adapted * 1000 << " mm adapted, "
              << worst_unadapted * 1000 << " mm unadapted\n";
    EXPECT_LT(worst_adapted, 0.002) << name;
    EXPECT_GT(worst_unadapted, 0.02) << name;  // the test would see the sinking
    // Deterministic: the same time gives the same pose.
    EXPECT_EQ(adapted(0.1), adapted(0.1)) << name;
  }
}

// ---- --bvh ---------------------------------------------------------------------------

fs::path BvhClip() {
#ifdef MUYBRIDGE_SHARED_DATA_DIR
  return fs::path(MUYBRIDGE_SHARED_DATA_DIR) / "bvh" / "cmu_131_01.bvh";
#else
  return {};
#endif
}

TEST(HumanBvhTest, CmuClipDrivesTheHuman) {
  const fs::path clip = BvhClip();
  if (clip.empty() || !fs::exists(clip)) GTEST_SKIP() << "no CMU clip at " << clip;
  const Scene scene = MakeScene("human-walk", clip);
  const ik::Skeleton& s = scene.subject;
  EXPECT_EQ(s.joints.size(), 21u);
  EXPECT_EQ(scene.period_s, 0);  // a recording
  double lowest = 1e9, highest = -1e9, worst_limit = 0;
  for (int f = 0; f < 60; ++f) {
    const Eigen::VectorXd q = scene.pose_at(f / 60.0);
    ASSERT_EQ(q.size(), s.num_dofs());
    ASSERT_TRUE(q.allFinite());
    const auto frames = ik::ComputeWorldFrames(s, q);
    for (size_t j = 0; j < s.joints.size(); ++j) {
      lowest = std::min(lowest, Lowest(frames, s, static_cast<int>(j)));
      highest = std::max(highest, (frames[j] * s.joints[j].body.center).y());
      const auto& lim = s.joints[j].limits;
      for (size_t d = 0; d < lim.size(); ++d) {
        const double v = q[s.dof_offset(static_cast<int>(j)) + static_cast<int>(d)];
        worst_limit = std::max({worst_limit, lim[d].lower - v, v - lim[d].upper});
      }
    }
  }
  EXPECT_LE(worst_limit, 1e-9);  // clamped to the human's limits
  // Standing on the ground (within 3 cm; the clip's feet are not ours), head up high.
  EXPECT_GT(lowest, -0.03);
  EXPECT_LT(lowest, 0.05);
  EXPECT_GT(highest, 1.4);
  EXPECT_THROW(MakeScene("human-walk", fs::path("/nonexistent/clip.bvh")), Error);
}

// The layout on the recorded walk (its first second), whose arms and feet move more freely
// than the closed form's: every segment in 35 % of 8 frames. (Measured: the right toes and
// left foot at 17-18 px, just under the 18 px asked here, in half the frames, which the
// detector still finds; the left hand inside the torso's box in the clip's first 0.2 s.)
TEST(HumanBvhTest, RingSeesEverySegmentOfTheCmuWalk) {
  const fs::path clip = BvhClip();
  if (clip.empty() || !fs::exists(clip)) GTEST_SKIP() << "no CMU clip at " << clip;
  ExpectEverySegmentSeen(MakeScene("human-walk", clip), 1.0, 0.35, "cmu_131_01");
}

// ---- The range-of-motion trial ---------------------------------------------------------

// Per DOF after the root's 6, the share of its limit range that the poses at t = span·i/n,
// i = 0..n, cover (max - min over the range's width); fails the test for a pose outside the
// limits by more than 1e-9 rad.
std::vector<double> CoveredShares(const Scene& scene, double span, int n) {
  const ik::Skeleton& s = scene.subject;
  const int nd = s.num_dofs();
  Eigen::VectorXd lo = Eigen::VectorXd::Constant(nd, 1e9), hi = Eigen::VectorXd::Constant(nd, -1e9);
  std::vector<ik::DofLimit> limits;
  for (const auto& j : s.joints) limits.insert(limits.end(), j.limits.begin(), j.limits.end());
  for (int i = 0; i <= n; ++i) {
    const Eigen::VectorXd q = scene.pose_at(span * i / n);
    for (int d = 6; d < nd; ++d) {
      EXPECT_GE(q[d], limits[d - 3].lower - 1e-9) << s.DofNames()[d] << " at " << span * i / n;
      EXPECT_LE(q[d], limits[d - 3].upper + 1e-9) << s.DofNames()[d] << " at " << span * i / n;
    }
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
    // No socket's middle Euler angle comes within 5° of ±90°, where its chart is singular
    // (human_rom.cc, kMaxFlexion: there subject calibration stalled).
    for (size_t j = 1; j < s.joints.size(); ++j)
      if (s.joints[j].type == ik::JointType::kSocket) {
        EXPECT_LT(std::abs(q[s.dof_offset(static_cast<int>(j)) + 1]), 85 * kDeg + 1e-9)
            << s.joints[j].name << " at " << span * i / n;
      }
  }
  std::vector<double> shares;
  for (int d = 6; d < nd; ++d)
    shares.push_back((hi[d] - lo[d]) / (limits[d - 3].upper - limits[d - 3].lower));
  return shares;
}

// Every DOF of every joint moves through a large share of its limits, within them: over one
// 3 s cycle at least 40 % of its range (most 55-80 %, the neck's side bend and nod 45 % and
// 48 %), and over the first 1.5 s (90 frames at 60 fps: the left leg's window) the same for
// every DOF but the right leg's. A still pose covers 0 %.
TEST(HumanRomTest, EveryDofMovesThroughMostOfItsRangeWithinTheLimits) {
  const Scene scene = MakeScene("human-rom");
  ASSERT_EQ(scene.period_s, 3.0);
  const auto names = scene.subject.DofNames();
  const auto cycle = CoveredShares(scene, 3.0, 600);
  const auto first = CoveredShares(scene, 1.5, 300);
  std::string table;
  for (size_t d = 0; d < cycle.size(); ++d) {
    const std::string& name = names[d + 6];
    table += " " + name + " " + std::to_string(cycle[d]).substr(0, 4) + "/" +
             std::to_string(first[d]).substr(0, 4);
    const double least = 0.40;
    EXPECT_GE(cycle[d], least) << name;
    bool right_leg = false;
    for (const char* j : {"hip_r.", "knee_r.", "ankle_r.", "toe_r."})
      right_leg = right_leg || name.rfind(j, 0) == 0;
    if (!right_leg) {
      EXPECT_GE(first[d], least) << name << " in the first 1.5 s";
    }
  }
  std::cout << "human-rom share of each DOF's range, cycle/first 1.5 s:" << table << "\n";
}

// One foot stays planted while the other leg moves: the standing foot's frame does not move
// (1e-9 m) and its sole stays at 1 mm; the moving foot never goes below the ground, and it
// rises at least 10 cm in its window. The pelvis stays still.
TEST(HumanRomTest, OneFootStaysPlantedWhileTheOtherMovesAboveTheGround) {
  const Scene scene = MakeScene("human-rom");
  const ik::Skeleton& s = scene.subject;
  const int ankle[2] = {s.Find("ankle_l"), s.Find("ankle_r")},
            toe[2] = {s.Find("toe_l"), s.Find("toe_r")};
  const auto rest = ik::ComputeWorldFrames(s, scene.pose_at(0));
  double rise[2] = {0, 0};
  for (int i = 0; i <= 600; ++i) {
    const double t = 3.0 * i / 600;
    const Eigen::VectorXd q = scene.pose_at(t);
    EXPECT_NEAR((q.head(6) - scene.pose_at(0).head(6)).norm(), 0, 1e-12) << t;
    const auto frames = ik::ComputeWorldFrames(s, q);
    const int moving = t < 1.5 ? 0 : 1, standing = 1 - moving;
    const int a = ankle[standing];
    EXPECT_NEAR((frames[a].p - rest[a].p).norm(), 0, 1e-9) << t;
    EXPECT_NEAR(Lowest(frames, s, a), 0.001, 1e-9) << t;
    const double low = std::min(Lowest(frames, s, ankle[moving]), Lowest(frames, s, toe[moving]));
    EXPECT_GE(low, 0.001 - 1e-9) << t;
    rise[moving] = std::max(rise[moving], low - 0.001);
  }
  EXPECT_GE(rise[0], 0.10);
  EXPECT_GE(rise[1], 0.10);
}

// The trial films human-walk's subject: the same skeleton, name included (so that a take of
// each with the same --seed and --subject-error has the same truth/subject.json), and the
// same perturbed subject.
TEST(HumanRomTest, FilmsTheSubjectOfHumanWalk) {
  const fs::path dir = fs::temp_directory_path() / ("human_rom_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const ik::Skeleton walk = MakeScene("human-walk").subject, rom = MakeScene("human-rom").subject;
  ik::WriteSubject(dir / "walk.json", PerturbSubject(walk, 10, 0));
  ik::WriteSubject(dir / "rom.json", PerturbSubject(rom, 10, 0));
  auto slurp = [](const fs::path& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  };
  EXPECT_FALSE(slurp(dir / "walk.json").empty());
  EXPECT_EQ(slurp(dir / "walk.json"), slurp(dir / "rom.json"));
  fs::remove_all(dir);
}

// The ring sees every segment of the trial, arms overhead and legs lifted included, with two
// cameras (tags of 18 px and within 70°, as above) in at least 75 % of 8 frames over the cycle
// (the left ankle and toes 7 of 8, every other segment 8 of 8). The neck's 7 cm tags too: with
// everything moving at once, the head, the chest and the clavicle pads hid them from all but
// one camera in 6 of 8 frames; the trial now moves the neck while the arms rest and the trunk
// is still.
TEST(HumanRomTest, RingSeesEverySegmentWithTwoCameras) {
  const auto fractions = TwoCameraFractions(MakeScene("human-rom"), 3.0, 8);
  std::string table;
  for (const auto& [name, f] : fractions) table += " " + name + " " + std::to_string(f);
  for (const auto& [name, f] : fractions) EXPECT_GE(f, 0.75) << name << table;
  std::cout << "human-rom:" << table << "\n";
}

}  // namespace
}  // namespace muybridge::synth
