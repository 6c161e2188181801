// Full-frame against temporal tracking on one take, one thread each: wall times, their
// ratio, detection counts and, with truth/tracks2d.csv, the report's tracking figures.
// Optionally checks frame-offset estimation (truth/offsets.json, or offsets simulated by
// renumbering the tracked frames).
//
//   muybridge_track_bench TAKE [--transfer srgb|linear] [--repeat N] [--simulate-offsets MAX]
//                              [temporal options, --help]
#include <time.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <tuple>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/tracking/guided.h"
#include "muybridge/tracking/offsets.h"
#include "muybridge/tracking/tracks.h"

namespace fs = std::filesystem;
using namespace muybridge;
using namespace muybridge::tracking;

namespace {

// The report's tracking figures (docs/REPORT.md), and the tracked corners' RMS error.
struct Figures {
  double detection_rate = 0, tracked_fraction = 0, corner_rmse_px = 0, tracked_rmse_px = 0;
  long visible = 0;
};

Figures Score(const std::vector<Observation2d>& obs, const std::map<ViewKey, TruthView>& truth) {
  std::map<ViewKey, std::pair<bool, bool>> seen;
  double sum_sq = 0, tracked_sq = 0;
  long n = 0, tracked_n = 0;
  for (const Observation2d& o : obs) {
    const ViewKey key{o.frame, o.camera, o.tag};
    auto it = truth.find(key);
    if (it == truth.end() || !it->second.visible) continue;
    auto& s = seen[key];
    const bool detected = o.source == "detected";
    (detected ? s.first : s.second) = true;
    if (o.corner < 0) continue;
    auto c = it->second.corners.find(o.corner);
    if (c == it->second.corners.end()) continue;
    const double e2 = (Eigen::Vector2d(o.u, o.v) - c->second).squaredNorm();
    if (detected) {
      sum_sq += e2;
      ++n;
    } else {
      tracked_sq += e2;
      ++tracked_n;
    }
  }
  Figures f;
  long detected = 0, tracked_only = 0;
  for (const auto& [key, v] : truth) {
    if (!v.visible) continue;
    ++f.visible;
    auto it = seen.find(key);
    if (it == seen.end()) continue;
    if (it->second.first) {
      ++detected;
    } else if (it->second.second) {
      ++tracked_only;
    }
  }
  if (f.visible > 0) {
    f.detection_rate = static_cast<double>(detected) / f.visible;
    f.tracked_fraction = static_cast<double>(tracked_only) / f.visible;
  }
  f.corner_rmse_px = n > 0 ? std::sqrt(sum_sq / n) : 0;
  f.tracked_rmse_px = tracked_n > 0 ? std::sqrt(tracked_sq / tracked_n) : 0;
  return f;
}

void PrintRun(const char* name, const TrackSummary& s, double cpu_s) {
  std::printf(
      "%-18s wall %6.3f s  thread CPU %6.3f s  detect %6.3f s (CPU %6.3f s)  decode %6.3f s  "
      "detections %5ld  tracked %4ld  backfilled %4ld  verified %4ld (%ld flowed)  full passes "
      "%4ld  crop passes %5ld  rejected %ld + %ld geometry\n",
      name, s.timing.wall_s, cpu_s, s.timing.detect_s, s.timing.detect_cpu_s, s.timing.decode_s,
      s.detections, s.tracked, s.backfilled, s.verified, s.verified_flowed, s.full_frame_passes,
      s.roi_passes, s.rejected, s.rejected_geometry);
  if (s.full_frame_passes + s.roi_passes > 0) {
    std::printf(
        "%-18s of detect CPU: full-frame %.3f s, subject region %.3f s, regions %.3f s (%ld), "
        "crops %.3f s, known-code reads %.3f s, flow %.3f s\n",
        "", s.timing.full_frame_s, s.timing.subject_s, s.timing.region_s, s.region_passes,
        s.timing.roi_s, s.timing.verify_s, s.timing.flow_s);
  }
}

void CheckOffsets(const Rig& rig, const std::vector<Observation2d>& obs,
                  const std::map<std::string, int>& truth, int max_offset, const char* what) {
  FrameOffsetSummary summary;
  const auto t0 = std::chrono::steady_clock::now();
  const auto found = EstimateFrameOffsets(rig, obs, max_offset, &summary);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const int ref = truth.count(summary.reference) ? truth.at(summary.reference) : 0;
  int exact = 0, total = 0;
  std::printf("frame offsets (%s, reference %s):\n", what, summary.reference.c_str());
  for (const auto& [camera, offset] : found) {
    const int expected = (truth.count(camera) ? truth.at(camera) : 0) - ref;
    ++total;
    exact += offset == expected;
    std::printf("  %-8s found %+d  true %+d  cost %.3f px  runner-up %.3f px  pairs %ld\n",
                camera.c_str(), offset, expected,
                summary.cost_px.count(camera) ? summary.cost_px.at(camera) : 0.0,
                summary.runner_up_px.count(camera) ? summary.runner_up_px.at(camera) : 0.0,
                summary.pairs.count(camera) ? summary.pairs.at(camera) : 0L);
  }
  std::printf("  %d of %d offsets exact (searched -%d..%d, %.2f s)\n", exact, total, max_offset,
              max_offset, seconds);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Full-frame against temporal tracking on one take (one thread each)"};
  std::string take_dir, transfer = "srgb";
  int every = TemporalOptions().full_frame_every, simulate = 0;
  unsigned seed = 1;
  app.add_option("take", take_dir, "take folder (take.json, subject.json, video/)")->required();
  app.add_option("--transfer", transfer, "srgb (linearize before detecting) or linear");
  app.add_option("--every", every, "temporal: full-frame detection every N frames");
  app.add_option("--simulate-offsets", simulate,
                 "renumber the tracked frames by random offsets in -MAX..MAX per camera and "
                 "estimate them (needs cameras.json)");
  app.add_option("--seed", seed, "seed of the simulated offsets");
  // --fast: the preset's options (FastTemporalOptions, guided detection without chasing) as
  // the defaults of the flags below, which may change them.
  bool fast = false;
  for (int i = 1; i < argc; ++i) fast = fast || std::string(argv[i]) == "--fast";
  app.add_flag("--fast", fast,
               "the fast preset (FastTemporalOptions, --guided-chase 0) as the defaults");
  TemporalOptions topt = fast ? FastTemporalOptions() : TemporalOptions();
  if (fast) every = topt.full_frame_every;
  app.add_option("--full-scale", topt.full_frame_scale, "temporal: full-frame passes' scale");
  app.add_option("--full-decimate", topt.full_frame_decimate,
                 "temporal: full-frame passes' quad_decimate (0: the detector's)");
  app.add_option("--roi-scale", topt.roi_scale, "temporal: scale of crops around small tags");
  app.add_option("--scale-below", topt.roi_scale_below_px,
                 "temporal: small = shortest edge below (px)");
  app.add_option("--margin", topt.roi_margin_px, "temporal: crop margin (px)");
  app.add_option("--margin-speed", topt.roi_margin_speed, "temporal: crop margin per px/frame");
  app.add_option("--margin-fraction", topt.roi_margin_fraction,
                 "temporal: crop margin per tag size");
  app.add_option("--backfill", topt.backfill_frames, "temporal: frames searched backwards");
  app.add_option("--subject-scale", topt.subject_scale, "temporal: subject region scale");
  app.add_option("--region-every", topt.region_every,
                 "temporal: the region around the tags followed every N frames (0: never)");
  app.add_option("--region-speed", topt.region_min_speed_px,
                 "temporal: region passes only while the tags followed move at least this "
                 "fast (median, px/frame; 0: always)");
  app.add_option("--region-max", topt.region_max_fraction,
                 "temporal: no region pass when the region exceeds this image fraction");
  app.add_option("--subject-grow", topt.subject_grow, "temporal: subject region growth");
  app.add_option("--idle-every", topt.idle_full_frame_every,
                 "temporal: full-frame detection every N frames while no tag is followed");
  app.add_option("--idle-decimate", topt.idle_full_frame_decimate,
                 "temporal: idle full-frame passes' quad_decimate (0: as --full-decimate)");
  app.add_option("--region-decimate", topt.region_decimate,
                 "temporal: region passes' quad_decimate (0: the detector's)");
  app.add_option("--flow-levels", topt.flow_levels, "temporal: optical flow pyramid levels");
  app.add_option("--flow-window", topt.flow_window_px, "temporal: optical flow window (px)");
  app.add_option("--other", topt.retry_other_encoding, "temporal: retry on the other encoding");
  app.add_option("--verify", topt.verify_known, "temporal: FitKnownTag before the detector");
  app.add_option("--verify-errors", topt.verify_max_errors, "temporal: FitKnownTag cells wrong");
  app.add_option("--verify-search", topt.verify_search_px, "temporal: FitKnownTag search (px)");
  app.add_option("--verify-flowed", topt.verify_flowed,
                 "temporal: FitKnownTag from flowed corners");
  app.add_option("--max-flow", topt.max_flow_frames,
                 "temporal: consecutive frames a tag may be followed by flow");
  app.add_option("--flow-shape", topt.flow_max_shape_change,
                 "temporal: largest relative shape change of a flowed quad (0: no check)");
  app.add_option("--crops", topt.crop_search, "temporal: the detector in crops");
  app.add_option("--flow-first", topt.flow_before_crops,
                 "temporal: read flowed corners before the detector's crops");
  app.add_option("--subject-other", topt.subject_other_encoding,
                 "temporal: subject region on the other encoding too");
  GuidedOptions gopt;
  if (fast) gopt.chase_frames = 0;
  app.add_option("--guided-rounds", gopt.rounds, "guided detection rounds after temporal (0: off)");
  app.add_option("--guided-interp", gopt.max_interpolate_frames,
                 "guided: frames interpolated over");
  app.add_option("--guided-interp2d", gopt.max_interpolate_frames_2d,
                 "guided: frames interpolated over in 2D");
  app.add_option("--guided-errors", gopt.max_errors, "guided: cells allowed wrong");
  app.add_option("--guided-angle", gopt.max_view_angle_deg, "guided: largest view angle (deg)");
  app.add_option("--guided-edge", gopt.min_edge_px, "guided: smallest projected edge (px)");
  app.add_option("--guided-search", gopt.search_px, "guided: FitKnownTag search (px)");
  app.add_option("--guided-chase", gopt.chase_frames,
                 "guided: frames a missing view is chased from its camera's detections (0: off)");
  app.add_option("--lost-widen", topt.lost_search_widen, "temporal: lost search widening");
  bool temporal_only = false, fit_edges = true;
  int repeat = 1;
  app.add_option("--repeat", repeat,
                 "runs of each configuration (the fastest counts; times are thread CPU too)");
  app.add_option("--fit-edges", fit_edges, "fit edges in linear light (runs 2 and 3)");
  app.add_flag("--temporal-only", temporal_only, "skip the full-frame runs (tuning)");
  std::string write_dir;
  app.add_option("--write", write_dir, "write full.csv and temporal.csv (tracks2d) here");
  CLI11_PARSE(app, argc, argv);
  try {
    const TakeInfo take = ReadTakeInfo(take_dir);
    const nlohmann::json subject = ReadJsonFile(take.subject_path());
    TrackOptions base;
    base.threads = 1;
    base.detector.family = take.tag_family;
    base.detector.linearize_srgb = transfer == "srgb";
    if (subject.contains("markers")) {
      for (const auto& m : subject["markers"])
        base.accept_ids.insert(JsonGet<int>(m, "tag", take.subject_path()));
    }
    const fs::path video = take.dir / "video";

    // Each configuration `repeat` times, interleaved; the smallest times count (the machine
    // may be shared). CPU: the calling thread's, which with one tracking thread does all
    // the detection (video decoding may use threads of its own).
    auto thread_cpu_s = [] {
      timespec ts;
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
      return ts.tv_sec + 1e-9 * ts.tv_nsec;
    };
    auto run = [&](const TrackOptions& o, TrackSummary* s, double* cpu_s) {
      const double c0 = thread_cpu_s();
      TrackSummary one;
      auto obs = TrackTake(video, take.cameras, o, &one);
      const double cpu = thread_cpu_s() - c0;
      if (s->cameras == 0 || one.timing.wall_s < s->timing.wall_s)
        s->timing.wall_s = one.timing.wall_s;
      const TrackTiming best = s->cameras == 0 ? one.timing : s->timing;
      *s = one;
      s->timing.wall_s = std::min(best.wall_s, one.timing.wall_s);
      if (best.detect_s < one.timing.detect_s) {
        s->timing.detect_s = best.detect_s;
        s->timing.full_frame_s = best.full_frame_s;
        s->timing.roi_s = best.roi_s;
        s->timing.subject_s = best.subject_s;
        s->timing.region_s = best.region_s;
        s->timing.verify_s = best.verify_s;
        s->timing.flow_s = best.flow_s;
      }
      s->timing.decode_s = std::min(best.decode_s, one.timing.decode_s);
      s->timing.detect_cpu_s = std::min(best.detect_cpu_s, one.timing.detect_cpu_s);
      *cpu_s = *cpu_s > 0 ? std::min(*cpu_s, cpu) : cpu;
      return obs;
    };
    TrackSummary full_s, filtered_s, temporal_s;
    double full_cpu = 0, filtered_cpu = 0, temporal_cpu = 0;
    TrackOptions filtered = base;  // the detector options temporal tracking is run with
    filtered.filter.enabled = true;
    filtered.detector.fit_edges_linear = fit_edges;
    TrackOptions temporal = filtered;
    temporal.temporal = true;
    temporal.temporal_options = topt;
    temporal.temporal_options.full_frame_every = every;
    std::vector<Observation2d> full, full_filtered, tracked;
    for (int r = 0; r < repeat; ++r) {
      if (!temporal_only) {
        full = run(base, &full_s, &full_cpu);
        full_filtered = run(filtered, &filtered_s, &filtered_cpu);
      }
      tracked = run(temporal, &temporal_s, &temporal_cpu);
    }
    // Guided detection after temporal tracking (needs the rig), timed once.
    std::error_code rig_ec;
    const fs::path rig_file = fs::exists(take.cameras_path(), rig_ec)
                                  ? take.cameras_path()
                                  : take.truth_dir() / "cameras.json";
    std::vector<Observation2d> guided;
    GuidedSummary guided_s;
    double guided_cpu = 0;
    if (gopt.rounds > 0 && fs::exists(rig_file, rig_ec)) {
      const double c0 = thread_cpu_s();
      guided = GuidedDetect(ReadRig(rig_file), video, take.cameras, tracked, {}, temporal, gopt,
                            &guided_s);
      guided_cpu = thread_cpu_s() - c0;
      std::printf(
          "guided             wall %6.3f s  thread CPU %6.3f s  decode %6.3f s  search %6.3f s"
          " (CPU %6.3f s)  requests %ld  found %ld  (%ld were tracked)\n",
          guided_s.wall_s, guided_cpu, guided_s.decode_s, guided_s.search_s, guided_s.search_cpu_s,
          guided_s.requests, guided_s.found, guided_s.replaced_tracked);
    }

    if (!write_dir.empty()) {
      if (!temporal_only) WriteTracks2dCsv(fs::path(write_dir) / "full.csv", full);
      WriteTracks2dCsv(fs::path(write_dir) / "temporal.csv", tracked);
      if (!guided.empty()) WriteTracks2dCsv(fs::path(write_dir) / "guided.csv", guided);
    }
    std::printf("take %s: %d cameras, %d frames, one thread\n", take.dir.c_str(),
                temporal_s.cameras, temporal_s.frames);
    PrintRun("full-frame", full_s, full_cpu);
    PrintRun("full-frame+opts", filtered_s, filtered_cpu);
    PrintRun("temporal+opts", temporal_s, temporal_cpu);
    if (!temporal_only) {
      std::printf(
          "speed-up of temporal over full-frame (same options): wall %.2fx, thread CPU %.2fx, "
          "detection %.2fx\n",
          filtered_s.timing.wall_s / temporal_s.timing.wall_s, filtered_cpu / temporal_cpu,
          filtered_s.timing.detect_s / temporal_s.timing.detect_s);
      std::printf(
          "speed-up of temporal over today's full-frame: wall %.2fx, thread CPU %.2fx, "
          "detection %.2fx\n",
          full_s.timing.wall_s / temporal_s.timing.wall_s, full_cpu / temporal_cpu,
          full_s.timing.detect_s / temporal_s.timing.detect_s);
      if (guided_s.wall_s > 0) {
        const double w = temporal_s.timing.wall_s + guided_s.wall_s, c = temporal_cpu + guided_cpu;
        std::printf(
            "speed-up of temporal+guided over full-frame (same options): wall %.2fx, thread CPU "
            "%.2fx; over today's full-frame: wall %.2fx, thread CPU %.2fx\n",
            filtered_s.timing.wall_s / w, filtered_cpu / c, full_s.timing.wall_s / w, full_cpu / c);
      }
    }

    std::error_code ec;
    const fs::path truth_tracks = take.truth_dir() / "tracks2d.csv";
    if (fs::exists(truth_tracks, ec)) {
      const auto truth = ReadTruthTracks2d(truth_tracks);
      const std::pair<const char*, const std::vector<Observation2d>*> runs[] = {
          {"full-frame", &full},
          {"full-frame+opts", &full_filtered},
          {"temporal+opts", &tracked},
          {"temporal+guided", &guided}};
      std::map<std::string, double> rate;
      for (const auto& [name, obs] : runs) {
        if (obs->empty() && (temporal_only || obs == &guided)) continue;
        const Figures f = Score(*obs, truth);
        rate[name] = f.detection_rate;
        std::printf(
            "%-18s detection_rate %.4f  tracked_fraction %.4f  sum %.4f  corner_rmse_px %.4f  "
            "tracked corners %.3f px  (%ld visible views)\n",
            name, f.detection_rate, f.tracked_fraction, f.detection_rate + f.tracked_fraction,
            f.corner_rmse_px, f.tracked_rmse_px, f.visible);
      }
      if (!temporal_only) {
        // The acceptance figure: detection CPU time (decoding excluded: both decode every
        // frame) of tracking-assisted detection, guided detection included, against the
        // cheaper full-frame run; its detection_rate against the better full-frame run.
        const double full_cpu_s =
            std::min(full_s.timing.detect_cpu_s, filtered_s.timing.detect_cpu_s);
        const double assisted_cpu_s = temporal_s.timing.detect_cpu_s + guided_s.search_cpu_s;
        const double full_rate = std::max(rate["full-frame"], rate["full-frame+opts"]);
        const double assisted_rate =
            rate.count("temporal+guided") ? rate["temporal+guided"] : rate["temporal+opts"];
        std::printf(
            "ACCEPTANCE detection CPU: full-frame %.3f s, tracking-assisted %.3f s (temporal "
            "%.3f + guided %.3f): %.2fx faster; detection_rate full-frame %.4f, "
            "tracking-assisted %.4f (%s)\n",
            full_cpu_s, assisted_cpu_s, temporal_s.timing.detect_cpu_s, guided_s.search_cpu_s,
            full_cpu_s / assisted_cpu_s, full_rate, assisted_rate,
            assisted_rate >= full_rate ? "no loss" : "LOSS");
      }
    }

    const fs::path rig_path = fs::exists(take.cameras_path(), ec)
                                  ? take.cameras_path()
                                  : take.truth_dir() / "cameras.json";
    const fs::path offsets_path = take.truth_dir() / "offsets.json";
    if (fs::exists(offsets_path, ec) && fs::exists(rig_path, ec)) {
      const auto truth_offsets = ReadFrameOffsets(offsets_path);
      int max_offset = 0;
      for (const auto& [c, o] : truth_offsets) max_offset = std::max(max_offset, std::abs(o));
      CheckOffsets(ReadRig(rig_path), tracked, truth_offsets, 2 * std::max(3, max_offset),
                   "truth/offsets.json");
    }
    if (simulate > 0 && fs::exists(rig_path, ec)) {
      // Frame i of camera c's simulated video shows truth frame i + o_c: renumber the
      // (synchronized) tracks to i = frame - o_c and drop what falls outside the take.
      std::mt19937 rng(seed);
      std::uniform_int_distribution<int> draw(-simulate, simulate);
      std::map<std::string, int> truth_offsets, inverse;
      for (const std::string& c : take.cameras) {
        truth_offsets[c] = draw(rng);
        inverse[c] = -truth_offsets[c];
      }
      const auto shifted = ApplyFrameOffsets(tracked, inverse, temporal_s.frames);
      // Offsets relative to the first camera span twice the range.
      CheckOffsets(ReadRig(rig_path), shifted, truth_offsets, 2 * simulate, "simulated");
    }
  } catch (const Error& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
