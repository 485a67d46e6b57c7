// Learn a reward model from two comparisons: the README's example, built by package.find_package.
#include <metapref/metapref.hpp>

#include <cmath>
#include <cstdio>
#include <string_view>
#include <vector>

int main() {
  using namespace metapref;
  Rng rng(7);  // every random source takes an explicit, seeded generator

  // Segments of k = 5 steps, each step a 4-D observation and a 2-D action.
  auto randomSegment = [&rng] {
    Segment s;
    s.observations = Eigen::MatrixXd::NullaryExpr(5, 4, [&rng] { return normal(rng); });
    s.actions = Eigen::MatrixXd::NullaryExpr(5, 2, [&rng] { return uniform(rng, -1.0, 1.0); });
    return s;
  };
  // Two comparisons answered by a teacher.
  const std::vector<Comparison> comparisons = {
      {randomSegment(), randomSegment(), Label::SecondPreferred},
      {randomSegment(), randomSegment(), Label::FirstPreferred},
  };
  const auto batch = PreferenceBatch<float>::fromComparisons(comparisons);

  // An ensemble of 3 reward networks r(s, a): 6 -> 32 -> 32 -> 1, LeakyReLU hidden, tanh output,
  // trained with the Bradley-Terry likelihood.  (RewardModel<>::paper(6) is the paper's 3x256 model.)
  using Net = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>;
  const RewardModel<Net> model(Net({6, 32, 32, 1}), 3);
  Eigen::VectorXf theta = model.initialParameters(rng);
  Eigen::VectorXf grad(model.numParams());
  RewardModel<Net>::Workspace ws;  // reused: no allocation after the first call

  const double first = model.lossAndGradient(theta, batch, grad, ws);
  nn::Adam<float> adam({.learningRate = 1e-2});
  double loss = first;
  for (int step = 0; step < 50; ++step) {
    adam.step(theta, grad);
    loss = model.lossAndGradient(theta, batch, grad, ws);
  }
  const Eigen::MatrixXf p = model.probabilities(theta, batch, ws);  // P(second preferred): 2 x 3
  std::printf("metapref %s: loss %.4f -> %.4f, P(second > first) = %.3f and %.3f\n", version(), first, loss,
              p.row(0).mean(), p.row(1).mean());

  if (!std::isfinite(first) || !std::isfinite(loss) || !grad.allFinite() || !p.allFinite()) return 1;
  if (!(loss < first) || !(p(0, 0) > 0.5f) || !(p(1, 0) < 0.5f)) return 2;  // it learned both answers
#ifdef METAPREF_PACKAGE_VERSION
  if (std::string_view(version()) != METAPREF_VERSION_STRING ||
      std::string_view(METAPREF_VERSION_STRING) != METAPREF_PACKAGE_VERSION)
    return 3;  // the headers and the CMake package disagree on the version
#endif
  return 0;
}
