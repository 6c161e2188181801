// report.json and report.html (DESIGN.md §6): every stage against truth/.
#include <cmath>
#include <map>
#include <set>
#include <sstream>
#include <tuple>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/motion.h"
#include "muybridge/tracking/offsets.h"
#include "muybridge/tracking/tracks.h"
#include "pipeline.h"

namespace muybridge::app {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct Rms {
  double sum2 = 0;
  long n = 0;
  void Add(double e) { sum2 += e * e, ++n; }
  json Value(double scale = 1.0) const { return n ? json(std::sqrt(sum2 / n) * scale) : json(nullptr); }
};

using tracking::ViewKey;

json TrackingFigures(const fs::path& dir, const fs::path& truth, int shift) {
  json j = {{"detection_rate", nullptr}, {"tracked_fraction", nullptr}, {"corner_rmse_px", nullptr}};
  const auto obs = tracking::ReadTracks2dCsv(dir / "tracks2d.csv");
  j["detections"] = static_cast<long>(obs.size());
  std::error_code ec;
  if (truth.empty() || !fs::exists(truth / "tracks2d.csv", ec)) return j;
  const auto truth_views = tracking::ReadTruthTracks2d(truth / "tracks2d.csv");
  std::map<ViewKey, std::pair<bool, bool>> seen;  // detected, tracked
  Rms corner;
  for (const auto& o : obs) {
    const ViewKey key{o.frame + shift, o.camera, o.tag};
    auto it = truth_views.find(key);
    if (it == truth_views.end() || !it->second.visible) continue;
    auto& s = seen[key];
    if (o.source == "detected") {
      s.first = true;
      if (o.corner >= 0) {
        auto c = it->second.corners.find(o.corner);
        if (c != it->second.corners.end()) corner.Add((Eigen::Vector2d(o.u, o.v) - c->second).norm());
      }
    } else {
      s.second = true;
    }
  }
  long visible = 0, detected = 0, tracked_only = 0;
  for (const auto& [k, v] : truth_views) {
    if (!v.visible) continue;
    ++visible;
    auto it = seen.find(k);
    if (it == seen.end()) continue;
    if (it->second.first) ++detected;
    else if (it->second.second) ++tracked_only;
  }
  j["visible_views"] = visible;
  if (visible) {
    j["detection_rate"] = static_cast<double>(detected) / visible;
    j["tracked_fraction"] = static_cast<double>(tracked_only) / visible;
  }
  j["corner_rmse_px"] = corner.Value();
  return j;
}

json TriangulationFigures(const fs::path& dir, const fs::path& truth, int shift) {
  json j = {{"reconstructed_fraction", nullptr}, {"marker_rmse_mm", nullptr}, {"reprojection_rms_px", nullptr}};
  const auto markers = tracking::ReadMarkers3dCsv(dir / "markers3d.csv");
  double sum = 0, n = 0;
  for (const auto& m : markers)
    if (!m.filled) sum += m.reproj_px * m.reproj_px * m.ncams, n += m.ncams;
  if (n > 0) j["reprojection_rms_px"] = std::sqrt(sum / n);
  j["samples"] = static_cast<long>(markers.size());
  long filled = 0;
  for (const auto& m : markers) filled += m.filled ? 1 : 0;
  j["filled_samples"] = filled;
  const json rec = ReadStageRecord(dir, "triangulate");
  if (rec.is_object()) {
    j["long_gaps"] = rec.value("long_gaps", 0L);
    j["single_view_rows"] = rec.value("single_view_rows", 0L);
  }
  std::error_code ec;
  if (truth.empty() || !fs::exists(truth / "markers3d.csv", ec)) return j;
  const auto truth_markers = tracking::ReadMarkers3dCsv(truth / "markers3d.csv");
  std::map<std::tuple<int, int, int>, std::pair<Eigen::Vector3d, int>> tm;
  long denom = 0;
  for (const auto& m : truth_markers) {
    tm[{m.frame, m.tag, m.corner}] = {m.x, m.ncams};
    if (m.ncams >= 2) ++denom;
  }
  Rms err;
  long numer = 0;
  for (const auto& m : markers) {
    if (m.filled) continue;
    auto it = tm.find({m.frame + shift, m.tag, m.corner});
    if (it == tm.end()) continue;
    err.Add((m.x - it->second.first).norm());
    if (it->second.second >= 2) ++numer;
  }
  if (denom) j["reconstructed_fraction"] = static_cast<double>(numer) / denom;
  j["marker_rmse_mm"] = err.Value(1000.0);
  return j;
}

struct IkData {
  json figures;
  // For the HTML: per-frame residuals, truth vs solved DOFs.
  std::vector<std::pair<int, double>> rms_mm;
  ik::Motion solved, truth;
  ik::Skeleton subject;
};

IkData IkFigures(const fs::path& dir, const fs::path& truth, int shift) {
  IkData d;
  json& j = d.figures;
  j = {{"solved_fraction", nullptr}, {"joint_angle_rmse_deg", nullptr}, {"joint_position_rmse_mm", nullptr},
       {"marker_residual_rms_mm", nullptr}, {"ms_per_frame", nullptr}, {"per_joint_deg", json::object()}};
  d.subject = ik::ReadSubject(SolvedSubjectPath(dir));
  std::error_code ec0;
  if (!fs::exists(dir / "ik_residuals.csv", ec0)) return d;  // not solved (yet): figures null
  const CsvTable res = ReadCsvFile(dir / "ik_residuals.csv");
  const int cs = res.Column("status", dir / "ik_residuals.csv"), cr = res.Column("rms_mm", dir / "ik_residuals.csv"),
            cf = res.Column("frame", dir / "ik_residuals.csv");
  long solved = 0;
  for (const auto& r : res.rows) {
    if (r[cs] == "solved") {
      ++solved;
      d.rms_mm.push_back({std::stoi(r[cf]), ParseDouble(r[cr], dir / "ik_residuals.csv")});
    }
  }
  if (!res.rows.empty()) j["solved_fraction"] = static_cast<double>(solved) / res.rows.size();
  const json rec = ReadStageRecord(dir, "solve");
  if (rec.is_object()) {
    j["ms_per_frame"] = rec.value("ms_per_frame", 0.0);
    j["cpu_ms_per_frame"] = rec.value("cpu_ms_per_frame", 0.0);
    j["solver"] = rec.value("solver", "");
    j["fit"] = rec.value("fit", "markers");
    j["smooth"] = rec.value("smooth", false);
    // The subject calibration's wall clock, once per take (not in ms_per_frame, which is the
    // pose solve's).
    j["subject_calibration_s"] = rec.value("subject_s", 0.0);
  }
  d.solved = ik::ReadMotionCsv(dir / "motion.csv", d.subject);

  // Marker residual: the fitted model's markers against the triangulated ones.
  {
    const auto markers = tracking::ReadMarkers3dCsv(dir / "markers3d.csv");
    std::map<int, std::vector<const tracking::Marker3d*>> by_frame;
    for (const auto& m : markers)
      if (!m.filled) by_frame[m.frame].push_back(&m);
    Rms r;
    for (size_t i = 0; i < d.solved.frames.size(); ++i) {
      auto it = by_frame.find(d.solved.frames[i]);
      if (it == by_frame.end()) continue;
      const auto frames = ik::ComputeWorldFrames(d.subject, d.solved.poses[i]);
      for (const auto* m : it->second) {
        const int mi = d.subject.FindMarker(m->tag);
        if (mi < 0 || m->corner < 0 || m->corner > 3) continue;
        const Eigen::Vector3d x = frames[d.subject.markers[mi].segment] * d.subject.markers[mi].CornerInSegment(m->corner);
        r.Add((x - m->x).norm());
      }
    }
    j["marker_residual_rms_mm"] = r.Value(1000.0);
  }

  std::error_code ec;
  if (truth.empty() || !fs::exists(truth / "motion.csv", ec)) return d;
  const fs::path truth_subject_path =
      fs::exists(truth / "subject.json", ec) ? truth / "subject.json" : dir / "inputs" / "subject.json";
  const ik::Skeleton truth_subject = ik::ReadSubject(truth_subject_path);
  if (truth_subject.DofNames() != d.subject.DofNames()) return d;  // another skeleton: no angle truth
  // Segment lengths (joint offsets of at least 2 cm) solved with, and the template's, against
  // the true subject's: the largest relative error, per cent.
  {
    const ik::Skeleton templ = ik::ReadSubject(dir / "inputs" / "subject.json");
    double worst = 0, worst_template = 0;
    json per = json::object();
    // With a calibrated subject, the worst error is also given apart for the lengths the
    // take decided and for those its priors did (a joint the take hardly moves, or a length
    // held at the template's: stages/solve.json subject_calibration.joints.*.observable).
    const json* cal_joints = nullptr;
    if (rec.is_object() && rec.contains("subject_calibration") &&
        rec["subject_calibration"].is_object() && rec["subject_calibration"].contains("joints"))
      cal_joints = &rec["subject_calibration"]["joints"];
    double worst_observable = 0, worst_unobservable = 0;
    json unobservable = json::array();
    for (size_t jn = 1; jn < truth_subject.joints.size(); ++jn) {
      const double L = truth_subject.joints[jn].offset.norm();
      if (L < 0.02 || jn >= d.subject.joints.size() || jn >= templ.joints.size()) continue;
      const double e = 100 * std::abs(d.subject.joints[jn].offset.norm() - L) / L;
      const double et = 100 * std::abs(templ.joints[jn].offset.norm() - L) / L;
      per[truth_subject.joints[jn].name] = e;
      worst = std::max(worst, e);
      worst_template = std::max(worst_template, et);
      if (cal_joints) {
        const std::string& name = truth_subject.joints[jn].name;
        // A length shares its scale with the joint it is grouped with (a mirror or a sibling).
        const json* entry = nullptr;
        if (cal_joints->contains(name)) {
          entry = &(*cal_joints)[name];
          const std::string group = entry->value("shares_scale_of", "");
          if (!group.empty() && cal_joints->contains(group)) entry = &(*cal_joints)[group];
        }
        const bool observable = entry && entry->value("observable", false);
        if (observable) {
          worst_observable = std::max(worst_observable, e);
        } else {
          worst_unobservable = std::max(worst_unobservable, e);
          unobservable.push_back(name);
        }
      }
    }
    j["segment_length_error_max_pct"] = worst;
    if (cal_joints) {
      j["segment_length_error_max_pct_observable"] = worst_observable;
      j["segment_length_error_max_pct_unobservable"] = worst_unobservable;
      j["unobservable_segments"] = unobservable;
    }
    j["template_segment_length_error_max_pct"] = worst_template;
    j["per_segment_length_error_pct"] = per;
    j["subject"] = rec.is_object() ? rec.value("subject", "template") : "template";
    if (rec.is_object() && rec.value("subject_trial", json()).is_string())
      j["subject_trial"] = rec["subject_trial"];  // the range-of-motion trial `process` paired
  }
  d.truth = ik::ReadMotionCsv(truth / "motion.csv", truth_subject);
  Rms all;
  std::vector<Rms> per(d.subject.joints.size());
  for (size_t i = 0; i < d.solved.frames.size(); ++i) {
    const int ti = d.truth.IndexOf(d.solved.frames[i] + shift);
    if (ti < 0) continue;
    for (size_t jn = 0; jn < d.subject.joints.size(); ++jn) {
      const auto& jt = d.subject.joints[jn];
      const int off = d.subject.dof_offset(static_cast<int>(jn));
      const Eigen::Matrix3d A = ik::JointMotion<double>(jt, d.solved.poses[i].data() + off);
      const Eigen::Matrix3d B = ik::JointMotion<double>(truth_subject.joints[jn], d.truth.poses[ti].data() + off);
      const double e = ik::RotationAngleBetween(A, B) * 180.0 / M_PI;
      all.Add(e);
      per[jn].Add(e);
    }
  }
  j["joint_angle_rmse_deg"] = all.Value();
  for (size_t jn = 0; jn < per.size(); ++jn) j["per_joint_deg"][d.subject.joints[jn].name] = per[jn].Value();
  if (fs::exists(truth / "joints3d.csv", ec) && fs::exists(dir / "joints3d.csv", ec)) {
    const auto tj = ik::ReadJoints3dCsv(truth / "joints3d.csv");
    const auto sj = ik::ReadJoints3dCsv(dir / "joints3d.csv");
    Rms pos;
    for (const auto& [frame, joints] : sj) {
      auto it = tj.find(frame + shift);
      if (it == tj.end()) continue;
      for (const auto& [name, x] : joints) {
        auto jt = it->second.find(name);
        if (jt != it->second.end()) pos.Add((x - jt->second).norm());
      }
    }
    j["joint_position_rmse_mm"] = pos.Value(1000.0);
  }
  return d;
}

// The calibration section: present when the rig was calibrated from video (a stage record
// exists), its error figures against truth/cameras.json in the shared world frame.
json CalibrationFigures(const fs::path& dir, const fs::path& truth) {
  const json rec = ReadStageRecord(dir, "calibrate");
  if (!rec.is_object()) return nullptr;
  json j = {{"reprojection_rms_px", rec.value("reprojection_rms_px", 0.0)},
            {"camera_center_error_mm", nullptr},
            {"camera_rotation_error_deg", nullptr},
            {"scale_error_pct", nullptr},
            {"per_camera", json::object()}};
  for (const auto& c : rec.value("cameras", json::array()))
    j["per_camera"][c.value("name", "")] = {{"rms_px", c.value("rms_px", 0.0)}, {"views_used", c.value("views_used", 0)}};
  std::error_code ec;
  if (truth.empty() || !fs::exists(truth / "cameras.json", ec)) return j;
  const Rig est = ReadRig(dir / "inputs" / "cameras.json");
  const Rig tru = ReadRig(truth / "cameras.json");
  double max_c = 0, max_r = 0;
  std::vector<Eigen::Vector3d> ce, ct;
  for (const auto& c : est.cameras) {
    const int ti = tru.Find(c.name);
    if (ti < 0) return j;
    const Camera& t = tru.cameras[ti];
    const double dc = (c.center_in_world() - t.center_in_world()).norm();
    const double dr = ik::RotationAngleBetween(c.R, t.R);
    max_c = std::max(max_c, dc);
    max_r = std::max(max_r, dr);
    if (j["per_camera"].contains(c.name)) {
      j["per_camera"][c.name]["center_error_mm"] = dc * 1000.0;
      j["per_camera"][c.name]["rotation_error_deg"] = dr * 180.0 / M_PI;
    }
    ce.push_back(c.center_in_world());
    ct.push_back(t.center_in_world());
  }
  // Scale: the ratio of the rig's spread (RMS distance of centres from their mean).
  auto spread = [](const std::vector<Eigen::Vector3d>& p) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (const auto& x : p) m += x;
    m /= static_cast<double>(p.size());
    double s = 0;
    for (const auto& x : p) s += (x - m).squaredNorm();
    return std::sqrt(s / p.size());
  };
  j["camera_center_error_mm"] = max_c * 1000.0;
  j["camera_rotation_error_deg"] = max_r * 180.0 / M_PI;
  if (ce.size() >= 2 && spread(ct) > 0) j["scale_error_pct"] = 100.0 * std::abs(spread(ce) / spread(ct) - 1.0);
  return j;
}

// Truth frame minus result frame: the reference camera's offset in truth/offsets.json (0
// without one or without a recorded reference).
int TruthFrameShift(const fs::path& dir, const fs::path& truth) {
  std::error_code ec;
  if (truth.empty() || !fs::exists(truth / "offsets.json", ec)) return 0;
  const json rec = ReadStageRecord(dir, "track");
  if (!rec.is_object() || !rec.contains("sync") || !rec["sync"].is_object()) return 0;
  const std::string reference = rec["sync"].value("reference", "");
  const auto tru = tracking::ReadFrameOffsets(truth / "offsets.json");
  const auto it = tru.find(reference);
  return it == tru.end() ? 0 : it->second;
}

// The sync section: the frame offsets the track stage estimated (DIR/offsets.json, in the
// reference camera's clock) and, with truth/offsets.json, how many match truth's offsets
// taken relative to the same reference.
json SyncFigures(const fs::path& dir, const fs::path& truth) {
  std::error_code ec;
  if (!fs::exists(dir / "offsets.json", ec)) return nullptr;
  const auto est = tracking::ReadFrameOffsets(dir / "offsets.json");
  const json rec = ReadStageRecord(dir, "track");
  json j = {{"offsets", est}, {"reference", nullptr}, {"max_offset", nullptr},
            {"unresolved", json::array()}, {"truth_offsets", nullptr}, {"exact", nullptr},
            {"cameras", static_cast<int>(est.size())}};
  std::string reference;
  if (rec.is_object() && rec.contains("sync") && rec["sync"].is_object()) {
    const json& s = rec["sync"];
    reference = s.value("reference", "");
    if (!reference.empty()) j["reference"] = reference;
    j["max_offset"] = s.value("max_offset", 0);
    j["unresolved"] = s.value("unresolved", json::array());
  }
  if (truth.empty() || !fs::exists(truth / "offsets.json", ec)) return j;
  const auto tru = tracking::ReadFrameOffsets(truth / "offsets.json");
  j["truth_offsets"] = tru;
  int ref_truth = 0;
  if (!reference.empty() && tru.count(reference)) ref_truth = tru.at(reference);
  int exact = 0;
  for (const auto& [cam, o] : est) {
    const auto it = tru.find(cam);
    const int expected = (it == tru.end() ? 0 : it->second) - ref_truth;
    exact += o == expected ? 1 : 0;
  }
  j["exact"] = exact;
  return j;
}

json Timing(const fs::path& dir) {
  auto get = [&](const char* stage, const char* key) {
    const json r = ReadStageRecord(dir, stage);
    return r.is_object() ? r.value(key, 0.0) : 0.0;
  };
  json t;
  t["decode"] = get("track", "decode_s");
  t["detect"] = get("track", "detect_s");
  t["track_wall"] = get("track", "wall_s");
  t["triangulate"] = get("triangulate", "wall_s");
  // The solve stage: the subject's calibration (ik.subject) then the pose solve.
  t["ik_subject"] = get("solve", "subject_s");
  t["ik"] = get("solve", "wall_s") + t["ik_subject"].get<double>();
  t["export"] = get("export", "wall_s");
  // process's model-guided detection: its search, and the first triangulate and solve, whose
  // records the second pass replaced.
  t["model_guided"] = get("model_guided", "detect_wall_s") + get("model_guided", "replaced_pass_s");
  t["total"] = t["track_wall"].get<double>() + t["triangulate"].get<double>() +
               t["ik"].get<double>() + t["export"].get<double>() + t["model_guided"].get<double>();
  return t;
}

// ---- HTML -------------------------------------------------------------------------------

std::string Esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<') o += "&lt;";
    else if (c == '>') o += "&gt;";
    else if (c == '&') o += "&amp;";
    else o += c;
  }
  return o;
}

std::string Fig(const json& v, int digits = 4) {
  if (v.is_null()) return "—";
  if (v.is_number_float()) return FormatDouble(v.get<double>(), digits);
  if (v.is_string()) return Esc(v.get<std::string>());
  return Esc(v.dump());
}

struct Series {
  std::string label, color;
  std::vector<std::pair<double, double>> xy;
};

std::string LinePlot(const std::string& title, const std::string& ylabel, const std::vector<Series>& series) {
  const double W = 640, H = 220, L = 60, R = 10, T = 24, B = 30;
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& s : series)
    for (const auto& [x, y] : s.xy) x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
  if (x0 > x1) return "";
  if (x1 - x0 < 1e-12) x1 = x0 + 1;
  if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
  auto X = [&](double x) { return L + (x - x0) / (x1 - x0) * (W - L - R); };
  auto Y = [&](double y) { return T + (y1 - y) / (y1 - y0) * (H - T - B); };
  std::ostringstream o;
  o << "<svg width='" << W << "' height='" << H << "' xmlns='http://www.w3.org/2000/svg' style='font:11px sans-serif'>";
  o << "<text x='" << L << "' y='14' font-weight='bold'>" << Esc(title) << "</text>";
  o << "<rect x='" << L << "' y='" << T << "' width='" << W - L - R << "' height='" << H - T - B
    << "' fill='none' stroke='#999'/>";
  o << "<text x='4' y='" << T + 10 << "'>" << FormatDouble(y1, 3) << "</text><text x='4' y='" << H - B
    << "'>" << FormatDouble(y0, 3) << "</text><text x='4' y='" << (H) / 2 << "'>" << Esc(ylabel) << "</text>";
  o << "<text x='" << L << "' y='" << H - 8 << "'>" << FormatDouble(x0, 4) << "</text><text x='" << W - R - 30
    << "' y='" << H - 8 << "'>" << FormatDouble(x1, 4) << "</text>";
  int li = 0;
  for (const auto& s : series) {
    o << "<polyline fill='none' stroke='" << s.color << "' stroke-width='1.5' points='";
    for (const auto& [x, y] : s.xy) o << X(x) << ',' << Y(y) << ' ';
    o << "'/><text x='" << L + 10 + 120 * li << "' y='" << T + 14 << "' fill='" << s.color << "'>" << Esc(s.label)
      << "</text>";
    ++li;
  }
  o << "</svg>";
  return o.str();
}

std::string BarPlot(const std::string& title, const json& values) {
  std::vector<std::pair<std::string, double>> bars;
  double vmax = 1e-9;
  for (auto it = values.begin(); it != values.end(); ++it)
    if (it.value().is_number()) bars.push_back({it.key(), it.value().get<double>()}), vmax = std::max(vmax, bars.back().second);
  if (bars.empty()) return "";
  const double rowh = 18, W = 640, L = 140;
  std::ostringstream o;
  o << "<svg width='" << W << "' height='" << 24 + rowh * bars.size()
    << "' xmlns='http://www.w3.org/2000/svg' style='font:11px sans-serif'><text x='4' y='14' font-weight='bold'>"
    << Esc(title) << "</text>";
  for (size_t i = 0; i < bars.size(); ++i) {
    const double y = 22 + rowh * i;
    o << "<text x='4' y='" << y + 12 << "'>" << Esc(bars[i].first) << "</text><rect x='" << L << "' y='" << y
      << "' height='" << rowh - 4 << "' width='" << (W - L - 80) * bars[i].second / vmax
      << "' fill='#4a7'/><text x='" << L + (W - L - 80) * bars[i].second / vmax + 4 << "' y='" << y + 12 << "'>"
      << FormatDouble(bars[i].second, 3) << "</text>";
  }
  o << "</svg>";
  return o.str();
}

std::string Html(const json& report, const IkData& ik) {
  std::ostringstream o;
  o << "<!doctype html><html><head><meta charset='utf-8'><title>muybridge report: " << Esc(report["take"].get<std::string>())
    << "</title><style>body{font:14px sans-serif;margin:2em;max-width:60em}table{border-collapse:collapse}"
       "td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}th{background:#eee}</style></head><body>";
  o << "<h1>muybridge report — " << Esc(report["take"].get<std::string>()) << "</h1>";
  o << "<p>" << report["frames"] << " frames, " << report["cameras"] << " cameras, " << Fig(report["fps"]) << " fps. "
    << "Figures that need truth are — where there is none. Definitions: DESIGN.md §6 and docs/REPORT.md.</p>";
  for (const char* section : {"tracking", "triangulation", "ik", "calibration", "sync", "retarget", "timing_s"}) {
    o << "<h2>" << section << "</h2>";
    const json& s = report[section];
    if (!s.is_object()) {
      o << "<p>not applicable</p>";
      continue;
    }
    o << "<table><tr><th>figure</th><th>value</th></tr>";
    for (auto it = s.begin(); it != s.end(); ++it) {
      if (it.value().is_object()) continue;
      o << "<tr><td>" << Esc(it.key()) << "</td><td>" << Fig(it.value()) << "</td></tr>";
    }
    o << "</table>";
    if (std::string(section) == "ik") {
      o << BarPlot("joint angle RMSE per joint (degrees)", s["per_joint_deg"]);
      std::vector<std::pair<double, double>> rms;
      for (const auto& [f, v] : ik.rms_mm) rms.push_back({static_cast<double>(f), v});
      o << "<div>" << LinePlot("IK marker residual RMS per frame", "mm", {{"rms", "#c33", rms}}) << "</div>";
      // Truth against solved for each rotational DOF of the first joints.
      const auto names = ik.subject.DofNames();
      const int ndof = static_cast<int>(names.size());
      for (int d = 3; d < std::min(ndof, 3 + 12); ++d) {
        Series a{"solved", "#36c", {}}, b{"truth", "#999", {}};
        for (size_t i = 0; i < ik.solved.frames.size(); ++i)
          a.xy.push_back({static_cast<double>(ik.solved.frames[i]), ik.solved.poses[i][d] * 180 / M_PI});
        for (size_t i = 0; i < ik.truth.frames.size(); ++i)
          b.xy.push_back({static_cast<double>(ik.truth.frames[i]), ik.truth.poses[i][d] * 180 / M_PI});
        std::vector<Series> ser;
        if (!b.xy.empty()) ser.push_back(b);
        ser.push_back(a);
        o << "<div>" << LinePlot(names[d] + " over frames", "deg", ser) << "</div>";
      }
    }
  }
  o << "</body></html>\n";
  return o.str();
}

}  // namespace

json RunReport(const fs::path& dir, const fs::path& truth_arg) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw Error(dir, "results folder not found");
  const TakeInfo take = ReadTakeInfo(dir / "inputs");
  const json source = ReadJsonFile(dir / "inputs" / "source.json");
  fs::path truth = truth_arg;
  if (truth.empty()) {
    const fs::path recorded = fs::path(source.value("take", "")) / "truth";
    if (fs::is_directory(recorded, ec)) truth = recorded;
  } else if (!fs::is_directory(truth, ec)) {
    throw Error(truth, "truth folder not found");
  }
  json r;
  r["schema"] = "muybridge.report/1";
  r["take"] = fs::path(source.value("take", dir.string())).filename().string();
  r["frames"] = source.value("frames", 0);
  r["cameras"] = static_cast<int>(take.cameras.size());
  r["fps"] = take.fps;
  r["truth"] = truth.empty() ? json(nullptr) : json(fs::absolute(truth).lexically_normal().string());
  // Results are in the reference camera's clock; with truth's offsets known, truth frame =
  // result frame + the reference camera's true offset.
  const int shift = TruthFrameShift(dir, truth);
  r["tracking"] = TrackingFigures(dir, truth, shift);
  r["triangulation"] = TriangulationFigures(dir, truth, shift);
  const IkData ik = IkFigures(dir, truth, shift);
  r["ik"] = ik.figures;
  r["calibration"] = CalibrationFigures(dir, truth);  // null unless calibrated from video
  r["sync"] = SyncFigures(dir, truth);
  // The last retarget's figures (DIR/stages/retarget.json), null when no target was given.
  {
    const json rt = ReadStageRecord(dir, "retarget");
    if (rt.is_object()) {
      r["retarget"] = {{"target", rt.value("target", std::string())},
                       {"foot_skate_mm", rt.contains("foot_skate_mm") ? rt["foot_skate_mm"] : json(nullptr)},
                       {"joint_limit_violations",
                        rt.contains("joint_limit_violations") ? rt["joint_limit_violations"] : json(nullptr)}};
    } else {
      r["retarget"] = nullptr;
    }
  }
  r["timing_s"] = Timing(dir);
  WriteFileAtomic(dir / "report.json", r.dump(2) + "\n");
  WriteFileAtomic(dir / "report.html", Html(r, ik));
  return r;
}

std::vector<std::pair<std::string, json>> HeadlineFigures(const json& r) {
  auto g = [&](const char* s, const char* k) {
    return r.contains(s) && r[s].is_object() && r[s].contains(k) ? r[s][k] : json(nullptr);
  };
  return {{"detection_rate", g("tracking", "detection_rate")},
          {"tracked_fraction", g("tracking", "tracked_fraction")},
          {"corner_rmse_px", g("tracking", "corner_rmse_px")},
          {"reconstructed_fraction", g("triangulation", "reconstructed_fraction")},
          {"marker_rmse_mm", g("triangulation", "marker_rmse_mm")},
          {"solved_fraction", g("ik", "solved_fraction")},
          {"joint_angle_rmse_deg", g("ik", "joint_angle_rmse_deg")},
          {"joint_position_rmse_mm", g("ik", "joint_position_rmse_mm")},
          {"ms_per_frame", g("ik", "ms_per_frame")},
          {"total_s", g("timing_s", "total")}};
}

}  // namespace muybridge::app
