// Private helpers for building scenes (scene.cc, horse.cc, human.cc): limits in degrees,
// joints, tags on box faces, the extent of the bodies over a motion, and the perturbed
// subject of --subject-error.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "muybridge/ik/kinematics.h"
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

// The true subject of `--subject-error PCT` (DESIGN.md §3): a copy of `s` whose segments
// are scaled and whose markers are moved, drawn from SplitMix64 seeded by `seed`.
//  - Lengths: each segment (link) j draws a factor f_j uniform in [1 - pct/100,
//    1 + pct/100]; the offsets of j's child joints, j's box (centre and size) and its
//    markers' positions are scaled by f_j about j's origin, so the bodies follow the bones
//    and a tag stays on its face. Mirror pairs share one factor (a person's left and right
//    legs are the same length): joints whose names differ only by a "_l"/"_r" suffix
//    (human) or a leading 'l'/'r' before a two-letter prefix such as "lf_"/"rf_" (horse).
//  - Markers: each tag then slides in its own plane (tag x, y) by a uniform draw in a disc
//    of radius pct/100 x the segment's size (its box's longest edge; else its longest child
//    offset), clamped per axis so that a tag lying within its box face stays within it.
//    Orientations, tag ids and sizes, joint axes, rest rotations and limits are unchanged.
// pct = 0 returns `s` unchanged. Throws Error unless 0 <= pct < 100.
// The motion is not adapted: posed with the template's DOFs, a perturbed subject's feet
// sit up to pct % of the leg length above or below the ground (AdaptMotionToSubject).
ik::Skeleton PerturbSubject(const ik::Skeleton& s, double pct, unsigned seed);

// The lowest world height (y) of the corners of box `b` of a segment at world_from_link.
double LowestBoxCorner(const ik::Box& b, const ik::Frame<double>& world_from_link);

// The poses of `pose_at` (the template's motion) re-posed for `subject` (PerturbSubject of
// `template_subject`) so that its feet stand where the template's do: at every time the
// root segment keeps the template's world frame, and each foot of `feet` the template's
// world orientation and position with its sole (the lowest corner of its box) at the
// template's sole height, as far as the subject's legs reach within their limits; the other
// DOFs move as little as possible from the template's (Ceres IK with the minimal-motion
// term, started from the template's pose: deterministic, and safe to call from several
// threads). A longer-legged subject then bends its legs instead of sinking its feet into
// the ground.
std::function<Eigen::VectorXd(double)> AdaptMotionToSubject(
    const ik::Skeleton& template_subject, const ik::Skeleton& subject,
    const std::vector<std::string>& feet, std::function<Eigen::VectorXd(double)> pose_at);

}  // namespace muybridge::synth
