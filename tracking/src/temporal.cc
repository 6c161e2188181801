// Temporal tracking of one camera: detection in crops around predicted tags, full-frame
// passes on a schedule, optical flow through detection failures, and a backward search of
// the kept frames for tags found late.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <opencv2/video/tracking.hpp>
#include <set>
#include <tuple>
#include <utility>

#include "muybridge/capture/take.h"
#include "track_internal.h"

namespace muybridge::tracking::internal {
namespace {

using Clock = std::chrono::steady_clock;
using Quad = std::array<cv::Point2d, 4>;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Crop origins a multiple of this keep the detector's 4×4 threshold tiles (in the
// decimated image) where a full-frame pass has them, so that a crop and the whole frame
// give the same corners.
int CropAlignment(double decimate) {
  if (decimate == 1.5) return 12;
  if (decimate == std::floor(decimate) && decimate <= 8) return 4 * static_cast<int>(decimate);
  return 4;
}

// One tag followed in one camera. Invariant: after a frame is processed, every tag kept
// has `frame` equal to it.
struct TagState {
  Quad corners;
  Quad velocity{};  // px per frame, per corner
  bool has_velocity = false;
  int frame = 0;        // the frame of `corners`
  int flow_frames = 0;  // consecutive frames followed by flow up to `frame`
  int pass = 0;         // the DetectAround pass that found it last
  Quad detected;        // its corners when last detected (not flowed)
};

// The largest relative change of a quad's four edges and two diagonals from `a` to `b`.
double ShapeChange(const Quad& a, const Quad& b) {
  double worst = 0;
  const int pairs[6][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {0, 2}, {1, 3}};
  for (const auto& p : pairs) {
    const double la = cv::norm(a[p[1]] - a[p[0]]), lb = cv::norm(b[p[1]] - b[p[0]]);
    worst = std::max(worst, la > 0 ? std::abs(lb / la - 1) : 1.0);
  }
  return worst;
}

// A region detected at a scale (AprilTagDetector::DetectScaled).
struct Crop {
  cv::Rect rect;
  double scale = 1;
  bool other_encoding = false;
  double quad_decimate = 0;  // 0: DetectorOptions::quad_decimate
};

// A tag looked for in a crop (DetectAround's passes pick by its size).
struct Wanted {
  int id = 0;
  cv::Rect rect;
  Quad predicted;            // where the tag is expected
  double shortest_edge = 0;  // of the tag's last quad, px
  int preferred_pass = 0;    // tried first: the pass that found the tag last
  bool retry = true;         // the other passes too, when the preferred one fails
};

// A kept frame: its image, whether a full-frame pass ran on it, and the tags emitted.
struct PastFrame {
  int frame = 0;
  cv::Mat grey;
  bool full = false;
  std::set<int> emitted;
};

class TemporalTracker {
 public:
  TemporalTracker(const std::string& camera, const TrackOptions& options,
                  const AprilTagDetector& detector, CameraTrack* out)
      : camera_(camera),
        options_(options),
        t_(options.temporal_options),
        detector_(detector),
        out_(out),
        align_(CropAlignment(options.detector.quad_decimate)),
        verify_(options.temporal_options.verify_known && options.detector.fit_edges_linear),
        black_cells_(TagBlackCells(options.detector.family)) {}

  void Process(int frame, const cv::Mat& grey);
  // After the last frame: a full-frame pass on it (unless it had one), so that tags lost
  // since the last scheduled pass are found and searched for backwards.
  void Finish();

 private:
  // `quad_decimate` > 0: the quads found at that decimation instead of full_frame_decimate.
  std::map<int, TagDetection> DetectFull(const cv::Mat& grey, double quad_decimate = 0);
  // A full-frame pass, then the region around the tags known or found searched again at
  // subject_scale for tags too small for the full pass.
  // `idle`: an idle_full_frame_every pass (first at idle_full_frame_decimate, when set, and
  // again at full detail when that finds a tag).
  std::map<int, TagDetection> DetectScheduled(const cv::Mat& grey, bool idle = false);
  // Detects at scale 1 in the box around the wanted tags' crops, grown on each side by
  // subject_grow times its larger side.
  std::map<int, TagDetection> DetectRegion(const cv::Mat& grey, const std::vector<Wanted>& wanted);
  // `box` grown on each side by subject_grow times its larger side, its top-left corner
  // aligned to the crop alignment, clipped to the image.
  cv::Rect SubjectRegion(const cv::Rect2d& box, const cv::Size& image) const;
  // Detects in the crops (merged where that saves pixels); when they would cost more than
  // roi_max_area_fraction of a full-frame pass and `or_full`, a full-frame pass instead.
  // Time goes to `seconds` (thread CPU; default roi_s).
  std::map<int, TagDetection> DetectInCrops(const cv::Mat& grey, std::vector<Crop> crops,
                                            bool or_full = true, double* seconds = nullptr);
  // Detects in crops around the wanted tags at scale 1, then again around those not found
  // (TemporalOptions: scaled up when small, on the other encoding). Returns every accepted
  // tag found, wanted or not.
  // `pass` (optional) receives the pass that found each wanted tag.
  // `verify`: FitKnownTag at the predicted corners first (with verify_known).
  std::map<int, TagDetection> DetectAround(const cv::Mat& grey, const std::vector<Wanted>& wanted,
                                           bool first_pass_only = false,
                                           std::map<int, int>* pass = nullptr, bool verify = true);
  // FitKnownTag from `start` (frame coordinates); true with `d` the verified detection when
  // the tag's code reads within max_hamming and the quad passes the filter. Counted in
  // `verified`.
  bool VerifyAt(const cv::Mat& grey, int id, const Quad& start, TagDetection* d);
  // The crop searched for a tag with these corners and velocity (empty rect: none).
  Wanted CropFor(int id, const Quad& last, const Quad& velocity, bool has_velocity,
                 int frames_ahead, const cv::Size& size, double widen = 1) const;
  // Follows the tags `ids` from the previous frame into `grey`; returns those that pass.
  std::map<int, Quad> Flow(const cv::Mat& prev, const cv::Mat& grey, const std::vector<int>& ids);
  // Follows quads (id, corners in `prev`, predicted corners in `grey`) into `grey`: in
  // groups whose regions (the quads and the reach of the flow's pyramid) overlap, so that
  // pyramids are built only around the tags, each pixel once.
  std::map<int, Quad> FlowQuads(const cv::Mat& prev, const cv::Mat& grey,
                                const std::vector<std::tuple<int, Quad, Quad>>& quads);
  // One group: flow within the region its quads reach.
  void FlowGroup(const cv::Mat& prev, const cv::Mat& grey,
                 const std::vector<std::tuple<int, Quad, Quad>>& quads,
                 std::map<int, Quad>* result);
  void Backfill(int id, int frame, const Quad& corners);
  PastFrame* Past(int frame);
  void Emit(int frame, int id, const Quad& corners, const cv::Point2d& center,
            const std::string& source, double margin);

  const std::string& camera_;
  const TrackOptions& options_;
  const TemporalOptions& t_;
  const AprilTagDetector& detector_;
  CameraTrack* out_;
  const int align_;
  const bool verify_;  // FitKnownTag before the detector (fitted corners are wanted)
  const int black_cells_;
  std::map<int, cv::Mat> tag_images_;  // TagImage by id, for FitKnownTag
  std::map<int, TagState> tags_;
  std::deque<PastFrame> past_;  // oldest first; the current frame is appended last
  int last_full_ = std::numeric_limits<int>::min() / 2;
  // TemporalOptions::region_min_speed_px: whether the tags followed move that fast (true
  // when none has a velocity yet).
  bool MovesFast() const;
};

bool TemporalTracker::MovesFast() const {
  if (!(t_.region_min_speed_px > 0)) return true;
  std::vector<double> speeds;
  for (const auto& [id, s] : tags_) {
    if (!s.has_velocity) continue;
    double fastest = 0;
    for (const cv::Point2d& v : s.velocity) fastest = std::max(fastest, std::hypot(v.x, v.y));
    speeds.push_back(fastest);
  }
  if (speeds.empty()) return true;
  auto middle = speeds.begin() + speeds.size() / 2;
  std::nth_element(speeds.begin(), middle, speeds.end());
  return *middle >= t_.region_min_speed_px;
}

PastFrame* TemporalTracker::Past(int frame) {
  for (PastFrame& p : past_) {
    if (p.frame == frame) return &p;
  }
  return nullptr;
}

void TemporalTracker::Emit(int frame, int id, const Quad& corners, const cv::Point2d& center,
                           const std::string& source, double margin) {
  AppendTagRows(frame, camera_, id, corners, center, source, margin, &out_->obs);
  if (source == "detected") {
    ++out_->detections;
  } else {
    ++out_->tracked;
  }
  if (PastFrame* p = Past(frame)) p->emitted.insert(id);
}

std::map<int, TagDetection> TemporalTracker::DetectFull(const cv::Mat& grey, double quad_decimate) {
  ++out_->full_frame_passes;
  const double c0 = ThreadCpuSeconds();
  std::map<int, TagDetection> best;
  KeepBest(detector_.DetectScaled(grey, t_.full_frame_scale, false,
                                  quad_decimate > 0 ? quad_decimate : t_.full_frame_decimate),
           grey.size(), options_, out_, &best);
  out_->full_frame_s += ThreadCpuSeconds() - c0;
  return best;
}

std::map<int, TagDetection> TemporalTracker::DetectScheduled(const cv::Mat& grey, bool idle) {
  const bool coarse = idle && t_.idle_full_frame_decimate > 0;
  std::map<int, TagDetection> found = DetectFull(grey, coarse ? t_.idle_full_frame_decimate : 0.0);
  // The coarse pass only tells that the subject has come: then the frame at full detail,
  // for its small tags too.
  if (coarse && !found.empty()) found = DetectFull(grey);
  if (!(t_.subject_scale > t_.full_frame_scale)) return found;
  std::vector<cv::Point2f> points;
  for (const auto& [id, d] : found) points.insert(points.end(), d.corners.begin(), d.corners.end());
  for (const auto& [id, s] : tags_) points.insert(points.end(), s.corners.begin(), s.corners.end());
  if (points.empty()) return found;
  const cv::Rect2d box = cv::boundingRect(points);
  const cv::Rect region = SubjectRegion(box, grey.size());
  // Not when it would cost more than a full frame at scale 1 (a near subject has large tags).
  if (region.area() * t_.subject_scale * t_.subject_scale > grey.total()) {
    return found;
  }
  for (auto& [id, d] :
       DetectInCrops(grey, {Crop{region, t_.subject_scale}}, false, &out_->subject_s)) {
    found.emplace(id, d);
  }
  if (t_.subject_other_encoding && options_.detector.linearize_srgb &&
      options_.detector.fit_edges_linear) {
    for (auto& [id, d] :
         DetectInCrops(grey, {Crop{region, t_.subject_scale, true}}, false, &out_->subject_s)) {
      found.emplace(id, d);
    }
  }
  return found;
}

cv::Rect TemporalTracker::SubjectRegion(const cv::Rect2d& box, const cv::Size& image) const {
  const double grow = t_.subject_grow * std::max(box.width, box.height);
  return cv::Rect(cv::Point(static_cast<int>(std::floor((box.x - grow) / align_)) * align_,
                            static_cast<int>(std::floor((box.y - grow) / align_)) * align_),
                  cv::Point(static_cast<int>(std::ceil(box.br().x + grow)),
                            static_cast<int>(std::ceil(box.br().y + grow)))) &
         cv::Rect(cv::Point(0, 0), image);
}

std::map<int, TagDetection> TemporalTracker::DetectRegion(const cv::Mat& grey,
                                                          const std::vector<Wanted>& wanted) {
  cv::Rect box;
  for (const Wanted& w : wanted) box = box.empty() ? w.rect : (box | w.rect);
  if (box.empty()) return {};
  const cv::Rect region = SubjectRegion(box, grey.size());
  const double fraction = t_.region_max_fraction;
  if (fraction > 0 && fraction < 1 &&
      static_cast<double>(region.area()) > fraction * static_cast<double>(grey.total())) {
    return {};
  }
  ++out_->region_passes;
  return DetectInCrops(grey, {Crop{region, 1.0, false, t_.region_decimate}}, false,
                       &out_->region_s);
}

std::map<int, TagDetection> TemporalTracker::DetectInCrops(const cv::Mat& grey,
                                                           std::vector<Crop> crops, bool or_full,
                                                           double* seconds) {
  // Merge two crops of one scale where their union costs no more pixels than both apart,
  // until no such pair is left. Others may overlap: a tag seen whole in two crops is the
  // same detection twice, and the larger margin is kept.
  for (bool merged = true; merged;) {
    merged = false;
    for (size_t i = 0; i < crops.size() && !merged; ++i) {
      for (size_t j = i + 1; j < crops.size(); ++j) {
        const cv::Rect u = crops[i].rect | crops[j].rect;
        if (crops[i].scale == crops[j].scale &&
            crops[i].other_encoding == crops[j].other_encoding &&
            crops[i].quad_decimate == crops[j].quad_decimate &&
            u.area() <= crops[i].rect.area() + crops[j].rect.area()) {
          crops[i].rect = u;
          crops.erase(crops.begin() + j);
          merged = true;
          break;
        }
      }
    }
  }
  double cost = 0;  // pixels detected
  for (const Crop& c : crops) cost += c.rect.area() * c.scale * c.scale;
  if (or_full && cost > t_.roi_max_area_fraction * grey.total()) {
    return DetectFull(grey);
  }

  const double c0 = ThreadCpuSeconds();
  std::map<int, TagDetection> best;
  for (const Crop& crop : crops) {
    const cv::Rect& r = crop.rect;
    ++out_->roi_passes;
    std::vector<TagDetection> found =
        detector_.DetectScaled(grey(r), crop.scale, crop.other_encoding, crop.quad_decimate);
    std::vector<TagDetection> inside;
    for (TagDetection& d : found) {
      // A tag cut by an edge of the crop that is not the image's is left to flow or to a
      // full-frame pass: its corners would not be those of the whole tag.
      if (CutByCropEdge(d, r, grey.size(), options_.filter)) continue;
      const cv::Point2d offset(r.x, r.y);
      for (cv::Point2d& p : d.corners) p += offset;
      d.center += offset;
      inside.push_back(d);
    }
    KeepBest(inside, grey.size(), options_, out_, &best);
  }
  *(seconds != nullptr ? seconds : &out_->roi_s) += ThreadCpuSeconds() - c0;
  return best;
}

std::map<int, TagDetection> TemporalTracker::DetectAround(const cv::Mat& grey,
                                                          const std::vector<Wanted>& wanted,
                                                          bool first_pass_only,
                                                          std::map<int, int>* pass, bool verify) {
  std::map<int, TagDetection> found;
  if (verify_ && verify) {
    // First without the detector: each tag where it is predicted, read from its known code.
    for (const Wanted& w : wanted) {
      if (w.rect.empty()) continue;
      TagDetection d;
      if (!VerifyAt(grey, w.id, w.predicted, &d)) continue;
      found.emplace(w.id, d);
      if (pass != nullptr) (*pass)[w.id] = -1;
    }
  }
  if (!t_.crop_search && verify_) return found;
  const bool other = t_.retry_other_encoding && options_.detector.linearize_srgb &&
                     options_.detector.fit_edges_linear;
  constexpr double kAny = std::numeric_limits<double>::infinity();
  // The passes: (scale, other encoding, for tags with a shortest edge below this).
  const struct {
    double scale;
    bool other_encoding;
    double below_px;
  } passes[] = {{1.0, false, kAny},
                {t_.roi_scale, false, t_.roi_scale > 1 ? t_.roi_scale_below_px : 0.0},
                {1.0, true, other ? kAny : 0.0},
                {t_.roi_scale, true, other && t_.roi_scale > 1 ? t_.roi_scale_below_px : 0.0}};
  const int num_passes = first_pass_only ? 1 : static_cast<int>(sizeof(passes) / sizeof(passes[0]));
  // Each tag in its preferred pass first (the one that found it last: a tag that needs
  // scaling or the other encoding keeps needing it), then, where it may, in the others;
  // every pass over the tags still not found.
  bool first_call = true;
  for (int round = 0; round < 2; ++round) {
    for (int p = 0; p < num_passes; ++p) {
      std::vector<Crop> crops;
      for (const Wanted& w : wanted) {
        const bool in_round = round == 0 ? w.preferred_pass == p : w.retry && w.preferred_pass != p;
        if (in_round && !w.rect.empty() && w.shortest_edge < passes[p].below_px &&
            found.count(w.id) == 0) {
          crops.push_back({w.rect, passes[p].scale, passes[p].other_encoding});
        }
      }
      if (crops.empty()) continue;
      for (auto& [id, d] : DetectInCrops(grey, crops, first_call)) {
        if (found.emplace(id, d).second && pass != nullptr) (*pass)[id] = p;
      }
      first_call = false;
    }
  }
  return found;
}

bool TemporalTracker::VerifyAt(const cv::Mat& grey, int id, const Quad& start, TagDetection* d) {
  const double c0 = ThreadCpuSeconds();
  auto image = tag_images_.find(id);
  if (image == tag_images_.end()) {
    image = tag_images_.emplace(id, TagImage(options_.detector.family, id)).first;
  }
  // The region FitKnownTag may read: the quad, its white border and the search.
  double x0 = start[0].x, x1 = x0, y0 = start[0].y, y1 = y0;
  for (const cv::Point2d& q : start) {
    x0 = std::min(x0, q.x);
    x1 = std::max(x1, q.x);
    y0 = std::min(y0, q.y);
    y1 = std::max(y1, q.y);
  }
  const double grow = 0.25 * std::max(x1 - x0, y1 - y0) + t_.verify_search_px + 4;
  const cv::Rect rect = cv::Rect(cv::Point(static_cast<int>(std::floor(x0 - grow)),
                                           static_cast<int>(std::floor(y0 - grow))),
                                 cv::Point(static_cast<int>(std::ceil(x1 + grow)) + 1,
                                           static_cast<int>(std::ceil(y1 + grow)) + 1)) &
                        cv::Rect(0, 0, grey.cols, grey.rows);
  bool ok = false;
  if (rect.width >= 8 && rect.height >= 8) {
    cv::Mat linear;
    if (options_.detector.linearize_srgb) {
      SrgbToLinear(grey(rect), &linear);
    } else {
      linear = grey(rect);
    }
    d->id = id;
    const cv::Point2d offset(rect.x, rect.y);
    for (int k = 0; k < 4; ++k) d->corners[k] = start[k] - offset;
    ok = FitKnownTag(
        linear, image->second, black_cells_, &d->corners, &d->decision_margin,
        t_.verify_max_errors >= 0 ? t_.verify_max_errors : options_.detector.max_hamming,
        t_.verify_min_contrast, t_.verify_search_px);
    if (ok) {
      for (cv::Point2d& p : d->corners) p += offset;
      d->center = QuadCenter(d->corners);
      // (Not counted as rejected when the filter fails it: the detector may find it yet.)
      ok = !options_.filter.enabled || RejectReason(*d, grey.size(), options_.filter).empty();
    }
  }
  if (ok) ++out_->verified;
  out_->verify_s += ThreadCpuSeconds() - c0;
  return ok;
}

Wanted TemporalTracker::CropFor(int id, const Quad& last, const Quad& velocity, bool has_velocity,
                                int frames_ahead, const cv::Size& size, double widen) const {
  double shortest_edge = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 4; ++k) {
    const cv::Point2d e = last[(k + 1) % 4] - last[k];
    shortest_edge = std::min(shortest_edge, std::hypot(e.x, e.y));
  }
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0, speed = 0;
  for (int k = 0; k < 4; ++k) {
    const cv::Point2d step = has_velocity ? velocity[k] * frames_ahead : cv::Point2d();
    speed = std::max(speed, std::hypot(step.x, step.y));
    // The box holds the last and the predicted corners: a tag that stops stays inside.
    for (const cv::Point2d& p : {last[k], last[k] + step}) {
      x0 = std::min(x0, p.x);
      y0 = std::min(y0, p.y);
      x1 = std::max(x1, p.x);
      y1 = std::max(y1, p.y);
    }
  }
  if (!has_velocity) speed = t_.unknown_speed_px * frames_ahead;
  const double margin = widen * (t_.roi_margin_px + t_.roi_margin_speed * speed +
                                 t_.roi_margin_fraction * std::max(x1 - x0, y1 - y0));
  x0 -= margin;
  y0 -= margin;
  x1 += margin;
  y1 += margin;
  const double grow_x = std::max(0.0, t_.roi_min_size_px - (x1 - x0)) / 2;
  const double grow_y = std::max(0.0, t_.roi_min_size_px - (y1 - y0)) / 2;
  x0 -= grow_x;
  x1 += grow_x;
  y0 -= grow_y;
  y1 += grow_y;
  // Origin down to the alignment, far side up; then clip to the image.
  const int ix0 = static_cast<int>(std::floor(std::max(0.0, x0) / align_)) * align_;
  const int iy0 = static_cast<int>(std::floor(std::max(0.0, y0) / align_)) * align_;
  const int ix1 = static_cast<int>(std::min<double>(size.width, std::ceil(x1) + 1));
  const int iy1 = static_cast<int>(std::min<double>(size.height, std::ceil(y1) + 1));
  Wanted w;
  w.id = id;
  w.shortest_edge = shortest_edge;
  for (int k = 0; k < 4; ++k) {
    w.predicted[k] = last[k] + (has_velocity ? velocity[k] * frames_ahead : cv::Point2d());
  }
  if (ix1 > ix0 && iy1 > iy0) w.rect = cv::Rect(ix0, iy0, ix1 - ix0, iy1 - iy0);
  return w;
}

std::map<int, Quad> TemporalTracker::Flow(const cv::Mat& prev, const cv::Mat& grey,
                                          const std::vector<int>& ids) {
  std::vector<std::tuple<int, Quad, Quad>> quads;
  for (int id : ids) {
    const TagState& s = tags_.at(id);
    Quad predicted = s.corners;
    if (s.has_velocity) {
      for (int k = 0; k < 4; ++k) predicted[k] += s.velocity[k];
    }
    quads.emplace_back(id, s.corners, predicted);
  }
  return FlowQuads(prev, grey, quads);
}

std::map<int, Quad> TemporalTracker::FlowQuads(
    const cv::Mat& prev, const cv::Mat& grey,
    const std::vector<std::tuple<int, Quad, Quad>>& quads) {
  std::map<int, Quad> result;
  if (quads.empty()) return result;
  const double reach = (t_.flow_window_px / 2 + 2) * std::pow(2.0, t_.flow_levels);
  // Each quad's region; regions merged while their union costs no more than both apart.
  std::vector<std::pair<cv::Rect, std::vector<std::tuple<int, Quad, Quad>>>> groups;
  for (const auto& q : quads) {
    std::vector<cv::Point2f> points;
    for (int k = 0; k < 4; ++k) {
      points.emplace_back(std::get<1>(q)[k]);
      points.emplace_back(std::get<2>(q)[k]);
    }
    const cv::Rect2d box = cv::boundingRect(points);
    const cv::Rect r(cv::Point(static_cast<int>(std::floor(box.x - reach)),
                               static_cast<int>(std::floor(box.y - reach))),
                     cv::Point(static_cast<int>(std::ceil(box.br().x + reach)),
                               static_cast<int>(std::ceil(box.br().y + reach))));
    groups.push_back({r & cv::Rect(0, 0, grey.cols, grey.rows), {q}});
  }
  for (bool merged = true; merged;) {
    merged = false;
    for (size_t i = 0; i < groups.size() && !merged; ++i) {
      for (size_t j = i + 1; j < groups.size(); ++j) {
        const cv::Rect u = groups[i].first | groups[j].first;
        if (u.area() <= groups[i].first.area() + groups[j].first.area()) {
          groups[i].first = u;
          groups[i].second.insert(groups[i].second.end(), groups[j].second.begin(),
                                  groups[j].second.end());
          groups.erase(groups.begin() + j);
          merged = true;
          break;
        }
      }
    }
  }
  for (const auto& g : groups) FlowGroup(prev, grey, g.second, &result);
  return result;
}

void TemporalTracker::FlowGroup(const cv::Mat& prev, const cv::Mat& grey,
                                const std::vector<std::tuple<int, Quad, Quad>>& quads,
                                std::map<int, Quad>* out) {
  std::map<int, Quad>& result = *out;
  const double c0 = ThreadCpuSeconds();
  std::vector<cv::Point2f> from, to, back;
  std::vector<int> ids;
  for (const auto& [id, start, predicted] : quads) {
    ids.push_back(id);
    for (int k = 0; k < 4; ++k) {
      from.emplace_back(start[k]);
      to.emplace_back(predicted[k]);  // the search starts at the prediction
    }
  }
  // Flow within the region that the points, their predictions and the pyramid's windows
  // reach, not the whole frame (the pyramids are built for the region only).
  const double reach = (t_.flow_window_px / 2 + 2) * std::pow(2.0, t_.flow_levels);
  cv::Rect2d box = cv::boundingRect(from) | cv::boundingRect(to);
  const cv::Rect region = cv::Rect(cv::Point(static_cast<int>(std::floor(box.x - reach)),
                                             static_cast<int>(std::floor(box.y - reach))),
                                   cv::Point(static_cast<int>(std::ceil(box.br().x + reach)),
                                             static_cast<int>(std::ceil(box.br().y + reach)))) &
                          cv::Rect(0, 0, grey.cols, grey.rows);
  const cv::Point2f offset(region.x, region.y);
  for (cv::Point2f& p : from) p -= offset;
  for (cv::Point2f& p : to) p -= offset;
  back = from;
  std::vector<uchar> status, back_status;
  std::vector<float> err;
  const cv::Size window(t_.flow_window_px, t_.flow_window_px);
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  // Each image's pyramid (with its derivatives) built once, for both directions.
  std::vector<cv::Mat> prev_pyramid, grey_pyramid;
  const int levels =
      cv::buildOpticalFlowPyramid(prev(region), prev_pyramid, window, t_.flow_levels, true);
  cv::buildOpticalFlowPyramid(grey(region), grey_pyramid, window, t_.flow_levels, true);
  cv::calcOpticalFlowPyrLK(prev_pyramid, grey_pyramid, from, to, status, err, window, levels,
                           criteria, cv::OPTFLOW_USE_INITIAL_FLOW);
  cv::calcOpticalFlowPyrLK(grey_pyramid, prev_pyramid, to, back, back_status, err, window, levels,
                           criteria, cv::OPTFLOW_USE_INITIAL_FLOW);
  // Flowed corners follow texture; in linear light, re-fit the tag's edges to them.
  cv::Mat linear;
  if (options_.detector.fit_edges_linear) {
    if (options_.detector.linearize_srgb) {
      SrgbToLinear(grey(region), &linear);
    } else {
      linear = grey(region);
    }
  }
  // Flowed quads must look like a whole tag as well (filter thresholds, enabled or not).
  for (size_t i = 0; i < ids.size(); ++i) {
    bool ok = true;
    TagDetection q;
    for (int k = 0; k < 4; ++k) {
      const size_t j = 4 * i + k;
      const cv::Point2f fb = back[j] - from[j];
      ok = ok && status[j] && back_status[j] && std::hypot(fb.x, fb.y) <= t_.flow_max_fb_px;
      q.corners[k] = cv::Point2d(to[j]);
    }
    if (ok && !linear.empty()) FitTagEdges(linear, &q.corners);
    if (ok && t_.flow_max_affine_px > 0) {
      std::array<cv::Point2d, 4> start;
      for (int k = 0; k < 4; ++k) start[k] = cv::Point2d(from[4 * i + k]);
      ok = AffineMisfitPx(start, q.corners) <= t_.flow_max_affine_px;
    }
    for (cv::Point2d& p : q.corners) p += cv::Point2d(offset);
    if (ok && RejectReason(q, grey.size(), options_.filter).empty()) result[ids[i]] = q.corners;
  }
  out_->flow_s += ThreadCpuSeconds() - c0;
}

void TemporalTracker::Backfill(int id, int frame, const Quad& corners) {
  // As forwards, backwards: detect in a crop around the prediction, else follow by flow
  // from the later frame for up to max_flow_frames frames.
  Quad later = corners, velocity{};  // velocity: forward, px per frame
  bool has_velocity = false;
  int flowed = 0, preferred = tags_.at(id).pass;
  for (int g = frame - 1; g >= frame - t_.backfill_frames; --g) {
    PastFrame* p = Past(g);
    const PastFrame* next = Past(g + 1);
    if (p == nullptr || next == nullptr || p->emitted.count(id) > 0) break;
    Quad back_velocity, predicted = later;
    for (int k = 0; k < 4; ++k) {
      back_velocity[k] = -velocity[k];
      if (has_velocity) predicted[k] -= velocity[k];
    }
    Wanted w = CropFor(id, later, back_velocity, has_velocity, 1, p->grey.size());
    if (w.rect.empty()) break;
    w.preferred_pass = preferred;
    std::map<int, int> pass;
    const std::map<int, TagDetection> found = DetectAround(p->grey, {w}, false, &pass);
    Quad now;
    auto it = found.find(id);
    if (it != found.end()) {
      ++out_->backfilled;
      flowed = 0;
      if (pass[id] >= 0) preferred = pass[id];
      now = it->second.corners;
      Emit(g, id, now, it->second.center, "detected", it->second.decision_margin);
    } else {
      if (flowed >= t_.max_flow_frames) break;
      const std::map<int, Quad> f = FlowQuads(next->grey, p->grey, {{id, later, predicted}});
      if (f.empty()) break;
      now = f.begin()->second;
      TagDetection d;
      if (verify_ && t_.verify_flowed && VerifyAt(p->grey, id, now, &d)) {
        ++out_->backfilled;
        ++out_->verified_flowed;
        flowed = 0;
        now = d.corners;
        Emit(g, id, now, d.center, "detected", d.decision_margin);
      } else {
        ++flowed;
        Emit(g, id, now, QuadCenter(now), "tracked", 0.0);
      }
    }
    for (int k = 0; k < 4; ++k) velocity[k] = later[k] - now[k];
    has_velocity = true;
    if (g == frame - 1) {
      TagState& s = tags_.at(id);
      s.velocity = velocity;
      s.has_velocity = true;
    }
    later = now;
  }
}

void TemporalTracker::Process(int frame, const cv::Mat& grey) {
  past_.push_back(PastFrame{frame, grey, false, {}});
  const PastFrame* previous = past_.size() >= 2 ? &past_[past_.size() - 2] : nullptr;

  const bool scheduled = frame - last_full_ >= t_.full_frame_every;
  bool full = scheduled || (t_.idle_full_frame_every > 0 && tags_.empty() &&
                            frame - last_full_ >= t_.idle_full_frame_every);
  std::map<int, TagDetection> found;
  std::map<int, int> found_pass;   // the DetectAround pass that found a tag
  std::map<int, Quad> early_flow;  // flow_before_crops: flowed from the previous frame
  std::set<int> early_flowed;      // the tags flow was run for (passed or not)
  if (full) {
    found = DetectScheduled(grey, !scheduled);
  } else {
    std::vector<Wanted> wanted;
    for (const auto& [id, s] : tags_) {
      wanted.push_back(
          CropFor(id, s.corners, s.velocity, s.has_velocity, frame - s.frame, grey.size()));
      wanted.back().preferred_pass = s.pass;
      // A tag that no pass found in the last frame (occluded, turned away, blurred) is
      // looked for in its preferred pass only while flow follows it.
      wanted.back().retry = s.flow_frames == 0;
    }
    if (!wanted.empty() && verify_ && t_.flow_before_crops && previous != nullptr) {
      // The cheap searches first: each tag read at its predicted corners, then at the
      // corners optical flow gives; the detector's crops only for the tags both miss.
      std::vector<Wanted> rest;
      std::vector<int> to_flow;
      for (const Wanted& w : wanted) {
        TagDetection d;
        if (!w.rect.empty() && VerifyAt(grey, w.id, w.predicted, &d)) {
          found.emplace(w.id, d);
          found_pass[w.id] = -1;
        } else {
          rest.push_back(w);
          const TagState& s = tags_.at(w.id);
          if (s.frame == previous->frame) to_flow.push_back(w.id);
        }
      }
      early_flow = Flow(previous->grey, grey, to_flow);
      early_flowed.insert(to_flow.begin(), to_flow.end());
      std::vector<Wanted> crops;
      for (const Wanted& w : rest) {
        auto f = early_flow.find(w.id);
        TagDetection d;
        if (t_.verify_flowed && f != early_flow.end() && VerifyAt(grey, w.id, f->second, &d)) {
          found.emplace(w.id, d);
          found_pass[w.id] = -1;
          ++out_->verified_flowed;
          early_flow.erase(f);
        } else {
          crops.push_back(w);
        }
      }
      if (!crops.empty()) {
        for (auto& [id, d] : DetectAround(grey, crops, false, &found_pass, false)) {
          found.emplace(id, d);
        }
      }
    } else if (!wanted.empty()) {
      std::vector<Wanted> rest = wanted;
      if (t_.region_every > 0 && (frame - last_full_) % t_.region_every == 0 && MovesFast()) {
        // The region around the tags followed, at scale 1: the tags followed that the
        // detector finds there and newcomers near them, in one pass.
        found = DetectRegion(grey, wanted);
        rest.erase(std::remove_if(rest.begin(), rest.end(),
                                  [&](const Wanted& w) { return found.count(w.id) > 0; }),
                   rest.end());
      }
      for (auto& [id, d] : DetectAround(grey, rest, false, &found_pass)) found.emplace(id, d);
    }
  }

  // Tags not found: follow them by flow while they may be; the rest are lost.
  std::vector<int> to_flow, lost;
  for (const auto& [id, s] : tags_) {
    if (found.count(id) > 0) continue;
    if (previous != nullptr && s.frame == previous->frame && s.flow_frames < t_.max_flow_frames) {
      to_flow.push_back(id);
    } else {
      lost.push_back(id);
    }
  }
  std::map<int, Quad> flowed;
  {
    std::vector<int> not_yet;
    for (int id : to_flow) {
      if (early_flowed.count(id) == 0) {
        not_yet.push_back(id);
      } else if (early_flow.count(id) > 0) {
        flowed[id] = early_flow[id];  // flowed already (its code did not read there)
      }
    }
    if (previous != nullptr) {
      for (auto& [id, q] : Flow(previous->grey, grey, not_yet)) flowed[id] = q;
    }
  }
  for (int id : to_flow) {
    if (flowed.count(id) == 0) lost.push_back(id);
  }
  if (verify_ && t_.verify_flowed) {
    // Where flow put a tag, its code may still read (the prediction was too far off for
    // FitKnownTag and the crop too blurred for the detector): then it is a detection.
    for (auto it = flowed.begin(); it != flowed.end();) {
      TagDetection d;
      if (early_flowed.count(it->first) == 0 && VerifyAt(grey, it->first, it->second, &d)) {
        found.emplace(it->first, d);
        found_pass[it->first] = -1;
        ++out_->verified_flowed;
        it = flowed.erase(it);
      } else {
        ++it;
      }
    }
  }
  if (t_.flow_max_shape_change > 0) {
    // A flowed square that has changed shape from the tag's last detection by more than a
    // tag turns in that time has slid off its corners: lost, not tracked.
    for (auto it = flowed.begin(); it != flowed.end();) {
      const TagState& s = tags_.at(it->first);
      if (ShapeChange(s.detected, it->second) > t_.flow_max_shape_change) {
        lost.push_back(it->first);
        it = flowed.erase(it);
      } else {
        ++it;
      }
    }
  }
  if (!full && !lost.empty() && t_.lost_search_widen > 1) {
    // A tag may have moved further than predicted: search wider crops around the lost (at
    // scale 1 only).
    std::vector<Wanted> wanted;
    for (int id : lost) {
      const TagState& s = tags_.at(id);
      wanted.push_back(CropFor(id, s.corners, s.velocity, s.has_velocity, frame - s.frame,
                               grey.size(), t_.lost_search_widen));
    }
    for (auto& [id, d] : DetectAround(grey, wanted, true)) found.emplace(id, d);
  }
  lost.erase(std::remove_if(lost.begin(), lost.end(), [&](int id) { return found.count(id) > 0; }),
             lost.end());
  if (!full && !lost.empty() && t_.redetect_on_loss) {
    // Look for the lost tags (and any other) in the whole frame; a detection there beats a
    // flowed position.
    full = true;
    for (auto& [id, d] : DetectScheduled(grey)) found.emplace(id, d);
  }
  if (full) {
    last_full_ = frame;
    past_.back().full = true;
  }

  std::vector<int> newcomers;
  for (const auto& [id, d] : found) {
    auto it = tags_.find(id);
    if (it == tags_.end()) {
      TagState s;
      s.corners = d.corners;
      s.detected = d.corners;
      s.frame = frame;
      tags_[id] = s;
      newcomers.push_back(id);
    } else {
      TagState& s = it->second;
      for (int k = 0; k < 4; ++k) s.velocity[k] = (d.corners[k] - s.corners[k]) / (frame - s.frame);
      s.has_velocity = true;
      s.corners = d.corners;
      s.detected = d.corners;
      s.frame = frame;
      s.flow_frames = 0;
    }
    // The pass that found it (kept when FitKnownTag did, -1).
    auto p = found_pass.find(id);
    if (p == found_pass.end()) {
      tags_[id].pass = 0;
    } else if (p->second >= 0) {
      tags_[id].pass = p->second;
    }
    Emit(frame, id, d.corners, d.center, "detected", d.decision_margin);
  }
  for (const auto& [id, q] : flowed) {
    if (found.count(id) > 0) continue;
    TagState& s = tags_.at(id);
    for (int k = 0; k < 4; ++k) s.velocity[k] = q[k] - s.corners[k];
    s.has_velocity = true;
    s.corners = q;
    s.frame = frame;
    ++s.flow_frames;
    Emit(frame, id, q, QuadCenter(q), "tracked", 0.0);
  }
  for (int id : lost) {
    if (found.count(id) == 0) tags_.erase(id);
  }
  for (int id : newcomers) Backfill(id, frame, found.at(id).corners);

  // Keep the frames flow and the backward search need.
  while (!past_.empty() && past_.front().frame < frame - std::max(1, t_.backfill_frames)) {
    past_.pop_front();
  }
}

void TemporalTracker::Finish() {
  if (past_.empty() || past_.back().full) return;
  PastFrame& last = past_.back();
  last.full = true;
  const int frame = last.frame;
  for (const auto& [id, d] : DetectScheduled(last.grey)) {
    if (last.emitted.count(id) > 0) continue;
    Emit(frame, id, d.corners, d.center, "detected", d.decision_margin);
    TagState s;
    s.corners = d.corners;
    s.detected = d.corners;
    s.frame = frame;
    tags_[id] = s;
    Backfill(id, frame, d.corners);
  }
}

}  // namespace

double AffineMisfitPx(const std::array<cv::Point2d, 4>& from,
                      const std::array<cv::Point2d, 4>& to) {
  cv::Mat A(8, 6, CV_64F, cv::Scalar(0)), b(8, 1, CV_64F);
  for (int k = 0; k < 4; ++k) {
    for (int r = 0; r < 2; ++r) {
      double* row = A.ptr<double>(2 * k + r);
      row[3 * r + 0] = from[k].x;
      row[3 * r + 1] = from[k].y;
      row[3 * r + 2] = 1;
    }
    b.at<double>(2 * k) = to[k].x;
    b.at<double>(2 * k + 1) = to[k].y;
  }
  cv::Mat m;
  if (!cv::solve(A, b, m, cv::DECOMP_SVD)) return std::numeric_limits<double>::infinity();
  const cv::Mat r = A * m - b;
  double worst = 0;
  for (int k = 0; k < 4; ++k)
    worst = std::max(worst, std::hypot(r.at<double>(2 * k), r.at<double>(2 * k + 1)));
  return worst;
}

void TrackCameraTemporal(const std::filesystem::path& video_dir, const std::string& camera,
                         const TrackOptions& options, const AprilTagDetector& detector,
                         const std::atomic<bool>& stop, CameraTrack* out) {
  FrameSource source(video_dir, camera);
  TemporalTracker tracker(camera, options, detector, out);
  for (int frame = 0;; ++frame) {
    if (stop) return;
    cv::Mat grey;  // a new image each frame: the tracker keeps the last few
    const auto t0 = Clock::now();
    const bool more = source.Next(&grey);
    const auto t1 = Clock::now();
    out->decode_s += Seconds(t0, t1);
    const double c1 = ThreadCpuSeconds();
    if (!more) {
      tracker.Finish();
      out->detect_cpu_s += ThreadCpuSeconds() - c1;
      out->detect_s += Seconds(t1, Clock::now());
      break;
    }
    tracker.Process(frame, grey);
    out->detect_cpu_s += ThreadCpuSeconds() - c1;
    out->detect_s += Seconds(t1, Clock::now());
    out->frames = frame + 1;
  }
}

}  // namespace muybridge::tracking::internal

namespace muybridge::tracking {

TemporalOptions FastTemporalOptions() {
  TemporalOptions o;
  o.full_frame_every = 60;
  o.idle_full_frame_every = 6;
  o.idle_full_frame_decimate = 2;
  o.subject_scale = 1;
  o.crop_search = false;
  o.region_every = 2;
  o.region_min_speed_px = 8;
  o.flow_window_px = 15;
  return o;
}

}  // namespace muybridge::tracking
