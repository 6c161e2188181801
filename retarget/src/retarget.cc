// Retargeting (retarget.h): rest-pose aligned rotation transfer, root scaling, foot
// contacts and the Ceres foot-planting IK.
#include "muybridge/retarget/retarget.h"

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <set>
#include <string>
#include <vector>

#include "muybridge/capture/io.h"
#include "muybridge/ik/kinematics.h"

namespace muybridge::retarget {
namespace {

namespace fs = std::filesystem;

Eigen::VectorXd RestDofs(const ik::Skeleton& s) { return Eigen::VectorXd::Zero(s.num_dofs()); }

// Height of joint `j` above the lowest joint in the rest pose.
double RestHeight(const ik::Skeleton& s, int j) {
  const auto w = ik::ComputeWorldFrames(s, RestDofs(s));
  double lowest = w[j].p.y();
  for (const auto& f : w) lowest = std::min(lowest, f.p.y());
  return w[j].p.y() - lowest;
}

// Height of joint `j` above the ground the rest pose stands on: `ground_y` when given (a
// glTF character's lowest skinned vertex), else the lowest of its joints and of the corners
// of its bodies (a hoof's box reaches below the fetlock joint).
double StandingHeight(const ik::Skeleton& s, int j, double ground_y) {
  const auto w = ik::ComputeWorldFrames(s, RestDofs(s));
  if (std::isfinite(ground_y)) return w[j].p.y() - ground_y;
  double lowest = w[j].p.y();
  for (size_t k = 0; k < w.size(); ++k) {
    lowest = std::min(lowest, w[k].p.y());
    const ik::Box& body = s.joints[k].body;
    if (body.empty()) continue;
    for (const Eigen::Vector3d& corner : body.Corners())
      lowest = std::min(lowest, (w[k].p + w[k].R * corner).y());
  }
  return w[j].p.y() - lowest;
}

// The length of a leg in the rest pose: the bones from `foot` up, stopping below the pelvis,
// below a joint with several children (a spine carrying both fore legs) and below a joint
// at the pelvis's place (CMU's zero-length LHipJoint), so that the pelvis-to-hip offsets of
// different skeletons do not count.
double LegLength(const ik::Skeleton& s, const std::vector<ik::Frame<double>>& rest, int pelvis,
                 int foot) {
  double length = 0;
  for (int j = foot; j >= 0 && j != pelvis; j = s.joints[j].parent) {
    const int p = s.joints[j].parent;
    if (p < 0 || p == pelvis || s.Children(p).size() > 1 ||
        (rest[p].p - rest[pelvis].p).norm() < 1e-6)
      break;
    length += s.joints[j].offset.norm();
  }
  return length;
}

// The source motion at another rate: root translation linear, local rotations slerped.
ik::Motion Resample(const ik::Skeleton& s, const ik::Motion& m, double fps) {
  ik::Motion out;
  out.fps = fps;
  const double t0 = m.frames.front() / m.fps, t1 = m.frames.back() / m.fps;
  const int first = static_cast<int>(std::ceil(t0 * fps - 1e-9));
  const int last = static_cast<int>(std::floor(t1 * fps + 1e-9));
  size_t k = 0;
  Eigen::VectorXd hint = m.poses.front();
  for (int f = first; f <= last; ++f) {
    const double t = f / fps;
    while (k + 2 < m.frames.size() && m.frames[k + 1] / m.fps <= t) ++k;
    const size_t k1 = std::min(k + 1, m.frames.size() - 1);
    const double ta = m.frames[k] / m.fps, tb = m.frames[k1] / m.fps;
    const double u = tb > ta ? std::clamp((t - ta) / (tb - ta), 0.0, 1.0) : 0.0;
    const Eigen::VectorXd& a = m.poses[k];
    const Eigen::VectorXd& b = m.poses[k1];
    Eigen::VectorXd q(a.size());
    q.head<3>() = (1 - u) * a.head<3>() + u * b.head<3>();
    for (size_t j = 0; j < s.joints.size(); ++j) {
      const ik::Joint& joint = s.joints[j];
      const int o = s.dof_offset(static_cast<int>(j));
      const Eigen::Quaterniond qa(ik::JointMotion<double>(joint, a.data() + o));
      const Eigen::Quaterniond qb(ik::JointMotion<double>(joint, b.data() + o));
      const Eigen::Matrix3d M = qa.slerp(u, qb).toRotationMatrix();
      ik::MotionToDofs(joint, M, hint.data() + o, q.data() + o);
    }
    hint = q;
    out.frames.push_back(f);
    out.poses.push_back(q);
  }
  return out;
}

// A limit narrower than a full turn; [-π, π] (the default) means none, so that an angle
// unwrapped past ±π (a root turning round) is not clamped.
bool Limited(const ik::DofLimit& l) { return l.lower > -M_PI + 1e-9 || l.upper < M_PI - 1e-9; }

bool HasLimits(const ik::Skeleton& s) {
  for (const auto& j : s.joints)
    for (const auto& l : j.limits)
      if (Limited(l)) return true;
  return false;
}

// Foot-planting residual: the world position of each planted joint against its goal, and
// every free DOF against its transferred value.
struct PlantCost {
  const ik::Skeleton* skeleton;
  Eigen::VectorXd base;                // the transferred pose (all DOFs)
  std::vector<int> free;               // indices of the DOFs being solved
  std::vector<int> feet;               // joint indices
  std::vector<Eigen::Vector3d> goals;  // per foot
  std::vector<double> weights;         // per foot (plant weight × blend)
  // Feet levelled: the local direction that points up in the rest pose (up_local, per
  // joint in `levels`) is pulled onto world up with its weight (level weight × blend).
  std::vector<int> levels;
  std::vector<Eigen::Vector3d> up_local;
  std::vector<double> level_weights;
  // Sole points (joint, point in its link frame) kept from going below the ground (y = 0):
  // a one-sided residual, `floor_weight` per metre below.
  std::vector<std::pair<int, Eigen::Vector3d>> soles;
  double floor_weight = 0;
  double motion_weight;

  template <typename T>
  bool operator()(T const* const* parameters, T* residuals) const {
    std::vector<T> q(base.size());
    for (int i = 0; i < base.size(); ++i) q[i] = T(base[i]);
    for (size_t i = 0; i < free.size(); ++i) q[free[i]] = parameters[0][i];
    std::vector<ik::Frame<T>> w;
    ik::ForwardKinematics<T>(*skeleton, q.data(), &w);
    int r = 0;
    for (size_t f = 0; f < feet.size(); ++f)
      for (int k = 0; k < 3; ++k)
        residuals[r++] = T(weights[f]) * (w[feet[f]].p[k] - T(goals[f][k]));
    for (size_t f = 0; f < levels.size(); ++f) {
      const Eigen::Matrix<T, 3, 1> up = w[levels[f]].R * up_local[f].cast<T>();
      for (int k = 0; k < 3; ++k)
        residuals[r++] = T(level_weights[f]) * (up[k] - T(k == 1 ? 1.0 : 0.0));
    }
    for (const auto& [joint, point] : soles) {
      const T y = (w[joint].p + w[joint].R * point.template cast<T>())[1];
      residuals[r++] = y < T(0) ? T(floor_weight) * y : T(0);
    }
    for (size_t i = 0; i < free.size(); ++i)
      residuals[r++] = T(motion_weight) * (parameters[0][i] - T(base[free[i]]));
    return true;
  }
};

}  // namespace

bool RetargetOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& e) {
    if (error) *error = e;
    return false;
  };
  if (!(fps >= 0) || !std::isfinite(fps)) return fail("fps must be 0 (keep) or positive");
  if (!(contact_height > 0)) return fail("contact_height must be positive");
  if (!(contact_speed > 0)) return fail("contact_speed must be positive");
  if (min_contact_frames < 1) return fail("min_contact_frames must be at least 1");
  if (plant_chain < 1) return fail("plant_chain must be at least 1");
  if (!(plant_weight > 0) || !(motion_weight > 0)) return fail("weights must be positive");
  if (!(level_weight >= 0) || !std::isfinite(level_weight))
    return fail("level_weight must be 0 (off) or positive");
  if (blend_frames < 0) return fail("blend_frames must not be negative");
  if (!(root_scale >= 0) || !std::isfinite(root_scale))
    return fail("root_scale must be 0 (hip heights) or positive");
  return true;
}

void JointMap::Validate(const ik::Skeleton& source, const ik::Skeleton& target,
                        const std::string& where) const {
  std::vector<std::string> problems;
  std::set<std::string> targets;
  for (const auto& [s, t] : joints) {
    if (source.Find(s) < 0)
      problems.push_back("source joint '" + s + "' is not in skeleton '" + source.name + "'");
    if (target.Find(t) < 0)
      problems.push_back("target joint '" + t + "' is not in skeleton '" + target.name + "'");
    if (!targets.insert(t).second) problems.push_back("target joint '" + t + "' is mapped twice");
  }
  for (const auto& [s, t] : feet) {
    if (source.Find(s) < 0)
      problems.push_back("source foot '" + s + "' is not in skeleton '" + source.name + "'");
    if (target.Find(t) < 0)
      problems.push_back("target foot '" + t + "' is not in skeleton '" + target.name + "'");
  }
  if (joints.empty()) problems.push_back("the map maps no joints");
  if (problems.empty()) return;
  std::string message = problems[0];
  for (size_t i = 1; i < problems.size(); ++i) message += "; " + problems[i];
  throw Error(where + ": " + message);
}

JointMap ReadJointMap(const fs::path& path) {
  const nlohmann::json j = ReadJsonFile(path);
  if (!j.is_object()) throw Error(path, "a map must be a JSON object {\"source\": \"target\"}");
  JointMap map;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    if (key == "_feet") {
      if (it->is_object()) {
        for (auto f = it->begin(); f != it->end(); ++f) {
          if (!f->is_string()) throw Error(path, "'_feet' values must be joint names");
          map.feet.emplace_back(f.key(), f->get<std::string>());
        }
      } else if (it->is_array()) {
        for (const auto& f : *it) {
          if (!f.is_string()) throw Error(path, "'_feet' must list joint names");
          map.feet.emplace_back(f.get<std::string>(), "");
        }
      } else {
        throw Error(path, "'_feet' must be an object or a list");
      }
      continue;
    }
    if (!key.empty() && key[0] == '_') continue;  // a comment
    if (!it->is_string()) throw Error(path, "the value of '" + key + "' is not a joint name");
    map.joints[key] = it->get<std::string>();
  }
  for (auto& [s, t] : map.feet) {
    if (!t.empty()) continue;
    const auto found = map.joints.find(s);
    if (found == map.joints.end()) throw Error(path, "foot '" + s + "' is not mapped");
    t = found->second;
  }
  return map;
}

std::vector<fs::path> MapSearchPath() {
  std::vector<fs::path> folders;
  if (const char* env = std::getenv("MUYBRIDGE_MAPS_DIR")) folders.emplace_back(env);
#ifdef MUYBRIDGE_RETARGET_MAPS_DIR
  folders.emplace_back(MUYBRIDGE_RETARGET_MAPS_DIR);
#endif
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    folders.push_back(exe.parent_path() / "maps");
    folders.push_back(exe.parent_path().parent_path() / "share" / "muybridge" / "maps");
  }
  return folders;
}

JointMap MatchByName(const ik::Skeleton& source, const ik::Skeleton& target) {
  JointMap map;
  for (const auto& j : source.joints)
    if (target.Find(j.name) >= 0) map.joints[j.name] = j.name;
  return map;
}

std::optional<JointMap> FindMap(const fs::path& folder, const ik::Skeleton& source,
                                const ik::Skeleton& target, fs::path* chosen) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) return std::nullopt;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(folder, ec))
    if (e.path().extension() == ".json") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::optional<JointMap> best;
  for (const auto& file : files) {
    JointMap map;
    try {
      map = ReadJointMap(file);
      map.Validate(source, target, file.string());
    } catch (const Error&) {
      continue;
    }
    if (!best || map.joints.size() > best->joints.size()) {
      best = map;
      if (chosen) *chosen = file;
    }
  }
  return best;
}

std::vector<std::pair<int, int>> DetectContacts(const ik::Skeleton& s, const ik::Motion& m,
                                                int foot, const RetargetOptions& options) {
  const int n = static_cast<int>(m.poses.size());
  std::vector<Eigen::Vector3d> p(n);
  for (int i = 0; i < n; ++i) p[i] = ik::ComputeWorldFrames(s, m.poses[i])[foot].p;
  double lowest = 1e300;
  for (const auto& x : p) lowest = std::min(lowest, x.y());
  std::vector<bool> contact(n, false);
  for (int i = 0; i < n; ++i) {
    const int a = std::max(0, i - 1), b = std::min(n - 1, i + 1);
    double speed = 0;
    if (b > a) {
      const double dt = (m.frames[b] - m.frames[a]) / m.fps;
      Eigen::Vector3d d = p[b] - p[a];
      d.y() = 0;
      speed = d.norm() / dt;
    }
    contact[i] = p[i].y() - lowest < options.contact_height && speed < options.contact_speed;
  }
  std::vector<std::pair<int, int>> intervals;
  for (int i = 0; i < n;) {
    if (!contact[i]) {
      ++i;
      continue;
    }
    int j = i;
    while (j + 1 < n && contact[j + 1]) ++j;
    // A run cut by the clip's start or end may be a contact that began before it or goes on
    // after it: it counts however short (a hoof touching down in the last frame).
    if (j - i + 1 >= options.min_contact_frames || i == 0 || j == n - 1)
      intervals.emplace_back(i, j);
    i = j + 1;
  }
  return intervals;
}

double FootSkateMm(const ik::Skeleton& s, const ik::Motion& m, const std::vector<int>& feet,
                   const std::vector<std::vector<std::pair<int, int>>>& contacts) {
  double sum = 0;
  int count = 0;
  std::vector<std::vector<ik::Frame<double>>> w(m.poses.size());
  for (size_t i = 0; i < m.poses.size(); ++i) w[i] = ik::ComputeWorldFrames(s, m.poses[i]);
  for (size_t f = 0; f < feet.size(); ++f) {
    for (const auto& [a, b] : contacts[f]) {
      Eigen::Vector2d mean = Eigen::Vector2d::Zero();
      for (int i = a; i <= b; ++i)
        mean += Eigen::Vector2d(w[i][feet[f]].p.x(), w[i][feet[f]].p.z());
      mean /= (b - a + 1);
      for (int i = a; i <= b; ++i) {
        sum += (Eigen::Vector2d(w[i][feet[f]].p.x(), w[i][feet[f]].p.z()) - mean).squaredNorm();
        ++count;
      }
    }
  }
  return count ? 1000 * std::sqrt(sum / count) : 0.0;
}

ik::Motion RetargetMotion(const ik::Skeleton& source, const ik::Motion& source_motion,
                          const ik::Skeleton& target, const JointMap& map,
                          const RetargetOptions& options, RetargetSummary* summary) {
  std::string error;
  if (!options.IsValid(&error)) throw Error("retarget options: " + error);
  source.Validate("retarget source '" + source.name + "'");
  target.Validate("retarget target '" + target.name + "'");
  map.Validate(source, target, "retarget map");
  if (source_motion.poses.empty()) throw Error("retarget: the source motion has no frames");
  if (source_motion.frames.size() != source_motion.poses.size())
    throw Error("retarget: the source motion has frames and poses of different counts");
  for (const auto& q : source_motion.poses)
    if (q.size() != source.num_dofs())
      throw Error("retarget: a source pose has " + std::to_string(q.size()) + " DOFs, skeleton '" +
                  source.name + "' has " + std::to_string(source.num_dofs()));
  if (!(source_motion.fps > 0)) throw Error("retarget: the source motion's fps is not positive");

  ik::Motion m = options.fps > 0 && std::abs(options.fps - source_motion.fps) > 1e-9
                     ? Resample(source, source_motion, options.fps)
                     : source_motion;
  RetargetSummary sum;
  // A source that moves in place (a treadmill, or a synthetic take whose rig cannot follow
  // the subject): its feet on the ground all move at the ground's velocity. Seen from the
  // ground the subject travels; the motion is moved into that frame so that contacts are
  // contacts (--in-place takes the travel out again at the end).
  if (options.ground_from_feet && !map.feet.empty() && m.poses.size() >= 3) {
    std::vector<double> vx, vz;
    for (const auto& [sf, tf] : map.feet) {
      const int foot = source.Find(sf);
      std::vector<Eigen::Vector3d> p(m.poses.size());
      for (size_t i = 0; i < p.size(); ++i)
        p[i] = ik::ComputeWorldFrames(source, m.poses[i])[foot].p;
      double lowest = 1e300;
      for (const auto& x : p) lowest = std::min(lowest, x.y());
      for (size_t i = 1; i + 1 < p.size(); ++i) {
        if (p[i].y() - lowest >= options.contact_height) continue;
        const double dt = (m.frames[i + 1] - m.frames[i - 1]) / m.fps;
        vx.push_back((p[i + 1].x() - p[i - 1].x()) / dt);
        vz.push_back((p[i + 1].z() - p[i - 1].z()) / dt);
      }
    }
    if (!vx.empty()) {
      auto median = [](std::vector<double> v) {
        std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
        return v[v.size() / 2];
      };
      const Eigen::Vector3d ground(median(vx), 0, median(vz));
      if (ground.norm() > options.contact_speed) {
        sum.source_ground_velocity = ground;
        const double t0 = m.frames.front() / m.fps;
        for (size_t i = 0; i < m.poses.size(); ++i)
          m.poses[i].head<3>() -= ground * (m.frames[i] / m.fps - t0);
      }
    }
  }
  const int nt = static_cast<int>(target.joints.size());
  std::vector<int> src_of(nt, -1);
  for (const auto& [s, t] : map.joints) src_of[target.Find(t)] = source.Find(s);
  sum.mapped_joints = static_cast<int>(map.joints.size());

  const auto ws0 = ik::ComputeWorldFrames(source, RestDofs(source));
  const auto wt0 = ik::ComputeWorldFrames(target, RestDofs(target));

  // The target joint that follows the source root (else the target root).
  int pelvis = 0;
  for (int t = 0; t < nt; ++t)
    if (src_of[t] == 0) pelvis = t;

  // Rest-pose corrections C_t (retarget.h).
  std::vector<Eigen::Matrix3d> correction(nt, Eigen::Matrix3d::Identity());
  for (int t = 0; t < nt; ++t) {
    const int parent = target.joints[t].parent;
    correction[t] = parent >= 0 ? correction[parent] : Eigen::Matrix3d::Identity();
    if (src_of[t] < 0 || t == pelvis || src_of[t] == 0) {
      if (t == pelvis) correction[t] = Eigen::Matrix3d::Identity();
      continue;
    }
    // The first mapped descendant, depth first.
    int descendant = -1;
    std::vector<int> stack = target.Children(t);
    std::reverse(stack.begin(), stack.end());
    while (!stack.empty() && descendant < 0) {
      const int c = stack.back();
      stack.pop_back();
      if (src_of[c] >= 0) {
        descendant = c;
        break;
      }
      std::vector<int> children = target.Children(c);
      for (auto it = children.rbegin(); it != children.rend(); ++it) stack.push_back(*it);
    }
    Eigen::Vector3d bone_t, bone_s;
    if (descendant >= 0) {
      bone_t = wt0[descendant].p - wt0[t].p;
      bone_s = ws0[src_of[descendant]].p - ws0[src_of[t]].p;
    } else {
      // A mapped leaf: its bone taken to continue along its own offset (as a glTF bone
      // along its local axis), the source's to its first child or likewise.
      bone_t = wt0[t].R * target.joints[t].offset;
      const std::vector<int> kids = source.Children(src_of[t]);
      bone_s = kids.empty() ? Eigen::Vector3d(ws0[src_of[t]].R * source.joints[src_of[t]].offset)
                            : Eigen::Vector3d(ws0[kids.front()].p - ws0[src_of[t]].p);
    }
    if (bone_t.norm() < 1e-9 || bone_s.norm() < 1e-9) continue;
    correction[t] = Eigen::Quaterniond::FromTwoVectors(bone_t, bone_s).toRotationMatrix();
  }

  // Root scale: the ratio of leg lengths when there are feet, else of hip heights.
  double leg_ratio = 0;
  int legs = 0;
  for (const auto& [sf, tf] : map.feet) {
    const double ls = LegLength(source, ws0, 0, source.Find(sf));
    const double lt = LegLength(target, wt0, pelvis, target.Find(tf));
    if (ls > 1e-6 && lt > 1e-6) leg_ratio += lt / ls, ++legs;
  }
  const double hs = RestHeight(source, 0), ht = RestHeight(target, pelvis);
  sum.root_scale = options.root_scale > 0 ? options.root_scale
                   : legs > 0             ? leg_ratio / legs
                   : hs > 1e-9            ? ht / hs
                                          : 1.0;

  // Transfer, frame by frame.
  ik::Motion out;
  out.fps = m.fps;
  out.frames = m.frames;
  Eigen::VectorXd hint = RestDofs(target);
  for (size_t i = 0; i < m.poses.size(); ++i) {
    const auto ws = ik::ComputeWorldFrames(source, m.poses[i]);
    Eigen::VectorXd q = Eigen::VectorXd::Zero(target.num_dofs());
    std::vector<Eigen::Matrix3d> achieved(nt);
    for (int t = 0; t < nt; ++t) {
      const ik::Joint& joint = target.joints[t];
      const Eigen::Matrix3d parent_world =
          joint.parent >= 0 ? achieved[joint.parent] : Eigen::Matrix3d::Identity();
      const Eigen::Matrix3d rest = joint.rest_rotation.normalized().toRotationMatrix();
      const int o = target.dof_offset(t);
      const int nd = ik::RotationDofs(joint.type);
      if (src_of[t] >= 0) {
        const int s = src_of[t];
        const Eigen::Matrix3d delta = ws[s].R * ws0[s].R.transpose();
        const Eigen::Matrix3d desired = delta * correction[t] * wt0[t].R;
        const Eigen::Matrix3d M = rest.transpose() * parent_world.transpose() * desired;
        ik::MotionToDofs(joint, M, hint.data() + o, q.data() + o);
        for (int d = 0; d < nd; ++d) {
          const ik::DofLimit& l = joint.limits[d];
          if (Limited(l) && (q[o + d] < l.lower || q[o + d] > l.upper)) {
            ++sum.clamped_dofs;
            q[o + d] = std::clamp(q[o + d], l.lower, l.upper);
          }
        }
      }
      achieved[t] = parent_world * rest * ik::JointMotion<double>(joint, q.data() + o);
    }
    // Root translation: put the pelvis joint at the scaled source root position.
    const Eigen::Vector3d goal = sum.root_scale * m.poses[i].head<3>();
    q.head<3>().setZero();
    const auto wt = ik::ComputeWorldFrames(target, q);
    q.head<3>() = goal - wt[pelvis].p;
    hint = q;
    out.poses.push_back(q);
  }

  // Foot contacts and planting.
  std::vector<int> target_feet;
  std::vector<std::vector<std::pair<int, int>>> contacts;
  for (const auto& [s, t] : map.feet) {
    target_feet.push_back(target.Find(t));
    contacts.push_back(DetectContacts(source, m, source.Find(s), options));
    sum.contact_intervals += static_cast<int>(contacts.back().size());
    for (const auto& [a, b] : contacts.back()) sum.contact_frames += b - a + 1;
  }
  // Ground alignment. During a contact the target's foot should stand on the ground (y =
  // 0) as it does in its rest pose (StandingHeight), raised by the source foot's height
  // above its lowest in the clip, scaled: `ground_height`. Root scaling alone leaves a
  // target floating or sunk when its legs stand at other angles than the source's or its
  // foot joints sit elsewhere on the foot (a fox's toe for a horse's fetlock, 20 cm above
  // the hoof's sole). One vertical root offset over the take, the mean over contacts, sets
  // it down; planting then puts each foot at its own height.
  std::vector<std::vector<double>> ground_height(target_feet.size(),
                                                 std::vector<double>(out.poses.size(), 0.0));
  if (options.align_ground) {
    double sum_dy = 0;
    int count = 0;
    for (size_t f = 0; f < target_feet.size(); ++f) {
      const int source_foot = source.Find(map.feet[f].first);
      std::vector<double> ys(m.poses.size());
      for (size_t i = 0; i < ys.size(); ++i)
        ys[i] = ik::ComputeWorldFrames(source, m.poses[i])[source_foot].p.y();
      const double lowest = *std::min_element(ys.begin(), ys.end());
      const double standing = StandingHeight(target, target_feet[f], options.target_ground_y);
      for (const auto& [a, b] : contacts[f])
        for (int i = a; i <= b; ++i) {
          ground_height[f][i] = standing + sum.root_scale * (ys[i] - lowest);
          sum_dy += ground_height[f][i] -
                    ik::ComputeWorldFrames(target, out.poses[i])[target_feet[f]].p.y();
          ++count;
        }
    }
    if (count > 0) {
      sum.ground_offset_m = sum_dy / count;
      for (auto& q : out.poses) q[1] += sum.ground_offset_m;
    }
  }
  sum.foot_skate_unplanted_mm = FootSkateMm(target, out, target_feet, contacts);
  if (options.plant && !target_feet.empty()) {
    const int n = static_cast<int>(out.poses.size());
    const int nf = static_cast<int>(target_feet.size());
    // Per foot and frame: the goal and its weight (1 inside a contact, easing outside).
    std::vector<std::vector<double>> weight(nf, std::vector<double>(n, 0.0));
    std::vector<std::vector<Eigen::Vector3d>> goal(nf, std::vector<Eigen::Vector3d>(n));
    std::vector<std::vector<Eigen::Vector3d>> transferred(nf, std::vector<Eigen::Vector3d>(n));
    // The transferred pose's frames, also where the planting IK starts from.
    std::vector<std::vector<ik::Frame<double>>> transferred_frames(n);
    for (int i = 0; i < n; ++i) {
      transferred_frames[i] = ik::ComputeWorldFrames(target, out.poses[i]);
      for (int f = 0; f < nf; ++f) transferred[f][i] = transferred_frames[i][target_feet[f]].p;
    }
    for (int f = 0; f < nf; ++f) {
      // The plants: each contact's mean transferred position, at its ground height.
      std::vector<Eigen::Vector3d> plant(contacts[f].size());
      for (size_t c = 0; c < contacts[f].size(); ++c) {
        const auto [a, b] = contacts[f][c];
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        double height = 0;
        for (int i = a; i <= b; ++i) mean += transferred[f][i], height += ground_height[f][i];
        plant[c] = mean / (b - a + 1);
        if (options.align_ground) plant[c].y() = height / (b - a + 1);
      }
      for (size_t c = 0; c < contacts[f].size(); ++c) {
        const auto [a, b] = contacts[f][c];
        for (int i = std::max(0, a - options.blend_frames);
             i <= std::min(n - 1, b + options.blend_frames); ++i) {
          const int distance = i < a ? a - i : (i > b ? i - b : 0);
          const double wgt = 1.0 - static_cast<double>(distance) / (options.blend_frames + 1);
          if (wgt > weight[f][i]) {
            weight[f][i] = wgt;
            goal[f][i] = wgt * plant[c] + (1 - wgt) * transferred[f][i];
          }
        }
      }
    }
    // The leg chains: from the foot's parent up, at most plant_chain joints, stopping at the
    // pelvis and at joints with several children.
    std::vector<std::vector<int>> chains(nf);
    const std::vector<int> pelvis_chain = target.Chain(pelvis);
    for (int f = 0; f < nf; ++f) {
      for (int j = target.joints[target_feet[f]].parent;
           j >= 0 && static_cast<int>(chains[f].size()) < options.plant_chain;
           j = target.joints[j].parent) {
        if (std::find(pelvis_chain.begin(), pelvis_chain.end(), j) != pelvis_chain.end()) break;
        if (target.Children(j).size() > 1) break;  // a branching joint (a spine) moves more
        chains[f].push_back(j);
      }
    }
    for (int i = 0; i < n; ++i) {
      PlantCost* cost = new PlantCost;
      cost->skeleton = &target;
      cost->base = out.poses[i];
      cost->motion_weight = options.motion_weight;
      cost->floor_weight = options.plant_weight;
      std::set<int> dofs;
      const std::vector<ik::Frame<double>>& w = transferred_frames[i];
      for (int f = 0; f < nf; ++f) {
        const int foot = target_feet[f];
        const bool has_dofs = ik::RotationDofs(target.joints[foot].type) > 0;
        const std::vector<Eigen::Vector3d>* sole =
            static_cast<int>(options.target_soles.size()) > foot &&
                    !options.target_soles[foot].empty()
                ? &options.target_soles[foot]
                : nullptr;
        const bool below =
            sole && std::any_of(sole->begin(), sole->end(), [&](const Eigen::Vector3d& p) {
              return (w[foot].p + w[foot].R * p).y() < 0;
            });
        if (weight[f][i] <= 0 && !below) continue;
        std::vector<int> moving = chains[f];
        if (weight[f][i] > 0) {
          cost->feet.push_back(foot);
          cost->goals.push_back(goal[f][i]);
          cost->weights.push_back(options.plant_weight);
          if (options.level_weight > 0 && has_dofs) {
            cost->levels.push_back(foot);
            cost->up_local.push_back(wt0[foot].R.transpose() * Eigen::Vector3d::UnitY());
            cost->level_weights.push_back(options.level_weight * weight[f][i]);
            moving.push_back(foot);
          }
        }
        if (sole) {
          for (const auto& p : *sole) cost->soles.emplace_back(foot, p);
          if (has_dofs && std::find(moving.begin(), moving.end(), foot) == moving.end())
            moving.push_back(foot);
        }
        for (int j : moving) {
          const int o = target.dof_offset(j);
          for (int d = 0; d < ik::RotationDofs(target.joints[j].type); ++d) dofs.insert(o + d);
        }
      }
      if (dofs.empty()) {
        delete cost;
        continue;
      }
      cost->free.assign(dofs.begin(), dofs.end());
      std::vector<double> x(cost->free.size());
      for (size_t k = 0; k < x.size(); ++k) x[k] = out.poses[i][cost->free[k]];
      auto* function = new ceres::DynamicAutoDiffCostFunction<PlantCost, 8>(cost);
      function->AddParameterBlock(static_cast<int>(x.size()));
      function->SetNumResiduals(static_cast<int>(3 * cost->feet.size() + 3 * cost->levels.size() +
                                                 cost->soles.size() + x.size()));
      const std::vector<int> free = cost->free;
      ceres::Problem problem;
      problem.AddResidualBlock(function, nullptr, x.data());
      // Bounds from the limits of the DOF's joint.
      for (size_t k = 0; k < free.size(); ++k) {
        for (int j = 0; j < nt; ++j) {
          const int o = target.dof_offset(j);
          const int nd = ik::RotationDofs(target.joints[j].type);
          if (free[k] < o || free[k] >= o + nd) continue;
          const ik::DofLimit& l = target.joints[j].limits[free[k] - o];
          if (Limited(l)) {
            problem.SetParameterLowerBound(x.data(), static_cast<int>(k), l.lower);
            problem.SetParameterUpperBound(x.data(), static_cast<int>(k), l.upper);
          }
        }
      }
      ceres::Solver::Options solver_options;
      solver_options.linear_solver_type = ceres::DENSE_QR;
      solver_options.max_num_iterations = 50;
      solver_options.function_tolerance = 1e-12;
      solver_options.parameter_tolerance = 1e-12;
      solver_options.gradient_tolerance = 1e-14;
      solver_options.num_threads = 1;
      ceres::Solver::Summary solver_summary;
      ceres::Solve(solver_options, &problem, &solver_summary);
      for (size_t k = 0; k < free.size(); ++k) out.poses[i][free[k]] = x[k];
    }
    // How far the planted feet ended from their plants inside the contacts.
    for (int i = 0; i < n; ++i) {
      const auto w = ik::ComputeWorldFrames(target, out.poses[i]);
      for (int f = 0; f < nf; ++f)
        if (weight[f][i] >= 1.0)
          sum.max_plant_error_mm =
              std::max(sum.max_plant_error_mm, 1000 * (w[target_feet[f]].p - goal[f][i]).norm());
    }
  }
  sum.foot_skate_mm = FootSkateMm(target, out, target_feet, contacts);

  if (options.in_place) {
    for (auto& q : out.poses) {
      const Eigen::Vector3d p = ik::ComputeWorldFrames(target, q)[pelvis].p;
      q[0] -= p.x();
      q[2] -= p.z();
    }
  }

  if (HasLimits(target)) {
    int violations = 0;
    for (const auto& q : out.poses)
      for (int j = 0; j < nt; ++j) {
        const int o = target.dof_offset(j);
        for (int d = 0; d < ik::RotationDofs(target.joints[j].type); ++d) {
          const ik::DofLimit& l = target.joints[j].limits[d];
          if (Limited(l) && (q[o + d] < l.lower - 1e-9 || q[o + d] > l.upper + 1e-9)) ++violations;
        }
      }
    sum.joint_limit_violations = violations;
  }
  if (summary) *summary = sum;
  return out;
}

}  // namespace muybridge::retarget
