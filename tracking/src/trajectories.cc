// Gap filling of 3D marker trajectories and the observations of single-camera views.
#include "muybridge/tracking/trajectories.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <tuple>

#include "muybridge/capture/io.h"

namespace muybridge::tracking {

bool GapFillOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) {
    if (error != nullptr) *error = m;
    return false;
  };
  if (max_gap_frames < 0) return fail("max_gap_frames must be >= 0");
  if (context_samples < 0) return fail("context_samples must be >= 0");
  if (max_context_frames < 1) return fail("max_context_frames must be >= 1");
  return true;
}

namespace {

// The cubic through (ta, xa) and (tb, xb), in u = (t - ta) / (tb - ta):
//   p(u) = xa + (xb - xa)·u + u(u-1)·(c0 + c1·(u - 1/2)),
// with c0, c1 least-squares fitted to the context samples (c1 = 0 with one sample, both
// 0 with none). Evaluated at the frames strictly between ta and tb.
std::vector<Eigen::Vector3d> FillCubic(
    int ta, const Eigen::Vector3d& xa, int tb, const Eigen::Vector3d& xb,
    const std::vector<std::pair<int, Eigen::Vector3d>>& context) {
  const double span = tb - ta;
  auto u_of = [&](double t) { return (t - ta) / span; };
  auto line = [&](double u) -> Eigen::Vector3d { return xa + (xb - xa) * u; };
  const int n = static_cast<int>(context.size());
  const int k = std::min(2, n);
  Eigen::Matrix<double, Eigen::Dynamic, 3> c = Eigen::Matrix<double, Eigen::Dynamic, 3>::Zero(2, 3);
  if (k > 0) {
    Eigen::MatrixXd phi(n, k);
    Eigen::Matrix<double, Eigen::Dynamic, 3> r(n, 3);
    for (int j = 0; j < n; ++j) {
      const double u = u_of(context[j].first), q = u * (u - 1);
      phi(j, 0) = q;
      if (k > 1) phi(j, 1) = q * (u - 0.5);
      r.row(j) = (context[j].second - line(u)).transpose();
    }
    c.topRows(k) = phi.colPivHouseholderQr().solve(r);
  }
  std::vector<Eigen::Vector3d> out;
  for (int t = ta + 1; t < tb; ++t) {
    const double u = u_of(t), q = u * (u - 1);
    out.push_back(line(u) + q * (c.row(0).transpose() + (u - 0.5) * c.row(1).transpose()));
  }
  return out;
}

}  // namespace

void FillGaps(std::vector<Marker3d>* markers, const GapFillOptions& options,
              GapFillSummary* summary) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("gap filling options: " + error);
  GapFillSummary s;
  // Indices of the rows by (tag, corner, frame).
  std::vector<size_t> order(markers->size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  const std::vector<Marker3d>& m = *markers;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return std::tie(m[a].tag, m[a].corner, m[a].frame) <
           std::tie(m[b].tag, m[b].corner, m[b].frame);
  });
  std::vector<Marker3d> added;
  for (size_t b = 0; b < order.size();) {
    size_t e = b + 1;
    while (e < order.size() && m[order[e]].tag == m[order[b]].tag &&
           m[order[e]].corner == m[order[b]].corner) {
      ++e;
    }
    // One trajectory: order[b..e), frames ascending (a repeated frame counts once).
    for (size_t i = b; i + 1 < e; ++i) {
      const Marker3d& a = m[order[i]];
      const Marker3d& z = m[order[i + 1]];
      const int missing = z.frame - a.frame - 1;
      if (missing <= 0) continue;
      if (missing > options.max_gap_frames) {
        ++s.long_gaps;
        s.long_gap_samples += missing;
        s.unfilled.push_back({a.tag, a.corner, a.frame + 1, z.frame - 1});
        continue;
      }
      std::vector<std::pair<int, Eigen::Vector3d>> context;
      int last = a.frame;
      for (size_t j = i; j > b && static_cast<int>(context.size()) < options.context_samples;) {
        --j;
        const Marker3d& c = m[order[j]];
        if (c.frame >= last) continue;  // repeated frame
        if (a.frame - c.frame > options.max_context_frames) break;
        context.emplace_back(c.frame, c.x);
        last = c.frame;
      }
      const size_t before = context.size();
      last = z.frame;
      for (size_t j = i + 2;
           j < e && static_cast<int>(context.size() - before) < options.context_samples; ++j) {
        const Marker3d& c = m[order[j]];
        if (c.frame <= last) continue;
        if (c.frame - z.frame > options.max_context_frames) break;
        context.emplace_back(c.frame, c.x);
        last = c.frame;
      }
      const std::vector<Eigen::Vector3d> fill = FillCubic(a.frame, a.x, z.frame, z.x, context);
      for (int t = 0; t < missing; ++t) {
        Marker3d f;
        f.frame = a.frame + 1 + t;
        f.tag = a.tag;
        f.corner = a.corner;
        f.x = fill[t];
        f.ncams = 0;
        f.reproj_px = 0;
        f.filled = true;
        added.push_back(f);
      }
      ++s.filled_gaps;
      s.filled_samples += missing;
    }
    b = e;
  }
  markers->insert(markers->end(), added.begin(), added.end());
  std::stable_sort(markers->begin(), markers->end(), [](const Marker3d& a, const Marker3d& b) {
    return std::tie(a.frame, a.tag, a.corner) < std::tie(b.frame, b.tag, b.corner);
  });
  if (summary != nullptr) *summary = std::move(s);
}

std::vector<Observation2d> SingleViewObservations(const std::vector<Observation2d>& obs,
                                                  int min_cameras) {
  // Cameras that saw each (frame, tag) with a corner 0-3.
  std::map<std::pair<int, int>, std::set<std::string>> cameras;
  for (const Observation2d& o : obs) {
    if (o.corner >= 0 && o.corner <= 3 && std::isfinite(o.u) && std::isfinite(o.v)) {
      cameras[{o.frame, o.tag}].insert(o.camera);
    }
  }
  // One row per (frame, camera, tag, corner): detected first, then the larger margin.
  std::map<std::tuple<int, std::string, int, int>, const Observation2d*> best;
  for (const Observation2d& o : obs) {
    auto it = cameras.find({o.frame, o.tag});
    if (it == cameras.end() || static_cast<int>(it->second.size()) >= min_cameras ||
        it->second.count(o.camera) == 0) {
      continue;
    }
    const Observation2d*& b = best[{o.frame, o.camera, o.tag, o.corner}];
    const auto rank = [](const Observation2d* x) { return x->source == "detected" ? 0 : 1; };
    if (b == nullptr || rank(&o) < rank(b) || (rank(&o) == rank(b) && o.margin > b->margin)) {
      b = &o;
    }
  }
  std::vector<Observation2d> out;
  out.reserve(best.size());
  for (const auto& [key, o] : best) out.push_back(*o);
  return out;
}

}  // namespace muybridge::tracking
