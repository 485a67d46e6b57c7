/**
 * @file nn/init.hpp
 * @brief Seeded parameter initialisers.  MIT License.
 *
 * An initialiser fills one network's slice of a flat parameter vector with the caller's
 * generator.  Two policies:
 *  - UniformFanIn: W and b uniform in +-1/sqrt(fan_in) (PyTorch's nn.Linear default, which the
 *    authors' reward ensemble uses).
 *  - Orthogonal: W with orthonormal columns (or rows, when in < out) times a gain, b = 0 (the
 *    authors' SAC actor and critics).
 */
#ifndef METAPREF_NN_INIT_HPP
#define METAPREF_NN_INIT_HPP

#include <cmath>
#include <string>

#include <Eigen/Core>
#include <Eigen/QR>

#include "metapref/core/random.hpp"

namespace metapref::nn {

//! W, b ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
struct UniformFanIn {
  std::string name() const { return "uniform_fan_in"; }
  template <class Net>
  void operator()(const Net& net, typename Net::Scalar* theta, Rng& rng) const {
    using S = typename Net::Scalar;
    for (Eigen::Index l = 0; l < net.numLayers(); ++l) {
      auto W = net.weight(theta, l);
      auto b = net.bias(theta, l);
      const double bound = 1.0 / std::sqrt(static_cast<double>(W.rows()));
      for (Eigen::Index j = 0; j < W.cols(); ++j)
        for (Eigen::Index i = 0; i < W.rows(); ++i) W(i, j) = static_cast<S>(uniform(rng, -bound, bound));
      for (Eigen::Index i = 0; i < b.size(); ++i) b(i) = static_cast<S>(uniform(rng, -bound, bound));
    }
  }
};

//! W = gain * (semi-)orthogonal matrix from the QR factorisation of a Gaussian matrix, b = 0.
struct Orthogonal {
  double gain = 1.0;
  std::string name() const { return "orthogonal"; }
  template <class Net>
  void operator()(const Net& net, typename Net::Scalar* theta, Rng& rng) const {
    using S = typename Net::Scalar;
    for (Eigen::Index l = 0; l < net.numLayers(); ++l) {
      auto W = net.weight(theta, l);
      const Eigen::Index r = std::max(W.rows(), W.cols()), c = std::min(W.rows(), W.cols());
      Eigen::MatrixXd G(r, c);
      for (Eigen::Index j = 0; j < c; ++j)
        for (Eigen::Index i = 0; i < r; ++i) G(i, j) = normal(rng);
      Eigen::HouseholderQR<Eigen::MatrixXd> qr(G);
      Eigen::MatrixXd Q = qr.householderQ() * Eigen::MatrixXd::Identity(r, c);
      // Sign fix so that the distribution is uniform (Haar): Q <- Q diag(sign(diag R)).
      const Eigen::MatrixXd& R = qr.matrixQR();
      for (Eigen::Index j = 0; j < c; ++j)
        if (R(j, j) < 0) Q.col(j) = -Q.col(j);
      if (W.rows() >= W.cols())
        W = (gain * Q).cast<S>();
      else
        W = (gain * Q.transpose()).cast<S>();
      net.bias(theta, l).setZero();
    }
  }
};

}  // namespace metapref::nn

#endif
