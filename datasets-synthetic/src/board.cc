// The calibration board of synthetic takes: its spec, its skeleton for the renderer and
// its path through the capture volume.
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "muybridge/capture/io.h"
#include "muybridge/synth/synth.h"

namespace muybridge::synth {

BoardSpec SynthBoardSpec() {
  BoardSpec b;
  b.family = "tag36h11";
  b.rows = 5;
  b.cols = 7;
  // 8 cm tags: 6 cm proved too small for calibrating a ring. With a 2 cm gap the tags'
  // one-cell (1 cm) white borders touch.
  b.tag_size = 0.08;
  b.gap = 0.02;
  b.first_id = 300;  // well above the subjects' ids
  return b;
}

ik::Skeleton BoardSkeleton(const BoardSpec& board) {
  std::string why;
  if (!board.IsValid(&why)) throw Error("board: " + why);
  ik::Skeleton s;
  s.name = "board";
  s.tag_family = board.family;
  ik::Joint root;
  root.name = "board";
  root.type = ik::JointType::kFree;
  root.order = "yxz";  // yaw, then tilt about the board's x, then about its z
  root.limits.assign(3, ik::DofLimit{-2 * M_PI, 2 * M_PI});
  // The plate: the tags' white borders plus a 2 cm margin (white: kBoardAlbedo), its front in the
  // tags' plane (y = 0). The renderer lets a quad win ties with what was drawn before it, so the
  // tags (drawn after bodies) cover the plate, and the plate covers the ground it lies on.
  constexpr double kMargin = 0.02, kThickness = 0.01, kBehind = 0;
  root.body.size = Eigen::Vector3d(board.cols * board.pitch() + 2 * kMargin, kThickness,
                                   board.rows * board.pitch() + 2 * kMargin);
  root.body.center = Eigen::Vector3d(0, -kBehind - 0.5 * kThickness, 0);
  s.joints.push_back(root);
  for (int i = 0; i < board.num_tags(); ++i) {
    const int id = board.first_id + i;
    const Eigen::Isometry3d board_from_tag = board.BoardFromTag(id);
    ik::Marker m;
    m.tag_id = id;
    m.size = board.tag_size;
    m.segment = 0;
    m.position = board_from_tag.translation();
    m.rotation = Eigen::Quaterniond(board_from_tag.rotation());
    s.markers.push_back(m);
  }
  s.Validate("calibration board");
  return s;
}

std::vector<Eigen::VectorXd> BoardPath(const Scene& scene, int frames) {
  constexpr int kGround = SynthOptions::kCalibGroundFrames;
  constexpr int kDown = 16;  // frames to put the board down
  if (frames < kGround + kDown)
    throw Error("calibration sequence: needs at least " + std::to_string(kGround + kDown) +
                " frames, got " + std::to_string(frames));
  const int moving = frames - kGround - kDown;
  const Eigen::Vector3d& c = scene.volume_center;
  const double r = scene.volume_radius;
  const double amp_y = 0.25 * r;
  // The upright board's lowest edge stays clear of the ground (half height ~0.27 m).
  const double base_y = std::max(c.y(), 0.45 + amp_y);
  constexpr double kDeg = M_PI / 180;
  auto moving_pose = [&](double s) {
    Eigen::VectorXd q(6);
    const double w = 2 * M_PI * s;
    q[0] = c.x() + 0.6 * r * std::sin(2 * w);
    q[1] = base_y + amp_y * std::sin(1.5 * w + 0.4);
    q[2] = c.z() + 0.6 * r * std::sin(3 * w + 0.5);
    // yxz: a full turn about the vertical (every camera of a ring or a line sees the front
    // at some point), the face tilted 40° either side of 10° below upright (pitch 90° is
    // upright), and a ±40° turn about the board's own z.
    q[3] = std::remainder(w, 2 * M_PI);
    q[4] = (80 + 40 * std::sin(2 * w + 1.0)) * kDeg;
    q[5] = 40 * kDeg * std::sin(2.5 * w + 2.0);
    return q;
  };
  std::vector<Eigen::VectorXd> path;
  path.reserve(frames);
  for (int f = 0; f < moving; ++f) path.push_back(moving_pose(static_cast<double>(f) / moving));
  Eigen::VectorXd last = path.empty() ? moving_pose(0) : path.back();
  for (int k = 0; k < kDown; ++k) {
    const double u = (k + 1.0) / (kDown + 1.0);
    const double smooth = u * u * (3 - 2 * u);
    path.push_back((1 - smooth) * last);  // towards the zero pose
  }
  for (int k = 0; k < kGround; ++k) path.push_back(Eigen::VectorXd::Zero(6));
  return path;
}

}  // namespace muybridge::synth
