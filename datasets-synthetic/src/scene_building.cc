// Scene-building helpers shared by the scenes (scene_building.h).
#include "scene_building.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/solver.h"
#include "random.h"

namespace muybridge::synth {

void AddTag(ik::Skeleton* s, int segment, double size, const Eigen::Vector3d& on_face,
            const Eigen::Vector3d& normal, const Eigen::Vector3d& up) {
  ik::Marker m;
  m.tag_id = static_cast<int>(s->markers.size());
  m.size = size;
  m.segment = segment;
  m.position = on_face + kPlateThickness * normal;
  Eigen::Matrix3d R;  // segment_from_tag: columns are the tag's x, y, z axes
  R.col(0) = up.cross(normal);
  R.col(1) = up;
  R.col(2) = normal;
  m.rotation = Eigen::Quaterniond(R).normalized();
  s->markers.push_back(m);
}

ik::Joint MakeJoint(const std::string& name, int parent, ik::JointType type,
                    const Eigen::Vector3d& offset) {
  ik::Joint j;
  j.name = name;
  j.parent = parent;
  j.type = type;
  j.offset = offset;
  return j;
}

// The lowest point of any body over the poses, and the bounding box of all bodies.
void BodyExtent(const ik::Skeleton& s, const std::vector<Eigen::VectorXd>& poses,
                Eigen::Vector3d* lo, Eigen::Vector3d* hi) {
  lo->setConstant(std::numeric_limits<double>::infinity());
  hi->setConstant(-std::numeric_limits<double>::infinity());
  for (const auto& q : poses) {
    const auto frames = ik::ComputeWorldFrames(s, q);
    for (size_t j = 0; j < s.joints.size(); ++j) {
      const ik::Box& b = s.joints[j].body;
      if (b.empty()) continue;
      for (const Eigen::Vector3d& corner : b.Corners()) {
        const Eigen::Vector3d p = frames[j] * corner;
        *lo = lo->cwiseMin(p);
        *hi = hi->cwiseMax(p);
      }
    }
  }
}

ik::Joint MakeJointWithBox(const std::string& name, int parent, ik::JointType type,
                           const Eigen::Vector3d& offset, const Eigen::Vector3d& box_center,
                           const Eigen::Vector3d& box_size) {
  ik::Joint j = MakeJoint(name, parent, type, offset);
  j.body.center = box_center;
  j.body.size = box_size;
  return j;
}

ik::Skeleton PerturbSubject(const ik::Skeleton& s, double pct, unsigned seed) {
  if (!(pct >= 0 && pct < 100))
    throw Error("subject error: PCT must be in [0, 100), got " + std::to_string(pct));
  ik::Skeleton out = s;
  if (pct == 0) return out;
  const double e = pct / 100;
  SplitMix64 rng(seed, 0x5B1EC7, 0, 0);

  // One factor per segment, drawn in joint order (mirror pairs: at the first of the pair).
  const size_t n = s.joints.size();
  std::vector<double> factor(n, 1.0);
  std::map<std::string, double> by_key;
  for (size_t j = 0; j < n; ++j) {
    const std::string key = ik::MirrorKey(s.joints[j].name);
    auto it = by_key.find(key);
    if (it == by_key.end()) it = by_key.emplace(key, rng.Uniform(1 - e, 1 + e)).first;
    factor[j] = it->second;
  }
  // The segment's size, before scaling.
  std::vector<double> seg_size(n, 0.0);
  for (size_t j = 0; j < n; ++j) {
    if (!s.joints[j].body.empty()) seg_size[j] = s.joints[j].body.size.maxCoeff();
  }
  for (size_t j = 1; j < n; ++j) {
    const int p = s.joints[j].parent;
    if (p >= 0 && s.joints[p].body.empty())
      seg_size[p] = std::max(seg_size[p], s.joints[j].offset.norm());
  }

  for (size_t j = 0; j < n; ++j) {
    ik::Joint& joint = out.joints[j];
    if (joint.parent >= 0) joint.offset = s.joints[j].offset * factor[joint.parent];
    joint.body.center = s.joints[j].body.center * factor[j];
    joint.body.size = s.joints[j].body.size * factor[j];
  }
  for (ik::Marker& m : out.markers) {
    const int j = m.segment;
    if (j < 0 || j >= static_cast<int>(n)) continue;  // Validate reports it
    m.position *= factor[j];
    // A uniform point in the disc of radius e x size (rejection sampling).
    double dx, dy;
    do {
      dx = rng.Uniform(-1, 1);
      dy = rng.Uniform(-1, 1);
    } while (dx * dx + dy * dy > 1);
    const double radius = e * seg_size[j];
    const double d[2] = {dx * radius, dy * radius};
    const ik::Box& box = out.joints[j].body;
    Eigen::Vector3d shift = Eigen::Vector3d::Zero();
    for (int a = 0; a < 2; ++a) {
      const Eigen::Vector3d u = m.rotation * Eigen::Vector3d::Unit(a);  // tag axis, link frame
      double lo = -radius, hi = radius;
      if (!box.empty()) {
        // Where the tag's centre may go along u for its square to stay within the box.
        const double half = 0.5 * box.size.cwiseProduct(u).cwiseAbs().sum() - 0.5 * m.size;
        const double c = (m.position - box.center).dot(u);
        if (std::abs(c) <= half) {
          lo = std::max(lo, -half - c);
          hi = std::min(hi, half - c);
        }
      }
      shift += std::clamp(d[a], std::min(lo, 0.0), std::max(hi, 0.0)) * u;
    }
    m.position += shift;
  }
  out.Validate("subject error (" + s.name + ")");
  return out;
}

double LowestBoxCorner(const ik::Box& b, const ik::Frame<double>& world_from_link) {
  double lowest = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& corner : b.Corners())
    lowest = std::min(lowest, (world_from_link * corner).y());
  return lowest;
}

std::function<Eigen::VectorXd(double)> AdaptMotionToSubject(
    const ik::Skeleton& template_subject, const ik::Skeleton& subject,
    const std::vector<std::string>& feet, std::function<Eigen::VectorXd(double)> pose_at) {
  // The segments held: the root, then the feet. Each carries one virtual square marker whose
  // four corners are the targets (a square fixes a segment's position and orientation).
  std::vector<int> held = {0};
  for (const std::string& name : feet) {
    const int j = subject.Find(name);
    if (j < 0 || subject.joints[j].body.empty() || template_subject.Find(name) != j)
      throw Error("scene '" + subject.name + "': foot '" + name + "' is not a segment with a body");
    held.push_back(j);
  }
  auto posed = std::make_shared<ik::Skeleton>(subject);
  posed->markers.clear();
  for (int j : held) {
    ik::Marker m;
    m.tag_id = static_cast<int>(posed->markers.size());
    m.segment = j;
    const ik::Box& b = subject.joints[j].body;
    m.position = b.empty() ? Eigen::Vector3d::Zero() : b.center;
    m.size = b.empty() ? 0.1 : std::max(0.02, b.size.minCoeff());
    posed->markers.push_back(m);
  }
  auto templ = std::make_shared<ik::Skeleton>(template_subject);
  return [templ, posed, held, pose_at](double t) {
    const Eigen::VectorXd pose = pose_at(t);
    const auto world = ik::ComputeWorldFrames(*templ, pose);
    ik::FrameObservations obs;
    for (size_t k = 0; k < held.size(); ++k) {
      const int j = held[k];
      ik::Frame<double> target = world[j];  // the template segment's world frame
      if (k > 0) {
        // The same orientation, with the subject's sole at the template's sole height.
        target.p.y() += LowestBoxCorner(templ->joints[j].body, world[j]) -
                        LowestBoxCorner(posed->joints[j].body, world[j]);
      }
      for (int c = 0; c < 4; ++c) {
        ik::MarkerObservation o;
        o.marker = static_cast<int>(k);
        o.corner = c;
        o.x_in_world = target * posed->markers[k].CornerInSegment(c);
        obs.markers.push_back(o);
      }
    }
    ik::IkOptions options;
    options.flag_rms_m = 1.0;  // a foot out of reach is fitted as near as it gets
    return ik::MakeCeresSolver(*posed, options)->Solve(obs, pose, pose).pose;
  };
}

}  // namespace muybridge::synth
