// Benchmarks of the meta-learning workloads on the paper's reward model (RewardModel<>::paper:
// d_in -> 256 -> 256 -> 256 -> 1, LeakyReLU(0.01)/tanh, E = 3, float), with random data as in
// ../shared/baselines/torch_maml_bench.py (standard-normal inputs, random labels, 25-step segments):
//   BM_forward        (a) ensemble forward + loss on 32 pairs
//   BM_inner_step     (b) loss + gradient + SGD update with per-tensor rates on 32 pairs
//   BM_adaptation_40  (c) a whole online adaptation: 40 steps over 200 pairs used whole, from a
//                         copy of the meta-parameters each repetition (FewShotAdapter)
//   BM_outer_2nd_k1/k2 (d) one second-order outer step, 4 tasks, 32/32, with the outer Adam step
//   BM_outer_1st_k1   (e) the same, first order
// Arguments: (d_in, threads).  Threads are member-parallel for (a)-(c), task-parallel for (d)-(e).
//
// GFLOP/s counts only the GEMM flops, from the layer sizes: with u_l = 2 N in_l out_l E for
// layer l on N rows, forward = sum_l u_l; forward + backward = 2 u_0 + 3 sum_{l>0} u_l (the input
// gradient of layer 0 is not needed); an R-operator Hessian-vector product after them =
// 2 u_0 + 6 sum_{l>0} u_l.  At d_in 43 this gives (a) 1.37, (b) 3.99, (c) 998, (d) 63.0,
// (d, K = 2) 110, (e) 31.9 GFLOP, the PyTorch reference's counts.
//
// Run: bm_meta --benchmark_format=json
#include <benchmark/benchmark.h>

#include <vector>

#include <metapref/meta.hpp>
#include <metapref/preference.hpp>

namespace {

using namespace metapref;
using Model = RewardModel<>;
using Vec = Model::Vector;
using Mat = Model::Matrix;
constexpr Eigen::Index kSeg = 25;

enum class Pass { Forward, ForwardBackward, Hvp };

// GEMM flops of one pass of the ensemble on `rows` rows.
double gemmFlops(const Model& m, double rows, Pass pass) {
  const auto& sizes = m.net().sizes();
  double total = 0.0;
  for (std::size_t l = 0; l + 1 < sizes.size(); ++l) {
    const double u = 2.0 * rows * static_cast<double>(sizes[l] * sizes[l + 1]) * static_cast<double>(m.members());
    const double times = pass == Pass::Forward ? 1.0 : (pass == Pass::ForwardBackward ? (l == 0 ? 2.0 : 3.0)
                                                                                      : (l == 0 ? 2.0 : 6.0));
    total += u * times;
  }
  return total;
}

PreferenceBatch<float> randomBatch(Eigen::Index pairs, Eigen::Index dIn, Rng& rng) {
  Mat X(2 * pairs * kSeg, dIn);
  for (Eigen::Index j = 0; j < X.cols(); ++j)
    for (Eigen::Index i = 0; i < X.rows(); ++i) X(i, j) = static_cast<float>(normal(rng));
  std::vector<Label> labels(static_cast<std::size_t>(pairs));
  for (auto& y : labels) y = uniform01(rng) < 0.5 ? Label::FirstPreferred : Label::SecondPreferred;
  return PreferenceBatch<float>(std::move(X), std::move(labels), kSeg);
}

std::vector<Comparison> randomComparisons(int pairs, Eigen::Index dIn, Rng& rng) {
  std::vector<Comparison> out(static_cast<std::size_t>(pairs));
  for (auto& c : out) {
    for (Segment* s : {&c.first, &c.second}) {
      s->observations.resize(kSeg, dIn - 1);
      s->actions.resize(kSeg, 1);
      for (Eigen::Index j = 0; j < dIn - 1; ++j)
        for (Eigen::Index i = 0; i < kSeg; ++i) s->observations(i, j) = normal(rng);
      for (Eigen::Index i = 0; i < kSeg; ++i) s->actions(i, 0) = normal(rng);
    }
    c.label = uniform01(rng) < 0.5 ? Label::FirstPreferred : Label::SecondPreferred;
  }
  return out;
}

void setFlops(benchmark::State& state, double flops) {
  state.counters["GFLOP"] = flops * 1e-9;
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate,
                                                 benchmark::Counter::kIs1000);
}

void BM_forward(benchmark::State& state) {
  const auto dIn = state.range(0);
  Rng rng(1);
  Model model = Model::paper(dIn);
  model.setThreads(static_cast<int>(state.range(1)));
  const Vec theta = model.initialParameters(rng);
  const auto batch = randomBatch(32, dIn, rng);
  Model::Workspace ws;
  model.loss(theta, batch, ws);  // warm-up: sizes (and faults in) every workspace buffer
  for (auto _ : state) {
    double loss = model.loss(theta, batch, ws);
    benchmark::DoNotOptimize(loss);
  }
  setFlops(state, gemmFlops(model, static_cast<double>(batch.rows()), Pass::Forward));
}

void BM_inner_step(benchmark::State& state) {
  const auto dIn = state.range(0);
  Rng rng(2);
  Model model = Model::paper(dIn);
  model.setThreads(static_cast<int>(state.range(1)));
  Vec theta = model.initialParameters(rng), grad(model.numParams());
  const auto batch = randomBatch(32, dIn, rng);
  const PerTensorLr policy;
  const RateLayout layout = RateLayout::of(model, 1);
  const Vec rates = Vec::Constant(policy.numRates(layout), 1e-3f);
  Model::Workspace ws;
  model.lossAndGradientUnchecked(theta.data(), batch, grad.data(), ws);  // warm-up
  for (auto _ : state) {
    model.lossAndGradientUnchecked(theta.data(), batch, grad.data(), ws);
    detail::innerStep(policy, layout, 0, rates.data(), theta.data(), grad.data(), theta.data());
    benchmark::ClobberMemory();
  }
  setFlops(state, gemmFlops(model, static_cast<double>(batch.rows()), Pass::ForwardBackward));
}

void BM_adaptation_40(benchmark::State& state) {
  const auto dIn = state.range(0);
  Rng rng(3);
  Model model = Model::paper(dIn);
  const Vec theta = model.initialParameters(rng);
  const auto labels = randomComparisons(200, dIn, rng);
  const PerTensorLr policy;
  const Vec rates = Vec::Constant(policy.numRates(RateLayout::of(model, 1)), 1e-3f);
  // 40 epochs of one 200-pair minibatch; the target 1.0 is never reached on random labels.
  FewShotAdapter<Model> adapter(model, theta, policy, rates, 1,
                                {.minibatch = 200,
                                 .targetAccuracy = 1.0,
                                 .epochsBeforeFallback = 40,
                                 .maxEpochs = 40,
                                 .threads = static_cast<int>(state.range(1))});
  adapter.update(labels, rng);  // warm-up
  for (auto _ : state) {
    const UpdateReport r = adapter.update(labels, rng);  // resets to the meta-parameters first
    if (r.epochs != 40) state.SkipWithError("the adaptation stopped early");
    benchmark::DoNotOptimize(r);
  }
  setFlops(state, 40.0 * gemmFlops(model, 200.0 * 2 * kSeg, Pass::ForwardBackward));
}

template <class Learner>
void outerStep(benchmark::State& state, int K, bool secondOrder) {
  const auto dIn = state.range(0);
  Rng rng(4);
  Model model = Model::paper(dIn);
  MetaTrainer<Model, Learner> trainer(model, Learner({.innerSteps = K}),
                                      {.threads = static_cast<int>(state.range(1))});
  trainer.initialize(rng);
  std::vector<TaskBatch<float>> tasks(4);
  for (std::size_t t = 0; t < tasks.size(); ++t) {
    tasks[t].support = randomBatch(32, dIn, rng);
    tasks[t].query = randomBatch(32, dIn, rng);
    tasks[t].task = t;
  }
  trainer.step(tasks);  // warm-up: the meta-batch's workspaces are large (fresh pages fault)
  for (auto _ : state) {
    double loss = trainer.step(tasks);
    benchmark::DoNotOptimize(loss);
  }
  const double rows = 2.0 * 32 * kSeg;
  const double perTask = K * gemmFlops(model, rows, Pass::ForwardBackward) +
                         gemmFlops(model, rows, Pass::ForwardBackward) +
                         (secondOrder ? K * gemmFlops(model, rows, Pass::Hvp) : 0.0);
  setFlops(state, 4.0 * perTask);
}

void BM_outer_2nd_k1(benchmark::State& state) { outerStep<Maml<SecondOrder, PerTensorLr>>(state, 1, true); }
void BM_outer_2nd_k2(benchmark::State& state) { outerStep<Maml<SecondOrder, PerTensorLr>>(state, 2, true); }
void BM_outer_1st_k1(benchmark::State& state) { outerStep<Maml<FirstOrder, PerTensorLr>>(state, 1, false); }

void args(benchmark::internal::Benchmark* b) {
  b->ArgNames({"d_in", "threads"})->ArgsProduct({{6, 43}, {1, 2}})->UseRealTime()->Unit(benchmark::kMillisecond);
}

}  // namespace

BENCHMARK(BM_forward)->Apply(args);
BENCHMARK(BM_inner_step)->Apply(args);
BENCHMARK(BM_adaptation_40)->Apply(args);
BENCHMARK(BM_outer_2nd_k1)->Apply(args);
BENCHMARK(BM_outer_2nd_k2)->Apply(args);
BENCHMARK(BM_outer_1st_k1)->Apply(args);
