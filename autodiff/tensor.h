// Dense row-major tensors and trainable parameters.
//
// Tensor<T> owns a contiguous, 64-byte aligned buffer; the scalar type is float for training
// and double for gradient checks. Shapes have rank 0..4. There is no implicit broadcasting
// anywhere in symflow: ops that broadcast say so in their name (see ops.h).
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <initializer_list>
#include <memory>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

namespace symflow::ad {

constexpr int kMaxRank = 4;

struct Shape {
  int rank = 0;
  std::array<int64_t, kMaxRank> dim{};  // dim[0] is the slowest-varying axis

  Shape() = default;
  Shape(std::initializer_list<int64_t> dims) {
    if (dims.size() > kMaxRank) throw std::invalid_argument("Shape: rank above 4");
    rank = static_cast<int>(dims.size());
    int i = 0;
    for (int64_t d : dims) {
      if (d < 0) throw std::invalid_argument("Shape: negative dimension");
      dim[i++] = d;
    }
  }
  // Element count of a shape built by code (dimensions known to be sane).
  int64_t numel() const {
    int64_t n = 1;
    for (int i = 0; i < rank; ++i) n *= dim[i];
    return n;
  }
  // Element count of a shape read from a file or other untrusted input: throws
  // std::invalid_argument for a rank outside [0, 4] or a negative dimension, and
  // std::overflow_error when the product of the non-zero dimensions exceeds int64 (so every
  // stride of the shape fits as well, whatever the order of the dimensions).
  int64_t numel_checked() const {
    if (rank < 0 || rank > kMaxRank)
      throw std::invalid_argument("Shape: rank " + std::to_string(rank) + " is outside [0, 4]");
    int64_t n = 1;
    bool zero = false;
    for (int i = 0; i < rank; ++i) {
      if (dim[i] < 0)
        throw std::invalid_argument("Shape " + str() + ": dimension " + std::to_string(i) +
                                    " is negative");
      if (dim[i] == 0) {
        zero = true;
        continue;
      }
      if (__builtin_mul_overflow(n, dim[i], &n))
        throw std::overflow_error("Shape " + str() + ": the element count overflows int64");
    }
    return zero ? 0 : n;
  }
  int64_t operator[](int i) const { return dim[i]; }
  bool operator==(const Shape& o) const {
    if (rank != o.rank) return false;
    for (int i = 0; i < rank; ++i)
      if (dim[i] != o.dim[i]) return false;
    return true;
  }
  bool operator!=(const Shape& o) const { return !(*this == o); }
  std::string str() const {
    std::string s = "(";
    for (int i = 0; i < rank; ++i) s += (i ? ", " : "") + std::to_string(dim[i]);
    return s + ")";
  }
};

// Allocator with 64-byte alignment, so SIMD loads and the GEMM see aligned rows.
template <class T>
struct AlignedAllocator {
  using value_type = T;
  AlignedAllocator() = default;
  template <class U>
  AlignedAllocator(const AlignedAllocator<U>&) {}
  T* allocate(std::size_t n) {
    std::size_t bytes = ((n * sizeof(T) + 63) / 64) * 64;
    void* p = std::aligned_alloc(64, bytes == 0 ? 64 : bytes);
    if (!p) throw std::bad_alloc();
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t) { std::free(p); }
  template <class U>
  bool operator==(const AlignedAllocator<U>&) const {
    return true;
  }
};

template <class T>
using AlignedVector = std::vector<T, AlignedAllocator<T>>;

// An owning dense tensor.
template <class T>
class Tensor {
 public:
  Tensor() = default;
  explicit Tensor(Shape s, T fill = T(0)) : shape_(s), data_(s.numel(), fill) {}

  const Shape& shape() const { return shape_; }
  int64_t numel() const { return shape_.numel(); }
  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  T& operator[](int64_t i) { return data_[i]; }
  const T& operator[](int64_t i) const { return data_[i]; }

  // Changes the shape; reallocates only when the element count grows beyond capacity.
  void resize(Shape s) {
    shape_ = s;
    data_.resize(s.numel());
  }
  void fill(T v) { std::fill(data_.begin(), data_.end(), v); }

 private:
  Shape shape_;
  AlignedVector<T> data_;
};

// A trainable parameter: its value, the gradient that backward() accumulates into, and its
// name (the key in checkpoints, e.g. "blocks.0.attn.wq.weight").
//
// Model and workspace apart: a module's forward() is const and sees its Params as const; the
// value is then read-only (changed only by optimisers, initialisers and checkpoint loading,
// which hold the module non-const). `grad` is not part of the function the model computes but
// the accumulator of a grad-mode tape's backward(), so it is `mutable`: a training step (one tape
// per model) adds into it through a const Param. With grad mode off (inference) no tape touches
// any member of a Param, which is what lets many threads sample from one model at once.
template <class T>
struct Param {
  std::string name;
  Tensor<T> value;
  mutable Tensor<T> grad;  // same shape as value; zeroed by the optimiser's zero_grad()

  Param() = default;
  Param(std::string n, Shape s) : name(std::move(n)), value(s), grad(s) {}
  void zero_grad() { grad.fill(T(0)); }
};

}  // namespace symflow::ad
