#include "pipeline.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <set>
#include <sstream>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/ik/fit2d.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/motion.h"
#include "muybridge/ik/smoothing.h"
#include "muybridge/ik/solver.h"
#include "muybridge/retarget/export.h"
#include "muybridge/tracking/guided.h"
#include "muybridge/tracking/offsets.h"
#include "muybridge/tracking/tracks.h"
#include "muybridge/tracking/trajectories.h"
#include "subject_stage.h"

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

bool TrackStageOptions::IsValid(std::string* error) const {
  if (transfer != "srgb" && transfer != "linear") {
    *error = "--transfer must be 'srgb' or 'linear'";
    return false;
  }
  if (threads < 1) {
    *error = "--threads must be at least 1";
    return false;
  }
  if (guided_rounds < 0 || guided_rounds > 10) {
    *error = "guided_rounds must be 0..10";
    return false;
  }
  if (max_offset < 0 || max_offset > 1000) {
    *error = "--max-offset must be 0..1000 frames";
    return false;
  }
  return true;
}

bool TriangulateStageOptions::IsValid(std::string* error) const {
  if (max_gap_frames < 0) {
    *error = "--max-gap must be 0 or more frames";
    return false;
  }
  return true;
}

namespace {
// The tracker's options for a take: its tag family and subject's ids, the stage's settings.
tracking::TrackOptions TrackerOptions(const TakeInfo& take, const ik::Skeleton& subject,
                                      const TrackStageOptions& options) {
  tracking::TrackOptions topt;
  topt.threads = options.threads;
  topt.detector.family = take.tag_family;
  topt.detector.quad_decimate = options.quad_decimate;
  topt.detector.linearize_srgb = options.transfer == "srgb";
  // Corners from edges fitted in linear light, and the geometry checks, whichever way tags
  // are found: the full-frame option changes only the search.
  topt.detector.fit_edges_linear = true;
  topt.filter.enabled = true;
  topt.temporal = !options.full_frame;
  if (options.fast) {
    topt.temporal_options = tracking::FastTemporalOptions();
  } else {
    topt.temporal_options.full_frame_every = options.full_frame_every;
  }
  for (const auto& m : subject.markers) topt.accept_ids.insert(m.tag_id);
  return topt;
}
}  // namespace

void RunTrack(const fs::path& take_dir, const fs::path& dir, const TrackStageOptions& options,
              const fs::path& cameras_json) {
  const auto t0 = std::chrono::steady_clock::now();
  std::string err;
  if (!options.IsValid(&err)) throw Error("track: " + err);
  const TakeInfo take = ReadTakeInfo(take_dir);
  const ik::Skeleton subject = ik::ReadSubject(take.subject_path());
  const fs::path rig_path = cameras_json.empty() ? take.cameras_path() : cameras_json;
  std::error_code ec;
  if (!fs::exists(rig_path, ec))
    throw Error(rig_path,
                "not found (calibrate the rig from calib/ first: 'muybridge calibrate TAKE')");
  const Rig rig = ReadRig(rig_path);
  CheckRigMatchesTake(rig, take, rig_path);
  const fs::path video_dir = take.dir / "video";
  if (!fs::is_directory(video_dir, ec)) throw Error(video_dir, "video folder not found");
  // Open every source before any work so that a missing or broken file stops us early.
  int frames = 0;
  std::map<std::string, int> frame_counts;
  for (const auto& cam : take.cameras) {
    FrameSource src(video_dir, cam);
    frames = std::max(frames, src.frame_count());
    frame_counts[cam] = src.frame_count();
    const int ci = rig.Find(cam);
    cv::Mat first;
    if (!src.Next(&first)) throw Error(src.path(), "no frames");
    if (first.cols != rig.cameras[ci].width || first.rows != rig.cameras[ci].height)
      throw Error(src.path(), "frames are " + std::to_string(first.cols) + "x" +
                                  std::to_string(first.rows) + ", cameras.json says " +
                                  std::to_string(rig.cameras[ci].width) + "x" +
                                  std::to_string(rig.cameras[ci].height));
  }

  const tracking::TrackOptions topt = TrackerOptions(take, subject, options);
  if (!topt.IsValid(&err)) throw Error("track: " + err);
  tracking::TrackSummary summary;
  auto obs = tracking::TrackTake(video_dir, take.cameras, topt, &summary);
  int num_frames = std::max(frames, summary.frames);

  // Cameras not in sync: constant frame offsets from the data, tracks renumbered into the
  // reference camera's clock.
  const auto t_sync = std::chrono::steady_clock::now();
  std::map<std::string, int> offsets;
  for (const auto& cam : take.cameras) offsets[cam] = 0;
  tracking::FrameOffsetSummary sync;
  if (options.max_offset > 0 && take.cameras.size() >= 2) {
    offsets = tracking::EstimateFrameOffsets(rig, obs, options.max_offset, &sync);
    for (const auto& cam : take.cameras) offsets.emplace(cam, 0);
    bool any = false;
    for (const auto& [c, o] : offsets) any = any || o != 0;
    // The take is as long as the reference camera's video.
    if (any && frame_counts.count(sync.reference) && frame_counts[sync.reference] > 0)
      num_frames = frame_counts[sync.reference];
    if (any) obs = tracking::ApplyFrameOffsets(obs, offsets, num_frames);
  }
  const double sync_s = Seconds(t_sync);

  // Views some cameras missed, looked for where the others place the tag.
  tracking::GuidedSummary guided;
  if (!options.full_frame && options.guided_rounds > 0) {
    tracking::GuidedOptions gopt;
    gopt.rounds = options.guided_rounds;
    if (options.fast) gopt.chase_frames = 0;
    obs = tracking::GuidedDetect(rig, video_dir, take.cameras, obs, offsets, topt, gopt, &guided);
    if (num_frames > 0) {
      obs.erase(
          std::remove_if(obs.begin(), obs.end(),
                         [&](const tracking::Observation2d& o) { return o.frame >= num_frames; }),
          obs.end());
    }
  }

  // All inputs are good: write the self-contained results folder.
  fs::create_directories(dir / "inputs", ec);
  if (ec) throw Error(dir / "inputs", "cannot create folder: " + ec.message());
  tracking::WriteTracks2dCsv(dir / "tracks2d.csv", obs);
  tracking::WriteFrameOffsets(dir / "offsets.json", offsets);
  TakeInfo copy = take;
  WriteTakeInfo(dir / "inputs" / "take.json", copy);
  ik::WriteSubject(dir / "inputs" / "subject.json", subject);
  WriteRig(dir / "inputs" / "cameras.json", rig);
  json source = {{"take", fs::absolute(take_dir).lexically_normal().string()},
                 {"frames", num_frames},
                 {"cameras", take.cameras},
                 {"cameras_from", fs::absolute(rig_path).lexically_normal().string()}};
  WriteFileAtomic(dir / "inputs" / "source.json", source.dump(2) + "\n");
  json sync_rec = {{"max_offset", options.max_offset},
                   {"reference", sync.reference},
                   {"offsets", offsets},
                   {"unresolved", sync.unresolved},
                   {"cost_px", sync.cost_px},
                   {"runner_up_px", sync.runner_up_px},
                   {"seconds", sync_s}};
  WriteStageRecord(dir, "track",
                   {{"decode_s", summary.timing.decode_s},
                    {"detect_s", summary.timing.detect_s},
                    {"detect_cpu_s", summary.timing.detect_cpu_s},
                    {"full_frame_s", summary.timing.full_frame_s},
                    {"roi_s", summary.timing.roi_s},
                    {"region_s", summary.timing.region_s},
                    {"subject_s", summary.timing.subject_s},
                    {"verify_s", summary.timing.verify_s},
                    {"flow_s", summary.timing.flow_s},
                    {"wall_s", Seconds(t0)},
                    {"detections", summary.detections},
                    {"tracked", summary.tracked},
                    {"backfilled", summary.backfilled},
                    {"rejected", summary.rejected},
                    {"rejected_geometry", summary.rejected_geometry},
                    {"full_frame_passes", summary.full_frame_passes},
                    {"roi_passes", summary.roi_passes},
                    {"region_passes", summary.region_passes},
                    {"verified", summary.verified},
                    {"verified_flowed", summary.verified_flowed},
                    {"guided",
                     {{"rounds", options.guided_rounds},
                      {"requests", guided.requests},
                      {"found", guided.found},
                      {"replaced_tracked", guided.replaced_tracked},
                      {"decode_s", guided.decode_s},
                      {"search_s", guided.search_s},
                      {"search_cpu_s", guided.search_cpu_s},
                      {"chase_requests", guided.chase_requests},
                      {"chase_found", guided.chase_found},
                      {"chase_near_border", guided.chase_near_border},
                      {"chase_cpu_s", guided.chase_cpu_s},
                      {"wall_s", guided.wall_s}}},
                    {"frames", summary.frames},
                    {"threads", options.threads},
                    {"transfer", options.transfer},
                    {"mode", options.full_frame ? "full-frame" : "temporal"},
                    {"fast", options.fast && !options.full_frame},
                    {"sync", sync_rec}});
}

static json ReadSource(const fs::path& dir) { return ReadJsonFile(dir / "inputs" / "source.json"); }

void RunTriangulate(const fs::path& dir, const TriangulateStageOptions& options) {
  RequireResultsFolder(dir);
  std::string err;
  if (!options.IsValid(&err)) throw Error("triangulate: " + err);
  const auto t0 = std::chrono::steady_clock::now();
  const Rig rig = ReadRig(dir / "inputs" / "cameras.json");
  const TakeInfo take = ReadTakeInfo(dir / "inputs");
  const json source = ReadSource(dir);
  const auto obs = tracking::ReadTracks2dCsv(dir / "tracks2d.csv");
  tracking::TriangulationOptions opt;
  tracking::TriangulationSummary summary;
  auto markers = tracking::Triangulate(rig, obs, opt, &summary);
  // Each tag's corners checked against its square (the edges of subject.json).
  std::map<int, double> edges;
  for (const auto& m : ik::ReadSubject(dir / "inputs" / "subject.json").markers)
    edges[m.tag_id] = m.size;
  tracking::SquareCheckSummary square;
  tracking::DropOffSquareCorners(&markers, edges, tracking::SquareCheckOptions{}, &square);
  // Short gaps filled (filled = 1), long ones listed in gaps.csv.
  tracking::GapFillOptions gopt;
  gopt.max_gap_frames = options.max_gap_frames;
  if (!gopt.IsValid(&err)) throw Error("triangulate: " + err);
  tracking::GapFillSummary gaps;
  tracking::FillGaps(&markers, gopt, &gaps);
  // Views only one camera saw: kept as 2D observations for fitting to 2D.
  const auto single = tracking::SingleViewObservations(obs, opt.min_cameras);
  std::ostringstream gcsv;
  gcsv << "tag,corner,first_frame,last_frame,length\n";
  for (const auto& g : gaps.unfilled)
    gcsv << g.tag << ',' << g.corner << ',' << g.first_frame << ',' << g.last_frame << ','
         << g.length() << '\n';
  tracking::WriteMarkers3dCsv(dir / "markers3d.csv", markers);
  tracking::WriteTrc(dir / "markers.trc", markers, take.fps, source.value("frames", 0));
  tracking::WriteTracks2dCsv(dir / "single_view2d.csv", single);
  WriteFileAtomic(dir / "gaps.csv", gcsv.str());
  WriteStageRecord(dir, "triangulate",
                   {{"wall_s", Seconds(t0)},
                    {"points", summary.points},
                    {"dropped", summary.dropped},
                    {"outlier_views", summary.outlier_views},
                    {"off_square_dropped", square.dropped},
                    {"single_view", summary.single_view},
                    {"single_view_rows", static_cast<long>(single.size())},
                    {"max_gap_frames", options.max_gap_frames},
                    {"filled_gaps", gaps.filled_gaps},
                    {"filled_samples", gaps.filled_samples},
                    {"long_gaps", gaps.long_gaps},
                    {"long_gap_samples", gaps.long_gap_samples},
                    {"reprojection_rms_px", summary.reprojection_rms_px}});
}

bool SolveStageOptions::IsValid(std::string* error) const {
  if (solver != "ceres" && solver != "gradient-descent") {
    *error = "--solver must be 'ceres' or 'gradient-descent'";
    return false;
  }
  if (fit != "markers" && fit != "2d" && fit != "hybrid") {
    *error = "--fit must be 'markers', '2d' or 'hybrid'";
    return false;
  }
  if (fit == "2d" && solver != "ceres") {
    *error = "--fit 2d needs --solver ceres";
    return false;
  }
  if (subject.empty() || subject == "auto") {  // RunSolve reads a subject.json
    *error = "--subject must be 'calibrate', 'template' or a subject.json ('auto' is process's)";
    return false;
  }
  return true;
}

fs::path SolvedSubjectPath(const fs::path& dir) {
  std::error_code ec;
  return fs::exists(dir / "subject.json", ec) ? dir / "subject.json"
                                              : dir / "inputs" / "subject.json";
}

namespace {

// --fit hybrid's observations: the triangulated markers, plus a ray per corner of the tags one
// camera saw (single_view2d.csv). A tracked corner (optical flow, 1-2 px off) counts only for
// a segment that nothing better places in that frame (no triangulated marker, no detected
// single view): a ray fixes no depth, and with 30 % of the horse's detections dropped a
// tracked ray beside a detected one from a camera that nearly faced it turned the head 14°
// (angle 2.2x the full data's). Without tracked rays at all the human's toes, often seen by
// one camera only, went from 0.3° to 3.2° (human walk seed 1).
std::vector<ik::FrameObservations> WithSingleViewRays(
    const fs::path& dir, const ik::Skeleton& subject,
    const std::vector<ik::FrameObservations>& per_frame, int frames) {
  auto observed = per_frame;
  std::error_code ec;
  if (!fs::exists(dir / "single_view2d.csv", ec)) return observed;
  const Rig rig = ReadRig(dir / "inputs" / "cameras.json");
  auto single = ReadCornerFrames(dir / "single_view2d.csv", subject, rig, frames);
  for (size_t f = 0; f < single.size() && f < observed.size(); ++f) {
    std::set<int> placed;  // segments
    for (const auto& m : observed[f].markers) placed.insert(subject.markers[m.marker].segment);
    for (const auto& c : single[f].corners)
      if (c.weight >= 1) placed.insert(subject.markers[c.marker].segment);
    auto& corners = single[f].corners;
    corners.erase(std::remove_if(corners.begin(), corners.end(),
                                 [&](const ik::CornerObservation2d& c) {
                                   return c.weight < 1 &&
                                          placed.count(subject.markers[c.marker].segment);
                                 }),
                  corners.end());
  }
  ik::AddRays(rig, single, 1.0, &observed);
  return observed;
}

}  // namespace

void RunSolve(const fs::path& dir, const SolveStageOptions& options) {
  RequireResultsFolder(dir);
  std::string err;
  if (!options.IsValid(&err)) throw Error("solve: " + err);
  const TakeInfo take = ReadTakeInfo(dir / "inputs");
  const ik::Skeleton templ = ik::ReadSubject(dir / "inputs" / "subject.json");
  const json source = ReadSource(dir);
  const int frames = source.value("frames", 0);
  const auto per_frame = ReadMarkerFrames(dir / "markers3d.csv", templ, frames);
  const bool hybrid = options.fit == "hybrid" && options.solver == "ceres";
  // With --fit hybrid the subject estimate fits the single views too.
  const auto observed = hybrid ? WithSingleViewRays(dir, templ, per_frame, frames) : per_frame;

  // The subject: estimated from the take, the template as it is, or a subject.json given
  // (calibrated from another take of the subject), checked against the template and used as
  // it is. The stage record keeps the file's absolute path as `subject`, so that a re-solve
  // (model-guided detection) reads the same file.
  const auto t_subject = std::chrono::steady_clock::now();
  ik::Skeleton subject = templ;
  json subject_record = nullptr;
  std::string subject_used = options.subject;
  const bool subject_file = IsSubjectFile(options.subject);
  if (options.subject == "calibrate") {
    ik::SubjectCalibrationSummary cal;
    subject = EstimateSubject(templ, observed, &cal);
    subject_record = SubjectCalibrationReport(templ, subject, cal, nullptr);
    subject_record["wall_s"] = Seconds(t_subject);
  } else if (subject_file) {
    subject = ReadMatchingSubject(options.subject, templ);
    subject_used = fs::absolute(options.subject).lexically_normal().string();
  }
  const double subject_s = Seconds(t_subject);

  std::unique_ptr<ik::PoseSolver> solver;
  const ik::IkOptions ik_options;
  if (!ik_options.IsValid(&err)) throw Error("solve: " + err);
  if (options.solver == "ceres") {
    solver = ik::MakeCeresSolver(subject, ik_options);
  } else {
    ik::GradientDescentOptions o;
    if (!o.IsValid(&err)) throw Error("solve: " + err);
    solver = ik::MakeGradientDescentSolver(subject, o);
  }
  ik::IkSummary summary;
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<ik::FrameResult> results;
  if (options.fit == "2d") {
    const Rig rig = ReadRig(dir / "inputs" / "cameras.json");
    const auto corners = ReadCornerFrames(dir / "tracks2d.csv", subject, rig, frames);
    results = SolveFit2d(subject, rig, corners, per_frame, &summary);
  } else if (hybrid) {
    results = ik::SolveSequence(subject, *solver, observed, &summary);
  } else {
    results = ik::SolveSequence(subject, *solver, per_frame, &summary);
  }
  // ms_per_frame (DESIGN.md §6): the wall clock of the pose solve on its one thread
  // (IkSummary::total_seconds; reading files and the subject estimate are outside it, wall_s
  // has them); cpu_ms_per_frame: that thread's CPU time, which other processes' load does
  // not inflate.
  double solve_wall_s = summary.total_seconds;
  double solve_cpu_s = summary.cpu_seconds;
  if (options.smooth) {  // the per-frame solve is the smoothing's initial guess (smoothing.h)
    ik::SmoothingOptions so;
    so.fps = take.fps;
    results = ik::SmoothSequence(subject, ik_options, so, per_frame, results, &summary);
    solve_wall_s += summary.total_seconds;
    solve_cpu_s += summary.cpu_seconds;
  }
  const double solve_s = Seconds(t0);

  ik::Motion motion;
  motion.fps = take.fps;
  std::ostringstream res;
  res << "frame,status,iterations,cost,rms_mm,max_mm\n";
  for (const auto& r : results) {
    res << r.frame << ',' << (r.flagged ? "flagged" : "solved") << ',' << r.iterations << ','
        << FormatDouble(r.cost) << ',' << FormatDouble(r.rms_m * 1000) << ','
        << FormatDouble(r.max_m * 1000) << '\n';
    if (r.flagged) continue;
    motion.frames.push_back(r.frame);
    motion.poses.push_back(r.pose);
  }
  // DIR/subject.json is the subject of motion.csv: written first, and removed when this solve
  // used the template, so that later stages never pair a motion with another subject.
  if (options.subject != "template") {
    ik::WriteSubject(dir / "subject.json", subject);
  } else {
    std::error_code ec;
    fs::remove(dir / "subject.json", ec);
  }
  ik::WriteMotionCsv(dir / "motion.csv", subject, motion);
  ik::WriteMotionMot(dir / "motion.mot", subject, motion);
  ik::WriteJoints3dCsv(dir / "joints3d.csv", subject, motion);
  WriteFileAtomic(dir / "ik_residuals.csv", res.str());
  WriteStageRecord(
      dir, "solve",
      {{"wall_s", solve_s},
       {"frames", static_cast<int>(results.size())},
       {"solved", summary.solved},
       {"flagged", summary.flagged},
       {"ms_per_frame", results.empty() ? 0.0 : 1000.0 * solve_wall_s / results.size()},
       {"cpu_ms_per_frame", results.empty() ? 0.0 : 1000.0 * solve_cpu_s / results.size()},
       {"mean_iterations", summary.mean_iterations},
       {"solver", options.solver},
       // gradient descent fits the markers only (it has no ray residuals)
       {"fit", options.fit == "hybrid" && options.solver != "ceres" ? "markers" : options.fit},
       {"subject", subject_used},
       {"subject_trial", subject_file && !options.subject_trial.empty()
                             ? json(options.subject_trial)
                             : json(nullptr)},
       {"subject_calibration", subject_record},
       {"subject_s", subject_s},
       {"smooth", options.smooth},
       {"threads", 1}});
}

long RunModelGuided(const fs::path& dir, int threads) {
  RequireResultsFolder(dir);
  const auto t0 = std::chrono::steady_clock::now();
  const TakeInfo take = ReadTakeInfo(dir / "inputs");
  const Rig rig = ReadRig(dir / "inputs" / "cameras.json");
  const ik::Skeleton subject = ik::ReadSubject(SolvedSubjectPath(dir));
  const ik::Motion motion = ik::ReadMotionCsv(dir / "motion.csv", subject);
  const json track_rec = ReadStageRecord(dir, "track");
  if (track_rec.is_null()) throw Error(dir / "stages" / "track.json", "not found");
  if (track_rec.value("mode", "") == "full-frame") return 0;  // no guided detection asked
  // The tracker as `track` ran it (the ids: the template's, as there).
  TrackStageOptions so;
  so.threads = threads;
  so.transfer = track_rec.value("transfer", so.transfer);
  const tracking::TrackOptions topt =
      TrackerOptions(take, ik::ReadSubject(dir / "inputs" / "subject.json"), so);
  std::string err;
  if (!topt.IsValid(&err)) throw Error("model-guided detection: " + err);
  // Every tag's corners in every solved frame.
  tracking::PredictedTags tags;
  for (size_t i = 0; i < motion.frames.size(); ++i) {
    const auto corners =
        ik::MarkerCornersInWorld(subject, ik::ComputeWorldFrames(subject, motion.poses[i]));
    for (size_t m = 0; m < subject.markers.size(); ++m)
      tags[{motion.frames[i], subject.markers[m].tag_id}] = corners[m];
  }
  const tracking::GuidedOptions gopt;
  const auto views = tracking::ProjectPredictedTags(rig, take.cameras, tags, gopt);
  const json source = ReadSource(dir);
  const fs::path video_dir = fs::path(source.at("take").get<std::string>()) / "video";
  const auto obs = tracking::ReadTracks2dCsv(dir / "tracks2d.csv");
  tracking::GuidedSummary summary;
  const auto found = tracking::DetectAtPredictedViews(
      video_dir, take.cameras, obs, views, tracking::ReadFrameOffsets(dir / "offsets.json"), topt,
      gopt, &summary);
  if (summary.predicted_found > 0) tracking::WriteTracks2dCsv(dir / "tracks2d.csv", found);
  const double detect_s = Seconds(t0);
  double replaced_s = 0;  // the triangulate and solve stages run again, as they ran first
  if (summary.predicted_found > 0) {
    // Triangulated and solved again with the views found, as the last solve was.
    const json solve_rec = ReadStageRecord(dir, "solve");
    const json tri_rec = ReadStageRecord(dir, "triangulate");
    for (const json* r : {&solve_rec, &tri_rec})
      if (r->is_object()) replaced_s += r->value("wall_s", 0.0) + r->value("subject_s", 0.0);
    SolveStageOptions solve;
    if (!solve_rec.is_null()) {
      solve.solver = solve_rec.value("solver", solve.solver);
      solve.fit = solve_rec.value("fit", solve.fit);
      solve.subject = solve_rec.value("subject", solve.subject);
      if (solve_rec.value("subject_trial", json()).is_string())
        solve.subject_trial = solve_rec["subject_trial"].get<std::string>();
      solve.smooth = solve_rec.value("smooth", solve.smooth);
    }
    RunTriangulate(dir);
    RunSolve(dir, solve);
  }
  WriteStageRecord(dir, "model_guided",
                   {{"predicted_views", static_cast<long>(views.size())},
                    {"requests", summary.predicted_requests},
                    {"found", summary.predicted_found},
                    {"near_border", summary.predicted_near_border},
                    {"search_cpu_s", summary.predicted_cpu_s},
                    {"detect_wall_s", detect_s},
                    {"replaced_pass_s", replaced_s},
                    {"wall_s", Seconds(t0)}});
  return summary.predicted_found;
}

void RunExport(const fs::path& dir, const std::string& format) {
  RequireResultsFolder(dir);
  const auto t0 = std::chrono::steady_clock::now();
  const ik::Skeleton subject = ik::ReadSubject(SolvedSubjectPath(dir));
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
  WriteStageRecord(
      dir, "export",
      {{"wall_s", Seconds(t0)}, {"format", format}, {"file", out.filename().string()}});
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

TakeSubject ReadTakeSubject(const fs::path& take_dir) {
  TakeSubject who;
  json raw;
  try {
    raw = ReadTakeInfo(take_dir).raw;
  } catch (const Error&) {
    return who;  // the take fails at `track`, which says why
  }
  if (raw.contains("subject_id") && raw["subject_id"].is_string())
    who.id = raw["subject_id"].get<std::string>();
  who.calibration_trial = raw.value("trial", json()) == json("range-of-motion");
  return who;
}

}  // namespace muybridge::app
