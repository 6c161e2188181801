// The `inbetween` command (inbetween.h).
#include "inbetween.h"

#include <chrono>

#include "muybridge/capture/io.h"
#include "muybridge/retarget/export.h"

namespace muybridge::app {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

fs::path SubjectFile(const fs::path& subject) {
  std::error_code ec;
  if (!fs::is_directory(subject, ec)) return subject;
  for (const fs::path& p : {subject / "subject.json", subject / "inputs" / "subject.json"})
    if (fs::exists(p, ec)) return p;
  throw Error(subject, "a folder without subject.json or inputs/subject.json");
}

double Mm(double m) { return 1000 * m; }

}  // namespace

json RunInbetween(const fs::path& subject, const fs::path& keys_path, const fs::path& dir,
                  const ik::InbetweenOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string err;
  if (!options.IsValid(&err)) throw Error("inbetween: " + err);
  const fs::path subject_file = SubjectFile(subject);
  const ik::Skeleton s = ik::ReadSubject(subject_file);
  const ik::Keyframes keys = ik::ReadKeyframes(keys_path, s);
  const ik::InbetweenResult r = ik::Inbetween(s, keys, options);

  const auto t_export = std::chrono::steady_clock::now();
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir, ec)) throw Error(dir, "cannot create the output folder");
  ik::WriteMotionCsv(dir / "motion.csv", s, r.motion);
  retarget::WriteGltfClip(dir / "clip.glb", s, r.motion, retarget::GltfExportOptions{});
  ik::WriteEffectorsCsv(dir / "effectors.csv", keys, r, options.reach_tolerance_m);
  ik::WriteSubject(dir / "subject.json", s);
  const double export_s = SecondsSince(t_export);

  const int n = static_cast<int>(r.frames.size());
  json effectors = json::array();
  for (size_t e = 0; e < keys.effectors.size(); ++e) {
    const ik::Effector& f = keys.effectors[e];
    double max_error = 0;
    int reached = 0;
    for (const auto& fr : r.frames) {
      max_error = std::max(max_error, fr.error_m[e]);
      reached += fr.error_m[e] <= options.reach_tolerance_m;
    }
    json unreachable = json::array();
    for (const auto& u : r.unreachable) {
      if (u.effector != static_cast<int>(e)) continue;
      unreachable.push_back({{"first_frame", u.first_frame},
                             {"last_frame", u.last_frame},
                             {"first_time_s", u.first_frame / keys.fps},
                             {"last_time_s", u.last_frame / keys.fps},
                             {"max_error_mm", Mm(u.max_error_m)}});
    }
    effectors.push_back({{"index", e},
                         {"joint", f.joint},
                         {"point", {f.point_in_link.x(), f.point_in_link.y(), f.point_in_link.z()}},
                         {"keys", f.keys.size()},
                         {"max_error_mm", Mm(max_error)},
                         {"reached_fraction", n ? static_cast<double>(reached) / n : 0.0},
                         {"unreachable", unreachable}});
  }
  const int samples = n * static_cast<int>(keys.effectors.size());
  json out = {
      {"schema", "muybridge.inbetween/1"},
      {"subject", fs::absolute(subject_file).lexically_normal().string()},
      {"keys", fs::absolute(keys_path).lexically_normal().string()},
      {"fps", keys.fps},
      {"frames", n},
      {"root", keys.root_free ? "free" : "fixed"},
      {"spline", "natural cubic"},
      {"tolerance_mm", Mm(options.reach_tolerance_m)},
      {"motion_weight", options.motion_weight},
      {"max_error_mm", Mm(r.max_error_m)},
      {"max_reachable_error_mm", Mm(r.max_reachable_error_m)},
      {"reached_fraction", samples ? static_cast<double>(r.reachable_samples) / samples : 0.0},
      {"effectors", effectors},
      {"iterations_per_frame", r.mean_iterations},
      {"ms_per_frame", n ? 1000 * r.total_seconds / n : 0.0},
      {"timing_s", {{"solve", r.total_seconds}, {"export", export_s}, {"total", 0.0}}}};
  out["timing_s"]["total"] = SecondsSince(t0);
  WriteFileAtomic(dir / "inbetween.json", out.dump(2) + "\n");
  return out;
}

}  // namespace muybridge::app
