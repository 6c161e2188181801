// Temporal smoothing (`solve --smooth on`): a sliding-window Ceres solve over the take that
// adds to the per-frame problem a penalty on joint acceleration,
//   sum over frames t, DOF blocks b   |w_a · Δ²b(t) / dt²|²
// with Δ² the second difference of the block over frames t−1, t, t+1 (plain parameters:
// x0 − 2·x1 + x2; sockets and the root rotation: the change of the body-frame rotation
// vector, Log(q1⁻¹q2) − Log(q0⁻¹q1), so no Euler chart enters), initialised from the
// per-frame solve, with the same marker residuals, Cauchy loss and limits (hinge/saddle
// bounds, socket Euler and swing/twist penalties, then the final projection of BlocksToPose,
// so no returned frame breaks a limit). Windows of `window` frames overlap: the first two
// frames of a window are the previous window's result, held constant (so the acceleration
// is continuous across windows), and its last `lookahead` frames are solved but re-solved
// by the next window. Memory and time per frame are bounded by the window, not the take.
//
// Flagged frames (too few markers, or the per-frame solve failed) inside a run of at most
// `max_bridge` frames between solved ones are bridged: the smoothness term (and any
// observations they have) determines them. Longer runs stay flagged and cut the take into
// separately smoothed pieces. After the solve every frame is flagged again by the
// per-frame rules (IkOptions::min_markers, flag_rms_m) except the bridged ones.
//
// Default of `muybridge solve`: --smooth off. Measured (joint_angle_rmse_deg against truth):
// on the horse-gallop take (ring, 8 cameras, 30 frames, triangulated markers good to ~1 mm)
// per-frame 0.096°, smoothed 0.23° / 0.57° / 1.60° at acceleration_weight 1e-5 / 2e-5 / 5e-5:
// the gallop's hoof strikes and folds reach ~200 rad/s², and any penalty that matters
// against ~1 mm markers bends them. On the leg's 1 Hz gait with 3 mm marker noise the default
// weight halves the error (0.79° → 0.45°; with 1 mm, 0.26° → 0.16°): use --smooth on for
// noisy markers or slow motion. Cost: about 3 ms/frame more on the horse (CPU time).
#pragma once

#include <string>
#include <vector>

#include "muybridge/ik/skeleton.h"
#include "muybridge/ik/solver.h"

namespace muybridge::ik {

struct SmoothingOptions {
  double fps = 60;  // the take's frame rate (dt = 1/fps)
  // w_a for rotations: metres of marker residual per rad/s² of joint acceleration.
  double acceleration_weight = 5e-5;
  // w_a for the root translation: metres of marker residual per m/s².
  double translation_acceleration_weight = 5e-5;
  int window = 40;     // frames per window (>= lookahead + 4)
  int lookahead = 8;   // frames at a window's end that the next window solves again
  int max_bridge = 5;  // longest run of flagged frames the smoothness term may bridge
  int max_iterations = 10;  // Levenberg-Marquardt iterations per window
  bool IsValid(std::string* error) const;
};

// Smooths a per-frame solve (`per_frame`, one result per entry of `frames`, from
// SolveSequence) and returns the smoothed results in the same order. `summary` (when not
// null) is filled like SolveSequence's, its total_seconds the smoothing's wall clock only.
std::vector<FrameResult> SmoothSequence(const Skeleton& s, const IkOptions& ik,
                                        const SmoothingOptions& options,
                                        const std::vector<FrameObservations>& frames,
                                        const std::vector<FrameResult>& per_frame,
                                        IkSummary* summary);

}  // namespace muybridge::ik
