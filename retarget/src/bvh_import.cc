// BVH import (bvh.h): a small tokenizer over the file that keeps line numbers for the
// messages, a recursive HIERARCHY parser and the MOTION table.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"
#include "muybridge/retarget/bvh.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;

struct Token {
  std::string text;
  int line = 0;
};

std::vector<Token> Tokenize(const std::string& text) {
  std::vector<Token> tokens;
  int line = 1;
  size_t i = 0;
  while (i < text.size()) {
    const char c = text[i];
    if (c == '\n') {
      ++line;
      ++i;
    } else if (std::isspace(static_cast<unsigned char>(c))) {
      ++i;
    } else if (c == '{' || c == '}') {
      tokens.push_back({std::string(1, c), line});
      ++i;
    } else {
      size_t j = i;
      while (j < text.size() && !std::isspace(static_cast<unsigned char>(text[j])) &&
             text[j] != '{' && text[j] != '}')
        ++j;
      tokens.push_back({text.substr(i, j - i), line});
      i = j;
    }
  }
  return tokens;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// "Xposition" ... "Zrotation", whatever the case; empty when not a channel name.
std::string CanonicalChannel(const std::string& name) {
  const std::string l = Lower(name);
  if (l.size() != 9) return "";
  const char axis = l[0];
  if (axis != 'x' && axis != 'y' && axis != 'z') return "";
  const std::string kind = l.substr(1);
  if (kind != "position" && kind != "rotation") return "";
  std::string out = l;
  out[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(axis)));
  return out;
}

bool IsRotation(const std::string& channel) { return channel.substr(1) == "rotation"; }

char AxisLetter(const std::string& channel) {
  return static_cast<char>(std::tolower(static_cast<unsigned char>(channel[0])));
}

class Parser {
 public:
  Parser(const fs::path& path, std::vector<Token> tokens)
      : path_(path), tokens_(std::move(tokens)) {}

  BvhClip Parse() {
    BvhClip clip;
    Expect("HIERARCHY");
    const Token& root = Next();
    if (root.text != "ROOT") Fail(root.line, "expected ROOT, found '" + root.text + "'");
    ParseJoint(-1, &clip);
    Expect("MOTION");
    Expect("Frames:");
    const Token& frames_token = Next();
    const double frames = Number(frames_token);
    if (frames < 0 || frames != std::floor(frames))
      Fail(frames_token.line, "the frame count '" + frames_token.text + "' is not a count");
    // "Frame Time:" is two tokens.
    Expect("Frame");
    Expect("Time:");
    const Token& time_token = Next();
    clip.frame_time = Number(time_token);
    if (!(clip.frame_time > 0)) Fail(time_token.line, "the frame time is not positive");
    const int n = static_cast<int>(frames);
    const int num_channels = num_channels_;
    clip.values.resize(n, num_channels);
    for (int f = 0; f < n; ++f) {
      if (pos_ >= tokens_.size())
        Fail(tokens_.empty() ? 0 : tokens_.back().line,
             "the file ends in frame " + std::to_string(f) + " of " + std::to_string(n));
      const int line = tokens_[pos_].line;
      for (int c = 0; c < num_channels; ++c) {
        if (pos_ >= tokens_.size() || tokens_[pos_].line != line)
          Fail(line, "frame " + std::to_string(f) + " has " + std::to_string(c) +
                         " values, the hierarchy has " + std::to_string(num_channels) +
                         " channels");
        clip.values(f, c) = Number(tokens_[pos_++]);
      }
      if (pos_ < tokens_.size() && tokens_[pos_].line == line)
        Fail(line, "frame " + std::to_string(f) + " has more values than the " +
                       std::to_string(num_channels) + " channels of the hierarchy");
    }
    if (pos_ < tokens_.size())
      Fail(tokens_[pos_].line, "more frame rows than the " + std::to_string(n) + " announced");
    return clip;
  }

 private:
  [[noreturn]] void Fail(int line, const std::string& problem) const {
    throw Error(path_, "line " + std::to_string(line) + ": " + problem);
  }

  const Token& Next() {
    if (pos_ >= tokens_.size())
      Fail(tokens_.empty() ? 0 : tokens_.back().line, "unexpected end of file");
    return tokens_[pos_++];
  }

  void Expect(const std::string& word) {
    if (pos_ >= tokens_.size())
      Fail(tokens_.empty() ? 0 : tokens_.back().line,
           "unexpected end of file, expected '" + word + "'");
    const Token& t = tokens_[pos_++];
    if (t.text != word) Fail(t.line, "expected '" + word + "', found '" + t.text + "'");
  }

  double Number(const Token& t) const {
    const char* begin = t.text.c_str();
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(begin, &end);
    if (end == begin || *end != '\0' || errno == ERANGE || !std::isfinite(v))
      Fail(t.line, "'" + t.text + "' is not a number");
    return v;
  }

  Eigen::Vector3d Offset() {
    Expect("OFFSET");
    Eigen::Vector3d v;
    for (int k = 0; k < 3; ++k) v[k] = Number(Next());
    return v;
  }

  // After ROOT/JOINT: name { OFFSET CHANNELS (JOINT | End Site)* }
  void ParseJoint(int parent, BvhClip* clip) {
    BvhJoint joint;
    const Token& name = Next();
    if (name.text == "{") Fail(name.line, "a joint without a name");
    joint.name = name.text;
    joint.parent = parent;
    if (clip->Find(joint.name) >= 0) Fail(name.line, "joint '" + joint.name + "' appears twice");
    Expect("{");
    joint.offset = Offset();
    if (pos_ < tokens_.size() && tokens_[pos_].text == "CHANNELS") {
      ++pos_;
      const Token& count_token = Next();
      const double count = Number(count_token);
      if (count < 0 || count > 6 || count != std::floor(count))
        Fail(count_token.line, "a channel count of '" + count_token.text + "'");
      for (int c = 0; c < static_cast<int>(count); ++c) {
        const Token& ch = Next();
        const std::string canonical = CanonicalChannel(ch.text);
        if (canonical.empty()) Fail(ch.line, "unknown channel '" + ch.text + "'");
        if (std::find(joint.channels.begin(), joint.channels.end(), canonical) !=
            joint.channels.end())
          Fail(ch.line, "channel '" + ch.text + "' repeats in joint '" + joint.name + "'");
        joint.channels.push_back(canonical);
      }
    }
    joint.first_channel = num_channels_;
    num_channels_ += static_cast<int>(joint.channels.size());
    const int index = static_cast<int>(clip->joints.size());
    clip->joints.push_back(joint);
    while (true) {
      const Token& t = Next();
      if (t.text == "}") break;
      if (t.text == "JOINT") {
        ParseJoint(index, clip);
      } else if (t.text == "End") {
        Expect("Site");
        Expect("{");
        clip->joints[index].has_end_site = true;
        clip->joints[index].end_site = Offset();
        Expect("}");
      } else {
        Fail(t.line, "expected JOINT, End Site or '}' in joint '" + joint.name + "', found '" +
                         t.text + "'");
      }
    }
  }

  fs::path path_;
  std::vector<Token> tokens_;
  size_t pos_ = 0;
  int num_channels_ = 0;
};

}  // namespace

int BvhClip::Find(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

Eigen::Quaterniond BvhClip::LocalRotation(int frame, int joint) const {
  const BvhJoint& j = joints.at(joint);
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  for (size_t c = 0; c < j.channels.size(); ++c) {
    if (!IsRotation(j.channels[c])) continue;
    const double angle = values(frame, j.first_channel + c) * (M_PI / 180.0);
    R = R * ik::AxisRotation<double>(AxisLetter(j.channels[c]), angle);
  }
  return Eigen::Quaterniond(R);
}

Eigen::Vector3d BvhClip::LocalTranslation(int frame, int joint) const {
  const BvhJoint& j = joints.at(joint);
  Eigen::Vector3d t = j.offset;
  for (size_t c = 0; c < j.channels.size(); ++c) {
    if (IsRotation(j.channels[c])) continue;
    t[j.channels[c][0] - 'X'] += values(frame, j.first_channel + c);
  }
  return t;
}

BvhClip ReadBvh(const fs::path& path) {
  Parser parser(path, Tokenize(ReadTextFile(path)));
  return parser.Parse();
}

void BvhToSkeletonMotion(const BvhClip& clip, double metres_per_unit, ik::Skeleton* skeleton,
                         ik::Motion* motion) {
  if (clip.joints.empty()) throw Error("BVH clip: no joints");
  if (!(metres_per_unit > 0)) throw Error("BVH clip: metres_per_unit is not positive");
  ik::Skeleton s;
  s.name = clip.joints[0].name;
  // Per joint: the order of its DOFs, and for each DOF the column in clip.values (-1: none,
  // held at zero).
  std::vector<std::vector<int>> dof_columns(clip.joints.size());
  for (size_t i = 0; i < clip.joints.size(); ++i) {
    const BvhJoint& b = clip.joints[i];
    ik::Joint j;
    j.name = b.name;
    j.parent = b.parent;
    j.type = b.parent < 0 ? ik::JointType::kFree : ik::JointType::kSocket;
    j.offset = metres_per_unit * b.offset;
    for (size_t c = 0; c < b.channels.size(); ++c) {
      if (!IsRotation(b.channels[c])) continue;
      j.order += AxisLetter(b.channels[c]);
      j.limits.push_back(ik::DofLimit{});
      dof_columns[i].push_back(b.first_channel + static_cast<int>(c));
    }
    // Fewer than three rotation channels: the missing axes follow, held at zero.
    for (char axis : std::string("zxy")) {
      if (j.order.size() >= 3) break;
      if (j.order.find(axis) != std::string::npos) continue;
      j.order += axis;
      j.limits.push_back(ik::DofLimit{0.0, 0.0});
      dof_columns[i].push_back(-1);
    }
    s.joints.push_back(j);
  }
  s.Validate("BVH clip");

  ik::Motion m;
  m.fps = 1.0 / clip.frame_time;
  const int n = s.num_dofs();
  for (int f = 0; f < clip.num_frames(); ++f) {
    Eigen::VectorXd q = Eigen::VectorXd::Zero(n);
    q.head<3>() = metres_per_unit * clip.LocalTranslation(f, 0);
    for (size_t i = 0; i < clip.joints.size(); ++i) {
      const int first = s.dof_offset(static_cast<int>(i));
      for (size_t d = 0; d < dof_columns[i].size(); ++d)
        if (dof_columns[i][d] >= 0)
          q[first + d] = clip.values(f, dof_columns[i][d]) * (M_PI / 180.0);
    }
    m.frames.push_back(f);
    m.poses.push_back(q);
  }
  *skeleton = std::move(s);
  *motion = std::move(m);
}

}  // namespace muybridge::retarget
