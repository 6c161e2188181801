// The lecture notes' baseline IK: E = sum of squared distances between the model's and the
// observed tag corners; dE/dθ by forward differences (θ + Δθ) on each Euler DOF and the root
// translation; θ ← θ − μ·dE/dθ, clamped into the joint limits.
//
// Step per DOF. One μ for angles and metres alike would be either far too small for the
// translations or unstable for the angles, so DOF d steps by μ·(dE/dθ_d)/c_d, where c_d is
// an upper bound of ∂²E/∂θ_d² from the start pose: 2·Σ w for a translation, 2·Σ w·ℓ² for a
// rotation, ℓ the distance from the joint's centre to each observed corner it moves (a
// diagonal, Jacobi-like scaling; μ = 1 would then be a Newton step on each DOF alone). μ adapts:
// ×1.2 after a step that lowers E, ×0.5 (and the step is retried) after one that does not.
// It stops when an accepted step lowers E by less than `tolerance`, when μ has shrunk
// to nothing, or after max_iterations.
#include <algorithm>
#include <cmath>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/solver.h"
#include "solver_internal.h"

namespace muybridge::ik {
namespace {

class GradientDescentSolver : public PoseSolver {
 public:
  GradientDescentSolver(const Skeleton& s, const GradientDescentOptions& o) : s_(s), opt_(o) {
    std::string err;
    if (!o.IsValid(&err)) throw Error("ik solver: " + err);
    s.Validate("ik solver skeleton '" + s.name + "'");
    dof_joint_.assign(s.num_dofs(), -1);
    for (size_t ji = 0; ji < s.joints.size(); ++ji)
      for (int k = 0; k < RotationDofs(s.joints[ji].type); ++k)
        dof_joint_[s.dof_offset(static_cast<int>(ji)) + k] = static_cast<int>(ji);
    moves_.assign(s.joints.size(), std::vector<bool>(s.joints.size(), false));
    for (size_t seg = 0; seg < s.joints.size(); ++seg)
      for (int ji : s.Chain(static_cast<int>(seg))) moves_[seg][ji] = true;
  }

  std::string Name() const override { return "gradient-descent"; }

  FrameResult Solve(const FrameObservations& obs, const Eigen::VectorXd& initial,
                    const Eigen::VectorXd& previous) override {
    const int n = s_.num_dofs();
    if (initial.size() != n)
      throw Error("ik solver: a warm-start pose has " + std::to_string(initial.size()) +
                  " values, the skeleton has " + std::to_string(n) + " DOFs");
    FrameResult r;
    r.frame = obs.frame;
    const double outlier_m = 3 * opt_.flag_rms_m;
    const int markers = internal::DistinctMarkers(s_, obs);
    if (markers < opt_.min_markers)
      return internal::TooFewMarkers(s_, obs, initial, markers, opt_.min_markers, outlier_m);
    points_.clear();
    for (const auto& o : obs.markers) {
      if (!internal::Usable(s_, o)) continue;
      const Marker& m = s_.markers[o.marker];
      points_.push_back({m.segment, m.CornerInSegment(o.corner), o.x_in_world, o.weight});
    }
    Eigen::VectorXd theta = initial;
    internal::ClampToLimits(s_, &theta);
    const Eigen::VectorXd scale = StepScale(theta);

    double E = Energy(theta);
    double mu = opt_.step;
    Eigen::VectorXd g(n), trial(n);
    bool have_gradient = false;
    int it = 0;
    for (; it < opt_.max_iterations; ++it) {
      if (!have_gradient) {
        for (int d = 0; d < n; ++d) {
          g[d] = 0;
          if (scale[d] <= 0) continue;  // moves no observed corner
          trial = theta;
          trial[d] += opt_.fd_delta;
          g[d] = (Energy(trial) - E) / opt_.fd_delta;
        }
        have_gradient = true;
      }
      for (int d = 0; d < n; ++d)
        trial[d] = scale[d] > 0 ? theta[d] - mu * g[d] / scale[d] : theta[d];
      internal::ClampToLimits(s_, &trial);
      const double E_new = Energy(trial);
      if (E_new < E) {
        const double decrease = E - E_new;
        theta = trial;
        E = E_new;
        mu *= 1.2;
        have_gradient = false;
        if (decrease < opt_.tolerance) {
          ++it;
          break;
        }
      } else {
        mu *= 0.5;
        if (mu < 1e-12 * opt_.step) {
          ++it;
          break;
        }
      }
    }
    r.iterations = it;
    r.cost = E;
    r.pose = theta;
    const auto st = internal::ComputeResidualStats(s_, theta, obs, outlier_m);
    r.rms_m = st.rms_m;
    r.max_m = st.max_m;
    r.outliers = st.outliers;
    r.flag_reason = internal::FlagReason(st, opt_.min_markers, opt_.flag_rms_m);
    if (!r.flag_reason.empty()) {
      r.flagged = true;
      r.pose = initial;
    }
    (void)previous;  // the notes' method has no motion term: small steps keep motion small
    return r;
  }

 private:
  struct Point {
    int segment;
    Eigen::Vector3d in_segment, observed;
    double weight;
  };

  double Energy(const Eigen::VectorXd& theta) {
    ForwardKinematics<double>(s_, theta.data(), &frames_);
    double E = 0;
    for (const auto& p : points_)
      E += p.weight * (frames_[p.segment] * p.in_segment - p.observed).squaredNorm();
    return E;
  }

  // c_d of the file comment, at pose theta; 0 for a DOF that moves no observed corner.
  Eigen::VectorXd StepScale(const Eigen::VectorXd& theta) {
    ForwardKinematics<double>(s_, theta.data(), &frames_);
    Eigen::VectorXd c = Eigen::VectorXd::Zero(s_.num_dofs());
    for (const auto& p : points_) {
      c.head<3>().array() += 2 * p.weight;
      for (int d = 3; d < c.size(); ++d) {
        const int j = dof_joint_[d];
        if (moves_[p.segment][j]) c[d] += 2 * p.weight * (p.observed - frames_[j].p).squaredNorm();
      }
    }
    for (int d = 3; d < c.size(); ++d)
      if (c[d] > 0) c[d] = std::max(c[d], 1e-9);
    return c;
  }

  const Skeleton& s_;
  GradientDescentOptions opt_;
  std::vector<int> dof_joint_;
  std::vector<std::vector<bool>> moves_;  // [segment][joint]: the joint is on the segment's chain
  std::vector<Point> points_;
  std::vector<Frame<double>> frames_;
};

}  // namespace

std::unique_ptr<PoseSolver> MakeGradientDescentSolver(const Skeleton& s,
                                                      const GradientDescentOptions& options) {
  return std::make_unique<GradientDescentSolver>(s, options);
}

}  // namespace muybridge::ik
