/**
 * @file nn/optimizer.hpp
 * @brief First-order optimisers over flat parameter vectors: SGD and Adam.  MIT License.
 */
#ifndef METAPREF_NN_OPTIMIZER_HPP
#define METAPREF_NN_OPTIMIZER_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <type_traits>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/core/file.hpp"
#include "metapref/core/parallel.hpp"
#include "metapref/nn/detail/avx512_adam.hpp"

namespace metapref::nn {

/**
 * Plain gradient descent.
 * \f[ \theta \leftarrow \theta - \eta\, g \f]
 */
template <class S>
class Sgd {
 public:
  using Vector = Eigen::Matrix<S, Eigen::Dynamic, 1>;
  struct Options {
    double learningRate = 1e-3;  //!< eta > 0
    void validate() const {
      if (!(learningRate > 0.0 && std::isfinite(learningRate)))
        detail::fail("metapref::nn::Sgd::Options::validate()", "learningRate", "a finite value > 0", learningRate);
    }
  };
  explicit Sgd(Options o = {}) : options_(o) { options_.validate(); }
  const Options& options() const { return options_; }
  //! theta <- theta - eta g.
  void step(Eigen::Ref<Vector> theta, const Eigen::Ref<const Vector>& g) {
    detail::checkSize("metapref::nn::Sgd::step()", "size of gradient", theta.size(), g.size());
    theta.noalias() -= static_cast<S>(options_.learningRate) * g;
  }

 private:
  Options options_;
};

/**
 * Adam with bias correction (Kingma & Ba, 2015), in PyTorch's arithmetic:
 * \f[ m \leftarrow \beta_1 m + (1-\beta_1) g,\quad v \leftarrow \beta_2 v + (1-\beta_2) g^2,\quad
 *     \theta \leftarrow \theta - \frac{\eta}{1-\beta_1^t}\,
 *     \frac{m}{\sqrt{v}/\sqrt{1-\beta_2^t} + \epsilon} \f]
 * The moments are sized at the first step; save() / load() carry them and the step count t, so a
 * restored optimiser continues bit-identically.
 * @code
 * @inproceedings{kingma2015adam, title={Adam: A Method for Stochastic Optimization},
 *   author={Kingma, Diederik P and Ba, Jimmy}, booktitle={ICLR}, year={2015}}
 * @endcode
 */
template <class S>
class Adam {
 public:
  using Vector = Eigen::Matrix<S, Eigen::Dynamic, 1>;
  struct Options {
    double learningRate = 3e-4;
    double beta1 = 0.9;
    double beta2 = 0.999;
    double epsilon = 1e-8;
    void validate() const {
      constexpr std::string_view where = "metapref::nn::Adam::Options::validate()";
      if (!(learningRate > 0.0 && std::isfinite(learningRate)))
        detail::fail(where, "learningRate", "a finite value > 0", learningRate);
      if (!(beta1 >= 0.0 && beta1 < 1.0)) detail::fail(where, "beta1", "a value in [0, 1)", beta1);
      if (!(beta2 >= 0.0 && beta2 < 1.0)) detail::fail(where, "beta2", "a value in [0, 1)", beta2);
      if (!(epsilon > 0.0 && std::isfinite(epsilon))) detail::fail(where, "epsilon", "a finite value > 0", epsilon);
    }
  };

  explicit Adam(Options o = {}) : options_(o) { options_.validate(); }
  const Options& options() const { return options_; }
  //! Changes the learning rate (the moments are kept).
  void setLearningRate(double lr) {
    Options o = options_;
    o.learningRate = lr;
    o.validate();
    options_ = o;
  }
  //! Steps taken so far.
  std::int64_t steps() const { return t_; }
  //! First and second moment estimates (empty before the first step).
  const Vector& firstMoment() const { return m_; }
  const Vector& secondMoment() const { return v_; }
  //! Forgets the moments and the step count.
  void reset() {
    m_.resize(0);
    v_.resize(0);
    t_ = 0;
  }

  //! One Adam step on theta with gradient g.
  void step(Eigen::Ref<Vector> theta, const Eigen::Ref<const Vector>& g) { step(theta, g, 1); }

  /**
   * One Adam step with the element-wise update spread over up to `threads` threads in fixed
   * contiguous blocks (each element's update does not depend on the split: the result is
   * bit-identical for any thread count).  Worth it from about 10^5 parameters.
   */
  void step(Eigen::Ref<Vector> theta, const Eigen::Ref<const Vector>& g, int threads) {
    constexpr std::string_view where = "metapref::nn::Adam::step()";
    detail::checkSize(where, "size of gradient", theta.size(), g.size());
    if (m_.size() == 0) {
      m_.setZero(theta.size());
      v_.setZero(theta.size());
    }
    detail::checkSize(where, "size of parameters (the optimiser's state was sized earlier)", m_.size(), theta.size());
    ++t_;
    const double bc1 = 1.0 - std::pow(options_.beta1, static_cast<double>(t_));
    const double bc2 = 1.0 - std::pow(options_.beta2, static_cast<double>(t_));
    const S b1 = static_cast<S>(options_.beta1), b2 = static_cast<S>(options_.beta2);
    const S stepSize = static_cast<S>(options_.learningRate / bc1);
    const S invSqrtBc2 = static_cast<S>(1.0 / std::sqrt(bc2));
    const S eps = static_cast<S>(options_.epsilon);
    const Eigen::Index n = theta.size();
    S* th = theta.data();
    const S* gr = g.data();
    S* m = m_.data();
    S* v = v_.data();
    auto block = [&](Eigen::Index begin, Eigen::Index end) {
#ifdef METAPREF_HAVE_AVX512_KERNELS
      if constexpr (std::is_same_v<S, float>) {
        if (detail::avx512::enabled()) {
          detail::avx512::adamUpdate(end - begin, th + begin, gr + begin, m + begin, v + begin, b1, b2, stepSize,
                                     invSqrtBc2, eps);
          return;
        }
      }
#endif
      for (Eigen::Index i = begin; i < end; ++i) {
        m[i] = b1 * m[i] + (S(1) - b1) * gr[i];
        v[i] = b2 * v[i] + (S(1) - b2) * gr[i] * gr[i];
        th[i] -= stepSize * m[i] / (std::sqrt(v[i]) * invSqrtBc2 + eps);
      }
    };
    constexpr Eigen::Index kMinBlock = 1 << 15;
    const int blocks = static_cast<int>(std::clamp<Eigen::Index>(n / kMinBlock, 1, std::max(1, threads)));
    if (blocks == 1) {
      block(0, n);
      return;
    }
    // Block edges on multiples of 64 elements keep every block's vector/scalar split where the
    // one-block loop has it (so even a compiler's FMA contraction gives the same bits).
    auto edge = [&](int b) { return b == blocks ? n : (n * b / blocks) / 64 * 64; };
    parallelFor(blocks, blocks, [&](int b) { block(edge(b), edge(b + 1)); });
  }

  //! Appends the state (options, t, moments) to a binary writer.
  void save(BinaryWriter& w) const {
    w.put<double>(options_.learningRate);
    w.put<double>(options_.beta1);
    w.put<double>(options_.beta2);
    w.put<double>(options_.epsilon);
    w.put<std::int64_t>(t_);
    w.put<std::int64_t>(m_.size());
    w.putArray(m_.data(), static_cast<std::size_t>(m_.size()));
    w.putArray(v_.data(), static_cast<std::size_t>(v_.size()));
  }
  /**
   * Reads a state written by save().  `expectedSize` (if >= 0) must match the stored moments'
   * size (0 is also accepted: an optimiser that never stepped).  The optimiser is changed only
   * if the whole state reads cleanly.
   */
  void load(BinaryReader& r, Eigen::Index expectedSize = -1) {
    Options o;
    o.learningRate = r.get<double>();
    o.beta1 = r.get<double>();
    o.beta2 = r.get<double>();
    o.epsilon = r.get<double>();
    try {
      o.validate();
    } catch (const InvalidArgument& e) {
      detail::fail<FormatError>(r.where(), std::string("Adam options: ") + e.what());
    }
    const auto t = r.get<std::int64_t>();
    const auto n = r.get<std::int64_t>();
    if (t < 0 || n < 0 || (expectedSize >= 0 && n != 0 && n != expectedSize))
      detail::fail<FormatError>(r.where(), "Adam state size", expectedSize, n);
    if (static_cast<std::size_t>(n) > r.remaining() / (2 * sizeof(S)))
      detail::fail<FormatError>(r.where(), "Adam state truncated", 2 * n * static_cast<std::int64_t>(sizeof(S)), r.remaining());
    Vector m(n), v(n);
    r.getArray(m.data(), static_cast<std::size_t>(n));
    r.getArray(v.data(), static_cast<std::size_t>(n));
    options_ = o;
    t_ = t;
    m_ = std::move(m);
    v_ = std::move(v);
  }

 private:
  Options options_;
  Vector m_, v_;
  std::int64_t t_ = 0;
};

}  // namespace metapref::nn

#endif
