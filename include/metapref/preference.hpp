/**
 * @file preference.hpp
 * @brief Module header: segments, comparisons, preference batches, likelihoods and the reward
 *        model.  MIT License.
 */
#ifndef METAPREF_PREFERENCE_HPP
#define METAPREF_PREFERENCE_HPP

#include "metapref/preference/batch.hpp"
#include "metapref/preference/bradley_terry.hpp"
#include "metapref/preference/comparison.hpp"
#include "metapref/preference/concepts.hpp"
#include "metapref/preference/likelihood.hpp"
#include "metapref/preference/reward_model.hpp"
#include "metapref/preference/segment.hpp"

#endif
