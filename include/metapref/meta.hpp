/**
 * @file meta.hpp
 * @brief Module header: meta-learning of the reward model (MAML with exact second-order
 *        meta-gradients and learned inner rates, FOMAML, Reptile), task sets, the meta-training
 *        loop, checkpoints, and the online updaters (few-shot adapter, continual Adam).
 *        MIT License.
 */
#ifndef METAPREF_META_HPP
#define METAPREF_META_HPP

#include "metapref/meta/adapter.hpp"
#include "metapref/meta/checkpoint.hpp"
#include "metapref/meta/concepts.hpp"
#include "metapref/meta/inner_lr.hpp"
#include "metapref/meta/maml.hpp"
#include "metapref/meta/task_set.hpp"
#include "metapref/meta/trainer.hpp"
#include "metapref/meta/types.hpp"

#endif
