#include "muybridge/capture/calibration.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <set>
#include <sstream>
#include <tuple>

#include "muybridge/capture/io.h"

namespace muybridge {
namespace {

constexpr double kPi = 3.14159265358979323846;

[[noreturn]] void Fail(const std::string& problem) { throw Error("calibration: " + problem); }

// ---- Small geometry helpers --------------------------------------------------------------

double RotationAngle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::Quaterniond(a).angularDistance(Eigen::Quaterniond(b));
}

// Pose <-> [angle-axis (3), translation (3)].
void PoseToParams(const Eigen::Isometry3d& T, double* p) {
  const Eigen::AngleAxisd aa(T.rotation());
  const Eigen::Vector3d v = aa.angle() * aa.axis();
  for (int i = 0; i < 3; ++i) p[i] = v[i], p[3 + i] = T.translation()[i];
}

Eigen::Isometry3d ParamsToPose(const double* p) {
  const Eigen::Vector3d v(p[0], p[1], p[2]);
  const double angle = v.norm();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (angle > 0) T.linear() = Eigen::AngleAxisd(angle, v / angle).toRotationMatrix();
  T.translation() = Eigen::Vector3d(p[3], p[4], p[5]);
  return T;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

// A robust mean of poses that should agree: the medoid (smallest median distance to the
// others, a distance of 1 m counting like 1 rad), then the mean of the poses near it.
Eigen::Isometry3d RobustMeanPose(const std::vector<Eigen::Isometry3d>& poses) {
  if (poses.size() <= 2) return poses.front();
  auto distance = [](const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    return (a.translation() - b.translation()).norm() + RotationAngle(a.rotation(), b.rotation());
  };
  // The medoid search is quadratic: look at most at ~60 evenly spread candidates.
  const size_t n = poses.size();
  const size_t step = std::max<size_t>(1, n / 60);
  size_t best = 0;
  double best_cost = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < n; i += step) {
    std::vector<double> d;
    for (size_t j = 0; j < n; j += step) d.push_back(distance(poses[i], poses[j]));
    const double cost = Median(d);
    if (cost < best_cost) best_cost = cost, best = i;
  }
  std::vector<double> d(n);
  for (size_t i = 0; i < n; ++i) d[i] = distance(poses[best], poses[i]);
  const double keep = 3.0 * Median(d) + 1e-12;
  const Eigen::Quaterniond q0(poses[best].rotation());
  Eigen::Vector4d qsum = Eigen::Vector4d::Zero();
  Eigen::Vector3d tsum = Eigen::Vector3d::Zero();
  int count = 0;
  for (size_t i = 0; i < n; ++i) {
    if (d[i] > keep) continue;
    Eigen::Quaterniond q(poses[i].rotation());
    if (q.dot(q0) < 0) q.coeffs() = -q.coeffs();
    qsum += q.coeffs();
    tsum += poses[i].translation();
    ++count;
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(qsum.normalized()).toRotationMatrix();
  T.translation() = tsum / count;
  return T;
}

// ---- Views -------------------------------------------------------------------------------

struct TagObs {
  int tag = 0;
  std::array<Eigen::Vector2d, 4> px;
  // Left out of the per-camera start (a gross misfit there, perhaps only because the start's
  // lens model is rough at the image's edge); the bundle adjustment judges it again.
  bool excluded = false;
  bool dropped = false;  // an outlier in the bundle adjustment
  double weight = 1.0;   // residual weight in the bundle adjustment (WeightTagsBySize)
  bool Used(bool start) const { return !dropped && !(start && excluded); }
  // The shortest edge of the tag as observed, pixels.
  double ShortestEdgePx() const {
    double e = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 4; ++k) e = std::min(e, (px[(k + 1) % 4] - px[k]).norm());
    return e;
  }
};

// One camera's sight of the board in one frame.
struct View {
  int camera = 0;
  int frame = 0;
  std::vector<TagObs> tags;
  int face = 0;         // the board's face it saw (0 front, 1 back of a two-faced board)
  bool usable = false;  // enough tags
  bool dropped = false;                                              // an outlier
  Eigen::Isometry3d cam_from_board = Eigen::Isometry3d::Identity();  // from solvePnP
  bool active() const { return usable && !dropped; }
  int active_tags(bool start = false) const {
    int n = 0;
    for (const auto& t : tags) n += t.Used(start);
    return n;
  }
};

struct CameraState {
  std::vector<View> views;  // sorted by frame
  cv::Mat K, dist;          // from cv::calibrateCamera
  Eigen::Isometry3d root_from_cam = Eigen::Isometry3d::Identity();
  int dropped_tags = 0;
};

// Board corners in the coordinates of the plane of the face a view saw, (x, z, -y) for the
// front (so (x, z, 0)), as cv::calibrateCamera wants a planar target at z = 0; the back (a
// two-faced board) turned about board z onto the front's plane first. plane_from_board is
// this transform.
Eigen::Isometry3d PlaneFromBoard(const BoardSpec& board, int face) {
  Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
  M.linear() << 1, 0, 0,  //
      0, 0, 1,            //
      0, -1, 0;
  if (face == 0) return M;
  Eigen::Isometry3d flip = Eigen::Isometry3d::Identity();
  flip.linear() = Eigen::Vector3d(-1, -1, 1).asDiagonal();  // Rz(180°): back onto front
  flip.translation() = Eigen::Vector3d(0, -board.thickness, 0);
  return M * flip;
}

void ViewPoints(const View& v, const BoardSpec& board, std::vector<cv::Point3d>* obj,
                std::vector<cv::Point2d>* img) {
  const Eigen::Isometry3d M = PlaneFromBoard(board, v.face);
  obj->clear();
  img->clear();
  for (const auto& t : v.tags) {
    if (!t.Used(true)) continue;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d p = M * board.CornerInBoard(t.tag, k);
      obj->emplace_back(p.x(), p.y(), p.z());
      img->emplace_back(t.px[k].x(), t.px[k].y());
    }
  }
}

Eigen::Isometry3d CamFromBoard(const cv::Mat& rvec, const cv::Mat& tvec,
                               const Eigen::Isometry3d& plane_from_board) {
  cv::Mat Rcv;
  cv::Rodrigues(rvec, Rcv);
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = Rcv.at<double>(r, c);
  Eigen::Isometry3d cam_from_plane = Eigen::Isometry3d::Identity();
  cam_from_plane.linear() = R;
  cam_from_plane.translation() =
      Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  return cam_from_plane * plane_from_board;
}

// RMS reprojection (pixels) of each active tag of a view under a pose and intrinsics.
std::vector<double> TagRms(const View& v, const BoardSpec& board, const cv::Mat& K,
                           const cv::Mat& dist, const cv::Mat& rvec, const cv::Mat& tvec) {
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img, proj;
  ViewPoints(v, board, &obj, &img);
  cv::projectPoints(obj, rvec, tvec, K, dist, proj);
  std::vector<double> rms;
  for (size_t i = 0; i < obj.size(); i += 4) {
    double s = 0;
    for (size_t k = i; k < i + 4; ++k) {
      const double dx = proj[k].x - img[k].x, dy = proj[k].y - img[k].y;
      s += dx * dx + dy * dy;
    }
    rms.push_back(std::sqrt(s / 4));
  }
  return rms;
}

double CombinedRms(const std::vector<double>& tag_rms) {
  double s = 0;
  for (double r : tag_rms) s += r * r;
  return tag_rms.empty() ? 0 : std::sqrt(s / tag_rms.size());
}

// `slack` > 1 widens the test where the model is only a start (the per-camera stage, before
// the bundle adjustment): only gross errors are dropped there.
bool IsOutlier(double rms, double median, const CalibrationOptions& o, double slack = 1.0) {
  return rms > o.outlier_factor * median && rms > slack * o.outlier_min_px;
}
constexpr double kInitSlack = 3.0;

// Board pose of one view with known intrinsics: IPPE, then Levenberg-Marquardt; single tags
// whose fit is a gross outlier within the view are excluded and the pose fitted again.
// Returns the view's RMS (pixels), or +inf when too few tags are left.
double FitViewPose(View* v, const BoardSpec& board, const cv::Mat& K, const cv::Mat& dist,
                   const CalibrationOptions& o) {
  for (int round = 0; round < 3; ++round) {
    if (v->active_tags(true) < o.min_tags_per_view) return std::numeric_limits<double>::infinity();
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    ViewPoints(*v, board, &obj, &img);
    cv::Mat rvec, tvec;
    if (!cv::solvePnP(obj, img, K, dist, rvec, tvec, false, cv::SOLVEPNP_IPPE))
      return std::numeric_limits<double>::infinity();
    cv::solvePnPRefineLM(obj, img, K, dist, rvec, tvec);
    const std::vector<double> rms = TagRms(*v, board, K, dist, rvec, tvec);
    v->cam_from_board = CamFromBoard(rvec, tvec, PlaneFromBoard(board, v->face));
    const double median = Median(rms);
    bool changed = false;
    size_t i = 0;
    for (auto& t : v->tags) {
      if (!t.Used(true)) continue;
      if (IsOutlier(rms[i++], median, o, kInitSlack)) t.excluded = changed = true;
    }
    if (!changed) return CombinedRms(rms);
  }
  return std::numeric_limits<double>::infinity();
}

// Mean distance (pixels) between the corners of the tags two views share; +inf for none.
double ViewDistancePx(const View& a, const View& b) {
  double sum = 0;
  int count = 0;
  size_t j = 0;
  for (const auto& t : a.tags) {  // tags are sorted by id
    while (j < b.tags.size() && b.tags[j].tag < t.tag) ++j;
    if (j == b.tags.size() || b.tags[j].tag != t.tag) continue;
    for (int k = 0; k < 4; ++k) sum += (t.px[k] - b.tags[j].px[k]).norm();
    count += 4;
  }
  return count ? sum / count : std::numeric_limits<double>::infinity();
}

// Per camera: cv::calibrateCamera on distinct, evenly spread views (first without
// distortion, whose pinhole start is robust, then with it), then every view's pose.
void InitCamera(CameraState* cam, const std::string& name, const cv::Size& size,
                const BoardSpec& board, const CalibrationOptions& o) {
  std::vector<int> usable;
  for (size_t i = 0; i < cam->views.size(); ++i)
    if (cam->views[i].active()) usable.push_back(static_cast<int>(i));
  if (static_cast<int>(usable.size()) < o.min_views_per_camera)
    Fail("camera " + name + " has " + std::to_string(usable.size()) +
         " usable board views (at least " + std::to_string(o.min_tags_per_view) +
         " tags each), need " + std::to_string(o.min_views_per_camera));
  // Views that repeat the one before (the board held still) add nothing here.
  std::vector<int> distinct;
  for (int i : usable)
    if (distinct.empty() || ViewDistancePx(cam->views[distinct.back()], cam->views[i]) > 3.0)
      distinct.push_back(i);
  if (static_cast<int>(distinct.size()) < o.min_views_per_camera) distinct = usable;
  std::vector<int> chosen;
  const int n = static_cast<int>(distinct.size());
  if (n <= o.max_init_views) {
    chosen = distinct;
  } else {
    for (int i = 0; i < o.max_init_views; ++i)
      chosen.push_back(
          distinct[static_cast<int>(std::lround(double(i) * (n - 1) / (o.max_init_views - 1)))]);
  }
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 50, 1e-10);
  for (int round = 0; round < 4; ++round) {
    std::vector<std::vector<cv::Point3f>> obj_all;
    std::vector<std::vector<cv::Point2f>> img_all;
    for (int vi : chosen) {
      std::vector<cv::Point3d> obj;
      std::vector<cv::Point2d> img;
      ViewPoints(cam->views[vi], board, &obj, &img);
      obj_all.emplace_back(obj.begin(), obj.end());
      img_all.emplace_back(img.begin(), img.end());
    }
    cv::Mat K, dist, std_in, std_ex, per_view;
    std::vector<cv::Mat> rvecs, tvecs;
    try {
      const int pinhole =
          cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3 | cv::CALIB_ZERO_TANGENT_DIST;
      dist = cv::Mat::zeros(1, 5, CV_64F);
      cv::calibrateCamera(obj_all, img_all, size, K, dist, rvecs, tvecs, pinhole, criteria);
      cv::calibrateCamera(obj_all, img_all, size, K, dist, rvecs, tvecs, std_in, std_ex, per_view,
                          cv::CALIB_USE_INTRINSIC_GUESS | (o.fix_k3 ? cv::CALIB_FIX_K3 : 0) |
                              (o.fix_tangential ? cv::CALIB_ZERO_TANGENT_DIST : 0),
                          criteria);
    } catch (const cv::Exception& e) {
      Fail("camera " + name + ": cv::calibrateCamera failed: " + e.err);
    }
    cam->K = K;
    cam->dist = cv::Mat::zeros(1, 5, CV_64F);
    for (int i = 0; i < std::min<int>(5, static_cast<int>(dist.total())); ++i)
      cam->dist.at<double>(0, i) = dist.at<double>(i);
    std::vector<double> errors(chosen.size());
    for (size_t i = 0; i < chosen.size(); ++i) errors[i] = per_view.at<double>(static_cast<int>(i));
    const double median = Median(errors);
    std::vector<int> kept;
    for (size_t i = 0; i < chosen.size(); ++i)
      if (!IsOutlier(errors[i], median, o, kInitSlack)) kept.push_back(chosen[i]);
    if (kept.size() == chosen.size() || static_cast<int>(kept.size()) < o.min_views_per_camera)
      break;
    chosen = kept;
  }
  // Every usable view's pose with these intrinsics; then outlier views.
  std::vector<double> rms(cam->views.size(), 0.0);
  std::vector<double> finite;
  for (size_t i = 0; i < cam->views.size(); ++i) {
    View& v = cam->views[i];
    if (!v.active()) continue;
    rms[i] = FitViewPose(&v, board, cam->K, cam->dist, o);
    if (!std::isfinite(rms[i]))
      v.dropped = true;
    else
      finite.push_back(rms[i]);
  }
  const double median = Median(finite);
  for (size_t i = 0; i < cam->views.size(); ++i)
    if (cam->views[i].active() && IsOutlier(rms[i], median, o, kInitSlack))
      cam->views[i].dropped = true;
}

// ---- The camera graph --------------------------------------------------------------------

// shared[a][b]: frames in which cameras a and b both have an active view.
std::vector<std::vector<int>> SharedViews(const std::vector<CameraState>& cams) {
  const size_t n = cams.size();
  std::map<int, std::vector<int>> by_frame;
  for (size_t c = 0; c < n; ++c)
    for (const auto& v : cams[c].views)
      if (v.active()) by_frame[v.frame].push_back(static_cast<int>(c));
  std::vector<std::vector<int>> shared(n, std::vector<int>(n, 0));
  for (const auto& [frame, list] : by_frame)
    for (size_t i = 0; i < list.size(); ++i)
      for (size_t j = i + 1; j < list.size(); ++j)
        ++shared[list[i]][list[j]], ++shared[list[j]][list[i]];
  return shared;
}

// Throws naming the cameras outside the main connected component.
void CheckConnected(const std::vector<CameraState>& cams, const std::vector<std::string>& names,
                    const CalibrationOptions& o) {
  const int n = static_cast<int>(cams.size());
  const auto shared = SharedViews(cams);
  std::vector<int> component(n, -1);
  int count = 0;
  for (int s = 0; s < n; ++s) {
    if (component[s] >= 0) continue;
    std::vector<int> stack = {s};
    component[s] = count;
    while (!stack.empty()) {
      const int a = stack.back();
      stack.pop_back();
      for (int b = 0; b < n; ++b)
        if (component[b] < 0 && shared[a][b] >= o.min_shared_views)
          component[b] = count, stack.push_back(b);
    }
    ++count;
  }
  if (count == 1) return;
  // The main component: most cameras, then most active views.
  std::vector<std::pair<int, int>> score(count, {0, 0});
  for (int c = 0; c < n; ++c) {
    ++score[component[c]].first;
    for (const auto& v : cams[c].views) score[component[c]].second += v.active();
  }
  const int main = static_cast<int>(std::max_element(score.begin(), score.end()) - score.begin());
  std::string cut, kept;
  for (int c = 0; c < n; ++c) {
    std::string& s = component[c] == main ? kept : cut;
    s += (s.empty() ? "" : ", ") + names[c];
  }
  Fail("the camera graph is not connected: " + cut + " cut off from " + kept + " (an edge needs " +
       std::to_string(o.min_shared_views) + " frames in which both cameras saw the board)");
}

// Poses root_from_cam along a maximum spanning tree of the camera graph. Returns the root.
int ChainCameras(std::vector<CameraState>* cams, const CalibrationOptions& o) {
  const int n = static_cast<int>(cams->size());
  const auto shared = SharedViews(*cams);
  int root = 0, root_weight = -1;
  for (int c = 0; c < n; ++c) {
    const int w = std::accumulate(shared[c].begin(), shared[c].end(), 0);
    if (w > root_weight) root_weight = w, root = c;
  }
  std::vector<std::map<int, const View*>> by_frame(n);
  for (int c = 0; c < n; ++c)
    for (const auto& v : (*cams)[c].views)
      if (v.active()) by_frame[c][v.frame] = &v;
  std::vector<bool> in_tree(n, false);
  in_tree[root] = true;
  (*cams)[root].root_from_cam = Eigen::Isometry3d::Identity();
  for (int added = 1; added < n; ++added) {
    int best_a = -1, best_b = -1, best_w = 0;
    for (int a = 0; a < n; ++a) {
      if (!in_tree[a]) continue;
      for (int b = 0; b < n; ++b)
        if (!in_tree[b] && shared[a][b] >= o.min_shared_views && shared[a][b] > best_w)
          best_w = shared[a][b], best_a = a, best_b = b;
    }
    if (best_b < 0) Fail("internal: camera graph not connected after the check");
    // camA_from_camB over the frames both saw.
    std::vector<Eigen::Isometry3d> candidates;
    for (const auto& [frame, va] : by_frame[best_a]) {
      const auto it = by_frame[best_b].find(frame);
      if (it == by_frame[best_b].end()) continue;
      candidates.push_back(va->cam_from_board * it->second->cam_from_board.inverse());
    }
    (*cams)[best_b].root_from_cam = (*cams)[best_a].root_from_cam * RobustMeanPose(candidates);
    in_tree[best_b] = true;
  }
  return root;
}

// ---- Bundle adjustment -------------------------------------------------------------------

// Intrinsics block: fx, fy, cx, cy, k1, k2, p1, p2, k3 (OpenCV's model, no skew).
constexpr int kIntrinsics = 9;

// Projects a board corner to pixels; false when it is behind the camera. Poses are
// [angle-axis, translation]; the distortion is OpenCV's (as DistortAndProject in camera.h).
template <typename T>
bool ProjectCorner(const T* intr, const T* cam_from_world, const T* world_from_board,
                   const Eigen::Vector3d& X, T* u, T* v) {
  const T p[3] = {T(X.x()), T(X.y()), T(X.z())};
  T w[3], c[3];
  ceres::AngleAxisRotatePoint(world_from_board, p, w);
  for (int i = 0; i < 3; ++i) w[i] += world_from_board[3 + i];
  ceres::AngleAxisRotatePoint(cam_from_world, w, c);
  for (int i = 0; i < 3; ++i) c[i] += cam_from_world[3 + i];
  if (c[2] <= T(1e-9)) return false;
  const T x = c[0] / c[2], y = c[1] / c[2];
  const T r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const T radial = T(1.0) + intr[4] * r2 + intr[5] * r4 + intr[8] * r6;
  const T xd = x * radial + T(2.0) * intr[6] * x * y + intr[7] * (r2 + T(2.0) * x * x);
  const T yd = y * radial + intr[6] * (r2 + T(2.0) * y * y) + T(2.0) * intr[7] * x * y;
  *u = intr[0] * xd + intr[2];
  *v = intr[1] * yd + intr[3];
  return true;
}

// One observed corner: residual (pixels) over intrinsics, cam_from_world, world_from_board.
struct CornerResidual {
  CornerResidual(const Eigen::Vector3d& corner_in_board, const Eigen::Vector2d& px, double w = 1.0)
      : X(corner_in_board), uv(px), weight(w) {}
  template <typename T>
  bool operator()(const T* intr, const T* cam_from_world, const T* world_from_board,
                  T* residual) const {
    T u, v;
    if (!ProjectCorner(intr, cam_from_world, world_from_board, X, &u, &v)) return false;
    residual[0] = T(weight) * (u - T(uv.x()));
    residual[1] = T(weight) * (v - T(uv.y()));
    return true;
  }
  Eigen::Vector3d X;
  Eigen::Vector2d uv;
  double weight;
};

// The same with the camera held fixed (copied in): only the board pose is a parameter.
struct BoardResidual {
  BoardResidual(const double* intr, const double* cam, const Eigen::Vector3d& corner_in_board,
                const Eigen::Vector2d& px)
      : X(corner_in_board), uv(px) {
    std::copy(intr, intr + kIntrinsics, in);
    std::copy(cam, cam + 6, pose);
  }
  template <typename T>
  bool operator()(const T* world_from_board, T* residual) const {
    T in_t[kIntrinsics], pose_t[6];
    for (int i = 0; i < kIntrinsics; ++i) in_t[i] = T(in[i]);
    for (int i = 0; i < 6; ++i) pose_t[i] = T(pose[i]);
    T u, v;
    if (!ProjectCorner(in_t, pose_t, world_from_board, X, &u, &v)) return false;
    residual[0] = u - T(uv.x());
    residual[1] = v - T(uv.y());
    return true;
  }
  double in[kIntrinsics];
  double pose[6];
  Eigen::Vector3d X;
  Eigen::Vector2d uv;
};

// A zero-mean Gaussian prior on a camera's tangential distortion (p1, p2), in the corner
// residuals' units: weight = corner noise (pixels per axis) / the prior's sigma.
struct TangentialPrior {
  explicit TangentialPrior(double w) : weight(w) {}
  template <typename T>
  bool operator()(const T* intr, T* residual) const {
    residual[0] = T(weight) * intr[6];
    residual[1] = T(weight) * intr[7];
    return true;
  }
  double weight;
};

struct BundleState {
  double noise_px = 0;  // corner noise per axis (pixels), from the first solve; 0 before it
  std::vector<std::array<double, kIntrinsics>> intr;      // per camera
  std::vector<std::array<double, 6>> cam_from_world;      // per camera
  std::map<int, std::array<double, 6>> world_from_board;  // per frame outside the ground run
  std::array<double, 6> ground = {0, 0, 0, 0, 0, 0};      // world_from_board = identity
  int ground_first = 0, ground_last = -1;
  bool IsGround(int frame) const { return frame >= ground_first && frame <= ground_last; }
  double* Board(int frame) {
    return IsGround(frame) ? ground.data() : world_from_board.at(frame).data();
  }
};

// Active views by frame, with their camera index.
using FrameViews = std::map<int, std::vector<std::pair<int, View*>>>;
FrameViews ActiveByFrame(std::vector<CameraState>* cams) {
  FrameViews by_frame;
  for (size_t c = 0; c < cams->size(); ++c)
    for (auto& v : (*cams)[c].views)
      if (v.active()) by_frame[v.frame].push_back({static_cast<int>(c), &v});
  return by_frame;
}

// One frame's board pose `b` from the active views given, cameras held fixed. `start`: leave
// out the tags the per-camera start excluded.
void RefineBoardPose(const std::vector<std::pair<int, View*>>& views, const BundleState& s,
                     const BoardSpec& board, const CalibrationOptions& o, bool start, double* b) {
  ceres::HuberLoss huber(o.robust_loss_px);
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  for (const auto& [c, v] : views) {
    if (!v->active()) continue;
    for (const auto& t : v->tags) {
      if (!t.Used(start)) continue;
      for (int k = 0; k < 4; ++k)
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BoardResidual, 2, 6>(
                                     new BoardResidual(s.intr[c].data(), s.cam_from_world[c].data(),
                                                       board.CornerInBoard(t.tag, k), t.px[k])),
                                 &huber, b);
    }
  }
  if (problem.NumResidualBlocks() == 0) return;
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = 20;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
}

// Every frame's board pose (outside the ground run) from all cameras that saw it.
void RefineBoardPoses(std::vector<CameraState>* cams, BundleState* s, const BoardSpec& board,
                      const CalibrationOptions& o) {
  for (auto& [frame, views] : ActiveByFrame(cams))
    if (!s->IsGround(frame))
      RefineBoardPose(views, *s, board, o, true, s->world_from_board.at(frame).data());
}

// The longest run of consecutive frames in which the board (its pose from all cameras) moves
// less than the thresholds from one frame to the next.
std::pair<int, int> FindGroundRun(const BundleState& s, const CalibrationOptions& o) {
  const double max_angle = o.ground_max_step_deg * kPi / 180.0;
  std::pair<int, int> best = {-1, -1};
  int best_len = 1, first = -1;
  const std::array<double, 6>* prev = nullptr;
  int prev_frame = -2;
  for (const auto& [frame, pose] : s.world_from_board) {
    bool still = false;
    if (prev && frame == prev_frame + 1) {
      const Eigen::Isometry3d a = ParamsToPose(prev->data()), b = ParamsToPose(pose.data());
      still = (a.translation() - b.translation()).norm() < o.ground_max_step_m &&
              RotationAngle(a.rotation(), b.rotation()) < max_angle;
    }
    if (!still) first = frame;
    if (frame - first + 1 > best_len) best_len = frame - first + 1, best = {first, frame};
    prev = &pose;
    prev_frame = frame;
  }
  if (best_len < o.ground_min_frames)
    Fail("no still board on the ground found (the longest still run is " +
         std::to_string(best_len) + " frames, need " + std::to_string(o.ground_min_frames) +
         "): lay the board face up on the ground, still, for a second or more");
  return best;
}

// Solves once over the active views; returns the iterations used.
int SolveBundle(std::vector<CameraState>* cams, BundleState* s, const BoardSpec& board,
                const CalibrationOptions& o) {
  // One loss function shared by every residual block, owned here, not by the problem.
  ceres::HuberLoss huber(o.robust_loss_px);
  ceres::LossFunction* loss = &huber;
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::set<double*> boards;
  for (size_t c = 0; c < cams->size(); ++c) {
    for (const auto& v : (*cams)[c].views) {
      if (!v.active()) continue;
      double* b = s->Board(v.frame);
      boards.insert(b);
      for (const auto& t : v.tags) {
        if (t.dropped) continue;
        for (int k = 0; k < 4; ++k) {
          auto* cost = new ceres::AutoDiffCostFunction<CornerResidual, 2, kIntrinsics, 6, 6>(
              new CornerResidual(board.CornerInBoard(t.tag, k), t.px[k], t.weight));
          problem.AddResidualBlock(cost, loss, s->intr[c].data(), s->cam_from_world[c].data(), b);
        }
      }
    }
  }
  // The ground's board pose holds the gauge: without it the world would float.
  if (!problem.HasParameterBlock(s->ground.data()))
    Fail("no view of the board on the ground is left after dropping outliers");
  problem.SetParameterBlockConstant(s->ground.data());
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (double* b : boards) ordering->AddElementToGroup(b, 0);
  for (size_t c = 0; c < cams->size(); ++c) {
    if (!problem.HasParameterBlock(s->intr[c].data())) continue;
    ordering->AddElementToGroup(s->intr[c].data(), 1);
    ordering->AddElementToGroup(s->cam_from_world[c].data(), 1);
    std::vector<int> fixed;
    if (o.fix_tangential) fixed.push_back(6), fixed.push_back(7);
    if (o.fix_k3) fixed.push_back(8);
    if (!fixed.empty())
      problem.SetManifold(s->intr[c].data(), new ceres::SubsetManifold(kIntrinsics, fixed));
    if (!o.fix_tangential && o.tangential_prior > 0 && s->noise_px > 0)
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<TangentialPrior, 2, kIntrinsics>(
                                   new TangentialPrior(s->noise_px / o.tangential_prior)),
                               nullptr, s->intr[c].data());
  }
  ceres::Solver::Options so;
  so.linear_solver_type = cams->size() <= 30 ? ceres::DENSE_SCHUR : ceres::SPARSE_SCHUR;
  if (so.linear_solver_type == ceres::SPARSE_SCHUR &&
      !ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE) &&
      !ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::EIGEN_SPARSE))
    so.linear_solver_type = ceres::ITERATIVE_SCHUR;
  so.linear_solver_ordering = ordering;
  so.max_num_iterations = o.max_iterations;
  so.num_threads = o.num_threads;
  so.function_tolerance = 1e-10;
  so.parameter_tolerance = 1e-10;
  so.gradient_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  if (!summary.IsSolutionUsable()) Fail("bundle adjustment failed: " + summary.message);
  return static_cast<int>(summary.iterations.size());
}

// Pixel distances of every corner of a view's active tags, tag by tag.
std::vector<std::array<double, 4>> ViewResiduals(const View& v, int c, BundleState* s,
                                                 const BoardSpec& board) {
  std::vector<std::array<double, 4>> out;
  const double* b = s->Board(v.frame);
  for (const auto& t : v.tags) {
    if (t.dropped) continue;
    std::array<double, 4> d;
    for (int k = 0; k < 4; ++k) {
      CornerResidual r(board.CornerInBoard(t.tag, k), t.px[k]);
      double e[2] = {1e6, 1e6};
      r(s->intr[c].data(), s->cam_from_world[c].data(), b, e);
      d[k] = std::hypot(e[0], e[1]);
    }
    out.push_back(d);
  }
  return out;
}

double Rms(const std::vector<std::array<double, 4>>& d, int* corners = nullptr) {
  double s = 0;
  for (const auto& t : d)
    for (double x : t) s += x * x;
  if (corners) *corners += static_cast<int>(4 * d.size());
  return d.empty() ? 0 : std::sqrt(s / (4 * d.size()));
}

// A view's score for outlier tests: the median of its tags' RMS, so that one bad tag (judged
// on its own) does not condemn its view.
double ViewScore(const View& v, int c, BundleState* s, const BoardSpec& board) {
  std::vector<double> rms;
  for (const auto& t : ViewResiduals(v, c, s, board)) rms.push_back(Rms({t}));
  return Median(rms);
}

// A frame whose views disagree: each view's own board pose is tried, and the one that most
// views (then most corners) agree with wins; the views that disagree with it are dropped and
// the board fitted again to the rest. So one bad view with many tags cannot carry its frame.
bool ResolveFrame(const std::vector<std::pair<int, View*>>& views, int frame, BundleState* s,
                  const BoardSpec& board, const CalibrationOptions& o, double median) {
  double* b = s->Board(frame);
  const std::array<double, 6> start = {b[0], b[1], b[2], b[3], b[4], b[5]};
  std::array<double, 6> best = start;
  std::pair<int, int> best_votes = {-1, -1};
  for (const auto& view : views) {
    if (!view.second->active()) continue;
    std::copy(start.begin(), start.end(), b);
    RefineBoardPose({view}, *s, board, o, false, b);
    std::pair<int, int> votes = {0, 0};
    for (const auto& [c, w] : views)
      if (w->active() && !IsOutlier(ViewScore(*w, c, s, board), median, o))
        ++votes.first, votes.second += w->active_tags();
    if (votes > best_votes) best_votes = votes, std::copy(b, b + 6, best.begin());
  }
  std::copy(best.begin(), best.end(), b);
  bool changed = false;
  for (const auto& [c, w] : views)
    if (w->active() && IsOutlier(ViewScore(*w, c, s, board), median, o))
      w->dropped = changed = true;
  RefineBoardPose(views, *s, board, o, false, b);
  return changed;
}

// Drops outlier views, or else outlier tags, after a solve; returns whether anything was
// dropped. Tags are judged only in a round that dropped no view: until bad views are gone,
// the solution they pulled askew can make good tags look bad.
bool DropOutliers(std::vector<CameraState>* cams, BundleState* s, const BoardSpec& board,
                  const CalibrationOptions& o) {
  std::vector<double> scores;
  for (size_t c = 0; c < cams->size(); ++c)
    for (const auto& v : (*cams)[c].views)
      if (v.active()) scores.push_back(ViewScore(v, static_cast<int>(c), s, board));
  const double median = Median(scores);
  bool dropped_views = false;
  FrameViews by_frame = ActiveByFrame(cams);
  for (auto& [frame, views] : by_frame) {
    bool any = false;
    for (const auto& [c, v] : views) any = any || IsOutlier(ViewScore(*v, c, s, board), median, o);
    if (any && !s->IsGround(frame)) {
      dropped_views = ResolveFrame(views, frame, s, board, o, median) || dropped_views;
    } else if (any) {  // the ground's pose is shared and fixed: judge each view alone
      for (const auto& [c, v] : views)
        if (IsOutlier(ViewScore(*v, c, s, board), median, o)) v->dropped = dropped_views = true;
    }
  }
  if (dropped_views) return true;
  bool dropped_tags = false;
  for (auto& [frame, views] : by_frame)
    for (const auto& [c, v] : views) {
      const auto d = ViewResiduals(*v, c, s, board);
      size_t i = 0;
      for (auto& t : v->tags) {
        if (t.dropped) continue;
        if (IsOutlier(Rms({d[i++]}), median, o)) {
          t.dropped = dropped_tags = true;
          ++(*cams)[c].dropped_tags;
        }
      }
      if (v->active_tags() < o.min_tags_per_view) v->dropped = true;
    }
  return dropped_tags;
}

// Corner noise per axis (pixels): the RMS corner distance of the active views over sqrt(2).
double CornerNoisePx(std::vector<CameraState>* cams, BundleState* s, const BoardSpec& board) {
  double sq = 0;
  int corners = 0;
  for (auto& [frame, views] : ActiveByFrame(cams))
    for (const auto& [c, v] : views) {
      int n = 0;
      const double r = Rms(ViewResiduals(*v, c, s, board), &n);
      sq += r * r * n;
      corners += n;
    }
  return corners > 0 ? std::sqrt(sq / corners / 2) : 0;
}

// Corner noise grows as tags shrink in the image (blur and compression cost small tags the
// most), so the bundle adjustment weights each tag by its expected noise. The model is fitted
// to the solution's own residuals: a tag's mean squared corner distance against its shortest
// observed edge e, as sigma^2(e) = a + b / e^2 (linear least squares). Weights are
// sigma(median tag) / sigma(e), clamped to [1/kMaxWeight, kMaxWeight].
void WeightTagsBySize(std::vector<CameraState>* cams, BundleState* s, const BoardSpec& board) {
  constexpr double kMaxWeight = 4.0;
  Eigen::Matrix2d AtA = Eigen::Matrix2d::Zero();
  Eigen::Vector2d Atb = Eigen::Vector2d::Zero();
  std::vector<double> edges;
  for (auto& [frame, views] : ActiveByFrame(cams))
    for (const auto& [c, v] : views) {
      const auto d = ViewResiduals(*v, c, s, board);
      size_t i = 0;
      for (const auto& t : v->tags) {
        if (t.dropped) continue;
        const auto& r = d[i++];
        const double msq = 0.25 * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
        const double e = t.ShortestEdgePx();
        const Eigen::Vector2d a(1.0, 1.0 / (e * e));
        AtA += a * a.transpose();
        Atb += a * msq;
        edges.push_back(e);
      }
    }
  if (edges.size() < 10 || std::abs(AtA.determinant()) < 1e-30) return;
  Eigen::Vector2d ab = AtA.ldlt().solve(Atb);
  ab = ab.cwiseMax(0.0);
  if (!(ab.sum() > 0)) return;
  const double e_med = Median(edges);
  auto sigma2 = [&](double e) { return ab[0] + ab[1] / (e * e); };
  const double ref = sigma2(e_med);
  for (auto& cam : *cams)
    for (auto& v : cam.views)
      for (auto& t : v.tags) {
        const double s2 = sigma2(t.ShortestEdgePx());
        t.weight = s2 > 0 ? std::clamp(std::sqrt(ref / s2), 1.0 / kMaxWeight, kMaxWeight) : 1.0;
      }
}

}  // namespace

bool CalibrationOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (min_tags_per_view < 1) return fail("min_tags_per_view must be at least 1");
  if (min_views_per_camera < 3) return fail("min_views_per_camera must be at least 3");
  if (max_init_views < min_views_per_camera)
    return fail("max_init_views must be at least min_views_per_camera");
  if (min_shared_views < 1) return fail("min_shared_views must be at least 1");
  if (!(robust_loss_px > 0)) return fail("robust_loss_px must be positive");
  if (!(tangential_prior >= 0)) return fail("tangential_prior must not be negative");
  if (!(outlier_factor >= 1)) return fail("outlier_factor must be at least 1");
  if (!(outlier_min_px >= 0)) return fail("outlier_min_px must not be negative");
  if (max_outlier_rounds < 0) return fail("max_outlier_rounds must not be negative");
  if (max_iterations < 1) return fail("max_iterations must be at least 1");
  if (!(ground_max_step_m > 0) || !(ground_max_step_deg > 0))
    return fail("ground_max_step_m and ground_max_step_deg must be positive");
  if (ground_min_frames < 2) return fail("ground_min_frames must be at least 2");
  if (num_threads < 1) return fail("num_threads must be at least 1");
  return true;
}

std::string CalibrationSummary::BriefReport() const {
  std::ostringstream s;
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "calibration: %zu cameras, %d frames, rms %.3f px, ground frames %d-%d, root %s, "
                "%d BA iterations, %d outlier rounds, %.1f s\n",
                cameras.size(), frames_used, rms_px, ground_first_frame, ground_last_frame,
                root_camera.c_str(), ba_iterations, outlier_rounds, seconds);
  s << buf;
  for (const auto& c : cameras) {
    std::snprintf(buf, sizeof(buf),
                  "  %-10s rms %.3f px, %d views used, %d dropped, %d with too few tags, %d tags "
                  "dropped\n",
                  c.name.c_str(), c.rms_px, c.views_used, c.views_dropped, c.views_too_few_tags,
                  c.tags_dropped);
    s << buf;
  }
  if (!dropped_views.empty()) {
    s << "  outlier views dropped (camera@frame):";
    for (const auto& [c, f] : dropped_views)
      s << " " << (c < static_cast<int>(cameras.size()) ? cameras[c].name : std::to_string(c))
        << "@" << f;
    s << "\n";
  }
  if (observations_ignored > 0)
    s << "  " << observations_ignored << " observations ignored (not on the board, duplicated or "
      << "not finite)\n";
  return s.str();
}

Rig Calibrate(const std::vector<BoardObservation>& observations,
              const std::vector<std::string>& names, const std::vector<cv::Size>& sizes,
              const BoardSpec& board, const CalibrationOptions& options,
              CalibrationSummary* summary) {
  const auto start = std::chrono::steady_clock::now();
  const CalibrationOptions& o = options;
  std::string why;
  if (!o.IsValid(&why)) Fail("invalid options: " + why);
  if (!board.IsValid(&why)) Fail("invalid board: " + why);
  if (names.empty()) Fail("no cameras");
  if (names.size() != sizes.size())
    Fail(std::to_string(names.size()) + " camera names but " + std::to_string(sizes.size()) +
         " image sizes");
  for (size_t c = 0; c < names.size(); ++c) {
    if (sizes[c].width <= 0 || sizes[c].height <= 0)
      Fail("camera " + names[c] + " has no image size");
    for (size_t d = 0; d < c; ++d)
      if (names[d] == names[c]) Fail("camera " + names[c] + " appears twice");
  }
  const int n = static_cast<int>(names.size());

  // Views, with duplicates (camera, frame, tag) dropped: which one is right is unknown.
  int ignored = 0;
  std::vector<CameraState> cams(n);
  {
    std::map<std::tuple<int, int, int>, int> count;
    for (const auto& ob : observations) {
      if (ob.camera < 0 || ob.camera >= n)
        Fail("an observation names camera index " + std::to_string(ob.camera) + ", but there are " +
             std::to_string(n) + " cameras");
      ++count[{ob.camera, ob.frame, ob.tag}];
    }
    std::vector<std::map<int, View>> views(n);
    for (const auto& ob : observations) {
      bool finite = true;
      for (const auto& p : ob.corners) finite = finite && p.allFinite();
      if (!board.Contains(ob.tag) || !finite || count[{ob.camera, ob.frame, ob.tag}] > 1) {
        ++ignored;
        continue;
      }
      View& v = views[ob.camera][ob.frame];
      v.camera = ob.camera;
      v.frame = ob.frame;
      TagObs t;
      t.tag = ob.tag;
      t.px = ob.corners;
      v.tags.push_back(t);
    }
    for (int c = 0; c < n; ++c)
      for (auto& [frame, v] : views[c]) {
        std::sort(v.tags.begin(), v.tags.end(),
                  [](const TagObs& a, const TagObs& b) { return a.tag < b.tag; });
        // A two-faced board: one camera sees one face (both only edge-on, where tags are
        // unreliable); the face with more tags is the view's, the other's tags are ignored.
        int back = 0;
        for (const auto& t : v.tags) back += board.Face(t.tag) == 1;
        v.face = 2 * back > static_cast<int>(v.tags.size()) ? 1 : 0;
        const size_t before = v.tags.size();
        v.tags.erase(std::remove_if(v.tags.begin(), v.tags.end(),
                                    [&](const TagObs& t) { return board.Face(t.tag) != v.face; }),
                     v.tags.end());
        ignored += static_cast<int>(before - v.tags.size());
        v.usable = static_cast<int>(v.tags.size()) >= o.min_tags_per_view;
        cams[c].views.push_back(std::move(v));
      }
  }
  std::vector<int> too_few(n, 0);
  for (int c = 0; c < n; ++c)
    for (const auto& v : cams[c].views) too_few[c] += !v.usable;

  CheckConnected(cams, names, o);
  for (int c = 0; c < n; ++c) InitCamera(&cams[c], names[c], sizes[c], board, o);
  CheckConnected(cams, names, o);
  const int root = ChainCameras(&cams, o);

  // Start in the root camera's frame ("world" = root until the ground is known): cameras
  // from the chain, each frame's board from all cameras that saw it.
  BundleState s;
  s.intr.resize(n);
  s.cam_from_world.resize(n);
  for (int c = 0; c < n; ++c) {
    const cv::Mat& K = cams[c].K;
    const cv::Mat& d = cams[c].dist;
    s.intr[c] = {K.at<double>(0, 0), K.at<double>(1, 1), K.at<double>(0, 2),
                 K.at<double>(1, 2), d.at<double>(0),    d.at<double>(1),
                 d.at<double>(2),    d.at<double>(3),    o.fix_k3 ? 0.0 : d.at<double>(4)};
    PoseToParams(cams[c].root_from_cam.inverse(), s.cam_from_world[c].data());
  }
  {
    std::map<int, std::vector<Eigen::Isometry3d>> candidates;
    for (int c = 0; c < n; ++c)
      for (const auto& v : cams[c].views)
        if (v.active()) candidates[v.frame].push_back(cams[c].root_from_cam * v.cam_from_board);
    for (const auto& [frame, poses] : candidates)
      PoseToParams(RobustMeanPose(poses), s.world_from_board[frame].data());
  }
  RefineBoardPoses(&cams, &s, board, o);

  // The board on the ground sets the world: root_from_world = root_from_board there.
  const auto [ground_first, ground_last] = FindGroundRun(s, o);
  std::vector<Eigen::Isometry3d> ground_poses;
  for (int f = ground_first; f <= ground_last; ++f)
    ground_poses.push_back(ParamsToPose(s.world_from_board.at(f).data()));
  const Eigen::Isometry3d root_from_world = RobustMeanPose(ground_poses);
  for (int c = 0; c < n; ++c)
    PoseToParams(ParamsToPose(s.cam_from_world[c].data()) * root_from_world,
                 s.cam_from_world[c].data());
  for (auto it = s.world_from_board.begin(); it != s.world_from_board.end();) {
    if (it->first >= ground_first && it->first <= ground_last) {
      it = s.world_from_board.erase(it);
      continue;
    }
    PoseToParams(root_from_world.inverse() * ParamsToPose(it->second.data()), it->second.data());
    ++it;
  }
  s.ground_first = ground_first;
  s.ground_last = ground_last;

  int iterations = SolveBundle(&cams, &s, board, o);
  // Then the noise model's weights and the tangential prior, and the problem solved again.
  if (o.weight_by_tag_size) WeightTagsBySize(&cams, &s, board);
  if (o.tangential_prior > 0) s.noise_px = CornerNoisePx(&cams, &s, board);
  if (o.weight_by_tag_size || o.tangential_prior > 0)
    iterations += SolveBundle(&cams, &s, board, o);
  int rounds = 0;
  while (rounds < o.max_outlier_rounds && DropOutliers(&cams, &s, board, o)) {
    CheckConnected(cams, names, o);
    iterations += SolveBundle(&cams, &s, board, o);
    ++rounds;
  }

  Rig rig;
  CalibrationSummary sum;
  double total_sq = 0;
  int total_corners = 0;
  std::set<int> frames_used;
  for (int c = 0; c < n; ++c) {
    Camera cam;
    cam.name = names[c];
    cam.width = sizes[c].width;
    cam.height = sizes[c].height;
    const auto& in = s.intr[c];
    cam.K << in[0], 0, in[2], 0, in[1], in[3], 0, 0, 1;
    cam.dist = {in[4], in[5], in[6], in[7], in[8]};
    const Eigen::Isometry3d T = ParamsToPose(s.cam_from_world[c].data());
    cam.R = T.rotation();
    cam.t = T.translation();
    rig.cameras.push_back(cam);

    CameraCalibrationSummary cs;
    cs.name = names[c];
    cs.views_too_few_tags = too_few[c];
    cs.tags_dropped = cams[c].dropped_tags;
    double sq = 0;
    for (const auto& v : cams[c].views) {
      if (!v.usable) continue;
      if (v.dropped) {
        ++cs.views_dropped;
        sum.dropped_views.emplace_back(c, v.frame);
        continue;
      }
      ++cs.views_used;
      frames_used.insert(v.frame);
      int corners = 0;
      const double r = Rms(ViewResiduals(v, c, &s, board), &corners);
      sq += r * r * corners;
      cs.corners_used += corners;
    }
    cs.rms_px = cs.corners_used > 0 ? std::sqrt(sq / cs.corners_used) : 0;
    total_sq += sq;
    total_corners += cs.corners_used;
    sum.cameras.push_back(cs);
  }
  sum.rms_px = total_corners > 0 ? std::sqrt(total_sq / total_corners) : 0;
  sum.ground_first_frame = ground_first;
  sum.ground_last_frame = ground_last;
  sum.frames_used = static_cast<int>(frames_used.size());
  sum.root_camera = names[root];
  sum.ba_iterations = iterations;
  sum.outlier_rounds = rounds;
  sum.observations_ignored = ignored;
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (summary) *summary = sum;
  return rig;
}

}  // namespace muybridge
