/**
 * @file envs/panda_reach.hpp
 * @brief The kinematic Franka Panda reaching a goal point (after the authors'
 *        PyBulletPandaReach).  MIT License.
 *
 * The arm of envs/panda.hpp: an action a in [-1, 1]^3 moves the flange e by at most 5 cm per
 * axis inside the workspace box [0.1, -0.4, 0.12] .. [1.0, 0.4, 1.0], orientation held.
 * Task: the goal g = (gx, gy, gz) (m).  Observation: e (3).  Reward on the state after the step
 * (the form; the authors use -0.1 ||e - g||):
 * \f[ r = -\|e - g\|^2 \f]
 * never terminates, truncated after 100 steps; info.success = ||e - g|| < 0.025 m.
 * Reset: home pose, flange moved by U(-1, 1)^3 * 0.35 (clipped to the box).
 * State vector: (q (7), elapsedSteps).
 *
 * Task family: 75 training goals drawn uniformly from the authors' goal box
 * [0.1, -0.4, 0.12] .. [1.0, 0.4, 1.0] with Rng(20221) (fixed); validation: the authors' second
 * evaluation goal (0.45, -0.3, 0.25), then 9 goals from Rng(20222); evaluation (0.55, 0.35, 0.125).
 * Goals near the box's far corners are out of reach: the arm can only get close.
 *
 * Scripted controller: a = clip((g - e) / 0.05, -1, 1).
 */
#ifndef METAPREF_ENVS_PANDA_REACH_HPP
#define METAPREF_ENVS_PANDA_REACH_HPP

#include <limits>
#include <optional>
#include <string_view>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/envs/panda.hpp"

namespace metapref {

//! Options of the reach task.
struct PandaReachOptions {
  PandaArmOptions arm;            //!< kinematic arm
  double successRadius = 0.025;   //!< info.success within this distance (m)
  int maxEpisodeSteps = 100;      //!< time limit (truncation)

  void validate() const {
    constexpr std::string_view w = "metapref::PandaReachOptions::validate()";
    arm.validate();
    detail::checkRange(w, "successRadius", successRadius, 0.0, std::numeric_limits<double>::infinity());
    if (maxEpisodeSteps < 1) detail::fail(w, "maxEpisodeSteps", ">= 1", maxEpisodeSteps);
  }
};

//! Panda reach (environment name "panda_reach").
class PandaReach {
 public:
  static constexpr std::string_view kName = "panda_reach";

  explicit PandaReach(PandaReachOptions options = {}) : options_(std::move(options)), arm_(options_.arm) {
    options_.validate();
    setTask(taskFamily().evaluation);
  }

  //! The authors' goal box, lower and upper corner.
  static Eigen::Vector3d goalLow() { return {0.1, -0.4, 0.12}; }
  static Eigen::Vector3d goalHigh() { return {1.0, 0.4, 1.0}; }

  //! 75 training goals, 10 validation goals, evaluation (0.55, 0.35, 0.125) (file comment).
  static TaskFamily taskFamily() {
    TaskFamily f;
    f.env = std::string(kName);
    auto draw = [](Rng& g) {
      const Eigen::Vector3d lo = goalLow(), hi = goalHigh();
      return Task{uniform(g, lo.x(), hi.x()), uniform(g, lo.y(), hi.y()), uniform(g, lo.z(), hi.z())};
    };
    Rng train(20221);
    for (int k = 0; k < 75; ++k) f.train.push_back(draw(train));
    f.validation.push_back({0.45, -0.3, 0.25});
    Rng valid(20222);
    for (int k = 0; k < 9; ++k) f.validation.push_back(draw(valid));
    f.evaluation = {0.55, 0.35, 0.125};
    return f;
  }

  Observation reset(Rng& rng) {
    arm_.reset(rng);
    steps_ = 0;
    return observation();
  }

  StepResult step(const Eigen::VectorXd& action) {
    constexpr std::string_view w = "metapref::PandaReach::step()";
    if (steps_ >= options_.maxEpisodeSteps) detail::fail(w, "the time limit was reached, call reset() first");
    const Eigen::VectorXd u = detail::clipAction(w, action, actionLow(), actionHigh());
    arm_.move(u.head<3>());
    ++steps_;
    StepResult r;
    r.observation = observation();
    const double dist = (arm_.endEffector() - goal_).norm();
    r.reward = -dist * dist;
    r.info.goalDistance = dist;
    r.info.success = dist < options_.successRadius;
    r.truncated = steps_ >= options_.maxEpisodeSteps;
    return r;
  }

  //! The flange position.
  Observation observation() const { return arm_.endEffector(); }
  Eigen::Index observationDim() const { return 3; }
  Eigen::Index actionDim() const { return 3; }
  Eigen::VectorXd actionLow() const { return Eigen::VectorXd::Constant(3, -1.0); }
  Eigen::VectorXd actionHigh() const { return Eigen::VectorXd::Constant(3, 1.0); }
  //! The workspace box (the IK may stop slightly outside it; 1 cm of slack).
  Eigen::VectorXd observationLow() const { return (options_.arm.workspaceLow.array() - 0.01).matrix(); }
  Eigen::VectorXd observationHigh() const { return (options_.arm.workspaceHigh.array() + 0.01).matrix(); }

  const Task& task() const { return task_; }
  //! Sets the goal (gx, gy, gz), finite, within 2 m of the base.
  void setTask(const Task& t) {
    constexpr std::string_view w = "metapref::PandaReach::setTask()";
    detail::checkTaskSize(w, t, 3);
    goal_ = Eigen::Vector3d(t[0], t[1], t[2]);
    detail::checkRange(w, "distance of the goal from the base", goal_.norm(), 0.0, 2.0);
    task_ = t;
  }
  const Eigen::Vector3d& goal() const { return goal_; }

  //! (q (7), elapsedSteps).
  Eigen::VectorXd state() const {
    Eigen::VectorXd s(8);
    s << arm_.joints(), static_cast<double>(steps_);
    return s;
  }
  void setState(const Eigen::VectorXd& s) {
    constexpr std::string_view w = "metapref::PandaReach::setState()";
    const int steps = detail::checkState(w, s, 8, options_.maxEpisodeSteps);
    const PandaArm::Joints q = s.head<7>();
    PandaArm::checkJoints(w, q);
    const Eigen::Vector3d e = PandaKinematics::endEffector(q);
    detail::checkObservationBounds(w, e, observationLow().head<3>(), observationHigh().head<3>(),
                                   {"end-effector x", "end-effector y", "end-effector z"});
    arm_.setJoints(q);
    steps_ = steps;
  }

  //! Top-down view: the arm projected on the table, the fingertip, the goal.
  Scene scene() const {
    Scene sc;
    sc.lower = Eigen::Vector2d(-0.2, -0.6);
    sc.upper = Eigen::Vector2d(1.1, 0.6);
    arm_.drawTopDown(sc);
    sc.goal = SceneCircle{goal_.head<2>(), options_.successRadius, "goal"};
    return sc;
  }

  /**
   * The table seen from above for an observation e (3 finite numbers, else std::nullopt):
   * PandaArm::tableView(e) - the workspace box and the end effector (its
   * radius shows its height).  Never the goal.
   */
  std::optional<Scene> sceneFromObservation(const Eigen::VectorXd& observation) const {
    if (observation.size() != observationDim() || !observation.allFinite()) return std::nullopt;
    return arm_.tableView(observation.head<3>());
  }

  //! a = clip((g - e) / 0.05, -1, 1) for the target's goal.
  Eigen::VectorXd scriptedAction(const Task& target) const {
    detail::checkTaskSize("metapref::PandaReach::scriptedAction()", target, 3);
    const Eigen::Vector3d g(target[0], target[1], target[2]);
    const double s = options_.arm.maxDisplacement > 0 ? options_.arm.maxDisplacement : 1.0;
    return Eigen::VectorXd(((g - arm_.endEffector()) / s).cwiseMax(-1.0).cwiseMin(1.0));
  }

  const PandaArm& arm() const { return arm_; }
  int maxEpisodeSteps() const { return options_.maxEpisodeSteps; }
  int elapsedSteps() const { return steps_; }
  std::string_view name() const { return kName; }
  const PandaReachOptions& options() const { return options_; }

 private:
  PandaReachOptions options_;
  PandaArm arm_;
  Task task_;
  Eigen::Vector3d goal_ = Eigen::Vector3d::Zero();
  int steps_ = 0;
};

static_assert(ScriptedEnvironment<PandaReach>);

}  // namespace metapref

#endif
