// One soft actor-critic update (the PyTorch reference's case f): batch 512, float, observation 39,
// action 4, actor 39-256-256-256-8, twin critics 43-256-256-256-1, on 1 and 2 threads.
//
// GEMM work of one update, in forward-pass units F = 2 * 512 * (in*256 + 2*256*256 + 256*out):
// actor forward on s' and s (2 F_a), actor backward (2 F_a), target critics forward (2 F_q),
// critics forward + backward (6 F_q), critics forward + backward with input gradient for the actor
// loss (6 F_q): 4 F_a + 14 F_q, about 2.6 GFLOP.
#include <benchmark/benchmark.h>

#include <metapref/rl.hpp>

namespace {

constexpr Eigen::Index kObs = 39, kAct = 4, kBatch = 512;

double updateFlops() {
  auto forward = [](double in, double out) { return 2.0 * kBatch * (in * 256 + 2 * 256 * 256 + 256 * out); };
  return 4 * forward(kObs, 2 * kAct) + 14 * forward(kObs + kAct, 1);
}

void BM_sac_update(benchmark::State& state) {
  using namespace metapref;
  Rng rng(1);
  rl::Sac<float>::Options o;
  o.hidden = {256, 256, 256};
  o.batchSize = kBatch;
  o.threads = static_cast<int>(state.range(0));
  rl::Sac<float> sac(kObs, kAct, o, rng);
  rl::TransitionBatch<float> batch;
  batch.resize(kBatch, kObs, kAct);
  for (Eigen::Index j = 0; j < kObs; ++j)
    for (Eigen::Index i = 0; i < kBatch; ++i) {
      batch.observations(i, j) = static_cast<float>(normal(rng));
      batch.nextObservations(i, j) = static_cast<float>(normal(rng));
    }
  for (Eigen::Index j = 0; j < kAct; ++j)
    for (Eigen::Index i = 0; i < kBatch; ++i) batch.actions(i, j) = static_cast<float>(uniform(rng, -1, 1));
  for (Eigen::Index i = 0; i < kBatch; ++i) {
    batch.envRewards(i) = batch.rewards(i) = static_cast<float>(normal(rng));
    batch.terminated(i) = i % 50 == 0 ? 1.0f : 0.0f;
    batch.truncated(i) = 0.0f;
  }
  sac.update(batch, rng);  // sizes every workspace
  for (auto _ : state) {
    auto st = sac.update(batch, rng);
    benchmark::DoNotOptimize(st);
    benchmark::ClobberMemory();
  }
  state.counters["GFLOP/s"] =
      benchmark::Counter(updateFlops() * 1e-9 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["GFLOP"] = updateFlops() * 1e-9;
}

// PEBBLE's state-entropy reward on one batch (rl/state_entropy.hpp): n 512 rows against m 10240
// candidates drawn from 20000 held transitions, k 5, observation width d (39 and 4), on 1 and 2
// threads.  The product part is 2 n m d flops (0.41 GFLOP at d 39).
// Measured once beside a copy of the previous fill() (n x m matrix + nth_element per row) in one
// run, nice 19 on the loaded 2-core machine (load 4.5; noisy), medians of 5 repetitions, real / CPU
// ms: d 39: previous 128 / 84, this 15.8 / 10.3 (1 thread); d 4: previous 94 / 76, this 6.9 / 4.5.
void BM_StateEntropyFill(benchmark::State& state) {
  using namespace metapref;
  const Eigen::Index d = state.range(0);
  Rng rng(2);
  rl::ReplayBuffer<float> buffer(d, kAct, {.capacity = 20000});
  Eigen::VectorXd s(d), a = Eigen::VectorXd::Zero(kAct);
  for (int t = 0; t < 20000; ++t) {
    for (Eigen::Index j = 0; j < d; ++j) s(j) = normal(rng);
    buffer.add(s, a, 0.0, s, false, false);
  }
  rl::StateEntropyReward entropy({.k = 5, .candidates = 10240, .threads = static_cast<int>(state.range(1))});
  rl::TransitionBatch<float> batch;
  buffer.sample(kBatch, rng, batch);
  entropy.fill(buffer, batch, rng);  // sizes every workspace
  for (auto _ : state) {
    entropy.fill(buffer, batch, rng);
    benchmark::DoNotOptimize(batch.rewards.data());
    benchmark::ClobberMemory();
  }
}

}  // namespace

BENCHMARK(BM_sac_update)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_StateEntropyFill)
    ->ArgNames({"d", "threads"})
    ->Args({39, 1})
    ->Args({39, 2})
    ->Args({4, 1})
    ->Args({4, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
