// The software renderer: a supersampled z-buffer in linear light, then the camera's
// post-processing and sRGB encoding.
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>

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
constexpr double kNear = 0.01;              // metres: quads nearer than this are dropped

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

  void RenderBackground(const Camera& cam);
  void PrepareBuffers(const Camera& cam);
  void Draw(const Quad& q);
  void BoxFaces(const ik::Box& box, int segment, const Eigen::Matrix3d& cam_from_link_R,
                const Eigen::Vector3d& cam_from_link_p, const Eigen::Matrix3d& world_from_link_R);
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
  for (int Y = 0; Y < hs; ++Y) {
    float* rad = &bg.radiance[static_cast<size_t>(Y) * ws];
    float* iz = &bg.inv_z[static_cast<size_t>(Y) * ws];
    const Eigen::Vector3d row = d0 + Y * dY;
    for (int X = 0; X < ws; ++X) {
      const double dx = row.x() + X * dX.x(), dy = row.y() + X * dX.y(), dz = row.z() + X * dX.z();
      if (dy >= 0 || C.y() <= 0) {
        rad[X] = static_cast<float>(kBackdrop);
        iz[X] = 0;
        continue;
      }
      const double t = -C.y() / dy;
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

void Renderer::Impl::Draw(const Quad& q) {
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
  for (int Y = y0; Y <= y1; ++Y) {
    const Eigen::Vector3d row = H.col(1) * Y + H.col(2);
    float* rad = &radiance[static_cast<size_t>(Y) * ws];
    float* iz = &inv_z[static_cast<size_t>(Y) * ws];
    for (int X = x0; X <= x1; ++X) {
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
                              const Eigen::Vector3d& pcl, const Eigen::Matrix3d& Rwl) {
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
      Draw(q);
    }
  }
}

View Renderer::Render(const Eigen::VectorXd& dofs, const Camera& cam) {
  Impl& I = *impl_;
  const ik::Skeleton& s = I.subject;
  if (dofs.size() != s.num_dofs())
    throw Error("renderer: pose has " + std::to_string(dofs.size()) + " DOFs, the subject " +
                std::to_string(s.num_dofs()));
  const int S = I.options.supersample;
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

  const auto frames = ik::ComputeWorldFrames(s, dofs);
  for (size_t j = 0; j < s.joints.size(); ++j) {
    if (s.joints[j].body.empty()) continue;
    const Eigen::Matrix3d Rcl = cam.R * frames[j].R;
    const Eigen::Vector3d pcl = cam.R * frames[j].p + cam.t;
    I.BoxFaces(s.joints[j].body, static_cast<int>(j), Rcl, pcl, frames[j].R);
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
    q.hx = q.hy = I.plate_half[m];
    q.texture = &I.textures[m];
    const double light = Lighting(F.R * seg_from_tag.col(2));
    q.dark = static_cast<float>(kTagBlack * light);
    q.light = static_cast<float>(kTagWhite * light);
    I.Draw(q);
  }

  View view;
  view.linear = I.background.linear.clone();
  if (I.dirty_x0 <= I.dirty_x1)
    I.Downsample(I.radiance, I.dirty_x0 / S, I.dirty_x1 / S, I.dirty_y0 / S, I.dirty_y1 / S,
                 &view.linear);

  // Truth for every tag.
  const auto corners = ik::MarkerCornersInWorld(s, frames);
  const Eigen::Vector3d cam_center = cam.center_in_world();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double cos_max = std::cos(I.options.max_view_angle_deg * M_PI / 180);
  for (size_t m = 0; m < s.markers.size(); ++m) {
    const ik::Marker& mk = s.markers[m];
    const auto& F = frames[mk.segment];
    TagView tv;
    tv.tag = mk.tag_id;
    std::array<Eigen::Vector3d, 5> pts = {corners[m][0], corners[m][1], corners[m][2],
                                          corners[m][3], F * mk.position};
    bool all_front = true;
    tv.unoccluded = true;
    for (int k = 0; k < 5; ++k) {
      Eigen::Vector2d px;
      if (!cam.Project(pts[k], &px)) {
        tv.px[k] = Eigen::Vector2d(nan, nan);
        all_front = false;
        tv.unoccluded = false;
        continue;
      }
      tv.px[k] = px;
      // The z-buffer is the ideal pinhole image's: look the point up there.
      const Eigen::Vector3d pc = cam.R * pts[k] + cam.t;
      const Eigen::Vector3d ss = I.Ks * pc;
      const long X = std::lround(ss.x() / ss.z()), Y = std::lround(ss.y() / ss.z());
      if (X < 0 || Y < 0 || X >= I.ws || Y >= I.hs) {
        tv.unoccluded = false;
        continue;
      }
      const float iz = I.inv_z[static_cast<size_t>(Y) * I.ws + X];
      if (pc.z() <= I.options.depth_tolerance_m ||
          iz > 1.0 / (pc.z() - I.options.depth_tolerance_m))
        tv.unoccluded = false;
    }
    tv.in_image = all_front;
    for (int k = 0; k < 4 && all_front; ++k)
      if (!(tv.px[k].x() >= 0 && tv.px[k].y() >= 0 && tv.px[k].x() <= cam.width - 1 &&
            tv.px[k].y() <= cam.height - 1))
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

cv::Mat FinishFrame(const cv::Mat& linear, const std::string& preset, unsigned seed, int camera,
                    int frame) {
  if (linear.type() != CV_32F) throw Error("FinishFrame: expected a CV_32F linear image");
  if (preset != "clean" && preset != "realistic")
    throw Error("FinishFrame: unknown preset '" + preset + "'");
  // The encoded value (0-255, before rounding) for 16-bit steps of linear light.
  static const std::vector<float> lut = [] {
    std::vector<float> t(65536);
    for (int i = 0; i < 65536; ++i) t[i] = static_cast<float>(255.0 * SrgbEncode(i / 65535.0));
    return t;
  }();
  cv::Mat out(linear.size(), CV_8U);
  const bool noisy = preset == "realistic";
  constexpr double kNoiseSigma = 2.0;  // grey levels, encoded 0-255 scale
  SplitMix64 rng(seed, static_cast<uint64_t>(camera), static_cast<uint64_t>(frame),
                 0x4E4F495345ull /* "NOISE" */);
  double spare = 0;
  bool have_spare = false;
  for (int y = 0; y < linear.rows; ++y) {
    const float* in = linear.ptr<float>(y);
    uint8_t* o = out.ptr<uint8_t>(y);
    for (int x = 0; x < linear.cols; ++x) {
      const float v = std::clamp(in[x], 0.0f, 1.0f);
      double e = lut[static_cast<int>(v * 65535.0f + 0.5f)];
      if (noisy) {
        double g;
        if (have_spare) {
          g = spare;
        } else {
          rng.Gaussian2(&g, &spare);
        }
        have_spare = !have_spare;
        e += kNoiseSigma * g;
      }
      o[x] = static_cast<uint8_t>(std::clamp(e, 0.0, 255.0) + 0.5);  // rounded
    }
  }
  return out;
}

}  // namespace muybridge::synth
