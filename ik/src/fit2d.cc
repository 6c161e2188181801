// Fit to 2D: the per-frame Ceres problem over reprojection residuals (fit2d.h).
#include "muybridge/ik/fit2d.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <set>
#include <utility>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "solver_internal.h"

namespace muybridge::ik {

bool Fit2dOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = "Fit2dOptions: " + m;
    return false;
  };
  if (!(robust_scale_px > 0)) return fail("robust_scale_px must be > 0");
  if (!(motion_weight_px >= 0)) return fail("motion_weight_px must be >= 0");
  if (!(limit_weight_px >= 0)) return fail("limit_weight_px must be >= 0");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (min_markers < 1) return fail("min_markers must be >= 1");
  if (!(flag_rms_px > 0)) return fail("flag_rms_px must be > 0");
  if (!(outlier_px > 0)) return fail("outlier_px must be > 0");
  return true;
}

namespace internal {
namespace {

// Reprojection residuals of one tag's corners in one camera: 2 per corner,
//   sqrt(weight)·(project_cam(world_from_segment · corner) − px),
// over [root translation, then each chain joint's block] (as internal::MarkerResidualFunctor).
struct ReprojectionFunctor {
  std::vector<ChainLink> chain;
  const Camera* camera = nullptr;
  std::vector<Eigen::Vector3d> corners;
  std::vector<Eigen::Vector2d> px;
  std::vector<double> sqrt_weights;
  template <typename T>
  bool operator()(T const* const* p, T* r) const {
    Mat3<T> R;
    Vec3<T> t;
    ChainWorldFromSegment<T>(chain, p, nullptr, &R, &t);
    for (size_t c = 0; c < corners.size(); ++c) {
      const Vec3<T> x = R * corners[c].cast<T>() + t;
      Eigen::Matrix<T, 2, 1> uv;
      if (!ProjectWorldPoint<T>(*camera, x, &uv)) return false;
      r[2 * c] = sqrt_weights[c] * (uv[0] - px[c][0]);
      r[2 * c + 1] = sqrt_weights[c] * (uv[1] - px[c][1]);
    }
    return true;
  }
};
constexpr int kStride = 8;

}  // namespace

ceres::CostFunction* NewReprojectionCost(std::vector<ChainLink> chain, const Camera* camera,
                                         std::vector<Eigen::Vector3d> corners,
                                         std::vector<Eigen::Vector2d> px,
                                         const std::vector<double>& weights) {
  auto* f = new ReprojectionFunctor;
  f->chain = std::move(chain);
  f->camera = camera;
  f->corners = std::move(corners);
  f->px = std::move(px);
  for (double w : weights) f->sqrt_weights.push_back(std::sqrt(w));
  auto* cost = new ceres::DynamicAutoDiffCostFunction<ReprojectionFunctor, kStride>(f);
  cost->AddParameterBlock(3);
  for (const auto& l : f->chain) cost->AddParameterBlock(ParameterBlockSize(l.type));
  cost->SetNumResiduals(static_cast<int>(2 * f->corners.size()));
  return cost;
}

}  // namespace internal

namespace {

using internal::ChainLink;

bool UsableCorner(const Skeleton& s, const Rig& rig, const CornerObservation2d& o) {
  return o.marker >= 0 && o.marker < static_cast<int>(s.markers.size()) && o.camera >= 0 &&
         o.camera < static_cast<int>(rig.cameras.size()) && o.corner >= -1 && o.corner <= 3 &&
         o.weight > 0 && std::isfinite(o.px.x()) && std::isfinite(o.px.y());
}

}  // namespace

ReprojectionStats ComputeReprojectionStats(const Skeleton& s, const Rig& rig,
                                           const Eigen::VectorXd& pose,
                                           const FrameObservations2d& obs, double outlier_px) {
  ReprojectionStats st;
  const auto frames = ComputeWorldFrames(s, pose);
  double sum = 0, inlier_sum = 0;
  int inliers = 0;
  std::set<int> markers;
  for (const auto& o : obs.corners) {
    if (!UsableCorner(s, rig, o)) continue;
    const Marker& m = s.markers[o.marker];
    Eigen::Vector2d uv;
    double e = 1e6;  // behind the camera
    if (rig.cameras[o.camera].Project(frames[m.segment] * m.CornerInSegment(o.corner), &uv))
      e = (uv - o.px).norm();
    ++st.corners;
    sum += e * e;
    st.max_px = std::max(st.max_px, e);
    if (e > outlier_px) {
      ++st.outliers;
    } else {
      ++inliers;
      inlier_sum += e * e;
      markers.insert(o.marker);
    }
  }
  if (st.corners) st.rms_px = std::sqrt(sum / st.corners);
  if (inliers) st.inlier_rms_px = std::sqrt(inlier_sum / inliers);
  st.inlier_markers = static_cast<int>(markers.size());
  return st;
}

struct ReprojectionSolver::Impl {
  const Skeleton& s;
  const Rig& rig;
  Fit2dOptions opt;
  const internal::BlockLayout layout;          // per joint, into params
  std::vector<std::vector<ChainLink>> chains;  // per marker
  std::vector<std::vector<int>> chain_joints;  // per marker

  Impl(const Skeleton& sk, const Rig& r, const Fit2dOptions& o)
      : s(sk), rig(r), opt(o), layout(sk) {
    for (const auto& m : s.markers) {
      chains.push_back(internal::MakeChain(s, m.segment));
      chain_joints.push_back(s.Chain(m.segment));
    }
  }

  void Load(const Eigen::VectorXd& pose, double* b) const {
    internal::PoseToBlocks(s, layout, pose, b);
  }
  Eigen::VectorXd Store(const double* b, const Eigen::VectorXd& hint) const {
    return internal::BlocksToPose(s, layout, b, hint);
  }
};

ReprojectionSolver::ReprojectionSolver(const Skeleton& s, const Rig& rig,
                                       const Fit2dOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw Error("fit2d solver: " + err);
  s.Validate("fit2d solver skeleton '" + s.name + "'");
  if (rig.cameras.empty()) throw Error("fit2d solver: the rig has no cameras");
  impl_ = std::make_unique<Impl>(s, rig, options);
}

ReprojectionSolver::~ReprojectionSolver() = default;

std::unique_ptr<ReprojectionSolver> MakeReprojectionSolver(const Skeleton& s, const Rig& rig,
                                                           const Fit2dOptions& options) {
  return std::make_unique<ReprojectionSolver>(s, rig, options);
}

FrameResult ReprojectionSolver::Solve(const FrameObservations2d& obs,
                                      const Eigen::VectorXd& initial,
                                      const Eigen::VectorXd& previous) {
  const Impl& m = *impl_;
  const Skeleton& s = m.s;
  const int n = s.num_dofs();
  if (initial.size() != n || (previous.size() != n && previous.size() != 0))
    throw Error("fit2d solver: a warm-start pose has " + std::to_string(initial.size()) + "/" +
                std::to_string(previous.size()) + " values, the skeleton has " + std::to_string(n) +
                " DOFs");
  FrameResult r;
  r.frame = obs.frame;
  r.pose = initial;
  const Fit2dOptions& o = m.opt;

  // Group the usable corners by (camera, marker).
  std::map<std::pair<int, int>, std::vector<const CornerObservation2d*>> groups;
  std::set<int> markers;
  for (const auto& c : obs.corners) {
    if (!UsableCorner(s, m.rig, c)) continue;
    groups[{c.camera, c.marker}].push_back(&c);
    markers.insert(c.marker);
  }
  auto finish_stats = [&](const Eigen::VectorXd& pose) {
    const ReprojectionStats st = ComputeReprojectionStats(s, m.rig, pose, obs, o.outlier_px);
    r.rms_m = st.rms_px;
    r.max_m = st.max_px;
    r.outliers = st.outliers;
    return st;
  };
  if (static_cast<int>(markers.size()) < o.min_markers) {
    finish_stats(initial);
    r.flagged = true;
    r.flag_reason = "too few markers (" + std::to_string(markers.size()) + " < " +
                    std::to_string(o.min_markers) + ")";
    return r;
  }
  const bool has_prev = previous.size() == n;
  const Eigen::VectorXd& hint = has_prev ? previous : initial;
  std::vector<double> params(m.layout.size), prev(m.layout.size);
  m.Load(initial, params.data());
  m.Load(hint, prev.data());
  std::vector<double> hints(3 * s.joints.size(), 0.0);
  for (size_t ji = 0; ji < s.joints.size(); ++ji)
    if (internal::IsQuaternionJoint(s.joints[ji].type))
      for (int k = 0; k < 3; ++k) hints[3 * ji + k] = hint[s.dof_offset(static_cast<int>(ji)) + k];

  ceres::Problem::Options po;
  po.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::vector<ceres::LossFunctionWrapper*> losses;
  std::vector<int> group_sizes;
  for (const auto& [key, cs] : groups) {
    const int mi = key.second;
    std::vector<Eigen::Vector3d> corners;
    std::vector<Eigen::Vector2d> px;
    std::vector<double> weights;
    for (const auto* c : cs) {
      corners.push_back(s.markers[mi].CornerInSegment(c->corner));
      px.push_back(c->px);
      weights.push_back(c->weight);
    }
    ceres::CostFunction* cost = internal::NewReprojectionCost(
        m.chains[mi], &m.rig.cameras[key.first], std::move(corners), std::move(px), weights);
    std::vector<double*> blocks{params.data()};
    for (int ji : m.chain_joints[mi]) blocks.push_back(params.data() + m.layout.offset[ji]);
    auto* loss = new ceres::LossFunctionWrapper(
        new ceres::CauchyLoss(o.robust_scale_px * std::sqrt(static_cast<double>(cs.size()))),
        ceres::TAKE_OWNERSHIP);
    losses.push_back(loss);
    group_sizes.push_back(static_cast<int>(cs.size()));
    problem.AddResidualBlock(cost, loss, blocks);
  }
  // Blocks, manifolds, bounds, minimal motion and socket limits.
  double* root_t = params.data();
  if (has_prev && o.motion_weight_px > 0)
    problem.AddResidualBlock(internal::NewLinearMotionCost(3, prev.data(), o.motion_weight_px),
                             nullptr, root_t);
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    const Joint& j = s.joints[ji];
    double* b = params.data() + m.layout.offset[ji];
    const double* pb = prev.data() + m.layout.offset[ji];
    const int bs = internal::ParameterBlockSize(j.type);
    const bool used = problem.HasParameterBlock(b);
    if (!used && !has_prev) continue;  // no tag on or below it, no previous pose: leave it
    if (internal::IsQuaternionJoint(j.type)) {
      problem.AddParameterBlock(b, 4, new ceres::EigenQuaternionManifold);
      if (has_prev && o.motion_weight_px > 0)
        problem.AddResidualBlock(internal::NewQuaternionMotionCost(pb, o.motion_weight_px), nullptr,
                                 b);
      bool limited = false;
      for (const auto& l : j.limits) limited = limited || l.upper - l.lower < 2 * M_PI - 1e-9;
      if (limited && o.limit_weight_px > 0)
        problem.AddResidualBlock(new internal::EulerLimitCost(
                                     j.order, j.limits, hints.data() + 3 * ji, o.limit_weight_px),
                                 nullptr, b);
    } else {
      problem.AddParameterBlock(b, bs);
      for (int k = 0; k < bs; ++k) {
        problem.SetParameterLowerBound(b, k, j.limits[k].lower);
        problem.SetParameterUpperBound(b, k, j.limits[k].upper);
      }
      if (has_prev && o.motion_weight_px > 0)
        problem.AddResidualBlock(internal::NewLinearMotionCost(bs, pb, o.motion_weight_px), nullptr,
                                 b);
    }
  }

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  so.max_num_iterations = o.max_iterations;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  so.function_tolerance = 1e-10;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-10;
  ceres::Solver::Summary summary;
  // From a far warm start the residuals sit in the Cauchy tail: graduate the scale down from
  // half the median corner error (as the marker solver does).
  std::vector<double> errors;
  {
    const auto frames = ComputeWorldFrames(s, initial);
    for (const auto& c : obs.corners) {
      if (!UsableCorner(s, m.rig, c)) continue;
      const Marker& mk = s.markers[c.marker];
      Eigen::Vector2d uv;
      errors.push_back(
          m.rig.cameras[c.camera].Project(frames[mk.segment] * mk.CornerInSegment(c.corner), &uv)
              ? (uv - c.px).norm()
              : 1e6);
    }
  }
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  const double median = errors.empty() ? 0.0 : errors[errors.size() / 2];
  auto set_scale = [&](double px) {
    for (size_t g = 0; g < losses.size(); ++g)
      losses[g]->Reset(new ceres::CauchyLoss(px * std::sqrt(static_cast<double>(group_sizes[g]))),
                       ceres::TAKE_OWNERSHIP);
  };
  if (median > 3 * o.robust_scale_px) {
    ceres::Solver::Options stage = so;
    stage.max_num_iterations = std::min(o.max_iterations, 30);
    stage.function_tolerance = 1e-5;
    stage.parameter_tolerance = 1e-6;
    for (double scale = std::min(median / 2, 1e4); scale > 2 * o.robust_scale_px; scale /= 2) {
      set_scale(scale);
      ceres::Solve(stage, &problem, &summary);
      r.iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
    }
    set_scale(o.robust_scale_px);
  }
  ceres::Solve(so, &problem, &summary);
  r.iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
  r.cost = summary.final_cost;
  r.pose = m.Store(params.data(), hint);
  const ReprojectionStats st = finish_stats(r.pose);
  if (summary.termination_type != ceres::CONVERGENCE &&
      summary.termination_type != ceres::NO_CONVERGENCE) {
    r.flag_reason = "solver failed: " + summary.message;
  } else if (st.inlier_markers < o.min_markers) {
    r.flag_reason = "too few inlier markers (" + std::to_string(st.inlier_markers) + ")";
  } else if (4 * st.outliers > st.corners) {
    r.flag_reason = "too many outlying corners (" + std::to_string(st.outliers) + " of " +
                    std::to_string(st.corners) + ")";
  } else if (st.inlier_rms_px > o.flag_rms_px) {
    r.flag_reason = "reprojection rms " + FormatDouble(st.inlier_rms_px, 3) + " px";
  }
  if (!r.flag_reason.empty()) {
    r.flagged = true;
    r.pose = initial;
  }
  return r;
}

std::vector<FrameResult> SolveSequence2d(const Skeleton& s, ReprojectionSolver& solver,
                                         const std::vector<FrameObservations2d>& frames,
                                         const std::vector<FrameObservations>* init,
                                         IkSummary* summary) {
  if (init && init->size() != frames.size())
    throw Error("fit2d: " + std::to_string(init->size()) + " initialisation frames for " +
                std::to_string(frames.size()) + " frames");
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = internal::ThreadCpuSeconds();
  std::vector<FrameResult> results;
  results.reserve(frames.size());
  Eigen::VectorXd last;
  long iterations = 0;
  int solved = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    FrameResult r;
    if (last.size()) {
      r = solver.Solve(frames[i], last, last);
    } else if (init && !(*init)[i].markers.empty()) {
      r = solver.Solve(frames[i], InitialPose(s, (*init)[i]), Eigen::VectorXd());
    } else {
      r.frame = frames[i].frame;
      r.pose = Eigen::VectorXd::Zero(s.num_dofs());
      r.flagged = true;
      r.flag_reason = "no pose to start from (no solved frame yet, no 3D markers)";
    }
    iterations += r.iterations;
    if (!r.flagged) {
      last = r.pose;
      ++solved;
    }
    results.push_back(std::move(r));
  }
  // Joints that no observed corner moves take DOFs interpolated from the frames that observe
  // them (as SolveSequence does).
  std::vector<std::vector<char>> unobserved(results.size());
  for (size_t i = 0; i < results.size(); ++i) {
    if (results[i].flagged) continue;
    std::vector<int> markers;
    for (const auto& c : frames[i].corners)
      if (UsableCorner(s, solver.rig(), c)) markers.push_back(c.marker);
    unobserved[i] = internal::JointsBelowMarkers(s, markers);
    for (auto& v : unobserved[i]) v = !v;
  }
  internal::FillUnobservedJoints(s, unobserved, &results);
  if (summary) {
    summary->frames = static_cast<int>(frames.size());
    summary->solved = solved;
    summary->flagged = summary->frames - solved;
    summary->total_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    summary->cpu_seconds = internal::ThreadCpuSeconds() - cpu0;
    summary->mean_iterations =
        frames.empty() ? 0.0 : static_cast<double>(iterations) / frames.size();
    summary->solver = "ceres-2d";
  }
  return results;
}

const Rig& ReprojectionSolver::rig() const { return impl_->rig; }

void AddRays(const Rig& rig, const std::vector<FrameObservations2d>& corners, double weight,
             std::vector<FrameObservations>* frames) {
  if (corners.size() != frames->size())
    throw Error("fit2d: " + std::to_string(corners.size()) + " frames of 2D corners for " +
                std::to_string(frames->size()) + " frames of markers");
  for (size_t i = 0; i < corners.size(); ++i) {
    FrameObservations& f = (*frames)[i];
    for (const auto& c : corners[i].corners) {
      if (c.camera < 0 || c.camera >= static_cast<int>(rig.cameras.size()) || c.corner < 0 ||
          c.corner > 3 || !(c.weight > 0) || !c.px.allFinite())
        continue;
      const Camera& cam = rig.cameras[c.camera];
      const Eigen::Vector2d xn = cam.PixelToNormalized(c.px);
      RayObservation r;
      r.marker = c.marker;
      r.corner = c.corner;
      r.camera = c.camera;
      r.origin_in_world = cam.center_in_world();
      r.direction_in_world = (cam.R.transpose() * Eigen::Vector3d(xn.x(), xn.y(), 1)).normalized();
      r.weight = weight * c.weight;
      f.rays.push_back(r);
    }
  }
}

}  // namespace muybridge::ik
