// Measures the synthetic leg take: Synthesize wall time (clean and realistic), and the
// detection rate and corner error of the apriltag detector on its frames (the clean PNGs
// and the realistic H.264 videos, as written) against the truth.
//   muybridge_synth_bench [WIDTH HEIGHT [CAMERAS [FRAMES [THREADS]]]]
// MUYBRIDGE_BENCH_VERBOSE=1 lists the worst corners and the detected tags truth calls not
// visible.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <opencv2/core.hpp>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/synth/synth.h"
#include "muybridge/tracking/apriltag.h"

using namespace muybridge;
namespace fs = std::filesystem;

namespace {

struct Stats {
  long visible = 0, detected = 0, wrong = 0, invisible_detected = 0, n = 0, n_big = 0;
  double sq = 0, sq_big = 0, maxe = 0, bias = 0;
};

void Accumulate(const synth::View& view, const std::vector<tracking::TagDetection>& dets,
                bool verbose, int f, int c, Stats* st) {
  for (const auto& tv : view.tags) {
    st->visible += tv.visible;
    bool found = false;
    for (const auto& d : dets) found |= d.id == tv.tag;
    if (verbose && tv.visible && !found)
      std::printf("  f%d c%d tag %d visible, missed: edge %.1f px, angle %.0f deg\n", f, c, tv.tag,
                  tv.min_edge_px, tv.view_angle_deg);
  }
  for (const auto& d : dets) {
    const synth::TagView* tv = nullptr;
    for (const auto& t : view.tags)
      if (t.tag == d.id) tv = &t;
    if (!tv) {
      ++st->wrong;
      continue;
    }
    if (!tv->visible) {
      ++st->invisible_detected;
      if (verbose)
        std::printf(
            "  f%d c%d tag %d detected, not visible: in %d unocc %d facing %d (%.0f deg) "
            "edge %.1f\n",
            f, c, tv->tag, tv->in_image, tv->unoccluded, tv->facing, tv->view_angle_deg,
            tv->min_edge_px);
      continue;
    }
    ++st->detected;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d e(d.corners[k].x - tv->px[k].x(), d.corners[k].y - tv->px[k].y());
      st->bias += e.dot((tv->px[k] - tv->px[4]).normalized());  // > 0: outwards
      st->sq += e.squaredNorm();
      st->maxe = std::max(st->maxe, e.norm());
      ++st->n;
      if (tv->min_edge_px >= 30) {
        st->sq_big += e.squaredNorm();
        ++st->n_big;
      }
      if (verbose && e.norm() > 0.6)
        std::printf("  f%d c%d tag %d corner %d err %.2f px: edge %.1f px, angle %.0f deg\n", f, c,
                    tv->tag, k, e.norm(), tv->min_edge_px, tv->view_angle_deg);
    }
  }
}

void Print(const char* what, const Stats& st) {
  std::printf(
      "%-24s detection %ld/%ld = %.3f (wrong ids %ld, detected but not visible %ld); "
      "corner RMS %.3f px (tags >= 30 px: %.3f), max %.2f, outward bias %+.3f px\n",
      what, st.detected, st.visible, double(st.detected) / std::max(1L, st.visible), st.wrong,
      st.invisible_detected, std::sqrt(st.sq / std::max(1L, st.n)),
      std::sqrt(st.sq_big / std::max(1L, st.n_big)), st.maxe, st.bias / std::max(1L, st.n));
}

}  // namespace

int main(int argc, char** argv) {
  const int w = argc > 2 ? std::atoi(argv[1]) : 800, h = argc > 2 ? std::atoi(argv[2]) : 600;
  const int ncam = argc > 3 ? std::atoi(argv[3]) : 6, nf = argc > 4 ? std::atoi(argv[4]) : 60;
  const int threads = argc > 5 ? std::atoi(argv[5]) : 2;
  const bool verbose = std::getenv("MUYBRIDGE_BENCH_VERBOSE") != nullptr;
  const fs::path base =
      fs::temp_directory_path() / ("muybridge_synth_bench_" + std::to_string(::getpid()));
  try {
    for (const char* preset : {"clean", "realistic"}) {
      synth::SynthOptions o;
      o.scene = "leg";
      o.cameras = ncam;
      o.frames = nf;
      o.width = w;
      o.height = h;
      o.preset = preset;
      o.threads = threads;
      o.out = base / preset;
      synth::SynthSummary s;
      synth::Synthesize(o, &s);
      std::printf(
          "synth %s %dx%d, %d cameras x %d frames, %d threads: %.2f s (%.1f ms per "
          "frame and thread)\n",
          preset, w, h, ncam, nf, threads, s.video_s, 1000 * s.video_s * threads / (ncam * nf));
    }

    const synth::Scene scene = synth::MakeScene("leg");
    const Rig rig = synth::MakeRig("ring", ncam, w, h, scene, 0);
    synth::Renderer renderer(scene.subject, synth::RenderOptions{});
    tracking::AprilTagDetector detector(tracking::DetectorOptions{});
    cv::Mat lut(1, 256, CV_8U);
    for (int i = 0; i < 256; ++i)
      lut.at<uint8_t>(i) = static_cast<uint8_t>(std::lround(255 * synth::SrgbDecode(i / 255.0)));
    Stats st[2][2];  // [clean, realistic][sRGB, linearized]
    double render_s = 0;
    int renders = 0;
    for (int c = 0; c < ncam; ++c) {
      FrameSource clean(base / "clean" / "video", rig.cameras[c].name);
      FrameSource mp4(base / "realistic" / "video", rig.cameras[c].name);
      for (int f = 0; f < nf; ++f) {
        cv::Mat frames[2];
        if (!clean.Next(&frames[0]) || !mp4.Next(&frames[1])) throw Error("short video");
        const auto t0 = std::chrono::steady_clock::now();
        const synth::View view = renderer.Render(scene.pose_at(f / 60.0), rig.cameras[c]);
        render_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        ++renders;
        for (int p = 0; p < 2; ++p)
          for (int lin = 0; lin < 2; ++lin) {
            cv::Mat grey = frames[p];
            if (lin) cv::LUT(grey, lut, grey);
            Accumulate(view, detector.Detect(grey), verbose && p == 0 && lin, f, c, &st[p][lin]);
          }
      }
    }
    std::printf("Renderer::Render: %.1f ms per frame (one thread, camera-major)\n",
                1000 * render_s / renders);
    Print("clean PNG, sRGB", st[0][0]);
    Print("clean PNG, linearized", st[0][1]);
    Print("realistic mp4, sRGB", st[1][0]);
    Print("realistic mp4, linearized", st[1][1]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    fs::remove_all(base);
    return 1;
  }
  fs::remove_all(base);
  return 0;
}
