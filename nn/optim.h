// Optimisers over a list of parameters: SGD (with momentum), Adam, AdamW.
//
// Each optimiser keeps a list of Param<T>* (not owned) and its own state buffers, which are
// allocated once in the constructor; step() is a single fused pass over every element of every
// parameter and allocates nothing. Gradients are read from Param::grad, which backward()
// accumulates into (+=); zero_grad() sets them to zero (one fill per parameter).
//
// Semantics follow PyTorch's torch.optim (so numbers carry over):
//   SGD:   g += wd p;  buf = momentum buf + (1 - dampening) g  (buf = g on the first step);
//          d = nesterov ? g + momentum buf : buf;  p -= lr d
//   Adam:  g += wd p (L2, coupled);  m = b1 m + (1-b1) g;  v = b2 v + (1-b2) g^2;
//          p -= lr/(1-b1^t) * m / (sqrt(v)/sqrt(1-b2^t) + eps)
//   AdamW: p *= 1 - lr wd (decoupled), then the Adam update without the L2 term.
//
// Example:
//   nn::AdamW<float> opt(model.parameters(), {.lr = 1e-4});
//   for (...) { opt.zero_grad(); ...forward, backward...; opt.step(); }
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "autodiff/tensor.h"

namespace symflow::nn {

template <class T>
using ParamList = std::vector<ad::Param<T>*>;

// One named state buffer of an optimiser (for checkpoints): e.g. {"exp_avg", &tensor}.
template <class T>
struct OptimizerState {
  std::string param_name;  // the Param::name the buffer belongs to
  std::string slot;        // "momentum_buffer", "exp_avg", "exp_avg_sq"
  ad::Tensor<T>* buffer;   // same shape as the parameter
};

// The interface the trainer and checkpoints use.
template <class T>
class Optimizer {
 public:
  explicit Optimizer(ParamList<T> params);
  virtual ~Optimizer() = default;
  Optimizer(const Optimizer&) = delete;
  Optimizer& operator=(const Optimizer&) = delete;

  // One update of every parameter from its gradient; increments step_count().
  virtual void step() = 0;
  // Sets every gradient to zero.
  void zero_grad();

  virtual double lr() const = 0;
  virtual void set_lr(double lr) = 0;
  // A short name for checkpoint metadata ("sgd", "adam", "adamw").
  virtual const char* kind() const = 0;

  // Number of step() calls so far (Adam's bias correction uses it; restored by checkpoints).
  int64_t step_count() const { return step_; }
  void set_step_count(int64_t s) { step_ = s; }

  const ParamList<T>& params() const { return params_; }
  // Every state buffer, in a fixed order (parameter order, then slot order).
  virtual std::vector<OptimizerState<T>> state() = 0;

 protected:
  ParamList<T> params_;
  int64_t step_ = 0;
};

struct SGDOptions {
  double lr = 1e-2;           // learning rate
  double momentum = 0.0;      // 0 disables the momentum buffer (plain SGD)
  double dampening = 0.0;     // scales the new gradient in the momentum buffer by (1 - dampening)
  double weight_decay = 0.0;  // L2 penalty added to the gradient: g += wd p
  bool nesterov = false;      // Nesterov momentum (needs momentum > 0 and dampening == 0)
};

template <class T>
class SGD : public Optimizer<T> {
 public:
  SGD(ParamList<T> params, SGDOptions options = {});
  void step() override;
  double lr() const override { return opt_.lr; }
  void set_lr(double lr) override { opt_.lr = lr; }
  const char* kind() const override { return "sgd"; }
  std::vector<OptimizerState<T>> state() override;
  const SGDOptions& options() const { return opt_; }

 private:
  SGDOptions opt_;
  std::vector<ad::Tensor<T>> momentum_;  // one per parameter when momentum > 0, else empty
};

struct AdamOptions {
  double lr = 1e-3;           // learning rate
  double beta1 = 0.9;         // decay of the first moment
  double beta2 = 0.999;       // decay of the second moment
  double eps = 1e-8;          // added to sqrt(v_hat)
  double weight_decay = 0.0;  // Adam: L2 added to the gradient; AdamW: decoupled decay
};

// Adam (decoupled = false) and AdamW (decoupled = true) share one kernel.
template <class T>
class Adam : public Optimizer<T> {
 public:
  Adam(ParamList<T> params, AdamOptions options = {}) : Adam(std::move(params), options, false) {}
  void step() override;
  double lr() const override { return opt_.lr; }
  void set_lr(double lr) override { opt_.lr = lr; }
  const char* kind() const override { return decoupled_ ? "adamw" : "adam"; }
  std::vector<OptimizerState<T>> state() override;
  const AdamOptions& options() const { return opt_; }

 protected:
  Adam(ParamList<T> params, AdamOptions options, bool decoupled);

 private:
  AdamOptions opt_;
  bool decoupled_;
  std::vector<ad::Tensor<T>> m_;  // first moments, one per parameter
  std::vector<ad::Tensor<T>> v_;  // second moments, one per parameter
};

// AdamW defaults follow torch.optim.AdamW: weight_decay = 0.01.
struct AdamWOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 1e-2;  // decoupled: p *= 1 - lr * weight_decay before the Adam step
};

template <class T>
class AdamW : public Adam<T> {
 public:
  AdamW(ParamList<T> params, AdamWOptions o = {})
      : Adam<T>(std::move(params), AdamOptions{o.lr, o.beta1, o.beta2, o.eps, o.weight_decay},
                true) {}
};

// Cosine learning-rate schedule with linear warm-up (as diffusers' get_cosine_schedule_with_warmup,
// used by Diffusion Policy), with an optional floor:
//   step < warmup:  lr = base_lr * step / warmup
//   else:           p = (step - warmup) / (total - warmup) clamped to [0, 1]
//                   lr = min_lr + (base_lr - min_lr) * 0.5 * (1 + cos(pi * p))
struct CosineScheduleOptions {
  double base_lr = 1e-4;         // peak learning rate, reached at the end of warm-up
  int64_t warmup_steps = 500;    // linear ramp from 0 (Diffusion Policy uses 500)
  int64_t total_steps = 100000;  // cosine reaches min_lr here and stays there
  double min_lr = 0.0;           // floor of the cosine
};

class CosineSchedule {
 public:
  explicit CosineSchedule(CosineScheduleOptions options = {});
  // The learning rate to use for optimiser step number `step` (0-based).
  double lr(int64_t step) const;
  const CosineScheduleOptions& options() const { return opt_; }

 private:
  CosineScheduleOptions opt_;
};

// Global-norm gradient clipping (as torch.nn.utils.clip_grad_norm_): the L2 norm of all gradients
// together is computed (in double); if it exceeds max_norm every gradient is scaled by
// max_norm / (norm + 1e-6). Returns the norm before clipping. A non-finite norm throws (naming
// the first parameter with a non-finite gradient), since scaling would silently spread NaNs.
template <class T>
double clip_grad_norm(const ParamList<T>& params, double max_norm);

// The global L2 norm of the gradients (double accumulation).
template <class T>
double grad_norm(const ParamList<T>& params);

// Exponential moving average of weights with Diffusion Policy's warm-up (its EMAModel):
//   s = max(0, updates - update_after_step - 1)   (updates counted before this one)
//   decay = s <= 0 ? 0 : clamp(1 - (1 + s / inv_gamma)^-power, min_decay, max_decay)
//   ema = decay * ema + (1 - decay) * param
// The shadow copies are allocated once in the constructor; update() allocates nothing.
struct EMAOptions {
  int64_t update_after_step = 0;  // updates before which the EMA just copies the weights
  double inv_gamma = 1.0;         // time scale of the warm-up
  double power = 2.0 / 3.0;       // 2/3 suits short runs; 3/4 for very long ones
  double min_decay = 0.0;         // lower clamp of the decay
  double max_decay = 0.9999;      // upper clamp of the decay
};

template <class T>
class EMA {
 public:
  EMA(ParamList<T> params, EMAOptions options = {});
  // The decay the next update() will use.
  double decay() const;
  // ema = decay * ema + (1 - decay) * param for every parameter; then counts one update.
  void update();
  // Copies the averaged weights into the parameters (e.g. for evaluation).
  void copy_to(const ParamList<T>& params) const;
  // Exchanges averaged weights and parameter values in place (swap back to resume training).
  void swap_with_params();

  int64_t num_updates() const { return updates_; }
  void set_num_updates(int64_t n) { updates_ = n; }
  // Shadow buffers in parameter order, named by the parameter they follow.
  std::vector<OptimizerState<T>> state();
  const ParamList<T>& params() const { return params_; }
  const EMAOptions& options() const { return opt_; }

 private:
  ParamList<T> params_;
  EMAOptions opt_;
  std::vector<ad::Tensor<T>> shadow_;
  int64_t updates_ = 0;
};

}  // namespace symflow::nn
