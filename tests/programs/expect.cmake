# Runs one command and checks its exit code and its stderr (ctest driver for the programs).
#   cmake -DCMD="prog;arg;..." -DEXPECT_RC=2 [-DEXPECT_REGEX=re] [-DONE_LINE=ON] [-DSETUP=prog;args]
#         [-DCLEAN=dir] -P expect.cmake
# SETUP (optional) runs first and must succeed (e.g. to create a run folder); CLEAN is removed
# before anything runs.  With ONE_LINE, stderr must be exactly one line.
if(DEFINED CLEAN)
  file(REMOVE_RECURSE "${CLEAN}")
endif()
if(DEFINED SETUP)
  execute_process(COMMAND ${SETUP} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "setup command failed (exit ${rc}):\n${SETUP}\n${out}\n${err}")
  endif()
endif()
execute_process(COMMAND ${CMD} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message(STATUS "exit ${rc}; stderr:\n${err}")
if(NOT rc STREQUAL "${EXPECT_RC}")
  message(FATAL_ERROR "expected exit code ${EXPECT_RC}, got ${rc}:\n${CMD}\nstdout:\n${out}\nstderr:\n${err}")
endif()
if(DEFINED EXPECT_REGEX AND NOT err MATCHES "${EXPECT_REGEX}")
  message(FATAL_ERROR "stderr does not match `${EXPECT_REGEX}`:\n${err}")
endif()
if(ONE_LINE)
  string(REGEX REPLACE "\n$" "" trimmed "${err}")
  if(trimmed MATCHES "\n" OR trimmed STREQUAL "")
    message(FATAL_ERROR "expected a one-line message on stderr, got:\n${err}")
  endif()
endif()
