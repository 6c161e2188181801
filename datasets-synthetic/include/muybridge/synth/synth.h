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

#include "muybridge/capture/board.h"
#include "muybridge/capture/camera.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::synth {

struct SynthOptions {
  std::string scene = "horse-gallop";  // leg | human-walk | human-run | human-rom | horse-gallop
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
  // Leave TAKE/cameras.json out (truth/cameras.json is still written): the rig must then be
  // calibrated from calib/.
  bool no_cameras = false;
  // Frames of the calibration sequence calib/ (0: none). The `muybridge synth` command
  // always asks for kCalibFrames; the library default is none, so that small takes stay
  // small. At least kCalibGroundFrames + 16 when not 0.
  int calib_frames = 0;
  static constexpr int kCalibFrames = 160;
  static constexpr int kCalibGroundFrames = 24;  // the board lies still on the ground
  // A contact sheet PNG of the video (ContactSheet below) is written here when not empty.
  std::filesystem::path contact_sheet;
  // human-walk / human-run: drive the human from this BVH recording (CMU skeleton naming)
  // instead of the closed-form gait, when not empty (MakeScene(name, SceneOptions)).
  std::filesystem::path bvh;
  // Each camera's video/ gets a constant frame offset drawn (from the seed) from
  // -offsets...offsets (cam00 included): frame i of camera c's video shows the scene at truth
  // frame i + offset_c (DESIGN.md §4), recorded in truth/offsets.json. calib/ stays in sync.
  // Truth stays in truth frames: the truth/tracks2d.csv rows of (frame f, camera c) are what
  // c's video frame f - offset_c shows; rows whose video frame is outside [0, frames) are left
  // out (and truth/markers3d.csv's ncams counts only the views present).
  int offsets = 0;
  // The true subject (rendered, and written to truth/: subject.json, motion.csv, joints3d,
  // markers3d, tracks2d) differs from the template TAKE/subject.json by up to this many per
  // cent in segment lengths and marker placements (PerturbSubject, seeded by `seed`), its
  // motion re-posed so that its feet stand where the template's do (AdaptMotionToSubject).
  // 0: same.
  double subject_error_pct = 0;
  // Shutter time (realistic preset): each frame integrates the scene over
  // [t - exposure_s / 2, t + exposure_s / 2], one instant per supersample position.
  double exposure_s = 1e-3;
  // Checks values and that the scene/rig/preset exist; false with a one-line reason.
  bool IsValid(std::string* error) const;
};

struct SynthSummary {
  int frames = 0;
  int cameras = 0;
  double video_s = 0;  // wall clock for video/
  double calib_s = 0;  // wall clock for calib/ (0 when none)
  // Cameras that see at least 4 board tags (truth visibility) in every ground frame.
  int calib_ground_cameras = 0;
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

// How MakeScene builds a scene.
struct SceneOptions {
  // false: the subject moves in place, as on a treadmill (the ground under stance feet
  // moves backwards), so that the ring rig keeps it framed; true: it travels along +z at
  // its gait's speed with stance feet still (for the muybridge-line rig). Ignored by leg.
  bool travel = false;
  // human-walk / human-run: a BVH recording (CMU skeleton naming) that drives the human
  // instead of the closed-form gait; pose_at(t) interpolates it. Empty: the closed form.
  // Other scenes throw Error when it is set.
  std::filesystem::path bvh;
};

// Scene names MakeScene knows: leg, human-walk, human-run, human-rom (a range-of-motion trial
// of human-walk's subject), horse-gallop.
std::vector<std::string> AvailableScenes();
// Throws Error for an unknown scene name (or a BVH file that cannot be used).
Scene MakeScene(const std::string& name, const SceneOptions& options);
Scene MakeScene(const std::string& name);  // default SceneOptions: in place, closed form
Scene MakeScene(const std::string& name, const std::filesystem::path& bvh);  // in place
// Cameras named cam00, cam01, ... Throws Error for an unknown rig name.
// "muybridge-line" (count >= 4): two lines of count/2 cameras (the first line gets the odd
// one) at ±D across the track, 1.5 m high, looking across it; the track is the path of the
// subject's root translation sampled from pose_at over [0, duration_s], plus a margin of
// volume_radius at each end. Cameras are spaced evenly along it, and the lens is chosen so
// that a camera's horizontal field at the track centre spans 2.4 spacings (every path point
// is then seen by at least two cameras of each line) and its vertical field the volume.
// Lenses, by `preset` (every draw from `seed`):
//  - "" (the default): every camera has the rig's nominal focal length, square pixels and
//    no distortion; the principal point is off the image centre by up to ±0.5 % per axis.
//  - "clean": as "", with each camera's focal length off the nominal by up to ±2 % (fx/fy
//    within ±0.1 % of each other): still undistorted pinholes.
//  - "realistic": as "clean", plus OpenCV-model distortion of an ordinary lens,
//    dist = {k1, k2, p1, p2, k3}: k1 in [-0.20, -0.05] (barrel), k2 in [0, 0.4]·|k1|,
//    p1, p2 within ±5e-4, k3 = 0; k1 and k2 scaled down together (by 0.9 at a time) where
//    the radial model would otherwise fold back (slope under 0.25) inside a wide image.
Rig MakeRig(const std::string& name, int count, int width, int height, const Scene& scene,
            unsigned seed, double duration_s = 1.0, const std::string& preset = "");

// ---- Calibration board -------------------------------------------------------------------

// The board synthetic takes film in calib/: 5 x 7 tag36h11 tags of 8 cm with 2 cm gaps
// (their white borders touch), ids from 300, and two-faced: the same grid on the back, ids
// from 335, 1 cm behind the front (BoardSpec::back_first_id, thickness), so that cameras
// facing each other see the board at once.
BoardSpec SynthBoardSpec();
// The board for `rig`: the default one when, lying on the ground at the origin, its median
// tag's shortest edge is at least 24 px in every camera that sees it within 72° of its
// normal (or within 2° of the least oblique camera, when none does; and for images under
// 640 px wide, where no board helps); otherwise 4 x 6 tags of
// the smallest whole-centimetre size (up to 40 cm) that reaches it, gaps a quarter of a tag
// (two-faced too, the back's ids following the front's).
// calib/board.json records the spec, so the calibrator reads whatever it is.
BoardSpec SynthBoardSpec(const Rig& rig);
// The board's plate is printed white, like the tags' borders.
constexpr double kBoardAlbedo = 0.8;
// The board as a skeleton for the renderer: one free root "board" (Euler order yxz, so the
// zero pose is world_from_board = identity) whose body is the plate (1 cm thick, or the
// two-faced board's thickness, its front in the tags' plane y = 0, its back in the back tags'
// plane; render it with segment_albedo = {kBoardAlbedo}) and whose markers are the board's
// tags (ik::Marker pose = BoardFromTag, size = tag_size), the front's then the back's.
ik::Skeleton BoardSkeleton(const BoardSpec& board);
// The board's motion over `frames` frames (frames >= kCalibGroundFrames + 16): a smooth path
// through the capture volume (a full turn about the vertical, tilts of ±40°, across the
// volume), then down onto the ground, then still, face up at the world origin (the zero
// pose, world_from_board = identity) for the last SynthOptions::kCalibGroundFrames frames.
std::vector<Eigen::VectorXd> BoardPath(const Scene& scene, int frames);
// The sequence for `rig` and `board` (`frames` >= kCalibGroundFrames + 16), as an operator
// films a calibration, in shots (the board jumps between shots; Synthesize renders no
// motion blur across a jump):
//  - stations: for every camera, each of its 3 nearest cameras and the nearest camera that
//    faces it (axes more than 120° apart), the upright board where both see all of it
//    largest and least obliquely (facing between them, or a face to each), at the volume
//    centre's height (its lowest edge 10 cm clear of the ground), tilted by up to ±25° up
//    and ±35° about its vertical from visit to visit;
//  - close-ups: per camera, the board brought near, 60-85 % of the image wide, tilted
//    30-40°, pushed into each image corner and then each edge, so that its outermost tags
//    come to a fifth of a tag from the image's corners (up to 12 per camera, at most half of
//    the moving frames; all of them when no pair has a station, e.g. one camera);
//  - stations and close-ups interleaved evenly, then the board still, face up at the origin
//    (the zero pose) for the last kCalibGroundFrames frames.
// Deterministic: the same rig and board give the same path.
std::vector<Eigen::VectorXd> BoardPath(const Scene& scene, const Rig& rig,
                                       const BoardSpec& board, int frames);

// ---- Contact sheet -----------------------------------------------------------------------

// A contact sheet in the manner of Muybridge's plates: up to 24 frames, every
// max(1, frames / 24)-th from frame 0, in rows of 6 (fewer columns when fewer frames),
// each scaled by min(1, 320 / width) (INTER_AREA), 4 px grey margins around and between,
// the frame number in the top-left corner of each.
cv::Size ContactSheetSize(int frames, int width, int height);
// Which frames the sheet shows, in order.
std::vector<int> ContactSheetFrames(int frames);
// Lays the given frames (8-bit grey, all one size; numbers[i] is written on frames[i]) out.
cv::Mat MakeContactSheet(const std::vector<cv::Mat>& frames, const std::vector<int>& numbers);

// ---- Rendering ---------------------------------------------------------------------------

// Muybridge's backdrop: a dark wall with white vertical lines every line_spacing_m, each
// numbered near its top, standing on the ground. Walls are one-sided: seen only from the
// side their normal faces (so that two facing camera lines each see the wall across the
// track, through the wall in front of them).
struct Backdrop {
  enum class Shape {
    kNone,      // a plain dark backdrop beyond the ground (no wall)
    kCorridor,  // two walls parallel to `along`, at ±distance_m across from `center`, facing it
    kCylinder,  // a wall on a vertical cylinder about `center` of radius distance_m, facing in
  };
  Shape shape = Shape::kNone;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // on the ground (y ignored)
  Eigen::Vector3d along = Eigen::Vector3d::UnitX();  // corridor: the walls' direction
  double distance_m = 5;
  double height_m = 3.2;
  double line_spacing_m = 0.5334;  // 21 inches, as on Muybridge's shed at Palo Alto
  // Corridor: the wall coordinate (metres along `along` from `center`) of line number 0.
  double first_line_m = -10;
};
// The backdrop that suits a rig made by MakeRig: a corridor for "muybridge-line" (each
// wall 0.6 of the way from the track's centre line to the other line of cameras), a
// cylinder at 1.6 times the ring's radius for "ring".
Backdrop MakeBackdrop(const std::string& rig_name, const Rig& rig);

struct RenderOptions {
  int supersample = 3;  // samples per pixel along each axis, box-filtered down
  // Truth visibility (DESIGN.md §4):
  double min_edge_px = 16;          // shortest projected edge of the black square
  double max_view_angle_deg = 75;   // between the tag's normal and the direction to the camera
  double depth_tolerance_m = 0.01;  // a corner is occluded by anything nearer by more than this
  // Albedo of each joint's body (index = joint); joints past its end take the built-in dark
  // palette of a mocap suit. The calibration board is white (kBoardAlbedo).
  std::vector<double> segment_albedo;
  Backdrop backdrop;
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
// their white border), a ground plane with a faint checker and the backdrop. Sampled
// `supersample`² times per pixel (texture lookups nearest at each sample) and box-filtered.
// A camera with distortion: the ideal pinhole image is rendered over a wider field (the same
// focal length, enlarged so that every output pixel's undistorted position lies inside it)
// and resampled into the distorted image with cv::remap (bilinear), each output pixel taking
// the ideal image at its cv::undistortPoints position (maps computed once per camera).
// Holds its buffers between calls: use one Renderer per thread.
class Renderer {
 public:
  // Throws Error for bad options or a tag id the subject's family does not have.
  Renderer(const ik::Skeleton& subject, const RenderOptions& options);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;
  // `dofs`: the pose at the frame's instant, which the truth (View::tags) describes and,
  // when `exposure` is empty, the image shows. `exposure`: poses at instants spread evenly
  // across the shutter interval (motion blur): supersample position k of supersample² (a
  // fixed scrambled order) shows exposure[k · n / supersample²], so blur costs no extra
  // samples; n at most supersample².
  View Render(const Eigen::VectorXd& dofs, const Camera& camera,
              const std::vector<Eigen::VectorXd>& exposure = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A camera's sensor, applied to the linear image before encoding.
struct CameraResponse {
  double gain = 1;        // exposure gain on linear light
  double vignetting = 0;  // radial fall-off: the image corners get (1 - vignetting) of the centre
  double read_noise = 0;  // Gaussian σ, grey levels of the encoded 0-255 scale
  // Shot noise: photo-electrons at linear level 1 (variance of a level L: L / full_well in
  // linear light); 0: none.
  double full_well = 0;
};
// The preset's response of camera `camera`: "clean" none (gain 1); "realistic" gain drawn
// from (seed, camera) uniform in [0.9, 1.1], vignetting 0.2, read noise σ = 2 grey levels,
// shot noise with a full well of 4000 electrons (σ ≈ 1.6 % of the signal at full scale).
CameraResponse PresetResponse(const std::string& preset, unsigned seed, int camera);

// The camera's post-processing and encoding, in this order: gain and vignetting on linear
// light, shot noise, the sRGB curve, read noise, rounding to 8-bit grey. The noise comes
// from a generator seeded by (seed, camera, frame), so the result does not depend on threads.
cv::Mat FinishFrame(const cv::Mat& linear, const CameraResponse& response, unsigned seed,
                    int camera, int frame);
// The older form: "clean" encodes with the sRGB curve; "realistic" adds the read noise only
// (σ = 2 grey levels; no gain, vignetting or shot noise).
cv::Mat FinishFrame(const cv::Mat& linear, const std::string& preset, unsigned seed, int camera,
                    int frame);
// The sRGB curve: linear [0, 1] to encoded [0, 1], and back.
double SrgbEncode(double linear);
double SrgbDecode(double encoded);

// ---- Take folder -------------------------------------------------------------------------

// Writes the whole take folder: take.json, subject.json, cameras.json (unless no_cameras),
// video/, truth/ (cameras.json, subject.json, motion.csv, joints3d.csv, markers3d.csv,
// tracks2d.csv, contacts.csv, timing.json). With calib_frames: calib/board.json and
// calib/<cam>.mp4 (realistic) or calib/<cam>/000000.png ... (clean) of the board alone
// (BoardPath), in sync across cameras, and truth/calib_motion.csv (the board's pose per
// frame, BoardSkeleton's DOFs), truth/calib_tracks2d.csv (as tracks2d.csv, for the board's
// tags) and truth/calib.json ({"ground_frames": [first, last]}). With contact_sheet: that
// PNG of camera cam00's video frames. truth/sensor.json gives each camera's CameraResponse
// and exposure; truth/offsets.json the frame offsets (SynthOptions::offsets > 0).
// The subject travels for the muybridge-line rig (SceneOptions::travel) and moves in place
// in the ring; the backdrop is MakeBackdrop's; lenses are MakeRig's for the preset;
// "realistic" frames are rendered with motion blur over exposure_s and finished with
// PresetResponse, "clean" ones are sharp and finished without noise.
// Writes into a temporary folder beside `out` and renames it at the end, so a failure
// leaves nothing half-written. Throws Error when `out` exists and is not empty, or when
// the options are not valid.
void Synthesize(const SynthOptions& options, SynthSummary* summary);

}  // namespace muybridge::synth
