/**
 * @file meta/adapter.hpp
 * @brief Online reward updaters behind one interface (metapref::RewardUpdater): the few-shot
 *        adapter of the paper and the continual-Adam baselines (PEBBLE, Init).  MIT License.
 *
 * Every updater trains on all labels gathered so far in epochs of shuffled minibatches (default
 * 64, the last one partial) and measures an epoch's accuracy the authors' way: on each
 * minibatch's predictions before its update, as the mean over all E x B (member, pair) entries.
 *
 * FewShotAdapter (Algorithm 1's reward update): reset theta to the meta-learned parameters,
 * then per minibatch one step with the learned inner rates,
 * \f[ \theta \leftarrow \theta - a \odot \nabla L_{\text{minibatch}}(\theta), \f]
 * until an epoch's accuracy reaches the target (0.95) (and, with `minInnerSteps`, at least that
 * many steps were taken).  After `epochsBeforeFallback` (40) epochs
 * without reaching it, a fresh Adam (3e-4) continues from the adapted weights until the target
 * or `maxEpochs` (1000) epochs in all.
 *
 * ContinualAdam (the baselines): no reset; one Adam (3e-4) whose parameters and moments persist
 * across updates, from a random start (PEBBLE) or the meta-learned start (Init), until an
 * epoch's accuracy reaches 0.97 or a cap of epochs.
 */
#ifndef METAPREF_META_ADAPTER_HPP
#define METAPREF_META_ADAPTER_HPP

#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/random.hpp"
#include "metapref/meta/checkpoint.hpp"
#include "metapref/meta/concepts.hpp"
#include "metapref/meta/detail/rates.hpp"
#include "metapref/meta/inner_lr.hpp"
#include "metapref/meta/types.hpp"
#include "metapref/nn/init.hpp"
#include "metapref/nn/optimizer.hpp"
#include "metapref/preference/batch.hpp"
#include "metapref/preference/reward_model.hpp"

namespace metapref {

namespace detail {

//! One epoch's accuracy (pre-update, E x B mean) and loss (mean over labelled pairs).
struct EpochStats {
  double accuracy = 0.0;
  double loss = 0.0;
};

/**
 * Runs epochs of shuffled minibatches over a label set with reusable batches and workspaces
 * (one pair for full minibatches, one for the partial last one).
 */
template <class Model>
class EpochRunner {
 public:
  using Scalar = typename Model::Scalar;
  using Vector = typename Model::Vector;

  //! Collects the labelled comparisons; throws unless some are decisive.
  void prepare(std::string_view where, const Model& model, std::span<const Comparison> labels) {
    indices_.clear();
    bool decisive = false;
    for (std::size_t i = 0; i < labels.size(); ++i) {
      if (labels[i].label == Label::Skipped) continue;
      indices_.push_back(i);
      decisive = decisive || labels[i].label == Label::FirstPreferred || labels[i].label == Label::SecondPreferred;
    }
    if (!decisive) fail<DimensionError>(where, "decisive comparisons among the labels", "> 0", 0);
    if (!labels.empty())
      checkSize(where, "input width of the comparisons", model.inputDim(), labels[indices_[0]].first.inputDim());
    if (grad_.size() != model.numParams()) grad_.resize(model.numParams());
  }

  //! One epoch: for each minibatch, loss and gradient at theta, then step(theta, grad, minibatchIndex).
  template <class Step>
  EpochStats run(const Model& model, Vector& theta, std::span<const Comparison> labels, Eigen::Index minibatch,
                 Rng& rng, Step&& step) {
    shuffle(indices_.begin(), indices_.end(), rng);
    const std::size_t n = indices_.size(), mb = static_cast<std::size_t>(minibatch);
    double correct = 0.0, counted = 0.0, lossSum = 0.0, lossWeight = 0.0;
    for (std::size_t first = 0; first < n; first += mb) {
      const std::size_t len = std::min(mb, n - first);
      const bool full = len == mb;
      PreferenceBatch<Scalar>& b = full ? full_ : partial_;
      auto& ws = full ? fullWs_ : partialWs_;
      b.assign(labels, std::span<const std::size_t>(indices_.data() + first, len));
      const double loss = model.lossAndGradient(theta, b, grad_, ws);
      const PreferenceAccuracy acc = model.accuracyFromForward(b, ws);
      correct += acc.memberMean * static_cast<double>(acc.counted);
      counted += static_cast<double>(acc.counted);
      const auto labelled = static_cast<double>(b.labelledCount());
      lossSum += loss * labelled;
      lossWeight += labelled;
      step(theta, grad_);
    }
    return {counted > 0 ? correct / counted : 0.0, lossWeight > 0 ? lossSum / lossWeight : 0.0};
  }

 private:
  std::vector<std::size_t> indices_;
  PreferenceBatch<Scalar> full_, partial_;
  typename Model::Workspace fullWs_, partialWs_;
  Vector grad_;
};

inline void validateUpdaterCommon(std::string_view where, Eigen::Index minibatch, double target, int maxEpochs,
                                  int threads) {
  if (minibatch < 1) fail(where, "minibatch", ">= 1", minibatch);
  checkRange(where, "targetAccuracy", target, 0.0, 1.0);
  if (maxEpochs < 1) fail(where, "maxEpochs", ">= 1", maxEpochs);
  if (threads < 1) fail(where, "threads", ">= 1", threads);
}

}  // namespace detail

/**
 * The few-shot adapter: resets to the meta-learned parameters and rates at every update.
 * @tparam ModelType a RewardModel; @tparam InnerLrType the policy the rates were learned with.
 */
template <class ModelType, class InnerLrType = PerTensorLr>
class FewShotAdapter {
  static_assert(InnerLrPolicy<InnerLrType>,
                "metapref::FewShotAdapter: InnerLrType must model metapref::InnerLrPolicy (see meta/concepts.hpp)");

 public:
  using Model = ModelType;
  using InnerLr = InnerLrType;
  using Scalar = typename Model::Scalar;
  using Vector = typename Model::Vector;

  struct Options {
    Eigen::Index minibatch = 64;        //!< comparisons per minibatch
    double targetAccuracy = 0.95;       //!< stop when an epoch's accuracy reaches it
    int epochsBeforeFallback = 40;      //!< inner-rate epochs before the Adam fallback
    double fallbackLearningRate = 3e-4; //!< the fallback Adam's learning rate
    int maxEpochs = 1000;               //!< cap on epochs in all
    int threads = 1;                    //!< member-parallel threads
    bool persistentFallbackAdam = false;  //!< keep the fallback's moments across updates (the authors' code)
    /**
     * Learned-rate steps before the accuracy rule may stop the adaptation (0: the authors' rule).
     * With few labels one epoch is one step, and the meta-learned start often reaches the target
     * before any step, so the adaptation stops after one step where meta-training took K (the
     * inner steps its post-adaptation loss was measured after); K here restores that.
     */
    int minInnerSteps = 0;
    void validate() const {
      constexpr std::string_view where = "metapref::FewShotAdapter::Options::validate()";
      detail::validateUpdaterCommon(where, minibatch, targetAccuracy, maxEpochs, threads);
      if (epochsBeforeFallback < 0) detail::fail(where, "epochsBeforeFallback", ">= 0", epochsBeforeFallback);
      if (minInnerSteps < 0) detail::fail(where, "minInnerSteps", ">= 0", minInnerSteps);
      typename nn::Adam<Scalar>::Options{.learningRate = fallbackLearningRate}.validate();
    }
  };

  /**
   * @param model the reward model; @param metaTheta the meta-learned initial parameters;
   * @param policy the inner-rate policy; @param rawRates its raw rates (as MetaTrainer keeps
   * them); @param innerSteps the K the rates were learned for (per-step rates); @param options.
   */
  FewShotAdapter(Model model, Vector metaTheta, InnerLr policy, Vector rawRates, int innerSteps = 1,
                 Options options = {})
      : model_(std::move(model)), policy_(std::move(policy)), options_(options) {
    constexpr std::string_view where = "metapref::FewShotAdapter::FewShotAdapter()";
    options_.validate();
    if (innerSteps < 1) detail::fail(where, "innerSteps", ">= 1", innerSteps);
    layout_ = RateLayout::of(model_, innerSteps);
    detail::checkSize(where, "size of `metaTheta`", model_.numParams(), metaTheta.size());
    detail::checkSize(where, "size of `rawRates`", policy_.numRates(layout_), rawRates.size());
    detail::checkFinite(where, "metaTheta", metaTheta);
    detail::checkFinite(where, "rawRates", rawRates);
    model_.setThreads(options_.threads);
    meta_ = std::move(metaTheta);
    rho_ = std::move(rawRates);
    detail::effectiveRates(policy_, rho_, rates_);
    theta_ = meta_;
  }

  //! From a trainer's current parameters and rates.
  template <class Trainer>
  static FewShotAdapter fromTrainer(const Trainer& trainer, Options options = {}) {
    return FewShotAdapter(trainer.model(), trainer.parameters(), trainer.learner().innerLr(), trainer.rateParameters(),
                          trainer.learner().innerSteps(), options);
  }

  /**
   * From a checkpoint file written by MetaTrainer::save().
   * @throws FormatError if the file is damaged or does not match `model` and `policy`.
   */
  static FewShotAdapter fromCheckpoint(Model model, const std::filesystem::path& path, InnerLr policy = {},
                                       Options options = {}) {
    const std::string where = "metapref::FewShotAdapter::fromCheckpoint(`" + path.string() + "`)";
    MetaCheckpoint<Scalar> c = loadMetaCheckpoint<Scalar>(path);
    checkArchitecture(where, ModelArchitecture::of(model), c.architecture);
    if (c.innerLr != policy.name())
      detail::fail<FormatError>(where, "other architecture: inner learning-rate policy", policy.name(), c.innerLr);
    if (c.positiveRates != policy.positive())
      detail::fail<FormatError>(where, "other architecture: positive-rate parameterisation", policy.positive(),
                                c.positiveRates);
    return FewShotAdapter(std::move(model), std::move(c.theta), std::move(policy), std::move(c.rates), c.innerSteps,
                          options);
  }

  const Model& model() const { return model_; }               //!< the reward model
  const Options& options() const { return options_; }         //!< the options
  const Vector& parameters() const { return theta_; }         //!< the current (adapted) parameters
  const Vector& metaParameters() const { return meta_; }      //!< the meta-learned start
  const Vector& innerRates() const { return rates_; }         //!< the effective rates a
  const nn::Adam<Scalar>& fallbackOptimizer() const { return fallback_; }  //!< the Adam fallback
  //! Back to the meta-learned parameters.
  void reset() { theta_ = meta_; }

  /**
   * Appends the state that changes between updates (the adapted parameters) for a run
   * checkpoint; the meta-learned start and rates come from the meta checkpoint.
   */
  void save(BinaryWriter& w) const {
    w.put<std::int64_t>(theta_.size());
    w.putArray(theta_.data(), static_cast<std::size_t>(theta_.size()));
  }
  //! Reads what save() wrote; the adapter is changed only if it reads cleanly.
  void load(BinaryReader& r) {
    const auto n = r.get<std::int64_t>();
    if (n != 0 && n != model_.numParams())
      detail::fail<FormatError>(r.where(), "adapted parameter count", model_.numParams(), n);
    Vector theta(n);
    r.getArray(theta.data(), static_cast<std::size_t>(n));
    theta_ = n == 0 ? meta_ : std::move(theta);
  }

  /**
   * Resets to the meta-learned parameters and adapts on every labelled comparison.
   * @throws DimensionError if no label is decisive or the widths do not match the model.
   */
  UpdateReport update(std::span<const Comparison> labels, Rng& rng) {
    runner_.prepare("metapref::FewShotAdapter::update()", model_, labels);
    reset();
    UpdateReport report;
    int sgdSteps = 0;
    if (!options_.persistentFallbackAdam) fallback_ = nn::Adam<Scalar>({.learningRate = options_.fallbackLearningRate});
    while (report.epochs < options_.maxEpochs) {
      if (!report.fellBackToAdam && report.epochs >= options_.epochsBeforeFallback) report.fellBackToAdam = true;
      detail::EpochStats st;
      if (report.fellBackToAdam) {
        st = runner_.run(model_, theta_, labels, options_.minibatch, rng,
                         [&](Vector& th, const Vector& g) { fallback_.step(th, g, model_.threads()); });
      } else {
        st = runner_.run(model_, theta_, labels, options_.minibatch, rng, [&](Vector& th, const Vector& g) {
          detail::innerStep(policy_, layout_, sgdSteps++, rates_.data(), th.data(), g.data(), th.data());
        });
      }
      ++report.epochs;
      report.finalAccuracy = st.accuracy;
      report.finalLoss = st.loss;
      if (st.accuracy >= options_.targetAccuracy && (report.fellBackToAdam || sgdSteps >= options_.minInnerSteps))
        break;
    }
    return report;
  }

 private:
  Model model_;
  InnerLr policy_;
  Options options_;
  RateLayout layout_;
  Vector meta_, rho_, rates_, theta_;
  nn::Adam<Scalar> fallback_{{.learningRate = options_.fallbackLearningRate}};
  detail::EpochRunner<Model> runner_;
};

/**
 * Continual Adam without reset: the baselines PEBBLE (random start) and Init (meta-learned
 * start).  Parameters and Adam moments persist across updates.
 */
template <class ModelType>
class ContinualAdam {
 public:
  using Model = ModelType;
  using Scalar = typename Model::Scalar;
  using Vector = typename Model::Vector;

  struct Options {
    Eigen::Index minibatch = 64;   //!< comparisons per minibatch
    double learningRate = 3e-4;    //!< Adam's learning rate
    double targetAccuracy = 0.97;  //!< stop when an epoch's accuracy reaches it
    int maxEpochs = 25000;         //!< cap on epochs per update (the authors' FS wiring)
    int threads = 1;               //!< member-parallel threads
    void validate() const {
      constexpr std::string_view where = "metapref::ContinualAdam::Options::validate()";
      detail::validateUpdaterCommon(where, minibatch, targetAccuracy, maxEpochs, threads);
      typename nn::Adam<Scalar>::Options{.learningRate = learningRate}.validate();
    }
  };

  //! From given start parameters (Init: the meta-learned ones).
  ContinualAdam(Model model, Vector start, Options options = {})
      : model_(std::move(model)), options_(options), adam_({.learningRate = options.learningRate}) {
    constexpr std::string_view where = "metapref::ContinualAdam::ContinualAdam()";
    options_.validate();
    detail::checkSize(where, "size of `start`", model_.numParams(), start.size());
    detail::checkFinite(where, "start", start);
    model_.setThreads(options_.threads);
    theta_ = std::move(start);
  }
  //! PEBBLE: a random start from the model's initialiser and the caller's generator.
  template <class Init = nn::UniformFanIn>
  static ContinualAdam fromRandom(Model model, Rng& rng, Options options = {}, const Init& init = {}) {
    Vector start = model.initialParameters(rng, init);
    return ContinualAdam(std::move(model), std::move(start), options);
  }

  /**
   * Init: the meta-learned start read from a MetaTrainer checkpoint (its rates are not used).
   * @throws FormatError if the file is damaged or its architecture is not `model`'s.
   */
  static ContinualAdam fromCheckpoint(Model model, const std::filesystem::path& path, Options options = {}) {
    MetaCheckpoint<Scalar> c = loadMetaCheckpoint<Scalar>(path);
    checkArchitecture("metapref::ContinualAdam::fromCheckpoint(`" + path.string() + "`)", ModelArchitecture::of(model),
                      c.architecture);
    return ContinualAdam(std::move(model), std::move(c.theta), options);
  }

  const Model& model() const { return model_; }            //!< the reward model
  const Options& options() const { return options_; }      //!< the options
  const Vector& parameters() const { return theta_; }      //!< the current parameters
  const nn::Adam<Scalar>& optimizer() const { return adam_; }  //!< the persistent Adam

  //! Appends the parameters and the Adam state (for a run checkpoint).
  void save(BinaryWriter& w) const {
    w.put<std::int64_t>(theta_.size());
    w.putArray(theta_.data(), static_cast<std::size_t>(theta_.size()));
    adam_.save(w);
  }
  //! Reads what save() wrote; the updater is changed only if all of it reads cleanly.
  void load(BinaryReader& r) {
    const auto n = r.get<std::int64_t>();
    if (n != model_.numParams()) detail::fail<FormatError>(r.where(), "parameter count", model_.numParams(), n);
    Vector theta(n);
    r.getArray(theta.data(), static_cast<std::size_t>(n));
    nn::Adam<Scalar> adam = adam_;
    adam.load(r, n);
    theta_ = std::move(theta);
    adam_ = std::move(adam);
  }

  //! Trains on every labelled comparison until the target accuracy or the cap.
  UpdateReport update(std::span<const Comparison> labels, Rng& rng) {
    runner_.prepare("metapref::ContinualAdam::update()", model_, labels);
    UpdateReport report;
    while (report.epochs < options_.maxEpochs) {
      const detail::EpochStats st = runner_.run(model_, theta_, labels, options_.minibatch, rng,
                                                [&](Vector& th, const Vector& g) { adam_.step(th, g, model_.threads()); });
      ++report.epochs;
      report.finalAccuracy = st.accuracy;
      report.finalLoss = st.loss;
      if (st.accuracy >= options_.targetAccuracy) break;
    }
    return report;
  }

 private:
  Model model_;
  Options options_;
  nn::Adam<Scalar> adam_;
  Vector theta_;
  detail::EpochRunner<Model> runner_;
};

}  // namespace metapref

#endif
