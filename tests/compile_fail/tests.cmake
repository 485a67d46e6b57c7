# Compile-fail tests (Eigen's failtest pattern), included from tests/CMakeLists.txt.
#
# Each source is compiled twice, as <name>_ok and as <name>_ko (with METAPREF_SHOULD_FAIL_TO_BUILD
# defined).  Both executables are EXCLUDE_FROM_ALL and built by their ctest through
# `cmake --build <build> --target ...`.  compile_fail.<name>_ok must build: it proves the source is
# otherwise correct.  compile_fail.<name>_ko must fail to build, and fail for the intended reason:
# the driver script checks that the compiler output matches the expected diagnostic (a plain
# WILL_FAIL would also pass on a typo or an unrelated error).
set(METAPREF_COMPILE_FAIL_DIR "${CMAKE_CURRENT_LIST_DIR}")
function(metapref_add_compile_fail_test name src expected_regex)
  foreach(kind ok ko)
    add_executable(${name}_${kind} "${METAPREF_COMPILE_FAIL_DIR}/${src}")
    target_link_libraries(${name}_${kind} PRIVATE metapref::metapref metapref_dev)
    set_target_properties(${name}_${kind} PROPERTIES EXCLUDE_FROM_ALL TRUE EXCLUDE_FROM_DEFAULT_BUILD TRUE)
    add_test(NAME compile_fail.${name}_${kind}
      COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DTARGET=${name}_${kind} -DCONFIG=$<CONFIG>
        -DKIND=${kind} "-DEXPECTED=${expected_regex}"
        -P ${METAPREF_COMPILE_FAIL_DIR}/build_target.cmake)
    # Builds in one tree run one at a time, so that they never race on the build system's files.
    set_tests_properties(compile_fail.${name}_${kind} PROPERTIES
      LABELS compile_fail TIMEOUT 600 RESOURCE_LOCK metapref_build_tree)
  endforeach()
  target_compile_definitions(${name}_ko PRIVATE METAPREF_SHOULD_FAIL_TO_BUILD)
endfunction()

metapref_add_compile_fail_test(likelihood_without_curvature likelihood_without_curvature.cpp
  "must model metapref::PreferenceLikelihood")
metapref_add_compile_fail_test(network_concept network_concept.cpp
  "must model metapref::nn::Network")
metapref_add_compile_fail_test(paper_needs_default_network paper_needs_default_network.cpp
  "constraints not satisfied")
