// DropOffSquareCorners (tracks.h): triangulated tag corners checked against their tag's
// square.
#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "muybridge/capture/io.h"
#include "muybridge/tracking/tracks.h"

namespace muybridge::tracking {

bool SquareCheckOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& e) {
    if (error) *error = e;
    return false;
  };
  if (!(tolerance_fraction > 0) || !std::isfinite(tolerance_fraction))
    return fail("square check tolerance_fraction must be positive");
  if (!(min_tolerance_m >= 0) || !std::isfinite(min_tolerance_m))
    return fail("square check min_tolerance_m must not be negative");
  return true;
}

void DropOffSquareCorners(std::vector<Marker3d>* markers, const std::map<int, double>& edge_m,
                          const SquareCheckOptions& options, SquareCheckSummary* summary) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("triangulate: " + error);
  SquareCheckSummary sum;
  // Indices of each (frame, tag)'s triangulated corners 0-3.
  std::map<std::pair<int, int>, std::vector<size_t>> squares;
  for (size_t i = 0; i < markers->size(); ++i) {
    const Marker3d& m = (*markers)[i];
    if (m.filled || m.corner < 0 || m.corner > 3 || !edge_m.count(m.tag)) continue;
    squares[{m.frame, m.tag}].push_back(i);
  }
  std::vector<char> drop(markers->size(), 0);
  for (auto& [key, corners] : squares) {
    const double edge = edge_m.at(key.second);
    const double tolerance = std::max(options.min_tolerance_m, options.tolerance_fraction * edge);
    sum.checked += static_cast<long>(corners.size());
    while (corners.size() >= 2) {
      // Each corner's worst disagreement with the others of its square.
      std::vector<double> worst(corners.size(), 0.0);
      for (size_t a = 0; a < corners.size(); ++a)
        for (size_t b = a + 1; b < corners.size(); ++b) {
          const Marker3d& ma = (*markers)[corners[a]];
          const Marker3d& mb = (*markers)[corners[b]];
          const bool diagonal = (ma.corner - mb.corner + 4) % 4 == 2;
          const double expected = diagonal ? edge * std::sqrt(2.0) : edge;
          const double off = std::abs((ma.x - mb.x).norm() - expected);
          worst[a] = std::max(worst[a], off);
          worst[b] = std::max(worst[b], off);
        }
      const size_t w = std::max_element(worst.begin(), worst.end()) - worst.begin();
      if (worst[w] <= tolerance) break;
      if (corners.size() == 2) {
        drop[corners[0]] = drop[corners[1]] = 1;
        sum.dropped += 2;
        break;
      }
      drop[corners[w]] = 1;
      ++sum.dropped;
      corners.erase(corners.begin() + static_cast<long>(w));
    }
  }
  size_t out = 0;
  for (size_t i = 0; i < markers->size(); ++i)
    if (!drop[i]) (*markers)[out++] = (*markers)[i];
  markers->resize(out);
  if (summary) *summary = sum;
}

}  // namespace muybridge::tracking
