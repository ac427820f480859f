// Wilson interval and the exact McNemar test (common/stats.h).
#include "common/stats.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace symflow::stats {

std::pair<double, double> wilson_interval(int successes, int n, double z) {
  if (n < 0 || successes < 0 || successes > n)
    throw std::invalid_argument("wilson_interval: successes " + std::to_string(successes) +
                                " out of " + std::to_string(n) + " trials");
  if (n == 0) return {0.0, 1.0};
  const double nn = n, p = successes / nn, z2 = z * z;
  const double centre = (p + z2 / (2 * nn)) / (1 + z2 / nn);
  const double half = z * std::sqrt(p * (1 - p) / nn + z2 / (4 * nn * nn)) / (1 + z2 / nn);
  // The ends are exactly 0 and 1 at 0 and n successes (centre - half is 0 there only up to
  // rounding).
  return {successes == 0 ? 0.0 : std::max(0.0, centre - half),
          successes == n ? 1.0 : std::min(1.0, centre + half)};
}

Paired paired(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  if (a.size() != b.size())
    throw std::invalid_argument("stats::paired: " + std::to_string(a.size()) + " against " +
                                std::to_string(b.size()) + " episodes");
  Paired p;
  p.n = int(a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    const bool x = a[i] != 0, y = b[i] != 0;
    if (x && y) ++p.both;
    else if (x) ++p.only_a;
    else if (y) ++p.only_b;
    else ++p.neither;
  }
  return p;
}

double mcnemar_exact_p(int b, int c) {
  if (b < 0 || c < 0)
    throw std::invalid_argument("mcnemar_exact_p: negative count " + std::to_string(std::min(b, c)));
  const int n = b + c, k = std::min(b, c);
  if (n == 0) return 1.0;
  // P[X <= k] for X ~ Binomial(n, 1/2), summed in log space (n can be a few thousand).
  double tail = 0.0;
  for (int i = 0; i <= k; ++i)
    tail += std::exp(std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) -
                     n * std::log(2.0));
  return std::min(1.0, 2.0 * tail);
}

}  // namespace symflow::stats
