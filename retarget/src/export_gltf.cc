// glTF 2.0 clip writer (export.h): joint nodes, a skin, one box mesh, one animation.
#include <tiny_gltf.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "export_common.h"
#include "gltf_animation.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/retarget/export.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;

// Appends arrays to the model's one buffer, each in its own buffer view starting on a
// 4-byte boundary (so every accessor is aligned to its component size), and makes an
// accessor for it. glTF is little-endian, as the machines we build for.
class BufferWriter {
 public:
  explicit BufferWriter(tinygltf::Model* model) : model_(model) { model_->buffers.resize(1); }

  // `components` values per element (3 for VEC3, 16 for MAT4, ...); `target` is the buffer
  // view's target (0 for none: animation data and inverse bind matrices must have none).
  // With `min_max`, the accessor's min and max are those of the stored values.
  template <typename T>
  int Add(const std::vector<T>& values, int component_type, int type, int components, int target,
          bool min_max, const std::string& name) {
    std::vector<unsigned char>& bytes = model_->buffers[0].data;
    while (bytes.size() % 4 != 0) bytes.push_back(0);
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = bytes.size();
    view.byteLength = values.size() * sizeof(T);
    view.target = target;
    const size_t at = bytes.size();
    bytes.resize(at + view.byteLength);
    if (view.byteLength > 0) std::memcpy(bytes.data() + at, values.data(), view.byteLength);
    model_->bufferViews.push_back(view);

    tinygltf::Accessor accessor;
    accessor.name = name;
    accessor.bufferView = static_cast<int>(model_->bufferViews.size()) - 1;
    accessor.byteOffset = 0;
    accessor.componentType = component_type;
    accessor.type = type;
    accessor.count = values.size() / components;
    if (min_max) {
      accessor.minValues.assign(components, std::numeric_limits<double>::infinity());
      accessor.maxValues.assign(components, -std::numeric_limits<double>::infinity());
      for (size_t i = 0; i < values.size(); ++i) {
        const size_t c = i % components;
        accessor.minValues[c] = std::min(accessor.minValues[c], static_cast<double>(values[i]));
        accessor.maxValues[c] = std::max(accessor.maxValues[c], static_cast<double>(values[i]));
      }
    }
    model_->accessors.push_back(accessor);
    return static_cast<int>(model_->accessors.size()) - 1;
  }

 private:
  tinygltf::Model* model_;
};

// An oriented box in a link frame: centre, link_from_box rotation, half edge lengths.
struct LinkBox {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Matrix3d link_from_box = Eigen::Matrix3d::Identity();
  Eigen::Vector3d half = Eigen::Vector3d::Constant(0.015);  // a 3 cm cube by default
};

// The box drawn for joint j (export.h): its body, else a thin box to its first child.
LinkBox BoxForJoint(const ik::Skeleton& s, int j) {
  LinkBox box;
  const ik::Joint& joint = s.joints[j];
  if (!joint.body.empty()) {
    box.center = joint.body.center;
    box.half = joint.body.size / 2;
    return box;
  }
  const std::vector<int> children = s.Children(j);
  if (children.empty()) return box;
  const Eigen::Vector3d bone = s.joints[children.front()].offset;
  const double length = bone.norm();
  if (length < 1e-6) return box;
  const Eigen::Vector3d x = bone / length;
  const Eigen::Vector3d y = x.unitOrthogonal();
  box.link_from_box.col(0) = x;
  box.link_from_box.col(1) = y;
  box.link_from_box.col(2) = x.cross(y);
  box.center = bone / 2;
  const double thickness = std::clamp(0.15 * length, 0.01, 0.06);  // metres
  box.half = Eigen::Vector3d(length / 2, thickness / 2, thickness / 2);
  return box;
}

struct MeshArrays {
  std::vector<float> positions, normals, weights;
  std::vector<uint16_t> joints;  // narrowed to bytes when every index fits
  std::vector<uint32_t> indices;
};

// Appends the 24 vertices (4 per face, flat normals) and 12 triangles of `box`, placed in
// the bind pose by `world_from_link` and skinned to `joint` with weight 1.
void AppendBox(const LinkBox& box, const ik::Frame<double>& world_from_link, int joint,
               MeshArrays* mesh) {
  // Face normal axis and the two in-face axes (u × v = n, so corners run counter-clockwise
  // seen from outside).
  static const int kFaces[6][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}};
  static const double kCorners[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
  for (int f = 0; f < 6; ++f) {
    const int* axes = kFaces[f % 3];
    const double sign = f < 3 ? 1.0 : -1.0;
    const int n = axes[0];
    // For the negative face, swap u and v to keep the winding outward.
    const int u = f < 3 ? axes[1] : axes[2];
    const int v = f < 3 ? axes[2] : axes[1];
    const uint32_t first = static_cast<uint32_t>(mesh->positions.size() / 3);
    Eigen::Vector3d normal_in_box = Eigen::Vector3d::Zero();
    normal_in_box[n] = sign;
    const Eigen::Vector3f normal =
        (world_from_link.R * box.link_from_box * normal_in_box).normalized().cast<float>();
    for (const auto& c : kCorners) {
      Eigen::Vector3d p_in_box = Eigen::Vector3d::Zero();
      p_in_box[n] = sign * box.half[n];
      p_in_box[u] = c[0] * box.half[u];
      p_in_box[v] = c[1] * box.half[v];
      const Eigen::Vector3d p = world_from_link * (box.center + box.link_from_box * p_in_box);
      for (int k = 0; k < 3; ++k) {
        mesh->positions.push_back(static_cast<float>(p[k]));
        mesh->normals.push_back(normal[k]);
      }
      mesh->joints.insert(mesh->joints.end(), {static_cast<uint16_t>(joint), 0, 0, 0});
      mesh->weights.insert(mesh->weights.end(), {1.0f, 0.0f, 0.0f, 0.0f});
    }
    mesh->indices.insert(mesh->indices.end(),
                         {first, first + 1, first + 2, first, first + 2, first + 3});
  }
}

std::vector<double> QuaternionXyzw(const Eigen::Quaterniond& q) {
  return {q.x(), q.y(), q.z(), q.w()};
}

}  // namespace

bool GltfExportOptions::IsValid(std::string* error) const {
  (void)error;  // every combination of the options is valid
  return true;
}

void WriteGltfClip(const fs::path& path, const ik::Skeleton& s, const ik::Motion& m,
                   const GltfExportOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw Error(path, "bad export options: " + why);
  internal::CheckExportInput(path, s, m);
  const int num_joints = static_cast<int>(s.joints.size());
  if (num_joints > 65535) throw Error(path, "too many joints for glTF skinning (> 65535)");
  const size_t num_keys = m.poses.size();

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "muybridge";
  BufferWriter buffer(&model);

  // The rest pose: every rotational DOF zero, the root where the clip starts.
  Eigen::VectorXd rest = Eigen::VectorXd::Zero(s.num_dofs());
  rest.head<3>() = m.poses.front().head<3>();
  const std::vector<ik::Frame<double>> world_from_rest = ik::ComputeWorldFrames(s, rest);

  // Joint nodes 0..J-1 in skeleton order, then the mesh node.
  for (int j = 0; j < num_joints; ++j) {
    const ik::Joint& joint = s.joints[j];
    tinygltf::Node node;
    node.name = joint.name;
    const Eigen::Vector3d t = j == 0 ? Eigen::Vector3d(rest.head<3>()) : joint.offset;
    node.translation = {t.x(), t.y(), t.z()};
    node.rotation = QuaternionXyzw(joint.rest_rotation.normalized());
    node.children = s.Children(j);
    model.nodes.push_back(node);
  }
  const int mesh_node = num_joints;
  {
    tinygltf::Node node;
    node.name = (s.name.empty() ? std::string("subject") : s.name) + "_mesh";
    node.mesh = 0;
    node.skin = 0;
    model.nodes.push_back(node);
  }
  tinygltf::Scene scene;
  scene.name = s.name;
  scene.nodes = {0, mesh_node};  // the skinned mesh's node is a root node
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  // Skin: inverse bind matrices (column-major MAT4) are the inverses of world_from_rest.
  std::vector<float> inverse_bind;
  inverse_bind.reserve(16 * num_joints);
  tinygltf::Skin skin;
  skin.name = s.name.empty() ? std::string("skeleton") : s.name;
  skin.skeleton = 0;
  for (int j = 0; j < num_joints; ++j) {
    const ik::Frame<double>& w = world_from_rest[j];
    Eigen::Matrix4d rest_from_world = Eigen::Matrix4d::Identity();
    rest_from_world.topLeftCorner<3, 3>() = w.R.transpose();
    rest_from_world.topRightCorner<3, 1>() = -w.R.transpose() * w.p;
    for (int k = 0; k < 16; ++k)
      inverse_bind.push_back(static_cast<float>(rest_from_world.data()[k]));
    skin.joints.push_back(j);
  }
  skin.inverseBindMatrices = buffer.Add(inverse_bind, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                        TINYGLTF_TYPE_MAT4, 16, 0, false, "inverse_bind");
  model.skins.push_back(skin);

  // Mesh: one box per joint, in the bind (rest) pose, rigidly skinned.
  MeshArrays arrays;
  for (int j = 0; j < num_joints; ++j) AppendBox(BoxForJoint(s, j), world_from_rest[j], j, &arrays);
  tinygltf::Primitive primitive;
  primitive.mode = TINYGLTF_MODE_TRIANGLES;
  primitive.material = 0;
  primitive.attributes["POSITION"] =
      buffer.Add(arrays.positions, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 3,
                 TINYGLTF_TARGET_ARRAY_BUFFER, true, "position");
  primitive.attributes["NORMAL"] =
      buffer.Add(arrays.normals, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 3,
                 TINYGLTF_TARGET_ARRAY_BUFFER, false, "normal");
  if (num_joints <= 256) {
    const std::vector<uint8_t> joints8(arrays.joints.begin(), arrays.joints.end());
    primitive.attributes["JOINTS_0"] =
        buffer.Add(joints8, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC4, 4,
                   TINYGLTF_TARGET_ARRAY_BUFFER, false, "joints");
  } else {
    primitive.attributes["JOINTS_0"] =
        buffer.Add(arrays.joints, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_VEC4, 4,
                   TINYGLTF_TARGET_ARRAY_BUFFER, false, "joints");
  }
  primitive.attributes["WEIGHTS_0"] =
      buffer.Add(arrays.weights, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, 4,
                 TINYGLTF_TARGET_ARRAY_BUFFER, false, "weights");
  // Indices may not hold the largest value of their type (primitive restart).
  if (arrays.positions.size() / 3 < 65535) {
    const std::vector<uint16_t> indices16(arrays.indices.begin(), arrays.indices.end());
    primitive.indices =
        buffer.Add(indices16, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, 1,
                   TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER, false, "indices");
  } else {
    primitive.indices =
        buffer.Add(arrays.indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, 1,
                   TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER, false, "indices");
  }
  tinygltf::Mesh mesh;
  mesh.name = model.nodes[mesh_node].name;
  mesh.primitives.push_back(primitive);
  model.meshes.push_back(mesh);

  tinygltf::Material material;
  material.name = "bone";
  material.pbrMetallicRoughness.baseColorFactor = {0.8, 0.72, 0.6, 1.0};
  material.pbrMetallicRoughness.metallicFactor = 0.0;
  material.pbrMetallicRoughness.roughnessFactor = 0.7;
  model.materials.push_back(material);

  // Animation "take": key times from the frame numbers, one sampler per channel.
  std::vector<float> times(num_keys);
  for (size_t i = 0; i < num_keys; ++i) {
    times[i] = static_cast<float>(m.frames[i] / m.fps);
    if (i > 0 && !(times[i] > times[i - 1]))
      throw Error(path, "key times do not increase in single precision at frame " +
                            std::to_string(m.frames[i]));
  }
  const int input =
      buffer.Add(times, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, 1, 0, true, "time");
  tinygltf::Animation animation;
  animation.name = "take";
  auto add_channel = [&](int node, const char* target_path, int output) {
    internal::AddLinearChannel(&animation, input, node, target_path, output);
  };

  for (int j = 0; j < num_joints; ++j) {
    std::vector<float> rotations;
    rotations.reserve(4 * num_keys);
    Eigen::Quaterniond previous = Eigen::Quaterniond::Identity();
    for (size_t i = 0; i < num_keys; ++i)
      internal::AppendContinuousQuaternion(Eigen::Quaterniond(internal::LocalRotation(s, j, m.poses[i])),
                                           i == 0, &previous, &rotations);
    add_channel(j, "rotation",
                buffer.Add(rotations, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, 4, 0,
                           false, s.joints[j].name + ".rotation"));
  }
  std::vector<float> translations;
  translations.reserve(3 * num_keys);
  for (const Eigen::VectorXd& pose : m.poses)
    for (int k = 0; k < 3; ++k) translations.push_back(static_cast<float>(pose[k]));
  add_channel(0, "translation",
              buffer.Add(translations, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 3, 0,
                         false, s.joints[0].name + ".translation"));
  model.animations.push_back(animation);

  model.buffers[0].name = "clip";
  WriteViaTemporary(path, [&](const fs::path& tmp) {
    tinygltf::TinyGLTF gltf;
    const bool ok =
        gltf.WriteGltfSceneToFile(&model, tmp.string(), /*embedImages=*/false,
                                  /*embedBuffers=*/true, /*prettyPrint=*/!options.binary,
                                  /*writeBinary=*/options.binary);
    if (!ok) throw Error(path, "tinygltf could not write the file");
  });
}

}  // namespace muybridge::retarget
