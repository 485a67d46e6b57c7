/**
 * @file nn/activation.hpp
 * @brief Activation policies with value, first and second derivative.  MIT License.
 *
 * An activation a = f(z) is applied in place to a contiguous array.  Its derivatives are
 * expressed through the output a, not the input z, so a network keeps only its layer outputs:
 *
 *   ReLU       f = max(z, 0)            f' = 1[a > 0]              f'' = 0
 *   LeakyReLU  f = max(z, s z), 0<=s<1   f' = 1[a > 0] + s 1[a <= 0] f'' = 0
 *   Tanh       f = tanh z               f' = 1 - a^2               f'' = -2 a (1 - a^2)
 *   Identity   f = z                    f' = 1                     f'' = 0
 *
 * (For the piecewise-linear ones a > 0 exactly when z > 0, since 0 <= s.)  The kinks of ReLU
 * and LeakyReLU at z = 0 take the left derivative; second derivatives there are taken as 0.
 */
#ifndef METAPREF_NN_ACTIVATION_HPP
#define METAPREF_NN_ACTIVATION_HPP

#include <cmath>
#include <string>

#include <Eigen/Core>

#include "metapref/core/check.hpp"

namespace metapref::nn {

//! Rectified linear unit, f(z) = max(z, 0).
struct ReLU {
  static constexpr bool hasCurvature = false;  //!< f'' == 0 everywhere
  std::string name() const { return "relu"; }
  //! a <- f(a), n values.
  template <class S>
  void apply(S* a, Eigen::Index n) const {
    for (Eigen::Index i = 0; i < n; ++i) a[i] = a[i] > S(0) ? a[i] : S(0);
  }
  //! g <- f'(z) * g, with f' read from the outputs a.
  template <class S>
  void multiplyDerivative(const S* a, S* g, Eigen::Index n) const {
    for (Eigen::Index i = 0; i < n; ++i) g[i] = a[i] > S(0) ? g[i] : S(0);
  }
  //! out <- out + f''(z) * x * y (nothing: f'' = 0).
  template <class S>
  void addCurvature(const S*, const S*, const S*, S*, Eigen::Index) const {}
  //! Value of one scalar (for tests).
  double value(double z) const { return z > 0 ? z : 0.0; }
  //! s of the piecewise-linear form f(z) = z > 0 ? z : s z (fused into matrix-product kernels).
  double negativeSlope() const { return 0.0; }
};

//! Leaky ReLU, f(z) = z for z > 0 and s z otherwise, with slope s in [0, 1).
struct LeakyReLU {
  static constexpr bool hasCurvature = false;
  double slope = 0.01;  //!< the negative-side slope s

  std::string name() const { return "leaky_relu"; }
  //! Throws unless 0 <= slope < 1 (needed to read f' from the output).
  void validate() const {
    if (!(slope >= 0.0 && slope < 1.0))
      detail::fail("metapref::nn::LeakyReLU::validate()", "slope", "a value in [0, 1)", slope);
  }
  template <class S>
  void apply(S* a, Eigen::Index n) const {
    const S s = static_cast<S>(slope);
    for (Eigen::Index i = 0; i < n; ++i) a[i] = a[i] > S(0) ? a[i] : s * a[i];
  }
  template <class S>
  void multiplyDerivative(const S* a, S* g, Eigen::Index n) const {
    const S s = static_cast<S>(slope);
    for (Eigen::Index i = 0; i < n; ++i) g[i] = a[i] > S(0) ? g[i] : s * g[i];
  }
  template <class S>
  void addCurvature(const S*, const S*, const S*, S*, Eigen::Index) const {}
  double value(double z) const { return z > 0 ? z : slope * z; }
  double negativeSlope() const { return slope; }  //!< f(z) = z > 0 ? z : s z
};

//! Hyperbolic tangent.
struct Tanh {
  static constexpr bool hasCurvature = true;
  std::string name() const { return "tanh"; }
  template <class S>
  void apply(S* a, Eigen::Index n) const {
    Eigen::Map<Eigen::Array<S, Eigen::Dynamic, 1>> m(a, n);
    m = m.tanh();
  }
  template <class S>
  void multiplyDerivative(const S* a, S* g, Eigen::Index n) const {
    for (Eigen::Index i = 0; i < n; ++i) g[i] *= S(1) - a[i] * a[i];
  }
  //! out <- out + f''(z) x y, f'' = -2 a (1 - a^2).
  template <class S>
  void addCurvature(const S* a, const S* x, const S* y, S* out, Eigen::Index n) const {
    for (Eigen::Index i = 0; i < n; ++i) out[i] += S(-2) * a[i] * (S(1) - a[i] * a[i]) * x[i] * y[i];
  }
  double value(double z) const { return std::tanh(z); }
};

//! Identity, f(z) = z.
struct Identity {
  static constexpr bool hasCurvature = false;
  std::string name() const { return "identity"; }
  template <class S>
  void apply(S*, Eigen::Index) const {}
  template <class S>
  void multiplyDerivative(const S*, S*, Eigen::Index) const {}
  template <class S>
  void addCurvature(const S*, const S*, const S*, S*, Eigen::Index) const {}
  double value(double z) const { return z; }
  double negativeSlope() const { return 1.0; }  //!< f(z) = z > 0 ? z : 1 z
};

}  // namespace metapref::nn

namespace metapref::detail {
template <class A>
void validateActivation(const A& a) {
  if constexpr (requires { a.validate(); }) a.validate();
}
}  // namespace metapref::detail

#endif
