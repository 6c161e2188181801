// The human scenes (private to the module; scene.cc dispatches to them, the tests read
// them): human-walk and human-run in closed form, or a BVH recording retargeted onto the
// same skeleton; human-rom, the same subject's range-of-motion trial (human_rom.cc). See human.cc
// for the proportions, the gait numbers and their sources.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "muybridge/synth/synth.h"

namespace muybridge::synth {

enum class HumanGait { kWalk, kRun };

// The gait's numbers (human.cc), for the tests.
struct HumanGaitInfo {
  double period_s = 0;  // one stride (two steps)
  double speed = 0;     // m/s
  double duty = 0;      // stance fraction of a stride, per foot
};
HumanGaitInfo GaitInfo(HumanGait gait);

// The human skeleton (21 joints: pelvis free root, spine, chest, neck, head, clavicle_l/r,
// shoulder_l/r, elbow_l/r, wrist_l/r, hip_l/r, knee_l/r, ankle_l/r, toe_l/r) with its
// boxes and tags, standing in its rest pose (all DOFs 0) with the pelvis at the origin.
ik::Skeleton HumanSkeleton(const std::string& name);

// travel = false: walking or running in place, as on a treadmill (the ground under the
// stance foot moves backwards at the gait's speed), for the ring rig. travel = true: the
// pelvis advances along +z at the gait's speed and stance feet stand still.
Scene MakeHumanScene(HumanGait gait, bool travel);

// The human driven by a BVH recording (CMU skeleton naming, as in ../shared/data/bvh):
// pose_at(t) interpolates the retargeted clip (it holds its last frame; period_s = 0).
// `name` is the subject's name (human-walk or human-run: the recording decides the gait). travel =
// false removes the root's mean horizontal velocity (the subject walks in place around the clip's
// start); true keeps the recorded path. Throws Error naming the file when it cannot be read or
// lacks the joints it needs.
Scene MakeHumanBvhScene(const std::string& name, const std::filesystem::path& bvh, bool travel);

// The range-of-motion trial (human_rom.cc): the human-walk subject (the same skeleton, name
// included, so that a take of each with the same --seed and --subject-error has the same
// truth/subject.json) standing at the origin and moving every joint through most of its
// limits, in every DOF, one leg at a time with the other foot planted. Periodic (period_s).
Scene MakeHumanRomScene();

// Frames the scene's volume for the poses: the centre of their bodies' extent and the
// smallest radius that keeps every body corner in the images of an 8-camera ring (16:9 and
// 4:3), as horse.cc frames the horse. Travelling, the volume is the body's, not its path's
// (the line rig lays its track along the path and keeps volume_radius as the subject's size):
// the poses are framed with the root held at its first horizontal position.
void FrameVolume(std::vector<Eigen::VectorXd> poses, bool travel, Scene* scene);

}  // namespace muybridge::synth
