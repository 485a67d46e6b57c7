/**
 * @file envs/detail/planar_rigid_body.hpp
 * @brief Kinematics and dynamics of a planar tree of rigid bodies on a free base (x, z, pitch)
 *        with one hinge per non-root body.  MIT License.
 *
 * Coordinates live in the vertical (x, z) plane, x forward and z up; every angle is positive
 * counter-clockwise (from +x towards +z).  Body 0 (the root) is the base: its reference point
 * is at (x, z) and its angle is the pitch phi.  Body i > 0 hangs from body parent(i) by a
 * hinge at `jointOffset` (in the parent's frame) with relative angle theta_i, so its absolute
 * angle is alpha_i = alpha_parent + theta_i.  Generalised coordinates
 * q = (x, z, phi, theta_1, ..., theta_{B-1}), N = B + 2 of them.
 *
 * With R(a) the rotation by a, the hinge point and centre of mass of body i are
 *   p_i = p_parent + R(alpha_parent) o_i,   c_i = p_i + R(alpha_i) r_i   (p_0 = (x, z)).
 * The Jacobian of a point P fixed on body k has columns (1, 0) for x, (0, 1) for z, and
 * perp(P - pivot_j) = (-(P - pivot_j)_z, (P - pivot_j)_x) for every rotational coordinate j on
 * the path root..k (the pivot of phi is p_0, that of theta_j is p_j); the angular Jacobian of
 * body k is 1 in those columns.
 *
 * Equations of motion (Newton-Euler of each body projected on the coordinates, i.e. Kane's /
 * Lagrange's equations in Jacobian form):
 * \f[ M(q)\ddot q + b(q, \dot q) = Q,\qquad
 *     M = \sum_i m_i J_{c_i}^T J_{c_i} + I_i J_{\omega_i}^T J_{\omega_i} + \mathrm{diag}(0,0,0,a),\qquad
 *     b = \sum_i m_i J_{c_i}^T (\dot J_{c_i}\dot q - g) \f]
 * where a is the hinges' armature (reflected rotor inertia, MuJoCo's `armature`) and
 * g = (0, -gravity).  In the plane the angular velocity-product term (omega x I omega) vanishes
 * and the angular Jacobian is constant, so only the point terms remain.  The velocity-product
 * acceleration of a point P on body k follows the tree outwards:
 *   a(p_0) = 0,  a(p_i) = a(p_parent) - omega_parent^2 (p_i - p_parent),
 *   a(P) = a(p_k) - omega_k^2 (P - p_k).
 * Kinetic energy T = qd^T M qd / 2, potential V = sum_i m_i gravity c_{i,z}.
 */
#ifndef METAPREF_ENVS_DETAIL_PLANAR_RIGID_BODY_HPP
#define METAPREF_ENVS_DETAIL_PLANAR_RIGID_BODY_HPP

#include <array>
#include <cmath>

#include <Eigen/Core>

namespace metapref::detail {

//! One rigid body of a planar tree.
struct PlanarBody {
  int parent = -1;                                    //!< parent body (-1 for the root)
  Eigen::Vector2d jointOffset = Eigen::Vector2d::Zero();  //!< hinge point in the parent's frame
  Eigen::Vector2d com = Eigen::Vector2d::Zero();      //!< centre of mass in the own frame (from the hinge)
  double mass = 1.0;                                  //!< kg
  double inertia = 0.0;                               //!< about the centre of mass (kg m^2)
};

/**
 * A planar tree of B bodies (body 0 the floating root, bodies listed parents first).
 * @tparam B number of bodies; N = B + 2 generalised coordinates.
 */
template <int B>
class PlanarTree {
 public:
  static constexpr int kBodies = B;
  static constexpr int kDof = B + 2;
  using Vec = Eigen::Matrix<double, kDof, 1>;
  using Mat = Eigen::Matrix<double, kDof, kDof>;
  using PointJacobian = Eigen::Matrix<double, 2, kDof>;

  //! Positions and velocity-product accelerations of every body at (q, qd).
  struct Frames {
    std::array<double, B> angle{};               //!< alpha_i
    std::array<double, B> omega{};               //!< angular velocity of body i
    std::array<Eigen::Vector2d, B> hinge{};      //!< p_i
    std::array<Eigen::Vector2d, B> com{};        //!< c_i
    std::array<Eigen::Vector2d, B> hingeBias{};  //!< velocity-product acceleration of p_i
  };

  PlanarTree() = default;
  PlanarTree(const std::array<PlanarBody, B>& bodies, double armature)
      : bodies_(bodies), armature_(armature) {}

  const PlanarBody& body(int i) const { return bodies_[static_cast<std::size_t>(i)]; }
  //! Coordinate index of body i's rotation (2 for the root's pitch, i + 2 for hinge i).
  static constexpr int dofOf(int i) { return i + 2; }
  double totalMass() const {
    double m = 0;
    for (const PlanarBody& b : bodies_) m += b.mass;
    return m;
  }

  static Eigen::Vector2d rotate(double a, const Eigen::Vector2d& v) {
    const double c = std::cos(a), s = std::sin(a);
    return {c * v.x() - s * v.y(), s * v.x() + c * v.y()};
  }
  static Eigen::Vector2d perp(const Eigen::Vector2d& r) { return {-r.y(), r.x()}; }

  //! Frames at (q, qd) (forward pass from the root).
  void frames(const Vec& q, const Vec& qd, Frames& f) const {
    for (int i = 0; i < B; ++i) {
      const auto u = static_cast<std::size_t>(i);
      const PlanarBody& b = bodies_[u];
      if (b.parent < 0) {
        f.angle[u] = q(2);
        f.omega[u] = qd(2);
        f.hinge[u] = Eigen::Vector2d(q(0), q(1));
        f.hingeBias[u].setZero();
      } else {
        const auto p = static_cast<std::size_t>(b.parent);
        f.angle[u] = f.angle[p] + q(dofOf(i));
        f.omega[u] = f.omega[p] + qd(dofOf(i));
        const Eigen::Vector2d r = rotate(f.angle[p], b.jointOffset);
        f.hinge[u] = f.hinge[p] + r;
        f.hingeBias[u] = f.hingeBias[p] - f.omega[p] * f.omega[p] * r;
      }
      f.com[u] = f.hinge[u] + rotate(f.angle[u], b.com);
    }
  }

  //! Position of the point `local` (own frame, from the hinge) of body k.
  static Eigen::Vector2d pointOn(const Frames& f, int k, const Eigen::Vector2d& local) {
    const auto u = static_cast<std::size_t>(k);
    return f.hinge[u] + rotate(f.angle[u], local);
  }

  //! Jacobian of the world point P fixed on body k.
  void pointJacobian(const Frames& f, int k, const Eigen::Vector2d& P, PointJacobian& J) const {
    J.setZero();
    J(0, 0) = 1.0;
    J(1, 1) = 1.0;
    for (int j = k; j >= 0; j = bodies_[static_cast<std::size_t>(j)].parent)
      J.col(dofOf(j)) = perp(P - f.hinge[static_cast<std::size_t>(j)]);
  }

  //! Velocity-product acceleration of the world point P fixed on body k.
  static Eigen::Vector2d pointBias(const Frames& f, int k, const Eigen::Vector2d& P) {
    const auto u = static_cast<std::size_t>(k);
    return f.hingeBias[u] - f.omega[u] * f.omega[u] * (P - f.hinge[u]);
  }

  /**
   * Mass matrix M(q) and bias forces b(q, qd) (velocity products and gravity) of the file
   * comment, from frames computed at (q, qd).
   */
  void dynamics(const Frames& f, double gravity, Mat& M, Vec& bias) const {
    M.setZero();
    bias.setZero();
    PointJacobian J;
    for (int i = 0; i < B; ++i) {
      const auto u = static_cast<std::size_t>(i);
      const PlanarBody& b = bodies_[u];
      pointJacobian(f, i, f.com[u], J);
      M.noalias() += b.mass * J.transpose() * J;
      // Angular part: 1 in the rotational columns of the path (I_i Jw^T Jw).
      for (int j = i; j >= 0; j = bodies_[static_cast<std::size_t>(j)].parent)
        for (int l = i; l >= 0; l = bodies_[static_cast<std::size_t>(l)].parent)
          M(dofOf(j), dofOf(l)) += b.inertia;
      const Eigen::Vector2d a = pointBias(f, i, f.com[u]) + Eigen::Vector2d(0.0, gravity);
      bias.noalias() += b.mass * J.transpose() * a;
    }
    for (int i = 1; i < B; ++i) M(dofOf(i), dofOf(i)) += armature_;
  }

  //! Kinetic energy qd^T M qd / 2 from frames at (q, qd).
  double kineticEnergy(const Frames& f, const Vec& qd) const {
    Mat M;
    Vec b;
    dynamics(f, 0.0, M, b);
    return 0.5 * qd.dot(M * qd);
  }
  //! Gravitational potential energy sum_i m_i gravity c_{i,z}.
  double potentialEnergy(const Frames& f, double gravity) const {
    double v = 0;
    for (int i = 0; i < B; ++i) v += bodies_[static_cast<std::size_t>(i)].mass * gravity * f.com[static_cast<std::size_t>(i)].y();
    return v;
  }
  //! Linear momentum sum_i m_i dc_i/dt.
  Eigen::Vector2d linearMomentum(const Frames& f, const Vec& qd) const {
    Eigen::Vector2d p = Eigen::Vector2d::Zero();
    PointJacobian J;
    for (int i = 0; i < B; ++i) {
      pointJacobian(f, i, f.com[static_cast<std::size_t>(i)], J);
      p.noalias() += bodies_[static_cast<std::size_t>(i)].mass * J * qd;
    }
    return p;
  }

  double armature() const { return armature_; }

 private:
  std::array<PlanarBody, B> bodies_{};
  double armature_ = 0.0;
};

}  // namespace metapref::detail

#endif
