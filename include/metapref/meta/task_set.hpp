/**
 * @file meta/task_set.hpp
 * @brief Multi-task preference data: a TaskSet holds one comparison dataset per task, and a
 *        MetaBatchSampler draws meta-batches of (support, query) pairs from it.  MIT License.
 *
 * A meta-batch is T tasks (drawn at random without replacement with the caller's generator, or
 * round-robin in task order, the authors' way); from each task's labelled comparisons a support
 * set of n_s and a disjoint query set of n_q comparisons are drawn without replacement.  The
 * batches are refilled in place (PreferenceBatch::assign), so sampling reuses their storage.
 */
#ifndef METAPREF_META_TASK_SET_HPP
#define METAPREF_META_TASK_SET_HPP

#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/meta/types.hpp"
#include "metapref/preference/batch.hpp"
#include "metapref/preference/comparison.hpp"

namespace metapref {

/**
 * One comparison dataset per task, all with the same segment length and input width.
 * Skipped comparisons may be stored; they are never drawn.
 */
class TaskSet {
 public:
  TaskSet() = default;

  /**
   * Adds a task.  @param name an id for reports; @param comparisons its labelled comparisons.
   * @throws DimensionError if a comparison's segment length or width differs from the set's,
   *         InvalidArgument if the task has no labelled comparison.
   */
  void add(std::string name, std::vector<Comparison> comparisons) {
    constexpr std::string_view where = "metapref::TaskSet::add()";
    std::vector<std::size_t> labelled;
    for (std::size_t i = 0; i < comparisons.size(); ++i) {
      const Comparison& c = comparisons[i];
      const std::string which = "comparison " + std::to_string(i) + " of task `" + name + "`";
      c.first.validate(where);
      c.second.validate(where);
      if (segmentLength_ == 0) {
        segmentLength_ = c.first.length();
        inputDim_ = c.first.inputDim();
      }
      detail::checkSize(where, "segment length of " + which, segmentLength_, c.first.length());
      detail::checkSize(where, "segment length of " + which + " (second)", segmentLength_, c.second.length());
      detail::checkSize(where, "input width of " + which, inputDim_, c.first.inputDim());
      detail::checkSize(where, "input width of " + which + " (second)", inputDim_, c.second.inputDim());
      if (!isValidLabel(c.label)) detail::fail(where, "label of " + which, "0, 1, 2 or 3", static_cast<int>(c.label));
      if (c.label != Label::Skipped) labelled.push_back(i);
    }
    if (labelled.empty()) detail::fail(where, "labelled comparisons of task `" + name + "`", "> 0", 0);
    names_.push_back(std::move(name));
    tasks_.push_back(std::move(comparisons));
    labelled_.push_back(std::move(labelled));
  }

  std::size_t size() const { return tasks_.size(); }  //!< number of tasks
  bool empty() const { return tasks_.empty(); }       //!< whether no task was added
  //! The comparisons of task t.
  const std::vector<Comparison>& comparisons(std::size_t t) const { return tasks_.at(t); }
  //! Indices of task t's labelled (not skipped) comparisons.
  const std::vector<std::size_t>& labelled(std::size_t t) const { return labelled_.at(t); }
  //! The name of task t.
  const std::string& name(std::size_t t) const { return names_.at(t); }
  //! Segment length k of every comparison (0 while empty).
  Eigen::Index segmentLength() const { return segmentLength_; }
  //! Input width obs_dim + act_dim (0 while empty).
  Eigen::Index inputDim() const { return inputDim_; }

 private:
  std::vector<std::string> names_;
  std::vector<std::vector<Comparison>> tasks_;
  std::vector<std::vector<std::size_t>> labelled_;
  Eigen::Index segmentLength_ = 0, inputDim_ = 0;
};

/**
 * Draws meta-batches from a TaskSet into reusable TaskBatch objects.
 * @tparam S the batches' scalar type (the reward model's).
 */
template <class S>
class MetaBatchSampler {
 public:
  struct Options {
    int tasksPerBatch = 4;   //!< T
    int support = 32;        //!< comparisons per support set
    int query = 32;          //!< comparisons per query set
    bool roundRobin = false; //!< visit tasks in order instead of at random
    void validate() const {
      constexpr std::string_view where = "metapref::MetaBatchSampler::Options::validate()";
      if (tasksPerBatch < 1) detail::fail(where, "tasksPerBatch", ">= 1", tasksPerBatch);
      if (support < 1) detail::fail(where, "support", ">= 1", support);
      if (query < 1) detail::fail(where, "query", ">= 1", query);
    }
  };

  /**
   * @param tasks the task set (kept by reference: it must outlive the sampler).
   * @throws InvalidArgument if a task has fewer than support + query labelled comparisons, or
   *         (random order) the set has fewer than T tasks.
   */
  MetaBatchSampler(const TaskSet& tasks, Options o) : tasks_(&tasks), options_(o) {
    constexpr std::string_view where = "metapref::MetaBatchSampler::MetaBatchSampler()";
    options_.validate();
    if (tasks.empty()) detail::fail(where, "tasks in the task set", "> 0", 0);
    if (!options_.roundRobin && static_cast<std::size_t>(options_.tasksPerBatch) > tasks.size())
      detail::fail(where, "tasks in the task set (random draws are without replacement)",
                   ">= tasksPerBatch = " + std::to_string(options_.tasksPerBatch), tasks.size());
    const auto need = static_cast<std::size_t>(options_.support + options_.query);
    for (std::size_t t = 0; t < tasks.size(); ++t)
      if (tasks.labelled(t).size() < need)
        detail::fail(where, "labelled comparisons of task `" + tasks.name(t) + "` (support + query)",
                     ">= " + std::to_string(need), tasks.labelled(t).size());
    order_.resize(tasks.size());
  }

  const Options& options() const { return options_; }  //!< the options
  const TaskSet& tasks() const { return *tasks_; }    //!< the task set
  //! The next task of a round-robin sampler (its only state besides the caller's stream).
  std::size_t position() const { return next_; }
  //! Continues a round-robin sampler at task `next` (< the number of tasks), for a resume.
  void setPosition(std::size_t next) {
    if (next >= tasks_->size())
      detail::fail("metapref::MetaBatchSampler::setPosition()", "next", "< " + std::to_string(tasks_->size()), next);
    next_ = next;
  }

  //! Fills `out` (resized to T) with a fresh meta-batch, reusing its batches' storage.
  void sample(Rng& rng, std::vector<TaskBatch<S>>& out) {
    const auto T = static_cast<std::size_t>(options_.tasksPerBatch);
    if (out.size() != T) out.resize(T);
    const std::size_t n = tasks_->size();
    if (options_.roundRobin) {
      for (std::size_t i = 0; i < T; ++i) {
        out[i].task = next_;
        next_ = (next_ + 1) % n;
      }
    } else {
      for (std::size_t i = 0; i < n; ++i) order_[i] = i;
      for (std::size_t i = 0; i < T; ++i) {  // partial Fisher-Yates: T distinct tasks
        const std::size_t j = i + static_cast<std::size_t>(uniformIndex(rng, n - i));
        std::swap(order_[i], order_[j]);
        out[i].task = order_[i];
      }
    }
    for (std::size_t i = 0; i < T; ++i) fill(out[i], rng);
  }

 private:
  void fill(TaskBatch<S>& b, Rng& rng) {
    const auto& pool = tasks_->labelled(b.task);
    const auto ns = static_cast<std::size_t>(options_.support), nq = static_cast<std::size_t>(options_.query);
    pick_.assign(pool.begin(), pool.end());
    for (std::size_t i = 0; i < ns + nq; ++i) {
      const std::size_t j = i + static_cast<std::size_t>(uniformIndex(rng, pick_.size() - i));
      std::swap(pick_[i], pick_[j]);
    }
    const auto& cs = tasks_->comparisons(b.task);
    b.support.assign(cs, std::span<const std::size_t>(pick_.data(), ns));
    b.query.assign(cs, std::span<const std::size_t>(pick_.data() + ns, nq));
  }

  const TaskSet* tasks_;
  Options options_;
  std::vector<std::size_t> order_, pick_;
  std::size_t next_ = 0;
};

}  // namespace metapref

#endif
