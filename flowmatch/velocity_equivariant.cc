// The equivariant MLP velocity field of equivnet (built when equivariance/layers.h exists).
#include <stdexcept>
#include <string>

#include "equivariance/group.h"
#include "equivariance/layers.h"
#include "equivariance/representation.h"
#include "flowmatch/velocity.h"

namespace symflow::fm {
namespace {

// [obs, a, emb(k)] -> EMLP -> v with input representation obs_rep + chunk_rep + trivial(time_dim)
// and output representation chunk_rep: equivariant by construction (the time embedding is
// invariant), so v(g a, g x, k) = g v(a, x, k) up to float rounding of the change of basis.
class EMLPVelocity : public VelocityField {
 public:
  EMLPVelocity(int chunk_size, const TrainConfig& c, const eq::SignedPerm& obs_rep,
               const eq::SignedPerm& chunk_rep, nn::Rng& rng)
      : clean_(c.output == "clean"),
        temb_(c.time_dim, nn::SinusoidalOptions{.scale = c.time_scale}) {
    if (chunk_rep.size() != chunk_size)
      throw std::invalid_argument("emlp velocity: the action chunk's reflection has " +
                                  std::to_string(chunk_rep.size()) + " entries, the chunk " +
                                  std::to_string(chunk_size));
    eq::GroupPtr G = eq::c2();
    eq::Representation obs = eq::signed_permutation(G, {obs_rep}, "obs_history");
    eq::Representation chunk = eq::signed_permutation(G, {chunk_rep}, "action_chunk");
    eq::Representation in = eq::direct_sum({obs, chunk, eq::trivial(G, c.time_dim)});
    // hidden = regular^(width / 2): the same feature width as the MLP of the other methods.
    net_ =
        std::make_unique<eq::EMLP<float>>(in, chunk, rng,
                                          eq::EMLPOptions{.hidden_copies = std::max(1, c.width / 2),
                                                          .layers = c.depth + 1,
                                                          .act = ad::parse_act(c.act)});
    add_module("time_embedding", &temb_);
    add_module("emlp", net_.get());
  }
  ad::Var<float> forward(ad::Var<float> obs, ad::Var<float> a, ad::Var<float> k) const override {
    ad::Var<float> out = net_->forward(ad::concat({obs, a, temb_.forward(k)}, 1));
    return clean_ ? clean_to_velocity(out, a, k) : out;
  }

 private:
  bool clean_;  // TrainConfig::output == "clean": the EMLP predicts the clean chunk
  nn::SinusoidalTimeEmbedding<float> temb_;
  std::unique_ptr<eq::EMLP<float>> net_;
};

}  // namespace

std::unique_ptr<VelocityField> make_emlp_velocity(const TrainConfig& c, int chunk_size,
                                                  const eq::SignedPerm& obs_rep,
                                                  const eq::SignedPerm& chunk_rep, nn::Rng& rng) {
  return std::make_unique<EMLPVelocity>(chunk_size, c, obs_rep, chunk_rep, rng);
}

}  // namespace symflow::fm
