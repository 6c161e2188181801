// Camera rigs around a scene's capture volume.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "muybridge/capture/io.h"
#include "muybridge/synth/synth.h"
#include "random.h"

namespace muybridge::synth {
namespace {

constexpr double kRingHorizontalFovDeg = 45;

// cam_from_world for a camera at `center` looking at `target` (OpenCV axes: x right,
// y down, z forward), level with the world's y up.
void LookAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target, Camera* cam) {
  const Eigen::Vector3d z = (target - center).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  cam->R.row(0) = x.transpose();
  cam->R.row(1) = y.transpose();
  cam->R.row(2) = z.transpose();
  cam->t = -cam->R * center;
}

std::string CameraName(int i) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "cam%02d", i);
  return buf;
}

// Whether the radial model r_d = r (1 + k1 r² + k2 r⁴) (normalized radii) can be inverted
// over the whole image: it reaches `corner_radius`, the distorted radius of the image's
// farthest corner, while its slope is still at least kMinSlope, and the fixed-point iteration
// that undistortion runs (cv::undistortPoints, 50 iterations in Camera::PixelsToNormalized)
// converges there. A model that folds back inside the image has no ray for its corners:
// seed 2's standard line take drew k1 = -0.17 at f = 699 px (a 94° diagonal field), where
// r_d peaks below the corner, and the renderer refused the take. The slope floor is under
// every lens that seed 0's takes drew (0.26 at worst).
bool RadialModelCoversImage(double k1, double k2, double corner_radius) {
  constexpr double kMinSlope = 0.25;
  constexpr int kIterations = 50;
  auto radial = [&](double r) { return 1 + k1 * r * r + k2 * r * r * r * r; };
  double r = corner_radius;
  for (int i = 0; i < kIterations; ++i) {
    if (radial(r) <= 0) return false;
    r = corner_radius / radial(r);
  }
  if (std::abs(r * radial(r) - corner_radius) > 1e-9 * corner_radius) return false;
  constexpr int kSteps = 1000;
  for (int i = 0; i <= kSteps; ++i) {
    const double ri = r * i / kSteps, r2 = ri * ri;
    if (1 + 3 * k1 * r2 + 5 * k2 * r2 * r2 < kMinSlope) return false;
  }
  return true;
}

// A camera with focal length fx (nominal), the principal point at the image centre
// ((w-1)/2 in OpenCV's convention) off by up to ±0.5 % per camera, and the lens of `preset`
// (MakeRig's comment), every draw from `rng`.
Camera MakeCamera(int index, int width, int height, double fx, const std::string& preset,
                  unsigned seed, SplitMix64* rng) {
  const std::string name = CameraName(index);
  Camera cam;
  cam.name = name;
  cam.width = width;
  cam.height = height;
  cam.K = Eigen::Matrix3d::Identity();
  cam.K(0, 0) = fx;
  cam.K(1, 1) = fx;
  cam.K(0, 2) = 0.5 * (width - 1) + rng->Uniform(-0.005, 0.005) * width;
  cam.K(1, 2) = 0.5 * (height - 1) + rng->Uniform(-0.005, 0.005) * height;
  cam.dist = {0, 0, 0, 0, 0};
  if (preset.empty()) return cam;
  // A stream of its own, so that the principal points stay those of the nominal rig.
  SplitMix64 lens(seed, 0x4C454E53 /* "LENS" */, static_cast<uint64_t>(index), 0);
  const double f = fx * (1 + lens.Uniform(-0.02, 0.02));
  cam.K(0, 0) = f;
  cam.K(1, 1) = f * (1 + lens.Uniform(-0.001, 0.001));
  if (preset == "realistic") {
    double k1 = -lens.Uniform(0.05, 0.20);
    double k2 = lens.Uniform(0.0, 0.4) * -k1;
    const double p1 = lens.Uniform(-5e-4, 5e-4);
    const double p2 = lens.Uniform(-5e-4, 5e-4);
    // A wide field (the line rig's) takes less distortion than the draw where the model
    // would fold back inside the image: both coefficients shrink until it does not.
    double corner_radius = 0;
    for (double x : {-0.5, width - 0.5})
      for (double y : {-0.5, height - 0.5})
        corner_radius = std::max(corner_radius, std::hypot((x - cam.K(0, 2)) / cam.K(0, 0),
                                                           (y - cam.K(1, 2)) / cam.K(1, 1)));
    while (!RadialModelCoversImage(k1, k2, corner_radius)) {
      k1 *= 0.9;
      k2 *= 0.9;
    }
    cam.dist = {k1, k2, p1, p2, 0};
  }
  return cam;
}

// N cameras evenly on a circle around the volume, at head height looking down at its
// centre, at the distance where the volume's sphere fills the narrower field of view.
Rig MakeRingRig(int count, int width, int height, const Scene& scene, unsigned seed,
                const std::string& preset) {
  const double fx = 0.5 * width / std::tan(0.5 * kRingHorizontalFovDeg * M_PI / 180);
  const double half_fov = std::min(std::atan(0.5 * width / fx), std::atan(0.5 * height / fx));
  const double distance = 1.05 * scene.volume_radius / std::sin(half_fov);
  const Eigen::Vector3d& c = scene.volume_center;
  const double cam_height = std::clamp(c.y() + 0.5 * distance, 1.3, 1.8);
  const double dy = cam_height - c.y();
  const double ring_radius =
      std::sqrt(std::max(distance * distance - dy * dy, 0.25 * distance * distance));
  SplitMix64 rng(seed, 0x52494E47 /* "RING" */, static_cast<uint64_t>(count), 0);
  Rig rig;
  for (int i = 0; i < count; ++i) {
    Camera cam = MakeCamera(i, width, height, fx, preset, seed, &rng);
    // Azimuth from +z (the subject's front) towards +x, half a step off the axes.
    const double azimuth = 2 * M_PI * (i + 0.5) / count;
    const Eigen::Vector3d center(c.x() + ring_radius * std::sin(azimuth), cam_height,
                                 c.z() + ring_radius * std::cos(azimuth));
    LookAt(center, c, &cam);
    rig.cameras.push_back(cam);
  }
  return rig;
}

// Two lines of cameras facing each other across the subject's path (DESIGN.md §3).
Rig MakeLineRig(int count, int width, int height, const Scene& scene, unsigned seed,
                double duration_s, const std::string& preset) {
  if (count < 4) throw Error("rig 'muybridge-line': needs at least 4 cameras (2 per line)");
  if (!(duration_s >= 0)) throw Error("rig 'muybridge-line': duration must be >= 0");
  // The path of the root translation (the first three DOFs).
  constexpr int kSamples = 64;
  std::vector<Eigen::Vector3d> path;
  for (int i = 0; i <= kSamples; ++i)
    path.push_back(scene.pose_at(duration_s * i / kSamples).head<3>());
  // The track's direction: the horizontal displacement from start to end, else +x.
  Eigen::Vector3d along = path.back() - path.front();
  along.y() = 0;
  along = along.norm() > 1e-6 ? along.normalized() : Eigen::Vector3d::UnitX();
  const Eigen::Vector3d across = along.cross(Eigen::Vector3d::UnitY()).normalized();
  double lo = 0, hi = 0;
  Eigen::Vector3d mid = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < path.size(); ++i) {
    const double a = (path[i] - path.front()).dot(along);
    lo = i ? std::min(lo, a) : a;
    hi = i ? std::max(hi, a) : a;
    mid += path[i] / static_cast<double>(path.size());
  }
  // The track centre line: through the path's mean, at the volume centre's height.
  const double r = scene.volume_radius;
  const Eigen::Vector3d origin = path.front() + (mid - path.front()).dot(across) * across +
                                 Eigen::Vector3d(0, scene.volume_center.y() - path.front().y(), 0);
  const double start = lo - r, end = hi + r;  // the track plus a margin each end
  const int per_line[2] = {(count + 1) / 2, count / 2};
  constexpr double kCameraHeight = 1.5;
  constexpr double kFieldSpacings = 2.4;  // horizontal field at the track, in spacings
  // Across distance: a few volume radii, as Muybridge's sheds stood across the track.
  const double distance = std::max(2.5, 2.5 * r);
  const double dy = kCameraHeight - origin.y();
  const double slant = std::sqrt(distance * distance + dy * dy);
  const double spacing_max = (end - start) / std::max(1, per_line[1] - 1);
  // f such that the field spans kFieldSpacings spacings and the volume's 2.2 r height.
  const double fx =
      std::min(width * slant / (kFieldSpacings * spacing_max), height * slant / (2.2 * r));
  SplitMix64 rng(seed, 0x4C494E45 /* "LINE" */, static_cast<uint64_t>(count), 0);
  Rig rig;
  int index = 0;
  for (int line = 0; line < 2; ++line) {
    const double side = line == 0 ? 1 : -1;
    const int n = per_line[line];
    for (int i = 0; i < n; ++i) {
      Camera cam = MakeCamera(index++, width, height, fx, preset, seed, &rng);
      const double a = n == 1 ? 0.5 * (start + end) : start + (end - start) * i / (n - 1);
      const Eigen::Vector3d target = origin + a * along;
      Eigen::Vector3d center = target + side * distance * across;
      center.y() = kCameraHeight;
      LookAt(center, target, &cam);
      rig.cameras.push_back(cam);
    }
  }
  return rig;
}

}  // namespace

Rig MakeRig(const std::string& name, int count, int width, int height, const Scene& scene,
            unsigned seed, double duration_s, const std::string& preset) {
  if (count < 1) throw Error("rig '" + name + "': needs at least one camera");
  if (width < 16 || height < 16) throw Error("rig '" + name + "': image size too small");
  if (!preset.empty() && preset != "clean" && preset != "realistic")
    throw Error("rig '" + name + "': unknown preset '" + preset + "'");
  if (name == "ring") return MakeRingRig(count, width, height, scene, seed, preset);
  if (name == "muybridge-line")
    return MakeLineRig(count, width, height, scene, seed, duration_s, preset);
  throw Error("unknown rig '" + name + "'; available: ring, muybridge-line");
}

Backdrop MakeBackdrop(const std::string& rig_name, const Rig& rig) {
  Backdrop b;
  const int n = static_cast<int>(rig.cameras.size());
  if (n == 0) return b;
  auto flat = [](Eigen::Vector3d v) {
    v.y() = 0;
    return v;
  };
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Camera& c : rig.cameras) mean += flat(c.center_in_world()) / n;
  if (rig_name == "muybridge-line" && n >= 4) {
    const int first = (n + 1) / 2;
    Eigen::Vector3d a = Eigen::Vector3d::Zero(), b1 = Eigen::Vector3d::Zero();
    for (int i = 0; i < n; ++i)
      (i < first ? a : b1) +=
          flat(rig.cameras[i].center_in_world()) / (i < first ? first : n - first);
    b.shape = Backdrop::Shape::kCorridor;
    b.center = 0.5 * (a + b1);
    const Eigen::Vector3d along =
        flat(rig.cameras[first - 1].center_in_world() - rig.cameras[0].center_in_world());
    b.along = along.norm() > 1e-6 ? along.normalized()
                                  : (a - b1).cross(Eigen::Vector3d::UnitY()).normalized();
    b.distance_m = 0.6 * 0.5 * (a - b1).norm();
    // Line 0 sits near the start of the track: number the lines from a little before it.
    b.first_line_m = (flat(rig.cameras[0].center_in_world()) - b.center).dot(b.along) - 3.0;
    return b;
  }
  double radius = 0;
  for (const Camera& c : rig.cameras) radius += (flat(c.center_in_world()) - mean).norm() / n;
  b.shape = Backdrop::Shape::kCylinder;
  b.center = mean;
  b.distance_m = std::max(1.6 * radius, radius + 1.0);
  return b;
}

}  // namespace muybridge::synth
