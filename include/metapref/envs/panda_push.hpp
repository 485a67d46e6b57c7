/**
 * @file envs/panda_push.hpp
 * @brief The kinematic Franka Panda pushing a block to a goal on the table (after the authors'
 *        PyBulletPandaBlockPushFix), with a planar quasi-static push model.  MIT License.
 *
 * Arm: envs/panda.hpp (flange moved by at most 5 cm per axis, orientation held, fingertip
 * 0.1034 m below the flange).  Block: a 5 cm cube standing on the table (z = 0), axis-aligned,
 * centre b = (bx, by) (it translates, it never rotates or tips: a simplification of the
 * authors' PyBullet block).  The fingertip is a vertical disc of radius r_f = 0.01 m.
 *
 * Push model (quasi-static: the table's friction, mu_table = 0.5 as the authors' lateral
 * friction, is large enough that the block moves only while pushed and stops when the finger
 * stops; its value does not enter the kinematics).  The fingertip's motion of one step (from
 * before to after the IK) is swept in increments of at most 2 mm.  After each increment, if the
 * fingertip is at table height (z_tip < 0.05, the block's top) and its disc overlaps the block's
 * square, with n the contact normal (from the block to the finger) and delta the overlap:
 *  - the block moves by -n delta (the finger pushes it out of the way), and
 *  - by the finger's tangential motion d_t = d - (d . n) n when |d_t| <= mu_c delta (the contact
 *    sticks), else by mu_c delta d_t / |d_t| (it slides), mu_c = 0.5 (Coulomb at the finger);
 *  - the overlap is resolved again (normal only) so that the finger never ends inside.
 * The block never moves without contact and the fingertip never passes through it.  A finger
 * descending from above onto the block's top is stopped on it (the IK target is raised).
 *
 * Task: the goal (gx, gy) on the table.  Observation (5): flange position e, block (bx, by).
 * With b3 = (bx, by, 0.025) and g3 = (gx, gy, 0.025) (the block's and goal's centres), reward
 * \f[ r = -0.1\,\|e - b_3\|^2 - \|b_3 - g_3\|^2 \f]
 * never terminates, truncated after 300 steps; info.success = ||b - g|| < 0.05 m.  Reset: block
 * at (0.5, 0) + U(-0.15, 0.15)^2, arm as the reach task (a fingertip that would start inside the
 * block is lifted above it).  State vector: (q (7), bx, by, elapsedSteps).
 *
 * Task family: 16 training goals x in {0.25, 0.383, 0.517, 0.65} by y in {-0.35, -0.15, 0.15,
 * 0.35} (our reading of the authors' list: x in 0.25..0.65, |y| in 0.15..0.35); evaluation
 * (0.35, 0.3); validation: the authors' other evaluation goal (0.35, -0.3), then (0.55, 0.25)
 * and (0.45, -0.2) (our choice).
 *
 * Scripted expert (scriptedAction): with u the unit vector from the block to the goal and the
 * pre-push point p = b - u (s(u) + r_f + 0.02), s(u) = 0.025 (|ux| + |uy|) the block's extent
 * along u: if the fingertip is low and behind the block (on the line through b along u), push
 * (move along u, correcting the lateral offset); if it is low next to the block elsewhere, lift;
 * otherwise travel at 10 cm above the table to p and descend to 2 cm.  Actions are
 * clip((target - e) / 0.05, -1, 1).
 */
#ifndef METAPREF_ENVS_PANDA_PUSH_HPP
#define METAPREF_ENVS_PANDA_PUSH_HPP

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string_view>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/envs/panda.hpp"

namespace metapref {

//! Options of the block-push task.
struct PandaPushOptions {
  PandaArmOptions arm;                 //!< kinematic arm
  double blockHalfSize = 0.025;        //!< half the cube's edge (m)
  double fingerRadius = 0.01;          //!< r_f (m)
  double fingerFriction = 0.5;         //!< mu_c at the finger-block contact
  double sweepIncrement = 0.002;       //!< push-model increment (m)
  Eigen::Vector2d blockStart = Eigen::Vector2d(0.5, 0.0);  //!< block reset centre (m)
  double blockNoise = 0.15;            //!< reset: + U(-noise, noise) per axis (m)
  double successRadius = 0.05;         //!< info.success within this distance (m)
  double approachDistance = 0.02;      //!< expert: gap between finger and block before pushing (m)
  double travelHeight = 0.10;          //!< expert: fingertip height when travelling (m)
  double pushHeight = 0.02;            //!< expert: fingertip height when pushing (m)
  int maxEpisodeSteps = 300;           //!< time limit (truncation)

  void validate() const {
    constexpr std::string_view w = "metapref::PandaPushOptions::validate()";
    const double inf = std::numeric_limits<double>::infinity();
    arm.validate();
    detail::checkRange(w, "blockHalfSize", blockHalfSize, 1e-3, 0.5);
    detail::checkRange(w, "fingerRadius", fingerRadius, 1e-4, 0.5);
    detail::checkRange(w, "fingerFriction", fingerFriction, 0.0, inf);
    detail::checkRange(w, "sweepIncrement", sweepIncrement, 1e-5, 0.05);
    detail::checkFinite(w, "blockStart", blockStart);
    detail::checkRange(w, "blockNoise", blockNoise, 0.0, 1.0);
    detail::checkRange(w, "successRadius", successRadius, 0.0, inf);
    detail::checkRange(w, "approachDistance", approachDistance, 0.0, 1.0);
    detail::checkRange(w, "travelHeight", travelHeight, 2 * blockHalfSize, 1.0);
    detail::checkRange(w, "pushHeight", pushHeight, 0.0, 2 * blockHalfSize);
    if (maxEpisodeSteps < 1) detail::fail(w, "maxEpisodeSteps", ">= 1", maxEpisodeSteps);
  }
};

//! Panda block push (environment name "panda_push").
class PandaPush {
 public:
  static constexpr std::string_view kName = "panda_push";

  explicit PandaPush(PandaPushOptions options = {}) : options_(std::move(options)), arm_(options_.arm) {
    options_.validate();
    block_ = options_.blockStart;
    setTask(taskFamily().evaluation);
  }

  //! The region spanned by the authors' push goals (the 4 x 4 training grid), lower and upper corner.
  static Eigen::Vector2d goalLow() { return {0.25, -0.35}; }
  static Eigen::Vector2d goalHigh() { return {0.65, 0.35}; }

  //! 16 training goals, validation {(0.35, -0.3), (0.55, 0.25), (0.45, -0.2)}, evaluation (0.35, 0.3).
  static TaskFamily taskFamily() {
    TaskFamily f;
    f.env = std::string(kName);
    for (double x : {0.25, 0.25 + 0.4 / 3, 0.25 + 0.8 / 3, 0.65})
      for (double y : {-0.35, -0.15, 0.15, 0.35}) f.train.push_back({x, y});
    f.validation = {{0.35, -0.3}, {0.55, 0.25}, {0.45, -0.2}};
    f.evaluation = {0.35, 0.3};
    return f;
  }

  Observation reset(Rng& rng) {
    block_ = options_.blockStart;
    for (int i = 0; i < 2; ++i) block_(i) += uniform(rng, -options_.blockNoise, options_.blockNoise);
    arm_.reset(rng);
    const Eigen::Vector3d tip = arm_.fingertip();
    if (tip.z() < blockHeight() && overlap(tip.head<2>()).second > 0) {
      Eigen::Vector3d t = arm_.endEffector();
      t.z() += blockHeight() + 0.01 - tip.z();
      arm_.moveTo(arm_.clipToWorkspace(t), 100);
    }
    steps_ = 0;
    return observation();
  }

  StepResult step(const Eigen::VectorXd& action) {
    constexpr std::string_view w = "metapref::PandaPush::step()";
    if (steps_ >= options_.maxEpisodeSteps) detail::fail(w, "the time limit was reached, call reset() first");
    const Eigen::VectorXd u = detail::clipAction(w, action, actionLow(), actionHigh());
    const Eigen::Vector3d tip0 = arm_.fingertip();
    Eigen::Vector3d target = arm_.clipToWorkspace(arm_.endEffector() + options_.arm.maxDisplacement * u.head<3>());
    // A finger coming down from above onto the block's top is stopped on it.
    const Eigen::Vector3d tipOffset = tip0 - arm_.endEffector();
    const Eigen::Vector3d tipTarget = target + tipOffset;
    if (tip0.z() >= blockHeight() && tipTarget.z() < blockHeight() && overlap(tipTarget.head<2>()).second > 0)
      target.z() += blockHeight() - tipTarget.z();
    arm_.moveTo(target, options_.arm.ik.maxIterations);
    sweep(tip0, arm_.fingertip());
    ++steps_;
    StepResult r;
    r.observation = observation();
    const double dist = (block_ - goal_).norm();
    const Eigen::Vector3d b3(block_.x(), block_.y(), options_.blockHalfSize);
    r.reward = -0.1 * (arm_.endEffector() - b3).squaredNorm() - dist * dist;
    r.info.goalDistance = dist;
    r.info.success = dist < options_.successRadius;
    r.truncated = steps_ >= options_.maxEpisodeSteps;
    return r;
  }

  //! (flange x, y, z, block x, y).
  Observation observation() const {
    // Element-wise (GCC 12 with AVX-512 warns falsely on a comma initializer of a Vector3d).
    const Eigen::Vector3d e = arm_.endEffector();
    Observation o(5);
    for (int i = 0; i < 3; ++i) o(i) = e(i);
    o(3) = block_.x();
    o(4) = block_.y();
    return o;
  }
  Eigen::Index observationDim() const { return 5; }
  Eigen::Index actionDim() const { return 3; }
  Eigen::VectorXd actionLow() const { return Eigen::VectorXd::Constant(3, -1.0); }
  Eigen::VectorXd actionHigh() const { return Eigen::VectorXd::Constant(3, 1.0); }
  //! The workspace box (1 cm slack) for the flange; the block is unbounded.
  Eigen::VectorXd observationLow() const {
    Eigen::VectorXd lo = Eigen::VectorXd::Constant(5, -std::numeric_limits<double>::infinity());
    for (int i = 0; i < 3; ++i) lo(i) = options_.arm.workspaceLow(i) - 0.01;
    return lo;
  }
  Eigen::VectorXd observationHigh() const {
    Eigen::VectorXd hi = Eigen::VectorXd::Constant(5, std::numeric_limits<double>::infinity());
    for (int i = 0; i < 3; ++i) hi(i) = options_.arm.workspaceHigh(i) + 0.01;
    return hi;
  }

  const Task& task() const { return task_; }
  //! Sets the goal (gx, gy), within 2 m of the base.
  void setTask(const Task& t) {
    constexpr std::string_view w = "metapref::PandaPush::setTask()";
    detail::checkTaskSize(w, t, 2);
    const Eigen::Vector2d g(t[0], t[1]);
    detail::checkRange(w, "distance of the goal from the base", g.norm(), 0.0, 2.0);
    goal_ = g;
    task_ = t;
  }
  const Eigen::Vector2d& goal() const { return goal_; }
  const Eigen::Vector2d& block() const { return block_; }

  //! (q (7), bx, by, elapsedSteps).
  Eigen::VectorXd state() const {
    Eigen::VectorXd s(10);
    s << arm_.joints(), block_, static_cast<double>(steps_);
    return s;
  }
  void setState(const Eigen::VectorXd& s) {
    constexpr std::string_view w = "metapref::PandaPush::setState()";
    const int steps = detail::checkState(w, s, 10, options_.maxEpisodeSteps);
    const PandaArm::Joints q = s.head<7>();
    PandaArm::checkJoints(w, q);
    const Eigen::Vector3d e = PandaKinematics::endEffector(q);
    detail::checkObservationBounds(w, e, observationLow().head<3>(), observationHigh().head<3>(),
                                   {"end-effector x", "end-effector y", "end-effector z"});
    arm_.setJoints(q);
    block_ = s.segment<2>(7);
    steps_ = steps;
  }

  //! Top-down view: the arm projected on the table, the block (as its inscribed disc and its
  //! four edges), the goal.
  Scene scene() const {
    Scene sc;
    sc.lower = Eigen::Vector2d(-0.2, -0.6);
    sc.upper = Eigen::Vector2d(1.1, 0.6);
    arm_.drawTopDown(sc);
    sc.bodies.push_back({block_, options_.blockHalfSize, "block"});
    drawBlockEdges(block_, sc);
    sc.goal = SceneCircle{goal_, options_.successRadius, "goal"};
    return sc;
  }

  /**
   * The table seen from above for an observation (e, bx, by) (5 finite numbers, else
   * std::nullopt): PandaArm::tableView(e) - the workspace box and the end effector (its
   * radius shows its height) - and the block as the four edges of its square
   * (links named "block_edge").  Never the goal.
   */
  std::optional<Scene> sceneFromObservation(const Eigen::VectorXd& observation) const {
    if (observation.size() != observationDim() || !observation.allFinite()) return std::nullopt;
    Scene sc = arm_.tableView(observation.head<3>());
    drawBlockEdges(observation.tail<2>(), sc);
    return sc;
  }

  //! The scripted pushing expert for the target's goal (file comment).
  Eigen::VectorXd scriptedAction(const Task& target) const {
    detail::checkTaskSize("metapref::PandaPush::scriptedAction()", target, 2);
    const Eigen::Vector2d g(target[0], target[1]);
    const Eigen::Vector3d e = arm_.endEffector(), tip = arm_.fingertip();
    const Eigen::Vector3d offset = e - tip;
    const Eigen::Vector2d f = tip.head<2>(), d = g - block_;
    const double dist = d.norm();
    const bool low = tip.z() < blockHeight();
    Eigen::Vector3d want = tip;  // desired fingertip position
    if (dist < 0.01) {
      // At the goal: stay.
    } else {
      const Eigen::Vector2d u = d / dist, v(-u.y(), u.x());
      const double extent = options_.blockHalfSize * (std::abs(u.x()) + std::abs(u.y())) + options_.fingerRadius;
      const Eigen::Vector2d pre = block_ - u * (extent + options_.approachDistance);
      const Eigen::Vector2d rel = f - block_;
      const double along = rel.dot(u), lat = rel.dot(v);
      const bool behind = along < 0 && along > -(extent + options_.approachDistance + 0.03) && std::abs(lat) < 0.015;
      if (low && behind) {
        const double stepLen = std::min(0.04, dist + 0.01);
        want.head<2>() = f + u * stepLen - v * lat;
        want.z() = options_.pushHeight;
      } else if (low && rel.norm() < extent + options_.approachDistance + 0.03) {
        want.z() = options_.travelHeight;
      } else if ((f - pre).norm() > 0.01) {
        want.head<2>() = pre;
        want.z() = low && (f - pre).norm() < 0.05 ? options_.pushHeight : options_.travelHeight;
      } else {
        want.head<2>() = pre;
        want.z() = options_.pushHeight;
      }
    }
    const double s = options_.arm.maxDisplacement > 0 ? options_.arm.maxDisplacement : 1.0;
    return Eigen::VectorXd(((want + offset - e) / s).cwiseMax(-1.0).cwiseMin(1.0));
  }

  /**
   * The push model of the file comment for a fingertip moving from `from` to `to` (3-D);
   * updates `block` and returns whether the finger touched it.
   */
  static bool pushBlock(Eigen::Vector2d& block, const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                        const PandaPushOptions& o) {
    const double len = (to - from).head<2>().norm();
    const int n = std::max(1, static_cast<int>(std::ceil(len / o.sweepIncrement)));
    bool touched = false;
    Eigen::Vector3d prev = from;
    for (int k = 1; k <= n; ++k) {
      const Eigen::Vector3d cur = from + (to - from) * (static_cast<double>(k) / n);
      if (cur.z() < 2 * o.blockHalfSize) {
        const Eigen::Vector2d dmove = (cur - prev).head<2>();
        for (int pass = 0; pass < 4; ++pass) {
          const auto [normal, pen] = overlapOf(block, cur.head<2>(), o);
          if (pen <= 0) break;
          touched = true;
          Eigen::Vector2d db = -normal * pen;
          if (pass == 0) {
            const Eigen::Vector2d dt = dmove - dmove.dot(normal) * normal;
            const double tn = dt.norm(), cap = o.fingerFriction * pen;
            if (tn <= cap)
              db += dt;
            else
              db += dt * (cap / tn);
          }
          block += db;
        }
      }
      prev = cur;
    }
    return touched;
  }

  /**
   * Contact normal (from the block to the finger) and overlap of the finger disc at `f` with
   * the block's square (overlap <= 0: no contact).
   */
  static std::pair<Eigen::Vector2d, double> overlapOf(const Eigen::Vector2d& block, const Eigen::Vector2d& f,
                                                      const PandaPushOptions& o) {
    const double h = o.blockHalfSize;
    const Eigen::Vector2d d = f - block;
    const Eigen::Vector2d c = d.cwiseMax(-h).cwiseMin(h);
    if (std::abs(d.x()) <= h && std::abs(d.y()) <= h) {
      // Centre inside the square: leave through the nearest face.
      const double gx = h - std::abs(d.x()), gy = h - std::abs(d.y());
      if (gx <= gy) return {Eigen::Vector2d(d.x() >= 0 ? 1.0 : -1.0, 0.0), o.fingerRadius + gx};
      return {Eigen::Vector2d(0.0, d.y() >= 0 ? 1.0 : -1.0), o.fingerRadius + gy};
    }
    const Eigen::Vector2d diff = d - c;
    const double dist = diff.norm();
    return {diff / dist, o.fingerRadius - dist};
  }

  const PandaArm& arm() const { return arm_; }
  double blockHeight() const { return 2 * options_.blockHalfSize; }
  int maxEpisodeSteps() const { return options_.maxEpisodeSteps; }
  int elapsedSteps() const { return steps_; }
  std::string_view name() const { return kName; }
  const PandaPushOptions& options() const { return options_; }

 private:
  //! The block's square at centre b as four thin links.
  void drawBlockEdges(const Eigen::Vector2d& b, Scene& sc) const {
    const double h = options_.blockHalfSize;
    const Eigen::Vector2d c[4] = {b + Eigen::Vector2d(-h, -h), b + Eigen::Vector2d(h, -h), b + Eigen::Vector2d(h, h),
                                  b + Eigen::Vector2d(-h, h)};
    for (int k = 0; k < 4; ++k) sc.links.push_back({c[k], c[(k + 1) % 4], 0.004, "block_edge"});
  }
  std::pair<Eigen::Vector2d, double> overlap(const Eigen::Vector2d& f) const { return overlapOf(block_, f, options_); }
  void sweep(const Eigen::Vector3d& from, const Eigen::Vector3d& to) { pushBlock(block_, from, to, options_); }

  PandaPushOptions options_;
  PandaArm arm_;
  Task task_;
  Eigen::Vector2d goal_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d block_ = Eigen::Vector2d::Zero();
  int steps_ = 0;
};

static_assert(ScriptedEnvironment<PandaPush>);

}  // namespace metapref

#endif
