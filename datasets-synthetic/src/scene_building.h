// Private helpers for building scenes (scene.cc, horse.cc): limits in degrees, joints,
// tags on box faces, and the extent of the bodies over a motion.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "muybridge/ik/skeleton.h"

namespace muybridge::synth {

constexpr double kDeg = M_PI / 180;
// A tag is printed on a rigid plate this thick, glued to its box face: the marker pose
// (what truth reports and what is rendered) is the plate's front, this far off the face.
constexpr double kPlateThickness = 0.001;

inline ik::DofLimit LimitDeg(double lower, double upper) { return {lower * kDeg, upper * kDeg}; }

// Adds a tag (ids in order from 0) on the face of `segment`'s box whose outward normal is
// `normal` (a unit axis of the link frame), centred at `on_face` (a point of that face
// plane, link frame), with the upright tag's y axis along `up` (a unit axis in the face).
void AddTag(ik::Skeleton* s, int segment, double size, const Eigen::Vector3d& on_face,
            const Eigen::Vector3d& normal, const Eigen::Vector3d& up);

// A joint with no body; MakeJointWithBox also gives it a box (centre and size, link frame).
ik::Joint MakeJoint(const std::string& name, int parent, ik::JointType type,
                    const Eigen::Vector3d& offset);
ik::Joint MakeJointWithBox(const std::string& name, int parent, ik::JointType type,
                           const Eigen::Vector3d& offset, const Eigen::Vector3d& box_center,
                           const Eigen::Vector3d& box_size);

// The bounding box of all bodies over the poses (lo.y() is the lowest point).
void BodyExtent(const ik::Skeleton& s, const std::vector<Eigen::VectorXd>& poses,
                Eigen::Vector3d* lo, Eigen::Vector3d* hi);

}  // namespace muybridge::synth
