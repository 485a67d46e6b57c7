# ctest registrations for the example programs pretrain and fewshot_pbrl (included from
# tests/CMakeLists.txt; skipped when the examples are not built, e.g. in the sanitizer build).
# tests/ is added before examples/, so the targets do not exist yet here: the guard reads the
# option, and the programs are named by generator expressions (resolved at generation).
#
#   programs.<prog>.help              --help exits 0
#   programs.fewshot_pbrl.bad.<case>  a bad argument stops it with exit code 2 and a one-line
#                                     message naming the argument
#   programs.pretrain.bad.<case>      the same for pretrain
#   programs.pretrain.tiny            a few outer steps write a checkpoint (fixture)
#   programs.fewshot_pbrl.summary     a tiny fewshot run writes summary.json with every key
#   programs.fewshot_pbrl.resume      a run stopped mid-way and rerun ends as an uninterrupted one
# All are labelled `programs`.
if(METAPREF_BUILD_EXAMPLES AND EXISTS "${PROJECT_SOURCE_DIR}/examples/fewshot_pbrl.cpp"
   AND EXISTS "${PROJECT_SOURCE_DIR}/examples/pretrain.cpp")
  set(_pw "${CMAKE_CURRENT_BINARY_DIR}/programs")
  set(_expect "${CMAKE_CURRENT_LIST_DIR}/expect.cmake")
  set(_e2e "${CMAKE_CURRENT_LIST_DIR}/end_to_end.cmake")
  set(_fs "$<TARGET_FILE:fewshot_pbrl>")
  set(_tests "")

  add_test(NAME programs.fewshot_pbrl.help COMMAND ${_fs} --help)
  add_test(NAME programs.pretrain.help COMMAND $<TARGET_FILE:pretrain> --help)
  list(APPEND _tests programs.fewshot_pbrl.help programs.pretrain.help)

  # name, regex on stderr, then the arguments after `fewshot_pbrl --out <folder>`.
  function(_metapref_bad name regex)
    add_test(NAME programs.fewshot_pbrl.bad.${name}
      COMMAND ${CMAKE_COMMAND} "-DCMD=${_fs};--out;${_pw}/bad-${name};${ARGN}" -DEXPECT_RC=2
        "-DEXPECT_REGEX=${regex}" -DONE_LINE=ON "-DCLEAN=${_pw}/bad-${name}" -P ${_expect})
    set(_tests ${_tests} programs.fewshot_pbrl.bad.${name} PARENT_SCOPE)
  endfunction()
  _metapref_bad(unknown_flag "--bogus" --bogus 3)
  _metapref_bad(unknown_env "--env" --env moon_lander)
  _metapref_bad(unknown_method "--method" --method dagger)
  _metapref_bad(unknown_teacher "--teacher" --teacher bob)
  _metapref_bad(web_teacher_sac "--teacher web: --method sac asks no queries" --teacher web --method sac)
  _metapref_bad(unknown_sampler "--sampler" --sampler best)
  _metapref_bad(zero_budget "--queries: expected >= 1, got 0" --method pebble --queries 0)
  _metapref_bad(negative_budget "--queries: expected >= 1, got -4" --method pebble --queries -4)
  _metapref_bad(goal_out_of_range "--goal: .*gx, expected a finite value in \\[-1, 1\\], got 1.5" --method pebble
                --goal 1.5,0)
  _metapref_bad(goal_arity "--goal: expected 2 numbers" --method pebble --goal 0.5,0.5,0.5)
  _metapref_bad(reacher_goal "--goal: reacher angle theta" --env reacher --method pebble --goal 7,0.5)
  _metapref_bad(reacher_radius "--goal: .*goal radius 0.2 rho" --env reacher --method pebble --goal 1,2)
  _metapref_bad(no_checkpoint "--pretrained: required by --method fewshot" --method fewshot)
  _metapref_bad(missing_checkpoint "--pretrained: no such file" --method init --pretrained ${_pw}/nowhere.ckpt)
  _metapref_bad(damaged_checkpoint "--pretrained: .*bad magic" --method fewshot
                --pretrained ${CMAKE_CURRENT_LIST_DIR}/tests.cmake)

  # pretrain's bad arguments: name, regex on stderr, then its arguments.
  function(_metapref_pretrain_bad name regex)
    add_test(NAME programs.pretrain.bad.${name}
      COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:pretrain>;${ARGN}" -DEXPECT_RC=2 "-DEXPECT_REGEX=${regex}"
        -DONE_LINE=ON -P ${_expect})
    set(_tests ${_tests} programs.pretrain.bad.${name} PARENT_SCOPE)
  endfunction()
  _metapref_pretrain_bad(unknown_env "--env" --env moon_lander --out ${_pw}/x.ckpt)
  _metapref_pretrain_bad(tasks_per_batch "--tasks-per-batch: expected <= 16" --env point_mass --out ${_pw}/x.ckpt
                         --tasks-per-batch 17)
  _metapref_pretrain_bad(out_is_folder "--out: expected a file name" --env point_mass --out ${CMAKE_CURRENT_LIST_DIR})

  # End to end with tiny sizes: the checkpoint is a fixture of the tests after it.
  set(_e2e_args "-DPRETRAIN=$<TARGET_FILE:pretrain>" "-DFEWSHOT=${_fs}" "-DWORK=${_pw}/e2e")
  add_test(NAME programs.pretrain.tiny COMMAND ${CMAKE_COMMAND} ${_e2e_args} -DMODE=pretrain -P ${_e2e})
  add_test(NAME programs.fewshot_pbrl.summary COMMAND ${CMAKE_COMMAND} ${_e2e_args} -DMODE=summary -P ${_e2e})
  add_test(NAME programs.fewshot_pbrl.resume COMMAND ${CMAKE_COMMAND} ${_e2e_args} -DMODE=resume -P ${_e2e})
  set_tests_properties(programs.pretrain.tiny PROPERTIES FIXTURES_SETUP metapref_tiny_ckpt)
  set_tests_properties(programs.fewshot_pbrl.summary PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt
                       FIXTURES_SETUP metapref_tiny_run)
  set_tests_properties(programs.fewshot_pbrl.resume PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt)
  list(APPEND _tests programs.pretrain.tiny programs.fewshot_pbrl.summary programs.fewshot_pbrl.resume)
  # Checks that need the checkpoint or the finished run.
  _metapref_bad(mismatched_checkpoint "--pretrained: .*other architecture: layer sizes" --method fewshot
                --pretrained ${_pw}/e2e/tiny.ckpt)
  set_tests_properties(programs.fewshot_pbrl.bad.mismatched_checkpoint PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt)
  add_test(NAME programs.fewshot_pbrl.bad.other_run
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_fs};--out;${_pw}/e2e/full;--method;fewshot;--pretrained;${_pw}/e2e/tiny.ckpt;--reward-hidden;16;--ensemble;2;--queries;12"
      -DEXPECT_RC=2 "-DEXPECT_REGEX=--out: folder .* holds a run with other arguments" -DONE_LINE=ON -P ${_expect})
  set_tests_properties(programs.fewshot_pbrl.bad.other_run PROPERTIES FIXTURES_REQUIRED "metapref_tiny_ckpt;metapref_tiny_run")
  list(APPEND _tests programs.fewshot_pbrl.bad.other_run)

  set_tests_properties(${_tests} PROPERTIES LABELS programs TIMEOUT 300)
endif()
