// The software renderer: a supersampled z-buffer in linear light, then the camera's
// post-processing and sRGB encoding.
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/synth/synth.h"
#include "muybridge/tracking/apriltag.h"
#include "random.h"

namespace muybridge::synth {
namespace {

// Lighting (linear light): a directional light from above front-left plus ambient.
const Eigen::Vector3d kLightDir = Eigen::Vector3d(0.4, 1.0, 0.6).normalized();
constexpr double kAmbient = 0.45;
constexpr double kDiffuse = 0.55;
// Albedos. Segments are dark, as a mocap suit is, so that a tag's white border stands out
// even on a face in shade (measured: with mid-grey segments, shaded tags' borders merged
// with the segment in linear light and 25 px tags were lost).
constexpr double kSegmentAlbedo[] = {0.10, 0.14, 0.08, 0.12, 0.16, 0.11};
constexpr double kTagWhite = 0.85;
constexpr double kTagBlack = 0.03;
constexpr double kGroundAlbedo = 0.16;
constexpr double kGroundChecker = 0.025;    // ± around kGroundAlbedo
constexpr double kGroundCheckerSize = 0.5;  // metres
constexpr double kBackdrop = 0.08;          // unlit backdrop radiance: a dark wall
// Muybridge's wall: dark boards, white lines and numbers (albedos).
constexpr double kWallAlbedo = 0.12;
constexpr double kWallPaint = 0.8;
constexpr double kWallLineHalfWidth = 0.0125;  // metres: 2.5 cm lines
constexpr double kWallNumberHeight = 0.28;     // metres: the numbers' texture rows
constexpr double kWallNumberTop = 0.12;        // metres below the wall's top
constexpr double kNear = 0.01;                 // metres: quads nearer than this are dropped

double Lighting(const Eigen::Vector3d& normal_in_world) {
  return kAmbient + kDiffuse * std::max(0.0, normal_in_world.dot(kLightDir));
}

// A planar rectangle in the camera frame: centre + a·ax + b·ay, |a| <= hx, |b| <= hy, with
// ax × ay its outward normal.
struct Quad {
  Eigen::Vector3d center, ax, ay;
  double hx = 0, hy = 0;
  float radiance = 0;                // flat quads
  const cv::Mat* texture = nullptr;  // CV_8U, row 0 at +hy; nullptr for flat quads
  float dark = 0, light = 0;         // radiance of texel 0 and 255
};

}  // namespace

bool RenderOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (supersample < 1 || supersample > 8) return fail("supersample must be 1-8");
  if (!(min_edge_px >= 0)) return fail("min_edge_px must be >= 0");
  if (!(max_view_angle_deg > 0 && max_view_angle_deg <= 90))
    return fail("max_view_angle_deg must be in (0, 90]");
  if (!(depth_tolerance_m > 0)) return fail("depth_tolerance_m must be > 0");
  for (double a : segment_albedo)
    if (!(a >= 0 && a <= 1)) return fail("segment_albedo must be in [0, 1]");
  if (backdrop.shape != Backdrop::Shape::kNone &&
      !(backdrop.distance_m > 0 && backdrop.height_m > 0 && backdrop.line_spacing_m > 0.05 &&
        std::abs(backdrop.along.y()) < 1e-9 && std::abs(backdrop.along.norm() - 1) < 1e-9))
    return fail("backdrop: distance, height and line spacing must be > 0, along horizontal unit");
  return true;
}

struct Renderer::Impl {
  ik::Skeleton subject;
  RenderOptions options;
  std::vector<cv::Mat> textures;   // one per marker
  std::vector<double> plate_half;  // half-edge of each marker's white plate, metres
  // The supersampled buffers: radiance (linear) and 1/z_cam (0 where nothing: backdrop).
  std::vector<float> radiance, inv_z;
  int ws = 0, hs = 0;
  Eigen::Matrix3d Ks;  // K on the supersampled grid
  Eigen::Matrix3d Ks_inv;
  // Samples (inclusive) that quads may have changed since the buffers were last the
  // background's; x0 > x1 when none.
  int dirty_x0 = 0, dirty_x1 = -1, dirty_y0 = 0, dirty_y1 = -1;

  // The ground and backdrop do not move: they are rendered once per camera and kept, with
  // their box-filtered image, so that a frame only redraws the samples the subject covers.
  struct Background {
    bool valid = false;
    int width = 0, height = 0, supersample = 0;
    Eigen::Matrix3d K, R;
    Eigen::Vector3d t;
    std::vector<float> radiance, inv_z;
    cv::Mat linear;
    bool Matches(const Camera& cam, int S) const {
      return valid && width == cam.width && height == cam.height && supersample == S &&
             K == cam.K && R == cam.R && t == cam.t;
    }
  } background;

  // A camera with distortion is rendered through an ideal pinhole camera with a wider
  // field, then resampled: map_x/map_y give, for each output pixel, its ideal pixel.
  struct Lens {
    bool valid = false;
    int width = 0, height = 0;
    Eigen::Matrix3d K;
    std::vector<double> dist;
    Camera ideal;
    cv::Mat map_x, map_y;  // CV_32F, output size
    bool Matches(const Camera& cam) const {
      return valid && width == cam.width && height == cam.height && K == cam.K && dist == cam.dist;
    }
  } lens;
  cv::Mat wide;  // the ideal image of a distorted camera, before resampling

  std::map<int, cv::Mat> number_textures;  // the backdrop's numbers, CV_8U, white on black
  const cv::Mat& NumberTexture(int n);
  // Radiance of the backdrop wall seen from `C` along `d` (camera z of d is 1), or false when
  // the ray meets no wall before `max_t`; *t is then untouched.
  bool WallHit(const Eigen::Vector3d& C, const Eigen::Vector3d& d, double max_t, double* t,
               float* radiance);

  void PrepareLens(const Camera& cam);
  void RenderBackground(const Camera& cam);
  void PrepareBuffers(const Camera& cam);
  // Draws the samples X = sx + k·step, Y = sy + l·step of the quad (step 1: all).
  void Draw(const Quad& q, int sx, int sy, int step);
  void BoxFaces(const ik::Box& box, int segment, const Eigen::Matrix3d& cam_from_link_R,
                const Eigen::Vector3d& cam_from_link_p, const Eigen::Matrix3d& world_from_link_R,
                int sx, int sy, int step);
  void DrawPose(const Eigen::VectorXd& dofs, const Camera& cam, int sx, int sy, int step);
  // Box-filters the samples of pixels [x0, x1] x [y0, y1] of `src` into `out`.
  void Downsample(const std::vector<float>& src, int x0, int x1, int y0, int y1,
                  cv::Mat* out) const;
};

Renderer::Renderer(const ik::Skeleton& subject, const RenderOptions& options)
    : impl_(std::make_unique<Impl>()) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("render options: " + why);
  impl_->subject = subject;
  impl_->options = options;
  const int black_cells = tracking::TagBlackCells(subject.tag_family);
  for (const auto& m : subject.markers) {
    impl_->textures.push_back(tracking::TagImage(subject.tag_family, m.tag_id));
    const int cells = impl_->textures.back().cols;
    impl_->plate_half.push_back(0.5 * m.size * cells / black_cells);
  }
}

Renderer::~Renderer() = default;

const cv::Mat& Renderer::Impl::NumberTexture(int n) {
  auto it = number_textures.find(n);
  if (it != number_textures.end()) return it->second;
  const std::string text = std::to_string(n);
  int baseline = 0;
  const cv::Size size = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, 1.0, 2, &baseline);
  cv::Mat tex(32, size.width + 4, CV_8U, cv::Scalar(0));
  cv::putText(tex, text, cv::Point(2, 27), cv::FONT_HERSHEY_SIMPLEX, 1.0, cv::Scalar(255), 2,
              cv::LINE_8);
  return number_textures.emplace(n, tex).first->second;
}

bool Renderer::Impl::WallHit(const Eigen::Vector3d& C, const Eigen::Vector3d& d, double max_t,
                             double* t_out, float* radiance) {
  const Backdrop& b = options.backdrop;
  double best = max_t, s_best = 0, y_best = 0;
  Eigen::Vector3d n_best;
  bool hit = false;
  if (b.shape == Backdrop::Shape::kCorridor) {
    const Eigen::Vector3d across = b.along.cross(Eigen::Vector3d::UnitY());
    for (double side : {1.0, -1.0}) {
      const Eigen::Vector3d n = -side * across;  // faces the track
      const double dn = d.dot(n);
      if (dn >= 0) continue;
      // The wall is the plane n·(x - center) = -distance: the camera's height above it.
      const double height = (C - b.center).dot(n) + b.distance_m;
      if (height <= 0) continue;
      const double t = height / -dn;
      if (t >= best) continue;
      const Eigen::Vector3d h = C + t * d;
      if (h.y() < 0 || h.y() > b.height_m) continue;
      best = t;
      s_best = (h - b.center).dot(b.along) - b.first_line_m;
      y_best = h.y();
      n_best = n;
      hit = true;
    }
  } else if (b.shape == Backdrop::Shape::kCylinder) {
    const double qx = C.x() - b.center.x(), qz = C.z() - b.center.z();
    const double a = d.x() * d.x() + d.z() * d.z();
    const double bb = qx * d.x() + qz * d.z();
    const double c = qx * qx + qz * qz - b.distance_m * b.distance_m;
    if (a > 1e-12 && c < 0) {
      const double t = (-bb + std::sqrt(bb * bb - a * c)) / a;
      const Eigen::Vector3d h = C + t * d;
      if (t > 0 && t < best && h.y() >= 0 && h.y() <= b.height_m) {
        best = t;
        const double hx = h.x() - b.center.x(), hz = h.z() - b.center.z();
        double ang = std::atan2(hz, hx);
        if (ang < 0) ang += 2 * M_PI;
        s_best = b.distance_m * ang;
        y_best = h.y();
        n_best = Eigen::Vector3d(-hx, 0, -hz).normalized();
        hit = true;
      }
    }
  }
  if (!hit) return false;
  double spacing = b.line_spacing_m;
  if (b.shape == Backdrop::Shape::kCylinder) {
    const double round = 2 * M_PI * b.distance_m;
    spacing = round / std::max(1.0, std::round(round / spacing));
  }
  const long line = std::lround(std::floor(s_best / spacing));
  const double u = s_best - line * spacing;  // metres past line `line`
  bool paint = u < kWallLineHalfWidth || u > spacing - kWallLineHalfWidth;
  const double top = b.height_m - kWallNumberTop;
  if (!paint && line >= 0 && y_best <= top && y_best >= top - kWallNumberHeight) {
    const cv::Mat& tex = NumberTexture(static_cast<int>(line));
    const double texel = kWallNumberHeight / tex.rows;
    const int col = static_cast<int>((u - 2 * kWallLineHalfWidth) / texel);
    const int row = static_cast<int>((top - y_best) / texel);
    if (col >= 0 && col < tex.cols && row >= 0 && row < tex.rows)
      paint = tex.at<uint8_t>(row, col) > 127;
  }
  *t_out = best;
  *radiance = static_cast<float>((paint ? kWallPaint : kWallAlbedo) * Lighting(n_best));
  return true;
}

void Renderer::Impl::PrepareLens(const Camera& cam) {
  if (lens.Matches(cam)) {
    // The same lens on another camera: only the pose and the name change.
    lens.ideal.name = cam.name;
    lens.ideal.R = cam.R;
    lens.ideal.t = cam.t;
    return;
  }
  lens.valid = false;
  // The undistorted positions of the output image's outline (pixel edges) bound the field
  // the ideal image must cover.
  std::vector<Eigen::Vector2d> outline;
  const double w = cam.width, h = cam.height;
  for (int i = 0; i <= 64; ++i) {
    const double a = i / 64.0;
    outline.emplace_back(-0.5 + a * w, -0.5);
    outline.emplace_back(-0.5 + a * w, h - 0.5);
    outline.emplace_back(-0.5, -0.5 + a * h);
    outline.emplace_back(w - 0.5, -0.5 + a * h);
  }
  double xmin = 1e9, xmax = -1e9, ymin = 1e9, ymax = -1e9;
  for (const auto& n : cam.PixelsToNormalized(outline)) {
    xmin = std::min(xmin, n.x());
    xmax = std::max(xmax, n.x());
    ymin = std::min(ymin, n.y());
    ymax = std::max(ymax, n.y());
  }
  constexpr double kMargin = 3;  // pixels around the field, for bilinear lookups
  Camera& ideal = lens.ideal;
  ideal = cam;
  ideal.dist.clear();
  const double fx = cam.K(0, 0), fy = cam.K(1, 1);
  ideal.K(0, 1) = 0;
  ideal.K(0, 2) = kMargin - fx * xmin;
  ideal.K(1, 2) = kMargin - fy * ymin;
  ideal.width = static_cast<int>(std::ceil(fx * (xmax - xmin) + 2 * kMargin));
  ideal.height = static_cast<int>(std::ceil(fy * (ymax - ymin) + 2 * kMargin));
  if (ideal.width > 4 * cam.width || ideal.height > 4 * cam.height)
    throw Error("renderer: camera " + cam.name + "'s distortion widens the field too much");
  // The ideal position of every output pixel: cv::undistortPoints (P = K_ideal) on a grid
  // of nodes every kStep pixels, bilinear in between (the map is smooth: for |k1| <= 0.2 at
  // 1280 px the interpolation is off by under 0.01 px).
  constexpr int kStep = 8;
  const int gx = (cam.width - 1 + kStep - 1) / kStep + 1,
            gy = (cam.height - 1 + kStep - 1) / kStep + 1;
  cv::Mat src(gx * gy, 1, CV_64FC2), dst;
  for (int j = 0, i = 0; j < gy; ++j)
    for (int k = 0; k < gx; ++k, ++i) src.at<cv::Vec2d>(i) = cv::Vec2d(k * kStep, j * kStep);
  cv::Mat Kcv(3, 3, CV_64F), Pcv(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      Kcv.at<double>(r, c) = cam.K(r, c);
      Pcv.at<double>(r, c) = ideal.K(r, c);
    }
  const cv::Mat D(1, static_cast<int>(cam.dist.size()), CV_64F,
                  const_cast<double*>(cam.dist.data()));
  cv::undistortPoints(src, dst, Kcv, D, cv::noArray(), Pcv,
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  lens.map_x.create(cam.height, cam.width, CV_32F);
  lens.map_y.create(cam.height, cam.width, CV_32F);
  for (int y = 0; y < cam.height; ++y) {
    const int j = std::min(y / kStep, gy - 2);
    const double b = (y - j * kStep) / static_cast<double>(kStep);
    float* mx = lens.map_x.ptr<float>(y);
    float* my = lens.map_y.ptr<float>(y);
    for (int x = 0; x < cam.width; ++x) {
      const int k = std::min(x / kStep, gx - 2);
      const double a = (x - k * kStep) / static_cast<double>(kStep);
      const cv::Vec2d& p00 = dst.at<cv::Vec2d>(j * gx + k);
      const cv::Vec2d& p01 = dst.at<cv::Vec2d>(j * gx + k + 1);
      const cv::Vec2d& p10 = dst.at<cv::Vec2d>((j + 1) * gx + k);
      const cv::Vec2d& p11 = dst.at<cv::Vec2d>((j + 1) * gx + k + 1);
      const cv::Vec2d p = (1 - b) * ((1 - a) * p00 + a * p01) + b * ((1 - a) * p10 + a * p11);
      mx[x] = static_cast<float>(p[0]);
      my[x] = static_cast<float>(p[1]);
    }
  }
  lens.width = cam.width;
  lens.height = cam.height;
  lens.K = cam.K;
  lens.dist = cam.dist;
  lens.valid = true;
}

void Renderer::Impl::RenderBackground(const Camera& cam) {
  Background& bg = background;
  const size_t n = static_cast<size_t>(ws) * hs;
  bg.radiance.resize(n);
  bg.inv_z.resize(n);
  const Eigen::Matrix3d Rt = cam.R.transpose();
  const Eigen::Vector3d C = cam.center_in_world();
  // World direction of the ray through sample (X, Y), scaled so that its camera z is 1:
  // d = d0 + X·dX + Y·dY; the ground hit is then at camera depth t = -C.y / d.y.
  const Eigen::Vector3d dX = Rt * Ks_inv.col(0), dY = Rt * Ks_inv.col(1), d0 = Rt * Ks_inv.col(2);
  const double inv_cell = 1.0 / kGroundCheckerSize;
  const double light = Lighting(Eigen::Vector3d::UnitY());
  const bool walls = options.backdrop.shape != Backdrop::Shape::kNone;
  for (int Y = 0; Y < hs; ++Y) {
    float* rad = &bg.radiance[static_cast<size_t>(Y) * ws];
    float* iz = &bg.inv_z[static_cast<size_t>(Y) * ws];
    const Eigen::Vector3d row = d0 + Y * dY;
    for (int X = 0; X < ws; ++X) {
      const double dx = row.x() + X * dX.x(), dy = row.y() + X * dX.y(), dz = row.z() + X * dX.z();
      const bool ground = dy < 0 && C.y() > 0;
      const double t_ground = ground ? -C.y() / dy : std::numeric_limits<double>::infinity();
      if (walls) {
        double t = 0;
        float r = 0;
        if (WallHit(C, Eigen::Vector3d(dx, dy, dz), t_ground, &t, &r)) {
          rad[X] = r;
          iz[X] = static_cast<float>(1.0 / t);
          continue;
        }
      }
      if (!ground) {
        rad[X] = static_cast<float>(kBackdrop);
        iz[X] = 0;
        continue;
      }
      const double t = t_ground;
      const double px = C.x() + t * dx, pz = C.z() + t * dz;
      // The checker fades out with distance so that it does not alias near the horizon.
      const double dist = std::sqrt((px - C.x()) * (px - C.x()) + (pz - C.z()) * (pz - C.z()));
      const double fade = std::clamp((14.0 - dist) / 6.0, 0.0, 1.0);
      const long cell = static_cast<long>(std::floor(px * inv_cell)) +
                        static_cast<long>(std::floor(pz * inv_cell));
      const double albedo = kGroundAlbedo + ((cell & 1) ? kGroundChecker : -kGroundChecker) * fade;
      rad[X] = static_cast<float>(albedo * light);
      iz[X] = static_cast<float>(1.0 / t);
    }
  }
  bg.linear.create(cam.height, cam.width, CV_32F);
  Downsample(bg.radiance, 0, cam.width - 1, 0, cam.height - 1, &bg.linear);
  bg.valid = true;
  bg.width = cam.width;
  bg.height = cam.height;
  bg.supersample = options.supersample;
  bg.K = cam.K;
  bg.R = cam.R;
  bg.t = cam.t;
}

void Renderer::Impl::PrepareBuffers(const Camera& cam) {
  const size_t n = static_cast<size_t>(ws) * hs;
  if (!background.Matches(cam, options.supersample)) {
    RenderBackground(cam);
    radiance = background.radiance;
    inv_z = background.inv_z;
  } else if (radiance.size() != n) {
    radiance = background.radiance;
    inv_z = background.inv_z;
  } else {
    for (int Y = dirty_y0; Y <= dirty_y1; ++Y) {
      const size_t a = static_cast<size_t>(Y) * ws + dirty_x0;
      const size_t len = static_cast<size_t>(dirty_x1 - dirty_x0 + 1);
      std::copy_n(&background.radiance[a], len, &radiance[a]);
      std::copy_n(&background.inv_z[a], len, &inv_z[a]);
    }
  }
  dirty_x0 = dirty_y0 = 0;
  dirty_x1 = dirty_y1 = -1;
}

void Renderer::Impl::Downsample(const std::vector<float>& src, int x0, int x1, int y0, int y1,
                                cv::Mat* out) const {
  const int S = options.supersample;
  const float norm = 1.0f / static_cast<float>(S * S);
  for (int y = y0; y <= y1; ++y) {
    float* o = out->ptr<float>(y);
    for (int x = x0; x <= x1; ++x) {
      float sum = 0;
      for (int j = 0; j < S; ++j) {
        const float* row = &src[static_cast<size_t>(y * S + j) * ws + x * S];
        for (int i = 0; i < S; ++i) sum += row[i];
      }
      o[x] = std::min(1.0f, sum * norm);
    }
  }
}

void Renderer::Impl::Draw(const Quad& q, int sx, int sy, int step) {
  const Eigen::Vector3d normal = q.ax.cross(q.ay);
  if (normal.dot(q.center) >= -1e-9 * q.center.norm()) return;  // back-facing or edge-on
  double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin, ymin = xmin, ymax = -xmin;
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d p =
        q.center + (k & 1 ? q.hx : -q.hx) * q.ax + (k & 2 ? q.hy : -q.hy) * q.ay;
    if (p.z() < kNear) return;
    const Eigen::Vector3d s = Ks * p;
    xmin = std::min(xmin, s.x() / s.z());
    xmax = std::max(xmax, s.x() / s.z());
    ymin = std::min(ymin, s.y() / s.z());
    ymax = std::max(ymax, s.y() / s.z());
  }
  const int x0 = std::max(0, static_cast<int>(std::floor(xmin)) - 1);
  const int x1 = std::min(ws - 1, static_cast<int>(std::ceil(xmax)) + 1);
  const int y0 = std::max(0, static_cast<int>(std::floor(ymin)) - 1);
  const int y1 = std::min(hs - 1, static_cast<int>(std::ceil(ymax)) + 1);
  if (x0 > x1 || y0 > y1) return;
  if (dirty_x0 > dirty_x1) {
    dirty_x0 = x0, dirty_x1 = x1, dirty_y0 = y0, dirty_y1 = y1;
  } else {
    dirty_x0 = std::min(dirty_x0, x0), dirty_x1 = std::max(dirty_x1, x1);
    dirty_y0 = std::min(dirty_y0, y0), dirty_y1 = std::max(dirty_y1, y1);
  }
  // plane_from_sample: (a, b, 1)/z = H·(X, Y, 1), with M = [ax ay center].
  Eigen::Matrix3d M;
  M.col(0) = q.ax;
  M.col(1) = q.ay;
  M.col(2) = q.center;
  const Eigen::Matrix3d H = M.inverse() * Ks_inv;
  // A hair of slack so that samples on an edge shared by two faces never fall between.
  const double hx = q.hx * (1 + 1e-9), hy = q.hy * (1 + 1e-9);
  const int tex_n = q.texture ? q.texture->cols : 0;
  // A quad wins ties with what was drawn before it in its own plane (the ground under a
  // board lying on it, a plate under its tags): its 1/z only has to come within a relative
  // 1e-6 (5 µm at 5 m) of the nearest so far.
  constexpr double tie = 1 - 1e-6;
  const int Y_first = y0 + ((sy - y0) % step + step) % step;
  const int X_first = x0 + ((sx - x0) % step + step) % step;
  for (int Y = Y_first; Y <= y1; Y += step) {
    const Eigen::Vector3d row = H.col(1) * Y + H.col(2);
    float* rad = &radiance[static_cast<size_t>(Y) * ws];
    float* iz = &inv_z[static_cast<size_t>(Y) * ws];
    for (int X = X_first; X <= x1; X += step) {
      const double c = row.z() + H(2, 0) * X;
      if (c <= 0 || c <= tie * iz[X]) continue;
      const double a = (row.x() + H(0, 0) * X) / c;
      const double b = (row.y() + H(1, 0) * X) / c;
      if (std::abs(a) > hx || std::abs(b) > hy) continue;
      iz[X] = static_cast<float>(c);
      if (!q.texture) {
        rad[X] = q.radiance;
        continue;
      }
      const int col = std::clamp(static_cast<int>((a + q.hx) / (2 * q.hx) * tex_n), 0, tex_n - 1);
      const int r = std::clamp(static_cast<int>((q.hy - b) / (2 * q.hy) * tex_n), 0, tex_n - 1);
      const uint8_t texel = q.texture->at<uint8_t>(r, col);
      rad[X] = q.dark + (q.light - q.dark) * (texel / 255.0f);
    }
  }
}

void Renderer::Impl::BoxFaces(const ik::Box& box, int segment, const Eigen::Matrix3d& Rcl,
                              const Eigen::Vector3d& pcl, const Eigen::Matrix3d& Rwl, int sx,
                              int sy, int step) {
  const int n_albedo = static_cast<int>(sizeof(kSegmentAlbedo) / sizeof(kSegmentAlbedo[0]));
  const std::vector<double>& custom = options.segment_albedo;
  const double albedo = static_cast<size_t>(segment) < custom.size()
                            ? custom[segment]
                            : kSegmentAlbedo[segment % n_albedo];
  for (int i = 0; i < 3; ++i) {
    for (int sign : {1, -1}) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
      Eigen::Vector3d n = Eigen::Vector3d::Zero(), ax = Eigen::Vector3d::Zero(),
                      ay = Eigen::Vector3d::Zero();
      n[i] = sign;
      ax[i1] = 1;
      ay[i2] = sign;  // ax × ay = n
      Quad q;
      q.center = Rcl * (box.center + 0.5 * box.size[i] * n) + pcl;
      q.ax = Rcl * ax;
      q.ay = Rcl * ay;
      q.hx = 0.5 * box.size[i1];
      q.hy = 0.5 * box.size[i2];
      q.radiance = static_cast<float>(albedo * Lighting(Rwl * n));
      Draw(q, sx, sy, step);
    }
  }
}

void Renderer::Impl::DrawPose(const Eigen::VectorXd& dofs, const Camera& cam, int sx, int sy,
                              int step) {
  const ik::Skeleton& s = subject;
  if (dofs.size() != s.num_dofs())
    throw Error("renderer: pose has " + std::to_string(dofs.size()) + " DOFs, the subject " +
                std::to_string(s.num_dofs()));
  const auto frames = ik::ComputeWorldFrames(s, dofs);
  for (size_t j = 0; j < s.joints.size(); ++j) {
    if (s.joints[j].body.empty()) continue;
    const Eigen::Matrix3d Rcl = cam.R * frames[j].R;
    const Eigen::Vector3d pcl = cam.R * frames[j].p + cam.t;
    BoxFaces(s.joints[j].body, static_cast<int>(j), Rcl, pcl, frames[j].R, sx, sy, step);
  }
  for (size_t m = 0; m < s.markers.size(); ++m) {
    const ik::Marker& mk = s.markers[m];
    const auto& F = frames[mk.segment];
    const Eigen::Matrix3d seg_from_tag = mk.rotation.toRotationMatrix();
    const Eigen::Matrix3d Rct = cam.R * F.R * seg_from_tag;
    Quad q;
    q.center = cam.R * (F * mk.position) + cam.t;
    q.ax = Rct.col(0);
    q.ay = Rct.col(1);
    q.hx = q.hy = plate_half[m];
    q.texture = &textures[m];
    const double light = Lighting(F.R * seg_from_tag.col(2));
    q.dark = static_cast<float>(kTagBlack * light);
    q.light = static_cast<float>(kTagWhite * light);
    Draw(q, sx, sy, step);
  }
}

View Renderer::Render(const Eigen::VectorXd& dofs, const Camera& camera,
                      const std::vector<Eigen::VectorXd>& exposure) {
  Impl& I = *impl_;
  const ik::Skeleton& s = I.subject;
  if (dofs.size() != s.num_dofs())
    throw Error("renderer: pose has " + std::to_string(dofs.size()) + " DOFs, the subject " +
                std::to_string(s.num_dofs()));
  const int S = I.options.supersample;
  if (static_cast<int>(exposure.size()) > S * S)
    throw Error("renderer: more exposure instants (" + std::to_string(exposure.size()) +
                ") than supersamples per pixel (" + std::to_string(S * S) + ")");
  bool distorted = false;
  for (double k : camera.dist) distorted |= k != 0;
  if (distorted) I.PrepareLens(camera);
  // The camera the z-buffer is rendered through: an ideal pinhole.
  const Camera& cam = distorted ? I.lens.ideal : camera;
  I.ws = cam.width * S;
  I.hs = cam.height * S;
  // Sample (i, j) of pixel (x, y) lies at x + (i + 0.5)/S - 0.5 (OpenCV pixel centres), so
  // sample column X = x·S + i sits at pixel coordinate (X + 0.5)/S - 0.5.
  I.Ks = cam.K;
  I.Ks.row(0) *= S;
  I.Ks.row(1) *= S;
  I.Ks(0, 2) = S * (cam.K(0, 2) + 0.5) - 0.5;
  I.Ks(1, 2) = S * (cam.K(1, 2) + 0.5) - 0.5;
  I.Ks_inv = I.Ks.inverse();
  I.PrepareBuffers(cam);

  if (exposure.empty()) {
    I.DrawPose(dofs, cam, 0, 0, 1);
  } else {
    // Supersample position p = j·S + i shows instant k = p·(S + 1) mod S² (S + 1 is prime
    // to S², so this is a permutation that spreads the instants over the pixel).
    const int n = static_cast<int>(exposure.size());
    for (int p = 0; p < S * S; ++p) {
      const int k = (p * (S + 1)) % (S * S);
      I.DrawPose(exposure[static_cast<size_t>(k) * n / (S * S)], cam, p % S, p / S, S);
    }
  }

  View view;
  cv::Mat& ideal = distorted ? I.wide : view.linear;
  I.background.linear.copyTo(ideal);
  if (I.dirty_x0 <= I.dirty_x1)
    I.Downsample(I.radiance, I.dirty_x0 / S, I.dirty_x1 / S, I.dirty_y0 / S, I.dirty_y1 / S,
                 &ideal);
  if (distorted)
    cv::remap(I.wide, view.linear, I.lens.map_x, I.lens.map_y, cv::INTER_LINEAR,
              cv::BORDER_CONSTANT, cv::Scalar(0));
  const auto frames = ik::ComputeWorldFrames(s, dofs);

  // Truth for every tag.
  const auto corners = ik::MarkerCornersInWorld(s, frames);
  const Eigen::Vector3d cam_center = camera.center_in_world();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double cos_max = std::cos(I.options.max_view_angle_deg * M_PI / 180);
  for (size_t m = 0; m < s.markers.size(); ++m) {
    const ik::Marker& mk = s.markers[m];
    const auto& F = frames[mk.segment];
    TagView tv;
    tv.tag = mk.tag_id;
    std::array<Eigen::Vector3d, 5> pts = {corners[m][0], corners[m][1], corners[m][2],
                                          corners[m][3], F * mk.position};
    bool all_front = true, all_inside = true;
    tv.unoccluded = true;
    for (int k = 0; k < 5; ++k) {
      Eigen::Vector2d px;
      if (!camera.Project(pts[k], &px)) {
        tv.px[k] = Eigen::Vector2d(nan, nan);
        all_front = false;
        tv.unoccluded = false;
        continue;
      }
      tv.px[k] = px;
      // The z-buffer is the ideal pinhole image's: look the point up there (`cam`).
      const Eigen::Vector3d pc = cam.R * pts[k] + cam.t;
      const Eigen::Vector3d ss = I.Ks * pc;
      const long X = std::lround(ss.x() / ss.z()), Y = std::lround(ss.y() / ss.z());
      if (X < 0 || Y < 0 || X >= I.ws || Y >= I.hs) {
        // Outside the ideal field: outside the image too (a distorted projection far out
        // of the field can fold back into the image).
        tv.unoccluded = false;
        all_inside = false;
        continue;
      }
      const float iz = I.inv_z[static_cast<size_t>(Y) * I.ws + X];
      if (pc.z() <= I.options.depth_tolerance_m ||
          iz > 1.0 / (pc.z() - I.options.depth_tolerance_m))
        tv.unoccluded = false;
    }
    tv.in_image = all_front && all_inside;
    for (int k = 0; k < 4 && all_front; ++k)
      if (!(tv.px[k].x() >= 0 && tv.px[k].y() >= 0 && tv.px[k].x() <= camera.width - 1 &&
            tv.px[k].y() <= camera.height - 1))
        tv.in_image = false;
    tv.min_edge_px = 0;
    if (all_front) {
      tv.min_edge_px = std::numeric_limits<double>::infinity();
      for (int k = 0; k < 4; ++k)
        tv.min_edge_px = std::min(tv.min_edge_px, (tv.px[(k + 1) % 4] - tv.px[k]).norm());
    }
    const Eigen::Vector3d normal = F.R * (mk.rotation * Eigen::Vector3d::UnitZ());
    const Eigen::Vector3d to_cam = (cam_center - pts[4]).normalized();
    const double cosang = std::clamp(normal.dot(to_cam), -1.0, 1.0);
    tv.view_angle_deg = std::acos(cosang) * 180 / M_PI;
    tv.facing = cosang >= cos_max;
    tv.visible =
        tv.in_image && tv.unoccluded && tv.facing && tv.min_edge_px >= I.options.min_edge_px;
    view.tags.push_back(tv);
  }
  return view;
}

double SrgbEncode(double v) {
  v = std::clamp(v, 0.0, 1.0);
  return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1 / 2.4) - 0.055;
}

double SrgbDecode(double e) {
  e = std::clamp(e, 0.0, 1.0);
  return e <= 0.04045 ? e / 12.92 : std::pow((e + 0.055) / 1.055, 2.4);
}

namespace {

// Standard normal numbers by table lookup: entry i is the normal quantile of
// (i + 0.5) / 65536, so 16 random bits give one number (tails cut at 4.3 σ; variance 0.9997).
const std::vector<float>& NormalTable() {
  static const std::vector<float> table = [] {
    std::vector<float> t(65536);
    for (int i = 0; i < 65536; ++i) {
      const double p = (i + 0.5) / 65536.0;
      double lo = -6, hi = 6;  // bisection on the normal CDF
      for (int it = 0; it < 48; ++it) {
        const double mid = 0.5 * (lo + hi);
        (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p ? lo : hi) = mid;
      }
      t[i] = static_cast<float>(0.5 * (lo + hi));
    }
    return t;
  }();
  return table;
}

}  // namespace

CameraResponse PresetResponse(const std::string& preset, unsigned seed, int camera) {
  if (preset != "clean" && preset != "realistic")
    throw Error("unknown preset '" + preset + "'; available: clean, realistic");
  CameraResponse r;
  if (preset == "clean") return r;
  SplitMix64 rng(seed, static_cast<uint64_t>(camera), 0, 0x4741494Eull /* "GAIN" */);
  r.gain = rng.Uniform(0.9, 1.1);
  r.vignetting = 0.2;
  r.read_noise = 2.0;
  r.full_well = 4000;
  return r;
}

cv::Mat FinishFrame(const cv::Mat& linear, const CameraResponse& response, unsigned seed,
                    int camera, int frame) {
  if (linear.type() != CV_32F) throw Error("FinishFrame: expected a CV_32F linear image");
  if (!(response.gain > 0 && response.vignetting >= 0 && response.vignetting < 1 &&
        response.read_noise >= 0 && response.full_well >= 0))
    throw Error("FinishFrame: camera response out of range");
  constexpr int kLevels = 65536;  // 16-bit steps of linear light
  // The encoded value (0-255, before rounding) of each linear step.
  static const std::vector<float> lut = [] {
    std::vector<float> t(kLevels);
    for (int i = 0; i < kLevels; ++i)
      t[i] = static_cast<float>(255.0 * SrgbEncode(i / (kLevels - 1.0)));
    return t;
  }();
  const bool noisy = response.read_noise > 0 || response.full_well > 0;
  // The noise of each level, as one Gaussian in the encoded scale: the read noise and the
  // shot noise (σ_L = sqrt(L / full_well) in linear light) carried through the curve's slope.
  // Kept per thread for the last response seen (computing it costs more than a frame's noise).
  thread_local std::vector<float> sigma;
  thread_local double sigma_read = -1, sigma_well = -1;
  if (noisy && (sigma_read != response.read_noise || sigma_well != response.full_well)) {
    sigma_read = response.read_noise;
    sigma_well = response.full_well;
    sigma.resize(kLevels);
    for (int i = 0; i < kLevels; ++i) {
      const double L = i / (kLevels - 1.0);
      double shot = 0;
      if (response.full_well > 0) {
        const double sl = std::sqrt(L / response.full_well);
        shot = 255.0 * (SrgbEncode(std::min(1.0, L + sl)) - SrgbEncode(std::max(0.0, L - sl))) / 2;
      }
      sigma[i] =
          static_cast<float>(std::sqrt(response.read_noise * response.read_noise + shot * shot));
    }
  }
  const std::vector<float>& normal = NormalTable();
  cv::Mat out(linear.size(), CV_8U);
  SplitMix64 rng(seed, static_cast<uint64_t>(camera), static_cast<uint64_t>(frame),
                 0x4E4F495345ull /* "NOISE" */);
  uint64_t bits = 0;
  int left = 0;
  // Vignetting: a radial fall-off about the image centre, 1 - v·r²/r_corner².
  const double cx = 0.5 * (linear.cols - 1), cy = 0.5 * (linear.rows - 1);
  const double inv_r2 = 1.0 / (cx * cx + cy * cy + 1e-12);
  const float scale = static_cast<float>(kLevels - 1);
  for (int y = 0; y < linear.rows; ++y) {
    const float* in = linear.ptr<float>(y);
    uint8_t* o = out.ptr<uint8_t>(y);
    const double dy2 = (y - cy) * (y - cy);
    for (int x = 0; x < linear.cols; ++x) {
      float g = static_cast<float>(response.gain);
      if (response.vignetting > 0)
        g *= static_cast<float>(1 - response.vignetting * ((x - cx) * (x - cx) + dy2) * inv_r2);
      const float v = std::clamp(in[x] * g, 0.0f, 1.0f);
      const int level = static_cast<int>(v * scale + 0.5f);
      float e = lut[level];
      if (noisy) {
        if (left == 0) {
          bits = rng.Next();
          left = 4;
        }
        e += sigma[level] * normal[bits & 0xFFFF];
        bits >>= 16;
        --left;
      }
      o[x] = static_cast<uint8_t>(std::clamp(e, 0.0f, 255.0f) + 0.5f);  // rounded
    }
  }
  return out;
}

cv::Mat FinishFrame(const cv::Mat& linear, const std::string& preset, unsigned seed, int camera,
                    int frame) {
  if (preset != "clean" && preset != "realistic")
    throw Error("FinishFrame: unknown preset '" + preset + "'");
  CameraResponse r;
  if (preset == "realistic") r.read_noise = 2.0;
  return FinishFrame(linear, r, seed, camera, frame);
}

}  // namespace muybridge::synth
