// Pipeline stages behind the muybridge subcommands. Each stage reads only its results
// folder DIR (DESIGN.md §3) once `track` has copied the inputs there, writes its outputs
// atomically, and records what it did and how long it took in DIR/stages/<stage>.json.
#pragma once

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace muybridge::app {

struct TrackStageOptions {
  int threads = 2;
  double quad_decimate = 1.0;
  // The video's transfer curve: "srgb" (sRGB-encoded video, the default: quads are found on
  // the frame as encoded and every detection's edges re-fitted in linear light, so that
  // corners sit where they truly are and no tag is lost) or "linear" (frames used as they
  // are, for footage stored linear).
  std::string transfer = "srgb";
  // false: temporal tracking (predicted crops, optical flow through short failures,
  // geometry checks), the default; true: the foundation's full-frame detection on every
  // frame with the library's corners (`track --full-frame`).
  bool full_frame = false;
  // Temporal tracking: a full-frame detection pass at least every this many frames (tags
  // entering a view are found by these passes).
  int full_frame_every = 4;
  // Temporal tracking with the fast preset (tracking::FastTemporalOptions, full_frame_every
  // then 60 whatever the field above says) and guided detection without chasing
  // (`track --fast`, `process --fast`; README's track paragraph has the figures).
  bool fast = false;
  // Temporal tracking: rounds of multi-view guided detection after the frame offsets
  // (tracking/guided.h: a tag triangulated from the cameras that found it is projected into
  // those that did not and read there by its known code; 0: off). Measured on the horse ring
  // (/tmp/lh: 8 cameras, 30 frames, realistic): detection_rate 0.921 -> 0.952, corner_rmse_px
  // 0.229 -> 0.247, 1.6 s more of 11.6 s; standard line take 0.897 -> 0.923.
  int guided_rounds = 2;
  // Per-camera constant frame offsets searched within -max_offset..max_offset frames of the
  // reference camera (0: cameras taken as in sync). Written to DIR/offsets.json.
  int max_offset = 6;
  bool IsValid(std::string* error) const;
};
// TAKE -> DIR/tracks2d.csv, DIR/offsets.json, DIR/inputs/{take.json, subject.json,
// cameras.json, source.json}. `cameras_json` overrides TAKE/cameras.json when not empty.
// Frame offsets are estimated after tracking and tracks2d.csv is numbered in the reference
// camera's clock (rows that fall outside the take's frames are dropped).
void RunTrack(const std::filesystem::path& take, const std::filesystem::path& dir,
              const TrackStageOptions& options, const std::filesystem::path& cameras_json = {});

// TAKE/calib/ (board.json + <cam>.mp4) -> `out` (a cameras.json). Refuses to overwrite
// `out` unless `force`. Returns the calibration record (per-camera RMS, views used).
nlohmann::json RunCalibrate(const std::filesystem::path& take, const std::filesystem::path& out,
                            bool force, int threads);

struct TriangulateStageOptions {
  int max_gap_frames = 10;  // gaps up to this long are filled (filled = 1); 0: none
  bool IsValid(std::string* error) const;
};
// DIR/tracks2d.csv -> DIR/markers3d.csv, DIR/markers.trc, DIR/single_view2d.csv (the views
// that only one camera saw, tracks2d.csv's columns), DIR/gaps.csv (the gaps left unfilled).
void RunTriangulate(const std::filesystem::path& dir,
                    const TriangulateStageOptions& options = TriangulateStageOptions{});

struct SolveStageOptions {
  std::string solver = "ceres";  // ceres | gradient-descent
  // markers: fit to the triangulated markers; 2d: fit to the 2D tag corners through the camera
  // models (ik/fit2d.h; a tag seen by one camera still counts), 20x slower; hybrid (the
  // default): the triangulated markers plus a ray per corner of the tags one camera saw
  // (single_view2d.csv, ik::AddRays), the rays added once the markers have placed the pose.
  // hybrid against markers: standard line take 0.155 vs 0.187 deg; demo take 0.135 deg, with
  // 30 % of the detections dropped 0.149 deg (1.10x) against markers' 0.152 -> 0.516 (3.4x).
  std::string fit = "hybrid";
  // calibrate: estimate the subject's segment lengths and marker placements from the take
  // (ik/subject_calibration.h), write it to DIR/subject.json, then solve with it fixed;
  // template: solve with DIR/inputs/subject.json as it is (the default of `solve`; `process`
  // calibrates by default, ProcessOptions::subject); any other value: the path of a
  // subject.json (e.g. RESULTS/subject.json of a range-of-motion take solved with calibrate)
  // with the template's joints and tags (ReadMatchingSubject), used as it is and written to
  // DIR/subject.json; stages/solve.json records its absolute path as `subject`.
  std::string subject = "template";
  // With a subject.json: the name of the range-of-motion trial it was calibrated from, when
  // `process` paired the take with one (stages/solve.json `subject_trial`; report.json
  // ik.subject_trial).
  std::string subject_trial;
  // on: the per-frame solve, then the sliding-window smoothing (ik/smoothing.h). Off by
  // default: on the horse take the per-frame solve was the more accurate (smoothing.h).
  bool smooth = false;
  bool IsValid(std::string* error) const;
};
// DIR/markers3d.csv (and DIR/tracks2d.csv for --fit 2d) -> DIR/motion.csv, motion.mot,
// joints3d.csv, ik_residuals.csv, and DIR/subject.json (the subject solved with).
void RunSolve(const std::filesystem::path& dir, const SolveStageOptions& options);

// Model-guided detection, after `solve`: every tag's corners placed by the solved motion
// (DIR/motion.csv, the subject solved with) are projected into every camera and looked for
// in the views tracks2d.csv still misses (tracking::DetectAtPredictedViews, where the tag
// faces the camera and lies in the image). The views found are added to DIR/tracks2d.csv
// as `detected`; then, when any was, DIR is triangulated and solved again as the last solve
// was (stages/solve.json's solver, fit, subject, smooth). Recorded in
// stages/model_guided.json. Returns the number of views found.
long RunModelGuided(const std::filesystem::path& dir, int threads);

// The subject the motion was solved with: DIR/subject.json when `solve` wrote one, else
// DIR/inputs/subject.json.
std::filesystem::path SolvedSubjectPath(const std::filesystem::path& dir);

// DIR/motion.csv -> DIR/clip.glb (or .gltf, .bvh)
void RunExport(const std::filesystem::path& dir, const std::string& format);

// DIR -> DIR/report.json, DIR/report.html. `truth` empty: the recorded take's truth/.
nlohmann::json RunReport(const std::filesystem::path& dir, const std::filesystem::path& truth);

struct ProcessOptions {
  std::filesystem::path out = "out";
  int jobs = 1;
  bool quiet = false;
  // When not empty, each take's motion is retargeted onto this character (`retarget`).
  std::filesystem::path target;
  std::filesystem::path map;
  // auto (the default): a take that take.json calls a subject-calibration trial (`"trial":
  // "range-of-motion"`) is calibrated from itself, and runs before the other takes; a take
  // whose take.json `subject_id` is a trial's (in this run, or already in `out`) is solved
  // with that trial's subject as it is (a walk does not move its trunk, neck and arms enough
  // to place their joints: the human walk's worst length is 4.75 % calibrated from itself,
  // 0.32 % from its trial); any other take is calibrated from itself.
  // calibrate: solve --subject calibrate, the subject's lengths and marker placements
  // estimated from the take; template: solve with the take's subject.json, and
  // calibrate only when it fits fewer than 90 % of the frames. Where the template is exact
  // calibration costs 0.01-0.08° (demo 0.135 -> 0.149°, standard take 0.155 -> 0.177°,
  // human-walk ring 0.188 -> 0.270°); a subject 10 % off is unsolvable without it. Any other
  // value: a subject.json solved with as it is (SolveStageOptions::subject), no calibration.
  std::string subject = "auto";
  bool fast_tracking = false;  // track with TrackStageOptions::fast (`process --fast`)
};
// Every stage for each take; DIR/summary.csv and DIR/summary.html. Returns the number of
// takes that failed. `inputs` are take folders or folders holding take folders.
int RunProcess(const std::vector<std::filesystem::path>& inputs, const ProcessOptions& options);

// The takes named by `inputs` (a folder with take.json, or its subfolders that have one).
std::vector<std::filesystem::path> FindTakes(const std::vector<std::filesystem::path>& inputs);

// Who a take films, from the optional keys of `take_dir`/take.json (a take, or a results
// folder's inputs/): `subject_id` (takes of one person share it; synth writes
// "<template>-seed<S>-error<P>") and `trial` ("range-of-motion": a trial to calibrate that
// person's subject from). Empty/false when absent or when take.json cannot be read.
struct TakeSubject {
  std::string id;
  bool calibration_trial = false;
};
TakeSubject ReadTakeSubject(const std::filesystem::path& take_dir);

// Stage records.
void WriteStageRecord(const std::filesystem::path& dir, const std::string& stage,
                      const nlohmann::json& record);
nlohmann::json ReadStageRecord(const std::filesystem::path& dir, const std::string& stage);

// The headline figures of a report, in the order summary.csv lists them.
std::vector<std::pair<std::string, nlohmann::json>> HeadlineFigures(const nlohmann::json& report);

}  // namespace muybridge::app
