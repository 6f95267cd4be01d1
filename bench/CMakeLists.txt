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

# SqliteStore against PostgresStore: append latency and events/s (docs/cluster.md, "Store");
# PostgreSQL is a server of its own (tests/support/postgres_fixture).
add_executable(sculpt_store_bench store_bench.cpp ${CMAKE_SOURCE_DIR}/tests/support/postgres_fixture.cpp)
target_include_directories(sculpt_store_bench PRIVATE ${CMAKE_SOURCE_DIR}/tests)
target_link_libraries(sculpt_store_bench PRIVATE sculpt_store benchmark::benchmark)  # own main
