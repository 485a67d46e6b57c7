// Tests of the online reward updaters (few-shot adapter, continual Adam): the stop rules
// (target reached, Adam fallback, cap), reset versus persistence, thread-count independence,
// and the synthetic family of tasks on which meta-training must make 8-shot adaptation clearly
// better than training from scratch.
#include <catch2/catch.hpp>

#include <metapref/meta.hpp>
#include <metapref/preference.hpp>

#include "test_support.hpp"

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

using Net = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>;
using Model = RewardModel<Net>;
using DNet = nn::Mlp<double, nn::Tanh, nn::Tanh>;
using DModel = RewardModel<DNet>;

static_assert(RewardUpdater<FewShotAdapter<Model>> && RewardUpdater<ContinualAdam<Model>> &&
              RewardUpdater<FewShotAdapter<DModel, FixedLr>>);

// Comparisons labelled by a reward r(x) = w . features(x), features(x) = tanh(U x + c).
struct RewardFamily {
  Eigen::MatrixXd U;
  Eigen::VectorXd c;
  Eigen::Index k = 5, ds = 3, da = 1;
  RewardFamily(Rng& rng) : U(test::randomMatrix(4, 4, rng)), c(test::randomMatrix(4, 1, rng)) {}
  double segmentReturn(const Segment& s, const Eigen::VectorXd& w) const {
    double R = 0.0;
    for (Eigen::Index t = 0; t < s.length(); ++t) {
      Eigen::VectorXd x(4);
      x << s.observations.row(t).transpose(), s.actions.row(t).transpose();
      R += w.dot((U * x + c).array().tanh().matrix());
    }
    return R;
  }
  std::vector<Comparison> comparisons(int n, const Eigen::VectorXd& w, Rng& rng) const {
    std::vector<Comparison> out;
    for (int i = 0; i < n; ++i) {
      Comparison cmp;
      for (Segment* s : {&cmp.first, &cmp.second}) {
        s->observations = test::randomMatrix(k, ds, rng);
        s->actions = test::randomMatrix(k, da, rng);
      }
      cmp.label = segmentReturn(cmp.second, w) > segmentReturn(cmp.first, w) ? Label::SecondPreferred
                                                                              : Label::FirstPreferred;
      out.push_back(std::move(cmp));
    }
    return out;
  }
};

// Comparisons labelled by a linear reward, keeping only clear ones (|R_2 - R_1| > 1).
std::vector<Comparison> linearComparisons(int n, Rng& rng, const Eigen::Vector4d& w) {
  std::vector<Comparison> out;
  while (static_cast<int>(out.size()) < n) {
    Comparison c;
    for (Segment* s : {&c.first, &c.second}) {
      s->observations = test::randomMatrix(3, 3, rng);
      s->actions = test::randomMatrix(3, 1, rng);
    }
    const double r1 = (c.first.observations * w.head(3)).sum() + (c.first.actions * w.tail(1)).sum();
    const double r2 = (c.second.observations * w.head(3)).sum() + (c.second.actions * w.tail(1)).sum();
    c.label = r2 > r1 ? Label::SecondPreferred : Label::FirstPreferred;
    if (std::abs(r2 - r1) > 1.0) out.push_back(std::move(c));
  }
  return out;
}

}  // namespace

TEST_CASE("FewShotAdapter: stops when an epoch reaches the target, without fallback", "[meta][adapter]") {
  Rng rng(Catch::rngSeed() + 1);
  Model model(Net({4, 16, 1}), 3);
  const Eigen::VectorXf theta = model.initialParameters(rng);
  const auto labels = linearComparisons(48, rng, Eigen::Vector4d(1.0, -0.5, 0.25, 0.8));
  FewShotAdapter<Model> adapter(model, theta, PerTensorLr(), Eigen::VectorXf::Constant(4, 0.2f), 1,
                                {.minibatch = 16});
  const UpdateReport r = adapter.update(labels, rng);
  INFO("epochs " << r.epochs << ", accuracy " << r.finalAccuracy);
  CHECK_FALSE(r.fellBackToAdam);
  CHECK(r.epochs <= 40);
  CHECK(r.finalAccuracy >= 0.95);
  CHECK(std::isfinite(r.finalLoss));
  // Every update resets: with target 0 one epoch of 48/16 = 3 steps from the meta-parameters.
  FewShotAdapter<Model> one(model, theta, PerTensorLr(), Eigen::VectorXf::Constant(4, 0.02f), 1,
                            {.minibatch = 64, .targetAccuracy = 0.0});
  const UpdateReport r1 = one.update(labels, rng);
  CHECK(r1.epochs == 1);
  Eigen::VectorXf g(theta.size());
  const auto batch = PreferenceBatch<float>::fromComparisons(labels);
  model.lossAndGradient(theta, batch, g);
  CHECK(test::relativeError((theta - 0.02f * g).cast<double>(), one.parameters().cast<double>()) < 1e-5);
  one.update(labels, rng);
  CHECK(test::relativeError((theta - 0.02f * g).cast<double>(), one.parameters().cast<double>()) < 1e-5);
}

TEST_CASE("FewShotAdapter: minInnerSteps delays the accuracy rule by learned-rate steps", "[meta][adapter]") {
  Rng rng(Catch::rngSeed() + 7);
  Model model(Net({4, 16, 1}), 3);
  const Eigen::VectorXf theta = model.initialParameters(rng);
  const auto labels = linearComparisons(24, rng, Eigen::Vector4d(1.0, -0.5, 0.25, 0.8));
  const auto batch = PreferenceBatch<float>::fromComparisons(labels);
  // Target 0: the authors' rule stops after one epoch (one step: 24 labels in one minibatch).
  FewShotAdapter<Model> plain(model, theta, PerTensorLr(), Eigen::VectorXf::Constant(4, 0.02f), 1,
                              {.targetAccuracy = 0.0});
  CHECK(plain.update(labels, rng).epochs == 1);
  // minInnerSteps 3: three epochs, each one full-batch step from the last.
  FewShotAdapter<Model> three(model, theta, PerTensorLr(), Eigen::VectorXf::Constant(4, 0.02f), 1,
                              {.targetAccuracy = 0.0, .minInnerSteps = 3});
  const UpdateReport r = three.update(labels, rng);
  CHECK(r.epochs == 3);
  CHECK_FALSE(r.fellBackToAdam);
  Eigen::VectorXf expected = theta, g(theta.size());
  for (int k = 0; k < 3; ++k) {
    model.lossAndGradient(expected, batch, g);
    expected -= 0.02f * g;
  }
  CHECK(test::relativeError(expected.cast<double>(), three.parameters().cast<double>()) < 1e-4);
  // Steps of two minibatches per epoch (minibatch 16): 3 steps take 2 epochs.
  FewShotAdapter<Model> split(model, theta, PerTensorLr(), Eigen::VectorXf::Constant(4, 0.02f), 1,
                              {.minibatch = 16, .targetAccuracy = 0.0, .minInnerSteps = 3});
  CHECK(split.update(labels, rng).epochs == 2);
  // The fallback ends the wait: a zero rate never moves, Adam takes over after 2 epochs.
  FewShotAdapter<Model> fb(model, theta, PerTensorLr(), Eigen::VectorXf::Zero(4), 1,
                           {.targetAccuracy = 0.0, .epochsBeforeFallback = 2, .minInnerSteps = 100});
  const UpdateReport rf = fb.update(labels, rng);
  CHECK(rf.fellBackToAdam);
  CHECK(rf.epochs == 3);
  using O = FewShotAdapter<Model>::Options;
  CHECK_THROWS_AS((O{.minInnerSteps = -1}.validate()), InvalidArgument);
}

TEST_CASE("FewShotAdapter: falls back to Adam after 40 epochs and then reaches the target", "[meta][adapter]") {
  Rng rng(Catch::rngSeed() + 2);
  Model model(Net({4, 16, 1}), 3);
  const Eigen::VectorXf theta = model.initialParameters(rng);
  const auto labels = linearComparisons(24, rng, Eigen::Vector4d(1.0, -0.5, 0.25, 0.8));
  // A zero rate: the first 40 epochs cannot move the parameters.
  FewShotAdapter<Model, FixedLr> adapter(model, theta, FixedLr({.learningRate = 0.0}), Eigen::VectorXf::Zero(1), 1,
                                         {.fallbackLearningRate = 1e-2});
  const UpdateReport r = adapter.update(labels, rng);
  INFO("epochs " << r.epochs << ", accuracy " << r.finalAccuracy);
  CHECK(r.fellBackToAdam);
  CHECK(r.epochs > 40);
  CHECK(r.epochs < 1000);
  CHECK(r.finalAccuracy >= 0.95);
  // 24 labels in one minibatch: one fallback step per epoch after the first 40.
  CHECK(adapter.fallbackOptimizer().steps() == r.epochs - 40);
  const UpdateReport again = adapter.update(labels, rng);
  CHECK(adapter.fallbackOptimizer().steps() == again.epochs - 40);  // a fresh Adam each update
  FewShotAdapter<Model, FixedLr> keep(model, theta, FixedLr({.learningRate = 0.0}), Eigen::VectorXf::Zero(1), 1,
                                      {.fallbackLearningRate = 1e-2, .persistentFallbackAdam = true});
  const UpdateReport k1 = keep.update(labels, rng), k2 = keep.update(labels, rng);
  CHECK(keep.fallbackOptimizer().steps() == (k1.epochs - 40) + (k2.epochs - 40));
}

TEST_CASE("FewShotAdapter and ContinualAdam: the epoch cap holds", "[meta][adapter]") {
  Rng rng(Catch::rngSeed() + 3);
  Model model(Net({4, 8, 1}), 2);
  const Eigen::VectorXf theta = model.initialParameters(rng);
  // Contradictory labels: every comparison appears with both labels, so accuracy <= 0.5.
  auto labels = linearComparisons(10, rng, Eigen::Vector4d(1, 1, 1, 1));
  const std::size_t n = labels.size();
  for (std::size_t i = 0; i < n; ++i) {
    Comparison c = labels[i];
    c.label = c.label == Label::FirstPreferred ? Label::SecondPreferred : Label::FirstPreferred;
    labels.push_back(c);
  }
  FewShotAdapter<Model> adapter(model, theta, PerTensorLr(), Eigen::VectorXf::Constant(4, 0.01f), 1,
                                {.epochsBeforeFallback = 5, .maxEpochs = 12});
  const UpdateReport r = adapter.update(labels, rng);
  CHECK(r.epochs == 12);
  CHECK(r.fellBackToAdam);
  CHECK(r.finalAccuracy <= 0.5);
  ContinualAdam<Model> pebble(model, theta, {.maxEpochs = 7});
  const UpdateReport p = pebble.update(labels, rng);
  CHECK(p.epochs == 7);
  CHECK_FALSE(p.fellBackToAdam);
  std::vector<Comparison> skipped(labels.begin(), labels.begin() + 2);
  for (auto& c : skipped) c.label = Label::Skipped;
  CHECK_THROWS_WITH(pebble.update(skipped, rng), Contains("decisive comparisons"));
  CHECK_THROWS_AS(FewShotAdapter<Model>(model, theta, PerTensorLr(), Eigen::VectorXf::Zero(3)), DimensionError);
  CHECK_THROWS_AS(ContinualAdam<Model>(model, theta, {.targetAccuracy = 1.5}), InvalidArgument);
}

TEST_CASE("ContinualAdam: no reset between updates, stops at 0.97", "[meta][adapter]") {
  Rng rng(Catch::rngSeed() + 4);
  DModel model(DNet({4, 8, 1}), 2);
  const auto labels = linearComparisons(20, rng, Eigen::Vector4d(1.0, -0.5, 0.25, 0.8));
  Rng initA(9), initB(9);
  auto a = ContinualAdam<DModel>::fromRandom(model, initA, {.minibatch = 64, .maxEpochs = 5});
  auto b = ContinualAdam<DModel>::fromRandom(model, initB, {.minibatch = 64, .maxEpochs = 10});
  CHECK(a.parameters() == b.parameters());
  a.update(labels, rng);
  a.update(labels, rng);
  b.update(labels, rng);
  // One batch holds every pair, so the shuffle changes only summation order.
  CHECK(test::relativeError(a.parameters(), b.parameters()) < 1e-9);
  CHECK(a.optimizer().steps() == 10);
  auto c = ContinualAdam<DModel>::fromRandom(model, initA, {.minibatch = 8, .learningRate = 1e-2});
  const UpdateReport r = c.update(labels, rng);
  CHECK(r.finalAccuracy >= 0.97);
  CHECK(r.epochs < 25000);
}

TEST_CASE("FewShotAdapter: adaptation is bit-identical for 1 and 2 threads", "[meta][adapter][parallel]") {
  Model model(Net({4, 16, 16, 1}), 3);
  Rng rng(Catch::rngSeed() + 5);
  const Eigen::VectorXf theta = model.initialParameters(rng);
  const auto labels = linearComparisons(40, rng, Eigen::Vector4d(1.0, -0.5, 0.25, 0.8));
  auto run = [&](int threads) {
    FewShotAdapter<Model> a(model, theta, PerTensorLr(), Eigen::VectorXf::Constant(6, 0.01f), 1,
                            {.minibatch = 16, .maxEpochs = 45, .threads = threads});
    Rng r(3);
    a.update(labels, r);
    return Eigen::VectorXf(a.parameters());
  };
  CHECK(run(1).cwiseEqual(run(2)).all());
}

TEST_CASE("Meta-training on a synthetic task family makes 8-shot adaptation beat training from scratch",
          "[meta][adapter][learning]") {
  // Rewards r_t(x) = w_t . tanh(U x + c) with shared features and task weights
  // w_t = w_0 + s_t d (s_t ~ U(-1.5, 1.5)): a family where the start matters.
  Rng rng(20221);
  const RewardFamily family(rng);
  const Eigen::VectorXd w0 = test::randomMatrix(4, 1, rng), d = test::randomMatrix(4, 1, rng);
  auto taskWeights = [&](Rng& r) -> Eigen::VectorXd { return w0 + uniform(r, -1.5, 1.5) * d; };
  TaskSet train, valid;
  for (int t = 0; t < 24; ++t) train.add("train" + std::to_string(t), family.comparisons(48, taskWeights(rng), rng));
  for (int t = 0; t < 4; ++t) valid.add("valid" + std::to_string(t), family.comparisons(48, taskWeights(rng), rng));

  const Model model(Net({4, 32, 32, 1}), 3);
  MetaTrainer<Model> trainer(model, Maml<SecondOrder, PerTensorLr>({.innerSteps = 1}, PerTensorLr({.initial = 0.05})),
                             {.outerSteps = 200,
                              .evalEvery = 50,
                              .validationBatches = 2,
                              .batches = {.tasksPerBatch = 4, .support = 8, .query = 24},
                              .outer = {.learningRate = 3e-3},
                              .threads = 2});
  trainer.initialize(rng);
  const MetaTrainReport report = trainer.train(train, valid, rng);
  REQUIRE_FALSE(report.diverged);
  CHECK(report.best.outerLoss < report.validations.front().report.outerLoss);

  double metaAcc = 0.0, scratchAcc = 0.0;
  const int unseen = 6;
  for (int t = 0; t < unseen; ++t) {
    const Eigen::VectorXd w = taskWeights(rng);
    const auto shots = family.comparisons(8, w, rng);
    const auto heldOut = PreferenceBatch<float>::fromComparisons(family.comparisons(200, w, rng));
    auto adapter = FewShotAdapter<Model>::fromTrainer(trainer);
    adapter.update(shots, rng);
    metaAcc += model.accuracy(adapter.parameters(), heldOut).memberMean / unseen;
    auto scratch = ContinualAdam<Model>::fromRandom(model, rng, {.maxEpochs = 3000});
    scratch.update(shots, rng);
    scratchAcc += model.accuracy(scratch.parameters(), heldOut).memberMean / unseen;
  }
  INFO("held-out accuracy after 8 shots: meta-learned " << metaAcc << ", from scratch " << scratchAcc);
  // Observed (g++ 12 Release and clang++ 14 ASan/UBSan builds, these seeds): meta-learned 0.911,
  // from scratch 0.739, a margin of 0.17 in held-out accuracy over 6 unseen tasks; asserted: 0.10.
  CHECK(metaAcc > scratchAcc + 0.10);
}
