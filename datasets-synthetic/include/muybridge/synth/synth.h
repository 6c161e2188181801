// Synthetic takes with full ground truth (DESIGN.md §3-4): scenes (a skeleton with
// bodies and AprilTag markers, and its motion), camera rigs, a z-buffer renderer, and the
// take folder writer.
//
// Rendering runs in two steps so that camera effects can be added between them: an ideal
// pinhole image in linear light (RenderView), then the camera's post-processing and the
// sRGB encoding to 8-bit grey (FinishFrame).
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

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
  std::string preset = "realistic";  // clean | realistic
  unsigned seed = 0;
  int threads = 2;            // frames rendered in parallel (output is identical)
  int supersample = 3;        // samples per pixel along each axis (anti-aliasing)
  std::filesystem::path out;  // the take folder to create
  // Checks values and that the scene/rig/preset exist; false with a one-line reason.
  bool IsValid(std::string* error) const;
};

struct SynthSummary {
  int frames = 0;
  int cameras = 0;
  double video_s = 0;  // wall clock for video/
  double calib_s = 0;  // wall clock for calib/ (0 when none)
};

// A scene: the subject (skeleton, bodies, markers) and its motion as a function of time.
struct Scene {
  ik::Skeleton subject;
  std::function<Eigen::VectorXd(double t_seconds)> pose_at;  // DOF vector (metres, radians)
  double period_s = 0;  // the motion repeats after this long (0: not periodic)
  Eigen::Vector3d volume_center = Eigen::Vector3d(0, 0.5, 0);  // what cameras look at
  double volume_radius = 1.0;                                  // metres, to frame the rig
  // Segments (joint names) that touch the ground: truth/contacts.csv has one column of
  // contacts per foot, 1 while the lowest corner of its body is within contact_height_m.
  std::vector<std::string> feet;
  double contact_height_m = 0.01;
};

// Scene names MakeScene knows, and those DESIGN.md §3 lists that are not built yet.
std::vector<std::string> AvailableScenes();
// Throws Error for an unknown scene name.
Scene MakeScene(const std::string& name);
// Cameras named cam00, cam01, ... Throws Error for an unknown rig name.
Rig MakeRig(const std::string& name, int count, int width, int height, const Scene& scene,
            unsigned seed);

// ---- Rendering ---------------------------------------------------------------------------

struct RenderOptions {
  int supersample = 3;  // samples per pixel along each axis, box-filtered down
  // Truth visibility (DESIGN.md §4):
  double min_edge_px = 16;          // shortest projected edge of the black square
  double max_view_angle_deg = 75;   // between the tag's normal and the direction to the camera
  double depth_tolerance_m = 0.01;  // a corner is occluded by anything nearer by more than this
  bool IsValid(std::string* error) const;
};

// What one camera sees of one tag.
struct TagView {
  int tag = 0;
  // Corners 0-3 then the centre, OpenCV pixels; NaN for a point behind the camera.
  std::array<Eigen::Vector2d, 5> px;
  bool in_image = false;    // all four corners inside [0, w-1] x [0, h-1]
  bool unoccluded = false;  // corners and centre pass the z-buffer test
  bool facing = false;      // viewed within max_view_angle_deg of its normal
  double min_edge_px = 0;
  double view_angle_deg = 180;
  bool visible = false;  // all of the above and min_edge_px >= the threshold
};

// One rendered view: the ideal image in linear light and the truth of every tag.
struct View {
  cv::Mat linear;             // CV_32F, width x height, linear light in [0, 1]
  std::vector<TagView> tags;  // one per subject marker, in the subject's marker order
};

// Renders a subject with a z-buffer: bodies as Lambert-shaded boxes (a grey level per
// segment), tags as textured quads exactly at their marker poses (official images with
// their white border), a ground plane with a faint checker and a plain backdrop. Sampled
// `supersample`² times per pixel (texture lookups nearest at each sample) and box-filtered.
// The camera is taken as an ideal pinhole (its distortion is not applied here).
// Holds its buffers between calls: use one Renderer per thread.
class Renderer {
 public:
  // Throws Error for bad options or a tag id the subject's family does not have.
  Renderer(const ik::Skeleton& subject, const RenderOptions& options);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;
  View Render(const Eigen::VectorXd& dofs, const Camera& camera);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The camera's post-processing and encoding: "clean" encodes with the sRGB curve;
// "realistic" adds Gaussian sensor noise (σ = 2 grey levels of the encoded 0-255 scale)
// drawn from a generator seeded by (seed, camera, frame). Returns 8-bit grey.
cv::Mat FinishFrame(const cv::Mat& linear, const std::string& preset, unsigned seed, int camera,
                    int frame);
// The sRGB curve: linear [0, 1] to encoded [0, 1], and back.
double SrgbEncode(double linear);
double SrgbDecode(double encoded);

// ---- Take folder -------------------------------------------------------------------------

// Writes the whole take folder: take.json, subject.json, cameras.json, video/, truth/
// (cameras.json, subject.json, motion.csv, joints3d.csv, markers3d.csv, tracks2d.csv,
// contacts.csv, timing.json).
// Writes into a temporary folder beside `out` and renames it at the end, so a failure
// leaves nothing half-written. Throws Error when `out` exists and is not empty, or when
// the options are not valid.
void Synthesize(const SynthOptions& options, SynthSummary* summary);

}  // namespace muybridge::synth
