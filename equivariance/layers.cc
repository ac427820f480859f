#include "equivariance/layers.h"

#include <array>
#include <cmath>
#include <stdexcept>

#include "equivariance/irreps.h"

namespace symflow::eq {
namespace {

// x (..., n) -> (R, n).
template <class T>
ad::Var<T> rows_of(ad::Var<T> x, int64_t n, const std::string& who) {
  const ad::Shape& s = x.shape();
  if (s.rank < 1 || s[s.rank - 1] != n)
    throw std::invalid_argument(who + ": input shape " + s.str() + " must end in " +
                                std::to_string(n));
  return s.rank == 2 ? x : ad::reshape(x, ad::Shape{s.numel() / n, n});
}

// (R, n) -> (..., n) with the leading dims of `like`.
template <class T>
ad::Var<T> unrows(ad::Var<T> y, const ad::Shape& like) {
  if (like.rank == 2) return y;
  ad::Shape s = like;
  s.dim[s.rank - 1] = y.shape()[1];
  return ad::reshape(y, s);
}

}  // namespace

// ---- ELinear -------------------------------------------------------------------------------

template <class T>
ELinear<T>::ELinear(const Representation& in, const Representation& out, nn::Rng& rng,
                    ELinearOptions options)
    : in_(FourierBasis::of(in)), out_(FourierBasis::of(out)) {
  if (in.group() != out.group())
    throw std::invalid_argument("ELinear: '" + in.name() + "' and '" + out.name() +
                                "' belong to different groups");
  const auto& irs = irreps(in.group());
  for (size_t i = 0; i < irs.size(); ++i) {
    const int mi = in_->multiplicity(i), mo = out_->multiplicity(i);
    if (mi == 0 || mo == 0) continue;
    Block b{static_cast<int>(i), irs[i].dim(), irs[i].endo_dim, mi, mo, nullptr, {}};
    std::string name("w");  // (appended: GCC 12 raises a false -Wrestrict on "w" + to_string)
    name += std::to_string(i);
    if (b.d == 1 && b.e == 1) {
      b.coef = &this->add_param(name, ad::Shape{mo, mi});
    } else {
      b.coef = &this->add_param(name, ad::Shape{b.e, int64_t(mo) * mi});
      b.F.resize(size_t(b.e) * b.d * b.d);
      for (int l = 0; l < b.e; ++l)
        for (int r = 0; r < b.d; ++r)
          for (int s = 0; s < b.d; ++s)
            b.F[(size_t(l) * b.d + r) * b.d + s] = static_cast<T>(irs[i].endo_basis[l](r, s));
    }
    // Var(W' entry) = sum_l F_l(r,s)^2 Var(c) ~ (e / d^2) Var(c) = gain^2 / (3 fan_in).
    const double fan_in = double(b.d) * mi;
    const double var_c = options.gain * options.gain / (3.0 * fan_in) * b.d * b.d / b.e;
    const double a = options.zero_init ? 0.0 : std::sqrt(3.0 * var_c);
    nn::init_uniform(b.coef->value, -a, a, rng);
    blocks_.push_back(std::move(b));
  }
  if (options.bias && out_->multiplicity(0) > 0)
    bias_ = &this->add_param("bias", ad::Shape{out_->multiplicity(0)});
  // C2 with both irreps on both sides: two (m_out x m_in) blocks, the invariant one first and
  // starting at feature 0, the sign one right after it (the Fourier layout).
  c2_ = irs.size() == 2 && blocks_.size() == 2 && blocks_[0].irrep == 0 &&
        blocks_[1].irrep == 1 && blocks_[0].d == 1 && blocks_[0].e == 1 && blocks_[1].d == 1 &&
        blocks_[1].e == 1 && in_->offset(1) == blocks_[0].m_in &&
        out_->offset(1) == blocks_[0].m_out;
  who_ = "ELinear(" + in.name() + " -> " + out.name() + ")";
}

template <class T>
ad::Var<T> ELinear<T>::forward(ad::Var<T> x) const {
  if (c2_) return c2_forward(x, ad::Act::kNone);
  const ad::Shape shape = x.shape();
  ad::Var<T> rows = rows_of(x, in_->dim(), who_);
  ad::Tape<T>& tape = *x.tape;
  const int64_t R = rows.shape()[0];
  // Per-irrep outputs, at most one per irrep of the output: on the stack for groups of up to
  // kInline irreps (C2 has 2; no allocation per call), on the heap beyond. Nothing per call lives
  // in the module.
  constexpr int kInline = 16;
  std::array<ad::Var<T>, kInline> inline_outs;
  std::vector<ad::Var<T>> heap_outs;
  if (out_->num_irreps() > kInline) heap_outs.resize(size_t(out_->num_irreps()));
  ad::Var<T>* outs = heap_outs.empty() ? inline_outs.data() : heap_outs.data();
  int n_outs = 0;
  size_t bi = 0;
  for (int i = 0; i < out_->num_irreps(); ++i) {
    const int64_t width = int64_t(out_->irrep_dim(i)) * out_->multiplicity(i);
    if (width == 0) continue;
    ad::Var<T> y;
    if (bi < blocks_.size() && blocks_[bi].irrep == i) {
      const Block& b = blocks_[bi++];
      const int64_t in_w = int64_t(b.d) * b.m_in;
      ad::Var<T> xi = (in_w == in_->dim()) ? rows : ad::slice(rows, 1, in_->offset(i), in_w);
      ad::Var<T> W;
      ad::Var<T> C = tape.param(*b.coef);
      if (b.d == 1 && b.e == 1) {
        W = C;  // (m_out, m_in)
      } else {
        // W'[(r,a),(s,c)] = sum_l F_l(r,s) C_l(a,c): (F^T C) reshaped (d, d, m_out, m_in), axes
        // 1 and 2 swapped, flattened to (d m_out, d m_in).
        ad::Var<T> F = tape.constant(b.F.data(), ad::Shape{b.e, int64_t(b.d) * b.d});
        ad::Var<T> P = ad::matmul(F, C, true, false);
        P = ad::reshape(P, ad::Shape{b.d, b.d, b.m_out, b.m_in});
        W = ad::reshape(ad::transpose(P, 1, 2), ad::Shape{int64_t(b.d) * b.m_out, in_w});
      }
      y = ad::matmul(xi, W, false, true);  // (R, d m_out)
      if (i == 0 && bias_) y = ad::add_row(y, tape.param(*bias_));
    } else {
      y = tape.full(ad::Shape{R, width}, T(0));
      if (i == 0 && bias_) y = ad::add_row(y, tape.param(*bias_));
    }
    outs[n_outs++] = y;
  }
  ad::Var<T> y = n_outs == 1 ? outs[0] : ad::concat(std::span<const ad::Var<T>>(outs, n_outs), 1);
  return unrows(y, shape);
}

template <class T>
int64_t ELinear<T>::num_coefficients() const {
  int64_t n = 0;
  for (const Block& b : blocks_) n += b.coef->value.numel();
  return n;
}

template <class T>
int64_t ELinear<T>::num_bias() const {
  return bias_ ? bias_->value.numel() : 0;
}

template <class T>
int64_t ELinear<T>::macs_per_row() const {
  int64_t n = 0;
  for (const Block& b : blocks_) n += int64_t(b.d) * b.m_out * b.d * b.m_in;
  return n;
}

template <class T>
Eigen::MatrixXd ELinear<T>::fourier_weight() const {
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(out_->dim(), in_->dim());
  const auto& irs = irreps(in_->rep().group());
  for (const Block& b : blocks_) {
    const int oo = out_->offset(b.irrep), oi = in_->offset(b.irrep);
    for (int l = 0; l < b.e; ++l) {
      const Eigen::MatrixXd& F = irs[b.irrep].endo_basis[l];
      for (int r = 0; r < b.d; ++r)
        for (int s = 0; s < b.d; ++s)
          for (int a = 0; a < b.m_out; ++a)
            for (int c = 0; c < b.m_in; ++c) {
              const double coef =
                  (b.d == 1 && b.e == 1)
                      ? double(b.coef->value[int64_t(a) * b.m_in + c])
                      : double(
                            b.coef->value[int64_t(l) * b.m_out * b.m_in + int64_t(a) * b.m_in + c]);
              W(oo + r * b.m_out + a, oi + s * b.m_in + c) += F(r, s) * coef;
            }
    }
  }
  return W;
}

template <class T>
Eigen::MatrixXd ELinear<T>::weight_matrix() const {
  return out_->P() * fourier_weight() * in_->P().transpose();
}

template <class T>
Eigen::VectorXd ELinear<T>::bias_vector() const {
  Eigen::VectorXd bf = Eigen::VectorXd::Zero(out_->dim());
  if (bias_)
    for (int64_t k = 0; k < bias_->value.numel(); ++k) bf[k] = bias_->value[k];
  return out_->P() * bf;
}

template <class T>
ad::Var<T> ELinear<T>::forward_act(ad::Var<T> x, const EPointwise<T>& act) const {
  if (!c2_ || act.act() == ad::Act::kNone || &act.basis() != out_.get() ||
      !out_->is_c2_hadamard())
    return act.forward(forward(x));
  return c2_forward(x, act.act());
}

template <class T>
ad::Var<T> ELinear<T>::c2_forward(ad::Var<T> x, ad::Act act) const {
  ad::Var<T> rows = rows_of(x, in_->dim(), who_);
  ad::Tape<T>& tape = *x.tape;
  return unrows(ad::c2_linear(rows, tape.param(*blocks_[0].coef), tape.param(*blocks_[1].coef),
                              bias_ ? tape.param(*bias_) : ad::Var<T>{}, act),
                x.shape());
}

// ---- EPointwise ----------------------------------------------------------------------------

template <class T>
EPointwise<T>::EPointwise(const Representation& rep, ad::Act act)
    : basis_(FourierBasis::of(rep)), act_(act) {
  if (!rep.is_permutation())
    throw std::invalid_argument("EPointwise: a pointwise activation on '" + rep.name() +
                                "' would break equivariance; it is only allowed on permutation "
                                "representations (multiples of the regular representation)");
}

template <class T>
ad::Var<T> EPointwise<T>::forward(ad::Var<T> x) const {
  if (act_ == ad::Act::kNone) return x;
  if (basis_->is_regular_multiple()) return basis_->pointwise_in_regular_basis(x, act_);
  return basis_->to_fourier(ad::activation(basis_->from_fourier(x), act_));
}

// ---- ERMSNorm ------------------------------------------------------------------------------

template <class T>
ERMSNorm<T>::ERMSNorm(const Representation& rep, double eps)
    : basis_(FourierBasis::of(rep)), eps_(eps) {
  int copies = 0;
  for (int i = 0; i < basis_->num_irreps(); ++i) copies += basis_->multiplicity(i);
  weight_ = &this->add_param("weight", ad::Shape{copies});
  weight_->value.fill(T(1));
  int base = 0;
  for (int i = 0; i < basis_->num_irreps(); ++i) {
    const int M = basis_->multiplicity(i);
    for (int r = 0; r < basis_->irrep_dim(i); ++r)
      for (int a = 0; a < M; ++a) expand_.push_back(base + a);
    base += M;
  }
  ones_.assign(expand_.size(), 1);
}

template <class T>
ad::Var<T> ERMSNorm<T>::forward(ad::Var<T> x) const {
  ad::Tape<T>& tape = *x.tape;
  ad::Var<T> w = ad::reshape(tape.param(*weight_), ad::Shape{1, weight_->value.numel()});
  ad::Var<T> g =
      ad::gather_cols(w, std::span<const int32_t>(expand_), std::span<const int8_t>(ones_));
  return ad::rms_norm(x, ad::reshape(g, ad::Shape{int64_t(expand_.size())}), eps_);
}

// ---- EMLP ----------------------------------------------------------------------------------

template <class T>
EMLP<T>::EMLP(const Representation& in, const Representation& out, nn::Rng& rng, EMLPOptions o)
    : in_(in), out_(out) {
  if (o.layers < 1) throw std::invalid_argument("EMLP: layers must be >= 1");
  hidden_ = multiple(regular(in.group()), o.hidden_copies);
  ELinearOptions lo;
  lo.bias = o.bias;
  if (o.layers == 1) {
    layers_.push_back(std::make_unique<ELinear<T>>(in, out, rng, lo));
  } else {
    layers_.push_back(std::make_unique<ELinear<T>>(in, hidden_, rng, lo));
    for (int l = 0; l + 2 < o.layers; ++l)
      layers_.push_back(std::make_unique<ELinear<T>>(hidden_, hidden_, rng, lo));
    layers_.push_back(std::make_unique<ELinear<T>>(hidden_, out, rng, lo));
  }
  for (size_t l = 0; l < layers_.size(); ++l)
    this->add_module("layers." + std::to_string(l), layers_[l].get());
  act_ = std::make_unique<EPointwise<T>>(hidden_, o.act);
}

template <class T>
ad::Var<T> EMLP<T>::forward_fourier(ad::Var<T> h) const {
  for (size_t l = 0; l < layers_.size(); ++l) {
    h = l + 1 < layers_.size() ? layers_[l]->forward_act(h, *act_) : layers_[l]->forward(h);
  }
  return h;
}

template <class T>
ad::Var<T> EMLP<T>::forward(ad::Var<T> x) const {
  return layers_.back()->out_basis().from_fourier(
      forward_fourier(layers_.front()->in_basis().to_fourier(x)));
}

// ---- EMultiHeadAttention -------------------------------------------------------------------

template <class T>
EMultiHeadAttention<T>::EMultiHeadAttention(const Representation& rep, int heads, nn::Rng& rng)
    : heads_(heads) {
  auto basis = FourierBasis::of(rep);
  for (int i = 0; i < basis->num_irreps(); ++i)
    if (basis->multiplicity(i) % heads != 0)
      throw std::invalid_argument(
          "EMultiHeadAttention on '" + rep.name() + "': irrep " + std::to_string(i) + " has " +
          std::to_string(basis->multiplicity(i)) + " copies, not divisible by " +
          std::to_string(heads) + " heads (use regular^m with m divisible by the heads)");
  wq_ = std::make_unique<ELinear<T>>(rep, rep, rng);
  // No key bias: q . (k + b) shifts every score of a query by the same amount, which the
  // softmax ignores (its gradient would be identically zero).
  ELinearOptions no_bias;
  no_bias.bias = false;
  wk_ = std::make_unique<ELinear<T>>(rep, rep, rng, no_bias);
  wv_ = std::make_unique<ELinear<T>>(rep, rep, rng);
  wo_ = std::make_unique<ELinear<T>>(rep, rep, rng);
  this->add_module("wq", wq_.get());
  this->add_module("wk", wk_.get());
  this->add_module("wv", wv_.get());
  this->add_module("wo", wo_.get());
  // Head h holds copies [h M_i / H, (h + 1) M_i / H) of every irrep i, all components: a
  // sub-representation, so q_h . k_h is invariant.
  for (int h = 0; h < heads; ++h)
    for (int i = 0; i < basis->num_irreps(); ++i) {
      const int M = basis->multiplicity(i), per = M / heads;
      for (int r = 0; r < basis->irrep_dim(i); ++r)
        for (int a = h * per; a < (h + 1) * per; ++a)
          to_heads_.push_back(basis->offset(i) + r * M + a);
    }
  c2_ = wq_->is_c2_fused() && wk_->is_c2_fused() && wv_->is_c2_fused() &&
        wo_->is_c2_fused() && basis->multiplicity(0) == basis->multiplicity(1) &&
        wq_->bias_param() && !wk_->bias_param() && wv_->bias_param();
  from_heads_.assign(to_heads_.size(), 0);
  for (size_t k = 0; k < to_heads_.size(); ++k) from_heads_[to_heads_[k]] = static_cast<int32_t>(k);
  ones_.assign(to_heads_.size(), 1);
}

template <class T>
ad::Var<T> EMultiHeadAttention<T>::forward(ad::Var<T> x) const {
  if (x.shape().rank != 3)
    throw std::invalid_argument("EMultiHeadAttention: input must be (B, T, dim), got " +
                                x.shape().str());
  if (c2_) {
    // One GEMM per Fourier block for q, k and v: W0 = [Wq0; Wk0; Wv0], W1 likewise, bias
    // [bq | 0 | bv] (no key bias), so qkv = [q0 | k0 | v0 | q1 | k1 | v1], c2_attention's layout.
    ad::Tape<T>& tape = *x.tape;
    auto block = [&](const ELinear<T>& l, int b) { return tape.param(l.c2_block(b)); };
    ad::Var<T> W0 = ad::concat({block(*wq_, 0), block(*wk_, 0), block(*wv_, 0)}, 0);
    ad::Var<T> W1 = ad::concat({block(*wq_, 1), block(*wk_, 1), block(*wv_, 1)}, 0);
    const int64_t m = wq_->c2_block(0).value.shape()[0];
    ad::Var<T> b = ad::concat({tape.param(*wq_->bias_param()), tape.full(ad::Shape{m}, T(0)),
                               tape.param(*wv_->bias_param())},
                              0);
    return wo_->forward(ad::c2_attention(ad::c2_linear(x, W0, W1, b), heads_));
  }
  std::span<const int32_t> th(to_heads_), fh(from_heads_);
  std::span<const int8_t> ones(ones_);
  ad::Var<T> q = ad::gather_cols(wq_->forward(x), th, ones);
  ad::Var<T> k = ad::gather_cols(wk_->forward(x), th, ones);
  ad::Var<T> v = ad::gather_cols(wv_->forward(x), th, ones);
  ad::Var<T> a = ad::attention(q, k, v, heads_);
  return wo_->forward(ad::gather_cols(a, fh, ones));
}

// ---- ETransformerEncoder -------------------------------------------------------------------

template <class T>
ETransformerEncoder<T>::ETransformerEncoder(const Representation& in, const Representation& out,
                                            nn::Rng& rng, ETransformerOptions o)
    : opt_(o), in_(in), out_(out) {
  hidden_ = multiple(regular(in.group()), o.hidden_copies);
  wide_ = multiple(regular(in.group()), o.hidden_copies * o.mlp_ratio);
  embed_ = std::make_unique<ELinear<T>>(in, hidden_, rng);
  this->add_module("embed", embed_.get());
  if (o.cond_dim > 0) {
    cond_ = std::make_unique<ELinear<T>>(trivial(in.group(), o.cond_dim), hidden_, rng);
    this->add_module("cond", cond_.get());
  }
  auto hb = FourierBasis::of(hidden_);
  if (o.tokens > 0) {
    pos_ = &this->add_param("pos", ad::Shape{o.tokens, hb->multiplicity(0)});
    nn::init_normal(pos_->value, 0.0, 0.02, rng);
  }
  layers_.resize(o.layers);
  for (int l = 0; l < o.layers; ++l) {
    Layer& L = layers_[l];
    L.norm1 = std::make_unique<ERMSNorm<T>>(hidden_);
    L.attn = std::make_unique<EMultiHeadAttention<T>>(hidden_, o.heads, rng);
    L.norm2 = std::make_unique<ERMSNorm<T>>(hidden_);
    L.fc1 = std::make_unique<ELinear<T>>(hidden_, wide_, rng);
    L.fc2 = std::make_unique<ELinear<T>>(wide_, hidden_, rng);
    const std::string p = "layers." + std::to_string(l) + ".";
    this->add_module(p + "norm1", L.norm1.get());
    this->add_module(p + "attn", L.attn.get());
    this->add_module(p + "norm2", L.norm2.get());
    this->add_module(p + "fc1", L.fc1.get());
    this->add_module(p + "fc2", L.fc2.get());
  }
  final_norm_ = std::make_unique<ERMSNorm<T>>(hidden_);
  head_ = std::make_unique<ELinear<T>>(hidden_, out, rng);
  this->add_module("final_norm", final_norm_.get());
  this->add_module("head", head_.get());
  act_ = std::make_unique<EPointwise<T>>(wide_, o.act);
}

template <class T>
ad::Var<T> ETransformerEncoder<T>::forward(ad::Var<T> x, ad::Var<T> cond) const {
  if (x.shape().rank != 3 || x.shape()[2] != in_.dim())
    throw std::invalid_argument("ETransformerEncoder: tokens must be (B, T, " +
                                std::to_string(in_.dim()) + "), got " + x.shape().str());
  ad::Tape<T>& tape = *x.tape;
  const int64_t B = x.shape()[0], Tn = x.shape()[1];
  const int64_t n = hidden_.dim();
  ad::Var<T> h = embed_->forward(embed_->in_basis().to_fourier(x));  // (B, T, n) Fourier
  if (pos_) {
    if (Tn > opt_.tokens)
      throw std::invalid_argument("ETransformerEncoder: " + std::to_string(Tn) +
                                  " tokens, positional embedding has " +
                                  std::to_string(opt_.tokens));
    const int64_t m0 = pos_->value.shape()[1];
    // The trivial irrep's features are the first m0 of the Fourier layout.
    ad::Var<T> p = ad::slice(tape.param(*pos_), 0, 0, Tn);
    ad::Var<T> pf = ad::concat({p, tape.full(ad::Shape{Tn, n - m0}, T(0))}, 1);
    // (B, T, n) seen as (B, T n) plus the row (T n), as nn::LearnedPositionalEmbedding (one pass;
    // repeat + add made a (B, T, n) copy first).
    h = ad::reshape(ad::add_row(ad::reshape(h, ad::Shape{B, Tn * n}),
                                ad::reshape(pf, ad::Shape{Tn * n})),
                    ad::Shape{B, Tn, n});
  }
  if (cond_) {
    if (!cond.valid() || cond.shape().rank != 2 || cond.shape()[0] != B ||
        cond.shape()[1] != opt_.cond_dim)
      throw std::invalid_argument("ETransformerEncoder: cond must be (" + std::to_string(B) + ", " +
                                  std::to_string(opt_.cond_dim) + ")");
    // Invariant features: only the trivial block of h receives them.
    h = ad::add(h, ad::repeat(cond_->forward(cond_->in_basis().to_fourier(cond)), 1, Tn));
  }
  for (const Layer& L : layers_) {
    h = ad::add(h, L.attn->forward(L.norm1->forward(h)));
    h = ad::add(h, L.fc2->forward(L.fc1->forward_act(L.norm2->forward(h), *act_)));
  }
  ad::Var<T> y = head_->forward(final_norm_->forward(h));
  return head_->out_basis().from_fourier(y);
}

template class ELinear<float>;
template class ELinear<double>;
template class EPointwise<float>;
template class EPointwise<double>;
template class ERMSNorm<float>;
template class ERMSNorm<double>;
template class EMLP<float>;
template class EMLP<double>;
template class EMultiHeadAttention<float>;
template class EMultiHeadAttention<double>;
template class ETransformerEncoder<float>;
template class ETransformerEncoder<double>;

// ---- Basis fingerprints -------------------------------------------------------------------

template <class T>
std::string ELinear<T>::basis_fingerprint() const {
  Fingerprint f;
  f.add("symflow-elinear-basis-v1").add(in_->fingerprint()).add(out_->fingerprint());
  const auto& irs = irreps(in_->rep().group());
  for (const Block& b : blocks_) {
    f.add(b.irrep).add(b.d).add(b.e).add(b.m_in).add(b.m_out);
    for (const Eigen::MatrixXd& F : irs[b.irrep].endo_basis)
      for (Eigen::Index k = 0; k < F.size(); ++k)
        f.add_quantized(F.data()[k], kBasisFingerprintQuantum);
  }
  return f.hex();
}
template std::string ELinear<float>::basis_fingerprint() const;
template std::string ELinear<double>::basis_fingerprint() const;

}  // namespace symflow::eq
