/**
 * @file envs/panda.hpp
 * @brief Kinematics of the 7-joint Franka Emika Panda: forward kinematics from the published
 *        Denavit-Hartenberg parameters, the geometric Jacobian and damped-least-squares inverse
 *        kinematics within the joint limits.  MIT License.
 *
 * Parameters (Franka's documentation, modified / Craig convention): frame i follows frame i-1 by
 * \f[ T_i = \mathrm{Rot}_x(\alpha_{i-1})\,\mathrm{Trans}_x(a_{i-1})\,\mathrm{Rot}_z(\theta_i)\,
 *          \mathrm{Trans}_z(d_i) \f]
 * with, for joints 1..7,
 *   a     = (0, 0, 0, 0.0825, -0.0825, 0, 0.088) m,
 *   d     = (0.333, 0, 0.316, 0, 0.384, 0, 0) m,
 *   alpha = (0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2),
 * then the flange: a = 0, d = 0.107, alpha = 0, theta = 0.  Joint i rotates about the z axis of
 * frame i.  The end effector e is the flange (the hand base, the point the authors' IK
 * controls); the fingertip is 0.1034 m further along the flange's z axis (Franka's documented
 * TCP offset of the hand).  Joint limits (rad): q1, q3, q5, q7 in +-2.8973, q2 in +-1.7628,
 * q4 in [-3.0718, -0.0698], q6 in [-0.0175, 3.7525].
 *
 * Reference poses (both checked in tests/test_panda.cpp against a separately written product):
 * Franka's "ready" pose q = (0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4) puts the flange at
 * (0.3069, 0, 0.5903) (the fingertip at (0.3069, 0, 0.4869)); the authors' reset pose
 * q = (0, 0, 0, -pi/2, 0, pi/2, pi/4) (home() here: upper arm vertical, forearm horizontal) puts
 * it at (0.0825 + 0.384 + 0.088, 0, 0.333 + 0.316 + 0.0825 - 0.107) = (0.5545, 0, 0.6245), in both
 * cases pointing straight down.
 *
 * PandaArm (below) is the kinematic arm of the Panda tasks: an action a in [-1, 1]^3 moves the
 * IK target to clip(e + 0.05 a, box) with the flange orientation held at that of home(), and
 * the joints jump to the IK solution, warm-started from the current joints (when that solve misses
 * the tolerance a second one from home() is tried and the better kept: warm starts can stall
 * with the elbow stretched on its limit) (a quasi-static, perfectly tracking arm; the authors' PyBullet
 * arm runs position control for 0.04 s per step).  Workspace box of the flange (the authors' goal
 * box): [0.1, -0.4, 0.12] .. [1.0, 0.4, 1.0] m; its far corners lie beyond the arm's reach, where
 * IK returns the closest pose it finds.
 *
 * Geometric Jacobian (6 x 7, linear rows first): column i = (z_i x (e - o_i), z_i) with o_i, z_i
 * the origin and z axis of frame i.
 *
 * Inverse kinematics (damped least squares): with the 6-vector error
 * err = (p* - e, w (r_1 x r*_1 + r_2 x r*_2 + r_3 x r*_3) / 2) (r_k the columns of the current
 * and target rotations, w the orientation weight), iterate
 * \f[ \Delta q = J_w^T (J_w J_w^T + \lambda^2 I)^{-1} \mathrm{err},\quad
 *     q \leftarrow \mathrm{clamp}(q + \Delta q, q_{lo}, q_{hi}) \f]
 * (J_w the Jacobian with the angular rows scaled by w, without the columns of joints resting on
 * a limit that the step would push outwards, the step length capped) until the
 * position error is below the tolerance or the iteration budget runs out, and return the iterate
 * with the smallest ||err|| (the start included, so a solve never makes the pose worse).
 * Clamping after every step keeps every iterate within the limits.
 */
#ifndef METAPREF_ENVS_PANDA_HPP
#define METAPREF_ENVS_PANDA_HPP

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "metapref/core/check.hpp"
#include "metapref/core/random.hpp"
#include "metapref/envs/concepts.hpp"

namespace metapref {

//! Options of the damped-least-squares IK.
struct PandaIkOptions {
  int maxIterations = 100;          //!< iteration budget (0: only measure the error at the start)
  double tolerance = 1e-4;          //!< stop when the position error is below this (m)
  double orientationTolerance = 1e-3;  //!< ... and the orientation error below this (rad)
  double damping = 0.01;            //!< lambda
  double orientationWeight = 0.5;   //!< w (m per rad)
  double maxStep = 0.2;             //!< cap of ||Delta q||_inf per iteration (rad)

  void validate() const {
    constexpr std::string_view w = "metapref::PandaIkOptions::validate()";
    const double inf = std::numeric_limits<double>::infinity();
    if (maxIterations < 0) detail::fail(w, "maxIterations", ">= 0", maxIterations);
    detail::checkRange(w, "tolerance", tolerance, 0.0, inf);
    detail::checkRange(w, "orientationTolerance", orientationTolerance, 0.0, inf);
    detail::checkRange(w, "damping", damping, 0.0, inf);
    detail::checkRange(w, "orientationWeight", orientationWeight, 0.0, inf);
    detail::checkRange(w, "maxStep", maxStep, 1e-9, inf);
  }
};

//! Result of PandaKinematics::solveIk().
struct PandaIkResult {
  double positionError = 0.0;     //!< ||p* - e|| at the returned q (m)
  double orientationError = 0.0;  //!< norm of the orientation error vector (rad)
  int iterations = 0;             //!< iterations used
  bool converged = false;         //!< both tolerances met
};

//! Forward / inverse kinematics of the Panda (stateless; see the file comment).
class PandaKinematics {
 public:
  using Joints = Eigen::Matrix<double, 7, 1>;
  using Jacobian = Eigen::Matrix<double, 6, 7>;
  using Pose = Eigen::Matrix4d;

  static constexpr std::array<double, 7> kA{0, 0, 0, 0.0825, -0.0825, 0, 0.088};
  static constexpr std::array<double, 7> kD{0.333, 0, 0.316, 0, 0.384, 0, 0};
  static constexpr std::array<double, 7> kAlpha{0,
                                                -std::numbers::pi / 2,
                                                std::numbers::pi / 2,
                                                std::numbers::pi / 2,
                                                -std::numbers::pi / 2,
                                                std::numbers::pi / 2,
                                                std::numbers::pi / 2};
  static constexpr double kFlange = 0.107;       //!< flange offset along z_7 (m)
  static constexpr double kFingertip = 0.1034;   //!< fingertip beyond the flange along its z (m)
  static constexpr std::array<double, 7> kLower{-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973};
  static constexpr std::array<double, 7> kUpper{2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973};

  //! The authors' reset pose (0, 0, 0, -pi/2, 0, pi/2, pi/4).
  static Joints home() {
    Joints q;
    q << 0, 0, 0, -std::numbers::pi / 2, 0, std::numbers::pi / 2, std::numbers::pi / 4;
    return q;
  }
  static Joints lower() { return Eigen::Map<const Joints>(kLower.data()); }
  static Joints upper() { return Eigen::Map<const Joints>(kUpper.data()); }
  //! Whether q is within the limits (with slack `tol`).
  static bool withinLimits(const Joints& q, double tol = 0.0) {
    for (int i = 0; i < 7; ++i)
      if (q(i) < kLower[static_cast<std::size_t>(i)] - tol || q(i) > kUpper[static_cast<std::size_t>(i)] + tol) return false;
    return true;
  }
  static Joints clampToLimits(const Joints& q) { return q.cwiseMax(lower()).cwiseMin(upper()); }

  /**
   * Frames 1..7 (index 0..6) and the flange (index 7) in the base frame.
   */
  static std::array<Pose, 8> frames(const Joints& q) {
    std::array<Pose, 8> T{};
    Pose cur = Pose::Identity();
    for (int i = 0; i < 7; ++i) {
      const auto u = static_cast<std::size_t>(i);
      cur = cur * link(kA[u], kD[u], kAlpha[u], q(i));
      T[u] = cur;
    }
    T[7] = cur * link(0.0, kFlange, 0.0, 0.0);
    return T;
  }
  //! The flange pose (end effector).
  static Pose flangePose(const Joints& q) { return frames(q)[7]; }
  //! End-effector (flange) position.
  static Eigen::Vector3d endEffector(const Joints& q) { return flangePose(q).block<3, 1>(0, 3); }
  //! Fingertip position (kFingertip beyond the flange along its z axis).
  static Eigen::Vector3d fingertip(const Joints& q) {
    const Pose T = flangePose(q);
    return T.block<3, 1>(0, 3) + kFingertip * T.block<3, 1>(0, 2);
  }

  //! Geometric Jacobian of the flange (linear rows 0..2, angular rows 3..5).
  static Jacobian jacobian(const Joints& q) {
    const std::array<Pose, 8> T = frames(q);
    return jacobian(T);
  }
  static Jacobian jacobian(const std::array<Pose, 8>& T) {
    Jacobian J;
    const Eigen::Vector3d e = T[7].block<3, 1>(0, 3);
    for (int i = 0; i < 7; ++i) {
      const auto u = static_cast<std::size_t>(i);
      const Eigen::Vector3d z = T[u].block<3, 1>(0, 2), o = T[u].block<3, 1>(0, 3);
      J.block<3, 1>(0, i) = z.cross(e - o);
      J.block<3, 1>(3, i) = z;
    }
    return J;
  }

  /**
   * Damped-least-squares IK towards position `target` and rotation `rotation` (of the flange),
   * starting from (and overwriting) q, which stays within the limits.
   */
  static PandaIkResult solveIk(Joints& q, const Eigen::Vector3d& target, const Eigen::Matrix3d& rotation,
                               const PandaIkOptions& options = {}) {
    options.validate();
    detail::checkFinite("metapref::PandaKinematics::solveIk()", "target", target);
    detail::checkFinite("metapref::PandaKinematics::solveIk()", "rotation", rotation);
    detail::checkFinite("metapref::PandaKinematics::solveIk()", "start joints `q`", q);
    PandaIkResult res, best;
    q = clampToLimits(q);
    Joints bestQ = q;
    double bestCost = std::numeric_limits<double>::infinity();
    const double w = options.orientationWeight, lam2 = options.damping * options.damping;
    for (int it = 0;; ++it) {
      const std::array<Pose, 8> T = frames(q);
      Eigen::Matrix<double, 6, 1> err;
      err.head<3>() = target - T[7].block<3, 1>(0, 3);
      const Eigen::Matrix3d R = T[7].block<3, 3>(0, 0);
      Eigen::Vector3d eo = Eigen::Vector3d::Zero();
      for (int k = 0; k < 3; ++k) eo += 0.5 * R.col(k).cross(rotation.col(k));
      err.tail<3>() = w * eo;
      res.positionError = err.head<3>().norm();
      res.orientationError = eo.norm();
      res.iterations = it;
      res.converged = res.positionError <= options.tolerance && res.orientationError <= options.orientationTolerance;
      // Keep the best iterate (the start included), so a solve never leaves the arm worse off.
      const double cost = err.squaredNorm();
      if (cost < bestCost) {
        bestCost = cost;
        bestQ = q;
        best = res;
      }
      if (res.converged || it >= options.maxIterations) break;
      Jacobian J = jacobian(T);
      J.bottomRows<3>() *= w;
      // Active set: a joint at a limit that the step would push further out is frozen (its
      // column removed) and the step recomputed, so the other joints take over its share.
      Joints dq;
      for (int pass = 0; pass < 8; ++pass) {
        const Eigen::Matrix<double, 6, 6> A = J * J.transpose() + lam2 * Eigen::Matrix<double, 6, 6>::Identity();
        dq.noalias() = J.transpose() * A.partialPivLu().solve(err);
        bool frozen = false;
        for (int i = 0; i < 7; ++i) {
          const auto u = static_cast<std::size_t>(i);
          const bool out = (q(i) <= kLower[u] && dq(i) < 0) || (q(i) >= kUpper[u] && dq(i) > 0);
          if (out && J.col(i).squaredNorm() > 0) {
            J.col(i).setZero();
            frozen = true;
          }
        }
        if (!frozen) break;
      }
      const double m = dq.cwiseAbs().maxCoeff();
      if (m > options.maxStep) dq *= options.maxStep / m;
      q = clampToLimits(q + dq);
    }
    q = bestQ;
    best.iterations = res.iterations;
    return best;
  }

  //! One modified-DH transform Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d).
  static Pose link(double a, double d, double alpha, double theta) {
    const double ct = std::cos(theta), st = std::sin(theta), ca = std::cos(alpha), sa = std::sin(alpha);
    Pose T;
    T << ct, -st, 0, a,                //
        st * ca, ct * ca, -sa, -d * sa,  //
        st * sa, ct * sa, ca, d * ca,    //
        0, 0, 0, 1;
    return T;
  }
};

//! Options of the kinematic arm shared by the Panda tasks (see the file comment).
struct PandaArmOptions {
  double maxDisplacement = 0.05;  //!< metres per unit action per axis
  Eigen::Vector3d workspaceLow = Eigen::Vector3d(0.1, -0.4, 0.12);  //!< flange box, lower corner (m)
  Eigen::Vector3d workspaceHigh = Eigen::Vector3d(1.0, 0.4, 1.0);   //!< flange box, upper corner (m)
  double initializationNoise = 0.35;  //!< reset: flange at home + U(-1, 1)^3 * this, clipped to the box
  PandaIkOptions ik{.maxIterations = 30};  //!< IK per step (warm-started from the current joints)

  void validate() const {
    constexpr std::string_view w = "metapref::PandaArmOptions::validate()";
    detail::checkRange(w, "maxDisplacement", maxDisplacement, 0.0, 1.0);
    for (int i = 0; i < 3; ++i)
      if (!(workspaceLow(i) < workspaceHigh(i)) || !std::isfinite(workspaceLow(i)) || !std::isfinite(workspaceHigh(i)))
        detail::fail(w, "workspaceHigh", "finite and above workspaceLow = " + detail::str(workspaceLow(i)),
                     workspaceHigh(i));
    detail::checkRange(w, "initializationNoise", initializationNoise, 0.0, 1.0);
    ik.validate();
  }
};

/**
 * The kinematic arm: joint angles q within the limits, moved by end-effector displacements
 * through IK with the home orientation held.
 */
class PandaArm {
 public:
  using Joints = PandaKinematics::Joints;

  explicit PandaArm(PandaArmOptions options = {}) : options_(std::move(options)) {
    options_.validate();
    rotation_ = PandaKinematics::flangePose(PandaKinematics::home()).block<3, 3>(0, 0);
    q_ = PandaKinematics::home();
  }

  //! Home pose, then the flange moved to home + U(-1, 1)^3 * noise (clipped to the box) by IK.
  void reset(Rng& rng) {
    q_ = PandaKinematics::home();
    Eigen::Vector3d t = PandaKinematics::endEffector(q_);
    for (int i = 0; i < 3; ++i) t(i) += options_.initializationNoise * uniform(rng, -1.0, 1.0);
    moveTo(clipToWorkspace(t), 100);
  }
  //! Moves the IK target to clip(e + maxDisplacement * a, box) and solves (a already clipped).
  PandaIkResult move(const Eigen::Vector3d& a) {
    return moveTo(clipToWorkspace(endEffector() + options_.maxDisplacement * a), options_.ik.maxIterations);
  }
  //! Solves IK towards `target` (with the held orientation), warm-started from the current q.
  PandaIkResult moveTo(const Eigen::Vector3d& target, int maxIterations) {
    PandaIkOptions o = options_.ik;
    o.maxIterations = maxIterations;
    PandaIkResult r = PandaKinematics::solveIk(q_, target, rotation_, o);
    if (r.converged) return r;
    // Warm starts can stall on the stretched-elbow limit (q4 = -0.0698): retry from home and
    // keep the better of the two.
    Joints q = PandaKinematics::home();
    const PandaIkResult h = PandaKinematics::solveIk(q, target, rotation_, o);
    const double w = o.orientationWeight;
    auto cost = [w](const PandaIkResult& x) {
      return x.positionError * x.positionError + w * w * x.orientationError * x.orientationError;
    };
    if (cost(h) < cost(r)) {
      q_ = q;
      return h;
    }
    return r;
  }
  Eigen::Vector3d clipToWorkspace(const Eigen::Vector3d& p) const {
    return p.cwiseMax(options_.workspaceLow).cwiseMin(options_.workspaceHigh);
  }

  const Joints& joints() const { return q_; }
  //! Sets the joints (must be within the limits; checked by the caller's setState).
  void setJoints(const Joints& q) { q_ = q; }
  Eigen::Vector3d endEffector() const { return PandaKinematics::endEffector(q_); }
  Eigen::Vector3d fingertip() const { return PandaKinematics::fingertip(q_); }
  const Eigen::Matrix3d& heldRotation() const { return rotation_; }
  const PandaArmOptions& options() const { return options_; }

  //! Checks joints read from a state vector.
  static void checkJoints(std::string_view where, const Joints& q) {
    for (int i = 0; i < 7; ++i)
      detail::checkRange(where, "joint angle q" + std::to_string(i + 1), q(i),
                         PandaKinematics::kLower[static_cast<std::size_t>(i)],
                         PandaKinematics::kUpper[static_cast<std::size_t>(i)]);
  }

  //! The arm seen from above: links between consecutive joint origins, flange and fingertip.
  void drawTopDown(Scene& sc) const {
    const std::array<PandaKinematics::Pose, 8> T = PandaKinematics::frames(q_);
    std::vector<Eigen::Vector2d> pts{Eigen::Vector2d::Zero()};
    for (const auto& P : T) pts.emplace_back(P(0, 3), P(1, 3));
    const Eigen::Vector3d tip = fingertip();
    pts.emplace_back(tip.x(), tip.y());
    for (std::size_t i = 0; i + 1 < pts.size(); ++i)
      if ((pts[i + 1] - pts[i]).norm() > 1e-6) sc.links.push_back({pts[i], pts[i + 1], 0.06, "link" + std::to_string(i)});
    sc.bodies.push_back({pts.back(), 0.01, "fingertip"});
  }

  /**
   * What a person is shown of a step known only by its flange position e (the Panda tasks'
   * sceneFromObservation): the table from above (arena (-0.2, -0.6) .. (1.1, 0.6) as scene()),
   * the workspace box as four walls, the robot's base as a 10 cm square (a thick wall at the
   * origin), and the end effector as the only body, at exactly
   * (ex, ey), its radius growing with its height like a hand seen from above,
   * r = 0.02 + 0.05 ez (m).  The arm itself is left out: its joints are not observed, and an
   * IK pose would be a guess (the arm is redundant; its pose depends on the path it took).
   */
  Scene tableView(const Eigen::Vector3d& e) const {
    Scene sc;
    sc.lower = Eigen::Vector2d(-0.2, -0.6);
    sc.upper = Eigen::Vector2d(1.1, 0.6);
    const Eigen::Vector2d lo = options_.workspaceLow.head<2>(), hi = options_.workspaceHigh.head<2>();
    const Eigen::Vector2d c[4] = {lo, Eigen::Vector2d(hi.x(), lo.y()), hi, Eigen::Vector2d(lo.x(), hi.y())};
    for (int k = 0; k < 4; ++k) sc.walls.push_back({c[k], c[(k + 1) % 4], 0.004, "workspace"});
    sc.walls.push_back({Eigen::Vector2d(-0.05, 0.0), Eigen::Vector2d(0.05, 0.0), 0.1, "base"});
    sc.bodies.push_back({Eigen::Vector2d(e.x(), e.y()), 0.02 + 0.05 * std::max(0.0, e.z()), "end_effector"});
    return sc;
  }

 private:
  PandaArmOptions options_;
  Eigen::Matrix3d rotation_ = Eigen::Matrix3d::Identity();
  Joints q_ = Joints::Zero();
};

}  // namespace metapref

#endif
