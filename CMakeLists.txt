cmake_minimum_required(VERSION 3.25)
project(sculpt VERSION 0.1 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(SCULPT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SCULPT_WERROR "Treat warnings as errors" OFF)
option(SCULPT_BUILD_TESTS "Build the tests" ON)
option(SCULPT_BUILD_BENCH "Build the benchmarks" ON)

add_compile_options(-Wall -Wextra -Wshadow)
if(SCULPT_WERROR)
  add_compile_options(-Werror)
endif()
if(SCULPT_SANITIZE)
  # note: assertions stay on in sanitizer builds (STYLE.md, errors layer 1)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined -UNDEBUG)
  add_link_options(-fsanitize=address,undefined)
  # note: GCC 12 reports -Wmaybe-uninitialized false positives inside OpenMesh's
  # PropertyT::push_back only when instrumenting; they are not ours to fix
  add_compile_options(-Wno-maybe-uninitialized)
endif()

find_package(OpenMesh REQUIRED)          # targets OpenMeshCore, OpenMeshTools (no namespace)
find_package(draco CONFIG REQUIRED)      # draco::draco (shared library, headers in /usr/include)
find_package(Protobuf REQUIRED)          # CMake's FindProtobuf: protobuf::libprotobuf, protobuf::protoc
find_package(gRPC CONFIG REQUIRED)       # gRPC::grpc++, gRPC::grpc_cpp_plugin
find_package(Threads REQUIRED)
find_package(SQLite3 REQUIRED)           # CMake's FindSQLite3: SQLite::SQLite3 (Debian libsqlite3-dev)
find_package(OpenSSL REQUIRED)           # OpenSSL::SSL, OpenSSL::Crypto (Debian libssl-dev): HTTPS/WSS, session keys
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)  # PkgConfig::LIBPQ (Debian libpq-dev 15): the PostgreSQL store

add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)

if(SCULPT_BUILD_TESTS)
  find_package(GTest CONFIG REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SCULPT_BUILD_BENCH)
  find_package(benchmark CONFIG REQUIRED)
  add_subdirectory(bench)
endif()
