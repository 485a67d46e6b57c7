/**
 * @file data/dataset.hpp
 * @brief Offline transitions per task, episode-aware segment sampling and the dataset file.
 *        MIT License.
 *
 * A TransitionDataset holds, for each task of a family, N transitions
 * (s_t, a_t, r_t, s'_t, terminated_t, truncated_t) in collection order.  Episodes are
 * consecutive runs of transitions; each ends at a transition with `terminated` or `truncated`
 * set (never both), and the last transition of a task always ends an episode (a collector that
 * runs out of budget mid-episode marks that transition truncated).
 *
 * Segments of length k start at any index i whose k steps i .. i+k-1 lie in one episode; the
 * sampler draws uniformly over all such starts (so long episodes contribute proportionally more
 * segments, and episodes shorter than k none).
 *
 * File format (version 1), little-endian, written atomically:
 *
 *   offset  field
 *   0       magic "MPREFDS\0" (8 bytes)
 *   8       u32 version = 1
 *   12      u32 length + bytes: environment name
 *   .       u32 obsDim, u32 actDim, u32 taskCount
 *   .       per task:  u32 p, p x f64 task parameters
 *                      u64 N
 *                      N*obsDim f64 observations   (row-major: transition by transition)
 *                      N*actDim f64 actions        (row-major)
 *                      N        f64 rewards
 *                      N*obsDim f64 next observations (row-major)
 *                      N        u8  flags (bit 0 terminated, bit 1 truncated)
 *   end-4   u32 CRC-32 (IEEE) of every byte before it
 *
 * load() verifies the checksum first, then the magic, version, sizes, flags and finiteness, and
 * throws FormatError naming the file and the first problem.  A reader in Python:
 *
 * @code{.py}
 *   import struct, zlib, numpy as np
 *   b = open("dataset.mpds", "rb").read()
 *   assert zlib.crc32(b[:-4]) == struct.unpack("<I", b[-4:])[0] and b[:8] == b"MPREFDS\0"
 *   o = 12; n = struct.unpack_from("<I", b, o)[0]; env = b[o + 4:o + 4 + n].decode(); o += 4 + n
 *   ds, da, tasks = struct.unpack_from("<3I", b, o); o += 12
 *   def take(count, dtype, shape):
 *       global o; a = np.frombuffer(b, dtype, count, o).reshape(shape); o += a.nbytes; return a
 *   for _ in range(tasks):
 *       p = struct.unpack_from("<I", b, o)[0]; o += 4; task = take(p, "<f8", (p,))
 *       N = struct.unpack_from("<Q", b, o)[0]; o += 8
 *       obs, act, rew = take(N * ds, "<f8", (N, ds)), take(N * da, "<f8", (N, da)), take(N, "<f8", (N,))
 *       nxt, flags = take(N * ds, "<f8", (N, ds)), take(N, "u1", (N,))   # terminated = flags & 1
 * @endcode
 */
#ifndef METAPREF_DATA_DATASET_HPP
#define METAPREF_DATA_DATASET_HPP

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/preference/segment.hpp"

namespace metapref {

//! Transitions of one task, in collection order.
struct TaskData {
  Task task;                          //!< the task the rewards belong to
  Eigen::MatrixXd observations;       //!< N x obsDim, s_t
  Eigen::MatrixXd actions;            //!< N x actDim, a_t (clipped, as the env applied them)
  Eigen::VectorXd rewards;            //!< N, r_t
  Eigen::MatrixXd nextObservations;   //!< N x obsDim, s'_t
  std::vector<std::uint8_t> terminated;  //!< N, 1 if the task ended the episode at t
  std::vector<std::uint8_t> truncated;   //!< N, 1 if a time limit (or the budget) ended it at t

  //! Allocates n transitions of the given widths.
  void resize(Eigen::Index n, Eigen::Index obsDim, Eigen::Index actDim) {
    observations.resize(n, obsDim);
    actions.resize(n, actDim);
    rewards.resize(n);
    nextObservations.resize(n, obsDim);
    terminated.assign(static_cast<std::size_t>(n), 0);
    truncated.assign(static_cast<std::size_t>(n), 0);
  }
  //! Number of transitions N.
  Eigen::Index size() const { return rewards.size(); }
  //! Whether transition t ends an episode.
  bool endsEpisode(Eigen::Index t) const {
    return terminated[static_cast<std::size_t>(t)] || truncated[static_cast<std::size_t>(t)];
  }
  //! Episodes as [begin, end) index ranges, in order.
  std::vector<std::pair<Eigen::Index, Eigen::Index>> episodes() const {
    std::vector<std::pair<Eigen::Index, Eigen::Index>> out;
    Eigen::Index b = 0;
    for (Eigen::Index t = 0; t < size(); ++t)
      if (endsEpisode(t)) {
        out.emplace_back(b, t + 1);
        b = t + 1;
      }
    return out;
  }

  //! Throws (DimensionError / NonFiniteError / InvalidArgument) unless the parts are consistent.
  void validate(std::string_view where) const {
    const Eigen::Index n = size();
    detail::checkSize(where, "rows of observations", n, observations.rows());
    detail::checkSize(where, "rows of actions", n, actions.rows());
    detail::checkSize(where, "rows of next observations", n, nextObservations.rows());
    detail::checkSize(where, "columns of next observations", observations.cols(),
                      nextObservations.cols());
    detail::checkSize(where, "size of terminated", n, static_cast<Eigen::Index>(terminated.size()));
    detail::checkSize(where, "size of truncated", n, static_cast<Eigen::Index>(truncated.size()));
    detail::checkFinite(where, "observations", observations);
    detail::checkFinite(where, "actions", actions);
    detail::checkFinite(where, "rewards", rewards);
    detail::checkFinite(where, "next observations", nextObservations);
    for (Eigen::Index t = 0; t < n; ++t) {
      const auto i = static_cast<std::size_t>(t);
      if (terminated[i] > 1 || truncated[i] > 1 || (terminated[i] && truncated[i]))
        detail::fail(where, "episode flags at transition " + detail::str(t),
                     "at most one of terminated/truncated", "terminated=" +
                         detail::str(int(terminated[i])) + " truncated=" + detail::str(int(truncated[i])));
    }
    if (n > 0 && !endsEpisode(n - 1))
      detail::fail(where, "the last transition", "to end an episode (terminated or truncated)",
                   "neither flag");
  }
};

/**
 * Draws segment starts uniformly among those whose k steps stay in one episode of a task.
 * Built once per (task, k); sampling is O(log episodes).
 */
class SegmentSampler {
 public:
  SegmentSampler(const TaskData& data, Eigen::Index length) : length_(length) {
    detail::checkPositive("metapref::SegmentSampler()", "segment length", length);
    for (const auto& [b, e] : data.episodes()) {
      const Eigen::Index n = e - b - length + 1;
      if (n <= 0) continue;
      begins_.push_back(b);
      cumulative_.push_back(count_ += n);
    }
  }
  //! Number of valid starts.
  std::int64_t count() const { return count_; }
  //! Segment length k.
  Eigen::Index length() const { return length_; }
  //! The i-th valid start (0 <= i < count()), in index order.
  Eigen::Index start(std::int64_t i) const {
    const auto it = std::upper_bound(cumulative_.begin(), cumulative_.end(), i);
    const auto e = static_cast<std::size_t>(it - cumulative_.begin());
    const std::int64_t before = e == 0 ? 0 : cumulative_[e - 1];
    return begins_[e] + (i - before);
  }
  //! A uniformly drawn valid start; throws InvalidArgument if there is none.
  Eigen::Index sample(Rng& rng) const {
    if (count_ == 0)
      detail::fail("metapref::SegmentSampler::sample()", "episodes of at least the segment length",
                   ">= 1 valid start for length " + detail::str(length_), 0);
    return start(static_cast<std::int64_t>(uniformIndex(rng, static_cast<std::uint64_t>(count_))));
  }

 private:
  Eigen::Index length_;
  std::vector<Eigen::Index> begins_;
  std::vector<std::int64_t> cumulative_;
  std::int64_t count_ = 0;
};

//! Offline transitions for a family of tasks; see the file comment for the format.
class TransitionDataset {
 public:
  static constexpr std::uint32_t kVersion = 1;
  static constexpr char kMagic[8] = {'M', 'P', 'R', 'E', 'F', 'D', 'S', '\0'};

  TransitionDataset() = default;
  //! An empty dataset for an environment with these observation and action sizes.
  TransitionDataset(std::string env, Eigen::Index obsDim, Eigen::Index actDim)
      : env_(std::move(env)), obsDim_(obsDim), actDim_(actDim) {
    detail::checkPositive("metapref::TransitionDataset()", "observation size", obsDim);
    detail::checkPositive("metapref::TransitionDataset()", "action size", actDim);
  }

  //! Appends a task's transitions (validated; sizes must match the dataset's).
  void addTask(TaskData data) {
    constexpr std::string_view w = "metapref::TransitionDataset::addTask()";
    detail::checkSize(w, "observation columns", obsDim_, data.observations.cols());
    detail::checkSize(w, "action columns", actDim_, data.actions.cols());
    data.validate(w);
    tasks_.push_back(std::move(data));
  }

  const std::string& envName() const { return env_; }
  Eigen::Index observationDim() const { return obsDim_; }
  Eigen::Index actionDim() const { return actDim_; }
  std::size_t taskCount() const { return tasks_.size(); }
  //! The data of task i (checked).
  const TaskData& taskData(std::size_t i) const {
    if (i >= tasks_.size())
      detail::fail("metapref::TransitionDataset::taskData()", "task index",
                   "< " + detail::str(tasks_.size()), i);
    return tasks_[i];
  }
  //! Every task, in order.
  std::vector<Task> tasks() const {
    std::vector<Task> out;
    for (const auto& t : tasks_) out.push_back(t.task);
    return out;
  }
  //! Total number of transitions.
  Eigen::Index transitionCount() const {
    Eigen::Index n = 0;
    for (const auto& t : tasks_) n += t.size();
    return n;
  }

  /**
   * The segment of task i starting at transition `start`, with its true rewards, `task = i`
   * and `start` filled.  Throws InvalidArgument if it would cross an episode end or the data.
   */
  Segment segment(std::size_t task, Eigen::Index start, Eigen::Index length) const {
    constexpr std::string_view w = "metapref::TransitionDataset::segment()";
    const TaskData& d = taskData(task);
    detail::checkPositive(w, "segment length", length);
    if (start < 0 || start + length > d.size())
      detail::fail(w, "segment [start, start + length)", "within [0, " + detail::str(d.size()) + ")",
                   "[" + detail::str(start) + ", " + detail::str(start + length) + ")");
    for (Eigen::Index t = start; t < start + length - 1; ++t)
      if (d.endsEpisode(t))
        detail::fail(w, "segment starting at " + detail::str(start), "to stay in one episode",
                     "an episode end at " + detail::str(t));
    Segment s;
    s.observations = d.observations.middleRows(start, length);
    s.actions = d.actions.middleRows(start, length);
    s.rewards = d.rewards.segment(start, length);
    s.task = static_cast<std::int64_t>(task);
    s.start = static_cast<std::int64_t>(start);
    return s;
  }
  //! A sampler of valid starts of task i for segments of `length` steps.
  SegmentSampler sampler(std::size_t task, Eigen::Index length) const {
    return SegmentSampler(taskData(task), length);
  }
  //! One uniformly drawn segment of task i.
  Segment sampleSegment(std::size_t task, Eigen::Index length, Rng& rng) const {
    return segment(task, sampler(task, length).sample(rng), length);
  }
  //! `count` uniformly drawn segments of task i (independent draws).
  std::vector<Segment> sampleSegments(std::size_t task, Eigen::Index length, std::size_t count,
                                      Rng& rng) const {
    const SegmentSampler s = sampler(task, length);
    std::vector<Segment> out;
    out.reserve(count);
    for (std::size_t i = 0; i < count; ++i) out.push_back(segment(task, s.sample(rng), length));
    return out;
  }

  //! The file bytes (format in the file comment), checksum included.
  std::string serialize() const {
    BinaryWriter w;
    w.putArray(kMagic, 8);
    w.put<std::uint32_t>(kVersion);
    w.putString(env_);
    w.put<std::uint32_t>(static_cast<std::uint32_t>(obsDim_));
    w.put<std::uint32_t>(static_cast<std::uint32_t>(actDim_));
    w.put<std::uint32_t>(static_cast<std::uint32_t>(tasks_.size()));
    for (const TaskData& d : tasks_) {
      d.task.write(w);
      w.put<std::uint64_t>(static_cast<std::uint64_t>(d.size()));
      putRowMajor(w, d.observations);
      putRowMajor(w, d.actions);
      w.putArray(d.rewards.data(), static_cast<std::size_t>(d.size()));
      putRowMajor(w, d.nextObservations);
      std::vector<std::uint8_t> flags(static_cast<std::size_t>(d.size()));
      for (std::size_t t = 0; t < flags.size(); ++t)
        flags[t] = static_cast<std::uint8_t>(d.terminated[t] | (d.truncated[t] << 1));
      w.putArray(flags.data(), flags.size());
    }
    w.putChecksum();
    return w.bytes();
  }
  //! CRC-32 of the serialized form (identifies the content; comparison files refer to it).
  std::uint32_t checksum() const {
    const std::string b = serialize();
    std::uint32_t c;
    std::memcpy(&c, b.data() + b.size() - 4, 4);
    return c;
  }

  //! Parses bytes written by serialize(); `name` is used in messages.  Throws FormatError.
  static TransitionDataset deserialize(std::string_view bytes, const std::string& name) {
    BinaryReader r(bytes, name);
    r.verifyTrailingChecksum();
    char magic[8];
    r.getArray(magic, 8);
    if (std::memcmp(magic, kMagic, 8) != 0)
      detail::fail<FormatError>(r.where(), "magic", "\"MPREFDS\" (a metapref transition dataset)",
                                "other bytes");
    const auto version = r.get<std::uint32_t>();
    if (version != kVersion) detail::fail<FormatError>(r.where(), "format version", kVersion, version);
    TransitionDataset ds;
    ds.env_ = r.getString(4096);
    ds.obsDim_ = r.get<std::uint32_t>();
    ds.actDim_ = r.get<std::uint32_t>();
    if (ds.obsDim_ < 1 || ds.obsDim_ > 4096 || ds.actDim_ < 1 || ds.actDim_ > 4096)
      detail::fail<FormatError>(r.where(), "observation/action sizes", "in [1, 4096]",
                                detail::str(ds.obsDim_) + "/" + detail::str(ds.actDim_));
    const auto taskCount = r.get<std::uint32_t>();
    for (std::uint32_t k = 0; k < taskCount; ++k) {
      TaskData d;
      d.task = Task::read(r);
      const auto n = r.get<std::uint64_t>();
      const std::uint64_t perRow = static_cast<std::uint64_t>(2 * ds.obsDim_ + ds.actDim_ + 1) * 8 + 1;
      if (n > r.remaining() / perRow)
        detail::fail<FormatError>(r.where(), "transition count of task " + detail::str(k),
                                  "<= " + detail::str(r.remaining() / perRow) + " (the bytes left)", n);
      const auto rows = static_cast<Eigen::Index>(n);
      d.resize(rows, ds.obsDim_, ds.actDim_);
      getRowMajor(r, d.observations);
      getRowMajor(r, d.actions);
      r.getArray(d.rewards.data(), static_cast<std::size_t>(n));
      getRowMajor(r, d.nextObservations);
      std::vector<std::uint8_t> flags(static_cast<std::size_t>(n));
      r.getArray(flags.data(), flags.size());
      for (std::size_t t = 0; t < flags.size(); ++t) {
        if (flags[t] > 2)
          detail::fail<FormatError>(r.where(), "episode flags of task " + detail::str(k) +
                                                   " at transition " + detail::str(t),
                                    "0, 1 or 2", int(flags[t]));
        d.terminated[t] = flags[t] & 1u;
        d.truncated[t] = (flags[t] >> 1) & 1u;
      }
      try {
        ds.addTask(std::move(d));
      } catch (const InvalidArgument& e) {
        detail::fail<FormatError>(r.where(), std::string("inconsistent task ") + detail::str(k) +
                                                 ": " + e.what());
      }
    }
    r.expectEnd();
    return ds;
  }

  //! Writes the dataset to `path` atomically.  @throws IoError
  void save(const std::filesystem::path& path) const { writeFileAtomically(path, serialize()); }
  //! Reads a dataset.  @throws IoError if unreadable, FormatError if damaged.
  static TransitionDataset load(const std::filesystem::path& path) {
    return deserialize(readFile(path), path.string());
  }

  friend bool operator==(const TransitionDataset& a, const TransitionDataset& b) {
    if (a.env_ != b.env_ || a.obsDim_ != b.obsDim_ || a.actDim_ != b.actDim_ ||
        a.tasks_.size() != b.tasks_.size())
      return false;
    for (std::size_t i = 0; i < a.tasks_.size(); ++i) {
      const TaskData &x = a.tasks_[i], &y = b.tasks_[i];
      if (!(x.task == y.task) || x.size() != y.size() || x.observations != y.observations ||
          x.actions != y.actions || x.rewards != y.rewards ||
          x.nextObservations != y.nextObservations || x.terminated != y.terminated ||
          x.truncated != y.truncated)
        return false;
    }
    return true;
  }

 private:
  static void putRowMajor(BinaryWriter& w, const Eigen::MatrixXd& m) {
    const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> rm = m;
    w.putArray(rm.data(), static_cast<std::size_t>(rm.size()));
  }
  static void getRowMajor(BinaryReader& r, Eigen::MatrixXd& m) {
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> rm(m.rows(), m.cols());
    r.getArray(rm.data(), static_cast<std::size_t>(rm.size()));
    m = rm;
  }

  std::string env_;
  Eigen::Index obsDim_ = 0;
  Eigen::Index actDim_ = 0;
  std::vector<TaskData> tasks_;
};

}  // namespace metapref

#endif
