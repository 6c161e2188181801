// The one translation unit of the project that compiles tinygltf's implementation. Debian's
// tiny_gltf.h includes the system <nlohmann/json.hpp>. TINYGLTF_NO_STB_IMAGE,
// TINYGLTF_NO_STB_IMAGE_WRITE and TINYGLTF_NO_EXTERNAL_IMAGE come from CMake (PUBLIC on
// muybridge_retarget), so that every includer sees the same declarations.
#if !defined(TINYGLTF_NO_STB_IMAGE) || !defined(TINYGLTF_NO_STB_IMAGE_WRITE)
#error "build through retarget/CMakeLists.txt, which defines the TINYGLTF_NO_* switches"
#endif
#define TINYGLTF_IMPLEMENTATION
#include <tiny_gltf.h>
