/**
 * @file rl/sac.hpp
 * @brief Soft actor-critic with a tanh-squashed Gaussian actor, twin critics with Polyak
 *        targets and a learned temperature, on nn::Mlp.  MIT License.
 *
 * Actor: s -> [mu, x] (ReLU hidden, identity out, 2|A| outputs), with the log-std bounded by
 * \f[ \log\sigma = l + \tfrac12 (h - l)(\tanh x + 1),\quad [l, h] = [-5, 2] \f]
 * and the reparameterised, squashed sample (eps ~ N(0, I))
 * \f[ u = \mu + \sigma\,\epsilon,\quad a = \tanh u,\quad
 *     \log\pi(a|s) = \sum_j \Big[ -\tfrac12 \epsilon_j^2 - \log\sigma_j - \tfrac12\log 2\pi
 *                    - 2\big(\log 2 - u_j - \mathrm{softplus}(-2u_j)\big) \Big] \f]
 * (the last term is log(1 - tanh(u)^2) in its stable form).  Exploration acts with a sample,
 * evaluation with tanh(mu).  Actions are in [-1, 1]^|A|.
 *
 * Critics: Q_1, Q_2 : [s, a] -> R (ReLU hidden, identity out), targets Q'_j.  For a batch of n
 * transitions, with a' ~ pi(.|s') and alpha = exp(log alpha),
 * \f[ y = r + \gamma (1 - \mathrm{terminated}) \big(\min_j Q'_j(s', a') - \alpha \log\pi(a'|s')\big) \f]
 * (bootstrapping stops at a terminal state and goes on through a time-limit truncation),
 * \f[ L_Q = \sum_{j=1}^{2} \frac1n \sum_i (Q_j(s_i, a_i) - y_i)^2,\qquad
 *     L_\pi = \frac1n \sum_i \alpha \log\pi(\tilde a_i|s_i) - \min_j Q_j(s_i, \tilde a_i),\ \tilde a \sim \pi(.|s) \f]
 * \f[ L_\alpha = \frac1n \sum_i \alpha \big(-\log\pi(\tilde a_i|s_i) - \bar H\big),\quad \bar H = -|A| \f]
 * One update: critic step (target from the current actor), then actor step against the updated
 * critics, then the temperature step, each with its own Adam; every `targetUpdateEvery` updates
 * \f$ \theta' \leftarrow (1 - \tau)\theta' + \tau\theta \f$.  The actor's gradient through the
 * critics comes from nn::Mlp's input gradient (the action columns of dL/d[s, a]).
 *
 * Work items (the two policy samples, then the two critics) run on options().threads threads
 * through parallelFor; every item writes its own buffers and reductions run in a fixed order, so
 * results are bit-identical for any thread count.  All randomness comes from the caller's Rng.
 * Every batch buffer is sized once (for options().batchSize rows); updates allocate nothing.
 *
 * @code
 * @inproceedings{haarnoja2018soft, title={Soft Actor-Critic: Off-Policy Maximum Entropy Deep
 *   Reinforcement Learning with a Stochastic Actor}, author={Haarnoja, Tuomas and Zhou, Aurick and
 *   Abbeel, Pieter and Levine, Sergey}, booktitle={ICML}, year={2018}}
 * @article{haarnoja2018applications, title={Soft Actor-Critic Algorithms and Applications},
 *   author={Haarnoja, Tuomas and others}, journal={arXiv:1812.05905}, year={2018}}
 * @endcode
 */
#ifndef METAPREF_RL_SAC_HPP
#define METAPREF_RL_SAC_HPP

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/core/random.hpp"
#include "metapref/nn/activation.hpp"
#include "metapref/nn/init.hpp"
#include "metapref/nn/mlp.hpp"
#include "metapref/nn/optimizer.hpp"
#include "metapref/rl/replay_buffer.hpp"
#include "metapref/rl/reward_source.hpp"

namespace metapref::rl {

//! What one update reports (means over the batch).
struct SacStats {
  double criticLoss = 0.0;  //!< L_Q (sum over the two critics)
  double actorLoss = 0.0;   //!< L_pi
  double alphaLoss = 0.0;   //!< L_alpha
  double alpha = 0.0;       //!< temperature used in this update
  double entropy = 0.0;     //!< mean of -log pi(a~|s)
  double meanQ = 0.0;       //!< mean of Q_1(s, a) on the batch
  double meanTarget = 0.0;  //!< mean of y
};

/**
 * Soft actor-critic agent.
 * @tparam S network scalar (float for training, double for gradient checks).
 */
template <class S = float>
class Sac {
 public:
  using Scalar = S;
  using Net = nn::Mlp<S, nn::ReLU, nn::Identity>;
  using Matrix = typename Net::Matrix;
  using Vector = typename Net::Vector;
  using Batch = TransitionBatch<S>;

  struct Options {
    std::vector<Eigen::Index> hidden{256, 256, 256};  //!< hidden widths of actor and critics (2x256 for point mass/reacher)
    double actorLearningRate = 3e-4;
    double criticLearningRate = 3e-4;
    double alphaLearningRate = 3e-4;
    double discount = 0.99;      //!< gamma in [0, 1]
    double tau = 0.005;          //!< Polyak rate in (0, 1]
    int targetUpdateEvery = 2;   //!< updates between target updates, >= 1
    double initialAlpha = 0.1;   //!< > 0
    bool learnAlpha = true;      //!< learn the temperature (else keep initialAlpha)
    //! target entropy H-bar; NaN (the default) means -|A|
    double targetEntropy = std::numeric_limits<double>::quiet_NaN();
    double logStdMin = -5.0;     //!< l
    double logStdMax = 2.0;      //!< h > l
    Eigen::Index batchSize = 512;  //!< rows per update drawn from a buffer, > 0
    int threads = 1;             //!< worker threads, >= 1 (results do not depend on it)

    void validate() const {
      constexpr std::string_view where = "metapref::rl::Sac::Options::validate()";
      for (std::size_t i = 0; i < hidden.size(); ++i)
        if (hidden[i] < 1) detail::fail(where, "hidden[" + std::to_string(i) + "]", ">= 1", hidden[i]);
      for (double lr : {actorLearningRate, criticLearningRate, alphaLearningRate})
        if (!(lr > 0.0 && std::isfinite(lr))) detail::fail(where, "learning rate", "a finite value > 0", lr);
      detail::checkRange(where, "discount", discount, 0.0, 1.0);
      if (!(tau > 0.0 && tau <= 1.0)) detail::fail(where, "tau", "a value in (0, 1]", tau);
      if (targetUpdateEvery < 1) detail::fail(where, "targetUpdateEvery", ">= 1", targetUpdateEvery);
      if (!(initialAlpha > 0.0 && std::isfinite(initialAlpha)))
        detail::fail(where, "initialAlpha", "a finite value > 0", initialAlpha);
      if (!std::isnan(targetEntropy) && !std::isfinite(targetEntropy))
        detail::fail(where, "targetEntropy", "a finite value or NaN (for -|A|)", targetEntropy);
      if (!(std::isfinite(logStdMin) && std::isfinite(logStdMax) && logStdMin < logStdMax))
        detail::fail(where, "logStdMax", "a finite value > logStdMin = " + detail::str(logStdMin), logStdMax);
      if (batchSize < 1) detail::fail(where, "batchSize", ">= 1", batchSize);
      if (threads < 1) detail::fail(where, "threads", ">= 1", threads);
    }
  };

  //! The authors' options for the point mass and the reacher (2 x 256 hidden).
  static Options smallTaskOptions() {
    Options o;
    o.hidden = {256, 256};
    return o;
  }

  /**
   * Builds the agent for an environment's widths and initialises every network (orthogonal,
   * gain 1, zero biases: actor first, then Q_1, Q_2) from the caller's generator; targets start
   * as copies of the critics.
   */
  Sac(Eigen::Index observationDim, Eigen::Index actionDim, Options options, Rng& rng)
      : options_(std::move(options)),
        obsDim_(observationDim),
        actDim_(actionDim),
        actorNet_(layerSizes(observationDim, options_.hidden, 2 * actionDim, "actor")),
        criticNet_(layerSizes(observationDim + actionDim, options_.hidden, 1, "critic")),
        actorOpt_({.learningRate = options_.actorLearningRate}),
        criticOpt_({.learningRate = options_.criticLearningRate}),
        alphaOpt_({.learningRate = options_.alphaLearningRate}) {
    constexpr std::string_view where = "metapref::rl::Sac::Sac()";
    detail::checkPositive(where, "observation width", observationDim);
    detail::checkPositive(where, "action width", actionDim);
    options_.validate();
    actor_.resize(actorNet_.numParams());
    critic_.resize(2 * criticNet_.numParams());
    nn::Orthogonal{1.0}(actorNet_, actor_.data(), rng);
    initCritic(rng);
    logAlpha_.resize(1);
    logAlpha_(0) = static_cast<S>(std::log(options_.initialAlpha));
    reserve(options_.batchSize);
  }

  // ---- accessors ----
  const Options& options() const { return options_; }
  Eigen::Index observationDim() const { return obsDim_; }
  Eigen::Index actionDim() const { return actDim_; }
  const Net& actorNet() const { return actorNet_; }    //!< s -> [mu, x]
  const Net& criticNet() const { return criticNet_; }  //!< one critic, [s, a] -> Q
  //! Actor parameters (mutable for tests and for loading weights).
  Vector& actorParameters() { return actor_; }
  const Vector& actorParameters() const { return actor_; }
  //! Both critics' parameters [Q_1 | Q_2] (2 x criticNet().numParams()).
  Vector& criticParameters() { return critic_; }
  const Vector& criticParameters() const { return critic_; }
  //! Target critics' parameters, same layout.
  Vector& targetParameters() { return target_; }
  const Vector& targetParameters() const { return target_; }
  //! log alpha.
  double logAlpha() const { return static_cast<double>(logAlpha_(0)); }
  void setLogAlpha(double v) { logAlpha_(0) = static_cast<S>(v); }
  double alpha() const { return std::exp(logAlpha()); }
  //! H-bar in use.
  double targetEntropy() const {
    return std::isnan(options_.targetEntropy) ? -static_cast<double>(actDim_) : options_.targetEntropy;
  }
  //! Updates done so far.
  std::int64_t updates() const { return updates_; }
  void setThreads(int t) {
    if (t < 1) detail::fail("metapref::rl::Sac::setThreads()", "threads", ">= 1", t);
    options_.threads = t;
  }
  const nn::Adam<S>& actorOptimizer() const { return actorOpt_; }
  const nn::Adam<S>& criticOptimizer() const { return criticOpt_; }
  const nn::Adam<S>& alphaOptimizer() const { return alphaOpt_; }
  //! The targets y of the last critic loss (n).
  const Vector& lastTargets() const { return y_; }

  // ---- acting ----

  /**
   * Exploration action: a sample a = tanh(mu + sigma eps) with eps drawn from rng.
   * @param observation obs_dim values; @param action out, act_dim values in [-1, 1].
   */
  template <class D>
  void act(const Eigen::MatrixBase<D>& observation, Rng& rng, Eigen::Ref<Eigen::VectorXd> action) {
    loadObservation("metapref::rl::Sac::act()", observation, action);
    for (Eigen::Index j = 0; j < actDim_; ++j) actNoise_(0, j) = static_cast<S>(normal(rng));
    sampleActions(actor_.data(), actObs_, actNoise_, actWs_, actA_, actLogPi_, actStd_, actDLogStd_);
    for (Eigen::Index j = 0; j < actDim_; ++j) action(j) = static_cast<double>(actA_(0, j));
  }
  template <class D>
  Eigen::VectorXd act(const Eigen::MatrixBase<D>& observation, Rng& rng) {
    Eigen::VectorXd a(actDim_);
    act(observation, rng, a);
    return a;
  }
  //! Evaluation action tanh(mu) (deterministic).
  template <class D>
  void evaluate(const Eigen::MatrixBase<D>& observation, Eigen::Ref<Eigen::VectorXd> action) {
    loadObservation("metapref::rl::Sac::evaluate()", observation, action);
    actorNet_.forwardUnchecked(actor_.data(), actObs_, actWs_);
    for (Eigen::Index j = 0; j < actDim_; ++j) action(j) = std::tanh(static_cast<double>(actWs_.output()(0, j)));
  }
  template <class D>
  Eigen::VectorXd evaluate(const Eigen::MatrixBase<D>& observation) {
    Eigen::VectorXd a(actDim_);
    evaluate(observation, a);
    return a;
  }

  /**
   * The policy at rows of observations: mean mu and bounded log-std (n x act_dim each).
   */
  void policy(const Eigen::Ref<const Matrix>& observations, Matrix& mean, Matrix& logStd) const {
    checkObs("metapref::rl::Sac::policy()", observations);
    typename Net::Workspace ws;
    actorNet_.forwardUnchecked(actor_.data(), observations, ws);
    const auto Y = ws.output();
    mean = Y.leftCols(actDim_);
    logStd.resize(observations.rows(), actDim_);
    for (Eigen::Index j = 0; j < actDim_; ++j)
      for (Eigen::Index i = 0; i < observations.rows(); ++i) logStd(i, j) = boundedLogStd(Y(i, actDim_ + j));
  }

  /**
   * Reparameterised samples at rows of observations for given noise (n x act_dim):
   * actions (n x act_dim) and log pi (n).
   */
  void sample(const Eigen::Ref<const Matrix>& observations, const Eigen::Ref<const Matrix>& noise, Matrix& actions,
              Vector& logPi) const {
    checkObs("metapref::rl::Sac::sample()", observations);
    detail::checkSize("metapref::rl::Sac::sample()", "rows of `noise`", observations.rows(), noise.rows());
    detail::checkSize("metapref::rl::Sac::sample()", "columns of `noise`", actDim_, noise.cols());
    typename Net::Workspace ws;
    const Eigen::Index n = observations.rows();
    Matrix sd(n, actDim_), dls(n, actDim_);
    actions.resize(n, actDim_);
    logPi.resize(n);
    sampleActions(actor_.data(), observations, noise, ws, actions, logPi, sd, dls);
  }

  /**
   * Q-values of both critics (target = false) or both target critics: n x 2.
   */
  Matrix qValues(const Eigen::Ref<const Matrix>& observations, const Eigen::Ref<const Matrix>& actions,
                 bool target = false) const {
    checkObs("metapref::rl::Sac::qValues()", observations);
    detail::checkSize("metapref::rl::Sac::qValues()", "columns of `actions`", actDim_, actions.cols());
    detail::checkSize("metapref::rl::Sac::qValues()", "rows of `actions`", observations.rows(), actions.rows());
    Matrix X(observations.rows(), obsDim_ + actDim_);
    X << observations, actions;
    Matrix Q(observations.rows(), 2);
    typename Net::Workspace ws;
    const Vector& p = target ? target_ : critic_;
    for (int j = 0; j < 2; ++j) {
      criticNet_.forwardUnchecked(p.data() + j * criticNet_.numParams(), X, ws);
      Q.col(j) = ws.output().col(0);
    }
    return Q;
  }

  // ---- learning ----

  /**
   * One update on options().batchSize transitions drawn from `buffer` with rng, rewards from
   * `source` (TrueReward, LearnedReward, StateEntropyReward, ...).
   */
  template <class Source>
  SacStats update(ReplayBuffer<S>& buffer, Source& source, Rng& rng) {
    static_assert(RewardSource<Source, S>,
                  "metapref::rl::Sac::update(): Source must model metapref::rl::RewardSource: "
                  "fill(ReplayBuffer<S>&, TransitionBatch<S>&, Rng&) (see rl/reward_source.hpp)");
    detail::checkSize("metapref::rl::Sac::update()", "observation width of the buffer", obsDim_, buffer.observationDim());
    detail::checkSize("metapref::rl::Sac::update()", "action width of the buffer", actDim_, buffer.actionDim());
    buffer.sample(options_.batchSize, rng, batch_);
    source.fill(buffer, batch_, rng);
    return update(batch_, rng);
  }

  /**
   * One update on a given batch (batch.rewards is the critic's reward).  Draws the noise of the
   * next-state and current-state samples from rng (next first, column by column).
   */
  SacStats update(const Batch& batch, Rng& rng) {
    checkBatch("metapref::rl::Sac::update()", batch);
    const Eigen::Index n = batch.size();
    reserve(n);
    for (Eigen::Index j = 0; j < actDim_; ++j)
      for (Eigen::Index i = 0; i < n; ++i) noiseNext_(i, j) = static_cast<S>(normal(rng));
    for (Eigen::Index j = 0; j < actDim_; ++j)
      for (Eigen::Index i = 0; i < n; ++i) noiseCur_(i, j) = static_cast<S>(normal(rng));
    SacStats st;
    st.alpha = alpha();
    // Stage 1: the two policy samples, each in two row halves, are four independent work items.
    const int halves = rowHalves(n);
    parallelFor(2 * halves, options_.threads, [&](int item) {
      if (item < halves)
        sampleNextHalf(batch, item, halves);
      else
        sampleCurrentHalf(batch, item - halves, halves);
    });
    // Critic step.
    computeTargets(batch);
    st.criticLoss = criticLossAndGradient(batch);
    st.meanQ = static_cast<double>(wsQ_[0].output().col(0).mean());
    st.meanTarget = static_cast<double>(y_.mean());
    criticOpt_.step(critic_, criticGrad_, options_.threads);
    // Actor step against the updated critics.
    st.actorLoss = actorLossAndGradient(batch);
    actorOpt_.step(actor_, actorGrad_, options_.threads);
    // Temperature step: dL_alpha / d log alpha = alpha * mean(-log pi - H-bar).
    const double entropy = -static_cast<double>(logPiCur_.mean());
    st.entropy = entropy;
    st.alphaLoss = st.alpha * (entropy - targetEntropy());
    if (options_.learnAlpha) {
      alphaGrad_(0) = static_cast<S>(st.alpha * (entropy - targetEntropy()));
      alphaOpt_.step(logAlpha_, alphaGrad_);
    }
    ++updates_;
    if (updates_ % options_.targetUpdateEvery == 0) updateTargets();
    return st;
  }

  //! theta' <- (1 - tau) theta' + tau theta, for both critics.
  void updateTargets() {
    const S tau = static_cast<S>(options_.tau);
    const Eigen::Index n = target_.size();
    const int blocks = std::max(1, options_.threads);
    // Element-wise, in blocks with edges on multiples of 64 (as in nn::Adam): same bits for any split.
    auto edge = [&](int b) { return b == blocks ? n : (n * b / blocks) / 64 * 64; };
    parallelFor(blocks, blocks, [&](int b) {
      const Eigen::Index begin = edge(b), end = edge(b + 1);
      target_.segment(begin, end - begin) = (S(1) - tau) * target_.segment(begin, end - begin) +
                                            tau * critic_.segment(begin, end - begin);
    });
  }

  /**
   * L_Q at the current parameters for a batch and given next-state noise (n x act_dim); with
   * `grad`, also dL_Q / d[Q_1 | Q_2] (2 x criticNet().numParams()).  For checks and logs.
   */
  double criticLoss(const Batch& batch, const Eigen::Ref<const Matrix>& nextNoise, Vector* grad = nullptr) {
    checkBatch("metapref::rl::Sac::criticLoss()", batch);
    checkNoise("metapref::rl::Sac::criticLoss()", batch, nextNoise);
    reserve(batch.size());
    noiseNext_ = nextNoise;
    const int halves = rowHalves(batch.size());
    for (int h = 0; h < halves; ++h) sampleNextHalf(batch, h, halves);
    computeTargets(batch);
    const double L = criticLossAndGradient(batch);
    if (grad) *grad = criticGrad_;
    return L;
  }

  /**
   * L_pi at the current parameters for a batch and given noise (n x act_dim); with `grad`, also
   * dL_pi / d actor parameters.
   */
  double actorLoss(const Batch& batch, const Eigen::Ref<const Matrix>& noise, Vector* grad = nullptr) {
    checkBatch("metapref::rl::Sac::actorLoss()", batch);
    checkNoise("metapref::rl::Sac::actorLoss()", batch, noise);
    reserve(batch.size());
    noiseCur_ = noise;
    const int halves = rowHalves(batch.size());
    for (int h = 0; h < halves; ++h) sampleCurrentHalf(batch, h, halves);
    const double L = actorLossAndGradient(batch);
    if (grad) *grad = actorGrad_;
    return L;
  }

  //! Fresh critics (from rng), targets equal to them, and a fresh critic optimiser (PEBBLE's reset).
  void resetCritic(Rng& rng) {
    initCritic(rng);
    criticOpt_.reset();
  }

  // ---- checkpoints ----

  //! Appends the whole agent (networks, targets, optimiser states, log alpha, update count).
  void save(BinaryWriter& w) const {
    w.putString("metapref.Sac");
    w.put<std::uint32_t>(1);
    w.put<std::uint32_t>(static_cast<std::uint32_t>(sizeof(S)));
    w.put<std::int64_t>(obsDim_);
    w.put<std::int64_t>(actDim_);
    w.put<std::uint32_t>(static_cast<std::uint32_t>(options_.hidden.size()));
    for (auto h : options_.hidden) w.put<std::int64_t>(h);
    for (double v : {options_.actorLearningRate, options_.criticLearningRate, options_.alphaLearningRate,
                     options_.discount, options_.tau, options_.initialAlpha, options_.targetEntropy,
                     options_.logStdMin, options_.logStdMax})
      w.put<double>(v);
    w.put<std::int32_t>(options_.targetUpdateEvery);
    w.put<std::uint8_t>(options_.learnAlpha ? 1 : 0);
    w.put<std::int64_t>(options_.batchSize);
    w.putArray(actor_.data(), static_cast<std::size_t>(actor_.size()));
    w.putArray(critic_.data(), static_cast<std::size_t>(critic_.size()));
    w.putArray(target_.data(), static_cast<std::size_t>(target_.size()));
    w.put<S>(logAlpha_(0));
    actorOpt_.save(w);
    criticOpt_.save(w);
    alphaOpt_.save(w);
    w.put<std::int64_t>(updates_);
  }

  /**
   * Reads an agent written by save() into this one; widths and hidden sizes must match.  Every
   * other option is taken from the record except `threads`.  Nothing changes unless the whole
   * record reads cleanly.
   * @throws FormatError on a damaged or mismatched record.
   */
  void load(BinaryReader& r) {
    if (r.getString(64) != "metapref.Sac") detail::fail<FormatError>(r.where(), "agent record", "metapref.Sac", "another record");
    const auto version = r.get<std::uint32_t>();
    if (version != 1) detail::fail<FormatError>(r.where(), "agent version", 1, version);
    const auto scalar = r.get<std::uint32_t>();
    if (scalar != sizeof(S)) detail::fail<FormatError>(r.where(), "agent scalar size", sizeof(S), scalar);
    const auto od = r.get<std::int64_t>(), ad = r.get<std::int64_t>();
    if (od != obsDim_) detail::fail<FormatError>(r.where(), "agent observation width", obsDim_, od);
    if (ad != actDim_) detail::fail<FormatError>(r.where(), "agent action width", actDim_, ad);
    const auto layers = r.get<std::uint32_t>();
    if (layers != options_.hidden.size()) detail::fail<FormatError>(r.where(), "agent hidden layers", options_.hidden.size(), layers);
    for (std::size_t i = 0; i < layers; ++i) {
      const auto h = r.get<std::int64_t>();
      if (h != options_.hidden[i]) detail::fail<FormatError>(r.where(), "agent hidden width " + std::to_string(i), options_.hidden[i], h);
    }
    Options o = options_;
    o.actorLearningRate = r.get<double>();
    o.criticLearningRate = r.get<double>();
    o.alphaLearningRate = r.get<double>();
    o.discount = r.get<double>();
    o.tau = r.get<double>();
    o.initialAlpha = r.get<double>();
    o.targetEntropy = r.get<double>();
    o.logStdMin = r.get<double>();
    o.logStdMax = r.get<double>();
    o.targetUpdateEvery = r.get<std::int32_t>();
    o.learnAlpha = r.get<std::uint8_t>() != 0;
    o.batchSize = r.get<std::int64_t>();
    try {
      o.validate();
    } catch (const InvalidArgument& e) {
      detail::fail<FormatError>(r.where(), std::string("agent options: ") + e.what());
    }
    Vector actor(actor_.size()), critic(critic_.size()), target(target_.size());
    r.getArray(actor.data(), static_cast<std::size_t>(actor.size()));
    r.getArray(critic.data(), static_cast<std::size_t>(critic.size()));
    r.getArray(target.data(), static_cast<std::size_t>(target.size()));
    const S logAlpha = r.get<S>();
    nn::Adam<S> aOpt, cOpt, lOpt;
    aOpt.load(r, actor_.size());
    cOpt.load(r, critic_.size());
    lOpt.load(r, 1);
    const auto updates = r.get<std::int64_t>();
    if (updates < 0) detail::fail<FormatError>(r.where(), "agent update count", ">= 0", updates);
    options_ = o;
    actor_ = std::move(actor);
    critic_ = std::move(critic);
    target_ = std::move(target);
    logAlpha_(0) = logAlpha;
    actorOpt_ = std::move(aOpt);
    criticOpt_ = std::move(cOpt);
    alphaOpt_ = std::move(lOpt);
    updates_ = updates;
    reserve(options_.batchSize);
  }

  //! Writes the agent to a file atomically with a trailing CRC-32.
  void save(const std::filesystem::path& path) const { saveWithChecksum(*this, path); }
  //! Reads a file written by save(path).
  void load(const std::filesystem::path& path) { loadWithChecksum(*this, path); }

 private:
  static std::vector<Eigen::Index> layerSizes(Eigen::Index in, const std::vector<Eigen::Index>& hidden, Eigen::Index out,
                                              const char* which) {
    if (in < 1 || out < 1)
      detail::fail<DimensionError>("metapref::rl::Sac::Sac()", std::string(which) + " input and output widths", "> 0",
                                   detail::str(in) + " and " + detail::str(out));
    std::vector<Eigen::Index> s{in};
    s.insert(s.end(), hidden.begin(), hidden.end());
    s.push_back(out);
    return s;
  }

  void initCritic(Rng& rng) {
    const Eigen::Index P = criticNet_.numParams();
    for (int j = 0; j < 2; ++j) nn::Orthogonal{1.0}(criticNet_, critic_.data() + j * P, rng);
    target_ = critic_;
  }

  S boundedLogStd(S x) const {
    const S lo = static_cast<S>(options_.logStdMin), hi = static_cast<S>(options_.logStdMax);
    return lo + S(0.5) * (hi - lo) * (std::tanh(x) + S(1));
  }

  static S softplus(S z) { return std::max(z, S(0)) + std::log1p(std::exp(-std::abs(z))); }

  /**
   * Actor forward on X and the squashed sample for `noise`: a = tanh(u), log pi, sigma, and
   * dlogsigma/dx = (h - l)/2 (1 - tanh(x)^2) for the backward pass.
   */
  void sampleActions(const S* theta, const Eigen::Ref<const Matrix>& X, const Eigen::Ref<const Matrix>& noise,
                     typename Net::Workspace& ws, Eigen::Ref<Matrix> a, Eigen::Ref<Vector> logPi, Eigen::Ref<Matrix> sd,
                     Eigen::Ref<Matrix> dls) const {
    const Eigen::Index n = X.rows(), A = actDim_;
    actorNet_.forwardUnchecked(theta, X, ws);
    const auto Y = ws.output();
    const S lo = static_cast<S>(options_.logStdMin), hi = static_cast<S>(options_.logStdMax);
    const S halfRange = S(0.5) * (hi - lo);
    const S halfLog2Pi = static_cast<S>(0.5 * std::log(2.0 * std::numbers::pi));
    const S log2 = static_cast<S>(std::numbers::ln2);
    logPi.setZero();
    for (Eigen::Index j = 0; j < A; ++j)
      for (Eigen::Index i = 0; i < n; ++i) {
        const S mu = Y(i, j), tx = std::tanh(Y(i, A + j));
        const S logStd = lo + halfRange * (tx + S(1));
        const S sigma = std::exp(logStd);
        const S e = noise(i, j);
        const S u = mu + sigma * e;
        a(i, j) = std::tanh(u);
        sd(i, j) = sigma;
        dls(i, j) = halfRange * (S(1) - tx * tx);
        logPi(i) += -S(0.5) * e * e - logStd - halfLog2Pi - S(2) * (log2 - u - softplus(S(-2) * u));
      }
  }

  // y = r + gamma (1 - terminated) (min_j Q'_j(s', a') - alpha log pi(a'|s')), a' in aNext_.
  void computeTargets(const Batch& batch) {
    const Eigen::Index n = batch.size();
    xNext_.leftCols(obsDim_) = batch.nextObservations;
    xNext_.rightCols(actDim_) = aNext_;
    const Eigen::Index P = criticNet_.numParams();
    parallelFor(2, options_.threads, [&](int j) {
      criticNet_.forwardUnchecked(target_.data() + j * P, xNext_, wsQT_[static_cast<std::size_t>(j)]);
    });
    const auto Q1 = wsQT_[0].output(), Q2 = wsQT_[1].output();
    const S gamma = static_cast<S>(options_.discount), al = static_cast<S>(alpha());
    for (Eigen::Index i = 0; i < n; ++i)
      y_(i) = batch.rewards(i) + gamma * (S(1) - batch.terminated(i)) * (std::min(Q1(i, 0), Q2(i, 0)) - al * logPiNext_(i));
  }

  // L_Q and its gradient into criticGrad_, from y_.
  double criticLossAndGradient(const Batch& batch) {
    const Eigen::Index n = batch.size(), P = criticNet_.numParams();
    xCur_.leftCols(obsDim_) = batch.observations;
    xCur_.rightCols(actDim_) = batch.actions;
    const S invN = S(1) / static_cast<S>(n);
    parallelFor(2, options_.threads, [&](int j) {
      const auto u = static_cast<std::size_t>(j);
      criticNet_.forwardUnchecked(critic_.data() + j * P, xCur_, wsQ_[u]);
      const auto Q = wsQ_[u].output();
      double l = 0.0;
      for (Eigen::Index i = 0; i < n; ++i) {
        const S d = Q(i, 0) - y_(i);
        l += static_cast<double>(d) * static_cast<double>(d);
        gQ_[u](i, 0) = S(2) * d * invN;
      }
      partLoss_[u] = l / static_cast<double>(n);
      criticNet_.backwardUnchecked(critic_.data() + j * P, xCur_, gQ_[u], criticGrad_.data() + j * P, wsQ_[u]);
    });
    return partLoss_[0] + partLoss_[1];
  }

  // L_pi and its gradient into actorGrad_, from the sample in aCur_/logPiCur_ (wsActorCur_).
  double actorLossAndGradient(const Batch& batch) {
    const Eigen::Index n = batch.size(), P = criticNet_.numParams(), A = actDim_;
    xPi_.leftCols(obsDim_) = batch.observations;
    xPi_.rightCols(A) = aCur_;
    parallelFor(2, options_.threads, [&](int j) {
      criticNet_.forwardUnchecked(critic_.data() + j * P, xPi_, wsQPi_[static_cast<std::size_t>(j)]);
    });
    const auto Q1 = wsQPi_[0].output(), Q2 = wsQPi_[1].output();
    const S al = static_cast<S>(alpha()), invN = S(1) / static_cast<S>(n);
    double L = 0.0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const bool first = Q1(i, 0) <= Q2(i, 0);  // the min's gradient goes to the smaller critic
      gQPi_[0](i, 0) = first ? -invN : S(0);
      gQPi_[1](i, 0) = first ? S(0) : -invN;
      L += static_cast<double>(al * logPiCur_(i) - (first ? Q1(i, 0) : Q2(i, 0)));
    }
    L /= static_cast<double>(n);
    parallelFor(2, options_.threads, [&](int j) {
      const auto u = static_cast<std::size_t>(j);
      criticNet_.backwardUnchecked(critic_.data() + j * P, xPi_, gQPi_[u], scratchGrad_.data() + j * P, wsQPi_[u], true);
    });
    // dL/du = dL/da (1 - a^2) + (alpha/n) dlogpi/du, dlogpi/du = 2 tanh(u) = 2a;
    // dL/dmu = dL/du;  dL/dx = (dL/du sigma eps - alpha/n) dlogsigma/dx.
    const auto G1 = wsQPi_[0].inputGradient(), G2 = wsQPi_[1].inputGradient();
    for (Eigen::Index j = 0; j < A; ++j)
      for (Eigen::Index i = 0; i < n; ++i) {
        const S a = aCur_(i, j);
        const S dLda = G1(i, obsDim_ + j) + G2(i, obsDim_ + j);
        const S dLdu = dLda * (S(1) - a * a) + al * invN * S(2) * a;
        actorG_(i, j) = dLdu;
        actorG_(i, A + j) = (dLdu * sdCur_(i, j) * noiseCur_(i, j) - al * invN) * dlsCur_(i, j);
      }
    // The actor's backward pass in the row halves of its forward pass, summed in half order.
    const int halves = rowHalves(n);
    parallelFor(halves, options_.threads, [&](int h) {
      const Eigen::Index r0 = halfStart(n, h, halves), rows = halfStart(n, h + 1, halves) - r0;
      actorNet_.backwardUnchecked(actor_.data(), batch.observations.middleRows(r0, rows), actorG_.middleRows(r0, rows),
                                  actorHalfGrad_[static_cast<std::size_t>(h)].data(),
                                  wsActorCur_[static_cast<std::size_t>(h)]);
    });
    if (halves == 1)
      actorGrad_ = actorHalfGrad_[0];
    else
      actorGrad_.noalias() = actorHalfGrad_[0] + actorHalfGrad_[1];
    return L;
  }

  // The actor runs on a batch in two row halves (one for a single row): the split depends on the
  // batch size only, so the sums over the halves are the same for any thread count.
  static int rowHalves(Eigen::Index n) { return n >= 2 ? 2 : 1; }
  static Eigen::Index halfStart(Eigen::Index n, int h, int halves) { return n * h / halves; }
  void sampleNextHalf(const Batch& batch, int h, int halves) {
    const Eigen::Index n = batch.size(), r0 = halfStart(n, h, halves), rows = halfStart(n, h + 1, halves) - r0;
    sampleActions(actor_.data(), batch.nextObservations.middleRows(r0, rows), noiseNext_.middleRows(r0, rows),
                  wsActorNext_[static_cast<std::size_t>(h)], aNext_.middleRows(r0, rows), logPiNext_.segment(r0, rows),
                  sdNext_.middleRows(r0, rows), dlsNext_.middleRows(r0, rows));
  }
  void sampleCurrentHalf(const Batch& batch, int h, int halves) {
    const Eigen::Index n = batch.size(), r0 = halfStart(n, h, halves), rows = halfStart(n, h + 1, halves) - r0;
    sampleActions(actor_.data(), batch.observations.middleRows(r0, rows), noiseCur_.middleRows(r0, rows),
                  wsActorCur_[static_cast<std::size_t>(h)], aCur_.middleRows(r0, rows), logPiCur_.segment(r0, rows),
                  sdCur_.middleRows(r0, rows), dlsCur_.middleRows(r0, rows));
  }

  // Sizes every batch buffer for n rows (once per batch size).
  void reserve(Eigen::Index n) {
    if (y_.size() == n) return;
    const Eigen::Index A = actDim_, W = obsDim_ + actDim_;
    noiseNext_.resize(n, A);
    noiseCur_.resize(n, A);
    xNext_.resize(n, W);
    xCur_.resize(n, W);
    xPi_.resize(n, W);
    y_.resize(n);
    for (auto& g : gQ_) g.resize(n, 1);
    for (auto& g : gQPi_) g.resize(n, 1);
    actorG_.resize(n, 2 * A);
    criticGrad_.resize(critic_.size());
    scratchGrad_.resize(critic_.size());
    actorGrad_.resize(actor_.size());
    for (auto& g : actorHalfGrad_) g.resize(actor_.size());
    for (Matrix* m : {&aNext_, &aCur_, &sdNext_, &sdCur_, &dlsNext_, &dlsCur_}) m->resize(n, A);
    logPiNext_.resize(n);
    logPiCur_.resize(n);
    alphaGrad_.resize(1);
  }

  template <class D>
  void loadObservation(std::string_view where, const Eigen::MatrixBase<D>& observation,
                       const Eigen::Ref<Eigen::VectorXd>& action) {
    detail::checkSize(where, "size of `observation`", obsDim_, observation.size());
    detail::checkSize(where, "size of `action`", actDim_, action.size());
    detail::checkFinite(where, "observation", observation);
    if (actObs_.cols() != obsDim_) {
      actObs_.resize(1, obsDim_);
      actNoise_.resize(1, actDim_);
      actA_.resize(1, actDim_);
      actStd_.resize(1, actDim_);
      actDLogStd_.resize(1, actDim_);
      actLogPi_.resize(1);
    }
    for (Eigen::Index j = 0; j < obsDim_; ++j) actObs_(0, j) = static_cast<S>(observation(j));
  }

  void checkObs(std::string_view where, const Eigen::Ref<const Matrix>& X) const {
    detail::checkPositive(where, "rows of `observations`", X.rows());
    detail::checkSize(where, "columns of `observations`", obsDim_, X.cols());
  }
  void checkNoise(std::string_view where, const Batch& batch, const Eigen::Ref<const Matrix>& noise) const {
    detail::checkSize(where, "rows of `noise`", batch.size(), noise.rows());
    detail::checkSize(where, "columns of `noise`", actDim_, noise.cols());
  }
  void checkBatch(std::string_view where, const Batch& batch) const {
    const Eigen::Index n = batch.size();
    detail::checkPositive(where, "rows of the batch", n);
    detail::checkSize(where, "observation width of the batch", obsDim_, batch.observations.cols());
    detail::checkSize(where, "action width of the batch", actDim_, batch.actions.cols());
    detail::checkSize(where, "rows of batch next observations", n, batch.nextObservations.rows());
    detail::checkSize(where, "columns of batch next observations", obsDim_, batch.nextObservations.cols());
    detail::checkSize(where, "rows of batch actions", n, batch.actions.rows());
    detail::checkSize(where, "size of batch rewards", n, batch.rewards.size());
    detail::checkSize(where, "size of batch terminal flags", n, batch.terminated.size());
    detail::checkFinite(where, "batch rewards", batch.rewards);
  }

  Options options_;
  Eigen::Index obsDim_, actDim_;
  Net actorNet_, criticNet_;
  Vector actor_, critic_, target_, logAlpha_;
  nn::Adam<S> actorOpt_, criticOpt_, alphaOpt_;
  std::int64_t updates_ = 0;

  // Batch buffers (sized once by reserve()).
  Batch batch_;
  Matrix noiseNext_, noiseCur_, aNext_, aCur_, sdNext_, sdCur_, dlsNext_, dlsCur_;
  Vector logPiNext_, logPiCur_, y_;
  Matrix xNext_, xCur_, xPi_, actorG_;
  std::array<Matrix, 2> gQ_, gQPi_;
  Vector criticGrad_, scratchGrad_, actorGrad_, alphaGrad_;
  std::array<Vector, 2> actorHalfGrad_;
  std::array<double, 2> partLoss_{};
  std::array<typename Net::Workspace, 2> wsActorNext_, wsActorCur_;  // per row half
  std::array<typename Net::Workspace, 2> wsQT_, wsQ_, wsQPi_;
  // Single-observation acting.
  Matrix actObs_, actNoise_, actA_, actStd_, actDLogStd_;
  Vector actLogPi_;
  typename Net::Workspace actWs_;
};

}  // namespace metapref::rl

#endif
