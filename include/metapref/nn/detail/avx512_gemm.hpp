/**
 * @file nn/detail/avx512_gemm.hpp
 * @brief Single-precision matrix products for AVX-512 CPUs, shaped for the networks' layers.
 *        MIT License.
 *
 * Compiled with GCC or clang for x86-64 unless METAPREF_NO_AVX512_KERNELS is defined.  The
 * functions carry `target("avx512f")`, so a translation unit built for any x86-64 CPU contains
 * them, and nn/detail/gemm.hpp calls them only when enabled() is true: the CPU (and the operating
 * system) runs AVX-512 and nobody switched them off (nn/kernels.hpp); otherwise it uses Eigen's
 * products (or the external BLAS behind them).  No compile flag is needed.
 *
 * A product is computed in tiles of 48 x 8 entries of C held in 24 vector registers:
 *   C(i0:i0+48, j0:j0+8) = start + sum_k A(i0:i0+48, k) B(k, j0:j0+8),
 * one 16-float load of A per 16 rows and one broadcast of B per column at every k.  The rows of
 * a layer's batch are contiguous in memory (column-major, rows = samples), so A is read in
 * place for C = A B and C = A B^T, and B is read in place with any strides; no operand is copied.
 * For C = A^T B (the weight gradient, a sum over the samples) A^T is copied into panels of 48
 * rows x 256 samples, transposed 16 x 16 in registers, one panel at a time on the stack.
 *
 * Compared with a general BLAS call this avoids zeroing C before accumulating (a tile starts from
 * zero, from C, or from a bias row in registers), copying the activations for every product, and
 * the packing of weights that are used once.  Sums run in a fixed order (k ascending within a
 * tile), so results do not depend on threads.
 */
#ifndef METAPREF_NN_DETAIL_AVX512_GEMM_HPP
#define METAPREF_NN_DETAIL_AVX512_GEMM_HPP

#if !defined(METAPREF_NO_AVX512_KERNELS) && defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define METAPREF_HAVE_AVX512_KERNELS 1

#include <immintrin.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <cstring>

// Every loop over the 24 accumulators must be unrolled, or they live in memory, not registers.
#if defined(__clang__)
#define METAPREF_AVX512_UNROLL _Pragma("unroll")
#else
#define METAPREF_AVX512_UNROLL _Pragma("GCC unroll 16")
#endif
//! Compiles a function for AVX-512 whatever the translation unit's target.
#define METAPREF_AVX512_FN __attribute__((target("avx512f")))

namespace metapref::detail::avx512 {

//! Whether this CPU and operating system run AVX-512F code (checked once).
inline bool cpuRunsAvx512() {
  static const bool yes = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") != 0;
  }();
  return yes;
}

/**
 * The switch behind enabled(): 1 on, 0 off.  It starts on where the CPU runs AVX-512, unless the
 * environment variable METAPREF_NO_AVX512_KERNELS is set to anything but "" or "0".
 */
inline std::atomic<int>& kernelSwitch() {
  static std::atomic<int> on{[] {
    const char* off = std::getenv("METAPREF_NO_AVX512_KERNELS");
    const bool disabled = off != nullptr && off[0] != '\0' && std::strcmp(off, "0") != 0;
    return cpuRunsAvx512() && !disabled ? 1 : 0;
  }()};
  return on;
}

//! True when single-precision products go to these kernels.
inline bool enabled() { return kernelSwitch().load(std::memory_order_relaxed) == 1; }

inline constexpr long kTileRows = 48;    // three 16-float vectors
inline constexpr long kPanelDepth = 256;  // samples per transposed panel of C = A^T B
inline constexpr long kStripRows = 192;   // rows per strip() call of product()

//! What a tile of C starts from before the products are added.
enum class Start { Zero, Load, Bias };

//! Lanes [0, n) of a 16-lane mask, 1 <= n <= 16.
METAPREF_AVX512_FN inline __mmask16 laneMask(long n) { return n >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << n) - 1u); }

/**
 * Sum of the 16 lanes, as a tree of pairwise sums (lane i + lane i ^ 8, then ^ 4, ^ 2, ^ 1) with
 * zero-masked single-source permutes: GCC 12 raises -Wmaybe-uninitialized in its own header for
 * _mm512_reduce_add_ps and _mm512_permutexvar_ps (an undefined pass-through operand).
 */
METAPREF_AVX512_FN inline float horizontalSum(__m512 x) {
  METAPREF_AVX512_UNROLL
  for (int w = 8; w >= 1; w /= 2) {
    alignas(64) std::int32_t idx[16];
    for (int j = 0; j < 16; ++j) idx[j] = j ^ w;
    x = _mm512_add_ps(x, _mm512_maskz_permutexvar_ps(__mmask16(0xFFFF), _mm512_load_si512(idx), x));
  }
  return _mm512_cvtss_f32(x);
}

/**
 * Element-wise work on a tile's accumulators before they are stored, for the piecewise-linear
 * activations f(z) = z > 0 ? z : s z (ReLU s = 0, leaky ReLU, identity s = 1):
 *  - Slope: c <- f(c) (a layer's activation);
 *  - SlopeDerivative: c <- c f'(.) with f' = 1 where a > 0 and s elsewhere, read from the matrix a
 *    of C's shape (the activation's output), then sums[j] (+)= sum_i c_ij when sums is given.
 * The comparisons are "not greater than" (unordered), as the scalar a > 0 ? ... : ... is.
 */
struct Epilogue {
  enum class Kind { None, Slope, SlopeDerivative };
  Kind kind = Kind::None;
  float slope = 0.0f;
  const float* a = nullptr;  //!< SlopeDerivative: element (i, j) at a[i + j * lda]
  long lda = 0;
  float* sums = nullptr;     //!< SlopeDerivative: n column sums, or null
  bool accumulate = false;   //!< add to sums rather than write them (first row tile)
};
inline constexpr Epilogue kNoEpilogue{};

/**
 * C(0:rows, 0:NC) = start + sum_{k < depth} A(:, k) B(k, :) with A(i, k) = a[i + k * sa] and
 * B(k, j) = b[k * bk + j * bj]; rows = 16 (V - 1) + popcount(last).  Lanes outside `last` are
 * neither read nor written.  Never inlined: inside a larger function the compiler runs out of
 * registers for the 24 accumulators and spills them in the inner loop.
 */
template <int V, int NC>
[[gnu::noinline]] METAPREF_AVX512_FN inline void tile(const float* __restrict a, long sa, const float* __restrict b, long bk, long bj, long depth,
                 float* __restrict c, long ldc, Start start, const float* __restrict bias, __mmask16 last,
                 const Epilogue& e, long i0, long j0) {
  __m512 acc[NC][V];
  METAPREF_AVX512_UNROLL
  for (int j = 0; j < NC; ++j) {
    const __m512 init = start == Start::Bias && bias != nullptr ? _mm512_set1_ps(bias[j]) : _mm512_setzero_ps();
    METAPREF_AVX512_UNROLL
    for (int v = 0; v < V; ++v) acc[j][v] = init;
  }
  if (start == Start::Load)
    METAPREF_AVX512_UNROLL
    for (int j = 0; j < NC; ++j)
      METAPREF_AVX512_UNROLL
      for (int v = 0; v < V; ++v)
        acc[j][v] = _mm512_maskz_loadu_ps(v + 1 < V ? __mmask16(0xFFFF) : last, c + j * ldc + 16 * v);
  for (long k = 0; k < depth; ++k) {
    __m512 av[V];
    METAPREF_AVX512_UNROLL
    for (int v = 0; v < V; ++v) av[v] = _mm512_maskz_loadu_ps(v + 1 < V ? __mmask16(0xFFFF) : last, a + k * sa + 16 * v);
    const float* bp = b + k * bk;
    METAPREF_AVX512_UNROLL
    for (int j = 0; j < NC; ++j) {
      const __m512 bv = _mm512_set1_ps(bp[j * bj]);
      METAPREF_AVX512_UNROLL
      for (int v = 0; v < V; ++v) acc[j][v] = _mm512_fmadd_ps(av[v], bv, acc[j][v]);
    }
  }
  if (e.kind != Epilogue::Kind::None) {
    const __m512 zero = _mm512_setzero_ps(), s = _mm512_set1_ps(e.slope);
    const bool derivative = e.kind == Epilogue::Kind::SlopeDerivative;
    METAPREF_AVX512_UNROLL
    for (int j = 0; j < NC; ++j) {
      __m512 sum = zero;
      METAPREF_AVX512_UNROLL
      for (int v = 0; v < V; ++v) {
        const __mmask16 lanes = v + 1 < V ? __mmask16(0xFFFF) : last;
        // the lanes whose slope is s: a <= 0 (derivative) or c <= 0 (activation)
        const __m512 sign = derivative ? _mm512_maskz_loadu_ps(lanes, e.a + i0 + (j0 + j) * e.lda + 16 * v) : acc[j][v];
        const __mmask16 neg = _mm512_cmp_ps_mask(sign, zero, _CMP_NGT_UQ);
        acc[j][v] = _mm512_mask_mul_ps(acc[j][v], neg, acc[j][v], s);
        sum = _mm512_add_ps(sum, _mm512_maskz_mov_ps(lanes, acc[j][v]));
      }
      if (derivative && e.sums != nullptr) {
        float& out = e.sums[j0 + j];
        const float total = horizontalSum(sum);
        out = i0 == 0 && !e.accumulate ? total : out + total;
      }
    }
  }
  METAPREF_AVX512_UNROLL
  for (int j = 0; j < NC; ++j)
    METAPREF_AVX512_UNROLL
    for (int v = 0; v < V; ++v) _mm512_mask_storeu_ps(c + j * ldc + 16 * v, v + 1 < V ? __mmask16(0xFFFF) : last, acc[j][v]);
}

// tile<V, NC> for a run-time number of columns 1 <= cols <= NC.
template <int V, int NC>
METAPREF_AVX512_FN inline void tileUpTo(long cols, const float* a, long sa, const float* b, long bk, long bj, long depth, float* c,
                     long ldc, Start start, const float* bias, __mmask16 last, const Epilogue& e, long i0, long j0) {
  if constexpr (NC > 1) {
    if (cols < NC) {
      tileUpTo<V, NC - 1>(cols, a, sa, b, bk, bj, depth, c, ldc, start, bias, last, e, i0, j0);
      return;
    }
  }
  tile<V, NC>(a, sa, b, bk, bj, depth, c, ldc, start, bias, last, e, i0, j0);
}

/**
 * Rows of the next tile when `remaining` rows are left: 48 (three vectors), except that a rest of
 * four or two vectors becomes 32-row tiles and only a matrix of at most 16 rows gets one-vector
 * tiles (one load per broadcast, about half the speed).
 */
inline long tileRows(long remaining) {
  const long vectors = (remaining + 15) / 16;
  if (vectors == 4 || vectors == 2) return std::min<long>(32, remaining);
  return std::min(kTileRows, remaining);
}
//! Columns of a tile of `rows` rows: 24 accumulators (16 for a one-vector tile).
inline long tileCols(long rows) { return rows > 32 ? 8 : rows > 16 ? 12 : 16; }

METAPREF_AVX512_FN inline void anyTile(long rows, long cols, const float* a, long sa, const float* b, long bk, long bj, long depth,
                    float* c, long ldc, Start start, const float* bias, const Epilogue& e = kNoEpilogue, long i0 = 0,
                    long j0 = 0) {
  const long vectors = (rows + 15) / 16;
  const __mmask16 last = laneMask(rows - 16 * (vectors - 1));
  if (vectors == 3)
    tileUpTo<3, 8>(cols, a, sa, b, bk, bj, depth, c, ldc, start, bias, last, e, i0, j0);
  else if (vectors == 2)
    tileUpTo<2, 12>(cols, a, sa, b, bk, bj, depth, c, ldc, start, bias, last, e, i0, j0);
  else
    tileUpTo<1, 16>(cols, a, sa, b, bk, bj, depth, c, ldc, start, bias, last, e, i0, j0);
}

/**
 * One product term A B of C = start + sum_t A_t B_t: A is m x depth with A(i, k) = a[i + k * lda];
 * B is depth x n with B(k, j) = b[k * bk + j * bj] (bk = 1, bj = ldb for a column-major B;
 * bk = ldb, bj = 1 for the transpose of a column-major n x depth matrix).
 */
struct Term {
  const float* a;
  long lda;
  const float* b;
  long bk;
  long bj;
  long depth;
};

/**
 * C (m x n, column-major, leading dimension ldc) = start + sum of the terms, in strips of rows:
 * after each strip of at least kStripRows rows (or the rest) `strip(i0, rows)` is called while
 * it is still in cache (element-wise work there).  `bias` (n values) is read when start is
 * Start::Bias.  The epilogue, if any, runs on each tile after its last term.
 */
template <class Strip>
METAPREF_AVX512_FN void product(long m, long n, const Term* terms, int count, float* c, long ldc, Start start, const float* bias,
             Strip&& strip, const Epilogue& epilogue = kNoEpilogue) {
  long done = 0;  // rows handed to strip()
  for (long i0 = 0, rows = 0; i0 < m; i0 += rows) {
    rows = tileRows(m - i0);
    const long width = tileCols(rows);
    for (long j0 = 0; j0 < n; j0 += width) {
      const long cols = std::min(width, n - j0);
      float* ct = c + i0 + j0 * ldc;
      const float* bt = bias != nullptr ? bias + j0 : nullptr;
      if (count == 0) anyTile(rows, cols, nullptr, 0, nullptr, 0, 0, 0, ct, ldc, start, bt, epilogue, i0, j0);
      for (int t = 0; t < count; ++t) {
        const Term& x = terms[t];
        const bool empty = x.depth == 0;  // its operands may be null
        anyTile(rows, cols, empty ? nullptr : x.a + i0, x.lda, empty ? nullptr : x.b + j0 * x.bj, x.bk, x.bj, x.depth,
                ct, ldc, t == 0 ? start : Start::Load, bt, t + 1 == count ? epilogue : kNoEpilogue, i0, j0);
      }
    }
    if (i0 + rows - done >= kStripRows || i0 + rows == m) {
      strip(done, i0 + rows - done);
      done = i0 + rows;
    }
  }
}

/**
 * In-register transpose of 16 vectors: r[i] holds row i of a 16 x 16 block; afterwards r[j]
 * holds column j.  Stage b swaps bit b of the vector index with bit b of the lane index, for
 * b = 0..3, with two-source permutes only (GCC 12's unpack and 128-bit shuffle intrinsics raise
 * -Wuninitialized false positives in its own header).
 */
METAPREF_AVX512_FN inline void transpose16(__m512 r[16]) {
  METAPREF_AVX512_UNROLL
  for (int b = 0; b < 4; ++b) {
    const int w = 1 << b;
    alignas(64) std::int32_t lo[16], hi[16];
    for (int j = 0; j < 16; ++j) {
      lo[j] = (j & w) != 0 ? 16 + j - w : j;  // lane j of the pair's lower vector
      hi[j] = (j & w) != 0 ? 16 + j : j + w;  // lane j of the upper vector
    }
    const __m512i il = _mm512_load_si512(lo), ih = _mm512_load_si512(hi);
    METAPREF_AVX512_UNROLL
    for (int i = 0; i < 16; ++i) {
      if ((i & w) != 0) continue;
      const __m512 x = r[i], y = r[i + w];
      r[i] = _mm512_permutex2var_ps(x, il, y);
      r[i + w] = _mm512_permutex2var_ps(x, ih, y);
    }
  }
}

/**
 * panel[k * 48 + i] = A(k, i) for k < depth, i < rows (A column-major, leading dimension lda):
 * the transpose of a depth x rows block, rows <= 48, depth <= kPanelDepth.  Lanes i >= rows of a
 * panel row are filled with zeros or left unread by the tiles.
 */
METAPREF_AVX512_FN inline void packTransposed(const float* a, long lda, long depth, long rows, float* panel) {
  // 16 features at a time, walking down their columns: 16 sequential streams, prefetched ahead
  // (the activations are usually cold by the time the backward pass reaches them).
  for (long i0 = 0; i0 < rows; i0 += 16) {
    const long in = std::min<long>(16, rows - i0);
    for (long k0 = 0; k0 < depth; k0 += 16) {
      const long kn = std::min<long>(16, depth - k0);
      const __mmask16 km = laneMask(kn);
      __m512 r[16];
      for (long i = 0; i < 16; ++i) {
        const float* col = a + (i0 + i) * lda + k0;
        if (i < in) {
          _mm_prefetch(reinterpret_cast<const char*>(col + 64), _MM_HINT_T0);
          r[i] = _mm512_maskz_loadu_ps(km, col);
        } else {
          r[i] = _mm512_setzero_ps();
        }
      }
      transpose16(r);
      for (long k = 0; k < kn; ++k) _mm512_storeu_ps(panel + (k0 + k) * kTileRows + i0, r[k]);
    }
  }
}

/**
 * C (m x n, leading dimension ldc) = start + sum_t A_t^T B_t, with A_t depth x m (leading
 * dimension lda_t) and B_t depth x n (leading dimension ldb_t), all column-major: in C = A^T B
 * the sum runs over the samples (rows of A and B).
 */
struct TransposedTerm {
  const float* a;
  long lda;
  const float* b;
  long ldb;
};
METAPREF_AVX512_FN inline void productTransposedA(long m, long n, long depth, const TransposedTerm* terms, int count, float* c,
                               long ldc, Start start) {
  if (depth == 0 || count == 0) {
    product(m, n, nullptr, 0, c, ldc, start == Start::Load ? Start::Load : Start::Zero, nullptr, [](long, long) {});
    return;
  }
  alignas(64) float panel[kTileRows * kPanelDepth];
  for (long k0 = 0; k0 < depth; k0 += kPanelDepth) {
    const long kc = std::min(kPanelDepth, depth - k0);
    for (long i0 = 0, rows = 0; i0 < m; i0 += rows) {
      rows = tileRows(m - i0);
      const long width = tileCols(rows);
      for (int t = 0; t < count; ++t) {
        const TransposedTerm& x = terms[t];
        packTransposed(x.a + k0 + i0 * x.lda, x.lda, kc, rows, panel);
        const Start s = k0 == 0 && t == 0 ? start : Start::Load;
        for (long j0 = 0; j0 < n; j0 += width)
          anyTile(rows, std::min(width, n - j0), panel, kTileRows, x.b + k0 + j0 * x.ldb, 1, x.ldb, kc,
                  c + i0 + j0 * ldc, ldc, s, nullptr);
      }
    }
  }
}

}  // namespace metapref::detail::avx512

#endif  // METAPREF_HAVE_AVX512_KERNELS
#endif
