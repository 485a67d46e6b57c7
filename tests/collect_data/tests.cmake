# ctests for examples/collect_data (included from tests/CMakeLists.txt; skipped when the
# examples are not built).  Label `programs`.
#   programs.collect_data.help           --help exits 0
#   programs.collect_data.bad.<case>     bad arguments exit 2 with a one-line message
#   programs.collect_data.small          a small collection writes its files
#   programs.collect_data.cheetah_sac    a small SAC-replay collection for the cheetah
if(METAPREF_BUILD_EXAMPLES AND EXISTS "${PROJECT_SOURCE_DIR}/examples/collect_data.cpp")
  set(_cd "$<TARGET_FILE:collect_data>")
  set(_cdw "${CMAKE_CURRENT_BINARY_DIR}/collect_data")
  set(_cdexpect "${CMAKE_CURRENT_LIST_DIR}/../programs/expect.cmake")
  add_test(NAME programs.collect_data.help COMMAND ${_cd} --help)
  set(_cdtests programs.collect_data.help)
  function(_metapref_collect_bad name regex)
    add_test(NAME programs.collect_data.bad.${name}
      COMMAND ${CMAKE_COMMAND} "-DCMD=${_cd};${ARGN}" -DEXPECT_RC=2 "-DEXPECT_REGEX=${regex}" -DONE_LINE=ON
        -P ${_cdexpect})
    set(_cdtests ${_cdtests} programs.collect_data.bad.${name} PARENT_SCOPE)
  endfunction()
  _metapref_collect_bad(unknown_env "env" --env moon_lander --out ${_cdw}/bad)
  _metapref_collect_bad(missing_out "out" --env point_mass)
  _metapref_collect_bad(zero_steps "steps" --env point_mass --out ${_cdw}/bad --steps-per-task 0)
  _metapref_collect_bad(unknown_flag "bogus" --env point_mass --out ${_cdw}/bad --bogus)
  add_test(NAME programs.collect_data.small
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_cd};--env;reacher;--out;${_cdw}/small;--steps-per-task;600;--comparisons-per-task;20"
      -DEXPECT_RC=0 "-DCLEAN=${_cdw}/small" -P ${_cdexpect})
  list(APPEND _cdtests programs.collect_data.small)
  # The cheetah's default data is SAC replay (tiny agents here); it has no scripted expert.
  add_test(NAME programs.collect_data.cheetah_sac
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_cd};--env;cheetah_velocity;--out;${_cdw}/cheetah;--steps-per-task;300;--comparisons-per-task;10;--sac-warmup;100;--sac-hidden;16;--sac-batch-size;16;--episode-steps;100;--threads;2"
      -DEXPECT_RC=0 "-DCLEAN=${_cdw}/cheetah" -P ${_cdexpect})
  list(APPEND _cdtests programs.collect_data.cheetah_sac)
  _metapref_collect_bad(cheetah_mix "--mix: cheetah_velocity has no scripted expert" --env cheetah_velocity
                        --out ${_cdw}/bad --data behaviour --mix 1,1,0)
  set_tests_properties(${_cdtests} PROPERTIES LABELS programs TIMEOUT 120)
endif()
