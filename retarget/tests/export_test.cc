// Tests of the glTF and BVH writers: the files are read back (tinygltf; a small BVH reader
// here) and their poses compared with forward kinematics.
#include "muybridge/retarget/export.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "test_skeleton.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;
using testing::TestMotion;
using testing::TestSkeleton;

// A fresh, empty folder per test, unique to this process (several builds may run their
// tests at once), removed when the test ends.
class TestFolder {
 public:
  explicit TestFolder(const std::string& name)
      : path_(fs::temp_directory_path() /
              ("muybridge_retarget_test_" + std::to_string(::getpid()) + "_" + name)) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TestFolder() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

std::vector<std::string> FolderEntries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

Eigen::Matrix3d LocalRotation(const ik::Skeleton& s, int j, const Eigen::VectorXd& q) {
  return s.joints[j].rest_rotation.toRotationMatrix() *
         ik::JointMotion<double>(s.joints[j], q.data() + s.dof_offset(j));
}

// Reads a float accessor's values (tightly packed or strided).
std::vector<float> ReadFloats(const tinygltf::Model& model, int accessor_index) {
  const tinygltf::Accessor& a = model.accessors.at(accessor_index);
  EXPECT_EQ(a.componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
  const tinygltf::BufferView& view = model.bufferViews.at(a.bufferView);
  const tinygltf::Buffer& buffer = model.buffers.at(view.buffer);
  const int n = tinygltf::GetNumComponentsInType(a.type);
  const size_t stride = view.byteStride ? view.byteStride : n * sizeof(float);
  std::vector<float> out(a.count * n);
  for (size_t i = 0; i < a.count; ++i)
    std::memcpy(&out[i * n], buffer.data.data() + view.byteOffset + a.byteOffset + i * stride,
                n * sizeof(float));
  return out;
}

// A node's local transform (translation, rotation; no scale or matrix in our files).
ik::Frame<double> NodeFrame(const tinygltf::Node& node) {
  ik::Frame<double> f;
  if (node.translation.size() == 3)
    f.p = {node.translation[0], node.translation[1], node.translation[2]};
  if (node.rotation.size() == 4)
    f.R = Eigen::Quaterniond(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2])
              .toRotationMatrix();
  return f;
}

class GltfExportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    s_ = TestSkeleton();
    m_ = TestMotion(s_);
    path_ = dir_.path() / "clip.glb";
    WriteGltfClip(path_, s_, m_, GltfExportOptions{});
    tinygltf::TinyGLTF loader;
    std::string err, warn;
    ASSERT_TRUE(loader.LoadBinaryFromFile(&model_, &err, &warn, path_.string())) << err;
    EXPECT_TRUE(err.empty()) << err;
    EXPECT_TRUE(warn.empty()) << warn;
  }
  // The sampler output of the channel that animates `node`'s `target_path`, or -1.
  int ChannelOutput(int node, const std::string& target_path) const {
    const tinygltf::Animation& a = model_.animations.at(0);
    for (const auto& c : a.channels)
      if (c.target_node == node && c.target_path == target_path)
        return a.samplers.at(c.sampler).output;
    return -1;
  }

  ik::Skeleton s_;
  ik::Motion m_;
  TestFolder dir_{"gltf"};
  fs::path path_;
  tinygltf::Model model_;
};

TEST_F(GltfExportTest, StructureMatchesTheSkeleton) {
  const int J = static_cast<int>(s_.joints.size());
  ASSERT_EQ(static_cast<int>(model_.nodes.size()), J + 1);  // joints + the mesh node
  for (int j = 0; j < J; ++j) EXPECT_EQ(model_.nodes[j].name, s_.joints[j].name);
  ASSERT_EQ(model_.skins.size(), 1u);
  std::vector<int> all_joints(J);
  for (int j = 0; j < J; ++j) all_joints[j] = j;
  EXPECT_EQ(model_.skins[0].joints, all_joints);
  // The skinned mesh node is a root of the scene and no node's child.
  int mesh_node = -1;
  for (size_t i = 0; i < model_.nodes.size(); ++i)
    if (model_.nodes[i].mesh >= 0) mesh_node = static_cast<int>(i);
  ASSERT_GE(mesh_node, 0);
  EXPECT_EQ(model_.nodes[mesh_node].skin, 0);
  const auto& roots = model_.scenes.at(0).nodes;
  EXPECT_NE(std::find(roots.begin(), roots.end(), mesh_node), roots.end());
  for (const auto& n : model_.nodes)
    EXPECT_EQ(std::find(n.children.begin(), n.children.end(), mesh_node), n.children.end());
  // Hierarchy as the skeleton's.
  for (int j = 1; j < J; ++j) {
    const auto& ch = model_.nodes[s_.joints[j].parent].children;
    EXPECT_NE(std::find(ch.begin(), ch.end(), j), ch.end()) << s_.joints[j].name;
  }
  // One animation, a rotation channel per joint and the root's translation.
  ASSERT_EQ(model_.animations.size(), 1u);
  EXPECT_EQ(model_.animations[0].name, "take");
  EXPECT_EQ(static_cast<int>(model_.animations[0].channels.size()), J + 1);
  for (int j = 0; j < J; ++j) EXPECT_GE(ChannelOutput(j, "rotation"), 0);
  EXPECT_GE(ChannelOutput(0, "translation"), 0);
  for (const auto& sampler : model_.animations[0].samplers)
    EXPECT_EQ(sampler.interpolation, "LINEAR");
  // Mesh: one primitive with the skinning attributes; POSITION and the time input carry
  // min/max that bound (and are reached by) their values.
  ASSERT_EQ(model_.meshes.size(), 1u);
  const auto& prim = model_.meshes[0].primitives.at(0);
  for (const char* attr : {"POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0"})
    EXPECT_EQ(prim.attributes.count(attr), 1u) << attr;
  EXPECT_GE(prim.indices, 0);
  const tinygltf::Accessor& pos = model_.accessors[prim.attributes.at("POSITION")];
  ASSERT_EQ(pos.minValues.size(), 3u);
  ASSERT_EQ(pos.maxValues.size(), 3u);
  EXPECT_EQ(pos.count, 24u * J);
  const std::vector<float> p = ReadFloats(model_, prim.attributes.at("POSITION"));
  for (int k = 0; k < 3; ++k) {
    float lo = 1e30f, hi = -1e30f;
    for (size_t i = k; i < p.size(); i += 3) lo = std::min(lo, p[i]), hi = std::max(hi, p[i]);
    EXPECT_EQ(lo, pos.minValues[k]);
    EXPECT_EQ(hi, pos.maxValues[k]);
  }
  const int input = model_.animations[0].samplers[0].input;
  const std::vector<float> times = ReadFloats(model_, input);
  ASSERT_EQ(times.size(), m_.frames.size());
  for (size_t i = 0; i < times.size(); ++i) {
    EXPECT_FLOAT_EQ(times[i], m_.frames[i] / m_.fps);  // frame numbers, gaps kept
    if (i > 0) {
      EXPECT_GT(times[i], times[i - 1]);
    }
  }
  ASSERT_EQ(model_.accessors[input].minValues.size(), 1u);
  ASSERT_EQ(model_.accessors[input].maxValues.size(), 1u);
  EXPECT_EQ(model_.accessors[input].minValues[0], times.front());
  EXPECT_EQ(model_.accessors[input].maxValues[0], times.back());
  // Every buffer view starts on a 4-byte boundary.
  for (const auto& v : model_.bufferViews) EXPECT_EQ(v.byteOffset % 4, 0u);
}

TEST_F(GltfExportTest, RotationKeysReproduceForwardKinematics) {
  const int J = static_cast<int>(s_.joints.size());
  const std::vector<float> translations = ReadFloats(model_, ChannelOutput(0, "translation"));
  std::vector<std::vector<float>> rotations(J);
  for (int j = 0; j < J; ++j) rotations[j] = ReadFloats(model_, ChannelOutput(j, "rotation"));
  int raw_sign_changes = 0;  // how often the continuity fix was needed (the test needs some)
  for (size_t k = 0; k < m_.poses.size(); ++k) {
    const std::vector<ik::Frame<double>> fk = ik::ComputeWorldFrames(s_, m_.poses[k]);
    std::vector<ik::Frame<double>> world(J);
    for (int j = 0; j < J; ++j) {
      const float* r = &rotations[j][4 * k];
      const Eigen::Quaterniond q(r[3], r[0], r[1], r[2]);                 // stored x, y, z, w
      EXPECT_NEAR(q.norm(), 1.0, 1e-6) << "joint " << j << " key " << k;  // float rounding
      if (k > 0) {
        const float* rp = &rotations[j][4 * (k - 1)];
        const double dot = r[0] * rp[0] + r[1] * rp[1] + r[2] * rp[2] + r[3] * rp[3];
        EXPECT_GE(dot, 0.0) << "joint " << j << " key " << k;
        const Eigen::Quaterniond a(LocalRotation(s_, j, m_.poses[k - 1]));
        const Eigen::Quaterniond b(LocalRotation(s_, j, m_.poses[k]));
        if (a.dot(b) < 0) ++raw_sign_changes;
      }
      // The key is the FK local rotation rest_rotation·M (1e-6 rad: float storage).
      EXPECT_LT(ik::RotationAngleBetween(q.toRotationMatrix(), LocalRotation(s_, j, m_.poses[k])),
                1e-6)
          << "joint " << j << " key " << k;
      ik::Frame<double> local = NodeFrame(model_.nodes[j]);
      local.R = q.normalized().toRotationMatrix();
      if (j == 0) {
        local.p = Eigen::Vector3f(&translations[3 * k]).cast<double>();
        world[j] = local;
      } else {
        world[j] = world[s_.joints[j].parent] * local;
      }
      // World joint centres as FK's (1e-5 m: float storage over a 1.2 m chain).
      EXPECT_LT((world[j].p - fk[j].p).norm(), 1e-5) << "joint " << j << " key " << k;
    }
  }
  EXPECT_GT(raw_sign_changes, 0) << "the test motion should exercise the sign continuity";
}

TEST_F(GltfExportTest, InverseBindMatricesUndoTheRestPoseAndBoxesSitOnTheirBones) {
  const int J = static_cast<int>(s_.joints.size());
  const std::vector<float> ibm = ReadFloats(model_, model_.skins[0].inverseBindMatrices);
  ASSERT_EQ(ibm.size(), 16u * J);
  std::vector<Eigen::Matrix4d> world(J);
  for (int j = 0; j < J; ++j) {
    const ik::Frame<double> f = NodeFrame(model_.nodes[j]);
    Eigen::Matrix4d local = Eigen::Matrix4d::Identity();
    local.topLeftCorner<3, 3>() = f.R;
    local.topRightCorner<3, 1>() = f.p;
    world[j] = j == 0 ? local : world[s_.joints[j].parent] * local;
    const Eigen::Matrix4d inv = Eigen::Map<const Eigen::Matrix4f>(&ibm[16 * j]).cast<double>();
    EXPECT_TRUE((inv * world[j]).isIdentity(1e-6)) << "joint " << j;  // float storage
    EXPECT_EQ(inv(3, 0), 0.0);
    EXPECT_EQ(inv(3, 3), 1.0);
  }
  // Each vertex, taken into its joint's link frame by the inverse bind matrix, lies on the
  // joint's body box (within 1e-5 m).
  const auto& prim = model_.meshes[0].primitives[0];
  const std::vector<float> p = ReadFloats(model_, prim.attributes.at("POSITION"));
  const tinygltf::Accessor& ja = model_.accessors[prim.attributes.at("JOINTS_0")];
  ASSERT_EQ(ja.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
  const tinygltf::BufferView& jv = model_.bufferViews[ja.bufferView];
  const unsigned char* joints = model_.buffers[0].data.data() + jv.byteOffset + ja.byteOffset;
  for (size_t v = 0; v < ja.count; ++v) {
    const int j = joints[4 * v];
    ASSERT_LT(j, J);
    const Eigen::Matrix4d inv = Eigen::Map<const Eigen::Matrix4f>(&ibm[16 * j]).cast<double>();
    const Eigen::Vector3d x =
        (inv * Eigen::Vector4d(p[3 * v], p[3 * v + 1], p[3 * v + 2], 1)).head<3>();
    const Eigen::Vector3d d =
        (x - s_.joints[j].body.center).cwiseAbs() - s_.joints[j].body.size / 2;
    EXPECT_LT(d.maxCoeff(), 1e-5) << "vertex " << v;
    EXPECT_GT(d.maxCoeff(), -1e-5) << "vertex " << v << " is inside its box, not on it";
  }
}

TEST(GltfExport, JointsWithoutBodiesGetABoxAlongTheBone) {
  ik::Skeleton s = TestSkeleton();
  for (auto& j : s.joints) j.body = ik::Box{};
  const ik::Motion m = TestMotion(s);
  const TestFolder folder("no_bodies");
  const fs::path path = folder.path() / "clip.glb";
  WriteGltfClip(path, s, m, GltfExportOptions{});
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, path.string())) << err;
  const auto& prim = model.meshes.at(0).primitives.at(0);
  const std::vector<float> p = ReadFloats(model, prim.attributes.at("POSITION"));
  const std::vector<float> ibm = ReadFloats(model, model.skins.at(0).inverseBindMatrices);
  ASSERT_EQ(p.size(), 3u * 24 * s.joints.size());
  // The hip's 24 vertices (joint 1), in its link frame, span the bone to the knee at
  // (0, -0.4, 0): y from -0.4 to 0, a thin section around the bone (1e-5 m: float storage).
  const Eigen::Matrix4d inv = Eigen::Map<const Eigen::Matrix4f>(&ibm[16]).cast<double>();
  double y_min = 1e9, y_max = -1e9, radial = 0;
  for (int v = 24; v < 48; ++v) {
    const Eigen::Vector3d x =
        (inv * Eigen::Vector4d(p[3 * v], p[3 * v + 1], p[3 * v + 2], 1)).head<3>();
    y_min = std::min(y_min, x.y());
    y_max = std::max(y_max, x.y());
    radial = std::max(radial, std::hypot(x.x(), x.z()));
  }
  EXPECT_NEAR(y_min, -0.4, 1e-5);
  EXPECT_NEAR(y_max, 0.0, 1e-5);
  EXPECT_GT(radial, 0.01);
  EXPECT_LT(radial, 0.06);
}

TEST(GltfExport, TextGltfEmbedsItsBuffer) {
  const ik::Skeleton s = TestSkeleton();
  const ik::Motion m = TestMotion(s);
  const TestFolder folder("gltf_text");
  const fs::path& dir = folder.path();
  GltfExportOptions options;
  options.binary = false;
  WriteGltfClip(dir / "clip.gltf", s, m, options);
  EXPECT_EQ(FolderEntries(dir), std::vector<std::string>{"clip.gltf"});
  const std::string text = ReadTextFile(dir / "clip.gltf");
  EXPECT_NE(text.find("data:application/octet-stream;base64,"), std::string::npos);
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadASCIIFromFile(&model, &err, &warn, (dir / "clip.gltf").string())) << err;
  EXPECT_EQ(model.nodes.size(), s.joints.size() + 1);
  EXPECT_EQ(model.animations.at(0).channels.size(), s.joints.size() + 1);
}

TEST(GltfExport, RejectsBadInputAndLeavesNothingBehind) {
  const ik::Skeleton s = TestSkeleton();
  const TestFolder folder("errors");
  const fs::path& dir = folder.path();
  const fs::path out = dir / "clip.glb";
  ik::Motion empty;
  EXPECT_THROW(WriteGltfClip(out, s, empty, GltfExportOptions{}), Error);
  EXPECT_THROW(WriteBvh(dir / "clip.bvh", s, empty), Error);
  try {
    WriteGltfClip(out, s, empty, GltfExportOptions{});
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("clip.glb"), std::string::npos) << e.what();
  }
  ik::Motion wrong_size = TestMotion(s);
  wrong_size.poses[3].resize(s.num_dofs() - 1);
  EXPECT_THROW(WriteGltfClip(out, s, wrong_size, GltfExportOptions{}), Error);
  ik::Motion unordered = TestMotion(s);
  std::swap(unordered.frames[4], unordered.frames[5]);
  EXPECT_THROW(WriteGltfClip(out, s, unordered, GltfExportOptions{}), Error);
  ik::Motion negative = TestMotion(s);
  for (int& f : negative.frames) f -= 5;
  EXPECT_THROW(WriteGltfClip(out, s, negative, GltfExportOptions{}), Error);
  ik::Motion not_finite = TestMotion(s);
  not_finite.poses[2][5] = std::nan("");
  EXPECT_THROW(WriteBvh(dir / "clip.bvh", s, not_finite), Error);
  ik::Motion mismatch = TestMotion(s);
  mismatch.frames.pop_back();
  EXPECT_THROW(WriteGltfClip(out, s, mismatch, GltfExportOptions{}), Error);
  EXPECT_TRUE(FolderEntries(dir).empty());

  // A failure after the temporary file was written (the target is a folder, so the rename
  // fails) leaves no temporary file behind.
  fs::create_directories(dir / "clip.glb");
  fs::create_directories(dir / "clip.bvh");
  std::ofstream(dir / "clip.glb" / "keep") << "x";
  std::ofstream(dir / "clip.bvh" / "keep") << "x";
  const ik::Motion m = TestMotion(s);
  EXPECT_THROW(WriteGltfClip(out, s, m, GltfExportOptions{}), Error);
  EXPECT_THROW(WriteBvh(dir / "clip.bvh", s, m), Error);
  EXPECT_EQ(FolderEntries(dir), (std::vector<std::string>{"clip.bvh", "clip.glb"}));
}

// A minimal BVH reader for the test: joints with offsets and channels, and the frames.
struct BvhJoint {
  std::string name;
  int parent = -1;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  std::vector<std::string> channels;
};
struct BvhFile {
  std::vector<BvhJoint> joints;
  int end_sites = 0;
  int frames = 0;
  double frame_time = 0;
  std::vector<std::vector<double>> values;
};

BvhFile ReadBvh(const fs::path& path) {
  std::istringstream in(ReadTextFile(path));
  BvhFile bvh;
  std::string tok;
  std::vector<int> stack;  // open joints (-1 for an End Site)
  int pending = -1;
  in >> tok;
  EXPECT_EQ(tok, "HIERARCHY");
  while (in >> tok && tok != "MOTION") {
    if (tok == "ROOT" || tok == "JOINT") {
      BvhJoint j;
      in >> j.name;
      j.parent = stack.empty() ? -1 : stack.back();
      bvh.joints.push_back(j);
      pending = static_cast<int>(bvh.joints.size()) - 1;
    } else if (tok == "End") {
      in >> tok;  // "Site"
      ++bvh.end_sites;
      pending = -1;
    } else if (tok == "{") {
      stack.push_back(pending);
    } else if (tok == "}") {
      stack.pop_back();
    } else if (tok == "OFFSET") {
      Eigen::Vector3d o;
      in >> o.x() >> o.y() >> o.z();
      if (stack.back() >= 0) bvh.joints[stack.back()].offset = o;
    } else if (tok == "CHANNELS") {
      int n = 0;
      in >> n;
      for (int i = 0; i < n; ++i) {
        in >> tok;
        bvh.joints[stack.back()].channels.push_back(tok);
      }
    }
  }
  EXPECT_TRUE(stack.empty());
  in >> tok >> bvh.frames;  // "Frames:"
  EXPECT_EQ(tok, "Frames:");
  in >> tok >> tok >> bvh.frame_time;  // "Frame Time:"
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::vector<double> v;
    double x;
    while (ls >> x) v.push_back(x);
    if (!v.empty()) bvh.values.push_back(v);
  }
  return bvh;
}

// World joint positions (metres) of one BVH frame, read as BVH readers do: local =
// Translate(offset [+ position channels]) · R(ch1)·R(ch2)·R(ch3), angles in degrees.
std::vector<Eigen::Vector3d> BvhJointPositions(const BvhFile& bvh, const std::vector<double>& v) {
  std::vector<ik::Frame<double>> world(bvh.joints.size());
  std::vector<Eigen::Vector3d> out;
  size_t at = 0;
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    ik::Frame<double> local;
    local.p = bvh.joints[j].offset;
    for (const std::string& c : bvh.joints[j].channels) {
      const double x = v.at(at++);
      const char axis = static_cast<char>(std::tolower(c[0]));
      if (c.find("position") != std::string::npos) {
        local.p[axis - 'x'] += x;
      } else {
        local.R = local.R * ik::AxisRotation<double>(axis, x * M_PI / 180);
      }
    }
    world[j] = bvh.joints[j].parent < 0 ? local : world[bvh.joints[j].parent] * local;
    out.push_back(world[j].p / 100);  // centimetres
  }
  return out;
}

TEST(BvhExport, HierarchyChannelsAndFramesReadBack) {
  const ik::Skeleton s = TestSkeleton();
  const ik::Motion m = TestMotion(s);
  const TestFolder folder("bvh");
  const fs::path& dir = folder.path();
  WriteBvh(dir / "clip.bvh", s, m);
  EXPECT_EQ(FolderEntries(dir), std::vector<std::string>{"clip.bvh"});
  const BvhFile bvh = ReadBvh(dir / "clip.bvh");
  ASSERT_EQ(bvh.joints.size(), s.joints.size());
  EXPECT_EQ(bvh.end_sites, 1);  // the ankle is the only leaf
  int channels = 0;
  for (size_t j = 0; j < s.joints.size(); ++j) {
    EXPECT_EQ(bvh.joints[j].name, s.joints[j].name);  // this skeleton is already depth-first
    EXPECT_EQ(bvh.joints[j].channels.size(), j == 0 ? 6u : 3u);
    channels += static_cast<int>(bvh.joints[j].channels.size());
  }
  EXPECT_EQ(channels, 6 + 3 * (static_cast<int>(s.joints.size()) - 1));
  // Every frame number from the first to the last, the gap (10, 11) filled.
  EXPECT_EQ(bvh.frames, m.frames.back() - m.frames.front() + 1);
  ASSERT_EQ(static_cast<int>(bvh.values.size()), bvh.frames);
  EXPECT_NEAR(bvh.frame_time, 1 / m.fps, 1e-9);
  for (const auto& v : bvh.values) EXPECT_EQ(static_cast<int>(v.size()), channels);
  // OFFSET in centimetres.
  EXPECT_NEAR(bvh.joints[2].offset.y(), -40.0, 1e-9);
}

TEST(BvhExport, WorldPosesAreReproducedAndAnglesAreContinuous) {
  const ik::Skeleton s = TestSkeleton();
  const ik::Motion m = TestMotion(s);
  const TestFolder folder("bvh_poses");
  const fs::path& dir = folder.path();
  WriteBvh(dir / "clip.bvh", s, m);
  const BvhFile bvh = ReadBvh(dir / "clip.bvh");
  ASSERT_EQ(static_cast<int>(bvh.values.size()), 32);
  for (size_t k = 0; k < m.frames.size(); ++k) {
    const int row = m.frames[k] - m.frames.front();
    const std::vector<Eigen::Vector3d> p = BvhJointPositions(bvh, bvh.values[row]);
    const std::vector<ik::Frame<double>> fk = ik::ComputeWorldFrames(s, m.poses[k]);
    for (size_t j = 0; j < s.joints.size(); ++j)  // 1e-6 m: 6 decimals of cm and degrees
      EXPECT_LT((p[j] - fk[j].p).norm(), 1e-6) << "frame " << m.frames[k] << " joint " << j;
  }
  // Frames 10 and 11 (left out of the motion) lie between 9 and 12: the root position is
  // interpolated linearly.
  const Eigen::Vector3d p9 = m.poses[m.IndexOf(9)].head<3>(),
                        p12 = m.poses[m.IndexOf(12)].head<3>();
  const std::vector<Eigen::Vector3d> p10 = BvhJointPositions(bvh, bvh.values[10]);
  EXPECT_LT((p10[0] - (p9 + (p12 - p9) / 3)).norm(), 1e-6);
  // Unwrapped: no channel jumps by more than 30 degrees between frames, though the root
  // turns 1.28 times about y (so its angle passes 360).
  double max_root_y = 0;
  for (size_t r = 1; r < bvh.values.size(); ++r)
    for (size_t c = 3; c < bvh.values[r].size(); ++c)
      EXPECT_LT(std::abs(bvh.values[r][c] - bvh.values[r - 1][c]), 30.0)
          << "row " << r << " col " << c;
  for (const auto& v : bvh.values) max_root_y = std::max(max_root_y, std::abs(v[5]));
  EXPECT_GT(max_root_y, 360.0);
}

}  // namespace
}  // namespace muybridge::retarget
