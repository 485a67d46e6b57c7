/**
 * @file core/random.hpp
 * @brief The random generator type and seeded helpers.  MIT License.
 *
 * There is no global generator: every random source takes a `Rng&` the caller seeded.  The
 * distributions below are written out (not std::uniform_real_distribution and friends) so that a
 * seed gives the same numbers with every standard library.
 */
#ifndef METAPREF_CORE_RANDOM_HPP
#define METAPREF_CORE_RANDOM_HPP

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace metapref {

//! The generator every random source takes.
using Rng = std::mt19937_64;

//! Uniform double in [0, 1) from 53 random bits.
inline double uniform01(Rng& rng) {
  return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);
}

//! Uniform double in [lo, hi).
inline double uniform(Rng& rng, double lo, double hi) { return lo + (hi - lo) * uniform01(rng); }

//! Uniform integer in [0, n) without modulo bias (n > 0).
inline std::uint64_t uniformIndex(Rng& rng, std::uint64_t n) {
  const std::uint64_t limit = UINT64_MAX - UINT64_MAX % n;
  std::uint64_t x = rng();
  while (x >= limit) x = rng();
  return x % n;
}

//! Standard normal by the Box-Muller transform (one of the pair is used).
inline double normal(Rng& rng) {
  double u1 = uniform01(rng);
  while (u1 <= 0.0) u1 = uniform01(rng);
  const double u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

//! Fisher-Yates shuffle of a random-access range with the caller's generator.
template <class It>
void shuffle(It first, It last, Rng& rng) {
  const auto n = last - first;
  for (auto i = n - 1; i > 0; --i) {
    const auto j = static_cast<decltype(i)>(uniformIndex(rng, static_cast<std::uint64_t>(i + 1)));
    using std::swap;
    swap(first[i], first[j]);
  }
}

}  // namespace metapref

#endif
