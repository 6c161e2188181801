// Benchmarks of the ik module on the lecture notes' leg (11 DOFs, 9 tags, 36 corners):
// forward kinematics, one IK frame by Ceres (analytic and automatic derivatives) and by
// gradient descent, and whole sequences (per-frame and smoothed) with their accuracy
// against truth as counters. The same for subjects read from subject.json files named by
// environment variables (ik cannot depend on datasets-synthetic), e.g. the horse:
//   build/muybridge synth --scene horse-gallop --frames 2 --out /tmp/h
//   MUYBRIDGE_BENCH_HORSE=/tmp/h/subject.json build/muybridge_ik_bench
// (MUYBRIDGE_BENCH_HUMAN likewise), driven by a synthetic 2 Hz motion of every DOF within its
// limits, observed exactly plus 0.5 mm noise.
//   build/muybridge_ik_bench [--benchmark_filter=...]
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <random>
#include <sstream>

#include "leg_fixture.h"
#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/ik/smoothing.h"
#include "muybridge/ik/solver.h"
#include "solver_internal.h"

namespace muybridge::ik {
namespace {

using testing::AddNoise;
using testing::GaitPoses;
using testing::MakeLeg;
using testing::Synthesize;

constexpr int kFrames = 60;

struct Take {
  Skeleton s;
  std::vector<Eigen::VectorXd> truth;
  std::vector<FrameObservations> frames;
  Take(Skeleton skeleton, std::vector<Eigen::VectorXd> poses, double noise_m)
      : s(std::move(skeleton)), truth(std::move(poses)) {
    std::mt19937 rng(2024);
    for (size_t f = 0; f < truth.size(); ++f) {
      frames.push_back(Synthesize(s, truth[f], static_cast<int>(f)));
      AddNoise(&frames.back(), noise_m, &rng);
    }
  }
  explicit Take(double noise_m) : Take(MakeLeg(), GaitPoses(MakeLeg(), kFrames), noise_m) {}
};

// A 2 Hz motion of every rotational DOF of any subject, within its limits: about a centre
// a quarter of the range inside the limits, amplitude a fifth of the range (at most 0.5 rad,
// 0.15 for the root), phases spread over the DOFs; the root at its rest position with a bob.
std::vector<Eigen::VectorXd> SubjectPoses(const Skeleton& s, int frames, double fps = 60) {
  std::vector<Eigen::VectorXd> poses;
  for (int f = 0; f < frames; ++f) {
    const double t = f / fps, w = 2 * M_PI * 2.0;
    Eigen::VectorXd q = Eigen::VectorXd::Zero(s.num_dofs());
    q.head<3>() = s.joints[0].offset + Eigen::Vector3d(0, 0.03 * std::sin(2 * w * t), 0);
    for (size_t ji = 0; ji < s.joints.size(); ++ji) {
      const Joint& j = s.joints[ji];
      const int o = s.dof_offset(static_cast<int>(ji));
      for (int k = 0; k < RotationDofs(j.type); ++k) {
        const double lo = j.limits[k].lower, hi = j.limits[k].upper, range = hi - lo;
        const double c = std::clamp(0.0, lo + 0.25 * range, hi - 0.25 * range);
        const double a = std::min(0.2 * range, ji == 0 ? 0.15 : 0.5);
        q[o + k] = c + a * std::sin(w * t + 1.3 * (o + k));
      }
    }
    internal::ClampToLimits(s, &q);
    poses.push_back(q);
  }
  return poses;
}

const Take& NoisyTake() {
  static const Take take(0.001);
  return take;
}

void BM_ForwardKinematics(benchmark::State& state) {
  const Take& take = NoisyTake();
  std::vector<Frame<double>> frames;
  int f = 0;
  for (auto _ : state) {
    ForwardKinematics<double>(take.s, take.truth[f].data(), &frames);
    const auto corners = MarkerCornersInWorld(take.s, frames);
    benchmark::DoNotOptimize(corners.data());
    f = (f + 1) % kFrames;
  }
}
BENCHMARK(BM_ForwardKinematics);

// One frame, warm-started from the previous frame's true pose (what a sequence passes).
void SolveFrames(benchmark::State& state, PoseSolver& solver, const Take& take = NoisyTake()) {
  const int frames = static_cast<int>(take.frames.size());
  int f = 1;
  long iterations = 0, solves = 0;
  for (auto _ : state) {
    const FrameResult r = solver.Solve(take.frames[f], take.truth[f - 1], take.truth[f - 1]);
    benchmark::DoNotOptimize(r.pose.data());
    iterations += r.iterations;
    ++solves;
    f = f + 1 < frames ? f + 1 : 1;
  }
  state.counters["iterations"] = static_cast<double>(iterations) / solves;
}

void BM_CeresFrame(benchmark::State& state) {
  auto solver = MakeCeresSolver(NoisyTake().s, IkOptions{});
  SolveFrames(state, *solver);
}
BENCHMARK(BM_CeresFrame)->Unit(benchmark::kMicrosecond);

void BM_CeresFrameAutoDiff(benchmark::State& state) {
  auto solver = internal::MakeCeresSolverWithAutoDiff(NoisyTake().s, IkOptions{});
  SolveFrames(state, *solver);
}
BENCHMARK(BM_CeresFrameAutoDiff)->Unit(benchmark::kMicrosecond);

void BM_GradientDescentFrame(benchmark::State& state) {
  auto solver = MakeGradientDescentSolver(NoisyTake().s, GradientDescentOptions{});
  SolveFrames(state, *solver);
}
BENCHMARK(BM_GradientDescentFrame)->Unit(benchmark::kMicrosecond);

// The whole take through SolveSequence, as `muybridge solve` runs it; counters: ms per
// frame, and against truth the largest DOF error (degrees) and the RMS geodesic joint error.
void SolveTake(benchmark::State& state, const Take& take, bool ceres, bool smooth,
               bool uncompressed = false) {
  auto solver = uncompressed ? internal::MakeCeresSolverUncompressed(take.s, IkOptions{})
                : ceres      ? MakeCeresSolver(take.s, IkOptions{})
                             : MakeGradientDescentSolver(take.s, GradientDescentOptions{});
  const int frames = static_cast<int>(take.frames.size());
  std::vector<FrameResult> res;
  IkSummary summary, smooth_summary;
  double seconds = 0;
  long runs = 0;
  for (auto _ : state) {
    res = SolveSequence(take.s, *solver, take.frames, &summary);
    seconds += summary.cpu_seconds;
    if (smooth) {
      res = SmoothSequence(take.s, IkOptions{}, SmoothingOptions{}, take.frames, res,
                           &smooth_summary);
      seconds += smooth_summary.cpu_seconds;
    }
    ++runs;
  }
  double worst = 0, sum2 = 0;
  int n = 0, solved = 0;
  for (int f = 0; f < frames; ++f) {
    if (res[f].flagged) continue;
    ++solved;
    worst = std::max(worst, (res[f].pose - take.truth[f]).tail(res[f].pose.size() - 3)
                                .cwiseAbs()
                                .maxCoeff());
    for (size_t j = 0; j < take.s.joints.size(); ++j) {
      const int o = take.s.dof_offset(static_cast<int>(j));
      const double e =
          RotationAngleBetween(JointMotion<double>(take.s.joints[j], res[f].pose.data() + o),
                               JointMotion<double>(take.s.joints[j], take.truth[f].data() + o));
      sum2 += e * e;
      ++n;
    }
  }
  // The solving thread's CPU time, as the report's ms_per_frame.
  state.counters["ms_per_frame"] = 1000 * seconds / (runs * frames);
  state.counters["solved"] = solved;
  state.counters["max_dof_err_deg"] = worst * 180 / M_PI;
  state.counters["joint_rmse_deg"] = n ? std::sqrt(sum2 / n) * 180 / M_PI : 0;
  state.counters["iterations"] = summary.mean_iterations;
}
void BM_CeresSequence(benchmark::State& state) {
  SolveTake(state, Take(state.range(0) * 1e-3), true, false);
}
void BM_CeresSmoothedSequence(benchmark::State& state) {
  SolveTake(state, Take(state.range(0) * 1e-3), true, true);
}
void BM_GradientDescentSequence(benchmark::State& state) {
  SolveTake(state, Take(state.range(0) * 1e-3), false, false);
}
// Argument: marker noise in millimetres (σ per coordinate).
BENCHMARK(BM_CeresSequence)->Arg(0)->Arg(1)->Arg(3)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CeresSmoothedSequence)->Arg(0)->Arg(1)->Arg(3)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_GradientDescentSequence)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// The benchmarks above for a subject.json (FK, one frame by Ceres and by gradient descent,
// the take per-frame and smoothed), registered under `name`.
void RegisterSubject(const std::string& name, const std::string& path) {
  auto take = std::make_shared<Take>(ReadSubject(path), SubjectPoses(ReadSubject(path), kFrames),
                                     0.0005);
  benchmark::RegisterBenchmark(("BM_ForwardKinematics/" + name).c_str(),
                               [take](benchmark::State& state) {
                                 std::vector<Frame<double>> fr;
                                 int f = 0;
                                 for (auto _ : state) {
                                   ForwardKinematics<double>(take->s, take->truth[f].data(), &fr);
                                   const auto c = MarkerCornersInWorld(take->s, fr);
                                   benchmark::DoNotOptimize(c.data());
                                   f = (f + 1) % kFrames;
                                 }
                               });
  benchmark::RegisterBenchmark(("BM_CeresFrame/" + name).c_str(), [take](benchmark::State& st) {
    auto solver = MakeCeresSolver(take->s, IkOptions{});
    SolveFrames(st, *solver, *take);
  })->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark(("BM_GradientDescentFrame/" + name).c_str(),
                               [take](benchmark::State& st) {
                                 auto solver =
                                     MakeGradientDescentSolver(take->s, GradientDescentOptions{});
                                 SolveFrames(st, *solver, *take);
                               })
      ->Unit(benchmark::kMicrosecond)
      ->Iterations(20);
  benchmark::RegisterBenchmark(("BM_CeresSequence/" + name).c_str(),
                               [take](benchmark::State& st) { SolveTake(st, *take, true, false); })
      ->Unit(benchmark::kMillisecond);
  // The same with MarkerCost's 12 residuals per tag (uncompressed), for the ratio.
  benchmark::RegisterBenchmark(
      ("BM_CeresSequenceUncompressed/" + name).c_str(),
      [take](benchmark::State& st) { SolveTake(st, *take, true, false, true); })
      ->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark(("BM_CeresSmoothedSequence/" + name).c_str(),
                               [take](benchmark::State& st) { SolveTake(st, *take, true, true); })
      ->Unit(benchmark::kMillisecond);
}

// A real take's per-frame solve: a `process`ed results folder's subject.json and triangulated
// markers (markers3d.csv, gap-filled samples left out as `solve` does), the whole take through
// SolveSequence as `solve --fit markers --smooth off` runs it. Counters: the solving thread's
// CPU per frame and the iterations (the noisy markers of a real take need more than the
// synthetic takes above).
void RegisterResultsFolder(const std::string& dir) {
  auto s = std::make_shared<Skeleton>(ReadSubject(dir + "/subject.json"));
  auto frames = std::make_shared<std::vector<FrameObservations>>();
  const std::string path = dir + "/markers3d.csv";
  const CsvTable t = ReadCsvFile(path);
  const int cf = t.Column("frame", path), ct = t.Column("tag", path), cc = t.Column("corner", path);
  const int cx = t.Column("x", path), cfill = t.Column("filled", path);
  for (const auto& row : t.rows) {
    const int f = std::stoi(row[cf]), mi = s->FindMarker(std::stoi(row[ct]));
    const int corner = std::stoi(row[cc]);
    if (f < 0 || mi < 0 || corner < 0 || corner > 3 || row[cfill] != "0") continue;
    while (static_cast<int>(frames->size()) <= f)
      frames->push_back(FrameObservations{static_cast<int>(frames->size()), {}, {}});
    const Eigen::Vector3d x(ParseDouble(row[cx], path), ParseDouble(row[cx + 1], path),
                            ParseDouble(row[cx + 2], path));
    (*frames)[f].markers.push_back({mi, corner, x, 1.0});
  }
  const std::string name = dir.substr(dir.find_last_of('/') + 1);
  auto run = [s, frames](benchmark::State& st) {
    auto solver = MakeCeresSolver(*s, IkOptions{});
    IkSummary summary;
    double cpu = 0;
    long runs = 0;
    for (auto _ : st) {
      const auto res = SolveSequence(*s, *solver, *frames, &summary);
      benchmark::DoNotOptimize(res.data());
      cpu += summary.cpu_seconds;
      ++runs;
    }
    st.counters["ms_per_frame"] = 1000 * cpu / (runs * frames->size());
    st.counters["iterations"] = summary.mean_iterations;
    st.counters["solved"] = summary.solved;
  };
  benchmark::RegisterBenchmark(("BM_CeresRealTake/" + name).c_str(), run)
      ->Unit(benchmark::kMillisecond);
}

}  // namespace
}  // namespace muybridge::ik

int main(int argc, char** argv) {
  for (const auto& [name, env] : {std::pair<const char*, const char*>{"horse", "MUYBRIDGE_BENCH_HORSE"},
                                  {"human", "MUYBRIDGE_BENCH_HUMAN"}})
    if (const char* path = std::getenv(env)) muybridge::ik::RegisterSubject(name, path);
  // MUYBRIDGE_BENCH_RESULTS: `process`ed results folders (OUT/<take>), ':'-separated.
  if (const char* dirs = std::getenv("MUYBRIDGE_BENCH_RESULTS")) {
    std::stringstream list(dirs);
    for (std::string dir; std::getline(list, dir, ':');)
      if (!dir.empty()) muybridge::ik::RegisterResultsFolder(dir);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
