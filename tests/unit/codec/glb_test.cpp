// The .glb writer: the container as the glTF 2.0 spec lays it out (magic, lengths, 4-byte
// aligned chunks), accessors that count the mesh's vertices and triangles, positions and
// indices copied bit for bit, unit normals; bad input refused with the output untouched.

#include "codec/glb.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace sculpt::codec {
namespace {

std::uint32_t u32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  std::memcpy(&v, b.data() + at, 4);
  return v;
}

// a tetrahedron: the smallest closed mesh, every vertex shared by three triangles
const std::vector<float> kTetra = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
const std::vector<std::uint32_t> kTetraFaces = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};

TEST(Glb, ContainerAndBuffersFollowTheSpec) {
  std::string out, error;
  ASSERT_TRUE(encode_glb(kTetra, kTetraFaces, "my \"tetra\"", out, &error)) << error;
  ASSERT_GE(out.size(), 28u);
  EXPECT_EQ(out.substr(0, 4), "glTF");
  EXPECT_EQ(u32(out, 4), 2u);
  EXPECT_EQ(u32(out, 8), out.size()) << "header length is the file's";
  const std::uint32_t json_len = u32(out, 12);
  EXPECT_EQ(json_len % 4, 0u);
  EXPECT_EQ(out.substr(16, 4), "JSON");
  const std::string json = out.substr(20, json_len);
  const std::size_t bin = 20 + json_len;
  const std::uint32_t bin_len = u32(out, bin);
  EXPECT_EQ(out.substr(bin + 4, 4), std::string("BIN\0", 4));
  EXPECT_EQ(bin + 8 + bin_len, out.size());
  EXPECT_EQ(bin_len, 2 * kTetra.size() * 4 + kTetraFaces.size() * 4);

  EXPECT_NE(json.find("\"count\":4,\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[1,1,1]"),
            std::string::npos)
      << json;
  EXPECT_NE(json.find("\"count\":12,\"type\":\"SCALAR\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"name\":\"my \\\"tetra\\\"\""), std::string::npos) << "name escaped";

  // positions, then normals, then indices, as given
  const char* data = out.data() + bin + 8;
  EXPECT_EQ(std::memcmp(data, kTetra.data(), kTetra.size() * 4), 0);
  EXPECT_EQ(std::memcmp(data + 2 * kTetra.size() * 4, kTetraFaces.data(), kTetraFaces.size() * 4),
            0);
  std::vector<float> normals(kTetra.size());
  std::memcpy(normals.data(), data + kTetra.size() * 4, normals.size() * 4);
  for (std::size_t i = 0; i < normals.size(); i += 3) {
    const float len = std::sqrt(normals[i] * normals[i] + normals[i + 1] * normals[i + 1] +
                                normals[i + 2] * normals[i + 2]);
    EXPECT_NEAR(len, 1.0f, 1e-6f) << "vertex " << i / 3;
  }
  // the origin's three faces point to -x, -y, -z: its normal points away from the solid
  EXPECT_LT(normals[0] + normals[1] + normals[2], 0.0f);
  // vertex (1,1,1)-side faces: vertex 3 = (0,0,1) has a positive z normal
  EXPECT_GT(normals[11], 0.0f);
}

TEST(Glb, RefusesBadInputAndLeavesTheOutputAlone) {
  std::string out = "untouched", error;
  EXPECT_FALSE(encode_glb(kTetra, std::vector<std::uint32_t>{}, "", out, &error));
  EXPECT_NE(error.find("no triangles"), std::string::npos) << error;
  EXPECT_FALSE(encode_glb(kTetra, std::vector<std::uint32_t>{0, 1, 4}, "", out, &error));
  EXPECT_NE(error.find("index 4"), std::string::npos) << error;
  EXPECT_FALSE(encode_glb(kTetra, std::vector<std::uint32_t>{0, 1}, "", out, &error));
  std::vector<float> nan = kTetra;
  nan[4] = std::nanf("");
  EXPECT_FALSE(encode_glb(nan, kTetraFaces, "", out, &error));
  EXPECT_NE(error.find("non-finite"), std::string::npos) << error;
  EXPECT_EQ(out, "untouched");
}

TEST(Glb, DegenerateVertexGetsAUnitNormal) {
  // note: a zero-area triangle gives no direction; the spec still wants unit normals
  const std::vector<float> flat = {0, 0, 0, 1, 0, 0, 2, 0, 0};
  std::string out, error;
  ASSERT_TRUE(encode_glb(flat, std::vector<std::uint32_t>{0, 1, 2}, "", out, &error)) << error;
  const std::size_t bin = 20 + u32(out, 12) + 8;
  float n[3];
  std::memcpy(n, out.data() + bin + flat.size() * 4, 12);
  EXPECT_EQ(n[0], 0.0f);
  EXPECT_EQ(n[1], 0.0f);
  EXPECT_EQ(n[2], 1.0f);
}

}  // namespace
}  // namespace sculpt::codec
