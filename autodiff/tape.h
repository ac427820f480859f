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
//
// Gradient bookkeeping:
//  - A node "requires grad" when it is a param leaf, an input recorded with requires_grad=true,
//    or any of its inputs requires grad (and the tape's grad mode is on). Only such nodes get a
//    gradient buffer, and backward() only runs kernels for nodes that require grad AND lie on a
//    path to the seeded output, so inputs and constants cost nothing.
//  - A param leaf points at Param::value (no copy) and its gradient buffer IS Param::grad, so
//    backward() accumulates (+=) straight into it; zeroing it is the optimiser's job.
//  - Every other gradient buffer is initialised lazily during backward(): the first kernel that
//    contributes to it either writes it outright (GEMMs with beta = 0) or zeroes it just before
//    accumulating (grad_accum), so no separate zeroing pass over all gradients is made. After
//    backward() returns, every grad-requiring node's buffer holds its gradient (zero if nothing
//    reached it).
#pragma once

#include <cstdint>
#include <cstdlib>
#include <initializer_list>
#include <new>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "autodiff/tensor.h"

namespace symflow::ad {

template <class T>
class Tape;

// A handle to a node of a tape: cheap to copy, valid until the tape is cleared. `gen` is the
// tape's generation when the node was recorded (Tape::clear() starts a new one), so a Var kept
// across clear() is refused with an error instead of reading whatever node now has its id.
template <class T>
struct Var {
  Tape<T>* tape = nullptr;
  int32_t id = -1;
  uint32_t gen = 0;

  bool valid() const { return tape != nullptr && id >= 0; }
  const Shape& shape() const;
  int64_t numel() const { return shape().numel(); }
  const T* value() const;  // forward value (numel)
  T* grad() const;         // gradient buffer (numel); filled by backward()
                           // (nullptr when the node does not require grad)
};

// Activation fused into linear() and available as activation(); every op over one element.
enum class Act : uint8_t {
  kNone,
  kReLU,
  kSiLU,     // x * sigmoid(x)
  kGELU,     // tanh approximation: 0.5 x (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3)))
  kGELUErf,  // exact: 0.5 x (1 + erf(x / sqrt(2)))  (PyTorch's nn.GELU() default)
  kTanh,
  kSigmoid,
  kMish,  // x * tanh(softplus(x))
};

// The op of a node. Leaves first; the payload each op uses is documented in ops.cc.
enum class Op : uint8_t {
  kInput,     // copied leaf (requires grad only if asked)
  kConstant,  // copied leaf, never requires grad
  kParam,     // points at a Param<T>: value and grad are the Param's own buffers
  kMatMul,
  kBatchMatMul,
  kLinear,
  kC2Linear,  // c2_linear: two-block linear of C2 (Fourier coordinates), optional activation
  kAdd,
  kSub,
  kMul,
  kDiv,
  kAddRow,
  kMulRow,
  kAddCol,
  kMulCol,
  kScale,
  kAddScalar,
  kExp,
  kLog,
  kSqrt,
  kSquare,
  kAct,  // activation (Node::act)
  kSumAll,
  kMeanAll,
  kSumAxis,
  kMeanAxis,
  kReshape,  // aliases its input's value and gradient: backward is a no-op
  kTranspose,
  kConcat,
  kSlice,
  kIndexSelect,
  kGatherCols,
  kSoftmax,
  kLogSoftmax,
  kRMSNorm,
  kLayerNorm,
  kAttention,
  kC2Attention,  // c2_attention: attention on q, k, v in C2 Fourier blocks (one packed input)
  kMSE,
  kWeightedMSE,
  kRepeat,
  kCustom,
};

const char* op_name(Op op);
const char* act_name(Act act);
// "none", "relu", "silu", "gelu" (tanh approx), "gelu_erf", "tanh", "sigmoid", "mish".
// Throws std::invalid_argument naming the string when it is none of them.
Act parse_act(const std::string& name);

// Backward of a user-defined op (Tape::custom): reads tape.node(id) (its inputs, value and
// gradient) and accumulates (+=) into the gradients of the inputs that require grad.
template <class T>
using CustomBackwardFn = void (*)(Tape<T>& tape, int32_t id, const void* ctx);

// One recorded op. The fields an op uses are listed next to its forward in ops.cc.
template <class T>
struct Node {
  Op op = Op::kInput;
  Act act = Act::kNone;
  bool requires_grad = false;
  bool zero_grad = false;  // grad is (re)initialised by each backward() (false: params, aliases)
  int32_t in[4] = {-1, -1, -1, -1};  // input node ids (-1 = unused)
  // The op's payload; each op's forward in ops_*.cc lists the fields it sets.
  int64_t rows =
      0;  // R of an (R, D) view (linear, norms, softmax, broadcasts, gather_cols); M of a GEMM
  int64_t cols = 0;  // D of that view (linear: in features); K (the contracted size) of a GEMM
  int64_t outer = 0, mid = 0,
          inner = 0;            // (outer, mid, inner) view around an axis: repeat
                                // (mid = count), reduce_axis, slice (mid = x's axis), concat
  int64_t start = 0;            // slice: first index along the axis
  int32_t axis = 0, axis2 = 0;  // concat: the axis; transpose: the two axes
  bool trans_a = false, trans_b = false;  // matmul / batch_matmul: operands transposed
  int32_t heads = 0;                      // attention: H
  int64_t head_dim = 0;                   // attention: Dk
  bool mask_batched = false;              // attention: the mask has a batch axis
  int8_t mask_kind = 0;                   // attention: 0 none, 1 additive, 2 boolean
  double scalar = 0;                      // scale / add_scalar constant; attention 1/sqrt(Dk)
  double eps = 0;                         // rms_norm, layer_norm
  Shape shape;                            // shape of value
  const T* value = nullptr;               // forward value (shape.numel()), read by every consumer
  T* out = nullptr;      // the same buffer, writable by the op that made it; nullptr
                         // for param leaves (a Param's value is read-only here)
  T* grad = nullptr;     // gradient (shape.numel()), nullptr unless requires_grad
  T* aux = nullptr;      // saved forward intermediates (op-specific)
  int64_t list = -1;     // offset of an int32 list in the tape's list store
  int64_t list_len = 0;  // its length
  CustomBackwardFn<T> custom = nullptr;
  const void* ctx = nullptr;
  int32_t grad_owner = -1;  // node whose gradient buffer this is (differs for aliases)
};

// Bump allocator for values, gradients and saved intermediates. Blocks are never moved while
// recording (so pointers handed out stay valid); reset() merges all blocks into one so the next
// recording of the same graph fits without any new allocation.
template <class T>
class Arena {
 public:
  explicit Arena(int64_t initial_elems = 1 << 16) : initial_(initial_elems) {}
  Arena(const Arena&) = delete;
  Arena& operator=(const Arena&) = delete;
  ~Arena() {
    for (Block& b : blocks_) std::free(b.data);
  }

  // n elements, 64-byte aligned, uninitialised; valid until reset().
  T* alloc(int64_t n) {
    const int64_t need = round_up(n);
    while (cur_ < blocks_.size() && off_ + need > blocks_[cur_].size) {
      ++cur_;
      off_ = 0;
    }
    if (cur_ == blocks_.size()) {
      int64_t size = std::max<int64_t>(need, initial_);
      if (!blocks_.empty()) size = std::max(size, 2 * blocks_.back().size);
      blocks_.push_back(Block{new_block(size), size});
      off_ = 0;
    }
    T* p = blocks_[cur_].data + off_;
    off_ += need;
    used_ += need;
    return p;
  }
  // Forgets every allocation. If more than one block was needed, replaces them by a single
  // block of the total size (one allocation now, none on the next identical recording).
  void reset() {
    if (blocks_.size() > 1) {
      int64_t total = 0;
      for (Block& b : blocks_) {
        total += b.size;
        std::free(b.data);
      }
      blocks_.clear();
      blocks_.push_back(Block{new_block(total), total});
    }
    cur_ = 0;
    off_ = 0;
    used_ = 0;
  }
  int64_t capacity() const {
    int64_t c = 0;
    for (const Block& b : blocks_) c += b.size;
    return c;
  }
  int64_t used() const { return used_; }
  int64_t allocations() const { return allocations_; }  // blocks ever obtained from the system

 private:
  struct Block {
    T* data;
    int64_t size;
  };
  static int64_t round_up(int64_t n) {
    constexpr int64_t kAlign = 64 / sizeof(T);
    return ((std::max<int64_t>(n, 1) + kAlign - 1) / kAlign) * kAlign;
  }
  T* new_block(int64_t size) {
    void* p = std::aligned_alloc(64, static_cast<std::size_t>(size) * sizeof(T));
    if (!p) throw std::bad_alloc();
    ++allocations_;
    return static_cast<T*>(p);
  }
  std::vector<Block> blocks_;
  std::size_t cur_ = 0;
  int64_t off_ = 0;
  int64_t used_ = 0;
  int64_t initial_;
  int64_t allocations_ = 0;
};

// Memory use of a tape, for tests that prove steady-state recording allocates nothing.
struct TapeStats {
  int64_t nodes = 0;              // nodes recorded since the last clear()
  int64_t node_capacity = 0;      // capacity of the node array
  int64_t arena_used = 0;         // elements handed out since the last clear()
  int64_t arena_capacity = 0;     // elements owned by the arena
  int64_t arena_allocations = 0;  // arena blocks ever allocated
  int64_t list_capacity = 0;      // capacity of the int32 list store
  int64_t heap_growths = 0;       // times the node array or list store had to grow
};

template <class T>
class Tape {
 public:
  // node_capacity nodes are reserved up front; arena_elems is the size of the first arena block
  // (both grow on the first step if needed, then stay).
  explicit Tape(int64_t node_capacity = 1024, int64_t arena_elems = 1 << 18);
  Tape(const Tape&) = delete;
  Tape& operator=(const Tape&) = delete;

  // ---- Leaves ---------------------------------------------------------------------------
  // Copies numel(shape) values from data into the arena. With requires_grad the leaf gets a
  // gradient buffer that backward() fills (read it with grad(v)).
  Var<T> input(const T* data, Shape shape, bool requires_grad = false);
  Var<T> input(const Tensor<T>& t, bool requires_grad = false);
  // Like input(), never requires grad.
  Var<T> constant(const T* data, Shape shape);
  Var<T> constant(const Tensor<T>& t);
  // A constant filled with one value.
  Var<T> full(Shape shape, T value);
  // Points at p.value (no copy, read-only: no op writes a param leaf). With grad mode on,
  // backward() accumulates into p.grad (Param::grad is the gradient accumulator, see tensor.h);
  // if it does not have p.value's shape it is resized and zeroed (first use only). With grad
  // mode off nothing of p is written, so any number of inference tapes may read one model at
  // once. The Param must outlive the recording and its value must not change until backward().
  Var<T> param(const Param<T>& p);

  // ---- Backward -------------------------------------------------------------------------
  // Seeds d loss = 1 for a scalar (numel 1) loss and propagates to every node that requires
  // grad. Throws std::invalid_argument if loss is not scalar.
  void backward(Var<T> loss);
  // Seeds d out = seed (out.numel() values).
  void backward(Var<T> out, const T* seed);

  // Forgets all nodes and starts a new generation (every Var recorded before is refused);
  // keeps the node array, arena and list capacity.
  void clear();
  uint32_t generation() const { return generation_; }

  // With grad mode off nothing requires grad (inference: params are read, no gradient buffers
  // are allocated and backward() throws). Default on.
  void set_grad_enabled(bool on) { grad_enabled_ = on; }
  bool grad_enabled() const { return grad_enabled_; }

  // ---- Access ---------------------------------------------------------------------------
  const Shape& shape(Var<T> v) const { return checked(v, "shape").shape; }
  const T* value(Var<T> v) const { return checked(v, "value").value; }
  T* grad(Var<T> v) const { return checked(v, "grad").grad; }
  bool requires_grad(Var<T> v) const { return checked(v, "requires_grad").requires_grad; }
  // The value of a scalar (numel 1) node.
  T item(Var<T> v) const;
  // A copy of the value.
  Tensor<T> value_tensor(Var<T> v) const;
  int64_t size() const { return static_cast<int64_t>(nodes_.size()); }
  TapeStats stats() const;

  // ---- Extension: a user-defined op -----------------------------------------------------
  // Records a node of shape out_shape with up to 4 inputs; the caller writes its value through
  // mutable_value(). backward calls bw(tape, id, ctx) if the node requires grad.
  Var<T> custom(std::initializer_list<Var<T>> inputs, Shape out_shape, CustomBackwardFn<T> bw,
                const void* ctx);
  // The writable value of a node this tape allocated (custom ops, constants filled in place);
  // throws for param leaves.
  T* mutable_value(Var<T> v);
  // A constant of the given shape whose value the caller writes through mutable_value()
  // (per-call buffers of a const forward live here, in the arena, not in the module).
  Var<T> uninitialized_constant(Shape shape);

  // ---- Low level (used by the op implementations) ---------------------------------------
  Node<T>& node(int32_t id) { return nodes_[id]; }
  const Node<T>& node(int32_t id) const { return nodes_[id]; }
  // Appends a node with the given op, shape and inputs; allocates its value, and its gradient
  // if any input requires grad. Checks that every input is a valid Var of this tape.
  Var<T> record(Op op, Shape shape, std::initializer_list<Var<T>> inputs, const char* who);
  // Appends a node whose value (and gradient) alias another node's buffers.
  Var<T> record_alias(Op op, Shape shape, Var<T> of, const char* who);
  // Arena memory valid until clear() (saved intermediates, backward scratch).
  T* scratch(int64_t n) { return arena_.alloc(n); }
  // Copies n int32 values into the list store; returns the offset.
  int64_t push_list(const int32_t* data, int64_t n);
  const int32_t* list(int64_t offset) const { return lists_.data() + offset; }
  // During backward(): the gradient of node id, ready for += (zeroed on first use in this
  // backward pass); nullptr if the node does not require grad. Custom backward functions may
  // use node(id).grad of their inputs directly: those are made ready before the call.
  T* grad_accum(int32_t id);
  // During backward(): the gradient of node id for a GEMM that adds into it; *beta is set to 0
  // if this is the first contribution (the GEMM overwrites), else 1. nullptr if not required.
  T* grad_gemm(int32_t id, T* beta);
  // Throws std::invalid_argument naming `who` unless v is a valid Var of this tape.
  void check(Var<T> v, const char* who) const;
  // A Var for node id of the current generation (op implementations).
  Var<T> var(int32_t id) { return Var<T>{this, id, generation_}; }

 private:
  const Node<T>& checked(Var<T> v, const char* who) const {
    check(v, who);
    return nodes_[v.id];
  }
  Var<T> push(const Node<T>& n);
  void run_backward_from(int32_t last);
  std::vector<Node<T>> nodes_;
  Arena<T> arena_;
  std::vector<int32_t> lists_;
  std::vector<uint8_t> live_;   // backward(): 1 for nodes on a path to the seeded output
  std::vector<uint8_t> ready_;  // backward(): 1 once a gradient buffer holds valid data
  bool grad_enabled_ = true;
  int64_t heap_growths_ = 0;
  uint32_t generation_ = 1;  // Var{}.gen == 0 never matches
};

// ---- Var accessors ----------------------------------------------------------------------
[[noreturn]] void throw_invalid_var(const char* what);  // tape.cc
template <class T>
const Shape& Var<T>::shape() const {
  if (tape == nullptr) throw_invalid_var("shape");
  return tape->shape(*this);
}
template <class T>
const T* Var<T>::value() const {
  if (tape == nullptr) throw_invalid_var("value");
  return tape->value(*this);
}
template <class T>
T* Var<T>::grad() const {
  if (tape == nullptr) throw_invalid_var("grad");
  return tape->grad(*this);
}

extern template class Tape<float>;
extern template class Tape<double>;

}  // namespace symflow::ad
