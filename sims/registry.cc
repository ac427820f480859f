// The task registry: maps task names to the environment and expert factories of each part.
#include <stdexcept>

#include "sims/env.h"
#include "sims/registry.h"

namespace symflow::sims {

MirrorSide parse_config(const std::string& s) {
  if (s == "e") return MirrorSide::kE;
  if (s == "g_r" || s == "gr") return MirrorSide::kGr;
  throw std::invalid_argument("unknown configuration '" + s + "': expected 'e' or 'g_r'");
}

std::vector<std::string> task_names() {
  return {"pusht", "reach", "box_lift", "cabinet_open", "can_in_bowl"};
}

std::unique_ptr<Env> make_env(const std::string& task, [[maybe_unused]] const std::string& variant) {
#ifdef SYMFLOW_HAVE_PUSHT
  if (task == "pusht") return make_pusht_env(variant);
#endif
#ifdef SYMFLOW_HAVE_MOBILE
  if (task == "reach" || task == "box_lift" || task == "cabinet_open" || task == "can_in_bowl")
    return make_mobile_env(task, variant);
#endif
  std::string known;
  for (const auto& t : task_names()) known += (known.empty() ? "" : ", ") + t;
  throw std::invalid_argument("unknown or unavailable task '" + task + "' (tasks: " + known + ")");
}

std::unique_ptr<Expert> make_expert(const Env& env, const std::string& expert) {
#ifdef SYMFLOW_HAVE_PUSHT
  if (env.task() == "pusht") return make_pusht_expert(env, expert);
#endif
#ifdef SYMFLOW_HAVE_MOBILE
  if (env.task() != "pusht") {
    if (!expert.empty() && expert != "default")
      throw std::invalid_argument("unknown expert '" + expert + "' for task '" + env.task() +
                                  "' (it has one scripted expert: leave the name empty)");
    return make_mobile_expert(env);
  }
#endif
  throw std::invalid_argument("no scripted expert for task '" + env.task() + "'");
}

}  // namespace symflow::sims
