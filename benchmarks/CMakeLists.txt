# Google Benchmark programs: every benchmarks/bm_<module>.cpp becomes bm_<module>.
# Build them in Release; ./benchmarks/compare_torch does it for you.
find_package(benchmark 1.5 REQUIRED)
if(NOT CMAKE_BUILD_TYPE STREQUAL "Release")
  message(WARNING "metapref benchmarks: CMAKE_BUILD_TYPE is '${CMAKE_BUILD_TYPE}', use Release")
endif()
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-march=native" METAPREF_HAVE_MARCH_NATIVE)
file(GLOB _bench_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/bm_*.cpp")
foreach(src IN LISTS _bench_sources)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(${name} "${src}")
  target_link_libraries(${name} PRIVATE metapref::metapref metapref_dev benchmark::benchmark benchmark::benchmark_main)
  # Benchmarks only: the library itself never forces these on users.
  # GCC 12 reports -Wmaybe-uninitialized false positives inside its own avx512fintrin.h when
  # Eigen is compiled with -march=native on AVX-512 machines; they are not in our code.
  target_compile_options(${name} PRIVATE -O3 $<$<BOOL:${METAPREF_HAVE_MARCH_NATIVE}>:-march=native>
    $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
endforeach()
