// compile_fail.network_concept: a RewardModel over a "network" without the unchecked kernels
// (forwardUnchecked/backwardUnchecked) is rejected by the static_assert naming
// metapref::nn::Network.  The _ok build uses nn::Mlp.
#include <metapref/preference.hpp>

namespace {

struct NotANetwork {
  using Scalar = float;
  using Matrix = Eigen::MatrixXf;
  using Vector = Eigen::VectorXf;
  struct Workspace {};
  Eigen::Index numParams() const { return 1; }
  Eigen::Index inputDim() const { return 1; }
  Eigen::Index outputDim() const { return 1; }
};

}  // namespace

int main() {
#ifdef METAPREF_SHOULD_FAIL_TO_BUILD
  using Net = NotANetwork;
  return sizeof(metapref::RewardModel<Net>) > 0 ? 0 : 1;
#else
  static_assert(!metapref::nn::Network<NotANetwork>);
  using Net = metapref::nn::Mlp<float, metapref::nn::ReLU, metapref::nn::Identity>;
  const metapref::RewardModel<Net> model(Net({3, 4, 1}), 2);
  return model.numParams() > 0 ? 0 : 1;
#endif
}
