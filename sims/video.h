// Image and video output for every task's renders (sims::Image frames, RGB, rows top to bottom).
//
//   std::vector<sims::Image> frames;              // e.g. env.render(256, 256) after each step
//   sims::write_gif("episode.gif", frames, 10.0);  // animated, loops, 10 frames a second
//   sims::write_png("episode.png", sims::make_strip(frames, 8));  // 8 frames side by side
//
// GIFs use one fixed 256-colour palette (a 6 x 6 x 6 colour cube plus 40 greys; each pixel takes
// its nearest entry), so every frame of every task is quantised the same way and no frame needs
// its own colour map. Both writers write to `path + ".tmp"` and rename it, so a reader never
// sees a half-written file. Errors throw std::runtime_error naming the file.
#pragma once

#include <string>
#include <vector>

#include "sims/env.h"

namespace symflow::sims {

// Writes an animated GIF of `frames` (all the same size, at least one) at `fps` frames a second
// (GIF delays are in hundredths of a second: 100 / fps rounded, at least 2). Loops forever.
void write_gif(const std::string& path, const std::vector<Image>& frames, double fps = 10.0);

// Writes `image` as an 8-bit RGB PNG (cairo).
void write_png(const std::string& path, const Image& image);

// A grid of `count` frames picked evenly from `frames` (first and last included; all of
// `frames` if there are fewer), `columns` per row (0: one row), separated by `gap` white pixels.
Image make_strip(const std::vector<Image>& frames, int count, int columns = 0, int gap = 4);

// The palette index write_gif() gives an RGB colour, and the palette's colour of an index
// (exposed for tests).
int gif_palette_index(uint8_t r, uint8_t g, uint8_t b);
void gif_palette_color(int index, uint8_t* rgb);

}  // namespace symflow::sims
