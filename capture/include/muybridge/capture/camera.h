// The camera model: OpenCV's pinhole with its distortion model, and the pose
// cam_from_world (x_cam = R·x_world + t, metres). Pixels follow OpenCV: the centre of the
// top-left pixel is (0, 0).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

namespace muybridge {

struct Camera {
  std::string name;
  int width = 0;
  int height = 0;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  // OpenCV's coefficients: k1, k2, p1, p2[, k3[, k4, k5, k6]]; empty means none.
  std::vector<double> dist;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // cam_from_world rotation
  Eigen::Vector3d t = Eigen::Vector3d::Zero();      // cam_from_world translation

  Eigen::Isometry3d cam_from_world() const;
  Eigen::Vector3d center_in_world() const { return -R.transpose() * t; }

  // Projects a world point to pixels (with distortion). Returns false when the point is
  // behind the camera (z <= 1e-9); `px` is then untouched.
  bool Project(const Eigen::Vector3d& x_in_world, Eigen::Vector2d* px) const;
  // Pixel to normalized, undistorted image coordinates (x/z, y/z) via cv::undistortPoints.
  Eigen::Vector2d PixelToNormalized(const Eigen::Vector2d& px) const;
  std::vector<Eigen::Vector2d> PixelsToNormalized(const std::vector<Eigen::Vector2d>& px) const;
};

// Applies OpenCV's distortion to normalized coordinates (x, y) = (X/Z, Y/Z), then K.
// Templated so that Ceres can differentiate it. `d` has `nd` coefficients (0, 4, 5 or 8).
template <typename T>
void DistortAndProject(const double* K3x3_rowmajor, const double* d, int nd, const T& x,
                       const T& y, T* u, T* v) {
  T xd = x, yd = y;
  if (nd >= 4) {
    const T r2 = x * x + y * y;
    const T r4 = r2 * r2;
    const T r6 = r4 * r2;
    const double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3];
    const double k3 = nd >= 5 ? d[4] : 0.0;
    T radial = T(1.0) + k1 * r2 + k2 * r4 + k3 * r6;
    if (nd >= 8) radial = radial / (T(1.0) + d[5] * r2 + d[6] * r4 + d[7] * r6);
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
  }
  const double* k = K3x3_rowmajor;
  *u = k[0] * xd + k[1] * yd + k[2];
  *v = k[4] * yd + k[5];
}

// The same with the camera's pose applied: projects a world point given as T.
template <typename T>
bool ProjectWorldPoint(const Camera& cam, const Eigen::Matrix<T, 3, 1>& x_in_world,
                       Eigen::Matrix<T, 2, 1>* px) {
  const Eigen::Matrix<T, 3, 1> x_cam = cam.R.cast<T>() * x_in_world + cam.t.cast<T>();
  if (x_cam.z() <= T(1e-9)) return false;
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> K = cam.K;
  const int nd = static_cast<int>(cam.dist.size()) >= 8 ? 8
                 : static_cast<int>(cam.dist.size()) >= 5 ? 5
                 : static_cast<int>(cam.dist.size()) >= 4 ? 4 : 0;
  T u, v;
  DistortAndProject(K.data(), cam.dist.data(), nd, x_cam.x() / x_cam.z(), x_cam.y() / x_cam.z(),
                    &u, &v);
  (*px) << u, v;
  return true;
}

struct Rig {
  std::vector<Camera> cameras;
  // Index of the camera with this name, or -1.
  int Find(const std::string& name) const;
};

// cameras.json (DESIGN.md §4). Reading validates shapes and names the file on error.
Rig ReadRig(const std::filesystem::path& path);
void WriteRig(const std::filesystem::path& path, const Rig& rig);

}  // namespace muybridge
