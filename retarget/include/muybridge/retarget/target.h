// Retarget targets: a skeleton read from a glTF file's skin, a BVH file's hierarchy or a
// subject.json, and the output of a retargeted motion on it.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::retarget {

enum class TargetKind { kGltf, kBvh, kSubject };

struct Target {
  TargetKind kind = TargetKind::kSubject;
  std::filesystem::path path;
  ik::Skeleton skeleton;       // metres, world Y up
  double metres_per_unit = 1;  // the file's length unit
  // glTF only: the node of each skeleton joint, and world_from_parent of the skin's root
  // joint (the transform of the nodes above it; uniform scale `parent_scale`).
  std::vector<int> joint_nodes;
  Eigen::Quaterniond parent_rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d parent_translation = Eigen::Vector3d::Zero();  // file units
  double parent_scale = 1;
  // glTF only: where the skinned mesh's lowest point is in the rest pose (metres, world y,
  // every DOF zero), which is where the character's ground is (RetargetOptions).
  std::optional<double> rest_ground_y;
  // glTF only, per skeleton joint (or empty): points of the mesh it carries (the vertices
  // it weighs most on, at most 64 spread over them; link frame, metres), which the
  // retargeting keeps above the ground on the feet (RetargetOptions::target_soles).
  std::vector<std::vector<Eigen::Vector3d>> soles;
};

// By extension: .glb/.gltf (the first skin with the most joints; joints = the skin's
// joints, rest local transforms from their nodes; every joint a socket "zxy" without
// limits, the skin's top joint the free root), .bvh (bvh.h, BvhToSkeletonMotion's
// skeleton) or .json (ik::ReadSubject). Length units: a glTF or BVH skeleton whose rest
// pose is more than 10 units tall is read as centimetres (×0.01), a BVH with the CMU
// joint names (LHipJoint, LeftHip, ...) in CMU units (kCmuMetresPerUnit), otherwise metres.
// Throws muybridge::Error naming the file.
Target ReadTarget(const std::filesystem::path& path);

// A glTF target's own file (mesh, skin, materials, textures, its animations) with the
// motion added as the first animation, named `animation_name`: per joint a LINEAR rotation
// channel (unit quaternions x, y, z, w, sign-continuous), and the root joint's
// translation, in the file's units; accessor bounds written. Written as .glb, atomically.
void WriteGltfTarget(const std::filesystem::path& path, const Target& target,
                     const ik::Motion& motion, const std::string& animation_name);

}  // namespace muybridge::retarget
