// Positive concept checks (the negative ones are the compile_fail.* tests): the library's own
// policies model the concepts their slots require, and unrelated types do not.
#include <catch2/catch.hpp>

#include <metapref/nn.hpp>
#include <metapref/preference.hpp>

using namespace metapref;

static_assert(nn::Network<nn::Mlp<float, nn::LeakyReLU, nn::Tanh>>);
static_assert(nn::Network<nn::Mlp<double, nn::ReLU, nn::Identity>>);
static_assert(nn::Network<nn::Mlp<double, nn::Tanh, nn::Tanh>>);
static_assert(PreferenceLikelihood<BradleyTerry, float>);
static_assert(PreferenceLikelihood<BradleyTerry, double>);
static_assert(nn::FlatOptimizer<nn::Adam<float>, Eigen::VectorXf>);
static_assert(nn::FlatOptimizer<nn::Sgd<double>, Eigen::VectorXd>);

static_assert(!nn::Network<int>);
static_assert(!nn::Network<Eigen::MatrixXf>);
static_assert(!PreferenceLikelihood<int, float>);
static_assert(!PreferenceLikelihood<nn::Mlp<float, nn::LeakyReLU, nn::Tanh>, float>);

TEST_CASE("Concepts: the default RewardModel is the paper's float LeakyReLU/tanh ensemble", "[concepts]") {
  using Default = RewardModel<>;
  STATIC_REQUIRE(std::is_same_v<Default::Network, nn::Mlp<float, nn::LeakyReLU, nn::Tanh>>);
  STATIC_REQUIRE(std::is_same_v<Default::Likelihood, BradleyTerry>);
  STATIC_REQUIRE(std::is_same_v<Default::Scalar, float>);
  const auto model = Default::paper(43);
  CHECK(model.members() == 3);
  CHECK(model.inputDim() == 43);
  // 3 x (43*256 + 256 + 2*(256*256 + 256) + 256 + 1) parameters.
  CHECK(model.numParams() == 3 * (43 * 256 + 256 + 2 * (256 * 256 + 256) + 256 + 1));
}
