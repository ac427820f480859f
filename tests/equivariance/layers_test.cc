// Equivariant layers: f(rho_in(g) x) = rho_out(g) f(x) for every layer and whole networks, on
// C2, C3, D4, K4 and S3, over all group elements; a non-equivariant layer fails the same test;
// gradient checks in double.
#include "equivariance/layers.h"

#include <gtest/gtest.h>

#include <functional>

#include "autodiff/gradcheck.h"
#include "common/rng.h"
#include "equivariance/check.h"
#include "equivariance/commutant.h"
#include "equivariance/irreps.h"
#include "equivariance/rep_parser.h"
#include "nn/layers.h"

namespace symflow::eq {
namespace {

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

double max_abs(const RowMat& M) {
  double m = 0;
  for (Eigen::Index i = 0; i < M.size(); ++i) m = std::max(m, std::abs(M.data()[i]));
  return m;
}

RowMat random_rows(int rows, int n, uint64_t seed) {
  symflow::Rng rng(seed);
  RowMat X(rows, n);
  for (Eigen::Index i = 0; i < X.size(); ++i) X.data()[i] = symflow::standard_normal(rng);
  return X;
}

// Rows transform as x -> rho(g) x, i.e. X -> X rho(g)^T. Works for (R, n) and, row by row, for
// token batches flattened to rows.
RowMat act_rows(const Representation& rho, int g, const RowMat& X) {
  return X * rho.matrix(g).transpose();
}

template <class T>
using Net = std::function<ad::Var<T>(ad::Tape<T>&, ad::Var<T>)>;

template <class T>
RowMat run(const Net<T>& f, const RowMat& X, ad::Shape shape) {
  ad::Tape<T> tape;
  tape.set_grad_enabled(false);
  std::vector<T> buf(X.size());
  for (Eigen::Index i = 0; i < X.size(); ++i) buf[i] = static_cast<T>(X.data()[i]);
  ad::Var<T> y = f(tape, tape.input(buf.data(), shape));
  const int64_t n = y.shape()[y.shape().rank - 1];
  RowMat Y(y.numel() / n, n);
  for (int64_t i = 0; i < y.numel(); ++i) Y.data()[i] = static_cast<double>(y.value()[i]);
  return Y;
}

// max over g of |f(rho_in(g) x) - rho_out(g) f(x)|, relative to max |f(x)| if `relative`.
template <class T>
double equivariance_error(const Net<T>& f, const Representation& in, const Representation& out,
                          const RowMat& X, ad::Shape shape, bool relative = false) {
  RowMat Y = run<T>(f, X, shape);
  double err = 0;
  for (int g = 0; g < in.group()->order(); ++g) {
    RowMat Yg = run<T>(f, act_rows(in, g, X), shape);
    err = std::max(err, max_abs(Yg - act_rows(out, g, Y)));
  }
  EXPECT_GT(max_abs(Y), 1e-3) << "output is (nearly) zero: the test would be vacuous";
  return relative ? err / max_abs(Y) : err;
}

struct Case {
  const char* group;
  const char* in;
  const char* out;
};
const std::vector<Case> kCases = {
    {"C2", "sign^3+trivial^2+regular", "sign+regular^2"},
    {"C3", "defining+trivial", "irrep1+defining"},
    {"D4", "defining+irrep2+irrep4", "irrep4^2+trivial"},
    {"K4", "defining+irrep3", "irrep1+irrep2+defining"},
    {"S3", "defining+irrep1+irrep2", "irrep2+defining"},
};

TEST(ELinear, EquivariantAndInTheCommutantSpan) {
  for (const auto& c : kCases) {
    SCOPED_TRACE(std::string(c.group) + ": " + c.in + " -> " + c.out);
    auto G = group_by_name(c.group);
    auto in = parse_representation(G, c.in), out = parse_representation(G, c.out);
    nn::Rng rng(1);
    ELinear<double> lin(in, out, rng);
    EXPECT_EQ(lin.num_coefficients(), commutant_dimension(in, out));
    EXPECT_EQ(lin.num_bias(), irrep_multiplicities(out)[0]);
    // The effective W lies in the commutant: its projection onto the basis is itself.
    Eigen::MatrixXd W = lin.weight_matrix();
    EXPECT_GT(W.norm(), 0.1);
    EXPECT_LT(equivariance_residual(in, out, W), 1e-12);
    EXPECT_LT((group_average(in, out, W) - W).cwiseAbs().maxCoeff(), 1e-12);
    // Invariant bias.
    Eigen::VectorXd b = lin.bias_vector();
    for (int g = 0; g < G->order(); ++g)
      EXPECT_LT((out.matrix(g) * b - b).cwiseAbs().maxCoeff(), 1e-12);
    auto fin = FourierBasis::of(in), fout = FourierBasis::of(out);
    Net<double> f = [&](ad::Tape<double>&, ad::Var<double> x) {
      return fout->from_fourier(lin.forward(fin->to_fourier(x)));
    };
    RowMat X = random_rows(5, in.dim(), 2);
    EXPECT_LT(equivariance_error<double>(f, in, out, X, {5, in.dim()}), 1e-12);
    // The forward pass computes exactly x W^T + b.
    RowMat Y = run<double>(f, X, {5, in.dim()});
    RowMat Yd = (X * W.transpose()).rowwise() + b.transpose();
    EXPECT_LT((Y - Yd).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(FourierBasis, RegularMultipleIsBlockDiagonalAndStructured) {
  for (const char* gname : {"C2", "C3", "D4", "S3"}) {
    auto G = group_by_name(gname);
    auto rho = multiple(regular(G), 3);
    auto fb = FourierBasis::of(rho);
    ASSERT_TRUE(fb->is_regular_multiple());
    const int n = rho.dim();
    EXPECT_LT(
        (fb->P().transpose() * fb->P() - Eigen::MatrixXd::Identity(n, n)).cwiseAbs().maxCoeff(),
        1e-12);
    // In Fourier coordinates rho(g) has no entries outside the irrep blocks.
    for (int g = 0; g < G->order(); ++g) {
      Eigen::MatrixXd F = fb->fourier_matrix(g);
      for (int i = 0; i < fb->num_irreps(); ++i) {
        const int o = fb->offset(i), w = fb->irrep_dim(i) * fb->multiplicity(i);
        F.block(o, o, w, w).setZero();
      }
      EXPECT_LT(F.cwiseAbs().maxCoeff(), 1e-12) << gname;
    }
    // The structured to/from_fourier equal multiplication by P.
    RowMat X = random_rows(4, n, 3);
    Net<double> to = [&](ad::Tape<double>&, ad::Var<double> x) { return fb->to_fourier(x); };
    EXPECT_LT((run<double>(to, X, {4, n}) - X * fb->P()).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(EPointwise, OnlyOnPermutationRepresentations) {
  auto G = c2();
  EXPECT_THROW(EPointwise<double>(multiple(sign(G), 4), ad::Act::kSiLU), std::invalid_argument);
  EXPECT_NO_THROW(EPointwise<double>(multiple(regular(G), 4), ad::Act::kSiLU));
}

TEST(Layers, HiddenLayersEquivariantOnEveryGroup) {
  for (const char* gname : {"C2", "C3", "D4", "K4", "S3"}) {
    SCOPED_TRACE(gname);
    auto G = group_by_name(gname);
    auto hid = multiple(regular(G), 4);
    auto fb = FourierBasis::of(hid);
    EPointwise<double> act(hid, ad::Act::kGELU);
    ERMSNorm<double> norm(hid);
    nn::Rng rng(4);
    for (int64_t k = 0; k < norm.weight().value.numel(); ++k)
      norm.weight().value[k] = 0.5 + nn::uniform01(rng);
    RowMat X = random_rows(3, hid.dim(), 5);
    Net<double> fa = [&](ad::Tape<double>&, ad::Var<double> x) {
      return fb->from_fourier(act.forward(fb->to_fourier(x)));
    };
    Net<double> fn = [&](ad::Tape<double>&, ad::Var<double> x) {
      return fb->from_fourier(norm.forward(fb->to_fourier(x)));
    };
    EXPECT_LT(equivariance_error<double>(fa, hid, hid, X, {3, hid.dim()}), 1e-12);
    EXPECT_LT(equivariance_error<double>(fn, hid, hid, X, {3, hid.dim()}), 1e-12);
    // A pointwise activation applied in Fourier coordinates (the mistake EPointwise avoids) is
    // not equivariant: for C2 it maps odd (sign-irrep) features to non-odd ones.
    Net<double> wrong = [&](ad::Tape<double>&, ad::Var<double> x) {
      return fb->from_fourier(ad::gelu(fb->to_fourier(x)));
    };
    EXPECT_GT(equivariance_error<double>(wrong, hid, hid, X, {3, hid.dim()}), 1e-3);
  }
}

TEST(EMLP, EquivariantDoubleAndFloat) {
  for (const auto& c : kCases) {
    SCOPED_TRACE(std::string(c.group) + ": " + c.in + " -> " + c.out);
    auto G = group_by_name(c.group);
    auto in = parse_representation(G, c.in), out = parse_representation(G, c.out);
    nn::Rng rng(6), rngf(6);
    EMLP<double> net(in, out, rng, {.hidden_copies = 4, .layers = 3});
    EMLP<float> netf(in, out, rngf, {.hidden_copies = 4, .layers = 3});
    RowMat X = random_rows(6, in.dim(), 7);
    Net<double> f = [&](ad::Tape<double>&, ad::Var<double> x) { return net.forward(x); };
    Net<float> ff = [&](ad::Tape<float>&, ad::Var<float> x) { return netf.forward(x); };
    EXPECT_LT(equivariance_error<double>(f, in, out, X, {6, in.dim()}), 1e-12);
    EXPECT_LT(equivariance_error<float>(ff, in, out, X, {6, in.dim()}, true), 1e-5);
  }
}

TEST(EMLP, NonEquivariantLayerFailsTheSameTest) {
  auto G = c2();
  auto in = parse_representation(G, "sign^3+trivial^2+regular");
  auto out = parse_representation(G, "sign+regular^2");
  nn::Rng rng(8);
  EMLP<double> a(in, out, rng, {.hidden_copies = 4, .layers = 1});
  nn::Linear<double> bad(out.dim(), out.dim(), rng);  // a dense layer: not equivariant
  Net<double> f = [&](ad::Tape<double>&, ad::Var<double> x) { return bad.forward(a.forward(x)); };
  RowMat X = random_rows(6, in.dim(), 9);
  EXPECT_GT(equivariance_error<double>(f, in, out, X, {6, in.dim()}), 1e-2);
}

TEST(C2SignedPerm, TaskLikeEMLP) {
  // A bimanual-style reflection: swap left (0..3) and right (4..7) blocks, negate lateral entries.
  auto G = c2();
  SignedPerm obs = SignedPerm::identity(10), act = SignedPerm::identity(6);
  for (int i = 0; i < 4; ++i) {
    obs.perm[i] = i + 4;
    obs.perm[i + 4] = i;
  }
  obs.sign[1] = obs.sign[5] = -1;
  obs.sign[8] = -1;  // a lateral base coordinate
  act.perm = {3, 4, 5, 0, 1, 2};
  act.sign = {1, -1, 1, 1, -1, 1};
  auto ro = signed_permutation(G, {obs}, "obs");
  auto ra = signed_permutation(G, {act}, "act");
  auto in = direct_sum(ro, trivial(G, 4));  // + invariant time features
  nn::Rng rng(10);
  EMLP<double> net(in, ra, rng, {.hidden_copies = 8, .layers = 3});
  RowMat X = random_rows(5, in.dim(), 11);
  Net<double> f = [&](ad::Tape<double>&, ad::Var<double> x) { return net.forward(x); };
  EXPECT_LT(equivariance_error<double>(f, in, ra, X, {5, in.dim()}), 1e-12);
}

TEST(ETransformer, EquivariantDoubleAndFloat) {
  for (const char* gname : {"C2", "C3", "D4", "K4", "S3"}) {
    SCOPED_TRACE(gname);
    auto G = group_by_name(gname);
    auto in = parse_representation(G, "defining+trivial");
    auto out = parse_representation(G, "defining");
    ETransformerOptions o{
        .hidden_copies = 2, .layers = 1, .heads = 2, .mlp_ratio = 2, .tokens = 3, .cond_dim = 0};
    nn::Rng rng(12), rngf(12);
    ETransformerEncoder<double> net(in, out, rng, o);
    ETransformerEncoder<float> netf(in, out, rngf, o);
    const int B = 2, T = 3;
    RowMat X = random_rows(B * T, in.dim(), 13);
    Net<double> f = [&](ad::Tape<double>&, ad::Var<double> x) { return net.forward(x); };
    Net<float> ff = [&](ad::Tape<float>&, ad::Var<float> x) { return netf.forward(x); };
    EXPECT_LT(equivariance_error<double>(f, in, out, X, {B, T, in.dim()}), 1e-12);
    EXPECT_LT(equivariance_error<float>(ff, in, out, X, {B, T, in.dim()}, true), 1e-5);
  }
}

TEST(ETransformer, InvariantConditioningKeepsEquivariance) {
  auto G = c2();
  auto in = parse_representation(G, "regular^2+sign");
  auto out = parse_representation(G, "sign+regular");
  nn::Rng rng(14);
  ETransformerEncoder<double> net(
      in, out, rng,
      {.hidden_copies = 4, .layers = 2, .heads = 2, .mlp_ratio = 2, .tokens = 4, .cond_dim = 3});
  std::vector<double> cond = {0.3, -1.2, 0.7, 0.1, 0.5, -0.4};
  Net<double> f = [&](ad::Tape<double>& t, ad::Var<double> x) {
    return net.forward(x, t.input(cond.data(), {2, 3}));
  };
  RowMat X = random_rows(2 * 4, in.dim(), 15);
  EXPECT_LT(equivariance_error<double>(f, in, out, X, {2, 4, in.dim()}), 1e-12);
}

TEST(EquivarianceCheck, PublicUtilityAgreesAndDetectsViolations) {
  auto G = dihedral(4);
  auto in = parse_representation(G, "defining+irrep4"),
       out = parse_representation(G, "irrep4+trivial");
  nn::Rng rng(30);
  EMLP<double> net(in, out, rng, {.hidden_copies = 2, .layers = 2});
  auto f = [&](const RowMatrix& X) {
    Net<double> g = [&](ad::Tape<double>&, ad::Var<double> x) { return net.forward(x); };
    return run<double>(g, X, {X.rows(), X.cols()});
  };
  RowMatrix X = random_rows(4, in.dim(), 31);
  EXPECT_LT(equivariance_error(f, in, out, X).max_abs, 1e-12);
  // Adding a fixed non-invariant offset breaks equivariance.
  auto broken = [&](const RowMatrix& X2) {
    RowMatrix Y = f(X2);
    Y.col(0).array() += 0.5;
    return Y;
  };
  EquivarianceError e = equivariance_error(broken, in, out, X);
  EXPECT_GT(e.max_abs, 0.1);
  EXPECT_NE(e.worst_element, 0);
}

// ---- Gradient checks -------------------------------------------------------------------------

void expect_gradcheck(nn::Module<double>& m, const ad::LossFn& loss) {
  auto params = m.parameters();
  ASSERT_FALSE(params.empty());
  ad::GradCheckOptions opt;
  opt.max_entries_per_param = 12;
  ad::GradCheckResult r =
      ad::gradcheck(loss, std::vector<ad::Param<double>*>(params.begin(), params.end()), opt);
  std::string zero;
  for (size_t k = 0; k < params.size(); ++k)
    if (!r.param_nonzero[k]) zero += params[k]->name + " ";
  EXPECT_TRUE(r.passed()) << r.summary() << "\nzero-gradient parameters: " << zero;
  EXPECT_TRUE(r.any_nonzero);
}

// Gradient check of an encoder on 2 sequences of 3 tokens with a 2-dim conditioning vector.
void gradcheck_encoder(ETransformerEncoder<double>& tr, int in_dim, uint64_t seed) {
  RowMat X = random_rows(6, in_dim, seed);
  std::vector<double> cond = {0.2, -0.3, 0.9, 0.4};
  expect_gradcheck(tr, [&](ad::Tape<double>& t) {
    return ad::sum(
        ad::square(tr.forward(t.input(X.data(), {2, 3, in_dim}), t.input(cond.data(), {2, 2}))));
  });
}

TEST(GradCheck, ELinearAllIrrepTypes) {
  for (const auto& c : kCases) {
    SCOPED_TRACE(c.group);
    auto G = group_by_name(c.group);
    auto in = parse_representation(G, c.in), out = parse_representation(G, c.out);
    nn::Rng rng(16);
    ELinear<double> lin(in, out, rng);
    lin.parameters();
    for (auto* p : lin.parameters()) ad::randomize(*p, 17);
    RowMat X = random_rows(3, in.dim(), 18);
    expect_gradcheck(lin, [&](ad::Tape<double>& t) {
      return ad::sum(ad::square(lin.forward(t.input(X.data(), {3, in.dim()}))));
    });
  }
}

TEST(GradCheck, NormAndMLPAndTransformer) {
  auto G = dihedral(3);
  // Every irrep in the input, so every block of every layer gets a non-zero gradient.
  auto in = parse_representation(G, "regular+trivial");
  auto out = parse_representation(G, "irrep2+trivial");
  nn::Rng rng(19);
  {
    auto hid = multiple(regular(G), 2);
    ERMSNorm<double> norm(hid);
    for (auto* p : norm.parameters()) ad::randomize(*p, 20, 0.5, 1.5);
    RowMat X = random_rows(3, hid.dim(), 21);
    RowMat Wt = random_rows(3, hid.dim(), 22);
    expect_gradcheck(norm, [&](ad::Tape<double>& t) {
      return ad::sum(ad::mul(norm.forward(t.input(X.data(), {3, hid.dim()})),
                             t.constant(Wt.data(), {3, hid.dim()})));
    });
  }
  {
    EMLP<double> mlp(in, out, rng, {.hidden_copies = 2, .layers = 3});
    RowMat X = random_rows(3, in.dim(), 23);
    expect_gradcheck(mlp, [&](ad::Tape<double>& t) {
      return ad::sum(ad::square(mlp.forward(t.input(X.data(), {3, in.dim()}))));
    });
  }
  {
    ETransformerEncoder<double> tr(
        in, out, rng,
        {.hidden_copies = 2, .layers = 1, .heads = 2, .mlp_ratio = 2, .tokens = 3, .cond_dim = 2});
    gradcheck_encoder(tr, in.dim(), 24);
  }
}

}  // namespace
}  // namespace symflow::eq

namespace symflow::eq {
namespace {

TEST(GradCheck, PointwiseInputGradientAndAttention) {
  auto G = dihedral(3);
  auto hid = multiple(regular(G), 2);
  // EPointwise has no parameters: check the gradient with respect to its input (held in a Param).
  {
    EPointwise<double> act(hid, ad::Act::kTanh);
    ad::Param<double> x("x", {3, hid.dim()});
    ad::randomize(x, 40);
    RowMat Wt = random_rows(3, hid.dim(), 41);
    ad::GradCheckResult r = ad::gradcheck(
        [&](ad::Tape<double>& t) {
          return ad::sum(ad::mul(act.forward(t.param(x)), t.constant(Wt.data(), {3, hid.dim()})));
        },
        {&x});
    EXPECT_TRUE(r.passed()) << r.summary();
  }
  {
    nn::Rng rng(42);
    EMultiHeadAttention<double> attn(hid, 2, rng);
    RowMat X = random_rows(2 * 3, hid.dim(), 43);
    expect_gradcheck(attn, [&](ad::Tape<double>& t) {
      return ad::sum(ad::square(attn.forward(t.input(X.data(), {2, 3, hid.dim()}))));
    });
  }
}

}  // namespace
}  // namespace symflow::eq

namespace symflow::eq {
namespace {

// Number of c2_linear ops with an activation on the tape (the fused ELinear + EPointwise).
template <class T>
int fused_activations(const ad::Tape<T>& t) {
  int n = 0;
  for (int32_t i = 0; i < t.size(); ++i)
    n += t.node(i).op == ad::Op::kC2Linear && t.node(i).act != ad::Act::kNone;
  return n;
}

TEST(ELinear, C2FusedActivationEqualsELinearThenEPointwise) {
  auto G = c2();
  auto in = parse_representation(G, "sign^3+trivial^2+regular");
  auto hid = multiple(regular(G), 5);
  ASSERT_TRUE(FourierBasis::of(hid)->is_c2_hadamard());
  EXPECT_FALSE(FourierBasis::of(multiple(regular(dihedral(3)), 2))->is_c2_hadamard());
  nn::Rng rng(50);
  ELinear<double> lin(in, hid, rng);
  ASSERT_TRUE(lin.is_c2_fused());
  for (auto* p : lin.parameters()) ad::randomize(*p, 51);
  auto fin = FourierBasis::of(in);
  RowMat X = random_rows(4, in.dim(), 52);
  for (ad::Act a : {ad::Act::kSiLU, ad::Act::kGELU, ad::Act::kTanh, ad::Act::kReLU}) {
    SCOPED_TRACE(ad::act_name(a));
    EPointwise<double> act(hid, a);
    ad::Tape<double> t;
    ad::Var<double> xf = fin->to_fourier(t.input(X.data(), {4, in.dim()}));
    ad::Var<double> fused = lin.forward_act(xf, act);
    EXPECT_EQ(fused_activations(t), 1);
    // The unfused path: the ELinear's output, then the mix / act / mix of EPointwise.
    ad::Var<double> ref = FourierBasis::of(hid)->pointwise_in_regular_basis(lin.forward(xf), a);
    double err = 0, mag = 0;
    for (int64_t e = 0; e < ref.numel(); ++e) {
      err = std::max(err, std::abs(fused.value()[e] - ref.value()[e]));
      mag = std::max(mag, std::abs(ref.value()[e]));
    }
    EXPECT_LT(err, 1e-12);
    EXPECT_GT(mag, 1e-2);
  }
  // An activation on another basis is not fused (and stays correct).
  auto hid2 = multiple(regular(G), 6);
  ELinear<double> lin2(in, hid2, rng);
  EPointwise<double> other(multiple(regular(G), 5), ad::Act::kSiLU);
  ad::Tape<double> t;
  ad::Var<double> xf = fin->to_fourier(t.input(X.data(), {4, in.dim()}));
  EXPECT_THROW(lin2.forward_act(xf, other), std::invalid_argument);
  EXPECT_EQ(fused_activations(t), 0);
}

TEST(GradCheck, C2FusedEMLPAndETransformer) {
  // The C2 networks take the fused c2_linear path in every hidden layer.
  auto G = c2();
  auto in = parse_representation(G, "sign^2+trivial^2+regular");
  auto out = parse_representation(G, "sign+regular");
  nn::Rng rng(53);
  {
    EMLP<double> mlp(in, out, rng, {.hidden_copies = 3, .layers = 3, .act = ad::Act::kGELU});
    RowMat X = random_rows(3, in.dim(), 54);
    ad::Tape<double> t;
    mlp.forward(t.input(X.data(), {3, in.dim()}));
    EXPECT_EQ(fused_activations(t), 2);
    expect_gradcheck(mlp, [&](ad::Tape<double>& t) {
      return ad::sum(ad::square(mlp.forward(t.input(X.data(), {3, in.dim()}))));
    });
    Net<double> f = [&](ad::Tape<double>&, ad::Var<double> x) { return mlp.forward(x); };
    EXPECT_LT(equivariance_error<double>(f, in, out, X, {3, in.dim()}), 1e-12);
  }
  {
    ETransformerEncoder<double> tr(
        in, out, rng,
        {.hidden_copies = 2, .layers = 2, .heads = 2, .mlp_ratio = 2, .tokens = 3, .cond_dim = 2});
    RowMat X = random_rows(6, in.dim(), 55);
    std::vector<double> cond = {0.2, -0.3, 0.9, 0.4};
    ad::Tape<double> t;
    tr.forward(t.input(X.data(), {2, 3, in.dim()}), t.input(cond.data(), {2, 2}));
    EXPECT_EQ(fused_activations(t), 2);
    gradcheck_encoder(tr, in.dim(), 55);
  }
}

}  // namespace
}  // namespace symflow::eq

namespace symflow::eq {
namespace {

TEST(FourierBasis, PairwiseChangeOfBasisEqualsTheDenseOneWithItsGradient) {
  // A bimanual-style C2 reflection (swapped pairs, negated entries, fixed entries) plus
  // invariant features takes the pairwise path; D3's defining representation (columns of P
  // with three non-zeros) keeps the dense one. Both must compute x P and x P^T.
  auto G = c2();
  SignedPerm s = SignedPerm::identity(7);
  s.perm = {3, 4, 2, 0, 1, 5, 6};
  s.sign = {1, -1, -1, 1, -1, 1, -1};
  Representation c2rep = direct_sum({signed_permutation(G, {s}, "arms"), trivial(G, 2)});
  Representation d3rep = parse_representation(dihedral(3), "defining+trivial");
  ASSERT_TRUE(FourierBasis::of(c2rep)->is_pairwise());
  for (const Representation* rep : {&c2rep, &d3rep}) {
    auto fb = FourierBasis::of(*rep);
    SCOPED_TRACE(rep->name() + (fb->is_pairwise() ? " (pairwise)" : " (dense)"));
    const int n = rep->dim();
    RowMat X = random_rows(4, n, 60);
    RowMat Yd = X * fb->P(), Zd = X * fb->P().transpose();
    Net<double> to = [&](ad::Tape<double>&, ad::Var<double> x) { return fb->to_fourier(x); };
    Net<double> from = [&](ad::Tape<double>&, ad::Var<double> x) { return fb->from_fourier(x); };
    EXPECT_LT(max_abs(run<double>(to, X, {4, n}) - Yd), 1e-14);
    EXPECT_LT(max_abs(run<double>(from, X, {4, n}) - Zd), 1e-14);
    Net<float> tof = [&](ad::Tape<float>&, ad::Var<float> x) { return fb->to_fourier(x); };
    EXPECT_LT(max_abs(run<float>(tof, X, {4, n}) - Yd), 1e-5);
    // Input gradients (the Fourier changes have no parameters).
    ad::Param<double> x("x", {2, 2, n});
    ad::randomize(x, 61);
    RowMat Wt = random_rows(4, n, 62);
    for (bool inverse : {false, true}) {
      ad::GradCheckResult r = ad::gradcheck(
          [&](ad::Tape<double>& t) {
            ad::Var<double> y = inverse ? fb->from_fourier(t.param(x)) : fb->to_fourier(t.param(x));
            return ad::sum(ad::mul(y, t.constant(Wt.data(), {2, 2, n})));
          },
          {&x});
      EXPECT_TRUE(r.passed()) << (inverse ? "from_fourier: " : "to_fourier: ") << r.summary();
    }
  }
}

}  // namespace
}  // namespace symflow::eq

namespace symflow::eq {
namespace {

TEST(EMultiHeadAttention, C2StackedQKVEqualsSeparateLayersAndGathersAndIsEquivariant) {
  // regular^16 of C2 with 2 heads: head size 16, the kernels that read the heads from the two
  // Fourier blocks in place (the other C2 tests have head size 2, the copying kernels).
  auto G = c2();
  auto hid = multiple(regular(G), 16);
  auto fb = FourierBasis::of(hid);
  const int n = hid.dim(), B = 2, T = 5, H = 2;
  nn::Rng rng(70);
  EMultiHeadAttention<double> attn(hid, H, rng);
  ELinear<double> wq(hid, hid, rng), wk(hid, hid, rng, {.bias = false}), wv(hid, hid, rng),
      wo(hid, hid, rng);
  // The separate layers get the attention's parameters (random biases too).
  auto mine = attn.named_parameters();
  std::vector<std::pair<std::string, ad::Param<double>*>> theirs;
  for (auto [name, l] : {std::pair{"wq.", &wq}, {"wk.", &wk}, {"wv.", &wv}, {"wo.", &wo}})
    for (auto& [pn, p] : l->named_parameters()) theirs.emplace_back(name + pn, p);
  ASSERT_EQ(mine.size(), theirs.size());
  for (size_t k = 0; k < mine.size(); ++k) {
    ASSERT_EQ(mine[k].first, theirs[k].first);
    ad::randomize(*mine[k].second, 71 + k);
    theirs[k].second->value = mine[k].second->value;
  }
  RowMat X = random_rows(B * T, n, 72);
  ad::Tape<double> t;
  ad::Var<double> x = t.input(X.data(), {B, T, n});
  ad::Var<double> got = attn.forward(x);
  int gathers = 0, c2_attentions = 0;
  for (int32_t i = 0; i < t.size(); ++i) {
    gathers += t.node(i).op == ad::Op::kGatherCols;
    c2_attentions += t.node(i).op == ad::Op::kC2Attention;
  }
  EXPECT_EQ(gathers, 0);
  EXPECT_EQ(c2_attentions, 1);
  // Head h: copies [8 h, 8 h + 8) of the trivial block, then the same of the sign block.
  std::vector<int32_t> to_heads, from_heads(static_cast<size_t>(n));
  for (int h = 0; h < H; ++h)
    for (int blk = 0; blk < 2; ++blk)
      for (int a = 0; a < 8; ++a) to_heads.push_back(blk * 16 + h * 8 + a);
  for (int k = 0; k < n; ++k) from_heads[size_t(to_heads[size_t(k)])] = k;
  std::vector<int8_t> ones(size_t(n), 1);
  auto heads = [&](ad::Var<double> y) { return ad::gather_cols(y, to_heads, ones); };
  ad::Var<double> a = ad::attention(heads(wq.forward(x)), heads(wk.forward(x)),
                                    heads(wv.forward(x)), H);
  ad::Var<double> want = wo.forward(ad::gather_cols(a, from_heads, ones));
  double err = 0, mag = 0;
  for (int64_t e = 0; e < want.numel(); ++e) {
    err = std::max(err, std::abs(got.value()[e] - want.value()[e]));
    mag = std::max(mag, std::abs(want.value()[e]));
  }
  EXPECT_LT(err, 1e-12);
  EXPECT_GT(mag, 1e-2);
  // Equivariant in the original coordinates, on every group element.
  Net<double> f = [&](ad::Tape<double>&, ad::Var<double> xo) {
    return fb->from_fourier(attn.forward(fb->to_fourier(xo)));
  };
  EXPECT_LT(equivariance_error<double>(f, hid, hid, X, {B, T, n}), 1e-12);
  expect_gradcheck(attn, [&](ad::Tape<double>& t) {
    return ad::sum(ad::square(attn.forward(t.input(X.data(), {B, T, n}))));
  });
}

}  // namespace
}  // namespace symflow::eq
