# Package tests (included from tests/CMakeLists.txt, so paths are taken from this file's folder).
#
#   package.find_package     installs this build tree into a fresh prefix and configures, builds
#                            and runs tests/package/consumer against it with find_package()
#                            (registries off; the consumer asserts where the package came from),
#                            then checks that an impossible version request is rejected and that
#                            COMPONENTS human is found exactly when metapref::human was built
#                            (an unknown component never is).
#   package.readme_example   checks that README.md's code example is consumer/main.cpp verbatim.
#   package.add_subdirectory configures, builds and runs tests/package/subdir_consumer, which adds
#                            the metapref source tree with add_subdirectory() and checks that
#                            metapref's own tests are not built when it is not the top-level project.
#
# Both are labelled `package`; the sanitizer run of ./scripts/test leaves them out.
if(METAPREF_INSTALL)
  set(_metapref_pkg_common
    -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
    -DBUILD_DIR=${PROJECT_BINARY_DIR}
    -DCONFIG=$<CONFIG>
    "-DGEN=${CMAKE_GENERATOR}"
    "-DGEN_PLATFORM=${CMAKE_GENERATOR_PLATFORM}"
    "-DGEN_TOOLSET=${CMAKE_GENERATOR_TOOLSET}"
    "-DMAKE_PROGRAM=${CMAKE_MAKE_PROGRAM}"
    "-DCXX=${CMAKE_CXX_COMPILER}"
    "-DEXPECTED_VERSION=${PROJECT_VERSION}"
    "-DVERSION_SPEC=${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR}"
    "-DHUMAN=$<TARGET_EXISTS:metapref_human>")
  add_test(NAME package.find_package
    COMMAND ${CMAKE_COMMAND} ${_metapref_pkg_common} -DMODE=find_package
      -DCONSUMER=${CMAKE_CURRENT_LIST_DIR}/consumer
      -DWORK=${CMAKE_CURRENT_BINARY_DIR}/package/find_package
      -P ${CMAKE_CURRENT_LIST_DIR}/run_package_test.cmake)
  add_test(NAME package.add_subdirectory
    COMMAND ${CMAKE_COMMAND} ${_metapref_pkg_common} -DMODE=add_subdirectory
      -DCONSUMER=${CMAKE_CURRENT_LIST_DIR}/subdir_consumer
      -DWORK=${CMAKE_CURRENT_BINARY_DIR}/package/add_subdirectory
      -P ${CMAKE_CURRENT_LIST_DIR}/run_package_test.cmake)
  # COST: ctest starts these long ones first (they configure and build a consumer project).
  set_tests_properties(package.find_package package.add_subdirectory PROPERTIES
    LABELS package TIMEOUT 900)
  set_tests_properties(package.find_package PROPERTIES COST 50)
  set_tests_properties(package.add_subdirectory PROPERTIES COST 40)
endif()
# The README's code example is the find_package consumer's main.cpp, verbatim.
add_test(NAME package.readme_example
  COMMAND ${CMAKE_COMMAND} -DMODE=readme -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
    -P ${CMAKE_CURRENT_LIST_DIR}/run_package_test.cmake)
set_tests_properties(package.readme_example PROPERTIES LABELS package TIMEOUT 60)
