/**
 * @file nn/concepts.hpp
 * @brief Concepts for the network and optimiser policies.  MIT License.
 *
 * A minimal conforming network is nn::Mlp; see its header for the meaning of each member.
 */
#ifndef METAPREF_NN_CONCEPTS_HPP
#define METAPREF_NN_CONCEPTS_HPP

#include <concepts>
#include <vector>

#include <Eigen/Core>

namespace metapref::nn {

/**
 * A differentiable network over flat parameter vectors: it names its Scalar and Workspace,
 * reports its sizes, and runs forward, backward and Hessian-vector products on raw parameter
 * pointers (the unchecked kernels; the checked entry points are the network's own business).
 */
template <class N>
concept Network = requires(const N& net, const typename N::Scalar* theta, typename N::Scalar* out,
                           const Eigen::Ref<const typename N::Matrix>& X, typename N::Workspace& ws) {
  typename N::Scalar;
  typename N::Matrix;
  typename N::Vector;
  typename N::Workspace;
  { net.numParams() } -> std::convertible_to<Eigen::Index>;
  { net.inputDim() } -> std::convertible_to<Eigen::Index>;
  { net.outputDim() } -> std::convertible_to<Eigen::Index>;
  net.tensors();
  net.forwardUnchecked(theta, X, ws);
  net.backwardUnchecked(theta, X, X, out, ws);
  { ws.output() };
};

/**
 * A first-order optimiser stepping a flat parameter vector with its gradient.
 */
template <class O, class V>
concept FlatOptimizer = requires(O& opt, Eigen::Ref<V> theta, const Eigen::Ref<const V>& g) {
  opt.step(theta, g);
};

}  // namespace metapref::nn

#endif
