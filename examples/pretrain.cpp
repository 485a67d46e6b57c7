/**
 * @file examples/pretrain.cpp
 * @brief Meta-trains a reward model for a task family (MAML, second order) and writes the
 *        checkpoint that fewshot_pbrl reads.  MIT License.
 *
 *   pretrain --env point_mass|point_mass_barrier|reacher --out FILE [--seed N]
 *            [--outer-steps N] [--steps-per-task N] [--comparisons-per-task N]
 *            [--validation-comparisons N] [--mix U,S,C] [--noise SIGMA]
 *            [--reward-hidden H1,H2,...] [--ensemble E] [--inner-steps K] [--inner-lr A]
 *            [--outer-lr LR] [--tasks-per-batch T] [--support S] [--query Q]
 *            [--eval-every N] [--validation-batches N] [--threads N]
 *
 * Steps:
 *  1. offline data for the family's training and validation tasks (TaskFamily::train and
 *     ::validation), by default uniformly random actions (the authors' point-mass and reacher
 *     data); --mix weighs in the scripted goal-seeking and the cross-task behaviour policies;
 *  2. artificial comparisons per task: random pairs of 10-step segments labelled by the
 *     authors' oracle (ScriptedTeacher, 0.99-discounted true returns);
 *  3. MAML with the exact second-order meta-gradient, K = 2 inner steps, one learned inner rate
 *     per parameter tensor (initially 1e-3), one outer Adam (1e-4) over weights and rates,
 *     meta-batches of 4 tasks with 24 support and 24 query comparisons each (the authors'
 *     point-mass / reacher setting); every --eval-every steps the validation outer loss is
 *     measured on fixed validation meta-batches and the best parameters are kept;
 *  4. the best-validation parameters and rates are written atomically to --out, and a sidecar
 *     FILE.json names the task family and the validation result (fewshot_pbrl checks the family).
 *
 * Defaults.  The per-task sizes are the paper's (25000 transitions and 4000 comparisons per
 * training task, 1000 per validation task), the reward model is the paper's (3 x 256
 * LeakyReLU(0.01), tanh output, E = 3).  The number of outer steps is NOT the paper's 100000:
 * the default (1000) is sized so that `pretrain --env point_mass` finishes in a few minutes on
 * 2 cores; pass --outer-steps 100000 for the paper's run.
 *
 * Progress goes to stderr: one line per validation (outer step, train and validation outer
 * loss, pre-adaptation support accuracy and post-adaptation query accuracy), and on a terminal
 * a carriage-return line between validations.  Bad arguments print one line naming the
 * argument and exit with code 2; run-time failures exit with code 1.
 */
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <metapref/data.hpp>
#include <metapref/env.hpp>
#include <metapref/meta.hpp>
#include <metapref/teacher.hpp>

namespace {

using Model = metapref::RewardModel<>;
using Learner = metapref::Maml<metapref::SecondOrder, metapref::PerTensorLr>;
using Trainer = metapref::MetaTrainer<Model, Learner>;

struct Args {
  std::string env;
  std::filesystem::path out;
  std::uint64_t seed = 0;
  std::int64_t outerSteps = 1000;
  std::int64_t stepsPerTask = 25000;
  std::int64_t comparisonsPerTask = 4000;
  std::int64_t validationComparisons = 1000;
  int segmentLength = 10;
  std::vector<double> mix{1.0, 0.0, 0.0};
  double noise = 0.3;
  std::vector<Eigen::Index> rewardHidden{256, 256, 256};
  int ensemble = 3;
  int innerSteps = 2;
  double innerLr = 1e-3;
  double outerLr = 1e-4;
  int tasksPerBatch = 4;
  int support = 24;
  int query = 24;
  int evalEvery = 250;
  int validationBatches = 10;
  int threads = 1;
};

//! A bad argument: printed as one line, exit code 2.
struct BadArgument : std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::string oneLine(std::string s) {
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  return s;
}

std::string fixed(double v, int digits) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(digits);
  os << v;
  return os.str();
}

metapref::TaskSet taskSet(const std::vector<std::vector<metapref::Comparison>>& comparisons, std::size_t first,
                          std::size_t count, const std::vector<metapref::Task>& tasks) {
  metapref::TaskSet set;
  for (std::size_t k = first; k < first + count; ++k) set.add(tasks[k].toString(), comparisons[k]);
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

int run(const Args& a) {
  using namespace metapref;
  const auto wallStart = std::chrono::steady_clock::now();
  const EnvironmentRegistry registry = EnvironmentRegistry::builtin();
  const AnyEnvironment env = registry.make(a.env);
  const TaskFamily family = registry.family(a.env);
  // Training tasks, then the validation tasks that are not training tasks.
  std::vector<Task> tasks = family.train;
  std::size_t nValid = 0;
  for (const Task& t : family.validation) {
    bool dup = false;
    for (const Task& u : tasks) dup = dup || u == t;
    if (!dup) {
      tasks.push_back(t);
      ++nValid;
    }
  }
  const std::size_t nTrain = family.train.size();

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
  // The output folder must be writable before minutes of work, not after.
  if (a.out.empty() || std::filesystem::is_directory(a.out))
    throw BadArgument("--out: expected a file name, got `" + a.out.string() + "`");
  try {
    if (a.out.has_parent_path()) std::filesystem::create_directories(a.out.parent_path());
  } catch (const std::filesystem::filesystem_error& e) {
    throw BadArgument("--out: cannot create the folder of `" + a.out.string() + "` (" + e.code().message() + ")");
  }
  Trainer trainer(model, Learner({.innerSteps = a.innerSteps}, PerTensorLr({.initial = a.innerLr})), to);

  std::cerr << "pretrain: env " << a.env << ", " << nTrain << " training and " << nValid
            << " validation tasks, seed " << a.seed << "; collecting " << a.stepsPerTask << " transitions per task\n";
  Rng rng(a.seed);
  const TransitionDataset ds = collectDataset(env, tasks, co, rng);
  ScriptedTeacher oracle;  // the authors' oracle: 0.99-discounted true returns
  std::vector<std::vector<Comparison>> comparisons(tasks.size());
  for (std::size_t k = 0; k < tasks.size(); ++k) {
    ComparisonOptions cmp;
    cmp.perTask = k < nTrain ? a.comparisonsPerTask : a.validationComparisons;
    cmp.segmentLength = a.segmentLength;
    comparisons[k] = makeComparisons(ds, k, cmp, oracle, rng);
  }
  const TaskSet train = taskSet(comparisons, 0, nTrain, tasks);
  const TaskSet valid = taskSet(comparisons, nTrain, nValid, tasks);
  std::cerr << "pretrain: " << ds.transitionCount() << " transitions, comparisons " << a.comparisonsPerTask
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
  trainer.save(a.out);
  // A sidecar naming the task family (the meta checkpoint format has no field for it), so that
  // fewshot_pbrl can refuse a checkpoint of another family with the same input width.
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
  side["steps_per_task"] = a.stepsPerTask;
  side["comparisons_per_task"] = a.comparisonsPerTask;
  writeFileAtomically(a.out.string() + ".json", side.dump(2) + "\n");
  const Eigen::VectorXf rates = trainer.innerRates();
  std::ostringstream rs;
  for (Eigen::Index i = 0; i < rates.size(); ++i) rs << (i ? "," : "") << rates(i);
  std::cout << "pretrain: wrote " << a.out.string() << " (outer steps " << trainer.outerSteps() << ", best step "
            << report.bestStep << ", valid loss " << fixed(report.best.outerLoss, 4) << ", post-adapt query accuracy "
            << fixed(report.best.postAdaptQueryAccuracy, 3) << ", inner rates " << rs.str() << ", "
            << fixed(std::chrono::duration<double>(std::chrono::steady_clock::now() - wallStart).count(), 1)
            << " s)\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Meta-trains a reward model (second-order MAML) for a task family and writes its checkpoint.\n"
               "Defaults: the paper's data sizes and model; 1000 outer steps (the paper: 100000) so the\n"
               "point-mass run takes a few minutes on 2 cores."};
  Args a;
  const std::vector<std::string> envs = metapref::EnvironmentRegistry::builtin().names();
  app.add_option("--env", a.env, "task family")->required()->check(CLI::IsMember(envs));
  app.add_option("--out", a.out, "checkpoint file to write (atomically)")->required();
  app.add_option("--seed", a.seed, "random seed (data, comparisons, initialisation, meta-batches)")->capture_default_str();
  app.add_option("--outer-steps", a.outerSteps, "outer (meta) steps; the paper: 100000")
      ->capture_default_str()->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 40));
  app.add_option("--steps-per-task", a.stepsPerTask, "offline transitions per task")
      ->capture_default_str()->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--comparisons-per-task", a.comparisonsPerTask, "labelled pairs per training task")
      ->capture_default_str()->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--validation-comparisons", a.validationComparisons, "labelled pairs per validation task")
      ->capture_default_str()->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--segment-length", a.segmentLength, "steps per segment")
      ->capture_default_str()->check(CLI::Range(1, 100000));
  app.add_option("--mix", a.mix, "behaviour weights uniform,scripted,cross-task")
      ->delimiter(',')->expected(3)->capture_default_str()->check(CLI::Range(0.0, 1e6));
  app.add_option("--noise", a.noise, "Gaussian action noise of scripted / cross-task episodes")
      ->capture_default_str()->check(CLI::Range(0.0, 1e6));
  app.add_option("--reward-hidden", a.rewardHidden, "hidden widths of the reward network")
      ->delimiter(',')->capture_default_str()->check(CLI::Range(Eigen::Index{1}, Eigen::Index{1} << 16));
  app.add_option("--ensemble", a.ensemble, "ensemble members E")->capture_default_str()->check(CLI::Range(1, 64));
  app.add_option("--inner-steps", a.innerSteps, "inner steps K")->capture_default_str()->check(CLI::Range(1, 16));
  app.add_option("--inner-lr", a.innerLr, "initial per-tensor inner rate")
      ->capture_default_str()->check(CLI::Range(0.0, 10.0));
  app.add_option("--outer-lr", a.outerLr, "outer Adam learning rate")
      ->capture_default_str()->check(CLI::Range(1e-12, 10.0));
  app.add_option("--tasks-per-batch", a.tasksPerBatch, "tasks per meta-batch")
      ->capture_default_str()->check(CLI::Range(1, 1024));
  app.add_option("--support", a.support, "support comparisons per task")->capture_default_str()->check(CLI::Range(1, 1 << 20));
  app.add_option("--query", a.query, "query comparisons per task")->capture_default_str()->check(CLI::Range(1, 1 << 20));
  app.add_option("--eval-every", a.evalEvery, "outer steps between validations")
      ->capture_default_str()->check(CLI::Range(1, 1 << 30));
  app.add_option("--validation-batches", a.validationBatches, "fixed validation meta-batches")
      ->capture_default_str()->check(CLI::Range(1, 1 << 20));
  app.add_option("--threads", a.threads, "worker threads (results do not depend on it)")
      ->capture_default_str()->check(CLI::Range(1, 256));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "pretrain: " << oneLine(e.what()) << " (see --help)\n";
    return 2;
  }
  try {
    return run(a);
  } catch (const BadArgument& e) {
    std::cerr << "pretrain: " << oneLine(e.what()) << "\n";
    return 2;
  } catch (const metapref::InvalidArgument& e) {
    std::cerr << "pretrain: " << oneLine(e.what()) << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "pretrain: " << oneLine(e.what()) << "\n";
    return 1;
  }
}
