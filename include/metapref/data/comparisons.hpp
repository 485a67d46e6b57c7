/**
 * @file data/comparisons.hpp
 * @brief Artificial comparisons: random segment pairs of a task labelled by a simulated teacher,
 *        and their compact file.  MIT License.
 *
 * For each task, `perTask` pairs of segments are drawn independently and uniformly
 * (data/dataset.hpp: SegmentSampler; the two segments of a pair are drawn independently, so they
 * may come from the same episode) and labelled by a teacher on their true rewards.  The paper
 * uses 4000 per task and segments of 10 steps for the point mass and the reacher (25 elsewhere);
 * the authors' oracle compares 0.99-discounted returns (ScriptedTeacher's default), B-Pref's
 * undiscounted ones (discount 1).
 *
 * Comparison file (version 1), little-endian: magic "MPREFCMP" (8 bytes), u32 version,
 * u32 length + env name, u32 segment length, u32 CRC-32 of the dataset it indexes
 * (TransitionDataset::checksum()), u32 task count, then per task u64 count and count records of
 * (i64 first start, i64 second start, i8 label); finally the CRC-32 of all bytes before it.
 * materialize() rebuilds the Comparisons from the dataset, so the file stays small.
 */
#ifndef METAPREF_DATA_COMPARISONS_HPP
#define METAPREF_DATA_COMPARISONS_HPP

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/random.hpp"
#include "metapref/data/dataset.hpp"
#include "metapref/preference/comparison.hpp"
#include "metapref/teacher/concepts.hpp"

namespace metapref {

//! How many comparisons to make and from which segments.
struct ComparisonOptions {
  std::int64_t perTask = 4000;   //!< pairs per task (the paper's value for these tasks)
  Eigen::Index segmentLength = 10;  //!< steps per segment (10 here, 25 elsewhere)
  bool dropSkipped = false;      //!< leave pairs the teacher skipped out of the result

  void validate() const {
    constexpr std::string_view w = "metapref::ComparisonOptions::validate()";
    if (perTask < 0) detail::fail(w, "perTask", ">= 0", perTask);
    if (segmentLength < 1) detail::fail(w, "segmentLength", ">= 1", segmentLength);
  }
};

/**
 * `options.perTask` labelled comparisons of task `task`: segments drawn uniformly (never across
 * an episode end), true rewards attached, labelled by `teacher` in one session.
 */
template <Teacher T>
std::vector<Comparison> makeComparisons(const TransitionDataset& data, std::size_t task,
                                        const ComparisonOptions& options, T& teacher, Rng& rng) {
  options.validate();
  const SegmentSampler sampler = data.sampler(task, options.segmentLength);
  std::vector<Comparison> pairs(static_cast<std::size_t>(options.perTask));
  for (Comparison& c : pairs) {
    c.first = data.segment(task, sampler.sample(rng), options.segmentLength);
    c.second = data.segment(task, sampler.sample(rng), options.segmentLength);
  }
  const FeedbackSession s = labelSession(teacher, std::span<const Comparison>(pairs), rng);
  if (s.labels.size() > pairs.size())
    detail::fail("metapref::makeComparisons()", "labels returned by the teacher",
                 "at most " + detail::str(pairs.size()), s.labels.size());
  for (std::size_t i = 0; i < pairs.size(); ++i)
    pairs[i].label = i < s.labels.size() ? s.labels[i] : Label::Skipped;
  if (options.dropSkipped) std::erase_if(pairs, [](const Comparison& c) { return c.label == Label::Skipped; });
  return pairs;
}

//! makeComparisons for every task of the dataset, in order (one generator, tasks in sequence).
template <Teacher T>
std::vector<std::vector<Comparison>> makeAllComparisons(const TransitionDataset& data,
                                                        const ComparisonOptions& options,
                                                        T& teacher, Rng& rng) {
  std::vector<std::vector<Comparison>> out;
  out.reserve(data.taskCount());
  for (std::size_t k = 0; k < data.taskCount(); ++k)
    out.push_back(makeComparisons(data, k, options, teacher, rng));
  return out;
}

//! One stored comparison: the starts of its segments in its task's transitions, and the label.
struct ComparisonRecord {
  std::int64_t first = 0;
  std::int64_t second = 0;
  Label label = Label::Skipped;
  friend bool operator==(const ComparisonRecord&, const ComparisonRecord&) = default;
};

//! Comparisons of every task of a dataset, stored by segment starts.
struct ComparisonSet {
  static constexpr std::uint32_t kVersion = 1;
  static constexpr char kMagic[8] = {'M', 'P', 'R', 'E', 'F', 'C', 'M', 'P'};

  std::string env;                                 //!< environment name of the dataset
  Eigen::Index segmentLength = 0;                  //!< steps per segment
  std::uint32_t datasetChecksum = 0;               //!< TransitionDataset::checksum() it indexes
  std::vector<std::vector<ComparisonRecord>> tasks;  //!< per task, in dataset order

  /**
   * Builds the set from makeAllComparisons() output (every segment must carry its `start` and
   * have length `segmentLength`).
   */
  static ComparisonSet fromComparisons(const TransitionDataset& data,
                                       const std::vector<std::vector<Comparison>>& perTask,
                                       Eigen::Index segmentLength) {
    constexpr std::string_view w = "metapref::ComparisonSet::fromComparisons()";
    detail::checkSize(w, "number of tasks", static_cast<Eigen::Index>(data.taskCount()),
                      static_cast<Eigen::Index>(perTask.size()));
    ComparisonSet s;
    s.env = data.envName();
    s.segmentLength = segmentLength;
    s.datasetChecksum = data.checksum();
    for (const auto& list : perTask) {
      auto& recs = s.tasks.emplace_back();
      for (const Comparison& c : list) {
        if (c.first.start < 0 || c.second.start < 0)
          detail::fail(w, "segment start", ">= 0 (segments from the dataset)",
                       detail::str(c.first.start) + ", " + detail::str(c.second.start));
        detail::checkSize(w, "segment length", segmentLength, c.first.length());
        detail::checkSize(w, "segment length", segmentLength, c.second.length());
        recs.push_back({c.first.start, c.second.start, c.label});
      }
    }
    return s;
  }

  //! Throws InvalidArgument unless `data` is the dataset this set indexes (name and checksum).
  void checkMatches(const TransitionDataset& data) const {
    constexpr std::string_view w = "metapref::ComparisonSet::checkMatches()";
    if (data.envName() != env) detail::fail(w, "dataset environment", env, data.envName());
    detail::checkSize(w, "number of tasks", static_cast<Eigen::Index>(tasks.size()),
                      static_cast<Eigen::Index>(data.taskCount()));
    if (data.checksum() != datasetChecksum)
      detail::fail(w, "dataset checksum (another dataset?)", datasetChecksum, data.checksum());
  }

  /**
   * The comparisons of task k, with segments (and true rewards) read from `data`.  Checks only
   * that each segment exists and stays in one episode; call checkMatches() once to be sure the
   * dataset is the right one (materializeAll() does).
   */
  std::vector<Comparison> materialize(const TransitionDataset& data, std::size_t k) const {
    if (k >= tasks.size())
      detail::fail("metapref::ComparisonSet::materialize()", "task index",
                   "< " + detail::str(tasks.size()), k);
    std::vector<Comparison> out;
    out.reserve(tasks[k].size());
    for (const ComparisonRecord& r : tasks[k])
      out.push_back({data.segment(k, r.first, segmentLength),
                     data.segment(k, r.second, segmentLength), r.label});
    return out;
  }
  //! checkMatches(data), then every task's comparisons: what MAML pre-training consumes.
  std::vector<std::vector<Comparison>> materializeAll(const TransitionDataset& data) const {
    checkMatches(data);
    std::vector<std::vector<Comparison>> out;
    for (std::size_t k = 0; k < tasks.size(); ++k) out.push_back(materialize(data, k));
    return out;
  }

  //! Total number of comparisons.
  std::size_t size() const {
    std::size_t n = 0;
    for (const auto& t : tasks) n += t.size();
    return n;
  }

  std::string serialize() const {
    BinaryWriter w;
    w.putArray(kMagic, 8);
    w.put<std::uint32_t>(kVersion);
    w.putString(env);
    w.put<std::uint32_t>(static_cast<std::uint32_t>(segmentLength));
    w.put<std::uint32_t>(datasetChecksum);
    w.put<std::uint32_t>(static_cast<std::uint32_t>(tasks.size()));
    for (const auto& t : tasks) {
      w.put<std::uint64_t>(t.size());
      for (const ComparisonRecord& r : t) {
        w.put<std::int64_t>(r.first);
        w.put<std::int64_t>(r.second);
        w.put<std::int8_t>(static_cast<std::int8_t>(r.label));
      }
    }
    w.putChecksum();
    return w.bytes();
  }

  static ComparisonSet deserialize(std::string_view bytes, const std::string& name) {
    BinaryReader r(bytes, name);
    r.verifyTrailingChecksum();
    char magic[8];
    r.getArray(magic, 8);
    if (std::memcmp(magic, kMagic, 8) != 0)
      detail::fail<FormatError>(r.where(), "magic", "\"MPREFCMP\" (metapref comparisons)",
                                "other bytes");
    const auto version = r.get<std::uint32_t>();
    if (version != kVersion) detail::fail<FormatError>(r.where(), "format version", kVersion, version);
    ComparisonSet s;
    s.env = r.getString(4096);
    s.segmentLength = r.get<std::uint32_t>();
    if (s.segmentLength < 1) detail::fail<FormatError>(r.where(), "segment length", ">= 1", 0);
    s.datasetChecksum = r.get<std::uint32_t>();
    const auto n = r.get<std::uint32_t>();
    for (std::uint32_t k = 0; k < n; ++k) {
      const auto count = r.get<std::uint64_t>();
      if (count > r.remaining() / 17)
        detail::fail<FormatError>(r.where(), "comparison count of task " + detail::str(k),
                                  "<= " + detail::str(r.remaining() / 17), count);
      auto& recs = s.tasks.emplace_back();
      recs.reserve(static_cast<std::size_t>(count));
      for (std::uint64_t i = 0; i < count; ++i) {
        ComparisonRecord rec;
        rec.first = r.get<std::int64_t>();
        rec.second = r.get<std::int64_t>();
        rec.label = static_cast<Label>(r.get<std::int8_t>());
        if (!isValidLabel(rec.label) || rec.first < 0 || rec.second < 0)
          detail::fail<FormatError>(r.where(), "record " + detail::str(i) + " of task " + detail::str(k),
                                    "starts >= 0 and a label in 0..3",
                                    detail::str(rec.first) + ", " + detail::str(rec.second) + ", " +
                                        detail::str(int(static_cast<std::int8_t>(rec.label))));
        recs.push_back(rec);
      }
    }
    r.expectEnd();
    return s;
  }

  void save(const std::filesystem::path& path) const { writeFileAtomically(path, serialize()); }
  static ComparisonSet load(const std::filesystem::path& path) {
    return deserialize(readFile(path), path.string());
  }
  friend bool operator==(const ComparisonSet&, const ComparisonSet&) = default;
};

}  // namespace metapref

#endif
