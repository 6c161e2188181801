// fit2d_compare RESULTS TRUTH [--drop FRACTION] [--seed S] [--perturb PCT]: fits a take's skeleton by 2D tag
// corners and by triangulated markers, with the take's subject and with the subject
// estimated from the take (subject calibration), and prints joint_angle_rmse_deg (as
// report.json computes it), joint_position_rmse_mm and ms/frame of each, plus the
// calibration's lengths against truth/subject.json. --drop removes that fraction of the 2D
// detections (whole tags in one camera and frame) at random first (the triangulated markers
// are then those of the full take: only the 2D fit sees the drop). --perturb hands the fits
// a template whose segments are PCT/2..PCT % off (alternately longer and shorter) and whose
// tags are moved by up to 5 mm per axis, as synth --subject-error would.
#include <chrono>
#include <cmath>
#include <iostream>
#include <random>
#include <string>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/motion.h"
#include "subject_stage.h"

namespace fs = std::filesystem;
using namespace muybridge;

namespace {

struct Figures {
  double angle_deg = 0, position_mm = 0, ms_per_frame = 0;
  int solved = 0, frames = 0;
};

Figures Score(const ik::Skeleton& s, const std::vector<ik::FrameResult>& res,
              const ik::Skeleton& truth_s, const ik::Motion& truth, double seconds) {
  Figures f;
  double sa = 0, sp = 0;
  long na = 0, np = 0;
  for (const auto& r : res) {
    ++f.frames;
    if (r.flagged) continue;
    ++f.solved;
    const int ti = truth.IndexOf(r.frame);
    if (ti < 0) continue;
    const auto a = ik::ComputeWorldFrames(s, r.pose);
    const auto b = ik::ComputeWorldFrames(truth_s, truth.poses[ti]);
    for (size_t j = 0; j < s.joints.size(); ++j) {
      const int o = s.dof_offset(static_cast<int>(j));
      const double e = ik::RotationAngleBetween(
                           ik::JointMotion<double>(s.joints[j], r.pose.data() + o),
                           ik::JointMotion<double>(truth_s.joints[j], truth.poses[ti].data() + o)) *
                       180 / M_PI;
      sa += e * e;
      ++na;
      sp += (a[j].p - b[j].p).squaredNorm();
      ++np;
    }
  }
  f.angle_deg = na ? std::sqrt(sa / na) : NAN;
  f.position_mm = np ? 1000 * std::sqrt(sp / np) : NAN;
  f.ms_per_frame = res.empty() ? 0 : 1000 * seconds / res.size();
  return f;
}

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 3) {
      std::cerr << "usage: fit2d_compare RESULTS TRUTH [--drop FRACTION] [--seed S] [--perturb PCT]\n";
      return 2;
    }
    const fs::path dir = argv[1], truth_dir = argv[2];
    double drop = 0, perturb = 0;
    unsigned seed = 1;
    for (int i = 3; i + 1 < argc; i += 2) {
      const std::string a = argv[i];
      if (a == "--drop") drop = std::stod(argv[i + 1]);
      else if (a == "--seed") seed = static_cast<unsigned>(std::stoul(argv[i + 1]));
      else if (a == "--perturb") perturb = std::stod(argv[i + 1]);
    }
    ik::Skeleton templ = ik::ReadSubject(dir / "inputs" / "subject.json");
    const ik::Skeleton take_subject = templ;
    const Rig rig = ReadRig(dir / "inputs" / "cameras.json");
    const int frames = ReadJsonFile(dir / "inputs" / "source.json").value("frames", 0);
    std::error_code ec;
    const fs::path ts = truth_dir / "subject.json";
    const ik::Skeleton truth_s = fs::exists(ts, ec) ? ik::ReadSubject(ts) : take_subject;
    if (perturb > 0) {  // the template handed to the fit: lengths off by +-PCT %, tags moved
      std::mt19937 rng(seed + 100);
      std::uniform_real_distribution<double> u(-1, 1);
      for (size_t j = 1; j < templ.joints.size(); ++j)
        templ.joints[j].offset *= 1 + (j % 2 ? 1 : -1) * perturb / 100 * (0.5 + 0.5 * std::abs(u(rng)));
      for (auto& m : templ.markers) m.position += 0.005 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    }
    const ik::Motion truth = ik::ReadMotionCsv(truth_dir / "motion.csv", truth_s);
    const auto markers = app::ReadMarkerFrames(dir / "markers3d.csv", templ, frames);
    auto corners = app::ReadCornerFrames(dir / "tracks2d.csv", templ, rig, frames);
    if (drop > 0) {
      std::mt19937 rng(seed);
      std::uniform_real_distribution<double> u(0, 1);
      for (auto& f : corners) {
        std::map<std::pair<int, int>, bool> gone;
        std::vector<ik::CornerObservation2d> kept;
        for (const auto& c : f.corners) {
          auto it = gone.find({c.camera, c.marker});
          if (it == gone.end()) it = gone.emplace(std::make_pair(c.camera, c.marker), u(rng) < drop).first;
          if (!it->second) kept.push_back(c);
        }
        f.corners = kept;
      }
    }

    auto run = [&](const ik::Skeleton& s, const std::string& label) {
      ik::IkOptions io;
      auto solver = ik::MakeCeresSolver(s, io);
      auto t0 = std::chrono::steady_clock::now();
      const auto rm = ik::SolveSequence(s, *solver, markers, nullptr);
      const Figures fm = Score(s, rm, truth_s, truth, Since(t0));
      t0 = std::chrono::steady_clock::now();
      const auto r2 = app::SolveFit2d(s, rig, corners, markers, nullptr);
      const Figures f2 = Score(s, r2, truth_s, truth, Since(t0));
      for (const auto& [name, f] : {std::make_pair("markers", fm), std::make_pair("2d", f2)})
        std::cout << label << " fit=" << name << ": solved " << f.solved << "/" << f.frames
                  << " joint_angle_rmse_deg " << f.angle_deg << " joint_position_rmse_mm "
                  << f.position_mm << " ms_per_frame " << f.ms_per_frame << "\n";
    };
    run(templ, "template-subject");
    ik::SubjectCalibrationSummary sum;
    const auto t0 = std::chrono::steady_clock::now();
    const ik::Skeleton found = app::EstimateSubject(templ, markers, &sum);
    std::cout << sum.BriefReport() << " in " << Since(t0) << " s\n";
    std::cout << app::SubjectCalibrationReport(templ, found, sum, &truth_s).dump(1) << "\n";
    run(found, "calibrated-subject");
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "fit2d_compare: " << e.what() << "\n";
    return 1;
  }
}
