// Contact sheets: a grid of successive frames, like Muybridge's plates.
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "muybridge/capture/io.h"
#include "muybridge/synth/synth.h"

namespace muybridge::synth {
namespace {

constexpr int kMaxFrames = 24;
constexpr int kColumns = 6;
constexpr int kMarginPx = 4;
constexpr double kThumbWidthPx = 320;

cv::Size ThumbSize(int width, int height) {
  const double scale = std::min(1.0, kThumbWidthPx / width);
  return cv::Size(std::max(1, static_cast<int>(std::lround(width * scale))),
                  std::max(1, static_cast<int>(std::lround(height * scale))));
}

}  // namespace

std::vector<int> ContactSheetFrames(int frames) {
  std::vector<int> out;
  const int step = std::max(1, frames / kMaxFrames);
  for (int f = 0; f < frames && static_cast<int>(out.size()) < kMaxFrames; f += step)
    out.push_back(f);
  return out;
}

cv::Size ContactSheetSize(int frames, int width, int height) {
  const int n = static_cast<int>(ContactSheetFrames(frames).size());
  const int cols = std::min(n, kColumns), rows = (n + kColumns - 1) / kColumns;
  const cv::Size t = ThumbSize(width, height);
  return cv::Size(cols * t.width + (cols + 1) * kMarginPx,
                  rows * t.height + (rows + 1) * kMarginPx);
}

cv::Mat MakeContactSheet(const std::vector<cv::Mat>& frames, const std::vector<int>& numbers) {
  if (frames.empty() || frames.size() != numbers.size())
    throw Error("contact sheet: needs one number per frame and at least one frame");
  const cv::Size size = frames[0].size();
  for (const auto& f : frames)
    if (f.size() != size || f.type() != CV_8U)
      throw Error("contact sheet: frames must be 8-bit grey, all one size");
  const int n = static_cast<int>(frames.size());
  const int cols = std::min(n, kColumns), rows = (n + kColumns - 1) / kColumns;
  const cv::Size t = ThumbSize(size.width, size.height);
  cv::Mat sheet(rows * t.height + (rows + 1) * kMarginPx, cols * t.width + (cols + 1) * kMarginPx,
                CV_8U, cv::Scalar(128));
  const double font_scale = std::max(0.3, t.height / 300.0);
  for (int i = 0; i < n; ++i) {
    const int x = kMarginPx + (i % kColumns) * (t.width + kMarginPx);
    const int y = kMarginPx + (i / kColumns) * (t.height + kMarginPx);
    cv::Mat cell = sheet(cv::Rect(x, y, t.width, t.height));
    if (t == size) {
      frames[i].copyTo(cell);
    } else {
      cv::resize(frames[i], cell, t, 0, 0, cv::INTER_AREA);
    }
    const std::string label = std::to_string(numbers[i]);
    int baseline = 0;
    const cv::Size ts = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, font_scale, 1, &baseline);
    const cv::Point at(3, 3 + ts.height);
    // White on a black outline, readable on any background.
    cv::putText(cell, label, at, cv::FONT_HERSHEY_SIMPLEX, font_scale, cv::Scalar(0), 3,
                cv::LINE_AA);
    cv::putText(cell, label, at, cv::FONT_HERSHEY_SIMPLEX, font_scale, cv::Scalar(255), 1,
                cv::LINE_AA);
  }
  return sheet;
}

}  // namespace muybridge::synth
