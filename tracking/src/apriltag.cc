// AprilTag detection: RAII around the apriltag C library, coordinates in OpenCV's pixels.
#include "muybridge/tracking/apriltag.h"

extern "C" {
#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagStandard41h12.h>
}

#include <cmath>
#include <limits>
#include <mutex>
#if defined(__GLIBC__)
#include <malloc.h>
#endif
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "muybridge/capture/io.h"

namespace muybridge::tracking {
namespace {

// The apriltag library puts pixel centres at +0.5; OpenCV at 0 (DESIGN.md §2).
constexpr double kLibraryToOpenCv = -0.5;

struct FamilyFunctions {
  const char* name;
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};

const FamilyFunctions kFamilies[] = {
    {"tag36h11", tag36h11_create, tag36h11_destroy},
    {"tag25h9", tag25h9_create, tag25h9_destroy},
    {"tag16h5", tag16h5_create, tag16h5_destroy},
    {"tagStandard41h12", tagStandard41h12_create, tagStandard41h12_destroy},
};

const FamilyFunctions* FindFamily(const std::string& name) {
  for (const FamilyFunctions& f : kFamilies) {
    if (name == f.name) return &f;
  }
  return nullptr;
}

std::string KnownFamilies() {
  std::string s;
  for (const FamilyFunctions& f : kFamilies) s += (s.empty() ? "" : ", ") + std::string(f.name);
  return s;
}

// Owns one family object (created and destroyed by the family's own functions).
class FamilyHandle {
 public:
  explicit FamilyHandle(const std::string& name) : functions_(FindFamily(name)) {
    if (functions_ == nullptr) {
      throw Error("apriltag: unknown tag family '" + name + "' (known: " + KnownFamilies() + ")");
    }
    family_ = functions_->create();
    if (family_ == nullptr) throw Error("apriltag: cannot create tag family '" + name + "'");
  }
  ~FamilyHandle() {
    if (family_ != nullptr) functions_->destroy(family_);
  }
  FamilyHandle(const FamilyHandle&) = delete;
  FamilyHandle& operator=(const FamilyHandle&) = delete;
  apriltag_family_t* get() const { return family_; }

 private:
  const FamilyFunctions* functions_;
  apriltag_family_t* family_ = nullptr;
};

// sRGB-encoded 8-bit levels to linear light, 8-bit.
const cv::Mat& SrgbToLinearTable() {
  static const cv::Mat table = [] {
    cv::Mat t(1, 256, CV_8U);
    for (int i = 0; i < 256; ++i) {
      const double c = i / 255.0;
      const double lin = c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
      t.at<uint8_t>(i) = cv::saturate_cast<uint8_t>(std::lround(lin * 255.0));
    }
    return t;
  }();
  return table;
}

// The library allocates its working images (a few MB for a whole frame) on every call and
// frees them after. glibc serves blocks that large by mmap, so that each call pays page faults
// for fresh pages, unless its adaptive threshold has risen past them (it has after a run of
// full-frame calls, not when crops come between). Large blocks are kept in the heap for
// reuse: temporal tracking's full-frame passes on the demo take then cost 0.30 s of thread CPU
// instead of 0.54 s; full-frame detection is unchanged. Process-wide, once.
void KeepLargeBlocksInHeap() {
#if defined(__GLIBC__)
  static std::once_flag once;
  std::call_once(once, [] {
    mallopt(M_MMAP_THRESHOLD, 64 << 20);
    mallopt(M_TRIM_THRESHOLD, 256 << 20);
  });
#endif
}

const cv::Mat& Linearized(const cv::Mat& grey, cv::Mat* buffer) {
  cv::LUT(grey, SrgbToLinearTable(), *buffer);
  return *buffer;
}

}  // namespace

bool DetectorOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error != nullptr) *error = m;
    return false;
  };
  if (FindFamily(family) == nullptr) {
    return fail("unknown tag family '" + family + "' (known: " + KnownFamilies() + ")");
  }
  if (!(quad_decimate >= 1.0)) return fail("quad_decimate must be >= 1");
  if (!(quad_sigma >= 0.0)) return fail("quad_sigma must be >= 0");
  if (threads < 1) return fail("threads must be >= 1");
  if (!std::isfinite(min_decision_margin)) return fail("min_decision_margin must be finite");
  if (max_hamming < 0 || max_hamming > 3) return fail("max_hamming must be 0..3");
  return true;
}

struct AprilTagDetector::Impl {
  DetectorOptions options;
  std::unique_ptr<FamilyHandle> family;
  apriltag_detector_t* detector = nullptr;
  cv::Mat linear;  // the linearized frame, reused between calls
  cv::Mat scaled;  // the scaled frame, likewise
  ~Impl() {
    // The detector does not free its families: destroy it first, then the family.
    if (detector != nullptr) apriltag_detector_destroy(detector);
  }
};

AprilTagDetector::AprilTagDetector(const DetectorOptions& options) : impl_(new Impl) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("apriltag detector options: " + error);
  KeepLargeBlocksInHeap();
  impl_->options = options;
  impl_->family = std::make_unique<FamilyHandle>(options.family);
  impl_->detector = apriltag_detector_create();
  if (impl_->detector == nullptr) throw Error("apriltag: cannot create a detector");
  // bits_corrected = max_hamming: the library then decodes up to that many bit errors.
  apriltag_detector_add_family_bits(impl_->detector, impl_->family->get(), options.max_hamming);
  impl_->detector->quad_decimate = static_cast<float>(options.quad_decimate);
  impl_->detector->quad_sigma = static_cast<float>(options.quad_sigma);
  impl_->detector->refine_edges = options.refine_edges;
  impl_->detector->nthreads = options.threads;
}

AprilTagDetector::~AprilTagDetector() = default;

std::vector<TagDetection> AprilTagDetector::Detect(const cv::Mat& grey) const {
  return DetectScaled(grey, 1.0);
}

std::vector<TagDetection> AprilTagDetector::DetectScaled(const cv::Mat& grey, double scale,
                                                         bool other_encoding,
                                                         double quad_decimate) const {
  if (grey.empty()) return {};
  if (grey.type() != CV_8UC1) throw Error("apriltag: Detect needs an 8-bit one-channel image");
  if (!(scale >= 0.25 && scale <= 8))
    throw Error("apriltag: DetectScaled needs a scale in [0.25, 8]");
  // A view of the Mat, rows `step` bytes apart. The library reads the image and does not
  // write into it (it copies before decimating or blurring).
  const DetectorOptions& o = impl_->options;
  const cv::Mat* linear = o.linearize_srgb ? &Linearized(grey, &impl_->linear) : &grey;
  const cv::Mat* input = o.fit_edges_linear && !other_encoding ? &grey : linear;
  if (scale != 1.0) {
    cv::resize(*input, impl_->scaled, cv::Size(), scale, scale,
               scale > 1 ? cv::INTER_LINEAR : cv::INTER_AREA);
    input = &impl_->scaled;
  }
  image_u8_t view{input->cols, input->rows, static_cast<int32_t>(input->step[0]),
                  const_cast<uint8_t*>(input->ptr<uint8_t>(0))};
  if (quad_decimate > 0 && !(quad_decimate >= 1 && quad_decimate <= 8))
    throw Error("apriltag: DetectScaled needs a quad_decimate in [1, 8] (or 0)");
  impl_->detector->quad_decimate =
      static_cast<float>(quad_decimate > 0 ? quad_decimate : o.quad_decimate);
  zarray_t* found = apriltag_detector_detect(impl_->detector, &view);
  // cv::resize puts the centre of scaled pixel x at grey pixel (x + 0.5) / scale - 0.5 (for
  // INTER_AREA at integer factors too).
  auto to_grey = [scale](double library_x) {
    if (scale == 1.0) return library_x + kLibraryToOpenCv;
    return (library_x + kLibraryToOpenCv + 0.5) / scale - 0.5;
  };
  std::vector<TagDetection> out;
  out.reserve(zarray_size(found));
  for (int i = 0; i < zarray_size(found); ++i) {
    apriltag_detection_t* det = nullptr;
    zarray_get(found, i, &det);
    if (det->decision_margin < impl_->options.min_decision_margin ||
        det->hamming > impl_->options.max_hamming) {
      continue;
    }
    TagDetection d;
    d.id = det->id;
    d.decision_margin = det->decision_margin;
    d.hamming = det->hamming;
    for (int k = 0; k < 4; ++k) {
      d.corners[k] = cv::Point2d(to_grey(det->p[k][0]), to_grey(det->p[k][1]));
    }
    d.center = cv::Point2d(to_grey(det->c[0]), to_grey(det->c[1]));
    if (o.fit_edges_linear && FitTagEdges(*linear, &d.corners)) d.center = QuadCenter(d.corners);
    out.push_back(d);
  }
  apriltag_detections_destroy(found);
  return out;
}

namespace {

// Bilinear sample of an 8-bit image; false outside the pixels it can interpolate.
bool Bilinear(const cv::Mat& im, double x, double y, double* v) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= im.cols || y0 + 1 >= im.rows) return false;
  const double fx = x - x0, fy = y - y0;
  const uint8_t* r0 = im.ptr<uint8_t>(y0);
  const uint8_t* r1 = im.ptr<uint8_t>(y0 + 1);
  *v =
      (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
  return true;
}

}  // namespace

bool FitTagEdges(const cv::Mat& linear, std::array<cv::Point2d, 4>* corners, double search_px) {
  if (linear.type() != CV_8UC1) throw Error("apriltag: FitTagEdges needs an 8-bit grey image");
  const std::array<cv::Point2d, 4>& c = *corners;
  const cv::Point2d centre = 0.25 * (c[0] + c[1] + c[2] + c[3]);
  std::array<cv::Vec3d, 4> lines;  // n·x + d = 0, n the unit normal
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d a = c[i], edge = c[(i + 1) % 4] - c[i];
    const double length = std::hypot(edge.x, edge.y);
    if (!(length > 1)) return false;
    cv::Point2d n(edge.y / length, -edge.x / length);
    if (n.dot(a + 0.5 * edge - centre) < 0) n = -n;  // outwards: black square to white border
    const int samples = std::max(16, static_cast<int>(length / 2));
    double sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0;
    int count = 0;
    for (int s = 0; s < samples; ++s) {
      const cv::Point2d p = a + ((1.0 + s) / (samples + 1)) * edge;
      double moment = 0, weight = 0;
      for (double t = -search_px; t <= search_px + 1e-9; t += 0.25) {
        double outer, inner;
        if (!Bilinear(linear, p.x + (t + 1) * n.x, p.y + (t + 1) * n.y, &outer) ||
            !Bilinear(linear, p.x + (t - 1) * n.x, p.y + (t - 1) * n.y, &inner)) {
          continue;
        }
        // Only dark-to-light steps: the inner edges of the black border (towards white
        // data cells) and the outer edge of the white border step the other way.
        const double g = outer - inner;
        if (g <= 0) continue;
        moment += g * g * t;
        weight += g * g;
      }
      if (weight <= 0) continue;
      const cv::Point2d q = p + (moment / weight) * n;
      sx += q.x;
      sy += q.y;
      sxx += q.x * q.x;
      sxy += q.x * q.y;
      syy += q.y * q.y;
      ++count;
    }
    if (count < 4) return false;
    // The line through the points' mean along their principal direction.
    const double mx = sx / count, my = sy / count;
    const double cxx = sxx / count - mx * mx, cxy = sxy / count - mx * my,
                 cyy = syy / count - my * my;
    const double normal_angle = 0.5 * std::atan2(-2 * cxy, cyy - cxx);
    const double nx = std::cos(normal_angle), ny = std::sin(normal_angle);
    lines[i] = cv::Vec3d(nx, ny, -(nx * mx + ny * my));
  }
  std::array<cv::Point2d, 4> fitted;
  for (int k = 0; k < 4; ++k) {
    // Corner k joins edge k-1 (from corner k-1) and edge k (to corner k+1).
    const cv::Vec3d x = lines[(k + 3) % 4].cross(lines[k]);
    if (std::abs(x[2]) < 1e-12) return false;
    fitted[k] = cv::Point2d(x[0] / x[2], x[1] / x[2]);
    if (!(cv::norm(fitted[k] - c[k]) <= search_px + 1)) return false;
  }
  *corners = fitted;
  return true;
}

bool FitKnownTag(const cv::Mat& linear, const cv::Mat& tag_image, int black_cells,
                 std::array<cv::Point2d, 4>* corners, double* margin, int max_errors,
                 double min_contrast, double search_px) {
  if (tag_image.type() != CV_8UC1 || tag_image.rows != tag_image.cols || black_cells < 1 ||
      black_cells > tag_image.cols) {
    throw Error("apriltag: FitKnownTag needs a square 8-bit tag image and its black cells");
  }
  std::array<cv::Point2d, 4> fitted = *corners;
  if (!FitTagEdges(linear, &fitted, search_px) || !FitTagEdges(linear, &fitted, 0.5 * search_px) ||
      !FitTagEdges(linear, &fitted, 2.0)) {
    return false;
  }
  // Tag image cells to image pixels: the black square spans cells first .. first + black
  // (corner 0 bottom-left, y down, as TagImage and the library number them).
  const int n = tag_image.cols;
  const double a = 0.5 * (n - black_cells), b = a + black_cells;
  const std::vector<cv::Point2f> cells_at = {cv::Point2f(a, b), cv::Point2f(b, b),
                                             cv::Point2f(b, a), cv::Point2f(a, a)};
  const std::vector<cv::Point2f> pixels_at(fitted.begin(), fitted.end());
  const cv::Matx33d image_from_cells(cv::getPerspectiveTransform(cells_at, pixels_at));
  std::vector<double> value(n * n);
  double white = 0, black = 0;
  int n_white = 0, n_black = 0;
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) {
      const cv::Vec3d q = image_from_cells * cv::Vec3d(c + 0.5, r + 0.5, 1);
      double v;
      if (!(q[2] > 0) || !Bilinear(linear, q[0] / q[2], q[1] / q[2], &v)) return false;
      value[r * n + c] = v;
      if (tag_image.at<uint8_t>(r, c) > 127) {
        white += v;
        ++n_white;
      } else {
        black += v;
        ++n_black;
      }
    }
  }
  if (n_white == 0 || n_black == 0) return false;
  white /= n_white;
  black /= n_black;
  if (!(white - black >= min_contrast)) return false;
  const double mid = 0.5 * (white + black);
  int errors = 0;
  double smallest = std::numeric_limits<double>::infinity();
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) {
      const bool should_be_white = tag_image.at<uint8_t>(r, c) > 127;
      const double v = value[r * n + c];
      if ((v > mid) != should_be_white) ++errors;
      smallest = std::min(smallest, std::abs(v - mid));
    }
  }
  if (errors > max_errors) return false;
  *corners = fitted;
  if (margin != nullptr) *margin = smallest;
  return true;
}

void SrgbToLinear(const cv::Mat& grey, cv::Mat* linear) {
  cv::LUT(grey, SrgbToLinearTable(), *linear);
}

cv::Point2d QuadCenter(const std::array<cv::Point2d, 4>& c) {
  const cv::Point2d d1 = c[2] - c[0], d2 = c[3] - c[1], w = c[1] - c[0];
  const double den = d1.x * d2.y - d1.y * d2.x;
  if (std::abs(den) < 1e-12) return 0.25 * (c[0] + c[1] + c[2] + c[3]);
  return c[0] + ((w.x * d2.y - w.y * d2.x) / den) * d1;
}

cv::Mat TagImage(const std::string& family, int id) {
  FamilyHandle fam(family);
  if (id < 0 || id >= static_cast<int>(fam.get()->ncodes)) {
    throw Error("apriltag: tag id " + std::to_string(id) + " is not in family " + family + " (0.." +
                std::to_string(fam.get()->ncodes - 1) + ")");
  }
  image_u8_t* im = apriltag_to_image(fam.get(), id);
  if (im == nullptr) throw Error("apriltag: cannot draw tag " + std::to_string(id));
  cv::Mat out(im->height, im->width, CV_8UC1);
  for (int r = 0; r < im->height; ++r) {
    std::copy(im->buf + r * im->stride, im->buf + r * im->stride + im->width, out.ptr<uint8_t>(r));
  }
  image_u8_destroy(im);
  return out;
}

int TagBlackCells(const std::string& family) {
  FamilyHandle fam(family);
  return fam.get()->width_at_border;
}

}  // namespace muybridge::tracking
