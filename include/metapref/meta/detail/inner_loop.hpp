/**
 * @file meta/detail/inner_loop.hpp
 * @brief The inner loop every meta-learner shares (K steps on a task's support set) and the
 *        validation pass built on it.  MIT License.
 */
#ifndef METAPREF_META_DETAIL_INNER_LOOP_HPP
#define METAPREF_META_DETAIL_INNER_LOOP_HPP

#include <algorithm>
#include <span>
#include <string>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/meta/detail/rates.hpp"
#include "metapref/meta/types.hpp"

namespace metapref::detail {

//! Sizes one task's workspace for K steps (no-op once sized).
template <class Model>
void prepareTask(MetaTaskWorkspace<Model>& w, Eigen::Index n, Eigen::Index rates, int K) {
  const auto k = static_cast<std::size_t>(K);
  w.steps.resize(k + 1);
  w.theta.resize(k + 1);
  w.grad.resize(k);
  for (auto& v : w.theta)
    if (v.size() != n) v.resize(n);
  for (auto& v : w.grad)
    if (v.size() != n) v.resize(n);
  if (w.lambda.size() != n) w.lambda.resize(n);
  if (w.direction.size() != n) w.direction.resize(n);
  if (w.hv.size() != n) w.hv.resize(n);
  if (w.rateGrad.size() != rates) w.rateGrad.resize(rates);
}

//! Sizes a meta-batch workspace; returns the thread split {task threads, member threads}.
template <class Model>
std::pair<int, int> prepareMeta(MetaWorkspace<Model>& ws, const Model& model, std::size_t tasks, Eigen::Index rates,
                                int K, int threads) {
  // The copy must be the caller's model in every respect (layer sizes, activations, likelihood
  // options), not only in size: assigning it each call costs no allocation once the sizes match.
  if (ws.model)
    *ws.model = model;
  else
    ws.model.emplace(model);
  const int T = static_cast<int>(tasks);
  const int taskThreads = std::max(1, std::min(threads, T));
  const int memberThreads = std::max(1, threads / taskThreads);
  ws.model->setThreads(memberThreads);
  if (ws.tasks.size() < tasks) ws.tasks.resize(tasks);
  for (std::size_t t = 0; t < tasks; ++t) prepareTask(ws.tasks[t], model.numParams(), rates, K);
  if (ws.rateGrad.size() != rates) ws.rateGrad.resize(rates);
  return {taskThreads, memberThreads};
}

//! Checks a meta-batch against a model.
template <class Model, class S>
void checkTasks(std::string_view where, const Model& model, std::span<const TaskBatch<S>> tasks) {
  if (tasks.empty()) fail<DimensionError>(where, "tasks in the meta-batch", "> 0", 0);
  for (std::size_t t = 0; t < tasks.size(); ++t) {
    const std::string which = "task " + std::to_string(t);
    checkPositive(where, "support pairs of " + which, tasks[t].support.pairs());
    checkPositive(where, "query pairs of " + which, tasks[t].query.pairs());
    checkSize(where, "input width of the support set of " + which, model.inputDim(), tasks[t].support.inputDim());
    checkSize(where, "input width of the query set of " + which, model.inputDim(), tasks[t].query.inputDim());
    if (tasks[t].support.labelledCount() == 0) fail<DimensionError>(where, "labelled support pairs of " + which, "> 0", 0);
    if (tasks[t].query.labelledCount() == 0) fail<DimensionError>(where, "labelled query pairs of " + which, "> 0", 0);
  }
}

/**
 * K inner steps on the support set: theta_0 = theta, g_k = grad L_s(theta_k) (with steps[k]
 * keeping that evaluation's passes), theta_{k+1} = theta_k - a_k (.) g_k.
 */
template <class Model, class Policy, class S>
void innerLoop(const Model& model, const Policy& policy, const RateLayout& layout, const S* a, const S* theta,
               const TaskBatch<S>& task, MetaTaskWorkspace<Model>& w) {
  const int K = layout.innerSteps;
  const Eigen::Index n = model.numParams();
  w.theta[0] = Eigen::Map<const typename Model::Vector>(theta, n);
  for (int k = 0; k < K; ++k) {
    const auto u = static_cast<std::size_t>(k);
    model.lossAndGradientUnchecked(w.theta[u].data(), task.support, w.grad[u].data(), w.steps[u]);
    if (k == 0) w.preSupportAccuracy = model.accuracyFromForward(task.support, w.steps[u]).memberMean;
    innerStep(policy, layout, k, a, w.theta[u].data(), w.grad[u].data(), w.theta[u + 1].data());
  }
}

/**
 * Validation of a meta-batch: adapts on each support set and reports the means over tasks of
 * the query loss and the three accuracies (tasks run in parallel; reduced in task order).
 */
template <class Model, class Policy, class S>
void evaluateMetaBatch(const Model& model, const Policy& policy, const RateLayout& layout,
                       const Eigen::Matrix<S, Eigen::Dynamic, 1>& theta, const Eigen::Matrix<S, Eigen::Dynamic, 1>& rho,
                       std::span<const TaskBatch<S>> tasks, MetaWorkspace<Model>& ws, int threads,
                       ValidationReport& acc) {
  const auto [taskThreads, memberThreads] =
      prepareMeta(ws, model, tasks.size(), rho.size(), layout.innerSteps, threads);
  (void)memberThreads;
  effectiveRates(policy, rho, ws.rates);
  const Model& m = *ws.model;
  const auto K = static_cast<std::size_t>(layout.innerSteps);
  parallelFor(static_cast<int>(tasks.size()), taskThreads, [&](int ti) {
    const auto t = static_cast<std::size_t>(ti);
    auto& w = ws.tasks[t];
    innerLoop(m, policy, layout, ws.rates.data(), theta.data(), tasks[t], w);
    w.queryLoss = m.loss(w.theta[K], tasks[t].query, w.steps[K]);
    w.postQueryAccuracy = m.accuracyFromForward(tasks[t].query, w.steps[K]).memberMean;
    m.loss(w.theta[K], tasks[t].support, w.evaluation);
    w.postSupportAccuracy = m.accuracyFromForward(tasks[t].support, w.evaluation).memberMean;
  });
  for (std::size_t t = 0; t < tasks.size(); ++t) {
    const auto& w = ws.tasks[t];
    acc.outerLoss += w.queryLoss;
    acc.preAdaptSupportAccuracy += w.preSupportAccuracy;
    acc.postAdaptSupportAccuracy += w.postSupportAccuracy;
    acc.postAdaptQueryAccuracy += w.postQueryAccuracy;
    ++acc.tasks;
  }
}

}  // namespace metapref::detail

#endif
