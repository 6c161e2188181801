// Tests of the tracking module: tag detection conventions (DESIGN.md §2), triangulation,
// the CSV/TRC files and TrackTake.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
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

#include "muybridge/capture/io.h"
#include "muybridge/tracking/apriltag.h"
#include "muybridge/tracking/tracks.h"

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
  try {
    ReadTracks2dCsv(dir.path() / "bad.csv");
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.csv"), std::string::npos);
  }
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

}  // namespace
}  // namespace muybridge::tracking
