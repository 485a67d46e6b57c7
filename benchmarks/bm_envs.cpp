// Environment steps per second of every built-in task (random actions, resets included), through
// the type-erased AnyEnvironment as programs use them.  The cheetah and Panda tasks are added to
// the registry here if builtin() does not list them yet.
//
// Also: the cheetah's single substep and the Panda's IK solve for a 5 cm move, and SAC data
// collection (one environment step plus one small SAC update) for the cheetah.
#include <benchmark/benchmark.h>

#include <string>
#include <vector>

#include <metapref/data/collect.hpp>
#include <metapref/data/sac_data.hpp>
#include <metapref/env.hpp>
#include <metapref/envs/cheetah.hpp>
#include <metapref/envs/panda_push.hpp>
#include <metapref/envs/panda_reach.hpp>

namespace {

using namespace metapref;

EnvironmentRegistry registry() {
  EnvironmentRegistry r = EnvironmentRegistry::builtin();
  if (!r.contains(Cheetah::kName)) r.add<Cheetah>();
  if (!r.contains(PandaReach::kName)) r.add<PandaReach>();
  if (!r.contains(PandaPush::kName)) r.add<PandaPush>();
  return r;
}

void stepEnvironment(benchmark::State& state, const std::string& name) {
  AnyEnvironment env = registry().make(name);
  Rng rng(1);
  std::vector<Eigen::VectorXd> actions(4096);
  for (auto& a : actions) a = uniformAction(env, rng);
  env.reset(rng);
  std::size_t i = 0;
  for (auto _ : state) {
    const StepResult r = env.step(actions[i++ % actions.size()]);
    benchmark::DoNotOptimize(r.reward);
    if (r.done()) env.reset(rng);
  }
  state.SetItemsProcessed(state.iterations());
  state.SetLabel("steps/s = items/s");
}

void stepScripted(benchmark::State& state, const std::string& name) {
  AnyEnvironment env = registry().make(name);
  Rng rng(1);
  const Task t = env.task();
  env.reset(rng);
  for (auto _ : state) {
    const StepResult r = env.step(env.scriptedAction(t));
    benchmark::DoNotOptimize(r.reward);
    if (r.done()) env.reset(rng);
  }
  state.SetItemsProcessed(state.iterations());
}

const bool registered = [] {
  for (const std::string& name : registry().names()) {
    benchmark::RegisterBenchmark(("BM_env_step/" + name).c_str(), stepEnvironment, name);
    if (name != Cheetah::kName) benchmark::RegisterBenchmark(("BM_env_scripted_step/" + name).c_str(), stepScripted, name);
  }
  return true;
}();

void BM_panda_ik_5cm(benchmark::State& state) {
  Rng rng(2);
  const Eigen::Matrix3d down = PandaKinematics::flangePose(PandaKinematics::home()).block<3, 3>(0, 0);
  const Eigen::Vector3d e = PandaKinematics::endEffector(PandaKinematics::home());
  for (auto _ : state) {
    PandaKinematics::Joints q = PandaKinematics::home();
    const Eigen::Vector3d t = e + Eigen::Vector3d(uniform(rng, -0.05, 0.05), uniform(rng, -0.05, 0.05), uniform(rng, -0.05, 0.05));
    const PandaIkResult r = PandaKinematics::solveIk(q, t, down);
    benchmark::DoNotOptimize(r.positionError);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_panda_ik_5cm);

void BM_cheetah_sac_data(benchmark::State& state) {
  SacDataOptions o;
  o.stepsPerTask = 500;
  o.warmupSteps = 0;
  o.sac.hidden = {256, 256, 256};
  o.sac.batchSize = 256;
  const Cheetah env;
  for (auto _ : state) {
    Rng rng(3);
    Cheetah local = env;
    const TaskData d = collectSacTask(local, Task{1.0}, o, rng);
    benchmark::DoNotOptimize(d.rewards.sum());
  }
  state.SetItemsProcessed(state.iterations() * o.stepsPerTask);
  state.SetLabel("SAC steps (1 update each, 3x256, batch 256)");
}
BENCHMARK(BM_cheetah_sac_data)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
