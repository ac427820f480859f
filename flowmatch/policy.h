// The policy at run time: a trained velocity field with its normalisers, an observation-history
// buffer per environment, receding-horizon execution of action chunks, and batch sampling.
//
// A run folder (written by fm::train) holds
//   config.json            the TrainConfig, the task's names and reflections, normaliser stats
//   checkpoint.safetensors parameters, optimiser state and EMA weights ("model.", "optimizer.",
//                          "ema."), metadata "step"
//   metrics.jsonl          one JSON record per log period
// Policy::load(run_dir) rebuilds the network from config.json and uses the EMA weights.
//
// Example (one environment):
//   fm::Policy policy = fm::Policy::load("runs/box_lift_symaug");
//   policy.reset(1, /*noise_seed=*/7);
//   env->reset(seed, sims::MirrorSide::kGr);
//   while (!done) { env->observe(obs); policy.act(obs, action); done = env->step(action).done; }
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "autodiff/tape.h"
#include "equivariance/signed_perm.h"
#include "flowmatch/config.h"
#include "flowmatch/normalizer.h"
#include "flowmatch/velocity.h"
#include "nn/init.h"

namespace symflow::fm {

// What a trained policy consists of, shared (read-only at run time) by Policy copies.
struct PolicyModel {
  TrainConfig config;
  std::string task, variant;
  std::vector<std::string> obs_names, act_names;
  eq::SignedPerm obs_reflection, act_reflection;  // one observation / one action
  Normalizer obs_norm, act_norm;                  // per dimension (d_obs / d_act)
  std::unique_ptr<VelocityField> field;

  int obs_dim() const { return int(obs_names.size()); }
  int act_dim() const { return int(act_names.size()); }
  int obs_size() const { return config.obs_horizon * obs_dim(); }     // H d_obs
  int chunk_size() const { return config.pred_horizon * act_dim(); }  // T_p d_act
  eq::SignedPerm obs_rep() const { return tile_signed_perm(obs_reflection, config.obs_horizon); }
  eq::SignedPerm chunk_rep() const { return tile_signed_perm(act_reflection, config.pred_horizon); }
  // Builds `field` from the config (weights initialised from config.seed).
  void build_field();
  // config.json contents (everything but the weights) and back (field built, weights not set).
  nlohmann::json to_json() const;
  static std::shared_ptr<PolicyModel> from_json(const nlohmann::json& j, const std::string& what);
};

class Policy {
 public:
  explicit Policy(std::shared_ptr<const PolicyModel> model);
  // Loads <run_dir>/config.json and the EMA weights of <run_dir>/checkpoint.safetensors.
  static Policy load(const std::string& run_dir);

  const PolicyModel& model() const { return *model_; }
  std::shared_ptr<const PolicyModel> model_ptr() const { return model_; }
  int obs_dim() const { return model_->obs_dim(); }
  int act_dim() const { return model_->act_dim(); }

  // Starts `num_envs` episodes: empties the histories and action queues. Environment b draws its
  // noise from a generator seeded with noise_seed + b. With `mirror_noise`, every draw a0 is
  // replaced by g a0 (the chunk's reflection applied to the same draw): the g_r twin of an
  // episode run with the same seed and plain noise, so that an exactly equivariant policy's
  // rollout from the mirrored state is the mirror image of the original one.
  void reset(int num_envs, uint64_t noise_seed, bool mirror_noise = false);
  // One control step of every environment: obs (num_envs x d_obs) raw observations, actions
  // (num_envs x d_act) raw actions out. The first observation of an episode fills the whole
  // history (padding as in training); when an environment's queue of actions is empty a new chunk
  // is sampled for it (all such environments in one batch) and its first T_a actions queued.
  void act(const double* obs, double* actions);
  // Samples chunks without the run-time state: obs_hist (B x H x d_obs) raw observations, a0
  // (B x T_p x d_act) the initial noise in normalised units; chunk (B x T_p x d_act) raw actions.
  void sample(const float* obs_hist, const float* a0, float* chunk, int B);
  // Draws a0 for environment b (T_p x d_act) from its generator (g a0 with mirror_noise).
  void draw_noise(int b, float* a0);

 private:
  std::shared_ptr<const PolicyModel> model_;
  std::unique_ptr<ad::Tape<float>> tape_;  // own tape (a Policy per thread)
  int num_envs_ = 0;
  bool mirror_noise_ = false;
  eq::SignedPerm chunk_rep_;                 // g on a chunk (T_p x d_act), for mirror_noise
  std::vector<nn::Rng> rngs_;                // per environment
  std::vector<std::vector<float>> history_;  // per environment (H x d_obs), oldest first
  std::vector<std::vector<float>> queue_;    // per environment: queued raw actions
  std::vector<int> queue_pos_;               // next action in queue_ (in actions)
  std::vector<int> started_;                 // history filled
  // Per-Policy workspace (the model is shared read-only; everything a call writes is here or on
  // tape_): sizes settle after the first chunk, so control steps then allocate nothing.
  std::vector<float> buf_obs_, buf_a_, scratch_;
  std::vector<float> ws_hist_, ws_a0_, ws_chunk_, ws_draw_;
  std::vector<int> ws_need_;
};

}  // namespace symflow::fm
