// Diagnostic (study only): where does a point-mass reward model peak?  For the meta-learned start of
// a checkpoint and after FewShotAdapter / ContinualAdam updates on N oracle-labelled comparisons of
// the held-out goal (random-rollout segments), prints the argmax over a 59x59 grid of positions
// (v = 0, u = 0) of the ensemble-mean reward, its distance to the goal and the true-reward rank
// correlation on the grid.  usage: reward_argmax CKPT H1,H2 [N [seed [minSteps]]]
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <metapref/env.hpp>
#include <metapref/meta.hpp>
#include <metapref/data/collect.hpp>
#include <metapref/data/comparisons.hpp>
#include <metapref/teacher.hpp>
using namespace metapref;
using Model = RewardModel<>;
int main(int argc, char** argv) {
  const std::string ck = argv[1];
  std::vector<Eigen::Index> sizes{6};
  { std::stringstream ss(argv[2]); std::string t; while (std::getline(ss, t, ',')) sizes.push_back(std::stol(t)); }
  sizes.push_back(1);
  const int N = argc > 3 ? std::atoi(argv[3]) : 36;
  const std::uint64_t seed = argc > 4 ? std::strtoull(argv[4], nullptr, 10) : 1;
  const int minSteps = argc > 5 ? std::atoi(argv[5]) : 0;
  Model model(Model::Network(sizes), 3);
  MetaCheckpoint<float> c = loadMetaCheckpoint<float>(ck);
  const Eigen::Vector2d goal(0.27 * -0.75, 0.27 * 0.8);
  Eigen::MatrixXf X(59 * 59, 6);
  X.setZero();
  for (int i = 0; i < 59; ++i)
    for (int j = 0; j < 59; ++j) { X(i * 59 + j, 0) = float(-0.29 + 0.01 * i); X(i * 59 + j, 1) = float(-0.29 + 0.01 * j); }
  auto report = [&](const char* what, const Eigen::VectorXf& th) {
    Eigen::MatrixXf R = model.rewards(th, X);
    Eigen::VectorXf m = R.rowwise().mean();
    Eigen::Index k; m.maxCoeff(&k);
    Eigen::Vector2d p(X(k, 0), X(k, 1));
    // Value at the goal's grid point vs max, and the reward range.
    Eigen::Index g = Eigen::Index(std::lround((goal.x() + 0.29) / 0.01)) * 59 + std::lround((goal.y() + 0.29) / 0.01);
    std::printf("%-28s argmax (%.3f, %.3f) dist to goal %.3f  r(goal) %.3f  max %.3f  min %.3f\n", what, p.x(), p.y(),
                (p - goal).norm(), m(g), m.maxCoeff(), m.minCoeff());
  };
  report("meta start", c.theta);
  std::printf("raw rates:");
  for (int i = 0; i < c.rates.size(); ++i) std::printf(" %.3g", double(c.rates(i)));
  std::printf("  (positive %d, K %d)\n", int(c.positiveRates), c.innerSteps);
  AnyEnvironment env = makeEnvironment("point_mass", {.maxEpisodeSteps = 300});
  std::vector<Task> tasks{Task(std::vector<double>{-0.75, 0.8})};
  CollectOptions co; co.stepsPerTask = 6000; co.scriptedWeight = argc > 6 ? std::atof(argv[6]) : 0.0;
  Rng rng(seed);
  TransitionDataset ds = collectDataset(env, tasks, co, rng);
  ComparisonOptions cmp; cmp.perTask = N; cmp.segmentLength = 10;
  ScriptedTeacher oracle;
  std::vector<Comparison> labels = makeComparisons(ds, 0, cmp, oracle, rng);
  using FS = FewShotAdapter<Model>;
  FS::Options fo; fo.minInnerSteps = minSteps;
  FS fs(model, c.theta, PerTensorLr({.positive = c.positiveRates}), c.rates, c.innerSteps, fo);
  UpdateReport r = fs.update(labels, rng);
  char buf[128]; std::snprintf(buf, sizeof buf, "fewshot N=%d (%d ep%s)", N, r.epochs, r.fellBackToAdam ? ",adam" : "");
  report(buf, fs.parameters());
  ContinualAdam<Model> init(model, c.theta);
  r = init.update(labels, rng);
  std::snprintf(buf, sizeof buf, "init N=%d (%d ep)", N, r.epochs);
  report(buf, init.parameters());
  Rng r0(seed ^ 0xC0FFEEull);
  auto sc = ContinualAdam<Model>::fromRandom(model, r0);
  r = sc.update(labels, rng);
  std::snprintf(buf, sizeof buf, "scratch N=%d (%d ep)", N, r.epochs);
  report(buf, sc.parameters());
}
