// TrainConfig: every hyper-parameter of a flow-matching policy run, with budget presets, and its
// JSON form (written to <run>/config.json and read back by Policy::load and resume).
//
// Budgets (preset(); numbers measured on 2 cores are in docs/flowmatch.md), for a task's
// default network, the transformer pair, and for the MLP (arch "mlp", no task, Push-T's recipe):
//   smoke  - proves the pipeline: 200 steps, a transformer 16 x 1 layer / MLP 2 x 64 (seconds)
//   quick  - the qualitative picture: 4000 steps of 64, transformer 32 x 2 layers (17-26 s);
//            MLP 3 x 128, 10000 steps of 128
//   paper  - the protocol: 6000 steps of 256, transformer 64 x 2 layers (a few minutes on 2
//            cores); MLP 3 x 256
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "flowmatch/normalizer.h"

namespace symflow::fm {

// The four ways of using the reflection (docs/flowmatch.md).
enum class Method { kBaseline, kSymAug, kEquivReg, kEquivNet };
Method parse_method(const std::string& s);  // baseline, symaug, equivreg, equivnet
const char* method_name(Method m);

enum class Integrator { kEuler, kMidpoint, kRK4 };
Integrator parse_integrator(const std::string& s);  // euler, midpoint, rk4
const char* integrator_name(Integrator i);

struct TrainConfig {
  // ---- method -------------------------------------------------------------------------------
  Method method = Method::kBaseline;
  // symaug: "online" reflects each sample of a batch with probability 1/2 (default: the same
  // steps, batch size and memory as the baseline, and in expectation the same objective as the
  // doubled data set); "offline" doubles the data set with the reflected windows.
  std::string symaug_mode = "online";
  // equivreg: weight of the consistency term  lambda ||g v(a, x, k) - v(g a, g x, k)||^2 (mean
  // over elements, like the flow-matching term). 1 puts both terms on the same scale.
  double equivreg_lambda = 1.0;
  // equivreg: false (the paper's loss) lets the consistency term's gradient reach both sides,
  // v(a, x, k) and v(g a, g x, k); true stops it at the first, g v(a, x, k) is a fixed target
  // for the mirrored prediction, so the term never pulls the fit at the demonstrated states
  // towards the mirrored one (an ablation, docs/results.md). Written to JSON only when true.
  bool equivreg_stop_grad = false;
  // equivnet: "emlp" = an equivariant MLP (equivariance/layers.h) on [obs, a, emb(k)] with the
  // task's representations in and out; "average" = the MLP symmetrised over C2,
  //   v(a, x, k) = 1/2 (f(a, x, k) + g f(g a, g x, k)), exactly equivariant for any f.
  // With arch "transformer": "average" symmetrises the plain transformer, "etransformer" is the
  // equivariant transformer (emlp needs arch "mlp", etransformer needs arch "transformer").
  std::string equivnet_arch = "average";

  // ---- windows ------------------------------------------------------------------------------
  int obs_horizon = 2;     // H
  int pred_horizon = 16;   // T_p
  int action_horizon = 8;  // T_a actions executed per chunk at run time

  // ---- network ------------------------------------------------------------------------------
  std::string arch = "mlp";   // "mlp": [obs history, noisy chunk, time embedding] -> MLP
  int width = 256;            // hidden width
  int depth = 3;              // hidden layers
  int time_dim = 64;          // sinusoidal time-embedding size
  double time_scale = 100.0;  // k in [0, 1] is multiplied by this before the embedding
  // What the network's output means. "clean": it predicts the clean chunk a1_hat and the
  // velocity is derived as v = (a1_hat - a_k) / max(1 - k, 0.05), the exact velocity of the flow
  // a_k = (1 - k) a0 + k a1 given a1. The network then never has to carry the noise a_k from its
  // input through the hidden layers to its output (with T_p d_act = 320 inputs and a hidden width
  // of 128-256 the "velocity" parametrisation left most of the noise in the samples: sample error
  // 0.85 vs 0.076 in normalised units on cabinet_open). "velocity": the output is v itself.
  // The loss is the same flow-matching loss on v either way. "velocity" stays the default: on
  // the bimodal toy of the tests "clean" is worse (it must average the modes at small k); the
  // experiments on the robot tasks use "clean" (experiments/experiment.cc).
  std::string output = "velocity";
  bool film = false;          // FiLM: the time embedding and observations scale and shift the
                              // hidden layers instead of being concatenated to the input
  std::string act = "silu";   // activation of the hidden layers
  // arch "transformer" (flowmatch/velocity_transformer.cc): H observation tokens, T_p action
  // tokens and one time token through a pre-norm encoder (width, depth, time_dim, act above are
  // the MLP's; the transformer has its own sizes). equivnet uses the C2 average of it
  // (equivnet_arch "average") or the equivariant encoder (equivnet_arch "etransformer", hidden
  // regular^(tf_width / 2)). The defaults keep a paper-budget run on 2 cores at minutes.
  int tf_width = 64;   // token width d_model (a multiple of heads; for etransformer of 2 heads)
  int tf_layers = 2;   // encoder blocks
  int heads = 4;       // attention heads

  // ---- flow matching ------------------------------------------------------------------------
  // Time distribution of training: "uniform" k ~ U[0, 1], or "beta" as in pi0:
  // k = 0.999 (1 - u), u ~ Beta(1.5, 1) (more weight on the noisy end, k near 0).
  std::string time_sampling = "uniform";
  Integrator integrator = Integrator::kEuler;
  int integration_steps = 10;  // ODE steps from noise (k = 0) to data (k = 1)

  // ---- data ---------------------------------------------------------------------------------
  NormStats norm = NormStats::kMinMax;
  bool norm_symmetric = true;   // statistics consistent with the reflection (false: baseline only)
  double val_fraction = 0.1;    // episodes held out for validation loss
  bool only_successful = true;  // train on the expert's successful episodes only

  // ---- optimisation -------------------------------------------------------------------------
  int64_t steps = 6000;
  int batch_size = 256;
  double lr = 1e-3;
  double weight_decay = 1e-6;
  double beta1 = 0.9, beta2 = 0.999;
  int64_t warmup_steps = 200;
  double min_lr = 0.0;
  double grad_clip = 1.0;   // global-norm clipping; <= 0 disables
  double ema_power = 0.75;  // EMA warm-up power (Diffusion Policy's EMAModel)
  double ema_max_decay = 0.999;

  // ---- bookkeeping --------------------------------------------------------------------------
  uint64_t seed = 0;
  int threads = 2;                  // OpenMP threads for training (GEMM)
  int64_t log_every = 100;          // log line / metrics record period (steps)
  int64_t val_every = 500;          // validation-loss period (steps); 0 = only at the end
  int64_t checkpoint_every = 1000;  // checkpoint period (steps); the last step always saves
  std::string budget = "paper";

  // The preset of `budget` ("smoke", "quick", "paper") for demonstrations of `task` with the
  // network `arch` ("" = default_arch(task)): exactly what `symflow reproduce` trains for that
  // task at that budget, and what `symflow train --budget` starts from (both pass the arch of
  // their --set overrides, so `--set arch=mlp` gets the MLP's own steps and batch). Every task
  // predicts the clean chunk (output = "clean"); arch "transformer" adds transformer_recipe,
  // arch "mlp" on "pusht" the Push-T recipe (pusht_recipe). Throws on another budget or arch.
  static TrainConfig preset(const std::string& budget, const std::string& task = "",
                            const std::string& arch = "");
  // Throws std::invalid_argument naming the field that is out of range.
  void validate() const;
};

// The Push-T recipe's fields on top of a budget's preset (docs/pusht.md): a 4 x 512 MLP, batch
// 256, 20000 (quick) or 200000 (paper, sampled with 20 Euler steps) steps, equivnet as the
// equivariant MLP; empty for smoke.
nlohmann::json pusht_recipe(const std::string& budget);

// The network of a task's preset: "transformer" (the paper's networks) for every task but
// "pusht", whose measured recipe is an MLP, and "mlp" for no task (the struct's defaults: the
// unit tests and benchmarks).
std::string default_arch(const std::string& task);
// The transformer fields of a budget's preset: the plain transformer for baseline, symaug and
// equivreg, the etransformer of the same width and depth for equivnet; smoke tf_width 16 x 1
// layer, quick 32 x 2 layers (2 heads, batch 64, 4000 steps, lr 2e-3), paper 64 x 2 (4 heads,
// the struct's 6000 steps of 256).
nlohmann::json transformer_recipe(const std::string& budget);
// The "arch" of a set of --set overrides, or "" when they name none (or not as a string).
std::string arch_of(const nlohmann::json& overrides);

nlohmann::json to_json(const TrainConfig& c);
// Reads every field present in j (missing fields keep the defaults of `base`); throws
// std::invalid_argument naming an unknown field or a value of the wrong type.
TrainConfig train_config_from_json(const nlohmann::json& j, TrainConfig base = {});

}  // namespace symflow::fm
