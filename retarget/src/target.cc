// Retarget targets (target.h): glTF skins, BVH hierarchies, subject.json; the glTF output
// that adds an animation to the target's own file.
#include "muybridge/retarget/target.h"

#include <tiny_gltf.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/retarget/bvh.h"
#include "export_common.h"
#include "gltf_animation.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;

constexpr double kCentimetreRestHeight = 10;  // units: a taller rest pose is in centimetres

std::string LowerExtension(const fs::path& p) {
  std::string e = p.extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

// Keeps images as they are (their bytes stay in the buffer); nothing here decodes them.
bool KeepImage(tinygltf::Image*, const int, std::string*, std::string*, int, int,
               const unsigned char*, int, void*) {
  return true;
}

tinygltf::Model LoadGltf(const fs::path& path) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(KeepImage, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const bool ok = LowerExtension(path) == ".glb"
                      ? loader.LoadBinaryFromFile(&model, &err, &warn, path.string())
                      : loader.LoadASCIIFromFile(&model, &err, &warn, path.string());
  if (!ok) {
    std::string first = err.substr(0, err.find('\n'));
    if (!fs::exists(path)) first = "no such file";
    throw Error(path, "not a readable glTF file: " + first);
  }
  return model;
}

// A node's local transform as rotation, translation and (uniform) scale.
struct Trs {
  Eigen::Quaterniond r = Eigen::Quaterniond::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double s = 1;
};

Trs NodeTrs(const tinygltf::Node& n) {
  Trs trs;
  if (n.matrix.size() == 16) {
    Eigen::Matrix4d m;
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) m(r, c) = n.matrix[4 * c + r];  // column-major
    Eigen::Matrix3d a = m.topLeftCorner<3, 3>();
    trs.s = std::cbrt(std::abs(a.determinant()));
    trs.r = Eigen::Quaterniond(a / trs.s).normalized();
    trs.t = m.topRightCorner<3, 1>();
    return trs;
  }
  if (n.rotation.size() == 4)
    trs.r =
        Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]).normalized();
  if (n.translation.size() == 3)
    trs.t = Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
  if (n.scale.size() == 3) trs.s = std::cbrt(std::abs(n.scale[0] * n.scale[1] * n.scale[2]));
  return trs;
}

Target ReadGltfTarget(const fs::path& path) {
  const tinygltf::Model model = LoadGltf(path);
  if (model.skins.empty()) throw Error(path, "the file has no skin to retarget onto");
  size_t skin_index = 0;
  for (size_t i = 1; i < model.skins.size(); ++i)
    if (model.skins[i].joints.size() > model.skins[skin_index].joints.size()) skin_index = i;
  const tinygltf::Skin& skin = model.skins[skin_index];
  if (skin.joints.empty()) throw Error(path, "the skin has no joints");

  const int num_nodes = static_cast<int>(model.nodes.size());
  std::vector<int> parent(num_nodes, -1);
  for (int i = 0; i < num_nodes; ++i)
    for (int c : model.nodes[i].children)
      if (c >= 0 && c < num_nodes) parent[c] = i;
  std::vector<bool> is_joint(num_nodes, false);
  for (int j : skin.joints) {
    if (j < 0 || j >= num_nodes) throw Error(path, "the skin names a node that does not exist");
    is_joint[j] = true;
  }
  int top = -1;
  for (int j : skin.joints) {
    if (parent[j] >= 0 && is_joint[parent[j]]) continue;
    if (top >= 0)
      throw Error(path, "the skin has two top joints ('" + model.nodes[top].name + "', '" +
                            model.nodes[j].name + "'); a retarget target needs one");
    top = j;
  }

  Target target;
  target.kind = TargetKind::kGltf;
  target.path = path;
  // The transform of the nodes above the top joint.
  {
    Trs acc;
    std::vector<int> above;
    for (int p = parent[top]; p >= 0; p = parent[p]) above.push_back(p);
    for (auto it = above.rbegin(); it != above.rend(); ++it) {
      const Trs n = NodeTrs(model.nodes[*it]);
      acc.t = acc.t + acc.s * (acc.r * n.t);
      acc.r = acc.r * n.r;
      acc.s = acc.s * n.s;
    }
    target.parent_rotation = acc.r;
    target.parent_translation = acc.t;
    target.parent_scale = acc.s;
  }

  // Joints depth first from the top joint (parents before children), in file units.
  ik::Skeleton& s = target.skeleton;
  s.name = path.stem().string();
  std::vector<double> scale_of;  // accumulated node scale of each joint's parent frame
  std::vector<int> stack = {top};
  std::map<int, int> joint_of_node;
  while (!stack.empty()) {
    const int node = stack.back();
    stack.pop_back();
    const tinygltf::Node& n = model.nodes[node];
    const Trs trs = NodeTrs(n);
    ik::Joint j;
    j.name = n.name.empty() ? "node" + std::to_string(node) : n.name;
    if (s.Find(j.name) >= 0) j.name += "_" + std::to_string(node);
    j.order = "zxy";
    j.limits.resize(3);
    double parent_scale = target.parent_scale;
    if (node == top) {
      j.type = ik::JointType::kFree;
      j.parent = -1;
      j.rest_rotation = target.parent_rotation * trs.r;
      j.offset = target.parent_translation + target.parent_scale * (target.parent_rotation * trs.t);
    } else {
      j.type = ik::JointType::kSocket;
      j.parent = joint_of_node.at(parent[node]);
      parent_scale = scale_of[j.parent];
      j.rest_rotation = trs.r;
      j.offset = parent_scale * trs.t;
    }
    joint_of_node[node] = static_cast<int>(s.joints.size());
    scale_of.push_back(parent_scale * trs.s);
    s.joints.push_back(j);
    target.joint_nodes.push_back(node);
    std::vector<int> kids;
    for (int c : n.children)
      if (c >= 0 && c < num_nodes && is_joint[c]) kids.push_back(c);
    for (auto it = kids.rbegin(); it != kids.rend(); ++it) stack.push_back(*it);
  }
  if (s.joints.size() != skin.joints.size())
    throw Error(path, "the skin's joints are not one tree under '" + model.nodes[top].name + "'");

  // Units: the rest pose's height (with the root at its rest place).
  Eigen::VectorXd rest = Eigen::VectorXd::Zero(s.num_dofs());
  rest.head<3>() = s.joints[0].offset;
  const auto w = ik::ComputeWorldFrames(s, rest);
  double lo = 1e300, hi = -1e300;
  for (const auto& f : w) lo = std::min(lo, f.p.y()), hi = std::max(hi, f.p.y());
  target.metres_per_unit = hi - lo > kCentimetreRestHeight ? 0.01 : 1.0;
  for (auto& j : s.joints) j.offset *= target.metres_per_unit;
  s.Validate(path.string());
  return target;
}

bool LooksLikeCmu(const BvhClip& clip) {
  for (const char* name : {"LHipJoint", "LeftHip", "LeftKnee", "lowerback", "LeftCollar"})
    if (clip.Find(name) < 0) return false;
  return true;
}

Target ReadBvhTarget(const fs::path& path) {
  const BvhClip clip = ReadBvh(path);
  Target target;
  target.kind = TargetKind::kBvh;
  target.path = path;
  ik::Motion unused;
  BvhToSkeletonMotion(clip, 1.0, &target.skeleton, &unused);
  double unit = 1.0;
  if (LooksLikeCmu(clip)) {
    unit = kCmuMetresPerUnit;
  } else {
    const auto w =
        ik::ComputeWorldFrames(target.skeleton, Eigen::VectorXd::Zero(target.skeleton.num_dofs()));
    double lo = 1e300, hi = -1e300;
    for (const auto& f : w) lo = std::min(lo, f.p.y()), hi = std::max(hi, f.p.y());
    if (hi - lo > kCentimetreRestHeight) unit = 0.01;
  }
  BvhToSkeletonMotion(clip, unit, &target.skeleton, &unused);
  target.skeleton.name = path.stem().string();
  target.metres_per_unit = unit;
  return target;
}

// Appends `values` to buffer 0 in a new 4-byte aligned view and makes a float accessor
// with min and max.
int AddFloatAccessor(tinygltf::Model* model, const std::vector<float>& values, int type,
                     int components) {
  std::vector<unsigned char>& bytes = model->buffers[0].data;
  while (bytes.size() % 4 != 0) bytes.push_back(0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = bytes.size();
  view.byteLength = values.size() * sizeof(float);
  const size_t at = bytes.size();
  bytes.resize(at + view.byteLength);
  std::memcpy(bytes.data() + at, values.data(), view.byteLength);
  model->bufferViews.push_back(view);
  tinygltf::Accessor a;
  a.bufferView = static_cast<int>(model->bufferViews.size()) - 1;
  a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  a.type = type;
  a.count = values.size() / components;
  a.minValues.assign(components, std::numeric_limits<double>::infinity());
  a.maxValues.assign(components, -std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < values.size(); ++i) {
    a.minValues[i % components] = std::min(a.minValues[i % components], double(values[i]));
    a.maxValues[i % components] = std::max(a.maxValues[i % components], double(values[i]));
  }
  model->accessors.push_back(a);
  return static_cast<int>(model->accessors.size()) - 1;
}

}  // namespace

Target ReadTarget(const fs::path& path) {
  const std::string ext = LowerExtension(path);
  if (!fs::exists(path)) throw Error(path, "no such file");
  if (ext == ".glb" || ext == ".gltf") return ReadGltfTarget(path);
  if (ext == ".bvh") return ReadBvhTarget(path);
  if (ext == ".json") {
    Target target;
    target.kind = TargetKind::kSubject;
    target.path = path;
    target.skeleton = ik::ReadSubject(path);
    return target;
  }
  throw Error(path, "unknown target type (expected .glb, .gltf, .bvh or subject .json)");
}

void WriteGltfTarget(const fs::path& path, const Target& target, const ik::Motion& motion,
                     const std::string& animation_name) {
  if (target.kind != TargetKind::kGltf) throw Error(path, "the target is not a glTF file");
  if (motion.poses.empty()) throw Error(path, "the motion has no frames");
  tinygltf::Model model = LoadGltf(target.path);
  if (model.buffers.empty()) model.buffers.resize(1);
  if (model.buffers.size() > 1 || !model.buffers[0].uri.empty())
    throw Error(target.path, "only files with one embedded buffer can be extended");
  const ik::Skeleton& s = target.skeleton;
  const size_t n = motion.poses.size();
  std::vector<float> times(n);
  for (size_t i = 0; i < n; ++i) {
    times[i] = static_cast<float>(motion.frames[i] / motion.fps);
    if (i > 0 && !(times[i] > times[i - 1]))
      throw Error(path, "key times do not increase at frame " + std::to_string(motion.frames[i]));
  }
  tinygltf::Animation animation;
  animation.name = animation_name;
  const int input = AddFloatAccessor(&model, times, TINYGLTF_TYPE_SCALAR, 1);
  auto add_channel = [&](int node, const char* what, int output) {
    internal::AddLinearChannel(&animation, input, node, what, output);
  };

  const Eigen::Quaterniond parent_inverse = target.parent_rotation.normalized().inverse();
  for (size_t j = 0; j < s.joints.size(); ++j) {
    std::vector<float> rotations;
    rotations.reserve(4 * n);
    Eigen::Quaterniond previous = Eigen::Quaterniond::Identity();
    for (size_t i = 0; i < n; ++i) {
      Eigen::Quaterniond q(internal::LocalRotation(s, static_cast<int>(j), motion.poses[i]));
      if (j == 0) q = parent_inverse * q;
      internal::AppendContinuousQuaternion(q, i == 0, &previous, &rotations);
    }
    add_channel(target.joint_nodes[j], "rotation",
                AddFloatAccessor(&model, rotations, TINYGLTF_TYPE_VEC4, 4));
  }
  std::vector<float> translations;
  translations.reserve(3 * n);
  for (const auto& q : motion.poses) {
    const Eigen::Vector3d in_file = q.head<3>() / target.metres_per_unit;
    const Eigen::Vector3d local =
        parent_inverse * (in_file - target.parent_translation) / target.parent_scale;
    for (int k = 0; k < 3; ++k) translations.push_back(static_cast<float>(local[k]));
  }
  add_channel(target.joint_nodes[0], "translation",
              AddFloatAccessor(&model, translations, TINYGLTF_TYPE_VEC3, 3));
  model.animations.insert(model.animations.begin(), animation);
  model.buffers[0].uri.clear();
  WriteViaTemporary(path, [&](const fs::path& tmp) {
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToFile(&model, tmp.string(), /*embedImages=*/false,
                                     /*embedBuffers=*/true, /*prettyPrint=*/false,
                                     /*writeBinary=*/true))
      throw Error(path, "tinygltf could not write the file");
  });
}

}  // namespace muybridge::retarget
