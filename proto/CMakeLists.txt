# Generated protobuf + gRPC code for proto/sculpt/v1/sculpt.proto, in one target.
set(GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${GEN}/sculpt/v1)
set(PROTO ${CMAKE_CURRENT_SOURCE_DIR}/sculpt/v1/sculpt.proto)
add_custom_command(
  OUTPUT ${GEN}/sculpt/v1/sculpt.pb.cc ${GEN}/sculpt/v1/sculpt.pb.h
         ${GEN}/sculpt/v1/sculpt.grpc.pb.cc ${GEN}/sculpt/v1/sculpt.grpc.pb.h
  COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
          --cpp_out=${GEN} --grpc_out=${GEN}
          --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
          ${PROTO}
  DEPENDS ${PROTO} protobuf::protoc gRPC::grpc_cpp_plugin
  COMMENT "protoc sculpt/v1/sculpt.proto")
add_library(sculpt_proto STATIC ${GEN}/sculpt/v1/sculpt.pb.cc ${GEN}/sculpt/v1/sculpt.grpc.pb.cc)
target_include_directories(sculpt_proto SYSTEM PUBLIC ${GEN})
target_link_libraries(sculpt_proto PUBLIC gRPC::grpc++ protobuf::libprotobuf)
target_compile_options(sculpt_proto PRIVATE -w)
