#include "codec/glb.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <limits>
#include <vector>

namespace sculpt::codec {
namespace {

// glTF 2.0, "GLB File Format Specification"
constexpr std::uint32_t kMagic = 0x46546C67;  // "glTF"
constexpr std::uint32_t kVersion = 2;
constexpr std::uint32_t kChunkJson = 0x4E4F534A;  // "JSON"
constexpr std::uint32_t kChunkBin = 0x004E4942;   // "BIN\0"
constexpr int kFloat = 5126, kUnsignedInt = 5125;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;

static_assert(std::endian::native == std::endian::little,
              "the .glb writer copies floats and integers as they are in memory");

bool fail(std::string* error, const std::string& why) {
  if (error) *error = "glb export: " + why;
  return false;
}

void put_u32(std::string& out, std::uint32_t v) {
  char b[4];
  std::memcpy(b, &v, 4);
  out.append(b, 4);
}

std::string json_string(std::string_view in) {
  std::string out = "\"";
  for (const char c : in) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (u < 0x20) {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\u00";
      out += kHex[u >> 4];
      out += kHex[u & 15];
    } else {
      out += c;
    }
  }
  return out + '"';
}

// a float as JSON that parses back to the same float (9 significant digits)
std::string json_number(float v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.9g", static_cast<double>(v));
  return b;
}

}  // namespace

bool encode_glb(std::span<const float> positions_xyz, std::span<const std::uint32_t> indices,
                std::string_view name, std::string& out, std::string* error) {
  if (positions_xyz.size() % 3 != 0) return fail(error, "positions are not xyz triples");
  if (indices.size() % 3 != 0) return fail(error, "indices are not triangles");
  if (indices.empty()) return fail(error, "no triangles");
  const std::size_t n_vertices = positions_xyz.size() / 3;
  for (const std::uint32_t i : indices)
    if (i >= n_vertices)
      return fail(error, "index " + std::to_string(i) + " >= the vertex count " +
                             std::to_string(n_vertices));
  std::array<float, 3> lo{}, hi{};
  lo.fill(std::numeric_limits<float>::infinity());
  hi.fill(-std::numeric_limits<float>::infinity());
  for (std::size_t i = 0; i < positions_xyz.size(); ++i) {
    const float v = positions_xyz[i];
    if (!std::isfinite(v)) return fail(error, "non-finite position");
    lo[i % 3] = std::min(lo[i % 3], v);
    hi[i % 3] = std::max(hi[i % 3], v);
  }
  const std::size_t positions_bytes = positions_xyz.size() * sizeof(float);
  const std::size_t indices_bytes = indices.size() * sizeof(std::uint32_t);
  const std::size_t bin_bytes = 2 * positions_bytes + indices_bytes;  // every part 4-aligned
  if (bin_bytes > (std::size_t{1} << 32) - (std::size_t{1} << 20))
    return fail(error, "the mesh is too large for one .glb (4 GiB)");

  // area-weighted vertex normals: the cross products summed, then normalized
  std::vector<float> normals(positions_xyz.size(), 0.0f);
  for (std::size_t t = 0; t < indices.size(); t += 3) {
    const float* a = &positions_xyz[3 * std::size_t{indices[t]}];
    const float* b = &positions_xyz[3 * std::size_t{indices[t + 1]}];
    const float* c = &positions_xyz[3 * std::size_t{indices[t + 2]}];
    const float u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const float v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const float n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                        u[0] * v[1] - u[1] * v[0]};
    for (int k = 0; k < 3; ++k)
      for (int j = 0; j < 3; ++j) normals[3 * std::size_t{indices[t + k]} + j] += n[j];
  }
  for (std::size_t i = 0; i < normals.size(); i += 3) {
    float* n = &normals[i];
    const float len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    // note: the spec requires unit normals; a vertex of zero-area triangles only gets +z
    if (len > 0.0f && std::isfinite(len)) {
      for (int j = 0; j < 3; ++j) n[j] /= len;
    } else {
      n[0] = 0.0f, n[1] = 0.0f, n[2] = 1.0f;
    }
  }

  const std::string v = std::to_string(n_vertices);
  const std::string p = std::to_string(positions_bytes);
  std::string json = "{\"asset\":{\"version\":\"2.0\",\"generator\":\"sculpt-server\"},";
  json += "\"scene\":0,\"scenes\":[{\"nodes\":[0]}],";
  json += "\"nodes\":[{\"mesh\":0,\"name\":" + json_string(name) + "}],";
  json += "\"meshes\":[{\"name\":" + json_string(name) +
          ",\"primitives\":[{\"attributes\":{\"POSITION\":0,\"NORMAL\":1},\"indices\":2,"
          "\"mode\":4}]}],";
  json += "\"buffers\":[{\"byteLength\":" + std::to_string(bin_bytes) + "}],";
  json += "\"bufferViews\":[";
  json += "{\"buffer\":0,\"byteOffset\":0,\"byteLength\":" + p +
          ",\"target\":" + std::to_string(kArrayBuffer) + "},";
  json += "{\"buffer\":0,\"byteOffset\":" + p + ",\"byteLength\":" + p +
          ",\"target\":" + std::to_string(kArrayBuffer) + "},";
  json += "{\"buffer\":0,\"byteOffset\":" + std::to_string(2 * positions_bytes) +
          ",\"byteLength\":" + std::to_string(indices_bytes) +
          ",\"target\":" + std::to_string(kElementArrayBuffer) + "}],";
  json += "\"accessors\":[";
  json += "{\"bufferView\":0,\"componentType\":" + std::to_string(kFloat) + ",\"count\":" + v +
          ",\"type\":\"VEC3\",\"min\":[" + json_number(lo[0]) + "," + json_number(lo[1]) + "," +
          json_number(lo[2]) + "],\"max\":[" + json_number(hi[0]) + "," + json_number(hi[1]) + "," +
          json_number(hi[2]) + "]},";
  json += "{\"bufferView\":1,\"componentType\":" + std::to_string(kFloat) + ",\"count\":" + v +
          ",\"type\":\"VEC3\"},";
  json += "{\"bufferView\":2,\"componentType\":" + std::to_string(kUnsignedInt) +
          ",\"count\":" + std::to_string(indices.size()) + ",\"type\":\"SCALAR\"}]}";
  // note: the JSON chunk is padded with spaces, the binary one with zeros, to 4 bytes
  while (json.size() % 4 != 0) json += ' ';

  std::string file;
  file.reserve(12 + 8 + json.size() + 8 + bin_bytes);
  put_u32(file, kMagic);
  put_u32(file, kVersion);
  put_u32(file, static_cast<std::uint32_t>(12 + 8 + json.size() + 8 + bin_bytes));
  put_u32(file, static_cast<std::uint32_t>(json.size()));
  put_u32(file, kChunkJson);
  file += json;
  put_u32(file, static_cast<std::uint32_t>(bin_bytes));
  put_u32(file, kChunkBin);
  file.append(reinterpret_cast<const char*>(positions_xyz.data()), positions_bytes);
  file.append(reinterpret_cast<const char*>(normals.data()), positions_bytes);
  file.append(reinterpret_cast<const char*>(indices.data()), indices_bytes);
  out = std::move(file);
  return true;
}

}  // namespace sculpt::codec
