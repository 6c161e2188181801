// Cameras that were not in sync: a constant frame offset per camera, found from the 2D
// tracks and a calibrated rig, and the tracks renumbered into the reference clock.
//
// Meaning (DESIGN.md §4, offsets.json): frame i of a camera's video shows the scene at
// reference frame i + offset. The reference camera has offset 0.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "muybridge/capture/camera.h"
#include "muybridge/tracking/tracks.h"

namespace muybridge::tracking {

struct FrameOffsetSummary {
  std::string reference;  // the camera whose clock the offsets are in
  // Per camera but the reference: its score at the chosen offset against all the others,
  // the best other offset's score (pixels; see EstimateFrameOffsets), and the samples
  // scored. Cameras that share too few samples with the others keep offset 0 and are
  // listed in `unresolved`.
  std::map<std::string, double> cost_px;
  std::map<std::string, double> runner_up_px;
  std::map<std::string, long> pairs;
  std::vector<std::string> unresolved;
};

// Estimates each camera's constant frame offset relative to the rig's first camera that has
// observations (the reference), within -max_offset..max_offset (when every camera's offset
// from some true clock lies within ±M, relative offsets need max_offset = 2M). Uses the
// `detected` corner rows (0-3) and the calibrated rig. A camera's score at an offset: each
// of its corner samples is compared with the same tag corner at the same reference frame in
// the other cameras: the point triangulated (linear, undistorted) from at least two of them
// is projected into it, and the distance in pixels, capped at 3 px, is averaged (a mean, so
// that a subset of cameras at a wrong offset shows; capped, so that stray detections count
// little). With fewer than min_pairs such samples, the symmetric epipolar distance to each
// other camera is used instead (two views only see motion across epipolar lines, which for a
// ring of cameras at one height and a walking subject is little). The reference and the two
// cameras sharing most with it are solved jointly; then, greedily, the camera with most
// samples next; then single cameras are moved, and every camera solved after some step is
// shifted together, while the pooled score of all cameras improves. Ties go to the smaller
// |offset|. Moving tags are needed: a still scene fits every offset. Throws Error for a
// camera not in the rig.
std::map<std::string, int> EstimateFrameOffsets(const Rig& rig,
                                                const std::vector<Observation2d>& obs,
                                                int max_offset, FrameOffsetSummary* summary,
                                                int min_pairs = 20);

// Renumbers observations into reference frames: frame + offsets[camera] (cameras not in
// the map keep their frames). Rows that land before frame 0, or at num_frames or later
// when num_frames > 0, are dropped. Sorted by frame, camera, tag, corner.
std::vector<Observation2d> ApplyFrameOffsets(const std::vector<Observation2d>& obs,
                                             const std::map<std::string, int>& offsets,
                                             int num_frames = -1);

// offsets.json: {"cam00": 0, "cam01": -2, ...}; written atomically.
void WriteFrameOffsets(const std::filesystem::path& path,
                       const std::map<std::string, int>& offsets);
std::map<std::string, int> ReadFrameOffsets(const std::filesystem::path& path);

}  // namespace muybridge::tracking
