// 2D tracks and 3D marker trajectories: detection over a whole take, tracks2d.csv,
// triangulation, markers3d.csv and markers.trc (DESIGN.md §5).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "muybridge/capture/camera.h"
#include "muybridge/tracking/apriltag.h"

namespace muybridge::tracking {

// One row of tracks2d.csv.
struct Observation2d {
  int frame = 0;
  std::string camera;
  int tag = 0;
  int corner = 0;                   // 0-3, or -1 for the centre
  double u = 0, v = 0;              // OpenCV pixels
  std::string source = "detected";  // or "tracked"
  double margin = 0;                // decision margin of the detection
};

// Rows sorted by frame, camera, tag, corner; written atomically.
void WriteTracks2dCsv(const std::filesystem::path& path, const std::vector<Observation2d>& obs);
std::vector<Observation2d> ReadTracks2dCsv(const std::filesystem::path& path);

struct TrackOptions {
  DetectorOptions detector;
  int threads = 2;           // cameras decoded and detected in parallel, one detector each
  std::set<int> accept_ids;  // tag ids to keep (from subject.json); others are rejected
  bool IsValid(std::string* error) const;
};

struct TrackTiming {
  double decode_s = 0;  // summed over threads
  double detect_s = 0;  // summed over threads
  double wall_s = 0;
};

struct TrackSummary {
  int cameras = 0;
  int frames = 0;       // the largest frame count over cameras
  long detections = 0;  // tag detections kept
  long rejected = 0;    // detections with ids not accepted
  TrackTiming timing;
};

// Detects tags in every frame of every camera (capture::FrameSource under video_dir),
// in parallel over cameras (one detector per worker thread). Each kept detection gives
// five rows (corners 0-3 and the centre, -1), source "detected"; frames are numbered from
// 0 in each camera's own clock; a tag id found twice in one image keeps the detection with
// the larger margin. The result is sorted by frame, camera, tag, corner. Throws Error
// naming the file for a missing or broken video (rethrown in the calling thread).
std::vector<Observation2d> TrackTake(const std::filesystem::path& video_dir,
                                     const std::vector<std::string>& cameras,
                                     const TrackOptions& options, TrackSummary* summary);

// One row of markers3d.csv.
struct Marker3d {
  int frame = 0;
  int tag = 0;
  int corner = 0;                               // 0-3
  Eigen::Vector3d x = Eigen::Vector3d::Zero();  // metres, world
  int ncams = 0;
  double reproj_px = 0;  // RMS reprojection error over the cameras used
  bool filled = false;
};

struct TriangulationOptions {
  int min_cameras = 2;  // distinct cameras a corner sample needs
  // A camera whose reprojection error exceeds max(outlier_px, outlier_factor · median) is
  // left out and the point re-solved (while at least min_cameras remain). Precisely: when
  // some view is off by more than outlier_px, the point is re-started from the largest set
  // of views that agree within outlier_px with a two-view point, views are set aside one at
  // a time (the one whose removal fits the rest best) while one is still off by more than
  // outlier_px, and every view set aside that lies within max(outlier_px, outlier_factor ·
  // median of the kept views' errors) of the final point is taken back.
  double outlier_px = 2.0;  // pixels
  double outlier_factor = 4.0;
  // Points whose final RMS reprojection error exceeds this (pixels) are dropped.
  double max_reproj_px = 3.0;
  bool IsValid(std::string* error) const;
};

struct TriangulationSummary {
  long points = 0;         // corner samples triangulated
  long dropped = 0;        // samples with >= min_cameras that failed
  long outlier_views = 0;  // views left out as outliers
  double reprojection_rms_px = 0;
  double seconds = 0;
};

// Triangulates every (frame, tag, corner 0-3) seen by at least min_cameras cameras:
// N-view DLT on undistorted normalized coordinates, refined by minimizing reprojection
// error, outlier cameras left out. Multiple rows of one camera for one sample: `detected`
// wins over `tracked`, then the larger margin. Throws Error for a camera not in the rig.
// Output sorted by frame, tag, corner; deterministic whatever the thread count.
std::vector<Marker3d> Triangulate(const Rig& rig, const std::vector<Observation2d>& obs,
                                  const TriangulationOptions& options,
                                  TriangulationSummary* summary);

// Rows sorted by frame, tag, corner; metres with 10 significant digits; atomic.
void WriteMarkers3dCsv(const std::filesystem::path& path, const std::vector<Marker3d>& markers);
std::vector<Marker3d> ReadMarkers3dCsv(const std::filesystem::path& path);
// OpenSim TRC (millimetres): one marker per tag corner that occurs, named "tag<id>_c<k>",
// sorted by tag and corner; max(num_frames, last frame + 1) rows; Frame# counts from 1 and
// Time is frame / fps with frames from 0; empty cells where a marker is missing.
void WriteTrc(const std::filesystem::path& path, const std::vector<Marker3d>& markers, double fps,
              int num_frames);

}  // namespace muybridge::tracking
