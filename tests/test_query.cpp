// Tests of query selection: candidates come from the replay buffer and never cross an episode end;
// disagreement, entropy and k-center pick the right pairs on constructed cases; the schedule makes
// the first session (and the first N queries) uniform.
#include <catch2/catch.hpp>

#include <set>

#include <metapref/preference.hpp>
#include <metapref/query.hpp>

#include "test_support.hpp"

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

// A stand-in reward model whose P_e(second preferred) for pair b is read from the first
// segment's first observation row, column e: the test decides every probability.
struct ScriptedModel {
  using Scalar = double;
  using Vector = Eigen::VectorXd;
  struct Workspace {};
  Eigen::Index members = 2;
  Eigen::MatrixXd probabilities(const Vector&, const PreferenceBatch<double>& batch, Workspace&) const {
    Eigen::MatrixXd P(batch.pairs(), members);
    for (Eigen::Index b = 0; b < batch.pairs(); ++b)
      for (Eigen::Index e = 0; e < members; ++e) P(b, e) = batch.inputs()(b * batch.segmentLength(), e);
    return P;
  }
};

Segment constantSegment(Eigen::Index k, Eigen::Index d, double v0, double v1 = 0.0) {
  Segment s;
  s.observations = Eigen::MatrixXd::Constant(k, d, v1);
  s.observations(0, 0) = v0;
  if (d > 1) s.observations(0, 1) = v1;
  s.actions = Eigen::MatrixXd::Zero(k, 1);
  return s;
}

Comparison pairWithProbabilities(double p0, double p1) {
  Comparison c;
  c.first = constantSegment(2, 2, p0, p1);
  c.second = constantSegment(2, 2, 0.0, 0.0);
  return c;
}

// A buffer of episodes of varying lengths (some terminated, some truncated).
rl::ReplayBuffer<float> episodicBuffer(Rng& rng) {
  rl::ReplayBuffer<float> b(3, 2, {.capacity = 500});
  int t = 0, len = 0;
  for (int i = 0; i < 700; ++i) {
    Eigen::Vector3d s(t / 1024.0, normal(rng), normal(rng));  // t / 1024 is exact in float
    Eigen::Vector2d a(uniform(rng, -1, 1), uniform(rng, -1, 1));
    ++len;
    const bool term = len == 13 && (t % 2 == 0), trunc = len == 40;
    b.add(s, a, -s.tail(2).norm(), s, term, trunc);
    if (term || trunc) len = 0;
    ++t;
  }
  return b;
}

}  // namespace

TEST_CASE("Samplers: disagreement keeps the pairs whose members disagree most", "[query]") {
  // Members' P:            std     mean entropy
  //  c0 (0.5, 0.5)          0       0.693 (most uncertain)
  //  c1 (0.05, 0.95)        0.45    0.199 (most disagreement)
  //  c2 (0.3, 0.7)          0.2     0.611
  //  c3 (0.99, 0.99)        0       0.056
  std::vector<Comparison> cands{pairWithProbabilities(0.5, 0.5), pairWithProbabilities(0.05, 0.95),
                                pairWithProbabilities(0.3, 0.7), pairWithProbabilities(0.99, 0.99)};
  ScriptedModel model;
  Eigen::VectorXd theta(1);
  query::QueryContext<ScriptedModel> ctx{.model = &model, .parameters = &theta};
  CHECK(query::DisagreementSampler{}.choose(cands, 2, ctx) == std::vector<std::size_t>{1, 2});
  CHECK(query::DisagreementSampler{}.choose(cands, 1, ctx) == std::vector<std::size_t>{1});
  ScriptedModel::Workspace ws;
  const Eigen::VectorXd s =
      query::DisagreementSampler::scores(model.probabilities(theta, PreferenceBatch<double>::fromComparisons(cands, true), ws));
  CHECK(s(1) == Approx(0.45));
  CHECK(s(2) == Approx(0.2));
  CHECK(s(0) == Approx(0.0).margin(1e-15));
  // Without a model the sampler cannot score.
  query::QueryContext<ScriptedModel> empty;
  CHECK_THROWS_WITH(query::DisagreementSampler{}.choose(cands, 2, empty), Contains("context model and parameters"));
  CHECK_THROWS_AS(query::DisagreementSampler{}.choose(cands, 5, ctx), DimensionError);
}

TEST_CASE("Samplers: entropy keeps the most uncertain pairs (mean of the members' entropies)", "[query]") {
  std::vector<Comparison> cands{pairWithProbabilities(0.5, 0.5), pairWithProbabilities(0.05, 0.95),
                                pairWithProbabilities(0.3, 0.7), pairWithProbabilities(0.99, 0.99)};
  ScriptedModel model;
  Eigen::VectorXd theta(1);
  query::QueryContext<ScriptedModel> ctx{.model = &model, .parameters = &theta};
  CHECK(query::EntropySampler{}.choose(cands, 2, ctx) == std::vector<std::size_t>{0, 2});
  CHECK(query::EntropySampler::binaryEntropy(0.5) == Approx(std::log(2.0)));
  CHECK(query::EntropySampler::binaryEntropy(0.0) == 0.0);
  CHECK(query::EntropySampler::binaryEntropy(1.0) == 0.0);
  // Mean of member entropies, not the entropy of the mean: (0.05, 0.95) has mean 0.5 but scores H(0.05).
  Eigen::MatrixXd P(1, 2);
  P << 0.05, 0.95;
  CHECK(query::EntropySampler::scores(P)(0) == Approx(query::EntropySampler::binaryEntropy(0.05)));
}

TEST_CASE("Samplers: k-center greedy picks the farthest from the labelled and the already picked", "[query]") {
  auto pairAt = [](double v) {
    Comparison c;
    c.first = constantSegment(1, 1, v);
    c.second = constantSegment(1, 1, 0.0);
    return c;
  };
  // Features (v, 0); labelled at (0, 0).  Candidates v = 1, 5, 3, 4.9.
  std::vector<Comparison> cands{pairAt(1), pairAt(5), pairAt(3), pairAt(4.9)};
  std::vector<Comparison> labelled{pairAt(0)};
  query::QueryContext<> ctx{.labelled = labelled};
  // First 5 (farthest from 0); then 3 (min distance 2) beats 1 (min 1) and 4.9 (0.1 from 5).
  CHECK(query::KCenterGreedySampler{}.choose(cands, 2, ctx) == std::vector<std::size_t>{1, 2});
  CHECK(query::KCenterGreedySampler{}.choose(cands, 4, ctx) == std::vector<std::size_t>{1, 2, 0, 3});
  // With 5 labelled too, the farthest candidate is 3 (2 away from 5; 4.9 is 0.1 away, 1 is 1 away).
  std::vector<Comparison> labelled2{pairAt(0), pairAt(5)};
  query::QueryContext<> ctx2{.labelled = labelled2};
  CHECK(query::KCenterGreedySampler{}.choose(cands, 1, ctx2) == std::vector<std::size_t>{2});
  // Actions are not features.
  std::vector<Comparison> withActions = cands;
  withActions[0].first.actions(0, 0) = 100.0;
  CHECK(query::KCenterGreedySampler{}.choose(withActions, 1, ctx) == std::vector<std::size_t>{1});
  // Shapes must match the labelled ones.
  Comparison longer;
  longer.first = constantSegment(2, 1, 0.0);
  longer.second = constantSegment(2, 1, 0.0);
  std::vector<Comparison> bad{longer};
  query::QueryContext<> ctx3{.labelled = bad};
  CHECK_THROWS_AS(query::KCenterGreedySampler{}.choose(cands, 1, ctx3), DimensionError);
}

TEST_CASE("Samplers: candidates come from the buffer, never cross an episode end, and carry true rewards", "[query]") {
  Rng rng(5);
  const auto buffer = episodicBuffer(rng);
  const Eigen::Index k = 10;
  using Model = RewardModel<>;
  const Model model(nn::Mlp<float, nn::LeakyReLU, nn::Tanh>({5, 16, 1}), 3);
  const Model::Vector theta = model.initialParameters(rng);
  query::QueryContext<Model> ctx{.model = &model, .parameters = &theta, .session = 1};
  auto checkQueries = [&](const std::vector<Comparison>& qs, std::size_t n) {
    REQUIRE(qs.size() == n);
    for (const auto& c : qs) {
      CHECK(c.label == Label::Skipped);
      for (const Segment* s : {&c.first, &c.second}) {
        REQUIRE(s->length() == k);
        CHECK(buffer.segmentFits(s->start, k));
        REQUIRE(s->hasRewards());
        for (Eigen::Index j = 0; j < k; ++j) {
          CHECK(s->observations(j, 0) == static_cast<double>(s->start + j) / 1024.0);  // obs(0) names the index
          CHECK(s->rewards(j) == Approx(buffer.rewardAt(s->start + j)));
        }
      }
    }
  };
  checkQueries(query::UniformSampler{}.select(buffer, 6, k, ctx, rng), 6);
  checkQueries(query::DisagreementSampler{}.select(buffer, 6, k, ctx, rng), 6);
  checkQueries(query::EntropySampler{}.select(buffer, 6, k, ctx, rng), 6);
  checkQueries(query::KCenterGreedySampler{}.select(buffer, 6, k, ctx, rng), 6);

  // With the real model, disagreement returns exactly the 6 candidates of largest std over members.
  Rng r1(9), r2(9);
  const auto chosen = query::DisagreementSampler{}.select(buffer, 6, k, ctx, r1);
  const auto pool = query::drawPairs(buffer, 60, k, r2);
  const Eigen::MatrixXd P = model.probabilities(theta, PreferenceBatch<float>::fromComparisons(pool, true)).cast<double>();
  const Eigen::VectorXd score = query::DisagreementSampler::scores(P);
  std::vector<double> sorted(score.data(), score.data() + score.size());
  std::sort(sorted.rbegin(), sorted.rend());
  REQUIRE(sorted.front() > sorted.back() + 1e-6);  // the scores really differ
  for (std::size_t i = 0; i < chosen.size(); ++i) {
    std::size_t found = pool.size();
    for (std::size_t j = 0; j < pool.size(); ++j)
      if (pool[j].first.start == chosen[i].first.start && pool[j].second.start == chosen[i].second.start) found = j;
    REQUIRE(found < pool.size());
    CHECK(score(static_cast<Eigen::Index>(found)) == sorted[i]);
  }
}

TEST_CASE("QuerySchedule: the first session and the first N queries are uniform", "[query]") {
  Rng rng(6);
  const auto buffer = episodicBuffer(rng);
  using Model = RewardModel<>;
  const Model model(nn::Mlp<float, nn::LeakyReLU, nn::Tanh>({5, 16, 1}), 3);
  const Model::Vector theta = model.initialParameters(rng);
  const query::QuerySchedule<query::DisagreementSampler> schedule(query::DisagreementSampler{}, {.uniformQueries = 12});

  auto same = [](const std::vector<Comparison>& a, const std::vector<Comparison>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i)
      if (a[i].first.start != b[i].first.start || a[i].second.start != b[i].second.start) return false;
    return true;
  };
  // Session 0: uniform even with no model at all, and regardless of queries asked.
  query::QueryContext<Model> first{.queriesAsked = 100, .session = 0};
  CHECK(schedule.samplerFor(first) == "uniform");
  Rng a(1), b(1);
  CHECK(same(schedule.select(buffer, 6, 10, first, a), query::UniformSampler{}.select(buffer, 6, 10, first, b)));
  // Later sessions: uniform while fewer than 12 queries were asked, then disagreement.
  query::QueryContext<Model> early{.model = &model, .parameters = &theta, .queriesAsked = 6, .session = 1};
  CHECK(schedule.uniformFor(early));
  Rng c(2), d(2);
  CHECK(same(schedule.select(buffer, 6, 10, early, c), query::UniformSampler{}.select(buffer, 6, 10, early, d)));
  query::QueryContext<Model> later{.model = &model, .parameters = &theta, .queriesAsked = 12, .session = 2};
  CHECK(schedule.samplerFor(later) == "disagreement");
  Rng e(3), f(3);
  CHECK(same(schedule.select(buffer, 6, 10, later, e), query::DisagreementSampler{}.select(buffer, 6, 10, later, f)));
  Rng g(3), h(3);
  CHECK_FALSE(same(schedule.select(buffer, 6, 10, later, g), query::UniformSampler{}.select(buffer, 6, 10, later, h)));
  // Without N, only session 0 is uniform.
  const query::QuerySchedule<query::DisagreementSampler> plain;
  query::QueryContext<Model> second{.model = &model, .parameters = &theta, .queriesAsked = 0, .session = 1};
  CHECK_FALSE(plain.uniformFor(second));
  CHECK_THROWS_AS((query::QuerySchedule<query::UniformSampler>({}, {.uniformQueries = -1})), InvalidArgument);
}
