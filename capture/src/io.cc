#include "muybridge/capture/io.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace muybridge {
namespace fs = std::filesystem;

std::string ReadTextFile(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw Error(path, "file not found");
  if (fs::is_directory(path, ec)) throw Error(path, "is a folder, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path, "cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

nlohmann::json ReadJsonFile(const fs::path& path) {
  const std::string text = ReadTextFile(path);
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    std::string msg = e.what();
    // nlohmann's message is "[json.exception.parse_error.101] parse error at line 1, ...".
    const auto pos = msg.find("] ");
    if (pos != std::string::npos) msg = msg.substr(pos + 2);
    throw Error(path, "malformed JSON: " + msg);
  }
}

static fs::path TemporaryBeside(const fs::path& path) {
  fs::path tmp = path;
  tmp.replace_filename("." + path.stem().string() + ".tmp-" + std::to_string(::getpid()) +
                       path.extension().string());
  return tmp;
}

void WriteViaTemporary(const fs::path& path, const std::function<void(const fs::path&)>& write) {
  std::error_code ec;
  if (path.has_parent_path()) {
    fs::create_directories(path.parent_path(), ec);
    if (ec) throw Error(path.parent_path(), "cannot create folder: " + ec.message());
  }
  const fs::path tmp = TemporaryBeside(path);
  try {
    write(tmp);
    if (!fs::exists(tmp)) throw Error(path, "writer produced no file");
    fs::rename(tmp, path, ec);
    if (ec) throw Error(path, "cannot rename temporary file: " + ec.message());
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
}

void WriteFileAtomic(const fs::path& path, const std::string& content) {
  WriteViaTemporary(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(path, "cannot open for writing");
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.close();
    if (!out) throw Error(path, "write failed");
  });
}

std::string FormatDouble(double v, int digits) {
  if (!std::isfinite(v)) return "nan";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*g", digits, v);
  return buf;
}

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  for (char c : line) {
    if (c == ',') {
      out.push_back(cell);
      cell.clear();
    } else if (c != '\r') {
      cell.push_back(c);
    }
  }
  out.push_back(cell);
  return out;
}

int CsvTable::Column(const std::string& name, const fs::path& file) const {
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  throw Error(file, "missing column '" + name + "'");
}

CsvTable ReadCsvFile(const fs::path& path) {
  const std::string text = ReadTextFile(path);
  CsvTable t;
  std::istringstream in(text);
  std::string line;
  size_t lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || line == "\r") continue;
    auto cells = SplitCsvLine(line);
    if (t.header.empty()) {
      t.header = std::move(cells);
      continue;
    }
    if (cells.size() != t.header.size())
      throw Error(path, "line " + std::to_string(lineno) + " has " + std::to_string(cells.size()) +
                            " cells, the header has " + std::to_string(t.header.size()));
    t.rows.push_back(std::move(cells));
  }
  if (t.header.empty()) throw Error(path, "empty CSV file");
  return t;
}

double ParseDouble(const std::string& s, const fs::path& file) {
  try {
    size_t used = 0;
    double v = std::stod(s, &used);
    if (used != s.size()) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    if (s == "nan") return std::nan("");
    throw Error(file, "not a number: '" + s + "'");
  }
}

}  // namespace muybridge
