// The float path against the double path: oneDNN sgemm against a double reference, and the
// float forward of every op family against its double forward.
#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "autodiff/gemm.h"
#include "autodiff/gradcheck.h"
#include "autodiff/ops.h"

namespace symflow::ad {
namespace {

double max_rel_diff(const float* a, const double* b, int64_t n) {
  double scale = 1e-3, err = 0;
  for (int64_t e = 0; e < n; ++e) scale = std::max(scale, std::abs(b[e]));
  for (int64_t e = 0; e < n; ++e) err = std::max(err, std::abs(double(a[e]) - b[e]));
  return err / scale;
}

TEST(Gemm, FloatSgemmMatchesDoubleReferenceForAllTransposes) {
  const int64_t M = 37, N = 53, K = 129;
  for (int ta = 0; ta < 2; ++ta)
    for (int tb = 0; tb < 2; ++tb) {
      Tensor<double> A(ta ? Shape{K, M} : Shape{M, K}), B(tb ? Shape{N, K} : Shape{K, N}),
          C({M, N});
      randomize(A, 1);
      randomize(B, 2);
      randomize(C, 3);
      Tensor<float> Af(A.shape()), Bf(B.shape()), Cf(C.shape());
      for (int64_t e = 0; e < A.numel(); ++e) Af[e] = float(A[e]);
      for (int64_t e = 0; e < B.numel(); ++e) Bf[e] = float(B[e]);
      for (int64_t e = 0; e < C.numel(); ++e) Cf[e] = float(C[e]);
      // Exact double reference by the definition.
      std::vector<double> ref(M * N);
      for (int64_t i = 0; i < M; ++i)
        for (int64_t j = 0; j < N; ++j) {
          double s = 0;
          for (int64_t p = 0; p < K; ++p)
            s += (ta ? A[p * M + i] : A[i * K + p]) * (tb ? B[j * K + p] : B[p * N + j]);
          ref[i * N + j] = 0.5 * s + 2.0 * C[i * N + j];
        }
      gemm<float>(ta, tb, M, N, K, 0.5f, Af.data(), A.shape()[1], Bf.data(), B.shape()[1], 2.0f,
                  Cf.data(), N);
      EXPECT_LT(max_rel_diff(Cf.data(), ref.data(), M * N), 1e-5) << "ta " << ta << " tb " << tb;
      Tensor<double> Cd = C;
      gemm<double>(ta, tb, M, N, K, 0.5, A.data(), A.shape()[1], B.data(), B.shape()[1], 2.0,
                   Cd.data(), N);
      for (int64_t e = 0; e < M * N; ++e) ASSERT_NEAR(Cd[e], ref[e], 1e-12);
    }
}

// The rule of gemm.h: products of fewer than kSerialGemmWork multiply-adds never use OpenMP's
// threads (whole on the calling thread, or in halves fixed by the shape), so they give the same
// bits at any thread count; every shape matches the double reference (alpha and beta too), and
// the caller's thread setting is the same after the call.
TEST(Gemm, SmallProductsGiveTheSameBitsAtAnyThreadCountAndKeepTheThreadSetting) {
  struct Case {
    int64_t M, N, K;
    bool trans_b, same_bits;
  };
  const Case cases[] = {{19, 128, 128, true, true},    // the transformer's batch-1: row halves
                        {1, 512, 512, true, true},     // batch-1 MLP layer: column halves
                        {3, 37, 74, false, true},      // under kSplitGemmMinWork: whole
                        {64, 256, 74, true, true},     // kSplitGemmMaxRows rows or more: whole
                        {256, 256, 64, true, false}};  // at the work limit: oneDNN, 2 threads
  static_assert(256 * 256 * 64 >= kSerialGemmWork);
  const int before = omp_get_max_threads();
  for (const Case& c : cases) {
    const std::string what = std::to_string(c.M) + "x" + std::to_string(c.N) + "x" +
                             std::to_string(c.K) + (c.trans_b ? " Bt" : " B");
    Tensor<double> A({c.M, c.K}), B(c.trans_b ? Shape{c.N, c.K} : Shape{c.K, c.N}), C0({c.M, c.N});
    randomize(A, 4);
    randomize(B, 5);
    randomize(C0, 6);
    std::vector<float> Af(A.numel()), Bf(B.numel()), C0f(C0.numel());
    for (int64_t e = 0; e < A.numel(); ++e) Af[e] = float(A[e]);
    for (int64_t e = 0; e < B.numel(); ++e) Bf[e] = float(B[e]);
    for (int64_t e = 0; e < C0.numel(); ++e) C0f[e] = float(C0[e]);
    const int64_t ldb = c.trans_b ? c.K : c.N;
    std::vector<double> ref(c.M * c.N);
    for (int64_t i = 0; i < c.M; ++i)
      for (int64_t j = 0; j < c.N; ++j) {
        double s = 0;
        for (int64_t p = 0; p < c.K; ++p)
          s += A[i * c.K + p] * (c.trans_b ? B[j * c.K + p] : B[p * c.N + j]);
        ref[i * c.N + j] = 0.5 * s + 2.0 * C0[i * c.N + j];
      }
    std::vector<float> C1 = C0f, C2 = C0f;
    omp_set_num_threads(1);
    gemm<float>(false, c.trans_b, c.M, c.N, c.K, 0.5f, Af.data(), c.K, Bf.data(), ldb, 2.f,
                C1.data(), c.N);
    EXPECT_EQ(omp_get_max_threads(), 1) << what;
    omp_set_num_threads(2);
    gemm<float>(false, c.trans_b, c.M, c.N, c.K, 0.5f, Af.data(), c.K, Bf.data(), ldb, 2.f,
                C2.data(), c.N);
    EXPECT_EQ(omp_get_max_threads(), 2) << what;
    EXPECT_LT(max_rel_diff(C1.data(), ref.data(), c.M * c.N), 1e-5) << what;
    EXPECT_LT(max_rel_diff(C2.data(), ref.data(), c.M * c.N), 1e-5) << what;
    if (c.same_bits) {
      EXPECT_EQ(std::memcmp(C1.data(), C2.data(), C1.size() * sizeof(float)), 0)
          << what << " differs between 1 and 2 threads";
    }
  }
  omp_set_num_threads(before);
}

// Runs the same recording on a float and a double tape from the same double inputs and compares
// outputs and parameter gradients.
template <class F>
void compare(const std::vector<Shape>& shapes, F build, double tol, const char* what) {
  std::vector<Tensor<double>> vd;
  for (std::size_t k = 0; k < shapes.size(); ++k) {
    vd.emplace_back(shapes[k]);
    randomize(vd.back(), 10 + k);
  }
  std::vector<Param<double>> pd;
  std::vector<Param<float>> pf;
  for (std::size_t k = 0; k < shapes.size(); ++k) {
    pd.emplace_back("p", shapes[k]);
    pf.emplace_back("p", shapes[k]);
    for (int64_t e = 0; e < shapes[k].numel(); ++e) {
      pd[k].value[e] = vd[k][e];
      pf[k].value[e] = float(vd[k][e]);
    }
  }
  Tape<double> td;
  Tape<float> tf;
  std::vector<Var<double>> ind;
  std::vector<Var<float>> inf;
  for (std::size_t k = 0; k < shapes.size(); ++k) {
    ind.push_back(td.param(pd[k]));
    inf.push_back(tf.param(pf[k]));
  }
  Var<double> yd = build(td, ind);
  Var<float> yf = build(tf, inf);
  ASSERT_EQ(yd.shape(), yf.shape()) << what;
  EXPECT_LT(max_rel_diff(yf.value(), yd.value(), yd.numel()), tol) << what << " forward";
  td.backward(sum(square(yd)));
  tf.backward(sum(square(yf)));
  for (std::size_t k = 0; k < shapes.size(); ++k)
    EXPECT_LT(max_rel_diff(pf[k].grad.data(), pd[k].grad.data(), shapes[k].numel()), 20 * tol)
        << what << " gradient of input " << k;
}

TEST(Precision, FloatForwardAndBackwardMatchDouble) {
  constexpr double kTol = 2e-6;
  compare(
      {{16, 24}, {32, 24}, {32}},
      [](auto&, const auto& v) { return linear(v[0], v[1], v[2], Act::kGELU); }, kTol,
      "linear+gelu");
  compare(
      {{16, 24}, {32, 24}, {32}},
      [](auto&, const auto& v) { return linear(v[0], v[1], v[2], Act::kMish); }, kTol,
      "linear+mish");
  compare(
      {{2, 5, 16}, {16}}, [](auto&, const auto& v) { return rms_norm(v[0], v[1]); }, kTol,
      "rms_norm");
  compare(
      {{2, 5, 16}, {16}, {16}}, [](auto&, const auto& v) { return layer_norm(v[0], v[1], v[2]); },
      kTol, "layer_norm");
  compare(
      {{4, 9}}, [](auto&, const auto& v) { return log_softmax(scale(v[0], 3.0)); }, kTol,
      "log_softmax");
  compare(
      {{2, 7, 16}, {2, 7, 16}, {2, 7, 16}},
      [](auto&, const auto& v) { return attention(v[0], v[1], v[2], 4); }, kTol, "attention");
  compare(
      {{2, 7, 64}, {2, 5, 64}, {2, 5, 64}},
      [](auto&, const auto& v) { return attention(v[0], v[1], v[2], 2); }, kTol,
      "attention, head size 32");
  compare(
      {{3, 6}, {3, 6}},
      [](auto&, const auto& v) { return div(exp(v[0]), add_scalar(square(v[1]), 1.0)); }, kTol,
      "elementwise");
}

TEST(Precision, VectorisedActivationsMatchDoubleOverAWideRange) {
  // The float path uses polynomial exp/tanh/erf; compare values and derivatives with double.
  const int64_t n = 4001;
  Tensor<double> xd({n});
  Tensor<float> xf({n});
  for (int64_t e = 0; e < n; ++e) {
    xd[e] = -20.0 + 40.0 * e / (n - 1);
    xf[e] = static_cast<float>(xd[e]);
    xd[e] = xf[e];  // the same inputs exactly
  }
  for (Act act :
       {Act::kReLU, Act::kSiLU, Act::kGELU, Act::kGELUErf, Act::kTanh, Act::kSigmoid, Act::kMish}) {
    Tape<double> td;
    Tape<float> tf;
    Var<double> vd = td.input(xd, true);
    Var<float> vf = tf.input(xf, true);
    Var<double> yd = activation(vd, act);
    Var<float> yf = activation(vf, act);
    td.backward(sum(yd));
    tf.backward(sum(yf));
    double ev = 0, eg = 0;
    for (int64_t e = 0; e < n; ++e) {
      ev = std::max(
          ev, std::abs(yf.value()[e] - yd.value()[e]) / std::max(1.0, std::abs(yd.value()[e])));
      eg = std::max(eg,
                    std::abs(vf.grad()[e] - vd.grad()[e]) / std::max(1.0, std::abs(vd.grad()[e])));
    }
    EXPECT_LT(ev, 1e-6) << act_name(act) << " value";
    EXPECT_LT(eg, 2e-6) << act_name(act) << " derivative";
  }
  // exp itself, relative error, over the range where it is finite in float.
  Tape<float> tf;
  Var<float> y = exp(tf.input(xf));
  double er = 0;
  for (int64_t e = 0; e < n; ++e) er = std::max(er, std::abs(y.value()[e] / std::exp(xd[e]) - 1));
  EXPECT_LT(er, 3e-7);
}

TEST(Determinism, SameInputsGiveBitwiseIdenticalGradients) {
  auto run = [](std::vector<float>* grads) {
    Param<float> W1("W1", {96, 40}), b1("b1", {96}), W2("W2", {40, 96});
    randomize(W1.value, 1, -0.2, 0.2);
    randomize(b1.value, 2);
    randomize(W2.value, 3, -0.2, 0.2);
    Tensor<float> x({64, 40}), g({40});
    randomize(x, 4);
    randomize(g, 5);
    Tape<float> t;
    Param<float> gp("g", {40});
    gp.value = g;
    Var<float> h = linear(t.input(x), t.param(W1), t.param(b1), Act::kSiLU);
    Var<float> y = rms_norm(linear(h, t.param(W2), Var<float>{}), t.param(gp));
    t.backward(mean(square(y)));
    for (Param<float>* p : {&W1, &b1, &W2, &gp})
      grads->insert(grads->end(), p->grad.data(), p->grad.data() + p->grad.numel());
  };
  std::vector<float> a, b;
  run(&a);
  run(&b);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), sizeof(float) * a.size()));
}

TEST(Determinism, NonGemmKernelsAreIndependentOfTheThreadCount) {
  // Tensors large enough for the OpenMP paths; no float GEMM involved (oneDNN's sgemm is the one
  // kernel whose rounding may depend on the thread count).
  auto run = [](int threads, std::vector<float>* out) {
    omp_set_num_threads(threads);
    Param<float> x("x", {64, 19, 128}), g("g", {128}), b("b", {128}), r("r", {128});
    randomize(x.value, 1);
    randomize(g.value, 2);
    randomize(b.value, 3);
    randomize(r.value, 4);
    Tape<float> t;
    Var<float> h = layer_norm(t.param(x), t.param(g), t.param(b));
    Var<float> a = attention(h, h, h, 4);
    Var<float> s = softmax(add_row(silu(a), t.param(r)));
    Var<float> n = rms_norm(mul(s, h), t.param(g));
    Var<float> loss = add(mean(square(gelu(n))), sum(mean(n, 1)));
    t.backward(loss);
    out->push_back(t.item(loss));
    for (Param<float>* p : {&x, &g, &b, &r})
      out->insert(out->end(), p->grad.data(), p->grad.data() + p->grad.numel());
  };
  const int saved = omp_get_max_threads();
  std::vector<float> one, two;
  run(1, &one);
  run(2, &two);
  omp_set_num_threads(saved);
  ASSERT_EQ(one.size(), two.size());
  EXPECT_EQ(0, std::memcmp(one.data(), two.data(), sizeof(float) * one.size()));
}

// A bias gradient over more rows than one chunk of the column sums (kColumnSumRows, here 4
// chunks, the last one partial): the sums of the upstream gradient's columns (in double), and
// in float the same bits at 1 and 2 threads (no GEMM reaches db: the loss is linear in y).
TEST(Determinism, BiasGradientOverManyRowsIsTheColumnSumAtAnyThreadCount) {
  const int64_t R = 900, in = 3, out = 70;
  {
    Param<double> x("x", {R, in}), W("W", {out, in}), b("b", {out}), c("c", {R, out});
    randomize(x, 1);
    randomize(W, 2);
    randomize(c, 3);
    Tape<double> t;
    t.backward(sum(mul(linear(t.param(x), t.param(W), t.param(b)), t.constant(c.value))));
    for (int64_t j = 0; j < out; ++j) {
      double want = 0;
      for (int64_t r = 0; r < R; ++r) want += c.value[r * out + j];
      EXPECT_NEAR(b.grad[j], want, 1e-12) << "column " << j;
    }
  }
  auto run = [&](int threads) {
    omp_set_num_threads(threads);
    Param<float> x("x", {R, in}), W("W", {out, in}), b("b", {out}), c("c", {R, out});
    randomize(x.value, 1);
    randomize(W.value, 2);
    randomize(c.value, 3);
    Tape<float> t;
    t.backward(sum(mul(linear(t.param(x), t.param(W), t.param(b)), t.constant(c.value))));
    return std::vector<float>(b.grad.data(), b.grad.data() + out);
  };
  const int saved = omp_get_max_threads();
  const std::vector<float> one = run(1), two = run(2);
  omp_set_num_threads(saved);
  EXPECT_EQ(0, std::memcmp(one.data(), two.data(), sizeof(float) * out));
}

// The recorder sees the three GEMMs of a linear layer's forward and backward with their shapes
// (the bench's GEMM floor replays them), and nothing once it is unset.
TEST(Gemm, RecorderSeesEveryFloatGemmOfALinearLayer) {
  const int64_t B = 6, in = 5, out = 3;
  Param<float> W("W", {out, in}), b("b", {out});
  for (int64_t e = 0; e < W.value.numel(); ++e) W.value[e] = 0.1f * float(e % 7) - 0.3f;
  std::vector<float> x(B * in, 0.5f);
  std::vector<GemmShape> rec;
  set_gemm_recorder(&rec);
  {
    Tape<float> t;
    Var<float> vx = t.input(x.data(), {B, in}, /*requires_grad=*/true);
    t.backward(sum(linear(vx, t.param(W), t.param(b))));
  }
  set_gemm_recorder(nullptr);
  ASSERT_EQ(rec.size(), 3u);
  double flops = 0;
  for (const GemmShape& g : rec) {
    flops += g.flops();
    EXPECT_FALSE(g.in_parallel);
  }
  EXPECT_DOUBLE_EQ(flops, 3 * 2.0 * B * in * out);
  // The forward, x W^T: (B, out) over in.
  EXPECT_EQ(rec[0].M, B);
  EXPECT_EQ(rec[0].N, out);
  EXPECT_EQ(rec[0].K, in);
  EXPECT_FALSE(rec[0].trans_a);
  EXPECT_TRUE(rec[0].trans_b);
  // The backward: the input gradient (B, in) over out and the weight gradient (out, in) over B,
  // in either order.
  bool dx = false, dw = false;
  for (int k = 1; k < 3; ++k) {
    dx = dx || (rec[k].M == B && rec[k].N == in && rec[k].K == out);
    dw = dw || (rec[k].M == out && rec[k].N == in && rec[k].K == B);
  }
  EXPECT_TRUE(dx && dw);
  // Unset: nothing more is recorded.
  const float a[4] = {1, 2, 3, 4};
  float c[4] = {};
  gemm<float>(false, false, 2, 2, 2, 1.f, a, 2, a, 2, 0.f, c, 2);
  EXPECT_EQ(rec.size(), 3u);
  EXPECT_FLOAT_EQ(c[0], 7.f);
}

}  // namespace
}  // namespace symflow::ad
