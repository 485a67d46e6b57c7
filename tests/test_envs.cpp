// Tests of the built-in environments: dynamics, limits, rewards, termination/truncation,
// determinism, replay, tasks, scenes and the registry.
#include <catch2/catch.hpp>

#include <algorithm>

#include <array>
#include <chrono>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <metapref/env.hpp>

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

Eigen::VectorXd vec(std::initializer_list<double> v) {
  Eigen::VectorXd x(static_cast<Eigen::Index>(v.size()));
  Eigen::Index i = 0;
  for (double d : v) x(i++) = d;
  return x;
}

Eigen::VectorXd randomAction(Rng& rng, double scale = 1.0) {
  return vec({uniform(rng, -scale, scale), uniform(rng, -scale, scale)});
}

// A full rollout's observations, rewards and flags, for bit-identity checks.
struct Trace {
  std::vector<Eigen::VectorXd> obs;
  std::vector<double> rewards;
  std::vector<int> flags;
  bool operator==(const Trace& o) const {
    if (obs.size() != o.obs.size()) return false;
    for (std::size_t i = 0; i < obs.size(); ++i)
      if (obs[i] != o.obs[i]) return false;
    return rewards == o.rewards && flags == o.flags;
  }
};

Trace rollout(AnyEnvironment env, std::uint64_t seed, int steps) {
  Rng rng(seed);
  Trace tr;
  tr.obs.push_back(env.reset(rng));
  for (int t = 0; t < steps; ++t) {
    const StepResult r = env.step(randomAction(rng, 1.5));
    tr.obs.push_back(r.observation);
    tr.rewards.push_back(r.reward);
    tr.flags.push_back(int(r.terminated) + 2 * int(r.truncated));
    if (r.done()) tr.obs.push_back(env.reset(rng));
  }
  return tr;
}

}  // namespace

static_assert(Environment<PointMass> && Environment<PointMassBarrier> && Environment<Reacher> &&
              Environment<AnyEnvironment>);
static_assert(ScriptedEnvironment<PointMass> && ScriptedEnvironment<Reacher>);

// ---------------------------------------------------------------- point mass

TEST_CASE("PointMass: without damping and actuation kinetic energy is conserved exactly",
          "[envs][point_mass]") {
  PointMassOptions o;
  o.damping = 0.0;
  o.gear = 0.0;
  PointMass env(o);
  env.setState(vec({-0.1, -0.12, 0.01, 0.011, 0}));  // moves 0.2 m in 1000 steps: no limit hit
  const double e0 = env.kineticEnergy();
  Rng rng(Catch::rngSeed());
  for (int t = 0; t < 1000; ++t) {
    env.step(randomAction(rng));  // actions are ignored with gear 0
    REQUIRE(env.kineticEnergy() == e0);
  }
  CHECK(env.observation()(0) == Approx(-0.1 + 0.2).margin(1e-12));
}

TEST_CASE("PointMass: with damping and no actuation energy never increases, limits hold",
          "[envs][point_mass]") {
  PointMass env;  // u = 0: no actuation; speeds at the bound g / d = 0.1 m/s
  env.setState(vec({0.2, -0.25, 0.1, -0.1, 0}));  // travels v / d = 0.1 m: hits both limits
  double e = env.kineticEnergy();
  for (int t = 0; t < 1000; ++t) {
    env.step(vec({0, 0}));
    REQUIRE(env.kineticEnergy() <= e);
    e = env.kineticEnergy();
    REQUIRE(env.observation().head<2>().cwiseAbs().maxCoeff() <= 0.29);
  }
  CHECK(e < 1e-20);
}

TEST_CASE("PointMass: random rollouts stay within the position and speed bounds",
          "[envs][point_mass]") {
  PointMass env;
  Rng rng(Catch::rngSeed());
  env.reset(rng);
  const Eigen::VectorXd hi = env.observationHigh();
  CHECK(hi(2) == Approx(0.1));
  for (int t = 0; t < 5000; ++t) {
    const StepResult r = env.step(randomAction(rng, 3.0));
    REQUIRE((r.observation.cwiseAbs().array() <= hi.array() + 1e-15).all());
    if (r.done()) env.reset(rng);
  }
}

TEST_CASE("PointMass: one step from rest matches the hand-computed update", "[envs][point_mass]") {
  PointMass env;
  env.setTask({1.0, 0.0});  // goal (0.27, 0)
  env.setState(vec({0.0, 0.1, 0.0, 0.0, 0}));
  const StepResult r = env.step(vec({1.0, 0.0}));
  const double v = 0.02 * 0.1 / (0.3 + 0.02 * 1.0);  // (m v + h g u) / (m + h d)
  CHECK(r.observation(2) == Approx(v).epsilon(1e-14));
  CHECK(r.observation(0) == Approx(0.02 * v).epsilon(1e-14));
  CHECK(r.observation(1) == 0.1);
  CHECK(r.observation(3) == 0.0);
  const double dist = std::hypot(0.27 - 0.02 * v, 0.1);
  CHECK(r.reward == Approx(-dist - 0.1 * 0.5).epsilon(1e-14));
  CHECK(r.info.goalDistance == Approx(dist).epsilon(1e-14));
  CHECK_FALSE(r.terminated);
  CHECK_FALSE(r.truncated);
}

TEST_CASE("PointMass: reward, termination and truncation on hand-made states",
          "[envs][point_mass]") {
  PointMass env;
  env.setTask({-0.75, 0.8});
  const Eigen::Vector2d g(0.27 * -0.75, 0.27 * 0.8);
  CHECK(env.goal().isApprox(g));

  SECTION("at rest 0.01 m from the goal with zero action: reward -0.01, terminated") {
    env.setState(vec({g.x() + 0.006, g.y() + 0.008, 0, 0, 10}));
    const StepResult r = env.step(vec({0, 0}));
    CHECK(r.reward == Approx(-0.01).epsilon(1e-12));
    CHECK(r.terminated);
    CHECK_FALSE(r.truncated);
    CHECK(r.info.success);
  }
  SECTION("0.02 m away: not terminated") {
    env.setState(vec({g.x() + 0.02, g.y(), 0, 0, 10}));
    const StepResult r = env.step(vec({0, 0}));
    CHECK(r.reward == Approx(-0.02).epsilon(1e-12));
    CHECK_FALSE(r.terminated);
    CHECK_FALSE(r.info.success);
  }
  SECTION("the 1000th step is truncated, not terminated, and a further step throws") {
    env.setState(vec({0.2, -0.2, 0, 0, 999}));
    const StepResult r = env.step(vec({0, 0}));
    CHECK(r.truncated);
    CHECK_FALSE(r.terminated);
    CHECK(env.elapsedSteps() == 1000);
    CHECK_THROWS_AS(env.step(vec({0, 0})), InvalidArgument);
  }
  SECTION("reaching the goal on the last step is termination only") {
    env.setState(vec({g.x(), g.y(), 0, 0, 999}));
    const StepResult r = env.step(vec({0, 0}));
    CHECK(r.terminated);
    CHECK_FALSE(r.truncated);
  }
  SECTION("actions are clipped, and the control cost sees the clipped action") {
    env.setState(vec({0.1, 0.1, 0, 0, 0}));
    const StepResult clipped = env.step(vec({1.0, -1.0}));
    env.setState(vec({0.1, 0.1, 0, 0, 0}));
    const StepResult big = env.step(vec({7.0, -30.0}));
    CHECK(big.observation == clipped.observation);
    CHECK(big.reward == clipped.reward);
    CHECK(big.reward == Approx(-big.info.goalDistance - 0.1).epsilon(1e-14));
  }
  SECTION("bad actions throw and leave the state unchanged") {
    env.setState(vec({0.1, 0.1, 0.01, 0, 3}));
    const Eigen::VectorXd s = env.state();
    CHECK_THROWS_AS(env.step(vec({std::nan(""), 0})), NonFiniteError);
    CHECK_THROWS_AS(env.step(vec({INFINITY, 0})), NonFiniteError);
    CHECK_THROWS_AS(env.step(vec({0, 0, 0})), DimensionError);
    CHECK(env.state() == s);
  }
}

TEST_CASE("PointMass: the observation never contains the goal", "[envs][point_mass]") {
  // Same start and actions under two goals: identical observations, different rewards.
  PointMass a, b;
  a.setTask({1, 1});
  b.setTask({-1, -1});
  Rng r1(7), r2(7);
  CHECK(a.reset(r1) == b.reset(r2));
  Rng acts(3);
  for (int t = 0; t < 100; ++t) {
    const Eigen::VectorXd u = randomAction(acts);
    const StepResult x = a.step(u), y = b.step(u);
    REQUIRE(x.observation == y.observation);
    REQUIRE(x.reward != y.reward);
  }
  CHECK(a.observationDim() == 4);
}

TEST_CASE("PointMass: the scripted controller reaches every training goal", "[envs][point_mass]") {
  PointMass env;
  Rng rng(Catch::rngSeed());
  for (const Task& t : PointMass::taskFamily().train) {
    env.setTask(t);
    env.reset(rng);
    bool terminated = false;
    while (!terminated && env.elapsedSteps() < env.maxEpisodeSteps())
      terminated = env.step(env.scriptedAction(t)).terminated;
    INFO("goal " << t);
    CHECK(terminated);
  }
}

TEST_CASE("PointMass: reset draws positions uniformly within the limits", "[envs][point_mass]") {
  PointMass env;
  Rng rng(Catch::rngSeed());
  double sum = 0, sq = 0, mx = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    const Observation o = env.reset(rng);
    REQUIRE(o.tail<2>().isZero());
    sum += o(0);
    sq += o(0) * o(0);
    mx = std::max(mx, std::abs(o(1)));
  }
  // U[-L, L]: mean 0 (sd L/sqrt(3n)), E x^2 = L^2 / 3
  CHECK(std::abs(sum / n) < 3 * 0.29 / std::sqrt(3.0 * n));
  CHECK(sq / n == Approx(0.29 * 0.29 / 3).epsilon(0.05));
  CHECK(mx <= 0.29);
  CHECK(mx > 0.28);
}

// ---------------------------------------------------------------- barrier

TEST_CASE("PointMassBarrier: the wall blocks except at the opening", "[envs][barrier]") {
  PointMassBarrier env;
  const double h = env.options().wallHalfThickness;
  SECTION("pushing up away from the opening stops at the wall's face") {
    env.setState(vec({0.3, -0.05, 0, 0, 0}));
    for (int t = 0; t < 400; ++t) {
      env.step(vec({0, 1}));
      REQUIRE(env.observation()(1) <= -h);
    }
    CHECK(env.observation()(1) == -h);
    CHECK(env.observation()(3) == 0.0);
  }
  SECTION("pushing down from above stops at the upper face") {
    env.setState(vec({0.0, 0.05, 0, 0, 0}));
    for (int t = 0; t < 400; ++t) {
      env.step(vec({0, -1}));
      REQUIRE(env.observation()(1) >= h);
    }
  }
  SECTION("under the opening the mass passes, and inside it x stays in the opening") {
    env.setState(vec({-0.29, -0.05, 0, 0, 0}));
    bool passed = false;
    for (int t = 0; t < 400 && !passed; ++t) {
      env.step(vec({t % 2 ? 1.0 : -1.0, 1.0}));
      const double y = env.observation()(1), x = env.observation()(0);
      if (std::abs(y) < h) REQUIRE(std::abs(x + 0.29) <= 0.06 + 1e-15);
      passed = y > h;
    }
    CHECK(passed);
  }
}

TEST_CASE("PointMassBarrier: shaped return telescopes below 2, the goal gives +3",
          "[envs][barrier]") {
  PointMassBarrier env;
  Rng rng(Catch::rngSeed());
  SECTION("random actions: return = Phi(end) - Phi(start) < 2, never solved") {
    for (int ep = 0; ep < 3; ++ep) {
      env.reset(rng);
      const double phi0 = env.potential(env.observation().head<2>());
      CHECK(phi0 <= -1.0);
      double ret = 0;
      StepResult r;
      do {
        r = env.step(randomAction(rng));
        ret += r.reward;
      } while (!r.done());
      CHECK(r.truncated);
      CHECK(ret == Approx(env.potential(env.observation().head<2>()) - phi0).margin(1e-9));
      CHECK(ret < 2.0);
    }
  }
  SECTION("the scripted controller solves every goal of the family: return > 3") {
    const TaskFamily f = PointMassBarrier::taskFamily();
    for (const Task& t : f.all()) {
      env.setTask(t);
      env.reset(rng);
      double ret = 0;
      StepResult r;
      do {
        r = env.step(env.scriptedAction(t));
        ret += r.reward;
      } while (!r.done());
      INFO("goal " << t);
      CHECK(r.terminated);
      CHECK(ret > 3.0);
      CHECK(ret < 5.0);
    }
  }
  SECTION("reward on a hand-made step across the goal radius") {
    env.setTask({0.0, 1.0});
    env.setState(vec({0.0, 0.54 - 0.05, 0, 0, 0}));
    const double before = env.potential(Eigen::Vector2d(0.0, 0.49));
    const StepResult far = env.step(vec({0, 0}));
    CHECK(far.reward == Approx(0.0).margin(1e-15));
    CHECK_FALSE(far.terminated);
    env.setState(vec({0.0, 0.54 - 0.02, 0, 0, 0}));
    const StepResult at = env.step(vec({0, 0}));
    CHECK(at.terminated);
    CHECK(at.reward == Approx(3.0).margin(1e-15));
    CHECK(before == Approx(-0.05 / (2 * std::sqrt(2.0) * 0.58)));
  }
}

TEST_CASE("PointMassBarrier: tasks lie in the upper half; resets in the lower half",
          "[envs][barrier]") {
  PointMassBarrier env;
  CHECK_THROWS_AS(env.setTask({0.0, -0.5}), InvalidArgument);
  CHECK_THROWS_AS(env.setTask({0.0, 0.0}), InvalidArgument);
  CHECK_THROWS_AS(env.setState(vec({0.3, 0.0, 0, 0, 0})), InvalidArgument);  // inside the wall
  Rng rng(1);
  for (int i = 0; i < 200; ++i) REQUIRE(env.reset(rng)(1) <= -env.options().wallHalfThickness);
  const TaskFamily f = PointMassBarrier::taskFamily();
  CHECK(f.train.size() == 16);
  CHECK(f.evaluation == Task{0.0, 1.0});
  for (const Task& t : f.all()) CHECK(t[1] > 0);
}

// ---------------------------------------------------------------- reacher

TEST_CASE("Reacher: without damping and actuation energy is conserved to 1e-9 over 1000 steps",
          "[envs][reacher]") {
  ReacherOptions o;
  o.damping = 0.0;
  o.gear = 0.0;
  o.maxEpisodeSteps = 1000;
  Reacher env(o);
  env.setState(vec({0.3, 0.5, 2.0, -3.0, 0}));
  const double e0 = env.kineticEnergy();
  double drift = 0;
  for (int t = 0; t < 1000; ++t) {
    env.step(vec({0, 0}));
    REQUIRE(std::abs(env.observation()(1)) < o.wristLimit);  // away from the limit
    drift = std::max(drift, std::abs(env.kineticEnergy() - e0) / e0);
  }
  CHECK(drift < 1e-9);
}

TEST_CASE("Reacher: qd^T M qd / 2 equals the bodies' kinetic energy computed from geometry",
          "[envs][reacher]") {
  // Independent of the Lagrangian algebra: sum over the two rods (m = 0.04, I = m l^2 / 12 about
  // the centre) and the tip mass (0.004) of m |v|^2 / 2 + I w^2 / 2, with the velocities of the
  // centres from central differences of their positions along qd.
  const double l = 0.12, m = 0.04, mf = 0.004, I = m * l * l / 12;
  auto dir = [](double a) { return Eigen::Vector2d(std::cos(a), std::sin(a)); };
  auto centres = [&](const Eigen::Vector2d& q) {
    const Eigen::Vector2d elbow = l * dir(q(0));
    return std::array<Eigen::Vector2d, 3>{0.5 * l * dir(q(0)), elbow + 0.5 * l * dir(q(0) + q(1)),
                                          elbow + l * dir(q(0) + q(1))};
  };
  Reacher env;
  Rng rng(Catch::rngSeed());
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector2d q(uniform(rng, -3, 3), uniform(rng, -2.7, 2.7));
    const Eigen::Vector2d qd(uniform(rng, -5, 5), uniform(rng, -5, 5));
    env.setState(vec({q(0), q(1), qd(0), qd(1), 0}));
    const double eps = 1e-6;
    const auto a = centres(q + eps * qd), b = centres(q - eps * qd);
    std::array<double, 3> v2{};
    for (int k = 0; k < 3; ++k) v2[std::size_t(k)] = ((a[std::size_t(k)] - b[std::size_t(k)]) / (2 * eps)).squaredNorm();
    const double ke = 0.5 * m * v2[0] + 0.5 * I * qd(0) * qd(0) + 0.5 * m * v2[1] +
                      0.5 * I * (qd(0) + qd(1)) * (qd(0) + qd(1)) + 0.5 * mf * v2[2];
    REQUIRE(env.kineticEnergy() == Approx(ke).epsilon(1e-7));
  }
}

TEST_CASE("Reacher: with constant torque and no damping, energy gained = torque . angle moved",
          "[envs][reacher]") {
  // W = int tau . qd dt = tau . (q(T) - q(0)) for a constant tau: checks M, c and the gear.
  ReacherOptions o;
  o.damping = 0.0;
  Reacher env(o);
  env.setState(vec({0.0, 0.3, 0.0, 0.0, 0}));
  const Eigen::Vector2d u(0.3, -0.05), tau = 0.05 * u;
  double q1 = 0.0;  // unwrapped shoulder angle
  for (int t = 0; t < 10; ++t) {
    const double before = env.observation()(0);
    env.step(u);
    q1 += Reacher::wrapAngle(env.observation()(0) - before);
    REQUIRE(std::abs(env.observation()(1)) < 2.0);  // far from the wrist limit
  }
  const double work = tau(0) * q1 + tau(1) * (env.observation()(1) - 0.3);
  CHECK(env.kineticEnergy() == Approx(work).epsilon(1e-8));
}

TEST_CASE("Reacher: with damping and no actuation energy never increases, wrist limit holds",
          "[envs][reacher]") {
  ReacherOptions o;
  o.gear = 0.0;
  Reacher env(o);
  env.setState(vec({0.0, 2.5, 8.0, 15.0, 0}));  // drives the wrist into its limit
  double e = env.kineticEnergy();
  bool hitLimit = false;
  for (int t = 0; t < 500; ++t) {
    env.step(vec({0, 0}));
    REQUIRE(env.kineticEnergy() <= e * (1 + 1e-12));
    e = env.kineticEnergy();
    REQUIRE(std::abs(env.observation()(1)) <= o.wristLimit);
    hitLimit = hitLimit || std::abs(env.observation()(1)) > o.wristLimit - 0.02;
  }
  CHECK(hitLimit);
}

TEST_CASE("Reacher: random rollouts respect the bounds and never terminate", "[envs][reacher]") {
  Reacher env;
  Rng rng(Catch::rngSeed());
  env.reset(rng);
  int episodes = 0;
  for (int t = 0; t < 3000; ++t) {
    const StepResult r = env.step(randomAction(rng, 2.0));
    REQUIRE_FALSE(r.terminated);
    REQUIRE(std::abs(r.observation(1)) <= env.options().wristLimit);
    REQUIRE(r.observation(0) >= -std::numbers::pi);
    REQUIRE(r.observation(0) < std::numbers::pi);
    REQUIRE(env.fingertip().norm() <= 0.24 + 1e-12);
    if (r.truncated) {
      REQUIRE(env.elapsedSteps() == 500);
      ++episodes;
      env.reset(rng);
    }
  }
  CHECK(episodes == 6);
}

TEST_CASE("Reacher: reward and truncation on hand-made states", "[envs][reacher]") {
  Reacher env;
  env.setTask({std::numbers::pi / 2, 1.0});  // goal (0.2 sin, 0.2 cos) = (0.2, 0)
  CHECK(env.goal().isApprox(Eigen::Vector2d(0.2, 0.0), 1e-15));
  env.setState(vec({0.0, 0.0, 0.0, 0.0, 0}));  // arm straight along +x: tip (0.24, 0)
  CHECK(env.fingertip().isApprox(Eigen::Vector2d(0.24, 0.0)));
  StepResult r = env.step(vec({0, 0}));
  CHECK(r.reward == Approx(-0.04).epsilon(1e-12));
  CHECK(r.observation.isZero());
  env.setState(vec({0.0, 0.0, 0.0, 0.0, 0}));
  r = env.step(vec({-2.0, 5.0}));  // clipped to (-1, 1): control cost 0.1
  CHECK(r.reward == Approx(-r.info.goalDistance - 0.1).epsilon(1e-14));
  env.setState(vec({1.0, -1.0, 0.5, 0.5, 499}));
  r = env.step(vec({0, 0}));
  CHECK(r.truncated);
  CHECK_FALSE(r.terminated);
  CHECK_THROWS_AS(env.step(vec({0, 0})), InvalidArgument);
  CHECK_THROWS_AS(env.setState(vec({0.0, 3.0, 0, 0, 0})), InvalidArgument);  // past the wrist limit
  CHECK_THROWS_AS(env.setTask({0.0, 0.1}), InvalidArgument);                 // radius 0.02 < 0.05
}

TEST_CASE("Reacher: the scripted controller reaches the family's goals", "[envs][reacher]") {
  Reacher env;
  Rng rng(Catch::rngSeed());
  for (const Task& t : Reacher::taskFamily().all()) {
    env.setTask(t);
    env.reset(rng);
    StepResult r;
    do r = env.step(env.scriptedAction(t));
    while (!r.done());
    INFO("goal " << t);
    CHECK(r.info.goalDistance < 0.015);
  }
}

TEST_CASE("Reacher: the task family matches the paper", "[envs][reacher]") {
  const TaskFamily f = Reacher::taskFamily();
  REQUIRE(f.train.size() == 12);
  CHECK(f.train[0] == Task{0.0, 1.0});
  CHECK(f.train[5][0] == Approx(3 * std::numbers::pi / 4));
  CHECK(f.train[5][1] == 0.66);
  CHECK(f.train[11][0] == Approx(13 * std::numbers::pi / 8));
  CHECK(f.validation == std::vector<Task>{{3 * std::numbers::pi / 8, 0.5}});
  CHECK(f.evaluation == Task{5.5, 0.8});
  Reacher env;
  for (const Task& t : f.all()) CHECK_NOTHROW(env.setTask(t));
}

// ---------------------------------------------------------------- common

// The tasks of this file (issue 4's planar 2-D-action tasks); the cheetah and the Panda tasks,
// also in the registry, have their own tests (test_cheetah.cpp, test_panda.cpp).
const std::vector<std::string>& planarTaskNames() {
  static const std::vector<std::string> names{"point_mass", "point_mass_barrier", "reacher"};
  return names;
}

TEST_CASE("Environments: the same seed gives bit-identical rollouts", "[envs]") {
  for (const std::string& name : planarTaskNames()) {
    INFO(name);
    const AnyEnvironment env = makeEnvironment(name);
    const Trace a = rollout(env, 42, 1200), b = rollout(env, 42, 1200), c = rollout(env, 43, 1200);
    CHECK(a == b);
    CHECK_FALSE(a == c);
  }
}

TEST_CASE("Environments: setState replays a trajectory exactly", "[envs]") {
  for (const std::string& name : planarTaskNames()) {
    INFO(name);
    AnyEnvironment env = makeEnvironment(name);
    Rng rng(5);
    env.reset(rng);
    for (int t = 0; t < 37; ++t) env.step(randomAction(rng));
    const Eigen::VectorXd saved = env.state();
    std::vector<Eigen::VectorXd> actions;
    std::vector<StepResult> first;
    for (int t = 0; t < 50; ++t) {
      actions.push_back(randomAction(rng));
      first.push_back(env.step(actions.back()));
    }
    AnyEnvironment other = makeEnvironment(name);
    other.setTask(env.task());
    other.setState(saved);
    CHECK(other.elapsedSteps() == 37);
    for (int t = 0; t < 50; ++t) {
      const StepResult r = other.step(actions[static_cast<std::size_t>(t)]);
      REQUIRE(r.observation == first[static_cast<std::size_t>(t)].observation);
      REQUIRE(r.reward == first[static_cast<std::size_t>(t)].reward);
    }
    CHECK_THROWS_AS(other.setState(Eigen::VectorXd::Zero(3)), DimensionError);
    Eigen::VectorXd bad = saved;
    bad(4) = 0.5;  // fractional step counter
    CHECK_THROWS_AS(other.setState(bad), InvalidArgument);
  }
}

TEST_CASE("Environments: setState refuses states outside the declared bounds", "[envs]") {
  // The point mass's speed bound is g / d = 0.1 m/s (the implicit damping keeps it).
  PointMass pm;
  CHECK_THROWS_WITH(pm.setState(vec({0.0, 0.0, 5.0, 0.0, 0})), Contains("vx") && Contains("got 5"));
  CHECK_THROWS_WITH(pm.setState(vec({0.0, 0.0, 0.0, -0.2, 0})), Contains("vy"));
  pm.setState(vec({0.0, 0.0, 0.1, -0.1, 0}));  // at the bound
  CHECK(pm.state()(2) == 0.1);
  PointMassBarrier barrier;
  CHECK_THROWS_WITH(barrier.setState(vec({0.0, -0.3, 0.0, 5.0, 0})), Contains("vy"));
  // The reacher's shoulder angle is wrapped into [-pi, pi).
  Reacher reacher;
  CHECK_THROWS_WITH(reacher.setState(vec({100.0, 0.0, 0.0, 0.0, 0})), Contains("shoulder angle"));
  CHECK_THROWS_AS(reacher.setState(vec({-3.2, 0.0, 0.0, 0.0, 0})), InvalidArgument);
  reacher.setState(vec({3.1, 0.0, 0.0, 0.0, 0}));
  // A refused state leaves the environment unchanged; every reached state is accepted again.
  for (const std::string& name : planarTaskNames()) {
    INFO(name);
    AnyEnvironment env = makeEnvironment(name);
    Rng rng(11);
    env.reset(rng);
    const Eigen::VectorXd before = env.state();
    Eigen::VectorXd bad = before;
    bad(0) = 100.0;
    CHECK_THROWS_AS(env.setState(bad), InvalidArgument);
    CHECK(env.state() == before);
    for (int t = 0; t < 200; ++t) {
      if (env.step(randomAction(rng)).done()) env.reset(rng);
      REQUIRE_NOTHROW(env.setState(env.state()));
    }
  }
}

TEST_CASE("Environments: sizes, bounds and scenes", "[envs]") {
  for (const std::string& name : planarTaskNames()) {
    INFO(name);
    AnyEnvironment env = makeEnvironment(name);
    CHECK(std::string(env.name()) == name);  // (no string_view: catch_main may be C++14 under clang)
    CHECK(env.observationDim() == 4);
    CHECK(env.actionDim() == 2);
    CHECK(env.actionLow() == Eigen::VectorXd::Constant(2, -1.0));
    CHECK(env.actionHigh() == Eigen::VectorXd::Constant(2, 1.0));
    CHECK((env.observationLow().array() < env.observationHigh().array()).all());
    CHECK(env.hasScriptedAction());
    Rng rng(2);
    env.reset(rng);
    const Scene s = env.scene();
    REQUIRE(s.goal.has_value());
    CHECK(s.goal->center.isApprox(env.target<PointMass>()       ? env.target<PointMass>()->goal()
                                  : env.target<Reacher>()       ? env.target<Reacher>()->goal()
                                                                : env.target<PointMassBarrier>()->goal()));
    CHECK_FALSE(s.withoutGoal().goal.has_value());
    CHECK(s.withoutGoal().bodies.size() == s.bodies.size());
    REQUIRE_FALSE(s.bodies.empty());
    CHECK((s.bodies[0].center.array() >= s.lower.array()).all());
    CHECK((s.bodies[0].center.array() <= s.upper.array()).all());
  }
  const Scene barrier = PointMassBarrier().scene();
  CHECK(barrier.walls.size() == 2);
  Reacher r;
  r.setState(vec({std::numbers::pi / 2, 0.0, 0, 0, 0}));
  const Scene rs = r.scene();
  REQUIRE(rs.links.size() == 2);
  CHECK(rs.links[1].to.isApprox(Eigen::Vector2d(0.0, 0.24), 1e-12));
  CHECK(rs.bodies[0].center.isApprox(Eigen::Vector2d(0.0, 0.24), 1e-12));
}

TEST_CASE("Tasks: compare, print and serialize; families list 16/2, 16/2, 12/1 tasks", "[envs]") {
  const Task a{-0.75, 0.8}, b{-0.75, 0.8}, c{0.8, -0.75};
  CHECK(a == b);
  CHECK_FALSE(a == c);
  CHECK(a.toString() == "(-0.75, 0.8)");
  CHECK(Task{0.1 + 0.2}.toString() == "(0.30000000000000004)");
  BinaryWriter w;
  a.write(w);
  c.write(w);
  BinaryReader r(w.bytes(), "mem");
  CHECK(Task::read(r) == a);
  CHECK(Task::read(r) == c);
  r.expectEnd();

  const TaskFamily pm = makeTaskFamily("point_mass");
  CHECK(pm.train.size() == 16);
  CHECK(pm.validation.size() == 2);
  CHECK(pm.evaluation == Task{-0.75, 0.8});
  CHECK(pm.all().size() == 18);  // the evaluation goal is also a validation goal
  CHECK(pm.role(pm.all()[16]) == "validation");
  CHECK(pm.role(Task{1, 0}) == "train");
  CHECK(pm.role(Task{0.1, 0}).empty());
  const TaskFamily rf = makeTaskFamily("reacher");
  CHECK(rf.all().size() == 14);
  CHECK(rf.role(rf.all().back()) == "evaluation");
  for (std::size_t i = 0; i < pm.train.size(); ++i)
    for (std::size_t j = i + 1; j < pm.train.size(); ++j) CHECK_FALSE(pm.train[i] == pm.train[j]);
  CHECK(makeTaskFamily("point_mass_barrier").validation.size() == 2);
  CHECK(makeTaskFamily("reacher").train.size() == 12);
  PointMass env;
  CHECK_THROWS_AS(env.setTask({0.5}), DimensionError);
  CHECK_THROWS_AS(env.setTask({1.5, 0.0}), InvalidArgument);
  CHECK_THROWS_AS(env.setTask({std::nan(""), 0.0}), NonFiniteError);
}

TEST_CASE("EnvironmentRegistry: builds by name, copies deeply, rejects unknown names", "[envs]") {
  const EnvironmentRegistry reg = EnvironmentRegistry::builtin();
  const std::vector<std::string> names = reg.names();
  for (const char* n : {"point_mass", "point_mass_barrier", "reacher", "cheetah_velocity", "panda_reach", "panda_push"})
    CHECK(std::find(names.begin(), names.end(), n) != names.end());
  CHECK(names.size() == 6);
  CHECK_THROWS_WITH(reg.make("cheetah"),
                    Contains("metapref::EnvironmentRegistry::make(): unknown environment") &&
                        Contains("point_mass") && Contains("panda_push") && Contains("`cheetah`"));
  CHECK_THROWS_AS(makeTaskFamily("nope"), InvalidArgument);

  AnyEnvironment a = makeEnvironment("point_mass");
  Rng rng(1);
  a.reset(rng);
  AnyEnvironment b = a;
  b.step(vec({1, 1}));
  CHECK(a.elapsedSteps() == 0);
  CHECK(b.elapsedSteps() == 1);
  CHECK(a.target<Reacher>() == nullptr);
  REQUIRE(a.target<PointMass>() != nullptr);

  EnvironmentRegistry custom;
  PointMassOptions slow;
  slow.maxEpisodeSteps = 10;
  custom.add("short_point_mass", [slow] { return AnyEnvironment(PointMass(slow)); },
             [] { return PointMass::taskFamily(); });
  CHECK(custom.make("short_point_mass").maxEpisodeSteps() == 10);
  CHECK_FALSE(custom.contains("reacher"));

  // Per-family defaults: the barrier task has the paper's own schedule and SAC-replay data.
  const FamilyDefaults& barrier = reg.defaults("point_mass_barrier");
  CHECK(barrier.data == OfflineData::SacReplay);
  CHECK(barrier.queries == 200);
  CHECK(barrier.perSession == 5);
  CHECK(barrier.sessionEvery == 10000);
  CHECK(reg.defaults("point_mass").data == OfflineData::Behaviour);
  CHECK(reg.defaults("point_mass").queries == 36);
}

TEST_CASE("Options: validate() rejects bad constants", "[envs]") {
  PointMassOptions p;
  p.mass = 0;
  CHECK_THROWS_WITH(PointMass(p), Contains("PointMassOptions::validate(): mass"));
  ReacherOptions r;
  r.substeps = 0;
  CHECK_THROWS_AS(Reacher(r), InvalidArgument);
  PointMassBarrierOptions b;
  b.openingCenter = 0.56;
  CHECK_THROWS_AS(PointMassBarrier(b), InvalidArgument);
}

TEST_CASE("Environments: step throughput (informational)", "[envs][.slow]") {
  for (const std::string& name : planarTaskNames()) {
    AnyEnvironment env = makeEnvironment(name);
    Rng rng(1);
    env.reset(rng);
    const auto t0 = std::chrono::steady_clock::now();
    const int n = 200000;
    for (int i = 0; i < n; ++i)
      if (env.step(randomAction(rng)).done()) env.reset(rng);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    WARN(name << ": " << n / s << " steps/s");
  }
}
