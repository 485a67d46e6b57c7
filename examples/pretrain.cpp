/**
 * @file examples/pretrain.cpp
 * @brief Meta-trains a reward model for a task family (MAML, second order) and writes the
 *        checkpoint that fewshot_pbrl reads.  MIT License.
 *
 *   pretrain --env NAME --out FILE [--seed N] [--outer-steps N] [--train-tasks N] [--train-goals A,B,...]
 *            [--data behaviour|sac] [--steps-per-task N] [--mix U,S,C] [--noise SIGMA]
 *            [--sac-warmup N] [--sac-hidden H1,...] [--sac-batch-size B] [--episode-steps N]
 *            [--comparisons-per-task N] [--validation-comparisons N] [--segment-length K]
 *            [--reward-hidden H1,H2,...] [--ensemble E] [--inner-steps K] [--inner-lr A] [--positive-rates]
 *            [--outer-lr LR] [--tasks-per-batch T] [--support S] [--query Q]
 *            [--eval-every N] [--validation-batches N] [--threads N]
 *
 * Steps:
 *  1. offline data for the family's training and validation tasks (TaskFamily::train, or the
 *     goals of --train-goals instead, and ::validation): either behaviour-policy rollouts (--data behaviour: uniform random, the
 *     task's scripted expert and the other tasks' experts with Gaussian noise, weighed by --mix)
 *     or the replay data of one SAC agent per task trained on its true reward (--data sac, the
 *     paper's cheetah data, data/sac_data.hpp);
 *  2. artificial comparisons per task: random pairs of segments labelled by the authors' oracle
 *     (ScriptedTeacher, 0.99-discounted true returns);
 *  3. MAML with the exact second-order meta-gradient, K = 2 inner steps, one learned inner rate
 *     per parameter tensor (initially 1e-3; signed as the authors', or with --positive-rates
 *     a = exp(rho), which cannot turn negative), one outer Adam (1e-4) over weights and rates,
 *     meta-batches of 4 tasks; every --eval-every steps the validation outer loss is measured on
 *     fixed validation meta-batches and the best parameters are kept;
 *  4. the best-validation parameters and rates are written atomically to --out; the checkpoint
 *     records the task family (fewshot_pbrl refuses a checkpoint of another family), and a
 *     sidecar FILE.json holds the run's settings and validation result for people.
 *
 * Defaults.  Everything that depends on the family comes from its FamilyDefaults in the
 * registry (envs/any_environment.hpp: the paper's and the authors' settings, e.g. segments of
 * 10 steps for the DM Control tasks and 25 for cheetah and Panda, uniform random data for point
 * mass, reacher and reach, the expert mix for push, SAC replay data for the cheetah); a flag
 * given on the command line overrides it, and --help lists the value per family.  The reward
 * model is the paper's (3 x 256 LeakyReLU(0.01), tanh output, E = 3).  The number of outer
 * steps is NOT the paper's 100000: the default (1000) is sized so that `pretrain --env
 * point_mass` finishes in a few minutes on 2 cores; pass --outer-steps 100000 for the paper's
 * run.  The cheetah's SAC data is the expensive part (see FamilyDefaults::cheetahVelocity).
 *
 * Progress goes to stderr: one line per SAC-trained task, one line per validation (outer step,
 * train and validation outer loss, pre-adaptation support accuracy and post-adaptation query
 * accuracy), and on a terminal a carriage-return line between validations.  Bad arguments
 * print one line naming the argument and exit with code 2; run-time failures exit with code 1.
 */
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <metapref/data.hpp>
#include <metapref/data/sac_data.hpp>
#include <metapref/env.hpp>
#include <metapref/meta.hpp>
#include <metapref/teacher.hpp>

#include "program_support.hpp"

namespace {
using namespace program;

using Model = metapref::RewardModel<>;
using Learner = metapref::Maml<metapref::SecondOrder, metapref::PerTensorLr>;
using Trainer = metapref::MetaTrainer<Model, Learner>;

// Flags marked (family) take their default from the family's FamilyDefaults unless given.
struct Args {
  std::string env;
  std::filesystem::path out;
  std::uint64_t seed = 0;
  std::int64_t outerSteps = 1000;
  std::int64_t trainTasks = 0;             // 0: all
  std::vector<double> trainGoals;          // replaces the family's training tasks (flattened)
  std::string data;                        // (family) behaviour | sac
  std::int64_t stepsPerTask = 0;           // (family)
  std::int64_t comparisonsPerTask = 0;     // (family)
  std::int64_t validationComparisons = 0;  // (family)
  int segmentLength = 0;                   // (family)
  std::vector<double> mix;                 // (family)
  double noise = 0.0;                      // (family)
  std::int64_t sacWarmup = 0;              // (family)
  std::vector<Eigen::Index> sacHidden;     // (family)
  Eigen::Index sacBatchSize = 512;
  int episodeSteps = 0;
  std::vector<Eigen::Index> rewardHidden{256, 256, 256};
  int ensemble = 3;
  int innerSteps = 2;
  double innerLr = 1e-3;
  bool positiveRates = false;  // a = exp(rho): rates that cannot turn negative
  double outerLr = 1e-4;
  int tasksPerBatch = 4;
  int support = 0;            // (family)
  int query = 0;              // (family)
  int evalEvery = 0;          // (family)
  int validationBatches = 0;  // (family)
  int threads = 1;
};

//! Fills the (family) fields that were not given on the command line.
void applyFamilyDefaults(Args& a, const CLI::App& app, const metapref::FamilyDefaults& d) {
  auto unset = [&](const char* flag) { return app.count(flag) == 0; };
  if (unset("--data")) a.data = d.data == metapref::OfflineData::SacReplay ? "sac" : "behaviour";
  if (unset("--steps-per-task")) a.stepsPerTask = d.stepsPerTask;
  if (unset("--comparisons-per-task")) a.comparisonsPerTask = d.comparisonsPerTask;
  if (unset("--validation-comparisons")) a.validationComparisons = d.validationComparisons;
  if (unset("--segment-length")) a.segmentLength = d.segmentLength;
  if (unset("--mix")) a.mix = {d.uniformWeight, d.scriptedWeight, d.crossTaskWeight};
  if (unset("--noise")) a.noise = d.actionNoise;
  if (unset("--sac-warmup")) a.sacWarmup = d.sacWarmupSteps;
  if (unset("--sac-hidden")) a.sacHidden = d.sacHidden;
  if (unset("--support")) a.support = d.support;
  if (unset("--query")) a.query = d.query;
  if (unset("--eval-every")) a.evalEvery = d.metaEvalEvery;
  if (unset("--validation-batches")) a.validationBatches = d.validationBatches;
}

// Moves the comparisons of tasks [first, first + count) into a TaskSet (no second copy).
metapref::TaskSet taskSet(std::vector<std::vector<metapref::Comparison>>& comparisons, std::size_t first,
                          std::size_t count, const std::vector<metapref::Task>& tasks) {
  metapref::TaskSet set;
  for (std::size_t k = first; k < first + count; ++k) set.add(tasks[k].toString(), std::move(comparisons[k]));
  return set;
}

// Progress on stderr: one line per validation; on a terminal also a carriage-return line.
struct Progress {
  Trainer* trainer = nullptr;
  const metapref::TaskSet* train = nullptr;
  std::vector<std::vector<metapref::TaskBatch<float>>> trainBatches;  // fixed, for train metrics
  std::int64_t total = 0;
  bool tty = false;
  double runningLoss = 0.0;
  int runningCount = 0;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();

  double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  void onOuterStep(const Trainer&, std::int64_t step, double loss) {
    runningLoss += loss;
    ++runningCount;
    if (tty && step % 10 == 0)
      std::cerr << "\rpretrain: outer step " << step << "/" << total << "  train loss (running) "
                << fixed(runningLoss / runningCount, 4) << "  " << fixed(seconds(), 0) << " s   " << std::flush;
  }
  void onValidation(const Trainer&, std::int64_t step, const metapref::ValidationReport& v) {
    const metapref::ValidationReport t = trainer->evaluate(trainBatches);
    if (tty) std::cerr << "\r\033[K";
    std::cerr << "pretrain: outer step " << step << "/" << total << "  train loss " << fixed(t.outerLoss, 4)
              << " acc pre " << fixed(t.preAdaptSupportAccuracy, 3) << " post " << fixed(t.postAdaptQueryAccuracy, 3)
              << "  valid loss " << fixed(v.outerLoss, 4) << " acc pre " << fixed(v.preAdaptSupportAccuracy, 3)
              << " post " << fixed(v.postAdaptQueryAccuracy, 3) << "  " << fixed(seconds(), 1) << " s\n";
    runningLoss = 0.0;
    runningCount = 0;
  }
};

//! SAC replay data per task (as collectSacDataset, which it matches exactly), one line per task.
metapref::TransitionDataset sacData(const metapref::AnyEnvironment& env, const std::vector<metapref::Task>& tasks,
                                    const metapref::SacDataOptions& o, metapref::Rng& rng,
                                    std::chrono::steady_clock::time_point start) {
  using namespace metapref;
  std::vector<std::uint64_t> seeds(tasks.size());
  for (auto& s : seeds) s = rng();  // one draw per task, in order (collectSacDataset's seeding)
  std::vector<TaskData> data(tasks.size());
  std::mutex print;
  int done = 0;
  parallelFor(static_cast<int>(tasks.size()), o.threads, [&](int k) {
    const auto i = static_cast<std::size_t>(k);
    AnyEnvironment local = env;
    Rng g(seeds[i]);
    SacTaskReport rep;
    data[i] = collectSacTask(local, tasks[i], o, g, &rep);
    const std::lock_guard<std::mutex> lock(print);
    ++done;
    double last = 0.0;
    const std::size_t n = std::min<std::size_t>(3, rep.episodeReturns.size());
    for (std::size_t j = rep.episodeReturns.size() - n; j < rep.episodeReturns.size(); ++j)
      last += rep.episodeReturns[j] / static_cast<double>(n);
    std::cerr << "pretrain: SAC data " << done << "/" << tasks.size() << ": task " << tasks[i].toString() << ", "
              << rep.episodeReturns.size() << " episodes, "
              << (n ? "mean return of the last " + std::to_string(n) + " " + fixed(last, 1) : std::string("none ended"))
              << ", " << rep.updates << " updates ("
              << fixed(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 1) << " s)\n";
  });
  TransitionDataset ds(std::string(env.name()), env.observationDim(), env.actionDim());
  for (auto& d : data) ds.addTask(std::move(d));
  return ds;
}

int run(const Args& a) {
  using namespace metapref;
  const auto wallStart = std::chrono::steady_clock::now();
  const EnvironmentRegistry registry = EnvironmentRegistry::builtin();
  const AnyEnvironment env = registry.make(a.env, {.maxEpisodeSteps = a.episodeSteps});
  const TaskFamily family = registry.family(a.env);
  if (a.trainTasks > static_cast<std::int64_t>(family.train.size()))
    throw BadArgument("--train-tasks: expected <= " + std::to_string(family.train.size()) + " (training tasks of " +
                      a.env + "), got " + std::to_string(a.trainTasks));
  // Training tasks (the first --train-tasks), then the validation tasks that are not training tasks.
  std::vector<Task> tasks = family.train;
  if (!a.trainGoals.empty()) {  // --train-goals: the user's training tasks instead of the family's
    const std::size_t arity = family.evaluation.size();
    if (a.trainGoals.size() % arity != 0)
      throw BadArgument("--train-goals: expected a multiple of " + std::to_string(arity) + " numbers for " + a.env +
                        " (" + std::to_string(arity) + " per goal), got " + std::to_string(a.trainGoals.size()));
    if (a.trainTasks > 0) throw BadArgument("--train-goals: expected no --train-tasks with it");
    tasks.clear();
    AnyEnvironment probe = env;
    for (std::size_t i = 0; i < a.trainGoals.size(); i += arity) {
      Task t(std::vector<double>(a.trainGoals.begin() + static_cast<std::ptrdiff_t>(i),
                                 a.trainGoals.begin() + static_cast<std::ptrdiff_t>(i + arity)));
      try {
        probe.setTask(t);
      } catch (const Error& e) {
        throw BadArgument("--train-goals: goal " + t.toString() + ": " + dynamic_cast<const std::exception&>(e).what());
      }
      tasks.push_back(std::move(t));
    }
  }
  if (a.trainTasks > 0) tasks.resize(static_cast<std::size_t>(a.trainTasks));
  const std::size_t nTrain = tasks.size();
  const std::vector<Task> trainedGoals = tasks;
  std::size_t nValid = 0;
  for (const Task& t : family.validation) {
    bool dup = false;
    // (against the tasks actually trained on with --train-goals, else the family's full list)
    const auto& trained = a.trainGoals.empty() ? family.train : trainedGoals;
    for (const Task& u : trained) dup = dup || u == t;
    if (!dup) {
      tasks.push_back(t);
      ++nValid;
    }
  }
  const bool sac = a.data == "sac";

  CollectOptions co;
  co.stepsPerTask = a.stepsPerTask;
  co.uniformWeight = a.mix[0];
  co.scriptedWeight = a.mix[1];
  co.crossTaskWeight = a.mix[2];
  co.actionNoise = a.noise;
  co.threads = a.threads;
  try {
    co.validate();
  } catch (const InvalidArgument& e) {
    throw BadArgument(std::string("--mix: ") + e.what());
  }
  if (!sac && (a.mix[1] > 0 || a.mix[2] > 0) && !env.hasScriptedAction())
    throw BadArgument("--mix: " + a.env + " has no scripted expert, expected scripted and cross-task weights 0, got " +
                      fixed(a.mix[1], 3) + "," + fixed(a.mix[2], 3) + " (or use --data sac)");
  SacDataOptions so;
  so.stepsPerTask = a.stepsPerTask;
  so.warmupSteps = a.sacWarmup;
  so.sac.hidden = a.sacHidden;
  so.sac.batchSize = a.sacBatchSize;
  so.threads = a.threads;
  try {
    so.validate();
  } catch (const InvalidArgument& e) {
    throw BadArgument(std::string("--sac-hidden / --sac-batch-size: ") + e.what());
  }

  // Architecture and meta-learner (validated before any work).
  std::vector<Eigen::Index> sizes{env.observationDim() + env.actionDim()};
  sizes.insert(sizes.end(), a.rewardHidden.begin(), a.rewardHidden.end());
  sizes.push_back(1);
  const Model model(Model::Network(sizes), a.ensemble);
  Trainer::Options to;
  to.outerSteps = a.outerSteps;
  to.evalEvery = a.evalEvery;
  to.validationBatches = a.validationBatches;
  to.batches = {.tasksPerBatch = a.tasksPerBatch, .support = a.support, .query = a.query};
  to.outer = {.learningRate = a.outerLr};
  to.threads = a.threads;
  if (static_cast<std::size_t>(a.tasksPerBatch) > nTrain)
    throw BadArgument("--tasks-per-batch: expected <= " + std::to_string(nTrain) + " (training tasks of " + a.env +
                      "), got " + std::to_string(a.tasksPerBatch));
  if (a.support + a.query > a.comparisonsPerTask)
    throw BadArgument("--comparisons-per-task: expected >= support + query = " + std::to_string(a.support + a.query) +
                      ", got " + std::to_string(a.comparisonsPerTask));
  if (nValid > 0 && a.support + a.query > a.validationComparisons)
    throw BadArgument("--validation-comparisons: expected >= support + query = " +
                      std::to_string(a.support + a.query) + ", got " + std::to_string(a.validationComparisons));
  if (a.segmentLength > a.stepsPerTask)
    throw BadArgument("--segment-length: expected <= --steps-per-task = " + std::to_string(a.stepsPerTask) +
                      ", got " + std::to_string(a.segmentLength));
  // The output folder must be writable before minutes of work, not after.
  if (a.out.empty() || std::filesystem::is_directory(a.out))
    throw BadArgument("--out: expected a file name, got `" + a.out.string() + "`");
  try {
    if (a.out.has_parent_path()) std::filesystem::create_directories(a.out.parent_path());
  } catch (const std::filesystem::filesystem_error& e) {
    throw BadArgument("--out: cannot create the folder of `" + a.out.string() + "` (" + e.code().message() + ")");
  }
  if (a.positiveRates && !(a.innerLr > 0.0))
    throw BadArgument("--inner-lr: expected > 0 with --positive-rates (a = exp(rho)), got " + numText(a.innerLr));
  const PerTensorLr innerLr({.initial = a.innerLr, .positive = a.positiveRates});
  Trainer trainer(model, Learner({.innerSteps = a.innerSteps}, innerLr), to);

  std::cerr << "pretrain: env " << a.env << ", " << nTrain << " training and " << nValid
            << " validation tasks, seed " << a.seed << "; collecting " << a.stepsPerTask << " transitions per task "
            << (sac ? "as SAC replay data (" + std::to_string(a.sacWarmup) + " random steps, SAC " +
                          listText(a.sacHidden) + ")"
                    : "from behaviour policies (mix " + fixed(a.mix[0], 2) + "," + fixed(a.mix[1], 2) + "," +
                          fixed(a.mix[2], 2) + ", noise " + fixed(a.noise, 2) + ")")
            << ", segments of " << a.segmentLength << " steps\n";
  Rng rng(a.seed);
  const TransitionDataset ds = sac ? sacData(env, tasks, so, rng, wallStart) : collectDataset(env, tasks, co, rng);
  ScriptedTeacher oracle;  // the authors' oracle: 0.99-discounted true returns
  std::vector<std::vector<Comparison>> comparisons(tasks.size());
  for (std::size_t k = 0; k < tasks.size(); ++k) {
    ComparisonOptions cmp;
    cmp.perTask = k < nTrain ? a.comparisonsPerTask : a.validationComparisons;
    cmp.segmentLength = a.segmentLength;
    comparisons[k] = makeComparisons(ds, k, cmp, oracle, rng);
  }
  const std::size_t transitions = ds.transitionCount();
  const TaskSet train = taskSet(comparisons, 0, nTrain, tasks);
  const TaskSet valid = taskSet(comparisons, nTrain, nValid, tasks);
  std::cerr << "pretrain: " << transitions << " transitions, comparisons " << a.comparisonsPerTask
            << " per training task and " << (nValid ? a.validationComparisons : 0) << " per validation task ("
            << fixed(std::chrono::duration<double>(std::chrono::steady_clock::now() - wallStart).count(), 1)
            << " s); meta-training " << a.outerSteps << " outer steps\n";

  trainer.initialize(rng);
  Progress progress;
  progress.trainer = &trainer;
  progress.train = &train;
  progress.total = a.outerSteps;
  progress.tty = isatty(fileno(stderr)) != 0;
  {
    // Fixed training meta-batches for the train metrics, from their own stream (so reporting
    // does not move the training stream).
    Rng reportRng(a.seed ^ 0x5EEDF00Dull);
    MetaBatchSampler<float> s(train, to.batches);
    progress.trainBatches.resize(static_cast<std::size_t>(std::max(1, a.validationBatches / 2)));
    for (auto& mb : progress.trainBatches) s.sample(reportRng, mb);
  }
  const MetaTrainReport report = trainer.train(train, valid, rng, progress);
  if (progress.tty) std::cerr << "\r\033[K";
  if (report.diverged) {
    std::cerr << "pretrain: the outer loss or its gradient became non-finite at outer step " << trainer.outerSteps()
              << "; keeping the best parameters so far\n";
    if (report.bestStep < 0) throw NumericalError("pretrain: meta-training diverged before any validation");
  }
  MetaCheckpoint<float> checkpoint = trainer.checkpoint();
  checkpoint.taskFamily = a.env;  // fewshot_pbrl refuses a checkpoint of another family
  saveMetaCheckpoint(a.out, checkpoint);
  // A sidecar for people: the settings and the validation result.
  nlohmann::json side;
  side["program"] = "pretrain";
  side["env"] = a.env;
  side["seed"] = a.seed;
  side["outer_steps"] = trainer.outerSteps();
  side["best_step"] = report.bestStep;
  side["best_validation"] = {{"outer_loss", report.best.outerLoss},
                             {"pre_adapt_support_accuracy", report.best.preAdaptSupportAccuracy},
                             {"post_adapt_query_accuracy", report.best.postAdaptQueryAccuracy}};
  side["reward_hidden"] = a.rewardHidden;
  side["ensemble"] = a.ensemble;
  side["positive_rates"] = a.positiveRates;
  side["train_tasks"] = nTrain;
  if (!a.trainGoals.empty()) side["train_goals"] = a.trainGoals;
  side["validation_tasks"] = nValid;
  side["data"] = a.data;
  side["steps_per_task"] = a.stepsPerTask;
  if (sac) {
    side["sac_warmup"] = a.sacWarmup;
    side["sac_hidden"] = a.sacHidden;
  } else {
    side["mix"] = a.mix;
    side["noise"] = a.noise;
  }
  side["episode_steps"] = env.maxEpisodeSteps();
  side["segment_length"] = a.segmentLength;
  side["comparisons_per_task"] = a.comparisonsPerTask;
  side["validation_comparisons"] = a.validationComparisons;
  writeFileAtomically(a.out.string() + ".json", side.dump(2) + "\n");
  const Eigen::VectorXf rates = trainer.innerRates();
  std::ostringstream rs;
  for (Eigen::Index i = 0; i < rates.size(); ++i) rs << (i ? "," : "") << rates(i);
  std::cout << "pretrain: wrote " << a.out.string() << " (" << a.env << ", outer steps " << trainer.outerSteps()
            << ", best step " << report.bestStep << ", valid loss " << fixed(report.best.outerLoss, 4)
            << ", post-adapt query accuracy " << fixed(report.best.postAdaptQueryAccuracy, 3) << ", inner rates "
            << rs.str() << ", "
            << fixed(std::chrono::duration<double>(std::chrono::steady_clock::now() - wallStart).count(), 1)
            << " s)\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  using metapref::FamilyDefaults;
  CLI::App app{"Meta-trains a reward model (second-order MAML) for a task family and writes its checkpoint.\n"
               "Defaults: the paper's data, sizes and model for the chosen --env (flags marked `per --env`\n"
               "take the family's value unless given); 1000 outer steps (the paper: 100000) so the\n"
               "point-mass run takes a few minutes on 2 cores."};
  app.get_formatter()->column_width(34);
  Args a;
  const std::vector<std::string> envs = metapref::EnvironmentRegistry::builtin().names();
  const auto num = [](auto v) {
    std::ostringstream os;
    os << v;
    return os.str();
  };
  app.add_option("--env", a.env, "task family")->required()->check(CLI::IsMember(envs));
  app.add_option("--out", a.out, "checkpoint file to write (atomically)")->required();
  app.add_option("--seed", a.seed, "random seed (data, comparisons, initialisation, meta-batches)")->capture_default_str();
  app.add_option("--outer-steps", a.outerSteps, "outer (meta) steps; the paper: 100000")
      ->capture_default_str()->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 40));
  app.add_option("--train-tasks", a.trainTasks, "use the family's first N training tasks (0: all)")
      ->capture_default_str()->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 20));
  app.add_option("--train-goals", a.trainGoals,
                 "training goals instead of the family's, flattened: A1,B1,A2,B2,... (as many numbers per goal as "
                 "--goal of fewshot_pbrl takes)")
      ->delimiter(',');
  app.add_option("--data", a.data,
                 "offline data: behaviour (policy rollouts, --mix) or sac (SAC replay per task); " +
                     perFamily([](const FamilyDefaults& d) {
                       return std::string(d.data == metapref::OfflineData::SacReplay ? "sac" : "behaviour");
                     }))
      ->check(CLI::IsMember({"behaviour", "sac"}));
  app.add_option("--steps-per-task", a.stepsPerTask,
                 "offline transitions per task; " + perFamily([&](const FamilyDefaults& d) { return num(d.stepsPerTask); }))
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--comparisons-per-task", a.comparisonsPerTask,
                 "labelled pairs per training task; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.comparisonsPerTask); }))
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--validation-comparisons", a.validationComparisons,
                 "labelled pairs per validation task; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.validationComparisons); }))
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--segment-length", a.segmentLength,
                 "steps per segment; " + perFamily([&](const FamilyDefaults& d) { return num(d.segmentLength); }))
      ->check(CLI::Range(1, 100000));
  app.add_option("--mix", a.mix,
                 "--data behaviour: weights of uniform random, own-expert and other-experts episodes; " +
                     perFamily([&](const FamilyDefaults& d) {
                       return num(d.uniformWeight) + "," + num(d.scriptedWeight) + "," + num(d.crossTaskWeight);
                     }))
      ->delimiter(',')->expected(3)->check(CLI::Range(0.0, 1e6));
  app.add_option("--noise", a.noise,
                 "Gaussian action noise of expert episodes; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.actionNoise); }))
      ->check(CLI::Range(0.0, 1e6));
  app.add_option("--sac-warmup", a.sacWarmup,
                 "--data sac: uniform random steps before each agent learns; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.sacWarmupSteps); }))
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 32));
  app.add_option("--sac-hidden", a.sacHidden,
                 "--data sac: the agents' hidden widths; " +
                     perFamily([&](const FamilyDefaults& d) { return listText(d.sacHidden, ','); }))
      ->delimiter(',')->check(CLI::Range(Eigen::Index{1}, Eigen::Index{1} << 16));
  app.add_option("--sac-batch-size", a.sacBatchSize, "--data sac: the agents' batch size")
      ->capture_default_str()->check(CLI::Range(Eigen::Index{1}, Eigen::Index{1} << 24));
  app.add_option("--episode-steps", a.episodeSteps,
                 "episode time limit of the data (0: the env's own: " + episodeLengths() + ")")
      ->capture_default_str()->check(CLI::Range(0, 1 << 30));
  app.add_option("--reward-hidden", a.rewardHidden, "hidden widths of the reward network")
      ->delimiter(',')->capture_default_str()->check(CLI::Range(Eigen::Index{1}, Eigen::Index{1} << 16));
  app.add_option("--ensemble", a.ensemble, "ensemble members E")->capture_default_str()->check(CLI::Range(1, 64));
  app.add_option("--inner-steps", a.innerSteps, "inner steps K")->capture_default_str()->check(CLI::Range(1, 16));
  app.add_option("--inner-lr", a.innerLr, "initial per-tensor inner rate")
      ->capture_default_str()->check(CLI::Range(0.0, 10.0));
  app.add_flag("--positive-rates", a.positiveRates,
               "learn log rates (a = exp(rho) > 0) instead of signed rates (the authors'); needs --inner-lr > 0");
  app.add_option("--outer-lr", a.outerLr, "outer Adam learning rate")
      ->capture_default_str()->check(CLI::Range(1e-12, 10.0));
  app.add_option("--tasks-per-batch", a.tasksPerBatch, "tasks per meta-batch")
      ->capture_default_str()->check(CLI::Range(1, 1024));
  app.add_option("--support", a.support,
                 "support comparisons per task; " + perFamily([&](const FamilyDefaults& d) { return num(d.support); }))
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--query", a.query,
                 "query comparisons per task; " + perFamily([&](const FamilyDefaults& d) { return num(d.query); }))
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--eval-every", a.evalEvery,
                 "outer steps between validations; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.metaEvalEvery); }))
      ->check(CLI::Range(1, 1 << 30));
  app.add_option("--validation-batches", a.validationBatches,
                 "fixed validation meta-batches; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.validationBatches); }))
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--threads", a.threads, "worker threads (results do not depend on it)")
      ->capture_default_str()->check(CLI::Range(1, 256));
  return program::parseAndRun(
      "pretrain", app, argc, argv,
      [&] { applyFamilyDefaults(a, app, metapref::EnvironmentRegistry::builtin().defaults(a.env)); },
      [&] { return run(a); });
}
