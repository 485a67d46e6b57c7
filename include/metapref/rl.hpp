/**
 * @file rl.hpp
 * @brief Module header: replay buffer, reward sources, soft actor-critic and PEBBLE's
 *        state-entropy pre-exploration.  MIT License.
 */
#ifndef METAPREF_RL_HPP
#define METAPREF_RL_HPP

#include "metapref/rl/replay_buffer.hpp"
#include "metapref/rl/reward_source.hpp"
#include "metapref/rl/sac.hpp"
#include "metapref/rl/state_entropy.hpp"

#endif
