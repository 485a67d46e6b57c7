/**
 * @file data/sac_data.hpp
 * @brief Pre-training data as the replay data of SAC agents, one trained per task on that task's
 *        true reward (the paper's Cheetah Velocity data).  MIT License.
 *
 * For each task, a fresh rl::Sac agent (networks initialised from the task's generator) runs
 * `stepsPerTask` environment steps: the first `warmupSteps` with uniform random actions, then
 * with actions sampled from its policy; after the warm-up it makes `updatesPerStep` updates per
 * step on batches from its replay buffer with the environment's reward (rl::TrueReward).  Every
 * transition it experiences is kept, in order, so the task's data is exactly the agent's replay
 * data: early, poor behaviour first and increasingly competent behaviour later, which is what
 * makes comparisons drawn from it informative.  An episode cut by the budget has its last
 * transition marked truncated.
 *
 * The agent acts in [-1, 1]^|A|; an action u is applied to the environment as
 * low + (u + 1) (high - low) / 2 and stored as applied.
 *
 * Budget: the paper trains on the order of 10^5-10^6 steps per task; the default here is 10^5
 * steps per task (500-step episodes: 200 episodes), which at the paper's network size costs
 * about one SAC update per step, so programs choose the budget (tests use a few hundred steps
 * with small networks).
 *
 * Determinism: each task's generator is seeded by one draw from the caller's generator, in task
 * order, so the dataset does not depend on `threads`.
 */
#ifndef METAPREF_DATA_SAC_DATA_HPP
#define METAPREF_DATA_SAC_DATA_HPP

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/core/random.hpp"
#include "metapref/data/dataset.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/rl/replay_buffer.hpp"
#include "metapref/rl/reward_source.hpp"
#include "metapref/rl/sac.hpp"

namespace metapref {

//! How to collect SAC replay data.
struct SacDataOptions {
  std::int64_t stepsPerTask = 100000;  //!< environment steps (= transitions kept) per task
  std::int64_t warmupSteps = 5000;     //!< uniform random steps before the agent acts and learns
  int updatesPerStep = 1;              //!< SAC updates per environment step after the warm-up
  rl::Sac<float>::Options sac;         //!< agent options (default: 3 x 256, batch 512)
  int threads = 1;                     //!< tasks trained in parallel (results do not depend on it)

  void validate() const {
    constexpr std::string_view w = "metapref::SacDataOptions::validate()";
    if (stepsPerTask < 1) detail::fail(w, "stepsPerTask", ">= 1", stepsPerTask);
    if (warmupSteps < 0) detail::fail(w, "warmupSteps", ">= 0", warmupSteps);
    if (updatesPerStep < 0) detail::fail(w, "updatesPerStep", ">= 0", updatesPerStep);
    if (threads < 1) detail::fail(w, "threads", ">= 1", threads);
    sac.validate();
  }
};

//! What happened while collecting one task.
struct SacTaskReport {
  Task task;                          //!< the task
  std::vector<double> episodeReturns;  //!< undiscounted return of every finished episode, in order
  std::int64_t updates = 0;           //!< SAC updates made
};

/**
 * Trains a SAC agent on `env`'s true reward for `task` and returns its replay data (see the file
 * comment).  `env` is set to `task`.
 */
template <Environment Env>
TaskData collectSacTask(Env& env, const Task& task, const SacDataOptions& options, Rng& rng,
                        SacTaskReport* report = nullptr) {
  options.validate();
  env.setTask(task);
  const Eigen::Index ds = env.observationDim(), da = env.actionDim();
  const Eigen::VectorXd lo = env.actionLow(), hi = env.actionHigh();
  rl::Sac<float> agent(ds, da, options.sac, rng);
  rl::ReplayBuffer<float> buffer(ds, da, {.capacity = static_cast<Eigen::Index>(options.stepsPerTask)});
  rl::TrueReward reward;
  TaskData d;
  d.task = task;
  d.resize(static_cast<Eigen::Index>(options.stepsPerTask), ds, da);
  SacTaskReport rep;
  rep.task = task;
  Eigen::VectorXd u(da), a(da);
  Observation obs = env.reset(rng);
  double episodeReturn = 0;
  for (Eigen::Index t = 0; t < static_cast<Eigen::Index>(options.stepsPerTask); ++t) {
    if (t < options.warmupSteps) {
      for (Eigen::Index j = 0; j < da; ++j) u(j) = uniform(rng, -1.0, 1.0);
    } else {
      agent.act(obs, rng, u);
    }
    a = lo + (u.array() + 1.0).matrix().cwiseProduct(hi - lo) / 2.0;
    a = a.cwiseMax(lo).cwiseMin(hi);
    const StepResult r = env.step(a);
    const auto i = static_cast<std::size_t>(t);
    const bool last = t + 1 == static_cast<Eigen::Index>(options.stepsPerTask);
    d.observations.row(t) = obs.transpose();
    d.actions.row(t) = a.transpose();
    d.rewards(t) = r.reward;
    d.nextObservations.row(t) = r.observation.transpose();
    d.terminated[i] = r.terminated;
    d.truncated[i] = r.truncated || (!r.terminated && last);
    buffer.add(obs, u, r.reward, r.observation, r.terminated, r.truncated);
    episodeReturn += r.reward;
    if (t >= options.warmupSteps)
      for (int k = 0; k < options.updatesPerStep; ++k) {
        agent.update(buffer, reward, rng);
        ++rep.updates;
      }
    if (r.done()) {
      rep.episodeReturns.push_back(episodeReturn);
      episodeReturn = 0;
      if (!last) obs = env.reset(rng);
    } else {
      obs = r.observation;
    }
  }
  if (report) *report = std::move(rep);
  return d;
}

/**
 * Collects SAC replay data for every task of `tasks` (in order) into one dataset; `env` is
 * copied per task.  `reports`, if given, receives one SacTaskReport per task.
 */
template <Environment Env>
TransitionDataset collectSacDataset(const Env& env, const std::vector<Task>& tasks, const SacDataOptions& options,
                                    Rng& rng, std::vector<SacTaskReport>* reports = nullptr) {
  options.validate();
  detail::checkPositive("metapref::collectSacDataset()", "number of tasks", static_cast<Eigen::Index>(tasks.size()));
  std::vector<std::uint64_t> seeds(tasks.size());
  for (auto& s : seeds) s = rng();
  std::vector<TaskData> data(tasks.size());
  std::vector<SacTaskReport> reps(tasks.size());
  parallelFor(static_cast<int>(tasks.size()), options.threads, [&](int k) {
    const auto i = static_cast<std::size_t>(k);
    Env local = env;
    Rng g(seeds[i]);
    data[i] = collectSacTask(local, tasks[i], options, g, &reps[i]);
  });
  TransitionDataset ds(std::string(env.name()), env.observationDim(), env.actionDim());
  for (auto& d : data) ds.addTask(std::move(d));
  if (reports) *reports = std::move(reps);
  return ds;
}

}  // namespace metapref

#endif
