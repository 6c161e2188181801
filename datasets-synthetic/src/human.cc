// The human scenes (issue 3): an adult on boxes with AprilTag plates, walking or running.
//
// Axes: the subject faces and travels along +z, y is up, its left is +x (as the leg
// scene). Rest pose: standing, arms down, every link frame aligned with the world.
// Rotation conventions (right-handed, about the link axes); the pelvis (free root) "yxz":
// heading, tilt, roll;
//   x rotations: + swings a hanging link backwards (and tips an upright link forwards);
//   hip, shoulder, spine, chest, neck sockets "zxy": z side bend / abduction (+ moves a
//   hanging link towards +x), x flexion, y axial rotation (+: turns left);
//   knee hinge about +x (+: flexion); elbow hinge about -x (+: flexion, forearm forward);
//   ankle saddle "xz" (x +: plantarflexion, toes down); toe hinge about -x (+: toes up);
//   wrist saddle "xz"; head saddle "xy" (nod, turn); clavicle saddle "zy" (elevation
//   for the left, protraction).
//
// Proportions for a 1.75 m adult, after the segment-length fractions of body height H in
// Winter's "Biomechanics and Motor Control of Human Movement" (thigh 0.245 H, shank
// 0.246 H, ankle height 0.039 H, foot 0.152 H, upper arm 0.186 H, forearm 0.146 H, hand
// 0.108 H): thigh and shank 0.43 m, ankle 0.07 m above the sole, hip joints 0.93 m,
// shoulders 1.44 m, top of the head 1.76 m; boxes a little bulkier than the limbs (a suit
// with pads), so that the tags are big enough for the cameras.
//
// Gaits (numbers within published ranges for adults, e.g. Perry's "Gait Analysis";
// Novacheck 1998 "The biomechanics of running"):
//   walk: 1.3 m/s, stride 1.0 s (cadence 120 steps/min), stride length 1.3 m, stance 60 %
//         of the stride per foot (two double supports of 10 %), heel strike with the foot
//         pitched 15° toes-up, foot flat from 8 % to 32 % of the stride, heel rise then
//         toe off at 60 % with the foot pitched 35° heel-up over its toes; pelvis bob
//         2.2 cm (highest at mid-stance), pelvis rotation ±5°, obliquity ±3°, side sway
//         ±1.5 cm; arms swing ±17° at the shoulder opposite to the legs, elbows 12-30°.
//   run:  3.5 m/s, stride 0.72 s (cadence 167 steps/min), stride length 2.52 m, stance
//         33 % per foot, so that 2 x 17 % of the stride (0.12 s each) is flight; a
//         mid-foot strike (8° toes-up), toe off with 45° heel-up; pelvis lowest at
//         mid-stance (bob 3.5 cm), trunk lean 7°, heel kick in swing; elbows bent 80-100°,
//         shoulders swing ±30°.
// Legs: each foot has a world-frame pose (rolling over the heel's edge, flat, then over the
// toes' line while in stance, so that whatever touches the ground stays still; a smooth
// swing between footprints otherwise); the thigh and shank come from a two-link IK from
// the hip to the ankle, the knee pointing forwards. The pelvis height is the highest that
// keeps both knees bent by at least a few degrees over the cycle, plus the bob.
#include "human.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <memory>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/retarget/bvh.h"
#include "muybridge/retarget/retarget.h"
#include "scene_building.h"

namespace muybridge::synth {
namespace {

using V = Eigen::Vector3d;

// Skeleton dimensions (metres).
constexpr double kPelvisToHipY = -0.07, kHipX = 0.09;
constexpr double kThigh = 0.43, kShank = 0.43;
constexpr double kAnkleHeight = 0.07;     // ankle joint above the sole
constexpr double kHeelBack = 0.06;        // the heel's edge behind the ankle
constexpr double kToeFront = 0.16;        // the toe joint ahead of the ankle (at the sole)
constexpr double kSoleClearance = 0.001;  // a planted sole's height
constexpr double kToeBoxHeight = 0.045;   // the toe box's height at the toe line

// Smoothstep (zero slopes at both ends) on [0, 1], clamped.
double Smooth(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * (3 - 2 * s);
}

struct Gait {
  double period = 1, speed = 1, duty = 0.6;
  double heel_pitch = 0;    // foot pitch at heel strike (radians, +: toes down)
  double flat_start = 0.1;  // fraction of stance where the foot is flat
  double heel_rise = 0.5;   // fraction of stance where the heel starts to rise
  double toe_pitch = 0;     // foot pitch at toe off
  double lift = 0.1;        // swing lift of the ankle
  double lift_peak = 0.5;   // where in the swing the lift peaks (0..1)
  double foot_x = 0.09;     // feet off the midline
  double knee_min = 0;      // radians, the straightest knee the pelvis height allows
  double bob = 0;           // pelvis vertical half-amplitude
  bool low_at_midstance = false;
  double stance_shift = 0;  // mid-stance ankle ahead of the pelvis (m)
  double lean = 0, pelvis_yaw = 0, pelvis_roll = 0, sway = 0;
  double shoulder_swing = 0, shoulder_back = 0, elbow_base = 0, elbow_swing = 0;
};

Gait MakeGait(HumanGait g) {
  Gait p;
  if (g == HumanGait::kWalk) {
    p.period = 1.0;
    p.speed = 1.3;
    p.duty = 0.60;
    p.heel_pitch = -15 * kDeg;
    p.flat_start = 0.08 / 0.60;
    p.heel_rise = 0.32 / 0.60;
    p.toe_pitch = 35 * kDeg;
    p.lift = 0.10;
    p.lift_peak = 0.35;
    p.foot_x = 0.09;
    p.knee_min = 4 * kDeg;
    p.bob = 0.012;
    p.low_at_midstance = false;
    p.stance_shift = -0.08;
    p.lean = 2 * kDeg;
    p.pelvis_yaw = 5 * kDeg;
    p.pelvis_roll = 3 * kDeg;
    p.sway = 0.015;
    p.shoulder_swing = 17 * kDeg;
    p.shoulder_back = 3 * kDeg;
    p.elbow_base = 20 * kDeg;
    p.elbow_swing = 9 * kDeg;
  } else {
    p.period = 0.72;
    p.speed = 3.5;
    p.duty = 0.30;
    p.heel_pitch = -8 * kDeg;
    p.flat_start = 0.15;
    p.heel_rise = 0.30;
    p.toe_pitch = 45 * kDeg;
    p.lift = 0.22;
    p.lift_peak = 0.35;
    p.foot_x = 0.085;
    p.knee_min = 14 * kDeg;
    p.bob = 0.0175;
    p.low_at_midstance = true;
    p.stance_shift = -0.10;
    p.lean = 7 * kDeg;
    p.pelvis_yaw = 6 * kDeg;
    p.pelvis_roll = 3 * kDeg;
    p.sway = 0.008;
    p.shoulder_swing = 30 * kDeg;
    p.shoulder_back = 8 * kDeg;
    p.elbow_base = 90 * kDeg;
    p.elbow_swing = 12 * kDeg;
  }
  return p;
}

ik::Joint Socket(const std::string& name, int parent, const V& offset, const V& center,
                 const V& size, ik::DofLimit z, ik::DofLimit x, ik::DofLimit y) {
  ik::Joint j = MakeJointWithBox(name, parent, ik::JointType::kSocket, offset, center, size);
  j.order = "zxy";
  j.limits = {z, x, y};
  return j;
}
ik::Joint Saddle(const std::string& name, int parent, const V& offset, const V& center,
                 const V& size, const std::string& order, ik::DofLimit a, ik::DofLimit b) {
  ik::Joint j = MakeJointWithBox(name, parent, ik::JointType::kSaddle, offset, center, size);
  j.order = order;
  j.limits = {a, b};
  return j;
}
ik::Joint Hinge(const std::string& name, int parent, const V& offset, const V& center,
                const V& size, const V& axis, ik::DofLimit l) {
  ik::Joint j = MakeJointWithBox(name, parent, ik::JointType::kHinge, offset, center, size);
  j.axis = axis;
  j.limits = {l};
  return j;
}

// A mirror: the left limit (lo, hi) of a DOF whose sign flips for the right side.
ik::DofLimit Mirror(double side, double lo_deg, double hi_deg) {
  return side > 0 ? LimitDeg(lo_deg, hi_deg) : LimitDeg(-hi_deg, -lo_deg);
}

}  // namespace

ik::Skeleton HumanSkeleton(const std::string& name) {
  const V X = V::UnitX(), Y = V::UnitY(), Z = V::UnitZ();
  ik::Skeleton s;
  s.name = name;
  s.tag_family = "tag36h11";
  // Trunk. Pelvis 0.30 x 0.20 x 0.20 around the root, lumbar (spine) 0.28 x 0.18 x 0.18,
  // thorax (chest) 0.30 x 0.23 x 0.20, a collar-like neck, the head 0.16 x 0.18 x 0.19.
  ik::Joint pelvis = MakeJointWithBox("pelvis", -1, ik::JointType::kFree, V::Zero(), V(0, 0, 0),
                                      V(0.30, 0.20, 0.20));
  pelvis.order = "yxz";  // heading, tilt (+: forwards), roll (+: the right side drops)
  pelvis.limits = {LimitDeg(-180, 180), LimitDeg(-45, 60), LimitDeg(-30, 30)};
  s.joints.push_back(pelvis);  // 0
  s.joints.push_back(Socket("spine", 0, V(0, 0.08, 0), V(0, 0.09, 0), V(0.28, 0.18, 0.18),
                            LimitDeg(-25, 25), LimitDeg(-25, 45), LimitDeg(-30, 30)));  // 1
  s.joints.push_back(Socket("chest", 1, V(0, 0.18, 0), V(0, 0.105, 0), V(0.30, 0.23, 0.20),
                            LimitDeg(-20, 20), LimitDeg(-20, 30), LimitDeg(-30, 30)));  // 2
  s.joints.push_back(Socket("neck", 2, V(0, 0.22, 0), V(0, 0.045, 0), V(0.13, 0.09, 0.13),
                            LimitDeg(-35, 35), LimitDeg(-40, 50), LimitDeg(-60, 60)));  // 3
  s.joints.push_back(Saddle("head", 3, V(0, 0.09, 0), V(0, 0.105, 0.01), V(0.16, 0.18, 0.19), "xy",
                            LimitDeg(-40, 40), LimitDeg(-70, 70)));  // 4
  // The chest box ends at the neck joint and the head box starts 1.5 cm above the neck's
  // top, so that neither covers the neck's tags (the chest box used to hide their lower
  // 3 cm, and the neck and head's split of the head's rotation was not observed).
  // Tags on the trunk: 12 cm front and back of pelvis and chest, 10 cm on the sides.
  AddTag(&s, 0, 0.12, V(0, 0, 0.10), Z, Y);
  AddTag(&s, 0, 0.12, V(0, 0, -0.10), -Z, Y);
  AddTag(&s, 0, 0.12, V(0.15, 0, 0), X, Y);
  AddTag(&s, 0, 0.12, V(-0.15, 0, 0), -X, Y);
  AddTag(&s, 1, 0.11, V(0, 0.09, 0.09), Z, Y);
  AddTag(&s, 1, 0.11, V(0, 0.09, -0.09), -Z, Y);
  AddTag(&s, 1, 0.10, V(0.14, 0.09, 0), X, Y);
  AddTag(&s, 1, 0.10, V(-0.14, 0.09, 0), -X, Y);
  AddTag(&s, 2, 0.13, V(0, 0.12, 0.10), Z, Y);
  AddTag(&s, 2, 0.13, V(0, 0.12, -0.10), -Z, Y);
  AddTag(&s, 2, 0.10, V(0.15, 0.08, 0), X, Y);
  AddTag(&s, 2, 0.10, V(-0.15, 0.08, 0), -X, Y);
  AddTag(&s, 3, 0.07, V(0, 0.05, 0.065), Z, Y);
  AddTag(&s, 3, 0.07, V(0, 0.05, -0.065), -Z, Y);
  AddTag(&s, 3, 0.07, V(0.065, 0.05, 0), X, Y);
  AddTag(&s, 3, 0.07, V(-0.065, 0.05, 0), -X, Y);
  AddTag(&s, 4, 0.12, V(0.08, 0.095, 0.01), X, Y);
  AddTag(&s, 4, 0.12, V(-0.08, 0.095, 0.01), -X, Y);
  AddTag(&s, 4, 0.12, V(0, 0.095, 0.105), Z, Y);
  AddTag(&s, 4, 0.12, V(0, 0.095, -0.085), -Z, Y);
  AddTag(&s, 4, 0.12, V(0, 0.195, 0.01), Y, -Z);

  // Arms (left first): clavicle (a shoulder pad), upper arm, forearm, hand.
  for (double side : {1.0, -1.0}) {
    const std::string sfx = side > 0 ? "_l" : "_r";
    const int clav = static_cast<int>(s.joints.size());
    // The clavicle's pad stands 2.5 cm proud of the chest's front and back (the chest is
    // 20 cm deep, the pad 25 cm) and starts 10 cm out from the midline, clear of the chest's
    // front tag and of the neck's side tags; its 8 cm front and back tags are seen by the
    // ring. Inside the chest box (as it was) no camera saw a clavicle tag, the clavicle's
    // angles traded against the chest's scale in subject calibration, and a subject 10 %
    // off the template came out with the clavicle 7.5° elevated and the shoulder 8°
    // abducted. 2.5 cm keeps the pad proud of a chest 10 % larger on a pad 10 % smaller.
    s.joints.push_back(Saddle("clavicle" + sfx, 2, V(side * 0.03, 0.19, 0),
                              V(side * 0.12, -0.015, 0), V(0.10, 0.10, 0.25), "zy",
                              Mirror(side, -15, 30), LimitDeg(-25, 25)));
    s.joints.push_back(Socket("shoulder" + sfx, clav, V(side * 0.18, 0, 0), V(0, -0.15, 0),
                              V(0.10, 0.30, 0.10), Mirror(side, -20, 160), LimitDeg(-170, 60),
                              LimitDeg(-90, 90)));
    // The forearm box stops 2.5 cm short of the wrist, the shank's 5 cm short of the ankle,
    // so that a bent wrist or ankle does not cover the border of the hand's or foot's tags.
    s.joints.push_back(Hinge("elbow" + sfx, clav + 1, V(0, -0.325, 0), V(0, -0.115, 0),
                             V(0.09, 0.23, 0.09), -X, LimitDeg(0, 150)));
    s.joints.push_back(Saddle("wrist" + sfx, clav + 2, V(0, -0.255, 0), V(0, -0.085, 0),
                              V(0.04, 0.17, 0.10), "xz", LimitDeg(-70, 70), Mirror(side, -25, 35)));
    AddTag(&s, clav, 0.08, V(side * 0.12, 0.035, 0), Y, Z);
    AddTag(&s, clav, 0.08, V(side * 0.12, -0.015, 0.125), Z, Y);
    AddTag(&s, clav, 0.08, V(side * 0.12, -0.015, -0.125), -Z, Y);
    for (int k = 0; k < 2; ++k) {  // upper arm 8 cm, forearm 7.5 cm tags on four faces
      const int seg = clav + 1 + k;
      const double size = k == 0 ? 0.08 : 0.075, hw = k == 0 ? 0.05 : 0.045;
      const double y = k == 0 ? -0.15 : -0.125;
      AddTag(&s, seg, size, V(side * hw, y, 0), side * X, Y);
      AddTag(&s, seg, size, V(0, y, hw), Z, Y);
      AddTag(&s, seg, size, V(0, y, -hw), -Z, Y);
      AddTag(&s, seg, size, V(-side * hw, y, 0), -side * X, Y);
    }
    // The hand: a 9 cm plate on its back (the hanging hand's lateral face, which the ring's
    // side cameras see face-on) and a 7 cm one on the palm, both 1.5 cm below the hand's
    // centre, clear of the forearm.
    AddTag(&s, clav + 3, 0.09, V(side * 0.02, -0.10, 0), side * X, Y);
    AddTag(&s, clav + 3, 0.07, V(-side * 0.02, -0.10, 0), -side * X, Y);
  }

  // Legs: thigh, shank, foot (heel to the toe line), toes.
  for (double side : {1.0, -1.0}) {
    const std::string sfx = side > 0 ? "_l" : "_r";
    const int hip = static_cast<int>(s.joints.size());
    s.joints.push_back(Socket("hip" + sfx, 0, V(side * kHipX, kPelvisToHipY, 0), V(0, -0.215, 0),
                              V(0.15, 0.40, 0.15), Mirror(side, -30, 45), LimitDeg(-120, 30),
                              LimitDeg(-45, 45)));
    s.joints.push_back(Hinge("knee" + sfx, hip, V(0, -kThigh, 0), V(0, -0.2025, 0),
                             V(0.12, 0.355, 0.12), X, LimitDeg(0, 150)));
    // The foot box: the sole kAnkleHeight below the ankle, from the heel's edge to the toe
    // line (the toe joint, modelled at the sole so that rolling over it does not slide).
    const double foot_len = kHeelBack + kToeFront;
    ik::Joint ankle =
        Saddle("ankle" + sfx, hip + 1, V(0, -kShank, 0),
               V(0, -kAnkleHeight + 0.045, 0.5 * (kToeFront - kHeelBack)), V(0.10, 0.09, foot_len),
               "xz", LimitDeg(-30, 50), Mirror(side, -25, 25));
    s.joints.push_back(ankle);
    // The toes: the shoe's toe box, 4.5 cm high at the toe line.
    s.joints.push_back(Hinge("toe" + sfx, hip + 2, V(0, -kAnkleHeight, kToeFront),
                             V(0, 0.5 * kToeBoxHeight, 0.04), V(0.10, kToeBoxHeight, 0.08), -X,
                             LimitDeg(-20, 70)));
    AddTag(&s, hip, 0.11, V(side * 0.075, -0.215, 0), side * X, Y);  // thigh: 11 cm
    AddTag(&s, hip, 0.11, V(0, -0.215, 0.075), Z, Y);
    AddTag(&s, hip, 0.11, V(0, -0.215, -0.075), -Z, Y);
    AddTag(&s, hip, 0.11, V(-side * 0.075, -0.215, 0), -side * X, Y);
    AddTag(&s, hip + 1, 0.09, V(side * 0.06, -0.215, 0), side * X, Y);  // shank: 9 cm
    AddTag(&s, hip + 1, 0.09, V(0, -0.215, 0.06), Z, Y);
    AddTag(&s, hip + 1, 0.09, V(0, -0.215, -0.06), -Z, Y);
    AddTag(&s, hip + 1, 0.09, V(-side * 0.06, -0.215, 0), -side * X, Y);
    const double fz = 0.5 * (kToeFront - kHeelBack), fy = -kAnkleHeight + 0.045;
    AddTag(&s, hip + 2, 0.07, V(side * 0.05, fy, fz), side * X, Y);  // foot: 7-8 cm
    AddTag(&s, hip + 2, 0.07, V(-side * 0.05, fy, fz), -side * X, Y);
    AddTag(&s, hip + 2, 0.08, V(0, fy + 0.045, fz), Y, Z);
    AddTag(&s, hip + 2, 0.07, V(0, fy, -kHeelBack), -Z, Y);
    // Toes: a 7.5 cm plate on a wedge on the toe box's top, facing forwards and up at 45°
    // (level cameras see a flat top tag edge-on), its lower edge on the box's front top edge;
    // 7 cm plates upright on the outer and inner sides, their lower edges at the sole.
    const double toe_half = 0.5 * 0.075 * 10 / 8;  // half the plate (tag36h11: 10 of 8 cells)
    const V toe_n = V(0, 1, 1).normalized(), toe_up = V(0, 1, -1).normalized();
    AddTag(&s, hip + 3, 0.075, V(0, kToeBoxHeight, 0.08) + toe_half * toe_up, toe_n, toe_up);
    AddTag(&s, hip + 3, 0.07, V(side * 0.05, 0.5 * 0.07 * 10 / 8, 0.045), side * X, Y);
    AddTag(&s, hip + 3, 0.07, V(-side * 0.05, 0.5 * 0.07 * 10 / 8, 0.045), -side * X, Y);
  }
  s.Validate("scene '" + name + "'");
  return s;
}

namespace {

class Human {
 public:
  Human(HumanGait gait, bool travel, const std::string& name)
      : g_(MakeGait(gait)), travel_(travel), s_(HumanSkeleton(name)) {
    for (const char* n :
         {"pelvis",     "spine",      "chest",   "neck",    "head",    "clavicle_l", "clavicle_r",
          "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",    "hip_l",
          "hip_r",      "knee_l",     "knee_r",  "ankle_l", "ankle_r", "toe_l",      "toe_r"})
      idx_[n] = s_.Find(n);
    FitPelvisHeight();
  }
  const ik::Skeleton& skeleton() const { return s_; }
  const Gait& gait() const { return g_; }

  Eigen::VectorXd Pose(double t) const {
    Eigen::VectorXd q = Trunk(t);
    Legs(t, &q);
    return q;
  }

 private:
  int Dof(const char* joint) const { return s_.dof_offset(idx_.at(joint)); }

  // The pelvis height relative to the base. Walking: a sinusoid, highest at mid-stance.
  // Running: over each foot's stance a sinusoidal dip (lowest at mid-stance), in flight the
  // ballistic parabola (g = 9.81 m/s²) that leaves and meets the dip with its velocity.
  double Bob(double t) const {
    if (!g_.low_at_midstance) return g_.bob * std::cos(4 * M_PI * (t / g_.period - 0.5 * g_.duty));
    const double T = g_.period, step = 0.5 * T, stance = g_.duty * T, flight = step - stance;
    constexpr double kG = 9.81;
    const double v = 0.5 * kG * flight;                  // take-off speed (symmetric flight)
    const double dip = v * stance / M_PI;                // h = -dip·sin(π τ / stance) in stance
    const double tau = t - step * std::floor(t / step);  // since the last touchdown
    if (tau < stance) return -dip * std::sin(M_PI * tau / stance);
    const double f = tau - stance;
    return v * f - 0.5 * kG * f * f;
  }

  // Pelvis translation (x, z) and rotation, trunk, arms and head: everything but the pelvis
  // height and the legs. w = 0 at the left heel strike.
  void Upper(double t, Eigen::VectorXd* q) const {
    const double w = 2 * M_PI * t / g_.period;
    const double stance = w - M_PI * g_.duty;  // 0 at the left mid-stance
    (*q)[0] = g_.sway * std::cos(stance);      // towards the stance foot
    (*q)[2] = travel_ ? g_.speed * t : 0.0;
    // Pelvis: roll (the swing side drops), tilt, yaw (the leading leg's side ahead).
    (*q)[Dof("pelvis")] = -g_.pelvis_yaw * std::cos(w);
    (*q)[Dof("pelvis") + 1] = g_.lean * 0.5 + 1 * kDeg * std::cos(2 * w);
    (*q)[Dof("pelvis") + 2] = g_.pelvis_roll * std::cos(stance);
    // Trunk counter-rotates: the chest turns against the pelvis (arms swing with it).
    (*q)[Dof("spine")] = -0.5 * g_.pelvis_roll * std::cos(stance);
    (*q)[Dof("spine") + 1] = 0.5 * g_.lean;
    (*q)[Dof("spine") + 2] = 0.8 * g_.pelvis_yaw * std::cos(w);
    (*q)[Dof("chest") + 1] = 0.3 * g_.lean;
    (*q)[Dof("chest") + 2] = 0.6 * g_.pelvis_yaw * std::cos(w);
    // Head level and looking ahead.
    (*q)[Dof("neck") + 1] = -0.9 * g_.lean - 0.5 * kDeg * std::cos(2 * w);
    (*q)[Dof("neck") + 2] = -0.4 * g_.pelvis_yaw * std::cos(w);
    (*q)[Dof("head")] = -0.5 * g_.lean;
    // Arms, opposite to the legs: at w = 0 the left leg is forward, the left arm back.
    for (int k = 0; k < 2; ++k) {
      const double side = k == 0 ? 1 : -1;
      const double c = side * std::cos(w);  // +1: this arm back
      const char* clav = k == 0 ? "clavicle_l" : "clavicle_r";
      const char* sh = k == 0 ? "shoulder_l" : "shoulder_r";
      const char* el = k == 0 ? "elbow_l" : "elbow_r";
      const char* wr = k == 0 ? "wrist_l" : "wrist_r";
      (*q)[Dof(clav) + 1] = -3 * kDeg * c * side;
      (*q)[Dof(sh)] = side * 7 * kDeg;                               // abduction clears the body
      (*q)[Dof(sh) + 1] = g_.shoulder_back + g_.shoulder_swing * c;  // + swings back
      (*q)[Dof(sh) + 2] = -side * 5 * kDeg;
      (*q)[Dof(el)] = g_.elbow_base - g_.elbow_swing * c;  // more bent in front
      (*q)[Dof(wr)] = -5 * kDeg - 5 * kDeg * c;
    }
  }

  struct FootPose {
    V ankle;             // world (treadmill or travel frame)
    double pitch = 0;    // stance: the foot's world pitch (+: toes down)
    double toe = 0;      // toe hinge angle (+: toes up)
    bool swing = false;  // in swing: the foot turns with the shank, from its toe-off
    double v = 0;        // orientation to its heel-strike one; v is the swing fraction
    double t_off = 0, t_strike = 0, pitch_off = 0, pitch_strike = 0;
  };

  // The foot of leg `side` (+1 left) at time t.
  FootPose Foot(double side, double t) const {
    const double T = g_.period;
    const double shift = side > 0 ? 0.0 : 0.5;
    const double cyc = t / T - shift;
    const double n = std::floor(cyc);  // stride index of the last heel strike
    const double s = cyc - n;          // phase since that heel strike
    const V heel_local(0, -kAnkleHeight, -kHeelBack), toe_local(0, -kAnkleHeight, kToeFront);
    auto rot = [](double a) { return Eigen::AngleAxisd(a, V::UnitX()).toRotationMatrix(); };
    // The foot of stance `stride` at stance fraction u, rolling over the heel's edge, flat,
    // then rolling over the toe line; while flat its ankle is under the pelvis (plus
    // stance_shift) at mid-stance.
    auto ankle_at = [&](double stride, double u, double* pitch, double* toe) {
      const double t_mid = (stride + shift + 0.5 * g_.duty) * T;
      const V flat(side * g_.foot_x, kSoleClearance + kAnkleHeight,
                   g_.speed * t_mid + g_.stance_shift);
      const V heel_pt = flat + heel_local, toe_pt = flat + toe_local;
      *toe = 0;
      if (u < g_.flat_start) {
        *pitch = g_.heel_pitch * (1 - Smooth(u / g_.flat_start));
        return V(heel_pt - rot(*pitch) * heel_local);
      }
      if (u < g_.heel_rise) {
        *pitch = 0;
        return flat;
      }
      *pitch = g_.toe_pitch * Smooth((u - g_.heel_rise) / (1 - g_.heel_rise));
      *toe = *pitch;
      return V(toe_pt - rot(*pitch) * toe_local);
    };
    FootPose f;
    if (s < g_.duty) {
      f.ankle = ankle_at(n, s / g_.duty, &f.pitch, &f.toe);
    } else {
      double p0, p1, t0, t1;
      const V a0 = ankle_at(n, 1.0, &p0, &t0);
      const V a1 = ankle_at(n + 1, 0.0, &p1, &t1);
      const double v = (s - g_.duty) / (1 - g_.duty);
      f.swing = true;
      f.v = v;
      f.t_off = (n + shift + g_.duty) * T;
      f.t_strike = (n + 1 + shift) * T;
      f.pitch_off = p0;
      f.pitch_strike = p1;
      const double sz = Smooth(v);
      f.ankle = a0 + sz * (a1 - a0);
      // Lift: a bump peaking at lift_peak, zero value and slope at both ends.
      const double b = v < g_.lift_peak ? Smooth(v / g_.lift_peak)
                                        : 1 - Smooth((v - g_.lift_peak) / (1 - g_.lift_peak));
      f.ankle.y() += g_.lift * b;
      f.toe = t0 * (1 - Smooth(v / 0.8));
    }
    if (!travel_) f.ankle.z() -= g_.speed * t;
    return f;
  }

  // World hip centre of a leg for the pose's pelvis (the leg DOFs are not needed).
  V HipWorld(const Eigen::VectorXd& q, double side) const {
    const int o = s_.dof_offset(0);
    const Eigen::Matrix3d R = ik::EulerToMatrix<double>(s_.joints[0].order, q.data() + o);
    return V(q[0], q[1], q[2]) + R * V(side * kHipX, kPelvisToHipY, 0);
  }

  // The pose at time t without the legs' DOFs: upper body and pelvis.
  Eigen::VectorXd Trunk(double t) const {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s_.num_dofs());
    Upper(t, &q);
    q[1] = base_height_ + Bob(t);
    return q;
  }

  // Sets the hip and knee DOFs of one leg so that its ankle is at `ankle` (or as near as a
  // knee bent by knee_min allows, along the hip-ankle line); returns the shank's world
  // rotation.
  Eigen::Matrix3d SolveLeg(double side, const V& ankle, Eigen::VectorXd* q) const {
    const int o = s_.dof_offset(0);
    const Eigen::Matrix3d Rp = ik::EulerToMatrix<double>(s_.joints[0].order, q->data() + o);
    const V H = HipWorld(*q, side);
    const V d = ankle - H;
    const double l1 = kThigh, l2 = kShank;
    const double dmax = std::sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * std::cos(g_.knee_min));
    const double dist = std::clamp(d.norm(), 0.2, dmax);
    const V x = V::UnitZ().cross(d).normalized();  // the knee's hinge axis (world)
    // The thigh's angle off the hip-ankle line (law of cosines); the knee points forwards.
    const double b1 =
        std::acos(std::clamp((l1 * l1 + dist * dist - l2 * l2) / (2 * l1 * dist), -1.0, 1.0));
    const double knee =
        M_PI - std::acos(std::clamp((l1 * l1 + l2 * l2 - dist * dist) / (2 * l1 * l2), -1.0, 1.0));
    Eigen::Matrix3d Rline;  // y along the line up to the hip, x the hinge axis
    Rline.col(0) = x;
    Rline.col(1) = -d.normalized();
    Rline.col(2) = x.cross(Rline.col(1));
    const Eigen::Matrix3d Rthigh = Rline * Eigen::AngleAxisd(-b1, V::UnitX()).toRotationMatrix();
    const int hip = idx_.at(side > 0 ? "hip_l" : "hip_r");
    const double hint[3] = {0, 0, 0};
    ik::MotionToDofs(s_.joints[hip], Rp.transpose() * Rthigh, hint, q->data() + s_.dof_offset(hip));
    (*q)[s_.dof_offset(hip + 1)] = knee;
    return Rthigh * Eigen::AngleAxisd(knee, V::UnitX()).toRotationMatrix();
  }

  // The ankle's motion rotation (shank_from_foot) of a stance foot at time t.
  Eigen::Matrix3d StanceAnkle(double side, double t, double pitch) const {
    Eigen::VectorXd q = Trunk(t);
    const Eigen::Matrix3d Rshank = SolveLeg(side, Foot(side, t).ankle, &q);
    return Rshank.transpose() * Eigen::AngleAxisd(pitch, V::UnitX()).toRotationMatrix();
  }

  void Legs(double t, Eigen::VectorXd* q) const {
    for (int k = 0; k < 2; ++k) {
      const double side = k == 0 ? 1 : -1;
      const FootPose f = Foot(side, t);
      const Eigen::Matrix3d Rshank = SolveLeg(side, f.ankle, q);
      Eigen::Matrix3d M;  // shank_from_foot
      if (!f.swing) {
        M = Rshank.transpose() * Eigen::AngleAxisd(f.pitch, V::UnitX()).toRotationMatrix();
      } else {
        const Eigen::Quaterniond a(StanceAnkle(side, f.t_off, f.pitch_off));
        const Eigen::Quaterniond b(StanceAnkle(side, f.t_strike, f.pitch_strike));
        M = a.slerp(Smooth(f.v), b).toRotationMatrix();
      }
      const int ankle = idx_.at(k == 0 ? "ankle_l" : "ankle_r");
      const double hint[2] = {0, 0};
      ik::MotionToDofs(s_.joints[ankle], M, hint, q->data() + s_.dof_offset(ankle));
      (*q)[s_.dof_offset(ankle + 1)] = f.toe;
    }
  }

  // The pelvis base height: the highest for which every leg reaches its ankle with the
  // knee bent by at least knee_min over a stride.
  void FitPelvisHeight() {
    const double l1 = kThigh, l2 = kShank;
    const double dmax = std::sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * std::cos(g_.knee_min));
    double base = std::numeric_limits<double>::infinity();
    for (int i = 0; i < 2000; ++i) {
      const double t = g_.period * i / 2000.0;
      Eigen::VectorXd q = Eigen::VectorXd::Zero(s_.num_dofs());
      Upper(t, &q);
      q[1] = 0;
      for (double side : {1.0, -1.0}) {
        const FootPose f = Foot(side, t);
        if (f.swing) continue;           // a swing leg may fall short of its path: nothing touches
        const V H0 = HipWorld(q, side);  // at pelvis height 0
        const V a = f.ankle;
        const double dx = a.x() - H0.x(), dz = a.z() - H0.z();
        const double hmax =
            a.y() - H0.y() + std::sqrt(std::max(0.0, dmax * dmax - dx * dx - dz * dz));
        base = std::min(base, hmax - Bob(t));
      }
    }
    base_height_ = base;
  }

  Gait g_;
  bool travel_;
  ik::Skeleton s_;
  std::map<std::string, int> idx_;
  double base_height_ = 0;
};

}  // namespace

void FrameVolume(std::vector<Eigen::VectorXd> poses, bool travel, Scene* scene) {
  if (travel)
    for (auto& q : poses) {
      q[0] = poses.front()[0];
      q[2] = poses.front()[2];
    }
  Eigen::Vector3d lo, hi;
  BodyExtent(scene->subject, poses, &lo, &hi);
  scene->volume_center = 0.5 * (lo + hi);
  std::vector<V> corners;
  for (const auto& q : poses) {
    const auto frames = ik::ComputeWorldFrames(scene->subject, q);
    for (size_t j = 0; j < frames.size(); ++j)
      for (const V& c : scene->subject.joints[j].body.Corners()) corners.push_back(frames[j] * c);
  }
  auto framed = [&](double radius) {
    Scene probe;
    probe.volume_center = scene->volume_center;
    probe.volume_radius = radius;
    for (const auto& [w, h] : {std::pair{1280, 720}, std::pair{1280, 960}}) {
      const Rig rig = MakeRig("ring", 8, w, h, probe, 0);
      for (const Camera& cam : rig.cameras)
        for (const auto& p : corners) {
          const V x = cam.K * (cam.R * p + cam.t);
          if (x.z() <= 0) return false;
          const double u = x.x() / x.z(), v = x.y() / x.z();
          if (u < 0 || v < 0 || u > w - 1 || v > h - 1) return false;
        }
    }
    return true;
  };
  double bad = 0.2, good = 0.5 * (hi - lo).norm() + 0.5;
  for (int i = 0; i < 20; ++i) {
    const double mid = 0.5 * (bad + good);
    (framed(mid) ? good : bad) = mid;
  }
  scene->volume_radius = 1.03 * good;
}

HumanGaitInfo GaitInfo(HumanGait gait) {
  const Gait g = MakeGait(gait);
  return {g.period, g.speed, g.duty};
}

Scene MakeHumanScene(HumanGait gait, bool travel) {
  const std::string name = gait == HumanGait::kWalk ? "human-walk" : "human-run";
  auto human = std::make_shared<const Human>(gait, travel, name);
  Scene scene;
  scene.subject = human->skeleton();
  scene.pose_at = [human](double t) { return human->Pose(t); };
  const double T = human->gait().period;
  scene.period_s = travel ? 0 : T;
  scene.feet = {"ankle_l", "ankle_r"};
  // Planted soles sit at 1 mm; a lifting foot passes 5 mm within a few milliseconds.
  scene.contact_height_m = 0.005;
  std::vector<Eigen::VectorXd> poses;
  const double span = travel ? 1.0 : T;
  for (int i = 0; i <= 60; ++i) poses.push_back(human->Pose(span * i / 60.0));
  FrameVolume(poses, travel, &scene);
  return scene;
}

// ---- The BVH-driven human ---------------------------------------------------------------
//
// The clip (ReadBvh, BvhToSkeletonMotion in CMU units) is retargeted onto the human by the
// retarget module (RetargetMotion: rest-pose aligned world rotations, the root scaled by
// the ratio of leg lengths, feet planted during the clip's contacts, clamped to the
// human's limits) through the map below, which takes either of the two namings of the
// CMU conversions. A constant height offset then stands the human on the ground.

namespace {

const std::vector<std::pair<const char*, std::vector<const char*>>>& CmuMap() {
  static const std::vector<std::pair<const char*, std::vector<const char*>>> map = {
      {"pelvis", {"Hips"}},
      {"spine", {"LowerBack", "lowerback"}},
      {"chest", {"Spine1", "Chest2", "Spine", "Chest"}},
      {"neck", {"Neck", "Neck1", "lowerneck"}},
      {"head", {"Head"}},
      {"clavicle_l", {"LeftCollar", "LeftShoulder"}},
      {"clavicle_r", {"RightCollar", "RightShoulder"}},
      {"shoulder_l", {"LeftArm", "LeftShoulder"}},
      {"shoulder_r", {"RightArm", "RightShoulder"}},
      {"elbow_l", {"LeftForeArm", "LeftElbow"}},
      {"elbow_r", {"RightForeArm", "RightElbow"}},
      {"wrist_l", {"LeftHand", "LeftWrist"}},
      {"wrist_r", {"RightHand", "RightWrist"}},
      {"hip_l", {"LeftUpLeg", "LeftHip"}},
      {"hip_r", {"RightUpLeg", "RightHip"}},
      {"knee_l", {"LeftLeg", "LeftKnee"}},
      {"knee_r", {"RightLeg", "RightKnee"}},
      {"ankle_l", {"LeftFoot", "LeftAnkle"}},
      {"ankle_r", {"RightFoot", "RightAnkle"}},
      {"toe_l", {"LeftToeBase", "LeftToe"}},
      {"toe_r", {"RightToeBase", "RightToe"}}};
  return map;
}

double WrapPi(double a) { return a - 2 * M_PI * std::round(a / (2 * M_PI)); }

struct BvhMotion {
  double fps = 120;
  std::vector<Eigen::VectorXd> poses;
};

BvhMotion TransferBvh(const std::filesystem::path& path, const ik::Skeleton& human, bool travel) {
  const retarget::BvhClip clip = retarget::ReadBvh(path);
  ik::Skeleton src;
  ik::Motion motion;
  retarget::BvhToSkeletonMotion(clip, retarget::kCmuMetresPerUnit, &src, &motion);
  if (motion.poses.empty()) throw Error(path, "the clip has no frames");
  retarget::JointMap map;
  std::map<std::string, std::string> source_of;  // human joint -> source joint
  for (const auto& [target, names] : CmuMap()) {
    for (const char* name : names) {
      if (src.Find(name) >= 0 && source_of.count(target) == 0) source_of[target] = name;
    }
    if (source_of.count(target) == 0) {
      std::string tried;
      for (const char* name : names) tried += (tried.empty() ? "" : ", ") + std::string(name);
      throw Error(path, std::string("no joint for the human's '") + target + "' (looked for " +
                            tried + ")");
    }
    map.joints[source_of[target]] = target;
  }
  map.feet = {{source_of["ankle_l"], "ankle_l"}, {source_of["ankle_r"], "ankle_r"}};
  retarget::RetargetOptions options;
  options.in_place = !travel;
  retarget::RetargetSummary summary;
  const ik::Motion m = retarget::RetargetMotion(src, motion, human, map, options, &summary);
  if (m.poses.empty()) throw Error(path, "the retargeted clip has no frames");
  BvhMotion out;
  out.fps = m.fps;
  out.poses = m.poses;
  // Ground: in most frames of a recording some foot is down, so the lower quartile of the
  // per-frame lowest foot corner goes to 1 mm (frames where the human's limits or
  // proportions keep a foot off the clip's pose may dip below or float).
  std::vector<double> lowest;
  const int feet[4] = {human.Find("ankle_l"), human.Find("ankle_r"), human.Find("toe_l"),
                       human.Find("toe_r")};
  for (const auto& q : out.poses) {
    const auto frames = ik::ComputeWorldFrames(human, q);
    double lo = std::numeric_limits<double>::infinity();
    for (int j : feet)
      for (const V& c : human.joints[j].body.Corners()) lo = std::min(lo, (frames[j] * c).y());
    lowest.push_back(lo);
  }
  std::sort(lowest.begin(), lowest.end());
  const double ground = lowest[lowest.size() / 4];
  for (auto& q : out.poses) q[1] += kSoleClearance - ground;
  return out;
}

}  // namespace

Scene MakeHumanBvhScene(const std::string& name, const std::filesystem::path& bvh, bool travel) {
  Scene scene;
  scene.subject = HumanSkeleton(name);
  auto clip = std::make_shared<const BvhMotion>(TransferBvh(bvh, scene.subject, travel));
  const ik::Skeleton& s = scene.subject;
  std::vector<ik::DofLimit> limits;  // per DOF (root translation: none)
  limits.resize(3, ik::DofLimit{-1e9, 1e9});
  for (const auto& j : s.joints) limits.insert(limits.end(), j.limits.begin(), j.limits.end());
  scene.pose_at = [clip, limits](double t) {
    const double last = static_cast<double>(clip->poses.size() - 1);
    const double x = std::clamp(t * clip->fps, 0.0, last);
    const size_t i = static_cast<size_t>(std::floor(x));
    const size_t k = std::min(i + 1, clip->poses.size() - 1);
    const double a = x - static_cast<double>(i);
    Eigen::VectorXd q = clip->poses[i];
    for (int d = 0; d < q.size(); ++d) {
      double step = clip->poses[k][d] - q[d];
      if (d == 3) step = WrapPi(step);  // the heading may wrap between frames
      q[d] += a * step;
      if (d == 3) q[d] = WrapPi(q[d]);
      q[d] = std::clamp(q[d], limits[d].lower, limits[d].upper);
    }
    return q;
  };
  const double duration = static_cast<double>(clip->poses.size() - 1) / clip->fps;
  scene.period_s = 0;  // a recording: not periodic (it holds its last frame)
  scene.feet = {"ankle_l", "ankle_r"};
  scene.contact_height_m = 0.02;  // recorded feet rest less exactly than the closed form's
  std::vector<Eigen::VectorXd> poses;
  const double span = travel ? std::min(1.0, duration) : duration;
  for (int i = 0; i <= 120; ++i) poses.push_back(scene.pose_at(span * i / 120.0));
  FrameVolume(poses, travel, &scene);
  return scene;
}

}  // namespace muybridge::synth
