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
#include <opencv2/core.hpp>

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
  ~Impl() {
    // The detector does not free its families: destroy it first, then the family.
    if (detector != nullptr) apriltag_detector_destroy(detector);
  }
};

AprilTagDetector::AprilTagDetector(const DetectorOptions& options) : impl_(new Impl) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("apriltag detector options: " + error);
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
  if (grey.empty()) return {};
  if (grey.type() != CV_8UC1) throw Error("apriltag: Detect needs an 8-bit one-channel image");
  // A view of the Mat, rows `step` bytes apart. The library reads the image and does not
  // write into it (it copies before decimating or blurring).
  const cv::Mat& input = impl_->options.linearize_srgb ? Linearized(grey, &impl_->linear) : grey;
  image_u8_t view{input.cols, input.rows, static_cast<int32_t>(input.step[0]),
                  const_cast<uint8_t*>(input.ptr<uint8_t>(0))};
  zarray_t* found = apriltag_detector_detect(impl_->detector, &view);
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
      d.corners[k] = cv::Point2d(det->p[k][0] + kLibraryToOpenCv, det->p[k][1] + kLibraryToOpenCv);
    }
    d.center = cv::Point2d(det->c[0] + kLibraryToOpenCv, det->c[1] + kLibraryToOpenCv);
    out.push_back(d);
  }
  apriltag_detections_destroy(found);
  return out;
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
