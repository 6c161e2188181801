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
  // Re-fit each detection's four edges in linear light (FitTagEdges on the linearized
  // frame, or on the frame itself without linearize_srgb) and take the corners where the
  // lines cross. With linearize_srgb, quads are then found on the frame as encoded, which
  // finds more tags: gamma widens the thin white border of small and shadowed tags.
  // Measured on realistic 800×600 frames (tags 16-40 px): 94% of visible views found
  // instead of 91%, corner RMS 0.16 px instead of 0.20 px. Off: the library's corners.
  bool fit_edges_linear = false;
  bool IsValid(std::string* error) const;
};

// One detector (owns an apriltag_detector_t and its family). Not thread-safe: use one per
// thread. The first one made sets glibc's malloc to keep blocks up to 64 MB in the heap
// (the library's per-call working images; see apriltag.cc).
class AprilTagDetector {
 public:
  explicit AprilTagDetector(const DetectorOptions& options);  // throws Error on bad family
  ~AprilTagDetector();
  AprilTagDetector(const AprilTagDetector&) = delete;
  AprilTagDetector& operator=(const AprilTagDetector&) = delete;
  // Detects tags in an 8-bit grey image (viewed, not copied, unless linearize_srgb).
  std::vector<TagDetection> Detect(const cv::Mat& grey) const;
  // Detects tags in `grey` scaled by `scale` (0.25..8: bilinear up, area-averaged down),
  // corners and centres given in grey's pixels. Small tags (2-3 px per cell) are found far
  // more often at scale 2; measured on realistic 800×600 frames, corners were no less
  // accurate. Scaled down (like quad_decimate, which is faster still) only large tags are
  // found. A linearized frame is linearized before it is scaled: interpolating sRGB levels
  // moves edges outwards by ~0.2 px. Edges are fitted (fit_edges_linear) on the frame at
  // its own resolution. Scale 1 is Detect.
  // `other_encoding` (with linearize_srgb and fit_edges_linear): find the quads on the
  // linearized frame instead of the encoded one; each finds some tags the other misses.
  // `quad_decimate` > 0 finds the quads at that decimation instead of the options' (edges
  // refined and codes read at full resolution, as the library does): a fast full-frame pass
  // for the tags large enough.
  std::vector<TagDetection> DetectScaled(const cv::Mat& grey, double scale,
                                         bool other_encoding = false,
                                         double quad_decimate = 0) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Fits the four edges of a tag in `linear` (8-bit grey in linear light, the tag's black
// square on its white border) from corners within about search_px of the true ones: at
// points spaced about 2 px along each edge, the edge lies at the centroid of the squared
// outward (dark to light) gradient across ±search_px along the edge's normal (bilinear
// samples every 0.25 px, gradient over ±1 px); a line is fitted to each edge's points and
// corners are where consecutive lines cross. Returns false, corners untouched, when an edge
// has fewer than 4 points, the lines do not cross, or a corner would move by more than
// search_px + 1.
bool FitTagEdges(const cv::Mat& linear, std::array<cv::Point2d, 4>* corners,
                 double search_px = 2.0);

// Finds a known tag near where it is expected, without the detector: FitTagEdges from
// `corners` (within about search_px), again from the result with half the search and with
// 2 px (as the detector's corners are refined), then reads
// every cell of `tag_image` (TagImage of the tag's family and id; `black_cells` as
// TagBlackCells) through the homography of the fitted corners: a cell counts as white above
// the midpoint between the mean of the cells that should be white and of those that should
// be black. True, with the corners replaced, when at most max_errors cells read wrong and the
// two means differ by at least min_contrast grey levels; `margin` (optional) is then the
// smallest distance of a cell from the midpoint, in grey levels. About 40 µs for a 30 px tag,
// a fifth of the detector on a crop around it.
bool FitKnownTag(const cv::Mat& linear, const cv::Mat& tag_image, int black_cells,
                 std::array<cv::Point2d, 4>* corners, double* margin, int max_errors = 1,
                 double min_contrast = 20, double search_px = 3.0);

// sRGB-encoded 8-bit grey levels to linear light, 8-bit (the lookup table of
// linearize_srgb).
void SrgbToLinear(const cv::Mat& grey, cv::Mat* linear);

// Where a quad's diagonals cross: the centre of a tag seen in perspective (the image of
// its centre under the tag's homography, as the library reports it).
cv::Point2d QuadCenter(const std::array<cv::Point2d, 4>& corners);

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
