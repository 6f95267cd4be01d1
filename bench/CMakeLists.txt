add_executable(sculpt_bench engine_bench.cpp)
target_link_libraries(sculpt_bench PRIVATE sculpt_adapter benchmark::benchmark)
target_compile_definitions(sculpt_bench PRIVATE
  SCULPT_TEST_DATA_DIR="${CMAKE_SOURCE_DIR}/tests/data")

add_executable(sculpt_codec_bench codec_bench.cpp)
target_link_libraries(sculpt_codec_bench PRIVATE sculpt_codec benchmark::benchmark)  # own BENCHMARK_MAIN

add_executable(sculpt_delta_bench delta_bench.cpp)
target_link_libraries(sculpt_delta_bench PRIVATE sculpt_engine sculpt_codec benchmark::benchmark)

# The dab cost model's calibration and error (docs/benchmarks.md, "Dab cost model").
add_executable(sculpt_dab_cost_bench dab_cost_bench.cpp)
target_link_libraries(sculpt_dab_cost_bench PRIVATE sculpt_session)
target_compile_definitions(sculpt_dab_cost_bench PRIVATE
  SCULPT_TEST_DATA_DIR="${CMAKE_SOURCE_DIR}/tests/data")
