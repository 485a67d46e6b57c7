/**
 * @file nn/detail/buffer.hpp
 * @brief A reusable aligned buffer viewed as a column-major matrix of any shape that fits.
 *        MIT License.
 */
#ifndef METAPREF_NN_DETAIL_BUFFER_HPP
#define METAPREF_NN_DETAIL_BUFFER_HPP

#include <Eigen/Core>

namespace metapref::detail {

/**
 * Storage that grows but never shrinks: view(rows, cols) returns a contiguous column-major
 * map of the first rows*cols values, reallocating only when the capacity is exceeded.  Hot paths
 * therefore allocate nothing once the largest shape has been seen.
 */
template <class S>
class Buffer {
 public:
  using Map = Eigen::Map<Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>, Eigen::AlignedMax>;
  using ConstMap = Eigen::Map<const Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>, Eigen::AlignedMax>;

  //! Makes room for rows*cols values (contents are not kept when it grows).
  void reserve(Eigen::Index rows, Eigen::Index cols) {
    if (rows * cols > storage_.size()) storage_.resize(rows * cols);
    rows_ = rows;
    cols_ = cols;
  }
  //! A rows x cols view (reserve() first).
  Map view() { return Map(storage_.data(), rows_, cols_); }
  ConstMap view() const { return ConstMap(storage_.data(), rows_, cols_); }
  S* data() { return storage_.data(); }
  const S* data() const { return storage_.data(); }
  Eigen::Index size() const { return rows_ * cols_; }
  Eigen::Index capacity() const { return storage_.size(); }

 private:
  Eigen::Matrix<S, Eigen::Dynamic, 1> storage_;
  Eigen::Index rows_ = 0, cols_ = 0;
};

}  // namespace metapref::detail

#endif
