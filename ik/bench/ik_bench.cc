// Benchmarks of the ik module on the lecture notes' leg (11 DOFs, 9 tags, 36 corners):
// forward kinematics, one IK frame by Ceres (analytic and automatic derivatives) and by
// gradient descent, and whole sequences with their accuracy against truth as counters.
//   build/muybridge_ik_bench [--benchmark_filter=...]
#include <benchmark/benchmark.h>

#include <random>

#include "leg_fixture.h"
#include "muybridge/ik/kinematics.h"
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
  Skeleton s = MakeLeg();
  std::vector<Eigen::VectorXd> truth;
  std::vector<FrameObservations> frames;
  explicit Take(double noise_m) {
    truth = GaitPoses(s, kFrames);
    std::mt19937 rng(2024);
    for (int f = 0; f < kFrames; ++f) {
      frames.push_back(Synthesize(s, truth[f], f));
      AddNoise(&frames.back(), noise_m, &rng);
    }
  }
};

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
void SolveFrames(benchmark::State& state, PoseSolver& solver) {
  const Take& take = NoisyTake();
  int f = 1;
  long iterations = 0, solves = 0;
  for (auto _ : state) {
    const FrameResult r = solver.Solve(take.frames[f], take.truth[f - 1], take.truth[f - 1]);
    benchmark::DoNotOptimize(r.pose.data());
    iterations += r.iterations;
    ++solves;
    f = f + 1 < kFrames ? f + 1 : 1;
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
void SolveTake(benchmark::State& state, bool ceres) {
  const Take take(state.range(0) * 1e-3);
  auto solver = ceres ? MakeCeresSolver(take.s, IkOptions{})
                      : MakeGradientDescentSolver(take.s, GradientDescentOptions{});
  std::vector<FrameResult> res;
  IkSummary summary;
  double seconds = 0;
  long runs = 0;
  for (auto _ : state) {
    res = SolveSequence(take.s, *solver, take.frames, &summary);
    seconds += summary.total_seconds;
    ++runs;
  }
  double worst = 0, sum2 = 0;
  int n = 0;
  for (int f = 0; f < kFrames; ++f) {
    if (res[f].flagged) continue;
    worst = std::max(worst, (res[f].pose - take.truth[f]).tail(8).cwiseAbs().maxCoeff());
    for (size_t j = 0; j < take.s.joints.size(); ++j) {
      const int o = take.s.dof_offset(static_cast<int>(j));
      const double e =
          RotationAngleBetween(JointMotion<double>(take.s.joints[j], res[f].pose.data() + o),
                               JointMotion<double>(take.s.joints[j], take.truth[f].data() + o));
      sum2 += e * e;
      ++n;
    }
  }
  state.counters["ms_per_frame"] = 1000 * seconds / (runs * kFrames);  // wall clock, as the report
  state.counters["solved"] = summary.solved;
  state.counters["max_dof_err_deg"] = worst * 180 / M_PI;
  state.counters["joint_rmse_deg"] = n ? std::sqrt(sum2 / n) * 180 / M_PI : 0;
  state.counters["iterations"] = summary.mean_iterations;
}
void BM_CeresSequence(benchmark::State& state) { SolveTake(state, true); }
void BM_GradientDescentSequence(benchmark::State& state) { SolveTake(state, false); }
// Argument: marker noise in millimetres (σ per coordinate).
BENCHMARK(BM_CeresSequence)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_GradientDescentSequence)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace muybridge::ik

BENCHMARK_MAIN();
