# libFuzzer targets, one per parser of symflow (docs/fuzzing.md). Added by the top-level
# CMakeLists.txt only with -DSYMFLOW_BUILD_FUZZ=ON, which also instruments every library
# (fuzz/instrument.cmake). Each target is an executable fuzz_<name>; fuzz/run_short.sh builds and
# runs them all for a minute each, seeded from fuzz/corpus/<name>/.

# symflow_fuzz_target(<name> LIBS ...): fuzz_<name> from <name>_fuzz.cc.
function(symflow_fuzz_target name)
  cmake_parse_arguments(A "" "" "LIBS" ${ARGN})
  add_executable(fuzz_${name} ${name}_fuzz.cc)
  target_link_libraries(fuzz_${name} PRIVATE ${A_LIBS})
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endfunction()

symflow_fuzz_target(safetensors LIBS nn)
symflow_fuzz_target(config LIBS flowmatch)
symflow_fuzz_target(rep_syntax LIBS equivariance)
symflow_fuzz_target(rep_json LIBS equivariance)
symflow_fuzz_target(dataset LIBS flowmatch symflow_dep::hdf5)  # the generator writes HDF5 itself
