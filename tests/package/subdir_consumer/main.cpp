// The add_subdirectory consumer: the headers and Eigen come through metapref::metapref.  One small
// translation unit (two headers, not the umbrella metapref.hpp, which package.find_package's
// consumer compiles), so that the test spends its time on configuring and linking the project.
#include <metapref/preference/bradley_terry.hpp>
#include <metapref/version.hpp>

#include <cmath>
#include <string_view>
#include <vector>

int main() {
  using namespace metapref;
  // Pair 0: R1 = 1, R2 = 3 (second preferred, correctly ranked); pair 1: R1 = 2, R2 = 0 (labelled equal).
  Eigen::MatrixXd x(4, 1);
  x << 1.0, 2.0, 3.0, 0.0;
  const PreferenceBatch<double> batch(x, {Label::SecondPreferred, Label::Equal}, 1);
  std::vector<double> dr(4);
  LikelihoodWorkspace w;
  const double loss = BradleyTerry().evaluate(batch, x.data(), dr.data(), w);
  // Hand-computed: (softplus(2) - 2 + softplus(-2) + 1) / 2.
  const double expected = (std::log1p(std::exp(2.0)) - 2.0 + std::log1p(std::exp(-2.0)) + 1.0) / 2.0;
  if (!(std::abs(loss - expected) < 1e-12)) return 1;
#ifdef METAPREF_PACKAGE_VERSION
  if (std::string_view(version()) != METAPREF_PACKAGE_VERSION) return 2;
#endif
  return 0;
}
