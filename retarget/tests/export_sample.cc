// Writes the sample clip of the export tests' skeleton (usage: muybridge_export_sample
// OUT.glb), which ctest then checks with tests/js/validate.mjs and tests/js/play.mjs.
#include <exception>
#include <iostream>

#include "muybridge/retarget/export.h"
#include "test_skeleton.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: " << argv[0] << " OUT.glb\n";
    return 2;
  }
  try {
    const muybridge::ik::Skeleton s = muybridge::retarget::testing::TestSkeleton();
    const muybridge::ik::Motion m = muybridge::retarget::testing::TestMotion(s);
    muybridge::retarget::GltfExportOptions options;
    options.binary = true;
    muybridge::retarget::WriteGltfClip(argv[1], s, m, options);
    std::cout << "wrote " << argv[1] << " (" << s.joints.size() << " joints, " << m.poses.size()
              << " keys)\n";
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
