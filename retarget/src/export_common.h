// Helpers shared by the glTF and BVH writers (private to retarget).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <string>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::retarget::internal {

// Throws Error(path, ...) unless the skeleton is valid and the motion non-empty, with one
// finite pose of Skeleton::num_dofs() per strictly increasing, non-negative frame number
// and fps > 0.
inline void CheckExportInput(const std::filesystem::path& path, const ik::Skeleton& s,
                             const ik::Motion& m) {
  s.Validate(path.string());
  if (m.poses.empty()) throw Error(path, "the motion has no frames");
  if (m.frames.size() != m.poses.size())
    throw Error(path, "the motion has " + std::to_string(m.frames.size()) + " frame numbers for " +
                          std::to_string(m.poses.size()) + " poses");
  if (!(m.fps > 0) || !std::isfinite(m.fps)) throw Error(path, "the motion's fps is not positive");
  if (m.frames.front() < 0) throw Error(path, "frame numbers must not be negative");
  const int n = s.num_dofs();
  for (size_t i = 0; i < m.poses.size(); ++i) {
    if (m.poses[i].size() != n)
      throw Error(path, "frame " + std::to_string(m.frames[i]) + " has " +
                            std::to_string(m.poses[i].size()) + " DOFs, skeleton '" + s.name +
                            "' has " + std::to_string(n));
    if (!m.poses[i].allFinite())
      throw Error(path, "frame " + std::to_string(m.frames[i]) + " has a non-finite DOF");
    if (i > 0 && m.frames[i] <= m.frames[i - 1])
      throw Error(path, "frame numbers must increase (" + std::to_string(m.frames[i - 1]) +
                            " then " + std::to_string(m.frames[i]) + ")");
  }
}

// parent_from_link rotation of joint j in pose `dofs`: rest_rotation·M(dofs).
inline Eigen::Matrix3d LocalRotation(const ik::Skeleton& s, int j, const Eigen::VectorXd& dofs) {
  const ik::Joint& joint = s.joints[j];
  return joint.rest_rotation.normalized().toRotationMatrix() *
         ik::JointMotion<double>(joint, dofs.data() + s.dof_offset(j));
}

}  // namespace muybridge::retarget::internal
