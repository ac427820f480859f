// Basic layers: Linear, MLP, RMSNorm, LayerNorm, sinusoidal time embedding, learned positional
// embedding. Shapes: N rows of features (N, D), or batches of token sequences (B, T, D); every
// layer acts on the last axis.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "nn/init.h"
#include "nn/module.h"

namespace symflow::nn {

// How a Linear's weight is drawn. Biases start at zero except with kTorchDefault.
enum class LinearInit : uint8_t {
  kTorchDefault,   // PyTorch nn.Linear: weight and bias U(-1/sqrt(in), 1/sqrt(in))
  kXavierUniform,  // U(+-sqrt(6 / (in + out)))
  kKaimingNormal,  // N(0, 2 / in), for ReLU-like activations
  kZeros,          // all zero (e.g. a residual branch's output layer)
};

struct LinearOptions {
  bool bias = true;                             // add a bias vector (out)
  ad::Act act = ad::Act::kNone;                 // activation fused into forward()
  LinearInit init = LinearInit::kTorchDefault;  // weight (and bias) initialisation
};

// y = act(x W^T + b): x (..., in) -> (..., out). Parameters "weight" (out, in), "bias" (out).
template <class T>
class Linear : public UnaryModule<T> {
 public:
  Linear(int64_t in, int64_t out, Rng& rng, LinearOptions options = {});
  ad::Var<T> forward(ad::Var<T> x) const override { return forward(x, opt_.act); }
  // With an activation other than the one in the options.
  ad::Var<T> forward(ad::Var<T> x, ad::Act act) const;

  int64_t in_features() const { return in_; }
  int64_t out_features() const { return out_; }
  ad::Param<T>& weight() { return *weight_; }
  ad::Param<T>* bias() { return bias_; }  // nullptr without bias

 private:
  int64_t in_, out_;
  LinearOptions opt_;
  ad::Param<T>* weight_;
  ad::Param<T>* bias_ = nullptr;
};

struct MLPOptions {
  ad::Act act = ad::Act::kSiLU;  // activation after every layer but the last
  bool activate_last = false;    // also apply act after the last layer
  bool bias = true;              // every layer has a bias
  LinearInit init = LinearInit::kTorchDefault;
};

// widths = {in, h1, ..., out} (at least two entries): Linear layers "layers.0", "layers.1", ...
// x (..., in) -> (..., out).
template <class T>
class MLP : public UnaryModule<T> {
 public:
  MLP(const std::vector<int64_t>& widths, Rng& rng, MLPOptions options = {});
  ad::Var<T> forward(ad::Var<T> x) const override;
  int64_t num_layers() const { return static_cast<int64_t>(layers_.size()); }
  Linear<T>& layer(int64_t i) { return *layers_[i]; }

 private:
  MLPOptions opt_;
  std::vector<std::unique_ptr<Linear<T>>> layers_;
};

// y = x / sqrt(mean(x^2) + eps) * weight over the last axis (dim D). "weight" (D) starts at 1.
template <class T>
class RMSNorm : public UnaryModule<T> {
 public:
  explicit RMSNorm(int64_t dim, double eps = 1e-6);
  ad::Var<T> forward(ad::Var<T> x) const override;
  ad::Param<T>& weight() { return *weight_; }

 private:
  double eps_;
  ad::Param<T>* weight_;
};

// y = (x - mean) / sqrt(var + eps) * weight + bias over the last axis (biased variance, as
// PyTorch). "weight" (D) starts at 1, "bias" (D) at 0.
template <class T>
class LayerNorm : public UnaryModule<T> {
 public:
  explicit LayerNorm(int64_t dim, double eps = 1e-5, bool bias = true);
  ad::Var<T> forward(ad::Var<T> x) const override;
  ad::Param<T>& weight() { return *weight_; }

 private:
  double eps_;
  ad::Param<T>* weight_;
  ad::Param<T>* bias_ = nullptr;
};

// Which normalisation layer a network uses between its blocks (the data normaliser of flowmatch,
// fm::NormStats, is another thing).
enum class NormLayer : uint8_t { kLayerNorm, kRMSNorm };
// "layernorm" / "rmsnorm" (throws std::invalid_argument naming the string otherwise).
NormLayer parse_norm(const std::string& name);
template <class T>
std::unique_ptr<UnaryModule<T>> make_norm(NormLayer kind, int64_t dim);

struct SinusoidalOptions {
  double scale = 1.0;           // the time is multiplied by this first (e.g. 100 for k in [0, 1])
  double max_period = 10000.0;  // the slowest frequency is about 1 / max_period
  // Frequency denominator: true gives Diffusion Policy's SinusoidalPosEmb,
  // f_i = exp(-log(max_period) i / (half - 1)); false gives exp(-log(max_period) i / half)
  // (the convention of the PyTorch benchmark anchor).
  bool half_minus_one = true;
};

// A scalar time per row -> dim features: [sin(s t f_0), ..., sin(s t f_{h-1}), cos(s t f_0), ...]
// with h = dim / 2 (dim even, >= 4). t (B) or (B, 1) -> (B, dim). No parameters; the gradient with
// respect to t is propagated (d/dt sin(s t f) = s f cos(s t f)).
template <class T>
class SinusoidalTimeEmbedding : public UnaryModule<T> {
 public:
  explicit SinusoidalTimeEmbedding(int64_t dim, SinusoidalOptions options = {});
  ad::Var<T> forward(ad::Var<T> t) const override;
  // The embedding of one time value into out (dim), without a tape (for samplers).
  void embed(T t, T* out) const;
  int64_t dim() const { return dim_; }
  const std::vector<double>& frequencies() const { return freq_; }  // already times scale

 private:
  int64_t dim_;
  std::vector<double> freq_;  // (dim / 2) = scale * f_i
};

// x (B, T, D) + weight (T, D), the same for every batch element. "weight" starts as
// N(0, 0.02^2) (as the benchmark anchor and GPT-2).
template <class T>
class LearnedPositionalEmbedding : public UnaryModule<T> {
 public:
  LearnedPositionalEmbedding(int64_t tokens, int64_t dim, Rng& rng, double init_std = 0.02);
  ad::Var<T> forward(ad::Var<T> x) const override;
  ad::Param<T>& weight() { return *weight_; }

 private:
  int64_t tokens_, dim_;
  ad::Param<T>* weight_;
};

}  // namespace symflow::nn
