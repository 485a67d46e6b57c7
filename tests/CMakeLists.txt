find_package(Catch2 2.13 REQUIRED)
include(Catch)

add_library(metapref_catch_main OBJECT catch_main.cpp)
target_link_libraries(metapref_catch_main PUBLIC Catch2::Catch2)
# Built as C++20 like the tests (clang would otherwise compile it as C++14, and string_view
# printing would not link).
target_compile_features(metapref_catch_main PUBLIC cxx_std_20)

# CI option: sanitizer builds with line tables only instead of full debug information (-g).  ASan
# and UBSan reports keep file:line for every frame (inlined ones too); the objects are ~4x smaller,
# and clang compiles the tests ~20% faster.  The flag is linked after metapref_dev (through
# metapref_catch_main, which every test links last), so that it overrides metapref_dev's -g.
option(METAPREF_SANITIZE_LINE_TABLES "Sanitizer builds with clang: -gline-tables-only for the tests" OFF)
add_library(metapref_test_debug_info INTERFACE)
if(METAPREF_SANITIZE AND METAPREF_SANITIZE_LINE_TABLES AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  target_compile_options(metapref_test_debug_info INTERFACE -gline-tables-only)
endif()
target_link_libraries(metapref_catch_main PUBLIC metapref_test_debug_info)

# Precompiled header of the test executables with clang: Catch2, Eigen/Core and the heavy standard
# headers (~3 s of parsing per test otherwise).  Built once by metapref_test_pch, which has the
# same flags as every test, and reused by them (REUSE_FROM).  Not with g++ 12: measured in the
# Release build, its 120 MB .gch made the tests no faster to compile (CPU time went up).  Never
# used by the header check.
function(metapref_test_settings target)
  target_link_libraries(${target} PRIVATE metapref::metapref metapref_dev metapref_catch_main)
  target_compile_definitions(${target} PRIVATE
    "METAPREF_EXPECTED_VERSION=\"${PROJECT_VERSION}\""
    "METAPREF_TEST_DATA_DIR=\"${CMAKE_CURRENT_SOURCE_DIR}/data\"")
endfunction()
file(CONFIGURE OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/test_pch.cpp" CONTENT "// Builds the tests' precompiled header.\n")
add_library(metapref_test_pch OBJECT "${CMAKE_CURRENT_BINARY_DIR}/test_pch.cpp")
metapref_test_settings(metapref_test_pch)
set(METAPREF_TEST_PCH OFF)
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  set(METAPREF_TEST_PCH ON)
  target_precompile_headers(metapref_test_pch PRIVATE
    <algorithm> <array> <atomic> <chrono> <cmath> <cstdint> <filesystem> <fstream> <functional>
    <memory> <mutex> <random> <sstream> <string> <thread> <vector>
    <Eigen/Core> <catch2/catch.hpp>)
endif()

# A test that configures Eigen or Catch2 with macros before including them (test_rl defines
# EIGEN_RUNTIME_NO_MALLOC and eigen_assert) is compiled without the precompiled header.
function(metapref_use_test_pch target src)
  file(STRINGS "${src}" _configures REGEX "^#[ \t]*define[ \t]+(EIGEN_|eigen_|CATCH_)")
  if(METAPREF_TEST_PCH AND NOT _configures)
    target_precompile_headers(${target} REUSE_FROM metapref_test_pch)
  endif()
endfunction()

# ctest starts the longest tests first (COST), so that a parallel run does not end on one of them.
set(_metapref_test_cost_test_fewshot_smoke_release 60)
set(_metapref_test_cost_test_rl_pointmass_release 12)
set(_metapref_test_cost_test_rl 5)
set(_metapref_test_cost_test_trainer 3)

# One test executable per module: every tests/test_<module>.cpp becomes test_<module>.
# Tests tagged [.slow] are hidden from the default run; the ctest entry slow.<module> runs them
# under the label `slow`, which ./scripts/test leaves out (ctest -LE slow).
function(metapref_add_test name)
  set(_cost 0)
  if(DEFINED _metapref_test_cost_${name})
    set(_cost ${_metapref_test_cost_${name}})
  endif()
  # Executables named test_*_release hold learning smoke tests that are run in the Release build
  # only (label release_only; the sanitizer build of ./scripts/test leaves them out).
  if(name MATCHES "_release$" AND METAPREF_SANITIZE)
    # Sanitizer build: not part of `all`.  Its ctest entry <name> (label release_only) builds and
    # runs it on demand.  Clang still compiles the source with the same warnings and -Werror in
    # every build, as the object library <name>_clang_check (-O0, no sanitizers: clang's
    # diagnostics come from its front end, which is the same at every optimisation level).
    add_executable(${name} EXCLUDE_FROM_ALL ${ARGN})
    metapref_test_settings(${name})
    metapref_use_test_pch(${name} ${ARGN})
    add_library(${name}_clang_check OBJECT ${ARGN})
    metapref_test_settings(${name}_clang_check)
    target_link_libraries(${name}_clang_check PRIVATE metapref_test_compile_check)
    # With the AVX-512 kernels, which the sanitizer build leaves out elsewhere: clang's check of
    # their target("avx512f") functions in a translation unit built for plain x86-64.
    set_target_properties(${name}_clang_check PROPERTIES METAPREF_KEEP_AVX512_KERNELS ON)
    set(_run ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DTARGET=${name} -DCONFIG=$<CONFIG>
      -DEXE=$<TARGET_FILE:${name}>)
    add_test(NAME ${name} COMMAND ${_run} -P ${PROJECT_SOURCE_DIR}/cmake/metapref_build_and_run.cmake)
    add_test(NAME slow.${name} COMMAND ${_run} -DARGS=[slow] -P ${PROJECT_SOURCE_DIR}/cmake/metapref_build_and_run.cmake)
    set_tests_properties(${name} PROPERTIES LABELS release_only TIMEOUT 3600 RESOURCE_LOCK metapref_build_tree)
    set_tests_properties(slow.${name} PROPERTIES LABELS slow TIMEOUT 3600 RESOURCE_LOCK metapref_build_tree)
    return()
  endif()
  add_executable(${name} ${ARGN})
  metapref_test_settings(${name})
  metapref_use_test_pch(${name} ${ARGN})
  set(_labels unit)
  if(name MATCHES "_release$")
    set(_labels release_only)
  endif()
  catch_discover_tests(${name} TEST_PREFIX "${name}." PROPERTIES LABELS "${_labels}" TIMEOUT 900 COST ${_cost})
  add_test(NAME slow.${name} COMMAND ${name} "[slow]")
  set_tests_properties(slow.${name} PROPERTIES LABELS slow TIMEOUT 3600)
endfunction()

# The sanitizer build's compile check of the Release-only tests: appended after metapref_dev, so
# that it turns off the sanitizers, optimisation and debug information it adds.
add_library(metapref_test_compile_check INTERFACE)
target_compile_options(metapref_test_compile_check INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-fno-sanitize=all -O0 -g0>)

file(GLOB _test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
foreach(src IN LISTS _test_sources)
  get_filename_component(name "${src}" NAME_WE)
  metapref_add_test(${name} "${src}")
endforeach()

# Header self-containment: one generated translation unit per public header, compile-only
# (METAPREF_HEADER_CHECK).  ./scripts/test runs it in its clang build, uninstrumented and at -O0
# like the compile checks above: clang parses the umbrella header in 9 s where g++ 12 takes 25 s,
# which took the check from 300 s to about 170 s of CPU.  The AVX-512 kernels stay in.
if(METAPREF_HEADER_CHECK)
file(GLOB_RECURSE _public CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/include/metapref/*.hpp")
list(FILTER _public EXCLUDE REGEX "/detail/")
set(_tus "")
foreach(h IN LISTS _public)
  file(RELATIVE_PATH rel "${PROJECT_SOURCE_DIR}/include" "${h}")
  string(MAKE_C_IDENTIFIER "${rel}" id)
  set(_tu "${CMAKE_CURRENT_BINARY_DIR}/headers/${id}.cpp")
  file(CONFIGURE OUTPUT "${_tu}" CONTENT "#include <${rel}>\n#include <${rel}>\n")
  list(APPEND _tus "${_tu}")
endforeach()
add_library(metapref_header_check OBJECT ${_tus})
target_link_libraries(metapref_header_check PRIVATE metapref::metapref metapref_dev metapref_test_compile_check)
set_target_properties(metapref_header_check PROPERTIES METAPREF_KEEP_AVX512_KERNELS ON)
# Optional headers with their own dependencies are checked only when those are present.
if(TARGET metapref_human)
  target_link_libraries(metapref_header_check PRIVATE metapref_human)
endif()
endif()

# Extra per-area test registrations (package consumers, browser tests, ...) live in
# tests/<area>/tests.cmake, included here so that areas never edit each other's files.
file(GLOB _extra CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*/tests.cmake")
foreach(f IN LISTS _extra)
  include("${f}")
endforeach()
# The browser end-to-end test is one of the long ones too (see COST above).
if(TEST human.browser_e2e)
  set_tests_properties(human.browser_e2e PROPERTIES COST 18)
endif()
