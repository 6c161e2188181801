// AprilTag detection through the apriltag library (C API wrapped in RAII), with
// coordinates converted to OpenCV's pixel convention (DESIGN.md §2: the library's pixel
// centres sit at +0.5).
#pragma once

#include <array>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace muybridge::tracking {

struct TagDetection {
  int id = 0;
  // Corner k as DESIGN.md §2 numbers them (the library's p[k]), OpenCV pixels. For an
  // upright tag: 0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left (a test checks).
  std::array<cv::Point2d, 4> corners;
  cv::Point2d center;
  double decision_margin = 0;
  int hamming = 0;
};

struct DetectorOptions {
  std::string family = "tag36h11";
  double quad_decimate = 1.0;  // >1 is faster and finds fewer small tags
  double quad_sigma = 0.0;     // Gaussian blur before quad detection
  bool refine_edges = true;
  int threads = 1;                  // threads inside this one detector
  double min_decision_margin = 20;  // detections below are dropped
  int max_hamming = 1;              // also the bit errors the decoder corrects (0..3)
  // Turn sRGB-encoded grey levels back into linear light (an 8-bit lookup table) before
  // detecting. Encoded frames shrink dark squares: TECHNIQUES.md measured corners 0.40 px
  // inside on sRGB frames and 0.03 px after linearizing. On for video that a camera (or
  // the realistic preset) encoded; off for frames stored linear.
  bool linearize_srgb = false;
  bool IsValid(std::string* error) const;
};

// One detector (owns an apriltag_detector_t and its family). Not thread-safe: use one per
// thread.
class AprilTagDetector {
 public:
  explicit AprilTagDetector(const DetectorOptions& options);  // throws Error on bad family
  ~AprilTagDetector();
  AprilTagDetector(const AprilTagDetector&) = delete;
  AprilTagDetector& operator=(const AprilTagDetector&) = delete;
  // Detects tags in an 8-bit grey image (viewed, not copied, unless linearize_srgb).
  std::vector<TagDetection> Detect(const cv::Mat& grey) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Families: tag36h11, tag25h9, tag16h5, tagStandard41h12.
//
// The official image of tag `id` of `family` (apriltag_to_image), upright, one pixel per
// cell, 8-bit, 0 black and 255 white. For the classic families (tag36h11, tag25h9,
// tag16h5) it carries its one-cell white border: (black-square cells + 2) pixels square
// (10×10 for 36h11), the black square spanning pixels 1 .. n-2. For tagStandard41h12
// (9×9, a reversed border with data cells outside it) the detected square is the
// TagBlackCells() cells centred in the image, pixels (n-c)/2 .. (n+c)/2-1. Scale it up
// with INTER_NEAREST; do not use OpenCV's aruco images (rotated 180°, DESIGN.md §2).
// Throws Error for an unknown family or id.
cv::Mat TagImage(const std::string& family, int id);
// Cells across the square whose corners the detector reports: the outer black square of
// the classic families (8 for tag36h11); `width_at_border` of the family.
int TagBlackCells(const std::string& family);

}  // namespace muybridge::tracking
