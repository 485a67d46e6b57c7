// Tests of Algorithm 1's trainer: session accounting (budget, skips, order of sampling,
// labelling and updating), the SAC oracle path, PEBBLE's pre-exploration, metrics and label logs,
// resume after a kill, and the refusal of a resume with other arguments.
#include <catch2/catch.hpp>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <cmath>

#include <metapref/env.hpp>
#include <metapref/meta.hpp>
#include <metapref/query.hpp>
#include <metapref/teacher.hpp>
#include <metapref/trainer.hpp>

using namespace metapref;

namespace {

using SmallNet = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>;
using SmallModel = RewardModel<SmallNet>;

SmallModel smallModel() { return SmallModel(SmallNet({6, 16, 16, 1}), 2); }

rl::Sac<float>::Options smallSac() {
  rl::Sac<float>::Options o;
  o.hidden = {32, 32};
  o.batchSize = 32;
  return o;
}

// A teacher that records what it was asked, answers like the oracle but skips every third query.
struct RecordingTeacher {
  std::vector<std::size_t>* sessionSizes;
  std::vector<int>* events;  // 1 = labelSession called
  int counter = 0;
  FeedbackSession labelSession(std::span<const Comparison> q, Rng& rng) {
    sessionSizes->push_back(q.size());
    events->push_back(1);
    FeedbackSession s;
    ScriptedTeacher oracle;
    for (const Comparison& c : q) {
      REQUIRE(c.label == Label::Skipped);  // unlabelled when asked
      REQUIRE(c.first.hasRewards());
      s.labels.push_back(++counter % 3 == 0 ? Label::Skipped : oracle.label(c.first, c.second, rng));
    }
    return s;
  }
};

// An updater wrapper recording how many labels each update saw.
struct RecordingUpdater {
  using Model = SmallModel;
  ContinualAdam<SmallModel> inner;
  std::vector<std::size_t>* labelCounts;
  std::vector<int>* events;  // 2 = update called
  UpdateReport update(std::span<const Comparison> labels, Rng& rng) {
    labelCounts->push_back(labels.size());
    events->push_back(2);
    for (const Comparison& c : labels) REQUIRE(c.label != Label::Skipped);
    return inner.update(labels, rng);
  }
  const SmallModel::Vector& parameters() const { return inner.parameters(); }
  const SmallModel& model() const { return inner.model(); }
  void save(BinaryWriter& w) const { inner.save(w); }
  void load(BinaryReader& r) { inner.load(r); }
};

PreferenceRLOptions smallRun() {
  PreferenceRLOptions o;
  o.totalSteps = 700;
  o.warmupSteps = 100;
  o.sessionEvery = 150;
  o.perSession = 4;
  o.budget = 10;
  o.segmentLength = 10;
  o.evalEvery = 350;
  o.evalEpisodes = 1;
  o.checkpointEvery = 200;
  o.seed = 3;
  return o;
}

AnyEnvironment pointMassOn(const Task& goal) {
  AnyEnvironment env = makeEnvironment("point_mass");
  env.setTask(goal);
  return env;
}

std::filesystem::path freshDir(const std::string& name) {
  auto d = std::filesystem::temp_directory_path() / ("metapref_test_trainer_" + name);
  std::filesystem::remove_all(d);
  return d;
}

using Pebble = ContinualAdam<SmallModel>;
using Trainer = PreferenceRL<AnyEnvironment, Pebble, query::DisagreementSampler, ScriptedTeacher>;

Trainer makePebble(const std::filesystem::path& dir, std::uint64_t seed = 3, std::int64_t preExploration = 0,
                   std::string method = "") {
  Rng init(seed + 100);
  auto opts = smallRun();
  opts.seed = seed;
  opts.preExplorationSteps = preExploration;
  opts.stateEntropy.candidates = 256;
  opts.method = std::move(method);
  return Trainer(pointMassOn({-0.75, 0.8}), smallSac(),
                 Pebble::fromRandom(smallModel(), init, {.maxEpochs = 20}),
                 query::QuerySchedule<query::DisagreementSampler>(query::DisagreementSampler(query::PoolOptions{})), ScriptedTeacher{},
                 opts, dir);
}

std::vector<std::string> readLines(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::vector<std::string> out;
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

// The message of the E thrown by f ("(nothing thrown)" if none; another type escapes to Catch).
template <class E, class F>
std::string thrownMessage(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return "(nothing thrown)";
}

// A metrics.csv row without its last two columns (wall_seconds and the crc32 that covers it).
std::string withoutWallTime(const std::string& csvLine) {
  const std::string noCrc = csvLine.substr(0, csvLine.rfind(','));
  return noCrc.substr(0, noCrc.rfind(','));
}

}  // namespace

TEST_CASE("PreferenceRL: sessions, budget, skips and the order of sampling, labelling and updating", "[trainer]") {
  std::vector<std::size_t> sizes, counts;
  std::vector<int> events;
  Rng init(1);
  using T = PreferenceRL<AnyEnvironment, RecordingUpdater, query::UniformSampler, RecordingTeacher>;
  T trainer(pointMassOn({1.0, 0.0}), smallSac(),
            RecordingUpdater{Pebble::fromRandom(smallModel(), init, {.maxEpochs = 5}), &counts, &events},
            query::QuerySchedule<query::UniformSampler>{}, RecordingTeacher{&sizes, &events}, smallRun());
  const RunSummary s = trainer.run();
  // Sessions at steps 100, 250, 400 (the budget of 10 is then spent: 4 + 4 + 2).
  REQUIRE(sizes == std::vector<std::size_t>{4, 4, 2});
  CHECK(s.sessions == 3);
  CHECK(s.queriesAsked == 10);
  CHECK(s.queriesSkipped == 3);  // the 3rd, 6th and 9th answers
  CHECK(s.queriesLabelled == 7);
  CHECK(trainer.labels().size() == 7);
  // Each session: label, then update on every label so far.
  CHECK(events == std::vector<int>{1, 2, 1, 2, 1, 2});
  CHECK(counts == std::vector<std::size_t>{3, 6, 7});
  CHECK(s.envSteps == 700);
  CHECK(trainer.agent().updates() == 600);  // one per step after the warm-up
}

TEST_CASE("PreferenceRL: the SAC oracle asks nothing and logs evaluations", "[trainer]") {
  const auto dir = freshDir("sac");
  Trainer trainer(pointMassOn({-0.75, 0.8}), smallSac(), std::nullopt,
                  query::QuerySchedule<query::DisagreementSampler>(query::DisagreementSampler(query::PoolOptions{})), ScriptedTeacher{},
                  smallRun(), dir);
  const RunSummary s = trainer.run();
  CHECK(s.queriesAsked == 0);
  CHECK(s.sessions == 0);
  const auto lines = readLines(dir / "metrics.csv");
  REQUIRE(lines.size() == 3);  // header + evaluations at 350 and 700
  CHECK(lines[0] == MetricsRow::header());
  CHECK(lines[1].rfind("350,0,0,0,", 0) == 0);
  CHECK(lines[2].rfind("700,0,0,0,", 0) == 0);
  std::filesystem::remove_all(dir);
}

TEST_CASE("PreferenceRL: a run killed mid-way and restarted ends as an uninterrupted run", "[trainer][resume]") {
  const auto dirA = freshDir("resumeA"), dirB = freshDir("resumeB");
  Trainer a = makePebble(dirA);
  const RunSummary sa = a.run();
  {
    Trainer b = makePebble(dirB);
    b.stopAtStep(333);  // "killed" after the checkpoint at 300, before the evaluation at 350
    const RunSummary partial = b.run();
    CHECK(partial.stoppedEarly);
    CHECK(partial.envSteps == 333);
  }
  Trainer b2 = makePebble(dirB);
  const RunSummary sb = b2.run();
  CHECK(sb.resumed);
  CHECK(sb.envSteps == sa.envSteps);
  CHECK(sb.queriesAsked == sa.queriesAsked);
  CHECK(sb.queriesLabelled == sa.queriesLabelled);
  CHECK((b2.agent().actorParameters().array() == a.agent().actorParameters().array()).all());
  CHECK((b2.agent().criticParameters().array() == a.agent().criticParameters().array()).all());
  CHECK((b2.updater()->parameters().array() == a.updater()->parameters().array()).all());
  REQUIRE(b2.labels().size() == a.labels().size());
  for (std::size_t i = 0; i < a.labels().size(); ++i) {
    CHECK(b2.labels()[i].label == a.labels()[i].label);
    CHECK(b2.labels()[i].first.start == a.labels()[i].first.start);
  }
  const auto la = readLines(dirA / "metrics.csv"), lb = readLines(dirB / "metrics.csv");
  REQUIRE(la.size() == lb.size());  // no duplicated or missing rows
  for (std::size_t i = 1; i < la.size(); ++i) CHECK(withoutWallTime(la[i]) == withoutWallTime(lb[i]));
  CHECK(readLines(dirA / "labels.log") == readLines(dirB / "labels.log"));
  CHECK(readLines(dirA / "sessions.csv") == readLines(dirB / "sessions.csv"));
  std::filesystem::remove_all(dirA);
  std::filesystem::remove_all(dirB);
}

TEST_CASE("PreferenceRL: sessions.csv logs the reward model before and after each update and SAC's losses",
          "[trainer][logs]") {
  const auto dir = freshDir("sessions");
  Trainer t = makePebble(dir);
  const RunSummary s = t.run();
  const auto lines = readLines(dir / "sessions.csv");
  REQUIRE(s.sessions == 3);
  REQUIRE(lines.size() == 4);
  CHECK(lines[0] == SessionRow::header());
  std::vector<std::vector<double>> rows;
  for (std::size_t i = 1; i < lines.size(); ++i) {
    std::string payload;
    REQUIRE(verifyCheckedLine(lines[i], ',', payload));
    std::vector<double> v;
    std::stringstream ss(payload);
    for (std::string cell; std::getline(ss, cell, ',');) v.push_back(std::stod(cell));
    REQUIRE(v.size() == 16);
    rows.push_back(v);
  }
  const std::vector<double> steps{100, 250, 400}, asked{4, 8, 10};
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const auto& r = rows[i];
    CHECK(r[0] == static_cast<double>(i));
    CHECK(r[1] == steps[i]);
    CHECK(r[2] == asked[i]);
    CHECK(r[4] == 1.0);                   // updated
    CHECK(r[7] < r[5]);                   // Adam lowered the loss on the labels it trained on
    CHECK(r[8] >= 0.0);
    CHECK(r[8] <= 1.0);
    CHECK(r[9] >= 1.0);                   // epochs
    CHECK(r[12] == 0.0);                  // no Adam fallback in PEBBLE
    if (i == 0)
      CHECK(r[15] == 0.0);  // alpha: none before the first SAC update
    else
      CHECK(r[15] > 0.0);
    CHECK(std::isfinite(r[13]));
    CHECK(std::isfinite(r[14]));
  }
  CHECK(rows[0][13] == 0.0);  // the first session ends the warm-up: no SAC update yet
  CHECK(rows[1][13] > 0.0);
  CHECK(rows[2][11] == t.lastUpdate().finalAccuracy);
  CHECK(rows[2][9] == t.lastUpdate().epochs);
  std::filesystem::remove_all(dir);
}

TEST_CASE("PreferenceRL: answers in the label log are replayed, not asked again", "[trainer][resume]") {
  const auto dir = freshDir("replay");
  std::vector<std::size_t> sizes, counts;
  std::vector<int> events;
  auto make = [&](std::int64_t stopAt) {
    Rng init(1);
    auto o = smallRun();
    o.checkpointEvery = 0;  // checkpoints only after sessions
    using T = PreferenceRL<AnyEnvironment, RecordingUpdater, query::UniformSampler, RecordingTeacher>;
    T t(pointMassOn({1.0, 0.0}), smallSac(),
        RecordingUpdater{Pebble::fromRandom(smallModel(), init, {.maxEpochs = 5}), &counts, &events},
        query::QuerySchedule<query::UniformSampler>{}, RecordingTeacher{&sizes, &events}, o, dir);
    t.stopAtStep(stopAt);
    return t.run();
  };
  make(300);  // sessions at 100 and 250 answered; checkpoint after 250
  REQUIRE(sizes.size() == 2);
  // Simulate a crash after the session at 250 was answered but before its checkpoint: drop the
  // checkpoint back to the one after the first session by rerunning into a fresh folder copy.
  std::filesystem::remove(dir / "checkpoint.bin");
  sizes.clear();
  const RunSummary s = make(-1);
  // The sessions at 100 and 250 were in the log: the teacher is asked only at 400.
  CHECK(sizes == std::vector<std::size_t>{2});
  CHECK(s.queriesAsked == 10);
  std::filesystem::remove_all(dir);
}

TEST_CASE("PreferenceRL: a kill while a session is appended to labels.log asks again only that session, once",
          "[trainer][resume][logs]") {
  const auto dir = freshDir("tornappend");
  std::vector<std::size_t> sizes, counts;
  std::vector<int> events;
  auto make = [&](std::int64_t stopAt) {
    Rng init(1);
    auto o = smallRun();
    o.checkpointEvery = 0;
    using T = PreferenceRL<AnyEnvironment, RecordingUpdater, query::UniformSampler, RecordingTeacher>;
    T t(pointMassOn({1.0, 0.0}), smallSac(),
        RecordingUpdater{Pebble::fromRandom(smallModel(), init, {.maxEpochs = 5}), &counts, &events},
        query::QuerySchedule<query::UniformSampler>{}, RecordingTeacher{&sizes, &events}, o, dir);
    t.stopAtStep(stopAt);
    return t.run();
  };
  make(300);  // sessions at 100 and 250 answered and logged
  REQUIRE(sizes.size() == 2);
  // The kill came while the session at 250 was being appended (its line half written) and before
  // its checkpoint: the folder holds the checkpoint of step 100 and a torn last line.
  std::filesystem::remove(dir / "checkpoint.bin");
  make(101);  // the checkpoint after the first session (the log replays it, nothing is asked)
  REQUIRE(sizes.size() == 2);
  const std::string log = readFile(dir / "labels.log");
  const std::size_t lastLine = log.rfind('\n', log.size() - 2) + 1;
  {
    std::ofstream out(dir / "labels.log", std::ios::binary | std::ios::trunc);
    out << log.substr(0, lastLine + (log.size() - lastLine) / 2);
  }
  sizes.clear();
  const RunSummary s = make(-1);
  CHECK(sizes == std::vector<std::size_t>{4, 2});  // the torn session again, then the last one
  CHECK(s.queriesAsked == 10);
  const auto lines = readLines(dir / "labels.log");
  REQUIRE(lines.size() == 4);  // the header and one line per session, none twice
  for (std::size_t i = 1; i < lines.size(); ++i) CHECK(lines[i].rfind(std::to_string(i - 1) + " ", 0) == 0);
  CHECK(LabelLog(dir / "labels.log").size() == 10);
  std::filesystem::remove_all(dir);
}

TEST_CASE("PreferenceRL: with the noisy teacher, a resumed run replays the log and ends bit-identically",
          "[trainer][resume][noisy]") {
  using NoisyTrainer = PreferenceRL<AnyEnvironment, Pebble, query::DisagreementSampler, NoisyTeacher>;
  auto make = [](const std::filesystem::path& dir, std::int64_t checkpointEvery) {
    Rng init(103);
    auto o = smallRun();
    o.checkpointEvery = checkpointEvery;
    return NoisyTrainer(pointMassOn({-0.75, 0.8}), smallSac(), Pebble::fromRandom(smallModel(), init, {.maxEpochs = 20}),
                        query::QuerySchedule<query::DisagreementSampler>(query::DisagreementSampler(query::PoolOptions{})),
                        NoisyTeacher(NoisyTeacherOptions::preset("noisy")), o, dir);
  };
  const auto dirA = freshDir("noisyA"), dirB = freshDir("noisyB");
  NoisyTrainer a = make(dirA, 200);
  const RunSummary sa = a.run();
  SECTION("stopped after the first session, resumed from its checkpoint") {
    NoisyTrainer b = make(dirB, 200);
    b.stopAtStep(120);  // the session at 100 and its checkpoint
    CHECK(b.run().stoppedEarly);
  }
  SECTION("killed while the checkpoint after a session was written: the log replays the session") {
    {
      NoisyTrainer b = make(dirB, 200);
      b.stopAtStep(240);
      CHECK(b.run().stoppedEarly);
    }
    const std::string at200 = readFile(dirB / "checkpoint.bin");
    {
      NoisyTrainer b = make(dirB, 200);
      b.stopAtStep(300);  // the session at 250 answered and logged
      CHECK(b.run().stoppedEarly);
    }
    // Its checkpoint never landed: the one of step 200 is still there, with a stale temporary.
    writeFileAtomically(dirB / "checkpoint.bin", at200);
    writeFileAtomically(dirB / ".checkpoint.bin.tmp.AbC123", "half a checkpoint");
  }
  NoisyTrainer b2 = make(dirB, 200);
  const RunSummary sb = b2.run();
  CHECK(sb.resumed);
  CHECK(sb.queriesAsked == sa.queriesAsked);
  CHECK(sb.queriesLabelled == sa.queriesLabelled);
  CHECK(sb.finalEval.meanReturn == sa.finalEval.meanReturn);
  CHECK((b2.agent().actorParameters().array() == a.agent().actorParameters().array()).all());
  CHECK((b2.agent().criticParameters().array() == a.agent().criticParameters().array()).all());
  CHECK((b2.updater()->parameters().array() == a.updater()->parameters().array()).all());
  CHECK(readLines(dirA / "labels.log") == readLines(dirB / "labels.log"));
  CHECK(!std::filesystem::exists(dirB / ".checkpoint.bin.tmp.AbC123"));  // a stale temporary is removed
  // The noisy teacher drew from the run's stream (one value per answered pair, beta = 1).
  const LabelLog log(dirA / "labels.log");
  REQUIRE(log.find(0));
  CHECK(log.find(0)->draws == log.find(0)->answers.size());
  std::filesystem::remove_all(dirA);
  std::filesystem::remove_all(dirB);
}

namespace {

// Writes `text` as the whole content of `path`.
void writeText(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}

std::string readText(const std::filesystem::path& path) { return readFile(path); }

LabelLog::Session sessionOf(std::int64_t s, std::uint64_t draws, std::vector<LabelLog::Entry> answers) {
  return LabelLog::Session{.session = s, .draws = draws, .stop = false, .answers = std::move(answers)};
}

}  // namespace

TEST_CASE("LabelLog: sessions round-trip, one line each with its CRC-32", "[trainer][logs]") {
  const auto dir = freshDir("labellog");
  std::filesystem::create_directories(dir);
  const auto path = dir / "labels.log";
  {
    LabelLog log(path);
    log.append(sessionOf(0, 7, {{Label::SecondPreferred, 5, 9}, {Label::Skipped, 7, 11}}));
    log.append(LabelLog::Session{.session = 1, .draws = 0, .stop = true, .answers = {{Label::Equal, 3, 4}}});
    CHECK_THROWS_AS(log.append(sessionOf(1, 0, {})), InvalidArgument);  // never twice
  }
  const auto lines = readLines(path);
  REQUIRE(lines.size() == 3);
  CHECK(lines[0] == LabelLog::kHeader);
  std::string payload;
  CHECK(verifyCheckedLine(lines[1], ' ', payload));
  CHECK(payload == "0 7 0 2 1 5 9 3 7 11");
  LabelLog log(path);
  CHECK(log.sessions() == 2);
  CHECK(log.size() == 3);
  REQUIRE(log.find(0));
  CHECK(log.find(0)->draws == 7);
  CHECK(log.find(0)->answers[0].label == Label::SecondPreferred);
  CHECK(log.find(0)->answers[1].secondStart == 11);
  CHECK(log.find(0)->line == 2);
  REQUIRE(log.find(1));
  CHECK(log.find(1)->stop);
  CHECK(!log.find(2));
  std::filesystem::remove_all(dir);
}

TEST_CASE("LabelLog: a torn last line is cut with a warning, any other damage is refused naming file and line",
          "[trainer][logs]") {
  const auto dir = freshDir("labellog_damage");
  std::filesystem::create_directories(dir);
  const auto path = dir / "labels.log";
  {
    LabelLog log(path);
    log.append(sessionOf(0, 4, {{Label::SecondPreferred, 5, 9}, {Label::FirstPreferred, 7, 11}}));
    log.append(sessionOf(1, 2, {{Label::FirstPreferred, 13, 21}}));
  }
  const std::string intact = readText(path);
  const auto lines = readLines(path);
  std::vector<std::string> warnings;
  auto sink = [&](const std::string& w) { warnings.push_back(w); };
  using Catch::Matchers::Contains;
  SECTION("torn last line (a crash mid-append): cut, and the next append starts a fresh line") {
    writeText(path, intact + "2 0 0 1 1 4");
    LabelLog log(path, sink);
    CHECK(log.sessions() == 2);
    REQUIRE(warnings.size() == 1);
    CHECK_THAT(warnings[0], Contains("labels.log` line 4: torn last line"));
    CHECK(readText(path) == intact);
    log.append(sessionOf(2, 0, {{Label::Equal, 1, 4}}));
    CHECK(LabelLog(path).sessions() == 3);
  }
  SECTION("a lost final newline only: the line is kept and the newline written back") {
    writeText(path, intact.substr(0, intact.size() - 1));
    LabelLog log(path, sink);
    CHECK(log.sessions() == 2);
    CHECK(warnings.empty());
    CHECK(readText(path) == intact);
  }
  SECTION("a flipped label") {
    std::string bad = intact;
    const auto at = bad.find(lines[1]) + std::string("0 4 0 2 ").size();
    REQUIRE(bad[at] == '1');
    bad[at] = '0';
    writeText(path, bad);
    CHECK_THAT(thrownMessage<FormatError>([&] { LabelLog l(path, sink); }),
               Contains("labels.log` line 2: damaged (its CRC-32 does not match"));
  }
  SECTION("two lines joined (a lost newline in the middle)") {
    std::string bad = intact;
    bad.erase(bad.find('\n', bad.find(lines[1])), 1);
    writeText(path, bad);
    CHECK_THAT(thrownMessage<FormatError>([&] { LabelLog l(path, sink); }), Contains("labels.log` line 2: damaged"));
  }
  SECTION("a line torn in the middle of the file") {
    writeText(path, lines[0] + "\n" + lines[1].substr(0, 6) + "\n" + lines[2] + "\n");
    CHECK_THAT(thrownMessage<FormatError>([&] { LabelLog l(path, sink); }), Contains("labels.log` line 2: damaged"));
  }
  SECTION("a duplicated line") {
    writeText(path, intact + lines[2] + "\n");
    CHECK_THAT(thrownMessage<FormatError>([&] { LabelLog l(path, sink); }),
               Contains("line 4: session 1 is already logged on line 3"));
  }
  SECTION("a labels.log of the older format (one answer per line, no CRC)") {
    writeText(path, "0 0 1 5 9\n0 1 2 7 11\n");
    CHECK_THAT(thrownMessage<FormatError>([&] { LabelLog l(path, sink); }), Contains("labels.log` line 1: damaged"));
  }
  std::filesystem::remove_all(dir);
}

TEST_CASE("MetricsLog: every row carries its CRC-32; a torn last row is cut, other damage refused",
          "[trainer][logs]") {
  const auto dir = freshDir("metricslog");
  std::filesystem::create_directories(dir);
  const auto path = dir / "metrics.csv";
  auto row = [](std::int64_t step, double ret) {
    MetricsRow r;
    r.envSteps = step;
    r.eval.meanReturn = ret;
    return r;
  };
  {
    MetricsLog log(path);
    CHECK(log.append(row(100, -12.5)));
    CHECK(log.append(row(200, -3.25)));
    CHECK(!log.append(row(200, 1.0)));  // already logged
  }
  const std::string intact = readText(path);
  const auto lines = readLines(path);
  REQUIRE(lines.size() == 3);
  CHECK(lines[0] == MetricsRow::header());
  std::string payload;
  CHECK(verifyCheckedLine(lines[1], ',', payload));
  CHECK(payload == row(100, -12.5).csv());
  std::vector<std::string> warnings;
  auto sink = [&](const std::string& w) { warnings.push_back(w); };
  using Catch::Matchers::Contains;
  SECTION("intact: resumes after the last step") {
    CHECK(MetricsLog(path, sink).lastLoggedStep() == 200);
    CHECK(warnings.empty());
  }
  SECTION("a torn last row is cut, so that the next row is not glued onto it") {
    writeText(path, intact + "300,0,0,0,0,0,0,-1");
    MetricsLog log(path, sink);
    CHECK(log.lastLoggedStep() == 200);
    REQUIRE(warnings.size() == 1);
    CHECK_THAT(warnings[0], Contains("metrics.csv` line 4: torn last line"));
    CHECK(log.append(row(300, -1.0)));
    const auto after = readLines(path);
    REQUIRE(after.size() == 4);
    CHECK(verifyCheckedLine(after[3], ',', payload));
    CHECK(MetricsLog(path).lastLoggedStep() == 300);
  }
  SECTION("a changed step") {
    std::string bad = intact;
    bad.replace(bad.find("\n200,") + 1, 3, "900");
    writeText(path, bad);
    CHECK_THAT(thrownMessage<FormatError>([&] { MetricsLog l(path, sink); }),
               Contains("metrics.csv` line 3: damaged (its CRC-32 does not match"));
  }
  SECTION("a changed return") {
    std::string bad = intact;
    bad.replace(bad.find("-12.5"), 5, "+10.0");
    writeText(path, bad);
    CHECK_THAT(thrownMessage<FormatError>([&] { MetricsLog l(path, sink); }), Contains("metrics.csv` line 2: damaged"));
  }
  SECTION("two rows joined") {
    std::string bad = intact;
    bad.erase(bad.find('\n', bad.find(lines[1])), 1);
    writeText(path, bad);
    CHECK_THAT(thrownMessage<FormatError>([&] { MetricsLog l(path, sink); }), Contains("metrics.csv` line 2: damaged"));
  }
  SECTION("rows out of step order (each one intact)") {
    writeText(path, lines[0] + "\n" + lines[2] + "\n" + lines[1] + "\n");
    CHECK_THAT(thrownMessage<FormatError>([&] { MetricsLog l(path, sink); }),
               Contains("metrics.csv` line 3: env_steps, expected > 200 (rows in order), got 100"));
  }
  SECTION("the header of an older metapref (no crc32 column)") {
    writeText(path, "env_steps,queries_asked,queries_labelled,queries_skipped,teacher_agreement,reward_accuracy,"
                    "reward_epochs,eval_return,eval_success,eval_goal_distance,wall_seconds\n");
    CHECK_THAT(thrownMessage<FormatError>([&] { MetricsLog l(path, sink); }), Contains("metrics.csv` line 1: damaged"));
  }
  std::filesystem::remove_all(dir);
}

TEST_CASE("PreferenceRLOptions: bad options throw clear errors", "[trainer][errors]") {
  PreferenceRLOptions o;
  o.perSession = 0;
  CHECK_THROWS_WITH(o.validate(), Catch::Matchers::Contains("perSession, expected >= 1, got 0"));
  o = {};
  o.budget = -1;
  CHECK_THROWS_AS(o.validate(), InvalidArgument);
  // PEBBLE's pre-exploration.
  o = {};
  o.updatesAfterReset = -1;
  CHECK_THAT(thrownMessage<InvalidArgument>([&] { o.validate(); }),
             Catch::Matchers::Contains("updatesAfterReset, expected >= 0, got -1"));
  o.updatesAfterReset = 100;
  o.preExplorationSteps = -1;
  CHECK_THAT(thrownMessage<InvalidArgument>([&] { o.validate(); }),
             Catch::Matchers::Contains("preExplorationSteps, expected >= 0, got -1"));
  o = smallRun();  // T = 700, W = 100
  o.preExplorationSteps = 600;  // would end at the last step
  CHECK_THAT(thrownMessage<InvalidArgument>([&] { o.validate(); }),
             Catch::Matchers::Contains("preExplorationSteps, expected < totalSteps - warmupSteps"));
  o.preExplorationSteps = 599;
  CHECK_NOTHROW(o.validate());
  o.preExplorationSteps = 150;
  o.firstSessionAt = 200;  // a session inside the phase
  CHECK_THAT(thrownMessage<InvalidArgument>([&] { o.validate(); }),
             Catch::Matchers::Contains("firstSessionAt, expected -1 or >= warmupSteps + preExplorationSteps = 250"));
  o.firstSessionAt = 250;
  CHECK_NOTHROW(o.validate());
  o.stateEntropy.k = 0;
  CHECK_THAT(thrownMessage<InvalidArgument>([&] { o.validate(); }),
             Catch::Matchers::Contains("stateEntropy") && Catch::Matchers::Contains("k, expected >= 1, got 0"));
  o = {};
  o.method = std::string(300, 'x');
  CHECK_THAT(thrownMessage<InvalidArgument>([&] { o.validate(); }),
             Catch::Matchers::Contains("length of `method`, expected <= 256, got 300"));
  Rng init(1);
  // A reward model whose input width does not match the environment's.
  using BadNet = nn::Mlp<float, nn::LeakyReLU, nn::Tanh>;
  using BadModel = RewardModel<BadNet>;
  using T = PreferenceRL<AnyEnvironment, ContinualAdam<BadModel>, query::UniformSampler, ScriptedTeacher>;
  CHECK_THROWS_WITH(T(pointMassOn({1.0, 0.0}), smallSac(),
                      ContinualAdam<BadModel>::fromRandom(BadModel(BadNet({5, 4, 1}), 1), init), query::QuerySchedule<query::UniformSampler>{}, ScriptedTeacher{}, smallRun()),
                    Catch::Matchers::Contains("reward model input width (obs + action), expected 6, got 5"));
}

TEST_CASE("PreferenceRL: PEBBLE's pre-exploration trains on the state-entropy reward, then resets the critic once",
          "[trainer][pre-exploration]") {
  std::vector<std::size_t> sizes, counts;
  std::vector<int> events;
  std::vector<std::int64_t> sessionSteps;
  Rng init(1);
  auto o = smallRun();  // W = 100, T = 700, K = 150, M = 4, budget 10
  o.preExplorationSteps = 150;  // E = 250
  o.updatesAfterReset = 7;
  o.stateEntropy.candidates = 256;
  using T = PreferenceRL<AnyEnvironment, RecordingUpdater, query::UniformSampler, RecordingTeacher>;
  T trainer(pointMassOn({1.0, 0.0}), smallSac(),
            RecordingUpdater{Pebble::fromRandom(smallModel(), init, {.maxEpochs = 5}), &counts, &events},
            query::QuerySchedule<query::UniformSampler>{}, RecordingTeacher{&sizes, &events}, o);
  trainer.onProgress([&](const RunProgress& p) {
    if (p.event == "session") sessionSteps.push_back(p.envSteps);
  });
  const auto batch = static_cast<double>(smallSac().batchSize);
  // Mid-phase: every update so far drew its rewards from the entropy estimate (batch distances
  // each), no query was asked and the critic was not reset.
  trainer.stopAtStep(180);
  trainer.run();
  CHECK(trainer.agent().updates() == 80);
  CHECK(trainer.stateEntropy().statistics().count() == 80 * batch);
  CHECK(trainer.stateEntropy().statistics().standardDeviation() > 0.0);
  CHECK(!trainer.preExplorationDone());
  CHECK(trainer.agent().criticOptimizer().steps() == 80);
  CHECK(sizes.empty());
  trainer.stopAtStep(-1);
  const RunSummary s = trainer.run();
  // Exactly the 150 updates at steps 101 .. 250 used the intrinsic reward.
  CHECK(trainer.stateEntropy().statistics().count() == 150 * batch);
  CHECK(trainer.preExplorationDone());
  // One per step after the warm-up, and the 7 right after the reset.
  CHECK(trainer.agent().updates() == 607);
  CHECK(trainer.agent().actorOptimizer().steps() == 607);
  // One reset, after step 250's update: the critic optimiser counts only the 7 + 450 later steps.
  CHECK(trainer.agent().criticOptimizer().steps() == 457);
  // The first session comes at the end of the phase; the accounting is unchanged.
  CHECK(sessionSteps == std::vector<std::int64_t>{250, 400, 550});
  CHECK(sizes == std::vector<std::size_t>{4, 4, 2});
  CHECK(events == std::vector<int>{1, 2, 1, 2, 1, 2});
  CHECK(counts == std::vector<std::size_t>{3, 6, 7});
  CHECK(s.queriesAsked == 10);
  CHECK(s.queriesSkipped == 3);
  CHECK(s.queriesLabelled == 7);
}

TEST_CASE("PreferenceRL: a run killed during or right after the pre-exploration resumes bit-identically",
          "[trainer][pre-exploration][resume]") {
  const auto dirA = freshDir("preA"), dirB = freshDir("preB");
  std::int64_t stopAt = 0, checkpointAt = 0;
  SECTION("killed mid-phase") {
    stopAt = 233;  // checkpoint at 200, inside the phase (steps 101 .. 250)
    checkpointAt = 200;
  }
  SECTION("killed just after the critic reset") {
    stopAt = 251;  // the checkpoint after the first session at 250 follows the reset
    checkpointAt = 250;
  }
  Trainer a = makePebble(dirA, 3, 150);
  const RunSummary sa = a.run();
  {
    Trainer b = makePebble(dirB, 3, 150);
    b.stopAtStep(stopAt);
    CHECK(b.run().stoppedEarly);
  }
  Trainer b2 = makePebble(dirB, 3, 150);
  b2.stopAtStep(checkpointAt);  // returns at once: the loaded state is the checkpoint's
  b2.run();
  CHECK(b2.step() == checkpointAt);
  CHECK(b2.preExplorationDone() == (checkpointAt >= 250));
  CHECK(b2.stateEntropy().statistics().count() ==
        static_cast<double>((checkpointAt - 100) * smallSac().batchSize));
  b2.stopAtStep(-1);
  const RunSummary sb = b2.run();
  CHECK(sb.resumed);
  CHECK(sb.envSteps == sa.envSteps);
  CHECK(sb.queriesAsked == sa.queriesAsked);
  CHECK(sb.queriesLabelled == sa.queriesLabelled);
  CHECK(b2.preExplorationDone());
  CHECK(b2.stateEntropy().statistics().count() == a.stateEntropy().statistics().count());
  CHECK(b2.stateEntropy().statistics().mean() == a.stateEntropy().statistics().mean());
  CHECK(b2.stateEntropy().statistics().variance() == a.stateEntropy().statistics().variance());
  CHECK(b2.agent().criticOptimizer().steps() == a.agent().criticOptimizer().steps());
  CHECK((b2.agent().actorParameters().array() == a.agent().actorParameters().array()).all());
  CHECK((b2.agent().criticParameters().array() == a.agent().criticParameters().array()).all());
  CHECK((b2.agent().targetParameters().array() == a.agent().targetParameters().array()).all());
  CHECK((b2.updater()->parameters().array() == a.updater()->parameters().array()).all());
  const auto la = readLines(dirA / "metrics.csv"), lb = readLines(dirB / "metrics.csv");
  REQUIRE(la.size() == lb.size());
  for (std::size_t i = 1; i < la.size(); ++i) CHECK(withoutWallTime(la[i]) == withoutWallTime(lb[i]));
  CHECK(readLines(dirA / "labels.log") == readLines(dirB / "labels.log"));
  std::filesystem::remove_all(dirA);
  std::filesystem::remove_all(dirB);
}

TEST_CASE("PreferenceRL: a resume with another method, updater, environment or pre-exploration is refused",
          "[trainer][resume][errors]") {
  const auto dir = freshDir("identity");
  {
    Trainer t = makePebble(dir, 3, 0, "pebble");
    t.stopAtStep(250);  // checkpoint at 200
    t.run();
  }
  REQUIRE(std::filesystem::exists(dir / "checkpoint.bin"));
  using Catch::Matchers::Contains;
  SECTION("method") {
    Trainer t = makePebble(dir, 3, 0, "init");  // the same updater type from another start
    CHECK_THAT(thrownMessage<InvalidArgument>([&] { t.run(); }),
               Contains("holds a run with other arguments: method, expected pebble, got init"));
  }
  SECTION("updater kind (the SAC oracle)") {
    auto o = smallRun();
    o.method = "pebble";
    Trainer t(pointMassOn({-0.75, 0.8}), smallSac(), std::nullopt,
              query::QuerySchedule<query::DisagreementSampler>(query::DisagreementSampler(query::PoolOptions{})),
              ScriptedTeacher{}, o, dir);
    CHECK_THAT(thrownMessage<InvalidArgument>([&] { t.run(); }),
               Contains("updater, expected continual_adam, got none"));
  }
  SECTION("pre-exploration") {
    Trainer t = makePebble(dir, 3, 100, "pebble");
    CHECK_THAT(thrownMessage<InvalidArgument>([&] { t.run(); }), Contains("preExplorationSteps, expected 0, got 100"));
  }
  SECTION("seed") {
    Trainer t = makePebble(dir, 4, 0, "pebble");
    CHECK_THAT(thrownMessage<InvalidArgument>([&] { t.run(); }), Contains("seed, expected 3, got 4"));
  }
  SECTION("environment and task") {
    Rng init(103);
    AnyEnvironment reacher = makeEnvironment("reacher");  // same widths as the point mass
    Trainer t(reacher, smallSac(), Pebble::fromRandom(smallModel(), init, {.maxEpochs = 20}),
              query::QuerySchedule<query::DisagreementSampler>(query::DisagreementSampler(query::PoolOptions{})),
              ScriptedTeacher{}, [] {
                auto o = smallRun();
                o.method = "pebble";
                o.stateEntropy.candidates = 256;
                return o;
              }(), dir);
    CHECK_THAT(thrownMessage<InvalidArgument>([&] { t.run(); }),
               Contains("environment, expected point_mass, got reacher"));
    Trainer u(pointMassOn({1.0, 0.0}), smallSac(), Pebble::fromRandom(smallModel(), init, {.maxEpochs = 20}),
              query::QuerySchedule<query::DisagreementSampler>(query::DisagreementSampler(query::PoolOptions{})),
              ScriptedTeacher{}, [] {
                auto o = smallRun();
                o.method = "pebble";
                o.stateEntropy.candidates = 256;
                return o;
              }(), dir);
    CHECK_THAT(thrownMessage<InvalidArgument>([&] { u.run(); }), Contains("other arguments: task"));
  }
  SECTION("a version-1 checkpoint") {
    std::string bytes = readFile(dir / "checkpoint.bin");
    const std::uint32_t v1 = 1;
    std::memcpy(bytes.data() + 4, &v1, sizeof v1);
    bytes.resize(bytes.size() - 4);
    const std::uint32_t crc = detail::crc32(bytes.data(), bytes.size());
    bytes.append(reinterpret_cast<const char*>(&crc), sizeof crc);
    writeFileAtomically(dir / "checkpoint.bin", bytes);
    Trainer t = makePebble(dir, 3, 0, "pebble");
    CHECK_THAT(thrownMessage<FormatError>([&] { t.run(); }),
               Contains("format version") && Contains("expected 3, got 1"));
  }
  SECTION("the same arguments resume") {
    Trainer t = makePebble(dir, 3, 0, "pebble");
    CHECK(t.run().resumed);
  }
  std::filesystem::remove_all(dir);
}
