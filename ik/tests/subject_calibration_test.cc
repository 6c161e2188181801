// Subject calibration (subject_calibration.h) on the leg fixture: a true subject whose
// segments are 5-10 % off the template and whose tags sit a few mm (and degrees) away from
// the template's, observed in varied poses with 1 mm noise.
#include "muybridge/ik/subject_calibration.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <iostream>
#include <random>

#include "leg_fixture.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/solver.h"
#include "solver_internal.h"

namespace muybridge::ik {
namespace {

using testing::Deg;
using testing::MakeLeg;
using testing::RandomPose;
using testing::Synthesize;

struct Take {
  std::vector<FrameObservations> frames;
  std::vector<Eigen::VectorXd> truth;
};

// `frames` random poses of `truth_subject`, every corner observed with sigma_m noise.
Take MakeTake(const Skeleton& truth_subject, int frames, double sigma_m, unsigned seed) {
  std::mt19937 rng(seed);
  Take t;
  for (int f = 0; f < frames; ++f) {
    const Eigen::VectorXd q = RandomPose(truth_subject, &rng, Deg(10));
    FrameObservations obs = Synthesize(truth_subject, q, f);
    testing::AddNoise(&obs, sigma_m, &rng);
    t.frames.push_back(obs);
    t.truth.push_back(q);
  }
  return t;
}

// The template's per-frame marker solve: the calibration's warm start, as in the pipeline.
std::vector<Eigen::VectorXd> TemplatePoses(const Skeleton& templ, const Take& take) {
  IkOptions o;
  auto solver = MakeCeresSolver(templ, o);
  std::vector<Eigen::VectorXd> poses;
  for (const auto& f : take.frames) {
    const FrameResult r = solver->Solve(f, InitialPose(templ, f), Eigen::VectorXd());
    poses.push_back(r.flagged ? Eigen::VectorXd() : r.pose);
  }
  return poses;
}

// The true subject: the template with the hip, knee and ankle offsets scaled (lengths off
// by 5-10 %) and every tag moved by up to 6 mm per axis and turned by up to ~3°.
Skeleton Perturb(const Skeleton& templ, unsigned seed) {
  Skeleton s = templ;
  s.joints[1].offset *= 1.06;  // pelvis -> hip
  s.joints[2].offset *= 1.08;  // thigh
  s.joints[3].offset *= 0.93;  // shank
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  for (auto& m : s.markers) {
    m.position += 0.006 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    m.rotation = (m.rotation * Eigen::AngleAxisd(Deg(3) * u(rng), axis)).normalized();
  }
  return s;
}

double LengthError(const Skeleton& found, const Skeleton& truth, int joint) {
  return std::abs(found.joints[joint].offset.norm() / truth.joints[joint].offset.norm() - 1);
}

TEST(SubjectCalibration, RecoversLengthsAndMarkers) {
  const Skeleton templ = MakeLeg();
  const Skeleton truth = Perturb(templ, 7);
  const Take take = MakeTake(truth, 60, 0.001, 11);
  const auto initial = TemplatePoses(templ, take);
  SubjectCalibrationOptions o;
  o.frames = 30;
  o.estimate_marker_rotation = true;  // the fixture turns its tags (held by default)
  SubjectCalibrationSummary sum;
  const Skeleton found = CalibrateSubject(templ, take.frames, initial, o, &sum);
  EXPECT_EQ(sum.frames_used.size(), 30u);
  EXPECT_LT(sum.final_cost, sum.initial_cost);
  // Thigh and shank: observable from the relative motion of the tags on either side of the
  // knee and the ankle; within 1 % (the template was 8 % and 7 % off).
  EXPECT_LT(LengthError(found, truth, 2), 0.01) << found.joints[2].offset.norm();
  EXPECT_LT(LengthError(found, truth, 3), 0.01) << found.joints[3].offset.norm();
  // The pelvis->hip offset of a one-legged root trades against a common shift of the pelvis
  // tags along it (the root's origin is a gauge, subject_calibration.h): within 3 %.
  EXPECT_LT(LengthError(found, truth, 1), 0.03) << found.joints[1].offset.norm();
  EXPECT_NEAR(sum.length_scale[2], 1.08, 0.011);
  // Thigh and shank decided by the data, with standard deviations under 0.5 % (measured
  // 0.1-0.2 %); the pelvis->hip offset, the gauge above, left to its prior (sigma 1.4 %).
  for (int j = 2; j < 4; ++j) {
    EXPECT_TRUE(sum.length_observable[j]) << "joint " << j;
    EXPECT_GT(sum.length_sigma[j], 0) << "joint " << j;
    EXPECT_LT(sum.length_sigma[j], 0.005) << "joint " << j;
  }
  EXPECT_FALSE(sum.length_observable[1]);
  EXPECT_GT(sum.length_sigma[1], 2 * sum.length_sigma[2]);
  for (int j = 1; j < 4; ++j)  // the figures, for the record
    std::cout << "[ figures  ] " << templ.joints[j].name << ": template "
              << templ.joints[j].offset.norm() << " m, truth " << truth.joints[j].offset.norm()
              << " m, found " << found.joints[j].offset.norm() << " m\n";
  // Markers on the limb segments within 2 mm (moved by up to 10 mm), pelvis tags within 5 mm
  // (the gauge above). Rotations: a rotation of all the tags of the root segment, or of a
  // terminal segment about its joint (the foot about the ankle axis), is absorbed by the pose
  // (subject_calibration.h), so there only the tags' rotations relative to each other are
  // observable; on the thigh and shank each tag's own. Within 1° (turned by up to 3°).
  for (size_t m = 0; m < found.markers.size(); ++m) {
    const Marker &f = found.markers[m], &t = truth.markers[m];
    EXPECT_LT((f.position - t.position).norm(), f.segment == 0 ? 0.005 : 0.002) << "marker " << m;
    if (f.segment == 1 || f.segment == 2) {
      EXPECT_LT(f.rotation.angularDistance(t.rotation), Deg(1)) << "marker " << m;
    }
    for (size_t n = m + 1; n < found.markers.size(); ++n) {
      if (found.markers[n].segment != f.segment) continue;
      EXPECT_LT((f.rotation.inverse() * found.markers[n].rotation)
                    .angularDistance(t.rotation.inverse() * truth.markers[n].rotation),
                Deg(1))
          << "markers " << m << ", " << n;
    }
  }
  // The calibrated subject fits the observations better than the template.
  IkOptions io;
  auto a = MakeCeresSolver(templ, io);
  auto b = MakeCeresSolver(found, io);
  double rms_t = 0, rms_f = 0;
  for (int f = 0; f < 10; ++f) {
    rms_t += a->Solve(take.frames[f], take.truth[f], Eigen::VectorXd()).rms_m;
    rms_f += b->Solve(take.frames[f], take.truth[f], Eigen::VectorXd()).rms_m;
  }
  EXPECT_LT(rms_f, 0.5 * rms_t);
}

// A tag that no two cameras saw (--fit hybrid's rays): with its rays the calibration places
// it on its segment; without them it keeps its template placement.
TEST(SubjectCalibration, PlacesATagThatOnlyOneCameraSaw) {
  const Skeleton templ = MakeLeg();
  const Skeleton truth = Perturb(templ, 7);
  Take take = MakeTake(truth, 60, 0.001, 11);
  int mi = -1;  // the shank tag the perturbation moved farthest
  double moved = 0;
  for (size_t m = 0; m < templ.markers.size(); ++m) {
    const double d = (truth.markers[m].position - templ.markers[m].position).norm();
    if (templ.markers[m].segment == 2 && d > moved) mi = static_cast<int>(m), moved = d;
  }
  ASSERT_GE(mi, 0);
  ASSERT_GT(moved, 0.005);
  // Its corners as rays from one of three cameras in turn, 1 mm noise at the corner.
  const Eigen::Vector3d cameras[3] = {{2.5, 1.0, 0.5}, {-0.5, 1.2, 2.5}, {-2.0, 0.8, -1.5}};
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 0.001);
  Take rays_only = take, dropped = take;
  for (size_t f = 0; f < take.frames.size(); ++f) {
    for (Take* t : {&rays_only, &dropped}) {
      auto& ms = t->frames[f].markers;
      ms.erase(std::remove_if(ms.begin(), ms.end(),
                              [&](const MarkerObservation& o) { return o.marker == mi; }),
               ms.end());
    }
    const auto world = ComputeWorldFrames(truth, take.truth[f]);
    const int cam = static_cast<int>(f % 3);
    for (int c = 0; c < 4; ++c) {
      const Eigen::Vector3d x =
          world[truth.markers[mi].segment] * truth.markers[mi].CornerInSegment(c) +
          Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      RayObservation r;
      r.marker = mi;
      r.corner = c;
      r.camera = cam;
      r.origin_in_world = cameras[cam];
      r.direction_in_world = (x - cameras[cam]).normalized();
      rays_only.frames[f].rays.push_back(r);
    }
  }
  SubjectCalibrationOptions o;
  o.frames = 30;
  SubjectCalibrationSummary sum;
  const auto initial = TemplatePoses(templ, dropped);
  const Skeleton with_rays = CalibrateSubject(templ, rays_only.frames, initial, o, &sum);
  const Skeleton without = CalibrateSubject(templ, dropped.frames, initial, o, &sum);
  const double e_rays = (with_rays.markers[mi].position - truth.markers[mi].position).norm();
  const double e_without = (without.markers[mi].position - truth.markers[mi].position).norm();
  std::cout << "[ figures  ] shank tag " << mi << ": template " << moved * 1000
            << " mm off, calibrated without its rays " << e_without * 1000 << " mm, with "
            << e_rays * 1000 << " mm\n";
  EXPECT_NEAR(e_without, moved, 1e-9);  // not seen: held at the template
  EXPECT_LT(e_rays, 0.002);
  EXPECT_LT(LengthError(with_rays, truth, 3), 0.01);
}

// Views that one camera had of a tag the same way in many frames (a still foot) share their
// corners' errors: they count as one view (repeated_view_deg), so a bias common to them moves
// the tag far less than at full weight.
TEST(SubjectCalibration, CountsRepeatedViewsOnce) {
  const Skeleton templ = MakeLeg();
  const Skeleton truth = Perturb(templ, 7);
  Take take = MakeTake(truth, 30, 0.001, 11);
  int mi = -1;
  for (size_t m = 0; m < templ.markers.size(); ++m)
    if (templ.markers[m].segment == 2) mi = static_cast<int>(m);
  ASSERT_GE(mi, 0);
  // 30 more frames swaying about frame 0's pose (each rotation within 0.5°).
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> sway(-Deg(0.5), Deg(0.5));
  for (int f = 0; f < 30; ++f) {
    Eigen::VectorXd q = take.truth[0];
    for (int k = 3; k < q.size(); ++k) q[k] += sway(rng);
    FrameObservations obs = Synthesize(truth, q, 30 + f);
    testing::AddNoise(&obs, 0.001, &rng);
    take.frames.push_back(obs);
    take.truth.push_back(q);
  }
  // The shank tag: no triangulated corner; one camera sees it in the swaying frames only,
  // its corners drawn 3 % towards its centre (a detector's bias at that view: the tag looks
  // small, so farther away).
  const double shrink = 0.03;
  const Eigen::Vector3d camera(2.5, 1.0, 0.5);
  for (size_t f = 0; f < take.frames.size(); ++f) {
    auto& ms = take.frames[f].markers;
    ms.erase(std::remove_if(ms.begin(), ms.end(),
                            [&](const MarkerObservation& o) { return o.marker == mi; }),
             ms.end());
    if (f < 30) continue;
    const auto world = ComputeWorldFrames(truth, take.truth[f]);
    const Frame<double>& w = world[truth.markers[mi].segment];
    const Eigen::Vector3d centre = w * truth.markers[mi].position;
    for (int c = 0; c < 4; ++c) {
      const Eigen::Vector3d x = w * truth.markers[mi].CornerInSegment(c);
      RayObservation r;
      r.marker = mi;
      r.corner = c;
      r.origin_in_world = camera;
      r.direction_in_world = (centre + (1 - shrink) * (x - centre) - camera).normalized();
      take.frames[f].rays.push_back(r);
    }
  }
  const auto initial = TemplatePoses(templ, take);
  SubjectCalibrationOptions o;
  o.frames = 60;
  SubjectCalibrationSummary sum;
  const Skeleton once = CalibrateSubject(templ, take.frames, initial, o, &sum);
  o.repeated_view_deg = 0;
  const Skeleton each = CalibrateSubject(templ, take.frames, initial, o, &sum);
  auto error = [&](const Skeleton& found) {
    return (found.markers[mi].position - truth.markers[mi].position).norm();
  };
  std::cout << "[ figures  ] shank tag " << mi << ": template " << error(templ) * 1000
            << " mm off; calibrated, the 30 repeated views counted once " << error(once) * 1000
            << " mm, each counted " << error(each) * 1000 << " mm\n";
  EXPECT_LT(error(once), 0.5 * error(each));
}

TEST(SubjectCalibration, ExactTemplateStaysPut) {
  const Skeleton templ = MakeLeg();
  const Take take = MakeTake(templ, 40, 0.001, 5);
  SubjectCalibrationOptions o;
  SubjectCalibrationSummary sum;
  const Skeleton found = CalibrateSubject(templ, take.frames, TemplatePoses(templ, take), o, &sum);
  for (int j = 1; j < 4; ++j) EXPECT_LT(LengthError(found, templ, j), 0.004) << "joint " << j;
  for (size_t m = 0; m < found.markers.size(); ++m)
    EXPECT_LT((found.markers[m].position - templ.markers[m].position).norm(), 0.0015)
        << "marker " << m;
}

// The template with the thigh 8 % longer and the shank 7 % shorter.
Skeleton ThighLongShankShort(const Skeleton& templ) {
  Skeleton truth = templ;
  truth.joints[2].offset *= 1.08;
  truth.joints[3].offset *= 0.93;
  return truth;
}

// 40 random poses of `truth` (seed 21) with the ankle at 10° ± `ankle_range` (uniform), every
// corner observed with 1 mm noise.
Take AnkleTake(const Skeleton& truth, double ankle_range) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> u(-1, 1);
  Take take;
  const int ankle = truth.dof_offset(3);
  for (int f = 0; f < 40; ++f) {
    Eigen::VectorXd q = RandomPose(truth, &rng, Deg(10));
    q[ankle] = Deg(10) + (ankle_range > 0 ? ankle_range * u(rng) : 0.0);
    FrameObservations obs = Synthesize(truth, q, f);
    testing::AddNoise(&obs, 0.001, &rng);
    take.frames.push_back(obs);
    take.truth.push_back(q);
  }
  return take;
}

// Gross errors, as a tag has at the edge of an occlusion (1-3 cm: human-rom, seed 1): in every
// frame one tag's corners are all 2.5 cm off. With the default 3 mm robust scale thigh and
// shank stay within 0.2 % (measured 0.08 %); with the earlier 1 cm, 0.31 %.
TEST(SubjectCalibration, ShrugsOffATagsGrossErrors) {
  const Skeleton templ = MakeLeg();
  const Skeleton truth = Perturb(templ, 7);
  Take take = MakeTake(truth, 60, 0.001, 11);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (size_t f = 0; f < take.frames.size(); ++f) {
    const int tag = static_cast<int>(f) % static_cast<int>(templ.markers.size());
    const Eigen::Vector3d shift = 0.025 * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    for (MarkerObservation& o : take.frames[f].markers)
      if (o.marker == tag) o.x_in_world += shift;
  }
  const auto initial = TemplatePoses(templ, take);
  double worst[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    SubjectCalibrationOptions o;
    o.estimate_marker_rotation = true;  // the fixture turns its tags
    if (k == 1) o.robust_scale_m = 0.01;
    const Skeleton found = CalibrateSubject(templ, take.frames, initial, o, nullptr);
    worst[k] = std::max(LengthError(found, truth, 2), LengthError(found, truth, 3));
  }
  std::cout << "[ figures  ] worst of thigh and shank: " << 100 * worst[0] << " % (3 mm), "
            << 100 * worst[1] << " % (1 cm)\n";
  EXPECT_LT(worst[0], 0.002);
  EXPECT_LT(worst[0], 0.5 * worst[1]);
}

// An ankle that never moves leaves the shank's length (the ankle's centre) to the prior: the
// calibration says so, and the thigh (the knee moves) stays observable.
TEST(SubjectCalibration, FlagsALengthThatThePosesDoNotDetermine) {
  const Skeleton templ = MakeLeg();
  const Skeleton truth = ThighLongShankShort(templ);
  const Take take = AnkleTake(truth, 0);
  SubjectCalibrationOptions o;
  SubjectCalibrationSummary sum;
  const Skeleton found = CalibrateSubject(templ, take.frames, TemplatePoses(templ, take), o, &sum);
  ASSERT_EQ(sum.length_observable.size(), templ.joints.size());
  EXPECT_TRUE(sum.length_observable[2]);
  EXPECT_LT(LengthError(found, truth, 2), 0.01);
  EXPECT_FALSE(sum.length_observable[3]);
  EXPECT_GT(sum.length_sigma[3], 3 * sum.length_sigma[2]);
}

// An ankle that moves ±8° leaves the shank's length (the ankle's centre along the shank)
// trading against the foot tags' positions: their priors decide most of it. The prior share
// counts the marker priors (the length prior alone gave 0.46 of the prior's deviation, under
// observable_ratio 0.5, and called it observable); moving the template's foot tags 1 cm
// along the shank moves the found length by 4 mm (measured), so the priors did decide it.
// Measured with priors of weight 0.3 and a 1 cm robust scale (the defaults before the
// human-rom trial's): with the weaker defaults the data decide more of this shank (share
// 0.15), and the test pins the weights it is about.
TEST(SubjectCalibration, CountsTheMarkerPriorsInTheObservability) {
  const Skeleton templ = MakeLeg();
  const Take take = AnkleTake(ThighLongShankShort(templ), Deg(8));
  SubjectCalibrationOptions o;
  o.frames = 30;
  o.robust_scale_m = 0.01;
  o.length_prior_weight = o.marker_position_prior_weight = 0.3;
  SubjectCalibrationSummary sum;
  const Skeleton found = CalibrateSubject(templ, take.frames, TemplatePoses(templ, take), o, &sum);
  ASSERT_EQ(sum.length_prior_share.size(), templ.joints.size());
  EXPECT_FALSE(sum.length_observable[3]);
  EXPECT_GT(sum.length_prior_share[3], 0.5);  // measured 0.62
  EXPECT_TRUE(sum.length_observable[2]);      // the knee moves over its range
  EXPECT_LT(sum.length_prior_share[2], 0.1);  // measured 0.02
  Skeleton moved = templ;
  for (Marker& m : moved.markers)
    if (m.segment == 3) m.position.y() -= 0.01;
  const Skeleton found_moved =
      CalibrateSubject(moved, take.frames, TemplatePoses(moved, take), o, &sum);
  EXPECT_GT(found.joints[3].offset.norm() - found_moved.joints[3].offset.norm(), 0.003);
  EXPECT_LT(std::abs(found.joints[2].offset.norm() - found_moved.joints[2].offset.norm()), 0.001);
}

// Offsets that leave one segment share its scale (share_segment_scale): a chain whose
// joints would share a scale twice is refused, and groups are as documented.
TEST(SubjectCalibration, ScaleGroupsFollowTheSegments) {
  const Skeleton templ = MakeLeg();
  const Take take = MakeTake(templ, 12, 0.001, 4);
  SubjectCalibrationOptions o;
  SubjectCalibrationSummary sum;
  CalibrateSubject(templ, take.frames, TemplatePoses(templ, take), o, &sum);
  ASSERT_EQ(sum.length_group.size(), 4u);
  EXPECT_EQ(sum.length_group[0], -1);
  for (int j = 1; j < 4; ++j) EXPECT_EQ(sum.length_group[j], j);  // one child per segment
  // Two hips on the pelvis: one group (the first hip's).
  Skeleton two = templ;
  Joint other = two.joints[1];
  other.name = "hip_b";
  other.offset = Eigen::Vector3d(-0.1, -0.08, 0);
  two.joints.push_back(other);
  for (const Marker& m : templ.markers) {
    if (m.segment != 1) continue;
    Marker c = m;
    c.tag_id += 100;
    c.segment = 4;
    c.position.x() = -c.position.x();
    two.markers.push_back(c);
  }
  two.Validate("two hips");
  std::mt19937 rng(2);
  std::vector<FrameObservations> frames;
  std::vector<Eigen::VectorXd> poses;
  for (int f = 0; f < 12; ++f) {
    const Eigen::VectorXd q = RandomPose(two, &rng, Deg(10));
    frames.push_back(Synthesize(two, q, f));
    poses.push_back(q);
  }
  CalibrateSubject(two, frames, poses, o, &sum);
  EXPECT_EQ(sum.length_group[4], 1);
  EXPECT_EQ(sum.length_scale[4], sum.length_scale[1]);
}

TEST(SubjectCalibration, SelectsSpreadFramesWithEnoughTags) {
  const Skeleton s = MakeLeg();
  Take take = MakeTake(s, 50, 0, 3);
  take.frames[4].markers.resize(8);  // two tags only: not a candidate
  std::vector<Eigen::VectorXd> poses = take.truth;
  poses[9] = Eigen::VectorXd();  // unsolved: not a candidate
  const auto chosen = SelectCalibrationFrames(s, take.frames, poses, 20, 4);
  ASSERT_EQ(chosen.size(), 20u);
  for (size_t i = 1; i < chosen.size(); ++i) EXPECT_LT(chosen[i - 1], chosen[i]);
  for (int c : chosen) EXPECT_TRUE(c != 4 && c != 9);
  // Farthest-point sampling spreads more than the first 20 frames do: compare the smallest
  // pairwise distance of the chosen rotational DOFs.
  auto min_pair = [&](const std::vector<int>& idx) {
    double d = 1e9;
    for (size_t i = 0; i < idx.size(); ++i)
      for (size_t j = i + 1; j < idx.size(); ++j)
        d = std::min(d, (poses[idx[i]].tail(8) - poses[idx[j]].tail(8)).norm());
    return d;
  };
  std::vector<int> first;
  for (int i = 10; i < 30; ++i) first.push_back(i);
  EXPECT_GT(min_pair(chosen), min_pair(first));
  // Fewer candidates than asked: all of them.
  EXPECT_EQ(SelectCalibrationFrames(s, take.frames, poses, 100, 4).size(), 48u);
}

TEST(SubjectCalibration, RejectsBadInput) {
  const Skeleton s = MakeLeg();
  SubjectCalibrationOptions o;
  std::string err;
  EXPECT_TRUE(o.IsValid(&err));
  o.min_scale = 1.2;
  EXPECT_FALSE(o.IsValid(&err));
  o = SubjectCalibrationOptions{};
  std::vector<FrameObservations> frames(3);
  EXPECT_THROW(CalibrateSubject(s, frames, std::vector<Eigen::VectorXd>(2), o, nullptr), Error);
  EXPECT_THROW(CalibrateSubject(s, frames, std::vector<Eigen::VectorXd>(3), o, nullptr), Error);
}

// The largest difference of the automatic and numeric Jacobians in the manifolds' tangent
// spaces, relative to each block's size (ceres::GradientChecker's own entry-by-entry verdict
// fails on structural zeros; ik_test.cc).
double WorstJacobianError(const ceres::GradientChecker::ProbeResults& r) {
  double worst = 0;
  for (size_t b = 0; b < r.local_jacobians.size(); ++b)
    worst = std::max(worst, (r.local_jacobians[b] - r.local_numeric_jacobians[b]).norm() /
                                std::max(1.0, r.local_numeric_jacobians[b].norm()));
  return worst;
}

// The subject-calibration costs against ceres::GradientChecker, and the corner residual
// against forward kinematics of the subject with the scaled offsets and the moved marker.
TEST(CostFunctions, SubjectCalibrationCostsPassTheGradientChecker) {
  const Skeleton s = testing::MakeMixedLeg();
  const int mi = 7;  // a foot tag: chain free, socket, saddle, hinge
  const Marker& mk = s.markers[mi];
  const std::vector<int> chain = s.Chain(mk.segment);
  ASSERT_EQ(chain.size(), 4u);
  const internal::BlockLayout layout(s);
  ceres::EigenQuaternionManifold quat;
  // [t, pelvis, hip, knee, ankle, 3 length scales, marker position, marker rotation]
  const std::vector<const ceres::Manifold*> manifolds = {
      nullptr, &quat, &quat, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr, &quat};
  ceres::NumericDiffOptions nd;
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-1, 1);
  const std::vector<double> weights = {1.0, 0.5, 2.0, 0.25};
  double worst = 0;
  for (int t = 0; t < 12; ++t) {
    const Eigen::VectorXd pose = RandomPose(s, &rng);
    std::vector<double> blocks(layout.size);
    internal::PoseToBlocks(s, layout, pose, blocks.data());
    double scales[3] = {1 + 0.1 * u(rng), 1 + 0.1 * u(rng), 1 + 0.1 * u(rng)};
    Eigen::Vector3d position = mk.position + 0.01 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    Eigen::Quaterniond rotation =
        mk.rotation * Eigen::Quaterniond(Eigen::AngleAxisd(
                          0.2 * u(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()));
    std::vector<Eigen::Vector3d> corners_in_tag, observed;
    for (int k = 0; k < 4; ++k) {
      corners_in_tag.push_back(Marker::CornerInTag(k, mk.size));
      observed.push_back(Eigen::Vector3d(u(rng), 1 + u(rng), u(rng)));
    }
    std::unique_ptr<ceres::CostFunction> cost(internal::NewCalibrationCornerCost(
        internal::MakeChain(s, mk.segment), corners_in_tag, observed, weights));
    ASSERT_EQ(cost->parameter_block_sizes().size(), 10u);
    ceres::GradientChecker checker(cost.get(), &manifolds, nd);
    std::vector<const double*> params{blocks.data()};
    for (int ji : chain) params.push_back(blocks.data() + layout.offset[ji]);
    for (double& sc : scales) params.push_back(&sc);
    params.push_back(position.data());
    params.push_back(rotation.coeffs().data());
    ceres::GradientChecker::ProbeResults r;
    checker.Probe(params.data(), 1e-6, &r);
    ASSERT_TRUE(r.return_value);
    worst = std::max(worst, WorstJacobianError(r));
    Skeleton moved = s;
    for (int k = 1; k < 4; ++k) moved.joints[chain[k]].offset *= scales[k - 1];
    moved.markers[mi].position = position;
    moved.markers[mi].rotation = rotation;
    const auto frames = ComputeWorldFrames(moved, pose);
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d x = frames[mk.segment] * moved.markers[mi].CornerInSegment(k);
      EXPECT_LT((r.residuals.segment<3>(3 * k) - std::sqrt(weights[k]) * (x - observed[k])).norm(),
                1e-12)
          << "trial " << t << " corner " << k;
    }
    // The same tag seen by one camera: each corner's offset from its ray (origin `observed`).
    std::vector<Eigen::Vector3d> directions;
    for (int k = 0; k < 4; ++k)
      directions.push_back(Eigen::Vector3d(u(rng), u(rng), 1 + u(rng)).normalized());
    std::unique_ptr<ceres::CostFunction> ray(internal::NewCalibrationRayCost(
        internal::MakeChain(s, mk.segment), corners_in_tag, observed, directions, weights));
    ceres::GradientChecker ray_checker(ray.get(), &manifolds, nd);
    ray_checker.Probe(params.data(), 1e-6, &r);
    ASSERT_TRUE(r.return_value);
    worst = std::max(worst, WorstJacobianError(r));
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d v =
          frames[mk.segment] * moved.markers[mi].CornerInSegment(k) - observed[k];
      const Eigen::Vector3d off = v - directions[k] * directions[k].dot(v);
      EXPECT_LT((r.residuals.segment<3>(3 * k) - std::sqrt(weights[k]) * off).norm(), 1e-12)
          << "ray trial " << t << " corner " << k;
    }
  }
  // Automatic derivatives against Ridders' differences: ~1e-10 of the Jacobian's size.
  EXPECT_LT(worst, 1e-7);

  // The priors: linear, so their Jacobians are their weights.
  std::unique_ptr<ceres::CostFunction> length(internal::NewLengthPriorCost(0.7));
  std::unique_ptr<ceres::CostFunction> position(
      internal::NewPositionPriorCost(Eigen::Vector3d(0.1, -0.2, 0.3), 4.0));
  const std::vector<const ceres::Manifold*> none = {nullptr};
  ceres::GradientChecker lcheck(length.get(), &none, nd), pcheck(position.get(), &none, nd);
  const double sc[1] = {1.2}, p[3] = {0.3, 0.1, -0.2};
  const double* lp[1] = {sc};
  const double* pp[1] = {p};
  ceres::GradientChecker::ProbeResults r;
  ASSERT_TRUE(lcheck.Probe(lp, 1e-9, &r)) << r.error_log;
  EXPECT_NEAR(r.residuals[0], 0.7 * 0.2, 1e-12);
  EXPECT_NEAR(r.jacobians[0](0, 0), 0.7, 1e-12);
  ASSERT_TRUE(pcheck.Probe(pp, 1e-9, &r)) << r.error_log;
  EXPECT_LT((r.residuals - 4.0 * Eigen::Vector3d(0.2, 0.3, -0.5)).norm(), 1e-12);
  EXPECT_LT((r.jacobians[0] - 4.0 * Eigen::Matrix3d::Identity()).norm(), 1e-12);
}

}  // namespace
}  // namespace muybridge::ik
