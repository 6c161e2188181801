// The Ceres IK solver: one ceres::Problem per solver, built once — parameter blocks, bounds,
// manifolds, minimal-motion and limit terms — and per frame only the marker residual blocks
// of tags whose observed corners changed are replaced (the others get new observations).
#include <ceres/rotation.h>

#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <utility>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/solver.h"
#include "solver_internal.h"

namespace muybridge::ik {
namespace internal {

// ---------------------------------------------------------------------------------------
// Marker residual, analytic Jacobians.

MarkerCost::MarkerCost(std::vector<ChainLink> chain, std::vector<Eigen::Vector3d> corners,
                       bool compress)
    : chain_(std::move(chain)), corners_(std::move(corners)) {
  if (compress && corners_.size() == 4) {
    Eigen::Matrix4d A;
    for (int i = 0; i < 4; ++i) A.col(i) << corners_[i], 1.0;
    const Eigen::JacobiSVD<Eigen::Matrix4d> svd(A, Eigen::ComputeFullV);
    const Eigen::Vector4d sv = svd.singularValues();
    // Rank 3 (coplanar corners spanning their plane): compress.
    compressed_ = sv[2] > 1e-6 * sv[0] && sv[3] <= 1e-12 * sv[0];
    if (compressed_) null_ = svd.matrixV().col(3);
  }
  const size_t rows = compressed_ ? 3 : corners_.size();
  set_num_residuals(static_cast<int>(3 * rows));
  auto* sizes = mutable_parameter_block_sizes();
  sizes->push_back(3);
  for (const auto& l : chain_) sizes->push_back(ParameterBlockSize(l.type));
  points_ = corners_;
  points_.resize(rows);
  homog_.assign(rows, 1.0);
  observed_.assign(rows, Eigen::Vector3d::Zero());
  sqrt_weights_.assign(rows, 1.0);
}

void MarkerCost::SetObservations(const std::vector<Eigen::Vector3d>& x,
                                 const std::vector<double>& w) {
  if (!compressed_) {
    for (size_t c = 0; c < corners_.size(); ++c) {
      observed_[c] = x[c];
      sqrt_weights_[c] = std::sqrt(w[c]);
    }
    return;
  }
  // The null vector of A·D is D⁻¹·null_; a Householder reflection taking it to ±e₃ has its
  // complement V in its first three columns.
  Eigen::Vector4d sw, v;
  for (int i = 0; i < 4; ++i) {
    sw[i] = std::sqrt(w[i]);
    v[i] = null_[i] / sw[i];
  }
  v.normalize();
  Eigen::Vector4d u = v;
  u[3] += v[3] >= 0 ? 1.0 : -1.0;
  const Eigen::Matrix4d H =
      Eigen::Matrix4d::Identity() - (2 / u.squaredNorm()) * (u * u.transpose());
  Eigen::Vector3d e = Eigen::Vector3d::Zero();
  for (int i = 0; i < 4; ++i) e += (sw[i] * v[i]) * x[i];
  shift_ = e.squaredNorm();
  for (int j = 0; j < 3; ++j) {
    const Eigen::Vector4d g = sw.cwiseProduct(H.col(j));
    points_[j].setZero();
    observed_[j].setZero();
    for (int i = 0; i < 4; ++i) {
      points_[j] += g[i] * corners_[i];
      observed_[j] += g[i] * x[i];
    }
    homog_[j] = g.sum();
  }
}

void MarkerCost::SetRays(const std::vector<Eigen::Vector3d>& origins,
                         const std::vector<Eigen::Vector3d>& directions,
                         const std::vector<double>& w) {
  if (compressed_) throw Error("ik MarkerCost: rays on a compressed tag");
  ray_projection_.resize(corners_.size());
  for (size_t c = 0; c < corners_.size(); ++c) {
    observed_[c] = origins[c];
    sqrt_weights_[c] = std::sqrt(w[c]);
    const Eigen::Vector3d d = directions[c].normalized();
    ray_projection_[c] = Eigen::Matrix3d::Identity() - d * d.transpose();
  }
}

namespace {
Eigen::Matrix3d Skew(const Eigen::Vector3d& a) {
  Eigen::Matrix3d m;
  m << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  return m;
}

struct ChainScratch {
  std::vector<Eigen::Matrix3d> local, world_R, pre;  // pre: world_from_parent.R · rest
  // A saddle's pre·R_a1(θ1) and R_a2(θ2), for its Jacobian columns (once per evaluation, not
  // per point).
  std::vector<Eigen::Matrix3d> saddle1, saddle2;
  std::vector<Eigen::Vector3d> world_p;
};
}  // namespace

bool MarkerCost::Evaluate(double const* const* p, double* residuals, double** jacobians) const {
  thread_local ChainScratch sc;
  const size_t n = chain_.size();
  sc.local.resize(n);
  sc.world_R.resize(n);
  sc.pre.resize(n);
  sc.world_p.resize(n);
  sc.saddle1.resize(n);
  sc.saddle2.resize(n);
  for (size_t k = 0; k < n; ++k) {
    sc.local[k] = LinkRotation<double>(chain_[k], p[k + 1]);
    if (k == 0) {
      sc.pre[0] = chain_[0].rest;
      sc.world_R[0] = sc.local[0];
      sc.world_p[0] = Eigen::Vector3d(p[0][0], p[0][1], p[0][2]);
    } else {
      sc.pre[k] = sc.world_R[k - 1] * chain_[k].rest;
      sc.world_p[k] = sc.world_R[k - 1] * chain_[k].offset + sc.world_p[k - 1];
      sc.world_R[k] = sc.world_R[k - 1] * sc.local[k];
    }
    if (jacobians && chain_[k].type == JointType::kSaddle) {
      sc.saddle1[k] = sc.pre[k] * AxisRotation<double>(chain_[k].order[0], p[k + 1][0]);
      sc.saddle2[k] = AxisRotation<double>(chain_[k].order[1], p[k + 1][1]);
    }
  }
  const int rows = num_residuals();
  const bool rays = !ray_projection_.empty();
  for (size_t c = 0; c < points_.size(); ++c) {
    const double b = homog_[c];
    const Eigen::Vector3d x = sc.world_R[n - 1] * points_[c] + b * sc.world_p[n - 1];
    if (rays) {  // residual sw·P·(x − o): every Jacobian column below is premultiplied by P
      const Eigen::Vector3d e = ray_projection_[c] * (x - observed_[c]);
      for (int a = 0; a < 3; ++a) residuals[3 * c + a] = sqrt_weights_[c] * e[a];
    } else {
      for (int a = 0; a < 3; ++a)
        residuals[3 * c + a] = sqrt_weights_[c] * (x[a] - observed_[c][a]);
    }
    if (!jacobians) continue;
    const Eigen::Matrix3d swP =
        rays ? Eigen::Matrix3d(sqrt_weights_[c] * ray_projection_[c]) : Eigen::Matrix3d::Zero();
    // sw·(P·v), P the identity for a point.
    auto col = [&](const Eigen::Vector3d& v) -> Eigen::Vector3d {
      return rays ? Eigen::Vector3d(swP * v) : Eigen::Vector3d(sqrt_weights_[c] * v);
    };
    const double sw = sqrt_weights_[c];
    const int row = static_cast<int>(3 * c);
    if (jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>> J(jacobians[0], rows,
                                                                              3);
      J.middleRows<3>(row) = rays ? swP : Eigen::Matrix3d(sw * b * Eigen::Matrix3d::Identity());
    }
    Eigen::Vector3d y = points_[c];  // the point in link k's frame (homogeneous weight b)
    for (size_t kk = n; kk-- > 0;) {
      const ChainLink& l = chain_[kk];
      double* jac = jacobians[kk + 1];
      if (jac) {
        const int bs = ParameterBlockSize(l.type);
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(
            jac, rows, bs);
        if (l.type == JointType::kHinge) {
          J.block<3, 1>(row, 0) = col(sc.world_R[kk] * l.axis.cross(y));
        } else if (l.type == JointType::kSaddle) {
          const Eigen::Vector3d e1 = Eigen::Vector3d::Unit(AxisIndex(l.order[0]));
          const Eigen::Vector3d e2 = Eigen::Vector3d::Unit(AxisIndex(l.order[1]));
          J.block<3, 1>(row, 0) = col(sc.saddle1[kk] * e1.cross(sc.saddle2[kk] * y));
          J.block<3, 1>(row, 1) = col(sc.world_R[kk] * e2.cross(y));
        } else {
          // R(q)·y = y + 2w(v×y) + 2v×(v×y) for q = (v, w), stored x, y, z, w.
          const double* q = p[kk + 1];
          const Eigen::Vector3d v(q[0], q[1], q[2]);
          const double w = q[3];
          const Eigen::Matrix3d Sy = Skew(y);
          Eigen::Matrix<double, 3, 4> D;
          // Skew(v)·Skew(y) = y·vᵀ − (v·y)·I.
          D.leftCols<3>() = -2 * w * Sy - 2 * Skew(v.cross(y)) - 2 * (y * v.transpose());
          D.leftCols<3>().diagonal().array() += 2 * v.dot(y);
          D.col(3) = 2 * v.cross(y);
          J.block<3, 4>(row, 0) = rays ? Eigen::Matrix<double, 3, 4>(swP * sc.pre[kk] * D)
                                       : Eigen::Matrix<double, 3, 4>(sw * (sc.pre[kk] * D));
        }
      }
      if (kk > 0) y = sc.local[kk] * y + b * l.offset;
    }
  }
  return true;
}

ceres::DynamicAutoDiffCostFunction<MarkerResidualFunctor, kAutoDiffStride>* NewAutoDiffMarkerCost(
    std::vector<ChainLink> chain, std::vector<Eigen::Vector3d> corners,
    std::vector<Eigen::Vector3d> observed, std::vector<double> weights,
    MarkerResidualFunctor** functor) {
  auto* f = new MarkerResidualFunctor;
  if (functor) *functor = f;
  f->chain = std::move(chain);
  f->corners = std::move(corners);
  f->observed = std::move(observed);
  for (double w : weights) f->sqrt_weights.push_back(std::sqrt(w));
  auto* cost = new ceres::DynamicAutoDiffCostFunction<MarkerResidualFunctor, kAutoDiffStride>(f);
  cost->AddParameterBlock(3);
  for (const auto& l : f->chain) cost->AddParameterBlock(ParameterBlockSize(l.type));
  cost->SetNumResiduals(static_cast<int>(3 * f->corners.size()));
  return cost;
}

// ---------------------------------------------------------------------------------------
// Minimal motion and limits.

namespace {
struct QuaternionMotion {
  const double* prev;
  double weight;
  const double* scale;  // 1 or 0 (motion term off)
  template <typename T>
  bool operator()(const T* q, T* r) const {
    const double w = weight * (scale ? *scale : 1.0);
    const Eigen::Quaternion<T> qp{T(prev[3]), T(prev[0]), T(prev[1]), T(prev[2])};
    const Eigen::Quaternion<T> d = qp.conjugate() * Eigen::Map<const Eigen::Quaternion<T>>(q);
    const T wxyz[4] = {d.w(), d.x(), d.y(), d.z()};  // Ceres' own order
    T aa[3];
    ceres::QuaternionToAngleAxis(wxyz, aa);  // the shorter way round
    for (int i = 0; i < 3; ++i) r[i] = w * aa[i];
    return true;
  }
};

class LinearMotionCost : public ceres::CostFunction {
 public:
  LinearMotionCost(int n, const double* prev, double weight, const double* scale)
      : n_(n), prev_(prev), weight_(weight), scale_(scale) {
    set_num_residuals(n);
    mutable_parameter_block_sizes()->push_back(n);
  }
  bool Evaluate(double const* const* p, double* r, double** jacobians) const override {
    const double w = weight_ * (scale_ ? *scale_ : 1.0);
    for (int i = 0; i < n_; ++i) r[i] = w * (p[0][i] - prev_[i]);
    if (jacobians && jacobians[0])
      for (int i = 0; i < n_; ++i)
        for (int j = 0; j < n_; ++j) jacobians[0][i * n_ + j] = i == j ? w : 0.0;
    return true;
  }

 private:
  int n_;
  const double* prev_;
  double weight_;
  const double* scale_;
};
}  // namespace

namespace {
struct SwingTwistLimit {
  Eigen::Vector3d axis;
  double swing_limit, twist_limit, weight;
  template <typename T>
  bool operator()(const T* p, T* r) const {
    using std::atan2;
    using std::sqrt;
    Eigen::Quaternion<T> q(p[3], p[0], p[1], p[2]);
    const T n = sqrt(q.squaredNorm());
    q.coeffs() /= n;
    if (q.w() < T(0.0)) q.coeffs() = -q.coeffs();
    r[0] = r[1] = T(0.0);
    const Vec3<T> a = axis.cast<T>();
    const Vec3<T> qa = q * a;
    if (swing_limit >= 0) {
      // swing = atan2(|a × q·a|, a · q·a): no acos at the cone's axis.
      const Vec3<T> c = a.cross(qa);
      const T sn = c.squaredNorm();
      if (sn > T(1e-30)) {
        const T swing = atan2(sqrt(sn), a.dot(qa));
        if (swing > T(swing_limit)) r[0] = weight * (swing - T(swing_limit));
      }
    }
    if (twist_limit >= 0) {
      const T twist = T(2.0) * atan2(q.vec().dot(a), q.w());  // w >= 0: within [-pi, pi]
      if (twist > T(twist_limit)) r[1] = weight * (twist - T(twist_limit));
      if (twist < T(-twist_limit)) r[1] = weight * (twist + T(twist_limit));
    }
    return true;
  }
};

struct QuaternionAcceleration {
  double weight;
  template <typename T>
  static void Log(const Eigen::Quaternion<T>& d, T* aa) {
    const T wxyz[4] = {d.w(), d.x(), d.y(), d.z()};
    ceres::QuaternionToAngleAxis(wxyz, aa);  // the shorter way round
  }
  template <typename T>
  bool operator()(const T* p0, const T* p1, const T* p2, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> q0(p0), q1(p1), q2(p2);
    T a[3], b[3];
    Log<T>(q0.conjugate() * q1, a);
    Log<T>(q1.conjugate() * q2, b);
    for (int i = 0; i < 3; ++i) r[i] = weight * (b[i] - a[i]);
    return true;
  }
};

class LinearAccelerationCost : public ceres::CostFunction {
 public:
  LinearAccelerationCost(int n, double weight) : n_(n), weight_(weight) {
    set_num_residuals(n);
    for (int k = 0; k < 3; ++k) mutable_parameter_block_sizes()->push_back(n);
  }
  bool Evaluate(double const* const* p, double* r, double** jacobians) const override {
    static constexpr double kCoeff[3] = {1.0, -2.0, 1.0};
    for (int i = 0; i < n_; ++i) r[i] = weight_ * (p[0][i] - 2 * p[1][i] + p[2][i]);
    if (!jacobians) return true;
    for (int k = 0; k < 3; ++k)
      if (jacobians[k])
        for (int i = 0; i < n_; ++i)
          for (int j = 0; j < n_; ++j) jacobians[k][i * n_ + j] = i == j ? weight_ * kCoeff[k] : 0;
    return true;
  }

 private:
  int n_;
  double weight_;
};
}  // namespace

ceres::CostFunction* NewSwingTwistLimitCost(const Eigen::Vector3d& bone_axis, double swing_limit,
                                            double twist_limit, double weight) {
  return new ceres::AutoDiffCostFunction<SwingTwistLimit, 2, 4>(
      new SwingTwistLimit{bone_axis.normalized(), swing_limit, twist_limit, weight});
}

ceres::CostFunction* NewLinearAccelerationCost(int n, double weight) {
  return new LinearAccelerationCost(n, weight);
}

ceres::CostFunction* NewQuaternionAccelerationCost(double weight) {
  return new ceres::AutoDiffCostFunction<QuaternionAcceleration, 3, 4, 4, 4>(
      new QuaternionAcceleration{weight});
}

ceres::CostFunction* NewQuaternionMotionCost(const double* q_prev, double weight,
                                             const double* scale) {
  return new ceres::AutoDiffCostFunction<QuaternionMotion, 3, 4>(
      new QuaternionMotion{q_prev, weight, scale});
}

ceres::CostFunction* NewLinearMotionCost(int n, const double* x_prev, double weight,
                                         const double* scale) {
  return new LinearMotionCost(n, x_prev, weight, scale);
}

EulerLimitCost::EulerLimitCost(std::string order, std::vector<DofLimit> limits, const double* hint,
                               double weight)
    : order_(std::move(order)), limits_(std::move(limits)), hint_(hint), weight_(weight) {}

bool EulerLimitCost::Evaluate(double const* const* p, double* r, double** jacobians) const {
  for (int i = 0; i < 3; ++i) r[i] = 0;
  if (jacobians && jacobians[0]) std::fill(jacobians[0], jacobians[0] + 12, 0.0);
  const Eigen::Map<const Eigen::Quaterniond> q(p[0]);
  const Eigen::Vector3d e = EulerPrimary<double>(order_, q.toRotationMatrix());
  if (GimbalDistance(order_, e[1]) < 1e-6) return true;
  int branch = 0;
  Eigen::Vector3d shift;
  const Eigen::Vector3d c = ChooseEulerWithinLimits(
      order_, e, limits_.data(), Eigen::Vector3d(hint_[0], hint_[1], hint_[2]), &branch, &shift);
  double bound[3];
  bool active[3], any = false;
  for (int i = 0; i < 3; ++i) {
    active[i] = c[i] > limits_[i].upper || c[i] < limits_[i].lower;
    bound[i] = c[i] > limits_[i].upper ? limits_[i].upper : limits_[i].lower;
    if (active[i]) r[i] = weight_ * (c[i] - bound[i]);
    any = any || active[i];
  }
  if (!any || !jacobians || !jacobians[0]) return true;
  using J = ceres::Jet<double, 4>;
  Eigen::Quaternion<J> qj;
  for (int i = 0; i < 4; ++i) qj.coeffs()[i] = J(p[0][i], i);
  Eigen::Matrix<J, 3, 1> ej = EulerPrimary<J>(order_, qj.toRotationMatrix());
  if (branch == 1) ej = OtherEulerBranch<J>(order_, ej);
  for (int i = 0; i < 3; ++i) {
    if (!active[i]) continue;
    const J ri = weight_ * (ej[i] + shift[i] - bound[i]);
    for (int k = 0; k < 4; ++k) jacobians[0][4 * i + k] = ri.v[k];
  }
  return true;
}

// ---------------------------------------------------------------------------------------
// The active set of the bounded angles.

void BoundActiveSet::AddBlock(ceres::Problem* problem, double* block, int size,
                              const std::vector<DofLimit>& limits) {
  const int gradient_index = bounded_.empty() ? 0 : bounded_.back().gradient_index + 1;
  const int block_index = static_cast<int>(blocks_.size());
  for (int k = 0; k < size; ++k) {
    problem->SetParameterLowerBound(block, k, limits[k].lower);
    problem->SetParameterUpperBound(block, k, limits[k].upper);
    bounded_.push_back(
        {block, block_index, k, size, gradient_index + k, limits[k].lower, limits[k].upper});
    fixed_.push_back(0);
  }
  blocks_.push_back(block);
  saddle_subset_.emplace_back();
  if (size == 2) {
    saddle_subset_.back()[0] = std::make_unique<ceres::SubsetManifold>(2, std::vector<int>{0});
    saddle_subset_.back()[1] = std::make_unique<ceres::SubsetManifold>(2, std::vector<int>{1});
  }
}

void BoundActiveSet::AddCallback(ceres::Solver::Options* options) {
  if (bounded_.empty()) return;
  options->callbacks.push_back(&bound_hit_);
  options->update_state_every_iteration = true;  // the callback reads the angles
}

ceres::CallbackReturnType BoundActiveSet::BoundHit::operator()(const ceres::IterationSummary& it) {
  if (it.iteration == 0) return ceres::SOLVER_CONTINUE;
  for (size_t i = 0; i < s_->bounded_.size(); ++i)
    if (!s_->fixed_[i] && s_->AtBound(static_cast<int>(i)))
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
  return ceres::SOLVER_CONTINUE;
}

bool BoundActiveSet::AtBound(int i) const {
  const Bounded& b = bounded_[i];
  const double x = b.block[b.k];
  return x <= b.lower || x >= b.upper;
}

void BoundActiveSet::ApplyFixed(ceres::Problem* problem) {
  for (size_t i = 0; i < bounded_.size();) {
    const Bounded& b = bounded_[i];
    const bool f0 = fixed_[i], f1 = b.size == 2 && fixed_[i + 1];
    if (f0 && (b.size == 1 || f1)) {
      problem->SetParameterBlockConstant(b.block);
    } else if (f0 || f1) {
      problem->SetManifold(b.block, saddle_subset_[b.block_index][f0 ? 0 : 1].get());
    }
    i += b.size;
  }
}

void BoundActiveSet::ReleaseFixed(ceres::Problem* problem) {
  for (size_t i = 0; i < bounded_.size(); i += bounded_[i].size) {
    double* block = bounded_[i].block;
    if (problem->IsParameterBlockConstant(block)) problem->SetParameterBlockVariable(block);
    if (bounded_[i].size == 2 && problem->HasManifold(block)) problem->SetManifold(block, nullptr);
  }
}

bool BoundActiveSet::FixFromGradient(ceres::Problem* problem) {
  bool any = false;
  for (size_t i = 0; i < bounded_.size(); ++i) any = any || AtBound(static_cast<int>(i));
  if (!any) {
    bool changed = false;
    for (auto& f : fixed_) changed = changed || f, f = 0;
    return changed;
  }
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = blocks_;
  std::vector<double> g;
  double cost;
  problem->Evaluate(eo, &cost, nullptr, &g, nullptr);
  bool changed = false;
  for (size_t i = 0; i < bounded_.size(); ++i) {
    const Bounded& b = bounded_[i];
    const double x = b.block[b.k], gi = g[b.gradient_index];
    const char f = (x <= b.lower && gi > 0) || (x >= b.upper && gi < 0);
    changed = changed || f != fixed_[i];
    fixed_[i] = f;
  }
  return changed;
}

int BoundActiveSet::Solve(ceres::Problem* problem, const ceres::Solver::Options& options,
                          ceres::Solver::Summary* summary) {
  constexpr int kMaxRounds = 4;
  int iterations = 0;
  std::fill(fixed_.begin(), fixed_.end(), 0);
  if (!bounded_.empty()) FixFromGradient(problem);
  for (int round = 0;; ++round) {
    ApplyFixed(problem);
    ceres::Solve(options, problem, summary);
    iterations += summary->num_successful_steps + summary->num_unsuccessful_steps;
    ReleaseFixed(problem);
    if (round == kMaxRounds) break;
    if (summary->termination_type == ceres::USER_SUCCESS) {  // a free angle reached its bound
      for (size_t i = 0; i < bounded_.size(); ++i)
        fixed_[i] = fixed_[i] || AtBound(static_cast<int>(i));
      continue;
    }
    if (!FixFromGradient(problem)) break;  // the held angles still press on their bounds
  }
  return iterations;
}

// ---------------------------------------------------------------------------------------
// The pose's parameter blocks.

void AddPoseBlocks(const Skeleton& s, const BlockLayout& layout, const std::vector<char>& joints,
                   const std::vector<char>& variable, bool variable_translation,
                   const PoseBlockTerms& terms, double* params, const double* prev,
                   const double* hints, ceres::Problem* problem,
                   std::vector<std::unique_ptr<ceres::Manifold>>* manifolds,
                   BoundActiveSet* bounds) {
  const double w = terms.motion_weight;
  problem->AddParameterBlock(params, 3);
  if (!variable_translation) {
    problem->SetParameterBlockConstant(params);
  } else if (w * terms.translation_motion_scale > 0) {
    problem->AddResidualBlock(
        NewLinearMotionCost(3, prev, w * terms.translation_motion_scale, terms.motion_scale),
        nullptr, params);
  }
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    if (!joints.empty() && !joints[ji]) continue;
    const Joint& j = s.joints[ji];
    double* b = params + layout.offset[ji];
    const double* pb = prev + layout.offset[ji];
    const int bs = ParameterBlockSize(j.type);
    if (IsQuaternionJoint(j.type)) {
      manifolds->push_back(std::make_unique<ceres::EigenQuaternionManifold>());
      problem->AddParameterBlock(b, 4, manifolds->back().get());
    } else {
      problem->AddParameterBlock(b, bs);
    }
    if (!variable[ji]) {
      problem->SetParameterBlockConstant(b);
      continue;
    }
    if (w > 0)
      problem->AddResidualBlock(IsQuaternionJoint(j.type)
                                    ? NewQuaternionMotionCost(pb, w, terms.motion_scale)
                                    : NewLinearMotionCost(bs, pb, w, terms.motion_scale),
                                nullptr, b);
    if (!IsQuaternionJoint(j.type)) {
      bounds->AddBlock(problem, b, bs, j.limits);
      continue;
    }
    bool limited = false;
    for (const auto& l : j.limits) limited = limited || l.upper - l.lower < 2 * M_PI - 1e-9;
    if (limited)
      problem->AddResidualBlock(
          new EulerLimitCost(j.order, j.limits, hints + 3 * ji, kLimitPenaltyWeight), nullptr, b);
    if (j.has_swing_twist_limit())
      problem->AddResidualBlock(
          NewSwingTwistLimitCost(BoneAxis(s, static_cast<int>(ji)), j.swing_limit, j.twist_limit,
                                 kLimitPenaltyWeight),
          nullptr, b);
  }
}

// ---------------------------------------------------------------------------------------
// The solver.

namespace {

// A loss evaluated at the squared norm plus a shift: a compressed tag's residuals lack
// MarkerCost::residual_shift() of the corners' sum of squares, so the tag's loss reads
// rho(|r|² + shift), the value and derivatives of the uncompressed tag's.
class ShiftedLoss : public ceres::LossFunction {
 public:
  explicit ShiftedLoss(ceres::LossFunction* inner) : inner_(inner) {}  // takes ownership
  void Reset(ceres::LossFunction* inner) { inner_.reset(inner); }
  void set_shift(double shift) { shift_ = shift; }
  void Evaluate(double sq_norm, double rho[3]) const override {
    inner_->Evaluate(sq_norm + shift_, rho);
  }

 private:
  std::unique_ptr<ceres::LossFunction> inner_;
  double shift_ = 0;
};

class CeresPoseSolver : public PoseSolver {
 public:
  CeresPoseSolver(const Skeleton& s, const IkOptions& o, bool autodiff, bool compress = true);
  CeresPoseSolver(const CeresPoseSolver&) = delete;  // Ceres holds pointers into it
  CeresPoseSolver& operator=(const CeresPoseSolver&) = delete;
  FrameResult Solve(const FrameObservations& obs, const Eigen::VectorXd& initial,
                    const Eigen::VectorXd& previous) override;
  std::string Name() const override { return "ceres"; }

 private:
  void LoadPose(const Eigen::VectorXd& pose, double* blocks) const;
  Eigen::VectorXd StorePose(const Eigen::VectorXd& hint) const;
  void UpdateMarkerBlocks(const FrameObservations& obs);
  // The rays' blocks, one per (camera, marker), rebuilt every frame (few tags are seen by one
  // camera only).
  void UpdateRayBlocks(const FrameObservations& obs);
  // Every tag's Cauchy loss at scale_m·sqrt(its corners).
  void SetLossScale(double scale_m);

  struct TagBlock {
    ceres::ResidualBlockId id = nullptr;
    MarkerCost* cost = nullptr;                // analytic (owned by the problem)
    MarkerResidualFunctor* functor = nullptr;  // autodiff (owned by its cost function)
    ShiftedLoss* loss = nullptr;               // owned by the problem
    std::vector<int> corners;
  };
  struct Seen {  // one frame's observations of one marker
    std::vector<int> corners;
    std::vector<Eigen::Vector3d> x;
    std::vector<double> w;
  };

  const Skeleton& s_;
  IkOptions opt_;
  bool autodiff_;
  bool compress_;                           // whole tags' residuals compressed (MarkerCost)
  const internal::BlockLayout layout_;      // per joint, into params_ / prev_
  std::vector<double> params_, prev_;       // [root t (3), each joint's block]
  std::vector<double> hints_;               // 3 per joint: previous Euler DOFs
  std::vector<Eigen::Vector3d> bone_axis_;  // per joint (swing-twist limits)
  double motion_on_ = 1;                    // 0: this frame has no previous pose
  std::vector<std::unique_ptr<ceres::Manifold>>
      manifolds_;          // outlive the problem (not owned by it)
  BoundActiveSet bounds_;  // the hinge and saddle angles (outlives the problem too)
  std::unique_ptr<ceres::Problem> problem_;
  std::vector<std::vector<double*>> marker_blocks_;
  std::vector<std::vector<ChainLink>> marker_chain_;
  std::vector<TagBlock> tags_;
  std::vector<TagBlock> ray_tags_;
  std::vector<Seen> seen_;
  ceres::Solver::Options solver_options_;
  ceres::Solver::Options stage_options_;  // the graduated first stages: looser
};

CeresPoseSolver::CeresPoseSolver(const Skeleton& s, const IkOptions& o, bool autodiff,
                                 bool compress)
    : s_(s), opt_(o), autodiff_(autodiff), compress_(compress), layout_(s) {
  std::string err;
  if (!o.IsValid(&err)) throw Error("ik solver: " + err);
  s.Validate("ik solver skeleton '" + s.name + "'");
  params_.assign(layout_.size, 0.0);  // never resized: Ceres holds pointers into it
  prev_.assign(layout_.size, 0.0);
  hints_.assign(3 * s.joints.size(), 0.0);
  for (size_t ji = 0; ji < s.joints.size(); ++ji)
    bone_axis_.push_back(BoneAxis(s, static_cast<int>(ji)));
  for (size_t ji = 0; ji < s.joints.size(); ++ji)
    if (IsQuaternionJoint(s.joints[ji].type))
      params_[layout_.offset[ji] + 3] = prev_[layout_.offset[ji] + 3] = 1;

  ceres::Problem::Options po;
  po.enable_fast_removal = true;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_ = std::make_unique<ceres::Problem>(po);
  PoseBlockTerms terms;
  terms.motion_weight = opt_.motion_weight;
  terms.translation_motion_scale = opt_.translation_motion_scale;
  terms.motion_scale = &motion_on_;
  AddPoseBlocks(s, layout_, {}, std::vector<char>(s.joints.size(), 1), true, terms, params_.data(),
                prev_.data(), hints_.data(), problem_.get(), &manifolds_, &bounds_);
  for (const auto& m : s.markers) {
    std::vector<double*> blocks{params_.data()};
    for (int ji : s.Chain(m.segment)) blocks.push_back(params_.data() + layout_.offset[ji]);
    marker_blocks_.push_back(blocks);
    marker_chain_.push_back(MakeChain(s, m.segment));
  }
  tags_.resize(s.markers.size());
  seen_.resize(s.markers.size());

  // Sparse normal equations (a tag's rows touch only its chain's columns): the same iterates
  // as DENSE_NORMAL_CHOLESKY for 0.82x (human-walk 10 % off, 48 tangent DOFs) and 0.93x
  // (standard horse take) the thread CPU on real takes' markers (ik_bench BM_CeresRealTake),
  // 0.77x and 0.87x on the synthetic whole takes (BM_CeresSequence/human, /horse); the leg's
  // were within noise. (Measured with the projected line search off, as below.)
  solver_options_.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options_.max_num_iterations = opt_.max_iterations;
  solver_options_.num_threads = opt_.num_threads;
  solver_options_.logging_type = ceres::SILENT;
  solver_options_.minimizer_progress_to_stdout = false;
  // A warm-started frame is within a few iterations of its minimum; relative cost changes
  // below 1e-7 move markers by far less than their noise (tolerances of 1e-10 cost a third
  // more iterations for no measurable accuracy).
  solver_options_.function_tolerance = opt_.function_tolerance;
  solver_options_.gradient_tolerance = 1e-12;
  // A step of 1e-5 of the parameters' norm (0.05-0.1 mm or mrad for a subject metres from the
  // origin) is far below the markers' noise; 1e-8 took 3.98 iterations a frame on the horse
  // against 3.1 for the same joint_rmse_deg (0.0724°, ik_bench).
  solver_options_.parameter_tolerance = 1e-5;
  // Bounds make Ceres follow every step by a projected line search (a Jacobian evaluation
  // per trial: 2× the evaluations for nothing here); the steps are still projected onto the
  // bounds, and the active set (bounds_) holds the DOFs that reach one. (Jacobi scaling
  // stays on: off saved 5 % of the CPU but moved the human take's joint_angle_rmse_deg from
  // 4.109° to 4.123°.)
  solver_options_.max_num_line_search_step_size_iterations = 0;
  bounds_.AddCallback(&solver_options_);
  stage_options_ = solver_options_;
  stage_options_.max_num_iterations = std::min(opt_.max_iterations, 30);
  stage_options_.function_tolerance = 1e-5;
  stage_options_.parameter_tolerance = 1e-6;
}

void CeresPoseSolver::LoadPose(const Eigen::VectorXd& pose, double* blocks) const {
  internal::PoseToBlocks(s_, layout_, pose, blocks);
}

Eigen::VectorXd CeresPoseSolver::StorePose(const Eigen::VectorXd& hint) const {
  Eigen::VectorXd pose(s_.num_dofs());
  for (int i = 0; i < 3; ++i) pose[i] = params_[i];
  for (size_t ji = 0; ji < s_.joints.size(); ++ji) {
    const Joint& j = s_.joints[ji];
    const int o = s_.dof_offset(static_cast<int>(ji));
    const double* b = params_.data() + layout_.offset[ji];
    if (IsQuaternionJoint(j.type)) {
      const Eigen::Matrix3d M =
          Eigen::Map<const Eigen::Quaterniond>(b).normalized().toRotationMatrix();
      pose.segment<3>(o) = SocketDofsWithinLimits(j, bone_axis_[ji], M, hint.data() + o);
    } else {
      for (int k = 0; k < RotationDofs(j.type); ++k)
        pose[o + k] = std::clamp(b[k], j.limits[k].lower, j.limits[k].upper);
    }
  }
  return pose;
}

void CeresPoseSolver::UpdateMarkerBlocks(const FrameObservations& obs) {
  for (auto& v : seen_) {
    v.corners.clear();
    v.x.clear();
    v.w.clear();
  }
  for (const auto& o : obs.markers) {
    if (!Usable(s_, o)) continue;
    Seen& v = seen_[o.marker];
    v.corners.push_back(o.corner);
    v.x.push_back(o.x_in_world);
    v.w.push_back(o.weight);
  }
  for (size_t m = 0; m < s_.markers.size(); ++m) {
    TagBlock& t = tags_[m];
    const Seen& v = seen_[m];
    if (t.id && t.corners == v.corners) {
      if (t.cost) {
        t.cost->SetObservations(v.x, v.w);
        t.loss->set_shift(t.cost->residual_shift());
      }
      if (t.functor) {
        t.functor->observed = v.x;
        for (size_t c = 0; c < v.w.size(); ++c) t.functor->sqrt_weights[c] = std::sqrt(v.w[c]);
      }
      continue;
    }
    if (t.id) {
      problem_->RemoveResidualBlock(t.id);
      t = TagBlock{};
    }
    if (v.corners.empty()) continue;
    std::vector<Eigen::Vector3d> corners;
    for (int c : v.corners) corners.push_back(s_.markers[m].CornerInSegment(c));
    ceres::CostFunction* cost;
    if (autodiff_) {
      cost = NewAutoDiffMarkerCost(marker_chain_[m], corners, v.x, v.w, &t.functor);
    } else {
      // A whole tag's 12 residuals compressed to 9 (MarkerCost): the same iterates for
      // 0.82× (horse) and 0.79× (human) the CPU of ik_bench's whole takes
      // (BM_CeresSequenceUncompressed).
      t.cost = new MarkerCost(marker_chain_[m], corners, compress_);
      t.cost->SetObservations(v.x, v.w);
      cost = t.cost;
    }
    // A whole tag displaced by d costs like one corner displaced by d (solver.h).
    t.loss = new ShiftedLoss(new ceres::CauchyLoss(opt_.robust_scale_m *
                                                   std::sqrt(static_cast<double>(corners.size()))));
    if (t.cost) t.loss->set_shift(t.cost->residual_shift());
    t.id = problem_->AddResidualBlock(cost, t.loss, marker_blocks_[m]);
    t.corners = v.corners;
  }
}

void CeresPoseSolver::UpdateRayBlocks(const FrameObservations& obs) {
  for (const TagBlock& t : ray_tags_) problem_->RemoveResidualBlock(t.id);
  ray_tags_.clear();
  for (const auto& [key, rays] : RaysByCameraAndTag(s_, obs)) {
    const int m = key.second;
    std::vector<Eigen::Vector3d> corners, origins, directions;
    std::vector<double> w;
    for (const RayObservation* r : rays) {
      corners.push_back(s_.markers[m].CornerInSegment(r->corner));
      origins.push_back(r->origin_in_world);
      directions.push_back(r->direction_in_world);
      w.push_back(r->weight);
    }
    TagBlock t;
    t.cost = new MarkerCost(marker_chain_[m], corners);
    t.cost->SetRays(origins, directions, w);
    t.corners.assign(rays.size(), 0);
    t.loss = new ShiftedLoss(
        new ceres::CauchyLoss(opt_.robust_scale_m * std::sqrt(static_cast<double>(rays.size()))));
    t.id = problem_->AddResidualBlock(t.cost, t.loss, marker_blocks_[m]);
    t.cost = nullptr;  // not reused across frames
    ray_tags_.push_back(t);
  }
}

void CeresPoseSolver::SetLossScale(double scale_m) {
  for (auto* v : {&tags_, &ray_tags_})
    for (TagBlock& t : *v)
      if (t.loss)
        t.loss->Reset(
            new ceres::CauchyLoss(scale_m * std::sqrt(static_cast<double>(t.corners.size()))));
}

FrameResult CeresPoseSolver::Solve(const FrameObservations& obs, const Eigen::VectorXd& initial,
                                   const Eigen::VectorXd& previous) {
  const int n = s_.num_dofs();
  if (initial.size() != n || (previous.size() != n && previous.size() != 0))
    throw Error("ik solver: a warm-start pose has " + std::to_string(initial.size()) + "/" +
                std::to_string(previous.size()) + " values, the skeleton has " + std::to_string(n) +
                " DOFs");
  FrameResult r;
  r.frame = obs.frame;
  const double outlier_m = 3 * opt_.flag_rms_m;
  const int markers = DistinctMarkers(s_, obs);
  if (markers < opt_.min_markers)
    return TooFewMarkers(s_, obs, initial, markers, opt_.min_markers, outlier_m);
  const Eigen::VectorXd& hint = previous.size() == n ? previous : initial;
  motion_on_ = previous.size() == n ? 1.0 : 0.0;
  LoadPose(initial, params_.data());
  LoadPose(hint, prev_.data());
  for (size_t ji = 0; ji < s_.joints.size(); ++ji)
    if (IsQuaternionJoint(s_.joints[ji].type))
      for (int k = 0; k < 3; ++k)
        hints_[3 * ji + k] = hint[s_.dof_offset(static_cast<int>(ji)) + k];
  UpdateMarkerBlocks(obs);
  // Far from the observations every residual sits in the Cauchy loss's flat tail, where
  // Levenberg-Marquardt crawls and falls into poor minima: then first solve, loosely, with
  // the scale halving from half the warm start's median corner distance (a whole wrong tag
  // does not move the median) down to 2·robust_scale_m, then at robust_scale_m.
  const double median = MedianDistance(s_, initial, obs);
  // The rays join once the markers have placed the pose: a ray leaves its depth free, so
  // fitted from far away (a subject entering the views, the first frame) single views can
  // pull a limb into a wrong pose that fits them. A warm start whose median corner is within
  // robust_scale_m is placed already, and is solved once with its rays (one solve instead of
  // two: 0.6x the iterations of the human-walk take's hybrid solve).
  const bool with_rays = !obs.rays.empty();
  const bool rays_first = with_rays && median <= opt_.robust_scale_m;
  UpdateRayBlocks(rays_first ? obs : FrameObservations{});
  ceres::Solver::Summary summary;
  r.iterations = 0;
  if (median > 3 * opt_.robust_scale_m) {
    for (double scale = median / 2; scale > 2 * opt_.robust_scale_m; scale /= 2) {
      SetLossScale(scale);
      r.iterations += bounds_.Solve(problem_.get(), stage_options_, &summary);
    }
    SetLossScale(opt_.robust_scale_m);
  }
  r.iterations += bounds_.Solve(problem_.get(), solver_options_, &summary);
  if (with_rays && !rays_first) {
    UpdateRayBlocks(obs);
    r.iterations += bounds_.Solve(problem_.get(), solver_options_, &summary);
  }
  r.cost = summary.final_cost;
  r.pose = StorePose(hint);
  const ResidualStats st = ComputeResidualStats(s_, r.pose, obs, outlier_m);
  r.rms_m = st.rms_m;
  r.max_m = st.max_m;
  r.outliers = st.outliers;
  if (summary.termination_type == ceres::NO_CONVERGENCE) {
    r.flag_reason = "no convergence in " + std::to_string(r.iterations) + " iterations";
  } else if (summary.termination_type != ceres::CONVERGENCE &&
             summary.termination_type != ceres::USER_SUCCESS) {
    r.flag_reason = "solver failed: " + summary.message;
  } else {
    r.flag_reason = FlagReason(st, opt_.min_markers, opt_.flag_rms_m);
  }
  if (!r.flag_reason.empty()) {
    r.flagged = true;
    r.pose = initial;
  }
  return r;
}

}  // namespace

std::unique_ptr<PoseSolver> MakeCeresSolverWithAutoDiff(const Skeleton& s,
                                                        const IkOptions& options) {
  return std::make_unique<CeresPoseSolver>(s, options, true);
}

std::unique_ptr<PoseSolver> MakeCeresSolverUncompressed(const Skeleton& s,
                                                        const IkOptions& options) {
  return std::make_unique<CeresPoseSolver>(s, options, false, false);
}

}  // namespace internal

std::unique_ptr<PoseSolver> MakeCeresSolver(const Skeleton& s, const IkOptions& options) {
  return std::make_unique<internal::CeresPoseSolver>(s, options, false);
}

}  // namespace muybridge::ik
