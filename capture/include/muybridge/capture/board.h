// The calibration board (DESIGN.md §4): a planar grid of AprilTags, described by
// calib/board.json as {"family", "rows", "cols", "tag_size", "gap", "first_id"}.
//
// Layout. Tags sit in `rows` x `cols` cells, in row-major order from the top-left as the
// board's front is seen; tag ids run from `first_id` in that order (tag index
// i = row * cols + col, id = first_id + i). The tag pitch (centre to centre) is
// tag_size + gap, where tag_size is the edge of a tag's outer black square.
//
// Board frame (metres): origin at the board's centre, x towards increasing column, z towards
// increasing row (down the board as its front is seen), y out of the front. So a board lying
// face up has y up, and a tag seen upright from the front has
//   its x (right)          along board +x,
//   its up                 along board -z,
//   its face normal (out)  along board +y,
// i.e. board_from_tag = [x | -z | y] placed at the tag's centre (a proper rotation).
//
// Corners follow DESIGN.md §2 and ik::Marker: corner k of the upright tag is
//   0 bottom-left, 1 bottom-right, 2 top-right, 3 top-left (-1: the centre),
// so in the board frame, with s = tag_size and c the tag's centre,
//   0: c + (-s/2, 0, +s/2)   1: c + (+s/2, 0, +s/2)   2: c + (+s/2, 0, -s/2)   3: c + (-s/2, 0,
//   -s/2).
//
// A two-faced board (optional keys "back_first_id" and "thickness"): the back carries the
// same grid, in row-major order from the top-left as the back is seen (the board turned
// about its vertical axis, board z), ids from back_first_id, in the plane y = -thickness.
// A back tag seen upright from the back has its x along board -x, its up along board -z
// and its normal along board -y: board_from_tag = [-x | -z | -y]. A board filmed from both
// sides at once links cameras that face each other (the muybridge-line rig).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

namespace muybridge {

struct BoardSpec {
  std::string family = "tag36h11";  // AprilTag family name, as the apriltag library spells it
  int rows = 5;                     // tag rows (top to bottom as the front is seen)
  int cols = 7;                     // tag columns (left to right)
  double tag_size = 0.06;           // metres, edge of a tag's outer black square
  double gap = 0.015;               // metres, between neighbouring black squares
  int first_id = 0;                 // id of the top-left tag
  int back_first_id = -1;           // id of the back's top-left tag (-1: no tags on the back)
  double thickness = 0.01;          // metres from the front's tag plane to the back's

  bool two_faced() const { return back_first_id >= 0; }
  int num_tags() const { return rows * cols; }     // tags on one face
  double pitch() const { return tag_size + gap; }  // metres, centre to centre
  // Index (row * cols + col) of a tag id, num_tags() + (row * cols + col) for a back tag, or
  // -1 when the tag is not on this board.
  int Index(int tag_id) const;
  // 0 for a tag on the front, 1 on the back, -1 not on the board.
  int Face(int tag_id) const;
  // Every tag id: the front's, then the back's.
  std::vector<int> TagIds() const;
  bool Contains(int tag_id) const { return Index(tag_id) >= 0; }

  // Centre of a tag in the board frame. Throws Error when the tag is not on the board.
  Eigen::Vector3d TagCenterInBoard(int tag_id) const;
  // Corner k (0-3) of a tag in the board frame, or its centre for k = -1 (numbering above).
  // Throws Error for a tag not on the board or a bad k.
  Eigen::Vector3d CornerInBoard(int tag_id, int k) const;
  // The tag's frame (ik::Marker's: x right, y up, z out of the face) in the board frame.
  Eigen::Isometry3d BoardFromTag(int tag_id) const;

  // Checks the values: rows, cols >= 1, tag_size > 0, gap >= 0, first_id >= 0, a family
  // name, and for the families whose size is known that the ids exist; for a two-faced
  // board, thickness >= 0 and back ids that exist and do not overlap the front's. False
  // with a reason.
  bool IsValid(std::string* error) const;
};

// Reads calib/board.json ("back_first_id" and "thickness" optional: a one-faced board
// without them). Throws Error naming the file for malformed JSON, a missing or mistyped
// key, or values that fail IsValid.
BoardSpec ReadBoard(const std::filesystem::path& path);
// Writes it atomically (WriteFileAtomic), the back's keys only for a two-faced board.
// Throws Error naming the file for an invalid spec.
void WriteBoard(const std::filesystem::path& path, const BoardSpec& board);

}  // namespace muybridge
