// Factories each part of sims/ implements; make_env()/make_expert() in env.h dispatch to them.
#pragma once

#include <memory>
#include <string>

#include "sims/env.h"

namespace symflow::sims {

// Push-T (sims/pusht*.cc). variant: "" or "default" (state obs), "keypoints".
std::unique_ptr<Env> make_pusht_env(const std::string& variant);
std::unique_ptr<Expert> make_pusht_expert(const Env& env, const std::string& expert);

// The bimanual mobile manipulator (sims/mobile/*.cc). task: reach, box_lift, cabinet_open,
// can_in_bowl; variant "" = the task's default, or "narrow" / "wide" where the task has them.
std::unique_ptr<Env> make_mobile_env(const std::string& task, const std::string& variant);
std::unique_ptr<Expert> make_mobile_expert(const Env& env);

}  // namespace symflow::sims
