// Writes a retargeted clip onto the Khronos Fox (its own mesh, skin, texture and clips, the
// new animation first) for the JavaScript checks in tests/js/ (validator, three.js).
// Usage: muybridge_retarget_sample FOX.glb OUT.glb. Exits 77 (ctest: skipped) when FOX.glb
// is absent.
#include <Eigen/Core>
#include <cmath>
#include <filesystem>
#include <iostream>

#include "muybridge/capture/io.h"
#include "muybridge/retarget/retarget.h"
#include "muybridge/retarget/target.h"

int main(int argc, char** argv) {
  namespace rt = muybridge::retarget;
  if (argc != 3) {
    std::cerr << "usage: muybridge_retarget_sample FOX.glb OUT.glb\n";
    return 2;
  }
  if (!std::filesystem::exists(argv[1])) {
    std::cerr << argv[1] << " is absent: skipped\n";
    return 77;
  }
  try {
    const rt::Target fox = rt::ReadTarget(argv[1]);
    // The Fox's own skeleton as the source: 1 s at 30 fps, walking forward and swinging
    // every joint a little.
    muybridge::ik::Motion m;
    m.fps = 30;
    for (int f = 0; f < 30; ++f) {
      Eigen::VectorXd q = Eigen::VectorXd::Zero(fox.skeleton.num_dofs());
      q[2] = 0.5 * f / m.fps;
      for (int d = 3; d < q.size(); ++d) q[d] = 0.2 * std::sin(0.3 * f + d);
      m.frames.push_back(f);
      m.poses.push_back(q);
    }
    rt::RetargetOptions options;
    const muybridge::ik::Motion out =
        rt::RetargetMotion(fox.skeleton, m, fox.skeleton, rt::MatchByName(fox.skeleton, fox.skeleton),
                           options, nullptr);
    rt::WriteGltfTarget(argv[2], fox, out, "retarget");
  } catch (const muybridge::Error& e) {
    std::cerr << e.what() << "\n";
    return 1;
  }
  return 0;
}
