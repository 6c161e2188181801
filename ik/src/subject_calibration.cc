// Subject calibration: the batch Ceres problem of subject_calibration.h.
#include "muybridge/ik/subject_calibration.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <sstream>
#include <tuple>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "solver_internal.h"

namespace muybridge::ik {

bool SubjectCalibrationOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = "SubjectCalibrationOptions: " + m;
    return false;
  };
  if (frames < 1) return fail("frames must be >= 1");
  if (min_markers < 1) return fail("min_markers must be >= 1");
  if (!(robust_scale_m > 0)) return fail("robust_scale_m must be > 0");
  if (!(length_prior_weight >= 0)) return fail("length_prior_weight must be >= 0");
  if (!(marker_position_prior_weight >= 0))
    return fail("marker_position_prior_weight must be >= 0");
  if (!(marker_rotation_prior_weight >= 0))
    return fail("marker_rotation_prior_weight must be >= 0");
  if (!(min_length_m >= 0)) return fail("min_length_m must be >= 0");
  if (!(repeated_view_deg >= 0 && repeated_view_deg <= 180))
    return fail("repeated_view_deg must be in [0, 180]");
  if (!(min_scale > 0 && min_scale < 1 && max_scale > 1))
    return fail("need 0 < min_scale < 1 < max_scale");
  if (!(observable_ratio > 0 && observable_ratio <= 1))
    return fail("observable_ratio must be in (0, 1]");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (num_threads < 1) return fail("num_threads must be >= 1");
  return true;
}

std::string SubjectCalibrationSummary::BriefReport() const {
  std::ostringstream o;
  o << "subject calibration: " << frames_used.size() << " frames, " << iterations
    << " iterations, cost " << FormatDouble(initial_cost, 4) << " -> "
    << FormatDouble(final_cost, 4);
  double worst = 0;
  for (size_t j = 0; j < length_scale.size(); ++j)
    if (length_estimated[j]) worst = std::max(worst, std::abs(length_scale[j] - 1));
  o << ", largest length change " << FormatDouble(100 * worst, 3) << " %";
  return o.str();
}

namespace internal {
namespace {

// Corner residuals of one observed tag in one frame, 3 per corner, over
//   [root translation (3), each chain joint's pose block, each chain joint's length scale
//    after the root (1), marker position (3), marker rotation (4, x y z w)].
// With ray directions (a tag one camera saw: observed holds the camera centre), a corner's
// residual is its offset from the ray, (I − d·dᵀ)(x − o), as the marker solver's rays.
struct CalibrationFunctor {
  std::vector<ChainLink> chain;
  std::vector<Eigen::Vector3d> corners_in_tag;
  std::vector<Eigen::Vector3d> observed;
  std::vector<Eigen::Vector3d> ray_directions;  // empty: observed are triangulated corners
  std::vector<double> sqrt_weights;
  template <typename T>
  bool operator()(T const* const* p, T* r) const {
    const size_t n = chain.size();
    Mat3<T> R;
    Vec3<T> t;
    ChainWorldFromSegment<T>(chain, p, p + n, &R, &t);  // scale blocks p[n + k]
    const T* pos = p[2 * n + 0];
    const Eigen::Map<const Eigen::Quaternion<T>> q(p[2 * n + 1]);
    const Vec3<T> position(pos[0], pos[1], pos[2]);
    for (size_t c = 0; c < corners_in_tag.size(); ++c) {
      const Vec3<T> x_seg = position + q * corners_in_tag[c].cast<T>();
      Vec3<T> v = R * x_seg + t - observed[c].cast<T>();
      if (!ray_directions.empty()) {
        const Vec3<T> d = ray_directions[c].cast<T>();
        v -= d * d.dot(v);
      }
      for (int a = 0; a < 3; ++a) r[3 * c + a] = sqrt_weights[c] * v[a];
    }
    return true;
  }
};
constexpr int kStride = 8;

struct LengthPrior {
  double weight_times_length;
  template <typename T>
  bool operator()(const T* s, T* r) const {
    r[0] = weight_times_length * (s[0] - 1.0);
    return true;
  }
};

struct PositionPrior {
  Eigen::Vector3d p0;
  double weight;
  template <typename T>
  bool operator()(const T* p, T* r) const {
    for (int a = 0; a < 3; ++a) r[a] = weight * (p[a] - p0[a]);
    return true;
  }
};

// The position prior of a marker whose template position scales with its segment:
// weight·(p − s·p0), over [p (3), s (1)].
struct ScaledPositionPrior {
  Eigen::Vector3d p0;
  double weight;
  template <typename T>
  bool operator()(const T* p, const T* s, T* r) const {
    for (int a = 0; a < 3; ++a) r[a] = weight * (p[a] - s[0] * p0[a]);
    return true;
  }
};

}  // namespace

namespace {
ceres::CostFunction* NewCalibrationCost(std::vector<ChainLink> chain,
                                        std::vector<Eigen::Vector3d> corners_in_tag,
                                        std::vector<Eigen::Vector3d> observed,
                                        std::vector<Eigen::Vector3d> ray_directions,
                                        const std::vector<double>& weights) {
  auto* fn = new CalibrationFunctor;
  fn->chain = std::move(chain);
  fn->corners_in_tag = std::move(corners_in_tag);
  fn->observed = std::move(observed);
  fn->ray_directions = std::move(ray_directions);
  for (double w : weights) fn->sqrt_weights.push_back(std::sqrt(w));
  auto* cost = new ceres::DynamicAutoDiffCostFunction<CalibrationFunctor, kStride>(fn);
  cost->AddParameterBlock(3);
  for (const auto& l : fn->chain) cost->AddParameterBlock(ParameterBlockSize(l.type));
  for (size_t k = 1; k < fn->chain.size(); ++k) cost->AddParameterBlock(1);
  cost->AddParameterBlock(3);
  cost->AddParameterBlock(4);
  cost->SetNumResiduals(static_cast<int>(3 * fn->corners_in_tag.size()));
  return cost;
}
}  // namespace

ceres::CostFunction* NewCalibrationCornerCost(std::vector<ChainLink> chain,
                                              std::vector<Eigen::Vector3d> corners_in_tag,
                                              std::vector<Eigen::Vector3d> observed,
                                              const std::vector<double>& weights) {
  return NewCalibrationCost(std::move(chain), std::move(corners_in_tag), std::move(observed), {},
                            weights);
}

ceres::CostFunction* NewCalibrationRayCost(std::vector<ChainLink> chain,
                                           std::vector<Eigen::Vector3d> corners_in_tag,
                                           std::vector<Eigen::Vector3d> origins,
                                           std::vector<Eigen::Vector3d> directions,
                                           const std::vector<double>& weights) {
  return NewCalibrationCost(std::move(chain), std::move(corners_in_tag), std::move(origins),
                            std::move(directions), weights);
}

ceres::CostFunction* NewLengthPriorCost(double weight_times_length) {
  return new ceres::AutoDiffCostFunction<LengthPrior, 1, 1>(new LengthPrior{weight_times_length});
}

ceres::CostFunction* NewPositionPriorCost(const Eigen::Vector3d& p0, double weight) {
  return new ceres::AutoDiffCostFunction<PositionPrior, 3, 3>(new PositionPrior{p0, weight});
}

}  // namespace internal

namespace {

using internal::ChainLink;

// Per joint, the joint whose length scale it shares (itself when alone; -1 for the root).
std::vector<int> ScaleGroups(const Skeleton& s, const SubjectCalibrationOptions& o) {
  std::vector<int> group(s.joints.size(), -1);
  std::map<std::string, int> first;
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    const Joint& j = s.joints[ji];
    if (j.parent < 0) continue;
    const std::string& base = o.share_segment_scale ? s.joints[j.parent].name : j.name;
    const std::string key = (o.share_segment_scale ? "segment " : "joint ") +
                            (o.mirror_symmetric ? MirrorKey(base) : base);
    group[ji] = first.emplace(key, static_cast<int>(ji)).first->second;
  }
  return group;
}

// Per (chosen frame index, camera, marker) of the rays: 1/k, k the number of chosen frames in
// which the same camera saw the same tag from within `dup_deg` of that direction in the
// tag's segment frame (its own included). Empty when dup_deg is 0 (every view weighs 1).
std::map<std::tuple<int, int, int>, double> RepeatedViewWeights(
    const Skeleton& s, const std::vector<FrameObservations>& frames,
    const std::vector<Eigen::VectorXd>& poses, const std::vector<int>& chosen, double dup_deg) {
  std::map<std::tuple<int, int, int>, double> w;
  if (!(dup_deg > 0)) return w;
  std::map<std::pair<int, int>, std::vector<std::pair<int, Eigen::Vector3d>>> views;
  for (size_t fi = 0; fi < chosen.size(); ++fi) {
    const int i = chosen[fi];
    if (frames[i].rays.empty() || poses[i].size() != s.num_dofs()) continue;
    const auto world = ComputeWorldFrames(s, poses[i]);
    for (const auto& [key, group] : internal::RaysByCameraAndTag(s, frames[i])) {
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      for (const RayObservation* r : group) d += r->direction_in_world;
      const Eigen::Matrix3d& R = world[s.markers[key.second].segment].R;
      views[key].push_back({static_cast<int>(fi), (R.transpose() * d).normalized()});
    }
  }
  const double c = std::cos(dup_deg * M_PI / 180);
  for (const auto& [key, list] : views)
    for (const auto& [fi, d] : list) {
      int k = 0;
      for (const auto& other : list) k += d.dot(other.second) >= c;
      w[{fi, key.first, key.second}] = 1.0 / std::max(k, 1);
    }
  return w;
}

int DistinctUsableMarkers(const Skeleton& s, const FrameObservations& f) {
  std::set<int> m;
  for (const auto& o : f.markers)
    if (internal::Usable(s, o)) m.insert(o.marker);
  return static_cast<int>(m.size());
}

}  // namespace

std::vector<int> SelectCalibrationFrames(const Skeleton& s,
                                         const std::vector<FrameObservations>& frames,
                                         const std::vector<Eigen::VectorXd>& poses, int count,
                                         int min_markers) {
  const int n = s.num_dofs();
  std::vector<int> cand;
  for (size_t i = 0; i < frames.size() && i < poses.size(); ++i)
    if (poses[i].size() == n && DistinctUsableMarkers(s, frames[i]) >= min_markers)
      cand.push_back(static_cast<int>(i));
  if (static_cast<int>(cand.size()) <= count) return cand;
  auto feature = [&](int i) { return Eigen::VectorXd(poses[i].tail(n - 3)); };
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(n - 3);
  for (int i : cand) mean += feature(i);
  mean /= static_cast<double>(cand.size());
  std::vector<double> dmin(cand.size());
  size_t first = 0;
  double best = -1;
  for (size_t c = 0; c < cand.size(); ++c) {
    const double d = (feature(cand[c]) - mean).norm();
    if (d > best) best = d, first = c;
  }
  std::vector<int> chosen{cand[first]};
  for (size_t c = 0; c < cand.size(); ++c)
    dmin[c] = (feature(cand[c]) - feature(cand[first])).norm();
  while (static_cast<int>(chosen.size()) < count) {
    size_t next = 0;
    double far = -1;
    for (size_t c = 0; c < cand.size(); ++c)
      if (dmin[c] > far) far = dmin[c], next = c;
    chosen.push_back(cand[next]);
    const Eigen::VectorXd fn = feature(cand[next]);
    for (size_t c = 0; c < cand.size(); ++c)
      dmin[c] = std::min(dmin[c], (feature(cand[c]) - fn).norm());
  }
  std::sort(chosen.begin(), chosen.end());
  return chosen;
}

Skeleton CalibrateSubject(const Skeleton& templ, const std::vector<FrameObservations>& frames,
                          const std::vector<Eigen::VectorXd>& initial_poses,
                          const SubjectCalibrationOptions& options,
                          SubjectCalibrationSummary* summary) {
  std::string err;
  if (!options.IsValid(&err)) throw Error("subject calibration: " + err);
  templ.Validate("subject calibration template '" + templ.name + "'");
  if (initial_poses.size() != frames.size())
    throw Error("subject calibration: " + std::to_string(initial_poses.size()) +
                " initial poses for " + std::to_string(frames.size()) + " frames");
  const Skeleton& s = templ;
  const std::vector<int> chosen =
      SelectCalibrationFrames(s, frames, initial_poses, options.frames, options.min_markers);
  if (chosen.empty())
    throw Error("subject calibration: no frame has a pose and at least " +
                std::to_string(options.min_markers) + " tags");

  // Parameters. Ceres keeps pointers: every vector below is sized once.
  const internal::BlockLayout layout(s);
  const std::vector<int>& block_offset = layout.offset;
  std::vector<std::vector<double>> poses(chosen.size(), std::vector<double>(layout.size, 0.0));
  std::vector<double> scales(s.joints.size(), 1.0);
  std::vector<std::array<double, 3>> positions(s.markers.size());
  std::vector<std::array<double, 4>> rotations(s.markers.size()), rotations0(s.markers.size());
  for (size_t m = 0; m < s.markers.size(); ++m) {
    for (int a = 0; a < 3; ++a) positions[m][a] = s.markers[m].position[a];
    const Eigen::Quaterniond q = s.markers[m].rotation.normalized();
    rotations[m] = rotations0[m] = {q.x(), q.y(), q.z(), q.w()};
  }
  // Scale groups (subject_calibration.h). A group is estimated when one of its offsets is at
  // least min_length_m long and a chosen frame sees a tag on or below one of its joints.
  const std::vector<int> group = ScaleGroups(s, options);
  std::vector<char> long_enough(s.joints.size(), 0);
  for (size_t ji = 0; ji < s.joints.size(); ++ji)
    if (group[ji] >= 0 && s.joints[ji].offset.norm() >= std::max(1e-9, options.min_length_m))
      long_enough[group[ji]] = 1;
  auto scale_of = [&](int ji) { return &scales[group[ji]]; };

  ceres::Problem::Options po;
  po.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::vector<std::vector<ChainLink>> chains;
  for (const auto& m : s.markers) {
    chains.push_back(internal::MakeChain(s, m.segment));
    const std::vector<int> chain = s.Chain(m.segment);
    std::set<int> groups;
    for (size_t k = 1; k < chain.size(); ++k)
      if (!groups.insert(group[chain[k]]).second)
        throw Error("subject calibration: joints of the chain to segment '" +
                    s.joints[m.segment].name + "' share a length scale (mirror_symmetric?)");
  }
  std::vector<Eigen::Vector3d> bone_axis(s.joints.size(), Eigen::Vector3d::UnitY());
  for (size_t ji = 0; ji < s.joints.size(); ++ji)
    if (s.joints[ji].has_swing_twist_limit()) bone_axis[ji] = BoneAxis(s, static_cast<int>(ji));
  // Euler hints of the socket limits, per frame and joint (read by the cost at every
  // evaluation): the warm start's angles.
  std::vector<std::vector<double>> hints(chosen.size(),
                                         std::vector<double>(3 * s.joints.size(), 0.0));
  std::vector<char> marker_seen(s.markers.size(), 0);
  // One observed tag's residual block in chosen frame fi, Cauchy at robust_scale_m·sqrt(corners).
  auto add_tag = [&](size_t fi, size_t mi, ceres::CostFunction* cost, size_t corners) {
    const std::vector<int> chain = s.Chain(s.markers[mi].segment);
    std::vector<double*> blocks{poses[fi].data()};
    for (int ji : chain) blocks.push_back(poses[fi].data() + block_offset[ji]);
    for (size_t k = 1; k < chain.size(); ++k) blocks.push_back(scale_of(chain[k]));
    blocks.push_back(positions[mi].data());
    blocks.push_back(rotations[mi].data());
    problem.AddResidualBlock(
        cost,
        new ceres::CauchyLoss(options.robust_scale_m * std::sqrt(static_cast<double>(corners))),
        blocks);
  };
  const auto repeat =
      RepeatedViewWeights(s, frames, initial_poses, chosen, options.repeated_view_deg);
  for (size_t fi = 0; fi < chosen.size(); ++fi) {
    const FrameObservations& f = frames[chosen[fi]];
    const Eigen::VectorXd& q0 = initial_poses[chosen[fi]];
    internal::PoseToBlocks(s, layout, q0, poses[fi].data());
    std::vector<std::vector<const MarkerObservation*>> by_marker(s.markers.size());
    for (const auto& o : f.markers)
      if (internal::Usable(s, o)) by_marker[o.marker].push_back(&o);
    for (size_t mi = 0; mi < s.markers.size(); ++mi) {
      if (by_marker[mi].empty()) continue;
      marker_seen[mi] = 1;
      const Marker& mk = s.markers[mi];
      std::vector<Eigen::Vector3d> corners_in_tag, observed;
      std::vector<double> weights;
      for (const auto* o : by_marker[mi]) {
        corners_in_tag.push_back(Marker::CornerInTag(o->corner, mk.size));
        observed.push_back(o->x_in_world);
        weights.push_back(o->weight);
      }
      add_tag(fi, mi,
              internal::NewCalibrationCornerCost(chains[mi], std::move(corners_in_tag),
                                                 std::move(observed), weights),
              by_marker[mi].size());
    }
    // The tags one camera saw (--fit hybrid's rays), one block per camera and tag, weighted
    // down where the camera saw the tag the same way in other frames (repeated_view_deg): a
    // tag on the far side of a line rig's subject (the horse's cannon and pastern fronts) is
    // rarely triangulated, and held at its template placement (2 cm off, 10 % subject error)
    // its rays tilted the pastern by up to 6° in the hybrid fit.
    for (const auto& [key, group] : internal::RaysByCameraAndTag(s, f)) {
      const int mi = key.second;
      marker_seen[mi] = 1;
      std::vector<Eigen::Vector3d> corners_in_tag, origins, directions;
      std::vector<double> weights;
      auto it = repeat.find({static_cast<int>(fi), key.first, mi});
      const double once = it != repeat.end() ? it->second : 1.0;
      for (const RayObservation* r : group) {
        corners_in_tag.push_back(Marker::CornerInTag(r->corner, s.markers[mi].size));
        origins.push_back(r->origin_in_world);
        directions.push_back(r->direction_in_world);
        weights.push_back(r->weight * once);
      }
      add_tag(fi, mi,
              internal::NewCalibrationRayCost(chains[mi], std::move(corners_in_tag),
                                              std::move(origins), std::move(directions), weights),
              group.size());
    }
    // Joint limits: bounds on hinge and saddle angles, the solver's soft Euler and swing-twist
    // limits on sockets.
    for (size_t ji = 0; ji < s.joints.size(); ++ji) {
      double* b = poses[fi].data() + block_offset[ji];
      if (!problem.HasParameterBlock(b)) continue;
      const Joint& j = s.joints[ji];
      if (internal::IsQuaternionJoint(j.type)) {
        problem.SetManifold(b, new ceres::EigenQuaternionManifold);
        if (j.parent < 0) continue;
        const int o = s.dof_offset(static_cast<int>(ji));
        for (int k = 0; k < 3 && o + k < q0.size(); ++k) hints[fi][3 * ji + k] = q0[o + k];
        bool limited = false;
        for (const auto& l : j.limits) limited = limited || l.upper - l.lower < 2 * M_PI - 1e-9;
        if (limited)
          problem.AddResidualBlock(
              new internal::EulerLimitCost(j.order, j.limits, hints[fi].data() + 3 * ji,
                                           internal::kLimitPenaltyWeight),
              nullptr, b);
        if (j.has_swing_twist_limit())
          problem.AddResidualBlock(
              internal::NewSwingTwistLimitCost(bone_axis[ji], j.swing_limit, j.twist_limit,
                                               internal::kLimitPenaltyWeight),
              nullptr, b);
      } else {
        for (int k = 0; k < RotationDofs(j.type); ++k) {
          problem.SetParameterLowerBound(b, k, j.limits[k].lower);
          problem.SetParameterUpperBound(b, k, j.limits[k].upper);
        }
      }
    }
  }
  // Subject parameters: bounds, priors, or held constant.
  std::vector<char> estimated(s.joints.size(), 0);
  std::vector<double> prior_weight(s.joints.size(), 0.0);  // per group: w·sqrt(Σ L²)
  for (size_t ji = 0; ji < s.joints.size(); ++ji)
    if (group[ji] >= 0) prior_weight[group[ji]] += std::pow(s.joints[ji].offset.norm(), 2);
  for (size_t g = 0; g < s.joints.size(); ++g) {
    if (group[g] != static_cast<int>(g)) continue;  // not a group's representative
    double* b = &scales[g];
    if (!problem.HasParameterBlock(b)) continue;  // no chosen frame sees a tag below it
    if (!long_enough[g]) {
      problem.SetParameterBlockConstant(b);
      continue;
    }
    estimated[g] = 1;
    problem.SetParameterLowerBound(b, 0, options.min_scale);
    problem.SetParameterUpperBound(b, 0, options.max_scale);
    prior_weight[g] = options.length_prior_weight * std::sqrt(prior_weight[g]);
    if (prior_weight[g] > 0)
      problem.AddResidualBlock(internal::NewLengthPriorCost(prior_weight[g]), nullptr, b);
  }
  for (size_t ji = 0; ji < s.joints.size(); ++ji)
    if (group[ji] >= 0) estimated[ji] = estimated[group[ji]];
  // Per marker, the scale group its prior scales with (-1: none; scale_marker_prior).
  std::vector<int> marker_scale(s.markers.size(), -1);
  if (options.scale_marker_prior && options.share_segment_scale)
    for (size_t ji = 0; ji < s.joints.size(); ++ji)
      if (s.joints[ji].parent >= 0 && estimated[ji])
        for (size_t mi = 0; mi < s.markers.size(); ++mi)
          if (s.markers[mi].segment == s.joints[ji].parent) marker_scale[mi] = group[ji];
  for (size_t mi = 0; mi < s.markers.size(); ++mi) {
    if (!marker_seen[mi]) continue;
    double* p = positions[mi].data();
    double* q = rotations[mi].data();
    problem.SetManifold(q, new ceres::EigenQuaternionManifold);
    if (options.marker_position_prior_weight > 0 && marker_scale[mi] >= 0) {
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<internal::ScaledPositionPrior, 3, 3, 1>(
              new internal::ScaledPositionPrior{s.markers[mi].position,
                                                options.marker_position_prior_weight}),
          nullptr, p, &scales[marker_scale[mi]]);
    } else if (options.marker_position_prior_weight > 0) {
      problem.AddResidualBlock(internal::NewPositionPriorCost(s.markers[mi].position,
                                                              options.marker_position_prior_weight),
                               nullptr, p);
    }
    if (!options.estimate_marker_rotation) {
      problem.SetParameterBlockConstant(q);
    } else if (options.marker_rotation_prior_weight > 0) {
      problem.AddResidualBlock(internal::NewQuaternionMotionCost(
                                   rotations0[mi].data(), options.marker_rotation_prior_weight),
                               nullptr, q);
    }
  }

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) {
    so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  } else if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::EIGEN_SPARSE)) {
    so.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  } else {
    so.linear_solver_type = ceres::DENSE_QR;
  }
  so.max_num_iterations = options.max_iterations;
  so.num_threads = options.num_threads;
  so.logging_type = ceres::SILENT;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-12;
  ceres::Solver::Summary cs;
  ceres::Solve(so, &problem, &cs);
  if (cs.termination_type == ceres::FAILURE)
    throw Error("subject calibration: Ceres failed: " + cs.message);

  // Standard deviations of the estimated scales, and how much of each the priors decided.
  // With C the covariance (inverse Gauss-Newton Hessian) and P the priors' part of the Hessian,
  // the priors' share of a scale's variance is (C P C)_gg / C_gg: the length priors of every
  // group and the position priors of every marker count, since a scale that trades against
  // marker positions (a joint that barely moves) is decided by the markers' priors.
  std::vector<double> sigma(s.joints.size(), 0.0), share(s.joints.size(), 1.0);
  std::vector<char> observable(s.joints.size(), 0);
  if (options.estimate_uncertainty) {
    std::vector<int> reps;
    for (size_t g = 0; g < s.joints.size(); ++g)
      if (estimated[g] && group[g] == static_cast<int>(g)) reps.push_back(static_cast<int>(g));
    std::vector<int> prior_markers;
    if (options.marker_position_prior_weight > 0)
      for (size_t mi = 0; mi < s.markers.size(); ++mi)
        if (marker_seen[mi]) prior_markers.push_back(static_cast<int>(mi));
    std::vector<std::pair<const double*, const double*>> pairs;
    for (size_t a = 0; a < reps.size(); ++a) {
      for (size_t b = a; b < reps.size(); ++b)
        pairs.emplace_back(&scales[reps[a]], &scales[reps[b]]);
      for (int mi : prior_markers) pairs.emplace_back(&scales[reps[a]], positions[mi].data());
    }
    ceres::Covariance::Options co;
    co.num_threads = options.num_threads;
    co.algorithm_type = ceres::SPARSE_QR;
    if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE))
      co.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    else
      co.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
    ceres::Covariance covariance(co);
    const double dof = std::max(1, cs.num_residuals_reduced - cs.num_effective_parameters_reduced);
    const double variance = 2 * cs.final_cost / dof;  // of one residual
    if (!pairs.empty() && covariance.Compute(pairs, &problem)) {
      const double wp2 = std::pow(options.marker_position_prior_weight, 2);
      for (int g : reps) {
        double c = 0;
        covariance.GetCovarianceBlock(&scales[g], &scales[g], &c);
        if (!(c > 0)) continue;
        sigma[g] = std::sqrt(c * variance);
        double from_priors = 0;
        for (int h : reps) {
          double cgh = 0;
          covariance.GetCovarianceBlock(&scales[g], &scales[h], &cgh);
          from_priors += std::pow(prior_weight[h] * cgh, 2);
        }
        for (int mi : prior_markers) {  // the prior's Jacobian: [I, −p0] on [p, s]
          Eigen::Vector3d cgp;
          covariance.GetCovarianceBlock(&scales[g], positions[mi].data(), cgp.data());
          if (marker_scale[mi] >= 0) {
            double cgs = 0;
            covariance.GetCovarianceBlock(&scales[g], &scales[marker_scale[mi]], &cgs);
            cgp -= cgs * s.markers[mi].position;
          }
          from_priors += wp2 * cgp.squaredNorm();
        }
        share[g] = std::min(1.0, from_priors / c);
        observable[g] = share[g] < options.observable_ratio * options.observable_ratio;
      }
      for (size_t ji = 0; ji < s.joints.size(); ++ji)
        if (group[ji] >= 0)
          sigma[ji] = sigma[group[ji]], share[ji] = share[group[ji]],
          observable[ji] = observable[group[ji]];
    }
  }

  Skeleton out = templ;
  for (size_t ji = 0; ji < out.joints.size(); ++ji)
    if (estimated[ji]) out.joints[ji].offset = templ.joints[ji].offset * scales[group[ji]];
  for (size_t mi = 0; mi < out.markers.size(); ++mi) {
    if (!marker_seen[mi]) continue;
    out.markers[mi].position =
        Eigen::Vector3d(positions[mi][0], positions[mi][1], positions[mi][2]);
    out.markers[mi].rotation =
        Eigen::Map<const Eigen::Quaterniond>(rotations[mi].data()).normalized();
  }
  if (summary) {
    summary->iterations = static_cast<int>(cs.iterations.size()) - 1;
    summary->initial_cost = cs.initial_cost;
    summary->final_cost = cs.final_cost;
    summary->frames_used.clear();
    for (int i : chosen) summary->frames_used.push_back(frames[i].frame);
    summary->length_scale.assign(s.joints.size(), 1.0);
    summary->length_estimated = estimated;
    summary->length_group = group;
    summary->length_sigma = sigma;
    summary->length_observable = observable;
    summary->length_prior_share = share;
    for (size_t ji = 0; ji < s.joints.size(); ++ji)
      if (estimated[ji]) summary->length_scale[ji] = scales[group[ji]];
    summary->marker_shift_m.assign(s.markers.size(), 0.0);
    for (size_t mi = 0; mi < s.markers.size(); ++mi)
      summary->marker_shift_m[mi] = (out.markers[mi].position - templ.markers[mi].position).norm();
    summary->message = cs.message;
  }
  return out;
}

}  // namespace muybridge::ik
