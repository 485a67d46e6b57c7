/**
 * @file preference/batch.hpp
 * @brief A batch of comparisons stored as one input matrix, so that one forward pass evaluates
 *        every segment of the batch.  MIT License.
 *
 * Layout, for B pairs of k-step segments (the authors' batched layout):
 *   rows [b k, (b+1) k)            : the first segment of pair b
 *   rows [B k + b k, B k + (b+1) k) : the second segment of pair b
 * so inputs() is 2 B k x (obs_dim + act_dim), column-major.
 */
#ifndef METAPREF_PREFERENCE_BATCH_HPP
#define METAPREF_PREFERENCE_BATCH_HPP

#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/preference/comparison.hpp"

namespace metapref {

/**
 * B labelled pairs of equal-length segments as one matrix of rows.
 * Skipped comparisons may be present (they keep their rows) but carry no weight in any loss or
 * accuracy; fromComparisons() leaves them out by default.
 */
template <class S>
class PreferenceBatch {
 public:
  using Scalar = S;
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;

  PreferenceBatch() = default;

  /**
   * @param inputs 2 B k rows in the layout above; @param labels B labels;
   * @param segmentLength k > 0.
   * @throws DimensionError on inconsistent shapes, NonFiniteError on non-finite inputs,
   *         InvalidArgument on a label out of range.
   */
  PreferenceBatch(Matrix inputs, std::vector<Label> labels, Eigen::Index segmentLength)
      : inputs_(std::move(inputs)), labels_(std::move(labels)), k_(segmentLength) {
    constexpr std::string_view where = "metapref::PreferenceBatch::PreferenceBatch()";
    detail::checkPositive(where, "segment length", k_);
    detail::checkPositive(where, "number of pairs", static_cast<Eigen::Index>(labels_.size()));
    detail::checkSize(where, "rows of `inputs` (2 x pairs x segment length)",
                      2 * static_cast<Eigen::Index>(labels_.size()) * k_, inputs_.rows());
    detail::checkPositive(where, "columns of `inputs`", inputs_.cols());
    detail::checkFinite(where, "inputs", inputs_);
    for (std::size_t b = 0; b < labels_.size(); ++b)
      if (!isValidLabel(labels_[b]))
        detail::fail(where, "label of pair " + std::to_string(b), "0 (first), 1 (second), 2 (equal) or 3 (skip)",
                     static_cast<int>(labels_[b]));
  }

  /**
   * Builds a batch from comparisons (all of one segment length and input width).
   * @param keepSkipped keep skipped comparisons (weightless) instead of leaving them out.
   */
  static PreferenceBatch fromComparisons(std::span<const Comparison> comparisons, bool keepSkipped = false) {
    PreferenceBatch batch;
    std::vector<std::size_t> chosen;
    for (std::size_t i = 0; i < comparisons.size(); ++i)
      if (keepSkipped || comparisons[i].label != Label::Skipped) chosen.push_back(i);
    batch.assign(comparisons, chosen);
    return batch;
  }

  /**
   * Refills this batch with the comparisons at `indices` (in that order), reusing the storage:
   * no allocation when the shape is unchanged.  Used for minibatches and support/query sets.
   */
  void assign(std::span<const Comparison> comparisons, std::span<const std::size_t> indices) {
    constexpr std::string_view where = "metapref::PreferenceBatch::assign()";
    detail::checkPositive(where, "number of pairs", static_cast<Eigen::Index>(indices.size()));
    for (std::size_t i : indices)
      if (i >= comparisons.size())
        detail::fail<DimensionError>(where, "comparison index", "< " + std::to_string(comparisons.size()), i);
    const Comparison& c0 = comparisons[indices[0]];
    const Eigen::Index k = c0.first.length(), d = c0.first.inputDim();
    const auto B = static_cast<Eigen::Index>(indices.size());
    for (std::size_t n = 0; n < indices.size(); ++n) {
      const Comparison& c = comparisons[indices[n]];
      const std::string which = "comparison " + std::to_string(indices[n]);
      c.first.validate(where);
      c.second.validate(where);
      detail::checkSize(where, "segment length of " + which, k, c.first.length());
      detail::checkSize(where, "segment length of " + which + " (second)", k, c.second.length());
      detail::checkSize(where, "input width of " + which, d, c.first.inputDim());
      detail::checkSize(where, "input width of " + which + " (second)", d, c.second.inputDim());
      if (!isValidLabel(c.label))
        detail::fail(where, "label of " + which, "0, 1, 2 or 3", static_cast<int>(c.label));
    }
    if (inputs_.rows() != 2 * B * k || inputs_.cols() != d) inputs_.resize(2 * B * k, d);
    labels_.resize(indices.size());
    k_ = k;
    for (Eigen::Index b = 0; b < B; ++b) {
      const Comparison& c = comparisons[indices[static_cast<std::size_t>(b)]];
      c.first.inputs(inputs_.middleRows(b * k, k));
      c.second.inputs(inputs_.middleRows(B * k + b * k, k));
      labels_[static_cast<std::size_t>(b)] = c.label;
    }
  }

  //! Number of pairs B.
  Eigen::Index pairs() const { return static_cast<Eigen::Index>(labels_.size()); }
  //! Segment length k.
  Eigen::Index segmentLength() const { return k_; }
  //! Rows 2 B k.
  Eigen::Index rows() const { return inputs_.rows(); }
  //! Width of one input row.
  Eigen::Index inputDim() const { return inputs_.cols(); }
  //! All input rows.
  const Matrix& inputs() const { return inputs_; }
  //! The B labels.
  const std::vector<Label>& labels() const { return labels_; }
  //! Label of pair b.
  Label label(Eigen::Index b) const { return labels_[static_cast<std::size_t>(b)]; }
  //! Pairs whose label is not Skipped (those a loss averages over).
  Eigen::Index labelledCount() const {
    Eigen::Index n = 0;
    for (Label y : labels_) n += y != Label::Skipped;
    return n;
  }
  //! Pairs with a decisive label (first or second preferred: those accuracy counts).
  Eigen::Index decisiveCount() const {
    Eigen::Index n = 0;
    for (Label y : labels_) n += y == Label::FirstPreferred || y == Label::SecondPreferred;
    return n;
  }
  //! Whether the batch holds no pairs.
  bool empty() const { return labels_.empty(); }

 private:
  Matrix inputs_;
  std::vector<Label> labels_;
  Eigen::Index k_ = 0;
};

}  // namespace metapref

#endif
