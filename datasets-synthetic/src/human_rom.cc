// The range-of-motion (ROM) trial (issue 5): the human of human.cc standing at the origin,
// moving each joint through most of its limits in every DOF it has, so that subject
// calibration can place every joint centre (a walk moves the torso, neck, head and arms too
// little: their lengths are left to the priors). Real labs calibrate the subject from such a
// trial and then solve the other takes with that subject fixed.
//
// One cycle lasts kPeriod = 3 s, a window of 1.5 s per leg. Each window is sequenced:
//  - The head phase (its first kHeadPhase = 40 %, 0.6 s): the neck and head move (kHead, up to
//    about half the neck's limits and 80 % of the head's) while the arms rest low, the
//    clavicles neutral and the trunk still, so that the neck's 7 cm tags, the ring's smallest,
//    stay in view (the chest box, the clavicle pads and the head box cover them otherwise).
//  - Then the trunk and both arms: each DOF a sinusoid over a share of its limits (kTrunk,
//    kArm) at 2, 3 or 4 cycles per 3 s, the arms' first half cycle sped up to fit the phase;
//    the shoulder's abduction and flexion share a frequency a quarter period apart
//    (circumduction), the right arm runs half a period behind the left. Phases fade in and
//    out (kRamp), so each window alone covers every DOF but the other leg's.
//  Measured on the ROM take (ring 8 cameras, realistic, 90 frames, subject 10 % off, seed 0),
//  the worst length errors: everything moving at once (neck at a quarter of its limits, nod
//  ±28°): head 1.32 %, chest 0.75 %; sequenced with the trunk moving in the second phase only:
//  chest 1.30 %, neck and clavicle offsets 1.26 %; with the trunk moving all the time: head
//  1.83 %; with the trunk moving but for the head phase (kept): chest 0.49 %, knee 0.37 %,
//  head 0.27 %.
//  - The left leg moves during the first half (the right foot planted), the right leg during
//    the second (the left planted): from standing, the thigh lifts forwards with the knee bent,
//    then the hip flexes, abducts and rotates, the knee bends and the ankle and toes move in
//    both directions (kLeg), and the leg comes back down to standing. Where a pose would put
//    the moving foot below a clearance that grows with the lift, the thigh lifts further
//    (the shank keeping its world pitch) until it clears.
//  - A standing leg has its knee bent 10° (the thigh 5° forwards, the foot flat); the pelvis
//    stays still, its height standing the soles 1 mm above the ground.
// Hip and shoulder flexion stay short of the zxy chart's singularity (kMaxFlexion below).
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <memory>

#include "human.h"
#include "muybridge/ik/kinematics.h"
#include "scene_building.h"

namespace muybridge::synth {
namespace {

constexpr double kPeriod = 3.0;           // seconds per cycle (both legs)
constexpr double kSoleClearance = 0.001;  // a planted sole's height (as human.cc's)

// A DOF's sinusoid: value = mid + half · sin(2π · cycles · t / kPeriod + phase), with
// [mid - half, mid + half] = [lo, hi] in degrees (the left side's; a mirrored DOF's value
// changes sign on the right, as its limits do).
struct Wave {
  const char* joint;  // without the side suffix for the arms' and legs' joints
  int axis;           // index in the joint's DOFs (its Euler order; 0 for a hinge)
  double lo, hi;      // degrees
  double cycles;      // per kPeriod (per leg window for the leg's waves)
  double phase;       // radians
  bool mirrored;      // sign flips on the right side
};

// Trunk, neck and head (no side), then the arm joints (per side).
constexpr Wave kTrunk[] = {
    {"spine", 0, -18, 18, 3, 0.0, false},  // side bend (limits ±25)
    {"spine", 1, -15, 35, 2, 0.7, false},  // flexion (-25..45)
    {"spine", 2, -22, 22, 4, 1.9, false},  // twist (±30)
    {"chest", 0, -14, 14, 4, 2.6, false},  // (±20)
    {"chest", 1, -12, 22, 3, 4.1, false},  // (-20..30)
    {"chest", 2, -22, 22, 2, 5.0, false},  // (±30)
};
// The neck and head, in the head phase (kHeadPhase below); cycles per head phase. The head's
// nod alone places the 9 cm neck -> head offset (the turn is about it).
constexpr Wave kHead[] = {
    {"neck", 0, -16, 16, 1.5, 0.4, false},  // side bend (±35)
    {"neck", 1, -20, 25, 1, 2.2, false},    // nod (-40..50)
    {"neck", 2, -42, 42, 1, 3.3, false},    // turn (±60)
    {"head", 0, -32, 32, 2, 1.2, false},    // nod (±40)
    {"head", 1, -50, 50, 1.5, 4.4, false},  // turn (±70)
};
constexpr Wave kArm[] = {
    {"clavicle", 0, -10, 22, 3, 0.3, true},      // elevation (left -15..30)
    {"clavicle", 1, -12, 12, 2, 1.1, false},     // protraction (±25)
    {"shoulder", 0, 5, 115, 2, 0.0, true},       // abduction (left -20..160)
    {"shoulder", 1, -80, 35, 2, M_PI_2, false},  // flexion (-170..60), a quarter behind
    {"shoulder", 2, -60, 60, 3, 2.0, false},     // axial rotation (±90)
    {"elbow", 0, 10, 130, 3, 3.9, false},        // (0..150)
    {"wrist", 0, -50, 50, 4, 0.8, false},        // flexion (±70)
    {"wrist", 1, -18, 26, 3, 5.2, true},         // deviation (left -25..35)
};

// The arms' pose while the head moves (degrees, per kArm entry): low at the sides, the
// clavicles neutral.
constexpr double kArmRest[] = {0, 0, 10, 0, 0, 10, 0, 0};
// The share of each leg's window (1.5 s) given to the head phase.
constexpr double kHeadPhase = 0.4;

// The moving leg over its window (u from 0 to 1), on top of the lift (Leg() below); the
// oscillations fade in and out with the square of the lift envelope.
constexpr Wave kLeg[] = {
    {"hip", 0, -16, 32, 1, 0.6, true},       // abduction (left -30..45)
    {"hip", 2, -32, 32, 1.5, 1.0, false},    // axial rotation (±45)
    {"ankle", 0, -20, 36, 2.5, 0.0, false},  // plantarflexion (-30..50)
    {"ankle", 1, -18, 18, 2, 2.0, true},     // inversion (±25)
    {"toe", 0, -13, 43, 3, 0.3, false},      // (-20..70)
};
// Hip flexion and the shank's world pitch (hip.x + knee: + swings back): the hip flexes
// 20-75° (up to kMaxFlexion where the foot needs lifting), the shank pitches 20° ± 25°.
// Hip and shoulder flexion (the x of their "zxy" sockets) stay within kMaxFlexion = 85°:
// the chart is singular at x = ±90°, where the solvers' soft Euler limits cannot tell its
// two branches apart. With the hip flexed to 105° and the shoulder to 140°, subject
// calibration on noiseless markers of a subject 10 % off stalled (cost 0.70 -> 0.12 after
// 100 iterations, the shank 6.4 % off); within 85° it converges in a few iterations.
constexpr double kMaxFlexion = 85 * kDeg;
constexpr Wave kHipFlexion = {"hip", 1, -75, -20, 1.5, 0.0, false};
constexpr Wave kShankPitch = {"knee", 0, -5, 45, 2, 0.5, false};

double Value(const Wave& w, double cycles_done) {
  const double mid = 0.5 * (w.lo + w.hi), half = 0.5 * (w.hi - w.lo);
  return (mid + half * std::sin(2 * M_PI * w.cycles * cycles_done + w.phase)) * kDeg;
}

// Smoothstep (zero slopes at both ends) on [0, 1], clamped.
double Smooth(double s) {
  s = std::clamp(s, 0.0, 1.0);
  return s * s * (3 - 2 * s);
}

// A phase's envelope over its fraction s: 0 outside [0, 1], rising and falling over kRamp.
constexpr double kRamp = 0.15;
double Envelope(double s) { return Smooth(s / kRamp) * Smooth((1 - s) / kRamp); }

class HumanRom {
 public:
  HumanRom() : s_(HumanSkeleton("human-walk")) {
    // The pelvis height that stands the soles kSoleClearance above the ground.
    Eigen::VectorXd stand = Eigen::VectorXd::Zero(s_.num_dofs());
    for (double side : {1.0, -1.0}) Stand(side, &stand);
    pelvis_height_ = kSoleClearance - std::min(LowestFoot(stand, 1), LowestFoot(stand, -1));
  }
  const ik::Skeleton& skeleton() const { return s_; }

  Eigen::VectorXd Pose(double t) const {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s_.num_dofs());
    q[1] = pelvis_height_;
    const double c = t / kPeriod;  // cycles done
    // Each leg's window (half a cycle) starts with the head phase, then the arms move (their
    // waves' first half cycle, sped up to fit); the trunk moves but for the head phase.
    const double u = 2 * c - std::floor(2 * c);
    const double head = Envelope(u / kHeadPhase),
                 body = Envelope((u - kHeadPhase) / (1 - kHeadPhase));
    const double cb = 0.5 * std::clamp((u - kHeadPhase) / (1 - kHeadPhase), 0.0, 1.0);
    for (const Wave& w : kHead)
      q[Dof(w.joint, w.axis)] = head * Value(w, std::min(u / kHeadPhase, 1.0));
    for (const Wave& w : kTrunk) q[Dof(w.joint, w.axis)] = (1 - head) * Value(w, c);
    for (double side : {1.0, -1.0}) {
      const double lag = side > 0 ? 0.0 : 0.5;  // the right arm half a period behind
      for (size_t i = 0; i < std::size(kArm); ++i) {
        const Wave& w = kArm[i];
        const double v = body * Value(w, cb - lag / w.cycles) + (1 - body) * kArmRest[i] * kDeg;
        q[Dof(w.joint, w.axis, side)] = w.mirrored ? side * v : v;
      }
    }
    // The leg whose window holds t; the other stands.
    const double phase = c - std::floor(c);
    const double side = phase < 0.5 ? 1.0 : -1.0;
    Stand(-side, &q);
    Leg(side, 2 * phase - (side > 0 ? 0.0 : 1.0), &q);
    return q;
  }

 private:
  // A standing leg: the knee bent kStandKnee, the thigh forward and the foot flat. Straight,
  // the knee would sit on its limit, where a shorter or longer subject's leg has no first-order
  // way to change its reach: --subject-error's re-posing (AdaptMotionToSubject) then stalled
  // there and jumped between solutions from one instant to the next.
  static constexpr double kStandKnee = 10 * kDeg;
  void Stand(double side, Eigen::VectorXd* q) const {
    (*q)[Dof("hip", 1, side)] = -0.5 * kStandKnee;
    (*q)[Dof("knee", 0, side)] = kStandKnee;
    (*q)[Dof("ankle", 0, side)] = -0.5 * kStandKnee;
  }

  int Dof(const std::string& joint, int axis, double side = 0) const {
    const std::string name = side == 0 ? joint : joint + (side > 0 ? "_l" : "_r");
    const int j = s_.Find(name);
    return s_.dof_offset(j) + axis;
  }

  // The lowest world height of the foot's and toes' boxes of leg `side` in pose q.
  double LowestFoot(const Eigen::VectorXd& q, double side) const {
    const auto frames = ik::ComputeWorldFrames(s_, q);
    double lowest = std::numeric_limits<double>::infinity();
    for (const char* n : {"ankle", "toe"}) {
      const int j = s_.Find(std::string(n) + (side > 0 ? "_l" : "_r"));
      lowest = std::min(lowest, LowestBoxCorner(s_.joints[j].body, frames[j]));
    }
    return lowest;
  }

  // The moving leg at fraction u of its window.
  void Leg(double side, double u, Eigen::VectorXd* q) const {
    // The lift: 0 standing, 1 from a quarter to three quarters of the window.
    const double lift = Smooth(u / 0.25) * Smooth((1 - u) / 0.25);
    const double osc = lift * lift;
    // From the standing leg's (thigh -kStandKnee/2, shank +kStandKnee/2).
    const double hip_x = -0.5 * kStandKnee + lift * (Value(kHipFlexion, u) + 0.5 * kStandKnee);
    const double shank = 0.5 * kStandKnee + lift * (Value(kShankPitch, u) - 0.5 * kStandKnee);
    for (const Wave& w : kLeg) {
      const double v = osc * Value(w, u);
      (*q)[Dof(w.joint, w.axis, side)] = w.mirrored ? side * v : v;
    }
    // While the leg lifts and lowers the foot stays level: the ankle takes back the shank's
    // pitch (fading with the lift's square, as the ankle's own motion fades in).
    (*q)[Dof("ankle", 0, side)] -= (1 - osc) * shank;
    const int hx = Dof("hip", 1, side), knee = Dof("knee", 0, side);
    auto set = [&](double extra) {
      (*q)[hx] = hip_x - extra;
      (*q)[knee] = shank - hip_x + extra;
    };
    set(0);
    // The thigh lifts further (the shank keeping its pitch) while the foot is below a
    // clearance that grows from the planted sole's to 5 cm with the lift.
    const double clearance = kSoleClearance + 0.05 * lift;
    if (LowestFoot(*q, side) >= clearance - 1e-9) return;
    // Up to 40°, within the knee's limit and kMaxFlexion at the hip.
    double lo = 0, hi = std::min({40 * kDeg, 150 * kDeg - (*q)[knee], kMaxFlexion + hip_x});
    for (int i = 0; i < 30; ++i) {
      const double mid = 0.5 * (lo + hi);
      set(mid);
      (LowestFoot(*q, side) >= clearance ? hi : lo) = mid;
    }
    set(hi);
  }

  ik::Skeleton s_;
  double pelvis_height_ = 0;
};

}  // namespace

Scene MakeHumanRomScene() {
  auto rom = std::make_shared<const HumanRom>();
  Scene scene;
  scene.subject = rom->skeleton();
  scene.pose_at = [rom](double t) { return rom->Pose(t); };
  scene.period_s = kPeriod;
  scene.feet = {"ankle_l", "ankle_r"};
  scene.contact_height_m = 0.005;
  std::vector<Eigen::VectorXd> poses;
  for (int i = 0; i <= 180; ++i) poses.push_back(rom->Pose(kPeriod * i / 180.0));
  FrameVolume(poses, /*travel=*/false, &scene);
  return scene;
}

}  // namespace muybridge::synth
