// Velocity-field networks.
#include "flowmatch/velocity.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace symflow::fm {

eq::SignedPerm tile_signed_perm(const eq::SignedPerm& p, int copies) {
  eq::SignedPerm r;
  const int n = p.size();
  for (int c = 0; c < copies; ++c)
    for (int i = 0; i < n; ++i) {
      r.perm.push_back(c * n + p.perm[i]);
      r.sign.push_back(p.sign[i]);
    }
  return r;
}

ad::Var<float> apply_rep(ad::Var<float> x, const eq::SignedPerm& p) {
  std::vector<int32_t> perm(p.perm.begin(), p.perm.end());
  return ad::gather_cols(x, std::span<const int32_t>(perm), std::span<const int8_t>(p.sign));
}

ad::Var<float> consistency_loss(ad::Var<float> v, ad::Var<float> vg, const eq::SignedPerm& g,
                                bool stop_grad) {
  return ad::mse(apply_rep(stop_grad ? ad::detach(v) : v, g), vg);
}

MLPVelocity::MLPVelocity(int obs_size, int chunk_size, const TrainConfig& c, nn::Rng& rng)
    : film_(c.film),
      clean_(c.output == "clean"),
      act_(ad::parse_act(c.act)),
      temb_(c.time_dim, nn::SinusoidalOptions{.scale = c.time_scale}) {
  add_module("time_embedding", &temb_);
  if (!film_) {
    std::vector<int64_t> widths = {obs_size + chunk_size + c.time_dim};
    for (int l = 0; l < c.depth; ++l) widths.push_back(c.width);
    widths.push_back(chunk_size);
    mlp_ = std::make_unique<nn::MLP<float>>(widths, rng, nn::MLPOptions{.act = act_});
    add_module("mlp", mlp_.get());
    return;
  }
  const int cond = obs_size + c.time_dim;
  in_ = std::make_unique<nn::Linear<float>>(chunk_size, c.width, rng);
  add_module("input", in_.get());
  for (int l = 0; l < c.depth; ++l) {
    hidden_.push_back(std::make_unique<nn::Linear<float>>(c.width, c.width, rng));
    film_layers_.push_back(std::make_unique<nn::Linear<float>>(
        cond, 2 * c.width, rng, nn::LinearOptions{.init = nn::LinearInit::kZeros}));
    add_module("hidden." + std::to_string(l), hidden_.back().get());
    add_module("film." + std::to_string(l), film_layers_.back().get());
  }
  out_ = std::make_unique<nn::Linear<float>>(c.width, chunk_size, rng);
  add_module("output", out_.get());
}

ad::Var<float> clean_to_velocity(ad::Var<float> a1_hat, ad::Var<float> a, ad::Var<float> k) {
  if (!a1_hat.valid() || !k.valid())
    throw std::invalid_argument("clean_to_velocity: invalid (default-constructed) Var");
  const int64_t B = a1_hat.shape()[0];
  if (k.numel() != B)
    throw std::invalid_argument("clean_to_velocity: k has " + std::to_string(k.numel()) +
                                " entries for " + std::to_string(B) + " rows");
  ad::Tape<float>& tape = *a1_hat.tape;
  ad::Var<float> scale = tape.uninitialized_constant({B});
  float* sv = tape.mutable_value(scale);
  const float* kv = k.value();
  for (int64_t i = 0; i < B; ++i) sv[i] = 1.0f / std::max(1.0f - kv[i], 0.05f);
  return ad::mul_col(ad::sub(a1_hat, a), scale);
}

ad::Var<float> MLPVelocity::forward(ad::Var<float> obs, ad::Var<float> a, ad::Var<float> k) const {
  ad::Var<float> out = raw_forward(obs, a, k);  // (B, chunk)
  return clean_ ? clean_to_velocity(out, a, k) : out;
}

ad::Var<float> MLPVelocity::raw_forward(ad::Var<float> obs, ad::Var<float> a,
                                        ad::Var<float> k) const {
  ad::Var<float> e = temb_.forward(k);  // (B, time_dim)
  if (!film_) return mlp_->forward(ad::concat({obs, a, e}, 1));
  ad::Var<float> cond = ad::concat({obs, e}, 1);  // (B, obs_size + time_dim)
  ad::Var<float> h = in_->forward(a, act_);       // (B, width)
  const int64_t w = h.shape()[1];
  for (size_t l = 0; l < hidden_.size(); ++l) {
    h = hidden_[l]->forward(h, act_);
    ad::Var<float> gb = film_layers_[l]->forward(cond);  // (B, 2 width)
    ad::Var<float> gamma = ad::slice(gb, 1, 0, w), beta = ad::slice(gb, 1, w, w);
    h = ad::add(ad::add(h, ad::mul(h, gamma)), beta);
  }
  return out_->forward(h);
}

SymmetrizedVelocity::SymmetrizedVelocity(std::unique_ptr<VelocityField> inner,
                                         eq::SignedPerm obs_rep, eq::SignedPerm chunk_rep)
    : inner_(std::move(inner)),
      obs_perm_(obs_rep.perm.begin(), obs_rep.perm.end()),
      chunk_perm_(chunk_rep.perm.begin(), chunk_rep.perm.end()),
      obs_sign_(obs_rep.sign),
      chunk_sign_(chunk_rep.sign) {
  obs_rep.validate("SymmetrizedVelocity obs representation");
  chunk_rep.validate("SymmetrizedVelocity chunk representation");
  // The average formula assumes g is an involution (C2).
  if (!obs_rep.is_involution() || !chunk_rep.is_involution())
    throw std::invalid_argument("SymmetrizedVelocity: the reflection must square to the identity");
  add_module("inner", inner_.get());
}

ad::Var<float> SymmetrizedVelocity::forward(ad::Var<float> obs, ad::Var<float> a,
                                            ad::Var<float> k) const {
  const int64_t B = obs.shape()[0];
  auto g_obs = [&](ad::Var<float> x) {
    return ad::gather_cols(x, std::span<const int32_t>(obs_perm_),
                           std::span<const int8_t>(obs_sign_));
  };
  auto g_chunk = [&](ad::Var<float> x) {
    return ad::gather_cols(x, std::span<const int32_t>(chunk_perm_),
                           std::span<const int8_t>(chunk_sign_));
  };
  ad::Var<float> obs2 = ad::concat({obs, g_obs(obs)}, 0);
  ad::Var<float> a2 = ad::concat({a, g_chunk(a)}, 0);
  ad::Var<float> k2 = ad::concat({k, k}, 0);
  ad::Var<float> f = inner_->forward(obs2, a2, k2);  // (2B, chunk)
  ad::Var<float> f0 = ad::slice(f, 0, 0, B), f1 = ad::slice(f, 0, B, B);
  return ad::scale(ad::add(f0, g_chunk(f1)), 0.5);
}

std::unique_ptr<VelocityField> make_velocity_field(const TrainConfig& c, int obs_size,
                                                   int chunk_size, const eq::SignedPerm& obs_rep,
                                                   const eq::SignedPerm& chunk_rep, nn::Rng& rng) {
  if (c.arch == "transformer") {
    if (c.method == Method::kEquivNet && c.equivnet_arch == "etransformer") {
      return make_etransformer_velocity(c, obs_size, chunk_size, obs_rep, chunk_rep, rng);
    }
    if (c.method == Method::kEquivNet && c.equivnet_arch != "average")
      throw std::invalid_argument("velocity field: arch 'transformer' with equivnet_arch '" +
                                  c.equivnet_arch + "' (expected etransformer or average)");
    auto tf = make_transformer_velocity(c, obs_size, chunk_size, rng);
    if (c.method != Method::kEquivNet) return tf;
    return std::make_unique<SymmetrizedVelocity>(std::move(tf), obs_rep, chunk_rep);
  }
  if (c.arch != "mlp") throw std::invalid_argument("velocity field: unknown arch '" + c.arch + "'");
  if (c.method == Method::kEquivNet && c.equivnet_arch == "etransformer")
    throw std::invalid_argument(
        "velocity field: equivnet_arch 'etransformer' needs arch "
        "'transformer'");
  if (c.method == Method::kEquivNet && c.equivnet_arch == "emlp") {
    return make_emlp_velocity(c, chunk_size, obs_rep, chunk_rep, rng);
  }
  auto mlp = std::make_unique<MLPVelocity>(obs_size, chunk_size, c, rng);
  if (c.method != Method::kEquivNet) return mlp;
  return std::make_unique<SymmetrizedVelocity>(std::move(mlp), obs_rep, chunk_rep);
}

}  // namespace symflow::fm
