/**
 * @file preference/likelihood.hpp
 * @brief What a preference likelihood policy computes, and helpers shared by likelihoods.
 *        MIT License.
 *
 * A likelihood turns the per-step rewards of a batch (one value per input row) into a scalar
 * loss.  It must provide, for a PreferenceBatch<S> `batch` and reward pointers of batch.rows():
 *
 *   double evaluate(batch, const S* r, S* dr, LikelihoodWorkspace& w) const;
 *       the loss, dL/dr per row into dr, and whatever curvature() needs into w;
 *   void curvature(batch, LikelihoodWorkspace& w, const S* Rr, S* Rdr) const;
 *       Rdr = (d^2 L / dr^2) Rr, the product the Hessian-vector product needs;
 *   double probabilitySecond(double logit) const;  P(second preferred) for a logit R2 - R1.
 *
 * See metapref::PreferenceLikelihood (preference/concepts.hpp) for the checked form.
 */
#ifndef METAPREF_PREFERENCE_LIKELIHOOD_HPP
#define METAPREF_PREFERENCE_LIKELIHOOD_HPP

#include <Eigen/Core>

#include "metapref/preference/batch.hpp"

namespace metapref {

//! Per-pair terms a likelihood keeps between evaluate() and curvature().
struct LikelihoodWorkspace {
  Eigen::VectorXd logit;  //!< z_b = R_2 - R_1 per pair
  Eigen::VectorXd d1;     //!< dL/dz_b (already divided by the number of labelled pairs)
  Eigen::VectorXd d2;     //!< d^2 L / dz_b^2 (likewise)
  Eigen::VectorXd scratch;  //!< per-pair scratch for curvature()
  void resize(Eigen::Index pairs) {
    if (logit.size() != pairs) {
      logit.resize(pairs);
      d1.resize(pairs);
      d2.resize(pairs);
      scratch.resize(pairs);
    }
  }
};

namespace detail {

//! Segment return R = sum_t r_t of the first (second = false) or second segment of pair b.
template <class S>
double segmentReturn(const PreferenceBatch<S>& batch, const S* r, Eigen::Index b, bool second) {
  const Eigen::Index k = batch.segmentLength();
  const S* p = r + (second ? batch.pairs() * k : 0) + b * k;
  double s = 0.0;
  for (Eigen::Index t = 0; t < k; ++t) s += static_cast<double>(p[t]);
  return s;
}

//! Spreads a per-pair derivative g_b = dL/dz_b onto the rows: dr = -g_b (first), +g_b (second).
template <class S>
void spreadPairDerivative(const PreferenceBatch<S>& batch, const Eigen::VectorXd& g, S* dr) {
  const Eigen::Index k = batch.segmentLength(), B = batch.pairs();
  for (Eigen::Index b = 0; b < B; ++b) {
    const S v = static_cast<S>(g(b));
    S* p1 = dr + b * k;
    S* p2 = dr + B * k + b * k;
    for (Eigen::Index t = 0; t < k; ++t) {
      p1[t] = -v;
      p2[t] = v;
    }
  }
}

//! z_b = R_2 - R_1 for every pair.
template <class S>
void pairLogits(const PreferenceBatch<S>& batch, const S* r, Eigen::VectorXd& z) {
  for (Eigen::Index b = 0; b < batch.pairs(); ++b)
    z(b) = segmentReturn(batch, r, b, true) - segmentReturn(batch, r, b, false);
}

}  // namespace detail

}  // namespace metapref

#endif
