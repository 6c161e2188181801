// What triangulation leaves: gaps in 3D marker trajectories (filled when short), and the
// 2D observations of tags that only one camera saw (for fitting a skeleton to 2D).
#pragma once

#include <vector>

#include "muybridge/tracking/tracks.h"

namespace muybridge::tracking {

struct GapFillOptions {
  int max_gap_frames = 10;  // longest run of missing frames that is filled
  // Samples on each side of a gap (beyond its two end samples) that shape the cubic, and
  // how far from the gap they may lie (frames).
  int context_samples = 3;
  int max_context_frames = 10;
  bool IsValid(std::string* error) const;
};

// A run of missing frames first..last (inclusive) of one marker (tag corner), with samples
// on both sides.
struct TrajectoryGap {
  int tag = 0;
  int corner = 0;
  int first_frame = 0;
  int last_frame = 0;
  int length() const { return last_frame - first_frame + 1; }
};

struct GapFillSummary {
  long filled_gaps = 0;
  long filled_samples = 0;
  long long_gaps = 0;                   // gaps longer than max_gap_frames, left empty
  long long_gap_samples = 0;            // frames missing in them
  std::vector<TrajectoryGap> unfilled;  // the long gaps, sorted by tag, corner, first frame
};

// Fills, in each (tag, corner) trajectory, every gap of at most max_gap_frames missing
// frames between two samples: a cubic in time through the gap's two end samples, fitted
// by least squares to up to context_samples more samples on each side (a line with none,
// a quadratic with one). Filled rows have filled = true, ncams 0 and reproj_px 0. Frames
// before a trajectory's first sample or after its last are not gaps. Rows already present
// (filled or not) count as samples. The result is sorted by frame, tag, corner.
void FillGaps(std::vector<Marker3d>* markers, const GapFillOptions& options,
              GapFillSummary* summary);

// The rows of `obs` for the (frame, tag) views that fewer than min_cameras distinct cameras
// saw (corners 0-3; with the default, views of exactly one camera): every row of that
// camera's view, centre included, one per corner (`detected` before `tracked`, then the
// larger margin). These are the observations Triangulate cannot use. Sorted by frame,
// camera, tag, corner.
std::vector<Observation2d> SingleViewObservations(const std::vector<Observation2d>& obs,
                                                  int min_cameras = 2);

}  // namespace muybridge::tracking
