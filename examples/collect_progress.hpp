/**
 * @file examples/collect_progress.hpp
 * @brief Offline data collection with one progress line per task on stderr (collect_data,
 *        pretrain).  MIT License.
 *
 * The same data as collectDataset() / collectSacDataset() (one seed drawn per task, in order,
 * then the tasks in parallel), so a program's results do not change with the progress lines.
 */
#ifndef METAPREF_EXAMPLES_COLLECT_PROGRESS_HPP
#define METAPREF_EXAMPLES_COLLECT_PROGRESS_HPP

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <iostream>
#include <mutex>
#include <string>
#include <vector>

#include <metapref/data.hpp>
#include <metapref/data/sac_data.hpp>
#include <metapref/env.hpp>

#include "program_support.hpp"

namespace program {

/**
 * Collects every task of `tasks` (in order): SAC replay data (sac) or behaviour-policy rollouts
 * (co).  After each task, "NAME: data K/N: task T, E episodes, ... (S s)" on stderr, where S
 * counts from `start`.
 */
inline metapref::TransitionDataset collectWithProgress(const char* name, const metapref::AnyEnvironment& env,
                                                       const std::vector<metapref::Task>& tasks, bool sac,
                                                       const metapref::CollectOptions& co,
                                                       const metapref::SacDataOptions& so, metapref::Rng& rng,
                                                       std::chrono::steady_clock::time_point start) {
  using namespace metapref;
  (sac ? so.validate() : co.validate());
  std::vector<std::uint64_t> seeds(tasks.size());
  for (auto& s : seeds) s = rng();  // one draw per task, in order (collectDataset's seeding)
  std::vector<TaskData> data(tasks.size());
  std::mutex print;
  int done = 0;
  parallelFor(static_cast<int>(tasks.size()), sac ? so.threads : co.threads, [&](int k) {
    const auto i = static_cast<std::size_t>(k);
    AnyEnvironment local = env;
    Rng g(seeds[i]);
    SacTaskReport rep;
    data[i] = sac ? collectSacTask(local, tasks[i], so, g, &rep) : collectTask(local, tasks[i], tasks, co, g);
    const std::lock_guard<std::mutex> lock(print);
    ++done;
    std::cerr << name << ": " << (sac ? "SAC data " : "data ") << done << "/" << tasks.size() << ": task "
              << tasks[i].toString() << ", " << data[i].episodes().size() << " episodes, mean reward "
              << fixed(data[i].size() ? data[i].rewards.mean() : 0.0, 3);
    if (sac) {
      double last = 0.0;
      const std::size_t n = std::min<std::size_t>(3, rep.episodeReturns.size());
      for (std::size_t j = rep.episodeReturns.size() - n; j < rep.episodeReturns.size(); ++j)
        last += rep.episodeReturns[j] / static_cast<double>(n);
      std::cerr << ", "
                << (n ? "mean return of the last " + std::to_string(n) + " " + fixed(last, 1)
                      : std::string("no episode ended"))
                << ", " << rep.updates << " updates";
    }
    std::cerr << " (" << fixed(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 1)
              << " s)\n";
  });
  TransitionDataset ds(std::string(env.name()), env.observationDim(), env.actionDim());
  for (auto& d : data) ds.addTask(std::move(d));
  return ds;
}

}  // namespace program

#endif
