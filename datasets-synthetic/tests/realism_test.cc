// The realistic preset's camera effects (distortion, motion blur, gain, vignetting, noise),
// frame offsets, and the clean preset's corner accuracy.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/skeleton.h"
#include "muybridge/synth/synth.h"
#include "muybridge/tracking/apriltag.h"

namespace muybridge::synth {
namespace {
namespace fs = std::filesystem;

constexpr double kDeg = M_PI / 180;

fs::path TempDir(const std::string& name) {
  const fs::path p =
      fs::temp_directory_path() / ("muybridge_realism_test_" + std::to_string(::getpid())) / name;
  fs::remove_all(p);
  fs::create_directories(p.parent_path());
  return p;
}

class RemoveTestRoot : public ::testing::Environment {
 public:
  void TearDown() override {
    fs::remove_all(fs::temp_directory_path() /
                   ("muybridge_realism_test_" + std::to_string(::getpid())));
  }
};
const ::testing::Environment* const kRemoveTestRoot =
    ::testing::AddGlobalTestEnvironment(new RemoveTestRoot);

Camera LookingAt(const Eigen::Vector3d& center, const Eigen::Vector3d& target, int w, int h,
                 double f) {
  Camera cam;
  cam.name = "test";
  cam.width = w;
  cam.height = h;
  cam.K << f, 0, 0.5 * (w - 1) + 2.3, 0, f, 0.5 * (h - 1) - 1.7, 0, 0, 1;
  const Eigen::Vector3d z = (target - center).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  cam.R.row(0) = x;
  cam.R.row(1) = y;
  cam.R.row(2) = z;
  cam.t = -cam.R * center;
  return cam;
}

// A free-root board (a flat box) with tags on its front face (+z of the link).
ik::Skeleton Board(const std::vector<Eigen::Vector2d>& where, double size, double width,
                   double height) {
  ik::Skeleton s;
  s.name = "board";
  ik::Joint root;
  root.name = "board";
  root.type = ik::JointType::kFree;
  root.order = "zxy";
  root.limits.assign(3, ik::DofLimit{});
  root.body.center = Eigen::Vector3d(0, 0, -0.025);
  root.body.size = Eigen::Vector3d(width, height, 0.05);
  s.joints.push_back(root);
  for (size_t i = 0; i < where.size(); ++i) {
    ik::Marker m;
    m.tag_id = static_cast<int>(i) + 3;
    m.size = size;
    m.segment = 0;
    m.position = Eigen::Vector3d(where[i].x(), where[i].y(), 0.001);
    m.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(17.0 * i * kDeg, Eigen::Vector3d::UnitZ()));
    s.markers.push_back(m);
  }
  s.Validate("test board");
  return s;
}

// Detected corners against a view's truth: RMS over the visible tags found.
struct Match {
  int found = 0, visible = 0;
  double rms = 0, rms_pinhole = 0;
};
Match Compare(const std::vector<tracking::TagDetection>& dets, const View& view,
              const Camera* pinhole, const ik::Skeleton* s, const Eigen::VectorXd* q) {
  Match m;
  double sq = 0, sq_pin = 0;
  int n = 0;
  std::vector<std::array<Eigen::Vector3d, 4>> corners;
  if (pinhole) corners = ik::MarkerCornersInWorld(*s, ik::ComputeWorldFrames(*s, *q));
  for (size_t t = 0; t < view.tags.size(); ++t) {
    const TagView& tv = view.tags[t];
    if (!tv.visible) continue;
    ++m.visible;
    for (const auto& d : dets) {
      if (d.id != tv.tag) continue;
      ++m.found;
      for (int k = 0; k < 4; ++k) {
        sq +=
            std::pow(d.corners[k].x - tv.px[k].x(), 2) + std::pow(d.corners[k].y - tv.px[k].y(), 2);
        if (pinhole) {
          Eigen::Vector2d px;
          pinhole->Project(corners[t][k], &px);
          sq_pin += std::pow(d.corners[k].x - px.x(), 2) + std::pow(d.corners[k].y - px.y(), 2);
        }
        ++n;
      }
    }
  }
  m.rms = std::sqrt(sq / std::max(1, n));
  m.rms_pinhole = std::sqrt(sq_pin / std::max(1, n));
  return m;
}

// ---- Lenses --------------------------------------------------------------------------------

TEST(RealismTest, RigLensesFollowThePreset) {
  const Scene scene = MakeScene("leg");
  const Rig nominal = MakeRig("ring", 8, 1280, 720, scene, 5);
  const Rig clean = MakeRig("ring", 8, 1280, 720, scene, 5, 1.0, "clean");
  const Rig real = MakeRig("ring", 8, 1280, 720, scene, 5, 1.0, "realistic");
  std::set<double> k1s, fxs;
  for (int c = 0; c < 8; ++c) {
    const double f0 = nominal.cameras[c].K(0, 0);
    EXPECT_EQ(nominal.cameras[c].K(0, 2), clean.cameras[c].K(0, 2));  // same principal points
    for (double d : clean.cameras[c].dist) EXPECT_EQ(d, 0);
    for (const Rig* r : {&clean, &real}) {
      const Camera& cam = r->cameras[c];
      EXPECT_NEAR(cam.K(0, 0), f0, 0.02 * f0 + 1e-9);  // focal length within ±2 %
      EXPECT_NEAR(cam.K(1, 1), cam.K(0, 0), 0.0011 * f0);
      EXPECT_NEAR(cam.K(0, 2), 639.5, 0.005 * 1280 + 1e-9);
      EXPECT_NEAR(cam.K(1, 2), 359.5, 0.005 * 720 + 1e-9);
      EXPECT_EQ(cam.R, nominal.cameras[c].R);
    }
    const Camera& cam = real.cameras[c];
    ASSERT_EQ(cam.dist.size(), 5u);
    EXPECT_GE(cam.dist[0], -0.20);
    EXPECT_LE(cam.dist[0], -0.05);
    EXPECT_GE(cam.dist[1], 0);
    EXPECT_LE(cam.dist[1], 0.4 * -cam.dist[0] + 1e-12);
    EXPECT_LE(std::abs(cam.dist[2]), 5e-4);
    EXPECT_LE(std::abs(cam.dist[3]), 5e-4);
    k1s.insert(cam.dist[0]);
    fxs.insert(cam.K(0, 0));
  }
  EXPECT_EQ(k1s.size(), 8u);  // every camera its own lens
  EXPECT_EQ(fxs.size(), 8u);
}

// Every realistic lens of the wide line rig can be inverted over its whole image: each image
// corner undistorts to a ray that projects back onto it (within 0.05 px). With seed 2, the
// standard take's cam02 drew k1 = -0.17 at f = 699 px, a model that folds back before the
// image corner (the renderer refused the take), until MakeCamera scaled such draws down.
// Longer takes have longer tracks and wider fields (f = 500 px at 1.5 s).
TEST(RealismTest, LineRigLensesInvertOverTheWholeImage) {
  SceneOptions travel;
  travel.travel = true;  // as synth makes it for the line rig
  const Scene scene = MakeScene("horse-gallop", travel);
  for (unsigned seed = 0; seed < 6; ++seed)
    for (double duration_s : {1.0, 1.25, 1.5}) {
      const Rig rig =
          MakeRig("muybridge-line", 12, 1280, 720, scene, seed, duration_s, "realistic");
      for (const Camera& cam : rig.cameras) {
        EXPECT_GE(cam.dist[0], -0.20);
        EXPECT_LT(cam.dist[0], 0);
        EXPECT_GE(cam.dist[1], 0);
        double K[9];
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) K[3 * r + c] = cam.K(r, c);
        for (double x : {-0.5, 1279.5})
          for (double y : {-0.5, 719.5}) {
            const Eigen::Vector2d n = cam.PixelToNormalized({x, y});
            double u = 0, v = 0;
            DistortAndProject(K, cam.dist.data(), static_cast<int>(cam.dist.size()), n.x(), n.y(),
                              &u, &v);
            EXPECT_NEAR(u, x, 0.05) << "seed " << seed << " " << duration_s << " s " << cam.name;
            EXPECT_NEAR(v, y, 0.05) << "seed " << seed << " " << duration_s << " s " << cam.name;
          }
      }
    }
}

// A rendered tag's detected corners land on the distorted truth projection (what
// Camera::Project, hence truth/tracks2d.csv, gives), not on the pinhole one.
TEST(RealismTest, DistortedRenderMatchesDistortedTruth) {
  const ik::Skeleton board =
      Board({{-0.55, 0.3}, {0.55, 0.3}, {-0.55, -0.3}, {0.55, -0.3}, {0, 0}, {-0.3, 0.05}}, 0.12,
            1.4, 0.85);
  Renderer renderer(board, RenderOptions{});
  Eigen::VectorXd q = Eigen::VectorXd::Zero(6);
  q << 0, 1.0, 0, 0, 0, 0;
  Camera cam = LookingAt({0.0, 1.0, 1.6}, {0, 1, 0}, 800, 600, 560);
  const Camera pinhole = cam;
  cam.dist = {-0.19, 0.05, 2e-4, -3e-4, 0};
  const View view = renderer.Render(q, cam);
  ASSERT_EQ(view.linear.cols, 800);
  ASSERT_EQ(view.linear.rows, 600);
  tracking::DetectorOptions dopt;
  dopt.linearize_srgb = true;
  tracking::AprilTagDetector detector(dopt);
  const auto dets = detector.Detect(FinishFrame(view.linear, "clean", 0, 0, 0));
  const Match m = Compare(dets, view, &pinhole, &board, &q);
  std::printf(
      "distorted render: %d/%d tags, corner RMS %.3f px to the distorted truth, %.2f px "
      "to the pinhole projection\n",
      m.found, m.visible, m.rms, m.rms_pinhole);
  EXPECT_EQ(m.visible, 6);
  EXPECT_EQ(m.found, 6);
  // The bilinear resampling softens edges a little: 0.25 px (sharp pinhole renders: 0.15).
  EXPECT_LE(m.rms, 0.25);
  // The corner tags sit where k1 = -0.19 moves points by several pixels.
  EXPECT_GT(m.rms_pinhole, 3.0);
  // The distorted frame has no empty border: its corners show the backdrop/ground, which
  // is never black.
  EXPECT_GT(view.linear.at<float>(0, 0), 0.02f);
  EXPECT_GT(view.linear.at<float>(599, 799), 0.02f);
}

// The backdrop stands behind the subject: with it, every camera of either rig still sees
// the subject's tags (a wall in front of them would occlude every tag in the z-buffer).
TEST(RealismTest, BackdropStandsBehindTheSubject) {
  SceneOptions so;
  so.travel = true;
  const Scene scene = MakeScene("leg", so);
  for (const std::string rig_name : {"muybridge-line", "ring"}) {
    const Rig rig = MakeRig(rig_name, 4, 320, 240, scene, 0, 0.5, "realistic");
    RenderOptions ro;
    ro.backdrop = MakeBackdrop(rig_name, rig);
    EXPECT_NE(ro.backdrop.shape, Backdrop::Shape::kNone);
    Renderer with(scene.subject, ro), without(scene.subject, RenderOptions{});
    for (const Camera& cam : rig.cameras) {
      const Eigen::VectorXd q = scene.pose_at(0.25);
      const View a = with.Render(q, cam), b = without.Render(q, cam);
      int seen = 0;
      for (size_t t = 0; t < a.tags.size(); ++t) {
        EXPECT_EQ(a.tags[t].visible, b.tags[t].visible) << rig_name << " " << cam.name;
        seen += b.tags[t].unoccluded;
      }
      EXPECT_GT(seen, 0) << rig_name << " " << cam.name;
      EXPECT_GT(cv::norm(a.linear, b.linear, cv::NORM_L1), 0);  // the wall is drawn
    }
  }
}

// ---- Sensor --------------------------------------------------------------------------------

TEST(RealismTest, GainVignettingAndNoiseRanges) {
  std::set<double> gains;
  for (int c = 0; c < 24; ++c) {
    const CameraResponse r = PresetResponse("realistic", 3, c);
    EXPECT_GE(r.gain, 0.9);
    EXPECT_LE(r.gain, 1.1);
    EXPECT_EQ(r.vignetting, 0.2);
    EXPECT_EQ(r.read_noise, 2.0);
    gains.insert(r.gain);
    const CameraResponse clean = PresetResponse("clean", 3, c);
    EXPECT_EQ(clean.gain, 1);
    EXPECT_EQ(clean.vignetting, 0);
    EXPECT_EQ(clean.read_noise + clean.full_well, 0);
  }
  EXPECT_EQ(gains.size(), 24u);
  EXPECT_EQ(PresetResponse("realistic", 3, 4).gain, PresetResponse("realistic", 3, 4).gain);
  EXPECT_NE(PresetResponse("realistic", 3, 4).gain, PresetResponse("realistic", 4, 4).gain);

  // Noise-free: the centre shows gain·L, the corners 0.8·gain·L (vignetting 20 %).
  CameraResponse r;
  r.gain = 1.07;
  r.vignetting = 0.2;
  const cv::Mat lin(201, 301, CV_32F, cv::Scalar(0.4));
  const cv::Mat img = FinishFrame(lin, r, 0, 0, 0);
  auto decoded = [&](int y, int x) { return SrgbDecode(img.at<uint8_t>(y, x) / 255.0); };
  // One 8-bit step near 0.4 linear is 0.4 % of the level.
  EXPECT_NEAR(decoded(100, 150), 0.4 * 1.07, 0.004);
  for (auto [y, x] : {std::pair{0, 0}, {0, 300}, {200, 0}, {200, 300}})
    EXPECT_NEAR(decoded(y, x), 0.8 * 0.4 * 1.07, 0.004);
  EXPECT_NEAR(decoded(0, 150), (1 - 0.2 * 100.0 * 100 / (150.0 * 150 + 100.0 * 100)) * 0.428,
              0.004);

  // Shot noise grows with the signal; read noise alone is σ = 2 grey levels.
  CameraResponse noisy;
  noisy.read_noise = 2;
  noisy.full_well = 4000;
  auto sd = [&](float level, const CameraResponse& resp) {
    cv::Scalar mean, dev;
    cv::meanStdDev(FinishFrame(cv::Mat(200, 200, CV_32F, cv::Scalar(level)), resp, 1, 2, 3), mean,
                   dev);
    return dev[0];
  };
  CameraResponse read_only;
  read_only.read_noise = 2;
  EXPECT_NEAR(sd(0.5f, read_only), 2.0, 0.1);  // 40000 samples: ±0.1 is > 10 σ
  const double bright = sd(0.8f, noisy), dark = sd(0.01f, noisy);
  std::printf("noise sigma (grey levels): %.2f at linear 0.8, %.2f at 0.01, read only %.2f\n",
              bright, dark, sd(0.8f, read_only));
  // Shot noise σ_L = sqrt(L / 4000) in linear light, through the sRGB curve's slope (0.50
  // at L = 0.8, 6.45 at 0.01, per unit): 1.80 and 2.60 grey levels, with the read noise
  // sqrt(4 + s²) = 2.69 and 3.28. (In encoded levels dark areas are the noisier.)
  EXPECT_NEAR(bright, 2.69, 0.12);
  EXPECT_NEAR(dark, 3.28, 0.15);
}

// ---- Motion blur ---------------------------------------------------------------------------

// The width (pixels) over which row `y` of a rendered frame climbs from the board's dark
// face to the white tag area, between 20 % and 80 % of the step.
int EdgeWidth(const cv::Mat& lin, int y, float lo, float hi) {
  int n = 0;
  for (int x = 0; x < lin.cols; ++x) {
    const float v = lin.at<float>(y, x);
    n += v > lo + 0.2f * (hi - lo) && v < lo + 0.8f * (hi - lo) ? 1 : 0;
  }
  return n;
}

TEST(RealismTest, MovingEdgeIsSmearedOnlyWithAnExposure) {
  // A plain white plate (a board with albedo 0.8 and no tags) moving sideways at 12 m/s.
  ik::Skeleton s = Board({}, 0.1, 0.3, 0.3);
  RenderOptions ro;
  ro.segment_albedo = {0.8};
  Renderer renderer(s, ro);
  const Camera cam = LookingAt({0, 1, 3}, {0, 1, 0}, 320, 240, 400);
  const double speed = 36, exposure = 1e-3;  // 3 x a gallop, to see it at 320 px
  auto pose = [&](double t) {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(6);
    q << speed * t, 1.0, 0, 0, 0, 0;
    return q;
  };
  std::vector<Eigen::VectorXd> instants;
  for (int k = 0; k < 9; ++k) instants.push_back(pose(exposure * ((k + 0.5) / 9 - 0.5)));
  const View sharp = renderer.Render(pose(0), cam);
  const View blurred = renderer.Render(pose(0), cam, instants);
  // 36 mm at 3 m with f = 400 px: 4.8 px of travel.
  double mn, mx;
  cv::minMaxLoc(sharp.linear, &mn, &mx);
  const int y = 120;
  const int w_sharp = EdgeWidth(sharp.linear, y, static_cast<float>(mn), static_cast<float>(mx));
  const int w_blur = EdgeWidth(blurred.linear, y, static_cast<float>(mn), static_cast<float>(mx));
  std::printf("edge pixels between 20 and 80 %%: sharp %d, blurred %d\n", w_sharp, w_blur);
  EXPECT_LE(w_sharp, 2);  // two edges, anti-aliased over at most one pixel each
  EXPECT_GE(w_blur, 4);   // 4.8 px of travel: each edge's 20-80 % ramp is about 3 px
  // The truth is the mid-exposure pose's in both.
  ASSERT_EQ(sharp.tags.size(), blurred.tags.size());
  // Blur keeps the light: the image's total stays within 0.5 %.
  EXPECT_NEAR(cv::sum(blurred.linear)[0], cv::sum(sharp.linear)[0],
              0.005 * cv::sum(sharp.linear)[0]);
  // And the row's profile is the average of the instants' (linear light): the blurred
  // frame lies between the frames of the first and last instant everywhere.
  const View first = renderer.Render(instants.front(), cam);
  const View last = renderer.Render(instants.back(), cam);
  cv::Mat lo, hi;
  cv::min(first.linear, last.linear, lo);
  cv::max(first.linear, last.linear, hi);
  EXPECT_LE(cv::norm(cv::max(lo - blurred.linear, 0), cv::NORM_INF), 0.02);
  EXPECT_LE(cv::norm(cv::max(blurred.linear - hi, 0), cv::NORM_INF), 0.02);
}

// ---- Offsets -------------------------------------------------------------------------------

TEST(RealismTest, OffsetsShiftVideoOnlyAndTruthStaysInTruthFrames) {
  SynthOptions o;
  o.scene = "leg";
  o.cameras = 3;
  o.frames = 6;
  o.width = 160;
  o.height = 120;
  o.preset = "clean";
  o.seed = 11;
  o.offsets = 2;
  o.out = TempDir("offsets");
  Synthesize(o, nullptr);
  const auto off = ReadJsonFile(o.out / "truth" / "offsets.json");
  ASSERT_EQ(off.size(), 3u);
  std::map<std::string, int> offset;
  bool any = false;
  for (const auto& [cam, v] : off.items()) {
    offset[cam] = v.get<int>();
    EXPECT_LE(std::abs(offset[cam]), 2);
    any |= offset[cam] != 0;
  }
  ASSERT_TRUE(any) << "seed 11 should draw at least one non-zero offset";

  // Video frame i of camera c is the scene at truth frame i + offset_c.
  const Rig rig = ReadRig(o.out / "truth" / "cameras.json");
  const Scene scene = MakeScene("leg");
  RenderOptions ro;
  ro.backdrop = MakeBackdrop("ring", rig);
  Renderer renderer(scene.subject, ro);
  std::map<std::pair<int, std::string>, int> rows;  // (frame, camera) -> rows
  const CsvTable tracks = ReadCsvFile(o.out / "truth" / "tracks2d.csv");
  for (const auto& r : tracks.rows) ++rows[{std::stoi(r[0]), r[1]}];
  for (int c = 0; c < 3; ++c) {
    const Camera& cam = rig.cameras[c];
    for (int i = 0; i < o.frames; i += 2) {
      const int f = i + offset[cam.name];
      char name[16];
      std::snprintf(name, sizeof(name), "%06d.png", i);
      const cv::Mat png =
          cv::imread((o.out / "video" / cam.name / name).string(), cv::IMREAD_GRAYSCALE);
      const cv::Mat want =
          FinishFrame(renderer.Render(scene.pose_at(f / o.fps), cam).linear, "clean", 0, c, i);
      EXPECT_EQ(cv::norm(png, want, cv::NORM_INF), 0) << cam.name << " frame " << i;
    }
    // Truth rows exist for the truth frames the video shows, and only those.
    for (int f = 0; f < o.frames; ++f) {
      const int i = f - offset[cam.name];
      const int want =
          i >= 0 && i < o.frames ? 5 * static_cast<int>(scene.subject.markers.size()) : 0;
      EXPECT_EQ((rows[{f, cam.name}]), want) << cam.name << " truth frame " << f;
    }
  }
  // calib/ stays in sync and truth/motion.csv in truth frames.
  EXPECT_EQ(ReadCsvFile(o.out / "truth" / "motion.csv").rows.size(), 6u);
}

// ---- Clean acceptance ----------------------------------------------------------------------

// Issue 3: on the clean preset, detected tag corners agree with the truth projections to
// 0.15 px RMS for tags at least 30 px across (the detector on the take's PNG frames).
TEST(RealismTest, CleanCornersMatchTruth) {
  SynthOptions o;
  o.scene = "leg";  // the horse's tags are 16-30 px in a 1280 px ring; the leg's are larger
  o.cameras = 4;
  o.frames = 2;
  o.width = 1280;
  o.height = 720;
  o.preset = "clean";
  o.seed = 2;
  o.out = TempDir("clean");
  Synthesize(o, nullptr);
  const TakeInfo info = ReadTakeInfo(o.out);
  const CsvTable tracks = ReadCsvFile(o.out / "truth" / "tracks2d.csv");
  // (frame, camera, tag) -> corners 0-3, for visible views.
  std::map<std::tuple<int, std::string, int>, std::array<Eigen::Vector2d, 4>> truth;
  for (const auto& r : tracks.rows) {
    if (r[6] != "1" || r[3] == "-1") continue;
    truth[{std::stoi(r[0]), r[1], std::stoi(r[2])}][std::stoi(r[3])] =
        Eigen::Vector2d(std::stod(r[4]), std::stod(r[5]));
  }
  tracking::DetectorOptions dopt;
  dopt.linearize_srgb = true;
  tracking::AprilTagDetector detector(dopt);
  double sq = 0, sq_all = 0;
  int n = 0, n_all = 0, big_views = 0, big_found = 0;
  for (const auto& cam : info.cameras) {
    FrameSource src(o.out / "video", cam);
    cv::Mat grey;
    for (int f = 0; src.Next(&grey); ++f) {
      std::map<int, const tracking::TagDetection*> found;
      const auto dets = detector.Detect(grey);
      for (const auto& d : dets) found[d.id] = &d;
      for (const auto& [key, px] : truth) {
        if (std::get<0>(key) != f || std::get<1>(key) != cam) continue;
        double edge = 1e9;
        for (int k = 0; k < 4; ++k) edge = std::min(edge, (px[(k + 1) % 4] - px[k]).norm());
        const bool big = edge >= 30;
        big_views += big;
        auto it = found.find(std::get<2>(key));
        if (it == found.end()) continue;
        big_found += big;
        for (int k = 0; k < 4; ++k) {
          const double e2 = std::pow(it->second->corners[k].x - px[k].x(), 2) +
                            std::pow(it->second->corners[k].y - px[k].y(), 2);
          sq_all += e2;
          ++n_all;
          if (big) {
            sq += e2;
            ++n;
          }
        }
      }
    }
  }
  const double rms = std::sqrt(sq / std::max(1, n)),
               rms_all = std::sqrt(sq_all / std::max(1, n_all));
  std::printf(
      "clean horse, 4 cameras x 2 frames: tags >= 30 px: %d/%d found, corner RMS %.3f px "
      "(%d corners); all visible: RMS %.3f px\n",
      big_found, big_views, rms, n, rms_all);
  EXPECT_GE(big_views, 20);
  EXPECT_GE(big_found, 0.95 * big_views);
  EXPECT_LE(rms, 0.15);
}

}  // namespace
}  // namespace muybridge::synth
