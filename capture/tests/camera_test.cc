// Tests of the existing capture code: the camera model against OpenCV, the rig reader's
// errors and the atomic writers.
#include "muybridge/capture/camera.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <random>

#include "muybridge/capture/io.h"
#include "muybridge/capture/take.h"

namespace muybridge {
namespace {
namespace fs = std::filesystem;

// A fresh empty folder under the system temp dir, removed at the end of the test.
class TempDir {
 public:
  explicit TempDir(const std::string& name)
      : path_(fs::temp_directory_path() /
              ("muybridge_capture_test_" + name + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

Camera TestCamera(std::vector<double> dist) {
  Camera cam;
  cam.name = "cam00";
  cam.width = 1280;
  cam.height = 720;
  cam.K << 1105.0, 0, 643.5, 0, 1098.0, 355.25, 0, 0, 1;
  cam.dist = std::move(dist);
  cam.R = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1.0, -0.4).normalized()).toRotationMatrix();
  cam.t = Eigen::Vector3d(0.1, -0.4, 3.0);
  return cam;
}

cv::Mat ToCv(const Eigen::Matrix3d& M) {
  cv::Mat m(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.at<double>(r, c) = M(r, c);
  return m;
}

// Camera::Project agrees with cv::projectPoints for OpenCV's 5- and 8-coefficient models.
TEST(Camera, ProjectMatchesOpenCv) {
  for (const auto& dist :
       std::vector<std::vector<double>>{{-0.2, 0.05, 0.001, -0.0015, 0.01},
                                        {0.18, -0.03, -0.0005, 0.0008, 0.0, 0.01, -0.002, 0.001}}) {
    const Camera cam = TestCamera(dist);
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<cv::Point3d> pts;
    std::vector<Eigen::Vector2d> ours;
    for (int i = 0; i < 200; ++i) {
      const Eigen::Vector3d x(1.2 * u(rng), 0.7 * u(rng), 0.5 * u(rng));
      Eigen::Vector2d px;
      ASSERT_TRUE(cam.Project(x, &px));
      pts.emplace_back(x.x(), x.y(), x.z());
      ours.push_back(px);
    }
    cv::Mat rvec;
    cv::Rodrigues(ToCv(cam.R), rvec);
    const cv::Mat tvec = (cv::Mat_<double>(3, 1) << cam.t.x(), cam.t.y(), cam.t.z());
    std::vector<cv::Point2d> theirs;
    cv::projectPoints(pts, rvec, tvec, ToCv(cam.K), cv::Mat(dist), theirs);
    for (size_t i = 0; i < pts.size(); ++i) {
      // Same formula, so only rounding differs: 1e-9 px.
      EXPECT_NEAR(ours[i].x(), theirs[i].x, 1e-9);
      EXPECT_NEAR(ours[i].y(), theirs[i].y, 1e-9);
    }
  }
}

TEST(Camera, ProjectRejectsPointsBehind) {
  const Camera cam = TestCamera({});
  Eigen::Vector2d px(7, 7);
  const Eigen::Vector3d behind = cam.R.transpose() * (Eigen::Vector3d(0, 0, -1) - cam.t);
  EXPECT_FALSE(cam.Project(behind, &px));
  EXPECT_EQ(px, Eigen::Vector2d(7, 7));
}

// PixelsToNormalized undoes the projection over the whole image of a |k1| = 0.2 lens.
TEST(Camera, PixelsToNormalizedInvertsProjection) {
  const Camera cam = TestCamera({-0.2, 0.04, 0.0008, -0.0006, 0.0});
  std::vector<Eigen::Vector2d> px;
  std::vector<Eigen::Vector2d> normalized;
  for (double y = -0.3; y <= 0.3001; y += 0.05)
    for (double x = -0.55; x <= 0.5501; x += 0.05) {
      const Eigen::Vector3d x_cam(x, y, 1.0);
      Eigen::Vector2d p;
      ASSERT_TRUE(cam.Project(cam.R.transpose() * (x_cam - cam.t), &p));
      px.push_back(p);
      normalized.emplace_back(x, y);
    }
  const auto back = cam.PixelsToNormalized(px);
  ASSERT_EQ(back.size(), px.size());
  for (size_t i = 0; i < px.size(); ++i) {
    // 1e-7 in normalized units is 1e-4 px: far below any tracking error.
    EXPECT_NEAR(back[i].x(), normalized[i].x(), 1e-7) << i;
    EXPECT_NEAR(back[i].y(), normalized[i].y(), 1e-7) << i;
  }
  EXPECT_TRUE(back[5].isApprox(cam.PixelToNormalized(px[5])));
}

void ExpectErrorNaming(const fs::path& file, const std::string& fragment) {
  try {
    ReadRig(file);
    FAIL() << "no error for " << file;
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_EQ(what.rfind(file.string() + ": ", 0), 0u) << what;
    EXPECT_NE(what.find(fragment), std::string::npos) << what;
    EXPECT_EQ(what.find('\n'), std::string::npos) << what;
  }
}

TEST(Rig, ReadErrorsNameTheFile) {
  TempDir dir("rig");
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir.path() / name) << text;
    return dir.path() / name;
  };
  ExpectErrorNaming(write("syntax.json", "{\"cameras\": [ {\"name\": \"cam00\", }"),
                    "malformed JSON");
  ExpectErrorNaming(write("shape.json", "{\"cams\": []}"), "'cameras'");
  ExpectErrorNaming(write("nokey.json", "{\"cameras\": [{\"name\": \"cam00\", \"width\": 10}]}"),
                    "missing key 'height'");
  ExpectErrorNaming(dir.path() / "absent.json", "file not found");
  const std::string good =
      "{\"name\": \"cam00\", \"width\": 1280, \"height\": 720, "
      "\"K\": [[1000,0,640],[0,1000,360],[0,0,1]], \"dist\": [0,0,0,0,0], "
      "\"R\": [[1,0,0],[0,1,0],[0,0,1]], \"t\": [0,0,3]}";
  ExpectErrorNaming(write("twice.json", "{\"cameras\": [" + good + "," + good + "]}"),
                    "appears twice");
  std::string bad_r = good;
  bad_r.replace(bad_r.find("[[1,0,0]"), 8, "[[2,0,0]");
  ExpectErrorNaming(write("notrot.json", "{\"cameras\": [" + bad_r + "]}"), "not a rotation");
  EXPECT_EQ(ReadRig(write("good.json", "{\"cameras\": [" + good + "]}")).cameras.size(), 1u);
}

TEST(Rig, WriteReadRoundTrip) {
  TempDir dir("rig_rt");
  Rig rig;
  rig.cameras.push_back(TestCamera({-0.2, 0.05, 0.001, -0.0015, 0.01}));
  const fs::path path = dir.path() / "cameras.json";
  WriteRig(path, rig);
  const Rig back = ReadRig(path);
  ASSERT_EQ(back.cameras.size(), 1u);
  EXPECT_TRUE(back.cameras[0].K.isApprox(rig.cameras[0].K, 1e-12));
  EXPECT_TRUE(back.cameras[0].R.isApprox(rig.cameras[0].R, 1e-12));
  EXPECT_TRUE(back.cameras[0].t.isApprox(rig.cameras[0].t, 1e-12));
  EXPECT_EQ(back.cameras[0].dist, rig.cameras[0].dist);
}

std::vector<std::string> Listing(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

TEST(Io, WriteFileAtomicLeavesNoTemporary) {
  TempDir dir("atomic");
  const fs::path path = dir.path() / "sub" / "out.json";
  WriteFileAtomic(path, "{}\n");
  WriteFileAtomic(path, "{\"a\": 1}\n");  // overwrite
  EXPECT_EQ(Listing(path.parent_path()), std::vector<std::string>{"out.json"});
  EXPECT_EQ(ReadTextFile(path), "{\"a\": 1}\n");
  // A writer that fails leaves neither the file nor its temporary.
  const fs::path failed = dir.path() / "sub" / "failed.glb";
  EXPECT_THROW(WriteViaTemporary(failed,
                                 [](const fs::path& tmp) {
                                   std::ofstream(tmp) << "half";
                                   throw Error(tmp, "writer failed");
                                 }),
               Error);
  EXPECT_EQ(Listing(path.parent_path()), std::vector<std::string>{"out.json"});
}

// FrameSource::ReadAt gives the frame Next would have given at that index, for an H.264 MP4
// (the frames passed over are decoded, not converted) and for a PNG sequence; asking for a
// frame already passed is an error naming the file, and a frame past the end is false.
TEST(FrameSource, ReadAtMatchesNext) {
  TempDir dir("frames");
  const int kFrames = 8;
  auto frame = [](int i) {
    cv::Mat m(48, 64, CV_8UC3, cv::Scalar::all(20 + 25 * i));
    cv::rectangle(m, cv::Rect(4 * i, 8, 12, 12), cv::Scalar::all(250), cv::FILLED);
    return m;
  };
  {
    fs::create_directories(dir.path() / "video" / "cam01");
    cv::VideoWriter writer((dir.path() / "video" / "cam00.mp4").string(), cv::CAP_FFMPEG,
                           cv::VideoWriter::fourcc('a', 'v', 'c', '1'), 30, cv::Size(64, 48));
    for (int i = 0; i < kFrames; ++i) {
      cv::imwrite((dir.path() / "video" / "cam01" / (std::to_string(100 + i) + ".png")).string(),
                  frame(i));
    }
    if (!writer.isOpened()) GTEST_SKIP() << "OpenCV cannot write H.264 MP4 here";
    for (int i = 0; i < kFrames; ++i) writer.write(frame(i));
  }
  for (const std::string cam : {"cam00", "cam01"}) {
    SCOPED_TRACE(cam);
    std::vector<cv::Mat> all;
    {
      FrameSource src(dir.path() / "video", cam);
      cv::Mat grey;
      while (src.Next(&grey)) all.push_back(grey.clone());
    }
    ASSERT_EQ(static_cast<int>(all.size()), kFrames);
    FrameSource src(dir.path() / "video", cam);
    cv::Mat grey;
    for (int index : {0, 3, 4, 7}) {
      ASSERT_TRUE(src.ReadAt(index, &grey));
      EXPECT_EQ(src.next_index(), index + 1);
      EXPECT_EQ(cv::norm(grey, all[index], cv::NORM_INF), 0) << "frame " << index;
    }
    EXPECT_FALSE(src.ReadAt(kFrames + 2, &grey));
    FrameSource again(dir.path() / "video", cam);
    ASSERT_TRUE(again.ReadAt(5, &grey));
    try {
      again.ReadAt(2, &grey);
      ADD_FAILURE() << "no error for a frame already passed";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(cam), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace muybridge
