// Multi-camera calibration on a synthetic ring: a board moves through the volume (and lies
// still on the ground for 20 frames); its tag corners are projected with Camera::Project,
// with 0.2 px noise and a few gross outliers, and Calibrate must recover the rig.
#include "muybridge/capture/calibration.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <map>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "muybridge/capture/io.h"

namespace muybridge {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kNoisePx = 0.2;  // per image coordinate
constexpr int kFrames = 150;
constexpr int kGroundFirst = 70, kGroundLast = 89;  // the board lies still on the ground

Eigen::Matrix3d LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target) {
  const Eigen::Vector3d forward = (target - center).normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d R;  // cam_from_world: rows are the camera's axes in the world
  R.row(0) = right;
  R.row(1) = down;
  R.row(2) = forward;
  return R;
}

// Camera "cam<i>" (two digits), 1280 x 720, with focal lengths fx, fy, principal point
// (cx, cy) and distortion `dist`, at `center` in the world looking at `target`.
Camera TestCamera(int i, double fx, double fy, double cx, double cy, std::vector<double> dist,
                  const Eigen::Vector3d& center, const Eigen::Vector3d& target) {
  Camera cam;
  char name[16];
  std::snprintf(name, sizeof(name), "cam%02d", i);
  cam.name = name;
  cam.width = 1280;
  cam.height = 720;
  cam.K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  cam.dist = std::move(dist);
  cam.R = LookAt(center, target);
  cam.t = -cam.R * center;
  return cam;
}

// Cameras on a 3.2 m ring, 2.0-2.4 m high (looking down, as mocap cameras are mounted), each
// with its own lens.
Rig TruthRig(int count, double k3) {
  Rig rig;
  for (int i = 0; i < count; ++i) {
    const double fx = 1100 + 40 * std::sin(1.7 * i);
    const double fy = fx * (1 + 0.002 * ((i % 3) - 1));
    // k1 spans -0.2 .. +0.2 over the ring; small k2 and tangential terms; k3 up to `k3`.
    const double k1 = 0.2 * std::cos(kPi * i / (count - 1));
    const double a = 2 * kPi * i / count + 0.05 * std::sin(3.0 * i);
    rig.cameras.push_back(TestCamera(
        i, fx, fy, 640 + 9 * std::cos(1.3 * i), 360 + 7 * std::sin(0.7 * i),
        {k1, 0.03 * std::sin(2.3 * i), 4e-4 * std::cos(i), -3e-4 * std::sin(1.1 * i),
         k3 * std::cos(0.9 * i)},
        Eigen::Vector3d(3.2 * std::cos(a), 2.0 + 0.2 * (i % 3), 3.2 * std::sin(a)),
        Eigen::Vector3d(0.1 * std::sin(i), 0.7 + 0.05 * std::cos(i), 0.1 * std::cos(2.0 * i))));
  }
  return rig;
}

// world_from_board at a frame: still and face up (identity) on the ground for the ground
// frames; else moving through the volume, turning about the vertical twice, tilted between
// 25 and 85 degrees from lying face up, rolled a little.
Eigen::Isometry3d BoardPose(int frame) {
  if (frame >= kGroundFirst && frame <= kGroundLast) return Eigen::Isometry3d::Identity();
  const double u = double(frame) / kFrames;
  // Sweeps out to 1.6 m from the centre and 0.2-1.8 m high, so that the board reaches the
  // edges of every camera's image (as a user sweeps it through the whole volume).
  const double r = 1.6 * std::abs(std::sin(2 * kPi * 2.5 * u));
  const double theta = 2 * kPi * 3.3 * u;
  const Eigen::Vector3d p(r * std::cos(theta), 1.0 + 0.8 * std::sin(2 * kPi * 4.1 * u),
                          r * std::sin(theta));
  const double yaw = 2 * 2 * kPi * u;
  const double tilt = (55 + 30 * std::sin(2 * kPi * 3.3 * u)) * kPi / 180;
  const double roll = 20 * std::sin(2 * kPi * 2.7 * u) * kPi / 180;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX()) *
                Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitY()))
                   .toRotationMatrix();
  T.translation() = p;
  return T;
}

// The tag's corners in camera `cam` for the board at `world_from_board`, when the tag is
// inside the image, facing the camera within 75 degrees and at least 12 px large.
bool SeeTag(const Camera& cam, const BoardSpec& board, const Eigen::Isometry3d& world_from_board,
            int tag, std::array<Eigen::Vector2d, 4>* corners) {
  const Eigen::Vector3d center = world_from_board * board.TagCenterInBoard(tag);
  // The tag's own normal: board +y on the front, -y on the back of a two-faced board.
  const Eigen::Vector3d normal =
      world_from_board.rotation() * board.BoardFromTag(tag).linear().col(2);
  const Eigen::Vector3d to_cam = (cam.center_in_world() - center).normalized();
  if (normal.dot(to_cam) < std::cos(75 * kPi / 180)) return false;
  for (int k = 0; k < 4; ++k) {
    Eigen::Vector2d& px = (*corners)[k];
    if (!cam.Project(world_from_board * board.CornerInBoard(tag, k), &px)) return false;
    if (px.x() < 1 || px.y() < 1 || px.x() > cam.width - 2 || px.y() > cam.height - 2) return false;
  }
  for (int k = 0; k < 4; ++k)
    if (((*corners)[k] - (*corners)[(k + 1) % 4]).norm() < 12) return false;
  return true;
}

struct Synthetic {
  Rig truth;
  BoardSpec board;
  std::vector<BoardObservation> obs;
  std::vector<std::string> names;
  std::vector<cv::Size> sizes;
  std::vector<std::pair<int, int>> outlier_views;  // (camera, frame) of gross outlier views
  int wrong_tags = 0;                              // tags with their corners misnumbered

  void AddCamera(const Camera& cam) {
    truth.cameras.push_back(cam);
    names.push_back(cam.name);
    sizes.emplace_back(cam.width, cam.height);
  }
};

// The board of the synthetic takes: 5 x 7 tags of 8 cm with 2 cm gaps (70 x 50 cm), ids
// from 300.
BoardSpec TestBoard() {
  BoardSpec b;
  b.rows = 5;
  b.cols = 7;
  b.tag_size = 0.08;
  b.gap = 0.02;
  b.first_id = 300;
  return b;
}

// The tags camera `c` sees of the board at `world_from_board`, with noise.
std::vector<BoardObservation> ViewOf(const Synthetic& s, int c, int frame,
                                     const Eigen::Isometry3d& world_from_board, std::mt19937* rng) {
  std::normal_distribution<double> noise(0.0, kNoisePx);
  std::vector<BoardObservation> view;
  for (const int id : s.board.TagIds()) {
    BoardObservation ob;
    ob.camera = c;
    ob.frame = frame;
    ob.tag = id;
    if (!SeeTag(s.truth.cameras[c], s.board, world_from_board, ob.tag, &ob.corners)) continue;
    for (auto& p : ob.corners) p += Eigen::Vector2d(noise(*rng), noise(*rng));
    view.push_back(ob);
  }
  return view;
}

// A board of 5 x 7 tags of 8 cm (2 cm gaps: 70 x 50 cm), 150 frames, 0.2 px noise, and with
// `outliers` gross outliers in views with at least 8 tags: two views with 6 px noise, two
// views of a camera out of sync (the board of two frames later), three tags numbered wrongly.
Synthetic MakeSynthetic(int cameras, unsigned seed, bool outliers, double k3 = 0.0) {
  Synthetic s;
  for (const Camera& c : TruthRig(cameras, k3).cameras) s.AddCamera(c);
  s.board = TestBoard();
  std::mt19937 rng(seed);
  std::map<std::pair<int, int>, std::vector<BoardObservation>> views;  // (camera, frame)
  // Outliers go into views of moving frames with at least 8 tags, in frames where at least
  // four cameras see 8 tags or more: with only one good view beside it, which of two
  // disagreeing views is the outlier cannot be told.
  std::vector<std::pair<int, int>> candidates;
  for (int f = 0; f < kFrames; ++f) {
    std::vector<int> good;
    for (int c = 0; c < cameras; ++c) {
      auto v = ViewOf(s, c, f, BoardPose(f), &rng);
      if (v.size() >= 8) good.push_back(c);
      if (!v.empty()) views[{c, f}] = std::move(v);
    }
    if (good.size() >= 4 && (f < kGroundFirst - 3 || f > kGroundLast) && f + 2 < kFrames)
      for (int c : good) candidates.emplace_back(c, f);
  }
  if (!outliers) candidates.clear();
  if (outliers && candidates.size() < 7) ADD_FAILURE() << "no room for the outliers";
  if (candidates.size() < 7) candidates.clear();
  std::shuffle(candidates.begin(), candidates.end(), rng);
  std::normal_distribution<double> gross(0.0, 6.0);
  const int planted = candidates.empty() ? 0 : 7;
  for (int i = 0; i < std::min(planted, 2); ++i) {  // noisy
    for (auto& ob : views[candidates[i]])
      for (auto& p : ob.corners) p += Eigen::Vector2d(gross(rng), gross(rng));
    s.outlier_views.push_back(candidates[i]);
  }
  for (int i = 2; i < std::min(planted, 4);
       ++i) {  // out of sync: what the camera saw two frames later
    const auto [c, f] = candidates[i];
    auto v = ViewOf(s, c, f, BoardPose(f + 2), &rng);
    if (v.size() >= 4) s.outlier_views.push_back(candidates[i]);
    views[candidates[i]] = std::move(v);
  }
  for (int i = 4; i < planted; ++i) {  // one tag's corner numbering off by one
    auto& ob = views[candidates[i]].front();
    std::rotate(ob.corners.begin(), ob.corners.begin() + 1, ob.corners.end());
    ++s.wrong_tags;
  }
  for (const auto& [key, v] : views) s.obs.insert(s.obs.end(), v.begin(), v.end());
  return s;
}

const Synthetic& Ring8() {
  static const Synthetic s = MakeSynthetic(8, 7, true);
  return s;
}

// The largest distance (pixels) between where `est` and `truth` project points of the capture
// volume (a 0.3 m grid, 2.4 x 1.8 x 2.4 m) that the true camera sees within `margin` pixels of
// the image's border: what triangulation feels of the whole camera model, where k1, k2, k3
// trade off against each other and the principal point against the rotation.
double VolumeReprojectionErrorPx(const Camera& est, const Camera& truth, double margin) {
  double worst = 0;
  for (double y = 0.0; y <= 1.81; y += 0.3)
    for (double z = -1.2; z <= 1.21; z += 0.3)
      for (double x = -1.2; x <= 1.21; x += 0.3) {
        Eigen::Vector2d pe, pt;
        if (!truth.Project(Eigen::Vector3d(x, y, z), &pt) || pt.x() < margin || pt.y() < margin ||
            pt.x() > truth.width - 1 - margin || pt.y() > truth.height - 1 - margin)
          continue;
        if (!est.Project(Eigen::Vector3d(x, y, z), &pe)) return 1e9;
        worst = std::max(worst, (pe - pt).norm());
      }
  return worst;
}

double RotationErrorDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle() * 180 / kPi;
}

double CenterErrorMm(const Camera& est, const Camera& truth) {
  return (est.center_in_world() - truth.center_in_world()).norm() * 1000;
}

// The one-line message of the Error that Calibrate (default options) throws for these
// observations of `s`'s cameras and `board`; a failure, and "", when it throws none.
std::string CalibrateError(const Synthetic& s, const std::vector<BoardObservation>& obs,
                           const BoardSpec& board) {
  try {
    Calibrate(obs, s.names, s.sizes, board, CalibrationOptions{}, nullptr);
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return "";
}

TEST(Calibration, RecoversSyntheticRing) {
  const Synthetic& s = Ring8();
  CalibrationOptions options;
  options.num_threads = 2;
  CalibrationSummary summary;
  const auto start = std::chrono::steady_clock::now();
  const Rig rig = Calibrate(s.obs, s.names, s.sizes, s.board, options, &summary);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("%s", summary.BriefReport().c_str());
  ASSERT_EQ(rig.cameras.size(), s.truth.cameras.size());

  double max_center_mm = 0, max_rot_deg = 0, max_f_rel = 0, max_c_px = 0, max_k1 = 0;
  double max_volume_px = 0;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& est = rig.cameras[i];
    const Camera& tru = s.truth.cameras[i];
    EXPECT_EQ(est.name, tru.name);
    EXPECT_EQ(est.width, 1280);
    EXPECT_EQ(est.height, 720);
    ASSERT_EQ(est.dist.size(), 5u);
    const double center_mm = CenterErrorMm(est, tru);
    const double rot_deg = RotationErrorDeg(est.R, tru.R);
    std::printf("  %s: centre %.3f mm, rotation %.4f deg, fx %+.2f fy %+.2f cx %+.2f cy %+.2f px\n",
                est.name.c_str(), center_mm, rot_deg, est.K(0, 0) - tru.K(0, 0),
                est.K(1, 1) - tru.K(1, 1), est.K(0, 2) - tru.K(0, 2), est.K(1, 2) - tru.K(1, 2));
    max_center_mm = std::max(max_center_mm, center_mm);
    max_rot_deg = std::max(max_rot_deg, rot_deg);
    const double volume_px = VolumeReprojectionErrorPx(est, tru, 0);
    max_volume_px = std::max(max_volume_px, volume_px);
    EXPECT_LT(volume_px, 0.5) << est.name;  // worst seen 0.15 px
    // Issue 4's acceptance: every centre within 5 mm, every rotation within 0.1 degrees
    // (over 12 seeds the worst seen were 1.3 mm and 0.058 degrees).
    EXPECT_LT(center_mm, 5.0) << est.name;
    EXPECT_LT(rot_deg, 0.1) << est.name;
    for (int k = 0; k < 2; ++k) {
      const double rel = std::abs(est.K(k, k) / tru.K(k, k) - 1);
      const double dc = std::abs(est.K(k, 2) - tru.K(k, 2));
      max_f_rel = std::max(max_f_rel, rel);
      max_c_px = std::max(max_c_px, dc);
      EXPECT_LT(rel, 0.002) << est.name;  // focal lengths within 0.2 % (worst seen 0.035 %)
      EXPECT_LT(dc, 2.0) << est.name;     // principal point within 2 px (worst seen 1.2 px)
    }
    max_k1 = std::max(max_k1, std::abs(est.dist[0] - tru.dist[0]));
    EXPECT_NEAR(est.dist[0], tru.dist[0], 0.01) << est.name;  // worst seen 0.0024
    EXPECT_NEAR(est.dist[1], tru.dist[1], 0.03) << est.name;
    EXPECT_EQ(est.dist[4], 0.0);  // fix_k3
    // The reprojection of the used corners is the noise: 0.2 px per axis, 0.28 px per corner.
    EXPECT_GT(summary.cameras[i].rms_px, 0.25) << est.name;
    EXPECT_LT(summary.cameras[i].rms_px, 0.3) << est.name;
    EXPECT_GT(summary.cameras[i].views_used, 50) << est.name;
  }
  // Scale, from the board alone: the ring's diameter within 0.2 % (acceptance).
  const double d_est = (rig.cameras[0].center_in_world() - rig.cameras[4].center_in_world()).norm();
  const double d_tru =
      (s.truth.cameras[0].center_in_world() - s.truth.cameras[4].center_in_world()).norm();
  EXPECT_LT(std::abs(d_est / d_tru - 1), 0.002);
  EXPECT_LE(summary.rms_px, 0.3);  // acceptance: reprojection_rms_px <= 0.3

  // Every gross outlier view is dropped, and hardly any good one; so are the misnumbered tags.
  int dropped = 0, tags_dropped = 0;
  for (const auto& c : summary.cameras) dropped += c.views_dropped, tags_dropped += c.tags_dropped;
  EXPECT_EQ(dropped, static_cast<int>(summary.dropped_views.size()));
  for (const auto& v : s.outlier_views)
    EXPECT_NE(std::find(summary.dropped_views.begin(), summary.dropped_views.end(), v),
              summary.dropped_views.end())
        << "cam " << v.first << " frame " << v.second;
  EXPECT_LE(dropped, static_cast<int>(s.outlier_views.size()) + 2);
  EXPECT_GE(tags_dropped, s.wrong_tags);
  EXPECT_LE(tags_dropped, s.wrong_tags + 4);
  // The still board on the ground is found (a frame at either end may be lost to noise).
  EXPECT_LE(summary.ground_first_frame, kGroundFirst + 1);
  EXPECT_GE(summary.ground_first_frame, kGroundFirst);
  EXPECT_GE(summary.ground_last_frame, kGroundLast - 1);
  EXPECT_LE(summary.ground_last_frame, kGroundLast);
  std::printf(
      "measured: max centre error %.3f mm, max rotation error %.4f deg, max focal error %.4f %%, "
      "max principal point error %.3f px, max k1 error %.4f, scale error %.4f %%, rms %.3f px, "
      "max volume reprojection error %.3f px, %zu outlier views planted, %d dropped, "
      "%d misnumbered tags planted, %d dropped, %.1f s\n",
      max_center_mm, max_rot_deg, 100 * max_f_rel, max_c_px, max_k1,
      100 * std::abs(d_est / d_tru - 1), summary.rms_px, max_volume_px, s.outlier_views.size(),
      dropped, s.wrong_tags, tags_dropped, seconds);
}

// The full model (k3 estimated) on lenses that have a k3: six cameras, no outliers.
TEST(Calibration, EstimatesK3WhenAsked) {
  const Synthetic s = MakeSynthetic(6, 5, false, 0.05);
  CalibrationOptions options;
  options.fix_k3 = false;
  options.num_threads = 2;
  CalibrationSummary summary;
  const Rig rig = Calibrate(s.obs, s.names, s.sizes, s.board, options, &summary);
  double max_center_mm = 0, max_rot_deg = 0, max_lens_px = 0;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& est = rig.cameras[i];
    const Camera& tru = s.truth.cameras[i];
    max_center_mm = std::max(max_center_mm, CenterErrorMm(est, tru));
    max_rot_deg = std::max(max_rot_deg, RotationErrorDeg(est.R, tru.R));
    EXPECT_NE(est.dist[4], 0.0);
    // Away from the image's border (100 px): at the border, where the board never went, a
    // free k3 extrapolates poorly (2.6 px seen in one camera; 0.15 px with k3 fixed).
    const double worst_px = VolumeReprojectionErrorPx(est, tru, 100);
    EXPECT_LT(worst_px, 1.0) << est.name;  // worst seen 0.40 px
    max_lens_px = std::max(max_lens_px, worst_px);
  }
  EXPECT_LT(max_center_mm, 5.0);
  EXPECT_LT(max_rot_deg, 0.1);
  EXPECT_LT(summary.rms_px, 0.3);
  std::printf(
      "measured (k3 free): max centre error %.3f mm, max rotation error %.4f deg, max "
      "reprojection error over the volume %.3f px, rms %.3f px\n",
      max_center_mm, max_rot_deg, max_lens_px, summary.rms_px);
}

// Two lines of 3 cameras facing each other across a 6 m track (the muybridge-line rig's
// shape): the board, upright between them and walked along the track, shows its front to one
// line and its back to the other. With tags on the back the lines are linked and the rig is
// recovered; without them (the same frames, the back's tags unseen) the graph falls apart.
TEST(Calibration, TwoFacedBoardLinksFacingLines) {
  Synthetic s;
  s.board = TestBoard();
  s.board.back_first_id = 335;
  s.board.thickness = 0.01;
  for (int i = 0; i < 6; ++i) {
    const double fx = 1000 + 30 * std::sin(1.3 * i);
    const double side = i < 3 ? -1 : 1, z = 1.5 * (i % 3);
    s.AddCamera(TestCamera(i, fx, fx, 640 + 6 * std::cos(i), 360 + 5 * std::sin(i),
                           {-0.1 + 0.02 * i, 0.01, 2e-4 * std::cos(i), -2e-4 * std::sin(i), 0},
                           Eigen::Vector3d(3.0 * side, 1.6, z), Eigen::Vector3d(0, 0.9, z)));
  }
  std::mt19937 rng(11);
  auto pose = [](int f) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    if (f >= 100) return T;  // 20 frames face up on the ground at the origin
    const double u = f / 100.0;
    // Upright (tilt 90°) with its front towards -x (yaw -90°), turned ±30° and tilted ±20°.
    T.linear() =
        (Eigen::AngleAxisd(-kPi / 2 + 0.5 * std::sin(2 * kPi * 5 * u), Eigen::Vector3d::UnitY()) *
         Eigen::AngleAxisd(kPi / 2 + 0.35 * std::sin(2 * kPi * 7 * u), Eigen::Vector3d::UnitX()))
            .toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.3 * std::sin(2 * kPi * 3 * u),
                                      1.0 + 0.3 * std::sin(2 * kPi * 4 * u), -0.3 + 3.6 * u);
    return T;
  };
  for (int f = 0; f < 120; ++f)
    for (int c = 0; c < 6; ++c) {
      const auto v = ViewOf(s, c, f, pose(f), &rng);
      s.obs.insert(s.obs.end(), v.begin(), v.end());
    }
  int back = 0;
  for (const auto& ob : s.obs) back += s.board.Face(ob.tag) == 1;
  ASSERT_GT(back, 1000);  // the far line sees the back
  CalibrationSummary summary;
  const Rig rig = Calibrate(s.obs, s.names, s.sizes, s.board, CalibrationOptions{}, &summary);
  std::printf("%s", summary.BriefReport().c_str());
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const Camera& est = rig.cameras[i];
    const Camera& tru = s.truth.cameras[i];
    const double center_mm = CenterErrorMm(est, tru);
    const double rot_deg = RotationErrorDeg(est.R, tru.R);
    std::printf("  %s: centre %.3f mm, rotation %.4f deg\n", est.name.c_str(), center_mm, rot_deg);
    // 0.2 px noise: the acceptance's 5 mm and 0.1° with room (the ring test sees 1.3 mm).
    EXPECT_LT(center_mm, 5.0) << est.name;
    EXPECT_LT(rot_deg, 0.1) << est.name;
  }
  EXPECT_LT(summary.rms_px, 0.3);
  // A one-faced board (the back's ids unknown): the far line is cut off from the near one.
  BoardSpec front_only = s.board;
  front_only.back_first_id = -1;
  const std::string what = CalibrateError(s, s.obs, front_only);
  EXPECT_NE(what.find("not connected"), std::string::npos) << what;
}

TEST(Calibration, DisconnectedCameraIsNamed) {
  Synthetic s = Ring8();
  // cam05 films at other times than everybody else: it shares no frame with them.
  for (auto& ob : s.obs)
    if (ob.camera == 5) ob.frame += 100000;
  const std::string what = CalibrateError(s, s.obs, s.board);
  EXPECT_NE(what.find("not connected"), std::string::npos) << what;
  EXPECT_NE(what.find("cam05 cut off"), std::string::npos) << what;
  EXPECT_EQ(what.find('\n'), std::string::npos) << what;
}

TEST(Calibration, InputErrors) {
  const Synthetic& s = Ring8();
  CalibrationOptions bad;
  bad.outlier_factor = 0.5;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_TRUE(CalibrationOptions{}.IsValid(&why)) << why;
  EXPECT_THROW(Calibrate(s.obs, s.names, s.sizes, s.board, bad, nullptr), Error);
  std::vector<cv::Size> sizes = s.sizes;
  sizes.pop_back();
  EXPECT_THROW(Calibrate(s.obs, s.names, sizes, s.board, CalibrationOptions{}, nullptr), Error);
  std::vector<BoardObservation> obs = {s.obs.front()};
  obs[0].camera = 8;
  const std::string what = CalibrateError(s, obs, s.board);
  EXPECT_NE(what.find("camera index 8"), std::string::npos) << what;
}

// Without the still board on the ground there is no world frame: a clear error.
TEST(Calibration, NoGroundIsAnError) {
  Synthetic s = MakeSynthetic(3, 11, false);
  std::vector<BoardObservation> moving;
  for (const auto& ob : s.obs)
    if (ob.frame < kGroundFirst || ob.frame > kGroundLast) moving.push_back(ob);
  const std::string what = CalibrateError(s, moving, s.board);
  EXPECT_NE(what.find("no still board on the ground"), std::string::npos) << what;
}

// The tangential prior acts on p1, p2 only as far as its sigma says: a very tight one holds
// them at 0, none lets them go to the truth (|p| up to 4e-4 here); a negative one is invalid.
TEST(Calibration, TangentialPrior) {
  const Synthetic s = MakeSynthetic(6, 13, false);
  CalibrationOptions options;
  options.num_threads = 2;
  options.tangential_prior = -1;
  EXPECT_FALSE(options.IsValid(nullptr));
  options.tangential_prior = 1e-7;
  const Rig tight = Calibrate(s.obs, s.names, s.sizes, s.board, options, nullptr);
  options.tangential_prior = 0;
  const Rig none = Calibrate(s.obs, s.names, s.sizes, s.board, options, nullptr);
  for (size_t i = 0; i < s.truth.cameras.size(); ++i) {
    const Camera& tru = s.truth.cameras[i];
    for (int k = 2; k < 4; ++k) {
      EXPECT_LT(std::abs(tight.cameras[i].dist[k]), 2e-5) << tru.name;  // held at 0
      // Free: within 5e-4 of the truth (worst seen 2.8e-4: p trades against the rotation and
      // principal point at 0.2 px noise).
      EXPECT_NEAR(none.cameras[i].dist[k], tru.dist[k], 5e-4) << tru.name;
    }
  }
}

}  // namespace
}  // namespace muybridge
