// Tests of the human teachers' Eigen-only parts: the durable JSON-lines answer log (torn last
// line, resume rule), scenes rebuilt from observations (goal stripped), text plots, and the
// terminal teacher driven through a pipe (keys in, labels out, stop, no re-asking on restart).
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <iostream>

#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <metapref/envs/point_mass.hpp>
#include <metapref/envs/point_mass_barrier.hpp>
#include <metapref/envs/reacher.hpp>
#include <metapref/teacher/human_log.hpp>
#include <metapref/teacher/render.hpp>
#include <metapref/teacher/terminal.hpp>

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

std::filesystem::path freshFile(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / "metapref_test_human";
  std::filesystem::create_directories(dir);
  const auto p = dir / name;
  std::filesystem::remove(p);
  return p;
}

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A point-mass segment moving in a straight line from `from` to `to` over k steps.
Segment line(Eigen::Vector2d from, Eigen::Vector2d to, std::int64_t start, int k = 8) {
  Segment s;
  s.observations.resize(k, 4);
  s.actions = Eigen::MatrixXd::Zero(k, 2);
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
    q.push_back({line({-0.2, -0.2}, {0.2, 0.2}, base + 10 * i), line({0.2, -0.2}, {-0.2, 0.2}, base + 10 * i + 5)});
  return q;
}

// Runs a terminal teacher on `keys` written into a pipe (closed afterwards).
FeedbackSession runTerminal(const std::filesystem::path& log, std::span<const Comparison> q, const std::string& keys,
                            std::string* screen = nullptr, std::optional<SceneCircle> target = std::nullopt) {
  int fds[2];
  REQUIRE(::pipe(fds) == 0);
  REQUIRE(::write(fds[1], keys.data(), keys.size()) == static_cast<ssize_t>(keys.size()));
  ::close(fds[1]);
  std::ostringstream out;
  TerminalTeacher t(sceneFunction(PointMass{}), out, {.inputFd = fds[0], .logPath = log, .budget = 12, .target = target});
  Rng rng(1);
  FeedbackSession fb = t.labelSession(q, rng);
  ::close(fds[0]);
  if (screen) *screen = out.str();
  return fb;
}

}  // namespace

static_assert(SessionTeacher<TerminalTeacher>);

TEST_CASE("HumanLabelLog: answers round-trip through the file, duplicates are refused", "[human]") {
  const auto p = freshFile("roundtrip.jsonl");
  {
    HumanLabelLog log(p);
    log.append({0, 0, 2, 100, 200, Label::FirstPreferred});
    log.append({0, 1, 2, 300, 400, Label::Equal});
    log.append({1, 0, 1, 500, 600, Label::Skipped});
    CHECK_THROWS_WITH(log.append({1, 0, 1, 500, 600, Label::SecondPreferred}), Contains("already answered"));
    CHECK_THROWS_WITH(log.append({1, 3, 2, 1, 2, Label::Equal}), Contains("query index"));
  }
  CHECK(slurp(p).find("{\"session\":0,\"query\":0,\"of\":2,\"first\":100,\"second\":200,\"label\":\"first\","
                      "\"crc32\":\"") == 0);
  HumanLabelLog back(p);
  REQUIRE(back.answeredCount() == 3);
  CHECK(back.droppedLines() == 0);
  CHECK(back.find(0, 1) == Label::Equal);
  CHECK(back.find(1, 0) == Label::Skipped);
  CHECK(!back.find(1, 1));
  CHECK(back.nextSession() == 2);
  CHECK(!back.stopped());
}

TEST_CASE("HumanLabelLog: a crash mid-write leaves a torn last line that is dropped and cut off", "[human]") {
  const auto p = freshFile("torn.jsonl");
  {
    HumanLabelLog log(p);
    log.append({0, 0, 3, 10, 15, Label::SecondPreferred});
    log.append({0, 1, 3, 20, 25, Label::FirstPreferred});
  }
  const std::string whole = slurp(p);
  // A child process dies half-way through writing the third line (no newline, no cleanup).
  const pid_t child = ::fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    std::FILE* f = std::fopen(p.c_str(), "a");
    std::fputs("{\"session\":0,\"query\":2,\"of\":3,\"fir", f);
    std::fflush(f);
    ::_exit(0);
  }
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  REQUIRE(slurp(p).size() > whole.size());

  HumanLabelLog log(p);
  CHECK(log.droppedLines() == 1);
  CHECK(log.answeredCount() == 2);
  CHECK(slurp(p) == whole);  // the torn piece is gone from the file too
  // The resume rule continues session 0 and reuses its two answers.
  const auto q = queries(10, 3);
  const auto r = log.resume(q);
  CHECK(r.session == 0);
  CHECK(r.answers[0] == Label::SecondPreferred);
  CHECK(r.answers[1] == Label::FirstPreferred);
  CHECK(!r.answers[2]);
  log.append({0, 2, 3, 30, 35, Label::Equal});
  HumanLabelLog again(p);
  CHECK(again.droppedLines() == 0);
  CHECK(again.answeredCount() == 3);
  CHECK(again.find(0, 2) == Label::Equal);
}

TEST_CASE("HumanLabelLog: the resume rule matches starts and sizes", "[human]") {
  const auto p = freshFile("resume_rule.jsonl");
  {
    HumanLabelLog log(p);
    log.append({0, 0, 2, 10, 15, Label::FirstPreferred});
  }
  HumanLabelLog log(p);
  CHECK(log.answeredCount() == 1);
  CHECK(log.find(0, 0) == Label::FirstPreferred);
  // Same starts: session 0 continues.  Other starts or another size: a new session 1.
  CHECK(log.resume(queries(10, 2)).session == 0);
  CHECK(log.resume(queries(11, 2)).session == 1);
  CHECK(!log.resume(queries(11, 2)).answers[0]);
  CHECK(log.resume(queries(10, 3)).session == 1);
}

TEST_CASE("HumanLabelLog: every damaged line is refused naming file and line; a lost final newline is kept",
          "[human][logs]") {
  const auto p = freshFile("damaged.jsonl");
  {
    HumanLabelLog log(p);
    log.append({0, 0, 3, 10, 15, Label::FirstPreferred});
    log.append({0, 1, 3, 20, 25, Label::SecondPreferred});
    log.append({0, 2, 3, 30, 35, Label::Equal});
    log.appendStop(0);
  }
  const std::string intact = slurp(p);
  auto write = [&](const std::string& text) {
    std::ofstream f(p, std::ios::binary | std::ios::trunc);
    f << text;
  };
  auto refusal = [&]() -> std::string {
    try {
      HumanLabelLog log(p, [](const std::string&) {});
    } catch (const FormatError& e) {
      return e.what();
    }
    return "(nothing thrown)";
  };
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string t = intact;
    const auto at = t.find(from);
    REQUIRE(at != std::string::npos);
    return t.replace(at, from.size(), to);
  };
  const std::string line2 = intact.substr(intact.find('\n') + 1, intact.find('\n', intact.find('\n') + 1) - intact.find('\n'));
  SECTION("a lost final newline: every answer is kept") {
    write(intact.substr(0, intact.size() - 1));
    HumanLabelLog log(p, [](const std::string&) { FAIL("no warning expected"); });
    CHECK(log.answeredCount() == 3);
    CHECK(log.stopped());
    CHECK(slurp(p) == intact);
  }
  SECTION("a changed session") {
    write(replaced("{\"session\":0,\"query\":1", "{\"session\":1,\"query\":1"));
    CHECK_THAT(refusal(), Contains("damaged.jsonl` line 2: damaged (its CRC-32 does not match"));
  }
  SECTION("a changed label") {
    write(replaced("\"label\":\"equal\"", "\"label\":\"first\""));
    CHECK_THAT(refusal(), Contains("damaged.jsonl` line 3: damaged"));
  }
  SECTION("a changed start") {
    write(replaced("\"first\":20,", "\"first\":21,"));
    CHECK_THAT(refusal(), Contains("line 2: damaged"));
  }
  SECTION("two lines joined") {
    std::string t = intact;
    t.erase(t.find('\n'), 1);
    write(t);
    CHECK_THAT(refusal(), Contains("line 1: damaged"));
  }
  SECTION("a line cut in the middle of the file") {
    std::string t = intact;
    t.erase(t.find('\n') + 10, line2.size() - 11);
    write(t);
    CHECK_THAT(refusal(), Contains("line 2: damaged"));
  }
  SECTION("a duplicated answer (an intact line twice)") {
    write(intact + line2);
    CHECK_THAT(refusal(), Contains("line 5: not an answer or stop record, or an answer logged twice"));
  }
  SECTION("a removed crc32 (a line of an older metapref)") {
    write("{\"session\":0,\"query\":0,\"of\":2,\"first\":10,\"second\":15,\"label\":\"first\"}\n");
    CHECK_THAT(refusal(), Contains("line 1: damaged"));
  }
  SECTION("an empty line") {
    write(replaced("\n", "\n\n"));
    CHECK_THAT(refusal(), Contains("line 2: damaged"));
  }
}

TEST_CASE("sceneFunction: scenes rebuilt from observations, goal removed - others draw nothing", "[human]") {
  const SceneFunction pm = sceneFunction(PointMass{});
  Eigen::VectorXd obs(4);
  obs << 0.2, -0.1, 0.1, 0.0;
  const auto s = pm(obs);
  REQUIRE(s);
  CHECK(!s->goal);
  REQUIRE(s->bodies.size() == 1);
  CHECK(s->bodies[0].center.isApprox(Eigen::Vector2d(0.2, -0.1)));

  const SceneFunction re = sceneFunction(Reacher{});
  obs << 0.0, 0.0, 0.0, 0.0;
  const auto r = re(obs);
  REQUIRE(r);
  CHECK(!r->goal);
  CHECK(r->links.size() == 2);
  CHECK(r->bodies.at(0).center.y() == Approx(0.0).margin(1e-12));  // arm stretched along +x
  CHECK(r->bodies.at(0).center.x() > 0.1);

  const SceneFunction br = sceneFunction(PointMassBarrier{});
  obs << 0.2, 0.2, 0.0, 0.0;
  REQUIRE(br(obs));
  CHECK(!br(obs)->walls.empty());
  CHECK(!pm(Eigen::VectorXd::Zero(3)));  // a wrong-sized observation: no scene
  CHECK(!noScenes()(obs));
}

TEST_CASE("textPlot: start, end and path land where the body went", "[human]") {
  const auto scenes = segmentScenes(line({-0.28, -0.28}, {0.28, 0.28}, 0), sceneFunction(PointMass{}));
  REQUIRE(scenes.size() == 8);
  const auto grid = textPlot(scenes, 20, 10);
  REQUIRE(grid.size() == 10);
  CHECK(grid.back().front() == 'S');    // lower left
  CHECK(grid.front().back() == 'E');    // upper right
  std::size_t dots = 0;
  for (const auto& row : grid) dots += static_cast<std::size_t>(std::count(row.begin(), row.end(), '.'));
  CHECK(dots >= 4);
  // A small motion is magnified: the path spans the plot and the zoom is marked.
  const auto small = textPlot(segmentScenes(line({0.0, 0.0}, {0.01, 0.01}, 0), sceneFunction(PointMass{})), 20, 10);
  CHECK_THAT(small[0], Contains("zoom x"));
  auto find = [&](char c) {
    for (std::size_t r = 0; r < small.size(); ++r)
      if (const auto col = small[r].find(c); col != std::string::npos) return std::pair<std::size_t, std::size_t>{r, col};
    return std::pair<std::size_t, std::size_t>{99, 99};
  };
  const auto [sr, sc] = find('S');
  const auto [er, ec] = find('E');
  CHECK((sr >= 7 && sr <= 9 && sc <= 4));    // 15% in from the lower-left corner
  CHECK((er >= 1 && er <= 2 && ec >= 15));   // 15% in from the upper-right corner
  const auto none = textPlot({}, 20, 5);
  CHECK_THAT(none[2], Contains("no drawing"));
  CHECK_THROWS_WITH(textPlot(scenes, 5, 10), Contains("width"));
  const std::string both = sideBySide(grid, grid);
  CHECK_THAT(both, Contains("1: left"));
  CHECK_THAT(both, Contains("2: right"));
}

TEST_CASE("TerminalTeacher: keys in, labels out, every answer logged before it is returned", "[human]") {
  const auto p = freshFile("terminal.jsonl");
  const auto q = queries(100, 4);
  std::string screen;
  const FeedbackSession fb = runTerminal(p, q, "x1\n2=s", &screen);
  CHECK(fb.labels == std::vector<Label>{Label::FirstPreferred, Label::SecondPreferred, Label::Equal, Label::Skipped});
  CHECK(!fb.stop);
  CHECK_THAT(screen, Contains("Session 1: comparison 1 of 4 | answered 0 of 12 in total"));
  CHECK_THAT(screen, Contains("comparison 4 of 4 | answered 3 of 12"));
  CHECK_THAT(screen, Contains("[q] stop"));
  HumanLabelLog log(p);
  CHECK(log.answeredCount() == 4);
  CHECK(log.find(0, 3) == Label::Skipped);

  // A restart with the same queries asks nothing (the input is empty) and returns the log's answers.
  std::string again;
  const FeedbackSession replay = runTerminal(p, q, "", &again);
  CHECK(replay.labels == fb.labels);
  CHECK(!replay.stop);
  CHECK_THAT(again, !Contains("Which is better"));
}

TEST_CASE("TerminalTeacher: q stops feedback for the run, also after a restart", "[human]") {
  const auto p = freshFile("terminal_stop.jsonl");
  const auto first = queries(100, 3);
  const FeedbackSession fb = runTerminal(p, first, "2q1");
  CHECK(fb.labels == std::vector<Label>{Label::SecondPreferred, Label::Skipped, Label::Skipped});
  CHECK(fb.stop);
  // The next session (after a restart) is not asked at all.
  const FeedbackSession next = runTerminal(p, queries(500, 2), "11");
  CHECK(next.labels == std::vector<Label>{Label::Skipped, Label::Skipped});
  CHECK(next.stop);
  HumanLabelLog log(p);
  CHECK(log.stopped());
  CHECK(log.answeredCount() == 1);
}

TEST_CASE("TerminalTeacher: the end of the input is no answer - a half-answered session resumes", "[human]") {
  const auto p = freshFile("terminal_eof.jsonl");
  const auto q = queries(100, 3);
  CHECK_THROWS_AS(runTerminal(p, q, "="), IoError);  // the terminal closed after one answer
  {
    HumanLabelLog log(p);
    CHECK(!log.stopped());
    CHECK(log.answeredCount() == 1);
  }
  std::string screen;
  const FeedbackSession rest = runTerminal(p, q, "12", &screen);
  CHECK(rest.labels == std::vector<Label>{Label::Equal, Label::FirstPreferred, Label::SecondPreferred});
  CHECK(!rest.stop);
  CHECK_THAT(screen, !Contains("comparison 1 of 3"));  // the answered one is not asked again
  CHECK_THAT(screen, Contains("comparison 2 of 3"));
  TerminalTeacherOptions bad;
  bad.inputFd = -1;
  CHECK_THROWS_WITH(TerminalTeacher(noScenes(), std::cout, bad), Contains("inputFd"));
}

TEST_CASE("TerminalTeacher: the task's target is drawn (G) when given, left out when hidden", "[human]") {
  const PointMass env;
  const std::optional<SceneCircle> target = taskTarget(env);  // the evaluation goal, upper left
  REQUIRE(target);
  REQUIRE(target->center.x() < -0.1);
  REQUIRE(target->center.y() > 0.1);
  // Two moves in the lower right, away from the target, so no mark of theirs covers it.
  const std::vector<Comparison> q = {{line({0.05, -0.25}, {0.25, -0.05}, 100), line({0.25, -0.25}, {0.05, -0.05}, 105)}};
  auto gs = [](const std::string& screen) { return std::count(screen.begin(), screen.end(), 'G'); };
  std::string shown, hidden;
  runTerminal(freshFile("terminal_target.jsonl"), q, "1", &shown, target);
  runTerminal(freshFile("terminal_no_target.jsonl"), q, "1", &hidden);
  CHECK_THAT(shown, Contains("G+ target"));
  CHECK(gs(shown) == 3);  // one in each plot, one in the legend
  CHECK_THAT(hidden, !Contains("target"));
  CHECK(gs(hidden) == 0);
  // Where: the plot cell of the goal in the (unzoomed) arena.
  const auto scenes = segmentScenes(q[0].first, sceneFunction(env));
  const auto plot = textPlot(scenes, 30, 15, target);
  CHECK_THAT(plot.front(), !Contains("zoom"));
  std::size_t row = 99, col = 99;
  for (std::size_t r = 0; r < plot.size(); ++r)
    if (const auto c = plot[r].find('G'); c != std::string::npos) row = r, col = c;
  REQUIRE(row < plot.size());
  const Eigen::Vector2d lo = scenes.front().lower, hi = scenes.front().upper;
  CHECK(std::abs((static_cast<double>(col) + 0.5) / 30 - (target->center.x() - lo.x()) / (hi.x() - lo.x())) <= 1.0 / 30);
  CHECK(std::abs((static_cast<double>(row) + 0.5) / 15 - (hi.y() - target->center.y()) / (hi.y() - lo.y())) <= 1.0 / 15);
  TerminalTeacherOptions bad;
  bad.target = SceneCircle{Eigen::Vector2d(std::nan(""), 0.0), 0.05, "goal"};
  CHECK_THROWS_WITH(TerminalTeacher(noScenes(), std::cout, bad), Contains("target"));
}
