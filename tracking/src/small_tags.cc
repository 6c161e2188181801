// Chasing missed views of small tags: a tag that its camera detected in the frames around a
// view, but not in it, is looked for at its predicted corners (FitKnownTag), then by the
// detector in a tight crop around them, scaled up.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <deque>
#include <exception>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <set>
#include <thread>
#include <tuple>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/tracking/guided.h"
#include "track_internal.h"

namespace muybridge::tracking {
namespace {

using Quad = std::array<cv::Point2d, 4>;
using TagQuads = std::map<int, std::map<int, Quad>>;  // tag -> reference frame -> corners

double ShortestEdge(const Quad& q) {
  double e = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 4; ++k) e = std::min(e, cv::norm(q[(k + 1) % 4] - q[k]));
  return e;
}

cv::Rect2d Box(const Quad& q) {
  double x0 = q[0].x, x1 = x0, y0 = q[0].y, y1 = y0;
  for (const cv::Point2d& p : q) {
    x0 = std::min(x0, p.x);
    x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y);
    y1 = std::max(y1, p.y);
  }
  return cv::Rect2d(x0, y0, x1 - x0, y1 - y0);
}

// The box grown by `grow` px on each side, in whole pixels, clipped to the image.
cv::Rect GrownRect(const Quad& q, double grow, const cv::Size& size) {
  const cv::Rect2d b = Box(q);
  return cv::Rect(cv::Point(static_cast<int>(std::floor(b.x - grow)),
                            static_cast<int>(std::floor(b.y - grow))),
                  cv::Point(static_cast<int>(std::ceil(b.br().x + grow)) + 1,
                            static_cast<int>(std::ceil(b.br().y + grow)) + 1)) &
         cv::Rect(0, 0, size.width, size.height);
}

// Where a tag is expected at `frame` from its detections in `seen`: the nearest one on the
// side `dir` (-1: before, +1: after) within max_frames, moved at the velocity between it
// and the next one further out (within max_frames of it).
bool Predict(const std::map<int, Quad>& seen, int frame, int dir, int max_frames, Quad* q,
             int* from) {
  const Quad* a = nullptr;
  const Quad* b = nullptr;
  int fa = 0, fb = 0;
  if (dir < 0) {
    auto it = seen.lower_bound(frame);
    if (it == seen.begin()) return false;
    --it;
    fa = it->first;
    a = &it->second;
    if (it != seen.begin()) {
      --it;
      fb = it->first;
      b = &it->second;
    }
  } else {
    auto it = seen.upper_bound(frame);
    if (it == seen.end()) return false;
    fa = it->first;
    a = &it->second;
    if (++it != seen.end()) {
      fb = it->first;
      b = &it->second;
    }
  }
  if (std::abs(frame - fa) > max_frames) return false;
  *q = *a;
  *from = fa;
  if (b != nullptr && std::abs(fa - fb) <= max_frames) {
    const double t = static_cast<double>(frame - fa) / (fa - fb);
    for (int k = 0; k < 4; ++k) (*q)[k] += t * ((*a)[k] - (*b)[k]);
  }
  return true;
}

struct ChaseWork {
  std::vector<Observation2d> rows;
  std::set<std::pair<int, int>> found;  // (reference frame, tag)
  long requests = 0, near_border = 0;
  double cpu_s = 0;
};

struct Kept {
  int frame = 0;  // reference clock
  cv::Mat grey;
};

class Chaser {
 public:
  Chaser(const std::string& camera, const TrackOptions& track, const GuidedOptions& o,
         ChaseWork* work)
      : camera_(camera),
        track_(track),
        o_(o),
        work_(work),
        detector_(track.detector),
        black_cells_(TagBlackCells(track.detector.family)) {
    loose_ = track.filter;
    loose_.border_px = o.chase_border_px;
    loose_.white_border = 0;
  }

  // Looks for `tag` in `grey` near `predicted`; `flow_from` (optional) is an image in which
  // the tag was detected at `flow_quad`, followed into `grey` first. `detect`: where its code
  // does not read there, the detector in a tight crop too.
  bool Search(const cv::Mat& grey, int tag, const Quad& predicted, const cv::Mat* flow_from,
              const Quad* flow_quad, bool detect, TagDetection* d, bool* near_border);

  TagQuads seen;  // detected quads of this camera, found ones added

 private:
  bool Read(const cv::Mat& grey, int tag, const Quad& start, TagDetection* d, bool* near_border);
  bool Detect(const cv::Mat& grey, int tag, const Quad& start, TagDetection* d, bool* near_border);
  bool Flow(const cv::Mat& from, const cv::Mat& to, const Quad& quad, const Quad& predicted,
            Quad* flowed) const;

  const std::string& camera_;
  const TrackOptions& track_;
  const GuidedOptions& o_;
  ChaseWork* work_;
  AprilTagDetector detector_;
  const int black_cells_;
  DetectionFilter loose_;
  std::map<int, cv::Mat> tag_images_;
};

bool Chaser::Flow(const cv::Mat& from, const cv::Mat& to, const Quad& quad, const Quad& predicted,
                  Quad* flowed) const {
  constexpr int kWindow = 21, kLevels = 3;
  const double reach = (kWindow / 2 + 2) * std::pow(2.0, kLevels);
  const cv::Rect2d box = Box(quad) | Box(predicted);
  const cv::Rect region = cv::Rect(cv::Point(static_cast<int>(std::floor(box.x - reach)),
                                             static_cast<int>(std::floor(box.y - reach))),
                                   cv::Point(static_cast<int>(std::ceil(box.br().x + reach)),
                                             static_cast<int>(std::ceil(box.br().y + reach)))) &
                          cv::Rect(0, 0, to.cols, to.rows);
  if (region.width < kWindow || region.height < kWindow) return false;
  const cv::Point2f offset(region.x, region.y);
  std::vector<cv::Point2f> a, b, back;
  for (int k = 0; k < 4; ++k) {
    a.push_back(cv::Point2f(quad[k]) - offset);
    b.push_back(cv::Point2f(predicted[k]) - offset);
  }
  back = a;
  std::vector<uchar> status, back_status;
  std::vector<float> err;
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  cv::calcOpticalFlowPyrLK(from(region), to(region), a, b, status, err, cv::Size(kWindow, kWindow),
                           kLevels, criteria, cv::OPTFLOW_USE_INITIAL_FLOW);
  cv::calcOpticalFlowPyrLK(to(region), from(region), b, back, back_status, err,
                           cv::Size(kWindow, kWindow), kLevels, criteria,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  for (int k = 0; k < 4; ++k) {
    if (!status[k] || !back_status[k] || cv::norm(back[k] - a[k]) > 2.0) return false;
    (*flowed)[k] = cv::Point2d(b[k] + offset);
  }
  return true;
}

bool Chaser::Read(const cv::Mat& grey, int tag, const Quad& start, TagDetection* d,
                  bool* near_border) {
  auto image = tag_images_.find(tag);
  if (image == tag_images_.end()) {
    image = tag_images_.emplace(tag, TagImage(track_.detector.family, tag)).first;
  }
  const cv::Rect2d b = Box(start);
  const cv::Rect rect =
      GrownRect(start, 0.25 * std::max(b.width, b.height) + o_.chase_search_px + 4, grey.size());
  if (rect.width < 8 || rect.height < 8) return false;
  cv::Mat linear;
  if (track_.detector.linearize_srgb) {
    SrgbToLinear(grey(rect), &linear);
  } else {
    linear = grey(rect);
  }
  const cv::Point2d offset(rect.x, rect.y);
  d->id = tag;
  for (int k = 0; k < 4; ++k) d->corners[k] = start[k] - offset;
  if (!FitKnownTag(linear, image->second, black_cells_, &d->corners, &d->decision_margin,
                   o_.max_errors, o_.min_contrast, o_.chase_search_px)) {
    return false;
  }
  for (cv::Point2d& p : d->corners) p += offset;
  d->center = QuadCenter(d->corners);
  if (!track_.filter.enabled || RejectReason(*d, grey.size(), track_.filter).empty()) {
    *near_border = false;
    return true;
  }
  // Its code read whole, white border included: the corners are the fitted edges', however
  // near the border the detector's own filter would have it.
  *near_border = true;
  return RejectReason(*d, grey.size(), loose_).empty();
}

bool Chaser::Detect(const cv::Mat& grey, int tag, const Quad& start, TagDetection* d,
                    bool* near_border) {
  const cv::Rect2d b = Box(start);
  const double size = std::max(b.width, b.height);
  const cv::Rect r = GrownRect(start, o_.chase_crop_grow * size + 6, grey.size());
  if (r.width < 8 || r.height < 8) return false;
  const cv::Point2d centre = QuadCenter(start);
  // One pass at chase_scale: on the standard take, scale 1 and the other encoding found
  // nothing more at twice the cost.
  for (TagDetection& f : detector_.DetectScaled(grey(r), o_.chase_scale)) {
    if (f.id != tag) continue;
    // Cut by an edge of the crop that is not the image's: not the whole tag.
    if (internal::CutByCropEdge(f, r, grey.size(), track_.filter)) continue;
    const cv::Point2d offset(r.x, r.y);
    for (cv::Point2d& q : f.corners) q += offset;
    f.center += offset;
    if (cv::norm(f.center - centre) > o_.chase_max_offset * size) continue;
    if (track_.filter.enabled && !RejectReason(f, grey.size(), track_.filter).empty()) {
      // Near the image border: taken when its code read with no bit corrected and its black
      // square lies chase_border_px inside.
      if (f.hamming > 0 || !RejectReason(f, grey.size(), loose_).empty()) continue;
      *near_border = true;
    }
    *d = f;
    return true;
  }
  return false;
}

bool Chaser::Search(const cv::Mat& grey, int tag, const Quad& predicted, const cv::Mat* flow_from,
                    const Quad* flow_quad, bool detect, TagDetection* d, bool* near_border) {
  // Only tags whose predicted black square lies in the image and is not tiny.
  for (const cv::Point2d& p : predicted) {
    if (!(p.x >= o_.chase_border_px && p.y >= o_.chase_border_px &&
          p.x <= grey.cols - 1 - o_.chase_border_px && p.y <= grey.rows - 1 - o_.chase_border_px))
      return false;
  }
  if (!(ShortestEdge(predicted) >= 8)) return false;
  ++work_->requests;
  std::vector<Quad> starts;
  Quad flowed;
  if (flow_from != nullptr && Flow(*flow_from, grey, *flow_quad, predicted, &flowed)) {
    starts.push_back(flowed);
  }
  double moved = std::numeric_limits<double>::infinity();
  if (!starts.empty()) {
    moved = 0;
    for (int k = 0; k < 4; ++k) moved = std::max(moved, cv::norm(flowed[k] - predicted[k]));
  }
  if (moved > 1) starts.push_back(predicted);
  for (const Quad& s : starts) {
    if (Read(grey, tag, s, d, near_border)) return true;
  }
  *near_border = false;
  if (!detect) return false;
  for (const Quad& s : starts) {
    if (Detect(grey, tag, s, d, near_border)) return true;
  }
  return false;
}

void ChaseCamera(const std::filesystem::path& video_dir, const std::string& camera, int offset,
                 int last_frame, const GuidedOptions& o, const std::atomic<bool>& stop,
                 Chaser* chaser, ChaseWork* work) {
  // A camera without video (its rows came from elsewhere) has nothing to search.
  if (chaser->seen.empty() || FindFrameSource(video_dir, camera).empty()) return;
  FrameSource source(video_dir, camera);
  std::deque<Kept> kept;  // oldest first
  auto found = [&](int frame, int tag, const TagDetection& d) {
    internal::AppendTagRows(frame, camera, tag, d.corners, d.center, "detected", d.decision_margin,
                            &work->rows);
    work->found.emplace(frame, tag);
    chaser->seen[tag][frame] = d.corners;
  };
  cv::Mat grey;
  for (int index = 0; !stop; ++index) {
    const int frame = index + offset;
    if (frame > last_frame) break;
    if (!source.Next(&grey)) break;
    if (frame < 0) continue;
    kept.push_back(Kept{frame, grey.clone()});
    while (static_cast<int>(kept.size()) > o.chase_frames + 1) kept.pop_front();
    const double c0 = internal::ThreadCpuSeconds();
    const Kept* previous = kept.size() >= 2 ? &kept[kept.size() - 2] : nullptr;
    if (previous != nullptr && previous->frame != frame - 1) previous = nullptr;
    // Forwards: tags seen before this frame and not in it.
    for (auto& [tag, frames] : chaser->seen) {
      if (frames.count(frame) > 0) continue;
      Quad predicted;
      int from = 0;
      if (!Predict(frames, frame, -1, o.chase_frames, &predicted, &from)) continue;
      const bool adjacent = previous != nullptr && from == frame - 1;
      const Quad last = frames.at(from);
      TagDetection d;
      bool near_border = false;
      if (chaser->Search(kept.back().grey, tag, predicted, adjacent ? &previous->grey : nullptr,
                         adjacent ? &last : nullptr, true, &d, &near_border)) {
        work->near_border += near_border;
        found(frame, tag, d);
      }
    }
    // Backwards: from the tags seen in this frame, through the kept frames before it.
    for (auto& [tag, frames] : chaser->seen) {
      if (frames.count(frame) == 0) continue;
      for (int i = static_cast<int>(kept.size()) - 2; i >= 0; --i) {
        const Kept& k = kept[i];
        if (frames.count(k.frame) > 0) break;
        Quad predicted;
        int from = 0;
        if (!Predict(frames, k.frame, +1, o.chase_frames, &predicted, &from)) break;
        const bool adjacent = from == k.frame + 1 && kept[i + 1].frame == from;
        const Quad later = frames.at(from);
        TagDetection d;
        bool near_border = false;
        if (chaser->Search(k.grey, tag, predicted, adjacent ? &kept[i + 1].grey : nullptr,
                           adjacent ? &later : nullptr, true, &d, &near_border)) {
          work->near_border += near_border;
          found(k.frame, tag, d);
        }
      }
    }
    work->cpu_s += internal::ThreadCpuSeconds() - c0;
  }
}

bool ObservationLess(const Observation2d& a, const Observation2d& b) {
  return std::tie(a.frame, a.camera, a.tag, a.corner) <
         std::tie(b.frame, b.camera, b.tag, b.corner);
}

struct Totals {
  long requests = 0, found = 0, near_border = 0;
  double cpu_s = 0;
};

// `obs` with the views that `work` (one per camera) found added and those views' other rows
// (tracked) removed, sorted; the counts summed into `total`.
std::vector<Observation2d> MergeFound(const std::vector<Observation2d>& obs_in,
                                      const std::vector<std::string>& cameras,
                                      const std::vector<ChaseWork>& work, Totals* total) {
  std::set<std::tuple<std::string, int, int>> found;
  for (size_t c = 0; c < cameras.size(); ++c) {
    for (const auto& [f, tag] : work[c].found) found.emplace(cameras[c], f, tag);
    total->requests += work[c].requests;
    total->found += work[c].found.size();
    total->near_border += work[c].near_border;
    total->cpu_s += work[c].cpu_s;
  }
  std::vector<Observation2d> obs = obs_in;
  obs.erase(
      std::remove_if(obs.begin(), obs.end(),
                     [&](const Observation2d& o) {
                       return o.source != "detected" && found.count({o.camera, o.frame, o.tag}) > 0;
                     }),
      obs.end());
  for (const ChaseWork& w : work) obs.insert(obs.end(), w.rows.begin(), w.rows.end());
  std::stable_sort(obs.begin(), obs.end(), ObservationLess);
  return obs;
}

}  // namespace

std::vector<Observation2d> ChaseMissingViews(const std::filesystem::path& video_dir,
                                             const std::vector<std::string>& cameras,
                                             const std::vector<Observation2d>& obs_in,
                                             const std::map<std::string, int>& offsets,
                                             const TrackOptions& track,
                                             const GuidedOptions& options, GuidedSummary* summary) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("chasing missed views: " + error);
  if (!track.IsValid(&error)) throw Error("chasing missed views: " + error);
  if (options.chase_frames == 0) return obs_in;
  std::map<std::string, TagQuads> seen;
  int last_frame = -1;
  for (const Observation2d& o : obs_in) {
    last_frame = std::max(last_frame, o.frame);
    if (o.source == "detected" && o.corner >= 0 && o.corner < 4 &&
        (track.accept_ids.empty() || track.accept_ids.count(o.tag) > 0)) {
      seen[o.camera][o.tag][o.frame][o.corner] = cv::Point2d(o.u, o.v);
    }
  }
  std::vector<ChaseWork> work(cameras.size());
  internal::ForEachCamera(
      video_dir, cameras, track.threads, [&](int i, const std::atomic<bool>& stop) {
        Chaser chaser(cameras[i], track, options, &work[i]);
        chaser.seen = seen[cameras[i]];
        const int offset = offsets.count(cameras[i]) ? offsets.at(cameras[i]) : 0;
        ChaseCamera(video_dir, cameras[i], offset, last_frame, options, stop, &chaser, &work[i]);
      });
  Totals total;
  std::vector<Observation2d> obs = MergeFound(obs_in, cameras, work, &total);
  if (summary != nullptr) {
    summary->chase_requests += total.requests;
    summary->chase_found += total.found;
    summary->chase_near_border += total.near_border;
    summary->chase_cpu_s += total.cpu_s;
  }
  return obs;
}

std::vector<Observation2d> DetectAtPredictedViews(
    const std::filesystem::path& video_dir, const std::vector<std::string>& cameras,
    const std::vector<Observation2d>& obs_in, const std::vector<PredictedView>& views,
    const std::map<std::string, int>& offsets, const TrackOptions& track,
    const GuidedOptions& options, GuidedSummary* summary) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("model-guided detection: " + error);
  if (!track.IsValid(&error)) throw Error("model-guided detection: " + error);
  std::set<std::tuple<std::string, int, int>> detected;
  for (const Observation2d& o : obs_in) {
    if (o.source == "detected") detected.emplace(o.camera, o.frame, o.tag);
  }
  // Per camera, the views still missing, by video frame.
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < cameras.size(); ++i) index.emplace(cameras[i], i);
  std::vector<std::vector<const PredictedView*>> wanted(cameras.size());
  for (const PredictedView& v : views) {
    auto c = index.find(v.camera);
    if (c == index.end() || detected.count({v.camera, v.frame, v.tag}) > 0) continue;
    if (!track.accept_ids.empty() && track.accept_ids.count(v.tag) == 0) continue;
    const int offset = offsets.count(v.camera) ? offsets.at(v.camera) : 0;
    if (v.frame - offset < 0) continue;
    wanted[c->second].push_back(&v);
  }
  for (auto& w : wanted) {
    std::stable_sort(w.begin(), w.end(), [](const PredictedView* a, const PredictedView* b) {
      return std::tie(a->frame, a->tag) < std::tie(b->frame, b->tag);
    });
  }
  std::vector<ChaseWork> work(cameras.size());
  internal::ForEachCamera(
      video_dir, cameras, track.threads, [&](int i, const std::atomic<bool>& stop) {
        // A camera without video (its rows came from elsewhere) has nothing to search.
        if (wanted[i].empty() || FindFrameSource(video_dir, cameras[i]).empty()) return;
        Chaser chaser(cameras[i], track, options, &work[i]);
        const int offset = offsets.count(cameras[i]) ? offsets.at(cameras[i]) : 0;
        FrameSource source(video_dir, cameras[i]);
        cv::Mat grey;
        int video_frame = -1;
        for (const PredictedView* v : wanted[i]) {
          if (stop) return;
          if (video_frame < v->frame - offset) {
            if (!source.ReadAt(v->frame - offset, &grey)) break;  // the video is shorter
            video_frame = v->frame - offset;
          }
          if (video_frame != v->frame - offset) break;  // views come in frame order
          const double c0 = internal::ThreadCpuSeconds();
          TagDetection d;
          bool near_border = false;
          if (chaser.Search(grey, v->tag, v->corners, nullptr, nullptr, options.predicted_detect,
                            &d, &near_border)) {
            work[i].near_border += near_border;
            internal::AppendTagRows(v->frame, cameras[i], v->tag, d.corners, d.center, "detected",
                                    d.decision_margin, &work[i].rows);
            work[i].found.emplace(v->frame, v->tag);
          }
          work[i].cpu_s += internal::ThreadCpuSeconds() - c0;
        }
      });
  Totals total;
  std::vector<Observation2d> obs = MergeFound(obs_in, cameras, work, &total);
  if (summary != nullptr) {
    summary->predicted_requests += total.requests;
    summary->predicted_found += total.found;
    summary->predicted_near_border += total.near_border;
    summary->predicted_cpu_s += total.cpu_s;
  }
  return obs;
}

}  // namespace muybridge::tracking
