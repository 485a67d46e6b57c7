// Tests of the simulated teachers: the scripted oracle and each knob of B-Pref's teacher,
// measured over many comparisons.
#include <catch2/catch.hpp>

#include <cmath>
#include <string>
#include <vector>

#include <metapref/teacher.hpp>

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

Segment seg(std::vector<double> r) {
  Segment s;
  const auto k = static_cast<Eigen::Index>(r.size());
  s.observations = Eigen::MatrixXd::Zero(k, 2);
  s.actions = Eigen::MatrixXd::Zero(k, 1);
  s.rewards = Eigen::Map<Eigen::VectorXd>(r.data(), k);
  return s;
}

// A segment of length k whose return is `total`, spread evenly.
Segment evenSeg(double total, int k = 10) { return seg(std::vector<double>(std::size_t(k), total / k)); }

// Three standard errors of a Bernoulli(p) frequency over n draws.
double se3(double p, int n) { return 3.0 * std::sqrt(p * (1 - p) / n); }

}  // namespace

static_assert(Teacher<ScriptedTeacher> && Teacher<NoisyTeacher>);
static_assert(MarginAwareTeacher<NoisyTeacher> && !MarginAwareTeacher<ScriptedTeacher>);

TEST_CASE("ScriptedTeacher: prefers the larger discounted return, ties to the first",
          "[teacher]") {
  Rng rng(1);
  ScriptedTeacher fs;  // gamma 0.99
  ScriptedTeacher bp({.discount = 1.0});
  // Same undiscounted return 1; a gets it early, b late: the discounted oracle prefers a.
  const Segment a = seg({1, 0, 0, 0, 0, 0, 0, 0, 0, 0}), b = seg({0, 0, 0, 0, 0, 0, 0, 0, 0, 1.001});
  CHECK(fs.label(a, b, rng) == Label::FirstPreferred);
  CHECK(bp.label(a, b, rng) == Label::SecondPreferred);
  CHECK(fs.segmentReturn(b) == Approx(1.001 * std::pow(0.99, 9)));
  CHECK(bp.label(evenSeg(-3), evenSeg(-2), rng) == Label::SecondPreferred);
  CHECK(bp.label(evenSeg(-2), evenSeg(-2), rng) == Label::FirstPreferred);
  CHECK_THROWS_WITH(fs.label(a, Segment{}, rng), Contains("true per-step rewards"));
  CHECK_THROWS_AS(fs.label(a, evenSeg(1, 5), rng), DimensionError);
  CHECK_THROWS_AS(ScriptedTeacher({.discount = 1.5}), InvalidArgument);
}

TEST_CASE("NoisyTeacher: the oracle preset is the rational undiscounted teacher", "[teacher]") {
  NoisyTeacher t(NoisyTeacherOptions::preset("oracle"));
  Rng rng(Catch::rngSeed());
  for (int i = 0; i < 2000; ++i) {
    const double r1 = uniform(rng, -5, 5), r2 = uniform(rng, -5, 5);
    REQUIRE(t.label(evenSeg(r1), evenSeg(r2), rng) ==
            (r1 < r2 ? Label::SecondPreferred : Label::FirstPreferred));
  }
}

TEST_CASE("NoisyTeacher: mistake rate is epsilon within three standard errors", "[teacher]") {
  for (double eps : {0.1, 0.3}) {
    NoisyTeacherOptions o;
    o.epsMistake = eps;
    NoisyTeacher t(o);
    Rng rng(Catch::rngSeed());
    const int n = 20000;
    int wrong = 0;
    for (int i = 0; i < n; ++i) {
      const double r1 = uniform(rng, 0, 10), r2 = uniform(rng, 0, 10);
      const Label rational = r1 < r2 ? Label::SecondPreferred : Label::FirstPreferred;
      wrong += t.label(evenSeg(r1), evenSeg(r2), rng) != rational;
    }
    INFO("eps " << eps << " rate " << double(wrong) / n);
    CHECK(std::abs(double(wrong) / n - eps) < se3(eps, n));
  }
}

TEST_CASE("NoisyTeacher: beta's label probabilities follow the logistic curve", "[teacher]") {
  NoisyTeacher t(NoisyTeacherOptions::preset("noisy"));  // beta = 1
  Rng rng(Catch::rngSeed());
  const int n = 10000;
  for (double diff : {-3.0, -1.0, -0.25, 0.0, 0.5, 2.0}) {
    int second = 0;
    for (int i = 0; i < n; ++i)
      second += t.label(evenSeg(1.0), evenSeg(1.0 + diff), rng) == Label::SecondPreferred;
    const double p = 1.0 / (1.0 + std::exp(-diff));
    INFO("S2 - S1 = " << diff << ": " << double(second) / n << " vs " << p);
    CHECK(std::abs(double(second) / n - p) < se3(p, n));
  }
  NoisyTeacherOptions sharp;
  sharp.beta = 50.0;  // nearly rational
  NoisyTeacher s(sharp);
  int agree = 0;
  for (int i = 0; i < 1000; ++i) agree += s.label(evenSeg(0.0), evenSeg(0.5), rng) == Label::SecondPreferred;
  CHECK(agree == 1000);
}

TEST_CASE("NoisyTeacher: myopia weights step t by gamma^(H-1-t)", "[teacher]") {
  NoisyTeacher t(NoisyTeacherOptions::preset("myopic"));  // gamma 0.9
  Rng rng(1);
  const Segment early = seg({2, 0, 0, 0, 0, 0, 0, 0, 0, 0});  // myopic return 2 * 0.9^9 = 0.775
  const Segment late = seg({0, 0, 0, 0, 0, 0, 0, 0, 0, 1});   // myopic return 1
  CHECK(t.myopicReturn(early.rewards) == Approx(2 * std::pow(0.9, 9)));
  CHECK(t.label(early, late, rng) == Label::SecondPreferred);
  CHECK(NoisyTeacher().label(early, late, rng) == Label::FirstPreferred);
  // Over random pairs the myopic labels equal the rational labels on the reweighted returns.
  for (int i = 0; i < 500; ++i) {
    std::vector<double> a(10), b(10);
    for (auto& x : a) x = uniform(rng, -1, 1);
    for (auto& x : b) x = uniform(rng, -1, 1);
    double wa = 0, wb = 0;
    for (int s = 0; s < 10; ++s) {
      wa += std::pow(0.9, 9 - s) * a[std::size_t(s)];
      wb += std::pow(0.9, 9 - s) * b[std::size_t(s)];
    }
    if (std::abs(wa - wb) < 1e-12) continue;
    REQUIRE(t.label(seg(a), seg(b), rng) == (wa < wb ? Label::SecondPreferred : Label::FirstPreferred));
  }
}

TEST_CASE("NoisyTeacher: skip and equal rates as defined, thresholds from the margin",
          "[teacher]") {
  Rng rng(Catch::rngSeed());
  SECTION("skip: exactly the pairs with max(S1, S2) <= eps_skip * m") {
    NoisyTeacher t(NoisyTeacherOptions::preset("skip"));
    t.setMargin(40.0);
    REQUIRE(t.skipThreshold() == Approx(4.0));
    const int n = 20000;
    int skipped = 0, expected = 0;
    for (int i = 0; i < n; ++i) {
      const double r1 = uniform(rng, 0, 10), r2 = uniform(rng, 0, 10);
      const bool s = t.label(evenSeg(r1), evenSeg(r2), rng) == Label::Skipped;
      const bool e = std::max(r1, r2) <= 4.0 + 1e-12;
      if (std::abs(std::max(r1, r2) - 4.0) > 1e-9) REQUIRE(s == e);
      skipped += s;
      expected += e;
    }
    // P(max <= 4) = 0.16 for U[0, 10]
    CHECK(std::abs(double(skipped) / n - 0.16) < se3(0.16, n));
    CHECK(std::abs(skipped - expected) <= 2);
    t.setMargin(-40.0);  // negative margin: B-Pref's skip rule is off
    CHECK(t.skipThreshold() == Approx(-4.0));
    CHECK(t.label(evenSeg(-9), evenSeg(-8), rng) == Label::SecondPreferred);
  }
  SECTION("equal: exactly the pairs with |S1 - S2| < eps_equal * |m|, overriding mistakes") {
    NoisyTeacherOptions o = NoisyTeacherOptions::preset("equal");
    o.epsMistake = 0.5;
    NoisyTeacher t(o);
    t.setMargin(-20.0);  // our fix: |m|, so tau_e = 2 even for negative returns
    REQUIRE(t.equalThreshold() == Approx(2.0));
    const int n = 20000;
    int equal = 0;
    for (int i = 0; i < n; ++i) {
      const double r1 = uniform(rng, -10, 0), r2 = uniform(rng, -10, 0);
      const Label y = t.label(evenSeg(r1), evenSeg(r2), rng);
      if (std::abs(std::abs(r1 - r2) - 2.0) > 1e-9) REQUIRE((y == Label::Equal) == (std::abs(r1 - r2) < 2.0));
      equal += y == Label::Equal;
    }
    // P(|U1 - U2| < 2) for U[0, 10]: 1 - (1 - 0.2)^2 = 0.36
    CHECK(std::abs(double(equal) / n - 0.36) < se3(0.36, n));
    NoisyTeacherOptions literal = NoisyTeacherOptions::preset("equal");
    literal.equalUsesAbsoluteMargin = false;
    NoisyTeacher bp(literal);
    bp.setMargin(-20.0);
    CHECK(bp.equalThreshold() == Approx(-2.0));
    CHECK(bp.label(evenSeg(-5), evenSeg(-5), rng) == Label::FirstPreferred);
  }
  SECTION("skip comes before equal") {
    NoisyTeacherOptions o;
    o.epsSkip = 0.1;
    o.epsEqual = 0.1;
    NoisyTeacher t(o);
    t.setMargin(50.0);  // tau_s = tau_e = 5
    CHECK(t.label(evenSeg(3), evenSeg(4), rng) == Label::Skipped);
    CHECK(t.label(evenSeg(6), evenSeg(7), rng) == Label::Equal);
    CHECK(t.label(evenSeg(6), evenSeg(12), rng) == Label::SecondPreferred);
  }
}

TEST_CASE("NoisyTeacher: eps vs B-Pref's eps^2 defect after the first session", "[teacher]") {
  NoisyTeacherOptions o;
  o.epsSkip = 0.1;
  o.epsEqual = 0.2;
  NoisyTeacher fixed(o);
  o.squaredEpsilonDefect = true;
  NoisyTeacher defect(o);
  for (int session = 0; session < 3; ++session) {
    fixed.setMargin(100.0);
    defect.setMargin(100.0);
    CHECK(fixed.skipThreshold() == Approx(10.0));
    CHECK(fixed.equalThreshold() == Approx(20.0));
    CHECK(defect.skipThreshold() == Approx(session == 0 ? 10.0 : 1.0));
    CHECK(defect.equalThreshold() == Approx(session == 0 ? 20.0 : 4.0));
  }
  CHECK(adaptiveMargin(-200.0, 10, 1000) == Approx(-2.0));
  CHECK_THROWS_AS(fixed.setMargin(std::nan("")), NonFiniteError);
}

TEST_CASE("NoisyTeacher: presets, validation and sessions", "[teacher]") {
  CHECK(NoisyTeacherOptions::presetNames().size() == 6);
  for (const std::string& name : NoisyTeacherOptions::presetNames())
    CHECK_NOTHROW(NoisyTeacher(NoisyTeacherOptions::preset(name)));
  CHECK(NoisyTeacherOptions::preset("mistake").epsMistake == 0.1);
  CHECK(NoisyTeacherOptions::preset("noisy").beta == 1.0);
  CHECK(NoisyTeacherOptions::preset("skip").epsSkip == 0.1);
  CHECK(NoisyTeacherOptions::preset("myopic").gamma == 0.9);
  CHECK(NoisyTeacherOptions::preset("equal").epsEqual == 0.1);
  CHECK_THROWS_WITH(NoisyTeacherOptions::preset("lazy"),
                    Contains("oracle, mistake, noisy, skip, myopic or equal") && Contains("`lazy`"));
  NoisyTeacherOptions bad;
  bad.gamma = 0.0;
  CHECK_THROWS_AS(NoisyTeacher(bad), InvalidArgument);
  bad = {};
  bad.epsMistake = 1.5;
  CHECK_THROWS_AS(NoisyTeacher(bad), InvalidArgument);

  // Sessions: one label per query, never a stop; the same seed gives the same labels.
  std::vector<Comparison> queries;
  Rng rng(Catch::rngSeed());
  for (int i = 0; i < 200; ++i) queries.push_back({evenSeg(uniform(rng, 0, 1)), evenSeg(uniform(rng, 0, 1)), Label::Skipped});
  NoisyTeacher noisy(NoisyTeacherOptions::preset("noisy"));
  Rng a(5), b(5);
  const FeedbackSession x = labelSession(noisy, queries, a), y = labelSession(noisy, queries, b);
  CHECK(x.labels.size() == 200);
  CHECK(x.labels == y.labels);
  CHECK_FALSE(x.stop);
}

TEST_CASE("labelSession: a pair-only teacher is labelled pair by pair", "[teacher]") {
  struct AlwaysSecond {
    int calls = 0;
    Label label(const Segment&, const Segment&, Rng&) {
      ++calls;
      return Label::SecondPreferred;
    }
  };
  static_assert(Teacher<AlwaysSecond> && !SessionTeacher<AlwaysSecond>);
  AlwaysSecond t;
  std::vector<Comparison> q(7);
  Rng rng(1);
  const FeedbackSession s = labelSession(t, q, rng);
  CHECK(t.calls == 7);
  CHECK(s.labels == std::vector<Label>(7, Label::SecondPreferred));
}

TEST_CASE("NoisyTeacher: presets over 200k comparisons (statistics at scale)", "[teacher][.slow]") {
  Rng rng(Catch::rngSeed());
  const int n = 200000;
  SECTION("mistake rate") {
    NoisyTeacher t(NoisyTeacherOptions::preset("mistake"));
    int wrong = 0;
    for (int i = 0; i < n; ++i) {
      const double r1 = uniform(rng, 0, 10), r2 = uniform(rng, 0, 10);
      wrong += t.label(evenSeg(r1), evenSeg(r2), rng) != (r1 < r2 ? Label::SecondPreferred : Label::FirstPreferred);
    }
    CHECK(std::abs(double(wrong) / n - 0.1) < se3(0.1, n));
  }
  SECTION("Boltzmann curve at 41 return differences") {
    NoisyTeacher t(NoisyTeacherOptions::preset("noisy"));
    for (int k = -20; k <= 20; ++k) {
      const double diff = 0.2 * k, p = 1.0 / (1.0 + std::exp(-diff));
      int second = 0;
      for (int i = 0; i < n / 40; ++i) second += t.label(evenSeg(0.0), evenSeg(diff), rng) == Label::SecondPreferred;
      INFO("diff " << diff);
      CHECK(std::abs(double(second) / (n / 40) - p) < std::max(se3(p, n / 40), 1e-9));
    }
  }
}
