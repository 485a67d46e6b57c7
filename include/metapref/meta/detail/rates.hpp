/**
 * @file meta/detail/rates.hpp
 * @brief The element-wise operations every inner learning-rate policy shares, written once
 *        over the policy's segments.  MIT License.
 */
#ifndef METAPREF_META_DETAIL_RATES_HPP
#define METAPREF_META_DETAIL_RATES_HPP

#include <Eigen/Core>

#include "metapref/meta/types.hpp"

namespace metapref::detail {

template <class S>
using VecMap = Eigen::Map<Eigen::Matrix<S, Eigen::Dynamic, 1>>;
template <class S>
using ConstVecMap = Eigen::Map<const Eigen::Matrix<S, Eigen::Dynamic, 1>>;

//! a = transform(rho) for every rate.
template <class Policy, class S>
void effectiveRates(const Policy& p, const Eigen::Matrix<S, Eigen::Dynamic, 1>& rho,
                    Eigen::Matrix<S, Eigen::Dynamic, 1>& a) {
  if (a.size() != rho.size()) a.resize(rho.size());
  for (Eigen::Index i = 0; i < rho.size(); ++i) a(i) = static_cast<S>(p.rateFromRaw(static_cast<double>(rho(i))));
}

//! out = theta - a_k (.) g  (out may alias theta).
template <class Policy, class S>
void innerStep(const Policy& p, const RateLayout& l, int k, const S* a, const S* theta, const S* g, S* out) {
  p.forEachSegment(l, k, [&](Eigen::Index first, Eigen::Index n, Eigen::Index r, bool elementwise) {
    ConstVecMap<S> th(theta + first, n), gr(g + first, n);
    VecMap<S> o(out + first, n);
    if (elementwise)
      o = th - ConstVecMap<S>(a + r, n).cwiseProduct(gr);
    else
      o = th - a[r] * gr;
  });
}

//! out = a_k (.) v.
template <class Policy, class S>
void multiplyByRates(const Policy& p, const RateLayout& l, int k, const S* a, const S* v, S* out) {
  p.forEachSegment(l, k, [&](Eigen::Index first, Eigen::Index n, Eigen::Index r, bool elementwise) {
    ConstVecMap<S> vv(v + first, n);
    VecMap<S> o(out + first, n);
    if (elementwise)
      o = ConstVecMap<S>(a + r, n).cwiseProduct(vv);
    else
      o = a[r] * vv;
  });
}

/**
 * dL/da_k contribution of step k: since theta_{k+1} = theta_k - a_k (.) g_k,
 * \f[ \frac{\partial L}{\partial a_r} \mathrel{+}= -\sum_{i \in r} (g_k)_i (\lambda_{k+1})_i \f]
 * accumulated in double.
 */
template <class Policy, class S>
void accumulateRateGradient(const Policy& p, const RateLayout& l, int k, const S* g, const S* lambda, double* gA) {
  p.forEachSegment(l, k, [&](Eigen::Index first, Eigen::Index n, Eigen::Index r, bool elementwise) {
    if (elementwise) {
      for (Eigen::Index i = 0; i < n; ++i)
        gA[r + i] -= static_cast<double>(g[first + i]) * static_cast<double>(lambda[first + i]);
    } else {
      double s = 0.0;
      for (Eigen::Index i = 0; i < n; ++i) s += static_cast<double>(g[first + i]) * static_cast<double>(lambda[first + i]);
      gA[r] -= s;
    }
  });
}

//! dL/drho = (da/drho) dL/da (zero for a policy whose rates are not learned).
template <class Policy, class S>
void chainRateGradient(const Policy& p, const Eigen::Matrix<S, Eigen::Dynamic, 1>& rho,
                       const Eigen::Matrix<S, Eigen::Dynamic, 1>& a, const Eigen::VectorXd& gA, S* gRho) {
  for (Eigen::Index i = 0; i < rho.size(); ++i) {
    if constexpr (Policy::learned)
      gRho[i] = static_cast<S>(p.rateDerivative(static_cast<double>(rho(i)), static_cast<double>(a(i))) * gA(i));
    else
      gRho[i] = S(0);
  }
}

}  // namespace metapref::detail

#endif
