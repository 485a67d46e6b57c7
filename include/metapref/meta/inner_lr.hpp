/**
 * @file meta/inner_lr.hpp
 * @brief Inner learning-rate policies of the meta-learners: fixed, per tensor (the authors'),
 *        per parameter (Meta-SGD) and per tensor and inner step.  MIT License.
 *
 * An inner step updates the ensemble's flat parameters with element-wise rates
 * \f[ \theta_{k+1} = \theta_k - a_k \odot g_k,\qquad g_k = \nabla L_{\text{support}}(\theta_k). \f]
 * A policy says how many rate scalars there are and which scalar covers which parameters: it
 * enumerates segments (first parameter, length, rate index) of theta for step k.  The learned
 * policies keep raw parameters rho; the effective rates are a = rho (unconstrained, the authors'
 * choice: a rate may become negative) or, with `positive`, a = exp(rho) (a log
 * parameterisation; the meta-gradient is chained as dL/drho = a dL/da).
 *
 * | policy              | rates           | covers                                            |
 * |---------------------|-----------------|---------------------------------------------------|
 * | FixedLr             | 1 (not learned) | every parameter, every step                       |
 * | PerTensorLr         | 2L              | tensor t of every member (shared by the ensemble) |
 * | PerParameterLr      | E P             | one entry of theta each (Meta-SGD)                |
 * | PerTensorPerStepLr  | 2L K            | tensor t of every member at inner step k          |
 *
 * In the per-parameter policy a rate belongs to one entry of the ensemble's theta, i.e. one
 * element of the authors' stacked (E, in, out) tensors.
 *
 * @code
 * @article{li2017metasgd, title={Meta-SGD: Learning to Learn Quickly for Few-Shot Learning},
 *   author={Li, Zhenguo and Zhou, Fengwei and Chen, Fei and Li, Hang}, journal={arXiv:1707.09835}, year={2017}}
 * @endcode
 */
#ifndef METAPREF_META_INNER_LR_HPP
#define METAPREF_META_INNER_LR_HPP

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/meta/types.hpp"

namespace metapref {

//! Options of the learned-rate policies.
struct LearnedLrOptions {
  double initial = 1e-3;  //!< every rate's starting value a (the authors use 1e-3)
  bool positive = false;  //!< a = exp(rho) instead of a = rho
  void validate() const {
    constexpr std::string_view where = "metapref::LearnedLrOptions::validate()";
    if (!std::isfinite(initial)) detail::fail(where, "initial", "a finite value", initial);
    if (positive && !(initial > 0.0)) detail::fail(where, "initial (with positive rates)", "a value > 0", initial);
  }
};

namespace detail {
//! What the learned policies share: options and the rho -> a transform.
class LearnedLrBase {
 public:
  static constexpr bool learned = true;
  explicit LearnedLrBase(LearnedLrOptions o) : options_(o) { options_.validate(); }
  const LearnedLrOptions& options() const { return options_; }  //!< the options
  bool positive() const { return options_.positive; }           //!< whether a = exp(rho)
  //! The raw parameter of a rate a.
  double rawFromRate(double a) const { return options_.positive ? std::log(a) : a; }
  //! The rate of a raw parameter rho.
  double rateFromRaw(double rho) const { return options_.positive ? std::exp(rho) : rho; }
  //! da/drho at rho (with a = rateFromRaw(rho)).
  double rateDerivative(double, double a) const { return options_.positive ? a : 1.0; }

 private:
  LearnedLrOptions options_;
};
}  // namespace detail

/**
 * One fixed rate for every parameter and step (not learned: its meta-gradient is zero).
 * \f[ a_k = \alpha \f]
 */
class FixedLr {
 public:
  static constexpr bool learned = false;
  struct Options {
    double learningRate = 1e-3;  //!< alpha
    void validate() const {
      if (!std::isfinite(learningRate))
        detail::fail("metapref::FixedLr::Options::validate()", "learningRate", "a finite value", learningRate);
    }
  };
  FixedLr() : FixedLr(Options{}) {}
  explicit FixedLr(Options o) : options_(o) { options_.validate(); }
  const Options& options() const { return options_; }  //!< the options
  std::string name() const { return "fixed"; }         //!< name stored in checkpoints
  bool positive() const { return false; }              //!< fixed rates are used as given
  double rawFromRate(double a) const { return a; }
  double rateFromRaw(double rho) const { return rho; }
  double rateDerivative(double, double) const { return 1.0; }
  Eigen::Index numRates(const RateLayout&) const { return 1; }  //!< one stored scalar
  double initialRate() const { return options_.learningRate; }  //!< alpha
  //! f(first, length, rateIndex, elementwise) over the segments of theta for step k.
  template <class F>
  void forEachSegment(const RateLayout& layout, int, F&& f) const {
    f(Eigen::Index{0}, layout.numParams(), Eigen::Index{0}, false);
  }

 private:
  Options options_;
};

/**
 * One learned rate per parameter tensor of the member network, shared by all members and
 * steps (the authors' choice: 8 scalars for a 4-layer network).
 * \f[ (a_k)_i = \alpha_{t(i)} \f]
 */
class PerTensorLr : public detail::LearnedLrBase {
 public:
  using Options = LearnedLrOptions;
  PerTensorLr() : PerTensorLr(Options{}) {}
  explicit PerTensorLr(Options o) : LearnedLrBase(o) {}
  std::string name() const { return "per_tensor"; }
  Eigen::Index numRates(const RateLayout& l) const { return l.tensors(); }
  double initialRate() const { return options().initial; }
  template <class F>
  void forEachSegment(const RateLayout& l, int, F&& f) const {
    for (Eigen::Index e = 0; e < l.members; ++e)
      for (Eigen::Index t = 0; t < l.tensors(); ++t)
        f(e * l.memberParams + l.tensorOffset[static_cast<std::size_t>(t)], l.tensorSize[static_cast<std::size_t>(t)],
          t, false);
  }
};

/**
 * One learned rate per entry of theta (Meta-SGD), shared by all steps.
 * \f[ (a_k)_i = \alpha_i \f]
 */
class PerParameterLr : public detail::LearnedLrBase {
 public:
  using Options = LearnedLrOptions;
  PerParameterLr() : PerParameterLr(Options{}) {}
  explicit PerParameterLr(Options o) : LearnedLrBase(o) {}
  std::string name() const { return "per_parameter"; }
  Eigen::Index numRates(const RateLayout& l) const { return l.numParams(); }
  double initialRate() const { return options().initial; }
  template <class F>
  void forEachSegment(const RateLayout& l, int, F&& f) const {
    f(Eigen::Index{0}, l.numParams(), Eigen::Index{0}, true);
  }
};

/**
 * One learned rate per parameter tensor and inner step (shared by the members).
 * \f[ (a_k)_i = \alpha_{k, t(i)} \f]
 * Steps past K (online adaptation runs many) use the last step's rates.
 */
class PerTensorPerStepLr : public detail::LearnedLrBase {
 public:
  using Options = LearnedLrOptions;
  PerTensorPerStepLr() : PerTensorPerStepLr(Options{}) {}
  explicit PerTensorPerStepLr(Options o) : LearnedLrBase(o) {}
  std::string name() const { return "per_tensor_per_step"; }
  Eigen::Index numRates(const RateLayout& l) const { return l.tensors() * l.innerSteps; }
  double initialRate() const { return options().initial; }
  template <class F>
  void forEachSegment(const RateLayout& l, int step, F&& f) const {
    const Eigen::Index k = std::min(step, l.innerSteps - 1);
    for (Eigen::Index e = 0; e < l.members; ++e)
      for (Eigen::Index t = 0; t < l.tensors(); ++t)
        f(e * l.memberParams + l.tensorOffset[static_cast<std::size_t>(t)], l.tensorSize[static_cast<std::size_t>(t)],
          k * l.tensors() + t, false);
  }
};

}  // namespace metapref

#endif
