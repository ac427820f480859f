// The reverse-mode tape.
//
// A Tape<T> records ops in execution order. Each node is an op enum plus a small payload (input
// ids, sizes, flags, a few scalars); values and gradients live in one arena that the tape owns.
// clear() forgets the nodes but keeps the arena, so a training step that records the same graph
// again allocates nothing (the arena and node array only grow on the first step). backward()
// walks the nodes in reverse and dispatches each through one switch.
//
// Usage (one training step):
//   tape.clear();
//   Var<float> x = tape.input(xbuf.data(), {B, D});       // copied into the arena
//   Var<float> W = tape.param(layer.weight);                // gradient flows into Param::grad
//   Var<float> y = linear(x, W, tape.param(layer.bias), Act::kSiLU);
//   Var<float> loss = mse(y, target);
//   tape.backward(loss);                                    // accumulates (+=) into Param::grad
#pragma once

#include <cstdint>
#include <vector>

#include "autodiff/tensor.h"

namespace symflow::ad {

template <class T>
class Tape;

// A handle to a node of a tape: cheap to copy, valid until the tape is cleared.
template <class T>
struct Var {
  Tape<T>* tape = nullptr;
  int32_t id = -1;

  bool valid() const { return tape != nullptr && id >= 0; }
  const Shape& shape() const;
  int64_t numel() const { return shape().numel(); }
  const T* value() const;  // forward value (numel)
  T* grad() const;         // gradient buffer (numel); filled by backward()
};

}  // namespace symflow::ad
