/**
 * @file preference/comparison.hpp
 * @brief A comparison (query): two segments and a teacher's label.  MIT License.
 */
#ifndef METAPREF_PREFERENCE_COMPARISON_HPP
#define METAPREF_PREFERENCE_COMPARISON_HPP

#include <cstdint>
#include <string>
#include <string_view>

#include "metapref/core/check.hpp"
#include "metapref/preference/segment.hpp"

namespace metapref {

/**
 * A teacher's answer to "which segment is better?".  The numeric values follow the authors'
 * convention for the two decisive answers: 0 = the first segment is preferred, 1 = the second.
 * Equal comparisons train towards P = 0.5; skipped ones never enter a loss (they still count
 * against a feedback budget).
 */
enum class Label : std::int8_t {
  FirstPreferred = 0,
  SecondPreferred = 1,
  Equal = 2,
  Skipped = 3,
};

//! The target probability that the second segment is preferred: 0, 1 or 0.5 (not for Skipped).
inline double secondPreferredTarget(Label y) {
  switch (y) {
    case Label::FirstPreferred: return 0.0;
    case Label::SecondPreferred: return 1.0;
    case Label::Equal: return 0.5;
    case Label::Skipped: break;
  }
  detail::fail("metapref::secondPreferredTarget()", "label", "FirstPreferred, SecondPreferred or Equal",
               y == Label::Skipped ? std::string("Skipped")
                                   : "Label(" + std::to_string(static_cast<int>(y)) + ")");
}

//! Whether the label is one of the four defined values.
inline bool isValidLabel(Label y) {
  const auto v = static_cast<std::int8_t>(y);
  return v >= 0 && v <= 3;
}

//! The label's name: "first", "second", "equal" or "skip".
inline std::string_view labelName(Label y) {
  switch (y) {
    case Label::FirstPreferred: return "first";
    case Label::SecondPreferred: return "second";
    case Label::Equal: return "equal";
    case Label::Skipped: return "skip";
  }
  return "invalid";
}

//! A query: two segments of equal length and the label a teacher gave them.
struct Comparison {
  Segment first;
  Segment second;
  Label label = Label::Skipped;
};

}  // namespace metapref

#endif
