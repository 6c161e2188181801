// Inverse kinematics: fit a Skeleton's pose to 3D marker observations, frame by frame.
//
// IkSolver (Ceres): per frame, warm-started from the previous frame, it minimises
//   sum over observed tag corners  rho(|x_model - x_observed|^2 · weight)
//   + sum over DOFs  (w_motion · (q - q_prev))^2        (the notes' "minimise joint motion")
// with hinge and saddle limits as parameter bounds and sockets (and the root rotation) on
// SO(3) as quaternions with a manifold, so that no socket sits on a singular Euler chart.
// GradientDescentSolver is the lecture notes' baseline: finite-difference dE/dθ on the
// Euler angles, θ ← θ − μ·dE/dθ. Both share the interface below.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::ik {

// One observed 3D position of one tag corner (triangulated marker).
struct MarkerObservation {
  int marker = 0;   // index into Skeleton::markers
  int corner = 0;   // 0-3
  Eigen::Vector3d x_in_world = Eigen::Vector3d::Zero();  // metres
  double weight = 1.0;  // relative weight (gap-filled or tracked samples lower)
};

struct FrameObservations {
  int frame = 0;
  std::vector<MarkerObservation> markers;
};

struct IkOptions {
  // Scale of the robust (Cauchy) loss on marker distances, metres: residuals well above it
  // count less and less, so one wrong marker does not throw the pose.
  double robust_scale_m = 0.01;
  // Weight of the minimal-motion term per DOF (per radian; per metre for the root's
  // translation this is multiplied by translation_motion_scale). 0 turns it off.
  double motion_weight = 0.002;
  double translation_motion_scale = 1.0;
  // Solver iterations per frame.
  int max_iterations = 50;
  // A frame is flagged when fewer than this many distinct markers are observed (a rigid
  // segment needs a tag; the whole body needs enough constraints).
  int min_markers = 3;
  // A frame is flagged when its RMS marker residual exceeds this (metres).
  double flag_rms_m = 0.02;
  // Threads Ceres may use inside one frame's solve (1: single-threaded, as the report's
  // ms_per_frame is measured).
  int num_threads = 1;

  bool IsValid(std::string* error) const;
};

struct FrameResult {
  int frame = 0;
  Eigen::VectorXd pose;    // DOF vector (metres, radians)
  bool flagged = false;    // true: the pose could not be determined; pose is the warm start
  std::string flag_reason;
  int iterations = 0;
  double cost = 0;         // final cost
  double rms_m = 0;        // RMS marker residual, metres (over the frame's observations)
  double max_m = 0;        // largest marker residual, metres
};

struct IkSummary {
  int frames = 0;
  int solved = 0;
  int flagged = 0;
  double total_seconds = 0;   // wall clock of the whole solve
  double mean_iterations = 0;
  std::string solver;         // "ceres" or "gradient-descent"
  std::string BriefReport() const;
};

class PoseSolver {
 public:
  virtual ~PoseSolver() = default;
  // Solves one frame, warm-started from `initial` (a DOF vector). `previous` is the pose
  // the minimal-motion term pulls towards (usually the same as initial).
  virtual FrameResult Solve(const FrameObservations& obs, const Eigen::VectorXd& initial,
                            const Eigen::VectorXd& previous) = 0;
};

// The Ceres solver. The skeleton must outlive the solver.
std::unique_ptr<PoseSolver> MakeCeresSolver(const Skeleton& s, const IkOptions& options);

struct GradientDescentOptions {
  double step = 0.5;            // μ, scaled per DOF as described in the implementation
  double fd_delta = 1e-6;       // Δθ for the finite difference (radians; metres for the root)
  int max_iterations = 20000;   // per frame
  double tolerance = 1e-12;     // stop when E changes less than this between iterations
  int min_markers = 3;
  double flag_rms_m = 0.02;
  bool IsValid(std::string* error) const;
};
std::unique_ptr<PoseSolver> MakeGradientDescentSolver(const Skeleton& s,
                                                      const GradientDescentOptions& options);

// A pose that places the skeleton roughly over the observations (root translation at the
// observations' centroid minus the rest offset; rotations at rest). Used for frame 0.
Eigen::VectorXd InitialPose(const Skeleton& s, const FrameObservations& obs);

// Solves every frame in order, each warm-started from the last solved one. Frames with no
// usable observations are flagged. Fills `summary`.
std::vector<FrameResult> SolveSequence(const Skeleton& s, PoseSolver& solver,
                                       const std::vector<FrameObservations>& frames,
                                       IkSummary* summary);

}  // namespace muybridge::ik
