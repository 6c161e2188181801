// Retarget targets (target.h): glTF skins, BVH hierarchies, subject.json; the glTF output
// that adds an animation to the target's own file.
#include "muybridge/retarget/target.h"

#include <tiny_gltf.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "export_common.h"
#include "gltf_animation.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/retarget/bvh.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;

constexpr double kCentimetreRestHeight = 10;  // units: a taller rest pose is in centimetres
constexpr size_t kSolePoints = 64;            // body points kept per joint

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

// A node's local transform as a 4×4 matrix (non-uniform scale kept).
Eigen::Matrix4d NodeMatrix(const tinygltf::Node& n) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (n.matrix.size() == 16) {
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) m(r, c) = n.matrix[4 * c + r];  // column-major
    return m;
  }
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();
  if (n.scale.size() == 3) scale = Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]);
  const Trs trs = NodeTrs(n);
  m.topLeftCorner<3, 3>() = trs.r.toRotationMatrix() * scale.asDiagonal();
  m.topRightCorner<3, 1>() = trs.t;
  return m;
}

// Element `i` of an accessor as up to four doubles (normalized integers scaled to [0, 1]);
// false when the accessor or its view does not hold it. With `components_per_element` (16
// for a MAT4), `i` counts groups of four components inside the elements (a column).
bool AccessorElement(const tinygltf::Model& model, const tinygltf::Accessor& a, size_t i,
                     Eigen::Vector4d* out, int components_per_element = 0) {
  if (a.bufferView < 0 || a.bufferView >= static_cast<int>(model.bufferViews.size())) return false;
  const tinygltf::BufferView& view = model.bufferViews[a.bufferView];
  if (view.buffer < 0 || view.buffer >= static_cast<int>(model.buffers.size())) return false;
  const int per_element = components_per_element > 0 ? components_per_element
                                                     : tinygltf::GetNumComponentsInType(a.type);
  const int components = std::min(per_element, 4);
  const int size = tinygltf::GetComponentSizeInBytes(a.componentType);
  const size_t groups = static_cast<size_t>(per_element / components);
  if (components < 1 || size <= 0 || i >= a.count * groups) return false;
  const size_t stride = view.byteStride > 0 ? view.byteStride : size_t(per_element * size);
  const size_t at =
      view.byteOffset + a.byteOffset + (i / groups) * stride + (i % groups) * components * size;
  const std::vector<unsigned char>& data = model.buffers[view.buffer].data;
  if (at + size_t(components * size) > data.size() ||
      at + size_t(components * size) > view.byteOffset + view.byteLength)
    return false;
  out->setZero();
  for (int c = 0; c < components; ++c) {
    const unsigned char* b = data.data() + at + c * size;
    double v = 0;
    switch (a.componentType) {
      case TINYGLTF_COMPONENT_TYPE_FLOAT: {
        float f;
        std::memcpy(&f, b, 4);
        v = f;
        break;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
        v = a.normalized ? b[0] / 255.0 : b[0];
        break;
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t u;
        std::memcpy(&u, b, 2);
        v = a.normalized ? u / 65535.0 : u;
        break;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        uint32_t u;
        std::memcpy(&u, b, 4);
        v = u;
        break;
      }
      default:
        return false;
    }
    (*out)[c] = v;
  }
  return true;
}

// The vertices of the skin's meshes in the rest pose (file units, world), placed by linear
// blend skinning from the nodes' rest transforms, grouped by the skin joint that weighs most
// on each; empty when the skin has no mesh that can be read.
// `parent`: each node's parent node (-1 for scene roots).
std::vector<std::vector<Eigen::Vector3d>> SkinnedRestVertices(const tinygltf::Model& model,
                                                              int skin_index,
                                                              const std::vector<int>& parent) {
  const tinygltf::Skin& skin = model.skins[skin_index];
  // Per skin joint, world_from_mesh in the rest pose: its node's world transform times its
  // inverse bind matrix.
  const size_t nj = skin.joints.size();
  std::vector<Eigen::Matrix4d> skinning(nj);
  const tinygltf::Accessor* ibm =
      skin.inverseBindMatrices >= 0 &&
              skin.inverseBindMatrices < static_cast<int>(model.accessors.size())
          ? &model.accessors[skin.inverseBindMatrices]
          : nullptr;
  std::vector<std::vector<Eigen::Vector3d>> by_joint(nj);
  if (ibm && (ibm->type != TINYGLTF_TYPE_MAT4 || ibm->count < nj)) return {};
  for (size_t k = 0; k < nj; ++k) {
    Eigen::Matrix4d g = Eigen::Matrix4d::Identity();
    for (int n = skin.joints[k]; n >= 0; n = parent[n]) g = NodeMatrix(model.nodes[n]) * g;
    Eigen::Matrix4d inverse_bind = Eigen::Matrix4d::Identity();
    for (int c = 0; ibm && c < 4; ++c) {
      Eigen::Vector4d column;
      if (!AccessorElement(model, *ibm, 4 * k + c, &column, 16)) return {};
      inverse_bind.col(c) = column;
    }
    skinning[k] = g * inverse_bind;
  }
  for (const tinygltf::Node& node : model.nodes) {
    if (node.skin != skin_index || node.mesh < 0 ||
        node.mesh >= static_cast<int>(model.meshes.size()))
      continue;
    for (const tinygltf::Primitive& prim : model.meshes[node.mesh].primitives) {
      const auto pos = prim.attributes.find("POSITION");
      const auto joints = prim.attributes.find("JOINTS_0");
      const auto weights = prim.attributes.find("WEIGHTS_0");
      const int na = static_cast<int>(model.accessors.size());
      auto valid = [&](const auto& it) {
        return it != prim.attributes.end() && it->second >= 0 && it->second < na;
      };
      if (!valid(pos) || !valid(joints) || !valid(weights)) continue;
      const tinygltf::Accessor& pa = model.accessors[pos->second];
      const tinygltf::Accessor& ja = model.accessors[joints->second];
      const tinygltf::Accessor& wa = model.accessors[weights->second];
      for (size_t v = 0; v < pa.count; ++v) {
        Eigen::Vector4d p, jv, wv;
        if (!AccessorElement(model, pa, v, &p) || !AccessorElement(model, ja, v, &jv) ||
            !AccessorElement(model, wa, v, &wv))
          break;
        p[3] = 1;
        Eigen::Vector4d skinned = Eigen::Vector4d::Zero();
        int dominant = -1;
        for (int c = 0; c < 4; ++c) {
          const int k = static_cast<int>(jv[c]);
          if (!(wv[c] > 0) || k < 0 || k >= static_cast<int>(nj)) continue;
          skinned += wv[c] * (skinning[k] * p);
          if (dominant < 0 || wv[c] > wv[dominant]) dominant = c;
        }
        if (dominant < 0 || !(std::abs(skinned[3]) > 1e-12)) continue;
        by_joint[static_cast<int>(jv[dominant])].push_back(skinned.head<3>() / skinned[3]);
      }
    }
  }
  return by_joint;
}

// A joint's body points in its link frame: its vertices, thinned to at most `max_points`
// spread over them (each next the one farthest from those kept, from the lowest in the rest
// pose), so that whichever way the joint turns its lowest points are among them.
std::vector<Eigen::Vector3d> BodyPoints(const std::vector<Eigen::Vector3d>& world_points,
                                        const ik::Frame<double>& world_from_link,
                                        size_t max_points) {
  std::vector<Eigen::Vector3d> kept;
  if (world_points.empty()) return kept;
  std::vector<double> distance(world_points.size(), 1e300);
  size_t next = 0;
  for (size_t i = 1; i < world_points.size(); ++i)
    if (world_points[i].y() < world_points[next].y()) next = i;
  while (kept.size() < std::min(max_points, world_points.size())) {
    const Eigen::Vector3d p = world_points[next];
    kept.push_back(world_from_link.R.transpose() * (p - world_from_link.p));
    for (size_t i = 0; i < world_points.size(); ++i)
      distance[i] = std::min(distance[i], (world_points[i] - p).norm());
    next =
        static_cast<size_t>(std::max_element(distance.begin(), distance.end()) - distance.begin());
    if (distance[next] < 1e-9) break;
  }
  return kept;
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
  // The skeleton's rest frames (every DOF zero) are the nodes' world frames, scaled.
  const auto vertices = SkinnedRestVertices(model, static_cast<int>(skin_index), parent);
  if (!vertices.empty()) {
    const auto rest_frames = ik::ComputeWorldFrames(s, Eigen::VectorXd::Zero(s.num_dofs()));
    target.soles.resize(s.joints.size());
    for (size_t k = 0; k < vertices.size(); ++k) {
      std::vector<Eigen::Vector3d> points = vertices[k];
      for (auto& p : points) p *= target.metres_per_unit;
      for (const auto& p : points)
        target.rest_ground_y = std::min(target.rest_ground_y.value_or(p.y()), p.y());
      const int joint = joint_of_node.at(skin.joints[k]);
      target.soles[joint] = BodyPoints(points, rest_frames[joint], kSolePoints);
    }
  }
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
