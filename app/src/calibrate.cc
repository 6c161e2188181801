// `muybridge calibrate`: the AprilTag board in calib/<cam>.mp4 -> cameras.json.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <tuple>
#include <iostream>
#include <mutex>
#include <thread>

#include "muybridge/capture/board.h"
#include "muybridge/capture/calibration.h"
#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/tracking/apriltag.h"
#include "pipeline.h"

namespace muybridge::app {
namespace fs = std::filesystem;
using nlohmann::json;

json RunCalibrate(const fs::path& take_dir, const fs::path& out, bool force, int threads) {
  const auto t0 = std::chrono::steady_clock::now();
  const TakeInfo take = ReadTakeInfo(take_dir);
  std::error_code ec;
  if (fs::exists(out, ec) && !force)
    throw Error(out, "exists; calibrate will not overwrite it without --force");
  const fs::path calib = take.dir / "calib";
  if (!fs::is_directory(calib, ec)) throw Error(calib, "calibration folder not found");
  const BoardSpec board = ReadBoard(calib / "board.json");

  // Open every video first so that a missing or broken one stops us before any work.
  std::vector<std::unique_ptr<FrameSource>> sources;
  for (const auto& cam : take.cameras) sources.push_back(std::make_unique<FrameSource>(calib, cam));

  std::vector<BoardObservation> observations;
  std::vector<cv::Size> sizes(take.cameras.size());
  std::mutex mutex;
  std::exception_ptr failure;
  std::atomic<size_t> next{0};
  auto work = [&]() {
    try {
      tracking::DetectorOptions dopt;
      dopt.family = board.family;
      dopt.linearize_srgb = true;
      tracking::AprilTagDetector detector(dopt);
      for (size_t c = next++; c < sources.size(); c = next++) {
        std::vector<BoardObservation> local;
        cv::Mat grey;
        while (sources[c]->Next(&grey)) {
          const int frame = sources[c]->next_index() - 1;
          sizes[c] = grey.size();
          for (const auto& d : detector.Detect(grey)) {
            if (!board.Contains(d.id)) continue;
            BoardObservation o;
            o.camera = static_cast<int>(c);
            o.frame = frame;
            o.tag = d.id;
            for (int k = 0; k < 4; ++k) o.corners[k] = Eigen::Vector2d(d.corners[k].x, d.corners[k].y);
            local.push_back(o);
          }
        }
        std::lock_guard<std::mutex> lock(mutex);
        observations.insert(observations.end(), local.begin(), local.end());
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex);
      if (!failure) failure = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  for (int i = 0; i < std::max(1, threads); ++i) pool.emplace_back(work);
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
  const double detect_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Deterministic order whatever the threads did.
  std::sort(observations.begin(), observations.end(), [](const BoardObservation& a, const BoardObservation& b) {
    return std::tie(a.camera, a.frame, a.tag) < std::tie(b.camera, b.frame, b.tag);
  });

  CalibrationOptions copt;
  std::string err;
  if (!copt.IsValid(&err)) throw Error("calibrate: " + err);
  CalibrationSummary summary;
  const Rig rig = Calibrate(observations, take.cameras, sizes, board, copt, &summary);
  WriteRig(out, rig);
  json j = {{"reprojection_rms_px", summary.rms_px},
            {"ground_frames", {summary.ground_first_frame, summary.ground_last_frame}},
            {"root_camera", summary.root_camera},
            {"detect_s", detect_s},
            {"solve_s", summary.seconds},
            {"cameras_json", fs::absolute(out).lexically_normal().string()},
            {"cameras", json::array()}};
  for (const auto& c : summary.cameras)
    j["cameras"].push_back({{"name", c.name},
                            {"rms_px", c.rms_px},
                            {"views_used", c.views_used},
                            {"views_dropped", c.views_dropped}});
  j["brief"] = summary.BriefReport();
  return j;
}

}  // namespace muybridge::app
