/**
 * @file teacher/scripted.hpp
 * @brief The scripted oracle: prefers the segment with the larger (discounted) true return.
 *        MIT License.
 *
 * \f[ R_i = \sum_{t=0}^{k-1} \gamma^t r^i_t, \qquad y = 1[R_1 < R_2] \f]
 * (y = 1 is Label::SecondPreferred; ties go to the first segment).  gamma = 0.99 is the authors'
 * oracle (their artificial comparisons); gamma = 1 is B-Pref's undiscounted oracle.  The earliest
 * step has weight 1 (compare the myopic teacher of teacher/noisy.hpp, where the latest has).
 */
#ifndef METAPREF_TEACHER_SCRIPTED_HPP
#define METAPREF_TEACHER_SCRIPTED_HPP

#include <span>
#include <string_view>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/preference/comparison.hpp"
#include "metapref/teacher/concepts.hpp"

namespace metapref {

//! Options of the scripted oracle.
struct ScriptedTeacherOptions {
  double discount = 0.99;  //!< gamma; 1 = undiscounted (B-Pref)

  void validate() const {
    detail::checkRange("metapref::ScriptedTeacherOptions::validate()", "discount", discount, 0.0,
                       1.0);
  }
};

//! The perfectly rational teacher on true returns.
class ScriptedTeacher {
 public:
  explicit ScriptedTeacher(ScriptedTeacherOptions options = {}) : options_(options) {
    options_.validate();
  }

  //! The discounted return sum_t gamma^t r_t of a segment's true rewards.
  double segmentReturn(const Segment& s) const {
    double g = 1.0, sum = 0.0;
    for (Eigen::Index t = 0; t < s.rewards.size(); ++t, g *= options_.discount) sum += g * s.rewards(t);
    return sum;
  }

  //! SecondPreferred iff the second segment's return is strictly larger.  (rng unused)
  Label label(const Segment& first, const Segment& second, Rng&) const {
    detail::checkTeacherInputs("metapref::ScriptedTeacher::label()", first, second);
    return segmentReturn(first) < segmentReturn(second) ? Label::SecondPreferred
                                                        : Label::FirstPreferred;
  }

  //! Labels every query; never stops.
  FeedbackSession labelSession(std::span<const Comparison> queries, Rng& rng) const {
    FeedbackSession s;
    s.labels.reserve(queries.size());
    for (const Comparison& q : queries) s.labels.push_back(label(q.first, q.second, rng));
    return s;
  }

  const ScriptedTeacherOptions& options() const { return options_; }

 private:
  ScriptedTeacherOptions options_;
};

static_assert(PairTeacher<ScriptedTeacher> && SessionTeacher<ScriptedTeacher>);

}  // namespace metapref

#endif
