#include "muybridge/capture/take.h"

#include <algorithm>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <set>

#include "muybridge/capture/io.h"

namespace muybridge {
namespace fs = std::filesystem;

TakeInfo ReadTakeInfo(const fs::path& take_dir) {
  std::error_code ec;
  if (!fs::is_directory(take_dir, ec)) throw Error(take_dir, "take folder not found");
  const fs::path path = take_dir / "take.json";
  TakeInfo info;
  info.dir = take_dir;
  info.raw = ReadJsonFile(path);
  if (!info.raw.is_object()) throw Error(path, "expected a JSON object");
  info.fps = JsonGet<double>(info.raw, "fps", path);
  if (!(info.fps > 0)) throw Error(path, "'fps' must be positive");
  info.cameras = JsonGet<std::vector<std::string>>(info.raw, "cameras", path);
  if (info.cameras.empty()) throw Error(path, "'cameras' is empty");
  std::set<std::string> seen;
  for (const auto& c : info.cameras) {
    if (c.empty() || c.find('/') != std::string::npos) throw Error(path, "bad camera name '" + c + "'");
    if (!seen.insert(c).second) throw Error(path, "camera '" + c + "' appears twice");
  }
  if (info.raw.contains("tag_family")) info.tag_family = JsonGet<std::string>(info.raw, "tag_family", path);
  if (info.raw.contains("subject")) info.subject_file = JsonGet<std::string>(info.raw, "subject", path);
  return info;
}

void WriteTakeInfo(const fs::path& path, const TakeInfo& info) {
  nlohmann::json j = info.raw.is_object() ? info.raw : nlohmann::json::object();
  j["fps"] = info.fps;
  j["cameras"] = info.cameras;
  j["tag_family"] = info.tag_family;
  j["subject"] = info.subject_file;
  WriteFileAtomic(path, j.dump(2) + "\n");
}

void CheckRigMatchesTake(const Rig& rig, const TakeInfo& take, const fs::path& rig_path) {
  if (rig.cameras.size() != take.cameras.size())
    throw Error(rig_path, "has " + std::to_string(rig.cameras.size()) + " cameras, take.json lists " +
                              std::to_string(take.cameras.size()));
  for (const auto& name : take.cameras)
    if (rig.Find(name) < 0) throw Error(rig_path, "has no camera '" + name + "' (listed in take.json)");
}

fs::path FindFrameSource(const fs::path& video_dir, const std::string& camera) {
  std::error_code ec;
  for (const char* ext : {".mp4", ".avi", ".mkv", ".mov"}) {
    fs::path p = video_dir / (camera + ext);
    if (fs::exists(p, ec)) return p;
  }
  fs::path seq = video_dir / camera;
  if (fs::is_directory(seq, ec)) return seq;
  return {};
}

struct FrameSource::Impl {
  cv::VideoCapture cap;
};

FrameSource::FrameSource(const fs::path& video_dir, const std::string& camera)
    : impl_(std::make_unique<Impl>()) {
  std::error_code ec;
  if (!fs::is_directory(video_dir, ec)) throw Error(video_dir, "video folder not found");
  path_ = FindFrameSource(video_dir, camera);
  if (path_.empty())
    throw Error(video_dir / (camera + ".mp4"), "no video for camera '" + camera + "'");
  if (fs::is_directory(path_, ec)) {
    is_sequence_ = true;
    for (const auto& e : fs::directory_iterator(path_)) {
      const auto ext = e.path().extension().string();
      if (ext == ".png" || ext == ".jpg" || ext == ".pgm" || ext == ".tif") images_.push_back(e.path());
    }
    std::sort(images_.begin(), images_.end());
    if (images_.empty()) throw Error(path_, "image sequence folder holds no images");
    frame_count_ = static_cast<int>(images_.size());
    return;
  }
  if (fs::file_size(path_, ec) == 0) throw Error(path_, "empty video file");
  // Check the container's magic before handing it to FFmpeg, so random bytes give a clear
  // message rather than a decoder's complaint.
  {
    std::ifstream in(path_, std::ios::binary);
    char head[12] = {0};
    in.read(head, sizeof(head));
    const std::string h(head, sizeof(head));
    const bool mp4 = h.substr(4, 4) == "ftyp" || h.substr(4, 4) == "moov" || h.substr(4, 4) == "mdat" ||
                     h.substr(4, 4) == "free" || h.substr(4, 4) == "wide";
    const bool avi = h.substr(0, 4) == "RIFF";
    const bool mkv = static_cast<unsigned char>(head[0]) == 0x1A && static_cast<unsigned char>(head[1]) == 0x45;
    if (!mp4 && !avi && !mkv) throw Error(path_, "not a video file (unknown container)");
  }
  if (!impl_->cap.open(path_.string(), cv::CAP_FFMPEG))
    throw Error(path_, "cannot open video (corrupt or truncated?)");
  frame_count_ = static_cast<int>(impl_->cap.get(cv::CAP_PROP_FRAME_COUNT));
  if (frame_count_ <= 0) throw Error(path_, "video has no frames (corrupt or truncated?)");
}

FrameSource::~FrameSource() = default;

bool FrameSource::Next(cv::Mat* grey) {
  if (next_ >= frame_count_) return false;
  cv::Mat img;
  if (is_sequence_) {
    img = cv::imread(images_[next_].string(), cv::IMREAD_GRAYSCALE);
    if (img.empty()) throw Error(images_[next_], "cannot decode image");
    *grey = img;
  } else {
    if (!impl_->cap.read(img) || img.empty())
      throw Error(path_, "cannot decode frame " + std::to_string(next_) + " of " +
                             std::to_string(frame_count_) + " (truncated or corrupt video)");
    if (img.channels() == 3)
      cv::cvtColor(img, *grey, cv::COLOR_BGR2GRAY);
    else if (img.channels() == 4)
      cv::cvtColor(img, *grey, cv::COLOR_BGRA2GRAY);
    else
      *grey = img;
  }
  ++next_;
  return true;
}

bool FrameSource::ReadAt(int index, cv::Mat* grey) {
  if (index < next_)
    throw Error(path_, "frame " + std::to_string(index) + " asked for after frame " +
                           std::to_string(next_ - 1) + " was read");
  while (next_ < index && next_ < frame_count_) {
    if (!is_sequence_ && !impl_->cap.grab())
      throw Error(path_, "cannot decode frame " + std::to_string(next_) + " of " +
                             std::to_string(frame_count_) + " (truncated or corrupt video)");
    ++next_;
  }
  return next_ == index && Next(grey);
}

}  // namespace muybridge
