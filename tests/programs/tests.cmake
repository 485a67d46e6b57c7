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
#   programs.pretrain.positive_goals  --positive-rates and --train-goals: the sidecar records them and
#                                     fewshot_pbrl --fewshot-min-steps runs on the checkpoint
#   programs.fewshot_pbrl.summary     a tiny fewshot run writes summary.json with every key
#   programs.fewshot_pbrl.resume      a run stopped mid-way and rerun ends as an uninterrupted one
#   programs.fewshot_pbrl.resume_other_checkpoint  a stopped run rerun with another --pretrained
#                                     checkpoint (another pretrain seed) is refused
#   programs.pretrain.resume          pretrain stopped mid-way and rerun writes the bytes of an
#                                     uninterrupted run; other arguments are refused
#   programs.family.<env>             cheetah_velocity, panda_reach, panda_push: pretrain with tiny
#                                     sizes writes a checkpoint that fewshot_pbrl --method fewshot
#                                     loads and runs to summary.json (fixture of the checks below)
#   programs.fewshot_pbrl.bad.<env>_* their goal range and arity, a checkpoint of another family
#   programs.query_efficiency.*       --help, bad arguments, a tiny smoke run (1 vs 2 threads)
#   programs.sweep.smoke              scripts/sweep over tiny runs: tables, scores, rerun, resume
#   programs.<prog>.version           --version prints the program and the library version
#   programs.<prog>.strict.<case>     numbers that do not fit, nan, empty list items, sizes that
#                                     cannot fit in memory, unwritable outputs: exit 2 with one
#                                     line naming the flag, before any work or file (issue 13)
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
  _metapref_bad(fewshot_target "--fewshot-target" --fewshot-target 1.5)
  _metapref_bad(unknown_method "--method" --method dagger)
  _metapref_bad(unknown_teacher "--teacher" --teacher bob)
  _metapref_bad(web_teacher_sac "--teacher web: --method sac asks no queries" --teacher web --method sac)
  if(TARGET metapref_human)
    # The server's flags, checked before any work or file (these tests check the exit and message only).
    _metapref_bad(web_bad_host "--host: .*host.*evil.example" --teacher web --method pebble --host evil.example)
    _metapref_bad(web_bad_token "--token: .*token" --teacher web --method pebble --token "a b")
    _metapref_bad(web_no_token_everywhere "--host: .*loopback.*0\\.0\\.0\\.0" --teacher web
                  --method pebble --no-token --host 0.0.0.0)
    _metapref_bad(web_token_and_no_token "--no-token: .*--token" --teacher web --method pebble --no-token --token abc)
  endif()
  # The person sees the task's target on the terminal by default (the legend names it), not with
  # --hide-goal; the input is empty, so the run stops at the first comparison (exit 1).
  set(_tiny_terminal --teacher terminal --method pebble --steps 400 --warmup 50 --pre-explore 50 --first-session 100
      --queries 2 --per-session 2 --segment-length 10 --reward-hidden 16 --ensemble 2)
  foreach(_case IN ITEMS target hide_goal)
    set(_args ${_tiny_terminal})
    set(_re "# walls +G\\+ target.*Which is better")
    if(_case STREQUAL "hide_goal")
      list(APPEND _args --hide-goal)
      set(_re "# walls *\nWhich is better")
    endif()
    add_test(NAME programs.fewshot_pbrl.terminal_${_case}
      COMMAND ${CMAKE_COMMAND} "-DCMD=sh;-c;exec \"$0\" \"$@\" </dev/null;${_fs};--out;${_pw}/terminal-${_case};${_args}"
        -DEXPECT_RC=1 "-DEXPECT_REGEX=${_re}" "-DCLEAN=${_pw}/terminal-${_case}" -P ${_expect})
    list(APPEND _tests programs.fewshot_pbrl.terminal_${_case})
  endforeach()
  _metapref_bad(unknown_sampler "--sampler" --sampler best)
  _metapref_bad(zero_budget "--queries: expected >= 1, got 0" --method pebble --queries 0)
  _metapref_bad(negative_budget "--queries: expected >= 1, got -4" --method pebble --queries -4)
  _metapref_bad(goal_out_of_range "--goal: .*gx, expected a finite value in \\[-1, 1\\], got 1.5" --method pebble
                --goal 1.5,0)
  _metapref_bad(goal_arity "--goal: expected 2 numbers" --method pebble --goal 0.5,0.5,0.5)
  _metapref_bad(reacher_goal "--goal: reacher angle theta" --env reacher --method pebble --goal 7,0.5)
  _metapref_bad(reacher_radius "--goal: .*goal radius 0.2 rho" --env reacher --method pebble --goal 1,2)
  _metapref_bad(cheetah_goal "--goal: cheetah_velocity target velocity \\(m/s\\), expected a value in \\[0.25, 2.75\\], got 3"
                --env cheetah_velocity --method pebble --goal 3)
  _metapref_bad(cheetah_goal_arity "--goal: expected 1 number for cheetah_velocity, got 2" --env cheetah_velocity
                --method pebble --goal 1.5,0)
  _metapref_bad(panda_reach_goal "--goal: panda_reach gz \\(the authors' goal box\\), expected a value in \\[0.12, 1\\], got 0.05"
                --env panda_reach --method pebble --goal 0.5,0,0.05)
  _metapref_bad(panda_reach_goal_arity "--goal: expected 3 numbers for panda_reach, got 2" --env panda_reach
                --method pebble --goal 0.5,0.3)
  _metapref_bad(panda_push_goal "--goal: panda_push gx \\(the region of the authors' goals\\), expected a value in \\[0.25, 0.65\\], got 0.8"
                --env panda_push --method pebble --goal 0.8,0.1)
  _metapref_bad(panda_push_goal_arity "--goal: expected 2 numbers for panda_push, got 3" --env panda_push
                --method pebble --goal 0.35,0.3,0.1)
  _metapref_bad(pre_explore_too_long "--pre-explore: expected --warmup \\+ --pre-explore < --steps = 1000, got 500 \\+ 600"
                --method pebble --steps 1000 --warmup 500 --pre-explore 600)
  _metapref_bad(no_checkpoint "--pretrained: required by --method fewshot" --method fewshot)
  _metapref_bad(missing_checkpoint "--pretrained: no such file" --method init --pretrained ${_pw}/nowhere.ckpt)
  _metapref_bad(damaged_checkpoint "--pretrained: .*bad magic" --method fewshot
                --pretrained ${CMAKE_CURRENT_LIST_DIR}/tests.cmake)
  # A file that is no checkpoint: its first bytes escaped (an ELF program starts with 0x7f and
  # holds NULs), and no hint about --reward-hidden (no flag can fix a damaged file).
  add_test(NAME programs.fewshot_pbrl.bad.binary_checkpoint
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_fs};--out;${_pw}/bad-binary;--method;fewshot;--pretrained;${_fs}" -DEXPECT_RC=2
      "-DEXPECT_REGEX=--pretrained: .*bad magic.*got \"\\\\x7fELF\\\\x0[12]" "-DEXPECT_NOT_REGEX=--reward-hidden"
      -DONE_LINE=ON "-DCLEAN=${_pw}/bad-binary" -P ${_expect})
  list(APPEND _tests programs.fewshot_pbrl.bad.binary_checkpoint)

  foreach(_p fewshot_pbrl pretrain)
    add_test(NAME programs.${_p}.version
      COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:${_p}>;--version" -DEXPECT_RC=0
        "-DEXPECT_STDOUT_REGEX=^${_p} \\(metapref [0-9]+\\.[0-9]+\\.[0-9]+\\)" -P ${_expect})
    list(APPEND _tests programs.${_p}.version)
  endforeach()

  # Strict flags, checked before any work or file: test name, program, regex on stderr, a path
  # the refused run must not have written ("" for none), then the arguments.  The regexes name
  # the flag and the bad text only (the wording of "expected ..." may change).
  function(_metapref_refused name prog regex absent)
    set(_extra "")
    if(absent)
      set(_extra "-DEXPECT_ABSENT=${absent}")
    endif()
    add_test(NAME programs.${name}
      COMMAND ${CMAKE_COMMAND} "-DCMD=${prog};${ARGN}" -DEXPECT_RC=2 "-DEXPECT_REGEX=${regex}" -DONE_LINE=ON
        ${_extra} -P ${_expect})
    set(_tests ${_tests} programs.${name} PARENT_SCOPE)
  endfunction()
  set(_pt "$<TARGET_FILE:pretrain>")
  set(_sr "${_pw}/strict")
  foreach(_p fewshot_pbrl pretrain)
    if(_p STREQUAL "fewshot_pbrl")
      set(_o --method pebble --out ${_sr}/fs-run)
    else()
      set(_o --env point_mass --out ${_sr}/pt.ckpt)
    endif()
    _metapref_refused(${_p}.strict.seed_negative "$<TARGET_FILE:${_p}>" "^${_p}: --seed: [^\n]*-1" "" ${_o} --seed -1)
    _metapref_refused(${_p}.strict.seed_2_64 "$<TARGET_FILE:${_p}>" "^${_p}: --seed: [^\n]*18446744073709551616" ""
                      ${_o} --seed 18446744073709551616)
    _metapref_refused(${_p}.strict.seed_text "$<TARGET_FILE:${_p}>" "^${_p}: --seed: [^\n]*12abc" "" ${_o} --seed 12abc)
    _metapref_refused(${_p}.strict.empty_item "$<TARGET_FILE:${_p}>" "^${_p}: --reward-hidden: [^\n]*empty" ""
                      ${_o} --reward-hidden 16,,16)
    _metapref_refused(${_p}.strict.trailing_comma "$<TARGET_FILE:${_p}>" "^${_p}: --reward-hidden: [^\n]*empty" ""
                      ${_o} --reward-hidden 16,16,)
    _metapref_refused(${_p}.strict.huge_model "$<TARGET_FILE:${_p}>" "^${_p}: --reward-hidden: [^\n]*memory" ""
                      ${_o} --reward-hidden 65536,65536)
  endforeach()
  _metapref_refused(fewshot_pbrl.strict.reward_scale_nan ${_fs} "^fewshot_pbrl: --reward-scale: [^\n]*nan"
                    ${_sr}/fs-nan/run.json --method sac --out ${_sr}/fs-nan --reward-scale nan)
  _metapref_refused(fewshot_pbrl.strict.reward_shift_inf ${_fs} "^fewshot_pbrl: --reward-shift: [^\n]*inf"
                    ${_sr}/fs-inf/run.json --method pebble --out ${_sr}/fs-inf --reward-shift inf)
  _metapref_refused(fewshot_pbrl.strict.goal_empty_item ${_fs} "^fewshot_pbrl: --goal: [^\n]*empty"
                    ${_sr}/fs-goal/run.json --method pebble --out ${_sr}/fs-goal --goal 0.5,,0.3)
  _metapref_refused(fewshot_pbrl.strict.episode_steps_1 ${_fs} "^fewshot_pbrl: --segment-length: [^\n]*episode length 1"
                    ${_sr}/fs-ep1/run.json --method pebble --out ${_sr}/fs-ep1 --episode-steps 1)
  _metapref_refused(fewshot_pbrl.strict.segment_over_episode ${_fs}
                    "^fewshot_pbrl: --segment-length: [^\n]*episode length 400[^\n]*1000"
                    ${_sr}/fs-seg/run.json --method pebble --out ${_sr}/fs-seg --episode-steps 400 --segment-length 1000)
  _metapref_refused(fewshot_pbrl.strict.segment_1001 ${_fs}
                    "^fewshot_pbrl: --segment-length: [^\n]*episode length 1000[^\n]*1001"
                    ${_sr}/fs-seg2/run.json --method pebble --out ${_sr}/fs-seg2 --segment-length 1001)
  _metapref_refused(fewshot_pbrl.strict.segment_before_session ${_fs}
                    "^fewshot_pbrl: --segment-length: [^\n]*first session 20"
                    ${_sr}/fs-seg3/run.json --method pebble --out ${_sr}/fs-seg3 --warmup 20 --segment-length 50)
  _metapref_refused(fewshot_pbrl.strict.huge_steps ${_fs} "^fewshot_pbrl: --steps: [^\n]*memory"
                    ${_sr}/fs-steps/run.json --method pebble --out ${_sr}/fs-steps --steps 1000000000000000)
  _metapref_refused(fewshot_pbrl.strict.steps_overflow ${_fs} "^fewshot_pbrl: --steps: [^\n]*99999999999999999999"
                    "" --method pebble --out ${_sr}/fs-steps --steps 99999999999999999999)
  _metapref_refused(fewshot_pbrl.strict.unwritable_out ${_fs} "^fewshot_pbrl: --out: " ""
                    --method pebble --out /proc/self/metapref-run)
  if(TARGET metapref_human)
    _metapref_refused(fewshot_pbrl.strict.token_space ${_fs} "^fewshot_pbrl: --token: " ${_sr}/fs-token/run.json
                      --teacher web --method pebble --out ${_sr}/fs-token --token "a b")
  endif()
  _metapref_refused(pretrain.strict.inner_lr_nan ${_pt} "^pretrain: --inner-lr: [^\n]*nan" ""
                    --env point_mass --out ${_sr}/pt.ckpt --inner-lr nan)
  _metapref_refused(pretrain.strict.noise_nan ${_pt} "^pretrain: --noise: [^\n]*nan" ""
                    --env point_mass --out ${_sr}/pt.ckpt --noise nan)
  _metapref_refused(pretrain.strict.mix_empty_item ${_pt} "^pretrain: --mix: [^\n]*empty" ""
                    --env point_mass --out ${_sr}/pt.ckpt --mix 1,,0)
  _metapref_refused(pretrain.strict.mix_arity ${_pt} "^pretrain: --mix: [^\n]*3[^\n]*got 2" ""
                    --env point_mass --out ${_sr}/pt.ckpt --mix 1,0)
  _metapref_refused(pretrain.strict.huge_steps ${_pt} "^pretrain: --steps-per-task: [^\n]*memory" ""
                    --env point_mass --out ${_sr}/pt.ckpt --steps-per-task 4294967296)
  _metapref_refused(pretrain.strict.segment_over_episode ${_pt} "^pretrain: --segment-length: [^\n]*episode length 5"
                    "" --env point_mass --out ${_sr}/pt.ckpt --episode-steps 5)
  _metapref_refused(fewshot_pbrl.strict.knob_for_oracle ${_fs} "^fewshot_pbrl: --teacher-beta: [^\n]*--teacher oracle"
                    ${_sr}/fs-knob/run.json --method pebble --out ${_sr}/fs-knob --teacher-beta 2)
  _metapref_refused(fewshot_pbrl.strict.knob_range ${_fs} "^fewshot_pbrl: --teacher-mistake: [^\n]*1.5" ""
                    --method pebble --out ${_sr}/fs-knob --teacher mistake --teacher-mistake 1.5)
  _metapref_refused(fewshot_pbrl.strict.label_smoothing ${_fs} "^fewshot_pbrl: --label-smoothing: [^\n]*0.5" ""
                    --method pebble --out ${_sr}/fs-knob --label-smoothing 0.5)
  _metapref_refused(pretrain.strict.positive_rates_zero ${_pt} "^pretrain: --inner-lr: [^\n]*positive" ""
                    --env point_mass --out ${_sr}/pt.ckpt --positive-rates --inner-lr 0)
  # Unwritable output: refused at the start (the default sizes would take minutes of work).
  _metapref_refused(pretrain.strict.unwritable_out ${_pt} "^pretrain: --out: " "" --env point_mass
                    --out /proc/self/metapref.ckpt)
  set_tests_properties(programs.pretrain.strict.unwritable_out programs.fewshot_pbrl.strict.unwritable_out
                       PROPERTIES TIMEOUT 30)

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
  _metapref_pretrain_bad(train_tasks "--train-tasks: expected <= 8 \\(training tasks of cheetah_velocity\\), got 9"
                         --env cheetah_velocity --out ${_pw}/x.ckpt --train-tasks 9)
  _metapref_pretrain_bad(train_goals_arity "--train-goals: expected a multiple of 2 numbers for point_mass"
                         --env point_mass --out ${_pw}/x.ckpt --train-goals 1,0,0.5)
  _metapref_pretrain_bad(train_goals_range "--train-goals: goal .*1.5" --env point_mass --out ${_pw}/x.ckpt
                         --train-goals 1,0,1.5,0,0,1,0,-1)
  _metapref_pretrain_bad(cheetah_mix "--mix: cheetah_velocity has no scripted expert" --env cheetah_velocity
                         --out ${_pw}/x.ckpt --data behaviour --mix 1,1,0)

  # End to end with tiny sizes: the checkpoint is a fixture of the tests after it.
  set(_e2e_args "-DPRETRAIN=$<TARGET_FILE:pretrain>" "-DFEWSHOT=${_fs}" "-DWORK=${_pw}/e2e")
  set(_small_model --reward-hidden 16 --ensemble 2)
  add_test(NAME programs.pretrain.tiny COMMAND ${CMAKE_COMMAND} ${_e2e_args} -DMODE=pretrain -P ${_e2e})
  add_test(NAME programs.fewshot_pbrl.summary COMMAND ${CMAKE_COMMAND} ${_e2e_args} -DMODE=summary -P ${_e2e})
  add_test(NAME programs.fewshot_pbrl.resume COMMAND ${CMAKE_COMMAND} ${_e2e_args} -DMODE=resume -P ${_e2e})
  set_tests_properties(programs.pretrain.tiny PROPERTIES FIXTURES_SETUP metapref_tiny_ckpt)
  set_tests_properties(programs.fewshot_pbrl.summary PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt
                       FIXTURES_SETUP metapref_tiny_run)
  add_test(NAME programs.fewshot_pbrl.resume_other_checkpoint
    COMMAND ${CMAKE_COMMAND} ${_e2e_args} -DMODE=other_checkpoint -P ${_e2e})
  set_tests_properties(programs.fewshot_pbrl.resume programs.fewshot_pbrl.resume_other_checkpoint
                       PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt)
  add_test(NAME programs.pretrain.resume COMMAND ${CMAKE_COMMAND} ${_e2e_args} -DMODE=pretrain_resume -P ${_e2e})
  set_tests_properties(programs.pretrain.resume PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt)
  list(APPEND _tests programs.pretrain.tiny programs.fewshot_pbrl.summary programs.fewshot_pbrl.resume
       programs.fewshot_pbrl.resume_other_checkpoint programs.pretrain.resume)
  add_test(NAME programs.pretrain.positive_goals COMMAND ${CMAKE_COMMAND} "-DPRETRAIN=$<TARGET_FILE:pretrain>"
    "-DFEWSHOT=${_fs}" "-DWORK=${_pw}/e2e-positive" -DMODE=positive -P ${_e2e})
  list(APPEND _tests programs.pretrain.positive_goals)
  # Checks that need the checkpoint or the finished run.
  _metapref_bad(mismatched_checkpoint "--pretrained: .*other architecture: layer sizes.*--reward-hidden" --method fewshot
                --pretrained ${_pw}/e2e/tiny.ckpt)
  set_tests_properties(programs.fewshot_pbrl.bad.mismatched_checkpoint PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt)
  add_test(NAME programs.fewshot_pbrl.bad.other_run
    COMMAND ${CMAKE_COMMAND} "-DCMD=${_fs};--out;${_pw}/e2e/full;--method;fewshot;--pretrained;${_pw}/e2e/tiny.ckpt;--reward-hidden;16;--ensemble;2;--queries;12"
      -DEXPECT_RC=2 "-DEXPECT_REGEX=--out: folder .* holds a run with other arguments" -DONE_LINE=ON -P ${_expect})
  set_tests_properties(programs.fewshot_pbrl.bad.other_run PROPERTIES FIXTURES_REQUIRED "metapref_tiny_ckpt;metapref_tiny_run")
  list(APPEND _tests programs.fewshot_pbrl.bad.other_run)
  # scripts/sweep with tiny runs on the tiny checkpoint: tables, normalised score, rerun, resume.
  find_program(_python3 python3)
  if(_python3)
    add_test(NAME programs.sweep.smoke
      COMMAND bash ${CMAKE_CURRENT_LIST_DIR}/sweep_smoke.sh ${PROJECT_SOURCE_DIR}/scripts/sweep ${_fs}
        ${_pw}/e2e/tiny.ckpt ${_pw}/sweep)
    set_tests_properties(programs.sweep.smoke PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt)
    list(APPEND _tests programs.sweep.smoke)
  endif()

  # The harder families end to end, each with its own checkpoint (a fixture of the checks after it).
  foreach(_fam cheetah_velocity:1.5 panda_reach:0.55 panda_push:0.35)
    string(REPLACE ":" ";" _fam "${_fam}")
    list(GET _fam 0 _env)
    list(GET _fam 1 _g0)
    add_test(NAME programs.family.${_env}
      COMMAND ${CMAKE_COMMAND} "-DPRETRAIN=$<TARGET_FILE:pretrain>" "-DFEWSHOT=${_fs}" "-DWORK=${_pw}/family"
        -DMODE=family -DENV=${_env} -DGOAL0=${_g0} -P ${_e2e})
    set_tests_properties(programs.family.${_env} PROPERTIES FIXTURES_SETUP metapref_ckpt_${_env})
    list(APPEND _tests programs.family.${_env})
  endforeach()
  # A checkpoint of another family is refused by name, also when the input widths agree
  # (panda_reach and point_mass both have 3 + 3 = 4 + 2 = 6 inputs).  Tiny run sizes so that a
  # regression fails quickly (exit 0) rather than by the timeout.
  set(_small_model ${_small_model} --steps 60 --warmup 10 --session-every 20 --queries 2 --per-session 2
      --eval-every 60 --eval-episodes 1 --episode-steps 20 --segment-length 10 --sac-hidden 8 --batch-size 8)
  _metapref_bad(other_family "--pretrained: .*cheetah_velocity.ckpt.*other task family, expected panda_push, got cheetah_velocity"
                --env panda_push --method fewshot --pretrained ${_pw}/family/cheetah_velocity.ckpt ${_small_model})
  set_tests_properties(programs.fewshot_pbrl.bad.other_family PROPERTIES FIXTURES_REQUIRED metapref_ckpt_cheetah_velocity)
  _metapref_bad(other_family_same_width "--pretrained: .*other task family, expected point_mass, got panda_reach"
                --env point_mass --method init --pretrained ${_pw}/family/panda_reach.ckpt ${_small_model})
  set_tests_properties(programs.fewshot_pbrl.bad.other_family_same_width PROPERTIES FIXTURES_REQUIRED metapref_ckpt_panda_reach)

  # query_efficiency: --help, bad arguments (exit 2, one line naming the flag and the value) and a
  # smoke run of all three methods on the tiny checkpoint (results identical for 1 and 2 threads).
  if(EXISTS "${PROJECT_SOURCE_DIR}/examples/query_efficiency.cpp")
    set(_qe "$<TARGET_FILE:query_efficiency>")
    add_test(NAME programs.query_efficiency.help COMMAND ${_qe} --help)
    list(APPEND _tests programs.query_efficiency.help)
    function(_metapref_qe_bad name regex)
      add_test(NAME programs.query_efficiency.bad.${name}
        COMMAND ${CMAKE_COMMAND} "-DCMD=${_qe};--out;${_pw}/qe-bad-${name};${ARGN}" -DEXPECT_RC=2
          "-DEXPECT_REGEX=${regex}" -DONE_LINE=ON "-DCLEAN=${_pw}/qe-bad-${name}" -P ${_expect})
      set(_tests ${_tests} programs.query_efficiency.bad.${name} PARENT_SCOPE)
    endfunction()
    _metapref_qe_bad(unknown_flag "--bogus" --bogus 3)
    _metapref_qe_bad(unknown_env "--env.*moon_lander" --env moon_lander)
    _metapref_qe_bad(unknown_method "--methods.*dagger" --methods fewshot,dagger)
    _metapref_qe_bad(twice_method "--methods.*scratch" --methods scratch,scratch)
    _metapref_qe_bad(zero_budget "--queries.*[^0-9.]0([^0-9.]|$)" --queries 6,0)
    _metapref_qe_bad(zero_seeds "--seeds.*[^0-9.]0([^0-9.]|$)" --seeds 0)
    _metapref_qe_bad(no_checkpoint "--pretrained: required" --methods scratch,init)
    _metapref_qe_bad(missing_checkpoint "--pretrained: no such file" --pretrained ${_pw}/nowhere.ckpt)
    _metapref_qe_bad(damaged_checkpoint "--pretrained: .*bad magic" --pretrained ${CMAKE_CURRENT_LIST_DIR}/tests.cmake)
    _metapref_qe_bad(goal_arity "--goal: expected 2" --methods scratch --goal 0.5,0.5,0.5)
    _metapref_qe_bad(goal_range "--goal: .*gx.*3" --methods scratch --goal 3,0)
    _metapref_qe_bad(no_expert "--mix: cheetah_velocity has no scripted expert" --env cheetah_velocity
                     --methods scratch --mix 1,1)
    _metapref_qe_bad(pool_too_small "--pool-steps.*5" --methods scratch --pool-steps 5)
    _metapref_qe_bad(mismatched_checkpoint "--pretrained: .*other architecture: layer sizes"
                     --pretrained ${_pw}/e2e/tiny.ckpt)
    set_tests_properties(programs.query_efficiency.bad.mismatched_checkpoint PROPERTIES
                         FIXTURES_REQUIRED metapref_tiny_ckpt)
    add_test(NAME programs.query_efficiency.smoke
      COMMAND ${CMAKE_COMMAND} "-DQE=${_qe}" "-DCKPT=${_pw}/e2e/tiny.ckpt" "-DWORK=${_pw}/qe-smoke"
        -P ${CMAKE_CURRENT_LIST_DIR}/query_efficiency.cmake)
    set_tests_properties(programs.query_efficiency.smoke PROPERTIES FIXTURES_REQUIRED metapref_tiny_ckpt)
    list(APPEND _tests programs.query_efficiency.smoke)
  endif()

  set_tests_properties(${_tests} PROPERTIES LABELS programs TIMEOUT 300)
endif()
