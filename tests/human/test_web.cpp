// Tests of the browser teacher (teacher/web.hpp): the handlers called as functions (every bad
// input gets a 4xx and changes nothing; the goal never leaves the server; resume from the log)
// and the same through a real HTTP client on 127.0.0.1 with an ephemeral port (token, long
// poll, a second tab, oversized bodies).
#include <catch2/catch.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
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
  return r;
}

json state(WebTeacher& t, std::string token = "") {
  const WebResponse r = t.handle(get("/api/state", std::move(token)));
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
  json s = waitForComparison(teacher, 0);
  const std::string id0 = s["comparison"]["id"];
  CHECK(s["session"] == 0);
  CHECK(s["sessionSize"] == 3);
  CHECK(s["budget"] == 9);
  // What is drawn: the body's positions, never the goal or a reward.
  const std::string dumped = s.dump();
  CHECK(dumped.find("0.123456") == std::string::npos);
  CHECK(dumped.find("0.987654") == std::string::npos);
  CHECK(dumped.find("goal") == std::string::npos);
  CHECK(dumped.find("reward") == std::string::npos);
  const json& left = s["comparison"]["left"];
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
