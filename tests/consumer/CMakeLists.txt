# A project of a symflow user, built out of tree against an installed symflow (.ci/run):
#   cmake -S tests/consumer -B <dir> -DCMAKE_PREFIX_PATH=<prefix> && cmake --build <dir>
# It declares C++ only, as a user's project may: the installed package must not need C.
cmake_minimum_required(VERSION 3.25)
project(consumer LANGUAGES CXX)

find_package(symflow 0.1 REQUIRED)

add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE symflow::flowmatch)
