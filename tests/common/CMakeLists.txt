# Tests of common/: atomic file writing.
symflow_test(common_atomic_file_test SOURCES atomic_file_test.cc LIBS common TIMEOUT 30)
