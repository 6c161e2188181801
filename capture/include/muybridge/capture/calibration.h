// Multi-camera calibration from a moving AprilTag board (DESIGN.md §4, issue 4).
//
// Input is data, not video: the board's tag corners as each camera saw them, frame by frame
// (the app runs the tag detector over calib/<cam>.mp4; capture uses no other module). Frames
// are numbered on one clock shared by all cameras (calib/ videos are in sync).
//
// Output: every camera's intrinsics (fx, fy, cx, cy), distortion (OpenCV k1, k2, p1, p2, k3)
// and cam_from_world, in one metric world frame set by the board lying on the ground.
//
// Steps:
//  1. Views: one (camera, frame) with at least `min_tags_per_view` board tags is usable.
//  2. Per camera: cv::calibrateCamera on at most `max_init_views` distinct views spread
//     evenly over the take (first as a pinhole, then with distortion; outlier views removed
//     and re-run), then every usable view's board pose (camera_from_board) by cv::solvePnP.
//     Only gross misfits are set aside here (3x the outlier thresholds below): views are
//     dropped, single tags left out of this start but judged again by the adjustment.
//  3. The camera graph: an edge joins two cameras that saw the board in the same frame, at
//     least `min_shared_views` times, weighted by that count. A maximum spanning tree gives
//     each camera's pose relative to the best-connected camera; each edge's relative pose
//     camA_from_camB = camA_from_board · camB_from_board⁻¹ is a robust mean over the shared
//     frames. A graph that is not connected is an Error naming the cameras cut off.
//  4. The world frame — the rule users follow: lay the board on the ground, face up and
//     still, for a second or more, where cameras see it. Each frame's board pose is fitted
//     to all cameras that saw it (cameras from step 3 held fixed); the longest run of
//     consecutive frames in which that pose moves less than `ground_max_step_m` and
//     `ground_max_step_deg` from one frame to the next is "the board on the ground", and its
//     pose there is world_from_board = identity. So the world is the board frame there:
//     origin at the board's centre, x along its rows, y up (out of its face), z along its
//     columns; metric scale comes from the board's tag size and pitch. (Fitting to all
//     cameras matters: one camera alone sees depth too poorly for a 1 mm threshold.)
//  5. One Ceres bundle adjustment over all cameras (intrinsics, distortion, pose as
//     angle-axis + translation) and one board pose per frame (the ground frames share one
//     pose, held at identity: gauge and scale), one residual per observed corner with a
//     Huber loss (DENSE_SCHUR, board poses eliminated first). Solved once, then again with
//     each tag weighted by a corner-noise model fitted to that solve's residuals against the
//     tag's size in pixels (`weight_by_tag_size`) and a weak prior on the tangential
//     distortion (`tangential_prior`). Then outliers, and the problem
//     solved again, up to `max_outlier_rounds` times. A view is an outlier when its score (the
//     median of its tags' RMS) is above `outlier_factor` x the median view score and above
//     `outlier_min_px`; in a frame with an outlier, the board pose that most views agree with
//     wins (each view's own fit is tried), so one bad view cannot carry its frame. Single tags
//     are judged by the same test, but only in a round that dropped no view.
//
// Reprojection figures are RMS of per-corner pixel distances (not Ceres' cost).
#pragma once

#include <Eigen/Core>
#include <array>
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "muybridge/capture/board.h"
#include "muybridge/capture/camera.h"

namespace muybridge {

// One board tag seen by one camera in one frame.
struct BoardObservation {
  int camera = 0;                          // index into the camera names given to Calibrate
  int frame = 0;                           // frame number on the clock all calib/ videos share
  int tag = 0;                             // tag id (ids not on the board are ignored)
  std::array<Eigen::Vector2d, 4> corners;  // corners 0-3 (DESIGN.md §2), OpenCV pixels
};

struct CalibrationOptions {
  // A (camera, frame) view is used only when it sees at least this many board tags.
  int min_tags_per_view = 4;
  // A camera needs at least this many usable views (throws otherwise).
  int min_views_per_camera = 5;
  // cv::calibrateCamera runs on at most this many views per camera, spread evenly over the
  // take (its cost grows fast with views; the bundle adjustment then uses them all).
  int max_init_views = 20;
  // Two cameras are joined in the camera graph when they saw the board in this many frames.
  int min_shared_views = 2;
  // Distortion model: k1, k2, p1, p2 are always estimated; k3 only when false. Fixed (at 0)
  // by default: a free k3 fits the board as well but extrapolates poorly to the parts of
  // the image the board never reached (2.6 px against 0.15 px in the synthetic test).
  bool fix_k3 = true;
  // Tangential distortion (p1, p2) held at 0 when true.
  bool fix_tangential = false;
  // Sigma of a zero-mean Gaussian prior on p1 and p2 (0: none). Tangential distortion
  // trades against the camera's rotation and principal point (its quadratic image terms are
  // close to a small rotation's), and a board that stays in the middle of the image cannot
  // tell them apart; a weak prior, of the size of an ordinary lens's decentring (1e-3),
  // keeps p1, p2 from absorbing the rotation. Human-walk ring: 0.143 deg worst rotation
  // without, 0.139 deg with (5e-4: 0.129 deg).
  double tangential_prior = 1e-3;
  // Weight each tag's residuals by its expected corner noise, from a noise model
  // sigma^2 = a + b / edge^2 (edge: the tag's shortest observed edge, pixels) fitted to the
  // first solve's residuals; then solve again.
  bool weight_by_tag_size = true;
  // Huber loss scale for a corner residual, pixels.
  double robust_loss_px = 1.0;
  // A view is an outlier when its score (median of its tags' RMS, pixels) exceeds both
  // outlier_factor x the median view score and outlier_min_px; a tag, when its RMS does.
  double outlier_factor = 3.0;
  double outlier_min_px = 1.0;
  // Bundle-adjustment rounds that drop outliers and solve again.
  int max_outlier_rounds = 3;
  // Ceres iterations per bundle-adjustment solve.
  int max_iterations = 100;
  // The board on the ground: a frame-to-frame motion of the board's pose (fitted to all
  // cameras) below both of these counts as still ...
  double ground_max_step_m = 0.001;
  double ground_max_step_deg = 0.05;
  // ... for at least this many consecutive frames.
  int ground_min_frames = 5;
  // Threads for Ceres.
  int num_threads = 1;

  bool IsValid(std::string* error) const;
};

struct CameraCalibrationSummary {
  std::string name;
  double rms_px = 0;           // RMS of per-corner reprojection distances over used corners
  int views_used = 0;          // views in the final bundle adjustment
  int views_dropped = 0;       // usable views dropped as outliers
  int views_too_few_tags = 0;  // views with fewer than min_tags_per_view tags
  int tags_dropped = 0;        // single tag observations dropped from kept views
  int corners_used = 0;
};

struct CalibrationSummary {
  std::vector<CameraCalibrationSummary> cameras;  // in the order of the names given
  double rms_px = 0;                              // RMS over every used corner of every camera
  int ground_first_frame = -1;                    // the frames taken as "board on the ground"
  int ground_last_frame = -1;
  int frames_used = 0;                             // frames with at least one used view
  std::string root_camera;                         // the best-connected camera (spanning-tree root)
  int ba_iterations = 0;                           // Ceres iterations over all solves
  int outlier_rounds = 0;                          // solves after the first that dropped outliers
  int observations_ignored = 0;                    // not on the board, non-finite or duplicated
  std::vector<std::pair<int, int>> dropped_views;  // (camera index, frame) of outlier views
  double seconds = 0;                              // wall clock of Calibrate

  // A few lines: overall figures, then one per camera (RMS, views used and dropped).
  std::string BriefReport() const;
};

// Calibrates the rig. `names` and `sizes` (image width x height) give the cameras, in the
// order BoardObservation::camera indexes. Returns one Camera per name, in that order, with
// K, dist (5 coefficients), cam_from_world, width, height and name. Throws Error (one line,
// starting "calibration:") for invalid options or inputs, a camera with too few usable
// views, a camera graph that is not connected (naming the cameras cut off), or no still
// board on the ground. `summary` may be null.
Rig Calibrate(const std::vector<BoardObservation>& observations,
              const std::vector<std::string>& names, const std::vector<cv::Size>& sizes,
              const BoardSpec& board, const CalibrationOptions& options,
              CalibrationSummary* summary);

}  // namespace muybridge
