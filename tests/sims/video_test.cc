// Video output: GIF and PNG files decode back to what was written; Push-T's render draws the
// scene where the state says.
#include "sims/video.h"

#include <cairo/cairo.h>
#include <gif_lib.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "sims/pusht.h"
#include "tests/support/scratch.h"

namespace symflow::sims {
namespace {

namespace fs = std::filesystem;

Image solid(int w, int h, uint8_t r, uint8_t g, uint8_t b) {
  Image im;
  im.width = w;
  im.height = h;
  im.rgb.resize(static_cast<size_t>(w) * h * 3);
  for (size_t i = 0; i < im.rgb.size(); i += 3) {
    im.rgb[i] = r;
    im.rgb[i + 1] = g;
    im.rgb[i + 2] = b;
  }
  return im;
}

// A file name in this process's own scratch folder (unique per run).
fs::path temp_file(const std::string& name) { return test::scratch_path(name); }

TEST(Video, PaletteIsNearest) {
  uint8_t c[3];
  // Colours on the palette map to themselves; a mid grey maps to a grey.
  for (const auto& rgb :
       {std::array<uint8_t, 3>{0, 0, 0}, {255, 255, 255}, {255, 0, 0}, {51, 102, 204}}) {
    gif_palette_color(gif_palette_index(rgb[0], rgb[1], rgb[2]), c);
    EXPECT_EQ(c[0], rgb[0]);
    EXPECT_EQ(c[1], rgb[1]);
    EXPECT_EQ(c[2], rgb[2]);
  }
  gif_palette_color(gif_palette_index(128, 128, 128), c);
  EXPECT_EQ(c[0], c[1]);
  EXPECT_NEAR(c[0], 128, 4);
  // Every colour is within the cube's half step (26) plus the 5-bit lookup's 8 per channel.
  for (int r = 0; r < 256; r += 17)
    for (int b = 0; b < 256; b += 13) {
      gif_palette_color(gif_palette_index(r, 90, b), c);
      ASSERT_LE(std::abs(c[0] - r), 34);
      ASSERT_LE(std::abs(c[1] - 90), 34);
      ASSERT_LE(std::abs(c[2] - b), 34);
    }
}

TEST(Video, GifDecodesBack) {
  std::vector<Image> frames = {solid(20, 10, 255, 0, 0), solid(20, 10, 0, 0, 255),
                               solid(20, 10, 255, 255, 255)};
  frames[1].rgb[(3 * 20 + 7) * 3 + 1] = 255;  // one green-ish pixel at (7, 3)
  const auto path = temp_file("a.gif");
  write_gif(path.string(), frames, 5.0);
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));
  int err = 0;
  GifFileType* gif = DGifOpenFileName(path.c_str(), &err);
  ASSERT_NE(gif, nullptr);
  ASSERT_EQ(DGifSlurp(gif), GIF_OK);
  EXPECT_EQ(gif->SWidth, 20);
  EXPECT_EQ(gif->SHeight, 10);
  ASSERT_EQ(gif->ImageCount, 3);
  GraphicsControlBlock gcb;
  ASSERT_EQ(DGifSavedExtensionToGCB(gif, 1, &gcb), GIF_OK);
  EXPECT_EQ(gcb.DelayTime, 20);  // 5 fps
  const ColorMapObject* cmap = gif->SColorMap;
  ASSERT_NE(cmap, nullptr);
  auto color = [&](int frame, int x, int y) {
    const int idx = gif->SavedImages[frame].RasterBits[y * 20 + x];
    return std::array<int, 3>{cmap->Colors[idx].Red, cmap->Colors[idx].Green,
                              cmap->Colors[idx].Blue};
  };
  EXPECT_EQ(color(0, 0, 0), (std::array<int, 3>{255, 0, 0}));
  EXPECT_EQ(color(1, 0, 0), (std::array<int, 3>{0, 0, 255}));
  EXPECT_EQ(color(1, 7, 3), (std::array<int, 3>{0, 255, 255}));
  EXPECT_EQ(color(2, 19, 9), (std::array<int, 3>{255, 255, 255}));
  DGifCloseFile(gif, &err);
  fs::remove(path);
  // Frames of different sizes are an error naming the frame.
  frames.push_back(solid(5, 5, 0, 0, 0));
  try {
    write_gif(path.string(), frames);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("frame 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(write_gif(path.string(), {}), std::invalid_argument);
}

TEST(Video, PngStripDecodesBack) {
  std::vector<Image> frames;
  for (int i = 0; i < 10; ++i) frames.push_back(solid(6, 4, static_cast<uint8_t>(25 * i), 0, 0));
  const Image strip = make_strip(frames, 4, 2, 1);  // frames 0, 3, 6, 9 on a 2 x 2 grid
  EXPECT_EQ(strip.width, 13);
  EXPECT_EQ(strip.height, 9);
  const auto path = temp_file("s.png");
  write_png(path.string(), strip);
  cairo_surface_t* s = cairo_image_surface_create_from_png(path.c_str());
  ASSERT_EQ(cairo_surface_status(s), CAIRO_STATUS_SUCCESS);
  ASSERT_EQ(cairo_image_surface_get_width(s), 13);
  ASSERT_EQ(cairo_image_surface_get_height(s), 9);
  const unsigned char* d = cairo_image_surface_get_data(s);
  const int stride = cairo_image_surface_get_stride(s);
  auto red = [&](int x, int y) {
    return (reinterpret_cast<const uint32_t*>(d + y * stride)[x] >> 16) & 0xff;
  };
  EXPECT_EQ(red(0, 0), 0u);     // frame 0
  EXPECT_EQ(red(7, 0), 75u);    // frame 3
  EXPECT_EQ(red(0, 5), 150u);   // frame 6
  EXPECT_EQ(red(12, 8), 225u);  // frame 9
  EXPECT_EQ(red(6, 0), 255u);   // the white gap
  cairo_surface_destroy(s);
  // A folder that cannot exist (its parent is a regular file): a clear error, nothing written.
  const std::string below_a_file = (path / "x.png").string();
  EXPECT_THROW(write_png(below_a_file, strip), std::runtime_error);
  EXPECT_TRUE(fs::is_regular_file(path));
  fs::remove(path);
}

TEST(Video, PushTRenderDrawsTheState) {
  PushTEnv env(false);
  env.reset(4, MirrorSide::kE);
  const Image im = env.render(128, 128);
  ASSERT_EQ(im.rgb.size(), 128u * 128 * 3);
  auto px = [&](double u, double v) {  // pixel at goal-centred (u, v)
    const int x = static_cast<int>((u + 256) / 4), y = static_cast<int>((v + 256) / 4);
    return std::array<int, 3>{im.rgb[(y * 128 + x) * 3], im.rgb[(y * 128 + x) * 3 + 1],
                              im.rgb[(y * 128 + x) * 3 + 2]};
  };
  const auto a = env.agent_position();
  const auto agent = px(a[0], a[1]);
  EXPECT_GT(agent[2], agent[0] + 60);  // the disc is blue
  // The goal's stem is green-tinted where the block is not.
  const pusht::Pose g = pusht::goal_pose();
  const double c = std::cos(g.theta), s = std::sin(g.theta);
  if (pusht::distance_to_t(env.block_pose(), -s * 90, c * 90) > 5) {
    const auto goal = px(-s * 90, c * 90);
    EXPECT_GT(goal[1], goal[0] + 20);
  }
  // Walls are drawn darker than the field.
  EXPECT_LT(px(-254, 0)[0], px(-200, 10)[0] - 50);
  // Frames change as the agent moves.
  const double target[2] = {a[0] + 50, a[1]};
  for (int i = 0; i < 5; ++i) env.step(target);
  EXPECT_NE(env.render(128, 128).rgb, im.rgb);
  EXPECT_THROW(env.render(0, 10), std::invalid_argument);
}

}  // namespace
}  // namespace symflow::sims
