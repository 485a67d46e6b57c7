# Every examples/<name>.cpp becomes the program <name>.  The examples use CLI11 for their flags
# (Debian: libcli11-dev) and nlohmann-json for JSON output (nlohmann-json3-dev).
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 CONFIG REQUIRED)
# Programs only (the library never forces flags on users): with METAPREF_NATIVE_PROGRAMS they are
# compiled for this CPU, which makes Eigen's products use AVX2/AVX-512 (several times faster than
# the SSE2 baseline).  GCC 12 reports -Wmaybe-uninitialized and -Warray-bounds false positives
# inside its own avx512fintrin.h on Eigen's fixed-size vectors under -march=native; they are not
# in our code.
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-march=native" METAPREF_HAVE_MARCH_NATIVE)
set(_native_flags "")
if(METAPREF_NATIVE_PROGRAMS AND METAPREF_HAVE_MARCH_NATIVE)
  set(_native_flags -march=native $<$<CONFIG:Release>:-O3>
    $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized -Wno-array-bounds>)
endif()
file(GLOB _example_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
foreach(src IN LISTS _example_sources)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_link_libraries(${name} PRIVATE metapref::metapref metapref_dev CLI11::CLI11 nlohmann_json::nlohmann_json)
  target_compile_options(${name} PRIVATE ${_native_flags})
  if(TARGET metapref_human)
    target_link_libraries(${name} PRIVATE metapref_human)
  endif()
endforeach()
