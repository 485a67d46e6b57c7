/**
 * @file core/check.hpp
 * @brief Argument checks shared by every public entry point.  MIT License.
 *
 * Each check throws a metapref exception whose message names the entry point, the argument,
 * what was expected and what was received:
 *   "metapref::RewardModel::loss(): rows of `rows`, expected 1600, got 1599"
 */
#ifndef METAPREF_CORE_CHECK_HPP
#define METAPREF_CORE_CHECK_HPP

#include <cmath>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>

#include <Eigen/Core>

#include "metapref/core/errors.hpp"

#ifndef METAPREF_ASSERT
#include <cassert>
//! Internal invariant check; users may define METAPREF_ASSERT before including metapref.
#define METAPREF_ASSERT(x) assert(x)
#endif

namespace metapref::detail {

//! Formats any streamable value.
template <class T>
std::string str(const T& v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

//! Throws E with the message "<where>: <what>, expected <expected>, got <got>".
template <class E = InvalidArgument, class A, class B>
[[noreturn]] void fail(std::string_view where, std::string_view what, const A& expected,
                       const B& got) {
  std::ostringstream os;
  os << where << ": " << what << ", expected " << expected << ", got " << got;
  throw E(os.str());
}

//! Throws E with the message "<where>: <what>".
template <class E = InvalidArgument>
[[noreturn]] void fail(std::string_view where, std::string_view what) {
  std::ostringstream os;
  os << where << ": " << what;
  throw E(os.str());
}

//! Checks that a size equals the expected one (DimensionError otherwise).
inline void checkSize(std::string_view where, std::string_view what, Eigen::Index expected,
                      Eigen::Index got) {
  if (expected != got) fail<DimensionError>(where, what, expected, got);
}

//! Checks a positive size (DimensionError otherwise), e.g. an empty batch.
inline void checkPositive(std::string_view where, std::string_view what, Eigen::Index got) {
  if (got <= 0) fail<DimensionError>(where, what, "> 0", got);
}

//! Checks that every coefficient is finite (NonFiniteError naming the first bad entry).
template <class Derived>
void checkFinite(std::string_view where, std::string_view what,
                 const Eigen::DenseBase<Derived>& m) {
  for (Eigen::Index j = 0; j < m.cols(); ++j)
    for (Eigen::Index i = 0; i < m.rows(); ++i)
      if (!std::isfinite(static_cast<double>(m(i, j)))) {
        std::ostringstream got;
        got << m(i, j) << " at (" << i << ", " << j << ")";
        fail<NonFiniteError>(where, what, "finite values", got.str());
      }
}

//! Checks a finite scalar in [lo, hi] (InvalidArgument otherwise).
inline void checkRange(std::string_view where, std::string_view what, double v, double lo,
                       double hi) {
  if (!(std::isfinite(v) && v >= lo && v <= hi)) {
    std::ostringstream expected;
    expected << "a finite value in [" << lo << ", " << hi << "]";
    fail(where, what, expected.str(), v);
  }
}

}  // namespace metapref::detail

#endif
