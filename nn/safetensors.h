// Reading and writing the safetensors format (the format of Hugging Face's `safetensors`),
// so checkpoints open in Python with `safetensors.numpy.load_file` / `safe_open`.
//
// Layout of a file:
//   bytes [0, 8)        N, the header length, unsigned 64-bit little-endian
//   bytes [8, 8 + N)    the header: a JSON object, padded at the end with spaces so that the data
//                       starts at a multiple of 8 bytes. Each tensor is an entry
//                         "name": {"dtype": "F32", "shape": [a, b], "data_offsets": [begin, end]}
//                       with offsets in bytes relative to the start of the data; the optional entry
//                       "__metadata__" maps strings to strings.
//   bytes [8 + N, ...)  the data: every tensor's elements, row-major, little-endian, back to back
//                       with no holes.
// Only F32 and F64 are written and read (the two scalar types of symflow).
//
// Example:
//   nn::SafeTensors st;
//   st.add("w", w_tensor);                 // copies the data
//   st.metadata()["step"] = "1200";
//   st.save("model.safetensors");          // temp file + rename
//   auto in = nn::SafeTensors::load("model.safetensors");
//   in.read("w", w_tensor);                // throws on a missing name, shape or dtype mismatch
#pragma once

#include <cstdint>
#include <istream>
#include <map>
#include <string>
#include <vector>

#include "autodiff/tensor.h"

namespace symflow::nn {

enum class DType { kF32, kF64 };

// "F32" / "F64", the safetensors spellings.
const char* dtype_name(DType d);

template <class T>
constexpr DType dtype_of();
template <>
constexpr DType dtype_of<float>() {
  return DType::kF32;
}
template <>
constexpr DType dtype_of<double>() {
  return DType::kF64;
}

class SafeTensors {
 public:
  // Adds (or replaces) a tensor; the data is copied.
  template <class T>
  void add(const std::string& name, const ad::Tensor<T>& t) {
    add_raw(name, dtype_of<T>(), t.shape(), t.data());
  }
  void add_raw(const std::string& name, DType dtype, const ad::Shape& shape, const void* data);

  // String-to-string metadata (the "__metadata__" entry).
  std::map<std::string, std::string>& metadata() { return metadata_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  // The metadata value of `key`; throws naming the key and the file when absent.
  const std::string& meta(const std::string& key) const;

  bool contains(const std::string& name) const { return tensors_.count(name) != 0; }
  std::vector<std::string> names() const;  // sorted
  size_t size() const { return tensors_.size(); }
  DType dtype(const std::string& name) const;
  const ad::Shape& shape(const std::string& name) const;

  // Copies tensor `name` into `out`, which must already have the file's shape and the file's dtype
  // must be T; otherwise throws "tensor 'name': shape (a, b) in the file vs (c, d) expected" or
  // "... dtype F64 in the file vs F32 expected", or "missing tensor 'name'".
  template <class T>
  void read(const std::string& name, ad::Tensor<T>& out) const {
    read_raw(name, dtype_of<T>(), out.shape(), out.data());
  }
  // Returns tensor `name` as a new tensor of the file's shape (dtype must be T).
  template <class T>
  ad::Tensor<T> get(const std::string& name) const {
    ad::Tensor<T> t(shape(name));
    read(name, t);
    return t;
  }
  void read_raw(const std::string& name, DType dtype, const ad::Shape& shape, void* out) const;

  // Writes the file to `path` + ".tmp" and renames it over `path` (a crash never leaves a
  // half-written checkpoint under the real name). Tensors are stored in name order.
  void save(const std::string& path) const;
  // Reads and validates a whole file; a short, truncated or malformed file throws
  // std::runtime_error naming the file, the tensor and what was wrong, e.g.
  //   "safetensors file 'ckpt.safetensors': corrupt: tensor 'w': Shape (4611686018427387904, 4):
  //    the element count overflows int64".
  static SafeTensors load(const std::string& path);
  // The same from `size` bytes of a stream (what load() does after opening the file); `source`
  // names the bytes in error messages. Validates the header before reading any tensor data.
  static SafeTensors from_stream(std::istream& in, uint64_t size, const std::string& source);

  // The file a SafeTensors was loaded from ("" when built in memory); used in error messages.
  const std::string& source() const { return source_; }

 private:
  struct Entry {
    DType dtype;
    ad::Shape shape;
    std::vector<unsigned char> bytes;
  };
  std::map<std::string, Entry> tensors_;
  std::map<std::string, std::string> metadata_;
  std::string source_;
};

}  // namespace symflow::nn
