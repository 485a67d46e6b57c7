/**
 * @file rl/replay_buffer.hpp
 * @brief A ring-buffer replay memory of transitions with episode boundaries, uniform batch
 *        sampling into preallocated matrices, and query-segment extraction.  MIT License.
 *
 * Every transition (s, a, r_env, s', terminated, truncated) gets a global index t = 0, 1, 2, ...
 * in the order it was added; it lives in slot t mod capacity until it is overwritten.  The buffer
 * holds the indices [totalAdded() - size(), totalAdded()).  Each transition also carries the id of
 * its episode: the id grows by one after every transition that is terminated or truncated (and
 * after endEpisode()), so k consecutive transitions form a segment of one episode exactly when
 * the first and the last have the same id and all k are still held.
 *
 * Besides the environment reward, each slot has room for a learned reward written back by a
 * reward source (B-Pref's relabelling, see rl/reward_source.hpp), with a flag saying whether it
 * is current; add() clears the flag.
 */
#ifndef METAPREF_RL_REPLAY_BUFFER_HPP
#define METAPREF_RL_REPLAY_BUFFER_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/random.hpp"
#include "metapref/preference/segment.hpp"

namespace metapref::rl {

/**
 * A batch of n sampled transitions, rows = samples.  `rewards` is what the critic trains on and
 * is written by a reward source; `envRewards` is the environment's reward of the same rows.
 */
template <class S>
struct TransitionBatch {
  using Matrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
  using Vector = Eigen::Matrix<S, Eigen::Dynamic, 1>;
  Matrix observations;      //!< n x obs_dim, s_t
  Matrix actions;           //!< n x act_dim, a_t
  Matrix nextObservations;  //!< n x obs_dim, s_{t+1}
  Vector envRewards;        //!< n, the environment's reward
  Vector rewards;           //!< n, the critic's reward (filled by a reward source)
  Vector terminated;        //!< n, 1 where the episode ended in an absorbing state, else 0
  Vector truncated;         //!< n, 1 where the time limit ended the episode, else 0
  std::vector<std::int64_t> indices;  //!< n global transition indices

  //! Number of rows.
  Eigen::Index size() const { return observations.rows(); }
  //! Sizes every member for n rows (allocates only when the shape changes).
  void resize(Eigen::Index n, Eigen::Index obsDim, Eigen::Index actDim) {
    if (observations.rows() != n || observations.cols() != obsDim) observations.resize(n, obsDim);
    if (nextObservations.rows() != n || nextObservations.cols() != obsDim) nextObservations.resize(n, obsDim);
    if (actions.rows() != n || actions.cols() != actDim) actions.resize(n, actDim);
    if (envRewards.size() != n) envRewards.resize(n);
    if (rewards.size() != n) rewards.resize(n);
    if (terminated.size() != n) terminated.resize(n);
    if (truncated.size() != n) truncated.resize(n);
    indices.resize(static_cast<std::size_t>(n));
  }
};

/**
 * Ring buffer of transitions stored in precision S (row-major, one row per slot).
 * @tparam S storage scalar (float for training, double for tests).
 */
template <class S = float>
class ReplayBuffer {
 public:
  using Scalar = S;
  using RowMatrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using Vector = Eigen::Matrix<S, Eigen::Dynamic, 1>;
  using Batch = TransitionBatch<S>;

  struct Options {
    Eigen::Index capacity = 1'000'000;  //!< slots, >= 1
    void validate() const {
      if (capacity < 1)
        detail::fail("metapref::rl::ReplayBuffer::Options::validate()", "capacity", ">= 1", capacity);
    }
  };

  /**
   * @param obsDim observation width (> 0); @param actDim action width (> 0);
   * @param options capacity.  Storage for every slot is allocated here, once.
   */
  ReplayBuffer(Eigen::Index obsDim, Eigen::Index actDim, Options options = {}) : options_(options) {
    constexpr std::string_view where = "metapref::rl::ReplayBuffer::ReplayBuffer()";
    detail::checkPositive(where, "observation width", obsDim);
    detail::checkPositive(where, "action width", actDim);
    options_.validate();
    const Eigen::Index C = options_.capacity;
    obs_.resize(C, obsDim);
    next_.resize(C, obsDim);
    act_.resize(C, actDim);
    reward_.resize(C);
    learned_.resize(C);
    learnedValid_.assign(static_cast<std::size_t>(C), 0);
    terminated_.assign(static_cast<std::size_t>(C), 0);
    truncated_.assign(static_cast<std::size_t>(C), 0);
    episode_.assign(static_cast<std::size_t>(C), 0);
  }

  const Options& options() const { return options_; }            //!< the options
  Eigen::Index capacity() const { return options_.capacity; }     //!< slots
  Eigen::Index observationDim() const { return obs_.cols(); }     //!< obs_dim
  Eigen::Index actionDim() const { return act_.cols(); }          //!< act_dim
  //! Transitions held, min(totalAdded(), capacity()).
  Eigen::Index size() const { return static_cast<Eigen::Index>(std::min<std::int64_t>(total_, options_.capacity)); }
  //! Whether nothing is held.
  bool empty() const { return total_ == 0; }
  //! Transitions ever added: the global index the next one gets (the write head).
  std::int64_t totalAdded() const { return total_; }
  //! Global index of the oldest transition held.
  std::int64_t oldest() const { return total_ - size(); }
  //! Whether global index t is held.
  bool holds(std::int64_t t) const { return t >= oldest() && t < total_; }
  //! Slot of global index t.
  Eigen::Index slot(std::int64_t t) const { return static_cast<Eigen::Index>(t % options_.capacity); }

  /**
   * Appends one transition (overwriting the oldest when full).
   * @throws DimensionError on wrong widths, NonFiniteError on non-finite values.
   */
  template <class D1, class D2, class D3>
  void add(const Eigen::MatrixBase<D1>& observation, const Eigen::MatrixBase<D2>& action, double reward,
           const Eigen::MatrixBase<D3>& nextObservation, bool terminated, bool truncated) {
    constexpr std::string_view where = "metapref::rl::ReplayBuffer::add()";
    detail::checkSize(where, "size of `observation`", observationDim(), observation.size());
    detail::checkSize(where, "size of `action`", actionDim(), action.size());
    detail::checkSize(where, "size of `nextObservation`", observationDim(), nextObservation.size());
    detail::checkFinite(where, "observation", observation);
    detail::checkFinite(where, "action", action);
    detail::checkFinite(where, "nextObservation", nextObservation);
    if (!std::isfinite(reward)) detail::fail<NonFiniteError>(where, "reward", "a finite value", reward);
    const Eigen::Index i = slot(total_);
    const auto u = static_cast<std::size_t>(i);
    for (Eigen::Index j = 0; j < observationDim(); ++j) {
      obs_(i, j) = static_cast<S>(observation(j));
      next_(i, j) = static_cast<S>(nextObservation(j));
    }
    for (Eigen::Index j = 0; j < actionDim(); ++j) act_(i, j) = static_cast<S>(action(j));
    reward_(i) = static_cast<S>(reward);
    learned_(i) = S(0);
    learnedValid_[u] = 0;
    terminated_[u] = terminated ? 1 : 0;
    truncated_[u] = truncated ? 1 : 0;
    episode_[u] = episodeId_;
    ++total_;
    if (terminated || truncated) ++episodeId_;
    lastEnded_ = terminated || truncated;
  }

  /**
   * Ends the current episode without a terminal flag (e.g. the trainer abandons an episode), so
   * that no segment joins the transitions before and after.  Does nothing right after an end.
   */
  void endEpisode() {
    if (total_ > 0 && !lastEnded_) {
      ++episodeId_;
      lastEnded_ = true;
    }
  }

  //! Episode id of the held global index t.
  std::int64_t episodeOf(std::int64_t t) const { return episode_[static_cast<std::size_t>(slot(checkHeld(t)))]; }
  //! Whether the held transition t ended its episode in an absorbing state.
  bool terminatedAt(std::int64_t t) const { return terminated_[static_cast<std::size_t>(slot(checkHeld(t)))] != 0; }
  //! Whether the held transition t ended its episode by the time limit.
  bool truncatedAt(std::int64_t t) const { return truncated_[static_cast<std::size_t>(slot(checkHeld(t)))] != 0; }
  //! Environment reward of the held transition t.
  double rewardAt(std::int64_t t) const { return static_cast<double>(reward_(slot(checkHeld(t)))); }

  // ---- raw storage (slot-indexed), for reward sources and samplers ----
  const RowMatrix& observations() const { return obs_; }        //!< capacity x obs_dim
  const RowMatrix& actions() const { return act_; }             //!< capacity x act_dim
  const RowMatrix& nextObservations() const { return next_; }   //!< capacity x obs_dim
  const Vector& envRewards() const { return reward_; }          //!< capacity
  //! Learned (relabelled) reward per slot; valid where learnedValid(slot).
  const Vector& learnedRewards() const { return learned_; }
  bool learnedValid(Eigen::Index slot) const { return learnedValid_[static_cast<std::size_t>(slot)] != 0; }
  //! Writes the learned reward of a slot and marks it valid.
  void setLearnedReward(Eigen::Index slot, S value) {
    learned_(slot) = value;
    learnedValid_[static_cast<std::size_t>(slot)] = 1;
  }
  //! Marks every learned reward stale.
  void invalidateLearnedRewards() { std::fill(learnedValid_.begin(), learnedValid_.end(), 0); }

  /**
   * Draws n transitions uniformly with replacement from the held ones, with the caller's
   * generator, into `batch` (resized once, then reused).  batch.rewards is set to the
   * environment reward; a reward source may overwrite it.
   * @throws InvalidArgument if the buffer is empty, DimensionError if n <= 0.
   */
  void sample(Eigen::Index n, Rng& rng, Batch& batch) const {
    constexpr std::string_view where = "metapref::rl::ReplayBuffer::sample()";
    detail::checkPositive(where, "batch size", n);
    if (empty()) detail::fail(where, "transitions in the buffer", "> 0", 0);
    batch.resize(n, observationDim(), actionDim());
    const std::int64_t base = oldest();
    const auto held = static_cast<std::uint64_t>(size());
    for (Eigen::Index r = 0; r < n; ++r) {
      const std::int64_t t = base + static_cast<std::int64_t>(uniformIndex(rng, held));
      gather(t, r, batch);
    }
  }

  //! Fills row r of `batch` (already sized) with the held transition t.
  void gather(std::int64_t t, Eigen::Index r, Batch& batch) const {
    const Eigen::Index i = slot(t);
    const auto u = static_cast<std::size_t>(i);
    batch.observations.row(r) = obs_.row(i);
    batch.nextObservations.row(r) = next_.row(i);
    batch.actions.row(r) = act_.row(i);
    batch.envRewards(r) = reward_(i);
    batch.rewards(r) = reward_(i);
    batch.terminated(r) = terminated_[u] ? S(1) : S(0);
    batch.truncated(r) = truncated_[u] ? S(1) : S(0);
    batch.indices[static_cast<std::size_t>(r)] = t;
  }

  /**
   * Whether the k transitions [t, t + k) are all held and belong to one episode: they never cross
   * an episode end (only the last may end it) nor the ring's write head.
   */
  bool segmentFits(std::int64_t t, Eigen::Index k) const {
    if (k <= 0 || t < oldest() || t + k > total_) return false;
    return episode_[static_cast<std::size_t>(slot(t))] == episode_[static_cast<std::size_t>(slot(t + k - 1))];
  }

  /**
   * The segment of k transitions starting at global index t, with the true rewards attached and
   * `start` = t.
   * @throws InvalidArgument if it does not fit (see segmentFits()).
   */
  Segment segment(std::int64_t t, Eigen::Index k) const {
    constexpr std::string_view where = "metapref::rl::ReplayBuffer::segment()";
    detail::checkPositive(where, "segment length", k);
    if (!segmentFits(t, k)) {
      std::ostringstream what, expected;
      what << "start " << t << " with length " << k;
      expected << "a window of one episode inside the held range [" << oldest() << ", " << total_ << ")";
      detail::fail(where, what.str(), expected.str(), "a window that crosses an episode end or the held range");
    }
    Segment s;
    s.observations.resize(k, observationDim());
    s.actions.resize(k, actionDim());
    s.rewards.resize(k);
    for (Eigen::Index j = 0; j < k; ++j) {
      const Eigen::Index i = slot(t + j);
      s.observations.row(j) = obs_.row(i).template cast<double>();
      s.actions.row(j) = act_.row(i).template cast<double>();
      s.rewards(j) = static_cast<double>(reward_(i));
    }
    s.start = t;
    return s;
  }

  /**
   * Draws the start of a k-step segment uniformly over every start that fits: rejection from the
   * held range (up to 64 tries), then an exact draw over the list of fitting starts.
   * @throws InvalidArgument if no k-step window of one episode is held.
   */
  std::int64_t randomSegmentStart(Eigen::Index k, Rng& rng) const {
    constexpr std::string_view where = "metapref::rl::ReplayBuffer::randomSegmentStart()";
    detail::checkPositive(where, "segment length", k);
    if (k > size()) detail::fail(where, "segment length", "<= transitions held (" + std::to_string(size()) + ")", k);
    const auto starts = static_cast<std::uint64_t>(size() - k + 1);
    for (int attempt = 0; attempt < 64; ++attempt) {
      const std::int64_t t = oldest() + static_cast<std::int64_t>(uniformIndex(rng, starts));
      if (segmentFits(t, k)) return t;
    }
    std::vector<std::int64_t> fits;
    for (std::int64_t t = oldest(); t + k <= total_; ++t)
      if (segmentFits(t, k)) fits.push_back(t);
    if (fits.empty())
      detail::fail(where, "segments of length " + std::to_string(k), "at least one window of one episode", "none");
    return fits[static_cast<std::size_t>(uniformIndex(rng, fits.size()))];
  }
  //! A uniformly drawn k-step segment (see randomSegmentStart()).
  Segment randomSegment(Eigen::Index k, Rng& rng) const { return segment(randomSegmentStart(k, rng), k); }

  // ---- checkpoints ----

  //! Appends the whole buffer (options, counters, every held slot) to a writer.
  void save(BinaryWriter& w) const {
    w.putString("metapref.ReplayBuffer");
    w.put<std::uint32_t>(1);
    w.put<std::uint32_t>(static_cast<std::uint32_t>(sizeof(S)));
    w.put<std::int64_t>(options_.capacity);
    w.put<std::int64_t>(observationDim());
    w.put<std::int64_t>(actionDim());
    w.put<std::int64_t>(total_);
    w.put<std::int64_t>(episodeId_);
    w.put<std::uint8_t>(lastEnded_ ? 1 : 0);
    const Eigen::Index n = size();  // slots [0, n) are the held ones
    const auto un = static_cast<std::size_t>(n);
    w.putArray(obs_.data(), un * static_cast<std::size_t>(observationDim()));
    w.putArray(next_.data(), un * static_cast<std::size_t>(observationDim()));
    w.putArray(act_.data(), un * static_cast<std::size_t>(actionDim()));
    w.putArray(reward_.data(), un);
    w.putArray(learned_.data(), un);
    w.putArray(learnedValid_.data(), un);
    w.putArray(terminated_.data(), un);
    w.putArray(truncated_.data(), un);
    w.putArray(episode_.data(), un);
  }

  /**
   * Reads a buffer written by save() into this one, whose capacity and widths must match.  The
   * buffer changes only if the whole record reads cleanly.
   * @throws FormatError on a damaged or mismatched record.
   */
  void load(BinaryReader& r) {
    if (r.getString(64) != "metapref.ReplayBuffer") detail::fail<FormatError>(r.where(), "replay buffer record", "metapref.ReplayBuffer", "another record");
    const auto version = r.get<std::uint32_t>();
    if (version != 1) detail::fail<FormatError>(r.where(), "replay buffer version", 1, version);
    const auto scalar = r.get<std::uint32_t>();
    if (scalar != sizeof(S)) detail::fail<FormatError>(r.where(), "replay buffer scalar size", sizeof(S), scalar);
    const auto cap = r.get<std::int64_t>(), od = r.get<std::int64_t>(), ad = r.get<std::int64_t>();
    if (cap != options_.capacity) detail::fail<FormatError>(r.where(), "replay buffer capacity", options_.capacity, cap);
    if (od != observationDim()) detail::fail<FormatError>(r.where(), "replay buffer observation width", observationDim(), od);
    if (ad != actionDim()) detail::fail<FormatError>(r.where(), "replay buffer action width", actionDim(), ad);
    const auto total = r.get<std::int64_t>(), episode = r.get<std::int64_t>();
    const bool lastEnded = r.get<std::uint8_t>() != 0;
    if (total < 0 || episode < 0) detail::fail<FormatError>(r.where(), "replay buffer counters", ">= 0", total);
    const std::int64_t held = std::min<std::int64_t>(total, cap);
    const auto un = static_cast<std::size_t>(held);
    const std::size_t need = un * (2 * static_cast<std::size_t>(od) + static_cast<std::size_t>(ad) + 2) * sizeof(S) +
                             un * (3 * sizeof(std::uint8_t) + sizeof(std::int64_t));
    if (r.remaining() < need)
      detail::fail<FormatError>(r.where(), "replay buffer record truncated", need, r.remaining());
    // Everything fits: from here on no read can fail, so the buffer is never left half-read.
    total_ = total;
    episodeId_ = episode;
    lastEnded_ = lastEnded;
    r.getArray(obs_.data(), un * static_cast<std::size_t>(od));
    r.getArray(next_.data(), un * static_cast<std::size_t>(od));
    r.getArray(act_.data(), un * static_cast<std::size_t>(ad));
    r.getArray(reward_.data(), un);
    r.getArray(learned_.data(), un);
    r.getArray(learnedValid_.data(), un);
    r.getArray(terminated_.data(), un);
    r.getArray(truncated_.data(), un);
    r.getArray(episode_.data(), un);
  }

  //! Writes the buffer to a file atomically, with a trailing CRC-32.
  void save(const std::filesystem::path& path) const { saveWithChecksum(*this, path); }
  //! Reads a file written by save(path).
  void load(const std::filesystem::path& path) { loadWithChecksum(*this, path); }

 private:
  std::int64_t checkHeld(std::int64_t t) const {
    if (!holds(t)) {
      std::ostringstream range;  // (a stream, not string +: g++ 12 warns falsely on the latter)
      range << "a held index in [" << oldest() << ", " << total_ << ")";
      detail::fail("metapref::rl::ReplayBuffer", "transition index", range.str(), t);
    }
    return t;
  }

  Options options_;
  RowMatrix obs_, next_, act_;
  Vector reward_, learned_;
  std::vector<std::uint8_t> learnedValid_, terminated_, truncated_;
  std::vector<std::int64_t> episode_;
  std::int64_t total_ = 0;
  std::int64_t episodeId_ = 0;
  bool lastEnded_ = false;
};

}  // namespace metapref::rl

#endif
