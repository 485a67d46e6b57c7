/**
 * @file examples/collect_data.cpp
 * @brief Collects a task family's offline transitions and artificial comparisons.  MIT License.
 *
 *   collect_data --env NAME --out DIR [--seed N] [--data behaviour|sac]
 *                [--steps-per-task N] [--comparisons-per-task N] [--segment-length K]
 *                [--mix UNIFORM,SCRIPTED,CROSS] [--noise SIGMA] [--sac-warmup N]
 *                [--sac-hidden H1,...] [--sac-batch-size B] [--episode-steps N]
 *                [--discount GAMMA] [--teacher oracle|mistake|noisy|skip|myopic|equal] [--threads N]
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
 * then prints one line per file.  Bad arguments print one line and exit with code 2; run-time
 * failures (I/O) exit with code 1.
 */
#include <algorithm>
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
#include <metapref/data/sac_data.hpp>
#include <metapref/env.hpp>
#include <metapref/teacher.hpp>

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
  const EnvironmentRegistry registry = EnvironmentRegistry::builtin();
  const AnyEnvironment env = registry.make(a.env, {.maxEpisodeSteps = a.episodeSteps});
  const bool sac = a.data == "sac";
  const TaskFamily family = registry.family(a.env);
  const std::vector<Task> tasks = family.all();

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

  Rng rng(a.seed);
  const TransitionDataset ds = sac ? collectSacDataset(env, tasks, so, rng) : collectDataset(env, tasks, co, rng);

  std::vector<std::vector<Comparison>> comparisons;
  if (a.teacher == "scripted") {
    ScriptedTeacher t({.discount = a.discount});
    comparisons = makeAllComparisons(ds, cmp, t, rng);
  } else {
    NoisyTeacher t(NoisyTeacherOptions::preset(a.teacher));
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

  std::filesystem::create_directories(a.out);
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
  writeFileAtomically(manifestPath, m.dump(2) + "\n");

  std::cout << "collect_data: env " << a.env << ", " << tasks.size() << " tasks ("
            << family.train.size() << " train), seed " << a.seed << "\n";
  std::cout << "wrote " << dataPath.string() << ": " << ds.transitionCount() << " transitions ("
            << humanBytes(std::filesystem::file_size(dataPath)) << ", crc32 " << set.datasetChecksum << ")\n";
  std::cout << "wrote " << cmpPath.string() << ": " << set.size() << " comparisons of "
            << a.segmentLength << " steps by the " << a.teacher << " teacher ("
            << humanBytes(std::filesystem::file_size(cmpPath)) << ")\n";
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
  app.add_option("--seed", a.seed, "random seed")->capture_default_str();
  using metapref::FamilyDefaults;
  app.add_option("--data", a.data,
                 "behaviour (policy rollouts, --mix) or sac (SAC replay per task); " +
                     perFamily([](const FamilyDefaults& d) {
                       return std::string(d.data == metapref::OfflineData::SacReplay ? "sac" : "behaviour");
                     }))
      ->check(CLI::IsMember({"behaviour", "sac"}));
  app.add_option("--steps-per-task", a.stepsPerTask,
                 "transitions per task; " + perFamily([](const FamilyDefaults& d) { return numText(double(d.stepsPerTask)); }))
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--comparisons-per-task", a.comparisonsPerTask,
                 "labelled pairs per task; " +
                     perFamily([](const FamilyDefaults& d) { return numText(double(d.comparisonsPerTask)); }))
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 32));
  app.add_option("--segment-length", a.segmentLength,
                 "steps per segment; " + perFamily([](const FamilyDefaults& d) { return numText(d.segmentLength); }))
      ->check(CLI::Range(1, 100000));
  app.add_option("--mix", a.mix,
                 "behaviour weights uniform,scripted,cross-task; " + perFamily([](const FamilyDefaults& d) {
                   return numText(d.uniformWeight) + "," + numText(d.scriptedWeight) + "," + numText(d.crossTaskWeight);
                 }))
      ->delimiter(',')->expected(3)->check(CLI::Range(0.0, 1e6));
  app.add_option("--noise", a.noise,
                 "Gaussian action noise of scripted/cross-task episodes; " +
                     perFamily([](const FamilyDefaults& d) { return numText(d.actionNoise); }))
      ->check(CLI::Range(0.0, 1e6));
  app.add_option("--sac-warmup", a.sacWarmup,
                 "--data sac: random steps before each agent learns; " +
                     perFamily([](const FamilyDefaults& d) { return numText(double(d.sacWarmupSteps)); }))
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 32));
  app.add_option("--sac-hidden", a.sacHidden,
                 "--data sac: the agents' hidden widths; " + perFamily([](const FamilyDefaults& d) { return listText(d.sacHidden, ','); }))
      ->delimiter(',')->check(CLI::Range(Eigen::Index{1}, Eigen::Index{1} << 16));
  app.add_option("--sac-batch-size", a.sacBatchSize, "--data sac: the agents' batch size")
      ->capture_default_str()->check(CLI::Range(Eigen::Index{1}, Eigen::Index{1} << 24));
  app.add_option("--episode-steps", a.episodeSteps, "episode time limit (0: the env's own)")
      ->capture_default_str()->check(CLI::Range(0, 1 << 30));
  app.add_option("--discount", a.discount, "scripted teacher's discount (1 = B-Pref)")
      ->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--teacher", a.teacher, "scripted (the authors' oracle) or a B-Pref preset")
      ->capture_default_str()->check(CLI::IsMember(teachers));
  app.add_option("--threads", a.threads, "tasks collected in parallel")
      ->capture_default_str()->check(CLI::Range(1, 256));
  return program::parseAndRun(
      "collect_data", app, argc, argv,
      [&] { applyFamilyDefaults(a, app, metapref::EnvironmentRegistry::builtin().defaults(a.env)); },
      [&] { return run(a); });
}
