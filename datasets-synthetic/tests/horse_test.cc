// The horse-gallop scene: limits, ground, the transverse gallop's footfalls, the ballistic
// suspension and planted hooves.
#include "../src/horse.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/synth/synth.h"
#include "ring_views.h"

namespace muybridge::synth {
namespace {

namespace fs = std::filesystem;

double LowestY(const ik::Skeleton& s, const std::vector<ik::Frame<double>>& f, int j) {
  double lo = 1e9;
  for (const Eigen::Vector3d& c : s.joints[j].body.Corners()) lo = std::min(lo, (f[j] * c).y());
  return lo;
}

// Mass-weighted box centres (uniform density), as the scene defines its centre of mass.
double ComHeight(const ik::Skeleton& s, const Eigen::VectorXd& q) {
  const auto f = ik::ComputeWorldFrames(s, q);
  double sum = 0, mass = 0;
  for (size_t j = 0; j < s.joints.size(); ++j) {
    const double m = s.joints[j].body.size.prod();
    sum += m * (f[j] * Eigen::Vector3d(s.joints[j].body.center)).y();
    mass += m;
  }
  return sum / mass;
}

std::vector<int> Feet(const Scene& scene) {
  std::vector<int> feet;
  for (const auto& n : scene.feet) feet.push_back(scene.subject.Find(n));
  return feet;
}

TEST(HorseTest, IsAHorse) {
  const Scene scene = MakeScene("horse-gallop");
  const ik::Skeleton& s = scene.subject;
  EXPECT_EQ(s.joints[0].type, ik::JointType::kFree);
  ASSERT_EQ(scene.feet.size(), 4u);
  for (int j : Feet(scene)) ASSERT_GE(j, 0);
  for (const char* n : {"thorax", "neck", "head", "lf_shoulder", "lf_elbow", "lf_carpus",
                        "lf_fetlock", "rh_hip", "rh_stifle", "rh_hock", "rh_fetlock"})
    EXPECT_GE(s.Find(n), 0) << n;
  EXPECT_EQ(s.joints[s.Find("lf_shoulder")].type, ik::JointType::kSocket);
  EXPECT_EQ(s.joints[s.Find("rh_hock")].type, ik::JointType::kHinge);
  for (const auto& j : s.joints) EXPECT_NE(j.order, "zxz") << j.name;
  // Withers (top of the thorax) 1.5-1.7 m at touchdown.
  const auto f = ik::ComputeWorldFrames(s, scene.pose_at(0));
  const int thorax = s.Find("thorax");
  double top = -1e9;
  for (const Eigen::Vector3d& c : s.joints[thorax].body.Corners())
    top = std::max(top, (f[thorax] * c).y());
  EXPECT_NEAR(top, 1.6, 0.1);
  // Every segment carries tags; ids 0.. in order; 8-15 cm.
  std::map<int, int> per_segment;
  for (size_t i = 0; i < s.markers.size(); ++i) {
    const ik::Marker& m = s.markers[i];
    EXPECT_EQ(m.tag_id, static_cast<int>(i));
    ++per_segment[m.segment];
    if (m.segment <= 1) {
      EXPECT_GE(m.size, 0.08);
      EXPECT_LE(m.size, 0.15);
    } else {
      EXPECT_GE(m.size, 0.08);
      EXPECT_LE(m.size, 0.15);
    }
    // The plate (10/8 of the tag) lies inside its box face.
    const ik::Box& b = s.joints[m.segment].body;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d corner =
          m.position + m.rotation * (1.25 * ik::Marker::CornerInTag(k, m.size));
      const Eigen::Vector3d d = (corner - b.center).cwiseAbs() - 0.5 * b.size;
      EXPECT_LE(d.maxCoeff(), 0.0011) << "tag " << m.tag_id;
    }
  }
  for (size_t j = 0; j < s.joints.size(); ++j) EXPECT_GE(per_segment[j], 2) << s.joints[j].name;
}

// (1) every DOF within its limits; (2) nothing below the ground; periodic.
TEST(HorseTest, WithinLimitsAndAboveGround) {
  const Scene scene = MakeScene("horse-gallop");
  const ik::Skeleton& s = scene.subject;
  ASSERT_NEAR(scene.period_s, 1 / 2.2, 1e-9);
  double lowest = 1e9;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::VectorXd q = scene.pose_at(scene.period_s * i / 2000.0);
    for (size_t j = 0; j < s.joints.size(); ++j)
      for (size_t d = 0; d < s.joints[j].limits.size(); ++d) {
        const double v = q[s.dof_offset(static_cast<int>(j)) + static_cast<int>(d)];
        EXPECT_GE(v, s.joints[j].limits[d].lower) << s.joints[j].name << " dof " << d;
        EXPECT_LE(v, s.joints[j].limits[d].upper) << s.joints[j].name << " dof " << d;
      }
    const auto f = ik::ComputeWorldFrames(s, q);
    for (size_t j = 0; j < s.joints.size(); ++j)
      lowest = std::min(lowest, LowestY(s, f, static_cast<int>(j)));
  }
  EXPECT_GE(lowest, -0.002);  // tolerance 2 mm
  EXPECT_LE(lowest, 0.005);   // the hooves do come down
  EXPECT_LT((scene.pose_at(0.1) - scene.pose_at(0.1 + scene.period_s)).norm(), 1e-6);
}

// (3) a frame at 60 fps with no hoof down; (4) the transverse gallop's footfall order.
TEST(HorseTest, SuspensionAndTransverseFootfalls) {
  const Scene scene = MakeScene("horse-gallop");
  const ik::Skeleton& s = scene.subject;
  const std::vector<int> feet = Feet(scene);
  auto down = [&](double t, int foot) {
    return LowestY(s, ik::ComputeWorldFrames(s, scene.pose_at(t)), foot) <= scene.contact_height_m;
  };
  int airborne_frames = 0;
  for (int f = 0; f < 60; ++f) {
    bool any = false;
    for (int foot : feet) any = any || down(f / 60.0, foot);
    airborne_frames += any ? 0 : 1;
  }
  EXPECT_GE(airborne_frames, 1);
  // Touchdowns over one stride starting in the air (0.8 stride).
  const int n = 2000;
  std::map<std::string, double> touchdown;
  for (size_t k = 0; k < feet.size(); ++k) {
    bool was = down(0.8 * scene.period_s, feet[k]);
    EXPECT_FALSE(was) << scene.feet[k];
    for (int i = 1; i <= n; ++i) {
      const double t = (0.8 + static_cast<double>(i) / n) * scene.period_s;
      const bool is = down(t, feet[k]);
      if (is && !was && !touchdown.count(scene.feet[k])) touchdown[scene.feet[k]] = t;
      was = is;
    }
    ASSERT_TRUE(touchdown.count(scene.feet[k])) << scene.feet[k];
  }
  // Left lead: non-lead (right) hind, lead hind, non-lead fore, lead fore.
  EXPECT_LT(touchdown["rh_fetlock"], touchdown["lh_fetlock"]);
  EXPECT_LT(touchdown["lh_fetlock"], touchdown["rf_fetlock"]);
  EXPECT_LT(touchdown["rf_fetlock"], touchdown["lf_fetlock"]);
}

// (5) in the air the centre of mass falls at g.
TEST(HorseTest, BallisticSuspension) {
  const Scene scene = MakeScene("horse-gallop");
  const ik::Skeleton& s = scene.subject;
  const std::vector<int> feet = Feet(scene);
  const double h = 1e-3;  // finite-difference step, s
  int checked = 0;
  for (int i = 0; i < 400; ++i) {
    const double t = scene.period_s * i / 400.0;
    bool air = true;
    for (double tt : {t - h, t, t + h}) {
      const auto f = ik::ComputeWorldFrames(s, scene.pose_at(tt));
      for (int foot : feet) air = air && LowestY(s, f, foot) > scene.contact_height_m;
    }
    if (!air) continue;
    const double a = (ComHeight(s, scene.pose_at(t + h)) - 2 * ComHeight(s, scene.pose_at(t)) +
                      ComHeight(s, scene.pose_at(t - h))) /
                     (h * h);
    EXPECT_NEAR(a, -9.81, 0.1) << "t = " << t;
    ++checked;
  }
  EXPECT_GE(checked, 20);
}

// (6) planted hooves do not slide (the travelling version of the scene, world frame), and
// the in-place scene is that motion with the forward travel removed.
TEST(HorseTest, StanceHoovesStayPut) {
  const Scene scene = MakeHorseGallopScene(true);
  const Scene in_place = MakeScene("horse-gallop");
  const ik::Skeleton& s = scene.subject;
  const std::vector<int> feet = Feet(scene);
  const double period = in_place.period_s;
  const int n = 1000;
  std::vector<bool> down(feet.size(), false);
  std::vector<Eigen::Vector2d> start(feet.size());
  std::vector<int> stances(feet.size(), 0);
  double speed = 0;
  for (int i = 0; i <= 2 * n; ++i) {
    const double t = 2 * period * i / n * 0.5;
    const Eigen::VectorXd q = scene.pose_at(t), r = in_place.pose_at(t);
    Eigen::VectorXd d = q - r;
    if (t > 0.1) speed = d[2] / t;
    d[2] = 0;
    EXPECT_LT(d.cwiseAbs().maxCoeff(), 1e-9);
    const auto f = ik::ComputeWorldFrames(s, q);
    for (size_t k = 0; k < feet.size(); ++k) {
      const bool is = LowestY(s, f, feet[k]) <= scene.contact_height_m;
      const Eigen::Vector3d c = f[feet[k]] * Eigen::Vector3d(s.joints[feet[k]].body.center);
      const Eigen::Vector2d xz(c.x(), c.z());
      if (is && !down[k]) {
        start[k] = xz;
        ++stances[k];
      }
      if (is) {
        EXPECT_LT((xz - start[k]).norm(), 0.005) << scene.feet[k] << " t = " << t;
      }
      down[k] = is;
    }
  }
  EXPECT_NEAR(speed, 12.0, 1e-6);
  for (size_t k = 0; k < feet.size(); ++k) EXPECT_GE(stances[k], 2) << scene.feet[k];
}

// The ring frames the horse (every body corner in every image over a stride) close enough
// that most segments show a detectable tag to two cameras or more.
TEST(HorseTest, RingFramesTheHorseAndSeesItsTags) {
  const Scene scene = MakeScene("horse-gallop");
  const ik::Skeleton& s = scene.subject;
  const Rig rig = MakeRig("ring", 8, 1280, 720, scene, 0);
  constexpr int kFrames = 12;
  for (int i = 0; i < kFrames; ++i) {
    const auto f = ik::ComputeWorldFrames(s, scene.pose_at(scene.period_s * i / kFrames));
    for (const Camera& cam : rig.cameras)
      for (size_t j = 0; j < f.size(); ++j)
        for (const Eigen::Vector3d& c : s.joints[j].body.Corners()) {
          const Eigen::Vector3d x = cam.K * (cam.R * (f[j] * c) + cam.t);
          ASSERT_GT(x.z(), 0);
          EXPECT_GE(x.x() / x.z(), 0);
          EXPECT_LE(x.x() / x.z(), cam.width - 1);
          EXPECT_GE(x.y() / x.z(), 0);
          EXPECT_LE(x.y() / x.z(), cam.height - 1);
        }
  }
  const std::vector<int> frames = FramesSeenByTwoCameras(
      scene, rig, scene.period_s, kFrames, [](const TagView& t) { return t.visible; });
  int seen = 0;
  for (int n : frames) seen += n;
  const int total = kFrames * static_cast<int>(s.joints.size());
  // Most segments (> 75 % of segment-frames) show a visible tag to at least two cameras.
  EXPECT_GT(seen, 0.75 * total) << seen << " of " << total;
}

// (7) a tiny horse take.
TEST(HorseTest, SynthesizesATinyTake) {
  const fs::path out = fs::temp_directory_path() / "muybridge_horse_test_take";
  fs::remove_all(out);
  SynthOptions o;
  o.scene = "horse-gallop";
  o.cameras = 2;
  o.frames = 3;
  o.width = 160;
  o.height = 120;
  o.preset = "clean";
  o.seed = 5;
  o.out = out;
  std::string why;
  ASSERT_TRUE(o.IsValid(&why)) << why;
  SynthSummary summary;
  ASSERT_NO_THROW(Synthesize(o, &summary));
  EXPECT_EQ(summary.frames, 3);
  std::ifstream contacts(out / "truth" / "contacts.csv");
  ASSERT_TRUE(contacts.good());
  std::string line;
  int rows = 0;
  std::getline(contacts, line);
  EXPECT_EQ(line, "frame,foot,contact");
  while (std::getline(contacts, line)) ++rows;
  EXPECT_EQ(rows, 3 * 4);
  fs::remove_all(out);
}

}  // namespace
}  // namespace muybridge::synth
