/**
 * @file meta/concepts.hpp
 * @brief Concepts of the meta-learning module: inner learning-rate policies, meta-learners and
 *        online reward updaters.  MIT License.
 *
 * Minimal conforming classes (see meta/inner_lr.hpp, meta/maml.hpp and meta/adapter.hpp for
 * the real ones):
 * @code
 * struct HalfLr {                       // an InnerLrPolicy: one fixed rate 0.5
 *   static constexpr bool learned = false;
 *   std::string name() const { return "half"; }
 *   bool positive() const { return false; }
 *   Eigen::Index numRates(const RateLayout&) const { return 1; }
 *   double initialRate() const { return 0.5; }
 *   double rawFromRate(double a) const { return a; }
 *   double rateFromRaw(double r) const { return r; }
 *   double rateDerivative(double, double) const { return 1.0; }
 *   template <class F> void forEachSegment(const RateLayout& l, int, F&& f) const { f(0, l.numParams(), 0, false); }
 * };
 * struct MyLearner {                    // a MetaLearner for Model
 *   using InnerLr = HalfLr;
 *   std::string name() const;  int innerSteps() const;  const InnerLr& innerLr() const;
 *   template <class Model> double metaGradient(const Model&, const Vector& theta, const Vector& rates,
 *       std::span<const TaskBatch<S>>, Eigen::Ref<Vector> gradTheta, Eigen::Ref<Vector> gradRates,
 *       MetaWorkspace<Model>&, int threads) const;
 * };
 * struct MyUpdater {                    // a RewardUpdater
 *   using Model = ...;
 *   UpdateReport update(std::span<const Comparison> labels, Rng& rng);
 *   const Model::Vector& parameters() const;
 * };
 * @endcode
 */
#ifndef METAPREF_META_CONCEPTS_HPP
#define METAPREF_META_CONCEPTS_HPP

#include <concepts>
#include <span>
#include <string>

#include <Eigen/Core>

#include "metapref/core/random.hpp"
#include "metapref/meta/types.hpp"
#include "metapref/preference/comparison.hpp"

namespace metapref {

namespace detail {
//! A segment visitor used to check forEachSegment().
struct SegmentProbe {
  void operator()(Eigen::Index, Eigen::Index, Eigen::Index, bool) const {}
};
}  // namespace detail

/**
 * An inner learning-rate policy: how many rate scalars there are, which parameters each covers
 * at step k (forEachSegment), their start value, and the raw -> rate transform.
 */
template <class P>
concept InnerLrPolicy = requires(const P& p, const RateLayout& layout, int step, double x) {
  { P::learned } -> std::convertible_to<bool>;
  { p.name() } -> std::convertible_to<std::string>;
  { p.positive() } -> std::convertible_to<bool>;
  { p.numRates(layout) } -> std::convertible_to<Eigen::Index>;
  { p.initialRate() } -> std::convertible_to<double>;
  { p.rawFromRate(x) } -> std::convertible_to<double>;
  { p.rateFromRaw(x) } -> std::convertible_to<double>;
  { p.rateDerivative(x, x) } -> std::convertible_to<double>;
  p.forEachSegment(layout, step, detail::SegmentProbe{});
};

/**
 * A meta-learner for a reward model: computes the mean outer loss of a meta-batch and its
 * gradient with respect to the initial parameters and the raw inner rates.
 */
template <class L, class Model>
concept MetaLearner = requires(const L& l, const Model& model, const typename Model::Vector& v,
                               std::span<const TaskBatch<typename Model::Scalar>> tasks,
                               Eigen::Ref<typename Model::Vector> g, MetaWorkspace<Model>& ws, int threads) {
  typename L::InnerLr;
  requires InnerLrPolicy<typename L::InnerLr>;
  { l.name() } -> std::convertible_to<std::string>;
  { l.innerSteps() } -> std::convertible_to<int>;
  { l.innerLr() } -> std::convertible_to<const typename L::InnerLr&>;
  { l.metaGradient(model, v, v, tasks, g, g, ws, threads) } -> std::convertible_to<double>;
};

/**
 * An online reward updater (what the RL trainer calls after each feedback session): trains on
 * all labels gathered so far and reports what it did.
 */
template <class U>
concept RewardUpdater = requires(U& u, const U& cu, std::span<const Comparison> labels, Rng& rng) {
  typename U::Model;
  { u.update(labels, rng) } -> std::same_as<UpdateReport>;
  { cu.parameters() } -> std::convertible_to<const typename U::Model::Vector&>;
  { cu.model() } -> std::convertible_to<const typename U::Model&>;
};

}  // namespace metapref

#endif
