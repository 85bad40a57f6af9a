# ${name}: the generated C of a ctr_casadi ${model} model (${n_tubes} tubes), exported by
# ctr_casadi.codegen.export. Builds the STATIC library ${name} (${name}.c; include this folder,
# link it: target_link_libraries(your_target PRIVATE ${name})) and the example executable.
#   cmake -S . -B build -DCMAKE_BUILD_TYPE=Release && cmake --build build && ./build/example
cmake_minimum_required(VERSION 3.16)
project(${name} LANGUAGES C)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type (Release: -O3 -DNDEBUG with GCC and Clang)" FORCE)
endif()
option(${NAME}_BUILD_EXAMPLE "Build the example executable" ON)

add_library(${name} STATIC ${name}.c)
target_include_directories(${name} PUBLIC $${CMAKE_CURRENT_SOURCE_DIR})
set_target_properties(${name} PROPERTIES C_STANDARD 99 POSITION_INDEPENDENT_CODE ON)
if(UNIX)
  target_link_libraries(${name} PUBLIC m)
endif()

if(${NAME}_BUILD_EXAMPLE)
  add_executable(example example.c)
  set_target_properties(example PROPERTIES C_STANDARD 99)
  target_link_libraries(example PRIVATE ${name})
endif()
