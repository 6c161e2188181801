// Motion files (DESIGN.md §5): motion.csv, motion.mot (OpenSim storage) and joints3d.csv.
// In memory a pose is the DOF vector of Skeleton::num_dofs() in metres and radians; the
// files carry degrees.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "muybridge/ik/skeleton.h"

namespace muybridge::ik {

struct Motion {
  double fps = 60;
  std::vector<int> frames;             // frame numbers (truth clock)
  std::vector<Eigen::VectorXd> poses;  // one DOF vector per frame (metres, radians)
  // Index into frames/poses of a frame number, or -1.
  int IndexOf(int frame) const;
};

void WriteMotionCsv(const std::filesystem::path& path, const Skeleton& s, const Motion& m);
// Reads motion.csv; its DOF columns must be those of `s` (Skeleton::DofNames()).
Motion ReadMotionCsv(const std::filesystem::path& path, const Skeleton& s);
void WriteMotionMot(const std::filesystem::path& path, const Skeleton& s, const Motion& m);

// joints3d.csv: frame,joint,x,y,z — joint centres (link frame origins) in the world.
void WriteJoints3dCsv(const std::filesystem::path& path, const Skeleton& s, const Motion& m);
// frame -> joint name -> position
using Joints3d = std::map<int, std::map<std::string, Eigen::Vector3d>>;
Joints3d ReadJoints3dCsv(const std::filesystem::path& path);

}  // namespace muybridge::ik
