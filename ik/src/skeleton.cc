#include "muybridge/ik/skeleton.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "muybridge/capture/io.h"

namespace muybridge::ik {
namespace fs = std::filesystem;

const char* JointTypeName(JointType t) {
  switch (t) {
    case JointType::kFree: return "free";
    case JointType::kHinge: return "hinge";
    case JointType::kSaddle: return "saddle";
    default: return "socket";
  }
}

int RotationDofs(JointType t) {
  switch (t) {
    case JointType::kHinge: return 1;
    case JointType::kSaddle: return 2;
    default: return 3;
  }
}

Eigen::Vector3d Marker::CornerInTag(int k, double s) {
  const double h = s / 2;
  switch (k) {
    case 0: return {-h, -h, 0};
    case 1: return {h, -h, 0};
    case 2: return {h, h, 0};
    case 3: return {-h, h, 0};
    default: return {0, 0, 0};
  }
}

int Skeleton::Find(const std::string& joint_name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == joint_name) return static_cast<int>(i);
  return -1;
}

int Skeleton::FindMarker(int tag_id) const {
  for (size_t i = 0; i < markers.size(); ++i)
    if (markers[i].tag_id == tag_id) return static_cast<int>(i);
  return -1;
}

int Skeleton::num_dofs() const {
  int n = 3;
  for (const auto& j : joints) n += RotationDofs(j.type);
  return n;
}

int Skeleton::dof_offset(int joint) const {
  int n = 3;
  for (int i = 0; i < joint; ++i) n += RotationDofs(joints[i].type);
  return n;
}

std::vector<std::string> Skeleton::DofNames() const {
  std::vector<std::string> names;
  if (joints.empty()) return names;
  for (const char* a : {".tx", ".ty", ".tz"}) names.push_back(joints[0].name + a);
  for (const auto& j : joints) {
    if (j.type == JointType::kHinge) {
      names.push_back(j.name + ".angle");
      continue;
    }
    for (size_t k = 0; k < j.order.size(); ++k) {
      std::string axis(1, j.order[k]);
      const auto repeats = std::count(j.order.begin(), j.order.end(), j.order[k]);
      if (repeats > 1) {
        const auto nth = std::count(j.order.begin(), j.order.begin() + static_cast<long>(k) + 1, j.order[k]);
        axis += std::to_string(nth);
      }
      names.push_back(j.name + "." + axis);
    }
  }
  return names;
}

std::vector<int> Skeleton::Chain(int joint) const {
  std::vector<int> chain;
  for (int j = joint; j >= 0; j = joints[j].parent) chain.push_back(j);
  std::reverse(chain.begin(), chain.end());
  return chain;
}

std::vector<int> Skeleton::Children(int joint) const {
  std::vector<int> c;
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].parent == joint) c.push_back(static_cast<int>(i));
  return c;
}

static bool ValidOrder(const std::string& o, size_t n) {
  if (o.size() != n) return false;
  for (char c : o)
    if (c != 'x' && c != 'y' && c != 'z') return false;
  for (size_t i = 1; i < o.size(); ++i)
    if (o[i] == o[i - 1]) return false;
  return true;
}

std::string MirrorKey(const std::string& name) {
  const size_t n = name.size();
  if (n > 2 && name[n - 2] == '_' && (name[n - 1] == 'l' || name[n - 1] == 'r'))
    return name.substr(0, n - 1) + "?";
  if (n > 3 && name[2] == '_' && (name[0] == 'l' || name[0] == 'r')) return "?" + name.substr(1);
  return name;
}

Eigen::Vector3d BoneAxis(const Skeleton& s, int joint) {
  for (int c : s.Children(joint))
    if (s.joints[c].offset.norm() > 1e-9) return s.joints[c].offset.normalized();
  const Box& b = s.joints[joint].body;
  if (!b.empty() && b.center.norm() > 1e-9) return b.center.normalized();
  return Eigen::Vector3d::UnitY();
}

void SwingTwistAngles(const Eigen::Quaterniond& q, const Eigen::Vector3d& axis, double* swing,
                      double* twist) {
  const Eigen::Quaterniond u = q.normalized();
  // q·axis = swing·axis (the twist keeps the axis), and the swing axis is perpendicular to it.
  const double c = std::clamp(axis.dot(u * axis), -1.0, 1.0);
  if (swing) *swing = std::acos(c);
  if (twist) *twist = std::remainder(2 * std::atan2(u.vec().dot(axis), u.w()), 2 * M_PI);
}

Eigen::Quaterniond ClampSwingTwist(const Eigen::Quaterniond& q, const Eigen::Vector3d& axis,
                                   double swing_limit, double twist_limit) {
  const Eigen::Quaterniond u = q.normalized();
  double swing, twist;
  SwingTwistAngles(u, axis, &swing, &twist);
  const bool swing_out = swing_limit >= 0 && swing > swing_limit;
  const bool twist_out = twist_limit >= 0 && std::abs(twist) > twist_limit;
  if (!swing_out && !twist_out) return u;
  const Eigen::Quaterniond t(Eigen::AngleAxisd(twist, axis));
  Eigen::Quaterniond sw = u * t.conjugate();
  if (swing_out) {
    Eigen::Vector3d sa = axis.cross(u * axis);
    if (sa.norm() < 1e-12) sa = axis.unitOrthogonal();  // swung by pi: any perpendicular axis
    sw = Eigen::Quaterniond(Eigen::AngleAxisd(swing_limit, sa.normalized()));
  }
  const double t_clamped = twist_out ? std::copysign(twist_limit, twist) : twist;
  return (sw * Eigen::Quaterniond(Eigen::AngleAxisd(t_clamped, axis))).normalized();
}

void Skeleton::Validate(const std::string& where) const {
  if (joints.empty()) throw Error(where + ": skeleton has no joints");
  if (joints[0].parent != -1 || joints[0].type != JointType::kFree)
    throw Error(where + ": the first joint must be the root, of type 'free'");
  std::set<std::string> names;
  for (size_t i = 0; i < joints.size(); ++i) {
    const Joint& j = joints[i];
    if (!names.insert(j.name).second) throw Error(where + ": joint '" + j.name + "' appears twice");
    if (i > 0 && (j.parent < 0 || j.parent >= static_cast<int>(i)))
      throw Error(where + ": joint '" + j.name + "' must come after its parent");
    if (i > 0 && j.type == JointType::kFree)
      throw Error(where + ": only the root may be 'free' (joint '" + j.name + "')");
    if (j.type == JointType::kHinge) {
      if (std::abs(j.axis.norm() - 1) > 1e-6) throw Error(where + ": hinge '" + j.name + "' axis is not unit");
    } else if (!ValidOrder(j.order, static_cast<size_t>(RotationDofs(j.type)))) {
      throw Error(where + ": joint '" + j.name + "' has a bad Euler order '" + j.order + "'");
    }
    if (static_cast<int>(j.limits.size()) != RotationDofs(j.type))
      throw Error(where + ": joint '" + j.name + "' needs one limit per rotational DOF");
    for (const auto& l : j.limits)
      if (!(l.lower <= l.upper)) throw Error(where + ": joint '" + j.name + "' has a limit with lower > upper");
    if ((j.swing_limit >= 0 || j.twist_limit >= 0) && j.type != JointType::kSocket)
      throw Error(where + ": joint '" + j.name + "' has a swing/twist limit but is not a socket");
    if (j.swing_limit > M_PI || j.twist_limit > M_PI || std::isnan(j.swing_limit) ||
        std::isnan(j.twist_limit))
      throw Error(where + ": joint '" + j.name + "' has a swing/twist limit outside [0, 180] degrees");
  }
  std::set<int> ids;
  for (const auto& m : markers) {
    if (!ids.insert(m.tag_id).second) throw Error(where + ": tag id " + std::to_string(m.tag_id) + " appears twice");
    if (m.segment < 0 || m.segment >= static_cast<int>(joints.size()))
      throw Error(where + ": tag " + std::to_string(m.tag_id) + " is on no segment");
    if (!(m.size > 0)) throw Error(where + ": tag " + std::to_string(m.tag_id) + " has no size");
  }
}

namespace {
using nlohmann::json;

Eigen::Vector3d Vec3From(const json& j, const char* key, const fs::path& file, Eigen::Vector3d def) {
  if (!j.contains(key)) return def;
  const auto v = JsonGet<std::vector<double>>(j, key, file);
  if (v.size() != 3) throw Error(file, std::string("'") + key + "' must have 3 numbers");
  return {v[0], v[1], v[2]};
}

Eigen::Quaterniond QuatFrom(const json& j, const char* key, const fs::path& file) {
  if (!j.contains(key)) return Eigen::Quaterniond::Identity();
  const auto v = JsonGet<std::vector<double>>(j, key, file);
  if (v.size() != 4) throw Error(file, std::string("'") + key + "' must have 4 numbers (x, y, z, w)");
  Eigen::Quaterniond q(v[3], v[0], v[1], v[2]);  // stored x, y, z, w
  if (q.norm() < 1e-9) throw Error(file, std::string("'") + key + "' is not a rotation");
  return q.normalized();
}

json QuatTo(const Eigen::Quaterniond& q) { return {q.x(), q.y(), q.z(), q.w()}; }
json VecTo(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
}  // namespace

Skeleton ReadSubject(const fs::path& path) {
  const json j = ReadJsonFile(path);
  if (!j.is_object()) throw Error(path, "expected a JSON object");
  Skeleton s;
  if (j.contains("name")) s.name = JsonGet<std::string>(j, "name", path);
  if (j.contains("tag_family")) s.tag_family = JsonGet<std::string>(j, "tag_family", path);
  if (!j.contains("joints") || !j["joints"].is_array()) throw Error(path, "missing 'joints' array");
  for (const auto& jj : j["joints"]) {
    Joint jt;
    jt.name = JsonGet<std::string>(jj, "name", path);
    const std::string type = JsonGet<std::string>(jj, "type", path);
    if (type == "free") jt.type = JointType::kFree;
    else if (type == "hinge") jt.type = JointType::kHinge;
    else if (type == "saddle") jt.type = JointType::kSaddle;
    else if (type == "socket") jt.type = JointType::kSocket;
    else throw Error(path, "joint '" + jt.name + "' has unknown type '" + type + "'");
    if (jj.contains("parent") && !jj["parent"].is_null()) {
      const std::string p = JsonGet<std::string>(jj, "parent", path);
      jt.parent = s.Find(p);
      if (jt.parent < 0) throw Error(path, "joint '" + jt.name + "': parent '" + p + "' is not defined before it");
    }
    jt.offset = Vec3From(jj, "offset", path, Eigen::Vector3d::Zero());
    jt.rest_rotation = QuatFrom(jj, "rest_rotation_xyzw", path);
    if (jt.type == JointType::kHinge) {
      jt.axis = Vec3From(jj, "axis", path, Eigen::Vector3d::UnitX());
      if (jt.axis.norm() < 1e-9) throw Error(path, "hinge '" + jt.name + "' has a zero axis");
      jt.axis.normalize();
    } else {
      jt.order = JsonGet<std::string>(jj, "order", path);
    }
    const int n = RotationDofs(jt.type);
    if (jj.contains("limits_deg")) {
      const auto lim = JsonGet<std::vector<std::vector<double>>>(jj, "limits_deg", path);
      if (static_cast<int>(lim.size()) != n)
        throw Error(path, "joint '" + jt.name + "': 'limits_deg' needs " + std::to_string(n) + " [lower, upper] pairs");
      for (const auto& l : lim) {
        if (l.size() != 2) throw Error(path, "joint '" + jt.name + "': a limit is [lower, upper]");
        jt.limits.push_back({l[0] * M_PI / 180, l[1] * M_PI / 180});
      }
    } else {
      jt.limits.assign(n, DofLimit{});
    }
    if (jj.contains("swing_limit_deg"))
      jt.swing_limit = JsonGet<double>(jj, "swing_limit_deg", path) * M_PI / 180;
    if (jj.contains("twist_limit_deg"))
      jt.twist_limit = JsonGet<double>(jj, "twist_limit_deg", path) * M_PI / 180;
    if (jj.contains("body")) {
      jt.body.center = Vec3From(jj["body"], "center", path, Eigen::Vector3d::Zero());
      jt.body.size = Vec3From(jj["body"], "size", path, Eigen::Vector3d::Zero());
    }
    s.joints.push_back(jt);
  }
  if (j.contains("markers")) {
    if (!j["markers"].is_array()) throw Error(path, "'markers' must be an array");
    for (const auto& mj : j["markers"]) {
      Marker m;
      m.tag_id = JsonGet<int>(mj, "tag", path);
      m.size = JsonGet<double>(mj, "size", path);
      const std::string seg = JsonGet<std::string>(mj, "segment", path);
      m.segment = s.Find(seg);
      if (m.segment < 0) throw Error(path, "tag " + std::to_string(m.tag_id) + ": unknown segment '" + seg + "'");
      m.position = Vec3From(mj, "position", path, Eigen::Vector3d::Zero());
      m.rotation = QuatFrom(mj, "rotation_xyzw", path);
      s.markers.push_back(m);
    }
  }
  s.Validate(path.string());
  return s;
}

void WriteSubject(const fs::path& path, const Skeleton& s) {
  json j;
  j["schema"] = "muybridge.subject/1";
  j["name"] = s.name;
  j["tag_family"] = s.tag_family;
  j["units"] = "metres; limits in degrees; quaternions stored x, y, z, w";
  j["joints"] = json::array();
  for (const auto& jt : s.joints) {
    json jj;
    jj["name"] = jt.name;
    jj["parent"] = jt.parent < 0 ? json(nullptr) : json(s.joints[jt.parent].name);
    jj["type"] = JointTypeName(jt.type);
    jj["offset"] = VecTo(jt.offset);
    if (!jt.rest_rotation.isApprox(Eigen::Quaterniond::Identity(), 1e-12))
      jj["rest_rotation_xyzw"] = QuatTo(jt.rest_rotation);
    if (jt.type == JointType::kHinge) jj["axis"] = VecTo(jt.axis);
    else jj["order"] = jt.order;
    json lim = json::array();
    for (const auto& l : jt.limits) lim.push_back({l.lower * 180 / M_PI, l.upper * 180 / M_PI});
    jj["limits_deg"] = lim;
    if (jt.swing_limit >= 0) jj["swing_limit_deg"] = jt.swing_limit * 180 / M_PI;
    if (jt.twist_limit >= 0) jj["twist_limit_deg"] = jt.twist_limit * 180 / M_PI;
    if (!jt.body.empty()) jj["body"] = {{"center", VecTo(jt.body.center)}, {"size", VecTo(jt.body.size)}};
    j["joints"].push_back(jj);
  }
  j["markers"] = json::array();
  for (const auto& m : s.markers) {
    j["markers"].push_back({{"tag", m.tag_id},
                            {"size", m.size},
                            {"segment", s.joints[m.segment].name},
                            {"position", VecTo(m.position)},
                            {"rotation_xyzw", QuatTo(m.rotation)}});
  }
  WriteFileAtomic(path, j.dump(2) + "\n");
}

}  // namespace muybridge::ik
