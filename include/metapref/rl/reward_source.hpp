/**
 * @file rl/reward_source.hpp
 * @brief Where the critic's reward comes from: reward-source policies.  MIT License.
 *
 * A reward source writes batch.rewards for a batch just drawn from a replay buffer:
 * @code
 *   void fill(ReplayBuffer<S>& buffer, TransitionBatch<S>& batch, Rng& rng);
 * @endcode
 * (checked by the concept RewardSource).  Three are provided:
 *  - TrueReward: the environment's reward (SAC on the true reward, the oracle).
 *  - LearnedReward<Model>: a preference reward model's ensemble mean,
 *    \f[ r(s, a) = c \cdot \frac{1}{E} \sum_{e=1}^{E} \hat r_{\theta_e}(s, a) + b \f]
 *    with a scale c and shift b (the authors use c = 2, b = -2 for the point mass and the
 *    reacher), either computed on every sampled batch with the current parameters (the authors'
 *    way, RewardMode::OnBatch) or stored in the buffer: every transition is labelled once with
 *    the model current at its first use and the whole buffer is rewritten after each reward
 *    update (B-Pref's relabelling, RewardMode::Relabel).
 *  - StateEntropyReward (rl/state_entropy.hpp): PEBBLE's unsupervised intrinsic reward.
 */
#ifndef METAPREF_RL_REWARD_SOURCE_HPP
#define METAPREF_RL_REWARD_SOURCE_HPP

#include <algorithm>
#include <cmath>
#include <concepts>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/core/random.hpp"
#include "metapref/rl/replay_buffer.hpp"

namespace metapref::rl {

//! A policy that writes the critic's rewards of a sampled batch (see the file comment).
template <class R, class S>
concept RewardSource = requires(R& source, ReplayBuffer<S>& buffer, TransitionBatch<S>& batch, Rng& rng) {
  source.fill(buffer, batch, rng);
};

//! The environment's reward: batch.rewards = batch.envRewards.
struct TrueReward {
  std::string name() const { return "true_reward"; }
  template <class S>
  void fill(ReplayBuffer<S>&, TransitionBatch<S>& batch, Rng&) const {
    batch.rewards = batch.envRewards;
  }
};

//! When a learned reward is computed.
enum class RewardMode {
  OnBatch,  //!< on every sampled batch with the current parameters (the authors' way)
  Relabel,  //!< stored in the buffer, rewritten after every reward update (B-Pref's way)
};

/**
 * The ensemble-mean reward of a preference reward model (metapref::RewardModel: its ensemble(),
 * members(), numParams(), inputDim() and threads()), scaled and shifted.
 * @tparam Model the reward model type.
 */
template <class Model>
class LearnedReward {
 public:
  using ModelScalar = typename Model::Scalar;
  using ModelMatrix = Eigen::Matrix<ModelScalar, Eigen::Dynamic, Eigen::Dynamic>;
  using ModelVector = Eigen::Matrix<ModelScalar, Eigen::Dynamic, 1>;

  struct Options {
    double scale = 1.0;                   //!< c, finite
    double shift = 0.0;                   //!< b, finite
    RewardMode mode = RewardMode::OnBatch;  //!< when the reward is computed
    Eigen::Index chunk = 1000;            //!< rows per forward pass when relabelling, > 0
    void validate() const {
      constexpr std::string_view where = "metapref::rl::LearnedReward::Options::validate()";
      if (!std::isfinite(scale)) detail::fail(where, "scale", "a finite value", scale);
      if (!std::isfinite(shift)) detail::fail(where, "shift", "a finite value", shift);
      if (chunk < 1) detail::fail(where, "chunk", ">= 1", chunk);
      if (mode != RewardMode::OnBatch && mode != RewardMode::Relabel)
        detail::fail(where, "mode", "OnBatch or Relabel", static_cast<int>(mode));
    }
  };

  /**
   * @param model the reward model (copied: it is a description, the parameters are separate);
   * @param theta its parameters; @param options scale, shift and mode.
   */
  LearnedReward(Model model, const Eigen::Ref<const ModelVector>& theta, Options options = {})
      : model_(std::move(model)), options_(options) {
    options_.validate();
    setParameters(theta);
  }

  std::string name() const { return options_.mode == RewardMode::OnBatch ? "learned_reward" : "learned_reward_relabel"; }
  const Options& options() const { return options_; }
  const Model& model() const { return model_; }
  const ModelVector& parameters() const { return theta_; }

  //! Replaces the parameters (OnBatch: used from the next batch on; Relabel: call relabel()).
  void setParameters(const Eigen::Ref<const ModelVector>& theta) {
    detail::checkSize("metapref::rl::LearnedReward::setParameters()", "size of `theta`", model_.numParams(), theta.size());
    detail::checkFinite("metapref::rl::LearnedReward::setParameters()", "theta", theta);
    theta_ = theta;
  }

  /**
   * What to call after every reward update: takes the new parameters and, in Relabel mode,
   * rewrites the learned reward of every held transition.
   */
  template <class S>
  void update(const Eigen::Ref<const ModelVector>& theta, ReplayBuffer<S>& buffer) {
    setParameters(theta);
    if (options_.mode == RewardMode::Relabel) relabel(buffer);
  }

  //! Rewrites the learned reward of every held transition, options().chunk rows at a time.
  template <class S>
  void relabel(ReplayBuffer<S>& buffer) {
    const Eigen::Index n = buffer.size(), od = buffer.observationDim(), ad = buffer.actionDim();
    checkWidth(buffer);
    for (Eigen::Index begin = 0; begin < n; begin += options_.chunk) {
      const Eigen::Index m = std::min(options_.chunk, n - begin);
      resizeInputs(m, od + ad);
      for (Eigen::Index r = 0; r < m; ++r) {
        inputs_.row(r).head(od) = buffer.observations().row(begin + r).template cast<ModelScalar>();
        inputs_.row(r).tail(ad) = buffer.actions().row(begin + r).template cast<ModelScalar>();
      }
      evaluate();
      for (Eigen::Index r = 0; r < m; ++r) buffer.setLearnedReward(begin + r, static_cast<S>(values_(r)));
    }
  }

  //! Writes batch.rewards (see RewardMode).
  template <class S>
  void fill(ReplayBuffer<S>& buffer, TransitionBatch<S>& batch, Rng&) {
    checkWidth(buffer);
    const Eigen::Index n = batch.size();
    if (options_.mode == RewardMode::Relabel) {
      bool stale = false;
      for (Eigen::Index r = 0; r < n && !stale; ++r)
        stale = !buffer.learnedValid(buffer.slot(batch.indices[static_cast<std::size_t>(r)]));
      if (!stale) {
        for (Eigen::Index r = 0; r < n; ++r)
          batch.rewards(r) = buffer.learnedRewards()(buffer.slot(batch.indices[static_cast<std::size_t>(r)]));
        return;
      }
    }
    resizeInputs(n, buffer.observationDim() + buffer.actionDim());
    inputs_.leftCols(buffer.observationDim()) = batch.observations.template cast<ModelScalar>();
    inputs_.rightCols(buffer.actionDim()) = batch.actions.template cast<ModelScalar>();
    evaluate();
    for (Eigen::Index r = 0; r < n; ++r) {
      if (options_.mode == RewardMode::Relabel) {
        const Eigen::Index slot = buffer.slot(batch.indices[static_cast<std::size_t>(r)]);
        if (!buffer.learnedValid(slot)) buffer.setLearnedReward(slot, static_cast<S>(values_(r)));
        batch.rewards(r) = buffer.learnedRewards()(slot);
      } else {
        batch.rewards(r) = static_cast<S>(values_(r));
      }
    }
  }

  //! The scaled ensemble-mean reward of rows X = [s, a] (allocates; for tests and logs).
  Eigen::VectorXd rewards(const Eigen::Ref<const ModelMatrix>& X) const {
    const ModelMatrix R = model_.rewards(theta_, X);
    return (options_.scale * R.template cast<double>().rowwise().mean()).array() + options_.shift;
  }

 private:
  template <class S>
  void checkWidth(const ReplayBuffer<S>& buffer) const {
    detail::checkSize("metapref::rl::LearnedReward", "observation + action width of the buffer", model_.inputDim(),
                      buffer.observationDim() + buffer.actionDim());
  }
  void resizeInputs(Eigen::Index rows, Eigen::Index cols) {
    if (inputs_.rows() != rows || inputs_.cols() != cols) inputs_.resize(rows, cols);
    if (out_.rows() != rows || out_.cols() != model_.members()) out_.resize(rows, model_.members());
    if (values_.size() != rows) values_.resize(rows);
  }
  // values_ = c * mean_e r_e(inputs_) + b, through the members' unchecked kernels (theta was
  // checked by setParameters() and the buffer's rows by ReplayBuffer::add()), so that a batch
  // allocates nothing once the workspaces are sized.
  void evaluate() {
    const auto& net = model_.ensemble().net();
    const Eigen::Index E = model_.members(), P = net.numParams();
    memberWs_.resize(static_cast<std::size_t>(E));
    parallelFor(static_cast<int>(E), model_.threads(), [&](int e) {
      net.forwardUnchecked(theta_.data() + e * P, inputs_, memberWs_[static_cast<std::size_t>(e)]);
    });
    for (Eigen::Index e = 0; e < E; ++e) out_.col(e) = memberWs_[static_cast<std::size_t>(e)].output().col(0);
    const double inv = 1.0 / static_cast<double>(E);
    for (Eigen::Index r = 0; r < out_.rows(); ++r) {
      double s = 0.0;
      for (Eigen::Index e = 0; e < out_.cols(); ++e) s += static_cast<double>(out_(r, e));
      values_(r) = options_.scale * s * inv + options_.shift;
    }
  }

  Model model_;
  Options options_;
  ModelVector theta_;
  ModelMatrix inputs_, out_;
  Eigen::VectorXd values_;
  std::vector<typename Model::Network::Workspace> memberWs_;
};

}  // namespace metapref::rl

#endif
