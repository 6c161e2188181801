// Retargets a synthetic scene's true motion onto a real character file, as `muybridge
// retarget` would retarget a solved take, for the JavaScript checks in tests/js/ (the
// Khronos validator, three.js playback and the contact sheet's ground check):
//
//   muybridge_retarget_scene_sample SCENE TARGET OUT.glb [--frames N]
//
// SCENE is a MakeScene name (travelling, 60 fps, N frames: 60 by default); TARGET a .glb,
// .gltf, .bvh or subject.json; the map is the shipped one that fits. Prints the retarget
// figures. Exits 77 (ctest: skipped) when TARGET is absent.
#include <Eigen/Core>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>

#include "muybridge/capture/io.h"
#include "muybridge/retarget/export.h"
#include "muybridge/retarget/retarget.h"
#include "muybridge/retarget/target.h"
#include "muybridge/synth/synth.h"

namespace fs = std::filesystem;
namespace rt = muybridge::retarget;

int main(int argc, char** argv) {
  if (argc != 4 && !(argc == 6 && std::string(argv[4]) == "--frames")) {
    std::cerr << "usage: muybridge_retarget_scene_sample SCENE TARGET OUT.glb [--frames N]\n";
    return 2;
  }
  const fs::path target_file = argv[2], out = argv[3];
  const int frames = argc == 6 ? std::atoi(argv[5]) : 60;
  if (frames < 3) {
    std::cerr << "--frames must be at least 3\n";
    return 2;
  }
  if (!fs::exists(target_file)) {
    std::cerr << target_file.string() << " is absent: skipped\n";
    return 77;
  }
  try {
    muybridge::synth::SceneOptions scene_options;
    scene_options.travel = true;
    const muybridge::synth::Scene scene = muybridge::synth::MakeScene(argv[1], scene_options);
    muybridge::ik::Motion motion;
    motion.fps = 60;
    for (int f = 0; f < frames; ++f) {
      motion.frames.push_back(f);
      motion.poses.push_back(scene.pose_at(f / motion.fps));
    }
    const rt::Target target = rt::ReadTarget(target_file);
    fs::path chosen;
    std::optional<rt::JointMap> map;
    for (const fs::path& folder : rt::MapSearchPath())
      if ((map = rt::FindMap(folder, scene.subject, target.skeleton, &chosen))) break;
    if (!map) throw muybridge::Error(target_file, "no shipped map fits scene " + scene.subject.name);
    rt::RetargetOptions options;
    if (target.rest_ground_y) options.target_ground_y = *target.rest_ground_y;
    options.target_soles = target.soles;
    rt::RetargetSummary summary;
    const muybridge::ik::Motion moved =
        rt::RetargetMotion(scene.subject, motion, target.skeleton, *map, options, &summary);
    if (target.kind == rt::TargetKind::kGltf)
      rt::WriteGltfTarget(out, target, moved, "retarget");
    else
      rt::WriteGltfClip(out, target.skeleton, moved, {});
    std::printf("%s -> %s (map %s): foot_skate_mm %.4f (unplanted %.3f), ground_offset_m %.4f, "
                "max_plant_error_mm %.4f, contact intervals %d\n",
                argv[1], target_file.filename().string().c_str(), chosen.filename().string().c_str(),
                summary.foot_skate_mm, summary.foot_skate_unplanted_mm, summary.ground_offset_m,
                summary.max_plant_error_mm, summary.contact_intervals);
  } catch (const muybridge::Error& e) {
    std::cerr << e.what() << "\n";
    return 1;
  }
  return 0;
}
