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
 *            [--eval-every N] [--validation-batches N] [--checkpoint-every N] [--threads N]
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
 * Resume.  Every --checkpoint-every outer steps (default 100; 0: never) the meta-training's state
 * goes atomically to FILE.resume: the trainer's parameters, rates and Adam state, the random
 * stream, the best parameters and the validations so far, and the run's arguments.  Rerunning
 * the same command after a crash rebuilds the data and comparisons (the same seed gives the same
 * ones), continues from that file and writes bit for bit the checkpoint of an uninterrupted run;
 * FILE.resume is removed once FILE is written.  A rerun with other arguments is refused (exit 2,
 * naming the first difference); --threads and --checkpoint-every may change.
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
#include <limits>
#include <mutex>
#include <optional>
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

#include "collect_progress.hpp"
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
  bool positiveRates = false;  // a = exp(rho): the inner rates stay positive
  double labelSmoothing = 0.0;
  double outerLr = 1e-4;
  int tasksPerBatch = 4;
  int support = 0;            // (family)
  int query = 0;              // (family)
  int evalEvery = 0;          // (family)
  int validationBatches = 0;  // (family)
  std::int64_t checkpointEvery = 100;
  std::int64_t stopAtStep = -1;  // hidden: stop after this outer step as if killed (tests)
  int threads = 1;
  std::vector<std::string> dataFlagsGiven;  // flags of the data generation given on the command line
};

//! The run's identity: every argument that changes the result (not --out, --threads, cadence).
nlohmann::json runArguments(const Args& a) {
  nlohmann::json j;
  j["env"] = a.env;
  j["seed"] = a.seed;
  j["outer_steps"] = a.outerSteps;
  j["train_tasks"] = a.trainTasks;
  j["data"] = a.data;
  j["steps_per_task"] = a.stepsPerTask;
  j["comparisons_per_task"] = a.comparisonsPerTask;
  j["validation_comparisons"] = a.validationComparisons;
  j["segment_length"] = a.segmentLength;
  j["mix"] = a.mix;
  j["noise"] = a.noise;
  j["sac_warmup"] = a.sacWarmup;
  j["sac_hidden"] = a.sacHidden;
  j["sac_batch_size"] = a.sacBatchSize;
  j["episode_steps"] = a.episodeSteps;
  j["reward_hidden"] = a.rewardHidden;
  j["ensemble"] = a.ensemble;
  j["inner_steps"] = a.innerSteps;
  j["inner_lr"] = a.innerLr;
  j["outer_lr"] = a.outerLr;
  j["tasks_per_batch"] = a.tasksPerBatch;
  j["support"] = a.support;
  j["query"] = a.query;
  j["eval_every"] = a.evalEvery;
  j["validation_batches"] = a.validationBatches;
  j["positive_rates"] = a.positiveRates;
  j["label_smoothing"] = a.labelSmoothing;
  if (!a.trainGoals.empty()) j["train_goals"] = a.trainGoals;
  return j;
}

// FILE.resume: magic, version, the arguments (JSON), the trainer's checkpoint bytes, the
// training state (MetaTrainState), CRC-32 of everything before it.
constexpr char kResumeMagic[9] = "MPPRERES";
constexpr std::uint32_t kResumeVersion = 1;

struct ResumePoint {
  nlohmann::json arguments;
  metapref::MetaCheckpoint<float> checkpoint;
  metapref::MetaTrainState<float> state;
};

void writeResumePoint(const std::filesystem::path& path, const nlohmann::json& args, const Trainer& trainer,
                      const metapref::MetaTrainState<float>& state) {
  metapref::BinaryWriter w;
  w.putArray(kResumeMagic, 8);
  w.put<std::uint32_t>(kResumeVersion);
  w.putString(args.dump());
  w.putString(metapref::encodeMetaCheckpoint(trainer.checkpoint()));
  state.save(w);
  w.putChecksum();
  metapref::writeFileAtomically(path, w.bytes());
}

//! Reads FILE.resume; a damaged or foreign file is a BadArgument naming it.
ResumePoint readResumePoint(const std::filesystem::path& path) {
  const std::string bytes = metapref::readFile(path);
  const std::string hint = " (delete `" + path.string() + "` to start the meta-training over)";
  try {
    metapref::BinaryReader r(bytes, path.string());
    r.verifyTrailingChecksum();
    char magic[8];
    r.getArray(magic, 8);
    if (std::string_view(magic, 8) != std::string_view(kResumeMagic, 8))
      throw BadArgument("`" + path.string() + "` is not a pretrain resume file (bad magic)" + hint);
    const auto version = r.get<std::uint32_t>();
    if (version != kResumeVersion)
      throw BadArgument("`" + path.string() + "`: resume format version " + std::to_string(version) + ", expected " +
                        std::to_string(kResumeVersion) + hint);
    ResumePoint p;
    p.arguments = nlohmann::json::parse(r.getString());
    p.checkpoint = metapref::decodeMetaCheckpoint<float>(r.getString(std::size_t{1} << 40), path.string());
    p.state.load(r);
    r.expectEnd();
    return p;
  } catch (const metapref::FormatError& e) {
    throw BadArgument(std::string("`") + path.string() + "`: damaged resume file: " + e.what() + hint);
  } catch (const nlohmann::json::exception& e) {
    throw BadArgument(std::string("`") + path.string() + "`: damaged resume file (arguments): " + e.what() + hint);
  }
}

//! Fills the (family) fields that were not given on the command line.
void applyFamilyDefaults(Args& a, const CLI::App& app, const metapref::FamilyDefaults& d) {
  auto unset = [&](const char* flag) { return app.count(flag) == 0; };
  for (const char* f : {"--steps-per-task", "--comparisons-per-task", "--validation-comparisons", "--segment-length",
                        "--mix", "--noise", "--sac-warmup", "--sac-hidden", "--sac-batch-size", "--episode-steps"})
    if (!unset(f)) a.dataFlagsGiven.emplace_back(f);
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
  // Resume points: FILE.resume every `checkpointEvery` outer steps; `stopAt` stops there.
  std::filesystem::path resumePath;
  const nlohmann::json* arguments = nullptr;
  std::int64_t checkpointEvery = 0, stopAt = -1;
  bool onResumePoint(const Trainer& t, const metapref::MetaTrainState<float>& st) {
    const bool stop = st.done == stopAt;
    if (stop || (checkpointEvery > 0 && st.done % checkpointEvery == 0 && st.done < total))
      writeResumePoint(resumePath, *arguments, t, st);
    return stop;
  }
};

int run(Args a) {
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
  // --data DIR: collect_data's files instead of a collection; its sizes become this run's.
  const bool fromFolder = a.data != "sac" && a.data != "behaviour";
  TransitionDataset stored;
  ComparisonSet storedSet;
  std::vector<std::size_t> storedIndex;  // tasks[i] is task storedIndex[i] of the files
  if (fromFolder) {
    const std::filesystem::path dir = a.data;
    const std::string where = "--data: `" + dir.string() + "`";
    for (const std::string& f : a.dataFlagsGiven)
      throw BadArgument(f + ": not used with --data DIR (the folder's data and comparisons are used as they are)");
    try {
      const nlohmann::json m = nlohmann::json::parse(readFile(dir / "manifest.json"));
      const std::string env = m.at("env").get<std::string>();
      if (env != a.env) throw BadArgument(where + " holds data of " + env + ", expected data of --env " + a.env);
      stored = TransitionDataset::load(dir / "dataset.mpds");
      storedSet = ComparisonSet::load(dir / "comparisons.mpcmp");
      storedSet.checkMatches(stored);
    } catch (const BadArgument&) {
      throw;
    } catch (const std::exception& e) {
      throw BadArgument(where + ": " + oneLine(e.what()));
    }
    a.segmentLength = static_cast<int>(storedSet.segmentLength);
    a.stepsPerTask = std::numeric_limits<std::int64_t>::max();
    a.comparisonsPerTask = a.validationComparisons = std::numeric_limits<std::int64_t>::max();
    for (std::size_t i = 0; i < tasks.size(); ++i) {
      std::size_t k = 0;
      while (k < stored.taskCount() && !(stored.taskData(k).task == tasks[i])) ++k;
      if (k == stored.taskCount())
        throw BadArgument(where + " has no data of the " + (i < nTrain ? "training" : "validation") + " task " +
                          tasks[i].toString());
      storedIndex.push_back(k);
      a.stepsPerTask = std::min<std::int64_t>(a.stepsPerTask, stored.taskData(k).size());
      std::int64_t& n = i < nTrain ? a.comparisonsPerTask : a.validationComparisons;
      n = std::min<std::int64_t>(n, static_cast<std::int64_t>(storedSet.tasks[k].size()));
    }
    if (nValid == 0) a.validationComparisons = 0;
  }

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
    const std::string m = e.what();
    throw BadArgument((m.find("actionNoise") != std::string::npos ? "--noise: " : "--mix: ") + m);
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
  // Memory, before allocating (lower bounds): the data (s, a, r, s' and flags per step in
  // double), the comparisons (two segments of s, a per pair, float) and the reward ensemble with
  // its meta-learning copies (parameters, gradient, Adam's two moments, per task of a batch).
  const auto obs = static_cast<double>(env.observationDim()), act = static_cast<double>(env.actionDim());
  const auto taskCount = static_cast<double>(tasks.size());
  checkMemory("--steps-per-task", "the offline data of " + std::to_string(tasks.size()) + " tasks x " +
                                      std::to_string(a.stepsPerTask) + " steps",
              taskCount * static_cast<double>(a.stepsPerTask) * (2.0 * obs + act + 1.0) * sizeof(double));
  checkMemory("--comparisons-per-task",
              "the comparisons of " + std::to_string(tasks.size()) + " tasks (segments of " +
                  std::to_string(a.segmentLength) + " steps)",
              (static_cast<double>(nTrain) * static_cast<double>(a.comparisonsPerTask) +
               static_cast<double>(nValid) * static_cast<double>(a.validationComparisons)) *
                  2.0 * static_cast<double>(a.segmentLength) * (obs + act) * sizeof(float));
  checkMemory("--reward-hidden", "a reward model of " + std::to_string(a.ensemble) + " x " + listText(sizes),
              (4.0 + static_cast<double>(a.tasksPerBatch)) * static_cast<double>(a.ensemble) * mlpParameters(sizes) *
                  sizeof(float));
  const Model model(Model::Network(sizes), a.ensemble, metapref::BradleyTerry({.labelSmoothing = a.labelSmoothing}));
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
  const std::string perTaskFlag = fromFolder ? "--data: comparisons of the folder's training tasks" : "--comparisons-per-task";
  const std::string validFlag = fromFolder ? "--data: comparisons of the folder's validation tasks" : "--validation-comparisons";
  if (a.support + a.query > a.comparisonsPerTask)
    throw BadArgument(perTaskFlag + ": expected >= support + query = " + std::to_string(a.support + a.query) +
                      ", got " + std::to_string(a.comparisonsPerTask));
  if (nValid > 0 && a.support + a.query > a.validationComparisons)
    throw BadArgument(validFlag + ": expected >= support + query = " +
                      std::to_string(a.support + a.query) + ", got " + std::to_string(a.validationComparisons));
  if (a.segmentLength > a.stepsPerTask)
    throw BadArgument("--segment-length: expected <= --steps-per-task = " + std::to_string(a.stepsPerTask) +
                      ", got " + std::to_string(a.segmentLength));
  if (a.segmentLength > env.maxEpisodeSteps())
    throw BadArgument("--segment-length: expected <= the episode length " + std::to_string(env.maxEpisodeSteps()) +
                      " (segments lie within one episode), got " + std::to_string(a.segmentLength));
  // The output folder must be writable before minutes of work, not after.
  if (a.out.empty() || std::filesystem::is_directory(a.out))
    throw BadArgument("--out: expected a file name, got `" + a.out.string() + "`");
  checkWritableFolder("--out", a.out.has_parent_path() ? a.out.parent_path() : std::filesystem::path("."));
  PerTensorLr ratePolicy;
  try {
    ratePolicy = PerTensorLr({.initial = a.innerLr, .positive = a.positiveRates});
  } catch (const InvalidArgument& e) {
    throw BadArgument(std::string("--inner-lr: ") + e.what());
  }
  // Temporaries left by a pretrain killed while writing --out, its sidecar or its resume file.
  const std::filesystem::path resumePath = a.out.string() + ".resume";
  for (const std::filesystem::path& f : {a.out, std::filesystem::path(a.out.string() + ".json"), resumePath})
    removeStaleTemporaries(f);
  Trainer trainer(model, Learner({.innerSteps = a.innerSteps}, ratePolicy), to);
  // A resume point of an interrupted run: it must be this run's (checked before any work).
  const nlohmann::json args = runArguments(a);
  std::optional<ResumePoint> resume;
  if (std::filesystem::exists(resumePath)) {
    resume = readResumePoint(resumePath);
    for (auto it = args.begin(); it != args.end(); ++it) {
      const nlohmann::json there = resume->arguments.contains(it.key()) ? resume->arguments[it.key()] : nlohmann::json("(absent)");
      if (there != it.value())
        throw BadArgument("--out: `" + resumePath.string() + "` holds the meta-training of a run with other arguments (" +
                          it.key() + ": " + there.dump() + " there, " + it.value().dump() +
                          " here); rerun it with its arguments, or delete the file to start over");
    }
    try {
      trainer.checkCompatible("`" + resumePath.string() + "`", resume->checkpoint);
    } catch (const FormatError& e) {
      throw BadArgument(std::string("--out: ") + e.what());
    }
  }

  if (fromFolder) {
    std::cerr << "pretrain: env " << a.env << ", " << nTrain << " training and " << nValid
              << " validation tasks, seed " << a.seed << "; data and comparisons from " << a.data
              << " (segments of " << a.segmentLength << " steps)\n";
  } else {
  std::cerr << "pretrain: env " << a.env << ", " << nTrain << " training and " << nValid
            << " validation tasks, seed " << a.seed << "; collecting " << a.stepsPerTask << " transitions per task "
            << (sac ? "as SAC replay data (" + std::to_string(a.sacWarmup) + " random steps, SAC " +
                          listText(a.sacHidden) + ")"
                    : "from behaviour policies (mix " + fixed(a.mix[0], 2) + "," + fixed(a.mix[1], 2) + "," +
                          fixed(a.mix[2], 2) + ", noise " + fixed(a.noise, 2) + ")")
            << ", segments of " << a.segmentLength << " steps\n";
  }
  Rng rng(a.seed);
  std::vector<std::vector<Comparison>> comparisons(tasks.size());
  std::size_t transitions = 0;
  if (fromFolder) {
    for (std::size_t i = 0; i < tasks.size(); ++i) {
      comparisons[i] = storedSet.materialize(stored, storedIndex[i]);
      transitions += static_cast<std::size_t>(stored.taskData(storedIndex[i]).size());
    }
  } else {
    const TransitionDataset ds = collectWithProgress("pretrain", env, tasks, sac, co, so, rng, wallStart);
    ScriptedTeacher oracle;  // the authors' oracle: 0.99-discounted true returns
    for (std::size_t k = 0; k < tasks.size(); ++k) {
      ComparisonOptions cmp;
      cmp.perTask = k < nTrain ? a.comparisonsPerTask : a.validationComparisons;
      cmp.segmentLength = a.segmentLength;
      comparisons[k] = makeComparisons(ds, k, cmp, oracle, rng);
    }
    transitions = ds.transitionCount();
  }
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
  progress.resumePath = resumePath;
  progress.arguments = &args;
  progress.checkpointEvery = a.checkpointEvery;
  progress.stopAt = a.stopAtStep;
  {
    // Fixed training meta-batches for the train metrics, from their own stream (so reporting
    // does not move the training stream).
    Rng reportRng(a.seed ^ 0x5EEDF00Dull);
    MetaBatchSampler<float> s(train, to.batches);
    progress.trainBatches.resize(static_cast<std::size_t>(std::max(1, a.validationBatches / 2)));
    for (auto& mb : progress.trainBatches) s.sample(reportRng, mb);
  }
  MetaTrainReport report;
  if (resume) {
    std::cerr << "pretrain: resuming at outer step " << resume->state.done << "/" << a.outerSteps << " from `"
              << resumePath.string() << "`\n";
    trainer.restore(std::move(resume->checkpoint), "`" + resumePath.string() + "`");
    report = trainer.resumeTraining(resume->state, train, valid, rng, progress);
  } else {
    report = trainer.train(train, valid, rng, progress);
  }
  if (progress.tty) std::cerr << "\r\033[K";
  if (a.stopAtStep >= 0 && trainer.outerSteps() == a.stopAtStep && a.stopAtStep < a.outerSteps) {
    std::cerr << "pretrain: stopped at outer step " << a.stopAtStep << " (--stop-at-step); rerun to resume\n";
    return 0;
  }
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
  side["label_smoothing"] = a.labelSmoothing;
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
  std::filesystem::remove(resumePath);  // the run is complete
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
  app.add_option("--seed", a.seed, "random seed (data, comparisons, initialisation, meta-batches)")->capture_default_str()->check(anyOf<std::uint64_t>());
  app.add_option("--outer-steps", a.outerSteps, "outer (meta) steps; the paper: 100000")
      ->capture_default_str()->check(inRange(std::int64_t{1}, std::int64_t{1} << 40));
  app.add_option("--train-tasks", a.trainTasks, "use the family's first N training tasks (0: all)")
      ->capture_default_str()->check(inRange(std::int64_t{0}, std::int64_t{1} << 20));
  listOption<double>(app, "--train-goals", a.trainGoals,
                     "training goals instead of the family's, flattened: A1,B1,A2,B2,... (as many numbers per goal as "
                     "--goal of fewshot_pbrl takes)",
                     -1e9, 1e9);
  app.add_option("--data", a.data,
                 "offline data: behaviour (policy rollouts, --mix), sac (SAC replay per task) or a folder written by "
                 "collect_data (its data and comparisons as they are); " +
                     perFamily([](const FamilyDefaults& d) {
                       return std::string(d.data == metapref::OfflineData::SacReplay ? "sac" : "behaviour");
                     }))
      ->check(CLI::Validator(
          [](std::string& v) -> std::string {
            if (v == "behaviour" || v == "sac" || std::filesystem::is_regular_file(std::filesystem::path(v) / "manifest.json"))
              return {};
            return "expected behaviour, sac or a folder written by collect_data (with manifest.json), got `" + v + "`";
          },
          "behaviour|sac|DIR"));
  app.add_option("--steps-per-task", a.stepsPerTask,
                 "offline transitions per task; " + perFamily([&](const FamilyDefaults& d) { return num(d.stepsPerTask); }))
      ->check(inRange(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--comparisons-per-task", a.comparisonsPerTask,
                 "labelled pairs per training task; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.comparisonsPerTask); }))
      ->check(inRange(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--validation-comparisons", a.validationComparisons,
                 "labelled pairs per validation task; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.validationComparisons); }))
      ->check(inRange(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--segment-length", a.segmentLength,
                 "steps per segment; " + perFamily([&](const FamilyDefaults& d) { return num(d.segmentLength); }))
      ->check(inRange(1, 100000));
  listOption(app, "--mix", a.mix,
                 "--data behaviour: weights of uniform random, own-expert and other-experts episodes; " +
                     perFamily([&](const FamilyDefaults& d) {
                       return num(d.uniformWeight) + "," + num(d.scriptedWeight) + "," + num(d.crossTaskWeight);
                     }), 0.0, 1e6, 3, 3);
  app.add_option("--noise", a.noise,
                 "Gaussian action noise of expert episodes; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.actionNoise); }))
      ->check(inRange(0.0, 1e6));
  app.add_option("--sac-warmup", a.sacWarmup,
                 "--data sac: uniform random steps before each agent learns; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.sacWarmupSteps); }))
      ->check(inRange(std::int64_t{0}, std::int64_t{1} << 32));
  listOption(app, "--sac-hidden", a.sacHidden,
                 "--data sac: the agents' hidden widths; " +
                     perFamily([&](const FamilyDefaults& d) { return listText(d.sacHidden, ','); }), Eigen::Index{1}, Eigen::Index{1} << 16);
  app.add_option("--sac-batch-size", a.sacBatchSize, "--data sac: the agents' batch size")
      ->capture_default_str()->check(inRange(Eigen::Index{1}, Eigen::Index{1} << 24));
  app.add_option("--episode-steps", a.episodeSteps,
                 "episode time limit of the data (0: the env's own: " + episodeLengths() + ")")
      ->capture_default_str()->check(inRange(0, 1 << 30));
  listOption(app, "--reward-hidden", a.rewardHidden, "hidden widths of the reward network", Eigen::Index{1}, Eigen::Index{1} << 16);
  app.add_option("--ensemble", a.ensemble, "ensemble members E")->capture_default_str()->check(inRange(1, 64));
  app.add_option("--inner-steps", a.innerSteps, "inner steps K")->capture_default_str()->check(inRange(1, 16));
  app.add_option("--inner-lr", a.innerLr, "initial per-tensor inner rate")
      ->capture_default_str()->check(inRange(0.0, 10.0));
  app.add_flag("--positive-rates", a.positiveRates,
               "learn log rates (a = exp(rho) > 0) instead of signed rates (the authors'); needs --inner-lr > 0");
  app.add_option("--label-smoothing", a.labelSmoothing, "Bradley-Terry label smoothing m: targets (1 - 2m) y + m")
      ->capture_default_str()->check(inRange(0.0, 0.499999));
  app.add_option("--outer-lr", a.outerLr, "outer Adam learning rate")
      ->capture_default_str()->check(inRange(1e-12, 10.0));
  app.add_option("--tasks-per-batch", a.tasksPerBatch, "tasks per meta-batch")
      ->capture_default_str()->check(inRange(1, 1024));
  app.add_option("--support", a.support,
                 "support comparisons per task; " + perFamily([&](const FamilyDefaults& d) { return num(d.support); }))
      ->check(inRange(1, 1 << 20));
  app.add_option("--query", a.query,
                 "query comparisons per task; " + perFamily([&](const FamilyDefaults& d) { return num(d.query); }))
      ->check(inRange(1, 1 << 20));
  app.add_option("--eval-every", a.evalEvery,
                 "outer steps between validations; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.metaEvalEvery); }))
      ->check(inRange(1, 1 << 30));
  app.add_option("--validation-batches", a.validationBatches,
                 "fixed validation meta-batches; " +
                     perFamily([&](const FamilyDefaults& d) { return num(d.validationBatches); }))
      ->check(inRange(1, 1 << 20));
  app.add_option("--checkpoint-every", a.checkpointEvery,
                 "outer steps between resume points in FILE.resume (0: none); a rerun continues from it")
      ->capture_default_str()->check(inRange(std::int64_t{0}, std::int64_t{1} << 40));
  app.add_option("--stop-at-step", a.stopAtStep, "")->group("");  // hidden: stop as if killed (tests)
  app.add_option("--threads", a.threads, "worker threads (results do not depend on it)")
      ->capture_default_str()->check(inRange(1, 256));
  return program::parseAndRun(
      "pretrain", app, argc, argv,
      [&] { applyFamilyDefaults(a, app, metapref::EnvironmentRegistry::builtin().defaults(a.env)); },
      [&] { return run(a); });
}
