/**
 * @file trainer/preference_rl.hpp
 * @brief Algorithm 1 of the paper: few-shot preference-based RL with a meta-learned reward
 *        model, and its baselines, in one loop.  MIT License.
 *
 * For t = 0 .. T-1 (W warm-up steps, P pre-exploration steps, E = W + P):
 *   1. act: uniform random actions during the warm-up, the agent's sampled action after it;
 *      step the environment and store (s, a, r, s', terminated, truncated) in the replay buffer;
 *   2. every K steps from the first session on (by default at step E), while the budget lasts
 *      and the teacher has not stopped: a session of M queries - the sampler picks pairs of
 *      segments from the agent's own buffer, the teacher labels them (skipped ones count
 *      against the budget and are not stored), the updater refreshes the reward model on all
 *      labels so far, and the learned reward source takes the new parameters;
 *   3. after the warm-up, one agent update per step: at steps W+1 .. E on PEBBLE's intrinsic
 *      state-entropy reward (rl/state_entropy.hpp; optional, P = 0 by default), then on the
 *      learned reward (or on the true reward for the SAC oracle, which has no updater and asks
 *      no queries).  At the end of step E, after its update, the critics, their targets and
 *      the critic optimiser are reset (Sac::resetCritic) and `updatesAfterReset` learned-reward
 *      updates follow at once (B-Pref's reset_update), so training from step E+1 on starts
 *      from fresh critics.  This is B-Pref's order at that step (first session and reward
 *      learning, then the critic reset, then learned-reward updates);
 *   4. every `evalEvery` steps, a deterministic evaluation on the true reward, appended to
 *      metrics.csv; every `checkpointEvery` steps and after every session, a checkpoint.  Each
 *      session also appends a row to sessions.csv (trainer/session_log.hpp: the reward model's
 *      loss and accuracy before and after its update, SAC's latest losses and alpha).
 *
 * Methods are updater choices: FewShotAdapter (reset to the meta-learned model and adapt: the
 * paper's method), ContinualAdam from a random start (PEBBLE) or from the meta-learned start
 * (Init), and no updater (SAC on the true reward).
 *
 * Resume: a run folder holds checkpoint.bin (written atomically), metrics.csv and labels.log
 * (both append-only and flushed, every line with its CRC-32).  run() on a folder with a
 * checkpoint continues from it with the same random stream, and sessions logged after that
 * checkpoint are replayed, not re-asked (labels.log holds one line per session, with the count
 * of random values its teacher drew, which the replay skips), so a run killed at any point and
 * restarted loses no labelled query, asks none twice and ends as an uninterrupted run would,
 * also with a teacher that draws random numbers (the pre-exploration's running standard deviation and phase are in
 * the checkpoint).  The checkpoint records the run's identity (environment, task, method,
 * updater kind, seed and the options that shape the run before totalSteps), and a resume with
 * other ones is refused with an InvalidArgument naming the first difference; totalSteps,
 * evalEvery, evalEpisodes and checkpointEvery may change between restarts.
 */
#ifndef METAPREF_TRAINER_PREFERENCE_RL_HPP
#define METAPREF_TRAINER_PREFERENCE_RL_HPP

#include <chrono>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <iomanip>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/meta/adapter.hpp"
#include "metapref/meta/concepts.hpp"
#include "metapref/meta/types.hpp"
#include "metapref/query/sampler.hpp"
#include "metapref/rl/replay_buffer.hpp"
#include "metapref/rl/reward_source.hpp"
#include "metapref/rl/sac.hpp"
#include "metapref/rl/state_entropy.hpp"
#include "metapref/teacher/concepts.hpp"
#include "metapref/teacher/scripted.hpp"
#include "metapref/trainer/label_log.hpp"
#include "metapref/trainer/metrics.hpp"
#include "metapref/trainer/session_log.hpp"

namespace metapref {

//! Hyperparameters of one run of Algorithm 1.
struct PreferenceRLOptions {
  std::int64_t totalSteps = 250000;     //!< environment steps T
  std::int64_t warmupSteps = 10000;     //!< W: uniform random actions, no agent updates
  /**
   * P: PEBBLE's unsupervised pre-exploration after the warm-up (0: off, the paper's setting):
   * the agent acts and updates on the state-entropy reward at steps W+1 .. W+P, then its
   * critics are reset.  Needs W + P < totalSteps.
   */
  std::int64_t preExplorationSteps = 0;
  //! SAC updates on the learned (or true) reward right after the critic reset that ends the
  //! pre-exploration, before the next step (B-Pref's reset_update = 100); only with P > 0, >= 0.
  std::int64_t updatesAfterReset = 100;
  //! k and subset size of the intrinsic reward; its threads are at least the agent's (results do
  //! not depend on them).
  rl::StateEntropyReward::Options stateEntropy{};
  std::int64_t firstSessionAt = -1;     //!< step of the first session (-1: W + P; else >= W + P)
  std::int64_t sessionEvery = 20000;    //!< K: steps between sessions
  Eigen::Index perSession = 6;          //!< M: queries per session
  std::int64_t budget = 36;             //!< total queries (skipped ones included)
  Eigen::Index segmentLength = 10;      //!< steps per segment
  std::int64_t evalEvery = 8000;        //!< steps between evaluations
  int evalEpisodes = 10;                //!< deterministic episodes per evaluation
  std::int64_t checkpointEvery = 10000; //!< steps between checkpoints (0: only after sessions)
  double rewardScale = 2.0;             //!< learned reward = scale * mean_e r_e + shift
  double rewardShift = -2.0;
  rl::RewardMode rewardMode = rl::RewardMode::OnBatch;
  std::int64_t bufferCapacity = 1000000;  //!< replay capacity (>= totalSteps keeps everything)
  std::uint64_t seed = 0;               //!< seeds the run's random stream
  /**
   * The method's name, recorded in the checkpoint so that a resume as another method is refused
   * (e.g. "fewshot", "pebble", "init", "sac": PEBBLE and Init are the same updater type with
   * other starts); empty: the updater kind alone ("few_shot_adapter", "continual_adam", the
   * updater's name() or "custom"; "none" for the SAC oracle).  At most 256 characters.
   */
  std::string method;

  void validate() const {
    constexpr std::string_view where = "metapref::PreferenceRLOptions::validate()";
    if (totalSteps < 1) detail::fail(where, "totalSteps", ">= 1", totalSteps);
    if (warmupSteps < 0) detail::fail(where, "warmupSteps", ">= 0", warmupSteps);
    if (preExplorationSteps < 0) detail::fail(where, "preExplorationSteps", ">= 0", preExplorationSteps);
    if (updatesAfterReset < 0) detail::fail(where, "updatesAfterReset", ">= 0", updatesAfterReset);
    if (preExplorationSteps > 0 &&
        (preExplorationSteps >= totalSteps || warmupSteps >= totalSteps - preExplorationSteps))
      detail::fail(where, "preExplorationSteps",
                   "< totalSteps - warmupSteps = " + detail::str(totalSteps) + " - " + detail::str(warmupSteps) +
                       " (the phase and its critic reset end within the run)",
                   preExplorationSteps);
    try {
      stateEntropy.validate();
    } catch (const InvalidArgument& e) {
      detail::fail(where, std::string("stateEntropy: ") + e.what());
    }
    if (firstSessionAt < -1) detail::fail(where, "firstSessionAt", ">= -1", firstSessionAt);
    if (preExplorationSteps > 0 && firstSessionAt >= 0 && firstSessionAt < warmupSteps + preExplorationSteps)
      detail::fail(where, "firstSessionAt",
                   "-1 or >= warmupSteps + preExplorationSteps = " + detail::str(warmupSteps + preExplorationSteps) +
                       " (feedback starts after the pre-exploration)",
                   firstSessionAt);
    if (sessionEvery < 1) detail::fail(where, "sessionEvery", ">= 1", sessionEvery);
    if (perSession < 1) detail::fail(where, "perSession", ">= 1", perSession);
    if (budget < 0) detail::fail(where, "budget", ">= 0", budget);
    if (segmentLength < 1) detail::fail(where, "segmentLength", ">= 1", segmentLength);
    if (evalEvery < 1) detail::fail(where, "evalEvery", ">= 1", evalEvery);
    if (evalEpisodes < 1) detail::fail(where, "evalEpisodes", ">= 1", evalEpisodes);
    if (checkpointEvery < 0) detail::fail(where, "checkpointEvery", ">= 0", checkpointEvery);
    if (!std::isfinite(rewardScale)) detail::fail(where, "rewardScale", "a finite value", rewardScale);
    if (!std::isfinite(rewardShift)) detail::fail(where, "rewardShift", "a finite value", rewardShift);
    if (bufferCapacity < 1) detail::fail(where, "bufferCapacity", ">= 1", bufferCapacity);
    if (method.size() > 256) detail::fail(where, "length of `method`", "<= 256", method.size());
  }
  //! The step E = W + P that ends the pre-exploration (W when there is none).
  std::int64_t preExplorationEnd() const { return warmupSteps + preExplorationSteps; }
  //! The step of the first session.
  std::int64_t firstSession() const { return firstSessionAt < 0 ? preExplorationEnd() : firstSessionAt; }
};

//! What the progress callback sees (after every evaluation and every session).
struct RunProgress {
  std::int64_t envSteps = 0;
  std::int64_t totalSteps = 0;
  std::int64_t sessions = 0;
  MetricsRow last;           //!< the latest metrics (eval fields from the latest evaluation)
  std::string event;         //!< "eval" or "session"
};

//! The end state of a run (summary.json of the programs).
struct RunSummary {
  std::int64_t envSteps = 0;
  std::int64_t queriesAsked = 0;
  std::int64_t queriesLabelled = 0;
  std::int64_t queriesSkipped = 0;
  std::int64_t sessions = 0;
  EvaluationResult finalEval;
  double wallSeconds = 0.0;
  bool resumed = false;      //!< the run continued from a checkpoint
  bool stoppedEarly = false; //!< run() returned at stopAtStep, before totalSteps
};

namespace detail {
//! The updater kind recorded in run checkpoints: the library's updaters by type, others by name().
template <class U>
struct UpdaterKind {
  static std::string of(const U& u) {
    if constexpr (requires { { u.name() } -> std::convertible_to<std::string>; })
      return std::string(u.name());
    else
      return "custom";
  }
};
template <class M, class L>
struct UpdaterKind<FewShotAdapter<M, L>> {
  static std::string of(const FewShotAdapter<M, L>&) { return "few_shot_adapter"; }
};
template <class M>
struct UpdaterKind<ContinualAdam<M>> {
  static std::string of(const ContinualAdam<M>&) { return "continual_adam"; }
};
}  // namespace detail

/**
 * Deterministic evaluation of a policy on the true reward: `episodes` episodes of `env` (already
 * on its task) with action = policy(observation).  Resets draw from `rng`.
 */
template <class Env, class Policy>
EvaluationResult evaluatePolicy(Env& env, Policy&& policy, int episodes, Rng& rng) {
  EvaluationResult r;
  for (int e = 0; e < episodes; ++e) {
    Observation obs = env.reset(rng);
    double ret = 0.0, dist = 0.0;
    bool success = false;
    for (;;) {
      const StepResult s = env.step(policy(obs));
      ret += s.reward;
      success = success || s.info.success;
      dist = s.info.goalDistance;
      obs = s.observation;
      if (s.done()) break;
    }
    r.meanReturn += ret;
    r.successRate += success ? 1.0 : 0.0;
    r.finalGoalDistance += dist;
  }
  r.episodes = episodes;
  r.meanReturn /= episodes;
  r.successRate /= episodes;
  r.finalGoalDistance /= episodes;
  return r;
}

/**
 * Algorithm 1.
 * @tparam Env an Environment (e.g. AnyEnvironment).
 * @tparam Updater a RewardUpdater (FewShotAdapter, ContinualAdam); absent for the SAC oracle.
 * @tparam Sampler a query sampler (e.g. query::DisagreementSampler), wrapped in QuerySchedule.
 * @tparam TeacherType a Teacher (scripted, noisy, or a person).
 */
template <class Env, class Updater, class Sampler, class TeacherType>
class PreferenceRL {
  static_assert(Environment<Env>, "metapref::PreferenceRL: Env must model metapref::Environment (envs/concepts.hpp)");
  static_assert(RewardUpdater<Updater>,
                "metapref::PreferenceRL: Updater must model metapref::RewardUpdater: update(labels, rng), "
                "parameters(), model() (meta/concepts.hpp)");
  static_assert(Teacher<TeacherType>,
                "metapref::PreferenceRL: TeacherType must model metapref::Teacher (teacher/concepts.hpp)");

 public:
  using Model = typename Updater::Model;
  using Agent = rl::Sac<float>;
  using Options = PreferenceRLOptions;
  using ProgressCallback = std::function<void(const RunProgress&)>;

  /**
   * @param env the environment, already set to the task to learn;
   * @param agentOptions SAC hyperparameters; @param updater the reward updater, or std::nullopt
   * for SAC on the true reward; @param schedule the query schedule; @param teacher who answers;
   * @param options the run's hyperparameters; @param runDir the run folder ("" for none).
   */
  PreferenceRL(Env env, typename Agent::Options agentOptions, std::optional<Updater> updater,
               query::QuerySchedule<Sampler> schedule, TeacherType teacher, Options options,
               std::filesystem::path runDir = {})
      : env_(std::move(env)),
        evalEnv_(env_),
        options_(options),
        agentOptions_(std::move(agentOptions)),
        updater_(std::move(updater)),
        schedule_(std::move(schedule)),
        teacher_(std::move(teacher)),
        runDir_(std::move(runDir)),
        rng_(options.seed),
        buffer_(env_.observationDim(), env_.actionDim(), {.capacity = static_cast<Eigen::Index>(options.bufferCapacity)}),
        agent_(env_.observationDim(), env_.actionDim(), agentOptions_, rng_) {
    options_.validate();
    entropy_ = rl::StateEntropyReward(options_.stateEntropy);
    entropy_.setThreads(std::max(options_.stateEntropy.threads, agentOptions_.threads));
    if (updater_) {
      detail::checkSize("metapref::PreferenceRL::PreferenceRL()", "reward model input width (obs + action)",
                        env_.observationDim() + env_.actionDim(), updater_->model().inputDim());
      source_.emplace(updater_->model(), updater_->parameters(),
                      typename rl::LearnedReward<Model>::Options{
                          .scale = options_.rewardScale, .shift = options_.rewardShift, .mode = options_.rewardMode});
    }
    if (!runDir_.empty()) std::filesystem::create_directories(runDir_);
    metrics_ = MetricsLog(runDir_.empty() ? std::filesystem::path{} : runDir_ / "metrics.csv");
    labelLog_ = LabelLog(runDir_.empty() ? std::filesystem::path{} : runDir_ / "labels.log");
    sessionLog_ = SessionLog(runDir_.empty() ? std::filesystem::path{} : runDir_ / "sessions.csv");
  }

  const Options& options() const { return options_; }
  const Agent& agent() const { return agent_; }
  const rl::ReplayBuffer<float>& buffer() const { return buffer_; }
  const std::optional<Updater>& updater() const { return updater_; }
  //! Every labelled comparison so far (skipped ones are not stored).
  const std::vector<Comparison>& labels() const { return labelled_; }
  std::int64_t step() const { return t_; }
  std::int64_t queriesAsked() const { return asked_; }
  std::int64_t sessions() const { return sessions_; }
  //! The last reward update's report.
  const UpdateReport& lastUpdate() const { return lastReport_; }
  //! The pre-exploration's intrinsic reward (its running moments count every distance used).
  const rl::StateEntropyReward& stateEntropy() const { return entropy_; }
  //! Whether the pre-exploration has ended with its critic reset (false while P = 0).
  bool preExplorationDone() const { return criticReset_; }
  //! The method name recorded in the checkpoint (options().method, or the updater kind).
  std::string methodName() const { return options_.method.empty() ? updaterKind() : options_.method; }
  //! The updater kind recorded in the checkpoint ("none" for the SAC oracle).
  std::string updaterKind() const { return updater_ ? detail::UpdaterKind<Updater>::of(*updater_) : "none"; }
  //! Sets the progress callback (library code prints nothing).
  void onProgress(ProgressCallback cb) { progress_ = std::move(cb); }
  /**
   * Makes run() return when the step counter reaches `step`, as if the process were killed there
   * (for resume tests and time-sliced runs); -1 disables it.
   */
  void stopAtStep(std::int64_t step) { stopAt_ = step; }
  //! The checkpoint file of the run folder.
  std::filesystem::path checkpointPath() const { return runDir_ / "checkpoint.bin"; }

  /**
   * Runs (or resumes) the loop to options().totalSteps.
   */
  RunSummary run() {
    RunSummary summary;
    // A kill while a checkpoint was written leaves its temporary file: remove the unheld ones.
    if (!runDir_.empty()) removeStaleTemporaries(checkpointPath());
    if (!runDir_.empty() && std::filesystem::exists(checkpointPath())) {
      loadCheckpoint();
      summary.resumed = true;
    } else if (!started_) {
      obs_ = env_.reset(rng_);
      started_ = true;
    }
    const auto wallStart = std::chrono::steady_clock::now();
    const double wallBefore = wall_;
    auto wallNow = [&] {
      return wallBefore + std::chrono::duration<double>(std::chrono::steady_clock::now() - wallStart).count();
    };
    const Eigen::VectorXd lo = env_.actionLow(), hi = env_.actionHigh();
    Eigen::VectorXd action(env_.actionDim());
    while (t_ < options_.totalSteps) {
      if (stopAt_ >= 0 && t_ >= stopAt_) {
        wall_ = wallNow();
        summary.stoppedEarly = true;
        return finish(summary);
      }
      // 1. act and store.
      if (t_ < options_.warmupSteps) {
        for (Eigen::Index j = 0; j < action.size(); ++j) action(j) = uniform(rng_, lo(j), hi(j));
      } else {
        agent_.act(obs_, rng_, action);
      }
      const StepResult s = env_.step(action);
      buffer_.add(obs_, action, s.reward, s.observation, s.terminated, s.truncated);
      episodeReturn_ += s.reward;
      if (s.done()) {
        recentReturns_.push_back(episodeReturn_);
        if (recentReturns_.size() > 10) recentReturns_.pop_front();
        episodeReturn_ = 0.0;
        obs_ = env_.reset(rng_);
      } else {
        obs_ = s.observation;
      }
      ++t_;
      // 2. feedback session.
      const std::int64_t first = options_.firstSession();
      bool checkpointDue = options_.checkpointEvery > 0 && t_ % options_.checkpointEvery == 0;
      if (updater_ && !stopped_ && asked_ < options_.budget && t_ >= first && (t_ - first) % options_.sessionEvery == 0) {
        session();
        checkpointDue = true;
      }
      // 3. agent update: intrinsic reward at steps W+1 .. E, then the learned (or true) one.
      if (t_ > options_.warmupSteps && buffer_.size() >= 1) {
        if (t_ <= options_.preExplorationEnd())
          lastSac_ = agent_.update(buffer_, entropy_, rng_);
        else
          updateOnTaskReward();
      }
      // PEBBLE's critic reset ends the pre-exploration (after step E's update), followed by
      // B-Pref's extra updates on the task reward.
      if (options_.preExplorationSteps > 0 && !criticReset_ && t_ == options_.preExplorationEnd()) {
        agent_.resetCritic(rng_);
        criticReset_ = true;
        for (std::int64_t u = 0; u < options_.updatesAfterReset; ++u) updateOnTaskReward();
      }
      // 4. evaluation and checkpoints.
      if (t_ % options_.evalEvery == 0 || t_ == options_.totalSteps) {
        wall_ = wallNow();
        evaluateNow();
      }
      // Checkpoints hold whole iterations only, so a resumed run starts the next one.
      if (checkpointDue && t_ < options_.totalSteps) {
        wall_ = wallNow();
        saveCheckpoint();
      }
    }
    wall_ = wallNow();
    saveCheckpoint();
    return finish(summary);
  }

 private:
  RunSummary finish(RunSummary s) const {
    s.envSteps = t_;
    s.queriesAsked = asked_;
    s.queriesLabelled = labelledCount_;
    s.queriesSkipped = skipped_;
    s.sessions = sessions_;
    s.finalEval = lastEval_;
    s.wallSeconds = wall_;
    return s;
  }

  MetricsRow metricsRow() const {
    MetricsRow m;
    m.envSteps = t_;
    m.queriesAsked = asked_;
    m.queriesLabelled = labelledCount_;
    m.queriesSkipped = skipped_;
    m.teacherAgreement = decisive_ > 0 ? static_cast<double>(agree_) / static_cast<double>(decisive_) : 0.0;
    m.rewardAccuracy = lastReport_.finalAccuracy;
    m.rewardEpochs = lastReport_.epochs;
    m.eval = lastEval_;
    m.wallSeconds = wall_;
    return m;
  }

  // One agent update on the learned reward, or on the true one for the SAC oracle.
  void updateOnTaskReward() {
    if (source_)
      lastSac_ = agent_.update(buffer_, *source_, rng_);
    else
      lastSac_ = agent_.update(buffer_, trueReward_, rng_);
  }

  void evaluateNow() {
    // The evaluation's own stream: seeded from the run seed and the step, so evaluating never
    // moves the training stream (and a resumed run evaluates identically).
    Rng evalRng(options_.seed ^ (0x9E3779B97F4A7C15ull * static_cast<std::uint64_t>(t_ + 1)));
    evalEnv_.setTask(env_.task());
    Eigen::VectorXd a(env_.actionDim());
    lastEval_ = evaluatePolicy(evalEnv_, [&](const Observation& o) -> const Eigen::VectorXd& {
      agent_.evaluate(o, a);
      return a;
    }, options_.evalEpisodes, evalRng);
    const MetricsRow row = metricsRow();
    metrics_.append(row);
    if (progress_) progress_(RunProgress{t_, options_.totalSteps, sessions_, row, "eval"});
  }

  void session() {
    const Eigen::Index m = static_cast<Eigen::Index>(std::min<std::int64_t>(options_.perSession, options_.budget - asked_));
    if (buffer_.size() < options_.segmentLength + 1) return;
    query::QueryContext<Model> ctx;
    ctx.model = &updater_->model();
    ctx.parameters = &updater_->parameters();
    ctx.labelled = labelled_;
    ctx.queriesAsked = asked_;
    ctx.session = sessions_;
    std::vector<Comparison> queries = schedule_.select(buffer_, m, options_.segmentLength, ctx, rng_);
    if constexpr (MarginAwareTeacher<TeacherType>) {
      double mean = 0.0;
      for (double r : recentReturns_) mean += r;
      if (!recentReturns_.empty()) mean /= static_cast<double>(recentReturns_.size());
      teacher_.setMargin(adaptiveMargin(mean, options_.segmentLength, env_.maxEpisodeSteps()));
    }
    // Answers logged by an earlier (interrupted) run of this session are replayed, not re-asked;
    // the stream then skips the values the teacher drew, as if it had answered again.
    std::vector<Label> answers(queries.size(), Label::Skipped);
    bool stop = false;
    if (const LabelLog::Session* logged = labelLog_.find(sessions_)) {
      const std::string at = "`" + labelLog_.path().string() + "` line " + std::to_string(logged->line) + ": session " +
                             std::to_string(sessions_);
      if (logged->answers.size() > queries.size())
        detail::fail<FormatError>("metapref::PreferenceRL::session()", at + ": logged answers",
                                  "<= " + std::to_string(queries.size()) + " (the queries of this run)",
                                  logged->answers.size());
      for (std::size_t i = 0; i < logged->answers.size(); ++i) {
        const LabelLog::Entry& e = logged->answers[i];
        if (e.firstStart != queries[i].first.start || e.secondStart != queries[i].second.start)
          detail::fail<FormatError>("metapref::PreferenceRL::session()",
                                    at + ", query " + std::to_string(i) + ": logged buffer positions (the log holds another run's answers)",
                                    std::to_string(queries[i].first.start) + " " + std::to_string(queries[i].second.start),
                                    std::to_string(e.firstStart) + " " + std::to_string(e.secondStart));
        answers[i] = e.label;
      }
      rng_.discard(logged->draws);
      stop = logged->stop;
    } else {
      const Rng before = rng_;
      FeedbackSession fb = labelSession(teacher_, queries, rng_);
      if (fb.labels.size() > queries.size())
        detail::fail("metapref::PreferenceRL::session()", "labels returned by the teacher",
                     "<= " + std::to_string(queries.size()), fb.labels.size());
      LabelLog::Session record{
          .session = sessions_, .draws = detail::drawsBetween(before, rng_), .stop = fb.stop, .answers = {}};
      for (std::size_t i = 0; i < fb.labels.size(); ++i) {
        answers[i] = fb.labels[i];
        record.answers.push_back({fb.labels[i], queries[i].first.start, queries[i].second.start});
      }
      labelLog_.append(std::move(record));
      stop = fb.stop;
    }
    const ScriptedTeacher oracle;
    for (std::size_t i = 0; i < queries.size(); ++i) {
      ++asked_;
      if (answers[i] == Label::Skipped) {
        ++skipped_;
        continue;
      }
      ++labelledCount_;
      if (answers[i] == Label::FirstPreferred || answers[i] == Label::SecondPreferred) {
        ++decisive_;
        if (queries[i].first.hasRewards() && queries[i].second.hasRewards())
          agree_ += oracle.label(queries[i].first, queries[i].second, rng_) == answers[i] ? 1 : 0;
      }
      queries[i].label = answers[i];
      labelled_.push_back(std::move(queries[i]));
    }
    if (stop) stopped_ = true;
    ++sessions_;
    bool anyDecisive = false;
    for (const Comparison& c : labelled_)
      anyDecisive = anyDecisive || c.label == Label::FirstPreferred || c.label == Label::SecondPreferred;
    SessionRow row;
    row.session = sessions_ - 1;
    row.envSteps = t_;
    row.queriesAsked = asked_;
    row.labels = static_cast<std::int64_t>(labelled_.size());
    row.criticLoss = lastSac_.criticLoss;
    row.actorLoss = lastSac_.actorLoss;
    row.alpha = lastSac_.alpha;
    if (anyDecisive) {
      // The model on every label so far, before and after the update (no random draws).
      const auto batch = Model::Batch::fromComparisons(labelled_);
      const auto members = static_cast<double>(updater_->model().members());
      row.lossBefore = updater_->model().loss(updater_->parameters(), batch) / members;
      row.accuracyBefore = updater_->model().accuracy(updater_->parameters(), batch).memberMean;
      lastReport_ = updater_->update(labelled_, rng_);
      source_->update(updater_->parameters(), buffer_);
      row.updated = true;
      row.lossAfter = updater_->model().loss(updater_->parameters(), batch) / members;
      row.accuracyAfter = updater_->model().accuracy(updater_->parameters(), batch).memberMean;
      row.epochs = lastReport_.epochs;
      row.lastEpochLoss = lastReport_.finalLoss;
      row.lastEpochAccuracy = lastReport_.finalAccuracy;
      row.adamFallback = lastReport_.fellBackToAdam;
    }
    sessionLog_.append(row);
    if (progress_) progress_(RunProgress{t_, options_.totalSteps, sessions_, metricsRow(), "session"});
  }

  // ---- checkpoint ----
  static constexpr std::uint32_t kMagic = 0x4C52504Du;  // "MPRL"
  // Version 2 added the run's identity and the pre-exploration state, version 3 the last SAC
  // losses (for sessions.csv) with the one-line-per-session labels.log; older files are refused.
  static constexpr std::uint32_t kVersion = 3;

  //! What a resumed run must share with the run that wrote the checkpoint, as (name, value).
  std::vector<std::pair<std::string, std::string>> identity() const {
    auto num = [](const auto& v) {
      std::ostringstream os;
      os << std::setprecision(17) << v;
      return os.str();
    };
    const Options& o = options_;
    return {{"environment", std::string(env_.name())},
            {"method", methodName()},
            {"updater", updaterKind()},
            {"seed", num(o.seed)},
            {"warmupSteps", num(o.warmupSteps)},
            {"preExplorationSteps", num(o.preExplorationSteps)},
            {"updatesAfterReset", num(o.preExplorationSteps > 0 ? o.updatesAfterReset : 0)},
            {"stateEntropy.k", num(o.stateEntropy.k)},
            {"stateEntropy.candidates", num(o.stateEntropy.candidates)},
            {"stateEntropy.minStd", num(o.stateEntropy.minStd)},
            {"firstSession", num(o.firstSession())},
            {"sessionEvery", num(o.sessionEvery)},
            {"perSession", num(o.perSession)},
            {"budget", num(o.budget)},
            {"segmentLength", num(o.segmentLength)},
            {"rewardScale", num(o.rewardScale)},
            {"rewardShift", num(o.rewardShift)},
            {"rewardMode", o.rewardMode == rl::RewardMode::OnBatch ? "on_batch" : "relabel"},
            {"bufferCapacity", num(o.bufferCapacity)}};
  }

  static void writeSegment(BinaryWriter& w, const Segment& s) {
    w.put<std::int64_t>(s.observations.rows());
    w.put<std::int64_t>(s.observations.cols());
    w.put<std::int64_t>(s.actions.cols());
    w.put<std::int64_t>(s.rewards.size());
    w.putArray(s.observations.data(), static_cast<std::size_t>(s.observations.size()));
    w.putArray(s.actions.data(), static_cast<std::size_t>(s.actions.size()));
    w.putArray(s.rewards.data(), static_cast<std::size_t>(s.rewards.size()));
    w.put<std::int64_t>(s.task);
    w.put<std::int64_t>(s.start);
  }
  static Segment readSegment(BinaryReader& r) {
    Segment s;
    const auto k = r.get<std::int64_t>(), od = r.get<std::int64_t>(), ad = r.get<std::int64_t>(), nr = r.get<std::int64_t>();
    if (k < 0 || od < 0 || ad < 0 || (nr != 0 && nr != k) || k > (1 << 20) || od > (1 << 16) || ad > (1 << 16))
      detail::fail<FormatError>(r.where(), "segment shape", "consistent sizes", detail::str(k) + "x" + detail::str(od));
    s.observations.resize(k, od);
    s.actions.resize(k, ad);
    s.rewards.resize(nr);
    r.getArray(s.observations.data(), static_cast<std::size_t>(s.observations.size()));
    r.getArray(s.actions.data(), static_cast<std::size_t>(s.actions.size()));
    r.getArray(s.rewards.data(), static_cast<std::size_t>(s.rewards.size()));
    s.task = r.get<std::int64_t>();
    s.start = r.get<std::int64_t>();
    return s;
  }
  static void writeVector(BinaryWriter& w, const Eigen::VectorXd& v) {
    w.put<std::int64_t>(v.size());
    w.putArray(v.data(), static_cast<std::size_t>(v.size()));
  }
  static Eigen::VectorXd readVector(BinaryReader& r) {
    const auto n = r.get<std::int64_t>();
    if (n < 0 || static_cast<std::size_t>(n) > r.remaining() / sizeof(double))
      detail::fail<FormatError>(r.where(), "vector length", "<= remaining bytes", n);
    Eigen::VectorXd v(n);
    r.getArray(v.data(), static_cast<std::size_t>(n));
    return v;
  }

  void saveCheckpoint() const {
    if (runDir_.empty()) return;
    BinaryWriter w;
    w.put(kMagic);
    w.put(kVersion);
    const auto id = identity();
    w.put<std::uint32_t>(static_cast<std::uint32_t>(id.size()));
    for (const auto& [key, value] : id) {
      w.putString(key);
      w.putString(value);
    }
    env_.task().write(w);
    w.put<std::int64_t>(t_);
    w.put<std::int64_t>(asked_);
    w.put<std::int64_t>(labelledCount_);
    w.put<std::int64_t>(skipped_);
    w.put<std::int64_t>(decisive_);
    w.put<std::int64_t>(agree_);
    w.put<std::int64_t>(sessions_);
    w.put<std::uint8_t>(stopped_ ? 1 : 0);
    w.put<double>(wall_);
    w.put<double>(episodeReturn_);
    w.put<std::uint32_t>(static_cast<std::uint32_t>(recentReturns_.size()));
    for (double r : recentReturns_) w.put<double>(r);
    std::ostringstream rs;
    rs << rng_;
    w.putString(rs.str());
    writeVector(w, obs_);
    writeVector(w, env_.state());
    w.put<std::int32_t>(lastReport_.epochs);
    w.put<double>(lastReport_.finalAccuracy);
    w.put<double>(lastReport_.finalLoss);
    w.put<std::uint8_t>(lastReport_.fellBackToAdam ? 1 : 0);
    w.put<double>(lastEval_.meanReturn);
    w.put<double>(lastEval_.successRate);
    w.put<double>(lastEval_.finalGoalDistance);
    w.put<std::int32_t>(lastEval_.episodes);
    agent_.save(w);
    buffer_.save(w);
    w.put<std::uint64_t>(labelled_.size());
    for (const Comparison& c : labelled_) {
      writeSegment(w, c.first);
      writeSegment(w, c.second);
      w.put<std::int8_t>(static_cast<std::int8_t>(c.label));
    }
    w.put<std::uint8_t>(updater_ ? 1 : 0);
    if (updater_) {
      updater_->save(w);
      const auto& p = source_->parameters();
      w.put<std::int64_t>(p.size());
      w.putArray(p.data(), static_cast<std::size_t>(p.size()));
    }
    w.put<std::uint8_t>(criticReset_ ? 1 : 0);
    entropy_.save(w);
    w.put<double>(lastSac_.criticLoss);
    w.put<double>(lastSac_.actorLoss);
    w.put<double>(lastSac_.alpha);
    w.putChecksum();
    writeFileAtomically(checkpointPath(), w.bytes());
  }

  void loadCheckpoint() {
    const std::string bytes = readFile(checkpointPath());
    BinaryReader r(bytes, checkpointPath().string());
    r.verifyTrailingChecksum();
    if (r.get<std::uint32_t>() != kMagic)
      detail::fail<FormatError>(r.where(), "magic", "a metapref run checkpoint", "another file");
    const auto version = r.get<std::uint32_t>();
    if (version != kVersion)
      detail::fail<FormatError>(r.where(),
                                "format version (versions 1 and 2 are older metapref's; resume them with that version or "
                                "start a new run folder)",
                                kVersion, version);
    // The run's identity: expected = the checkpoint's value, got = this trainer's.
    const std::string where = "metapref::PreferenceRL::run()";
    const std::string other = "`" + checkpointPath().string() + "` holds a run with other arguments: ";
    const auto ours = identity();
    const auto n = r.get<std::uint32_t>();
    if (n > 1024) detail::fail<FormatError>(r.where(), "identity entries", "<= 1024", n);
    std::vector<std::pair<std::string, std::string>> theirs;
    for (std::uint32_t i = 0; i < n; ++i) {
      std::string key = r.getString(256);
      std::string value = r.getString(4096);
      theirs.emplace_back(std::move(key), std::move(value));
    }
    for (const auto& [key, value] : ours) {
      std::string stored = "(absent)";
      for (const auto& [k, v] : theirs)
        if (k == key) stored = v;
      if (stored != value) detail::fail(where, other + key, stored, value);
    }
    const Task task = Task::read(r);
    if (!(task == env_.task())) detail::fail(where, other + "task", task, env_.task());
    t_ = r.get<std::int64_t>();
    asked_ = r.get<std::int64_t>();
    labelledCount_ = r.get<std::int64_t>();
    skipped_ = r.get<std::int64_t>();
    decisive_ = r.get<std::int64_t>();
    agree_ = r.get<std::int64_t>();
    sessions_ = r.get<std::int64_t>();
    stopped_ = r.get<std::uint8_t>() != 0;
    wall_ = r.get<double>();
    episodeReturn_ = r.get<double>();
    const auto nr = r.get<std::uint32_t>();
    recentReturns_.clear();
    for (std::uint32_t i = 0; i < nr && i < 1000; ++i) recentReturns_.push_back(r.get<double>());
    std::istringstream rs(r.getString());
    rs >> rng_;
    if (!rs) detail::fail<FormatError>(r.where(), "random generator state", "a std::mt19937_64 state", "garbage");
    obs_ = readVector(r);
    env_.setState(readVector(r));
    lastReport_.epochs = r.get<std::int32_t>();
    lastReport_.finalAccuracy = r.get<double>();
    lastReport_.finalLoss = r.get<double>();
    lastReport_.fellBackToAdam = r.get<std::uint8_t>() != 0;
    lastEval_.meanReturn = r.get<double>();
    lastEval_.successRate = r.get<double>();
    lastEval_.finalGoalDistance = r.get<double>();
    lastEval_.episodes = r.get<std::int32_t>();
    agent_.load(r);
    buffer_.load(r);
    const auto nl = r.get<std::uint64_t>();
    labelled_.clear();
    for (std::uint64_t i = 0; i < nl; ++i) {
      Comparison c;
      c.first = readSegment(r);
      c.second = readSegment(r);
      c.label = static_cast<Label>(r.get<std::int8_t>());
      labelled_.push_back(std::move(c));
    }
    const bool hasUpdater = r.get<std::uint8_t>() != 0;
    if (hasUpdater != updater_.has_value())
      detail::fail<FormatError>(r.where(), "method", updater_ ? "a run with a reward updater" : "a SAC run",
                                hasUpdater ? "a run with a reward updater" : "a SAC run");
    if (updater_) {
      updater_->load(r);
      const auto n = r.get<std::int64_t>();
      if (n != updater_->model().numParams())
        detail::fail<FormatError>(r.where(), "reward parameters", updater_->model().numParams(), n);
      typename Model::Vector p(n);
      r.getArray(p.data(), static_cast<std::size_t>(n));
      source_->setParameters(p);
    }
    criticReset_ = r.get<std::uint8_t>() != 0;
    entropy_.load(r);
    lastSac_.criticLoss = r.get<double>();
    lastSac_.actorLoss = r.get<double>();
    lastSac_.alpha = r.get<double>();
    r.expectEnd();
    started_ = true;
  }

  Env env_;
  Env evalEnv_;
  Options options_;
  typename Agent::Options agentOptions_;
  std::optional<Updater> updater_;
  query::QuerySchedule<Sampler> schedule_;
  TeacherType teacher_;
  std::filesystem::path runDir_;
  Rng rng_;
  rl::ReplayBuffer<float> buffer_;
  Agent agent_;
  std::optional<rl::LearnedReward<Model>> source_;
  rl::TrueReward trueReward_;
  rl::StateEntropyReward entropy_;
  MetricsLog metrics_;
  LabelLog labelLog_;
  SessionLog sessionLog_;
  ProgressCallback progress_;

  Observation obs_;
  bool started_ = false;
  std::int64_t t_ = 0, asked_ = 0, labelledCount_ = 0, skipped_ = 0, decisive_ = 0, agree_ = 0, sessions_ = 0;
  bool stopped_ = false;
  bool criticReset_ = false;  // the pre-exploration ended with its critic reset
  double wall_ = 0.0, episodeReturn_ = 0.0;
  std::deque<double> recentReturns_;
  std::vector<Comparison> labelled_;
  UpdateReport lastReport_;
  rl::SacStats lastSac_;  // the latest agent update's losses (for sessions.csv)
  EvaluationResult lastEval_;
  std::int64_t stopAt_ = -1;
};

}  // namespace metapref

#endif
