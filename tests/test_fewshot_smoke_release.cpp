// Few-Shot smoke run on the point mass (Release only: the executable name ends in _release).
//
// A small reward model (2 x 64, E = 3) is meta-trained with second-order MAML on comparisons
// of the point mass's training goals, then Algorithm 1 runs twice on the held-out evaluation
// goal (-0.75, 0.8) with the same budget (36 queries, 6 per session), seed and SAC agent
// (2 x 64, batch 128): once with the few-shot adapter (reset to the meta-learned model and
// adapt) and once with PEBBLE (continual Adam from a random start).  Few-shot must end with the
// better evaluation return.
//
// Observed (Release, g++ 12, fixed seeds; identical for 1 and 2 threads): meta-training reaches a
// post-adaptation query accuracy of 0.91 on the validation goals; final evaluation return
// few-shot -79.3 (final goal distance 0.083) versus PEBBLE -130.8 (0.43).  36 s wall and 37 s CPU
// on 2 cores (230 s wall when the machine was shared at a load average of 10).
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

PreferenceRLOptions runOptions() {
  PreferenceRLOptions o;
  o.totalSteps = 12000;
  o.warmupSteps = 1000;
  o.sessionEvery = 1000;  // sessions at 1000, 2000, ..., 6000
  o.perSession = 6;
  o.budget = 36;
  o.segmentLength = 10;
  o.evalEvery = 4000;
  o.evalEpisodes = 5;
  o.checkpointEvery = 0;
  o.bufferCapacity = 12000;
  o.seed = 7;
  return o;
}

rl::Sac<float>::Options sacOptions() {
  rl::Sac<float>::Options o;
  o.hidden = {64, 64};
  o.batchSize = 128;  // one thread: fork-join costs more than these small products
  return o;
}

template <class Updater>
RunSummary runWith(Updater updater) {
  AnyEnvironment env = pointMass();
  env.setTask(makeTaskFamily("point_mass").evaluation);
  PreferenceRL<AnyEnvironment, Updater, Sampler, ScriptedTeacher> trainer(
      env, sacOptions(), std::move(updater), query::QuerySchedule<Sampler>(Sampler(query::PoolOptions{})),
      ScriptedTeacher{}, runOptions());
  return trainer.run();
}

}  // namespace

TEST_CASE("Few-shot PbRL beats PEBBLE on the point mass's held-out goal with the same 36 queries",
          "[fewshot][smoke][learning]") {
  const auto start = std::chrono::steady_clock::now();
  const TaskFamily family = makeTaskFamily("point_mass");
  const AnyEnvironment env = pointMass();
  Rng rng(2022);
  const TaskSet train = taskSet(env, family.train, 4000, 300, rng);
  const TaskSet valid = taskSet(env, family.validation, 4000, 200, rng);

  const Model model(Net({env.observationDim() + env.actionDim(), 64, 64, 1}), 3);
  MetaTrainer<Model> meta(model, Maml<SecondOrder, PerTensorLr>({.innerSteps = 2}, PerTensorLr({.initial = 1e-3})),
                          {.outerSteps = 300,
                           .evalEvery = 100,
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

  const RunSummary fewshot = runWith(FewShotAdapter<Model>::fromTrainer(meta));
  Rng init(99);
  const RunSummary pebble =
      runWith(ContinualAdam<Model>::fromRandom(model, init, {.maxEpochs = 5000}));
  const double seconds = secondsSince(start);
  INFO("few-shot: return " << fewshot.finalEval.meanReturn << ", success " << fewshot.finalEval.successRate
                           << ", distance " << fewshot.finalEval.finalGoalDistance);
  INFO("PEBBLE:   return " << pebble.finalEval.meanReturn << ", success " << pebble.finalEval.successRate
                           << ", distance " << pebble.finalEval.finalGoalDistance);
  INFO("total " << seconds << " s");
  WARN("few-shot smoke: few-shot return " << fewshot.finalEval.meanReturn << " vs PEBBLE "
                                          << pebble.finalEval.meanReturn << " (" << seconds << " s)");
  CHECK(fewshot.queriesAsked == 36);
  CHECK(pebble.queriesAsked == 36);
  CHECK(fewshot.finalEval.meanReturn > pebble.finalEval.meanReturn);
}
