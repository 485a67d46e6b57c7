/**
 * @file teacher/web.hpp
 * @brief A person in a browser as a SessionTeacher: a small HTTP server with one labelling
 *        page and a JSON API.  Optional: needs cpp-httplib and nlohmann-json (CMake target
 *        metapref::human).  MIT License.
 *
 * The trainer calls labelSession() and blocks there while the person answers on the page; the
 * page long-polls the state and posts answers.  Every answer is appended to a HumanLabelLog
 * (teacher/human_log.hpp, fsync'ed) before it is acknowledged, and a restarted run does not ask
 * again what the log holds.  Segments are drawn from scenes rebuilt from their observations
 * (teacher/render.hpp); the task's target is drawn only when Options::target holds it (the
 * paper's interface showed the person the goal; the agent never sees it).  No reward or label
 * of a simulated teacher is ever put in a response.
 *
 * Nobody else in (a local server any web page the person visits could otherwise reach):
 *  - every run has an access token: Options::token, else a random one from the operating system
 *    (randomToken(), not a seeded generator: it is a secret), in the URL url() prints, as
 *    notebook servers do; only Options::requireToken = false serves without one, and only on a
 *    loopback address;
 *  - the Host header must name this server (an IP address, localhost or Options::host, and its
 *    port): a DNS-rebinding page's own host name is refused (403);
 *  - a request with an Origin header must come from the page itself (Origin = http://<Host>), so
 *    a page on another origin is refused even where the browser sends it without CORS (403);
 *  - POSTs must be `Content-Type: application/json` (415): a cross-origin page cannot send that
 *    without a CORS preflight, which the server never grants;
 *  - the port must be free: a port in use (another run) is refused with IoError, never shared;
 *  - each connection has its own thread (up to Options::maxConnections) and each request must
 *    arrive (header and body) within Options::requestTimeoutMs (teacher/detail/connection_pool.hpp),
 *    so slow or idle connections and long polls never hold up the page.
 *
 * API (every /api/ call needs the header `X-Metapref-Token: <token>` or `?token=<token>`; 401
 * otherwise):
 *  - `GET /` the page (it takes the token from its own `?token=`);
 *  - `GET /api/state?since=V&wait=MS` the state as JSON; waits (up to MS, at most
 *    Options::maxWaitMs) until its `version` differs from V:
 *    `{version, phase: "waiting"|"labelling"|"training"|"done", session, sessionSize,
 *      sessionAnswered, totalAnswered, budget, stopped, curve: [[env_steps, eval_return]...],
 *      comparison: null | {id, index, left: Drawing, right: Drawing}}` with
 *    `Drawing = {drawable, lower: [x, y], upper: [x, y], walls: [[x1, y1, x2, y2, w]...],
 *      goal: null | [x, y, r], frames: [{bodies: [[x, y, r]...], links: [[x1, y1, x2, y2, w]...]}...]}`;
 *  - `POST /api/answer` with `{"id": "<comparison id>", "label": "left"|"right"|"equal"|"skip"}`:
 *    200 `{ok, id, label}`; 400 malformed body or label, 404 unknown id, 409 already answered
 *    (a duplicate submission) or not the comparison on screen; nothing changes on an error;
 *  - `POST /api/stop` (body `{}`) ends feedback for the run (FeedbackSession::stop), 409 if
 *    already stopped.
 * All tabs see the same server state.  Errors are `{"error": "<message>"}`.
 */
#ifndef METAPREF_TEACHER_WEB_HPP
#define METAPREF_TEACHER_WEB_HPP

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <span>
#include <sstream>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/core/checked_lines.hpp"
#include "metapref/core/random.hpp"
#include "metapref/teacher/concepts.hpp"
#include "metapref/teacher/human_log.hpp"
#include "metapref/teacher/render.hpp"
#include "metapref/teacher/web_page.hpp"

#include <arpa/inet.h>
#include <sys/random.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

// After Eigen (through the headers above): httplib.h includes <resolv.h>, whose macro `_res`
// breaks Eigen's product kernels when Eigen comes second.
#include <httplib.h>

#include <nlohmann/json.hpp>

#include "metapref/teacher/detail/connection_pool.hpp"

namespace metapref {

/**
 * A random access token: 32 hexadecimal digits (128 bits) from the operating system's random
 * source (getrandom(2)); deliberately not a seeded generator, since it is a secret.  Throws
 * IoError when the source fails.
 */
inline std::string randomToken() {
  unsigned char bytes[16];
  std::size_t got = 0;
  while (got < sizeof bytes) {
    const ssize_t n = getrandom(bytes + got, sizeof bytes - got, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) detail::fail<IoError>("metapref::randomToken()", std::string("getrandom failed: ") + std::strerror(errno));
    got += static_cast<std::size_t>(n);
  }
  static constexpr char hex[] = "0123456789abcdef";
  std::string t;
  for (unsigned char b : bytes) {
    t += hex[b >> 4];
    t += hex[b & 15];
  }
  return t;
}

namespace detail {

//! Whether `host` is an IPv4 or IPv6 address literal (without brackets).
inline bool isIpLiteral(const std::string& host) {
  unsigned char buf[sizeof(in6_addr)];
  return inet_pton(AF_INET, host.c_str(), buf) == 1 || inet_pton(AF_INET6, host.c_str(), buf) == 1;
}

//! Whether `host` (an address literal or "localhost") is a loopback address.
inline bool isLoopbackHost(const std::string& host) {
  if (host == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  return inet_pton(AF_INET6, host.c_str(), &v6) == 1 && IN6_IS_ADDR_LOOPBACK(&v6);
}

/**
 * Whether `host`:`port` (an address literal or localhost, port > 0) cannot be bound because
 * another socket has it (EADDRINUSE): a quick check before any work, with the same
 * SO_REUSEADDR the server uses.  The server's own bind stays the real test (another program may
 * take the port in between).
 */
inline bool portInUse(const std::string& host, int port) {
  sockaddr_storage a{};
  socklen_t len = 0;
  const std::string h = host == "localhost" ? "127.0.0.1" : host;
  auto& v4 = reinterpret_cast<sockaddr_in&>(a);
  auto& v6 = reinterpret_cast<sockaddr_in6&>(a);
  if (inet_pton(AF_INET, h.c_str(), &v4.sin_addr) == 1) {
    v4.sin_family = AF_INET;
    v4.sin_port = htons(static_cast<std::uint16_t>(port));
    len = sizeof v4;
  } else if (inet_pton(AF_INET6, h.c_str(), &v6.sin6_addr) == 1) {
    v6.sin6_family = AF_INET6;
    v6.sin6_port = htons(static_cast<std::uint16_t>(port));
    len = sizeof v6;
  } else {
    return false;
  }
  const int fd = ::socket(a.ss_family, SOCK_STREAM, 0);
  if (fd < 0) return false;
  int yes = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  const bool inUse = ::bind(fd, reinterpret_cast<const sockaddr*>(&a), len) != 0 && errno == EADDRINUSE;
  ::close(fd);
  return inUse;
}

//! Lower-case copy (ASCII).
inline std::string lowerAscii(std::string s) {
  for (char& c : s)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return s;
}

}  // namespace detail

struct WebTeacherOptions {
  std::string host = "127.0.0.1";  //!< address to listen on: an IP address or localhost (loopback by default)
  int port = 8080;                 //!< port (0: any free port; see WebTeacher::port())
  std::string token;               //!< access token required on every API call ("": a random one)
  bool requireToken = true;        //!< false: no token at all (only on a loopback host)
  std::optional<SceneCircle> target;  //!< the task's target drawn for the person (std::nullopt: hidden)
  std::filesystem::path logPath;   //!< the JSON-lines answer log ("" keeps it in memory)
  std::filesystem::path metricsCsv; //!< a run's metrics.csv to plot ("": the addMetric() points)
  std::int64_t budget = 0;         //!< the run's whole feedback budget, for the progress line (0: unknown)
  int maxWaitMs = 10000;           //!< the longest a long poll waits
  int requestTimeoutMs = 10000;    //!< the longest a request's header and body may take to arrive
  int maxConnections = 256;        //!< connections served at once (more wait)
  bool serve = true;               //!< start the HTTP server (false: handlers only, for tests)

  void validate() const {
    constexpr std::string_view where = "metapref::WebTeacherOptions::validate()";
    detail::checkRange(where, "port", port, 0, 65535);
    if (host != "localhost" && !detail::isIpLiteral(host))
      detail::fail(where, "host", "an IP address (127.0.0.1, ::1, 0.0.0.0 ...) or localhost", "`" + host + "`");
    if (budget < 0) detail::fail(where, "budget", ">= 0", budget);
    detail::checkRange(where, "maxWaitMs", maxWaitMs, 0, 60000);
    detail::checkRange(where, "requestTimeoutMs", requestTimeoutMs, 100, 600000);
    detail::checkRange(where, "maxConnections", maxConnections, 1, 4096);
    for (char c : token)
      if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.' || c == '~'))
        detail::fail(where, "token", "letters, digits and - _ . ~ (it goes into the URL)", "`" + token + "`");
    if (!requireToken && !token.empty())
      detail::fail(where, "token", "none when requireToken is false", "`" + token + "`");
    if (!requireToken && !detail::isLoopbackHost(host))
      detail::fail(where, "host",
                   "a loopback address (127.0.0.1, ::1, localhost) when no token is required: "
                   "any machine that reaches " + host + " could answer and stop the run",
                   "`" + host + "`" + (host == "0.0.0.0" || host == "::" ? " (every interface)" : ""));
    if (target) {
      if (!target->center.allFinite() || !std::isfinite(target->radius) || target->radius < 0)
        detail::fail(where, "target", "a finite centre and radius >= 0", target->center.transpose());
    }
  }
};

//! A request as the handlers see it (the server fills it from the HTTP request).
struct WebRequest {
  std::string method = "GET";
  std::string path = "/";
  std::map<std::string, std::string> params;  //!< query parameters
  std::string body;
  std::string token;                          //!< X-Metapref-Token header, else ?token=
  std::string host;                           //!< Host header ("": none; then refused when serving)
  std::string origin;                         //!< Origin header ("": none)
  std::string contentType;                    //!< Content-Type header
};

//! What a handler answers.
struct WebResponse {
  int status = 200;
  std::string contentType = "application/json";
  std::string body;
};

/**
 * The (x, eval_return) points of a metrics.csv (trainer/metrics.hpp) for the learning-curve plot:
 * x = env_steps.  Each row of a checked file (header ending in `crc32`) must hold its CRC-32
 * (core/checked_lines.hpp); a row that does not (a torn last line while the run appends, or a
 * damaged one) is left out of the plot, as is an unreadable row; a missing file gives none.  The
 * page only shows the curve: the run's own reading of the file refuses damage.
 */
inline std::vector<std::pair<double, double>> readLearningCurve(const std::filesystem::path& metricsCsv) {
  std::vector<std::pair<double, double>> out;
  std::ifstream in(metricsCsv);
  std::string line, payload;
  if (!std::getline(in, line)) return out;
  const bool checked = line.size() >= 6 && line.compare(line.size() - 6, 6, ",crc32") == 0;
  while (std::getline(in, line)) {
    if (checked) {
      if (!verifyCheckedLine(line, LineFormat(','), payload)) continue;
    } else {
      payload = line;
    }
    std::vector<std::string> cells;
    std::stringstream ss(payload);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (cells.size() < 11) continue;
    try {
      out.emplace_back(std::stod(cells[0]), std::stod(cells[7]));
    } catch (const std::exception&) {
    }
  }
  return out;
}

class WebTeacher {
 public:
  using Options = WebTeacherOptions;

  /**
   * Opens the log and, unless options.serve is false, starts serving (throws IoError when the
   * port cannot be bound, e.g. because another run serves it).  Without options.token (and
   * with requireToken) the teacher draws a random token: see token() and url().  Copies are
   * handles to the same teacher: the server stops when the last one goes.
   */
  WebTeacher(SceneFunction scenes, Options options) : impl_(std::make_shared<Impl>(std::move(scenes), std::move(options))) {}

  //! The port being served (the chosen one when Options::port was 0).
  int port() const { return impl_->port; }
  //! The page's address, with the token (IPv6 hosts in brackets).
  std::string url() const {
    const std::string& h = impl_->options.host;
    std::string u = "http://";  // appends: GCC 12 warns (-Wrestrict) on "literal" + std::string
    if (h.find(':') != std::string::npos) {
      u += '[';
      u += h;
      u += ']';
    } else {
      u += h;
    }
    u += ':';
    u += std::to_string(impl_->port);
    u += '/';
    if (!impl_->options.token.empty()) u += "?token=" + impl_->options.token;
    return u;
  }
  //! The access token in use ("" only with requireToken = false).
  const std::string& token() const { return impl_->options.token; }
  const HumanLabelLog& log() const { return impl_->log; }

  //! Shows the queries on the page and blocks until each is answered (or feedback stops).
  FeedbackSession labelSession(std::span<const Comparison> queries, Rng& /*rng*/) { return impl_->labelSession(queries); }

  //! Adds a point to the learning curve (used when Options::metricsCsv is empty).
  void addMetric(double envSteps, double evalReturn) {
    std::lock_guard lock(impl_->m);
    impl_->curve.emplace_back(envSteps, evalReturn);
    impl_->bump();
  }
  //! The run is over: the page shows "done" (no more sessions will come).
  void finish() {
    std::lock_guard lock(impl_->m);
    impl_->phase = "done";
    impl_->bump();
  }
  /**
   * Stops serving and wakes a labelSession() that is waiting: it throws IoError (the answers so
   * far are in the log, and a restarted run asks only the rest), so that a half-answered
   * session never reaches the trainer as skips.  Idempotent; the last handle's destructor
   * closes too.
   */
  void close() { impl_->close(); }
  //! The handlers, callable without a socket (the server calls exactly this).
  WebResponse handle(const WebRequest& request) { return impl_->handle(request); }

 private:
  struct Drawn {
    std::string id;
    nlohmann::json left, right;
    std::int64_t first = -1, second = -1;
  };

  struct Impl {
    Options options;
    SceneFunction scenes;
    HumanLabelLog log;
    std::mutex m;
    std::condition_variable cv;
    std::uint64_t version = 1;
    std::string phase = "waiting";
    std::int64_t session = -1;
    std::vector<Drawn> drawn;
    std::vector<std::optional<Label>> answers;
    std::set<std::string> answeredIds;
    std::vector<std::pair<double, double>> curve;
    bool stopped = false;
    bool shuttingDown = false;
    int port = 0;
    std::unique_ptr<httplib::Server> server;
    std::atomic<bool> listenEnded = false;  // listen_after_bind() returned
    std::thread thread;

    Impl(SceneFunction s, Options o) : options(std::move(o)), scenes(std::move(s)) {
      options.validate();
      if (options.requireToken && options.token.empty()) options.token = randomToken();
      port = options.port;
      log = HumanLabelLog(options.logPath);
      stopped = log.stopped();
      for (const auto& a : log.answers()) answeredIds.insert(idOf(a.session, a.query, a.first, a.second));
      if (!options.serve) return;
      server = std::make_unique<httplib::Server>();
      server->set_payload_max_length(64 * 1024);
      // Each read waits at most 2 s (and the whole request at most requestTimeoutMs, below); an
      // idle kept-alive connection is closed after 2 s.
      server->set_read_timeout(std::chrono::milliseconds(std::min(2000, options.requestTimeoutMs)));
      server->set_write_timeout(std::chrono::seconds(5));
      server->set_keep_alive_timeout(2);
      // SO_REUSEADDR only: cpp-httplib's default also sets SO_REUSEPORT, which lets a second run
      // listen on the same port and take every other request.
      socket_t listening = INVALID_SOCKET;  // the last socket offered to bind (the bound one on success)
      server->set_socket_options([&listening](socket_t sock) {
        int yes = 1;
        setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
        listening = sock;
      });
      auto route = [this](const httplib::Request& req, httplib::Response& res) {
        detail::ConnectionPool::Handling handling;  // a long poll is not a slow request
        WebRequest r;
        r.method = req.method;
        r.path = req.path;
        for (const auto& [k, v] : req.params) r.params[k] = v;
        r.body = req.body;
        r.token = req.has_header("X-Metapref-Token") ? req.get_header_value("X-Metapref-Token")
                  : req.has_param("token")          ? req.get_param_value("token")
                                                    : std::string();
        r.host = req.get_header_value("Host");
        r.origin = req.get_header_value("Origin");
        r.contentType = req.get_header_value("Content-Type");
        const WebResponse out = handle(r);
        res.status = out.status;
        res.set_header("Cache-Control", "no-store");
        res.set_header("X-Content-Type-Options", "nosniff");
        res.set_header("X-Frame-Options", "DENY");
        res.set_content(out.body, out.contentType.c_str());
      };
      server->Get(R"(/.*)", route);
      server->Post(R"(/.*)", route);
      server->Put(R"(/.*)", route);
      server->Delete(R"(/.*)", route);
      errno = 0;
      if (options.port == 0) {
        port = server->bind_to_any_port(options.host);
        if (port < 0) port = 0;
      } else {
        port = server->bind_to_port(options.host, options.port) ? options.port : 0;
      }
      if (port <= 0) {
        const int e = errno;
        std::string why = e == EADDRINUSE ? "the port is in use (another run serving it?); choose another --port, or 0 for any free one"
                          : e != 0       ? std::string(std::strerror(e))
                                         : "the address cannot be bound";
        detail::fail<IoError>("metapref::WebTeacher::WebTeacher()",
                              "cannot listen on " + options.host + ":" + std::to_string(options.port) + ": " + why);
      }
      // A longer accept queue than cpp-httplib's 5: a burst of connections (a browser opens up to
      // 6, plus idle ones) would otherwise have its handshakes dropped and retried 1-3 s later.
      // listen() again on a listening socket only sets its backlog (Linux).
      int accepting = 0;
      socklen_t len = sizeof accepting;
      if (listening != INVALID_SOCKET && detail::localPortOf(listening) == port &&
          getsockopt(listening, SOL_SOCKET, SO_ACCEPTCONN, &accepting, &len) == 0 && accepting)
        ::listen(listening, SOMAXCONN);
      // The server owns the queue; its shutdown() (after stop()) cuts the connections that are
      // still sending a request, so close() never waits for them.
      server->new_task_queue = [this]() -> httplib::TaskQueue* {
        return new detail::ConnectionPool(static_cast<std::size_t>(options.maxConnections), port,
                                          std::chrono::milliseconds(options.requestTimeoutMs));
      };
      thread = std::thread([this] {
        server->listen_after_bind();
        listenEnded = true;
      });
    }
    ~Impl() { close(); }
    void close() {
      {
        std::lock_guard lock(m);
        shuttingDown = true;
      }
      cv.notify_all();
      if (server && thread.joinable()) {
        // cpp-httplib's stop() does nothing before listen_after_bind() has begun (is_running()),
        // and the accept loop would then never end: wait for it to begin (or to have failed).
        while (!server->is_running() && !listenEnded) std::this_thread::sleep_for(std::chrono::milliseconds(1));
        server->stop();
        thread.join();
      }
    }
    Impl(const Impl&) = delete;
    Impl& operator=(const Impl&) = delete;

    static std::string idOf(std::int64_t s, std::int64_t q, std::int64_t f, std::int64_t g) {
      std::string id = "s";  // built by appends: GCC 12 warns (-Wrestrict) on "s" + std::string
      id += std::to_string(s);
      id += "-q";
      id += std::to_string(q);
      id += '-';
      id += std::to_string(f);
      id += '-';
      id += std::to_string(g);
      return id;
    }

    void bump() {
      ++version;
      cv.notify_all();
    }

    static nlohmann::json drawing(const std::vector<Scene>& scenes, const std::optional<SceneCircle>& target) {
      nlohmann::json d;
      d["drawable"] = !scenes.empty();
      d["frames"] = nlohmann::json::array();
      d["walls"] = nlohmann::json::array();
      d["goal"] = nullptr;
      if (target && !scenes.empty()) d["goal"] = {target->center.x(), target->center.y(), target->radius};
      if (scenes.empty()) {
        d["lower"] = {-1.0, -1.0};
        d["upper"] = {1.0, 1.0};
        return d;
      }
      d["lower"] = {scenes.front().lower.x(), scenes.front().lower.y()};
      d["upper"] = {scenes.front().upper.x(), scenes.front().upper.y()};
      for (const SceneSegment& w : scenes.front().walls)
        d["walls"].push_back({w.from.x(), w.from.y(), w.to.x(), w.to.y(), w.width});
      for (const Scene& s : scenes) {  // the scenes' goals are never read: only bodies and links go out
        nlohmann::json f;
        f["bodies"] = nlohmann::json::array();
        f["links"] = nlohmann::json::array();
        for (const SceneCircle& b : s.bodies) f["bodies"].push_back({b.center.x(), b.center.y(), b.radius});
        for (const SceneSegment& l : s.links) f["links"].push_back({l.from.x(), l.from.y(), l.to.x(), l.to.y(), l.width});
        d["frames"].push_back(std::move(f));
      }
      return d;
    }

    std::optional<std::size_t> current() const {
      if (phase != "labelling") return std::nullopt;
      for (std::size_t i = 0; i < answers.size(); ++i)
        if (!answers[i]) return i;
      return std::nullopt;
    }

    FeedbackSession labelSession(std::span<const Comparison> queries) {
      // Drawings first, outside the lock (the scenes come from the trainer's thread only).
      std::vector<Drawn> next(queries.size());
      for (std::size_t i = 0; i < queries.size(); ++i) {
        next[i].left = drawing(segmentScenes(queries[i].first, scenes), options.target);
        next[i].right = drawing(segmentScenes(queries[i].second, scenes), options.target);
        next[i].first = queries[i].first.start;
        next[i].second = queries[i].second.start;
      }
      std::unique_lock lock(m);
      FeedbackSession fb;
      fb.labels.assign(queries.size(), Label::Skipped);
      const HumanLabelLog::Resume r = log.resume(queries);
      session = r.session;
      for (std::size_t i = 0; i < next.size(); ++i)
        next[i].id = idOf(session, static_cast<std::int64_t>(i), next[i].first, next[i].second);
      drawn = std::move(next);
      answers = r.answers;
      if (!stopped) {
        phase = "labelling";
        bump();
        cv.wait(lock, [&] {
          return stopped || shuttingDown || std::all_of(answers.begin(), answers.end(), [](const auto& a) { return a.has_value(); });
        });
      }
      const bool complete = std::all_of(answers.begin(), answers.end(), [](const auto& a) { return a.has_value(); });
      if (shuttingDown && !stopped && !complete) {
        phase = "done";
        drawn.clear();
        answers.clear();
        detail::fail<IoError>("metapref::WebTeacher::labelSession()",
                              "the teacher was closed during a session; its answers so far are in the log");
      }
      for (std::size_t i = 0; i < answers.size(); ++i)
        if (answers[i]) fb.labels[i] = *answers[i];
      fb.stop = stopped;
      phase = stopped ? "done" : "training";
      drawn.clear();
      answers.clear();
      bump();
      return fb;
    }

    static WebResponse error(int status, const std::string& message) {
      return {status, "application/json", nlohmann::json{{"error", message}}.dump()};
    }

    nlohmann::json stateJson() {
      nlohmann::json s;
      s["version"] = version;
      s["phase"] = phase;
      s["session"] = session;
      s["sessionSize"] = answers.size();
      s["sessionAnswered"] = std::count_if(answers.begin(), answers.end(), [](const auto& a) { return a.has_value(); });
      s["totalAnswered"] = log.answeredCount();
      s["budget"] = options.budget;
      s["stopped"] = stopped;
      const auto points = options.metricsCsv.empty() ? curve : readLearningCurve(options.metricsCsv);
      s["curve"] = nlohmann::json::array();
      for (const auto& [x, y] : points) s["curve"].push_back({x, y});
      s["comparison"] = nullptr;
      if (const auto c = current()) {
        s["comparison"] = {{"id", drawn[*c].id}, {"index", *c}, {"left", drawn[*c].left}, {"right", drawn[*c].right}};
      }
      return s;
    }

    std::uintmax_t curveFileSize() const {
      std::error_code ec;
      if (options.metricsCsv.empty()) return 0;
      const auto n = std::filesystem::file_size(options.metricsCsv, ec);
      return ec ? 0 : n;
    }

    // Compares in time independent of where the strings differ.
    static bool tokensEqual(std::string_view a, std::string_view b) {
      if (a.size() != b.size()) return false;
      unsigned diff = 0;
      for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i]) ^ static_cast<unsigned char>(b[i]);
      return diff == 0;
    }

    // Whether a Host header names this server: an IP address, localhost or Options::host, with
    // this port (a DNS-rebinding page sends its own host name).
    bool hostAllowed(const std::string& h) const {
      std::string name, rest;
      if (!h.empty() && h.front() == '[') {
        const auto close = h.find(']');
        if (close == std::string::npos) return false;
        name = h.substr(1, close - 1);
        rest = h.substr(close + 1);
      } else {
        const auto colon = h.find(':');
        name = h.substr(0, colon);
        if (colon != std::string::npos) rest = h.substr(colon);
      }
      int p = 80;
      if (!rest.empty()) {
        if (rest.size() < 2 || rest.size() > 6 || rest[0] != ':') return false;
        p = 0;
        for (std::size_t i = 1; i < rest.size(); ++i) {
          if (rest[i] < '0' || rest[i] > '9') return false;
          p = 10 * p + (rest[i] - '0');
        }
      }
      if (p != port) return false;
      name = detail::lowerAscii(name);
      return name == "localhost" || detail::isIpLiteral(name) || name == detail::lowerAscii(options.host);
    }

    // Host, Origin: who may talk to the server at all (see the file comment).
    std::optional<WebResponse> refuseSender(const WebRequest& req) const {
      if (req.host.empty()) {
        if (options.serve) return error(400, "missing Host header");
      } else if (!hostAllowed(req.host)) {
        return error(403, "Host `" + req.host + "` is not this server; open the address printed on the terminal");
      }
      std::string self = "http://";
      self += detail::lowerAscii(req.host);
      if (!req.origin.empty() && detail::lowerAscii(req.origin) != self)
        return error(403, "cross-origin request from `" + req.origin + "` refused");
      return std::nullopt;
    }

    WebResponse handle(const WebRequest& req) {
      if (auto refused = refuseSender(req)) return *refused;
      const bool api = req.path.rfind("/api/", 0) == 0;
      if (!api) {
        if (req.path == "/" || req.path == "/index.html") {
          if (req.method != "GET") return error(405, "method " + req.method + " not allowed on " + req.path);
          return {200, "text/html; charset=utf-8", std::string(kWebTeacherPage)};
        }
        return error(404, "no such page: " + req.path);
      }
      if (!options.token.empty() && !tokensEqual(req.token, options.token))
        return error(401, "missing or wrong access token (X-Metapref-Token header or ?token=)");
      if (req.method != "GET") {
        std::string type = detail::lowerAscii(req.contentType.substr(0, req.contentType.find(';')));
        while (!type.empty() && (type.back() == ' ' || type.back() == '\t')) type.pop_back();
        if (type != "application/json")
          return error(415, "Content-Type must be application/json, got `" + req.contentType + "`");
      }
      if (req.path == "/api/state") {
        if (req.method != "GET") return error(405, "use GET for /api/state");
        long long since = -1, wait = 0;
        try {
          if (auto it = req.params.find("since"); it != req.params.end()) since = std::stoll(it->second);
          if (auto it = req.params.find("wait"); it != req.params.end()) wait = std::stoll(it->second);
        } catch (const std::exception&) {
          return error(400, "`since` and `wait` must be integers");
        }
        std::unique_lock lock(m);
        if (wait > 0 && since >= 0 && static_cast<std::uint64_t>(since) == version) {
          // Wakes on a state change, or (checked every 500 ms) when metrics.csv grows.
          const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(std::min<long long>(wait, options.maxWaitMs));
          const auto metricsSize = curveFileSize();
          while (!shuttingDown && version == static_cast<std::uint64_t>(since) && curveFileSize() == metricsSize) {
            const auto now = std::chrono::steady_clock::now();
            if (now >= deadline) break;
            cv.wait_for(lock, std::min<std::chrono::steady_clock::duration>(deadline - now, std::chrono::milliseconds(500)));
          }
        }
        return {200, "application/json", stateJson().dump()};
      }
      if (req.path == "/api/answer") {
        if (req.method != "POST") return error(405, "use POST for /api/answer");
        nlohmann::json body;
        try {
          body = nlohmann::json::parse(req.body);
        } catch (const std::exception&) {
          return error(400, "malformed body: expected JSON {\"id\": string, \"label\": \"left\"|\"right\"|\"equal\"|\"skip\"}");
        }
        if (!body.is_object()) return error(400, "malformed body: expected a JSON object");
        if (!body.contains("id") || !body["id"].is_string()) return error(400, "malformed body: `id` must be a string");
        if (!body.contains("label") || !body["label"].is_string())
          return error(400, "malformed body: `label` must be a string");
        const std::string id = body["id"].get<std::string>(), name = body["label"].get<std::string>();
        Label label;
        if (name == "left") label = Label::FirstPreferred;
        else if (name == "right") label = Label::SecondPreferred;
        else if (name == "equal") label = Label::Equal;
        else if (name == "skip") label = Label::Skipped;
        else return error(400, "unknown label `" + name + "`: expected left, right, equal or skip");
        std::lock_guard lock(m);
        if (answeredIds.count(id)) return error(409, "comparison " + id + " is already answered");
        if (stopped) return error(409, "feedback is stopped for this run");
        const auto c = current();
        std::optional<std::size_t> at;
        for (std::size_t i = 0; i < drawn.size(); ++i)
          if (drawn[i].id == id) at = i;
        if (!at) return error(404, "unknown comparison id `" + id + "`");
        if (!c || *c != *at) return error(409, "comparison " + id + " is not the one on screen");
        // Durable first: the answer is acknowledged only once it is on the disk.
        log.append({session, static_cast<std::int64_t>(*at), static_cast<std::int64_t>(drawn.size()), drawn[*at].first,
                    drawn[*at].second, label});
        answers[*at] = label;
        answeredIds.insert(id);
        bump();
        return {200, "application/json", nlohmann::json{{"ok", true}, {"id", id}, {"label", name}}.dump()};
      }
      if (req.path == "/api/stop") {
        if (req.method != "POST") return error(405, "use POST for /api/stop");
        std::lock_guard lock(m);
        if (stopped) return error(409, "feedback is already stopped");
        log.appendStop(std::max<std::int64_t>(session, 0));
        stopped = true;
        if (phase != "labelling") phase = "done";
        bump();
        return {200, "application/json", nlohmann::json{{"ok", true}}.dump()};
      }
      return error(404, "no such API call: " + req.path);
    }
  };

  std::shared_ptr<Impl> impl_;
};

}  // namespace metapref

#endif
