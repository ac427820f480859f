# Small utilities below every other library (symflow_library() links it into each of them).
symflow_library(common SOURCES atomic_file.cc)
