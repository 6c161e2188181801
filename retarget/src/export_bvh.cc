// BVH writer (export.h). Lengths in centimetres, angles in degrees, rotation channels in
// the order Zrotation Xrotation Yrotation (R = Rz·Rx·Ry, intrinsic, column vectors).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "export_common.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/retarget/export.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;

constexpr double kCentimetresPerMetre = 100.0;
constexpr char kOrder[] = "zxy";  // matches the CHANNELS lines below
constexpr char kRotationChannels[] = "Zrotation Xrotation Yrotation";

std::string Fixed(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6f", std::abs(v) < 5e-7 ? 0.0 : v);  // no "-0.000000"
  return buf;
}

std::string Vec(const Eigen::Vector3d& v) {
  return Fixed(v.x()) + " " + Fixed(v.y()) + " " + Fixed(v.z());
}

// BVH names are single tokens.
std::string BvhName(const std::string& name) {
  std::string out = name.empty() ? std::string("joint") : name;
  for (char& c : out)
    if (std::isspace(static_cast<unsigned char>(c)) || c == '{' || c == '}') c = '_';
  return out;
}

// Where a leaf's End Site goes (export.h): twice its body's centre, else 5 cm on along the
// bone that leads into the joint, else 5 cm along the link's y.
Eigen::Vector3d EndSite(const ik::Joint& joint) {
  if (!joint.body.empty() && joint.body.center.norm() > 1e-6) return 2 * joint.body.center;
  const Eigen::Vector3d incoming = joint.rest_rotation.normalized().inverse() * joint.offset;
  if (joint.parent >= 0 && incoming.norm() > 1e-6) return 0.05 * incoming.normalized();
  return Eigen::Vector3d(0, 0.05, 0);
}

void WriteJoint(const ik::Skeleton& s, int j, int depth, std::ostringstream* out) {
  const std::string indent(2 * depth, ' ');
  const ik::Joint& joint = s.joints[j];
  if (j == 0) {
    *out << "ROOT " << BvhName(joint.name) << "\n" << indent << "{\n";
    // The root's OFFSET is zero: its position channels carry the root translation.
    *out << indent << "  OFFSET " << Vec(Eigen::Vector3d::Zero()) << "\n";
    *out << indent << "  CHANNELS 6 Xposition Yposition Zposition " << kRotationChannels << "\n";
  } else {
    *out << indent << "JOINT " << BvhName(joint.name) << "\n" << indent << "{\n";
    *out << indent << "  OFFSET " << Vec(kCentimetresPerMetre * joint.offset) << "\n";
    *out << indent << "  CHANNELS 3 " << kRotationChannels << "\n";
  }
  const std::vector<int> children = s.Children(j);
  for (int c : children) WriteJoint(s, c, depth + 1, out);
  if (children.empty()) {
    *out << indent << "  End Site\n" << indent << "  {\n";
    *out << indent << "    OFFSET " << Vec(kCentimetresPerMetre * EndSite(joint)) << "\n";
    *out << indent << "  }\n";
  }
  *out << indent << "}\n";
}

// The joints in the order their channels appear: the hierarchy's depth-first order.
void ChannelOrder(const ik::Skeleton& s, int j, std::vector<int>* order) {
  order->push_back(j);
  for (int c : s.Children(j)) ChannelOrder(s, c, order);
}

}  // namespace

void WriteBvh(const fs::path& path, const ik::Skeleton& s, const ik::Motion& m) {
  internal::CheckExportInput(path, s, m);
  const int num_joints = static_cast<int>(s.joints.size());
  std::vector<int> order;
  ChannelOrder(s, 0, &order);

  std::ostringstream out;
  out << "HIERARCHY\n";
  WriteJoint(s, 0, 0, &out);

  const int first = m.frames.front();
  const int last = m.frames.back();
  out << "MOTION\n";
  out << "Frames: " << (last - first + 1) << "\n";
  char frame_time[64];
  std::snprintf(frame_time, sizeof(frame_time), "%.9g", 1.0 / m.fps);
  out << "Frame Time: " << frame_time << "\n";

  // Local rotations of every stored frame (as quaternions, for interpolation over gaps).
  auto local_rotations = [&](size_t k) {
    std::vector<Eigen::Quaterniond> q(num_joints);
    for (int j = 0; j < num_joints; ++j)
      q[j] = Eigen::Quaterniond(internal::LocalRotation(s, j, m.poses[k])).normalized();
    return q;
  };
  std::vector<Eigen::Vector3d> hints(num_joints, Eigen::Vector3d::Zero());
  size_t next = 0;  // index of the first stored frame at or after the current frame number
  std::vector<Eigen::Quaterniond> q_prev, q_next = local_rotations(0);
  for (int f = first; f <= last; ++f) {
    std::vector<Eigen::Quaterniond> q;
    Eigen::Vector3d position;
    if (m.frames[next] == f) {
      q = q_next;
      position = m.poses[next].head<3>();
      q_prev = q_next;
      if (next + 1 < m.frames.size()) q_next = local_rotations(++next);
    } else {
      // A frame the motion left out: between stored frames next-1 and next.
      const double t =
          static_cast<double>(f - m.frames[next - 1]) / (m.frames[next] - m.frames[next - 1]);
      q.resize(num_joints);
      for (int j = 0; j < num_joints; ++j) q[j] = q_prev[j].slerp(t, q_next[j]);
      position = (1 - t) * m.poses[next - 1].head<3>() + t * m.poses[next].head<3>();
    }
    const Eigen::Vector3d position_cm = kCentimetresPerMetre * position;
    std::string line = Vec(position_cm);
    for (int j : order) {
      const Eigen::Vector3d e = ik::MatrixToEuler3(kOrder, q[j].toRotationMatrix(), hints[j]);
      hints[j] = e;
      line += " " + Vec(e * (180.0 / M_PI));
    }
    out << line << "\n";
  }
  WriteFileAtomic(path, out.str());
}

}  // namespace muybridge::retarget
