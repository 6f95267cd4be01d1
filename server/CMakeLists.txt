# engine: the adaptive mesh and its operators; depends on nothing of the project.
add_library(sculpt_engine STATIC
  engine/brush.cpp
  engine/errors.cpp
  engine/mesh/adaptive_mesh.cpp
  engine/mesh/invariants.cpp
  engine/mesh/mesh_io.cpp
  engine/mesh/mesh_bytes.cpp
  engine/mesh/io/mesh_sink.cpp
  engine/mesh/io/obj.cpp
  engine/mesh/io/off.cpp
  engine/mesh/io/ply.cpp
  engine/mesh/io/support.cpp
  engine/mesh/primitives.cpp
  engine/mesh/surface_quality.cpp
  engine/spatial/chunk_index.cpp
  engine/ops/domain.cpp
  engine/ops/sculpt.cpp
  engine/ops/subdivide.cpp
  engine/ops/decimate.cpp
  engine/ops/flip.cpp
  engine/ops/relax.cpp
  engine/pipeline.cpp
  engine/history.cpp
  engine/sculptor.cpp)
target_include_directories(sculpt_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_engine PUBLIC OpenMeshCore)
target_compile_definitions(sculpt_engine PUBLIC _USE_MATH_DEFINES)

# codec: dirty chunks <-> Draco bytes; depends on Draco only (the client reuses the decoder
# and never links the engine). Draco is PRIVATE: only the internal codec/draco_support.h
# includes it, and no public codec header includes that.
add_library(sculpt_codec STATIC
  codec/chunk_codec.cpp
  codec/draco_support.cpp
  codec/glb.cpp
  codec/mesh_codec.cpp)
target_include_directories(sculpt_codec PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_codec PRIVATE draco::draco)

# wire: the formats the server and its clients share: the stroke file (JSON Lines of
# sculpt.v1.StrokeEvent, its one parser and writer) and the operator token's file; protobuf
# only, so the client CLI reads stroke files with it and no engine.
add_library(sculpt_wire STATIC
  wire/stroke_file.cpp
  wire/token_file.cpp)
target_include_directories(sculpt_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_wire PUBLIC sculpt_proto)

# adapter: wire -> engine (stroke events, base mesh specs); the live session and the
# offline runner both convert here. adapter -> engine, wire.
add_library(sculpt_adapter STATIC
  adapter/authored_history.cpp
  adapter/events.cpp
  adapter/base_mesh.cpp)
target_include_directories(sculpt_adapter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_adapter PUBLIC sculpt_engine sculpt_wire sculpt_proto)

# replay: the offline runners (sculpt-server replay: a stroke file, or a stored session's
# log); replay -> adapter, store.
add_library(sculpt_replay STATIC
  replay/draw_profile.cpp
  replay/log_replay.cpp
  replay/replay.cpp)
target_include_directories(sculpt_replay PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_replay PUBLIC sculpt_adapter sculpt_store)

# store: sessions, stroke log and snapshots behind one interface (session_store.h), bytes
# in, bytes out (no protobuf, no engine); SQLite (sqlite_store.h, the embedded default) and
# PostgreSQL (postgres_store.h, for many replicas) implement it. Links SQLite and libpq
# publicly: the tests inspect the database file and set up PostgreSQL databases.
add_library(sculpt_store STATIC
  store/session_store.cpp
  store/sqlite_store.cpp
  store/postgres_store.cpp)
target_include_directories(sculpt_store PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_store PUBLIC SQLite::SQLite3 PkgConfig::LIBPQ Threads::Threads)


# telemetry: structured log lines and Prometheus metrics; used by session and net.
file(GLOB TELEMETRY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/telemetry/*.cpp)
add_library(sculpt_telemetry STATIC ${TELEMETRY_SOURCES})
target_include_directories(sculpt_telemetry PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_telemetry PUBLIC Threads::Threads)

# session: the live sessions (one strand each on a thread pool), their subscribers and
# persistence; net -> session -> adapter (-> engine), codec, store. Not the runner.
# OpenSSL's libcrypto makes and hashes the session keys (session/keys.h).
file(GLOB SESSION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/session/*.cpp)
add_library(sculpt_session STATIC ${SESSION_SOURCES})
target_include_directories(sculpt_session PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_session PUBLIC sculpt_adapter sculpt_codec sculpt_store sculpt_telemetry)
target_link_libraries(sculpt_session PRIVATE OpenSSL::Crypto)

# net: the gRPC service and the HTTP endpoint (metrics) over the sessions.
file(GLOB NET_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/net/*.cpp)
add_library(sculpt_net STATIC ${NET_SOURCES})
target_include_directories(sculpt_net PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_net PUBLIC sculpt_session sculpt_telemetry)
# TLS on both ports: gRPC brings its own; Beast runs over the system OpenSSL (libssl-dev)
target_link_libraries(sculpt_net PRIVATE OpenSSL::SSL OpenSSL::Crypto)

add_executable(sculpt-server main.cpp)
target_link_libraries(sculpt-server PRIVATE sculpt_replay sculpt_net)
# note: tcmalloc, because a flush allocates and frees many short-lived buffers (Draco's
# tables, chunk geometry, messages) on several threads, and glibc's malloc spent ~5% of the
# server's CPU on them under load (docs/load.md, 2026-12-17). Sanitizer builds keep ASan's
# allocator.
if(NOT SCULPT_SANITIZE)
  find_library(TCMALLOC_MINIMAL NAMES tcmalloc_minimal REQUIRED)  # Debian libgoogle-perftools-dev
  target_link_libraries(sculpt-server PRIVATE ${TCMALLOC_MINIMAL})
endif()
