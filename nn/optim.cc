#include "nn/optim.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace symflow::nn {

namespace {

// Parameters with at least this many elements are updated by all OpenMP threads (the update is
// element-wise, so the result does not depend on the thread count).
constexpr int64_t kParallelNumel = 1 << 15;

// body(lo, hi) over a split of [0, n): one call when n is small or there is one thread, else
// one contiguous chunk per OpenMP thread. The serial case does not enter a parallel region at
// all: libgomp allocates and frees a one-thread team for every region that runs on one thread,
// and a training step must not allocate. The kernels below take raw pointers so that the
// compiler vectorises them (a lambda's by-reference captures would be reloaded per element).
template <class F>
inline void parallel_range(int64_t n, F&& body) {
  const int threads = omp_get_max_threads();
  if (n < kParallelNumel || threads <= 1) {
    body(int64_t{0}, n);
    return;
  }
#pragma omp parallel num_threads(threads)
  {
    const int64_t nt = omp_get_num_threads(), t = omp_get_thread_num();
    const int64_t chunk = (n + nt - 1) / nt;
    const int64_t lo = std::min(n, t * chunk), hi = std::min(n, lo + chunk);
    if (lo < hi) body(lo, hi);
  }
}

template <class T>
void sgd_plain_kernel(T* __restrict w, const T* __restrict g, int64_t lo, int64_t hi, T lr, T wd) {
  for (int64_t i = lo; i < hi; ++i) w[i] -= lr * (g[i] + wd * w[i]);
}

template <class T>
void sgd_momentum_kernel(T* __restrict w, const T* __restrict g, T* __restrict b, int64_t lo,
                         int64_t hi, T lr, T wd, T mu, T damp, bool first, bool nesterov) {
  for (int64_t i = lo; i < hi; ++i) {
    const T gi = g[i] + wd * w[i];
    const T bi = first ? gi : mu * b[i] + damp * gi;
    b[i] = bi;
    w[i] -= lr * (nesterov ? gi + mu * bi : bi);
  }
}

template <class T>
struct AdamScalars {
  T shrink, l2, b1, one_m_b1, b2, one_m_b2, step_size, inv_sqrt_bc2, eps;
};

// One fused pass: decoupled shrink, L2, both moments, bias-corrected update.
template <class T>
void adam_kernel(T* __restrict w, const T* __restrict g, T* __restrict m, T* __restrict v,
                 int64_t lo, int64_t hi, const AdamScalars<T> c) {
  for (int64_t i = lo; i < hi; ++i) {
    const T wi = w[i] * c.shrink;
    const T gi = g[i] + c.l2 * wi;
    const T mi = c.b1 * m[i] + c.one_m_b1 * gi;
    const T vi = c.b2 * v[i] + c.one_m_b2 * gi * gi;
    m[i] = mi;
    v[i] = vi;
    w[i] = wi - c.step_size * mi / (std::sqrt(vi) * c.inv_sqrt_bc2 + c.eps);
  }
}

template <class T>
void ema_kernel(T* __restrict e, const T* __restrict w, int64_t lo, int64_t hi, T a, T b) {
  for (int64_t i = lo; i < hi; ++i) e[i] = a * e[i] + b * w[i];
}

template <class T>
void check_params(const ParamList<T>& params, const char* who) {
  for (size_t i = 0; i < params.size(); ++i) {
    const ad::Param<T>* p = params[i];
    if (p == nullptr)
      throw std::invalid_argument(std::string(who) + ": parameter " + std::to_string(i) +
                                  " is null");
    if (p->grad.shape() != p->value.shape())
      throw std::invalid_argument(std::string(who) + ": parameter '" + p->name +
                                  "' has gradient shape " + p->grad.shape().str() +
                                  " but value shape " + p->value.shape().str());
  }
}

}  // namespace

template <class T>
Optimizer<T>::Optimizer(ParamList<T> params) : params_(std::move(params)) {
  check_params(params_, "Optimizer");
}

template <class T>
void Optimizer<T>::zero_grad() {
  for (ad::Param<T>* p : params_) p->zero_grad();
}

// ---- SGD -------------------------------------------------------------------------------------

template <class T>
SGD<T>::SGD(ParamList<T> params, SGDOptions options)
    : Optimizer<T>(std::move(params)), opt_(options) {
  if (opt_.nesterov && (opt_.momentum <= 0 || opt_.dampening != 0))
    throw std::invalid_argument("SGD: nesterov needs momentum > 0 and dampening == 0");
  if (opt_.momentum > 0) {
    momentum_.reserve(this->params_.size());
    for (ad::Param<T>* p : this->params_) momentum_.emplace_back(p->value.shape());
  }
}

template <class T>
void SGD<T>::step() {
  const T lr = static_cast<T>(opt_.lr);
  const T wd = static_cast<T>(opt_.weight_decay);
  const T mu = static_cast<T>(opt_.momentum);
  const T damp = static_cast<T>(1.0 - opt_.dampening);
  const bool first = this->step_ == 0;
  const bool nesterov = opt_.nesterov;
  for (size_t k = 0; k < this->params_.size(); ++k) {
    ad::Param<T>* p = this->params_[k];
    T* w = p->value.data();
    const T* g = p->grad.data();
    const int64_t n = p->value.numel();
    if (momentum_.empty()) {
      parallel_range(n, [&](int64_t lo, int64_t hi) { sgd_plain_kernel(w, g, lo, hi, lr, wd); });
      continue;
    }
    T* b = momentum_[k].data();
    parallel_range(n, [&](int64_t lo, int64_t hi) {
      sgd_momentum_kernel(w, g, b, lo, hi, lr, wd, mu, damp, first, nesterov);
    });
  }
  ++this->step_;
}

template <class T>
std::vector<OptimizerState<T>> SGD<T>::state() {
  std::vector<OptimizerState<T>> s;
  for (size_t k = 0; k < momentum_.size(); ++k)
    s.push_back({this->params_[k]->name, "momentum_buffer", &momentum_[k]});
  return s;
}

// ---- Adam / AdamW ----------------------------------------------------------------------------

template <class T>
Adam<T>::Adam(ParamList<T> params, AdamOptions options, bool decoupled)
    : Optimizer<T>(std::move(params)), opt_(options), decoupled_(decoupled) {
  if (!(opt_.beta1 >= 0 && opt_.beta1 < 1) || !(opt_.beta2 >= 0 && opt_.beta2 < 1))
    throw std::invalid_argument(
        "Adam: betas must lie in [0, 1), got beta1 = " + std::to_string(opt_.beta1) +
        ", beta2 = " + std::to_string(opt_.beta2));
  if (!(opt_.eps > 0)) throw std::invalid_argument("Adam: eps must be positive");
  m_.reserve(this->params_.size());
  v_.reserve(this->params_.size());
  for (ad::Param<T>* p : this->params_) {
    m_.emplace_back(p->value.shape());
    v_.emplace_back(p->value.shape());
  }
}

template <class T>
void Adam<T>::step() {
  const int64_t t = this->step_ + 1;
  // Scalars in double, then rounded once (as PyTorch does for its Python-float step sizes).
  const double bc1 = 1.0 - std::pow(opt_.beta1, static_cast<double>(t));
  const double bc2 = 1.0 - std::pow(opt_.beta2, static_cast<double>(t));
  const T step_size = static_cast<T>(opt_.lr / bc1);
  const T inv_sqrt_bc2 = static_cast<T>(1.0 / std::sqrt(bc2));
  const T b1 = static_cast<T>(opt_.beta1), one_m_b1 = static_cast<T>(1.0 - opt_.beta1);
  const T b2 = static_cast<T>(opt_.beta2), one_m_b2 = static_cast<T>(1.0 - opt_.beta2);
  const T eps = static_cast<T>(opt_.eps);
  const T l2 = decoupled_ ? T(0) : static_cast<T>(opt_.weight_decay);
  const T shrink = decoupled_ ? static_cast<T>(1.0 - opt_.lr * opt_.weight_decay) : T(1);
  const AdamScalars<T> c{shrink, l2, b1, one_m_b1, b2, one_m_b2, step_size, inv_sqrt_bc2, eps};
  for (size_t k = 0; k < this->params_.size(); ++k) {
    ad::Param<T>* p = this->params_[k];
    T* w = p->value.data();
    const T* g = p->grad.data();
    T* m = m_[k].data();
    T* v = v_[k].data();
    const int64_t n = p->value.numel();
    parallel_range(n, [&](int64_t lo, int64_t hi) { adam_kernel(w, g, m, v, lo, hi, c); });
  }
  ++this->step_;
}

template <class T>
std::vector<OptimizerState<T>> Adam<T>::state() {
  std::vector<OptimizerState<T>> s;
  for (size_t k = 0; k < m_.size(); ++k) {
    s.push_back({this->params_[k]->name, "exp_avg", &m_[k]});
    s.push_back({this->params_[k]->name, "exp_avg_sq", &v_[k]});
  }
  return s;
}

// ---- Schedule --------------------------------------------------------------------------------

CosineSchedule::CosineSchedule(CosineScheduleOptions options) : opt_(options) {
  if (opt_.warmup_steps < 0 || opt_.total_steps < opt_.warmup_steps)
    throw std::invalid_argument("CosineSchedule: need 0 <= warmup_steps (" +
                                std::to_string(opt_.warmup_steps) + ") <= total_steps (" +
                                std::to_string(opt_.total_steps) + ")");
}

double CosineSchedule::lr(int64_t step) const {
  if (step < opt_.warmup_steps)
    return opt_.base_lr * static_cast<double>(step) / static_cast<double>(opt_.warmup_steps);
  const int64_t span = opt_.total_steps - opt_.warmup_steps;
  double progress = span > 0 ? static_cast<double>(step - opt_.warmup_steps) / span : 1.0;
  progress = std::min(1.0, std::max(0.0, progress));
  return opt_.min_lr + (opt_.base_lr - opt_.min_lr) * 0.5 * (1.0 + std::cos(M_PI * progress));
}

// ---- Clipping --------------------------------------------------------------------------------

template <class T>
double grad_norm(const ParamList<T>& params) {
  double sum = 0.0;
  for (const ad::Param<T>* p : params) {
    const T* g = p->grad.data();
    const int64_t n = p->grad.numel();
    // Eight partial sums in a fixed order (entry i goes to lane i mod 8), so the loop
    // vectorises and the result does not depend on how: one running sum was a chain of
    // dependent additions, 4 cycles an entry.
    double lane[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    int64_t i = 0;
    for (; i + 8 <= n; i += 8)
      for (int l = 0; l < 8; ++l) lane[l] += static_cast<double>(g[i + l]) * g[i + l];
    for (int l = 0; i < n; ++i, ++l) lane[l] += static_cast<double>(g[i]) * g[i];
    sum += ((lane[0] + lane[1]) + (lane[2] + lane[3])) + ((lane[4] + lane[5]) + (lane[6] + lane[7]));
  }
  return std::sqrt(sum);
}

template <class T>
double clip_grad_norm(const ParamList<T>& params, double max_norm) {
  const double norm = grad_norm(params);
  if (!std::isfinite(norm)) {
    for (const ad::Param<T>* p : params)
      for (int64_t i = 0; i < p->grad.numel(); ++i)
        if (!std::isfinite(static_cast<double>(p->grad[i])))
          throw std::runtime_error("clip_grad_norm: gradient of '" + p->name +
                                   "' is not finite at element " + std::to_string(i));
    throw std::runtime_error("clip_grad_norm: gradient norm overflowed");
  }
  const double scale = max_norm / (norm + 1e-6);
  if (scale < 1.0) {
    const T s = static_cast<T>(scale);
    for (ad::Param<T>* p : params) {
      T* g = p->grad.data();
      for (int64_t i = 0; i < p->grad.numel(); ++i) g[i] *= s;
    }
  }
  return norm;
}

// ---- EMA -------------------------------------------------------------------------------------

template <class T>
EMA<T>::EMA(ParamList<T> params, EMAOptions options) : params_(std::move(params)), opt_(options) {
  check_params(params_, "EMA");
  if (!(opt_.inv_gamma > 0)) throw std::invalid_argument("EMA: inv_gamma must be positive");
  if (opt_.min_decay > opt_.max_decay)
    throw std::invalid_argument("EMA: min_decay above max_decay");
  shadow_.reserve(params_.size());
  for (ad::Param<T>* p : params_) shadow_.push_back(p->value);  // starts at the weights
}

template <class T>
double EMA<T>::decay() const {
  const int64_t s = std::max<int64_t>(0, updates_ - opt_.update_after_step - 1);
  if (s <= 0) return 0.0;
  const double value = 1.0 - std::pow(1.0 + static_cast<double>(s) / opt_.inv_gamma, -opt_.power);
  return std::max(opt_.min_decay, std::min(value, opt_.max_decay));
}

template <class T>
void EMA<T>::update() {
  const double d = decay();
  const T a = static_cast<T>(d), b = static_cast<T>(1.0 - d);
  for (size_t k = 0; k < params_.size(); ++k) {
    T* e = shadow_[k].data();
    const T* w = params_[k]->value.data();
    const int64_t n = shadow_[k].numel();
    parallel_range(n, [&](int64_t lo, int64_t hi) { ema_kernel(e, w, lo, hi, a, b); });
  }
  ++updates_;
}

template <class T>
void EMA<T>::copy_to(const ParamList<T>& params) const {
  if (params.size() != params_.size())
    throw std::invalid_argument("EMA::copy_to: " + std::to_string(params.size()) +
                                " parameters given, the EMA follows " +
                                std::to_string(params_.size()));
  for (size_t k = 0; k < params.size(); ++k) {
    if (params[k]->value.shape() != shadow_[k].shape())
      throw std::invalid_argument("EMA::copy_to: parameter '" + params[k]->name + "' has shape " +
                                  params[k]->value.shape().str() + ", the EMA holds " +
                                  shadow_[k].shape().str());
    std::copy(shadow_[k].data(), shadow_[k].data() + shadow_[k].numel(), params[k]->value.data());
  }
}

template <class T>
void EMA<T>::swap_with_params() {
  for (size_t k = 0; k < params_.size(); ++k) {
    T* e = shadow_[k].data();
    T* w = params_[k]->value.data();
    for (int64_t i = 0; i < shadow_[k].numel(); ++i) std::swap(e[i], w[i]);
  }
}

template <class T>
std::vector<OptimizerState<T>> EMA<T>::state() {
  std::vector<OptimizerState<T>> s;
  for (size_t k = 0; k < shadow_.size(); ++k) s.push_back({params_[k]->name, "ema", &shadow_[k]});
  return s;
}

template class Optimizer<float>;
template class Optimizer<double>;
template class SGD<float>;
template class SGD<double>;
template class Adam<float>;
template class Adam<double>;
template class EMA<float>;
template class EMA<double>;
template double grad_norm<float>(const ParamList<float>&);
template double grad_norm<double>(const ParamList<double>&);
template double clip_grad_norm<float>(const ParamList<float>&, double);
template double clip_grad_norm<double>(const ParamList<double>&, double);

}  // namespace symflow::nn
