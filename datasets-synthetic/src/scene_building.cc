// Scene-building helpers shared by the scenes (scene_building.h).
#include "scene_building.h"

#include <Eigen/Geometry>
#include <limits>

#include "muybridge/ik/kinematics.h"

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
      for (int c = 0; c < 8; ++c) {
        const Eigen::Vector3d corner(c & 1 ? 0.5 : -0.5, c & 2 ? 0.5 : -0.5, c & 4 ? 0.5 : -0.5);
        const Eigen::Vector3d p =
            frames[j] * Eigen::Vector3d(b.center + b.size.cwiseProduct(corner));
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

}  // namespace muybridge::synth
