// SAC on the built-in point mass with the true reward, at the held-out goal (-0.75, 0.8).  Every
// case here is a learning run, so the executable is test_*_release: the Release build runs it, the
// sanitizer build (about 10x slower) leaves it out.
//
// The default case is sized to finish in seconds: 100-step episodes and a 3x stronger motor (gear
// 0.3, so the top speed is 0.3 m/s, 6 mm per step, and a start anywhere in the box can reach the
// goal within an episode), 2x32 networks, batch 64, learning rates 1e-3, 1000 random steps, then
// 23k SAC steps.  Measured (deterministic evaluation, 10 episodes from seed 77, unless said): the
// untrained policy returns -30.3 (final distance 0.30), uniform random actions -33.0 (20 episodes
// from seed 78), the scripted PD controller -15.5 (0.014); with seed 5 the trained agent returned
// -16.6 at distance 0.027, in 4.9 s of Release on a loaded 2-core machine.  Ten seeds (1-10) gave
// -15.5 .. -17.5 and distances 0.016 .. 0.067 at 24k steps, so the bars (return > -21, distance
// < 0.1) hold with a margin of 3.5 return units and 1.5x in distance for any of them: a change of
// rounding (another compiler, a faster kernel) moves the run to another sample of that spread.
//
// The [.slow] case is the paper's physics (gear 0.1: 2 mm per step, so SAC needs tens of thousands
// of steps): on 300-step episodes the small agent's final distance falls from 0.33 to about 0.03
// by 36k-40k steps (return -99 -> -50); this test measured -46.6 and 0.021 at 45k steps (~200 s).
// (A paper-sized agent, 2x256 with batch 256 on 1000-step episodes, reached the goal by 22k-30k
// steps in one build and was still 0.076 away at 30k in another, so it is not a test yet.)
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

RunResult run(rl::Sac<float>::Options o, PointMassOptions po, int steps, int warmup, std::uint64_t seed,
              int evalEpisodes = 5) {
  const auto start = std::chrono::steady_clock::now();
  Rng rng(seed);
  PointMass env(po);
  rl::Sac<float> sac(env.observationDim(), env.actionDim(), o, rng);
  rl::ReplayBuffer<float> buffer(env.observationDim(), env.actionDim(), {.capacity = steps});
  rl::TrueReward reward;
  RunResult out;
  out.returnBefore = evaluate(sac, po, evalEpisodes, 77).first;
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
  std::tie(out.returnAfter, out.distanceAfter) = evaluate(sac, po, evalEpisodes, 77);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace

TEST_CASE("Sac: learns a fast point mass (gear 0.3, 100-step episodes) with the true reward in 24k steps",
          "[rl][sac][learning][envs]") {
  PointMassOptions po;
  po.maxEpisodeSteps = 100;
  po.gear = 0.3;
  rl::Sac<float>::Options o;
  o.hidden = {32, 32};
  o.batchSize = 64;
  o.actorLearningRate = o.criticLearningRate = o.alphaLearningRate = 1e-3;
  const RunResult r = run(o, po, 24000, 1000, 5, 10);
  INFO("return before " << r.returnBefore << ", after " << r.returnAfter << ", final distance " << r.distanceAfter
                        << ", " << r.seconds << " s");
  CHECK(r.returnBefore < -28.0);  // the untrained policy stays far from the goal
  CHECK(r.returnAfter > -21.0);
  CHECK(r.distanceAfter < 0.1);
}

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
