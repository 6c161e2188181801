// BVH import: a motion-capture recording (HIERARCHY + MOTION) as a motion source or a
// retarget target (DESIGN.md §1: retarget owns BVH import; datasets-synthetic reads BVH
// through it to drive its human with `synth --bvh`).
//
// A BVH file's rotation channels are read as intrinsic rotations in the order they are
// listed, acting on column vectors: CHANNELS Zrotation Yrotation Xrotation gives
// parent_from_joint rotation R = Rz(z)·Ry(y)·Rx(x), the reading Blender, MotionBuilder and
// the CMU database use (and the one WriteBvh writes).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::retarget {

struct BvhJoint {
  std::string name;
  int parent = -1;                                   // index into BvhClip::joints; -1: root
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // in the parent's frame, file units
  // As listed: "Xposition" ... "Zrotation" (case as in the file is accepted, stored as here).
  std::vector<std::string> channels;
  int first_channel = 0;  // column of its first channel in BvhClip::values
  bool has_end_site = false;
  Eigen::Vector3d end_site = Eigen::Vector3d::Zero();  // in this joint's frame, file units
};

struct BvhClip {
  std::vector<BvhJoint> joints;  // in file order (parents before children)
  double frame_time = 0;         // seconds
  Eigen::MatrixXd values;        // frames x channels, as in the file (degrees, file units)

  int num_frames() const { return static_cast<int>(values.rows()); }
  int Find(const std::string& name) const;  // -1 when absent
  // parent_from_joint at a frame: rotation from the joint's rotation channels (identity
  // without any), translation = offset + its position channels (file units).
  Eigen::Quaterniond LocalRotation(int frame, int joint) const;
  Eigen::Vector3d LocalTranslation(int frame, int joint) const;
};

// Throws muybridge::Error naming the file (and the line) for anything malformed: a missing
// HIERARCHY/MOTION section, unbalanced braces, an unknown channel, a frame row with the
// wrong number of values, a non-number.
BvhClip ReadBvh(const std::filesystem::path& path);

// The clip as a Skeleton and a Motion in metres (file units times `metres_per_unit`):
// the root becomes a free joint, every other joint with rotation channels a socket whose
// Euler order is its channel order (lower-case letters, e.g. "zyx"), joints without
// rotation channels a socket held at zero by limits [0, 0]; offsets scaled, rest rotations
// identity, no limits otherwise (±π), no markers, no bodies. Joint names are kept. End
// sites become no joints. Motion::fps = 1 / frame_time, frames 0..n-1.
void BvhToSkeletonMotion(const BvhClip& clip, double metres_per_unit, ik::Skeleton* skeleton,
                         ik::Motion* motion);

// CMU database units: 1 unit = (1.0 / 0.45) × 2.54 cm.
constexpr double kCmuMetresPerUnit = 0.0254 / 0.45;

}  // namespace muybridge::retarget
