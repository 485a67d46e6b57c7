// SAC on the built-in point mass with the true reward, at the held-out goal (-0.75, 0.8).  The run
// is [.slow]: the point moves at most 0.1 m/s (2 mm per step), so SAC needs tens of
// thousands of steps (the fast learning test is the 1-D task in test_rl.cpp).  Calibration with
// these seeds: the small agent's final distance falls from 0.33 to about 0.03 by 36k-40k steps
// (return -99 -> -50 over 300 steps); this test measured -46.6 and 0.021 at 45k steps.  (A
// paper-sized agent, 2x256 with batch 256 on 1000-step episodes, reached the goal by 22k-30k steps
// in one build and was still 0.076 away at 30k in another, so it is not a test yet.)
#include <catch2/catch.hpp>

#include <chrono>

#include <metapref/env.hpp>
#include <metapref/rl.hpp>

using namespace metapref;

namespace {

struct RunResult {
  double returnBefore = 0.0, returnAfter = 0.0, distanceAfter = 0.0, seconds = 0.0;
};

// Deterministic evaluation: mean return and mean final goal distance over `episodes` episodes.
template <class Agent>
std::pair<double, double> evaluate(Agent& sac, PointMassOptions po, int episodes, std::uint64_t seed) {
  Rng rng(seed);
  PointMass env(po);
  double ret = 0.0, dist = 0.0;
  for (int ep = 0; ep < episodes; ++ep) {
    Eigen::VectorXd s = env.reset(rng);
    StepResult r;
    do {
      r = env.step(sac.evaluate(s));
      ret += r.reward;
      s = r.observation;
    } while (!r.done());
    dist += r.info.goalDistance;
  }
  return {ret / episodes, dist / episodes};
}

RunResult run(rl::Sac<float>::Options o, PointMassOptions po, int steps, int warmup, std::uint64_t seed) {
  const auto start = std::chrono::steady_clock::now();
  Rng rng(seed);
  PointMass env(po);
  rl::Sac<float> sac(env.observationDim(), env.actionDim(), o, rng);
  rl::ReplayBuffer<float> buffer(env.observationDim(), env.actionDim(), {.capacity = steps});
  rl::TrueReward reward;
  RunResult out;
  out.returnBefore = evaluate(sac, po, 5, 77).first;
  Eigen::VectorXd s = env.reset(rng);
  for (int t = 0; t < steps; ++t) {
    Eigen::VectorXd a(env.actionDim());
    if (t < warmup)
      for (Eigen::Index j = 0; j < a.size(); ++j) a(j) = uniform(rng, -1, 1);
    else
      sac.act(s, rng, a);
    const StepResult r = env.step(a);
    buffer.add(s, a, r.reward, r.observation, r.terminated, r.truncated);
    s = r.done() ? env.reset(rng) : r.observation;
    if (t >= warmup) sac.update(buffer, reward, rng);
  }
  std::tie(out.returnAfter, out.distanceAfter) = evaluate(sac, po, 5, 77);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace

TEST_CASE("Sac: learns the point mass (goal (-0.75, 0.8), 300-step episodes) with the true reward in 45k steps",
          "[.slow][rl][sac][learning][envs]") {
  PointMassOptions po;
  po.maxEpisodeSteps = 300;
  rl::Sac<float>::Options o;
  o.hidden = {64, 64};
  o.batchSize = 128;
  o.actorLearningRate = o.criticLearningRate = o.alphaLearningRate = 1e-3;
  const RunResult r = run(o, po, 45000, 1000, 5);
  INFO("return before " << r.returnBefore << ", after " << r.returnAfter << ", final distance " << r.distanceAfter
                        << ", " << r.seconds << " s");
  CHECK(r.returnAfter > -60.0);
  CHECK(r.distanceAfter < 0.06);
}
