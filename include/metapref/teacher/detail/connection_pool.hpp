/**
 * @file teacher/detail/connection_pool.hpp
 * @brief The browser teacher's connection threads (a cpp-httplib TaskQueue): one thread per
 *        connection up to a limit, and a deadline on every request's arrival.  Linux.  MIT License.
 *
 * cpp-httplib serves each accepted connection with one task of its TaskQueue.  Its default pool
 * has a few threads, so a few idle or slow connections (slow loris: a header byte every few
 * seconds) or long polls hold up every other request, and its read timeout bounds only the wait
 * for each byte, never a whole request.  This queue
 *  - runs each connection on its own thread (up to `limit` at once; more wait in order), so idle
 *    connections and long polls never delay the page;
 *  - gives every request a deadline: from the accept (or the end of the previous response on a
 *    kept-alive connection) its header and body must have arrived within `requestTimeout`, else
 *    the socket is shut down (::shutdown, the owning thread then closes it).  Time inside a
 *    handler (a long poll) does not count: the route calls Handling while it runs.
 * The accepted socket of each task is found at enqueue time (the accept thread enqueues right
 * after accept()): the one connected socket on the server's port that no task holds yet,
 * identified by descriptor and peer address, so that a reused descriptor is never mistaken.
 */
#ifndef METAPREF_TEACHER_DETAIL_CONNECTION_POOL_HPP
#define METAPREF_TEACHER_DETAIL_CONNECTION_POOL_HPP

#include <arpa/inet.h>
#include <dirent.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>

namespace metapref::detail {

//! "address:port" of a socket address (IPv4 or IPv6), "" for other families.
inline std::string socketAddressText(const sockaddr_storage& a) {
  char buf[INET6_ADDRSTRLEN] = {};
  std::string out;  // built by appends: GCC 12 warns (-Wrestrict) on "literal" + std::string
  if (a.ss_family == AF_INET) {
    const auto& v4 = reinterpret_cast<const sockaddr_in&>(a);
    inet_ntop(AF_INET, &v4.sin_addr, buf, sizeof buf);
    out += buf;
    out += ':';
    out += std::to_string(ntohs(v4.sin_port));
  } else if (a.ss_family == AF_INET6) {
    const auto& v6 = reinterpret_cast<const sockaddr_in6&>(a);
    inet_ntop(AF_INET6, &v6.sin6_addr, buf, sizeof buf);
    out += '[';
    out += buf;
    out += "]:";
    out += std::to_string(ntohs(v6.sin6_port));
  }
  return out;
}

//! The port a socket is bound to (-1 for a descriptor that is not an IP socket).
inline int localPortOf(int fd) {
  sockaddr_storage a{};
  socklen_t n = sizeof a;
  if (getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) != 0) return -1;
  if (a.ss_family == AF_INET) return ntohs(reinterpret_cast<const sockaddr_in&>(a).sin_port);
  if (a.ss_family == AF_INET6) return ntohs(reinterpret_cast<const sockaddr_in6&>(a).sin6_port);
  return -1;
}

//! The peer of a connected socket as text ("" when it is not connected).
inline std::string peerOf(int fd) {
  sockaddr_storage a{};
  socklen_t n = sizeof a;
  if (getpeername(fd, reinterpret_cast<sockaddr*>(&a), &n) != 0) return "";
  return socketAddressText(a);
}

class ConnectionPool final : public httplib::TaskQueue {
 public:
  using Clock = std::chrono::steady_clock;

 private:
  struct Conn;

 public:
  //! Marks the calling connection thread as inside a handler for its lifetime.
  class Handling {
   public:
    Handling() : conn_(current()) { set(true); }
    ~Handling() { set(false); }
    Handling(const Handling&) = delete;
    Handling& operator=(const Handling&) = delete;

   private:
    void set(bool inside) {
      if (!conn_ || !conn_->pool) return;
      std::lock_guard lock(conn_->pool->m_);
      conn_->inHandler = inside;
      if (!inside) conn_->deadline = Clock::now() + conn_->pool->requestTimeout_;
    }
    Conn* conn_;
  };

  ConnectionPool(std::size_t limit, int port, std::chrono::milliseconds requestTimeout)
      : limit_(limit), port_(port), requestTimeout_(requestTimeout), watchdog_([this] { watch(); }) {}
  ~ConnectionPool() override { shutdown(); }
  ConnectionPool(const ConnectionPool&) = delete;
  ConnectionPool& operator=(const ConnectionPool&) = delete;

  void enqueue(std::function<void()> fn) override {
    std::shared_ptr<Conn> conn = findNewConnection();
    {
      std::lock_guard lock(m_);
      if (conn) conns_.push_back(conn);
      jobs_.push_back([this, conn, fn = std::move(fn)] {
        current() = conn.get();
        fn();
        current() = nullptr;
        if (conn) {
          std::lock_guard l(m_);
          conns_.remove(conn);
        }
      });
      if (jobs_.size() > idle_ && threads_.size() < limit_) threads_.emplace_back([this] { work(); });
    }
    cv_.notify_one();
  }

  //! Stops the watchdog, cuts every connection that is not inside a handler, joins the threads.
  void shutdown() override {
    {
      std::lock_guard lock(m_);
      if (done_) return;
      done_ = true;
      for (auto& c : conns_)
        if (!c->inHandler) cut(*c);
    }
    cv_.notify_all();
    watchCv_.notify_all();
    if (watchdog_.joinable()) watchdog_.join();
    for (auto& t : threads_) t.join();
  }

 private:
  struct Conn {
    ConnectionPool* pool = nullptr;
    int fd = -1;
    std::string peer;
    Clock::time_point deadline;
    bool inHandler = false;
    bool wasCut = false;
  };

  static Conn*& current() {
    thread_local Conn* c = nullptr;
    return c;
  }

  // Shuts the socket down if it is still this connection's (same descriptor, same peer).
  static void cut(Conn& c) {
    if (c.wasCut) return;
    c.wasCut = true;
    if (peerOf(c.fd) == c.peer) ::shutdown(c.fd, SHUT_RDWR);
  }

  std::shared_ptr<Conn> findNewConnection() {
    DIR* dir = opendir("/proc/self/fd");
    if (!dir) return nullptr;
    std::vector<std::pair<int, std::string>> found;
    while (const dirent* e = readdir(dir)) {
      char* end = nullptr;
      const long fd = std::strtol(e->d_name, &end, 10);
      if (end == e->d_name || *end != '\0' || fd == dirfd(dir)) continue;
      if (localPortOf(static_cast<int>(fd)) != port_) continue;
      std::string peer = peerOf(static_cast<int>(fd));
      if (!peer.empty()) found.emplace_back(static_cast<int>(fd), std::move(peer));
    }
    closedir(dir);
    std::lock_guard lock(m_);
    for (auto& [fd, peer] : found) {
      bool known = false;
      for (const auto& c : conns_) known = known || (c->fd == fd && c->peer == peer);
      if (known) continue;
      auto c = std::make_shared<Conn>();
      c->pool = this;
      c->fd = fd;
      c->peer = std::move(peer);
      c->deadline = Clock::now() + requestTimeout_;
      return c;
    }
    return nullptr;
  }

  void work() {
    std::unique_lock lock(m_);
    for (;;) {
      ++idle_;
      cv_.wait(lock, [&] { return done_ || !jobs_.empty(); });
      --idle_;
      if (jobs_.empty()) return;
      std::function<void()> job = std::move(jobs_.front());
      jobs_.pop_front();
      lock.unlock();
      job();
      lock.lock();
    }
  }

  void watch() {
    std::unique_lock lock(m_);
    while (!done_) {
      watchCv_.wait_for(lock, std::chrono::milliseconds(100));
      const auto now = Clock::now();
      for (auto& c : conns_)
        if (!c->inHandler && now >= c->deadline) cut(*c);
    }
  }

  std::mutex m_;
  std::condition_variable cv_, watchCv_;
  std::deque<std::function<void()>> jobs_;
  std::list<std::shared_ptr<Conn>> conns_;
  std::vector<std::thread> threads_;
  std::size_t idle_ = 0;
  bool done_ = false;
  const std::size_t limit_;
  const int port_;
  const std::chrono::milliseconds requestTimeout_;
  std::thread watchdog_;  // last: starts once the members above exist
};

}  // namespace metapref::detail

#endif
