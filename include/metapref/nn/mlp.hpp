/**
 * @file nn/mlp.hpp
 * @brief A functional multilayer perceptron: forward, backward and the exact Hessian-vector
 *        product (Pearlmutter's R-operator) on batches of rows.  MIT License.
 *
 * The network owns no parameters.  It describes the layout of one flat parameter vector
 * theta = [W_0, b_0, W_1, b_1, ...] (W_l is in_l x out_l, column-major; b_l has out_l entries)
 * and evaluates any such vector on a batch X of N rows (N x in_0, column-major):
 *
 *   A_{-1} = X,   Z_l = A_{l-1} W_l + 1 b_l^T,   A_l = f_l(Z_l),   Y = A_{L-1}
 *
 * with f_l the hidden activation for l < L-1 and the output activation for the last layer.
 *
 * Backward, for a scalar loss with dL/dY = G given:
 *   dA_{L-1} = G,  dZ_l = f_l'(Z_l) . dA_l,  gW_l = A_{l-1}^T dZ_l,  gb_l = dZ_l^T 1,
 *   dA_{l-1} = dZ_l W_l^T.
 *
 * Hessian-vector product (forward-over-reverse): for a direction v = [V_l, vb_l] apply the
 * directional derivative R{.} = d/dr (.)(theta + r v) at r = 0 to both passes:
 *   R{A_{-1}} = 0,  R{Z_l} = R{A_{l-1}} W_l + A_{l-1} V_l + 1 vb_l^T,  R{A_l} = f' . R{Z_l}
 *   R{dA_{L-1}} = (d^2 L / dY^2) R{Y}            (supplied by the loss)
 *   R{dZ_l} = f'' . R{Z_l} . dA_l + f' . R{dA_l}
 *   (Hv)_{W_l} = R{A_{l-1}}^T dZ_l + A_{l-1}^T R{dZ_l},   (Hv)_{b_l} = R{dZ_l}^T 1
 *   R{dA_{l-1}} = R{dZ_l} W_l^T + dZ_l V_l^T
 * This is exact: no finite differences.
 *
 * @code
 * @article{pearlmutter1994fast,
 *   title={Fast exact multiplication by the Hessian}, author={Pearlmutter, Barak A},
 *   journal={Neural Computation}, volume={6}, number={1}, pages={147--160}, year={1994}}
 * @endcode
 */
#ifndef METAPREF_NN_MLP_HPP
#define METAPREF_NN_MLP_HPP

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "metapref/core/check.hpp"
#include "metapref/nn/activation.hpp"
#include "metapref/nn/detail/buffer.hpp"
#include "metapref/nn/detail/gemm.hpp"

namespace metapref::nn {

//! One named parameter tensor inside a flat parameter vector.
struct TensorInfo {
  Eigen::Index offset = 0;  //!< first index in the flat vector
  Eigen::Index rows = 0;    //!< rows (in_l for a weight, out_l for a bias)
  Eigen::Index cols = 0;    //!< columns (out_l for a weight, 1 for a bias)
  std::string name;         //!< "layer<l>.weight" or "layer<l>.bias"
  Eigen::Index size() const { return rows * cols; }
};

/**
 * Everything one evaluation of an Mlp keeps: layer outputs, backward and R-pass buffers.
 * Sized on first use for a row count; later calls with at most as many rows allocate nothing.
 */
template <class S>
class MlpWorkspace {
 public:
  using ConstMap = typename detail::Buffer<S>::ConstMap;
  //! The network output Y (N x out) of the last forward().
  ConstMap output() const { return a_.back().view(); }
  //! The gradient with respect to the inputs of the last backward() that asked for it.
  ConstMap inputGradient() const { return dx_.view(); }
  //! R{Y} of the last R-forward pass (Hessian-vector product).
  ConstMap rOutput() const { return ra_.back().view(); }
  //! Rows of the last evaluation.
  Eigen::Index rows() const { return rows_; }

 private:
  template <class, class, class>
  friend class Mlp;
  Eigen::Index rows_ = 0;
  bool backwardReady_ = false;
  std::vector<detail::Buffer<S>> a_;    // A_l
  std::vector<detail::Buffer<S>> dz_;   // dZ_l
  std::vector<detail::Buffer<S>> da_;   // dA_l (kept only where f'' != 0)
  std::vector<detail::Buffer<S>> ra_;   // R{A_l}
  std::vector<detail::Buffer<S>> rz_;   // R{Z_l} (kept only where f'' != 0)
  detail::Buffer<S> rdA_[2];            // R{dA}/R{dZ} ping-pong
  detail::Buffer<S> dx_;                // dL/dX
};

/**
 * A multilayer perceptron in_0 -> ... -> out with run-time layer sizes.
 * @tparam Scalar float for speed, double for checks.
 * @tparam HiddenAct activation of every hidden layer (ReLU, LeakyReLU, Tanh, Identity).
 * @tparam OutputAct activation of the output layer.
 */
template <class Scalar_, class HiddenAct = LeakyReLU, class OutputAct = Tanh>
class Mlp {
 public:
  using Scalar = Scalar_;
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
  using Workspace = MlpWorkspace<Scalar>;
  using HiddenActivation = HiddenAct;
  using OutputActivation = OutputAct;
  using ConstMatrixRef = Eigen::Ref<const Matrix>;
  using ConstVectorRef = Eigen::Ref<const Vector>;
  using VectorRef = Eigen::Ref<Vector>;
  using MatrixRef = Eigen::Ref<Matrix>;

  /**
   * @param sizes layer sizes {in, hidden..., out}, at least two, all positive
   *              (the paper's reward net: {in, 256, 256, 256, 1}).
   * @param hidden the hidden activation; @param output the output activation.
   */
  explicit Mlp(std::vector<Eigen::Index> sizes, HiddenAct hidden = {}, OutputAct output = {})
      : sizes_(std::move(sizes)), hidden_(hidden), output_(output) {
    constexpr std::string_view where = "metapref::nn::Mlp::Mlp()";
    if (sizes_.size() < 2) detail::fail<DimensionError>(where, "number of layer sizes", ">= 2", sizes_.size());
    for (std::size_t i = 0; i < sizes_.size(); ++i)
      if (sizes_[i] <= 0)
        detail::fail<DimensionError>(where, "layer size " + std::to_string(i), "> 0", sizes_[i]);
    detail::validateActivation(hidden_);
    detail::validateActivation(output_);
    Eigen::Index off = 0;
    for (std::size_t l = 0; l + 1 < sizes_.size(); ++l) {
      const auto in = sizes_[l], out = sizes_[l + 1];
      tensors_.push_back({off, in, out, "layer" + std::to_string(l) + ".weight"});
      off += in * out;
      tensors_.push_back({off, out, 1, "layer" + std::to_string(l) + ".bias"});
      off += out;
    }
    numParams_ = off;
  }

  //! Layer sizes {in, hidden..., out}.
  const std::vector<Eigen::Index>& sizes() const { return sizes_; }
  //! Input width in_0.
  Eigen::Index inputDim() const { return sizes_.front(); }
  //! Output width.
  Eigen::Index outputDim() const { return sizes_.back(); }
  //! Number of affine layers L.
  Eigen::Index numLayers() const { return static_cast<Eigen::Index>(sizes_.size()) - 1; }
  //! Length of the flat parameter vector.
  Eigen::Index numParams() const { return numParams_; }
  //! The 2L parameter tensors in order W_0, b_0, W_1, b_1, ...
  const std::vector<TensorInfo>& tensors() const { return tensors_; }
  //! The hidden activation policy.
  const HiddenAct& hiddenActivation() const { return hidden_; }
  //! The output activation policy.
  const OutputAct& outputActivation() const { return output_; }

  //! View of W_l inside a flat parameter vector.
  Eigen::Map<const Matrix> weight(const Scalar* theta, Eigen::Index l) const {
    const auto& t = tensors_[static_cast<std::size_t>(2 * l)];
    return Eigen::Map<const Matrix>(theta + t.offset, t.rows, t.cols);
  }
  //! View of b_l inside a flat parameter vector.
  Eigen::Map<const Vector> bias(const Scalar* theta, Eigen::Index l) const {
    const auto& t = tensors_[static_cast<std::size_t>(2 * l + 1)];
    return Eigen::Map<const Vector>(theta + t.offset, t.rows);
  }
  //! Mutable view of W_l.
  Eigen::Map<Matrix> weight(Scalar* theta, Eigen::Index l) const {
    const auto& t = tensors_[static_cast<std::size_t>(2 * l)];
    return Eigen::Map<Matrix>(theta + t.offset, t.rows, t.cols);
  }
  //! Mutable view of b_l.
  Eigen::Map<Vector> bias(Scalar* theta, Eigen::Index l) const {
    const auto& t = tensors_[static_cast<std::size_t>(2 * l + 1)];
    return Eigen::Map<Vector>(theta + t.offset, t.rows);
  }

  /**
   * Forward pass: Y = net(theta, X), readable as ws.output().
   * @param theta flat parameters (numParams()); @param X N x inputDim() rows, N > 0.
   */
  void forward(const ConstVectorRef& theta, const ConstMatrixRef& X, Workspace& ws) const {
    checkArgs("forward", theta, X);
    forwardUnchecked(theta.data(), X, ws);
  }

  /**
   * Backward pass after forward() with the same theta and X: writes dL/dtheta into grad, given
   * G = dL/dY (N x outputDim()).  With dInputs set, ws.inputGradient() holds dL/dX.
   */
  void backward(const ConstVectorRef& theta, const ConstMatrixRef& X, const ConstMatrixRef& G,
                VectorRef grad, Workspace& ws, bool dInputs = false) const {
    checkArgs("backward", theta, X);
    constexpr std::string_view where = "metapref::nn::Mlp::backward()";
    detail::checkSize(where, "rows of `dLoss/dOutput`", X.rows(), G.rows());
    detail::checkSize(where, "columns of `dLoss/dOutput`", outputDim(), G.cols());
    detail::checkSize(where, "size of `grad`", numParams_, grad.size());
    if (ws.rows_ != X.rows() || ws.a_.size() != tensors_.size() / 2)
      detail::fail(where, "workspace state", "forward() on the same rows first", "a stale workspace");
    backwardUnchecked(theta.data(), X, G, grad.data(), ws, dInputs);
  }

  /**
   * Hessian-vector product of the loss after forward() and backward() with the same theta and X:
   * hv = (d^2 L / dtheta^2) v.  `curvature(RY, RG)` must write RG = (d^2 L / dY^2) RY for an
   * N x outputDim() direction RY of the output (the loss's own second derivative).
   */
  template <class Curvature>
  void hessianVectorProduct(const ConstVectorRef& theta, const ConstMatrixRef& X,
                            const ConstVectorRef& v, VectorRef hv, Workspace& ws,
                            Curvature&& curvature) const {
    checkArgs("hessianVectorProduct", theta, X);
    constexpr std::string_view where = "metapref::nn::Mlp::hessianVectorProduct()";
    detail::checkSize(where, "size of `v`", numParams_, v.size());
    detail::checkSize(where, "size of `hv`", numParams_, hv.size());
    if (!ws.backwardReady_ || ws.rows_ != X.rows())
      detail::fail(where, "workspace state", "forward() and backward() on the same rows first",
                   "a stale workspace");
    hvpUnchecked(theta.data(), X, v.data(), hv.data(), ws, curvature);
  }

  // ---- unchecked kernels (callers that validated once: ensembles, meta-learners) ----

  //! forward() without argument checks.
  void forwardUnchecked(const Scalar* theta, const ConstMatrixRef& X, Workspace& ws) const {
    const Eigen::Index L = numLayers(), N = X.rows();
    prepare(ws, N);
    for (Eigen::Index l = 0; l < L; ++l) {
      // Z = 1 b^T + A W, then A = f(Z), strip by strip while the strip is in cache.
      Scalar* Z = ws.a_[idx(l)].data();
      const auto in = sizes_[idx(l)], out = sizes_[idx(l + 1)];
      const Scalar* prev = l == 0 ? X.data() : ws.a_[idx(l - 1)].data();
      const Eigen::Index ldPrev = l == 0 ? X.outerStride() : N;
      const bool last = l + 1 == L;
      detail::stripProduct<Scalar>(
          Z, N, out, N, bias(theta, l).data(), {{prev, ldPrev, weight(theta, l).data(), in, in, false}},
          [&](Eigen::Index i0, Eigen::Index rows) {
            for (Eigen::Index j = 0; j < out; ++j) {
              if (last)
                output_.apply(Z + i0 + j * N, rows);
              else
                hidden_.apply(Z + i0 + j * N, rows);
            }
          },
          last ? fused(output_, Fused::Kind::Activation) : fused(hidden_, Fused::Kind::Activation));
    }
    ws.backwardReady_ = false;
  }

  /**
   * backward() without argument checks.  With `accumulate` the gradient is added to grad
   * (grad += dL/dtheta) instead of written: row chunks of one batch sum into one buffer.
   */
  void backwardUnchecked(const Scalar* theta, const ConstMatrixRef& X, const ConstMatrixRef& G,
                         Scalar* grad, Workspace& ws, bool dInputs = false, bool accumulate = false) const {
    const Eigen::Index L = numLayers(), N = X.rows();
    for (Eigen::Index l = L - 1; l >= 0; --l) {
      const bool last = l + 1 == L, curvature = curvatureAt(l);
      const auto in = sizes_[idx(l)], out = sizes_[idx(l + 1)];
      Scalar* dZ = ws.dz_[idx(l)].data();
      const Scalar* A = ws.a_[idx(l)].data();
      if (curvature) ws.da_[idx(l)].reserve(N, out);
      Scalar* dA = curvature ? ws.da_[idx(l)].data() : nullptr;
      Scalar* gb = grad + tensors_[idx(2 * l + 1)].offset;
      // dZ = f'(Z) . dA and gb (+)= dZ^T 1, per strip of rows (dA kept where f'' != 0).
      auto finish = [&](Eigen::Index i0, Eigen::Index rows) {
        derivativeOnStrip(l, A, dZ, dA, gb, accumulate, N, i0, rows);
      };
      if (last) {
        ws.dz_[idx(l)].view() = G;
        finish(0, N);
      } else {
        // dA_l = dZ_{l+1} W_{l+1}^T
        detail::stripProduct<Scalar>(
            dZ, N, out, N, nullptr,
            {{ws.dz_[idx(l + 1)].data(), N, weight(theta, l + 1).data(), out, sizes_[idx(l + 2)], true}}, finish,
            fused(hidden_, Fused::Kind::Derivative, A, N, gb, accumulate));
      }
      // gW (+)= A_{l-1}^T dZ_l
      const Scalar* prev = l == 0 ? X.data() : ws.a_[idx(l - 1)].data();
      const Eigen::Index ldPrev = l == 0 ? X.outerStride() : N;
      detail::transposedProduct<Scalar>(grad + tensors_[idx(2 * l)].offset, in, out, in, N, accumulate,
                                        {{prev, ldPrev, dZ, N}});
    }
    if (dInputs) {
      ws.dx_.reserve(N, inputDim());
      detail::gemm<false, true>(ws.dz_[0].view(), weight(theta, 0), ws.dx_.view(), false);
    }
    ws.backwardReady_ = true;
  }

  //! hessianVectorProduct() without argument checks; `accumulate` adds into hv.
  template <class Curvature>
  void hvpUnchecked(const Scalar* theta, const ConstMatrixRef& X, const Scalar* v, Scalar* hv,
                    Workspace& ws, Curvature&& curvature, bool accumulate = false) const {
    rForwardUnchecked(theta, X, v, ws);
    const Eigen::Index N = X.rows();
    ws.rdA_[0].reserve(N, outputDim());
    {
      auto RG = ws.rdA_[0].view();
      const auto RY = ws.ra_[idx(numLayers() - 1)].view();
      curvature(RY, RG);
    }
    rBackwardInPlace(theta, X, v, hv, ws, accumulate);
  }

  /**
   * First half of a Hessian-vector product, after forward() and backward() on the same rows:
   * the R-forward pass, leaving R{Y} in ws.rOutput().  For losses that couple rows held in
   * different workspaces (row chunks), compute R{dL/dY} from every chunk's R{Y}, then call
   * rBackwardUnchecked() per chunk.
   */
  void rForwardUnchecked(const Scalar* theta, const ConstMatrixRef& X, const Scalar* v, Workspace& ws) const {
    const Eigen::Index L = numLayers(), N = X.rows();
    for (Eigen::Index l = 0; l < L; ++l) {
      const auto in = sizes_[idx(l)], out = sizes_[idx(l + 1)];
      const bool last = l + 1 == L, curvature = curvatureAt(l);
      ws.ra_[idx(l)].reserve(N, out);
      if (curvature) ws.rz_[idx(l)].reserve(N, out);
      Scalar* RZ = ws.ra_[idx(l)].data();
      Scalar* keep = curvature ? ws.rz_[idx(l)].data() : nullptr;
      const Scalar* A = ws.a_[idx(l)].data();
      // R{A} = f'(Z) . R{Z}, keeping R{Z} where f'' != 0.
      auto finish = [&](Eigen::Index i0, Eigen::Index rows) {
        derivativeOnStrip(l, A, RZ, keep, nullptr, false, N, i0, rows);
      };
      // R{Z} = 1 (V_b)^T + R{A_prev} W + A_prev V_W (R{A_-1} = 0).
      const Fused work = last ? fused(output_, Fused::Kind::Derivative, A, N) : fused(hidden_, Fused::Kind::Derivative, A, N);
      if (l == 0)
        detail::stripProduct<Scalar>(RZ, N, out, N, bias(v, 0).data(),
                                     {{X.data(), X.outerStride(), weight(v, 0).data(), in, in, false}}, finish, work);
      else
        detail::stripProduct<Scalar>(RZ, N, out, N, bias(v, l).data(),
                                     {{ws.ra_[idx(l - 1)].data(), N, weight(theta, l).data(), in, in, false},
                                      {ws.a_[idx(l - 1)].data(), N, weight(v, l).data(), in, in, false}},
                                     finish, work);
    }
  }

  /**
   * Second half of a Hessian-vector product: the R-backward pass from RG = R{dL/dY}
   * (N x outputDim()), writing (or with `accumulate` adding) H v into hv.
   */
  void rBackwardUnchecked(const Scalar* theta, const ConstMatrixRef& X, const Scalar* v, const ConstMatrixRef& RG,
                          Scalar* hv, Workspace& ws, bool accumulate = false) const {
    ws.rdA_[0].reserve(X.rows(), outputDim());
    ws.rdA_[0].view() = RG;
    rBackwardInPlace(theta, X, v, hv, ws, accumulate);
  }

 private:
  // R-backward from R{dA_{L-1}} held in ws.rdA_[0].
  void rBackwardInPlace(const Scalar* theta, const ConstMatrixRef& X, const Scalar* v, Scalar* hv, Workspace& ws,
                        bool accumulate) const {
    const Eigen::Index L = numLayers(), N = X.rows();
    // R{dZ_l} = f'(Z_l) . R{dA_l} + f''-term, and (Hv)_{b_l} (+)= R{dZ_l}^T 1, on a strip of rows.
    auto finish = [&](Eigen::Index l, Scalar* RdZ, Eigen::Index i0, Eigen::Index rows) {
      const bool last = l + 1 == L, curvature = curvatureAt(l);
      const auto out = sizes_[idx(l + 1)];
      const Scalar* A = ws.a_[idx(l)].data();
      Scalar* hb = hv + tensors_[idx(2 * l + 1)].offset;
      for (Eigen::Index j = 0; j < out; ++j) {
        const Eigen::Index o = i0 + j * N;
        Scalar* r = RdZ + o;
        if (last)
          output_.multiplyDerivative(A + o, r, rows);
        else
          hidden_.multiplyDerivative(A + o, r, rows);
        if (curvature) {
          const Scalar* RZl = ws.rz_[idx(l)].data() + o;
          const Scalar* dA = ws.da_[idx(l)].data() + o;
          if (last)
            output_.addCurvature(A + o, RZl, dA, r, rows);
          else
            hidden_.addCurvature(A + o, RZl, dA, r, rows);
        }
        const Scalar sum = Eigen::Map<const Vector>(r, rows).sum();
        hb[j] = i0 == 0 && !accumulate ? sum : hb[j] + sum;
      }
    };
    int cur = 0;
    finish(L - 1, ws.rdA_[0].data(), 0, N);
    for (Eigen::Index l = L - 1; l >= 0; --l) {
      const auto in = sizes_[idx(l)], out = sizes_[idx(l + 1)];
      const Scalar* RdZ = ws.rdA_[cur].data();  // R{dZ_l}, finished
      const Scalar* dZ = ws.dz_[idx(l)].data();
      Scalar* hW = hv + tensors_[idx(2 * l)].offset;
      // (Hv)_{W_l} (+)= R{A_{l-1}}^T dZ_l + A_{l-1}^T R{dZ_l}   (R{A_-1} = 0)
      if (l == 0)
        detail::transposedProduct<Scalar>(hW, in, out, in, N, accumulate, {{X.data(), X.outerStride(), RdZ, N}});
      else
        detail::transposedProduct<Scalar>(hW, in, out, in, N, accumulate,
                                          {{ws.ra_[idx(l - 1)].data(), N, dZ, N}, {ws.a_[idx(l - 1)].data(), N, RdZ, N}});
      if (l > 0) {
        // R{dA_{l-1}} = R{dZ_l} W_l^T + dZ_l V_l^T, then finished into R{dZ_{l-1}} strip by strip.
        const int nxt = 1 - cur;
        ws.rdA_[nxt].reserve(N, in);
        Scalar* RdA = ws.rdA_[nxt].data();
        detail::stripProduct<Scalar>(RdA, N, in, N, nullptr,
                                     {{RdZ, N, weight(theta, l).data(), in, out, true},
                                      {dZ, N, weight(v, l).data(), in, out, true}},
                                     [&](Eigen::Index i0, Eigen::Index rows) { finish(l - 1, RdA, i0, rows); },
                                     fused(hidden_, Fused::Kind::Derivative, ws.a_[idx(l - 1)].data(), N,
                                           hv + tensors_[idx(2 * l - 1)].offset, accumulate));
        cur = nxt;
      }
    }
  }

  static std::size_t idx(Eigen::Index i) { return static_cast<std::size_t>(i); }
  // g <- f_l'(Z_l) . g on rows [i0, i0 + rows) of layer l's N-row outputs (f' read from its
  // activations A), after copying g to `keep` when given; with `sums`, sums_j (+)= the strip's
  // column sums (written on the first strip unless accumulate).
  void derivativeOnStrip(Eigen::Index l, const Scalar* A, Scalar* g, Scalar* keep, Scalar* sums, bool accumulate,
                         Eigen::Index N, Eigen::Index i0, Eigen::Index rows) const {
    const bool last = l + 1 == numLayers();
    for (Eigen::Index j = 0, out = sizes_[idx(l + 1)]; j < out; ++j) {
      const Eigen::Index o = i0 + j * N;
      if (keep != nullptr) std::copy_n(g + o, rows, keep + o);
      if (last)
        output_.multiplyDerivative(A + o, g + o, rows);
      else
        hidden_.multiplyDerivative(A + o, g + o, rows);
      if (sums != nullptr) {
        const Scalar sum = Eigen::Map<const Vector>(g + o, rows).sum();
        sums[j] = i0 == 0 && !accumulate ? sum : sums[j] + sum;
      }
    }
  }
  using Fused = detail::FusedWork<Scalar>;
  // A strip's element-wise work in the form the product kernels can fuse: only for a
  // piecewise-linear activation (negativeSlope()); otherwise none, and the strip does it.
  template <class Act>
  static Fused fused(const Act& act, typename Fused::Kind kind, const Scalar* sign = nullptr, Eigen::Index ld = 0,
                     Scalar* sums = nullptr, bool accumulate = false) {
    if constexpr (requires { act.negativeSlope(); }) {
      if constexpr (!Act::hasCurvature) return {kind, act.negativeSlope(), sign, ld, sums, accumulate};
    }
    return {};
  }
  bool curvatureAt(Eigen::Index l) const {
    return l + 1 == numLayers() ? OutputAct::hasCurvature : HiddenAct::hasCurvature;
  }
  void checkArgs(const char* method, const ConstVectorRef& theta, const ConstMatrixRef& X) const {
    const std::string where = std::string("metapref::nn::Mlp::") + method + "()";
    detail::checkSize(where, "size of `theta`", numParams_, theta.size());
    detail::checkPositive(where, "rows of `X`", X.rows());
    detail::checkSize(where, "columns of `X`", inputDim(), X.cols());
  }
  void prepare(Workspace& ws, Eigen::Index N) const {
    const auto L = idx(numLayers());
    ws.a_.resize(L);
    ws.dz_.resize(L);
    ws.da_.resize(L);
    ws.ra_.resize(L);
    ws.rz_.resize(L);
    for (std::size_t l = 0; l < L; ++l) {
      ws.a_[l].reserve(N, sizes_[l + 1]);
      ws.dz_[l].reserve(N, sizes_[l + 1]);
    }
    ws.rows_ = N;
  }

  std::vector<Eigen::Index> sizes_;
  HiddenAct hidden_;
  OutputAct output_;
  std::vector<TensorInfo> tensors_;
  Eigen::Index numParams_ = 0;
};

}  // namespace metapref::nn

#endif
