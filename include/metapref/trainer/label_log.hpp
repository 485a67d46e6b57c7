/**
 * @file trainer/label_log.hpp
 * @brief The append-only log of a run's answers, so that no labelled query is ever lost and no
 *        query is asked twice.  MIT License.
 *
 * One line per feedback session, appended whole and fsync'ed before the trainer uses the answers:
 *
 *   <session> <draws> <stop 0|1> <count> (<label 0|1|2|3> <first start> <second start>) x count <crc32>
 *
 * after a header line (kHeader).  Label numbers are metapref::Label's; the starts are the
 * queries' buffer positions, checked on replay; `draws` is the number of values the teacher drew
 * from the run's random stream while answering the session, and `stop` whether it ended the
 * feedback.  A session is therefore logged entirely or not at all (a kill between two appends
 * cannot leave half a session), and a run resumed from an earlier checkpoint regenerates the same
 * queries, takes their answers from the log and advances its random stream by `draws` instead of
 * asking the teacher again: it leaves the stream exactly where the uninterrupted run left it,
 * also for teachers that draw random numbers (the noisy ones).  Every line carries its CRC-32
 * (core/checked_lines.hpp): a torn last line is cut with a warning, any other damaged line is
 * refused naming the file and the line.
 */
#ifndef METAPREF_TRAINER_LABEL_LOG_HPP
#define METAPREF_TRAINER_LABEL_LOG_HPP

#include <cstdint>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/checked_lines.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/random.hpp"
#include "metapref/preference/comparison.hpp"

namespace metapref {

class LabelLog {
 public:
  static constexpr const char* kHeader =
      "# metapref labels.log v2: session draws stop count (label first_start second_start)... crc32";

  struct Entry {
    Label label = Label::Skipped;
    std::int64_t firstStart = -1, secondStart = -1;
  };
  //! The answers of one session.
  struct Session {
    std::int64_t session = 0;
    std::uint64_t draws = 0;  //!< values the teacher drew from the run's stream
    bool stop = false;        //!< the teacher ended the feedback
    std::vector<Entry> answers;
    std::size_t line = 0;     //!< its line in the file (0: in memory only)
  };

  LabelLog() = default;
  //! Opens (and reads) the log at `path`; an empty path keeps the log in memory only.
  explicit LabelLog(std::filesystem::path path, const WarningSink& warn = warnOnStderr) : path_(std::move(path)) {
    if (path_.empty()) return;
    const std::vector<CheckedLine> lines = readCheckedLines(path_, ' ', {kHeader}, warn);
    constexpr std::string_view where = "metapref::LabelLog::LabelLog()";
    if (lines.empty()) {
      appendLineDurably(path_, kHeader);
      return;
    }
    if (lines.front().number != 1 || lines.front().text != kHeader)
      detail::fail<FormatError>(where, "`" + path_.string() + "` line 1: expected the header \"" + kHeader +
                                           "\" (a labels.log of an older metapref is not resumable), got \"" +
                                           lines.front().text.substr(0, 80) + "\"");
    for (std::size_t k = 1; k < lines.size(); ++k) {
      const CheckedLine& l = lines[k];
      const std::string at = "`" + path_.string() + "` line " + std::to_string(l.number);
      if (l.text == kHeader) detail::fail<FormatError>(where, at + ": a second header");
      std::istringstream is(l.text);
      Session s;
      int stop = 0;
      std::size_t count = 0;
      if (!(is >> s.session >> s.draws >> stop >> count) || s.session < 0 || (stop != 0 && stop != 1) ||
          count > (1u << 20))
        detail::fail<FormatError>(where, at + ": expected `session draws stop count ...`, got \"" + l.text + "\"");
      s.stop = stop == 1;
      s.line = l.number;
      for (std::size_t i = 0; i < count; ++i) {
        Entry e;
        int y = -1;
        if (!(is >> y >> e.firstStart >> e.secondStart) || y < 0 || y > 3)
          detail::fail<FormatError>(where, at + ": answer " + std::to_string(i) + " of " + std::to_string(count) +
                                               " is not `label(0..3) first_start second_start`");
        e.label = static_cast<Label>(y);
        s.answers.push_back(e);
      }
      std::string extra;
      if (is >> extra) detail::fail<FormatError>(where, at + ": unexpected text after the answers: \"" + extra + "\"");
      if (sessions_.count(s.session))
        detail::fail<FormatError>(where, at + ": session " + std::to_string(s.session) + " is already logged on line " +
                                             std::to_string(sessions_.at(s.session).line));
      sessions_.emplace(s.session, std::move(s));
    }
  }

  //! The logged answers of session `session`, if any.
  const Session* find(std::int64_t session) const {
    auto it = sessions_.find(session);
    return it == sessions_.end() ? nullptr : &it->second;
  }
  //! Appends (durably, in one line) the answers of one session not logged yet.
  void append(Session s) {
    if (sessions_.count(s.session))
      detail::fail("metapref::LabelLog::append()", "session", "one not logged yet", s.session);
    std::ostringstream os;
    os << s.session << ' ' << s.draws << ' ' << (s.stop ? 1 : 0) << ' ' << s.answers.size();
    for (const Entry& e : s.answers) os << ' ' << static_cast<int>(e.label) << ' ' << e.firstStart << ' ' << e.secondStart;
    if (!path_.empty()) appendLineDurably(path_, checkedLine(os.str(), ' '));
    sessions_.emplace(s.session, std::move(s));
  }
  //! Logged sessions.
  std::size_t sessions() const { return sessions_.size(); }
  //! Logged answers over all sessions.
  std::size_t size() const {
    std::size_t n = 0;
    for (const auto& [k, s] : sessions_) n += s.answers.size();
    return n;
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  std::map<std::int64_t, Session> sessions_;
};

namespace detail {

/**
 * How many values `after` is ahead of `before` (the same generator, advanced): counted by
 * stepping a copy, so up to `limit` (then InvalidArgument).
 */
inline std::uint64_t drawsBetween(const Rng& before, const Rng& after, std::uint64_t limit = std::uint64_t{1} << 22) {
  Rng probe = before;
  std::uint64_t n = 0;
  while (!(probe == after)) {
    if (n == limit)
      fail("metapref::detail::drawsBetween()", "random values drawn by the teacher in one session",
           "<= " + std::to_string(limit), "more");
    probe.discard(1);
    ++n;
  }
  return n;
}

}  // namespace detail

}  // namespace metapref

#endif
