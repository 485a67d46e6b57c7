# Script-mode driver of the package tests (see tests.cmake):
#   cmake -DMODE=find_package|add_subdirectory -DSOURCE_DIR=... -DBUILD_DIR=... -DCONSUMER=...
#         -DWORK=... -DGEN=... -DCXX=... -DEXPECTED_VERSION=... -DVERSION_SPEC=... -P run_package_test.cmake
# Every step runs through execute_process; a failing step stops the test with its output.
cmake_minimum_required(VERSION 3.25)

if(MODE STREQUAL "readme")
  # The README's code example must be tests/package/consumer/main.cpp verbatim, so that it is
  # compiled and run by package.find_package and cannot rot.
  file(READ "${SOURCE_DIR}/README.md" readme)
  file(READ "${SOURCE_DIR}/tests/package/consumer/main.cpp" main)
  string(REGEX MATCH "<!-- example: tests/package/consumer/main.cpp -->\n```cpp\n(.*)\n```\n<!-- end of example -->"
         found "${readme}")
  if(NOT found)
    message(FATAL_ERROR "README.md has no ```cpp block between `<!-- example: tests/package/consumer/main.cpp -->` "
                        "and `<!-- end of example -->`")
  endif()
  string(STRIP "${CMAKE_MATCH_1}" snippet)
  string(STRIP "${main}" main)
  if(NOT snippet STREQUAL main)
    message(FATAL_ERROR "The code example in README.md differs from tests/package/consumer/main.cpp; "
                        "copy one onto the other.")
  endif()
  message(STATUS "package test: README example == consumer/main.cpp: ok")
  return()
endif()

foreach(v MODE SOURCE_DIR BUILD_DIR CONSUMER WORK GEN CXX EXPECTED_VERSION VERSION_SPEC)
  if(NOT DEFINED ${v} OR "${${v}}" STREQUAL "")
    message(FATAL_ERROR "run_package_test.cmake: -D${v}=... is required")
  endif()
endforeach()

# Runs a command; on failure stops with the command and everything it printed.
function(run_step what)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
  if(NOT rc EQUAL 0)
    list(JOIN ARGN " " cmd)
    message(FATAL_ERROR "package test: ${what} failed (exit ${rc})\n  command: ${cmd}\n${out}")
  endif()
  if(what MATCHES "^run ")
    string(STRIP "${out}" out)
    message(STATUS "package test: ${what}: ok: ${out}")
  else()
    message(STATUS "package test: ${what}: ok")
  endif()
endfunction()

# Options every consumer configure gets: same generator and compiler, registries off.
set(gen_args -G "${GEN}")
if(GEN_PLATFORM)
  list(APPEND gen_args -A "${GEN_PLATFORM}")
endif()
if(GEN_TOOLSET)
  list(APPEND gen_args -T "${GEN_TOOLSET}")
endif()
if(MAKE_PROGRAM)
  list(APPEND gen_args "-DCMAKE_MAKE_PROGRAM=${MAKE_PROGRAM}")
endif()
if(NOT CONFIG)
  set(CONFIG Release)
endif()
set(common_args ${gen_args}
  "-DCMAKE_CXX_COMPILER=${CXX}"
  "-DCMAKE_BUILD_TYPE=${CONFIG}"
  -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF
  -DCMAKE_FIND_USE_SYSTEM_PACKAGE_REGISTRY=OFF
  "-DMETAPREF_EXPECTED_VERSION=${EXPECTED_VERSION}")

# 1. A fresh work dir: a rerun never sees a stale prefix or consumer build.
file(REMOVE_RECURSE "${WORK}")
file(MAKE_DIRECTORY "${WORK}")

if(MODE STREQUAL "find_package")
  set(prefix "${WORK}/prefix")
  # 2. Install into the fresh prefix.
  run_step("install into ${prefix}"
    "${CMAKE_COMMAND}" --install "${BUILD_DIR}" --prefix "${prefix}" --config "${CONFIG}")
  # 3. The installed layout.
  foreach(f share/cmake/metapref/metaprefConfig.cmake
            share/cmake/metapref/metaprefConfigVersion.cmake
            share/cmake/metapref/metaprefTargets.cmake
            include/metapref/metapref.hpp
            include/metapref/version.hpp)
    if(NOT EXISTS "${prefix}/${f}")
      file(GLOB_RECURSE installed RELATIVE "${prefix}" "${prefix}/*")
      list(JOIN installed "\n  " installed)
      message(FATAL_ERROR "package test: ${f} was not installed; the prefix holds:\n  ${installed}")
    endif()
  endforeach()
  message(STATUS "package test: installed files: ok")
  # 4-5. Configure, build and run the consumer against the prefix only.
  set(consumer_args ${common_args}
    "-DCMAKE_PREFIX_PATH=${prefix}"
    "-DMETAPREF_EXPECTED_PREFIX=${prefix}")
  run_step("configure the consumer"
    "${CMAKE_COMMAND}" -S "${CONSUMER}" -B "${WORK}/consumer" ${consumer_args}
    "-DMETAPREF_VERSION_SPEC=${VERSION_SPEC}")
  run_step("build the consumer" "${CMAKE_COMMAND}" --build "${WORK}/consumer" --config "${CONFIG}")
  file(GLOB_RECURSE app "${WORK}/consumer/app" "${WORK}/consumer/app.exe")
  if(NOT app)
    message(FATAL_ERROR "package test: the consumer built no `app` under ${WORK}/consumer")
  endif()
  list(GET app 0 app)
  run_step("run the consumer" "${app}")
  # The build tree is a package too (export(EXPORT)): -Dmetapref_DIR=<build dir>, no prefix.
  # Configuring is enough here: its include path is the in-tree one every test already builds with.
  run_step("configure the consumer against the build tree"
    "${CMAKE_COMMAND}" -S "${CONSUMER}" -B "${WORK}/consumer-build-tree" ${common_args}
    "-Dmetapref_DIR=${BUILD_DIR}" "-DMETAPREF_EXPECTED_PREFIX=${BUILD_DIR}"
    "-DMETAPREF_VERSION_SPEC=${VERSION_SPEC}")
  # 6. Negative case: a version the package cannot satisfy must make the configure fail.
  execute_process(
    COMMAND "${CMAKE_COMMAND}" -S "${CONSUMER}" -B "${WORK}/consumer-v99" ${consumer_args}
            -DMETAPREF_VERSION_SPEC=99
    RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
  if(rc EQUAL 0)
    message(FATAL_ERROR "package test: find_package(metapref 99) was accepted by version ${EXPECTED_VERSION}\n${out}")
  endif()
  if(NOT out MATCHES "metapref" OR NOT out MATCHES "99")
    message(FATAL_ERROR "package test: the version-99 configure failed, but not for the version:\n${out}")
  endif()
  message(STATUS "package test: find_package(metapref 99) rejected: ok")
  # 7. Components: `human` is found when metapref::human was built (and sets metapref_human_FOUND),
  #    an unknown one never is.  Configuring is enough.
  file(WRITE "${WORK}/components/CMakeLists.txt" [=[
cmake_minimum_required(VERSION 3.25)
project(metapref_components LANGUAGES CXX)
find_package(metapref CONFIG REQUIRED COMPONENTS ${METAPREF_COMPONENTS})
if("human" IN_LIST METAPREF_COMPONENTS AND (NOT metapref_human_FOUND OR NOT TARGET metapref::human))
  message(FATAL_ERROR "COMPONENTS human: metapref_human_FOUND = ${metapref_human_FOUND}")
endif()
]=])
  foreach(component human no_such_component)
    execute_process(
      COMMAND "${CMAKE_COMMAND}" -S "${WORK}/components" -B "${WORK}/components-${component}" ${consumer_args}
              "-DMETAPREF_COMPONENTS=${component}"
      RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
    if(component STREQUAL "human" AND HUMAN)
      if(NOT rc EQUAL 0)
        message(FATAL_ERROR "package test: find_package(metapref COMPONENTS human) failed although metapref::human was built:\n${out}")
      endif()
    elseif(rc EQUAL 0)
      message(FATAL_ERROR "package test: find_package(metapref COMPONENTS ${component}) was accepted:\n${out}")
    elseif(NOT out MATCHES "metapref")
      message(FATAL_ERROR "package test: COMPONENTS ${component} failed, but not in find_package(metapref):\n${out}")
    endif()
    message(STATUS "package test: find_package(metapref COMPONENTS ${component}): ok (exit ${rc})")
  endforeach()
elseif(MODE STREQUAL "add_subdirectory")
  run_step("configure the add_subdirectory consumer"
    "${CMAKE_COMMAND}" -S "${CONSUMER}" -B "${WORK}/consumer" ${common_args}
    "-DMETAPREF_SOURCE_DIR=${SOURCE_DIR}")
  run_step("build the add_subdirectory consumer" "${CMAKE_COMMAND}" --build "${WORK}/consumer" --config "${CONFIG}")
  file(GLOB_RECURSE app "${WORK}/consumer/subdir_app" "${WORK}/consumer/subdir_app.exe")
  if(NOT app)
    message(FATAL_ERROR "package test: the consumer built no `subdir_app` under ${WORK}/consumer")
  endif()
  list(GET app 0 app)
  run_step("run the add_subdirectory consumer" "${app}")
else()
  message(FATAL_ERROR "run_package_test.cmake: MODE must be find_package or add_subdirectory, got `${MODE}`")
endif()
