// Detection over a take, tracks2d.csv, triangulation, markers3d.csv and markers.trc.
#include "muybridge/tracking/tracks.h"

// TinySolver reads its cost_ member before the first evaluation succeeds only when that
// evaluation fails; GCC warns about it inside the header.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <ceres/tiny_solver.h>
#include <ceres/tiny_solver_autodiff_function.h>
#pragma GCC diagnostic pop

#include <time.h>

#include <Eigen/SVD>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <map>
#include <sstream>
#include <thread>
#include <tuple>
#include <utility>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "track_internal.h"

namespace muybridge::tracking {
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

bool Fail(std::string* error, const std::string& message) {
  if (error != nullptr) *error = message;
  return false;
}

int ParseInt(const std::string& s, const fs::path& file) {
  try {
    size_t used = 0;
    const int v = std::stoi(s, &used);
    if (used == s.size()) return v;
  } catch (const std::exception&) {
  }
  throw Error(file, "'" + s + "' is not an integer");
}

// Workers for `jobs` independent items: at most the machine's cores, at least one.
int WorkerCount(long jobs, long min_jobs_per_worker) {
  const long cores = std::max(1u, std::thread::hardware_concurrency());
  return static_cast<int>(std::max(1L, std::min(cores, jobs / std::max(1L, min_jobs_per_worker))));
}

bool ObservationLess(const Observation2d& a, const Observation2d& b) {
  return std::tie(a.frame, a.camera, a.tag, a.corner) <
         std::tie(b.frame, b.camera, b.tag, b.corner);
}

}  // namespace

// ---------------------------------------------------------------------------------------
// tracks2d.csv

void WriteTracks2dCsv(const fs::path& path, const std::vector<Observation2d>& obs) {
  std::vector<const Observation2d*> rows(obs.size());
  for (size_t i = 0; i < obs.size(); ++i) rows[i] = &obs[i];
  std::stable_sort(rows.begin(), rows.end(), [](const Observation2d* a, const Observation2d* b) {
    return ObservationLess(*a, *b);
  });
  std::string out = "frame,camera,tag,corner,u,v,source,margin\n";
  out.reserve(out.size() + rows.size() * 64);
  for (const Observation2d* o : rows) {
    out += std::to_string(o->frame) + ',' + o->camera + ',' + std::to_string(o->tag) + ',' +
           std::to_string(o->corner) + ',' + FormatDouble(o->u, 10) + ',' + FormatDouble(o->v, 10) +
           ',' + o->source + ',' + FormatDouble(o->margin, 7) + '\n';
  }
  WriteFileAtomic(path, out);
}

std::map<ViewKey, TruthView> ReadTruthTracks2d(const fs::path& path) {
  const CsvTable t = ReadCsvFile(path);
  const int cf = t.Column("frame", path), cc = t.Column("camera", path), ct = t.Column("tag", path),
            ck = t.Column("corner", path), cu = t.Column("u", path), cv = t.Column("v", path),
            cvis = t.Column("visible", path);
  std::map<ViewKey, TruthView> out;
  for (const auto& r : t.rows) {
    TruthView& v = out[{ParseInt(r[cf], path), r[cc], ParseInt(r[ct], path)}];
    v.visible = r[cvis] == "1";
    v.corners[ParseInt(r[ck], path)] =
        Eigen::Vector2d(ParseDouble(r[cu], path), ParseDouble(r[cv], path));
  }
  return out;
}

std::vector<Observation2d> ReadTracks2dCsv(const fs::path& path) {
  const CsvTable table = ReadCsvFile(path);
  const int c_frame = table.Column("frame", path), c_camera = table.Column("camera", path),
            c_tag = table.Column("tag", path), c_corner = table.Column("corner", path),
            c_u = table.Column("u", path), c_v = table.Column("v", path),
            c_source = table.Column("source", path), c_margin = table.Column("margin", path);
  std::vector<Observation2d> obs;
  obs.reserve(table.rows.size());
  for (size_t r = 0; r < table.rows.size(); ++r) {
    const auto& row = table.rows[r];
    Observation2d o;
    o.frame = ParseInt(row[c_frame], path);
    o.camera = row[c_camera];
    o.tag = ParseInt(row[c_tag], path);
    o.corner = ParseInt(row[c_corner], path);
    o.u = ParseDouble(row[c_u], path);
    o.v = ParseDouble(row[c_v], path);
    o.source = row[c_source];
    o.margin = ParseDouble(row[c_margin], path);
    const std::string where = "row " + std::to_string(r + 2) + ": ";
    if (o.corner < -1 || o.corner > 3) throw Error(path, where + "corner must be -1..3");
    if (o.source != "detected" && o.source != "tracked") {
      throw Error(path, where + "source must be 'detected' or 'tracked', not '" + o.source + "'");
    }
    if (o.camera.empty()) throw Error(path, where + "empty camera name");
    obs.push_back(std::move(o));
  }
  return obs;
}

// ---------------------------------------------------------------------------------------
// TrackTake

bool DetectionFilter::IsValid(std::string* error) const {
  if (!(border_px >= 0)) return Fail(error, "filter.border_px must be >= 0");
  if (!(white_border >= 0)) return Fail(error, "filter.white_border must be >= 0");
  if (!(min_area_px2 >= 0)) return Fail(error, "filter.min_area_px2 must be >= 0");
  if (!(max_edge_ratio >= 1)) return Fail(error, "filter.max_edge_ratio must be >= 1");
  if (!(min_angle_deg >= 0 && min_angle_deg < 90)) {
    return Fail(error, "filter.min_angle_deg must be in [0, 90)");
  }
  return true;
}

std::string RejectReason(const TagDetection& d, const cv::Size& size,
                         const DetectionFilter& filter) {
  const auto& c = d.corners;
  const cv::Point2d centre = QuadCenter(c);
  for (const cv::Point2d& corner : c) {
    const cv::Point2d p = centre + (1 + filter.white_border) * (corner - centre);
    if (!(p.x >= filter.border_px && p.y >= filter.border_px &&
          p.x <= size.width - 1 - filter.border_px && p.y <= size.height - 1 - filter.border_px)) {
      return "border";
    }
  }
  // Corners 0-3 of a tag as the library numbers them turn one way in the image (y down):
  // every turn's cross product is negative. Both signs mixed: not convex or self-crossing;
  // all positive: mirrored, which no camera produces.
  double min_edge = std::numeric_limits<double>::infinity(), max_edge = 0;
  const double cos_min = std::cos(filter.min_angle_deg * M_PI / 180);
  for (int k = 0; k < 4; ++k) {
    const cv::Point2d a = c[(k + 1) % 4] - c[k], b = c[(k + 2) % 4] - c[(k + 1) % 4];
    if (!(a.x * b.y - a.y * b.x < 0)) return "winding";
    const double la = std::hypot(a.x, a.y);
    min_edge = std::min(min_edge, la);
    max_edge = std::max(max_edge, la);
  }
  double area2 = 0;  // twice the shoelace area (negative for this winding)
  for (int k = 0; k < 4; ++k) area2 += c[k].x * c[(k + 1) % 4].y - c[(k + 1) % 4].x * c[k].y;
  if (-0.5 * area2 < filter.min_area_px2) return "area";
  if (max_edge > filter.max_edge_ratio * min_edge) return "edge_ratio";
  for (int k = 0; k < 4; ++k) {
    // Interior angle at corner k, between the edges to its neighbours: within
    // [min_angle, 180° - min_angle].
    const cv::Point2d a = c[(k + 3) % 4] - c[k], b = c[(k + 1) % 4] - c[k];
    const double cos_angle = a.dot(b) / (std::hypot(a.x, a.y) * std::hypot(b.x, b.y));
    if (std::abs(cos_angle) > cos_min) return "angle";
  }
  return "";
}

bool TemporalOptions::IsValid(std::string* error) const {
  if (full_frame_every < 1) return Fail(error, "temporal.full_frame_every must be >= 1");
  if (!(roi_margin_px >= 0 && roi_margin_speed >= 0 && roi_margin_fraction >= 0 &&
        unknown_speed_px >= 0)) {
    return Fail(error, "temporal ROI margins must be >= 0");
  }
  if (roi_min_size_px < 16) return Fail(error, "temporal.roi_min_size_px must be >= 16");
  for (double scale : {roi_scale, subject_scale}) {
    if (!(scale >= 1 && scale <= 4)) return Fail(error, "temporal crop scales must be in [1, 4]");
  }
  if (!(full_frame_scale >= 0.25 && full_frame_scale <= 4)) {
    return Fail(error, "temporal.full_frame_scale must be in [0.25, 4]");
  }
  if (!(full_frame_decimate == 0 || (full_frame_decimate >= 1 && full_frame_decimate <= 8))) {
    return Fail(error, "temporal.full_frame_decimate must be 0 or in [1, 8]");
  }
  if (!(subject_grow >= 0)) return Fail(error, "temporal.subject_grow must be >= 0");
  if (region_every < 0) return Fail(error, "temporal.region_every must be >= 0");
  if (!(region_min_speed_px >= 0)) {
    return Fail(error, "temporal.region_min_speed_px must be >= 0");
  }
  if (idle_full_frame_every < 0) {
    return Fail(error, "temporal.idle_full_frame_every must be >= 0");
  }
  if (!(idle_full_frame_decimate == 0 ||
        (idle_full_frame_decimate >= 1 && idle_full_frame_decimate <= 8))) {
    return Fail(error, "temporal.idle_full_frame_decimate must be 0 or in [1, 8]");
  }
  if (!(region_decimate == 0 || (region_decimate >= 1 && region_decimate <= 8))) {
    return Fail(error, "temporal.region_decimate must be 0 or in [1, 8]");
  }
  if (!(roi_max_area_fraction > 0 && roi_max_area_fraction <= 1)) {
    return Fail(error, "temporal.roi_max_area_fraction must be in (0, 1]");
  }
  if (flow_window_px < 5 || flow_window_px % 2 == 0) {
    return Fail(error, "temporal.flow_window_px must be odd and >= 5");
  }
  if (flow_levels < 0 || flow_levels > 6) return Fail(error, "temporal.flow_levels must be 0..6");
  if (!(flow_max_fb_px > 0)) return Fail(error, "temporal.flow_max_fb_px must be > 0");
  if (!(flow_max_affine_px >= 0)) return Fail(error, "temporal.flow_max_affine_px must be >= 0");
  if (!(flow_max_shape_change >= 0)) {
    return Fail(error, "temporal.flow_max_shape_change must be >= 0");
  }
  if (max_flow_frames < 0) return Fail(error, "temporal.max_flow_frames must be >= 0");
  if (backfill_frames < 0) return Fail(error, "temporal.backfill_frames must be >= 0");
  if (!(lost_search_widen >= 1)) return Fail(error, "temporal.lost_search_widen must be >= 1");
  if (!(verify_search_px > 0)) return Fail(error, "temporal.verify_search_px must be > 0");
  if (!(verify_min_contrast >= 0)) return Fail(error, "temporal.verify_min_contrast must be >= 0");
  if (verify_max_errors < -1 || verify_max_errors > 8)
    return Fail(error, "temporal.verify_max_errors must be -1..8");
  return true;
}

bool TrackOptions::IsValid(std::string* error) const {
  std::string sub;
  if (!detector.IsValid(&sub)) return Fail(error, "detector: " + sub);
  if (threads < 1) return Fail(error, "threads must be >= 1");
  if (!filter.IsValid(&sub)) return Fail(error, sub);
  if (!temporal_options.IsValid(&sub)) return Fail(error, sub);
  return true;
}

namespace internal {

void AppendTagRows(int frame, const std::string& camera, int id,
                   const std::array<cv::Point2d, 4>& corners, const cv::Point2d& center,
                   const std::string& source, double margin, std::vector<Observation2d>* obs) {
  for (int k = -1; k < 4; ++k) {
    const cv::Point2d& p = k < 0 ? center : corners[k];
    Observation2d o;
    o.frame = frame;
    o.camera = camera;
    o.tag = id;
    o.corner = k;
    o.u = p.x;
    o.v = p.y;
    o.source = source;
    o.margin = margin;
    obs->push_back(std::move(o));
  }
}

double ThreadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

void KeepBest(const std::vector<TagDetection>& found, const cv::Size& size,
              const TrackOptions& options, CameraTrack* out, std::map<int, TagDetection>* best) {
  for (const TagDetection& d : found) {
    if (!options.accept_ids.empty() && options.accept_ids.count(d.id) == 0) {
      ++out->rejected;
      continue;
    }
    if (options.filter.enabled && !RejectReason(d, size, options.filter).empty()) {
      ++out->rejected_geometry;
      continue;
    }
    // A tag id found twice in one image (a false positive, or a duplicate marker): keep
    // the detection with the larger decision margin.
    auto it = best->find(d.id);
    if (it == best->end() || d.decision_margin > it->second.decision_margin) (*best)[d.id] = d;
  }
}

void TrackCameraFullFrame(const fs::path& video_dir, const std::string& camera,
                          const TrackOptions& options, const AprilTagDetector& detector,
                          const std::atomic<bool>& stop, CameraTrack* out) {
  FrameSource source(video_dir, camera);
  cv::Mat grey;
  std::map<int, TagDetection> best;  // by id: one detection per tag and frame
  for (int frame = 0;; ++frame) {
    if (stop) return;
    const auto t0 = Clock::now();
    const bool more = source.Next(&grey);
    const auto t1 = Clock::now();
    out->decode_s += Seconds(t0, t1);
    if (!more) break;
    const double c1 = ThreadCpuSeconds();
    const std::vector<TagDetection> found = detector.Detect(grey);
    out->frames = frame + 1;
    best.clear();
    KeepBest(found, grey.size(), options, out, &best);
    for (const auto& [id, d] : best) {
      ++out->detections;
      AppendTagRows(frame, camera, id, d.corners, d.center, "detected", d.decision_margin,
                    &out->obs);
    }
    out->detect_cpu_s += ThreadCpuSeconds() - c1;
    out->detect_s += Seconds(t1, Clock::now());
  }
}

bool CutByCropEdge(const TagDetection& d, const cv::Rect& crop, const cv::Size& image,
                   const DetectionFilter& filter) {
  const double b = filter.border_px;
  const cv::Point2d centre = QuadCenter(d.corners);
  for (const cv::Point2d& corner : d.corners) {
    const cv::Point2d p = centre + (1 + filter.white_border) * (corner - centre);
    if ((crop.x > 0 && p.x < b) || (crop.y > 0 && p.y < b) ||
        (crop.x + crop.width < image.width && p.x > crop.width - 1 - b) ||
        (crop.y + crop.height < image.height && p.y > crop.height - 1 - b))
      return true;
  }
  return false;
}

void ForEachCamera(const fs::path& video_dir, const std::vector<std::string>& cameras, int threads,
                   const std::function<void(int, const std::atomic<bool>&)>& work) {
  const int n = static_cast<int>(cameras.size());
  std::vector<std::exception_ptr> errors(n);
  std::atomic<int> next{0};
  std::atomic<bool> stop{false};
  auto worker = [&] {
    for (int i = next++; i < n && !stop; i = next++) {
      try {
        work(i, stop);
      } catch (const Error&) {
        errors[i] = std::current_exception();
        stop = true;
      } catch (const std::exception& e) {
        fs::path file = FindFrameSource(video_dir, cameras[i]);
        if (file.empty()) file = video_dir / cameras[i];
        errors[i] = std::make_exception_ptr(Error(file, e.what()));
        stop = true;
      }
    }
  };
  const int workers = std::max(1, std::min(threads, n));
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
}

}  // namespace internal

std::vector<Observation2d> TrackTake(const fs::path& video_dir,
                                     const std::vector<std::string>& cameras,
                                     const TrackOptions& options, TrackSummary* summary) {
  std::string error;
  if (!options.IsValid(&error)) throw Error(video_dir, "tracking options: " + error);
  const auto start = Clock::now();
  const int n = static_cast<int>(cameras.size());
  std::vector<internal::CameraTrack> tracks(n);
  std::atomic<int> next{0};
  std::atomic<bool> stop{false};

  // Each worker owns one detector (never shared between threads) and pulls cameras.
  auto worker = [&]() {
    std::unique_ptr<AprilTagDetector> detector;
    for (int i = next++; i < n && !stop; i = next++) {
      try {
        if (!detector) detector = std::make_unique<AprilTagDetector>(options.detector);
        if (options.temporal) {
          internal::TrackCameraTemporal(video_dir, cameras[i], options, *detector, stop,
                                        &tracks[i]);
        } else {
          internal::TrackCameraFullFrame(video_dir, cameras[i], options, *detector, stop,
                                         &tracks[i]);
        }
      } catch (const Error&) {
        tracks[i].error = std::current_exception();
        stop = true;
      } catch (const std::exception& e) {
        // OpenCV or the standard library: name the camera's file all the same.
        fs::path file = FindFrameSource(video_dir, cameras[i]);
        if (file.empty()) file = video_dir / cameras[i];
        tracks[i].error = std::make_exception_ptr(Error(file, e.what()));
        stop = true;
      } catch (...) {
        tracks[i].error = std::make_exception_ptr(
            Error(video_dir / cameras[i], "unknown failure while tracking"));
        stop = true;
      }
    }
  };
  const int workers = std::max(1, std::min(options.threads, n));
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  for (const internal::CameraTrack& t : tracks) {
    if (t.error) std::rethrow_exception(t.error);
  }

  TrackSummary s;
  s.cameras = n;
  size_t total = 0;
  for (const internal::CameraTrack& t : tracks) total += t.obs.size();
  std::vector<Observation2d> obs;
  obs.reserve(total);
  for (internal::CameraTrack& t : tracks) {
    s.frames = std::max(s.frames, t.frames);
    s.detections += t.detections;
    s.rejected += t.rejected;
    s.rejected_geometry += t.rejected_geometry;
    s.tracked += t.tracked;
    s.backfilled += t.backfilled;
    s.verified += t.verified;
    s.verified_flowed += t.verified_flowed;
    s.full_frame_passes += t.full_frame_passes;
    s.roi_passes += t.roi_passes;
    s.region_passes += t.region_passes;
    s.timing.decode_s += t.decode_s;
    s.timing.detect_s += t.detect_s;
    s.timing.detect_cpu_s += t.detect_cpu_s;
    s.timing.full_frame_s += t.full_frame_s;
    s.timing.roi_s += t.roi_s;
    s.timing.subject_s += t.subject_s;
    s.timing.region_s += t.region_s;
    s.timing.verify_s += t.verify_s;
    s.timing.flow_s += t.flow_s;
    std::move(t.obs.begin(), t.obs.end(), std::back_inserter(obs));
  }
  std::stable_sort(obs.begin(), obs.end(), ObservationLess);
  s.timing.wall_s = Seconds(start, Clock::now());
  if (summary != nullptr) *summary = s;
  return obs;
}

// ---------------------------------------------------------------------------------------
// Triangulation

bool TriangulationOptions::IsValid(std::string* error) const {
  if (min_cameras < 2) return Fail(error, "min_cameras must be >= 2");
  if (!(outlier_px > 0)) return Fail(error, "outlier_px must be > 0");
  if (!(outlier_factor >= 1)) return Fail(error, "outlier_factor must be >= 1");
  if (!(max_reproj_px > 0)) return Fail(error, "max_reproj_px must be > 0");
  if (!(tracked_weight > 0 && tracked_weight <= 1)) {
    return Fail(error, "tracked_weight must be in (0, 1]");
  }
  return true;
}

namespace {

// One view of a corner sample: the camera, the observed pixel and its undistorted
// normalized coordinates.
struct View {
  int camera = 0;
  Eigen::Vector2d px;
  Eigen::Vector2d xn;
  double weight = 1;  // of its residuals and DLT rows (TriangulationOptions::tracked_weight)
};

// Pixel reprojection residuals of one world point over a set of views (for TinySolver).
struct ReprojectionResiduals {
  const std::vector<Camera>* cameras = nullptr;
  const std::vector<View>* views = nullptr;
  const std::vector<int>* active = nullptr;  // indices into views

  int NumResiduals() const { return 2 * static_cast<int>(active->size()); }

  template <typename T>
  bool operator()(const T* x, T* residuals) const {
    const Eigen::Matrix<T, 3, 1> x_in_world(x[0], x[1], x[2]);
    for (size_t i = 0; i < active->size(); ++i) {
      const View& view = (*views)[(*active)[i]];
      Eigen::Matrix<T, 2, 1> px;
      if (!ProjectWorldPoint((*cameras)[view.camera], x_in_world, &px)) return false;
      residuals[2 * i] = view.weight * (px.x() - view.px.x());
      residuals[2 * i + 1] = view.weight * (px.y() - view.px.y());
    }
    return true;
  }
};

// N-view linear triangulation (DLT) on normalized coordinates: the right singular vector
// of the 2N×4 system. False for a point at infinity.
bool TriangulateDlt(const std::vector<Camera>& cameras, const std::vector<View>& views,
                    const std::vector<int>& active, Eigen::Vector3d* x) {
  Eigen::Matrix<double, Eigen::Dynamic, 4> A(2 * active.size(), 4);
  for (size_t i = 0; i < active.size(); ++i) {
    const View& v = views[active[i]];
    const Camera& cam = cameras[v.camera];
    Eigen::Matrix<double, 3, 4> P;
    P << cam.R, cam.t;
    A.row(2 * i) = v.weight * (v.xn.x() * P.row(2) - P.row(0));
    A.row(2 * i + 1) = v.weight * (v.xn.y() * P.row(2) - P.row(1));
  }
  Eigen::JacobiSVD<Eigen::Matrix<double, Eigen::Dynamic, 4>> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector4d h = svd.matrixV().col(3);
  if (std::abs(h(3)) < 1e-12 * h.head<3>().norm()) return false;
  *x = h.head<3>() / h(3);
  return x->allFinite();
}

// Pixel error of each active view; false when the point is behind one of the cameras.
bool ViewErrors(const std::vector<Camera>& cameras, const std::vector<View>& views,
                const std::vector<int>& active, const Eigen::Vector3d& x,
                std::vector<double>* errors) {
  errors->resize(active.size());
  for (size_t i = 0; i < active.size(); ++i) {
    const View& v = views[active[i]];
    Eigen::Vector2d px;
    if (!ProjectWorldPoint(cameras[v.camera], x, &px)) return false;
    (*errors)[i] = (px - v.px).norm();
  }
  return true;
}

struct PointResult {
  bool ok = false;  // kept
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  int ncams = 0;
  double rms = 0;
  double sum_sq = 0;
  int outliers = 0;
};

// DLT, then Levenberg-Marquardt on pixel reprojection error over the `active` views.
// False when the point is at infinity or behind one of the cameras.
bool SolveViews(const std::vector<Camera>& cameras, const std::vector<View>& views,
                const std::vector<int>& active, Eigen::Vector3d* x, std::vector<double>* errors) {
  if (!TriangulateDlt(cameras, views, active, x)) return false;
  if (!ViewErrors(cameras, views, active, *x, errors)) return false;
  ReprojectionResiduals residuals{&cameras, &views, &active};
  using Function = ceres::TinySolverAutoDiffFunction<ReprojectionResiduals, Eigen::Dynamic, 3>;
  Function function(residuals);
  ceres::TinySolver<Function> solver;
  solver.options.max_num_iterations = 20;
  solver.options.parameter_tolerance = 1e-10;
  Eigen::Vector3d refined = *x;
  solver.Solve(function, &refined);
  std::vector<double> refined_errors;
  if (refined.allFinite() && ViewErrors(cameras, views, active, refined, &refined_errors)) {
    *x = refined;
    *errors = std::move(refined_errors);
  }
  return true;
}

// The views (sorted indices) that agree within `tolerance_px` with the linear point of
// the pair of views that most views agree with (ties: the smaller squared error).
std::vector<int> LargestConsensus(const std::vector<Camera>& cameras,
                                  const std::vector<View>& views, double tolerance_px) {
  std::vector<int> best, inliers, pair(2);
  double best_sum_sq = std::numeric_limits<double>::infinity();
  const int n = static_cast<int>(views.size());
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      pair[0] = i;
      pair[1] = j;
      Eigen::Vector3d x;
      if (!TriangulateDlt(cameras, views, pair, &x)) continue;
      inliers.clear();
      double sum_sq = 0;
      for (int k = 0; k < n; ++k) {
        Eigen::Vector2d px;
        if (!ProjectWorldPoint(cameras[views[k].camera], x, &px)) continue;
        const double e2 = (px - views[k].px).squaredNorm();
        if (e2 <= tolerance_px * tolerance_px) {
          inliers.push_back(k);
          sum_sq += e2;
        }
      }
      if (inliers.size() > best.size() || (inliers.size() == best.size() && sum_sq < best_sum_sq)) {
        best = inliers;
        best_sum_sq = sum_sq;
      }
    }
  }
  return best;
}

double Median(std::vector<double> v) {
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  double median = v[mid];
  if (v.size() % 2 == 0) median = 0.5 * (median + *std::max_element(v.begin(), v.begin() + mid));
  return median;
}

double SumSquares(const std::vector<double>& v) {
  double s = 0;
  for (double e : v) s += e * e;
  return s;
}

// Triangulates one corner sample. While a view's error exceeds outlier_px and more than
// min_cameras views remain, the view whose removal leaves the best fit (each left out in
// turn, the point solved from the others) is set aside. Then every view set aside whose
// error against the point solved without it is at most max(outlier_px, outlier_factor ·
// median of the kept views' errors) is taken back, and the point solved again. Judging a
// view against a point it did not pull on matters: with few cameras a gross outlier
// drags the joint solution until its own residual looks ordinary, and two outliers
// inflate the median of a joint solution.
PointResult SolvePoint(const std::vector<Camera>& cameras, const std::vector<View>& views,
                       const TriangulationOptions& options) {
  PointResult r;
  std::vector<int> active(views.size());
  for (size_t i = 0; i < views.size(); ++i) active[i] = static_cast<int>(i);
  Eigen::Vector3d x;
  std::vector<double> errors;
  // `solved`: x and errors hold a solution of the active views (none when the point came
  // out at infinity or behind a camera; then a view is set aside all the same).
  bool solved = SolveViews(cameras, views, active, &x, &errors);
  std::vector<int> set_aside, rest;
  if (static_cast<int>(active.size()) > options.min_cameras &&
      (!solved || *std::max_element(errors.begin(), errors.end()) > options.outlier_px)) {
    // Start from the largest consensus: the views within outlier_px of the point that some
    // pair of views gives (several outliers can outvote a joint solution otherwise).
    std::vector<int> consensus = LargestConsensus(cameras, views, options.outlier_px);
    if (static_cast<int>(consensus.size()) >= options.min_cameras &&
        consensus.size() < active.size()) {
      Eigen::Vector3d y;
      std::vector<double> e;
      if (SolveViews(cameras, views, consensus, &y, &e)) {
        for (int v : active) {
          if (!std::binary_search(consensus.begin(), consensus.end(), v)) set_aside.push_back(v);
        }
        active = consensus;
        x = y;
        errors = std::move(e);
        solved = true;
      }
    }
  }
  while (static_cast<int>(active.size()) > options.min_cameras &&
         (!solved || *std::max_element(errors.begin(), errors.end()) > options.outlier_px)) {
    int best = -1;
    double best_sum_sq = std::numeric_limits<double>::infinity();
    Eigen::Vector3d best_x;
    std::vector<double> best_errors;
    for (size_t leave = 0; leave < active.size(); ++leave) {
      rest = active;
      rest.erase(rest.begin() + leave);
      Eigen::Vector3d y;
      std::vector<double> e;
      if (!SolveViews(cameras, views, rest, &y, &e)) continue;
      const double sum_sq = SumSquares(e);
      if (sum_sq < best_sum_sq) {
        best_sum_sq = sum_sq;
        best = static_cast<int>(leave);
        best_x = y;
        best_errors = std::move(e);
      }
    }
    if (best < 0) break;
    set_aside.push_back(active[best]);
    active.erase(active.begin() + best);
    x = best_x;
    errors = std::move(best_errors);
    solved = true;
  }
  if (!solved) return r;
  if (!set_aside.empty()) {
    const double threshold = std::max(options.outlier_px, options.outlier_factor * Median(errors));
    std::vector<int> back = active;
    for (int v : set_aside) {
      Eigen::Vector2d px;
      if (ProjectWorldPoint(cameras[views[v].camera], x, &px) &&
          (px - views[v].px).norm() <= threshold) {
        back.push_back(v);
      }
    }
    if (back.size() > active.size()) {
      std::sort(back.begin(), back.end());
      Eigen::Vector3d y;
      std::vector<double> e;
      if (SolveViews(cameras, views, back, &y, &e) &&
          SumSquares(e) / e.size() <= threshold * threshold) {
        active = back;
        x = y;
        errors = std::move(e);
      }
    }
  }
  r.outliers = static_cast<int>(views.size() - active.size());
  r.x = x;
  r.ncams = static_cast<int>(active.size());
  r.sum_sq = SumSquares(errors);
  r.rms = std::sqrt(r.sum_sq / active.size());
  r.ok = r.rms <= options.max_reproj_px;
  return r;
}
}  // namespace

std::vector<Marker3d> Triangulate(const Rig& rig, const std::vector<Observation2d>& obs,
                                  const TriangulationOptions& options,
                                  TriangulationSummary* summary) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("triangulation options: " + error);
  const auto start = Clock::now();

  // Corner observations (0-3) with finite pixels, keyed by (frame, tag, corner, camera);
  // for a camera seen twice, `detected` wins over `tracked`, then the larger margin.
  struct Entry {
    int frame, tag, corner, camera, rank;
    double margin;
    size_t index;
  };
  std::map<std::string, int> camera_index;
  for (size_t i = 0; i < rig.cameras.size(); ++i) camera_index[rig.cameras[i].name] = i;
  std::vector<Entry> entries;
  entries.reserve(obs.size());
  for (size_t i = 0; i < obs.size(); ++i) {
    const Observation2d& o = obs[i];
    if (o.corner < 0 || o.corner > 3 || !std::isfinite(o.u) || !std::isfinite(o.v)) continue;
    if (!options.use_tracked && o.source != "detected") continue;
    auto it = camera_index.find(o.camera);
    if (it == camera_index.end()) {
      throw Error("triangulate: camera '" + o.camera + "' of the 2D tracks is not in the rig");
    }
    entries.push_back(
        {o.frame, o.tag, o.corner, it->second, o.source == "detected" ? 0 : 1, o.margin, i});
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    return std::tie(a.frame, a.tag, a.corner, a.camera, a.rank, b.margin, a.index) <
           std::tie(b.frame, b.tag, b.corner, b.camera, b.rank, a.margin, b.index);
  });
  entries.erase(std::unique(entries.begin(), entries.end(),
                            [](const Entry& a, const Entry& b) {
                              return a.frame == b.frame && a.tag == b.tag && a.corner == b.corner &&
                                     a.camera == b.camera;
                            }),
                entries.end());

  // Undistort per camera in one batch each.
  std::vector<View> all(entries.size());
  {
    std::vector<std::vector<size_t>> by_camera(rig.cameras.size());
    for (size_t i = 0; i < entries.size(); ++i) by_camera[entries[i].camera].push_back(i);
    for (size_t c = 0; c < rig.cameras.size(); ++c) {
      std::vector<Eigen::Vector2d> px(by_camera[c].size());
      for (size_t j = 0; j < px.size(); ++j) {
        const Observation2d& o = obs[entries[by_camera[c][j]].index];
        px[j] = Eigen::Vector2d(o.u, o.v);
      }
      const std::vector<Eigen::Vector2d> xn = rig.cameras[c].PixelsToNormalized(px);
      for (size_t j = 0; j < px.size(); ++j) {
        const Entry& e = entries[by_camera[c][j]];
        all[by_camera[c][j]] = {static_cast<int>(c), px[j], xn[j],
                                e.rank == 0 ? 1.0 : options.tracked_weight};
      }
    }
  }

  // Groups: runs of one (frame, tag, corner) with at least min_cameras cameras.
  std::vector<std::pair<size_t, size_t>> groups;
  long single_view = 0;
  for (size_t b = 0; b < entries.size();) {
    size_t e = b + 1;
    while (e < entries.size() && entries[e].frame == entries[b].frame &&
           entries[e].tag == entries[b].tag && entries[e].corner == entries[b].corner) {
      ++e;
    }
    if (static_cast<int>(e - b) >= options.min_cameras) groups.emplace_back(b, e);
    if (e - b == 1) ++single_view;
    b = e;
  }

  // Solve the groups in parallel; results land in their group's slot, so the output
  // order does not depend on the threads.
  std::vector<PointResult> results(groups.size());
  constexpr size_t kBlock = 256;
  std::atomic<size_t> next_block{0};
  auto worker = [&]() {
    std::vector<View> views;
    for (size_t block = next_block++; block * kBlock < groups.size(); block = next_block++) {
      const size_t end = std::min(groups.size(), (block + 1) * kBlock);
      for (size_t g = block * kBlock; g < end; ++g) {
        views.assign(all.begin() + groups[g].first, all.begin() + groups[g].second);
        results[g] = SolvePoint(rig.cameras, views, options);
      }
    }
  };
  const int workers = WorkerCount(static_cast<long>(groups.size()), 2 * kBlock);
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();

  TriangulationSummary s;
  s.single_view = single_view;
  std::vector<Marker3d> markers;
  markers.reserve(groups.size());
  double sum_sq = 0;
  long n_obs = 0;
  for (size_t g = 0; g < groups.size(); ++g) {
    const PointResult& r = results[g];
    s.outlier_views += r.outliers;
    if (!r.ok) {
      ++s.dropped;
      continue;
    }
    const Entry& e = entries[groups[g].first];
    Marker3d m;
    m.frame = e.frame;
    m.tag = e.tag;
    m.corner = e.corner;
    m.x = r.x;
    m.ncams = r.ncams;
    m.reproj_px = r.rms;
    markers.push_back(m);
    sum_sq += r.sum_sq;
    n_obs += r.ncams;
  }
  s.points = static_cast<long>(markers.size());
  s.reprojection_rms_px = n_obs > 0 ? std::sqrt(sum_sq / n_obs) : 0.0;
  s.seconds = Seconds(start, Clock::now());
  if (summary != nullptr) *summary = s;
  return markers;
}

// ---------------------------------------------------------------------------------------
// markers3d.csv and markers.trc

namespace {

bool MarkerLess(const Marker3d& a, const Marker3d& b) {
  return std::tie(a.frame, a.tag, a.corner) < std::tie(b.frame, b.tag, b.corner);
}

}  // namespace

void WriteMarkers3dCsv(const fs::path& path, const std::vector<Marker3d>& markers) {
  std::vector<Marker3d> rows = markers;
  std::stable_sort(rows.begin(), rows.end(), MarkerLess);
  std::string out = "frame,tag,corner,x,y,z,ncams,reproj_px,filled\n";
  out.reserve(out.size() + rows.size() * 72);
  for (const Marker3d& m : rows) {
    out += std::to_string(m.frame) + ',' + std::to_string(m.tag) + ',' + std::to_string(m.corner) +
           ',' + FormatDouble(m.x.x(), 10) + ',' + FormatDouble(m.x.y(), 10) + ',' +
           FormatDouble(m.x.z(), 10) + ',' + std::to_string(m.ncams) + ',' +
           FormatDouble(m.reproj_px, 6) + ',' + (m.filled ? "1" : "0") + '\n';
  }
  WriteFileAtomic(path, out);
}

std::vector<Marker3d> ReadMarkers3dCsv(const fs::path& path) {
  const CsvTable table = ReadCsvFile(path);
  const int c_frame = table.Column("frame", path), c_tag = table.Column("tag", path),
            c_corner = table.Column("corner", path), c_x = table.Column("x", path),
            c_y = table.Column("y", path), c_z = table.Column("z", path),
            c_ncams = table.Column("ncams", path), c_reproj = table.Column("reproj_px", path),
            c_filled = table.Column("filled", path);
  std::vector<Marker3d> markers;
  markers.reserve(table.rows.size());
  for (size_t r = 0; r < table.rows.size(); ++r) {
    const auto& row = table.rows[r];
    Marker3d m;
    m.frame = ParseInt(row[c_frame], path);
    m.tag = ParseInt(row[c_tag], path);
    m.corner = ParseInt(row[c_corner], path);
    m.x = Eigen::Vector3d(ParseDouble(row[c_x], path), ParseDouble(row[c_y], path),
                          ParseDouble(row[c_z], path));
    m.ncams = ParseInt(row[c_ncams], path);
    m.reproj_px = ParseDouble(row[c_reproj], path);
    const int filled = ParseInt(row[c_filled], path);
    if (filled != 0 && filled != 1) {
      throw Error(path, "row " + std::to_string(r + 2) + ": filled must be 0 or 1");
    }
    m.filled = filled == 1;
    markers.push_back(m);
  }
  return markers;
}

void WriteTrc(const fs::path& path, const std::vector<Marker3d>& markers, double fps,
              int num_frames) {
  if (!(fps > 0)) throw Error(path, "TRC needs a positive frame rate");
  // Marker columns: every (tag, corner) that occurs, in order.
  std::map<std::pair<int, int>, int> column;
  int max_frame = -1;
  for (const Marker3d& m : markers) {
    column.emplace(std::make_pair(m.tag, m.corner), 0);
    max_frame = std::max(max_frame, m.frame);
  }
  int next = 0;
  for (auto& [key, c] : column) c = next++;
  const int frames = std::max(num_frames, max_frame + 1);
  const int n = static_cast<int>(column.size());
  std::vector<double> cells(static_cast<size_t>(frames) * n * 3,
                            std::numeric_limits<double>::quiet_NaN());
  for (const Marker3d& m : markers) {
    if (m.frame < 0) continue;
    const size_t at = (static_cast<size_t>(m.frame) * n + column[{m.tag, m.corner}]) * 3;
    for (int a = 0; a < 3; ++a) cells[at + a] = m.x[a] * 1000.0;  // metres to millimetres
  }
  const std::string rate = FormatDouble(fps, 10);
  std::ostringstream out;
  out << "PathFileType\t4\t(X/Y/Z)\t" << path.filename().string() << "\n";
  out << "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
         "\tOrigNumFrames\n";
  out << rate << '\t' << rate << '\t' << frames << '\t' << n << "\tmm\t" << rate << "\t1\t"
      << frames << "\n";
  out << "Frame#\tTime";
  for (const auto& [key, c] : column) out << "\ttag" << key.first << "_c" << key.second << "\t\t";
  out << "\n\t";
  for (int i = 1; i <= n; ++i) out << "\tX" << i << "\tY" << i << "\tZ" << i;
  out << "\n\n";
  // Frame# counts from 1 as OpenSim's files do; Time is frame / fps with frames from 0.
  for (int f = 0; f < frames; ++f) {
    out << (f + 1) << '\t' << FormatDouble(f / fps, 10);
    for (int i = 0; i < n * 3; ++i) {
      const double v = cells[(static_cast<size_t>(f) * n) * 3 + i];
      out << '\t';
      if (std::isfinite(v)) out << FormatDouble(v, 10);
    }
    out << '\n';
  }
  WriteFileAtomic(path, out.str());
}

}  // namespace muybridge::tracking
