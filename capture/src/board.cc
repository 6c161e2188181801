#include "muybridge/capture/board.h"

#include <cmath>
#include <utility>
#include <vector>

#include "muybridge/capture/io.h"

namespace muybridge {
namespace fs = std::filesystem;

namespace {

// Code counts of the apriltag library's families (checked against libapriltag 3).
int FamilySize(const std::string& family) {
  static const std::pair<const char*, int> kSizes[] = {{"tag16h5", 30},
                                                       {"tag25h9", 35},
                                                       {"tag36h10", 2320},
                                                       {"tag36h11", 587},
                                                       {"tagCircle21h7", 38},
                                                       {"tagCircle49h12", 65535},
                                                       {"tagCustom48h12", 42211},
                                                       {"tagStandard41h12", 2115},
                                                       {"tagStandard52h13", 48714}};
  for (const auto& [name, size] : kSizes)
    if (family == name) return size;
  return -1;
}

}  // namespace

int BoardSpec::Index(int tag_id) const {
  const int i = tag_id - first_id;
  if (i >= 0 && i < num_tags()) return i;
  const int j = tag_id - back_first_id;
  if (two_faced() && j >= 0 && j < num_tags()) return num_tags() + j;
  return -1;
}

int BoardSpec::Face(int tag_id) const {
  const int i = Index(tag_id);
  return i < 0 ? -1 : i / num_tags();
}

std::vector<int> BoardSpec::TagIds() const {
  std::vector<int> ids;
  for (int i = 0; i < num_tags(); ++i) ids.push_back(first_id + i);
  if (two_faced())
    for (int i = 0; i < num_tags(); ++i) ids.push_back(back_first_id + i);
  return ids;
}

Eigen::Vector3d BoardSpec::TagCenterInBoard(int tag_id) const {
  return BoardFromTag(tag_id).translation();
}

Eigen::Vector3d BoardSpec::CornerInBoard(int tag_id, int k) const {
  const double h = 0.5 * tag_size;
  // Corner k in the tag's frame (x right, y up): 0 bottom-left, then counter-clockwise.
  static const double kSign[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
  if (k < -1 || k > 3)
    throw Error("board: corner " + std::to_string(k) + " does not exist (0-3, -1)");
  const Eigen::Isometry3d T = BoardFromTag(tag_id);
  if (k < 0) return T.translation();
  return T * Eigen::Vector3d(kSign[k][0] * h, kSign[k][1] * h, 0);
}

Eigen::Isometry3d BoardSpec::BoardFromTag(int tag_id) const {
  const int index = Index(tag_id);
  if (index < 0) throw Error("board: tag " + std::to_string(tag_id) + " is not on the board");
  const bool back = index >= num_tags();
  const int i = index % num_tags();
  const int row = i / cols, col = i % cols;
  const double x = (col - 0.5 * (cols - 1)) * pitch(), z = (row - 0.5 * (rows - 1)) * pitch();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  // Columns: the tag's x, y (up) and z (out of the face) in board coordinates.
  if (!back) {
    T.linear() << 1, 0, 0,  //
        0, 0, 1,            //
        0, -1, 0;
    T.translation() = Eigen::Vector3d(x, 0.0, z);
  } else {
    // Seen from the back, the columns run along board -x.
    T.linear() << -1, 0, 0,  //
        0, 0, -1,            //
        0, -1, 0;
    T.translation() = Eigen::Vector3d(-x, -thickness, z);
  }
  return T;
}

bool BoardSpec::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (family.empty()) return fail("'family' is empty");
  if (rows < 1 || cols < 1) return fail("'rows' and 'cols' must be at least 1");
  if (!(tag_size > 0) || !std::isfinite(tag_size)) return fail("'tag_size' must be positive");
  if (!(gap >= 0) || !std::isfinite(gap)) return fail("'gap' must be zero or positive");
  if (first_id < 0) return fail("'first_id' must not be negative");
  const int n = FamilySize(family);
  if (n > 0 && first_id + num_tags() > n)
    return fail("ids " + std::to_string(first_id) + "-" +
                std::to_string(first_id + num_tags() - 1) + " do not all exist in " + family +
                " (" + std::to_string(n) + " codes)");
  if (two_faced()) {
    if (!(thickness >= 0) || !std::isfinite(thickness))
      return fail("'thickness' must be zero or positive");
    if (back_first_id < first_id + num_tags() && first_id < back_first_id + num_tags())
      return fail("the back's ids overlap the front's");
    if (n > 0 && back_first_id + num_tags() > n)
      return fail("back ids " + std::to_string(back_first_id) + "-" +
                  std::to_string(back_first_id + num_tags() - 1) + " do not all exist in " +
                  family + " (" + std::to_string(n) + " codes)");
  }
  return true;
}

BoardSpec ReadBoard(const fs::path& path) {
  const nlohmann::json j = ReadJsonFile(path);
  if (!j.is_object()) throw Error(path, "expected a JSON object");
  BoardSpec b;
  b.family = JsonGet<std::string>(j, "family", path);
  b.rows = JsonGet<int>(j, "rows", path);
  b.cols = JsonGet<int>(j, "cols", path);
  b.tag_size = JsonGet<double>(j, "tag_size", path);
  b.gap = JsonGet<double>(j, "gap", path);
  b.first_id = JsonGet<int>(j, "first_id", path);
  if (j.contains("back_first_id")) {
    b.back_first_id = JsonGet<int>(j, "back_first_id", path);
    if (b.back_first_id < 0) throw Error(path, "'back_first_id' must not be negative");
    b.thickness = JsonGet<double>(j, "thickness", path);
  }
  std::string why;
  if (!b.IsValid(&why)) throw Error(path, why);
  return b;
}

void WriteBoard(const fs::path& path, const BoardSpec& b) {
  std::string why;
  if (!b.IsValid(&why)) throw Error(path, "not written: " + why);
  nlohmann::json j = {{"family", b.family},     {"rows", b.rows}, {"cols", b.cols},
                      {"tag_size", b.tag_size}, {"gap", b.gap},   {"first_id", b.first_id}};
  if (b.two_faced()) j["back_first_id"] = b.back_first_id, j["thickness"] = b.thickness;
  WriteFileAtomic(path, j.dump(2) + "\n");
}

}  // namespace muybridge
