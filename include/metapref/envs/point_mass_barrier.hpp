/**
 * @file envs/point_mass_barrier.hpp
 * @brief The point mass with a barrier (Hejna & Sadigh 2022, appendix).  MIT License.
 *
 * The point mass of envs/point_mass.hpp (same mass, damping, gear, time step and integrator) in
 * an arena doubled in x and y (|x|, |y| <= 0.58), split by a horizontal wall at y = 0 with one
 * opening.  Choices made here (the paper leaves them open):
 *  - The wall is the band |y| < 0.01 (half-thickness h = 0.01) except the opening
 *    x in [-0.35, -0.23] (centre o_x = -0.29, width 0.12, six ball diameters).  A move that
 *    would cross the band outside the opening is stopped at the band's face with the normal
 *    velocity zeroed (inelastic); inside the band x is confined to the opening the same way.
 *  - Episodes start uniformly in the lower half (y in [-0.58, -h]), at rest; goals lie in the
 *    upper half: goal = 0.54 (gx, gy) with gx in [-1, 1], gy in (0, 1].
 *  - Reward: a potential-based shaping term plus a sparse bonus.  With o = (o_x, 0) and D the
 *    arena diagonal 2 sqrt(2) 0.58,
 *
 *    \f[ \Phi(p) = \begin{cases} -1 - \lVert p - o\rVert / D & y < 0 \\
 *                                -\lVert p - g\rVert / D & y \ge 0 \end{cases},\qquad
 *        r = \Phi(p') - \Phi(p) + 3 \cdot 1[\lVert p' - g\rVert \le 0.03] \f]
 *
 *    i.e. the decrease in distance to the opening, then (after passing it) to the goal.  The
 *    shaped part telescopes to Phi(p_T) - Phi(p_0), and Phi lies in (-2, 0], so it is below 2
 *    over any episode.  No control cost (it would break that bound).
 *  - The episode terminates at the goal (radius 0.03, the point mass's 0.015 doubled with the
 *    arena); the return exceeds 3 exactly when the goal was reached (the shaped part is then
 *    positive since Phi(p_0) <= -1), which is the "solved" criterion.  Time limit 1500 steps
 *    (30 s: the longest opening-then-goal path is about 2.1 m at the terminal speed g/d = 0.1 m/s).
 *
 * Observation (x, y, vx, vy) as for the point mass; state (x, y, vx, vy, elapsedSteps).
 */
#ifndef METAPREF_ENVS_POINT_MASS_BARRIER_HPP
#define METAPREF_ENVS_POINT_MASS_BARRIER_HPP

#include <cmath>
#include <limits>
#include <string_view>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/envs/point_mass.hpp"

namespace metapref {

//! Constants of the barrier task; `physics` holds the point mass's (its limit is ignored).
struct PointMassBarrierOptions {
  PointMassOptions physics{};      //!< mass, damping, gear, time step, scripted gains
  double limit = 0.58;             //!< |x|, |y| <= limit (m)
  double goalScale = 0.54;         //!< goal position = goalScale * (gx, gy)
  double goalRadius = 0.03;        //!< terminate within this distance (m)
  double wallHalfThickness = 0.01; //!< the wall is |y| < this, outside the opening
  double openingCenter = -0.29;    //!< x of the opening's centre (m)
  double openingWidth = 0.12;      //!< width of the opening (m)
  double goalBonus = 3.0;          //!< sparse reward on reaching the goal
  int maxEpisodeSteps = 1500;      //!< time limit (truncation)

  //! Throws InvalidArgument naming the first bad field.
  void validate() const {
    constexpr std::string_view w = "metapref::PointMassBarrierOptions::validate()";
    const double inf = std::numeric_limits<double>::infinity();
    physics.validate();
    detail::checkRange(w, "limit", limit, 1e-6, inf);
    detail::checkRange(w, "goalScale", goalScale, 0.0, limit);
    detail::checkRange(w, "goalRadius", goalRadius, 0.0, inf);
    detail::checkRange(w, "wallHalfThickness", wallHalfThickness, 0.0, limit / 2);
    detail::checkRange(w, "openingWidth", openingWidth, 1e-6, 2 * limit);
    detail::checkRange(w, "openingCenter", openingCenter, -limit + openingWidth / 2,
                       limit - openingWidth / 2);
    detail::checkRange(w, "goalBonus", goalBonus, 0.0, inf);
    if (maxEpisodeSteps < 1) detail::fail(w, "maxEpisodeSteps", ">= 1", maxEpisodeSteps);
  }
};

//! The point mass with a barrier (environment name "point_mass_barrier").
class PointMassBarrier {
 public:
  static constexpr std::string_view kName = "point_mass_barrier";

  //! @param options constants (validated); the task starts at the evaluation goal.
  explicit PointMassBarrier(PointMassBarrierOptions options = {}) : options_(options) {
    options_.validate();
    setTask(taskFamily().evaluation);
  }

  /**
   * Goals in the upper half: training {-1, -0.5, 0.5, 1} x {0.25, 0.5, 0.75, 1} (16 goals),
   * validation (0.25, 0.6) and (-0.25, 0.9), evaluation (0, 1) (the paper's).
   */
  static TaskFamily taskFamily() {
    TaskFamily f;
    f.env = std::string(kName);
    for (double gx : {-1.0, -0.5, 0.5, 1.0})
      for (double gy : {0.25, 0.5, 0.75, 1.0}) f.train.push_back({gx, gy});
    f.validation = {{0.25, 0.6}, {-0.25, 0.9}};
    f.evaluation = {0.0, 1.0};
    return f;
  }

  //! Starts uniformly in the lower half, at rest.
  Observation reset(Rng& rng) {
    const double L = options_.limit;
    p_ = Eigen::Vector2d(uniform(rng, -L, L), uniform(rng, -L, -options_.wallHalfThickness));
    v_.setZero();
    steps_ = 0;
    return observation();
  }

  //! Advances one control step with wall collisions; see the file comment for the reward.
  StepResult step(const Eigen::VectorXd& action) {
    constexpr std::string_view w = "metapref::PointMassBarrier::step()";
    if (steps_ >= options_.maxEpisodeSteps)
      detail::fail(w, "the time limit was reached, call reset() first");
    const Eigen::VectorXd u = detail::clipAction(w, action, actionLow(), actionHigh());
    const double before = potential(p_);
    const Eigen::Vector2d old = p_;
    const double L = options_.limit;
    detail::pointMassAxisStep(p_.x(), v_.x(), u(0), options_.physics, -L, L);
    detail::pointMassAxisStep(p_.y(), v_.y(), u(1), options_.physics, -L, L);
    collide(old);
    ++steps_;
    StepResult r;
    r.observation = observation();
    const double dist = (p_ - goal_).norm();
    r.info.goalDistance = dist;
    r.info.success = dist <= options_.goalRadius;
    r.reward = potential(p_) - before + (r.info.success ? options_.goalBonus : 0.0);
    r.terminated = r.info.success;
    r.truncated = !r.terminated && steps_ >= options_.maxEpisodeSteps;
    return r;
  }

  /**
   * The shaping potential Phi(p) in (-2, 0] of the file comment (public so tests and plots can
   * read it).
   */
  double potential(const Eigen::Vector2d& p) const {
    const double D = 2.0 * std::sqrt(2.0) * options_.limit;
    if (p.y() < 0) return -1.0 - (p - opening()).norm() / D;
    return -(p - goal_).norm() / D;
  }
  //! The centre of the opening (o_x, 0).
  Eigen::Vector2d opening() const { return {options_.openingCenter, 0.0}; }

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
  Eigen::VectorXd observationLow() const { return -observationHigh(); }
  Eigen::VectorXd observationHigh() const {
    Eigen::VectorXd hi(4);
    const double vmax = detail::pointMassSpeedBound(options_.physics);
    hi << options_.limit, options_.limit, vmax, vmax;
    return hi;
  }

  const Task& task() const { return task_; }
  //! Sets the goal (gx, gy), gx in [-1, 1], gy in (0, 1].
  void setTask(const Task& t) {
    constexpr std::string_view w = "metapref::PointMassBarrier::setTask()";
    detail::checkTaskSize(w, t, 2);
    detail::checkRange(w, "gx", t[0], -1.0, 1.0);
    if (!(t[1] > 0.0 && t[1] <= 1.0)) detail::fail(w, "gy", "a value in (0, 1]", t[1]);
    task_ = t;
    goal_ = options_.goalScale * Eigen::Vector2d(t[0], t[1]);
  }
  Eigen::Vector2d goal() const { return goal_; }

  //! (x, y, vx, vy, elapsedSteps).
  Eigen::VectorXd state() const {
    Eigen::VectorXd s(5);
    s << p_, v_, static_cast<double>(steps_);
    return s;
  }
  //! Restores a state; the position must be in the arena and outside the wall.
  void setState(const Eigen::VectorXd& s) {
    constexpr std::string_view w = "metapref::PointMassBarrier::setState()";
    const int steps = detail::checkState(w, s, 5, options_.maxEpisodeSteps);
    detail::checkRange(w, "x", s(0), -options_.limit, options_.limit);
    detail::checkRange(w, "y", s(1), -options_.limit, options_.limit);
    detail::checkObservationBounds(w, s.head<4>(), observationLow(), observationHigh(), {"x", "y", "vx", "vy"});
    if (std::abs(s(1)) < options_.wallHalfThickness && !inOpening(s(0)))
      detail::fail(w, "position", "outside the wall", detail::str(s(0)) + ", " + detail::str(s(1)));
    p_ = s.head<2>();
    v_ = s.segment<2>(2);
    steps_ = steps;
  }

  //! Arena, ball, the two wall pieces and the goal.
  Scene scene() const {
    Scene sc;
    const double L = options_.limit, h = options_.wallHalfThickness;
    const double a = options_.openingCenter - options_.openingWidth / 2;
    const double b = options_.openingCenter + options_.openingWidth / 2;
    sc.lower = Eigen::Vector2d::Constant(-L);
    sc.upper = Eigen::Vector2d::Constant(L);
    sc.bodies.push_back({p_, 0.01, "mass"});
    sc.walls.push_back({{-L, 0.0}, {a, 0.0}, 2 * h, "wall_left"});
    sc.walls.push_back({{b, 0.0}, {L, 0.0}, 2 * h, "wall_right"});
    sc.goal = SceneCircle{goal_, options_.goalRadius, "goal"};
    return sc;
  }

  /**
   * Scripted controller towards `target`'s goal through the opening: below the wall it first
   * lines up under the opening, then drives up through it; above the wall it is the point
   * mass's PD law on the goal.
   */
  Eigen::VectorXd scriptedAction(const Task& target) const {
    detail::checkTaskSize("metapref::PointMassBarrier::scriptedAction()", target, 2);
    const double h = options_.wallHalfThickness;
    Eigen::Vector2d aim = options_.goalScale * Eigen::Vector2d(target[0], target[1]);
    if (p_.y() < h) {
      const double slack = options_.openingWidth / 2 - 0.02;
      if (std::abs(p_.x() - options_.openingCenter) > slack && p_.y() <= -h)
        aim = {options_.openingCenter, -h - 0.03};
      else
        aim = {options_.openingCenter, 0.1};
    }
    const Eigen::Vector2d u =
        options_.physics.scriptedGain * (aim - p_) - options_.physics.scriptedDamping * v_;
    return u.cwiseMax(-1.0).cwiseMin(1.0);
  }

  double kineticEnergy() const { return 0.5 * options_.physics.mass * v_.squaredNorm(); }
  int maxEpisodeSteps() const { return options_.maxEpisodeSteps; }
  int elapsedSteps() const { return steps_; }
  std::string_view name() const { return kName; }
  const PointMassBarrierOptions& options() const { return options_; }

 private:
  bool inOpening(double x) const {
    return std::abs(x - options_.openingCenter) <= options_.openingWidth / 2;
  }

  //! Resolves the move old -> p_ against the wall band.
  void collide(const Eigen::Vector2d& old) {
    const double h = options_.wallHalfThickness;
    const double a = options_.openingCenter - options_.openingWidth / 2;
    const double b = options_.openingCenter + options_.openingWidth / 2;
    auto enters = [&](double face) {  // crossing x where the path meets y = face
      const double t = (face - old.y()) / (p_.y() - old.y());
      return old.x() + t * (p_.x() - old.x());
    };
    if (old.y() <= -h && p_.y() > -h) {
      if (!inOpening(enters(-h))) {
        p_.y() = -h;
        if (v_.y() > 0) v_.y() = 0;
      }
    } else if (old.y() >= h && p_.y() < h) {
      if (!inOpening(enters(h))) {
        p_.y() = h;
        if (v_.y() < 0) v_.y() = 0;
      }
    }
    if (std::abs(p_.y()) < h) {  // inside the opening: its side faces confine x
      if (p_.x() < a) {
        p_.x() = a;
        if (v_.x() < 0) v_.x() = 0;
      } else if (p_.x() > b) {
        p_.x() = b;
        if (v_.x() > 0) v_.x() = 0;
      }
    }
  }

  PointMassBarrierOptions options_;
  Task task_;
  Eigen::Vector2d goal_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d p_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d v_ = Eigen::Vector2d::Zero();
  int steps_ = 0;
};

static_assert(ScriptedEnvironment<PointMassBarrier>);

}  // namespace metapref

#endif
