/**
 * @file rl/state_entropy.hpp
 * @brief PEBBLE's unsupervised pre-exploration reward: a k-nearest-neighbour state-entropy
 *        estimate normalised by a running standard deviation.  MIT License.
 *
 * For each batch observation s_i, with a random subset C of m held observations (drawn with
 * replacement; the transition of s_i itself is left out),
 * \f[ r^{int}_i = \frac{\lVert s_i - s^{(k)}_i \rVert_2}{\hat\sigma},\quad k = 5, \f]
 * where s^{(k)}_i is the k-th nearest member of C and sigma-hat is the running population
 * standard deviation of every distance seen so far, updated with the batch before dividing.
 *
 * The running moments merge a batch of n_b values with mean mu_b and population variance v_b
 * into (n, mu, M2) by Chan et al.'s parallel formula:
 * \f[ \delta = \mu_b - \mu,\ n' = n + n_b,\ \mu \leftarrow \mu + \delta\,\frac{n_b}{n'},\
 *     M_2 \leftarrow M_2 + v_b n_b + \delta^2 \frac{n\, n_b}{n'},\ \hat\sigma^2 = M_2 / n'. \f]
 * (The authors' and B-Pref's RunningMeanStd add n_b/n' to the mean instead of multiplying delta
 * by it, which skews the normaliser; this is the correct form.)
 *
 * After the pre-exploration steps, the trainer calls Sac::resetCritic() (fresh critics, targets
 * and critic optimiser), as PEBBLE does.
 *
 * @code
 * @inproceedings{lee2021pebble, title={PEBBLE: Feedback-Efficient Interactive Reinforcement
 *   Learning via Relabeling Experience and Unsupervised Pre-training}, author={Lee, Kimin and Smith,
 *   Laura and Abbeel, Pieter}, booktitle={ICML}, year={2021}}
 * @article{chan1982updating, title={Updating formulae and a pairwise algorithm for computing sample
 *   variances}, author={Chan, Tony F and Golub, Gene H and LeVeque, Randall J}, year={1982}}
 * @endcode
 */
#ifndef METAPREF_RL_STATE_ENTROPY_HPP
#define METAPREF_RL_STATE_ENTROPY_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/core/random.hpp"
#include "metapref/rl/replay_buffer.hpp"

namespace metapref::rl {

//! Running count, mean and population variance of a stream of values (see the file comment).
class RunningMeanStd {
 public:
  //! Merges a batch summarised by its count, mean and population variance.
  void merge(double count, double mean, double variance) {
    if (count <= 0) return;
    const double total = count_ + count;
    const double delta = mean - mean_;
    mean_ += delta * count / total;
    m2_ += variance * count + delta * delta * count_ * count / total;
    count_ = total;
  }
  //! Merges a batch of values (its moments by two passes).
  void update(const Eigen::Ref<const Eigen::VectorXd>& x) {
    if (x.size() == 0) return;
    const double mu = x.mean();
    const double var = (x.array() - mu).square().mean();
    merge(static_cast<double>(x.size()), mu, var);
  }
  double count() const { return count_; }   //!< values seen
  double mean() const { return mean_; }     //!< their mean
  //! Their population variance (0 before any value).
  double variance() const { return count_ > 0 ? m2_ / count_ : 0.0; }
  double standardDeviation() const { return std::sqrt(variance()); }

  void save(BinaryWriter& w) const {
    w.put<double>(count_);
    w.put<double>(mean_);
    w.put<double>(m2_);
  }
  void load(BinaryReader& r) {
    const double c = r.get<double>(), m = r.get<double>(), m2 = r.get<double>();
    if (!(c >= 0 && std::isfinite(c) && std::isfinite(m) && m2 >= 0 && std::isfinite(m2)))
      detail::fail<FormatError>(r.where(), "running moments", "a count >= 0 and finite moments", c);
    count_ = c;
    mean_ = m;
    m2_ = m2;
  }

 private:
  double count_ = 0.0, mean_ = 0.0, m2_ = 0.0;
};

/**
 * The intrinsic reward as a reward source (rl/reward_source.hpp): batch.rewards = r^int.
 *
 * The squared distances come from the expansion
 * \f[ \lVert s_i - c \rVert^2 = \max\bigl(0,\ \lVert s_i\rVert^2 + \lVert c\rVert^2 - 2\, s_i \cdot c\bigr) \f]
 * in double, the dot products by one small product per tile of kRowBlock batch rows x
 * kCandidateBlock candidates (no n x m matrix).  Each row keeps the k smallest values offered so
 * far (a sorted array for k <= kSortedMax, a max-heap above): a value >= the current k-th costs one
 * compare, and only a value that would enter is checked against the row's own transition.  Row
 * blocks may run on options().threads threads; the tiles depend on the batch size only, so the
 * result is the same for any thread count.
 */
class StateEntropyReward {
 public:
  static constexpr Eigen::Index kRowBlock = 64;         //!< batch rows per work item
  static constexpr Eigen::Index kCandidateBlock = 256;  //!< candidates per product tile
  static constexpr Eigen::Index kSortedMax = 32;        //!< largest k kept as a sorted array

  struct Options {
    Eigen::Index k = 5;              //!< neighbour rank, >= 1
    Eigen::Index candidates = 10240;  //!< m, subset size (20 x 512, as the authors), >= 1
    double minStd = 1e-8;            //!< floor of sigma-hat, > 0
    int threads = 1;                 //!< threads over row blocks, >= 1 (results do not depend on it)
    void validate() const {
      constexpr std::string_view where = "metapref::rl::StateEntropyReward::Options::validate()";
      if (k < 1) detail::fail(where, "k", ">= 1", k);
      if (candidates < 1) detail::fail(where, "candidates", ">= 1", candidates);
      if (!(minStd > 0.0 && std::isfinite(minStd))) detail::fail(where, "minStd", "a finite value > 0", minStd);
      if (threads < 1) detail::fail(where, "threads", ">= 1", threads);
    }
  };

  StateEntropyReward() : StateEntropyReward(Options{}) {}
  explicit StateEntropyReward(Options options) : options_(options) { options_.validate(); }
  std::string name() const { return "state_entropy"; }
  const Options& options() const { return options_; }
  //! Sets the number of threads over row blocks (>= 1; results do not depend on it).
  void setThreads(int threads) {
    if (threads < 1) detail::fail("metapref::rl::StateEntropyReward::setThreads()", "threads", ">= 1", threads);
    options_.threads = threads;
  }
  const RunningMeanStd& statistics() const { return stats_; }
  //! The raw k-th-neighbour distances of the last batch.
  const Eigen::VectorXd& lastDistances() const { return dist_; }
  //! The global indices of the last subset (m, in draw order).
  const std::vector<std::int64_t>& lastCandidates() const { return candIndex_; }

  /**
   * Writes the intrinsic reward of every batch row.  The subset is drawn from rng; a row whose
   * subset holds fewer than k other transitions uses the farthest one it has (0 if none).
   * Allocates nothing once sized (same batch size, width, k and thread count as the last call)
   * for observation widths up to 64; wider, Eigen heap-allocates its packed operand per tile
   * (256 x width doubles above its 128 KB stack limit).
   */
  template <class S>
  void fill(ReplayBuffer<S>& buffer, TransitionBatch<S>& batch, Rng& rng) {
    const Eigen::Index n = batch.size(), d = buffer.observationDim();
    detail::checkSize("metapref::rl::StateEntropyReward::fill()", "observation width of the batch", d,
                      batch.observations.cols());
    if (buffer.empty()) detail::fail("metapref::rl::StateEntropyReward::fill()", "transitions in the buffer", "> 0", 0);
    const Eigen::Index m = options_.candidates;
    if (cand_.rows() != m || cand_.cols() != d) cand_.resize(m, d);
    candIndex_.resize(static_cast<std::size_t>(m));
    const auto held = static_cast<std::uint64_t>(buffer.size());
    for (Eigen::Index c = 0; c < m; ++c) {
      const std::int64_t t = buffer.oldest() + static_cast<std::int64_t>(uniformIndex(rng, held));
      candIndex_[static_cast<std::size_t>(c)] = t;
      cand_.row(c) = buffer.observations().row(buffer.slot(t)).template cast<double>();
    }
    if (x_.rows() != n || x_.cols() != d) x_.resize(n, d);
    x_ = batch.observations.template cast<double>();
    if (xn_.size() != n) xn_.resize(n);
    if (cn_.size() != m) cn_.resize(m);
    xn_.noalias() = x_.rowwise().squaredNorm();
    cn_.noalias() = cand_.rowwise().squaredNorm();
    if (dist_.size() != n) dist_.resize(n);

    // Work items are row blocks (fixed by n); thread t takes blocks t, t + T, ... with its own workspace.
    const int blocks = static_cast<int>((n + kRowBlock - 1) / kRowBlock);
    const int threads = std::max(1, std::min(options_.threads, blocks));
    const Eigen::Index k = options_.k;
    if (static_cast<int>(work_.size()) < threads) work_.resize(static_cast<std::size_t>(threads));
    for (int t = 0; t < threads; ++t) work_[static_cast<std::size_t>(t)].reserve(std::min(m, kCandidateBlock), k);
    parallelFor(threads, threads, [&](int t) {
      Workspace& ws = work_[static_cast<std::size_t>(t)];
      for (int b = t; b < blocks; b += threads) rowBlock(batch.indices, b, ws);
    });

    stats_.update(dist_);
    const double sd = std::max(stats_.standardDeviation(), options_.minStd);
    for (Eigen::Index i = 0; i < n; ++i) batch.rewards(i) = static_cast<S>(dist_(i) / sd);
  }

  //! Saves / restores the running moments (the only state).
  void save(BinaryWriter& w) const { stats_.save(w); }
  void load(BinaryReader& r) { stats_.load(r); }

 private:
  static constexpr Eigen::Index kGroup = 8;  // values per rejection test

  // Scratch of one thread: a product tile (candidates x rows, so a row's dot products are one
  // contiguous column) and, per row of the block, its kept values and how many it holds.
  struct Workspace {
    Eigen::MatrixXd dots;
    Eigen::MatrixXd kept;  // k x kRowBlock
    std::vector<Eigen::Index> count;
    void reserve(Eigen::Index candidateRows, Eigen::Index k) {
      if (dots.rows() != candidateRows || dots.cols() != kRowBlock) dots.resize(candidateRows, kRowBlock);
      if (kept.rows() != k || kept.cols() != kRowBlock) kept.resize(k, kRowBlock);
      count.resize(static_cast<std::size_t>(kRowBlock));
    }
  };

  // Offers v to the k smallest kept[0..count): a sorted array (ascending) for small k, a max-heap
  // otherwise.  Returns the largest kept value once count == k (the rejection threshold).
  static double offer(double* kept, Eigen::Index& count, Eigen::Index k, double v) {
    if (k <= kSortedMax) {
      Eigen::Index pos = count < k ? count++ : k - 1;
      while (pos > 0 && kept[pos - 1] > v) {
        kept[pos] = kept[pos - 1];
        --pos;
      }
      kept[pos] = v;
      return kept[count - 1];
    }
    if (count < k) {
      kept[count++] = v;
      std::push_heap(kept, kept + count);
    } else {
      std::pop_heap(kept, kept + k);
      kept[k - 1] = v;
      std::push_heap(kept, kept + k);
    }
    return kept[0];
  }

  // The k-th neighbour distance of the rows of block b (see the class comment).
  void rowBlock(const std::vector<std::int64_t>& self, int b, Workspace& ws) {
    const Eigen::Index n = x_.rows(), m = cand_.rows(), k = options_.k;
    const Eigen::Index r0 = b * kRowBlock, rows = std::min(kRowBlock, n - r0);
    std::fill(ws.count.begin(), ws.count.end(), Eigen::Index{0});
    const std::int64_t* index = candIndex_.data();
    for (Eigen::Index c0 = 0; c0 < m; c0 += kCandidateBlock) {
      const Eigen::Index cols = std::min(kCandidateBlock, m - c0);
      auto dots = ws.dots.topLeftCorner(cols, rows);
      dots.noalias() = cand_.middleRows(c0, cols) * x_.middleRows(r0, rows).transpose();
      for (Eigen::Index r = 0; r < rows; ++r) {
        const Eigen::Index i = r0 + r;
        const std::int64_t own = self[static_cast<std::size_t>(i)];
        const double xn = xn_(i);
        const double* dot = ws.dots.col(r).data();
        const double* cn = cn_.data() + c0;
        double* kept = ws.kept.col(r).data();
        Eigen::Index& count = ws.count[static_cast<std::size_t>(r)];
        double worst = count == k ? (k <= kSortedMax ? kept[k - 1] : kept[0]) : 0.0;
        Eigen::Index c = 0;
        for (; c < cols && count < k; ++c)  // filling: every other transition enters
          if (index[c0 + c] != own) worst = offer(kept, count, k, std::max(0.0, xn + cn[c] - 2.0 * dot[c]));
        // Groups of kGroup values with one vectorisable test for "any would enter".
        for (; c + kGroup <= cols; c += kGroup) {
          double v[kGroup];
          bool enter = false;
          for (Eigen::Index j = 0; j < kGroup; ++j) {
            v[j] = std::max(0.0, xn + cn[c + j] - 2.0 * dot[c + j]);
            enter |= v[j] < worst;
          }
          if (enter)
            for (Eigen::Index j = 0; j < kGroup; ++j)
              if (v[j] < worst && index[c0 + c + j] != own) worst = offer(kept, count, k, v[j]);
        }
        for (; c < cols; ++c) {
          const double v = std::max(0.0, xn + cn[c] - 2.0 * dot[c]);
          if (v < worst && index[c0 + c] != own) worst = offer(kept, count, k, v);
        }
      }
    }
    for (Eigen::Index r = 0; r < rows; ++r) {
      const Eigen::Index count = ws.count[static_cast<std::size_t>(r)];
      const double* kept = ws.kept.col(r).data();
      // Fewer than k others: the farthest one (the largest kept); none: 0.
      const double far = count == 0 ? 0.0 : (k <= kSortedMax ? kept[count - 1] : kept[0]);
      dist_(r0 + r) = std::sqrt(far);
    }
  }

  Options options_;
  RunningMeanStd stats_;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> cand_;  // m x d, rows copied whole
  Eigen::MatrixXd x_;
  Eigen::VectorXd xn_, cn_, dist_;
  std::vector<std::int64_t> candIndex_;
  std::vector<Workspace> work_;
};

}  // namespace metapref::rl

#endif
