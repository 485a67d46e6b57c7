// Tests of the offline data: collection, episode boundaries, segment sampling, the dataset file,
// artificial comparisons and the comparison file.
#include <catch2/catch.hpp>

#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <unistd.h>
#include <vector>

#include <metapref/data.hpp>
#include <metapref/env.hpp>
#include <metapref/teacher.hpp>

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

// A dataset with hand-made episode lengths; reward of transition t is t.
TaskData handMade(const std::vector<int>& lengths, bool lastTerminated = false) {
  int n = 0;
  for (int l : lengths) n += l;
  TaskData d;
  d.task = {0.5, -0.5};
  d.resize(n, 4, 2);
  int t = 0;
  for (std::size_t e = 0; e < lengths.size(); ++e)
    for (int i = 0; i < lengths[e]; ++i, ++t) {
      d.observations.row(t).setConstant(t);
      d.nextObservations.row(t).setConstant(t + 1);
      d.actions.row(t).setConstant(-t);
      d.rewards(t) = t;
      if (i + 1 == lengths[e]) (lastTerminated && e % 2 ? d.terminated : d.truncated)[std::size_t(t)] = 1;
    }
  return d;
}

struct TempDir {
  std::filesystem::path path;
  TempDir() {
    path = std::filesystem::temp_directory_path() /
           ("metapref_test_data_" + std::to_string(::getpid()) + "_" + std::to_string(Catch::rngSeed()));
    std::filesystem::create_directories(path);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
};

TransitionDataset smallDataset(std::uint64_t seed, std::int64_t steps = 3000) {
  CollectOptions o;
  o.stepsPerTask = steps;
  o.uniformWeight = 1;
  o.scriptedWeight = 1;
  o.crossTaskWeight = 1;
  Rng rng(seed);
  const TaskFamily f = PointMass::taskFamily();
  return collectDataset(PointMass(), {f.train[0], f.train[1], f.evaluation}, o, rng);
}

void writeBytes(const std::filesystem::path& p, const std::string& b) { writeFileAtomically(p, b); }

// Rewrites the trailing checksum so that only the intended damage remains.
std::string resealed(std::string b) {
  const std::uint32_t c = detail::crc32(b.data(), b.size() - 4);
  std::memcpy(b.data() + b.size() - 4, &c, 4);
  return b;
}

}  // namespace

TEST_CASE("collectDataset: sizes as requested, transitions chain within episodes", "[data]") {
  const TransitionDataset ds = smallDataset(Catch::rngSeed());
  REQUIRE(ds.taskCount() == 3);
  CHECK(ds.envName() == "point_mass");
  CHECK(ds.observationDim() == 4);
  CHECK(ds.actionDim() == 2);
  CHECK(ds.transitionCount() == 9000);
  CHECK(ds.tasks()[2] == PointMass::taskFamily().evaluation);
  PointMass env;
  for (std::size_t k = 0; k < ds.taskCount(); ++k) {
    const TaskData& d = ds.taskData(k);
    REQUIRE(d.size() == 3000);
    env.setTask(d.task);
    const auto eps = d.episodes();
    REQUIRE_FALSE(eps.empty());
    CHECK(eps.back().second == d.size());
    int terminations = 0;
    for (const auto& [b, e] : eps) {
      REQUIRE(e - b <= 1000);
      for (Eigen::Index t = b; t + 1 < e; ++t) REQUIRE(d.nextObservations.row(t) == d.observations.row(t + 1));
      REQUIRE(d.observations.row(b).tail<2>().isZero());  // resets start at rest
      const auto last = static_cast<std::size_t>(e - 1);
      if (d.terminated[last]) {
        ++terminations;
        const Eigen::Vector2d p = d.nextObservations.row(e - 1).head<2>().transpose();
        REQUIRE((p - env.goal()).norm() <= 0.015);
        REQUIRE(d.rewards(e - 1) >= -0.015 - 0.1);
      }
    }
    CHECK(terminations > 0);  // the scripted episodes reach the goal
    CHECK((d.actions.array().abs() <= 1.0).all());
  }
}

TEST_CASE("collectDataset: stored rewards are the environment's, replayed from the data",
          "[data]") {
  const TransitionDataset ds = smallDataset(3, 1200);
  const TaskData& d = ds.taskData(1);
  PointMass env;
  env.setTask(d.task);
  const auto eps = d.episodes();
  const auto [b, e] = eps.front();
  Eigen::VectorXd s(5);
  s << d.observations.row(b).transpose(), 0;
  env.setState(s);
  for (Eigen::Index t = b; t < e; ++t) {
    const StepResult r = env.step(d.actions.row(t).transpose());
    REQUIRE(r.reward == d.rewards(t));
    REQUIRE(r.observation == d.nextObservations.row(t).transpose());
    if (t + 1 < e) REQUIRE_FALSE(r.done());
  }
}

TEST_CASE("collectDataset: deterministic in the seed, independent of threads", "[data]") {
  CollectOptions o;
  o.stepsPerTask = 700;
  o.scriptedWeight = 1;
  const TaskFamily f = Reacher::taskFamily();
  Rng a(9), b(9), c(10);
  const TransitionDataset x = collectDataset(Reacher(), f.train, o, a);
  o.threads = 2;
  const TransitionDataset y = collectDataset(Reacher(), f.train, o, b);
  const TransitionDataset z = collectDataset(Reacher(), f.train, o, c);
  CHECK(x == y);
  CHECK_FALSE(x == z);
  CHECK(x.taskCount() == 12);
  // The budget cut the last episode: marked truncated.
  CHECK(x.taskData(0).truncated.back() == 1);
  CHECK(x.taskData(0).episodes().size() == 2);  // 500 + 200
}

TEST_CASE("collectTask: the behaviour mixture selects the policies", "[data]") {
  PointMass env;
  const TaskFamily f = PointMass::taskFamily();
  Rng rng(Catch::rngSeed());
  SECTION("scripted only: every episode reaches its own goal") {
    CollectOptions o;
    o.stepsPerTask = 4000;
    o.uniformWeight = 0;
    o.scriptedWeight = 1;
    o.actionNoise = 0.1;
    const TaskData d = collectTask(env, f.train[0], f.train, o, rng);
    for (const auto& [b, e] : d.episodes())
      if (e < d.size()) REQUIRE(d.terminated[static_cast<std::size_t>(e - 1)] == 1);
  }
  SECTION("cross-task only: never reaches its own goal, ends near other goals") {
    CollectOptions o;
    o.stepsPerTask = 5000;
    o.uniformWeight = 0;
    o.crossTaskWeight = 1;
    o.actionNoise = 0.0;
    const TaskData d = collectTask(env, f.train[0], f.train, o, rng);
    for (std::size_t t = 0; t < d.terminated.size(); ++t) REQUIRE(d.terminated[t] == 0);
    const auto eps = d.episodes();
    REQUIRE(eps.size() == 5);
    for (const auto& [b, e] : eps) {
      const Eigen::Vector2d p = d.nextObservations.row(e - 1).head<2>().transpose();
      double nearest = 1e9;
      for (const Task& t : f.train) nearest = std::min(nearest, (p - 0.27 * Eigen::Vector2d(t[0], t[1])).norm());
      CHECK(nearest < 0.01);
    }
  }
  SECTION("uniform only: actions spread over the box") {
    CollectOptions o;
    o.stepsPerTask = 2000;
    const TaskData d = collectTask(env, f.train[0], f.train, o, rng);
    CHECK(d.actions.col(0).mean() == Approx(0.0).margin(0.07));
    CHECK(d.actions.col(1).array().square().mean() == Approx(1.0 / 3).epsilon(0.08));
  }
  CollectOptions bad;
  bad.uniformWeight = 0;
  CHECK_THROWS_WITH(bad.validate(), Contains("sum of the policy weights"));
}

TEST_CASE("SegmentSampler: uniform over the starts that stay in one episode", "[data]") {
  // Episodes of 3, 12, 10, 25 steps; k = 10: valid starts 0 + 3 + 1 + 16 = 20.
  TransitionDataset ds("hand", 4, 2);
  ds.addTask(handMade({3, 12, 10, 25}, true));
  const SegmentSampler s = ds.sampler(0, 10);
  REQUIRE(s.count() == 20);
  std::vector<Eigen::Index> valid;
  for (int i = 0; i < 20; ++i) valid.push_back(s.start(i));
  CHECK(valid == std::vector<Eigen::Index>{3, 4, 5, 15, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35,
                                           36, 37, 38, 39, 40});
  Rng rng(Catch::rngSeed());
  std::map<Eigen::Index, int> hits;
  const int n = 40000;
  for (int i = 0; i < n; ++i) ++hits[s.sample(rng)];
  REQUIRE(hits.size() == 20);
  double chi2 = 0;
  for (const auto& [start, c] : hits) {
    REQUIRE(std::find(valid.begin(), valid.end(), start) != valid.end());
    chi2 += (c - n / 20.0) * (c - n / 20.0) / (n / 20.0);
  }
  CHECK(chi2 < 43.8);  // chi^2(19) at p = 0.001
  CHECK(ds.sampler(0, 26).count() == 0);
  CHECK_THROWS_WITH(ds.sampler(0, 26).sample(rng), Contains("valid start"));
}

TEST_CASE("Segments: never cross an episode end; content, task and start filled", "[data]") {
  const TransitionDataset ds = smallDataset(Catch::rngSeed() + 1);
  Rng rng(Catch::rngSeed());
  for (std::size_t k = 0; k < ds.taskCount(); ++k) {
    const TaskData& d = ds.taskData(k);
    for (const Segment& s : ds.sampleSegments(k, 10, 500, rng)) {
      REQUIRE(s.length() == 10);
      REQUIRE(s.task == static_cast<std::int64_t>(k));
      REQUIRE(s.hasRewards());
      for (Eigen::Index t = s.start; t < s.start + 9; ++t) REQUIRE_FALSE(d.endsEpisode(t));
      REQUIRE(s.observations == d.observations.middleRows(s.start, 10));
      REQUIRE(s.actions == d.actions.middleRows(s.start, 10));
      REQUIRE(s.rewards == d.rewards.segment(s.start, 10));
      s.validate("test");
    }
  }
  TransitionDataset hand("hand", 4, 2);
  hand.addTask(handMade({3, 12}));
  CHECK_THROWS_WITH(hand.segment(0, 2, 10), Contains("to stay in one episode"));
  CHECK_THROWS_AS(hand.segment(0, 10, 10), InvalidArgument);
  CHECK_THROWS_AS(hand.segment(1, 0, 1), InvalidArgument);
  CHECK(hand.segment(0, 3, 12).rewards(11) == 14.0);
}

TEST_CASE("TransitionDataset: addTask validates the parts", "[data]") {
  TransitionDataset ds("hand", 4, 2);
  TaskData d = handMade({5});
  d.truncated.back() = 0;
  CHECK_THROWS_WITH(ds.addTask(d), Contains("the last transition"));
  d = handMade({5});
  d.terminated.back() = 1;
  CHECK_THROWS_WITH(ds.addTask(d), Contains("at most one of terminated/truncated"));
  d = handMade({5});
  d.rewards(2) = std::nan("");
  CHECK_THROWS_AS(ds.addTask(d), NonFiniteError);
  d = handMade({5});
  d.actions.resize(5, 3);
  CHECK_THROWS_AS(ds.addTask(d), DimensionError);
}

TEST_CASE("TransitionDataset: save/load round trip is exact", "[data]") {
  TempDir dir;
  const TransitionDataset ds = smallDataset(Catch::rngSeed(), 1500);
  const auto path = dir.path / "data.mpds";
  ds.save(path);
  const TransitionDataset back = TransitionDataset::load(path);
  CHECK(back == ds);
  CHECK(back.checksum() == ds.checksum());
  CHECK(back.taskData(2).task == ds.taskData(2).task);
  // Layout spot check: the first observation row sits right after the header of task 0.
  const std::string bytes = readFile(path);
  const std::size_t header = 8 + 4 + 4 + 10 + 12;  // magic, version, "point_mass", dims, count
  const std::size_t obs0 = header + 4 + 16 + 8;     // task (2 params), N
  double x0;
  std::memcpy(&x0, bytes.data() + obs0, 8);
  CHECK(x0 == ds.taskData(0).observations(0, 0));
  std::memcpy(&x0, bytes.data() + obs0 + 8, 8);
  CHECK(x0 == ds.taskData(0).observations(0, 1));  // row-major
  CHECK(bytes.size() == header + 3 * (4 + 16 + 8 + 1500 * (11 * 8 + 1)) + 4);
}

TEST_CASE("TransitionDataset: damaged files throw FormatError with a clear message", "[data]") {
  TempDir dir;
  TransitionDataset ds("hand", 4, 2);
  ds.addTask(handMade({3, 12, 10}));
  ds.addTask(handMade({7}));
  const std::string good = ds.serialize();
  const auto path = dir.path / "bad.mpds";
  auto loadBytes = [&](const std::string& b) {
    writeBytes(path, b);
    return TransitionDataset::load(path);
  };
  SECTION("truncated at any length") {
    for (std::size_t n : {std::size_t{0}, std::size_t{3}, std::size_t{12}, good.size() / 2, good.size() - 1})
      CHECK_THROWS_AS(loadBytes(good.substr(0, n)), FormatError);
    CHECK_THROWS_WITH(loadBytes(good.substr(0, good.size() - 9)), Contains("checksum mismatch"));
  }
  SECTION("a flipped bit anywhere") {
    for (std::size_t pos : {std::size_t{0}, std::size_t{9}, std::size_t{40}, good.size() / 2, good.size() - 2}) {
      std::string b = good;
      b[pos] = static_cast<char>(b[pos] ^ 0x10);
      CHECK_THROWS_WITH(loadBytes(b), Contains("checksum mismatch (the file is damaged)") &&
                                          Contains(path.string()));
    }
  }
  SECTION("wrong magic, version, counts or flags with a valid checksum") {
    std::string b = good;
    b[0] = 'X';
    CHECK_THROWS_WITH(loadBytes(resealed(b)), Contains("magic"));
    b = good;
    b[8] = 2;
    CHECK_THROWS_WITH(loadBytes(resealed(b)), Contains("format version, expected 1, got 2"));
    b = good;
    // header: magic 8, version 4, "hand" 4 + 4, dims and count 12 = 32; task 0: 4 + 16; N at 52
    b[52] = 0x7f;  // N of task 0 made huge
    b[59] = 0x7f;
    CHECK_THROWS_WITH(loadBytes(resealed(b)), Contains("transition count of task 0"));
    b = good;
    const std::size_t flags0 = 60 + 25 * 11 * 8;  // after N and 25 rows of 11 doubles
    b[flags0] = 3;
    CHECK_THROWS_WITH(loadBytes(resealed(b)), Contains("episode flags of task 0 at transition 0"));
    b = good;
    b[flags0 + 2] = 0;  // the first episode no longer ends: still consistent (merges episodes)
    CHECK_NOTHROW(loadBytes(resealed(b)));
    b = good;
    b[flags0 + 24] = 0;  // the last transition no longer ends an episode
    CHECK_THROWS_WITH(loadBytes(resealed(b)), Contains("inconsistent task 0"));
    b = good;
    b.insert(b.size() - 4, "xy");
    CHECK_THROWS_WITH(loadBytes(resealed(b)), Contains("trailing bytes"));
  }
  SECTION("a missing file is an IoError, not a FormatError") {
    try {
      TransitionDataset::load(dir.path / "missing.mpds");
      FAIL("no throw");
    } catch (const FormatError&) {
      FAIL("FormatError");
    } catch (const IoError& e) {
      CHECK_THAT(e.what(), Contains("cannot open"));
    }
  }
}

TEST_CASE("makeComparisons: count, segment length and oracle labels", "[data]") {
  const TransitionDataset ds = smallDataset(Catch::rngSeed(), 2000);
  Rng rng(Catch::rngSeed());
  ComparisonOptions o;
  o.perTask = 400;
  o.segmentLength = 10;
  SECTION("discounted oracle (0.99, the authors')") {
    ScriptedTeacher oracle;
    const auto all = makeAllComparisons(ds, o, oracle, rng);
    REQUIRE(all.size() == 3);
    for (std::size_t k = 0; k < 3; ++k) {
      REQUIRE(all[k].size() == 400);
      int second = 0;
      for (const Comparison& c : all[k]) {
        REQUIRE(c.first.length() == 10);
        REQUIRE(c.second.task == static_cast<std::int64_t>(k));
        double r1 = 0, r2 = 0, g = 1;
        for (int t = 0; t < 10; ++t, g *= 0.99) {
          r1 += g * c.first.rewards(t);
          r2 += g * c.second.rewards(t);
        }
        REQUIRE(c.label == (r1 < r2 ? Label::SecondPreferred : Label::FirstPreferred));
        second += c.label == Label::SecondPreferred;
      }
      CHECK(second > 120);  // both answers occur (about half each)
      CHECK(second < 280);
    }
  }
  SECTION("undiscounted (B-Pref) option") {
    ScriptedTeacher bp({.discount = 1.0});
    for (const Comparison& c : makeComparisons(ds, 1, o, bp, rng))
      REQUIRE(c.label == (c.first.rewards.sum() < c.second.rewards.sum() ? Label::SecondPreferred
                                                                         : Label::FirstPreferred));
  }
  SECTION("skipped pairs can be dropped") {
    struct SkipEveryOther {  // a pair teacher: skip, decide, skip, decide, ...
      int n = 0;
      Label label(const Segment&, const Segment&, Rng&) {
        return n++ % 2 ? Label::FirstPreferred : Label::Skipped;
      }
    } skipper;
    o.dropSkipped = false;
    const auto kept = makeComparisons(ds, 0, o, skipper, rng);
    CHECK(std::count_if(kept.begin(), kept.end(),
                        [](const Comparison& c) { return c.label == Label::Skipped; }) == 200);
    o.dropSkipped = true;
    const auto dropped = makeComparisons(ds, 0, o, skipper, rng);
    CHECK(dropped.size() == 200);
    for (const Comparison& c : dropped) CHECK(c.label == Label::FirstPreferred);
  }
}

TEST_CASE("ComparisonSet: save/load/materialize round trip; damage and mismatches throw",
          "[data]") {
  TempDir dir;
  const TransitionDataset ds = smallDataset(Catch::rngSeed(), 1000);
  Rng rng(4);
  ScriptedTeacher oracle;
  ComparisonOptions o;
  o.perTask = 50;
  const auto all = makeAllComparisons(ds, o, oracle, rng);
  const ComparisonSet set = ComparisonSet::fromComparisons(ds, all, 10);
  CHECK(set.size() == 150);
  const auto path = dir.path / "cmp.mpcmp";
  set.save(path);
  const ComparisonSet back = ComparisonSet::load(path);
  CHECK(back == set);
  const auto again = back.materializeAll(ds);
  REQUIRE(again.size() == 3);
  for (std::size_t k = 0; k < 3; ++k)
    for (std::size_t i = 0; i < 50; ++i) {
      REQUIRE(again[k][i].label == all[k][i].label);
      REQUIRE(again[k][i].first.observations == all[k][i].first.observations);
      REQUIRE(again[k][i].second.rewards == all[k][i].second.rewards);
    }
  const TransitionDataset other = smallDataset(Catch::rngSeed() + 7, 1000);
  CHECK_THROWS_WITH(back.materializeAll(other), Contains("dataset checksum"));
  std::string b = readFile(path);
  b[b.size() / 2] = static_cast<char>(b[b.size() / 2] ^ 1);
  writeBytes(path, b);
  CHECK_THROWS_AS(ComparisonSet::load(path), FormatError);
  b = set.serialize();
  b[b.size() - 5] = 9;  // last record's label
  writeBytes(path, resealed(b));
  CHECK_THROWS_WITH(ComparisonSet::load(path), Contains("label in 0..3"));
}

TEST_CASE("Paper-scale data: every family, 25000 steps and 4000 comparisons per task",
          "[data][.slow]") {
  for (const std::string& name : EnvironmentRegistry::builtin().names()) {
    const TaskFamily f = makeTaskFamily(name);
    CollectOptions o;
    o.threads = 2;
    Rng rng(Catch::rngSeed());
    const TransitionDataset ds = collectDataset(makeEnvironment(name), f.all(), o, rng);
    CHECK(ds.transitionCount() == 25000 * static_cast<Eigen::Index>(f.all().size()));
    ScriptedTeacher oracle;
    const auto all = makeAllComparisons(ds, ComparisonOptions{}, oracle, rng);
    for (const auto& list : all) {
      REQUIRE(list.size() == 4000);
      const auto second = std::count_if(list.begin(), list.end(), [](const Comparison& c) {
        return c.label == Label::SecondPreferred;
      });
      CHECK(std::abs(double(second) / 4000 - 0.5) < 0.05);  // random pairs: about half each way
    }
  }
}

TEST_CASE("runEpisode: return, length and flags of one episode", "[data]") {
  Rng rng(Catch::rngSeed());
  PointMass env;
  env.setTask({1.0, 1.0});
  const EpisodeSummary expert = runEpisode(
      env, [](const PointMass& e, const Observation&, Rng&) { return e.scriptedAction(e.task()); }, rng);
  CHECK(expert.terminated);
  CHECK(expert.success);
  CHECK(expert.finalGoalDistance <= 0.015);
  CHECK(expert.steps < 1000);
  const EpisodeSummary idle = runEpisode(
      env, [](const PointMass&, const Observation&, Rng&) { return Eigen::VectorXd::Zero(2); }, rng);
  CHECK(idle.truncated);
  CHECK(idle.steps == 1000);
  CHECK(idle.totalReward == Approx(-1000 * idle.finalGoalDistance).epsilon(1e-12));  // at rest
}

TEST_CASE("npy: the header is NumPy's format 1.0 and a round trip is exact", "[data][npy]") {
  const std::vector<double> v{1.5, -2.0, 3.25, 0.0, 1e-300, -7.0};
  const std::string b = npy::encode(v.data(), {2, 3});
  // The magic, version 1.0, the header length, the dict; the data at a multiple of 64 bytes.
  REQUIRE(b.substr(0, 8) == std::string("\x93NUMPY\x01\x00", 8));
  const std::size_t len = static_cast<unsigned char>(b[8]) | (std::size_t{static_cast<unsigned char>(b[9])} << 8);
  CHECK((10 + len) % 64 == 0);
  const std::string dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }";
  CHECK(b.substr(10, dict.size()) == dict);
  CHECK(b.find_first_not_of(' ', 10 + dict.size()) == 10 + len - 1);  // spaces, then '\n'

  CHECK(b[10 + len - 1] == '\n');
  CHECK(b.size() == 10 + len + 6 * sizeof(double));
  const npy::Array a = npy::decode(b, "m");
  CHECK(a.descr == "<f8");
  CHECK(a.shape == std::vector<std::int64_t>{2, 3});
  CHECK(a.values<double>() == v);  // C order: row 0 is 1.5, -2, 3.25
  CHECK_THROWS_WITH(a.values<float>(), Contains("element type"));
  // 1-d shapes keep Python's tuple comma; other element types; an empty array.
  const std::vector<std::int8_t> l{0, 1, 3, 2, 1};
  const std::string b1 = npy::encode(l.data(), {5});
  CHECK(b1.find("'descr': '|i1', 'fortran_order': False, 'shape': (5,), }") != std::string::npos);
  CHECK(npy::decode(b1, "l").values<std::int8_t>() == l);
  const std::vector<std::int64_t> none;
  const npy::Array e = npy::decode(npy::encode(none.data(), {0}), "e");
  CHECK(e.shape == std::vector<std::int64_t>{0});
  CHECK(e.count() == 0);
  // Damage: truncated data, a bad magic.
  CHECK_THROWS_AS(npy::decode(b.substr(0, b.size() - 1), "t"), FormatError);
  CHECK_THROWS_WITH(npy::decode("\x93NUMPZ" + b.substr(6), "z"), Contains("bad magic"));
}

TEST_CASE("npy: exportNpy writes every transition and comparison, segments at their rows", "[data][npy]") {
  TempDir dir;
  const TransitionDataset ds = smallDataset(Catch::rngSeed(), 700);
  Rng rng(5);
  ScriptedTeacher oracle;
  ComparisonOptions o;
  o.perTask = 20;
  const auto all = makeAllComparisons(ds, o, oracle, rng);
  const ComparisonSet set = ComparisonSet::fromComparisons(ds, all, o.segmentLength);
  const auto files = npy::exportNpy(ds, set, dir.path / "npy");
  CHECK(files.size() == 11);
  const npy::Array obs = npy::load(dir.path / "npy" / "observations.npy");
  const npy::Array act = npy::load(dir.path / "npy" / "actions.npy");
  const npy::Array rew = npy::load(dir.path / "npy" / "rewards.npy");
  const npy::Array term = npy::load(dir.path / "npy" / "terminated.npy");
  const npy::Array task = npy::load(dir.path / "npy" / "task.npy");
  const auto od = ds.observationDim(), ad = ds.actionDim();
  REQUIRE(obs.shape == std::vector<std::int64_t>{static_cast<std::int64_t>(ds.transitionCount()), od});
  REQUIRE(act.shape == std::vector<std::int64_t>{static_cast<std::int64_t>(ds.transitionCount()), ad});
  const std::vector<double> o8 = obs.values<double>(), a8 = act.values<double>(), r8 = rew.values<double>();
  const std::vector<std::uint8_t> t8 = term.values<std::uint8_t>();
  const std::vector<std::int64_t> k8 = task.values<std::int64_t>();
  std::size_t row = 0;
  for (std::size_t k = 0; k < ds.taskCount(); ++k) {
    const TaskData& d = ds.taskData(k);
    for (Eigen::Index t = 0; t < d.size(); ++t, ++row) {
      REQUIRE(k8[row] == static_cast<std::int64_t>(k));
      REQUIRE(r8[row] == d.rewards(t));
      REQUIRE(t8[row] == d.terminated[static_cast<std::size_t>(t)]);
      for (Eigen::Index j = 0; j < od; ++j) REQUIRE(o8[row * std::size_t(od) + std::size_t(j)] == d.observations(t, j));
      for (Eigen::Index j = 0; j < ad; ++j) REQUIRE(a8[row * std::size_t(ad) + std::size_t(j)] == d.actions(t, j));
    }
  }
  // Comparisons: the segment starting at row `first` is the comparison's first segment.
  const std::vector<std::int64_t> ct = npy::load(dir.path / "npy" / "comparison_task.npy").values<std::int64_t>();
  const std::vector<std::int64_t> first = npy::load(dir.path / "npy" / "first.npy").values<std::int64_t>();
  const std::vector<std::int64_t> second = npy::load(dir.path / "npy" / "second.npy").values<std::int64_t>();
  const std::vector<std::int8_t> label = npy::load(dir.path / "npy" / "label.npy").values<std::int8_t>();
  REQUIRE(ct.size() == set.size());
  std::size_t i = 0;
  for (std::size_t k = 0; k < all.size(); ++k)
    for (const Comparison& c : all[k]) {
      REQUIRE(ct[i] == static_cast<std::int64_t>(k));
      REQUIRE(label[i] == static_cast<std::int8_t>(c.label));
      for (Eigen::Index t = 0; t < o.segmentLength; ++t) {
        REQUIRE(r8[std::size_t(first[i] + t)] == Approx(c.first.rewards(t)));
        REQUIRE(r8[std::size_t(second[i] + t)] == Approx(c.second.rewards(t)));
        REQUIRE(k8[std::size_t(first[i] + t)] == static_cast<std::int64_t>(k));
      }
      ++i;
    }
}
