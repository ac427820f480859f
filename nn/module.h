// Module<T>: the base of every network layer — named parameters collected recursively and a
// visitor over parameters.
//
// Model and workspace apart (MuJoCo's mjModel / mjData): forward() is const. It reads the
// parameters and the structure fixed at construction, and records every per-call buffer on the
// input's tape (its arena), never in the module, so any number of threads, each with its own
// tape, may run one module at once (with grad mode off; a training step adds into Param::grad).
//
// A module owns its parameters (stable addresses: optimisers and the tape keep pointers to
// them) and registers its sub-modules, which are its own members (not owned through the
// registry). Modules are therefore neither copyable nor movable; hold them by value in their
// parent or by std::unique_ptr.
//
// Names are dotted paths from the root: the MLP held as "mlp" by a model names its first weight
// "mlp.layers.0.weight". parameters() writes these full names into each Param::name, so that
// optimiser state and checkpoints use them.
//
// forward() of every module takes Var<T> and returns Var<T>, recording on the input's tape:
//   ad::Tape<float> tape;
//   nn::Rng rng(0);
//   nn::MLP<float> mlp({74, 512, 512, 32}, rng, {.act = ad::Act::kSiLU});
//   ad::Var<float> y = mlp.forward(tape.input(x.data(), {256, 74}));
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "autodiff/ops.h"
#include "autodiff/tape.h"
#include "nn/optim.h"

namespace symflow::nn {

template <class T>
class Module {
 public:
  Module() = default;
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  using Visitor = std::function<void(const std::string& name, ad::Param<T>& p)>;
  // Calls f(full name, param) for every parameter, own parameters first (in registration
  // order), then each sub-module's (in registration order).
  void visit_parameters(const Visitor& f, const std::string& prefix = "");
  // Every parameter, in visit order; also sets each Param::name to its full name under prefix.
  ParamList<T> parameters(const std::string& prefix = "");
  std::vector<std::pair<std::string, ad::Param<T>*>> named_parameters(
      const std::string& prefix = "");
  // Total number of scalar parameters.
  int64_t num_parameters();

  // Sub-modules in registration order, with their local names.
  const std::vector<std::pair<std::string, Module*>>& children() const { return children_; }

 protected:
  // A new parameter of this module (zero-filled), named `name` locally.
  ad::Param<T>& add_param(const std::string& name, ad::Shape shape);
  // Registers a sub-module (a member of the derived class, or owned by it through a pointer);
  // its parameters are named "<name>.<...>".
  void add_module(const std::string& name, Module* child);

 private:
  // (local name, parameter); Param::name may hold the full name once parameters() ran.
  std::vector<std::pair<std::string, std::unique_ptr<ad::Param<T>>>> params_;
  std::vector<std::pair<std::string, Module*>> children_;
};

// A module with one input and one output (layers, norms, MLPs, encoder layers), so that a
// container can hold any of them.
template <class T>
class UnaryModule : public Module<T> {
 public:
  virtual ad::Var<T> forward(ad::Var<T> x) const = 0;
};

// A Var for parameter p on the tape of x (the tape that x was recorded on).
template <class T>
ad::Var<T> param_on(ad::Var<T> x, const ad::Param<T>& p) {
  if (!x.valid()) throw std::invalid_argument("param_on: invalid (default-constructed) Var");
  return x.tape->param(p);
}

}  // namespace symflow::nn
