# client: the C++ client library (mirror of a session's mesh, gRPC streams); reuses the
# codec's decoder and never links the engine.
file(GLOB CLIENT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cpp)
add_library(sculpt_client STATIC ${CLIENT_SOURCES})
target_include_directories(sculpt_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(sculpt_client PUBLIC sculpt_proto sculpt_codec Threads::Threads)
