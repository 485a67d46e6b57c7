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
 */
class StateEntropyReward {
 public:
  struct Options {
    Eigen::Index k = 5;              //!< neighbour rank, >= 1
    Eigen::Index candidates = 10240;  //!< m, subset size (20 x 512, as the authors), >= 1
    double minStd = 1e-8;            //!< floor of sigma-hat, > 0
    void validate() const {
      constexpr std::string_view where = "metapref::rl::StateEntropyReward::Options::validate()";
      if (k < 1) detail::fail(where, "k", ">= 1", k);
      if (candidates < 1) detail::fail(where, "candidates", ">= 1", candidates);
      if (!(minStd > 0.0 && std::isfinite(minStd))) detail::fail(where, "minStd", "a finite value > 0", minStd);
    }
  };

  StateEntropyReward() : StateEntropyReward(Options{}) {}
  explicit StateEntropyReward(Options options) : options_(options) { options_.validate(); }
  std::string name() const { return "state_entropy"; }
  const Options& options() const { return options_; }
  const RunningMeanStd& statistics() const { return stats_; }
  //! The raw k-th-neighbour distances of the last batch.
  const Eigen::VectorXd& lastDistances() const { return dist_; }
  //! The global indices of the last subset (m, in draw order).
  const std::vector<std::int64_t>& lastCandidates() const { return candIndex_; }

  /**
   * Writes the intrinsic reward of every batch row.  The subset is drawn from rng; a row whose
   * subset holds fewer than k other transitions uses the farthest one it has (0 if none).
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
    // Squared distances ||x||^2 + ||c||^2 - 2 x.c by one product (n x m).
    if (d2_.rows() != n || d2_.cols() != m) d2_.resize(n, m);
    d2_.noalias() = x_ * cand_.transpose();
    xn_ = x_.rowwise().squaredNorm();
    cn_ = cand_.rowwise().squaredNorm();
    if (dist_.size() != n) dist_.resize(n);
    row_.resize(static_cast<std::size_t>(m));
    for (Eigen::Index i = 0; i < n; ++i) {
      const std::int64_t self = batch.indices[static_cast<std::size_t>(i)];
      std::size_t cnt = 0;
      for (Eigen::Index c = 0; c < m; ++c) {
        if (candIndex_[static_cast<std::size_t>(c)] == self) continue;
        row_[cnt++] = std::max(0.0, xn_(i) + cn_(c) - 2.0 * d2_(i, c));
      }
      if (cnt == 0) {
        dist_(i) = 0.0;
        continue;
      }
      const std::size_t kth = std::min(static_cast<std::size_t>(options_.k), cnt) - 1;
      std::nth_element(row_.begin(), row_.begin() + static_cast<std::ptrdiff_t>(kth), row_.begin() + static_cast<std::ptrdiff_t>(cnt));
      dist_(i) = std::sqrt(row_[kth]);
    }
    stats_.update(dist_);
    const double sd = std::max(stats_.standardDeviation(), options_.minStd);
    for (Eigen::Index i = 0; i < n; ++i) batch.rewards(i) = static_cast<S>(dist_(i) / sd);
  }

  //! Saves / restores the running moments (the only state).
  void save(BinaryWriter& w) const { stats_.save(w); }
  void load(BinaryReader& r) { stats_.load(r); }

 private:
  Options options_;
  RunningMeanStd stats_;
  Eigen::MatrixXd cand_, x_, d2_;
  Eigen::VectorXd xn_, cn_, dist_;
  std::vector<std::int64_t> candIndex_;
  std::vector<double> row_;
};

}  // namespace metapref::rl

#endif
