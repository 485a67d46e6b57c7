find_package(Catch2 2.13 REQUIRED)
include(Catch)

add_library(metapref_catch_main OBJECT catch_main.cpp)
target_link_libraries(metapref_catch_main PUBLIC Catch2::Catch2)
# Built as C++20 like the tests (clang would otherwise compile it as C++14, and string_view
# printing would not link).
target_compile_features(metapref_catch_main PUBLIC cxx_std_20)

# One test executable per module: every tests/test_<module>.cpp becomes test_<module>.
# Tests tagged [.slow] are hidden from the default run; the ctest entry slow.<module> runs them
# under the label `slow`, which ./scripts/test leaves out (ctest -LE slow).
function(metapref_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE metapref::metapref metapref_dev metapref_catch_main)
  target_compile_definitions(${name} PRIVATE
    "METAPREF_EXPECTED_VERSION=\"${PROJECT_VERSION}\""
    "METAPREF_TEST_DATA_DIR=\"${CMAKE_CURRENT_SOURCE_DIR}/data\"")
  # Executables named test_*_release hold learning smoke tests that are run in the Release build
  # only (label release_only; the sanitizer build of ./scripts/test leaves them out).
  set(_labels unit)
  if(name MATCHES "_release$")
    set(_labels release_only)
  endif()
  catch_discover_tests(${name} TEST_PREFIX "${name}." PROPERTIES LABELS "${_labels}" TIMEOUT 900)
  add_test(NAME slow.${name} COMMAND ${name} "[slow]")
  set_tests_properties(slow.${name} PROPERTIES LABELS slow TIMEOUT 3600)
endfunction()

file(GLOB _test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
foreach(src IN LISTS _test_sources)
  get_filename_component(name "${src}" NAME_WE)
  metapref_add_test(${name} "${src}")
endforeach()

# Header self-containment: one generated translation unit per public header (compile-only, so
# the sanitizer build of ./scripts/test skips it).
if(NOT METAPREF_SANITIZE)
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
target_link_libraries(metapref_header_check PRIVATE metapref::metapref metapref_dev)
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
