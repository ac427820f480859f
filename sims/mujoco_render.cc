// MuJoCo off-screen rendering through OSMesa; see sims/mujoco_render.h.
#include "sims/mujoco_render.h"

#include <GL/osmesa.h>

#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

namespace symflow::sims {

struct MujocoRenderer::Impl {
  OSMesaContext gl = nullptr;
  std::vector<unsigned char> gl_buffer;  // OSMesa's default framebuffer (w x h x 4), unused by
                                         // MuJoCo, which draws into its own off-screen FBO
  mjvScene scene;
  mjvOption option;
  mjvPerturb perturb;
  mjrContext context;
  bool scene_made = false, context_made = false;
  std::vector<unsigned char> rgb;  // bottom-up rows from mjr_readPixels (h x w x 3)

  void make_current(int w, int h) {
    if (!OSMesaMakeCurrent(gl, gl_buffer.data(), GL_UNSIGNED_BYTE, w, h))
      throw std::runtime_error("MujocoRenderer: OSMesaMakeCurrent failed");
  }
  ~Impl() {
    if (gl) OSMesaMakeCurrent(gl, gl_buffer.data(), GL_UNSIGNED_BYTE, 1, 1);
    if (context_made) mjr_freeContext(&context);
    if (scene_made) mjv_freeScene(&scene);
    if (gl) OSMesaDestroyContext(gl);
  }
};

MujocoRenderer::MujocoRenderer(const mjModel* model, int width, int height, int max_geom)
    : impl_(std::make_unique<Impl>()), model_(model), width_(width), height_(height) {
  if (!model) throw std::invalid_argument("MujocoRenderer: model is null");
  if (width <= 0 || height <= 0)
    throw std::invalid_argument("MujocoRenderer: image size " + std::to_string(width) + " x " +
                                std::to_string(height) + " must be positive");
  if (width > model->vis.global.offwidth || height > model->vis.global.offheight)
    throw std::invalid_argument("MujocoRenderer: image " + std::to_string(width) + " x " +
                                std::to_string(height) + " exceeds the model's off-screen buffer " +
                                std::to_string(model->vis.global.offwidth) + " x " +
                                std::to_string(model->vis.global.offheight) +
                                "; raise <visual><global offwidth=.. offheight=../> in the model");
  Impl& im = *impl_;
  // RGBA colour, 24-bit depth, 8-bit stencil, no accumulation buffer, no shared context.
  im.gl = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
  if (!im.gl) throw std::runtime_error("MujocoRenderer: OSMesaCreateContextExt failed");
  im.gl_buffer.assign(static_cast<size_t>(width) * height * 4, 0);
  im.make_current(width, height);

  mjv_defaultScene(&im.scene);
  mjv_makeScene(model, &im.scene, max_geom);
  im.scene_made = true;
  mjv_defaultOption(&im.option);
  mjv_defaultPerturb(&im.perturb);
  mjr_defaultContext(&im.context);
  mjr_makeContext(model, &im.context, mjFONTSCALE_100);
  im.context_made = true;
  mjr_setBuffer(mjFB_OFFSCREEN, &im.context);
  if (im.context.currentBuffer != mjFB_OFFSCREEN)
    throw std::runtime_error("MujocoRenderer: MuJoCo's off-screen buffer is not supported here");
  im.rgb.resize(static_cast<size_t>(width) * height * 3);
}

MujocoRenderer::~MujocoRenderer() = default;

mjvOption& MujocoRenderer::options() { return impl_->option; }

Image MujocoRenderer::render(const mjData* data, const FreeCamera& camera) {
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FREE;
  cam.azimuth = camera.azimuth;
  cam.elevation = camera.elevation;
  cam.distance = camera.distance;
  for (int i = 0; i < 3; ++i) cam.lookat[i] = camera.lookat[i];
  return render_camera(data, &cam);
}

Image MujocoRenderer::render_fixed(const mjData* data, int camera_id) {
  if (camera_id < 0 || camera_id >= model_->ncam)
    throw std::invalid_argument("MujocoRenderer::render_fixed: camera " +
                                std::to_string(camera_id) + " not in 0.." +
                                std::to_string(model_->ncam - 1));
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FIXED;
  cam.fixedcamid = camera_id;
  return render_camera(data, &cam);
}

Image MujocoRenderer::render_camera(const mjData* data, mjvCamera* cam) {
  if (!data) throw std::invalid_argument("MujocoRenderer::render: data is null");
  Impl& im = *impl_;
  im.make_current(width_, height_);
  mjr_setBuffer(mjFB_OFFSCREEN, &im.context);
  // mjv_updateScene only reads mjData (its pointer is non-const for historical reasons).
  mjv_updateScene(model_, const_cast<mjData*>(data), &im.option, &im.perturb, cam, mjCAT_ALL,
                  &im.scene);
  const mjrRect viewport = {0, 0, width_, height_};
  mjr_render(viewport, &im.scene, &im.context);
  mjr_readPixels(im.rgb.data(), nullptr, viewport, &im.context);
  // OpenGL rows come bottom-up: flip to top-down.
  Image out;
  out.width = width_;
  out.height = height_;
  out.rgb.resize(im.rgb.size());
  const size_t row = static_cast<size_t>(width_) * 3;
  for (int y = 0; y < height_; ++y)
    std::memcpy(&out.rgb[y * row], &im.rgb[(height_ - 1 - y) * row], row);
  return out;
}

}  // namespace symflow::sims
