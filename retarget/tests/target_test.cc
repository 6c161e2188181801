// Tests of retarget targets on the real files (the Khronos Fox, a CMU BVH clip; skipped
// when ../shared/data is absent) and of the shipped maps.
#include "muybridge/retarget/target.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/retarget/bvh.h"
#include "muybridge/retarget/retarget.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;

fs::path Data(const std::string& rel) { return fs::path(MUYBRIDGE_SHARED_DATA_DIR) / rel; }

TEST(Target, FoxSkinBecomesAMetreSkeleton) {
  const fs::path fox = Data("gltf/Fox.glb");
  if (!fs::exists(fox)) GTEST_SKIP() << fox << " is absent";
  const Target t = ReadTarget(fox);
  EXPECT_EQ(t.kind, TargetKind::kGltf);
  ASSERT_EQ(t.skeleton.joints.size(), 24u);
  EXPECT_EQ(t.skeleton.joints[0].name, "_rootJoint");
  EXPECT_DOUBLE_EQ(t.metres_per_unit, 0.01);
  const int hip = t.skeleton.Find("b_Hip_01");
  ASSERT_GE(hip, 0);
  const auto w = ik::ComputeWorldFrames(t.skeleton, Eigen::VectorXd::Zero(t.skeleton.num_dofs()));
  // b_Hip_01 is 42.9 cm above the root (the node translations through b_Root_00's -90° x).
  EXPECT_NEAR(w[hip].p.y(), 0.429, 1e-3);
  // Left is +x (the Fox faces +z, as the project's subjects).
  EXPECT_GT(w[t.skeleton.Find("b_LeftLeg01_015")].p.x(), 0.0);
  EXPECT_GT(w[t.skeleton.Find("b_Head_05")].p.z(), w[hip].p.z());

  // The skinned mesh in the rest pose: its lowest vertex is the ground the Fox stands on,
  // at or below its lowest joint (the paw pads below the toe joints), and every paw carries
  // body points whose lowest is on that ground (1 mm).
  ASSERT_TRUE(t.rest_ground_y.has_value());
  double lowest_joint = 1e300;
  for (const auto& f : w) lowest_joint = std::min(lowest_joint, f.p.y());
  EXPECT_LE(*t.rest_ground_y, lowest_joint + 1e-9);
  EXPECT_GT(*t.rest_ground_y, lowest_joint - 0.05);
  ASSERT_EQ(t.soles.size(), t.skeleton.joints.size());
  for (const char* paw :
       {"b_LeftHand_011", "b_RightHand_08", "b_LeftFoot02_018", "b_RightFoot02_022"}) {
    const int j = t.skeleton.Find(paw);
    ASSERT_GE(j, 0) << paw;
    ASSERT_FALSE(t.soles[j].empty()) << paw;
    EXPECT_LE(t.soles[j].size(), 64u);
    double low = 1e300;
    for (const auto& p : t.soles[j]) low = std::min(low, (w[j].p + w[j].R * p).y());
    EXPECT_NEAR(low, *t.rest_ground_y, 1e-3) << paw;
  }
}

TEST(Target, FoxOutputKeepsItsFileAndAddsTheAnimationFirst) {
  const fs::path fox = Data("gltf/Fox.glb");
  if (!fs::exists(fox)) GTEST_SKIP() << fox << " is absent";
  const Target t = ReadTarget(fox);
  ik::Motion m;
  m.fps = 30;
  for (int f = 0; f < 5; ++f) {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(t.skeleton.num_dofs());
    q[0] = 0.1 * f;  // metres
    q[t.skeleton.dof_offset(t.skeleton.Find("b_Neck_04"))] = 0.1 * f;
    m.frames.push_back(f);
    m.poses.push_back(q);
  }
  const fs::path out =
      fs::temp_directory_path() / ("muybridge_target_test_" + std::to_string(::getpid()) + ".glb");
  WriteGltfTarget(out, t, m, "retarget");
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int,
                           const unsigned char*, int, void*) { return true; },
                        nullptr);
  tinygltf::Model model;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, out.string())) << err;
  fs::remove(out);
  ASSERT_EQ(model.animations.size(), 4u);
  EXPECT_EQ(model.animations[0].name, "retarget");
  EXPECT_EQ(model.animations[1].name, "Survey");
  EXPECT_EQ(model.meshes.size(), 1u);
  EXPECT_EQ(model.images.size(), 1u);
  EXPECT_EQ(model.skins[0].joints.size(), 24u);
  // 24 rotation channels and one translation; the translation is in centimetres.
  const tinygltf::Animation& a = model.animations[0];
  EXPECT_EQ(a.channels.size(), 25u);
  const tinygltf::AnimationChannel& last = a.channels.back();
  EXPECT_EQ(last.target_path, "translation");
  const tinygltf::Accessor& acc = model.accessors[a.samplers[last.sampler].output];
  ASSERT_EQ(acc.maxValues.size(), 3u);
  EXPECT_NEAR(acc.maxValues[0], 40.0, 1e-4);  // 0.4 m
  // The first key of an unmoved joint is its node's rest rotation.
  for (const auto& c : a.channels) {
    if (c.target_path != "rotation" || model.nodes[c.target_node].name != "b_Hip_01") continue;
    const tinygltf::Accessor& r = model.accessors[a.samplers[c.sampler].output];
    const tinygltf::BufferView& v = model.bufferViews[r.bufferView];
    const float* q =
        reinterpret_cast<const float*>(model.buffers[0].data.data() + v.byteOffset + r.byteOffset);
    const auto& rest = model.nodes[c.target_node].rotation;
    for (int k = 0; k < 4; ++k) EXPECT_NEAR(q[k], rest[k], 1e-6);
  }
}

TEST(Target, CmuBvhIsReadInCmuUnits) {
  const fs::path file = Data("bvh/cmu_131_01.bvh");
  if (!fs::exists(file)) GTEST_SKIP() << file << " is absent";
  const Target t = ReadTarget(file);
  EXPECT_EQ(t.kind, TargetKind::kBvh);
  EXPECT_EQ(t.skeleton.joints.size(), 31u);
  EXPECT_DOUBLE_EQ(t.metres_per_unit, kCmuMetresPerUnit);
}

TEST(Target, UnknownFilesAreRejectedByName) {
  EXPECT_THROW(ReadTarget("/nonexistent/fox.glb"), Error);
  const fs::path bad =
      fs::temp_directory_path() / ("muybridge_target_test_" + std::to_string(::getpid()) + ".glb");
  WriteFileAtomic(bad, "not a glb");
  try {
    ReadTarget(bad);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).rfind(bad.string(), 0), 0u) << e.what();
  }
  fs::remove(bad);
}

// The shipped maps read, and the CMU ones fit the CMU skeleton.
TEST(Maps, ShippedMapsReadAndFitTheirTargets) {
  const fs::path maps = fs::path(MUYBRIDGE_SOURCE_DIR) / "retarget" / "maps";
  for (const char* name : {"horse_to_fox.json", "human_to_cmu.json", "cmu_to_human.json"}) {
    const JointMap m = ReadJointMap(maps / name);
    EXPECT_GE(m.joints.size(), 15u) << name;
    EXPECT_EQ(m.feet.size(), 4u) << name;
  }
  const fs::path fox = Data("gltf/Fox.glb");
  if (!fs::exists(fox)) GTEST_SKIP() << fox << " is absent";
  const Target t = ReadTarget(fox);
  for (const auto& [s, target_joint] : ReadJointMap(maps / "horse_to_fox.json").joints)
    EXPECT_GE(t.skeleton.Find(target_joint), 0) << target_joint;
  const Target cmu = ReadTarget(Data("bvh/cmu_131_01.bvh"));
  for (const auto& [s, target_joint] : ReadJointMap(maps / "human_to_cmu.json").joints)
    EXPECT_GE(cmu.skeleton.Find(target_joint), 0) << target_joint;
}

}  // namespace
}  // namespace muybridge::retarget
