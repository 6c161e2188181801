// The calibration board: layout, corner numbering, board.json.
#include "muybridge/capture/board.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <string>

#include "muybridge/capture/camera.h"
#include "muybridge/capture/io.h"

namespace muybridge {
namespace {
namespace fs = std::filesystem;

BoardSpec MakeBoard(int rows, int cols, double tag_size, double gap, int first_id) {
  BoardSpec b;
  b.rows = rows;
  b.cols = cols;
  b.tag_size = tag_size;
  b.gap = gap;
  b.first_id = first_id;
  return b;
}

BoardSpec TestBoard() { return MakeBoard(5, 7, 0.06, 0.015, 100); }

// An empty folder of its own under the system's temporary one (this process's id in its
// name), for a test to write into and remove.
fs::path FreshTempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  return dir;
}

TEST(Board, LayoutRowMajorFromTopLeft) {
  const BoardSpec b = TestBoard();
  EXPECT_EQ(b.num_tags(), 35);
  EXPECT_EQ(b.Index(99), -1);
  EXPECT_EQ(b.Index(100), 0);
  EXPECT_EQ(b.Index(134), 34);
  EXPECT_EQ(b.Index(135), -1);
  // Top-left tag: smallest x, smallest z (rows grow along +z); the board centre is the origin.
  EXPECT_TRUE(b.TagCenterInBoard(100).isApprox(Eigen::Vector3d(-3 * 0.075, 0, -2 * 0.075)));
  EXPECT_TRUE(b.TagCenterInBoard(106).isApprox(Eigen::Vector3d(3 * 0.075, 0, -2 * 0.075)));
  EXPECT_TRUE(b.TagCenterInBoard(107).isApprox(Eigen::Vector3d(-3 * 0.075, 0, -1 * 0.075)));
  EXPECT_TRUE(b.TagCenterInBoard(117).isApprox(Eigen::Vector3d(0, 0, 0)));
  EXPECT_THROW(b.TagCenterInBoard(135), Error);
  EXPECT_THROW(b.CornerInBoard(100, 4), Error);
  EXPECT_TRUE(b.CornerInBoard(117, -1).isApprox(b.TagCenterInBoard(117)));
}

// CornerInBoard is BoardFromTag applied to ik::Marker's corners (-s/2,-s/2), (s/2,-s/2),
// (s/2,s/2), (-s/2,s/2) in the tag frame; BoardFromTag is a rotation with the tag's face
// normal along board +y and its up along board -z.
TEST(Board, CornersMatchTagFrame) {
  const BoardSpec b = TestBoard();
  const double h = 0.03;
  const Eigen::Vector3d in_tag[4] = {{-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}};
  for (int id : {100, 112, 134}) {
    const Eigen::Isometry3d T = b.BoardFromTag(id);
    EXPECT_NEAR(T.rotation().determinant(), 1.0, 1e-12);
    EXPECT_TRUE((T.rotation() * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitY()));
    EXPECT_TRUE((T.rotation() * Eigen::Vector3d::UnitY()).isApprox(-Eigen::Vector3d::UnitZ()));
    for (int k = 0; k < 4; ++k) EXPECT_TRUE((T * in_tag[k]).isApprox(b.CornerInBoard(id, k))) << k;
  }
}

// A camera in front of the board, upright (image up = board -z), sees corner 0 at the
// bottom-left, 1 bottom-right, 2 top-right, 3 top-left of every tag, and the first tag at the
// image's top-left.
TEST(Board, CornersAsSeenFromTheFront) {
  const BoardSpec b = TestBoard();
  Camera cam;
  cam.K << 1000, 0, 640, 0, 1000, 360, 0, 0, 1;
  // Camera axes in board coordinates: x = +x, y (image down) = +z, z (forward) = -y.
  cam.R << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  cam.t = -cam.R * Eigen::Vector3d(0, 1.0, 0);  // 1 m in front of the board
  Eigen::Vector2d c[4];
  for (int k = 0; k < 4; ++k) ASSERT_TRUE(cam.Project(b.CornerInBoard(112, k), &c[k]));
  EXPECT_LT(c[0].x(), c[1].x());  // 0 left of 1
  EXPECT_GT(c[0].y(), c[3].y());  // 0 below 3 (image v grows down)
  EXPECT_LT(c[3].x(), c[2].x());
  EXPECT_GT(c[1].y(), c[2].y());
  Eigen::Vector2d first, last;
  ASSERT_TRUE(cam.Project(b.TagCenterInBoard(100), &first));
  ASSERT_TRUE(cam.Project(b.TagCenterInBoard(134), &last));
  EXPECT_LT(first.x(), 640);
  EXPECT_LT(first.y(), 360);
  EXPECT_GT(last.x(), 640);
  EXPECT_GT(last.y(), 360);
}

TEST(Board, IsValid) {
  std::string why;
  EXPECT_TRUE(TestBoard().IsValid(&why)) << why;
  BoardSpec b = TestBoard();
  b.tag_size = 0;
  EXPECT_FALSE(b.IsValid(&why));
  b = TestBoard();
  b.family = "tag25h9";  // 35 codes: ids 100.. do not exist
  EXPECT_FALSE(b.IsValid(&why));
  EXPECT_NE(why.find("tag25h9"), std::string::npos) << why;
  b.first_id = 0;
  EXPECT_TRUE(b.IsValid(&why)) << why;
  b.gap = -0.01;
  EXPECT_FALSE(b.IsValid(&why));
}

TEST(Board, JsonRoundTripAndErrors) {
  const fs::path dir = FreshTempDir("muybridge_board_test");
  const fs::path path = dir / "calib" / "board.json";
  const BoardSpec b = TestBoard();
  WriteBoard(path, b);
  const BoardSpec back = ReadBoard(path);
  EXPECT_EQ(back.family, b.family);
  EXPECT_EQ(back.rows, b.rows);
  EXPECT_EQ(back.cols, b.cols);
  EXPECT_EQ(back.tag_size, b.tag_size);
  EXPECT_EQ(back.gap, b.gap);
  EXPECT_EQ(back.first_id, b.first_id);

  auto expect_error = [&](const std::string& text, const std::string& fragment) {
    std::ofstream(path) << text;
    try {
      ReadBoard(path);
      ADD_FAILURE() << "no error for " << text;
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_EQ(what.rfind(path.string() + ": ", 0), 0u) << what;
      EXPECT_NE(what.find(fragment), std::string::npos) << what;
    }
  };
  expect_error("{\"family\": \"tag36h11\", \"rows\": 5,", "malformed JSON");
  expect_error(
      "{\"family\": \"tag36h11\", \"rows\": 5, \"cols\": 7, \"tag_size\": 0.06, \"gap\": 0.01}",
      "missing key 'first_id'");
  expect_error(
      "{\"family\": \"tag36h11\", \"rows\": \"5\", \"cols\": 7, \"tag_size\": 0.06, "
      "\"gap\": 0.01, \"first_id\": 0}",
      "'rows' has the wrong type");
  expect_error(
      "{\"family\": \"tag36h11\", \"rows\": 5, \"cols\": 7, \"tag_size\": -0.06, "
      "\"gap\": 0.01, \"first_id\": 0}",
      "tag_size");
  expect_error("[1, 2]", "expected a JSON object");
  BoardSpec bad = b;
  bad.rows = 0;
  EXPECT_THROW(WriteBoard(dir / "bad.json", bad), Error);
  EXPECT_FALSE(fs::exists(dir / "bad.json"));
  fs::remove_all(dir);
}

// A two-faced board: the back's grid as seen from the back (the board turned about its
// vertical axis), in the plane y = -thickness, normals along -y; ids, faces and JSON.
TEST(Board, TwoFaced) {
  BoardSpec b = MakeBoard(2, 3, 0.1, 0.02, 10);
  b.back_first_id = 16;
  b.thickness = 0.01;
  std::string why;
  ASSERT_TRUE(b.IsValid(&why)) << why;
  EXPECT_EQ(b.Index(15), 5);
  EXPECT_EQ(b.Index(16), 6);
  EXPECT_EQ(b.Index(21), 11);
  EXPECT_EQ(b.Index(22), -1);
  EXPECT_EQ(b.Face(12), 0);
  EXPECT_EQ(b.Face(17), 1);
  EXPECT_EQ(b.Face(9), -1);
  EXPECT_EQ(b.TagIds(), (std::vector<int>{10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21}));
  // The back's top-left tag (as the back is seen) lies behind the front's top-right one.
  const Eigen::Vector3d front_top_right = b.TagCenterInBoard(12);
  const Eigen::Vector3d back_top_left = b.TagCenterInBoard(16);
  EXPECT_TRUE(back_top_left.isApprox(front_top_right + Eigen::Vector3d(0, -0.01, 0), 1e-12));
  // Seen from the back (from -y, upright), corner 0 is bottom-left: the larger board x
  // (left as seen from behind) and the larger z (down); corner 1 bottom-right, smaller x.
  const Eigen::Vector3d c0 = b.CornerInBoard(16, 0), c1 = b.CornerInBoard(16, 1),
                        c2 = b.CornerInBoard(16, 2);
  EXPECT_NEAR(c0.x() - back_top_left.x(), 0.05, 1e-12);
  EXPECT_NEAR(c0.z() - back_top_left.z(), 0.05, 1e-12);
  EXPECT_NEAR(c1.x() - back_top_left.x(), -0.05, 1e-12);
  EXPECT_NEAR(c2.z() - back_top_left.z(), -0.05, 1e-12);
  EXPECT_NEAR(c0.y(), -0.01, 1e-12);
  // The tag frame is proper and its normal points out of the back.
  const Eigen::Matrix3d R = b.BoardFromTag(16).linear();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  EXPECT_TRUE(R.col(2).isApprox(Eigen::Vector3d(0, -1, 0)));
  // Overlapping ids and a negative thickness are invalid.
  BoardSpec bad = b;
  bad.back_first_id = 14;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("overlap"), std::string::npos) << why;
  bad = b;
  bad.thickness = -0.01;
  EXPECT_FALSE(bad.IsValid(&why));
  // JSON: the back's keys round-trip, and a one-faced board writes none.
  const fs::path dir = FreshTempDir("muybridge_board_test2");
  WriteBoard(dir / "board.json", b);
  const BoardSpec r = ReadBoard(dir / "board.json");
  EXPECT_EQ(r.back_first_id, 16);
  EXPECT_EQ(r.thickness, 0.01);
  BoardSpec one = b;
  one.back_first_id = -1;
  WriteBoard(dir / "one.json", one);
  EXPECT_FALSE(ReadJsonFile(dir / "one.json").contains("back_first_id"));
  EXPECT_EQ(ReadBoard(dir / "one.json").back_first_id, -1);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace muybridge
