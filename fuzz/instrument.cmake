# Included by the top-level CMakeLists.txt before any library when SYMFLOW_BUILD_FUZZ is on:
# every target of the build is compiled with libFuzzer's coverage instrumentation,
# AddressSanitizer and UndefinedBehaviorSanitizer (a sanitizer report aborts, so the fuzzer
# records it as a crash). The fuzz targets themselves add -fsanitize=fuzzer (fuzz/CMakeLists.txt).
# Leave SYMFLOW_SANITIZE empty in such a build: these flags already include ASan and UBSan.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "SYMFLOW_BUILD_FUZZ needs clang (libFuzzer): configure with "
                      "-DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang "
                      "(Debian packages clang, libfuzzer-14-dev, libclang-rt-14-dev)")
endif()
set(SYMFLOW_SANITIZE_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all
    -fno-omit-frame-pointer)
# -Wno-pass-failed: instrumented "omp simd" loops do not vectorise, which clang reports per loop.
add_compile_options(-fsanitize=fuzzer-no-link ${SYMFLOW_SANITIZE_FLAGS} -g -Wno-pass-failed)
add_link_options(${SYMFLOW_SANITIZE_FLAGS})
