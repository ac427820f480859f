// Equivariant layers. Every layer acts on features in Fourier coordinates (fourier.h) of its
// representations, where equivariant maps are block diagonal over irreps; whole networks (EMLP,
// ETransformerEncoder) take and return tensors in the task's original coordinates and change
// basis only at their input and output.
//
//   ELinear      W = sum_k c_k B_k over the isotypic commutant basis (the coefficients c_k are the
//                parameters, one free matrix per irrep and endomorphism element), bias only on the
//                invariant (trivial-irrep) features. For regular features of C2 this is two
//                (n/2 x n/2) GEMMs instead of one (n x n): half the FLOPs of nn::Linear.
//   EPointwise   an activation applied in the regular (permutation) basis: from_fourier, act,
//                to_fourier. Only permutation representations allow this; anything else throws.
//   ERMSNorm     x / rms(x) (the rms is invariant) times a learnable scale shared by the d_i
//                components of each irrep copy.
//   EMLP         rho_in -> regular^m -> ... -> rho_out with EPointwise activations.
//   EMultiHeadAttention  q, k, v, o are ELinears; each head holds whole irrep copies, so every
//                score q_h . k_h is invariant. For regular features of C2, q, k and v are one
//                ad::c2_linear (the three layers' blocks stacked) and ad::c2_attention reads the
//                heads from its two Fourier blocks in place.
//   ETransformerEncoder  pre-norm encoder on tokens (B, T, dim rho_in); learned positional
//                embedding and an optional conditioning vector (e.g. a time embedding) enter
//                through the invariant subspace only.
//
// Example (the C2 velocity network of a task with signed-permutation reflections):
//   auto G = eq::c2();
//   auto obs = eq::signed_permutation(G, {task.obs_reflection}, "obs");
//   auto act = eq::signed_permutation(G, {task.act_reflection}, "act");
//   auto in = eq::direct_sum(obs, eq::trivial(G, 32));   // + 32 invariant time features
//   nn::Rng rng(0);
//   eq::EMLP<float> net(in, act, rng, {.hidden_copies = 128, .layers = 3});
//   ad::Var<float> v = net.forward(tape.input(xbuf.data(), {B, in.dim()}));   // (B, act.dim())
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "equivariance/fourier.h"
#include "nn/init.h"
#include "nn/module.h"

namespace symflow::eq {

template <class T>
class EPointwise;

struct ELinearOptions {
  bool bias = true;   // invariant bias on the trivial-irrep features of the output (if any)
  double gain = 1.0;  // weight entries have variance gain^2 / (3 fan_in), fan_in per irrep block
  bool zero_init = false;  // all coefficients zero (residual output layers)
};

// Fourier coordinates of `in` -> Fourier coordinates of `out`; x (..., in.dim()).
template <class T>
class ELinear : public nn::UnaryModule<T> {
 public:
  ELinear(const Representation& in, const Representation& out, nn::Rng& rng,
          ELinearOptions options = {});
  ad::Var<T> forward(ad::Var<T> x) const override;
  // act.forward(forward(x)), as one op (ad::c2_linear) when the group is C2 and act acts on
  // this layer's output basis in the Hadamard form (FourierBasis::is_c2_hadamard).
  ad::Var<T> forward_act(ad::Var<T> x, const EPointwise<T>& act) const;
  // Whether forward runs as one ad::c2_linear (C2, both irreps in the input and the output).
  bool is_c2_fused() const { return c2_; }
  // For a C2-fused layer: the invariant (block 0) and sign (block 1) blocks' coefficients
  // (m_out, m_in), and the bias (nullptr without one); ops that stack several layers' weights
  // read them (EMultiHeadAttention's q, k, v as one c2_linear).
  const ad::Param<T>& c2_block(int block) const { return *blocks_[size_t(block)].coef; }
  const ad::Param<T>* bias_param() const { return bias_; }

  const FourierBasis& in_basis() const { return *in_; }
  const FourierBasis& out_basis() const { return *out_; }
  // The number of coefficients (= commutant_dimension(in, out)) and of bias entries.
  int64_t num_coefficients() const;
  int64_t num_bias() const;
  // The effective weight and bias in the ORIGINAL coordinates: y = x W^T + b (W out x in).
  Eigen::MatrixXd weight_matrix() const;
  Eigen::VectorXd bias_vector() const;
  // Adds the FLOPs of one forward row (multiply-adds of the block GEMMs).
  int64_t macs_per_row() const;

 private:
  struct Block {
    int irrep;
    int d, e, m_in, m_out;
    ad::Param<T>* coef;  // (m_out, m_in) if d == e == 1, else (e, m_out * m_in)
    std::vector<T> F;    // (e, d * d): F[l, r d + s] = F_l(r, s)
  };
  std::shared_ptr<const FourierBasis> in_, out_;
  std::vector<Block> blocks_;              // irreps present in both
  ad::Param<T>* bias_ = nullptr;           // (M_0 of out)
  bool c2_ = false;                        // see is_c2_fused()
  ad::Var<T> c2_forward(ad::Var<T> x, ad::Act act) const;  // the one ad::c2_linear op
  std::string who_;                        // for error messages
  Eigen::MatrixXd fourier_weight() const;  // out.dim x in.dim in Fourier coordinates

 public:
  // 16 hex digits identifying what turns the coefficients into a function: the fingerprints of
  // in_basis() and out_basis() and every block's irrep, sizes and endomorphism basis (rounded to
  // kBasisFingerprintQuantum). Checkpoints store it (equivariance/basis_fingerprint.h).
  std::string basis_fingerprint() const;
};

// A pointwise activation on Fourier features of a permutation representation.
template <class T>
class EPointwise : public nn::UnaryModule<T> {
 public:
  EPointwise(const Representation& rep, ad::Act act);
  ad::Var<T> forward(ad::Var<T> x) const override;
  ad::Act act() const { return act_; }
  const FourierBasis& basis() const { return *basis_; }

 private:
  std::shared_ptr<const FourierBasis> basis_;
  ad::Act act_;
};

template <class T>
class ERMSNorm : public nn::UnaryModule<T> {
 public:
  explicit ERMSNorm(const Representation& rep, double eps = 1e-6);
  ad::Var<T> forward(ad::Var<T> x) const override;
  ad::Param<T>& weight() { return *weight_; }  // one scale per irrep copy, starts at 1

 private:
  std::shared_ptr<const FourierBasis> basis_;
  double eps_;
  ad::Param<T>* weight_;
  std::vector<int32_t> expand_;  // feature -> irrep copy
  std::vector<int8_t> ones_;
};

struct EMLPOptions {
  int hidden_copies = 64;  // hidden representation regular^hidden_copies (width copies * |G|)
  int layers = 3;  // ELinear layers (>= 1): in -> hidden, (layers - 2) hidden -> hidden, -> out
  ad::Act act = ad::Act::kSiLU;
  bool bias = true;
};

// Original coordinates of rho_in (..., in.dim()) -> original coordinates of rho_out.
template <class T>
class EMLP : public nn::UnaryModule<T> {
 public:
  EMLP(const Representation& in, const Representation& out, nn::Rng& rng, EMLPOptions options = {});
  ad::Var<T> forward(ad::Var<T> x) const override;
  // Fourier coordinates in and out (for composing with other equivariant layers).
  ad::Var<T> forward_fourier(ad::Var<T> xf) const;
  const Representation& hidden() const { return hidden_; }

 private:
  Representation in_, out_, hidden_;
  std::vector<std::unique_ptr<ELinear<T>>> layers_;
  std::unique_ptr<EPointwise<T>> act_;
};

// x (B, T, dim) in Fourier coordinates of rep -> same. rep must be regular^m with m divisible
// by heads.
template <class T>
class EMultiHeadAttention : public nn::UnaryModule<T> {
 public:
  EMultiHeadAttention(const Representation& rep, int heads, nn::Rng& rng);
  ad::Var<T> forward(ad::Var<T> x) const override;

 private:
  int heads_;
  bool c2_ = false;  // regular^m of C2: the stacked c2_linear and ad::c2_attention
  std::unique_ptr<ELinear<T>> wq_, wk_, wv_, wo_;
  std::vector<int32_t> to_heads_, from_heads_;
  std::vector<int8_t> ones_;
};

struct ETransformerOptions {
  int hidden_copies = 32;  // model representation regular^hidden_copies
  int layers = 2;
  int heads = 4;      // must divide hidden_copies
  int mlp_ratio = 4;  // MLP hidden = regular^(mlp_ratio * hidden_copies)
  int tokens = 0;     // > 0: learned positional embedding for this many tokens (invariant)
  int cond_dim = 0;   // > 0: an invariant conditioning vector (B, cond_dim) added to every token
  ad::Act act = ad::Act::kGELU;
};

// Pre-norm encoder: tokens (B, T, in.dim()) in original coordinates, every token transforming by
// rho_in, -> (B, T, out.dim()) in original coordinates of rho_out.
template <class T>
class ETransformerEncoder : public nn::Module<T> {
 public:
  ETransformerEncoder(const Representation& in, const Representation& out, nn::Rng& rng,
                      ETransformerOptions options = {});
  // cond: (B, cond_dim) invariant features, or an invalid Var{} when cond_dim == 0.
  ad::Var<T> forward(ad::Var<T> x, ad::Var<T> cond = {}) const;
  const Representation& hidden() const { return hidden_; }

 private:
  struct Layer {
    std::unique_ptr<ERMSNorm<T>> norm1, norm2;
    std::unique_ptr<EMultiHeadAttention<T>> attn;
    std::unique_ptr<ELinear<T>> fc1, fc2;
  };
  ETransformerOptions opt_;
  Representation in_, out_, hidden_, wide_;
  std::unique_ptr<ELinear<T>> embed_, cond_, head_;
  std::unique_ptr<ERMSNorm<T>> final_norm_;
  std::unique_ptr<EPointwise<T>> act_;
  std::vector<Layer> layers_;
  ad::Param<T>* pos_ = nullptr;  // (tokens, M_0): invariant positional embedding
};

}  // namespace symflow::eq
