cmake_minimum_required(VERSION 3.25)
project(metapref VERSION 0.1.0
  DESCRIPTION "Meta-learned preference reward models and few-shot preference-based RL"
  LANGUAGES CXX)

include(GNUInstallDirs)

option(METAPREF_BUILD_TESTS      "Build the unit tests"             ${PROJECT_IS_TOP_LEVEL})
option(METAPREF_BUILD_EXAMPLES   "Build the example programs"       ${PROJECT_IS_TOP_LEVEL})
option(METAPREF_BUILD_BENCHMARKS "Build the Google Benchmarks"      OFF)
option(METAPREF_INSTALL          "Generate install/export rules"    ${PROJECT_IS_TOP_LEVEL})
option(METAPREF_WERROR           "Developer builds: treat warnings as errors"                 OFF)
option(METAPREF_SANITIZE         "Developer builds: AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(METAPREF_NATIVE_PROGRAMS  "Example programs: compile for this CPU (-march=native, -O3); the binaries then need a CPU like it" ON)
option(METAPREF_HEADER_CHECK     "Tests: compile every public header on its own (self-containment check)" ON)
option(METAPREF_USE_BLAS         "Benchmarks/examples: route Eigen's products to an external BLAS (EIGEN_USE_BLAS)" OFF)

find_package(Eigen3 REQUIRED NO_MODULE)   # version checked in code (metapref/metapref.hpp)

add_library(metapref INTERFACE)
add_library(metapref::metapref ALIAS metapref)
target_include_directories(metapref INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(metapref INTERFACE cxx_std_20)
target_link_libraries(metapref INTERFACE Eigen3::Eigen)
find_package(Threads REQUIRED)
target_link_libraries(metapref INTERFACE Threads::Threads)

# Optional: the human teachers' browser server (teacher/web.hpp) needs cpp-httplib and
# nlohmann-json.  metapref::human exists only when both are found (Debian's libcpp-httplib-dev
# ships a pkg-config file, no CMake config, so pkg-config is the fallback).
find_package(nlohmann_json 3 CONFIG QUIET)
find_package(httplib CONFIG QUIET)
set(METAPREF_HUMAN_HTTPLIB "")
if(TARGET httplib::httplib)
  set(METAPREF_HUMAN_HTTPLIB httplib::httplib)
else()
  find_package(PkgConfig QUIET)
  if(PkgConfig_FOUND)
    pkg_check_modules(METAPREF_HTTPLIB QUIET IMPORTED_TARGET cpp-httplib)
    if(TARGET PkgConfig::METAPREF_HTTPLIB)
      set(METAPREF_HUMAN_HTTPLIB PkgConfig::METAPREF_HTTPLIB)
    endif()
  endif()
endif()
if(METAPREF_HUMAN_HTTPLIB AND TARGET nlohmann_json::nlohmann_json)
  add_library(metapref_human INTERFACE)
  add_library(metapref::human ALIAS metapref_human)
  set_target_properties(metapref_human PROPERTIES EXPORT_NAME human)
  target_link_libraries(metapref_human INTERFACE metapref ${METAPREF_HUMAN_HTTPLIB} nlohmann_json::nlohmann_json)
  # Lets programs that also build without it (examples/fewshot_pbrl) offer --teacher web.
  target_compile_definitions(metapref_human INTERFACE METAPREF_HAS_WEB_TEACHER=1)
endif()

# Developer-only flags: linked by our tests, examples and benchmarks, never exported.
add_library(metapref_dev INTERFACE)
target_compile_options(metapref_dev INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>)
if(METAPREF_WERROR)
  target_compile_options(metapref_dev INTERFACE $<$<CXX_COMPILER_ID:GNU,Clang>:-Werror>)
endif()
if(METAPREF_SANITIZE)
  target_compile_options(metapref_dev INTERFACE -fsanitize=address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer -O1 -g)
  target_link_options(metapref_dev INTERFACE -fsanitize=address,undefined)
  # The AVX-512 kernels (dispatched at run time) cost clang about 80 s more per instrumented
  # test; the sanitizer build leaves them out of everything but the targets that set
  # METAPREF_KEEP_AVX512_KERNELS (test_avx512_kernels, which checks them and the networks on
  # them under ASan/UBSan).  The Release build runs every test on them.
  target_compile_definitions(metapref_dev INTERFACE
    $<$<NOT:$<BOOL:$<TARGET_PROPERTY:METAPREF_KEEP_AVX512_KERNELS>>>:METAPREF_NO_AVX512_KERNELS>)
endif()
if(METAPREF_USE_BLAS)
  # Eigen's documented external-BLAS path for our own programs (benchmarks, examples): set
  # BLA_VENDOR (OpenBLAS, FLAME for BLIS, ...) to choose the library.  Never on the exported target.
  find_package(BLAS REQUIRED)
  target_compile_definitions(metapref_dev INTERFACE EIGEN_USE_BLAS)
  target_link_libraries(metapref_dev INTERFACE BLAS::BLAS)
endif()

if(PROJECT_IS_TOP_LEVEL)
  include(CTest)
endif()
if(METAPREF_BUILD_TESTS AND BUILD_TESTING)
  add_subdirectory(tests)
endif()
if(METAPREF_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(METAPREF_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

if(METAPREF_INSTALL)
  include(CMakePackageConfigHelpers)
  set(METAPREF_CMAKE_DIR "${CMAKE_INSTALL_DATADIR}/cmake/metapref")
  install(TARGETS metapref EXPORT metaprefTargets)
  install(DIRECTORY include/ DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}")
  install(EXPORT metaprefTargets NAMESPACE metapref:: DESTINATION "${METAPREF_CMAKE_DIR}")
  configure_package_config_file(cmake/metaprefConfig.cmake.in
    "${PROJECT_BINARY_DIR}/metaprefConfig.cmake"
    INSTALL_DESTINATION "${METAPREF_CMAKE_DIR}"
    NO_SET_AND_CHECK_MACRO)
  write_basic_package_version_file("${PROJECT_BINARY_DIR}/metaprefConfigVersion.cmake"
    COMPATIBILITY SameMinorVersion
    ARCH_INDEPENDENT)
  install(FILES "${PROJECT_BINARY_DIR}/metaprefConfig.cmake"
                "${PROJECT_BINARY_DIR}/metaprefConfigVersion.cmake"
          DESTINATION "${METAPREF_CMAKE_DIR}")
  install(FILES LICENSE DESTINATION "${CMAKE_INSTALL_DATADIR}/doc/metapref")
  export(EXPORT metaprefTargets NAMESPACE metapref:: FILE "${PROJECT_BINARY_DIR}/metaprefTargets.cmake")
  if(TARGET metapref_human)
    # A separate export set, loaded by the package config only when its dependencies are found.
    install(TARGETS metapref_human EXPORT metaprefHumanTargets)
    install(EXPORT metaprefHumanTargets NAMESPACE metapref:: DESTINATION "${METAPREF_CMAKE_DIR}")
    export(EXPORT metaprefHumanTargets NAMESPACE metapref:: FILE "${PROJECT_BINARY_DIR}/metaprefHumanTargets.cmake")
  endif()
endif()
