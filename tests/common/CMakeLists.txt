# Tests of common/: atomic file writing, the portable random number generator, statistics.
symflow_test(common_atomic_file_test SOURCES atomic_file_test.cc LIBS common TIMEOUT 30)
symflow_test(common_rng_test SOURCES rng_test.cc LIBS common TIMEOUT 30)
symflow_test(common_fast_normal_test SOURCES fast_normal_test.cc LIBS common TIMEOUT 30)
symflow_test(common_stats_test SOURCES stats_test.cc LIBS common TIMEOUT 30)
