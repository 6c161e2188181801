// The horse-gallop scene (issue 3): a quadruped on boxes with AprilTag plates, galloping in
// the transverse (left-lead) gallop with a suspension phase, as in Muybridge's 1878 plates.
//
// Axes: the horse faces and travels along +z, y is up, its left is +x (as the leg scene).
// Every limb moves in its sagittal (y-z) plane: all its rotations are about x, with the
// convention of the leg scene (a positive x rotation swings a hanging link backwards).
//
// Gait numbers (chosen within published ranges for a galloping Thoroughbred):
//  - stride frequency 2.2 strides/s: the transverse gallop runs at ~2.2-2.5 strides/s
//    (Pratt & O'Connor 1976; Hildebrand's gait studies).
//  - mean speed 12 m/s: Sallie Gardner in Muybridge's June 1878 Palo Alto series ran at
//    ~11-12 m/s (a mile in ~2:20-2:30 pace); racing Thoroughbreds reach 15-17 m/s. Stride
//    length 12 / 2.2 = 5.45 m (racing strides are 6-7 m).
//  - duty factor 0.22 on every limb (gallop: ~0.2-0.3 per limb, falling with speed), so
//    each hoof is down 0.1 s and sweeps 12 m/s x 0.1 s = 1.2 m under its shoulder or hip.
//  - footfalls (fraction of the stride, left lead): right (non-lead) hind 0.00, left
//    (lead) hind 0.12, right (non-lead) fore 0.34, left (lead) fore 0.44. The lead fore
//    lifts at 0.66 and no hoof touches the ground until the non-lead hind lands at 1.00:
//    a suspension of 0.34 stride = 0.155 s (gallops show ~0.1-0.2 s of flight), over which
//    the centre of mass (mass-weighted box centres, uniform density) rises and falls on a
//    ballistic parabola with g = 9.81 m/s², 2.9 cm at the apex. Over the stance part
//    (0 to 0.66 stride) it dips on a parabola that joins the flight with a continuous
//    velocity (C1), 5.6 cm below the touchdown height.
//  - proportions: withers (top of the thorax box) ~1.6 m; shoulder joint ~1.1 m, hip
//    joint ~1.1 m above the ground; humerus 0.36, forearm 0.45, fore cannon 0.27 m;
//    femur 0.42, tibia 0.45, hind cannon 0.30 m; pastern and hoof 0.20 m; body (croup to
//    chest) 1.6 m. Mass is taken proportional to box volume.
//  - tags (tag36h11, ids from 0): 12-15 cm on trunk, thorax, neck and head (both sides and
//    top); on the limb segments 11-15 cm on the lateral and medial faces (two a side on the
//    forearm and gaskin) and 8.5-15 cm on the front and back faces.
//
// Limbs: each hoof has a world-frame path (planted and still while in stance, a swing arc
// between footprints otherwise); its orientation and its cannon's are prescribed, and the
// two upper links (humerus and forearm, or femur and tibia) come from a 2-link IK in the
// sagittal plane from the shoulder or hip to the carpus or hock. The root height is found
// by a fixed-point iteration so that the whole-body centre of mass follows its curve.
//
// The scene MakeScene returns gallops in place (a treadmill: forward travel removed, the
// stance hooves moving backwards with the ground at 12 m/s) so that the ring rig frames
// it; MakeHorseGallopScene(true) adds the travel along +z (its volume covers the first
// second, where the ring would stand far off). truth/contacts.csv: the four hoof segments
// (*_fetlock), down while the sole is within 4 mm of the ground (planted soles sit at 1 mm).
#include "horse.h"
#include "scene_building.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"

namespace muybridge::synth {
namespace {


constexpr double kStrideHz = 2.2;
constexpr double kPeriod = 1 / kStrideHz;
constexpr double kSpeed = 12.0;  // m/s
constexpr double kDuty = 0.22;
constexpr double kGravity = 9.81;
constexpr double kFlightStart = 0.66;     // stride fraction where the lead fore lifts
constexpr double kRootHeight = 1.26;      // root (loin) height at touchdown, metres
constexpr double kHoofHeight = 0.20;      // fetlock joint to the sole
constexpr double kSoleClearance = 0.001;  // sole height while planted


struct Leg {
  std::string prefix;  // lf, rf, lh, rh
  bool fore = false;
  double side = 1;                        // +1 left (+x), -1 right
  int parent = 0;                         // trunk (hind) or thorax (fore)
  Eigen::Vector3d offset;                 // shoulder/hip in the parent's link frame
  double l1 = 0, l2 = 0, l3 = 0;          // upper, lower, cannon
  double w1 = 0, w2 = 0;                  // box widths of the two upper links
  double touchdown = 0;                   // stride fraction
  double lift = 0;                        // swing height of the fetlock, metres
  double cannon_fold = 0, hoof_fold = 0;  // swing flexion, radians (world angle added)
  double bend = 0;           // -1: the middle joint points forward (stifle), +1 back (elbow)
  double stance_center = 0;  // hoof z at mid-stance, treadmill frame
  int first_joint = 0;
};

// World angle φ of a hanging link (cumulative x rotation): it points along (0,-cosφ,-sinφ).
double HangingAngle(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  const Eigen::Vector3d d = to - from;
  return std::atan2(-d.z(), -d.y());
}
Eigen::Vector3d Hanging(double phi) { return Eigen::Vector3d(0, -std::cos(phi), -std::sin(phi)); }

double Frac(double x) { return x - std::floor(x); }
// The swing's lift profile: 0 at both ends, 1 in the middle. Its slope is not 0 at the ends:
// the hoof leaves and meets the ground with a vertical speed (an impact, as a real hoof),
// so that a hoof within contact height of the ground has hardly moved along it.
double Bump(double s) { return std::sin(M_PI * s); }

class Horse {
 public:
  explicit Horse(bool travel) : travel_(travel) { Build(); }
  const ik::Skeleton& skeleton() const { return s_; }
  const std::vector<Leg>& legs() const { return legs_; }

  // The DOF vector at time t.
  Eigen::VectorXd Pose(double t) const {
    const double p = Frac(t / kPeriod);
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s_.num_dofs());
    const double w = 2 * M_PI * p;
    q[2] = travel_ ? kSpeed * t : 0.0;
    q[s_.dof_offset(0) + 1] = -4 * kDeg * std::cos(w - 2 * M_PI * 0.12);  // trunk pitch
    q[s_.dof_offset(1)] = 3 * kDeg * std::sin(w);                         // spine flexion
    q[s_.dof_offset(2)] = 8 * kDeg * std::cos(w - 2 * M_PI * 0.4);        // neck flexion
    q[s_.dof_offset(3)] = -6 * kDeg * std::cos(w - 2 * M_PI * 0.4);       // head
    const double target = com_touchdown_ + ComOffsetCurve(p);
    q[1] = kRootHeight;
    for (int it = 0; it < 60; ++it) {
      SolveLegs(t, p, &q);
      const double dy = target - CenterOfMass(q).y();
      q[1] += dy;
      if (std::abs(dy) < 1e-12) break;
    }
    SolveLegs(t, p, &q);
    return q;
  }

  Eigen::Vector3d CenterOfMass(const Eigen::VectorXd& q) const {
    const auto frames = ik::ComputeWorldFrames(s_, q);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double mass = 0;
    for (size_t j = 0; j < s_.joints.size(); ++j) {
      const ik::Box& b = s_.joints[j].body;
      const double m = b.size.prod();
      sum += m * (frames[j] * Eigen::Vector3d(b.center));
      mass += m;
    }
    return sum / mass;
  }

 private:
  // The centre of mass height relative to its touchdown height over the stride.
  static double ComOffsetCurve(double p) {
    const double flight = (1 - kFlightStart) * kPeriod, stance = kFlightStart * kPeriod;
    const double v0 = 0.5 * kGravity * flight;  // take-off vertical speed
    if (p >= kFlightStart) {
      const double tau = (p - kFlightStart) * kPeriod;
      return v0 * tau - 0.5 * kGravity * tau * tau;
    }
    const double u = p / kFlightStart;
    return -v0 * stance * u * (1 - u);
  }

  // Fetlock position (world), hoof and cannon-fold world angles of a leg at time t.
  void HoofTarget(const Leg& leg, double t, double p, Eigen::Vector3d* fetlock, double* hoof,
                  double* fold) const {
    const double ph = Frac(p - leg.touchdown);
    const double sweep = kSpeed * kDuty * kPeriod;
    const double z_td = leg.stance_center + 0.5 * sweep, z_lo = leg.stance_center - 0.5 * sweep;
    double z = 0, y = kHoofHeight + kSoleClearance;
    *hoof = 0;
    *fold = 0;
    if (ph < kDuty) {
      z = z_td - kSpeed * ph * kPeriod;  // the ground moves back under the treadmill frame
    } else {
      // Swing back to the front, leaving and arriving with the ground's velocity (-v) so
      // that the path is C1: z = z_lo + Δ·S(s) + D·m·E(s) with S the quintic smoothstep
      // (zero end slopes) and E(s) = s(1-s)^8 - s^8(1-s) (unit end slopes, zero ends).
      const double s = (ph - kDuty) / (1 - kDuty);
      const double S = s * s * s * (10 - 15 * s + 6 * s * s);
      const double E = s * std::pow(1 - s, 8) - std::pow(s, 8) * (1 - s);
      z = z_lo + sweep * S - kSpeed * (1 - kDuty) * kPeriod * E;
      const double b = Bump(s);
      y += leg.lift * b;
      *hoof = leg.hoof_fold * b;
      *fold = leg.cannon_fold * b;
    }
    if (travel_) z += kSpeed * t;
    *fetlock = Eigen::Vector3d(leg.side * 0.22, y, z);
  }

  void SolveLegs(double t, double p, Eigen::VectorXd* q) const {
    const auto frames = ik::ComputeWorldFrames(s_, *q);
    for (const Leg& leg : legs_) {
      const auto& parent = frames[leg.parent];
      const double parent_angle = std::atan2(parent.R(2, 1), parent.R(1, 1));
      const Eigen::Vector3d a = parent * leg.offset;
      Eigen::Vector3d f;
      double hoof, fold;
      HoofTarget(leg, t, p, &f, &hoof, &fold);
      const double cannon = HangingAngle(a, f) + fold;
      const Eigen::Vector3d k = f - leg.l3 * Hanging(cannon);  // carpus or hock
      const double dist =
          std::clamp((k - a).norm(), std::abs(leg.l1 - leg.l2) + 1e-6, 0.9999 * (leg.l1 + leg.l2));
      const double b1 = std::acos(std::clamp(
          (leg.l1 * leg.l1 + dist * dist - leg.l2 * leg.l2) / (2 * leg.l1 * dist), -1.0, 1.0));
      const double b2 = std::acos(std::clamp(
          (leg.l2 * leg.l2 + dist * dist - leg.l1 * leg.l1) / (2 * leg.l2 * dist), -1.0, 1.0));
      const double line = HangingAngle(a, k);
      const double phi1 = line + leg.bend * b1, phi2 = line - leg.bend * b2;
      const int j = leg.first_joint;
      (*q)[s_.dof_offset(j)] = phi1 - parent_angle;  // shoulder / hip flexion (x)
      (*q)[s_.dof_offset(j + 1)] = phi2 - phi1;      // elbow / stifle
      (*q)[s_.dof_offset(j + 2)] = cannon - phi2;    // carpus / hock
      (*q)[s_.dof_offset(j + 3)] = hoof - cannon;    // fetlock
    }
  }

  void Build();

  bool travel_ = false;
  ik::Skeleton s_;
  std::vector<Leg> legs_;
  double com_touchdown_ = 0;
};

void Horse::Build() {
  using V = Eigen::Vector3d;
  const V X = V::UnitX(), Y = V::UnitY(), Z = V::UnitZ();
  s_.name = "horse-gallop";
  s_.tag_family = "tag36h11";

  // Trunk (loins and hindquarters) on the free root: yaw, pitch (+: nose down), roll.
  ik::Joint trunk = MakeJointWithBox("trunk", -1, ik::JointType::kFree, V::Zero(), V(0, -0.05, -0.35),
                              V(0.50, 0.60, 0.80));
  trunk.order = "yxz";
  trunk.limits = {LimitDeg(-30, 30), LimitDeg(-20, 20), LimitDeg(-20, 20)};
  // Thorax (withers, chest) on a saddle spine joint: flexion, lateral bend.
  ik::Joint thorax = MakeJointWithBox("thorax", 0, ik::JointType::kSaddle, V(0, 0, 0.05),
                               V(0, -0.05, 0.40), V(0.50, 0.70, 0.80));
  thorax.order = "xy";
  thorax.limits = {LimitDeg(-15, 15), LimitDeg(-10, 10)};
  // Neck, its link z axis 45° up (rest), on a saddle: flexion (+: head down), lateral.
  ik::Joint neck = MakeJointWithBox("neck", 1, ik::JointType::kSaddle, V(0, 0.15, 0.75), V(0, 0, 0.35),
                             V(0.22, 0.35, 0.75));
  neck.rest_rotation = Eigen::Quaterniond(Eigen::AngleAxisd(-45 * kDeg, X));
  neck.order = "xy";
  neck.limits = {LimitDeg(-40, 40), LimitDeg(-40, 40)};
  // Head, pointing 45° down (rest), on a saddle at the poll: flexion, lateral.
  ik::Joint head = MakeJointWithBox("head", 2, ik::JointType::kSaddle, V(0, 0, 0.72), V(0, 0, 0.25),
                             V(0.20, 0.25, 0.55));
  head.rest_rotation = Eigen::Quaterniond(Eigen::AngleAxisd(90 * kDeg, X));
  head.order = "xy";
  head.limits = {LimitDeg(-40, 40), LimitDeg(-30, 30)};
  s_.joints = {trunk, thorax, neck, head};

  // Big segments: tags 8-15 cm, both sides.
  AddTag(&s_, 0, 0.14, V(0.25, -0.05, -0.20), X, Y);
  AddTag(&s_, 0, 0.14, V(-0.25, -0.05, -0.20), -X, Y);
  AddTag(&s_, 0, 0.14, V(0, 0.25, -0.35), Y, Z);
  AddTag(&s_, 0, 0.14, V(0, -0.05, -0.75), -Z, Y);
  AddTag(&s_, 1, 0.15, V(0.25, -0.10, 0.40), X, Y);
  AddTag(&s_, 1, 0.15, V(-0.25, -0.10, 0.40), -X, Y);
  AddTag(&s_, 1, 0.12, V(0, 0.30, 0.30), Y, Z);
  AddTag(&s_, 1, 0.12, V(0, -0.22, 0.80), Z, Y);
  AddTag(&s_, 2, 0.14, V(0.11, 0, 0.35), X, Y);
  AddTag(&s_, 2, 0.14, V(-0.11, 0, 0.35), -X, Y);
  // The head's side tags sit towards the muzzle (z 0.35, not 0.25): nearer the poll, a
  // subject with a neck 10 % larger and a head 5 % smaller than the template's
  // (--subject-error 10) hid them inside the neck's box in every frame.
  AddTag(&s_, 3, 0.12, V(0.10, 0, 0.35), X, Y);
  AddTag(&s_, 3, 0.12, V(-0.10, 0, 0.35), -X, Y);
  AddTag(&s_, 3, 0.12, V(0, 0.125, 0.25), Y, Z);

  // Legs: left fore, right fore, left hind, right hind (left lead).
  for (int i = 0; i < 4; ++i) {
    Leg leg;
    leg.fore = i < 2;
    leg.side = i % 2 == 0 ? 1 : -1;
    leg.prefix = std::string(leg.side > 0 ? "l" : "r") + (leg.fore ? "f" : "h");
    if (leg.fore) {
      leg.parent = 1;
      leg.offset = V(0.22 * leg.side, -0.20, 0.60);
      leg.l1 = 0.36, leg.l2 = 0.45, leg.l3 = 0.27, leg.w1 = 0.16, leg.w2 = 0.13;
      leg.touchdown = leg.side > 0 ? 0.44 : 0.34;
      leg.lift = 0.28, leg.cannon_fold = 80 * kDeg, leg.hoof_fold = 60 * kDeg;
      leg.bend = 1;
      leg.stance_center = 0.05 + 0.60;  // under the shoulder
    } else {
      leg.parent = 0;
      leg.offset = V(0.22 * leg.side, -0.15, -0.55);
      leg.l1 = 0.42, leg.l2 = 0.45, leg.l3 = 0.30, leg.w1 = 0.20, leg.w2 = 0.14;
      leg.touchdown = leg.side > 0 ? 0.12 : 0.0;
      leg.lift = 0.22, leg.cannon_fold = 50 * kDeg, leg.hoof_fold = 60 * kDeg;
      leg.bend = -1;
      leg.stance_center = -0.55;  // under the hip
    }
    leg.first_joint = static_cast<int>(s_.joints.size());
    const char* names[2][4] = {{"hip", "stifle", "hock", "fetlock"},
                               {"shoulder", "elbow", "carpus", "fetlock"}};
    const auto& n = names[leg.fore ? 1 : 0];
    const double lengths[4] = {leg.l1, leg.l2, leg.l3, kHoofHeight};
    // Cannons and hooves a little wider than the bone (as with boots). The links are deeper
    // (front to back) than wide, as boots with side plates, so that the lateral and medial
    // faces carry 11-15 cm tags: the line rig's cameras stand 3.9 m off the track, 3 m
    // apart, and see a leg from up to ~4.5 m along it, where a 10 cm tag's black square is
    // under the 16 px detection size (the standard take lost the fore cannons that way).
    // The front and back faces keep the width's tags (8.5-15 cm), and the long forearm and
    // gaskin carry two tags on each side, so that a leg crossing in front hides only one.
    const double widths[4] = {leg.w1, leg.w2, 0.11, 0.13};
    // Fore legs: cannon 17.5 cm deep (14 cm tags) and hoof 19 cm (15 cm tags); with 11.5
    // and 12 cm tags the line rig lost the fore legs as the horse left the views (the tags
    // at ~20 px were found by one camera of two). Hind legs: cannon and hoof 15 cm deep; a
    // hind cannon deeper than its hoof stuck out past the hoof's faces at a flexed fetlock
    // and hid the hind hooves' tags from the ring's cameras; so the hind hoof is 17 cm deep
    // (13 cm tags), which keeps it proud of a cannon 2 % larger on a hoof 4.5 % smaller
    // (--subject-error 10 lost 40 % of the hind hooves' views with equal depths).
    const double depths[4] = {leg.fore ? 0.19 : 0.20, 0.18, leg.fore ? 0.175 : 0.15,
                              leg.fore ? 0.19 : 0.17};
    const double side_tags[4] = {0.15, 0.14, leg.fore ? 0.14 : 0.115, leg.fore ? 0.15 : 0.13};
    const double end_tags[4] = {leg.fore ? 0.12 : 0.15, leg.fore ? 0.10 : 0.11, 0.085, 0.10};
    for (int k = 0; k < 4; ++k) {
      const V offset = k == 0 ? leg.offset : V(0, -lengths[k - 1], 0);
      const int parent = k == 0 ? leg.parent : static_cast<int>(s_.joints.size()) - 1;
      const double depth = depths[k];
      ik::Joint j = MakeJointWithBox(leg.prefix + "_" + n[k], parent,
                              k == 0 ? ik::JointType::kSocket : ik::JointType::kHinge, offset,
                              V(0, -0.5 * lengths[k], 0), V(widths[k], lengths[k], depth));
      j.axis = X;
      // Limits (degrees) around the motion's range with margin: shoulder flexion -59..65,
      // elbow -95..-2, carpus 8..142, fore fetlock -55..41; hip -89..26, stifle 19..102,
      // hock -48..28, hind fetlock -41..48 (abduction and rotation stay 0).
      if (k == 0) {
        j.order = "xzy";  // flexion (+: limb swings back), abduction, rotation
        j.limits = {leg.fore ? LimitDeg(-75, 80) : LimitDeg(-105, 40), LimitDeg(-15, 15),
                    LimitDeg(-15, 15)};
      } else if (leg.fore) {
        const ik::DofLimit l[3] = {LimitDeg(-110, 5), LimitDeg(-5, 155), LimitDeg(-70, 60)};
        j.limits = {l[k - 1]};
      } else {
        const ik::DofLimit l[3] = {LimitDeg(0, 120), LimitDeg(-60, 45), LimitDeg(-60, 65)};
        j.limits = {l[k - 1]};
      }
      s_.joints.push_back(j);
      const int seg = static_cast<int>(s_.joints.size()) - 1;
      const double hw = 0.5 * widths[k], hd = 0.5 * depth, y = -0.5 * lengths[k];
      const std::vector<double> side_y =
          k == 1 ? std::vector<double>{0.6 * y, 1.4 * y} : std::vector<double>{y};
      for (double ys : side_y) {
        AddTag(&s_, seg, side_tags[k], V(leg.side * hw, ys, 0), leg.side * X, Y);    // lateral
        AddTag(&s_, seg, side_tags[k], V(-leg.side * hw, ys, 0), -leg.side * X, Y);  // medial
      }
      AddTag(&s_, seg, end_tags[k], V(0, y, hd), Z, Y);    // front
      AddTag(&s_, seg, end_tags[k], V(0, y, -hd), -Z, Y);  // back
    }
    legs_.push_back(leg);
  }
  s_.Validate("scene 'horse-gallop'");

  // The centre of mass height at touchdown: that of the pose with the root at kRootHeight.
  Eigen::VectorXd q = Eigen::VectorXd::Zero(s_.num_dofs());
  q[1] = kRootHeight;
  q[s_.dof_offset(0) + 1] = -4 * kDeg * std::cos(-2 * M_PI * 0.12);
  q[s_.dof_offset(2)] = 8 * kDeg * std::cos(-2 * M_PI * 0.4);
  q[s_.dof_offset(3)] = -6 * kDeg * std::cos(-2 * M_PI * 0.4);
  SolveLegs(0, 0, &q);
  com_touchdown_ = CenterOfMass(q).y();
}


}  // namespace

Scene MakeHorseGallopScene(bool travel) {
  auto horse = std::make_shared<const Horse>(travel);
  Scene scene;
  scene.subject = horse->skeleton();
  scene.pose_at = [horse](double t) { return horse->Pose(t); };
  scene.period_s = travel ? 0 : kPeriod;
  for (const Leg& leg : horse->legs()) scene.feet.push_back(leg.prefix + "_fetlock");
  // Planted soles sit at 1 mm; a swing hoof passes 4 mm within ~10 ms of lifting.
  scene.contact_height_m = 0.004;
  // Frame the bodies over a stride (in place), or over the default take (60 frames at
  // 60 fps) when travelling. The ring frames the sphere volume_radius in the narrower
  // (vertical) field of view, but the horse is long and low: the sphere around its whole
  // bounding box would put the cameras ~9 m away, where leg tags are under 16 px. So the
  // radius is the smallest that keeps every body corner inside the images of the ring
  // (8 cameras; 16:9 and 4:3 images), found by bisection; the cameras stand ~4.5 m off.
  std::vector<Eigen::VectorXd> poses;
  const double span = travel ? 1.0 : kPeriod;
  for (int i = 0; i <= 60; ++i) poses.push_back(horse->Pose(span * i / 60.0));
  // Travelling, the volume is the body's, not its path's (the line rig lays its track along
  // the path and keeps volume_radius as the subject's size): frame the poses with the root
  // held at its first horizontal position.
  if (travel)
    for (auto& q : poses) {
      q[0] = poses.front()[0];
      q[2] = poses.front()[2];
    }
  Eigen::Vector3d lo, hi;
  BodyExtent(scene.subject, poses, &lo, &hi);
  scene.volume_center = 0.5 * (lo + hi);
  std::vector<Eigen::Vector3d> corners;
  for (const auto& q : poses) {
    const auto frames = ik::ComputeWorldFrames(scene.subject, q);
    for (size_t j = 0; j < frames.size(); ++j) {
      for (const Eigen::Vector3d& c : scene.subject.joints[j].body.Corners())
        corners.push_back(frames[j] * c);
    }
  }
  auto framed = [&](double radius) {
    Scene probe;
    probe.volume_center = scene.volume_center;
    probe.volume_radius = radius;
    for (const auto& [w, h] : {std::pair{1280, 720}, std::pair{1280, 960}}) {
      const Rig rig = MakeRig("ring", 8, w, h, probe, 0);
      for (const Camera& cam : rig.cameras)
        for (const auto& p : corners) {
          const Eigen::Vector3d x = cam.K * (cam.R * p + cam.t);
          if (x.z() <= 0) return false;
          const double u = x.x() / x.z(), v = x.y() / x.z();
          if (u < 0 || v < 0 || u > w - 1 || v > h - 1) return false;
        }
    }
    return true;
  };
  double bad = 0.3, good = 0.5 * (hi - lo).norm();
  for (int i = 0; i < 20; ++i) {
    const double mid = 0.5 * (bad + good);
    (framed(mid) ? good : bad) = mid;
  }
  scene.volume_radius = 1.02 * good;
  return scene;
}

}  // namespace muybridge::synth
