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
  // The video's transfer curve: "srgb" (undo the sRGB curve before detection: corners sit
  // where they truly are, 0.19 against 0.25 px RMS on the realistic leg take) or "linear"
  // (frames used as they are). The default is "linear" for now because the 8-bit
  // linearized frames lose small shaded tags (detection 0.92 against 0.97 on that take);
  // issue 4 makes linearization lossless and then the default.
  std::string transfer = "linear";
};
// TAKE -> DIR/tracks2d.csv, DIR/inputs/{take.json, subject.json, cameras.json, source.json}.
// `cameras_json` overrides TAKE/cameras.json when not empty.
void RunTrack(const std::filesystem::path& take, const std::filesystem::path& dir,
              const TrackStageOptions& options, const std::filesystem::path& cameras_json = {});

// TAKE/calib/ (board.json + <cam>.mp4) -> `out` (a cameras.json). Refuses to overwrite
// `out` unless `force`. Returns the calibration record (per-camera RMS, views used).
nlohmann::json RunCalibrate(const std::filesystem::path& take, const std::filesystem::path& out,
                            bool force, int threads);

// DIR/tracks2d.csv -> DIR/markers3d.csv, DIR/markers.trc
void RunTriangulate(const std::filesystem::path& dir);

struct SolveStageOptions {
  std::string solver = "ceres";  // ceres | gradient-descent
  std::string fit = "markers";   // markers (2d: a later issue)
  bool smooth = false;           // (on: a later issue)
  bool IsValid(std::string* error) const;
};
// DIR/markers3d.csv -> DIR/motion.csv, motion.mot, joints3d.csv, ik_residuals.csv
void RunSolve(const std::filesystem::path& dir, const SolveStageOptions& options);

// DIR/motion.csv -> DIR/clip.glb (or .gltf, .bvh)
void RunExport(const std::filesystem::path& dir, const std::string& format);

// DIR -> DIR/report.json, DIR/report.html. `truth` empty: the recorded take's truth/.
nlohmann::json RunReport(const std::filesystem::path& dir, const std::filesystem::path& truth);

struct ProcessOptions {
  std::filesystem::path out = "out";
  int jobs = 1;
  bool quiet = false;
};
// Every stage for each take; DIR/summary.csv and DIR/summary.html. Returns the number of
// takes that failed. `inputs` are take folders or folders holding take folders.
int RunProcess(const std::vector<std::filesystem::path>& inputs, const ProcessOptions& options);

// The takes named by `inputs` (a folder with take.json, or its subfolders that have one).
std::vector<std::filesystem::path> FindTakes(const std::vector<std::filesystem::path>& inputs);

// Stage records.
void WriteStageRecord(const std::filesystem::path& dir, const std::string& stage,
                      const nlohmann::json& record);
nlohmann::json ReadStageRecord(const std::filesystem::path& dir, const std::string& stage);

// The headline figures of a report, in the order summary.csv lists them.
std::vector<std::pair<std::string, nlohmann::json>> HeadlineFigures(const nlohmann::json& report);

}  // namespace muybridge::app
