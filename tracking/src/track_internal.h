// Shared between TrackTake (tracks.cc) and temporal tracking (temporal.cc); not installed.
#pragma once

#include <array>
#include <atomic>
#include <exception>
#include <filesystem>
#include <functional>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "muybridge/tracking/apriltag.h"
#include "muybridge/tracking/tracks.h"

namespace muybridge::tracking::internal {

// What one camera's worker produced.
struct CameraTrack {
  std::vector<Observation2d> obs;
  int frames = 0;
  long detections = 0;
  long rejected = 0;
  long rejected_geometry = 0;
  long tracked = 0;
  long backfilled = 0;
  long verified = 0;
  long verified_flowed = 0;
  long full_frame_passes = 0;
  long roi_passes = 0;
  long region_passes = 0;
  double decode_s = 0;
  double detect_s = 0;
  double detect_cpu_s = 0;
  double full_frame_s = 0;
  double roi_s = 0;
  double subject_s = 0;
  double region_s = 0;
  double verify_s = 0;
  double flow_s = 0;
  std::exception_ptr error;
};

// CPU time of the calling thread, seconds.
double ThreadCpuSeconds();

// Five rows (corners 0-3, then the centre as corner -1) of one tag view.
void AppendTagRows(int frame, const std::string& camera, int id,
                   const std::array<cv::Point2d, 4>& corners, const cv::Point2d& center,
                   const std::string& source, double margin, std::vector<Observation2d>* obs);

// Keeps the detections of `found` (in the coordinates of an image of `size`) that pass the
// id list and, when enabled, the geometry filter; one per id, the larger margin winning.
// Counts what it rejects in `out`.
void KeepBest(const std::vector<TagDetection>& found, const cv::Size& size,
              const TrackOptions& options, CameraTrack* out, std::map<int, TagDetection>* best);

// Runs work(i, stop) for every camera i on up to `threads` threads (the caller's among them),
// cameras handed out in turn. The first failure stops the others (`stop` turns true) and is
// rethrown once all have ended, the lowest camera's first; an exception that is not an Error
// becomes one naming the camera's video (FindFrameSource) under video_dir.
void ForEachCamera(const std::filesystem::path& video_dir, const std::vector<std::string>& cameras,
                   int threads, const std::function<void(int, const std::atomic<bool>&)>& work);

// Whether a tag found in `crop` of an image of `image` size (corners in crop pixels) is cut
// by an edge of the crop that is not the image's: the tag with its white border (as
// RejectReason's border test) comes within filter.border_px of that edge, so its corners
// would not be those of the whole tag.
bool CutByCropEdge(const TagDetection& d, const cv::Rect& crop, const cv::Size& image,
                   const DetectionFilter& filter);

// The largest distance of `to`'s corners from the affine map of `from` that fits them best
// (least squares: 6 unknowns for 8 coordinates), in pixels: how far a flowed quad moved
// otherwise than a distant plane does (TemporalOptions::flow_max_affine_px).
double AffineMisfitPx(const std::array<cv::Point2d, 4>& from, const std::array<cv::Point2d, 4>& to);

// The per-camera loops: every frame full-frame, or temporal tracking.
void TrackCameraFullFrame(const std::filesystem::path& video_dir, const std::string& camera,
                          const TrackOptions& options, const AprilTagDetector& detector,
                          const std::atomic<bool>& stop, CameraTrack* out);
void TrackCameraTemporal(const std::filesystem::path& video_dir, const std::string& camera,
                         const TrackOptions& options, const AprilTagDetector& detector,
                         const std::atomic<bool>& stop, CameraTrack* out);

}  // namespace muybridge::tracking::internal
