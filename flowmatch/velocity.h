// Velocity fields v(a, x, k) of conditional flow matching.
//
// Every field maps a batch of
//   obs  (B, H * d_obs)     the normalised observation history, oldest first
//   a    (B, T_p * d_act)   the noisy normalised action chunk a_k
//   k    (B)                the flow time in [0, 1] (0 = noise, 1 = data)
// to the velocity (B, T_p * d_act). The representation of g_r on obs is H copies of the task's
// observation signed permutation, on a chunk T_p copies of the action one; k is invariant.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "autodiff/ops.h"
#include "equivariance/signed_perm.h"
#include "flowmatch/config.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace symflow::fm {

// forward() is const (the model/workspace split of nn::Module): a trained field is shared
// read-only by every Policy and evaluation thread; per-call buffers live on the caller's tape.
class VelocityField : public nn::Module<float> {
 public:
  virtual ad::Var<float> forward(ad::Var<float> obs, ad::Var<float> a, ad::Var<float> k) const = 0;
};

// The representation on a stacked vector: `copies` blocks of `p` (block i maps to block i).
eq::SignedPerm tile_signed_perm(const eq::SignedPerm& p, int copies);

// MLP velocity. Concatenation: [obs, a, emb(k)] -> MLP(width x depth) -> v.
// FiLM: a -> Linear -> depth x (Linear, act, h * (1 + gamma) + beta) -> Linear -> v, where
// (gamma, beta) = Linear_l([obs, emb(k)]) per hidden layer (zero-initialised, so FiLM starts as
// the identity modulation).
class MLPVelocity : public VelocityField {
 public:
  MLPVelocity(int obs_size, int chunk_size, const TrainConfig& c, nn::Rng& rng);
  ad::Var<float> forward(ad::Var<float> obs, ad::Var<float> a, ad::Var<float> k) const override;

 private:
  ad::Var<float> raw_forward(ad::Var<float> obs, ad::Var<float> a, ad::Var<float> k) const;
  bool film_;
  bool clean_;  // output = "clean": the MLP predicts the clean chunk (see TrainConfig::output)
  ad::Act act_;
  nn::SinusoidalTimeEmbedding<float> temb_;
  std::unique_ptr<nn::MLP<float>> mlp_;          // concatenation mode
  std::unique_ptr<nn::Linear<float>> in_, out_;  // FiLM mode
  std::vector<std::unique_ptr<nn::Linear<float>>> hidden_, film_layers_;
};

// The C2 average of an inner field f: v(a, x, k) = 1/2 (f(a, x, k) + g f(g a, g x, k)).
// For an involution g applied as a signed permutation this is exactly equivariant in floating
// point: g v(a, x, k) and v(g a, g x, k) add the same two numbers in the other order.
// One inner forward on the stacked batch [x; g x] (2B rows).
class SymmetrizedVelocity : public VelocityField {
 public:
  SymmetrizedVelocity(std::unique_ptr<VelocityField> inner, eq::SignedPerm obs_rep,
                      eq::SignedPerm chunk_rep);
  ad::Var<float> forward(ad::Var<float> obs, ad::Var<float> a, ad::Var<float> k) const override;

 private:
  std::unique_ptr<VelocityField> inner_;
  std::vector<int32_t> obs_perm_, chunk_perm_;
  std::vector<int8_t> obs_sign_, chunk_sign_;
};

// The network a config asks for: MLP (or transformer, by arch) for baseline/symaug/equivreg, the
// equivariant field for equivnet (equivnet_arch: average of the MLP / transformer, emlp,
// etransformer). obs_rep / chunk_rep are the stacked representations (H and T_p copies).
std::unique_ptr<VelocityField> make_velocity_field(const TrainConfig& c, int obs_size,
                                                   int chunk_size, const eq::SignedPerm& obs_rep,
                                                   const eq::SignedPerm& chunk_rep, nn::Rng& rng);

// equivnet with equivnet_arch "emlp": [obs, a, emb(k)] -> eq::EMLP with input representation
// obs_rep + chunk_rep + trivial and output chunk_rep (hidden regular^(width/2), depth + 1 layers).
std::unique_ptr<VelocityField> make_emlp_velocity(const TrainConfig& c, int chunk_size,
                                                  const eq::SignedPerm& obs_rep,
                                                  const eq::SignedPerm& chunk_rep, nn::Rng& rng);

// arch "transformer" (flowmatch/velocity_transformer.cc, token layout in docs/flowmatch.md):
// H observation tokens, T_p action tokens and one time token, every token the vector
// [obs slot (d_obs), action slot (d_act), type one-hot (3), time embedding (time_dim)].
// TransformerVelocity: nn::TransformerEncoder (tf_width, tf_layers, heads) over the tokens, the
// action tokens' outputs projected to d_act each. Used for baseline/symaug/equivreg and, inside
// SymmetrizedVelocity, for equivnet with equivnet_arch "average".
std::unique_ptr<VelocityField> make_transformer_velocity(const TrainConfig& c, int obs_size,
                                                         int chunk_size, nn::Rng& rng);
// ETransformerVelocity (equivnet with equivnet_arch "etransformer"): the same tokens through
// eq::ETransformerEncoder, every token transforming by obs_rep(1 step) + act_rep(1 step) +
// trivial, output act_rep(1 step) per action token. obs_rep / chunk_rep are the stacked
// representations (H and T_p tiles of one step's, as tile_signed_perm makes them).
std::unique_ptr<VelocityField> make_etransformer_velocity(const TrainConfig& c, int obs_size,
                                                          int chunk_size,
                                                          const eq::SignedPerm& obs_rep,
                                                          const eq::SignedPerm& chunk_rep,
                                                          nn::Rng& rng);

// TrainConfig::output = "clean": the network's output a1_hat (B, C) is the predicted clean chunk
// and the velocity is v = (a1_hat - a_k) / max(1 - k, 0.05), one positive scalar per row, so an
// equivariant a1_hat gives an equivariant v. The (B) factors are a constant in the tape's arena
// (per call, so concurrent callers with their own tapes never share them).
ad::Var<float> clean_to_velocity(ad::Var<float> a1_hat, ad::Var<float> a, ad::Var<float> k);

// Applies a signed permutation to every row of x (..., D) on the tape.
ad::Var<float> apply_rep(ad::Var<float> x, const eq::SignedPerm& p);

// equivreg's consistency term mean((g v - vg)^2) of the velocities v = v(a, x, k) and
// vg = v(g a, g x, k) (B, C), g the chunk's representation. With stop_grad no gradient flows
// into v (TrainConfig::equivreg_stop_grad).
ad::Var<float> consistency_loss(ad::Var<float> v, ad::Var<float> vg, const eq::SignedPerm& g,
                                bool stop_grad);

}  // namespace symflow::fm
