/**
 * @file query.hpp
 * @brief Module header: query samplers (uniform, disagreement, entropy, k-center greedy) and the
 *        query schedule.  MIT License.
 */
#ifndef METAPREF_QUERY_HPP
#define METAPREF_QUERY_HPP

#include "metapref/query/sampler.hpp"

#endif
