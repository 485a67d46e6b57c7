/**
 * @file nn/ensemble.hpp
 * @brief An ensemble of E networks of one architecture over one flat parameter vector.
 *        MIT License.
 *
 * Member e owns the slice [e P, (e+1) P) of theta, P = net.numParams(); tensor t of member e
 * starts at e P + net.tensors()[t].offset.  All members see the same input rows (no bagging, as
 * in the authors' code); diversity comes from the seeded initialisation.  Members are evaluated
 * as independent work items, on `threads` threads, and every reduction runs in member order, so
 * results are bit-identical for any thread count.
 */
#ifndef METAPREF_NN_ENSEMBLE_HPP
#define METAPREF_NN_ENSEMBLE_HPP

#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/core/random.hpp"
#include "metapref/nn/init.hpp"
#include "metapref/nn/mlp.hpp"

namespace metapref::nn {

//! Workspaces of every member of an ensemble.
template <class Net>
struct EnsembleWorkspace {
  std::vector<typename Net::Workspace> members;
};

/**
 * E copies of one network architecture.
 * @tparam Net a network type such as Mlp<float, LeakyReLU, Tanh>.
 */
template <class Net>
class Ensemble {
 public:
  using Network = Net;
  using Scalar = typename Net::Scalar;
  using Matrix = typename Net::Matrix;
  using Vector = typename Net::Vector;
  using Workspace = EnsembleWorkspace<Net>;

  //! @param net the architecture; @param members E >= 1.
  Ensemble(Net net, Eigen::Index members) : net_(std::move(net)), members_(members) {
    if (members < 1) detail::fail<DimensionError>("metapref::nn::Ensemble::Ensemble()", "members", ">= 1", members);
  }

  const Net& net() const { return net_; }                       //!< the member architecture
  Eigen::Index members() const { return members_; }              //!< E
  Eigen::Index memberParams() const { return net_.numParams(); }  //!< P
  Eigen::Index numParams() const { return members_ * net_.numParams(); }  //!< E P
  //! Offset of tensor t of member e in the flat vector.
  Eigen::Index tensorOffset(Eigen::Index e, std::size_t t) const {
    return e * net_.numParams() + net_.tensors()[t].offset;
  }
  int threads() const { return threads_; }   //!< worker threads for member-parallel work
  void setThreads(int t) {
    if (t < 1) detail::fail("metapref::nn::Ensemble::setThreads()", "threads", ">= 1", t);
    threads_ = t;
  }

  //! Fills theta (numParams()) member by member with the initialiser and the caller's generator.
  template <class Init = UniformFanIn>
  void initialize(Eigen::Ref<Vector> theta, Rng& rng, const Init& init = {}) const {
    detail::checkSize("metapref::nn::Ensemble::initialize()", "size of `theta`", numParams(), theta.size());
    for (Eigen::Index e = 0; e < members_; ++e) init(net_, theta.data() + e * net_.numParams(), rng);
  }
  //! A freshly initialised parameter vector.
  template <class Init = UniformFanIn>
  Vector initialParameters(Rng& rng, const Init& init = {}) const {
    Vector theta(numParams());
    initialize(theta, rng, init);
    return theta;
  }

  //! Sizes the workspace for E members (call once; forward() does it too).
  void prepare(Workspace& ws) const { ws.members.resize(static_cast<std::size_t>(members_)); }

  /**
   * Forward pass of every member on the same rows X (N x in).  Member e's output is
   * ws.members[e].output().
   */
  void forward(const Eigen::Ref<const Vector>& theta, const Eigen::Ref<const Matrix>& X, Workspace& ws) const {
    checkArgs("forward", theta, X);
    prepare(ws);
    parallelFor(static_cast<int>(members_), threads_, [&](int e) {
      net_.forwardUnchecked(theta.data() + e * net_.numParams(), X, ws.members[static_cast<std::size_t>(e)]);
    });
  }

  /**
   * Predictions of every member for a single-output network: out is N x E, column e = member e.
   */
  void predict(const Eigen::Ref<const Vector>& theta, const Eigen::Ref<const Matrix>& X, Eigen::Ref<Matrix> out,
               Workspace& ws) const {
    constexpr std::string_view where = "metapref::nn::Ensemble::predict()";
    detail::checkSize(where, "network output width", 1, net_.outputDim());
    detail::checkSize(where, "rows of `out`", X.rows(), out.rows());
    detail::checkSize(where, "columns of `out`", members_, out.cols());
    forward(theta, X, ws);
    for (Eigen::Index e = 0; e < members_; ++e) out.col(e) = ws.members[static_cast<std::size_t>(e)].output().col(0);
  }
  //! Convenience: N x E predictions (allocates).
  Matrix predict(const Eigen::Ref<const Vector>& theta, const Eigen::Ref<const Matrix>& X) const {
    Workspace ws;
    Matrix out(X.rows(), members_);
    predict(theta, X, out, ws);
    return out;
  }
  //! Row-wise mean over members of N x E predictions.
  static Vector mean(const Eigen::Ref<const Matrix>& predictions) { return predictions.rowwise().mean(); }
  //! Row-wise population standard deviation over members of N x E predictions.
  static Vector standardDeviation(const Eigen::Ref<const Matrix>& predictions) {
    const Vector mu = predictions.rowwise().mean();
    return ((predictions.colwise() - mu).array().square().rowwise().sum() / static_cast<Scalar>(predictions.cols()))
        .sqrt()
        .matrix();
  }

  /**
   * Backward pass of every member after forward(): G is N x (E * out), the block of columns
   * [e out, (e+1) out) being dL/dY_e.  Writes the whole gradient (numParams()).
   */
  void backward(const Eigen::Ref<const Vector>& theta, const Eigen::Ref<const Matrix>& X,
                const Eigen::Ref<const Matrix>& G, Eigen::Ref<Vector> grad, Workspace& ws) const {
    checkArgs("backward", theta, X);
    constexpr std::string_view where = "metapref::nn::Ensemble::backward()";
    const Eigen::Index m = net_.outputDim();
    detail::checkSize(where, "rows of `dLoss/dOutput`", X.rows(), G.rows());
    detail::checkSize(where, "columns of `dLoss/dOutput`", members_ * m, G.cols());
    detail::checkSize(where, "size of `grad`", numParams(), grad.size());
    if (static_cast<Eigen::Index>(ws.members.size()) != members_)
      detail::fail(where, "workspace state", "forward() first", "a stale workspace");
    parallelFor(static_cast<int>(members_), threads_, [&](int e) {
      const auto P = net_.numParams();
      net_.backwardUnchecked(theta.data() + e * P, X, G.middleCols(e * m, m), grad.data() + e * P,
                             ws.members[static_cast<std::size_t>(e)]);
    });
  }

 private:
  void checkArgs(const char* method, const Eigen::Ref<const Vector>& theta, const Eigen::Ref<const Matrix>& X) const {
    const std::string where = std::string("metapref::nn::Ensemble::") + method + "()";
    detail::checkSize(where, "size of `theta`", numParams(), theta.size());
    detail::checkPositive(where, "rows of `X`", X.rows());
    detail::checkSize(where, "columns of `X`", net_.inputDim(), X.cols());
  }

  Net net_;
  Eigen::Index members_;
  int threads_ = 1;
};

}  // namespace metapref::nn

#endif
