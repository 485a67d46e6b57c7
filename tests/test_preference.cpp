// Tests of preference data, the Bradley-Terry likelihood and the reward model: hand-computed
// losses, label conventions, skip/equal handling, accuracy, gradients and Hessian-vector
// products of the ensemble loss against central differences, determinism and error paths.
#include <catch2/catch.hpp>

#include <metapref/preference.hpp>

#include "test_support.hpp"

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

Segment randomSegment(Eigen::Index k, Eigen::Index ds, Eigen::Index da, Rng& rng) {
  Segment s;
  s.observations = test::randomMatrix(k, ds, rng);
  s.actions = test::randomMatrix(k, da, rng);
  return s;
}

std::vector<Comparison> randomComparisons(int n, Eigen::Index k, Eigen::Index ds, Eigen::Index da, Rng& rng,
                                          bool allKinds = true) {
  std::vector<Comparison> out;
  for (int i = 0; i < n; ++i) {
    Label y = (i % 2) ? Label::SecondPreferred : Label::FirstPreferred;
    if (allKinds && i % 5 == 3) y = Label::Equal;
    if (allKinds && i % 7 == 6) y = Label::Skipped;
    out.push_back({randomSegment(k, ds, da, rng), randomSegment(k, ds, da, rng), y});
  }
  return out;
}

// A batch of 2 pairs with k = 2 and 1 input column; with an identity network r = x.
PreferenceBatch<double> tinyBatch(std::vector<Label> labels, const std::vector<double>& x) {
  Eigen::MatrixXd X = Eigen::Map<const Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
  return PreferenceBatch<double>(X, std::move(labels), 2);
}

double softplus(double z) { return std::log1p(std::exp(z)); }

}  // namespace

TEST_CASE("PreferenceBatch: layout puts first segments before second segments", "[preference]") {
  Rng rng(1);
  auto cs = randomComparisons(3, 4, 2, 1, rng, false);
  const auto batch = PreferenceBatch<float>::fromComparisons(cs);
  REQUIRE(batch.pairs() == 3);
  REQUIRE(batch.rows() == 24);
  CHECK(batch.segmentLength() == 4);
  CHECK(batch.inputDim() == 3);
  CHECK(batch.inputs()(4 + 2, 0) == Approx(cs[1].first.observations(2, 0)));
  CHECK(batch.inputs()(12 + 8 + 3, 2) == Approx(cs[2].second.actions(3, 0)));
  CHECK(batch.label(1) == Label::SecondPreferred);
}

TEST_CASE("PreferenceBatch: skipped comparisons are left out unless kept, and then weightless", "[preference]") {
  Rng rng(2);
  auto cs = randomComparisons(14, 3, 2, 2, rng);
  const auto dropped = PreferenceBatch<double>::fromComparisons(cs);
  const auto kept = PreferenceBatch<double>::fromComparisons(cs, true);
  CHECK(kept.pairs() == 14);
  CHECK(dropped.pairs() == 12);  // i = 6 and 13 are skipped
  CHECK(kept.labelledCount() == 12);
  using Net = nn::Mlp<double, nn::Tanh, nn::Tanh>;
  RewardModel<Net> model(Net({4, 6, 1}), 2);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  CHECK(model.loss(theta, kept) == Approx(model.loss(theta, dropped)).epsilon(1e-12));
  Eigen::VectorXd g1(model.numParams()), g2(model.numParams());
  model.lossAndGradient(theta, kept, g1);
  model.lossAndGradient(theta, dropped, g2);
  CHECK(test::relativeError(g1, g2) < 1e-12);
}

TEST_CASE("BradleyTerry: hand-computed loss, label conventions, equal and skip", "[preference]") {
  // Pair 0: R1 = 1 + 2 = 3, R2 = 0.5 + 0.5 = 1 -> z = -2.  Pair 1: R1 = 0, R2 = 1 -> z = 1.
  const std::vector<double> x = {1, 2, 0, 0, 0.5, 0.5, 0.25, 0.75};
  BradleyTerry bt;
  LikelihoodWorkspace w;
  std::vector<double> dr(8);
  SECTION("first preferred on pair 0, second on pair 1") {
    auto b = tinyBatch({Label::FirstPreferred, Label::SecondPreferred}, x);
    const double loss = bt.evaluate(b, x.data(), dr.data(), w);
    // -log(1 - s(-2)) = softplus(-2); -log s(1) = softplus(-1).
    CHECK(loss == Approx((softplus(-2) + softplus(-1)) / 2));
    CHECK(w.logit(0) == Approx(-2));
    CHECK(w.logit(1) == Approx(1));
    // dL/dr: first segment rows -(s(z)-y)/n, second +(s(z)-y)/n.
    const double g0 = (BradleyTerry::sigmoid(-2) - 0) / 2, g1 = (BradleyTerry::sigmoid(1) - 1) / 2;
    CHECK(dr[0] == Approx(-g0));
    CHECK(dr[1] == Approx(-g0));
    CHECK(dr[4] == Approx(g0));
    CHECK(dr[3] == Approx(-g1));
    CHECK(dr[7] == Approx(g1));
  }
  SECTION("P(second) is sigmoid(R2 - R1) and P(a>b) + P(b>a) == 1") {
    for (double z : {-3.0, -0.1, 0.0, 0.7, 20.0}) {
      CHECK(bt.probabilitySecond(z) == Approx(1 / (1 + std::exp(-z))));
      CHECK(bt.probabilitySecond(z) + bt.probabilitySecond(-z) == Approx(1.0));
    }
  }
  SECTION("equal trains towards 0.5; skipped has no weight") {
    auto b = tinyBatch({Label::Equal, Label::Skipped}, x);
    const double loss = bt.evaluate(b, x.data(), dr.data(), w);
    CHECK(loss == Approx(softplus(-2) + 0.5 * 2));  // softplus(z) - 0.5 z at z = -2, n = 1
    CHECK(dr[3] == 0.0);
    CHECK(dr[6] == 0.0);
    CHECK(dr[4] == Approx(BradleyTerry::sigmoid(-2) - 0.5));
  }
  SECTION("label smoothing and noise") {
    BradleyTerry smooth(BradleyTerry::Options{.labelSmoothing = 0.1});
    auto b = tinyBatch({Label::FirstPreferred, Label::SecondPreferred}, x);
    const double loss = smooth.evaluate(b, x.data(), dr.data(), w);
    // targets 0.1 and 0.9
    CHECK(loss == Approx((softplus(-2) - 0.1 * -2 + softplus(1) - 0.9 * 1) / 2));
    BradleyTerry noisy(BradleyTerry::Options{.noise = 0.2});
    const double p0 = 0.8 * BradleyTerry::sigmoid(-2) + 0.1, p1 = 0.8 * BradleyTerry::sigmoid(1) + 0.1;
    CHECK(noisy.evaluate(b, x.data(), dr.data(), w) == Approx((-std::log(1 - p0) - std::log(p1)) / 2));
    CHECK(noisy.probabilitySecond(-100) == Approx(0.1));
  }
  SECTION("pair derivatives of every option against finite differences in z") {
    for (auto opt : {BradleyTerry::Options{}, BradleyTerry::Options{.labelSmoothing = 0.05, .noise = 0.0},
                     BradleyTerry::Options{.labelSmoothing = 0.0, .noise = 0.3},
                     BradleyTerry::Options{.labelSmoothing = 0.2, .noise = 0.1}}) {
      BradleyTerry lik(opt);
      for (double t : {0.0, 0.5, 1.0})
        for (double z : {-4.0, -0.5, 0.3, 2.0}) {
          double l, d1, d2, lp, lm, d1p, d1m, tmp;
          lik.pairTerms(z, t, l, d1, d2);
          const double h = 1e-5;
          lik.pairTerms(z + h, t, lp, d1p, tmp);
          lik.pairTerms(z - h, t, lm, d1m, tmp);
          CHECK(d1 == Approx((lp - lm) / (2 * h)).margin(1e-8));
          CHECK(d2 == Approx((d1p - d1m) / (2 * h)).margin(1e-8));
        }
    }
  }
  SECTION("a batch with nothing labelled throws") {
    auto b = tinyBatch({Label::Skipped, Label::Skipped}, x);
    CHECK_THROWS_WITH(bt.evaluate(b, x.data(), dr.data(), w), Contains("labelled pairs in the batch, expected > 0, got 0"));
  }
}

namespace {

template <class Model>
void checkRewardModelDerivatives(const Model& model, const PreferenceBatch<double>& batch, std::uint64_t seed) {
  Rng rng(seed);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  typename Model::Workspace ws;
  Eigen::VectorXd g(model.numParams());
  const double loss = model.lossAndGradient(theta, batch, g, ws);
  CHECK(loss == Approx(model.loss(theta, batch)).epsilon(1e-14));
  const Eigen::VectorXd gfd =
      test::finiteDifferenceGradient([&](const Eigen::VectorXd& t) { return model.loss(t, batch); }, theta);
  INFO("gradient relative error " << test::relativeError(g, gfd));
  CHECK(test::relativeError(g, gfd) < 1e-6);

  const Eigen::VectorXd v = test::randomMatrix(model.numParams(), 1, rng).normalized();
  const Eigen::VectorXd u = test::randomMatrix(model.numParams(), 1, rng);
  Eigen::VectorXd hv(model.numParams()), hu(model.numParams()), hv2(model.numParams());
  model.hessianVectorProduct(theta, batch, v, hv);
  model.hessianVectorProduct(theta, batch, u, hu);
  model.lossAndGradient(theta, batch, g, ws);
  model.hessianVectorProductAfterGradient(theta, batch, v, hv2, ws);
  CHECK((hv.array() == hv2.array()).all());
  const double h = 1e-6;  // v has unit norm: the step stays clear of ReLU kinks
  Eigen::VectorXd gp(model.numParams()), gm(model.numParams());
  model.lossAndGradient(theta + h * v, batch, gp);
  model.lossAndGradient(theta - h * v, batch, gm);
  const Eigen::VectorXd hvfd = (gp - gm) / (2 * h);
  INFO("hvp relative error " << test::relativeError(hv, hvfd));
  CHECK(test::relativeError(hv, hvfd) < 1e-6);
  CHECK(std::abs(u.dot(hv) - v.dot(hu)) < 1e-9 * std::max(1.0, std::abs(u.dot(hv))));

  // Row chunks (pairs split across chunks, both lanes used) give the same derivatives.
  Model chunked = model;
  chunked.setChunkRows(5);
  typename Model::Workspace cws;
  Eigen::VectorXd gc(model.numParams()), hvc(model.numParams());
  CHECK(chunked.lossAndGradient(theta, batch, gc, cws) == Approx(loss).epsilon(1e-13));
  chunked.hessianVectorProductAfterGradient(theta, batch, v, hvc, cws);
  CHECK(cws.chunks > 2);
  CHECK(test::relativeError(gc, g) < 1e-12);
  CHECK(test::relativeError(hvc, hv) < 1e-12);
}

}  // namespace

TEST_CASE("RewardModel: ensemble gradient and Hessian-vector product match central differences", "[preference][gradcheck]") {
  for (std::uint64_t seed : {3u, 4u}) {
    Rng rng(seed * 100);
    const auto cs = randomComparisons(9, 4, 3, 2, rng);
    const auto batch = PreferenceBatch<double>::fromComparisons(cs, true);
    SECTION("E=3 leaky-relu/tanh depth 3, seed " + std::to_string(seed)) {
      using Net = nn::Mlp<double, nn::LeakyReLU, nn::Tanh>;
      checkRewardModelDerivatives(RewardModel<Net>(Net({5, 7, 6, 5, 1}, nn::LeakyReLU{0.05}), 3), batch, seed);
    }
    SECTION("E=1 tanh/tanh with noise and smoothing, seed " + std::to_string(seed)) {
      using Net = nn::Mlp<double, nn::Tanh, nn::Tanh>;
      checkRewardModelDerivatives(
          RewardModel<Net>(Net({5, 8, 1}), 1, BradleyTerry({.labelSmoothing = 0.1, .noise = 0.2})), batch, seed);
    }
    SECTION("E=2 relu/identity, seed " + std::to_string(seed)) {
      using Net = nn::Mlp<double, nn::ReLU, nn::Identity>;
      checkRewardModelDerivatives(RewardModel<Net>(Net({5, 6, 6, 1}), 2), batch, seed);
    }
    SECTION("E=4 identity/tanh (no hidden layer), seed " + std::to_string(seed)) {
      using Net = nn::Mlp<double, nn::Identity, nn::Tanh>;
      checkRewardModelDerivatives(RewardModel<Net>(Net({5, 1}), 4), batch, seed);
    }
  }
}

TEST_CASE("RewardModel: the ensemble loss is the sum of the members' losses", "[preference]") {
  using Net = nn::Mlp<double, nn::Tanh, nn::Tanh>;
  Rng rng(9);
  const auto cs = randomComparisons(6, 3, 2, 1, rng, false);
  const auto batch = PreferenceBatch<double>::fromComparisons(cs);
  RewardModel<Net> model(Net({3, 4, 1}), 3);
  RewardModel<Net> single(Net({3, 4, 1}), 1);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  double sum = 0.0;
  for (int e = 0; e < 3; ++e) sum += single.loss(theta.segment(e * single.numParams(), single.numParams()), batch);
  CHECK(model.loss(theta, batch) == Approx(sum).epsilon(1e-14));
}

TEST_CASE("RewardModel: accuracy per member, over entries and for the ensemble mean", "[preference]") {
  // Identity/identity single-layer net with weights chosen by hand: r = x0.
  using Net = nn::Mlp<double, nn::Identity, nn::Identity>;
  RewardModel<Net> model(Net({1, 1}), 2);
  Eigen::VectorXd theta(4);
  theta << 1.0, 0.0,   // member 0: r = x
      -0.5, 0.0;       // member 1: r = -x/2
  // Pair 0: R1 = 3 (x = 1, 2), R2 = 1 -> z0 = -2 (member 0), +1 (member 1); mean z = -0.5.
  // Pair 1: R1 = 0, R2 = 1 -> z0 = 1, z1 = -0.5; mean 0.25.
  const std::vector<double> x = {1, 2, 0, 0, 0.5, 0.5, 0.25, 0.75};
  auto batch = tinyBatch({Label::FirstPreferred, Label::SecondPreferred}, x);
  const auto acc = model.accuracy(theta, batch);
  CHECK(acc.perMember(0) == 1.0);
  CHECK(acc.perMember(1) == 0.0);
  CHECK(acc.memberMean == 0.5);
  CHECK(acc.ensemble == 1.0);
  CHECK(acc.counted == 2);
  auto eq = tinyBatch({Label::Equal, Label::SecondPreferred}, x);
  const auto acc2 = model.accuracy(theta, eq);
  CHECK(acc2.counted == 1);
  CHECK(acc2.perMember(0) == 1.0);
  const auto P = model.probabilities(theta, batch);
  CHECK(P(0, 0) == Approx(BradleyTerry::sigmoid(-2)));
  CHECK(P(1, 1) == Approx(BradleyTerry::sigmoid(-0.5)));
  auto none = tinyBatch({Label::Equal, Label::Skipped}, x);
  CHECK_THROWS_WITH(model.accuracy(theta, none), Contains("decisive pairs in the batch, expected > 0, got 0"));
}

TEST_CASE("RewardModel: same seed, bit-identical parameters and outputs; 1 and 2 threads agree", "[preference][determinism]") {
  Rng data(17);
  const auto cs = randomComparisons(8, 25, 39, 4, data, false);
  const auto batch = PreferenceBatch<float>::fromComparisons(cs);
  auto model = RewardModel<>::paper(43);
  model.setChunkRows(90);  // 400 rows -> 5 chunks over 2 lanes
  Rng a(5), b(5);
  const Eigen::VectorXf ta = model.initialParameters(a), tb = model.initialParameters(b);
  REQUIRE((ta.array() == tb.array()).all());
  Eigen::VectorXf g1(model.numParams()), g2(model.numParams());
  const double l1 = model.lossAndGradient(ta, batch, g1);
  auto model2 = RewardModel<>::paper(43);
  model2.setChunkRows(90);
  model2.setThreads(2);
  const double l2 = model2.lossAndGradient(tb, batch, g2);
  CHECK(l1 == l2);
  CHECK((g1.array() == g2.array()).all());
  const Eigen::MatrixXf r1 = model.rewards(ta, batch.inputs()), r2 = model2.rewards(tb, batch.inputs());
  CHECK((r1.array() == r2.array()).all());
  CHECK(r1.cwiseAbs().maxCoeff() <= 1.0f);  // tanh output
  Eigen::VectorXf v = Eigen::VectorXf::Ones(model.numParams()), h1(model.numParams()), h2(model.numParams());
  RewardModel<>::Workspace w1, w2;
  model.lossAndGradient(ta, batch, g1, w1);
  model2.lossAndGradient(tb, batch, g2, w2);
  model.hessianVectorProductAfterGradient(ta, batch, v, h1, w1);
  model2.hessianVectorProductAfterGradient(tb, batch, v, h2, w2);
  CHECK((h1.array() == h2.array()).all());
}

TEST_CASE("BradleyTerry::target: a label with no target is named by its value", "[preference][errors]") {
  const BradleyTerry bt;
  CHECK(bt.target(Label::Equal) == 0.5);
  CHECK_THROWS_WITH(bt.target(Label::Skipped), Contains("got Skipped"));
  CHECK_THROWS_WITH(bt.target(static_cast<Label>(7)), Contains("got Label(7)") && !Contains("Skipped"));
  CHECK_THROWS_WITH(bt.target(static_cast<Label>(-2)), Contains("got Label(-2)"));
}

TEST_CASE("RewardModel: bad input throws clear errors", "[preference][errors]") {
  using Net = nn::Mlp<double, nn::Tanh, nn::Tanh>;
  RewardModel<Net> model(Net({3, 4, 1}), 2);
  Rng rng(1);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  auto cs = randomComparisons(4, 2, 2, 1, rng, false);
  const auto batch = PreferenceBatch<double>::fromComparisons(cs);
  CHECK_THROWS_WITH(model.loss(theta.head(5), batch),
                    Contains("metapref::RewardModel::loss()") && Contains("size of `theta`, expected 42, got 5"));
  Eigen::VectorXd bad = theta;
  bad(3) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(model.loss(bad, batch), NonFiniteError);
  auto wide = randomComparisons(2, 2, 3, 1, rng, false);
  CHECK_THROWS_WITH(model.loss(theta, PreferenceBatch<double>::fromComparisons(wide)),
                    Contains("input width of the batch, expected 3, got 4"));
  Eigen::VectorXd g(3);
  CHECK_THROWS_WITH(model.lossAndGradient(theta, batch, g), Contains("size of `grad`, expected 42, got 3"));
  CHECK_THROWS_AS(RewardModel<nn::Mlp<double>>(nn::Mlp<double>({3, 2}), 2), DimensionError);  // 2 outputs

  // Batch construction.
  CHECK_THROWS_WITH(PreferenceBatch<double>(Eigen::MatrixXd::Zero(7, 2), {Label::FirstPreferred, Label::Equal}, 2),
                    Contains("rows of `inputs` (2 x pairs x segment length), expected 8, got 7"));
  CHECK_THROWS_WITH(PreferenceBatch<double>(Eigen::MatrixXd::Zero(4, 2), {static_cast<Label>(9)}, 2),
                    Contains("label of pair 0"));
  Eigen::MatrixXd nan = Eigen::MatrixXd::Zero(4, 2);
  nan(1, 1) = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(PreferenceBatch<double>(nan, {Label::FirstPreferred}, 2), NonFiniteError);
  CHECK_THROWS_AS(PreferenceBatch<double>(Eigen::MatrixXd::Zero(0, 2), {}, 2), DimensionError);
  std::vector<Comparison> mixed = randomComparisons(2, 3, 2, 1, rng, false);
  mixed[1].second = randomSegment(4, 2, 1, rng);
  CHECK_THROWS_WITH(PreferenceBatch<double>::fromComparisons(mixed), Contains("segment length of comparison 1 (second), expected 3, got 4"));
  mixed[1].second = randomSegment(3, 2, 1, rng);
  mixed[1].second.actions.resize(2, 1);
  CHECK_THROWS_WITH(PreferenceBatch<double>::fromComparisons(mixed), Contains("rows of segment actions, expected 3, got 2"));
  CHECK_THROWS_WITH(BradleyTerry(BradleyTerry::Options{.noise = 1.0}), Contains("noise, expected a value in [0, 1), got 1"));
  CHECK_THROWS_AS(secondPreferredTarget(Label::Skipped), InvalidArgument);
  // Every metapref error is a metapref::Error.
  try {
    model.loss(theta.head(5), batch);
  } catch (const metapref::Error& e) {
    CHECK(std::string(e.message()).find("size of `theta`") != std::string::npos);
  }
}
