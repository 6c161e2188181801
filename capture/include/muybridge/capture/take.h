// A take folder (DESIGN.md §4): take.json, subject.json, cameras.json, video/, calib/,
// truth/. Reading checks what the pipeline relies on and names the file at fault.
#pragma once

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "muybridge/capture/camera.h"

namespace muybridge {

struct TakeInfo {
  std::filesystem::path dir;      // the take folder
  double fps = 0;                 // frames per second
  std::vector<std::string> cameras;
  std::string tag_family = "tag36h11";
  std::string subject_file = "subject.json";  // relative to dir
  nlohmann::json raw;             // the whole take.json (more keys are welcome)

  std::filesystem::path subject_path() const { return dir / subject_file; }
  std::filesystem::path cameras_path() const { return dir / "cameras.json"; }
  std::filesystem::path truth_dir() const { return dir / "truth"; }
};

// Reads and checks TAKE/take.json.
TakeInfo ReadTakeInfo(const std::filesystem::path& take_dir);
void WriteTakeInfo(const std::filesystem::path& path, const TakeInfo& info);

// Checks that a rig agrees with take.json: same camera names (order may differ).
// Throws Error naming `rig_path` otherwise.
void CheckRigMatchesTake(const Rig& rig, const TakeInfo& take, const std::filesystem::path& rig_path);

// Frames of one camera: a video file (video/<cam>.mp4, .avi, .mkv, .mov) or an image
// sequence (video/<cam>/000000.png ...). Frames come as 8-bit grey images, read in order.
class FrameSource {
 public:
  // Opens the source for `camera` under `video_dir`; throws Error naming the file when it
  // is missing, empty, or not a readable video.
  FrameSource(const std::filesystem::path& video_dir, const std::string& camera);
  ~FrameSource();
  FrameSource(const FrameSource&) = delete;
  FrameSource& operator=(const FrameSource&) = delete;

  const std::filesystem::path& path() const { return path_; }
  // Frame count as the container states it (image sequences: files counted).
  int frame_count() const { return frame_count_; }
  // Reads the next frame as grey. Returns false at the end. Throws Error when a frame
  // cannot be decoded before the stated count was reached (a truncated file).
  bool Next(cv::Mat* grey);
  // Reads frame `index` (not before next_index()) as grey, passing over the frames before it
  // without converting them (a video still decodes them). Returns false when the source ends
  // first; throws as Next.
  bool ReadAt(int index, cv::Mat* grey);
  int next_index() const { return next_; }

 private:
  std::filesystem::path path_;
  bool is_sequence_ = false;
  std::vector<std::filesystem::path> images_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int frame_count_ = 0;
  int next_ = 0;
};

// The path FrameSource would open for a camera, or empty when there is none.
std::filesystem::path FindFrameSource(const std::filesystem::path& video_dir,
                                      const std::string& camera);

}  // namespace muybridge
