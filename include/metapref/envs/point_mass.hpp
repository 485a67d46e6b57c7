/**
 * @file envs/point_mass.hpp
 * @brief The goal-conditioned point mass of Hejna & Sadigh (2022), after dm_control's
 *        `point_mass` model.  MIT License.
 *
 * A ball of mass m on two perpendicular slide joints, each driven by a motor of gear g with
 * control u in [-1, 1] and viscous damping d.  One physics step of h = 0.02 s per control step:
 *
 * \f[ v' = \frac{m v + h g u}{m + h d}, \qquad p' = p + h v' \f]
 *
 * (semi-implicit Euler with the damping treated implicitly, as MuJoCo's Euler integrator does;
 * with d = 0 and u = 0 the velocity is carried over exactly, so kinetic energy is conserved to
 * the last bit away from the limits, and with d > 0, u = 0 it can only shrink).
 *
 * Hard joint limits |p_i| <= 0.29 are a one-sided constraint: a coordinate past its limit is
 * set to the limit and its velocity, if it points further out, is set to zero (a perfectly
 * inelastic stop).  The velocity bound that follows from the update is |v_i| <= g / d.
 *
 * Task: the unit-square goal (gx, gy) in [-1, 1]^2; the goal position is 0.27 (gx, gy).
 * Observation (x, y, vx, vy): the goal is not observed.  Reward, on the state after the step,
 *
 * \f[ r = -\lVert p' - g \rVert_2 - 0.1 \cdot \tfrac{1}{2}(u_1^2 + u_2^2) \f]
 *
 * with u the clipped action.  The episode terminates when ||p' - g|| <= 0.015 (the target's
 * radius) and is truncated after 1000 steps.  Reset draws p uniformly within the limits, v = 0.
 *
 * State vector for replay: (x, y, vx, vy, elapsedSteps).
 */
#ifndef METAPREF_ENVS_POINT_MASS_HPP
#define METAPREF_ENVS_POINT_MASS_HPP

#include <algorithm>
#include <cmath>
#include <limits>
#include <string_view>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"

namespace metapref {

//! Physical and task constants of the point mass; defaults are dm_control's / the paper's.
struct PointMassOptions {
  double mass = 0.3;               //!< kg
  double damping = 1.0;            //!< N s / m, per slide joint
  double gear = 0.1;               //!< N per unit control
  double limit = 0.29;             //!< |x|, |y| <= limit (m)
  double timeStep = 0.02;          //!< s per control step
  double goalScale = 0.27;         //!< goal position = goalScale * (gx, gy)
  double goalRadius = 0.015;       //!< terminate within this distance of the goal (m)
  double controlCost = 0.1;        //!< weight of mean(u^2) in the reward
  int maxEpisodeSteps = 1000;      //!< time limit (truncation)
  bool terminateAtGoal = true;     //!< end the episode at the goal (the paper's setting)
  double scriptedGain = 30.0;      //!< scripted controller: u = clip(kp (g - p) - kd v)
  double scriptedDamping = 5.0;    //!< scripted controller kd

  //! Throws InvalidArgument naming the first bad field.
  void validate() const {
    constexpr std::string_view w = "metapref::PointMassOptions::validate()";
    const double inf = std::numeric_limits<double>::infinity();
    detail::checkRange(w, "mass", mass, 1e-9, inf);
    detail::checkRange(w, "damping", damping, 0.0, inf);
    detail::checkRange(w, "gear", gear, 0.0, inf);
    detail::checkRange(w, "limit", limit, 1e-9, inf);
    detail::checkRange(w, "timeStep", timeStep, 1e-9, 1.0);
    detail::checkRange(w, "goalScale", goalScale, 0.0, inf);
    detail::checkRange(w, "goalRadius", goalRadius, 0.0, inf);
    detail::checkRange(w, "controlCost", controlCost, 0.0, inf);
    if (maxEpisodeSteps < 1) detail::fail(w, "maxEpisodeSteps", ">= 1", maxEpisodeSteps);
    detail::checkRange(w, "scriptedGain", scriptedGain, 0.0, inf);
    detail::checkRange(w, "scriptedDamping", scriptedDamping, 0.0, inf);
  }
};

namespace detail {

//! One implicit-damping Euler step of a damped, actuated unit point on one axis with a box limit.
inline void pointMassAxisStep(double& x, double& v, double u, const PointMassOptions& o,
                              double lo, double hi) {
  const double h = o.timeStep;
  v = (o.mass * v + h * o.gear * u) / (o.mass + h * o.damping);
  x += h * v;
  if (x > hi) {
    x = hi;
    if (v > 0) v = 0;
  } else if (x < lo) {
    x = lo;
    if (v < 0) v = 0;
  }
}

//! Velocity bound g/d implied by the implicit update (infinite without damping).
inline double pointMassSpeedBound(const PointMassOptions& o) {
  return o.damping > 0 ? o.gear / o.damping : std::numeric_limits<double>::infinity();
}

}  // namespace detail

/**
 * The point-mass reaching task (environment name "point_mass").
 *
 * @code
 * @inproceedings{hejna2022fewshot,
 *   title     = {Few-Shot Preference Learning for Human-in-the-Loop {RL}},
 *   author    = {Hejna, Joey and Sadigh, Dorsa},
 *   booktitle = {Conference on Robot Learning (CoRL)},
 *   year      = {2022}}
 * @endcode
 */
class PointMass {
 public:
  static constexpr std::string_view kName = "point_mass";

  //! @param options physical constants (validated); the task starts at the evaluation goal.
  explicit PointMass(PointMassOptions options = {}) : options_(options) {
    options_.validate();
    setTask(taskFamily().evaluation);
  }

  /**
   * The paper's family: 16 training goals (the 8 compass points of the unit square and the 8
   * points (+-1, +-0.5), (+-0.5, +-1)), validation goals (1, 0.75) and (-0.75, 0.8), and the
   * evaluation goal (-0.75, 0.8).
   */
  static TaskFamily taskFamily() {
    TaskFamily f;
    f.env = std::string(kName);
    f.train = {{1, 0},    {1, 1},     {0, 1},    {-1, 1},  {-1, 0},  {-1, -1},
               {0, -1},   {1, -1},    {1, 0.5},  {1, -0.5}, {-1, 0.5}, {-1, -0.5},
               {0.5, 1},  {-0.5, 1},  {0.5, -1}, {-0.5, -1}};
    f.validation = {{1, 0.75}, {-0.75, 0.8}};
    f.evaluation = {-0.75, 0.8};
    return f;
  }

  //! Starts an episode at a uniform position within the limits, at rest.
  Observation reset(Rng& rng) {
    p_ = Eigen::Vector2d(uniform(rng, -options_.limit, options_.limit),
                         uniform(rng, -options_.limit, options_.limit));
    v_.setZero();
    steps_ = 0;
    return observation();
  }

  //! Advances one control step; see the file comment for the dynamics and the reward.
  StepResult step(const Eigen::VectorXd& action) {
    constexpr std::string_view w = "metapref::PointMass::step()";
    if (steps_ >= options_.maxEpisodeSteps)
      detail::fail(w, "the time limit was reached, call reset() first");
    const Eigen::VectorXd u = detail::clipAction(w, action, actionLow(), actionHigh());
    const double L = options_.limit;
    detail::pointMassAxisStep(p_.x(), v_.x(), u(0), options_, -L, L);
    detail::pointMassAxisStep(p_.y(), v_.y(), u(1), options_, -L, L);
    ++steps_;
    StepResult r;
    r.observation = observation();
    const double dist = (p_ - goal_).norm();
    r.reward = -dist - options_.controlCost * u.squaredNorm() / 2.0;
    r.info.goalDistance = dist;
    r.info.success = dist <= options_.goalRadius;
    r.terminated = options_.terminateAtGoal && r.info.success;
    r.truncated = !r.terminated && steps_ >= options_.maxEpisodeSteps;
    return r;
  }

  //! (x, y, vx, vy).
  Observation observation() const {
    Observation o(4);
    o << p_, v_;
    return o;
  }

  Eigen::Index observationDim() const { return 4; }
  Eigen::Index actionDim() const { return 2; }
  Eigen::VectorXd actionLow() const { return Eigen::VectorXd::Constant(2, -1.0); }
  Eigen::VectorXd actionHigh() const { return Eigen::VectorXd::Constant(2, 1.0); }
  //! Positions within the limits; speeds within g/d.
  Eigen::VectorXd observationLow() const { return -observationHigh(); }
  Eigen::VectorXd observationHigh() const {
    Eigen::VectorXd hi(4);
    const double vmax = detail::pointMassSpeedBound(options_);
    hi << options_.limit, options_.limit, vmax, vmax;
    return hi;
  }

  //! The current task (gx, gy).
  const Task& task() const { return task_; }
  //! Sets the goal (gx, gy) in [-1, 1]^2; the state is kept.
  void setTask(const Task& t) {
    constexpr std::string_view w = "metapref::PointMass::setTask()";
    detail::checkTaskSize(w, t, 2);
    detail::checkRange(w, "gx", t[0], -1.0, 1.0);
    detail::checkRange(w, "gy", t[1], -1.0, 1.0);
    task_ = t;
    goal_ = options_.goalScale * Eigen::Vector2d(t[0], t[1]);
  }
  //! The goal position in metres.
  Eigen::Vector2d goal() const { return goal_; }

  //! (x, y, vx, vy, elapsedSteps).
  Eigen::VectorXd state() const {
    Eigen::VectorXd s(5);
    s << p_, v_, static_cast<double>(steps_);
    return s;
  }
  //! Restores a state from state(); positions within the limits, speeds within g/d.
  void setState(const Eigen::VectorXd& s) {
    constexpr std::string_view w = "metapref::PointMass::setState()";
    const int steps = detail::checkState(w, s, 5, options_.maxEpisodeSteps);
    detail::checkRange(w, "x", s(0), -options_.limit, options_.limit);
    detail::checkRange(w, "y", s(1), -options_.limit, options_.limit);
    detail::checkObservationBounds(w, s.head<4>(), observationLow(), observationHigh(), {"x", "y", "vx", "vy"});
    p_ = s.head<2>();
    v_ = s.segment<2>(2);
    steps_ = steps;
  }

  //! The arena, the ball (radius 0.01 as drawn) and the goal disc.
  Scene scene() const {
    Scene sc;
    sc.lower = Eigen::Vector2d::Constant(-options_.limit);
    sc.upper = Eigen::Vector2d::Constant(options_.limit);
    sc.bodies.push_back({p_, 0.01, "mass"});
    sc.goal = SceneCircle{goal_, options_.goalRadius, "goal"};
    return sc;
  }

  /**
   * Scripted controller towards the goal of `target` (any task of the family):
   * u = clip(kp (g - p) - kd v) per axis.
   */
  Eigen::VectorXd scriptedAction(const Task& target) const {
    detail::checkTaskSize("metapref::PointMass::scriptedAction()", target, 2);
    const Eigen::Vector2d g = options_.goalScale * Eigen::Vector2d(target[0], target[1]);
    const Eigen::Vector2d u = options_.scriptedGain * (g - p_) - options_.scriptedDamping * v_;
    return u.cwiseMax(-1.0).cwiseMin(1.0);
  }

  //! Kinetic energy m |v|^2 / 2 (J).
  double kineticEnergy() const { return 0.5 * options_.mass * v_.squaredNorm(); }

  int maxEpisodeSteps() const { return options_.maxEpisodeSteps; }
  int elapsedSteps() const { return steps_; }
  std::string_view name() const { return kName; }
  //! The constants in use.
  const PointMassOptions& options() const { return options_; }

 private:
  PointMassOptions options_;
  Task task_;
  Eigen::Vector2d goal_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d p_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d v_ = Eigen::Vector2d::Zero();
  int steps_ = 0;
};

static_assert(ScriptedEnvironment<PointMass>);

}  // namespace metapref

#endif
