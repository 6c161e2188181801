// muybridge: the command-line program (DESIGN.md §3).
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <opencv2/core/utils/logger.hpp>
#include <thread>

#include "inbetween.h"
#include "muybridge/capture/io.h"
#include "muybridge/synth/synth.h"
#include "pipeline.h"
#include "retarget_stage.h"
#include "subject_stage.h"

#ifndef MUYBRIDGE_VERSION
#define MUYBRIDGE_VERSION "0.0.0"
#endif

namespace fs = std::filesystem;
using muybridge::Error;
namespace app = muybridge::app;

namespace {

void ParseSize(const std::string& s, int* w, int* h) {
  const auto x = s.find('x');
  try {
    if (x == std::string::npos) throw std::invalid_argument(s);
    *w = std::stoi(s.substr(0, x));
    *h = std::stoi(s.substr(x + 1));
  } catch (const std::exception&) {
    throw Error("--size must be WIDTHxHEIGHT, e.g. 1280x720 (got '" + s + "')");
  }
}

void PrintHeadline(const nlohmann::json& report) {
  std::cout << "Headline figures (" << report.value("take", "") << ", " << report.value("frames", 0)
            << " frames, " << report.value("cameras", 0) << " cameras):\n";
  for (const auto& [k, v] : app::HeadlineFigures(report))
    std::cout << "  " << k << ": " << (v.is_null() ? std::string("null") : v.dump()) << "\n";
}

int DefaultThreads() { return std::max(1u, std::thread::hardware_concurrency()); }

}  // namespace

int main(int argc, char** argv) {
  // Our errors are one line that names the file; FFmpeg's and OpenCV's own messages about
  // a broken video would only add noise around it. (A user's own setting wins.)
  setenv("OPENCV_FFMPEG_LOGLEVEL", "-8", /*overwrite=*/0);
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  CLI::App cli{
      "muybridge: multi-camera AprilTag motion capture. Tracks tags in synchronized videos, "
      "triangulates "
      "them, fits a jointed skeleton by Ceres inverse kinematics and exports glTF clips; renders "
      "synthetic takes with ground truth and reports accuracy against it.",
      "muybridge"};
  cli.set_version_flag("--version", std::string("muybridge ") + MUYBRIDGE_VERSION);
  cli.require_subcommand(1);
  cli.failure_message([](const CLI::App*, const CLI::Error& e) {
    return std::string("muybridge: ") + e.what() + " (see --help)\n";
  });

  // demo
  std::string demo_out = "out/demo";
  auto* demo = cli.add_subcommand(
      "demo",
      "Render a small synthetic take (the galloping horse, 8 cameras in a ring), "
      "process it end to end and print the headline figures; results in "
      "DIR/out/take/.");
  demo->add_option("--out", demo_out, "output folder")->capture_default_str();

  // synth
  muybridge::synth::SynthOptions so;
  std::string size = "1280x720", bvh, contact_sheet;
  int offsets = 0;
  double subject_error = 0;
  bool no_cameras = false;
  std::string synth_out;
  auto* synth = cli.add_subcommand(
      "synth", "Render a Muybridge-style synthetic take with full ground truth (truth/).");
  synth->add_option("--scene", so.scene, "leg | human-walk | human-run | horse-gallop")
      ->capture_default_str();
  synth->add_option("--rig", so.rig, "ring | muybridge-line")->capture_default_str();
  synth->add_option("--cameras", so.cameras, "number of cameras")->capture_default_str();
  synth->add_option("--frames", so.frames, "number of frames")->capture_default_str();
  synth->add_option("--fps", so.fps, "frames per second")->capture_default_str();
  synth->add_option("--size", size, "image size WIDTHxHEIGHT")->capture_default_str();
  synth->add_option("--preset", so.preset, "clean (PNG, no noise) | realistic (H.264, noise)")
      ->capture_default_str();
  synth->add_option("--seed", so.seed, "random seed (same seed, same bytes)")
      ->capture_default_str();
  synth->add_option("--bvh", bvh, "drive human-walk / human-run from a BVH recording (CMU naming)");
  synth
      ->add_option("--offsets", offsets,
                   "per-camera constant frame offsets drawn from -MAX..MAX (truth/offsets.json)")
      ->capture_default_str();
  synth
      ->add_option("--subject-error", subject_error,
                   "true subject (truth/subject.json) off the template by up to PCT %")
      ->capture_default_str();
  synth->add_flag("--no-cameras", no_cameras, "leave cameras.json out (calibrate from calib/)");
  synth->add_option("--contact-sheet", contact_sheet,
                    "write a contact sheet PNG of cam00's frames");
  synth->add_option("--threads", so.threads, "render threads (output does not depend on it)")
      ->capture_default_str();
  synth->add_option("--out", synth_out, "take folder to create")->required();

  // calibrate
  std::string calib_take, calib_out;
  bool calib_force = false;
  auto* calibrate = cli.add_subcommand("calibrate",
                                       "Calibrate the rig from the AprilTag board in TAKE/calib/ "
                                       "(board.json, <cam>.mp4) -> TAKE/cameras.json.");
  calibrate->add_option("TAKE", calib_take, "take folder")->required();
  calibrate->add_option("--out", calib_out, "cameras.json to write (default: TAKE/cameras.json)");
  calibrate->add_flag("--force", calib_force, "overwrite an existing cameras.json");

  // track
  std::string take_dir, out_dir;
  app::TrackStageOptions track_opt;
  track_opt.threads = DefaultThreads();
  auto* track =
      cli.add_subcommand("track",
                         "Detect AprilTags in every frame of every camera -> DIR/tracks2d.csv; "
                         "copies the take's inputs into DIR/inputs/.");
  track->add_option("TAKE", take_dir, "take folder")->required();
  track->add_option("--out", out_dir, "results folder DIR")->required();
  track->add_option("--threads", track_opt.threads, "cameras processed in parallel")
      ->capture_default_str();
  track->add_option("--decimate", track_opt.quad_decimate, "apriltag quad_decimate")
      ->capture_default_str();
  track
      ->add_option(
          "--transfer", track_opt.transfer,
          "the video's transfer curve: srgb (edges fitted in linear light; default) | linear "
          "(frames stored linear)")
      ->capture_default_str();
  track->add_flag("--full-frame", track_opt.full_frame,
                  "detect on every whole frame instead of temporal tracking (slower)");
  auto* track_fast = track->add_flag(
      "--fast", track_opt.fast,
      "temporal tracking with the fast preset (about 3x less detection CPU; README: track)");
  track
      ->add_option("--full-frame-every", track_opt.full_frame_every,
                   "temporal tracking: a full-frame pass at least every N frames")
      ->capture_default_str()
      ->excludes(track_fast);
  track
      ->add_option("--max-offset", track_opt.max_offset,
                   "search per-camera frame offsets within +-N frames (0: cameras in sync)")
      ->capture_default_str();

  // triangulate
  std::string dir;
  app::TriangulateStageOptions tri_opt;
  auto* tri = cli.add_subcommand("triangulate",
                                 "Triangulate tag corners -> DIR/markers3d.csv, DIR/markers.trc, "
                                 "DIR/single_view2d.csv, DIR/gaps.csv.");
  tri->add_option("DIR", dir, "results folder")->required();
  tri->add_option("--max-gap", tri_opt.max_gap_frames, "fill gaps up to N frames (0: none)")
      ->capture_default_str();

  // solve
  app::SolveStageOptions solve_opt;
  std::string smooth = solve_opt.smooth ? "on" : "off";
  auto* solve =
      cli.add_subcommand("solve",
                         "Fit the skeleton by inverse kinematics -> DIR/motion.csv, motion.mot, "
                         "joints3d.csv, ik_residuals.csv.");
  solve->add_option("DIR", dir, "results folder")->required();
  solve
      ->add_option("--solver", solve_opt.solver,
                   "ceres (default) | gradient-descent (the lecture notes' baseline)")
      ->capture_default_str();
  solve
      ->add_option(
          "--fit", solve_opt.fit,
          "hybrid (default: the triangulated markers plus the rays of the corners one camera "
          "saw) | markers (the triangulated markers only) | 2d (the 2D tag corners through the "
          "cameras; 20x slower)")
      ->capture_default_str();
  solve
      ->add_option(
          "--subject", solve_opt.subject,
          "template (use DIR/inputs/subject.json as it is; default) | calibrate (estimate segment "
          "lengths and marker placements from the take first -> DIR/subject.json) | FILE (a "
          "subject.json calibrated from another take of the subject, e.g. a human-rom trial, "
          "used as it is -> DIR/subject.json)")
      ->capture_default_str();
  solve
      ->add_option(
          "--smooth", smooth,
          "off (per-frame solve; default: the more accurate on the horse take) | on (then a "
          "sliding-window solve with a joint-acceleration penalty; for noisy markers)")
      ->capture_default_str();

  // export
  std::string format = "glb";
  auto* exp =
      cli.add_subcommand("export", "Export the solved motion -> DIR/clip.glb (or .gltf, .bvh).");
  exp->add_option("DIR", dir, "results folder")->required();
  exp->add_option("--format", format, "glb | gltf | bvh")->capture_default_str();

  // retarget
  app::RetargetStageOptions ret_opt;
  std::string ret_target, ret_map;
  bool ret_no_plant = false;
  auto* ret = cli.add_subcommand("retarget",
                                 "Retarget the solved motion onto another character -> "
                                 "DIR/retarget/<stem>.glb (+ .bvh), <stem>.json.");
  ret->add_option("DIR", dir, "results folder")->required();
  ret->add_option("--target", ret_target,
                  "target character: .glb/.gltf (its skin), .bvh or subject .json")
      ->required();
  ret->add_option("--map", ret_map,
                  "joint map JSON {source: target} (default: a shipped map that fits the "
                  "target, else joints matched by name)");
  ret->add_flag("--in-place", ret_opt.in_place, "keep the root over the origin");
  ret->add_flag("--no-plant", ret_no_plant, "do not plant the feet during contacts");
  std::string ret_source;
  ret->add_option("--source", ret_source,
                  "a BVH recording (e.g. CMU) as the motion source instead of "
                  "DIR/motion.csv");

  // report
  std::string truth;
  auto* rep = cli.add_subcommand(
      "report", "Compare every stage against truth -> DIR/report.json, DIR/report.html.");
  rep->add_option("DIR", dir, "results folder")->required();
  rep->add_option("--truth", truth, "truth folder (default: the recorded take's truth/)");

  // process
  std::vector<std::string> takes;
  app::ProcessOptions proc_opt;
  std::string proc_out = "out";
  auto* proc =
      cli.add_subcommand("process",
                         "Run every stage for each take (take folders or folders of takes); "
                         "writes DIR/<take>/ and DIR/summary.csv, DIR/summary.html.");
  proc->add_option("TAKE", takes, "take folders, or folders that hold take folders")->required();
  proc->add_option("--out", proc_out, "output folder")->capture_default_str();
  proc->add_option("--jobs", proc_opt.jobs, "takes processed in parallel")->capture_default_str();
  proc->add_flag("--fast", proc_opt.fast_tracking,
                 "track with the fast preset (`track --fast`; README: track)");
  auto* proc_target =
      proc->add_option("--target", proc_opt.target,
                       "retarget each take onto this character (.glb/.gltf, .bvh, subject .json)");
  proc->add_option("--map", proc_opt.map,
                   "joint map for --target (default: a shipped map that fits)")
      ->needs(proc_target);
  proc->add_option("--subject", proc_opt.subject,
                   "auto (default: takes whose take.json says \"trial\": \"range-of-motion\" "
                   "run first and calibrate their subject; a take with such a trial's "
                   "subject_id, in this run or already in --out, is solved with its subject; "
                   "others calibrate) | calibrate (estimate the subject's segment lengths and "
                   "marker placements from each take itself, then solve) | template (solve with "
                   "the take's subject.json; calibrate only if it fits under 90 % of the "
                   "frames) | FILE (a subject.json calibrated from another take, e.g. a "
                   "human-rom trial, used as it is for every take)")
      ->capture_default_str();

  // inbetween
  std::string inb_subject, inb_keys, inb_out;
  muybridge::ik::InbetweenOptions inb_opt;
  double inb_tolerance_mm = 1.0;
  auto* inb =
      cli.add_subcommand("inbetween",
                         "In-between poses by IK along keyframed end-effector paths (natural "
                         "cubic splines through the keys, minimal joint motion) -> "
                         "DIR/motion.csv, clip.glb, effectors.csv, inbetween.json.");
  inb->add_option("SUBJECT", inb_subject, "subject.json (or a take/results folder holding one)")
      ->required();
  inb->add_option("KEYS", inb_keys, "keyframe file (JSON, muybridge.keys/1; docs/FORMATS.md)")
      ->required();
  inb->add_option("--out", inb_out, "output folder")->required();
  inb->add_option(
         "--motion-weight", inb_opt.motion_weight,
         "weight of the minimal-motion term per radian (metres of effector error per radian)")
      ->capture_default_str();
  inb->add_option("--tolerance-mm", inb_tolerance_mm,
                  "an effector within this of its path reaches it")
      ->capture_default_str();

  try {
    cli.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli.exit(e);
  }

  try {
    if (*synth) {
      ParseSize(size, &so.width, &so.height);
      so.bvh = bvh;
      so.offsets = offsets;
      so.subject_error_pct = subject_error;
      so.no_cameras = no_cameras;
      so.contact_sheet = contact_sheet;
      so.calib_frames = muybridge::synth::SynthOptions::kCalibFrames;  // calib/ in every take
      so.out = synth_out;
      std::string err;
      if (!so.IsValid(&err)) throw Error("synth: " + err);
      muybridge::synth::SynthSummary s;
      muybridge::synth::Synthesize(so, &s);
      std::cout << "wrote " << synth_out << ": " << s.cameras << " cameras, " << s.frames
                << " frames, video " << s.video_s << " s, calib " << s.calib_s << " s ("
                << s.calib_ground_cameras << " cameras see >= 4 tags of the board on the ground)\n";
    } else if (*calibrate) {
      const fs::path out =
          calib_out.empty() ? fs::path(calib_take) / "cameras.json" : fs::path(calib_out);
      const auto rec = app::RunCalibrate(calib_take, out, calib_force, DefaultThreads());
      std::cout << rec["brief"].get<std::string>() << "\nwrote " << out.string() << "\n";
    } else if (*track) {
      app::RunTrack(take_dir, out_dir, track_opt);
      std::cout << "wrote " << (fs::path(out_dir) / "tracks2d.csv").string() << "\n";
    } else if (*tri) {
      app::RunTriangulate(dir, tri_opt);
      std::cout << "wrote " << (fs::path(dir) / "markers3d.csv").string() << "\n";
    } else if (*solve) {
      if (smooth != "on" && smooth != "off") throw Error("solve: --smooth must be 'on' or 'off'");
      solve_opt.smooth = smooth == "on";
      app::RunSolve(dir, solve_opt);
      std::cout << "wrote " << (fs::path(dir) / "motion.csv").string() << "\n";
    } else if (*exp) {
      app::RunExport(dir, format);
      std::cout << "exported " << format << " into " << dir << "\n";
    } else if (*ret) {
      ret_opt.target = ret_target;
      ret_opt.map = ret_map;
      ret_opt.plant = !ret_no_plant;
      ret_opt.source_bvh = ret_source;
      const auto figures = app::RunRetarget(dir, ret_opt);
      std::cout << "wrote " << (fs::path(dir) / "retarget").string() << ": foot_skate_mm "
                << figures["foot_skate_mm"] << ", joint_limit_violations "
                << figures["joint_limit_violations"] << ", map "
                << figures["map"].get<std::string>() << "\n";
    } else if (*rep) {
      const auto r = app::RunReport(dir, truth);
      PrintHeadline(r);
    } else if (*proc) {
      std::vector<fs::path> paths(takes.begin(), takes.end());
      proc_opt.out = proc_out;
      // --subject FILE is read here first, so that a bad file stops before any take is run.
      if (app::IsSubjectFile(proc_opt.subject)) {
        app::ReadSubjectFile(proc_opt.subject);
      }
      const int failed = app::RunProcess(paths, proc_opt);
      std::cout << "summary: " << (fs::path(proc_out) / "summary.csv").string() << "\n";
      if (failed) {
        std::cerr << "muybridge: " << failed << " take(s) failed; see "
                  << (fs::path(proc_out) / "summary.csv").string() << "\n";
        return 1;
      }
    } else if (*inb) {
      inb_opt.reach_tolerance_m = inb_tolerance_mm / 1000;
      const auto r = app::RunInbetween(inb_subject, inb_keys, inb_out, inb_opt);
      std::cout << "wrote " << inb_out << ": " << r["frames"] << " frames at " << r["fps"]
                << " fps (motion.csv, clip.glb, effectors.csv, inbetween.json), "
                << r["ms_per_frame"].get<double>() << " ms/frame\n";
      for (const auto& e : r["effectors"]) {
        const std::string name = e["joint"].get<std::string>();
        std::cout << "effector " << e["index"] << " (" << name << "): max error "
                  << e["max_error_mm"].get<double>() << " mm, "
                  << (e["unreachable"].empty() ? "on its path in every frame"
                                               : "off its path in places")
                  << "\n";
        for (const auto& u : e["unreachable"])
          std::cout << "warning: effector " << e["index"] << " (" << name
                    << ") cannot reach its path at frames " << u["first_frame"] << "-"
                    << u["last_frame"] << " (" << u["first_time_s"].get<double>() << "-"
                    << u["last_time_s"].get<double>() << " s): up to "
                    << u["max_error_mm"].get<double>() << " mm away\n";
      }
    } else if (*demo) {
      const auto t0 = std::chrono::steady_clock::now();
      const fs::path root = demo_out;
      std::error_code ec;
      // A previous demo's take is replaced; anything else in the way is refused.
      if (fs::exists(root / "take", ec)) {
        if (!fs::exists(root / "take" / "take.json", ec))
          throw Error(root / "take", "exists and is not a take; choose another --out");
        fs::remove_all(root / "take", ec);
      }
      muybridge::synth::SynthOptions d;
      // The horse galloping in place (as on a treadmill) in a ring of 8 cameras, half a second:
      // a whole stride, its suspension phase included.
      d.scene = "horse-gallop";
      d.rig = "ring";
      d.cameras = 8;
      d.frames = 30;
      d.width = 1280;
      d.height = 720;
      d.preset = "realistic";
      d.out = root / "take";
      std::string err;
      if (!d.IsValid(&err)) throw Error("demo: " + err);
      std::cout << "demo: rendering the horse-gallop take (ring of 8 cameras, 30 frames, 1280x720, "
                   "realistic) into "
                << d.out.string() << "\n";
      muybridge::synth::SynthSummary s;
      muybridge::synth::Synthesize(d, &s);
      app::ProcessOptions p;
      p.out = root / "out";
      const int failed = app::RunProcess({d.out}, p);
      if (failed)
        throw Error("demo: processing the take failed; see " + (p.out / "summary.csv").string());
      const auto report = muybridge::ReadJsonFile(p.out / "take" / "report.json");
      PrintHeadline(report);
      std::cout << "report: " << (p.out / "take" / "report.html").string()
                << "\nclip: " << (p.out / "take" / "clip.glb").string() << "\ndemo took "
                << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()
                << " s\n";
    }
  } catch (const std::exception& e) {
    std::string msg = e.what();
    for (char& c : msg)
      if (c == '\n') c = ' ';
    std::cerr << "muybridge: " << msg << "\n";
    return 1;
  }
  return 0;
}
