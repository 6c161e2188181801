// Tests of the BVH reader: a round trip through WriteBvh, the real CMU clip, and errors.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Core>
#include <cmath>
#include <string>
#include <system_error>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/retarget/bvh.h"
#include "muybridge/retarget/export.h"
#include "test_skeleton.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;

fs::path Scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() /
                       ("muybridge_bvh_import_test_" + std::to_string(::getpid()) + "_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

fs::path SharedData() { return fs::path(MUYBRIDGE_SHARED_DATA_DIR); }

// WriteBvh then ReadBvh: every joint of every frame at the same world position (1e-6 m;
// the file holds 1e-6 cm and 1e-6 degree, far below that).
TEST(BvhImport, RoundTripReproducesWorldJointPositions) {
  const fs::path dir = Scratch("round_trip");
  const ik::Skeleton s = testing::TestSkeleton();
  const ik::Motion m = testing::TestMotion(s);
  WriteBvh(dir / "clip.bvh", s, m);
  const BvhClip clip = ReadBvh(dir / "clip.bvh");
  ASSERT_EQ(clip.joints.size(), s.joints.size());
  EXPECT_EQ(clip.num_frames(), m.frames.back() - m.frames.front() + 1);
  EXPECT_NEAR(clip.frame_time, 1.0 / m.fps, 1e-9);
  ik::Skeleton s2;
  ik::Motion m2;
  BvhToSkeletonMotion(clip, 0.01, &s2, &m2);
  ASSERT_EQ(s2.joints.size(), s.joints.size());
  EXPECT_NEAR(m2.fps, m.fps, 1e-6);
  for (size_t k = 0; k < m.frames.size(); ++k) {
    const int row = m.frames[k] - m.frames.front();
    const auto a = ik::ComputeWorldFrames(s, m.poses[k]);
    const auto b = ik::ComputeWorldFrames(s2, m2.poses[row]);
    for (size_t j = 0; j < s.joints.size(); ++j) {
      EXPECT_EQ(s2.joints[j].name, s.joints[j].name);
      EXPECT_LT((a[j].p - b[j].p).norm(), 1e-6) << "frame " << m.frames[k] << " joint " << j;
      EXPECT_LT(ik::RotationAngleBetween(a[j].R, b[j].R), 1e-6);
    }
  }
  fs::remove_all(dir);
}

TEST(BvhImport, CmuClipReadsWith31JointsAnd994Frames) {
  const fs::path file = SharedData() / "bvh" / "cmu_131_01.bvh";
  if (!fs::exists(file)) GTEST_SKIP() << file << " is absent";
  const BvhClip clip = ReadBvh(file);
  EXPECT_EQ(clip.joints.size(), 31u);
  EXPECT_EQ(clip.num_frames(), 994);
  EXPECT_EQ(clip.values.cols(), 96);
  EXPECT_NEAR(clip.frame_time, 0.0083333, 1e-9);
  EXPECT_EQ(clip.joints[0].name, "Hips");
  EXPECT_EQ(clip.joints[0].channels.size(), 6u);
  EXPECT_EQ(clip.joints[clip.Find("LeftKnee")].parent, clip.Find("LeftHip"));
  EXPECT_TRUE(clip.joints[clip.Find("LeftToe")].has_end_site);
  // The first value of the first frame row.
  EXPECT_DOUBLE_EQ(clip.values(0, 0), 5.23);
  ik::Skeleton s;
  ik::Motion m;
  BvhToSkeletonMotion(clip, kCmuMetresPerUnit, &s, &m);
  EXPECT_EQ(s.joints.size(), 31u);
  EXPECT_EQ(m.poses.size(), 994u);
  EXPECT_NEAR(m.fps, 120.0, 0.01);
  EXPECT_EQ(s.joints[0].order, "zyx");
  // A standing adult: the head joint (its base) 1.1-1.9 m above the lowest toe, first frame.
  const auto w = ik::ComputeWorldFrames(s, m.poses[0]);
  const double head = w[s.Find("Head")].p.y();
  const double toe = std::min(w[s.Find("LeftToe")].p.y(), w[s.Find("RightToe")].p.y());
  EXPECT_GT(head - toe, 1.1);
  EXPECT_LT(head - toe, 1.9);
}

TEST(BvhImport, MalformedFilesThrowNamingTheFileAndLine) {
  const fs::path dir = Scratch("malformed");
  const std::string good_head =
      "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation "
      "Xrotation Yrotation\n End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: "
      "0.1\n";
  struct Case {
    std::string text, expect;
  };
  const Case cases[] = {
      {"ROOT a\n", "expected 'HIERARCHY'"},
      {good_head + "1 2 3 4 5\n", "line 14: frame 0 has 5 values"},
      {good_head + "1 2 3 4 5 6 7\n", "more values"},
      {good_head + "1 2 3 4 5 x\n", "'x' is not a number"},
      {"HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Wrotation\n}\n", "unknown channel"},
      {"HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n", "unexpected end of file"},
      {"HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n}\n", "expected 'MOTION'"},
  };
  for (const Case& c : cases) {
    const fs::path file = dir / "bad.bvh";
    WriteFileAtomic(file, c.text);
    try {
      ReadBvh(file);
      ADD_FAILURE() << "no error for: " << c.text;
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_EQ(what.rfind(file.string(), 0), 0u) << what;
      EXPECT_NE(what.find(c.expect), std::string::npos) << what;
      EXPECT_EQ(what.find('\n'), std::string::npos);
    }
  }
  EXPECT_THROW(ReadBvh(dir / "missing.bvh"), Error);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace muybridge::retarget
