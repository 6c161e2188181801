#include "muybridge/ik/motion.h"

#include <sstream>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"

namespace muybridge::ik {
namespace fs = std::filesystem;

int Motion::IndexOf(int frame) const {
  for (size_t i = 0; i < frames.size(); ++i)
    if (frames[i] == frame) return static_cast<int>(i);
  return -1;
}

static double ToFile(int dof, double v) { return dof < 3 ? v : v * 180.0 / M_PI; }
static double FromFile(int dof, double v) { return dof < 3 ? v : v * M_PI / 180.0; }

void WriteMotionCsv(const fs::path& path, const Skeleton& s, const Motion& m) {
  std::ostringstream out;
  out << "frame,time";
  for (const auto& n : s.DofNames()) out << ',' << n;
  out << '\n';
  for (size_t i = 0; i < m.frames.size(); ++i) {
    out << m.frames[i] << ',' << FormatDouble(m.frames[i] / m.fps, 12);
    for (int d = 0; d < m.poses[i].size(); ++d) out << ',' << FormatDouble(ToFile(d, m.poses[i][d]), 12);
    out << '\n';
  }
  WriteFileAtomic(path, out.str());
}

Motion ReadMotionCsv(const fs::path& path, const Skeleton& s) {
  const CsvTable t = ReadCsvFile(path);
  const auto names = s.DofNames();
  if (t.header.size() != names.size() + 2 || t.header[0] != "frame" || t.header[1] != "time")
    throw Error(path, "columns do not match the subject's DOFs");
  for (size_t i = 0; i < names.size(); ++i)
    if (t.header[i + 2] != names[i]) throw Error(path, "column '" + t.header[i + 2] + "' is not DOF '" + names[i] + "'");
  Motion m;
  for (const auto& row : t.rows) {
    m.frames.push_back(static_cast<int>(ParseDouble(row[0], path)));
    const double time = ParseDouble(row[1], path);
    if (m.frames.back() > 0 && time > 0) m.fps = m.frames.back() / time;
    Eigen::VectorXd q(names.size());
    for (size_t d = 0; d < names.size(); ++d) q[d] = FromFile(static_cast<int>(d), ParseDouble(row[d + 2], path));
    m.poses.push_back(q);
  }
  return m;
}

void WriteMotionMot(const fs::path& path, const Skeleton& s, const Motion& m) {
  std::ostringstream out;
  const auto names = s.DofNames();
  out << "muybridge motion\nversion=1\nnRows=" << m.frames.size() << "\nnColumns=" << names.size() + 1
      << "\ninDegrees=yes\nendheader\n";
  out << "time";
  for (const auto& n : names) out << '\t' << n;
  out << '\n';
  for (size_t i = 0; i < m.frames.size(); ++i) {
    out << FormatDouble(m.frames[i] / m.fps, 12);
    for (int d = 0; d < m.poses[i].size(); ++d) out << '\t' << FormatDouble(ToFile(d, m.poses[i][d]), 12);
    out << '\n';
  }
  WriteFileAtomic(path, out.str());
}

void WriteJoints3dCsv(const fs::path& path, const Skeleton& s, const Motion& m) {
  std::ostringstream out;
  out << "frame,joint,x,y,z\n";
  for (size_t i = 0; i < m.frames.size(); ++i) {
    const auto frames = ComputeWorldFrames(s, m.poses[i]);
    for (size_t j = 0; j < s.joints.size(); ++j)
      out << m.frames[i] << ',' << s.joints[j].name << ',' << FormatDouble(frames[j].p.x()) << ','
          << FormatDouble(frames[j].p.y()) << ',' << FormatDouble(frames[j].p.z()) << '\n';
  }
  WriteFileAtomic(path, out.str());
}

Joints3d ReadJoints3dCsv(const fs::path& path) {
  const CsvTable t = ReadCsvFile(path);
  const int cf = t.Column("frame", path), cj = t.Column("joint", path), cx = t.Column("x", path),
            cy = t.Column("y", path), cz = t.Column("z", path);
  Joints3d out;
  for (const auto& r : t.rows)
    out[static_cast<int>(ParseDouble(r[cf], path))][r[cj]] =
        Eigen::Vector3d(ParseDouble(r[cx], path), ParseDouble(r[cy], path), ParseDouble(r[cz], path));
  return out;
}

}  // namespace muybridge::ik
