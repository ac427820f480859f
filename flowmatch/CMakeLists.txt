# flowmatch: datasets, collection, normalisation, windows, the velocity fields (MLP, transformer,
# and the equivariant EMLP / ETransformer), the four methods, samplers, the trainer, the policy
# and evaluation.
symflow_library(flowmatch
  SOURCES dataset.cc collect.cc normalizer.cc windows.cc toy_env.cc velocity.cc
          velocity_transformer.cc velocity_equivariant.cc sampler.cc trainer.cc policy.cc
          evaluate.cc config.cc
  PUBLIC nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX sims nn autodiff equivariance
         symflow_dep::hdf5)
# The example experiment of docs/example_experiment.md (built with the project, not run by tests).
add_executable(fm_example_toy_mirror examples/toy_mirror_transfer.cc)
target_link_libraries(fm_example_toy_mirror PRIVATE flowmatch)
