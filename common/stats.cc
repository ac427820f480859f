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
    throw std::invalid_argument("mcnemar_exact_p: negative count " +
                                std::to_string(std::min(b, c)));
  const int n = b + c, k = std::min(b, c);
  if (n == 0) return 1.0;
  // P[X <= k] for X ~ Binomial(n, 1/2), summed in log space (n can be a few thousand).
  double tail = 0.0;
  for (int i = 0; i <= k; ++i)
    tail += std::exp(std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) -
                     n * std::log(2.0));
  return std::min(1.0, 2.0 * tail);
}

double wilcoxon_signed_rank_p(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size())
    throw std::invalid_argument("wilcoxon_signed_rank_p: " + std::to_string(a.size()) +
                                " against " + std::to_string(b.size()) + " values");
  std::vector<double> d;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!std::isfinite(a[i]) || !std::isfinite(b[i]))
      throw std::invalid_argument("wilcoxon_signed_rank_p: pair " + std::to_string(i) +
                                  " is not finite");
    if (a[i] != b[i]) d.push_back(a[i] - b[i]);
  }
  const size_t n = d.size();
  if (n == 0) return 1.0;
  std::vector<size_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](size_t x, size_t y) { return std::abs(d[x]) < std::abs(d[y]); });
  double w_plus = 0, ties = 0;
  for (size_t i = 0; i < n;) {
    size_t j = i;
    while (j + 1 < n && std::abs(d[order[j + 1]]) == std::abs(d[order[i]])) ++j;
    const double rank = 0.5 * double(i + j) + 1.0, t = double(j - i + 1);  // average, 1-based
    for (size_t k = i; k <= j; ++k)
      if (d[order[k]] > 0) w_plus += rank;
    ties += t * t * t - t;
    i = j + 1;
  }
  const double nn = double(n), mean = nn * (nn + 1) / 4;
  const double var = nn * (nn + 1) * (2 * nn + 1) / 24 - ties / 48;
  if (var <= 0) return 1.0;
  const double diff = w_plus - mean;
  const double z = (std::abs(diff) - 0.5 > 0 ? std::abs(diff) - 0.5 : 0.0) / std::sqrt(var);
  return std::min(1.0, std::erfc(z / std::sqrt(2.0)));
}

}  // namespace symflow::stats
