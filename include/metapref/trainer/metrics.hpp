/**
 * @file trainer/metrics.hpp
 * @brief Evaluation results and the append-only metrics log of a run.  MIT License.
 *
 * metrics.csv has one row per evaluation, appended and flushed to the disk as it comes; the file
 * is never rewritten or truncated.  A resumed run skips the evaluations the log already holds.
 */
#ifndef METAPREF_TRAINER_METRICS_HPP
#define METAPREF_TRAINER_METRICS_HPP

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "metapref/core/check.hpp"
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
           "reward_epochs,eval_return,eval_success,eval_goal_distance,wall_seconds";
  }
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
 * The append-only metrics.csv of a run folder.  The header is written when the file is new;
 * lastLoggedStep() tells a resumed run which evaluations are already in the file.
 */
class MetricsLog {
 public:
  MetricsLog() = default;
  explicit MetricsLog(std::filesystem::path path) : path_(std::move(path)) {
    if (path_.empty()) return;
    std::ifstream in(path_);
    if (!in) {
      appendLineDurably(path_, MetricsRow::header());
      return;
    }
    std::string line;
    bool first = true;
    while (std::getline(in, line)) {
      if (first) {
        first = false;
        if (line != MetricsRow::header())
          detail::fail<FormatError>("metapref::MetricsLog::MetricsLog()", "header of `" + path_.string() + "`",
                                    MetricsRow::header(), line);
        continue;
      }
      const auto comma = line.find(',');
      if (comma == std::string::npos || line.back() == ',') continue;  // a torn last line
      try {
        last_ = std::max<std::int64_t>(last_, std::stoll(line.substr(0, comma)));
      } catch (const std::exception&) {
      }
    }
    if (first) appendLineDurably(path_, MetricsRow::header());
  }
  //! The largest env_steps already logged (-1 if none).
  std::int64_t lastLoggedStep() const { return last_; }
  //! Appends a row unless its step is already logged; returns whether it was written.
  bool append(const MetricsRow& row) {
    if (row.envSteps <= last_) return false;
    if (!path_.empty()) appendLineDurably(path_, row.csv());
    last_ = row.envSteps;
    return true;
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  std::int64_t last_ = -1;
};

}  // namespace metapref

#endif
