# Builds one test executable that is not part of `all`, then runs it (the sanitizer build's
# entries for the Release-only tests, see tests/CMakeLists.txt):
#   cmake -DBUILD_DIR=... -DTARGET=... -DCONFIG=... -DEXE=<its file> [-DARGS=<arguments>]
#         -P metapref_build_and_run.cmake
cmake_minimum_required(VERSION 3.25)
if(NOT CONFIG)
  set(CONFIG Release)
endif()
execute_process(COMMAND "${CMAKE_COMMAND}" --build "${BUILD_DIR}" --target "${TARGET}" --config "${CONFIG}"
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "metapref_build_and_run: building ${TARGET} failed (exit ${rc})")
endif()
execute_process(COMMAND "${EXE}" ${ARGS} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "metapref_build_and_run: ${TARGET} ${ARGS} failed (exit ${rc})")
endif()
