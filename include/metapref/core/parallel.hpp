/**
 * @file core/parallel.hpp
 * @brief Deterministic fork-join over a fixed list of work items.  MIT License.
 *
 * Work is cut into items whose number does not depend on the thread count (ensemble members,
 * tasks of a meta-batch, row chunks); each item writes its own output and the caller reduces the
 * outputs in item order.  The result is therefore bit-identical for any number of threads.
 */
#ifndef METAPREF_CORE_PARALLEL_HPP
#define METAPREF_CORE_PARALLEL_HPP

#include <algorithm>
#include <atomic>
#include <exception>
#include <thread>
#include <vector>

namespace metapref {

/**
 * Runs fn(item) for item = 0..items-1 on up to `threads` threads (the calling thread included).
 * Items are handed out in a fixed static order: thread t runs items t, t+T, t+2T, ...
 * The first exception thrown by any item is rethrown on the calling thread.
 */
template <class Fn>
void parallelFor(int items, int threads, Fn&& fn) {
  threads = std::max(1, std::min(threads, items));
  if (threads == 1) {
    for (int i = 0; i < items; ++i) fn(i);
    return;
  }
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(threads));
  auto worker = [&](int t) {
    try {
      for (int i = t; i < items; i += threads) fn(i);
    } catch (...) {
      errors[static_cast<std::size_t>(t)] = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(threads - 1));
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker, t);
  worker(0);
  for (auto& th : pool) th.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace metapref

#endif
