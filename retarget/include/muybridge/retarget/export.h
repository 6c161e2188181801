// Export of a solved motion: glTF 2.0 (a skinned mesh of the subject, one box per bone,
// with one animation holding every channel) and BVH.
#pragma once

#include <filesystem>

#include "muybridge/ik/motion.h"
#include "muybridge/ik/skeleton.h"

namespace muybridge::retarget {

struct GltfExportOptions {
  bool binary = true;  // .glb (true) or .gltf with the buffer embedded as a data URI
  bool IsValid(std::string* error) const;
};

// Writes the clip; atomic (temporary name, then rename). Throws Error on failure.
void WriteGltfClip(const std::filesystem::path& path, const ik::Skeleton& s, const ik::Motion& m,
                   const GltfExportOptions& options);

// BVH (MotionBuilder, Blender): the skeleton's hierarchy with the rest offsets, channels
// per joint (the root with positions), angles in degrees, lengths in metres... see docs.
void WriteBvh(const std::filesystem::path& path, const ik::Skeleton& s, const ik::Motion& m);

}  // namespace muybridge::retarget
