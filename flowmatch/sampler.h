// ODE samplers of the flow: da/dk = v(a, x, k) from k = 0 (a = a0 ~ N(0, I)) to k = 1.
//
//   Euler:     a += h v(a, k)
//   midpoint:  a += h v(a + h/2 v(a, k), k + h/2)
//   RK4:       the classical four-stage Runge-Kutta step
// with h = 1 / steps. Each velocity evaluation is one forward pass on `tape` with grad mode off.
#pragma once

#include "autodiff/tape.h"
#include "flowmatch/config.h"
#include "flowmatch/velocity.h"

namespace symflow::fm {

// obs (B x obs_size), a (B x chunk_size): in a0, out the sample a1 (normalised units).
// `scratch` is resized as needed (4 B x chunk_size floats); the tape is cleared on every call.
void integrate_flow(const VelocityField& field, ad::Tape<float>& tape, const float* obs, float* a,
                    int B, int obs_size, int chunk_size, Integrator integrator, int steps,
                    std::vector<float>& scratch);

}  // namespace symflow::fm
