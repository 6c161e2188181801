// What both IK solvers share: options, summaries, the initial pose, the sequence loop,
// residual figures and Euler angles within limits.
#include "muybridge/ik/solver.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <set>
#include <sstream>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "solver_internal.h"

namespace muybridge::ik {

bool IkOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = "IkOptions: " + m;
    return false;
  };
  if (!(robust_scale_m > 0)) return fail("robust_scale_m must be > 0");
  if (!(motion_weight >= 0)) return fail("motion_weight must be >= 0");
  if (!(translation_motion_scale >= 0)) return fail("translation_motion_scale must be >= 0");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(function_tolerance > 0)) return fail("function_tolerance must be > 0");
  if (min_markers < 1) return fail("min_markers must be >= 1");
  if (!(flag_rms_m > 0)) return fail("flag_rms_m must be > 0");
  if (num_threads < 1) return fail("num_threads must be >= 1");
  return true;
}

bool GradientDescentOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = "GradientDescentOptions: " + m;
    return false;
  };
  if (!(step > 0)) return fail("step must be > 0");
  if (!(fd_delta > 0)) return fail("fd_delta must be > 0");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(tolerance >= 0)) return fail("tolerance must be >= 0");
  if (min_markers < 1) return fail("min_markers must be >= 1");
  if (!(flag_rms_m > 0)) return fail("flag_rms_m must be > 0");
  return true;
}

std::string IkSummary::BriefReport() const {
  std::ostringstream o;
  o << (solver.empty() ? "ik" : solver) << ": " << frames << " frames, " << solved << " solved, "
    << flagged << " flagged, " << FormatDouble(mean_iterations, 3) << " iterations/frame, "
    << FormatDouble(total_seconds, 4) << " s";
  if (frames > 0) o << " (" << FormatDouble(1000.0 * total_seconds / frames, 3) << " ms/frame)";
  return o.str();
}

namespace internal {

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double GimbalDistance(const std::string& order, double middle) {
  return order[0] == order[2] ? std::abs(std::sin(middle)) : std::abs(std::cos(middle));
}

namespace {
double Violation(double a, const DofLimit& l) {
  return a > l.upper ? a - l.upper : a < l.lower ? l.lower - a : 0.0;
}
}  // namespace

Eigen::Vector3d ChooseEulerWithinLimits(const std::string& order, const Eigen::Vector3d& e,
                                        const DofLimit* limits, const Eigen::Vector3d& hint,
                                        int* branch, Eigen::Vector3d* shift) {
  const double two_pi = 2 * M_PI;
  const Eigen::Vector3d branches[2] = {e, OtherEulerBranch<double>(order, e)};
  // Per angle, the 2π shift by (violation, distance to the hint); between the branches by
  // (violation, distance to the hint modulo 2π, distance): the branches are different
  // rotations of the chain's parts, the shifts are not.
  Eigen::Vector3d best = e, best_shift = Eigen::Vector3d::Zero();
  int best_branch = 0;
  double best_v = 1e300, best_w = 1e300, best_d = 1e300;
  for (int b = 0; b < 2; ++b) {
    Eigen::Vector3d u, sh;
    double v = 0, w = 0, d = 0;
    for (int i = 0; i < 3; ++i) {
      const double a = branches[b][i];
      const double n0 = std::round((hint[i] - a) / two_pi);
      double bv = 1e300, bd = 1e300;
      for (double n = n0 - 1; n <= n0 + 1; ++n) {
        const double c = a + two_pi * n;
        const double cv = Violation(c, limits[i]), cd = std::abs(c - hint[i]);
        if (cv < bv - 1e-12 || (cv <= bv + 1e-12 && cd < bd)) {
          bv = cv;
          bd = cd;
          u[i] = c;
          sh[i] = two_pi * n;
        }
      }
      const double wrapped = std::abs(std::remainder(u[i] - hint[i], two_pi));
      v += bv * bv;
      w += wrapped * wrapped;
      d += bd * bd;
    }
    const bool better_v = v < best_v - 1e-18, same_v = v <= best_v + 1e-18;
    const bool better_w = w < best_w - 1e-18, same_w = w <= best_w + 1e-18;
    if (better_v || (same_v && (better_w || (same_w && d < best_d)))) {
      best_v = v;
      best_w = w;
      best_d = d;
      best = u;
      best_shift = sh;
      best_branch = b;
    }
  }
  if (branch) *branch = best_branch;
  if (shift) *shift = best_shift;
  return best;
}

Eigen::Vector3d EulerDofsWithinLimits(const Joint& j, const Eigen::Matrix3d& M,
                                      const double* hint) {
  const Eigen::Vector3d h =
      hint ? Eigen::Vector3d(hint[0], hint[1], hint[2]) : Eigen::Vector3d::Zero();
  double raw[3];
  MotionToDofs(j, M, h.data(), raw);
  Eigen::Vector3d e(raw[0], raw[1], raw[2]);
  // At gimbal lock MotionToDofs already spread the free angle towards the hint; the other
  // branch is then the same point, so only the 2π shifts are worth trying.
  e = ChooseEulerWithinLimits(j.order, e, j.limits.data(), h);
  for (int i = 0; i < 3; ++i) e[i] = std::clamp(e[i], j.limits[i].lower, j.limits[i].upper);
  return e;
}

Eigen::Vector3d SocketDofsWithinLimits(const Joint& j, const Eigen::Vector3d& bone_axis,
                                       const Eigen::Matrix3d& M, const double* hint) {
  if (!j.has_swing_twist_limit()) return EulerDofsWithinLimits(j, M, hint);
  Eigen::Quaterniond q(M);
  Eigen::Vector3d e;
  for (int round = 0; round < 20; ++round) {
    q = ClampSwingTwist(q, bone_axis, j.swing_limit, j.twist_limit);
    e = EulerDofsWithinLimits(j, q.toRotationMatrix(), hint);
    if (SwingTwistViolation(j, bone_axis, e.data()) < 1e-9) break;
    q = Eigen::Quaterniond(JointMotion<double>(j, e.data()));
  }
  return e;
}

double SwingTwistViolation(const Joint& j, const Eigen::Vector3d& bone_axis, const double* dofs) {
  if (!j.has_swing_twist_limit()) return 0;
  double swing, twist;
  SwingTwistAngles(Eigen::Quaterniond(JointMotion<double>(j, dofs)), bone_axis, &swing, &twist);
  double v = 0;
  if (j.swing_limit >= 0) v = std::max(v, swing - j.swing_limit);
  if (j.twist_limit >= 0) v = std::max(v, std::abs(twist) - j.twist_limit);
  return v;
}

BlockLayout::BlockLayout(const Skeleton& s) {
  for (const auto& j : s.joints) {
    offset.push_back(size);
    size += ParameterBlockSize(j.type);
  }
}

void PoseToBlocks(const Skeleton& s, const BlockLayout& layout, const Eigen::VectorXd& pose,
                  double* blocks) {
  for (int i = 0; i < 3; ++i) blocks[i] = pose[i];
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    const Joint& j = s.joints[ji];
    const double* dofs = pose.data() + s.dof_offset(static_cast<int>(ji));
    double* b = blocks + layout.offset[ji];
    if (IsQuaternionJoint(j.type)) {
      Eigen::Map<Eigen::Quaterniond> q(b);
      q = Eigen::Quaterniond(JointMotion<double>(j, dofs)).normalized();
    } else {
      for (int k = 0; k < RotationDofs(j.type); ++k)
        b[k] = std::clamp(dofs[k], j.limits[k].lower, j.limits[k].upper);
    }
  }
}

Eigen::VectorXd BlocksToPose(const Skeleton& s, const BlockLayout& layout, const double* blocks,
                             const Eigen::VectorXd& hint) {
  Eigen::VectorXd pose(s.num_dofs());
  for (int i = 0; i < 3; ++i) pose[i] = blocks[i];
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    const Joint& j = s.joints[ji];
    const int o = s.dof_offset(static_cast<int>(ji));
    const double* b = blocks + layout.offset[ji];
    if (IsQuaternionJoint(j.type)) {
      const Eigen::Matrix3d M =
          Eigen::Map<const Eigen::Quaterniond>(b).normalized().toRotationMatrix();
      pose.segment<3>(o) =
          j.has_swing_twist_limit()
              ? SocketDofsWithinLimits(j, BoneAxis(s, static_cast<int>(ji)), M, hint.data() + o)
              : EulerDofsWithinLimits(j, M, hint.data() + o);
    } else {
      for (int k = 0; k < RotationDofs(j.type); ++k)
        pose[o + k] = std::clamp(b[k], j.limits[k].lower, j.limits[k].upper);
    }
  }
  return pose;
}

std::vector<ChainLink> MakeChain(const Skeleton& s, int segment) {
  std::vector<ChainLink> chain;
  for (int ji : s.Chain(segment)) {
    const Joint& j = s.joints[ji];
    ChainLink l;
    l.type = j.type;
    l.rest = j.rest_rotation.toRotationMatrix();
    l.offset = j.offset;
    l.axis = j.axis;
    l.order = j.order;
    chain.push_back(l);
  }
  return chain;
}

bool Usable(const Skeleton& s, const MarkerObservation& o) {
  return o.marker >= 0 && o.marker < static_cast<int>(s.markers.size()) && o.corner >= -1 &&
         o.corner <= 3 && o.weight > 0 && std::isfinite(o.weight) && o.x_in_world.allFinite();
}

bool UsableRay(const Skeleton& s, const RayObservation& r) {
  return r.marker >= 0 && r.marker < static_cast<int>(s.markers.size()) && r.corner >= 0 &&
         r.corner <= 3 && r.weight > 0 && std::isfinite(r.weight) &&
         r.origin_in_world.allFinite() && r.direction_in_world.allFinite() &&
         r.direction_in_world.norm() > 1e-12;
}

std::map<std::pair<int, int>, std::vector<const RayObservation*>> RaysByCameraAndTag(
    const Skeleton& s, const FrameObservations& obs) {
  std::map<std::pair<int, int>, std::vector<const RayObservation*>> groups;
  for (const auto& r : obs.rays)
    if (UsableRay(s, r)) groups[{r.camera, r.marker}].push_back(&r);
  return groups;
}

int DistinctMarkers(const Skeleton& s, const FrameObservations& obs) {
  std::set<int> m;
  for (const auto& o : obs.markers)
    if (Usable(s, o)) m.insert(o.marker);
  for (const auto& r : obs.rays)
    if (UsableRay(s, r)) m.insert(r.marker);
  return static_cast<int>(m.size());
}

double MedianDistance(const Skeleton& s, const Eigen::VectorXd& pose,
                      const FrameObservations& obs) {
  std::vector<Frame<double>> frames;
  ForwardKinematics<double>(s, pose.data(), &frames);
  std::vector<double> d;
  for (const auto& o : obs.markers) {
    if (!Usable(s, o)) continue;
    const Marker& m = s.markers[o.marker];
    d.push_back((frames[m.segment] * m.CornerInSegment(o.corner) - o.x_in_world).norm());
  }
  if (d.empty()) return 0;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

ResidualStats ComputeResidualStats(const Skeleton& s, const Eigen::VectorXd& pose,
                                   const FrameObservations& obs, double outlier_m) {
  ResidualStats st;
  std::vector<Frame<double>> frames;
  ForwardKinematics<double>(s, pose.data(), &frames);
  double sum = 0, inlier_sum = 0;
  int inliers = 0;
  std::set<int> inlier_markers;
  for (const auto& o : obs.markers) {
    if (!Usable(s, o)) continue;
    const Marker& m = s.markers[o.marker];
    const double d = (frames[m.segment] * m.CornerInSegment(o.corner) - o.x_in_world).norm();
    ++st.observations;
    sum += d * d;
    st.max_m = std::max(st.max_m, d);
    if (d > outlier_m) {
      ++st.outliers;
    } else {
      ++inliers;
      inlier_sum += d * d;
      inlier_markers.insert(o.marker);
    }
  }
  if (st.observations > 0) st.rms_m = std::sqrt(sum / st.observations);
  if (inliers > 0) st.inlier_rms_m = std::sqrt(inlier_sum / inliers);
  st.inlier_markers = static_cast<int>(inlier_markers.size());
  return st;
}

FrameResult TooFewMarkers(const Skeleton& s, const FrameObservations& obs,
                          const Eigen::VectorXd& initial, int markers, int min_markers,
                          double outlier_m) {
  const ResidualStats st = ComputeResidualStats(s, initial, obs, outlier_m);
  FrameResult r;
  r.frame = obs.frame;
  r.pose = initial;
  r.flagged = true;
  r.flag_reason =
      "too few markers (" + std::to_string(markers) + " < " + std::to_string(min_markers) + ")";
  r.rms_m = st.rms_m;
  r.max_m = st.max_m;
  r.outliers = st.outliers;
  return r;
}

std::string FlagReason(const ResidualStats& st, int min_markers, double flag_rms_m) {
  if (st.inlier_markers < min_markers)
    return "only " + std::to_string(st.inlier_markers) + " markers fit the model (" +
           std::to_string(st.outliers) + " outlying observations; need " +
           std::to_string(min_markers) + ")";
  if (4 * st.outliers > st.observations)
    return std::to_string(st.outliers) + " of " + std::to_string(st.observations) +
           " observations are more than " + FormatDouble(3000 * flag_rms_m, 4) +
           " mm from the model";
  if (st.inlier_rms_m > flag_rms_m)
    return "RMS marker residual " + FormatDouble(st.inlier_rms_m * 1000, 4) + " mm exceeds " +
           FormatDouble(flag_rms_m * 1000, 4) + " mm";
  return "";
}

void ClampToLimits(const Skeleton& s, Eigen::VectorXd* pose) {
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    const Joint& j = s.joints[ji];
    const int o = s.dof_offset(static_cast<int>(ji));
    for (int k = 0; k < RotationDofs(j.type); ++k)
      (*pose)[o + k] = std::clamp((*pose)[o + k], j.limits[k].lower, j.limits[k].upper);
    if (j.has_swing_twist_limit()) {
      const Eigen::Vector3d axis = BoneAxis(s, static_cast<int>(ji));
      if (SwingTwistViolation(j, axis, pose->data() + o) > 0) {
        const Eigen::Vector3d hint = pose->segment<3>(o);
        pose->segment<3>(o) =
            SocketDofsWithinLimits(j, axis, JointMotion<double>(j, pose->data() + o), hint.data());
      }
    }
  }
}

}  // namespace internal

Eigen::VectorXd InitialPose(const Skeleton& s, const FrameObservations& obs) {
  Eigen::VectorXd pose = Eigen::VectorXd::Zero(s.num_dofs());
  if (s.joints.empty()) return pose;
  internal::ClampToLimits(s, &pose);
  std::vector<Frame<double>> frames;
  ForwardKinematics<double>(s, pose.data(), &frames);
  // Rest-pose model points (root at the origin) and their observations; root segment apart.
  std::vector<Eigen::Vector3d> model_all, seen_all, model_root, seen_root;
  for (const auto& o : obs.markers) {
    if (!internal::Usable(s, o)) continue;
    const Marker& m = s.markers[o.marker];
    const Eigen::Vector3d x = frames[m.segment] * m.CornerInSegment(o.corner);
    model_all.push_back(x);
    seen_all.push_back(o.x_in_world);
    if (m.segment == 0) {
      model_root.push_back(x);
      seen_root.push_back(o.x_in_world);
    }
  }
  if (model_all.empty()) return pose;
  auto to_matrix = [](const std::vector<Eigen::Vector3d>& v) {
    Eigen::Matrix3Xd m(3, v.size());
    for (size_t i = 0; i < v.size(); ++i) m.col(static_cast<Eigen::Index>(i)) = v[i];
    return m;
  };
  // A rigid fit needs points that span a plane.
  auto spans_plane = [](const Eigen::Matrix3Xd& m) {
    if (m.cols() < 3) return false;
    const Eigen::Matrix3Xd c = m.colwise() - m.rowwise().mean();
    const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3Xd>(c).singularValues();
    return sv[0] > 1e-9 && sv[1] > 1e-3 * sv[0];
  };
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t;
  const Eigen::Matrix3Xd mr = to_matrix(model_root), sr = to_matrix(seen_root);
  const Eigen::Matrix3Xd ma = to_matrix(model_all), sa = to_matrix(seen_all);
  if (spans_plane(mr) && spans_plane(sr)) {
    const Eigen::Matrix4d T = Eigen::umeyama(mr, sr, false);
    R = T.topLeftCorner<3, 3>();
    t = T.topRightCorner<3, 1>();
  } else if (spans_plane(ma) && spans_plane(sa)) {
    const Eigen::Matrix4d T = Eigen::umeyama(ma, sa, false);
    R = T.topLeftCorner<3, 3>();
    t = T.topRightCorner<3, 1>();
  } else {
    t = sa.rowwise().mean() - ma.rowwise().mean();
  }
  // world_from_root was [Rrest·M0 | 0]; the fit maps it to [R·Rrest·M0 | t].
  const Joint& root = s.joints[0];
  const Eigen::Matrix3d Rrest = root.rest_rotation.toRotationMatrix();
  const Eigen::Matrix3d M0 = JointMotion<double>(root, pose.data() + 3);
  const Eigen::Matrix3d M = Rrest.transpose() * R * Rrest * M0;
  const Eigen::Vector3d e = internal::EulerDofsWithinLimits(root, M, pose.data() + 3);
  pose.head<3>() = t;
  pose.segment<3>(3) = e;
  return pose;
}

namespace {

// Joints (with their subtrees) that no observation of `obs` constrains: no marker of the
// joint's segment or of any segment below it is observed, so its DOFs move no residual.
std::vector<char> UnobservedJoints(const Skeleton& s, const FrameObservations& obs) {
  std::vector<int> markers;
  for (const auto& m : obs.markers) markers.push_back(m.marker);
  for (const auto& r : obs.rays) markers.push_back(r.marker);
  std::vector<char> seen = internal::JointsBelowMarkers(s, markers);
  for (auto& v : seen) v = !v;
  return seen;
}

// A solved frame leaves an unobserved joint where the minimal-motion term put it: the last
// pose (or, before any, the rest pose of InitialPose), however far the joint moved since. On
// a line rig, where a camera sees the subject only part of the time, whole limbs go unseen
// for a few frames as the subject enters and leaves the views. Such a joint is, instead,
// interpolated by frame number between the nearest solved frames before and after in which it
// is observed (a cubic Hermite, its tangents from the observed frames beyond them, where there
// are such; else linearly), or takes the nearest one's DOFs when it is observed on one side
// only. The fit is unchanged: those DOFs move no observed marker.
// What is interpolated is the segment's rotation in the world (in the tangent space at the
// earlier frame's) or the joint's own DOFs,
// whichever the joint's observed frames show the smoother (less change of angular velocity
// from frame to frame, in the world or under the parent). A galloping leg's segments follow
// the hoof's path, smooth in the world, while their joint angles jerk as the leg straightens
// and bends; a joint that moves smoothly itself under a jerking parent is the other case (the
// synthetic human's range-of-motion trial drives Euler angles: a wrist filled by its rotation
// under the forearm, not its angles, came out 3° off).
// Standard horse take with 30 % of the detections dropped (ik/bench/dropout.py --seeds 1-13),
// joint_angle_rmse_deg: joint angles alone, median 0.235° (1.46x the full data's 0.162°, 5
// seeds over 1.5x); world rotations alone 0.213° (1.32x, 5 over); the smoother of the two
// 0.210° (1.30x, 1 over: 1.54x); and linear next to a frame where the joint sits on a limit,
// 0.210° (1.30x, largest 1.42x: a hind fetlock that reaches its limit in frame 38 was 4.4°
// off in frame 37 on four seeds). Full data 0.1616 -> 0.1617°. Tried and dropped: the two
// fills weighted by the other's roughness (horse 1.24x, largest 1.35x, but the ROM trial's
// wrist, unseen 4 frames, took a quarter of its world fill: 0.54 -> 0.62° in `process`); the
// same weights or choice by each fill's leave-one-out error on the take (no better).
void FillUnobservedJoints(const Skeleton& s, const std::vector<FrameObservations>& frames,
                          std::vector<FrameResult>* results) {
  std::vector<std::vector<char>> unobserved(results->size());
  for (size_t i = 0; i < results->size(); ++i)
    if (!(*results)[i].flagged) unobserved[i] = UnobservedJoints(s, frames[i]);
  internal::FillUnobservedJoints(s, unobserved, results);
}

}  // namespace

namespace internal {

std::vector<char> JointsBelowMarkers(const Skeleton& s, const std::vector<int>& markers) {
  std::vector<char> seen(s.joints.size(), 0);
  for (int marker : markers) {
    if (marker < 0 || marker >= static_cast<int>(s.markers.size())) continue;
    for (int j = s.markers[marker].segment; j >= 0 && !seen[j]; j = s.joints[j].parent) seen[j] = 1;
  }
  return seen;
}

void FillUnobservedJoints(const Skeleton& s, const std::vector<std::vector<char>>& unobserved,
                          std::vector<FrameResult>* results) {
  const int nj = static_cast<int>(s.joints.size());
  const std::vector<FrameResult> solved = *results;
  const int count = static_cast<int>(solved.size());
  auto observed = [&](int i, int j) { return !solved[i].flagged && !unobserved[i][j]; };
  // Each segment's world rotation in each solved frame before any fill: where a frame
  // observes a joint it observes the joint's parents too, so these are measured there.
  std::vector<std::vector<Eigen::Matrix3d>> world(count);
  for (int i = 0; i < count; ++i) {
    if (solved[i].flagged) continue;
    for (const auto& f : ComputeWorldFrames(s, solved[i].pose)) world[i].push_back(f.R);
  }
  // The segment's rotation under its parent (rest rotation and motion).
  auto local = [&](int i, int j) -> Eigen::Matrix3d {
    return world[i][s.joints[j].parent].transpose() * world[i][j];
  };
  auto log = [](const Eigen::Matrix3d& R) {
    const Eigen::AngleAxisd a(R);
    return Eigen::Vector3d(a.angle() * a.axis());
  };
  // A joint is filled in whichever of the two its observed motion is smoother in: the summed
  // squared change of angular velocity between consecutive frames that observe it.
  std::vector<char> fill_in_world(nj, 1);
  for (int j = 1; j < nj; ++j) {
    double rough_world = 0, rough_local = 0;
    for (int i = 1; i + 1 < count; ++i) {
      if (!observed(i - 1, j) || !observed(i, j) || !observed(i + 1, j)) continue;
      if (solved[i + 1].frame - solved[i].frame != 1 || solved[i].frame - solved[i - 1].frame != 1)
        continue;
      auto change = [&](const Eigen::Matrix3d& a, const Eigen::Matrix3d& b,
                        const Eigen::Matrix3d& c) {
        return (log(b.transpose() * c) - log(a.transpose() * b)).squaredNorm();
      };
      rough_world += change(world[i - 1][j], world[i][j], world[i + 1][j]);
      rough_local += change(local(i - 1, j), local(i, j), local(i + 1, j));
    }
    fill_in_world[j] = rough_world <= rough_local;
  }
  auto t = [&](int k) { return static_cast<double>(solved[k].frame); };
  for (int i = 0; i < count; ++i) {
    if (solved[i].flagged) continue;
    Eigen::VectorXd& q = (*results)[i].pose;
    // The world rotations of q as it is filled: a filled joint's subtree is unobserved too, so
    // it is filled after it, parents first.
    std::vector<Eigen::Matrix3d> filled = world[i];
    for (int j = 1; j < nj; ++j) {  // parents first; the root is observed in every solved frame
      if (observed(i, j)) continue;
      int prev = -1, prev2 = -1, next = -1, next2 = -1;
      for (int k = i - 1; k >= 0 && prev2 < 0; --k)
        if (observed(k, j)) (prev < 0 ? prev : prev2) = k;
      for (int k = i + 1; k < count && next2 < 0; ++k)
        if (observed(k, j)) (next < 0 ? next : next2) = k;
      if (prev < 0 && next < 0) continue;  // never observed: nothing to go by
      const Joint& joint = s.joints[j];
      const int o = s.dof_offset(j), n = RotationDofs(joint.type);
      auto set = [&](const Eigen::VectorXd& dofs) {
        q.segment(o, n) = dofs;
        filled[j] = filled[joint.parent] * (joint.rest_rotation.toRotationMatrix() *
                                            JointMotion<double>(joint, dofs.data()));
      };
      if (prev < 0 || next < 0) {  // one side only: the nearest observed frame's DOFs
        set(solved[prev >= 0 ? prev : next].pose.segment(o, n));
        continue;
      }
      const double h = t(next) - t(prev), u = (t(i) - t(prev)) / h;
      // A joint that sits on a limit in either frame was stopped there, its velocity cut: no
      // tangent through that frame means anything, so the fill is linear. "On" is within
      // 1e-3 rad (0.06°): the minimal-motion term holds a joint that the markers put on its
      // limit some 1e-5 rad off it.
      auto on_limit = [&](int k) {
        const auto& L = joint.limits;
        for (int d = 0; d < n && d < static_cast<int>(L.size()); ++d) {
          const double x = solved[k].pose[o + d];
          if (std::abs(x - L[d].lower) < 1e-3 || std::abs(x - L[d].upper) < 1e-3) return true;
        }
        return false;
      };
      const bool cubic = prev2 >= 0 && next2 >= 0 && !on_limit(prev) && !on_limit(next);
      // A cubic Hermite from x(prev) to x(next) with Catmull-Rom tangents where there are
      // observed frames beyond, else linear.
      auto hermite = [&](auto x) {
        using V = decltype(x(prev));
        if (!cubic) return V((1 - u) * x(prev) + u * x(next));
        const V m0 = (x(next) - x(prev2)) / (t(next) - t(prev2)) * h;
        const V m1 = (x(next2) - x(prev)) / (t(next2) - t(prev)) * h;
        const double u2 = u * u, u3 = u2 * u;
        return V((2 * u3 - 3 * u2 + 1) * x(prev) + (u3 - 2 * u2 + u) * m0 +
                 (-2 * u3 + 3 * u2) * x(next) + (u3 - u2) * m1);
      };
      const Eigen::VectorXd angles =
          hermite([&](int k) { return Eigen::VectorXd(solved[k].pose.segment(o, n)); });
      if (!fill_in_world[j]) {  // the joint's own DOFs
        set(angles);
        continue;
      }
      // The segment's world rotation, interpolated in the tangent space at the previous
      // observed frame's; then the joint's DOFs that turn the segment there under its parent
      // as this frame has it (itself filled, if it was unobserved). The DOFs interpolated
      // pick the Euler branch.
      const Eigen::Matrix3d& W0 = world[prev][j];
      const Eigen::Vector3d v =
          hermite([&](int k) { return Eigen::Vector3d(log(W0.transpose() * world[k][j])); });
      Eigen::Matrix3d W = W0;
      if (v.norm() > 0) W = W0 * Eigen::AngleAxisd(v.norm(), v.normalized()).toRotationMatrix();
      const Eigen::Matrix3d M =
          joint.rest_rotation.toRotationMatrix().transpose() * filled[joint.parent].transpose() * W;
      Eigen::VectorXd dofs(n);
      MotionToDofs(joint, M, angles.data(), dofs.data());
      set(dofs);
    }
  }
  for (auto& r : *results)
    if (!r.flagged) ClampToLimits(s, &r.pose);
}

}  // namespace internal

std::vector<FrameResult> SolveSequence(const Skeleton& s, PoseSolver& solver,
                                       const std::vector<FrameObservations>& frames,
                                       IkSummary* summary) {
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = internal::ThreadCpuSeconds();
  std::vector<FrameResult> results;
  results.reserve(frames.size());
  Eigen::VectorXd last;
  bool have_last = false;
  long iterations = 0;
  int solved = 0;
  Eigen::VectorXd before_last;
  int last_frame = -2, before_last_frame = -2;
  for (size_t i = 0; i < frames.size(); ++i) {
    const auto& f = frames[i];
    // Before the first solved frame there is no previous pose to stay near.
    // Warm start: the last two solved frames' velocity carried on (constant velocity) when
    // they are this frame's two predecessors, else the last solved pose. On the horse take
    // this saved a tenth of the iterations; `previous` stays the last pose.
    Eigen::VectorXd warm = last;
    if (have_last && before_last_frame == last_frame - 1 && last_frame == static_cast<int>(i) - 1)
      warm = 2 * last - before_last;
    FrameResult r = have_last ? solver.Solve(f, warm, last)
                              : solver.Solve(f, InitialPose(s, f), Eigen::VectorXd());
    iterations += r.iterations;
    if (r.flagged && have_last) r.pose = last;  // not the extrapolation: nothing is invented
    if (!r.flagged) {
      before_last = last;
      before_last_frame = last_frame;
      last = r.pose;
      last_frame = static_cast<int>(i);
      have_last = true;
      ++solved;
    }
    results.push_back(std::move(r));
  }
  // The first solved frame started from InitialPose, the rest pose placed by a rigid fit, with
  // no neighbour to stay near: a limb that only rays placed there could settle in a wrong
  // minimum (with 30 % of the standard horse take's detections dropped, a hind fetlock came
  // out 20° off in frame 0, its neighbours within 1°). It is solved again as every other
  // frame is, from the next solved frame's pose and near it.
  int first = -1, second = -1;
  for (size_t i = 0; i < results.size() && second < 0; ++i)
    if (!results[i].flagged) (first < 0 ? first : second) = static_cast<int>(i);
  if (second >= 0) {
    FrameResult r = solver.Solve(frames[first], results[second].pose, results[second].pose);
    iterations += r.iterations;
    if (!r.flagged) {
      r.iterations += results[first].iterations;
      results[first] = std::move(r);
    }
  }
  FillUnobservedJoints(s, frames, &results);
  if (summary) {
    summary->frames = static_cast<int>(frames.size());
    summary->solved = solved;
    summary->flagged = summary->frames - solved;
    summary->total_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    summary->cpu_seconds = internal::ThreadCpuSeconds() - cpu0;
    summary->mean_iterations =
        frames.empty() ? 0.0 : static_cast<double>(iterations) / frames.size();
    summary->solver = solver.Name();
  }
  return results;
}

}  // namespace muybridge::ik
