/**
 * @file teacher/concepts.hpp
 * @brief What a teacher is: per-pair labelling and session labelling with a stop signal.
 *        MIT License.
 *
 * Two faces, and a teacher may offer either or both:
 *  - `PairTeacher`:    Label label(const Segment& first, const Segment& second, Rng& rng)
 *  - `SessionTeacher`: FeedbackSession labelSession(std::span<const Comparison> queries, Rng&)
 *    labels a whole batch of queries (their `label` fields are ignored) and may raise `stop`
 *    to end feedback for the rest of the run (a person closing the interface).
 *
 * `labelSession(teacher, queries, rng)` calls the session face if there is one and otherwise
 * labels pair by pair.  Skipped queries come back as Label::Skipped; they still count against a
 * feedback budget.  A session that stops early returns Skipped for the queries it did not reach.
 *
 * Simulated teachers read the true per-step rewards attached to the segments
 * (Segment::rewards) and throw InvalidArgument when they are missing.
 */
#ifndef METAPREF_TEACHER_CONCEPTS_HPP
#define METAPREF_TEACHER_CONCEPTS_HPP

#include <cmath>
#include <concepts>
#include <span>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/preference/comparison.hpp"
#include "metapref/preference/segment.hpp"

namespace metapref {

//! The answers to one feedback session.
struct FeedbackSession {
  std::vector<Label> labels;  //!< one per query, in order
  bool stop = false;          //!< the teacher gives no more feedback in this run
};

//! Labels one pair of segments.
template <class T>
concept PairTeacher = requires(T& t, const Segment& a, const Segment& b, Rng& rng) {
  { t.label(a, b, rng) } -> std::same_as<Label>;
};

//! Labels a session of queries and may stop the feedback.
template <class T>
concept SessionTeacher = requires(T& t, std::span<const Comparison> q, Rng& rng) {
  { t.labelSession(q, rng) } -> std::same_as<FeedbackSession>;
};

//! Anything the trainer can ask for labels.
template <class T>
concept Teacher = PairTeacher<T> || SessionTeacher<T>;

//! A teacher whose thresholds follow B-Pref's adaptive margin (see teacher/noisy.hpp).
template <class T>
concept MarginAwareTeacher = Teacher<T> && requires(T& t, double m) { t.setMargin(m); };

//! Labels a session through the teacher's best face.
template <Teacher T>
FeedbackSession labelSession(T& teacher, std::span<const Comparison> queries, Rng& rng) {
  if constexpr (SessionTeacher<T>) {
    return teacher.labelSession(queries, rng);
  } else {
    FeedbackSession s;
    s.labels.reserve(queries.size());
    for (const Comparison& q : queries) s.labels.push_back(teacher.label(q.first, q.second, rng));
    return s;
  }
}

/**
 * B-Pref's adaptive margin: the mean true return of recent episodes (B-Pref: the last 10)
 * scaled to a segment, m = meanEpisodeReturn * segmentLength / maxEpisodeSteps.
 */
inline double adaptiveMargin(double meanEpisodeReturn, Eigen::Index segmentLength,
                             int maxEpisodeSteps) {
  constexpr std::string_view w = "metapref::adaptiveMargin()";
  detail::checkPositive(w, "segment length", segmentLength);
  detail::checkPositive(w, "maximum episode steps", maxEpisodeSteps);
  if (!std::isfinite(meanEpisodeReturn))
    detail::fail<NonFiniteError>(w, "mean episode return", "a finite value", meanEpisodeReturn);
  return meanEpisodeReturn * static_cast<double>(segmentLength) / maxEpisodeSteps;
}

namespace detail {

//! Checks that both segments carry true rewards of equal length.
inline void checkTeacherInputs(std::string_view where, const Segment& a, const Segment& b) {
  if (!a.hasRewards() || !b.hasRewards())
    fail(where, "true per-step rewards on both segments", "attached (Segment::rewards)", "missing");
  checkSize(where, "length of the second segment", a.length(), b.length());
  checkFinite(where, "rewards of the first segment", a.rewards);
  checkFinite(where, "rewards of the second segment", b.rewards);
}

//! Logistic function, stable for large |x|.
inline double logistic(double x) {
  if (x >= 0) return 1.0 / (1.0 + std::exp(-x));
  const double e = std::exp(x);
  return e / (1.0 + e);
}

}  // namespace detail

}  // namespace metapref

#endif
