// Chasing missed views (ChaseMissingViews, tracking/src/small_tags.cc).
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>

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

}  // namespace
}  // namespace muybridge::tracking
