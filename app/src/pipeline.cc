#include "pipeline.h"

#include <chrono>
#include <map>
#include <set>
#include <sstream>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/motion.h"
#include "muybridge/ik/solver.h"
#include "muybridge/retarget/export.h"
#include "muybridge/tracking/tracks.h"

namespace muybridge::app {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

void RequireResultsFolder(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw Error(dir, "results folder not found");
  if (!fs::exists(dir / "inputs" / "take.json", ec))
    throw Error(dir / "inputs" / "take.json", "not found (run 'muybridge track' first)");
}
}  // namespace

void WriteStageRecord(const fs::path& dir, const std::string& stage, const json& record) {
  WriteFileAtomic(dir / "stages" / (stage + ".json"), record.dump(2) + "\n");
}

json ReadStageRecord(const fs::path& dir, const std::string& stage) {
  const fs::path p = dir / "stages" / (stage + ".json");
  std::error_code ec;
  if (!fs::exists(p, ec)) return nullptr;
  return ReadJsonFile(p);
}

void RunTrack(const fs::path& take_dir, const fs::path& dir, const TrackStageOptions& options,
              const fs::path& cameras_json) {
  const auto t0 = std::chrono::steady_clock::now();
  const TakeInfo take = ReadTakeInfo(take_dir);
  const ik::Skeleton subject = ik::ReadSubject(take.subject_path());
  const fs::path rig_path = cameras_json.empty() ? take.cameras_path() : cameras_json;
  std::error_code ec;
  if (!fs::exists(rig_path, ec))
    throw Error(rig_path, "not found (calibration from calib/ comes with 'muybridge calibrate', not available yet)");
  const Rig rig = ReadRig(rig_path);
  CheckRigMatchesTake(rig, take, rig_path);
  const fs::path video_dir = take.dir / "video";
  if (!fs::is_directory(video_dir, ec)) throw Error(video_dir, "video folder not found");
  // Open every source before any work so that a missing or broken file stops us early.
  int frames = 0;
  for (const auto& cam : take.cameras) {
    FrameSource src(video_dir, cam);
    frames = std::max(frames, src.frame_count());
    const int ci = rig.Find(cam);
    cv::Mat first;
    if (!src.Next(&first)) throw Error(src.path(), "no frames");
    if (first.cols != rig.cameras[ci].width || first.rows != rig.cameras[ci].height)
      throw Error(src.path(), "frames are " + std::to_string(first.cols) + "x" + std::to_string(first.rows) +
                                  ", cameras.json says " + std::to_string(rig.cameras[ci].width) + "x" +
                                  std::to_string(rig.cameras[ci].height));
  }

  tracking::TrackOptions topt;
  topt.threads = options.threads;
  topt.detector.family = take.tag_family;
  topt.detector.quad_decimate = options.quad_decimate;
  if (options.transfer != "srgb" && options.transfer != "linear")
    throw Error("track: --transfer must be 'srgb' or 'linear'");
  topt.detector.linearize_srgb = options.transfer == "srgb";
  for (const auto& m : subject.markers) topt.accept_ids.insert(m.tag_id);
  std::string err;
  if (!topt.IsValid(&err)) throw Error("track: " + err);
  tracking::TrackSummary summary;
  const auto obs = tracking::TrackTake(video_dir, take.cameras, topt, &summary);

  // All inputs are good: write the self-contained results folder.
  fs::create_directories(dir / "inputs", ec);
  if (ec) throw Error(dir / "inputs", "cannot create folder: " + ec.message());
  tracking::WriteTracks2dCsv(dir / "tracks2d.csv", obs);
  TakeInfo copy = take;
  WriteTakeInfo(dir / "inputs" / "take.json", copy);
  ik::WriteSubject(dir / "inputs" / "subject.json", subject);
  WriteRig(dir / "inputs" / "cameras.json", rig);
  json source = {{"take", fs::absolute(take_dir).lexically_normal().string()},
                 {"frames", std::max(frames, summary.frames)},
                 {"cameras", take.cameras},
                 {"cameras_from", fs::absolute(rig_path).lexically_normal().string()}};
  WriteFileAtomic(dir / "inputs" / "source.json", source.dump(2) + "\n");
  WriteStageRecord(dir, "track",
                   {{"decode_s", summary.timing.decode_s},
                    {"detect_s", summary.timing.detect_s},
                    {"wall_s", Seconds(t0)},
                    {"detections", summary.detections},
                    {"rejected", summary.rejected},
                    {"frames", summary.frames},
                    {"threads", options.threads},
                    {"transfer", options.transfer}});
}

static json ReadSource(const fs::path& dir) { return ReadJsonFile(dir / "inputs" / "source.json"); }

void RunTriangulate(const fs::path& dir) {
  RequireResultsFolder(dir);
  const auto t0 = std::chrono::steady_clock::now();
  const Rig rig = ReadRig(dir / "inputs" / "cameras.json");
  const TakeInfo take = ReadTakeInfo(dir / "inputs");
  const json source = ReadSource(dir);
  const auto obs = tracking::ReadTracks2dCsv(dir / "tracks2d.csv");
  tracking::TriangulationOptions opt;
  tracking::TriangulationSummary summary;
  const auto markers = tracking::Triangulate(rig, obs, opt, &summary);
  tracking::WriteMarkers3dCsv(dir / "markers3d.csv", markers);
  tracking::WriteTrc(dir / "markers.trc", markers, take.fps, source.value("frames", 0));
  WriteStageRecord(dir, "triangulate",
                   {{"wall_s", Seconds(t0)},
                    {"points", summary.points},
                    {"dropped", summary.dropped},
                    {"outlier_views", summary.outlier_views},
                    {"reprojection_rms_px", summary.reprojection_rms_px}});
}

bool SolveStageOptions::IsValid(std::string* error) const {
  if (solver != "ceres" && solver != "gradient-descent") {
    *error = "--solver must be 'ceres' or 'gradient-descent'";
    return false;
  }
  if (fit != "markers") {
    *error = fit == "2d" ? "--fit 2d (fitting to 2D tag corners) is not implemented yet; use --fit markers"
                         : "--fit must be 'markers' or '2d'";
    return false;
  }
  if (smooth) {
    *error = "--smooth on (batch temporal smoothing) is not implemented yet; use --smooth off";
    return false;
  }
  return true;
}

void RunSolve(const fs::path& dir, const SolveStageOptions& options) {
  RequireResultsFolder(dir);
  std::string err;
  if (!options.IsValid(&err)) throw Error("solve: " + err);
  const TakeInfo take = ReadTakeInfo(dir / "inputs");
  const ik::Skeleton subject = ik::ReadSubject(dir / "inputs" / "subject.json");
  const json source = ReadSource(dir);
  const int frames = source.value("frames", 0);
  const auto markers = tracking::ReadMarkers3dCsv(dir / "markers3d.csv");

  std::vector<ik::FrameObservations> per_frame(static_cast<size_t>(std::max(frames, 0)));
  for (int f = 0; f < frames; ++f) per_frame[f].frame = f;
  for (const auto& m : markers) {
    if (m.frame < 0 || m.frame >= frames) continue;
    const int mi = subject.FindMarker(m.tag);
    if (mi < 0 || m.corner < 0 || m.corner > 3) continue;
    per_frame[m.frame].markers.push_back({mi, m.corner, m.x, m.filled ? 0.5 : 1.0});
  }

  std::unique_ptr<ik::PoseSolver> solver;
  if (options.solver == "ceres") {
    ik::IkOptions o;
    if (!o.IsValid(&err)) throw Error("solve: " + err);
    solver = ik::MakeCeresSolver(subject, o);
  } else {
    ik::GradientDescentOptions o;
    if (!o.IsValid(&err)) throw Error("solve: " + err);
    solver = ik::MakeGradientDescentSolver(subject, o);
  }
  ik::IkSummary summary;
  const auto t0 = std::chrono::steady_clock::now();
  const auto results = ik::SolveSequence(subject, *solver, per_frame, &summary);
  const double solve_s = Seconds(t0);

  ik::Motion motion;
  motion.fps = take.fps;
  std::ostringstream res;
  res << "frame,status,iterations,cost,rms_mm,max_mm\n";
  for (const auto& r : results) {
    res << r.frame << ',' << (r.flagged ? "flagged" : "solved") << ',' << r.iterations << ','
        << FormatDouble(r.cost) << ',' << FormatDouble(r.rms_m * 1000) << ',' << FormatDouble(r.max_m * 1000)
        << '\n';
    if (r.flagged) continue;
    motion.frames.push_back(r.frame);
    motion.poses.push_back(r.pose);
  }
  ik::WriteMotionCsv(dir / "motion.csv", subject, motion);
  ik::WriteMotionMot(dir / "motion.mot", subject, motion);
  ik::WriteJoints3dCsv(dir / "joints3d.csv", subject, motion);
  WriteFileAtomic(dir / "ik_residuals.csv", res.str());
  WriteStageRecord(dir, "solve",
                   {{"wall_s", solve_s},
                    {"frames", static_cast<int>(results.size())},
                    {"solved", summary.solved},
                    {"flagged", summary.flagged},
                    {"ms_per_frame", results.empty() ? 0.0 : 1000.0 * solve_s / results.size()},
                    {"mean_iterations", summary.mean_iterations},
                    {"solver", options.solver},
                    {"fit", options.fit},
                    {"smooth", options.smooth},
                    {"threads", 1}});
}

void RunExport(const fs::path& dir, const std::string& format) {
  RequireResultsFolder(dir);
  const auto t0 = std::chrono::steady_clock::now();
  const ik::Skeleton subject = ik::ReadSubject(dir / "inputs" / "subject.json");
  const ik::Motion motion = ik::ReadMotionCsv(dir / "motion.csv", subject);
  if (motion.frames.empty()) throw Error(dir / "motion.csv", "no solved frames to export");
  fs::path out;
  if (format == "glb" || format == "gltf") {
    retarget::GltfExportOptions o;
    o.binary = format == "glb";
    out = dir / (o.binary ? "clip.glb" : "clip.gltf");
    retarget::WriteGltfClip(out, subject, motion, o);
  } else if (format == "bvh") {
    out = dir / "clip.bvh";
    retarget::WriteBvh(out, subject, motion);
  } else {
    throw Error("export: --format must be glb, gltf or bvh");
  }
  WriteStageRecord(dir, "export", {{"wall_s", Seconds(t0)}, {"format", format}, {"file", out.filename().string()}});
}

std::vector<fs::path> FindTakes(const std::vector<fs::path>& inputs) {
  std::vector<fs::path> takes;
  std::error_code ec;
  for (const auto& in : inputs) {
    if (!fs::is_directory(in, ec)) throw Error(in, "not a folder");
    if (fs::exists(in / "take.json", ec)) {
      takes.push_back(in);
      continue;
    }
    std::vector<fs::path> sub;
    for (const auto& e : fs::directory_iterator(in))
      if (e.is_directory() && fs::exists(e.path() / "take.json", ec)) sub.push_back(e.path());
    std::sort(sub.begin(), sub.end());
    if (sub.empty()) throw Error(in, "holds no take (no take.json in it or its subfolders)");
    takes.insert(takes.end(), sub.begin(), sub.end());
  }
  return takes;
}

}  // namespace muybridge::app
