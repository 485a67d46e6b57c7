/**
 * @file meta/maml.hpp
 * @brief Meta-learners of the reward model's initial parameters and inner learning rates:
 *        MAML with an exact second-order meta-gradient, first-order MAML, and Reptile.
 *        MIT License.
 *
 * For a task with support loss L_s and query loss L_q, K inner steps from theta_0 = theta give
 * \f[ \theta_{k+1} = \theta_k - a_k \odot g_k,\qquad g_k = \nabla L_s(\theta_k), \f]
 * and the outer loss is L_q(theta_K).  Its exact gradient comes by reverse mode through the K
 * steps, with H_k = \nabla^2 L_s(\theta_k) applied as Hessian-vector products that reuse the
 * forward/backward passes of step k (one RewardModel::Workspace per step and task):
 * \f[ \lambda_K = \nabla L_q(\theta_K),\quad
 *     \frac{\partial L}{\partial a_k} = -\,\mathrm{reduce}(g_k \odot \lambda_{k+1}),\quad
 *     \lambda_k = \lambda_{k+1} - H_k (a_k \odot \lambda_{k+1}),\quad
 *     \frac{\partial L}{\partial \theta} = \lambda_0 \f]
 * where reduce sums over the parameters each rate covers (see meta/inner_lr.hpp).  First-order
 * MAML drops the Hessian term (lambda_k = lambda_{k+1}) but still learns the rates through g_k.
 * The meta-gradient is the mean over the T tasks of the meta-batch.  Tasks run in parallel, each
 * in its own workspaces, and their gradients are summed in task order: the result is
 * bit-identical for any thread count.
 *
 * Reptile moves theta towards the adapted parameters: its "gradient" is
 * \f[ \frac{1}{T}\sum_t (\theta - \theta^{(t)}_K), \f]
 * fed to the same outer optimiser; its rates are not learned (their gradient is zero).
 *
 * @code
 * @inproceedings{finn2017maml, title={Model-Agnostic Meta-Learning for Fast Adaptation of Deep
 *   Networks}, author={Finn, Chelsea and Abbeel, Pieter and Levine, Sergey}, booktitle={ICML}, year={2017}}
 * @article{nichol2018reptile, title={On First-Order Meta-Learning Algorithms}, author={Nichol, Alex
 *   and Achiam, Joshua and Schulman, John}, journal={arXiv:1803.02999}, year={2018}}
 * @endcode
 */
#ifndef METAPREF_META_MAML_HPP
#define METAPREF_META_MAML_HPP

#include <span>
#include <string>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/meta/concepts.hpp"
#include "metapref/meta/detail/inner_loop.hpp"
#include "metapref/meta/detail/rates.hpp"
#include "metapref/meta/inner_lr.hpp"
#include "metapref/meta/types.hpp"

namespace metapref {

//! Exact meta-gradient through the inner steps (Hessian-vector products).
struct SecondOrder {
  static constexpr bool hessian = true;
  static std::string name() { return "second_order"; }
};
//! First-order MAML: the Hessian terms are dropped.
struct FirstOrder {
  static constexpr bool hessian = false;
  static std::string name() { return "first_order"; }
};

namespace detail {
//! Options and policy storage shared by the meta-learners.
template <class InnerLrType>
class MetaLearnerBase {
 public:
  using InnerLr = InnerLrType;
  struct Options {
    int innerSteps = 2;  //!< K >= 1 (the authors use 2)
    void validate() const {
      if (innerSteps < 1) fail("metapref::MetaLearner::Options::validate()", "innerSteps", ">= 1", innerSteps);
    }
  };
  MetaLearnerBase(Options o, InnerLr lr) : options_(o), innerLr_(std::move(lr)) { options_.validate(); }
  const Options& options() const { return options_; }   //!< the options
  int innerSteps() const { return options_.innerSteps; }  //!< K
  const InnerLr& innerLr() const { return innerLr_; }     //!< the inner learning-rate policy
  InnerLr& innerLr() { return innerLr_; }                 //!< the inner learning-rate policy
  //! The rate layout of a model under this learner.
  template <class Model>
  RateLayout layout(const Model& model) const {
    return RateLayout::of(model, options_.innerSteps);
  }

 protected:
  template <class Model, class S>
  void checkCall(std::string_view where, const Model& model, const RateLayout& l,
                 const Eigen::Matrix<S, Eigen::Dynamic, 1>& theta, const Eigen::Matrix<S, Eigen::Dynamic, 1>& rho,
                 std::span<const TaskBatch<S>> tasks, Eigen::Index gTheta, Eigen::Index gRho) const {
    checkSize(where, "size of `theta`", model.numParams(), theta.size());
    checkSize(where, "size of `rates`", innerLr_.numRates(l), rho.size());
    checkSize(where, "size of `gradTheta`", model.numParams(), gTheta);
    checkSize(where, "size of `gradRates`", innerLr_.numRates(l), gRho);
    checkFinite(where, "theta", theta);
    checkFinite(where, "rates", rho);
    checkTasks(where, model, tasks);
  }

  Options options_;
  InnerLr innerLr_;
};
}  // namespace detail

/**
 * MAML over preference tasks.
 * @tparam OrderPolicy SecondOrder (exact) or FirstOrder (FOMAML).
 * @tparam InnerLrType FixedLr, PerTensorLr (default), PerParameterLr or PerTensorPerStepLr.
 */
template <class OrderPolicy = SecondOrder, class InnerLrType = PerTensorLr>
class Maml : public detail::MetaLearnerBase<InnerLrType> {
  static_assert(requires { { OrderPolicy::hessian } -> std::convertible_to<bool>; },
                "metapref::Maml: OrderPolicy must be SecondOrder or FirstOrder (a type with `static constexpr bool "
                "hessian`; see meta/maml.hpp)");
  static_assert(InnerLrPolicy<InnerLrType>,
                "metapref::Maml: InnerLrType must model metapref::InnerLrPolicy: name(), numRates(), initialRate(), "
                "forEachSegment(), rateFromRaw() (see meta/concepts.hpp)");
  using Base = detail::MetaLearnerBase<InnerLrType>;

 public:
  using Order = OrderPolicy;
  using InnerLr = InnerLrType;
  using Options = typename Base::Options;

  explicit Maml(Options o = {}, InnerLr lr = {}) : Base(o, std::move(lr)) {}
  //! "maml_second_order" or "maml_first_order".
  std::string name() const { return "maml_" + Order::name(); }

  /**
   * Mean outer loss of a meta-batch and its gradient with respect to theta and the raw rates.
   * @param model the reward model; @param theta its initial parameters; @param rho raw rates
   * (numRates() of the policy); @param tasks the meta-batch; @param gradTheta, gradRates outputs;
   * @param ws workspaces kept across calls; @param threads task-parallel threads.
   */
  template <class Model>
  double metaGradient(const Model& model, const typename Model::Vector& theta, const typename Model::Vector& rho,
                      std::span<const TaskBatch<typename Model::Scalar>> tasks,
                      Eigen::Ref<typename Model::Vector> gradTheta, Eigen::Ref<typename Model::Vector> gradRates,
                      MetaWorkspace<Model>& ws, int threads = 1) const {
    using S = typename Model::Scalar;
    const RateLayout l = this->layout(model);
    this->checkCall("metapref::Maml::metaGradient()", model, l, theta, rho, tasks, gradTheta.size(), gradRates.size());
    const int K = l.innerSteps;
    const auto [taskThreads, memberThreads] = detail::prepareMeta(ws, model, tasks.size(), rho.size(), K, threads);
    (void)memberThreads;
    const auto& policy = this->innerLr();
    detail::effectiveRates(policy, rho, ws.rates);
    const Model& m = *ws.model;
    parallelFor(static_cast<int>(tasks.size()), taskThreads, [&](int ti) {
      const auto t = static_cast<std::size_t>(ti);
      auto& w = ws.tasks[t];
      const auto& task = tasks[t];
      detail::innerLoop(m, policy, l, ws.rates.data(), theta.data(), task, w);
      const auto uK = static_cast<std::size_t>(K);
      m.lossAndGradientUnchecked(w.theta[uK].data(), task.query, w.lambda.data(), w.steps[uK]);
      w.queryLoss = m.sumMemberLosses(w.steps[uK]);
      w.postQueryAccuracy = m.accuracyFromForward(task.query, w.steps[uK]).memberMean;
      w.rateGrad.setZero();
      for (int k = K - 1; k >= 0; --k) {
        const auto u = static_cast<std::size_t>(k);
        detail::accumulateRateGradient(policy, l, k, w.grad[u].data(), w.lambda.data(), w.rateGrad.data());
        if constexpr (Order::hessian) {
          detail::multiplyByRates(policy, l, k, ws.rates.data(), w.lambda.data(), w.direction.data());
          m.hvpUnchecked(w.theta[u].data(), task.support, w.direction.data(), w.hv.data(), w.steps[u]);
          w.lambda -= w.hv;
        }
      }
    });
    const S invT = S(1) / static_cast<S>(tasks.size());
    double loss = 0.0;
    gradTheta.setZero();
    ws.rateGrad.setZero();
    for (std::size_t t = 0; t < tasks.size(); ++t) {
      gradTheta += ws.tasks[t].lambda;
      ws.rateGrad += ws.tasks[t].rateGrad;
      loss += ws.tasks[t].queryLoss;
    }
    gradTheta *= invT;
    ws.rateGrad /= static_cast<double>(tasks.size());
    detail::chainRateGradient(policy, rho, ws.rates, ws.rateGrad, gradRates.data());
    return loss / static_cast<double>(tasks.size());
  }
};

/**
 * Reptile: K inner steps on each support set, then the outer optimiser steps theta along
 * theta - theta_K (mean over tasks).  The query loss at theta_K is returned for reporting.
 * @tparam InnerLrType the inner rates' policy (default FixedLr; learned rates stay at their start).
 */
template <class InnerLrType = FixedLr>
class Reptile : public detail::MetaLearnerBase<InnerLrType> {
  static_assert(InnerLrPolicy<InnerLrType>,
                "metapref::Reptile: InnerLrType must model metapref::InnerLrPolicy (see meta/concepts.hpp)");
  using Base = detail::MetaLearnerBase<InnerLrType>;

 public:
  using InnerLr = InnerLrType;
  using Options = typename Base::Options;

  explicit Reptile(Options o = {}, InnerLr lr = {}) : Base(o, std::move(lr)) {}
  std::string name() const { return "reptile"; }  //!< name stored in checkpoints

  //! Mean query loss at the adapted parameters; gradTheta = mean(theta - theta_K), gradRates = 0.
  template <class Model>
  double metaGradient(const Model& model, const typename Model::Vector& theta, const typename Model::Vector& rho,
                      std::span<const TaskBatch<typename Model::Scalar>> tasks,
                      Eigen::Ref<typename Model::Vector> gradTheta, Eigen::Ref<typename Model::Vector> gradRates,
                      MetaWorkspace<Model>& ws, int threads = 1) const {
    using S = typename Model::Scalar;
    const RateLayout l = this->layout(model);
    this->checkCall("metapref::Reptile::metaGradient()", model, l, theta, rho, tasks, gradTheta.size(),
                    gradRates.size());
    const int K = l.innerSteps;
    const auto [taskThreads, memberThreads] = detail::prepareMeta(ws, model, tasks.size(), rho.size(), K, threads);
    (void)memberThreads;
    detail::effectiveRates(this->innerLr(), rho, ws.rates);
    const Model& m = *ws.model;
    const auto uK = static_cast<std::size_t>(K);
    parallelFor(static_cast<int>(tasks.size()), taskThreads, [&](int ti) {
      const auto t = static_cast<std::size_t>(ti);
      auto& w = ws.tasks[t];
      detail::innerLoop(m, this->innerLr(), l, ws.rates.data(), theta.data(), tasks[t], w);
      w.queryLoss = m.loss(w.theta[uK], tasks[t].query, w.steps[uK]);
      w.postQueryAccuracy = m.accuracyFromForward(tasks[t].query, w.steps[uK]).memberMean;
    });
    double loss = 0.0;
    gradTheta.setZero();
    for (std::size_t t = 0; t < tasks.size(); ++t) {
      gradTheta += theta - ws.tasks[t].theta[uK];
      loss += ws.tasks[t].queryLoss;
    }
    gradTheta *= S(1) / static_cast<S>(tasks.size());
    gradRates.setZero();
    return loss / static_cast<double>(tasks.size());
  }
};

}  // namespace metapref

#endif
