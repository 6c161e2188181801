// Tests of the tracking module: tag detection conventions (DESIGN.md §2), triangulation,
// the CSV/TRC files, TrackTake (full-frame and temporal), detection filters, gap filling,
// single-view observations and frame offsets.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <thread>
#include <tuple>

#include "muybridge/capture/io.h"
#include "muybridge/tracking/apriltag.h"
#include "muybridge/tracking/guided.h"
#include "muybridge/tracking/offsets.h"
#include "muybridge/tracking/tracks.h"
#include "muybridge/tracking/trajectories.h"
#include "track_internal.h"

namespace muybridge::tracking {
namespace {

// An upright tag, each cell `scale` pixels (nearest neighbour), with its top-left pixel at
// (x0, y0) in a white w×h image.
cv::Mat RenderUpright(const std::string& family, int id, int scale, int x0, int y0, int w, int h) {
  cv::Mat tag = TagImage(family, id), big;
  cv::resize(tag, big, cv::Size(), scale, scale, cv::INTER_NEAREST);
  cv::Mat image(h, w, CV_8UC1, cv::Scalar(255));
  big.copyTo(image(cv::Rect(x0, y0, big.cols, big.rows)));
  return image;
}

// Corners of the black square of an upright tag rendered as above, in OpenCV pixels, in
// the order the brief states: 0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left.
// A square covering pixels a..b has its edges at a-0.5 and b+0.5.
std::array<cv::Point2d, 4> UprightCorners(const std::string& family, int scale, int x0, int y0) {
  const int n = TagImage(family, 0).cols, cells = TagBlackCells(family);
  const int first = (n - cells) / 2;
  const double a = first * scale - 0.5, b = (first + cells) * scale - 0.5;
  return {cv::Point2d(x0 + a, y0 + b), cv::Point2d(x0 + b, y0 + b), cv::Point2d(x0 + b, y0 + a),
          cv::Point2d(x0 + a, y0 + a)};
}

TEST(AprilTag, TagImageHasWhiteBorderAndBlackSquare) {
  cv::Mat im = TagImage("tag36h11", 0);
  ASSERT_EQ(im.rows, 10);
  ASSERT_EQ(im.cols, 10);
  EXPECT_EQ(TagBlackCells("tag36h11"), 8);
  EXPECT_EQ(TagBlackCells("tag25h9"), 7);
  EXPECT_EQ(TagBlackCells("tag16h5"), 6);
  for (int i = 0; i < 10; ++i) {
    EXPECT_EQ(im.at<uint8_t>(0, i), 255);
    EXPECT_EQ(im.at<uint8_t>(9, i), 255);
    EXPECT_EQ(im.at<uint8_t>(i, 0), 255);
    EXPECT_EQ(im.at<uint8_t>(i, 9), 255);
  }
  for (int i = 1; i < 9; ++i) {
    EXPECT_EQ(im.at<uint8_t>(1, i), 0);
    EXPECT_EQ(im.at<uint8_t>(8, i), 0);
    EXPECT_EQ(im.at<uint8_t>(i, 1), 0);
    EXPECT_EQ(im.at<uint8_t>(i, 8), 0);
  }
  EXPECT_THROW(TagImage("tag36h11", 587), Error);
  EXPECT_THROW(TagImage("aruco", 0), Error);
  EXPECT_THROW(TagBlackCells("nope"), Error);
}

TEST(AprilTag, UnknownFamilyAndBadOptionsThrow) {
  DetectorOptions options;
  options.family = "tag99h99";
  std::string error;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_THROW(AprilTagDetector{options}, Error);
  options = DetectorOptions();
  options.quad_decimate = 0.5;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_TRUE(DetectorOptions().IsValid(&error));
}

// The axis-aligned, nearest-neighbour tag, numbered 0 bottom-left, 1 bottom-right,
// 2 top-right, 3 top-left (the tag frame of ik::Marker: corner 0 at (-s/2, -s/2), y up).
// Tolerance 0.25 px: on hard, aliased steps the library's corners sit up to 0.21 px off
// per axis, 0.30 px in distance (a shift of about -0.125 px in x and y plus scatter), while
// on anti-aliased images (WarpedTagKeepsCornerNumbers) they are within 0.06 px.
constexpr double kHardEdgeTolPx = 0.25;
TEST(AprilTag, UprightTagCornersInOpenCvPixels) {
  double worst = 0;
  for (const std::string family : {"tag36h11", "tag25h9", "tag16h5", "tagStandard41h12"}) {
    SCOPED_TRACE(family);
    DetectorOptions options;
    options.family = family;
    AprilTagDetector detector(options);
    const int id = 7, scale = 20, x0 = 123, y0 = 87;
    cv::Mat image = RenderUpright(family, id, scale, x0, y0, 640, 480);
    std::vector<TagDetection> found = detector.Detect(image);
    ASSERT_EQ(found.size(), 1u);
    EXPECT_EQ(found[0].id, id);
    EXPECT_EQ(found[0].hamming, 0);
    const auto expected = UprightCorners(family, scale, x0, y0);
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR(found[0].corners[k].x, expected[k].x, kHardEdgeTolPx) << "corner " << k;
      EXPECT_NEAR(found[0].corners[k].y, expected[k].y, kHardEdgeTolPx) << "corner " << k;
      worst = std::max(worst, cv::norm(found[0].corners[k] - expected[k]));
    }
    // Corner 0 bottom-left: smallest x and largest y (image y points down).
    EXPECT_LT(found[0].corners[0].x, found[0].corners[1].x);
    EXPECT_GT(found[0].corners[0].y, found[0].corners[3].y);
    EXPECT_GT(found[0].corners[2].x, found[0].corners[3].x);
    const cv::Point2d mid = (expected[0] + expected[2]) * 0.5;
    EXPECT_NEAR(found[0].center.x, mid.x, kHardEdgeTolPx);
    EXPECT_NEAR(found[0].center.y, mid.y, kHardEdgeTolPx);
  }
  std::cout << "[ measured ] hard-edged upright tags: worst corner error " << worst << " px\n";
}

// Detect() views the Mat with its stride: a region of interest of a wider image.
TEST(AprilTag, DetectsInRegionOfInterestWithStride) {
  AprilTagDetector detector{DetectorOptions()};
  const int scale = 12, x0 = 301, y0 = 211;
  cv::Mat image = RenderUpright("tag36h11", 42, scale, x0, y0, 800, 600);
  const cv::Rect roi(250, 150, 301, 257);  // odd width: rows are not contiguous
  cv::Mat view = image(roi);
  ASSERT_FALSE(view.isContinuous());
  std::vector<TagDetection> found = detector.Detect(view);
  ASSERT_EQ(found.size(), 1u);
  EXPECT_EQ(found[0].id, 42);
  const auto expected = UprightCorners("tag36h11", scale, x0 - roi.x, y0 - roi.y);
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(found[0].corners[k].x, expected[k].x, kHardEdgeTolPx) << "corner " << k;
    EXPECT_NEAR(found[0].corners[k].y, expected[k].y, kHardEdgeTolPx) << "corner " << k;
  }
}

// A rotated, perspective-warped tag rendered 4× supersampled (bilinear warp, then area
// averaging): corners keep their numbers whichever way the tag faces, within 0.1 px.
TEST(AprilTag, WarpedTagKeepsCornerNumbers) {
  const std::string family = "tag36h11";
  const int id = 3, scale = 40, ss = 4;
  cv::Mat tag = TagImage(family, id), src;
  cv::resize(tag, src, cv::Size(), scale, scale, cv::INTER_NEAREST);  // 400×400
  const auto src_corners = UprightCorners(family, scale, 0, 0);
  DetectorOptions options;
  AprilTagDetector detector(options);
  double worst = 0;
  for (double angle_deg : {0.0, 35.0, 90.0, 160.0, 250.0}) {
    SCOPED_TRACE(angle_deg);
    // Source (tag pixels) to the low-resolution output: rotate about the tag's centre,
    // scale 0.6, tilt, then place at (320, 240).
    const double a = angle_deg * M_PI / 180;
    cv::Matx33d to_centre(1, 0, -199.5, 0, 1, -199.5, 0, 0, 1);
    cv::Matx33d rotate(0.6 * std::cos(a), -0.6 * std::sin(a), 0, 0.6 * std::sin(a),
                       0.6 * std::cos(a), 0, 0, 0, 1);
    cv::Matx33d tilt(1, 0, 0, 0, 1, 0, 4e-4, -2e-4, 1);
    cv::Matx33d place(1, 0, 320, 0, 1, 240, 0, 0, 1);
    const cv::Matx33d low_from_src = place * tilt * rotate * to_centre;
    // High-resolution pixel p_high relates to low as p_low = (p_high + 0.5)/ss - 0.5.
    const cv::Matx33d high_from_low(ss, 0, 0.5 * (ss - 1), 0, ss, 0.5 * (ss - 1), 0, 0, 1);
    cv::Mat high, image;
    cv::warpPerspective(src, high, cv::Mat(high_from_low * low_from_src),
                        cv::Size(640 * ss, 480 * ss), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                        cv::Scalar(255));
    cv::resize(high, image, cv::Size(640, 480), 0, 0, cv::INTER_AREA);
    std::vector<TagDetection> found = detector.Detect(image);
    ASSERT_EQ(found.size(), 1u);
    EXPECT_EQ(found[0].id, id);
    for (int k = 0; k < 4; ++k) {
      const cv::Vec3d q = low_from_src * cv::Vec3d(src_corners[k].x, src_corners[k].y, 1);
      const cv::Point2d e(q[0] / q[2], q[1] / q[2]);
      const double err = cv::norm(found[0].corners[k] - e);
      worst = std::max(worst, err);
      EXPECT_LT(err, 0.1) << "corner " << k << " found " << found[0].corners[k] << " expected "
                          << e;
    }
  }
  std::cout << "[ measured ] warped tag: worst corner error " << worst << " px\n";
}

// A tag rendered in linear light (4× supersampled, area-averaged, a small tag so that
// edges span few pixels) and encoded with the sRGB curve: the dark square shrinks unless
// the detector linearizes first.
TEST(AprilTag, LinearizingSrgbFramesRemovesTheGammaBias) {
  const int scale = 40, ss = 4;
  cv::Mat tag = TagImage("tag36h11", 9), src;
  cv::resize(tag, src, cv::Size(), scale, scale, cv::INTER_NEAREST);
  const auto src_corners = UprightCorners("tag36h11", scale, 0, 0);
  // 400 px of tag to 36 px in the image (3.6 px per cell), at a sub-pixel offset.
  const cv::Matx33d low_from_src(0.09, 0.012, 100.3, -0.012, 0.09, 80.7, 0, 0, 1);
  const cv::Matx33d high_from_low(ss, 0, 0.5 * (ss - 1), 0, ss, 0.5 * (ss - 1), 0, 0, 1);
  cv::Mat high, linear;
  cv::warpPerspective(src, high, cv::Mat(high_from_low * low_from_src),
                      cv::Size(320 * ss, 240 * ss), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                      cv::Scalar(255));
  cv::resize(high, linear, cv::Size(320, 240), 0, 0, cv::INTER_AREA);
  cv::Mat encode(1, 256, CV_8U);
  for (int i = 0; i < 256; ++i) {
    const double c = i / 255.0;
    encode.at<uint8_t>(i) = cv::saturate_cast<uint8_t>(
        std::lround(255 * (c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1 / 2.4) - 0.055)));
  }
  cv::Mat srgb;
  cv::LUT(linear, encode, srgb);
  auto mean_error = [&](bool linearize) {
    DetectorOptions options;
    options.linearize_srgb = linearize;
    const auto found = AprilTagDetector(options).Detect(srgb);
    EXPECT_EQ(found.size(), 1u);
    if (found.empty()) return 1e9;
    double sum = 0;
    for (int k = 0; k < 4; ++k) {
      const cv::Vec3d q = low_from_src * cv::Vec3d(src_corners[k].x, src_corners[k].y, 1);
      sum += cv::norm(found[0].corners[k] - cv::Point2d(q[0] / q[2], q[1] / q[2]));
    }
    return sum / 4;
  };
  const double raw = mean_error(false), linearized = mean_error(true);
  std::cout << "[ measured ] sRGB-encoded 36 px tag: mean corner error " << raw << " px as is, "
            << linearized << " px linearized\n";
  EXPECT_LT(linearized, 0.1);
  EXPECT_LT(linearized, raw);
}

TEST(AprilTag, MarginAndHammingFilters) {
  cv::Mat image = RenderUpright("tag36h11", 5, 10, 50, 50, 320, 240);
  DetectorOptions options;
  options.min_decision_margin = 1e6;
  EXPECT_TRUE(AprilTagDetector(options).Detect(image).empty());
  // Flip one data cell: hamming 1 passes with max_hamming 1 and is dropped with 0.
  const int first = 1;
  cv::Mat tag = TagImage("tag36h11", 5);
  const int cx = (first + 3) * 10 + 50, cy = (first + 4) * 10 + 50;
  cv::Mat cell = image(cv::Rect(cx, cy, 10, 10));
  cell.setTo(255 - tag.at<uint8_t>(first + 4, first + 3));
  options = DetectorOptions();
  auto found = AprilTagDetector(options).Detect(image);
  ASSERT_EQ(found.size(), 1u);
  EXPECT_EQ(found[0].id, 5);
  EXPECT_EQ(found[0].hamming, 1);
  options.max_hamming = 0;
  EXPECT_TRUE(AprilTagDetector(options).Detect(image).empty());
}

// ---------------------------------------------------------------------------------------
// Triangulation

// A camera at `center` looking at `target`, world Y up, OpenCV axes (x right, y down).
Camera LookAt(const std::string& name, const Eigen::Vector3d& center, const Eigen::Vector3d& target,
              double k1) {
  Camera cam;
  cam.name = name;
  cam.width = 1280;
  cam.height = 720;
  cam.K << 1000, 0, 640, 0, 1000, 360, 0, 0, 1;
  cam.dist = {k1, 0.0, 0.0, 0.0, 0.0};
  const Eigen::Vector3d z = (target - center).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  cam.R.row(0) = x;
  cam.R.row(1) = y;
  cam.R.row(2) = z;
  cam.t = -cam.R * center;
  return cam;
}

// `n` cameras on a ring of radius 4 m at 1.5 m height, looking at (0, 1, 0).
Rig RingRig(int n, double k1) {
  Rig rig;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    rig.cameras.push_back(LookAt("cam" + std::to_string(i),
                                 Eigen::Vector3d(4 * std::cos(a), 1.5, 4 * std::sin(a)),
                                 Eigen::Vector3d(0, 1, 0), k1));
  }
  return rig;
}

struct SyntheticPoints {
  std::vector<Eigen::Vector3d> truth;  // indexed by frame * 4 + corner
  std::vector<Observation2d> obs;
};

// `frames` × 4 corner samples in a 1 m box around (0, 1, 0), projected into every camera
// with Gaussian pixel noise of `sigma_px` (seeded).
SyntheticPoints MakePoints(const Rig& rig, int frames, double sigma_px, unsigned seed) {
  SyntheticPoints s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> box(-0.5, 0.5);
  std::normal_distribution<double> noise(0.0, sigma_px);
  for (int f = 0; f < frames; ++f) {
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d x(box(rng), 1.0 + box(rng), box(rng));
      s.truth.push_back(x);
      for (const Camera& cam : rig.cameras) {
        Eigen::Vector2d px;
        if (!cam.Project(x, &px)) continue;
        Observation2d o;
        o.frame = f;
        o.camera = cam.name;
        o.tag = 11;
        o.corner = k;
        o.u = px.x() + noise(rng);
        o.v = px.y() + noise(rng);
        o.margin = 50;
        s.obs.push_back(o);
      }
    }
  }
  return s;
}

TEST(Triangulate, NoiseFreePointsAreExact) {
  const Rig rig = RingRig(4, -0.1);
  const SyntheticPoints s = MakePoints(rig, 50, 0.0, 1);
  TriangulationSummary summary;
  const auto markers = Triangulate(rig, s.obs, TriangulationOptions(), &summary);
  ASSERT_EQ(markers.size(), 200u);
  EXPECT_EQ(summary.points, 200);
  EXPECT_EQ(summary.dropped, 0);
  EXPECT_EQ(summary.outlier_views, 0);
  for (const Marker3d& m : markers) {
    // 1e-6 m: limited only by the solver's tolerances and undistortion's iterations.
    EXPECT_LT((m.x - s.truth[m.frame * 4 + m.corner]).norm(), 1e-6);
    EXPECT_EQ(m.ncams, 4);
    EXPECT_LT(m.reproj_px, 1e-4);
    EXPECT_EQ(m.tag, 11);
    EXPECT_FALSE(m.filled);
  }
}

TEST(Triangulate, NoisyPointsWithinBounds) {
  const Rig rig = RingRig(6, -0.1);
  const SyntheticPoints s = MakePoints(rig, 500, 0.3, 7);
  TriangulationSummary summary;
  const auto markers = Triangulate(rig, s.obs, TriangulationOptions(), &summary);
  ASSERT_EQ(markers.size(), 2000u);
  double sum_sq = 0, worst = 0;
  for (const Marker3d& m : markers) {
    const double e = (m.x - s.truth[m.frame * 4 + m.corner]).norm();
    sum_sq += e * e;
    worst = std::max(worst, e);
  }
  const double rmse_mm = 1000 * std::sqrt(sum_sq / markers.size());
  std::cout << "[ measured ] 6 cameras, 0.3 px noise: 3D RMSE " << rmse_mm << " mm, worst "
            << 1000 * worst << " mm, reprojection RMS " << summary.reprojection_rms_px
            << " px, outlier views " << summary.outlier_views << "\n";
  // 0.3 px at 4 m with f = 1000 px is 1.2 mm across one ray; six rays spread round the
  // ring give about 1 mm in 3D (measured 1.08 mm).
  EXPECT_LT(rmse_mm, 1.5);
  EXPECT_LT(worst * 1000, 4.5);
  // The RMS pixel distance left by a 3-parameter fit to 12 numbers of σ = 0.3 px:
  // 0.3·sqrt(2)·sqrt(9/12) ≈ 0.367 px.
  EXPECT_GT(summary.reprojection_rms_px, 0.33);
  EXPECT_LT(summary.reprojection_rms_px, 0.40);
  // Normal noise rarely trips the outlier test (threshold max(2 px, 4·median)).
  EXPECT_LT(summary.outlier_views, 5);
}

TEST(Triangulate, OutlierViewIsLeftOut) {
  const Rig rig = RingRig(4, -0.1);
  SyntheticPoints s = MakePoints(rig, 1, 0.0, 3);
  // Move camera 2's view of corner 1 by 40 px.
  int moved = 0;
  for (Observation2d& o : s.obs) {
    if (o.camera == "cam2" && o.corner == 1) {
      o.u += 40;
      ++moved;
    }
  }
  ASSERT_EQ(moved, 1);
  TriangulationSummary summary;
  const auto markers = Triangulate(rig, s.obs, TriangulationOptions(), &summary);
  ASSERT_EQ(markers.size(), 4u);
  EXPECT_EQ(summary.outlier_views, 1);
  EXPECT_EQ(markers[1].corner, 1);
  EXPECT_EQ(markers[1].ncams, 3);
  EXPECT_LT((markers[1].x - s.truth[1]).norm(), 1e-6);
  EXPECT_LT(markers[1].reproj_px, 1e-3);
  EXPECT_EQ(markers[0].ncams, 4);

  // Without enough cameras to leave one out, the inconsistent point is dropped.
  TriangulationOptions strict;
  strict.min_cameras = 4;
  const auto kept = Triangulate(rig, s.obs, strict, &summary);
  EXPECT_EQ(kept.size(), 3u);
  EXPECT_EQ(summary.dropped, 1);
}

// Noise of 0.3 px everywhere and views moved 15-60 px (each with probability 0.15, at most
// two of a sample's six): the moved views are left out and the accuracy is that of the
// clean views.
TEST(Triangulate, ManyOutliersWithNoise) {
  const Rig rig = RingRig(6, -0.1);
  SyntheticPoints s = MakePoints(rig, 250, 0.3, 21);
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> unit(0, 1);
  long moved = 0;
  int moved_in_sample = 0;
  for (size_t i = 0; i < s.obs.size(); ++i) {
    Observation2d& o = s.obs[i];
    if (i == 0 || o.frame != s.obs[i - 1].frame || o.corner != s.obs[i - 1].corner) {
      moved_in_sample = 0;
    }
    if (moved_in_sample < 2 && unit(rng) < 0.15) {
      ++moved_in_sample;
      const double a = 2 * M_PI * unit(rng), d = 15 + 45 * unit(rng);
      o.u += d * std::cos(a);
      o.v += d * std::sin(a);
      ++moved;
    }
  }
  TriangulationSummary summary;
  const auto markers = Triangulate(rig, s.obs, TriangulationOptions(), &summary);
  double sum_sq = 0;
  for (const Marker3d& m : markers) {
    sum_sq += (m.x - s.truth[m.frame * 4 + m.corner]).squaredNorm();
  }
  const double rmse_mm = 1000 * std::sqrt(sum_sq / markers.size());
  std::cout << "[ measured ] " << moved << " outlier views of " << s.obs.size() << ": "
            << summary.outlier_views << " left out, " << markers.size() << " of 1000 kept, 3D RMSE "
            << rmse_mm << " mm\n";
  EXPECT_EQ(markers.size(), 1000u);
  // A few clean views beyond 2 px may be left out too.
  EXPECT_GE(summary.outlier_views, moved);
  EXPECT_LE(summary.outlier_views, moved + 10);
  EXPECT_LT(rmse_mm, 1.6);
  EXPECT_LT(summary.reprojection_rms_px, 0.45);
}

TEST(Triangulate, NeedsMinCamerasAndKnownCameras) {
  const Rig rig = RingRig(3, 0.0);
  SyntheticPoints s = MakePoints(rig, 2, 0.0, 5);
  std::vector<Observation2d> one_camera;
  for (const Observation2d& o : s.obs) {
    if (o.camera == "cam0") one_camera.push_back(o);
  }
  TriangulationSummary summary;
  EXPECT_TRUE(Triangulate(rig, one_camera, TriangulationOptions(), &summary).empty());
  EXPECT_EQ(summary.dropped, 0);
  // Centre rows (corner -1) are not triangulated.
  for (Observation2d& o : s.obs) o.corner = -1;
  EXPECT_TRUE(Triangulate(rig, s.obs, TriangulationOptions(), nullptr).empty());
  s.obs[0].camera = "camX";
  s.obs[0].corner = 0;
  EXPECT_THROW(Triangulate(rig, s.obs, TriangulationOptions(), nullptr), Error);
  TriangulationOptions bad;
  bad.min_cameras = 1;
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
}

// A tracked view 1.5 px off (within the outlier threshold) pulls the point less at a lower
// weight, and not at all when tracked rows are left out.
TEST(Triangulate, TrackedViewsWeighLess) {
  const Rig rig = RingRig(3, 0.0);
  SyntheticPoints s = MakePoints(rig, 20, 0.0, 9);
  for (Observation2d& o : s.obs) {
    if (o.camera == "cam2") {
      o.source = "tracked";
      o.margin = 0;
      o.u += 1.5;
    }
  }
  auto rmse = [&](const TriangulationOptions& options, int* ncams) {
    const auto markers = Triangulate(rig, s.obs, options, nullptr);
    EXPECT_EQ(markers.size(), 80u);
    double sum_sq = 0;
    for (const Marker3d& m : markers)
      sum_sq += (m.x - s.truth[m.frame * 4 + m.corner]).squaredNorm();
    *ncams = markers.empty() ? 0 : markers[0].ncams;
    return std::sqrt(sum_sq / std::max<size_t>(1, markers.size()));
  };
  TriangulationOptions options;
  int ncams = 0;
  options.tracked_weight = 1;
  const double equal = rmse(options, &ncams);
  EXPECT_EQ(ncams, 3);
  options.tracked_weight = 0.25;
  const double lower = rmse(options, &ncams);
  EXPECT_EQ(ncams, 3);
  std::cout << "[ measured ] a tracked view 1.5 px off: 3D RMSE " << 1000 * equal
            << " mm at weight 1, " << 1000 * lower << " mm at 0.25\n";
  EXPECT_LT(lower, 0.5 * equal);
  options.use_tracked = false;
  EXPECT_LT(rmse(options, &ncams), 1e-6);  // two exact views
  EXPECT_EQ(ncams, 2);
  options.tracked_weight = 0;
  std::string error;
  EXPECT_FALSE(options.IsValid(&error));
}

TEST(Triangulate, Throughput) {
  const Rig rig = RingRig(6, -0.1);
  const SyntheticPoints s = MakePoints(rig, 5000, 0.3, 11);  // 20000 corner samples
  TriangulationSummary summary;
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();  // CPU time of every thread of the process
  const auto markers = Triangulate(rig, s.obs, TriangulationOptions(), &summary);
  const double cpu_s = double(std::clock() - c0) / CLOCKS_PER_SEC;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(markers.size(), 20000u);
  std::cout << "[ measured ] triangulation: " << markers.size() / seconds << " points/s wall, "
            << markers.size() / cpu_s << " points per CPU second (6 views "
            << "each, " << std::thread::hardware_concurrency() << " hardware threads)\n";
  // Deterministic: a second run gives the same numbers.
  const auto again = Triangulate(rig, s.obs, TriangulationOptions(), nullptr);
  ASSERT_EQ(again.size(), markers.size());
  for (size_t i = 0; i < markers.size(); i += 97) {
    EXPECT_EQ(again[i].x, markers[i].x);
    EXPECT_EQ(again[i].frame, markers[i].frame);
  }
}

// ---------------------------------------------------------------------------------------
// Files

class TempDir {
 public:
  TempDir() {
    path_ = std::filesystem::temp_directory_path() /
            ("muybridge_tracking_test_" + std::to_string(::getpid()) + "_" +
             std::to_string(counter_++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  const std::filesystem::path& path() const { return path_; }

 private:
  static int counter_;
  std::filesystem::path path_;
};
int TempDir::counter_ = 0;

// `read` throws an Error whose message names `file`.
void ExpectErrorNaming(const std::function<void()>& read, const std::string& file) {
  try {
    read();
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
  }
}

std::string ReadAll(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(Files, Tracks2dRoundTripSorted) {
  TempDir dir;
  std::vector<Observation2d> obs;
  for (int f : {3, 1}) {
    for (const char* cam : {"cam01", "cam00"}) {
      for (int k : {3, -1, 0, 2, 1}) {
        Observation2d o;
        o.frame = f;
        o.camera = cam;
        o.tag = 4;
        o.corner = k;
        o.u = 100.123456789 + k + f;
        o.v = 1234.56789012 - k;
        o.source = k == 2 ? "tracked" : "detected";
        o.margin = 73.25;
        obs.push_back(o);
      }
    }
  }
  const auto path = dir.path() / "tracks2d.csv";
  WriteTracks2dCsv(path, obs);
  const std::string text = ReadAll(path);
  EXPECT_EQ(text.substr(0, text.find('\n')), "frame,camera,tag,corner,u,v,source,margin");
  const auto back = ReadTracks2dCsv(path);
  ASSERT_EQ(back.size(), obs.size());
  EXPECT_TRUE(std::is_sorted(back.begin(), back.end(), [](const auto& a, const auto& b) {
    return std::tie(a.frame, a.camera, a.tag, a.corner) <
           std::tie(b.frame, b.camera, b.tag, b.corner);
  }));
  EXPECT_EQ(back[0].frame, 1);
  EXPECT_EQ(back[0].camera, "cam00");
  EXPECT_EQ(back[0].corner, -1);
  for (const Observation2d& b : back) {
    EXPECT_NEAR(b.u, 100.123456789 + b.corner + b.frame, 1e-6);
    EXPECT_NEAR(b.v, 1234.56789012 - b.corner, 1e-6);
    EXPECT_EQ(b.source, b.corner == 2 ? "tracked" : "detected");
    EXPECT_EQ(b.margin, 73.25);
  }
  // A bad row names the file.
  std::ofstream(dir.path() / "bad.csv") << "frame,camera,tag,corner,u,v,source,margin\n"
                                        << "0,cam00,1,7,1,2,detected,3\n";
  ExpectErrorNaming([&] { ReadTracks2dCsv(dir.path() / "bad.csv"); }, "bad.csv");
}

// truth/tracks2d.csv as the bench and the report read it: views keyed by frame, camera and
// tag, their visibility, corners by number; a bad number names the file.
TEST(Files, TruthTracks2dViews) {
  TempDir dir;
  const auto path = dir.path() / "tracks2d.csv";
  std::ofstream(path) << "frame,camera,tag,corner,u,v,visible\n"
                      << "3,cam01,7,0,10.5,20.25,1\n"
                      << "3,cam01,7,-1,12,22,1\n"
                      << "4,cam00,7,2,-1.5,3,0\n";
  const auto views = ReadTruthTracks2d(path);
  ASSERT_EQ(views.size(), 2u);
  const TruthView& a = views.at(ViewKey{3, "cam01", 7});
  EXPECT_TRUE(a.visible);
  ASSERT_EQ(a.corners.size(), 2u);
  EXPECT_EQ(a.corners.at(0), Eigen::Vector2d(10.5, 20.25));
  EXPECT_EQ(a.corners.at(-1), Eigen::Vector2d(12, 22));
  const TruthView& b = views.at(ViewKey{4, "cam00", 7});
  EXPECT_FALSE(b.visible);
  EXPECT_EQ(b.corners.at(2), Eigen::Vector2d(-1.5, 3));
  std::ofstream(dir.path() / "bad_truth.csv") << "frame,camera,tag,corner,u,v,visible\n"
                                              << "x,cam00,7,0,1,2,1\n";
  ExpectErrorNaming([&] { ReadTruthTracks2d(dir.path() / "bad_truth.csv"); }, "bad_truth.csv");
}

TEST(Files, Markers3dRoundTripAndTrc) {
  TempDir dir;
  std::vector<Marker3d> markers;
  for (int f : {2, 0}) {
    for (int k = 3; k >= 0; --k) {
      if (f == 2 && k == 1) continue;  // missing in frame 2
      Marker3d m;
      m.frame = f;
      m.tag = 9;
      m.corner = k;
      m.x = Eigen::Vector3d(1.23456789012 + k, -0.000123456789012, 2.5 + f);
      m.ncams = 3 + k;
      m.reproj_px = 0.25;
      m.filled = k == 0;
      markers.push_back(m);
    }
  }
  const auto path = dir.path() / "markers3d.csv";
  WriteMarkers3dCsv(path, markers);
  const std::string text = ReadAll(path);
  EXPECT_EQ(text.substr(0, text.find('\n')), "frame,tag,corner,x,y,z,ncams,reproj_px,filled");
  const auto back = ReadMarkers3dCsv(path);
  ASSERT_EQ(back.size(), markers.size());
  EXPECT_EQ(back[0].frame, 0);
  EXPECT_EQ(back[0].corner, 0);
  for (const Marker3d& b : back) {
    // 10 significant digits: relative 5e-11.
    EXPECT_NEAR(b.x.x(), 1.23456789012 + b.corner, 1e-9);
    EXPECT_NEAR(b.x.y(), -0.000123456789012, 1e-13);
    EXPECT_NEAR(b.x.z(), 2.5 + b.frame, 1e-9);
    EXPECT_EQ(b.ncams, 3 + b.corner);
    EXPECT_EQ(b.filled, b.corner == 0);
  }

  const auto trc = dir.path() / "markers.trc";
  WriteTrc(trc, markers, 60, 3);
  std::vector<std::vector<std::string>> lines;
  {
    std::ifstream in(trc);
    std::string line;
    while (std::getline(in, line)) {
      std::vector<std::string> cells;
      std::stringstream ss(line);
      std::string cell;
      while (std::getline(ss, cell, '\t')) cells.push_back(cell);
      if (!line.empty() && line.back() == '\t') cells.push_back("");
      lines.push_back(cells);
    }
  }
  ASSERT_EQ(lines.size(), 6u + 3u);  // 5 header lines, a blank line, 3 frames
  EXPECT_EQ(lines[0][0], "PathFileType");
  EXPECT_EQ(lines[1][0], "DataRate");
  EXPECT_EQ(lines[2][2], "3");  // NumFrames
  EXPECT_EQ(lines[2][3], "4");  // NumMarkers
  EXPECT_EQ(lines[2][4], "mm");
  EXPECT_EQ(lines[3][0], "Frame#");
  EXPECT_EQ(lines[3][2], "tag9_c0");
  EXPECT_EQ(lines[3][5], "tag9_c1");
  EXPECT_EQ(lines[4][2], "X1");
  EXPECT_EQ(lines[4][13], "Z4");
  // Frame 0 (line 6): every marker, in millimetres.
  ASSERT_EQ(lines[6].size(), 2u + 12u);
  EXPECT_EQ(lines[6][0], "1");
  EXPECT_NEAR(std::stod(lines[6][2]), 1234.56789012, 1e-5);
  EXPECT_NEAR(std::stod(lines[6][4]), 2500, 1e-6);
  // Frame 1: no markers, all cells empty; frame 2: tag9_c1 missing.
  ASSERT_EQ(lines[7].size(), 14u);
  for (int i = 2; i < 14; ++i) EXPECT_EQ(lines[7][i], "");
  EXPECT_NEAR(std::stod(lines[7][1]), 1.0 / 60, 1e-9);
  ASSERT_EQ(lines[8].size(), 14u);
  EXPECT_EQ(lines[8][5], "");
  EXPECT_EQ(lines[8][7], "");
  EXPECT_NEAR(std::stod(lines[8][8]), 3234.56789012, 1e-5);
}

// ---------------------------------------------------------------------------------------
// TrackTake

// Writes `frames` PNGs of tags `ids` moving right by 5 px per frame.
void WriteSequence(const std::filesystem::path& dir, const std::vector<int>& ids, int frames) {
  std::filesystem::create_directories(dir);
  for (int f = 0; f < frames; ++f) {
    cv::Mat image(240, 480, CV_8UC1, cv::Scalar(255));
    for (size_t i = 0; i < ids.size(); ++i) {
      cv::Mat tag = TagImage("tag36h11", ids[i]), big;
      cv::resize(tag, big, cv::Size(), 8, 8, cv::INTER_NEAREST);
      big.copyTo(image(cv::Rect(20 + 150 * i + 5 * f, 60, 80, 80)));
    }
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", f);
    cv::imwrite((dir / name).string(), image);
  }
}

TEST(TrackTake, FindsTagsInImageSequences) {
  TempDir dir;
  const auto video = dir.path() / "video";
  WriteSequence(video / "cam00", {1, 2}, 3);
  WriteSequence(video / "cam01", {2, 5}, 4);
  TrackOptions options;
  options.accept_ids = {1, 2};
  TrackSummary summary;
  const auto obs = TrackTake(video, {"cam00", "cam01"}, options, &summary);
  EXPECT_EQ(summary.cameras, 2);
  EXPECT_EQ(summary.frames, 4);
  EXPECT_EQ(summary.detections, 3 * 2 + 4 * 1);
  EXPECT_EQ(summary.rejected, 4);  // tag 5 in cam01's four frames
  EXPECT_GT(summary.timing.decode_s, 0);
  EXPECT_GT(summary.timing.detect_s, 0);
  ASSERT_EQ(obs.size(), 10u * 5u);  // corners 0-3 and the centre
  EXPECT_TRUE(std::is_sorted(obs.begin(), obs.end(), [](const auto& a, const auto& b) {
    return std::tie(a.frame, a.camera, a.tag, a.corner) <
           std::tie(b.frame, b.camera, b.tag, b.corner);
  }));
  for (const Observation2d& o : obs) {
    EXPECT_NE(o.tag, 5);
    EXPECT_EQ(o.source, "detected");
    EXPECT_GT(o.margin, 20);
    if (o.camera == "cam00" && o.tag == 1 && o.corner == 0) {
      // Black square over pixels 28..91 (+5 per frame) and rows 68..131: corner 0 is its
      // bottom-left (27.5 + 5f, 131.5); hard edges, so 0.25 px (see above).
      EXPECT_NEAR(o.u, 27.5 + 5 * o.frame, kHardEdgeTolPx);
      EXPECT_NEAR(o.v, 131.5, kHardEdgeTolPx);
    }
  }
  // Empty accept_ids accepts every id.
  options.accept_ids.clear();
  options.threads = 1;
  const auto all = TrackTake(video, {"cam01"}, options, &summary);
  EXPECT_EQ(summary.detections, 8);
  EXPECT_EQ(summary.rejected, 0);
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("not a muybridge::Error: ") + e.what();
  }
  return "no exception";
}

TEST(TrackTake, BrokenVideosThrowErrorNamingTheFile) {
  TempDir dir;
  const auto video = dir.path() / "video";
  WriteSequence(video / "cam00", {1}, 2);
  {
    std::mt19937 rng(5);
    std::ofstream out(video / "cam02.mp4", std::ios::binary);
    for (int i = 0; i < 4096; ++i) out.put(static_cast<char>(rng() & 0xff));
  }
  WriteSequence(video / "cam03", {1}, 2);
  std::ofstream(video / "cam03" / "000001.png") << "not a png";
  TrackOptions options;
  TrackSummary summary;
  std::string e = ErrorOf([&] { TrackTake(video, {"cam00", "cam01"}, options, &summary); });
  EXPECT_NE(e.find("cam01"), std::string::npos) << e;
  e = ErrorOf([&] { TrackTake(video, {"cam02", "cam00"}, options, &summary); });
  EXPECT_NE(e.find("cam02.mp4"), std::string::npos) << e;
  e = ErrorOf([&] { TrackTake(video, {"cam00", "cam03"}, options, &summary); });
  EXPECT_NE(e.find("000001.png"), std::string::npos) << e;
  e = ErrorOf([&] { TrackTake(dir.path() / "nothing", {"cam00"}, options, &summary); });
  EXPECT_NE(e.find("nothing"), std::string::npos) << e;
}

// ---------------------------------------------------------------------------------------
// Detection filter, edge fitting

TEST(DetectionFilter, RejectsImpossibleQuads) {
  const DetectionFilter filter;  // thresholds only; RejectReason ignores `enabled`
  const cv::Size size(640, 480);
  TagDetection d;
  // An upright 40 px tag as the library numbers it: 0 bottom-left, 1 bottom-right,
  // 2 top-right, 3 top-left (image y down).
  d.corners = {cv::Point2d(100, 140), cv::Point2d(140, 140), cv::Point2d(140, 100),
               cv::Point2d(100, 100)};
  EXPECT_EQ(RejectReason(d, size, filter), "");
  TagDetection cut = d;  // a corner 1 px from the left edge
  for (auto& p : cut.corners) p.x -= 99;
  EXPECT_EQ(RejectReason(cut, size, filter), "border");
  TagDetection mirrored = d;
  std::swap(mirrored.corners[1], mirrored.corners[3]);
  EXPECT_EQ(RejectReason(mirrored, size, filter), "winding");
  TagDetection crossed = d;  // a bow tie
  std::swap(crossed.corners[2], crossed.corners[3]);
  EXPECT_EQ(RejectReason(crossed, size, filter), "winding");
  TagDetection concave = d;
  concave.corners[2] = cv::Point2d(110, 130);
  EXPECT_EQ(RejectReason(concave, size, filter), "winding");
  TagDetection tiny = d;  // 8×8 px: 64 px² < 100
  tiny.corners = {cv::Point2d(100, 108), cv::Point2d(108, 108), cv::Point2d(108, 100),
                  cv::Point2d(100, 100)};
  EXPECT_EQ(RejectReason(tiny, size, filter), "area");
  TagDetection thin = d;  // 90 × 10 px
  thin.corners = {cv::Point2d(100, 110), cv::Point2d(190, 110), cv::Point2d(190, 100),
                  cv::Point2d(100, 100)};
  EXPECT_EQ(RejectReason(thin, size, filter), "edge_ratio");
  TagDetection skewed = d;  // a parallelogram with 14° corners
  skewed.corners = {cv::Point2d(100, 140), cv::Point2d(140, 140), cv::Point2d(300, 100),
                    cv::Point2d(260, 100)};
  EXPECT_EQ(RejectReason(skewed, size, filter), "angle");
}

// A tag whose black square reaches to 1 px from the image edge is found by the detector but
// rejected by the filter (counted apart from ids not accepted).
TEST(DetectionFilter, BorderCutTagIsRejectedInTrackTake) {
  TempDir dir;
  const auto video = dir.path() / "video";
  std::filesystem::create_directories(video / "cam00");
  cv::Mat tag = TagImage("tag36h11", 4), big;
  cv::resize(tag, big, cv::Size(), 8, 8, cv::INTER_NEAREST);  // black square 8..71
  cv::Mat image(240, 320, CV_8UC1, cv::Scalar(255));
  // Black square from x = 1: drop the tag image's first 7 columns (white border).
  big(cv::Rect(7, 0, 73, 80)).copyTo(image(cv::Rect(0, 80, 73, 80)));
  cv::Mat other = RenderUpright("tag36h11", 6, 8, 180, 60, 320, 240);
  cv::min(image, other, image);
  cv::imwrite((video / "cam00" / "000000.png").string(), image);
  TrackOptions options;
  options.threads = 1;
  TrackSummary summary;
  auto obs = TrackTake(video, {"cam00"}, options, &summary);
  ASSERT_EQ(summary.detections, 2) << "precondition: the detector finds the cut tag";
  options.filter.enabled = true;
  obs = TrackTake(video, {"cam00"}, options, &summary);
  EXPECT_EQ(summary.detections, 1);
  EXPECT_EQ(summary.rejected_geometry, 1);
  EXPECT_EQ(summary.rejected, 0);
  ASSERT_EQ(obs.size(), 5u);
  EXPECT_EQ(obs[0].tag, 6);
}

// FitTagEdges on an anti-aliased warped tag: from corners 0.8 px off it lands within
// 0.05 px of the true corners (the detector's own corners: within 0.1 px, above).
TEST(AprilTag, FitTagEdgesRefinesCorners) {
  const int scale = 40, ss = 4;
  cv::Mat tag = TagImage("tag36h11", 3), src;
  cv::resize(tag, src, cv::Size(), scale, scale, cv::INTER_NEAREST);
  const auto src_corners = UprightCorners("tag36h11", scale, 0, 0);
  const double a = 0.4;
  const cv::Matx33d low_from_src(0.1 * std::cos(a), -0.1 * std::sin(a), 150.3, 0.1 * std::sin(a),
                                 0.1 * std::cos(a), 90.6, 1e-5, 0, 1);
  const cv::Matx33d high_from_low(ss, 0, 0.5 * (ss - 1), 0, ss, 0.5 * (ss - 1), 0, 0, 1);
  cv::Mat high, image;
  cv::warpPerspective(src, high, cv::Mat(high_from_low * low_from_src),
                      cv::Size(320 * ss, 240 * ss), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                      cv::Scalar(255));
  cv::resize(high, image, cv::Size(320, 240), 0, 0, cv::INTER_AREA);
  std::array<cv::Point2d, 4> truth, start;
  const cv::Point2d offsets[4] = {{0.8, 0}, {0, -0.8}, {-0.6, 0.5}, {0.5, 0.6}};
  for (int k = 0; k < 4; ++k) {
    const cv::Vec3d q = low_from_src * cv::Vec3d(src_corners[k].x, src_corners[k].y, 1);
    truth[k] = cv::Point2d(q[0] / q[2], q[1] / q[2]);
    start[k] = truth[k] + offsets[k];
  }
  std::array<cv::Point2d, 4> fitted = start;
  ASSERT_TRUE(FitTagEdges(image, &fitted));
  double worst = 0;
  for (int k = 0; k < 4; ++k) worst = std::max(worst, cv::norm(fitted[k] - truth[k]));
  std::cout << "[ measured ] FitTagEdges from 0.8 px off: worst corner error " << worst << " px\n";
  EXPECT_LT(worst, 0.05);
  // Far from any tag it fails and leaves the corners alone.
  std::array<cv::Point2d, 4> nothing = {cv::Point2d(10, 30), cv::Point2d(30, 30),
                                        cv::Point2d(30, 10), cv::Point2d(10, 10)};
  const auto before = nothing;
  EXPECT_FALSE(FitTagEdges(image, &nothing));
  EXPECT_EQ(nothing[0], before[0]);
  // FitKnownTag reads the tag's cells: its own code passes, another id's does not.
  std::array<cv::Point2d, 4> known = start;
  double margin = 0;
  ASSERT_TRUE(FitKnownTag(image, TagImage("tag36h11", 3), 8, &known, &margin));
  for (int k = 0; k < 4; ++k) EXPECT_LT(cv::norm(known[k] - truth[k]), 0.05);
  EXPECT_GT(margin, 50);  // grey levels from the black/white midpoint (255 apart)
  std::array<cv::Point2d, 4> other = start;
  EXPECT_FALSE(FitKnownTag(image, TagImage("tag36h11", 4), 8, &other, nullptr));
  EXPECT_EQ(other[0], start[0]);
  const cv::Point2d centre = QuadCenter(truth);
  const cv::Vec3d c = low_from_src * cv::Vec3d(199.5, 199.5, 1);
  EXPECT_NEAR(centre.x, c[0] / c[2], 1e-6);
  EXPECT_NEAR(centre.y, c[1] / c[2], 1e-6);
}

// DetectScaled at 2 finds the corners of a small tag in the frame's pixels.
TEST(AprilTag, DetectScaledMapsCornersBack) {
  AprilTagDetector detector{DetectorOptions()};
  const int scale = 4, x0 = 101, y0 = 57;  // 4 px per cell: a 32 px black square
  cv::Mat image = RenderUpright("tag36h11", 21, scale, x0, y0, 240, 180);
  const auto expected = UprightCorners("tag36h11", scale, x0, y0);
  for (double s : {1.0, 2.0, 3.0}) {
    SCOPED_TRACE(s);
    const auto found = detector.DetectScaled(image, s);
    ASSERT_EQ(found.size(), 1u);
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR(found[0].corners[k].x, expected[k].x, kHardEdgeTolPx);
      EXPECT_NEAR(found[0].corners[k].y, expected[k].y, kHardEdgeTolPx);
    }
  }
  EXPECT_THROW(detector.DetectScaled(image, 0.1), Error);
  // Quads found at quad_decimate 2 (the fast full-frame pass): a 32 px tag is found, its
  // edges refined at full resolution (within 0.3 px: the library's refinement from the
  // coarser quad).
  for (double decimate : {2.0, 3.0}) {
    SCOPED_TRACE(decimate);
    const auto found = detector.DetectScaled(image, 1.0, false, decimate);
    ASSERT_EQ(found.size(), 1u);
    EXPECT_EQ(found[0].id, 21);
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR(found[0].corners[k].x, expected[k].x, 0.3);
      EXPECT_NEAR(found[0].corners[k].y, expected[k].y, 0.3);
    }
  }
  // A 16 px tag (2 px a cell) is too small for decimate 3, found at 1 (the options' value is
  // restored after a decimated call).
  cv::Mat small = RenderUpright("tag36h11", 4, 2, 61, 41, 240, 180);
  EXPECT_TRUE(detector.DetectScaled(small, 1.0, false, 3.0).empty());
  EXPECT_EQ(detector.Detect(small).size(), 1u);
  EXPECT_THROW(detector.DetectScaled(image, 1.0, false, 0.5), Error);
}

// ---------------------------------------------------------------------------------------
// Temporal tracking

// A tag moving 6 px per frame to the right (rotating slowly) over a textured background,
// rendered anti-aliased (4× supersampled); frames kBlurred motion-blurred by 13 px so that
// detection fails there. Returns the true corners per frame.
constexpr int kFrames = 16;
const std::set<int> kBlurred = {7, 8};
std::vector<std::array<cv::Point2d, 4>> WriteMovingTag(const std::filesystem::path& dir, int id) {
  std::filesystem::create_directories(dir);
  const int scale = 40, ss = 4, w = 480, h = 320;
  cv::Mat tag = TagImage("tag36h11", id), src;
  cv::resize(tag, src, cv::Size(), scale, scale, cv::INTER_NEAREST);  // 400×400
  const auto src_corners = UprightCorners("tag36h11", scale, 0, 0);
  // A still background with some texture: grey squares.
  cv::Mat background(h, w, CV_8UC1, cv::Scalar(200));
  std::mt19937 rng(3);
  for (int i = 0; i < 40; ++i) {
    const int x = rng() % (w - 20), y = rng() % (h - 20);
    cv::rectangle(background, cv::Rect(x, y, 6 + rng() % 14, 6 + rng() % 14),
                  cv::Scalar(120 + rng() % 100), cv::FILLED);
  }
  const cv::Matx33d high_from_low(ss, 0, 0.5 * (ss - 1), 0, ss, 0.5 * (ss - 1), 0, 0, 1);
  std::vector<std::array<cv::Point2d, 4>> truth;
  for (int f = 0; f < kFrames; ++f) {
    const double a = 0.2 + 0.02 * f, k = 0.12;  // 400 px of tag to 48 px (32 px black square)
    const cv::Matx33d low_from_src(k * std::cos(a), -k * std::sin(a), 100.3 + 6 * f,
                                   k * std::sin(a), k * std::cos(a), 120.7 + 0.5 * f, 0, 0, 1);
    cv::Mat high, sprite, mask_high, mask;
    cv::warpPerspective(src, high, cv::Mat(high_from_low * low_from_src), cv::Size(w * ss, h * ss),
                        cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::warpPerspective(cv::Mat(src.size(), CV_8UC1, cv::Scalar(255)), mask_high,
                        cv::Mat(high_from_low * low_from_src), cv::Size(w * ss, h * ss),
                        cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::resize(high, sprite, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    cv::resize(mask_high, mask, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    // Composite the tag (with its white border) over the background.
    cv::Mat image(h, w, CV_8UC1);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const double m = mask.at<uint8_t>(y, x) / 255.0;
        image.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(
            sprite.at<uint8_t>(y, x) + (1 - m) * background.at<uint8_t>(y, x));
      }
    }
    if (kBlurred.count(f) > 0) {
      cv::Mat kernel = cv::Mat::ones(1, 13, CV_64F) / 13.0;  // horizontal motion blur
      cv::filter2D(image, image, -1, kernel, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
    }
    std::array<cv::Point2d, 4> c;
    for (int i = 0; i < 4; ++i) {
      const cv::Vec3d q = low_from_src * cv::Vec3d(src_corners[i].x, src_corners[i].y, 1);
      c[i] = cv::Point2d(q[0] / q[2], q[1] / q[2]);
    }
    truth.push_back(c);
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", f);
    cv::imwrite((dir / name).string(), image);
  }
  return truth;
}

TEST(TemporalTracking, CropsFlowAndAgreementWithFullFrame) {
  TempDir dir;
  const auto video = dir.path() / "video";
  const auto truth = WriteMovingTag(video / "cam00", 3);
  WriteMovingTag(video / "cam01", 5);
  TrackOptions full;
  full.threads = 1;
  TrackSummary full_summary;
  const auto full_obs = TrackTake(video, {"cam00"}, full, &full_summary);
  // Precondition: full-frame detection fails on the blurred frames only.
  std::set<int> detected_frames;
  for (const Observation2d& o : full_obs) detected_frames.insert(o.frame);
  for (int f = 0; f < kFrames; ++f) {
    ASSERT_EQ(detected_frames.count(f), kBlurred.count(f) > 0 ? 0u : 1u) << "frame " << f;
  }

  TrackOptions temporal = full;
  temporal.temporal = true;
  temporal.filter.enabled = true;
  temporal.temporal_options.full_frame_every = 5;
  TrackSummary summary;
  const auto obs = TrackTake(video, {"cam00"}, temporal, &summary);
  EXPECT_EQ(summary.detections, kFrames - 2);
  EXPECT_EQ(summary.tracked, 2);
  // Full-frame passes on frames 0, 5, 10, 15; crops elsewhere.
  EXPECT_EQ(summary.full_frame_passes, 4);
  EXPECT_GE(summary.roi_passes, kFrames - 4 - 2);
  ASSERT_EQ(obs.size(), 5u * kFrames);
  std::map<std::pair<int, int>, const Observation2d*> full_rows;
  for (const Observation2d& o : full_obs) full_rows[{o.frame, o.corner}] = &o;
  double worst_agreement = 0, worst_tracked = 0;
  for (const Observation2d& o : obs) {
    EXPECT_EQ(o.tag, 3);
    if (kBlurred.count(o.frame) > 0) {
      EXPECT_EQ(o.source, "tracked");
      EXPECT_EQ(o.margin, 0);
      if (o.corner >= 0) {
        const double e = cv::norm(cv::Point2d(o.u, o.v) - truth[o.frame][o.corner]);
        worst_tracked = std::max(worst_tracked, e);
      }
    } else {
      EXPECT_EQ(o.source, "detected");
      const Observation2d* f = full_rows.at({o.frame, o.corner});
      worst_agreement = std::max(worst_agreement, std::hypot(o.u - f->u, o.v - f->v));
    }
  }
  std::cout << "[ measured ] temporal vs full-frame corners: worst difference " << worst_agreement
            << " px; flow through 13 px blur: worst corner error " << worst_tracked << " px\n";
  // Crops start on multiples of the detector's threshold tiles: the same corners as the
  // full frame, up to rounding.
  EXPECT_LT(worst_agreement, 1e-3);
  // The blur smears each corner over 13 px; flow lands on its middle within 1.5 px.
  EXPECT_LT(worst_tracked, 1.5);

  // With fitted edges, tags followed are read at their predicted corners (FitKnownTag)
  // instead of detected in crops: the same corners as full-frame detection with fitted
  // edges, within 0.05 px.
  TrackOptions fitted_full = full;
  fitted_full.detector.fit_edges_linear = true;
  const auto fitted_obs = TrackTake(video, {"cam00"}, fitted_full, nullptr);
  TrackOptions fitted_temporal = temporal;
  fitted_temporal.detector.fit_edges_linear = true;
  const auto verified_obs = TrackTake(video, {"cam00"}, fitted_temporal, &summary);
  EXPECT_GE(summary.verified, kFrames - 4 - 2 - 1);
  EXPECT_EQ(summary.detections, kFrames - 2);
  ASSERT_EQ(verified_obs.size(), 5u * kFrames);
  full_rows.clear();
  for (const Observation2d& o : fitted_obs) full_rows[{o.frame, o.corner}] = &o;
  double worst_verified = 0;
  for (const Observation2d& o : verified_obs) {
    if (o.source != "detected") continue;
    const Observation2d* f = full_rows.at({o.frame, o.corner});
    worst_verified = std::max(worst_verified, std::hypot(o.u - f->u, o.v - f->v));
  }
  std::cout << "[ measured ] read at predicted corners vs detected, fitted edges: worst "
            << worst_verified << " px\n";
  EXPECT_LT(worst_verified, 0.05);

  // Only FitKnownTag and flow between full-frame passes (crop_search off), flowed corners
  // read before anything else (flow_before_crops), full-frame passes at quad_decimate 2:
  // the same detections, the detector in no crop around the tag (the subject region after
  // each full-frame pass is the only crop), the blurred frames flowed.
  TrackOptions cheap = fitted_temporal;
  cheap.temporal_options.crop_search = false;
  cheap.temporal_options.flow_before_crops = true;
  cheap.temporal_options.full_frame_decimate = 2;
  const auto cheap_obs = TrackTake(video, {"cam00"}, cheap, &summary);
  EXPECT_EQ(summary.detections, kFrames - 2);
  EXPECT_EQ(summary.tracked, 2);
  EXPECT_LE(summary.roi_passes, 2 * summary.full_frame_passes);
  EXPECT_GT(summary.timing.detect_cpu_s, 0);
  ASSERT_EQ(cheap_obs.size(), 5u * kFrames);

  // Deterministic whatever the thread count.
  temporal.threads = 1;
  const auto one = TrackTake(video, {"cam00", "cam01"}, temporal, nullptr);
  temporal.threads = 2;
  const auto two = TrackTake(video, {"cam00", "cam01"}, temporal, nullptr);
  ASSERT_EQ(one.size(), two.size());
  for (size_t i = 0; i < one.size(); ++i) {
    EXPECT_EQ(one[i].u, two[i].u);
    EXPECT_EQ(one[i].source, two[i].source);
  }
}

// A tag found late (it appears at frame 6, before the next full-frame pass at 10) is
// searched for backwards and found in frames 6-9.
TEST(TemporalTracking, NewcomerIsFoundBackwards) {
  TempDir dir;
  const auto video = dir.path() / "video";
  std::filesystem::create_directories(video / "cam00");
  for (int f = 0; f < 12; ++f) {
    cv::Mat image = RenderUpright("tag36h11", 1, 6, 40 + 3 * f, 60, 400, 240);
    if (f >= 6) {
      cv::Mat other = RenderUpright("tag36h11", 2, 6, 250, 80 + 2 * f, 400, 240);
      cv::min(image, other, image);
    }
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", f);
    cv::imwrite((video / "cam00" / name).string(), image);
  }
  TrackOptions options;
  options.threads = 1;
  options.temporal = true;
  options.temporal_options.full_frame_every = 10;
  TrackSummary summary;
  const auto obs = TrackTake(video, {"cam00"}, options, &summary);
  std::set<int> frames_of_2;
  for (const Observation2d& o : obs) {
    if (o.tag == 2 && o.source == "detected") frames_of_2.insert(o.frame);
  }
  EXPECT_EQ(frames_of_2, (std::set<int>{6, 7, 8, 9, 10, 11}));
  EXPECT_EQ(summary.backfilled, 4);
  EXPECT_EQ(summary.detections, 12 + 6);
}

// Region passes (region_every) find a newcomer near the tags followed in the frame it
// appears, where otherwise it waits for the next full-frame pass and the backward search;
// idle full-frame passes (idle_full_frame_every) find the first tag of a camera that saw
// none soon after it appears.
TEST(TemporalTracking, RegionAndIdlePassesFindNewcomersEarly) {
  TempDir dir;
  const auto video = dir.path() / "video";
  std::filesystem::create_directories(video / "cam00");
  std::filesystem::create_directories(video / "cam01");
  for (int f = 0; f < 12; ++f) {
    // cam00: tag 1 from the start, tag 2 below it from frame 6.
    cv::Mat image = RenderUpright("tag36h11", 1, 6, 40 + 3 * f, 60, 400, 240);
    if (f >= 6) {
      cv::Mat other = RenderUpright("tag36h11", 2, 6, 120, 150, 400, 240);
      cv::min(image, other, image);
    }
    // cam01: nothing until tag 3 appears at frame 3.
    cv::Mat empty = f >= 3 ? RenderUpright("tag36h11", 3, 6, 200, 100 + f, 400, 240)
                           : cv::Mat(240, 400, CV_8UC1, cv::Scalar(255));
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", f);
    cv::imwrite((video / "cam00" / name).string(), image);
    cv::imwrite((video / "cam01" / name).string(), empty);
  }
  auto frames_of = [](const std::vector<Observation2d>& obs, int tag) {
    std::set<int> frames;
    for (const Observation2d& o : obs) {
      if (o.tag == tag && o.source == "detected") frames.insert(o.frame);
    }
    return frames;
  };
  TrackOptions options;
  options.threads = 1;
  options.temporal = true;
  options.temporal_options.full_frame_every = 10;
  options.temporal_options.region_every = 1;
  options.temporal_options.subject_grow = 1.0;  // the region reaches tag 2
  options.temporal_options.idle_full_frame_every = 2;
  TrackSummary summary;
  auto obs = TrackTake(video, {"cam00"}, options, &summary);
  EXPECT_EQ(frames_of(obs, 2), (std::set<int>{6, 7, 8, 9, 10, 11}));
  EXPECT_EQ(summary.backfilled, 0);  // found in frame 6 itself
  EXPECT_GT(summary.region_passes, 0);
  // region_max_fraction: a region larger than that share of the image is not searched
  // (tag 2 then waits for the full-frame pass at frame 10); one below it still is.
  options.temporal_options.region_max_fraction = 0.01;
  obs = TrackTake(video, {"cam00"}, options, &summary);
  EXPECT_EQ(frames_of(obs, 2), (std::set<int>{6, 7, 8, 9, 10, 11}));
  EXPECT_EQ(summary.region_passes, 0);
  EXPECT_EQ(summary.backfilled, 4);
  options.temporal_options.region_max_fraction = 0.99;
  obs = TrackTake(video, {"cam00"}, options, &summary);
  EXPECT_GT(summary.region_passes, 0);
  EXPECT_EQ(summary.backfilled, 0);
  options.temporal_options.region_max_fraction = 0;
  // region_min_speed_px: tag 1 moves 3 px a frame. Above that, region passes run only in
  // frame 1, where it has no velocity yet, and tag 2 waits for the pass at frame 10; below
  // it they run as without the option.
  // (Frames 1-9 and 11 when every region pass runs: 10 is a full-frame pass.)
  for (const auto& [speed, passes, backfilled] :
       {std::tuple{4.0, 1L, 4L}, std::tuple{2.5, 10L, 0L}}) {
    options.temporal_options.region_min_speed_px = speed;
    obs = TrackTake(video, {"cam00"}, options, &summary);
    EXPECT_EQ(frames_of(obs, 2), (std::set<int>{6, 7, 8, 9, 10, 11})) << speed;
    EXPECT_EQ(summary.region_passes, passes) << speed;
    EXPECT_EQ(summary.backfilled, backfilled) << speed;
  }
  options.temporal_options.region_min_speed_px = 0;
  obs = TrackTake(video, {"cam01"}, options, &summary);
  EXPECT_EQ(frames_of(obs, 3), (std::set<int>{3, 4, 5, 6, 7, 8, 9, 10, 11}));
  // Idle full-frame passes at 0 and 2, then 4, which finds tag 3: frame 3 backwards.
  EXPECT_EQ(summary.backfilled, 1);
  // Full-frame passes at 0, 2, 4 and on the last frame (Finish).
  EXPECT_EQ(summary.full_frame_passes, 4);
  // The idle passes as coarse probes (quad_decimate 2; the 60 px tag is found at it): the
  // same views, with one more pass, at frame 4 at full detail once the probe found tag 3.
  options.temporal_options.idle_full_frame_decimate = 2;
  obs = TrackTake(video, {"cam01"}, options, &summary);
  EXPECT_EQ(frames_of(obs, 3), (std::set<int>{3, 4, 5, 6, 7, 8, 9, 10, 11}));
  EXPECT_EQ(summary.backfilled, 1);
  EXPECT_EQ(summary.full_frame_passes, 5);
  options.temporal_options.idle_full_frame_decimate = 0;
  // Without them: tag 2 waits for the pass at frame 10 (frames 6-9 backwards), tag 3 too.
  options.temporal_options.region_every = 0;
  options.temporal_options.idle_full_frame_every = 0;
  obs = TrackTake(video, {"cam00"}, options, &summary);
  EXPECT_EQ(frames_of(obs, 2), (std::set<int>{6, 7, 8, 9, 10, 11}));
  EXPECT_EQ(summary.backfilled, 4);
  EXPECT_EQ(summary.region_passes, 0);
  obs = TrackTake(video, {"cam01"}, options, &summary);
  EXPECT_EQ(summary.backfilled, 7);
}

// A flowed quad is kept only if its corners moved as a distant plane does (an affine map of
// the quad they were flowed from); one corner the flow lost breaks that.
TEST(TemporalTracking, AffineMisfitFindsACornerTheFlowLost) {
  const std::array<cv::Point2d, 4> from = {cv::Point2d(100, 100), cv::Point2d(130, 102),
                                           cv::Point2d(128, 131), cv::Point2d(99, 129)};
  // Turned 20°, squashed, sheared and moved: exactly affine.
  const double c = std::cos(0.35), s = std::sin(0.35);
  std::array<cv::Point2d, 4> to;
  for (int k = 0; k < 4; ++k) {
    const cv::Point2d p = from[k];
    to[k] = cv::Point2d(0.9 * (c * p.x - s * p.y) + 0.1 * p.y + 40, 0.7 * (s * p.x + c * p.y) - 12);
  }
  EXPECT_LT(internal::AffineMisfitPx(from, to), 1e-9);
  // Flow noise of 0.2 px per corner stays well under the 1 px default.
  std::array<cv::Point2d, 4> noisy = to;
  const double d[4][2] = {{0.2, -0.1}, {-0.15, 0.2}, {0.1, 0.1}, {-0.2, -0.15}};
  for (int k = 0; k < 4; ++k) noisy[k] += cv::Point2d(d[k][0], d[k][1]);
  EXPECT_LT(internal::AffineMisfitPx(from, noisy), 0.3);
  // One corner 5 px off (the horse's pastern tag tracked in cam10, frame 45: 5.9 px).
  std::array<cv::Point2d, 4> lost = to;
  lost[0] += cv::Point2d(4, -3);
  EXPECT_GT(internal::AffineMisfitPx(from, lost), TemporalOptions{}.flow_max_affine_px);
}

TEST(TemporalTracking, OptionsAreChecked) {
  TrackOptions options;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error));
  options.temporal_options.full_frame_every = 0;
  EXPECT_FALSE(options.IsValid(&error));
  options = TrackOptions();
  options.temporal_options.flow_window_px = 20;
  EXPECT_FALSE(options.IsValid(&error));
  options = TrackOptions();
  options.temporal_options.flow_max_affine_px = -1;
  EXPECT_FALSE(options.IsValid(&error));
  options = TrackOptions();
  options.filter.max_edge_ratio = 0.5;
  EXPECT_FALSE(options.IsValid(&error));
  options = TrackOptions();
  options.temporal_options.full_frame_decimate = 0.5;
  EXPECT_FALSE(options.IsValid(&error));
  options.temporal_options.full_frame_decimate = 2;
  EXPECT_TRUE(options.IsValid(&error));
  options.temporal_options.region_every = -1;
  EXPECT_FALSE(options.IsValid(&error));
  options = TrackOptions();
  options.temporal_options.idle_full_frame_every = -1;
  EXPECT_FALSE(options.IsValid(&error));
  options = TrackOptions();
  options.temporal_options.region_decimate = 0.5;
  EXPECT_FALSE(options.IsValid(&error));
  options = TrackOptions();
  options.temporal_options.idle_full_frame_decimate = 0.5;
  EXPECT_FALSE(options.IsValid(&error));
  options.temporal_options.idle_full_frame_decimate = 2;
  EXPECT_TRUE(options.IsValid(&error));
  options = TrackOptions();
  options.temporal_options.region_min_speed_px = -1;
  EXPECT_FALSE(options.IsValid(&error));
  options.temporal_options = FastTemporalOptions();
  EXPECT_TRUE(options.IsValid(&error)) << error;
}

// ---------------------------------------------------------------------------------------
// Gap filling and single views

Eigen::Vector3d SmoothPath(int frame, int corner) {
  const double t = frame;
  return Eigen::Vector3d(0.3 * std::sin(0.1 * t) + 0.03 * corner, 1 + 0.2 * std::cos(0.07 * t),
                         0.01 * t);
}

TEST(FillGaps, FillsShortGapsAndReportsLongOnes) {
  std::vector<Marker3d> markers;
  auto missing = [](int f) { return (f >= 20 && f <= 27) || f == 50 || (f >= 70 && f <= 84); };
  for (int f = 0; f < 100; ++f) {
    if (missing(f)) continue;
    for (int k = 0; k < 4; ++k) {
      Marker3d m;
      m.frame = f;
      m.tag = 7;
      m.corner = k;
      m.x = SmoothPath(f, k);
      m.ncams = 3;
      markers.push_back(m);
    }
  }
  GapFillSummary summary;
  FillGaps(&markers, GapFillOptions(), &summary);
  EXPECT_EQ(summary.filled_gaps, 2 * 4);
  EXPECT_EQ(summary.filled_samples, 9 * 4);
  EXPECT_EQ(summary.long_gaps, 4);
  EXPECT_EQ(summary.long_gap_samples, 15 * 4);
  ASSERT_EQ(summary.unfilled.size(), 4u);
  EXPECT_EQ(summary.unfilled[0].first_frame, 70);
  EXPECT_EQ(summary.unfilled[0].last_frame, 84);
  EXPECT_EQ(summary.unfilled[3].corner, 3);
  ASSERT_EQ(markers.size(), (100u - 15u) * 4u);
  EXPECT_TRUE(std::is_sorted(markers.begin(), markers.end(), [](const auto& a, const auto& b) {
    return std::tie(a.frame, a.tag, a.corner) < std::tie(b.frame, b.tag, b.corner);
  }));
  double worst = 0;
  for (const Marker3d& m : markers) {
    EXPECT_EQ(m.filled, missing(m.frame));
    if (!m.filled) continue;
    EXPECT_EQ(m.ncams, 0);
    worst = std::max(worst, (m.x - SmoothPath(m.frame, m.corner)).norm());
  }
  std::cout << "[ measured ] gap filling (8-frame gap, path moving up to 3 cm/frame): worst "
            << 1000 * worst << " mm\n";
  // A cubic's interpolation error is of order f⁗·h⁴/384: 0.3 m · 0.1⁴ · 9⁴ / 384 ≈ 0.5 mm
  // for this path over the 9-frame span (measured 0.9 mm; a straight line would be off by
  // f″·h²/8 ≈ 30 mm).
  EXPECT_LT(worst, 1.5e-3);
  // Nothing is filled twice.
  FillGaps(&markers, GapFillOptions(), &summary);
  EXPECT_EQ(summary.filled_samples, 0);
  EXPECT_EQ(summary.long_gaps, 4);
  GapFillOptions bad;
  bad.max_gap_frames = -1;
  EXPECT_THROW(FillGaps(&markers, bad, nullptr), Error);
}

TEST(SingleView, TagsSeenByOneCamera) {
  std::vector<Observation2d> obs;
  auto add = [&](int frame, const char* cam, int tag, int corner, const char* source) {
    Observation2d o;
    o.frame = frame;
    o.camera = cam;
    o.tag = tag;
    o.corner = corner;
    o.source = source;
    obs.push_back(o);
  };
  for (int k = -1; k < 4; ++k) {
    add(0, "cam00", 1, k, "detected");  // frame 0: tag 1 in cam00 only
    add(0, "cam00", 1, k, "tracked");   // a duplicate row: `detected` wins
    add(1, "cam00", 1, k, "detected");  // frame 1: two cameras
    add(1, "cam01", 1, k, "detected");
    add(1, "cam01", 2, k, "tracked");  // frame 1: tag 2 in cam01 only
  }
  const auto single = SingleViewObservations(obs);
  ASSERT_EQ(single.size(), 10u);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(single[i].frame, 0);
    EXPECT_EQ(single[i].camera, "cam00");
    EXPECT_EQ(single[i].source, "detected");
    EXPECT_EQ(single[i].corner, i - 1);
    EXPECT_EQ(single[5 + i].frame, 1);
    EXPECT_EQ(single[5 + i].tag, 2);
  }
  EXPECT_EQ(SingleViewObservations(obs, 3).size(), 5u + 10u + 5u);
  TriangulationSummary summary;
  const Rig rig = RingRig(2, 0.0);
  for (Observation2d& o : obs) o.camera = o.camera == "cam00" ? "cam0" : "cam1";
  Triangulate(rig, obs, TriangulationOptions(), &summary);
  EXPECT_EQ(summary.single_view, 8);  // corners of the two single views
}

// ---------------------------------------------------------------------------------------
// Frame offsets

// Tags on a subject walking along x (mostly along the epipolar lines of a ring of cameras
// at one height), seen by 5 cameras whose frame i shows scene frame i + offset.
std::vector<Observation2d> OffsetObservations(const Rig& rig,
                                              const std::map<std::string, int>& offsets, int frames,
                                              double sigma_px, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma_px);
  std::vector<Observation2d> obs;
  for (const Camera& cam : rig.cameras) {
    const int offset = offsets.at(cam.name);
    for (int i = 0; i < frames; ++i) {
      const int t = i + offset;  // the scene frame
      if (t < 0 || t >= frames) continue;
      for (int tag = 0; tag < 4; ++tag) {
        // 2 cm per frame forwards, a little swing up and down.
        const Eigen::Vector3d centre(
            -0.4 + 0.02 * t, 0.6 + 0.15 * tag + 0.03 * std::sin(0.3 * t + tag), 0.1 * (tag - 1.5));
        for (int k = 0; k < 4; ++k) {
          const Eigen::Vector3d x = centre + 0.04 * Eigen::Vector3d(k % 2, k / 2, 0);
          Eigen::Vector2d px;
          if (!cam.Project(x, &px)) continue;
          Observation2d o;
          o.frame = i;
          o.camera = cam.name;
          o.tag = tag;
          o.corner = k;
          o.u = px.x() + noise(rng);
          o.v = px.y() + noise(rng);
          o.margin = 60;
          obs.push_back(o);
        }
      }
    }
  }
  return obs;
}

TEST(FrameOffsets, RecoversKnownOffsetsExactly) {
  const Rig rig = RingRig(5, -0.1);
  const std::map<std::string, int> truth = {
      {"cam0", 0}, {"cam1", -3}, {"cam2", 2}, {"cam3", 3}, {"cam4", -1}};
  const auto obs = OffsetObservations(rig, truth, 40, 0.3, 17);
  FrameOffsetSummary summary;
  const auto found = EstimateFrameOffsets(rig, obs, 3, &summary);
  EXPECT_EQ(found, truth);
  EXPECT_EQ(summary.reference, "cam0");
  EXPECT_TRUE(summary.unresolved.empty());
  for (const auto& [camera, cost] : summary.cost_px) {
    // At the right offsets the score is the noise's (0.3 px); one frame off is 2 cm of
    // motion, tens of pixels.
    EXPECT_LT(cost, 1.0) << camera;
    EXPECT_GT(summary.runner_up_px.at(camera), 2 * cost) << camera;
  }
  // Renumbered, the views agree again: triangulation keeps every sample.
  const auto synced = ApplyFrameOffsets(obs, found, 40);
  TriangulationSummary tri;
  Triangulate(rig, synced, TriangulationOptions(), &tri);
  std::cout << "[ measured ] synchronized: " << tri.outlier_views << " outlier views, "
            << tri.dropped << " dropped";
  EXPECT_EQ(tri.dropped, 0);
  EXPECT_LT(tri.outlier_views, 5);
  EXPECT_LT(tri.reprojection_rms_px, 0.5);
  Triangulate(rig, obs, TriangulationOptions(), &tri);
  std::cout << "; as recorded: " << tri.outlier_views << " outlier views, " << tri.dropped
            << " dropped\n";
  EXPECT_GT(tri.outlier_views + tri.dropped, 500);

  // Every camera of a second set, the reference included, and relative offsets up to 6.
  const std::map<std::string, int> second = {
      {"cam0", 3}, {"cam1", -3}, {"cam2", 0}, {"cam3", 2}, {"cam4", -2}};
  const auto found2 =
      EstimateFrameOffsets(rig, OffsetObservations(rig, second, 40, 0.3, 5), 6, nullptr);
  for (const auto& [camera, offset] : second) EXPECT_EQ(found2.at(camera), offset - 3) << camera;
}

TEST(FrameOffsets, ApplyAndFiles) {
  std::vector<Observation2d> obs(3);
  obs[0].camera = "a";
  obs[0].frame = 0;
  obs[1].camera = "b";
  obs[1].frame = 1;
  obs[2].camera = "b";
  obs[2].frame = 9;
  const auto moved = ApplyFrameOffsets(obs, {{"a", -1}, {"b", 2}}, 10);
  ASSERT_EQ(moved.size(), 1u);  // a's frame 0 lands at -1 and b's 9 at 11: dropped
  EXPECT_EQ(moved[0].frame, 3);
  EXPECT_EQ(ApplyFrameOffsets(obs, {{"b", 2}}).size(), 3u);  // no frame count: only < 0
  TempDir dir;
  const std::map<std::string, int> offsets = {{"cam00", 0}, {"cam01", -2}};
  WriteFrameOffsets(dir.path() / "offsets.json", offsets);
  EXPECT_EQ(ReadFrameOffsets(dir.path() / "offsets.json"), offsets);
  std::ofstream(dir.path() / "bad.json") << "{\"cam00\": 1.5}";
  EXPECT_THROW(ReadFrameOffsets(dir.path() / "bad.json"), Error);
}

}  // namespace
}  // namespace muybridge::tracking

namespace muybridge::tracking {
namespace {

// A camera at `centre` looking at the origin, world Y up (OpenCV axes: x right, y down).
Camera LookAtOrigin(const std::string& name, const Eigen::Vector3d& centre) {
  Camera cam;
  cam.name = name;
  cam.width = 640;
  cam.height = 480;
  cam.K << 800, 0, 319.5, 0, 800, 239.5, 0, 0, 1;
  const Eigen::Vector3d forward = -centre.normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  cam.R.row(0) = right.transpose();
  cam.R.row(1) = down.transpose();
  cam.R.row(2) = forward.transpose();
  cam.t = -cam.R * centre;
  return cam;
}

// FitKnownTag's error budget (TemporalOptions::verify_max_errors, GuidedOptions::max_errors
// default to 3 cells): a tag with two cells misread passes at 3 and fails at 1; another tag's
// code read where this one is never comes near 3 (tag36h11 codes differ in at least 11 bits).
TEST(AprilTag, FitKnownTagErrorBudgetKeepsOtherIdsOut) {
  const int scale = 6, x0 = 30, y0 = 30;
  cv::Mat image = RenderUpright("tag36h11", 7, scale, x0, y0, 120, 120);
  const auto truth = UprightCorners("tag36h11", scale, x0, y0);
  auto start = [&] {
    auto c = truth;
    for (auto& p : c) p += cv::Point2d(0.8, -0.6);  // a prediction 1 px off
    return c;
  };
  auto read = [&](const cv::Mat& im, int id, int max_errors) {
    auto c = start();
    double margin = 0;
    return FitKnownTag(im, TagImage("tag36h11", id), 8, &c, &margin, max_errors, 20, 3);
  };
  ASSERT_TRUE(read(image, 7, 0));
  // Two data cells (rows 3 and 6 of the 10×10 image) painted the other way.
  cv::Mat damaged = image.clone();
  const cv::Mat code = TagImage("tag36h11", 7);
  for (const cv::Point cell : {cv::Point(3, 3), cv::Point(6, 6)}) {
    const int v = code.at<uint8_t>(cell) > 127 ? 0 : 255;
    cv::rectangle(damaged, cv::Rect(x0 + cell.x * scale, y0 + cell.y * scale, scale, scale),
                  cv::Scalar(v), cv::FILLED);
  }
  EXPECT_FALSE(read(damaged, 7, 1));
  EXPECT_TRUE(read(damaged, 7, 3));
  int accepted = 0;
  for (int id = 0; id < 200; ++id) {
    if (id != 7 && read(image, id, 3)) ++accepted;
  }
  EXPECT_EQ(accepted, 0);
  TemporalOptions t;
  t.verify_max_errors = -2;
  std::string error;
  EXPECT_FALSE(t.IsValid(&error));
  EXPECT_NE(error.find("verify_max_errors"), std::string::npos);
}

// Five rows of one tag view (corners 0-3, then the centre as -1), as TrackTake writes them.
void AddView(int frame, const std::string& camera, int tag, const std::array<cv::Point2d, 4>& q,
             const std::string& source, std::vector<Observation2d>* obs) {
  for (int k = -1; k < 4; ++k) {
    const cv::Point2d p = k < 0 ? QuadCenter(q) : q[k];
    obs->push_back({frame, camera, tag, k, p.x, p.y, source, source == "detected" ? 50.0 : 0.0});
  }
}

// Multi-view guided detection: cameras 0 and 1 detected tag 7 (rows given); camera 2, one
// frame behind (offset 1), shows it small and blurred, and covered in one frame; camera 3
// sees the tag's back. The views of camera 2 are found where the others place the tag, with
// corners within 0.3 px of the truth; the covered one is not; camera 3 is never searched
// (it has no video: searching it would throw).
TEST(GuidedDetect, FindsMissedViewsWhereOtherCamerasPlaceTheTag) {
  TempDir dir;
  const double half = 0.05;  // a 10 cm tag at 3 m: about 27 px across in camera 2
  Rig rig;
  rig.cameras = {LookAtOrigin("cam0", {-1.5, 0.3, 2.6}), LookAtOrigin("cam1", {1.5, 0.3, 2.6}),
                 LookAtOrigin("cam2", {0.4, -0.2, 3.0}), LookAtOrigin("cam3", {0.2, 0.1, -3.0})};
  // The tag faces +z; it moves 2 cm per frame along x. Corner 0 bottom-left as seen from
  // the front (DESIGN.md §2).
  auto corners_at = [&](int frame) {
    const Eigen::Vector3d c(0.02 * frame, 0, 0);
    return std::array<Eigen::Vector3d, 4>{
        c + Eigen::Vector3d(-half, -half, 0), c + Eigen::Vector3d(half, -half, 0),
        c + Eigen::Vector3d(half, half, 0), c + Eigen::Vector3d(-half, half, 0)};
  };
  auto project = [&](const Camera& cam, int frame) {
    std::array<cv::Point2d, 4> q;
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d px;
      EXPECT_TRUE(cam.Project(corners_at(frame)[k], &px));
      q[k] = cv::Point2d(px.x(), px.y());
    }
    return q;
  };
  std::vector<Observation2d> obs;
  for (int f = 0; f < 4; ++f) {
    for (int c = 0; c < 2; ++c) {
      const auto q = project(rig.cameras[c], f);
      AddView(f, rig.cameras[c].name, 7, q, "detected", &obs);
    }
  }
  // A tracked (flowed) view of camera 2 at frame 3, 2 px off: replaced by the detection.
  auto off = project(rig.cameras[2], 3);
  for (auto& p : off) p += cv::Point2d(2, 0);
  AddView(3, "cam2", 7, off, "tracked", &obs);

  // Camera 2's video frame i shows reference frame i + 1: rendered 8× supersampled, blurred.
  const int scale = 40, ss = 8;
  cv::Mat tag = TagImage("tag36h11", 7), src;
  cv::resize(tag, src, cv::Size(), scale, scale, cv::INTER_NEAREST);
  const auto src_corners = UprightCorners("tag36h11", scale, 0, 0);
  const auto video = dir.path() / "video";
  std::filesystem::create_directories(video / "cam2");
  for (int i = 0; i < 3; ++i) {
    const int f = i + 1;
    const auto q = project(rig.cameras[2], f);
    std::vector<cv::Point2f> from, to;
    for (int k = 0; k < 4; ++k) {
      from.emplace_back(src_corners[k]);
      to.emplace_back((q[k].x + 0.5) * ss - 0.5, (q[k].y + 0.5) * ss - 0.5);
    }
    const cv::Mat h = cv::getPerspectiveTransform(from, to);
    cv::Mat high(480 * ss, 640 * ss, CV_8UC1, cv::Scalar(90)), warped, mask;
    cv::warpPerspective(src, warped, h, high.size(), cv::INTER_LINEAR);
    cv::warpPerspective(cv::Mat(src.size(), CV_8UC1, cv::Scalar(255)), mask, h, high.size(),
                        cv::INTER_NEAREST);
    warped.copyTo(high, mask);
    cv::Mat image;
    cv::resize(high, image, cv::Size(640, 480), 0, 0, cv::INTER_AREA);
    cv::GaussianBlur(image, image, cv::Size(), 0.8);
    if (f == 2) {  // covered
      const cv::Point2d centre = QuadCenter(q);
      cv::rectangle(image, cv::Rect(centre.x - 25, centre.y - 25, 50, 50), cv::Scalar(90),
                    cv::FILLED);
    }
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    cv::imwrite((video / "cam2" / name).string(), image);
  }

  TrackOptions track;
  track.threads = 2;
  track.accept_ids = {7};
  GuidedOptions options;
  options.rounds = 1;
  GuidedSummary summary;
  const auto out = GuidedDetect(rig, video, {"cam0", "cam1", "cam2", "cam3"}, obs, {{"cam2", 1}},
                                track, options, &summary);
  // Frames 1-3 of camera 2 looked for (frame 0 is before its video); camera 3 never.
  EXPECT_EQ(summary.requests, 3);
  EXPECT_EQ(summary.found, 2);
  EXPECT_EQ(summary.replaced_tracked, 1);
  std::set<int> found_frames;
  double worst = 0;
  for (const Observation2d& o : out) {
    EXPECT_NE(o.camera, "cam3");
    if (o.camera != "cam2") continue;
    EXPECT_EQ(o.source, "detected") << "frame " << o.frame;
    found_frames.insert(o.frame);
    if (o.corner >= 0)
      worst = std::max(
          worst, cv::norm(cv::Point2d(o.u, o.v) - project(rig.cameras[2], o.frame)[o.corner]));
  }
  EXPECT_EQ(found_frames, (std::set<int>{1, 3}));
  std::cout << "[ measured ] guided detection: worst corner error " << worst << " px\n";
  EXPECT_LT(worst, 0.3);
  EXPECT_EQ(out.size(), obs.size() - 5 + 2 * 5);
  for (size_t i = 1; i < out.size(); ++i) {
    EXPECT_FALSE(std::tie(out[i].frame, out[i].camera, out[i].tag, out[i].corner) <
                 std::tie(out[i - 1].frame, out[i - 1].camera, out[i - 1].tag, out[i - 1].corner));
  }

  // Without the offset camera 2's frames are read one frame early: the predictions miss by
  // 5 px (2 cm at 3 m), beyond the search, and nothing is found.
  const auto unsynced =
      GuidedDetect(rig, video, {"cam0", "cam1", "cam2", "cam3"}, obs, {}, track, options, &summary);
  EXPECT_EQ(summary.found, 0);
  GuidedOptions bad;
  bad.max_view_angle_deg = 95;
  std::string error;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_THROW(GuidedDetect(rig, video, {"cam0"}, obs, {}, track, bad, nullptr), Error);
}

}  // namespace
}  // namespace muybridge::tracking

namespace muybridge::tracking {
namespace {

// Two 0.1 m tags in two frames, corners within 1 mm of their squares (seeded noise), and
// a third tag whose edge is unknown. In frame 1 tag 5's corner 2 is 20 mm off along a
// diagonal direction (as a view off along the other camera's epipolar line puts it): it
// alone is dropped. Frame 1's tag 6 has only corners 0 and 1, 15 mm too far apart: both
// go. The unknown tag and a filled sample far off are kept; the order is kept.
TEST(SquareCheck, DropsCornersOffTheirTagsSquare) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.0005);
  const double s = 0.1;
  const Eigen::Vector3d square[4] = {{0, 0, 0}, {s, 0, 0}, {s, s, 0}, {0, s, 0}};
  std::vector<Marker3d> markers;
  auto add = [&](int frame, int tag, int corner, const Eigen::Vector3d& x, bool filled) {
    Marker3d m;
    m.frame = frame;
    m.tag = tag;
    m.corner = corner;
    m.x = x + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    m.filled = filled;
    markers.push_back(m);
  };
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (int f = 0; f < 2; ++f) {
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector3d x = Eigen::Vector3d(1, 0.5, f) + R * square[k];
      if (f == 1 && k == 2) x += 0.02 * Eigen::Vector3d(1, 1, 0).normalized();
      add(f, 5, k, x, false);
    }
    for (int k = 0; k < (f == 1 ? 2 : 4); ++k) {
      Eigen::Vector3d x = Eigen::Vector3d(-1, 0.5, f) + square[k];
      if (f == 1 && k == 1) x.x() += 0.015;
      add(f, 6, k, x, false);
    }
    add(f, 9, 0, Eigen::Vector3d(0, 0, 0), false);
    add(f, 9, 1, Eigen::Vector3d(0.5, 0, 0), false);  // unknown edge: not checked
  }
  add(1, 5, 2, Eigen::Vector3d(3, 3, 3), true);  // filled: not checked
  const std::vector<Marker3d> before = markers;
  SquareCheckSummary summary;
  DropOffSquareCorners(&markers, {{5, s}, {6, s}}, SquareCheckOptions{}, &summary);
  EXPECT_EQ(summary.checked, 4 + 4 + 4 + 2);
  EXPECT_EQ(summary.dropped, 3);
  ASSERT_EQ(markers.size(), before.size() - 3);
  auto has = [&](int frame, int tag, int corner, bool filled) {
    return std::any_of(markers.begin(), markers.end(), [&](const Marker3d& m) {
      return m.frame == frame && m.tag == tag && m.corner == corner && m.filled == filled;
    });
  };
  EXPECT_FALSE(has(1, 5, 2, false));
  EXPECT_TRUE(has(1, 5, 2, true));
  EXPECT_TRUE(has(1, 5, 0, false) && has(1, 5, 1, false) && has(1, 5, 3, false));
  EXPECT_FALSE(has(1, 6, 0, false) || has(1, 6, 1, false));
  for (int k = 0; k < 4; ++k) EXPECT_TRUE(has(0, 5, k, false) && has(0, 6, k, false));
  EXPECT_TRUE(has(0, 9, 1, false) && has(1, 9, 1, false));
  // Order kept: the survivors appear in their original order.
  size_t j = 0;
  for (const Marker3d& m : before)
    if (j < markers.size() && m.frame == markers[j].frame && m.tag == markers[j].tag &&
        m.corner == markers[j].corner && m.filled == markers[j].filled)
      ++j;
  EXPECT_EQ(j, markers.size());

  SquareCheckOptions bad;
  bad.tolerance_fraction = 0;
  EXPECT_THROW(DropOffSquareCorners(&markers, {}, bad, nullptr), Error);
}

}  // namespace
}  // namespace muybridge::tracking
