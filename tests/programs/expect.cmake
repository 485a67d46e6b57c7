# Runs one command and checks its exit code and its stderr (ctest driver for the programs).
#   cmake -DCMD="prog;arg;..." -DEXPECT_RC=2 [-DEXPECT_REGEX=re] [-DONE_LINE=ON] [-DSETUP=prog;args]
#         [-DCLEAN=dir] [-DEXPECT_NOT_REGEX=re] [-DEXPECT_STDOUT_REGEX=re] [-DEXPECT_ABSENT=path]
#         -P expect.cmake
# SETUP (optional) runs first and must succeed (e.g. to create a run folder); CLEAN is removed
# before anything runs.  With ONE_LINE, stderr must be exactly one line.  EXPECT_NOT_REGEX must
# not match stderr; EXPECT_STDOUT_REGEX must match stdout; EXPECT_ABSENT must not exist after
# the command (e.g. a file that a refused run must not have written).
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
if(DEFINED EXPECT_NOT_REGEX AND err MATCHES "${EXPECT_NOT_REGEX}")
  message(FATAL_ERROR "stderr matches `${EXPECT_NOT_REGEX}`, which it must not:\n${err}")
endif()
if(DEFINED EXPECT_STDOUT_REGEX AND NOT out MATCHES "${EXPECT_STDOUT_REGEX}")
  message(FATAL_ERROR "stdout does not match `${EXPECT_STDOUT_REGEX}`:\n${out}")
endif()
if(DEFINED EXPECT_ABSENT AND EXISTS "${EXPECT_ABSENT}")
  message(FATAL_ERROR "`${EXPECT_ABSENT}` exists, expected the command to leave it unwritten")
endif()
if(ONE_LINE)
  string(REGEX REPLACE "\n$" "" trimmed "${err}")
  if(trimmed MATCHES "\n" OR trimmed STREQUAL "")
    message(FATAL_ERROR "expected a one-line message on stderr, got:\n${err}")
  endif()
endif()
