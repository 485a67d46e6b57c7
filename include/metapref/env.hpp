/**
 * @file env.hpp
 * @brief Module header of the environments: the Environment concept, the point mass, the point
 *        mass with a barrier, the reacher and the by-name registry.  MIT License.
 */
#ifndef METAPREF_ENV_HPP
#define METAPREF_ENV_HPP

#include "metapref/envs/any_environment.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/envs/point_mass.hpp"
#include "metapref/envs/point_mass_barrier.hpp"
#include "metapref/envs/reacher.hpp"

#endif
