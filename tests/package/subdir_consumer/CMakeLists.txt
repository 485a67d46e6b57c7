# A project that vendors metapref with add_subdirectory().
cmake_minimum_required(VERSION 3.25)
project(metapref_subdir_consumer LANGUAGES CXX)

if(NOT METAPREF_SOURCE_DIR)
  message(FATAL_ERROR "configure with -DMETAPREF_SOURCE_DIR=<metapref source tree>")
endif()
add_subdirectory("${METAPREF_SOURCE_DIR}" metapref-build)

if(NOT TARGET metapref::metapref)
  message(FATAL_ERROR "add_subdirectory(metapref) did not define metapref::metapref")
endif()
# metapref is not the top-level project here: its tests, examples and install rules stay off.
foreach(t test_nn test_preference metapref_catch_main metapref_header_check)
  if(TARGET ${t})
    message(FATAL_ERROR "add_subdirectory(metapref) defined its test target `${t}`; tests must be off "
                        "when metapref is not the top-level project")
  endif()
endforeach()
if(METAPREF_BUILD_TESTS OR METAPREF_BUILD_EXAMPLES OR METAPREF_INSTALL)
  message(FATAL_ERROR "metapref's tests/examples/install options default to ON in a parent project")
endif()

add_executable(subdir_app main.cpp)
target_link_libraries(subdir_app PRIVATE metapref::metapref)
if(DEFINED METAPREF_EXPECTED_VERSION)
  target_compile_definitions(subdir_app PRIVATE "METAPREF_PACKAGE_VERSION=\"${METAPREF_EXPECTED_VERSION}\"")
endif()
