#include "codec/mesh_codec.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <new>
#include <unordered_map>
#include <utility>

#include "codec/quantization.h"

#include "codec/draco_header.h"

namespace sculpt::codec {
namespace {

void set_error(std::string* error, std::string message) {
  if (error) *error = std::move(message);
}

// --- the header check ------------------------------------------------------------------

// The guard of draco_header.h against the caller's face limit (a triangle mesh uses at most
// 3 points per triangle).
bool check_header(std::string_view bytes, std::size_t max_faces, std::string* error) {
  internal::DracoFixedHeader h;
  if (!internal::read_fixed_header(bytes, h, error)) return false;
  // note: the type first: Draco writes point clouds as bitstream 2.3, meshes as 2.2
  if (h.type == draco::POINT_CLOUD) {
    set_error(error, "Draco buffer is a point cloud, not a triangular mesh");
    return false;
  }
  if (h.type != draco::TRIANGULAR_MESH) {
    set_error(error,
              "Draco buffer is not a triangular mesh (geometry type " + std::to_string(h.type) + ")");
    return false;
  }
  if (h.major != draco::kDracoMeshBitstreamVersionMajor ||
      h.minor != draco::kDracoMeshBitstreamVersionMinor) {
    set_error(error, "unsupported Draco bitstream version " + std::to_string(h.major) + "." +
                         std::to_string(h.minor) + " (meshes are read as 2.2)");
    return false;
  }
  if (h.flags != 0) {
    set_error(error, "Draco buffer has header flags " + std::to_string(h.flags) +
                         " (metadata is not supported; encode without it)");
    return false;
  }
  internal::DracoCounts counts;
  if (!internal::read_connectivity_counts(bytes, h.method, counts, error)) return false;
  const std::uint64_t max_points = max_faces > std::numeric_limits<std::uint64_t>::max() / 3
                                       ? ~std::uint64_t{0}
                                       : std::uint64_t{3} * max_faces;
  if (counts.num_faces > max_faces || counts.num_points > max_points) {
    set_error(error, "Draco header counts " + std::to_string(counts.num_faces) + " faces and " +
                         std::to_string(counts.num_points) + " points, over the limit of " +
                         std::to_string(max_faces) + " faces, " + std::to_string(max_points) +
                         " points");
    return false;
  }
  return true;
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
  if (n_faces == 0) {
    set_error(error, "decoded mesh has no triangles");
    return false;
  }
  if (n_faces > max_faces) {
    set_error(error, "decoded mesh has " + std::to_string(n_faces) + " faces, over the limit of " +
                         std::to_string(max_faces));
    return false;
  }
  const draco::PointAttribute* attr = mesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
  if (attr == nullptr) {
    set_error(error, "decoded mesh has no POSITION attribute");
    return false;
  }
  if (attr->data_type() != draco::DT_FLOAT32 || attr->num_components() != 3) {
    set_error(error, "decoded POSITION attribute is not float32 x3");
    return false;
  }
  if (!attr->is_mapping_identity() && attr->indices_map_size() < n_points) {
    set_error(error, "decoded POSITION attribute maps too few points");
    return false;
  }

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
      // note: GetValue with an output array checks the read against the buffer size
      if (!attr->GetValue<float, 3>(avi, &p)) {
        set_error(error, "decoded POSITION attribute index out of range");
        return false;
      }
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
        set_error(error, "decoded POSITION attribute has a non-finite value");
        return false;
      }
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
  try {
    // note: decode_unchecked fills its outputs only at its (non-throwing) end
    return decode_unchecked(bytes, max_faces, positions_xyz, indices, error);
  } catch (const std::bad_alloc&) {
    set_error(error, "out of memory while decoding a mesh");
    return false;
  } catch (const std::exception& e) {
    // note: e.g. std::length_error from a vector sized by a corrupt count
    set_error(error, std::string("Draco decode threw: ") + e.what());
    return false;
  }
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
  if (positions_xyz.size() % 3 != 0) {
    set_error(error,
              "positions size " + std::to_string(positions_xyz.size()) + " is not a multiple of 3");
    return false;
  }
  if (indices.size() % 3 != 0) {
    set_error(error, "indices size " + std::to_string(indices.size()) + " is not a multiple of 3");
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
  for (std::size_t f = 0; f < n_faces; ++f) {
    const std::uint32_t a = indices[3 * f], b = indices[3 * f + 1], c = indices[3 * f + 2];
    if (a >= n_points || b >= n_points || c >= n_points) {
      set_error(error, "triangle " + std::to_string(f) + " has an index >= vertex count " +
                           std::to_string(n_points));
      return false;
    }
    if (a == b || b == c || a == c) {
      set_error(error, "triangle " + std::to_string(f) + " repeats a vertex index");
      return false;
    }
  }
  for (std::size_t i = 0; i < positions_xyz.size(); ++i) {
    if (!std::isfinite(positions_xyz[i])) {
      set_error(error, "vertex " + std::to_string(i / 3) + " has a non-finite position");
      return false;
    }
  }

  try {
    // one point per vertex, identity-mapped POSITION
    draco::Mesh mesh;
    mesh.set_num_points(static_cast<std::uint32_t>(n_points));
    draco::GeometryAttribute ga;
    ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
            3 * sizeof(float), 0);
    const int pos_id = mesh.AddAttribute(ga, true, static_cast<std::uint32_t>(n_points));
    if (pos_id < 0) {
      set_error(error, "Draco could not add the POSITION attribute");
      return false;
    }
    mesh.attribute(pos_id)->buffer()->Write(0, positions_xyz.data(),
                                            positions_xyz.size() * sizeof(float));
    mesh.SetNumFaces(n_faces);
    for (std::size_t f = 0; f < n_faces; ++f) {
      mesh.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(f)),
                   {draco::PointIndex(indices[3 * f]), draco::PointIndex(indices[3 * f + 1]),
                    draco::PointIndex(indices[3 * f + 2])});
    }

    draco::Encoder encoder;
    encoder.SetSpeedOptions(kMeshEncodeSpeed, kMeshEncodeSpeed);
    // note: no explicit origin and range: Draco quantizes on the attribute's own bounding box
    encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, position_bits);
    draco::EncoderBuffer buffer;
    const draco::Status status = encoder.EncodeMeshToBuffer(mesh, &buffer);
    if (!status.ok()) {
      set_error(error, std::string("Draco encode failed: ") + status.error_msg_string());
      return false;
    }
    out.assign(buffer.data(), buffer.size());
    return true;
  } catch (const std::bad_alloc&) {
    set_error(error, "out of memory while encoding a mesh");
    return false;
  } catch (const std::exception& e) {
    set_error(error, std::string("Draco encode threw: ") + e.what());
    return false;
  }
}

}  // namespace sculpt::codec
