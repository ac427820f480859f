#include "nn/transformer.h"

#include <stdexcept>
#include <string>

namespace symflow::nn {

namespace {

int64_t checked_d_model(int64_t d_model, int heads) {
  if (heads <= 0 || d_model <= 0 || d_model % heads != 0)
    throw std::invalid_argument("MultiHeadAttention: d_model (" + std::to_string(d_model) +
                                ") must be a positive multiple of heads (" + std::to_string(heads) +
                                ")");
  return d_model;
}

void check_tokens(const char* who, const ad::Shape& s, int64_t d) {
  if (s.rank != 3 || s[2] != d)
    throw std::invalid_argument(std::string(who) + ": expected (B, T, " + std::to_string(d) +
                                "), got shape " + s.str());
}

}  // namespace

template <class T>
MultiHeadAttention<T>::MultiHeadAttention(int64_t d_model, int heads, Rng& rng)
    : d_model_(checked_d_model(d_model, heads)),
      heads_(heads),
      wq_(d_model, d_model, rng, {.init = LinearInit::kXavierUniform}),
      wk_(d_model, d_model, rng, {.init = LinearInit::kXavierUniform}),
      wv_(d_model, d_model, rng, {.init = LinearInit::kXavierUniform}),
      wo_(d_model, d_model, rng, {.init = LinearInit::kXavierUniform}) {
  this->add_module("wq", &wq_);
  this->add_module("wk", &wk_);
  this->add_module("wv", &wv_);
  this->add_module("wo", &wo_);
}

template <class T>
ad::Var<T> MultiHeadAttention<T>::forward(ad::Var<T> x) const {
  check_tokens("MultiHeadAttention::forward", x.shape(), d_model_);
  ad::Var<T> a = ad::attention(wq_.forward(x), wk_.forward(x), wv_.forward(x), heads_);
  return wo_.forward(a);
}

template <class T>
ad::Var<T> MultiHeadAttention<T>::forward(ad::Var<T> x, ad::Var<T> context) const {
  check_tokens("MultiHeadAttention::forward (queries)", x.shape(), d_model_);
  check_tokens("MultiHeadAttention::forward (context)", context.shape(), d_model_);
  ad::Var<T> a = ad::attention(wq_.forward(x), wk_.forward(context), wv_.forward(context), heads_);
  return wo_.forward(a);
}

template <class T>
ad::Var<T> MultiHeadAttention<T>::forward(ad::Var<T> x, ad::Var<T> context,
                                          ad::Var<T> additive_mask) const {
  check_tokens("MultiHeadAttention::forward (queries)", x.shape(), d_model_);
  check_tokens("MultiHeadAttention::forward (context)", context.shape(), d_model_);
  ad::Var<T> a = ad::attention(wq_.forward(x), wk_.forward(context), wv_.forward(context), heads_,
                               additive_mask);
  return wo_.forward(a);
}

template <class T>
TransformerEncoderLayer<T>::TransformerEncoderLayer(const TransformerOptions& options, Rng& rng)
    : opt_(options),
      norm1_(make_norm<T>(options.norm, options.d_model)),
      attn_(options.d_model, options.heads, rng),
      norm2_(make_norm<T>(options.norm, options.d_model)),
      linear1_(options.d_model, options.ffn, rng),
      linear2_(options.ffn, options.d_model, rng) {
  this->add_module("norm1", norm1_.get());
  this->add_module("attn", &attn_);
  this->add_module("norm2", norm2_.get());
  this->add_module("linear1", &linear1_);
  this->add_module("linear2", &linear2_);
}

template <class T>
ad::Var<T> TransformerEncoderLayer<T>::forward(ad::Var<T> x) const {
  check_tokens("TransformerEncoderLayer::forward", x.shape(), opt_.d_model);
  x = ad::add(x, attn_.forward(norm1_->forward(x)));
  ad::Var<T> h = linear1_.forward(norm2_->forward(x), opt_.ffn_act);
  return ad::add(x, linear2_.forward(h, ad::Act::kNone));
}

template <class T>
TransformerEncoder<T>::TransformerEncoder(const TransformerOptions& options, Rng& rng)
    : opt_(options) {
  if (options.layers < 0)
    throw std::invalid_argument("TransformerEncoder: layers must be >= 0, got " +
                                std::to_string(options.layers));
  for (int i = 0; i < options.layers; ++i) {
    blocks_.push_back(std::make_unique<TransformerEncoderLayer<T>>(options, rng));
    this->add_module("blocks." + std::to_string(i), blocks_.back().get());
  }
  if (options.final_norm) {
    norm_ = make_norm<T>(options.norm, options.d_model);
    this->add_module("norm", norm_.get());
  }
}

template <class T>
ad::Var<T> TransformerEncoder<T>::forward(ad::Var<T> x) const {
  for (auto& b : blocks_) x = b->forward(x);
  return norm_ ? norm_->forward(x) : x;
}

template class MultiHeadAttention<float>;
template class MultiHeadAttention<double>;
template class TransformerEncoderLayer<float>;
template class TransformerEncoderLayer<double>;
template class TransformerEncoder<float>;
template class TransformerEncoder<double>;

}  // namespace symflow::nn
