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
  int corner = 0;   // 0-3, or -1 for the centre
  double u = 0, v = 0;  // OpenCV pixels
  std::string source = "detected";  // or "tracked"
  double margin = 0;  // decision margin of the detection
};

void WriteTracks2dCsv(const std::filesystem::path& path, const std::vector<Observation2d>& obs);
std::vector<Observation2d> ReadTracks2dCsv(const std::filesystem::path& path);

struct TrackOptions {
  DetectorOptions detector;
  int threads = 2;            // cameras decoded and detected in parallel, one detector each
  std::set<int> accept_ids;   // tag ids to keep (from subject.json); others are rejected
  bool IsValid(std::string* error) const;
};

struct TrackTiming {
  double decode_s = 0;  // summed over threads
  double detect_s = 0;  // summed over threads
  double wall_s = 0;
};

struct TrackSummary {
  int cameras = 0;
  int frames = 0;           // the largest frame count over cameras
  long detections = 0;      // tag detections kept
  long rejected = 0;        // detections with ids not accepted
  TrackTiming timing;
};

// Detects tags in every frame of every camera (capture::FrameSource under video_dir),
// in parallel over cameras. Throws Error naming the file for a missing or broken video.
std::vector<Observation2d> TrackTake(const std::filesystem::path& video_dir,
                                     const std::vector<std::string>& cameras,
                                     const TrackOptions& options, TrackSummary* summary);

// One row of markers3d.csv.
struct Marker3d {
  int frame = 0;
  int tag = 0;
  int corner = 0;  // 0-3
  Eigen::Vector3d x = Eigen::Vector3d::Zero();  // metres, world
  int ncams = 0;
  double reproj_px = 0;  // RMS reprojection error over the cameras used
  bool filled = false;
};

struct TriangulationOptions {
  int min_cameras = 2;
  // A camera whose reprojection error exceeds max(outlier_px, outlier_factor · median) is
  // left out and the point re-solved (while at least min_cameras remain).
  double outlier_px = 2.0;
  double outlier_factor = 4.0;
  // Points whose final RMS reprojection error exceeds this are dropped.
  double max_reproj_px = 3.0;
  bool IsValid(std::string* error) const;
};

struct TriangulationSummary {
  long points = 0;          // corner samples triangulated
  long dropped = 0;         // samples with >= min_cameras that failed
  long outlier_views = 0;   // views left out as outliers
  double reprojection_rms_px = 0;
  double seconds = 0;
};

// Triangulates every (frame, tag, corner 0-3) seen by at least min_cameras cameras:
// N-view DLT on undistorted normalized coordinates, refined by minimizing reprojection
// error, outlier cameras left out.
std::vector<Marker3d> Triangulate(const Rig& rig, const std::vector<Observation2d>& obs,
                                  const TriangulationOptions& options,
                                  TriangulationSummary* summary);

void WriteMarkers3dCsv(const std::filesystem::path& path, const std::vector<Marker3d>& markers);
std::vector<Marker3d> ReadMarkers3dCsv(const std::filesystem::path& path);
// OpenSim TRC (millimetres): one marker per tag corner, named "tag<id>_c<k>".
void WriteTrc(const std::filesystem::path& path, const std::vector<Marker3d>& markers, double fps,
              int num_frames);

}  // namespace muybridge::tracking
