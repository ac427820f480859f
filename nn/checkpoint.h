// Checkpoints: parameters, optimiser state and EMA weights in one safetensors file.
//
// Names in a training checkpoint:
//   "model.<param name>"                     parameter values (e.g.
//   "model.blocks.0.attn.wq.weight") "optimizer.<param name>.<slot>"          optimiser buffers
//   (exp_avg, exp_avg_sq, momentum_buffer) "ema.<param name>"                       EMA weights
// and metadata "optimizer.kind", "optimizer.step", "optimizer.lr", "ema.num_updates", plus any
// string metadata of the caller. Restoring all of it resumes training exactly: the same steps
// after a save/load give bit-identical weights.
//
// Loading is strict: every expected tensor must be present with the same shape and dtype, and no
// tensor under the same prefix may be left over; errors name the tensor, e.g.
//   "checkpoint 'run/ckpt.safetensors': missing tensor 'model.mlp.layers.2.bias'"
//   "checkpoint '...': tensor 'model.head.weight': shape (2, 128) in the file vs (2, 64) expected"
//
// Example:
//   nn::save_checkpoint("ckpt.safetensors", model.parameters(), &opt, &ema, {{"epoch", "3"}});
//   auto meta = nn::load_checkpoint("ckpt.safetensors", model.parameters(), &opt, &ema);
#pragma once

#include <map>
#include <string>
#include <type_traits>

#include "nn/optim.h"
#include "nn/safetensors.h"

namespace symflow::nn {

using Metadata = std::map<std::string, std::string>;

// T is deduced from the parameter list alone, so that an AdamW<float>* or a nullptr converts.
template <class X>
using NoDeduce = std::type_identity_t<X>;

// Stores each parameter's value as prefix + Param::name.
template <class T>
void put_params(SafeTensors& st, const ParamList<T>& params, const std::string& prefix = "");
// Reads every parameter from prefix + Param::name. Throws on a missing tensor, a shape or dtype
// mismatch, a duplicate parameter name, or (when strict) a tensor under `prefix` in the file that
// no parameter claims.
template <class T>
void get_params(const SafeTensors& st, const ParamList<T>& params, const std::string& prefix = "",
                bool strict = true);

// Optimiser buffers under prefix ("optimizer." by default) and its kind/step/lr in metadata.
template <class T>
void put_optimizer(SafeTensors& st, Optimizer<T>& opt, const std::string& prefix = "optimizer.");
// Throws if the file's optimiser kind differs from opt.kind(); restores step count and lr.
template <class T>
void get_optimizer(const SafeTensors& st, Optimizer<T>& opt,
                   const std::string& prefix = "optimizer.");

template <class T>
void put_ema(SafeTensors& st, EMA<T>& ema, const std::string& prefix = "ema.");
template <class T>
void get_ema(const SafeTensors& st, EMA<T>& ema, const std::string& prefix = "ema.");

// Parameters only: a plain safetensors file of the parameters under their own names
// (what a Python user loads into a model).
template <class T>
void save_params(const std::string& path, const ParamList<T>& params, const Metadata& meta = {});
template <class T>
Metadata load_params(const std::string& path, const ParamList<T>& params);

// A full training checkpoint (opt and ema may be null). load_checkpoint returns the metadata.
template <class T>
void save_checkpoint(const std::string& path, const ParamList<T>& params,
                     NoDeduce<Optimizer<T>>* opt, NoDeduce<EMA<T>>* ema, const Metadata& meta = {});
template <class T>
Metadata load_checkpoint(const std::string& path, const ParamList<T>& params,
                         NoDeduce<Optimizer<T>>* opt, NoDeduce<EMA<T>>* ema);

}  // namespace symflow::nn
