#include "engine/mesh/mesh_io.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "engine/mesh/invariants.h"
#include "engine/mesh/primitives.h"
#include "support/mesh_builders.h"

namespace sculpt::engine {
namespace {

using test::TempFile;
using test::write_file;

// Face corner indices, each rotated to start at its smallest index (a writer may start a
// face at any corner).
std::vector<std::array<int, 3>> faces_of(const TriMesh& mesh) {
  std::vector<std::array<int, 3>> out;
  for (const auto f : mesh.faces()) {
    std::array<int, 3> t;
    int k = 0;
    for (const auto v : mesh.fv_range(f)) t[k++] = v.idx();
    std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
    out.push_back(t);
  }
  return out;
}

// `out` unchanged: same counts and bit-identical positions as `before`
void expect_same_mesh(const TriMesh& before, const TriMesh& out) {
  ASSERT_EQ(out.n_vertices(), before.n_vertices());
  ASSERT_EQ(out.n_faces(), before.n_faces());
  for (const auto v : before.vertices())
    EXPECT_EQ(std::memcmp(before.point(v).data(), out.point(v).data(), sizeof(Vec3)), 0);
  EXPECT_EQ(faces_of(before), faces_of(out));
}

Status read_text(const std::string& extension, const std::string& text, TriMesh& out,
                 const MeshLimits& limits = {}) {
  TempFile file("text", extension);
  write_file(file.path(), text);
  return read_mesh(file.path(), out, limits);
}

// --- round trips --------------------------------------------------------------------------

class RoundTrip : public ::testing::TestWithParam<const char*> {};

TEST_P(RoundTrip, PreservesCountsTopologyAndPositions) {
  const std::string ext = GetParam();
  const TriMesh shapes[] = {make_icosphere(3, 1.7f, Vec3(0.1f, -0.2f, 3.0f)),
                            make_torus(16, 8, 2.0f, 0.6f), make_plane(4, 3, 2.0f, 1.5f),
                            make_cube(0.3f)};
  for (const TriMesh& mesh : shapes) {
    TempFile file("roundtrip", ext);
    ASSERT_TRUE(write_mesh(file.path(), mesh)) << file.path();
    TriMesh back;
    const Status s = read_mesh(file.path(), back);
    ASSERT_TRUE(s) << s.message();
    ASSERT_EQ(back.n_vertices(), mesh.n_vertices());
    ASSERT_EQ(back.n_edges(), mesh.n_edges());
    ASSERT_EQ(back.n_faces(), mesh.n_faces());
    EXPECT_EQ(faces_of(back), faces_of(mesh));
    for (const auto v : mesh.vertices()) {
      const Vec3 a = mesh.point(v), b = back.point(v);
      for (int c = 0; c < 3; ++c) {
        if (ext == ".ply")
          EXPECT_EQ(std::memcmp(&a[c], &b[c], sizeof(float)), 0) << "binary PLY is exact";
        else
          EXPECT_FLOAT_EQ(a[c], b[c]);
      }
    }
    EXPECT_EQ(check_invariants(back).boundary_edges, check_invariants(mesh).boundary_edges);
  }
}

INSTANTIATE_TEST_SUITE_P(Formats, RoundTrip, ::testing::Values(".obj", ".ply", ".off"),
                         [](const auto& param_info) { return std::string(param_info.param + 1); });

TEST(MeshIo, TextFormatsRoundTripFloatsExactly) {
  // 9 significant digits are enough for every float: values that need all of them
  const TriMesh mesh = test::mesh_from_arrays(
      {Vec3(0.1f, 1.0f / 3.0f, 16777217.0f), Vec3(-1e-30f, 987654.321f, 1.17549435e-38f),
       Vec3(2.0f / 3.0f, -0.0f, 123456.789f)},
      {{0, 1, 2}});
  for (const char* ext : {".obj", ".off", ".ply"}) {
    TempFile file("exact", ext);
    ASSERT_TRUE(write_mesh(file.path(), mesh));
    TriMesh back;
    ASSERT_TRUE(read_mesh(file.path(), back)) << ext;
    for (const auto v : mesh.vertices())
      EXPECT_EQ(std::memcmp(mesh.point(v).data(), back.point(v).data(), sizeof(Vec3)), 0) << ext;
  }
}

TEST(MeshIo, PlyIsWrittenBinaryLittleEndian) {
  TempFile file("format", ".ply");
  ASSERT_TRUE(write_mesh(file.path(), make_cube()));
  EXPECT_NE(test::read_file(file.path()).find("format binary_little_endian 1.0"),
            std::string::npos);
}

TEST(MeshIo, ExtensionIsCaseInsensitive) {
  TempFile file("upper", ".OBJ");
  ASSERT_TRUE(write_mesh(file.path(), make_cube()));
  TriMesh back;
  ASSERT_TRUE(read_mesh(file.path(), back));
  EXPECT_EQ(back.n_faces(), 12u);
}

// --- what the readers accept --------------------------------------------------------------

TEST(MeshIo, ObjPolygonsReferencesAndCommentsAreRead) {
  // a cube of quads with v/vt/vn references, a negative (relative) index, CRLF line ends,
  // comments and statements the reader ignores
  const std::string obj =
      "# cube\r\nmtllib none.mtl\r\no cube\r\n"
      "v -1 -1 -1\r\nv 1 -1 -1\r\nv -1 1 -1\r\nv 1 1 -1\r\n"
      "v -1 -1 1\r\nv 1 -1 1\r\nv -1 1 1\r\nv 1 1 1 # top corner\r\n"
      "vt 0 0\r\nvn 0 0 1\r\ns off\r\nusemtl x\r\n"
      "f 1/1/1 5/1/1 7/1/1 3/1/1\r\nf 2//1 4//1 8//1 6//1\r\nf 1 2 6 5\r\n"
      "f 3 7 8 4\r\nf 1 3 4 2\r\nf 5 6 8 -2\r\n";
  TriMesh mesh;
  const Status s = read_text(".obj", obj, mesh);
  ASSERT_TRUE(s) << s.message();
  EXPECT_EQ(mesh.n_vertices(), 8u);
  EXPECT_EQ(mesh.n_faces(), 12u);
  InvariantOptions o;
  o.expect_closed = true;
  o.expected_euler = 2;
  EXPECT_TRUE(check_invariants(mesh, o).ok) << check_invariants(mesh, o).summary();
}

TEST(MeshIo, UnusedVerticesAreRemovedKeepingFileOrder) {
  const std::string obj = "v 9 9 9\nv 0 0 0\nv 7 7 7\nv 1 0 0\nv 0 1 0\nf 2 4 5\n";
  TriMesh mesh;
  ASSERT_TRUE(read_text(".obj", obj, mesh));
  ASSERT_EQ(mesh.n_vertices(), 3u);
  EXPECT_EQ(mesh.point(VertexHandle(0)), Vec3(0, 0, 0));
  EXPECT_EQ(mesh.point(VertexHandle(1)), Vec3(1, 0, 0));
  EXPECT_EQ(mesh.point(VertexHandle(2)), Vec3(0, 1, 0));
}

TEST(MeshIo, OffVariantsCommentsAndColoursAreRead) {
  const std::string off =
      "COFF\n# a tetrahedron with vertex and face colours\n4 4 6\n"
      "1 1 1 255 0 0 255\n1 -1 -1 0 255 0 255\n-1 1 -1 0 0 255 255\n-1 -1 1 9 9 9 255\n\n"
      "3 0 1 2 1 0 0\n3 0 2 3\n3 0 3 1\n3 1 3 2\n";
  TriMesh mesh;
  const Status s = read_text(".off", off, mesh);
  ASSERT_TRUE(s) << s.message();
  EXPECT_EQ(mesh.n_faces(), 4u);
  EXPECT_EQ(mesh.point(VertexHandle(3)), Vec3(-1, -1, 1));
}

// Binary PLY bytes of the tetrahedron, with double coordinates, normals, a colour per face
// and an extra element, so the reader must honour types, byte order and skip what it does
// not use.
std::string tetrahedron_ply(bool big_endian, bool nan_coordinate = false) {
  std::string out = std::string("ply\nformat ") +
                    (big_endian ? "binary_big_endian" : "binary_little_endian") +
                    " 1.0\ncomment test\nelement vertex 4\nproperty double x\n"
                    "property double y\nproperty double z\nproperty float nx\nproperty float ny\n"
                    "property float nz\nelement material 1\nproperty list uchar float rgb\n"
                    "element face 4\nproperty uchar flags\nproperty list uchar uint "
                    "vertex_indices\nproperty uchar red\nend_header\n";
  auto put = [&](auto value) {
    unsigned char bytes[sizeof(value)];
    std::memcpy(bytes, &value, sizeof(value));
    if (big_endian) std::reverse(bytes, bytes + sizeof(value));
    out.append(reinterpret_cast<const char*>(bytes), sizeof(value));
  };
  const double p[4][3] = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  for (int v = 0; v < 4; ++v) {
    for (int c = 0; c < 3; ++c)
      put(nan_coordinate && v == 2 && c == 1 ? std::numeric_limits<double>::quiet_NaN() : p[v][c]);
    for (int c = 0; c < 3; ++c) put(0.5f);
  }
  put(std::uint8_t{3});
  for (int c = 0; c < 3; ++c) put(1.0f);
  const std::uint32_t f[4][3] = {{0, 1, 2}, {0, 2, 3}, {0, 3, 1}, {1, 3, 2}};
  for (const auto& face : f) {
    put(std::uint8_t{7});
    put(std::uint8_t{3});
    for (const std::uint32_t i : face) put(i);
    put(std::uint8_t{200});
  }
  return out;
}

TEST(MeshIo, BinaryPlyOfEitherByteOrderIsRead) {
  for (const bool big_endian : {false, true}) {
    TriMesh mesh;
    const Status s = read_text(".ply", tetrahedron_ply(big_endian), mesh);
    ASSERT_TRUE(s) << s.message();
    ASSERT_EQ(mesh.n_vertices(), 4u);
    EXPECT_EQ(mesh.n_faces(), 4u);
    EXPECT_EQ(mesh.point(VertexHandle(1)), Vec3(1, -1, -1));
    EXPECT_TRUE(check_invariants(mesh).ok);
  }
}

TEST(MeshIo, AsciiPlyIsRead) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nproperty uchar red\nelement face 1\n"
      "property list uchar int vertex_index\nend_header\n"
      "0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n4 0 1 2 3\n";
  TriMesh mesh;
  const Status s = read_text(".ply", ply, mesh);
  ASSERT_TRUE(s) << s.message();
  EXPECT_EQ(mesh.n_faces(), 2u);  // the quad, fan-triangulated
  EXPECT_EQ(mesh.point(VertexHandle(2)), Vec3(1, 1, 0));
}

// --- errors ---------------------------------------------------------------------------------

TEST(MeshIo, MissingFileIsNotFound) {
  TriMesh mesh = make_cube();
  const std::string path = test::unique_temp_path("missing", ".obj");
  const Status s = read_mesh(path, mesh);
  EXPECT_EQ(s.code(), ErrorCode::kNotFound);
  EXPECT_NE(s.message().find("cannot open " + path), std::string::npos) << s.message();
  EXPECT_EQ(mesh.n_faces(), 12u);
}

TEST(MeshIo, DirectoryIsNotFound) {
  TriMesh mesh;
  EXPECT_EQ(read_mesh(std::filesystem::temp_directory_path().string(), mesh).code(),
            ErrorCode::kNotFound);
}

TEST(MeshIo, UnsupportedExtensionIsInvalid) {
  TriMesh mesh;
  const Status s = read_text(".stl", "solid x\nendsolid x\n", mesh);
  EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(s.message().find("unsupported"), std::string::npos) << s.message();
  EXPECT_EQ(write_mesh(test::unique_temp_path("out", ".stl"), make_cube()).code(),
            ErrorCode::kInvalidArgument);
}

struct BadFile {
  const char* name;
  const char* extension;
  std::string text;
  const char* message;  // a part of the expected message
};

class Rejected : public ::testing::TestWithParam<BadFile> {};

TEST_P(Rejected, WithInvalidArgumentAndOutUnchanged) {
  const BadFile& bad = GetParam();
  const TriMesh before = make_icosphere(1);
  TriMesh out = before;
  const Status s = read_text(bad.extension, bad.text, out);
  EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument) << s.message();
  EXPECT_NE(s.message().find(bad.message), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("sculpt_test_text"), std::string::npos) << "names the file";
  expect_same_mesh(before, out);
}

const std::string kPlyHead =
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";

INSTANTIATE_TEST_SUITE_P(
    BadFiles, Rejected,
    ::testing::Values(
        BadFile{"ObjNan", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 nan\nf 1 2 3\n", "non-finite"},
        BadFile{"ObjInf", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 -inf\nf 1 2 3\n", "non-finite"},
        BadFile{"ObjOverflow", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 1e39\nf 1 2 3\n", "malformed"},
        // finite coordinates whose extent is not (6e38 in float is infinite)
        BadFile{"ObjExtentOverflows", ".obj", "v -3e38 0 0\nv 3e38 0 0\nv 0 1 0\nf 1 2 3\n",
                "mesh extent 6e+38 along x"},
        BadFile{"ObjBeyondTheCoordinateLimit", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 2e9\nf 1 2 3\n",
                "along z"},
        // the second triangle's corners lie on one line: no normal, no incircle
        BadFile{"ObjZeroAreaFace", ".obj", "v 0 0 0\nv 2 0 0\nv 0 2 0\nv 1 0 0\nf 1 3 2\nf 1 2 4\n",
                "face 1 has zero area"},
        BadFile{"ObjCoincidentCorners", ".obj", "v 0 0 0\nv 1 0 0\nv 1 0 0\nf 1 2 3\n",
                "face 0 has zero area"},
        BadFile{"OffNan", ".off", "OFF\n3 1 0\n0 0 0\n1 0 0\nnan 1 0\n3 0 1 2\n", "non-finite"},
        BadFile{"PlyAsciiNan", ".ply", kPlyHead + "0 0 0\n1 0 0\n0 NaN 0\n3 0 1 2\n", "non-finite"},
        BadFile{"PlyBinaryNan", ".ply", tetrahedron_ply(false, true), "non-finite"},
        BadFile{"ObjNoFaces", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"},
        BadFile{"ObjTwoVertexFace", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "2 vertices"},
        BadFile{"ObjIndexOutOfRange", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
                "out of range"},
        BadFile{"ObjIndexZero", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "malformed vertex"},
        BadFile{"ObjRelativeBeforeStart", ".obj", "v 0 0 0\nv 1 0 0\nf 1 2 -3\n", "out of range"},
        BadFile{"ObjRepeatedVertex", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 2\n", "repeated"},
        BadFile{"ObjCutNumber", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 1.5e\nf 1 2 3\n", "malformed"},
        BadFile{"ObjCutVertexLine", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1\n", "fewer than 3"},
        // three faces on one edge: OpenMesh's add_face refuses the third
        BadFile{"ObjThreeFacesOnAnEdge", ".obj",
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n",
                "non-manifold"},
        // two faces running the same way along their shared edge
        BadFile{"ObjFlippedNeighbour", ".obj",
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 3 4\n", "non-manifold"},
        // two fans meeting at vertex 1: add_face accepts it, the invariant check does not
        BadFile{"ObjBowtie", ".obj",
                "v 0 0 0\nv 1 0 0\nv 1 1 0\nv -1 0 0\nv -1 -1 0\nf 1 2 3\nf 1 4 5\n",
                "non-manifold"},
        BadFile{"ObjBackToBackPair", ".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 3 2\n",
                "duplicate faces"},
        // the 7-byte file that sends OpenMesh 9's OFF reader into an endless loop
        BadFile{"OffHeaderOnly", ".off", "OFF\n42 ", "malformed"},
        BadFile{"OffNoCounts", ".off", "OFF\n", "truncated"},
        BadFile{"OffMissingFaces", ".off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
                "truncated: 1 of 2 faces"},
        BadFile{"OffShortFace", ".off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n",
                "fewer indices"},
        BadFile{"OffHugeFaceSize", ".off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4000000000 0 1 2\n",
                "4000000000 vertices"},
        BadFile{"OffTrailingData", ".off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n",
                "unexpected data"},
        BadFile{"OffBinary", ".off", "OFF BINARY\n", "binary OFF"},
        BadFile{"OffWrongMagic", ".off", "4OFF\n3 1 0\n", "unsupported OFF variant"},
        BadFile{"NotOff", ".off", "hello\n", "not an OFF file"},
        // a header that never ends: OpenMesh 9's PLY reader loops forever on it
        BadFile{"PlyNoEndHeader", ".ply", "ply\nformat ascii 1.0\nelement vertex 3\n",
                "end_header"},
        BadFile{"PlyNotPly", ".ply", "plyx\n", "not a PLY file"},
        BadFile{"PlyUnknownFormat", ".ply", "ply\nformat binary_middle_endian 1.0\nend_header\n",
                "unknown PLY format"},
        BadFile{"PlyNoFaceElement", ".ply",
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                "property float z\nend_header\n0 0 0\n",
                "no face element"},
        BadFile{"PlyFloatIndices", ".ply",
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nelement face 1\nproperty list uchar float vertex_indices\n"
                "end_header\n",
                "not integers"},
        BadFile{"PlyTruncatedData", ".ply", kPlyHead + "0 0 0\n1 0 0\n0 1 0\n3 0 1\n", "truncated"},
        BadFile{"PlyCountOverflowsType", ".ply", kPlyHead + "0 0 0\n1 0 0\n0 1 0\n300 0 1 2\n",
                "truncated"},
        BadFile{"PlyTrailingData", ".ply", kPlyHead + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n7\n",
                "unexpected data"},
        // a header promising far more than the bytes hold must not allocate for it
        BadFile{"PlyLyingCounts", ".ply",
                "ply\nformat binary_little_endian 1.0\nelement vertex 50000000\nproperty float x\n"
                "property float y\nproperty float z\nelement face 20000000\n"
                "property list uchar int vertex_indices\nend_header\n",
                "truncated"}),
    [](const auto& param_info) { return std::string(param_info.param.name); });

TEST(MeshIo, FaceLimitIsResourceExhausted) {
  TempFile file("limit", ".ply");
  ASSERT_TRUE(write_mesh(file.path(), make_icosphere(2)));  // 320 faces
  TriMesh out = make_cube();
  MeshLimits limits;
  limits.max_input_faces = 319;
  EXPECT_EQ(read_mesh(file.path(), out, limits).code(), ErrorCode::kResourceExhausted);
  limits.max_input_faces = 320;
  EXPECT_TRUE(read_mesh(file.path(), out, limits));
  EXPECT_EQ(out.n_faces(), 320u);

  // polygons count after triangulation; the limit is checked while reading
  TriMesh obj = make_cube();
  limits.max_input_faces = 1;
  EXPECT_EQ(
      read_text(".obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n", obj, limits).code(),
      ErrorCode::kResourceExhausted);
  EXPECT_EQ(obj.n_faces(), 12u);
}

TEST(MeshIo, DeclaredCountsBeyondTheLimitAreRejectedUpFront) {
  TriMesh out;
  const Status ply = read_text(".ply",
                               "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                               "property float y\nproperty float z\nelement face 4000000000\n"
                               "property list uchar int vertex_indices\nend_header\n",
                               out);
  EXPECT_EQ(ply.code(), ErrorCode::kResourceExhausted) << ply.message();
  const Status off = read_text(".off", "OFF\n99999999999 1 0\n", out);
  EXPECT_EQ(off.code(), ErrorCode::kResourceExhausted) << off.message();
}

TEST(MeshIo, FileSizeLimit) {
  TempFile file("size", ".obj");
  ASSERT_TRUE(write_mesh(file.path(), make_cube()));
  MeshLimits limits;
  limits.max_file_bytes = 16;
  TriMesh out;
  EXPECT_EQ(read_mesh(file.path(), out, limits).code(), ErrorCode::kResourceExhausted);
}

// Every prefix of a valid file that cuts before its last line is truncated and must be
// rejected cleanly; for binary PLY every strict prefix. OBJ has no header, so a prefix cut
// at a line end can be a valid smaller mesh: it may succeed, but never crash, and on
// failure `out` stays unchanged. Run under the sanitizers.
class Truncated : public ::testing::TestWithParam<const char*> {};

TEST_P(Truncated, EveryPrefixFailsCleanly) {
  const std::string ext = GetParam();
  const bool binary_ply = ext == ".ply";
  TempFile full("full", ext == ".ascii.ply" ? ".ply" : ext);
  std::string bytes;
  if (ext == ".ascii.ply") {
    bytes =
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        "property float z\nelement face 4\nproperty list uchar int vertex_indices\n"
        "end_header\n1 1 1\n1 -1 -1\n-1 1 -1\n-1 -1 1\n3 0 1 2\n3 0 2 3\n3 0 3 1\n3 1 3 2\n";
  } else {
    ASSERT_TRUE(write_mesh(full.path(), make_icosphere(0)));
    bytes = test::read_file(full.path());
  }
  const std::size_t last_line = bytes.rfind('\n', bytes.size() - 2) + 1;
  const std::size_t must_fail_below = binary_ply ? bytes.size() : last_line;
  const TriMesh before = make_cube();
  TempFile cut("cut", ext == ".ascii.ply" ? ".ply" : ext);
  for (std::size_t len = 0; len < bytes.size(); ++len) {
    SCOPED_TRACE("prefix of " + std::to_string(len) + " of " + std::to_string(bytes.size()) +
                 " bytes");
    write_file(cut.path(), std::string_view(bytes).substr(0, len));
    TriMesh out = before;
    const Status s = read_mesh(cut.path(), out);
    if (s) {
      EXPECT_TRUE(ext == ".obj" || len >= must_fail_below) << "accepted a truncated file";
      EXPECT_TRUE(check_invariants(out).ok);
    } else {
      EXPECT_EQ(s.code(), ErrorCode::kInvalidArgument) << s.message();
      expect_same_mesh(before, out);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Formats, Truncated,
                         ::testing::Values(".obj", ".ply", ".ascii.ply", ".off"),
                         [](const auto& param_info) {
                           std::string n = param_info.param + 1;
                           std::replace(n.begin(), n.end(), '.', '_');
                           return n;
                         });

TEST(MeshIo, RandomByteCorruptionNeverCrashes) {
  // seeded: the seed and iteration are printed on failure
  const unsigned seed = 20240611;
  std::mt19937 rng(seed);
  const char* exts[] = {".obj", ".ply", ".off"};
  for (const char* ext : exts) {
    TempFile full("fuzz_src", ext);
    ASSERT_TRUE(write_mesh(full.path(), make_icosphere(1)));
    const std::string bytes = test::read_file(full.path());
    TempFile cut("fuzz", ext);
    for (int iter = 0; iter < 200; ++iter) {
      SCOPED_TRACE(std::string(ext) + " seed " + std::to_string(seed) + " iteration " +
                   std::to_string(iter));
      std::string mutated = bytes;
      const int n_flips = 1 + static_cast<int>(rng() % 4);
      for (int k = 0; k < n_flips; ++k) {
        // bias towards the header, where the counts live
        const std::size_t at = (rng() % 2 ? rng() % std::min<std::size_t>(200, mutated.size())
                                          : rng() % mutated.size());
        mutated[at] = static_cast<char>(rng() % 256);
      }
      write_file(cut.path(), mutated);
      TriMesh out = make_cube();
      const Status s = read_mesh(cut.path(), out);
      if (s) {
        const InvariantReport r = check_invariants(out);
        EXPECT_EQ(r.non_manifold_vertices + r.non_manifold_edges + r.broken_links, 0u)
            << r.summary();
      } else {
        EXPECT_NE(s.code(), ErrorCode::kOk);
        EXPECT_EQ(out.n_faces(), 12u);
      }
    }
  }
}

// --- writing --------------------------------------------------------------------------------

TEST(MeshIo, WriteIntoMissingDirectoryIsNotFound) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "sculpt_no_such_dir_4242" / "x.obj").string();
  const Status s = write_mesh(path, make_cube());
  EXPECT_EQ(s.code(), ErrorCode::kNotFound);
  EXPECT_NE(s.message().find("cannot open"), std::string::npos) << s.message();
}

TEST(MeshIo, WritingAMeshWithDeletedElementsIsRefused) {
  TriMesh mesh = make_icosphere(1);
  mesh.delete_face(FaceHandle(0), false);
  TempFile file("deleted", ".obj");
  EXPECT_EQ(write_mesh(file.path(), mesh).code(), ErrorCode::kFailedPrecondition);
  EXPECT_FALSE(std::filesystem::exists(file.path()));
  mesh.garbage_collection();
  EXPECT_TRUE(write_mesh(file.path(), mesh));
  TriMesh back;
  ASSERT_TRUE(read_mesh(file.path(), back));
  EXPECT_EQ(back.n_faces(), 79u);
}

TEST(MeshIo, WritingIsDeterministic) {
  for (const char* ext : {".obj", ".ply", ".off"}) {
    TempFile a("det_a", ext), b("det_b", ext);
    ASSERT_TRUE(write_mesh(a.path(), make_torus(8, 5, 1.0f, 0.25f)));
    ASSERT_TRUE(write_mesh(b.path(), make_torus(8, 5, 1.0f, 0.25f)));
    EXPECT_EQ(test::read_file(a.path()), test::read_file(b.path())) << ext;
  }
}

}  // namespace
}  // namespace sculpt::engine
