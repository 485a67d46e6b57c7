/**
 * @file preference/concepts.hpp
 * @brief The preference-likelihood concept.  MIT License.
 *
 * A minimal conforming likelihood (see BradleyTerry for the real one):
 * @code
 * struct LinearLikelihood {   // L = (1/B) sum_b c_b z_b, curvature 0
 *   template <class S> double evaluate(const PreferenceBatch<S>&, const S* r, S* dr, LikelihoodWorkspace&) const;
 *   template <class S> void curvature(const PreferenceBatch<S>&, LikelihoodWorkspace&, const S* Rr, S* Rdr) const;
 *   double probabilitySecond(double z) const;
 * };
 * @endcode
 */
#ifndef METAPREF_PREFERENCE_CONCEPTS_HPP
#define METAPREF_PREFERENCE_CONCEPTS_HPP

#include <concepts>

#include "metapref/preference/batch.hpp"
#include "metapref/preference/likelihood.hpp"

namespace metapref {

template <class L, class S>
concept PreferenceLikelihood = requires(const L& lik, const PreferenceBatch<S>& batch, const S* r, S* dr,
                                        LikelihoodWorkspace& w, double z) {
  { lik.evaluate(batch, r, dr, w) } -> std::convertible_to<double>;
  lik.curvature(batch, w, r, dr);
  { lik.probabilitySecond(z) } -> std::convertible_to<double>;
};

}  // namespace metapref

#endif
