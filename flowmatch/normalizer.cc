// Representation-consistent normalisation (see normalizer.h for the why).
#include "flowmatch/normalizer.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace symflow::fm {

NormStats parse_norm_stats(const std::string& s) {
  if (s == "minmax") return NormStats::kMinMax;
  if (s == "meanstd") return NormStats::kMeanStd;
  throw std::invalid_argument("unknown normaliser kind '" + s + "': expected minmax or meanstd");
}

const char* norm_stats_name(NormStats k) { return k == NormStats::kMinMax ? "minmax" : "meanstd"; }

Normalizer Normalizer::identity(int d) {
  Normalizer n;
  n.offset_.assign(d, 0.0f);
  n.scale_.assign(d, 1.0f);
  return n;
}

Normalizer Normalizer::from_stats(std::vector<float> offset, std::vector<float> scale) {
  if (offset.size() != scale.size())
    throw std::invalid_argument("Normalizer: " + std::to_string(offset.size()) + " offsets but " +
                                std::to_string(scale.size()) + " scales");
  for (size_t i = 0; i < scale.size(); ++i)
    if (!(scale[i] > 0.0f) || !std::isfinite(scale[i]) || !std::isfinite(offset[i]))
      throw std::invalid_argument("Normalizer: dimension " + std::to_string(i) + " has offset " +
                                  std::to_string(offset[i]) + " and scale " +
                                  std::to_string(scale[i]));
  Normalizer n;
  n.offset_ = std::move(offset);
  n.scale_ = std::move(scale);
  return n;
}

Normalizer Normalizer::fit(const float* x, int64_t n, int d, const eq::SignedPerm& rho,
                           NormStats kind, bool symmetric) {
  if (n < 1) throw std::invalid_argument("Normalizer::fit: no data rows");
  // Raw per-dimension centre (mid-range or mean), in double.
  std::vector<double> lo(d, INFINITY), hi(d, -INFINITY), mean(d, 0.0);
  for (int64_t t = 0; t < n; ++t)
    for (int i = 0; i < d; ++i) {
      double v = x[t * d + i];
      lo[i] = std::min(lo[i], v);
      hi[i] = std::max(hi[i], v);
      mean[i] += v;
    }
  std::vector<double> centre(d);
  for (int i = 0; i < d; ++i)
    centre[i] = kind == NormStats::kMinMax ? 0.5 * (lo[i] + hi[i]) : mean[i] / double(n);

  // Cycles of rho's permutation; each dimension's cycle id and its accumulated sign t_j, with
  // t_{perm[j]} = t_j * sign_j along the cycle (so offset_j = t_j * c is rho-invariant).
  std::vector<int> cycle(d, -1);
  std::vector<int> tsign(d, 1);
  std::vector<std::vector<int>> cycles;
  if (symmetric) {
    if (rho.size() != d)
      throw std::invalid_argument("Normalizer::fit: representation has size " +
                                  std::to_string(rho.size()) + ", data has " + std::to_string(d) +
                                  " dimensions");
    rho.validate("Normalizer::fit representation");
    for (int i = 0; i < d; ++i) {
      if (cycle[i] >= 0) continue;
      std::vector<int> members;
      int j = i, t = 1;
      while (cycle[j] < 0) {
        cycle[j] = int(cycles.size());
        tsign[j] = t;
        members.push_back(j);
        t *= rho.sign[j];
        j = rho.perm[j];
      }
      // Back at i with accumulated sign t: -1 means the cycle negates itself, offset must be 0.
      if (t < 0)
        for (int m : members) tsign[m] = 0;
      cycles.push_back(members);
    }
  } else {
    for (int i = 0; i < d; ++i) {
      cycle[i] = i;
      cycles.push_back({i});
    }
  }

  std::vector<float> offset(d), scale(d);
  for (const auto& members : cycles) {
    double c = 0.0;
    for (int m : members) c += tsign[m] * centre[m];
    c /= double(members.size());
    const float cf = float(c);
    for (int m : members) offset[m] = tsign[m] == 0 ? 0.0f : (tsign[m] > 0 ? cf : -cf);
    // Spread about the (float) offsets, pooled over the cycle.
    double s = 0.0;
    for (int m : members) {
      double om = offset[m];
      if (kind == NormStats::kMinMax) {
        s = std::max(s, std::max(std::abs(hi[m] - om), std::abs(lo[m] - om)));
      } else {
        double ss = 0.0;
        for (int64_t t = 0; t < n; ++t) {
          double v = x[t * d + m] - om;
          ss += v * v;
        }
        s += ss / double(n);
      }
    }
    if (kind == NormStats::kMeanStd) s = std::sqrt(s / double(members.size()));
    // A constant dimension keeps scale 1 (no division by ~0).
    float sf = s > 1e-6 ? float(s) : 1.0f;
    for (int m : members) scale[m] = sf;
  }
  return from_stats(std::move(offset), std::move(scale));
}

void Normalizer::normalize(const float* x, float* y, int64_t n) const {
  const int d = dim();
  for (int64_t t = 0; t < n; ++t)
    for (int i = 0; i < d; ++i) y[t * d + i] = (x[t * d + i] - offset_[i]) / scale_[i];
}

void Normalizer::unnormalize(const float* y, float* x, int64_t n) const {
  const int d = dim();
  for (int64_t t = 0; t < n; ++t)
    for (int i = 0; i < d; ++i) x[t * d + i] = y[t * d + i] * scale_[i] + offset_[i];
}

}  // namespace symflow::fm
