# client: the C++ client library (replica of a session's mesh, gRPC streams); reuses the
# codec's decoder and never links the engine.
file(GLOB CLIENT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cpp)
add_library(sculpt_client STATIC ${CLIENT_SOURCES})
target_include_directories(sculpt_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_client PUBLIC sculpt_proto sculpt_codec Threads::Threads)

# sculpt-client: the command-line client (create, list, info, export, replay, watch).
file(GLOB CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
if(CLI_SOURCES)
  add_executable(sculpt-client ${CLI_SOURCES})
  target_link_libraries(sculpt-client PRIVATE sculpt_client sculpt_wire)  # wire: stroke and token files
endif()

# sculpt-load: the stroke-stream load generator.
file(GLOB LOAD_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/load/*.cpp)
if(LOAD_SOURCES)
  add_executable(sculpt-load ${LOAD_SOURCES})
  target_link_libraries(sculpt-load PRIVATE sculpt_client sculpt_wire)  # wire: the token file
endif()
