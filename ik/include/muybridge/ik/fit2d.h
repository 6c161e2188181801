// Fitting the skeleton directly to the 2D tag corners the cameras saw (issue 5, "fit to 2D").
//
// Per frame, ReprojectionSolver minimises
//   sum over (camera, observed tag)  rho(sum over the tag's corners seen by that camera
//                                        weight · |project_cam(x_model) − px_observed|²)
//   + sum over DOFs (motion_weight_px · (q − q_prev))²
// with project_cam the distorted camera model (capture/camera.h, ProjectWorldPoint<T>), so a
// tag seen by a single camera still constrains the pose (a triangulated marker needs two).
// rho is a Cauchy loss of scale robust_scale_px·sqrt(corners in the group). The pose is
// parameterised as the marker solver's (solver.h): root translation, sockets and the root's
// rotation as unit quaternions on ceres::EigenQuaternionManifold, hinge and saddle angles with
// their limits as bounds, socket limits as a soft Euler penalty; returned poses are converted
// to Euler DOFs within the limits (never breaking one). Residuals are in pixels, so the motion
// and limit weights are in pixels per radian.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "muybridge/capture/camera.h"
#include "muybridge/ik/skeleton.h"
#include "muybridge/ik/solver.h"

namespace muybridge::ik {

// One observed tag corner in one camera's image.
struct CornerObservation2d {
  int camera = 0;  // index into Rig::cameras
  int marker = 0;  // index into Skeleton::markers
  int corner = 0;  // 0-3, or -1 for the centre
  Eigen::Vector2d px = Eigen::Vector2d::Zero();  // OpenCV pixels (distorted image)
  double weight = 1.0;                           // relative weight (tracked samples lower)
};

struct FrameObservations2d {
  int frame = 0;
  std::vector<CornerObservation2d> corners;
};

struct Fit2dOptions {
  // Cauchy scale on the reprojection error, pixels.
  double robust_scale_px = 2.0;
  // Minimal-motion weight per radian (per metre for the root translation), in pixels: the
  // marker solver's 0.002 (metres per radian) times ~300 px per metre at 3-4 m.
  double motion_weight_px = 0.6;
  // Soft socket-limit penalty, pixels per radian outside the limit.
  double limit_weight_px = 3000;
  int max_iterations = 50;
  // A frame is flagged with fewer distinct tags than this (seen by any camera).
  int min_markers = 3;
  // A frame is flagged when the RMS reprojection error of its inlier corners exceeds this.
  double flag_rms_px = 4.0;
  // Corners farther than this from their projection are outliers (not in the flag tests).
  double outlier_px = 12.0;
  bool IsValid(std::string* error) const;
};

class ReprojectionSolver {
 public:
  // The skeleton and the rig must outlive the solver.
  ReprojectionSolver(const Skeleton& s, const Rig& rig, const Fit2dOptions& options);
  ~ReprojectionSolver();
  ReprojectionSolver(const ReprojectionSolver&) = delete;
  ReprojectionSolver& operator=(const ReprojectionSolver&) = delete;

  // As PoseSolver::Solve: warm-started from `initial`; `previous` (empty for none) is what the
  // minimal-motion term pulls towards and the hint Euler angles are unwrapped towards.
  // FrameResult::rms_m/max_m hold the reprojection RMS/max in pixels here (not metres).
  FrameResult Solve(const FrameObservations2d& obs, const Eigen::VectorXd& initial,
                    const Eigen::VectorXd& previous);
  const Rig& rig() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

std::unique_ptr<ReprojectionSolver> MakeReprojectionSolver(const Skeleton& s, const Rig& rig,
                                                           const Fit2dOptions& options);

// Reprojection residual statistics of a pose (pixels): RMS over usable corners, max, and the
// number of corners farther than outlier_px.
struct ReprojectionStats {
  double rms_px = 0, max_px = 0, inlier_rms_px = 0;
  int corners = 0, outliers = 0, inlier_markers = 0;
};
ReprojectionStats ComputeReprojectionStats(const Skeleton& s, const Rig& rig,
                                           const Eigen::VectorXd& pose,
                                           const FrameObservations2d& obs, double outlier_px);

// Solves every frame in order, each warm-started from the last solved one. Until a frame is
// solved the warm start is InitialPose(s, init[i]) when `init` (3D observations, same length
// as `frames`, e.g. the triangulated markers) is given and holds any, else the frame is
// flagged. A joint that no observed corner moves takes DOFs interpolated between the nearest
// solved frames that observe it, as in SolveSequence. Fills `summary` (solver "ceres-2d").
std::vector<FrameResult> SolveSequence2d(const Skeleton& s, ReprojectionSolver& solver,
                                         const std::vector<FrameObservations2d>& frames,
                                         const std::vector<FrameObservations>* init,
                                         IkSummary* summary);

// The hybrid fit (--fit hybrid): adds to frames[i].rays one ray (RayObservation, solver.h) per
// corner 0-3 of corners[i] (e.g. the views only one camera saw, single_view2d.csv), through
// the pixel undistorted by the camera model, weighted weight·(the corner's weight), so that the
// marker solver fits the tags no second camera saw too. corners and frames have one entry per
// frame.
void AddRays(const Rig& rig, const std::vector<FrameObservations2d>& corners, double weight,
             std::vector<FrameObservations>* frames);

}  // namespace muybridge::ik
