/**
 * @file envs/reacher.hpp
 * @brief The goal-conditioned planar two-link reacher of Hejna & Sadigh (2022), after
 *        dm_control's `reacher` model.  MIT License.
 *
 * Two links of length l = 0.12 m in the horizontal plane (no gravity), a shoulder hinge q1
 * (unlimited) and a wrist hinge q2 (relative to link 1, limited to +-160 degrees), each driven by
 * a motor tau_i = g u_i with gear g = 0.05 and u in [-1, 1], joint damping d = 0.01 N m s.
 *
 * Masses (our choice, close to dm_control's capsules of radius 0.01 m at density 1000):
 * each link is a uniform rod of m = 0.04 kg (centre of mass at l/2, inertia m l^2 / 12 about it)
 * and the fingertip is a point mass m_f = 0.004 kg at the end of link 2.  Link 2 plus fingertip
 * is one rigid body of mass m2 = m + m_f, centre c2 from the wrist and inertia I2 about it.
 *
 * Lagrangian dynamics  M(q) qdd + c(q, qd) = tau - d qd  with h = m2 l c2 sin q2 and
 * \f[ M = \begin{pmatrix} I_1 + m_1 c_1^2 + I_2 + m_2 (l^2 + c_2^2 + 2 l c_2 \cos q_2) &
 *                         I_2 + m_2 (c_2^2 + l c_2 \cos q_2) \\
 *                         \cdot & I_2 + m_2 c_2^2 \end{pmatrix},\quad
 *     c = \begin{pmatrix} -h (2 \dot q_1 \dot q_2 + \dot q_2^2) \\ h \dot q_1^2 \end{pmatrix} \f]
 * and kinetic energy E = qd^T M qd / 2 (conserved when u = 0 and d = 0).
 *
 * Integrator: classical RK4 on (q, qd) with `substeps` (default 10) substeps per 0.02 s control
 * step, the control held constant.  After each substep the wrist limit is enforced: q2 is
 * clamped and, if qd2 points further out, a perfectly inelastic constraint impulse acting on q2
 * alone stops it; it keeps the shoulder's generalised momentum p1 = M11 qd1 + M12 qd2, so
 * qd1 <- p1 / M11 and qd2 <- 0, which can only remove energy.  The shoulder angle is wrapped into
 * [-pi, pi) after each step (the dynamics depend only on q2 and velocities, so this is exact).
 *
 * Task: (theta, rho), the goal at radius 0.2 rho (0.05 <= 0.2 rho <= 0.2) and angle theta:
 * goal = 0.2 rho (sin theta, cos theta) (the authors' convention).  The fingertip is at
 * l (cos q1 + cos(q1 + q2), sin q1 + sin(q1 + q2)).  Observation (q1, q2, qd1, qd2): neither the
 * goal nor the fingertip-to-goal vector is observed.  Reward on the state after the step,
 * r = -||tip - goal|| - 0.1 mean(u^2); never terminates; truncated after 500 steps;
 * info.success = ||tip - goal|| <= 0.015 (the target's radius).  Reset: q1 ~ U[-pi, pi),
 * q2 ~ U[-160, 160] degrees, at rest.  State vector: (q1, q2, qd1, qd2, elapsedSteps).
 */
#ifndef METAPREF_ENVS_REACHER_HPP
#define METAPREF_ENVS_REACHER_HPP

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string_view>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"

namespace metapref {

//! Physical and task constants of the reacher.
struct ReacherOptions {
  double linkLength = 0.12;        //!< both links (m)
  double linkMass = 0.04;          //!< each link, uniform rod (kg)
  double fingerMass = 0.004;       //!< point mass at the tip of link 2 (kg)
  double damping = 0.01;           //!< joint damping (N m s / rad)
  double gear = 0.05;              //!< N m per unit control
  double wristLimit = 160.0 * std::numbers::pi / 180.0;  //!< |q2| <= this (rad)
  double timeStep = 0.02;          //!< s per control step
  int substeps = 10;               //!< RK4 substeps per control step
  double goalScale = 0.2;          //!< goal radius = goalScale * rho
  double successRadius = 0.015;    //!< info.success within this distance (m)
  double controlCost = 0.1;        //!< weight of mean(u^2)
  int maxEpisodeSteps = 500;       //!< time limit (truncation)
  double scriptedFrequency = 10.0; //!< scripted computed-torque law: natural frequency (rad/s)
  double scriptedDampingRatio = 1.0;  //!< ... and damping ratio

  void validate() const {
    constexpr std::string_view w = "metapref::ReacherOptions::validate()";
    const double inf = std::numeric_limits<double>::infinity();
    detail::checkRange(w, "linkLength", linkLength, 1e-6, inf);
    detail::checkRange(w, "linkMass", linkMass, 1e-9, inf);
    detail::checkRange(w, "fingerMass", fingerMass, 0.0, inf);
    detail::checkRange(w, "damping", damping, 0.0, inf);
    detail::checkRange(w, "gear", gear, 0.0, inf);
    detail::checkRange(w, "wristLimit", wristLimit, 0.0, std::numbers::pi);
    detail::checkRange(w, "timeStep", timeStep, 1e-9, 1.0);
    if (substeps < 1) detail::fail(w, "substeps", ">= 1", substeps);
    detail::checkRange(w, "goalScale", goalScale, 0.0, 2 * linkLength);
    detail::checkRange(w, "successRadius", successRadius, 0.0, inf);
    detail::checkRange(w, "controlCost", controlCost, 0.0, inf);
    if (maxEpisodeSteps < 1) detail::fail(w, "maxEpisodeSteps", ">= 1", maxEpisodeSteps);
    detail::checkRange(w, "scriptedFrequency", scriptedFrequency, 0.0, inf);
    detail::checkRange(w, "scriptedDampingRatio", scriptedDampingRatio, 0.0, inf);
  }
};

//! The two-link reacher (environment name "reacher").
class Reacher {
 public:
  static constexpr std::string_view kName = "reacher";

  explicit Reacher(ReacherOptions options = {}) : options_(options) {
    options_.validate();
    const double l = options_.linkLength, m = options_.linkMass, mf = options_.fingerMass;
    m1c1sqI1_ = m * l * l / 12 + m * (l / 2) * (l / 2);  // I1 + m1 c1^2 = m l^2 / 3
    m2_ = m + mf;
    c2_ = (m * l / 2 + mf * l) / m2_;
    I2_ = m * l * l / 12 + m * (l / 2 - c2_) * (l / 2 - c2_) + mf * (l - c2_) * (l - c2_);
    setTask(taskFamily().evaluation);
  }

  /**
   * The paper's family: 12 training goals (angles k pi/2 at rho = 1; (2k+1) pi/4 at rho = 0.66;
   * pi/8, 5pi/8, 9pi/8, 13pi/8 at rho = 0.33), validation (3pi/8, 0.5), evaluation (5.5, 0.8).
   */
  static TaskFamily taskFamily() {
    constexpr double pi = std::numbers::pi;
    TaskFamily f;
    f.env = std::string(kName);
    for (int k = 0; k < 4; ++k) f.train.push_back({k * pi / 2, 1.0});
    for (int k = 0; k < 4; ++k) f.train.push_back({(2 * k + 1) * pi / 4, 0.66});
    for (int k = 0; k < 4; ++k) f.train.push_back({(4 * k + 1) * pi / 8, 0.33});
    f.validation = {{3 * pi / 8, 0.5}};
    f.evaluation = {5.5, 0.8};
    return f;
  }

  //! Random joint angles within the limits, at rest.
  Observation reset(Rng& rng) {
    q_ = Eigen::Vector2d(uniform(rng, -std::numbers::pi, std::numbers::pi),
                         uniform(rng, -options_.wristLimit, options_.wristLimit));
    qd_.setZero();
    steps_ = 0;
    return observation();
  }

  //! Advances one control step (RK4 substeps, wrist limit, shoulder wrap).
  StepResult step(const Eigen::VectorXd& action) {
    constexpr std::string_view w = "metapref::Reacher::step()";
    if (steps_ >= options_.maxEpisodeSteps)
      detail::fail(w, "the time limit was reached, call reset() first");
    const Eigen::VectorXd u = detail::clipAction(w, action, actionLow(), actionHigh());
    const Eigen::Vector2d tau = options_.gear * u.head<2>();
    const double h = options_.timeStep / options_.substeps;
    for (int k = 0; k < options_.substeps; ++k) {
      rk4(tau, h);
      enforceWristLimit();
    }
    q_(0) = wrapAngle(q_(0));
    ++steps_;
    StepResult r;
    r.observation = observation();
    const double dist = (fingertip() - goal_).norm();
    r.reward = -dist - options_.controlCost * u.squaredNorm() / 2.0;
    r.info.goalDistance = dist;
    r.info.success = dist <= options_.successRadius;
    r.terminated = false;
    r.truncated = steps_ >= options_.maxEpisodeSteps;
    return r;
  }

  //! (q1, q2, qd1, qd2).
  Observation observation() const {
    Observation o(4);
    o << q_, qd_;
    return o;
  }

  Eigen::Index observationDim() const { return 4; }
  Eigen::Index actionDim() const { return 2; }
  Eigen::VectorXd actionLow() const { return Eigen::VectorXd::Constant(2, -1.0); }
  Eigen::VectorXd actionHigh() const { return Eigen::VectorXd::Constant(2, 1.0); }
  //! Angles within [-pi, pi] and the wrist limit; velocities unbounded.
  Eigen::VectorXd observationLow() const { return -observationHigh(); }
  Eigen::VectorXd observationHigh() const {
    Eigen::VectorXd hi(4);
    const double inf = std::numeric_limits<double>::infinity();
    hi << std::numbers::pi, options_.wristLimit, inf, inf;
    return hi;
  }

  const Task& task() const { return task_; }
  //! Sets (theta, rho) with 0.05 <= goalScale * rho <= 0.2 (rho in [0.25, 1] by default).
  void setTask(const Task& t) {
    constexpr std::string_view w = "metapref::Reacher::setTask()";
    detail::checkTaskSize(w, t, 2);
    detail::checkRange(w, "goal radius 0.2 rho", options_.goalScale * t[1], 0.05 - 1e-12,
                       0.2 + 1e-12);
    task_ = t;
    const double r = options_.goalScale * t[1];
    goal_ = Eigen::Vector2d(r * std::sin(t[0]), r * std::cos(t[0]));
  }
  Eigen::Vector2d goal() const { return goal_; }

  //! (q1, q2, qd1, qd2, elapsedSteps).
  Eigen::VectorXd state() const {
    Eigen::VectorXd s(5);
    s << q_, qd_, static_cast<double>(steps_);
    return s;
  }
  void setState(const Eigen::VectorXd& s) {
    constexpr std::string_view w = "metapref::Reacher::setState()";
    const int steps = detail::checkState(w, s, 5, options_.maxEpisodeSteps);
    detail::checkRange(w, "wrist angle", s(1), -options_.wristLimit, options_.wristLimit);
    detail::checkObservationBounds(w, s.head<4>(), observationLow(), observationHigh(),
                                   {"shoulder angle", "wrist angle", "shoulder velocity", "wrist velocity"});
    q_ = s.head<2>();
    qd_ = s.segment<2>(2);
    steps_ = steps;
  }

  //! Fingertip position in the plane.
  Eigen::Vector2d fingertip() const { return elbow() + options_.linkLength * dir(q_(0) + q_(1)); }
  //! Wrist (elbow) position.
  Eigen::Vector2d elbow() const { return options_.linkLength * dir(q_(0)); }

  //! The arena (+-0.3 m), both links, the fingertip and the goal.
  Scene scene() const {
    Scene sc;
    sc.lower = Eigen::Vector2d::Constant(-0.3);
    sc.upper = Eigen::Vector2d::Constant(0.3);
    sc.links.push_back({Eigen::Vector2d::Zero(), elbow(), 0.02, "arm"});
    sc.links.push_back({elbow(), fingertip(), 0.02, "hand"});
    sc.bodies.push_back({fingertip(), 0.01, "finger"});
    sc.goal = SceneCircle{goal_, options_.successRadius, "goal"};
    return sc;
  }

  /**
   * Scripted controller: inverse kinematics for `target`'s goal (the elbow branch with the sign
   * of the current wrist angle), then a computed-torque law with the shoulder error e wrapped
   * into [-pi, pi):
   * \f[ u = \mathrm{clip}\big((M(q)(\omega^2 e - 2\zeta\omega\dot q) + c(q,\dot q)
   *          + d\,\dot q) / g\big) \f]
   * (a plain PD law with gains large enough to be quick is unstable at the 0.02 s control rate,
   * because the wrist's inertia is small).
   */
  Eigen::VectorXd scriptedAction(const Task& target) const {
    detail::checkTaskSize("metapref::Reacher::scriptedAction()", target, 2);
    const double l = options_.linkLength, r = options_.goalScale * target[1];
    const Eigen::Vector2d g(r * std::sin(target[0]), r * std::cos(target[0]));
    const double c2 = std::clamp((g.squaredNorm() - 2 * l * l) / (2 * l * l), -1.0, 1.0);
    double q2 = std::acos(c2);
    if (q_(1) < 0) q2 = -q2;
    q2 = std::clamp(q2, -options_.wristLimit, options_.wristLimit);
    const double q1 = std::atan2(g.y(), g.x()) - std::atan2(l * std::sin(q2), l + l * std::cos(q2));
    const Eigen::Vector2d e(wrapAngle(q1 - q_(0)), q2 - q_(1));
    const double w = options_.scriptedFrequency, z = options_.scriptedDampingRatio;
    const Eigen::Vector2d acc = w * w * e - 2 * z * w * qd_;
    const Eigen::Vector2d tau = massMatrix(q_(1)) * acc + coriolis(q_, qd_) + options_.damping * qd_;
    if (options_.gear <= 0) return Eigen::VectorXd::Zero(2);
    const Eigen::Vector2d u = tau / options_.gear;
    return u.cwiseMax(-1.0).cwiseMin(1.0);
  }

  //! Mass matrix M(q) at wrist angle q2.
  Eigen::Matrix2d massMatrix(double q2) const {
    const double l = options_.linkLength, c = std::cos(q2);
    const double m22 = I2_ + m2_ * c2_ * c2_;
    const double m12 = m22 + m2_ * l * c2_ * c;
    const double m11 = m1c1sqI1_ + m22 + m2_ * l * l + 2 * m2_ * l * c2_ * c;
    Eigen::Matrix2d M;
    M << m11, m12, m12, m22;
    return M;
  }
  //! Kinetic energy qd^T M qd / 2 (J).
  double kineticEnergy() const { return 0.5 * qd_.dot(massMatrix(q_(1)) * qd_); }

  int maxEpisodeSteps() const { return options_.maxEpisodeSteps; }
  int elapsedSteps() const { return steps_; }
  std::string_view name() const { return kName; }
  const ReacherOptions& options() const { return options_; }

  //! Wraps an angle into [-pi, pi).
  static double wrapAngle(double a) {
    constexpr double pi = std::numbers::pi;
    a = std::fmod(a + pi, 2 * pi);
    if (a < 0) a += 2 * pi;
    return a - pi;
  }

 private:
  static Eigen::Vector2d dir(double a) { return {std::cos(a), std::sin(a)}; }

  //! Velocity-product terms c(q, qd) of the file comment.
  Eigen::Vector2d coriolis(const Eigen::Vector2d& q, const Eigen::Vector2d& qd) const {
    const double hc = m2_ * options_.linkLength * c2_ * std::sin(q(1));
    return {-hc * (2 * qd(0) * qd(1) + qd(1) * qd(1)), hc * qd(0) * qd(0)};
  }

  //! qdd = M^-1 (tau - d qd - c).
  Eigen::Vector2d acceleration(const Eigen::Vector2d& q, const Eigen::Vector2d& qd,
                               const Eigen::Vector2d& tau) const {
    const Eigen::Vector2d rhs = tau - options_.damping * qd - coriolis(q, qd);
    const Eigen::Matrix2d M = massMatrix(q(1));
    const double det = M(0, 0) * M(1, 1) - M(0, 1) * M(1, 0);
    return Eigen::Vector2d(M(1, 1) * rhs(0) - M(0, 1) * rhs(1),
                           M(0, 0) * rhs(1) - M(1, 0) * rhs(0)) /
           det;
  }

  void rk4(const Eigen::Vector2d& tau, double h) {
    const Eigen::Vector2d q0 = q_, v0 = qd_;
    const Eigen::Vector2d k1q = v0, k1v = acceleration(q0, v0, tau);
    const Eigen::Vector2d q1 = q0 + 0.5 * h * k1q, v1 = v0 + 0.5 * h * k1v;
    const Eigen::Vector2d k2q = v1, k2v = acceleration(q1, v1, tau);
    const Eigen::Vector2d q2 = q0 + 0.5 * h * k2q, v2 = v0 + 0.5 * h * k2v;
    const Eigen::Vector2d k3q = v2, k3v = acceleration(q2, v2, tau);
    const Eigen::Vector2d q3 = q0 + h * k3q, v3 = v0 + h * k3v;
    const Eigen::Vector2d k4q = v3, k4v = acceleration(q3, v3, tau);
    q_ = q0 + (h / 6) * (k1q + 2 * k2q + 2 * k3q + k4q);
    qd_ = v0 + (h / 6) * (k1v + 2 * k2v + 2 * k3v + k4v);
  }

  void enforceWristLimit() {
    const double lim = options_.wristLimit;
    if (std::abs(q_(1)) <= lim) return;
    const double side = q_(1) > 0 ? 1.0 : -1.0;
    q_(1) = side * lim;
    if (qd_(1) * side > 0) {
      const Eigen::Matrix2d M = massMatrix(q_(1));
      const double p1 = M(0, 0) * qd_(0) + M(0, 1) * qd_(1);
      qd_(0) = p1 / M(0, 0);
      qd_(1) = 0.0;
    }
  }

  ReacherOptions options_;
  double m1c1sqI1_ = 0, m2_ = 0, c2_ = 0, I2_ = 0;
  Task task_;
  Eigen::Vector2d goal_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d q_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d qd_ = Eigen::Vector2d::Zero();
  int steps_ = 0;
};

static_assert(ScriptedEnvironment<Reacher>);

}  // namespace metapref

#endif
