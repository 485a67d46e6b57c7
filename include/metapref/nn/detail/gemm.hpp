/**
 * @file nn/detail/gemm.hpp
 * @brief C = op(A) op(B) + beta C on column-major Eigen operands.  MIT License.
 *
 * Eigen's `C.noalias() = A * B` first zeroes C and then accumulates into it: one extra pass over
 * C per product, which on the reward model's shapes (a few hundred rows x 256) costs about a
 * tenth of the GEMM time.  When the user routes Eigen's products to an external BLAS
 * (EIGEN_USE_BLAS, Eigen's documented option) this helper calls ?gemm_ directly with beta = 0
 * or 1, so C is written once; otherwise it uses Eigen's products.
 */
#ifndef METAPREF_NN_DETAIL_GEMM_HPP
#define METAPREF_NN_DETAIL_GEMM_HPP

#include <type_traits>

#include <Eigen/Core>

namespace metapref::detail {

#ifdef EIGEN_USE_BLAS
template <class S>
inline void blasGemm(char ta, char tb, int m, int n, int k, const S* A, int lda, const S* B, int ldb, S beta, S* C,
                     int ldc) {
  const S one = S(1);
  if constexpr (std::is_same_v<S, float>)
    ::sgemm_(&ta, &tb, &m, &n, &k, &one, A, &lda, B, &ldb, &beta, C, &ldc);
  else
    ::dgemm_(&ta, &tb, &m, &n, &k, &one, A, &lda, B, &ldb, &beta, C, &ldc);
}
#endif

/**
 * C = op(A) op(B) (accumulate = false) or C += op(A) op(B) (accumulate = true), with
 * op(X) = X^T when the matching flag is set.  Operands are column-major with unit inner stride.
 */
template <bool TransA, bool TransB, class MA, class MB, class MC>
void gemm(const MA& A, const MB& B, MC&& C, bool accumulate) {
#ifdef EIGEN_USE_BLAS
  using S = typename std::remove_reference_t<MC>::Scalar;
  if constexpr (std::is_same_v<S, float> || std::is_same_v<S, double>) {
    const int m = static_cast<int>(C.rows()), n = static_cast<int>(C.cols());
    const int k = static_cast<int>(TransA ? A.rows() : A.cols());
    if (m == 0 || n == 0) return;
    if (k == 0) {
      if (!accumulate) C.setZero();
      return;
    }
    blasGemm<S>(TransA ? 'T' : 'N', TransB ? 'T' : 'N', m, n, k, A.data(), static_cast<int>(A.outerStride()),
                B.data(), static_cast<int>(B.outerStride()), accumulate ? S(1) : S(0), C.data(),
                static_cast<int>(C.outerStride()));
    return;
  }
#endif
  auto opA = [&]() -> decltype(auto) {
    if constexpr (TransA) return A.transpose(); else return (A);
  };
  auto opB = [&]() -> decltype(auto) {
    if constexpr (TransB) return B.transpose(); else return (B);
  };
  if (accumulate)
    C.noalias() += opA() * opB();
  else
    C.noalias() = opA() * opB();
}

}  // namespace metapref::detail

#endif
