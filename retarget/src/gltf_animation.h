// Animation helpers shared by the glTF writers (export_gltf.cc: the generated clip;
// target.cc: a new animation in a target's own file). Private to retarget.
#pragma once

#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <vector>

namespace muybridge::retarget::internal {

// A LINEAR sampler over key times `input` and values `output` (accessor indices), and the
// channel that drives `node`'s `path` ("rotation", "translation") with it.
inline void AddLinearChannel(tinygltf::Animation* animation, int input, int node,
                             const char* path, int output) {
  tinygltf::AnimationSampler sampler;
  sampler.input = input;
  sampler.output = output;
  sampler.interpolation = "LINEAR";
  animation->samplers.push_back(sampler);
  tinygltf::AnimationChannel channel;
  channel.sampler = static_cast<int>(animation->samplers.size()) - 1;
  channel.target_node = node;
  channel.target_path = path;
  animation->channels.push_back(channel);
}

// Appends q, normalized, to `xyzw` as x, y, z, w, its sign flipped where needed so that it is
// continuous with *previous (glTF players interpolate component-wise); `first`: no previous
// key. *previous becomes the key appended.
inline void AppendContinuousQuaternion(Eigen::Quaterniond q, bool first,
                                       Eigen::Quaterniond* previous, std::vector<float>* xyzw) {
  q.normalize();
  if (!first && q.dot(*previous) < 0) q.coeffs() = -q.coeffs();
  *previous = q;
  for (double c : {q.x(), q.y(), q.z(), q.w()}) xyzw->push_back(static_cast<float>(c));
}

}  // namespace muybridge::retarget::internal
