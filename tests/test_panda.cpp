// Tests of the kinematic Franka Panda: forward kinematics against a separately written DH
// product and Franka's known poses, the Jacobian against finite differences, IK accuracy and
// limits, the reach and push tasks, the push model and the scripted expert, the data mix.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include <Eigen/Geometry>

#include <metapref/data/collect.hpp>
#include <metapref/envs/any_environment.hpp>
#include <metapref/envs/cheetah.hpp>
#include <metapref/envs/panda_push.hpp>
#include <metapref/envs/panda_reach.hpp>

using namespace metapref;
using Joints = PandaKinematics::Joints;

namespace {

constexpr double pi = std::numbers::pi;

// Modified DH written independently of the library: Rot_x(alpha) * Trans_x(a) * Rot_z(theta) *
// Trans_z(d), each factor built from Eigen's geometry module, parameters typed in again.
Eigen::Vector3d referenceFlange(const Joints& q) {
  const double a[7] = {0, 0, 0, 0.0825, -0.0825, 0, 0.088};
  const double d[7] = {0.333, 0, 0.316, 0, 0.384, 0, 0};
  const double alpha[7] = {0, -pi / 2, pi / 2, pi / 2, -pi / 2, pi / 2, pi / 2};
  Eigen::Affine3d T = Eigen::Affine3d::Identity();
  for (int i = 0; i < 7; ++i) {
    T = T * Eigen::AngleAxisd(alpha[i], Eigen::Vector3d::UnitX()) * Eigen::Translation3d(a[i], 0, 0) *
        Eigen::AngleAxisd(q(i), Eigen::Vector3d::UnitZ()) * Eigen::Translation3d(0, 0, d[i]);
  }
  T = T * Eigen::Translation3d(0, 0, 0.107);
  return T.translation();
}

Joints randomJoints(Rng& rng, double margin = 0.0) {
  Joints q;
  for (int i = 0; i < 7; ++i) {
    const auto u = static_cast<std::size_t>(i);
    q(i) = uniform(rng, PandaKinematics::kLower[u] + margin, PandaKinematics::kUpper[u] - margin);
  }
  return q;
}

Eigen::Vector3d rotationLog(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

}  // namespace

TEST_CASE("Panda FK: Franka's ready pose and the authors' reset pose", "[envs][panda]") {
  Joints ready;
  ready << 0, -pi / 4, 0, -3 * pi / 4, 0, pi / 2, pi / 4;
  const Eigen::Vector3d e = PandaKinematics::endEffector(ready);
  INFO("ready flange " << e.transpose());
  CHECK((e - Eigen::Vector3d(0.307, 0.0, 0.590)).norm() < 1e-3);  // Franka's documented value
  CHECK((PandaKinematics::fingertip(ready) - Eigen::Vector3d(0.307, 0.0, 0.487)).norm() < 1e-3);
  // Reset pose: upper arm vertical, forearm horizontal, flange pointing down (by hand).
  const Eigen::Vector3d h = PandaKinematics::endEffector(PandaKinematics::home());
  CHECK((h - Eigen::Vector3d(0.0825 + 0.384 + 0.088, 0, 0.333 + 0.316 + 0.0825 - 0.107)).norm() < 1e-12);
  const Eigen::Matrix3d R = PandaKinematics::flangePose(PandaKinematics::home()).block<3, 3>(0, 0);
  CHECK(R.col(2).isApprox(Eigen::Vector3d(0, 0, -1), 1e-12));
  CHECK(std::abs(R.determinant() - 1.0) < 1e-12);
}

TEST_CASE("Panda FK: matches a separately written DH product at random configurations", "[envs][panda]") {
  Rng rng(1);
  double worst = 0;
  for (int k = 0; k < 200; ++k) {
    const Joints q = randomJoints(rng);
    worst = std::max(worst, (PandaKinematics::endEffector(q) - referenceFlange(q)).norm());
    const auto T = PandaKinematics::flangePose(q);
    const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
    REQUIRE((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-12);
  }
  INFO("worst difference " << worst << " m");
  CHECK(worst < 1e-3);
  CHECK(worst < 1e-12);  // the same product in floating point, in practice
}

TEST_CASE("Panda Jacobian: linear and angular columns match finite differences", "[envs][panda]") {
  Rng rng(2);
  const double h = 1e-6;
  for (int k = 0; k < 50; ++k) {
    const Joints q = randomJoints(rng);
    const PandaKinematics::Jacobian J = PandaKinematics::jacobian(q);
    const Eigen::Matrix3d R0 = PandaKinematics::flangePose(q).block<3, 3>(0, 0);
    for (int i = 0; i < 7; ++i) {
      Joints qp = q, qm = q;
      qp(i) += h;
      qm(i) -= h;
      const Eigen::Vector3d dv = (PandaKinematics::endEffector(qp) - PandaKinematics::endEffector(qm)) / (2 * h);
      const Eigen::Matrix3d Rp = PandaKinematics::flangePose(qp).block<3, 3>(0, 0);
      const Eigen::Matrix3d Rm = PandaKinematics::flangePose(qm).block<3, 3>(0, 0);
      const Eigen::Vector3d dw = (rotationLog(Rp * R0.transpose()) - rotationLog(Rm * R0.transpose())) / (2 * h);
      REQUIRE((J.block<3, 1>(0, i) - dv).norm() < 1e-7);
      REQUIRE((J.block<3, 1>(3, i) - dw).norm() < 1e-7);
    }
  }
}

TEST_CASE("Panda IK: reaches reachable poses within 1 mm and respects the limits", "[envs][panda]") {
  Rng rng(3);
  int solved = 0, total = 0;
  double worst = 0;
  for (int k = 0; k < 100; ++k) {
    // A reachable pose: FK of a configuration near home, solved from home.
    Joints target = PandaKinematics::home();
    for (int i = 0; i < 7; ++i) target(i) += uniform(rng, -0.6, 0.6);
    target = PandaKinematics::clampToLimits(target);
    const auto T = PandaKinematics::flangePose(target);
    Joints q = PandaKinematics::home();
    const PandaIkResult r = PandaKinematics::solveIk(q, T.block<3, 1>(0, 3), T.block<3, 3>(0, 0), {.maxIterations = 200});
    REQUIRE(PandaKinematics::withinLimits(q));
    ++total;
    if (r.converged) ++solved;
    worst = std::max(worst, r.positionError);
    CHECK(r.positionError == Approx((PandaKinematics::endEffector(q) - T.block<3, 1>(0, 3)).norm()));
  }
  INFO("solved " << solved << " / " << total << ", worst position error " << worst);
  CHECK(solved >= 95);
  // Pointing-down targets in the table-top region the tasks use (x 0.3..0.6, |y| <= 0.3,
  // z 0.12..0.5: all reachable pointing down; e.g. (0.63, -0.34, 0.59) is not, even from 50
  // random starts).
  const Eigen::Matrix3d down = PandaKinematics::flangePose(PandaKinematics::home()).block<3, 3>(0, 0);
  double worstDown = 0;
  for (int k = 0; k < 200; ++k) {
    const Eigen::Vector3d p(uniform(rng, 0.3, 0.6), uniform(rng, -0.3, 0.3), uniform(rng, 0.12, 0.5));
    Joints q = PandaKinematics::home();
    const PandaIkResult r = PandaKinematics::solveIk(q, p, down);
    REQUIRE(PandaKinematics::withinLimits(q));
    worstDown = std::max(worstDown, r.positionError);
  }
  INFO("pointing down: worst position error " << worstDown);
  CHECK(worstDown < 1e-3);
  // Unreachable targets: the solve stays within the limits and never ends worse than it started.
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector3d p(uniform(rng, -2, 2), uniform(rng, -2, 2), uniform(rng, -1, 2));
    Joints q = randomJoints(rng), q0 = q;
    PandaIkOptions none;
    none.maxIterations = 0;  // errors at the start, q unchanged
    const PandaIkResult start = PandaKinematics::solveIk(q0, p, down, none);
    const PandaIkResult r = PandaKinematics::solveIk(q, p, down);
    REQUIRE(PandaKinematics::withinLimits(q));
    auto cost = [](const PandaIkResult& x) {
      return x.positionError * x.positionError + 0.25 * x.orientationError * x.orientationError;
    };
    CHECK(cost(r) <= cost(start));
    CHECK_FALSE(r.converged);
  }
}

TEST_CASE("Panda IK and setState: a non-finite target or a flange outside the box is refused", "[envs][panda]") {
  const Eigen::Matrix3d down = PandaKinematics::flangePose(PandaKinematics::home()).block<3, 3>(0, 0);
  Joints q = PandaKinematics::home();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(PandaKinematics::solveIk(q, Eigen::Vector3d(0.4, nan, 0.3), down),
                    Catch::Matchers::Contains("target"));
  CHECK_THROWS_AS(PandaKinematics::solveIk(q, Eigen::Vector3d(0.4, 0.0, 0.3), down * nan), NonFiniteError);
  CHECK(q == PandaKinematics::home());
  // Joints within their limits whose flange lies outside the workspace box (below the table):
  // q2 = 1.7 tips the arm forward and down.
  Joints low = PandaKinematics::home();
  low(1) = 1.7;
  REQUIRE(PandaKinematics::withinLimits(low));
  REQUIRE(PandaKinematics::endEffector(low).z() < PandaArmOptions{}.workspaceLow.z() - 0.01);
  PandaReach reach;
  Eigen::VectorXd s = reach.state();
  s.head<7>() = low;
  CHECK_THROWS_WITH(reach.setState(s), Catch::Matchers::Contains("end-effector z"));
  PandaPush push;
  Eigen::VectorXd p = push.state();
  p.head<7>() = low;
  CHECK_THROWS_WITH(push.setState(p), Catch::Matchers::Contains("end-effector z"));
}

TEST_CASE("PandaReach: steps move at most 5 cm per axis inside the box, orientation held", "[envs][panda]") {
  PandaReach env;
  Rng rng(4);
  const PandaArmOptions& arm = env.options().arm;
  for (int ep = 0; ep < 3; ++ep) {
    Observation o = env.reset(rng);
    for (int t = 0; t < 100; ++t) {
      Eigen::VectorXd a(3);
      for (int i = 0; i < 3; ++i) a(i) = uniform(rng, -1.5, 1.5);
      const Eigen::Vector3d target = env.arm().clipToWorkspace(o + 0.05 * a.cwiseMax(-1.0).cwiseMin(1.0));
      const StepResult r = env.step(a);
      // At most 5 cm per axis plus the IK's miss of the (possibly unreachable) target, and never
      // further from the target than before.
      const double miss = (r.observation - target).norm();
      REQUIRE(((r.observation - o).cwiseAbs().array() <= 0.05 + miss + 1e-12).all());
      REQUIRE(miss <= (o - target).norm() + 0.5 * 0.1 + 1e-12);  // orientation may trade at most w * 0.1 rad
      REQUIRE((r.observation.array() >= arm.workspaceLow.array() - 0.01).all());
      REQUIRE((r.observation.array() <= arm.workspaceHigh.array() + 0.01).all());
      REQUIRE(PandaKinematics::withinLimits(env.arm().joints()));
      const double d = (r.observation - env.goal()).norm();
      REQUIRE(r.reward == Approx(-d * d));
      REQUIRE(r.info.success == (d < 0.025));
      REQUIRE(r.truncated == (t == 99));
      o = r.observation;
    }
  }
  // Small moves inside the reachable region are tracked to a millimetre, orientation held.
  env.reset(rng);
  Eigen::VectorXd s = env.state();
  s.head<7>() = PandaKinematics::home();
  env.setState(s);
  const Eigen::Vector3d e0 = env.observation();
  env.step(Eigen::Vector3d(-0.4, 0.6, -1.0));
  CHECK((env.observation() - (e0 + Eigen::Vector3d(-0.02, 0.03, -0.05))).norm() < 1e-3);
  const Eigen::Matrix3d R = PandaKinematics::flangePose(env.arm().joints()).block<3, 3>(0, 0);
  CHECK(R.isApprox(env.arm().heldRotation(), 1e-2));
}

TEST_CASE("PandaReach: family, scripted controller reaches both evaluation goals, replay", "[envs][panda]") {
  const TaskFamily f = PandaReach::taskFamily();
  CHECK(f.train.size() == 75);
  CHECK(f.validation.size() == 10);
  CHECK(f.validation[0] == Task{0.45, -0.3, 0.25});
  CHECK(f.evaluation == Task{0.55, 0.35, 0.125});
  CHECK(PandaReach::taskFamily().train == f.train);  // fixed seed
  for (const Task& t : f.train)
    for (int i = 0; i < 3; ++i) {
      CHECK(t[static_cast<std::size_t>(i)] >= PandaReach::goalLow()(i));
      CHECK(t[static_cast<std::size_t>(i)] <= PandaReach::goalHigh()(i));
    }
  PandaReach env;
  Rng rng(5);
  for (const Task& t : {f.evaluation, f.validation[0]}) {
    env.setTask(t);
    EpisodeSummary s = runEpisode(env, [&](const PandaReach& e, const Observation&, Rng&) { return e.scriptedAction(t); }, rng);
    INFO(t << ": final distance " << s.finalGoalDistance);
    CHECK(s.success);
    CHECK(s.finalGoalDistance < 0.005);
  }
  // Replay.
  env.reset(rng);
  for (int i = 0; i < 10; ++i) env.step(Eigen::Vector3d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1)));
  const Eigen::VectorXd saved = env.state();
  std::vector<Eigen::VectorXd> acts, obs;
  for (int i = 0; i < 20; ++i) {
    acts.emplace_back(Eigen::Vector3d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1)));
    obs.push_back(env.step(acts.back()).observation);
  }
  PandaReach other;
  other.setState(saved);
  for (int i = 0; i < 20; ++i) REQUIRE(other.step(acts[static_cast<std::size_t>(i)]).observation == obs[static_cast<std::size_t>(i)]);
  Eigen::VectorXd bad = saved;
  bad(3) = 0.5;  // q4 above its limit
  CHECK_THROWS_AS(other.setState(bad), InvalidArgument);
  CHECK(env.scene().goal.has_value());
  CHECK(env.scene().links.size() >= 5);
}

TEST_CASE("PandaPush: the push model moves the block only on contact and never through the finger",
          "[envs][panda]") {
  const PandaPushOptions o;
  Rng rng(6);
  int touches = 0;
  for (int k = 0; k < 2000; ++k) {
    Eigen::Vector2d block(0.5, 0.0);
    const Eigen::Vector3d from(uniform(rng, 0.38, 0.62), uniform(rng, -0.12, 0.12), uniform(rng, 0.0, 0.08));
    const Eigen::Vector3d to = from + Eigen::Vector3d(uniform(rng, -0.07, 0.07), uniform(rng, -0.07, 0.07), uniform(rng, -0.03, 0.03));
    if (from.z() < 0.05 && PandaPush::overlapOf(block, from.head<2>(), o).second > 0) continue;  // starts inside
    const Eigen::Vector2d before = block;
    const bool touched = PandaPush::pushBlock(block, from, to, o);
    // Did the swept disc come within reach of the block's square at table height?
    bool near = false;
    for (int s = 0; s <= 200; ++s) {
      const Eigen::Vector3d p = from + (to - from) * (s / 200.0);
      if (p.z() < 0.05 && PandaPush::overlapOf(before, p.head<2>(), o).second > -1e-3) near = true;
    }
    if (!near) REQUIRE(block == before);
    if (!touched) REQUIRE(block == before);
    touches += touched;
    if (to.z() < 0.05) REQUIRE(PandaPush::overlapOf(block, to.head<2>(), o).second <= 1e-12);
  }
  CHECK(touches > 100);
  // Face-on push: the block advances with the finger beyond first contact.
  Eigen::Vector2d block(0.5, 0.0);
  PandaPush::pushBlock(block, Eigen::Vector3d(0.40, 0.0, 0.02), Eigen::Vector3d(0.50, 0.0, 0.02), o);
  CHECK(block.x() == Approx(0.50 + 0.025 + 0.01).epsilon(1e-9));
  CHECK(block.y() == 0.0);
  // Above the block nothing happens.
  block = Eigen::Vector2d(0.5, 0.0);
  CHECK_FALSE(PandaPush::pushBlock(block, Eigen::Vector3d(0.40, 0.0, 0.06), Eigen::Vector3d(0.60, 0.0, 0.06), o));
  CHECK(block == Eigen::Vector2d(0.5, 0.0));
  // An oblique push beyond the friction cone slides along the face: less sideways motion than the finger.
  block = Eigen::Vector2d(0.5, 0.0);
  PandaPush::pushBlock(block, Eigen::Vector3d(0.46, 0.0, 0.02), Eigen::Vector3d(0.48, 0.05, 0.02), o);
  CHECK(block.y() < 0.05);
}

TEST_CASE("PandaPush: in episodes the finger never enters the block; the expert pushes it to the goal",
          "[envs][panda]") {
  PandaPush env;
  const TaskFamily f = PandaPush::taskFamily();
  CHECK(f.train.size() == 16);
  CHECK(f.evaluation == Task{0.35, 0.3});
  CHECK(f.validation[0] == Task{0.35, -0.3});
  // Every goal of the family lies in the documented goal region, and the training grid spans it.
  std::vector<Task> all = f.train;
  all.insert(all.end(), f.validation.begin(), f.validation.end());
  all.push_back(f.evaluation);
  Eigen::Vector2d seenLow = Eigen::Vector2d::Constant(1e9), seenHigh = Eigen::Vector2d::Constant(-1e9);
  for (const Task& t : all)
    for (int i = 0; i < 2; ++i) {
      CHECK(t[static_cast<std::size_t>(i)] >= PandaPush::goalLow()(i));
      CHECK(t[static_cast<std::size_t>(i)] <= PandaPush::goalHigh()(i));
    }
  for (const Task& t : f.train)
    for (int i = 0; i < 2; ++i) {
      seenLow(i) = std::min(seenLow(i), t[static_cast<std::size_t>(i)]);
      seenHigh(i) = std::max(seenHigh(i), t[static_cast<std::size_t>(i)]);
    }
  CHECK((seenLow - PandaPush::goalLow()).norm() < 1e-12);
  CHECK((seenHigh - PandaPush::goalHigh()).norm() < 1e-12);
  Rng rng(7);
  int success = 0, episodes = 0;
  std::vector<Task> goals = f.train;
  goals.push_back(f.evaluation);
  goals.push_back(f.validation[0]);
  for (const Task& t : goals) {
    env.setTask(t);
    env.reset(rng);
    bool ok = false;
    StepResult r;
    do {
      r = env.step(env.scriptedAction(t));
      ok = ok || r.info.success;
      const Eigen::Vector3d tip = env.arm().fingertip();
      if (tip.z() < env.blockHeight())
        REQUIRE(PandaPush::overlapOf(env.block(), tip.head<2>(), env.options()).second <= 1e-9);
      const double d = (env.block() - env.goal()).norm();
      const Eigen::Vector3d b3(env.block().x(), env.block().y(), 0.025);
      REQUIRE(r.reward == Approx(-0.1 * (r.observation.head<3>() - b3).squaredNorm() - d * d));
    } while (!r.done());
    ++episodes;
    success += ok;
  }
  INFO("expert successes " << success << " / " << episodes);
  CHECK(success >= episodes * 8 / 10);
  // Random actions keep the block still when the finger stays high.
  env.reset(rng);
  const Eigen::Vector2d b0 = env.block();
  for (int i = 0; i < 50; ++i) env.step(Eigen::Vector3d(uniform(rng, -1, 1), uniform(rng, -1, 1), 1.0));
  CHECK(env.block() == b0);
}

TEST_CASE("PandaPush: the paper's data mix through collectDataset; replay; scene", "[envs][panda]") {
  PandaPush env;
  const TaskFamily f = PandaPush::taskFamily();
  CollectOptions o;
  o.stepsPerTask = 600;
  o.uniformWeight = 0.1;
  o.scriptedWeight = 0.6;
  o.crossTaskWeight = 0.3;
  o.actionNoise = 0.15;
  Rng rng(8);
  const std::vector<Task> tasks(f.train.begin(), f.train.begin() + 3);
  const TransitionDataset ds = collectDataset(env, tasks, o, rng);
  CHECK(ds.taskCount() == 3);
  CHECK(ds.observationDim() == 5);
  CHECK(ds.actionDim() == 3);
  CHECK(ds.transitionCount() == 1800);
  Rng again(8);
  CHECK(collectDataset(env, tasks, o, again) == ds);
  // The block moved in the data (expert episodes push it).
  const TaskData& d = ds.taskData(0);
  double moved = 0;
  for (Eigen::Index t = 0; t < d.size(); ++t)
    moved = std::max(moved, (d.nextObservations.row(t).tail<2>() - d.observations.row(t).tail<2>()).norm());
  CHECK(moved > 0.01);

  env.reset(rng);
  for (int i = 0; i < 30; ++i) env.step(env.scriptedAction(f.train[0]));
  const Eigen::VectorXd saved = env.state();
  std::vector<Eigen::VectorXd> obs;
  for (int i = 0; i < 30; ++i) obs.push_back(env.step(env.scriptedAction(f.train[0])).observation);
  PandaPush other;
  other.setState(saved);
  for (int i = 0; i < 30; ++i) REQUIRE(other.step(other.scriptedAction(f.train[0])).observation == obs[static_cast<std::size_t>(i)]);
  const Scene s = env.scene();
  REQUIRE(s.goal.has_value());
  CHECK(s.goal->center == env.goal());
  CHECK(s.bodies.size() == 2);  // fingertip, block
  CHECK_THROWS_AS(other.setTask({0.1}), DimensionError);
}

TEST_CASE("Panda and cheetah tasks work through AnyEnvironment and a registry by name", "[envs][panda]") {
  EnvironmentRegistry r = EnvironmentRegistry::builtin();
  if (!r.contains("panda_reach")) r.add<PandaReach>();
  if (!r.contains("panda_push")) r.add<PandaPush>();
  if (!r.contains("cheetah_velocity")) r.add<Cheetah>();
  for (const char* name : {"panda_reach", "panda_push", "cheetah_velocity"}) {
    INFO(name);
    AnyEnvironment env = r.make(name);
    const TaskFamily f = r.family(name);
    CHECK(f.env == name);
    CHECK(std::string(env.name()) == name);
    Rng rng(1);
    env.setTask(f.train[0]);
    env.reset(rng);
    const StepResult s = env.step(uniformAction(env, rng));
    CHECK(s.observation.size() == env.observationDim());
    CHECK(env.hasScriptedAction() == (std::string(name) != "cheetah_velocity"));
  }
}
