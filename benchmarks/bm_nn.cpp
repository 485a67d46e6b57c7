// Google Benchmark: loss + gradient and Hessian-vector product of the paper-size reward model
// (E = 3 members, in 43 -> 256 -> 256 -> 256 -> 1, LeakyReLU/tanh, float) on 32 pairs of 25-step
// segments (1600 rows).  Counters report achieved GFLOP/s from the GEMM flop counts below.
#include <benchmark/benchmark.h>

#include <cstdlib>

#include <metapref/preference.hpp>

namespace {

using namespace metapref;

// GEMM flops of one member for N rows and layer sizes n_0..n_L (2 per multiply-add).
double forwardFlops(const std::vector<Eigen::Index>& n, double N) {
  double f = 0;
  for (std::size_t l = 0; l + 1 < n.size(); ++l) f += 2.0 * N * static_cast<double>(n[l] * n[l + 1]);
  return f;
}
// Backward: weight gradients of every layer + input gradients of every layer but the first.
double backwardFlops(const std::vector<Eigen::Index>& n, double N) {
  double f = forwardFlops(n, N);
  for (std::size_t l = 1; l + 1 < n.size(); ++l) f += 2.0 * N * static_cast<double>(n[l] * n[l + 1]);
  return f;
}
// R-pass after a gradient: R-forward (2 products per layer but the first) + R-backward
// (2 for the weight part per layer but the first, 1 for the first; 2 for R{dA} per layer but the first).
double hvpFlops(const std::vector<Eigen::Index>& n, double N) {
  double f = 0;
  for (std::size_t l = 0; l + 1 < n.size(); ++l) {
    const double m = 2.0 * N * static_cast<double>(n[l] * n[l + 1]);
    f += (l == 0 ? 1 : 2) * m;  // R-forward
    f += (l == 0 ? 1 : 2) * m;  // R-backward weights
    if (l > 0) f += 2 * m;      // R{dA_{l-1}}
  }
  return f;
}

struct Setup {
  RewardModel<> model;
  Eigen::VectorXf theta, grad, v, hv;
  PreferenceBatch<float> batch;
  RewardModel<>::Workspace ws;
  std::vector<Eigen::Index> sizes;
  Setup(Eigen::Index din, int threads, int pairs = 32, Eigen::Index k = 25) : model(RewardModel<>::paper(din)) {
    model.setThreads(threads);
    if (const char* c = std::getenv("METAPREF_BENCH_CHUNK_ROWS")) model.setChunkRows(std::atol(c));
    Rng rng(1);
    theta = model.initialParameters(rng);
    grad.resize(model.numParams());
    hv.resize(model.numParams());
    v.resize(model.numParams());
    for (Eigen::Index i = 0; i < v.size(); ++i) v(i) = static_cast<float>(normal(rng));
    Eigen::MatrixXf X(2 * pairs * k, din);
    for (Eigen::Index j = 0; j < X.cols(); ++j)
      for (Eigen::Index i = 0; i < X.rows(); ++i) X(i, j) = static_cast<float>(normal(rng));
    std::vector<Label> labels;
    for (int b = 0; b < pairs; ++b) labels.push_back(uniformIndex(rng, 2) ? Label::SecondPreferred : Label::FirstPreferred);
    batch = PreferenceBatch<float>(X, labels, k);
    sizes = model.net().sizes();
  }
};

void BM_loss_gradient(benchmark::State& state) {
  Setup s(state.range(0), static_cast<int>(state.range(1)));
  for (auto _ : state) {
    benchmark::DoNotOptimize(s.model.lossAndGradient(s.theta, s.batch, s.grad, s.ws));
    benchmark::ClobberMemory();
  }
  const double N = static_cast<double>(s.batch.rows()), E = 3;
  state.counters["GFLOP/s"] = benchmark::Counter(
      E * (forwardFlops(s.sizes, N) + backwardFlops(s.sizes, N)) * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_hvp_after_gradient(benchmark::State& state) {
  Setup s(state.range(0), static_cast<int>(state.range(1)));
  s.model.lossAndGradient(s.theta, s.batch, s.grad, s.ws);
  for (auto _ : state) {
    s.model.hessianVectorProductAfterGradient(s.theta, s.batch, s.v, s.hv, s.ws);
    benchmark::DoNotOptimize(s.hv.data());
    benchmark::ClobberMemory();
  }
  const double N = static_cast<double>(s.batch.rows()), E = 3;
  state.counters["GFLOP/s"] = benchmark::Counter(E * hvpFlops(s.sizes, N) * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_gradient_and_hvp(benchmark::State& state) {
  Setup s(state.range(0), static_cast<int>(state.range(1)));
  for (auto _ : state) {
    s.model.hessianVectorProduct(s.theta, s.batch, s.v, s.hv, s.ws, s.grad);
    benchmark::DoNotOptimize(s.hv.data());
    benchmark::ClobberMemory();
  }
  const double N = static_cast<double>(s.batch.rows()), E = 3;
  state.counters["GFLOP/s"] = benchmark::Counter(
      E * (forwardFlops(s.sizes, N) + backwardFlops(s.sizes, N) + hvpFlops(s.sizes, N)) * 1e-9,
      benchmark::Counter::kIsIterationInvariantRate);
}

}  // namespace

BENCHMARK(BM_loss_gradient)->ArgNames({"d_in", "threads"})->ArgsProduct({{43}, {1, 2}})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_hvp_after_gradient)->ArgNames({"d_in", "threads"})->ArgsProduct({{43}, {1, 2}})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_gradient_and_hvp)->ArgNames({"d_in", "threads"})->ArgsProduct({{43}, {1, 2}})->Unit(benchmark::kMillisecond)->UseRealTime();
