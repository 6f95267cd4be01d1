#pragma once
// Small hand-built meshes and file helpers shared by the engine tests.

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "engine/mesh/trimesh.h"

namespace sculpt::test {

// A mesh from index arrays: vertex i is points[i], face j is faces[j] (CCW). Asserts (via
// gtest) that OpenMesh accepted every face.
engine::TriMesh mesh_from_arrays(const std::vector<engine::Vec3>& points,
                                 const std::vector<std::array<int, 3>>& faces);

// Regular-ish tetrahedron, outward orientation: the smallest closed mesh (V=4 E=6 F=4).
engine::TriMesh make_tetrahedron();

// Two triangles sharing edge (0, 1), the second folded back almost onto the first: their
// unit normals have dot about -0.99.
engine::TriMesh make_folded_pair();

// A fresh path in the system temp directory, unique per process and call, ending in
// `extension` (".obj"); the file is not created.
std::string unique_temp_path(std::string_view stem, std::string_view extension);

// Writes `bytes` to `path` (binary), replacing it; fails the test on error.
void write_file(const std::string& path, std::string_view bytes);

// The whole file at `path`, or empty.
std::string read_file(const std::string& path);

// Removes a file when the scope ends.
class TempFile {
 public:
  TempFile(std::string_view stem, std::string_view extension)
      : path_(unique_temp_path(stem, extension)) {}
  ~TempFile();
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace sculpt::test
