// Few-Shot smoke run on the point mass (Release only: the executable name ends in _release).
//
// A small reward model (2 x 64, E = 3) is meta-trained with second-order MAML (1500 outer steps)
// on comparisons of the point mass's training goals (10000 random-action steps and 1000
// comparisons per goal), then Algorithm 1 runs on the held-out evaluation goal (-0.75, 0.8) with
// the same budget (36 queries, 6 per session every 1000 steps), SAC agent (2 x 64, batch 128)
// and 30000 steps: with the few-shot adapter (reset to the meta-learned model and adapt) and
// with PEBBLE (continual Adam from a random start), for four seeds.  Few-shot must end with the
// better mean evaluation return, and be better in at least two of the four seeds.
//
// A single seed is not enough: at this size one run's return is mostly the RL's noise.  The
// previous version of this test (300 outer steps on 4000 steps and 300 comparisons per goal,
// 12000 RL steps, seed 7 only) passed by luck: over six seeds few-shot was better in 3 of 6 with
// Eigen's products and 1 of 6 with the AVX-512 kernels, and SAC on the true reward itself ended
// near -105 there, no better than either.
//
// Observed (Release, g++ 12, fixed seeds; identical for 1 and 2 threads), final evaluation
// returns over seeds 7-10, few-shot vs PEBBLE:
//   AVX-512 kernels: -61.6 / -72.0, -91.9 / -103.5, -81.8 / -81.6, -55.9 / -63.9: means -72.8
//   vs -80.2, few-shot better in 3 of 4 (63 s wall on 2 cores);
//   Eigen's products (METAPREF_NO_AVX512_KERNELS=1): -65.7 / -68.6, -76.8 / -95.9,
//   -86.0 / -113.5, -46.8 / -65.5: means -68.8 vs -85.9, better in 4 of 4 (about 4 min).
// SAC on the true reward with the same agent ends at -53.0, -81.5, -79.9 and -42.6 (mean -64.3).
#include <catch2/catch.hpp>

#include <chrono>

#include <metapref/data.hpp>
#include <metapref/env.hpp>
#include <metapref/meta.hpp>
#include <metapref/query.hpp>
#include <metapref/teacher.hpp>
#include <metapref/trainer.hpp>

using namespace metapref;

namespace {

using Net = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>;
using Model = RewardModel<Net>;
using Sampler = query::DisagreementSampler;

constexpr int kEpisodeSteps = 300;

double secondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

AnyEnvironment pointMass() {
  PointMassOptions o;
  o.maxEpisodeSteps = kEpisodeSteps;
  return AnyEnvironment(PointMass(o));
}

TaskSet taskSet(const AnyEnvironment& env, const std::vector<Task>& tasks, std::int64_t steps, std::int64_t perTask,
                Rng& rng) {
  CollectOptions co;
  co.stepsPerTask = steps;
  co.threads = 2;
  const TransitionDataset ds = collectDataset(env, tasks, co, rng);
  ComparisonOptions cmp;
  cmp.perTask = perTask;
  cmp.segmentLength = 10;
  ScriptedTeacher oracle;
  TaskSet set;
  for (std::size_t k = 0; k < tasks.size(); ++k) set.add(tasks[k].toString(), makeComparisons(ds, k, cmp, oracle, rng));
  return set;
}

PreferenceRLOptions runOptions(std::uint64_t seed) {
  PreferenceRLOptions o;
  o.totalSteps = 30000;
  o.warmupSteps = 1000;
  o.sessionEvery = 1000;  // sessions at 1000, 2000, ..., 6000
  o.perSession = 6;
  o.budget = 36;
  o.segmentLength = 10;
  o.evalEvery = 10000;
  o.evalEpisodes = 5;
  o.checkpointEvery = 0;
  o.bufferCapacity = 12000;
  o.seed = seed;
  return o;
}

rl::Sac<float>::Options sacOptions() {
  rl::Sac<float>::Options o;
  o.hidden = {64, 64};
  o.batchSize = 128;  // one thread: fork-join costs more than these small products
  return o;
}

template <class Updater>
RunSummary runWith(Updater updater, std::uint64_t seed) {
  AnyEnvironment env = pointMass();
  env.setTask(makeTaskFamily("point_mass").evaluation);
  PreferenceRL<AnyEnvironment, Updater, Sampler, ScriptedTeacher> trainer(
      env, sacOptions(), std::move(updater), query::QuerySchedule<Sampler>(Sampler(query::PoolOptions{})),
      ScriptedTeacher{}, runOptions(seed));
  return trainer.run();
}

}  // namespace

TEST_CASE("Few-shot PbRL beats PEBBLE on the point mass's held-out goal with the same 36 queries",
          "[fewshot][smoke][learning]") {
  const auto start = std::chrono::steady_clock::now();
  const TaskFamily family = makeTaskFamily("point_mass");
  const AnyEnvironment env = pointMass();
  Rng rng(2022);
  const TaskSet train = taskSet(env, family.train, 10000, 1000, rng);
  const TaskSet valid = taskSet(env, family.validation, 4000, 200, rng);

  const Model model(Net({env.observationDim() + env.actionDim(), 64, 64, 1}), 3);
  MetaTrainer<Model> meta(model, Maml<SecondOrder, PerTensorLr>({.innerSteps = 2}, PerTensorLr({.initial = 1e-3})),
                          {.outerSteps = 1500,
                           .evalEvery = 500,
                           .validationBatches = 4,
                           .batches = {.tasksPerBatch = 4, .support = 24, .query = 24},
                           .outer = {.learningRate = 1e-3},
                           .threads = 2});
  meta.initialize(rng);
  const MetaTrainReport report = meta.train(train, valid, rng);
  REQUIRE_FALSE(report.diverged);
  const double metaSeconds = secondsSince(start);
  INFO("meta-training: validation loss " << report.validations.front().report.outerLoss << " -> "
                                         << report.best.outerLoss << ", post-adaptation query accuracy "
                                         << report.best.postAdaptQueryAccuracy << " (" << metaSeconds << " s)");
  CHECK(report.best.postAdaptQueryAccuracy > 0.8);

  // One RL run is mostly noise at this size (SAC on the true reward itself ends between -43 and
  // -82 over these seeds), so the claim is checked on the mean over four seeds, each seed giving
  // both methods the same agent, environment and query noise.
  double fewshotSum = 0.0, pebbleSum = 0.0;
  int fewshotWins = 0;
  const std::uint64_t seeds[] = {7, 8, 9, 10};
  for (const std::uint64_t seed : seeds) {
    const RunSummary fewshot = runWith(FewShotAdapter<Model>::fromTrainer(meta), seed);
    Rng init(99 + seed);
    const RunSummary pebble = runWith(ContinualAdam<Model>::fromRandom(model, init, {.maxEpochs = 5000}), seed);
    CHECK(fewshot.queriesAsked == 36);
    CHECK(pebble.queriesAsked == 36);
    WARN("few-shot smoke, seed " << seed << ": few-shot return " << fewshot.finalEval.meanReturn << " (distance "
                                 << fewshot.finalEval.finalGoalDistance << ") vs PEBBLE " << pebble.finalEval.meanReturn
                                 << " (distance " << pebble.finalEval.finalGoalDistance << ")");
    fewshotSum += fewshot.finalEval.meanReturn;
    pebbleSum += pebble.finalEval.meanReturn;
    fewshotWins += fewshot.finalEval.meanReturn > pebble.finalEval.meanReturn ? 1 : 0;
  }
  const double n = static_cast<double>(std::size(seeds));
  const double seconds = secondsSince(start);
  WARN("few-shot smoke: mean return few-shot " << fewshotSum / n << " vs PEBBLE " << pebbleSum / n << ", few-shot better in "
                                               << fewshotWins << " of " << n << " seeds (" << seconds << " s)");
  CHECK(fewshotSum / n > pebbleSum / n);
  CHECK(fewshotWins >= 2);
}
