/**
 * @file envs/any_environment.hpp
 * @brief A type-erased environment and a name -> factory registry.  MIT License.
 *
 * Programs pick an environment by name at run time:
 *
 * @code
 *   metapref::AnyEnvironment env = metapref::makeEnvironment("reacher");
 *   metapref::TaskFamily family = metapref::makeTaskFamily("reacher");
 * @endcode
 *
 * AnyEnvironment satisfies the Environment concept itself, so templated code (collectors, SAC,
 * the trainer) takes it like any concrete environment; hot loops that care about the virtual
 * call can use the concrete type instead.  The registry is a plain value (no global state): the
 * built-in one is rebuilt by `EnvironmentRegistry::builtin()`, and later issues add their
 * environments there (one `add` line each) or to a registry of their own.  Each entry also
 * carries the family's paper settings (FamilyDefaults: segment length, data mix, SAC widths,
 * feedback schedule), and make() takes EnvironmentOptions (the episode time limit).
 */
#ifndef METAPREF_ENVS_ANY_ENVIRONMENT_HPP
#define METAPREF_ENVS_ANY_ENVIRONMENT_HPP

#include <concepts>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "metapref/core/check.hpp"
#include "metapref/envs/cheetah.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/envs/panda_push.hpp"
#include "metapref/envs/panda_reach.hpp"
#include "metapref/envs/point_mass.hpp"
#include "metapref/envs/point_mass_barrier.hpp"
#include "metapref/envs/reacher.hpp"

namespace metapref {

namespace detail {

struct EnvModelBase {
  virtual ~EnvModelBase() = default;
  virtual std::unique_ptr<EnvModelBase> clone() const = 0;
  virtual Observation reset(Rng& rng) = 0;
  virtual StepResult step(const Eigen::VectorXd& a) = 0;
  virtual Observation observation() const = 0;
  virtual Eigen::Index observationDim() const = 0;
  virtual Eigen::Index actionDim() const = 0;
  virtual Eigen::VectorXd actionLow() const = 0;
  virtual Eigen::VectorXd actionHigh() const = 0;
  virtual Eigen::VectorXd observationLow() const = 0;
  virtual Eigen::VectorXd observationHigh() const = 0;
  virtual const Task& task() const = 0;
  virtual void setTask(const Task& t) = 0;
  virtual Eigen::VectorXd state() const = 0;
  virtual void setState(const Eigen::VectorXd& s) = 0;
  virtual Scene scene() const = 0;
  virtual bool hasSceneFromObservation() const = 0;
  virtual std::optional<Scene> sceneFromObservation(const Eigen::VectorXd& o) const = 0;
  virtual int maxEpisodeSteps() const = 0;
  virtual int elapsedSteps() const = 0;
  virtual std::string_view name() const = 0;
  virtual bool hasScriptedAction() const = 0;
  virtual Eigen::VectorXd scriptedAction(const Task& t) const = 0;
};

template <Environment E>
struct EnvModel final : EnvModelBase {
  explicit EnvModel(E e) : env(std::move(e)) {}
  std::unique_ptr<EnvModelBase> clone() const override { return std::make_unique<EnvModel>(env); }
  Observation reset(Rng& rng) override { return env.reset(rng); }
  StepResult step(const Eigen::VectorXd& a) override { return env.step(a); }
  Observation observation() const override { return env.observation(); }
  Eigen::Index observationDim() const override { return env.observationDim(); }
  Eigen::Index actionDim() const override { return env.actionDim(); }
  Eigen::VectorXd actionLow() const override { return env.actionLow(); }
  Eigen::VectorXd actionHigh() const override { return env.actionHigh(); }
  Eigen::VectorXd observationLow() const override { return env.observationLow(); }
  Eigen::VectorXd observationHigh() const override { return env.observationHigh(); }
  const Task& task() const override { return env.task(); }
  void setTask(const Task& t) override { env.setTask(t); }
  Eigen::VectorXd state() const override { return env.state(); }
  void setState(const Eigen::VectorXd& s) override { env.setState(s); }
  Scene scene() const override { return env.scene(); }
  static constexpr bool kObservationScenes = requires(const E& e, const Eigen::VectorXd& o) {
    { e.sceneFromObservation(o) } -> std::same_as<std::optional<Scene>>;
  };
  bool hasSceneFromObservation() const override { return kObservationScenes; }
  std::optional<Scene> sceneFromObservation(const Eigen::VectorXd& o) const override {
    if constexpr (kObservationScenes) return env.sceneFromObservation(o);
    return std::nullopt;
  }
  int maxEpisodeSteps() const override { return env.maxEpisodeSteps(); }
  int elapsedSteps() const override { return env.elapsedSteps(); }
  std::string_view name() const override { return env.name(); }
  bool hasScriptedAction() const override { return ScriptedEnvironment<E>; }
  Eigen::VectorXd scriptedAction(const Task& t) const override {
    if constexpr (ScriptedEnvironment<E>) {
      return env.scriptedAction(t);
    } else {
      fail("metapref::AnyEnvironment::scriptedAction()",
           "environment `" + std::string(env.name()) + "` has no scripted controller");
    }
  }
  E env;
};

}  // namespace detail

/**
 * A copyable, type-erased Environment (value semantics: copies are deep).  It also forwards
 * `scriptedAction` (throwing InvalidArgument for environments without one).
 */
class AnyEnvironment {
 public:
  //! Wraps a concrete environment.
  template <class E>
    requires(!std::same_as<std::remove_cvref_t<E>, AnyEnvironment> && Environment<E>)
  explicit AnyEnvironment(E env)
      : self_(std::make_unique<detail::EnvModel<E>>(std::move(env))) {}
  AnyEnvironment(const AnyEnvironment& o) : self_(o.self_->clone()) {}
  AnyEnvironment(AnyEnvironment&&) noexcept = default;
  AnyEnvironment& operator=(const AnyEnvironment& o) {
    if (this != &o) self_ = o.self_->clone();
    return *this;
  }
  AnyEnvironment& operator=(AnyEnvironment&&) noexcept = default;
  ~AnyEnvironment() = default;

  Observation reset(Rng& rng) { return self_->reset(rng); }
  StepResult step(const Eigen::VectorXd& a) { return self_->step(a); }
  Observation observation() const { return self_->observation(); }
  Eigen::Index observationDim() const { return self_->observationDim(); }
  Eigen::Index actionDim() const { return self_->actionDim(); }
  Eigen::VectorXd actionLow() const { return self_->actionLow(); }
  Eigen::VectorXd actionHigh() const { return self_->actionHigh(); }
  Eigen::VectorXd observationLow() const { return self_->observationLow(); }
  Eigen::VectorXd observationHigh() const { return self_->observationHigh(); }
  const Task& task() const { return self_->task(); }
  void setTask(const Task& t) { self_->setTask(t); }
  Eigen::VectorXd state() const { return self_->state(); }
  void setState(const Eigen::VectorXd& s) { self_->setState(s); }
  Scene scene() const { return self_->scene(); }
  //! Whether the wrapped environment has sceneFromObservation() (teacher/render.hpp).
  bool hasSceneFromObservation() const { return self_->hasSceneFromObservation(); }
  //! The wrapped environment's scene of an observation; std::nullopt if it has no such member.
  std::optional<Scene> sceneFromObservation(const Eigen::VectorXd& o) const { return self_->sceneFromObservation(o); }
  int maxEpisodeSteps() const { return self_->maxEpisodeSteps(); }
  int elapsedSteps() const { return self_->elapsedSteps(); }
  std::string_view name() const { return self_->name(); }
  //! Whether scriptedAction() is available.
  bool hasScriptedAction() const { return self_->hasScriptedAction(); }
  Eigen::VectorXd scriptedAction(const Task& t) const { return self_->scriptedAction(t); }

  //! The wrapped environment if it is an E, else nullptr.
  template <Environment E>
  E* target() {
    auto* m = dynamic_cast<detail::EnvModel<E>*>(self_.get());
    return m ? &m->env : nullptr;
  }
  template <Environment E>
  const E* target() const {
    const auto* m = dynamic_cast<const detail::EnvModel<E>*>(self_.get());
    return m ? &m->env : nullptr;
  }

 private:
  std::unique_ptr<detail::EnvModelBase> self_;
};

static_assert(ScriptedEnvironment<AnyEnvironment>);

/**
 * Options the registry applies when it builds an environment.
 */
struct EnvironmentOptions {
  int maxEpisodeSteps = 0;  //!< episode time limit (truncation); 0 keeps the environment's own

  void validate() const {
    if (maxEpisodeSteps < 0)
      detail::fail("metapref::EnvironmentOptions::validate()", "maxEpisodeSteps", ">= 0 (0: the environment's own)",
                   maxEpisodeSteps);
  }
};

//! Where a task family's offline pre-training data comes from.
enum class OfflineData : std::uint8_t {
  Behaviour = 0,  //!< behaviour-policy rollouts (data/collect.hpp: uniform, scripted, cross-task)
  SacReplay = 1,  //!< replay data of one SAC agent per task on its true reward (data/sac_data.hpp)
};

/**
 * The settings the paper and the authors' code use for a task family, as defaults for programs
 * (examples/collect_data, pretrain, fewshot_pbrl take each one unless a flag overrides it).
 * Sources: the paper's appendix tables (pre-training, SAC, feedback schedules) and the authors'
 * configs (seed-code facts); where neither gives a number, the choice is ours and says so.
 * Episode lengths are the environments' own (maxEpisodeSteps()).
 */
struct FamilyDefaults {
  // Segments (pre-training comparisons and online queries).
  int segmentLength = 10;  //!< steps per segment: 10 for DM Control, 25 for Panda, cheetah and Meta-World

  // Offline data for pre-training.
  OfflineData data = OfflineData::Behaviour;  //!< how it is collected
  std::int64_t stepsPerTask = 25000;          //!< transitions per task
  double uniformWeight = 1.0;                 //!< behaviour mix (CollectOptions): uniform random ...
  double scriptedWeight = 0.0;                //!< ... the task's own scripted expert ...
  double crossTaskWeight = 0.0;               //!< ... the experts of the other tasks
  double actionNoise = 0.3;                   //!< Gaussian std on scripted / cross-task actions
  std::int64_t sacWarmupSteps = 5000;         //!< SacReplay: uniform random steps before learning

  // Artificial comparisons and meta-training.
  std::int64_t comparisonsPerTask = 4000;    //!< labelled pairs per training task
  std::int64_t validationComparisons = 1000;  //!< labelled pairs per validation task
  int support = 24;                           //!< support comparisons per task in a meta-batch
  int query = 24;                             //!< query comparisons per task in a meta-batch
  int metaEvalEvery = 250;                    //!< outer steps between validations
  int validationBatches = 10;                 //!< fixed validation meta-batches

  // Preference-based RL.
  std::vector<Eigen::Index> sacHidden{256, 256};  //!< SAC actor and critic hidden widths
  std::int64_t queries = 36;                       //!< total feedback budget
  std::int64_t perSession = 6;                     //!< queries per session
  std::int64_t sessionEvery = 20000;               //!< environment steps between sessions
  std::int64_t steps = 250000;                     //!< environment steps of a run
  std::int64_t warmupSteps = 10000;                //!< uniform random steps before SAC acts
  std::int64_t evalEvery = 8000;                   //!< steps between evaluations
  int evalEpisodes = 10;                           //!< deterministic episodes per evaluation
  double rewardScale = 2.0;                        //!< learned reward = scale * mean_e r_e + shift
  double rewardShift = -2.0;                       //!< (see rewardScale)

  void validate() const {
    constexpr std::string_view w = "metapref::FamilyDefaults::validate()";
    if (!(uniformWeight >= 0 && scriptedWeight >= 0 && crossTaskWeight >= 0 &&
          uniformWeight + scriptedWeight + crossTaskWeight > 0))
      detail::fail(w, "behaviour weights", "non-negative with a positive sum",
                   detail::str(uniformWeight) + "," + detail::str(scriptedWeight) + "," + detail::str(crossTaskWeight));
    if (sacWarmupSteps < 0) detail::fail(w, "sacWarmupSteps", ">= 0", sacWarmupSteps);
    for (auto [what, v] : {std::pair<const char*, std::int64_t>{"segmentLength", segmentLength},
                           {"stepsPerTask", stepsPerTask},
                           {"comparisonsPerTask", comparisonsPerTask},
                           {"validationComparisons", validationComparisons},
                           {"support", support},
                           {"query", query},
                           {"metaEvalEvery", metaEvalEvery},
                           {"validationBatches", validationBatches},
                           {"queries", queries},
                           {"perSession", perSession},
                           {"sessionEvery", sessionEvery},
                           {"steps", steps},
                           {"evalEvery", evalEvery},
                           {"evalEpisodes", evalEpisodes}})
      if (v < 1) detail::fail(w, what, ">= 1", v);
    if (sacHidden.empty()) detail::fail(w, "sacHidden", "at least one layer", "none");
    if (warmupSteps < 0) detail::fail(w, "warmupSteps", ">= 0", warmupSteps);
  }

  /**
   * Point mass: the authors' DM Control settings.  Uniform random data,
   * 25000 steps and 4000 / 1000 comparisons per train / validation task, support and query 24,
   * validation every 250 outer steps over 10 meta-batches; SAC 2 x 256; the human point-mass
   * schedule (36 queries, 6 per session every 20000 steps, 250000 steps); evaluation every 8000
   * steps; reward scale 2, shift -2.
   */
  static FamilyDefaults pointMass() { return {}; }
  /**
   * Point mass with a barrier: the paper's kind of data (SAC replay buffers; the paper has 10
   * training goals, PointMassBarrier::taskFamily() 16) and its feedback schedule (200 queries, 5
   * per session every 10000 steps).  The paper trains each agent
   * for 100000 steps and draws 40000 comparisons per task; sized to a budget here as for the
   * cheetah: 25000 steps per goal (5000 random, then 20000 SAC updates of 2 x 256 networks) and
   * 4000 comparisons per task.  Everything else as the point mass.
   */
  static FamilyDefaults pointMassBarrier() {
    FamilyDefaults d;
    d.data = OfflineData::SacReplay;
    d.stepsPerTask = 25000;
    d.sacWarmupSteps = 5000;
    d.queries = 200;
    d.perSession = 5;
    d.sessionEvery = 10000;
    return d;
  }
  //! Reacher: as the point mass with the human reacher schedule (48 queries, 8 per session).
  static FamilyDefaults reacher() {
    FamilyDefaults d;
    d.queries = 48;
    d.perSession = 8;
    return d;
  }
  /**
   * Cheetah velocity.  Segments 25 and SAC 3 x 256 (the paper's "C"), support and query 32 (the
   * paper's pre-training table), the 250-query schedule (3 per session every 5000 steps) over
   * 500000 steps.  Data: SAC replay per velocity.  The paper trains each agent for 150000 steps
   * and draws 40000 comparisons per task; the defaults here are sized to a budget instead: 20000
   * steps per velocity (5000 random, then 15000 SAC updates of 3 x 256 networks at batch 512:
   * at ~18 ms per update on one idle core (benchmarks/README.md) about 5 min per velocity, 50 min
   * for the 10 velocities, half with two threads) and 4000 comparisons per task (40000 pairs of
   * 25-step segments hold ~0.4 GB per task).  Evaluation: 10 episodes every 10000 steps (our
   * choice, as Panda); reward scale 1, shift -1 (our choice, as Panda).
   */
  static FamilyDefaults cheetahVelocity() {
    FamilyDefaults d = panda();
    d.data = OfflineData::SacReplay;
    d.stepsPerTask = 20000;
    d.sacWarmupSteps = 5000;
    d.comparisonsPerTask = 4000;
    d.validationComparisons = 1000;
    d.metaEvalEvery = 250;
    d.validationBatches = 10;
    d.queries = 250;
    d.perSession = 3;
    d.steps = 500000;
    return d;
  }
  /**
   * Panda reach: uniform random rollouts of 10000 steps per goal (the paper's and the authors'
   * reach data), 6000 / 4000 comparisons per train / validation goal, validation every 100 outer
   * steps over 25 meta-batches (the authors' Panda config); 200 queries, 8 per session every
   * 5000 steps, 400000 steps.
   */
  static FamilyDefaults pandaReach() {
    FamilyDefaults d = panda();
    d.stepsPerTask = 10000;
    d.comparisonsPerTask = 6000;
    d.validationComparisons = 4000;
    d.queries = 200;
    d.perSession = 8;
    d.steps = 400000;
    return d;
  }
  /**
   * Panda block push: per goal, the paper's mix of 8 uniform random episodes, 50 of the goal's
   * scripted expert and 5 of each of the 15 other goals' experts (75), with Gaussian action noise
   * 0.3: 133 episodes of 300 steps = 39900 steps.  12000 / 4000 comparisons per train / validation
   * goal (the authors' config; the paper's text says 20000); 2000 queries, 20 per session every
   * 5000 steps, 1000000 steps.
   */
  static FamilyDefaults pandaPush() {
    FamilyDefaults d = panda();
    d.stepsPerTask = 133 * 300;
    d.uniformWeight = 8;
    d.scriptedWeight = 50;
    d.crossTaskWeight = 75;
    d.actionNoise = 0.3;
    d.comparisonsPerTask = 12000;
    d.validationComparisons = 4000;
    d.queries = 2000;
    d.perSession = 20;
    d.steps = 1000000;
    return d;
  }

 private:
  // What the Panda tasks share: segments 25, SAC 3 x 256, support and query 32, validation every
  // 100 outer steps over 25 meta-batches, sessions every 5000 steps, 10 evaluation episodes every
  // 10000 steps, reward scale 1 and shift -1.
  static FamilyDefaults panda() {
    FamilyDefaults d;
    d.segmentLength = 25;
    d.sacHidden = {256, 256, 256};
    d.support = 32;
    d.query = 32;
    d.metaEvalEvery = 100;
    d.validationBatches = 25;
    d.sessionEvery = 5000;
    d.evalEvery = 10000;
    d.evalEpisodes = 10;
    d.rewardScale = 1.0;
    d.rewardShift = -1.0;
    return d;
  }
};

namespace detail {
//! The options type of an environment with `options()` and a constructor taking them.
template <class E>
using EnvOptionsOf = std::remove_cvref_t<decltype(std::declval<const E&>().options())>;
template <class E>
concept ConfigurableEpisodeLength = requires(const E& e) { e.options(); } && requires(EnvOptionsOf<E> o) {
  o.maxEpisodeSteps = 1;
} && std::constructible_from<E, EnvOptionsOf<E>>;
}  // namespace detail

/**
 * Name -> (environment factory, task family, defaults).  `builtin()` knows "point_mass",
 * "point_mass_barrier", "reacher", "cheetah_velocity", "panda_reach" and "panda_push"; to add
 * one, write its class and add one line there.
 */
class EnvironmentRegistry {
 public:
  using Factory = std::function<AnyEnvironment(const EnvironmentOptions&)>;
  using PlainFactory = std::function<AnyEnvironment()>;
  using FamilyFactory = std::function<TaskFamily()>;

  //! The registry of the built-in environments.
  static EnvironmentRegistry builtin() {
    EnvironmentRegistry r;
    r.add<PointMass>(FamilyDefaults::pointMass());
    r.add<PointMassBarrier>(FamilyDefaults::pointMassBarrier());
    r.add<Reacher>(FamilyDefaults::reacher());
    r.add<Cheetah>(FamilyDefaults::cheetahVelocity());
    r.add<PandaReach>(FamilyDefaults::pandaReach());
    r.add<PandaPush>(FamilyDefaults::pandaPush());
    return r;
  }

  //! Registers (or replaces) `name`; `make` receives the options of make().
  void add(std::string name, Factory make, FamilyFactory family, FamilyDefaults defaults = {}) {
    defaults.validate();
    entries_[std::move(name)] = Entry{std::move(make), std::move(family), std::move(defaults)};
  }
  //! Registers a factory that takes no options (make() then accepts only the default options).
  void add(std::string name, PlainFactory make, FamilyFactory family, FamilyDefaults defaults = {}) {
    Factory f = [make = std::move(make), name](const EnvironmentOptions& o) {
      if (o.maxEpisodeSteps != 0)
        detail::fail("metapref::EnvironmentRegistry::make()",
                     "maxEpisodeSteps of `" + name + "` (registered without options)", 0, o.maxEpisodeSteps);
      return make();
    };
    add(std::move(name), std::move(f), std::move(family), std::move(defaults));
  }
  /**
   * Registers an environment with a static taskFamily() under E::kName.  If E is constructible
   * from its options() type and that has `maxEpisodeSteps`, make() can set the time limit.
   */
  template <Environment E>
  void add(FamilyDefaults defaults = {}) {
    Factory f = [](const EnvironmentOptions& o) {
      o.validate();
      if constexpr (detail::ConfigurableEpisodeLength<E>) {
        detail::EnvOptionsOf<E> eo;
        if (o.maxEpisodeSteps > 0) eo.maxEpisodeSteps = o.maxEpisodeSteps;
        return AnyEnvironment(E(std::move(eo)));
      } else {
        if (o.maxEpisodeSteps != 0)
          detail::fail("metapref::EnvironmentRegistry::make()",
                       "maxEpisodeSteps of `" + std::string(E::kName) + "` (no episode-length option)", 0,
                       o.maxEpisodeSteps);
        return AnyEnvironment(E{});
      }
    };
    add(std::string(E::kName), std::move(f), [] { return E::taskFamily(); }, std::move(defaults));
  }

  //! Whether `name` is registered.
  bool contains(std::string_view name) const { return entries_.count(std::string(name)) > 0; }
  //! The registered names, sorted.
  std::vector<std::string> names() const {
    std::vector<std::string> out;
    for (const auto& [k, v] : entries_) out.push_back(k);
    return out;
  }
  //! A new environment; throws InvalidArgument listing the known names.
  AnyEnvironment make(std::string_view name, const EnvironmentOptions& options = {}) const {
    return find(name, "make").make(options);
  }
  //! The task family of `name`.
  TaskFamily family(std::string_view name) const { return find(name, "family").family(); }
  //! The paper's settings for `name` (FamilyDefaults).
  const FamilyDefaults& defaults(std::string_view name) const { return find(name, "defaults").defaults; }

 private:
  struct Entry {
    Factory make;
    FamilyFactory family;
    FamilyDefaults defaults;
  };
  const Entry& find(std::string_view name, std::string_view method) const {
    const auto it = entries_.find(std::string(name));
    if (it == entries_.end()) {
      std::string known;
      for (const auto& [k, v] : entries_) known += (known.empty() ? "" : ", ") + k;
      detail::fail("metapref::EnvironmentRegistry::" + std::string(method) + "()",
                   "unknown environment", "one of " + known, detail::quoted(name));
    }
    return it->second;
  }
  std::map<std::string, Entry> entries_;
};

//! Builds a built-in environment by name (options: e.g. the episode time limit).
inline AnyEnvironment makeEnvironment(std::string_view name, const EnvironmentOptions& options = {}) {
  return EnvironmentRegistry::builtin().make(name, options);
}
//! The task family of a built-in environment.
inline TaskFamily makeTaskFamily(std::string_view name) {
  return EnvironmentRegistry::builtin().family(name);
}
//! The paper's settings for a built-in task family.
inline FamilyDefaults familyDefaults(std::string_view name) {
  return EnvironmentRegistry::builtin().defaults(name);
}

}  // namespace metapref

#endif
