// Export of a solved motion: glTF 2.0 (a skinned mesh of the subject, one box per bone,
// with one animation holding every channel) and BVH.
//
// Both writers check their input first and throw muybridge::Error naming the output file
// when the motion is empty, a pose has the wrong number of DOFs or a non-finite value, the
// frame numbers are negative or do not increase, fps is not positive, or the skeleton is
// malformed (Skeleton::Validate). Both write atomically (a temporary name in the same
// folder, then rename): on any failure no output and no temporary file remains.
#pragma once

#include <filesystem>
#include <string>

#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::retarget {

struct GltfExportOptions {
  bool binary = true;  // .glb (true) or .gltf with the buffer embedded as a data URI
  bool IsValid(std::string* error) const;
};

// Writes the clip (glTF 2.0, metres, Y up as the world frame):
//  - one node per joint, named as the joint, holding its rest local transform: translation
//    = the joint offset (the root's: the first frame's root translation), rotation = the
//    joint's rest_rotation (the pose with every rotational DOF zero);
//  - a skin over all joints; inverse bind matrices = the inverses of the joints' world
//    transforms in that rest pose;
//  - one mesh, one box per joint (Joint::body, or a thin box from the joint to its first
//    child when the body is empty, or a 3 cm cube for a leaf), each rigidly skinned to its
//    joint; its node is a root node of the scene, not under a joint;
//  - one animation "take": per joint a LINEAR rotation channel (unit quaternions stored
//    x, y, z, w, signs made continuous) of rest_rotation·M(dofs), and the root's
//    translation; key times are frame/fps seconds from the motion's own frame numbers,
//    so frames left out of the motion (flagged) are interpolated over by the player.
// The format follows `options.binary`, whatever the extension of `path`.
void WriteGltfClip(const std::filesystem::path& path, const ik::Skeleton& s, const ik::Motion& m,
                   const GltfExportOptions& options);

// BVH (MotionBuilder, Blender): the skeleton's hierarchy with the rest offsets, lengths in
// CENTIMETRES (offsets and the root's positions), angles in degrees. The root has channels
// Xposition Yposition Zposition Zrotation Xrotation Yrotation (its OFFSET is zero; the
// positions are the root translation), every other joint Zrotation Xrotation Yrotation.
// BVH has no rest rotations or hinge axes, so each joint's channels hold its whole local
// rotation rest_rotation·M(dofs) as Euler angles R = Rz·Rx·Ry (intrinsic, column vectors,
// the BVH reading of that channel order), unwrapped from frame to frame for continuity; a
// BVH reader then reproduces the world poses exactly. A leaf joint gets an End Site at the
// far end of its body box (twice the box centre), or, without one, 5 cm on in the direction
// of the bone that leads into it. BVH frames are evenly spaced: the file holds every frame
// number from the motion's first to its last (Frame Time = 1/fps), and frames missing from
// the motion are filled by interpolation between their neighbours (slerp of each local
// rotation, linear position).
void WriteBvh(const std::filesystem::path& path, const ik::Skeleton& s, const ik::Motion& m);

}  // namespace muybridge::retarget
