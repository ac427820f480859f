// The transformer velocity fields (TrainConfig::arch == "transformer").
//
// Token layout (shared by the plain and the equivariant field). With d_obs = obs_size / H,
// d_act = chunk_size / T_p and E = time_dim, every token is one vector of
//   D = d_obs + d_act + 3 + E   entries: [obs slot | action slot | type one-hot | time slot]
// and the sequence is N = H + T_p + 1 tokens:
//   H observation tokens  [x_t,  0,   (1,0,0), 0     ]   t = oldest .. newest
//   T_p action tokens     [0,    a_j, (0,1,0), 0     ]   j = 0 .. T_p - 1 (the noisy chunk)
//   1 time token          [0,    0,   (0,0,1), emb(k)]
// The reflection acts on every token by the same block-diagonal signed permutation
// rho_tok = obs_rep(1 step) + act_rep(1 step) + trivial(3 + E): the zero slots stay zero and the
// type and time parts are invariant, so "g acts on (obs, a)" and "g acts on every token" are the
// same map. An encoder equivariant for tokens that all transform by rho_tok (with invariant
// positional embeddings) is therefore exactly equivariant as a velocity field; the output of the
// T_p action tokens, projected to d_act each (representation act_rep), is the chunk's velocity.
//
// For the plain field the shared input projection of this layout is the usual per-type
// projection: W [x, 0, e_type, 0] + b = W_obs x + (W e_type + b), i.e. one Linear per token type
// plus a learned type embedding, so nothing is lost by zero-padding (only a few multiply-adds).
#include <algorithm>
#include <array>
#include <stdexcept>
#include <string>

#include "equivariance/group.h"
#include "equivariance/layers.h"
#include "equivariance/representation.h"
#include "flowmatch/velocity.h"
#include "nn/transformer.h"

namespace symflow::fm {
namespace {

// The sizes of the token layout, checked once at construction.
struct TokenLayout {
  int H = 0, Tp = 0, d_obs = 0, d_act = 0, time_dim = 0;
  int dim() const { return d_obs + d_act + 3 + time_dim; }  // D
  int tokens() const { return H + Tp + 1; }                 // N
};

TokenLayout make_layout(const TrainConfig& c, int obs_size, int chunk_size) {
  TokenLayout L;
  L.H = c.obs_horizon;
  L.Tp = c.pred_horizon;
  L.time_dim = c.time_dim;
  if (L.H < 1 || L.Tp < 1 || obs_size % L.H != 0 || chunk_size % L.Tp != 0)
    throw std::invalid_argument("transformer velocity: obs_size " + std::to_string(obs_size) +
                                " / obs_horizon " + std::to_string(L.H) + " and chunk_size " +
                                std::to_string(chunk_size) + " / pred_horizon " +
                                std::to_string(L.Tp) + " must divide exactly");
  L.d_obs = obs_size / L.H;
  L.d_act = chunk_size / L.Tp;
  return L;
}

// (B, n, width) constant, zero except column `hot` (if >= 0), which is 1.
ad::Var<float> one_hot_block(ad::Tape<float>& tape, int64_t B, int64_t n, int64_t width,
                             int64_t hot) {
  if (hot < 0) return tape.full(ad::Shape{B, n, width}, 0.0f);
  // A fixed array, not a vector: a batch-1 control step allocates nothing (policy_alloc_test).
  std::array<ad::Var<float>, 3> parts;
  size_t count = 0;
  if (hot > 0) parts[count++] = tape.full(ad::Shape{B, n, hot}, 0.0f);
  parts[count++] = tape.full(ad::Shape{B, n, 1}, 1.0f);
  if (width - hot - 1 > 0) parts[count++] = tape.full(ad::Shape{B, n, width - hot - 1}, 0.0f);
  return count == 1 ? parts[0]
                    : ad::concat(std::span<const ad::Var<float>>(parts.data(), count), 2);
}

// obs (B, H d_obs), a (B, T_p d_act), emb (B, E) -> tokens (B, N, D) in the layout above.
ad::Var<float> make_tokens(const TokenLayout& L, ad::Var<float> obs, ad::Var<float> a,
                           ad::Var<float> emb) {
  ad::Tape<float>& tape = *obs.tape;
  const int64_t B = obs.shape()[0];
  if (obs.shape().rank != 2 || obs.shape()[1] != int64_t(L.H) * L.d_obs || a.shape().rank != 2 ||
      a.shape()[0] != B || a.shape()[1] != int64_t(L.Tp) * L.d_act)
    throw std::invalid_argument(
        "transformer velocity: expected obs (B, " + std::to_string(L.H * L.d_obs) + ") and a (B, " +
        std::to_string(L.Tp * L.d_act) + "), got " + obs.shape().str() + " and " + a.shape().str());
  const int64_t rest_obs = L.d_act + 3 + L.time_dim;  // after the obs slot
  ad::Var<float> obs_tok = ad::concat({ad::reshape(obs, ad::Shape{B, L.H, L.d_obs}),
                                       one_hot_block(tape, B, L.H, rest_obs, L.d_act)},
                                      2);
  ad::Var<float> act_tok = ad::concat(
      {tape.full(ad::Shape{B, L.Tp, L.d_obs}, 0.0f), ad::reshape(a, ad::Shape{B, L.Tp, L.d_act}),
       one_hot_block(tape, B, L.Tp, 3 + L.time_dim, 1)},
      2);
  ad::Var<float> time_tok =
      ad::concat({one_hot_block(tape, B, 1, L.d_obs + L.d_act + 3, L.d_obs + L.d_act + 2),
                  ad::reshape(emb, ad::Shape{B, 1, L.time_dim})},
                 2);
  return ad::concat({obs_tok, act_tok, time_tok}, 1);  // (B, N, D)
}

// The action tokens' outputs y (B, N, d_act) -> the chunk (B, T_p d_act).
ad::Var<float> chunk_of(const TokenLayout& L, ad::Var<float> y) {
  const int64_t B = y.shape()[0];
  return ad::reshape(ad::slice(y, 1, L.H, L.Tp), ad::Shape{B, int64_t(L.Tp) * L.d_act});
}

// The plain transformer: tokens -> Linear(D, width) + learned positions -> pre-norm encoder
// (RMSNorm, GELU MLP of 4 width, final norm) -> Linear(width, d_act) on the action tokens.
// RMSNorm and tanh-GELU as in eq::ETransformerEncoder, so the two differ only by the constraint.
class TransformerVelocity : public VelocityField {
 public:
  TransformerVelocity(int obs_size, int chunk_size, const TrainConfig& c, nn::Rng& rng)
      : L_(make_layout(c, obs_size, chunk_size)),
        clean_(c.output == "clean"),
        temb_(c.time_dim, nn::SinusoidalOptions{.scale = c.time_scale}),
        embed_(L_.dim(), c.tf_width, rng),
        pos_(L_.tokens(), c.tf_width, rng),
        encoder_(nn::TransformerOptions{.d_model = c.tf_width,
                                        .heads = c.heads,
                                        .ffn = 4 * int64_t(c.tf_width),
                                        .ffn_act = ad::Act::kGELU,
                                        .norm = nn::NormLayer::kRMSNorm,
                                        .layers = c.tf_layers,
                                        .final_norm = true},
                 rng),
        head_(c.tf_width, L_.d_act, rng) {
    add_module("time_embedding", &temb_);
    add_module("embed", &embed_);
    add_module("pos", &pos_);
    add_module("encoder", &encoder_);
    add_module("head", &head_);
  }

  ad::Var<float> forward(ad::Var<float> obs, ad::Var<float> a, ad::Var<float> k) const override {
    ad::Var<float> x = make_tokens(L_, obs, a, temb_.forward(k));          // (B, N, D)
    ad::Var<float> h = encoder_.forward(pos_.forward(embed_.forward(x)));  // (B, N, width)
    ad::Var<float> out = chunk_of(L_, head_.forward(h));                   // (B, T_p d_act)
    return clean_ ? clean_to_velocity(out, a, k) : out;
  }

 private:
  TokenLayout L_;
  bool clean_;
  nn::SinusoidalTimeEmbedding<float> temb_;
  nn::Linear<float> embed_;
  nn::LearnedPositionalEmbedding<float> pos_;
  nn::TransformerEncoder<float> encoder_;
  nn::Linear<float> head_;
};

// The single-step representation of a stacked one (`copies` tiles, see tile_signed_perm): its
// first block, after checking that tiling it gives the stacked one back.
eq::SignedPerm single_step(const eq::SignedPerm& stacked, int copies, const char* what) {
  if (copies < 1 || stacked.size() % copies != 0)
    throw std::invalid_argument(std::string("etransformer velocity: ") + what + " size " +
                                std::to_string(stacked.size()) + " is not a multiple of " +
                                std::to_string(copies));
  const int n = stacked.size() / copies;
  eq::SignedPerm p;
  p.perm.assign(stacked.perm.begin(), stacked.perm.begin() + n);
  p.sign.assign(stacked.sign.begin(), stacked.sign.begin() + n);
  p.validate(std::string("etransformer velocity: single-step ") + what);
  const eq::SignedPerm t = tile_signed_perm(p, copies);
  if (t.perm != stacked.perm || t.sign != stacked.sign)
    throw std::invalid_argument(std::string("etransformer velocity: the ") + what +
                                " representation is not " + std::to_string(copies) +
                                " copies of one step's, so the steps cannot be tokens");
  return p;
}

// The equivariant transformer: the same tokens through eq::ETransformerEncoder with input
// representation rho_tok and output act_rep (one step), hidden regular^(tf_width / 2) (the same
// feature width as the plain one), invariant learned positions.
class ETransformerVelocity : public VelocityField {
 public:
  ETransformerVelocity(int obs_size, int chunk_size, const TrainConfig& c,
                       const eq::SignedPerm& obs_rep, const eq::SignedPerm& chunk_rep, nn::Rng& rng)
      : L_(make_layout(c, obs_size, chunk_size)),
        clean_(c.output == "clean"),
        temb_(c.time_dim, nn::SinusoidalOptions{.scale = c.time_scale}) {
    if (obs_rep.size() != obs_size || chunk_rep.size() != chunk_size)
      throw std::invalid_argument(
          "etransformer velocity: representation sizes " + std::to_string(obs_rep.size()) + ", " +
          std::to_string(chunk_rep.size()) + " differ from obs_size " + std::to_string(obs_size) +
          ", chunk_size " + std::to_string(chunk_size));
    eq::GroupPtr G = eq::c2();
    eq::Representation obs1 =
        eq::signed_permutation(G, {single_step(obs_rep, L_.H, "obs")}, "obs_step");
    eq::Representation act1 =
        eq::signed_permutation(G, {single_step(chunk_rep, L_.Tp, "chunk")}, "action_step");
    eq::Representation tok = eq::direct_sum({obs1, act1, eq::trivial(G, 3 + L_.time_dim)});
    net_ = std::make_unique<eq::ETransformerEncoder<float>>(
        tok, act1, rng,
        eq::ETransformerOptions{.hidden_copies = c.tf_width / 2,
                                .layers = c.tf_layers,
                                .heads = c.heads,
                                .mlp_ratio = 4,
                                .tokens = L_.tokens(),
                                .cond_dim = 0,
                                .act = ad::Act::kGELU});
    add_module("time_embedding", &temb_);
    add_module("etransformer", net_.get());
  }

  ad::Var<float> forward(ad::Var<float> obs, ad::Var<float> a, ad::Var<float> k) const override {
    ad::Var<float> x = make_tokens(L_, obs, a, temb_.forward(k));  // (B, N, D)
    ad::Var<float> out = chunk_of(L_, net_->forward(x));           // (B, T_p d_act)
    return clean_ ? clean_to_velocity(out, a, k) : out;
  }

 private:
  TokenLayout L_;
  bool clean_;
  nn::SinusoidalTimeEmbedding<float> temb_;
  std::unique_ptr<eq::ETransformerEncoder<float>> net_;
};

}  // namespace

std::unique_ptr<VelocityField> make_transformer_velocity(const TrainConfig& c, int obs_size,
                                                         int chunk_size, nn::Rng& rng) {
  return std::make_unique<TransformerVelocity>(obs_size, chunk_size, c, rng);
}

std::unique_ptr<VelocityField> make_etransformer_velocity(const TrainConfig& c, int obs_size,
                                                          int chunk_size,
                                                          const eq::SignedPerm& obs_rep,
                                                          const eq::SignedPerm& chunk_rep,
                                                          nn::Rng& rng) {
  return std::make_unique<ETransformerVelocity>(obs_size, chunk_size, c, obs_rep, chunk_rep, rng);
}

}  // namespace symflow::fm
