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
 * environments there (one `add` line each) or to a registry of their own.
 */
#ifndef METAPREF_ENVS_ANY_ENVIRONMENT_HPP
#define METAPREF_ENVS_ANY_ENVIRONMENT_HPP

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
 * Name -> (environment factory, task family).  `builtin()` knows "point_mass",
 * "point_mass_barrier" and "reacher"; to add one, write its class and add one line there.
 */
class EnvironmentRegistry {
 public:
  using Factory = std::function<AnyEnvironment()>;
  using FamilyFactory = std::function<TaskFamily()>;

  //! The registry of the built-in environments.
  static EnvironmentRegistry builtin() {
    EnvironmentRegistry r;
    r.add<PointMass>();
    r.add<PointMassBarrier>();
    r.add<Reacher>();
    r.add<Cheetah>();
    r.add<PandaReach>();
    r.add<PandaPush>();
    return r;
  }

  //! Registers (or replaces) `name`.
  void add(std::string name, Factory make, FamilyFactory family) {
    entries_[std::move(name)] = Entry{std::move(make), std::move(family)};
  }
  //! Registers a default-constructible environment with a static taskFamily() under E::kName.
  template <Environment E>
  void add() {
    add(std::string(E::kName), [] { return AnyEnvironment(E{}); }, [] { return E::taskFamily(); });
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
  AnyEnvironment make(std::string_view name) const { return find(name, "make").make(); }
  //! The task family of `name`.
  TaskFamily family(std::string_view name) const { return find(name, "family").family(); }

 private:
  struct Entry {
    Factory make;
    FamilyFactory family;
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

//! Builds a built-in environment by name.
inline AnyEnvironment makeEnvironment(std::string_view name) {
  return EnvironmentRegistry::builtin().make(name);
}
//! The task family of a built-in environment.
inline TaskFamily makeTaskFamily(std::string_view name) {
  return EnvironmentRegistry::builtin().family(name);
}

}  // namespace metapref

#endif
