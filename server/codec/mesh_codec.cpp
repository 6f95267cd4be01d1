#include "codec/mesh_codec.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <unordered_map>
#include <utility>

#include "codec/draco_support.h"
#include "codec/quantization.h"

namespace sculpt::codec {
namespace {

using internal::set_error;

// --- the header check ------------------------------------------------------------------

// The guard of draco_support.h against the caller's face limit (a triangle mesh uses at most
// 3 points per triangle).
bool check_header(std::string_view bytes, std::size_t max_faces, std::string* error) {
  internal::DracoFixedHeader h;
  if (!internal::read_fixed_header(bytes, h, error)) return false;
  // note: the type first: Draco writes point clouds as bitstream 2.3, meshes as 2.2
  if (h.type == draco::POINT_CLOUD) {
    set_error(error, "Draco buffer is a point cloud, not a triangular mesh");
    return false;
  }
  const std::uint64_t max_points = max_faces > std::numeric_limits<std::uint64_t>::max() / 3
                                       ? ~std::uint64_t{0}
                                       : std::uint64_t{3} * max_faces;
  return internal::check_triangular_mesh(h, error) &&
         internal::check_mesh_version(h, "meshes are read as 2.2", error) &&
         internal::check_no_flags(h, "metadata is not supported; encode without it", error) &&
         internal::check_connectivity_counts(bytes, h.method, {max_faces, max_points, "the limit"},
                                             error);
}

// --- welding -----------------------------------------------------------------------------

using PositionBits = std::array<std::uint32_t, 3>;

struct PositionBitsHash {
  std::size_t operator()(const PositionBits& p) const {
    // splitmix64's finalizer over the three words
    std::uint64_t z = p[0] | (std::uint64_t{p[1]} << 32);
    z ^= std::uint64_t{p[2]} * 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return static_cast<std::size_t>(z ^ (z >> 31));
  }
};

bool decode_unchecked(std::string_view bytes, std::size_t max_faces,
                      std::vector<float>& positions_xyz, std::vector<std::uint32_t>& indices,
                      std::string* error) {
  const std::unique_ptr<draco::Mesh> mesh = internal::decode_draco_mesh(bytes, error);
  if (mesh == nullptr) return false;
  const std::size_t n_points = mesh->num_points();
  const std::size_t n_faces = mesh->num_faces();
  if (n_faces > max_faces) {
    set_error(error, "decoded mesh has " + std::to_string(n_faces) + " faces, over the limit of " +
                         std::to_string(max_faces));
    return false;
  }
  const draco::PointAttribute* attr =
      internal::float3_attribute(*mesh, draco::GeometryAttribute::POSITION, "POSITION", error);
  if (attr == nullptr) return false;

  // weld: one vertex per distinct position (bit pattern), in first-use order over the
  // triangles; note: lookups only, the map's order is never iterated
  constexpr std::uint32_t kNone = ~std::uint32_t{0};
  std::vector<std::uint32_t> vertex_of_value(attr->size(), kNone);
  std::unordered_map<PositionBits, std::uint32_t, PositionBitsHash> vertex_of_position;
  std::vector<float> positions;
  std::vector<std::uint32_t> triangles;
  triangles.reserve(3 * n_faces);
  const auto vertex_of_point = [&](std::uint32_t point, std::uint32_t& vertex) {
    if (point >= n_points) {
      set_error(error, "decoded triangle index " + std::to_string(point) + " >= point count " +
                           std::to_string(n_points));
      return false;
    }
    const draco::AttributeValueIndex avi = attr->mapped_index(draco::PointIndex(point));
    if (avi.value() >= vertex_of_value.size()) {
      set_error(error, "decoded POSITION attribute index out of range");
      return false;
    }
    std::uint32_t& cached = vertex_of_value[avi.value()];
    if (cached == kNone) {
      std::array<float, 3> p;
      if (!internal::read_float3(*attr, avi, "POSITION", p, error)) return false;
      PositionBits key;
      std::memcpy(key.data(), p.data(), sizeof(key));
      const auto [it, added] =
          vertex_of_position.try_emplace(key, static_cast<std::uint32_t>(positions.size() / 3));
      if (added) positions.insert(positions.end(), p.begin(), p.end());
      cached = it->second;
    }
    vertex = cached;
    return true;
  };
  for (std::size_t f = 0; f < n_faces; ++f) {
    const draco::Mesh::Face& face = mesh->face(draco::FaceIndex(static_cast<std::uint32_t>(f)));
    std::uint32_t v[3];
    for (int k = 0; k < 3; ++k)
      if (!vertex_of_point(face[k].value(), v[k])) return false;
    // a triangle welded onto a repeated vertex has collapsed: drop it
    if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2]) continue;
    triangles.insert(triangles.end(), {v[0], v[1], v[2]});
  }
  if (triangles.empty()) {
    set_error(error, "decoded mesh has no triangles with three distinct positions");
    return false;
  }
  positions_xyz = std::move(positions);
  indices = std::move(triangles);
  return true;
}

}  // namespace

bool decode_mesh(std::string_view bytes, std::vector<float>& positions_xyz,
                 std::vector<std::uint32_t>& indices, std::size_t max_faces, std::string* error) {
  if (bytes.empty()) {
    set_error(error, "empty mesh buffer");
    return false;
  }
  if (!check_header(bytes, max_faces, error)) return false;
  // note: decode_unchecked fills its outputs only at its (non-throwing) end
  return internal::contain_draco_exceptions(internal::DracoCall::kDecode, "mesh", error, [&] {
    return decode_unchecked(bytes, max_faces, positions_xyz, indices, error);
  });
}

bool encode_mesh(std::span<const float> positions_xyz, std::span<const std::uint32_t> indices,
                 int position_bits, std::string& out, std::string* error) {
  // validate everything up front: a rejected mesh leaves `out` as it was
  if (position_bits < kMinPositionBits || position_bits > kMaxPositionBits) {
    set_error(error, "position bits " + std::to_string(position_bits) + " outside [" +
                         std::to_string(kMinPositionBits) + ", " +
                         std::to_string(kMaxPositionBits) + "]");
    return false;
  }
  if (!internal::check_multiple_of_3(positions_xyz.size(), "positions", error) ||
      !internal::check_multiple_of_3(indices.size(), "indices", error)) {
    return false;
  }
  const std::size_t n_points = positions_xyz.size() / 3;
  const std::size_t n_faces = indices.size() / 3;
  if (n_faces == 0 || n_points == 0) {
    set_error(error, "mesh has no triangles");
    return false;
  }
  constexpr std::size_t kMaxCount = std::numeric_limits<std::uint32_t>::max();
  if (n_points > kMaxCount || n_faces > kMaxCount) {
    set_error(error, "mesh has " + std::to_string(n_faces) + " faces and " +
                         std::to_string(n_points) + " vertices, more than Draco indexes");
    return false;
  }
  if (!internal::check_triangles(indices, n_points, error)) return false;
  for (std::size_t i = 0; i < positions_xyz.size(); ++i) {
    if (!std::isfinite(positions_xyz[i])) {
      set_error(error, "vertex " + std::to_string(i / 3) + " has a non-finite position");
      return false;
    }
  }

  return internal::contain_draco_exceptions(internal::DracoCall::kEncode, "mesh", error, [&] {
    draco::Encoder encoder;
    encoder.SetSpeedOptions(kMeshEncodeSpeed, kMeshEncodeSpeed);
    // note: no explicit origin and range: Draco quantizes on the attribute's own bounding box
    encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, position_bits);
    draco::EncoderBuffer buffer;
    if (!internal::encode_draco_mesh(encoder, {positions_xyz, {}, indices},
                                     "Draco could not add the POSITION attribute", buffer, error)) {
      return false;
    }
    out.assign(buffer.data(), buffer.size());
    return true;
  });
}

}  // namespace sculpt::codec
