/**
 * @file envs/cheetah.hpp
 * @brief The planar cheetah running at a target velocity (the paper's Cheetah Velocity), a
 *        small rigid-body model written from the equations.  MIT License.
 *
 * Model (dimensions and masses close to the common MuJoCo `half_cheetah`, in the (x, z) plane,
 * x forward, z up, angles counter-clockwise so a positive pitch lifts the nose; MuJoCo's hinge
 * angles about +y are the negatives of ours, so its ranges appear negated):
 *  - torso: a 1 m rod centred on the base point, 6.36 kg, inertia 0.53 kg m^2 (m L^2 / 12);
 *  - back leg from the hip (-0.5, 0) of the torso: thigh (hinge to knee (0.16, -0.25),
 *    1.54 kg), shin (knee to ankle (-0.28, -0.14), 1.58 kg), foot (ankle to toe
 *    (0.055, -0.188), 1.07 kg);
 *  - front leg from the hip (0.5, 0): thigh (to (-0.14, -0.24), 1.43 kg), shin (to
 *    (0.13, -0.18), 1.18 kg), foot (to (0.085, -0.128), 0.85 kg);
 *    each link a uniform rod from its hinge to its far end (centre of mass at the middle,
 *    inertia m L^2 / 12).  Total mass 14.01 kg.
 *  - six hinges (back thigh, shin, foot, front thigh, shin, foot) with ranges (rad)
 *    [-1.05, 0.52], [-0.785, 0.785], [-0.785, 0.4], [-0.7, 1.0], [-0.87, 1.2], [-0.5, 0.5],
 *    springs k = (240, 180, 120, 180, 120, 60) N m/rad towards 0, damping
 *    d = (6, 4.5, 3, 4.5, 3, 1.5) N m s/rad, armature 0.1 kg m^2, motors tau = gear * a with
 *    gears (120, 90, 60, 120, 60, 30) N m and a in [-1, 1]^6 (all MuJoCo's values).
 *  - the free base (x, z, pitch) under gravity 9.81 m/s^2.
 * Dynamics: M(q) qdd + b(q, qd) = tau - d thetad - k theta + sum_c J_c^T F_c (see
 * envs/detail/planar_rigid_body.hpp for M and b).
 *
 * Ground contact (the plane z = 0) at 8 points: both torso ends (the hips), the knees, the
 * ankles and the toes, each a sphere of radius 0.046 m (the capsules' radius).  Penetration
 * delta = radius - z_c; when delta > 0 the ground pushes with a spring-damper and Coulomb
 * friction (regularised below a slip speed v_s, so the tangential force is continuous):
 * \f[ F_n = \max(0,\ k_c\,\delta - c_c\,\dot z_c),\qquad
 *     F_t = -\mu F_n\,\mathrm{clamp}(\dot x_c / v_s, -1, 1) \f]
 * with k_c = 2.5e4 N/m, c_c = 300 N s/m, mu = 0.4 (MuJoCo's friction), v_s = 0.05 m/s.  Static
 * penetration at rest is a few millimetres (the test states the bound).
 *
 * Integration: semi-implicit (symplectic) Euler with h = 1 ms, 50 substeps per 0.05 s control
 * step (MuJoCo's 0.01 s x frame skip 5): qd += h M^-1 (Q - b); q += h qd.  After each substep a
 * hinge outside its range is clamped to it and, if it still moves outwards, a perfectly
 * inelastic constraint impulse stops it: Delta qd = M^-1 e_j lambda with
 * lambda = -qd_j / (M^-1)_jj (momentum-conserving, never adds energy), so the ranges hold
 * exactly.
 *
 * Task: the target forward speed v* (m/s).  Observation (17): base z, pitch, the six hinge
 * angles, then the nine velocities (xd, zd, pitchd, six hinge rates): everything but x.
 * Reward with v_x = (x_after - x_before) / 0.05:
 * \f[ r = -|v_x - v^*| - 0.1\,\|a\|^2 \f]
 * never terminates, truncated after 500 steps (25 s).  info.goalDistance = |v_x - v*|,
 * info.success = |v_x - v*| <= 0.1 m/s.  Reset (as gym): base at (0, 0.7, 0) with every position
 * coordinate perturbed by U(-0.1, 0.1) (hinges clamped to their ranges) and every velocity by
 * 0.1 N(0, 1).  State vector: (q (9), qd (9), elapsedSteps).
 *
 * Task family: 0.25, 0.5, ..., 2.75 m/s; 1.5 is held out for evaluation (the paper's setup),
 * 0.75 and 2.25 for validation (our choice), the other 8 train.
 *
 * Drawing: scene() is a side view (links hip-knee-ankle-toe and the torso between the hips, the
 * contact spheres as bodies, the ground line); sceneFromObservation() draws the same pose at
 * x = 0 and hands the observed forward velocity to the teachers, which integrate it over a
 * segment (teacher/render.hpp), so a person sees both the gait and the ground covered.
 */
#ifndef METAPREF_ENVS_CHEETAH_HPP
#define METAPREF_ENVS_CHEETAH_HPP

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <string_view>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/envs/detail/planar_rigid_body.hpp"

namespace metapref {

//! Physical and task constants of the cheetah (see the file comment for their meaning).
struct CheetahOptions {
  double gravity = 9.81;            //!< m/s^2
  double timeStep = 0.05;           //!< s per control step
  int substeps = 50;                //!< semi-implicit Euler substeps per control step
  bool actuation = true;            //!< motors on (off: the action is ignored)
  bool contact = true;              //!< ground contact on
  bool jointDamping = true;         //!< hinge damping on
  bool jointSprings = true;         //!< hinge springs on
  bool jointLimits = true;          //!< hinge ranges enforced
  double armature = 0.1;            //!< reflected rotor inertia of each hinge (kg m^2)
  double contactRadius = 0.046;     //!< radius of the contact spheres (m)
  double contactStiffness = 2.5e4;  //!< k_c (N/m)
  double contactDamping = 300.0;    //!< c_c (N s/m)
  double friction = 0.4;            //!< Coulomb coefficient mu
  double slipSpeed = 0.05;          //!< v_s of the regularised friction (m/s)
  double initialHeight = 0.7;       //!< base z at reset (m)
  double resetNoise = 0.1;          //!< position noise U(-r, r) and velocity noise r N(0, 1)
  double controlCost = 0.1;         //!< weight of ||a||^2
  double successTolerance = 0.1;    //!< info.success when |v_x - v*| <= this (m/s)
  int maxEpisodeSteps = 500;        //!< time limit (truncation)

  void validate() const {
    constexpr std::string_view w = "metapref::CheetahOptions::validate()";
    const double inf = std::numeric_limits<double>::infinity();
    detail::checkRange(w, "gravity", gravity, 0.0, inf);
    detail::checkRange(w, "timeStep", timeStep, 1e-6, 1.0);
    if (substeps < 1) detail::fail(w, "substeps", ">= 1", substeps);
    detail::checkRange(w, "armature", armature, 0.0, inf);
    detail::checkRange(w, "contactRadius", contactRadius, 0.0, 1.0);
    detail::checkRange(w, "contactStiffness", contactStiffness, 0.0, inf);
    detail::checkRange(w, "contactDamping", contactDamping, 0.0, inf);
    detail::checkRange(w, "friction", friction, 0.0, inf);
    detail::checkRange(w, "slipSpeed", slipSpeed, 1e-9, inf);
    detail::checkRange(w, "initialHeight", initialHeight, 0.0, inf);
    detail::checkRange(w, "resetNoise", resetNoise, 0.0, 1.0);
    detail::checkRange(w, "controlCost", controlCost, 0.0, inf);
    detail::checkRange(w, "successTolerance", successTolerance, 0.0, inf);
    if (maxEpisodeSteps < 1) detail::fail(w, "maxEpisodeSteps", ">= 1", maxEpisodeSteps);
  }
};

//! The planar cheetah at a target velocity (environment name "cheetah_velocity").
class Cheetah {
 public:
  static constexpr std::string_view kName = "cheetah_velocity";
  using Tree = detail::PlanarTree<7>;
  using Vec = Tree::Vec;
  using Mat = Tree::Mat;
  static constexpr int kDof = Tree::kDof;     //!< 9 coordinates
  static constexpr int kHinges = 6;
  static constexpr int kContacts = 8;

  //! Hinge ranges (rad), springs, damping and gears, in hinge order (see the file comment).
  static constexpr std::array<double, 6> kLower{-1.05, -0.785, -0.785, -0.7, -0.87, -0.5};
  static constexpr std::array<double, 6> kUpper{0.52, 0.785, 0.4, 1.0, 1.2, 0.5};
  static constexpr std::array<double, 6> kStiffness{240, 180, 120, 180, 120, 60};
  static constexpr std::array<double, 6> kDamping{6, 4.5, 3, 4.5, 3, 1.5};
  static constexpr std::array<double, 6> kGear{120, 90, 60, 120, 60, 30};

  explicit Cheetah(CheetahOptions options = {}) : options_(options) {
    options_.validate();
    // Link vectors from each hinge to the link's far end, in the link's own frame.
    const std::array<Eigen::Vector2d, 7> link{
        Eigen::Vector2d(1.0, 0.0),       Eigen::Vector2d(0.16, -0.25), Eigen::Vector2d(-0.28, -0.14),
        Eigen::Vector2d(0.055, -0.188),  Eigen::Vector2d(-0.14, -0.24), Eigen::Vector2d(0.13, -0.18),
        Eigen::Vector2d(0.085, -0.128)};
    const std::array<double, 7> mass{6.36, 1.54, 1.58, 1.07, 1.43, 1.18, 0.85};
    const std::array<int, 7> parent{-1, 0, 1, 2, 0, 4, 5};
    std::array<detail::PlanarBody, 7> b{};
    for (std::size_t i = 0; i < 7; ++i) {
      b[i].parent = parent[i];
      b[i].mass = mass[i];
      b[i].inertia = mass[i] * link[i].squaredNorm() / 12.0;
      b[i].com = i == 0 ? Eigen::Vector2d::Zero() : Eigen::Vector2d(link[i] / 2.0);
    }
    b[1].jointOffset = Eigen::Vector2d(-0.5, 0.0);
    b[2].jointOffset = link[1];
    b[3].jointOffset = link[2];
    b[4].jointOffset = Eigen::Vector2d(0.5, 0.0);
    b[5].jointOffset = link[4];
    b[6].jointOffset = link[5];
    tree_ = Tree(b, options_.armature);
    toe_[0] = link[3];
    toe_[1] = link[6];
    setTask(taskFamily().evaluation);
  }

  //! Speeds 0.25..2.75 step 0.25: train 8, validation {0.75, 2.25}, evaluation 1.5.
  static TaskFamily taskFamily() {
    TaskFamily f;
    f.env = std::string(kName);
    for (int k = 1; k <= 11; ++k) {
      const double v = 0.25 * k;
      if (v == 1.5) continue;
      if (v == 0.75 || v == 2.25)
        f.validation.push_back({v});
      else
        f.train.push_back({v});
    }
    f.evaluation = {1.5};
    return f;
  }

  //! The base near (0, 0.7, 0) with small random perturbations (file comment).
  Observation reset(Rng& rng) {
    const double r = options_.resetNoise;
    q_.setZero();
    q_(1) = options_.initialHeight;
    for (int i = 0; i < kDof; ++i) q_(i) += uniform(rng, -r, r);
    for (int i = 0; i < kDof; ++i) qd_(i) = r * normal(rng);
    for (int j = 0; j < kHinges; ++j)
      q_(3 + j) = std::clamp(q_(3 + j), kLower[static_cast<std::size_t>(j)], kUpper[static_cast<std::size_t>(j)]);
    steps_ = 0;
    return observation();
  }

  //! Advances one control step (file comment).
  StepResult step(const Eigen::VectorXd& action) {
    constexpr std::string_view w = "metapref::Cheetah::step()";
    if (steps_ >= options_.maxEpisodeSteps) detail::fail(w, "the time limit was reached, call reset() first");
    const Eigen::VectorXd u = detail::clipAction(w, action, actionLow(), actionHigh());
    Vec tau = Vec::Zero();
    if (options_.actuation)
      for (int j = 0; j < kHinges; ++j) tau(3 + j) = kGear[static_cast<std::size_t>(j)] * u(j);
    const double x0 = q_(0);
    const double h = options_.timeStep / options_.substeps;
    for (int k = 0; k < options_.substeps; ++k) substep(tau, h);
    ++steps_;
    StepResult res;
    res.observation = observation();
    const double vx = (q_(0) - x0) / options_.timeStep;
    const double err = std::abs(vx - target_);
    res.reward = -err - options_.controlCost * u.squaredNorm();
    res.info.goalDistance = err;
    res.info.success = err <= options_.successTolerance;
    res.truncated = steps_ >= options_.maxEpisodeSteps;
    return res;
  }

  //! (z, pitch, six hinge angles, nine velocities).
  Observation observation() const {
    Observation o(17);
    o.head<8>() = q_.tail<8>();
    o.tail<9>() = qd_;
    return o;
  }

  Eigen::Index observationDim() const { return 17; }
  Eigen::Index actionDim() const { return 6; }
  Eigen::VectorXd actionLow() const { return Eigen::VectorXd::Constant(6, -1.0); }
  Eigen::VectorXd actionHigh() const { return Eigen::VectorXd::Constant(6, 1.0); }
  //! Hinge angles within their ranges, everything else unbounded.
  Eigen::VectorXd observationLow() const {
    Eigen::VectorXd lo = Eigen::VectorXd::Constant(17, -std::numeric_limits<double>::infinity());
    for (int j = 0; j < kHinges; ++j) lo(2 + j) = kLower[static_cast<std::size_t>(j)];
    return lo;
  }
  Eigen::VectorXd observationHigh() const {
    Eigen::VectorXd hi = Eigen::VectorXd::Constant(17, std::numeric_limits<double>::infinity());
    for (int j = 0; j < kHinges; ++j) hi(2 + j) = kUpper[static_cast<std::size_t>(j)];
    return hi;
  }

  const Task& task() const { return task_; }
  //! Sets the target speed v* (one parameter, |v*| <= 10 m/s).
  void setTask(const Task& t) {
    constexpr std::string_view w = "metapref::Cheetah::setTask()";
    detail::checkTaskSize(w, t, 1);
    detail::checkRange(w, "target velocity", t[0], -10.0, 10.0);
    task_ = t;
    target_ = t[0];
  }
  double targetVelocity() const { return target_; }

  //! (q (9), qd (9), elapsedSteps).
  Eigen::VectorXd state() const {
    Eigen::VectorXd s(19);
    s << q_, qd_, static_cast<double>(steps_);
    return s;
  }
  /**
   * Restores a state from state(): hinge angles within their ranges and, with contact on, no
   * contact sphere wholly under the ground (z_c >= -contactRadius; a penetration of 2 r = 9.2 cm
   * would take a spring force of 2300 N), so that a base placed under the ground is refused
   * rather than launched by the contact springs.
   */
  void setState(const Eigen::VectorXd& s) {
    constexpr std::string_view w = "metapref::Cheetah::setState()";
    const int steps = detail::checkState(w, s, 19, options_.maxEpisodeSteps);
    if (options_.jointLimits)
      for (int j = 0; j < kHinges; ++j)
        detail::checkRange(w, "hinge angle", s(3 + j), kLower[static_cast<std::size_t>(j)] - 1e-12,
                           kUpper[static_cast<std::size_t>(j)] + 1e-12);
    if (options_.contact) {
      const std::array<Eigen::Vector2d, kContacts> pts = contactPoints(s.head<9>());
      for (std::size_t c = 0; c < pts.size(); ++c)
        if (pts[c].y() < -options_.contactRadius)
          detail::fail(w, "height of contact point " + std::to_string(c) + " (the body under the ground)",
                       ">= -contactRadius = " + detail::str(-options_.contactRadius), pts[c].y());
    }
    q_ = s.head<9>();
    qd_ = s.segment<9>(9);
    steps_ = steps;
  }

  //! Generalised coordinates (x, z, pitch, six hinges) and their rates.
  const Vec& positions() const { return q_; }
  const Vec& velocities() const { return qd_; }
  const Tree& tree() const { return tree_; }

  //! Frames of the bodies at (q, qd).
  Tree::Frames frames(const Vec& q, const Vec& qd) const {
    Tree::Frames f;
    tree_.frames(q, qd, f);
    return f;
  }
  //! Mass matrix at q.
  Mat massMatrix(const Vec& q) const {
    const Tree::Frames f = frames(q, Vec::Zero());
    Mat M;
    Vec b;
    tree_.dynamics(f, 0.0, M, b);
    return M;
  }
  //! The 8 contact points at q (back hip, knee, ankle, toe, front hip, knee, ankle, toe).
  std::array<Eigen::Vector2d, kContacts> contactPoints(const Vec& q) const {
    const Tree::Frames f = frames(q, Vec::Zero());
    std::array<Eigen::Vector2d, kContacts> p{};
    for (int c = 0; c < kContacts; ++c) p[static_cast<std::size_t>(c)] = contactPoint(f, c).second;
    return p;
  }
  //! Kinetic energy qd^T M qd / 2 (J).
  double kineticEnergy() const { return 0.5 * qd_.dot(massMatrix(q_) * qd_); }
  //! Gravitational plus hinge-spring potential energy (J); springs count only if enabled.
  double potentialEnergy() const {
    const Tree::Frames f = frames(q_, qd_);
    double v = tree_.potentialEnergy(f, options_.gravity);
    if (options_.jointSprings)
      for (int j = 0; j < kHinges; ++j) v += 0.5 * kStiffness[static_cast<std::size_t>(j)] * q_(3 + j) * q_(3 + j);
    return v;
  }
  //! Total linear momentum (kg m/s).
  Eigen::Vector2d linearMomentum() const { return tree_.linearMomentum(frames(q_, qd_), qd_); }
  //! Deepest penetration of the contact spheres into the ground (m; <= 0 when none touches).
  double penetration() const {
    double d = -std::numeric_limits<double>::infinity();
    for (const Eigen::Vector2d& p : contactPoints(q_)) d = std::max(d, options_.contactRadius - p.y());
    return d;
  }

  //! Side view: the ground line, torso and legs as links, the contact spheres as bodies.
  Scene scene() const { return sideView(q_, 1.5); }

  /**
   * The side view of a state known only by its observation (17 finite numbers, else
   * std::nullopt): the pose is exact (the same forward kinematics as scene(), at base x = 0),
   * but x itself is not observed, so the scene's frame carries the observed forward velocity
   * xd (frameVelocity, frameTimeStep = the control step) for segmentScenes() to place the steps
   * of a segment by integrating it.  The ground line is long (x = -100 .. 100 m) so that it
   * spans any segment's view.  No goal (the target speed is not drawable anyway).
   */
  std::optional<Scene> sceneFromObservation(const Eigen::VectorXd& observation) const {
    if (observation.size() != observationDim() || !observation.allFinite()) return std::nullopt;
    Vec q;
    q(0) = 0.0;
    q.tail<8>() = observation.head<8>();
    Scene sc = sideView(q, 100.0);
    sc.frameVelocity = Eigen::Vector2d(observation(8), 0.0);
    sc.frameTimeStep = options_.timeStep;
    return sc;
  }

  int maxEpisodeSteps() const { return options_.maxEpisodeSteps; }
  int elapsedSteps() const { return steps_; }
  std::string_view name() const { return kName; }
  const CheetahOptions& options() const { return options_; }

 private:
  //! Side view at q: arena x +- 1.5 m around the base, ground line x +- `ground` m.
  Scene sideView(const Vec& q, double ground) const {
    Scene sc;
    sc.lower = Eigen::Vector2d(q(0) - 1.5, -0.2);
    sc.upper = Eigen::Vector2d(q(0) + 1.5, 1.3);
    sc.walls.push_back({Eigen::Vector2d(q(0) - ground, 0.0), Eigen::Vector2d(q(0) + ground, 0.0), 0.01, "ground"});
    const auto pts = contactPoints(q);
    sc.links.push_back({pts[0], pts[4], 2 * options_.contactRadius, "torso"});
    const char* names[6] = {"back_thigh", "back_shin", "back_foot", "front_thigh", "front_shin", "front_foot"};
    for (int leg = 0; leg < 2; ++leg)
      for (int s = 0; s < 3; ++s) {
        const auto a = static_cast<std::size_t>(4 * leg + s), b = static_cast<std::size_t>(4 * leg + s + 1);
        sc.links.push_back({pts[a], pts[b], 2 * options_.contactRadius, names[3 * leg + s]});
      }
    for (const Eigen::Vector2d& p : pts) sc.bodies.push_back({p, options_.contactRadius, "contact"});
    return sc;
  }

  //! Contact point c: (body it is fixed on, world position).
  std::pair<int, Eigen::Vector2d> contactPoint(const Tree::Frames& f, int c) const {
    const int leg = c / 4, k = c % 4;  // k: 0 hip, 1 knee, 2 ankle, 3 toe
    const int first = leg == 0 ? 1 : 4;
    if (k < 3) {
      // The hinge point of body first + k, which is fixed on its parent.
      const int body = first + k;
      return {tree_.body(body).parent, f.hinge[static_cast<std::size_t>(body)]};
    }
    const int foot = first + 2;
    return {foot, Tree::pointOn(f, foot, toe_[static_cast<std::size_t>(leg)])};
  }

  void substep(const Vec& tau, double h) {
    tree_.frames(q_, qd_, frames_);
    tree_.dynamics(frames_, options_.gravity, M_, bias_);
    force_ = tau - bias_;
    for (int j = 0; j < kHinges; ++j) {
      const auto u = static_cast<std::size_t>(j);
      if (options_.jointSprings) force_(3 + j) -= kStiffness[u] * q_(3 + j);
      if (options_.jointDamping) force_(3 + j) -= kDamping[u] * qd_(3 + j);
    }
    if (options_.contact) {
      for (int c = 0; c < kContacts; ++c) {
        const auto [body, p] = contactPoint(frames_, c);
        const double pen = options_.contactRadius - p.y();
        if (pen <= 0) continue;
        tree_.pointJacobian(frames_, body, p, J_);
        const Eigen::Vector2d v = J_ * qd_;
        const double fn = std::max(0.0, options_.contactStiffness * pen - options_.contactDamping * v.y());
        const double ft = -options_.friction * fn * std::clamp(v.x() / options_.slipSpeed, -1.0, 1.0);
        force_.noalias() += J_.transpose() * Eigen::Vector2d(ft, fn);
      }
    }
    llt_.compute(M_);
    qd_ += h * llt_.solve(force_);
    q_ += h * qd_;
    if (options_.jointLimits) enforceLimits();
  }

  void enforceLimits() {
    for (int j = 0; j < kHinges; ++j) {
      const auto u = static_cast<std::size_t>(j);
      const int i = 3 + j;
      double side = 0;
      if (q_(i) > kUpper[u]) {
        q_(i) = kUpper[u];
        side = 1;
      } else if (q_(i) < kLower[u]) {
        q_(i) = kLower[u];
        side = -1;
      }
      if (side == 0 || qd_(i) * side <= 0) continue;
      // Inelastic impulse on hinge i: Delta qd = M^-1 e_i lambda, (qd + Delta qd)_i = 0.
      unit_.setZero();
      unit_(i) = 1.0;
      const Vec col = llt_.solve(unit_);
      qd_ -= col * (qd_(i) / col(i));
      qd_(i) = 0.0;
    }
  }

  CheetahOptions options_;
  Tree tree_;
  std::array<Eigen::Vector2d, 2> toe_{};
  Task task_;
  double target_ = 0.0;
  Vec q_ = Vec::Zero();
  Vec qd_ = Vec::Zero();
  int steps_ = 0;
  // Substep workspaces (fixed size: no heap allocation).
  Tree::Frames frames_{};
  Mat M_ = Mat::Zero();
  Vec bias_ = Vec::Zero(), force_ = Vec::Zero(), unit_ = Vec::Zero();
  Tree::PointJacobian J_ = Tree::PointJacobian::Zero();
  Eigen::LLT<Mat> llt_;
};

static_assert(Environment<Cheetah>);

}  // namespace metapref

#endif
