// Multi-head attention and the pre-norm transformer encoder.
//
// MultiHeadAttention: q = x Wq^T + bq, k = c Wk^T + bk, v = c Wv^T + bv (c = x for
// self-attention), softmax(q k^T / sqrt(d_head)) v per head (the fused ad::attention op), then
// the output projection Wo. Sub-modules "wq", "wk", "wv", "wo" (Linear d_model -> d_model).
//
// TransformerEncoderLayer (pre-norm, as PyTorch's norm_first=True):
//   x = x + attn(norm1(x))
//   x = x + linear2(act(linear1(norm2(x))))
// Sub-modules "norm1", "attn", "norm2", "linear1" (d_model -> ffn), "linear2" (ffn -> d_model).
//
// TransformerEncoder: "blocks.0", "blocks.1", ... and, optionally, a final norm "norm".
// All take x (B, T, d_model) and return (B, T, d_model).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "nn/layers.h"

namespace symflow::nn {

template <class T>
class MultiHeadAttention : public UnaryModule<T> {
 public:
  // d_model must be a multiple of heads. Projections are Xavier-uniform with zero bias (as
  // PyTorch's nn.MultiheadAttention).
  MultiHeadAttention(int64_t d_model, int heads, Rng& rng);
  // Self-attention: x (B, T, d_model) -> (B, T, d_model).
  ad::Var<T> forward(ad::Var<T> x) const override;
  // Cross-attention: queries from x (B, Tq, d_model), keys and values from context
  // (B, Tk, d_model) -> (B, Tq, d_model).
  ad::Var<T> forward(ad::Var<T> x, ad::Var<T> context) const;
  // With an additive mask (Tq, Tk) or (B, Tq, Tk) on the scores (a constant).
  ad::Var<T> forward(ad::Var<T> x, ad::Var<T> context, ad::Var<T> additive_mask) const;

  int heads() const { return heads_; }
  int64_t d_model() const { return d_model_; }
  Linear<T>& wq() { return wq_; }
  Linear<T>& wk() { return wk_; }
  Linear<T>& wv() { return wv_; }
  Linear<T>& wo() { return wo_; }

 private:
  int64_t d_model_;
  int heads_;
  Linear<T> wq_, wk_, wv_, wo_;
};

struct TransformerOptions {
  int64_t d_model = 128;                 // token width
  int heads = 4;                         // attention heads (d_model % heads == 0)
  int64_t ffn = 512;                     // hidden width of the feed-forward block
  ad::Act ffn_act = ad::Act::kGELUErf;   // PyTorch's activation='gelu' is the exact erf form
  NormLayer norm = NormLayer::kLayerNorm;  // LayerNorm (as PyTorch) or RMSNorm
  int layers = 4;                        // TransformerEncoder: number of blocks
  bool final_norm = true;                // TransformerEncoder: a norm after the last block
};

template <class T>
class TransformerEncoderLayer : public UnaryModule<T> {
 public:
  TransformerEncoderLayer(const TransformerOptions& options, Rng& rng);
  ad::Var<T> forward(ad::Var<T> x) const override;

  MultiHeadAttention<T>& attn() { return attn_; }

 private:
  TransformerOptions opt_;
  std::unique_ptr<UnaryModule<T>> norm1_;
  MultiHeadAttention<T> attn_;
  std::unique_ptr<UnaryModule<T>> norm2_;
  Linear<T> linear1_, linear2_;
};

template <class T>
class TransformerEncoder : public UnaryModule<T> {
 public:
  TransformerEncoder(const TransformerOptions& options, Rng& rng);
  ad::Var<T> forward(ad::Var<T> x) const override;
  int num_layers() const { return static_cast<int>(blocks_.size()); }
  TransformerEncoderLayer<T>& block(int i) { return *blocks_[i]; }
  const TransformerOptions& options() const { return opt_; }

 private:
  TransformerOptions opt_;
  std::vector<std::unique_ptr<TransformerEncoderLayer<T>>> blocks_;
  std::unique_ptr<UnaryModule<T>> norm_;  // null without final_norm
};

}  // namespace symflow::nn
