# Builds one compile-fail target:
#   cmake -DBUILD_DIR=... -DTARGET=... -DCONFIG=... -DKIND=ok|ko -DEXPECTED=<regex> -P build_target.cmake
# KIND=ok: the build must succeed.  KIND=ko: the build must fail and its output match EXPECTED.
cmake_minimum_required(VERSION 3.25)
if(NOT CONFIG)
  set(CONFIG Release)
endif()
execute_process(COMMAND "${CMAKE_COMMAND}" --build "${BUILD_DIR}" --target "${TARGET}" --config "${CONFIG}"
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(KIND STREQUAL "ok")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "compile_fail: ${TARGET} (the version that must compile) failed to build:\n${out}")
  endif()
  message(STATUS "compile_fail: ${TARGET} builds: ok")
elseif(KIND STREQUAL "ko")
  if(rc EQUAL 0)
    message(FATAL_ERROR "compile_fail: ${TARGET} built, but it must be rejected at compile time:\n${out}")
  endif()
  if(NOT out MATCHES "${EXPECTED}")
    message(FATAL_ERROR "compile_fail: ${TARGET} failed to build, but not with the expected diagnostic "
                        "`${EXPECTED}`:\n${out}")
  endif()
  message(STATUS "compile_fail: ${TARGET} is rejected with `${EXPECTED}`: ok")
else()
  message(FATAL_ERROR "build_target.cmake: KIND must be ok or ko, got `${KIND}`")
endif()
