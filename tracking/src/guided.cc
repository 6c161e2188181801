// Multi-view guided detection: triangulate what some cameras found, project it into the
// others, and read the tag's known code there.
#include "muybridge/tracking/guided.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <opencv2/imgproc.hpp>
#include <set>
#include <thread>
#include <tuple>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "track_internal.h"

namespace muybridge::tracking {
namespace {

using Clock = std::chrono::steady_clock;
using Quad = std::array<cv::Point2d, 4>;
using Corners3d = std::array<Eigen::Vector3d, 4>;

double Seconds(Clock::time_point a) {
  return std::chrono::duration<double>(Clock::now() - a).count();
}

bool Fail(std::string* error, const std::string& m) {
  if (error != nullptr) *error = m;
  return false;
}

// One view to look for: in video frame `video_frame` of a camera, tag `tag` near `starts`
// (tried in order).
struct Request {
  int video_frame = 0;
  int frame = 0;  // reference clock
  int tag = 0;
  std::vector<Quad> starts;
};

struct CameraWork {
  std::vector<Request> requests;  // sorted by video frame
  std::vector<Observation2d> found_rows;
  std::set<std::pair<int, int>> found;  // (frame, tag)
  double decode_s = 0, search_s = 0, search_cpu_s = 0;
};

// The tag's corners projected into `cam`, when it is seen as GuidedOptions asks.
bool ProjectTag(const Camera& cam, const Corners3d& x, const GuidedOptions& o, Quad* q) {
  const Eigen::Vector3d centre = 0.25 * (x[0] + x[1] + x[2] + x[3]);
  const Eigen::Vector3d normal = (x[1] - x[0]).cross(x[3] - x[0]);
  const Eigen::Vector3d to_camera = cam.center_in_world() - centre;
  const double cos_angle = normal.dot(to_camera) / (normal.norm() * to_camera.norm() + 1e-300);
  if (!(cos_angle >= std::cos(o.max_view_angle_deg * M_PI / 180))) return false;
  for (int k = 0; k < 4; ++k) {
    Eigen::Vector2d px;
    if (!cam.Project(x[k], &px)) return false;
    if (!(px.x() >= o.border_px && px.y() >= o.border_px && px.x() <= cam.width - 1 - o.border_px &&
          px.y() <= cam.height - 1 - o.border_px)) {
      return false;
    }
    (*q)[k] = cv::Point2d(px.x(), px.y());
  }
  for (int k = 0; k < 4; ++k) {
    if (!(cv::norm((*q)[(k + 1) % 4] - (*q)[k]) >= o.min_edge_px)) return false;
  }
  return true;
}

bool ObservationLess(const Observation2d& a, const Observation2d& b) {
  return std::tie(a.frame, a.camera, a.tag, a.corner) <
         std::tie(b.frame, b.camera, b.tag, b.corner);
}

// Looks for one camera's requests in its video.
void SearchCamera(const std::filesystem::path& video_dir, const std::string& camera,
                  const TrackOptions& track, const GuidedOptions& o, const std::atomic<bool>& stop,
                  CameraWork* work) {
  if (work->requests.empty()) return;
  FrameSource source(video_dir, camera);
  const int black_cells = TagBlackCells(track.detector.family);
  std::map<int, cv::Mat> tag_images;
  cv::Mat grey, linear;
  int index = -1;
  for (const Request& r : work->requests) {
    if (stop) return;
    auto t0 = Clock::now();
    if (index < r.video_frame) {
      if (!source.ReadAt(r.video_frame, &grey)) break;  // the video is shorter than the tracks say
      index = r.video_frame;
    }
    work->decode_s += Seconds(t0);
    if (index != r.video_frame) break;  // requests come in frame order
    t0 = Clock::now();
    const double c0 = internal::ThreadCpuSeconds();
    auto image = tag_images.find(r.tag);
    if (image == tag_images.end()) {
      image = tag_images.emplace(r.tag, TagImage(track.detector.family, r.tag)).first;
    }
    for (const Quad& start : r.starts) {
      double x0 = start[0].x, x1 = x0, y0 = start[0].y, y1 = y0;
      for (const cv::Point2d& p : start) {
        x0 = std::min(x0, p.x);
        x1 = std::max(x1, p.x);
        y0 = std::min(y0, p.y);
        y1 = std::max(y1, p.y);
      }
      const double grow = 0.25 * std::max(x1 - x0, y1 - y0) + o.search_px + 4;
      const cv::Rect rect = cv::Rect(cv::Point(static_cast<int>(std::floor(x0 - grow)),
                                               static_cast<int>(std::floor(y0 - grow))),
                                     cv::Point(static_cast<int>(std::ceil(x1 + grow)) + 1,
                                               static_cast<int>(std::ceil(y1 + grow)) + 1)) &
                            cv::Rect(0, 0, grey.cols, grey.rows);
      if (rect.width < 8 || rect.height < 8) continue;
      if (track.detector.linearize_srgb) {
        SrgbToLinear(grey(rect), &linear);
      } else {
        linear = grey(rect);
      }
      TagDetection d;
      d.id = r.tag;
      const cv::Point2d offset(rect.x, rect.y);
      for (int k = 0; k < 4; ++k) d.corners[k] = start[k] - offset;
      if (!FitKnownTag(linear, image->second, black_cells, &d.corners, &d.decision_margin,
                       o.max_errors, o.min_contrast, o.search_px)) {
        continue;
      }
      for (cv::Point2d& p : d.corners) p += offset;
      d.center = QuadCenter(d.corners);
      if (track.filter.enabled && !RejectReason(d, grey.size(), track.filter).empty()) continue;
      internal::AppendTagRows(r.frame, camera, r.tag, d.corners, d.center, "detected",
                              d.decision_margin, &work->found_rows);
      work->found.emplace(r.frame, r.tag);
      break;
    }
    work->search_s += Seconds(t0);
    work->search_cpu_s += internal::ThreadCpuSeconds() - c0;
  }
}

}  // namespace

bool GuidedOptions::IsValid(std::string* error) const {
  if (!(min_edge_px > 0)) return Fail(error, "guided.min_edge_px must be > 0");
  if (!(max_view_angle_deg > 0 && max_view_angle_deg < 90))
    return Fail(error, "guided.max_view_angle_deg must be in (0, 90)");
  if (!(border_px >= 0)) return Fail(error, "guided.border_px must be >= 0");
  if (max_interpolate_frames < 0 || max_interpolate_frames_2d < 0)
    return Fail(error, "guided interpolation frames must be >= 0");
  if (!(search_px > 0)) return Fail(error, "guided.search_px must be > 0");
  if (max_errors < 0 || max_errors > 8) return Fail(error, "guided.max_errors must be 0..8");
  if (!(min_contrast >= 0)) return Fail(error, "guided.min_contrast must be >= 0");
  if (rounds < 0) return Fail(error, "guided.rounds must be >= 0");
  if (chase_frames < 0) return Fail(error, "guided.chase_frames must be >= 0");
  if (!(chase_search_px > 0)) return Fail(error, "guided.chase_search_px must be > 0");
  if (!(chase_crop_grow >= 0)) return Fail(error, "guided.chase_crop_grow must be >= 0");
  if (!(chase_scale >= 1 && chase_scale <= 4))
    return Fail(error, "guided.chase_scale must be 1..4");
  if (!(chase_max_offset > 0)) return Fail(error, "guided.chase_max_offset must be > 0");
  if (!(chase_border_px >= 0)) return Fail(error, "guided.chase_border_px must be >= 0");
  return true;
}

std::vector<PredictedView> ProjectPredictedTags(const Rig& rig,
                                                const std::vector<std::string>& cameras,
                                                const PredictedTags& tags,
                                                const GuidedOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("projecting predicted tags: " + error);
  std::vector<PredictedView> views;
  for (const std::string& name : cameras) {
    const int i = rig.Find(name);
    if (i < 0) throw Error("projecting predicted tags: camera '" + name + "' is not in the rig");
    for (const auto& [key, corners] : tags) {
      PredictedView v;
      if (!ProjectTag(rig.cameras[i], corners, options, &v.corners)) continue;
      v.frame = key.first;
      v.camera = name;
      v.tag = key.second;
      views.push_back(v);
    }
  }
  return views;
}

std::vector<Observation2d> GuidedDetect(const Rig& rig, const std::filesystem::path& video_dir,
                                        const std::vector<std::string>& cameras,
                                        const std::vector<Observation2d>& obs_in,
                                        const std::map<std::string, int>& offsets,
                                        const TrackOptions& track, const GuidedOptions& options,
                                        GuidedSummary* summary) {
  const auto start = Clock::now();
  std::string error;
  if (!options.IsValid(&error)) throw Error("guided detection options: " + error);
  if (!track.IsValid(&error)) throw Error("guided detection: " + error);
  GuidedSummary s;
  // Views missed next to detections of the same camera first: what they find seeds the
  // triangulation of the rounds.
  std::vector<Observation2d> obs =
      ChaseMissingViews(video_dir, cameras, obs_in, offsets, track, options, &s);
  s.found += s.chase_found;
  s.search_cpu_s += s.chase_cpu_s;  // the chase's search counts as guided search CPU
  std::vector<int> camera_index;
  for (const std::string& c : cameras) {
    const int i = rig.Find(c);
    if (i < 0) throw Error("guided detection: camera '" + c + "' is not in the rig");
    camera_index.push_back(i);
  }
  // Views tried and not found, with where they were predicted (tried again only from a
  // prediction that moved by more than half a pixel).
  std::map<std::tuple<std::string, int, int>, Quad> tried;
  for (int round = 0; round < options.rounds; ++round) {
    auto t0 = Clock::now();
    const double c0 = internal::ThreadCpuSeconds();
    TriangulationSummary tri_summary;
    const std::vector<Marker3d> markers =
        Triangulate(rig, obs, TriangulationOptions{}, &tri_summary);
    std::map<std::pair<int, int>, Corners3d> tags3d;  // (frame, tag)
    std::map<std::pair<int, int>, int> count;
    for (const Marker3d& m : markers) {
      tags3d[{m.frame, m.tag}][m.corner] = m.x;
      ++count[{m.frame, m.tag}];
    }
    std::map<int, std::vector<int>> frames_of_tag;  // frames with all four corners, ascending
    for (const auto& [key, n] : count) {
      if (n == 4) frames_of_tag[key.second].push_back(key.first);
    }
    // Views already detected; tracked-only views' corners (a second start).
    std::set<std::tuple<std::string, int, int>> detected;
    std::map<std::tuple<std::string, int, int>, Quad> tracked;
    int last_frame = -1;
    for (const Observation2d& o : obs) {
      last_frame = std::max(last_frame, o.frame);
      if (o.source == "detected") {
        detected.emplace(o.camera, o.frame, o.tag);
      } else if (o.corner >= 0 && o.corner < 4) {
        tracked[{o.camera, o.frame, o.tag}][o.corner] = cv::Point2d(o.u, o.v);
      }
    }
    // Detected corners per (camera, tag): frame -> quad (for 2D interpolation).
    std::map<std::pair<std::string, int>, std::map<int, Quad>> detected2d;
    for (const Observation2d& o : obs) {
      if (o.source == "detected" && o.corner >= 0 && o.corner < 4)
        detected2d[{o.camera, o.tag}][o.frame][o.corner] = cv::Point2d(o.u, o.v);
    }
    std::vector<CameraWork> work(cameras.size());
    long round_requests = 0;
    for (size_t c = 0; c < cameras.size(); ++c) {
      const Camera& cam = rig.cameras[camera_index[c]];
      const int offset = offsets.count(cameras[c]) ? offsets.at(cameras[c]) : 0;
      // Every tag with 3D corners somewhere or detections in this camera.
      std::set<int> tags;
      for (const auto& [tag, frames] : frames_of_tag) tags.insert(tag);
      for (const auto& [key, frames] : detected2d) {
        if (key.first == cameras[c]) tags.insert(key.second);
      }
      for (int tag : tags) {
        if (!track.accept_ids.empty() && track.accept_ids.count(tag) == 0) continue;
        static const std::vector<int> kNone;
        auto ft = frames_of_tag.find(tag);
        const std::vector<int>& frames = ft == frames_of_tag.end() ? kNone : ft->second;
        auto d2 = detected2d.find({cameras[c], tag});
        for (int f = 0; f <= last_frame; ++f) {
          const auto key = std::make_tuple(cameras[c], f, tag);
          if (detected.count(key) > 0) continue;
          Request r;
          // From 3D: the tag's corners at f, triangulated there, else interpolated.
          Corners3d x;
          bool have3d = false;
          auto hit = std::lower_bound(frames.begin(), frames.end(), f);
          if (hit != frames.end() && *hit == f) {
            x = tags3d.at({f, tag});
            have3d = true;
          } else if (hit != frames.end() && hit != frames.begin()) {
            const int f1 = *hit, f0 = *(hit - 1);
            if (f1 - f <= options.max_interpolate_frames &&
                f - f0 <= options.max_interpolate_frames) {
              const double w = static_cast<double>(f - f0) / (f1 - f0);
              const Corners3d& a = tags3d.at({f0, tag});
              const Corners3d& b = tags3d.at({f1, tag});
              for (int k = 0; k < 4; ++k) x[k] = (1 - w) * a[k] + w * b[k];
              have3d = true;
            }
          }
          Quad q;
          if (have3d && ProjectTag(cam, x, options, &q)) r.starts.push_back(q);
          // From 2D: this camera's detections before and after, interpolated.
          if (d2 != detected2d.end() && options.max_interpolate_frames_2d > 0) {
            const std::map<int, Quad>& seen = d2->second;
            auto after = seen.upper_bound(f);
            if (after != seen.end() && after != seen.begin()) {
              auto before = std::prev(after);
              const int f0 = before->first, f1 = after->first;
              if (f1 - f <= options.max_interpolate_frames_2d &&
                  f - f0 <= options.max_interpolate_frames_2d) {
                const double w = static_cast<double>(f - f0) / (f1 - f0);
                for (int k = 0; k < 4; ++k)
                  q[k] = (1 - w) * before->second[k] + w * after->second[k];
                r.starts.push_back(q);
              }
            }
          }
          if (r.starts.empty()) continue;
          auto before = tried.find(key);
          if (before != tried.end()) {
            double moved = 0;
            for (int k = 0; k < 4; ++k)
              moved = std::max(moved, cv::norm(r.starts[0][k] - before->second[k]));
            if (moved <= 0.5) continue;
          }
          auto t = tracked.find(key);
          if (t != tracked.end()) r.starts.push_back(t->second);
          r.frame = f;
          r.video_frame = f - offset;
          r.tag = tag;
          if (r.video_frame < 0) continue;
          work[c].requests.push_back(r);
        }
      }
      std::stable_sort(
          work[c].requests.begin(), work[c].requests.end(),
          [](const Request& a, const Request& b) { return a.video_frame < b.video_frame; });
      round_requests += work[c].requests.size();
    }
    s.requests += round_requests;
    s.search_s += Seconds(t0);
    s.search_cpu_s += internal::ThreadCpuSeconds() - c0;
    if (round_requests == 0) break;

    internal::ForEachCamera(video_dir, cameras, track.threads,
                            [&](int i, const std::atomic<bool>& stop) {
                              SearchCamera(video_dir, cameras[i], track, options, stop, &work[i]);
                            });

    // Merge: the views found replace their tracked rows.
    long found_this_round = 0;
    std::set<std::tuple<std::string, int, int>> found;
    for (size_t c = 0; c < cameras.size(); ++c) {
      s.decode_s += work[c].decode_s;
      s.search_s += work[c].search_s;
      s.search_cpu_s += work[c].search_cpu_s;
      for (const Request& r : work[c].requests) {
        if (work[c].found.count({r.frame, r.tag}) == 0)
          tried[{cameras[c], r.frame, r.tag}] = r.starts[0];
      }
      for (const auto& [f, tag] : work[c].found) found.emplace(cameras[c], f, tag);
      found_this_round += work[c].found.size();
    }
    for (const auto& key : found) s.replaced_tracked += tracked.count(key);
    obs.erase(std::remove_if(
                  obs.begin(), obs.end(),
                  [&](const Observation2d& o) {
                    return o.source != "detected" && found.count({o.camera, o.frame, o.tag}) > 0;
                  }),
              obs.end());
    for (CameraWork& w : work) obs.insert(obs.end(), w.found_rows.begin(), w.found_rows.end());
    std::stable_sort(obs.begin(), obs.end(), ObservationLess);
    s.found += found_this_round;
    if (found_this_round == 0) break;
  }
  s.wall_s = Seconds(start);
  if (summary != nullptr) *summary = s;
  return obs;
}

}  // namespace muybridge::tracking
