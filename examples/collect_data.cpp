/**
 * @file examples/collect_data.cpp
 * @brief Collects a task family's offline transitions and artificial comparisons.  MIT License.
 *
 *   collect_data --env NAME --out DIR [--seed N] [--data behaviour|sac]
 *                [--steps-per-task N] [--comparisons-per-task N] [--segment-length K]
 *                [--mix UNIFORM,SCRIPTED,CROSS] [--noise SIGMA] [--sac-warmup N]
 *                [--sac-hidden H1,...] [--sac-batch-size B] [--episode-steps N]
 *                [--discount GAMMA] [--teacher oracle|mistake|noisy|skip|myopic|equal] [--threads N]
 *                [--npy] [--version]
 *
 * The data of every task of the family (training, validation, evaluation): behaviour-policy
 * rollouts (--data behaviour, weighed by --mix) or the replay data of one SAC agent per task on
 * its true reward (--data sac, the cheetah's pre-training data).  The data source, the steps
 * and comparisons per task, the segment length, the mix and the noise default to the family's
 * FamilyDefaults (envs/any_environment.hpp, the paper's settings; --help lists them); a flag
 * overrides them.
 *
 * Writes DIR/dataset.mpds (TransitionDataset), DIR/comparisons.mpcmp (ComparisonSet, indexing
 * the dataset) and DIR/manifest.json (env, tasks with their roles, counts, options, checksum),
 * then prints one line per file; with --npy also DIR/npy/NAME.npy, the same data and comparisons
 * as NumPy arrays (data/npy.hpp: exportNpy).  `pretrain --data DIR` trains on such a folder.
 * Progress: one line per collected task on stderr.  Bad arguments print one line and exit with code 2; run-time
 * failures (I/O) exit with code 1.
 */
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <metapref/data.hpp>
#include <metapref/data/npy.hpp>
#include <metapref/data/sac_data.hpp>
#include <metapref/env.hpp>
#include <metapref/teacher.hpp>

#include "collect_progress.hpp"
#include "program_support.hpp"

namespace {
using namespace program;

// Fields marked (family) take their default from the family's FamilyDefaults unless given.
struct Args {
  std::string env;
  std::filesystem::path out;
  std::uint64_t seed = 0;
  std::string data;                     // (family) behaviour | sac
  std::int64_t stepsPerTask = 0;        // (family)
  std::int64_t comparisonsPerTask = 0;  // (family)
  int segmentLength = 0;                // (family)
  std::vector<double> mix;              // (family)
  double noise = 0.0;                   // (family)
  std::int64_t sacWarmup = 0;           // (family)
  std::vector<Eigen::Index> sacHidden;  // (family)
  Eigen::Index sacBatchSize = 512;
  int episodeSteps = 0;
  double discount = 0.99;
  std::string teacher = "scripted";
  int threads = 1;
  bool npy = false;
  TeacherKnobs knobs;  // --teacher-beta, ... (B-Pref presets only)
};

void applyFamilyDefaults(Args& a, const CLI::App& app, const metapref::FamilyDefaults& d) {
  auto unset = [&](const char* flag) { return app.count(flag) == 0; };
  if (unset("--data")) a.data = d.data == metapref::OfflineData::SacReplay ? "sac" : "behaviour";
  if (unset("--steps-per-task")) a.stepsPerTask = d.stepsPerTask;
  if (unset("--comparisons-per-task")) a.comparisonsPerTask = d.comparisonsPerTask;
  if (unset("--segment-length")) a.segmentLength = d.segmentLength;
  if (unset("--mix")) a.mix = {d.uniformWeight, d.scriptedWeight, d.crossTaskWeight};
  if (unset("--noise")) a.noise = d.actionNoise;
  if (unset("--sac-warmup")) a.sacWarmup = d.sacWarmupSteps;
  if (unset("--sac-hidden")) a.sacHidden = d.sacHidden;
}

std::string humanBytes(std::uintmax_t n) {
  std::ostringstream os;
  os.precision(3);
  if (n >= (1u << 20)) os << double(n) / (1u << 20) << " MiB";
  else if (n >= 1024) os << double(n) / 1024 << " KiB";
  else os << n << " B";
  return os.str();
}

template <class T>
std::vector<metapref::Comparison> label(const metapref::TransitionDataset& ds, std::size_t k,
                                        const metapref::ComparisonOptions& o, T& teacher,
                                        metapref::Rng& rng) {
  return metapref::makeComparisons(ds, k, o, teacher, rng);
}

int run(const Args& a) {
  using namespace metapref;
  const auto start = std::chrono::steady_clock::now();
  const EnvironmentRegistry registry = EnvironmentRegistry::builtin();
  const AnyEnvironment env = registry.make(a.env, {.maxEpisodeSteps = a.episodeSteps});
  const bool sac = a.data == "sac";
  const TaskFamily family = registry.family(a.env);
  const std::vector<Task> tasks = family.all();

  const NoisyTeacherOptions teacherOptions = a.knobs.options(a.teacher, a.teacher != "scripted");
  CollectOptions co;
  co.stepsPerTask = a.stepsPerTask;
  co.uniformWeight = a.mix[0];
  co.scriptedWeight = a.mix[1];
  co.crossTaskWeight = a.mix[2];
  co.actionNoise = a.noise;
  co.threads = a.threads;
  co.validate();
  if (!sac && (a.mix[1] > 0 || a.mix[2] > 0) && !env.hasScriptedAction())
    detail::fail("--mix", a.env + " has no scripted expert; scripted and cross-task weights",
                 "0,0 (or --data sac)", numText(a.mix[1]) + "," + numText(a.mix[2]));
  SacDataOptions so;
  so.stepsPerTask = a.stepsPerTask;
  so.warmupSteps = a.sacWarmup;
  so.sac.hidden = a.sacHidden;
  so.sac.batchSize = a.sacBatchSize;
  so.threads = a.threads;
  so.validate();
  ComparisonOptions cmp;
  cmp.perTask = a.comparisonsPerTask;
  cmp.segmentLength = a.segmentLength;
  cmp.validate();

  if (a.segmentLength > env.maxEpisodeSteps())
    throw BadArgument("--segment-length: expected <= the episode length " + std::to_string(env.maxEpisodeSteps()) +
                      " (segments lie within one episode), got " + std::to_string(a.segmentLength));
  if (a.segmentLength > a.stepsPerTask)
    throw BadArgument("--segment-length: expected <= --steps-per-task = " + std::to_string(a.stepsPerTask) +
                      ", got " + std::to_string(a.segmentLength));
  // Memory, before allocating (lower bounds): the data in double, the comparisons' segments.
  const auto obs = static_cast<double>(env.observationDim()), act = static_cast<double>(env.actionDim());
  const auto taskCount = static_cast<double>(tasks.size());
  checkMemory("--steps-per-task", "the data of " + std::to_string(tasks.size()) + " tasks x " +
                                      std::to_string(a.stepsPerTask) + " steps",
              taskCount * static_cast<double>(a.stepsPerTask) * (2.0 * obs + act + 1.0) * sizeof(double));
  checkMemory("--comparisons-per-task", "the comparisons of " + std::to_string(tasks.size()) + " tasks",
              taskCount * static_cast<double>(a.comparisonsPerTask) * 2.0 * static_cast<double>(a.segmentLength) *
                  (obs + act) * sizeof(double));
  if (sac) {
    std::vector<Eigen::Index> sizes{env.observationDim() + env.actionDim()};
    sizes.insert(sizes.end(), a.sacHidden.begin(), a.sacHidden.end());
    sizes.push_back(1);
    checkMemory("--sac-hidden", "SAC's networks " + listText(sizes), 3.0 * 5.0 * mlpParameters(sizes) * sizeof(float));
  }
  // The output folder must be writable before the work, not after.
  checkWritableFolder("--out", a.out);

  Rng rng(a.seed);
  std::cerr << "collect_data: env " << a.env << ", " << tasks.size() << " tasks, " << a.stepsPerTask
            << " transitions per task" << (sac ? " as SAC replay data" : " from behaviour policies") << ", seed "
            << a.seed << "\n";
  const TransitionDataset ds = collectWithProgress("collect_data", env, tasks, sac, co, so, rng, start);

  std::vector<std::vector<Comparison>> comparisons;
  if (a.teacher == "scripted") {
    ScriptedTeacher t({.discount = a.discount});
    comparisons = makeAllComparisons(ds, cmp, t, rng);
  } else {
    NoisyTeacher t(teacherOptions);
    comparisons.resize(ds.taskCount());
    for (std::size_t k = 0; k < ds.taskCount(); ++k) {
      // B-Pref's margin: mean episode return of this task's data, scaled to a segment.
      const TaskData& d = ds.taskData(k);
      const auto episodes = static_cast<double>(d.episodes().size());
      t.setMargin(adaptiveMargin(d.rewards.sum() / episodes, a.segmentLength, env.maxEpisodeSteps()));
      comparisons[k] = label(ds, k, cmp, t, rng);
    }
  }
  const ComparisonSet set = ComparisonSet::fromComparisons(ds, comparisons, a.segmentLength);

  const auto dataPath = a.out / "dataset.mpds";
  const auto cmpPath = a.out / "comparisons.mpcmp";
  const auto manifestPath = a.out / "manifest.json";
  ds.save(dataPath);
  set.save(cmpPath);

  nlohmann::json m;
  m["env"] = a.env;
  m["seed"] = a.seed;
  m["dataset"] = {{"file", "dataset.mpds"},
                  {"format", "metapref TransitionDataset v1"},
                  {"crc32", set.datasetChecksum},
                  {"steps_per_task", a.stepsPerTask},
                  {"episode_steps", env.maxEpisodeSteps()},
                  {"source", sac ? "sac_replay" : "behaviour"}};
  if (sac) {
    m["dataset"]["sac_warmup"] = a.sacWarmup;
    m["dataset"]["sac_hidden"] = a.sacHidden;
  } else {
    m["dataset"]["behaviour_mix"] = {{"uniform", a.mix[0]}, {"scripted", a.mix[1]}, {"cross_task", a.mix[2]}};
    m["dataset"]["action_noise"] = a.noise;
  }
  m["comparisons"] = {{"file", "comparisons.mpcmp"},
                      {"format", "metapref ComparisonSet v1"},
                      {"per_task", a.comparisonsPerTask},
                      {"segment_length", a.segmentLength},
                      {"teacher", a.teacher},
                      {"discount", a.teacher == "scripted" ? a.discount : 1.0}};
  if (a.teacher != "scripted")
    m["comparisons"]["teacher_options"] = {{"beta", teacherOptions.beta},
                                           {"gamma", teacherOptions.gamma},
                                           {"eps_mistake", teacherOptions.epsMistake},
                                           {"eps_skip", teacherOptions.epsSkip},
                                           {"eps_equal", teacherOptions.epsEqual}};
  nlohmann::json list = nlohmann::json::array();
  for (std::size_t k = 0; k < tasks.size(); ++k) {
    const TaskData& d = ds.taskData(k);
    std::size_t second = 0, decided = 0;
    for (const ComparisonRecord& r : set.tasks[k]) {
      second += r.label == Label::SecondPreferred;
      decided += r.label == Label::SecondPreferred || r.label == Label::FirstPreferred;
    }
    list.push_back({{"index", k},
                    {"params", tasks[k].params},
                    {"role", family.role(tasks[k])},
                    {"transitions", d.size()},
                    {"episodes", d.episodes().size()},
                    {"mean_reward", d.rewards.mean()},
                    {"comparisons", set.tasks[k].size()},
                    {"second_preferred", second},
                    {"decided", decided}});
  }
  m["tasks"] = list;
  std::vector<std::string> npyFiles;
  if (a.npy) {
    npyFiles = npy::exportNpy(ds, set, a.out / "npy");
    m["npy"] = {{"folder", "npy"},
                {"format", "NumPy .npy 1.0 (numpy.load); segments start at rows `first` and `second`"},
                {"segment_length", a.segmentLength},
                {"files", npyFiles}};
  }
  writeFileAtomically(manifestPath, m.dump(2) + "\n");

  std::cout << "collect_data: env " << a.env << ", " << tasks.size() << " tasks ("
            << family.train.size() << " train), seed " << a.seed << "\n";
  std::cout << "wrote " << dataPath.string() << ": " << ds.transitionCount() << " transitions ("
            << humanBytes(std::filesystem::file_size(dataPath)) << ", crc32 " << set.datasetChecksum << ")\n";
  std::cout << "wrote " << cmpPath.string() << ": " << set.size() << " comparisons of "
            << a.segmentLength << " steps by the " << a.teacher << " teacher ("
            << humanBytes(std::filesystem::file_size(cmpPath)) << ")\n";
  if (a.npy)
    std::cout << "wrote " << (a.out / "npy").string() << ": " << npyFiles.size() << " NumPy arrays\n";
  std::cout << "wrote " << manifestPath.string() << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Collects a task family's offline data and artificial comparisons"};
  Args a;
  const std::vector<std::string> envs = metapref::EnvironmentRegistry::builtin().names();
  std::vector<std::string> teachers = metapref::NoisyTeacherOptions::presetNames();
  teachers.insert(teachers.begin(), "scripted");
  app.add_option("--env", a.env, "environment")->required()->check(CLI::IsMember(envs));
  app.add_option("--out", a.out, "output folder (created)")->required();
  app.add_option("--seed", a.seed, "random seed")->capture_default_str()->check(anyOf<std::uint64_t>());
  using metapref::FamilyDefaults;
  app.add_option("--data", a.data,
                 "behaviour (policy rollouts, --mix) or sac (SAC replay per task); " +
                     perFamily([](const FamilyDefaults& d) {
                       return std::string(d.data == metapref::OfflineData::SacReplay ? "sac" : "behaviour");
                     }))
      ->check(CLI::IsMember({"behaviour", "sac"}));
  app.add_option("--steps-per-task", a.stepsPerTask,
                 "transitions per task; " + perFamily([](const FamilyDefaults& d) { return numText(double(d.stepsPerTask)); }))
      ->check(inRange(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--comparisons-per-task", a.comparisonsPerTask,
                 "labelled pairs per task; " +
                     perFamily([](const FamilyDefaults& d) { return numText(double(d.comparisonsPerTask)); }))
      ->check(inRange(std::int64_t{0}, std::int64_t{1} << 32));
  app.add_option("--segment-length", a.segmentLength,
                 "steps per segment; " + perFamily([](const FamilyDefaults& d) { return numText(d.segmentLength); }))
      ->check(inRange(1, 100000));
  listOption(app, "--mix", a.mix,
                 "behaviour weights uniform,scripted,cross-task; " + perFamily([](const FamilyDefaults& d) {
                   return numText(d.uniformWeight) + "," + numText(d.scriptedWeight) + "," + numText(d.crossTaskWeight);
                 }), 0.0, 1e6, 3, 3);
  app.add_option("--noise", a.noise,
                 "Gaussian action noise of scripted/cross-task episodes; " +
                     perFamily([](const FamilyDefaults& d) { return numText(d.actionNoise); }))
      ->check(inRange(0.0, 1e6));
  app.add_option("--sac-warmup", a.sacWarmup,
                 "--data sac: random steps before each agent learns; " +
                     perFamily([](const FamilyDefaults& d) { return numText(double(d.sacWarmupSteps)); }))
      ->check(inRange(std::int64_t{0}, std::int64_t{1} << 32));
  listOption(app, "--sac-hidden", a.sacHidden,
                 "--data sac: the agents' hidden widths; " + perFamily([](const FamilyDefaults& d) { return listText(d.sacHidden, ','); }), Eigen::Index{1}, Eigen::Index{1} << 16);
  app.add_option("--sac-batch-size", a.sacBatchSize, "--data sac: the agents' batch size")
      ->capture_default_str()->check(inRange(Eigen::Index{1}, Eigen::Index{1} << 24));
  app.add_option("--episode-steps", a.episodeSteps, "episode time limit (0: the env's own)")
      ->capture_default_str()->check(inRange(0, 1 << 30));
  app.add_option("--discount", a.discount, "scripted teacher's discount (1 = B-Pref)")
      ->capture_default_str()->check(inRange(0.0, 1.0));
  app.add_option("--teacher", a.teacher, "scripted (the authors' oracle) or a B-Pref preset")
      ->capture_default_str()->check(CLI::IsMember(teachers));
  a.knobs.add(app);
  app.add_flag("--npy", a.npy, "also write the data and comparisons as NumPy arrays (DIR/npy/*.npy, numpy.load)");
  app.add_option("--threads", a.threads, "tasks collected in parallel")
      ->capture_default_str()->check(inRange(1, 256));
  return program::parseAndRun(
      "collect_data", app, argc, argv,
      [&] {
        applyFamilyDefaults(a, app, metapref::EnvironmentRegistry::builtin().defaults(a.env));
        a.knobs.collect(app);
      },
      [&] { return run(a); });
}
