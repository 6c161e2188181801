// Multi-view guided detection: a tag that some cameras found and another did not is
// triangulated from those, projected into the other camera, and looked for there by its known
// code (FitKnownTag). Small and steeply turned tags that the detector cannot find on its own
// (2 px a cell, blurred) read reliably from a prediction within a pixel or two.
#pragma once

#include <filesystem>
#include <map>
#include <string>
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
  bool IsValid(std::string* error) const;
};

struct GuidedSummary {
  long requests = 0;          // views looked for
  long found = 0;             // of those, verified: new `detected` views
  long replaced_tracked = 0;  // found views that had only `tracked` rows (those are dropped)
  double decode_s = 0;        // summed over threads
  double search_s = 0;        // triangulation, projection and FitKnownTag, summed
  double search_cpu_s = 0;    // search_s as CPU time of the threads that did it
  double wall_s = 0;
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

}  // namespace muybridge::tracking
