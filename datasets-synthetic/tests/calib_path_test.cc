// Tests of the calibration sequence that BoardPath makes for a rig (calib/): neighbouring
// cameras share many board views, and the board reaches every camera's image corners.
// Geometry only (no rendering): a tag counts as seen by a camera when its four corners
// project inside the image with a margin, it faces the camera within 60° and its shortest
// edge is at least 20 px (stricter than truth's 75° and 16 px, as the detector is).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <vector>

#include "muybridge/capture/board.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/synth/synth.h"

namespace muybridge::synth {
namespace {

struct Seen {
  int tags = 0;                          // tags seen
  std::vector<Eigen::Vector2d> corners;  // their corners, pixels
};

// What `cam` sees of the board at pose `q`.
Seen SeenBy(const ik::Skeleton& skel, const BoardSpec& board, const Eigen::VectorXd& q,
            const Camera& cam) {
  const auto world = ik::ComputeWorldFrames(skel, q);
  Seen s;
  for (const int id : board.TagIds()) {
    const Eigen::Vector3d normal = world[0].R * board.BoardFromTag(id).linear().col(2);
    const Eigen::Vector3d centre = world[0] * board.CornerInBoard(id, -1);
    const Eigen::Vector3d to_cam = (cam.center_in_world() - centre).normalized();
    if (to_cam.dot(normal) < std::cos(60 * M_PI / 180)) continue;
    std::array<Eigen::Vector2d, 4> px;
    bool inside = true;
    for (int k = 0; k < 4 && inside; ++k) {
      inside = cam.Project(world[0] * board.CornerInBoard(id, k), &px[k]) && px[k].x() >= 3 &&
               px[k].y() >= 3 && px[k].x() <= cam.width - 4 && px[k].y() <= cam.height - 4;
    }
    if (!inside) continue;
    double edge = 1e300;
    for (int k = 0; k < 4; ++k) edge = std::min(edge, (px[(k + 1) % 4] - px[k]).norm());
    if (edge < 20) continue;
    ++s.tags;
    s.corners.insert(s.corners.end(), px.begin(), px.end());
  }
  return s;
}

struct PathFigures {
  std::vector<std::vector<int>> shared;  // [a][b]: frames where both see >= 4 tags
  std::vector<double> corner_px;         // per camera: the worst image corner's distance to
                                         // the nearest seen tag corner, pixels
};

PathFigures Measure(const Rig& rig, const BoardSpec& board,
                    const std::vector<Eigen::VectorXd>& path) {
  const ik::Skeleton skel = BoardSkeleton(board);
  const int n = static_cast<int>(rig.cameras.size());
  PathFigures fig;
  fig.shared.assign(n, std::vector<int>(n, 0));
  std::vector<std::array<double, 4>> nearest(n, {1e300, 1e300, 1e300, 1e300});
  for (const auto& q : path) {
    std::vector<bool> usable(n);
    for (int c = 0; c < n; ++c) {
      const Camera& cam = rig.cameras[c];
      const Seen s = SeenBy(skel, board, q, cam);
      usable[c] = s.tags >= 4;
      if (!usable[c]) continue;
      const std::array<Eigen::Vector2d, 4> image_corners = {
          Eigen::Vector2d(0, 0), Eigen::Vector2d(cam.width - 1, 0),
          Eigen::Vector2d(0, cam.height - 1), Eigen::Vector2d(cam.width - 1, cam.height - 1)};
      for (int k = 0; k < 4; ++k)
        for (const auto& p : s.corners)
          nearest[c][k] = std::min(nearest[c][k], (p - image_corners[k]).norm());
    }
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b)
        if (a != b && usable[a] && usable[b]) ++fig.shared[a][b];
  }
  for (int c = 0; c < n; ++c)
    fig.corner_px.push_back(*std::max_element(nearest[c].begin(), nearest[c].end()));
  return fig;
}

// The standard line take's rig: every camera shares at least 10 board views with each
// neighbour on its line and 10 with some camera of the other line, and the board reaches
// within 80 px (11 % of the half-diagonal) of each image corner. The old sweep gave cam02
// and cam03 5 views each and left cam04, cam05 cut off; a board kept in the middle of the
// image came no nearer than ~330 px to a corner.
TEST(CalibPathTest, LineRigLinksNeighboursAndReachesTheImageCorners) {
  SceneOptions so;
  so.travel = true;
  const Scene scene = MakeScene("horse-gallop", so);
  const Rig rig = MakeRig("muybridge-line", 12, 1280, 720, scene, 0, 1.0, "realistic");
  const BoardSpec board = SynthBoardSpec(rig);
  const auto path = BoardPath(scene, rig, board, SynthOptions::kCalibFrames);
  ASSERT_EQ(static_cast<int>(path.size()), SynthOptions::kCalibFrames);
  const PathFigures fig = Measure(rig, board, path);
  const int n = 12, first = 6;
  for (int c = 0; c < n; ++c) {
    const int line_end = c < first ? first : n;
    int across = 0;
    for (int o = (c < first ? first : 0); o < (c < first ? n : first); ++o)
      across = std::max(across, fig.shared[c][o]);
    std::printf("%s: next on its line %d, best across %d, worst corner %.0f px\n",
                rig.cameras[c].name.c_str(), c + 1 < line_end ? fig.shared[c][c + 1] : -1, across,
                fig.corner_px[c]);
    if (c + 1 < line_end) {
      EXPECT_GE(fig.shared[c][c + 1], 10) << rig.cameras[c].name;
    }
    EXPECT_GE(across, 10) << rig.cameras[c].name;
    EXPECT_LE(fig.corner_px[c], 80) << rig.cameras[c].name;
  }
  // The last frames: the board still, face up at the origin.
  for (int f = SynthOptions::kCalibFrames - SynthOptions::kCalibGroundFrames;
       f < SynthOptions::kCalibFrames; ++f)
    EXPECT_EQ(path[f], Eigen::VectorXd::Zero(6)) << f;
}

// The ring of the human-walk take: each camera shares at least 10 views with both ring
// neighbours, and the board reaches within 80 px of every image corner.
TEST(CalibPathTest, RingLinksNeighboursAndReachesTheImageCorners) {
  const Scene scene = MakeScene("human-walk");
  const Rig rig = MakeRig("ring", 8, 1280, 720, scene, 0, 0.5, "realistic");
  const BoardSpec board = SynthBoardSpec(rig);
  const auto path = BoardPath(scene, rig, board, SynthOptions::kCalibFrames);
  const PathFigures fig = Measure(rig, board, path);
  const int n = 8;
  for (int c = 0; c < n; ++c) {
    const int next = (c + 1) % n;
    std::printf("%s: next %d, worst corner %.0f px\n", rig.cameras[c].name.c_str(),
                fig.shared[c][next], fig.corner_px[c]);
    EXPECT_GE(fig.shared[c][next], 10) << rig.cameras[c].name;
    EXPECT_LE(fig.corner_px[c], 80) << rig.cameras[c].name;
  }
}

// The same sequence twice is the same (byte-identical takes).
TEST(CalibPathTest, PathIsDeterministic) {
  const Scene scene = MakeScene("leg");
  const Rig rig = MakeRig("ring", 6, 640, 480, scene, 3, 1.0, "realistic");
  const BoardSpec board = SynthBoardSpec(rig);
  const auto a = BoardPath(scene, rig, board, 100);
  const auto b = BoardPath(scene, rig, board, 100);
  ASSERT_EQ(a.size(), b.size());
  for (size_t f = 0; f < a.size(); ++f) EXPECT_EQ(a[f], b[f]) << f;
}

}  // namespace
}  // namespace muybridge::synth
