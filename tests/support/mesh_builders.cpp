#include "support/mesh_builders.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace sculpt::test {

using engine::FaceHandle;
using engine::TriMesh;
using engine::Vec3;
using engine::VertexHandle;

TriMesh mesh_from_arrays(const std::vector<Vec3>& points,
                         const std::vector<std::array<int, 3>>& faces) {
  TriMesh mesh;
  for (const Vec3& p : points) mesh.add_vertex(p);
  for (const auto& f : faces) {
    const FaceHandle h = mesh.add_face(VertexHandle(f[0]), VertexHandle(f[1]), VertexHandle(f[2]));
    EXPECT_TRUE(h.is_valid()) << "face " << f[0] << " " << f[1] << " " << f[2];
  }
  return mesh;
}

TriMesh make_tetrahedron() {
  return mesh_from_arrays({Vec3(1, 1, 1), Vec3(1, -1, -1), Vec3(-1, 1, -1), Vec3(-1, -1, 1)},
                          {{0, 1, 2}, {0, 2, 3}, {0, 3, 1}, {1, 3, 2}});
}

TriMesh make_folded_pair() {
  return mesh_from_arrays({Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0.5f, 1, 0), Vec3(0.5f, 0.9f, 0.01f)},
                          {{0, 1, 2}, {1, 0, 3}});
}

std::string unique_temp_path(std::string_view stem, std::string_view extension) {
  static std::atomic<int> counter{0};
  std::ostringstream name;
  name << "sculpt_test_" << stem << "_" << ::getpid() << "_" << counter++ << extension;
  return (std::filesystem::temp_directory_path() / name.str()).string();
}

void write_file(const std::string& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << "cannot write " << path;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TempFile::~TempFile() {
  std::error_code ec;
  std::filesystem::remove(path_, ec);
}

}  // namespace sculpt::test
