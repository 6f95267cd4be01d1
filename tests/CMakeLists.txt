include(GoogleTest)

file(GLOB_RECURSE UNIT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*_test.cpp)
file(GLOB SUPPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cpp)
add_executable(sculpt_unit_tests ${UNIT_TEST_SOURCES} ${SUPPORT_SOURCES})
target_include_directories(sculpt_unit_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_unit_tests PRIVATE sculpt_replay sculpt_adapter sculpt_wire sculpt_codec GTest::gtest_main GTest::gmock)
target_link_libraries(sculpt_unit_tests PRIVATE sculpt_store sculpt_session sculpt_net sculpt_client)
target_compile_definitions(sculpt_unit_tests PRIVATE
  SCULPT_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
# note: the PostgreSQL tests share one server per process (support/postgres_fixture.h):
# one ctest entry runs them all, not one process (and one initdb) per test
gtest_discover_tests(sculpt_unit_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "-*Postgres*"
                     PROPERTIES TIMEOUT 600)
add_test(NAME unit.postgres_store COMMAND sculpt_unit_tests --gtest_filter=*Postgres*)
set_tests_properties(unit.postgres_store PROPERTIES TIMEOUT 600)

# The offline runner as a user runs it: real process, real files.
add_test(NAME cli.replay_standard
  COMMAND ${CMAKE_COMMAND} -DSERVER=$<TARGET_FILE:sculpt-server>
          -DDATA=${CMAKE_CURRENT_SOURCE_DIR}/data -DOUT=${CMAKE_CURRENT_BINARY_DIR}/cli
          -P ${CMAKE_CURRENT_SOURCE_DIR}/integration/replay_cli.cmake)
set_tests_properties(cli.replay_standard PROPERTIES TIMEOUT 300)

# The example stroke files replay cleanly; undo + redo restores the mesh bit-identically.
add_test(NAME cli.replay_examples
  COMMAND ${CMAKE_COMMAND} -DSERVER=$<TARGET_FILE:sculpt-server>
          -DDATA=${CMAKE_CURRENT_SOURCE_DIR}/data -DOUT=${CMAKE_CURRENT_BINARY_DIR}/cli-examples
          -DMODE=examples
          -P ${CMAKE_CURRENT_SOURCE_DIR}/integration/replay_cli.cmake)
set_tests_properties(cli.replay_examples PROPERTIES TIMEOUT 300)

# Across processes: the real sculpt-server binary on loopback ports, driven through the
# C++ gRPC stubs and the client library.
file(GLOB INTEGRATION_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/integration/*.cpp)
if(INTEGRATION_TEST_SOURCES)
  # support/postgres_fixture: the PostgreSQL server of the tests that need one (libpq)
  add_executable(sculpt_integration_tests ${INTEGRATION_TEST_SOURCES}
                 ${CMAKE_CURRENT_SOURCE_DIR}/support/postgres_fixture.cpp)
  target_include_directories(sculpt_integration_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(sculpt_integration_tests PRIVATE sculpt_client sculpt_replay GTest::gtest_main
                        PkgConfig::LIBPQ)
  # tls_test.cpp speaks HTTPS and WSS with OpenSSL directly
  target_link_libraries(sculpt_integration_tests PRIVATE OpenSSL::SSL OpenSSL::Crypto)
  target_compile_definitions(sculpt_integration_tests PRIVATE
    SCULPT_SERVER_BINARY="$<TARGET_FILE:sculpt-server>"
    SCULPT_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
    SCULPT_HAPROXY_CONFIG="${CMAKE_SOURCE_DIR}/docker/haproxy.cfg")
  add_dependencies(sculpt_integration_tests sculpt-server)
  gtest_discover_tests(sculpt_integration_tests TEST_PREFIX "integration." DISCOVERY_TIMEOUT 60
                       TEST_FILTER "-HostileBudget.Flood*:LoadOverload.*" PROPERTIES TIMEOUT 300)
  # note: the flood measures latency on a 2-core machine, and the overload run (LoadOverload)
  # takes both cores: each alone, not beside another test
  gtest_discover_tests(sculpt_integration_tests TEST_PREFIX "integration." DISCOVERY_TIMEOUT 60
                       TEST_FILTER "HostileBudget.Flood*:LoadOverload.*" PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)
endif()

# The browser client end to end: the real server, the built page (web/dist) and Debian's
# chromium driven by playwright-core (docs/web.md). Exits 77 (skipped) when chromium or the
# page is missing, unless SCULPT_E2E_REQUIRED=1 (scripts/test.sh sets it).
find_program(SCULPT_NODE node)
if(SCULPT_NODE)
  add_test(NAME e2e.browser
    COMMAND ${SCULPT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/browser_test.mjs
            --server $<TARGET_FILE:sculpt-server> --web-dir ${PROJECT_SOURCE_DIR}/web/dist)
  set_tests_properties(e2e.browser PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
  # the same page over https and wss (a self-signed certificate the test makes)
  add_test(NAME e2e.browser_tls
    COMMAND ${SCULPT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/browser_test.mjs
            --server $<TARGET_FILE:sculpt-server> --web-dir ${PROJECT_SOURCE_DIR}/web/dist --tls)
  set_tests_properties(e2e.browser_tls PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
  # files in and out of the page: downloads opened by three.js's readers, uploads (docs/web.md)
  add_test(NAME e2e.files
    COMMAND ${SCULPT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/files_test.mjs
            --server $<TARGET_FILE:sculpt-server> --web-dir ${PROJECT_SOURCE_DIR}/web/dist)
  set_tests_properties(e2e.files PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
  # two people (their list, rename, cursors) and the brush keys; a stalled, restarted or
  # refusing server in words (SIGSTOP); a phone's touch (docs/web.md)
  foreach(topic page words touch)
    add_test(NAME e2e.${topic}
      COMMAND ${SCULPT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/${topic}_test.mjs
              --server $<TARGET_FILE:sculpt-server> --web-dir ${PROJECT_SOURCE_DIR}/web/dist)
    set_tests_properties(e2e.${topic} PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
  endforeach()
endif()
# note: these two measure the page, not the server: the sanitizer build (e2e.browser still
# runs there) would only make them slower
if(SCULPT_NODE AND NOT SCULPT_SANITIZE)
  # local prediction of dabs behind a proxy that delays 100 ms each way (tests/e2e/predict_test.mjs)
  add_test(NAME e2e.predict
    COMMAND ${SCULPT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/predict_test.mjs
            --server $<TARGET_FILE:sculpt-server> --web-dir ${PROJECT_SOURCE_DIR}/web/dist)
  set_tests_properties(e2e.predict PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
  # 327,680- and 1,310,720-face sessions in the page: load time, draw calls, JavaScript per frame
  add_test(NAME e2e.dense
    COMMAND ${SCULPT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/dense_test.mjs
            --server $<TARGET_FILE:sculpt-server> --web-dir ${PROJECT_SOURCE_DIR}/web/dist)
  set_tests_properties(e2e.dense PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
  # undo per participant with two pages: one's Ctrl+Z leaves the other's stroke, a refusal
  # names who changed the region
  add_test(NAME e2e.undo
    COMMAND ${SCULPT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/undo_test.mjs
            --server $<TARGET_FILE:sculpt-server> --web-dir ${PROJECT_SOURCE_DIR}/web/dist)
  set_tests_properties(e2e.undo PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
endif()
