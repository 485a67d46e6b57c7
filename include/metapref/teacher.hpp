/**
 * @file teacher.hpp
 * @brief Module header of the simulated teachers: the Teacher concepts, the scripted oracle and
 *        B-Pref's noisy teacher with its named presets.  MIT License.
 */
#ifndef METAPREF_TEACHER_HPP
#define METAPREF_TEACHER_HPP

#include "metapref/teacher/concepts.hpp"
#include "metapref/teacher/noisy.hpp"
#include "metapref/teacher/scripted.hpp"

#endif
