/**
 * @file examples/collect_data.cpp
 * @brief Collects a task family's offline transitions and artificial comparisons.  MIT License.
 *
 *   collect_data --env point_mass|point_mass_barrier|reacher --out DIR [--seed N]
 *                [--steps-per-task N] [--comparisons-per-task N] [--segment-length K]
 *                [--mix UNIFORM,SCRIPTED,CROSS] [--noise SIGMA] [--discount GAMMA]
 *                [--teacher oracle|mistake|noisy|skip|myopic|equal] [--threads N]
 *
 * Writes DIR/dataset.mpds (TransitionDataset), DIR/comparisons.mpcmp (ComparisonSet, indexing
 * the dataset) and DIR/manifest.json (env, tasks with their roles, counts, options, checksum),
 * then prints one line per file.  Bad arguments print one line and exit with code 2; run-time
 * failures (I/O) exit with code 1.
 */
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
#include <metapref/env.hpp>
#include <metapref/teacher.hpp>

namespace {

struct Args {
  std::string env;
  std::filesystem::path out;
  std::uint64_t seed = 0;
  std::int64_t stepsPerTask = 25000;
  std::int64_t comparisonsPerTask = 4000;
  int segmentLength = 10;
  std::vector<double> mix{1.0, 0.0, 0.0};
  double noise = 0.3;
  double discount = 0.99;
  std::string teacher = "scripted";
  int threads = 1;
};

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
  const AnyEnvironment env = registry.make(a.env);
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
  ComparisonOptions cmp;
  cmp.perTask = a.comparisonsPerTask;
  cmp.segmentLength = a.segmentLength;
  cmp.validate();

  Rng rng(a.seed);
  const TransitionDataset ds = collectDataset(env, tasks, co, rng);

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
                  {"behaviour_mix", {{"uniform", a.mix[0]}, {"scripted", a.mix[1]}, {"cross_task", a.mix[2]}}},
                  {"action_noise", a.noise}};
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
  app.add_option("--steps-per-task", a.stepsPerTask, "transitions per task")
      ->capture_default_str()->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 32));
  app.add_option("--comparisons-per-task", a.comparisonsPerTask, "labelled pairs per task")
      ->capture_default_str()->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 32));
  app.add_option("--segment-length", a.segmentLength, "steps per segment")
      ->capture_default_str()->check(CLI::Range(1, 100000));
  app.add_option("--mix", a.mix, "behaviour weights uniform,scripted,cross-task")
      ->delimiter(',')->expected(3)->capture_default_str()->check(CLI::Range(0.0, 1e6));
  app.add_option("--noise", a.noise, "Gaussian action noise of scripted/cross-task episodes")
      ->capture_default_str()->check(CLI::Range(0.0, 1e6));
  app.add_option("--discount", a.discount, "scripted teacher's discount (1 = B-Pref)")
      ->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--teacher", a.teacher, "scripted (the authors' oracle) or a B-Pref preset")
      ->capture_default_str()->check(CLI::IsMember(teachers));
  app.add_option("--threads", a.threads, "tasks collected in parallel")
      ->capture_default_str()->check(CLI::Range(1, 256));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::string msg = e.what();
    for (char& c : msg)
      if (c == '\n') c = ' ';
    std::cerr << "collect_data: " << msg << " (see --help)\n";
    return 2;
  }
  try {
    return run(a);
  } catch (const metapref::InvalidArgument& e) {
    std::cerr << "collect_data: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "collect_data: " << e.what() << "\n";
    return 1;
  }
}
