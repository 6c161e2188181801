// The `retarget` stage: DIR/motion.csv on DIR/inputs/subject.json -> DIR/retarget/<stem>.glb
// (+ <stem>.bvh for targets without a mesh) and DIR/retarget/<stem>.json (the figures).
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>

namespace muybridge::app {

struct RetargetStageOptions {
  std::filesystem::path target;  // .glb/.gltf, .bvh or subject .json
  std::filesystem::path map;     // empty: a shipped map that fits, else joints matched by name
  bool in_place = false;
  bool plant = true;
  // A BVH recording as the motion source instead of DIR/motion.csv on DIR/inputs/subject.json
  // (units as for a BVH target: CMU units for the CMU skeleton); DIR then only receives the
  // output and is created when absent.
  std::filesystem::path source_bvh;
};

// Returns the figures written to <stem>.json. Throws muybridge::Error naming the file.
nlohmann::json RunRetarget(const std::filesystem::path& dir, const RetargetStageOptions& options);

}  // namespace muybridge::app
