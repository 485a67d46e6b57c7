/**
 * @file query/sampler.hpp
 * @brief Query selection: which pairs of replay segments to show a teacher.  MIT License.
 *
 * Every sampler draws `count x candidateMultiplier()` candidate pairs of k-step segments from the
 * agent's replay buffer (each segment uniform over the windows that fit inside one episode, the
 * two segments of a pair independent), then chooses `count` of them:
 *  - UniformSampler: the first `count` candidates (multiplier 1): uniform pairs.
 *  - DisagreementSampler: the candidates with the largest population standard deviation over
 *    the ensemble members of P_e(second preferred) (the authors' and B-Pref's disagreement).
 *  - EntropySampler: the candidates with the largest mean over members of the binary entropy
 *    \f[ \bar H = \frac1E \sum_e -p_e \log p_e - (1 - p_e)\log(1 - p_e) \f]
 *    (B-Pref's way: the mean of the members' entropies, not the entropy of the mean).
 *  - KCenterGreedySampler: greedy farthest-point selection on the flattened observations of both
 *    segments (actions left out, as in B-Pref): each pick maximises the distance to the nearest
 *    of the already-labelled comparisons and the ones already picked.
 * The chosen pairs come back as Comparison objects labelled Skipped (not yet labelled), with the
 * true rewards on their segments for simulated teachers and `start` = the global index of each
 * segment's first transition.  A sampler is a policy checked by the QuerySampler concept; the
 * QuerySchedule wraps one to make the first session (and optionally the first N queries) uniform.
 *
 * @code
 * @inproceedings{lee2021bpref, title={B-Pref: Benchmarking Preference-Based Reinforcement
 *   Learning}, author={Lee, Kimin and Smith, Laura and Dragan, Anca and Abbeel, Pieter},
 *   booktitle={NeurIPS Datasets and Benchmarks}, year={2021}}
 * @inproceedings{sener2018active, title={Active Learning for Convolutional Neural Networks: A
 *   Core-Set Approach}, author={Sener, Ozan and Savarese, Silvio}, booktitle={ICLR}, year={2018}}
 * @endcode
 */
#ifndef METAPREF_QUERY_SAMPLER_HPP
#define METAPREF_QUERY_SAMPLER_HPP

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <limits>
#include <numeric>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/preference/batch.hpp"
#include "metapref/preference/comparison.hpp"
#include "metapref/preference/reward_model.hpp"
#include "metapref/rl/replay_buffer.hpp"

namespace metapref::query {

/**
 * What a sampler may look at besides the buffer.
 * @tparam Model the reward model type (anything with probabilities(theta, batch, ws) -> B x E).
 */
template <class Model = RewardModel<>>
struct QueryContext {
  const Model* model = nullptr;                          //!< reward model (disagreement, entropy)
  const typename Model::Vector* parameters = nullptr;    //!< its parameters
  std::span<const Comparison> labelled = {};             //!< comparisons labelled so far (k-center)
  std::int64_t queriesAsked = 0;  //!< queries asked before this session, skipped ones included
  std::int64_t session = 0;       //!< index of this session, 0 for the first
};

/**
 * A query-selection policy: how many candidates per query it wants, and which of them it keeps.
 * choose() returns `count` distinct candidate indices, best first.
 */
template <class Q, class Model>
concept QuerySampler = requires(const Q& q, std::span<const Comparison> candidates, Eigen::Index count,
                                const QueryContext<Model>& ctx) {
  { q.candidateMultiplier() } -> std::convertible_to<Eigen::Index>;
  { q.choose(candidates, count, ctx) } -> std::same_as<std::vector<std::size_t>>;
  { q.name() } -> std::convertible_to<std::string>;
};

/**
 * n unlabelled pairs of k-step segments drawn from the buffer (each segment uniform over the
 * windows of one episode, the two of a pair independent).
 */
template <class S>
std::vector<Comparison> drawPairs(const rl::ReplayBuffer<S>& buffer, Eigen::Index n, Eigen::Index k, Rng& rng) {
  metapref::detail::checkPositive("metapref::query::drawPairs()", "number of pairs", n);
  std::vector<Comparison> out(static_cast<std::size_t>(n));
  for (auto& c : out) {
    c.first = buffer.randomSegment(k, rng);
    c.second = buffer.randomSegment(k, rng);
    c.label = Label::Skipped;
  }
  return out;
}

namespace detail {

//! Indices of the `count` largest scores, largest first (ties: lower index first).
inline std::vector<std::size_t> topScores(const Eigen::VectorXd& score, Eigen::Index count) {
  std::vector<std::size_t> idx(static_cast<std::size_t>(score.size()));
  std::iota(idx.begin(), idx.end(), std::size_t{0});
  std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) {
    return score(static_cast<Eigen::Index>(a)) > score(static_cast<Eigen::Index>(b));
  });
  idx.resize(static_cast<std::size_t>(std::min<Eigen::Index>(count, score.size())));
  return idx;
}

//! Checks `count` against the number of candidates.
inline void checkCount(std::string_view where, std::size_t candidates, Eigen::Index count) {
  metapref::detail::checkPositive(where, "count", count);
  if (static_cast<std::size_t>(count) > candidates)
    metapref::detail::fail<DimensionError>(where, "count", "<= candidates (" + std::to_string(candidates) + ")", count);
}

//! P_e(second preferred) for every candidate and member: B x E (double).
template <class Model>
Eigen::MatrixXd memberProbabilities(std::span<const Comparison> candidates, const QueryContext<Model>& ctx,
                                    std::string_view where) {
  if (ctx.model == nullptr || ctx.parameters == nullptr)
    metapref::detail::fail(where, "context model and parameters", "both set", "a null pointer");
  const auto batch = PreferenceBatch<typename Model::Scalar>::fromComparisons(candidates, true);
  typename Model::Workspace ws;
  return ctx.model->probabilities(*ctx.parameters, batch, ws).template cast<double>();
}

//! The flattened observations of both segments of a comparison (first, then second; step-major).
inline Eigen::VectorXd stateFeatures(const Comparison& c) {
  const Eigen::Index k1 = c.first.length(), k2 = c.second.length(), d = c.first.observations.cols();
  Eigen::VectorXd f((k1 + k2) * d);
  for (Eigen::Index t = 0; t < k1; ++t) f.segment(t * d, d) = c.first.observations.row(t).transpose();
  for (Eigen::Index t = 0; t < k2; ++t) f.segment((k1 + t) * d, d) = c.second.observations.row(t).transpose();
  return f;
}

}  // namespace detail

//! Draws `count x sampler.candidateMultiplier()` candidates and returns the chosen ones, best first.
template <class Sampler, class S, class Model>
std::vector<Comparison> selectWith(const Sampler& sampler, const rl::ReplayBuffer<S>& buffer, Eigen::Index count,
                                   Eigen::Index segmentLength, const QueryContext<Model>& ctx, Rng& rng) {
  static_assert(QuerySampler<Sampler, Model>,
                "metapref::query: Sampler must model metapref::query::QuerySampler: candidateMultiplier(), "
                "choose(candidates, count, ctx) and name() (see query/sampler.hpp)");
  metapref::detail::checkPositive("metapref::query::select()", "count", count);
  std::vector<Comparison> candidates = drawPairs(buffer, count * sampler.candidateMultiplier(), segmentLength, rng);
  const std::vector<std::size_t> chosen = sampler.choose(candidates, count, ctx);
  std::vector<Comparison> out;
  out.reserve(chosen.size());
  for (std::size_t i : chosen) out.push_back(std::move(candidates[i]));
  return out;
}

//! Uniform pairs.
struct UniformSampler {
  std::string name() const { return "uniform"; }
  Eigen::Index candidateMultiplier() const { return 1; }
  template <class Model>
  std::vector<std::size_t> choose(std::span<const Comparison> candidates, Eigen::Index count,
                                  const QueryContext<Model>&) const {
    detail::checkCount("metapref::query::UniformSampler::choose()", candidates.size(), count);
    std::vector<std::size_t> idx(static_cast<std::size_t>(count));
    std::iota(idx.begin(), idx.end(), std::size_t{0});
    return idx;
  }
  template <class S, class Model = RewardModel<>>
  std::vector<Comparison> select(const rl::ReplayBuffer<S>& buffer, Eigen::Index count, Eigen::Index segmentLength,
                                 const QueryContext<Model>& ctx, Rng& rng) const {
    return selectWith(*this, buffer, count, segmentLength, ctx, rng);
  }
};

//! Options shared by the samplers that score a candidate pool.
struct PoolOptions {
  Eigen::Index multiplier = 10;  //!< candidates per query, >= 1 (the authors' 10)
  void validate(std::string_view where) const {
    if (multiplier < 1) metapref::detail::fail(where, "multiplier", ">= 1", multiplier);
  }
};

/**
 * A sampler that scores every candidate pair by a rule on the B x E matrix of the members'
 * probabilities P_e(second preferred) and keeps the `count` highest scores.  The rule provides
 * kName (the sampler's name), kClass (its class name, for messages) and a static
 * scores(P) -> B scores; its other static members are reachable through the sampler.
 */
template <class Rule>
class ScoringSampler : public Rule {
 public:
  ScoringSampler() = default;
  explicit ScoringSampler(PoolOptions o) : options_(o) {
    options_.validate(std::string("metapref::query::") + std::string(Rule::kClass));
  }
  std::string name() const { return std::string(Rule::kName); }
  Eigen::Index candidateMultiplier() const { return options_.multiplier; }
  template <class Model>
  std::vector<std::size_t> choose(std::span<const Comparison> candidates, Eigen::Index count,
                                  const QueryContext<Model>& ctx) const {
    const std::string where = std::string("metapref::query::") + std::string(Rule::kClass) + "::choose()";
    detail::checkCount(where, candidates.size(), count);
    return detail::topScores(Rule::scores(detail::memberProbabilities(candidates, ctx, where)), count);
  }
  template <class S, class Model>
  std::vector<Comparison> select(const rl::ReplayBuffer<S>& buffer, Eigen::Index count, Eigen::Index segmentLength,
                                 const QueryContext<Model>& ctx, Rng& rng) const {
    return selectWith(*this, buffer, count, segmentLength, ctx, rng);
  }

 private:
  PoolOptions options_;
};

//! Largest ensemble disagreement: std_e P_e (population standard deviation).
struct DisagreementRule {
  static constexpr std::string_view kName = "disagreement", kClass = "DisagreementSampler";
  //! The score of each row of a B x E probability matrix.
  static Eigen::VectorXd scores(const Eigen::MatrixXd& P) {
    const Eigen::VectorXd mu = P.rowwise().mean();
    return ((P.colwise() - mu).array().square().rowwise().sum() / static_cast<double>(P.cols())).sqrt().matrix();
  }
};
using DisagreementSampler = ScoringSampler<DisagreementRule>;

//! Largest mean member entropy of P_e (B-Pref's entropy sampler).
struct EntropyRule {
  static constexpr std::string_view kName = "entropy", kClass = "EntropySampler";
  //! Binary entropy in nats, 0 at p = 0 and p = 1.
  static double binaryEntropy(double p) {
    double h = 0.0;
    if (p > 0.0) h -= p * std::log(p);
    if (p < 1.0) h -= (1.0 - p) * std::log1p(-p);
    return h;
  }
  //! (1/E) sum_e H(P_e) per row.
  static Eigen::VectorXd scores(const Eigen::MatrixXd& P) {
    Eigen::VectorXd s(P.rows());
    for (Eigen::Index b = 0; b < P.rows(); ++b) {
      double h = 0.0;
      for (Eigen::Index e = 0; e < P.cols(); ++e) h += binaryEntropy(P(b, e));
      s(b) = h / static_cast<double>(P.cols());
    }
    return s;
  }
};
using EntropySampler = ScoringSampler<EntropyRule>;

/**
 * Greedy k-center on segment states.  With nothing labelled and nothing picked yet, the first
 * pick is candidate 0 (itself a uniform draw).
 */
class KCenterGreedySampler {
 public:
  KCenterGreedySampler() = default;
  explicit KCenterGreedySampler(PoolOptions o) : options_(o) { options_.validate("metapref::query::KCenterGreedySampler"); }
  std::string name() const { return "kcenter"; }
  Eigen::Index candidateMultiplier() const { return options_.multiplier; }
  template <class Model>
  std::vector<std::size_t> choose(std::span<const Comparison> candidates, Eigen::Index count,
                                  const QueryContext<Model>& ctx) const {
    constexpr std::string_view where = "metapref::query::KCenterGreedySampler::choose()";
    detail::checkCount(where, candidates.size(), count);
    const std::size_t n = candidates.size();
    std::vector<Eigen::VectorXd> f(n);
    for (std::size_t i = 0; i < n; ++i) f[i] = detail::stateFeatures(candidates[i]);
    Eigen::VectorXd nearest = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(n), std::numeric_limits<double>::infinity());
    for (const Comparison& c : ctx.labelled) {
      const Eigen::VectorXd g = detail::stateFeatures(c);
      metapref::detail::checkSize(where, "state features of a labelled comparison (segment length x observation width)",
                                  f[0].size(), g.size());
      for (std::size_t i = 0; i < n; ++i)
        nearest(static_cast<Eigen::Index>(i)) = std::min(nearest(static_cast<Eigen::Index>(i)), (f[i] - g).norm());
    }
    std::vector<std::size_t> picked;
    std::vector<char> taken(n, 0);
    for (Eigen::Index p = 0; p < count; ++p) {
      std::size_t best = n;
      for (std::size_t i = 0; i < n; ++i)
        if (!taken[i] && (best == n || nearest(static_cast<Eigen::Index>(i)) > nearest(static_cast<Eigen::Index>(best))))
          best = i;
      picked.push_back(best);
      taken[best] = 1;
      for (std::size_t i = 0; i < n; ++i)
        nearest(static_cast<Eigen::Index>(i)) = std::min(nearest(static_cast<Eigen::Index>(i)), (f[i] - f[best]).norm());
    }
    return picked;
  }
  template <class S, class Model>
  std::vector<Comparison> select(const rl::ReplayBuffer<S>& buffer, Eigen::Index count, Eigen::Index segmentLength,
                                 const QueryContext<Model>& ctx, Rng& rng) const {
    return selectWith(*this, buffer, count, segmentLength, ctx, rng);
  }

 private:
  PoolOptions options_;
};

/**
 * The query schedule: the first session is always uniform, and so is every session that starts
 * while fewer than `uniformQueries` queries have been asked (the paper's human runs); the others
 * use the wrapped sampler.  The decision is per session.
 */
template <class Sampler>
class QuerySchedule {
 public:
  struct Options {
    std::int64_t uniformQueries = 0;  //!< N >= 0
    void validate() const {
      if (uniformQueries < 0)
        metapref::detail::fail("metapref::query::QuerySchedule::Options::validate()", "uniformQueries", ">= 0", uniformQueries);
    }
  };
  explicit QuerySchedule(Sampler sampler = {}) : QuerySchedule(std::move(sampler), Options{}) {}
  QuerySchedule(Sampler sampler, Options options) : sampler_(std::move(sampler)), options_(options) {
    options_.validate();
  }
  const Sampler& sampler() const { return sampler_; }
  const Options& options() const { return options_; }
  //! Whether a session with this context is drawn uniformly.
  template <class Model>
  bool uniformFor(const QueryContext<Model>& ctx) const {
    return ctx.session == 0 || ctx.queriesAsked < options_.uniformQueries;
  }
  //! The sampler's name for a session ("uniform" or the wrapped one's).
  template <class Model>
  std::string samplerFor(const QueryContext<Model>& ctx) const {
    return uniformFor(ctx) ? UniformSampler{}.name() : sampler_.name();
  }
  //! The session's queries (see the class comment).
  template <class S, class Model>
  std::vector<Comparison> select(const rl::ReplayBuffer<S>& buffer, Eigen::Index count, Eigen::Index segmentLength,
                                 const QueryContext<Model>& ctx, Rng& rng) const {
    if (uniformFor(ctx)) return selectWith(UniformSampler{}, buffer, count, segmentLength, ctx, rng);
    return selectWith(sampler_, buffer, count, segmentLength, ctx, rng);
  }

 private:
  Sampler sampler_;
  Options options_;
};

}  // namespace metapref::query

#endif
