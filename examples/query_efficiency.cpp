/**
 * @file examples/query_efficiency.cpp
 * @brief Offline query efficiency (no RL): preference accuracy on a held-out task against the
 *        number of labelled comparisons, for the few-shot adapter and the Adam baselines.  MIT License.
 *
 *   query_efficiency --env NAME --pretrained CKPT --out DIR [--goal A,B[,C]]
 *                    [--queries 6,12,24,48,96,192,384,768] [--seeds N] [--methods fewshot,init,scratch]
 *                    [--test N] [--pool-steps N] [--mix U,E] [--noise SIGMA] [--threads N] ...
 *
 * What it measures.  On the held-out task (--goal, default the family's evaluation task):
 *  - segments come from the distribution the RL loop sees early: episodes of the task driven by
 *    the uniform-random policy or by the task's scripted expert with Gaussian action noise
 *    (--mix weights, --noise; the expert only where the family has one), and pairs of segments
 *    are drawn uniformly (as the first, uniform feedback session does);
 *  - a fixed test set (--test, default 2000 comparisons) from its own rollouts, the same for
 *    every seed, labelled by the true reward (the authors' oracle: 0.99-discounted true returns);
 *  - per seed, a training pool of its own rollouts and max(--queries) labelled comparisons; the
 *    budget N uses the first N of them (nested prefixes), so a larger budget only adds labels;
 *  - per (method, budget, seed) one update of the method's updater on those N labels, from the
 *    method's start: `fewshot` FewShotAdapter from the checkpoint (reset to the meta-learned
 *    parameters, learned inner rates, Adam fallback), `init` ContinualAdam from the checkpoint's
 *    parameters, `scratch` ContinualAdam from a random start (PEBBLE's reward learning; the start
 *    depends on the seed only).  Updater options are the library's defaults unless given.
 *  - accuracy: the fraction of the test set's decisive pairs whose preferred segment gets the
 *    larger sum of the ensemble-mean reward.
 *
 * Outputs in DIR: results.json (a list of {method, queries, seed, accuracy} with the update's
 * epochs, final training-epoch accuracy, Adam fallback and wall seconds), summary.json (per
 * method the mean accuracy and its 95% t-interval half-width per budget, the fewest queries at
 * which the mean reaches 0.80, 0.85 and 0.90, null when never, and the checkpoint's zero-shot
 * test accuracy), accuracy.dat and accuracy.gp (the plot's data and gnuplot program) and
 * accuracy.png (mean and 95% band per method, log-scale x axis) when gnuplot is installed.
 * All files are written atomically.
 *
 * Determinism: every random stream is derived from --seed, the seed index and the budget, and
 * the (method, budget, seed) updates run in parallel on --threads workers, so the results do not
 * depend on --threads.  Bad arguments exit with code 2 and one line naming the argument.
 */
#include <spawn.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <metapref/core/parallel.hpp>
#include <metapref/data.hpp>
#include <metapref/env.hpp>
#include <metapref/meta.hpp>
#include <metapref/teacher.hpp>

#include "program_support.hpp"

extern char** environ;

namespace {
using namespace program;
namespace fs = std::filesystem;

using Model = metapref::RewardModel<>;
using FewShot = metapref::FewShotAdapter<Model>;
using Continual = metapref::ContinualAdam<Model>;

struct Args {
  std::string env = "point_mass";
  fs::path pretrained;
  fs::path out;
  std::vector<double> goal;
  std::vector<std::int64_t> queries{6, 12, 24, 48, 96, 192, 384, 768};
  int seeds = 5;
  std::uint64_t seed = 0;
  std::vector<std::string> methods{"fewshot", "init", "scratch"};
  std::int64_t test = 2000;
  std::int64_t poolSteps = 20000;
  std::int64_t testSteps = 20000;
  std::vector<double> mix;  // uniform, noisy expert (default 1,1; 1,0 without an expert)
  double noise = 0.3;
  int segmentLength = 0;  // (family)
  int episodeSteps = 0;
  std::vector<Eigen::Index> rewardHidden{256, 256, 256};
  int ensemble = 3;
  FewShot::Options fewshot;
  Continual::Options adam;
  int threads = 1;
};

//! A seed for stream (a, b) of the run: splitmix64 of the base seed and the indices.
std::uint64_t streamSeed(std::uint64_t base, std::uint64_t a, std::uint64_t b) {
  std::uint64_t z = base ^ (0x9E3779B97F4A7C15ull * (a + 1)) ^ (0xBF58476D1CE4E5B9ull * (b + 1));
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

//! Two-sided 95% Student-t quantile for `df` degrees of freedom (normal beyond 30).
double t95(int df) {
  static const double t[30] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                               2.201,  2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
                               2.080,  2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042};
  return df < 1 ? 0.0 : df <= 30 ? t[df - 1] : 1.960;
}

//! One measurement: method x budget x seed.
struct Job {
  std::size_t method = 0;
  std::size_t budget = 0;
  int seed = 0;
  double accuracy = 0.0;
  metapref::UpdateReport report;
  double seconds = 0.0;
};

//! Rollouts of the held-out task under the random / noisy-expert mixture.
metapref::TransitionDataset rollouts(const metapref::AnyEnvironment& env, const metapref::Task& goal,
                                     const Args& a, std::int64_t steps, metapref::Rng& rng) {
  metapref::CollectOptions co;
  co.stepsPerTask = steps;
  co.uniformWeight = a.mix[0];
  co.scriptedWeight = a.mix[1];
  co.crossTaskWeight = 0.0;
  co.actionNoise = a.noise;
  return metapref::collectDataset(env, {goal}, co, rng);
}

//! The checkpoint: family, input width and architecture checked (BadArgument otherwise).
metapref::MetaCheckpoint<float> loadCheckpoint(const Args& a, const Model& model) {
  using namespace metapref;
  if (!fs::is_regular_file(a.pretrained))
    throw BadArgument("--pretrained: no such file `" + a.pretrained.string() + "`");
  try {
    MetaCheckpoint<float> c = loadMetaCheckpoint<float>(a.pretrained);
    checkTaskFamily("--pretrained: `" + a.pretrained.string() + "`", a.env, c.taskFamily);
    if (!c.architecture.sizes.empty() && c.architecture.sizes.front() != model.inputDim())
      throw BadArgument("--pretrained: `" + a.pretrained.string() + "` holds a reward model for inputs of width " +
                        std::to_string(c.architecture.sizes.front()) + ", env " + a.env + " needs " +
                        std::to_string(model.inputDim()) + " (observation + action)");
    checkArchitecture("--pretrained `" + a.pretrained.string() + "`", ModelArchitecture::of(model), c.architecture);
    if (c.innerLr != PerTensorLr{}.name())
      throw BadArgument("--pretrained: inner-rate policy `" + c.innerLr + "`, expected `" + PerTensorLr{}.name() + "`");
    return c;
  } catch (const FormatError& e) {
    throw BadArgument(std::string("--pretrained: ") + e.what() +
                      " (pass the --reward-hidden and --ensemble the checkpoint was trained with)");
  } catch (const IoError& e) {
    throw BadArgument(std::string("--pretrained: ") + e.what());
  }
}

//! Runs `gnuplot script`; false if it could not be started or failed.
bool runGnuplot(const fs::path& script) {
  std::string prog = "gnuplot", arg = script.string();
  char* argv[] = {prog.data(), arg.data(), nullptr};
  pid_t pid = 0;
  if (posix_spawnp(&pid, "gnuplot", nullptr, nullptr, argv, environ) != 0) return false;
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return false;
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

int run(Args a) {
  using namespace metapref;
  const auto wallStart = std::chrono::steady_clock::now();
  // 1. Every argument, before any work.
  std::sort(a.queries.begin(), a.queries.end());
  a.queries.erase(std::unique(a.queries.begin(), a.queries.end()), a.queries.end());
  {
    std::vector<std::string> seen;
    for (const std::string& m : a.methods) {
      if (std::find(seen.begin(), seen.end(), m) != seen.end()) throw BadArgument("--methods: `" + m + "` given twice");
      seen.push_back(m);
    }
  }
  AnyEnvironment env = [&] {
    try {
      return makeEnvironment(a.env, {.maxEpisodeSteps = a.episodeSteps});
    } catch (const InvalidArgument& e) {
      throw BadArgument(std::string("--episode-steps: ") + e.what());
    }
  }();
  const TaskFamily family = makeTaskFamily(a.env);
  const Task goal = a.goal.empty() ? family.evaluation : Task(a.goal);
  if (goal.size() != family.evaluation.size())
    throw BadArgument("--goal: expected " + std::to_string(family.evaluation.size()) + " number(s) for " + a.env +
                      ", got " + std::to_string(goal.size()) + " " + goal.toString());
  try {
    env.setTask(goal);
  } catch (const Error& e) {
    throw BadArgument(std::string("--goal: ") + dynamic_cast<const std::exception&>(e).what());
  }
  if (a.mix.empty()) a.mix = {1.0, env.hasScriptedAction() ? 1.0 : 0.0};
  if (!(a.mix[0] + a.mix[1] > 0)) throw BadArgument("--mix: expected weights with a sum > 0, got 0,0");
  if (a.mix[1] > 0 && !env.hasScriptedAction())
    throw BadArgument("--mix: " + a.env + " has no scripted expert, expected the expert weight 0, got " +
                      numText(a.mix[1]));
  for (const auto& [flag, steps] : {std::pair{"--pool-steps", a.poolSteps}, std::pair{"--test-steps", a.testSteps}})
    if (steps < a.segmentLength)
      throw BadArgument(std::string(flag) + ": expected >= --segment-length = " + std::to_string(a.segmentLength) +
                        ", got " + std::to_string(steps));
  if (a.segmentLength > env.maxEpisodeSteps())
    throw BadArgument("--segment-length: expected <= the episode length " + std::to_string(env.maxEpisodeSteps()) +
                      ", got " + std::to_string(a.segmentLength));
  if (fs::exists(a.out) && !fs::is_directory(a.out))
    throw BadArgument("--out: `" + a.out.string() + "` exists and is not a folder");

  std::vector<Eigen::Index> sizes{env.observationDim() + env.actionDim()};
  sizes.insert(sizes.end(), a.rewardHidden.begin(), a.rewardHidden.end());
  sizes.push_back(1);
  Model model(Model::Network(sizes), a.ensemble);
  model.setThreads(1);  // the jobs run in parallel, each on one thread
  a.fewshot.threads = 1;
  a.adam.threads = 1;
  const bool needsCheckpoint = std::any_of(a.methods.begin(), a.methods.end(),
                                           [](const std::string& m) { return m != "scratch"; });
  std::optional<MetaCheckpoint<float>> ckpt;
  if (needsCheckpoint) {
    if (a.pretrained.empty())
      throw BadArgument("--pretrained: required by --methods fewshot and init (a checkpoint written by pretrain)");
    ckpt = loadCheckpoint(a, model);
  }
  try {
    a.fewshot.validate();
    a.adam.validate();
  } catch (const InvalidArgument& e) {
    throw BadArgument(std::string("updater options: ") + e.what());
  }

  // 2. Data: the fixed test set and each seed's training comparisons.
  const std::int64_t maxQueries = a.queries.back();
  std::cerr << "query_efficiency: " << a.env << " goal " << goal.toString() << ", methods";
  for (const std::string& m : a.methods) std::cerr << " " << m;
  std::cerr << ", budgets " << a.queries.front() << ".." << maxQueries << " x " << a.seeds << " seeds, test set "
            << a.test << " comparisons; rollouts mix " << numText(a.mix[0]) << "," << numText(a.mix[1])
            << " (random, noisy expert), noise " << numText(a.noise) << ", segments of " << a.segmentLength
            << " steps -> " << a.out.string() << "\n";
  ScriptedTeacher oracle({.discount = 0.99});
  ComparisonOptions cmp;
  cmp.segmentLength = a.segmentLength;
  std::vector<Comparison> test;
  {
    Rng rng(streamSeed(a.seed, 0xFFFF, 0));
    const TransitionDataset ds = rollouts(env, goal, a, a.testSteps, rng);
    cmp.perTask = a.test;
    test = makeComparisons(ds, 0, cmp, oracle, rng);
  }
  const PreferenceBatch<float> testBatch = PreferenceBatch<float>::fromComparisons(test);
  if (testBatch.decisiveCount() == 0) throw BadArgument("--test: no decisive comparison in the test set");
  std::vector<std::vector<Comparison>> train(static_cast<std::size_t>(a.seeds));
  std::vector<Eigen::VectorXf> scratchStart(static_cast<std::size_t>(a.seeds));
  for (int s = 0; s < a.seeds; ++s) {
    Rng rng(streamSeed(a.seed, static_cast<std::uint64_t>(s), 1));
    const TransitionDataset ds = rollouts(env, goal, a, a.poolSteps, rng);
    cmp.perTask = maxQueries;
    train[static_cast<std::size_t>(s)] = makeComparisons(ds, 0, cmp, oracle, rng);
    Rng init(streamSeed(a.seed, static_cast<std::uint64_t>(s), 2));
    scratchStart[static_cast<std::size_t>(s)] = model.initialParameters(init);
  }
  double zeroShot = std::nan("");
  if (ckpt) zeroShot = model.accuracy(ckpt->theta, testBatch).ensemble;
  std::cerr << "query_efficiency: data ready ("
            << fixed(std::chrono::duration<double>(std::chrono::steady_clock::now() - wallStart).count(), 1)
            << " s), " << testBatch.decisiveCount() << " decisive test pairs"
            << (ckpt ? ", zero-shot accuracy of the checkpoint " + fixed(zeroShot, 3) : std::string()) << "\n";

  // 3. The updates: every (method, budget, seed) from its method's start, in parallel.
  std::vector<Job> jobs;
  for (std::size_t m = 0; m < a.methods.size(); ++m)
    for (std::size_t b = 0; b < a.queries.size(); ++b)
      for (int s = 0; s < a.seeds; ++s) {
        Job j;
        j.method = m;
        j.budget = b;
        j.seed = s;
        jobs.push_back(j);
      }
  // Largest budgets first, so the long updates do not end the run alone.
  std::stable_sort(jobs.begin(), jobs.end(), [](const Job& x, const Job& y) { return x.budget > y.budget; });
  std::mutex print;
  int done = 0;
  parallelFor(static_cast<int>(jobs.size()), a.threads, [&](int k) {
    Job& j = jobs[static_cast<std::size_t>(k)];
    const auto t0 = std::chrono::steady_clock::now();
    const std::string& method = a.methods[j.method];
    const std::vector<Comparison>& all = train[static_cast<std::size_t>(j.seed)];
    const std::span<const Comparison> labels(all.data(), static_cast<std::size_t>(a.queries[j.budget]));
    Rng rng(streamSeed(a.seed, static_cast<std::uint64_t>(j.seed), 1000 + j.budget));
    const bool decisive = std::any_of(labels.begin(), labels.end(), [](const Comparison& c) {
      return c.label == Label::FirstPreferred || c.label == Label::SecondPreferred;
    });
    Eigen::VectorXf theta;
    if (method == "fewshot") {
      FewShot u(model, ckpt->theta, PerTensorLr({.positive = ckpt->positiveRates}), ckpt->rates, ckpt->innerSteps,
                a.fewshot);
      if (decisive) j.report = u.update(labels, rng);
      theta = u.parameters();
    } else {
      Continual u(model, method == "init" ? ckpt->theta : scratchStart[static_cast<std::size_t>(j.seed)], a.adam);
      if (decisive) j.report = u.update(labels, rng);
      theta = u.parameters();
    }
    j.accuracy = model.accuracy(theta, testBatch).ensemble;
    j.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::lock_guard<std::mutex> lock(print);
    ++done;
    std::cerr << "query_efficiency: " << done << "/" << jobs.size() << " " << method << " N=" << a.queries[j.budget]
              << " seed " << j.seed << ": accuracy " << fixed(j.accuracy, 3) << " (" << j.report.epochs << " epochs"
              << (j.report.fellBackToAdam ? ", Adam fallback" : "") << ", " << fixed(j.seconds, 1) << " s)\n";
  });
  std::sort(jobs.begin(), jobs.end(), [](const Job& x, const Job& y) {
    return std::tie(x.method, x.budget, x.seed) < std::tie(y.method, y.budget, y.seed);
  });

  // 4. results.json, summary.json, the plot.
  fs::create_directories(a.out);
  nlohmann::json results = nlohmann::json::array();
  for (const Job& j : jobs)
    results.push_back({{"method", a.methods[j.method]},
                       {"queries", a.queries[j.budget]},
                       {"seed", j.seed},
                       {"accuracy", j.accuracy},
                       {"epochs", j.report.epochs},
                       {"train_accuracy", j.report.finalAccuracy},
                       {"fell_back_to_adam", j.report.fellBackToAdam},
                       {"seconds", j.seconds}});
  writeFileAtomically(a.out / "results.json", results.dump(1) + "\n");

  const double thresholds[] = {0.80, 0.85, 0.90};
  nlohmann::json summary;
  summary["env"] = a.env;
  summary["goal"] = goal.params;
  summary["seeds"] = a.seeds;
  summary["test_comparisons"] = a.test;
  summary["test_decisive"] = testBatch.decisiveCount();
  summary["queries"] = a.queries;
  summary["zero_shot_accuracy"] = ckpt ? nlohmann::json(zeroShot) : nlohmann::json(nullptr);
  if (ckpt) {
    Eigen::VectorXf rates;
    detail::effectiveRates(PerTensorLr({.positive = ckpt->positiveRates}), ckpt->rates, rates);
    summary["inner_rates"] = std::vector<float>(rates.data(), rates.data() + rates.size());
  }
  std::ostringstream dat;
  nlohmann::json methods;
  for (std::size_t m = 0; m < a.methods.size(); ++m) {
    nlohmann::json jm;
    std::vector<double> means, halves, epochs;
    std::vector<int> fallbacks;
    dat << "# " << a.methods[m] << ": queries mean low high\n";
    for (std::size_t b = 0; b < a.queries.size(); ++b) {
      double sum = 0.0, sq = 0.0, ep = 0.0;
      int fb = 0;
      for (const Job& j : jobs)
        if (j.method == m && j.budget == b) {
          sum += j.accuracy;
          sq += j.accuracy * j.accuracy;
          ep += j.report.epochs;
          fb += j.report.fellBackToAdam ? 1 : 0;
        }
      const double n = a.seeds, mean = sum / n;
      const double var = a.seeds > 1 ? std::max(0.0, (sq - n * mean * mean) / (n - 1)) : 0.0;
      const double half = t95(a.seeds - 1) * std::sqrt(var / n);
      means.push_back(mean);
      halves.push_back(half);
      epochs.push_back(ep / n);
      fallbacks.push_back(fb);
      dat << a.queries[b] << " " << mean << " " << mean - half << " " << mean + half << "\n";
    }
    dat << "\n\n";
    jm["mean_accuracy"] = means;
    jm["ci95_half_width"] = halves;
    jm["mean_epochs"] = epochs;
    jm["adam_fallbacks"] = fallbacks;
    nlohmann::json fewest;
    for (double t : thresholds) {
      nlohmann::json v = nullptr;
      for (std::size_t b = 0; b < a.queries.size(); ++b)
        if (means[b] >= t) {
          v = a.queries[b];
          break;
        }
      fewest[fixed(t, 2)] = v;
    }
    jm["fewest_queries"] = fewest;
    methods[a.methods[m]] = jm;
  }
  summary["methods"] = methods;
  summary["wall_seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - wallStart).count();
  writeFileAtomically(a.out / "summary.json", summary.dump(2) + "\n");

  writeFileAtomically(a.out / "accuracy.dat", dat.str());
  std::ostringstream gp;
  const fs::path png = a.out / "accuracy.png", tmp = a.out / "accuracy.png.tmp";
  gp << "set terminal pngcairo size 900,600 enhanced font 'DejaVu Sans,11'\n"
     << "set output '" << tmp.string() << "'\n"
     << "set title noenhanced '" << a.env << " goal " << goal.toString() << ": test accuracy (" << testBatch.decisiveCount()
     << " pairs), mean and 95% t-interval over " << a.seeds << " seeds'\n"
     << "set logscale x 2\nset xlabel 'labelled comparisons (queries)'\nset ylabel 'preference accuracy'\n"
     << "set key bottom right noenhanced\nset grid\nset yrange [0.4:1]\nset xrange [" << double(a.queries.front()) / 1.3
     << ":" << double(a.queries.back()) * 1.3 << "]\nset xtics (";
  for (std::size_t b = 0; b < a.queries.size(); ++b) gp << (b ? ", " : "") << "'" << a.queries[b] << "' " << a.queries[b];
  gp << ")\nset style fill transparent solid 0.2 noborder\nplot ";
  const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd"};
  for (std::size_t m = 0; m < a.methods.size(); ++m) {
    const std::string c = colours[m % 4], d = "'" + (a.out / "accuracy.dat").string() + "'";
    gp << (m ? ", " : "") << d << " index " << m << " using 1:3:4 with filledcurves lc rgb '" << c << "' notitle, "
       << d << " index " << m << " using 1:2 with linespoints lw 2 pt 7 lc rgb '" << c << "' title '" << a.methods[m]
       << "'";
  }
  if (ckpt) gp << ", " << zeroShot << " with lines dt 2 lc rgb 'gray' title 'zero-shot (checkpoint)'";
  gp << "\nset output\n";
  writeFileAtomically(a.out / "accuracy.gp", gp.str());
  if (runGnuplot(a.out / "accuracy.gp")) {
    fs::rename(tmp, png);
  } else {
    std::error_code ec;
    fs::remove(tmp, ec);
    std::cerr << "query_efficiency: gnuplot failed or is not installed (Debian: gnuplot-nox); accuracy.png not "
                 "written, run `gnuplot "
              << (a.out / "accuracy.gp").string() << "` later\n";
  }

  for (std::size_t m = 0; m < a.methods.size(); ++m) {
    const nlohmann::json& jm = methods[a.methods[m]];
    std::cout << "query_efficiency: " << a.methods[m] << ":";
    for (std::size_t b = 0; b < a.queries.size(); ++b)
      std::cout << " " << a.queries[b] << ":" << fixed(jm["mean_accuracy"][b].get<double>(), 3);
    std::cout << "  fewest for 0.80/0.85/0.90:";
    for (double t : thresholds) {
      const nlohmann::json& v = jm["fewest_queries"][fixed(t, 2)];
      std::cout << " " << (v.is_null() ? std::string("-") : std::to_string(v.get<std::int64_t>()));
    }
    std::cout << "\n";
  }
  std::cout << "query_efficiency: wrote " << (a.out / "summary.json").string() << " ("
            << fixed(std::chrono::duration<double>(std::chrono::steady_clock::now() - wallStart).count(), 1)
            << " s)\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Offline query efficiency: test accuracy of the reward model on a held-out task against the\n"
               "number of labelled comparisons, for few-shot adaptation (fewshot), Adam from the meta-learned\n"
               "start (init) and Adam from a random start (scratch, PEBBLE's reward learning)."};
  app.get_formatter()->column_width(34);
  Args a;
  const std::vector<std::string> envs = metapref::EnvironmentRegistry::builtin().names();
  app.add_option("--env", a.env, "task family")->capture_default_str()->check(CLI::IsMember(envs));
  app.add_option("--pretrained", a.pretrained, "meta-learned checkpoint from pretrain (required by fewshot and init)");
  app.add_option("--out", a.out, "output folder (created)")->required();
  app.add_option("--goal", a.goal, "held-out task parameters A[,B[,C]] (default: the family's evaluation task)")
      ->delimiter(',')->expected(1, 3)->allow_extra_args(false);
  app.add_option("--queries", a.queries, "budgets: labelled comparisons per update")
      ->delimiter(',')->capture_default_str()->check(atLeast(1));
  app.add_option("--seeds", a.seeds, "seeds per budget (training data, update order, scratch start)")
      ->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--seed", a.seed, "base seed of every random stream")->capture_default_str();
  app.add_option("--methods", a.methods, "methods: fewshot, init, scratch")
      ->delimiter(',')->capture_default_str()->check(CLI::IsMember({"fewshot", "init", "scratch"}));
  app.add_option("--test", a.test, "test comparisons (the study uses >= 2000)")->capture_default_str()->check(atLeast(1));
  app.add_option("--pool-steps", a.poolSteps, "transitions of the held-out task per seed, the training segments' pool")
      ->capture_default_str()->check(atLeast(1));
  app.add_option("--test-steps", a.testSteps, "transitions of the held-out task for the test segments")
      ->capture_default_str()->check(atLeast(1));
  app.add_option("--mix", a.mix, "weights of uniform-random and noisy-expert episodes (default 1,1; 1,0 without an expert)")
      ->delimiter(',')->expected(2)->check(CLI::Range(0.0, 1e6));
  app.add_option("--noise", a.noise, "Gaussian action noise of the expert")->capture_default_str()->check(CLI::Range(0.0, 1e6));
  app.add_option("--segment-length", a.segmentLength,
                 "steps per segment; " +
                     perFamily([](const metapref::FamilyDefaults& d) { return std::to_string(d.segmentLength); }))
      ->check(CLI::Range(1, 100000));
  app.add_option("--episode-steps", a.episodeSteps, "episode time limit (0: the env's own: " + episodeLengths() + ")")
      ->capture_default_str()->check(CLI::Range(0, 1 << 30));
  app.add_option("--reward-hidden", a.rewardHidden, "reward network hidden widths (must match --pretrained)")
      ->delimiter(',')->capture_default_str()->check(CLI::Range(Eigen::Index{1}, Eigen::Index{1} << 16));
  app.add_option("--ensemble", a.ensemble, "reward ensemble members E (must match --pretrained)")
      ->capture_default_str()->check(CLI::Range(1, 64));
  app.add_option("--fewshot-target", a.fewshot.targetAccuracy, "fewshot: stop when an epoch's accuracy reaches it")
      ->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--fewshot-fallback-epochs", a.fewshot.epochsBeforeFallback,
                 "fewshot: inner-rate epochs before the Adam fallback")
      ->capture_default_str()->check(CLI::Range(0, 1 << 20));
  app.add_option("--fewshot-max-epochs", a.fewshot.maxEpochs, "fewshot: cap on epochs in all")
      ->capture_default_str()->check(CLI::Range(1, 1 << 24));
  app.add_option("--fewshot-min-steps", a.fewshot.minInnerSteps,
                 "fewshot: learned-rate steps before the accuracy rule may stop (0: the authors' rule; the "
                 "checkpoint's K matches meta-training)")
      ->capture_default_str()->check(CLI::Range(0, 1 << 20));
  app.add_option("--adam-target", a.adam.targetAccuracy, "init, scratch: stop when an epoch's accuracy reaches it")
      ->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--adam-max-epochs", a.adam.maxEpochs, "init, scratch: cap on epochs per update")
      ->capture_default_str()->check(CLI::Range(1, 1 << 24));
  app.add_option("--threads", a.threads, "worker threads over the updates (results do not depend on it)")
      ->capture_default_str()->check(CLI::Range(1, 256));
  return program::parseAndRun(
      "query_efficiency", app, argc, argv,
      [&] {
        if (app.count("--segment-length") == 0)
          a.segmentLength = metapref::EnvironmentRegistry::builtin().defaults(a.env).segmentLength;
      },
      [&] { return run(a); });
}
