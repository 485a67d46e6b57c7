// compile_fail.likelihood_without_curvature: a RewardModel whose likelihood has evaluate() and
// probabilitySecond() but no curvature() (so no Hessian-vector product) is rejected by the
// static_assert naming metapref::PreferenceLikelihood.  The _ok build adds curvature().
#include <metapref/preference.hpp>

namespace {

struct HalfLikelihood {
  template <class S>
  double evaluate(const metapref::PreferenceBatch<S>& batch, const S* /*r*/, S* dr,
                  metapref::LikelihoodWorkspace& /*w*/) const {
    for (Eigen::Index i = 0; i < batch.rows(); ++i) dr[i] = S(0);
    return 0.0;
  }
#ifndef METAPREF_SHOULD_FAIL_TO_BUILD
  template <class S>
  void curvature(const metapref::PreferenceBatch<S>& batch, metapref::LikelihoodWorkspace& /*w*/,
                 const S* /*Rr*/, S* Rdr) const {
    for (Eigen::Index i = 0; i < batch.rows(); ++i) Rdr[i] = S(0);
  }
#endif
  double probabilitySecond(double /*z*/) const { return 0.5; }
};

}  // namespace

int main() {
  using Net = metapref::nn::Mlp<float, metapref::nn::ReLU, metapref::nn::Identity>;
  const metapref::RewardModel<Net, HalfLikelihood> model(Net({3, 4, 1}), 2);
  return model.numParams() > 0 ? 0 : 1;
}
