/**
 * @file teacher/human_log.hpp
 * @brief The JSON-lines log of a person's answers, written before any answer is acknowledged,
 *        and the resume rule that never asks a logged comparison again.  MIT License.
 *
 * One JSON object per line, appended with appendLineDurably() (write + fsync) before the answer
 * is acknowledged to the person or returned to the trainer:
 *
 * @code
 *   {"session":2,"query":0,"of":6,"first":10412,"second":7310,"label":"first","crc32":"3f0c9a1e"}
 *   {"session":2,"stop":true,"crc32":"8b41d2c7"}
 * @endcode
 *
 * `first` / `second` are the segments' start indices (global transition indices in the replay
 * buffer), `of` the number of queries in the session, and `label` one of "first", "second",
 * "equal", "skip" (metapref::Label).  A stop line records that the person ended feedback for the
 * run.  Every line ends with the member "crc32", the CRC-32 of the line's object without it
 * (core/checked_lines.hpp).  Opening a log reads it back; a torn last line (no newline and a
 * failing CRC: a crash mid-write) is cut off the file with a warning, so the next append starts
 * on a clean line (droppedLines()); a last line that lost only its newline is kept.  Any other
 * damaged or unreadable line (a changed character, joined lines, a duplicate answer) is refused
 * with a FormatError naming the file and the line: an answer is never dropped silently and then
 * asked again.
 *
 * Resume: a session of queries q_0..q_{n-1} continues the latest logged session whose answers all
 * fit it (same `of` = n, and for each logged query index i the same two starts as q_i); its logged
 * answers are reused and only the others are asked.  Otherwise it is a new session, numbered one
 * past the largest logged one.  The ground truth (rewards) never enters the log.
 */
#ifndef METAPREF_TEACHER_HUMAN_LOG_HPP
#define METAPREF_TEACHER_HUMAN_LOG_HPP

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/checked_lines.hpp"
#include "metapref/core/file.hpp"
#include "metapref/preference/comparison.hpp"

namespace metapref {

//! The Label named by labelName(), or std::nullopt.
inline std::optional<Label> labelFromName(std::string_view s) {
  if (s == "first") return Label::FirstPreferred;
  if (s == "second") return Label::SecondPreferred;
  if (s == "equal") return Label::Equal;
  if (s == "skip") return Label::Skipped;
  return std::nullopt;
}

class HumanLabelLog {
 public:
  //! One logged answer.
  struct Answer {
    std::int64_t session = 0;
    std::int64_t query = 0;
    std::int64_t of = 0;
    std::int64_t first = -1;
    std::int64_t second = -1;
    Label label = Label::Skipped;
  };
  //! Where a session of queries stands in the log.
  struct Resume {
    std::int64_t session = 0;                  //!< the session's index
    std::vector<std::optional<Label>> answers; //!< logged answers, one slot per query
  };

  HumanLabelLog() = default;
  //! Opens and reads the log at `path` (created on the first append); empty: memory only.
  explicit HumanLabelLog(std::filesystem::path path, const WarningSink& warn = warnOnStderr) : path_(std::move(path)) {
    if (path_.empty()) return;
    const std::vector<CheckedLine> lines =
        readCheckedLines(path_, LineFormat::jsonObject(), {}, [&](const std::string& w) {
          ++dropped_;
          warn(w);
        });
    for (const CheckedLine& l : lines)
      if (!parseLine(l.text))
        detail::fail<FormatError>("metapref::HumanLabelLog::HumanLabelLog()",
                                  "`" + path_.string() + "` line " + std::to_string(l.number) +
                                      ": not an answer or stop record, or an answer logged twice: \"" +
                                      l.text.substr(0, 100) + "\"");
  }

  const std::filesystem::path& path() const { return path_; }
  //! Every answer read or appended, in log order.
  const std::vector<Answer>& answers() const { return answers_; }
  //! Number of answers (skips included): what counts against the budget.
  std::int64_t answeredCount() const { return static_cast<std::int64_t>(answers_.size()); }
  //! Torn last lines cut when the log was opened (0 or 1).
  std::size_t droppedLines() const { return dropped_; }
  //! Whether the person stopped feedback for the run.
  bool stopped() const { return stopped_; }
  //! One past the largest logged session (0 for an empty log).
  std::int64_t nextSession() const { return maxSession_ + 1; }

  //! The session `queries` continue, with its logged answers (see the file comment).
  Resume resume(std::span<const Comparison> queries) const {
    Resume r;
    r.answers.assign(queries.size(), std::nullopt);
    const auto n = static_cast<std::int64_t>(queries.size());
    for (auto it = sessions_.rbegin(); it != sessions_.rend(); ++it) {
      bool fits = true;
      for (std::size_t k : it->second) {
        const Answer& a = answers_[k];
        if (a.of != n || a.query < 0 || a.query >= n ||
            a.first != queries[static_cast<std::size_t>(a.query)].first.start ||
            a.second != queries[static_cast<std::size_t>(a.query)].second.start) {
          fits = false;
          break;
        }
      }
      if (!fits) continue;
      r.session = it->first;
      for (std::size_t k : it->second) r.answers[static_cast<std::size_t>(answers_[k].query)] = answers_[k].label;
      return r;
    }
    r.session = nextSession();
    return r;
  }

  //! The logged answer to query `query` of `session`, if any.
  std::optional<Label> find(std::int64_t session, std::int64_t query) const {
    auto it = sessions_.find(session);
    if (it == sessions_.end()) return std::nullopt;
    for (std::size_t k : it->second)
      if (answers_[k].query == query) return answers_[k].label;
    return std::nullopt;
  }

  //! Appends one answer durably (fsync) and records it; throws InvalidArgument on a duplicate.
  void append(const Answer& a) {
    constexpr std::string_view where = "metapref::HumanLabelLog::append()";
    if (a.session < 0) detail::fail(where, "session", ">= 0", a.session);
    if (a.query < 0 || a.query >= a.of)
      detail::fail(where, "query index", "in [0, " + std::to_string(a.of) + ")", a.query);
    if (find(a.session, a.query))
      detail::fail(where, "query " + std::to_string(a.query) + " of session " + std::to_string(a.session),
                   "not yet answered", "already answered");
    if (!path_.empty()) {
      std::string line = "{\"session\":" + std::to_string(a.session) + ",\"query\":" + std::to_string(a.query) +
                         ",\"of\":" + std::to_string(a.of) + ",\"first\":" + std::to_string(a.first) +
                         ",\"second\":" + std::to_string(a.second) + ",\"label\":\"";
      line += labelName(a.label);
      line += "\"}";
      appendLineDurably(path_, checkedLine(line, LineFormat::jsonObject()));
    }
    record(a);
  }

  //! Records durably that the person stopped feedback for the run (in `session`).
  void appendStop(std::int64_t session) {
    if (!path_.empty())
      appendLineDurably(path_, checkedLine("{\"session\":" + std::to_string(session) + ",\"stop\":true}",
                                           LineFormat::jsonObject()));
    stopped_ = true;
    maxSession_ = std::max(maxSession_, session);
  }

 private:
  void record(const Answer& a) {
    sessions_[a.session].push_back(answers_.size());
    answers_.push_back(a);
    maxSession_ = std::max(maxSession_, a.session);
  }

  // A flat JSON object of integer, string and boolean values, as append() writes it.
  bool parseLine(std::string_view s) {
    std::map<std::string, std::string, std::less<>> kv;
    std::size_t i = 0;
    auto ws = [&] {
      while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) ++i;
    };
    ws();
    if (i >= s.size() || s[i++] != '{') return false;
    for (;;) {
      ws();
      if (i >= s.size() || s[i++] != '"') return false;
      const std::size_t k0 = i;
      while (i < s.size() && s[i] != '"') ++i;
      if (i >= s.size()) return false;
      std::string key(s.substr(k0, i - k0));
      ++i;
      ws();
      if (i >= s.size() || s[i++] != ':') return false;
      ws();
      std::string value;
      if (i < s.size() && s[i] == '"') {
        const std::size_t v0 = ++i;
        while (i < s.size() && s[i] != '"') ++i;
        if (i >= s.size()) return false;
        value = "\"" + std::string(s.substr(v0, i - v0));
        ++i;
      } else {
        const std::size_t v0 = i;
        while (i < s.size() && s[i] != ',' && s[i] != '}' && s[i] != ' ') ++i;
        value = std::string(s.substr(v0, i - v0));
        if (value.empty()) return false;
      }
      kv[key] = value;
      ws();
      if (i >= s.size()) return false;
      if (s[i] == ',') {
        ++i;
        continue;
      }
      if (s[i++] != '}') return false;
      break;
    }
    ws();
    if (i != s.size()) return false;
    auto integer = [&](std::string_view key, std::int64_t& out) {
      auto it = kv.find(key);
      if (it == kv.end() || it->second.empty() || it->second[0] == '"') return false;
      std::size_t used = 0;
      try {
        out = std::stoll(it->second, &used);
      } catch (const std::exception&) {
        return false;
      }
      return used == it->second.size();
    };
    Answer a;
    if (!integer("session", a.session) || a.session < 0) return false;
    if (auto st = kv.find("stop"); st != kv.end()) {
      if (st->second != "true") return false;
      stopped_ = true;
      maxSession_ = std::max(maxSession_, a.session);
      return true;
    }
    if (!integer("query", a.query) || !integer("of", a.of) || !integer("first", a.first) ||
        !integer("second", a.second))
      return false;
    auto lab = kv.find("label");
    if (lab == kv.end() || lab->second.empty() || lab->second[0] != '"') return false;
    const auto label = labelFromName(std::string_view(lab->second).substr(1));
    if (!label || a.query < 0 || a.query >= a.of || find(a.session, a.query)) return false;
    a.label = *label;
    record(a);
    return true;
  }

  std::filesystem::path path_;
  std::vector<Answer> answers_;
  std::map<std::int64_t, std::vector<std::size_t>> sessions_;  // session -> indices into answers_
  std::int64_t maxSession_ = -1;
  std::size_t dropped_ = 0;
  bool stopped_ = false;
};

}  // namespace metapref

#endif
