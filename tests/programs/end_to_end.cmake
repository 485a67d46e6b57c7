# End-to-end checks of pretrain and fewshot_pbrl with tiny sizes (ctest driver).
#   cmake -DPRETRAIN=path -DFEWSHOT=path -DWORK=dir -DMODE=pretrain|summary|resume -P end_to_end.cmake
# pretrain: writes WORK/tiny.ckpt (and its sidecar) with a few outer steps.
# summary:  runs --method fewshot to the end and checks summary.json's documented keys.
# resume:   stops a run mid-way (--stop-at-step), reruns the same command, and compares the
#           summary and metrics.csv with an uninterrupted run (wall time excepted).
# other_checkpoint: pretrain a second checkpoint (another seed, same sizes), stop a run made with
#           the first one, and rerun it with the second: refused (exit 2, names the checkpoint).
# pretrain_resume: pretrain stopped after outer step 3 of 6 (--stop-at-step) leaves only
#           FILE.resume; a rerun with another --outer-steps or --seed is refused (exit 2), the same
#           command (other --threads and --checkpoint-every) ends with the bytes of an
#           uninterrupted run's checkpoint and sidecar and removes FILE.resume and stale temporaries.
# positive: pretrain with --positive-rates and --train-goals writes WORK/positive.ckpt (the sidecar
#           records both), then fewshot_pbrl --method fewshot --fewshot-min-steps 2 loads it and runs
#           to summary.json (run.json records the adapter's stopping rule).
# family:   for -DENV=<name> (and -DGOAL0=<first goal value>): pretrain writes WORK/<name>.ckpt
#           with the family's own defaults except tiny sizes (and --episode-steps 100, checked in
#           the sidecar), then fewshot_pbrl --method fewshot loads it and runs to summary.json.
set(ckpt "${WORK}/tiny.ckpt")
set(model_flags --reward-hidden 16 --ensemble 2)
set(run_flags --env point_mass --method fewshot --pretrained "${ckpt}" ${model_flags}
    --sac-hidden 16,16 --batch-size 32 --steps 600 --warmup 100 --session-every 100 --queries 10
    --per-session 4 --eval-every 200 --eval-episodes 1 --episode-steps 100 --checkpoint-every 150 --seed 3)

function(run_ok)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "command failed (exit ${rc}):\n${ARGN}\nstdout:\n${out}\nstderr:\n${err}")
  endif()
endfunction()

function(summary_without_wall dir outvar)
  file(READ "${dir}/summary.json" j)
  string(JSON j REMOVE "${j}" wall_seconds)
  set(${outvar} "${j}" PARENT_SCOPE)
endfunction()

function(metrics_without_wall dir outvar)
  file(STRINGS "${dir}/metrics.csv" lines)
  set(res "")
  foreach(l IN LISTS lines)
    string(REGEX REPLACE ",[^,]*,[^,]*$" "" l "${l}")  # wall_seconds and its crc32
    list(APPEND res "${l}")
  endforeach()
  set(${outvar} "${res}" PARENT_SCOPE)
endfunction()

if(MODE STREQUAL "pretrain")
  file(REMOVE_RECURSE "${WORK}")
  file(MAKE_DIRECTORY "${WORK}")
  run_ok(${PRETRAIN} --env point_mass --out "${ckpt}" --seed 1 --outer-steps 3 --steps-per-task 300
         --comparisons-per-task 40 --validation-comparisons 40 ${model_flags} --support 8 --query 8
         --eval-every 2 --validation-batches 1 --threads 2)
  foreach(f "${ckpt}" "${ckpt}.json")
    if(NOT EXISTS "${f}")
      message(FATAL_ERROR "pretrain did not write ${f}")
    endif()
  endforeach()
elseif(MODE STREQUAL "positive")
  set(pckpt "${WORK}/positive.ckpt")
  file(REMOVE_RECURSE "${WORK}")
  file(MAKE_DIRECTORY "${WORK}")
  run_ok(${PRETRAIN} --env point_mass --out "${pckpt}" --seed 1 --outer-steps 3 --steps-per-task 300
         --comparisons-per-task 40 --validation-comparisons 40 ${model_flags} --support 8 --query 8
         --eval-every 2 --validation-batches 1 --positive-rates --train-goals 1,0,0,1,-0.5,0.5,0,-1)
  file(READ "${pckpt}.json" side)
  string(JSON pos GET "${side}" positive_rates)
  string(JSON ntrain GET "${side}" train_tasks)
  string(JSON g5 GET "${side}" train_goals 5)
  if(NOT pos OR NOT ntrain EQUAL 4 OR NOT g5 EQUAL 0.5)
    message(FATAL_ERROR "the sidecar does not record --positive-rates and --train-goals:\n${side}")
  endif()
  string(REPLACE "${ckpt}" "${pckpt}" pflags "${run_flags}")
  run_ok(${FEWSHOT} ${pflags} --fewshot-min-steps 2 --out "${WORK}/positive_run")
  file(READ "${WORK}/positive_run/run.json" rj)
  string(JSON ms GET "${rj}" arguments fewshot_min_steps)
  if(NOT ms EQUAL 2 OR NOT EXISTS "${WORK}/positive_run/summary.json")
    message(FATAL_ERROR "fewshot_pbrl did not run to the end with the stopping rule recorded:\n${rj}")
  endif()
elseif(MODE STREQUAL "summary")
  file(REMOVE_RECURSE "${WORK}/full")
  run_ok(${FEWSHOT} ${run_flags} --out "${WORK}/full")
  file(READ "${WORK}/full/summary.json" j)
  foreach(key env method seed goal queries_asked queries_labelled env_steps final_eval_return
              final_success_rate final_goal_distance wall_seconds random_policy_return
              random_policy_success_rate)
    string(JSON v ERROR_VARIABLE e GET "${j}" ${key})
    if(e)
      message(FATAL_ERROR "summary.json lacks `${key}`:\n${j}")
    endif()
  endforeach()
  string(JSON env GET "${j}" env)
  string(JSON method GET "${j}" method)
  string(JSON steps GET "${j}" env_steps)
  string(JSON asked GET "${j}" queries_asked)
  string(JSON gx GET "${j}" goal 0)
  if(NOT env STREQUAL "point_mass" OR NOT method STREQUAL "fewshot" OR NOT steps EQUAL 600 OR NOT asked EQUAL 10
     OR NOT gx EQUAL -0.75)
    message(FATAL_ERROR "unexpected summary:\n${j}")
  endif()
  foreach(f run.json metrics.csv sessions.csv labels.log checkpoint.bin)
    if(NOT EXISTS "${WORK}/full/${f}")
      message(FATAL_ERROR "the run folder lacks ${f}")
    endif()
  endforeach()
elseif(MODE STREQUAL "resume")
  file(REMOVE_RECURSE "${WORK}/whole" "${WORK}/killed")
  run_ok(${FEWSHOT} ${run_flags} --out "${WORK}/whole")
  run_ok(${FEWSHOT} ${run_flags} --out "${WORK}/killed" --stop-at-step 333)
  if(EXISTS "${WORK}/killed/summary.json")
    message(FATAL_ERROR "a stopped run wrote summary.json")
  endif()
  run_ok(${FEWSHOT} ${run_flags} --out "${WORK}/killed" --threads 2)
  summary_without_wall("${WORK}/whole" a)
  summary_without_wall("${WORK}/killed" b)
  string(JSON same EQUAL "${a}" "${b}")
  if(NOT same)
    message(FATAL_ERROR "resumed summary differs:\n${a}\nvs\n${b}")
  endif()
  metrics_without_wall("${WORK}/whole" ma)
  metrics_without_wall("${WORK}/killed" mb)
  if(NOT ma STREQUAL mb)
    message(FATAL_ERROR "resumed metrics.csv differs:\n${ma}\nvs\n${mb}")
  endif()
  file(READ "${WORK}/whole/labels.log" la)
  file(READ "${WORK}/killed/labels.log" lb)
  if(NOT la STREQUAL lb)
    message(FATAL_ERROR "resumed labels.log differs")
  endif()
  file(READ "${WORK}/whole/sessions.csv" sa)
  file(READ "${WORK}/killed/sessions.csv" sb)
  if(NOT sa STREQUAL sb)
    message(FATAL_ERROR "resumed sessions.csv differs:\n${sa}\nvs\n${sb}")
  endif()
elseif(MODE STREQUAL "other_checkpoint")
  set(ckpt2 "${WORK}/tiny-seed2.ckpt")
  file(REMOVE_RECURSE "${WORK}/other")
  file(REMOVE "${ckpt2}" "${ckpt2}.json")
  run_ok(${PRETRAIN} --env point_mass --out "${ckpt2}" --seed 2 --outer-steps 1 --steps-per-task 300
         --comparisons-per-task 40 --validation-comparisons 40 ${model_flags} --support 8 --query 8
         --eval-every 1 --validation-batches 1 --threads 2)
  run_ok(${FEWSHOT} ${run_flags} --out "${WORK}/other" --stop-at-step 250)
  string(REPLACE "${ckpt}" "${ckpt2}" flags2 "${run_flags}")
  execute_process(COMMAND ${FEWSHOT} ${flags2} --out "${WORK}/other" RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 2 OR NOT err MATCHES "another --pretrained checkpoint: SHA-256")
    message(FATAL_ERROR "a resume with another --pretrained was not refused (exit ${rc}):\n${err}")
  endif()
  run_ok(${FEWSHOT} ${run_flags} --out "${WORK}/other")  # the same checkpoint still resumes
elseif(MODE STREQUAL "pretrain_resume")
  set(d "${WORK}/pretrain_resume")
  file(REMOVE_RECURSE "${d}")
  file(MAKE_DIRECTORY "${d}")
  set(common --env point_mass --steps-per-task 300 --comparisons-per-task 40 --validation-comparisons 40
      ${model_flags} --support 8 --query 8 --eval-every 2 --validation-batches 1)
  run_ok(${PRETRAIN} ${common} --seed 5 --outer-steps 6 --out "${d}/whole.ckpt" --threads 2)
  run_ok(${PRETRAIN} ${common} --seed 5 --outer-steps 6 --out "${d}/killed.ckpt" --threads 2 --checkpoint-every 2
         --stop-at-step 3)
  if(EXISTS "${d}/killed.ckpt" OR NOT EXISTS "${d}/killed.ckpt.resume")
    message(FATAL_ERROR "a pretrain stopped at outer step 3 should leave only killed.ckpt.resume")
  endif()
  foreach(other "--seed;6;--outer-steps;6" "--seed;5;--outer-steps;7")
    execute_process(COMMAND ${PRETRAIN} ${common} ${other} --out "${d}/killed.ckpt" RESULT_VARIABLE rc
                    ERROR_VARIABLE err)
    if(NOT rc EQUAL 2 OR NOT err MATCHES "other arguments")
      message(FATAL_ERROR "a resume with other arguments (${other}) was not refused (exit ${rc}):\n${err}")
    endif()
  endforeach()
  file(WRITE "${d}/.killed.ckpt.resume.tmp.Xy12Ab" "half a resume point")  # a kill mid-write
  execute_process(COMMAND ${PRETRAIN} ${common} --seed 5 --outer-steps 6 --out "${d}/killed.ckpt" --threads 1
                  --checkpoint-every 1 RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 0 OR NOT err MATCHES "resuming at outer step 3")
    message(FATAL_ERROR "the rerun did not resume (exit ${rc}):\n${err}")
  endif()
  foreach(f ckpt ckpt.json)
    file(SHA256 "${d}/whole.${f}" ha)
    file(SHA256 "${d}/killed.${f}" hb)
    if(NOT ha STREQUAL hb)
      message(FATAL_ERROR "the resumed pretrain's .${f} differs from the uninterrupted one's")
    endif()
  endforeach()
  if(EXISTS "${d}/killed.ckpt.resume" OR EXISTS "${d}/.killed.ckpt.resume.tmp.Xy12Ab")
    message(FATAL_ERROR "killed.ckpt.resume or a stale temporary is left after the run")
  endif()
elseif(MODE STREQUAL "family")
  set(fckpt "${WORK}/${ENV}.ckpt")
  set(frun "${WORK}/${ENV}-run")
  file(REMOVE_RECURSE "${frun}")
  file(REMOVE "${fckpt}" "${fckpt}.json")
  file(MAKE_DIRECTORY "${WORK}")
  run_ok(${PRETRAIN} --env ${ENV} --out "${fckpt}" --seed 1 --outer-steps 2 --train-tasks 4 --steps-per-task 300
         --sac-warmup 100 --sac-hidden 16,16 --sac-batch-size 32 --episode-steps 100 --comparisons-per-task 40
         --validation-comparisons 40 ${model_flags} --support 8 --query 8 --eval-every 1 --validation-batches 1
         --threads 2)
  file(READ "${fckpt}.json" side)
  string(JSON senv GET "${side}" env)
  string(JSON sep GET "${side}" episode_steps)
  string(JSON sseg GET "${side}" segment_length)
  string(JSON strain GET "${side}" train_tasks)
  if(NOT senv STREQUAL "${ENV}" OR NOT sep EQUAL 100 OR NOT sseg EQUAL 25 OR NOT strain EQUAL 4)
    message(FATAL_ERROR "unexpected pretrain sidecar (segments of 25 steps are the family default):\n${side}")
  endif()
  run_ok(${FEWSHOT} --env ${ENV} --method fewshot --pretrained "${fckpt}" ${model_flags} --sac-hidden 16,16
         --batch-size 32 --steps 2000 --warmup 500 --session-every 500 --queries 6 --per-session 2 --eval-every 1000
         --eval-episodes 1 --episode-steps 100 --checkpoint-every 0 --seed 3 --out "${frun}")
  file(READ "${frun}/summary.json" j)
  foreach(key env method seed goal queries_asked queries_labelled env_steps final_eval_return
              final_success_rate final_goal_distance wall_seconds)
    string(JSON v ERROR_VARIABLE e GET "${j}" ${key})
    if(e)
      message(FATAL_ERROR "summary.json lacks `${key}`:\n${j}")
    endif()
  endforeach()
  string(JSON env GET "${j}" env)
  string(JSON method GET "${j}" method)
  string(JSON steps GET "${j}" env_steps)
  string(JSON asked GET "${j}" queries_asked)
  string(JSON g0 GET "${j}" goal 0)
  string(JSON ret GET "${j}" final_eval_return)
  if(NOT env STREQUAL "${ENV}" OR NOT method STREQUAL "fewshot" OR NOT steps EQUAL 2000 OR NOT asked EQUAL 6
     OR NOT g0 EQUAL ${GOAL0} OR NOT ret LESS 0)
    message(FATAL_ERROR "unexpected summary:\n${j}")
  endif()
  file(READ "${frun}/run.json" rj)
  string(JSON rseg GET "${rj}" arguments segment_length)
  if(NOT rseg EQUAL 25)
    message(FATAL_ERROR "fewshot_pbrl did not take the family's segment length 25:\n${rj}")
  endif()
else()
  message(FATAL_ERROR "unknown MODE `${MODE}`")
endif()
