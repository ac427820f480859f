// Per-dimension affine normalisation consistent with a signed-permutation representation.
//
//   normalize(x)_i = (x_i - offset_i) / scale_i
//
// Fitting with a representation rho (the task's reflection) makes the statistics invariant:
// dimensions on one cycle of rho's permutation share one scale, and the offsets satisfy
// rho(offset) = offset (offset_i = sign_i offset_{perm_i}; a cycle whose signs multiply to -1,
// e.g. a negated lateral coordinate, gets offset 0). Then normalize(rho x) == rho normalize(x)
// holds exactly in floating point, since every term differs only by a sign flip.
// The fitted offset is the group average of the data's statistic; the scale is the maximum (min-max
// kind, maps the data and its mirror image into [-1, 1]) or the root mean square (mean-std kind)
// over the cycle, i.e. the statistic of the data set joined with its reflection.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "equivariance/signed_perm.h"

namespace symflow::fm {

// Which statistics the data normaliser is fitted to (nn::NormLayer, the normalisation layer inside
// a network, is another thing).
enum class NormStats {
  kMinMax,   // centre of the range, half-width (Diffusion Policy's choice): data in [-1, 1]
  kMeanStd,  // mean, standard deviation
};
NormStats parse_norm_stats(const std::string& s);  // "minmax" or "meanstd"
const char* norm_stats_name(NormStats k);

class Normalizer {
 public:
  Normalizer() = default;
  // The identity on d dimensions.
  static Normalizer identity(int d);
  // Fits on n rows of d values (x is n x d, row-major). With `symmetric`, the statistics are made
  // consistent with `rho` as described above (rho must have size d); otherwise `rho` is ignored.
  static Normalizer fit(const float* x, int64_t n, int d, const eq::SignedPerm& rho, NormStats kind,
                        bool symmetric = true);
  // From explicit statistics (checkpoints); throws on size mismatch or a non-positive scale.
  static Normalizer from_stats(std::vector<float> offset, std::vector<float> scale);

  int dim() const { return int(offset_.size()); }
  // y = normalize(x), n rows of dim() values; x and y may alias.
  void normalize(const float* x, float* y, int64_t n = 1) const;
  // x = unnormalize(y), n rows; may alias.
  void unnormalize(const float* y, float* x, int64_t n = 1) const;
  const std::vector<float>& offset() const { return offset_; }
  const std::vector<float>& scale() const { return scale_; }

 private:
  std::vector<float> offset_;  // (d)
  std::vector<float> scale_;   // (d), > 0
};

}  // namespace symflow::fm
