# A C++17 host built against an installed igloo (ffi/install.sh), never the build tree:
#
#   ffi/install.sh --prefix "$HOME/.local"
#   cmake -S examples/cpp_host -B build/cpp_host -DCMAKE_PREFIX_PATH="$HOME/.local"
#   cmake --build build/cpp_host && build/cpp_host/igloo_cpp_host
#
# -DIGLOO_HOST_STATIC=ON links libigloo.a (igloo::igloo_static) instead of libigloo.so.
cmake_minimum_required(VERSION 3.16)
project(igloo_cpp_host LANGUAGES CXX)

option(IGLOO_HOST_STATIC "Link libigloo.a instead of libigloo.so" OFF)

find_package(igloo REQUIRED)
message(STATUS "igloo ${igloo_VERSION} from ${igloo_DIR}")

add_executable(igloo_cpp_host ao.cpp)
target_compile_features(igloo_cpp_host PRIVATE cxx_std_17)
set_target_properties(igloo_cpp_host PROPERTIES CXX_EXTENSIONS OFF)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(igloo_cpp_host PRIVATE -Wall -Wextra -Werror -pedantic)
endif()
if(IGLOO_HOST_STATIC)
  target_link_libraries(igloo_cpp_host PRIVATE igloo::igloo_static)
else()
  target_link_libraries(igloo_cpp_host PRIVATE igloo::igloo)
endif()
