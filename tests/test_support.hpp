// Shared helpers for metapref's tests: finite differences and random data.
#ifndef METAPREF_TESTS_TEST_SUPPORT_HPP
#define METAPREF_TESTS_TEST_SUPPORT_HPP

#include <algorithm>
#include <cmath>
#include <functional>

#include <Eigen/Core>

#include "metapref/core/random.hpp"

namespace metapref::test {

//! Central finite-difference gradient of f at x with step h.
inline Eigen::VectorXd finiteDifferenceGradient(const std::function<double(const Eigen::VectorXd&)>& f,
                                                Eigen::VectorXd x, double h = 1e-6) {
  Eigen::VectorXd g(x.size());
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const double xi = x(i);
    x(i) = xi + h;
    const double fp = f(x);
    x(i) = xi - h;
    const double fm = f(x);
    x(i) = xi;
    g(i) = (fp - fm) / (2 * h);
  }
  return g;
}

//! ||a - b|| / max(||a||, ||b||, tiny).
inline double relativeError(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  const double den = std::max({a.norm(), b.norm(), 1e-300});
  return (a - b).norm() / den;
}

//! A matrix of standard normals.
inline Eigen::MatrixXd randomMatrix(Eigen::Index r, Eigen::Index c, Rng& rng) {
  Eigen::MatrixXd m(r, c);
  for (Eigen::Index j = 0; j < c; ++j)
    for (Eigen::Index i = 0; i < r; ++i) m(i, j) = normal(rng);
  return m;
}

}  // namespace metapref::test

#endif
