#include "subject_stage.h"

#include <cmath>
#include <map>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/tracking/tracks.h"

namespace muybridge::app {
namespace fs = std::filesystem;
using nlohmann::json;

std::vector<ik::FrameObservations> ReadMarkerFrames(const fs::path& markers3d_csv,
                                                    const ik::Skeleton& subject, int frames) {
  std::vector<ik::FrameObservations> per_frame(static_cast<size_t>(std::max(frames, 0)));
  for (int f = 0; f < frames; ++f) per_frame[f].frame = f;
  for (const auto& m : tracking::ReadMarkers3dCsv(markers3d_csv)) {
    if (m.frame < 0 || m.frame >= frames) continue;
    const int mi = subject.FindMarker(m.tag);
    // Gap-filled samples (a cubic through the samples around the gap) are left out of the
    // fit: at weight 0.5 they cost the horse ring 0.145° -> 0.21° (0.1: 0.164°); the
    // minimal-motion term and the interpolation of unobserved joints carry a segment
    // through its gaps.
    if (mi < 0 || m.corner < 0 || m.corner > 3 || m.filled) continue;
    per_frame[m.frame].markers.push_back({mi, m.corner, m.x, 1.0});
  }
  return per_frame;
}

std::vector<ik::FrameObservations2d> ReadCornerFrames(const fs::path& tracks2d_csv,
                                                      const ik::Skeleton& subject, const Rig& rig,
                                                      int frames) {
  std::vector<ik::FrameObservations2d> per_frame(static_cast<size_t>(std::max(frames, 0)));
  for (int f = 0; f < frames; ++f) per_frame[f].frame = f;
  for (const auto& o : tracking::ReadTracks2dCsv(tracks2d_csv)) {
    if (o.frame < 0 || o.frame >= frames || o.corner < 0 || o.corner > 3) continue;
    const int mi = subject.FindMarker(o.tag);
    const int ci = rig.Find(o.camera);
    if (mi < 0 || ci < 0) continue;
    per_frame[o.frame].corners.push_back(
        {ci, mi, o.corner, Eigen::Vector2d(o.u, o.v), o.source == "tracked" ? 0.5 : 1.0});
  }
  return per_frame;
}

std::vector<ik::FrameResult> SolveFit2d(const ik::Skeleton& subject, const Rig& rig,
                                        const std::vector<ik::FrameObservations2d>& corners,
                                        const std::vector<ik::FrameObservations>& markers,
                                        ik::IkSummary* summary) {
  ik::Fit2dOptions o;
  auto solver = ik::MakeReprojectionSolver(subject, rig, o);
  auto results = ik::SolveSequence2d(subject, *solver, corners, &markers, summary);
  for (size_t i = 0; i < results.size(); ++i) {
    ik::FrameResult& r = results[i];
    double sum = 0, mx = 0;
    int n = 0;
    const auto frames = ik::ComputeWorldFrames(subject, r.pose);
    for (const auto& m : markers[i].markers) {
      const ik::Marker& mk = subject.markers[m.marker];
      const double e = (frames[mk.segment] * mk.CornerInSegment(m.corner) - m.x_in_world).norm();
      sum += e * e;
      mx = std::max(mx, e);
      ++n;
    }
    r.rms_m = n ? std::sqrt(sum / n) : 0.0;
    r.max_m = mx;
  }
  return results;
}

ik::Skeleton EstimateSubject(const ik::Skeleton& templ,
                             const std::vector<ik::FrameObservations>& markers,
                             ik::SubjectCalibrationSummary* summary) {
  ik::IkOptions io;
  // The template may be off by several per cent (centimetres on a long limb), so this first
  // pass, which only provides warm starts, keeps poses that the final solve would flag.
  io.flag_rms_m = 0.15;
  auto solver = ik::MakeCeresSolver(templ, io);
  auto triangulated = markers;  // the warm starts: the markers alone
  for (auto& f : triangulated) f.rays.clear();
  const auto first = ik::SolveSequence(templ, *solver, triangulated, nullptr);
  std::vector<Eigen::VectorXd> poses;
  for (const auto& r : first) poses.push_back(r.flagged ? Eigen::VectorXd() : r.pose);
  return ik::CalibrateSubject(templ, markers, poses, ik::SubjectCalibrationOptions{}, summary);
}

ik::Skeleton ReadSubjectFile(const fs::path& file) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec))
    throw Error(file,
                "no such subject file (--subject takes calibrate, template or a subject.json)");
  return ik::ReadSubject(file);  // throws naming the file
}

ik::Skeleton ReadMatchingSubject(const fs::path& file, const ik::Skeleton& take_subject) {
  const ik::Skeleton s = ReadSubjectFile(file);
  auto mismatch = [&](const std::string& what) {
    throw Error(file, what + " (the take's subject.json: " + take_subject.name +
                          "); --subject FILE needs the same skeleton and tags");
  };
  auto same_count = [&](size_t here, size_t there, const char* what) {
    if (here != there)
      mismatch(std::to_string(here) + " " + what + " against " + std::to_string(there));
  };
  same_count(s.joints.size(), take_subject.joints.size(), "joints");
  same_count(s.markers.size(), take_subject.markers.size(), "tags");
  for (size_t j = 0; j < s.joints.size(); ++j) {
    const ik::Joint &a = s.joints[j], &b = take_subject.joints[j];
    if (a.name != b.name || a.parent != b.parent || a.type != b.type || a.order != b.order ||
        (a.type == ik::JointType::kHinge && !a.axis.isApprox(b.axis, 1e-9)))
      mismatch("joint " + std::to_string(j) + " '" + a.name + "' differs from '" + b.name +
               "' in name, parent, type, order or axis");
  }
  for (size_t m = 0; m < s.markers.size(); ++m) {
    const ik::Marker &a = s.markers[m], &b = take_subject.markers[m];
    if (a.tag_id != b.tag_id || a.segment != b.segment || std::abs(a.size - b.size) > 1e-9)
      mismatch("tag " + std::to_string(a.tag_id) + " (number " + std::to_string(m) +
               " of the list) differs from tag " + std::to_string(b.tag_id) +
               " in id, segment or size");
  }
  return s;
}

json SubjectCalibrationReport(const ik::Skeleton& templ, const ik::Skeleton& found,
                              const ik::SubjectCalibrationSummary& summary,
                              const ik::Skeleton* truth) {
  const bool same = truth && truth->joints.size() == templ.joints.size() &&
                    truth->markers.size() == templ.markers.size();
  json j = {{"frames_used", summary.frames_used.size()},
            {"iterations", summary.iterations},
            {"cost_before", summary.initial_cost},
            {"cost_after", summary.final_cost},
            {"joints", json::object()}};
  double worst = 0, worst_template = 0;
  for (size_t ji = 0; ji < templ.joints.size(); ++ji) {
    if (ji < summary.length_estimated.size() && !summary.length_estimated[ji]) continue;
    const double lt = templ.joints[ji].offset.norm(), lf = found.joints[ji].offset.norm();
    json e = {{"scale", summary.length_scale[ji]}, {"template_m", lt}, {"found_m", lf}};
    if (ji < summary.length_sigma.size()) {
      e["sigma_pct"] = 100 * summary.length_sigma[ji];
      e["observable"] = summary.length_observable[ji] != 0;
      if (ji < summary.length_prior_share.size()) e["prior_share"] = summary.length_prior_share[ji];
    }
    if (ji < summary.length_group.size() && summary.length_group[ji] >= 0 &&
        summary.length_group[ji] != static_cast<int>(ji))
      e["shares_scale_of"] = templ.joints[summary.length_group[ji]].name;
    if (same && truth->joints[ji].name == templ.joints[ji].name) {
      const double ltr = truth->joints[ji].offset.norm();
      e["truth_m"] = ltr;
      e["error_pct"] = 100 * (lf - ltr) / ltr;
      e["template_error_pct"] = 100 * (lt - ltr) / ltr;
      worst = std::max(worst, std::abs(100 * (lf - ltr) / ltr));
      worst_template = std::max(worst_template, std::abs(100 * (lt - ltr) / ltr));
    }
    j["joints"][templ.joints[ji].name] = e;
  }
  if (same) {
    j["max_length_error_pct"] = worst;
    j["template_max_length_error_pct"] = worst_template;
    double sf = 0, st = 0;
    for (size_t m = 0; m < templ.markers.size(); ++m) {
      sf += (found.markers[m].position - truth->markers[m].position).squaredNorm();
      st += (templ.markers[m].position - truth->markers[m].position).squaredNorm();
    }
    const double n = std::max<size_t>(templ.markers.size(), 1);
    j["marker_rmse_mm"] = 1000 * std::sqrt(sf / n);
    j["template_marker_rmse_mm"] = 1000 * std::sqrt(st / n);
  }
  return j;
}

}  // namespace muybridge::app
