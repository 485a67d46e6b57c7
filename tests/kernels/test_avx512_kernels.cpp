// metapref's own AVX-512 products (nn/detail/avx512_gemm.hpp) against double-precision references,
// and the float network that uses them against the same network in double (which does not).
// Built only where the compiler can target this CPU's AVX-512 (tests/kernels/tests.cmake).
#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "metapref/nn/mlp.hpp"
#include "metapref/nn/optimizer.hpp"
#include "../test_support.hpp"

#ifndef METAPREF_HAVE_AVX512_KERNELS
#error "tests/kernels/test_avx512_kernels.cpp must be compiled for AVX-512 (the kernels are off)"
#endif

namespace av = metapref::detail::avx512;
using metapref::Rng;
using MatF = Eigen::MatrixXf;
using MatD = Eigen::MatrixXd;

namespace {

MatF randomF(Eigen::Index r, Eigen::Index c, Rng& rng) { return metapref::test::randomMatrix(r, c, rng).cast<float>(); }

// max |a - b| / (1 + max |b|), over sqrt(depth): float sums of `depth` products.
double scaledError(const MatF& a, const MatD& b, Eigen::Index depth) {
  return (a.cast<double>() - b).cwiseAbs().maxCoeff() / (1.0 + b.cwiseAbs().maxCoeff()) /
         std::sqrt(static_cast<double>(std::max<Eigen::Index>(depth, 1)));
}

}  // namespace

TEST_CASE("AVX-512 products C = start + sum A op(B) match double references on ragged shapes", "[nn][avx512]") {
  Rng rng(11);
  double worst = 0.0;
  for (int trial = 0; trial < 240; ++trial) {
    const Eigen::Index m = 1 + static_cast<Eigen::Index>(rng() % 130), n = 1 + static_cast<Eigen::Index>(rng() % 40);
    const Eigen::Index k = trial % 5 == 0 ? static_cast<Eigen::Index>(rng() % 20) : 1 + static_cast<Eigen::Index>(rng() % 600);
    const Eigen::Index pad = static_cast<Eigen::Index>(rng() % 3);  // C inside a taller matrix
    const MatF A = randomF(m, k, rng), B = randomF(k, n, rng), Bt = randomF(n, k, rng), A2 = randomF(m, k, rng);
    const MatF C0 = randomF(m + pad, n, rng);
    const Eigen::VectorXf bias = randomF(n, 1, rng).col(0);
    MatF C = C0;
    MatD ref = C0.cast<double>();
    auto block = ref.topRows(m);
    const auto start = static_cast<av::Start>(trial % 3);
    if (start == av::Start::Zero) block.setZero();
    if (start == av::Start::Bias) block = bias.cast<double>().transpose().replicate(m, 1);
    std::vector<Eigen::Index> strips;
    const av::Term nn{A.data(), m, B.data(), 1, k, k}, nt{A2.data(), m, Bt.data(), n, 1, k};
    const av::Term both[2] = {nn, nt};
    const int terms = trial % 4 == 3 ? 2 : 1;
    av::product(m, n, terms == 2 ? both : (trial % 2 ? &nt : &nn), terms, C.data(), m + pad, start, bias.data(),
                [&](long i0, long rows) {
                  strips.push_back(i0);
                  strips.push_back(rows);
                });
    if (terms == 2)
      block += A.cast<double>() * B.cast<double>() + A2.cast<double>() * Bt.cast<double>().transpose();
    else if (trial % 2)
      block += A2.cast<double>() * Bt.cast<double>().transpose();
    else
      block += A.cast<double>() * B.cast<double>();
    const double e = scaledError(C, ref, k);
    worst = std::max(worst, e);
    INFO("trial " << trial << ": m " << m << " n " << n << " k " << k << " start " << trial % 3 << " terms " << terms);
    REQUIRE(e < 2e-7);
    // Rows below the block are untouched, and the strips cover [0, m) in order.
    for (Eigen::Index i = m; i < m + pad; ++i) REQUIRE((C.row(i).array() == C0.row(i).array()).all());
    Eigen::Index next = 0;
    for (std::size_t s = 0; s < strips.size(); s += 2) {
      REQUIRE(strips[s] == next);
      // at least kStripRows rows (or all that are left), and less than kStripRows plus one tile
      REQUIRE(strips[s + 1] >= std::min<Eigen::Index>(av::kStripRows, m - next));
      REQUIRE(strips[s + 1] < av::kStripRows + 48);
      next += strips[s + 1];
    }
    REQUIRE(next == m);
  }
  WARN("worst scaled error " << worst);
}

TEST_CASE("AVX-512 products C (+)= sum A^T B match double references", "[nn][avx512]") {
  Rng rng(12);
  for (int trial = 0; trial < 160; ++trial) {
    const Eigen::Index m = 1 + static_cast<Eigen::Index>(rng() % 100), n = 1 + static_cast<Eigen::Index>(rng() % 30);
    // Depths across the 256-sample panel boundary, and zero.
    const Eigen::Index k = trial % 9 == 0 ? 0 : 1 + static_cast<Eigen::Index>(rng() % 700);
    const MatF A = randomF(k + 3, m, rng), B = randomF(k + 5, n, rng), A2 = randomF(k, m, rng), B2 = randomF(k, n, rng);
    const MatF C0 = randomF(m, n, rng);
    const bool accumulate = trial % 2 == 1, two = trial % 3 == 2;
    MatF C = C0;
    // Leading dimensions larger than the depth: A and B are the top k rows of taller matrices.
    const av::TransposedTerm t[2] = {{A.data(), k + 3, B.data(), k + 5}, {A2.data(), k, B2.data(), k}};
    av::productTransposedA(m, n, k, t, two ? 2 : 1, C.data(), m, accumulate ? av::Start::Load : av::Start::Zero);
    MatD ref = MatD::Zero(m, n);
    if (accumulate) ref = C0.cast<double>();
    ref += A.topRows(k).cast<double>().transpose() * B.topRows(k).cast<double>();
    if (two) ref += A2.cast<double>().transpose() * B2.cast<double>();
    INFO("trial " << trial << ": m " << m << " n " << n << " k " << k);
    REQUIRE(scaledError(C, ref, k) < 2e-7);
  }
}

TEST_CASE("AVX-512 16 x 16 register transpose is exact", "[nn][avx512]") {
  alignas(64) float in[256], out[256];
  for (int i = 0; i < 256; ++i) in[i] = static_cast<float>(i);
  __m512 r[16];
  for (int i = 0; i < 16; ++i) r[i] = _mm512_load_ps(in + 16 * i);
  av::transpose16(r);
  for (int i = 0; i < 16; ++i) _mm512_store_ps(out + 16 * i, r[i]);
  for (int i = 0; i < 16; ++i)
    for (int j = 0; j < 16; ++j) REQUIRE(out[16 * j + i] == in[16 * i + j]);
}

namespace {

// The float network (AVX-512 kernels, fused strips) against the double one (Eigen's products):
// outputs, gradients, input gradients and Hessian-vector products, writing and accumulating.
template <class Hidden>
void compareWithDouble(const std::vector<Eigen::Index>& sizes, Eigen::Index rows, Rng& rng) {
  metapref::nn::Mlp<float, Hidden, metapref::nn::Tanh> nf(sizes);
  metapref::nn::Mlp<double, Hidden, metapref::nn::Tanh> nd(sizes);
  const Eigen::VectorXd theta = 0.06 * metapref::test::randomMatrix(nd.numParams(), 1, rng).col(0);
  const Eigen::VectorXd v = metapref::test::randomMatrix(nd.numParams(), 1, rng).col(0);
  const MatD X = metapref::test::randomMatrix(rows, sizes.front(), rng);
  const MatD G = metapref::test::randomMatrix(rows, sizes.back(), rng);
  const Eigen::VectorXf thetaF = theta.cast<float>(), vF = v.cast<float>();
  const MatF XF = X.cast<float>(), GF = G.cast<float>();
  typename decltype(nf)::Workspace wf;
  typename decltype(nd)::Workspace wd;
  // The loss's curvature in Y: RG = 0.7 RY (a quadratic term in the outputs).
  auto curvD = [](const auto& RY, auto& RG) { RG = 0.7 * RY; };
  auto curvF = [](const auto& RY, auto& RG) { RG = 0.7f * RY; };
  for (int accumulate = 0; accumulate < 2; ++accumulate) {
    nd.forward(theta, X, wd);
    nf.forward(thetaF, XF, wf);
    const MatD yF = wf.output().template cast<double>();
    const double yErr = (yF - wd.output()).cwiseAbs().maxCoeff();
    Eigen::VectorXd gd(nd.numParams()), hd(nd.numParams());
    Eigen::VectorXf gf = Eigen::VectorXf::Constant(nf.numParams(), 0.25f), hf = gf;
    nd.backwardUnchecked(theta.data(), X, G, gd.data(), wd, true);
    nf.backwardUnchecked(thetaF.data(), XF, GF, gf.data(), wf, true, accumulate == 1);
    nd.hvpUnchecked(theta.data(), X, v.data(), hd.data(), wd, curvD);
    nf.hvpUnchecked(thetaF.data(), XF, vF.data(), hf.data(), wf, curvF, accumulate == 1);
    if (accumulate) {
      gd.array() += 0.25;
      hd.array() += 0.25;
    }
    INFO("sizes " << sizes.front() << "..." << sizes.back() << " rows " << rows << " accumulate " << accumulate);
    CHECK(yErr < 1e-5);
    CHECK(metapref::test::relativeError(gf.cast<double>(), gd) < 2e-5);
    CHECK(metapref::test::relativeError(hf.cast<double>(), hd) < 2e-5);
    const MatD dx = wd.inputGradient();
    const MatD dxF = wf.inputGradient().template cast<double>();
    CHECK((dxF - dx).norm() / std::max(dx.norm(), 1e-12) < 2e-5);
  }
}

}  // namespace

TEST_CASE("Float networks on AVX-512 kernels agree with the double-precision network", "[nn][avx512]") {
  Rng rng(13);
  for (Eigen::Index rows : {1, 15, 37, 400}) {
    compareWithDouble<metapref::nn::LeakyReLU>({43, 256, 256, 256, 1}, rows, rng);
    compareWithDouble<metapref::nn::Tanh>({7, 33, 17, 3}, rows, rng);  // f'' != 0 everywhere: strips, not fused
    compareWithDouble<metapref::nn::ReLU>({39, 64, 50, 4}, rows, rng);
    compareWithDouble<metapref::nn::Identity>({5, 20, 3}, rows, rng);
  }
}

// Adam's vector update (nn/detail/avx512_adam.hpp) against the same steps in double, over sizes
// that leave every tail length, and bit-identical whatever the thread split.
TEST_CASE("Adam's AVX-512 update matches a double reference and does not depend on threads", "[nn][avx512]") {
  Rng rng(41);
  const metapref::nn::Adam<float>::Options o{.learningRate = 1e-2, .beta1 = 0.9, .beta2 = 0.999, .epsilon = 1e-8};
  for (const Eigen::Index n : {1, 15, 16, 17, 100, 70001}) {
    const MatF g0 = randomF(n, 3, rng);  // three steps' gradients
    Eigen::VectorXf theta = randomF(n, 1, rng).col(0), theta2 = theta;
    Eigen::VectorXd thD = theta.cast<double>(), mD = Eigen::VectorXd::Zero(n), vD = Eigen::VectorXd::Zero(n);
    metapref::nn::Adam<float> one(o), two(o);
    for (int t = 1; t <= 3; ++t) {
      const Eigen::VectorXf g = g0.col(t - 1);
      one.step(theta, g, 1);
      two.step(theta2, g, 2);
      const double bc1 = 1.0 - std::pow(o.beta1, t), bc2 = 1.0 - std::pow(o.beta2, t);
      for (Eigen::Index i = 0; i < n; ++i) {
        const double gi = static_cast<double>(g(i));
        mD(i) = o.beta1 * mD(i) + (1.0 - o.beta1) * gi;
        vD(i) = o.beta2 * vD(i) + (1.0 - o.beta2) * gi * gi;
        thD(i) -= o.learningRate / bc1 * mD(i) / (std::sqrt(vD(i) / bc2) + o.epsilon);
      }
    }
    INFO("n = " << n);
    // Each step moves theta by at most about the learning rate; float rounding of that is ~1e-8.
    CHECK((theta.cast<double>() - thD).cwiseAbs().maxCoeff() < 1e-5);
    CHECK((one.firstMoment().cast<double>() - mD).cwiseAbs().maxCoeff() < 1e-6);
    CHECK((one.secondMoment().cast<double>() - vD).cwiseAbs().maxCoeff() < 1e-6);
    CHECK(theta == theta2);
    CHECK(one.firstMoment() == two.firstMoment());
    CHECK(one.secondMoment() == two.secondMoment());
  }
}
