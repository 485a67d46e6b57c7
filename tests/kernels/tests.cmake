# metapref's own AVX-512 products are dispatched at run time, so every test of the Release build
# runs on them where the CPU has AVX-512.  This executable calls them directly (and uses AVX-512
# intrinsics itself), so it is compiled for this CPU (-march=native) and built only when the
# compiler can target it and the CPU runs it.  It is also the one test of the sanitizer build
# that keeps the kernels (METAPREF_KEEP_AVX512_KERNELS; see the top-level CMakeLists.txt).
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
  set_target_properties(test_avx512_kernels PROPERTIES METAPREF_KEEP_AVX512_KERNELS ON)
  # GCC 12 reports -Wmaybe-uninitialized false positives inside its avx512fintrin.h (Eigen's code).
  target_compile_options(test_avx512_kernels PRIVATE -march=native $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
  catch_discover_tests(test_avx512_kernels TEST_PREFIX "test_avx512_kernels." PROPERTIES LABELS unit TIMEOUT 900)
else()
  message(STATUS "metapref: this CPU or compiler has no AVX-512; test_avx512_kernels is not built")
endif()
# The environment switch (nn/kernels.hpp), in a process of its own since it is read once.
if(TARGET test_nn)
  add_test(NAME test_nn.kernels_env COMMAND test_nn "[.kernels_env]")
  set_tests_properties(test_nn.kernels_env PROPERTIES ENVIRONMENT "METAPREF_NO_AVX512_KERNELS=1" LABELS unit)
endif()
