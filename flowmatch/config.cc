// TrainConfig presets, validation and JSON.
#include "flowmatch/config.h"

#include <stdexcept>

namespace symflow::fm {

Method parse_method(const std::string& s) {
  if (s == "baseline") return Method::kBaseline;
  if (s == "symaug") return Method::kSymAug;
  if (s == "equivreg") return Method::kEquivReg;
  if (s == "equivnet") return Method::kEquivNet;
  throw std::invalid_argument("unknown method '" + s +
                              "': expected baseline, symaug, equivreg or equivnet");
}

const char* method_name(Method m) {
  switch (m) {
    case Method::kBaseline:
      return "baseline";
    case Method::kSymAug:
      return "symaug";
    case Method::kEquivReg:
      return "equivreg";
    case Method::kEquivNet:
      return "equivnet";
  }
  return "?";
}

Integrator parse_integrator(const std::string& s) {
  if (s == "euler") return Integrator::kEuler;
  if (s == "midpoint") return Integrator::kMidpoint;
  if (s == "rk4") return Integrator::kRK4;
  throw std::invalid_argument("unknown integrator '" + s + "': expected euler, midpoint or rk4");
}

const char* integrator_name(Integrator i) {
  switch (i) {
    case Integrator::kEuler:
      return "euler";
    case Integrator::kMidpoint:
      return "midpoint";
    case Integrator::kRK4:
      return "rk4";
  }
  return "?";
}

TrainConfig TrainConfig::preset(const std::string& budget) {
  TrainConfig c;
  c.budget = budget;
  if (budget == "smoke") {
    c.steps = 200;
    c.batch_size = 64;
    c.width = 64;
    c.depth = 2;
    c.time_dim = 16;
    c.warmup_steps = 20;
    c.log_every = 50;
    c.val_every = 0;
    c.checkpoint_every = 200;
  } else if (budget == "quick") {
    // 10000 steps: the methods that must learn the mirror half from data (symaug, equivreg) were
    // underfit with fewer (cabinet_open, seed 0, success in e / g_r: symaug 0.15 / 0.60 at 2000
    // steps, 1.00 / 0.95 at 6000; equivreg 0.95 / 0.70 at 6000, 1.00 / 1.00 at 10000). The
    // baseline and equivnet fit by 2000. Table I at this budget takes about 20 min on 2 cores.
    c.steps = 10000;
    c.batch_size = 128;
    c.width = 128;
    c.depth = 3;
    c.time_dim = 32;
    c.warmup_steps = 200;
    c.val_every = 1000;
    c.checkpoint_every = 2000;
  } else if (budget == "paper") {
    // The defaults of the struct.
  } else {
    throw std::invalid_argument("unknown budget '" + budget + "': expected smoke, quick or paper");
  }
  return c;
}

void TrainConfig::validate() const {
  auto bad = [](const std::string& f, const std::string& why) {
    throw std::invalid_argument("TrainConfig." + f + ": " + why);
  };
  if (obs_horizon < 1) bad("obs_horizon", "must be >= 1");
  if (pred_horizon < 1) bad("pred_horizon", "must be >= 1");
  if (action_horizon < 1 || action_horizon > pred_horizon)
    bad("action_horizon", "must be in [1, pred_horizon]");
  if (output != "clean" && output != "velocity")
    bad("output", "'" + output + "' is not available (clean, velocity)");
  if (arch != "mlp" && arch != "transformer")
    bad("arch", "'" + arch + "' is not available (mlp, transformer)");
  if (width < 1 || depth < 1) bad("width/depth", "must be >= 1");
  if (time_dim < 4 || time_dim % 2) bad("time_dim", "must be even and >= 4");
  if (symaug_mode != "online" && symaug_mode != "offline")
    bad("symaug_mode", "'" + symaug_mode + "', expected online or offline");
  if (equivnet_arch != "average" && equivnet_arch != "emlp" && equivnet_arch != "etransformer")
    bad("equivnet_arch", "'" + equivnet_arch + "', expected emlp, etransformer or average");
  if (method == Method::kEquivNet && arch == "mlp" && equivnet_arch == "etransformer")
    bad("equivnet_arch", "'etransformer' needs arch 'transformer' (or use emlp / average)");
  if (method == Method::kEquivNet && arch == "transformer" && equivnet_arch == "emlp")
    bad("equivnet_arch", "'emlp' needs arch 'mlp' (or use etransformer / average)");
  if (arch == "transformer") {
    if (tf_layers < 1) bad("tf_layers", "must be >= 1");
    if (heads < 1) bad("heads", "must be >= 1");
    if (tf_width < 1 || tf_width % heads)
      bad("tf_width", std::to_string(tf_width) + " must be a positive multiple of heads (" +
                          std::to_string(heads) + ")");
    if (method == Method::kEquivNet && equivnet_arch == "etransformer" &&
        (tf_width % 2 || (tf_width / 2) % heads))
      bad("tf_width", std::to_string(tf_width) + " must be a multiple of 2 heads (" +
                          std::to_string(2 * heads) +
                          ") for etransformer (hidden regular^(tf_width / 2), split over heads)");
  }
  // symaug mirrors the normalised training pairs, equivreg compares v(g x) with g v(x) and
  // equivnet builds g into the network, all with the reflection as a signed permutation of the
  // normalised coordinates; that holds only for statistics symmetrised over the reflection.
  if (!norm_symmetric && method != Method::kBaseline)
    bad("norm_symmetric", std::string("false is not allowed with method ") + method_name(method) +
                              ": the reflection is a signed permutation only in symmetric "
                              "normalised coordinates (use norm_symmetric = true, or baseline)");
  if (time_sampling != "uniform" && time_sampling != "beta")
    bad("time_sampling", "'" + time_sampling + "', expected uniform or beta");
  if (integration_steps < 1) bad("integration_steps", "must be >= 1");
  if (steps < 1) bad("steps", "must be >= 1");
  if (batch_size < 1) bad("batch_size", "must be >= 1");
  if (!(lr > 0)) bad("lr", "must be > 0");
  if (equivreg_lambda < 0) bad("equivreg_lambda", "must be >= 0");
  if (val_fraction < 0 || val_fraction >= 1) bad("val_fraction", "must be in [0, 1)");
  if (threads < 1) bad("threads", "must be >= 1");
  if (log_every < 1) bad("log_every", "must be >= 1");
  if (checkpoint_every < 1) bad("checkpoint_every", "must be >= 1");
}

// One list of fields drives both directions of the JSON conversion.
#define SYMFLOW_FM_CONFIG_FIELDS(X)                                                           \
  X(symaug_mode)                                                                              \
  X(equivreg_lambda)                                                                          \
  X(equivnet_arch) X(obs_horizon) X(pred_horizon) X(action_horizon) X(arch) X(width) X(depth) \
      X(time_dim) X(time_scale) X(film) X(output) X(act) X(time_sampling) X(integration_steps)          \
          X(norm_symmetric) X(val_fraction) X(only_successful) X(steps) X(batch_size) X(lr)   \
              X(weight_decay) X(beta1) X(beta2) X(warmup_steps) X(min_lr) X(grad_clip)        \
                  X(ema_power) X(ema_max_decay) X(seed) X(threads) X(log_every) X(val_every)  \
                      X(checkpoint_every) X(budget)

// The transformer's sizes are written only for arch "transformer", so the config.json of an MLP
// run stays what it was before they existed (resuming such a run compares every saved field).
#define SYMFLOW_FM_TRANSFORMER_FIELDS(X) X(tf_width) X(tf_layers) X(heads)

nlohmann::json to_json(const TrainConfig& c) {
  nlohmann::json j;
  j["method"] = method_name(c.method);
  j["integrator"] = integrator_name(c.integrator);
  j["norm"] = norm_kind_name(c.norm);
#define X(f) j[#f] = c.f;
  SYMFLOW_FM_CONFIG_FIELDS(X)
  if (c.arch == "transformer") {
    SYMFLOW_FM_TRANSFORMER_FIELDS(X)
  }
#undef X
  return j;
}

TrainConfig train_config_from_json(const nlohmann::json& j, TrainConfig c) {
  if (!j.is_object()) throw std::invalid_argument("train config: expected a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    try {
      if (key == "method") {
        c.method = parse_method(it->get<std::string>());
        continue;
      }
      if (key == "integrator") {
        c.integrator = parse_integrator(it->get<std::string>());
        continue;
      }
      if (key == "norm") {
        c.norm = parse_norm_kind(it->get<std::string>());
        continue;
      }
#define X(f)                                   \
  if (key == #f) {                             \
    c.f = it->get<decltype(TrainConfig::f)>(); \
    continue;                                  \
  }
      SYMFLOW_FM_CONFIG_FIELDS(X)
      SYMFLOW_FM_TRANSFORMER_FIELDS(X)
#undef X
    } catch (const nlohmann::json::exception& e) {
      throw std::invalid_argument("train config: field '" + key + "': " + e.what());
    }
    throw std::invalid_argument("train config: unknown field '" + key + "'");
  }
  return c;
}

}  // namespace symflow::fm
