#include "autodiff/gradcheck.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "common/rng.h"

namespace symflow::ad {

bool GradCheckResult::passed() const {
  if (!within_tolerance || !any_nonzero) return false;
  for (bool nz : param_nonzero)
    if (!nz) return false;
  return true;
}

std::string GradCheckResult::summary() const {
  std::ostringstream os;
  os << "gradcheck: " << entries_checked << " entries, " << entries_failed
     << " over tolerance, max abs error " << max_abs_error << ", max rel error " << max_rel_error
     << ", non-zero per param [";
  for (std::size_t k = 0; k < param_nonzero.size(); ++k)
    os << (k ? " " : "") << (param_nonzero[k] ? 1 : 0);
  os << "]";
  if (!worst.empty()) os << "; worst: " << worst;
  return os.str();
}

namespace {

double eval(const LossFn& loss, Tape<double>& tape) {
  tape.clear();
  Var<double> l = loss(tape);
  return tape.item(l);
}

}  // namespace

GradCheckResult gradcheck(const LossFn& loss, const std::vector<Param<double>*>& params,
                          const GradCheckOptions& o) {
  GradCheckResult r;
  Tape<double> tape;
  // Analytic gradients.
  for (Param<double>* p : params) {
    if (p->grad.shape() != p->value.shape()) p->grad.resize(p->value.shape());
    p->zero_grad();
  }
  {
    Var<double> l = loss(tape);
    tape.backward(l);
  }
  std::vector<Tensor<double>> analytic;
  for (Param<double>* p : params) analytic.push_back(p->grad);
  double worst_ratio = -1;
  symflow::Rng rng(o.seed);
  for (std::size_t k = 0; k < params.size(); ++k) {
    Param<double>& p = *params[k];
    const int64_t n = p.value.numel();
    bool nz = false;
    for (int64_t e = 0; e < n; ++e) nz = nz || std::abs(analytic[k][e]) > o.nonzero_threshold;
    r.param_nonzero.push_back(nz);
    r.any_nonzero = r.any_nonzero || nz;
    std::vector<int64_t> entries;
    if (o.max_entries_per_param <= 0 || o.max_entries_per_param >= n) {
      for (int64_t e = 0; e < n; ++e) entries.push_back(e);
    } else {
      entries.push_back(0);
      entries.push_back(n - 1);
      while (static_cast<int64_t>(entries.size()) < o.max_entries_per_param)
        entries.push_back(static_cast<int64_t>(symflow::uniform_int(rng, uint64_t(n))));
    }
    for (int64_t e : entries) {
      const double x0 = p.value[e];
      const double h = o.step * std::max(1.0, std::abs(x0));
      p.value[e] = x0 + h;
      const double fp = eval(loss, tape);
      p.value[e] = x0 - h;
      const double fm = eval(loss, tape);
      p.value[e] = x0;
      const double num = (fp - fm) / (2 * h);
      const double an = analytic[k][e];
      const double err = std::abs(an - num);
      const double tol = o.abs_tol + o.rel_tol * std::abs(num);
      const double mag = std::max(std::abs(an), std::abs(num));
      r.max_abs_error = std::max(r.max_abs_error, err);
      if (mag > 1e-6) r.max_rel_error = std::max(r.max_rel_error, err / mag);
      ++r.entries_checked;
      if (err > tol) {
        ++r.entries_failed;
        r.within_tolerance = false;
      }
      if (err / tol > worst_ratio) {
        worst_ratio = err / tol;
        std::ostringstream os;
        os << "param '" << p.name << "' " << p.value.shape().str() << " entry " << e
           << ": analytic " << an << ", numeric " << num;
        r.worst = os.str();
      }
    }
  }
  // Leave the parameters' gradients as backward() produced them.
  for (std::size_t k = 0; k < params.size(); ++k) params[k]->grad = analytic[k];
  return r;
}

template <class T>
void randomize(Tensor<T>& t, uint64_t seed, double lo, double hi) {
  symflow::Rng rng(seed);
  for (int64_t e = 0; e < t.numel(); ++e) t[e] = static_cast<T>(symflow::uniform(rng, lo, hi));
}
template void randomize<float>(Tensor<float>&, uint64_t, double, double);
template void randomize<double>(Tensor<double>&, uint64_t, double, double);

void randomize(Param<double>& p, uint64_t seed, double lo, double hi) {
  randomize(p.value, seed, lo, hi);
  if (p.grad.shape() != p.value.shape()) p.grad.resize(p.value.shape());
  p.zero_grad();
}

}  // namespace symflow::ad
