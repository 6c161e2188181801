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
  std::array<cv::Point2d, 4> corners;  // corner k as DESIGN.md §2 numbers them, OpenCV pixels
  cv::Point2d center;
  double decision_margin = 0;
  int hamming = 0;
};

struct DetectorOptions {
  std::string family = "tag36h11";
  double quad_decimate = 1.0;   // >1 is faster and finds fewer small tags
  double quad_sigma = 0.0;      // Gaussian blur before quad detection
  bool refine_edges = true;
  int threads = 1;              // threads inside this one detector
  double min_decision_margin = 20;  // detections below are dropped
  int max_hamming = 1;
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
  // Detects tags in an 8-bit grey image (viewed, not copied).
  std::vector<TagDetection> Detect(const cv::Mat& grey) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The official image of tag `id` of `family`, upright, with its one-cell white border:
// 8-bit, 0 black and 255 white, (black-square cells + 2) pixels square (10×10 for 36h11).
// The black square spans pixels 1 .. n-2. Throws Error for an unknown family or id.
cv::Mat TagImage(const std::string& family, int id);
// Cells across the outer black square (8 for tag36h11).
int TagBlackCells(const std::string& family);

}  // namespace muybridge::tracking
