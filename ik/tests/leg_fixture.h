// The lecture notes' leg built in code, for the ik tests and benchmark: a pelvis free root,
// a hip socket, a knee hinge and an ankle hinge (3 + 1 + 1 = 5 DOF on the 6-DOF root, 11 in
// all), with two tags on every segment (three on the pelvis, so that it stays determined
// when one is wrong), and exact synthetic observations of a pose.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/skeleton.h"
#include "muybridge/ik/solver.h"

namespace muybridge::ik::testing {

inline double Deg(double d) { return d * M_PI / 180; }

// A tag's rotation that turns its face (+z) towards `normal` in the segment frame.
inline Eigen::Quaterniond Facing(const Eigen::Vector3d& normal) {
  return Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), normal.normalized());
}

inline Skeleton MakeLeg(const std::string& hip_order = "zxy") {
  Skeleton s;
  s.name = "leg";
  Joint pelvis;
  pelvis.name = "pelvis";
  pelvis.type = JointType::kFree;
  pelvis.order = "zxy";
  pelvis.limits.assign(3, DofLimit{});
  Joint hip;
  hip.name = "hip";
  hip.parent = 0;
  hip.type = JointType::kSocket;
  hip.order = hip_order;
  hip.offset = {0.1, -0.08, 0};
  if (hip_order == "zxy") {
    hip.limits = {{Deg(-60), Deg(60)}, {Deg(-100), Deg(45)}, {Deg(-60), Deg(60)}};
  } else {
    hip.limits.assign(3, DofLimit{});
  }
  Joint knee;
  knee.name = "knee";
  knee.parent = 1;
  knee.type = JointType::kHinge;
  knee.axis = Eigen::Vector3d::UnitX();
  knee.offset = {0, -0.45, 0};
  knee.limits = {{0, Deg(150)}};
  Joint ankle;
  ankle.name = "ankle";
  ankle.parent = 2;
  ankle.type = JointType::kHinge;
  ankle.axis = Eigen::Vector3d::UnitX();
  ankle.offset = {0, -0.42, 0};
  ankle.limits = {{Deg(-45), Deg(45)}};
  s.joints = {pelvis, hip, knee, ankle};
  auto tag = [&](int id, int seg, Eigen::Vector3d pos, Eigen::Vector3d normal) {
    Marker m;
    m.tag_id = id;
    m.size = 0.05;
    m.segment = seg;
    m.position = pos;
    m.rotation = Facing(normal);
    s.markers.push_back(m);
  };
  tag(1, 0, {0, 0, 0.12}, {0, 0, 1});
  tag(2, 0, {0.13, 0, 0}, {1, 0, 0});
  tag(9, 0, {-0.13, 0.02, 0}, {-1, 0, 0});
  tag(3, 1, {0.06, -0.2, 0}, {1, 0, 0});
  tag(4, 1, {0, -0.25, 0.06}, {0, 0, 1});
  tag(5, 2, {0.05, -0.2, 0}, {1, 0, 0});
  tag(6, 2, {0, -0.15, 0.05}, {0, 0, 1});
  tag(7, 3, {0.04, -0.05, 0.05}, {1, 0, 0});
  tag(8, 3, {0, -0.02, 0.12}, {0, 1, 0});
  s.Validate("leg fixture");
  return s;
}

// Every corner of every tag at `pose`, exactly.
inline FrameObservations Synthesize(const Skeleton& s, const Eigen::VectorXd& pose, int frame = 0) {
  FrameObservations obs;
  obs.frame = frame;
  const auto corners = MarkerCornersInWorld(s, ComputeWorldFrames(s, pose));
  for (size_t m = 0; m < corners.size(); ++m)
    for (int k = 0; k < 4; ++k) obs.markers.push_back({static_cast<int>(m), k, corners[m][k], 1.0});
  return obs;
}

// A pose with the root near (0, 1, 0), its rotation within ±0.5 rad, and every other DOF
// uniform within its limits shrunk by `margin` (radians) on each side; for the zxy hip the
// middle angle stays within [-70°, 40°], away from the gimbal lock at -90° (near it the
// outer angles are ill-conditioned: a small rotation error is a large error in them).
// The leg with every kind of link on the foot's chain, for checking cost functions: the free
// root, the hip socket, the knee a saddle (flexion about x, then 20° of ab/adduction about
// z) and the ankle a hinge with a rest rotation.
inline Skeleton MakeMixedLeg() {
  Skeleton s = MakeLeg();
  Joint& knee = s.joints[2];
  knee.type = JointType::kSaddle;
  knee.order = "xz";
  knee.limits = {{0, Deg(150)}, {Deg(-20), Deg(20)}};
  s.joints[3].rest_rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()));
  s.Validate("mixed leg fixture");
  return s;
}

inline Eigen::VectorXd RandomPose(const Skeleton& s, std::mt19937* rng, double margin = Deg(5)) {
  std::uniform_real_distribution<double> u(0, 1);
  Eigen::VectorXd q(s.num_dofs());
  q.head<3>() = Eigen::Vector3d(0.4 * u(*rng) - 0.2, 0.9 + 0.2 * u(*rng), 0.4 * u(*rng) - 0.2);
  for (int i = 3; i < 6; ++i) q[i] = u(*rng) - 0.5;
  for (size_t ji = 1; ji < s.joints.size(); ++ji) {
    const Joint& j = s.joints[ji];
    const int o = s.dof_offset(static_cast<int>(ji));
    for (int k = 0; k < RotationDofs(j.type); ++k) {
      double lo = j.limits[k].lower + margin, hi = j.limits[k].upper - margin;
      if (j.type == JointType::kSocket && j.order == "zxy" && k == 1) {
        lo = std::max(lo, Deg(-70));
        hi = std::min(hi, Deg(40));
      }
      q[o + k] = lo + (hi - lo) * u(*rng);
    }
  }
  return q;
}

// A gait-like take of the leg at `fps`: the pelvis walking along +z at 1.2 m/s with a small
// bob, sway and yaw, the hip swinging ±30° in flexion, the knee flexing up to 40° and at
// full extension (its lower limit, 0) for part of each 1-s cycle, the ankle ±11°.
inline std::vector<Eigen::VectorXd> GaitPoses(const Skeleton& s, int frames, double fps = 60) {
  std::vector<Eigen::VectorXd> poses;
  for (int f = 0; f < frames; ++f) {
    const double t = f / fps, w = 2 * M_PI;
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
    q.head<3>() =
        Eigen::Vector3d(0.03 * std::sin(w * t), 1.0 + 0.02 * std::cos(2 * w * t), 1.2 * t);
    q.segment<3>(3) = Eigen::Vector3d(Deg(3) * std::sin(w * t), Deg(2) * std::cos(w * t),
                                      Deg(5) * std::sin(w * t + 1));
    q.segment<3>(6) =
        Eigen::Vector3d(Deg(5) * std::sin(w * t), -0.5 * std::sin(w * t), Deg(5) * std::cos(w * t));
    q[9] = std::max(0.0, 0.25 + 0.45 * std::sin(w * t + 0.3));
    q[10] = 0.2 * std::sin(w * t + 1);
    poses.push_back(q);
  }
  return poses;
}

// Adds Gaussian noise of `sigma_m` per coordinate to every observation.
inline void AddNoise(FrameObservations* obs, double sigma_m, std::mt19937* rng) {
  std::normal_distribution<double> n(0, sigma_m);
  for (auto& o : obs->markers) o.x_in_world += Eigen::Vector3d(n(*rng), n(*rng), n(*rng));
}

// The fill of an unobserved joint's DOF at frame t between observed frames t1 < t < t2 with
// observed neighbours t0 < t1 and t3 > t2 (SolveSequence): a cubic Hermite from x1 to x2
// whose tangents are the slopes (x2 − x0)/(t2 − t0) and (x3 − x1)/(t3 − t1).
inline double CatmullRomFill(double t, double t0, double x0, double t1, double x1, double t2,
                             double x2, double t3, double x3) {
  const double h = t2 - t1, u = (t - t1) / h, u2 = u * u, u3 = u2 * u;
  const double m1 = (x2 - x0) / (t2 - t0) * h, m2 = (x3 - x1) / (t3 - t1) * h;
  return (2 * u3 - 3 * u2 + 1) * x1 + (u3 - 2 * u2 + u) * m1 + (-2 * u3 + 3 * u2) * x2 +
         (u3 - u2) * m2;
}

// The twist angle (radians) of rotation R about the unit `axis` (swing-twist, SwingTwistAngles).
inline double TwistAngle(const Eigen::Matrix3d& R, const Eigen::Vector3d& axis) {
  double swing = 0, twist = 0;
  SwingTwistAngles(Eigen::Quaterniond(R), axis, &swing, &twist);
  return twist;
}

// The same fill for a rotation, as SolveSequence fills an unobserved segment's world
// rotation: CatmullRomFill on each component of the rotation vectors Log(R1ᵀ·Rk), mapped
// back through R1·Exp.
inline Eigen::Matrix3d RotationCatmullRomFill(double t, double t0, const Eigen::Matrix3d& R0,
                                              double t1, const Eigen::Matrix3d& R1, double t2,
                                              const Eigen::Matrix3d& R2, double t3,
                                              const Eigen::Matrix3d& R3) {
  auto log = [&](const Eigen::Matrix3d& R) {
    const Eigen::AngleAxisd a(Eigen::Matrix3d(R1.transpose() * R));
    return Eigen::Vector3d(a.angle() * a.axis());
  };
  const Eigen::Vector3d v0 = log(R0), v2 = log(R2), v3 = log(R3);
  Eigen::Vector3d v;
  for (int k = 0; k < 3; ++k) v[k] = CatmullRomFill(t, t0, v0[k], t1, 0.0, t2, v2[k], t3, v3[k]);
  if (v.norm() == 0) return R1;
  return R1 * Eigen::AngleAxisd(v.norm(), v.normalized()).toRotationMatrix();
}

}  // namespace muybridge::ik::testing
