/**
 * @file envs/concepts.hpp
 * @brief The Environment concept, step results, task values and drawable scenes.  MIT License.
 *
 * An environment is a value type with this interface (checked by the concept `Environment`):
 *
 * @code
 *   Eigen::VectorXd reset(Rng& rng);                 // first observation of a new episode
 *   StepResult      step(const Eigen::VectorXd& a);  // clip a to the bounds, advance one step
 *   Observation     observation();                   // the current observation
 *   Eigen::Index    observationDim(), actionDim();
 *   Eigen::VectorXd actionLow(), actionHigh(), observationLow(), observationHigh();
 *   const Task&     task();  void setTask(const Task&);
 *   Eigen::VectorXd state(); void setState(const Eigen::VectorXd&);   // exact replay
 *   Scene           scene();                         // bodies, links, walls, goal in the plane
 *   int             maxEpisodeSteps();  int elapsedSteps();
 *   std::string_view name();
 * @endcode
 *
 * Conventions shared by every built-in environment:
 *  - `terminated` means the task itself ended the episode (the agent reached an absorbing state:
 *    bootstrapping must stop); `truncated` means the time limit ran out (bootstrapping must go
 *    on).  A time limit is never reported as termination.  When both would apply on the same
 *    step, only `terminated` is set.
 *  - The observation never contains the goal: the task parameter is hidden state, which is the
 *    point of few-shot preference learning.
 *  - Actions outside [actionLow, actionHigh] are clipped coefficient-wise; the reward sees the
 *    clipped action.  A wrong-sized action throws DimensionError and a NaN/infinite one throws
 *    NonFiniteError; neither changes the state.
 *  - `state()` is everything `step()` depends on besides the task (positions, velocities and the
 *    step counter), so `setState(s); step(a)` replays bit-identically.
 */
#ifndef METAPREF_ENVS_CONCEPTS_HPP
#define METAPREF_ENVS_CONCEPTS_HPP

#include <charconv>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/random.hpp"

namespace metapref {

//! Observation vector type of every built-in environment.
using Observation = Eigen::VectorXd;

//! Side information of one step (never used for learning; for evaluation and logs).
struct StepInfo {
  bool success = false;       //!< the goal is reached on this step
  double goalDistance = 0.0;  //!< distance from the controlled point to the goal (m)
};

//! What `step()` returns.
struct StepResult {
  Observation observation;  //!< the observation after the step
  double reward = 0.0;      //!< the true reward r(s, a) of this step
  bool terminated = false;  //!< the task ended the episode (absorbing state)
  bool truncated = false;   //!< the time limit ended the episode
  StepInfo info;            //!< success flag and goal distance
  //! Whether the episode is over (either way).
  bool done() const { return terminated || truncated; }
};

/**
 * A task parameter: a short list of numbers whose meaning each environment documents (for the
 * point mass the unit-square goal (gx, gy), for the reacher (theta, rho)).  Tasks are plain
 * values: they compare with ==, print as "(a, b)" and serialize through BinaryWriter.
 */
struct Task {
  std::vector<double> params;

  Task() = default;
  Task(std::initializer_list<double> p) : params(p) {}
  explicit Task(std::vector<double> p) : params(std::move(p)) {}

  //! Number of parameters.
  std::size_t size() const { return params.size(); }
  //! Parameter i.
  double operator[](std::size_t i) const { return params[i]; }
  friend bool operator==(const Task&, const Task&) = default;

  //! "(p0, p1, ...)", each number in its shortest form that reads back exactly.
  std::string toString() const {
    std::string out = "(";
    for (std::size_t i = 0; i < params.size(); ++i) {
      if (i) out += ", ";
      char buf[32];
      const auto res = std::to_chars(buf, buf + sizeof buf, params[i]);
      out.append(buf, res.ptr);
    }
    out += ')';
    return out;
  }
  friend std::ostream& operator<<(std::ostream& os, const Task& t) { return os << t.toString(); }

  //! Writes the task as u32 count + count doubles.
  void write(BinaryWriter& w) const {
    w.put<std::uint32_t>(static_cast<std::uint32_t>(params.size()));
    w.putArray(params.data(), params.size());
  }
  //! Reads a task written by write() (at most 64 parameters).
  static Task read(BinaryReader& r) {
    const auto n = r.get<std::uint32_t>();
    if (n > 64) detail::fail<FormatError>(r.where(), "task parameter count", "<= 64", n);
    Task t;
    t.params.resize(n);
    r.getArray(t.params.data(), n);
    return t;
  }
};

/**
 * A family of tasks: the meta-training tasks, the validation tasks used for checkpoint
 * selection, and the task the paper evaluates on.
 */
struct TaskFamily {
  std::string env;               //!< environment name the tasks belong to
  std::vector<Task> train;       //!< meta-training tasks
  std::vector<Task> validation;  //!< held-out tasks for model selection
  Task evaluation;               //!< the paper's evaluation task

  /**
   * Every distinct task: train, then validation, then the evaluation task, each listed once
   * (the point mass's evaluation goal is also one of its validation goals).  Datasets use this
   * order.
   */
  std::vector<Task> all() const {
    std::vector<Task> out;
    auto add = [&](const Task& t) {
      for (const Task& u : out)
        if (u == t) return;
      out.push_back(t);
    };
    for (const Task& t : train) add(t);
    for (const Task& t : validation) add(t);
    add(evaluation);
    return out;
  }
  //! "train", "validation" or "evaluation": the first list that holds `t` ("" if none).
  std::string role(const Task& t) const {
    for (const Task& u : train)
      if (u == t) return "train";
    for (const Task& u : validation)
      if (u == t) return "validation";
    return t == evaluation ? "evaluation" : "";
  }
};

//! A disc in the plane (a body, the goal or a joint).
struct SceneCircle {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double radius = 0.0;
  std::string name;
};

//! A line segment with a width (an arm link or a wall).
struct SceneSegment {
  Eigen::Vector2d from = Eigen::Vector2d::Zero();
  Eigen::Vector2d to = Eigen::Vector2d::Zero();
  double width = 0.0;
  std::string name;
};

/**
 * A drawable description of the current state, in metres in the plane.  Human teachers draw it;
 * they must be able to hide the goal (`withoutGoal()`), because a person labelling for an unknown
 * task must judge the behaviour, not read the answer off the screen.  An environment may also
 * offer `std::optional<Scene> sceneFromObservation(const Eigen::VectorXd& observation) const`:
 * what a person can be shown of a step given only its observation (never the goal; std::nullopt
 * for an observation it cannot draw).  Teachers draw replayed segments that way
 * (teacher/render.hpp).
 */
struct Scene {
  Eigen::Vector2d lower = Eigen::Vector2d::Constant(-1.0);  //!< lower-left corner of the arena
  Eigen::Vector2d upper = Eigen::Vector2d::Constant(1.0);   //!< upper-right corner of the arena
  std::vector<SceneCircle> bodies;                          //!< moving bodies (mass, fingertip)
  std::vector<SceneSegment> links;                          //!< arm links, base to tip
  std::vector<SceneSegment> walls;                          //!< static obstacles
  std::optional<SceneCircle> goal;                          //!< the goal, unless hidden
  /**
   * Velocity (m/s) of this scene's frame in the world, for a view that follows a body whose
   * position the observation leaves out (the cheetah's x): zero means the frame is the world.
   * segmentScenes() (teacher/render.hpp) integrates it over a segment with the trapezoid rule,
   * \f$ \Delta_t = \Delta_{t-1} + \tfrac{h}{2} (v_{t-1} + v_t) \f$, h = frameTimeStep, and
   * shifts step t by Delta_t, so that the steps of one segment share one world frame.
   */
  Eigen::Vector2d frameVelocity = Eigen::Vector2d::Zero();
  double frameTimeStep = 0.0;  //!< seconds between consecutive steps (used with frameVelocity)

  //! A copy with the goal removed.
  Scene withoutGoal() const {
    Scene s = *this;
    s.goal.reset();
    return s;
  }
};

/**
 * The environment interface the data collectors, SAC and the trainer use.  See the file comment
 * for the semantics each member must have.
 */
template <class E>
concept Environment = requires(E& env, const E& cenv, Rng& rng, const Eigen::VectorXd& v,
                               const Task& task) {
  { env.reset(rng) } -> std::convertible_to<Observation>;
  { env.step(v) } -> std::same_as<StepResult>;
  { cenv.observationDim() } -> std::convertible_to<Eigen::Index>;
  { cenv.actionDim() } -> std::convertible_to<Eigen::Index>;
  { cenv.actionLow() } -> std::convertible_to<Eigen::VectorXd>;
  { cenv.actionHigh() } -> std::convertible_to<Eigen::VectorXd>;
  { cenv.observationLow() } -> std::convertible_to<Eigen::VectorXd>;
  { cenv.observationHigh() } -> std::convertible_to<Eigen::VectorXd>;
  { cenv.observation() } -> std::convertible_to<Observation>;
  { cenv.task() } -> std::convertible_to<Task>;
  env.setTask(task);
  { cenv.state() } -> std::convertible_to<Eigen::VectorXd>;
  env.setState(v);
  { cenv.scene() } -> std::same_as<Scene>;
  { cenv.maxEpisodeSteps() } -> std::convertible_to<int>;
  { cenv.elapsedSteps() } -> std::convertible_to<int>;
  { cenv.name() } -> std::convertible_to<std::string_view>;
};

/**
 * An environment that also offers a scripted controller steering towards the goal of any task of
 * its family (used as the behaviour policy "expert" or, aimed at another task, "cross-task").
 * The controller may read the true state: it is a data-collection tool, not an agent.
 */
template <class E>
concept ScriptedEnvironment = Environment<E> && requires(const E& cenv, const Task& task) {
  { cenv.scriptedAction(task) } -> std::convertible_to<Eigen::VectorXd>;
};

namespace detail {

//! `s` in backquotes, for messages (built by appends: GCC 12 warns on "`" + std::string).
inline std::string quoted(std::string_view s) {
  std::string q;
  q.reserve(s.size() + 2);
  q.push_back('`');
  q.append(s);
  q.push_back('`');
  return q;
}

//! Validates and clips an action to [lo, hi]; throws DimensionError / NonFiniteError.
inline Eigen::VectorXd clipAction(std::string_view where, const Eigen::VectorXd& a,
                                  const Eigen::VectorXd& lo, const Eigen::VectorXd& hi) {
  checkSize(where, "action size", lo.size(), a.size());
  checkFinite(where, "action", a);
  return a.cwiseMax(lo).cwiseMin(hi);
}

//! Checks a state vector's size and finiteness and returns its step counter (last entry).
inline int checkState(std::string_view where, const Eigen::VectorXd& s, Eigen::Index size,
                      int maxSteps) {
  checkSize(where, "state size", size, s.size());
  checkFinite(where, "state", s);
  const double steps = s(size - 1);
  if (steps < 0 || steps > maxSteps || steps != static_cast<double>(static_cast<int>(steps)))
    fail(where, "step counter in the state", "an integer in [0, " + str(maxSteps) + "]", steps);
  return static_cast<int>(steps);
}

/**
 * setState's check that a state lies within the environment's declared bounds: each component of
 * the observation the state implies within [observationLow, observationHigh] (with a relative
 * slack of 1e-9 for rounding), named by `names` (else "observation component i").
 */
inline void checkObservationBounds(std::string_view where, const Eigen::VectorXd& o, const Eigen::VectorXd& lo,
                                   const Eigen::VectorXd& hi, std::initializer_list<std::string_view> names = {}) {
  for (Eigen::Index i = 0; i < o.size(); ++i) {
    const double slackLo = 1e-9 * std::max(1.0, std::abs(lo(i))), slackHi = 1e-9 * std::max(1.0, std::abs(hi(i)));
    if (o(i) >= lo(i) - slackLo && o(i) <= hi(i) + slackHi) continue;
    const auto k = static_cast<std::size_t>(i);
    const std::string what = k < names.size() ? std::string(names.begin()[k]) : "observation component " + str(i);
    fail(where, what, "a value in [" + str(lo(i)) + ", " + str(hi(i)) + "] (the declared bounds)", o(i));
  }
}

//! Checks a task's parameter count and finiteness.
inline void checkTaskSize(std::string_view where, const Task& t, std::size_t n) {
  if (t.size() != n) fail<DimensionError>(where, "task parameter count", n, t.size());
  for (double p : t.params)
    if (!std::isfinite(p)) fail<NonFiniteError>(where, "task parameter", "finite values", p);
}

}  // namespace detail

}  // namespace metapref

#endif
