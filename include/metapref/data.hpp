/**
 * @file data.hpp
 * @brief Module header of the offline data: transition datasets and their file, episode-aware
 *        segment sampling, rollout collection and artificial comparisons.  MIT License.
 */
#ifndef METAPREF_DATA_HPP
#define METAPREF_DATA_HPP

#include "metapref/data/collect.hpp"
#include "metapref/data/comparisons.hpp"
#include "metapref/data/dataset.hpp"
#include "metapref/data/npy.hpp"

#endif
