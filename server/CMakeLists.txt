# engine: the adaptive mesh and its operators; depends on nothing of the project.
add_library(sculpt_engine STATIC
  engine/errors.cpp
  engine/mesh/adaptive_mesh.cpp
  engine/mesh/invariants.cpp
  engine/mesh/mesh_io.cpp
  engine/mesh/primitives.cpp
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
# and never links the engine). Draco is PRIVATE: no codec header includes it.
add_library(sculpt_codec STATIC
  codec/chunk_codec.cpp)
target_include_directories(sculpt_codec PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_codec PRIVATE draco::draco)

# replay: stroke files (proto3 JSON Lines) -> engine events, and the offline runner.
add_library(sculpt_replay STATIC
  replay/stroke_file.cpp
  replay/base_mesh.cpp
  replay/replay.cpp)
target_include_directories(sculpt_replay PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_replay PUBLIC sculpt_engine sculpt_proto)

# store: sessions, stroke log and snapshots in one SQLite database; bytes in, bytes out
# (no protobuf, no engine). Links SQLite publicly: the tests inspect the database file.
add_library(sculpt_store STATIC
  store/session_store.cpp)
target_include_directories(sculpt_store PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_store PUBLIC SQLite::SQLite3)

add_executable(sculpt-server main.cpp)
target_link_libraries(sculpt-server PRIVATE sculpt_replay)
