// File helpers shared by every module: errors that name their file, JSON reading with
// one-line messages, and atomic writes (a temporary name, then rename) so that no
// command ever leaves a half-written output behind.
#pragma once

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <vector>

namespace muybridge {

// The one exception type the program reports to the user. Its message is one line
// that starts with the file it is about ("take/take.json: malformed JSON: ...").
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
  Error(const std::filesystem::path& file, const std::string& problem)
      : std::runtime_error(file.string() + ": " + problem) {}
};

// Reads a whole file; throws Error naming the file when it is missing or unreadable.
std::string ReadTextFile(const std::filesystem::path& path);

// Parses a JSON file; throws Error("<path>: malformed JSON: ...") on a syntax error.
nlohmann::json ReadJsonFile(const std::filesystem::path& path);

// Typed access with messages that name the file and the key.
template <typename T>
T JsonGet(const nlohmann::json& j, const char* key, const std::filesystem::path& file) {
  if (!j.is_object() || !j.contains(key)) throw Error(file, std::string("missing key '") + key + "'");
  try {
    return j.at(key).get<T>();
  } catch (const nlohmann::json::exception&) {
    throw Error(file, std::string("key '") + key + "' has the wrong type");
  }
}

// Writes `content` to `path` atomically: into "<path>.tmp-<pid>" first, then renamed.
// Creates the parent folder. Throws Error naming the file on failure.
void WriteFileAtomic(const std::filesystem::path& path, const std::string& content);

// Same, for writers that need a real file name (OpenCV, tinygltf): `write` is called with
// a temporary path in the same folder that has the same extension; the file is renamed
// to `path` only if `write` returns without throwing and the file exists.
void WriteViaTemporary(const std::filesystem::path& path,
                       const std::function<void(const std::filesystem::path& tmp)>& write);

// Formats a double with `digits` significant digits (CSV output).
std::string FormatDouble(double v, int digits = 10);

// Splits one CSV line on commas (no quoting: our CSV files never quote).
std::vector<std::string> SplitCsvLine(const std::string& line);

// A parsed CSV file: header names and rows of cells; throws Error naming the file when it
// is missing, empty, or when a row's width differs from the header's.
struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  int Column(const std::string& name, const std::filesystem::path& file) const;  // throws
};
CsvTable ReadCsvFile(const std::filesystem::path& path);
double ParseDouble(const std::string& s, const std::filesystem::path& file);

}  // namespace muybridge
