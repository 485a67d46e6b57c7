# Tests of the human teachers that need the optional metapref_human target (cpp-httplib and
# nlohmann-json): the browser teacher's handlers over a real socket, the browser end to end in
# headless Chromium (playwright-core from npm, installed into the build tree), and the terminal
# teacher driven through tmux.  Included by tests/CMakeLists.txt.
if(TARGET metapref_human)
  add_executable(test_human_web "${CMAKE_CURRENT_LIST_DIR}/test_web.cpp")
  target_link_libraries(test_human_web PRIVATE metapref_human metapref_dev metapref_catch_main)
  catch_discover_tests(test_human_web TEST_PREFIX "test_human_web." PROPERTIES LABELS "unit;human" TIMEOUT 120)
endif()
if(TARGET metapref_human)
  # A small real run of Algorithm 1 with a person as the teacher (web or terminal).
  # Release build only (label release_only): a real browser and a real terminal take seconds
  # and gain nothing from the sanitizers, which cover the same code in test_human_web.  So the
  # sanitizer build leaves the program out of `all` (it cost 110-130 s of instrumented compile
  # time there) and compiles its source as a clang -Werror check at -O0 instead, like the
  # *_release tests (tests/CMakeLists.txt); its tests build it first (fixture) when asked for.
  if(METAPREF_SANITIZE)
    add_executable(human_label_session EXCLUDE_FROM_ALL "${CMAKE_CURRENT_LIST_DIR}/label_session.cpp")
    add_library(human_label_session_clang_check OBJECT "${CMAKE_CURRENT_LIST_DIR}/label_session.cpp")
    target_link_libraries(human_label_session_clang_check PRIVATE metapref_human metapref_dev metapref_test_compile_check)
    set_target_properties(human_label_session_clang_check PROPERTIES METAPREF_KEEP_AVX512_KERNELS ON)
    add_test(NAME human.build_label_session
      COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --config $<CONFIG> --target human_label_session)
    set_tests_properties(human.build_label_session PROPERTIES LABELS "human;release_only"
      FIXTURES_SETUP human_label_session_exe RESOURCE_LOCK metapref_build_tree TIMEOUT 1800)
  else()
    add_executable(human_label_session "${CMAKE_CURRENT_LIST_DIR}/label_session.cpp")
  endif()
  target_link_libraries(human_label_session PRIVATE metapref_human metapref_dev)
  find_program(METAPREF_NODE_EXECUTABLE node)
  find_program(METAPREF_NPM_EXECUTABLE npm)
  if(METAPREF_NODE_EXECUTABLE AND METAPREF_NPM_EXECUTABLE AND EXISTS /usr/bin/chromium)
    add_test(NAME human.browser_e2e
      COMMAND bash "${CMAKE_CURRENT_LIST_DIR}/browser_e2e.sh" $<TARGET_FILE:human_label_session>
              "${CMAKE_CURRENT_BINARY_DIR}/human_e2e")
    set_tests_properties(human.browser_e2e PROPERTIES LABELS "human;release_only" TIMEOUT 600)
    if(METAPREF_SANITIZE)
      set_tests_properties(human.browser_e2e PROPERTIES FIXTURES_REQUIRED human_label_session_exe)
    endif()
  endif()
  find_program(METAPREF_TMUX_EXECUTABLE tmux)
  if(METAPREF_TMUX_EXECUTABLE)
    add_test(NAME human.terminal_tmux
      COMMAND bash "${CMAKE_CURRENT_LIST_DIR}/terminal_tmux.sh" $<TARGET_FILE:human_label_session>
              "${CMAKE_CURRENT_BINARY_DIR}/human_tmux")
    set_tests_properties(human.terminal_tmux PROPERTIES LABELS "human;release_only" TIMEOUT 300)
    if(METAPREF_SANITIZE)
      set_tests_properties(human.terminal_tmux PROPERTIES FIXTURES_REQUIRED human_label_session_exe)
    endif()
  endif()
endif()
