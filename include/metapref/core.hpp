/**
 * @file core.hpp
 * @brief Module header: errors, argument checks, random generators, files, parallel loops.
 *        MIT License.
 */
#ifndef METAPREF_CORE_HPP
#define METAPREF_CORE_HPP

#include "metapref/core/check.hpp"
#include "metapref/core/checked_lines.hpp"
#include "metapref/core/errors.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/core/random.hpp"
#include "metapref/core/sha256.hpp"

#endif
