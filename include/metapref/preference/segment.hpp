/**
 * @file preference/segment.hpp
 * @brief A trajectory segment: k consecutive (observation, action) steps.  MIT License.
 */
#ifndef METAPREF_PREFERENCE_SEGMENT_HPP
#define METAPREF_PREFERENCE_SEGMENT_HPP

#include <cstdint>

#include <Eigen/Core>

#include "metapref/core/check.hpp"

namespace metapref {

/**
 * A segment sigma = ((s_0, a_0), ..., (s_{k-1}, a_{k-1})) of one episode.  Row t holds step t.
 * `rewards` holds the true per-step rewards r(s_t, a_t) when they are known (offline data,
 * simulated teachers); it is empty otherwise (real people).  `task` and `start` say where the
 * segment came from (task index in its family, index of its first transition), -1 when unknown.
 */
struct Segment {
  Eigen::MatrixXd observations;  //!< k x obs_dim
  Eigen::MatrixXd actions;       //!< k x act_dim
  Eigen::VectorXd rewards;       //!< k true rewards, or empty
  std::int64_t task = -1;        //!< task index in its family, -1 if unknown
  std::int64_t start = -1;       //!< index of the first transition in its dataset, -1 if unknown

  //! Number of steps k.
  Eigen::Index length() const { return observations.rows(); }
  //! Width of one reward-model input row, obs_dim + act_dim.
  Eigen::Index inputDim() const { return observations.cols() + actions.cols(); }
  //! Whether the true rewards are attached.
  bool hasRewards() const { return rewards.size() == length() && length() > 0; }

  //! Writes the k reward-model input rows [s_t, a_t] into `out` (k x inputDim()).
  template <class Derived>
  void inputs(Eigen::MatrixBase<Derived> const& out) const {
    auto& o = const_cast<Eigen::MatrixBase<Derived>&>(out);
    o.leftCols(observations.cols()) = observations.cast<typename Derived::Scalar>();
    o.rightCols(actions.cols()) = actions.cast<typename Derived::Scalar>();
  }

  //! Throws unless the parts agree in length and are finite.
  void validate(std::string_view where) const {
    detail::checkPositive(where, "segment length", observations.rows());
    detail::checkSize(where, "rows of segment actions", observations.rows(), actions.rows());
    if (rewards.size() != 0) detail::checkSize(where, "size of segment rewards", observations.rows(), rewards.size());
    detail::checkFinite(where, "segment observations", observations);
    detail::checkFinite(where, "segment actions", actions);
  }
};

}  // namespace metapref

#endif
