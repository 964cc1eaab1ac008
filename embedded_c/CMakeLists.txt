# rajs policy library, board self-test and bench. See embedded_c/README.md.
cmake_minimum_required(VERSION 3.16)
project(rajs_policy C)

set(RAJS_GENERATED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/generated" CACHE PATH "directory written by rajs-export c")
set(RAJS_PREFIX "rajs_policy" CACHE STRING "--prefix given to rajs-export")
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(RAJS_WARNINGS -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Werror)

# The policy: dependency-free, no libm, safe to build -ffreestanding.
add_library(rajs_policy STATIC "${RAJS_GENERATED_DIR}/${RAJS_PREFIX}.c")
target_include_directories(rajs_policy PUBLIC "${RAJS_GENERATED_DIR}")
# -ffp-contract=off: clang's -ffp-contract=fast (e.g. from a toolchain file's CMAKE_C_FLAGS) would override
# the source's pragmas undetectably; a later -ffp-contract on the command line wins, so it comes last.
target_compile_options(rajs_policy PRIVATE ${RAJS_WARNINGS} -ffreestanding -fstack-usage -ffp-contract=off)

# Self-test: every exported test vector must reproduce the golden bits and return code.
add_executable(rajs_selftest selftest.c)
target_compile_definitions(rajs_selftest PRIVATE RAJS_PREFIX_H="${RAJS_PREFIX}.h" RAJS_TESTVEC_H="${RAJS_PREFIX}_testvec.h")
target_compile_options(rajs_selftest PRIVATE ${RAJS_WARNINGS})
target_link_libraries(rajs_selftest PRIVATE rajs_policy)

# Bench: latency of rajs_policy_forward on the board (under qemu the number is meaningless).
add_executable(rajs_bench bench.c)
target_compile_options(rajs_bench PRIVATE ${RAJS_WARNINGS})
target_compile_definitions(rajs_bench PRIVATE _POSIX_C_SOURCE=199309L)
target_link_libraries(rajs_bench PRIVATE rajs_policy)

enable_testing()
add_test(NAME selftest COMMAND rajs_selftest)
add_test(NAME bench_smoke COMMAND rajs_bench 10)
