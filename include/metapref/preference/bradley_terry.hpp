/**
 * @file preference/bradley_terry.hpp
 * @brief The Bradley-Terry preference likelihood on summed segment rewards.  MIT License.
 *
 * For a pair with predicted returns R_1 = sum_t r(s^1_t, a^1_t) and R_2 likewise,
 * \f[ z = R_2 - R_1,\qquad P(\sigma_2 \succ \sigma_1) = (1-\varepsilon)\,\mathrm{sigmoid}(z) + \varepsilon/2 \f]
 * with an optional noise probability epsilon (a teacher who answers at random with probability
 * epsilon).  The loss is the binary cross-entropy against the target
 * \f[ y' = (1 - 2m)\, y + m,\qquad y = 1 \text{ (second)},\ 0 \text{ (first)},\ 0.5 \text{ (equal)} \f]
 * with label smoothing m, averaged over the labelled pairs (skipped pairs have no weight):
 * \f[ L = \frac{1}{n} \sum_b -y'_b \log P_b - (1 - y'_b) \log (1 - P_b). \f]
 * With epsilon = 0 it is computed in the stable logit form softplus(z) - y' z.
 *
 * @code
 * @article{bradley1952rank, title={Rank analysis of incomplete block designs: I. The method of
 *   paired comparisons}, author={Bradley, Ralph Allan and Terry, Milton E}, journal={Biometrika},
 *   volume={39}, number={3/4}, pages={324--345}, year={1952}}
 * @endcode
 */
#ifndef METAPREF_PREFERENCE_BRADLEY_TERRY_HPP
#define METAPREF_PREFERENCE_BRADLEY_TERRY_HPP

#include <cmath>
#include <string>

#include "metapref/core/check.hpp"
#include "metapref/preference/batch.hpp"
#include "metapref/preference/likelihood.hpp"

namespace metapref {

//! Bradley-Terry likelihood with optional label smoothing and noise.
class BradleyTerry {
 public:
  struct Options {
    double labelSmoothing = 0.0;  //!< m in [0, 0.5)
    double noise = 0.0;           //!< epsilon in [0, 1)
    void validate() const {
      constexpr std::string_view where = "metapref::BradleyTerry::Options::validate()";
      if (!(labelSmoothing >= 0.0 && labelSmoothing < 0.5))
        detail::fail(where, "labelSmoothing", "a value in [0, 0.5)", labelSmoothing);
      if (!(noise >= 0.0 && noise < 1.0)) detail::fail(where, "noise", "a value in [0, 1)", noise);
    }
  };

  BradleyTerry() = default;
  explicit BradleyTerry(Options o) : options_(o) { options_.validate(); }
  const Options& options() const { return options_; }
  std::string name() const { return "bradley_terry"; }

  //! sigmoid without overflow.
  static double sigmoid(double z) {
    if (z >= 0) return 1.0 / (1.0 + std::exp(-z));
    const double e = std::exp(z);
    return e / (1.0 + e);
  }

  //! P(second preferred) for a logit z = R_2 - R_1, noise included.
  double probabilitySecond(double z) const {
    return (1.0 - options_.noise) * sigmoid(z) + 0.5 * options_.noise;
  }

  //! The smoothed training target y' of a label (not for Skipped).
  double target(Label y) const {
    return (1.0 - 2.0 * options_.labelSmoothing) * secondPreferredTarget(y) + options_.labelSmoothing;
  }

  /**
   * Per-pair loss l(z) for target t, with dl/dz and d^2l/dz^2.
   */
  void pairTerms(double z, double t, double& loss, double& d1, double& d2) const {
    const double s = sigmoid(z);
    const double eps = options_.noise;
    if (eps == 0.0) {
      loss = std::max(z, 0.0) + std::log1p(std::exp(-std::abs(z))) - t * z;
      d1 = s - t;
      d2 = s * (1.0 - s);
      return;
    }
    const double P = (1.0 - eps) * s + 0.5 * eps;
    loss = -t * std::log(P) - (1.0 - t) * std::log(1.0 - P);
    const double q = (1.0 - eps) * s * (1.0 - s);        // dP/dz
    const double dq = q * (1.0 - 2.0 * s);                // d^2P/dz^2
    const double lP = (P - t) / (P * (1.0 - P));          // dl/dP
    const double lPP = t / (P * P) + (1.0 - t) / ((1.0 - P) * (1.0 - P));  // d^2l/dP^2
    d1 = q * lP;
    d2 = dq * lP + q * q * lPP;
  }

  /**
   * Loss of one ensemble member: r holds batch.rows() per-step rewards; writes dL/dr into dr.
   * @throws DimensionError if no pair is labelled.
   */
  template <class S>
  double evaluate(const PreferenceBatch<S>& batch, const S* r, S* dr, LikelihoodWorkspace& w) const {
    const Eigen::Index B = batch.pairs();
    const Eigen::Index n = batch.labelledCount();
    if (n == 0)
      detail::fail<DimensionError>("metapref::BradleyTerry::evaluate()", "labelled pairs in the batch", "> 0", 0);
    w.resize(B);
    detail::pairLogits(batch, r, w.logit);
    const double inv = 1.0 / static_cast<double>(n);
    double total = 0.0;
    for (Eigen::Index b = 0; b < B; ++b) {
      const Label y = batch.label(b);
      if (y == Label::Skipped) {
        w.d1(b) = 0.0;
        w.d2(b) = 0.0;
        continue;
      }
      double l, d1, d2;
      pairTerms(w.logit(b), target(y), l, d1, d2);
      total += l;
      w.d1(b) = d1 * inv;
      w.d2(b) = d2 * inv;
    }
    detail::spreadPairDerivative(batch, w.d1, dr);
    return total * inv;
  }

  //! Rdr = (d^2 L / dr^2) Rr: the curvature is d2_b on the direction Rz_b = sum Rr_2 - sum Rr_1.
  template <class S>
  void curvature(const PreferenceBatch<S>& batch, LikelihoodWorkspace& w, const S* Rr, S* Rdr) const {
    const Eigen::Index B = batch.pairs();
    Eigen::VectorXd& g = w.scratch;
    for (Eigen::Index b = 0; b < B; ++b)
      g(b) = w.d2(b) * (detail::segmentReturn(batch, Rr, b, true) - detail::segmentReturn(batch, Rr, b, false));
    detail::spreadPairDerivative(batch, g, Rdr);
  }

 private:
  Options options_;
};

}  // namespace metapref

#endif
