// compile_fail.paper_needs_default_network: RewardModel<>::paper() builds the paper's
// LeakyReLU/tanh network, so it is only offered (a requires-clause) when NetType is that network;
// asking a ReLU/identity model for paper() does not compile.  The _ok build uses the default.
#include <metapref/preference.hpp>

int main() {
#ifdef METAPREF_SHOULD_FAIL_TO_BUILD
  using Net = metapref::nn::Mlp<float, metapref::nn::ReLU, metapref::nn::Identity>;
  const auto model = metapref::RewardModel<Net>::paper(6);
#else
  const auto model = metapref::RewardModel<>::paper(6);
#endif
  return model.inputDim() == 6 ? 0 : 1;
}
