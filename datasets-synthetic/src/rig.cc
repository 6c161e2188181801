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

// A pinhole camera without distortion: focal length fx, the principal point at the image
// centre ((w-1)/2 in OpenCV's convention) off by up to ±0.5 % per camera (from `rng`).
Camera PinholeCamera(const std::string& name, int width, int height, double fx, SplitMix64* rng) {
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
  return cam;
}

// N cameras evenly on a circle around the volume, at head height looking down at its
// centre, at the distance where the volume's sphere fills the narrower field of view.
Rig MakeRingRig(int count, int width, int height, const Scene& scene, unsigned seed) {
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
    Camera cam = PinholeCamera(CameraName(i), width, height, fx, &rng);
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
                double duration_s) {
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
      Camera cam = PinholeCamera(CameraName(index++), width, height, fx, &rng);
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
            unsigned seed, double duration_s) {
  if (count < 1) throw Error("rig '" + name + "': needs at least one camera");
  if (width < 16 || height < 16) throw Error("rig '" + name + "': image size too small");
  if (name == "ring") return MakeRingRig(count, width, height, scene, seed);
  if (name == "muybridge-line") return MakeLineRig(count, width, height, scene, seed, duration_s);
  throw Error("unknown rig '" + name + "'; available: ring, muybridge-line");
}

}  // namespace muybridge::synth
