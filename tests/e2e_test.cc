// End-to-end: runs build/muybridge on a small synthetic leg take and checks the report's
// figures against the foundation issue's acceptance thresholds; then feeds it bad input.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const fs::path kBin = MUYBRIDGE_BIN;
const fs::path kRoot = MUYBRIDGE_E2E_DIR;

struct CommandResult {
  int code = 0;
  std::string out, err;
};

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

CommandResult Muybridge(const std::string& args) {
  static int n = 0;
  const fs::path o = kRoot / ("stdout" + std::to_string(n) + ".txt");
  const fs::path e = kRoot / ("stderr" + std::to_string(n++) + ".txt");
  const std::string cmd = "'" + kBin.string() + "' " + args + " >'" + o.string() + "' 2>'" + e.string() + "'";
  const int status = std::system(cmd.c_str());
  CommandResult r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = Slurp(o);
  r.err = Slurp(e);
  return r;
}

json ReadJson(const fs::path& p) { return json::parse(Slurp(p)); }

int CountLines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

// Files whose names show a temporary (half-written) output.
bool HasTemporaries(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return false;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) return true;
  return false;
}

class EndToEnd : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::error_code ec;
    fs::remove_all(kRoot, ec);
    fs::create_directories(kRoot);
    // A small take: the leg, 6 cameras, 24 frames, realistic preset (H.264 video).
    const CommandResult synth = Muybridge("synth --scene leg --rig ring --cameras 6 --frames 24 --size 1280x720 "
                                "--preset realistic --seed 7 --out '" + (kRoot / "take").string() + "'");
    ASSERT_EQ(synth.code, 0) << synth.err;
    const CommandResult proc = Muybridge("process '" + (kRoot / "take").string() + "' --out '" + (kRoot / "out").string() + "'");
    ASSERT_EQ(proc.code, 0) << proc.out << proc.err;
  }
  static fs::path Take() { return kRoot / "take"; }
  static fs::path Results() { return kRoot / "out" / "take"; }

  // A copy of the take to break.
  static fs::path CopyTake(const std::string& name) {
    const fs::path dst = kRoot / "bad" / name;
    std::error_code ec;
    fs::remove_all(dst, ec);
    fs::create_directories(dst.parent_path());
    fs::copy(Take(), dst, fs::copy_options::recursive);
    return dst;
  }

  // Runs `track` on a broken take: one-line error naming `file`, non-zero exit, no output.
  static void ExpectCleanFailure(const fs::path& take, const std::string& file) {
    const fs::path out = take.string() + "-out";
    std::error_code ec;
    fs::remove_all(out, ec);
    const CommandResult r = Muybridge("track '" + take.string() + "' --out '" + out.string() + "'");
    EXPECT_NE(r.code, 0);
    EXPECT_EQ(CountLines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(file), std::string::npos) << "error does not name " << file << ": " << r.err;
    EXPECT_EQ(r.err.find("terminate"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out / "tracks2d.csv"));
    EXPECT_FALSE(HasTemporaries(out));
    // The same with `process`: it reports the failure and exits non-zero.
    const fs::path pout = take.string() + "-proc";
    fs::remove_all(pout, ec);
    const CommandResult p = Muybridge("process '" + take.string() + "' --out '" + pout.string() + "'");
    EXPECT_NE(p.code, 0);
    const std::string summary = Slurp(pout / "summary.csv");
    EXPECT_NE(summary.find(",failed,"), std::string::npos) << summary;
  }
};

TEST_F(EndToEnd, ReportMeetsFoundationAcceptance) {
  const json r = ReadJson(Results() / "report.json");
  EXPECT_EQ(r["schema"], "muybridge.report/1");
  EXPECT_EQ(r["frames"], 24);
  EXPECT_EQ(r["cameras"], 6);
  // Thresholds of the foundation issue (DESIGN.md §6 definitions).
  EXPECT_GE(r["tracking"]["detection_rate"].get<double>(), 0.95);
  EXPECT_LE(r["triangulation"]["marker_rmse_mm"].get<double>(), 2.0);
  EXPECT_GE(r["ik"]["solved_fraction"].get<double>(), 0.99);
  EXPECT_LE(r["ik"]["joint_angle_rmse_deg"].get<double>(), 1.0);
  EXPECT_LE(r["ik"]["joint_position_rmse_mm"].get<double>(), 10.0);
  EXPECT_TRUE(r["calibration"].is_null());
  EXPECT_TRUE(r["retarget"].is_null());
  for (const char* k : {"decode", "detect", "triangulate", "ik", "export", "total"})
    EXPECT_TRUE(r["timing_s"][k].is_number()) << k;
  EXPECT_TRUE(fs::exists(Results() / "report.html"));
}

TEST_F(EndToEnd, EveryStageWroteItsFiles) {
  for (const char* f : {"tracks2d.csv", "markers3d.csv", "markers.trc", "motion.csv", "motion.mot", "joints3d.csv",
                        "ik_residuals.csv", "clip.glb", "report.json", "report.html", "inputs/take.json",
                        "inputs/subject.json", "inputs/cameras.json"})
    EXPECT_TRUE(fs::exists(Results() / f)) << f;
  const std::string summary = Slurp(kRoot / "out" / "summary.csv");
  EXPECT_EQ(summary.rfind("take,status,reason,", 0), 0u) << summary;
  EXPECT_NE(summary.find("\ntake,ok,"), std::string::npos) << summary;
  EXPECT_TRUE(fs::exists(kRoot / "out" / "summary.html"));
  const std::string motion = Slurp(Results() / "motion.csv");
  EXPECT_EQ(motion.rfind("frame,time,pelvis.tx,pelvis.ty,pelvis.tz,", 0), 0u);
}

TEST_F(EndToEnd, StagesRunOneByOneAndGradientDescentBaseline) {
  const fs::path dir = kRoot / "stages";
  std::error_code ec;
  fs::remove_all(dir, ec);
  ASSERT_EQ(Muybridge("track '" + Take().string() + "' --out '" + dir.string() + "'").code, 0);
  ASSERT_EQ(Muybridge("triangulate '" + dir.string() + "'").code, 0);
  const CommandResult gd = Muybridge("solve '" + dir.string() + "' --solver gradient-descent --fit markers --smooth off");
  ASSERT_EQ(gd.code, 0) << gd.err;
  ASSERT_EQ(Muybridge("report '" + dir.string() + "'").code, 0);
  const json rg = ReadJson(dir / "report.json");
  const json rc = ReadJson(Results() / "report.json");
  EXPECT_EQ(rg["ik"]["solver"], "gradient-descent");
  // Ceres is at least as accurate as the notes' baseline and faster per frame.
  EXPECT_LE(rc["ik"]["joint_angle_rmse_deg"].get<double>(), rg["ik"]["joint_angle_rmse_deg"].get<double>() + 1e-9);
  EXPECT_LT(rc["ik"]["ms_per_frame"].get<double>(), rg["ik"]["ms_per_frame"].get<double>());
  ASSERT_EQ(Muybridge("export '" + dir.string() + "' --format bvh").code, 0);
  EXPECT_TRUE(fs::exists(dir / "clip.bvh"));
  ASSERT_EQ(Muybridge("export '" + dir.string() + "' --format gltf").code, 0);
  EXPECT_TRUE(fs::exists(dir / "clip.gltf"));
}

TEST_F(EndToEnd, MissingVideo) {
  const fs::path t = CopyTake("missing-video");
  fs::remove(t / "video" / "cam01.mp4");
  ExpectCleanFailure(t, "cam01");
}

TEST_F(EndToEnd, ZeroByteVideo) {
  const fs::path t = CopyTake("zero-byte");
  std::ofstream(t / "video" / "cam02.mp4", std::ios::trunc).close();
  ExpectCleanFailure(t, "cam02.mp4");
}

TEST_F(EndToEnd, TruncatedVideo) {
  const fs::path t = CopyTake("truncated");
  const fs::path v = t / "video" / "cam03.mp4";
  fs::resize_file(v, fs::file_size(v) / 3);
  ExpectCleanFailure(t, "cam03.mp4");
}

TEST_F(EndToEnd, RandomBytesVideo) {
  const fs::path t = CopyTake("random-bytes");
  std::mt19937 rng(42);
  std::ofstream out(t / "video" / "cam00.mp4", std::ios::binary | std::ios::trunc);
  for (int i = 0; i < 100000; ++i) out.put(static_cast<char>(rng() & 0xff));
  out.close();
  ExpectCleanFailure(t, "cam00.mp4");
}

TEST_F(EndToEnd, MalformedJson) {
  for (const char* f : {"take.json", "subject.json", "cameras.json"}) {
    const fs::path t = CopyTake(std::string("malformed-") + f);
    std::ofstream(t / f, std::ios::trunc) << "{\"fps\": 60, \"cameras\": [";
    ExpectCleanFailure(t, f);
  }
}

TEST_F(EndToEnd, CameraCountDisagrees) {
  const fs::path t = CopyTake("camera-count");
  json rig = ReadJson(t / "cameras.json");
  rig["cameras"].erase(rig["cameras"].size() - 1);
  std::ofstream(t / "cameras.json", std::ios::trunc) << rig.dump(2);
  ExpectCleanFailure(t, "cameras.json");
}

TEST_F(EndToEnd, MissingVideoFolder) {
  const fs::path t = CopyTake("no-video-folder");
  fs::remove_all(t / "video");
  ExpectCleanFailure(t, "video");
}

TEST_F(EndToEnd, FailedRerunKeepsEarlierOutput) {
  // A good track, then a failing one into the same folder: the earlier output survives.
  const fs::path dir = kRoot / "keep";
  std::error_code ec;
  fs::remove_all(dir, ec);
  ASSERT_EQ(Muybridge("track '" + Take().string() + "' --out '" + dir.string() + "'").code, 0);
  const std::string before = Slurp(dir / "tracks2d.csv");
  const fs::path t = CopyTake("rerun");
  fs::resize_file(t / "video" / "cam04.mp4", 100);
  EXPECT_NE(Muybridge("track '" + t.string() + "' --out '" + dir.string() + "'").code, 0);
  EXPECT_EQ(Slurp(dir / "tracks2d.csv"), before);
  EXPECT_FALSE(HasTemporaries(dir));
}

TEST_F(EndToEnd, HelpAndVersion) {
  EXPECT_EQ(Muybridge("--help").code, 0);
  const CommandResult v = Muybridge("--version");
  EXPECT_EQ(v.code, 0);
  EXPECT_NE(v.out.find("muybridge"), std::string::npos);
  for (const char* sub : {"demo", "synth", "calibrate", "track", "triangulate", "solve", "export", "report", "process"}) {
    const CommandResult h = Muybridge(std::string(sub) + " --help");
    EXPECT_EQ(h.code, 0) << sub;
    EXPECT_GT(h.out.size(), 50u) << sub;
  }
  const CommandResult bad = Muybridge("solve");
  EXPECT_NE(bad.code, 0);
  EXPECT_EQ(CountLines(bad.err), 1) << bad.err;
}

}  // namespace
