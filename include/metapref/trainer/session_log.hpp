/**
 * @file trainer/session_log.hpp
 * @brief sessions.csv: one row per feedback session, beside metrics.csv.  MIT License.
 *
 * Each row tells how the session went for the reward model and for the agent:
 *  - the reward model on every label so far (this session's included), before and after the
 *    update: loss (mean over the E members of the Bradley-Terry loss, mean over the pairs) and
 *    accuracy (mean over the E x B (member, decisive pair) entries); the update's epochs, its
 *    last epoch's loss and accuracy (UpdateReport) and whether the few-shot adapter fell back
 *    to Adam.  With no decisive label yet nothing is updated (`updated` 0, the columns 0);
 *  - SAC's latest update before the session: critic loss (sum over the two critics), actor loss
 *    and the temperature alpha (0 before the first update).
 * Appended as the sessions come, every row with its CRC-32 (the damage rules of
 * trainer/metrics.hpp); a resumed run skips the sessions already in the file.
 */
#ifndef METAPREF_TRAINER_SESSION_LOG_HPP
#define METAPREF_TRAINER_SESSION_LOG_HPP

#include <cstdint>
#include <sstream>
#include <string>

#include "metapref/trainer/metrics.hpp"

namespace metapref {

//! One row of sessions.csv.
struct SessionRow {
  std::int64_t session = 0;       //!< 0-based
  std::int64_t envSteps = 0;
  std::int64_t queriesAsked = 0;  //!< in all sessions so far
  std::int64_t labels = 0;        //!< stored labels (skipped ones are not stored)
  bool updated = false;           //!< the reward model was updated (some decisive label)
  double lossBefore = 0.0, accuracyBefore = 0.0;
  double lossAfter = 0.0, accuracyAfter = 0.0;
  int epochs = 0;
  double lastEpochLoss = 0.0, lastEpochAccuracy = 0.0;
  bool adamFallback = false;
  double criticLoss = 0.0, actorLoss = 0.0, alpha = 0.0;

  static std::string header() {
    return "session,env_steps,queries_asked,labels,reward_updated,reward_loss_before,reward_accuracy_before,"
           "reward_loss_after,reward_accuracy_after,reward_epochs,reward_last_epoch_loss,"
           "reward_last_epoch_accuracy,adam_fallback,sac_critic_loss,sac_actor_loss,sac_alpha,crc32";
  }
  std::int64_t key() const { return session; }
  std::string csv() const {
    std::ostringstream os;
    os.precision(9);
    os << session << ',' << envSteps << ',' << queriesAsked << ',' << labels << ',' << (updated ? 1 : 0) << ','
       << lossBefore << ',' << accuracyBefore << ',' << lossAfter << ',' << accuracyAfter << ',' << epochs << ','
       << lastEpochLoss << ',' << lastEpochAccuracy << ',' << (adamFallback ? 1 : 0) << ',' << criticLoss << ','
       << actorLoss << ',' << alpha;
    return os.str();
  }
};

//! The append-only sessions.csv of a run folder.
using SessionLog = CheckedCsvLog<SessionRow>;

}  // namespace metapref

#endif
