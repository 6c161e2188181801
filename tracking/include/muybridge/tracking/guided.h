// Multi-view guided detection: a tag that some cameras found and another did not is
// triangulated from those, projected into the other camera, and looked for there by its known
// code (FitKnownTag). Small and steeply turned tags that the detector cannot find on its own
// (2 px a cell, blurred) read reliably from a prediction within a pixel or two.
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "muybridge/capture/camera.h"
#include "muybridge/tracking/tracks.h"

namespace muybridge::tracking {

struct GuidedOptions {
  // Views (camera, frame, tag) of a tag whose 4 corners were triangulated (from `detected`
  // views and, weighted as TriangulationOptions::tracked_weight, `tracked` ones) are looked
  // for when the projected tag lies inside the image by border_px, its shortest projected
  // edge is at least min_edge_px and it faces the camera within max_view_angle_deg.
  double min_edge_px = 12;
  double max_view_angle_deg = 80;
  double border_px = 4;
  // Also from the tag's corners interpolated between the nearest triangulated frames at most
  // this many frames before and after (0: the same frame only).
  int max_interpolate_frames = 2;
  // A view is also looked for from its camera's own detections of the tag before and after
  // it, at most this many frames away, interpolated (0: not).
  int max_interpolate_frames_2d = 3;
  // FitKnownTag's search (px) and acceptance: at most max_errors cells wrong of the code with
  // its borders (100 for tag36h11), contrast at least min_contrast grey levels. Where the
  // other cameras place the tag, content that is not the tag reads about half its cells
  // wrong. Horse ring: detection_rate 0.940 at 1, 0.945 at 3 (search 3 px). The prediction
  // from the other cameras is within a pixel: a short search keeps the edge fit off the
  // neighbouring tags' edges (0.945 at 3 px, 0.950 at 2, 0.952 at 1.5 and 1).
  double search_px = 1.5;
  int max_errors = 3;
  double min_contrast = 20;
  // Rounds: each triangulates again with the views found by the one before.
  int rounds = 2;
  // Chasing (ChaseMissingViews, after the rounds): a view of a tag that its camera detected
  // within chase_frames frames before or after it, but not in it, is looked for from there
  // (0: not). The prediction (constant velocity from the two nearest detections, and the
  // neighbouring frame's quad followed by optical flow) is read by FitKnownTag (search
  // chase_search_px), else the detector runs in a tight crop around it (the quad's box grown
  // by chase_crop_grow times its larger side + 6 px) at scale 1 and chase_scale, on both
  // encodings: small tags next to dark surroundings are found in a tight crop and missed in
  // a frame or a wide crop. Only the tag's own id, within chase_max_offset times its size of
  // the prediction, is taken. Views read by FitKnownTag may lie closer to the image border
  // than the geometry filter allows: their black square's corners chase_border_px inside
  // (detections too, when their code read with no bit corrected).
  // Standard take (line rig, 12 cameras, realistic), on the tracks temporal tracking and the
  // guided rounds give: detection_rate 0.958 -> 0.977 at chase_frames 4 (1640 views
  // searched, 1.5 s CPU; temporal detection took 8.6 s), 0.978 at 8 (2590 views, 3.0 s).
  // Scale 1 and the other encoding as well found no more views at twice the cost.
  int chase_frames = 4;
  double chase_search_px = 3;
  double chase_crop_grow = 0.75;
  double chase_scale = 2;
  double chase_max_offset = 0.5;
  double chase_border_px = 1.5;
  // DetectAtPredictedViews: also the chase's crop detection where the code does not read at
  // the predicted corners. Standard take, predictions from the solved skeleton: 160 views
  // found without it (0.26 s CPU), 159 with it (3.2 s).
  bool predicted_detect = false;
  bool IsValid(std::string* error) const;
};

struct GuidedSummary {
  long requests = 0;          // views looked for
  long found = 0;             // of those, verified: new `detected` views
  long replaced_tracked = 0;  // found views that had only `tracked` rows (those are dropped)
  double decode_s = 0;        // summed over threads
  double search_s = 0;        // triangulation, projection and FitKnownTag, summed
  double search_cpu_s = 0;    // search_s as CPU time of the threads that did it (with chase)
  double wall_s = 0;
  long chase_requests = 0;         // views searched by ChaseMissingViews
  long chase_found = 0;            // of those, found (new `detected` views; counted in `found` too)
  long chase_near_border = 0;      // of those, read by FitKnownTag inside the filter's border
  double chase_cpu_s = 0;          // ChaseMissingViews' search (decoding excluded), CPU, summed
  long predicted_requests = 0;     // views searched by DetectAtPredictedViews
  long predicted_found = 0;        // of those, found (new `detected` views)
  long predicted_near_border = 0;  // of those, inside the filter's border (as chase_near_border)
  double predicted_cpu_s = 0;      // DetectAtPredictedViews' search (decoding excluded), CPU
};

// Looks again for the views `obs` misses (see GuidedOptions) in the videos under video_dir
// and returns `obs` with the views found added as `detected` rows (five each, margin as
// FitKnownTag's) and any `tracked` rows of those views removed; sorted by frame, camera, tag,
// corner. `obs` is numbered in the reference clock: frame f of camera c is video frame
// f - offsets[c] (cameras not in `offsets` have 0). `track` gives the tag family, whether
// frames are sRGB-encoded (detector.linearize_srgb), the accepted ids, the geometry filter
// (when enabled) and the thread count (cameras in parallel). Deterministic whatever the thread
// count. Throws Error naming the file for a video that cannot be read.
std::vector<Observation2d> GuidedDetect(const Rig& rig, const std::filesystem::path& video_dir,
                                        const std::vector<std::string>& cameras,
                                        const std::vector<Observation2d>& obs,
                                        const std::map<std::string, int>& offsets,
                                        const TrackOptions& track, const GuidedOptions& options,
                                        GuidedSummary* summary);

// Looks for the views of tags that their camera detected in nearby frames but not in them
// (GuidedOptions::chase_*), frame by frame forwards, and backwards from each new detection
// through the frames kept (chase_frames of them): a view found there seeds the next. Returns
// `obs` with the views found added as `detected` rows (margin as FitKnownTag's or the
// detector's) and their `tracked` rows removed, sorted by frame, camera, tag, corner. Frames
// and offsets as GuidedDetect (cameras without a video are skipped); cameras in parallel
// (track.threads), deterministic. Adds its
// counts to `summary` (optional). Throws Error naming the file for a video that cannot be
// read.
std::vector<Observation2d> ChaseMissingViews(const std::filesystem::path& video_dir,
                                             const std::vector<std::string>& cameras,
                                             const std::vector<Observation2d>& obs,
                                             const std::map<std::string, int>& offsets,
                                             const TrackOptions& track,
                                             const GuidedOptions& options, GuidedSummary* summary);

// Model-guided detection: where a model (the solved skeleton, say) places a tag, it is looked
// for as the chase looks: FitKnownTag from the predicted corners (chase_search_px, max_errors,
// min_contrast; near the border as chase_border_px), and with predicted_detect the detector
// in a tight crop around them; only the tag's own id, its code read. This finds the
// views that neither the other cameras (the tag triangulated) nor the camera's own nearby
// frames (the chase) can predict: a tag seen by fewer than two cameras, away from its own
// detections for more than chase_frames.

// One view to look for: tag `tag`'s black-square corners (DESIGN.md §2 order) predicted in
// `camera`'s image at reference frame `frame`.
struct PredictedView {
  int frame = 0;
  std::string camera;
  int tag = 0;
  std::array<cv::Point2d, 4> corners;
};

// World corners (DESIGN.md §2 order) of tags, keyed by (reference frame, tag).
using PredictedTags = std::map<std::pair<int, int>, std::array<Eigen::Vector3d, 4>>;

// The views of `tags` in the rig's `cameras` that GuidedDetect would look for: the tag faces
// the camera within max_view_angle_deg, lies inside the image by border_px and its shortest
// projected edge is at least min_edge_px. Sorted by camera (as listed), frame, tag. Throws
// Error for a camera not in the rig.
std::vector<PredictedView> ProjectPredictedTags(const Rig& rig,
                                                const std::vector<std::string>& cameras,
                                                const PredictedTags& tags,
                                                const GuidedOptions& options);

// Looks for the `views` that `obs` has no `detected` row of (ids outside track.accept_ids,
// when it is not empty, and cameras not in `cameras` are skipped) in the videos under
// video_dir, at their predicted corners. Returns `obs` with the views found added as
// `detected` rows (margin as FitKnownTag's or the detector's) and their `tracked` rows
// removed, sorted by frame, camera, tag, corner. Frames, offsets and threads as
// ChaseMissingViews; deterministic. Adds its counts to `summary` (optional, predicted_*).
// Throws Error naming the file for a video that cannot be read.
std::vector<Observation2d> DetectAtPredictedViews(
    const std::filesystem::path& video_dir, const std::vector<std::string>& cameras,
    const std::vector<Observation2d>& obs, const std::vector<PredictedView>& views,
    const std::map<std::string, int>& offsets, const TrackOptions& track,
    const GuidedOptions& options, GuidedSummary* summary);

}  // namespace muybridge::tracking
