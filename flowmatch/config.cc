// TrainConfig presets, validation and JSON.
#include "flowmatch/config.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <type_traits>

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

nlohmann::json pusht_recipe(const std::string& budget) {
  // A 4 x 512 MLP (the 3 x 128 of the other tasks scores 0.20 on Push-T, docs/pusht.md);
  // equivnet as the equivariant MLP, at the cost of a plain one (the C2 average runs twice).
  if (budget == "quick")
    return {{"width", 512}, {"depth", 4}, {"steps", 20000}, {"batch_size", 256},
            {"equivnet_arch", "emlp"}};
  // The quick recipe trained ten times as long and sampled with 20 Euler steps (exactly the
  // measured run, docs/pusht.md: success 179/200 in e and 182/200 in g_r against 76 and 71 of
  // 200 for 60000 steps sampled with 10; 20 minutes of training on 2 cores).
  if (budget == "paper")
    return {{"width", 512},       {"depth", 4},
            {"time_dim", 32},     {"steps", 200000},
            {"batch_size", 256},  {"equivnet_arch", "emlp"},
            {"val_every", 10000}, {"checkpoint_every", 10000},
            {"integration_steps", 20}};
  return nlohmann::json::object();
}

nlohmann::json transformer_recipe(const std::string& budget) {
  // baseline, symaug and equivreg on the plain transformer, equivnet on the etransformer of the
  // same width and depth (the paper's networks; docs/flowmatch.md "The default networks").
  nlohmann::json j = {{"arch", "transformer"}, {"equivnet_arch", "etransformer"}};
  if (budget == "smoke") {
    j.update({{"tf_width", 16}, {"tf_layers", 1}, {"heads", 2}});
  } else if (budget == "quick") {
    // A quarter of the paper's token width, a quarter of its batch: 3.4 ms a step on 2 cores
    // (a 600-step run; a whole training of Table I took 17-26 s) against 22 ms for the paper's
    // shape at batch 128, so that Table I (quick) stays within `make demo`'s 15 minutes. Measured on box_lift, 50 demos, seed 0, 20 twins (baseline, e /
    // g_r): this shape at 4000 steps, lr 1e-3 8/20 / 5/20, lr 2e-3 12/20 / 9/20, lr 3e-3 10 / 8;
    // one layer of it at 3000 steps of batch 128 1/20 / 2/20; the paper's shape at 10000 steps of
    // batch 128 (346 s) 15/20 / 10/20; the quick MLP 13/20 / 12/20.
    j.update({{"tf_width", 32}, {"tf_layers", 2}, {"heads", 2}, {"batch_size", 64},
              {"steps", 4000}, {"lr", 2e-3}});
  }
  // paper: the struct's transformer sizes (tf_width 64, 2 layers, 4 heads), 6000 steps of 256.
  return j;
}

std::string default_arch(const std::string& task) {
  return task.empty() || task == "pusht" ? "mlp" : "transformer";
}

std::string arch_of(const nlohmann::json& overrides) {
  if (overrides.is_object() && overrides.contains("arch") && overrides["arch"].is_string())
    return overrides["arch"].get<std::string>();
  return "";
}

TrainConfig TrainConfig::preset(const std::string& budget, const std::string& task,
                                const std::string& arch) {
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
  // The network predicts the clean chunk: with the velocity output the noise survived into the
  // sampled chunks and no policy succeeded on box_lift or cabinet_open (0/20 in e, even after
  // 20000 steps; the quick start's symaug policy 0/50 in e and g_r, loss 0.78); with "clean" a
  // quick baseline opens the cabinet 11/20 (docs/results.md, "The fix that made policies work").
  c.output = "clean";
  const std::string a = arch.empty() ? default_arch(task) : arch;
  if (a == "transformer") {
    c = train_config_from_json(transformer_recipe(budget), c);
  } else if (a != "mlp") {
    throw std::invalid_argument("TrainConfig.arch: '" + a + "', expected mlp or transformer");
  } else if (task == "pusht") {
    c = train_config_from_json(pusht_recipe(budget), c);
  }
  return c;
}

void TrainConfig::validate() const {
  auto bad = [](const std::string& f, const std::string& why) {
    throw std::invalid_argument("TrainConfig." + f + ": " + why);
  };
  // Upper bounds too: a config.json is input, and a hostile width of 2^31 - 1 must be a clear
  // error, not an allocation failure (or an int overflow in a size) when the network is built.
  auto in_range = [&](const char* f, int64_t v, int64_t lo, int64_t hi) {
    if (v < lo || v > hi)
      bad(f, std::to_string(v) + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) +
                 "]");
  };
  // Every floating-point field is finite (JSON has no NaN; 1e400 parses as infinity).
  auto finite = [&](const char* f, double v) {
    if (!std::isfinite(v)) bad(f, "must be finite, not " + std::to_string(v));
  };
  in_range("obs_horizon", obs_horizon, 1, 1024);
  in_range("pred_horizon", pred_horizon, 1, 1024);
  if (action_horizon < 1 || action_horizon > pred_horizon)
    bad("action_horizon", "must be in [1, pred_horizon]");
  in_range("width", width, 1, 16384);
  in_range("depth", depth, 1, 256);
  in_range("time_dim", time_dim, 4, 16384);
  in_range("tf_width", tf_width, 1, 16384);
  in_range("tf_layers", tf_layers, 1, 256);
  in_range("heads", heads, 1, 1024);
  in_range("integration_steps", integration_steps, 1, 1000000);
  in_range("batch_size", batch_size, 1, int64_t(1) << 24);
  in_range("threads", threads, 1, 1024);
  in_range("warmup_steps", warmup_steps, 0, std::numeric_limits<int64_t>::max());
  in_range("val_every", val_every, 0, std::numeric_limits<int64_t>::max());
  finite("equivreg_lambda", equivreg_lambda);
  finite("time_scale", time_scale);
  finite("val_fraction", val_fraction);
  finite("lr", lr);
  finite("weight_decay", weight_decay);
  finite("min_lr", min_lr);
  finite("grad_clip", grad_clip);
  finite("ema_power", ema_power);
  if (!(beta1 >= 0 && beta1 < 1)) bad("beta1", "must be in [0, 1)");
  if (!(beta2 >= 0 && beta2 < 1)) bad("beta2", "must be in [0, 1)");
  if (!(ema_max_decay >= 0 && ema_max_decay <= 1)) bad("ema_max_decay", "must be in [0, 1]");
  if (!(weight_decay >= 0)) bad("weight_decay", "must be >= 0");
  if (!(min_lr >= 0)) bad("min_lr", "must be >= 0");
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

// One list of fields drives both directions of the JSON conversion. (Not clang-formatted: it
// reflowed the list differently on every run.)
// clang-format off
#define SYMFLOW_FM_CONFIG_FIELDS(X)                                                    \
  X(symaug_mode) X(equivreg_lambda) X(equivnet_arch)                                   \
  X(obs_horizon) X(pred_horizon) X(action_horizon)                                     \
  X(arch) X(width) X(depth) X(time_dim) X(time_scale) X(film) X(output) X(act)         \
  X(time_sampling) X(integration_steps)                                                \
  X(norm_symmetric) X(val_fraction) X(only_successful)                                 \
  X(steps) X(batch_size) X(lr) X(weight_decay) X(beta1) X(beta2) X(warmup_steps)       \
  X(min_lr) X(grad_clip) X(ema_power) X(ema_max_decay)                                 \
  X(seed) X(threads) X(log_every) X(val_every) X(checkpoint_every) X(budget)
// clang-format on

// The transformer's sizes are written only for arch "transformer", so the config.json of an MLP
// run stays what it was before they existed (resuming such a run compares every saved field).
#define SYMFLOW_FM_TRANSFORMER_FIELDS(X) X(tf_width) X(tf_layers) X(heads)

nlohmann::json to_json(const TrainConfig& c) {
  nlohmann::json j;
  j["method"] = method_name(c.method);
  j["integrator"] = integrator_name(c.integrator);
  j["norm"] = norm_stats_name(c.norm);
#define X(f) j[#f] = c.f;
  SYMFLOW_FM_CONFIG_FIELDS(X)
  if (c.arch == "transformer") {
    SYMFLOW_FM_TRANSFORMER_FIELDS(X)
  }
  // Only when set, so every run made before the field existed keeps its config.json (and
  // resumes).
  if (c.equivreg_stop_grad) {
    X(equivreg_stop_grad)
  }
#undef X
  return j;
}

namespace {

// A JSON value for an error message, at most ~60 characters (invalid UTF-8 replaced).
std::string short_dump(const nlohmann::json& v) {
  std::string s = v.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  if (s.size() > 60) s = s.substr(0, 57) + "...";
  return s;
}

// Field `key` of type T, strictly: a bool must be true/false, a string a string, a floating-point
// field a number, an integer field an integer (or a float with an integral value, as `--set
// steps=1e4` gives) within T's range. nlohmann's own get<int>() would truncate 3.7 to 3 and
// convert 1e30 with undefined behaviour.
template <class T>
T read_field(const nlohmann::json& v, const std::string& key) {
  auto bad = [&](const std::string& expected) -> T {
    throw std::invalid_argument("train config: field '" + key + "': expected " + expected +
                                ", got " + short_dump(v));
  };
  if constexpr (std::is_same_v<T, bool>) {
    return v.is_boolean() ? v.get<bool>() : bad("true or false");
  } else if constexpr (std::is_same_v<T, std::string>) {
    return v.is_string() ? v.get<std::string>() : bad("a string");
  } else if constexpr (std::is_floating_point_v<T>) {
    return v.is_number() ? v.get<T>() : bad("a number");
  } else {
    static_assert(std::is_integral_v<T>);
    const std::string range = "an integer in [" + std::to_string(std::numeric_limits<T>::min()) +
                              ", " + std::to_string(std::numeric_limits<T>::max()) + "]";
    if (v.is_number_unsigned()) {
      const uint64_t u = v.get<uint64_t>();
      if (u > static_cast<uint64_t>(std::numeric_limits<T>::max())) return bad(range);
      return static_cast<T>(u);
    }
    if (v.is_number_integer()) {
      const int64_t i = v.get<int64_t>();
      if (i < 0 && !std::is_signed_v<T>) return bad(range);
      if (std::is_signed_v<T> && (i < static_cast<int64_t>(std::numeric_limits<T>::min()) ||
                                  i > static_cast<int64_t>(std::numeric_limits<T>::max())))
        return bad(range);
      return static_cast<T>(i);
    }
    if (v.is_number_float()) {
      const double d = v.get<double>();
      // Compare in double; the bounds are exact powers of two (+-1 for the maximum).
      const double lo = static_cast<double>(std::numeric_limits<T>::min());
      const double hi_excl = 2.0 * (static_cast<double>(std::numeric_limits<T>::max() / 2 + 1));
      if (std::isfinite(d) && std::trunc(d) == d && d >= lo && d < hi_excl)
        return static_cast<T>(d);
    }
    return bad(range);
  }
}

}  // namespace

TrainConfig train_config_from_json(const nlohmann::json& j, TrainConfig c) {
  if (!j.is_object())
    throw std::invalid_argument("train config: expected a JSON object, got " + short_dump(j));
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    if (key == "method") {
      c.method = parse_method(read_field<std::string>(*it, key));
      continue;
    }
    if (key == "integrator") {
      c.integrator = parse_integrator(read_field<std::string>(*it, key));
      continue;
    }
    if (key == "norm") {
      c.norm = parse_norm_stats(read_field<std::string>(*it, key));
      continue;
    }
#define X(f)                                                                \
  if (key == #f) {                                                          \
    c.f = read_field<std::remove_cv_t<decltype(TrainConfig::f)>>(*it, key); \
    continue;                                                               \
  }
    SYMFLOW_FM_CONFIG_FIELDS(X)
    SYMFLOW_FM_TRANSFORMER_FIELDS(X)
    X(equivreg_stop_grad)
#undef X
    throw std::invalid_argument("train config: unknown field '" + key + "'");
  }
  return c;
}

}  // namespace symflow::fm
