// Off-screen rendering of a MuJoCo 2.2 model on a machine with no GPU and no display, through an
// OSMesa (software OpenGL) context.
//
//   sims::MujocoRenderer renderer(model, 320, 240);   // model's offwidth/offheight >= 320 x 240
//   sims::FreeCamera cam;                               // azimuth, elevation, distance, lookat
//   cam.lookat[2] = 0.8;
//   sims::Image frame = renderer.render(data, cam);     // RGB, rows top to bottom
//
// Threads: an OpenGL context is current on one thread at a time and MuJoCo's renderer is not
// thread-safe. Create and use each MujocoRenderer on a single thread (one OSMesa context per
// thread); to render from several threads, give each thread its own renderer. Several renderers
// on one thread are fine: render() makes its own context current first.
//
// The model's <visual><global offwidth=".." offheight=".."/> must be at least the image size
// (MuJoCo's off-screen framebuffer has that size; the default is 640 x 480); the constructor
// throws otherwise. The renderer uploads the model's meshes and textures at construction, so it
// belongs to that one model: build a new one for another model.
#pragma once

#include <mujoco/mujoco.h>

#include <memory>

#include "sims/env.h"

namespace symflow::sims {

// A free camera looking at `lookat` from `distance` metres away; azimuth and elevation in
// degrees as in MuJoCo's viewer (elevation < 0 looks down).
struct FreeCamera {
  double azimuth = 90.0;
  double elevation = -25.0;
  double distance = 3.0;
  double lookat[3] = {0.0, 0.0, 0.5};
};

class MujocoRenderer {
 public:
  // `model` must outlive the renderer. max_geom bounds the scene's geoms (decorations included).
  // Throws std::runtime_error if OSMesa or MuJoCo's context cannot be made, and
  // std::invalid_argument if width x height exceeds the model's off-screen buffer.
  MujocoRenderer(const mjModel* model, int width, int height, int max_geom = 4000);
  ~MujocoRenderer();
  MujocoRenderer(const MujocoRenderer&) = delete;
  MujocoRenderer& operator=(const MujocoRenderer&) = delete;

  // Renders `data` (of the constructor's model) from a free camera.
  Image render(const mjData* data, const FreeCamera& camera);
  // Renders from the model's camera `camera_id` (0 .. model->ncam - 1).
  Image render_fixed(const mjData* data, int camera_id);

  int width() const { return width_; }
  int height() const { return height_; }
  // What to draw (frames, contact points, ...): MuJoCo's options, defaults from mjv_defaultOption.
  mjvOption& options();

 private:
  Image render_camera(const mjData* data, mjvCamera* cam);

  struct Impl;
  std::unique_ptr<Impl> impl_;
  const mjModel* model_;
  int width_, height_;
};

}  // namespace symflow::sims
