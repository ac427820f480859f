// Box-Muller in double precision without libm calls, for the training noise (flowmatch's
// batches draw a few hundred thousand normals per step; glibc's scalar log and cos were a
// quarter of an MLP training step).
//
//   fast_log(x)        natural log of a positive normal double, within 1 ulp of std::log
//   fast_cos_2pi(u)    cos(2 pi u) for u in [0, 1), within 2 ulp (absolute, of 1)
//   fast_box_muller(u1, u2) = sqrt(-2 fast_log(u1)) fast_cos_2pi(u2)   (u1 in (0, 1])
//
// Branch-free (selects and bit operations only), so loops over them vectorise. The polynomials
// are the classical minimax ones of fdlibm (log: Lg1..Lg7 on [sqrt2/2, sqrt2); sin and cos: S1..S6
// and C1..C6 on [-pi/4, pi/4]); the reduction of cos is exact in u: u = q/4 + r, |r| <= 1/8.
// They differ from glibc's results in the last bit at times, so the noise of a training step
// is not bit-identical to symflow::standard_normal's (tests/common/fast_normal_test.cc).
#pragma once

#include <cmath>
#include <cstdint>
#include <bit>

namespace symflow {

inline double fast_log(double x) {
  // std::bit_cast, not memcpy: GCC 12 does not vectorise a loop around a memcpy type pun.
  const uint64_t bits = std::bit_cast<uint64_t>(x);
  // The biased exponent as a double without an integer conversion: 2^52 + E - 2^52.
  double k = std::bit_cast<double>(0x4330000000000000ULL | (bits >> 52)) - 4503599627370496.0;
  k -= 1023.0;
  double m = std::bit_cast<double>((bits & 0x000fffffffffffffULL) | 0x3ff0000000000000ULL);
  const bool big = m > 1.41421356237309504880;  // m in [1, 2) -> [sqrt2/2, sqrt2)
  m = big ? 0.5 * m : m;
  k = big ? k + 1.0 : k;
  const double f = m - 1.0;
  const double s = f / (2.0 + f);
  const double z = s * s, w = z * z;
  const double t1 = w * (3.999999999940941908e-01 +
                         w * (2.222219843214978396e-01 + w * 1.531383769920937332e-01));
  const double t2 =
      z * (6.666666666666735130e-01 +
           w * (2.857142874366239149e-01 +
                w * (1.818357216161805012e-01 + w * 1.479819860511658591e-01)));
  const double R = t1 + t2, hfsq = 0.5 * f * f;
  return k * 6.93147180369123816490e-01 -
         ((hfsq - (s * (hfsq + R) + k * 1.90821492927058770002e-10)) - f);
}

inline double fast_cos_2pi(double u) {
  // The quadrant q = 4u rounded to nearest (ties to even), by adding 1.5 2^52: t's low
  // mantissa bits are then q itself.
  const double kRound = 6755399441055744.0;
  const double t = 4.0 * u + kRound;
  const double q = t - kRound;
  const uint64_t qi = std::bit_cast<uint64_t>(t) & 3;  // q mod 4
  const double r = u - 0.25 * q;                      // exact, in [-1/8, 1/8]
  const double x = 6.28318530717958647692 * r, z = x * x;
  const double sin_x =
      x + x * z *
              (-1.66666666666666324348e-01 +
               z * (8.33333333332248946124e-03 +
                    z * (-1.98412698298579493134e-04 +
                         z * (2.75573137070700676789e-06 +
                              z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))));
  const double cos_x =
      1.0 - 0.5 * z +
      z * z *
          (4.16666666666666019037e-02 +
           z * (-1.38888888888741095749e-03 +
                z * (2.48015872894767294178e-05 +
                     z * (-2.75573143513906633035e-07 +
                          z * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)))));
  // cos(x + q pi/2) = cos x, -sin x, -cos x, sin x for q = 0, 1, 2, 3 (mod 4).
  const double v = (qi & 1) ? sin_x : cos_x;
  return (qi == 1 || qi == 2) ? -v : v;
}

inline double fast_box_muller(double u1, double u2) {
  return std::sqrt(-2.0 * fast_log(u1)) * fast_cos_2pi(u2);
}

}  // namespace symflow
