/**
 * @file data/collect.hpp
 * @brief Rollout collection under behaviour policies into a TransitionDataset.  MIT License.
 *
 * Each episode of a task picks one behaviour policy at random, with the weights of
 * CollectOptions:
 *  - uniform random: a_i ~ U[low_i, high_i] (the authors' point-mass / reacher datasets use only
 *    this, so it is the default);
 *  - scripted: the environment's goal-seeking controller for the episode's own task plus
 *    Gaussian noise, a = clip(pi*(s; task) + sigma N(0, I));
 *  - cross-task: the same controller aimed at another task of the family (drawn uniformly
 *    among the others for the episode), plus the same noise, so the data holds competent
 *    behaviour that is wrong for this task, as in the authors' Meta-World collection.
 *
 * Episodes run until the environment terminates or truncates them; the per-task budget
 * `stepsPerTask` is exact, and an episode cut by it has its last transition marked truncated.
 *
 * Determinism: tasks are collected from per-task generators seeded by one draw each from the
 * caller's generator, in task order, so the dataset depends only on that generator's state, not
 * on `threads`.
 */
#ifndef METAPREF_DATA_COLLECT_HPP
#define METAPREF_DATA_COLLECT_HPP

#include <cstdint>
#include <functional>
#include <limits>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/core/random.hpp"
#include "metapref/data/dataset.hpp"
#include "metapref/envs/concepts.hpp"

namespace metapref {

//! Which behaviour policy drove an episode.
enum class BehaviourPolicy : std::uint8_t { UniformRandom = 0, Scripted = 1, CrossTask = 2 };

//! How to collect offline data.
struct CollectOptions {
  std::int64_t stepsPerTask = 25000;  //!< transitions per task (the authors' README value)
  double uniformWeight = 1.0;         //!< relative frequency of uniform-random episodes
  double scriptedWeight = 0.0;        //!< ... of scripted goal-seeking episodes
  double crossTaskWeight = 0.0;       //!< ... of episodes aimed at another task
  double actionNoise = 0.3;           //!< Gaussian std added to scripted / cross-task actions
  int threads = 1;                    //!< tasks collected in parallel (results do not depend on it)

  void validate() const {
    constexpr std::string_view w = "metapref::CollectOptions::validate()";
    const double inf = std::numeric_limits<double>::infinity();
    if (stepsPerTask < 1) detail::fail(w, "stepsPerTask", ">= 1", stepsPerTask);
    detail::checkRange(w, "uniformWeight", uniformWeight, 0.0, inf);
    detail::checkRange(w, "scriptedWeight", scriptedWeight, 0.0, inf);
    detail::checkRange(w, "crossTaskWeight", crossTaskWeight, 0.0, inf);
    if (!(uniformWeight + scriptedWeight + crossTaskWeight > 0))
      detail::fail(w, "sum of the policy weights", "> 0", 0);
    detail::checkRange(w, "actionNoise", actionNoise, 0.0, inf);
    if (threads < 1) detail::fail(w, "threads", ">= 1", threads);
  }
};

//! A uniform action within the environment's bounds.
template <Environment Env>
Eigen::VectorXd uniformAction(const Env& env, Rng& rng) {
  const Eigen::VectorXd lo = env.actionLow(), hi = env.actionHigh();
  Eigen::VectorXd a(lo.size());
  for (Eigen::Index i = 0; i < a.size(); ++i) a(i) = uniform(rng, lo(i), hi(i));
  return a;
}

/**
 * Collects `steps` transitions of `env` on its current task, calling `policy(env, obs, rng)` for
 * each action and `beginEpisode(rng)` before each episode.  The generic building block.
 */
template <Environment Env, class Policy, class BeginEpisode>
TaskData collectTransitions(Env& env, std::int64_t steps, Policy&& policy,
                            BeginEpisode&& beginEpisode, Rng& rng) {
  detail::checkPositive("metapref::collectTransitions()", "steps", steps);
  TaskData d;
  d.task = env.task();
  d.resize(steps, env.observationDim(), env.actionDim());
  const Eigen::VectorXd lo = env.actionLow(), hi = env.actionHigh();
  bool needReset = true;
  Observation obs;
  for (Eigen::Index t = 0; t < steps; ++t) {
    if (needReset) {
      beginEpisode(rng);
      obs = env.reset(rng);
      needReset = false;
    }
    const Eigen::VectorXd a = Eigen::VectorXd(policy(env, obs, rng)).cwiseMax(lo).cwiseMin(hi);
    const StepResult r = env.step(a);
    const auto i = static_cast<std::size_t>(t);
    d.observations.row(t) = obs.transpose();
    d.actions.row(t) = a.transpose();
    d.rewards(t) = r.reward;
    d.nextObservations.row(t) = r.observation.transpose();
    d.terminated[i] = r.terminated;
    d.truncated[i] = r.truncated || (!r.terminated && t + 1 == steps);
    needReset = r.done();
    obs = r.observation;
  }
  return d;
}

//! The outcome of one episode run by runEpisode().
struct EpisodeSummary {
  double totalReward = 0.0;        //!< undiscounted return
  int steps = 0;                   //!< steps taken
  bool terminated = false;         //!< the task ended it
  bool truncated = false;          //!< the time limit ended it
  bool success = false;            //!< info.success on any step
  double finalGoalDistance = 0.0;  //!< info.goalDistance after the last step
};

/**
 * Runs one episode from reset(rng) to its end with `policy(env, obs, rng)` (actions are clipped
 * by the environment), for evaluation and for B-Pref's adaptive margin.
 */
template <Environment Env, class Policy>
EpisodeSummary runEpisode(Env& env, Policy&& policy, Rng& rng) {
  EpisodeSummary s;
  Observation obs = env.reset(rng);
  StepResult r;
  do {
    r = env.step(Eigen::VectorXd(policy(env, obs, rng)));
    s.totalReward += r.reward;
    s.success = s.success || r.info.success;
    ++s.steps;
    obs = r.observation;
  } while (!r.done());
  s.terminated = r.terminated;
  s.truncated = r.truncated;
  s.finalGoalDistance = r.info.goalDistance;
  return s;
}

/**
 * Collects one task's data under the behaviour mixture of `options`.  `family` lists the tasks
 * cross-task episodes may aim at (the task itself is excluded; if no other task is left,
 * cross-task episodes fall back to the scripted policy).
 */
template <ScriptedEnvironment Env>
TaskData collectTask(Env& env, const Task& task, const std::vector<Task>& family,
                     const CollectOptions& options, Rng& rng) {
  options.validate();
  env.setTask(task);
  std::vector<Task> others;
  for (const Task& t : family)
    if (!(t == task)) others.push_back(t);
  const double total = options.uniformWeight + options.scriptedWeight + options.crossTaskWeight;
  BehaviourPolicy mode = BehaviourPolicy::UniformRandom;
  Task aim = task;
  auto begin = [&](Rng& g) {
    const double u = uniform01(g) * total;
    if (u < options.uniformWeight) {
      mode = BehaviourPolicy::UniformRandom;
    } else if (u < options.uniformWeight + options.scriptedWeight || others.empty()) {
      mode = BehaviourPolicy::Scripted;
      aim = task;
    } else {
      mode = BehaviourPolicy::CrossTask;
      aim = others[static_cast<std::size_t>(uniformIndex(g, others.size()))];
    }
  };
  auto policy = [&](const Env& e, const Observation&, Rng& g) -> Eigen::VectorXd {
    if (mode == BehaviourPolicy::UniformRandom) return uniformAction(e, g);
    Eigen::VectorXd a = e.scriptedAction(aim);
    for (Eigen::Index i = 0; i < a.size(); ++i) a(i) += options.actionNoise * normal(g);
    return a;
  };
  return collectTransitions(env, options.stepsPerTask, policy, begin, rng);
}

/**
 * Collects every task of `tasks` (in order) into one dataset.  `env` is copied per task, so it
 * is left unchanged.
 */
template <ScriptedEnvironment Env>
TransitionDataset collectDataset(const Env& env, const std::vector<Task>& tasks,
                                 const CollectOptions& options, Rng& rng) {
  options.validate();
  detail::checkPositive("metapref::collectDataset()", "number of tasks",
                        static_cast<Eigen::Index>(tasks.size()));
  std::vector<std::uint64_t> seeds(tasks.size());
  for (auto& s : seeds) s = rng();
  std::vector<TaskData> data(tasks.size());
  parallelFor(static_cast<int>(tasks.size()), options.threads, [&](int k) {
    const auto i = static_cast<std::size_t>(k);
    Env local = env;
    Rng g(seeds[i]);
    data[i] = collectTask(local, tasks[i], tasks, options, g);
  });
  TransitionDataset ds(std::string(env.name()), env.observationDim(), env.actionDim());
  for (auto& d : data) ds.addTask(std::move(d));
  return ds;
}

}  // namespace metapref

#endif
