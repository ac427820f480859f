// Euler, midpoint and RK4 integration of the learned flow.
#include "flowmatch/sampler.h"

#include <cstring>
#include <stdexcept>

namespace symflow::fm {
namespace {

// out (B x C) = v(a, x, k) at one time k for every row.
void velocity(const VelocityField& field, ad::Tape<float>& tape, const float* obs, const float* a,
              float k, int B, int obs_size, int C, float* out) {
  tape.clear();
  tape.set_grad_enabled(false);
  ad::Var<float> vo = tape.input(obs, {B, obs_size});
  ad::Var<float> va = tape.input(a, {B, C});
  ad::Var<float> vk = tape.full({B}, k);
  ad::Var<float> v = field.forward(vo, va, vk);
  if (v.shape() != ad::Shape{B, C})
    throw std::logic_error("integrate_flow: velocity field returned " + v.shape().str());
  std::memcpy(out, v.value(), sizeof(float) * size_t(B) * C);
}

}  // namespace

void integrate_flow(const VelocityField& field, ad::Tape<float>& tape, const float* obs, float* a,
                    int B, int obs_size, int C, Integrator integrator, int steps,
                    std::vector<float>& scratch) {
  if (steps < 1) throw std::invalid_argument("integrate_flow: steps must be >= 1");
  const size_t n = size_t(B) * C;
  scratch.resize(5 * n);
  float *k1 = scratch.data(), *k2 = k1 + n, *k3 = k2 + n, *k4 = k3 + n, *tmp = k4 + n;
  const float h = 1.0f / float(steps);
  for (int s = 0; s < steps; ++s) {
    const float t = float(s) * h;
    switch (integrator) {
      case Integrator::kEuler:
        velocity(field, tape, obs, a, t, B, obs_size, C, k1);
        for (size_t i = 0; i < n; ++i) a[i] += h * k1[i];
        break;
      case Integrator::kMidpoint:
        velocity(field, tape, obs, a, t, B, obs_size, C, k1);
        for (size_t i = 0; i < n; ++i) tmp[i] = a[i] + 0.5f * h * k1[i];
        velocity(field, tape, obs, tmp, t + 0.5f * h, B, obs_size, C, k2);
        for (size_t i = 0; i < n; ++i) a[i] += h * k2[i];
        break;
      case Integrator::kRK4:
        velocity(field, tape, obs, a, t, B, obs_size, C, k1);
        for (size_t i = 0; i < n; ++i) tmp[i] = a[i] + 0.5f * h * k1[i];
        velocity(field, tape, obs, tmp, t + 0.5f * h, B, obs_size, C, k2);
        for (size_t i = 0; i < n; ++i) tmp[i] = a[i] + 0.5f * h * k2[i];
        velocity(field, tape, obs, tmp, t + 0.5f * h, B, obs_size, C, k3);
        for (size_t i = 0; i < n; ++i) tmp[i] = a[i] + h * k3[i];
        velocity(field, tape, obs, tmp, t + h, B, obs_size, C, k4);
        for (size_t i = 0; i < n; ++i)
          a[i] += h / 6.0f * (k1[i] + 2.0f * k2[i] + 2.0f * k3[i] + k4[i]);
        break;
    }
  }
  tape.clear();
}

}  // namespace symflow::fm
