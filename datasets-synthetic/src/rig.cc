// Camera rigs around a scene's capture volume.
#include <algorithm>
#include <cmath>
#include <cstdio>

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
    Camera cam;
    cam.name = CameraName(i);
    cam.width = width;
    cam.height = height;
    cam.K = Eigen::Matrix3d::Identity();
    cam.K(0, 0) = fx;
    cam.K(1, 1) = fx;
    // The image centre, (w-1)/2 in OpenCV's convention, off by up to ±0.5 % per camera.
    cam.K(0, 2) = 0.5 * (width - 1) + rng.Uniform(-0.005, 0.005) * width;
    cam.K(1, 2) = 0.5 * (height - 1) + rng.Uniform(-0.005, 0.005) * height;
    cam.dist = {0, 0, 0, 0, 0};
    // Azimuth from +z (the subject's front) towards +x, half a step off the axes.
    const double azimuth = 2 * M_PI * (i + 0.5) / count;
    const Eigen::Vector3d center(c.x() + ring_radius * std::sin(azimuth), cam_height,
                                 c.z() + ring_radius * std::cos(azimuth));
    LookAt(center, c, &cam);
    rig.cameras.push_back(cam);
  }
  return rig;
}

}  // namespace

Rig MakeRig(const std::string& name, int count, int width, int height, const Scene& scene,
            unsigned seed) {
  if (count < 1) throw Error("rig '" + name + "': needs at least one camera");
  if (width < 16 || height < 16) throw Error("rig '" + name + "': image size too small");
  if (name == "ring") return MakeRingRig(count, width, height, scene, seed);
  if (name == "muybridge-line")
    throw Error("rig 'muybridge-line' is not implemented yet; available: ring");
  throw Error("unknown rig '" + name + "'; available: ring");
}

}  // namespace muybridge::synth
