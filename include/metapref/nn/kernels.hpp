/**
 * @file nn/kernels.hpp
 * @brief Which arithmetic the single-precision networks use: metapref's AVX-512 kernels or
 *        Eigen's products.  MIT License.
 *
 * On an x86-64 CPU that runs AVX-512, float networks (forward, gradients, Hessian-vector
 * products) and Adam's float update use metapref's own kernels (nn/detail/avx512_gemm.hpp),
 * chosen at run time: no compile flag is needed, and the same binary runs on CPUs without
 * AVX-512 with Eigen's products.  Double precision always uses Eigen.
 *
 * The two paths round differently, so a run's numbers depend on which is active.  Switching the
 * kernels off (useAvx512Kernels(false), or the environment variable METAPREF_NO_AVX512_KERNELS=1
 * before the first product) makes a build's float results the same on AVX-512 and other CPUs,
 * as far as Eigen's own products do not depend on the CPU (a build for the baseline x86-64
 * target, without an external BLAS).  Defining METAPREF_NO_AVX512_KERNELS when compiling leaves
 * the kernels out altogether.
 */
#ifndef METAPREF_NN_KERNELS_HPP
#define METAPREF_NN_KERNELS_HPP

#include "metapref/core/check.hpp"
#include "metapref/nn/detail/avx512_gemm.hpp"

namespace metapref::nn {

//! True when this build contains the AVX-512 kernels and this CPU runs them.
inline bool avx512KernelsAvailable() {
#ifdef METAPREF_HAVE_AVX512_KERNELS
  return detail::avx512::cpuRunsAvx512();
#else
  return false;
#endif
}

//! True when float products use the AVX-512 kernels now.
inline bool avx512KernelsActive() {
#ifdef METAPREF_HAVE_AVX512_KERNELS
  return detail::avx512::enabled();
#else
  return false;
#endif
}

/**
 * Turns the AVX-512 kernels on or off for the whole program; products already running finish on
 * the path they started with.  Turning them on where avx512KernelsAvailable() is false throws
 * InvalidArgument.
 */
inline void useAvx512Kernels(bool on) {
  if (on && !avx512KernelsAvailable())
    detail::fail("metapref::nn::useAvx512Kernels()", "on",
                 "false here (this build or CPU has no AVX-512 kernels: avx512KernelsAvailable() is false)", "true");
#ifdef METAPREF_HAVE_AVX512_KERNELS
  detail::avx512::kernelSwitch().store(on ? 1 : 0, std::memory_order_relaxed);
#endif
}

}  // namespace metapref::nn

#endif
