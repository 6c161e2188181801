// Subject calibration (issue 5): a real subject differs from the template. CalibrateSubject
// estimates, from the take itself, each segment's length and where each marker sits on its
// segment, by one batch Ceres problem over a well-spread subset of frames:
//
//   unknowns   the poses of the chosen frames (parameterised as the marker solver's),
//              a length scale s_j per joint offset (offset_j = s_j · template offset_j:
//              the offset keeps its template direction), each marker's position on its
//              segment and, optionally, its rotation (a unit quaternion);
//   cost       sum over frames and observed tags rho(sum of weight·|x_model − x_observed|²)
//              (Cauchy, scale robust_scale_m·sqrt(corners): 3 mm, a third of the marker
//              solver's 1 cm, so that a tag's gross errors — 12-34 mm in a few frames of
//              the trial's trunk and neck tags — count little against the few-mm changes
//              a length makes)
//              + the same over the rays of the tags one camera saw (FrameObservations::rays,
//              --fit hybrid): each corner's offset from its ray, a camera's repeated views
//              of a tag counting as one (repeated_view_deg)
//              + length prior      (length_prior_weight · (s_j − 1)·|template offset_j|)²
//              + position prior    (marker_position_prior_weight · |p_m − p_template|)²
//              + rotation prior    (marker_rotation_prior_weight · angle(q_template⁻¹ q_m))².
//
// Scale groups. A segment's size is one unknown: with share_segment_scale every offset leaving
// a segment (its child joints' offsets, which keep their template directions) shares one
// scale, and with mirror_symmetric a left segment shares it with its right mirror (names
// "l?_…"/"r?_…" or "…_l"/"…_r"). A short offset (the horse's 5 cm from trunk to thorax) is
// not observable on its own from a few degrees of motion at its joint; in a group it takes
// the scale that its segment's longer offsets (the hips) determine.
//
// Observability. With a tag on both sides of a joint in varied poses, the joint centre (hence
// the length of the offset to it, and the marker positions relative to it) is determined by
// the relative motion of the two segments; a joint that barely moves in the chosen frames
// leaves its centre (length) trading against the marker positions along the segment, and the
// priors decide. Marker positions on the root segment are only defined up to the root pose
// (a rigid shift of all of them is absorbed by the root translation): the prior fixes that
// gauge. A common rotation of all the tags of a segment is absorbed by its joint angles
// (exactly so on a terminal segment about its joint's axes): estimating tag rotations turns
// that gauge into joint-angle bias (15.7° on the horse's hind hoof), so they are held at the
// template by default. Offsets of joints with no tag on or below them are not observable:
// kept at 1. Each estimated scale gets a standard deviation from the covariance C of the
// solution (ceres::Covariance, residual variance from the final cost) and the priors' share
// of its variance, (C P C)_gg / C_gg with P the priors' part of the Gauss-Newton Hessian: the
// length priors of all groups and the position priors of all markers count, since a length
// whose joint barely moves trades against the positions of the markers beyond it, and then
// those markers' priors decide it. A scale whose prior share is under observable_ratio² is
// "observable" (the data decided it); the others were decided by the priors. (The rotation
// priors of estimate_marker_rotation are not counted.)
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "muybridge/ik/skeleton.h"
#include "muybridge/ik/solver.h"

namespace muybridge::ik {

// Defaults measured on the human-rom trial (90 frames, ring of 8, realistic, subject 10 %
// off, seeds 0-3; worst segment length): 30 frames, robust scale 1 cm, priors 0.3 gave
// 0.49 / 1.87 / 2.36 / 1.85 %; 90 frames 0.28 / 1.35 / 0.34 / 1.36 %; with the 3 mm robust
// scale and priors 0.1 (below) 0.33 / 0.58 / 0.43 / 0.77 %. The same change on the horse
// (standard take, --subject-error 10): worst length 0.89 -> 0.16 %, 0.329° -> 0.322°; on the
// human walk's self-calibration 0.726° -> 0.702°, 4.19 -> 2.84 mm.
struct SubjectCalibrationOptions {
  // Frames used (fewer when the take has fewer usable ones): all of a 90-frame trial. With
  // 30 (farthest-point sampling, below) the 9 cm neck -> head came out 2.36 % off on seed 2,
  // 0.18 % with all 90.
  int frames = 90;
  int min_markers = 4;  // a frame is a candidate with at least this many distinct tags
  double robust_scale_m = 0.003;
  // Prior weights, relative to one corner residual (metres): per metre of length change, per
  // metre of marker displacement, per radian of marker rotation. The priors are centred on a
  // template 10 % off: with 90 frames and the 3 mm scale, the trial's lumbar on seed 1 is
  // 1.04 % off at 0.3 and 0.58 % at 0.1.
  double length_prior_weight = 0.1;
  double marker_position_prior_weight = 0.1;
  double marker_rotation_prior_weight = 0.01;
  bool estimate_marker_rotation = false;  // the gauge above
  bool share_segment_scale = true;
  // A left segment shares its scale with its right mirror (default since the synthetic
  // ground fix: horse 10 % off 0.336° -> 0.329°, human 0.758° -> 0.723°, demo 0.151° -> 0.148°).
  bool mirror_symmetric = true;
  // With share_segment_scale: a marker's position prior is centred on its template position
  // times its segment's scale (the segment's length grows, its markers move out with it, as
  // OpenSim's Scale tool moves them) instead of on the template position.
  bool scale_marker_prior = false;
  double min_scale = 0.6, max_scale = 1.6;  // bounds of every length scale
  // A scale group whose offsets are all shorter than this (metres) keeps the template's
  // length (alone, the horse's 5 cm trunk->thorax offset ran to max_scale, 47 % off). The
  // human's 9 cm neck -> head is estimated (0.18 % off on noiseless markers of the human-rom
  // trial; held at 0.1 m it stayed 5.1 % off).
  double min_length_m = 0.06;
  // The rays of the tags one camera saw (FrameObservations::rays, --fit hybrid) join the fit.
  // Views of a tag that its camera saw from within repeated_view_deg of one direction in the
  // tag's segment frame (by the warm starts) count as one: each of k such views weighs 1/k.
  // Repeated views share their corners' errors, which do not average out: one camera facing
  // the human-rom trial's still right foot saw its toe tag 37 times the same way, and at
  // full weight their rays moved the tag 27 mm (the template was 6 mm off) and turned the
  // walk paired with the trial 7° at the toe; weighted so, the tag is 0.6 mm off. 0: off.
  double repeated_view_deg = 5;
  bool estimate_uncertainty = true;  // length_sigma, length_observable
  double observable_ratio = 0.5;     // observable: priors' share of the variance < ratio²
  int max_iterations = 100;
  int num_threads = 1;
  bool IsValid(std::string* error) const;
};

struct SubjectCalibrationSummary {
  int iterations = 0;
  double initial_cost = 0, final_cost = 0;
  std::vector<int> frames_used;        // frame numbers (FrameObservations::frame)
  std::vector<double> length_scale;    // per joint: found scale of its offset (1: root, fixed)
  std::vector<char> length_estimated;  // per joint: 1 when its scale was a free unknown
  std::vector<int> length_group;       // per joint: the joint whose scale it shares (-1: none)
  // Per joint with an estimated scale: the scale's standard deviation (fraction; 0 when not
  // computed), whether the data (not the priors) decided it, and the priors' share (1 when
  // not computed).
  std::vector<double> length_sigma;
  std::vector<char> length_observable;
  std::vector<double> length_prior_share;  // per joint: the priors' share of its variance (0-1)
  std::vector<double> marker_shift_m;      // per marker: |p_found − p_template|
  std::string message;                     // Ceres' termination message
  std::string BriefReport() const;
};

// Indices into `frames` of up to `count` frames chosen for pose diversity among those with at
// least `min_markers` distinct usable tags: farthest-point sampling on the poses' rotational
// DOFs (root orientation and joint angles), starting from the candidate farthest from their
// mean. Returned in increasing order.
std::vector<int> SelectCalibrationFrames(const Skeleton& s,
                                         const std::vector<FrameObservations>& frames,
                                         const std::vector<Eigen::VectorXd>& poses, int count,
                                         int min_markers);

// The calibrated subject: the template with its offsets scaled and its markers moved (and
// turned). `initial_poses` holds a warm start per frame (same length as `frames`: usually a
// marker solve with the template; unsolved frames may hold an empty vector and are skipped).
// Throws Error when no frame is usable. Bodies (Box) are left as they are.
Skeleton CalibrateSubject(const Skeleton& templ, const std::vector<FrameObservations>& frames,
                          const std::vector<Eigen::VectorXd>& initial_poses,
                          const SubjectCalibrationOptions& options,
                          SubjectCalibrationSummary* summary);

}  // namespace muybridge::ik
