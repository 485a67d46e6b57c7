// Tests of the planar cheetah: the mass matrix and bias forces against independently computed
// energies and derivatives, conservation laws in flight, resting contact, hinge limits, reward,
// replay and the task family.
#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

#include <Eigen/Eigenvalues>

#include <metapref/data/sac_data.hpp>
#include <metapref/envs/cheetah.hpp>

using namespace metapref;

namespace {

using Vec = Cheetah::Vec;
using Mat = Cheetah::Mat;

Vec randomConfiguration(Rng& rng) {
  Vec q;
  q(0) = uniform(rng, -1, 1);
  q(1) = uniform(rng, 0.5, 1.0);
  q(2) = uniform(rng, -0.5, 0.5);
  for (int j = 0; j < 6; ++j)
    q(3 + j) = uniform(rng, Cheetah::kLower[static_cast<std::size_t>(j)], Cheetah::kUpper[static_cast<std::size_t>(j)]);
  return q;
}

Vec randomVelocity(Rng& rng) {
  Vec v;
  for (int i = 0; i < 9; ++i) v(i) = normal(rng);
  return v;
}

// Bodies' kinetic energy from finite-difference velocities of the centres of mass and angles.
double bodyKineticEnergy(const Cheetah& c, const Vec& q, const Vec& qd) {
  const double h = 1e-6;
  const auto fp = c.frames(q + h * qd, Vec::Zero()), fm = c.frames(q - h * qd, Vec::Zero());
  double T = 0;
  for (int i = 0; i < 7; ++i) {
    const auto u = static_cast<std::size_t>(i);
    const Eigen::Vector2d v = (fp.com[u] - fm.com[u]) / (2 * h);
    const double w = (fp.angle[u] - fm.angle[u]) / (2 * h);
    T += 0.5 * c.tree().body(i).mass * v.squaredNorm() + 0.5 * c.tree().body(i).inertia * w * w;
  }
  for (int j = 0; j < 6; ++j) T += 0.5 * c.options().armature * qd(3 + j) * qd(3 + j);
  return T;
}

CheetahOptions flight() {
  CheetahOptions o;
  o.actuation = false;
  o.contact = false;
  o.jointDamping = false;
  o.jointLimits = false;
  return o;
}

Eigen::VectorXd stateOf(const Vec& q, const Vec& qd) {
  Eigen::VectorXd s(19);
  s << q, qd, 0.0;
  return s;
}

}  // namespace

static_assert(Environment<Cheetah>);

TEST_CASE("Cheetah: the mass matrix is symmetric positive definite and gives the bodies' kinetic energy",
          "[envs][cheetah]") {
  const Cheetah c;
  Rng rng(1);
  for (int k = 0; k < 20; ++k) {
    const Vec q = randomConfiguration(rng), qd = randomVelocity(rng);
    const Mat M = c.massMatrix(q);
    CHECK((M - M.transpose()).cwiseAbs().maxCoeff() == 0.0);
    const Eigen::SelfAdjointEigenSolver<Mat> eig(M);
    CHECK(eig.eigenvalues().minCoeff() > 1e-3);
    const double T = 0.5 * qd.dot(M * qd), Tb = bodyKineticEnergy(c, q, qd);
    CHECK(std::abs(T - Tb) <= 1e-7 * (1 + Tb));
    // Translating the base adds m_total v^2 / 2.
    CHECK(M(0, 0) == Approx(c.tree().totalMass()).epsilon(1e-12));
    CHECK(M(1, 1) == Approx(14.01).epsilon(1e-12));
  }
}

TEST_CASE("Cheetah: bias forces equal Mdot qd - dT/dq + dV/dq (Lagrange, by finite differences)",
          "[envs][cheetah]") {
  const Cheetah c;
  Rng rng(2);
  const double g = c.options().gravity, h = 1e-6;
  for (int k = 0; k < 10; ++k) {
    const Vec q = randomConfiguration(rng), qd = randomVelocity(rng);
    Mat M;
    Vec b;
    c.tree().dynamics(c.frames(q, qd), g, M, b);
    const Vec mdot = (c.massMatrix(q + h * qd) - c.massMatrix(q - h * qd)) * qd / (2 * h);
    Vec lag;
    for (int i = 0; i < 9; ++i) {
      Vec e = Vec::Zero();
      e(i) = h;
      const double dT = (0.5 * qd.dot(c.massMatrix(q + e) * qd) - 0.5 * qd.dot(c.massMatrix(q - e) * qd)) / (2 * h);
      const double dV = (c.tree().potentialEnergy(c.frames(q + e, qd), g) -
                         c.tree().potentialEnergy(c.frames(q - e, qd), g)) / (2 * h);
      lag(i) = mdot(i) - dT + dV;
    }
    INFO("b = " << b.transpose() << "\nLagrange = " << lag.transpose());
    CHECK((b - lag).cwiseAbs().maxCoeff() <= 1e-5 * (1 + b.cwiseAbs().maxCoeff()));
  }
}

TEST_CASE("Cheetah: in flight without actuation, contact or damping, energy is conserved (gravity on)",
          "[envs][cheetah]") {
  // Symplectic Euler with h = 1 ms: the internal motion's energy error oscillates with O(h)
  // amplitude, and the free fall of the centre of mass lags by g h t / 2 (error m g^2 h t / 2).
  // Bound: 1e-3 of the largest kinetic energy over a 5 s flight (measured about 3e-4).
  Cheetah c(flight());
  Rng rng(3);
  for (int k = 0; k < 3; ++k) {
    Vec q = Vec::Zero();
    q(1) = 10;
    for (int j = 0; j < 6; ++j) q(3 + j) = 0.5 * uniform(rng, Cheetah::kLower[static_cast<std::size_t>(j)], Cheetah::kUpper[static_cast<std::size_t>(j)]);
    c.setState(stateOf(q, randomVelocity(rng)));
    const double E0 = c.kineticEnergy() + c.potentialEnergy();
    double worst = 0, scale = c.kineticEnergy();
    for (int t = 0; t < 100; ++t) {
      c.step(Eigen::VectorXd::Constant(6, 0.7));  // ignored: actuation off
      worst = std::max(worst, std::abs(c.kineticEnergy() + c.potentialEnergy() - E0));
      scale = std::max(scale, c.kineticEnergy());
    }
    INFO("largest kinetic energy " << scale << " J, worst energy error " << worst << " J");
    CHECK(worst <= 1e-3 * scale);
  }
  // Without gravity (no fall): the internal motion's error alone, below 5e-3 of the energy
  // (measured 1.6e-3 with the springs on and random unit joint rates).
  CheetahOptions o = flight();
  o.gravity = 0;
  Cheetah z(o);
  Vec q = Vec::Zero();
  q(1) = 1;
  z.setState(stateOf(q, randomVelocity(rng)));
  const double E0 = z.kineticEnergy() + z.potentialEnergy();
  double worst = 0;
  for (int t = 0; t < 100; ++t) {
    z.step(Eigen::VectorXd::Zero(6));
    worst = std::max(worst, std::abs(z.kineticEnergy() + z.potentialEnergy() - E0));
  }
  INFO("zero gravity: energy " << E0 << " J, worst error " << worst << " J");
  CHECK(worst <= 5e-3 * E0);
}

TEST_CASE("Cheetah: in flight under zero gravity, linear momentum in x and z is conserved to O(h)",
          "[envs][cheetah]") {
  // The scheme conserves M(q_k) qd exactly in the base rows only to first order, so |p| changes by
  // O(h).  Bound: 5e-3 of |p| over 5 s at h = 1 ms, and four times finer substeps shrink it at
  // least 3-fold (first-order convergence).
  auto worstChange = [](int substeps, std::uint64_t seed) {
    CheetahOptions o = flight();
    o.gravity = 0;
    o.substeps = substeps;
    Cheetah c(o);
    Rng rng(seed);
    Vec q = Vec::Zero();
    q(1) = 1;
    c.setState(stateOf(q, 2 * randomVelocity(rng)));
    const Eigen::Vector2d p0 = c.linearMomentum();
    double worst = 0;
    for (int t = 0; t < 100; ++t) {
      c.step(Eigen::VectorXd::Zero(6));
      worst = std::max(worst, (c.linearMomentum() - p0).norm());
    }
    return std::pair{worst, p0.norm()};
  };
  for (std::uint64_t seed : {4u, 5u}) {
    const auto [coarse, p] = worstChange(50, seed);
    const auto [fine, p2] = worstChange(200, seed);
    INFO("|p| " << p << ", worst change " << coarse << " at h = 1 ms, " << fine << " at h = 0.25 ms");
    CHECK(coarse <= 5e-3 * p);
    CHECK(fine <= coarse / 3);
    CHECK(p2 == p);
  }
}

TEST_CASE("Cheetah: at rest on the ground the body settles and does not sink", "[envs][cheetah]") {
  // Measured: about 3 mm of penetration at rest (weight over the toe springs); bound 6 mm.
  Cheetah c;
  Rng rng(5);
  for (int k = 0; k < 3; ++k) {
    c.reset(rng);
    for (int t = 0; t < 60; ++t) c.step(Eigen::VectorXd::Zero(6));  // 3 s to settle
    const double z = c.positions()(1);
    double worst = 0, speed = 0;
    for (int t = 0; t < 40; ++t) {
      c.step(Eigen::VectorXd::Zero(6));
      worst = std::max(worst, c.penetration());
      speed = std::max(speed, c.velocities().norm());
    }
    INFO("rest height " << z << ", worst penetration " << worst << ", worst speed " << speed);
    CHECK(worst > 0);        // it stands on the ground
    CHECK(worst <= 0.006);   // and does not sink into it
    CHECK(speed < 0.05);
    CHECK(std::abs(c.positions()(1) - z) < 0.005);  // settled: the height holds within 5 mm
  }
}

TEST_CASE("Cheetah: hinge ranges hold under random full-scale torques; actions are checked",
          "[envs][cheetah]") {
  Cheetah c;
  Rng rng(6);
  c.reset(rng);
  bool touched = false;
  for (int t = 0; t < 500; ++t) {
    Eigen::VectorXd a(6);
    for (int j = 0; j < 6; ++j) a(j) = uniform(rng, -1, 1) > 0 ? 3.0 : -3.0;  // clipped to +-1
    const StepResult r = c.step(a);
    REQUIRE(r.observation.allFinite());
    for (int j = 0; j < 6; ++j) {
      const auto u = static_cast<std::size_t>(j);
      REQUIRE(c.positions()(3 + j) >= Cheetah::kLower[u]);
      REQUIRE(c.positions()(3 + j) <= Cheetah::kUpper[u]);
      touched = touched || c.positions()(3 + j) == Cheetah::kLower[u] || c.positions()(3 + j) == Cheetah::kUpper[u];
    }
    CHECK(r.reward <= -0.1 * 6 + 1e-12);  // ||clip(a)||^2 = 6
    CHECK(r.truncated == (t == 499));
    CHECK_FALSE(r.terminated);
  }
  CHECK(touched);
  c.reset(rng);
  CHECK_THROWS_AS(c.step(Eigen::VectorXd::Zero(5)), DimensionError);
  CHECK_THROWS_AS(c.step(Eigen::VectorXd::Constant(6, std::nan(""))), NonFiniteError);
}

TEST_CASE("Cheetah: reward -|v_x - v*| - 0.1 ||a||^2 on a uniformly translating body", "[envs][cheetah]") {
  CheetahOptions o = flight();
  o.gravity = 0;
  o.jointSprings = false;
  Cheetah c(o);
  c.setTask({1.5});
  Vec q = Vec::Zero(), qd = Vec::Zero();
  q(1) = 1;
  qd(0) = 2.0;
  c.setState(stateOf(q, qd));
  Eigen::VectorXd a = Eigen::VectorXd::Zero(6);
  a(0) = 0.5;  // ignored by the dynamics (actuation off), charged by the reward
  const StepResult r = c.step(a);
  CHECK(r.reward == Approx(-0.5 - 0.1 * 0.25).epsilon(1e-9));
  CHECK(r.info.goalDistance == Approx(0.5).epsilon(1e-9));
  CHECK_FALSE(r.info.success);
  CHECK(c.positions()(0) == Approx(0.1).epsilon(1e-12));
  CHECK(r.observation.size() == 17);
  CHECK(r.observation(0) == Approx(1.0));   // z first, x not observed
  CHECK(r.observation(8) == Approx(2.0));   // then the velocities, xd first
}

TEST_CASE("Cheetah: same seed gives bit-identical rollouts and setState replays exactly",
          "[envs][cheetah]") {
  auto run = [](std::uint64_t seed, std::vector<Eigen::VectorXd>* states) {
    Cheetah c;
    Rng rng(seed);
    std::vector<Eigen::VectorXd> out;
    c.reset(rng);
    for (int t = 0; t < 120; ++t) {
      Eigen::VectorXd a(6);
      for (int j = 0; j < 6; ++j) a(j) = uniform(rng, -1, 1);
      if (states) states->push_back(c.state());
      out.push_back(c.step(a).observation);
    }
    return out;
  };
  std::vector<Eigen::VectorXd> states;
  const auto a = run(9, &states), b = run(9, nullptr), d = run(10, nullptr);
  CHECK(a == b);
  CHECK_FALSE(a == d);
  // Replay from a mid-episode state.
  Cheetah c, other;
  Rng rng(9);
  c.reset(rng);
  Rng actions(11);
  for (int t = 0; t < 30; ++t) c.step(Eigen::VectorXd::Constant(6, uniform(actions, -1, 1)));
  const Eigen::VectorXd saved = c.state();
  std::vector<Eigen::VectorXd> acts, obs;
  for (int t = 0; t < 30; ++t) {
    acts.emplace_back(Eigen::VectorXd::Constant(6, uniform(actions, -1, 1)));
    obs.push_back(c.step(acts.back()).observation);
  }
  other.setState(saved);
  CHECK(other.elapsedSteps() == 30);
  for (int t = 0; t < 30; ++t) REQUIRE(other.step(acts[static_cast<std::size_t>(t)]).observation == obs[static_cast<std::size_t>(t)]);
  Eigen::VectorXd bad = saved;
  bad(3) = 2.0;  // back thigh beyond its range
  CHECK_THROWS_AS(other.setState(bad), InvalidArgument);
  CHECK_THROWS_AS(other.setState(Eigen::VectorXd::Zero(5)), DimensionError);
  // A base under the ground (one step used to launch it from z = -5 to 8.8 m) is refused and
  // changes nothing; every state of a random-action run is accepted again.
  bad = saved;
  bad(1) = -5.0;
  const Eigen::VectorXd before = other.state();
  CHECK_THROWS_WITH(other.setState(bad), Catch::Matchers::Contains("under the ground"));
  CHECK(other.state() == before);
  for (const auto& s : states) REQUIRE_NOTHROW(other.setState(s));
  CheetahOptions noContact;
  noContact.contact = false;  // falling through the ground is then a valid state
  Cheetah ghost(noContact);
  REQUIRE_NOTHROW(ghost.setState(bad));
}

TEST_CASE("Cheetah: task family 0.25..2.75 with 1.5 held out, bounds, scene, options", "[envs][cheetah]") {
  const TaskFamily f = Cheetah::taskFamily();
  CHECK(f.env == "cheetah_velocity");
  CHECK(f.train.size() == 8);
  CHECK(f.validation == std::vector<Task>{{0.75}, {2.25}});
  CHECK(f.evaluation == Task{1.5});
  CHECK(f.all().size() == 11);
  for (const Task& t : f.all()) CHECK(std::fmod(t[0] * 4, 1.0) == 0.0);
  Cheetah c;
  CHECK(c.observationDim() == 17);
  CHECK(c.actionDim() == 6);
  CHECK(c.maxEpisodeSteps() == 500);
  CHECK((c.observationLow().array() < c.observationHigh().array()).all());
  Rng rng(1);
  const Observation o = c.reset(rng);
  CHECK((o.array() >= c.observationLow().array()).all());
  CHECK((o.array() <= c.observationHigh().array()).all());
  const Scene s = c.scene();
  CHECK(s.links.size() == 7);
  CHECK(s.bodies.size() == 8);
  CHECK(s.walls.size() == 1);
  CHECK_FALSE(s.goal.has_value());
  CHECK_THROWS_AS(c.setTask({1.0, 2.0}), DimensionError);
  CheetahOptions bad;
  bad.substeps = 0;
  CHECK_THROWS_AS(Cheetah(bad), InvalidArgument);
}

TEST_CASE("collectSacDataset: SAC replay data per task at a tiny budget, deterministic for any thread count",
          "[data][sac][cheetah]") {
  SacDataOptions o;
  o.stepsPerTask = 250;
  o.warmupSteps = 100;
  o.sac.hidden = {16, 16};
  o.sac.batchSize = 32;
  CheetahOptions co;
  co.maxEpisodeSteps = 100;  // several episodes within the budget
  const Cheetah env(co);
  const std::vector<Task> tasks{{0.5}, {2.5}};
  Rng rng(12);
  std::vector<SacTaskReport> reports;
  const TransitionDataset ds = collectSacDataset(env, tasks, o, rng, &reports);
  CHECK(ds.envName() == "cheetah_velocity");
  REQUIRE(ds.taskCount() == 2);
  CHECK(ds.tasks() == tasks);
  CHECK(ds.transitionCount() == 500);
  REQUIRE(reports.size() == 2);
  for (std::size_t k = 0; k < 2; ++k) {
    const TaskData& d = ds.taskData(k);
    d.validate("test");
    CHECK(reports[k].updates == 150);
    CHECK(reports[k].episodeReturns.size() == 2);  // episodes end at 100 and 200; the third is cut
    CHECK(d.truncated[99] == 1);
    CHECK(d.truncated[199] == 1);
    CHECK(d.truncated[249] == 1);  // cut by the budget
    CHECK(d.truncated[150] == 0);
    double total = 0;
    for (Eigen::Index t = 0; t < 100; ++t) total += d.rewards(t);
    CHECK(total == Approx(reports[k].episodeReturns[0]));
    CHECK(d.actions.cwiseAbs().maxCoeff() <= 1.0);
    for (Eigen::Index t = 0; t < d.size(); ++t) {
      // r = -|v_x - v*| - 0.1 ||a||^2: the speed error is r + 0.1 ||a||^2 <= 0.
      REQUIRE(d.rewards(t) + 0.1 * d.actions.row(t).squaredNorm() <= 1e-12);
      if (t + 1 < d.size() && !d.truncated[static_cast<std::size_t>(t)])
        REQUIRE(d.nextObservations.row(t) == d.observations.row(t + 1));
    }
  }
  // The same seed gives the same data with two threads; another seed differs.
  o.threads = 2;
  Rng again(12);
  CHECK(collectSacDataset(env, tasks, o, again) == ds);
  Rng other(13);
  CHECK_FALSE(collectSacDataset(env, tasks, o, other) == ds);
  o.warmupSteps = -1;
  CHECK_THROWS_AS(collectSacDataset(env, tasks, o, rng), InvalidArgument);
}
