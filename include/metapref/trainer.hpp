/**
 * @file trainer.hpp
 * @brief Module header: Algorithm 1 (few-shot preference-based RL), its metrics and label logs.
 *        MIT License.
 */
#ifndef METAPREF_TRAINER_HPP
#define METAPREF_TRAINER_HPP

#include "metapref/trainer/label_log.hpp"
#include "metapref/trainer/metrics.hpp"
#include "metapref/trainer/preference_rl.hpp"
#include "metapref/trainer/session_log.hpp"

#endif
