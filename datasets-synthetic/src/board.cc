// The calibration board of synthetic takes: its spec, its skeleton for the renderer and
// its path through the capture volume.
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <utility>
#include <vector>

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
  // Tags on the back too (ids after the front's), on the plate's back face (BoardSkeleton's
  // plate is 1 cm thick): cameras that face each other see the board at once.
  b.back_first_id = b.first_id + b.num_tags();
  b.thickness = 0.01;
  return b;
}

namespace {
constexpr double kGroundTagPx = 24;       // wanted shortest edge of a ground tag, pixels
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
    b.back_first_id = b.first_id + b.num_tags();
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
  // A two-faced board's back tags lie on the plate's back face (y = -thickness).
  constexpr double kMargin = 0.02, kBehind = 0;
  const double thickness = board.two_faced() && board.thickness > 0 ? board.thickness : 0.01;
  root.body.size = Eigen::Vector3d(board.cols * board.pitch() + 2 * kMargin, thickness,
                                   board.rows * board.pitch() + 2 * kMargin);
  root.body.center = Eigen::Vector3d(0, -kBehind - 0.5 * thickness, 0);
  s.joints.push_back(root);
  for (const int id : board.TagIds()) {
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

namespace {
constexpr double kDeg = M_PI / 180;

// The board's DOFs (BoardSkeleton's yxz root) for a board centred at `p` whose face normal
// points along `normal`, then tilted: `pitch` turns the normal up (radians), `side` turns
// the board about its own vertical axis. The board stays upright (its rows level).
Eigen::VectorXd FacingPose(const Eigen::Vector3d& p, const Eigen::Vector3d& normal, double pitch,
                           double side) {
  const Eigen::Vector3d n = normal.normalized();
  Eigen::VectorXd q(6);
  q.head<3>() = p;
  q[3] = std::atan2(n.x(), n.z());                                    // azimuth of the normal
  q[4] = M_PI / 2 - std::asin(std::clamp(n.y(), -1.0, 1.0)) - pitch;  // 90°: upright
  q[5] = side;
  return q;
}

// world_from_board of a pose (R = Ry(q3)·Rx(q4)·Rz(q5), as ik::ComputeWorldFrames reads "yxz").
Eigen::Isometry3d WorldFromBoard(const Eigen::VectorXd& q) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(q[3], Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(q[4], Eigen::Vector3d::UnitX()) *
                Eigen::AngleAxisd(q[5], Eigen::Vector3d::UnitZ()))
                   .toRotationMatrix();
  T.translation() = q.head<3>();
  return T;
}

// Pixel box of every tag corner of the board at pose q in `cam` (false when one is behind
// the camera): lo = (u_min, v_min), hi = (u_max, v_max).
bool BoardBox(const BoardSpec& board, const Eigen::VectorXd& q, const Camera& cam,
              Eigen::Vector2d* lo, Eigen::Vector2d* hi) {
  const Eigen::Isometry3d T = WorldFromBoard(q);
  *lo = Eigen::Vector2d::Constant(1e300);
  *hi = Eigen::Vector2d::Constant(-1e300);
  for (int i = 0; i < board.num_tags(); ++i)  // the front's tags (the back's lie behind them)
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d px;
      if (!cam.Project(T * board.CornerInBoard(board.first_id + i, k), &px)) return false;
      *lo = lo->cwiseMin(px);
      *hi = hi->cwiseMax(px);
    }
  return true;
}

// The world ray through pixel `px` of `cam` (undistorted), unit length.
Eigen::Vector3d PixelRay(const Camera& cam, const Eigen::Vector2d& px) {
  const Eigen::Vector2d n = cam.PixelToNormalized(px);
  return (cam.R.transpose() * Eigen::Vector3d(n.x(), n.y(), 1)).normalized();
}

// A close-up of `cam`: the board `width_frac` of the image wide, tilted by (pitch, side),
// pushed towards the image side (sx, sy) in {-1, 0, 1}^2 until its outermost tag corners
// are a fifth of a tag inside that side (0: centred on that axis).
Eigen::VectorXd CloseUp(const Camera& cam, const BoardSpec& board, int sx, int sy,
                        double width_frac, double pitch, double side) {
  const double w = cam.width, h = cam.height, fx = cam.K(0, 0);
  const double board_w = board.cols * board.pitch();
  const double d = fx * board_w / (width_frac * w);
  const double inset = 0.2 * fx * board.tag_size / d;
  const Eigen::Vector3d c = cam.center_in_world();
  Eigen::Vector2d target(0.5 * (w - 1), 0.5 * (h - 1));
  Eigen::VectorXd q;
  for (int it = 0; it < 30; ++it) {
    const Eigen::Vector3d p = c + d * PixelRay(cam, target);
    q = FacingPose(p, c - p, pitch, side);
    Eigen::Vector2d lo, hi;
    if (!BoardBox(board, q, cam, &lo, &hi)) break;
    auto error = [&](int s, double l, double u, double size) {
      if (s > 0) return (size - 1 - inset) - u;
      if (s < 0) return inset - l;
      return 0.5 * (size - 1) - 0.5 * (l + u);
    };
    Eigen::Vector2d e(error(sx, lo.x(), hi.x(), w), error(sy, lo.y(), hi.y(), h));
    if (sx != 0 && sy != 0) {
      // Into an image corner: the board's tag corner furthest that way goes there (with
      // barrel distortion the box's extremes are the middles of the board's edges).
      const Eigen::Isometry3d T = WorldFromBoard(q);
      const Eigen::Vector2d dir(sx, sy);
      Eigen::Vector2d far(0, 0);
      double best = -1e300;
      for (int i = 0; i < board.num_tags(); ++i)
        for (int k = 0; k < 4; ++k) {
          Eigen::Vector2d px;
          if (cam.Project(T * board.CornerInBoard(board.first_id + i, k), &px) &&
              dir.dot(px) > best)
            best = dir.dot(px), far = px;
        }
      const Eigen::Vector2d corner(sx > 0 ? w - 1 - inset : inset, sy > 0 ? h - 1 - inset : inset);
      e = corner - far;
    }
    // Keep the board's centre inside the image: a board larger than the image stays centred.
    // Damped: near the image's edge the board's corner moves up to ~2x the centre's shift.
    target =
        (target + 0.5 * e).cwiseMax(Eigen::Vector2d(0, 0)).cwiseMin(Eigen::Vector2d(w - 1, h - 1));
    if (e.norm() < 0.5) break;
  }
  return q;
}

// Where the optical axis of `cam` meets the height `y` (the point nearest `c` for a camera
// looking up or level).
Eigen::Vector3d LookAtPoint(const Camera& cam, const Eigen::Vector3d& c) {
  const Eigen::Vector3d o = cam.center_in_world();
  const Eigen::Vector3d d = cam.R.row(2).transpose();
  double s = std::abs(d.y()) < 1e-6 ? -1 : (c.y() - o.y()) / d.y();
  if (s <= 0) s = (c - o).dot(d);
  return o + s * d;
}

// The station for a pair of cameras: the point at the board's height `y` where both see the
// whole upright board least obliquely and largest, searched on a grid over the cameras'
// look-at points (`lo`, `hi`). The board faces between them (its normal the bisector of the
// directions to the cameras), or, two-faced, shows its front to one and its back to the
// other (the normal the bisector of one direction and the other's opposite). False when no
// point lets both see the whole board within 50° of its face's normal.
bool PairStation(const Camera& a, const Camera& b, const BoardSpec& board,
                 const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double y,
                 Eigen::VectorXd* pose) {
  constexpr int kGrid = 24;
  double best = 0;
  for (int i = 0; i <= kGrid; ++i)
    for (int j = 0; j <= kGrid; ++j) {
      const Eigen::Vector3d p(lo.x() + (hi.x() - lo.x()) * i / kGrid, y,
                              lo.z() + (hi.z() - lo.z()) * j / kGrid);
      const Eigen::Vector3d ua = (a.center_in_world() - p).normalized();
      const Eigen::Vector3d ub = (b.center_in_world() - p).normalized();
      for (int faces = 1; faces <= (board.two_faced() ? 2 : 1); ++faces) {
        const Eigen::Vector3d sb = faces == 1 ? ub : Eigen::Vector3d(-ub);
        if ((ua + sb).norm() < 1e-6) continue;
        const Eigen::Vector3d n = (ua + sb).normalized();
        const double cos_view = n.dot(ua);  // the same for both
        if (cos_view < std::cos(50 * kDeg)) continue;
        // The front faces along n; a camera on the other side sees the back.
        const Eigen::VectorXd q = FacingPose(p, n, 0, 0);
        double score = 1e300;
        for (const Camera* cam : {&a, &b}) {
          Eigen::Vector2d l, u;
          const double margin = 0.04 * cam->width;
          if (!BoardBox(board, q, *cam, &l, &u) || l.x() < margin || l.y() < margin ||
              u.x() > cam->width - 1 - margin || u.y() > cam->height - 1 - margin) {
            score = 0;
            break;
          }
          // Apparent tag size, foreshortened.
          const double dist = (cam->center_in_world() - p).norm();
          score = std::min(score, cam->K(0, 0) * board.tag_size / dist * cos_view);
        }
        if (score > best) best = score, *pose = q;
      }
    }
  return best > 0;
}
}  // namespace

std::vector<Eigen::VectorXd> BoardPath(const Scene& scene, const Rig& rig, const BoardSpec& board,
                                       int frames) {
  constexpr int kGround = SynthOptions::kCalibGroundFrames;
  if (frames < kGround + 16)
    throw Error("calibration sequence: needs at least " + std::to_string(kGround + 16) +
                " frames, got " + std::to_string(frames));
  const int n = static_cast<int>(rig.cameras.size());
  if (n == 0) return BoardPath(scene, frames);
  const double r = scene.volume_radius;
  const Eigen::Vector3d& c = scene.volume_center;
  // The upright board's lowest edge stays clear of the ground.
  const double half_height = 0.5 * board.rows * board.pitch() + 0.02;
  const double y = std::max(c.y(), half_height + 0.1);
  const Eigen::Vector3d centre(c.x(), y, c.z());
  // The region the cameras look at, at the board's height, with a volume radius around it.
  Eigen::Vector3d lo = centre, hi = centre;
  for (const Camera& cam : rig.cameras) {
    const Eigen::Vector3d p = LookAtPoint(cam, centre);
    lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  }
  lo -= Eigen::Vector3d(r, 0, r);
  hi += Eigen::Vector3d(r, 0, r);

  // The shots, as an operator films a calibration (DESIGN.md §4 and docs/calibration):
  //  1. stations: for every camera, each of its 3 nearest cameras and the nearest camera that
  //     faces it, the board held where both see all of it (facing between them, or showing
  //     each a face), and tilted from frame to frame, so that every camera is linked to its
  //     neighbours by many shared views;
  //  2. close-ups: the board brought near each camera, 60-85 % of the image wide and tilted
  //     30-40°, pushed into each image corner and edge in turn, so that tags reach the
  //     corners (this separates the principal point and the distortion from the rotation);
  //  3. the board laid face up on the ground at the world origin, still (the world frame).
  // Shots are separate takes of the board (as if every few seconds of the operator's walk
  // were kept): between two shots it jumps, and the renderer holds the pose across the cut.
  std::vector<Eigen::VectorXd> stations;
  {
    std::set<std::pair<int, int>> pairs;
    for (int i = 0; i < n; ++i) {
      std::vector<std::pair<double, int>> by_distance;
      for (int j = 0; j < n; ++j)
        if (j != i)
          by_distance.push_back(
              {(rig.cameras[i].center_in_world() - rig.cameras[j].center_in_world()).norm(), j});
      std::sort(by_distance.begin(), by_distance.end());
      for (size_t k = 0; k < std::min<size_t>(3, by_distance.size()); ++k)
        pairs.insert({std::min(i, by_distance[k].second), std::max(i, by_distance[k].second)});
      // And the nearest camera that faces this one (the other line; across a ring).
      const Eigen::Vector3d axis = rig.cameras[i].R.row(2).transpose();
      for (const auto& [dist, j] : by_distance)
        if (axis.dot(rig.cameras[j].R.row(2).transpose()) < -0.5) {
          pairs.insert({std::min(i, j), std::max(i, j)});
          break;
        }
    }
    for (const auto& [i, j] : pairs) {
      Eigen::VectorXd q;
      if (PairStation(rig.cameras[i], rig.cameras[j], board, lo, hi, y, &q)) stations.push_back(q);
    }
  }
  // Close-up frames per camera, in the order they are used: the four corners, then the four
  // edges, each with the board tilted away from the image centre, then nearer and centred.
  struct Close {
    int sx, sy;
    double width_frac, pitch_deg, side_deg;
  };
  const std::vector<Close> close = {
      {1, 1, 0.6, 35, -35},    {-1, -1, 0.6, -35, 35},  {-1, 1, 0.6, 35, 35},
      {1, -1, 0.6, -35, -35},  {1, 0, 0.7, 0, -40},     {-1, 0, 0.7, 0, 40},
      {0, 1, 0.7, 40, 0},      {0, -1, 0.7, -40, 0},    {1, 1, 0.85, -30, 30},
      {-1, -1, 0.85, 30, -30}, {-1, 1, 0.85, -30, -30}, {1, -1, 0.85, 30, 30}};
  // The budget: the ground, then the moving frames shared by close-ups (up to 8 per camera,
  // at most half the frames) and stations (the rest, round-robin).
  const int moving = frames - kGround;
  const int per_camera = stations.empty()
                             ? (moving + n - 1) / n
                             : std::clamp(moving / 2 / n, 0, static_cast<int>(close.size()));
  std::vector<Eigen::VectorXd> path;
  path.reserve(frames);
  const int station_frames = std::max(0, moving - per_camera * n);
  // Tilts of the board at a station, frame after frame (degrees: pitch, side).
  const double wobble[][2] = {{0, 0},  {15, 25}, {-15, -25}, {-15, 25}, {15, -25},
                              {25, 0}, {-25, 0}, {0, 35},    {0, -35}};
  constexpr int kWobble = sizeof(wobble) / sizeof(wobble[0]);
  std::vector<Eigen::VectorXd> station_shots;
  if (!stations.empty())
    for (int k = 0; k < station_frames; ++k) {
      const int s = k % static_cast<int>(stations.size());
      const int turn = (k / static_cast<int>(stations.size())) % kWobble;
      Eigen::VectorXd q = stations[s];
      q[4] -= wobble[turn][0] * kDeg;
      q[5] += wobble[turn][1] * kDeg;
      station_shots.push_back(q);
    }
  std::vector<Eigen::VectorXd> close_shots;
  for (int k = 0; k < per_camera; ++k)
    for (int i = 0; i < n; ++i) {
      // Past the list (no stations: one camera), the list again with the side tilt turned.
      const Close& s = close[k % close.size()];
      const double turn = 10.0 * static_cast<double>(k / close.size());
      close_shots.push_back(CloseUp(rig.cameras[i], board, s.sx, s.sy, s.width_frac,
                                    s.pitch_deg * kDeg, (s.side_deg + turn) * kDeg));
    }
  // Interleaved evenly, a station first.
  size_t a = 0, b = 0;
  while (static_cast<int>(path.size()) < moving) {
    const bool take_station =
        a < station_shots.size() &&
        (b >= close_shots.size() || a * close_shots.size() <= b * station_shots.size());
    path.push_back(take_station ? station_shots[a++] : close_shots[b++]);
  }
  for (int k = 0; k < kGround; ++k) path.push_back(Eigen::VectorXd::Zero(6));
  return path;
}

}  // namespace muybridge::synth
