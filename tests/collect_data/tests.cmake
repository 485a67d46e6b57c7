# ctests for examples/collect_data (included from tests/CMakeLists.txt; skipped when the
# examples are not built).  Label `programs`.
#   programs.collect_data.help           --help exits 0
#   programs.collect_data.bad.<case>     bad arguments exit 2 with a one-line message
#   programs.collect_data.small          a small collection writes its files
#   programs.collect_data.cheetah_sac    a small SAC-replay collection for the cheetah
#   programs.collect_data.npy            a collection with the NumPy export (--npy)
#   programs.collect_data.numpy_load     numpy.load reads it (if a python3 with NumPy is found)
#   programs.pretrain.data_folder        pretrain --data DIR trains on collect_data's folder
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
  # Strict flags and outputs, checked before any work or file (issue 13).
  _metapref_collect_bad(seed_negative "^collect_data: --seed: [^\n]*-1" --env point_mass --out ${_cdw}/bad --seed -1)
  _metapref_collect_bad(mix_empty_item "^collect_data: --mix: [^\n]*empty" --env point_mass --out ${_cdw}/bad
                        --mix 1,,0)
  _metapref_collect_bad(noise_nan "^collect_data: --noise: [^\n]*nan" --env point_mass --out ${_cdw}/bad --noise nan)
  _metapref_collect_bad(segment_over_episode "^collect_data: --segment-length: [^\n]*episode length 5" --env point_mass
                        --out ${_cdw}/bad --episode-steps 5)
  _metapref_collect_bad(huge_steps "^collect_data: --steps-per-task: [^\n]*memory" --env point_mass --out ${_cdw}/bad
                        --steps-per-task 4294967296)
  _metapref_collect_bad(knob_for_scripted "^collect_data: --teacher-skip: [^\n]*--teacher scripted" --env point_mass
                        --out ${_cdw}/bad --teacher-skip 0.2)
  _metapref_collect_bad(unwritable_out "^collect_data: --out: " --env point_mass --out /proc/self/metapref-data)
  add_test(NAME programs.collect_data.version
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_cd};--version" -DEXPECT_RC=0
      "-DEXPECT_STDOUT_REGEX=^collect_data \\(metapref [0-9]+\\.[0-9]+\\.[0-9]+\\)" -P ${_cdexpect})
  list(APPEND _cdtests programs.collect_data.version)
  # A small collection: its files, and a progress line per task on stderr.
  add_test(NAME programs.collect_data.small
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_cd};--env;reacher;--out;${_cdw}/small;--steps-per-task;600;--comparisons-per-task;20"
      -DEXPECT_RC=0 "-DEXPECT_REGEX=collect_data: data 1/[0-9]+: task [^\n]*episodes" "-DCLEAN=${_cdw}/small"
      -P ${_cdexpect})
  list(APPEND _cdtests programs.collect_data.small)
  # The cheetah's default data is SAC replay (tiny agents here); it has no scripted expert.
  add_test(NAME programs.collect_data.cheetah_sac
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_cd};--env;cheetah_velocity;--out;${_cdw}/cheetah;--steps-per-task;300;--comparisons-per-task;10;--sac-warmup;100;--sac-hidden;16;--sac-batch-size;16;--episode-steps;100;--threads;2"
      -DEXPECT_RC=0 "-DCLEAN=${_cdw}/cheetah" -P ${_cdexpect})
  list(APPEND _cdtests programs.collect_data.cheetah_sac)
  _metapref_collect_bad(cheetah_mix "--mix: cheetah_velocity has no scripted expert" --env cheetah_velocity
                        --out ${_cdw}/bad --data behaviour --mix 1,1,0)
  # Interoperability: a point-mass collection with the NumPy export (a fixture of the checks
  # below); numpy.load reads it when a python3 with NumPy is found (Debian: python3-numpy);
  # pretrain --data trains on the folder.
  set(_cdnp "${_cdw}/npy_point_mass")
  add_test(NAME programs.collect_data.npy
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_cd};--env;point_mass;--out;${_cdnp};--steps-per-task;300;--comparisons-per-task;40;--npy;--teacher;noisy"
      -DEXPECT_RC=0 "-DEXPECT_STDOUT_REGEX=npy: 11 NumPy arrays" "-DCLEAN=${_cdnp}" -P ${_cdexpect})
  set_tests_properties(programs.collect_data.npy PROPERTIES FIXTURES_SETUP metapref_collected)
  list(APPEND _cdtests programs.collect_data.npy)
  set(_numpy_python "")
  foreach(_py /usr/bin/python3 python3)
    if(NOT _numpy_python)
      execute_process(COMMAND ${_py} -c "import numpy" RESULT_VARIABLE _rc OUTPUT_QUIET ERROR_QUIET)
      if(_rc EQUAL 0)
        set(_numpy_python ${_py})
      endif()
    endif()
  endforeach()
  if(_numpy_python)
    add_test(NAME programs.collect_data.numpy_load
      COMMAND ${_numpy_python} "${CMAKE_CURRENT_LIST_DIR}/check_npy.py" "${_cdnp}")
    set_tests_properties(programs.collect_data.numpy_load PROPERTIES FIXTURES_REQUIRED metapref_collected
                         PASS_REGULAR_EXPRESSION "numpy.load: [0-9]+ transitions, [0-9]+ comparisons of 10 steps: ok")
    list(APPEND _cdtests programs.collect_data.numpy_load)
  else()
    message(STATUS "metapref: no python3 with NumPy; programs.collect_data.numpy_load not registered")
  endif()
  if(EXISTS "${PROJECT_SOURCE_DIR}/examples/pretrain.cpp")
    set(_pt "$<TARGET_FILE:pretrain>")
    add_test(NAME programs.pretrain.data_folder
      COMMAND ${CMAKE_COMMAND} "-DCMD=${_pt};--env;point_mass;--data;${_cdnp};--out;${_cdw}/from_folder.ckpt;--outer-steps;3;--reward-hidden;16;--ensemble;2;--support;8;--query;8;--eval-every;2;--validation-batches;1;--positive-rates;--label-smoothing;0.1"
        -DEXPECT_RC=0 "-DEXPECT_REGEX=data and comparisons from [^\n]*npy_point_mass \\(segments of 10 steps\\)"
        "-DEXPECT_STDOUT_REGEX=pretrain: wrote [^\n]*from_folder.ckpt" -P ${_cdexpect})
    add_test(NAME programs.pretrain.bad.data_folder_flags
      COMMAND ${CMAKE_COMMAND} "-DCMD=${_pt};--env;point_mass;--data;${_cdnp};--out;${_cdw}/x.ckpt;--steps-per-task;100"
        -DEXPECT_RC=2 "-DEXPECT_REGEX=^pretrain: --steps-per-task: not used with --data" -DONE_LINE=ON -P ${_cdexpect})
    add_test(NAME programs.pretrain.bad.data_folder_env
      COMMAND ${CMAKE_COMMAND} "-DCMD=${_pt};--env;reacher;--data;${_cdnp};--out;${_cdw}/x.ckpt"
        -DEXPECT_RC=2 "-DEXPECT_REGEX=^pretrain: --data: [^\n]*holds data of point_mass, expected data of --env reacher"
        -DONE_LINE=ON -P ${_cdexpect})
    add_test(NAME programs.pretrain.bad.data_not_folder
      COMMAND ${CMAKE_COMMAND} "-DCMD=${_pt};--env;point_mass;--data;${_cdw}/nowhere;--out;${_cdw}/x.ckpt"
        -DEXPECT_RC=2 "-DEXPECT_REGEX=^pretrain: --data: [^\n]*nowhere" -DONE_LINE=ON -P ${_cdexpect})
    set_tests_properties(programs.pretrain.data_folder PROPERTIES FIXTURES_SETUP metapref_folder_ckpt)
    # fewshot_pbrl adapts with that checkpoint's positive (log) rates, with label smoothing.
    if(EXISTS "${PROJECT_SOURCE_DIR}/examples/fewshot_pbrl.cpp")
      add_test(NAME programs.fewshot_pbrl.positive_rates
        COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:fewshot_pbrl>;--method;fewshot;--pretrained;${_cdw}/from_folder.ckpt;--out;${_cdw}/positive_run;--reward-hidden;16;--ensemble;2;--label-smoothing;0.1;--steps;120;--warmup;20;--session-every;40;--queries;4;--per-session;2;--eval-every;120;--eval-episodes;1;--episode-steps;40;--sac-hidden;8;--batch-size;8;--teacher;noisy;--teacher-beta;5"
          -DEXPECT_RC=0 "-DEXPECT_STDOUT_REGEX=fewshot on point_mass [^\n]*queries 4" "-DCLEAN=${_cdw}/positive_run"
          -P ${_cdexpect})
      set_tests_properties(programs.fewshot_pbrl.positive_rates PROPERTIES FIXTURES_REQUIRED metapref_folder_ckpt)
      list(APPEND _cdtests programs.fewshot_pbrl.positive_rates)
    endif()
    set_tests_properties(programs.pretrain.data_folder programs.pretrain.bad.data_folder_flags
                         programs.pretrain.bad.data_folder_env PROPERTIES FIXTURES_REQUIRED metapref_collected)
    list(APPEND _cdtests programs.pretrain.data_folder programs.pretrain.bad.data_folder_flags
         programs.pretrain.bad.data_folder_env programs.pretrain.bad.data_not_folder)
  endif()
  set_tests_properties(${_cdtests} PROPERTIES LABELS programs TIMEOUT 120)
endif()
