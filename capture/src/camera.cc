#include "muybridge/capture/camera.h"

#include <opencv2/calib3d.hpp>

#include "muybridge/capture/io.h"

namespace muybridge {
namespace fs = std::filesystem;

Eigen::Isometry3d Camera::cam_from_world() const {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = t;
  return T;
}

bool Camera::Project(const Eigen::Vector3d& x_in_world, Eigen::Vector2d* px) const {
  return ProjectWorldPoint<double>(*this, x_in_world, px);
}

std::vector<Eigen::Vector2d> Camera::PixelsToNormalized(const std::vector<Eigen::Vector2d>& px) const {
  if (px.empty()) return {};
  std::vector<cv::Point2d> in(px.size()), out;
  for (size_t i = 0; i < px.size(); ++i) in[i] = cv::Point2d(px[i].x(), px[i].y());
  cv::Mat Kcv(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Kcv.at<double>(r, c) = K(r, c);
  cv::Mat D(1, static_cast<int>(dist.size()), CV_64F);
  for (size_t i = 0; i < dist.size(); ++i) D.at<double>(0, static_cast<int>(i)) = dist[i];
  // Enough iterations for |k1| ~ 0.2 lenses to converge well below 0.01 px.
  cv::undistortPoints(in, out, Kcv, dist.empty() ? cv::noArray() : cv::InputArray(D), cv::noArray(),
                      cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 50, 1e-12));
  std::vector<Eigen::Vector2d> res(px.size());
  for (size_t i = 0; i < px.size(); ++i) res[i] = Eigen::Vector2d(out[i].x, out[i].y);
  return res;
}

Eigen::Vector2d Camera::PixelToNormalized(const Eigen::Vector2d& px) const {
  return PixelsToNormalized({px})[0];
}

int Rig::Find(const std::string& name) const {
  for (size_t i = 0; i < cameras.size(); ++i)
    if (cameras[i].name == name) return static_cast<int>(i);
  return -1;
}

static Eigen::Matrix3d ReadMatrix3(const nlohmann::json& j, const char* key, const fs::path& file) {
  Eigen::Matrix3d M;
  const auto rows = JsonGet<std::vector<std::vector<double>>>(j, key, file);
  if (rows.size() != 3) throw Error(file, std::string("'") + key + "' must be 3x3");
  for (int r = 0; r < 3; ++r) {
    if (rows[r].size() != 3) throw Error(file, std::string("'") + key + "' must be 3x3");
    for (int c = 0; c < 3; ++c) M(r, c) = rows[r][c];
  }
  return M;
}

Rig ReadRig(const fs::path& path) {
  const nlohmann::json j = ReadJsonFile(path);
  if (!j.is_object() || !j.contains("cameras") || !j["cameras"].is_array())
    throw Error(path, "expected an object with a 'cameras' array");
  Rig rig;
  for (const auto& c : j["cameras"]) {
    Camera cam;
    cam.name = JsonGet<std::string>(c, "name", path);
    cam.width = JsonGet<int>(c, "width", path);
    cam.height = JsonGet<int>(c, "height", path);
    if (cam.width <= 0 || cam.height <= 0) throw Error(path, "camera '" + cam.name + "' has no size");
    cam.K = ReadMatrix3(c, "K", path);
    cam.dist = c.contains("dist") ? JsonGet<std::vector<double>>(c, "dist", path)
                                  : std::vector<double>{};
    if (!cam.dist.empty() && cam.dist.size() != 4 && cam.dist.size() != 5 && cam.dist.size() != 8)
      throw Error(path, "camera '" + cam.name + "': 'dist' must have 4, 5 or 8 coefficients");
    cam.R = ReadMatrix3(c, "R", path);
    const auto t = JsonGet<std::vector<double>>(c, "t", path);
    if (t.size() != 3) throw Error(path, "camera '" + cam.name + "': 't' must have 3 numbers");
    cam.t = Eigen::Vector3d(t[0], t[1], t[2]);
    if ((cam.R.transpose() * cam.R - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
        cam.R.determinant() < 0)
      throw Error(path, "camera '" + cam.name + "': 'R' is not a rotation");
    if (rig.Find(cam.name) >= 0) throw Error(path, "camera '" + cam.name + "' appears twice");
    rig.cameras.push_back(cam);
  }
  if (rig.cameras.empty()) throw Error(path, "no cameras");
  return rig;
}

void WriteRig(const fs::path& path, const Rig& rig) {
  nlohmann::json j;
  j["cameras"] = nlohmann::json::array();
  for (const auto& cam : rig.cameras) {
    nlohmann::json c;
    c["name"] = cam.name;
    c["width"] = cam.width;
    c["height"] = cam.height;
    c["K"] = {{cam.K(0, 0), cam.K(0, 1), cam.K(0, 2)},
              {cam.K(1, 0), cam.K(1, 1), cam.K(1, 2)},
              {cam.K(2, 0), cam.K(2, 1), cam.K(2, 2)}};
    c["dist"] = cam.dist.empty() ? std::vector<double>{0, 0, 0, 0, 0} : cam.dist;
    c["R"] = {{cam.R(0, 0), cam.R(0, 1), cam.R(0, 2)},
              {cam.R(1, 0), cam.R(1, 1), cam.R(1, 2)},
              {cam.R(2, 0), cam.R(2, 1), cam.R(2, 2)}};
    c["t"] = {cam.t.x(), cam.t.y(), cam.t.z()};
    j["cameras"].push_back(c);
  }
  WriteFileAtomic(path, j.dump(2) + "\n");
}

}  // namespace muybridge
