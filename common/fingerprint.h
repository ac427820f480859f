// A portable 64-bit fingerprint of numbers and strings, for checks stored in files.
//
// FNV-1a (64-bit) over a byte stream that this class defines itself: integers as 8 bytes,
// little-endian; strings as their length then their bytes; doubles rounded to a multiple of a
// quantum and fed as that integer. Nothing depends on std::hash (implementation-defined), on the
// host's byte order or on the exact rounding of a double below the quantum.
//
// Example:
//   symflow::Fingerprint f;
//   f.add("my-basis-v1").add(int64_t(rows)).add_quantized(x, 1e-6);
//   std::string stored = f.hex();   // 16 hex digits
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

namespace symflow {

class Fingerprint {
 public:
  Fingerprint& add(uint64_t v) {
    for (int i = 0; i < 8; ++i) byte(static_cast<unsigned char>(v >> (8 * i)));
    return *this;
  }
  Fingerprint& add(int64_t v) { return add(static_cast<uint64_t>(v)); }
  Fingerprint& add(int v) { return add(static_cast<uint64_t>(static_cast<int64_t>(v))); }
  Fingerprint& add(std::string_view s) {
    add(static_cast<uint64_t>(s.size()));
    for (char c : s) byte(static_cast<unsigned char>(c));
    return *this;
  }
  Fingerprint& add(const char* s) { return add(std::string_view(s)); }
  // Raw bytes as they are in memory (a check within one machine, e.g. that ranks hold the same
  // floats; not portable across byte orders).
  Fingerprint& add_bytes(const void* data, size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) byte(p[i]);
    return *this;
  }
  // round(x / quantum) as an integer (-0 and +0 alike). Throws std::invalid_argument for a
  // non-finite x or one too large for the quantum.
  Fingerprint& add_quantized(double x, double quantum) { return add(quantize(x, quantum)); }

  static int64_t quantize(double x, double quantum) {
    const double q = x / quantum;
    if (!std::isfinite(q) || std::abs(q) > 9.0e18)
      throw std::invalid_argument("Fingerprint: cannot quantise " + std::to_string(x) + " at " +
                                  std::to_string(quantum));
    return static_cast<int64_t>(std::llround(q));
  }

  uint64_t value() const { return h_; }
  // 16 lower-case hex digits.
  std::string hex() const {
    static const char* digits = "0123456789abcdef";
    std::string s(16, '0');
    for (int i = 0; i < 16; ++i) s[15 - i] = digits[(h_ >> (4 * i)) & 0xF];
    return s;
  }

 private:
  void byte(unsigned char b) {
    h_ ^= b;
    h_ *= 0x100000001b3ull;  // the 64-bit FNV prime
  }
  uint64_t h_ = 0xcbf29ce484222325ull;  // the 64-bit FNV offset basis
};

}  // namespace symflow
