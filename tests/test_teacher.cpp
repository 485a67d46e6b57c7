// Tests of the simulated teachers: the scripted oracle and each knob of B-Pref's teacher,
// measured over many comparisons; and the drawings the human teachers show of the cheetah and
// Panda tasks (scenes from observations).
#include <catch2/catch.hpp>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <metapref/envs/any_environment.hpp>
#include <metapref/envs/cheetah.hpp>
#include <metapref/envs/panda_push.hpp>
#include <metapref/envs/panda_reach.hpp>
#include <metapref/teacher.hpp>
#include <metapref/teacher/render.hpp>

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

Segment seg(std::vector<double> r) {
  Segment s;
  const auto k = static_cast<Eigen::Index>(r.size());
  s.observations = Eigen::MatrixXd::Zero(k, 2);
  s.actions = Eigen::MatrixXd::Zero(k, 1);
  s.rewards = Eigen::Map<Eigen::VectorXd>(r.data(), k);
  return s;
}

// A segment of length k whose return is `total`, spread evenly.
Segment evenSeg(double total, int k = 10) { return seg(std::vector<double>(std::size_t(k), total / k)); }

// Three standard errors of a Bernoulli(p) frequency over n draws.
double se3(double p, int n) { return 3.0 * std::sqrt(p * (1 - p) / n); }

// A k-step rollout of env from reset(seed) under a(t) after `warmUp` steps (the step
// observations as a segment; the states after each step in `states` when given).
template <class Env, class Policy>
Segment rollout(Env& env, std::uint64_t seed, int k, Policy policy, std::vector<Eigen::VectorXd>* states = nullptr,
                int warmUp = 0) {
  Rng rng(seed);
  env.reset(rng);
  for (int t = 0; t < warmUp; ++t) env.step(policy(t - warmUp));
  Segment s;
  s.observations.resize(k, env.observationDim());
  s.actions.resize(k, env.actionDim());
  for (int t = 0; t < k; ++t) {
    const Eigen::VectorXd a = policy(t);
    s.observations.row(t) = env.step(a).observation.transpose();
    s.actions.row(t) = a.transpose();
    if (states) states->push_back(env.state());
  }
  return s;
}

// A cheetah gait: each hinge driven by a sine at 2 Hz, phases 1.6 rad apart (from seed 11 it
// runs forward upright at about 1.4 m/s after 40 steps).
Eigen::VectorXd gait(int t, double phase = 0.0) {
  Eigen::VectorXd a(6);
  for (int j = 0; j < 6; ++j) a(j) = std::sin(2 * std::numbers::pi * 2.0 * 0.05 * t + phase - 1.6 * j);
  return a;
}

std::string joined(const std::vector<std::string>& grid) {
  std::string all;
  for (const auto& row : grid) all += row + "\n";
  return all;
}

}  // namespace

static_assert(Teacher<ScriptedTeacher> && Teacher<NoisyTeacher>);
static_assert(MarginAwareTeacher<NoisyTeacher> && !MarginAwareTeacher<ScriptedTeacher>);

TEST_CASE("ScriptedTeacher: prefers the larger discounted return, ties to the first",
          "[teacher]") {
  Rng rng(1);
  ScriptedTeacher fs;  // gamma 0.99
  ScriptedTeacher bp({.discount = 1.0});
  // Same undiscounted return 1; a gets it early, b late: the discounted oracle prefers a.
  const Segment a = seg({1, 0, 0, 0, 0, 0, 0, 0, 0, 0}), b = seg({0, 0, 0, 0, 0, 0, 0, 0, 0, 1.001});
  CHECK(fs.label(a, b, rng) == Label::FirstPreferred);
  CHECK(bp.label(a, b, rng) == Label::SecondPreferred);
  CHECK(fs.segmentReturn(b) == Approx(1.001 * std::pow(0.99, 9)));
  CHECK(bp.label(evenSeg(-3), evenSeg(-2), rng) == Label::SecondPreferred);
  CHECK(bp.label(evenSeg(-2), evenSeg(-2), rng) == Label::FirstPreferred);
  CHECK_THROWS_WITH(fs.label(a, Segment{}, rng), Contains("true per-step rewards"));
  CHECK_THROWS_AS(fs.label(a, evenSeg(1, 5), rng), DimensionError);
  CHECK_THROWS_AS(ScriptedTeacher({.discount = 1.5}), InvalidArgument);
}

TEST_CASE("NoisyTeacher: the oracle preset is the rational undiscounted teacher", "[teacher]") {
  NoisyTeacher t(NoisyTeacherOptions::preset("oracle"));
  Rng rng(Catch::rngSeed());
  for (int i = 0; i < 2000; ++i) {
    const double r1 = uniform(rng, -5, 5), r2 = uniform(rng, -5, 5);
    REQUIRE(t.label(evenSeg(r1), evenSeg(r2), rng) ==
            (r1 < r2 ? Label::SecondPreferred : Label::FirstPreferred));
  }
}

TEST_CASE("NoisyTeacher: mistake rate is epsilon within three standard errors", "[teacher]") {
  for (double eps : {0.1, 0.3}) {
    NoisyTeacherOptions o;
    o.epsMistake = eps;
    NoisyTeacher t(o);
    Rng rng(Catch::rngSeed());
    const int n = 20000;
    int wrong = 0;
    for (int i = 0; i < n; ++i) {
      const double r1 = uniform(rng, 0, 10), r2 = uniform(rng, 0, 10);
      const Label rational = r1 < r2 ? Label::SecondPreferred : Label::FirstPreferred;
      wrong += t.label(evenSeg(r1), evenSeg(r2), rng) != rational;
    }
    INFO("eps " << eps << " rate " << double(wrong) / n);
    CHECK(std::abs(double(wrong) / n - eps) < se3(eps, n));
  }
}

TEST_CASE("NoisyTeacher: beta's label probabilities follow the logistic curve", "[teacher]") {
  NoisyTeacher t(NoisyTeacherOptions::preset("noisy"));  // beta = 1
  Rng rng(Catch::rngSeed());
  const int n = 10000;
  for (double diff : {-3.0, -1.0, -0.25, 0.0, 0.5, 2.0}) {
    int second = 0;
    for (int i = 0; i < n; ++i)
      second += t.label(evenSeg(1.0), evenSeg(1.0 + diff), rng) == Label::SecondPreferred;
    const double p = 1.0 / (1.0 + std::exp(-diff));
    INFO("S2 - S1 = " << diff << ": " << double(second) / n << " vs " << p);
    CHECK(std::abs(double(second) / n - p) < se3(p, n));
  }
  NoisyTeacherOptions sharp;
  sharp.beta = 50.0;  // nearly rational
  NoisyTeacher s(sharp);
  int agree = 0;
  for (int i = 0; i < 1000; ++i) agree += s.label(evenSeg(0.0), evenSeg(0.5), rng) == Label::SecondPreferred;
  CHECK(agree == 1000);
}

TEST_CASE("NoisyTeacher: myopia weights step t by gamma^(H-1-t)", "[teacher]") {
  NoisyTeacher t(NoisyTeacherOptions::preset("myopic"));  // gamma 0.9
  Rng rng(1);
  const Segment early = seg({2, 0, 0, 0, 0, 0, 0, 0, 0, 0});  // myopic return 2 * 0.9^9 = 0.775
  const Segment late = seg({0, 0, 0, 0, 0, 0, 0, 0, 0, 1});   // myopic return 1
  CHECK(t.myopicReturn(early.rewards) == Approx(2 * std::pow(0.9, 9)));
  CHECK(t.label(early, late, rng) == Label::SecondPreferred);
  CHECK(NoisyTeacher().label(early, late, rng) == Label::FirstPreferred);
  // Over random pairs the myopic labels equal the rational labels on the reweighted returns.
  for (int i = 0; i < 500; ++i) {
    std::vector<double> a(10), b(10);
    for (auto& x : a) x = uniform(rng, -1, 1);
    for (auto& x : b) x = uniform(rng, -1, 1);
    double wa = 0, wb = 0;
    for (int s = 0; s < 10; ++s) {
      wa += std::pow(0.9, 9 - s) * a[std::size_t(s)];
      wb += std::pow(0.9, 9 - s) * b[std::size_t(s)];
    }
    if (std::abs(wa - wb) < 1e-12) continue;
    REQUIRE(t.label(seg(a), seg(b), rng) == (wa < wb ? Label::SecondPreferred : Label::FirstPreferred));
  }
}

TEST_CASE("NoisyTeacher: skip and equal rates as defined, thresholds from the margin",
          "[teacher]") {
  Rng rng(Catch::rngSeed());
  SECTION("skip: exactly the pairs with max(S1, S2) <= eps_skip * m") {
    NoisyTeacher t(NoisyTeacherOptions::preset("skip"));
    t.setMargin(40.0);
    REQUIRE(t.skipThreshold() == Approx(4.0));
    const int n = 20000;
    int skipped = 0, expected = 0;
    for (int i = 0; i < n; ++i) {
      const double r1 = uniform(rng, 0, 10), r2 = uniform(rng, 0, 10);
      const bool s = t.label(evenSeg(r1), evenSeg(r2), rng) == Label::Skipped;
      const bool e = std::max(r1, r2) <= 4.0 + 1e-12;
      if (std::abs(std::max(r1, r2) - 4.0) > 1e-9) REQUIRE(s == e);
      skipped += s;
      expected += e;
    }
    // P(max <= 4) = 0.16 for U[0, 10]
    CHECK(std::abs(double(skipped) / n - 0.16) < se3(0.16, n));
    CHECK(std::abs(skipped - expected) <= 2);
    NoisyTeacher off;  // eps_skip = 0: nothing is skipped, whatever the margin
    off.setMargin(-40.0);
    CHECK(off.label(evenSeg(-1e6), evenSeg(-1e6), rng) != Label::Skipped);
  }
  SECTION("skip for negative rewards: the pairs whose better segment is (1 - eps) |m| below m") {
    // B-Pref's eps m (-4 for m = -40) lies above every return near the mean and skipped nothing;
    // tau_s = m - 0.9 |m| = -76 is the same distance below the mean as 0.1 m is for m = 40.
    NoisyTeacher t(NoisyTeacherOptions::preset("skip"));
    t.setMargin(-40.0);
    REQUIRE(t.skipThreshold() == Approx(-76.0));
    const int n = 20000;
    int skipped = 0;
    for (int i = 0; i < n; ++i) {
      const double r1 = uniform(rng, -100, 0), r2 = uniform(rng, -100, 0);
      const bool s = t.label(evenSeg(r1), evenSeg(r2), rng) == Label::Skipped;
      if (std::abs(std::max(r1, r2) + 76.0) > 1e-9) REQUIRE(s == (std::max(r1, r2) <= -76.0));
      skipped += s;
    }
    // P(max <= -76) = 0.24^2 = 0.0576 for U[-100, 0]
    CHECK(std::abs(double(skipped) / n - 0.0576) < se3(0.0576, n));
  }
  SECTION("skip on the point mass (negative rewards): a better agent's margin skips more") {
    // B-Pref's tau_s = eps m is negative here, which turned its rule off: 0 of 40 pairs were
    // skipped.  Pairs of 50-step random-action segments (the replay buffer of an agent still
    // learning), margins from random-action episodes and from the scripted controller's (an agent
    // that reaches the goal): each pair is skipped exactly when its better segment is
    // <= m - 0.9 |m|, and the better agent's margin skips the far-off pairs.
    PointMass env;
    env.setTask(PointMass::taskFamily().evaluation);
    Rng envRng(Catch::rngSeed() + 3);
    const int H = 50, episodes = 3;
    auto margin = [&](bool expert) {
      double total = 0.0;
      for (int e = 0; e < episodes; ++e) {
        env.reset(envRng);
        for (bool done = false; !done;) {
          const Eigen::VectorXd a = expert ? env.scriptedAction(env.task())
                                           : Eigen::VectorXd(Eigen::Vector2d(uniform(envRng, -1, 1), uniform(envRng, -1, 1)));
          const StepResult r = env.step(a);
          total += r.reward;
          done = r.done();
        }
      }
      return adaptiveMargin(total / episodes, H, env.maxEpisodeSteps());
    };
    const double mRandom = margin(false), mExpert = margin(true);
    REQUIRE(mRandom < mExpert);
    REQUIRE(mExpert < 0);
    auto randomSegment = [&]() {
      env.reset(envRng);
      Segment s;
      s.observations.resize(H, 4);
      s.actions.resize(H, 2);
      s.rewards.resize(H);
      for (int k = 0; k < H; ++k) {
        const Eigen::Vector2d a(uniform(envRng, -1, 1), uniform(envRng, -1, 1));
        const StepResult r = env.step(a);
        s.observations.row(k) = r.observation.transpose();
        s.actions.row(k) = a.transpose();
        s.rewards(k) = r.reward;
      }
      return s;
    };
    const int pairs = 40;
    std::vector<std::pair<Segment, Segment>> qs;
    for (int i = 0; i < pairs; ++i) qs.emplace_back(randomSegment(), randomSegment());
    auto skips = [&](double m) {
      NoisyTeacher t(NoisyTeacherOptions::preset("skip"));
      t.setMargin(m);
      int n = 0;
      for (const auto& [a, b] : qs) {
        const bool s = t.label(a, b, rng) == Label::Skipped;
        REQUIRE(s == (std::max(a.rewards.sum(), b.rewards.sum()) <= m - 0.9 * std::abs(m)));
        n += s;
      }
      return n;
    };
    const int fromRandom = skips(mRandom), fromExpert = skips(mExpert);
    INFO("margins " << mRandom << " (random) and " << mExpert << " (scripted): skipped " << fromRandom << " and "
                    << fromExpert << " of " << pairs);
    CHECK(fromExpert > 0);
    CHECK(fromRandom < pairs);
    CHECK(fromExpert >= fromRandom);
  }
}

TEST_CASE("NoisyTeacher: eps vs B-Pref's eps^2 defect after the first session", "[teacher]") {
  NoisyTeacherOptions o;
  o.epsSkip = 0.1;
  o.epsEqual = 0.2;
  NoisyTeacher fixed(o);
  o.squaredEpsilonDefect = true;
  NoisyTeacher defect(o);
  for (int session = 0; session < 3; ++session) {
    fixed.setMargin(100.0);
    defect.setMargin(100.0);
    CHECK(fixed.skipThreshold() == Approx(10.0));
    CHECK(fixed.equalThreshold() == Approx(20.0));
    CHECK(defect.skipThreshold() == Approx(session == 0 ? 10.0 : 1.0));
    CHECK(defect.equalThreshold() == Approx(session == 0 ? 20.0 : 4.0));
  }
  CHECK(adaptiveMargin(-200.0, 10, 1000) == Approx(-2.0));
  CHECK_THROWS_AS(fixed.setMargin(std::nan("")), NonFiniteError);
}

TEST_CASE("NoisyTeacher: presets, validation and sessions", "[teacher]") {
  CHECK(NoisyTeacherOptions::presetNames().size() == 6);
  for (const std::string& name : NoisyTeacherOptions::presetNames())
    CHECK_NOTHROW(NoisyTeacher(NoisyTeacherOptions::preset(name)));
  CHECK(NoisyTeacherOptions::preset("mistake").epsMistake == 0.1);
  CHECK(NoisyTeacherOptions::preset("noisy").beta == 1.0);
  CHECK(NoisyTeacherOptions::preset("skip").epsSkip == 0.1);
  CHECK(NoisyTeacherOptions::preset("myopic").gamma == 0.9);
  CHECK(NoisyTeacherOptions::preset("equal").epsEqual == 0.1);
  CHECK_THROWS_WITH(NoisyTeacherOptions::preset("lazy"),
                    Contains("oracle, mistake, noisy, skip, myopic or equal") && Contains("`lazy`"));
  NoisyTeacherOptions bad;
  bad.gamma = 0.0;
  CHECK_THROWS_AS(NoisyTeacher(bad), InvalidArgument);
  bad = {};
  bad.epsMistake = 1.5;
  CHECK_THROWS_AS(NoisyTeacher(bad), InvalidArgument);

  // Sessions: one label per query, never a stop; the same seed gives the same labels.
  std::vector<Comparison> queries;
  Rng rng(Catch::rngSeed());
  for (int i = 0; i < 200; ++i) queries.push_back({evenSeg(uniform(rng, 0, 1)), evenSeg(uniform(rng, 0, 1)), Label::Skipped});
  NoisyTeacher noisy(NoisyTeacherOptions::preset("noisy"));
  Rng a(5), b(5);
  const FeedbackSession x = labelSession(noisy, queries, a), y = labelSession(noisy, queries, b);
  CHECK(x.labels.size() == 200);
  CHECK(x.labels == y.labels);
  CHECK_FALSE(x.stop);
}

TEST_CASE("labelSession: a pair-only teacher is labelled pair by pair", "[teacher]") {
  struct AlwaysSecond {
    int calls = 0;
    Label label(const Segment&, const Segment&, Rng&) {
      ++calls;
      return Label::SecondPreferred;
    }
  };
  static_assert(Teacher<AlwaysSecond> && !SessionTeacher<AlwaysSecond>);
  AlwaysSecond t;
  std::vector<Comparison> q(7);
  Rng rng(1);
  const FeedbackSession s = labelSession(t, q, rng);
  CHECK(t.calls == 7);
  CHECK(s.labels == std::vector<Label>(7, Label::SecondPreferred));
}

TEST_CASE("NoisyTeacher: presets over 200k comparisons (statistics at scale)", "[teacher][.slow]") {
  Rng rng(Catch::rngSeed());
  const int n = 200000;
  SECTION("mistake rate") {
    NoisyTeacher t(NoisyTeacherOptions::preset("mistake"));
    int wrong = 0;
    for (int i = 0; i < n; ++i) {
      const double r1 = uniform(rng, 0, 10), r2 = uniform(rng, 0, 10);
      wrong += t.label(evenSeg(r1), evenSeg(r2), rng) != (r1 < r2 ? Label::SecondPreferred : Label::FirstPreferred);
    }
    CHECK(std::abs(double(wrong) / n - 0.1) < se3(0.1, n));
  }
  SECTION("Boltzmann curve at 41 return differences") {
    NoisyTeacher t(NoisyTeacherOptions::preset("noisy"));
    for (int k = -20; k <= 20; ++k) {
      const double diff = 0.2 * k, p = 1.0 / (1.0 + std::exp(-diff));
      int second = 0;
      for (int i = 0; i < n / 40; ++i) second += t.label(evenSeg(0.0), evenSeg(diff), rng) == Label::SecondPreferred;
      INFO("diff " << diff);
      CHECK(std::abs(double(second) / (n / 40) - p) < std::max(se3(p, n / 40), 1e-9));
    }
  }
}

TEST_CASE("sceneFunction: cheetah and Panda tasks are drawn from real observations, never the goal",
          "[teacher][render]") {
  Rng rng(3);
  auto check = [&](auto env, const Eigen::VectorXd& action) {
    INFO(env.name());
    static_assert(SceneFromObservation<decltype(env)>);
    env.reset(rng);
    const Eigen::VectorXd obs = env.step(action).observation;
    for (const SceneFunction& f : {sceneFunction(env), sceneFunction(makeEnvironment(env.name()))}) {
      const std::optional<Scene> s = f(obs);
      REQUIRE(s);
      CHECK_FALSE(s->goal.has_value());
      CHECK(s->links.empty() == (env.name() == PandaReach::kName));  // reach: the hand alone
      CHECK_FALSE(s->bodies.empty());
      CHECK_FALSE(f(Eigen::VectorXd::Zero(obs.size() + 1)));  // wrong size: no scene
      Eigen::VectorXd bad = obs;
      bad(0) = std::numeric_limits<double>::quiet_NaN();
      CHECK_FALSE(f(bad));
    }
    CHECK(makeEnvironment(env.name()).hasSceneFromObservation());
  };
  check(Cheetah{}, Eigen::VectorXd::Constant(6, 0.3));
  check(PandaReach{}, Eigen::Vector3d(1.0, -0.5, -1.0));
  check(PandaPush{}, Eigen::Vector3d(0.2, 0.5, -1.0));
  // The planar tasks keep the setState route, also through AnyEnvironment.
  const AnyEnvironment pm = makeEnvironment("point_mass");
  CHECK_FALSE(pm.hasSceneFromObservation());
  CHECK_FALSE(pm.sceneFromObservation(Eigen::Vector4d(0.1, 0.2, 0, 0)));
  const std::optional<Scene> ps = sceneFunction(pm)(Eigen::Vector4d(0.1, 0.2, 0, 0));
  REQUIRE(ps);
  CHECK(ps->bodies.at(0).center.isApprox(Eigen::Vector2d(0.1, 0.2)));
}

TEST_CASE("Cheetah scene from an observation: the env's own kinematics at x = 0, link lengths kept",
          "[teacher][render]") {
  Cheetah env;
  std::vector<Eigen::VectorXd> states;
  const Segment seg = rollout(env, 11, 20, [](int t) { return gait(t); }, &states, 40);
  const Eigen::Index last = seg.length() - 1;
  const Eigen::VectorXd obs = seg.observations.row(last).transpose();
  const std::optional<Scene> s = env.sceneFromObservation(obs);
  REQUIRE(s);
  Cheetah::Vec q = states.back().head<9>();
  const double x = q(0);
  q(0) = 0.0;
  const auto pts = env.contactPoints(q);
  REQUIRE(s->bodies.size() == pts.size());
  for (std::size_t c = 0; c < pts.size(); ++c) CHECK((s->bodies[c].center - pts[c]).norm() < 1e-9);
  // Links: torso (back hip - front hip), then each leg hip - knee - ankle - toe.
  REQUIRE(s->links.size() == 7);
  CHECK((s->links[0].from - pts[0]).norm() < 1e-9);
  CHECK((s->links[0].to - pts[4]).norm() < 1e-9);
  const double lengths[7] = {1.0,
                             std::hypot(0.16, 0.25),
                             std::hypot(0.28, 0.14),
                             std::hypot(0.055, 0.188),
                             std::hypot(0.14, 0.24),
                             std::hypot(0.13, 0.18),
                             std::hypot(0.085, 0.128)};
  for (int leg = 0; leg < 2; ++leg)
    for (int k = 0; k < 3; ++k) {
      const SceneSegment& l = s->links[static_cast<std::size_t>(1 + 3 * leg + k)];
      CHECK((l.from - pts[static_cast<std::size_t>(4 * leg + k)]).norm() < 1e-9);
      CHECK((l.to - pts[static_cast<std::size_t>(4 * leg + k + 1)]).norm() < 1e-9);
    }
  for (std::size_t i = 0; i < 7; ++i) CHECK((s->links[i].to - s->links[i].from).norm() == Approx(lengths[i]).epsilon(1e-12));
  // The same pose as the env's own scene, shifted by the unobserved x.
  Cheetah other;
  other.setState(states.back());
  const Scene truth = other.scene();
  for (std::size_t i = 0; i < 7; ++i) {
    CHECK((truth.links[i].from - Eigen::Vector2d(x, 0) - s->links[i].from).norm() < 1e-9);
    CHECK((truth.links[i].to - Eigen::Vector2d(x, 0) - s->links[i].to).norm() < 1e-9);
  }
  REQUIRE(s->walls.size() == 1);  // the ground line z = 0
  CHECK(s->walls[0].from.y() == 0.0);
  CHECK(s->walls[0].to.y() == 0.0);
  CHECK(s->frameVelocity == Eigen::Vector2d(obs(8), 0.0));
  CHECK(s->frameTimeStep == env.options().timeStep);

  // Over a segment the frames are placed by the integrated forward velocity: each step's back
  // hip lies where the true x puts it, up to the trapezoid rule's error.
  const std::vector<Scene> scenes = segmentScenes(seg, sceneFunction(env));
  REQUIRE(scenes.size() == static_cast<std::size_t>(seg.length()));
  double worst = 0.0;
  for (std::size_t t = 0; t < scenes.size(); ++t) {
    Cheetah::Vec qt = states[t].head<9>();
    const double xt = qt(0) - states.front()(0);
    qt(0) = 0.0;
    const double drawn = scenes[t].links[0].from.x() - env.contactPoints(qt)[0].x();
    worst = std::max(worst, std::abs(drawn - xt));
    CHECK(scenes[t].lower == scenes.front().lower);  // one arena for the segment
    CHECK(scenes[t].upper == scenes.front().upper);
    CHECK((scenes[t].links[0].to - scenes[t].links[0].from).norm() == Approx(1.0).epsilon(1e-12));
  }
  const double travelled = states.back()(0) - states.front()(0);
  INFO("travelled " << travelled << " m, worst x error " << worst << " m");
  CHECK(travelled > 1.0);
  CHECK(worst < 0.03 * travelled);
  CHECK(scenes.back().upper.x() - scenes.back().lower.x() >= 3.0 + 0.9 * travelled);
}

TEST_CASE("Panda scenes from observations: end effector and block where the observation says",
          "[teacher][render]") {
  SECTION("reach") {
    PandaReach env;
    const Segment seg = rollout(env, 5, 6, [](int t) { return Eigen::Vector3d(0.5, t % 2 ? 1.0 : -1.0, -0.6); });
    for (Eigen::Index t = 0; t < seg.length(); ++t) {
      const Eigen::Vector3d e = seg.observations.row(t).transpose();
      const std::optional<Scene> s = env.sceneFromObservation(Eigen::VectorXd(e));
      REQUIRE(s);
      REQUIRE(s->bodies.size() == 1);
      CHECK(s->bodies[0].center == e.head<2>());
      CHECK(s->bodies[0].radius == Approx(0.02 + 0.05 * e.z()));
      CHECK(s->links.empty());     // the joints are not observed: no arm is made up
      REQUIRE(s->walls.size() == 5);  // the workspace box, the robot's base
      CHECK(s->walls.back().name == "base");
      for (std::size_t k = 0; k < 4; ++k)
        for (const Eigen::Vector2d& p : {s->walls[k].from, s->walls[k].to}) {
          CHECK((p.x() == 0.1 || p.x() == 1.0));
          CHECK((p.y() == -0.4 || p.y() == 0.4));
        }
      CHECK_FALSE(s->goal);
    }
  }
  SECTION("push") {
    PandaPush env;
    const Segment seg = rollout(env, 6, 6, [&](int) { return env.scriptedAction(env.task()); });
    for (Eigen::Index t = 0; t < seg.length(); ++t) {
      const Eigen::VectorXd o = seg.observations.row(t).transpose();
      const std::optional<Scene> s = env.sceneFromObservation(o);
      REQUIRE(s);
      REQUIRE(s->bodies.size() == 1);
      CHECK(s->bodies[0].center == o.head<2>());
      std::vector<Eigen::Vector2d> corners;
      for (const SceneSegment& l : s->links)
        if (l.name == "block_edge") corners.push_back(l.from);
      REQUIRE(corners.size() == 4);
      Eigen::Vector2d mean = Eigen::Vector2d::Zero();
      for (const auto& c : corners) {
        mean += c / 4.0;
        CHECK(std::abs(std::abs(c.x() - o(3)) - 0.025) < 1e-12);  // a 5 cm square around (bx, by)
        CHECK(std::abs(std::abs(c.y() - o(4)) - 0.025) < 1e-12);
      }
      CHECK((mean - o.tail<2>()).norm() < 1e-12);
      CHECK_FALSE(s->goal);
    }
  }
}

TEST_CASE("textPlot draws cheetah and Panda segments, and the drawing follows the trajectory",
          "[teacher][render]") {
  auto plots = [](auto env, auto policyA, auto policyB) {
    INFO(env.name());
    const SceneFunction f = sceneFunction(env);
    const auto a = textPlot(segmentScenes(rollout(env, 1, 10, policyA), f));
    const auto b = textPlot(segmentScenes(rollout(env, 2, 10, policyB), f));
    const std::string sa = joined(a), sb = joined(b);
    CHECK(sa.find("no drawing") == std::string::npos);
    CHECK(std::count_if(sa.begin(), sa.end(), [](char c) { return c != ' ' && c != '\n'; }) > 20);
    for (char c : {'S', 'E'}) CHECK(sa.find(c) != std::string::npos);
    CHECK((sa.find('d') != std::string::npos) == (env.name() != PandaReach::kName));  // the last pose
    CHECK(sa != sb);
    return sa;
  };
  const std::string cheetah = plots(Cheetah{}, [](int t) { return gait(t); }, [](int t) { return gait(t, 1.5); });
  // The ground line, 200 m long, is clipped to the view and drawn along most of it.
  CHECK(std::count(cheetah.begin(), cheetah.end(), '#') >= 15);
  plots(PandaReach{}, [](int) { return Eigen::Vector3d(1, 1, 0); }, [](int) { return Eigen::Vector3d(-1, 0.5, 0); });
  const std::string p = plots(PandaPush{}, [](int) { return Eigen::Vector3d(0.3, 0.6, -1); },
                              [](int) { return Eigen::Vector3d(1, -1, 0); });
  CHECK(p.find('#') != std::string::npos);  // the workspace box
}
