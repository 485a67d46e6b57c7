/**
 * @file preference/reward_model.hpp
 * @brief The preference reward model: an ensemble of networks r_theta(s, a) composed with a
 *        preference likelihood.  MIT License.
 *
 * The ensemble loss is the sum of the members' losses (the authors' choice; a mean would scale
 * each member's effective learning rate by 1/E):
 * \f[ L(\theta) = \sum_{e=1}^{E} L_{\text{lik}}\big(r_{\theta_e}(\text{batch})\big) \f]
 * so its gradient, and its Hessian, are block-diagonal over members.
 *
 * Every evaluation takes a caller-owned Workspace; once it has seen the largest batch, calls
 * allocate nothing.  Members run in parallel on ensemble().threads() threads with results
 * reduced in member order (bit-identical for any thread count).
 *
 * @code
 * @inproceedings{hejna2022fewshot, title={Few-Shot Preference Learning for Human-in-the-Loop RL},
 *   author={Hejna, Joey and Sadigh, Dorsa}, booktitle={Conference on Robot Learning}, year={2022}}
 * @endcode
 */
#ifndef METAPREF_PREFERENCE_REWARD_MODEL_HPP
#define METAPREF_PREFERENCE_REWARD_MODEL_HPP

#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/nn/concepts.hpp"
#include "metapref/nn/ensemble.hpp"
#include "metapref/nn/mlp.hpp"
#include "metapref/preference/batch.hpp"
#include "metapref/preference/bradley_terry.hpp"
#include "metapref/preference/concepts.hpp"
#include "metapref/preference/likelihood.hpp"

namespace metapref {

//! Accuracy of predictions 1[z > 0] against the decisive labels of a batch.
struct PreferenceAccuracy {
  Eigen::VectorXd perMember;  //!< accuracy of each member
  double memberMean = 0.0;    //!< mean over all E x B (member, pair) entries (the authors' metric)
  double ensemble = 0.0;      //!< accuracy of the ensemble-mean reward
  Eigen::Index counted = 0;   //!< decisive pairs counted (equal and skipped pairs are not)
};

/**
 * @tparam NetType the member network (default: the paper's, float, LeakyReLU hidden, tanh out).
 * @tparam LikelihoodType the preference likelihood (default Bradley-Terry).
 */
template <class NetType = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>, class LikelihoodType = BradleyTerry>
class RewardModel {
  static_assert(nn::Network<NetType>,
                "metapref::RewardModel: NetType must model metapref::nn::Network (see nn/concepts.hpp)");
  static_assert(PreferenceLikelihood<LikelihoodType, typename NetType::Scalar>,
                "metapref::RewardModel: LikelihoodType must model metapref::PreferenceLikelihood: evaluate(), "
                "curvature() and probabilitySecond() (see preference/concepts.hpp)");

 public:
  using Network = NetType;
  using Likelihood = LikelihoodType;
  using Scalar = typename NetType::Scalar;
  using Matrix = typename NetType::Matrix;
  using Vector = typename NetType::Vector;
  using Batch = PreferenceBatch<Scalar>;
  using ConstVectorRef = Eigen::Ref<const Vector>;
  using VectorRef = Eigen::Ref<Vector>;

  /**
   * Every intermediate of an evaluation.  Rows are cut into chunks of about chunkRows() rows;
   * each (member, chunk) keeps its own network workspace, so a Hessian-vector product can reuse
   * the passes of the preceding gradient.
   */
  struct Workspace {
    std::vector<typename NetType::Workspace> chunk;  //!< (member e, chunk c) at e * chunks + c
    std::vector<LikelihoodWorkspace> likelihood;     //!< per member
    Matrix rewards;    //!< rows x E: per-step rewards of the last forward pass
    Matrix dRewards;   //!< rows x E: dL/dr per member
    Matrix rRewards;   //!< rows x E: R{r}, the directional derivative of the rewards
    Matrix rdRewards;  //!< rows x E: R{dL/dr} = (d^2 L / dr^2) R{r}
    Matrix laneSums;   //!< P x (E lanes): per-lane partial gradients or products
    Eigen::VectorXd memberLoss;  //!< E: each member's loss from the last evaluation
    Eigen::Index rows = 0;       //!< rows of the last evaluation
    Eigen::Index chunks = 0;     //!< chunks of the last evaluation
    bool gradientReady = false;  //!< a gradient pass on `rows` rows is held
  };

  /**
   * @param net member architecture (its output width must be 1);
   * @param members ensemble size E (the paper uses 3); @param likelihood the likelihood policy.
   */
  RewardModel(NetType net, Eigen::Index members = 3, LikelihoodType likelihood = {})
      : ensemble_(std::move(net), members), likelihood_(std::move(likelihood)) {
    detail::checkSize("metapref::RewardModel::RewardModel()", "output width of the network", 1,
                      ensemble_.net().outputDim());
  }

  //! The paper's reward model: in -> 256 -> 256 -> 256 -> 1, LeakyReLU(0.01), tanh, E = 3.
  static RewardModel paper(Eigen::Index inputDim, Eigen::Index members = 3)
    requires std::is_same_v<NetType, nn::Mlp<Scalar, nn::LeakyReLU, nn::Tanh>>
  {
    return RewardModel(NetType({inputDim, 256, 256, 256, 1}), members);
  }

  const nn::Ensemble<NetType>& ensemble() const { return ensemble_; }  //!< layout and members
  const NetType& net() const { return ensemble_.net(); }              //!< the member architecture
  const LikelihoodType& likelihood() const { return likelihood_; }    //!< the likelihood policy
  Eigen::Index members() const { return ensemble_.members(); }        //!< E
  Eigen::Index numParams() const { return ensemble_.numParams(); }    //!< length of theta
  Eigen::Index inputDim() const { return net().inputDim(); }          //!< obs_dim + act_dim
  //! Worker threads (work items are (member, lane) pairs; results do not depend on the count).
  void setThreads(int t) { ensemble_.setThreads(t); }
  int threads() const { return ensemble_.threads(); }
  /**
   * Target rows per chunk (default 400): a batch of N rows is cut into ceil(N / chunkRows)
   * nearly equal chunks, whatever the thread count.  Smaller chunks keep every intermediate in
   * cache; the chunking is part of the arithmetic (sums run chunk by chunk), so changing it may
   * change results in the last bits, while changing threads() never does.
   */
  void setChunkRows(Eigen::Index n) {
    if (n < 1) detail::fail("metapref::RewardModel::setChunkRows()", "chunk rows", ">= 1", n);
    chunkRows_ = n;
  }
  Eigen::Index chunkRows() const { return chunkRows_; }

  //! Fresh parameters from a seeded initialiser (default U(+-1/sqrt(fan_in))).
  template <class Init = nn::UniformFanIn>
  Vector initialParameters(Rng& rng, const Init& init = {}) const {
    return ensemble_.initialParameters(rng, init);
  }

  /**
   * Per-step rewards of every member: out is N x E.
   */
  void rewards(const ConstVectorRef& theta, const Eigen::Ref<const Matrix>& X, Eigen::Ref<Matrix> out,
               Workspace& ws) const {
    checkTheta("rewards", theta);
    constexpr std::string_view where = "metapref::RewardModel::rewards()";
    detail::checkPositive(where, "rows of `X`", X.rows());
    detail::checkSize(where, "columns of `X`", inputDim(), X.cols());
    detail::checkSize(where, "rows of `out`", X.rows(), out.rows());
    detail::checkSize(where, "columns of `out`", members(), out.cols());
    detail::checkFinite(where, "inputs", X);
    forwardUnchecked(theta.data(), X, ws);
    out = ws.rewards;
  }
  //! Convenience: N x E rewards (allocates).
  Matrix rewards(const ConstVectorRef& theta, const Eigen::Ref<const Matrix>& X) const {
    Workspace ws;
    Matrix out(X.rows(), members());
    rewards(theta, X, out, ws);
    return out;
  }

  //! Ensemble loss sum_e L_e on a batch.
  double loss(const ConstVectorRef& theta, const Batch& batch, Workspace& ws) const {
    checkBatch("loss", theta, batch);
    forwardAndLikelihood(theta, batch, ws);
    return sumMemberLosses(ws);
  }
  double loss(const ConstVectorRef& theta, const Batch& batch) const {
    Workspace ws;
    return loss(theta, batch, ws);
  }

  /**
   * Ensemble loss and its gradient with respect to theta (grad has numParams() entries).
   * Leaves ws ready for hessianVectorProductAfterGradient() at the same theta and batch.
   */
  double lossAndGradient(const ConstVectorRef& theta, const Batch& batch, VectorRef grad, Workspace& ws) const {
    checkBatch("lossAndGradient", theta, batch);
    detail::checkSize("metapref::RewardModel::lossAndGradient()", "size of `grad`", numParams(), grad.size());
    lossAndGradientUnchecked(theta.data(), batch, grad.data(), ws);
    return sumMemberLosses(ws);
  }
  double lossAndGradient(const ConstVectorRef& theta, const Batch& batch, VectorRef grad) const {
    Workspace ws;
    return lossAndGradient(theta, batch, grad, ws);
  }

  /**
   * Exact Hessian-vector product hv = (d^2 L / dtheta^2) v on a batch (forward-over-reverse).
   * Runs the forward and backward passes itself; returns the loss at theta.
   */
  double hessianVectorProduct(const ConstVectorRef& theta, const Batch& batch, const ConstVectorRef& v,
                              VectorRef hv, Workspace& ws, VectorRef grad) const {
    checkBatch("hessianVectorProduct", theta, batch);
    constexpr std::string_view where = "metapref::RewardModel::hessianVectorProduct()";
    detail::checkSize(where, "size of `v`", numParams(), v.size());
    detail::checkSize(where, "size of `hv`", numParams(), hv.size());
    detail::checkSize(where, "size of `grad`", numParams(), grad.size());
    detail::checkFinite(where, "v", v);
    lossAndGradientUnchecked(theta.data(), batch, grad.data(), ws);
    hvpUnchecked(theta.data(), batch, v.data(), hv.data(), ws);
    return sumMemberLosses(ws);
  }
  void hessianVectorProduct(const ConstVectorRef& theta, const Batch& batch, const ConstVectorRef& v,
                            VectorRef hv) const {
    Workspace ws;
    Vector grad(numParams());
    hessianVectorProduct(theta, batch, v, hv, ws, grad);
  }

  /**
   * hv = H v reusing the passes of the last lossAndGradient() on the same theta and batch
   * (what a second-order meta-learner calls once per inner step on the way back).
   */
  void hessianVectorProductAfterGradient(const ConstVectorRef& theta, const Batch& batch, const ConstVectorRef& v,
                                         VectorRef hv, Workspace& ws) const {
    checkBatch("hessianVectorProductAfterGradient", theta, batch);
    constexpr std::string_view where = "metapref::RewardModel::hessianVectorProductAfterGradient()";
    detail::checkSize(where, "size of `v`", numParams(), v.size());
    detail::checkSize(where, "size of `hv`", numParams(), hv.size());
    if (!ws.gradientReady || ws.rows != batch.rows())
      detail::fail(where, "workspace state", "lossAndGradient() on the same batch first", "a stale workspace");
    hvpUnchecked(theta.data(), batch, v.data(), hv.data(), ws);
  }

  /**
   * P(second preferred) per pair and member: B x E.
   */
  Matrix probabilities(const ConstVectorRef& theta, const Batch& batch, Workspace& ws) const {
    checkBatch("probabilities", theta, batch, false);
    Matrix out(batch.pairs(), members());
    forwardUnchecked(theta.data(), batch.inputs(), ws);
    for (Eigen::Index e = 0; e < members(); ++e) {
      const auto r = ws.rewards.col(e);
      for (Eigen::Index b = 0; b < batch.pairs(); ++b)
        out(b, e) = static_cast<Scalar>(likelihood_.probabilitySecond(
            detail::segmentReturn(batch, r.data(), b, true) - detail::segmentReturn(batch, r.data(), b, false)));
    }
    return out;
  }
  Matrix probabilities(const ConstVectorRef& theta, const Batch& batch) const {
    Workspace ws;
    return probabilities(theta, batch, ws);
  }

  /**
   * Accuracy of the predictions 1[R_2 - R_1 > 0] against the decisive labels, per member, over
   * all (member, pair) entries, and for the ensemble-mean reward.
   * @throws DimensionError if the batch has no decisive label.
   */
  PreferenceAccuracy accuracy(const ConstVectorRef& theta, const Batch& batch, Workspace& ws) const {
    checkBatch("accuracy", theta, batch, false);
    const Eigen::Index n = batch.decisiveCount();
    if (n == 0) detail::fail<DimensionError>("metapref::RewardModel::accuracy()", "decisive pairs in the batch", "> 0", 0);
    forwardUnchecked(theta.data(), batch.inputs(), ws);
    return accuracyFromForward(batch, ws);
  }
  PreferenceAccuracy accuracy(const ConstVectorRef& theta, const Batch& batch) const {
    Workspace ws;
    return accuracy(theta, batch, ws);
  }

  /**
   * Accuracy from the member outputs already in ws (after loss() or lossAndGradient() on the
   * same batch): no extra forward pass.
   */
  PreferenceAccuracy accuracyFromForward(const Batch& batch, const Workspace& ws) const {
    PreferenceAccuracy acc;
    const Eigen::Index E = members(), B = batch.pairs();
    acc.perMember.setZero(E);
    acc.counted = batch.decisiveCount();
    if (acc.counted == 0) return acc;
    Eigen::VectorXd meanLogit = Eigen::VectorXd::Zero(B);
    for (Eigen::Index e = 0; e < E; ++e) {
      const auto r = ws.rewards.col(e);
      for (Eigen::Index b = 0; b < B; ++b) {
        const double z = detail::segmentReturn(batch, r.data(), b, true) - detail::segmentReturn(batch, r.data(), b, false);
        meanLogit(b) += z / static_cast<double>(E);
        const Label y = batch.label(b);
        if (y == Label::FirstPreferred || y == Label::SecondPreferred)
          acc.perMember(e) += ((z > 0) == (y == Label::SecondPreferred)) ? 1.0 : 0.0;
      }
    }
    double ens = 0.0;
    for (Eigen::Index b = 0; b < B; ++b) {
      const Label y = batch.label(b);
      if (y == Label::FirstPreferred || y == Label::SecondPreferred)
        ens += ((meanLogit(b) > 0) == (y == Label::SecondPreferred)) ? 1.0 : 0.0;
    }
    acc.perMember /= static_cast<double>(acc.counted);
    acc.memberMean = acc.perMember.mean();
    acc.ensemble = ens / static_cast<double>(acc.counted);
    return acc;
  }

  // ---- unchecked kernels for meta-learners that validated their inputs once ----

  /**
   * Forward pass of every member on X without checks: ws.rewards = r (rows x E).
   * Work items are (member, lane); lane l runs chunks l, l + kLanes, ... in order.
   */
  void forwardUnchecked(const Scalar* theta, const Eigen::Ref<const Matrix>& X, Workspace& ws) const {
    prepare(ws, X.rows());
    const auto& net = ensemble_.net();
    const Eigen::Index P = net.numParams();
    forEachItem(ws, [&](Eigen::Index e, Eigen::Index c, Eigen::Index r0, Eigen::Index n) {
      auto& cws = ws.chunk[static_cast<std::size_t>(e * ws.chunks + c)];
      net.forwardUnchecked(theta + e * P, X.middleRows(r0, n), cws);
      ws.rewards.col(e).segment(r0, n) = cws.output().col(0);
    });
  }

  //! lossAndGradient() without checks; member losses in ws.memberLoss.
  void lossAndGradientUnchecked(const Scalar* theta, const Batch& batch, Scalar* grad, Workspace& ws) const {
    forwardUnchecked(theta, batch.inputs(), ws);
    for (Eigen::Index e = 0; e < members(); ++e) {
      const auto u = static_cast<std::size_t>(e);
      ws.memberLoss(e) = likelihood_.evaluate(batch, ws.rewards.col(e).data(), ws.dRewards.col(e).data(), ws.likelihood[u]);
    }
    const auto& net = ensemble_.net();
    const Eigen::Index P = net.numParams();
    const auto& X = batch.inputs();
    forEachItem(ws, [&](Eigen::Index e, Eigen::Index c, Eigen::Index r0, Eigen::Index n) {
      auto& cws = ws.chunk[static_cast<std::size_t>(e * ws.chunks + c)];
      const Eigen::Index lane = c % kLanes;
      net.backwardUnchecked(theta + e * P, X.middleRows(r0, n), ws.dRewards.col(e).segment(r0, n),
                            ws.laneSums.col(e * kLanes + lane).data(), cws, false, c >= kLanes);
    });
    reduceLanes(ws, grad);
    ws.gradientReady = true;
  }

  //! hessianVectorProductAfterGradient() without checks.
  void hvpUnchecked(const Scalar* theta, const Batch& batch, const Scalar* v, Scalar* hv, Workspace& ws) const {
    const auto& net = ensemble_.net();
    const Eigen::Index P = net.numParams();
    const auto& X = batch.inputs();
    // The likelihood's curvature couples the two segments of a pair, which may lie in different
    // chunks: R-forward every chunk, apply the curvature per member, then R-backward.
    forEachItem(ws, [&](Eigen::Index e, Eigen::Index c, Eigen::Index r0, Eigen::Index n) {
      auto& cws = ws.chunk[static_cast<std::size_t>(e * ws.chunks + c)];
      net.rForwardUnchecked(theta + e * P, X.middleRows(r0, n), v + e * P, cws);
      ws.rRewards.col(e).segment(r0, n) = cws.rOutput().col(0);
    });
    for (Eigen::Index e = 0; e < members(); ++e)
      likelihood_.curvature(batch, ws.likelihood[static_cast<std::size_t>(e)], ws.rRewards.col(e).data(),
                            ws.rdRewards.col(e).data());
    forEachItem(ws, [&](Eigen::Index e, Eigen::Index c, Eigen::Index r0, Eigen::Index n) {
      auto& cws = ws.chunk[static_cast<std::size_t>(e * ws.chunks + c)];
      const Eigen::Index lane = c % kLanes;
      net.rBackwardUnchecked(theta + e * P, X.middleRows(r0, n), v + e * P, ws.rdRewards.col(e).segment(r0, n),
                             ws.laneSums.col(e * kLanes + lane).data(), cws, c >= kLanes);
    });
    reduceLanes(ws, hv);
  }
  //! The sum of ws.memberLoss in member order.
  double sumMemberLosses(const Workspace& ws) const {
    double s = 0.0;
    for (Eigen::Index e = 0; e < members(); ++e) s += ws.memberLoss(e);
    return s;
  }

 private:
  static constexpr Eigen::Index kLanes = 2;  //!< fixed partial-sum lanes per member

  void prepare(Workspace& ws, Eigen::Index rows) const {
    const Eigen::Index E = members();
    const Eigen::Index chunks = std::max<Eigen::Index>(1, (rows + chunkRows_ - 1) / chunkRows_);
    if (ws.rows != rows || ws.chunks != chunks || ws.rewards.cols() != E) {
      ws.chunk.resize(static_cast<std::size_t>(E * chunks));
      ws.rewards.resize(rows, E);
      ws.dRewards.resize(rows, E);
      ws.rRewards.resize(rows, E);
      ws.rdRewards.resize(rows, E);
      ws.rows = rows;
      ws.chunks = chunks;
    }
    if (ws.laneSums.rows() != ensemble_.net().numParams() || ws.laneSums.cols() != E * kLanes)
      ws.laneSums.resize(ensemble_.net().numParams(), E * kLanes);
    ws.likelihood.resize(static_cast<std::size_t>(E));
    if (ws.memberLoss.size() != E) ws.memberLoss.resize(E);
    ws.gradientReady = false;
  }
  //! Runs fn(member, chunk, firstRow, rows) over every chunk: items (member, lane) in parallel.
  template <class Fn>
  void forEachItem(const Workspace& ws, Fn&& fn) const {
    const Eigen::Index E = members(), C = ws.chunks, N = ws.rows;
    const Eigen::Index lanes = std::min(kLanes, C);
    parallelFor(static_cast<int>(E * lanes), threads(), [&](int item) {
      const Eigen::Index e = item / lanes, lane = item % lanes;
      for (Eigen::Index c = lane; c < C; c += kLanes) {
        const Eigen::Index r0 = N * c / C, r1 = N * (c + 1) / C;
        fn(e, c, r0, r1 - r0);
      }
    });
  }
  //! out (E P) = sum of the lanes of each member, in lane order.
  void reduceLanes(const Workspace& ws, Scalar* out) const {
    const Eigen::Index P = ensemble_.net().numParams();
    for (Eigen::Index e = 0; e < members(); ++e) {
      Eigen::Map<Vector> o(out + e * P, P);
      if (ws.chunks >= kLanes)
        o.noalias() = ws.laneSums.col(e * kLanes) + ws.laneSums.col(e * kLanes + 1);
      else
        o = ws.laneSums.col(e * kLanes);
    }
  }
  void forwardAndLikelihood(const ConstVectorRef& theta, const Batch& batch, Workspace& ws) const {
    forwardUnchecked(theta.data(), batch.inputs(), ws);
    for (Eigen::Index e = 0; e < members(); ++e)
      ws.memberLoss(e) = likelihood_.evaluate(batch, ws.rewards.col(e).data(), ws.dRewards.col(e).data(),
                                              ws.likelihood[static_cast<std::size_t>(e)]);
  }
  void checkTheta(const char* method, const ConstVectorRef& theta) const {
    const std::string where = std::string("metapref::RewardModel::") + method + "()";
    detail::checkSize(where, "size of `theta`", numParams(), theta.size());
    detail::checkFinite(where, "theta", theta);
  }
  void checkBatch(const char* method, const ConstVectorRef& theta, const Batch& batch, bool needLabels = true) const {
    checkTheta(method, theta);
    const std::string where = std::string("metapref::RewardModel::") + method + "()";
    detail::checkPositive(where, "pairs in the batch", batch.pairs());
    detail::checkSize(where, "input width of the batch", inputDim(), batch.inputDim());
    if (needLabels && batch.labelledCount() == 0)
      detail::fail<DimensionError>(where, "labelled pairs in the batch", "> 0", 0);
  }

  nn::Ensemble<NetType> ensemble_;
  LikelihoodType likelihood_;
  Eigen::Index chunkRows_ = 400;
};

}  // namespace metapref

#endif
