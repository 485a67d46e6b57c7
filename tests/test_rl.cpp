// Tests of the RL agent: replay ring and segments, SAC gradients against central finite
// differences (double), the squashed-Gaussian log-prob, targets, Polyak cadence, temperature,
// determinism across seeds and threads, checkpoint continuation, the running standard deviation,
// the state-entropy reward, learned-reward sources, and SAC learning a small control task.
// Allocation accounting for the "an update allocates nothing" test: Eigen's own malloc check
// (EIGEN_RUNTIME_NO_MALLOC, reported through a counting eigen_assert so that it works in
// Release) and a counting global operator new for the standard containers.
#include <atomic>
#include <cstdlib>
#include <new>
namespace alloc_count {
inline std::atomic<long> eigenAssertFailures{0};
inline std::atomic<long> newCalls{0};
inline std::atomic<bool> counting{false};
}  // namespace alloc_count
#define EIGEN_RUNTIME_NO_MALLOC
#define eigen_assert(x)                                     \
  do {                                                      \
    if (!(x)) alloc_count::eigenAssertFailures.fetch_add(1); \
  } while (false)

// AddressSanitizer owns operator new itself (replacing it there breaks its bookkeeping), so the
// sanitizer build counts only Eigen's allocations.
#if defined(__SANITIZE_ADDRESS__)
#define METAPREF_TEST_COUNT_NEW 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define METAPREF_TEST_COUNT_NEW 0
#endif
#endif
#ifndef METAPREF_TEST_COUNT_NEW
#define METAPREF_TEST_COUNT_NEW 1
#endif
#if METAPREF_TEST_COUNT_NEW
void* operator new(std::size_t n) {
  if (alloc_count::counting.load()) alloc_count::newCalls.fetch_add(1);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"  // new above is malloc: free is right
#endif
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
#endif

#include <catch2/catch.hpp>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <set>

#include <metapref/preference.hpp>
#include <metapref/rl.hpp>

#include "test_support.hpp"

using namespace metapref;
using Catch::Matchers::Contains;

// Both the exception type and its message (Catch2 v2 has no single macro for the pair).
#define CHECK_THROWS_WITH_AS(expr, matcher, type) \
  do {                                            \
    CHECK_THROWS_AS(expr, type);                  \
    CHECK_THROWS_WITH(expr, matcher);             \
  } while (false)

namespace {

std::filesystem::path tempPath(const std::string& name) {
  return std::filesystem::temp_directory_path() / ("metapref_test_rl_" + name);
}

// Adds one transition whose observation is (t, -t) so that rows identify their global index.
template <class S>
void addIndexed(rl::ReplayBuffer<S>& b, double t, bool terminated = false, bool truncated = false) {
  Eigen::Vector2d o(t, -t), n(t + 0.5, -t - 0.5);
  Eigen::VectorXd a = Eigen::VectorXd::Constant(1, t / 100.0);
  b.add(o, a, 10.0 * t, n, terminated, truncated);
}

// A random batch for obs width d and action width A.
template <class S>
rl::TransitionBatch<S> randomBatch(Eigen::Index n, Eigen::Index d, Eigen::Index A, Rng& rng) {
  rl::TransitionBatch<S> b;
  b.resize(n, d, A);
  b.observations = test::randomMatrix(n, d, rng).cast<S>();
  b.nextObservations = test::randomMatrix(n, d, rng).cast<S>();
  b.actions = (0.9 * test::randomMatrix(n, A, rng).array().tanh()).matrix().cast<S>();
  b.envRewards = test::randomMatrix(n, 1, rng).col(0).cast<S>();
  b.rewards = b.envRewards;
  for (Eigen::Index i = 0; i < n; ++i) {
    b.terminated(i) = S(i % 3 == 0 ? 1 : 0);
    b.truncated(i) = S(i % 3 == 1 ? 1 : 0);
    b.indices[static_cast<std::size_t>(i)] = i;
  }
  return b;
}

rl::Sac<double>::Options tinyOptions() {
  rl::Sac<double>::Options o;
  o.hidden = {6, 5};
  o.batchSize = 7;
  return o;
}

// A 1-D point on [-1, 1]: x' = clip(x + 0.25 a), reward -|x'|, 15 steps (truncated), start
// uniform in [-1, 1].  The best return from x is -sum_k max(|x| - 0.25 k, 0), -0.44 on average;
// standing still returns -15 |x|, -7.5 on average.
struct PointLine {
  double x = 0.0;
  int t = 0;
  static constexpr int horizon = 15;
  double reset(Rng& rng) {
    x = uniform(rng, -1.0, 1.0);
    t = 0;
    return x;
  }
  double step(double a, double& reward, bool& truncated) {
    a = std::clamp(a, -1.0, 1.0);
    x = std::clamp(x + 0.25 * a, -1.0, 1.0);
    reward = -std::abs(x);
    truncated = ++t >= horizon;
    return x;
  }
};

}  // namespace

// ---------------------------------------------------------------- replay buffer

TEST_CASE("ReplayBuffer: the ring wraps around and keeps the newest transitions", "[rl][replay]") {
  rl::ReplayBuffer<double> b(2, 1, {.capacity = 5});
  CHECK(b.empty());
  for (int t = 0; t < 12; ++t) addIndexed(b, t);
  CHECK(b.size() == 5);
  CHECK(b.totalAdded() == 12);
  CHECK(b.oldest() == 7);
  CHECK_FALSE(b.holds(6));
  CHECK(b.holds(7));
  CHECK(b.holds(11));
  CHECK_FALSE(b.holds(12));
  CHECK(b.slot(11) == 1);
  CHECK(b.rewardAt(9) == 90.0);
  CHECK_THROWS_AS(b.rewardAt(3), InvalidArgument);

  Rng rng(7);
  rl::TransitionBatch<double> batch;
  std::set<std::int64_t> seen;
  for (int rep = 0; rep < 20; ++rep) {
    b.sample(16, rng, batch);
    REQUIRE(batch.size() == 16);
    for (Eigen::Index i = 0; i < 16; ++i) {
      const auto t = batch.indices[static_cast<std::size_t>(i)];
      REQUIRE(b.holds(t));
      CHECK(batch.observations(i, 0) == static_cast<double>(t));
      CHECK(batch.observations(i, 1) == -static_cast<double>(t));
      CHECK(batch.nextObservations(i, 0) == t + 0.5);
      CHECK(batch.actions(i, 0) == Approx(t / 100.0));
      CHECK(batch.envRewards(i) == 10.0 * t);
      CHECK(batch.rewards(i) == 10.0 * t);
      seen.insert(t);
    }
  }
  CHECK(seen == std::set<std::int64_t>{7, 8, 9, 10, 11});

  // Same seed, same draws.
  Rng r1(3), r2(3);
  rl::TransitionBatch<double> b1, b2;
  b.sample(9, r1, b1);
  b.sample(9, r2, b2);
  CHECK(b1.indices == b2.indices);
}

TEST_CASE("ReplayBuffer: bad input is rejected with the argument named", "[rl][replay]") {
  CHECK_THROWS_WITH_AS((rl::ReplayBuffer<float>(2, 1, {.capacity = 0})), Contains("capacity"), InvalidArgument);
  rl::ReplayBuffer<float> b(2, 1, {.capacity = 4});
  rl::TransitionBatch<float> batch;
  Rng rng(1);
  CHECK_THROWS_WITH_AS(b.sample(4, rng, batch), Contains("transitions in the buffer"), InvalidArgument);
  CHECK_THROWS_WITH_AS(b.add(Eigen::Vector3d::Zero(), Eigen::VectorXd::Zero(1), 0.0, Eigen::Vector2d::Zero(), false, false),
                       Contains("size of `observation`, expected 2, got 3"), DimensionError);
  CHECK_THROWS_AS(b.add(Eigen::Vector2d(NAN, 0), Eigen::VectorXd::Zero(1), 0.0, Eigen::Vector2d::Zero(), false, false),
                  NonFiniteError);
  CHECK(b.empty());
}

TEST_CASE("ReplayBuffer: segments never cross an episode end or the write head", "[rl][replay][segment]") {
  rl::ReplayBuffer<double> b(2, 1, {.capacity = 11});
  // Episodes: [0..3] terminated at 3, [4..6] truncated at 6, [7..8] abandoned (endEpisode),
  // [9..13] still running (the ring wraps: capacity 11 holds 3..13).
  for (int t = 0; t < 14; ++t) {
    addIndexed(b, t, t == 3, t == 6);
    if (t == 8) b.endEpisode();
  }
  b.endEpisode();  // the running episode ends too; a second call changes nothing
  b.endEpisode();
  addIndexed(b, 14);
  REQUIRE(b.oldest() == 4);
  auto episodeOfIndex = [](std::int64_t t) { return t <= 3 ? 0 : t <= 6 ? 1 : t <= 8 ? 2 : t <= 13 ? 3 : 4; };
  for (std::int64_t t = b.oldest(); t < b.totalAdded(); ++t) CHECK(b.episodeOf(t) == episodeOfIndex(t));
  CHECK(b.truncatedAt(6));
  CHECK_FALSE(b.terminatedAt(6));

  const Eigen::Index k = 3;
  for (std::int64_t t = -2; t < 18; ++t) {
    bool expected = t >= b.oldest() && t + k <= b.totalAdded();
    for (std::int64_t j = t; expected && j < t + k; ++j) expected = episodeOfIndex(j) == episodeOfIndex(t);
    INFO("start " << t);
    CHECK(b.segmentFits(t, k) == expected);
  }
  CHECK_THROWS_WITH_AS(b.segment(5, 3), Contains("crosses an episode end"), InvalidArgument);

  const Segment s = b.segment(9, 4);
  CHECK(s.start == 9);
  CHECK(s.length() == 4);
  REQUIRE(s.hasRewards());
  for (Eigen::Index j = 0; j < 4; ++j) {
    CHECK(s.observations(j, 0) == 9.0 + j);
    CHECK(s.actions(j, 0) == Approx((9.0 + j) / 100.0));
    CHECK(s.rewards(j) == 10.0 * (9.0 + j));
  }

  Rng rng(11);
  std::set<std::int64_t> starts;
  for (int rep = 0; rep < 400; ++rep) {
    const Segment r = b.randomSegment(k, rng);
    REQUIRE(b.segmentFits(r.start, k));
    for (Eigen::Index j = 0; j < k; ++j) CHECK(episodeOfIndex(static_cast<std::int64_t>(r.observations(j, 0))) == episodeOfIndex(r.start));
    starts.insert(r.start);
  }
  // Fitting starts with k = 3: 4 (episode 1), 9..11 (episode 3); nothing else.
  CHECK(starts == std::set<std::int64_t>{4, 9, 10, 11});
  CHECK_THROWS_WITH_AS(b.randomSegment(6, rng), Contains("segments of length 6"), InvalidArgument);
  CHECK_THROWS_AS(b.randomSegment(12, rng), InvalidArgument);
}

TEST_CASE("ReplayBuffer: save and load give the same buffer; damage is detected", "[rl][replay][io]") {
  rl::ReplayBuffer<float> b(2, 1, {.capacity = 6});
  for (int t = 0; t < 9; ++t) addIndexed(b, t, t == 4, false);
  b.setLearnedReward(b.slot(7), 3.5f);
  const auto path = tempPath("buffer.bin");
  b.save(path);
  rl::ReplayBuffer<float> c(2, 1, {.capacity = 6});
  c.load(path);
  CHECK(c.totalAdded() == 9);
  CHECK(c.oldest() == 3);
  for (std::int64_t t = 3; t < 9; ++t) {
    CHECK(c.episodeOf(t) == b.episodeOf(t));
    CHECK(c.rewardAt(t) == b.rewardAt(t));
    CHECK(c.observations().row(c.slot(t)) == b.observations().row(b.slot(t)));
  }
  CHECK(c.learnedValid(c.slot(7)));
  CHECK(c.learnedRewards()(c.slot(7)) == 3.5f);
  // The continuation is identical.
  addIndexed(b, 9);
  addIndexed(c, 9);
  Rng r1(5), r2(5);
  CHECK(b.randomSegmentStart(3, r1) == c.randomSegmentStart(3, r2));

  std::string bytes = readFile(path);
  bytes[bytes.size() / 2] ^= 0x40;
  writeFileAtomically(path, bytes);
  CHECK_THROWS_WITH_AS(c.load(path), Contains("checksum"), FormatError);
  rl::ReplayBuffer<float> other(3, 1, {.capacity = 6});
  b.save(path);
  CHECK_THROWS_WITH_AS(other.load(path), Contains("observation width"), FormatError);
  std::filesystem::remove(path);
}

// ---------------------------------------------------------------- SAC maths

TEST_CASE("Sac: critic-loss gradient matches central finite differences (double)", "[rl][sac][gradient]") {
  Rng rng(21);
  rl::Sac<double> sac(3, 2, tinyOptions(), rng);
  sac.setLogAlpha(std::log(0.3));
  auto batch = randomBatch<double>(7, 3, 2, rng);
  // Targets differ from the critics so that the gradient is not trivially zero.
  sac.targetParameters() += 0.1 * test::randomMatrix(sac.targetParameters().size(), 1, rng).col(0);
  const Eigen::MatrixXd noise = test::randomMatrix(7, 2, rng);
  Eigen::VectorXd g;
  sac.criticLoss(batch, noise, &g);
  const Eigen::VectorXd theta0 = sac.criticParameters();
  const Eigen::VectorXd gfd = test::finiteDifferenceGradient(
      [&](const Eigen::VectorXd& th) {
        sac.criticParameters() = th;
        return sac.criticLoss(batch, noise);
      },
      theta0);
  sac.criticParameters() = theta0;
  INFO("relative error " << test::relativeError(g, gfd));
  CHECK(g.norm() > 1e-3);
  CHECK(test::relativeError(g, gfd) < 1e-6);
}

TEST_CASE("Sac: actor-loss gradient through the critics matches central finite differences (double)",
          "[rl][sac][gradient]") {
  Rng rng(22);
  rl::Sac<double> sac(3, 2, tinyOptions(), rng);
  sac.setLogAlpha(std::log(0.7));
  // Widen the log-std range used so that both the mean and the log-std paths carry gradient.
  sac.actorParameters() *= 1.5;
  auto batch = randomBatch<double>(7, 3, 2, rng);
  const Eigen::MatrixXd noise = test::randomMatrix(7, 2, rng);
  Eigen::VectorXd g;
  sac.actorLoss(batch, noise, &g);
  const Eigen::VectorXd theta0 = sac.actorParameters();
  const Eigen::VectorXd gfd = test::finiteDifferenceGradient(
      [&](const Eigen::VectorXd& th) {
        sac.actorParameters() = th;
        return sac.actorLoss(batch, noise);
      },
      theta0);
  sac.actorParameters() = theta0;
  INFO("relative error " << test::relativeError(g, gfd));
  CHECK(g.norm() > 1e-3);
  CHECK(test::relativeError(g, gfd) < 1e-6);
}

TEST_CASE("Sac: log-prob of the tanh-squashed Gaussian equals a direct computation", "[rl][sac]") {
  Rng rng(23);
  auto o = tinyOptions();
  rl::Sac<double> sac(3, 2, o, rng);
  sac.actorParameters() *= 2.0;
  const Eigen::MatrixXd obs = test::randomMatrix(9, 3, rng);
  const Eigen::MatrixXd noise = test::randomMatrix(9, 2, rng);
  Eigen::MatrixXd a, mean, logStd;
  Eigen::VectorXd logPi;
  sac.sample(obs, noise, a, logPi);
  sac.policy(obs, mean, logStd);
  for (Eigen::Index i = 0; i < 9; ++i) {
    double direct = 0.0;
    for (Eigen::Index j = 0; j < 2; ++j) {
      CHECK(logStd(i, j) >= -5.0);
      CHECK(logStd(i, j) <= 2.0);
      const double sigma = std::exp(logStd(i, j));
      const double u = mean(i, j) + sigma * noise(i, j);
      CHECK(a(i, j) == Approx(std::tanh(u)).margin(1e-14));
      // log N(u; mu, sigma) - log(1 - tanh(u)^2), written naively.
      const double z = (u - mean(i, j)) / sigma;
      direct += -0.5 * z * z - std::log(sigma * std::sqrt(2.0 * std::numbers::pi)) - std::log(1.0 - std::tanh(u) * std::tanh(u));
    }
    CHECK(logPi(i) == Approx(direct).epsilon(1e-9).margin(1e-9));
  }
  // The evaluation action is tanh(mu).
  const Eigen::VectorXd e = sac.evaluate(obs.row(0).transpose());
  CHECK(e(0) == Approx(std::tanh(mean(0, 0))));
  CHECK(e(1) == Approx(std::tanh(mean(0, 1))));
  // Exploration actions lie in [-1, 1] and differ between draws.
  const Eigen::VectorXd x1 = sac.act(obs.row(0).transpose(), rng), x2 = sac.act(obs.row(0).transpose(), rng);
  CHECK(x1.cwiseAbs().maxCoeff() <= 1.0);
  CHECK((x1 - x2).norm() > 0.0);
}

TEST_CASE("Sac: the target stops at terminated and bootstraps through truncated", "[rl][sac]") {
  Rng rng(24);
  rl::Sac<double> sac(3, 2, tinyOptions(), rng);
  sac.setLogAlpha(std::log(0.2));
  auto batch = randomBatch<double>(6, 3, 2, rng);
  // Rows: 0 terminated, 1 truncated, 2 neither, 3 both, 4 neither, 5 truncated.
  batch.terminated << 1, 0, 0, 1, 0, 0;
  batch.truncated << 0, 1, 0, 1, 0, 1;
  const Eigen::MatrixXd noise = test::randomMatrix(6, 2, rng);
  sac.criticLoss(batch, noise);
  Eigen::MatrixXd aNext;
  Eigen::VectorXd logPiNext;
  sac.sample(batch.nextObservations, noise, aNext, logPiNext);
  const Eigen::MatrixXd Qt = sac.qValues(batch.nextObservations, aNext, true);
  const auto& y = sac.lastTargets();
  for (Eigen::Index i = 0; i < 6; ++i) {
    const double boot = Qt.row(i).minCoeff() - 0.2 * logPiNext(i);
    const double expected = batch.rewards(i) + (batch.terminated(i) > 0 ? 0.0 : 0.99 * boot);
    INFO("row " << i);
    CHECK(y(i) == Approx(expected).epsilon(1e-12));
    if (batch.terminated(i) > 0) CHECK(y(i) == batch.rewards(i));
    else CHECK(std::abs(y(i) - batch.rewards(i)) > 1e-6);
  }
}

TEST_CASE("Sac: targets move every second update by Polyak averaging", "[rl][sac]") {
  Rng rng(25);
  rl::Sac<double> sac(3, 2, tinyOptions(), rng);
  const auto batch = randomBatch<double>(7, 3, 2, rng);
  const Eigen::VectorXd target0 = sac.targetParameters();
  CHECK(target0 == sac.criticParameters());
  sac.update(batch, rng);
  CHECK(sac.targetParameters() == target0);          // update 1: no target step
  CHECK(sac.criticParameters() != target0);
  sac.update(batch, rng);
  const Eigen::VectorXd expected = 0.995 * target0 + 0.005 * sac.criticParameters();
  CHECK(test::relativeError(sac.targetParameters(), expected) < 1e-14);  // update 2: one step
  const Eigen::VectorXd target2 = sac.targetParameters();
  sac.update(batch, rng);
  CHECK(sac.targetParameters() == target2);          // update 3: none
  CHECK(sac.updates() == 3);
}

TEST_CASE("Sac: the temperature rises when the entropy is below target and falls when above", "[rl][sac]") {
  for (double targetEntropy : {50.0, -50.0}) {
    Rng rng(26);
    auto o = tinyOptions();
    o.targetEntropy = targetEntropy;
    rl::Sac<double> sac(3, 2, o, rng);
    CHECK(sac.alpha() == Approx(0.1));
    const auto batch = randomBatch<double>(7, 3, 2, rng);
    rl::SacStats st;
    for (int i = 0; i < 5; ++i) st = sac.update(batch, rng);
    INFO("target entropy " << targetEntropy << ", entropy " << st.entropy);
    if (targetEntropy > 0) CHECK(sac.alpha() > 0.1);
    else CHECK(sac.alpha() < 0.1);
  }
  Rng rng(27);
  auto o = tinyOptions();
  CHECK(rl::Sac<double>(3, 2, o, rng).targetEntropy() == -2.0);
  o.learnAlpha = false;
  rl::Sac<double> fixed(3, 2, o, rng);
  fixed.update(randomBatch<double>(7, 3, 2, rng), rng);
  CHECK(fixed.alpha() == Approx(0.1));
}

TEST_CASE("Sac: same seed gives bit-identical parameters; 1 and 2 threads agree", "[rl][sac][determinism]") {
  auto run = [](int threads, std::uint64_t seed) {
    Rng rng(seed);
    rl::Sac<float>::Options o;
    o.hidden = {32, 32};
    o.batchSize = 64;
    o.threads = threads;
    rl::Sac<float> sac(5, 2, o, rng);
    rl::ReplayBuffer<float> buffer(5, 2, {.capacity = 300});
    for (int t = 0; t < 300; ++t) {
      Eigen::VectorXd s = test::randomMatrix(5, 1, rng).col(0), s2 = test::randomMatrix(5, 1, rng).col(0);
      Eigen::VectorXd a = sac.act(s, rng);
      buffer.add(s, a, -s.norm(), s2, t % 50 == 49, t % 70 == 69);
    }
    rl::TrueReward reward;
    for (int i = 0; i < 20; ++i) sac.update(buffer, reward, rng);
    Eigen::VectorXf all(sac.actorParameters().size() + sac.criticParameters().size() + sac.targetParameters().size() + 1);
    all << sac.actorParameters(), sac.criticParameters(), sac.targetParameters(), static_cast<float>(sac.logAlpha());
    return all;
  };
  const Eigen::VectorXf a = run(1, 99), b = run(1, 99), c = run(2, 99), d = run(1, 100);
  CHECK(a == b);
  CHECK(a == c);
  CHECK(a != d);
}

TEST_CASE("Sac: save and restore continue bit-identically; damage is detected", "[rl][sac][io]") {
  Rng rng(31);
  rl::Sac<float>::Options o;
  o.hidden = {16, 16};
  o.batchSize = 32;
  rl::Sac<float> sac(4, 2, o, rng);
  rl::ReplayBuffer<float> buffer(4, 2, {.capacity = 200});
  for (int t = 0; t < 200; ++t) {
    Eigen::VectorXd s = test::randomMatrix(4, 1, rng).col(0);
    buffer.add(s, sac.act(s, rng), s(0), 0.9 * s, false, t % 40 == 39);
  }
  rl::TrueReward reward;
  for (int i = 0; i < 7; ++i) sac.update(buffer, reward, rng);
  const auto path = tempPath("sac.bin");
  sac.save(path);
  Rng saved = rng;
  for (int i = 0; i < 7; ++i) sac.update(buffer, reward, rng);

  Rng other(999);
  rl::Sac<float> restored(4, 2, o, other);
  restored.load(path);
  CHECK(restored.updates() == 7);
  for (int i = 0; i < 7; ++i) restored.update(buffer, reward, saved);
  CHECK(restored.actorParameters() == sac.actorParameters());
  CHECK(restored.criticParameters() == sac.criticParameters());
  CHECK(restored.targetParameters() == sac.targetParameters());
  CHECK(restored.logAlpha() == sac.logAlpha());
  CHECK(restored.updates() == 14);
  CHECK(restored.criticOptimizer().steps() == 14);

  auto o2 = o;
  o2.hidden = {16, 8};
  rl::Sac<float> mismatched(4, 2, o2, other);
  CHECK_THROWS_WITH_AS(mismatched.load(path), Contains("hidden width 1"), FormatError);
  std::string bytes = readFile(path);
  bytes[bytes.size() / 3] ^= 0x01;
  writeFileAtomically(path, bytes);
  CHECK_THROWS_WITH_AS(restored.load(path), Contains("checksum"), FormatError);
  CHECK(restored.updates() == 14);  // unchanged by the failed load
  std::filesystem::remove(path);
}

TEST_CASE("Sac: options are validated with the argument named", "[rl][sac]") {
  Rng rng(1);
  auto o = tinyOptions();
  o.tau = 0.0;
  CHECK_THROWS_WITH_AS(rl::Sac<double>(3, 2, o, rng), Contains("tau"), InvalidArgument);
  o = tinyOptions();
  o.logStdMax = -6;
  CHECK_THROWS_WITH_AS(rl::Sac<double>(3, 2, o, rng), Contains("logStdMax"), InvalidArgument);
  o = tinyOptions();
  o.threads = 0;
  CHECK_THROWS_WITH_AS(rl::Sac<double>(3, 2, o, rng), Contains("threads"), InvalidArgument);
  rl::Sac<double> sac(3, 2, tinyOptions(), rng);
  CHECK_THROWS_WITH_AS(sac.evaluate(Eigen::VectorXd::Zero(4)), Contains("size of `observation`, expected 3, got 4"),
                       DimensionError);
  auto batch = randomBatch<double>(5, 3, 2, rng);
  batch.rewards(2) = NAN;
  CHECK_THROWS_AS(sac.update(batch, rng), NonFiniteError);
}

TEST_CASE("Sac: resetCritic gives fresh critics, equal targets and a fresh critic optimiser", "[rl][sac]") {
  Rng rng(41);
  rl::Sac<double> sac(3, 2, tinyOptions(), rng);
  const auto batch = randomBatch<double>(7, 3, 2, rng);
  for (int i = 0; i < 3; ++i) sac.update(batch, rng);
  const Eigen::VectorXd before = sac.criticParameters(), actor = sac.actorParameters();
  sac.resetCritic(rng);
  CHECK(sac.criticParameters() != before);
  CHECK(sac.targetParameters() == sac.criticParameters());
  CHECK(sac.criticOptimizer().steps() == 0);
  CHECK(sac.actorParameters() == actor);
  CHECK(sac.actorOptimizer().steps() == 3);
}

TEST_CASE("Sac: an update allocates nothing once its workspaces are sized (one thread)", "[rl][sac]") {
  using Model = RewardModel<nn::Mlp<float, nn::LeakyReLU, nn::Tanh>>;
  Rng rng(45);
  rl::Sac<float>::Options o;
  o.hidden = {32, 32};
  o.batchSize = 64;
  rl::Sac<float> sac(3, 2, o, rng);
  rl::ReplayBuffer<float> buffer(3, 2, {.capacity = 500});
  for (int t = 0; t < 500; ++t) {
    Eigen::VectorXd s = test::randomMatrix(3, 1, rng).col(0);
    buffer.add(s, sac.act(s, rng), s(0), 0.5 * s, t % 37 == 0, t % 50 == 49);
  }
  const Model model(nn::Mlp<float, nn::LeakyReLU, nn::Tanh>({5, 16, 1}), 3);
  rl::LearnedReward<Model> learned(model, model.initialParameters(rng), {.scale = 2.0, .shift = -2.0});
  rl::TrueReward truth;
  auto countAllocations = [&](auto& source) {
    for (int i = 0; i < 2; ++i) sac.update(buffer, source, rng);  // sizes everything
    Eigen::internal::set_is_malloc_allowed(false);
    alloc_count::eigenAssertFailures = 0;
    alloc_count::newCalls = 0;
    alloc_count::counting = true;
    for (int i = 0; i < 5; ++i) sac.update(buffer, source, rng);
    alloc_count::counting = false;
    Eigen::internal::set_is_malloc_allowed(true);
    return alloc_count::eigenAssertFailures.load() + alloc_count::newCalls.load();
  };
  CHECK(countAllocations(truth) == 0);
  CHECK(countAllocations(learned) == 0);
  // The accounting itself works: a fresh matrix is caught.
  Eigen::internal::set_is_malloc_allowed(false);
  alloc_count::eigenAssertFailures = 0;
  { Eigen::MatrixXf m(10, 10); m.setZero(); }
  Eigen::internal::set_is_malloc_allowed(true);
  CHECK(alloc_count::eigenAssertFailures.load() > 0);
#if METAPREF_TEST_COUNT_NEW
  alloc_count::newCalls = 0;
  alloc_count::counting = true;
  { std::vector<int> v(10); v[3] = 1; }
  alloc_count::counting = false;
  CHECK(alloc_count::newCalls.load() > 0);
#endif
}

namespace {
// A reward source that writes a constant (to see that Sac::update trains on the source's rewards).
struct ConstantReward {
  float value = 7.0f;
  void fill(rl::ReplayBuffer<float>&, rl::TransitionBatch<float>& batch, Rng&) const { batch.rewards.setConstant(value); }
};
static_assert(rl::RewardSource<ConstantReward, float>);
static_assert(rl::RewardSource<rl::TrueReward, float>);
static_assert(rl::RewardSource<rl::StateEntropyReward, float>);
static_assert(!rl::RewardSource<int, float>);
}  // namespace

TEST_CASE("Sac: update(buffer, source) trains on the source's rewards (constant, state entropy)", "[rl][sac]") {
  Rng rng(46);
  rl::Sac<float>::Options o;
  o.hidden = {16};
  o.batchSize = 32;
  rl::Sac<float> sac(3, 2, o, rng);
  rl::ReplayBuffer<float> buffer(3, 2, {.capacity = 100});
  for (int t = 0; t < 100; ++t) {
    Eigen::VectorXd s = test::randomMatrix(3, 1, rng).col(0);
    buffer.add(s, sac.act(s, rng), -1.0, s, true, false);  // every transition terminal: y = r
  }
  ConstantReward constant;
  sac.update(buffer, constant, rng);
  CHECK(sac.lastTargets().minCoeff() == 7.0f);
  CHECK(sac.lastTargets().maxCoeff() == 7.0f);
  rl::StateEntropyReward entropy({.k = 5, .candidates = 50});
  sac.update(buffer, entropy, rng);
  CHECK(sac.lastTargets().minCoeff() >= 0.0f);  // distances over a standard deviation
  CHECK(sac.lastTargets().maxCoeff() > 0.0f);
  CHECK(entropy.statistics().count() == 32.0);
  rl::TrueReward truth;
  sac.update(buffer, truth, rng);
  CHECK(sac.lastTargets().maxCoeff() == -1.0f);
}

// ---------------------------------------------------------------- state entropy

TEST_CASE("RunningMeanStd: the merged moments equal a two-pass computation", "[rl][entropy]") {
  Rng rng(51);
  rl::RunningMeanStd stats;
  std::vector<double> all;
  for (int b = 0; b < 30; ++b) {
    const Eigen::Index n = 1 + static_cast<Eigen::Index>(uniformIndex(rng, 40));
    Eigen::VectorXd x(n);
    const double shift = uniform(rng, -5, 20), scale = uniform(rng, 0.1, 4);
    for (Eigen::Index i = 0; i < n; ++i) {
      x(i) = shift + scale * normal(rng);
      all.push_back(x(i));
    }
    stats.update(x);
    const Eigen::Map<const Eigen::VectorXd> v(all.data(), static_cast<Eigen::Index>(all.size()));
    const double mean = v.mean();
    const double var = (v.array() - mean).square().mean();
    REQUIRE(stats.count() == static_cast<double>(all.size()));
    CHECK(stats.mean() == Approx(mean).epsilon(1e-12));
    CHECK(stats.standardDeviation() == Approx(std::sqrt(var)).epsilon(1e-10));
  }
  // The seed code's update (mean += delta + n_b / n) would be far off on the same stream.
  const double buggyMeanAfterTwo = [] {
    double mean = 0, count = 0;
    for (double bm : {10.0, 12.0}) {
      const double n = 5, tot = count + n, delta = bm - mean;
      mean = mean + delta + n / tot;
      count = tot;
    }
    return mean;
  }();
  rl::RunningMeanStd two;
  two.merge(5, 10.0, 1.0);
  two.merge(5, 12.0, 1.0);
  CHECK(two.mean() == Approx(11.0));
  CHECK(buggyMeanAfterTwo != Approx(11.0));
  CHECK(two.variance() == Approx(2.0));  // within 1, between (1)^2
}

TEST_CASE("StateEntropyReward: k-th neighbour distance over the subset, without the sample itself, over a running std",
          "[rl][entropy]") {
  rl::ReplayBuffer<double> buffer(2, 1, {.capacity = 64});
  Rng rng(61);
  for (int t = 0; t < 64; ++t) {
    // A dense cluster near the origin and a few far points.
    const double r = t < 56 ? 0.1 : 10.0;
    Eigen::Vector2d s(r * normal(rng), r * normal(rng));
    buffer.add(s, Eigen::VectorXd::Zero(1), 0.0, s, false, false);
  }
  rl::StateEntropyReward entropy({.k = 3, .candidates = 40});
  rl::TransitionBatch<double> batch;
  buffer.sample(16, rng, batch);
  entropy.fill(buffer, batch, rng);
  const auto& cand = entropy.lastCandidates();
  REQUIRE(cand.size() == 40);
  for (Eigen::Index i = 0; i < 16; ++i) {
    std::vector<double> d;
    for (auto t : cand)
      if (t != batch.indices[static_cast<std::size_t>(i)])
        d.push_back((buffer.observations().row(buffer.slot(t)) - batch.observations.row(i)).norm());
    std::sort(d.begin(), d.end());
    CHECK(entropy.lastDistances()(i) == Approx(d[2]).epsilon(1e-9).margin(1e-12));
  }
  const Eigen::VectorXd& dist = entropy.lastDistances();
  const double sd = std::sqrt((dist.array() - dist.mean()).square().mean());
  for (Eigen::Index i = 0; i < 16; ++i) CHECK(batch.rewards(i) == Approx(dist(i) / sd));
  // A second batch merges into the running moments.
  buffer.sample(16, rng, batch);
  entropy.fill(buffer, batch, rng);
  CHECK(entropy.statistics().count() == 32.0);
  CHECK_THROWS_AS(rl::StateEntropyReward({.k = 0}), InvalidArgument);
}

namespace {
// The k-th neighbour distance of every batch row by brute force: direct sums of squared
// differences over the last subset without the row's own transition, fully sorted; fewer than
// k others give the farthest, none gives 0.
template <class S>
std::vector<double> bruteForceKth(const rl::ReplayBuffer<S>& buffer, const rl::TransitionBatch<S>& batch,
                                  const std::vector<std::int64_t>& cand, Eigen::Index k) {
  std::vector<double> out;
  for (Eigen::Index i = 0; i < batch.size(); ++i) {
    std::vector<double> d2;
    for (auto t : cand) {
      if (t == batch.indices[static_cast<std::size_t>(i)]) continue;
      double s = 0;
      for (Eigen::Index j = 0; j < buffer.observationDim(); ++j) {
        const double e = static_cast<double>(buffer.observations()(buffer.slot(t), j)) -
                         static_cast<double>(batch.observations(i, j));
        s += e * e;
      }
      d2.push_back(s);
    }
    std::sort(d2.begin(), d2.end());
    out.push_back(d2.empty() ? 0.0 : std::sqrt(d2[std::min<std::size_t>(static_cast<std::size_t>(k), d2.size()) - 1]));
  }
  return out;
}
}  // namespace

TEST_CASE("StateEntropyReward: blocked fill equals a brute-force k-th neighbour (k 1, 5, 40); 1 and 2 threads agree",
          "[rl][entropy]") {
  // 150 rows (row blocks 64 + 64 + 22) against 700 candidates (tiles 256 + 256 + 188) drawn from
  // 200 held transitions of a wrapped ring, so most rows meet their own transition 3.5 times.
  rl::ReplayBuffer<float> buffer(7, 1, {.capacity = 200});
  Rng rng(62);
  for (int t = 0; t < 300; ++t) {
    Eigen::VectorXd s = test::randomMatrix(7, 1, rng).col(0);
    if (t % 3 == 0) s *= 0.05;  // a dense core beside the spread points
    buffer.add(s, Eigen::VectorXd::Zero(1), 0.0, s, false, false);
  }
  REQUIRE(buffer.oldest() == 100);
  for (Eigen::Index k : {1, 5, 40}) {
    CAPTURE(k);
    rl::StateEntropyReward one({.k = k, .candidates = 700, .threads = 1});
    rl::StateEntropyReward two({.k = k, .candidates = 700, .threads = 2});
    for (int round = 0; round < 2; ++round) {
      rl::TransitionBatch<float> batch;
      buffer.sample(150, rng, batch);
      rl::TransitionBatch<float> copy = batch;
      Rng r1 = rng, r2 = rng;
      one.fill(buffer, batch, r1);
      two.fill(buffer, copy, r2);
      rng = r1;
      const auto& cand = one.lastCandidates();
      REQUIRE(cand.size() == 700);
      REQUIRE(two.lastCandidates() == cand);
      int rowsMeetingSelf = 0;
      for (Eigen::Index i = 0; i < batch.size(); ++i)
        rowsMeetingSelf += std::count(cand.begin(), cand.end(), batch.indices[static_cast<std::size_t>(i)]) > 0;
      CHECK(rowsMeetingSelf > 100);
      const std::vector<double> ref = bruteForceKth(buffer, batch, cand, k);
      for (Eigen::Index i = 0; i < batch.size(); ++i) {
        CAPTURE(i);
        CHECK(one.lastDistances()(i) == Approx(ref[static_cast<std::size_t>(i)]).epsilon(1e-9).margin(1e-12));
      }
      // Same bits for any thread count.
      CHECK((one.lastDistances().array() == two.lastDistances().array()).all());
      CHECK((batch.rewards.array() == copy.rewards.array()).all());
      const double sd = one.statistics().standardDeviation();
      for (Eigen::Index i = 0; i < batch.size(); ++i)
        CHECK(batch.rewards(i) == Approx(one.lastDistances()(i) / sd).epsilon(1e-6));
    }
  }
  CHECK_THROWS_AS(rl::StateEntropyReward({.threads = 0}), InvalidArgument);
  rl::StateEntropyReward e;
  CHECK_THROWS_WITH(e.setThreads(0), Catch::Matchers::Contains("threads, expected >= 1, got 0"));
}

TEST_CASE("StateEntropyReward: fewer than k other transitions give the farthest, none gives 0", "[rl][entropy]") {
  Rng rng(63);
  rl::ReplayBuffer<double> buffer(3, 1, {.capacity = 10});
  const Eigen::Vector3d a(0.0, 0.0, 0.0), b(1.0, 2.0, 2.0);
  buffer.add(a, Eigen::VectorXd::Zero(1), 0.0, a, false, false);
  rl::TransitionBatch<double> batch;
  // One transition: every candidate is the row's own, so no others.
  rl::StateEntropyReward entropy({.k = 5, .candidates = 6});
  buffer.sample(4, rng, batch);
  entropy.fill(buffer, batch, rng);
  CHECK(entropy.lastDistances().isZero(0.0));
  CHECK(batch.rewards.isZero(0.0));
  // Two transitions 3 apart and k = 5 > the at most 6 others: the farthest other is 3 (or 0 if
  // the subset holds only the row's own transition).
  buffer.add(b, Eigen::VectorXd::Zero(1), 0.0, b, false, false);
  for (int round = 0; round < 20; ++round) {
    buffer.sample(8, rng, batch);
    entropy.fill(buffer, batch, rng);
    const std::vector<double> ref = bruteForceKth(buffer, batch, entropy.lastCandidates(), 5);
    for (Eigen::Index i = 0; i < batch.size(); ++i) {
      const auto& cand = entropy.lastCandidates();
      const bool other = std::find_if(cand.begin(), cand.end(), [&](std::int64_t t) {
                           return t != batch.indices[static_cast<std::size_t>(i)];
                         }) != cand.end();
      CHECK(entropy.lastDistances()(i) == Approx(other ? 3.0 : 0.0).margin(1e-12));
      CHECK(entropy.lastDistances()(i) == Approx(ref[static_cast<std::size_t>(i)]).margin(1e-12));
    }
  }
}

TEST_CASE("StateEntropyReward: fill allocates nothing once sized (1 and 2 threads)", "[rl][entropy]") {
  rl::ReplayBuffer<float> buffer(39, 1, {.capacity = 600});
  Rng rng(64);
  for (int t = 0; t < 600; ++t) {
    Eigen::VectorXd s = test::randomMatrix(39, 1, rng).col(0);
    buffer.add(s, Eigen::VectorXd::Zero(1), 0.0, s, false, false);
  }
  for (int threads : {1, 2}) {
    CAPTURE(threads);
    rl::StateEntropyReward entropy({.k = 5, .candidates = 1000, .threads = threads});
    rl::TransitionBatch<float> batch;
    buffer.sample(100, rng, batch);
    entropy.fill(buffer, batch, rng);  // sizes the workspaces
    Eigen::internal::set_is_malloc_allowed(false);
    alloc_count::eigenAssertFailures = 0;
    alloc_count::newCalls = 0;
    alloc_count::counting = true;
    for (int i = 0; i < 3; ++i) entropy.fill(buffer, batch, rng);
    alloc_count::counting = false;
    Eigen::internal::set_is_malloc_allowed(true);
    CHECK(alloc_count::eigenAssertFailures.load() + alloc_count::newCalls.load() == 0);
  }
}

// ---------------------------------------------------------------- learned rewards

TEST_CASE("LearnedReward: on-batch and relabelled rewards are scale * ensemble mean + shift", "[rl][reward]") {
  using Model = RewardModel<nn::Mlp<float, nn::LeakyReLU, nn::Tanh>>;
  Model model(nn::Mlp<float, nn::LeakyReLU, nn::Tanh>({3, 8, 1}), 3);
  Rng rng(71);
  const Model::Vector theta = model.initialParameters(rng);
  rl::ReplayBuffer<float> buffer(2, 1, {.capacity = 50});
  for (int t = 0; t < 50; ++t) {
    Eigen::Vector2d s(normal(rng), normal(rng));
    buffer.add(s, Eigen::VectorXd::Constant(1, uniform(rng, -1, 1)), 5.0, s, false, false);
  }
  auto expected = [&](const Model::Vector& th, const rl::TransitionBatch<float>& b) {
    Eigen::MatrixXf X(b.size(), 3);
    X << b.observations, b.actions;
    const Eigen::MatrixXf R = model.rewards(th, X);
    return Eigen::VectorXd((2.0 * R.cast<double>().rowwise().mean()).array() - 2.0);
  };
  rl::TransitionBatch<float> batch;
  SECTION("on batch") {
    rl::LearnedReward<Model> source(model, theta, {.scale = 2.0, .shift = -2.0});
    buffer.sample(20, rng, batch);
    source.fill(buffer, batch, rng);
    const Eigen::VectorXd e = expected(theta, batch);
    for (Eigen::Index i = 0; i < 20; ++i) CHECK(batch.rewards(i) == Approx(e(i)).epsilon(1e-5));
    CHECK(batch.envRewards(0) == 5.0f);
    const Model::Vector theta2 = model.initialParameters(rng);
    source.setParameters(theta2);
    source.fill(buffer, batch, rng);
    const Eigen::VectorXd e2 = expected(theta2, batch);
    for (Eigen::Index i = 0; i < 20; ++i) CHECK(batch.rewards(i) == Approx(e2(i)).epsilon(1e-5));
  }
  SECTION("relabel") {
    rl::LearnedReward<Model> source(model, theta, {.scale = 2.0, .shift = -2.0, .mode = rl::RewardMode::Relabel, .chunk = 7});
    buffer.sample(20, rng, batch);
    source.fill(buffer, batch, rng);  // labels the sampled transitions at first use
    const Eigen::VectorXd e = expected(theta, batch);
    for (Eigen::Index i = 0; i < 20; ++i) CHECK(batch.rewards(i) == Approx(e(i)).epsilon(1e-5));
    // New parameters without a relabel: stored rewards stay (B-Pref's semantics) ...
    const Model::Vector theta2 = model.initialParameters(rng);
    source.setParameters(theta2);
    source.fill(buffer, batch, rng);
    for (Eigen::Index i = 0; i < 20; ++i) CHECK(batch.rewards(i) == Approx(e(i)).epsilon(1e-5));
    // ... and update() rewrites the whole buffer.
    source.update(theta2, buffer);
    for (Eigen::Index s = 0; s < buffer.size(); ++s) CHECK(buffer.learnedValid(s));
    source.fill(buffer, batch, rng);
    const Eigen::VectorXd e2 = expected(theta2, batch);
    for (Eigen::Index i = 0; i < 20; ++i) CHECK(batch.rewards(i) == Approx(e2(i)).epsilon(1e-5));
  }
  CHECK_THROWS_WITH_AS((rl::LearnedReward<Model>(model, theta, {.chunk = 0})), Contains("chunk"), InvalidArgument);
  rl::ReplayBuffer<float> wrong(3, 1, {.capacity = 4});
  wrong.add(Eigen::Vector3d::Zero(), Eigen::VectorXd::Zero(1), 0.0, Eigen::Vector3d::Zero(), false, false);
  rl::LearnedReward<Model> source(model, theta);
  wrong.sample(2, rng, batch);
  CHECK_THROWS_AS(source.fill(wrong, batch, rng), DimensionError);
}

// ---------------------------------------------------------------- learning

TEST_CASE("Sac: learns to drive a 1-D point to the origin with the true reward", "[rl][sac][learning]") {
  const auto start = std::chrono::steady_clock::now();
  Rng rng(2024);
  rl::Sac<float>::Options o;
  o.hidden = {64, 64};
  o.batchSize = 128;
  o.discount = 0.9;
  o.actorLearningRate = 1e-3;
  o.criticLearningRate = 1e-3;
  o.alphaLearningRate = 1e-3;
  rl::Sac<float> sac(1, 1, o, rng);
  rl::ReplayBuffer<float> buffer(1, 1, {.capacity = 20000});
  rl::TrueReward reward;
  PointLine env;
  auto evaluate = [&](Rng& erng) {
    double total = 0.0;
    for (int ep = 0; ep < 20; ++ep) {
      PointLine e;
      double x = e.reset(erng);
      bool trunc = false;
      while (!trunc) {
        double r;
        x = e.step(sac.evaluate(Eigen::VectorXd::Constant(1, x))(0), r, trunc);
        total += r;
      }
    }
    return total / 20.0;
  };
  Rng evalRng(7);
  const double before = evaluate(evalRng);
  double x = env.reset(rng);
  const int steps = 3000, warmup = 500;
  for (int t = 0; t < steps; ++t) {
    const Eigen::VectorXd s = Eigen::VectorXd::Constant(1, x);
    const double a = t < warmup ? uniform(rng, -1, 1) : sac.act(s, rng)(0);
    double r;
    bool trunc;
    const double x2 = env.step(a, r, trunc);
    buffer.add(s, Eigen::VectorXd::Constant(1, a), r, Eigen::VectorXd::Constant(1, x2), false, trunc);
    x = trunc ? env.reset(rng) : x2;
    if (t >= warmup) sac.update(buffer, reward, rng);
  }
  Rng evalRng2(7);
  const double after = evaluate(evalRng2);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // Standing still returns -7.5 on average, the best policy -0.44 (seed 2024 reaches about -0.68).
  INFO("return before " << before << ", after " << after << ", " << seconds << " s");
  CHECK(after > -1.0);
  CHECK(after > before + 5.0);
}
