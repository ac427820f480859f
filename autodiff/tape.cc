#include "autodiff/tape.h"

#include <cstring>
#include <string>

#include "autodiff/kernels.h"

namespace symflow::ad {

namespace detail {
void fail(const std::string& who, const std::string& what) {
  throw std::invalid_argument(who + ": " + what);
}
}  // namespace detail

const char* op_name(Op op) {
  switch (op) {
    case Op::kInput:
      return "input";
    case Op::kConstant:
      return "constant";
    case Op::kParam:
      return "param";
    case Op::kMatMul:
      return "matmul";
    case Op::kBatchMatMul:
      return "bmm";
    case Op::kLinear:
      return "linear";
    case Op::kC2Linear:
      return "c2_linear";
    case Op::kAdd:
      return "add";
    case Op::kSub:
      return "sub";
    case Op::kMul:
      return "mul";
    case Op::kDiv:
      return "div";
    case Op::kAddRow:
      return "add_row";
    case Op::kMulRow:
      return "mul_row";
    case Op::kAddCol:
      return "add_col";
    case Op::kMulCol:
      return "mul_col";
    case Op::kScale:
      return "scale";
    case Op::kAddScalar:
      return "add_scalar";
    case Op::kExp:
      return "exp";
    case Op::kLog:
      return "log";
    case Op::kSqrt:
      return "sqrt";
    case Op::kSquare:
      return "square";
    case Op::kAct:
      return "activation";
    case Op::kSumAll:
      return "sum";
    case Op::kMeanAll:
      return "mean";
    case Op::kSumAxis:
      return "sum(axis)";
    case Op::kMeanAxis:
      return "mean(axis)";
    case Op::kReshape:
      return "reshape";
    case Op::kTranspose:
      return "transpose";
    case Op::kConcat:
      return "concat";
    case Op::kSlice:
      return "slice";
    case Op::kIndexSelect:
      return "index_select";
    case Op::kGatherCols:
      return "gather_cols";
    case Op::kSoftmax:
      return "softmax";
    case Op::kLogSoftmax:
      return "log_softmax";
    case Op::kRMSNorm:
      return "rms_norm";
    case Op::kLayerNorm:
      return "layer_norm";
    case Op::kAttention:
      return "attention";
    case Op::kC2Attention:
      return "c2_attention";
    case Op::kMSE:
      return "mse";
    case Op::kWeightedMSE:
      return "weighted_mse";
    case Op::kRepeat:
      return "repeat";
    case Op::kCustom:
      return "custom";
  }
  return "?";
}

const char* act_name(Act act) {
  switch (act) {
    case Act::kNone:
      return "none";
    case Act::kReLU:
      return "relu";
    case Act::kSiLU:
      return "silu";
    case Act::kGELU:
      return "gelu";
    case Act::kGELUErf:
      return "gelu_erf";
    case Act::kTanh:
      return "tanh";
    case Act::kSigmoid:
      return "sigmoid";
    case Act::kMish:
      return "mish";
  }
  return "?";
}

Act parse_act(const std::string& name) {
  for (Act a : {Act::kNone, Act::kReLU, Act::kSiLU, Act::kGELU, Act::kGELUErf, Act::kTanh,
                Act::kSigmoid, Act::kMish})
    if (name == act_name(a)) return a;
  throw std::invalid_argument("parse_act: unknown activation '" + name +
                              "' (expected none, relu, silu, gelu, gelu_erf, tanh, sigmoid, mish)");
}

void throw_invalid_var(const char* what) {
  detail::fail(what, "invalid (default-constructed) Var");
}

template <class T>
Tape<T>::Tape(int64_t node_capacity, int64_t arena_elems) : arena_(arena_elems) {
  nodes_.reserve(static_cast<std::size_t>(node_capacity));
  live_.reserve(static_cast<std::size_t>(node_capacity));
  lists_.reserve(1024);
}

template <class T>
void Tape<T>::check(Var<T> v, const char* who) const {
  if (!v.valid()) detail::fail(who, "invalid (default-constructed) Var");
  if (v.tape != this) detail::fail(who, "Var from a different tape");
  if (v.gen != generation_)
    detail::fail(who, "Var recorded before Tape::clear() (generation " + std::to_string(v.gen) +
                          ", the tape is at " + std::to_string(generation_) +
                          "): record it again after clear()");
  if (v.id >= size()) detail::fail(who, "Var id " + std::to_string(v.id) + " not on the tape");
}

template <class T>
Var<T> Tape<T>::push(const Node<T>& n) {
  if (nodes_.size() == nodes_.capacity()) ++heap_growths_;
  nodes_.push_back(n);
  return Var<T>{this, static_cast<int32_t>(nodes_.size() - 1), generation_};
}

template <class T>
T* Tape<T>::mutable_value(Var<T> v) {
  check(v, "mutable_value");
  T* p = nodes_[v.id].out;
  if (p == nullptr && nodes_[v.id].shape.numel() > 0)
    detail::fail("mutable_value", std::string("node ") + std::to_string(v.id) + " (op " +
                                      op_name(nodes_[v.id].op) + ") is read-only");
  return p;
}

template <class T>
Var<T> Tape<T>::uninitialized_constant(Shape shape) {
  return record(Op::kConstant, shape, {}, "uninitialized_constant");
}

template <class T>
Var<T> Tape<T>::record(Op op, Shape shape, std::initializer_list<Var<T>> inputs, const char* who) {
  if (inputs.size() > 4) detail::fail(who, "more than 4 inputs");
  Node<T> n;
  n.op = op;
  n.shape = shape;
  bool rg = false;
  int k = 0;
  for (const Var<T>& v : inputs) {
    if (v.valid()) {
      check(v, who);
      n.in[k] = v.id;
      rg = rg || nodes_[v.id].requires_grad;
    }
    ++k;
  }
  n.requires_grad = rg && grad_enabled_;
  const int64_t numel = shape.numel();
  n.out = arena_.alloc(numel);
  n.value = n.out;
  if (n.requires_grad) {
    n.grad = arena_.alloc(numel);
    n.zero_grad = true;
  }
  n.grad_owner = static_cast<int32_t>(nodes_.size());
  return push(n);
}

template <class T>
Var<T> Tape<T>::record_alias(Op op, Shape shape, Var<T> of, const char* who) {
  check(of, who);
  Node<T> n;
  n.op = op;
  n.shape = shape;
  n.in[0] = of.id;
  n.requires_grad = nodes_[of.id].requires_grad;
  n.value = nodes_[of.id].value;
  n.out = nodes_[of.id].out;
  n.grad = nodes_[of.id].grad;
  n.zero_grad = false;  // the aliased node's buffer is initialised (or owned) by that node
  n.grad_owner = nodes_[of.id].grad_owner;
  return push(n);
}

template <class T>
int64_t Tape<T>::push_list(const int32_t* data, int64_t n) {
  const int64_t off = static_cast<int64_t>(lists_.size());
  if (lists_.size() + n > lists_.capacity()) ++heap_growths_;
  lists_.insert(lists_.end(), data, data + n);
  return off;
}

template <class T>
Var<T> Tape<T>::input(const T* data, Shape shape, bool requires_grad) {
  Node<T> n;
  n.op = Op::kInput;
  n.shape = shape;
  n.out = arena_.alloc(shape.numel());
  n.value = n.out;
  if (shape.numel() > 0) std::memcpy(n.out, data, sizeof(T) * shape.numel());
  n.requires_grad = requires_grad && grad_enabled_;
  if (n.requires_grad) {
    n.grad = arena_.alloc(shape.numel());
    n.zero_grad = true;
  }
  n.grad_owner = static_cast<int32_t>(nodes_.size());
  return push(n);
}

template <class T>
Var<T> Tape<T>::input(const Tensor<T>& t, bool requires_grad) {
  return input(t.data(), t.shape(), requires_grad);
}

template <class T>
Var<T> Tape<T>::constant(const T* data, Shape shape) {
  Var<T> v = input(data, shape, false);
  nodes_[v.id].op = Op::kConstant;
  return v;
}

template <class T>
Var<T> Tape<T>::constant(const Tensor<T>& t) {
  return constant(t.data(), t.shape());
}

template <class T>
Var<T> Tape<T>::full(Shape shape, T value) {
  Var<T> v = record(Op::kConstant, shape, {}, "full");
  T* p = nodes_[v.id].out;
  for (int64_t i = 0; i < shape.numel(); ++i) p[i] = value;
  return v;
}

template <class T>
Var<T> Tape<T>::param(const Param<T>& p) {
  Node<T> n;
  n.op = Op::kParam;
  n.shape = p.value.shape();
  n.value = p.value.data();  // n.out stays nullptr: a param leaf is read-only
  n.requires_grad = grad_enabled_;
  if (grad_enabled_) {
    if (p.grad.shape() != p.value.shape()) {
      p.grad.resize(p.value.shape());
      p.grad.fill(T(0));
    }
    n.grad = p.grad.data();
  }
  n.zero_grad = false;  // Param::grad accumulates across backward() calls
  n.grad_owner = static_cast<int32_t>(nodes_.size());
  return push(n);
}

template <class T>
Var<T> Tape<T>::custom(std::initializer_list<Var<T>> inputs, Shape out_shape,
                       CustomBackwardFn<T> bw, const void* ctx) {
  Var<T> v = record(Op::kCustom, out_shape, inputs, "custom");
  nodes_[v.id].custom = bw;
  nodes_[v.id].ctx = ctx;
  return v;
}

template <class T>
T Tape<T>::item(Var<T> v) const {
  check(v, "item");
  if (nodes_[v.id].shape.numel() != 1)
    detail::fail("item", "expected a scalar, got shape " + nodes_[v.id].shape.str());
  return nodes_[v.id].value[0];
}

template <class T>
Tensor<T> Tape<T>::value_tensor(Var<T> v) const {
  check(v, "value_tensor");
  const Node<T>& n = nodes_[v.id];
  Tensor<T> t(n.shape);
  if (n.shape.numel() > 0) std::memcpy(t.data(), n.value, sizeof(T) * n.shape.numel());
  return t;
}

template <class T>
TapeStats Tape<T>::stats() const {
  TapeStats s;
  s.nodes = size();
  s.node_capacity = static_cast<int64_t>(nodes_.capacity());
  s.arena_used = arena_.used();
  s.arena_capacity = arena_.capacity();
  s.arena_allocations = arena_.allocations();
  s.list_capacity = static_cast<int64_t>(lists_.capacity());
  s.heap_growths = heap_growths_;
  return s;
}

template <class T>
void Tape<T>::clear() {
  ++generation_;
  if (generation_ == 0) generation_ = 1;  // 0 is the default Var's, never a tape's
  nodes_.clear();
  lists_.clear();
  arena_.reset();
}

template <class T>
void Tape<T>::backward(Var<T> loss) {
  check(loss, "backward");
  if (nodes_[loss.id].shape.numel() != 1)
    detail::fail("backward", "loss must be a scalar (numel 1), got shape " +
                                 nodes_[loss.id].shape.str() + "; pass a seed gradient instead");
  const T one = T(1);
  backward(loss, &one);
}

template <class T>
void Tape<T>::backward(Var<T> out, const T* seed) {
  check(out, "backward");
  Node<T>& root = nodes_[out.id];
  if (!root.requires_grad)
    detail::fail("backward", std::string("output (op ") + op_name(root.op) +
                                 ") does not depend on any parameter or grad-requiring input" +
                                 (grad_enabled_ ? "" : " (grad mode is off)"));
  // Mark the nodes on a path to the output.
  const int32_t last = out.id;
  if (live_.size() < nodes_.size()) {
    if (live_.capacity() < nodes_.size()) ++heap_growths_;
    live_.resize(nodes_.size());
  }
  std::memset(live_.data(), 0, nodes_.size());
  live_[last] = 1;
  for (int32_t i = last; i >= 0; --i) {
    if (!live_[i]) continue;
    const Node<T>& n = nodes_[i];
    for (int j = 0; j < 4; ++j)
      if (n.in[j] >= 0 && nodes_[n.in[j]].requires_grad) live_[n.in[j]] = 1;
    if (n.op == Op::kConcat)
      for (int64_t j = 0; j < n.list_len; ++j) {
        const int32_t id = lists_[n.list + j];
        if (nodes_[id].requires_grad) live_[id] = 1;
      }
  }
  // Gradient buffers become valid lazily (grad_accum / grad_gemm); params already hold their
  // accumulated gradient.
  if (ready_.size() < nodes_.size()) {
    if (ready_.capacity() < nodes_.size()) ++heap_growths_;
    ready_.resize(nodes_.size());
  }
  for (int32_t i = 0; i < size(); ++i) ready_[i] = nodes_[i].op == Op::kParam;
  T* g = grad_accum(last);
  for (int64_t e = 0; e < root.shape.numel(); ++e) g[e] += seed[e];
  run_backward_from(last);
  // Nodes that require grad but received nothing (not on a path to the output): zero.
  for (int32_t i = 0; i < size(); ++i) {
    const Node<T>& n = nodes_[i];
    if (n.requires_grad && n.grad_owner == i && !ready_[i]) grad_accum(i);
  }
}

template <class T>
T* Tape<T>::grad_accum(int32_t id) {
  Node<T>& n = nodes_[id];
  if (!n.requires_grad) return nullptr;
  const int32_t owner = n.grad_owner;
  if (!ready_[owner]) {
    std::memset(nodes_[owner].grad, 0, sizeof(T) * nodes_[owner].shape.numel());
    ready_[owner] = 1;
  }
  return n.grad;
}

template <class T>
T* Tape<T>::grad_gemm(int32_t id, T* beta) {
  Node<T>& n = nodes_[id];
  if (!n.requires_grad) return nullptr;
  const int32_t owner = n.grad_owner;
  *beta = ready_[owner] ? T(1) : T(0);
  ready_[owner] = 1;
  return n.grad;
}

template <class T>
void Tape<T>::run_backward_from(int32_t last) {
  using namespace detail;
  for (int32_t i = last; i >= 0; --i) {
    if (!live_[i]) continue;
    const Node<T>& n = nodes_[i];
    if (!n.requires_grad) continue;
    // The one backward switch.
    switch (n.op) {
      case Op::kInput:
      case Op::kConstant:
      case Op::kParam:
      case Op::kReshape:
        break;  // leaves; reshape aliases its input's gradient
      case Op::kMatMul:
        bw_matmul(*this, n);
        break;
      case Op::kBatchMatMul:
        bw_bmm(*this, n);
        break;
      case Op::kLinear:
        bw_linear(*this, n);
        break;
      case Op::kC2Linear:
        bw_c2_linear(*this, n);
        break;
      case Op::kAdd:
      case Op::kSub:
      case Op::kMul:
      case Op::kDiv:
        bw_binary(*this, n);
        break;
      case Op::kAddRow:
      case Op::kMulRow:
      case Op::kAddCol:
      case Op::kMulCol:
        bw_broadcast(*this, n);
        break;
      case Op::kRepeat:
        bw_repeat(*this, n);
        break;
      case Op::kScale:
      case Op::kAddScalar:
      case Op::kExp:
      case Op::kLog:
      case Op::kSqrt:
      case Op::kSquare:
      case Op::kAct:
        bw_unary(*this, n);
        break;
      case Op::kSumAll:
      case Op::kMeanAll:
      case Op::kSumAxis:
      case Op::kMeanAxis:
        bw_reduce(*this, n);
        break;
      case Op::kTranspose:
        bw_transpose(*this, n);
        break;
      case Op::kConcat:
        bw_concat(*this, n);
        break;
      case Op::kSlice:
        bw_slice(*this, n);
        break;
      case Op::kIndexSelect:
        bw_index_select(*this, n);
        break;
      case Op::kGatherCols:
        bw_gather_cols(*this, n);
        break;
      case Op::kSoftmax:
        bw_softmax(*this, n);
        break;
      case Op::kLogSoftmax:
        bw_log_softmax(*this, n);
        break;
      case Op::kRMSNorm:
        bw_rms_norm(*this, n);
        break;
      case Op::kLayerNorm:
        bw_layer_norm(*this, n);
        break;
      case Op::kAttention:
        bw_attention(*this, n);
        break;
      case Op::kC2Attention:
        bw_c2_attention(*this, n);
        break;
      case Op::kMSE:
      case Op::kWeightedMSE:
        bw_mse(*this, n);
        break;
      case Op::kCustom:
        for (int j = 0; j < 4; ++j)
          if (n.in[j] >= 0) grad_accum(n.in[j]);  // custom kernels may += directly
        n.custom(*this, i, n.ctx);
        break;
    }
  }
}

template class Tape<float>;
template class Tape<double>;

}  // namespace symflow::ad
