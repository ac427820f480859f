// MuJoCo off-screen rendering through OSMesa on a tiny model: a red box on a grey plane.
#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <array>
#include <cstring>
#include <memory>
#include <set>
#include <stdexcept>

#include "sims/mujoco_render.h"

namespace symflow::sims {
namespace {

const char* kXml = R"(
<mujoco>
  <visual><global offwidth="160" offheight="120"/></visual>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.6 0.6 0.6 1"/>
    <body name="box" pos="0 0 0.2">
      <freejoint/>
      <geom type="box" size="0.2 0.2 0.2" rgba="0.9 0.1 0.1 1"/>
    </body>
  </worldbody>
</mujoco>)";

struct Model {
  mjModel* m = nullptr;
  mjData* d = nullptr;
  Model() {
    char err[500] = "";
    auto vfs = std::make_unique<mjVFS>();  // about 2 MB: not on the stack
    mj_defaultVFS(vfs.get());
    mj_makeEmptyFileVFS(vfs.get(), "tiny.xml", static_cast<int>(std::strlen(kXml)));
    std::memcpy(vfs->filedata[0], kXml, std::strlen(kXml));
    m = mj_loadXML("tiny.xml", vfs.get(), err, sizeof(err));
    mj_deleteVFS(vfs.get());
    if (!m) throw std::runtime_error(err);
    d = mj_makeData(m);
    mj_forward(m, d);
  }
  ~Model() {
    mj_deleteData(d);
    mj_deleteModel(m);
  }
};

std::array<int, 3> pixel(const Image& im, int x, int y) {
  const size_t i = (static_cast<size_t>(y) * im.width + x) * 3;
  return {im.rgb[i], im.rgb[i + 1], im.rgb[i + 2]};
}

TEST(MujocoRender, DrawsTheBoxOnThePlane) {
  Model model;
  MujocoRenderer r(model.m, 160, 120);
  FreeCamera cam;
  cam.azimuth = 90;
  cam.elevation = -15;
  cam.distance = 2.0;
  cam.lookat[0] = 0;
  cam.lookat[1] = 0;
  cam.lookat[2] = 0.2;
  const Image im = r.render(model.d, cam);
  ASSERT_EQ(im.width, 160);
  ASSERT_EQ(im.height, 120);
  ASSERT_EQ(im.rgb.size(), 160u * 120 * 3);
  // Not one flat colour.
  std::set<std::array<int, 3>> colours;
  for (int y = 0; y < 120; y += 3)
    for (int x = 0; x < 160; x += 3) colours.insert(pixel(im, x, y));
  EXPECT_GT(colours.size(), 10u);
  // The box is in the middle and red.
  const auto c = pixel(im, 80, 60);
  EXPECT_GT(c[0], c[1] + 60) << c[0] << " " << c[1] << " " << c[2];
  // Rows are top-down: the lit grey plane fills the bottom row, the background the top row.
  const auto top = pixel(im, 5, 2), bottom = pixel(im, 5, 117);
  EXPECT_GT(bottom[0] + bottom[1] + bottom[2], top[0] + top[1] + top[2] + 60);

  // Move the box away: the middle is no longer red, and the same state renders identically.
  model.d->qpos[0] = 1.5;
  mj_forward(model.m, model.d);
  const Image moved = r.render(model.d, cam);
  const auto c2 = pixel(moved, 80, 60);
  EXPECT_LT(c2[0], c2[1] + 30);
  EXPECT_EQ(r.render(model.d, cam).rgb, moved.rgb);
}

TEST(MujocoRender, ChecksTheOffscreenBufferSize) {
  Model model;
  EXPECT_THROW(MujocoRenderer(model.m, 320, 120), std::invalid_argument);
  EXPECT_THROW(MujocoRenderer(model.m, 0, 10), std::invalid_argument);
  // Two renderers on one thread each make their own context current.
  MujocoRenderer a(model.m, 64, 48), b(model.m, 32, 24);
  FreeCamera cam;
  EXPECT_EQ(a.render(model.d, cam).width, 64);
  EXPECT_EQ(b.render(model.d, cam).width, 32);
  EXPECT_EQ(a.render(model.d, cam).height, 48);
}

}  // namespace
}  // namespace symflow::sims
