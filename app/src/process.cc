// `muybridge process`: every stage for each take, in parallel over takes, with a summary.
#include <algorithm>
#include <atomic>
#include <iostream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "muybridge/capture/io.h"
#include "pipeline.h"
#include "retarget_stage.h"
#include "subject_stage.h"

namespace muybridge::app {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {
struct TakeOutcome {
  std::string name;
  bool ok = false;
  std::string reason;
  json report;
};

std::string CsvCell(const json& v) {
  if (v.is_null()) return "";
  if (v.is_number()) return FormatDouble(v.get<double>(), 9);
  std::string s = v.is_string() ? v.get<std::string>() : v.dump();
  for (char& c : s)
    if (c == ',' || c == '\n') c = ';';
  return s;
}
// Text for an HTML cell or attribute: the characters HTML gives a meaning escaped.
std::string HtmlEscape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '&':
        o += "&amp;";
        break;
      case '"':
        o += "&quot;";
        break;
      case '\'':
        o += "&#39;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

// A subject-calibration trial's result: its name and DIR/<trial>/subject.json.
struct TrialSubject {
  std::string name;
  fs::path file;
};

// Whether results folder `dir` holds a subject that its solve calibrated from its take (not
// one given, not the template).
bool HoldsCalibratedSubject(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir / "subject.json", ec)) return false;
  try {
    return ReadStageRecord(dir, "solve").value("subject", "") == "calibrate";
  } catch (const std::exception&) {
    return false;
  }
}

// Subjects calibrated by range-of-motion trials that an earlier `process` left in `out`, by
// subject id (the first folder in name order wins), skipping the folders named in `skip`
// (this run's takes: their results are this run's).
void FindEarlierTrials(const fs::path& out, const std::set<std::string>& skip,
                       std::map<std::string, TrialSubject>* trials) {
  std::error_code ec;
  std::vector<fs::path> dirs;
  for (const auto& e : fs::directory_iterator(out, ec))
    if (e.is_directory(ec) && !skip.count(e.path().filename().string())) dirs.push_back(e.path());
  std::sort(dirs.begin(), dirs.end());
  for (const auto& d : dirs) {
    const TakeSubject who = ReadTakeSubject(d / "inputs");
    if (!who.calibration_trial || who.id.empty() || trials->count(who.id)) continue;
    if (HoldsCalibratedSubject(d)) (*trials)[who.id] = {d.filename().string(), d / "subject.json"};
  }
}
}  // namespace

int RunProcess(const std::vector<fs::path>& inputs, const ProcessOptions& options) {
  const auto takes = FindTakes(inputs);
  std::set<std::string> names;
  for (const auto& t : takes)
    if (!names.insert(fs::absolute(t).lexically_normal().filename().string()).second)
      throw Error(t, "two takes share the name '" + t.filename().string() +
                         "'; their outputs would collide");
  std::error_code ec;
  fs::create_directories(options.out, ec);
  if (ec) throw Error(options.out, "cannot create folder: " + ec.message());

  // Who each take films. With --subject auto, range-of-motion trials run first, and the takes
  // of their subjects are solved with the subjects they calibrated.
  const bool pair_trials = options.subject == "auto";
  std::vector<TakeSubject> who(takes.size());
  std::vector<size_t> trials_first, then;
  for (size_t i = 0; i < takes.size(); ++i) {
    who[i] = ReadTakeSubject(takes[i]);
    (pair_trials && who[i].calibration_trial ? trials_first : then).push_back(i);
  }
  std::map<std::string, TrialSubject> trial_subjects;  // by subject id

  std::vector<TakeOutcome> outcomes(takes.size());
  std::mutex print_mutex;
  auto say = [&](const std::string& line) {
    if (options.quiet) return;
    std::lock_guard<std::mutex> lock(print_mutex);
    std::cout << line << std::endl;
  };
  auto process_take = [&](size_t i, size_t position, int threads_per_take) {
    const fs::path take = fs::absolute(takes[i]).lexically_normal();
    TakeOutcome& out = outcomes[i];
    out.name = take.filename().string();
    const fs::path dir = options.out / out.name;
    const std::string tag =
        "[" + std::to_string(position + 1) + "/" + std::to_string(takes.size()) + "] " + out.name;
    std::string stage = "track";
    try {
      TrackStageOptions topt;
      topt.threads = threads_per_take;
      topt.fast = options.fast_tracking;
      fs::path cameras_json;
      std::error_code fec;
      if (!fs::exists(take / "cameras.json", fec)) {
        // No rig: calibrate from calib/ into the results (the take is never changed).
        if (!fs::exists(take / "calib" / "board.json", fec))
          throw Error(take / "cameras.json",
                      "not found, and there is no calib/board.json to calibrate from");
        stage = "calibrate";
        say(tag + ": calibrate");
        cameras_json = dir / "inputs" / "cameras.json";
        const json rec = RunCalibrate(take, cameras_json, /*force=*/true, threads_per_take);
        WriteStageRecord(dir, "calibrate", rec);
      } else {
        // A stale calibration record from an earlier run must not reach the report.
        fs::remove(dir / "stages" / "calibrate.json", fec);
      }
      stage = "track";
      say(tag + ": track");
      RunTrack(take, dir, topt, cameras_json);
      stage = "triangulate";
      say(tag + ": triangulate");
      RunTriangulate(dir);
      stage = "solve";
      say(tag + ": solve");
      std::string subject = options.subject, trial;
      if (subject == "auto") {
        subject = "calibrate";
        const auto it =
            who[i].calibration_trial ? trial_subjects.end() : trial_subjects.find(who[i].id);
        if (it != trial_subjects.end()) {
          subject = it->second.file.string();
          trial = it->second.name;
        }
      }
      bool solved = false;
      if (IsSubjectFile(subject)) {
        // A subject calibrated from another take (this subject's range-of-motion trial, or
        // --subject FILE), as it is. A trial's subject that does not fit the take leaves it
        // to calibrate itself; a FILE that does not is the take's failure.
        if (!trial.empty()) say(tag + ": solve: with the subject calibrated by trial " + trial);
        SolveStageOptions given;
        given.subject = subject;
        given.subject_trial = trial;
        try {
          RunSolve(dir, given);
          solved = true;
        } catch (const Error& e) {
          if (trial.empty()) throw;
          say(tag + ": solve: " + e.what() + "; calibrating the subject from this take");
          subject = "calibrate";
        }
      }
      if (!solved && subject == "calibrate") {
        // A real subject is not the template: its lengths and marker placements are
        // estimated from the take first (solve --subject calibrate). Where the template
        // is exact this costs 0.01-0.08° (ProcessOptions::subject); a take the
        // calibration cannot use (too few tags in any frame) is solved with the template.
        say(tag + ": solve: calibrating the subject");
        SolveStageOptions calibrated;
        calibrated.subject = "calibrate";
        try {
          RunSolve(dir, calibrated);
        } catch (const Error& e) {
          say(tag + ": solve: " + e.what() + "; solving with the template");
          RunSolve(dir, SolveStageOptions{});
        }
      } else if (!solved) {
        RunSolve(dir, SolveStageOptions{});
        // A subject that the template fits in under 90 % of the frames differs from it:
        // estimate its lengths and marker placements and solve again with them.
        const json rec = ReadStageRecord(dir, "solve");
        const int frames = rec.value("frames", 0), solved_frames = rec.value("solved", 0);
        if (frames > 0 && solved_frames < 0.9 * frames) {
          say(tag + ": solve: the template subject fits " + std::to_string(solved_frames) + " of " +
              std::to_string(frames) + " frames; calibrating the subject");
          SolveStageOptions calibrated;
          calibrated.subject = "calibrate";
          RunSolve(dir, calibrated);
        }
      }
      // Tags the solved skeleton places in views that tracking missed, looked for there;
      // triangulated and solved again when any was found.
      stage = "model-guided detection";
      say(tag + ": model-guided detection");
      RunModelGuided(dir, threads_per_take);
      stage = "export";
      say(tag + ": export");
      RunExport(dir, "glb");
      if (!options.target.empty()) {
        stage = "retarget";
        say(tag + ": retarget");
        RetargetStageOptions ro;
        ro.target = options.target;
        ro.map = options.map;
        RunRetarget(dir, ro);
      }
      stage = "report";
      say(tag + ": report");
      out.report = RunReport(dir, {});
      out.ok = true;
      say(tag + ": ok");
    } catch (const std::exception& e) {
      out.reason = stage + ": " + e.what();
      say(tag + ": FAILED at " + out.reason);
    }
  };
  // The takes of `order` on up to options.jobs threads; `first` numbers their progress lines.
  auto run_all = [&](const std::vector<size_t>& order, size_t first) {
    if (order.empty()) return;
    const int jobs = std::max(1, std::min<int>(options.jobs, static_cast<int>(order.size())));
    const int threads_per_take =
        std::max(1, static_cast<int>(std::thread::hardware_concurrency()) / jobs);
    std::atomic<size_t> next{0};
    auto work = [&]() {
      for (size_t k = next++; k < order.size(); k = next++)
        process_take(order[k], first + k, threads_per_take);
    };
    std::vector<std::thread> pool;
    for (int j = 0; j < jobs; ++j) pool.emplace_back(work);
    for (auto& t : pool) t.join();
  };
  run_all(trials_first, 0);
  if (pair_trials) {
    for (size_t i : trials_first)  // this run's trials, in the order given
      if (outcomes[i].ok && !who[i].id.empty() && !trial_subjects.count(who[i].id) &&
          HoldsCalibratedSubject(options.out / outcomes[i].name))
        trial_subjects[who[i].id] = {outcomes[i].name,
                                     options.out / outcomes[i].name / "subject.json"};
    FindEarlierTrials(options.out, names, &trial_subjects);
  }
  run_all(then, trials_first.size());

  // summary.csv and summary.html
  std::ostringstream csv, html;
  csv << "take,status,reason";
  const auto header = HeadlineFigures(json::object());
  for (const auto& [k, v] : header) csv << ',' << k;
  csv << '\n';
  html << "<!doctype html><html><head><meta charset='utf-8'><title>muybridge summary</title><style>"
          "body{font:14px sans-serif;margin:2em}table{border-collapse:collapse}td,th{border:1px "
          "solid #ccc;"
          "padding:2px 8px}.failed{background:#fdd}</style></head><body><h1>muybridge "
          "summary</h1><table><tr>"
          "<th>take</th><th>status</th><th>reason</th>";
  for (const auto& [k, v] : header) html << "<th>" << HtmlEscape(k) << "</th>";
  html << "</tr>";
  int failed = 0;
  for (const auto& o : outcomes) {
    if (!o.ok) ++failed;
    csv << CsvCell(o.name) << ',' << (o.ok ? "ok" : "failed") << ',' << CsvCell(o.reason);
    html << "<tr class='" << (o.ok ? "ok" : "failed") << "'><td><a href='" << HtmlEscape(o.name)
         << "/report.html'>" << HtmlEscape(o.name) << "</a></td><td>" << (o.ok ? "ok" : "failed")
         << "</td><td>" << HtmlEscape(CsvCell(o.reason)) << "</td>";
    for (const auto& [k, v] : HeadlineFigures(o.ok ? o.report : json::object())) {
      csv << ',' << CsvCell(v);
      html << "<td>" << HtmlEscape(CsvCell(v)) << "</td>";
    }
    csv << '\n';
    html << "</tr>";
  }
  html << "</table></body></html>\n";
  WriteFileAtomic(options.out / "summary.csv", csv.str());
  WriteFileAtomic(options.out / "summary.html", html.str());
  return failed;
}

}  // namespace muybridge::app
