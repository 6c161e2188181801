// Constant frame offsets between cameras from epipolar consistency, and renumbering.
#include "muybridge/tracking/offsets.h"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <tuple>
#include <unordered_map>

#include "muybridge/capture/io.h"

namespace muybridge::tracking {
namespace {

// A (frame, tag, corner) key; frames may be shifted below 0.
long long SampleKey(int frame, int tag, int corner) {
  return static_cast<long long>(frame) * (1LL << 32) + static_cast<long long>(tag) * 4 + corner;
}

struct Sample {
  int frame, tag, corner;
  Eigen::Vector3d x;  // undistorted normalized, homogeneous (x, y, 1)
};

struct CameraSamples {
  std::vector<Sample> samples;
  std::unordered_map<long long, int> index;  // SampleKey -> samples
  double focal_px = 1;
};

Eigen::Matrix3d Skew(const Eigen::Vector3d& t) {
  Eigen::Matrix3d s;
  s << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  return s;
}

// E with x_b^T E x_a = 0 for normalized points of cameras a and b.
Eigen::Matrix3d Essential(const Camera& a, const Camera& b) {
  const Eigen::Matrix3d b_from_a = b.R * a.R.transpose();
  const Eigen::Vector3d t = b.t - b_from_a * a.t;
  return Skew(t) * b_from_a;
}

constexpr double kCapPx = 3.0;  // errors count up to this in a score

struct Score {
  double cost = std::numeric_limits<double>::infinity();  // capped mean error, px
  long pairs = 0;                                         // samples compared
};

// Scores frame offsets by how well cameras agree on moving tag corners.
class OffsetSolver {
 public:
  OffsetSolver(const Rig& rig, std::vector<CameraSamples> cams, int min_pairs)
      : rig_(rig), cams_(std::move(cams)), min_pairs_(min_pairs) {
    const size_t n = rig.cameras.size();
    essential_.resize(n * n);
    for (size_t a = 0; a < n; ++a) {
      for (size_t b = 0; b < n; ++b)
        essential_[a * n + b] = Essential(rig.cameras[a], rig.cameras[b]);
    }
  }

  int size() const { return static_cast<int>(cams_.size()); }
  bool HasSamples(int c) const { return !cams_[c].samples.empty(); }

  // Samples of a and b with the same key (co-visibility at offset 0).
  long Shared(int a, int b) const {
    long n = 0;
    for (const Sample& x : cams_[a].samples)
      n += cams_[b].index.count(SampleKey(x.frame, x.tag, x.corner));
    return n;
  }

  // Two cameras: the symmetric epipolar distance of u at offset d against s at offset[s]
  // (frame i of u meets frame i + d - offset[s] of s).
  void Epipolar(int u, int d, int s, const std::vector<int>& offset,
                std::vector<double>* out) const {
    const Eigen::Matrix3d& E = essential_[u * cams_.size() + s];  // x_s^T E x_u = 0
    const CameraSamples& cs = cams_[s];
    for (const Sample& a : cams_[u].samples) {
      auto it = cs.index.find(SampleKey(a.frame + d - offset[s], a.tag, a.corner));
      if (it == cs.index.end()) continue;
      const Eigen::Vector3d& xs = cs.samples[it->second].x;
      const Eigen::Vector3d line_s = E * a.x, line_u = E.transpose() * xs;
      const double r = std::abs(xs.dot(line_s));
      const double ds = r / std::hypot(line_s.x(), line_s.y()) * cs.focal_px;
      const double du = r / std::hypot(line_u.x(), line_u.y()) * cams_[u].focal_px;
      if (std::isfinite(ds) && std::isfinite(du)) out->push_back(0.5 * (ds + du));
    }
  }

  // Three or more cameras: each sample of u at offset d against the point triangulated
  // (linear, undistorted) from the same corner at the same reference frame in at least two
  // of `others`; the distance between u's observation and that point's projection.
  void Reprojection(int u, int d, const std::vector<int>& others, const std::vector<int>& offset,
                    std::vector<double>* out) const {
    Eigen::Matrix<double, Eigen::Dynamic, 4> A;
    const Camera& cu = rig_.cameras[u];
    for (const Sample& a : cams_[u].samples) {
      const int t = a.frame + d;  // reference frame
      int views = 0;
      A.resize(2 * static_cast<int>(others.size()), 4);
      for (int s : others) {
        const CameraSamples& cs = cams_[s];
        auto it = cs.index.find(SampleKey(t - offset[s], a.tag, a.corner));
        if (it == cs.index.end()) continue;
        const Eigen::Vector3d& x = cs.samples[it->second].x;
        const Camera& cam = rig_.cameras[s];
        Eigen::Matrix<double, 3, 4> P;
        P << cam.R, cam.t;
        A.row(2 * views) = x.x() * P.row(2) - P.row(0);
        A.row(2 * views + 1) = x.y() * P.row(2) - P.row(1);
        ++views;
      }
      if (views < 2) continue;
      const Eigen::Matrix4d AtA = A.topRows(2 * views).transpose() * A.topRows(2 * views);
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(AtA);
      const Eigen::Vector4d h = eig.eigenvectors().col(0);
      if (std::abs(h(3)) < 1e-12) continue;
      const Eigen::Vector3d x_cam = cu.R * (h.head<3>() / h(3)) + cu.t;
      if (x_cam.z() <= 1e-9) {
        out->push_back(1e6);  // behind the camera: as wrong as it gets
        continue;
      }
      const double e = (x_cam.head<2>() / x_cam.z() - a.x.head<2>()).norm() * cams_[u].focal_px;
      if (std::isfinite(e)) out->push_back(e);
    }
  }

  // Camera u at offset d against `others` (at `offset`): epipolar with one other camera,
  // reprojection with more.
  // reprojection with more (epipolar against each when too few samples have two views).
  Score Evaluate(int u, int d, const std::vector<int>& others, const std::vector<int>& offset,
                 std::vector<double>* buffer) const {
    buffer->clear();
    if (others.size() >= 2) Reprojection(u, d, others, offset, buffer);
    if (static_cast<int>(buffer->size()) < min_pairs_) {
      buffer->clear();
      for (int s : others) Epipolar(u, d, s, offset, buffer);
    }
    return Summarize(buffer);
  }

  // Every camera of `cameras` against the others at `offset`, pooled.
  Score Global(const std::vector<int>& cameras, const std::vector<int>& offset,
               std::vector<double>* buffer) const {
    buffer->clear();
    std::vector<int> others;
    for (int u : cameras) {
      others.clear();
      for (int o : cameras) {
        if (o != u) others.push_back(o);
      }
      Reprojection(u, offset[u], others, offset, buffer);
    }
    return Summarize(buffer);
  }

  // The mean of errors capped at kCapPx: a subset of samples at a wrong offset raises it in
  // proportion (a median would hide up to half), while gross outliers count only so much.
  Score Summarize(std::vector<double>* errors) const {
    Score score;
    score.pairs = static_cast<long>(errors->size());
    if (score.pairs < min_pairs_) return score;
    double sum = 0;
    for (double e : *errors) sum += std::min(e, kCapPx);
    score.cost = sum / score.pairs;
    return score;
  }

  // The best offset of u in -max..max against `others` (ties: the smaller |d|, as the
  // candidates run 0, -1, 1, -2, 2, ... and only a strictly lower cost wins).
  int Best(int u, int max_offset, const std::vector<int>& others, const std::vector<int>& offset,
           Score* best, double* runner_up) const {
    std::vector<double> buffer;
    int best_d = 0;
    *best = Score();
    *runner_up = std::numeric_limits<double>::infinity();
    for (int m = 0; m <= max_offset; ++m) {
      for (int d : {-m, m}) {
        if (m == 0 && d < 0) continue;
        const Score s = Evaluate(u, d, others, offset, &buffer);
        if (!std::isfinite(s.cost)) continue;
        if (s.cost < best->cost) {
          *runner_up = std::min(*runner_up, best->cost);
          *best = s;
          best_d = d;
        } else {
          *runner_up = std::min(*runner_up, s.cost);
        }
      }
    }
    return best_d;
  }

 private:
  const Rig& rig_;
  std::vector<CameraSamples> cams_;
  int min_pairs_;
  std::vector<Eigen::Matrix3d> essential_;
};

}  // namespace

std::map<std::string, int> EstimateFrameOffsets(const Rig& rig,
                                                const std::vector<Observation2d>& obs,
                                                int max_offset, FrameOffsetSummary* summary,
                                                int min_pairs) {
  if (max_offset < 0) throw Error("frame offsets: max_offset must be >= 0");
  const int n = static_cast<int>(rig.cameras.size());
  std::vector<CameraSamples> cams(n);
  {
    // Corner rows by camera, one per (frame, tag, corner): the larger margin.
    std::vector<std::vector<const Observation2d*>> rows(n);
    for (const Observation2d& o : obs) {
      if (o.corner < 0 || o.corner > 3 || o.source != "detected" || !std::isfinite(o.u) ||
          !std::isfinite(o.v)) {
        continue;
      }
      const int c = rig.Find(o.camera);
      if (c < 0) throw Error("frame offsets: camera '" + o.camera + "' is not in the rig");
      rows[c].push_back(&o);
    }
    for (int c = 0; c < n; ++c) {
      auto& r = rows[c];
      std::sort(r.begin(), r.end(), [](const Observation2d* a, const Observation2d* b) {
        return std::tie(a->frame, a->tag, a->corner, b->margin) <
               std::tie(b->frame, b->tag, b->corner, a->margin);
      });
      std::vector<Eigen::Vector2d> px;
      std::vector<const Observation2d*> kept;
      for (size_t i = 0; i < r.size(); ++i) {
        if (i > 0 && r[i]->frame == r[i - 1]->frame && r[i]->tag == r[i - 1]->tag &&
            r[i]->corner == r[i - 1]->corner) {
          continue;
        }
        kept.push_back(r[i]);
        px.emplace_back(r[i]->u, r[i]->v);
      }
      const std::vector<Eigen::Vector2d> xn = rig.cameras[c].PixelsToNormalized(px);
      CameraSamples& cs = cams[c];
      cs.focal_px = 0.5 * (rig.cameras[c].K(0, 0) + rig.cameras[c].K(1, 1));
      for (size_t i = 0; i < kept.size(); ++i) {
        cs.index[SampleKey(kept[i]->frame, kept[i]->tag, kept[i]->corner)] =
            static_cast<int>(cs.samples.size());
        cs.samples.push_back({kept[i]->frame, kept[i]->tag, kept[i]->corner,
                              Eigen::Vector3d(xn[i].x(), xn[i].y(), 1.0)});
      }
    }
  }

  FrameOffsetSummary s;
  std::map<std::string, int> result;
  for (const Camera& cam : rig.cameras) result[cam.name] = 0;
  const OffsetSolver solver(rig, std::move(cams), min_pairs);
  std::vector<int> with_samples;
  for (int c = 0; c < n; ++c) {
    if (solver.HasSamples(c)) with_samples.push_back(c);
  }
  if (with_samples.empty()) {
    for (const Camera& cam : rig.cameras) s.unresolved.push_back(cam.name);
    if (summary != nullptr) *summary = s;
    return result;
  }
  const int reference = with_samples[0];
  s.reference = rig.cameras[reference].name;
  std::vector<int> offset(n, 0);
  std::vector<bool> solved(n, false);
  solved[reference] = true;
  std::vector<int> solved_list = {reference};
  std::vector<double> buffer;

  if (with_samples.size() >= 3) {
    // Two cameras alone only see motion across epipolar lines, and cameras of a ring at
    // one height see a walking subject move mostly along them. So start from three: the
    // two that share most with the reference (and each other), both offsets searched
    // together for the best agreement of each of the three with the other two.
    int a = -1, b = -1;
    long best_a = -1, best_b = -1;
    for (int c : with_samples) {
      if (c == reference) continue;
      const long shared = solver.Shared(reference, c);
      if (shared > best_a) {
        best_a = shared;
        a = c;
      }
    }
    for (int c : with_samples) {
      if (c == reference || c == a) continue;
      const long shared = std::min(solver.Shared(reference, c), solver.Shared(a, c));
      if (shared > best_b) {
        best_b = shared;
        b = c;
      }
    }
    Score best;
    int best_da = 0, best_db = 0;
    for (int da = -max_offset; da <= max_offset; ++da) {
      for (int db = -max_offset; db <= max_offset; ++db) {
        offset[a] = da;
        offset[b] = db;
        buffer.clear();
        solver.Reprojection(reference, 0, {a, b}, offset, &buffer);
        solver.Reprojection(a, da, {reference, b}, offset, &buffer);
        solver.Reprojection(b, db, {reference, a}, offset, &buffer);
        const Score sc = solver.Summarize(&buffer);
        const bool smaller = std::abs(da) + std::abs(db) < std::abs(best_da) + std::abs(best_db);
        if (sc.cost < best.cost || (sc.cost == best.cost && smaller)) {
          best = sc;
          best_da = da;
          best_db = db;
        }
      }
    }
    offset[a] = best_da;
    offset[b] = best_db;
    if (std::isfinite(best.cost)) {
      solved[a] = solved[b] = true;
      solved_list.push_back(a);
      solved_list.push_back(b);
    } else {
      offset[a] = offset[b] = 0;
    }
  }

  // Greedy: fix the unsolved camera with the most samples compared at its best offset.
  for (;;) {
    int pick = -1, pick_d = 0;
    long pick_pairs = 0;
    for (int u : with_samples) {
      if (solved[u]) continue;
      Score best;
      double runner_up;
      const int d = solver.Best(u, max_offset, solved_list, offset, &best, &runner_up);
      if (std::isfinite(best.cost) && best.pairs > pick_pairs) {
        pick = u;
        pick_d = d;
        pick_pairs = best.pairs;
      }
    }
    if (pick < 0) break;
    offset[pick] = pick_d;
    solved[pick] = true;
    solved_list.push_back(pick);
  }

  // Polish: move single cameras (each against all the others), then shift everyone solved
  // after some step of the above together (a wrong step drags the cameras that follow it,
  // and such a group agrees with itself), while the pooled score improves.
  auto others_of = [&](int u) {
    std::vector<int> others;
    for (int o : solved_list) {
      if (o != u) others.push_back(o);
    }
    return others;
  };
  std::vector<int> order = solved_list;  // in the order solved
  std::sort(solved_list.begin(), solved_list.end());
  if (solved_list.size() >= 3) {
    Score current = solver.Global(solved_list, offset, &buffer);
    for (int sweep = 0; sweep < 10; ++sweep) {
      bool changed = false;
      for (int u : solved_list) {
        if (u == reference) continue;
        Score best;
        double runner_up;
        const int d = solver.Best(u, max_offset, others_of(u), offset, &best, &runner_up);
        if (!std::isfinite(best.cost) || d == offset[u]) continue;
        const int old = offset[u];
        offset[u] = d;
        const Score moved = solver.Global(solved_list, offset, &buffer);
        if (moved.cost < current.cost) {
          current = moved;
          changed = true;
        } else {
          offset[u] = old;
        }
      }
      for (size_t k = 1; k + 1 < order.size(); ++k) {
        for (int delta : {-1, 1, -2, 2}) {
          std::vector<int> moved_offset = offset;
          bool in_range = true;
          for (size_t j = k; j < order.size(); ++j) {
            moved_offset[order[j]] += delta;
            in_range = in_range && std::abs(moved_offset[order[j]]) <= max_offset;
          }
          if (!in_range) continue;
          const Score moved = solver.Global(solved_list, moved_offset, &buffer);
          if (moved.cost < current.cost) {
            current = moved;
            offset = moved_offset;
            changed = true;
          }
        }
      }
      if (!changed) break;
    }
  }
  for (int u = 0; u < n; ++u) {
    const std::string& name = rig.cameras[u].name;
    if (!solved[u]) {
      s.unresolved.push_back(name);
      continue;
    }
    result[name] = offset[u];
    if (u == reference) continue;
    Score best;
    double runner_up;
    solver.Best(u, max_offset, others_of(u), offset, &best, &runner_up);
    s.cost_px[name] = best.cost;
    s.runner_up_px[name] = runner_up;
    s.pairs[name] = best.pairs;
  }
  if (summary != nullptr) *summary = s;
  return result;
}

std::vector<Observation2d> ApplyFrameOffsets(const std::vector<Observation2d>& obs,
                                             const std::map<std::string, int>& offsets,
                                             int num_frames) {
  std::vector<Observation2d> out;
  out.reserve(obs.size());
  for (const Observation2d& o : obs) {
    auto it = offsets.find(o.camera);
    Observation2d r = o;
    if (it != offsets.end()) r.frame += it->second;
    if (r.frame < 0 || (num_frames > 0 && r.frame >= num_frames)) continue;
    out.push_back(std::move(r));
  }
  std::stable_sort(out.begin(), out.end(), [](const Observation2d& a, const Observation2d& b) {
    return std::tie(a.frame, a.camera, a.tag, a.corner) <
           std::tie(b.frame, b.camera, b.tag, b.corner);
  });
  return out;
}

void WriteFrameOffsets(const std::filesystem::path& path,
                       const std::map<std::string, int>& offsets) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [camera, offset] : offsets) j[camera] = offset;
  WriteFileAtomic(path, j.dump(2) + "\n");
}

std::map<std::string, int> ReadFrameOffsets(const std::filesystem::path& path) {
  const nlohmann::json j = ReadJsonFile(path);
  if (!j.is_object()) throw Error(path, "frame offsets must be an object of camera: offset");
  std::map<std::string, int> offsets;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!it.value().is_number_integer()) {
      throw Error(path, "offset of camera '" + it.key() + "' is not an integer");
    }
    offsets[it.key()] = it.value().get<int>();
  }
  return offsets;
}

}  // namespace muybridge::tracking
