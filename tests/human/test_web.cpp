// Tests of the browser teacher (teacher/web.hpp): the handlers called as functions (every bad
// input gets a 4xx and changes nothing; the goal never leaves the server; resume from the log)
// and the same through a real HTTP client on 127.0.0.1 with an ephemeral port (token, long
// poll, a second tab, oversized bodies).
#include <catch2/catch.hpp>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <metapref/envs/point_mass.hpp>
#include <metapref/teacher/web.hpp>

using namespace metapref;
using Catch::Matchers::Contains;
using nlohmann::json;

namespace {

std::filesystem::path freshFile(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / "metapref_test_human_web";
  std::filesystem::create_directories(dir);
  const auto p = dir / name;
  std::filesystem::remove(p);
  return p;
}

std::uintmax_t sizeOf(const std::filesystem::path& p) {
  return std::filesystem::exists(p) ? std::filesystem::file_size(p) : 0;
}

Segment line(Eigen::Vector2d from, Eigen::Vector2d to, std::int64_t start, int k = 6) {
  Segment s;
  s.observations.resize(k, 4);
  s.actions = Eigen::MatrixXd::Zero(k, 2);
  s.rewards = Eigen::VectorXd::Constant(k, 0.987654);  // ground truth: must never be sent
  for (int t = 0; t < k; ++t) {
    const Eigen::Vector2d p = from + (to - from) * (static_cast<double>(t) / (k - 1));
    s.observations.row(t) << p.x(), p.y(), 0.0, 0.0;
  }
  s.start = start;
  return s;
}

std::vector<Comparison> queries(std::int64_t base, int n) {
  std::vector<Comparison> q;
  for (int i = 0; i < n; ++i)
    q.push_back({line({-0.2, -0.2}, {0.2, 0.1}, base + 10 * i), line({0.2, -0.2}, {-0.1, 0.2}, base + 10 * i + 5)});
  return q;
}

// Scenes of the point mass with a goal at a tell-tale place: the server must strip it.
SceneFunction scenesWithGoal() {
  return [inner = sceneFunction(PointMass{})](const Eigen::VectorXd& obs) {
    auto s = inner(obs);
    if (s) s->goal = SceneCircle{Eigen::Vector2d(0.123456, -0.123456), 0.05, "goal"};
    return s;
  };
}

WebTeacherOptions handlerOnly(const std::filesystem::path& log, std::string token = "") {
  WebTeacherOptions o;
  o.serve = false;
  o.logPath = log;
  o.requireToken = !token.empty();  // no token only where the test says so
  o.token = std::move(token);
  o.budget = 9;
  return o;
}

WebRequest get(std::string path, std::string token = "") {
  WebRequest r;
  r.path = std::move(path);
  r.token = std::move(token);
  return r;
}

WebRequest post(std::string path, std::string body, std::string token = "") {
  WebRequest r;
  r.method = "POST";
  r.path = std::move(path);
  r.body = std::move(body);
  r.token = std::move(token);
  r.contentType = "application/json";
  return r;
}

json state(WebTeacher& t, std::string token = "") {
  WebRequest req = get("/api/state", std::move(token));
  req.host = "127.0.0.1:" + std::to_string(t.port());  // a served teacher refuses a request without Host
  const WebResponse r = t.handle(req);
  REQUIRE(r.status == 200);
  return json::parse(r.body);
}

// Waits (bounded) until the page would show comparison `index`.
json waitForComparison(WebTeacher& t, std::size_t index, std::string token = "") {
  for (int i = 0; i < 500; ++i) {
    json s = state(t, token);
    if (s["phase"] == "labelling" && s["comparison"].is_object() && s["comparison"]["index"] == index) return s;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  FAIL("comparison " << index << " never appeared");
  return {};
}

// Closes the teacher when the test leaves its scope, also through a failed REQUIRE: declared
// after a std::async running labelSession(), it wakes that session (IoError) before the
// future's destructor waits for it, so a failing test fails instead of hanging.
struct CloseOnExit {
  WebTeacher& teacher;
  ~CloseOnExit() { teacher.close(); }
};

std::string answerBody(const std::string& id, const std::string& label) {
  return json{{"id", id}, {"label", label}}.dump();
}

}  // namespace

static_assert(SessionTeacher<WebTeacher>);

TEST_CASE("WebTeacher handlers: the page, a whole session in order, bad input changes nothing", "[human][web]") {
  const auto log = freshFile("handlers.jsonl");
  WebTeacher teacher(scenesWithGoal(), handlerOnly(log));
  const WebResponse page = teacher.handle(get("/"));
  CHECK(page.status == 200);
  CHECK_THAT(page.contentType, Contains("text/html"));
  for (const char* s : {"Left is better", "Right is better", "About equal", "Can't tell (skip)", "ArrowLeft"})
    CHECK_THAT(page.body, Contains(s));
  CHECK(teacher.handle(get("/nothing")).status == 404);
  CHECK(teacher.handle(post("/", "")).status == 405);
  CHECK(teacher.handle(get("/api/answer")).status == 405);
  CHECK(teacher.handle(get("/api/nope")).status == 404);
  CHECK(state(teacher)["phase"] == "waiting");
  CHECK(state(teacher)["comparison"].is_null());
  CHECK(teacher.handle(post("/api/answer", answerBody("s0-q0-100-105", "left"))).status == 404);  // no session yet

  const auto q = queries(100, 3);
  auto labels = std::async(std::launch::async, [&] {
    Rng rng(1);
    return teacher.labelSession(q, rng);
  });
  CloseOnExit close_teacher{teacher};
  json s = waitForComparison(teacher, 0);
  const std::string id0 = s["comparison"]["id"];
  CHECK(s["session"] == 0);
  CHECK(s["sessionSize"] == 3);
  CHECK(s["budget"] == 9);
  // What is drawn: the body's positions, never the goal or a reward.
  const std::string dumped = s.dump();
  CHECK(dumped.find("0.123456") == std::string::npos);
  CHECK(dumped.find("0.987654") == std::string::npos);
  CHECK(dumped.find("reward") == std::string::npos);
  const json& left = s["comparison"]["left"];
  CHECK(left["goal"].is_null());  // no target given: none drawn
  CHECK(left["drawable"] == true);
  REQUIRE(left["frames"].size() == 6);
  CHECK(left["frames"][0]["bodies"][0][0].get<double>() == Approx(-0.2));
  CHECK(left["frames"][5]["bodies"][0][1].get<double>() == Approx(0.1));

  // Every bad input: a 4xx with a message, and the state and the log stay as they were.
  const std::uint64_t version = s["version"];
  const auto logSize = sizeOf(log);
  const std::string id1 = "s0-q1-" + std::to_string(q[1].first.start) + "-" + std::to_string(q[1].second.start);
  const std::vector<std::pair<std::string, int>> bad = {
      {"", 400},
      {"{not json", 400},
      {"[1, 2]", 400},
      {"{\"label\": \"left\"}", 400},
      {"{\"id\": 7, \"label\": \"left\"}", 400},
      {json{{"id", id0}}.dump(), 400},
      {json{{"id", id0}, {"label", 1}}.dump(), 400},
      {answerBody(id0, "up"), 400},
      {answerBody("s0-q0-1-2", "left"), 404},
      {answerBody("s9-q0-100-105", "left"), 404},
      {answerBody(id1, "left"), 409},  // exists, but it is not the one on screen
  };
  for (const auto& [body, status] : bad) {
    INFO("body: " << body);
    const WebResponse r = teacher.handle(post("/api/answer", body));
    CHECK(r.status == status);
    CHECK(json::parse(r.body).contains("error"));
  }
  CHECK(state(teacher)["version"] == version);
  CHECK(sizeOf(log) == logSize);

  // Answer: logged before the 200, then a duplicate submission is refused.
  WebResponse ok = teacher.handle(post("/api/answer", answerBody(id0, "right")));
  CHECK(ok.status == 200);
  CHECK(HumanLabelLog(log).find(0, 0) == Label::SecondPreferred);
  const auto afterFirst = sizeOf(log);
  const WebResponse dup = teacher.handle(post("/api/answer", answerBody(id0, "left")));
  CHECK(dup.status == 409);
  CHECK_THAT(json::parse(dup.body)["error"].get<std::string>(), Contains("already answered"));
  CHECK(sizeOf(log) == afterFirst);

  s = waitForComparison(teacher, 1);
  CHECK(s["sessionAnswered"] == 1);
  CHECK(s["totalAnswered"] == 1);
  CHECK(teacher.handle(post("/api/answer", answerBody(s["comparison"]["id"], "equal"))).status == 200);
  s = waitForComparison(teacher, 2);
  CHECK(teacher.handle(post("/api/answer", answerBody(s["comparison"]["id"], "skip"))).status == 200);
  REQUIRE(labels.wait_for(std::chrono::seconds(5)) == std::future_status::ready);
  const FeedbackSession fb = labels.get();
  CHECK(fb.labels == std::vector<Label>{Label::SecondPreferred, Label::Equal, Label::Skipped});
  CHECK(!fb.stop);
  s = state(teacher);
  CHECK(s["phase"] == "training");
  CHECK(s["comparison"].is_null());
  CHECK(teacher.handle(post("/api/answer", answerBody(id0, "left"))).status == 409);  // answered in an old session
  teacher.addMetric(1000, -5.0);
  teacher.addMetric(2000, -3.5);
  CHECK(state(teacher)["curve"] == json::array({{1000.0, -5.0}, {2000.0, -3.5}}));
  teacher.finish();
  CHECK(state(teacher)["phase"] == "done");
}

TEST_CASE("WebTeacher handlers: the access token is required on every API call", "[human][web]") {
  WebTeacher teacher(noScenes(), handlerOnly({}, "s3cret"));
  CHECK(teacher.handle(get("/")).status == 200);  // the page itself holds no data
  CHECK(teacher.handle(get("/api/state")).status == 401);
  CHECK(teacher.handle(get("/api/state", "wrong!")).status == 401);
  CHECK(teacher.handle(get("/api/state", "s3cre")).status == 401);
  CHECK(teacher.handle(post("/api/answer", "{}")).status == 401);
  CHECK(teacher.handle(post("/api/stop", "")).status == 401);
  CHECK(teacher.handle(get("/api/state", "s3cret")).status == 200);
  WebTeacherOptions bad;
  bad.serve = false;
  bad.token = "has space";
  CHECK_THROWS_WITH(WebTeacher(noScenes(), bad), Contains("token"));
  bad.token.clear();
  bad.port = 70000;
  CHECK_THROWS_WITH(WebTeacher(noScenes(), bad), Contains("port"));
}

TEST_CASE("WebTeacher: a restart asks only what the log does not hold - close() never fakes skips", "[human][web]") {
  const auto log = freshFile("resume.jsonl");
  const auto q = queries(300, 3);
  {
    WebTeacher first(noScenes(), handlerOnly(log));
    auto run = std::async(std::launch::async, [&] {
      Rng rng(1);
      return first.labelSession(q, rng);
    });
    CloseOnExit close_first{first};
    const json s = waitForComparison(first, 0);
    CHECK(s["comparison"]["left"]["drawable"] == false);
    REQUIRE(first.handle(post("/api/answer", answerBody(s["comparison"]["id"], "left"))).status == 200);
    waitForComparison(first, 1);
    first.close();  // the person's program is stopped mid-session
    CHECK_THROWS_AS(run.get(), IoError);
  }
  WebTeacher second(noScenes(), handlerOnly(log));
  auto run = std::async(std::launch::async, [&] {
    Rng rng(1);
    return second.labelSession(q, rng);
  });
  CloseOnExit close_second{second};
  json s = waitForComparison(second, 1);  // comparison 0 is not asked again
  CHECK(s["session"] == 0);
  CHECK(s["sessionAnswered"] == 1);
  CHECK(second.handle(post("/api/answer", answerBody("s0-q0-300-305", "right"))).status == 409);
  REQUIRE(second.handle(post("/api/answer", answerBody(s["comparison"]["id"], "right"))).status == 200);
  s = waitForComparison(second, 2);
  REQUIRE(second.handle(post("/api/answer", answerBody(s["comparison"]["id"], "equal"))).status == 200);
  CHECK(run.get().labels == std::vector<Label>{Label::FirstPreferred, Label::SecondPreferred, Label::Equal});

  // A fully answered session comes straight back from the log; other queries open session 1.
  WebTeacher third(noScenes(), handlerOnly(log));
  Rng rng(1);
  CHECK(third.labelSession(q, rng).labels == std::vector<Label>{Label::FirstPreferred, Label::SecondPreferred, Label::Equal});
  auto next = std::async(std::launch::async, [&] {
    Rng r2(1);
    return third.labelSession(queries(900, 2), r2);
  });
  CloseOnExit close_third{third};
  s = waitForComparison(third, 0);
  CHECK(s["session"] == 1);
  CHECK(s["totalAnswered"] == 3);
  // Stop: the session returns at once with skips for the rest and stop = true, also after a restart.
  REQUIRE(third.handle(post("/api/stop", "")).status == 200);
  CHECK(third.handle(post("/api/stop", "")).status == 409);
  const FeedbackSession stopped = next.get();
  CHECK(stopped.stop);
  CHECK(stopped.labels == std::vector<Label>{Label::Skipped, Label::Skipped});
  CHECK(state(third)["phase"] == "done");
  WebTeacher fourth(noScenes(), handlerOnly(log));
  const FeedbackSession again = fourth.labelSession(queries(900, 2), rng);
  CHECK(again.stop);
}

TEST_CASE("WebTeacher over HTTP on 127.0.0.1: token, long poll, two tabs, bad requests", "[human][web]") {
  const auto log = freshFile("http.jsonl");
  WebTeacherOptions o;
  o.port = 0;
  o.token = "tok-123";
  o.logPath = log;
  o.budget = 4;
  o.maxWaitMs = 3000;
  WebTeacher teacher(sceneFunction(PointMass{}), o);
  REQUIRE(teacher.port() > 0);
  CHECK(teacher.url() == "http://127.0.0.1:" + std::to_string(teacher.port()) + "/?token=tok-123");
  httplib::Client tab1("127.0.0.1", teacher.port()), tab2("127.0.0.1", teacher.port());
  tab1.set_read_timeout(10, 0);
  tab2.set_read_timeout(10, 0);
  const httplib::Headers auth = {{"X-Metapref-Token", "tok-123"}};

  auto page = tab1.Get("/");
  REQUIRE(page);
  CHECK(page->status == 200);
  CHECK_THAT(page->body, Contains("Which behaviour is better?"));
  auto noToken = tab1.Get("/api/state");
  REQUIRE(noToken);
  CHECK(noToken->status == 401);
  auto viaQuery = tab1.Get("/api/state?token=tok-123");
  REQUIRE(viaQuery);
  CHECK(viaQuery->status == 200);
  const std::uint64_t v0 = json::parse(viaQuery->body)["version"];

  const auto q = queries(40, 2);
  auto labels = std::async(std::launch::async, [&] {
    Rng rng(1);
    return teacher.labelSession(q, rng);
  });
  CloseOnExit close_teacher{teacher};
  // A long poll from the first state returns once the session opens.
  auto polled = tab1.Get(("/api/state?since=" + std::to_string(v0) + "&wait=8000").c_str(), auth);
  REQUIRE(polled);
  REQUIRE(polled->status == 200);
  json s1 = json::parse(polled->body);
  CHECK(s1["version"].get<std::uint64_t>() > v0);
  s1 = waitForComparison(teacher, 0, "tok-123");
  auto second = tab2.Get("/api/state", auth);  // a second tab sees the same state
  REQUIRE(second);
  const json s2 = json::parse(second->body);
  CHECK(s2["version"] == s1["version"]);
  CHECK(s2["comparison"]["id"] == s1["comparison"]["id"]);
  const std::string id0 = s1["comparison"]["id"];

  // Tab 1 waits on the state while tab 2 answers: the long poll wakes with the next comparison.
  auto waiting = std::async(std::launch::async, [&] {
    httplib::Client c("127.0.0.1", teacher.port());
    c.set_read_timeout(10, 0);
    return c.Get(("/api/state?since=" + std::to_string(s1["version"].get<std::uint64_t>()) + "&wait=8000").c_str(), auth);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  auto bad = tab2.Post("/api/answer", auth, "{oops", "application/json");
  REQUIRE(bad);
  CHECK(bad->status == 400);
  auto unauth = tab2.Post("/api/answer", answerBody(id0, "left"), "application/json");
  REQUIRE(unauth);
  CHECK(unauth->status == 401);
  auto big = tab2.Post("/api/answer", auth, std::string(200 * 1024, ' '), "application/json");
  CHECK((!big || big->status == 413));
  CHECK(HumanLabelLog(log).answeredCount() == 0);
  auto ok = tab2.Post("/api/answer", auth, answerBody(id0, "left"), "application/json");
  REQUIRE(ok);
  CHECK(ok->status == 200);
  auto dup = tab1.Post("/api/answer", auth, answerBody(id0, "left"), "application/json");
  REQUIRE(dup);
  CHECK(dup->status == 409);
  auto woke = waiting.get();
  REQUIRE(woke);
  const json s3 = json::parse(woke->body);
  CHECK(s3["comparison"]["index"] == 1);
  CHECK(s3["totalAnswered"] == 1);
  auto last = tab1.Post("/api/answer", auth, answerBody(s3["comparison"]["id"], "right"), "application/json");
  REQUIRE(last);
  CHECK(last->status == 200);
  CHECK(labels.get().labels == std::vector<Label>{Label::FirstPreferred, Label::SecondPreferred});
  teacher.close();
  CHECK(!httplib::Client("127.0.0.1", teacher.port()).Get("/"));
}

// ---- nobody in: token, Host, Origin, content type, port, slow and idle connections, target ----

namespace {

// A raw TCP connection to 127.0.0.1:port (for requests a well-behaved client never sends).
struct RawConnection {
  int fd = -1;
  explicit RawConnection(int port) {
    fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd < 0 || ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      if (fd >= 0) ::close(fd);
      fd = -1;
    }
  }
  ~RawConnection() {
    if (fd >= 0) ::close(fd);
  }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;
  bool send(std::string_view s) const { return ::send(fd, s.data(), s.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(s.size()); }
  // Waits up to `ms` for the server to close the connection (any response bytes are read and
  // dropped); true when it did.
  bool closedWithin(int ms) const {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
    char buf[512];
    while (std::chrono::steady_clock::now() < end) {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 20) > 0) {
        const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
        if (n <= 0) return true;
      }
    }
    return false;
  }
};

WebTeacherOptions served(const std::filesystem::path& log) {
  WebTeacherOptions o;
  o.port = 0;
  o.logPath = log;
  o.maxWaitMs = 3000;
  return o;
}

httplib::Headers with(const WebTeacher& t, httplib::Headers h = {}) {
  h.emplace("X-Metapref-Token", t.token());
  return h;
}

}  // namespace

TEST_CASE("WebTeacher: every run gets a random token by default, printed in the URL", "[human][web][security]") {
  WebTeacher a(noScenes(), served({})), b(noScenes(), served({}));
  CHECK(a.token().size() == 32);
  CHECK(a.token().find_first_not_of("0123456789abcdef") == std::string::npos);
  CHECK(a.token() != b.token());  // not from a seeded generator: two teachers never share it
  CHECK(a.url() == "http://127.0.0.1:" + std::to_string(a.port()) + "/?token=" + a.token());
  httplib::Client c("127.0.0.1", a.port());
  auto none = c.Get("/api/state");
  REQUIRE(none);
  CHECK(none->status == 401);
  auto other = c.Get("/api/state", with(b));
  REQUIRE(other);
  CHECK(other->status == 401);
  auto ok = c.Get("/api/state", with(a));
  REQUIRE(ok);
  CHECK(ok->status == 200);
  // Serving without a token is only for loopback addresses; bad hosts and tokens are refused early.
  WebTeacherOptions o;
  o.serve = false;
  o.requireToken = false;
  o.host = "0.0.0.0";
  CHECK_THROWS_WITH(WebTeacher(noScenes(), o), Contains("host") && Contains("loopback") && Contains("0.0.0.0"));
  o.host = "::";
  CHECK_THROWS_WITH(WebTeacher(noScenes(), o), Contains("every interface"));
  o.host = "192.168.1.20";
  CHECK_THROWS_AS(WebTeacher(noScenes(), o), InvalidArgument);
  o.host = "::1";
  CHECK_NOTHROW(WebTeacher(noScenes(), o));
  o.token = "given";
  CHECK_THROWS_WITH(WebTeacher(noScenes(), o), Contains("requireToken"));
  o = {};
  o.serve = false;
  o.host = "not-an-address";
  CHECK_THROWS_WITH(WebTeacher(noScenes(), o), Contains("host") && Contains("not-an-address"));
  o.host = "0.0.0.0";  // with a token: allowed
  CHECK_NOTHROW(WebTeacher(noScenes(), o));
  for (const char* t : {"a b", "a&b", "x#y", "t%41", "\xc3\xa9"}) {
    o.token = t;
    CHECK_THROWS_WITH(WebTeacher(noScenes(), o), Contains("token"));
  }
}

TEST_CASE("WebTeacher over HTTP: another origin, another Host (DNS rebinding) and non-JSON POSTs are refused",
          "[human][web][security]") {
  const auto log = freshFile("origin.jsonl");
  WebTeacher teacher(sceneFunction(PointMass{}), served(log));
  const int port = teacher.port();
  const std::string self = "127.0.0.1:" + std::to_string(port);
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(5, 0);
  const auto q = queries(70, 1);
  auto labels = std::async(std::launch::async, [&] {
    Rng rng(1);
    return teacher.labelSession(q, rng);
  });
  CloseOnExit close_teacher{teacher};
  const json s = waitForComparison(teacher, 0, teacher.token());
  const std::string id = s["comparison"]["id"];

  // A page elsewhere: `fetch(url, {method: "POST", mode: "no-cors"})` sends text/plain and its Origin.
  auto stop = c.Post("/api/stop", with(teacher, {{"Origin", "http://evil.example"}}), "", "text/plain");
  REQUIRE(stop);
  CHECK(stop->status == 403);
  auto answer = c.Post("/api/answer", with(teacher, {{"Origin", "http://evil.example"}}), answerBody(id, "left"),
                       "text/plain");
  REQUIRE(answer);
  CHECK(answer->status == 403);
  auto nullOrigin = c.Post("/api/answer", with(teacher, {{"Origin", "null"}}), answerBody(id, "left"), "application/json");
  REQUIRE(nullOrigin);
  CHECK(nullOrigin->status == 403);
  // Even with the token, only JSON is accepted (415; a multipart body that is not one is
  // refused by cpp-httplib's parser first, 400).
  for (const char* type : {"text/plain", "text/plain;charset=UTF-8", "application/x-www-form-urlencoded", "",
                           "application/jsonp", "multipart/form-data; boundary=x"}) {
    INFO("Content-Type: " << type);
    const bool multipart = std::string(type).rfind("multipart/", 0) == 0;
    auto r = c.Post("/api/answer", with(teacher), answerBody(id, "left"), type);
    REQUIRE(r);
    CHECK((r->status == 415 || (multipart && r->status == 400)));
    auto st = c.Post("/api/stop", with(teacher), "{}", type);
    REQUIRE(st);
    CHECK((st->status == 415 || (multipart && st->status == 400)));
  }
  // DNS rebinding: the attacker's name resolves to 127.0.0.1, the browser sends it as Host.
  for (const std::string& host : {"evil.example:" + std::to_string(port), std::string("evil.example"),
                                 "127.0.0.1:" + std::to_string(port + 1 > 65535 ? 1 : port + 1), std::string("127.0.0.1")}) {
    INFO("Host: " << host);
    auto page = c.Get("/", {{"Host", host}});
    REQUIRE(page);
    CHECK(page->status == 403);
    auto st = c.Get("/api/state", with(teacher, {{"Host", host}}));
    REQUIRE(st);
    CHECK(st->status == 403);
  }
  CHECK(HumanLabelLog(log).answeredCount() == 0);
  CHECK(!HumanLabelLog(log).stopped());
  CHECK(labels.wait_for(std::chrono::milliseconds(0)) == std::future_status::timeout);

  // The page itself: Host this server (also as localhost), Origin the same.
  for (const std::string& host : {self, "localhost:" + std::to_string(port), "LOCALHOST:" + std::to_string(port)}) {
    auto st = c.Get("/api/state", with(teacher, {{"Host", host}, {"Origin", "http://" + host}}));
    REQUIRE(st);
    CHECK(st->status == 200);
  }
  auto ok = c.Post("/api/answer", with(teacher, {{"Origin", "http://" + self}}), answerBody(id, "right"),
                   "application/json; charset=utf-8");
  REQUIRE(ok);
  CHECK(ok->status == 200);
  CHECK(labels.get().labels == std::vector<Label>{Label::SecondPreferred});
  auto st = c.Post("/api/stop", with(teacher, {{"Origin", "http://" + self}}), "{}", "application/json");
  REQUIRE(st);
  CHECK(st->status == 200);
}

TEST_CASE("WebTeacher: a port in use is refused with a clear error, never shared", "[human][web][security]") {
  WebTeacher first(noScenes(), served({}));
  WebTeacherOptions o = served({});
  o.port = first.port();
  CHECK_THROWS_WITH(WebTeacher(noScenes(), o), Contains(std::to_string(first.port())) && Contains("in use"));
  // The first run keeps every request.
  httplib::Client c("127.0.0.1", first.port());
  for (int i = 0; i < 6; ++i) {
    auto r = c.Get("/api/state", with(first));
    REQUIRE(r);
    CHECK(r->status == 200);
  }
  // The quick check fewshot_pbrl makes before any work (exit 2 instead of failing after run.json).
  CHECK(detail::portInUse("127.0.0.1", first.port()));
  CHECK(detail::portInUse("localhost", first.port()));
  const int port = first.port();
  first.close();
  CHECK(!detail::portInUse("127.0.0.1", port));
  o.port = port;  // free again: a new run takes it
  WebTeacher again(noScenes(), o);
  CHECK(again.port() == port);
}

TEST_CASE("WebTeacher: slow-loris and idle connections and many long polls never hold up the page",
          "[human][web][security]") {
  WebTeacherOptions o = served({});
  // Requests must arrive within 3 s; the long polls wait longer (3.5 s) and are not cut.
  o.requestTimeoutMs = 3000;
  o.maxWaitMs = 3500;
  WebTeacher teacher(noScenes(), o);
  const int port = teacher.port();
  const auto t0 = std::chrono::steady_clock::now();
  auto ms = [](auto d) { return std::chrono::duration_cast<std::chrono::milliseconds>(d).count(); };
  // 12 slow-loris connections (a header started, never finished), 12 idle ones, one that drips
  // a header byte every 150 ms (each read is quick: only the whole request's deadline stops it).
  std::vector<std::unique_ptr<RawConnection>> loris, idle;
  for (int i = 0; i < 12; ++i) {
    loris.push_back(std::make_unique<RawConnection>(port));
    REQUIRE(loris.back()->fd >= 0);
    REQUIRE(loris.back()->send("GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: "));
    idle.push_back(std::make_unique<RawConnection>(port));
    REQUIRE(idle.back()->fd >= 0);
  }
  RawConnection drip(port);
  REQUIRE(drip.fd >= 0);
  // The 25 handshakes all completed at once: cpp-httplib's accept queue of 5 dropped the rest,
  // which the kernel retried 1 and 3 s later.
  CHECK(ms(std::chrono::steady_clock::now() - t0) < 900);
  std::atomic<bool> dripping = true;
  std::thread dripper([&] {
    drip.send("GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) + "\r\nX-Drip: ");
    while (dripping && drip.send("a")) std::this_thread::sleep_for(std::chrono::milliseconds(150));
  });
  // 12 long polls waiting for a change that does not come.
  std::vector<std::future<httplib::Result>> polls;
  for (int i = 0; i < 12; ++i)
    polls.push_back(std::async(std::launch::async, [&] {
      httplib::Client c("127.0.0.1", port);
      c.set_read_timeout(10, 0);
      auto first = c.Get("/api/state", with(teacher));
      if (!first || first->status != 200) return first;
      const auto v = json::parse(first->body)["version"].get<std::uint64_t>();
      return c.Get(("/api/state?since=" + std::to_string(v) + "&wait=3500").c_str(), with(teacher));
    }));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  // A plain request answers at once.
  for (int i = 0; i < 3; ++i) {
    httplib::Client c("127.0.0.1", port);
    const auto start = std::chrono::steady_clock::now();
    auto r = c.Get("/");
    REQUIRE(r);
    CHECK(r->status == 200);
    auto s = c.Get("/api/state", with(teacher));
    REQUIRE(s);
    CHECK(s->status == 200);
    const auto took = ms(std::chrono::steady_clock::now() - start);
    INFO("two requests beside 37 slow, idle and long-polling connections took " << took << " ms");
    // Well before the slow connections are cut (3 s), so not waiting for that; before the fix:
    // 9 s beside 10 long polls, over 60 s beside 8 slow-loris connections.
    CHECK(took < 1500);
  }
  // The slow and the idle connections are cut once their request is 3 s overdue (the drip too,
  // though each of its bytes comes in time); the long polls are not (a handler is running).
  CHECK(loris.front()->closedWithin(8000));
  CHECK(drip.closedWithin(8000));
  const auto cutAfter = ms(std::chrono::steady_clock::now() - t0);
  INFO("cut after " << cutAfter << " ms");
  CHECK(cutAfter >= 2700);  // by the deadline, not at once
  for (auto& c : loris) CHECK(c->closedWithin(3000));
  for (auto& c : idle) CHECK(c->closedWithin(3000));
  dripping = false;
  dripper.join();
  for (auto& p : polls) {
    auto r = p.get();
    REQUIRE(r);
    CHECK(r->status == 200);
  }
  // close() does not wait for connections that are still sending.
  RawConnection late(port);
  REQUIRE(late.send("GET / HTTP/1.1\r\n"));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const auto closing = std::chrono::steady_clock::now();
  teacher.close();
  CHECK(ms(std::chrono::steady_clock::now() - closing) < 2500);  // not its 3 s deadline
}

TEST_CASE("WebTeacher and textPlot: the task's target is shown when given, never a reward", "[human][web]") {
  const PointMass env;
  const auto target = taskTarget(env);
  REQUIRE(target.has_value());
  WebTeacherOptions o = handlerOnly({});
  o.target = target;
  WebTeacher teacher(sceneFunction(env), o);
  const auto q = queries(10, 1);
  auto labels = std::async(std::launch::async, [&] {
    Rng rng(1);
    return teacher.labelSession(q, rng);
  });
  CloseOnExit close_teacher{teacher};
  const json s = waitForComparison(teacher, 0);
  for (const char* side : {"left", "right"}) {
    const json& g = s["comparison"][side]["goal"];
    REQUIRE(g.is_array());
    CHECK(g[0].get<double>() == target->center.x());
    CHECK(g[1].get<double>() == target->center.y());
    CHECK(g[2].get<double>() == target->radius);
  }
  CHECK(s.dump().find("0.987654") == std::string::npos);  // the segments' true rewards
  REQUIRE(teacher.handle(post("/api/answer", answerBody(s["comparison"]["id"], "skip"))).status == 200);
  labels.get();
  CHECK_THAT(std::string(kWebTeacherPage), Contains("d.goal"));

  // The text plot of a short move (magnified): `G` on the edge of the view, in the target's
  // direction (up and to the left of the path), and the same zoom as without the target.
  const Segment seg = line({0.05, 0.05}, {0.06, 0.055}, 0);
  const std::vector<Scene> scenes = segmentScenes(seg, sceneFunction(env));
  auto find = [](const std::vector<std::string>& grid, char c) {
    std::vector<std::pair<std::size_t, std::size_t>> at;
    for (std::size_t r = 0; r < grid.size(); ++r)
      for (std::size_t k = 0; k < grid[r].size(); ++k)
        if (grid[r][k] == c) at.emplace_back(r, k);
    return at;
  };
  const auto hidden = textPlot(scenes, 30, 15);
  CHECK(find(hidden, 'G').empty());
  const auto shown = textPlot(scenes, 30, 15, target);
  CHECK_THAT(hidden.front(), Contains("zoom"));  // the lone short path is magnified
  auto zoomOf = [](const std::string& top) {  // "zoom xN" -> "N"
    const auto at = top.find("zoom x");
    if (at == std::string::npos) return std::string();
    const auto from = at + 6;
    return top.substr(from, top.find_first_not_of("0123456789", from) - from);
  };
  CHECK(!zoomOf(hidden.front()).empty());
  CHECK(zoomOf(shown.front()) == zoomOf(hidden.front()));
  const auto g = find(shown, 'G');
  REQUIRE(g.size() == 1);
  REQUIRE(find(shown, 'S').size() == 1);
  REQUIRE(find(shown, 'E').size() == 1);
  const auto [gr, gc] = g.front();
  const auto [sr, sc] = find(shown, 'S').front();
  CHECK((gr == 0 || gc == 0));  // on the top or the left edge
  CHECK(gr < sr);               // above the path
  CHECK(gc < sc);               // left of it
  // Unzoomed (a long move), `G` sits at the target itself.
  const auto wide = textPlot(segmentScenes(line({0.25, -0.25}, {0.05, -0.05}, 0), sceneFunction(env)), 30, 15, target);
  CHECK_THAT(wide.front(), !Contains("zoom"));
  const auto w = find(wide, 'G');
  REQUIRE(w.size() == 1);
  const Eigen::Vector2d lo = scenes.front().lower, hi = scenes.front().upper;
  CHECK(std::abs((static_cast<double>(w.front().second) + 0.5) / 30 - (target->center.x() - lo.x()) / (hi.x() - lo.x())) <= 1.0 / 30);
  CHECK(std::abs((static_cast<double>(w.front().first) + 0.5) / 15 - (hi.y() - target->center.y()) / (hi.y() - lo.y())) <= 1.0 / 15);
}

TEST_CASE("readLearningCurve: the page plots only rows whose CRC-32 holds", "[human][web][logs]") {
  const auto dir = std::filesystem::temp_directory_path() / ("metapref_curve_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto path = dir / "metrics.csv";
  const std::string header =
      "env_steps,queries_asked,queries_labelled,queries_skipped,teacher_agreement,reward_accuracy,"
      "reward_epochs,eval_return,eval_success,eval_goal_distance,wall_seconds,crc32";
  const std::string r1 = checkedLine("1000,6,6,0,1,0.9,3,-50.5,0,0.2,1.5", ',');
  const std::string r2 = checkedLine("2000,12,12,0,1,0.9,3,-40.25,0,0.1,3", ',');
  const std::string r3 = checkedLine("3000,18,18,0,1,0.9,3,-30,1,0.01,4.5", ',');
  auto write = [&](const std::string& text) { std::ofstream(path, std::ios::binary | std::ios::trunc) << text; };
  write(header + "\n" + r1 + "\n" + r2 + "\n" + r3 + "\n");
  auto curve = readLearningCurve(path);
  REQUIRE(curve.size() == 3);
  CHECK(curve[1] == std::pair<double, double>(2000.0, -40.25));
  // A changed return (the plot would show +10): that row is left out, the others stay.
  std::string damaged = r2;
  damaged.replace(damaged.find("-40.25"), 6, "+10.00");
  write(header + "\n" + r1 + "\n" + damaged + "\n" + r3 + "\n");
  curve = readLearningCurve(path);
  REQUIRE(curve.size() == 2);
  CHECK(curve[0].first == 1000.0);
  CHECK(curve[1].first == 3000.0);
  // A torn last row (the run is appending): left out.
  write(header + "\n" + r1 + "\n" + r2.substr(0, 10));
  CHECK(readLearningCurve(path).size() == 1);
  CHECK(readLearningCurve(dir / "none.csv").empty());
  std::filesystem::remove_all(dir);
}
