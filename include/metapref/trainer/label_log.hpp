/**
 * @file trainer/label_log.hpp
 * @brief The append-only log of a run's answers, so that no labelled query is ever lost.
 *        MIT License.
 *
 * One line per answered query, appended and fsync'ed before the trainer uses the answer:
 *
 *   <session> <index in session> <label 0|1|2|3> <first start> <second start>
 *
 * (label numbers as metapref::Label; the starts are the queries' buffer positions, checked on
 * replay).  A run resumed from an earlier checkpoint regenerates the same queries and takes their
 * answers from the log instead of asking the teacher again.  A torn last line (a crash while
 * writing) is dropped.
 */
#ifndef METAPREF_TRAINER_LABEL_LOG_HPP
#define METAPREF_TRAINER_LABEL_LOG_HPP

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <utility>

#include "metapref/core/file.hpp"
#include "metapref/preference/comparison.hpp"

namespace metapref {

class LabelLog {
 public:
  struct Entry {
    Label label = Label::Skipped;
    std::int64_t firstStart = -1, secondStart = -1;
  };

  LabelLog() = default;
  //! Opens (and reads) the log at `path`; an empty path keeps the log in memory only.
  explicit LabelLog(std::filesystem::path path) : path_(std::move(path)) {
    if (path_.empty()) return;
    std::ifstream in(path_);
    std::string line;
    while (std::getline(in, line)) {
      if (in.eof() && !line.empty()) break;  // no trailing newline: a torn last line
      std::istringstream is(line);
      std::int64_t s, i, f, g;
      int y;
      if (!(is >> s >> i >> y >> f >> g) || y < 0 || y > 3) continue;
      entries_[{s, i}] = Entry{static_cast<Label>(y), f, g};
    }
  }
  //! The logged answer of query `index` of session `session`, if any.
  std::optional<Entry> find(std::int64_t session, std::int64_t index) const {
    auto it = entries_.find({session, index});
    if (it == entries_.end()) return std::nullopt;
    return it->second;
  }
  //! Appends (durably) one answer.
  void append(std::int64_t session, std::int64_t index, const Entry& e) {
    entries_[{session, index}] = e;
    if (path_.empty()) return;
    std::ostringstream os;
    os << session << ' ' << index << ' ' << static_cast<int>(e.label) << ' ' << e.firstStart << ' ' << e.secondStart;
    appendLineDurably(path_, os.str());
  }
  std::size_t size() const { return entries_.size(); }

 private:
  std::filesystem::path path_;
  std::map<std::pair<std::int64_t, std::int64_t>, Entry> entries_;
};

}  // namespace metapref

#endif
