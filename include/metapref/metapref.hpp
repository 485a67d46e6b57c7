/**
 * @file metapref.hpp
 * @brief Umbrella header of metapref: meta-learned preference reward models and few-shot
 *        preference-based reinforcement learning.  MIT License.
 *
 * Includes every core module (the optional human-teacher header, which needs cpp-httplib and
 * nlohmann-json, is not included; include <metapref/teacher/web.hpp> for it).
 */
#ifndef METAPREF_METAPREF_HPP
#define METAPREF_METAPREF_HPP

#if !defined(__cplusplus) || __cplusplus < 202002L
#error "metapref needs C++20: compile with -std=c++20 (or link the metapref::metapref CMake target, which asks for it)"
#endif

#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ < 11
#error "metapref needs g++ 11 or newer"
#endif
#if defined(__clang__) && __clang_major__ < 14
#error "metapref needs clang++ 14 or newer"
#endif

#include <Eigen/Core>
#if !EIGEN_VERSION_AT_LEAST(3, 4, 0)
#error "metapref needs Eigen 3.4 or newer (Debian: libeigen3-dev)"
#endif

#include "metapref/version.hpp"
#include "metapref/core.hpp"
#include "metapref/nn.hpp"
#include "metapref/preference.hpp"
#include "metapref/env.hpp"
#include "metapref/data.hpp"
#include "metapref/teacher.hpp"
#include "metapref/meta.hpp"
#include "metapref/rl.hpp"
#include "metapref/query.hpp"
#include "metapref/trainer.hpp"

#endif
