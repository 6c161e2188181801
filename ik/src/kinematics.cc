#include "muybridge/ik/kinematics.h"

#include <cmath>

namespace muybridge::ik {

std::vector<Frame<double>> ComputeWorldFrames(const Skeleton& s, const Eigen::VectorXd& dofs) {
  std::vector<Frame<double>> f;
  ForwardKinematics<double>(s, dofs.data(), &f);
  return f;
}

std::vector<std::array<Eigen::Vector3d, 4>> MarkerCornersInWorld(
    const Skeleton& s, const std::vector<Frame<double>>& world_from_link) {
  std::vector<std::array<Eigen::Vector3d, 4>> out(s.markers.size());
  for (size_t m = 0; m < s.markers.size(); ++m)
    for (int k = 0; k < 4; ++k)
      out[m][k] = world_from_link[s.markers[m].segment] * s.markers[m].CornerInSegment(k);
  return out;
}

static int AxisIndex(char c) { return c == 'x' ? 0 : c == 'y' ? 1 : 2; }

static double Unwrap(double a, double hint) {
  return a + 2 * M_PI * std::round((hint - a) / (2 * M_PI));
}

Eigen::Vector3d MatrixToEuler3(const std::string& order, const Eigen::Matrix3d& R,
                               const Eigen::Vector3d& hint) {
  // Eigen's eulerAngles(a0, a1, a2) returns e with R = R_a0(e0)·R_a1(e1)·R_a2(e2), which is
  // our intrinsic convention.
  const Eigen::Vector3d e =
      R.eulerAngles(AxisIndex(order[0]), AxisIndex(order[1]), AxisIndex(order[2]));
  Eigen::Vector3d alt;
  if (order[0] == order[2]) {
    alt = Eigen::Vector3d(e[0] + M_PI, -e[1], e[2] + M_PI);
  } else {
    alt = Eigen::Vector3d(e[0] + M_PI, M_PI - e[1], e[2] + M_PI);
  }
  // At gimbal lock (middle angle 0 or pi for a proper order, +-pi/2 for a Cardan one) only a
  // combination of the first and third angles is defined: keep the first at the hint and
  // give the third what remains, so that a pose near the lock does not jump.
  const double lock = order[0] == order[2] ? std::abs(std::sin(e[1])) : std::abs(std::cos(e[1]));
  if (lock < 1e-7) {
    const Eigen::Matrix3d rest = (AxisRotation<double>(order[0], hint[0]) *
                                  AxisRotation<double>(order[1], e[1])).transpose() * R;
    const int k = AxisIndex(order[2]);
    const double third = std::atan2(rest((k + 2) % 3, (k + 1) % 3), rest((k + 1) % 3, (k + 1) % 3));
    return Eigen::Vector3d(hint[0], Unwrap(e[1], hint[1]), Unwrap(third, hint[2]));
  }
  Eigen::Vector3d best = e;
  double best_d = 1e300;
  for (const Eigen::Vector3d& c : {e, alt}) {
    Eigen::Vector3d u;
    for (int i = 0; i < 3; ++i) u[i] = Unwrap(c[i], hint[i]);
    const double d = (u - hint).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = u;
    }
  }
  return best;
}

void MotionToDofs(const Joint& j, const Eigen::Matrix3d& M, const double* hint, double* rot) {
  if (j.type == JointType::kHinge) {
    const Eigen::Quaterniond q(M);
    double a = 2 * std::atan2(q.vec().dot(j.axis), q.w());
    rot[0] = Unwrap(a, hint ? hint[0] : 0.0);
    return;
  }
  if (j.type == JointType::kSaddle) {
    // Complete the order with the remaining axis, decompose, and drop the third angle.
    std::string o = j.order;
    for (char c : std::string("xyz"))
      if (c != o[0] && c != o[1]) {
        o.push_back(c);
        break;
      }
    const Eigen::Vector3d h = hint ? Eigen::Vector3d(hint[0], hint[1], 0) : Eigen::Vector3d::Zero();
    const Eigen::Vector3d e = MatrixToEuler3(o, M, h);
    rot[0] = e[0];
    rot[1] = e[1];
    return;
  }
  const Eigen::Vector3d h = hint ? Eigen::Vector3d(hint[0], hint[1], hint[2]) : Eigen::Vector3d::Zero();
  const Eigen::Vector3d e = MatrixToEuler3(j.order, M, h);
  for (int i = 0; i < 3; ++i) rot[i] = e[i];
}

double RotationAngleBetween(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  return Eigen::AngleAxisd(A.transpose() * B).angle();
}

}  // namespace muybridge::ik
