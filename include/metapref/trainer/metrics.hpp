/**
 * @file trainer/metrics.hpp
 * @brief Evaluation results and the append-only metrics log of a run.  MIT License.
 *
 * metrics.csv has one row per evaluation, appended and flushed to the disk as it comes; the file
 * is never rewritten (only a torn last row is cut).  A resumed run skips the evaluations the log
 * already holds.  The last column, crc32, is the CRC-32 of the row's text before its last comma
 * (core/checked_lines.hpp): a torn last row is cut with a warning, any other damaged row is
 * refused naming the file and the line, so a damaged file is never used silently.
 */
#ifndef METAPREF_TRAINER_METRICS_HPP
#define METAPREF_TRAINER_METRICS_HPP

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/checked_lines.hpp"
#include "metapref/core/file.hpp"

namespace metapref {

//! Deterministic evaluation on the true reward, averaged over episodes.
struct EvaluationResult {
  double meanReturn = 0.0;        //!< mean true return per episode
  double successRate = 0.0;       //!< fraction of episodes with a success on some step
  double finalGoalDistance = 0.0; //!< mean goal distance at each episode's last step
  int episodes = 0;
};

//! One row of metrics.csv.
struct MetricsRow {
  std::int64_t envSteps = 0;
  std::int64_t queriesAsked = 0;
  std::int64_t queriesLabelled = 0;
  std::int64_t queriesSkipped = 0;
  double teacherAgreement = 0.0;  //!< fraction of decisive labels that agree with the scripted oracle
  double rewardAccuracy = 0.0;    //!< accuracy of the last reward update's last epoch
  int rewardEpochs = 0;           //!< epochs of the last reward update
  EvaluationResult eval;
  double wallSeconds = 0.0;

  static std::string header() {
    return "env_steps,queries_asked,queries_labelled,queries_skipped,teacher_agreement,reward_accuracy,"
           "reward_epochs,eval_return,eval_success,eval_goal_distance,wall_seconds,crc32";
  }
  std::int64_t key() const { return envSteps; }
  //! The row's values (without the crc32 column).
  std::string csv() const {
    std::ostringstream os;
    os.precision(9);
    os << envSteps << ',' << queriesAsked << ',' << queriesLabelled << ',' << queriesSkipped << ','
       << teacherAgreement << ',' << rewardAccuracy << ',' << rewardEpochs << ',' << eval.meanReturn << ','
       << eval.successRate << ',' << eval.finalGoalDistance << ',' << wallSeconds;
    return os.str();
  }
};

/**
 * An append-only CSV log whose rows are keyed by their first column, in increasing order, each
 * row ending with its CRC-32 (core/checked_lines.hpp).  The header (Row::header()) is written
 * when the file is new; lastKey() tells a resumed run which rows are already in the file.
 * Row provides static header(), csv() (the values without the crc32 column) and key().
 */
template <class Row>
class CheckedCsvLog {
 public:
  CheckedCsvLog() = default;
  explicit CheckedCsvLog(std::filesystem::path path, const WarningSink& warn = warnOnStderr) : path_(std::move(path)) {
    if (path_.empty()) return;
    constexpr std::string_view where = "metapref::CheckedCsvLog::CheckedCsvLog()";
    const std::vector<CheckedLine> lines = readCheckedLines(path_, ',', {Row::header()}, warn);
    if (lines.empty()) {
      appendLineDurably(path_, Row::header());
      return;
    }
    if (lines.front().number != 1 || lines.front().text != Row::header())
      detail::fail<FormatError>(where, "header of `" + path_.string() + "` (line 1)", Row::header(), lines.front().text);
    const std::string column = Row::header().substr(0, Row::header().find(','));
    for (std::size_t k = 1; k < lines.size(); ++k) {
      const std::string& row = lines[k].text;
      const std::string at = "`" + path_.string() + "` line " + std::to_string(lines[k].number);
      if (row == Row::header()) detail::fail<FormatError>(where, at + ": a second header");
      std::int64_t key = -1;
      try {
        key = std::stoll(row.substr(0, row.find(',')));
      } catch (const std::exception&) {
        detail::fail<FormatError>(where, at + ": " + column, "an integer", row.substr(0, row.find(',')));
      }
      if (key <= last_)
        detail::fail<FormatError>(where, at + ": " + column, "> " + std::to_string(last_) + " (rows in order)", key);
      last_ = key;
    }
  }
  //! The largest key already logged (-1 if none).
  std::int64_t lastKey() const { return last_; }
  //! Appends a row unless its key is already logged; returns whether it was written.
  bool append(const Row& row) {
    if (row.key() <= last_) return false;
    if (!path_.empty()) appendLineDurably(path_, checkedLine(row.csv(), ','));
    last_ = row.key();
    return true;
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  std::int64_t last_ = -1;
};

/**
 * The append-only metrics.csv of a run folder, keyed by env_steps; lastLoggedStep() tells a
 * resumed run which evaluations are already in the file.
 */
class MetricsLog : public CheckedCsvLog<MetricsRow> {
 public:
  using CheckedCsvLog<MetricsRow>::CheckedCsvLog;
  //! The largest env_steps already logged (-1 if none).
  std::int64_t lastLoggedStep() const { return lastKey(); }
};

}  // namespace metapref

#endif
