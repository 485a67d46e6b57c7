# A project using an installed metapref exactly as the README says: find_package + one target.
# No CMAKE_CXX_STANDARD and no Eigen here: C++20 and Eigen must arrive through metapref::metapref.
cmake_minimum_required(VERSION 3.25)
project(metapref_consumer LANGUAGES CXX)

find_package(metapref ${METAPREF_VERSION_SPEC} CONFIG REQUIRED)

# The package must come from the prefix the test just installed, not from anywhere else.
if(DEFINED METAPREF_EXPECTED_PREFIX)
  cmake_path(IS_PREFIX METAPREF_EXPECTED_PREFIX "${metapref_DIR}" NORMALIZE found_in_prefix)
  if(NOT found_in_prefix)
    message(FATAL_ERROR "metapref was found in ${metapref_DIR}, not under ${METAPREF_EXPECTED_PREFIX}")
  endif()
endif()
if(DEFINED METAPREF_EXPECTED_VERSION AND NOT metapref_VERSION VERSION_EQUAL METAPREF_EXPECTED_VERSION)
  message(FATAL_ERROR "found metapref ${metapref_VERSION}, expected ${METAPREF_EXPECTED_VERSION}")
endif()

add_executable(app main.cpp)
target_link_libraries(app PRIVATE metapref::metapref)
# The version the package's version file reported, for main.cpp to compare with version.hpp.
target_compile_definitions(app PRIVATE "METAPREF_PACKAGE_VERSION=\"${metapref_VERSION}\"")
