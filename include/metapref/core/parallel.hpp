/**
 * @file core/parallel.hpp
 * @brief Deterministic fork-join over a fixed list of work items.  MIT License.
 *
 * Work is cut into items whose number does not depend on the thread count (ensemble members,
 * tasks of a meta-batch, row chunks); each item writes its own output and the caller reduces the
 * outputs in item order.  The result is therefore bit-identical for any number of threads.
 *
 * The threads come from one process-wide pool of workers that are started on first use and
 * then wait for work (spinning for a few microseconds, then sleeping), so a fork costs a wake-up
 * instead of a thread creation: the reward model forks twice per inner step and SAC five times
 * per update.  A parallelFor issued while the pool is busy (from inside an item, or from another
 * thread of the program) runs on threads of its own, as the pool would, so nesting and
 * concurrent callers are safe.  Which threads run an item never changes what the item computes.
 */
#ifndef METAPREF_CORE_PARALLEL_HPP
#define METAPREF_CORE_PARALLEL_HPP

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#if defined(__unix__) || defined(__APPLE__)
#include <unistd.h>
#endif

namespace metapref {
namespace detail {

//! A CPU hint inside spin loops.
inline void spinPause() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

/**
 * Persistent fork-join workers.  run(n, fn, ctx) calls fn(ctx, t) for t = 1..n-1 on workers
 * 1..n-1 while the caller runs t = 0 itself, and returns when all have finished.  One fork at a
 * time: tryAcquire() fails while another fork is in flight.
 */
class WorkerPool {
 public:
  using Job = void (*)(void*, int);

  static WorkerPool& shared() {
    static WorkerPool pool;
    return pool;
  }

  WorkerPool() = default;
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  ~WorkerPool() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
      generation_.fetch_add(1, std::memory_order_release);
    }
    wake_.notify_all();
    for (auto& w : workers_) w.join();
  }

  //! True when this thread may fork on the pool (nobody else is; not inside a worker; same process).
  bool tryAcquire() {
    if (insideWorker()) return false;
    bool expected = false;
    if (!busy_.compare_exchange_strong(expected, true, std::memory_order_acquire)) return false;
#if defined(__unix__) || defined(__APPLE__)
    // A forked child process inherits the pool's state but none of its threads.
    if (!workers_.empty() && ownerPid_ != ::getpid()) {
      release();
      return false;
    }
#endif
    return true;
  }
  void release() { busy_.store(false, std::memory_order_release); }

  //! After tryAcquire(): runs the fork (see the class comment); fn must not throw.
  void run(int n, Job fn, void* ctx) {
    ensureWorkers(n - 1);
    pending_.store(n - 1, std::memory_order_relaxed);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      job_ = fn;
      ctx_ = ctx;
      active_ = n;
      generation_.fetch_add(1, std::memory_order_release);
    }
    wake_.notify_all();
    fn(ctx, 0);
    for (int spin = 0; spin < kSpins && pending_.load(std::memory_order_acquire) != 0; ++spin) spinPause();
    if (pending_.load(std::memory_order_acquire) != 0) {
      std::unique_lock<std::mutex> lock(mutex_);
      done_.wait(lock, [&] { return pending_.load(std::memory_order_acquire) == 0; });
    }
  }

 private:
  static constexpr int kSpins = 4000;  // a few tens of microseconds before sleeping

  static bool& insideWorker() {
    thread_local bool inside = false;
    return inside;
  }

  void ensureWorkers(int count) {
    if (static_cast<int>(workers_.size()) >= count) return;
#if defined(__unix__) || defined(__APPLE__)
    ownerPid_ = ::getpid();
#endif
    std::uint64_t now;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      now = generation_.load(std::memory_order_relaxed);
    }
    while (static_cast<int>(workers_.size()) < count) {
      const int index = static_cast<int>(workers_.size()) + 1;
      workers_.emplace_back([this, index, now] { loop(index, now); });
    }
  }

  void loop(int index, std::uint64_t seen) {
    insideWorker() = true;
    for (;;) {
      for (int spin = 0; spin < kSpins && generation_.load(std::memory_order_acquire) == seen; ++spin) spinPause();
      Job job;
      void* ctx;
      int active;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [&] { return generation_.load(std::memory_order_acquire) != seen; });
        seen = generation_.load(std::memory_order_acquire);
        if (stop_) return;
        job = job_;
        ctx = ctx_;
        active = active_;
      }
      if (index < active) {
        job(ctx, index);
        if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
          { std::lock_guard<std::mutex> lock(mutex_); }
          done_.notify_one();
        }
      }
    }
  }

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  std::atomic<std::uint64_t> generation_{0};
  std::atomic<int> pending_{0};
  std::atomic<bool> busy_{false};
  Job job_ = nullptr;
  void* ctx_ = nullptr;
  int active_ = 0;
  bool stop_ = false;
#if defined(__unix__) || defined(__APPLE__)
  pid_t ownerPid_ = 0;
#endif
};

}  // namespace detail

/**
 * Runs fn(item) for item = 0..items-1 on up to `threads` threads (the calling thread included).
 * Items are handed out in a fixed static order: thread t runs items t, t+T, t+2T, ...
 * The first exception thrown by any item (in thread order) is rethrown on the calling thread.
 */
template <class Fn>
void parallelFor(int items, int threads, Fn&& fn) {
  threads = std::max(1, std::min(threads, items));
  if (threads == 1) {
    for (int i = 0; i < items; ++i) fn(i);
    return;
  }
  // One slot per thread for its first exception (on the stack for up to 8 threads).
  std::exception_ptr local[8];
  std::vector<std::exception_ptr> heap;
  if (threads > 8) heap.resize(static_cast<std::size_t>(threads));
  std::exception_ptr* errors = threads > 8 ? heap.data() : local;
  auto worker = [&](int t) {
    try {
      for (int i = t; i < items; i += threads) fn(i);
    } catch (...) {
      errors[t] = std::current_exception();
    }
  };
  auto& pool = detail::WorkerPool::shared();
  if (pool.tryAcquire()) {
    struct Release {
      detail::WorkerPool& p;
      ~Release() { p.release(); }
    } release{pool};
    pool.run(threads, [](void* ctx, int t) { (*static_cast<decltype(worker)*>(ctx))(t); }, &worker);
  } else {
    std::vector<std::thread> own;
    own.reserve(static_cast<std::size_t>(threads - 1));
    for (int t = 1; t < threads; ++t) own.emplace_back(worker, t);
    worker(0);
    for (auto& th : own) th.join();
  }
  for (int t = 0; t < threads; ++t)
    if (errors[t]) std::rethrow_exception(errors[t]);
}

}  // namespace metapref

#endif
