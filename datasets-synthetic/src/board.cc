// The calibration board of synthetic takes: its spec, its skeleton for the renderer and
// its path through the capture volume.
#include <Eigen/Geometry>
#include <array>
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

namespace {
constexpr double kGroundTagPx = 24;        // wanted shortest edge of a ground tag, pixels
constexpr double kGroundMaxViewDeg = 72;  // cameras seeing the ground this obliquely or worse
                                          // are left to the camera graph
constexpr int kMinScaledWidth = 640;      // test-sized images keep the default board

// The shortest projected edge (pixels) of tag `id` of `board` lying at identity, or 0 when
// a corner does not project.
double GroundTagEdgePx(const BoardSpec& board, int id, const Camera& cam) {
  std::array<Eigen::Vector2d, 4> px;
  for (int k = 0; k < 4; ++k)
    if (!cam.Project(board.CornerInBoard(id, k), &px[k])) return 0;
  double e = 1e300;
  for (int k = 0; k < 4; ++k) e = std::min(e, (px[(k + 1) % 4] - px[k]).norm());
  return e;
}
}  // namespace

BoardSpec SynthBoardSpec(const Rig& rig) {
  BoardSpec def = SynthBoardSpec();
  if (rig.cameras.empty() || rig.cameras[0].width < kMinScaledWidth) return def;
  // A scaled board: 4 x 6 tags, gaps a quarter of a tag (the one-cell white borders touch).
  auto scaled = [&](double tag) {
    BoardSpec b = def;
    b.rows = 4;
    b.cols = 6;
    b.tag_size = tag;
    b.gap = 0.25 * tag;
    return b;
  };
  // Per camera that sees the ground board's centre within kGroundMaxViewDeg of its normal:
  // the median tag's shortest edge; the board is good when every such camera reaches
  // kGroundTagPx.
  // (A ring at head height sees the ground at the origin from ~76° for every camera: then
  // the cameras within 2° of the least oblique one count.)
  auto view_angle = [](const Camera& cam) {
    const Eigen::Vector3d to_cam = cam.center_in_world().normalized();
    return std::acos(std::clamp(to_cam.y(), -1.0, 1.0));
  };
  double least = M_PI;
  for (const Camera& cam : rig.cameras) least = std::min(least, view_angle(cam));
  const double max_angle = std::max(kGroundMaxViewDeg * M_PI / 180, least + 2 * M_PI / 180);
  auto worst_median_px = [&](const BoardSpec& b) {
    double worst = 1e300;
    for (const Camera& cam : rig.cameras) {
      if (view_angle(cam) > max_angle) continue;
      std::vector<double> e;
      for (int i = 0; i < b.num_tags(); ++i) e.push_back(GroundTagEdgePx(b, b.first_id + i, cam));
      std::nth_element(e.begin(), e.begin() + e.size() / 2, e.end());
      worst = std::min(worst, e[e.size() / 2]);
    }
    return worst;
  };
  if (worst_median_px(def) >= kGroundTagPx) return def;
  for (int cm = 9; cm <= 40; ++cm) {
    const BoardSpec b = scaled(cm / 100.0);
    if (worst_median_px(b) >= kGroundTagPx) return b;
  }
  return scaled(0.40);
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

namespace {
// The path of BoardPath: the moving board sweeps `amp_x`, `amp_z` about `center` in x, z,
// turning `turns` times about the vertical.
std::vector<Eigen::VectorXd> SweepPath(const Eigen::Vector3d& c, double r, double amp_x,
                                       double amp_z, double board_half_height, int turns,
                                       int frames) {
  constexpr int kGround = SynthOptions::kCalibGroundFrames;
  constexpr int kDown = 16;  // frames to put the board down
  if (frames < kGround + kDown)
    throw Error("calibration sequence: needs at least " + std::to_string(kGround + kDown) +
                " frames, got " + std::to_string(frames));
  const int moving = frames - kGround - kDown;
  const double amp_y = 0.25 * r;
  // The upright board's lowest edge stays clear of the ground.
  const double base_y = std::max(c.y(), board_half_height + 0.18 + amp_y);
  constexpr double kDeg = M_PI / 180;
  auto moving_pose = [&](double s) {
    Eigen::VectorXd q(6);
    const double w = 2 * M_PI * s;
    q[0] = c.x() + amp_x * std::sin(2 * w);
    q[1] = base_y + amp_y * std::sin(1.5 * w + 0.4);
    q[2] = c.z() + amp_z * std::sin(3 * w + 0.5);
    // yxz: full turns about the vertical (every camera of a ring or a line sees the front
    // at some point), the face tilted 40° either side of 10° below upright (pitch 90° is
    // upright), and a ±40° turn about the board's own z.
    q[3] = std::remainder(turns * w, 2 * M_PI);
    q[4] = (80 + 40 * std::sin(2 * w + 1.0)) * kDeg;
    q[5] = 40 * kDeg * std::sin(2.5 * w + 2.0);
    return q;
  };
  std::vector<Eigen::VectorXd> path;
  path.reserve(frames);
  for (int f = 0; f < moving; ++f) path.push_back(moving_pose(static_cast<double>(f) / moving));
  Eigen::VectorXd last = path.empty() ? moving_pose(0) : path.back();
  // Unwrap the yaw so that the board is put down by the shorter turn.
  last[3] = std::remainder(last[3], 2 * M_PI);
  for (int k = 0; k < kDown; ++k) {
    const double u = (k + 1.0) / (kDown + 1.0);
    const double smooth = u * u * (3 - 2 * u);
    path.push_back((1 - smooth) * last);  // towards the zero pose
  }
  for (int k = 0; k < kGround; ++k) path.push_back(Eigen::VectorXd::Zero(6));
  return path;
}
}  // namespace

std::vector<Eigen::VectorXd> BoardPath(const Scene& scene, int frames) {
  const double r = scene.volume_radius;
  return SweepPath(scene.volume_center, r, 0.6 * r, 0.6 * r, 0.27, 1, frames);
}

std::vector<Eigen::VectorXd> BoardPath(const Scene& scene, const Rig& rig,
                                       const BoardSpec& board, int frames) {
  const double r = scene.volume_radius;
  const Eigen::Vector3d& c = scene.volume_center;
  // Where the cameras look, at the volume centre's height: the board sweeps their spread.
  double lo_x = c.x(), hi_x = c.x(), lo_z = c.z(), hi_z = c.z();
  for (const Camera& cam : rig.cameras) {
    const Eigen::Vector3d o = cam.center_in_world();
    const Eigen::Vector3d d = cam.R.row(2).transpose();  // optical axis in the world
    if (std::abs(d.y()) < 1e-6 && std::abs(o.y() - c.y()) > 1e-6) continue;
    double s = std::abs(d.y()) < 1e-6 ? 0 : (c.y() - o.y()) / d.y();
    if (s <= 0) s = (c - o).dot(d);  // looking up or level: the point nearest the centre
    const Eigen::Vector3d p = o + s * d;
    lo_x = std::min(lo_x, p.x()), hi_x = std::max(hi_x, p.x());
    lo_z = std::min(lo_z, p.z()), hi_z = std::max(hi_z, p.z());
  }
  const Eigen::Vector3d centre(0.5 * (lo_x + hi_x), c.y(), 0.5 * (lo_z + hi_z));
  const double amp_x = std::max(0.6 * r, 0.5 * (hi_x - lo_x));
  const double amp_z = std::max(0.6 * r, 0.5 * (hi_z - lo_z));
  const double half_height = 0.5 * board.rows * board.pitch() + 0.02;
  // A wide rig (a line) gets two turns, so that each camera sees the front pass.
  const int turns = std::max(amp_x, amp_z) > 1.2 * r ? 2 : 1;
  return SweepPath(centre, r, amp_x, amp_z, half_height, turns, frames);
}

}  // namespace muybridge::synth
