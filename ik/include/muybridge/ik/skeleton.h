// The skeleton model: a tree of named joints (free root, hinge, saddle, socket), link
// offsets, per-DOF limits, body shapes and AprilTag markers. A Skeleton is model data:
// algorithms read it and never change it; per-solve state lives in the solvers' own
// objects. The file format is subject.json (docs/FORMATS.md).
//
// Frames. Each joint j has a link frame. With its motion rotation M_j (from its DOFs),
//   parent_from_link(j) = [ rest_rotation_j · M_j | offset_j ]
// and world_from_link(j) = world_from_link(parent) · parent_from_link(j); for the root,
// parent is the world and offset is replaced by the root translation DOFs. M_j is
//   hinge:  AngleAxis(angle, axis)
//   saddle: R_a1(θ1)·R_a2(θ2)            (order "a1a2", intrinsic)
//   socket, free root: R_a1(θ1)·R_a2(θ2)·R_a3(θ3)  (order "a1a2a3", intrinsic)
// acting on column vectors (DESIGN.md §2).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace muybridge::ik {

enum class JointType { kFree, kHinge, kSaddle, kSocket };

const char* JointTypeName(JointType t);
// Rotational DOFs of a joint type (the free root also has 3 translations).
int RotationDofs(JointType t);

struct DofLimit {
  double lower = -M_PI;  // radians
  double upper = M_PI;   // radians
};

// An axis-aligned box in the link frame: what the renderer draws and the glTF mesh skins.
struct Box {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // metres, in the link frame
  Eigen::Vector3d size = Eigen::Vector3d::Zero();    // full edge lengths, metres
  bool empty() const { return size.minCoeff() <= 0; }
  // Corner c (0-7) in the link frame: on the +x face when bit 0 of c is set (else -x), +y
  // when bit 1 is, +z when bit 2 is.
  Eigen::Vector3d Corner(int c) const {
    return center + size.cwiseProduct(Eigen::Vector3d(c & 1 ? 0.5 : -0.5, c & 2 ? 0.5 : -0.5,
                                                      c & 4 ? 0.5 : -0.5));
  }
  // The eight corners, corner c at index c.
  std::array<Eigen::Vector3d, 8> Corners() const {
    std::array<Eigen::Vector3d, 8> out;
    for (int c = 0; c < 8; ++c) out[c] = Corner(c);
    return out;
  }
};

struct Joint {
  std::string name;
  int parent = -1;  // index into Skeleton::joints; -1 for the root (parents come first)
  JointType type = JointType::kSocket;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // joint origin in the parent's link frame
  Eigen::Quaterniond rest_rotation = Eigen::Quaterniond::Identity();  // before the motion
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();   // hinge axis in the link frame (unit)
  std::string order;                  // Euler order: 2 letters (saddle), 3 (socket, free)
  std::vector<DofLimit> limits;       // one per rotational DOF, in the order of the DOFs
  Box body;                           // optional shape
  // Sockets only, optional (negative: none): with the motion rotation split as
  // M = swing·twist, twist about the bone axis (BoneAxis) and swing about an axis
  // perpendicular to it, |swing angle| <= swing_limit (a cone) and |twist angle| <=
  // twist_limit, radians. They hold together with the Euler `limits`.
  double swing_limit = -1;
  double twist_limit = -1;
  bool has_swing_twist_limit() const {
    return type == JointType::kSocket && (swing_limit >= 0 || twist_limit >= 0);
  }
};

// An AprilTag on a segment. The tag frame: origin at the tag's centre, x to the right of
// the upright tag, y up, z out of its face. Corner k (DESIGN.md §2) sits at
//   0: (-s/2, -s/2, 0)  1: (s/2, -s/2, 0)  2: (s/2, s/2, 0)  3: (-s/2, s/2, 0)
// with s the edge of the outer black square. Centre is "corner" -1.
struct Marker {
  int tag_id = 0;
  double size = 0.05;  // metres
  int segment = 0;     // joint index whose link carries the tag
  Eigen::Vector3d position = Eigen::Vector3d::Zero();                   // segment_from_tag
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();         // segment_from_tag

  // Corner k (0-3) or the centre (-1) in the tag frame.
  static Eigen::Vector3d CornerInTag(int k, double size);
  Eigen::Vector3d CornerInSegment(int k) const { return position + rotation * CornerInTag(k, size); }
};

class Skeleton {
 public:
  std::string name;
  std::string tag_family = "tag36h11";
  std::vector<Joint> joints;
  std::vector<Marker> markers;

  int Find(const std::string& joint_name) const;     // -1 when absent
  int FindMarker(int tag_id) const;                   // -1 when absent
  // The DOF vector (the columns of motion.csv, in order): root tx, ty, tz (metres), then
  // for each joint in order its rotational DOFs (radians).
  int num_dofs() const;
  int dof_offset(int joint) const;   // index of the joint's first rotational DOF
  std::vector<std::string> DofNames() const;  // "pelvis.tx", "hip.z", "knee.angle", ...
  // Joint indices on the chain from the root to `joint`, root first.
  std::vector<int> Chain(int joint) const;
  std::vector<int> Children(int joint) const;
  // Checks the model (tree order, orders, limits, unique names and tag ids); throws Error.
  void Validate(const std::string& where) const;
};

// The name shared by a mirror pair of joints, its side replaced by '?': "hip_l" and
// "hip_r" -> "hip_?", "lf_hip" and "rf_hip" -> "?f_hip"; names without a side are their own.
std::string MirrorKey(const std::string& name);

// The bone axis of joint j in its link frame (unit): towards its first child's origin, else
// towards the centre of its body box, else +y.
Eigen::Vector3d BoneAxis(const Skeleton& s, int joint);

// The swing-twist decomposition of a rotation q = swing·twist, twist about the unit `axis`:
// the swing angle (>= 0) and the signed twist angle, radians, both in [-pi, pi].
void SwingTwistAngles(const Eigen::Quaterniond& q, const Eigen::Vector3d& axis, double* swing,
                      double* twist);
// q with its swing angle clamped to swing_limit and its twist angle to ±twist_limit (a
// negative limit: unbounded), keeping the swing's axis and the twist's sign.
Eigen::Quaterniond ClampSwingTwist(const Eigen::Quaterniond& q, const Eigen::Vector3d& axis,
                                   double swing_limit, double twist_limit);

// subject.json (docs/FORMATS.md). Throws Error naming the file on any problem.
Skeleton ReadSubject(const std::filesystem::path& path);
void WriteSubject(const std::filesystem::path& path, const Skeleton& skeleton);

}  // namespace muybridge::ik
