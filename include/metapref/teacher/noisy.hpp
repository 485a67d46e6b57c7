/**
 * @file teacher/noisy.hpp
 * @brief B-Pref's simulated teacher with every knob (Lee et al. 2021), applied in its order.
 *        MIT License.
 *
 * For a pair of segments of length H with true rewards r^1, r^2 and undiscounted returns
 * S_i = sum_t r^i_t:
 *  1. Skip:   if max(S_1, S_2) <= tau_s, the pair is skipped (Label::Skipped; B-Pref keeps
 *             only pairs with max > tau_s): neither segment shows enough of the task.
 *  2. Equal mask: |S_1 - S_2| < tau_e, on the undiscounted returns.
 *  3. Myopia: S_i' = sum_t gamma^(H-1-t) r^i_t (the latest step has weight 1).
 *  4. Rational label y = 1[S_1' < S_2'] (1 = second preferred; ties -> 0).
 *  5. Rationality: if beta > 0, y ~ Bernoulli(sigma(beta (S_2' - S_1'))); beta <= 0 keeps 4.
 *  6. Mistake: y is flipped with probability epsilon.
 *  7. Equal: pairs in the mask of step 2 get Label::Equal (overriding 4-6).
 *
 * Thresholds follow the adaptive margin m (teacher/concepts.hpp: adaptiveMargin), set by the
 * caller before each session with setMargin(m):
 * \f[ \tau_s = m - (1 - \epsilon_{skip}) |m|, \qquad \tau_e = \epsilon_{equal} |m|. \f]
 *  - tau_s skips a pair whose better segment falls short of the mean segment return m by
 *    (1 - eps_skip)|m| or more.  For m >= 0 that is B-Pref's tau_s = eps_skip m exactly; for
 *    negative-reward tasks (the point mass, the reacher) it is (2 - eps_skip) m, where B-Pref's
 *    eps_skip m lies above the mean and its rule never skipped (our fix: B-Pref's intent for
 *    any reward sign).  eps_skip = 0 turns skipping off (tau_s = -infinity).
 *  - The absolute value for tau_e is our fix for negative-reward tasks (a difference threshold
 *    must be positive); for B-Pref's positive rewards it changes nothing.  Turn it off with
 *    `equalUsesAbsoluteMargin = false`.
 *  - B-Pref's scripts pass eps m to a setter that multiplies by eps again, so from the second
 *    session on its thresholds are eps^2 m.  That defect is fixed by default and reproduced with
 *    `squaredEpsilonDefect = true` (the first setMargin() call uses eps, later ones eps^2).
 * setThresholds() sets tau_s and tau_e directly.  Before any call tau_s = -infinity (no skip) and
 * tau_e = 0 (no equal).
 *
 * Random numbers: per pair that is not skipped, one uniform draw if beta > 0, then one if
 * epsilon > 0, so a seed reproduces the labels.
 *
 * @code
 * @inproceedings{lee2021bpref,
 *   title     = {{B-Pref}: Benchmarking Preference-Based Reinforcement Learning},
 *   author    = {Lee, Kimin and Smith, Laura and Dragan, Anca and Abbeel, Pieter},
 *   booktitle = {NeurIPS Datasets and Benchmarks Track},
 *   year      = {2021}}
 * @endcode
 */
#ifndef METAPREF_TEACHER_NOISY_HPP
#define METAPREF_TEACHER_NOISY_HPP

#include <algorithm>
#include <cmath>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/preference/comparison.hpp"
#include "metapref/teacher/concepts.hpp"

namespace metapref {

//! The knobs of the B-Pref teacher; defaults are the perfectly rational oracle.
struct NoisyTeacherOptions {
  double beta = -1.0;                   //!< rationality; <= 0 means deterministic
  double gamma = 1.0;                   //!< myopic discount in (0, 1]
  double epsMistake = 0.0;              //!< probability of flipping the label
  double epsSkip = 0.0;                 //!< skip threshold: tau_s = m - (1 - epsSkip) |m|
  double epsEqual = 0.0;                //!< equal threshold / margin
  bool squaredEpsilonDefect = false;    //!< reproduce B-Pref's eps^2 m after the first session
  bool equalUsesAbsoluteMargin = true;  //!< tau_e = eps_equal |m| (false: eps_equal m)

  void validate() const {
    constexpr std::string_view w = "metapref::NoisyTeacherOptions::validate()";
    const double inf = std::numeric_limits<double>::infinity();
    if (!std::isfinite(beta)) detail::fail(w, "beta", "a finite value", beta);
    if (!(gamma > 0.0 && gamma <= 1.0)) detail::fail(w, "gamma", "a value in (0, 1]", gamma);
    detail::checkRange(w, "epsMistake", epsMistake, 0.0, 1.0);
    detail::checkRange(w, "epsSkip", epsSkip, 0.0, inf);
    detail::checkRange(w, "epsEqual", epsEqual, 0.0, inf);
  }

  /**
   * B-Pref's named teachers (all other knobs at their defaults): "oracle"; "mistake"
   * (epsMistake 0.1); "noisy" (beta 1); "skip" (epsSkip 0.1); "myopic" (gamma 0.9);
   * "equal" (epsEqual 0.1).  Throws InvalidArgument for other names.
   */
  static NoisyTeacherOptions preset(std::string_view name) {
    NoisyTeacherOptions o;
    if (name == "oracle") return o;
    if (name == "mistake") o.epsMistake = 0.1;
    else if (name == "noisy") o.beta = 1.0;
    else if (name == "skip") o.epsSkip = 0.1;
    else if (name == "myopic") o.gamma = 0.9;
    else if (name == "equal") o.epsEqual = 0.1;
    else {
      std::string got(1, '`');  // appends: GCC 12 misreports "`" + std::string under -O3
      got.append(name);
      got.push_back('`');
      detail::fail("metapref::NoisyTeacherOptions::preset()", "teacher name",
                   "oracle, mistake, noisy, skip, myopic or equal", got);
    }
    return o;
  }
  //! The preset names, in B-Pref's order.
  static std::vector<std::string> presetNames() {
    return {"oracle", "mistake", "noisy", "skip", "myopic", "equal"};
  }
};

//! B-Pref's noisy simulated teacher (see the file comment for the exact rule).
class NoisyTeacher {
 public:
  explicit NoisyTeacher(NoisyTeacherOptions options = {}) : options_(options) {
    options_.validate();
  }

  /**
   * Sets the thresholds from the adaptive margin m for the coming session (see the file
   * comment; with squaredEpsilonDefect the eps factor is squared from the second call on).
   */
  void setMargin(double margin) {
    if (!std::isfinite(margin))
      detail::fail<NonFiniteError>("metapref::NoisyTeacher::setMargin()", "margin",
                                   "a finite value", margin);
    const bool squared = options_.squaredEpsilonDefect && marginCalls_ > 0;
    const double fs = squared ? options_.epsSkip * options_.epsSkip : options_.epsSkip;
    const double fe = squared ? options_.epsEqual * options_.epsEqual : options_.epsEqual;
    skipThreshold_ = options_.epsSkip > 0 ? margin - (1.0 - fs) * std::abs(margin)
                                          : -std::numeric_limits<double>::infinity();
    equalThreshold_ = fe * (options_.equalUsesAbsoluteMargin ? std::abs(margin) : margin);
    ++marginCalls_;
  }
  //! Sets tau_s (-infinity: no skip) and tau_e directly.
  void setThresholds(double skip, double equal) {
    constexpr std::string_view w = "metapref::NoisyTeacher::setThresholds()";
    if (std::isnan(skip) || skip == std::numeric_limits<double>::infinity())
      detail::fail<NonFiniteError>(w, "skip threshold", "finite or -infinity", skip);
    if (!std::isfinite(equal)) detail::fail<NonFiniteError>(w, "equal threshold", "finite", equal);
    skipThreshold_ = skip;
    equalThreshold_ = equal;
  }
  //! tau_s in use.
  double skipThreshold() const { return skipThreshold_; }
  //! tau_e in use.
  double equalThreshold() const { return equalThreshold_; }

  //! Steps 1-7 for one pair.
  Label label(const Segment& first, const Segment& second, Rng& rng) const {
    detail::checkTeacherInputs("metapref::NoisyTeacher::label()", first, second);
    const double s1 = first.rewards.sum(), s2 = second.rewards.sum();
    // 1. skip
    if (std::max(s1, s2) <= skipThreshold_) return Label::Skipped;
    // 2. equal mask
    const bool equal = std::abs(s1 - s2) < equalThreshold_;
    // 3. myopic returns
    const double m1 = myopicReturn(first.rewards), m2 = myopicReturn(second.rewards);
    // 4. rational label
    bool preferSecond = m1 < m2;
    // 5. Boltzmann rationality
    if (options_.beta > 0) preferSecond = uniform01(rng) < detail::logistic(options_.beta * (m2 - m1));
    // 6. mistakes
    if (options_.epsMistake > 0 && uniform01(rng) < options_.epsMistake) preferSecond = !preferSecond;
    // 7. equal overrides
    if (equal) return Label::Equal;
    return preferSecond ? Label::SecondPreferred : Label::FirstPreferred;
  }

  //! Labels every query; never stops.
  FeedbackSession labelSession(std::span<const Comparison> queries, Rng& rng) const {
    FeedbackSession s;
    s.labels.reserve(queries.size());
    for (const Comparison& q : queries) s.labels.push_back(label(q.first, q.second, rng));
    return s;
  }

  //! sum_t gamma^(H-1-t) r_t.
  double myopicReturn(const Eigen::VectorXd& r) const {
    double w = 1.0, sum = 0.0;
    for (Eigen::Index t = r.size() - 1; t >= 0; --t, w *= options_.gamma) sum += w * r(t);
    return sum;
  }

  const NoisyTeacherOptions& options() const { return options_; }

 private:
  NoisyTeacherOptions options_;
  double skipThreshold_ = -std::numeric_limits<double>::infinity();
  double equalThreshold_ = 0.0;
  int marginCalls_ = 0;
};

static_assert(MarginAwareTeacher<NoisyTeacher> && PairTeacher<NoisyTeacher>);

}  // namespace metapref

#endif
