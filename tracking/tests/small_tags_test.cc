// Chasing missed views (ChaseMissingViews, tracking/src/small_tags.cc) and model-guided
// detection (ProjectPredictedTags, DetectAtPredictedViews).
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>

#include "muybridge/capture/camera.h"
#include "muybridge/capture/io.h"
#include "muybridge/tracking/apriltag.h"
#include "muybridge/tracking/guided.h"
#include "muybridge/tracking/tracks.h"

namespace muybridge::tracking {
namespace {

class ChaseDir {
 public:
  ChaseDir() {
    path_ = std::filesystem::temp_directory_path() /
            ("muybridge_chase_" + std::to_string(std::random_device{}()));
    std::filesystem::create_directories(path_ / "cam00");
  }
  ~ChaseDir() { std::filesystem::remove_all(path_); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Tag `id` upright at 2 px a cell (its black square 16 px, the smallest size truth counts
// visible), top-left pixel of its white border at (x0, y0), on a mid-grey frame with a
// dark block touching its white border on the left (a small tag on a dark body: the detector
// on the whole frame joins the two), Gaussian noise sigma 2 (seed fixed).
cv::Mat Frame(int id, int x0, int y0, int seed) {
  cv::Mat image(240, 320, CV_8UC1, cv::Scalar(128));
  cv::Mat tag = TagImage("tag36h11", id), big;
  cv::resize(tag, big, cv::Size(), 2, 2, cv::INTER_NEAREST);
  big.copyTo(image(cv::Rect(x0, y0, big.cols, big.rows)));
  image(cv::Rect(x0 - 30, y0 - 10, 30, 40)).setTo(20);
  cv::Mat noise(image.size(), CV_32F);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::NORMAL, 0, 2);
  cv::Mat f;
  image.convertTo(f, CV_32F);
  f += noise;
  f.convertTo(image, CV_8U);
  return image;
}

// The black square's corners (0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left), in
// OpenCV pixels: cells 1..8 of 10, 2 px each.
std::array<cv::Point2d, 4> Corners(int x0, int y0) {
  const double a = 2 - 0.5, b = 18 - 0.5;
  return {cv::Point2d(x0 + a, y0 + b), cv::Point2d(x0 + b, y0 + b), cv::Point2d(x0 + b, y0 + a),
          cv::Point2d(x0 + a, y0 + a)};
}

std::vector<Observation2d> Rows(int frame, int tag, const std::array<cv::Point2d, 4>& c) {
  std::vector<Observation2d> rows;
  for (int k = -1; k < 4; ++k) {
    Observation2d o;
    o.frame = frame;
    o.camera = "cam00";
    o.tag = tag;
    o.corner = k;
    const cv::Point2d p = k < 0 ? QuadCenter(c) : c[k];
    o.u = p.x;
    o.v = p.y;
    o.margin = 50;
    rows.push_back(o);
  }
  return rows;
}

TrackOptions Track() {
  TrackOptions t;
  t.threads = 1;
  t.filter.enabled = true;
  t.accept_ids = {5};
  return t;
}

// A tag detected in frame 0 and moving 7 px a frame (then 9, accelerating) is found in the
// frames after it from the prediction, with its corners within 0.3 px of the true ones
// (the black square's edges are pixel-sharp, noise sigma 2). Frame 3 shows another tag (7)
// where tag 5 is expected: neither is taken there. Frames 4 and 5 are found again across
// that gap. Without chasing (chase_frames 0) nothing is added.
TEST(ChaseMissingViews, FindsSmallMovingTagAndRefusesOtherIds) {
  ChaseDir dir;
  const int xs[] = {60, 67, 74, 83, 92, 101};
  for (int f = 0; f < 6; ++f) {
    const int id = f == 3 ? 7 : 5;
    cv::imwrite((dir.path() / "cam00" / cv::format("%06d.png", f)).string(),
                Frame(id, xs[f], 100, f));
  }
  // Tag 5 detected in frame 0 only. The chase runs up to the last frame with observations:
  // a row of tag 9 (not accepted, so not chased) in frame 5 makes that frame 5.
  std::vector<Observation2d> obs = Rows(0, 5, Corners(xs[0], 100));
  for (Observation2d& o : Rows(5, 9, Corners(200, 20))) obs.push_back(o);
  GuidedOptions off;
  off.chase_frames = 0;
  EXPECT_EQ(ChaseMissingViews(dir.path(), {"cam00"}, obs, {}, Track(), off, nullptr).size(),
            obs.size());

  GuidedOptions on;
  GuidedSummary summary;
  const std::vector<Observation2d> out =
      ChaseMissingViews(dir.path(), {"cam00"}, obs, {}, Track(), on, &summary);
  std::map<int, std::array<cv::Point2d, 4>> found;
  for (const Observation2d& o : out) {
    if (o.tag == 7) ADD_FAILURE() << "tag 7 was taken in frame " << o.frame;
    if (o.tag != 5 || o.corner < 0) continue;
    EXPECT_EQ(o.source, "detected");
    found[o.frame][o.corner] = cv::Point2d(o.u, o.v);
  }
  EXPECT_EQ(found.count(3), 0u) << "tag 5 taken where tag 7 is";
  for (int f : {1, 2, 4, 5}) {
    ASSERT_EQ(found.count(f), 1u) << "frame " << f << " not found";
    const auto truth = Corners(xs[f], 100);
    for (int k = 0; k < 4; ++k) {
      EXPECT_LT(cv::norm(found[f][k] - truth[k]), 0.3) << "frame " << f << " corner " << k;
    }
  }
  EXPECT_EQ(summary.chase_found, 4);
  EXPECT_GE(summary.chase_requests, 5);
}

PredictedView View(int frame, int tag, const std::array<cv::Point2d, 4>& corners) {
  PredictedView v;
  v.frame = frame;
  v.camera = "cam00";
  v.tag = tag;
  v.corners = corners;
  return v;
}

// A tag that its camera never detected (so the chase has nothing to go on) is found where a
// model places it, 1.2 px off (a solved pose's marker error is about 2 mm, under a pixel
// here), with its corners within 0.3 px of the true ones. Where the model places tag 5 and
// tag 7 is shown, nothing is taken; a view already detected, a tag not accepted and a
// prediction outside the image are not searched. The view's tracked rows are replaced.
TEST(DetectAtPredictedViews, FindsATagNoCameraDetectedNearbyAndRefusesOtherIds) {
  ChaseDir dir;
  const int xs[] = {60, 150, 90};
  for (int f = 0; f < 3; ++f) {
    const int id = f == 1 ? 7 : 5;
    cv::imwrite((dir.path() / "cam00" / cv::format("%06d.png", f)).string(),
                Frame(id, xs[f], 100, f));
  }
  // Tag 5 detected in frame 2 only, and only followed (tracked) in frame 0.
  std::vector<Observation2d> obs = Rows(2, 5, Corners(xs[2], 100));
  for (Observation2d o : Rows(0, 5, Corners(xs[0] + 3, 100))) {
    o.source = "tracked";
    obs.push_back(o);
  }
  auto off = [](std::array<cv::Point2d, 4> c, double dx, double dy) {
    for (cv::Point2d& p : c) p += cv::Point2d(dx, dy);
    return c;
  };
  const std::vector<PredictedView> views = {
      View(0, 5, off(Corners(xs[0], 100), 1.2, -0.8)),  // found
      View(1, 5, off(Corners(xs[1], 100), 0.5, 0.5)),   // tag 7 there: refused
      View(2, 5, Corners(xs[2], 100)),                  // already detected
      View(0, 9, Corners(200, 20)),                     // id not accepted
      View(2, 5, off(Corners(0, 100), -10, 0)),         // outside the image
  };
  // The chase alone finds nothing: frame 0 is 2 frames from the detection in frame 2, but
  // tag 7 stands in frame 1 between them, and the tracked corners are 3 px off.
  GuidedOptions options;
  for (const Observation2d& o :
       ChaseMissingViews(dir.path(), {"cam00"}, obs, {}, Track(), options, nullptr)) {
    EXPECT_FALSE(o.frame == 0 && o.source == "detected") << "the chase found frame 0";
  }
  GuidedSummary summary;
  const std::vector<Observation2d> out =
      DetectAtPredictedViews(dir.path(), {"cam00"}, obs, views, {}, Track(), options, &summary);
  std::map<int, std::array<cv::Point2d, 4>> found;
  for (const Observation2d& o : out) {
    if (o.tag == 7 || o.tag == 9) ADD_FAILURE() << "tag " << o.tag << " taken";
    if (o.tag != 5 || o.corner < 0) continue;
    EXPECT_EQ(o.source, "detected") << "frame " << o.frame;
    found[o.frame][o.corner] = cv::Point2d(o.u, o.v);
  }
  EXPECT_EQ(found.count(1), 0u) << "tag 5 taken where tag 7 is";
  ASSERT_EQ(found.count(0), 1u) << "frame 0 not found";
  const auto truth = Corners(xs[0], 100);
  for (int k = 0; k < 4; ++k) EXPECT_LT(cv::norm(found[0][k] - truth[k]), 0.3) << "corner " << k;
  EXPECT_EQ(out.size(), 10u);  // frames 0 and 2, five rows each
  EXPECT_EQ(summary.predicted_requests, 2);
  EXPECT_EQ(summary.predicted_found, 1);
}

// A tag facing the camera, inside the image and big enough is kept, at its projection; one
// turned away, one outside the image and one too small are not.
TEST(ProjectPredictedTags, KeepsTagsThatFaceTheCameraInsideTheImage) {
  Rig rig;
  Camera cam;
  cam.name = "cam00";
  cam.width = 320;
  cam.height = 240;
  cam.K << 500, 0, 160, 0, 500, 120, 0, 0, 1;
  rig.cameras.push_back(cam);
  // Corner k in the tag's frame (z out of its face), 5 cm tag: 25 px at 1 m.
  auto tag = [](const Eigen::Vector3d& centre, double size, double face_z) {
    const double h = size / 2;
    const double x[] = {-h, h, h, -h}, y[] = {-h, -h, h, h};
    std::array<Eigen::Vector3d, 4> c;
    // face_z -1: the tag's z towards the camera at the origin (x mirrored to stay a rotation).
    for (int k = 0; k < 4; ++k) c[k] = centre + Eigen::Vector3d(face_z * x[k], y[k], 0);
    return c;
  };
  PredictedTags tags;
  tags[{0, 1}] = tag({0, 0, 1}, 0.05, -1);      // facing: kept
  tags[{0, 2}] = tag({0.1, 0, 1}, 0.05, 1);     // turned away
  tags[{0, 3}] = tag({0.4, 0, 1}, 0.05, -1);    // centre at u = 360: outside
  tags[{1, 1}] = tag({0, 0.05, 1}, 0.015, -1);  // 7.5 px edges, under min_edge_px
  const auto views = ProjectPredictedTags(rig, {"cam00"}, tags, GuidedOptions{});
  ASSERT_EQ(views.size(), 1u);
  EXPECT_EQ(views[0].tag, 1);
  EXPECT_EQ(views[0].frame, 0);
  EXPECT_EQ(views[0].camera, "cam00");
  // Corner 0 (x mirrored: +2.5 cm, -2.5 cm) at u = 160 + 12.5, v = 120 - 12.5.
  EXPECT_NEAR(views[0].corners[0].x, 172.5, 1e-9);
  EXPECT_NEAR(views[0].corners[0].y, 107.5, 1e-9);
  EXPECT_THROW(ProjectPredictedTags(rig, {"cam01"}, tags, GuidedOptions{}), Error);
}

}  // namespace
}  // namespace muybridge::tracking
