// Internals of the IK solvers (solver.cc, solver_ceres.cc, gradient_descent.cc), exposed to
// ik/tests only: the Ceres cost functions, Euler extraction with limits, residual figures.
#pragma once

#include <ceres/ceres.h>
#include <ceres/jet.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "muybridge/capture/camera.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/skeleton.h"
#include "muybridge/ik/solver.h"

namespace muybridge::ik::internal {

// The calling thread's CPU time, seconds (CLOCK_THREAD_CPUTIME_ID; IkSummary::cpu_seconds).
double ThreadCpuSeconds();

inline int AxisIndex(char c) { return c == 'x' ? 0 : c == 'y' ? 1 : 2; }

// Size of a joint's parameter block in the Ceres problem: the free root's rotation and a
// socket are unit quaternions stored x, y, z, w (Eigen's order, ceres::EigenQuaternionManifold);
// a saddle has its 2 angles, a hinge its angle (radians).
inline int ParameterBlockSize(JointType t) {
  return t == JointType::kHinge ? 1 : t == JointType::kSaddle ? 2 : 4;
}
inline bool IsQuaternionJoint(JointType t) {
  return t == JointType::kFree || t == JointType::kSocket;
}

// Euler angles of R for a 3-letter order on the "primary" branch: for a Cardan order the
// middle angle in [-pi/2, pi/2], for a proper one in [0, pi]. The other branch is
// OtherEulerBranch(). Templated so that Jets flow through (not at gimbal lock).
template <typename T>
Eigen::Matrix<T, 3, 1> EulerPrimary(const std::string& order, const Mat3<T>& R) {
  using std::acos;
  using std::asin;
  using std::atan2;
  const int i = AxisIndex(order[0]), j = AxisIndex(order[1]), k = AxisIndex(order[2]);
  const bool cyclic = j == (i + 1) % 3;
  const double s = cyclic ? 1.0 : -1.0;
  Eigen::Matrix<T, 3, 1> e;
  if (i != k) {
    T sb = s * R(i, k);
    if (sb > T(1.0)) sb = T(1.0);
    if (sb < T(-1.0)) sb = T(-1.0);
    e[0] = atan2(-s * R(j, k), R(k, k));
    e[1] = asin(sb);
    e[2] = atan2(-s * R(i, j), R(i, i));
  } else {
    const int m = 3 - i - j;
    T cb = R(i, i);
    if (cb > T(1.0)) cb = T(1.0);
    if (cb < T(-1.0)) cb = T(-1.0);
    e[0] = atan2(R(j, i), -s * R(m, i));
    e[1] = acos(cb);
    e[2] = atan2(R(i, j), s * R(i, m));
  }
  return e;
}

// The other Euler solution of the same rotation.
template <typename T>
Eigen::Matrix<T, 3, 1> OtherEulerBranch(const std::string& order, const Eigen::Matrix<T, 3, 1>& e) {
  const T pi(M_PI);
  if (order[0] == order[2]) return {e[0] + pi, -e[1], e[2] + pi};
  return {e[0] + pi, pi - e[1], e[2] + pi};
}

// How far the middle angle is from gimbal lock (|cos| for Cardan, |sin| for proper orders).
double GimbalDistance(const std::string& order, double middle_angle);

// Among the representations of one rotation's Euler angles `e` and its other branch, each
// angle shifted by a multiple of 2π: the one inside `limits` (or violating them least, in
// the sum of squares), closest to `hint` (modulo 2π between the two branches). Returns the branch
// (0: `e`, 1: the other) and the 2π shifts through `branch`/`shift` when not null.
Eigen::Vector3d ChooseEulerWithinLimits(const std::string& order, const Eigen::Vector3d& e,
                                        const DofLimit* limits, const Eigen::Vector3d& hint,
                                        int* branch = nullptr, Eigen::Vector3d* shift = nullptr);

// The Euler DOFs of a socket or free-root motion rotation M: MotionToDofs unwrapped towards
// `hint`, then the representation within the limits closest to it, then clamped into the
// limits (so the result never breaks one).
Eigen::Vector3d EulerDofsWithinLimits(const Joint& j, const Eigen::Matrix3d& M, const double* hint);

// The DOFs of a socket's motion rotation M within both its Euler limits and its swing cone
// and twist limit (about `bone_axis`): the swing-twist clamp and EulerDofsWithinLimits in
// turn until both hold (the Euler clamp is last, so the Euler limits always hold exactly).
// Without a swing/twist limit, EulerDofsWithinLimits.
Eigen::Vector3d SocketDofsWithinLimits(const Joint& j, const Eigen::Vector3d& bone_axis,
                                       const Eigen::Matrix3d& M, const double* hint);
// How far a pose breaks joint j's swing cone and twist limit (radians, 0 inside).
double SwingTwistViolation(const Joint& j, const Eigen::Vector3d& bone_axis, const double* dofs);

// The Ceres parameter layout of a pose: [root translation (3), each joint's block]
// (ParameterBlockSize), quaternions stored x, y, z, w.
struct BlockLayout {
  explicit BlockLayout(const Skeleton& s);
  std::vector<int> offset;  // per joint
  int size = 3;
};
// Writes a DOF vector as blocks (hinge and saddle angles clamped into their limits).
void PoseToBlocks(const Skeleton& s, const BlockLayout& layout, const Eigen::VectorXd& pose,
                  double* blocks);
// The DOF vector of blocks, every limit held (Euler angles unwrapped towards `hint`).
Eigen::VectorXd BlocksToPose(const Skeleton& s, const BlockLayout& layout, const double* blocks,
                             const Eigen::VectorXd& hint);

// One link of a chain root→segment as the marker cost sees it.
struct ChainLink {
  JointType type = JointType::kSocket;
  Eigen::Matrix3d rest = Eigen::Matrix3d::Identity();  // rest_rotation
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();    // in the parent's link frame (not root)
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();     // hinge
  std::string order;                                   // saddle
};
std::vector<ChainLink> MakeChain(const Skeleton& s, int segment);

// The local rotation Rrest·M of a chain link from its parameter block (any scalar).
template <typename T>
Mat3<T> LinkRotation(const ChainLink& l, const T* p) {
  Mat3<T> M;
  if (l.type == JointType::kHinge) {
    M = HingeRotation<T>(l.axis, p[0]);
  } else if (l.type == JointType::kSaddle) {
    M = AxisRotation<T>(l.order[0], p[0]) * AxisRotation<T>(l.order[1], p[1]);
  } else {
    M = Eigen::Map<const Eigen::Quaternion<T>>(p).toRotationMatrix();
  }
  return l.rest.cast<T>() * M;
}

// Residual block of one observed tag: 3 residuals per observed corner,
//   sqrt(weight)·(world_from_segment · corner_in_segment − x_observed),
// over the parameter blocks of the chain root→segment only:
//   [root translation (3), root rotation (4), then each later joint's block].
// Jacobians are analytic (checked with ceres::GradientChecker in the tests).
//
// Compressed (`compress`, for 4 corners spanning a plane: a whole tag): the 12 residuals
// are linear in world_from_segment [R | t] as E·D, E = [R | t]·A − X (A the corners in
// homogeneous coordinates, 4×4 of rank 3, X the observations, D = diag(sqrt(weight))). With
// v the unit null vector of A·D and V (4×3) an orthonormal basis of its complement,
// |E·D|² = |E·D·V|² + |X·D·v|²: the 9 residuals E·D·V (three virtual points R·a + b·t − y)
// carry every pose-dependent part, and residual_shift() = |X·D·v|² is a constant of the
// frame's observations. So the sum of squares, its gradient and its Gauss-Newton matrix
// are those of the 12 rows, with a quarter fewer rows for Ceres to handle; a robust loss
// must be evaluated at (squared norm + residual_shift()) to stay the same.
class MarkerCost : public ceres::CostFunction {
 public:
  MarkerCost(std::vector<ChainLink> chain, std::vector<Eigen::Vector3d> corners_in_segment,
             bool compress = false);
  // Observations for the corners given at construction, same order.
  void SetObservations(const std::vector<Eigen::Vector3d>& x_in_world,
                       const std::vector<double>& weights);
  // Rays instead (RayObservation, solver.h): residual (I − d·dᵀ)(x − origin), the corner's
  // offset from the ray (3 rows of rank 2), for unit directions d. Not when compressed.
  void SetRays(const std::vector<Eigen::Vector3d>& origins,
               const std::vector<Eigen::Vector3d>& directions, const std::vector<double>& weights);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;
  bool compressed() const { return compressed_; }
  // What the residuals' sum of squares lacks of the corners' (0 uncompressed), m².
  double residual_shift() const { return shift_; }

 private:
  std::vector<ChainLink> chain_;
  std::vector<Eigen::Vector3d> corners_;  // as given, in the segment frame
  // The points evaluated, R·points_ + homog_·t: the corners (homog_ 1), or compressed the
  // three virtual points.
  std::vector<Eigen::Vector3d> points_;
  std::vector<double> homog_;
  std::vector<Eigen::Vector3d> observed_;
  std::vector<double> sqrt_weights_;
  std::vector<Eigen::Matrix3d> ray_projection_;  // per corner I − d·dᵀ; empty: points
  bool compressed_ = false;
  Eigen::Vector4d null_ = Eigen::Vector4d::Zero();  // A·null_ = 0, unit (compressed)
  double shift_ = 0;
};

// world_from_segment (R, t) of a chain's last link from its parameter blocks [root
// translation, then each link's block], as the autodiff residual functors read them.
// offset_scales[k] (when not null) scales link k's offset (subject calibration).
template <typename T>
void ChainWorldFromSegment(const std::vector<ChainLink>& chain, T const* const* p,
                           T const* const* offset_scales, Mat3<T>* R, Vec3<T>* t) {
  *R = LinkRotation<T>(chain[0], p[1]);
  *t = Vec3<T>(p[0][0], p[0][1], p[0][2]);
  for (size_t k = 1; k < chain.size(); ++k) {
    const Vec3<T> offset = chain[k].offset.cast<T>();
    *t = *t + *R * (offset_scales ? Vec3<T>(offset * offset_scales[k][0]) : offset);
    *R = *R * LinkRotation<T>(chain[k], p[k + 1]);
  }
}

// The same residual by automatic differentiation (ceres::DynamicAutoDiffCostFunction), for
// comparison in tests and benchmarks. `functor` (when not null) receives the functor, owned by
// the cost function, so that its observations can be changed.
struct MarkerResidualFunctor {
  std::vector<ChainLink> chain;
  std::vector<Eigen::Vector3d> corners;
  std::vector<Eigen::Vector3d> observed;
  std::vector<double> sqrt_weights;
  template <typename T>
  bool operator()(T const* const* p, T* r) const {
    Mat3<T> R;
    Vec3<T> t;
    ChainWorldFromSegment<T>(chain, p, nullptr, &R, &t);
    for (size_t c = 0; c < corners.size(); ++c) {
      const Vec3<T> x = R * corners[c].cast<T>() + t;
      for (int a = 0; a < 3; ++a) r[3 * c + a] = sqrt_weights[c] * (x[a] - observed[c][a]);
    }
    return true;
  }
};
constexpr int kAutoDiffStride = 16;
ceres::DynamicAutoDiffCostFunction<MarkerResidualFunctor, kAutoDiffStride>* NewAutoDiffMarkerCost(
    std::vector<ChainLink> chain, std::vector<Eigen::Vector3d> corners,
    std::vector<Eigen::Vector3d> observed, std::vector<double> weights,
    MarkerResidualFunctor** functor = nullptr);

// Minimal motion on SO(3): weight · rotation vector of q_prev⁻¹·q (quaternions x, y, z, w).
// `q_prev` and `scale` (a factor on the weight, when not null) are read at every evaluation.
ceres::CostFunction* NewQuaternionMotionCost(const double* q_prev, double weight,
                                             const double* scale = nullptr);
// Minimal motion on N plain parameters: weight · (x − x_prev).
ceres::CostFunction* NewLinearMotionCost(int n, const double* x_prev, double weight,
                                         const double* scale = nullptr);

// Soft Euler limits of a quaternion joint: per angle of the joint's order,
//   weight · (distance of the angle outside [lower, upper]),
// zero inside the limits, for the representation chosen by ChooseEulerWithinLimits with
// `hint` (3 angles, read at every evaluation). Zero (and flat) at gimbal lock.
class EulerLimitCost : public ceres::SizedCostFunction<3, 4> {
 public:
  EulerLimitCost(std::string order, std::vector<DofLimit> limits, const double* hint,
                 double weight);
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  std::string order_;
  std::vector<DofLimit> limits_;
  const double* hint_;
  double weight_;
};
constexpr double kLimitPenaltyWeight = 10.0;  // per radian outside a socket limit

// Swing cone and twist limit of a socket (quaternion block, x, y, z, w):
//   weight · (swing − swing_limit)₊,  weight · (|twist| − twist_limit)₊
// (skeleton.h's swing-twist decomposition about `bone_axis`; a negative limit: none).
ceres::CostFunction* NewSwingTwistLimitCost(const Eigen::Vector3d& bone_axis, double swing_limit,
                                            double twist_limit, double weight);

// Temporal smoothing (smoothing.cc): the acceleration of a DOF block over three consecutive
// frames. Plain parameters (root translation, hinge and saddle angles):
//   weight · (x0 − 2·x1 + x2);
// a quaternion joint: weight · (Log(q1⁻¹·q2) − Log(q0⁻¹·q1)), the change of its body-frame
// rotation vector from one frame step to the next (zero at a constant angular velocity).
ceres::CostFunction* NewLinearAccelerationCost(int n, double weight);
ceres::CostFunction* NewQuaternionAccelerationCost(double weight);

// Fit to 2D (fit2d.cc): the reprojection residuals of one tag's corners in one camera, 2 per
// corner, sqrt(weight)·(project_camera(world_from_segment · corner) − px), over the blocks
// [root translation (3), each chain joint's block] (automatic derivatives). `camera` must
// outlive the cost function.
ceres::CostFunction* NewReprojectionCost(std::vector<ChainLink> chain, const Camera* camera,
                                         std::vector<Eigen::Vector3d> corners,
                                         std::vector<Eigen::Vector2d> px,
                                         const std::vector<double>& weights);

// Subject calibration (subject_calibration.cc), automatic derivatives. The corner residuals of
// one observed tag in one frame, 3 per corner,
//   sqrt(weight)·(world_from_segment · (position + rotation · corner_in_tag) − observed),
// the chain's offsets scaled by their length scales, over the blocks [root translation (3),
// each chain joint's block, each chain joint's length scale after the root (1), the marker's
// position on its segment (3), its rotation (4, x y z w)].
ceres::CostFunction* NewCalibrationCornerCost(std::vector<ChainLink> chain,
                                              std::vector<Eigen::Vector3d> corners_in_tag,
                                              std::vector<Eigen::Vector3d> observed,
                                              const std::vector<double>& weights);
// The same over a tag one camera saw (FrameObservations::rays, grouped by camera and tag):
// each corner's offset from its ray through origins[c] along the unit directions[c].
ceres::CostFunction* NewCalibrationRayCost(std::vector<ChainLink> chain,
                                           std::vector<Eigen::Vector3d> corners_in_tag,
                                           std::vector<Eigen::Vector3d> origins,
                                           std::vector<Eigen::Vector3d> directions,
                                           const std::vector<double>& weights);
// The template's length prior: weight_times_length · (scale − 1), over the scale (1).
ceres::CostFunction* NewLengthPriorCost(double weight_times_length);
// The marker position prior: weight · (p − p0), over the position (3).
ceres::CostFunction* NewPositionPriorCost(const Eigen::Vector3d& p0, double weight);

// Residual figures of a pose against one frame's observations.
struct ResidualStats {
  double rms_m = 0, max_m = 0;  // all usable observations
  double inlier_rms_m = 0;      // those within outlier_m
  int observations = 0, outliers = 0;
  int inlier_markers = 0;  // distinct markers with an inlier observation
};
// Usable observations: a known marker, corner -1..3, weight > 0, finite position.
bool Usable(const Skeleton& s, const MarkerObservation& o);
// Per joint, 1 when a marker of `markers` sits on its segment or on one below it.
std::vector<char> JointsBelowMarkers(const Skeleton& s, const std::vector<int>& markers);
// unobserved[i][j] (empty for a flagged frame): joint j moved no observation in result i.
// Such a joint is interpolated by frame number between the nearest solved results that
// observe it, by its segment's world rotation or its own DOFs (whichever its observed frames
// show the smoother; the nearest one's DOFs at the ends), clamped to the limits; the root is
// left alone (SolveSequence, SolveSequence2d).
void FillUnobservedJoints(const Skeleton& s, const std::vector<std::vector<char>>& unobserved,
                          std::vector<FrameResult>* results);
// Usable rays: a known marker, corner 0..3, weight > 0, finite origin, non-zero direction.
bool UsableRay(const Skeleton& s, const RayObservation& r);
// The usable rays of `obs` by (camera, marker): the corners one camera saw of one tag, which
// share a residual block (and its loss) in the marker solver and the subject calibration.
std::map<std::pair<int, int>, std::vector<const RayObservation*>> RaysByCameraAndTag(
    const Skeleton& s, const FrameObservations& obs);
int DistinctMarkers(const Skeleton& s, const FrameObservations& obs);
// The median distance of the usable observations from the model at `pose` (0 if none).
double MedianDistance(const Skeleton& s, const Eigen::VectorXd& pose, const FrameObservations& obs);
ResidualStats ComputeResidualStats(const Skeleton& s, const Eigen::VectorXd& pose,
                                   const FrameObservations& obs, double outlier_m);

// The flagged result of a frame with fewer than `min_markers` distinct tags: the warm start
// `initial`, with its residuals against the observations.
FrameResult TooFewMarkers(const Skeleton& s, const FrameObservations& obs,
                          const Eigen::VectorXd& initial, int markers, int min_markers,
                          double outlier_m);
// Empty when the frame passes: enough inlier markers, at most a quarter of the observations
// outlying, and an inlier RMS of at most flag_rms_m.
std::string FlagReason(const ResidualStats& st, int min_markers, double flag_rms_m);
// Every rotational DOF clamped into its limits.
void ClampToLimits(const Skeleton& s, Eigen::VectorXd* pose);

// The hinge and saddle angles of a Ceres problem under their bounds, solved with an active
// set (CeresPoseSolver, InbetweenSolver). Ceres projects steps onto the bounds, but a
// Levenberg-Marquardt step that runs into an active bound is clipped, its predicted
// decrease is wrong and the trust region shrinks until nothing moves (measured: 50
// iterations without converging for a knee held at its limit). So an angle that lands on
// its bound is held there (constant block, or a SubsetManifold for one saddle angle) and
// the rest is solved again; it is released when the gradient points back inside.
class BoundActiveSet {
 public:
  BoundActiveSet() = default;
  BoundActiveSet(const BoundActiveSet&) = delete;  // Ceres holds pointers into it
  BoundActiveSet& operator=(const BoundActiveSet&) = delete;

  // Bounds the `size` angles (1: hinge, 2: saddle) of `block`, already in `problem`, by
  // `limits` and records them. Blocks are added in the order of the problem's gradient. The
  // problem must not take ownership of manifolds (the set owns the saddles' subsets).
  void AddBlock(ceres::Problem* problem, double* block, int size,
                const std::vector<DofLimit>& limits);
  bool empty() const { return bounded_.empty(); }
  // With any bounded angle: the callback that stops a solve when a free angle reaches its
  // bound goes into `options` (and the state is updated every iteration for it to read).
  // The options must not outlive this set.
  void AddCallback(ceres::Solver::Options* options);
  // Solves with the active set; returns the iterations of all its solves, `summary` is the
  // last one's. Every block is left variable, with no subset manifold.
  int Solve(ceres::Problem* problem, const ceres::Solver::Options& options,
            ceres::Solver::Summary* summary);

 private:
  struct Bounded {
    double* block;
    int block_index, k, size, gradient_index;
    double lower, upper;
  };
  class BoundHit : public ceres::IterationCallback {
   public:
    explicit BoundHit(const BoundActiveSet* s) : s_(s) {}
    ceres::CallbackReturnType operator()(const ceres::IterationSummary& it) override;

   private:
    const BoundActiveSet* s_;
  };

  bool AtBound(int i) const;
  void ApplyFixed(ceres::Problem* problem);
  void ReleaseFixed(ceres::Problem* problem);
  // Fixes exactly the bounded angles at a bound whose cost gradient points out of it; true
  // when that changed the set.
  bool FixFromGradient(ceres::Problem* problem);

  std::vector<Bounded> bounded_;
  std::vector<char> fixed_;
  std::vector<double*> blocks_;  // for Problem::Evaluate's gradient
  // Per block: the manifolds holding a saddle's angle 0 / 1 (null for a hinge).
  std::vector<std::array<std::unique_ptr<ceres::Manifold>, 2>> saddle_subset_;
  BoundHit bound_hit_{this};
};

// The minimal-motion terms of AddPoseBlocks.
struct PoseBlockTerms {
  double motion_weight = 0;              // per radian; 0: no motion terms
  double translation_motion_scale = 1;   // the root translation's weight, per metre, as a factor
  const double* motion_scale = nullptr;  // when not null, read at every evaluation (0: off)
};
// The pose's parameter blocks in a Ceres problem (CeresPoseSolver, InbetweenSolver), at
// `params` in `layout`: the root translation (3), then for each joint with joints[ji] (every
// joint when `joints` is empty) its block. A quaternion joint goes on an
// EigenQuaternionManifold (appended to `manifolds`; the problem must not own manifolds) with
// its soft Euler limits (EulerLimitCost, reading `hints`, 3 per joint) and swing-twist limits;
// hinge and saddle angles are bounded through `bounds`. Each gets the minimal-motion term
// towards `prev` when its weight is > 0. A block whose entry in `variable` (index -1 for the
// translation: variable_translation) is 0 is constant, with no terms.
void AddPoseBlocks(const Skeleton& s, const BlockLayout& layout, const std::vector<char>& joints,
                   const std::vector<char>& variable, bool variable_translation,
                   const PoseBlockTerms& terms, double* params, const double* prev,
                   const double* hints, ceres::Problem* problem,
                   std::vector<std::unique_ptr<ceres::Manifold>>* manifolds,
                   BoundActiveSet* bounds);

// The Ceres solver with the automatic-differentiation marker cost (for the benchmark).
std::unique_ptr<PoseSolver> MakeCeresSolverWithAutoDiff(const Skeleton& s,
                                                        const IkOptions& options);
// The Ceres solver with every tag's 12 residuals uncompressed (MarkerCost; for the benchmark
// and the tests: the same iterates, more rows).
std::unique_ptr<PoseSolver> MakeCeresSolverUncompressed(const Skeleton& s,
                                                        const IkOptions& options);

}  // namespace muybridge::ik::internal
