// Scenes: the subject (skeleton, boxes, tag plates) and its motion in closed form.
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

#include "horse.h"
#include "human.h"
#include "scene_building.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/synth/synth.h"

namespace muybridge::synth {
namespace {

// The lecture notes' leg (hip socket 3 + knee 1 + ankle 1 = 5 DOF) on a free pelvis. The
// subject faces +z with y up, so its left is +x; it is a left leg. Rest pose: standing
// straight, every link frame aligned with the world.
//   hip   "zxy": z abduction (+), x flexion (-: the thigh swings forward), y rotation
//   knee  hinge about x: flexion (+: the shank swings back)
//   ankle hinge about x: plantarflexion (+: toes down)
Scene MakeLegScene() {
  Scene scene;
  ik::Skeleton& s = scene.subject;
  s.name = "leg";
  s.tag_family = "tag36h11";

  ik::Joint pelvis = MakeJoint("pelvis", -1, ik::JointType::kFree, Eigen::Vector3d::Zero());
  pelvis.order = "zxy";
  pelvis.limits = {LimitDeg(-30, 30), LimitDeg(-30, 30), LimitDeg(-180, 180)};
  pelvis.body.center = Eigen::Vector3d(0, 0, 0);
  pelvis.body.size = Eigen::Vector3d(0.30, 0.15, 0.20);

  ik::Joint hip = MakeJoint("hip", 0, ik::JointType::kSocket, Eigen::Vector3d(0.09, -0.06, 0));
  hip.order = "zxy";
  hip.limits = {LimitDeg(-30, 45), LimitDeg(-120, 30), LimitDeg(-45, 45)};
  hip.body.center = Eigen::Vector3d(0, -0.225, 0);
  hip.body.size = Eigen::Vector3d(0.13, 0.38, 0.13);

  ik::Joint knee = MakeJoint("knee", 1, ik::JointType::kHinge, Eigen::Vector3d(0, -0.45, 0));
  knee.axis = Eigen::Vector3d::UnitX();
  knee.limits = {LimitDeg(0, 140)};
  knee.body.center = Eigen::Vector3d(0, -0.21, 0);
  knee.body.size = Eigen::Vector3d(0.11, 0.36, 0.11);

  ik::Joint ankle = MakeJoint("ankle", 2, ik::JointType::kHinge, Eigen::Vector3d(0, -0.42, 0));
  ankle.axis = Eigen::Vector3d::UnitX();
  ankle.limits = {LimitDeg(-30, 50)};
  ankle.body.center = Eigen::Vector3d(0, -0.04, 0.055);
  ankle.body.size = Eigen::Vector3d(0.11, 0.09, 0.22);

  s.joints = {pelvis, hip, knee, ankle};

  // Tags: four per segment, ids from 0, each plate (10/8 of the tag) inside its face.
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  // Pelvis 0.30 x 0.15 x 0.20: 9 cm tags front, back, left, right.
  AddTag(&s, 0, 0.09, Eigen::Vector3d(0, 0, 0.10), Z, Y);
  AddTag(&s, 0, 0.09, Eigen::Vector3d(0, 0, -0.10), -Z, Y);
  AddTag(&s, 0, 0.09, Eigen::Vector3d(0.15, 0, 0), X, Y);
  AddTag(&s, 0, 0.09, Eigen::Vector3d(-0.15, 0, 0), -X, Y);
  // Thigh 0.13 wide: 9 cm tags, front and back higher than the sides.
  AddTag(&s, 1, 0.09, Eigen::Vector3d(0, -0.19, 0.065), Z, Y);
  AddTag(&s, 1, 0.09, Eigen::Vector3d(0.065, -0.26, 0), X, Y);
  AddTag(&s, 1, 0.09, Eigen::Vector3d(0, -0.19, -0.065), -Z, Y);
  AddTag(&s, 1, 0.09, Eigen::Vector3d(-0.065, -0.26, 0), -X, Y);
  // Shank 0.11 wide: 8 cm tags.
  AddTag(&s, 2, 0.08, Eigen::Vector3d(0, -0.17, 0.055), Z, Y);
  AddTag(&s, 2, 0.08, Eigen::Vector3d(0.055, -0.24, 0), X, Y);
  AddTag(&s, 2, 0.08, Eigen::Vector3d(0, -0.17, -0.055), -Z, Y);
  AddTag(&s, 2, 0.08, Eigen::Vector3d(-0.055, -0.24, 0), -X, Y);
  // Foot 0.11 x 0.09 x 0.22: 8 cm on top (upright towards the toes), 7 cm on the sides
  // and the toe.
  AddTag(&s, 3, 0.08, Eigen::Vector3d(0, 0.005, 0.08), Y, Z);
  AddTag(&s, 3, 0.07, Eigen::Vector3d(0.055, -0.04, 0.06), X, Y);
  AddTag(&s, 3, 0.07, Eigen::Vector3d(-0.055, -0.04, 0.06), -X, Y);
  AddTag(&s, 3, 0.07, Eigen::Vector3d(0, -0.04, 0.165), Z, Y);
  s.Validate("scene 'leg'");

  // Stepping in place, period 1.2 s. lift(φ) rises from 0 (foot down) to 1 (knee up) and
  // stays near 0 for a while around φ = 0, so the foot rests on the ground.
  const double period = 1.2;
  scene.period_s = period;
  scene.feet = {"ankle"};
  const int nd = s.num_dofs();
  auto shape = [period, nd](double t, double pelvis_height) {
    const double phi = 2 * M_PI * t / period;
    auto lift = [](double a) {
      const double h = 0.5 * (1 - std::cos(a));
      return h * h;
    };
    const double l = lift(phi);
    Eigen::VectorXd q = Eigen::VectorXd::Zero(nd);
    // Pelvis: sways sideways and forward a little, rises as the leg lifts, rolls and yaws.
    q[0] = 0.02 * std::sin(phi);
    q[1] = pelvis_height + 0.02 * l;
    q[2] = 0.015 * std::sin(phi);
    q[3] = 3 * kDeg * std::sin(phi);        // pelvis.z (roll)
    q[4] = 2 * kDeg * std::sin(2 * phi);    // pelvis.x (tilt)
    q[5] = 6 * kDeg * std::sin(phi + 0.3);  // pelvis.y (yaw)
    // Hip (z, x, y), knee, ankle. The knee leads the hip a little so that the foot clears
    // the ground; the ankle keeps the foot flat while it is down and points the toes in
    // the air.
    const double hip_x = -45 * kDeg * l + 4 * kDeg * std::sin(phi);
    const double knee = 4 * kDeg + 85 * kDeg * lift(phi + 0.35);
    q[6] = 4 * kDeg + 3 * kDeg * std::sin(phi);         // hip.z
    q[7] = hip_x;                                       // hip.x
    q[8] = 6 * kDeg * std::sin(phi + 0.5);              // hip.y
    q[9] = knee;                                        // knee.angle
    q[10] = -(1 - l) * (hip_x + knee) + 15 * kDeg * l;  // ankle.angle
    return q;
  };

  // The pelvis height puts the lowest point of the foot 2 mm above the ground over a cycle.
  std::vector<Eigen::VectorXd> cycle;
  for (int i = 0; i < 480; ++i) cycle.push_back(shape(period * i / 480.0, 0.0));
  Eigen::Vector3d lo, hi;
  BodyExtent(s, cycle, &lo, &hi);
  const double pelvis_height = 0.002 - lo.y();
  scene.pose_at = [shape, pelvis_height](double t) { return shape(t, pelvis_height); };

  lo.y() += pelvis_height;
  hi.y() += pelvis_height;
  scene.volume_center = 0.5 * (lo + hi);
  scene.volume_radius = 0.5 * (hi - lo).norm();
  return scene;
}

}  // namespace

std::vector<std::string> AvailableScenes() {
  return {"leg", "human-walk", "human-run", "human-rom", "horse-gallop"};
}

Scene MakeScene(const std::string& name, const SceneOptions& options) {
  const bool human = name == "human-walk" || name == "human-run";
  if (!options.bvh.empty() && !human)
    throw Error("scene '" + name + "' cannot be driven from a BVH file (human-walk, human-run can)");
  if (name == "leg") return MakeLegScene();
  if (name == "horse-gallop") return MakeHorseGallopScene(options.travel);
  if (human && !options.bvh.empty()) return MakeHumanBvhScene(name, options.bvh, options.travel);
  if (name == "human-walk") return MakeHumanScene(HumanGait::kWalk, options.travel);
  if (name == "human-run") return MakeHumanScene(HumanGait::kRun, options.travel);
  if (name == "human-rom") return MakeHumanRomScene();  // in place: no travel
  std::string list;
  for (const auto& n : AvailableScenes()) list += (list.empty() ? "" : ", ") + n;
  throw Error("unknown scene '" + name + "'; available: " + list);
}

Scene MakeScene(const std::string& name) { return MakeScene(name, SceneOptions{}); }

Scene MakeScene(const std::string& name, const std::filesystem::path& bvh) {
  SceneOptions options;
  options.bvh = bvh;
  return MakeScene(name, options);
}

}  // namespace muybridge::synth
