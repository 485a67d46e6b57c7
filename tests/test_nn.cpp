// Tests of the network core: activations, MLP gradients and Hessian-vector products against
// central finite differences (double), ensembles, initialisers, optimisers, determinism, errors.
#include <catch2/catch.hpp>

#include <cstring>
#include <utility>

#include <metapref/nn.hpp>

#include "test_support.hpp"

using namespace metapref;
using Catch::Matchers::Contains;

namespace {

// A loss with non-zero curvature in the outputs: L = sum(C .* Y) + 0.5 sum(W .* Y.^2).
struct QuadraticLoss {
  Eigen::MatrixXd C, W;
  double value(const Eigen::MatrixXd& Y) const { return (C.array() * Y.array()).sum() + 0.5 * (W.array() * Y.array().square()).sum(); }
  Eigen::MatrixXd grad(const Eigen::MatrixXd& Y) const { return C.array() + W.array() * Y.array(); }
};

template <class Net>
double mlpLoss(const Net& net, const Eigen::VectorXd& theta, const Eigen::MatrixXd& X, const QuadraticLoss& loss) {
  typename Net::Workspace ws;
  net.forward(theta, X, ws);
  return loss.value(ws.output());
}

template <class Net>
Eigen::VectorXd mlpGrad(const Net& net, const Eigen::VectorXd& theta, const Eigen::MatrixXd& X, const QuadraticLoss& loss,
                        typename Net::Workspace& ws) {
  net.forward(theta, X, ws);
  const Eigen::MatrixXd G = loss.grad(ws.output());
  Eigen::VectorXd g(net.numParams());
  net.backward(theta, X, G, g, ws, true);
  return g;
}

template <class Net>
void checkNetwork(const Net& net, std::uint64_t seed) {
  Rng rng(seed);
  const Eigen::Index N = 7;
  const Eigen::MatrixXd X = test::randomMatrix(N, net.inputDim(), rng);
  QuadraticLoss loss{test::randomMatrix(N, net.outputDim(), rng),
                     test::randomMatrix(N, net.outputDim(), rng).cwiseAbs()};
  nn::Ensemble<Net> single(net, 1);
  const Eigen::VectorXd theta = single.initialParameters(rng);
  typename Net::Workspace ws;
  const Eigen::VectorXd g = mlpGrad(net, theta, X, loss, ws);
  const Eigen::VectorXd gfd =
      test::finiteDifferenceGradient([&](const Eigen::VectorXd& t) { return mlpLoss(net, t, X, loss); }, theta);
  INFO("gradient relative error " << test::relativeError(g, gfd));
  CHECK(test::relativeError(g, gfd) < 1e-6);

  // Input gradient.
  const Eigen::MatrixXd dX = ws.inputGradient();
  Eigen::VectorXd xflat = Eigen::Map<const Eigen::VectorXd>(X.data(), X.size());
  const Eigen::VectorXd dxfd = test::finiteDifferenceGradient(
      [&](const Eigen::VectorXd& x) {
        return mlpLoss(net, theta, Eigen::Map<const Eigen::MatrixXd>(x.data(), N, net.inputDim()), loss);
      },
      xflat);
  CHECK(test::relativeError(Eigen::Map<const Eigen::VectorXd>(dX.data(), dX.size()), dxfd) < 1e-6);

  // Hessian-vector products against finite differences of gradients, and symmetry.
  const Eigen::VectorXd v = test::randomMatrix(net.numParams(), 1, rng).normalized();
  const Eigen::VectorXd u = test::randomMatrix(net.numParams(), 1, rng);
  auto hvp = [&](const Eigen::VectorXd& dir) {
    typename Net::Workspace w;
    mlpGrad(net, theta, X, loss, w);
    Eigen::VectorXd hv(net.numParams());
    net.hessianVectorProduct(theta, X, dir, hv, w,
                             [&](const auto& RY, auto& RG) { RG = loss.W.array() * RY.array(); });
    return hv;
  };
  const Eigen::VectorXd hv = hvp(v), hu = hvp(u);
  const double h = 1e-5;
  typename Net::Workspace w2;
  const Eigen::VectorXd hvfd = (mlpGrad(net, theta + h * v, X, loss, w2) - mlpGrad(net, theta - h * v, X, loss, w2)) / (2 * h);
  INFO("hvp relative error " << test::relativeError(hv, hvfd));
  CHECK(test::relativeError(hv, hvfd) < 1e-6);
  CHECK(std::abs(u.dot(hv) - v.dot(hu)) < 1e-9 * std::max(1.0, std::abs(u.dot(hv))));
}

}  // namespace

TEST_CASE("Activations: derivatives from outputs match finite differences", "[nn]") {
  auto check = [](const auto& act) {
    for (double z : {-1.7, -0.3, 0.2, 1.1, 2.5}) {
      const double h = 1e-5;
      double a = z;
      act.apply(&a, 1);
      CHECK(a == Approx(act.value(z)));
      double g = 1.0;
      act.multiplyDerivative(&a, &g, 1);
      CHECK(g == Approx((act.value(z + h) - act.value(z - h)) / (2 * h)).epsilon(1e-6));
      // f'' via finite differences of f'.
      auto fprime = [&](double x) {
        double ax = x, gx = 1.0;
        act.apply(&ax, 1);
        act.multiplyDerivative(&ax, &gx, 1);
        return gx;
      };
      double curv = 0.0;
      const double one = 1.0;
      act.addCurvature(&a, &one, &one, &curv, 1);
      CHECK(curv == Approx((fprime(z + h) - fprime(z - h)) / (2 * h)).margin(1e-6));
    }
  };
  check(nn::ReLU{});
  check(nn::LeakyReLU{0.01});
  check(nn::LeakyReLU{0.2});
  check(nn::Tanh{});
  check(nn::Identity{});
  CHECK_THROWS_AS(nn::Mlp<double>({3, 4, 1}, nn::LeakyReLU{-0.1}), InvalidArgument);
  CHECK_THROWS_WITH(nn::Mlp<double>({3, 4, 1}, nn::LeakyReLU{1.5}), Contains("slope") && Contains("[0, 1)"));
}

TEST_CASE("Mlp: gradient and Hessian-vector product match central differences (double)", "[nn][gradcheck]") {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    SECTION("leaky-relu/tanh, depth 3, seed " + std::to_string(seed)) {
      checkNetwork(nn::Mlp<double, nn::LeakyReLU, nn::Tanh>({5, 8, 6, 7, 1}, nn::LeakyReLU{0.1}), seed);
    }
    SECTION("tanh/tanh, two outputs, seed " + std::to_string(seed)) {
      checkNetwork(nn::Mlp<double, nn::Tanh, nn::Tanh>({4, 9, 2}), seed);
    }
    SECTION("relu/identity, depth 2, seed " + std::to_string(seed)) {
      checkNetwork(nn::Mlp<double, nn::ReLU, nn::Identity>({6, 10, 10, 3}), seed);
    }
    SECTION("identity/tanh, no hidden layer, seed " + std::to_string(seed)) {
      checkNetwork(nn::Mlp<double, nn::Identity, nn::Tanh>({3, 1}), seed);
    }
    SECTION("tanh/identity, wide, seed " + std::to_string(seed)) {
      checkNetwork(nn::Mlp<double, nn::Tanh, nn::Identity>({3, 32, 1}), seed);
    }
  }
}

TEST_CASE("Mlp: parameter layout has named per-tensor views over one flat vector", "[nn]") {
  nn::Mlp<float> net({43, 256, 256, 256, 1});
  REQUIRE(net.tensors().size() == 8);
  CHECK(net.numParams() == 43 * 256 + 256 + 2 * (256 * 256 + 256) + 256 + 1);
  CHECK(net.tensors()[0].name == "layer0.weight");
  CHECK(net.tensors()[7].name == "layer3.bias");
  Eigen::Index off = 0;
  for (const auto& t : net.tensors()) {
    CHECK(t.offset == off);
    off += t.size();
  }
  Eigen::VectorXf theta = Eigen::VectorXf::Zero(net.numParams());
  net.bias(theta.data(), 3)(0) = 5.0f;
  CHECK(theta(net.numParams() - 1) == 5.0f);
  net.weight(theta.data(), 1)(2, 3) = 7.0f;
  CHECK(theta(net.tensors()[2].offset + 3 * 256 + 2) == 7.0f);
}

TEST_CASE("Mlp: a sized workspace allocates nothing and smaller batches reuse it", "[nn]") {
  nn::Mlp<float> net({6, 16, 16, 1});
  Rng rng(4);
  nn::Ensemble<nn::Mlp<float>> one(net, 1);
  const Eigen::VectorXf theta = one.initialParameters(rng);
  const Eigen::MatrixXf X = test::randomMatrix(50, 6, rng).cast<float>();
  nn::Mlp<float>::Workspace ws;
  net.forward(theta, X, ws);
  const Eigen::MatrixXf full = ws.output();
  const float* before = ws.output().data();
  net.forward(theta, X.topRows(20), ws);
  CHECK(ws.output().data() == before);  // same storage
  CHECK(ws.output().rows() == 20);
  CHECK(Eigen::MatrixXf(ws.output()).isApprox(full.topRows(20)));
}

TEST_CASE("Ensemble: members are independent slices; mean and standard deviation", "[nn]") {
  using Net = nn::Mlp<double, nn::Tanh, nn::Identity>;
  nn::Ensemble<Net> ens(Net({3, 5, 1}), 3);
  Rng rng(11);
  const Eigen::VectorXd theta = ens.initialParameters(rng);
  const Eigen::MatrixXd X = test::randomMatrix(4, 3, rng);
  const Eigen::MatrixXd P = ens.predict(theta, X);
  REQUIRE(P.cols() == 3);
  for (Eigen::Index e = 0; e < 3; ++e) {
    Net::Workspace ws;
    ens.net().forward(theta.segment(e * ens.memberParams(), ens.memberParams()), X, ws);
    CHECK(Eigen::MatrixXd(ws.output()).col(0).isApprox(P.col(e)));
  }
  const Eigen::VectorXd mu = decltype(ens)::mean(P), sd = decltype(ens)::standardDeviation(P);
  for (Eigen::Index i = 0; i < 4; ++i) {
    const double m = P.row(i).mean();
    CHECK(mu(i) == Approx(m));
    CHECK(sd(i) == Approx(std::sqrt((P.row(i).array() - m).square().mean())));
  }
  // Two threads give bit-identical predictions.
  nn::Ensemble<Net> ens2 = ens;
  ens2.setThreads(2);
  CHECK((ens2.predict(theta, X).array() == P.array()).all());
}

TEST_CASE("Initialisers: seeded, bounded and orthogonal", "[nn]") {
  using Net = nn::Mlp<double, nn::ReLU, nn::Identity>;
  nn::Ensemble<Net> ens(Net({10, 20, 4}), 2);
  Rng a(7), b(7), c(8);
  const Eigen::VectorXd ta = ens.initialParameters(a), tb = ens.initialParameters(b), tc = ens.initialParameters(c);
  CHECK((ta.array() == tb.array()).all());
  CHECK(!(ta.array() == tc.array()).all());
  const auto W0 = ens.net().weight(ta.data(), 0);
  CHECK(W0.cwiseAbs().maxCoeff() <= 1.0 / std::sqrt(10.0));
  CHECK(ens.net().weight(ta.data(), 1).cwiseAbs().maxCoeff() <= 1.0 / std::sqrt(20.0));
  // Members differ.
  CHECK(!(ta.head(ens.memberParams()).array() == ta.tail(ens.memberParams()).array()).all());

  Rng r(3);
  const Eigen::VectorXd to = ens.initialParameters(r, nn::Orthogonal{2.0});
  const Eigen::MatrixXd Wa = ens.net().weight(to.data(), 0);  // 10 x 20: orthonormal rows * 2
  CHECK((Wa * Wa.transpose()).isApprox(4.0 * Eigen::MatrixXd::Identity(10, 10), 1e-12));
  const Eigen::MatrixXd Wb = ens.net().weight(to.data(), 1);  // 20 x 4: orthonormal columns * 2
  CHECK((Wb.transpose() * Wb).isApprox(4.0 * Eigen::MatrixXd::Identity(4, 4), 1e-12));
  CHECK(ens.net().bias(to.data(), 0).isZero());
}

TEST_CASE("Sgd and Adam: hand-computed steps", "[nn][optim]") {
  Eigen::VectorXd theta(2), g(2);
  theta << 1.0, -2.0;
  g << 0.5, -4.0;
  nn::Sgd<double> sgd({.learningRate = 0.1});
  sgd.step(theta, g);
  CHECK(theta(0) == Approx(0.95));
  CHECK(theta(1) == Approx(-1.6));

  // Adam, step 1: m = 0.1 g, v = 0.001 g^2, mhat = g, vhat = g^2 -> step = lr * g / (|g| + eps).
  Eigen::VectorXd p(2);
  p << 1.0, -2.0;
  nn::Adam<double> adam({.learningRate = 0.01, .beta1 = 0.9, .beta2 = 0.999, .epsilon = 1e-8});
  adam.step(p, g);
  CHECK(p(0) == Approx(1.0 - 0.01 * 0.5 / (0.5 + 1e-8)).epsilon(1e-14));
  CHECK(p(1) == Approx(-2.0 + 0.01 * 4.0 / (4.0 + 1e-8)).epsilon(1e-14));
  // Step 2 with g2: by the formula.
  Eigen::VectorXd g2(2);
  g2 << -1.0, 2.0;
  const Eigen::VectorXd m = 0.9 * (0.1 * g) + 0.1 * g2;
  const Eigen::VectorXd v = 0.999 * (0.001 * g.array().square()).matrix() + 0.001 * g2.array().square().matrix();
  const double bc1 = 1 - 0.81, bc2 = 1 - 0.999 * 0.999;
  Eigen::VectorXd expected = p.array() - (0.01 / bc1) * m.array() / (v.array().sqrt() / std::sqrt(bc2) + 1e-8);
  adam.step(p, g2);
  CHECK((p - expected).cwiseAbs().maxCoeff() < 1e-14);
  CHECK(adam.steps() == 2);
}

TEST_CASE("Adam: a step spread over threads equals the one-thread step bit for bit", "[nn][optim]") {
  Rng rng(6);
  const Eigen::VectorXf start = test::randomMatrix(300001, 1, rng).cast<float>();
  auto run = [&](int threads) {
    Eigen::VectorXf theta = start;
    nn::Adam<float> adam({.learningRate = 1e-2});
    for (int i = 0; i < 3; ++i) adam.step(theta, (theta.array().cos() * 0.5f).matrix().eval(), threads);
    return std::pair(theta, Eigen::VectorXf(adam.secondMoment()));
  };
  const auto one = run(1);
  CHECK((one.first - start).cwiseAbs().maxCoeff() > 1e-3f);  // the steps moved every block
  for (int threads : {2, 3, 8}) {
    const auto other = run(threads);
    CHECK(std::memcmp(other.first.data(), one.first.data(), sizeof(float) * 300001) == 0);
    CHECK(std::memcmp(other.second.data(), one.second.data(), sizeof(float) * 300001) == 0);
  }
}

TEST_CASE("Adam: saved state gives an identical continuation", "[nn][optim]") {
  Rng rng(5);
  Eigen::VectorXf theta = test::randomMatrix(30, 1, rng).cast<float>();
  nn::Adam<float> adam;
  for (int i = 0; i < 3; ++i) adam.step(theta, (theta * 0.3f).eval());
  BinaryWriter w;
  adam.save(w);
  Eigen::VectorXf copy = theta;
  nn::Adam<float> restored({.learningRate = 0.5});
  BinaryReader r(w.bytes(), "memory");
  restored.load(r, 30);
  r.expectEnd();
  CHECK(restored.options().learningRate == adam.options().learningRate);
  for (int i = 0; i < 4; ++i) {
    adam.step(theta, (theta.array().sin()).matrix().eval());
    restored.step(copy, (copy.array().sin()).matrix().eval());
  }
  CHECK((theta.array() == copy.array()).all());
  // Damaged state: truncated, or of another size, changes nothing.
  nn::Adam<float> other;
  BinaryReader shortReader(std::string_view(w.bytes()).substr(0, 50), "short");
  CHECK_THROWS_AS(other.load(shortReader, 30), FormatError);
  BinaryReader wrongSize(w.bytes(), "wrong");
  CHECK_THROWS_WITH(other.load(wrongSize, 31), Contains("Adam state size"));
  CHECK(other.steps() == 0);
}

TEST_CASE("Mlp and optimisers: bad input throws clear errors", "[nn][errors]") {
  using Net = nn::Mlp<double>;
  CHECK_THROWS_AS(Net({3}), DimensionError);
  CHECK_THROWS_WITH(Net({3, 0, 1}), Contains("layer size 1") && Contains("expected > 0, got 0"));
  Net net({3, 4, 1});
  Net::Workspace ws;
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(net.numParams());
  CHECK_THROWS_WITH(net.forward(Eigen::VectorXd::Zero(5), Eigen::MatrixXd::Zero(2, 3), ws),
                    Contains("metapref::nn::Mlp::forward()") && Contains("size of `theta`") &&
                        Contains("expected 21, got 5"));
  CHECK_THROWS_WITH(net.forward(theta, Eigen::MatrixXd::Zero(2, 4), ws), Contains("columns of `X`, expected 3, got 4"));
  CHECK_THROWS_AS(net.forward(theta, Eigen::MatrixXd::Zero(0, 3), ws), DimensionError);
  Eigen::VectorXd g(net.numParams());
  Net::Workspace fresh;
  CHECK_THROWS_WITH(net.backward(theta, Eigen::MatrixXd::Zero(2, 3), Eigen::MatrixXd::Zero(2, 1), g, fresh),
                    Contains("forward() on the same rows first"));
  net.forward(theta, Eigen::MatrixXd::Zero(2, 3), ws);
  CHECK_THROWS_WITH(net.backward(theta, Eigen::MatrixXd::Zero(2, 3), Eigen::MatrixXd::Zero(3, 1), g, ws),
                    Contains("rows of `dLoss/dOutput`, expected 2, got 3"));
  Eigen::VectorXd hv(net.numParams());
  CHECK_THROWS_WITH(net.hessianVectorProduct(theta, Eigen::MatrixXd::Zero(2, 3), theta, hv, ws, [](const auto&, auto&) {}),
                    Contains("forward() and backward()"));
  CHECK_THROWS_AS(nn::Ensemble<Net>(net, 0), DimensionError);
  CHECK_THROWS_WITH(nn::Sgd<double>({.learningRate = -1}), Contains("learningRate"));
  CHECK_THROWS_WITH(nn::Adam<double>({.beta1 = 1.0}), Contains("beta1, expected a value in [0, 1), got 1"));
  nn::Adam<double> adam;
  Eigen::VectorXd p = Eigen::VectorXd::Zero(3);
  CHECK_THROWS_AS(adam.step(p, Eigen::VectorXd::Zero(4)), DimensionError);
}

namespace {

// Float forward outputs, parameter gradient, Hessian-vector product and one Adam step of the
// reward model's network shape, on whichever arithmetic is active now.
struct FloatRun {
  Eigen::VectorXf y, g, hv, adamTheta;
};
FloatRun floatRun() {
  Rng rng(23);
  nn::Mlp<float, nn::LeakyReLU, nn::Tanh> net({43, 256, 256, 256, 1});
  const Eigen::VectorXf theta = (0.06 * test::randomMatrix(net.numParams(), 1, rng)).cast<float>().col(0);
  const Eigen::VectorXf v = test::randomMatrix(net.numParams(), 1, rng).cast<float>().col(0);
  const Eigen::MatrixXf X = test::randomMatrix(200, 43, rng).cast<float>();
  const Eigen::MatrixXf G = test::randomMatrix(200, 1, rng).cast<float>();
  decltype(net)::Workspace ws;
  FloatRun r;
  net.forward(theta, X, ws);
  r.y = ws.output().col(0);
  r.g.resize(net.numParams());
  r.hv.resize(net.numParams());
  net.backwardUnchecked(theta.data(), X, G, r.g.data(), ws, false);
  net.hvpUnchecked(theta.data(), X, v.data(), r.hv.data(), ws, [](const auto& RY, auto& RG) { RG = 0.7f * RY; });
  r.adamTheta = theta;
  nn::Adam<float> adam({.learningRate = 1e-2});
  adam.step(r.adamTheta, r.g);
  return r;
}

}  // namespace

// Where the CPU runs AVX-512 the float networks use metapref's kernels without any compile flag
// (nn/kernels.hpp); switched off, they use Eigen's products.  Both must agree to float rounding,
// and the switch must really change the arithmetic.
TEST_CASE("Float networks and Adam agree with the AVX-512 kernels on and off", "[nn][kernels]") {
  if (!nn::avx512KernelsAvailable()) {
    WARN("no AVX-512 kernels in this build or on this CPU: checking the switch's refusal only");
    CHECK_FALSE(nn::avx512KernelsActive());
    CHECK_THROWS_WITH(nn::useAvx512Kernels(true), Contains("metapref::nn::useAvx512Kernels()") && Contains("on"));
    CHECK_NOTHROW(nn::useAvx512Kernels(false));
    CHECK_FALSE(nn::avx512KernelsActive());
    return;
  }
  const bool before = nn::avx512KernelsActive();
  nn::useAvx512Kernels(true);
  REQUIRE(nn::avx512KernelsActive());
  const FloatRun on = floatRun();
  nn::useAvx512Kernels(false);
  REQUIRE_FALSE(nn::avx512KernelsActive());
  const FloatRun off = floatRun();
  nn::useAvx512Kernels(before);
  auto rel = [](const Eigen::VectorXf& a, const Eigen::VectorXf& b) {
    return test::relativeError(a.cast<double>(), b.cast<double>());
  };
  CHECK(rel(on.y, off.y) < 1e-5);
  CHECK(rel(on.g, off.g) < 2e-5);
  CHECK(rel(on.hv, off.hv) < 2e-5);
  CHECK(rel(on.adamTheta, off.adamTheta) < 1e-6);
  // Sums of 256 products in another order: some bits differ if the kernels really ran.
  CHECK(on.g != off.g);
}

// The ctest entry test_nn.kernels_env runs this with METAPREF_NO_AVX512_KERNELS=1 set.
TEST_CASE("The environment variable METAPREF_NO_AVX512_KERNELS starts the kernels off", "[.kernels_env]") {
  CHECK_FALSE(nn::avx512KernelsActive());
  if (nn::avx512KernelsAvailable()) {
    nn::useAvx512Kernels(true);
    CHECK(nn::avx512KernelsActive());
  }
}
