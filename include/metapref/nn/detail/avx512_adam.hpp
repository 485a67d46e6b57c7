/**
 * @file nn/detail/avx512_adam.hpp
 * @brief Adam's element-wise update in 16-float vectors for AVX-512 CPUs.  MIT License.
 *
 * Compiled under the same condition as nn/detail/avx512_gemm.hpp and called only when its
 * enabled() is true.  The scalar loop of
 * nn/optimizer.hpp is not vectorised by the compilers: std::sqrt may set errno, so each element
 * takes a branch to the library call for negative inputs.  Here the square root is the exact
 * (correctly rounded) vsqrtps (the masked form: GCC 12's _mm512_sqrt_ps raises
 * -Wmaybe-uninitialized in its own header); every element goes through the same operations whether it sits
 * in a full vector or in the masked tail, so the result does not depend on how a caller splits
 * the range over threads.
 */
#ifndef METAPREF_NN_DETAIL_AVX512_ADAM_HPP
#define METAPREF_NN_DETAIL_AVX512_ADAM_HPP

#include "metapref/nn/detail/avx512_gemm.hpp"

#ifdef METAPREF_HAVE_AVX512_KERNELS

namespace metapref::detail::avx512 {

/**
 * For i in [0, n):
 *   m_i <- b1 m_i + (1 - b1) g_i,   v_i <- b2 v_i + (1 - b2) g_i^2,
 *   theta_i <- theta_i - stepSize m_i / (sqrt(v_i) invSqrtBc2 + eps).
 */
METAPREF_AVX512_FN inline void adamUpdate(long n, float* __restrict theta, const float* __restrict g, float* __restrict m,
                                          float* __restrict v, float b1, float b2, float stepSize, float invSqrtBc2, float eps) {
  const __m512 vb1 = _mm512_set1_ps(b1), vc1 = _mm512_set1_ps(1.0f - b1);
  const __m512 vb2 = _mm512_set1_ps(b2), vc2 = _mm512_set1_ps(1.0f - b2);
  const __m512 vstep = _mm512_set1_ps(stepSize), vinv = _mm512_set1_ps(invSqrtBc2), veps = _mm512_set1_ps(eps);
  for (long i = 0; i < n; i += 16) {
    const __mmask16 k = laneMask(n - i);
    const __m512 gi = _mm512_maskz_loadu_ps(k, g + i);
    const __m512 mi = _mm512_fmadd_ps(vb1, _mm512_maskz_loadu_ps(k, m + i), _mm512_mul_ps(vc1, gi));
    const __m512 vi = _mm512_fmadd_ps(vb2, _mm512_maskz_loadu_ps(k, v + i), _mm512_mul_ps(_mm512_mul_ps(vc2, gi), gi));
    const __m512 denom = _mm512_fmadd_ps(_mm512_maskz_sqrt_ps(k, vi), vinv, veps);
    const __m512 ti = _mm512_sub_ps(_mm512_maskz_loadu_ps(k, theta + i), _mm512_div_ps(_mm512_mul_ps(vstep, mi), denom));
    _mm512_mask_storeu_ps(m + i, k, mi);
    _mm512_mask_storeu_ps(v + i, k, vi);
    _mm512_mask_storeu_ps(theta + i, k, ti);
  }
}

}  // namespace metapref::detail::avx512

#endif  // METAPREF_HAVE_AVX512_KERNELS
#endif
