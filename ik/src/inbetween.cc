// In-betweening (inbetween.h): the keyframe file, the natural cubic spline and the per-frame
// minimal-motion IK on the chains root→effector, built from the per-frame solver's parts
// (solver_internal.h: the block layout, pose<->block conversion, the analytic marker cost
// for the effector point, the motion and limit costs).
#include "muybridge/ik/inbetween.h"

#include <ceres/ceres.h>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "solver_internal.h"

namespace muybridge::ik {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
constexpr char kSchema[] = "muybridge.keys/1";
constexpr int kMaxFrames = 1000000;  // a keyframe file spanning more is surely a mistake

std::string Num(double v) { return FormatDouble(v, 6); }

std::string Vec(const Eigen::Vector3d& v) {
  return "[" + Num(v.x()) + ", " + Num(v.y()) + ", " + Num(v.z()) + "]";
}
}  // namespace

// ---------------------------------------------------------------------------------------
// Keyframes.

std::string Keyframes::EffectorLabel(int e) const {
  const Effector& f = effectors[e];
  if (f.point_in_link.isZero(0)) return f.joint;
  return f.joint + "+" + Vec(f.point_in_link);
}

void Keyframes::Validate(const Skeleton& s, const std::string& where) const {
  auto fail = [&](const std::string& m) { throw Error(where + ": " + m); };
  if (!(std::isfinite(fps) && fps > 0))
    fail("fps must be a positive number (got " + Num(fps) + ")");
  if (initial_pose.size() != s.num_dofs())
    fail("the initial pose has " + std::to_string(initial_pose.size()) + " values, the subject " +
         std::to_string(s.num_dofs()) + " DOFs");
  if (!initial_pose.allFinite()) fail("the initial pose is not finite");
  if (effectors.empty()) fail("no effectors");
  double t_last = 0;
  for (size_t e = 0; e < effectors.size(); ++e) {
    const Effector& f = effectors[e];
    const std::string at = "effectors[" + std::to_string(e) + "] (" + f.joint + "): ";
    if (f.joint_index < 0 || f.joint_index >= static_cast<int>(s.joints.size()) ||
        s.joints[f.joint_index].name != f.joint)
      fail(at + "unknown joint '" + f.joint + "'");
    if (!f.point_in_link.allFinite()) fail(at + "point is not finite");
    if (f.keys.size() < 2)
      fail(at + "needs at least 2 keys for a path (has " + std::to_string(f.keys.size()) + ")");
    for (size_t k = 0; k < f.keys.size(); ++k) {
      const EffectorKey& key = f.keys[k];
      const std::string ak = at + "keys[" + std::to_string(k) + "]: ";
      if (!std::isfinite(key.t) || key.t < 0)
        fail(ak + "time must be a number >= 0 (got " + Num(key.t) + ")");
      if (!key.position.allFinite()) fail(ak + "position is not finite");
      if (k > 0 && !(key.t > f.keys[k - 1].t))
        fail(ak + "time " + Num(key.t) + " s is not after the previous key's " +
             Num(f.keys[k - 1].t) + " s (times must increase)");
    }
    t_last = std::max(t_last, f.keys.back().t);
  }
  if (t_last * fps > kMaxFrames)
    fail("the keys span " + Num(t_last * fps) + " frames, more than " + std::to_string(kMaxFrames));
}

Eigen::VectorXd RestPose(const Skeleton& s) {
  Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
  if (!s.joints.empty()) q.head<3>() = s.joints[0].offset;
  internal::ClampToLimits(s, &q);
  return q;
}

namespace {

double Number(const json& j, const fs::path& path, const std::string& what) {
  if (!j.is_number()) throw Error(path, what + " must be a number (got " + j.dump() + ")");
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw Error(path, what + " is not a finite number");
  return v;
}

Eigen::Vector3d Vector3(const json& j, const fs::path& path, const std::string& what) {
  if (!j.is_array() || j.size() != 3)
    throw Error(path, what + " must be an array of 3 numbers (got " + j.dump() + ")");
  return {Number(j[0], path, what + "[0]"), Number(j[1], path, what + "[1]"),
          Number(j[2], path, what + "[2]")};
}

}  // namespace

Keyframes ReadKeyframes(const fs::path& path, const Skeleton& s) {
  json j;
  try {
    j = ReadJsonFile(path);
  } catch (const json::exception& e) {  // ReadJsonFile reports syntax errors, not overflows
    throw Error(path, std::string("malformed JSON: ") + e.what());
  }
  if (!j.is_object()) throw Error(path, "a keyframe file must be a JSON object");
  if (!j.contains("schema"))
    throw Error(path, std::string("missing key 'schema' (\"") + kSchema + "\")");
  if (!j["schema"].is_string() || j["schema"].get<std::string>() != kSchema)
    throw Error(path, "schema " + j["schema"].dump() + " is not \"" + kSchema + "\"");
  static const char* kKeys[] = {"schema", "fps", "root", "pose", "effectors"};
  for (const auto& [k, v] : j.items())
    if (std::find_if(std::begin(kKeys), std::end(kKeys), [&](const char* n) { return k == n; }) ==
        std::end(kKeys))
      throw Error(path, "unknown key '" + k + "'");
  Keyframes out;
  if (j.contains("fps")) {
    out.fps = Number(j["fps"], path, "fps");
    if (!(out.fps > 0)) throw Error(path, "fps must be > 0 (got " + Num(out.fps) + ")");
  }
  if (j.contains("root")) {
    const json& r = j["root"];
    if (!r.is_string() || (r.get<std::string>() != "fixed" && r.get<std::string>() != "free"))
      throw Error(path, "root must be \"fixed\" or \"free\" (got " + r.dump() + ")");
    out.root_free = r.get<std::string>() == "free";
  }
  out.initial_pose = RestPose(s);
  if (j.contains("pose")) {
    const json& p = j["pose"];
    if (!p.is_object()) throw Error(path, "pose must be an object {\"<dof>\": value}");
    const auto names = s.DofNames();
    for (const auto& [name, v] : p.items()) {
      const auto it = std::find(names.begin(), names.end(), name);
      if (it == names.end())
        throw Error(path, "pose: unknown DOF '" + name + "' (the subject's: " + names.front() +
                              ", ..., " + names.back() + ")");
      const int d = static_cast<int>(it - names.begin());
      const double value = Number(v, path, "pose." + name);
      out.initial_pose[d] = d < 3 ? value : value * M_PI / 180;
    }
    for (size_t ji = 0; ji < s.joints.size(); ++ji) {
      const Joint& jt = s.joints[ji];
      const int o = s.dof_offset(static_cast<int>(ji));
      for (int k = 0; k < RotationDofs(jt.type); ++k) {
        const double a = out.initial_pose[o + k];
        if (a < jt.limits[k].lower - 1e-12 || a > jt.limits[k].upper + 1e-12)
          throw Error(path, "pose: " + names[o + k] + " = " + Num(a * 180 / M_PI) +
                                " deg is outside its limits [" +
                                Num(jt.limits[k].lower * 180 / M_PI) + ", " +
                                Num(jt.limits[k].upper * 180 / M_PI) + "]");
      }
    }
    internal::ClampToLimits(s, &out.initial_pose);  // swing cones, and the 1e-12 above
  }
  if (!j.contains("effectors") || !j["effectors"].is_array() || j["effectors"].empty())
    throw Error(path, "'effectors' must be a non-empty array");
  for (size_t e = 0; e < j["effectors"].size(); ++e) {
    const json& f = j["effectors"][e];
    const std::string at = "effectors[" + std::to_string(e) + "]";
    if (!f.is_object()) throw Error(path, at + " must be an object");
    for (const auto& [k, v] : f.items())
      if (k != "joint" && k != "point" && k != "keys")
        throw Error(path, at + ": unknown key '" + k + "'");
    Effector eff;
    if (!f.contains("joint") || !f["joint"].is_string())
      throw Error(path, at + ": 'joint' must be a joint name");
    eff.joint = f["joint"].get<std::string>();
    eff.joint_index = s.Find(eff.joint);
    if (eff.joint_index < 0)
      throw Error(path,
                  at + ": unknown joint '" + eff.joint + "' (not in subject '" + s.name + "')");
    const std::string af = at + " (" + eff.joint + ")";
    if (f.contains("point")) eff.point_in_link = Vector3(f["point"], path, af + ": point");
    if (!f.contains("keys") || !f["keys"].is_array())
      throw Error(path, af + ": 'keys' must be an array of {\"t\": s, \"position\": [x, y, z]}");
    for (size_t k = 0; k < f["keys"].size(); ++k) {
      const json& key = f["keys"][k];
      const std::string ak = af + ": keys[" + std::to_string(k) + "]";
      if (!key.is_object() || !key.contains("t") || !key.contains("position"))
        throw Error(path, ak + " must be {\"t\": seconds, \"position\": [x, y, z]}");
      EffectorKey ek;
      ek.t = Number(key["t"], path, ak + ".t");
      ek.position = Vector3(key["position"], path, ak + ".position");
      eff.keys.push_back(ek);
    }
    out.effectors.push_back(std::move(eff));
  }
  out.Validate(s, path.string());
  return out;
}

// ---------------------------------------------------------------------------------------
// The natural cubic spline.

CubicSplinePath::CubicSplinePath(const std::vector<double>& t,
                                 const std::vector<Eigen::Vector3d>& x)
    : t_(t), x_(x) {
  const int n = static_cast<int>(t.size());
  if (n < 2 || x.size() != t.size()) throw Error("spline: needs at least 2 points, as many times");
  for (int i = 1; i < n; ++i)
    if (!(t[i] > t[i - 1])) throw Error("spline: times must increase");
  m_.assign(n, Eigen::Vector3d::Zero());  // natural ends: zero second derivative
  const int inner = n - 2;
  if (inner == 0) return;
  // Continuity of the first derivative at each inner knot i:
  //   h_{i-1}·M_{i-1} + 2(h_{i-1} + h_i)·M_i + h_i·M_{i+1}
  //     = 6·((x_{i+1} − x_i)/h_i − (x_i − x_{i-1})/h_{i-1}),
  // a symmetric positive definite tridiagonal system (sparse LDLᵀ).
  std::vector<Eigen::Triplet<double>> a;
  Eigen::MatrixXd b(inner, 3);
  for (int i = 1; i <= inner; ++i) {
    const double h0 = t[i] - t[i - 1], h1 = t[i + 1] - t[i];
    a.emplace_back(i - 1, i - 1, 2 * (h0 + h1));
    if (i > 1) a.emplace_back(i - 1, i - 2, h0);
    if (i < inner) a.emplace_back(i - 1, i, h1);
    b.row(i - 1) = (6 * ((x[i + 1] - x[i]) / h1 - (x[i] - x[i - 1]) / h0)).transpose();
  }
  Eigen::SparseMatrix<double> A(inner, inner);
  A.setFromTriplets(a.begin(), a.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(A);
  if (ldlt.info() != Eigen::Success) throw Error("spline: the knot system is singular");
  const Eigen::MatrixXd m = ldlt.solve(b);
  for (int i = 1; i <= inner; ++i) m_[i] = m.row(i - 1).transpose();
}

CubicSplinePath::CubicSplinePath(const std::vector<EffectorKey>& keys) {
  std::vector<double> t;
  std::vector<Eigen::Vector3d> x;
  for (const auto& k : keys) {
    t.push_back(k.t);
    x.push_back(k.position);
  }
  *this = CubicSplinePath(t, x);
}

Eigen::Vector3d CubicSplinePath::Evaluate(double t, int derivative) const {
  if (t_.empty()) throw Error("spline: evaluated before it was built");
  if (t <= t_.front() || t >= t_.back()) {
    if (derivative != 0) return Eigen::Vector3d::Zero();
    return t <= t_.front() ? x_.front() : x_.back();
  }
  const size_t i = std::upper_bound(t_.begin(), t_.end(), t) - t_.begin() - 1;
  const double h = t_[i + 1] - t_[i], a = t_[i + 1] - t, b = t - t_[i];
  const Eigen::Vector3d &m0 = m_[i], &m1 = m_[i + 1];
  const Eigen::Vector3d c0 = x_[i] / h - m0 * h / 6, c1 = x_[i + 1] / h - m1 * h / 6;
  switch (derivative) {
    case 0:
      return m0 * (a * a * a) / (6 * h) + m1 * (b * b * b) / (6 * h) + c0 * a + c1 * b;
    case 1:
      return -m0 * (a * a) / (2 * h) + m1 * (b * b) / (2 * h) - c0 + c1;
    case 2:
      return m0 * a / h + m1 * b / h;
    default:
      return Eigen::Vector3d::Zero();
  }
}

// ---------------------------------------------------------------------------------------
// The solver.

bool InbetweenOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = "InbetweenOptions: " + m;
    return false;
  };
  if (!(motion_weight > 0 && std::isfinite(motion_weight)))
    return fail("motion_weight must be > 0");
  if (!(translation_motion_scale > 0 && std::isfinite(translation_motion_scale)))
    return fail("translation_motion_scale must be > 0");
  if (!(reach_tolerance_m > 0 && std::isfinite(reach_tolerance_m)))
    return fail("reach_tolerance_m must be > 0");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (refine_rounds < 0) return fail("refine_rounds must be >= 0");
  if (!(refine_above_m >= 0)) return fail("refine_above_m must be >= 0");
  return true;
}

std::string InbetweenResult::BriefReport() const {
  std::ostringstream o;
  const int n = static_cast<int>(frames.size());
  o << "inbetween: " << n << " frames at " << FormatDouble(motion.fps, 6) << " fps, max error "
    << FormatDouble(1000 * max_reachable_error_m, 3) << " mm where reachable, "
    << unreachable.size() << " unreachable interval(s), " << FormatDouble(mean_iterations, 3)
    << " iterations/frame, " << FormatDouble(n ? 1000 * total_seconds / n : 0, 3) << " ms/frame";
  return o.str();
}

namespace {

using internal::BlockLayout;
using internal::IsQuaternionJoint;
using internal::MarkerCost;

class InbetweenSolver {
 public:
  InbetweenSolver(const Skeleton& s, const Keyframes& keys, const InbetweenOptions& o);
  InbetweenSolver(const InbetweenSolver&) = delete;  // Ceres holds pointers into it
  InbetweenSolver& operator=(const InbetweenSolver&) = delete;
  // The pose nearest `previous` (warm start and minimal-motion anchor) that puts each
  // effector on its target; `iterations` receives the Ceres iterations.
  Eigen::VectorXd Solve(const std::vector<Eigen::Vector3d>& targets,
                        const Eigen::VectorXd& previous, int* iterations);
  // Where the effectors are at `pose`.
  std::vector<Eigen::Vector3d> Reached(const Eigen::VectorXd& pose) const;

 private:
  // The active-set solve (bounds_) from the current blocks; returns its iterations.
  int SolveBounded();
  double MaxError(const Eigen::VectorXd& pose, const std::vector<Eigen::Vector3d>& targets) const;

  const Skeleton& s_;
  const Keyframes& keys_;
  InbetweenOptions opt_;
  const BlockLayout layout_;
  std::vector<char> variable_;  // per joint: its block is solved
  bool any_variable_ = false;
  std::vector<double> params_, prev_, hints_;
  std::vector<std::unique_ptr<ceres::Manifold>> manifolds_;
  // The hinge and saddle angles, held on their bounds by an active set (outlives the problem).
  internal::BoundActiveSet bounds_;
  std::unique_ptr<ceres::Problem> problem_;
  std::vector<MarkerCost*> effector_costs_;  // owned by the problem
  ceres::Solver::Options options_;
};

InbetweenSolver::InbetweenSolver(const Skeleton& s, const Keyframes& keys,
                                 const InbetweenOptions& o)
    : s_(s), keys_(keys), opt_(o), layout_(s) {
  variable_.assign(s.joints.size(), 0);
  for (const Effector& e : keys.effectors)
    for (int ji : s.Chain(e.joint_index)) variable_[ji] = ji != 0 || keys.root_free;
  for (char v : variable_) any_variable_ = any_variable_ || v;
  params_.assign(layout_.size, 0.0);  // never resized: Ceres holds pointers into it
  prev_.assign(layout_.size, 0.0);
  hints_.assign(3 * s.joints.size(), 0.0);

  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_ = std::make_unique<ceres::Problem>(po);
  // The root translation and every joint on an effector's chain.
  std::vector<char> on_chain(s.joints.size(), 0);
  for (const Effector& e : keys.effectors)
    for (int ji : s.Chain(e.joint_index)) on_chain[ji] = 1;
  internal::PoseBlockTerms terms;
  terms.motion_weight = opt_.motion_weight;
  terms.translation_motion_scale = opt_.translation_motion_scale;
  internal::AddPoseBlocks(s, layout_, on_chain, variable_, keys.root_free, terms, params_.data(),
                          prev_.data(), hints_.data(), problem_.get(), &manifolds_, &bounds_);
  // One residual block per effector: the analytic marker cost with one "corner", the point.
  for (const Effector& e : keys.effectors) {
    std::vector<double*> blocks{params_.data()};
    for (int ji : s.Chain(e.joint_index)) blocks.push_back(params_.data() + layout_.offset[ji]);
    auto* cost = new MarkerCost(internal::MakeChain(s, e.joint_index), {e.point_in_link});
    effector_costs_.push_back(cost);
    problem_->AddResidualBlock(cost, nullptr, blocks);
  }

  // A few dozen parameters at most per chain set: dense normal equations.
  options_.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  options_.max_num_iterations = opt_.max_iterations;
  options_.num_threads = 1;
  options_.logging_type = ceres::SILENT;
  options_.minimizer_progress_to_stdout = false;
  // Errors of micrometres are costs of 1e-12: tolerances tight enough to get there.
  options_.function_tolerance = 1e-12;
  options_.gradient_tolerance = 1e-16;
  options_.parameter_tolerance = 1e-12;
  bounds_.AddCallback(&options_);
}

int InbetweenSolver::SolveBounded() {
  ceres::Solver::Summary summary;
  return bounds_.Solve(problem_.get(), options_, &summary);
}

std::vector<Eigen::Vector3d> InbetweenSolver::Reached(const Eigen::VectorXd& pose) const {
  std::vector<Frame<double>> frames;
  ForwardKinematics<double>(s_, pose.data(), &frames);
  std::vector<Eigen::Vector3d> out;
  for (const Effector& e : keys_.effectors) out.push_back(frames[e.joint_index] * e.point_in_link);
  return out;
}

double InbetweenSolver::MaxError(const Eigen::VectorXd& pose,
                                 const std::vector<Eigen::Vector3d>& targets) const {
  const auto reached = Reached(pose);
  double m = 0;
  for (size_t e = 0; e < targets.size(); ++e) m = std::max(m, (reached[e] - targets[e]).norm());
  return m;
}

Eigen::VectorXd InbetweenSolver::Solve(const std::vector<Eigen::Vector3d>& targets,
                                       const Eigen::VectorXd& previous, int* iterations) {
  *iterations = 0;
  if (!any_variable_) return previous;
  internal::PoseToBlocks(s_, layout_, previous, params_.data());
  internal::PoseToBlocks(s_, layout_, previous, prev_.data());
  for (size_t ji = 0; ji < s_.joints.size(); ++ji)
    if (IsQuaternionJoint(s_.joints[ji].type))
      for (int k = 0; k < 3; ++k)
        hints_[3 * ji + k] = previous[s_.dof_offset(static_cast<int>(ji)) + k];
  for (size_t e = 0; e < targets.size(); ++e)
    effector_costs_[e]->SetObservations({targets[e]}, {1.0});

  // The solved DOFs from the blocks, every limit held; the other joints exactly as before.
  auto pose_of_blocks = [&]() {
    const Eigen::VectorXd all = internal::BlocksToPose(s_, layout_, params_.data(), previous);
    Eigen::VectorXd q = previous;
    if (keys_.root_free) q.head<3>() = all.head<3>();
    for (size_t ji = 0; ji < s_.joints.size(); ++ji) {
      if (!variable_[ji]) continue;
      const int o = s_.dof_offset(static_cast<int>(ji));
      const int n = RotationDofs(s_.joints[ji].type);
      q.segment(o, n) = all.segment(o, n);
    }
    return q;
  };
  *iterations += SolveBounded();
  Eigen::VectorXd pose = pose_of_blocks();
  double error = MaxError(pose, targets);
  for (int round = 0; round < opt_.refine_rounds && error > opt_.refine_above_m; ++round) {
    std::copy(params_.begin(), params_.end(), prev_.begin());  // the proximal step
    *iterations += SolveBounded();
    const Eigen::VectorXd next = pose_of_blocks();
    const double next_error = MaxError(next, targets);
    if (!(next_error < error)) break;  // the chain is as close as it gets
    pose = next;
    error = next_error;
  }
  return pose;
}

}  // namespace

InbetweenResult Inbetween(const Skeleton& s, const Keyframes& keys,
                          const InbetweenOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw Error("inbetween: " + err);
  s.Validate("inbetween subject '" + s.name + "'");
  keys.Validate(s, "inbetween keys");
  const auto t0 = std::chrono::steady_clock::now();

  std::vector<CubicSplinePath> paths;
  double t_last = 0;
  for (const Effector& e : keys.effectors) {
    paths.emplace_back(e.keys);
    t_last = std::max(t_last, e.keys.back().t);
  }
  const int n = static_cast<int>(std::lround(t_last * keys.fps)) + 1;
  InbetweenSolver solver(s, keys, options);
  InbetweenResult r;
  r.motion.fps = keys.fps;
  Eigen::VectorXd previous = keys.initial_pose;
  long total_iterations = 0;
  const int ne = static_cast<int>(keys.effectors.size());
  std::vector<int> open(ne, -1);  // first frame of the unreachable run in progress
  std::vector<double> run_max(ne, 0.0);
  for (int k = 0; k < n; ++k) {
    InbetweenFrame f;
    f.frame = k;
    f.time = k / keys.fps;
    for (const auto& p : paths) f.target.push_back(p.Evaluate(f.time));
    const Eigen::VectorXd pose = solver.Solve(f.target, previous, &f.iterations);
    total_iterations += f.iterations;
    f.reached = solver.Reached(pose);
    for (int e = 0; e < ne; ++e) {
      const double d = (f.reached[e] - f.target[e]).norm();
      f.error_m.push_back(d);
      r.max_error_m = std::max(r.max_error_m, d);
      if (d <= options.reach_tolerance_m) {
        ++r.reachable_samples;
        r.max_reachable_error_m = std::max(r.max_reachable_error_m, d);
        if (open[e] >= 0) r.unreachable.push_back({e, open[e], k - 1, run_max[e]});
        open[e] = -1;
      } else {
        if (open[e] < 0) open[e] = k, run_max[e] = 0;
        run_max[e] = std::max(run_max[e], d);
      }
    }
    r.motion.frames.push_back(k);
    r.motion.poses.push_back(pose);
    r.frames.push_back(std::move(f));
    previous = pose;
  }
  for (int e = 0; e < ne; ++e)
    if (open[e] >= 0) r.unreachable.push_back({e, open[e], n - 1, run_max[e]});
  std::stable_sort(r.unreachable.begin(), r.unreachable.end(),
                   [](const UnreachableInterval& a, const UnreachableInterval& b) {
                     return a.effector < b.effector;
                   });
  r.total_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.mean_iterations = n ? static_cast<double>(total_iterations) / n : 0;
  return r;
}

void WriteEffectorsCsv(const fs::path& path, const Keyframes& keys, const InbetweenResult& r,
                       double reach_tolerance_m) {
  std::ostringstream out;
  out << "frame,time,effector,joint,target_x,target_y,target_z,reached_x,reached_y,reached_z,"
         "error_mm,reached\n";
  for (const auto& f : r.frames)
    for (size_t e = 0; e < f.target.size(); ++e) {
      out << f.frame << ',' << FormatDouble(f.time, 12) << ',' << e << ','
          << keys.effectors[e].joint;
      for (int a = 0; a < 3; ++a) out << ',' << FormatDouble(f.target[e][a], 12);
      for (int a = 0; a < 3; ++a) out << ',' << FormatDouble(f.reached[e][a], 12);
      out << ',' << FormatDouble(1000 * f.error_m[e], 9) << ','
          << (f.error_m[e] <= reach_tolerance_m ? 1 : 0) << '\n';
    }
  WriteFileAtomic(path, out.str());
}

}  // namespace muybridge::ik
