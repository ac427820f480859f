// GIF (giflib) and PNG (cairo) output of rendered frames; see sims/video.h.
#include "sims/video.h"

#include <cairo/cairo.h>
#include <fcntl.h>
#include <gif_lib.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "common/atomic_file.h"
#include "sims/cairo_handles.h"

namespace symflow::sims {

namespace {

// Palette: entries 0..215 the colour cube (r, g, b in {0, 51, ..., 255}), 216..255 greys.
std::array<uint8_t, 768> make_palette() {
  std::array<uint8_t, 768> p{};
  for (int i = 0; i < 216; ++i) {
    p[3 * i + 0] = static_cast<uint8_t>(51 * (i / 36));
    p[3 * i + 1] = static_cast<uint8_t>(51 * ((i / 6) % 6));
    p[3 * i + 2] = static_cast<uint8_t>(51 * (i % 6));
  }
  for (int k = 0; k < 40; ++k) {  // greys between the cube's levels: 255 * (k + 1) / 41
    const auto g = static_cast<uint8_t>(std::lround(255.0 * (k + 1) / 41.0));
    p[3 * (216 + k) + 0] = p[3 * (216 + k) + 1] = p[3 * (216 + k) + 2] = g;
  }
  return p;
}

const std::array<uint8_t, 768>& palette() {
  static const std::array<uint8_t, 768> p = make_palette();
  return p;
}

// Nearest palette entry for every 5-bit-per-channel colour (32^3 entries), built once.
const std::vector<uint8_t>& lookup() {
  static const std::vector<uint8_t> table = [] {
    const auto& p = palette();
    std::vector<uint8_t> t(32 * 32 * 32);
    for (int r = 0; r < 32; ++r)
      for (int g = 0; g < 32; ++g)
        for (int b = 0; b < 32; ++b) {
          // The cell's representative spans 0..255 exactly, so black and white stay exact.
          const int cr = (r * 255 + 15) / 31, cg = (g * 255 + 15) / 31, cb = (b * 255 + 15) / 31;
          int best = 0, best_d = 1 << 30;
          for (int i = 0; i < 256; ++i) {
            const int dr = cr - p[3 * i], dg = cg - p[3 * i + 1], db = cb - p[3 * i + 2];
            const int d = 3 * dr * dr + 4 * dg * dg + 2 * db * db;  // rough perceptual weights
            if (d < best_d) best_d = d, best = i;
          }
          t[(r * 32 + g) * 32 + b] = static_cast<uint8_t>(best);
        }
    return t;
  }();
  return table;
}

void check_image(const Image& im, const std::string& what) {
  if (im.width <= 0 || im.height <= 0 ||
      im.rgb.size() != static_cast<size_t>(im.width) * im.height * 3)
    throw std::invalid_argument(what + ": image is " + std::to_string(im.width) + " x " +
                                std::to_string(im.height) + " with " +
                                std::to_string(im.rgb.size()) + " bytes (expected w * h * 3 > 0)");
}

}  // namespace

int gif_palette_index(uint8_t r, uint8_t g, uint8_t b) {
  return lookup()[((r >> 3) * 32 + (g >> 3)) * 32 + (b >> 3)];
}

void gif_palette_color(int index, uint8_t* rgb) {
  if (index < 0 || index > 255)
    throw std::invalid_argument("gif_palette_color: index " + std::to_string(index));
  for (int c = 0; c < 3; ++c) rgb[c] = palette()[3 * index + c];
}

void write_gif(const std::string& path, const std::vector<Image>& frames, double fps) {
  if (frames.empty()) throw std::invalid_argument("write_gif '" + path + "': no frames");
  if (!(fps > 0)) throw std::invalid_argument("write_gif '" + path + "': fps must be > 0");
  const int w = frames[0].width, h = frames[0].height;
  for (size_t i = 0; i < frames.size(); ++i) {
    check_image(frames[i], "write_gif '" + path + "' frame " + std::to_string(i));
    if (frames[i].width != w || frames[i].height != h)
      throw std::invalid_argument("write_gif '" + path + "': frame " + std::to_string(i) + " is " +
                                  std::to_string(frames[i].width) + " x " +
                                  std::to_string(frames[i].height) + ", frame 0 is " +
                                  std::to_string(w) + " x " + std::to_string(h));
  }
  AtomicFile out(path);  // removes the temporary file on every failure below
  const std::string tmp = out.tmp().string();
  int err = 0;
  // Our own open() so the file gets the usual 0666 & ~umask (giflib's own open makes it 0600).
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0666);
  if (fd < 0) throw std::runtime_error("write_gif: cannot create '" + tmp + "'");
  GifFileType* gif = EGifOpenFileHandle(fd, &err);  // owns fd from here on
  if (!gif) {
    ::close(fd);
    throw std::runtime_error("write_gif: cannot open '" + tmp + "': " + GifErrorString(err));
  }
  auto fail = [&](const char* step) {
    const int code = gif->Error;  // read before EGifCloseFile frees gif
    int e2 = 0;
    EGifCloseFile(gif, &e2);
    throw std::runtime_error("write_gif '" + path + "': " + step +
                             " failed: " + GifErrorString(code));
  };
  GifColorType colors[256];
  for (int i = 0; i < 256; ++i) {
    colors[i].Red = palette()[3 * i];
    colors[i].Green = palette()[3 * i + 1];
    colors[i].Blue = palette()[3 * i + 2];
  }
  ColorMapObject* cmap = GifMakeMapObject(256, colors);
  EGifSetGifVersion(gif, true);
  const int put = EGifPutScreenDesc(gif, w, h, 8, 0, cmap);
  GifFreeMapObject(cmap);
  if (put == GIF_ERROR) fail("EGifPutScreenDesc");
  // NETSCAPE2.0 application extension: loop forever.
  const unsigned char loop[3] = {1, 0, 0};
  if (EGifPutExtensionLeader(gif, APPLICATION_EXT_FUNC_CODE) == GIF_ERROR ||
      EGifPutExtensionBlock(gif, 11, "NETSCAPE2.0") == GIF_ERROR ||
      EGifPutExtensionBlock(gif, 3, loop) == GIF_ERROR || EGifPutExtensionTrailer(gif) == GIF_ERROR)
    fail("loop extension");
  const int delay = std::max(2, static_cast<int>(std::lround(100.0 / fps)));
  std::vector<GifByteType> line(w);
  for (const Image& f : frames) {
    GraphicsControlBlock gcb;
    gcb.DisposalMode = DISPOSE_DO_NOT;
    gcb.UserInputFlag = false;
    gcb.DelayTime = delay;
    gcb.TransparentColor = NO_TRANSPARENT_COLOR;
    GifByteType ext[4];
    const size_t n = EGifGCBToExtension(&gcb, ext);
    if (EGifPutExtension(gif, GRAPHICS_EXT_FUNC_CODE, static_cast<int>(n), ext) == GIF_ERROR)
      fail("graphics control extension");
    if (EGifPutImageDesc(gif, 0, 0, w, h, false, nullptr) == GIF_ERROR) fail("EGifPutImageDesc");
    for (int y = 0; y < h; ++y) {
      const uint8_t* px = &f.rgb[static_cast<size_t>(y) * w * 3];
      for (int x = 0; x < w; ++x)
        line[x] =
            static_cast<GifByteType>(gif_palette_index(px[3 * x], px[3 * x + 1], px[3 * x + 2]));
      if (EGifPutLine(gif, line.data(), w) == GIF_ERROR) fail("EGifPutLine");
    }
  }
  if (EGifCloseFile(gif, &err) == GIF_ERROR)
    throw std::runtime_error("write_gif '" + path + "': closing failed: " + GifErrorString(err));
  out.commit();
}

void write_png(const std::string& path, const Image& image) {
  check_image(image, "write_png '" + path + "'");
  const CairoSurface owner(
      cairo_image_surface_create(CAIRO_FORMAT_RGB24, image.width, image.height));
  cairo_surface_t* surf = owner.get();
  if (cairo_surface_status(surf) != CAIRO_STATUS_SUCCESS) {
    throw std::runtime_error("write_png '" + path + "': cannot create a " +
                             std::to_string(image.width) + " x " + std::to_string(image.height) +
                             " surface");
  }
  cairo_surface_flush(surf);
  unsigned char* data = cairo_image_surface_get_data(surf);
  const int stride = cairo_image_surface_get_stride(surf);
  for (int y = 0; y < image.height; ++y) {
    auto* row = reinterpret_cast<uint32_t*>(data + static_cast<size_t>(y) * stride);
    const uint8_t* px = &image.rgb[static_cast<size_t>(y) * image.width * 3];
    for (int x = 0; x < image.width; ++x)
      row[x] = (uint32_t{px[3 * x]} << 16) | (uint32_t{px[3 * x + 1]} << 8) | px[3 * x + 2];
  }
  cairo_surface_mark_dirty(surf);
  AtomicFile out(path);
  const cairo_status_t st = cairo_surface_write_to_png(surf, out.tmp().c_str());
  if (st != CAIRO_STATUS_SUCCESS)
    throw std::runtime_error("write_png: cannot write '" + out.tmp().string() +
                             "': " + cairo_status_to_string(st));
  out.commit();
}

Image make_strip(const std::vector<Image>& frames, int count, int columns, int gap) {
  if (frames.empty()) throw std::invalid_argument("make_strip: no frames");
  if (count <= 0) throw std::invalid_argument("make_strip: count must be > 0");
  for (size_t i = 0; i < frames.size(); ++i)
    check_image(frames[i], "make_strip frame " + std::to_string(i));
  const int n = std::min<int>(count, static_cast<int>(frames.size()));
  const int cols = columns > 0 ? std::min(columns, n) : n;
  const int rows = (n + cols - 1) / cols;
  const int w = frames[0].width, h = frames[0].height;
  gap = std::max(0, gap);
  Image out;
  out.width = cols * w + (cols - 1) * gap;
  out.height = rows * h + (rows - 1) * gap;
  out.rgb.assign(static_cast<size_t>(out.width) * out.height * 3, 255);
  for (int k = 0; k < n; ++k) {
    // Evenly spaced, first and last frame included.
    const size_t idx = n == 1 ? 0
                              : static_cast<size_t>(std::lround(static_cast<double>(k) *
                                                                (frames.size() - 1) / (n - 1)));
    const Image& f = frames[idx];
    if (f.width != w || f.height != h)
      throw std::invalid_argument("make_strip: frame " + std::to_string(idx) +
                                  " differs in size from frame 0");
    const int ox = (k % cols) * (w + gap), oy = (k / cols) * (h + gap);
    for (int y = 0; y < h; ++y)
      std::copy_n(&f.rgb[static_cast<size_t>(y) * w * 3], static_cast<size_t>(w) * 3,
                  &out.rgb[(static_cast<size_t>(oy + y) * out.width + ox) * 3]);
  }
  return out;
}

}  // namespace symflow::sims
