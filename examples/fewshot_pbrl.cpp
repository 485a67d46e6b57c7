/**
 * @file examples/fewshot_pbrl.cpp
 * @brief Runs one method of preference-based RL on one task (Algorithm 1 of the paper and its
 *        baselines) into a run folder.  MIT License.
 *
 *   fewshot_pbrl --env NAME --method fewshot|pebble|init|sac [--pretrained FILE] --out DIR
 *                [--goal A,B[,C]] [--queries N] [--per-session M] [--session-every K]
 *                [--steps N] [--teacher NAME] [--sampler NAME] [--seed N] [--threads N] ...
 *
 * Methods (updater choices of PreferenceRL): `fewshot` resets to the meta-learned reward model
 * of --pretrained and adapts with its learned inner rates at every session (the paper's method);
 * `pebble` trains a randomly initialised reward model with continual Adam; `init` does the same
 * from the meta-learned start; `sac` trains on the true reward and asks no queries.
 *
 * Defaults.  What depends on the task family comes from its FamilyDefaults in the registry
 * (envs/any_environment.hpp: the paper's tables and the authors' configs) unless the flag is
 * given: the feedback schedule (--queries, --per-session, --session-every; e.g. the human
 * point-mass budget of 36 queries, 6 every 20000 steps, and 200 / 8 every 5000 for Panda
 * reach), --steps, --segment-length (10 for point mass and reacher, 25 for cheetah and Panda),
 * --sac-hidden (2 x 256 for point mass and reacher, 3 x 256 for cheetah and Panda), the
 * evaluation cadence and the reward scale and shift (2, -2 for point mass and reacher; 1, -1
 * for Panda and cheetah).  The episode length is the environment's own (--episode-steps
 * overrides it).  The rest is common: the first session at the end of the 10000-step random
 * warm-up, disagreement sampling (the first session uniform), the authors' oracle (scripted,
 * 0.99-discounted returns), SAC batch 512, the learned reward applied on every sampled batch,
 * and the paper's reward model (3 x 256, E = 3: --reward-hidden must match the model stored in
 * --pretrained).  `--help` lists every flag with its default (per family where it depends on
 * it).
 *
 * Goals (--goal, default: the family's evaluation task) are checked before any work: their
 * arity (2 numbers for point_mass, point_mass_barrier, reacher and panda_push, 1 for
 * cheetah_velocity, 3 for panda_reach) and their documented range: point mass [-1, 1]^2,
 * barrier gx in [-1, 1] and gy in (0, 1], reacher theta in [0, 2 pi] and 0.2 rho in
 * [0.05, 0.2], cheetah target velocity in [0.25, 2.75] m/s (the family's span), reach inside
 * the authors' goal box [0.1, -0.4, 0.12] .. [1.0, 0.4, 1.0], push inside the region of the
 * authors' 16 goals, x in [0.25, 0.65] and y in [-0.35, 0.35].
 *
 * The checkpoint (--pretrained) records the task family it was meta-trained on; one of
 * another family is refused.  (A format-version-1 checkpoint has no family; then the sidecar
 * FILE.json that pretrain writes is checked if it is there.)
 *
 * The run folder (--out) holds run.json (the run's arguments, with the SHA-256 of the
 * --pretrained file, written at the start),
 * metrics.csv (one row per evaluation, appended), sessions.csv (one row per feedback session:
 * the reward model's loss and accuracy before and after its update, its epochs and Adam
 * fallback, SAC's critic and actor losses and alpha), labels.log, checkpoint.bin and, at the
 * end, summary.json (written atomically; beside the final evaluation it holds the uniform-random
 * policy's over max(--eval-episodes, 20) episodes, random_policy_return and
 * random_policy_success_rate, the 0 of scripts/sweep's normalised score).  Every line of the
 * text logs carries its CRC-32: a torn last line is cut with a warning, a damaged line elsewhere
 * stops the run naming the file and the line.  Rerunning the same command on the folder resumes from
 * its checkpoint and ends as an uninterrupted run would; a folder holding a run with other
 * arguments is refused.  The thread count is not part of a run's arguments (results do not
 * depend on it).
 *
 * Progress goes to stderr: on a terminal one carriage-return line (steps, queries, last
 * evaluation), otherwise one log line per evaluation and per feedback session.  Bad arguments
 * (an unknown flag, env, method, teacher or sampler, a zero budget, a goal outside the task's
 * range, a missing, damaged or mismatched checkpoint, a folder holding another run) stop the
 * program before any work with one line naming the argument and exit code 2; run-time failures
 * exit with code 1.
 */
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <variant>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <metapref/core/sha256.hpp>
#include <metapref/env.hpp>
#include <metapref/meta.hpp>
#include <metapref/query.hpp>
#include <metapref/teacher.hpp>
#include <metapref/trainer.hpp>
#include <metapref/teacher/terminal.hpp>
#ifdef METAPREF_HAS_WEB_TEACHER  // defined by the metapref::human target (cpp-httplib found)
#include <metapref/teacher/web.hpp>
#endif

#include "program_support.hpp"

namespace {
using namespace program;

using Model = metapref::RewardModel<>;
using FewShot = metapref::FewShotAdapter<Model>;
using Continual = metapref::ContinualAdam<Model>;

// Fields marked (family) take their default from the family's FamilyDefaults unless given.
struct Args {
  std::string env = "point_mass";
  std::string method = "fewshot";
  std::filesystem::path pretrained;
  std::filesystem::path out;
  std::int64_t queries = 0;       // (family)
  std::int64_t perSession = 0;    // (family)
  std::int64_t sessionEvery = 0;  // (family)
  std::int64_t steps = 0;         // (family)
  std::int64_t warmup = 0;        // (family)
  std::int64_t firstSession = -1;
  std::int64_t preExplore = 0;     // PEBBLE's state-entropy steps after the warm-up
  std::vector<double> goal;
  std::string teacher = "oracle";
  std::string sampler = "disagreement";
  std::int64_t uniformQueries = 0;
  std::uint64_t seed = 0;
  int threads = 1;
  std::int64_t evalEvery = 0;  // (family)
  int evalEpisodes = 0;        // (family)
  std::int64_t checkpointEvery = 10000;
  int segmentLength = 0;  // (family)
  int episodeSteps = 0;
  std::vector<Eigen::Index> sacHidden;  // (family)
  Eigen::Index batchSize = 512;
  std::vector<Eigen::Index> rewardHidden{256, 256, 256};
  int ensemble = 3;
  double labelSmoothing = 0.0;
  double rewardScale = 0.0;  // (family)
  double rewardShift = 0.0;  // (family)
  std::string rewardMode = "on-batch";
  FewShot::Options fewshot;  // --fewshot-*: the adapter's stopping rule (defaults: the authors')
  std::int64_t stopAtStep = -1;  // hidden: return at this step as if killed (tests)
  std::string host = "127.0.0.1";  // --teacher web
  int port = 8080;
  std::string token;  // "": a random one
  bool noToken = false;
  bool hideGoal = false;  // --teacher web/terminal
  TeacherKnobs knobs;  // --teacher-beta, ... (B-Pref presets only)
};

//! Fills the (family) fields that were not given on the command line.
void applyFamilyDefaults(Args& a, const CLI::App& app, const metapref::FamilyDefaults& d) {
  auto unset = [&](const char* flag) { return app.count(flag) == 0; };
  if (unset("--queries")) a.queries = d.queries;
  if (unset("--per-session")) a.perSession = d.perSession;
  if (unset("--session-every")) a.sessionEvery = d.sessionEvery;
  if (unset("--steps")) a.steps = d.steps;
  if (unset("--warmup")) a.warmup = d.warmupSteps;
  if (unset("--eval-every")) a.evalEvery = d.evalEvery;
  if (unset("--eval-episodes")) a.evalEpisodes = d.evalEpisodes;
  if (unset("--segment-length")) a.segmentLength = d.segmentLength;
  if (unset("--sac-hidden")) a.sacHidden = d.sacHidden;
  if (unset("--reward-scale")) a.rewardScale = d.rewardScale;
  if (unset("--reward-shift")) a.rewardShift = d.rewardShift;
}

// ---- teachers and samplers chosen at run time (one trainer instantiation per updater) ----

#ifdef METAPREF_HAS_WEB_TEACHER
//! --teacher web's server options (checked before any work: bad --host, --token, --no-token).
metapref::WebTeacherOptions webOptions(const Args& a) {
  if (a.noToken && !a.token.empty()) throw BadArgument("--no-token: expected no --token with it, got --token " + a.token);
  metapref::WebTeacherOptions o;
  o.host = a.host;
  o.port = a.port;
  o.token = a.token;
  o.requireToken = !a.noToken;
  try {
    o.validate();
  } catch (const metapref::InvalidArgument& e) {
    // "...::validate(): token, expected ...": named by its flag (--token, --host, --port).
    const std::string m = e.what();
    const std::size_t at = m.find("validate(): ");
    const std::string field = at == std::string::npos ? "" : m.substr(at + 12, m.find(',', at) - at - 12);
    const std::string flag = field == "token" || field == "host" || field == "port" ? "--" + field : "--teacher web";
    throw BadArgument(flag + ": " + m);
  }
  if (o.port != 0 && metapref::detail::portInUse(o.host, o.port))
    throw BadArgument("--port: " + std::to_string(o.port) + " on " + o.host +
                      " is in use (another run serving it?); choose another --port, or 0 for any free one");
  return o;
}
#endif

//! The authors' oracle (scripted, discounted 0.99) or one of B-Pref's noisy presets.
class ProgramTeacher {
 public:
  ProgramTeacher(const Args& a, const metapref::AnyEnvironment& env) {
    const std::string& name = a.teacher;
    const std::filesystem::path log = a.out / "human_labels.jsonl";
    if (name == "terminal") {
      metapref::TerminalTeacherOptions o;
      o.logPath = log;
      o.budget = a.queries;
      if (!a.hideGoal) o.target = metapref::taskTarget(env);
      t_ = metapref::TerminalTeacher(metapref::sceneFunction(env), std::cerr, o);
    } else if (name == "web") {
#ifdef METAPREF_HAS_WEB_TEACHER
      metapref::WebTeacherOptions o = webOptions(a);
      if (!a.hideGoal) o.target = metapref::taskTarget(env);
      o.logPath = log;
      o.metricsCsv = a.out / "metrics.csv";
      o.budget = a.queries;
      metapref::WebTeacher web(metapref::sceneFunction(env), o);
      std::cerr << "fewshot_pbrl: answer the queries at " << web.url() << "\n";
      t_ = std::move(web);
#else
      throw std::runtime_error("--teacher web: built without cpp-httplib (install libcpp-httplib-dev, rebuild)");
#endif
    } else if (name == "oracle")
      t_ = metapref::ScriptedTeacher({.discount = 0.99});
    else
      t_ = metapref::NoisyTeacher(a.knobs.options(name, true));
  }
  metapref::FeedbackSession labelSession(std::span<const metapref::Comparison> q, metapref::Rng& rng) {
    return std::visit([&](auto& t) { return t.labelSession(q, rng); }, t_);
  }
  //! B-Pref's adaptive margin (only the noisy teachers use it).
  void setMargin(double m) {
    if (auto* n = std::get_if<metapref::NoisyTeacher>(&t_)) n->setMargin(m);
  }
  //! Tells the page that the run is over (no-op for the other teachers).
  void finish() {
#ifdef METAPREF_HAS_WEB_TEACHER
    if (auto* w = std::get_if<metapref::WebTeacher>(&t_)) w->finish();
#endif
  }

 private:
  std::variant<metapref::ScriptedTeacher, metapref::NoisyTeacher, metapref::TerminalTeacher
#ifdef METAPREF_HAS_WEB_TEACHER
               , metapref::WebTeacher
#endif
               > t_;
};
static_assert(metapref::MarginAwareTeacher<ProgramTeacher>);

//! One of the four query samplers.
class ProgramSampler {
 public:
  ProgramSampler() = default;
  explicit ProgramSampler(const std::string& name) {
    using namespace metapref::query;
    if (name == "uniform") s_ = UniformSampler{};
    else if (name == "disagreement") s_ = DisagreementSampler(PoolOptions{});
    else if (name == "entropy") s_ = EntropySampler(PoolOptions{});
    else s_ = KCenterGreedySampler(PoolOptions{});
  }
  std::string name() const {
    return std::visit([](const auto& s) { return s.name(); }, s_);
  }
  Eigen::Index candidateMultiplier() const {
    return std::visit([](const auto& s) { return s.candidateMultiplier(); }, s_);
  }
  template <class M>
  std::vector<std::size_t> choose(std::span<const metapref::Comparison> c, Eigen::Index count,
                                  const metapref::query::QueryContext<M>& ctx) const {
    return std::visit([&](const auto& s) { return s.choose(c, count, ctx); }, s_);
  }

 private:
  std::variant<metapref::query::UniformSampler, metapref::query::DisagreementSampler,
               metapref::query::EntropySampler, metapref::query::KCenterGreedySampler>
      s_;
};
static_assert(metapref::query::QuerySampler<ProgramSampler, Model>);

// ---- argument checks ----

metapref::AnyEnvironment makeEnv(const Args& a) {
  try {
    return metapref::makeEnvironment(a.env, {.maxEpisodeSteps = a.episodeSteps});
  } catch (const metapref::InvalidArgument& e) {
    throw BadArgument(std::string("--episode-steps: ") + e.what());
  }
}

//! One goal parameter's documented range (closed interval).
struct GoalRange {
  const char* what;
  double lo, hi;
};

//! The documented goal ranges that the environments' setTask() does not check themselves.
std::vector<GoalRange> goalRanges(const std::string& env) {
  using metapref::PandaPush;
  using metapref::PandaReach;
  if (env == "reacher") return {{"reacher angle theta", 0.0, 2 * std::numbers::pi}};  // rho: setTask()
  if (env == "cheetah_velocity") return {{"cheetah_velocity target velocity (m/s)", 0.25, 2.75}};
  if (env == "panda_reach")
    return {{"panda_reach gx (the authors' goal box)", PandaReach::goalLow().x(), PandaReach::goalHigh().x()},
            {"panda_reach gy (the authors' goal box)", PandaReach::goalLow().y(), PandaReach::goalHigh().y()},
            {"panda_reach gz (the authors' goal box)", PandaReach::goalLow().z(), PandaReach::goalHigh().z()}};
  if (env == "panda_push")
    return {{"panda_push gx (the region of the authors' goals)", PandaPush::goalLow().x(), PandaPush::goalHigh().x()},
            {"panda_push gy (the region of the authors' goals)", PandaPush::goalLow().y(), PandaPush::goalHigh().y()}};
  return {};  // point_mass, point_mass_barrier: their setTask() checks the documented ranges
}

std::string rangeText(double lo, double hi) {
  if (lo == 0.0 && hi == 2 * std::numbers::pi) return "[0, 2 pi]";
  return "[" + numText(lo) + ", " + numText(hi) + "]";
}

//! The goal's arity and documented range, checked before the environment's own check.
void checkGoal(const Args& a, const metapref::Task& goal, const metapref::TaskFamily& family,
               metapref::AnyEnvironment& env) {
  const std::string got = goal.toString();
  const std::size_t arity = family.evaluation.size();
  if (goal.size() != arity)
    throw BadArgument("--goal: expected " + std::to_string(arity) + (arity == 1 ? " number" : " numbers") + " for " +
                      a.env + ", got " + std::to_string(goal.size()) + " (" + got + ")");
  const std::vector<GoalRange> ranges = goalRanges(a.env);
  for (std::size_t i = 0; i < ranges.size() && i < goal.size(); ++i)
    if (!(goal[i] >= ranges[i].lo && goal[i] <= ranges[i].hi))
      throw BadArgument("--goal: " + std::string(ranges[i].what) + ", expected a value in " +
                        rangeText(ranges[i].lo, ranges[i].hi) + ", got " + numText(goal[i]) + " (goal " + got + ")");
  try {
    env.setTask(goal);
  } catch (const metapref::Error& e) {
    throw BadArgument(std::string("--goal: ") + dynamic_cast<const std::exception&>(e).what() + " (goal " + got + ")");
  }
}

//! The run's identity: everything that changes its results (not --out, --threads, --stop-at-step).
nlohmann::json runArguments(const Args& a, const metapref::Task& goal, const std::optional<std::string>& sha256) {
  nlohmann::json j;
  j["env"] = a.env;
  j["method"] = a.method;
  // The checkpoint by its content (a CRC-32 of the whole file would be the same constant for
  // every checkpoint, since each ends in the CRC of its own bytes).
  j["pretrained_sha256"] = sha256 ? nlohmann::json(*sha256) : nlohmann::json(nullptr);
  j["goal"] = goal.params;
  j["queries"] = a.queries;
  j["per_session"] = a.perSession;
  j["session_every"] = a.sessionEvery;
  j["steps"] = a.steps;
  j["warmup"] = a.warmup;
  j["first_session"] = a.firstSession;
  j["pre_explore"] = a.preExplore;
  j["teacher"] = a.teacher;
  if (!a.knobs.given.empty()) j["teacher_options"] = a.knobs.text();  // absent: the preset's (older runs resume)
  j["sampler"] = a.sampler;
  j["uniform_queries"] = a.uniformQueries;
  j["seed"] = a.seed;
  j["eval_every"] = a.evalEvery;
  j["eval_episodes"] = a.evalEpisodes;
  j["checkpoint_every"] = a.checkpointEvery;
  j["segment_length"] = a.segmentLength;
  j["episode_steps"] = a.episodeSteps;
  j["sac_hidden"] = a.sacHidden;
  j["batch_size"] = a.batchSize;
  j["reward_hidden"] = a.rewardHidden;
  j["ensemble"] = a.ensemble;
  if (a.labelSmoothing != 0.0) j["label_smoothing"] = a.labelSmoothing;  // absent: 0 (older runs resume)
  j["reward_scale"] = a.rewardScale;
  j["reward_shift"] = a.rewardShift;
  j["reward_mode"] = a.rewardMode;
  if (a.method == "fewshot") {  // the adapter's stopping rule (only fewshot uses it)
    j["fewshot_target"] = a.fewshot.targetAccuracy;
    j["fewshot_min_steps"] = a.fewshot.minInnerSteps;
    j["fewshot_fallback_epochs"] = a.fewshot.epochsBeforeFallback;
  }
  return j;
}

//! Refuses a folder that holds another run; returns whether run.json is already there.
bool checkRunFolder(const std::filesystem::path& dir, const nlohmann::json& args) {
  namespace fs = std::filesystem;
  const fs::path runJson = dir / "run.json";
  const std::string where = "--out: folder `" + dir.string() + "`";
  if (!fs::exists(dir)) return false;
  if (!fs::is_directory(dir)) throw BadArgument(where + " is not a folder");
  if (!fs::exists(runJson)) {
    for (const char* f : {"checkpoint.bin", "metrics.csv", "sessions.csv", "labels.log", "summary.json"})
      if (fs::exists(dir / f))
        throw BadArgument(where + " holds `" + f + "` of a run without run.json; use another --out or delete it");
    return false;
  }
  nlohmann::json stored;
  try {
    stored = nlohmann::json::parse(metapref::readFile(runJson)).at("arguments");
  } catch (const std::exception& e) {
    throw BadArgument(where + ": unreadable run.json (" + oneLine(e.what()) + "); use another --out or delete it");
  }
  if (stored == args) return true;
  std::string diff;
  for (auto it = args.begin(); it != args.end(); ++it) {
    const nlohmann::json there = stored.contains(it.key()) ? stored[it.key()] : nlohmann::json("(absent)");
    if (there != it.value()) {
      diff = it.key() + ": " + there.dump() + " there, " + it.value().dump() + " here";
      if (it.key() == "pretrained_sha256")
        diff = "another --pretrained checkpoint: SHA-256 " + there.dump() + " there, " + it.value().dump() + " here";
      break;
    }
  }
  if (diff.empty()) diff = "other keys";
  throw BadArgument(where + " holds a run with other arguments (" + diff + "); use another --out or delete it");
}

// ---- the run ----

struct Reporter {
  std::string method;
  std::int64_t budget = 0;
  bool tty = false;
  void operator()(const metapref::RunProgress& p) const {
    const metapref::MetricsRow& m = p.last;
    if (tty) {
      std::cerr << "\r\033[K" << method << ": step " << p.envSteps << "/" << p.totalSteps << "  queries "
                << m.queriesAsked << "/" << budget << "  eval return "
                << (m.eval.episodes > 0 ? fixed(m.eval.meanReturn, 1) + "  success " + fixed(m.eval.successRate, 2)
                                        : std::string("(none yet)"))
                << "  " << fixed(m.wallSeconds, 0) << " s" << std::flush;
      return;
    }
    if (p.event == "eval")
      std::cerr << method << ": step " << p.envSteps << "/" << p.totalSteps << " eval return "
                << fixed(m.eval.meanReturn, 2) << " success " << fixed(m.eval.successRate, 2) << " distance "
                << fixed(m.eval.finalGoalDistance, 4) << " queries " << m.queriesAsked << "/" << budget << " ("
                << fixed(m.wallSeconds, 1) << " s)\n";
    else
      std::cerr << method << ": session " << p.sessions << " at step " << p.envSteps << ": queries " << m.queriesAsked
                << "/" << budget << ", labelled " << m.queriesLabelled << ", reward accuracy "
                << fixed(m.rewardAccuracy, 3) << " after " << m.rewardEpochs << " epochs\n";
  }
};

//! The SAC agent's options from the flags.
metapref::rl::Sac<float>::Options sacOptions(const Args& a) {
  metapref::rl::Sac<float>::Options sac;
  sac.hidden = a.sacHidden;
  sac.batchSize = a.batchSize;
  sac.threads = a.threads;
  return sac;
}

//! The trainer's options from the flags (validated in run() before any file is written).
metapref::PreferenceRLOptions trainerOptions(const Args& a) {
  using namespace metapref;
  PreferenceRLOptions o;
  o.totalSteps = a.steps;
  o.warmupSteps = a.warmup;
  o.firstSessionAt = a.firstSession;
  o.preExplorationSteps = a.preExplore;
  o.method = a.method;  // recorded in checkpoint.bin: pebble and init share an updater type
  o.sessionEvery = a.sessionEvery;
  o.perSession = a.perSession;
  o.budget = a.method == "sac" ? 0 : a.queries;
  o.segmentLength = a.segmentLength;
  o.evalEvery = a.evalEvery;
  o.evalEpisodes = a.evalEpisodes;
  o.checkpointEvery = a.checkpointEvery;
  o.rewardScale = a.rewardScale;
  o.rewardShift = a.rewardShift;
  o.rewardMode = a.rewardMode == "relabel" ? rl::RewardMode::Relabel : rl::RewardMode::OnBatch;
  o.bufferCapacity = std::max<std::int64_t>(a.steps, 1);
  o.seed = a.seed;
  return o;
}

template <class Updater>
metapref::RunSummary runTrainer(const Args& a, metapref::AnyEnvironment env, std::optional<Updater> updater) {
  using namespace metapref;
  const rl::Sac<float>::Options sac = sacOptions(a);
  const PreferenceRLOptions o = trainerOptions(a);
  query::QuerySchedule<ProgramSampler> schedule(ProgramSampler(a.sampler), {.uniformQueries = a.uniformQueries});
  ProgramTeacher teacher(a, env);  // a copy of a WebTeacher is a handle to the same server
  PreferenceRL<AnyEnvironment, Updater, ProgramSampler, ProgramTeacher> trainer(
      std::move(env), sac, std::move(updater), std::move(schedule), teacher, o, a.out);
  trainer.onProgress(Reporter{a.method, o.budget, isatty(fileno(stderr)) != 0});
  trainer.stopAtStep(a.stopAtStep);
  RunSummary s = trainer.run();
  teacher.finish();
  if (isatty(fileno(stderr))) std::cerr << "\n";
  return s;
}

// The uniform-random policy on the run's task, from its own stream: the 0 of the normalised
// score of scripts/sweep (1 is SAC on the true reward), measured beside every run over at least
// 20 episodes (its returns spread widely with the start state, and the episodes cost no training).
metapref::EvaluationResult evaluateRandomPolicy(metapref::AnyEnvironment env, int episodes, std::uint64_t seed) {
  metapref::Rng rng(seed ^ 0x52414E444F4Dull);
  const Eigen::VectorXd lo = env.actionLow(), hi = env.actionHigh();
  Eigen::VectorXd u(lo.size());
  return metapref::evaluatePolicy(
      env,
      [&](const metapref::Observation&) -> const Eigen::VectorXd& {
        for (Eigen::Index j = 0; j < u.size(); ++j) u(j) = metapref::uniform(rng, lo(j), hi(j));
        return u;
      },
      episodes, rng);
}

int run(Args a) {
  using namespace metapref;
  namespace fs = std::filesystem;
  // 1. Every argument, before any work.
  if ((a.teacher == "web" || a.teacher == "terminal") && a.method == "sac")
    throw BadArgument("--teacher " + a.teacher + ": --method sac asks no queries");
  a.knobs.options(a.teacher, a.teacher != "oracle" && a.teacher != "web" && a.teacher != "terminal");
#ifdef METAPREF_HAS_WEB_TEACHER
  if (a.teacher == "web") webOptions(a);
#endif
  const TaskFamily family = makeTaskFamily(a.env);
  AnyEnvironment env = makeEnv(a);
  const Task goal = a.goal.empty() ? family.evaluation : Task(a.goal);
  checkGoal(a, goal, family, env);
  const bool usesModel = a.method != "sac";
  const bool needsCheckpoint = a.method == "fewshot" || a.method == "init";
  if (a.warmup + a.preExplore >= a.steps)
    throw BadArgument("--pre-explore: expected --warmup + --pre-explore < --steps = " + std::to_string(a.steps) +
                      ", got " + std::to_string(a.warmup) + " + " + std::to_string(a.preExplore));
  if (a.firstSession >= a.steps)
    throw BadArgument("--first-session: expected < --steps = " + std::to_string(a.steps) + ", got " +
                      std::to_string(a.firstSession));
  // A query segment lies within one episode, and the first session needs one episode's steps.
  const std::int64_t episode = env.maxEpisodeSteps();
  if (usesModel && a.segmentLength > episode)
    throw BadArgument("--segment-length: expected <= the episode length " + std::to_string(episode) + " (" + a.env +
                      (a.episodeSteps > 0 ? ", --episode-steps" : "") + "), got " + std::to_string(a.segmentLength));
  const PreferenceRLOptions options = trainerOptions(a);
  if (usesModel && options.firstSession() < a.segmentLength)
    throw BadArgument("--segment-length: expected <= the steps before the first session " +
                      std::to_string(options.firstSession()) + " (--warmup, --pre-explore, --first-session), got " +
                      std::to_string(a.segmentLength));
  options.validate();
  sacOptions(a).validate();
  // Memory, before allocating: the replay buffer (s, a, r, s' and flags per step, floats) and
  // the reward ensemble with its Adam moments (3 copies of the parameters).
  const auto obs = static_cast<double>(env.observationDim()), act = static_cast<double>(env.actionDim());
  checkMemory("--steps", "a replay buffer of " + std::to_string(a.steps) + " steps",
              static_cast<double>(a.steps) * (2.0 * obs + act + 2.0) * sizeof(float));
  std::vector<Eigen::Index> sizes{env.observationDim() + env.actionDim()};
  sizes.insert(sizes.end(), a.rewardHidden.begin(), a.rewardHidden.end());
  sizes.push_back(1);
  if (usesModel)
    checkMemory("--reward-hidden", "a reward model of " + std::to_string(a.ensemble) + " x " + listText(sizes),
                3.0 * static_cast<double>(a.ensemble) * mlpParameters(sizes) * sizeof(float));
  std::vector<Eigen::Index> sacSizes{env.observationDim() + env.actionDim()};
  sacSizes.insert(sacSizes.end(), a.sacHidden.begin(), a.sacHidden.end());
  sacSizes.push_back(1);
  checkMemory("--sac-hidden", "SAC's networks " + listText(sacSizes),
              3.0 * 5.0 * mlpParameters(sacSizes) * sizeof(float));  // actor, 2 critics, 2 targets

  Model model(Model::Network(sizes), a.ensemble, BradleyTerry({.labelSmoothing = a.labelSmoothing}));

  std::optional<std::string> sha256;
  std::optional<FewShot> fewshot;
  std::optional<Continual> continual;
  if (needsCheckpoint) {
    if (a.pretrained.empty())
      throw BadArgument("--pretrained: required by --method " + a.method + " (a checkpoint written by pretrain)");
    if (!fs::is_regular_file(a.pretrained))
      throw BadArgument("--pretrained: no such file `" + a.pretrained.string() + "`");
    try {
      const std::string bytes = readFile(a.pretrained);
      sha256 = sha256Hex(bytes);
      const MetaCheckpoint<float> c = loadMetaCheckpoint<float>(a.pretrained);
      // The family: recorded in the checkpoint (format 2), else in pretrain's sidecar if present.
      std::string trained = c.taskFamily, source = "the checkpoint";
      const fs::path side = a.pretrained.string() + ".json";
      if (trained.empty() && fs::exists(side)) {
        try {
          trained = nlohmann::json::parse(readFile(side)).at("env").get<std::string>();
          source = side.string();
        } catch (const std::exception& e) {
          throw BadArgument("--pretrained: unreadable sidecar `" + side.string() + "` (" + oneLine(e.what()) + ")");
        }
      }
      try {
        checkTaskFamily("--pretrained: `" + a.pretrained.string() + "` (" + source + ")", a.env, trained);
      } catch (const FormatError& e) {
        throw BadArgument(e.what());
      }
      const auto width = env.observationDim() + env.actionDim();
      if (!c.architecture.sizes.empty() && c.architecture.sizes.front() != width)
        throw BadArgument("--pretrained: `" + a.pretrained.string() + "` holds a reward model for inputs of width " +
                          std::to_string(c.architecture.sizes.front()) + ", env " + a.env + " needs " +
                          std::to_string(width) + " (observation + action)");
      checkArchitecture("--pretrained `" + a.pretrained.string() + "`", ModelArchitecture::of(model), c.architecture);
      if (a.method == "fewshot") {
        FewShot::Options fo = a.fewshot;
        fo.threads = a.threads;
        fewshot.emplace(FewShot::fromCheckpoint(model, a.pretrained, PerTensorLr({.positive = c.positiveRates}), fo));
      } else {
        continual.emplace(model, c.theta, Continual::Options{.threads = a.threads});
      }
    } catch (const FormatError& e) {
      // Only a model of another shape can be fixed by other flags; a damaged file cannot.
      const std::string m = e.what();
      throw BadArgument("--pretrained: " + m +
                        (m.find("other architecture: layer sizes") != std::string::npos ||
                                 m.find("other architecture: ensemble size") != std::string::npos
                             ? " (pass the --reward-hidden and --ensemble the checkpoint was trained with)"
                             : ""));
    } catch (const IoError& e) {
      throw BadArgument(std::string("--pretrained: ") + e.what());
    }
  } else if (usesModel) {
    Rng init(a.seed ^ 0xC0FFEEull);  // PEBBLE's random start, from its own stream
    continual.emplace(Continual::fromRandom(model, init, {.threads = a.threads}));
  }
  const nlohmann::json args = runArguments(a, goal, sha256);
  const bool resuming = checkRunFolder(a.out, args);

  // 2. The run.
  checkWritableFolder("--out", a.out);  // creates it
  for (const char* f : {"run.json", "summary.json"}) removeStaleTemporaries(a.out / f);  // a kill mid-write
  if (!resuming) {
    nlohmann::json rj;
    rj["program"] = "fewshot_pbrl";
    rj["arguments"] = args;
    rj["pretrained"] = a.pretrained.string();
    writeFileAtomically(a.out / "run.json", rj.dump(2) + "\n");
  }
  std::cerr << "fewshot_pbrl: " << (resuming ? "resuming " : "") << a.method << " on " << a.env << " goal "
            << goal.toString() << ", seed " << a.seed << ", " << a.steps << " steps"
            << (a.method == "sac" ? std::string(" on the true reward")
                                  : ", " + std::to_string(a.queries) + " queries (" + std::to_string(a.perSession) +
                                        " every " + std::to_string(a.sessionEvery) + " steps) from the " + a.teacher +
                                        " teacher, " + a.sampler + " sampler")
            << " -> " << a.out.string() << "\n";
  env.setTask(goal);
  const RunSummary s = a.method == "fewshot" ? runTrainer<FewShot>(a, env, std::move(fewshot))
                                             : runTrainer<Continual>(a, env, std::move(continual));
  if (s.stoppedEarly) {
    std::cerr << "fewshot_pbrl: stopped at step " << s.envSteps << " (--stop-at-step); rerun to resume\n";
    return 0;
  }
  nlohmann::json j;
  j["env"] = a.env;
  j["method"] = a.method;
  j["seed"] = a.seed;
  j["goal"] = goal.params;
  j["queries_asked"] = s.queriesAsked;
  j["queries_labelled"] = s.queriesLabelled;
  j["queries_skipped"] = s.queriesSkipped;
  j["sessions"] = s.sessions;
  j["env_steps"] = s.envSteps;
  j["final_eval_return"] = s.finalEval.meanReturn;
  j["final_success_rate"] = s.finalEval.successRate;
  j["final_goal_distance"] = s.finalEval.finalGoalDistance;
  j["teacher"] = a.teacher;
  j["sampler"] = a.sampler;
  j["wall_seconds"] = s.wallSeconds;
  const EvaluationResult random = evaluateRandomPolicy(env, std::max(a.evalEpisodes, 20), a.seed);
  j["random_policy_return"] = random.meanReturn;
  j["random_policy_success_rate"] = random.successRate;
  writeFileAtomically(a.out / "summary.json", j.dump(2) + "\n");
  std::cout << "fewshot_pbrl: " << a.method << " on " << a.env << " goal " << goal.toString() << ": return "
            << fixed(s.finalEval.meanReturn, 2) << ", success " << fixed(s.finalEval.successRate, 2)
            << ", goal distance " << fixed(s.finalEval.finalGoalDistance, 4) << ", queries " << s.queriesAsked
            << " (labelled " << s.queriesLabelled << "), " << s.envSteps << " steps, " << fixed(s.wallSeconds, 1)
            << " s -> " << (a.out / "summary.json").string() << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Preference-based RL on one task: few-shot adaptation of a meta-learned reward model (fewshot),\n"
               "PEBBLE from scratch (pebble), PEBBLE from the meta-learned start (init), or SAC on the true\n"
               "reward (sac).  Defaults: the paper's settings for the chosen --env (flags marked `per --env`\n"
               "take the family's value unless given)."};
  using metapref::FamilyDefaults;
  app.get_formatter()->column_width(34);
  Args a;
  const std::vector<std::string> envs = metapref::EnvironmentRegistry::builtin().names();
  std::vector<std::string> teachers = metapref::NoisyTeacherOptions::presetNames();
  teachers.push_back("web");
  teachers.push_back("terminal");
  app.add_option("--env", a.env, "task family (the built-in registry's names)")
      ->capture_default_str()->check(CLI::IsMember(envs));
  app.add_option("--method", a.method, "fewshot, pebble, init or sac")
      ->capture_default_str()->check(CLI::IsMember({"fewshot", "pebble", "init", "sac"}));
  app.add_option("--pretrained", a.pretrained, "meta-learned checkpoint from pretrain (required by fewshot and init)");
  app.add_option("--out", a.out, "run folder (created; rerun to resume)")->required();
  listOption(app, "--goal", a.goal,
                 "task parameters A[,B[,C]] (default: the family's evaluation task, e.g. -0.75,0.8 for point_mass, "
                 "1.5 for cheetah_velocity); point mass goals in [-1,1]^2, barrier gx in [-1,1] and gy in (0,1], "
                 "reacher theta in [0,2pi] and rho with 0.2 rho in [0.05,0.2], cheetah_velocity v* in [0.25,2.75], "
                 "panda_reach (gx,gy,gz) in [0.1,1]x[-0.4,0.4]x[0.12,1], panda_push (gx,gy) in "
                 "[0.25,0.65]x[-0.35,0.35]", -1e6, 1e6, 1, 3);
  app.add_option("--queries", a.queries,
                 "total feedback budget (skipped queries count); " +
                     perFamily([](const FamilyDefaults& d) { return numText(double(d.queries)); }))
      ->check(atLeast(1));
  app.add_option("--per-session", a.perSession,
                 "queries per session M; " + perFamily([](const FamilyDefaults& d) { return numText(double(d.perSession)); }))
      ->check(atLeast(1));
  app.add_option("--session-every", a.sessionEvery,
                 "steps between sessions K; " +
                     perFamily([](const FamilyDefaults& d) { return numText(double(d.sessionEvery)); }))
      ->check(atLeast(1));
  app.add_option("--steps", a.steps,
                 "environment steps; " + perFamily([](const FamilyDefaults& d) { return std::to_string(d.steps); }))
      ->check(atLeast(1));
  app.add_option("--warmup", a.warmup,
                 "random-action steps before the agent acts and learns; " +
                     perFamily([](const FamilyDefaults& d) { return std::to_string(d.warmupSteps); }))
      ->check(atLeast(0));
  app.add_option("--pre-explore", a.preExplore,
                 "PEBBLE's unsupervised pre-exploration: steps after the warm-up on the k-NN state-entropy reward, "
                 "then a critic reset (0: off, as in the authors' configs; B-Pref uses 9000)")
      ->capture_default_str()->check(atLeast(0));
  app.add_option("--first-session", a.firstSession,
                 "step of the first session (-1: the end of the warm-up and the pre-exploration)")
      ->capture_default_str()->check(atLeast(-1));
  app.add_option("--teacher", a.teacher,
                 "oracle (scripted, 0.99-discounted) or a B-Pref preset: mistake, noisy, skip, myopic, equal")
      ->capture_default_str()->check(CLI::IsMember(teachers));
  a.knobs.add(app);
  app.add_option("--host", a.host, "--teacher web: address to serve the page on")->capture_default_str();
  app.add_option("--port", a.port, "--teacher web: port (0: any free one, printed)")->capture_default_str()
      ->check(inRange(0, 65535));
  app.add_option("--token", a.token, "--teacher web: access token required by the page's API (default: a random one, in the printed URL)");
  app.add_flag("--no-token", a.noToken, "--teacher web: serve without a token (only on a loopback --host)");
  app.add_flag("--hide-goal", a.hideGoal, "--teacher web/terminal: do not draw the task's target for the person (drawn by default)");
  app.add_option("--sampler", a.sampler, "query sampler after the uniform first session: disagreement, uniform, "
                                         "entropy or kcenter")
      ->capture_default_str()->check(CLI::IsMember({"disagreement", "uniform", "entropy", "kcenter"}));
  app.add_option("--uniform-queries", a.uniformQueries, "sessions stay uniform while fewer queries were asked")
      ->capture_default_str()->check(atLeast(0));
  app.add_option("--seed", a.seed, "random seed")->capture_default_str()->check(anyOf<std::uint64_t>());
  app.add_option("--threads", a.threads, "worker threads (results do not depend on it)")
      ->capture_default_str()->check(inRange(1, 256));
  app.add_option("--eval-every", a.evalEvery,
                 "steps between evaluations; " +
                     perFamily([](const FamilyDefaults& d) { return std::to_string(d.evalEvery); }))
      ->check(atLeast(1));
  app.add_option("--eval-episodes", a.evalEpisodes,
                 "deterministic episodes per evaluation; " +
                     perFamily([](const FamilyDefaults& d) { return std::to_string(d.evalEpisodes); }))
      ->check(inRange(1, 100000));
  app.add_option("--checkpoint-every", a.checkpointEvery, "steps between checkpoints (0: after sessions only)")
      ->capture_default_str()->check(atLeast(0));
  app.add_option("--segment-length", a.segmentLength,
                 "steps per query segment; " +
                     perFamily([](const FamilyDefaults& d) { return std::to_string(d.segmentLength); }))
      ->check(inRange(1, 100000));
  app.add_option("--episode-steps", a.episodeSteps, "episode time limit (0: the env's own: " + episodeLengths() + ")")
      ->capture_default_str()->check(inRange(0, 1 << 30));
  listOption(app, "--sac-hidden", a.sacHidden,
                 "SAC actor and critic hidden widths; " + perFamily([](const FamilyDefaults& d) { return listText(d.sacHidden, ','); }), Eigen::Index{1}, Eigen::Index{1} << 16);
  app.add_option("--batch-size", a.batchSize, "SAC batch size")
      ->capture_default_str()->check(inRange(Eigen::Index{1}, Eigen::Index{1} << 24));
  listOption(app, "--reward-hidden", a.rewardHidden, "reward network hidden widths (must match --pretrained)", Eigen::Index{1}, Eigen::Index{1} << 16);
  app.add_option("--ensemble", a.ensemble, "reward ensemble members E (must match --pretrained)")
      ->capture_default_str()->check(inRange(1, 64));
  app.add_option("--label-smoothing", a.labelSmoothing, "Bradley-Terry label smoothing m: targets (1 - 2m) y + m")
      ->capture_default_str()->check(inRange(0.0, 0.499999));
  app.add_option("--reward-scale", a.rewardScale,
                 "learned reward = scale * mean_e r_e + shift; " +
                     perFamily([](const FamilyDefaults& d) { return numText(d.rewardScale); }))
      ->check(inRange(-1e6, 1e6));
  app.add_option("--reward-shift", a.rewardShift,
                 "(see --reward-scale); " + perFamily([](const FamilyDefaults& d) { return numText(d.rewardShift); }))
      ->check(inRange(-1e6, 1e6));
  app.add_option("--reward-mode", a.rewardMode, "on-batch (the authors') or relabel (B-Pref's)")
      ->capture_default_str()->check(CLI::IsMember({"on-batch", "relabel"}));
  app.add_option("--fewshot-target", a.fewshot.targetAccuracy,
                 "fewshot: the adaptation stops when an epoch's accuracy reaches it")
      ->capture_default_str()->check(inRange(0.0, 1.0));
  app.add_option("--fewshot-min-steps", a.fewshot.minInnerSteps,
                 "fewshot: learned-rate steps before the accuracy rule may stop (0: the authors' rule; the "
                 "checkpoint's K restores meta-training's)")
      ->capture_default_str()->check(inRange(0, 1 << 20));
  app.add_option("--fewshot-fallback-epochs", a.fewshot.epochsBeforeFallback,
                 "fewshot: learned-rate epochs before the Adam fallback")
      ->capture_default_str()->check(inRange(0, 1 << 20));
  app.add_option("--stop-at-step", a.stopAtStep, "")->group("");  // hidden: stop as if killed (tests)
  return program::parseAndRun(
      "fewshot_pbrl", app, argc, argv,
      [&] {
        applyFamilyDefaults(a, app, metapref::EnvironmentRegistry::builtin().defaults(a.env));
        a.knobs.collect(app);
      },
      [&] { return run(a); });
}
