// Tests of the calibration sequence, --no-cameras, contact sheets and the muybridge-line rig.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "muybridge/capture/board.h"
#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/motion.h"
#include "muybridge/synth/synth.h"
#include "muybridge/tracking/apriltag.h"

namespace muybridge::synth {
namespace {
namespace fs = std::filesystem;

fs::path RigsRoot() {
  return fs::temp_directory_path() / ("muybridge_rigs_test_" + std::to_string(::getpid()));
}

fs::path RigsDir(const std::string& name) {
  const fs::path p = RigsRoot() / name;
  fs::remove_all(p);
  fs::create_directories(p.parent_path());
  return p;
}

class RemoveRigsRoot : public ::testing::Environment {
 public:
  void TearDown() override { fs::remove_all(RigsRoot()); }
};
const ::testing::Environment* const kRemoveRigsRoot =
    ::testing::AddGlobalTestEnvironment(new RemoveRigsRoot);

SynthOptions Small(const fs::path& out) {
  SynthOptions o;
  o.scene = "leg";
  o.cameras = 2;
  o.frames = 2;
  o.width = 160;
  o.height = 120;
  o.preset = "clean";
  o.seed = 5;
  o.supersample = 1;
  o.out = out;
  return o;
}

int CountFrames(const fs::path& dir, const std::string& cam) {
  FrameSource src(dir, cam);
  cv::Mat grey;
  int n = 0;
  while (src.Next(&grey)) ++n;
  return n;
}

TEST(CalibTest, NoCamerasLeavesCamerasJsonOutAndWritesTheBoardSequence) {
  const fs::path out = RigsDir("nocams");
  SynthOptions o = Small(out);
  o.no_cameras = true;
  o.calib_frames = 40;
  SynthSummary summary;
  Synthesize(o, &summary);
  EXPECT_FALSE(fs::exists(out / "cameras.json"));
  EXPECT_TRUE(fs::exists(out / "truth" / "cameras.json"));
  EXPECT_GT(summary.calib_s, 0);
  EXPECT_GT(ReadJsonFile(out / "truth" / "timing.json").at("calib_s").get<double>(), 0);
  // calib/board.json round-trips.
  const BoardSpec want = SynthBoardSpec();
  const BoardSpec got = ReadBoard(out / "calib" / "board.json");
  EXPECT_EQ(got.family, want.family);
  EXPECT_EQ(got.rows, want.rows);
  EXPECT_EQ(got.cols, want.cols);
  EXPECT_EQ(got.tag_size, want.tag_size);
  EXPECT_EQ(got.gap, want.gap);
  EXPECT_EQ(got.first_id, want.first_id);
  // The board's ids are not the subject's.
  for (const auto& m : MakeScene("leg").subject.markers) EXPECT_FALSE(got.Contains(m.tag_id));
  // A PNG sequence per camera (clean preset) that FrameSource reads, in sync.
  for (const char* cam : {"cam00", "cam01"}) EXPECT_EQ(CountFrames(out / "calib", cam), 40);
  const auto calib = ReadJsonFile(out / "truth" / "calib.json");
  EXPECT_EQ(calib.at("ground_frames"), nlohmann::json({16, 39}));
  // The last frame is the board at identity, as rendered here through the truth camera.
  {
    const Rig truth = ReadRig(out / "truth" / "cameras.json");
    RenderOptions ropt;
    ropt.supersample = 1;
    ropt.segment_albedo = {kBoardAlbedo};
    Renderer renderer(BoardSkeleton(want), ropt);
    const cv::Mat expect = FinishFrame(
        renderer.Render(Eigen::VectorXd::Zero(6), truth.cameras[1]).linear, "clean", 0, 1, 39);
    const cv::Mat written =
        cv::imread((out / "calib" / "cam01" / "000039.png").string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(written.empty());
    EXPECT_EQ(cv::norm(expect, written, cv::NORM_INF), 0);
  }
  EXPECT_TRUE(fs::exists(out / "truth" / "calib_motion.csv"));
  EXPECT_TRUE(fs::exists(out / "truth" / "calib_tracks2d.csv"));

  // Without --no-cameras the take has cameras.json; without calib_frames no calib/.
  const fs::path plain = RigsDir("plain");
  Synthesize(Small(plain), nullptr);
  EXPECT_TRUE(fs::exists(plain / "cameras.json"));
  EXPECT_FALSE(fs::exists(plain / "calib"));
  // --no-cameras without a calibration sequence would make an unusable take.
  o = Small(RigsDir("refused"));
  o.no_cameras = true;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
}

TEST(CalibTest, RealisticCalibrationIsH264) {
  const fs::path out = RigsDir("realistic");
  SynthOptions o = Small(out);
  o.preset = "realistic";
  o.calib_frames = 40;
  o.cameras = 1;
  Synthesize(o, nullptr);
  EXPECT_TRUE(fs::exists(out / "calib" / "cam00.mp4"));
  EXPECT_EQ(CountFrames(out / "calib", "cam00"), 40);
}

TEST(CalibTest, BoardPathIsSmoothAndEndsAtIdentityOnTheGround) {
  const Scene scene = MakeScene("leg");
  const ik::Skeleton board = BoardSkeleton(SynthBoardSpec());
  const auto path = BoardPath(scene, SynthOptions::kCalibFrames);
  ASSERT_EQ(static_cast<int>(path.size()), SynthOptions::kCalibFrames);
  const int first_ground = SynthOptions::kCalibFrames - SynthOptions::kCalibGroundFrames;
  for (int f = first_ground; f < SynthOptions::kCalibFrames; ++f) {
    const auto world = ik::ComputeWorldFrames(board, path[f]);
    EXPECT_EQ(world[0].R, Eigen::Matrix3d::Identity()) << f;
    EXPECT_EQ(world[0].p, Eigen::Vector3d::Zero()) << f;
  }
  // Moving frames: the tilt from the vertical of the face normal spans at least 40° either
  // way of upright, the normal turns all the way round, and no step jumps (< 10 cm, < 12°).
  double min_tilt = 1e9, max_tilt = -1e9;
  std::vector<bool> octant(8, false);
  for (int f = 0; f < first_ground; ++f) {
    const auto world = ik::ComputeWorldFrames(board, path[f]);
    const Eigen::Vector3d n = world[0].R.col(1);
    const double elevation = std::asin(std::clamp(n.y(), -1.0, 1.0)) * 180 / M_PI;
    min_tilt = std::min(min_tilt, elevation);
    max_tilt = std::max(max_tilt, elevation);
    const double az = std::atan2(n.x(), n.z());
    octant[static_cast<int>(std::floor((az + M_PI) / (M_PI / 4))) % 8] = true;
    if (f > 0) {
      const auto prev = ik::ComputeWorldFrames(board, path[f - 1]);
      EXPECT_LT((world[0].p - prev[0].p).norm(), 0.10) << f;
      const Eigen::AngleAxisd step(prev[0].R.transpose() * world[0].R);
      EXPECT_LT(step.angle() * 180 / M_PI, 12) << f;
    }
  }
  std::printf("board normal elevation %.1f .. %.1f deg\n", min_tilt, max_tilt);
  EXPECT_LE(min_tilt, -25);
  EXPECT_GE(max_tilt, 40);
  for (int k = 0; k < 8; ++k) EXPECT_TRUE(octant[k]) << "azimuth octant " << k;
}

// The board lying at world_from_board = identity: the truth projection of BoardSpec's
// corners (through the truth cameras) matches the tags detected in the rendered frame,
// ids and corner numbering included.
TEST(CalibTest, GroundFrameDetectionsMatchTheBoardAtIdentity) {
  const Scene scene = MakeScene("leg");
  const BoardSpec spec = SynthBoardSpec();
  const ik::Skeleton board = BoardSkeleton(spec);
  const int w = 1280, h = 720;
  const Rig rig = MakeRig("ring", 8, w, h, scene, 0);
  tracking::DetectorOptions dopt;
  dopt.linearize_srgb = true;
  dopt.fit_edges_linear = true;
  tracking::AprilTagDetector detector(dopt);
  RenderOptions ropt;
  ropt.supersample = 3;  // as Synthesize renders by default
  ropt.segment_albedo = {kBoardAlbedo};
  Renderer renderer(board, ropt);
  int cameras_4 = 0, total = 0, truth_visible = 0, corners = 0, over = 0;
  double max_err = 0, sum_sq = 0;
  for (const Camera& cam : rig.cameras) {
    const View view = renderer.Render(Eigen::VectorXd::Zero(6), cam);
    int visible = 0;
    for (const TagView& tv : view.tags) visible += tv.visible ? 1 : 0;
    truth_visible += visible;
    cameras_4 += visible >= 4 ? 1 : 0;
    const cv::Mat grey = FinishFrame(view.linear, "clean", 0, 0, 0);
    int found = 0;
    for (const auto& d : detector.Detect(grey)) {
      ASSERT_TRUE(spec.Contains(d.id)) << "id " << d.id;
      ++found;
      for (int k = 0; k < 4; ++k) {
        Eigen::Vector2d px;
        ASSERT_TRUE(cam.Project(spec.CornerInBoard(d.id, k), &px));
        const double e = std::hypot(d.corners[k].x - px.x(), d.corners[k].y - px.y());
        max_err = std::max(max_err, e);
        ++corners;
        over += e > 0.3 ? 1 : 0;
        sum_sq += e * e;
        // A wrong numbering would be a whole tag edge (> 20 px) off, a wrong board pose
        // or half-pixel convention more than 0.5 px on every tag.
        EXPECT_LE(e, 0.5) << cam.name << " tag " << d.id << " corner " << k;
      }
    }
    total += found;
    std::printf("%s: %d tags visible (truth), %d detected\n", cam.name.c_str(), visible, found);
  }
  const double rms = std::sqrt(sum_sq / std::max(1, corners));
  std::printf(
      "ground board: %d/8 cameras see >= 4 tags, %d detections of %d visible, "
      "corner RMS %.3f px, max %.3f px, %d of %d corners > 0.3 px\n",
      cameras_4, total, truth_visible, rms, max_err, over, corners);
  EXPECT_GE(cameras_4, 6);
  // Refined corners on sharp frames are within 0.3 px (TECHNIQUES.md), but at these
  // grazing views (60° from the normal, cells ~1.3 px tall) the odd corner is not: allow
  // 1 % of them up to 0.5 px. Measured: 1 of 1116 at 0.42 px, RMS 0.07 px.
  EXPECT_LE(over, corners / 100);
  EXPECT_LE(rms, 0.15);
  EXPECT_GE(total, truth_visible / 2);
}

TEST(ContactSheetTest, WritesAGridOfCam00Frames) {
  const fs::path out = RigsDir("sheet_take");
  const fs::path sheet = RigsRoot() / "sheets" / "leg.png";
  SynthOptions o = Small(out);
  o.frames = 8;
  o.contact_sheet = sheet;
  Synthesize(o, nullptr);
  const cv::Mat img = cv::imread(sheet.string(), cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(img.empty());
  // 8 frames: one row of 6 and one of 2, 160x120 each (not scaled), 4 px margins.
  EXPECT_EQ(img.cols, 6 * 160 + 7 * 4);
  EXPECT_EQ(img.rows, 2 * 120 + 3 * 4);
  EXPECT_EQ(ContactSheetSize(8, 160, 120), cv::Size(img.cols, img.rows));
  EXPECT_EQ(ContactSheetFrames(100).size(), 24u);
  EXPECT_EQ(ContactSheetFrames(100)[1], 4);
  // Cell 7 (row 2, column 2) is frame 7 of cam00 below its label.
  const cv::Mat frame =
      cv::imread((out / "video" / "cam00" / "000007.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(frame.empty());
  const cv::Rect lower(0, 40, 160, 80);
  const cv::Mat cell = img(cv::Rect(4 + 160 + 4, 4 + 120 + 4, 160, 120));
  EXPECT_EQ(cv::norm(cell(lower), frame(lower), cv::NORM_INF), 0);
  // No temporary file was left beside it.
  int files = 0;
  for (const auto& e : fs::directory_iterator(sheet.parent_path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
  // A scaled sheet: 1280 wide frames become 320 wide.
  EXPECT_EQ(ContactSheetSize(24, 1280, 720), cv::Size(6 * 320 + 7 * 4, 4 * 180 + 5 * 4));
}

// A scene that travels: the leg, its pelvis carried along +x at `speed` m/s.
Scene Travelling(double speed) {
  Scene scene = MakeScene("leg");
  auto base = scene.pose_at;
  scene.pose_at = [base, speed](double t) {
    Eigen::VectorXd q = base(t);
    q[0] += speed * t;
    return q;
  };
  return scene;
}

// Every sampled path point in front of and inside the image of >= 2 cameras of each line.
void ExpectLinesCoverThePath(const Scene& scene, int count, double duration) {
  const Rig rig = MakeRig("muybridge-line", count, 640, 480, scene, 1, duration);
  ASSERT_EQ(static_cast<int>(rig.cameras.size()), count);
  const int first_line = (count + 1) / 2;
  // The lines face each other: optical axes opposite in the ground plane.
  const Eigen::Vector3d za = rig.cameras.front().R.row(2).transpose();
  const Eigen::Vector3d zb = rig.cameras.back().R.row(2).transpose();
  EXPECT_LT(za.x() * zb.x() + za.z() * zb.z(),
            -0.99 * std::hypot(za.x(), za.z()) * std::hypot(zb.x(), zb.z()));
  for (const Camera& cam : rig.cameras) EXPECT_NEAR(cam.center_in_world().y(), 1.5, 1e-9);
  int worst = 1000;
  for (int i = 0; i <= 100; ++i) {
    const Eigen::Vector3d p = scene.pose_at(duration * i / 100).head<3>();
    int seen[2] = {0, 0};
    for (int c = 0; c < count; ++c) {
      const Camera& cam = rig.cameras[c];
      Eigen::Vector2d px;
      const bool front = (cam.R * p + cam.t).z() > 0.1;
      if (front && cam.Project(p, &px) && px.x() >= 0 && px.y() >= 0 && px.x() <= cam.width - 1 &&
          px.y() <= cam.height - 1)
        ++seen[c < first_line ? 0 : 1];
    }
    EXPECT_GE(seen[0], 2) << "t " << duration * i / 100;
    EXPECT_GE(seen[1], 2) << "t " << duration * i / 100;
    worst = std::min({worst, seen[0], seen[1]});
  }
  std::printf("muybridge-line, %d cameras over %.1f s: each path point seen by >= %d per line\n",
              count, duration, worst);
}

TEST(LineRigTest, EveryPathPointIsSeenByTwoCamerasOfEachLine) {
  ExpectLinesCoverThePath(Travelling(3.0), 8, 2.0);   // a 6 m track
  ExpectLinesCoverThePath(Travelling(8.0), 12, 1.5);  // 12 m, like a gallop
  ExpectLinesCoverThePath(Travelling(3.0), 5, 1.0);   // odd: 3 + 2
  ExpectLinesCoverThePath(MakeScene("leg"), 4, 1.0);  // in place
  EXPECT_THROW(MakeRig("muybridge-line", 3, 640, 480, MakeScene("leg"), 0, 1.0), Error);
  // The synth options accept it.
  SynthOptions o = Small("x");
  o.rig = "muybridge-line";
  o.cameras = 4;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
}

}  // namespace
}  // namespace muybridge::synth
