// 2D tracks and 3D marker trajectories: detection over a whole take, tracks2d.csv,
// triangulation, markers3d.csv and markers.trc (DESIGN.md §5).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "muybridge/capture/camera.h"
#include "muybridge/tracking/apriltag.h"

namespace muybridge::tracking {

// One row of tracks2d.csv.
struct Observation2d {
  int frame = 0;
  std::string camera;
  int tag = 0;
  int corner = 0;                   // 0-3, or -1 for the centre
  double u = 0, v = 0;              // OpenCV pixels
  std::string source = "detected";  // or "tracked"
  double margin = 0;                // decision margin of the detection
};

// Rows sorted by frame, camera, tag, corner; written atomically.
void WriteTracks2dCsv(const std::filesystem::path& path, const std::vector<Observation2d>& obs);
std::vector<Observation2d> ReadTracks2dCsv(const std::filesystem::path& path);

// One view (frame, camera, tag) of a synthetic take's truth/tracks2d.csv: whether it counts
// as visible, and the true pixels of the corners it lists (0-3, -1 the centre).
struct TruthView {
  bool visible = false;
  std::map<int, Eigen::Vector2d> corners;
};
using ViewKey = std::tuple<int, std::string, int>;  // frame, camera, tag
// Reads truth/tracks2d.csv (columns frame, camera, tag, corner, u, v, visible); throws Error
// naming the file for a missing column or a bad number.
std::map<ViewKey, TruthView> ReadTruthTracks2d(const std::filesystem::path& path);

// Checks that reject detections which cannot be a tag seen whole: cut by the image border,
// not a convex quad wound as a tag is, too small, too long and thin, or too skewed. Off by
// default (today's output); TrackOptions::filter.enabled turns it on.
struct DetectionFilter {
  bool enabled = false;
  // Cut by the border: the tag with its white border (the quad grown about its centre by
  // 1 + white_border, 2/8 for tag36h11's one cell on each side of 8) comes closer than
  // border_px to the image edge. (A tag whose black square touches the edge can still be
  // decoded, with corners several pixels off.)
  double border_px = 2.0;
  double white_border = 0.25;
  double min_area_px2 = 100;  // quad area; the detector's smallest tags are ~16 px across
  double max_edge_ratio = 8;  // longest over shortest edge (a tag at 75° to the view: ~3.9)
  double min_angle_deg = 20;  // smallest interior angle (skew)
  bool IsValid(std::string* error) const;
};

// Why `d` fails `filter` in an image whose pixels span [0, size.width-1] ×
// [0, size.height-1] in d's coordinates: "border" (cut by the image border), "winding" (not
// convex, self-crossing or mirrored), "area", "edge_ratio", "angle"; empty when it passes.
// Ignores filter.enabled.
std::string RejectReason(const TagDetection& d, const cv::Size& size,
                         const DetectionFilter& filter);

// Temporal tracking (TrackOptions::temporal), per camera and frame: every tag followed has
// its last corners and velocity; it is looked for at its predicted corners (FitKnownTag,
// with fitted edges), else detected in a crop around them (scaled up when small, retried on
// the other encoding); full-frame passes run on a schedule and on the last frame, each with
// the region around the subject searched again scaled up, for newcomers; a tag found late is
// searched for backwards in the kept previous frames; a tag that detection misses (motion
// blur, a passing occlusion) is followed by pyramidal Lucas-Kanade optical flow from the
// previous frame for a few frames, forward-backward checked (edges re-fitted with
// fit_edges_linear), giving rows with source "tracked" and margin 0. Deterministic: nothing
// depends on threads or timing. Measured on realistic 6-camera leg takes (one thread, with
// DetectorOptions::fit_edges_linear and the filter): 800×600, detection_rate 0.981 instead
// of 0.911 (full-frame, today's options) at a quarter of the detection time; 1280×720,
// 0.997 instead of 0.929 (tracked_fraction 0.002), detection 4.4× faster.
struct TemporalOptions {
  int full_frame_every = 30;  // full-frame detection at least every N frames, and on the last
  // While a camera follows no tag (the subject not yet in its view), a full-frame pass at
  // least every this many frames (0: full_frame_every only). Measured: see region_every.
  int idle_full_frame_every = 0;
  // Those idle passes first find quads at this quad_decimate (0: as full_frame_decimate, no
  // second pass), a probe for the subject's coming; when that finds a tag, the frame is
  // searched again as a full-frame pass.
  double idle_full_frame_decimate = 0;
  // With DetectorOptions::fit_edges_linear (the corners are fitted edges either way), a tag
  // followed is first looked for without the detector: FitKnownTag from its predicted
  // corners (search verify_search_px), its cells read against its known code (at most
  // max_hamming wrong, contrast at least verify_min_contrast grey levels). The detector's
  // crops only for the tags this misses.
  bool verify_known = true;
  double verify_search_px = 3;
  double verify_min_contrast = 20;
  // A tag that flow follows is looked for again by FitKnownTag from its flowed corners: when
  // its code reads there, the view is a detection (with fitted edges), not `tracked`. Horse
  // ring (8 cameras, realistic): detection_rate 0.887 -> 0.919, tracked_fraction 0.043 -> 0.012.
  bool verify_flowed = true;
  // With verify_known and verify_flowed, a tag not read at its predicted corners is read at
  // the corners flow gives before any crop is searched by the detector (which then searches
  // only for the tags neither reads). Off: measured no faster (demo take, detection CPU 4.16
  // s against 4.22 s) and detection_rate 0.976 instead of 0.977 (with guided detection).
  bool flow_before_crops = false;
  // The detector in crops around followed tags (forwards and backwards) that FitKnownTag
  // does not read; false (with verify_known): only FitKnownTag and flow follow tags, and
  // the detector runs in full-frame passes only (faster, fewer tags: see README).
  bool crop_search = true;
  // Cells of the code (with its borders: 100 for tag36h11) FitKnownTag may read wrong; -1:
  // DetectorOptions::max_hamming. A tag followed is where it is predicted, so a few misread
  // cells of a small or blurred tag (2 px a cell) are no risk of a wrong id: content that is
  // not the tag reads about half its cells wrong.
  int verify_max_errors = 3;
  // Crop around a predicted tag: its bounding box grown by roi_margin_px + roi_margin_speed ·
  // (fastest corner's predicted motion, px/frame) + roi_margin_fraction · (box's larger side);
  // a tag without a velocity yet counts as moving unknown_speed_px per frame.
  double roi_margin_px = 8;
  double roi_margin_speed = 0.5;
  double roi_margin_fraction = 0.1;
  double unknown_speed_px = 8;
  int roi_min_size_px = 40;  // smallest crop side
  // A tag not found in its crop is looked for again, while it is not found: scaled up by
  // roi_scale when its shortest edge is below roi_scale_below_px
  // (AprilTagDetector::DetectScaled: small tags are found far more often at 2); then, with
  // retry_other_encoding, linearize_srgb and fit_edges_linear, with quads found on the
  // linearized frame at 1 and (small ones) at roi_scale. Full-frame passes are scaled by
  // full_frame_scale.
  double roi_scale = 2.0;
  double roi_scale_below_px = 32;
  bool retry_other_encoding = true;
  double full_frame_scale = 1.0;
  // Full-frame passes find quads at this quad_decimate (0: DetectorOptions::quad_decimate).
  // At 2 with full_frame_every 8 and subject_other_encoding off, demo take (horse ring,
  // guided detection after): 1.4x faster than full-frame detection, detection_rate 0.895
  // against 0.883; the standard line take loses small newcomers (0.793 against 0.881).
  double full_frame_decimate = 0;
  // After each full-frame pass, the box around the tags known or found, grown on each side
  // by subject_grow times its larger side, is searched again at subject_scale (new tags of
  // the subject appear near its others; a small one is missed at full_frame_scale). Skipped
  // when it would cost more than the frame at scale 1, or with subject_scale <=
  // full_frame_scale.
  double subject_scale = 2.0;
  double subject_grow = 0.25;
  // Every region_every frames after a full-frame pass (0: never), the box around the crops
  // of the tags followed, grown by subject_grow, is searched at scale 1 before the per-tag
  // crops (which then look only for the tags it missed): newcomers near the subject are
  // found in the frame they appear, not at the next full-frame pass. Measured with
  // muybridge_track_bench (one thread, thread CPU on a loaded machine, guided detection
  // without chasing), full_frame_every 30, region_every 2, idle_full_frame_every 6,
  // subject_scale 1 against the pipeline's defaults (full_frame_every 4, none of these):
  // standard line take 0.958 of visible views at 5.8 s against 0.959 at 7.5 s (full-frame
  // detection 0.898 at 9.8 s); demo take 0.976 at 4.3 s against 0.973 at 3.5 s (full-frame
  // 0.879 at 3.2 s). Not the default: slower on the ring, where the horse fills the view.
  // The same with crop_search off: standard take 0.920 at 3.0-4.2 s over runs (1.8-3.2x
  // faster than full-frame detection, no loss), demo take 0.956 at 2.1 s (1.4x).
  int region_every = 0;
  // A camera's region pass is skipped (the per-tag crops search alone) when its region
  // covers more than this fraction of the image: a subject that fills the view makes a
  // region pass cost about a full-frame pass. Outside (0, 1): never skipped. Measured with
  // muybridge_track_bench (one run each, region_every 2, idle every 6 at decimate 2,
  // subject_scale 1, crop_search off, full_frame_every 60, no chasing): human ring 3.55x at
  // 0.25 (no region pass left), 3.56x at 0.35, 2.17x at 0.45, 1.79x at 0.5, all without
  // loss; the standard line take loses views at 0.25 (0.658 of visible views against 0.898
  // full-frame) and 0.4 (0.757): no one value serves both, so not used by default.
  double region_max_fraction = 0;
  // A camera's region pass runs only while its tags move fast: the median over the tags
  // followed (with a velocity) of their fastest corner's motion is at least this many px
  // per frame (0: always). A subject that crosses the view fast brings new tags into it
  // and outruns the predicted corners, and region passes find them; a slow one keeps its
  // tags, and its newcomers are found by the next full-frame pass and searched backwards.
  // Median speeds: standard line take 35 px/frame, human ring 1.4. Measured: see
  // FastTemporalOptions.
  double region_min_speed_px = 0;
  // The region passes find quads at this quad_decimate (0: DetectorOptions::quad_decimate).
  double region_decimate = 0;
  // The subject region also with quads found on the linearized frame (as
  // retry_other_encoding).
  bool subject_other_encoding = true;
  // Crops that cost more than this fraction of the frame (pixels × scale²): a full-frame
  // pass instead.
  double roi_max_area_fraction = 0.5;
  int flow_window_px = 21;      // cv::calcOpticalFlowPyrLK window side
  int flow_levels = 3;          // pyramid levels above the base
  double flow_max_fb_px = 2.0;  // forward-backward disagreement allowed per corner
  // A flowed quad whose corners moved, from the quad they were flowed from, by more than
  // this (pixels) off the affine map that best explains all four is lost, not tracked (0:
  // no check). A tag a few dozen pixels wide, metres away, moves between frames by an
  // affine map (weak perspective); one corner that the flow lost is not.
  double flow_max_affine_px = 1.0;
  int max_flow_frames = 5;      // consecutive frames a tag may be followed by flow
  // A flowed quad whose edges or diagonals differ from the tag's last detected quad by more
  // than this fraction is lost, not tracked (0: no check). Standard take at 0.15 with
  // max_flow_frames 30: tracked corners 2.0 px RMS instead of 6.0, detection_rate (guided
  // after) 0.958 instead of 0.960; not yet measured end to end, so off.
  double flow_max_shape_change = 0;
  // A tag that neither its crop nor flow finds is searched for in a crop whose margin is
  // this many times larger (at scale 1; 1: not), then (redetect_on_loss) by a full-frame
  // pass in that frame. Lost tags come back at the next full-frame pass, and the frames
  // between are searched backwards.
  double lost_search_widen = 2;
  bool redetect_on_loss = false;
  // Previous frames searched for a tag found late (kept in memory: this many frames per
  // camera being tracked).
  int backfill_frames = 30;
  bool IsValid(std::string* error) const;
};

// The fast preset (`track --fast`, `process --fast`, `muybridge_track_bench --fast`; meant
// with DetectorOptions::fit_edges_linear, the filter on, and guided detection without
// chasing, GuidedOptions::chase_frames 0): full-frame passes every 60 frames, idle ones
// every 6 probed at quad_decimate 2, no subject region, no detector in per-tag crops
// (FitKnownTag and flow follow tags), a region pass every 2 frames while the tags followed
// move at least 8 px per frame, a 15 px flow window. Measured with muybridge_track_bench
// --fast (see README's track paragraph for the figures).
TemporalOptions FastTemporalOptions();

struct TrackOptions {
  DetectorOptions detector;
  int threads = 2;           // cameras decoded and detected in parallel, one detector each
  std::set<int> accept_ids;  // tag ids to keep (from subject.json); others are rejected
  DetectionFilter filter;    // geometry checks (off by default)
  bool temporal = false;     // temporal tracking (below); off: full-frame on every frame
  TemporalOptions temporal_options;
  bool IsValid(std::string* error) const;
};

struct TrackTiming {
  double decode_s = 0;  // summed over threads
  double detect_s = 0;  // summed over threads (temporal: everything but decoding)
  // detect_s as CPU time of the threads that did it (a fairer measure on a busy machine).
  double detect_cpu_s = 0;
  double wall_s = 0;
  // Temporal tracking's share of detect_cpu_s (thread CPU time): full-frame passes, crop
  // passes (the backward search included), the subject region searched after full-frame
  // passes, FitKnownTag at predicted or flowed corners, and optical flow.
  double full_frame_s = 0;
  double roi_s = 0;
  double subject_s = 0;
  double region_s = 0;  // TemporalOptions::region_every's passes
  double verify_s = 0;
  double flow_s = 0;
};

struct TrackSummary {
  int cameras = 0;
  int frames = 0;              // the largest frame count over cameras
  long detections = 0;         // tag detections kept (views with source "detected")
  long rejected = 0;           // detections with ids not accepted
  long rejected_geometry = 0;  // detections failing the DetectionFilter
  // Temporal tracking only (0 otherwise):
  long tracked = 0;            // views followed by optical flow (source "tracked")
  long backfilled = 0;         // detections found by searching previous frames backwards
  long verified = 0;           // detections by FitKnownTag (TemporalOptions::verify_known)
  long verified_flowed = 0;    // of those, from flowed corners (TemporalOptions::verify_flowed)
  long full_frame_passes = 0;  // full-frame detections (image × camera)
  long roi_passes = 0;         // crop detections
  long region_passes = 0;      // TemporalOptions::region_every's region detections
  TrackTiming timing;
};

// Detects tags in every frame of every camera (capture::FrameSource under video_dir),
// in parallel over cameras (one detector per worker thread). Each kept detection gives
// five rows (corners 0-3 and the centre, -1), source "detected"; frames are numbered from
// 0 in each camera's own clock; a tag id found twice in one image keeps the detection with
// the larger margin. With options.temporal, tags followed by optical flow give five rows
// with source "tracked" and margin 0 (the centre: where the diagonals cross). The result is
// sorted by frame, camera, tag, corner and does not depend on the thread count. Throws
// Error naming the file for a missing or broken video (rethrown in the calling thread).
std::vector<Observation2d> TrackTake(const std::filesystem::path& video_dir,
                                     const std::vector<std::string>& cameras,
                                     const TrackOptions& options, TrackSummary* summary);

// One row of markers3d.csv.
struct Marker3d {
  int frame = 0;
  int tag = 0;
  int corner = 0;                               // 0-3
  Eigen::Vector3d x = Eigen::Vector3d::Zero();  // metres, world
  int ncams = 0;
  double reproj_px = 0;  // RMS reprojection error over the cameras used
  bool filled = false;
};

struct TriangulationOptions {
  int min_cameras = 2;  // distinct cameras a corner sample needs
  // A camera whose reprojection error exceeds max(outlier_px, outlier_factor · median) is
  // left out and the point re-solved (while at least min_cameras remain). Precisely: when
  // some view is off by more than outlier_px, the point is re-started from the largest set
  // of views that agree within outlier_px with a two-view point, views are set aside one at
  // a time (the one whose removal fits the rest best) while one is still off by more than
  // outlier_px, and every view set aside that lies within max(outlier_px, outlier_factor ·
  // median of the kept views' errors) of the final point is taken back.
  double outlier_px = 2.0;  // pixels
  double outlier_factor = 4.0;
  // Points whose final RMS reprojection error exceeds this (pixels) are dropped.
  double max_reproj_px = 3.0;
  // Weight of a `tracked` view (followed by optical flow) against a `detected` one in the
  // linear solution and the refinement (0..1]; outlier tests and reported errors stay in
  // plain pixels. Measured on a realistic 800×600 leg take (tracked corners 0.6 px RMS off,
  // detected 0.17 px): 3D RMSE over the samples full-frame tracking gives 0.71 mm at
  // weight 1, 0.58 mm at 0.25 (0.62 mm from full-frame tracks). use_tracked false ignores
  // tracked rows: fewer samples, but none that only tracked views give (those are worse:
  // 0.9 mm RMSE over all samples with them, 0.6 mm without).
  double tracked_weight = 0.25;
  bool use_tracked = true;
  bool IsValid(std::string* error) const;
};

struct TriangulationSummary {
  long points = 0;         // corner samples triangulated
  long dropped = 0;        // samples with >= min_cameras that failed
  long outlier_views = 0;  // views left out as outliers
  long single_view = 0;    // corner samples seen by exactly one camera (not triangulated)
  double reprojection_rms_px = 0;
  double seconds = 0;
};

// Triangulates every (frame, tag, corner 0-3) seen by at least min_cameras cameras:
// N-view DLT on undistorted normalized coordinates, refined by minimizing reprojection
// error, outlier cameras left out. Multiple rows of one camera for one sample: `detected`
// wins over `tracked`, then the larger margin; `tracked` views weigh tracked_weight. Samples
// seen by one camera only are counted (single_view) and left to SingleViewObservations
// (trajectories.h); gaps are filled by FillGaps. Throws Error for a camera not in the rig.
// Output sorted by frame, tag, corner; deterministic whatever the thread count.
std::vector<Marker3d> Triangulate(const Rig& rig, const std::vector<Observation2d>& obs,
                                  const TriangulationOptions& options,
                                  TriangulationSummary* summary);

// The tag's own geometry as a check on triangulated corners: the four corners of one tag
// in one frame are a square of known edge (corners k and k+1 mod 4 an edge apart, k and
// k+2 a diagonal). A corner whose distance to another corner of its square is off by more
// than max(min_tolerance_m, tolerance_fraction · edge) is dropped, the worst first, until
// the rest agree; two corners that disagree are both dropped (neither can be told right).
// A view that is off along the other camera's epipolar line passes the reprojection test
// but not this one. On realistic horse ring takes (8 cameras; 2 views for 45 % of the
// samples): marker RMSE 2.96 mm unchecked and 1.70 mm at a tolerance of 10 % of the edge on
// one; 2.01 mm at 10 % and 1.71 mm at 5 % (2.3 % of the samples dropped) on the demo's.
struct SquareCheckOptions {
  double tolerance_fraction = 0.05;  // of the tag's edge
  double min_tolerance_m = 0.003;
  bool IsValid(std::string* error) const;
};
struct SquareCheckSummary {
  long checked = 0;  // corner samples of tags with a known edge
  long dropped = 0;
};
// `edge_m`: the black square's edge per tag id; samples of other tags and filled samples
// are kept unchecked. Keeps the order of `markers`.
void DropOffSquareCorners(std::vector<Marker3d>* markers, const std::map<int, double>& edge_m,
                          const SquareCheckOptions& options, SquareCheckSummary* summary);

// Rows sorted by frame, tag, corner; metres with 10 significant digits; atomic.
void WriteMarkers3dCsv(const std::filesystem::path& path, const std::vector<Marker3d>& markers);
std::vector<Marker3d> ReadMarkers3dCsv(const std::filesystem::path& path);
// OpenSim TRC (millimetres): one marker per tag corner that occurs, named "tag<id>_c<k>",
// sorted by tag and corner; max(num_frames, last frame + 1) rows; Frame# counts from 1 and
// Time is frame / fps with frames from 0; empty cells where a marker is missing.
void WriteTrc(const std::filesystem::path& path, const std::vector<Marker3d>& markers, double fps,
              int num_frames);

}  // namespace muybridge::tracking
