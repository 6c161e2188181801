// Inverse kinematics: fit a Skeleton's pose to 3D marker observations, frame by frame.
//
// IkSolver (Ceres): per frame, warm-started from the previous frame, it minimises
//   sum over observed tags  rho(sum over the tag's corners |x_model - x_observed|^2 · weight)
//   + sum over DOFs  (w_motion · (q - q_prev))^2        (the notes' "minimise joint motion")
// with hinge and saddle limits as parameter bounds and sockets (and the root rotation) on
// SO(3) as quaternions (ceres::EigenQuaternionManifold, stored x, y, z, w), so that no socket
// sits on a singular Euler chart. rho is a Cauchy loss of scale robust_scale_m·sqrt(corners
// of the tag), which treats a whole tag displaced by d like one corner displaced by d.
// Socket (and root) Euler limits are a soft penalty on the Euler angles in the joint's order,
// and a socket's swing cone and twist limit (Joint::swing_limit, twist_limit) a soft penalty
// on its swing-twist decomposition; returned poses are converted back to Euler DOFs
// (unwrapped towards the previous pose), projected onto the cone and twist range and
// clamped, so no returned pose breaks a limit. One residual block per observed tag, over the
// parameter blocks of the chain root→segment only, with analytic Jacobians (3× faster than
// DynamicAutoDiffCostFunction here; both are checked against each other in the tests). A
// tag with all 4 corners observed has its 12 residuals compressed exactly to 9 (the same
// cost, gradient and Gauss-Newton matrix; its loss shifted by the constant remainder): the
// same poses for about 0.8× the CPU.
// Sparse normal equations (a tag's rows touch only its chain's columns: 0.82x the CPU of
// dense ones for the human on a real take, 0.93x for the horse, the same iterates).
// Hinge/saddle angles that reach a bound are held there and released when the gradient
// points back inside (an active set: Ceres' projected steps stall on an active bound), and
// from a far warm start the Cauchy scale is graduated down from the median corner distance.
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
  int marker = 0;                                        // index into Skeleton::markers
  int corner = 0;                                        // 0-3
  Eigen::Vector3d x_in_world = Eigen::Vector3d::Zero();  // metres
  double weight = 1.0;  // relative weight (gap-filled or tracked samples lower)
};

// One tag corner that a single camera saw (a tag no second camera saw, so never
// triangulated): the corner lies on the camera's ray origin + s·direction, s > 0. The Ceres
// solver fits it by the corner's distance from the ray (metres, like a marker's distance,
// about the pixel error times depth / focal length); other code ignores rays.
struct RayObservation {
  int marker = 0;  // index into Skeleton::markers
  int corner = 0;  // 0-3
  int camera = 0;  // index into the rig (corners of one tag in one camera share a loss)
  Eigen::Vector3d origin_in_world = Eigen::Vector3d::Zero();      // the camera centre
  Eigen::Vector3d direction_in_world = Eigen::Vector3d::UnitZ();  // unit
  double weight = 1.0;
};

struct FrameObservations {
  int frame = 0;
  std::vector<MarkerObservation> markers;
  std::vector<RayObservation> rays;  // --fit hybrid: the single-view corners (fit2d.h AddRays)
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
  // Ceres' function_tolerance (relative cost change that ends a frame's solve).
  double function_tolerance = 1e-7;
  // A frame is flagged when fewer than this many distinct markers are observed (a rigid
  // segment needs a tag; the whole body needs enough constraints).
  int min_markers = 3;
  // A frame is flagged when its RMS marker residual exceeds this (metres).
  double flag_rms_m = 0.02;
  // Threads Ceres may use inside one frame's solve (1: single-threaded, as the report's
  // ms_per_frame, the solving thread's CPU time per frame, is measured).
  int num_threads = 1;

  bool IsValid(std::string* error) const;
};

struct FrameResult {
  int frame = 0;
  Eigen::VectorXd pose;  // DOF vector (metres, radians)
  bool flagged = false;  // true: the pose could not be determined; pose is the warm start
  std::string flag_reason;
  int iterations = 0;
  double cost = 0;  // final cost
  // Residuals of the solved pose (also for a flagged frame, to show why it was flagged).
  double rms_m = 0;  // RMS marker residual, metres (over the frame's observations)
  double max_m = 0;  // largest marker residual, metres
  // Observations farther than 3·flag_rms_m from the solved model. They count in rms_m and
  // max_m but not in the flag tests (rms, min_markers), so one wrong marker flags no frame;
  // a frame with more than a quarter of its observations outlying is flagged.
  int outliers = 0;
};

struct IkSummary {
  int frames = 0;
  int solved = 0;
  int flagged = 0;
  double total_seconds = 0;    // wall clock of the whole solve
  // The solving thread's CPU time (CLOCK_THREAD_CPUTIME_ID) over the whole solve: the
  // report's cpu_ms_per_frame (ms_per_frame is total_seconds'), which other processes' load
  // does not inflate.
  double cpu_seconds = 0;
  double mean_iterations = 0;  // over all frames (a frame flagged before solving counts 0)
  std::string solver;          // "ceres" or "gradient-descent"
  std::string BriefReport() const;
};

class PoseSolver {
 public:
  virtual ~PoseSolver() = default;
  // "ceres" or "gradient-descent" (IkSummary::solver).
  virtual std::string Name() const { return ""; }
  // Solves one frame, warm-started from `initial` (a DOF vector). `previous` is the pose
  // the minimal-motion term pulls towards (usually the same as initial) and the hint that
  // Euler angles are unwrapped towards; empty when there is none (the first frame of a
  // sequence): then there is no motion term and the hint is `initial`.
  virtual FrameResult Solve(const FrameObservations& obs, const Eigen::VectorXd& initial,
                            const Eigen::VectorXd& previous) = 0;
};

// The Ceres solver. The skeleton must outlive the solver.
std::unique_ptr<PoseSolver> MakeCeresSolver(const Skeleton& s, const IkOptions& options);

struct GradientDescentOptions {
  // μ. DOF d steps by μ·(dE/dθ_d)/c_d, c_d a bound of ∂²E/∂θ_d² at the start pose (2·Σw for a
  // translation, 2·Σw·ℓ² for a rotation, ℓ from the joint to each corner it moves); μ grows
  // ×1.2 after a step that lowers E and halves after one that does not (gradient_descent.cc).
  double step = 0.5;
  double fd_delta = 1e-6;      // Δθ for the finite difference (radians; metres for the root)
  int max_iterations = 20000;  // per frame
  double tolerance = 1e-12;    // stop when E changes less than this between iterations
  int min_markers = 3;
  double flag_rms_m = 0.02;
  bool IsValid(std::string* error) const;
};
std::unique_ptr<PoseSolver> MakeGradientDescentSolver(const Skeleton& s,
                                                      const GradientDescentOptions& options);

// A pose that places the skeleton roughly over the observations: joints at rest (clamped into
// their limits), the root placed by a rigid fit (Eigen::umeyama) of the rest-pose corners to
// the observed ones — those on the root segment when they span a plane, else all of them —
// or, with fewer than 3 usable corners, by the observations' centroid minus the rest
// centroid. Used for frame 0.
Eigen::VectorXd InitialPose(const Skeleton& s, const FrameObservations& obs);

// Solves every frame in order, each warm-started from the last solved one (previous = that
// pose) carried on at the velocity of the last two when they are the frame's immediate
// predecessors; until a frame is solved, from InitialPose with no previous pose (the first
// solved frame is then solved again from the next solved frame's pose and near it). Frames with
// no usable observations are flagged (their pose: the last solved one). A joint that
// nothing on its segment or below observes in a solved frame (a limb out of every view as
// the subject enters or leaves a line rig's cameras) is interpolated between the nearest
// solved frames that observe it (a cubic Hermite whose tangents come from the next observed
// frames out, Catmull-Rom; linear without them, or next to a frame where the joint sits on a
// limit; the nearest one's DOFs at the ends of the take), by its segment's world rotation or
// its own DOFs, whichever its observed frames show the smoother. Clamped to its limits; the fit is
// unchanged. Fills `summary`.
std::vector<FrameResult> SolveSequence(const Skeleton& s, PoseSolver& solver,
                                       const std::vector<FrameObservations>& frames,
                                       IkSummary* summary);

}  // namespace muybridge::ik
