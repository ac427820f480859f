#include "nn/layers.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace symflow::nn {

namespace {

std::string shape_error(const char* who, const std::string& what, const ad::Shape& got) {
  return std::string(who) + ": " + what + ", got shape " + got.str();
}

}  // namespace

// ---- Linear ----------------------------------------------------------------------------------

template <class T>
Linear<T>::Linear(int64_t in, int64_t out, Rng& rng, LinearOptions options)
    : in_(in), out_(out), opt_(options) {
  if (in <= 0 || out <= 0)
    throw std::invalid_argument("Linear: sizes must be positive, got in = " + std::to_string(in) +
                                ", out = " + std::to_string(out));
  weight_ = &this->add_param("weight", {out, in});
  if (opt_.bias) bias_ = &this->add_param("bias", {out});
  switch (opt_.init) {
    case LinearInit::kTorchDefault: {
      const double a = 1.0 / std::sqrt(static_cast<double>(in));
      init_uniform(weight_->value, -a, a, rng);
      if (bias_) init_uniform(bias_->value, -a, a, rng);
      break;
    }
    case LinearInit::kXavierUniform:
      init_xavier_uniform(weight_->value, in, out, rng);
      break;
    case LinearInit::kKaimingNormal:
      init_kaiming_normal(weight_->value, in, rng);
      break;
    case LinearInit::kZeros:
      break;
  }
}

template <class T>
ad::Var<T> Linear<T>::forward(ad::Var<T> x, ad::Act act) const {
  if (x.shape().rank < 2 || x.shape()[x.shape().rank - 1] != in_)
    throw std::invalid_argument(
        shape_error("Linear::forward", "expected (..., " + std::to_string(in_) + ")", x.shape()));
  ad::Var<T> b = bias_ ? param_on(x, *bias_) : ad::Var<T>{};
  return ad::linear(x, param_on(x, *weight_), b, act);
}

// ---- MLP -------------------------------------------------------------------------------------

template <class T>
MLP<T>::MLP(const std::vector<int64_t>& widths, Rng& rng, MLPOptions options) : opt_(options) {
  if (widths.size() < 2)
    throw std::invalid_argument("MLP: need at least {in, out} widths, got " +
                                std::to_string(widths.size()));
  for (size_t i = 0; i + 1 < widths.size(); ++i) {
    layers_.push_back(std::make_unique<Linear<T>>(
        widths[i], widths[i + 1], rng, LinearOptions{.bias = opt_.bias, .init = opt_.init}));
    this->add_module("layers." + std::to_string(i), layers_.back().get());
  }
}

template <class T>
ad::Var<T> MLP<T>::forward(ad::Var<T> x) const {
  for (size_t i = 0; i < layers_.size(); ++i) {
    const bool last = i + 1 == layers_.size();
    x = layers_[i]->forward(x, last && !opt_.activate_last ? ad::Act::kNone : opt_.act);
  }
  return x;
}

// ---- Norms -----------------------------------------------------------------------------------

template <class T>
RMSNorm<T>::RMSNorm(int64_t dim, double eps) : eps_(eps) {
  weight_ = &this->add_param("weight", {dim});
  weight_->value.fill(T(1));
}

template <class T>
ad::Var<T> RMSNorm<T>::forward(ad::Var<T> x) const {
  return ad::rms_norm(x, param_on(x, *weight_), eps_);
}

template <class T>
LayerNorm<T>::LayerNorm(int64_t dim, double eps, bool bias) : eps_(eps) {
  weight_ = &this->add_param("weight", {dim});
  weight_->value.fill(T(1));
  if (bias) bias_ = &this->add_param("bias", {dim});
}

template <class T>
ad::Var<T> LayerNorm<T>::forward(ad::Var<T> x) const {
  ad::Var<T> b = bias_ ? param_on(x, *bias_) : ad::Var<T>{};
  return ad::layer_norm(x, param_on(x, *weight_), b, eps_);
}

NormLayer parse_norm(const std::string& name) {
  if (name == "layernorm") return NormLayer::kLayerNorm;
  if (name == "rmsnorm") return NormLayer::kRMSNorm;
  throw std::invalid_argument("parse_norm: unknown norm '" + name +
                              "' (expected 'layernorm' or 'rmsnorm')");
}

template <class T>
std::unique_ptr<UnaryModule<T>> make_norm(NormLayer kind, int64_t dim) {
  if (kind == NormLayer::kRMSNorm) return std::make_unique<RMSNorm<T>>(dim);
  return std::make_unique<LayerNorm<T>>(dim);
}

// ---- Sinusoidal time embedding -----------------------------------------------------------------

template <class T>
SinusoidalTimeEmbedding<T>::SinusoidalTimeEmbedding(int64_t dim, SinusoidalOptions options)
    : dim_(dim) {
  if (dim < 4 || dim % 2 != 0)
    throw std::invalid_argument("SinusoidalTimeEmbedding: dim must be even and >= 4, got " +
                                std::to_string(dim));
  const int64_t half = dim / 2;
  const double denom = static_cast<double>(options.half_minus_one ? half - 1 : half);
  freq_.resize(half);
  for (int64_t i = 0; i < half; ++i)
    freq_[i] = options.scale * std::exp(-std::log(options.max_period) * i / denom);
}

template <class T>
void SinusoidalTimeEmbedding<T>::embed(T t, T* out) const {
  const int64_t half = dim_ / 2;
  for (int64_t i = 0; i < half; ++i) {
    const double a = static_cast<double>(t) * freq_[i];
    out[i] = static_cast<T>(std::sin(a));
    out[half + i] = static_cast<T>(std::cos(a));
  }
}

namespace {

// Backward of the time embedding (a custom tape op):
//   y[b, i] = sin(t_b f_i), y[b, h + i] = cos(t_b f_i)
//   dt_b += sum_i f_i (dy[b, i] cos(t_b f_i) - dy[b, h + i] sin(t_b f_i))
template <class T>
void time_embedding_backward(ad::Tape<T>& tape, int32_t id, const void* ctx) {
  const auto* self = static_cast<const SinusoidalTimeEmbedding<T>*>(ctx);
  const ad::Node<T>& n = tape.node(id);
  const ad::Node<T>& in = tape.node(n.in[0]);
  if (!in.requires_grad || in.grad == nullptr) return;
  const std::vector<double>& f = self->frequencies();
  const int64_t half = static_cast<int64_t>(f.size()), dim = 2 * half;
  const int64_t B = in.shape.numel();
  for (int64_t b = 0; b < B; ++b) {
    const double t = static_cast<double>(in.value[b]);
    const T* dy = n.grad + b * dim;
    double acc = 0.0;
    for (int64_t i = 0; i < half; ++i) {
      const double a = t * f[i];
      acc += f[i] * (static_cast<double>(dy[i]) * std::cos(a) -
                     static_cast<double>(dy[half + i]) * std::sin(a));
    }
    in.grad[b] += static_cast<T>(acc);
  }
}

}  // namespace

template <class T>
ad::Var<T> SinusoidalTimeEmbedding<T>::forward(ad::Var<T> t) const {
  const ad::Shape& s = t.shape();
  const bool ok = s.rank == 1 || (s.rank == 2 && s[1] == 1);
  if (!ok)
    throw std::invalid_argument(
        shape_error("SinusoidalTimeEmbedding::forward", "expected t of shape (B) or (B, 1)", s));
  const int64_t B = s[0];
  ad::Var<T> y = t.tape->custom({t}, {B, dim_}, &time_embedding_backward<T>, this);
  T* out = t.tape->mutable_value(y);
  const T* tv = t.value();
  for (int64_t b = 0; b < B; ++b) embed(tv[b], out + b * dim_);
  return y;
}

// ---- Learned positional embedding ------------------------------------------------------------

template <class T>
LearnedPositionalEmbedding<T>::LearnedPositionalEmbedding(int64_t tokens, int64_t dim, Rng& rng,
                                                          double init_std)
    : tokens_(tokens), dim_(dim) {
  weight_ = &this->add_param("weight", {tokens, dim});
  init_normal(weight_->value, 0.0, init_std, rng);
}

template <class T>
ad::Var<T> LearnedPositionalEmbedding<T>::forward(ad::Var<T> x) const {
  const ad::Shape& s = x.shape();
  if (s.rank != 3 || s[1] != tokens_ || s[2] != dim_)
    throw std::invalid_argument(shape_error(
        "LearnedPositionalEmbedding::forward",
        "expected (B, " + std::to_string(tokens_) + ", " + std::to_string(dim_) + ")", s));
  // (B, T, D) seen as (B, T*D) plus the row (T*D): both reshapes are free aliases.
  ad::Var<T> flat = ad::reshape(x, {s[0], tokens_ * dim_});
  ad::Var<T> pos = ad::reshape(param_on(x, *weight_), {tokens_ * dim_});
  return ad::reshape(ad::add_row(flat, pos), s);
}

template class Linear<float>;
template class Linear<double>;
template class MLP<float>;
template class MLP<double>;
template class RMSNorm<float>;
template class RMSNorm<double>;
template class LayerNorm<float>;
template class LayerNorm<double>;
template class SinusoidalTimeEmbedding<float>;
template class SinusoidalTimeEmbedding<double>;
template class LearnedPositionalEmbedding<float>;
template class LearnedPositionalEmbedding<double>;
template std::unique_ptr<UnaryModule<float>> make_norm<float>(NormLayer, int64_t);
template std::unique_ptr<UnaryModule<double>> make_norm<double>(NormLayer, int64_t);

}  // namespace symflow::nn
