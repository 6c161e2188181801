// Forward kinematics as in the lecture notes: each joint's frame is defined in its
// parent's, and the world transform of a link is the product of the transforms along the
// chain. Templated on the scalar so that Ceres can differentiate through it.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "muybridge/ik/skeleton.h"

namespace muybridge::ik {

template <typename T>
using Mat3 = Eigen::Matrix<T, 3, 3>;
template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;

// A rigid transform target_from_source: x_target = R·x_source + p.
template <typename T>
struct Frame {
  Mat3<T> R = Mat3<T>::Identity();
  Vec3<T> p = Vec3<T>::Zero();
  Vec3<T> operator*(const Vec3<T>& x) const { return R * x + p; }
  Frame operator*(const Frame& o) const { return Frame{R * o.R, R * o.p + p}; }
};

// Rotation by `angle` about the coordinate axis 'x', 'y' or 'z'.
template <typename T>
Mat3<T> AxisRotation(char axis, const T& angle) {
  using std::cos;
  using std::sin;
  const T c = cos(angle), s = sin(angle);
  const T one(1.0), zero(0.0);
  Mat3<T> R;
  switch (axis) {
    case 'x': R << one, zero, zero, zero, c, -s, zero, s, c; break;
    case 'y': R << c, zero, s, zero, one, zero, -s, zero, c; break;
    default:  R << c, -s, zero, s, c, zero, zero, zero, one; break;
  }
  return R;
}

// R = R_a1(θ1)·R_a2(θ2)[·R_a3(θ3)] for an order of 2 or 3 letters (intrinsic, column vectors).
template <typename T>
Mat3<T> EulerToMatrix(const std::string& order, const T* angles) {
  Mat3<T> R = Mat3<T>::Identity();
  for (size_t i = 0; i < order.size(); ++i) R = R * AxisRotation<T>(order[i], angles[i]);
  return R;
}

// Rotation by `angle` about a unit axis (Rodrigues).
template <typename T>
Mat3<T> HingeRotation(const Eigen::Vector3d& axis, const T& angle) {
  using std::cos;
  using std::sin;
  const T c = cos(angle), s = sin(angle), C = T(1.0) - c;
  const double x = axis.x(), y = axis.y(), z = axis.z();
  Mat3<T> R;
  R << c + x * x * C, x * y * C - z * s, x * z * C + y * s,
       y * x * C + z * s, c + y * y * C, y * z * C - x * s,
       z * x * C - y * s, z * y * C + x * s, c + z * z * C;
  return R;
}

// The joint's motion rotation M_j from its rotational DOFs (radians).
template <typename T>
Mat3<T> JointMotion(const Joint& j, const T* rot_dofs) {
  if (j.type == JointType::kHinge) return HingeRotation<T>(j.axis, rot_dofs[0]);
  return EulerToMatrix<T>(j.order, rot_dofs);
}

// parent_from_link for a joint with motion rotation M (root: `offset` is the translation).
template <typename T>
Frame<T> LocalFrame(const Joint& j, const Mat3<T>& M, const Vec3<T>& offset) {
  const Mat3<T> Rrest = j.rest_rotation.toRotationMatrix().cast<T>();
  return Frame<T>{Rrest * M, offset};
}

// world_from_link for every joint, from the full DOF vector of Skeleton::num_dofs().
template <typename T>
void ForwardKinematics(const Skeleton& s, const T* dofs, std::vector<Frame<T>>* world_from_link) {
  world_from_link->resize(s.joints.size());
  for (size_t i = 0; i < s.joints.size(); ++i) {
    const Joint& j = s.joints[i];
    const T* rot = dofs + s.dof_offset(static_cast<int>(i));
    const Mat3<T> M = JointMotion<T>(j, rot);
    if (j.parent < 0) {
      const Vec3<T> t(dofs[0], dofs[1], dofs[2]);
      (*world_from_link)[i] = LocalFrame<T>(j, M, t);
    } else {
      (*world_from_link)[i] =
          (*world_from_link)[j.parent] * LocalFrame<T>(j, M, Vec3<T>(j.offset.cast<T>()));
    }
  }
}

// Convenience for doubles.
std::vector<Frame<double>> ComputeWorldFrames(const Skeleton& s, const Eigen::VectorXd& dofs);
// World positions of every marker corner (k = 0..3) for a pose: [marker][corner].
std::vector<std::array<Eigen::Vector3d, 4>> MarkerCornersInWorld(const Skeleton& s,
                                                                 const std::vector<Frame<double>>& world_from_link);

// Euler angles of a rotation for a 3-letter order (Cardan or proper Euler), choosing among
// the two solutions, each angle unwrapped by 2π, the one closest to `hint` (radians).
Eigen::Vector3d MatrixToEuler3(const std::string& order, const Eigen::Matrix3d& R,
                               const Eigen::Vector3d& hint = Eigen::Vector3d::Zero());
// The rotational DOFs of joint j that best represent a motion rotation M (a saddle drops
// the residual third rotation; a hinge takes the rotation's component about its axis).
void MotionToDofs(const Joint& j, const Eigen::Matrix3d& M, const double* hint, double* rot_dofs);
// The geodesic angle (radians) between two rotations.
double RotationAngleBetween(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B);

}  // namespace muybridge::ik
