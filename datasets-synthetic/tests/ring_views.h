// Test helper shared by the scene tests (horse_test.cc, human_test.cc): how often a rig's
// cameras see each segment's tags.
#pragma once

#include <functional>
#include <vector>

#include "muybridge/synth/synth.h"

namespace muybridge::synth {

// Per segment (joint index of scene.subject), the number of `frames` poses, at
// t = duration·i/frames, in which at least two cameras of `rig` each see one of its tags
// that `counts` accepts (rendered at supersample 1).
inline std::vector<int> FramesSeenByTwoCameras(const Scene& scene, const Rig& rig, double duration,
                                               int frames,
                                               const std::function<bool(const TagView&)>& counts) {
  const ik::Skeleton& s = scene.subject;
  RenderOptions ro;
  ro.supersample = 1;
  Renderer renderer(s, ro);
  const int nseg = static_cast<int>(s.joints.size());
  std::vector<int> good(nseg, 0);
  for (int i = 0; i < frames; ++i) {
    const Eigen::VectorXd q = scene.pose_at(duration * i / frames);
    std::vector<int> cams(nseg, 0);
    for (const Camera& cam : rig.cameras) {
      const View v = renderer.Render(q, cam);
      std::vector<bool> any(nseg, false);
      for (size_t m = 0; m < v.tags.size(); ++m)
        if (counts(v.tags[m])) any[s.markers[m].segment] = true;
      for (int j = 0; j < nseg; ++j) cams[j] += any[j] ? 1 : 0;
    }
    for (int j = 0; j < nseg; ++j) good[j] += cams[j] >= 2 ? 1 : 0;
  }
  return good;
}

}  // namespace muybridge::synth
