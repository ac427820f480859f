// The one random number generator of symflow, and the draws made from it, identical on every
// platform.
//
// The engine is std::mt19937_64, whose output sequence the C++ standard fixes (the 10000th output
// of a default-seeded engine is 9981545732273789042 everywhere). The distributions of <random>
// (std::uniform_real_distribution, std::normal_distribution, std::uniform_int_distribution,
// std::shuffle) are NOT fixed by the standard: libstdc++, libc++ and MSVC turn the same engine
// output into different numbers. Every draw in symflow (initial weights, training noise, the
// equivariant bases, simulator resets, expert variation) therefore goes through the functions
// below, which are computed here from the engine's raw 64-bit outputs:
//   uniform01(rng)          a double in [0, 1): the top 53 bits of one output        (1 output)
//   uniform(rng, lo, hi)    lo + (hi - lo) uniform01(rng)                             (1 output)
//   standard_normal(rng)    Box-Muller on two uniforms, the second value discarded    (2 outputs)
//   normal(rng, mean, std)  mean + std standard_normal(rng)                           (2 outputs)
//   uniform_int(rng, n)     an integer in [0, n), unbiased by rejection    (1 output, rarely more)
//   shuffle(first, last, rng)  Fisher-Yates with uniform_int                       (n - 1 draws)
// The values also depend on std::log, std::cos and std::sqrt (sqrt is exact; log and cos agree
// between the common C libraries to the last bit or within one ulp).
//
// Example:
//   symflow::Rng rng(seed);
//   double x = symflow::uniform(rng, -0.04, 0.04);
#pragma once

#include <cmath>
#include <cstdint>
#include <iterator>
#include <random>
#include <stdexcept>
#include <utility>

namespace symflow {

using Rng = std::mt19937_64;

// A double in [0, 1) from the top 53 bits of one draw.
inline double uniform01(Rng& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// A double in [lo, hi] (hi itself only through rounding of lo + (hi - lo) u for u < 1).
inline double uniform(Rng& rng, double lo, double hi) { return lo + (hi - lo) * uniform01(rng); }

// A standard normal draw (Box-Muller on two uniform draws; the second value is discarded so each
// call consumes exactly two draws).
inline double standard_normal(Rng& rng) {
  const double u1 = 1.0 - uniform01(rng);  // (0, 1]: log is finite
  const double u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

inline double normal(Rng& rng, double mean, double stddev) {
  return mean + stddev * standard_normal(rng);
}

// An integer in [0, n), every value equally likely: outputs below 2^64 mod n are rejected so
// that the accepted range is a whole multiple of n (for n < 2^32 a rejection happens less than
// once in 2^32 draws). Throws std::invalid_argument for n == 0.
inline uint64_t uniform_int(Rng& rng, uint64_t n) {
  if (n == 0) throw std::invalid_argument("uniform_int: the range [0, n) is empty (n = 0)");
  const uint64_t reject_below = (0 - n) % n;  // 2^64 mod n
  for (;;) {
    const uint64_t r = rng();
    if (r >= reject_below) return r % n;
  }
}

// Fisher-Yates: the same permutation on every standard library (unlike std::shuffle).
template <class RandomIt>
void shuffle(RandomIt first, RandomIt last, Rng& rng) {
  const auto n = static_cast<uint64_t>(std::distance(first, last));
  for (uint64_t i = n; i > 1; --i) {
    const uint64_t j = uniform_int(rng, i);
    using std::swap;
    swap(first[static_cast<std::ptrdiff_t>(i - 1)], first[static_cast<std::ptrdiff_t>(j)]);
  }
}

}  // namespace symflow
