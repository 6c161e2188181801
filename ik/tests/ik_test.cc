// Tests of the ik module: forward kinematics (by hand and against the lecture notes' matrices),
// Euler conversions, the Ceres cost functions (ceres::GradientChecker), and both IK solvers
// on the notes' leg built in code (leg_fixture.h). Random numbers come from fixed seeds.
#include <ceres/gradient_checker.h>
#include <ceres/manifold.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <random>
#include <thread>

#include "leg_fixture.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/skeleton.h"
#include "muybridge/ik/solver.h"
#include "solver_internal.h"

namespace muybridge::ik {
namespace {

using testing::Deg;
using testing::GaitPoses;
using testing::MakeLeg;
using testing::RandomPose;
using testing::Synthesize;

Joint FreeRoot(const std::string& order = "zxy") {
  Joint j;
  j.name = "root";
  j.type = JointType::kFree;
  j.order = order;
  j.limits.assign(3, DofLimit{});
  return j;
}

Joint Socket(const std::string& name, int parent, const std::string& order,
             Eigen::Vector3d offset) {
  Joint j;
  j.name = name;
  j.parent = parent;
  j.type = JointType::kSocket;
  j.order = order;
  j.offset = offset;
  j.limits.assign(3, DofLimit{});
  return j;
}

Joint Hinge(const std::string& name, int parent, Eigen::Vector3d axis, Eigen::Vector3d offset) {
  Joint j;
  j.name = name;
  j.parent = parent;
  j.type = JointType::kHinge;
  j.axis = axis.normalized();
  j.offset = offset;
  j.limits.assign(1, DofLimit{});
  return j;
}

// Largest difference over the rotational DOFs, and over the translations.
double MaxAngleError(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return (a.tail(a.size() - 3) - b.tail(b.size() - 3)).cwiseAbs().maxCoeff();
}
double MaxTranslationError(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return (a.head<3>() - b.head<3>()).cwiseAbs().maxCoeff();
}
// Largest geodesic angle between the local joint rotations of two poses.
double MaxJointRotationError(const Skeleton& s, const Eigen::VectorXd& a,
                             const Eigen::VectorXd& b) {
  double e = 0;
  for (size_t ji = 0; ji < s.joints.size(); ++ji) {
    const int o = s.dof_offset(static_cast<int>(ji));
    e = std::max(e, RotationAngleBetween(JointMotion<double>(s.joints[ji], a.data() + o),
                                         JointMotion<double>(s.joints[ji], b.data() + o)));
  }
  return e;
}

// ---------------------------------------------------------------------------------------
// Forward kinematics.

TEST(ForwardKinematics, TwoLinkChainByHand) {
  // Root at (1, 2, 3) turned 90° about z; hinge 1 (about z) at the root, hinge 2 one metre
  // along the first link's x. Angles 30° and 60°: the tip (1 m along link 2's x) is at
  // root + Rz(90°)·[(cos 30°, sin 30°, 0) + (cos 90°, sin 90°, 0)].
  Skeleton s;
  s.joints = {FreeRoot("zxy"), Hinge("h1", 0, {0, 0, 1}, {0, 0, 0}),
              Hinge("h2", 1, {0, 0, 1}, {1, 0, 0})};
  Marker tip;
  tip.tag_id = 1;
  tip.segment = 2;
  tip.position = {1, 0, 0};
  tip.size = 0.1;
  s.markers = {tip};
  s.Validate("test");
  Eigen::VectorXd q(s.num_dofs());
  q << 1, 2, 3, Deg(90), 0, 0, Deg(30), Deg(60);
  const auto f = ComputeWorldFrames(s, q);
  const double c30 = std::cos(Deg(30)), s30 = std::sin(Deg(30));
  // Rz(90°) maps (x, y, z) to (-y, x, z).
  EXPECT_TRUE(f[1].p.isApprox(Eigen::Vector3d(1, 2, 3), 1e-12));
  EXPECT_TRUE(f[2].p.isApprox(Eigen::Vector3d(1 - s30, 2 + c30, 3), 1e-12));
  const Eigen::Vector3d tip_world = f[2] * Eigen::Vector3d(1, 0, 0);
  EXPECT_TRUE(tip_world.isApprox(Eigen::Vector3d(1 - s30 - 1, 2 + c30 + 0, 3), 1e-12))
      << tip_world.transpose();
  // Tag corners: corner 0 at (-s/2, -s/2, 0) in the tag frame = tip + link2's (-x, -y)·s/2,
  // link 2 being turned 180° in the world: its x is -X, its y is -Y.
  const auto corners = MarkerCornersInWorld(s, f);
  EXPECT_TRUE(corners[0][0].isApprox(tip_world + Eigen::Vector3d(0.05, 0.05, 0), 1e-12));
  EXPECT_TRUE(corners[0][2].isApprox(tip_world + Eigen::Vector3d(-0.05, -0.05, 0), 1e-12));
}

TEST(ForwardKinematics, RestRotationComesBeforeTheMotion) {
  // parent_from_link = [rest·M | offset]: a rest rotation of 90° about y, then the hinge
  // 90° about the link's own x, sends the link's y to the parent's x.
  Skeleton s;
  s.joints = {FreeRoot(), Hinge("h", 0, {1, 0, 0}, {0, 1, 0})};
  s.joints[1].rest_rotation = Eigen::AngleAxisd(Deg(90), Eigen::Vector3d::UnitY());
  s.Validate("test");
  Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
  q[6] = Deg(90);
  const auto f = ComputeWorldFrames(s, q);
  const Eigen::Matrix3d expected =
      Eigen::AngleAxisd(Deg(90), Eigen::Vector3d::UnitY()).toRotationMatrix() *
      Eigen::AngleAxisd(Deg(90), Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_TRUE(f[1].R.isApprox(expected, 1e-12));
  EXPECT_TRUE((f[1].R * Eigen::Vector3d::UnitY()).isApprox(Eigen::Vector3d::UnitX(), 1e-12));
  EXPECT_TRUE(f[1].p.isApprox(Eigen::Vector3d(0, 1, 0), 1e-12));
}

// ---------------------------------------------------------------------------------------
// The lecture notes' matrices, written as the notes write them (row vectors).

Eigen::Matrix4d NotesRz(double a) {  // the notes' first and third factor
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m(0, 0) = std::cos(a), m(0, 1) = std::sin(a);
  m(1, 0) = -std::sin(a), m(1, 1) = std::cos(a);
  return m;
}
Eigen::Matrix4d NotesRx(double a) {  // the notes' middle factor
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m(1, 1) = std::cos(a), m(1, 2) = std::sin(a);
  m(2, 1) = -std::sin(a), m(2, 2) = std::cos(a);
  return m;
}
// R_E(θ, φ, ψ) = Rz(θ)·Rx(φ)·Rz(ψ) as the notes print it (4×4).
Eigen::Matrix4d NotesEuler(double theta, double phi, double psi) {
  return NotesRz(theta) * NotesRx(phi) * NotesRz(psi);
}
// T_i^{i-1}: rows u^i, v^i, w^i, C^i, with u = [1,0,0]R_E, v = [0,1,0]R_E, w = [0,0,1]R_E
// and C^i the joint's origin in frame i-1.
Eigen::Matrix4d NotesT(const Eigen::Matrix4d& RE, const Eigen::Vector3d& C) {
  const Eigen::Matrix3d R = RE.topLeftCorner<3, 3>();
  const Eigen::RowVector3d u = Eigen::RowVector3d(1, 0, 0) * R, v = Eigen::RowVector3d(0, 1, 0) * R,
                           w = Eigen::RowVector3d(0, 0, 1) * R;
  Eigen::Matrix4d T;
  T << u, 0, v, 0, w, 0, C.transpose(), 1;
  return T;
}

TEST(NotesConformance, ZxzChainMatchesTheNotesRowVectorProduct) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ang(-2.5, 2.5), coord(-0.5, 0.5);
  const double L[4] = {0.3, 0.5, 0.4, 0.25};  // L_0: base offset of joint 1; L_i: link i
  // Our model: a free root at rest (world = the notes' frame 0), then three "zxz" sockets,
  // joint i offset [0, 0, L_{i-1}] in its parent's frame.
  Skeleton s;
  s.joints = {FreeRoot(), Socket("j1", 0, "zxz", {0, 0, L[0]}),
              Socket("j2", 1, "zxz", {0, 0, L[1]}), Socket("j3", 2, "zxz", {0, 0, L[2]})};
  s.Validate("test");
  for (int trial = 0; trial < 20; ++trial) {
    double th[3], ph[3], ps[3];
    for (int i = 0; i < 3; ++i) th[i] = ang(rng), ph[i] = ang(rng), ps[i] = ang(rng);
    // DESIGN.md §2: the notes' (θ, φ, ψ) is R = Rz(ψ)·Rx(φ)·Rz(θ), i.e. our zxz DOFs
    // (z1, x, z2) = (ψ, φ, θ).
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs()), naive = q;
    for (int i = 0; i < 3; ++i) {
      q.segment<3>(6 + 3 * i) = Eigen::Vector3d(ps[i], ph[i], th[i]);
      naive.segment<3>(6 + 3 * i) = Eigen::Vector3d(th[i], ph[i], ps[i]);
    }
    // The notes' chain, T_3^0 = T_3^2·T_2^1·T_1^0 (a row vector p is p·T_3^0 in frame 0).
    Eigen::Matrix4d T[3];
    for (int i = 0; i < 3; ++i)
      T[i] = NotesT(NotesEuler(th[i], ph[i], ps[i]), Eigen::Vector3d(0, 0, L[i]));
    const Eigen::Matrix4d T30 = T[2] * T[1] * T[0];
    const auto f = ComputeWorldFrames(s, q);
    const auto f_naive = ComputeWorldFrames(s, naive);
    double naive_gap = 0;
    for (int k = 0; k < 5; ++k) {
      const Eigen::Vector3d p = k == 0 ? Eigen::Vector3d(0, 0, L[3])
                                       : Eigen::Vector3d(coord(rng), coord(rng), coord(rng));
      const Eigen::RowVector4d notes = Eigen::RowVector4d(p.x(), p.y(), p.z(), 1) * T30;
      const Eigen::Vector3d ours = f[3] * p;
      EXPECT_NEAR((notes.head<3>().transpose() - ours).norm(), 0, 1e-12) << "trial " << trial;
      EXPECT_NEAR(notes[3], 1, 1e-15);
      naive_gap = std::max(naive_gap, (notes.head<3>().transpose() - f_naive[3] * p).norm());
    }
    // Swapping θ and ψ (reading R_E as R) does not reproduce the notes.
    EXPECT_GT(naive_gap, 1e-3) << "trial " << trial;
    for (int i = 0; i < 3; ++i) {
      // Our rotation is the transpose of the notes' R_E...
      const Eigen::Matrix3d RE = NotesEuler(th[i], ph[i], ps[i]).topLeftCorner<3, 3>();
      const double zxz[3] = {ps[i], ph[i], th[i]};
      EXPECT_TRUE(EulerToMatrix<double>("zxz", zxz).isApprox(RE.transpose(), 1e-12));
      // ... and the notes' w^{i+1} = [0, 0, L_i]·R_E is the offset of the next joint in
      // frame i-1: origin of frame i+1 minus origin of frame i, in frame i-1 coordinates.
      if (i < 2) {
        const Eigen::Matrix3d parent_R = f[i].R;  // frame i-1 = link i-1 (the root for i = 0)
        const Eigen::Vector3d offset = parent_R.transpose() * (f[i + 2].p - f[i + 1].p);
        const Eigen::RowVector3d w = Eigen::RowVector3d(0, 0, L[i + 1]) * RE;
        EXPECT_TRUE(offset.isApprox(w.transpose(), 1e-12)) << offset.transpose() << " vs " << w;
      }
    }
    // The notes' inverse: [u v w C] times [[u^T v^T w^T 0]; [-C·u -C·v -C·w 1]] is I.
    const Eigen::Matrix4d Ti = T[1];
    const Eigen::Vector3d u = Ti.block<1, 3>(0, 0).transpose(),
                          v = Ti.block<1, 3>(1, 0).transpose(),
                          w = Ti.block<1, 3>(2, 0).transpose(),
                          C = Ti.block<1, 3>(3, 0).transpose();
    Eigen::Matrix4d inv = Eigen::Matrix4d::Zero();
    inv.block<3, 1>(0, 0) = u, inv.block<3, 1>(0, 1) = v, inv.block<3, 1>(0, 2) = w;
    inv(3, 0) = -C.dot(u), inv(3, 1) = -C.dot(v), inv(3, 2) = -C.dot(w), inv(3, 3) = 1;
    EXPECT_TRUE((Ti * inv).isApprox(Eigen::Matrix4d::Identity(), 1e-12));
  }
}

// ---------------------------------------------------------------------------------------
// Euler angles.

const char* kOrders[] = {"xyz", "xzy", "yxz", "yzx", "zxy", "zyx",
                         "xyx", "xzx", "yxy", "yzy", "zxz", "zyz"};

TEST(Euler, MatrixToEuler3RoundTripsEveryOrder) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const char* order : kOrders) {
    const bool proper = order[0] == order[2];
    for (int t = 0; t < 50; ++t) {
      // Angles on the primary branch, away from gimbal lock.
      Eigen::Vector3d e(3 * u(rng), proper ? 0.2 + 1.3 * (u(rng) + 1) : 1.4 * u(rng), 3 * u(rng));
      const Eigen::Matrix3d R = EulerToMatrix<double>(order, e.data());
      // A hint near the truth gives the truth.
      const Eigen::Vector3d got = MatrixToEuler3(order, R, e + Eigen::Vector3d(0.1, -0.1, 0.1));
      EXPECT_LT((got - e).norm(), 1e-9)
          << order << " " << e.transpose() << " got " << got.transpose();
      // A hint near the other branch gives the other branch; both are the same rotation.
      const Eigen::Vector3d alt = internal::OtherEulerBranch<double>(order, e);
      const Eigen::Vector3d got_alt = MatrixToEuler3(order, R, alt);
      EXPECT_LT((got_alt - alt).norm(), 1e-9) << order;
      EXPECT_TRUE(EulerToMatrix<double>(order, got_alt.data()).isApprox(R, 1e-12));
      // A hint one turn away unwraps each angle by 2π.
      const Eigen::Vector3d turned = e + Eigen::Vector3d(2 * M_PI, -2 * M_PI, 2 * M_PI);
      EXPECT_LT((MatrixToEuler3(order, R, turned) - turned).norm(), 1e-9) << order;
      // The templated primary extraction used by the limit penalty agrees.
      const Eigen::Vector3d prim = internal::EulerPrimary<double>(order, R);
      EXPECT_TRUE(EulerToMatrix<double>(order, prim.data()).isApprox(R, 1e-12)) << order;
      EXPECT_LT((prim - e).norm(), 1e-9) << order;
    }
  }
}

TEST(Euler, GimbalLockKeepsTheHintedFirstAngle) {
  // zxz at the rest pose: only z1 + z2 is defined. The first angle follows the hint.
  const double e[3] = {0.7, 0.0, -0.2};
  const Eigen::Matrix3d R = EulerToMatrix<double>("zxz", e);
  const Eigen::Vector3d got = MatrixToEuler3("zxz", R, Eigen::Vector3d(0.3, 0.01, 0.1));
  EXPECT_NEAR(got[0], 0.3, 1e-12);
  EXPECT_NEAR(got[1], 0.0, 1e-7);
  EXPECT_NEAR(got[2], 0.2, 1e-7);
  EXPECT_TRUE(EulerToMatrix<double>("zxz", got.data()).isApprox(R, 1e-9));
  // Cardan zxy at x = 90°.
  const double c[3] = {0.4, M_PI / 2, 0.3};
  const Eigen::Matrix3d Rc = EulerToMatrix<double>("zxy", c);
  const Eigen::Vector3d gc = MatrixToEuler3("zxy", Rc, Eigen::Vector3d(-0.2, 1.5, 0));
  EXPECT_NEAR(gc[0], -0.2, 1e-12);
  EXPECT_TRUE(EulerToMatrix<double>("zxy", gc.data()).isApprox(Rc, 1e-9));
}

TEST(Euler, MotionToDofsForEveryJointType) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  Joint hinge = Hinge("h", 0, {1, 2, -2}, {0, 0, 0});
  Joint saddle;
  saddle.type = JointType::kSaddle;
  saddle.order = "xz";
  Joint zxz = Socket("s", 0, "zxz", {0, 0, 0});
  Joint zxy = Socket("c", 0, "zxy", {0, 0, 0});
  for (int t = 0; t < 30; ++t) {
    const double a = 3 * u(rng);
    double out[3];
    const double hint_h = a + 2 * M_PI + 0.2;  // one turn away
    MotionToDofs(hinge, JointMotion<double>(hinge, &a), &hint_h, out);
    EXPECT_NEAR(out[0], a + 2 * M_PI, 1e-9);
    const double sd[2] = {3 * u(rng), 1.4 * u(rng)};
    const double hint_s[2] = {sd[0] + 0.1, sd[1] - 0.1};
    MotionToDofs(saddle, JointMotion<double>(saddle, sd), hint_s, out);
    EXPECT_NEAR(out[0], sd[0], 1e-9);
    EXPECT_NEAR(out[1], sd[1], 1e-9);
    for (const Joint* j : {&zxz, &zxy}) {
      const double e[3] = {3 * u(rng), j == &zxz ? 1.5 + 1.4 * u(rng) : 1.4 * u(rng), 3 * u(rng)};
      const double hint[3] = {e[0] + 0.05, e[1] - 0.05, e[2] + 0.05};
      MotionToDofs(*j, JointMotion<double>(*j, e), hint, out);
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(out[i], e[i], 1e-9) << j->order;
    }
  }
}

TEST(Euler, WithinLimitsPrefersTheRepresentationInsideTheLimits) {
  // zxy with z and y limited to ±1: (2.5, 0.3, 2.5) breaks them, its other branch
  // (2.5 - π, π - 0.3, 2.5 - π) does not; the result must be that one.
  Joint j = Socket("s", 0, "zxy", {0, 0, 0});
  j.limits = {{-1.0, 1.0}, {-M_PI, M_PI}, {-1.0, 1.0}};
  const double e[3] = {2.5, 0.3, 2.5};
  const Eigen::Matrix3d M = EulerToMatrix<double>("zxy", e);
  const double hint[3] = {0, 0, 0};
  const Eigen::Vector3d got = internal::EulerDofsWithinLimits(j, M, hint);
  EXPECT_TRUE(EulerToMatrix<double>("zxy", got.data()).isApprox(M, 1e-12)) << got.transpose();
  EXPECT_NEAR(got[1], M_PI - 0.3, 1e-12);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GE(got[i], j.limits[i].lower);
    EXPECT_LE(got[i], j.limits[i].upper);
  }
  // A yaw of 181° with limits ±180° and a hint of 179°: -179°, not 181° clamped.
  Joint root = FreeRoot("yxz");
  const double y[3] = {Deg(181), 0, 0};
  const double hy[3] = {Deg(179), 0, 0};
  const Eigen::Vector3d gy =
      internal::EulerDofsWithinLimits(root, EulerToMatrix<double>("yxz", y), hy);
  EXPECT_NEAR(gy[0], Deg(-179), 1e-12);
}

TEST(Skeleton, DofNames) {
  Skeleton s;
  s.joints = {FreeRoot("zxy"), Socket("hip", 0, "zxz", {0, 0, 0}),
              Hinge("knee", 1, {1, 0, 0}, {0, -1, 0})};
  const std::vector<std::string> expected = {"root.tx", "root.ty",   "root.tz", "root.z",
                                             "root.x",  "root.y",    "hip.z1",  "hip.x",
                                             "hip.z2",  "knee.angle"};
  EXPECT_EQ(s.DofNames(), expected);
  EXPECT_EQ(MakeLeg().num_dofs(), 11);
}

// ---------------------------------------------------------------------------------------
// Cost functions.

// A chain with every joint type: free root → socket → saddle → hinge, a tag on the last.
Skeleton MakeMixedChain() {
  Skeleton s;
  s.joints = {FreeRoot("yxz"), Socket("s", 0, "zxy", {0.1, -0.2, 0.05}), Joint{},
              Hinge("h", 2, {0.3, 1, 0.2}, {0, -0.3, 0.1})};
  Joint& sad = s.joints[2];
  sad.name = "saddle";
  sad.parent = 1;
  sad.type = JointType::kSaddle;
  sad.order = "xz";
  sad.offset = {0.02, -0.4, 0};
  sad.rest_rotation = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 1, 0).normalized());
  sad.limits.assign(2, DofLimit{});
  s.joints[1].rest_rotation = Eigen::AngleAxisd(-0.2, Eigen::Vector3d::UnitZ());
  Marker m;
  m.tag_id = 1;
  m.segment = 3;
  m.position = {0.05, -0.1, 0.03};
  m.rotation = Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY());
  s.markers = {m};
  s.Validate("test");
  return s;
}

// ceres::GradientChecker's own verdict compares entry by entry relatively, which fails on
// structural zeros (1e-17 against 1e-16 of rounding); compare its user and numeric
// Jacobians in the manifolds' tangent spaces relative to each block's size instead.
double GradientCheckError(const ceres::GradientChecker& checker, const double* const* params,
                          ceres::GradientChecker::ProbeResults* results) {
  checker.Probe(params, 1e-6, results);
  EXPECT_TRUE(results->return_value);
  double worst = 0;
  for (size_t b = 0; b < results->local_jacobians.size(); ++b) {
    const auto& user = results->local_jacobians[b];
    const auto& num = results->local_numeric_jacobians[b];
    worst = std::max(worst, (user - num).norm() / std::max(1.0, num.norm()));
  }
  return worst;
}

// The DOF vector of MakeMixedChain's pose in the marker cost's parameter blocks (root
// translation, two quaternion sockets "yxz" and "zxy", a saddle, a hinge).
Eigen::VectorXd MixedChainPose(const Skeleton& s, const double* const* params) {
  Eigen::VectorXd pose(s.num_dofs());
  pose.head<3>() = Eigen::Vector3d(params[0][0], params[0][1], params[0][2]);
  const Eigen::Quaterniond q0(
      Eigen::Vector4d(params[1][0], params[1][1], params[1][2], params[1][3]));
  const Eigen::Quaterniond q1(
      Eigen::Vector4d(params[2][0], params[2][1], params[2][2], params[2][3]));
  pose.segment<3>(3) = MatrixToEuler3("yxz", q0.toRotationMatrix());
  pose.segment<3>(6) = MatrixToEuler3("zxy", q1.toRotationMatrix());
  pose[9] = params[3][0], pose[10] = params[3][1], pose[11] = params[4][0];
  return pose;
}

// Random parameter blocks of MakeMixedChain's marker cost, drawn in a fixed order: root
// translation, two unit quaternions, the saddle's two angles, the hinge's.
struct MixedChainParams {
  double tr[3], sad[2], hin[1];
  Eigen::Quaterniond q0, q1;
  const double* blocks[5] = {tr, q0.coeffs().data(), q1.coeffs().data(), sad, hin};
  MixedChainParams(std::mt19937& rng, std::uniform_real_distribution<double>& u) {
    for (double& x : tr) x = u(rng);
    q0 = Eigen::Quaterniond::UnitRandom();
    q1 = Eigen::Quaterniond::UnitRandom();
    for (double& x : sad) x = u(rng);
    hin[0] = 2 * u(rng);
  }
  MixedChainParams(const MixedChainParams&) = delete;
  MixedChainParams& operator=(const MixedChainParams&) = delete;
};

TEST(CostFunctions, MarkerCostPassesTheGradientChecker) {
  const Skeleton s = MakeMixedChain();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Vector3d> corners;
  for (int k = 0; k < 4; ++k) corners.push_back(s.markers[0].CornerInSegment(k));
  internal::MarkerCost cost(internal::MakeChain(s, 3), corners);
  std::vector<Eigen::Vector3d> observed(4);
  for (auto& x : observed) x = Eigen::Vector3d(u(rng), u(rng), u(rng));
  cost.SetObservations(observed, {1.0, 0.5, 2.0, 1.0});
  ceres::EigenQuaternionManifold quat;
  const std::vector<const ceres::Manifold*> manifolds = {nullptr, &quat, &quat, nullptr, nullptr};
  ceres::NumericDiffOptions nd;
  ceres::GradientChecker checker(&cost, &manifolds, nd);
  for (int t = 0; t < 10; ++t) {
    MixedChainParams draw(rng, u);
    if (t == 0) draw.q0 = draw.q1 = Eigen::Quaterniond::Identity();  // the rest pose
    const double* const* params = draw.blocks;
    ceres::GradientChecker::ProbeResults results;
    EXPECT_LT(GradientCheckError(checker, params, &results), 1e-7) << results.error_log;
    // The residual is the weighted corner error computed by forward kinematics.
    const auto world = MarkerCornersInWorld(s, ComputeWorldFrames(s, MixedChainPose(s, params)));
    EXPECT_LT(
        (results.residuals.segment<3>(3) - std::sqrt(0.5) * (world[0][1] - observed[1])).norm(),
        1e-12);
    // And the analytic Jacobians equal the automatic ones.
    auto* ad = internal::NewAutoDiffMarkerCost(internal::MakeChain(s, 3), corners, observed,
                                               {1.0, 0.5, 2.0, 1.0});
    Eigen::VectorXd r_ad(12);
    std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(5);
    double* jac[5];
    for (int b = 0; b < 5; ++b) {
      J[b].resize(12, cost.parameter_block_sizes()[b]);
      jac[b] = J[b].data();
    }
    ad->Evaluate(params, r_ad.data(), jac);
    EXPECT_LT((r_ad - results.residuals).norm(), 1e-12);
    for (int b = 0; b < 5; ++b)
      EXPECT_LT((J[b] - results.jacobians[b]).norm(), 1e-10) << "block " << b;
    delete ad;
  }
}

TEST(CostFunctions, CompressedMarkerCostKeepsTheCornersSumOfSquaresAndGradient) {
  const Skeleton s = MakeMixedChain();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Vector3d> corners;
  for (int k = 0; k < 4; ++k) corners.push_back(s.markers[0].CornerInSegment(k));
  const std::vector<double> weights = {1.0, 0.5, 2.0, 0.3};
  std::vector<Eigen::Vector3d> observed(4);
  for (auto& x : observed) x = Eigen::Vector3d(u(rng), u(rng), u(rng));
  internal::MarkerCost full(internal::MakeChain(s, 3), corners);
  internal::MarkerCost packed(internal::MakeChain(s, 3), corners, /*compress=*/true);
  full.SetObservations(observed, weights);
  packed.SetObservations(observed, weights);
  ASSERT_TRUE(packed.compressed());
  EXPECT_EQ(packed.num_residuals(), 9);
  EXPECT_GT(packed.residual_shift(), 0);  // random observations are no rigid square
  // Three corners (or rays) are not compressed.
  internal::MarkerCost three(internal::MakeChain(s, 3), {corners[0], corners[1], corners[2]}, true);
  EXPECT_FALSE(three.compressed());
  EXPECT_EQ(three.num_residuals(), 9);

  ceres::EigenQuaternionManifold quat;
  const std::vector<const ceres::Manifold*> manifolds = {nullptr, &quat, &quat, nullptr, nullptr};
  ceres::NumericDiffOptions nd;
  ceres::GradientChecker checker(&packed, &manifolds, nd);
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  // The whole Jacobian (ambient columns of all 5 blocks, 3+4+4+2+1) of a cost at params.
  auto evaluate = [](const internal::MarkerCost& cost, const double* const* params,
                     Eigen::VectorXd* r) {
    const int rows = cost.num_residuals();
    r->resize(rows);
    std::vector<RowMajor> J(5);
    double* jac[5];
    for (int b = 0; b < 5; ++b) {
      J[b].resize(rows, cost.parameter_block_sizes()[b]);
      jac[b] = J[b].data();
    }
    cost.Evaluate(params, r->data(), jac);
    Eigen::MatrixXd all(rows, 14);
    for (int b = 0, c = 0; b < 5; c += static_cast<int>(J[b].cols()), ++b)
      all.middleCols(c, J[b].cols()) = J[b];
    return all;
  };
  for (int t = 0; t < 10; ++t) {
    const MixedChainParams draw(rng, u);
    const double* const* params = draw.blocks;
    ceres::GradientChecker::ProbeResults results;
    EXPECT_LT(GradientCheckError(checker, params, &results), 1e-7) << results.error_log;
    // Same sum of squares (with the shift), gradient and Gauss-Newton matrix as the 12 rows
    // (relative 1e-10: rounding only).
    Eigen::VectorXd rf, rp;
    const Eigen::MatrixXd Jf = evaluate(full, params, &rf), Jp = evaluate(packed, params, &rp);
    EXPECT_NEAR(rp.squaredNorm() + packed.residual_shift(), rf.squaredNorm(),
                1e-10 * rf.squaredNorm());
    EXPECT_LT((Jp.transpose() * rp - Jf.transpose() * rf).norm(),
              1e-10 * (Jf.transpose() * rf).norm());
    EXPECT_LT((Jp.transpose() * Jp - Jf.transpose() * Jf).norm(),
              1e-10 * (Jf.transpose() * Jf).norm());
  }
}

TEST(CostFunctions, RayMarkerCostPassesTheGradientChecker) {
  const Skeleton s = MakeMixedChain();
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Vector3d> corners, origins, dirs;
  for (int k = 0; k < 3; ++k) {
    corners.push_back(s.markers[0].CornerInSegment(k));
    origins.push_back(Eigen::Vector3d(u(rng), u(rng), u(rng)) * 3);
    dirs.push_back(Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized());
  }
  internal::MarkerCost cost(internal::MakeChain(s, 3), corners);
  cost.SetRays(origins, dirs, {1.0, 0.5, 2.0});
  ceres::EigenQuaternionManifold quat;
  const std::vector<const ceres::Manifold*> manifolds = {nullptr, &quat, &quat, nullptr, nullptr};
  ceres::NumericDiffOptions nd;
  ceres::GradientChecker checker(&cost, &manifolds, nd);
  for (int t = 0; t < 10; ++t) {
    const MixedChainParams draw(rng, u);
    const double* const* params = draw.blocks;
    ceres::GradientChecker::ProbeResults results;
    EXPECT_LT(GradientCheckError(checker, params, &results), 1e-7) << results.error_log;
    // The residual is the weighted offset of the corner from its ray, perpendicular to it.
    const auto world = MarkerCornersInWorld(s, ComputeWorldFrames(s, MixedChainPose(s, params)));
    const Eigen::Vector3d v = world[0][1] - origins[1];
    const Eigen::Vector3d perp = v - dirs[1].dot(v) * dirs[1];
    EXPECT_LT((results.residuals.segment<3>(3) - std::sqrt(0.5) * perp).norm(), 1e-12);
    EXPECT_LT(std::abs(results.residuals.segment<3>(3).dot(dirs[1])), 1e-12);
  }
}

TEST(CostFunctions, MotionAndLimitCostsPassTheGradientChecker) {
  std::mt19937 rng(9);
  ceres::EigenQuaternionManifold quat;
  const std::vector<const ceres::Manifold*> manifolds = {&quat};
  // The limit penalty is piecewise (which Euler branch, which 2π turn, which limit is active):
  // Ridders' differences from their default initial step of 1 % of the quaternion's ambient
  // coordinates straddle too much of it; from 0.01 % they agree with the analytic Jacobian
  // to ~1e-12.
  ceres::NumericDiffOptions nd;
  nd.ridders_relative_initial_step_size = 1e-4;
  const Eigen::Quaterniond prev = Eigen::Quaterniond::UnitRandom();
  std::unique_ptr<ceres::CostFunction> motion(
      internal::NewQuaternionMotionCost(prev.coeffs().data(), 0.3));
  ceres::GradientChecker mcheck(motion.get(), &manifolds, nd);
  const double hint[3] = {0, 0, 0};
  internal::EulerLimitCost limit("zxy", {{-0.3, 0.2}, {-0.4, 0.1}, {-0.2, 0.5}}, hint, 10.0);
  ceres::GradientChecker lcheck(&limit, &manifolds, nd);
  int active = 0;
  for (int t = 0; t < 20; ++t) {
    // Rotations near the previous one (the motion term's domain) and beyond the limits.
    const Eigen::Quaterniond q =
        prev * Eigen::Quaterniond(
                   Eigen::AngleAxisd(0.8 * (t + 1) / 20.0, Eigen::Vector3d::Random().normalized()));
    const double* p[1] = {q.coeffs().data()};
    ceres::GradientChecker::ProbeResults res;
    EXPECT_LT(GradientCheckError(mcheck, p, &res), 1e-7) << res.error_log;
    // The motion residual is weight × the rotation vector of prev⁻¹·q.
    const Eigen::AngleAxisd d(prev.conjugate() * q);
    EXPECT_LT((res.residuals - 0.3 * d.angle() * d.axis()).norm(), 1e-9);
    const double e[3] = {0.9 * (t % 3 - 1), 0.5 * ((t / 3) % 3 - 1), 0.7 * ((t / 9) % 3 - 1)};
    const Eigen::Quaterniond ql(EulerToMatrix<double>("zxy", e));
    const double* pl[1] = {ql.coeffs().data()};
    ceres::GradientChecker::ProbeResults lres;
    EXPECT_LT(GradientCheckError(lcheck, pl, &lres), 1e-7) << lres.error_log;
    if (lres.residuals.norm() > 0) ++active;
    // Zero inside the limits, weight × the excess outside.
    EXPECT_NEAR(lres.residuals[1],
                10 * (e[1] > 0.1    ? e[1] - 0.1
                      : e[1] < -0.4 ? e[1] + 0.4
                                    : 0),
                1e-9);
  }
  EXPECT_GT(active, 5);
}

// ---------------------------------------------------------------------------------------
// The Ceres solver.

TEST(CeresIk, ConvergesFromTheRestPoseToRandomPoses) {
  const Skeleton s = MakeLeg();
  std::mt19937 rng(42);
  auto solver = MakeCeresSolver(s, IkOptions{});
  // The rest pose: every DOF zero, so the root starts at the world origin, about 1 m from
  // the subject; there is no previous pose (the first frame of a sequence).
  const Eigen::VectorXd rest = Eigen::VectorXd::Zero(s.num_dofs());
  for (int t = 0; t < 30; ++t) {
    const Eigen::VectorXd truth = RandomPose(s, &rng);
    const FrameObservations obs = Synthesize(s, truth, t);
    const FrameResult r = solver->Solve(obs, rest, Eigen::VectorXd());
    ASSERT_FALSE(r.flagged) << r.flag_reason;
    // Exact markers: every DOF within 1e-4 rad (in practice ~1e-9).
    EXPECT_LT(MaxAngleError(r.pose, truth), 1e-4)
        << "pose " << t << ": " << r.pose.transpose() << "\ntruth " << truth.transpose();
    EXPECT_LT(MaxTranslationError(r.pose, truth), 1e-5);
    EXPECT_LT(r.rms_m, 1e-5);
    EXPECT_GT(r.iterations, 0);
    EXPECT_LT(r.iterations, 200);  // the worst start: graduated stages, bounds held
    // With the rest pose as the previous pose, the minimal-motion term (0.002 per radian)
    // pulls the whole 1-rad jump back measurably but by less than 1e-3 rad.
    if (t < 5) {
      const FrameResult pulled = solver->Solve(obs, rest, rest);
      ASSERT_FALSE(pulled.flagged) << pulled.flag_reason;
      EXPECT_GT(MaxAngleError(pulled.pose, truth), 1e-6);
      EXPECT_LT(MaxAngleError(pulled.pose, truth), 1e-3);
    }
  }
}

// A sequence of `n` frames whose hip angles pass linearly through zero at the middle frame.
std::vector<Eigen::VectorXd> ThroughRest(const Skeleton& s, int n, const Eigen::Vector3d& hip_amp) {
  std::vector<Eigen::VectorXd> poses;
  for (int f = 0; f < n; ++f) {
    const double a = (f - (n - 1) / 2.0) / ((n - 1) / 2.0);
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
    q.head<3>() = Eigen::Vector3d(0.02 * f, 1.0, 0.01 * f);
    q.segment<3>(3) = Eigen::Vector3d(0.1, -0.05, 0.2) * a;
    q.segment<3>(6) = hip_amp * a;
    q[9] = 0.6 * std::abs(a) + 0.1;
    q[10] = 0.3 * a;
    poses.push_back(q);
  }
  return poses;
}

TEST(CeresIk, ThroughTheRestPoseOnACardanHip) {
  const Skeleton s = MakeLeg("zxy");
  const auto truth = ThroughRest(s, 21, {0.5, -0.6, 0.4});
  std::vector<FrameObservations> frames;
  for (int f = 0; f < 21; ++f) frames.push_back(Synthesize(s, truth[f], f));
  auto solver = MakeCeresSolver(s, IkOptions{});
  IkSummary summary;
  const auto res = SolveSequence(s, *solver, frames, &summary);
  EXPECT_EQ(summary.solved, 21);
  EXPECT_EQ(summary.solver, "ceres");
  for (int f = 0; f < 21; ++f) {
    ASSERT_FALSE(res[f].flagged) << res[f].flag_reason;
    EXPECT_LT(MaxAngleError(res[f].pose, truth[f]), 1e-4) << "frame " << f;
  }
}

// IkSummary::cpu_seconds (the report's ms_per_frame) is the solving thread's CPU time: a
// thread spinning beside the solve is not counted, so it stays within the wall clock (1 ms
// and 2 % of slack), where the process's CPU time would be about twice it on two cores.
TEST(CeresIk, SummaryCpuSecondsAreTheSolvingThreadsOnly) {
  const Skeleton s = MakeLeg();
  const auto truth = GaitPoses(s, 60);
  std::vector<FrameObservations> frames;
  for (int f = 0; f < 60; ++f) frames.push_back(Synthesize(s, truth[f], f));
  auto solver = MakeCeresSolver(s, IkOptions{});
  std::atomic<bool> stop{false};
  std::thread spin([&stop] {
    volatile double x = 0;
    while (!stop.load()) x = x + 1;
  });
  IkSummary summary;
  SolveSequence(s, *solver, frames, &summary);
  stop = true;
  spin.join();
  EXPECT_EQ(summary.solved, 60);
  EXPECT_GT(summary.cpu_seconds, 0);
  EXPECT_LE(summary.cpu_seconds, 1.02 * summary.total_seconds + 1e-3);
}

TEST(CeresIk, ThroughTheSingularRestPoseOfAZxzHip) {
  // zxz is singular at x = 0, the rest pose; the hip lives on a quaternion, so the solve does
  // not care. Its DOFs are only defined up to z1 + z2 there: compare rotations everywhere and
  // DOFs where the chart is regular.
  const Skeleton s = MakeLeg("zxz");
  const auto truth = ThroughRest(s, 21, {0.3, 0.5, -0.2});
  std::vector<FrameObservations> frames;
  for (int f = 0; f < 21; ++f) frames.push_back(Synthesize(s, truth[f], f));
  auto solver = MakeCeresSolver(s, IkOptions{});
  // From the rest pose itself (all zero: exactly singular) to the first frame.
  Eigen::VectorXd last = Eigen::VectorXd::Zero(s.num_dofs());
  for (int f = 0; f < 21; ++f) {
    const FrameResult r = solver->Solve(frames[f], last, f == 0 ? Eigen::VectorXd() : last);
    ASSERT_FALSE(r.flagged) << r.flag_reason;
    EXPECT_LT(MaxJointRotationError(s, r.pose, truth[f]), 1e-4) << "frame " << f;
    EXPECT_LT(MaxTranslationError(r.pose, truth[f]), 1e-5);
    if (std::abs(std::sin(truth[f][7])) > 0.05) {
      EXPECT_LT(MaxAngleError(r.pose, truth[f]), 1e-4)
          << "frame " << f << ": " << r.pose.transpose() << "\ntruth " << truth[f].transpose();
    } else {
      EXPECT_NEAR(r.pose[6] + r.pose[8], truth[f][6] + truth[f][8], 1e-4) << "frame " << f;
    }
    last = r.pose;
  }
}

TEST(CeresIk, OneGrosslyWrongMarkerDoesNotThrowThePose) {
  const Skeleton s = MakeLeg();
  std::mt19937 rng(17);
  auto solver = MakeCeresSolver(s, IkOptions{});
  std::uniform_real_distribution<double> u(-1, 1);
  const int tags = static_cast<int>(s.markers.size());
  for (int t = 0; t < 3 * tags; ++t) {
    const Eigen::VectorXd truth = RandomPose(s, &rng);
    FrameObservations obs = Synthesize(s, truth);
    // One tag (all 4 corners) 25 cm off, as a mis-identified tag would be; each tag in turn.
    for (auto& o : obs.markers)
      if (o.marker == t % tags) o.x_in_world += Eigen::Vector3d(0.15, -0.2, 0.0);
    // Warm start: every angle up to 0.1 rad off, the root 2 cm.
    Eigen::VectorXd warm = truth;
    for (int d = 0; d < warm.size(); ++d) warm[d] += d < 3 ? 0.02 : 0.1 * u(rng);
    const FrameResult r = solver->Solve(obs, warm, warm);
    ASSERT_FALSE(r.flagged) << r.flag_reason;
    // Every joint's rotation within 1° of the truth (geodesic angle: near the hip's gimbal
    // lock its outer Euler angles magnify a small rotation error).
    EXPECT_LT(MaxJointRotationError(s, r.pose, truth), Deg(1)) << "wrong tag " << t % tags;
    EXPECT_LT(MaxTranslationError(r.pose, truth), 0.005);
    EXPECT_EQ(r.outliers, 4);
    EXPECT_GT(r.max_m, 0.2);
  }
}

TEST(CeresIk, TargetsBeyondTheLimitsGivePosesAtTheLimits) {
  const Skeleton s = MakeLeg();
  // Such frames fit badly and would be flagged (returning the warm start); the test is
  // about the pose the solver reaches, so the RMS flag is set out of the way.
  IkOptions o;
  o.flag_rms_m = 1;
  auto solver = MakeCeresSolver(s, o);
  Eigen::VectorXd truth = Eigen::VectorXd::Zero(s.num_dofs());
  truth.head<3>() = Eigen::Vector3d(0, 1, 0);
  truth.segment<3>(6) = Eigen::Vector3d(0.2, -0.5, 0.1);
  for (double knee : {-0.4, Deg(170)}) {
    truth[9] = knee;
    Eigen::VectorXd warm = truth;
    warm[9] = Deg(60);
    const FrameResult r = solver->Solve(Synthesize(s, truth), warm, warm);
    ASSERT_FALSE(r.flagged) << r.flag_reason;
    const DofLimit& l = s.joints[2].limits[0];
    EXPECT_GE(r.pose[9], l.lower);
    EXPECT_LE(r.pose[9], l.upper);
    EXPECT_NEAR(r.pose[9], knee < 0 ? l.lower : l.upper, 1e-6);
  }
  // A hip beyond its soft Euler limit (x up to 45°): never beyond, close to it.
  truth[9] = 0.5;
  truth[7] = Deg(70);
  Eigen::VectorXd warm = truth;
  warm[7] = Deg(20);
  const FrameResult r = solver->Solve(Synthesize(s, truth), warm, warm);
  ASSERT_FALSE(r.flagged) << r.flag_reason;
  EXPECT_LE(r.pose[7], Deg(45));
  EXPECT_GT(r.pose[7], Deg(44));
  for (int k = 0; k < 3; ++k) {
    EXPECT_GE(r.pose[6 + k], s.joints[1].limits[k].lower);
    EXPECT_LE(r.pose[6 + k], s.joints[1].limits[k].upper);
  }
}

TEST(CeresIk, FlagsFramesItCannotSolve) {
  const Skeleton s = MakeLeg();
  auto solver = MakeCeresSolver(s, IkOptions{});
  std::mt19937 rng(1);
  const Eigen::VectorXd truth = RandomPose(s, &rng);
  FrameObservations all = Synthesize(s, truth, 4);
  // Two tags only (min_markers = 3): flagged, warm start returned.
  FrameObservations few = all;
  few.markers.erase(std::remove_if(few.markers.begin(), few.markers.end(),
                                   [](const MarkerObservation& o) { return o.marker > 1; }),
                    few.markers.end());
  const Eigen::VectorXd warm = Eigen::VectorXd::Constant(s.num_dofs(), 0.1);
  FrameResult r = solver->Solve(few, warm, warm);
  EXPECT_TRUE(r.flagged);
  EXPECT_NE(r.flag_reason.find("too few markers"), std::string::npos) << r.flag_reason;
  EXPECT_EQ(r.pose, warm);
  EXPECT_EQ(r.frame, 4);
  // Markers that no rigid segment fits (every corner up to 5 cm off): flagged.
  FrameObservations scattered = all;
  std::uniform_real_distribution<double> u(-0.05, 0.05);
  for (auto& o : scattered.markers) o.x_in_world += Eigen::Vector3d(u(rng), u(rng), u(rng));
  r = solver->Solve(scattered, truth, truth);
  EXPECT_TRUE(r.flagged);
  EXPECT_EQ(r.pose, truth);
  EXPECT_GT(r.rms_m, 0.02);
  EXPECT_FALSE(r.flag_reason.empty());
  // With the right skeleton the same call is solved.
  r = solver->Solve(all, truth, truth);
  EXPECT_FALSE(r.flagged) << r.flag_reason;
}

TEST(CeresIk, ReusedProblemMatchesFreshSolversWhenTagsComeAndGo) {
  const Skeleton s = MakeLeg();
  std::mt19937 rng(23);
  std::bernoulli_distribution keep(0.8);
  std::uniform_real_distribution<double> noise(-0.002, 0.002);
  const auto truth = ThroughRest(s, 15, {0.3, -0.4, 0.2});
  auto reused = MakeCeresSolver(s, IkOptions{});
  auto autodiff = internal::MakeCeresSolverWithAutoDiff(s, IkOptions{});
  Eigen::VectorXd last = Eigen::VectorXd::Zero(s.num_dofs());
  for (int f = 0; f < 15; ++f) {
    FrameObservations obs = Synthesize(s, truth[f], f);
    std::vector<MarkerObservation> kept;
    for (const auto& o : obs.markers)
      if (keep(rng) || o.marker < 3) kept.push_back(o);
    obs.markers = kept;
    for (auto& o : obs.markers) o.x_in_world += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    const FrameResult a = reused->Solve(obs, last, last);
    const FrameResult b = MakeCeresSolver(s, IkOptions{})->Solve(obs, last, last);
    const FrameResult c = autodiff->Solve(obs, last, last);
    ASSERT_FALSE(a.flagged) << a.flag_reason;
    EXPECT_LT((a.pose - b.pose).cwiseAbs().maxCoeff(), 1e-7) << "frame " << f;
    EXPECT_LT((a.pose - c.pose).cwiseAbs().maxCoeff(), 1e-7) << "frame " << f;
    EXPECT_LT(MaxAngleError(a.pose, truth[f]), Deg(2));
    last = a.pose;
  }
}

TEST(CeresIk, CompressedTagsGiveTheUncompressedPoses) {
  // Weighted corners, tags with 2-4 corners and one grossly wrong tag (the Cauchy loss far
  // in its tail): the compressed residuals (and the shifted loss) must give the same poses
  // and costs as the 12 rows per tag.
  const Skeleton s = MakeLeg();
  std::mt19937 rng(31);
  std::bernoulli_distribution keep(0.9);
  std::uniform_real_distribution<double> noise(-0.002, 0.002), weight(0.2, 1.0);
  const auto truth = ThroughRest(s, 12, {0.3, -0.4, 0.2});
  auto packed = MakeCeresSolver(s, IkOptions{});
  auto full = internal::MakeCeresSolverUncompressed(s, IkOptions{});
  Eigen::VectorXd last = Eigen::VectorXd::Zero(s.num_dofs());
  for (int f = 0; f < 12; ++f) {
    FrameObservations obs = Synthesize(s, truth[f], f);
    std::vector<MarkerObservation> kept;
    for (auto o : obs.markers) {
      if (!keep(rng) && o.marker >= 3) continue;
      o.x_in_world += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      if (o.marker == 5) o.x_in_world += Eigen::Vector3d(0.15, -0.1, 0.05);  // wrong tag
      o.weight = weight(rng);
      kept.push_back(o);
    }
    obs.markers = kept;
    const FrameResult a = packed->Solve(obs, last, last);
    const FrameResult b = full->Solve(obs, last, last);
    ASSERT_FALSE(a.flagged) << a.flag_reason;
    EXPECT_EQ(a.iterations, b.iterations) << "frame " << f;
    EXPECT_NEAR(a.cost, b.cost, 1e-9 * b.cost) << "frame " << f;
    EXPECT_LT((a.pose - b.pose).cwiseAbs().maxCoeff(), 1e-8) << "frame " << f;
    EXPECT_LT(MaxAngleError(a.pose, truth[f]), Deg(2));
    last = a.pose;
  }
}

// ---------------------------------------------------------------------------------------
// Gradient descent, the initial pose, the sequence.

TEST(GradientDescent, ReachesThePoseFromANearbyWarmStart) {
  const Skeleton s = MakeLeg();
  std::mt19937 rng(31);
  auto gd = MakeGradientDescentSolver(s, GradientDescentOptions{});
  std::uniform_real_distribution<double> u(-1, 1);
  for (int t = 0; t < 5; ++t) {
    const Eigen::VectorXd truth = RandomPose(s, &rng, Deg(10));
    Eigen::VectorXd warm = truth;
    for (int d = 0; d < warm.size(); ++d) warm[d] += d < 3 ? 0.02 * u(rng) : 0.1 * u(rng);
    const FrameResult r = gd->Solve(Synthesize(s, truth), warm, warm);
    ASSERT_FALSE(r.flagged) << r.flag_reason;
    EXPECT_LT(MaxAngleError(r.pose, truth), Deg(0.5)) << "pose " << t;
    EXPECT_LT(MaxTranslationError(r.pose, truth), 1e-3);
    EXPECT_GT(r.iterations, 10);
  }
}

TEST(GradientDescent, KeepsTheLimitsAndFlagsLikeCeres) {
  const Skeleton s = MakeLeg();
  auto gd = MakeGradientDescentSolver(s, GradientDescentOptions{});
  Eigen::VectorXd truth = Eigen::VectorXd::Zero(s.num_dofs());
  truth.head<3>() = Eigen::Vector3d(0, 1, 0);
  truth[9] = -0.3;  // knee beyond its lower limit 0
  Eigen::VectorXd warm = truth;
  warm[9] = 0.2;
  FrameResult r = gd->Solve(Synthesize(s, truth), warm, warm);
  EXPECT_GE(r.pose[9], 0.0);
  EXPECT_NEAR(r.pose[9], 0.0, 1e-3);
  FrameObservations none;
  r = gd->Solve(none, warm, warm);
  EXPECT_TRUE(r.flagged);
  EXPECT_EQ(r.pose, warm);
}

TEST(InitialPose, PlacesTheRootByARigidFit) {
  const Skeleton s = MakeLeg();
  Eigen::VectorXd truth = Eigen::VectorXd::Zero(s.num_dofs());
  truth.head<3>() = Eigen::Vector3d(1.5, 0.95, -2);
  truth.segment<3>(3) = Eigen::Vector3d(2.8, 0.3, -0.2);
  truth[9] = 0.7;  // the rest of the body need not be at rest
  const Eigen::VectorXd init = InitialPose(s, Synthesize(s, truth));
  EXPECT_LT((init.head<6>() - truth.head<6>()).norm(), 1e-9) << init.transpose();
  EXPECT_EQ(init.tail(5), Eigen::VectorXd::Zero(5));
  // Without root tags: a rigid fit of the whole rest body, then the Ceres solve finishes.
  FrameObservations obs = Synthesize(s, truth);
  obs.markers.erase(
      std::remove_if(obs.markers.begin(), obs.markers.end(),
                     [&](const MarkerObservation& o) { return s.markers[o.marker].segment == 0; }),
      obs.markers.end());
  const Eigen::VectorXd rough = InitialPose(s, obs);
  EXPECT_LT((rough.head<3>() - truth.head<3>()).norm(), 0.5);
  // One corner only: the centroid.
  FrameObservations one;
  one.markers.push_back({0, -1, Eigen::Vector3d(1, 2, 3), 1.0});
  const Eigen::VectorXd c = InitialPose(s, one);
  EXPECT_TRUE((ComputeWorldFrames(s, c)[0] * s.markers[0].position)
                  .isApprox(Eigen::Vector3d(1, 2, 3), 1e-12));
}

TEST(SolveSequence, WarmStartsFlagsAndSummarises) {
  const Skeleton s = MakeLeg();
  const auto truth = ThroughRest(s, 12, {0.4, -0.5, 0.3});
  std::vector<FrameObservations> frames;
  for (int f = 0; f < 12; ++f) frames.push_back(Synthesize(s, truth[f], f));
  frames[0].markers.clear();  // nothing seen yet
  frames[5].markers.clear();  // a dropped frame
  for (const bool ceres : {true, false}) {
    auto solver = ceres ? MakeCeresSolver(s, IkOptions{})
                        : MakeGradientDescentSolver(s, GradientDescentOptions{});
    IkSummary summary;
    const auto res = SolveSequence(s, *solver, frames, &summary);
    ASSERT_EQ(res.size(), 12u);
    EXPECT_EQ(summary.frames, 12);
    EXPECT_EQ(summary.solved, 10);
    EXPECT_EQ(summary.flagged, 2);
    EXPECT_TRUE(res[0].flagged);
    EXPECT_TRUE(res[5].flagged);
    EXPECT_EQ(res[5].pose, res[4].pose);  // the warm start: the last solved pose
    EXPECT_EQ(summary.solver, ceres ? "ceres" : "gradient-descent");
    EXPECT_GT(summary.total_seconds, 0);
    EXPECT_GT(summary.mean_iterations, 0);
    const std::string brief = summary.BriefReport();
    EXPECT_NE(brief.find("10 solved"), std::string::npos) << brief;
    EXPECT_NE(brief.find(summary.solver), std::string::npos) << brief;
    for (int f : {1, 2, 8, 11})
      EXPECT_LT(MaxAngleError(res[f].pose, truth[f]), ceres ? 1e-4 : Deg(0.5)) << f;
  }
}

// A joint whose subtree has no observation in a frame (the limb out of view) takes the values
// interpolated between the nearest frames that observe it (a cubic through the two on either
// side), or held from the nearest one at the ends of the take, not the rest pose or the last
// pose. The gait's ankle swings ±11°, so the old rest pose (0) would be off by degrees.
TEST(SolveSequence, UnobservedLimbsInterpolateBetweenObservedFrames) {
  const Skeleton s = MakeLeg();
  const auto truth = GaitPoses(s, 12);
  std::vector<FrameObservations> frames;
  for (int f = 0; f < 12; ++f) frames.push_back(Synthesize(s, truth[f], f));
  auto drop = [&](int f, int from_segment) {
    auto& m = frames[f].markers;
    m.erase(std::remove_if(m.begin(), m.end(),
                           [&](const MarkerObservation& o) {
                             return s.markers[o.marker].segment >= from_segment;
                           }),
            m.end());
  };
  for (int f : {0, 1, 2, 10, 11}) drop(f, 3);  // the foot unseen at both ends
  for (int f : {5, 6, 7}) drop(f, 2);          // shank and foot unseen in the middle
  auto solver = MakeCeresSolver(s, IkOptions{});
  const auto res = SolveSequence(s, *solver, frames, nullptr);
  ASSERT_EQ(res.size(), 12u);
  for (const auto& r : res) EXPECT_FALSE(r.flagged) << r.frame;
  const int knee = s.dof_offset(2), ankle = s.dof_offset(3);
  for (int f : {0, 1, 2}) EXPECT_EQ(res[f].pose[ankle], res[3].pose[ankle]) << f;
  for (int f : {10, 11}) EXPECT_EQ(res[f].pose[ankle], res[9].pose[ankle]) << f;
  auto world = [&](int f, int joint) { return ComputeWorldFrames(s, res[f].pose)[joint].R; };
  for (int f : {5, 6, 7}) {
    // The gait's shank and foot turn more smoothly in the world than at their joints, so their
    // world rotations follow the rotation Catmull-Rom through the observed frames 3, 4, 8 and
    // 9 as far as their hinges can turn them: what is left between
    // the two has no twist about the hinge axis. (The pelvis and hip turn about three axes, so
    // the interpolated rotation has a part off the axis, 0.15° here.)
    for (int joint : {2, 3}) {
      const Eigen::Matrix3d want = testing::RotationCatmullRomFill(
          f, 3, world(3, joint), 4, world(4, joint), 8, world(8, joint), 9, world(9, joint));
      EXPECT_LT(
          std::abs(testing::TwistAngle(world(f, joint).transpose() * want, s.joints[joint].axis)),
          1e-9)
          << f << " " << joint;
      EXPECT_LT(RotationAngleBetween(world(f, joint), want), Deg(0.2)) << f << " " << joint;
    }
    // The observed joints keep their exact fit.
    EXPECT_LT((res[f].pose.head(knee) - truth[f].head(knee)).cwiseAbs().maxCoeff(), 1e-4) << f;
    EXPECT_LT(res[f].rms_m, 1e-5) << f;
  }
  for (int f : {3, 4, 8, 9}) EXPECT_LT(MaxAngleError(res[f].pose, truth[f]), 1e-4) << f;
  // Gait angles are smooth: the interpolation lands within 0.5° where a hold drifts further,
  // and the cubic nearer than the line through frames 4 and 8.
  EXPECT_LT(std::abs(res[6].pose[ankle] - truth[6][ankle]), Deg(0.5));
  for (int d : {knee, ankle})
    EXPECT_LT(std::abs(res[6].pose[d] - truth[6][d]),
              std::abs((res[4].pose[d] + res[8].pose[d]) / 2 - truth[6][d]))
        << d;
  EXPECT_GT(std::abs(truth[0][ankle]), Deg(1));  // the rest pose would be wrong here
}

// An unobserved joint is filled in whichever of two ways its observed motion is smoother:
// by its segment's world rotation (a hoof's or a foot's path is smooth where the joints above
// it are not, as in a gallop's leg straightening), or by its own angles (a joint that moves
// smoothly under a parent that does not). Here the hip flexes and extends in a curved V,
// turning sharply at frame 6, and the shank and foot are unseen in frame 6.
TEST(SolveSequence, UnobservedJointsAreFilledWhereTheirMotionIsSmoother) {
  const Skeleton s = MakeLeg();
  const int hip_x = s.dof_offset(1) + 1, knee = s.dof_offset(2);
  ASSERT_EQ(s.joints[1].order[1], 'x');
  auto solve = [&](bool shank_upright) {
    std::vector<Eigen::VectorXd> truth;
    std::vector<FrameObservations> frames;
    for (int f = 0; f < 12; ++f) {
      Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
      q.head<3>() = Eigen::Vector3d(0, 1.0, 0);
      const double theta = Deg(5) + Deg(30) * std::abs(f - 6) / 6.0 + Deg(0.5) * (f - 6) * (f - 6);
      q[hip_x] = -theta;
      // Either the knee keeps the shank at 10° in the world, or it holds 40° itself.
      q[knee] = shank_upright ? theta + Deg(10) : Deg(40);
      truth.push_back(q);
      frames.push_back(Synthesize(s, q, f));
    }
    auto& m = frames[6].markers;
    m.erase(std::remove_if(
                m.begin(), m.end(),
                [&](const MarkerObservation& o) { return s.markers[o.marker].segment >= 2; }),
            m.end());
    auto solver = MakeCeresSolver(s, IkOptions{});
    const auto res = SolveSequence(s, *solver, frames, nullptr);
    EXPECT_FALSE(res[6].flagged);
    // The other fill, for comparison: the knee angle's own Catmull-Rom, or the knee angle that
    // puts the shank on the Catmull-Rom of its world angle (hip flexion plus knee: both turn
    // about x) under the hip as solved in frame 6.
    auto catmull_rom = [&](auto x) {
      return testing::CatmullRomFill(6, 4, x(4), 5, x(5), 7, x(7), 8, x(8));
    };
    const double other = shank_upright ? catmull_rom([&](int f) { return res[f].pose[knee]; })
                                       : catmull_rom([&](int f) {
                                           return res[f].pose[hip_x] + res[f].pose[knee];
                                         }) - res[6].pose[hip_x];
    return std::make_pair(res[6].pose[knee] - truth[6][knee], other - truth[6][knee]);
  };
  const auto [world_fill, angle_fill_would_be] = solve(true);
  EXPECT_NEAR(world_fill, 0, Deg(0.01));
  EXPECT_GT(std::abs(angle_fill_would_be), Deg(3));
  const auto [angle_fill, world_fill_would_be] = solve(false);
  EXPECT_NEAR(angle_fill, 0, Deg(0.01));
  EXPECT_GT(std::abs(world_fill_would_be), Deg(3));
}

// A joint that sits on a limit in an observed frame next to a gap was stopped there: no
// tangent through that frame means anything, so the fill is linear. Here the knee straightens
// at 6° a frame until its 0° limit stops it in frame 5; frame 4 is unseen below the thigh. The
// Catmull-Rom through frames 2, 3, 5 and 6 would be 0.5° off.
TEST(SolveSequence, FillsLinearlyNextToAJointLimit) {
  const Skeleton s = MakeLeg();
  const int knee = s.dof_offset(2);
  ASSERT_EQ(s.joints[2].limits[0].lower, 0.0);
  std::vector<Eigen::VectorXd> truth;
  std::vector<FrameObservations> frames;
  for (int f = 0; f < 10; ++f) {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
    q.head<3>() = Eigen::Vector3d(0, 1.0, 0);
    q[knee] = std::max(0.0, Deg(30) - Deg(6) * f);
    truth.push_back(q);
    frames.push_back(Synthesize(s, q, f));
  }
  auto& m = frames[4].markers;
  m.erase(
      std::remove_if(m.begin(), m.end(),
                     [&](const MarkerObservation& o) { return s.markers[o.marker].segment >= 2; }),
      m.end());
  auto solver = MakeCeresSolver(s, IkOptions{});
  const auto res = SolveSequence(s, *solver, frames, nullptr);
  ASSERT_FALSE(res[4].flagged);
  EXPECT_NEAR(res[5].pose[knee], 0.0, 1e-4);  // on the limit (the motion term holds it 1e-5 off)
  EXPECT_NEAR(res[4].pose[knee], (res[3].pose[knee] + res[5].pose[knee]) / 2, 1e-9);
  EXPECT_NEAR(res[4].pose[knee], truth[4][knee], Deg(0.01));  // linear, as the knee moved
  const double catmull_rom = testing::CatmullRomFill(4, 2, res[2].pose[knee], 3, res[3].pose[knee],
                                                     5, res[5].pose[knee], 6, res[6].pose[knee]);
  EXPECT_GT(std::abs(catmull_rom - truth[4][knee]), Deg(0.4));
}

// The first solved frame is solved twice: from InitialPose (nothing before it), then again
// from the next solved frame's pose and near it, as every other frame is; the second result
// is kept. (A solver that returns its warm start shows which start each solve had.)
TEST(SolveSequence, SolvesTheFirstFrameAgainFromItsNeighbour) {
  class WarmStartSolver : public PoseSolver {
   public:
    FrameResult Solve(const FrameObservations& obs, const Eigen::VectorXd& initial,
                      const Eigen::VectorXd& previous) override {
      calls.push_back({obs.frame, previous.size() > 0});
      FrameResult r;
      r.frame = obs.frame;
      r.pose = initial;
      if (obs.frame == 1) r.pose[0] += 0.25;  // frame 1 "moves" the root
      r.iterations = 1;
      return r;
    }
    std::vector<std::pair<int, bool>> calls;  // frame, had a previous pose
  };
  const Skeleton s = MakeLeg();
  const auto truth = GaitPoses(s, 3);
  std::vector<FrameObservations> frames;
  for (int f = 0; f < 3; ++f) frames.push_back(Synthesize(s, truth[f], f));
  WarmStartSolver solver;
  IkSummary sum;
  const auto res = SolveSequence(s, solver, frames, &sum);
  ASSERT_EQ(solver.calls.size(), 4u);
  EXPECT_EQ(solver.calls[0], std::make_pair(0, false));  // from InitialPose
  EXPECT_EQ(solver.calls[3], std::make_pair(0, true));   // again, near frame 1
  EXPECT_EQ(res[0].pose, res[1].pose);                   // started from frame 1's pose
  EXPECT_EQ(res[0].iterations, 2);
  EXPECT_NEAR(sum.mean_iterations, 4.0 / 3, 1e-12);
}

TEST(Options, Validate) {
  std::string err;
  EXPECT_TRUE(IkOptions{}.IsValid(&err)) << err;
  EXPECT_TRUE(GradientDescentOptions{}.IsValid(&err)) << err;
  IkOptions o;
  o.robust_scale_m = 0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("robust_scale_m"), std::string::npos);
  o = IkOptions{};
  o.num_threads = 0;
  EXPECT_FALSE(o.IsValid(&err));
  o = IkOptions{};
  o.motion_weight = -1;
  EXPECT_FALSE(o.IsValid(nullptr));
  GradientDescentOptions g;
  g.fd_delta = 0;
  EXPECT_FALSE(g.IsValid(&err));
  EXPECT_NE(err.find("fd_delta"), std::string::npos);
  g = GradientDescentOptions{};
  g.max_iterations = 0;
  EXPECT_FALSE(g.IsValid(&err));
  EXPECT_THROW(MakeCeresSolver(MakeLeg(), o), Error);
  EXPECT_THROW(MakeGradientDescentSolver(MakeLeg(), g), Error);
}

}  // namespace
}  // namespace muybridge::ik
