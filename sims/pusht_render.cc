// Push-T drawing with cairo: field, walls, goal T, block T, agent trail and disc.
#include <cairo/cairo.h>

#include <cmath>
#include <stdexcept>

#include "sims/cairo_handles.h"
#include "sims/pusht.h"

namespace symflow::sims {

using namespace pusht;

namespace {

// Field pixel x = u + 256 maps to image column x * width / 512; y likewise (rows grow downward).
void t_path(cairo_t* cr, const Pose& p) {
  const auto k = corners(p);
  cairo_move_to(cr, k[0][0] + kGoalCentre, k[0][1] + kGoalCentre);
  for (int i = 1; i < 8; ++i) cairo_line_to(cr, k[i][0] + kGoalCentre, k[i][1] + kGoalCentre);
  cairo_close_path(cr);
}

}  // namespace

Image PushTEnv::render(int width, int height) const {
  if (width <= 0 || height <= 0 || width > 8192 || height > 8192)
    throw std::invalid_argument("pusht render: image size " + std::to_string(width) + " x " +
                                std::to_string(height) + " is out of range (1..8192)");
  const CairoSurface surface(cairo_image_surface_create(CAIRO_FORMAT_RGB24, width, height));
  cairo_surface_t* surf = surface.get();
  CairoContext context(cairo_create(surf));
  cairo_t* cr = context.get();
  cairo_scale(cr, width / (2 * kGoalCentre), height / (2 * kGoalCentre));
  const double lw = 2 * kGoalCentre / std::max(width, height);  // one image pixel, in field px

  // Walls (the outer band), then the field inside the inner faces.
  cairo_set_source_rgb(cr, 0.45, 0.45, 0.48);
  cairo_paint(cr);
  const double lo = kGoalCentre - kWallInner, size = 2 * kWallInner;
  cairo_rectangle(cr, lo, lo, size, size);
  cairo_set_source_rgb(cr, 0.96, 0.96, 0.94);
  cairo_fill(cr);
  // The mirror axis u + v = 0 (x + y = 512), dashed.
  const double dash[] = {6.0, 6.0};
  cairo_set_dash(cr, dash, 2, 0);
  cairo_move_to(cr, lo, lo + size);
  cairo_line_to(cr, lo + size, lo);
  cairo_set_source_rgba(cr, 0.3, 0.3, 0.3, 0.35);
  cairo_set_line_width(cr, std::max(1.0, lw));
  cairo_stroke(cr);
  cairo_set_dash(cr, nullptr, 0, 0);

  // Goal T: translucent green, outlined.
  t_path(cr, goal_pose());
  cairo_set_source_rgba(cr, 0.2, 0.75, 0.3, 0.35);
  cairo_fill_preserve(cr);
  cairo_set_source_rgb(cr, 0.1, 0.5, 0.2);
  cairo_set_line_width(cr, std::max(2.0, 2 * lw));
  cairo_stroke(cr);

  // Block T.
  t_path(cr, block_pose());
  cairo_set_source_rgba(cr, 0.42, 0.47, 0.6, 0.9);
  cairo_fill_preserve(cr);
  cairo_set_source_rgb(cr, 0.2, 0.24, 0.35);
  cairo_set_line_width(cr, std::max(1.5, 1.5 * lw));
  cairo_stroke(cr);
  // Its centre of gravity.
  const auto g = block_cog();
  cairo_arc(cr, g[0] + kGoalCentre, g[1] + kGoalCentre, 3.0, 0, 2 * kPi);
  cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
  cairo_fill(cr);

  // Agent trail, then the disc.
  if (draw_trail_ && trail_.size() > 1) {
    cairo_move_to(cr, trail_[0][0] + kGoalCentre, trail_[0][1] + kGoalCentre);
    for (size_t i = 1; i < trail_.size(); ++i)
      cairo_line_to(cr, trail_[i][0] + kGoalCentre, trail_[i][1] + kGoalCentre);
    cairo_set_source_rgba(cr, 0.85, 0.35, 0.1, 0.6);
    cairo_set_line_width(cr, std::max(1.5, 1.5 * lw));
    cairo_stroke(cr);
  }
  const auto a = agent_position();
  cairo_arc(cr, a[0] + kGoalCentre, a[1] + kGoalCentre, kAgentRadius, 0, 2 * kPi);
  cairo_set_source_rgb(cr, 0.25, 0.4, 0.9);
  cairo_fill_preserve(cr);
  cairo_set_source_rgb(cr, 0.1, 0.15, 0.45);
  cairo_set_line_width(cr, std::max(1.0, lw));
  cairo_stroke(cr);

  context.reset();  // the drawing is done: flush it into the surface
  cairo_surface_flush(surf);
  Image img;
  img.width = width;
  img.height = height;
  img.rgb.resize(static_cast<size_t>(width) * height * 3);
  const unsigned char* data = cairo_image_surface_get_data(surf);
  const int stride = cairo_image_surface_get_stride(surf);
  for (int y = 0; y < height; ++y) {
    const auto* row = reinterpret_cast<const uint32_t*>(data + static_cast<size_t>(y) * stride);
    for (int x = 0; x < width; ++x) {  // CAIRO_FORMAT_RGB24: 0x00RRGGBB in native order
      uint8_t* out = &img.rgb[(static_cast<size_t>(y) * width + x) * 3];
      out[0] = (row[x] >> 16) & 0xff;
      out[1] = (row[x] >> 8) & 0xff;
      out[2] = row[x] & 0xff;
    }
  }
  return img;
}

}  // namespace symflow::sims
