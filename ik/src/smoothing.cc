// Temporal smoothing by sliding-window Ceres solves (smoothing.h).
#include "muybridge/ik/smoothing.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "solver_internal.h"

namespace muybridge::ik {

bool SmoothingOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = "SmoothingOptions: " + m;
    return false;
  };
  if (!(fps > 0)) return fail("fps must be > 0");
  if (!(acceleration_weight >= 0)) return fail("acceleration_weight must be >= 0");
  if (!(translation_acceleration_weight >= 0))
    return fail("translation_acceleration_weight must be >= 0");
  if (lookahead < 0) return fail("lookahead must be >= 0");
  if (window < lookahead + 4) return fail("window must be >= lookahead + 4");
  if (max_bridge < 0) return fail("max_bridge must be >= 0");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  return true;
}

namespace {

using internal::BlockLayout;
using internal::IsQuaternionJoint;
using internal::ParameterBlockSize;

class Smoother {
 public:
  Smoother(const Skeleton& s, const IkOptions& ik, const SmoothingOptions& o,
           const std::vector<FrameObservations>& frames)
      : s_(s), ik_(ik), o_(o), frames_(frames), layout_(s) {
    for (size_t ji = 0; ji < s.joints.size(); ++ji)
      bone_axis_.push_back(BoneAxis(s, static_cast<int>(ji)));
    for (const auto& m : s.markers) {
      chain_.push_back(internal::MakeChain(s, m.segment));
      chain_joints_.push_back(s.Chain(m.segment));
    }
  }

  // Smooths frames [a, b) whose initial poses are init[a..b); writes the poses into out[].
  // Returns the iterations spent per frame (the sum over the windows covering it).
  void Piece(int a, int b, const std::vector<Eigen::VectorXd>& init,
             std::vector<Eigen::VectorXd>* out, std::vector<int>* iterations) {
    const int n = b - a, bs = layout_.size;
    std::vector<double> params(static_cast<size_t>(n) * bs);
    hints_.assign(static_cast<size_t>(n) * 3 * s_.joints.size(), 0.0);
    for (int f = 0; f < n; ++f) {
      internal::PoseToBlocks(s_, layout_, init[a + f], &params[static_cast<size_t>(f) * bs]);
      for (size_t ji = 0; ji < s_.joints.size(); ++ji)
        if (IsQuaternionJoint(s_.joints[ji].type))
          for (int k = 0; k < 3; ++k)
            hints_[(static_cast<size_t>(f) * s_.joints.size() + ji) * 3 + k] =
                init[a + f][s_.dof_offset(static_cast<int>(ji)) + k];
    }
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
    so.max_num_iterations = o_.max_iterations;
    so.num_threads = ik_.num_threads;
    so.logging_type = ceres::SILENT;
    so.function_tolerance = 1e-7;
    so.parameter_tolerance = 1e-8;
    int start = 0;
    while (true) {
      const int end = std::min(start + o_.window, n);
      const int hold = start > 0 ? 2 : 0;
      ceres::Solver::Summary summary;
      SolveWindow(a, start, end, hold, &params, so, &summary);
      const int it = summary.num_successful_steps + summary.num_unsuccessful_steps;
      const int keep_end = end == n ? n : end - o_.lookahead;
      for (int f = start + hold; f < keep_end; ++f) {
        (*out)[a + f] = internal::BlocksToPose(s_, layout_, &params[static_cast<size_t>(f) * bs],
                                               init[a + f]);
        (*iterations)[a + f] += it;
      }
      if (end == n) break;
      start = keep_end - 2;
    }
  }

 private:
  void SolveWindow(int a, int start, int end, int hold, std::vector<double>* params,
                   const ceres::Solver::Options& so, ceres::Solver::Summary* summary) {
    ceres::Problem::Options po;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(po);
    const int bs = layout_.size;
    const double rot_w = o_.acceleration_weight * o_.fps * o_.fps;
    const double trans_w = o_.translation_acceleration_weight * o_.fps * o_.fps;
    auto block = [&](int f, int ji) {  // ji = -1: the root translation
      return params->data() + static_cast<size_t>(f) * bs + (ji < 0 ? 0 : layout_.offset[ji]);
    };
    std::vector<std::vector<int>> corners(s_.markers.size());
    std::vector<std::vector<Eigen::Vector3d>> x(s_.markers.size());
    std::vector<std::vector<double>> w(s_.markers.size());
    for (int f = start; f < end; ++f) {
      problem.AddParameterBlock(block(f, -1), 3);
      for (size_t ji = 0; ji < s_.joints.size(); ++ji) {
        const Joint& j = s_.joints[ji];
        double* b = block(f, static_cast<int>(ji));
        if (IsQuaternionJoint(j.type)) {
          problem.AddParameterBlock(b, 4, &quaternion_);
        } else {
          problem.AddParameterBlock(b, ParameterBlockSize(j.type));
          for (int k = 0; k < RotationDofs(j.type); ++k) {
            problem.SetParameterLowerBound(b, k, j.limits[k].lower);
            problem.SetParameterUpperBound(b, k, j.limits[k].upper);
          }
        }
      }
      if (f < start + hold) {
        problem.SetParameterBlockConstant(block(f, -1));
        for (size_t ji = 0; ji < s_.joints.size(); ++ji)
          problem.SetParameterBlockConstant(block(f, static_cast<int>(ji)));
        continue;
      }
      // Limits.
      for (size_t ji = 0; ji < s_.joints.size(); ++ji) {
        const Joint& j = s_.joints[ji];
        if (!IsQuaternionJoint(j.type)) continue;
        bool limited = false;
        for (const auto& l : j.limits) limited = limited || l.upper - l.lower < 2 * M_PI - 1e-9;
        double* b = block(f, static_cast<int>(ji));
        if (limited)
          problem.AddResidualBlock(
              new internal::EulerLimitCost(
                  j.order, j.limits,
                  hints_.data() + (static_cast<size_t>(f) * s_.joints.size() + ji) * 3,
                  internal::kLimitPenaltyWeight),
              nullptr, b);
        if (j.has_swing_twist_limit())
          problem.AddResidualBlock(
              internal::NewSwingTwistLimitCost(bone_axis_[ji], j.swing_limit, j.twist_limit,
                                               internal::kLimitPenaltyWeight),
              nullptr, b);
      }
      // Markers.
      for (size_t m = 0; m < s_.markers.size(); ++m) {
        corners[m].clear();
        x[m].clear();
        w[m].clear();
      }
      for (const auto& ob : frames_[a + f].markers) {
        if (!internal::Usable(s_, ob)) continue;
        corners[ob.marker].push_back(ob.corner);
        x[ob.marker].push_back(ob.x_in_world);
        w[ob.marker].push_back(ob.weight);
      }
      for (size_t m = 0; m < s_.markers.size(); ++m) {
        if (corners[m].empty()) continue;
        std::vector<Eigen::Vector3d> in_segment;
        for (int c : corners[m]) in_segment.push_back(s_.markers[m].CornerInSegment(c));
        auto* cost = new internal::MarkerCost(chain_[m], in_segment);
        cost->SetObservations(x[m], w[m]);
        std::vector<double*> blocks{block(f, -1)};
        for (int ji : chain_joints_[m]) blocks.push_back(block(f, ji));
        problem.AddResidualBlock(
            cost,
            new ceres::CauchyLoss(ik_.robust_scale_m *
                                  std::sqrt(static_cast<double>(in_segment.size()))),
            blocks);
      }
    }
    // Acceleration over every three consecutive frames with at least one free.
    for (int f = std::max(start + 1, start + hold - 1); f + 1 < end; ++f) {
      if (trans_w > 0)
        problem.AddResidualBlock(internal::NewLinearAccelerationCost(3, trans_w), nullptr,
                                 block(f - 1, -1), block(f, -1), block(f + 1, -1));
      if (rot_w <= 0) continue;
      for (size_t ji = 0; ji < s_.joints.size(); ++ji) {
        const int jj = static_cast<int>(ji);
        const JointType t = s_.joints[ji].type;
        ceres::CostFunction* c = IsQuaternionJoint(t)
                                     ? internal::NewQuaternionAccelerationCost(rot_w)
                                     : internal::NewLinearAccelerationCost(RotationDofs(t), rot_w);
        problem.AddResidualBlock(c, nullptr, block(f - 1, jj), block(f, jj), block(f + 1, jj));
      }
    }
    ceres::Solve(so, &problem, summary);
  }

  const Skeleton& s_;
  const IkOptions& ik_;
  const SmoothingOptions& o_;
  const std::vector<FrameObservations>& frames_;
  BlockLayout layout_;
  std::vector<Eigen::Vector3d> bone_axis_;
  std::vector<std::vector<internal::ChainLink>> chain_;
  std::vector<std::vector<int>> chain_joints_;
  std::vector<double> hints_;  // per piece frame, per joint: 3 Euler DOFs of the initial pose
  ceres::EigenQuaternionManifold quaternion_;
};

// The robust cost of a pose against a frame's observations, as the solvers count it.
double RobustCost(const Skeleton& s, const Eigen::VectorXd& pose, const FrameObservations& obs,
                  double robust_scale_m) {
  std::vector<Frame<double>> world;
  ForwardKinematics<double>(s, pose.data(), &world);
  std::vector<double> sq(s.markers.size(), 0.0);
  std::vector<int> nc(s.markers.size(), 0);
  for (const auto& o : obs.markers) {
    if (!internal::Usable(s, o)) continue;
    const Marker& m = s.markers[o.marker];
    sq[o.marker] += o.weight * (world[m.segment] * m.CornerInSegment(o.corner) - o.x_in_world)
                                   .squaredNorm();
    ++nc[o.marker];
  }
  double cost = 0;
  for (size_t m = 0; m < sq.size(); ++m) {
    if (!nc[m]) continue;
    const double b = robust_scale_m * robust_scale_m * nc[m];
    cost += 0.5 * b * std::log1p(sq[m] / b);
  }
  return cost;
}

}  // namespace

std::vector<FrameResult> SmoothSequence(const Skeleton& s, const IkOptions& ik,
                                        const SmoothingOptions& options,
                                        const std::vector<FrameObservations>& frames,
                                        const std::vector<FrameResult>& per_frame,
                                        IkSummary* summary) {
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = internal::ThreadCpuSeconds();
  std::string err;
  if (!ik.IsValid(&err) || !options.IsValid(&err)) throw Error("ik smoothing: " + err);
  if (per_frame.size() != frames.size())
    throw Error("ik smoothing: " + std::to_string(per_frame.size()) + " per-frame results for " +
                std::to_string(frames.size()) + " frames");
  const int n = static_cast<int>(frames.size());
  std::vector<FrameResult> results = per_frame;
  std::vector<Eigen::VectorXd> init(n), out(n);
  std::vector<char> bridged(n, 0);
  std::vector<int> iterations(n, 0);
  for (int f = 0; f < n; ++f) init[f] = per_frame[f].pose;

  // Pieces: runs from a solved frame to a solved frame, bridging flagged runs of at most
  // max_bridge frames (initialised by linear interpolation of the DOFs around them).
  Smoother smoother(s, ik, options, frames);
  int f = 0;
  while (f < n) {
    while (f < n && per_frame[f].flagged) ++f;
    if (f >= n) break;
    const int a = f;
    int last_solved = f;
    int g = f + 1;
    while (g < n) {
      if (!per_frame[g].flagged) {
        last_solved = g++;
        continue;
      }
      int h = g;
      while (h < n && per_frame[h].flagged) ++h;
      if (h >= n || h - g > options.max_bridge) break;
      for (int k = g; k < h; ++k) {
        const double u = static_cast<double>(k - last_solved) / (h - last_solved);
        init[k] = (1 - u) * per_frame[last_solved].pose + u * per_frame[h].pose;
        bridged[k] = 1;
      }
      g = h;
    }
    const int b = last_solved + 1;
    if (b - a >= 3) {
      smoother.Piece(a, b, init, &out, &iterations);
    } else {
      for (int k = a; k < b; ++k) out[k] = init[k];
    }
    f = b;
  }

  const double outlier_m = 3 * ik.flag_rms_m;
  int solved = 0;
  long total_iterations = 0;
  for (int k = 0; k < n; ++k) {
    FrameResult& r = results[k];
    total_iterations += r.iterations + iterations[k];
    if (out[k].size() == 0) {  // flagged, and not bridged
      if (!r.flagged) ++solved;
      continue;
    }
    const internal::ResidualStats st =
        internal::ComputeResidualStats(s, out[k], frames[k], outlier_m);
    std::string reason;
    if (!bridged[k]) reason = internal::FlagReason(st, ik.min_markers, ik.flag_rms_m);
    r.iterations += iterations[k];
    if (!reason.empty()) {  // keep the per-frame result (flagged or not) when smoothing fails
      if (!r.flagged) ++solved;
      continue;
    }
    r.pose = out[k];
    r.flagged = false;
    r.flag_reason.clear();
    r.rms_m = st.rms_m;
    r.max_m = st.max_m;
    r.outliers = st.outliers;
    r.cost = RobustCost(s, out[k], frames[k], ik.robust_scale_m);
    ++solved;
  }
  if (summary) {
    summary->frames = n;
    summary->solved = solved;
    summary->flagged = n - solved;
    summary->total_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    summary->cpu_seconds = internal::ThreadCpuSeconds() - cpu0;
    summary->mean_iterations = n ? static_cast<double>(total_iterations) / n : 0.0;
    summary->solver = "ceres";
  }
  return results;
}

}  // namespace muybridge::ik
