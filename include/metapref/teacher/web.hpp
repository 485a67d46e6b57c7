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
 * (teacher/render.hpp) with the goal removed; no goal, reward or label of a simulated teacher is
 * ever put in a response.
 *
 * API (every /api/ call needs the header `X-Metapref-Token: <token>` or `?token=<token>` when
 * Options::token is set; 401 otherwise):
 *  - `GET /` the page (it takes the token from its own `?token=`);
 *  - `GET /api/state?since=V&wait=MS` the state as JSON; waits (up to MS, at most
 *    Options::maxWaitMs) until its `version` differs from V:
 *    `{version, phase: "waiting"|"labelling"|"training"|"done", session, sessionSize,
 *      sessionAnswered, totalAnswered, budget, stopped, curve: [[env_steps, eval_return]...],
 *      comparison: null | {id, index, left: Drawing, right: Drawing}}` with
 *    `Drawing = {drawable, lower: [x, y], upper: [x, y], walls: [[x1, y1, x2, y2, w]...],
 *      frames: [{bodies: [[x, y, r]...], links: [[x1, y1, x2, y2, w]...]}...]}`;
 *  - `POST /api/answer` with `{"id": "<comparison id>", "label": "left"|"right"|"equal"|"skip"}`:
 *    200 `{ok, id, label}`; 400 malformed body or label, 404 unknown id, 409 already answered
 *    (a duplicate submission) or not the comparison on screen; nothing changes on an error;
 *  - `POST /api/stop` ends feedback for the run (FeedbackSession::stop), 409 if already stopped.
 * All tabs see the same server state.  Errors are `{"error": "<message>"}`.
 */
#ifndef METAPREF_TEACHER_WEB_HPP
#define METAPREF_TEACHER_WEB_HPP

#include <algorithm>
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
#include "metapref/core/random.hpp"
#include "metapref/teacher/concepts.hpp"
#include "metapref/teacher/human_log.hpp"
#include "metapref/teacher/render.hpp"
#include "metapref/teacher/web_page.hpp"

// After Eigen (through the headers above): httplib.h includes <resolv.h>, whose macro `_res`
// breaks Eigen's product kernels when Eigen comes second.
#include <httplib.h>

#include <nlohmann/json.hpp>

namespace metapref {

struct WebTeacherOptions {
  std::string host = "127.0.0.1";  //!< address to listen on (loopback by default)
  int port = 8080;                 //!< port (0: any free port; see WebTeacher::port())
  std::string token;               //!< access token required on every API call ("" for none)
  std::filesystem::path logPath;   //!< the JSON-lines answer log ("" keeps it in memory)
  std::filesystem::path metricsCsv; //!< a run's metrics.csv to plot ("": the addMetric() points)
  std::int64_t budget = 0;         //!< the run's whole feedback budget, for the progress line (0: unknown)
  int maxWaitMs = 10000;           //!< the longest a long poll waits
  bool serve = true;               //!< start the HTTP server (false: handlers only, for tests)

  void validate() const {
    constexpr std::string_view where = "metapref::WebTeacherOptions::validate()";
    detail::checkRange(where, "port", port, 0, 65535);
    if (host.empty()) detail::fail(where, "host", "an address such as 127.0.0.1", "an empty string");
    if (budget < 0) detail::fail(where, "budget", ">= 0", budget);
    detail::checkRange(where, "maxWaitMs", maxWaitMs, 0, 60000);
    for (char c : token)
      if (c < 0x21 || c > 0x7e) detail::fail(where, "token", "printable ASCII without spaces", token);
  }
};

//! A request as the handlers see it (the server fills it from the HTTP request).
struct WebRequest {
  std::string method = "GET";
  std::string path = "/";
  std::map<std::string, std::string> params;  //!< query parameters
  std::string body;
  std::string token;                          //!< X-Metapref-Token header, else ?token=
};

//! What a handler answers.
struct WebResponse {
  int status = 200;
  std::string contentType = "application/json";
  std::string body;
};

/**
 * The (x, eval_return) points of a metrics.csv (trainer/metrics.hpp) for the learning-curve plot:
 * x = env_steps; unreadable rows (a torn last line) are skipped, a missing file gives none.
 */
inline std::vector<std::pair<double, double>> readLearningCurve(const std::filesystem::path& metricsCsv) {
  std::vector<std::pair<double, double>> out;
  std::ifstream in(metricsCsv);
  std::string line;
  bool header = true;
  while (std::getline(in, line)) {
    if (header) {
      header = false;
      continue;
    }
    std::vector<std::string> cells;
    std::stringstream ss(line);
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
   * port cannot be bound).  Copies are handles to the same teacher: the server stops when the
   * last one goes.
   */
  WebTeacher(SceneFunction scenes, Options options) : impl_(std::make_shared<Impl>(std::move(scenes), std::move(options))) {}

  //! The port being served (the chosen one when Options::port was 0).
  int port() const { return impl_->port; }
  //! The page's address, with the token.
  std::string url() const {
    std::string u = "http://" + impl_->options.host + ":" + std::to_string(impl_->port) + "/";
    if (!impl_->options.token.empty()) u += "?token=" + impl_->options.token;
    return u;
  }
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
    std::thread thread;

    Impl(SceneFunction s, Options o) : options(std::move(o)), scenes(std::move(s)) {
      options.validate();
      log = HumanLabelLog(options.logPath);
      stopped = log.stopped();
      for (const auto& a : log.answers()) answeredIds.insert(idOf(a.session, a.query, a.first, a.second));
      if (!options.serve) return;
      server = std::make_unique<httplib::Server>();
      server->set_payload_max_length(64 * 1024);
      auto route = [this](const httplib::Request& req, httplib::Response& res) {
        WebRequest r;
        r.method = req.method;
        r.path = req.path;
        for (const auto& [k, v] : req.params) r.params[k] = v;
        r.body = req.body;
        r.token = req.has_header("X-Metapref-Token") ? req.get_header_value("X-Metapref-Token")
                  : req.has_param("token")          ? req.get_param_value("token")
                                                    : std::string();
        const WebResponse out = handle(r);
        res.status = out.status;
        res.set_header("Cache-Control", "no-store");
        res.set_content(out.body, out.contentType.c_str());
      };
      server->Get(R"(/.*)", route);
      server->Post(R"(/.*)", route);
      server->Put(R"(/.*)", route);
      server->Delete(R"(/.*)", route);
      if (options.port == 0) {
        port = server->bind_to_any_port(options.host);
        if (port < 0) port = 0;
      } else {
        port = server->bind_to_port(options.host, options.port) ? options.port : 0;
      }
      if (port <= 0)
        detail::fail<IoError>("metapref::WebTeacher::WebTeacher()",
                              "cannot listen on " + options.host + ":" + std::to_string(options.port));
      thread = std::thread([this] { server->listen_after_bind(); });
    }
    ~Impl() { close(); }
    void close() {
      {
        std::lock_guard lock(m);
        shuttingDown = true;
      }
      cv.notify_all();
      if (server) server->stop();
      if (thread.joinable()) thread.join();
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

    static nlohmann::json drawing(const std::vector<Scene>& scenes) {
      nlohmann::json d;
      d["drawable"] = !scenes.empty();
      d["frames"] = nlohmann::json::array();
      d["walls"] = nlohmann::json::array();
      if (scenes.empty()) {
        d["lower"] = {-1.0, -1.0};
        d["upper"] = {1.0, 1.0};
        return d;
      }
      d["lower"] = {scenes.front().lower.x(), scenes.front().lower.y()};
      d["upper"] = {scenes.front().upper.x(), scenes.front().upper.y()};
      for (const SceneSegment& w : scenes.front().walls)
        d["walls"].push_back({w.from.x(), w.from.y(), w.to.x(), w.to.y(), w.width});
      for (const Scene& s : scenes) {  // goals are never read: only bodies and links go out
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
        next[i].left = drawing(segmentScenes(queries[i].first, scenes));
        next[i].right = drawing(segmentScenes(queries[i].second, scenes));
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

    WebResponse handle(const WebRequest& req) {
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
