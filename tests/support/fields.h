// The velocity fields a TrainConfig can build, for the tests that run each of them on toy_reach
// (eval_threads_test, twin_eval_test): their names, the config fields that select them, whether
// they are exactly equivariant, and one small configuration (a few thousand parameters, the
// clean-chunk output) that each test adapts.
#pragma once

#include <memory>

#include "flowmatch/config.h"
#include "flowmatch/policy.h"
#include "flowmatch/toy_env.h"

namespace symflow::test {

struct Field {
  const char* name;
  const char* arch;
  fm::Method method;
  const char* equivnet_arch;
  bool equivariant;
};

// The MLP and the transformer, each plain and equivariant, and the C2 average of the MLP (which
// runs the MLP twice; the transformer's average is the same code).
inline constexpr Field kFields[] = {
    {"mlp", "mlp", fm::Method::kBaseline, "average", false},
    {"emlp", "mlp", fm::Method::kEquivNet, "emlp", true},
    {"mlp average", "mlp", fm::Method::kEquivNet, "average", true},
    {"transformer", "transformer", fm::Method::kBaseline, "average", false},
    {"etransformer", "transformer", fm::Method::kEquivNet, "etransformer", true},
};

// Field f at the smoke preset with the clean output (the parametrisation of the experiments),
// transformer 16 x 1 layer of 2 heads, time embedding 8; the MLP's width and depth, the
// horizons and the training fields are the caller's.
inline fm::TrainConfig small_config(const Field& f) {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.arch = f.arch;
  c.method = f.method;
  c.equivnet_arch = f.equivnet_arch;
  c.output = "clean";
  c.tf_width = 16;
  c.heads = 2;
  c.tf_layers = 1;
  c.time_dim = 8;
  return c;
}

// An untrained model of config c (random weights from c.seed) for toy_reach, with identity
// normalisers so that raw and normalised units agree.
inline std::shared_ptr<const fm::PolicyModel> untrained_toy_model(const fm::TrainConfig& c) {
  fm::ToyReachEnv env;
  auto m = std::make_shared<fm::PolicyModel>();
  m->config = c;
  m->config.validate();
  m->task = env.task();
  m->variant = env.variant();
  m->obs_names = env.obs_names();
  m->act_names = env.act_names();
  m->obs_reflection = env.obs_reflection();
  m->act_reflection = env.act_reflection();
  m->obs_norm = fm::Normalizer::identity(env.obs_dim());
  m->act_norm = fm::Normalizer::identity(env.act_dim());
  m->build_field();
  return m;
}

}  // namespace symflow::test
