// Retargeting: a motion of one skeleton (the source) transferred onto another (the target)
// with other proportions, rest poses, bone axes, joint types and joint counts.
//
// Rest-pose alignment. For a mapped pair (source joint s, target joint t) the source's
// world-space rotation relative to its rest pose, D_s = world_from_link_s · rest_world_s⁻¹,
// is given to the target in world space:
//   world_from_link_t = D_s · C_t · rest_world_t
// where rest_world is the link's world rotation in the skeleton's rest pose (every DOF zero)
// and C_t is the rest-pose correction: the smallest rotation that turns the target's rest
// bone (from t to its first mapped descendant) onto the source's rest bone (between the
// joints mapped to them), so that a T-pose drives an A-pose, and a bone along x drives a
// bone along y. A mapped leaf's bone is taken to continue along its own offset; unmapped
// joints take C of their nearest mapped ancestor, the joint mapped from the source root
// identity. Local rotations follow down the tree from the parents' achieved rotations and
// are projected onto the target's DOFs (ik::MotionToDofs: a hinge keeps the rotation's
// component about its axis, saddles and sockets their Euler angles, continuous from frame
// to frame), then clamped to the limits. Unmapped target joints keep their rest pose.
//
// Root motion. The target joint mapped from the source root follows the source root's
// position scaled by the ratio of leg lengths (the mean over the map's feet of the bone
// lengths from the foot up to below the pelvis or the first branching joint), or without
// feet by the ratio of rest hip heights (height above the lowest joint in the rest pose),
// the target's root translation chosen to put it there.
// `in_place` removes the horizontal travel afterwards.
//
// Foot contacts. A source foot is in contact while its height above its lowest point in the
// clip and its horizontal speed are below thresholds. During each contact interval the
// target foot (JointMap::feet) is held at its mean position by a Ceres IK over the target
// leg (the chain from the foot's parent up, at most `plant_chain` joints, stopping at the
// joint mapped from the source root and at any joint with several children) whose other
// residuals keep the DOFs close to the transferred ones (minimal motion), within the
// limits; it eases in and out over `blend_frames`. The same IK turns the foot itself level
// (RetargetOptions::level_weight), and in any frame keeps the foot's sole points above the
// ground (RetargetOptions::target_soles).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::retarget {

// Source joint name -> target joint name, plus the feet.
struct JointMap {
  std::map<std::string, std::string> joints;
  // (source foot, target foot): contacts are detected on the source joint's origin and the
  // target joint's origin is planted during them. Empty: no planting.
  std::vector<std::pair<std::string, std::string>> feet;

  // Throws muybridge::Error("<where>: ...") naming every joint that does not exist in its
  // skeleton, or a target joint mapped twice.
  void Validate(const ik::Skeleton& source, const ik::Skeleton& target,
                const std::string& where) const;
};

// A map file: a JSON object {"source_joint": "target_joint", ...}. The reserved key
// "_feet" names the feet: an object {"source_foot": "target_foot"} or a list of source
// joints (each planted on the joint it maps to); other keys starting with "_" are
// comments. Throws Error naming the file.
JointMap ReadJointMap(const std::filesystem::path& path);
// Joints with the same name in both skeletons; feet: none.
JointMap MatchByName(const ik::Skeleton& source, const ik::Skeleton& target);
// Of the *.json maps in `folder`, the one whose every source joint is in `source` and every
// target joint in `target` (the most joints if several); std::nullopt when none fits or the
// folder is absent. `chosen` receives its path.
std::optional<JointMap> FindMap(const std::filesystem::path& folder, const ik::Skeleton& source,
                                const ik::Skeleton& target, std::filesystem::path* chosen);

// Where the shipped maps (retarget/maps/*.json) are looked for, in order: the folder named
// by the environment variable MUYBRIDGE_MAPS_DIR, the source tree's retarget/maps (compiled
// in), then beside the program: <bin>/maps and <bin>/../share/muybridge/maps (where
// `cmake --install` puts them).
std::vector<std::filesystem::path> MapSearchPath();

struct RetargetOptions {
  bool in_place = false;  // remove the root's horizontal travel (keep it over the origin)
  bool plant = true;      // keep target feet planted during source contacts (--no-plant: off)
  double fps = 0;         // output rate; 0: the source's. Otherwise resampled (slerp).
  // Contact detection on the source feet (metres, metres per second).
  double contact_height = 0.05;  // above the foot's lowest height in the clip
  double contact_speed = 0.5;    // horizontal speed
  int min_contact_frames = 2;    // shorter runs are not contacts (but at the clip's ends)
  // A source moving in place (its low feet sliding together, faster than contact_speed:
  // a treadmill, a take whose rig cannot follow the subject) is first moved into the frame
  // of that moving ground, so that it travels and its contacts are found (retarget.cc).
  bool ground_from_feet = true;
  int plant_chain = 4;         // joints of the leg the foot IK may move (from the foot up)
  double plant_weight = 1000;  // residual weight of the foot position, per metre
  double motion_weight = 1;    // residual weight of a DOF's change, per radian
  // During a contact the planted foot is also turned level (its rest-pose up direction
  // onto world up, as it stands in the target's rest pose), easing in and out with the
  // plant: a fox's paw planted for a horse's fetlock would otherwise tilt with the horse's
  // pastern and put its toes into the ground. Residual weight per radian; 0: off.
  double level_weight = 10;
  int blend_frames = 3;        // frames on each side of a contact over which IK eases in/out
  // Root position scale; 0: the ratio of leg lengths (or hip heights, without feet).
  double root_scale = 0;
  // Shift the root vertically, by one offset over the take, so that during the source's
  // contacts the target's feet stand on the ground (y = 0) as high as they do in the
  // target's rest pose (above its lowest joint or body corner), raised by the source foot's
  // height above its lowest in the clip times root_scale; planting then holds each foot at
  // that height (RetargetSummary::ground_offset_m). Without it a target whose legs stand at
  // other angles than the source's, or whose foot joints sit elsewhere on the foot, floats
  // above the ground or sinks into it.
  bool align_ground = true;
  // Where the target's rest pose (every DOF zero) meets the ground, as a world y in metres
  // (a glTF character's lowest skinned vertex: Target::rest_ground_y); NaN: its lowest joint
  // or body corner.
  double target_ground_y = std::numeric_limits<double>::quiet_NaN();
  // Per target joint (or empty): points of its body in its link frame (metres) that must not
  // go below the ground, a glTF character's paw pads (Target::soles). With planting on, a
  // foot whose sole would dip into the ground in any frame is lifted by the same IK (a
  // one-sided residual of plant_weight per metre below).
  std::vector<std::vector<Eigen::Vector3d>> target_soles;
  bool IsValid(std::string* error) const;
};

struct RetargetSummary {
  double root_scale = 1;  // used
  int mapped_joints = 0;
  int contact_intervals = 0;           // over all feet
  int contact_frames = 0;              // (foot, frame) pairs
  double foot_skate_mm = 0;            // DESIGN.md §6, on the output
  double foot_skate_unplanted_mm = 0;  // the same before planting
  int clamped_dofs = 0;                // (frame, DOF) pairs the limits clamped
  // (frame, DOF) pairs outside the target's limits in the output; std::nullopt when the
  // target has no limits (every DOF within [-π, π]).
  std::optional<int> joint_limit_violations;
  double max_plant_error_mm = 0;  // largest foot distance from its plant during contacts
  double ground_offset_m = 0;     // the vertical root shift of align_ground (metres)
  // The ground velocity of a source moving in place (m/s; zero when it travels itself).
  Eigen::Vector3d source_ground_velocity = Eigen::Vector3d::Zero();
};

// The source motion on the target skeleton (a DOF vector of target.num_dofs() per frame).
// Throws Error for an invalid map or options, or a motion that does not fit the source.
ik::Motion RetargetMotion(const ik::Skeleton& source, const ik::Motion& source_motion,
                          const ik::Skeleton& target, const JointMap& map,
                          const RetargetOptions& options, RetargetSummary* summary);

// The contact intervals of a source foot: [first, last] indices into motion.poses.
std::vector<std::pair<int, int>> DetectContacts(const ik::Skeleton& s, const ik::Motion& m,
                                                int foot_joint, const RetargetOptions& options);

// DESIGN.md §6 foot_skate_mm of `m` on skeleton `s` for the given feet (joint indices) and
// their contact intervals (indices into m.poses).
double FootSkateMm(const ik::Skeleton& s, const ik::Motion& m, const std::vector<int>& feet,
                   const std::vector<std::vector<std::pair<int, int>>>& contacts);

}  // namespace muybridge::retarget
