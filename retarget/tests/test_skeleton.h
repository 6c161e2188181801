// A small skeleton and motion for the export tests and the sample clip: a free root, a
// socket, two hinges, every joint with a Box body and non-trivial rest rotations.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::retarget::testing {

inline ik::Box MakeBox(const Eigen::Vector3d& center, const Eigen::Vector3d& size) {
  ik::Box b;
  b.center = center;
  b.size = size;
  return b;
}

// pelvis (free, zxy) -> hip (socket, zxy) -> knee (hinge about x) -> ankle (hinge, tilted).
inline ik::Skeleton TestSkeleton() {
  ik::Skeleton s;
  s.name = "test_leg";
  ik::Joint pelvis;
  pelvis.name = "pelvis";
  pelvis.type = ik::JointType::kFree;
  pelvis.order = "zxy";
  pelvis.limits.resize(3);
  pelvis.body = MakeBox({0, 0, 0}, {0.3, 0.15, 0.2});
  s.joints.push_back(pelvis);

  ik::Joint hip;
  hip.name = "hip";
  hip.parent = 0;
  hip.type = ik::JointType::kSocket;
  hip.order = "zxy";
  hip.limits.resize(3);
  hip.offset = {0.1, -0.05, 0.0};
  hip.rest_rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()));
  hip.body = MakeBox({0, -0.2, 0}, {0.08, 0.4, 0.08});
  s.joints.push_back(hip);

  ik::Joint knee;
  knee.name = "knee";
  knee.parent = 1;
  knee.type = ik::JointType::kHinge;
  knee.axis = Eigen::Vector3d::UnitX();
  knee.limits.resize(1);
  knee.offset = {0.0, -0.4, 0.0};
  knee.rest_rotation = Eigen::Quaterniond(Eigen::AngleAxisd(-0.2, Eigen::Vector3d::UnitZ()));
  knee.body = MakeBox({0, -0.2, 0}, {0.07, 0.4, 0.07});
  s.joints.push_back(knee);

  ik::Joint ankle;
  ankle.name = "ankle";
  ankle.parent = 2;
  ankle.type = ik::JointType::kHinge;
  ankle.axis = Eigen::Vector3d(1, 0, 0.3).normalized();
  ankle.limits.resize(1);
  ankle.offset = {0.0, -0.4, 0.0};
  ankle.rest_rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0, 1, 1).normalized()));
  ankle.body = MakeBox({0, -0.03, 0.06}, {0.08, 0.05, 0.2});
  s.joints.push_back(ankle);
  return s;
}

// 30 stored frames, numbered 0..31 with frames 10 and 11 left out (as flagged frames are),
// at 30 fps. The root walks along z and turns more than a full turn about y, so that its
// quaternion would change sign without the continuity fix; the leg swings.
inline ik::Motion TestMotion(const ik::Skeleton& s) {
  ik::Motion m;
  m.fps = 30;
  for (int f = 0; f < 32; ++f) {
    if (f == 10 || f == 11) continue;
    const double t = f / m.fps;
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
    q[0] = 0.05 * std::sin(3 * t);
    q[1] = 0.9 + 0.03 * std::cos(6 * t);
    q[2] = 1.2 * t;
    const int root = s.dof_offset(0);
    q[root + 0] = 0.1 * std::sin(2 * t);   // pelvis z
    q[root + 1] = 0.05 * std::cos(2 * t);  // pelvis x
    q[root + 2] = 2.4 * M_PI * t;          // pelvis y: 1.28 turns over the clip
    const int hip = s.dof_offset(1);
    q[hip + 0] = 0.2 * std::sin(4 * t);
    q[hip + 1] = 0.6 * std::sin(5 * t);
    q[hip + 2] = 0.1 * std::cos(3 * t);
    q[s.dof_offset(2)] = 0.8 + 0.6 * std::sin(5 * t);  // knee
    q[s.dof_offset(3)] = 0.3 * std::sin(7 * t);        // ankle
    m.frames.push_back(f);
    m.poses.push_back(q);
  }
  return m;
}

}  // namespace muybridge::retarget::testing
