// Glue for `solve --fit 2d` and `solve --calibrate-subject` (issue 5), called by RunSolve and
// by the fit2d_compare driver: observations read from a results folder, the fit to 2D tag
// corners, and the subject calibration with its report against truth/subject.json.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "muybridge/capture/camera.h"
#include "muybridge/ik/fit2d.h"
#include "muybridge/ik/skeleton.h"
#include "muybridge/ik/solver.h"
#include "muybridge/ik/subject_calibration.h"

namespace muybridge::app {

// markers3d.csv as per-frame IK observations (frames 0..frames-1; gap-filled samples left
// out), as RunSolve builds them.
std::vector<ik::FrameObservations> ReadMarkerFrames(const std::filesystem::path& markers3d_csv,
                                                    const ik::Skeleton& subject, int frames);
// tracks2d.csv (reference clock) as per-frame 2D corner observations: corners 0-3 of the
// subject's tags in the rig's cameras; "tracked" rows weight 0.5, centres left out.
std::vector<ik::FrameObservations2d> ReadCornerFrames(const std::filesystem::path& tracks2d_csv,
                                                      const ik::Skeleton& subject, const Rig& rig,
                                                      int frames);

// The fit to 2D over the take, started (and restarted after flagged frames) from the
// triangulated markers. FrameResult::rms_m/max_m are replaced by the solved pose's 3D
// residuals against the triangulated markers (metres, as ik_residuals.csv wants them) where
// the frame has any; the reprojection figures are in FrameResult::cost's units (px²).
std::vector<ik::FrameResult> SolveFit2d(const ik::Skeleton& subject, const Rig& rig,
                                        const std::vector<ik::FrameObservations2d>& corners,
                                        const std::vector<ik::FrameObservations>& markers,
                                        ik::IkSummary* summary);

// The subject estimated from the take: a per-frame solve of the triangulated markers with
// `templ` (Ceres, default options) gives the warm starts, then ik::CalibrateSubject with
// default options fits the markers and any rays (--fit hybrid's single views) of `markers`.
ik::Skeleton EstimateSubject(const ik::Skeleton& templ,
                             const std::vector<ik::FrameObservations>& markers,
                             ik::SubjectCalibrationSummary* summary);

// Whether a --subject value names a subject.json (not "calibrate", "template" or "auto").
inline bool IsSubjectFile(const std::string& subject) {
  return subject != "calibrate" && subject != "template" && subject != "auto";
}
// The subject.json of `--subject FILE`; throws Error naming `file` when it is missing or
// cannot be read as a subject.
ik::Skeleton ReadSubjectFile(const std::filesystem::path& file);
// `solve --subject FILE`: the subject.json at `file` (calibrated from another take of the same
// subject, e.g. a range-of-motion trial), to be used as the take's subject as it is. It must
// have the take subject's skeleton (joint names, parents, types, Euler orders and hinge axes)
// and tags (ids, sizes and segments, in the same order); its lengths and marker placements
// may differ. Throws Error naming `file` and the first difference (or why it cannot be read).
ik::Skeleton ReadMatchingSubject(const std::filesystem::path& file,
                                 const ik::Skeleton& take_subject);

// {"frames_used", "iterations", "cost_before", "cost_after", "joints": {name: {"scale",
// "template_m", "found_m", "sigma_pct" (the scale's standard deviation), "observable" (the
// data, not the priors, decided it), "prior_share" (the priors' share of its variance, 0-1),
// "shares_scale_of" (the joint whose scale group it is in, when not itself), "truth_m",
// "error_pct"}}, "max_length_error_pct", "marker_rmse_mm" (found vs truth marker positions),
// "template_marker_rmse_mm"}; the truth keys only when `truth` is given and has the same
// joints and tags.
nlohmann::json SubjectCalibrationReport(const ik::Skeleton& templ, const ik::Skeleton& found,
                                        const ik::SubjectCalibrationSummary& summary,
                                        const ik::Skeleton* truth);

}  // namespace muybridge::app
