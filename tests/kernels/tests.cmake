# metapref's own AVX-512 products are compiled only for AVX-512 targets, which the other tests are
# not built for; this executable is, when the compiler can target this CPU and the CPU runs it.
include(CheckCXXSourceRuns)
set(CMAKE_REQUIRED_FLAGS "-march=native")
check_cxx_source_runs([=[
#include <immintrin.h>
int main() {
#ifndef __AVX512F__
  return 1;
#else
  volatile float x = 2.0f;
  const __m512 v = _mm512_set1_ps(x);
  return _mm512_reduce_add_ps(v) == 32.0f ? 0 : 1;
#endif
}
]=] METAPREF_CPU_RUNS_AVX512)
unset(CMAKE_REQUIRED_FLAGS)
if(METAPREF_CPU_RUNS_AVX512)
  add_executable(test_avx512_kernels "${CMAKE_CURRENT_LIST_DIR}/test_avx512_kernels.cpp")
  target_link_libraries(test_avx512_kernels PRIVATE metapref::metapref metapref_dev metapref_catch_main)
  # GCC 12 reports -Wmaybe-uninitialized false positives inside its avx512fintrin.h (Eigen's code).
  target_compile_options(test_avx512_kernels PRIVATE -march=native $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
  catch_discover_tests(test_avx512_kernels TEST_PREFIX "test_avx512_kernels." PROPERTIES LABELS unit TIMEOUT 900)
else()
  message(STATUS "metapref: this CPU or compiler has no AVX-512; test_avx512_kernels is not built")
endif()
