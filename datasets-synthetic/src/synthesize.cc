// The take folder writer: renders every camera's frames in parallel and writes the truth.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <exception>
#include <functional>
#include <limits>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>
#include <thread>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/motion.h"
#include "muybridge/synth/synth.h"
#include "muybridge/tracking/tracks.h"
#include "random.h"
#include "scene_building.h"

namespace muybridge::synth {
namespace fs = std::filesystem;

namespace {

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

// H.264 in an MP4 through OpenCV's FFmpeg writer. 'avc1' is the MP4 tag for H.264 that
// FFmpeg accepts as is (it maps 'H264'/'X264' to it too, with a warning).
const int kH264Fourcc = cv::VideoWriter::fourcc('a', 'v', 'c', '1');

fs::path FramePath(const fs::path& video_dir, const std::string& cam, int frame) {
  char name[32];
  std::snprintf(name, sizeof(name), "%06d.png", frame);
  return video_dir / cam / name;
}

// Frames of one camera arrive from worker threads in any order; they are encoded in order.
struct OrderedVideo {
  std::mutex mutex;
  cv::VideoWriter writer;
  fs::path path;
  int next = 0;
  std::map<int, cv::Mat> pending;
};

// truth/contacts.csv: frame,foot,contact — a foot is down while the lowest corner of its
// body is within the scene's contact height of the ground.
std::string ContactsCsv(const Scene& scene, const ik::Motion& motion) {
  const ik::Skeleton& s = scene.subject;
  std::vector<int> feet;
  for (const auto& name : scene.feet) {
    const int j = s.Find(name);
    if (j < 0 || s.joints[j].body.empty())
      throw Error("scene '" + s.name + "': foot '" + name + "' is not a segment with a body");
    feet.push_back(j);
  }
  std::ostringstream out;
  out << "frame,foot,contact\n";
  for (size_t i = 0; i < motion.frames.size(); ++i) {
    const auto world = ik::ComputeWorldFrames(s, motion.poses[i]);
    for (int j : feet) {
      const double lowest = LowestBoxCorner(s.joints[j].body, world[j]);
      out << motion.frames[i] << ',' << s.joints[j].name << ','
          << (lowest <= scene.contact_height_m ? 1 : 0) << '\n';
    }
  }
  return out.str();
}

// What RenderSequence renders.
struct Sequence {
  const ik::Skeleton* skeleton = nullptr;
  // The pose at a truth frame, fractional frames included (for the exposure's instants).
  std::function<Eigen::VectorXd(double frame)> pose_at_frame;
  int frames = 0;
  std::vector<int> offsets;  // per camera (empty: none): video frame i shows truth i + offset
  RenderOptions render;
  unsigned noise_seed = 0;
};

// Renders `seq` in every camera of `rig` into `dir` (an H.264 mp4 per camera when `video`,
// else a PNG sequence per camera), in parallel over (camera, frame). Fills
// (*views)[truth frame][camera] with the tags' truth (left empty for a truth frame that the
// camera's video does not show) and keeps camera 0's encoded video frames listed in `keep`.
// Returns the wall clock in seconds; *cpu_s gets the process's CPU time over it (all threads,
// so it says what the wall clock would be on an idle machine: about cpu_s / threads).
double RenderSequence(const Sequence& seq, const Rig& rig, const fs::path& dir, bool video,
                      const SynthOptions& options,
                      std::vector<std::vector<std::vector<TagView>>>* views,
                      std::map<int, cv::Mat>* keep, double* cpu_s) {
  const int nc = static_cast<int>(rig.cameras.size());
  const int nf = seq.frames;
  fs::create_directories(dir);
  std::vector<std::unique_ptr<OrderedVideo>> videos(nc);
  for (int c = 0; c < nc; ++c) {
    videos[c] = std::make_unique<OrderedVideo>();
    if (video) {
      // Opened here, on the calling thread (opened on worker threads, the encoder's output
      // depended on the thread: a test saw decoded frames differ), and closed after the
      // camera's last frame, so that finished encoders free their buffers (~200 MB at 720p).
      videos[c]->path = dir / (rig.cameras[c].name + ".mp4");
      videos[c]->writer.open(videos[c]->path.string(), cv::CAP_FFMPEG, kH264Fourcc, options.fps,
                             cv::Size(options.width, options.height), false);
      if (!videos[c]->writer.isOpened())
        throw Error(videos[c]->path,
                    "cannot open an H.264 writer (OpenCV FFmpeg backend, fourcc avc1)");
    } else {
      fs::create_directories(dir / rig.cameras[c].name);
    }
  }
  views->assign(nf, std::vector<std::vector<TagView>>(nc));
  std::mutex keep_mutex;
  std::vector<CameraResponse> responses;
  for (int c = 0; c < nc; ++c) responses.push_back(PresetResponse(options.preset, options.seed, c));
  // Motion blur (realistic): one instant per supersample position across the shutter.
  const bool blur = options.preset == "realistic" && options.exposure_s > 0;
  const int instants = seq.render.supersample * seq.render.supersample;
  const double shutter_frames = options.exposure_s * options.fps;

  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t cpu0 = std::clock();
  std::atomic<long> next_job{0};
  std::atomic<bool> failed{false};
  std::exception_ptr first_error;
  std::mutex error_mutex;
  // A job is a run of consecutive frames of one camera, so that a thread renders each
  // camera's background and lens maps once per run and feeds its encoder in order without
  // waiting on another thread; a camera is split into as many runs as needed to keep every
  // thread busy when there are fewer cameras than threads.
  const int runs = std::max(1, (options.threads + nc - 1) / nc);
  const int run_frames = (nf + runs - 1) / runs;
  const long jobs = static_cast<long>(nc) * runs;
  auto worker = [&]() {
    try {
      Renderer renderer(*seq.skeleton, seq.render);
      const std::vector<int> png_params = {cv::IMWRITE_PNG_COMPRESSION, 3};
      std::vector<Eigen::VectorXd> exposure;
      for (long job = next_job++; job < jobs && !failed; job = next_job++) {
        const int c = static_cast<int>(job / runs), run = static_cast<int>(job % runs);
        for (int i = run * run_frames; i < std::min(nf, (run + 1) * run_frames) && !failed; ++i) {
          const int f = i + (seq.offsets.empty() ? 0 : seq.offsets[c]);  // truth frame shown
          exposure.clear();
          if (blur)
            for (int k = 0; k < instants; ++k)
              exposure.push_back(
                  seq.pose_at_frame(f + shutter_frames * ((k + 0.5) / instants - 0.5)));
          View view = renderer.Render(seq.pose_at_frame(f), rig.cameras[c], exposure);
          if (f >= 0 && f < nf) (*views)[f][c] = std::move(view.tags);
          cv::Mat img = FinishFrame(view.linear, responses[c], seq.noise_seed, c, i);
          if (c == 0 && keep && keep->count(i)) {
            std::lock_guard<std::mutex> lock(keep_mutex);
            (*keep)[i] = img.clone();
          }
          if (!video) {
            const fs::path p = FramePath(dir, rig.cameras[c].name, i);
            if (!cv::imwrite(p.string(), img, png_params)) throw Error(p, "cannot write image");
            continue;
          }
          OrderedVideo& v = *videos[c];
          std::lock_guard<std::mutex> lock(v.mutex);
          v.pending.emplace(i, std::move(img));
          for (auto it = v.pending.find(v.next); it != v.pending.end();
               it = v.pending.find(v.next)) {
            v.writer.write(it->second);
            v.pending.erase(it);
            ++v.next;
          }
          if (v.next == nf) v.writer.release();
        }
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!first_error) first_error = std::current_exception();
      failed = true;
    }
  };
  std::vector<std::thread> pool;
  const int nthreads = static_cast<int>(std::min<long>(options.threads, jobs));
  for (int i = 0; i < nthreads; ++i) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  if (first_error) std::rethrow_exception(first_error);
  for (auto& v : videos) {
    if (!video) continue;
    v->writer.release();
    if (v->next != nf) throw Error(v->path, "not every frame was encoded");
    if (!fs::exists(v->path) || fs::file_size(v->path) == 0)
      throw Error(v->path, "the video writer produced no file");
  }
  if (cpu_s) *cpu_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// tracks2d.csv rows (frame,camera,tag,corner,u,v,visible) of rendered views.
std::string TracksCsv(const std::vector<std::vector<std::vector<TagView>>>& views, const Rig& rig) {
  std::ostringstream tracks;
  tracks << "frame,camera,tag,corner,u,v,visible\n";
  for (size_t f = 0; f < views.size(); ++f) {
    for (size_t c = 0; c < views[f].size(); ++c) {
      for (const TagView& tv : views[f][c]) {  // empty: a frame the video does not show
        for (int k : {0, 1, 2, 3, -1}) {
          const Eigen::Vector2d& px = tv.px[k < 0 ? 4 : k];
          tracks << f << ',' << rig.cameras[c].name << ',' << tv.tag << ',' << k << ','
                 << FormatDouble(px.x(), 10) << ',' << FormatDouble(px.y(), 10) << ','
                 << (tv.visible ? 1 : 0) << '\n';
        }
      }
    }
  }
  return tracks.str();
}

}  // namespace

bool SynthOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  const auto scenes = AvailableScenes();
  if (std::find(scenes.begin(), scenes.end(), scene) == scenes.end()) {
    if (scene == "human-walk" || scene == "human-run" || scene == "horse-gallop")
      return fail("scene '" + scene + "' is not implemented yet; available: " + Join(scenes));
    return fail("unknown scene '" + scene + "'; available: " + Join(scenes));
  }
  if (rig != "ring" && rig != "muybridge-line")
    return fail("unknown rig '" + rig + "'; available: ring, muybridge-line");
  if (rig == "muybridge-line" && cameras < 4)
    return fail("rig 'muybridge-line' needs at least 4 cameras (2 per line)");
  if (calib_frames != 0 && (calib_frames < kCalibGroundFrames + 16 || calib_frames > 100000))
    return fail("calib_frames must be 0 or at least " + std::to_string(kCalibGroundFrames + 16));
  if (no_cameras && calib_frames == 0)
    return fail("no_cameras needs a calibration sequence (calib_frames)");
  if (preset != "clean" && preset != "realistic")
    return fail("unknown preset '" + preset + "'; available: clean, realistic");
  if (cameras < 1 || cameras > 100) return fail("cameras must be 1-100");
  if (frames < 1) return fail("frames must be at least 1");
  if (!(fps > 0) || fps > 10000) return fail("fps must be positive");
  if (width < 16 || height < 16 || width > 8192 || height > 8192)
    return fail("size must be between 16x16 and 8192x8192");
  if (preset == "realistic" && (width % 2 || height % 2))
    return fail("size must be even for H.264 video (preset realistic)");
  if (threads < 1 || threads > 256) return fail("threads must be 1-256");
  if (offsets < 0 || offsets > 1000) return fail("offsets must be 0-1000 frames");
  if (!(subject_error_pct >= 0 && subject_error_pct < 100))
    return fail("subject_error_pct must be in [0, 100)");
  if (!(exposure_s >= 0 && exposure_s * fps <= 1)) return fail("exposure_s must be 0-1/fps");
  if (supersample < 1 || supersample > 8) return fail("supersample must be 1-8");
  if (out.empty()) return fail("no output folder (--out)");
  return true;
}

void Synthesize(const SynthOptions& options, SynthSummary* summary) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("synth: " + why);
  fs::path out = options.out;
  if (!out.has_filename()) out = out.parent_path();  // "take/" -> "take"
  std::error_code ec;
  if (fs::exists(out, ec)) {
    if (!fs::is_directory(out, ec)) throw Error(out, "exists and is not a folder");
    if (!fs::is_empty(out, ec)) throw Error(out, "exists and is not empty; choose a new --out");
  }
  const fs::path parent = out.has_parent_path() ? out.parent_path() : fs::path(".");
  fs::create_directories(parent, ec);
  if (ec) throw Error(parent, "cannot create folder: " + ec.message());
  const fs::path tmp =
      parent / ("." + out.filename().string() + ".tmp-" + std::to_string(::getpid()));
  fs::remove_all(tmp, ec);

  try {
    // The subject travels along the line rig's track; it moves in place in the ring.
    SceneOptions scene_options;
    scene_options.travel = options.rig == "muybridge-line";
    scene_options.bvh = options.bvh;
    Scene scene = MakeScene(options.scene, scene_options);
    // The template handed to the pipeline (TAKE/subject.json) and the true subject, which
    // is rendered and described by truth/.
    const ik::Skeleton template_subject = scene.subject;
    if (options.subject_error_pct > 0) {
      scene.subject = PerturbSubject(template_subject, options.subject_error_pct, options.seed);
      scene.pose_at =
          AdaptMotionToSubject(template_subject, scene.subject, scene.feet, scene.pose_at);
    }
    const ik::Skeleton& subject = scene.subject;
    const Rig rig = MakeRig(options.rig, options.cameras, options.width, options.height, scene,
                            options.seed, options.frames / options.fps, options.preset);
    const int nc = static_cast<int>(rig.cameras.size());
    const int nf = options.frames;
    const bool video = options.preset == "realistic";
    // Frame offsets of video/ (truth/offsets.json).
    std::vector<int> offsets(nc, 0);
    if (options.offsets > 0) {
      for (int c = 0; c < nc; ++c) {
        SplitMix64 rng(options.seed, static_cast<uint64_t>(c), 0, 0x4F4646ull /* "OFF" */);
        offsets[c] =
            std::min(options.offsets,
                     static_cast<int>(std::floor(rng.Uniform() * (2 * options.offsets + 1))) -
                         options.offsets);
      }
    }
    RenderOptions render;
    render.supersample = options.supersample;
    render.backdrop = MakeBackdrop(options.rig, rig);

    ik::Motion motion;
    motion.fps = options.fps;
    for (int f = 0; f < nf; ++f) {
      motion.frames.push_back(f);
      motion.poses.push_back(scene.pose_at(f / options.fps));
    }

    // take.json, subject.json, cameras.json.
    TakeInfo info;
    info.fps = options.fps;
    for (const auto& c : rig.cameras) info.cameras.push_back(c.name);
    info.tag_family = subject.tag_family;
    info.subject_file = "subject.json";
    info.raw = {{"generator", "muybridge synth"},
                {"scene", options.scene},
                {"rig", options.rig},
                {"preset", options.preset},
                {"seed", options.seed},
                {"frames", nf},
                {"width", options.width},
                {"height", options.height},
                {"supersample", options.supersample},
                {"video_format", video ? "mp4 (H.264)" : "png sequence"},
                {"calib_frames", options.calib_frames},
                {"cameras_json", !options.no_cameras},
                {"offsets_max", options.offsets},
                {"subject_error_pct", options.subject_error_pct},
                {"exposure_s", video ? options.exposure_s : 0.0}};
    if (!options.bvh.empty()) info.raw["bvh"] = options.bvh.string();
    // Who is filmed: takes of one template, seed and subject error film the same subject
    // (human-rom's is human-walk's), and `process` pairs them with their range-of-motion trial.
    std::string subject_id = template_subject.name;
    if (options.subject_error_pct > 0) {
      std::ostringstream id;
      id << subject_id << "-seed" << options.seed << "-error" << options.subject_error_pct;
      subject_id = id.str();
    }
    info.raw["subject_id"] = subject_id;
    if (options.scene == "human-rom") info.raw["trial"] = "range-of-motion";
    WriteTakeInfo(tmp / "take.json", info);
    ik::WriteSubject(tmp / "subject.json", template_subject);
    if (!options.no_cameras) WriteRig(tmp / "cameras.json", rig);

    // video/ and the per-view truth; camera 0's frames for the contact sheet.
    std::map<int, cv::Mat> sheet_frames;
    for (int f : ContactSheetFrames(nf)) sheet_frames[f] = cv::Mat();
    std::vector<std::vector<std::vector<TagView>>> views;
    Sequence seq;
    seq.skeleton = &subject;
    seq.pose_at_frame = [&scene, &options](double f) { return scene.pose_at(f / options.fps); };
    seq.frames = nf;
    seq.offsets = offsets;
    seq.render = render;
    seq.noise_seed = options.seed;
    double video_cpu_s = 0, calib_cpu_s = 0;
    const double video_s =
        RenderSequence(seq, rig, tmp / "video", video, options, &views,
                       options.contact_sheet.empty() ? nullptr : &sheet_frames, &video_cpu_s);

    // calib/: the board alone, in sync across cameras.
    double calib_s = 0;
    int ground_cameras = 0;
    if (options.calib_frames > 0) {
      const BoardSpec board = SynthBoardSpec(rig);
      for (const auto& m : subject.markers)
        if (board.Contains(m.tag_id))
          throw Error("synth: subject tag " + std::to_string(m.tag_id) +
                      " is also on the calibration board");
      const ik::Skeleton board_skeleton = BoardSkeleton(board);
      WriteBoard(tmp / "calib" / "board.json", board);
      ik::Motion board_motion;
      board_motion.fps = options.fps;
      board_motion.poses = BoardPath(scene, rig, board, options.calib_frames);
      for (int f = 0; f < options.calib_frames; ++f) board_motion.frames.push_back(f);
      std::vector<std::vector<std::vector<TagView>>> calib_views;
      Sequence board_seq;
      board_seq.skeleton = &board_skeleton;
      // Between frames (the exposure's instants) the board's DOFs are interpolated linearly,
      // except across a cut between two shots of the sequence (BoardPath: a step over 5 cm or
      // 3° in a DOF), where each frame holds its own pose, as a still board would show.
      board_seq.pose_at_frame = [&board_motion](double f) {
        const auto& p = board_motion.poses;
        const double x = std::clamp(f, 0.0, static_cast<double>(p.size() - 1));
        const size_t a = std::min(static_cast<size_t>(x), p.size() - 1);
        const size_t b = std::min(a + 1, p.size() - 1);
        const double w = x - static_cast<double>(a);
        const Eigen::VectorXd step = (p[b] - p[a]).cwiseAbs();
        if (step.head<3>().maxCoeff() > 0.05 ||
            step.tail(step.size() - 3).maxCoeff() > 3 * M_PI / 180)
          return Eigen::VectorXd(w < 0.5 ? p[a] : p[b]);
        return Eigen::VectorXd((1 - w) * p[a] + w * p[b]);
      };
      board_seq.frames = options.calib_frames;
      board_seq.render = render;
      board_seq.render.segment_albedo = {kBoardAlbedo};
      // The board is filmed against the plain backdrop (rigs_test renders the expected frame
      // without a wall; Muybridge's wall there is left for later).
      board_seq.render.backdrop = Backdrop{};
      // Another noise seed than video/'s, so that the two never share a noise pattern.
      board_seq.noise_seed = options.seed ^ 0xCA11B0A8u;
      calib_s = RenderSequence(board_seq, rig, tmp / "calib", video, options, &calib_views, nullptr,
                               &calib_cpu_s);
      const int first_ground = options.calib_frames - SynthOptions::kCalibGroundFrames;
      for (int c = 0; c < nc; ++c) {
        int fewest = std::numeric_limits<int>::max();
        for (int f = first_ground; f < options.calib_frames; ++f) {
          int n = 0;
          for (const TagView& tv : calib_views[f][c]) n += tv.visible ? 1 : 0;
          fewest = std::min(fewest, n);
        }
        ground_cameras += fewest >= 4 ? 1 : 0;
      }
      const fs::path truth = tmp / "truth";
      ik::WriteMotionCsv(truth / "calib_motion.csv", board_skeleton, board_motion);
      WriteFileAtomic(truth / "calib_tracks2d.csv", TracksCsv(calib_views, rig));
      const nlohmann::json calib = {{"ground_frames", {first_ground, options.calib_frames - 1}},
                                    {"ground_cameras_seeing_4_tags", ground_cameras}};
      WriteFileAtomic(truth / "calib.json", calib.dump(2) + "\n");
    }

    // truth/
    const fs::path truth = tmp / "truth";
    WriteRig(truth / "cameras.json", rig);
    ik::WriteSubject(truth / "subject.json", subject);
    ik::WriteMotionCsv(truth / "motion.csv", subject, motion);
    ik::WriteJoints3dCsv(truth / "joints3d.csv", subject, motion);

    std::vector<tracking::Marker3d> markers;
    for (int f = 0; f < nf; ++f) {
      const auto world = ik::ComputeWorldFrames(subject, motion.poses[f]);
      const auto corners = ik::MarkerCornersInWorld(subject, world);
      for (size_t m = 0; m < subject.markers.size(); ++m) {
        int ncams = 0;
        for (int c = 0; c < nc; ++c)
          ncams += !views[f][c].empty() && views[f][c][m].visible ? 1 : 0;
        for (int k = 0; k < 4; ++k) {
          tracking::Marker3d mk;
          mk.frame = f;
          mk.tag = subject.markers[m].tag_id;
          mk.corner = k;
          mk.x = corners[m][k];
          mk.ncams = ncams;
          markers.push_back(mk);
        }
      }
    }
    tracking::WriteMarkers3dCsv(truth / "markers3d.csv", markers);
    WriteFileAtomic(truth / "tracks2d.csv", TracksCsv(views, rig));
    WriteFileAtomic(truth / "contacts.csv", ContactsCsv(scene, motion));
    if (options.offsets > 0) {
      nlohmann::json off = nlohmann::json::object();
      for (int c = 0; c < nc; ++c) off[rig.cameras[c].name] = offsets[c];
      WriteFileAtomic(truth / "offsets.json", off.dump(2) + "\n");
    }
    {
      nlohmann::json sensor = nlohmann::json::object();
      for (int c = 0; c < nc; ++c) {
        const CameraResponse r = PresetResponse(options.preset, options.seed, c);
        sensor[rig.cameras[c].name] = {{"gain", r.gain},
                                       {"vignetting", r.vignetting},
                                       {"read_noise", r.read_noise},
                                       {"full_well", r.full_well},
                                       {"exposure_s", video ? options.exposure_s : 0.0}};
      }
      WriteFileAtomic(truth / "sensor.json", sensor.dump(2) + "\n");
    }
    // Wall clock, and the CPU time of all threads (the wall clock on an idle machine is
    // about cpu / threads; on a shared one the wall clock says little).
    const nlohmann::json timing = {{"video_s", video_s},
                                   {"calib_s", calib_s},
                                   {"video_cpu_s", video_cpu_s},
                                   {"calib_cpu_s", calib_cpu_s},
                                   {"threads", options.threads}};
    WriteFileAtomic(truth / "timing.json", timing.dump(2) + "\n");

    if (fs::exists(out, ec)) fs::remove(out, ec);  // an empty folder, checked above
    fs::rename(tmp, out, ec);
    if (ec) throw Error(out, "cannot move the finished take into place: " + ec.message());
    if (!options.contact_sheet.empty()) {
      std::vector<cv::Mat> frames;
      std::vector<int> numbers;
      for (auto& [f, img] : sheet_frames) {
        frames.push_back(img);
        numbers.push_back(f);
      }
      std::vector<uint8_t> png;
      if (!cv::imencode(".png", MakeContactSheet(frames, numbers), png))
        throw Error(options.contact_sheet, "cannot encode the contact sheet");
      WriteFileAtomic(options.contact_sheet, std::string(png.begin(), png.end()));
    }
    if (summary) {
      summary->frames = nf;
      summary->cameras = nc;
      summary->video_s = video_s;
      summary->calib_s = calib_s;
      summary->calib_ground_cameras = ground_cameras;
    }
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

}  // namespace muybridge::synth
