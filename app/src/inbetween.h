// The `inbetween` command: a subject and a keyframe file (docs/FORMATS.md) -> an animation
// whose end effectors follow smooth paths through the keys (ik/inbetween.h).
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>

#include "muybridge/ik/inbetween.h"

namespace muybridge::app {

// SUBJECT (a subject.json, or a folder holding one directly or in inputs/) and KEYS ->
// DIR/motion.csv (DESIGN.md §5), DIR/clip.glb, DIR/effectors.csv (per frame and effector:
// target, reached point, error), DIR/inbetween.json (the figures and the unreachable
// intervals) and DIR/subject.json (the subject used). Every file is written atomically.
// Returns the content of inbetween.json. Throws muybridge::Error naming the file on bad
// input; an unreachable path is not an error (it is reported in the figures).
nlohmann::json RunInbetween(const std::filesystem::path& subject, const std::filesystem::path& keys,
                            const std::filesystem::path& dir,
                            const ik::InbetweenOptions& options = ik::InbetweenOptions{});

}  // namespace muybridge::app
