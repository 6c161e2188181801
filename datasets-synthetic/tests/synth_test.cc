#include "muybridge/synth/synth.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core.hpp>
#include <sstream>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/motion.h"
#include "muybridge/tracking/apriltag.h"

namespace muybridge::synth {
namespace {
namespace fs = std::filesystem;

constexpr double kDeg = M_PI / 180;

fs::path TestRoot() {
  return fs::temp_directory_path() / ("muybridge_synth_test_" + std::to_string(::getpid()));
}

fs::path TempDir(const std::string& name) {
  const fs::path p = TestRoot() / name;
  fs::remove_all(p);
  fs::create_directories(p.parent_path());
  return p;
}

// Removes the test's folders when the binary ends.
class RemoveTestRoot : public ::testing::Environment {
 public:
  void TearDown() override { fs::remove_all(TestRoot()); }
};
const ::testing::Environment* const kRemoveTestRoot =
    ::testing::AddGlobalTestEnvironment(new RemoveTestRoot);

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Every file under `dir`, relative path -> bytes.
std::map<std::string, std::string> ReadTree(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = Slurp(e.path());
  return files;
}

Camera LookingAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target, int w, int h,
                 double f) {
  Camera cam;
  cam.name = "test";
  cam.width = w;
  cam.height = h;
  cam.K << f, 0, 0.5 * (w - 1) + 3.3, 0, f, 0.5 * (h - 1) - 2.1, 0, 0, 1;
  const Eigen::Vector3d z = (target - center).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  cam.R.row(0) = x;
  cam.R.row(1) = y;
  cam.R.row(2) = z;
  cam.t = -cam.R * center;
  return cam;
}

// A board (a free root with a flat box) carrying tags on its front face (+z of the link),
// each turned in its plane by a different angle so that corner numbering is exercised.
ik::Skeleton Board(const std::vector<double>& sizes, const std::vector<double>& spins_deg,
                   const std::vector<Eigen::Vector2d>& where) {
  ik::Skeleton s;
  s.name = "board";
  ik::Joint root;
  root.name = "board";
  root.type = ik::JointType::kFree;
  root.order = "zxy";
  root.limits.assign(3, ik::DofLimit{});
  root.body.center = Eigen::Vector3d(0, 0, -0.025);
  root.body.size = Eigen::Vector3d(0.8, 0.6, 0.05);
  s.joints.push_back(root);
  for (size_t i = 0; i < sizes.size(); ++i) {
    ik::Marker m;
    m.tag_id = static_cast<int>(i) + 3;
    m.size = sizes[i];
    m.segment = 0;
    m.position = Eigen::Vector3d(where[i].x(), where[i].y(), 0.001);
    m.rotation =
        Eigen::Quaterniond(Eigen::AngleAxisd(spins_deg[i] * kDeg, Eigen::Vector3d::UnitZ()));
    s.markers.push_back(m);
  }
  s.Validate("test board");
  return s;
}

// Inverse sRGB curve as a lookup table: detection runs in linear light (TECHNIQUES.md).
cv::Mat Linearize(const cv::Mat& grey) {
  cv::Mat lut(1, 256, CV_8U);
  for (int i = 0; i < 256; ++i)
    lut.at<uint8_t>(i) = static_cast<uint8_t>(std::lround(255 * SrgbDecode(i / 255.0)));
  cv::Mat out;
  cv::LUT(grey, lut, out);
  return out;
}

struct CornerStats {
  int detected = 0, visible = 0, wrong_id = 0;
  double max_err = 0, sum_sq = 0, sum_sq_big = 0;
  int n = 0, n_big = 0;
};

// Matches detections to the truth of a view.
CornerStats Compare(const std::vector<tracking::TagDetection>& dets, const View& view,
                    double big_px) {
  CornerStats st;
  std::map<int, const TagView*> truth;
  for (const auto& tv : view.tags) {
    truth[tv.tag] = &tv;
    st.visible += tv.visible ? 1 : 0;
  }
  for (const auto& d : dets) {
    auto it = truth.find(d.id);
    if (it == truth.end()) {
      ++st.wrong_id;
      continue;
    }
    const TagView& tv = *it->second;
    if (!tv.visible) continue;
    ++st.detected;
    const bool big = tv.min_edge_px >= big_px;
    for (int k = 0; k < 4; ++k) {
      const double e = std::hypot(d.corners[k].x - tv.px[k].x(), d.corners[k].y - tv.px[k].y());
      st.max_err = std::max(st.max_err, e);
      st.sum_sq += e * e;
      ++st.n;
      if (big) {
        st.sum_sq_big += e * e;
        ++st.n_big;
      }
    }
  }
  return st;
}

// ---- Scene and rig -------------------------------------------------------------------------

TEST(SceneTest, LegIsTheNotesLegOnAPelvis) {
  const Scene scene = MakeScene("leg");
  const ik::Skeleton& s = scene.subject;
  ASSERT_EQ(s.joints.size(), 4u);
  EXPECT_EQ(s.joints[0].type, ik::JointType::kFree);
  EXPECT_EQ(s.joints[1].type, ik::JointType::kSocket);
  EXPECT_EQ(s.joints[1].order, "zxy");
  EXPECT_EQ(s.joints[2].type, ik::JointType::kHinge);
  EXPECT_EQ(s.joints[3].type, ik::JointType::kHinge);
  EXPECT_EQ(s.num_dofs() - 6, 5);  // 3 (hip) + 1 (knee) + 1 (ankle), as the notes count
  EXPECT_NEAR(s.joints[2].offset.norm(), 0.45, 0.03);  // thigh
  EXPECT_NEAR(s.joints[3].offset.norm(), 0.42, 0.03);  // shank
  // At least two tags per segment, ids 0.. upward, sizes 6-9 cm.
  std::map<int, int> per_segment;
  for (size_t i = 0; i < s.markers.size(); ++i) {
    EXPECT_EQ(s.markers[i].tag_id, static_cast<int>(i));
    EXPECT_GE(s.markers[i].size, 0.06);
    EXPECT_LE(s.markers[i].size, 0.09);
    ++per_segment[s.markers[i].segment];
  }
  for (int j = 0; j < 4; ++j) EXPECT_GE(per_segment[j], 2) << s.joints[j].name;
  EXPECT_THROW(MakeScene("leg", std::filesystem::path("walk.bvh")), Error);  // humans only
  EXPECT_THROW(MakeScene("nope"), Error);
}

TEST(SceneTest, LegMotionStaysWithinLimitsAndAboveGround) {
  const Scene scene = MakeScene("leg");
  const ik::Skeleton& s = scene.subject;
  ASSERT_GT(scene.period_s, 0.9);
  ASSERT_LT(scene.period_s, 1.6);
  double lowest = 1e9;
  int foot_down = 0;
  ASSERT_EQ(scene.feet, std::vector<std::string>{"ankle"});
  const int foot = s.Find("ankle");
  Eigen::VectorXd lo = Eigen::VectorXd::Constant(s.num_dofs(), 1e9), hi = -lo;
  for (int i = 0; i <= 300; ++i) {
    const Eigen::VectorXd q = scene.pose_at(scene.period_s * i / 300.0);
    ASSERT_EQ(q.size(), s.num_dofs());
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
    for (size_t j = 0; j < s.joints.size(); ++j)
      for (size_t d = 0; d < s.joints[j].limits.size(); ++d) {
        const double v = q[s.dof_offset(static_cast<int>(j)) + static_cast<int>(d)];
        EXPECT_GE(v, s.joints[j].limits[d].lower) << s.joints[j].name << " dof " << d;
        EXPECT_LE(v, s.joints[j].limits[d].upper) << s.joints[j].name << " dof " << d;
      }
    const auto frames = ik::ComputeWorldFrames(s, q);
    double foot_lowest = 1e9;
    for (size_t j = 0; j < s.joints.size(); ++j)
      for (const Eigen::Vector3d& c : s.joints[j].body.Corners()) {
        const Eigen::Vector3d p = frames[j] * c;
        lowest = std::min(lowest, p.y());
        if (static_cast<int>(j) == foot) foot_lowest = std::min(foot_lowest, p.y());
        EXPECT_LE((p - scene.volume_center).norm(), scene.volume_radius + 1e-6);
      }
    foot_down += foot_lowest <= scene.contact_height_m ? 1 : 0;
  }
  EXPECT_GE(lowest, 0.0);   // never through the ground
  EXPECT_LE(lowest, 0.01);  // but the foot comes down to it (within 1 cm)
  // A stance phase and a swing phase: the foot is down for 20-70 % of the cycle.
  EXPECT_GT(foot_down, 0.2 * 301);
  EXPECT_LT(foot_down, 0.7 * 301);
  // It is a step: the knee bends by more than 60 degrees and the hip flexes.
  EXPECT_GT(hi[s.dof_offset(2)] - lo[s.dof_offset(2)], 60 * kDeg);
  EXPECT_GT(hi[s.dof_offset(1) + 1] - lo[s.dof_offset(1) + 1], 30 * kDeg);
  // Periodic and smooth.
  EXPECT_LT((scene.pose_at(0.3) - scene.pose_at(0.3 + scene.period_s)).norm(), 1e-9);
  const double dt = 1e-3;
  for (int i = 0; i < 100; ++i) {
    const double t = scene.period_s * i / 100.0;
    EXPECT_LT((scene.pose_at(t + dt) - scene.pose_at(t)).cwiseAbs().maxCoeff(), 0.01);
  }
}

TEST(RigTest, RingLooksAtTheVolumeAndFramesIt) {
  const Scene scene = MakeScene("leg");
  const Rig rig = MakeRig("ring", 6, 640, 480, scene, 7);
  ASSERT_EQ(rig.cameras.size(), 6u);
  EXPECT_EQ(rig.cameras[0].name, "cam00");
  EXPECT_EQ(rig.cameras[5].name, "cam05");
  for (const Camera& cam : rig.cameras) {
    EXPECT_LT((cam.R * cam.R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(cam.R.determinant(), 1, 1e-12);
    const Eigen::Vector3d c = cam.center_in_world();
    EXPECT_GE(c.y(), 1.3);
    EXPECT_LE(c.y(), 1.8);
    // The camera's x axis is level (no roll) and its y axis points down.
    EXPECT_NEAR(cam.R.row(0).y(), 0, 1e-12);
    EXPECT_GT(cam.R.row(1) * Eigen::Vector3d(0, -1, 0), 0.8);
    // Principal point within ±0.5 % of the image centre.
    EXPECT_NEAR(cam.K(0, 2), 319.5, 0.005 * 640 + 1e-9);
    EXPECT_NEAR(cam.K(1, 2), 239.5, 0.005 * 480 + 1e-9);
    Eigen::Vector2d px;
    ASSERT_TRUE(cam.Project(scene.volume_center, &px));
    EXPECT_NEAR(px.x(), cam.K(0, 2), 1e-6);
    EXPECT_NEAR(px.y(), cam.K(1, 2), 1e-6);
    // Horizontal field of view 45 degrees.
    EXPECT_NEAR(2 * std::atan(320 / cam.K(0, 0)) / kDeg, 45, 1e-9);
  }
  // The subject stays inside every image over a cycle, and fills a good part of it.
  double tallest = 0;
  for (int i = 0; i < 12; ++i) {
    const auto q = scene.pose_at(scene.period_s * i / 12);
    const auto corners =
        ik::MarkerCornersInWorld(scene.subject, ik::ComputeWorldFrames(scene.subject, q));
    for (const Camera& cam : rig.cameras) {
      double vmin = 1e9, vmax = -1e9;
      for (const auto& m : corners)
        for (const auto& p : m) {
          Eigen::Vector2d px;
          ASSERT_TRUE(cam.Project(p, &px));
          EXPECT_GT(px.x(), 0);
          EXPECT_LT(px.x(), 639);
          EXPECT_GT(px.y(), 0);
          EXPECT_LT(px.y(), 479);
          vmin = std::min(vmin, px.y());
          vmax = std::max(vmax, px.y());
        }
      tallest = std::max(tallest, vmax - vmin);
    }
  }
  EXPECT_GT(tallest, 0.6 * 480);
  // Seeded: the same seed gives the same rig, another seed other principal points.
  const Rig again = MakeRig("ring", 6, 640, 480, scene, 7);
  const Rig other = MakeRig("ring", 6, 640, 480, scene, 8);
  EXPECT_EQ(again.cameras[3].K, rig.cameras[3].K);
  EXPECT_NE(other.cameras[3].K, rig.cameras[3].K);
  EXPECT_THROW(MakeRig("muybridge-line", 3, 640, 480, scene, 0), Error);  // < 2 per line
}

// ---- Rendering -----------------------------------------------------------------------------

// The test DESIGN.md §2 asks for: a rendered tag, detected by the apriltag library, has its
// corners where the truth projection puts them, with the same numbering, in OpenCV pixels.
TEST(RenderTest, DetectedCornersMatchTheTruthProjection) {
  const ik::Skeleton board =
      Board({0.10, 0.07, 0.12, 0.05, 0.09}, {0, 30, 90, 200, -120},
            {{-0.25, 0.15}, {0.0, 0.17}, {0.22, 0.12}, {-0.2, -0.14}, {0.15, -0.13}});
  Renderer renderer(board, RenderOptions{});
  Eigen::VectorXd q = Eigen::VectorXd::Zero(6);
  q << 0.05, 1.0, 0.0, 8 * kDeg, -12 * kDeg, 25 * kDeg;  // tilted and turned
  const Camera cam = LookingAt({0.3, 1.25, 1.7}, {0, 1, 0}, 640, 480, 620);
  const View view = renderer.Render(q, cam);
  ASSERT_EQ(view.tags.size(), 5u);
  for (const auto& tv : view.tags) EXPECT_TRUE(tv.visible) << "tag " << tv.tag;

  tracking::DetectorOptions dopt;
  tracking::AprilTagDetector detector(dopt);
  const cv::Mat grey = FinishFrame(view.linear, "clean", 0, 0, 0);
  // Detected in linear light (the inverse sRGB curve first, as TECHNIQUES.md advises).
  const CornerStats st = Compare(detector.Detect(Linearize(grey)), view, 30);
  const double rms_big = std::sqrt(st.sum_sq_big / std::max(1, st.n_big));
  std::printf("linearized frame: %d/%d tags, corner max %.3f px, RMS %.3f px (%.3f px >= 30 px)\n",
              st.detected, st.visible, st.max_err, std::sqrt(st.sum_sq / std::max(1, st.n)),
              rms_big);
  EXPECT_EQ(st.wrong_id, 0);
  EXPECT_EQ(st.detected, 5);
  // Tolerances from the brief: every corner within 0.3 px of the truth, RMS 0.15 px for
  // tags of 30 px and more (refined apriltag corners on sharp frames: 0.1-0.3 px). A
  // corner numbering off by one would be off by a whole tag edge (> 20 px here), a
  // half-pixel convention error by 0.7 px.
  EXPECT_LE(st.max_err, 0.3);
  EXPECT_GT(st.n_big, 0);
  EXPECT_LE(rms_big, 0.15);
  // On the sRGB-encoded frame the dark squares look smaller (TECHNIQUES.md): the corners
  // move inwards by a few tenths of a pixel. This is measured, not a tolerance we promise.
  const CornerStats srgb = Compare(detector.Detect(grey), view, 30);
  std::printf("sRGB frame: %d/%d tags, corner max %.3f px, RMS %.3f px\n", srgb.detected,
              srgb.visible, srgb.max_err, std::sqrt(srgb.sum_sq / std::max(1, srgb.n)));
  EXPECT_EQ(srgb.detected, 5);
  EXPECT_LE(srgb.max_err, 0.6);
}

TEST(RenderTest, VisibilityFollowsOcclusionFacingAndSize) {
  ik::Skeleton s = Board({0.09, 0.09, 0.09, 0.012}, {0, 0, 0, 0},
                         {{-0.2, 0.1}, {0.2, 0.1}, {0, -0.15}, {0.3, -0.2}});
  // Tag 5 goes on the back face.
  s.markers[2].position = Eigen::Vector3d(0, -0.15, -0.051);
  s.markers[2].rotation = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()));
  // An occluder 20 cm in front of tag 3.
  ik::Joint occ;
  occ.name = "occluder";
  occ.parent = 0;
  occ.type = ik::JointType::kHinge;
  occ.offset = Eigen::Vector3d(-0.2, 0.1, 0.2);
  occ.limits = {ik::DofLimit{}};
  occ.body.size = Eigen::Vector3d(0.15, 0.15, 0.02);
  s.joints.push_back(occ);
  s.Validate("occlusion test");
  Renderer renderer(s, RenderOptions{});
  Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
  q[1] = 1.0;
  const Camera cam = LookingAt({0, 1.0, 1.5}, {0, 1, 0}, 640, 480, 600);
  const View view = renderer.Render(q, cam);
  ASSERT_EQ(view.tags.size(), 4u);
  const TagView &hidden = view.tags[0], &seen = view.tags[1], &back = view.tags[2],
                &tiny = view.tags[3];
  EXPECT_FALSE(hidden.unoccluded);
  EXPECT_FALSE(hidden.visible);
  EXPECT_TRUE(hidden.in_image && hidden.facing);
  EXPECT_TRUE(seen.visible);
  EXPECT_GT(seen.min_edge_px, 30);
  EXPECT_FALSE(back.facing);
  EXPECT_FALSE(back.visible);
  EXPECT_GT(back.view_angle_deg, 170);
  EXPECT_TRUE(tiny.in_image && tiny.unoccluded && tiny.facing);
  EXPECT_LT(tiny.min_edge_px, 16);
  EXPECT_FALSE(tiny.visible);

  // The picture agrees: the detector finds the visible tag and not the hidden one.
  tracking::AprilTagDetector detector(tracking::DetectorOptions{});
  const auto dets = detector.Detect(Linearize(FinishFrame(view.linear, "clean", 0, 0, 0)));
  bool found_seen = false, found_hidden = false;
  for (const auto& d : dets) {
    found_seen |= d.id == seen.tag;
    found_hidden |= d.id == hidden.tag;
  }
  EXPECT_TRUE(found_seen);
  EXPECT_FALSE(found_hidden);

  // Turning the board away past 75 degrees makes the front tags not facing.
  q[5] = 80 * kDeg;
  const View away = renderer.Render(q, cam);
  EXPECT_FALSE(away.tags[1].facing);
  EXPECT_FALSE(away.tags[1].visible);
}

TEST(RenderTest, LegFrameDetects) {
  const Scene scene = MakeScene("leg");
  const Rig rig = MakeRig("ring", 6, 640, 480, scene, 0);
  Renderer renderer(scene.subject, RenderOptions{});
  tracking::AprilTagDetector detector(tracking::DetectorOptions{});
  CornerStats total;
  for (int c = 0; c < 6; c += 2) {
    const View view = renderer.Render(scene.pose_at(0.4), rig.cameras[c]);
    const auto dets = detector.Detect(Linearize(FinishFrame(view.linear, "clean", 0, c, 0)));
    const CornerStats st = Compare(dets, view, 30);
    total.detected += st.detected;
    total.visible += st.visible;
    total.wrong_id += st.wrong_id;
    total.max_err = std::max(total.max_err, st.max_err);
    total.sum_sq += st.sum_sq;
    total.n += st.n;
  }
  const double rms = std::sqrt(total.sum_sq / std::max(1, total.n));
  std::printf("leg, 3 views: %d of %d visible tags detected, corner RMS %.3f px, max %.3f px\n",
              total.detected, total.visible, rms, total.max_err);
  EXPECT_GE(total.visible, 10);
  EXPECT_EQ(total.wrong_id, 0);
  EXPECT_GE(total.detected, 0.85 * total.visible);
  // Small oblique tags (16-20 px at 60-75 degrees) are in the mix: their corners are off by
  // up to about 1 px; the RMS stays near the 0.14 px measured over whole takes.
  EXPECT_LE(rms, 0.25);
  EXPECT_LE(total.max_err, 1.5);
}

// The renderer keeps the background between frames and redraws only what the subject
// covered: a reused renderer gives the same image as a fresh one.
TEST(RenderTest, ReusedRendererMatchesAFreshOne) {
  const Scene scene = MakeScene("leg");
  const Rig rig = MakeRig("ring", 4, 320, 240, scene, 0);
  Renderer reused(scene.subject, RenderOptions{});
  reused.Render(scene.pose_at(0.1), rig.cameras[1]);
  reused.Render(scene.pose_at(0.5), rig.cameras[2]);
  reused.Render(scene.pose_at(0.2), rig.cameras[2]);
  const View a = reused.Render(scene.pose_at(0.7), rig.cameras[2]);
  Renderer fresh(scene.subject, RenderOptions{});
  const View b = fresh.Render(scene.pose_at(0.7), rig.cameras[2]);
  EXPECT_EQ(cv::norm(a.linear, b.linear, cv::NORM_INF), 0);
  ASSERT_EQ(a.tags.size(), b.tags.size());
  for (size_t i = 0; i < a.tags.size(); ++i) EXPECT_EQ(a.tags[i].visible, b.tags[i].visible);
  // And the subject is there: the frame differs from the one a quarter cycle later.
  const View c = fresh.Render(scene.pose_at(0.7 + 0.25 * scene.period_s), rig.cameras[2]);
  EXPECT_GT(cv::norm(b.linear, c.linear, cv::NORM_L1), 100);
}

TEST(RenderTest, FinishFrameEncodesAndSeedsNoise) {
  cv::Mat lin(8, 8, CV_32F, cv::Scalar(0.214));  // sRGB 128
  lin.at<float>(0, 0) = 0;
  lin.at<float>(0, 1) = 1;
  const cv::Mat clean = FinishFrame(lin, "clean", 0, 0, 0);
  EXPECT_EQ(clean.type(), CV_8U);
  EXPECT_EQ(clean.at<uint8_t>(0, 0), 0);
  EXPECT_EQ(clean.at<uint8_t>(0, 1), 255);
  EXPECT_EQ(clean.at<uint8_t>(3, 3), std::lround(255 * SrgbEncode(0.214)));
  EXPECT_NEAR(SrgbDecode(SrgbEncode(0.3)), 0.3, 1e-12);
  cv::Mat big(200, 200, CV_32F, cv::Scalar(0.214));
  const cv::Mat a = FinishFrame(big, "realistic", 5, 1, 2);
  const cv::Mat b = FinishFrame(big, "realistic", 5, 1, 2);
  const cv::Mat c = FinishFrame(big, "realistic", 5, 1, 3);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_INF), 0);
  cv::Scalar mean, sd;
  cv::meanStdDev(a, mean, sd);
  EXPECT_NEAR(mean[0], 255 * SrgbEncode(0.214), 0.1);
  EXPECT_NEAR(sd[0], 2.0,
              0.1);  // σ = 2 grey levels (40000 samples: ±0.1 is > 10 σ of the estimate)
}

// ---- Take folders --------------------------------------------------------------------------

SynthOptions Tiny(const fs::path& out) {
  SynthOptions o;
  o.scene = "leg";
  o.cameras = 2;
  o.frames = 3;
  o.width = 160;
  o.height = 120;
  o.preset = "clean";
  o.seed = 3;
  o.out = out;
  return o;
}

TEST(SynthesizeTest, WritesTheTakeLayout) {
  const fs::path out = TempDir("layout");
  SynthSummary summary;
  Synthesize(Tiny(out), &summary);
  EXPECT_EQ(summary.frames, 3);
  EXPECT_EQ(summary.cameras, 2);
  const TakeInfo info = ReadTakeInfo(out);
  EXPECT_EQ(info.fps, 60);
  EXPECT_EQ(info.cameras, (std::vector<std::string>{"cam00", "cam01"}));
  EXPECT_EQ(info.tag_family, "tag36h11");
  EXPECT_EQ(info.subject_file, "subject.json");
  EXPECT_EQ(info.raw.at("scene"), "leg");
  const ik::Skeleton subject = ik::ReadSubject(info.subject_path());
  EXPECT_EQ(subject.markers.size(), MakeScene("leg").subject.markers.size());
  const Rig rig = ReadRig(info.cameras_path());
  CheckRigMatchesTake(rig, info, info.cameras_path());
  for (const auto& cam : info.cameras) {
    for (int f = 0; f < 3; ++f) {
      char name[16];
      std::snprintf(name, sizeof(name), "%06d.png", f);
      EXPECT_TRUE(fs::exists(out / "video" / cam / name));
    }
    FrameSource src(out / "video", cam);
    cv::Mat grey;
    int n = 0;
    while (src.Next(&grey)) {
      EXPECT_EQ(grey.cols, 160);
      EXPECT_EQ(grey.rows, 120);
      ++n;
    }
    EXPECT_EQ(n, 3);
  }
  const fs::path truth = out / "truth";
  for (const char* f : {"cameras.json", "subject.json", "motion.csv", "joints3d.csv",
                        "markers3d.csv", "tracks2d.csv", "contacts.csv", "timing.json"})
    EXPECT_TRUE(fs::exists(truth / f)) << f;
  // The tiny take starts with the foot down.
  const CsvTable contacts = ReadCsvFile(truth / "contacts.csv");
  EXPECT_EQ(contacts.header, (std::vector<std::string>{"frame", "foot", "contact"}));
  ASSERT_EQ(contacts.rows.size(), 3u);
  for (const auto& r : contacts.rows) EXPECT_EQ(r[1] + r[2], "ankle1");
  const ik::Motion motion = ik::ReadMotionCsv(truth / "motion.csv", subject);
  EXPECT_EQ(motion.frames.size(), 3u);
  const CsvTable tracks = ReadCsvFile(truth / "tracks2d.csv");
  EXPECT_EQ(tracks.header,
            (std::vector<std::string>{"frame", "camera", "tag", "corner", "u", "v", "visible"}));
  EXPECT_EQ(tracks.rows.size(), 3u * 2 * subject.markers.size() * 5);
  const CsvTable markers = ReadCsvFile(truth / "markers3d.csv");
  EXPECT_EQ(markers.header, (std::vector<std::string>{"frame", "tag", "corner", "x", "y", "z",
                                                      "ncams", "reproj_px", "filled"}));
  EXPECT_EQ(markers.rows.size(), 3u * subject.markers.size() * 4);
  // Every row of a view carries the same flag; ncams counts the views flagged visible.
  std::map<std::string, std::string> flag;
  std::map<std::pair<int, int>, int> visible_views;
  for (const auto& r : tracks.rows) {
    const std::string key = r[0] + "," + r[1] + "," + r[2];
    if (flag.count(key)) {
      EXPECT_EQ(flag[key], r[6]) << key;
    }
    flag[key] = r[6];
    if (r[3] == "-1" && r[6] == "1") ++visible_views[{std::stoi(r[0]), std::stoi(r[2])}];
  }
  for (const auto& r : markers.rows)
    EXPECT_EQ(std::stoi(r[6]), (visible_views[{std::stoi(r[0]), std::stoi(r[1])}])) << r[0];
  const auto timing = ReadJsonFile(truth / "timing.json");
  EXPECT_GT(timing.at("video_s").get<double>(), 0);
  EXPECT_EQ(timing.at("calib_s").get<double>(), 0);
  // Nothing else was left beside the take.
  int siblings = 0;
  for (const auto& e : fs::directory_iterator(out.parent_path()))
    siblings += e.path().filename().string().find("layout") != std::string::npos ? 1 : 0;
  EXPECT_EQ(siblings, 1);
  // A non-empty folder is refused, and left alone.
  EXPECT_THROW(Synthesize(Tiny(out), nullptr), Error);
  EXPECT_TRUE(fs::exists(out / "take.json"));
}

// take.json names who is filmed (subject_id: one id per template, seed and subject error,
// which decide the true subject) and marks a range-of-motion trial, so that `process` can
// pair a take with its subject's trial.
TEST(SynthesizeTest, TakeJsonNamesTheSubjectAndTheTrial) {
  SynthOptions a = Tiny(TempDir("who_a")), b = Tiny(TempDir("who_b"));
  b.subject_error_pct = 5;
  Synthesize(a, nullptr);
  Synthesize(b, nullptr);
  const auto ja = ReadJsonFile(a.out / "take.json"), jb = ReadJsonFile(b.out / "take.json");
  EXPECT_EQ(ja.at("subject_id"), "leg");  // the template itself, whatever the seed
  EXPECT_EQ(jb.at("subject_id"), "leg-seed3-error5");
  EXPECT_FALSE(ja.contains("trial"));
  SynthOptions rom = Tiny(TempDir("who_rom"));
  rom.scene = "human-rom";
  rom.frames = 1;
  rom.calib_frames = 0;
  Synthesize(rom, nullptr);
  const auto jr = ReadJsonFile(rom.out / "take.json");
  EXPECT_EQ(jr.at("trial"), "range-of-motion");
  EXPECT_EQ(jr.at("subject_id"), "human-walk");  // human-walk's subject
}

TEST(SynthesizeTest, SameSeedSameBytesWhateverTheThreads) {
  SynthOptions a = Tiny(TempDir("det_a")), b = Tiny(TempDir("det_b")), c = Tiny(TempDir("det_c"));
  a.threads = 1;
  b.threads = 3;
  c.seed = 4;
  Synthesize(a, nullptr);
  Synthesize(b, nullptr);
  Synthesize(c, nullptr);
  auto ta = ReadTree(a.out), tb = ReadTree(b.out), tc = ReadTree(c.out);
  for (auto* t : {&ta, &tb, &tc}) t->erase("truth/timing.json");  // wall-clock times
  ASSERT_EQ(ta.size(), tb.size());
  for (const auto& [name, bytes] : ta) EXPECT_TRUE(tb[name] == bytes) << name;
  EXPECT_NE(ta["cameras.json"], tc["cameras.json"]);
  EXPECT_NE(ta["video/cam00/000000.png"], tc["video/cam00/000000.png"]);
  EXPECT_EQ(ta["truth/motion.csv"], tc["truth/motion.csv"]);  // the seed moves the cameras only
}

TEST(SynthesizeTest, RealisticWritesH264) {
  SynthOptions a = Tiny(TempDir("mp4_a")), b = Tiny(TempDir("mp4_b"));
  a.preset = b.preset = "realistic";
  b.threads = 1;
  // Each take is written by its own process, as `muybridge synth` writes one. Separate
  // `muybridge synth --threads 1` and `--threads 2` runs give byte-identical mp4s on an idle
  // machine, but in one process, and in separate ones under a parallel ctest run, the x264
  // writer's output for the second camera came out with other bits (decoded frames 0.8-1.0
  // grey levels apart on the noisy realistic frames), so decoded frames are compared within
  // 1.5 grey levels (mean absolute). Clean PNG takes are compared byte for byte above.
  for (const SynthOptions* o : {&a, &b}) {
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      int code = 0;
      try {
        Synthesize(*o, nullptr);
      } catch (...) {
        code = 1;
      }
      _exit(code);
    }
    int status = 0;
    ASSERT_EQ(waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "Synthesize failed for " << o->out;
  }
  for (const char* cam : {"cam00", "cam01"}) {
    const fs::path p = a.out / "video" / (std::string(cam) + ".mp4");
    ASSERT_TRUE(fs::exists(p));
    FrameSource src(a.out / "video", cam), src_b(b.out / "video", cam);
    cv::Mat grey, grey_b;
    int n = 0;
    while (src.Next(&grey)) {
      ASSERT_TRUE(src_b.Next(&grey_b));
      // The same frames went in; the decoded frames agree. (Byte identity of the .mp4 is
      // not asserted: it held when run alone but not once under a parallel ctest run.)
      EXPECT_LT(cv::norm(grey, grey_b, cv::NORM_L1) / grey.total(), 1.5) << cam << " frame " << n;
      ++n;
    }
    EXPECT_EQ(n, 3);
  }
}

TEST(SynthesizeTest, OptionsAreChecked) {
  SynthOptions o = Tiny("somewhere");
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.scene = "human-jog";
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_EQ(why,
            "unknown scene 'human-jog'; available: leg, human-walk, human-run, human-rom, "
            "horse-gallop");
  o = Tiny("somewhere");
  o.rig = "muybridge-line";  // two cameras cannot make two lines of two
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("at least 4 cameras"), std::string::npos);
  o = Tiny("somewhere");
  o.preset = "grainy";
  EXPECT_FALSE(o.IsValid(&why));
  o = Tiny("somewhere");
  o.preset = "realistic";
  o.width = 161;
  EXPECT_FALSE(o.IsValid(&why));
  o = Tiny("");
  EXPECT_FALSE(o.IsValid(&why));
  o = Tiny("somewhere");
  o.frames = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_THROW(Synthesize(o, nullptr), Error);
}

}  // namespace
}  // namespace muybridge::synth
