/**
 * @file teacher/render.hpp
 * @brief What a person sees of a segment: scenes rebuilt from observations, and text plots.
 *        MIT License.
 *
 * Replay buffers keep observations, not scenes, so `sceneFunction(env)` rebuilds each step's
 * scene from its observation, by one of two routes:
 *  - an environment with the optional member (concept SceneFromObservation)
 *    `std::optional<Scene> sceneFromObservation(const Eigen::VectorXd& observation) const` is
 *    asked directly.  The cheetah draws its exact pose (side view, base x = 0, the ground line)
 *    and, since x is not observed, gives the scene's frame the observed forward velocity; the
 *    Panda tasks draw the table from above (the workspace box as walls, the end effector at the
 *    observed position, its radius growing with its height, and for the push task the block's
 *    5 cm square as four links; no arm, whose joints are not observed).  AnyEnvironment
 *    forwards the member (hasSceneFromObservation() says whether the wrapped environment has
 *    it);
 *  - otherwise, when the environment's state is (observation, step counter) - the point masses
 *    (x, y, vx, vy) and the reacher (q1, q2, qd1, qd2) - the observation pins the state down and
 *    the scene is env.setState([obs, 0]).scene().
 * Any other environment gets no scene, and the teachers show a message instead of a drawing.
 * The rebuilt scenes never hold the goal.  The task's target is drawn apart from them, when a
 * teacher is given one (`taskTarget(env)`, the goal of env.scene()): the paper's interface
 * showed the person the goal (in red); the agent never sees it.  A teacher given none (a flag
 * may hide it) shows the behaviour alone.
 *
 * `segmentScenes()` places the steps of one segment in one frame: scenes whose frame moves
 * (Scene::frameVelocity, the cheetah's unobserved x) are shifted by the velocity integrated
 * with the trapezoid rule from the segment's first step, and every step then gets the union of
 * their arenas.  So the drawn forward progress is an estimate (the velocity is sampled once per
 * control step: in tests/test_teacher.cpp it stays within 3% of the true x over 20 steps at
 * about 1.4 m/s), while every pose is exact, and a faster cheetah visibly covers more ground.
 *
 * `textPlot()` draws the scenes of one segment in a character grid (top-down for the point
 * masses and the Panda, the pose sequence for the reacher and the cheetah; a lone body that
 * moves less than 15% of the arena is shown magnified around its path, marked "zoom xN" in the
 * top-left corner):
 *   `#` walls, `.` the path of the first body, `S` / `E` its first and last position,
 *   `a`..`d` the links at four times through the segment (`d` the last), `o` bodies at the end,
 *   `G` the centre and `+` the disc of the target when one is given (outside a zoomed view `G`
 *   sits on the edge, in the target's direction, so the person sees where the path heads).
 * Walls and links are clipped to the view (the cheetah's ground line is long).
 */
#ifndef METAPREF_TEACHER_RENDER_HPP
#define METAPREF_TEACHER_RENDER_HPP

#include <algorithm>
#include <cmath>
#include <concepts>
#include <functional>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/envs/concepts.hpp"
#include "metapref/preference/segment.hpp"

namespace metapref {

//! Scene of one step from its observation, or std::nullopt when it cannot be rebuilt.
using SceneFunction = std::function<std::optional<Scene>(const Eigen::VectorXd& observation)>;

/**
 * An environment that can describe a step from its observation alone (see the file comment):
 * std::nullopt for an observation it cannot draw, never the goal.
 */
template <class E>
concept SceneFromObservation = requires(const E& env, const Eigen::VectorXd& observation) {
  { env.sceneFromObservation(observation) } -> std::same_as<std::optional<Scene>>;
};

/**
 * A SceneFunction for `env` (copied): env.sceneFromObservation(obs) when the environment offers
 * it, else a rebuild through setState when the environment's state is the observation plus a
 * step counter, else std::nullopt (also for an observation that is not a valid state).  Goals
 * are stripped.
 */
template <Environment Env>
SceneFunction sceneFunction(const Env& env) {
  if constexpr (SceneFromObservation<Env>) {
    bool offered = true;
    if constexpr (requires { { env.hasSceneFromObservation() } -> std::convertible_to<bool>; })
      offered = env.hasSceneFromObservation();
    if (offered) {
      return [copy = env](const Eigen::VectorXd& obs) -> std::optional<Scene> {
        std::optional<Scene> s;
        try {
          s = copy.sceneFromObservation(obs);
        } catch (const Error&) {
          return std::nullopt;
        }
        if (s) s->goal.reset();
        return s;
      };
    }
  }
  const bool rebuildable = env.state().size() == env.observationDim() + 1;
  return [copy = env, rebuildable](const Eigen::VectorXd& obs) mutable -> std::optional<Scene> {
    if (!rebuildable || obs.size() != copy.observationDim()) return std::nullopt;
    Eigen::VectorXd s(obs.size() + 1);
    s << obs, 0.0;
    try {
      copy.setState(s);
    } catch (const Error&) {
      return std::nullopt;
    }
    return copy.scene().withoutGoal();
  };
}

/**
 * The task's target as a person is shown it: the goal disc of env.scene() at the current task,
 * std::nullopt for a task without one (the cheetah's target speed).
 */
template <Environment Env>
std::optional<SceneCircle> taskTarget(const Env& env) {
  return env.scene().goal;
}

//! A SceneFunction that never draws anything (the teachers show a message).
inline SceneFunction noScenes() {
  return [](const Eigen::VectorXd&) -> std::optional<Scene> { return std::nullopt; };
}

namespace detail {

//! Translates everything drawn in `s` (arena, bodies, links, walls, goal) by `d`.
inline void translateScene(Scene& s, const Eigen::Vector2d& d) {
  s.lower += d;
  s.upper += d;
  for (SceneCircle& b : s.bodies) b.center += d;
  for (SceneSegment& l : s.links) {
    l.from += d;
    l.to += d;
  }
  for (SceneSegment& w : s.walls) {
    w.from += d;
    w.to += d;
  }
  if (s.goal) s.goal->center += d;
}

/**
 * Clips the segment a-b to the box [lo, hi] (Liang-Barsky); false when nothing of it is inside.
 * A segment inside the box is returned unchanged.
 */
inline bool clipSegment(Eigen::Vector2d& a, Eigen::Vector2d& b, const Eigen::Vector2d& lo, const Eigen::Vector2d& hi) {
  if ((a.array() >= lo.array()).all() && (a.array() <= hi.array()).all() && (b.array() >= lo.array()).all() &&
      (b.array() <= hi.array()).all())
    return true;
  double t0 = 0.0, t1 = 1.0;
  const Eigen::Vector2d d = b - a;
  for (int i = 0; i < 2; ++i) {
    // lo_i <= a_i + t d_i <= hi_i
    const double p[2] = {-d(i), d(i)}, q[2] = {a(i) - lo(i), hi(i) - a(i)};
    for (int k = 0; k < 2; ++k) {
      if (p[k] == 0.0) {
        if (q[k] < 0.0) return false;
        continue;
      }
      const double r = q[k] / p[k];
      if (p[k] < 0.0)
        t0 = std::max(t0, r);
      else
        t1 = std::min(t1, r);
    }
  }
  if (!(t0 <= t1)) return false;
  const Eigen::Vector2d a0 = a;
  a = a0 + t0 * d;
  b = a0 + t1 * d;
  return true;
}

}  // namespace detail

/**
 * The scenes of every step of `segment`, goals removed, placed in one frame (see the file
 * comment: moving frames are integrated, the arenas united); empty when any step has no scene
 * (or `scenes` is empty).
 */
inline std::vector<Scene> segmentScenes(const Segment& segment, const SceneFunction& scenes) {
  std::vector<Scene> out;
  if (!scenes) return out;
  out.reserve(static_cast<std::size_t>(segment.length()));
  bool moving = false;
  for (Eigen::Index t = 0; t < segment.length(); ++t) {
    std::optional<Scene> s = scenes(segment.observations.row(t).transpose());
    if (!s) return {};
    s->goal.reset();
    moving = moving || !s->frameVelocity.isZero(0.0);
    out.push_back(std::move(*s));
  }
  if (!moving) return out;
  // Delta_t = Delta_{t-1} + h/2 (v_{t-1} + v_t), Delta_0 = 0.
  Eigen::Vector2d offset = Eigen::Vector2d::Zero(), previous = out.front().frameVelocity;
  Eigen::Vector2d lo = out.front().lower, hi = out.front().upper;
  for (std::size_t t = 0; t < out.size(); ++t) {
    Scene& s = out[t];
    const Eigen::Vector2d v = s.frameVelocity;
    if (t > 0) offset += 0.5 * s.frameTimeStep * (previous + v);
    if (!offset.allFinite()) return {};
    previous = v;
    detail::translateScene(s, offset);
    s.frameVelocity.setZero();  // now drawn in the segment's world frame
    lo = lo.cwiseMin(s.lower);
    hi = hi.cwiseMax(s.upper);
  }
  for (Scene& s : out) {
    s.lower = lo;
    s.upper = hi;
  }
  return out;
}

/**
 * A width x height character drawing of a segment's scenes (see the file comment for the
 * symbols), with the task's `target` when given.  An empty `scenes` gives a box with
 * "(no drawing)".
 */
inline std::vector<std::string> textPlot(const std::vector<Scene>& scenes, int width = 30, int height = 15,
                                         const std::optional<SceneCircle>& target = std::nullopt) {
  constexpr std::string_view where = "metapref::textPlot()";
  detail::checkRange(where, "width", width, 12, 400);
  detail::checkRange(where, "height", height, 3, 200);
  std::vector<std::string> grid(static_cast<std::size_t>(height), std::string(static_cast<std::size_t>(width), ' '));
  if (scenes.empty()) {
    const std::string msg = "(no drawing)";
    grid[static_cast<std::size_t>(height / 2)].replace(0, std::min<std::size_t>(msg.size(), grid[0].size()), msg, 0,
                                                       std::min<std::size_t>(msg.size(), grid[0].size()));
    return grid;
  }
  Eigen::Vector2d lo = scenes.front().lower, hi = scenes.front().upper;
  // Zoom in on the path of a lone body that moves less than 15% of the arena.
  double zoom = 1.0;
  bool anyLinks = false, allBodies = true;
  Eigen::Vector2d pmin = Eigen::Vector2d::Constant(1e300), pmax = Eigen::Vector2d::Constant(-1e300);
  for (const Scene& s : scenes) {
    anyLinks = anyLinks || !s.links.empty();
    if (s.bodies.empty()) {
      allBodies = false;
      continue;
    }
    pmin = pmin.cwiseMin(s.bodies.front().center);
    pmax = pmax.cwiseMax(s.bodies.front().center);
  }
  const double arena = (hi - lo).maxCoeff();
  if (!anyLinks && allBodies && arena > 0) {
    const double extent = std::max((pmax - pmin).maxCoeff(), 1e-4 * arena);
    if (extent < 0.15 * arena) {
      const double side = extent / 0.7;
      const Eigen::Vector2d c = 0.5 * (pmin + pmax);
      lo = c - Eigen::Vector2d::Constant(side / 2);
      hi = c + Eigen::Vector2d::Constant(side / 2);
      zoom = arena / side;
    }
  }
  const Eigen::Vector2d span = (hi - lo).cwiseMax(1e-12);
  auto put = [&](const Eigen::Vector2d& p, char c) {
    const double fx = (p.x() - lo.x()) / span.x(), fy = (p.y() - lo.y()) / span.y();
    if (!std::isfinite(fx) || !std::isfinite(fy) || fx < 0 || fx > 1 || fy < 0 || fy > 1) return;
    const int col = std::clamp(static_cast<int>(std::floor(fx * width)), 0, width - 1);
    const int row = std::clamp(height - 1 - static_cast<int>(std::floor(fy * height)), 0, height - 1);
    grid[static_cast<std::size_t>(row)][static_cast<std::size_t>(col)] = c;
  };
  auto line = [&](Eigen::Vector2d a, Eigen::Vector2d b, char c) {
    if (!detail::clipSegment(a, b, lo, hi)) return;
    const int n = 2 * std::max(width, height);
    for (int i = 0; i <= n; ++i) put(a + (b - a) * (static_cast<double>(i) / n), c);
  };
  for (const SceneSegment& w : scenes.front().walls) line(w.from, w.to, '#');
  if (target && target->center.allFinite()) {
    for (int row = 0; row < height; ++row)
      for (int col = 0; col < width; ++col) {
        const Eigen::Vector2d p(lo.x() + (col + 0.5) / width * span.x(), lo.y() + (height - 1 - row + 0.5) / height * span.y());
        if ((p - target->center).norm() <= target->radius)
          grid[static_cast<std::size_t>(row)][static_cast<std::size_t>(col)] = '+';
      }
    // Outside a zoomed view: `G` on the edge where the ray from the view's centre c to the
    // target leaves it, p = c + s (g - c) with s = min over axes of half-span / |g - c|.
    const Eigen::Vector2d c = 0.5 * (lo + hi), d = target->center - c;
    double reach = 1.0;
    for (int k = 0; k < 2; ++k)
      if (std::abs(d(k)) > 0.5 * span(k)) reach = std::min(reach, (1 - 1e-9) * 0.5 * span(k) / std::abs(d(k)));
    put(c + reach * d, 'G');
  }
  for (const Scene& s : scenes)
    if (!s.bodies.empty()) put(s.bodies.front().center, '.');
  const std::size_t n = scenes.size();
  const int poses = static_cast<int>(std::min<std::size_t>(4, n));
  for (int k = 0; k < poses; ++k) {
    const std::size_t t = poses == 1 ? n - 1 : (n - 1) * static_cast<std::size_t>(k) / static_cast<std::size_t>(poses - 1);
    const char c = static_cast<char>('a' + (4 - poses) + k);
    for (const SceneSegment& l : scenes[t].links) line(l.from, l.to, c);
  }
  for (const SceneCircle& b : scenes.back().bodies) put(b.center, 'o');
  if (!scenes.front().bodies.empty()) put(scenes.front().bodies.front().center, 'S');
  if (!scenes.back().bodies.empty()) put(scenes.back().bodies.front().center, 'E');
  if (zoom > 1.0) {
    const std::string note = "zoom x" + std::to_string(static_cast<long long>(std::lround(zoom)));
    grid.front().replace(0, std::min(note.size(), grid.front().size()), note, 0, std::min(note.size(), grid.front().size()));
  }
  return grid;
}

//! Two plots side by side with titles and a frame, as one printable block.
inline std::string sideBySide(const std::vector<std::string>& left, const std::vector<std::string>& right,
                              std::string_view leftTitle = "1: left", std::string_view rightTitle = "2: right") {
  const std::size_t w = left.empty() ? 0 : left.front().size();
  const std::size_t rw = right.empty() ? 0 : right.front().size();
  auto title = [](std::string_view t, std::size_t width) {
    std::string s(t.substr(0, width));
    s.resize(width, ' ');
    return s;
  };
  std::ostringstream os;
  os << ' ' << title(leftTitle, w) << "    " << title(rightTitle, rw) << "\n";
  os << '+' << std::string(w, '-') << "+  +" << std::string(rw, '-') << "+\n";
  const std::size_t rows = std::max(left.size(), right.size());
  for (std::size_t r = 0; r < rows; ++r) {
    os << '|' << (r < left.size() ? left[r] : std::string(w, ' ')) << "|  |"
       << (r < right.size() ? right[r] : std::string(rw, ' ')) << "|\n";
  }
  os << '+' << std::string(w, '-') << "+  +" << std::string(rw, '-') << "+\n";
  return os.str();
}

}  // namespace metapref

#endif
