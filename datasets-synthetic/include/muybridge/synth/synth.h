// Synthetic takes with full ground truth (DESIGN.md §3-4): scenes (a skeleton with
// bodies and AprilTag markers, and its motion), camera rigs, a z-buffer renderer, and the
// take folder writer.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <string>

#include "muybridge/capture/camera.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::synth {

struct SynthOptions {
  std::string scene = "horse-gallop";  // leg | human-walk | human-run | horse-gallop
  std::string rig = "ring";            // ring | muybridge-line
  int cameras = 8;
  int frames = 60;
  double fps = 60;
  int width = 1280;
  int height = 720;
  std::string preset = "realistic";    // clean | realistic
  unsigned seed = 0;
  int threads = 2;                     // frames rendered in parallel (output is identical)
  std::filesystem::path out;           // the take folder to create
  // Checks values and that the scene/rig/preset exist; false with a one-line reason.
  bool IsValid(std::string* error) const;
};

struct SynthSummary {
  int frames = 0;
  int cameras = 0;
  double video_s = 0;   // wall clock for video/
  double calib_s = 0;   // wall clock for calib/ (0 when none)
};

// A scene: the subject (skeleton, bodies, markers) and its motion as a function of time.
struct Scene {
  ik::Skeleton subject;
  std::function<Eigen::VectorXd(double t_seconds)> pose_at;  // DOF vector (metres, radians)
  Eigen::Vector3d volume_center = Eigen::Vector3d(0, 0.5, 0);  // what cameras look at
  double volume_radius = 1.0;                                  // metres, to frame the rig
};

// Throws Error for an unknown scene name.
Scene MakeScene(const std::string& name);
// Cameras named cam00, cam01, ... Throws Error for an unknown rig name.
Rig MakeRig(const std::string& name, int count, int width, int height, const Scene& scene,
            unsigned seed);

// Writes the whole take folder: take.json, subject.json, cameras.json, video/, truth/.
// Writes into a temporary folder beside `out` and renames it at the end, so a failure
// leaves nothing half-written. Throws Error when `out` exists and is not empty.
void Synthesize(const SynthOptions& options, SynthSummary* summary);

}  // namespace muybridge::synth
