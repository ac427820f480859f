// Owning handles for cairo objects: destroyed on every way out of a scope, exceptions included
// (write_png leaked its surface when the output file could not be opened).
#pragma once

#include <cairo/cairo.h>

#include <memory>

namespace symflow::sims {

struct CairoSurfaceDestroy {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};
struct CairoDestroy {
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};
using CairoSurface = std::unique_ptr<cairo_surface_t, CairoSurfaceDestroy>;
using CairoContext = std::unique_ptr<cairo_t, CairoDestroy>;

}  // namespace symflow::sims
