// In-betweening, the lecture notes' own use of IK: a few keyframes of end effectors (a
// point on a segment: the foot's position at chosen times, say), a smooth path through them
// per effector, and every in-between frame solved by an IK that reaches the path while
// moving the joints as little as it can from the frame before.
//
//  - The path: a natural cubic spline per coordinate through the keys, parametrised by time.
//    It is C2 (position, velocity and acceleration continuous: no jerk at a key), it passes
//    through every key exactly, and its ends have zero acceleration. Catmull-Rom splines
//    (uniform or centripetal) are only C1, so the velocity of the foot would kink at every
//    key. Before an effector's first key and after its last the target holds still there.
//  - Frames: frame k at time k/fps, k = 0 .. round(t_last·fps), t_last the latest key time
//    of all effectors (motion.csv's numbering and time, DESIGN.md §5).
//  - The IK (Ceres, the machinery of the per-frame solver): per frame
//      Σ_effectors |world_from_link(joint)·point − path(t)|²
//      + Σ_DOFs (motion_weight · (q − q_prev))²    (on SO(3) for sockets and the root)
//    over the joints on the chains root→effector only (every other joint keeps the initial
//    pose, exactly), with the root held at the initial pose unless the file frees it. Hinge
//    and saddle limits are bounds (an active set, as in the per-frame solver), socket Euler
//    limits and swing/twist cones soft penalties; returned poses are projected into every
//    limit and the reported error is that of the projected pose. Each frame is warm-started
//    from the previous one (frame 0 from the initial pose, which is also its q_prev). When a
//    frame's error is above refine_above_m (10 µm) after the solve, it is solved again with
//    q_prev moved to that solution (a proximal step, up to refine_rounds times): the motion
//    term then no longer holds the effector off a path it can reach, and on a path it cannot
//    reach the chain stretches as close as it can.
//  - A frame is reachable for an effector when the solved error is at most reach_tolerance_m
//    (1 mm); runs of unreachable frames are reported as intervals.
// The keyframe file (JSON, "muybridge.keys/1") is documented in docs/FORMATS.md.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::ik {

struct EffectorKey {
  double t = 0;                                        // seconds
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // world, metres
};

struct Effector {
  std::string joint;  // the segment (joint name) that carries the point
  int joint_index = -1;
  Eigen::Vector3d point_in_link = Eigen::Vector3d::Zero();  // metres, in the joint's link frame
  std::vector<EffectorKey> keys;                            // strictly increasing times
};

struct Keyframes {
  double fps = 60;
  // false (the default): the root (translation and rotation) stays at the initial pose, so
  // only the limbs move; true: the root is solved too, under the same minimal-motion term.
  bool root_free = false;
  Eigen::VectorXd initial_pose;  // DOF vector (metres, radians), every limit held
  std::vector<Effector> effectors;
  // A one-line description of each effector for messages: "ankle" or "ankle+[0,0,0.1]".
  std::string EffectorLabel(int e) const;
  // Checks the keys against `s` (joints exist, >= 2 keys, increasing finite times, finite
  // positions, fps > 0, the pose's size); throws Error naming `where` and the problem.
  void Validate(const Skeleton& s, const std::string& where) const;
};

// The default initial pose of a subject: the root at its rest position (the root joint's
// offset), every rotational DOF 0, clamped into its limits.
Eigen::VectorXd RestPose(const Skeleton& s);

// Reads a keyframe file (docs/FORMATS.md) for subject `s`. Throws Error("<path>: ...") with
// one line naming the problem: malformed JSON, wrong schema, unknown joint or DOF, fewer than
// 2 keys, times not increasing, a value that is not a finite number.
Keyframes ReadKeyframes(const std::filesystem::path& path, const Skeleton& s);

// A natural cubic spline through points (t_i, x_i) in 3D, t strictly increasing, at least
// 2 points (with 2 it is the straight line between them). Outside [t_0, t_n] it holds the
// end points (zero velocity there).
class CubicSplinePath {
 public:
  CubicSplinePath() = default;
  CubicSplinePath(const std::vector<double>& t, const std::vector<Eigen::Vector3d>& x);
  explicit CubicSplinePath(const std::vector<EffectorKey>& keys);
  // The position (derivative 0), velocity (1) or acceleration (2) at time t.
  Eigen::Vector3d Evaluate(double t, int derivative = 0) const;

 private:
  std::vector<double> t_;
  std::vector<Eigen::Vector3d> x_, m_;  // m_: second derivatives at the knots
};

struct InbetweenOptions {
  // Weight of the minimal-motion term per radian of joint rotation (metres of effector
  // error that weigh as much as one radian of motion). Larger: stiffer, more lag behind the
  // path before the proximal rounds pull it on; smaller: the redundant DOFs (the leg's swivel
  // about the hip–ankle line) are less held and drift more.
  double motion_weight = 0.01;
  // The root's translation (root_free only): weight per metre, as a factor on motion_weight.
  double translation_motion_scale = 1.0;
  // A frame reaches its target when the effector is within this, metres.
  double reach_tolerance_m = 1e-3;
  int max_iterations = 100;  // per Ceres solve
  // Proximal re-solves of a frame whose error is still above refine_above_m (metres).
  int refine_rounds = 4;
  double refine_above_m = 1e-5;
  bool IsValid(std::string* error) const;
};

struct InbetweenFrame {
  int frame = 0;
  double time = 0;                       // seconds
  std::vector<Eigen::Vector3d> target;   // per effector: the path at `time`
  std::vector<Eigen::Vector3d> reached;  // per effector: where the solved pose puts it
  std::vector<double> error_m;           // per effector: |reached − target|
  int iterations = 0;                    // Ceres iterations of all the frame's solves
};

struct UnreachableInterval {
  int effector = 0;  // index into Keyframes::effectors
  int first_frame = 0, last_frame = 0;
  double max_error_m = 0;
};

struct InbetweenResult {
  Motion motion;  // every frame, numbered from 0
  std::vector<InbetweenFrame> frames;
  std::vector<UnreachableInterval> unreachable;  // by effector, then by frame
  double max_error_m = 0;                        // over all frames and effectors
  double max_reachable_error_m = 0;              // over (frame, effector) pairs within tolerance
  int reachable_samples = 0;                     // (frame, effector) pairs within tolerance
  double total_seconds = 0;                      // wall clock of the solve (one thread)
  double mean_iterations = 0;                    // per frame
  std::string BriefReport() const;
};

// Solves every frame. Throws Error on invalid options or keys (Keyframes::Validate).
InbetweenResult Inbetween(const Skeleton& s, const Keyframes& keys,
                          const InbetweenOptions& options = InbetweenOptions{});

// effectors.csv: frame,time,effector,joint,target_x,target_y,target_z,reached_x,reached_y,
// reached_z,error_mm,reached — one row per frame and effector (effector: its index; reached:
// 1 within the tolerance, else 0); metres except error_mm. Written atomically.
void WriteEffectorsCsv(const std::filesystem::path& path, const Keyframes& keys,
                       const InbetweenResult& result, double reach_tolerance_m);

}  // namespace muybridge::ik
