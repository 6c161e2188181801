// The `retarget` stage (retarget_stage.h).
#include "retarget_stage.h"

#include <chrono>
#include <string>

#include "muybridge/capture/io.h"
#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"
#include "muybridge/retarget/bvh.h"
#include "muybridge/retarget/export.h"
#include "muybridge/retarget/retarget.h"
#include "muybridge/retarget/target.h"
#include "pipeline.h"

namespace muybridge::app {

namespace fs = std::filesystem;
using nlohmann::json;

json RunRetarget(const fs::path& dir, const RetargetStageOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  std::error_code ec;
  ik::Skeleton source;
  ik::Motion motion;
  if (!options.source_bvh.empty()) {
    const retarget::Target as_skeleton = retarget::ReadTarget(options.source_bvh);  // units
    retarget::BvhToSkeletonMotion(retarget::ReadBvh(options.source_bvh),
                                  as_skeleton.metres_per_unit, &source, &motion);
    source.name = options.source_bvh.stem().string();
    fs::create_directories(dir, ec);
    if (motion.poses.empty()) throw Error(options.source_bvh, "the recording has no frames");
  } else {
    if (!fs::is_directory(dir, ec)) throw Error(dir, "results folder not found");
    const fs::path subject_file = SolvedSubjectPath(dir);
    if (!fs::exists(subject_file, ec))
      throw Error(subject_file, "not found (run 'muybridge track' first)");
    source = ik::ReadSubject(subject_file);
    const fs::path motion_file = dir / "motion.csv";
    if (!fs::exists(motion_file, ec))
      throw Error(motion_file, "not found (run 'muybridge solve' first)");
    motion = ik::ReadMotionCsv(motion_file, source);
    if (motion.poses.empty()) throw Error(motion_file, "no solved frames to retarget");
  }
  if (options.target.empty()) throw Error("retarget: --target is required");
  const retarget::Target target = retarget::ReadTarget(options.target);

  retarget::JointMap map;
  std::string map_name;
  if (!options.map.empty()) {
    map = retarget::ReadJointMap(options.map);
    map.Validate(source, target.skeleton, options.map.string());
    map_name = options.map.string();
  } else {
    bool found = false;
    for (const fs::path& folder : retarget::MapSearchPath()) {
      fs::path chosen;
      if (auto m = retarget::FindMap(folder, source, target.skeleton, &chosen)) {
        map = *m;
        map_name = chosen.string();
        found = true;
        break;
      }
    }
    if (!found) {
      map = retarget::MatchByName(source, target.skeleton);
      map_name = "by name";
      if (map.joints.empty())
        throw Error(options.target, "no shipped map fits this target and no joint names match '" +
                                        source.name + "'; give one with --map");
    }
  }

  retarget::RetargetOptions ro;
  ro.in_place = options.in_place;
  ro.plant = options.plant;
  if (target.rest_ground_y) ro.target_ground_y = *target.rest_ground_y;
  ro.target_soles = target.soles;
  retarget::RetargetSummary summary;
  const ik::Motion out =
      retarget::RetargetMotion(source, motion, target.skeleton, map, ro, &summary);

  const std::string stem = options.target.stem().string();
  const fs::path out_dir = dir / "retarget";
  fs::create_directories(out_dir);
  const fs::path glb = out_dir / (stem + ".glb");
  json files = json::array();
  if (target.kind == retarget::TargetKind::kGltf) {
    retarget::WriteGltfTarget(glb, target, out, "retarget");
    files.push_back(glb.filename().string());
  } else {
    retarget::GltfExportOptions go;
    retarget::WriteGltfClip(glb, target.skeleton, out, go);
    const fs::path bvh = out_dir / (stem + ".bvh");
    retarget::WriteBvh(bvh, target.skeleton, out);
    files.push_back(glb.filename().string());
    files.push_back(bvh.filename().string());
  }
  json figures = {
      {"target", options.target.filename().string()},
      {"foot_skate_mm", summary.foot_skate_mm},
      {"joint_limit_violations",
       summary.joint_limit_violations ? json(*summary.joint_limit_violations) : json(nullptr)},
      {"foot_skate_unplanted_mm", summary.foot_skate_unplanted_mm},
      {"max_plant_error_mm", summary.max_plant_error_mm},
      {"ground_offset_m", summary.ground_offset_m},
      {"source_ground_velocity",
       {summary.source_ground_velocity.x(), summary.source_ground_velocity.y(),
        summary.source_ground_velocity.z()}},
      {"contact_intervals", summary.contact_intervals},
      {"contact_frames", summary.contact_frames},
      {"clamped_dofs", summary.clamped_dofs},
      {"mapped_joints", summary.mapped_joints},
      {"root_scale", summary.root_scale},
      {"map", map_name},
      {"planted", options.plant},
      {"in_place", options.in_place},
      {"frames", static_cast<int>(out.poses.size())},
      {"fps", out.fps},
      {"target_metres_per_unit", target.metres_per_unit},
      {"source", options.source_bvh.empty() ? std::string("motion.csv")
                                            : options.source_bvh.filename().string()},
      {"files", files},
      {"wall_s", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}};
  WriteFileAtomic(out_dir / (stem + ".json"), figures.dump(2) + "\n");
  WriteStageRecord(dir, "retarget", figures);
  return figures;
}

}  // namespace muybridge::app
