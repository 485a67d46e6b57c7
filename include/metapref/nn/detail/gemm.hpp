/**
 * @file nn/detail/gemm.hpp
 * @brief C = op(A) op(B) + beta C on column-major Eigen operands.  MIT License.
 *
 * Eigen's `C.noalias() = A * B` first zeroes C and then accumulates into it: one extra pass over
 * C per product, which on the reward model's shapes (a few hundred rows x 256) costs about a
 * tenth of the GEMM time.  When the user routes Eigen's products to an external BLAS
 * (EIGEN_USE_BLAS, Eigen's documented option) this helper calls ?gemm_ directly with beta = 0
 * or 1, so C is written once; otherwise it uses Eigen's products.
 *
 * On CPUs with AVX-512 (nn/detail/avx512_gemm.hpp, checked at run time) single-precision
 * products use metapref's own kernels instead, and the layer forms below (stripProduct, transposedProduct) fuse the bias,
 * a sum of two products and the element-wise work that follows a product into one pass over C.
 */
#ifndef METAPREF_NN_DETAIL_GEMM_HPP
#define METAPREF_NN_DETAIL_GEMM_HPP

#include <initializer_list>
#include <type_traits>

#include <Eigen/Core>

#include "metapref/nn/detail/avx512_gemm.hpp"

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
#ifdef METAPREF_HAVE_AVX512_KERNELS
  if constexpr (std::is_same_v<typename std::remove_reference_t<MC>::Scalar, float> && !(TransA && TransB)) {
    if (avx512::enabled()) {
      const long m = C.rows(), n = C.cols(), k = TransA ? A.rows() : A.cols();
      const auto start = accumulate ? avx512::Start::Load : avx512::Start::Zero;
      if constexpr (TransA) {
        const avx512::TransposedTerm t{A.data(), static_cast<long>(A.outerStride()), B.data(),
                                       static_cast<long>(B.outerStride())};
        avx512::productTransposedA(m, n, k, &t, 1, C.data(), static_cast<long>(C.outerStride()), start);
      } else {
        const long ldb = static_cast<long>(B.outerStride());
        const avx512::Term t{A.data(), static_cast<long>(A.outerStride()), B.data(), TransB ? ldb : 1,
                             TransB ? 1 : ldb, k};
        avx512::product(m, n, &t, 1, C.data(), static_cast<long>(C.outerStride()), start, nullptr, [](long, long) {});
      }
      return;
    }
  }
#endif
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

//! One term A op(B) of a stripProduct(): A is rows x depth, B is depth x cols (or, with
//! transposeB, cols x depth), both column-major with leading dimensions lda and ldb.
template <class S>
struct StripTerm {
  const S* a;
  Eigen::Index lda;
  const S* b;
  Eigen::Index ldb;
  Eigen::Index depth;
  bool transposeB;
};

//! One term A^T B of a transposedProduct(): A is depth x rows, B is depth x cols, column-major.
template <class S>
struct TransposedTerm {
  const S* a;
  Eigen::Index lda;
  const S* b;
  Eigen::Index ldb;
};

/**
 * Element-wise work after a layer product that stripProduct() may do inside its tiles instead of
 * calling strip(), for a piecewise-linear f(z) = z > 0 ? z : s z (s = slope):
 *   Activation: C <- f(C);
 *   Derivative: C <- C . f', with f' = 1 where sign > 0 and s elsewhere (sign: a matrix of C's
 *   shape, the activation's output), then columnSums (+)= C^T 1 when columnSums is given.
 * It is used by the AVX-512 kernels (float); otherwise strip() does all the work, so strip()
 * must always do the same work itself.
 */
template <class S>
struct FusedWork {
  enum class Kind { None, Activation, Derivative };
  Kind kind = Kind::None;
  double slope = 0.0;
  const S* sign = nullptr;
  Eigen::Index ldSign = 0;
  S* columnSums = nullptr;
  bool accumulate = false;  //!< add to columnSums instead of writing them
};

/**
 * C (rows x cols, column-major, leading dimension ldc) = start + sum_t A_t op(B_t), where start is
 * the bias row broadcast over the rows (bias != nullptr) or zero, then strip(i0, n) for row
 * strips [i0, i0 + n) covering C in order: element-wise work on a strip runs while it is in
 * cache.  Without the AVX-512 kernels the strip is the whole of C.
 */
template <class S, class Strip>
void stripProduct(S* c, Eigen::Index rows, Eigen::Index cols, Eigen::Index ldc, const S* bias,
                  std::initializer_list<StripTerm<S>> terms, Strip&& strip, [[maybe_unused]] const FusedWork<S>& fused = {}) {
#ifdef METAPREF_HAVE_AVX512_KERNELS
  if constexpr (std::is_same_v<S, float>) {
    if (terms.size() <= 4 && avx512::enabled()) {
      avx512::Term t[4];
      int count = 0;
      for (const auto& x : terms)
        t[count++] = {x.a, static_cast<long>(x.lda), x.b, x.transposeB ? static_cast<long>(x.ldb) : 1,
                      x.transposeB ? 1 : static_cast<long>(x.ldb), static_cast<long>(x.depth)};
      const auto start = bias != nullptr ? avx512::Start::Bias : avx512::Start::Zero;
      if (fused.kind == FusedWork<S>::Kind::None) {
        avx512::product(rows, cols, t, count, c, ldc, start, bias, strip);
      } else {
        avx512::Epilogue e;
        e.kind = fused.kind == FusedWork<S>::Kind::Activation ? avx512::Epilogue::Kind::Slope
                                                              : avx512::Epilogue::Kind::SlopeDerivative;
        e.slope = static_cast<float>(fused.slope);
        e.a = fused.sign;
        e.lda = static_cast<long>(fused.ldSign);
        e.sums = fused.columnSums;
        e.accumulate = fused.accumulate;
        avx512::product(rows, cols, t, count, c, ldc, start, bias, [](long, long) {}, e);
      }
      return;
    }
  }
#endif
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
  using Map = Eigen::Map<Matrix, 0, Eigen::OuterStride<>>;
  using ConstMap = Eigen::Map<const Matrix, 0, Eigen::OuterStride<>>;
  Map C(c, rows, cols, Eigen::OuterStride<>(ldc));
  if (bias != nullptr)
    for (Eigen::Index j = 0; j < cols; ++j) C.col(j).setConstant(bias[j]);
  bool first = bias == nullptr;
  for (const auto& x : terms) {
    const ConstMap A(x.a, rows, x.depth, Eigen::OuterStride<>(x.lda));
    if (x.transposeB)
      gemm<false, true>(A, ConstMap(x.b, cols, x.depth, Eigen::OuterStride<>(x.ldb)), C, !first);
    else
      gemm<false, false>(A, ConstMap(x.b, x.depth, cols, Eigen::OuterStride<>(x.ldb)), C, !first);
    first = false;
  }
  if (first) C.setZero();
  strip(Eigen::Index(0), rows);
}

/**
 * C (rows x cols, leading dimension ldc) = sum_t A_t^T B_t, or C += that sum with accumulate;
 * A_t is depth x rows and B_t depth x cols: a sum over the depth samples (weight gradients).
 */
template <class S>
void transposedProduct(S* c, Eigen::Index rows, Eigen::Index cols, Eigen::Index ldc, Eigen::Index depth,
                       bool accumulate, std::initializer_list<TransposedTerm<S>> terms) {
#ifdef METAPREF_HAVE_AVX512_KERNELS
  if constexpr (std::is_same_v<S, float>) {
    if (terms.size() <= 4 && avx512::enabled()) {
      avx512::TransposedTerm t[4];
      int count = 0;
      for (const auto& x : terms)
        t[count++] = {x.a, static_cast<long>(x.lda), x.b, static_cast<long>(x.ldb)};
      avx512::productTransposedA(rows, cols, depth, t, count, c, ldc,
                                 accumulate ? avx512::Start::Load : avx512::Start::Zero);
      return;
    }
  }
#endif
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
  using ConstMap = Eigen::Map<const Matrix, 0, Eigen::OuterStride<>>;
  Eigen::Map<Matrix, 0, Eigen::OuterStride<>> C(c, rows, cols, Eigen::OuterStride<>(ldc));
  bool add = accumulate;
  for (const auto& x : terms) {
    gemm<true, false>(ConstMap(x.a, depth, rows, Eigen::OuterStride<>(x.lda)),
                      ConstMap(x.b, depth, cols, Eigen::OuterStride<>(x.ldb)), C, add);
    add = true;
  }
  if (!add) C.setZero();
}

}  // namespace metapref::detail

#endif
