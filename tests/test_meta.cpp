// Tests of the meta-learners: exact meta-gradients (initial parameters and every learned inner
// rate) against central differences of the post-adaptation query loss for K = 1, 2, 3 and each
// rate policy; first order versus second order; determinism across thread counts; task sets and
// meta-batch sampling; the training loop; checkpoints and every corruption case.
#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <metapref/meta.hpp>
#include <metapref/preference.hpp>

#include "test_support.hpp"

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

using TanhNet = nn::Mlp<double, nn::Tanh, nn::Tanh>;
using TanhModel = RewardModel<TanhNet>;

Segment randomSegment(Eigen::Index k, Eigen::Index ds, Eigen::Index da, Rng& rng) {
  Segment s;
  s.observations = test::randomMatrix(k, ds, rng);
  s.actions = test::randomMatrix(k, da, rng);
  return s;
}

std::vector<Comparison> randomComparisons(int n, Eigen::Index k, Eigen::Index ds, Eigen::Index da, Rng& rng) {
  std::vector<Comparison> out;
  for (int i = 0; i < n; ++i) {
    const Label y = uniform01(rng) < 0.5 ? Label::FirstPreferred : Label::SecondPreferred;
    out.push_back({randomSegment(k, ds, da, rng), randomSegment(k, ds, da, rng), y});
  }
  return out;
}

template <class S>
std::vector<TaskBatch<S>> randomTasks(int T, int support, int query, Eigen::Index k, Eigen::Index ds, Eigen::Index da,
                                      Rng& rng) {
  std::vector<TaskBatch<S>> tasks(static_cast<std::size_t>(T));
  for (int t = 0; t < T; ++t) {
    const auto s = randomComparisons(support, k, ds, da, rng);
    const auto q = randomComparisons(query, k, ds, da, rng);
    tasks[static_cast<std::size_t>(t)].support = PreferenceBatch<S>::fromComparisons(s);
    tasks[static_cast<std::size_t>(t)].query = PreferenceBatch<S>::fromComparisons(q);
    tasks[static_cast<std::size_t>(t)].task = static_cast<std::size_t>(t);
  }
  return tasks;
}

// The rate of parameter i at step k, written out independently of the policies' segment code.
double referenceRate(const std::string& policy, bool positive, const RateLayout& l, const Eigen::VectorXd& rho, int k,
                     Eigen::Index i) {
  const Eigen::Index j = i % l.memberParams;
  Eigen::Index t = 0;
  while (!(j >= l.tensorOffset[static_cast<std::size_t>(t)] &&
           j < l.tensorOffset[static_cast<std::size_t>(t)] + l.tensorSize[static_cast<std::size_t>(t)]))
    ++t;
  double raw = 0.0;
  if (policy == "fixed")
    raw = rho(0);
  else if (policy == "per_tensor")
    raw = rho(t);
  else if (policy == "per_parameter")
    raw = rho(i);
  else if (policy == "per_tensor_per_step")
    raw = rho(std::min(k, l.innerSteps - 1) * l.tensors() + t);
  return positive ? std::exp(raw) : raw;
}

// Mean over tasks of L_query(theta_K), with the K inner steps written out.
template <class Model>
double referenceOuterLoss(const Model& model, const std::string& policy, bool positive, int K,
                          const Eigen::VectorXd& theta, const Eigen::VectorXd& rho,
                          const std::vector<TaskBatch<double>>& tasks) {
  const RateLayout l = RateLayout::of(model, K);
  double sum = 0.0;
  Eigen::VectorXd g(model.numParams());
  for (const auto& task : tasks) {
    Eigen::VectorXd th = theta;
    for (int k = 0; k < K; ++k) {
      model.lossAndGradient(th, task.support, g);
      for (Eigen::Index i = 0; i < th.size(); ++i) th(i) -= referenceRate(policy, positive, l, rho, k, i) * g(i);
    }
    sum += model.loss(th, task.query);
  }
  return sum / static_cast<double>(tasks.size());
}

struct GradCheck {
  double thetaError = 0.0, rateError = 0.0;
};

template <class Order, class Policy, class Model>
GradCheck checkMetaGradient(const Model& model, Policy policy, int K, Rng& rng) {
  const Maml<Order, Policy> maml({.innerSteps = K}, policy);
  const RateLayout l = maml.layout(model);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  Eigen::VectorXd rho(policy.numRates(l));
  for (Eigen::Index r = 0; r < rho.size(); ++r) rho(r) = policy.rawFromRate(uniform(rng, 0.2, 0.6));
  const auto tasks = randomTasks<double>(2, 5, 4, 3, 3, 1, rng);
  Eigen::VectorXd gTheta(theta.size()), gRho(rho.size());
  MetaWorkspace<Model> ws;
  const double loss = maml.metaGradient(model, theta, rho, std::span<const TaskBatch<double>>(tasks), gTheta, gRho, ws);
  const std::string name = policy.name();
  const bool positive = policy.positive();
  CHECK(loss == Approx(referenceOuterLoss(model, name, positive, K, theta, rho, tasks)).epsilon(1e-12));
  const Eigen::VectorXd fdTheta = test::finiteDifferenceGradient(
      [&](const Eigen::VectorXd& x) { return referenceOuterLoss(model, name, positive, K, x, rho, tasks); }, theta, 1e-5);
  GradCheck out;
  out.thetaError = test::relativeError(gTheta, fdTheta);
  if constexpr (Policy::learned) {
    const Eigen::VectorXd fdRho = test::finiteDifferenceGradient(
        [&](const Eigen::VectorXd& x) { return referenceOuterLoss(model, name, positive, K, theta, x, tasks); }, rho,
        1e-5);
    out.rateError = test::relativeError(gRho, fdRho);
  } else {
    CHECK(gRho.isZero(0.0));
  }
  return out;
}

template <class Policy>
void checkPolicy(Policy policy) {
  Rng rng(Catch::rngSeed() + 17);
  TanhModel model(TanhNet({4, 6, 6, 1}), 2);
  for (int K = 1; K <= 3; ++K) {
    const GradCheck so = checkMetaGradient<SecondOrder>(model, policy, K, rng);
    INFO("policy " << policy.name() << (policy.positive() ? " (positive)" : "") << ", K = " << K
                   << ": theta error " << so.thetaError << ", rate error " << so.rateError);
    CHECK(so.thetaError < 1e-5);
    CHECK(so.rateError < 1e-5);
  }
}

}  // namespace

static_assert(InnerLrPolicy<FixedLr> && InnerLrPolicy<PerTensorLr> && InnerLrPolicy<PerParameterLr> &&
              InnerLrPolicy<PerTensorPerStepLr>);
static_assert(MetaLearner<Maml<>, RewardModel<>> && MetaLearner<Maml<FirstOrder, PerParameterLr>, RewardModel<>> &&
              MetaLearner<Reptile<>, RewardModel<>>);
static_assert(!InnerLrPolicy<int>);

TEST_CASE("PerTensorLr: the paper's network has 8 rates shared by the 3 members", "[meta]") {
  const auto model = RewardModel<>::paper(43);
  const RateLayout l = RateLayout::of(model, 2);
  CHECK(PerTensorLr().numRates(l) == 8);
  CHECK(PerTensorPerStepLr().numRates(l) == 16);
  CHECK(PerParameterLr().numRates(l) == model.numParams());
  CHECK(FixedLr().numRates(l) == 1);
  Eigen::Index covered = 0;
  PerTensorLr().forEachSegment(l, 0, [&](Eigen::Index, Eigen::Index n, Eigen::Index r, bool) {
    covered += n;
    CHECK(r < 8);
  });
  CHECK(covered == model.numParams());
}

TEST_CASE("Maml: second-order meta-gradient matches central differences, fixed rate", "[meta][gradient]") {
  checkPolicy(FixedLr({.learningRate = 0.4}));
}
TEST_CASE("Maml: second-order meta-gradient matches central differences, per-tensor rates", "[meta][gradient]") {
  checkPolicy(PerTensorLr());
  checkPolicy(PerTensorLr({.initial = 1e-3, .positive = true}));
}
TEST_CASE("Maml: second-order meta-gradient matches central differences, per-parameter rates", "[meta][gradient]") {
  checkPolicy(PerParameterLr());
  checkPolicy(PerParameterLr({.initial = 1e-3, .positive = true}));
}
TEST_CASE("Maml: second-order meta-gradient matches central differences, per-tensor-per-step rates",
          "[meta][gradient]") {
  checkPolicy(PerTensorPerStepLr());
  checkPolicy(PerTensorPerStepLr({.initial = 1e-3, .positive = true}));
}

TEST_CASE("Maml: the paper's LeakyReLU/tanh architecture also matches central differences", "[meta][gradient]") {
  using Net = nn::Mlp<double, nn::LeakyReLU, nn::Tanh>;
  RewardModel<Net> model(Net({4, 8, 8, 1}), 2);
  Rng rng(Catch::rngSeed() + 3);
  const GradCheck g = checkMetaGradient<SecondOrder>(model, PerTensorLr(), 2, rng);
  INFO("theta error " << g.thetaError << ", rate error " << g.rateError);
  CHECK(g.thetaError < 1e-5);
  CHECK(g.rateError < 1e-5);
}

namespace {
// A likelihood linear in the rewards: L = (1/n) sum_b s_b z_b with s_b = -1 for "second" and +1
// for "first" preferred; its curvature is zero.
struct LinearLikelihood {
  std::string name() const { return "linear_test"; }
  template <class S>
  double evaluate(const PreferenceBatch<S>& batch, const S* r, S* dr, LikelihoodWorkspace& w) const {
    const Eigen::Index B = batch.pairs();
    w.resize(B);
    detail::pairLogits(batch, r, w.logit);
    const double n = static_cast<double>(batch.labelledCount());
    double total = 0.0;
    for (Eigen::Index b = 0; b < B; ++b) {
      const Label y = batch.label(b);
      const double s = y == Label::SecondPreferred ? -1.0 : (y == Label::FirstPreferred ? 1.0 : 0.0);
      total += s * w.logit(b);
      w.d1(b) = s / n;
      w.d2(b) = 0.0;
    }
    detail::spreadPairDerivative(batch, w.d1, dr);
    return total / n;
  }
  template <class S>
  void curvature(const PreferenceBatch<S>& batch, LikelihoodWorkspace&, const S*, S* Rdr) const {
    for (Eigen::Index i = 0; i < batch.rows(); ++i) Rdr[i] = S(0);
  }
  double probabilitySecond(double z) const { return BradleyTerry::sigmoid(z); }
};
}  // namespace

TEST_CASE("Maml: first order equals second order where the Hessian vanishes", "[meta][gradient]") {
  using Net = nn::Mlp<double, nn::Identity, nn::Identity>;
  RewardModel<Net, LinearLikelihood> model(Net({4, 1}), 2);
  Rng rng(Catch::rngSeed() + 5);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  const auto tasks = randomTasks<double>(3, 6, 5, 3, 3, 1, rng);
  for (int K = 1; K <= 3; ++K) {
    const Maml<SecondOrder, PerTensorPerStepLr> so({.innerSteps = K});
    const Maml<FirstOrder, PerTensorPerStepLr> fo({.innerSteps = K});
    const Eigen::Index R = so.innerLr().numRates(so.layout(model));
    const Eigen::VectorXd rho = Eigen::VectorXd::Constant(R, 0.3);
    Eigen::VectorXd g1(theta.size()), g2(theta.size()), r1(R), r2(R);
    MetaWorkspace<decltype(model)> w1, w2;
    const double l1 = so.metaGradient(model, theta, rho, std::span<const TaskBatch<double>>(tasks), g1, r1, w1);
    const double l2 = fo.metaGradient(model, theta, rho, std::span<const TaskBatch<double>>(tasks), g2, r2, w2);
    CHECK(l1 == l2);
    CHECK(test::relativeError(g1, g2) < 1e-14);
    CHECK(test::relativeError(r1, r2) < 1e-14);
    CHECK(g1.norm() > 0.0);
  }
}

TEST_CASE("Maml: first and second order differ by exactly the Hessian term", "[meta][gradient]") {
  TanhModel model(TanhNet({4, 6, 6, 1}), 2);
  Rng rng(Catch::rngSeed() + 6);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  const auto tasks = randomTasks<double>(2, 6, 5, 3, 3, 1, rng);
  const Maml<SecondOrder, PerTensorLr> so({.innerSteps = 1});
  const Maml<FirstOrder, PerTensorLr> fo({.innerSteps = 1});
  const RateLayout l = so.layout(model);
  Eigen::VectorXd rho(so.innerLr().numRates(l));
  for (Eigen::Index r = 0; r < rho.size(); ++r) rho(r) = uniform(rng, 0.2, 0.6);
  Eigen::VectorXd gs(theta.size()), gf(theta.size()), rs(rho.size()), rf(rho.size());
  MetaWorkspace<TanhModel> w1, w2;
  so.metaGradient(model, theta, rho, std::span<const TaskBatch<double>>(tasks), gs, rs, w1);
  fo.metaGradient(model, theta, rho, std::span<const TaskBatch<double>>(tasks), gf, rf, w2);
  // K = 1: g_FO - g_SO = mean_t H_0^t (a (.) grad L_q(theta_1^t)); the rate gradients agree.
  Eigen::VectorXd expected = Eigen::VectorXd::Zero(theta.size());
  for (const auto& task : tasks) {
    Eigen::VectorXd g(theta.size()), th1 = theta, lam(theta.size()), hv(theta.size());
    model.lossAndGradient(theta, task.support, g);
    for (Eigen::Index i = 0; i < theta.size(); ++i) th1(i) -= referenceRate("per_tensor", false, l, rho, 0, i) * g(i);
    model.lossAndGradient(th1, task.query, lam);
    for (Eigen::Index i = 0; i < theta.size(); ++i) lam(i) *= referenceRate("per_tensor", false, l, rho, 0, i);
    model.hessianVectorProduct(theta, task.support, lam, hv);
    expected += hv / static_cast<double>(tasks.size());
  }
  CHECK(expected.norm() > 1e-3 * gs.norm());
  CHECK(test::relativeError(gf - gs, expected) < 1e-10);
  CHECK(test::relativeError(rs, rf) < 1e-12);
}

TEST_CASE("Maml: meta-gradients are bit-identical for 1 and 2 threads and across runs", "[meta][parallel]") {
  using Net = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>;
  RewardModel<Net> model(Net({6, 32, 32, 1}), 3);
  Rng rng(Catch::rngSeed() + 7);
  const Eigen::VectorXf theta = model.initialParameters(rng);
  const auto tasks = randomTasks<float>(4, 8, 8, 5, 4, 2, rng);
  auto run = [&](auto learner, int threads) {
    const Eigen::Index R = learner.innerLr().numRates(learner.layout(model));
    Eigen::VectorXf rho = Eigen::VectorXf::Constant(R, 0.01f), g(theta.size()), gr(R);
    MetaWorkspace<RewardModel<Net>> ws;
    learner.metaGradient(model, theta, rho, std::span<const TaskBatch<float>>(tasks), g, gr, ws, threads);
    Eigen::VectorXf out(g.size() + R);
    out << g, gr;
    return out;
  };
  for (int K = 1; K <= 2; ++K) {
    const Maml<SecondOrder, PerTensorLr> so({.innerSteps = K});
    const Eigen::VectorXf a = run(so, 1), b = run(so, 2), c = run(so, 2);
    CHECK(a.cwiseEqual(b).all());
    CHECK(b.cwiseEqual(c).all());
    const Maml<FirstOrder, PerParameterLr> fo({.innerSteps = K});
    CHECK(run(fo, 1).cwiseEqual(run(fo, 2)).all());
  }
  const Reptile<> rep({.innerSteps = 2}, FixedLr({.learningRate = 0.01}));
  CHECK(run(rep, 1).cwiseEqual(run(rep, 2)).all());
}

TEST_CASE("Reptile: the outer direction is theta minus the adapted parameters", "[meta]") {
  TanhModel model(TanhNet({4, 5, 1}), 2);
  Rng rng(Catch::rngSeed() + 8);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  const auto tasks = randomTasks<double>(2, 4, 4, 3, 3, 1, rng);
  const Reptile<> rep({.innerSteps = 2}, FixedLr({.learningRate = 0.1}));
  Eigen::VectorXd rho = Eigen::VectorXd::Constant(1, 0.1), g(theta.size()), gr(1);
  MetaWorkspace<TanhModel> ws;
  rep.metaGradient(model, theta, rho, std::span<const TaskBatch<double>>(tasks), g, gr, ws);
  Eigen::VectorXd expected = Eigen::VectorXd::Zero(theta.size()), grad(theta.size());
  for (const auto& t : tasks) {
    Eigen::VectorXd th = theta;
    for (int k = 0; k < 2; ++k) {
      model.lossAndGradient(th, t.support, grad);
      th -= 0.1 * grad;
    }
    expected += (theta - th) / 2.0;
  }
  CHECK(test::relativeError(g, expected) < 1e-12);
  CHECK(gr(0) == 0.0);
}

TEST_CASE("MetaWorkspace: a reused workspace computes with the model passed, not the first one", "[meta]") {
  // Pairs of models of equal size (numParams and inputDim) that compute different losses:
  // other layers ({4,3,1} and {4,2,2,1} both have 19 parameters), other label smoothing.
  const TanhModel deep(TanhNet({4, 2, 2, 1}), 2), shallow(TanhNet({4, 3, 1}), 2);
  const TanhModel smoothed(TanhNet({4, 3, 1}), 2, BradleyTerry({.labelSmoothing = 0.2}));
  REQUIRE(deep.numParams() == shallow.numParams());
  Rng rng(Catch::rngSeed() + 9);
  const auto tasks = randomTasks<double>(2, 5, 4, 3, 3, 1, rng);
  const std::span<const TaskBatch<double>> span(tasks);
  const Eigen::VectorXd theta = shallow.initialParameters(rng);
  auto check = [&](const auto& learner, const TanhModel& first, const TanhModel& second) {
    // The rate count may differ (per-tensor rates of 4 or 6 tensors).
    const Eigen::Index R0 = learner.innerLr().numRates(learner.layout(first));
    const Eigen::Index R = learner.innerLr().numRates(learner.layout(second));
    const Eigen::VectorXd rho0 = Eigen::VectorXd::Constant(R0, 0.3), rho = Eigen::VectorXd::Constant(R, 0.3);
    Eigen::VectorXd g(theta.size()), gr0(R0), gr(R), gFresh(theta.size()), grFresh(R);
    MetaWorkspace<TanhModel> reused, fresh;
    learner.metaGradient(first, theta, rho0, span, g, gr0, reused);
    const double loss = learner.metaGradient(second, theta, rho, span, g, gr, reused);
    const double lossFresh = learner.metaGradient(second, theta, rho, span, gFresh, grFresh, fresh);
    CHECK(loss == lossFresh);
    CHECK(g.cwiseEqual(gFresh).all());
    CHECK(gr.cwiseEqual(grFresh).all());
    // Validation (the trainer's evaluation pass) shares the workspace too.
    ValidationReport a, b;
    detail::evaluateMetaBatch(first, learner.innerLr(), learner.layout(first), theta, rho0, span, reused, 1, a);
    a = {};
    detail::evaluateMetaBatch(second, learner.innerLr(), learner.layout(second), theta, rho, span, reused, 1, a);
    MetaWorkspace<TanhModel> freshEval;
    detail::evaluateMetaBatch(second, learner.innerLr(), learner.layout(second), theta, rho, span, freshEval, 1, b);
    CHECK(a.outerLoss == b.outerLoss);
    CHECK(a.postAdaptQueryAccuracy == b.postAdaptQueryAccuracy);
    return lossFresh;
  };
  for (const auto& pair : {std::array{&deep, &shallow}, std::array{&shallow, &deep}, std::array{&smoothed, &shallow},
                           std::array{&shallow, &smoothed}}) {
    const TanhModel& first = *pair[0];
    const TanhModel& second = *pair[1];
    const double so = check(Maml<SecondOrder, PerTensorLr>({.innerSteps = 2}), first, second);
    const double fo = check(Maml<FirstOrder, FixedLr>({.innerSteps = 1}), first, second);
    const double rep = check(Reptile<>({.innerSteps = 2}, FixedLr({.learningRate = 0.1})), first, second);
    // The two models really differ: the first model's loss is not the second's.
    MetaWorkspace<TanhModel> ws;
    Eigen::VectorXd g(theta.size()), gr(1);
    const Eigen::VectorXd rho = Eigen::VectorXd::Constant(1, 0.3);
    const double other = Maml<FirstOrder, FixedLr>({.innerSteps = 1}).metaGradient(first, theta, rho, span, g, gr, ws);
    CHECK(other != fo);
    CHECK(std::isfinite(so));
    CHECK(std::isfinite(rep));
  }
}

TEST_CASE("Maml: bad calls throw with the argument named", "[meta][errors]") {
  TanhModel model(TanhNet({4, 5, 1}), 2);
  Rng rng(1);
  const Eigen::VectorXd theta = model.initialParameters(rng);
  auto tasks = randomTasks<double>(2, 4, 4, 3, 3, 1, rng);
  const Maml<> maml;
  Eigen::VectorXd rho = Eigen::VectorXd::Constant(4, 1e-3), g(theta.size()), gr(4);
  MetaWorkspace<TanhModel> ws;
  const std::span<const TaskBatch<double>> span(tasks);
  Eigen::VectorXd shortRho(3);
  CHECK_THROWS_WITH(maml.metaGradient(model, theta, shortRho, span, g, gr, ws), Contains("size of `rates`"));
  CHECK_THROWS_AS(maml.metaGradient(model, theta, rho, std::span<const TaskBatch<double>>(), g, gr, ws), DimensionError);
  CHECK_THROWS_AS(Maml<>({.innerSteps = 0}), InvalidArgument);
  CHECK_THROWS_AS(PerTensorLr({.initial = -1.0, .positive = true}), InvalidArgument);
  auto wide = randomTasks<double>(1, 4, 4, 3, 4, 1, rng);
  CHECK_THROWS_WITH(maml.metaGradient(model, theta, rho, std::span<const TaskBatch<double>>(wide), g, gr, ws),
                    Contains("input width of the support set"));
}

TEST_CASE("TaskSet and MetaBatchSampler: disjoint support and query, T distinct tasks, round robin", "[meta]") {
  Rng rng(Catch::rngSeed() + 9);
  TaskSet set;
  for (int t = 0; t < 5; ++t) {
    auto cs = randomComparisons(20, 2, 2, 1, rng);
    for (auto& c : cs) c.first.task = c.second.task = t;
    cs[3].label = Label::Skipped;
    set.add("task" + std::to_string(t), std::move(cs));
  }
  CHECK(set.size() == 5);
  CHECK(set.labelled(0).size() == 19);
  MetaBatchSampler<float> sampler(set, {.tasksPerBatch = 3, .support = 8, .query = 6});
  std::vector<TaskBatch<float>> mb;
  for (int rep = 0; rep < 20; ++rep) {
    sampler.sample(rng, mb);
    REQUIRE(mb.size() == 3);
    CHECK(mb[0].task != mb[1].task);
    CHECK(mb[1].task != mb[2].task);
    CHECK(mb[0].task != mb[2].task);
    for (const auto& b : mb) {
      CHECK(b.support.pairs() == 8);
      CHECK(b.query.pairs() == 6);
      // Disjoint: no first-segment row block of the support appears in the query.
      for (Eigen::Index i = 0; i < 8; ++i)
        for (Eigen::Index j = 0; j < 6; ++j)
          CHECK_FALSE(b.support.inputs().middleRows(2 * i, 2) == b.query.inputs().middleRows(2 * j, 2));
    }
  }
  MetaBatchSampler<float> rr(set, {.tasksPerBatch = 2, .support = 4, .query = 4, .roundRobin = true});
  std::vector<std::size_t> seen;
  for (int rep = 0; rep < 3; ++rep) {
    rr.sample(rng, mb);
    for (const auto& b : mb) seen.push_back(b.task);
  }
  CHECK(seen == std::vector<std::size_t>{0, 1, 2, 3, 4, 0});
  CHECK_THROWS_WITH(MetaBatchSampler<float>(set, {.tasksPerBatch = 2, .support = 10, .query = 10}),
                    Contains("labelled comparisons of task `task0`"));
  CHECK_THROWS_AS(MetaBatchSampler<float>(set, {.tasksPerBatch = 6}), InvalidArgument);
  CHECK_THROWS_AS(set.add("bad", randomComparisons(3, 3, 2, 1, rng)), DimensionError);
}

namespace {
using SmallNet = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>;
using SmallModel = RewardModel<SmallNet>;

TaskSet randomTaskSet(int tasks, int perTask, Rng& rng) {
  TaskSet set;
  for (int t = 0; t < tasks; ++t) {
    std::string name = std::to_string(t);  // "t" + std::string trips GCC 12's -Wrestrict when inlined
    name.insert(name.begin(), 't');
    set.add(std::move(name), randomComparisons(perTask, 3, 3, 1, rng));
  }
  return set;
}

MetaTrainer<SmallModel> smallTrainer(int threads = 1, bool keepBest = true) {
  return MetaTrainer<SmallModel>(SmallModel(SmallNet({4, 8, 1}), 2), Maml<>({.innerSteps = 2}),
                                 {.outerSteps = 6,
                                  .evalEvery = 3,
                                  .validationBatches = 2,
                                  .batches = {.tasksPerBatch = 2, .support = 4, .query = 4},
                                  .outer = {.learningRate = 1e-2},
                                  .threads = threads,
                                  .keepBest = keepBest});
}
}  // namespace

TEST_CASE("MetaTrainer: training validates, reports, keeps the best and is thread-count independent", "[meta]") {
  Rng data(Catch::rngSeed() + 10);
  const TaskSet train = randomTaskSet(4, 12, data), valid = randomTaskSet(2, 12, data);
  struct Counter {
    int steps = 0, validations = 0;
    void onOuterStep(const MetaTrainer<SmallModel>&, std::int64_t, double loss) {
      ++steps;
      CHECK(std::isfinite(loss));
    }
    bool onValidation(const MetaTrainer<SmallModel>&, std::int64_t, const ValidationReport& r) {
      ++validations;
      CHECK(r.tasks == 4);
      CHECK(r.postAdaptQueryAccuracy >= 0.0);
      CHECK(r.postAdaptQueryAccuracy <= 1.0);
      return false;
    }
  } counter;
  auto t1 = smallTrainer(1), t2 = smallTrainer(2);
  Rng r1(42), r2(42);
  t1.initialize(r1);
  t2.initialize(r2);
  const Eigen::VectorXf rates0 = t1.innerRates();
  CHECK(rates0.size() == 4);
  CHECK(rates0.isConstant(1e-3f));
  const auto rep1 = t1.train(train, valid, r1, counter);
  const auto rep2 = t2.train(train, valid, r2);
  CHECK(counter.steps == 6);
  CHECK(counter.validations == 3);  // before, after 3, after 6
  CHECK(rep1.steps == 6);
  REQUIRE(rep1.validations.size() == 3);
  double best = 1e300;
  for (const auto& v : rep1.validations) best = std::min(best, v.report.outerLoss);
  CHECK(rep1.best.outerLoss == best);
  CHECK(t1.parameters().cwiseEqual(t2.parameters()).all());
  CHECK(t1.rateParameters().cwiseEqual(t2.rateParameters()).all());
  // Without keepBest the trainer ends at the last step; the rates were learned.
  auto t3 = smallTrainer(1, false);
  Rng r3(42);
  t3.initialize(r3);
  const auto rep4 = t3.train(train, valid, r3);
  CHECK((t3.rateParameters().array() - 1e-3f).abs().maxCoeff() > 1e-3f);
  if (rep1.bestStep == 6) CHECK(t1.parameters().cwiseEqual(t3.parameters()).all());
  CHECK(rep4.validations.size() == 3);
  CHECK(t1.outerSteps() == 6);
  struct Stop {
    bool onOuterStep(const MetaTrainer<SmallModel>&, std::int64_t, double) { return true; }
  };
  const auto rep3 = t1.train(train, valid, r1, Stop{});
  CHECK(rep3.steps == 1);
  CHECK(rep3.stoppedByCallback);
}

TEST_CASE("MetaTrainer: a train() call resumed from the state after any outer step ends bit-identically",
          "[meta][resume]") {
  Rng data(Catch::rngSeed() + 12);
  const TaskSet train = randomTaskSet(3, 12, data), valid = randomTaskSet(2, 12, data);
  // Every step's state through its bytes, and the trainer's checkpoint of the same moment.
  struct Saver {
    std::vector<std::string> states;
    std::vector<MetaCheckpoint<float>> checkpoints;
    void onResumePoint(const MetaTrainer<SmallModel>& t, const MetaTrainState<float>& st) {
      BinaryWriter w;
      st.save(w);
      states.push_back(w.bytes());
      checkpoints.push_back(t.checkpoint());
    }
  };
  for (const bool roundRobin : {false, true}) {
    CAPTURE(roundRobin);
    auto options = smallTrainer().options();
    options.batches.roundRobin = roundRobin;  // its position is part of the state
    auto make = [&] { return MetaTrainer<SmallModel>(SmallModel(SmallNet({4, 8, 1}), 2), Maml<>({.innerSteps = 2}), options); };
    auto a = make();
    Rng ra(7);
    a.initialize(ra);
    Saver saver;
    const MetaTrainReport ra1 = a.train(train, valid, ra, saver);
    REQUIRE(saver.states.size() == 6);
    for (std::size_t k = 0; k < saver.states.size(); ++k) {
      CAPTURE(k);
      auto b = make();
      b.restore(saver.checkpoints[k]);
      MetaTrainState<float> st;
      BinaryReader r(saver.states[k], "state");
      st.load(r);
      r.expectEnd();
      CHECK(st.done == static_cast<std::int64_t>(k + 1));
      Rng rb(99);  // any stream: the state sets it
      const MetaTrainReport rb1 = b.resumeTraining(st, train, valid, rb);
      CHECK(b.parameters().cwiseEqual(a.parameters()).all());
      CHECK(b.rateParameters().cwiseEqual(a.rateParameters()).all());
      CHECK(b.optimizer().secondMoment().cwiseEqual(a.optimizer().secondMoment()).all());
      CHECK(b.outerSteps() == a.outerSteps());
      CHECK(rb1.steps == ra1.steps);
      CHECK(rb1.bestStep == ra1.bestStep);
      CHECK(rb1.best.outerLoss == ra1.best.outerLoss);
      CHECK(rb1.validations.size() == ra1.validations.size());
      CHECK(rb1.lastOuterLoss == ra1.lastOuterLoss);
      CHECK(rb == ra);
    }
  }
  auto t = smallTrainer();
  Rng r(1);
  t.initialize(r);
  MetaTrainState<float> bad;
  bad.done = 7;
  CHECK_THROWS_WITH(t.resumeTraining(bad, train, valid, r), Contains("outer steps done in the state"));
  bad.done = 2;
  bad.bestTheta.setZero(3);
  CHECK_THROWS_WITH(t.resumeTraining(bad, train, valid, r), Contains("best parameters"));
  bad.bestTheta.resize(0);
  bad.startRng = "not a generator";
  CHECK_THROWS_AS(t.resumeTraining(bad, train, valid, r), FormatError);
}

namespace {
std::string readAll(const std::filesystem::path& p) { return readFile(p); }
void writeAll(const std::filesystem::path& p, const std::string& s) {
  std::ofstream(p, std::ios::binary).write(s.data(), static_cast<std::streamsize>(s.size()));
}
std::string withCrc(std::string body) {  // recomputes the trailing CRC of a patched file
  body.resize(body.size() - 4);
  const std::uint32_t crc = detail::crc32(body.data(), body.size());
  body.append(reinterpret_cast<const char*>(&crc), 4);
  return body;
}
}  // namespace

TEST_CASE("MetaTrainer checkpoints: round trip continues bit-identically", "[meta][checkpoint]") {
  const auto dir = std::filesystem::temp_directory_path() / ("metapref_meta_ckpt_" + std::to_string(Catch::rngSeed()));
  std::filesystem::create_directories(dir);
  const auto path = dir / "meta.ckpt";
  Rng data(Catch::rngSeed() + 11);
  const TaskSet train = randomTaskSet(3, 12, data);
  auto a = smallTrainer();
  Rng r(5);
  a.initialize(r);
  a.train(train, TaskSet{}, r);
  a.save(path);
  auto b = smallTrainer();
  b.load(path);
  const Eigen::VectorXf saved = b.parameters();
  CHECK(b.parameters().cwiseEqual(a.parameters()).all());
  CHECK(b.rateParameters().cwiseEqual(a.rateParameters()).all());
  CHECK(b.outerSteps() == a.outerSteps());
  CHECK(b.optimizer().steps() == a.optimizer().steps());
  CHECK(b.optimizer().secondMoment().cwiseEqual(a.optimizer().secondMoment()).all());
  MetaBatchSampler<float> sampler(train, {.tasksPerBatch = 2, .support = 4, .query = 4});
  std::vector<TaskBatch<float>> mb;
  sampler.sample(r, mb);
  CHECK(a.step(mb) == b.step(mb));
  CHECK(b.parameters().cwiseEqual(a.parameters()).all());
  CHECK(b.rateParameters().cwiseEqual(a.rateParameters()).all());
  // Init reads the meta-learned start from the same file.
  auto init = ContinualAdam<SmallModel>::fromCheckpoint(SmallModel(SmallNet({4, 8, 1}), 2), path);
  CHECK(init.parameters().cwiseEqual(saved).all());
  // The adapter reads the same file.
  auto adapter = FewShotAdapter<SmallModel>::fromCheckpoint(SmallModel(SmallNet({4, 8, 1}), 2), path);
  CHECK(adapter.metaParameters().size() == a.parameters().size());
  CHECK_THROWS_WITH(FewShotAdapter<SmallModel>::fromCheckpoint(SmallModel(SmallNet({4, 9, 1}), 2), path),
                    Contains("layer sizes"));
  std::filesystem::remove_all(dir);
}

TEST_CASE("Meta checkpoints record their task family; version-1 files still load", "[meta][checkpoint]") {
  const auto dir = std::filesystem::temp_directory_path() / ("metapref_meta_family_" + std::to_string(Catch::rngSeed()));
  std::filesystem::create_directories(dir);
  const auto v2 = dir / "v2.ckpt", v1 = dir / "v1.ckpt";
  Rng data(Catch::rngSeed() + 13);
  const TaskSet train = randomTaskSet(3, 12, data);
  auto a = smallTrainer();
  Rng r(9);
  a.initialize(r);
  a.train(train, TaskSet{}, r);
  MetaCheckpoint<float> c = a.checkpoint();
  CHECK(c.taskFamily.empty());
  c.taskFamily = "cheetah_velocity";
  saveMetaCheckpoint(v2, c);
  const MetaCheckpoint<float> back = loadMetaCheckpoint<float>(v2);
  CHECK(back.taskFamily == "cheetah_velocity");
  CHECK(back.theta.cwiseEqual(c.theta).all());
  CHECK(back.rates.cwiseEqual(c.rates).all());
  CHECK(back.outerSteps == c.outerSteps);
  CHECK(back.architecture.sizes == c.architecture.sizes);
  const std::string bytes = readAll(v2);
  std::uint32_t version = 0;
  std::memcpy(&version, bytes.data() + 8, 4);
  CHECK(version == metaCheckpointVersion);

  // The same file in format version 1: no family string (u32 length + bytes after the header).
  const std::size_t header = 8 + 4 + 8, family = 4 + c.taskFamily.size();
  std::string old = bytes.substr(0, header) + bytes.substr(header + family);
  const std::uint32_t one = 1;
  const std::uint64_t total = old.size();
  std::memcpy(old.data() + 8, &one, 4);
  std::memcpy(old.data() + 12, &total, 8);
  writeAll(v1, withCrc(old));
  const MetaCheckpoint<float> legacy = loadMetaCheckpoint<float>(v1);
  CHECK(legacy.taskFamily.empty());
  CHECK(legacy.theta.cwiseEqual(c.theta).all());
  CHECK(legacy.rates.cwiseEqual(c.rates).all());
  CHECK(legacy.optimizer.steps() == c.optimizer.steps());
  auto b = smallTrainer();
  b.load(v1);  // the trainer reads either version
  CHECK(b.parameters().cwiseEqual(a.parameters()).all());

  // The family check: a mismatch throws FormatError naming both; unknown (empty) passes.
  CHECK_NOTHROW(checkTaskFamily("here", "cheetah_velocity", back.taskFamily));
  CHECK_NOTHROW(checkTaskFamily("here", "panda_push", legacy.taskFamily));
  CHECK_THROWS_AS(checkTaskFamily("here", "panda_push", back.taskFamily), FormatError);
  CHECK_THROWS_WITH(checkTaskFamily("here", "panda_push", back.taskFamily),
                    "here: other task family, expected panda_push, got cheetah_velocity");
  // A damaged family string is caught like any other field (length beyond the file).
  std::string bad = bytes;
  const std::uint32_t huge = 1u << 30;
  std::memcpy(bad.data() + header, &huge, 4);
  writeAll(v1, withCrc(bad));
  CHECK_THROWS_AS(loadMetaCheckpoint<float>(v1), FormatError);
  std::filesystem::remove_all(dir);
}

TEST_CASE("MetaTrainer checkpoints: every corruption throws FormatError and changes nothing", "[meta][checkpoint]") {
  const auto dir = std::filesystem::temp_directory_path() / ("metapref_meta_bad_" + std::to_string(Catch::rngSeed()));
  std::filesystem::create_directories(dir);
  const auto good = dir / "good.ckpt", bad = dir / "bad.ckpt";
  Rng r(6);
  auto src = smallTrainer();
  src.initialize(r);
  src.save(good);
  const std::string bytes = readAll(good);

  auto target = smallTrainer();
  Rng r2(7);
  target.initialize(r2);
  const Eigen::VectorXf theta0 = target.parameters(), rho0 = target.rateParameters();
  const auto steps0 = target.outerSteps();
  auto expectRejected = [&](const std::string& file, const std::string& message) {
    writeAll(bad, file);
    CHECK_THROWS_AS(target.load(bad), FormatError);
    CHECK_THROWS_WITH(target.load(bad), Contains(message));
    CHECK(target.parameters().cwiseEqual(theta0).all());
    CHECK(target.rateParameters().cwiseEqual(rho0).all());
    CHECK(target.outerSteps() == steps0);
  };
  SECTION("truncated") {
    expectRejected(bytes.substr(0, bytes.size() - 9), "file truncated");
    expectRejected(bytes.substr(0, 10), "file truncated (header)");
    expectRejected(bytes.substr(0, 3), "bad magic");
  }
  SECTION("corrupted") {
    std::string c = bytes;
    c[c.size() / 2] = static_cast<char>(c[c.size() / 2] ^ 0x5A);
    expectRejected(c, "checksum mismatch");
    std::string m = bytes;
    m[0] = 'X';
    expectRejected(m, "bad magic");
    expectRejected(bytes + "xx", "trailing bytes");
  }
  SECTION("other version") {
    std::string v = bytes;
    const std::uint32_t three = 3;
    std::memcpy(v.data() + 8, &three, 4);
    expectRejected(withCrc(v), "unsupported checkpoint format version, expected 1..2, got 3");
    const std::uint32_t zero = 0;
    std::memcpy(v.data() + 8, &zero, 4);
    expectRejected(withCrc(v), "unsupported checkpoint format version, expected 1..2, got 0");
  }
  SECTION("other architecture") {
    auto save = [&](auto trainer) {
      Rng rr(8);
      trainer.initialize(rr);
      trainer.save(bad);
      CHECK_THROWS_AS(target.load(bad), FormatError);
      CHECK(target.parameters().cwiseEqual(theta0).all());
      CHECK(target.rateParameters().cwiseEqual(rho0).all());
    };
    save(MetaTrainer<SmallModel>(SmallModel(SmallNet({4, 9, 1}), 2), Maml<>({.innerSteps = 2})));
    CHECK_THROWS_WITH(target.load(bad), Contains("other architecture: layer sizes, expected [4, 8, 1], got [4, 9, 1]"));
    save(MetaTrainer<SmallModel>(SmallModel(SmallNet({4, 8, 1}), 3), Maml<>({.innerSteps = 2})));
    CHECK_THROWS_WITH(target.load(bad), Contains("ensemble size"));
    save(MetaTrainer<SmallModel>(SmallModel(SmallNet({4, 8, 1}, nn::LeakyReLU{0.2}), 2), Maml<>({.innerSteps = 2})));
    CHECK_THROWS_WITH(target.load(bad), Contains("hidden activation slope"));
    using TanhF = nn::Mlp<float, nn::Tanh, nn::Tanh>;
    save(MetaTrainer<RewardModel<TanhF>>(RewardModel<TanhF>(TanhF({4, 8, 1}), 2), Maml<>({.innerSteps = 2})));
    CHECK_THROWS_WITH(target.load(bad), Contains("hidden activation"));
    using Dbl = nn::Mlp<double, nn::LeakyReLU, nn::Tanh>;
    save(MetaTrainer<RewardModel<Dbl>>(RewardModel<Dbl>(Dbl({4, 8, 1}), 2), Maml<>({.innerSteps = 2})));
    CHECK_THROWS_WITH(target.load(bad), Contains("scalar type, expected float, got double"));
    save(MetaTrainer<SmallModel>(SmallModel(SmallNet({4, 8, 1}), 2), Maml<>({.innerSteps = 3})));
    CHECK_THROWS_WITH(target.load(bad), Contains("inner steps"));
    save(MetaTrainer<SmallModel, Maml<SecondOrder, PerParameterLr>>(SmallModel(SmallNet({4, 8, 1}), 2),
                                                                   Maml<SecondOrder, PerParameterLr>({.innerSteps = 2})));
    CHECK_THROWS_WITH(target.load(bad), Contains("inner learning-rate policy"));
    save(MetaTrainer<SmallModel, Maml<FirstOrder>>(SmallModel(SmallNet({4, 8, 1}), 2), Maml<FirstOrder>({.innerSteps = 2})));
    CHECK_THROWS_WITH(target.load(bad), Contains("meta-learner"));
  }
  SECTION("missing file") { CHECK_THROWS_AS(target.load(dir / "nope.ckpt"), IoError); }
  std::filesystem::remove_all(dir);
}
