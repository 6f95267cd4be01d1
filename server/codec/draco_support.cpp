#include "codec/draco_support.h"

#include <algorithm>
#include <cmath>

namespace sculpt::codec::internal {
namespace {

constexpr std::size_t kHeaderBytes = 11;  // "DRACO", major, minor, type, method, flags (u16)

class HeaderReader {
 public:
  explicit HeaderReader(std::string_view bytes) : bytes_(bytes) {}

  bool u8(std::uint8_t& v) {
    if (pos_ >= bytes_.size()) return false;
    v = static_cast<std::uint8_t>(bytes_[pos_++]);
    return true;
  }
  // Draco's varint (draco/core/varint_decoding.h): 7 bits per byte, low first, at most 5.
  bool varint(std::uint32_t& v) {
    std::uint64_t value = 0;
    for (int shift = 0; shift < 35; shift += 7) {
      std::uint8_t byte;
      if (!u8(byte)) return false;
      value |= static_cast<std::uint64_t>(byte & 0x7f) << shift;
      if ((byte & 0x80) == 0) {
        if (value > 0xffffffffu) return false;
        v = static_cast<std::uint32_t>(value);
        return true;
      }
    }
    return false;
  }
  void skip(std::size_t n) { pos_ = std::min(bytes_.size(), pos_ + n); }

 private:
  std::string_view bytes_;
  std::size_t pos_ = 0;
};

}  // namespace

bool read_fixed_header(std::string_view bytes, DracoFixedHeader& out, std::string* error) {
  if (bytes.size() < kHeaderBytes || bytes.substr(0, 5) != "DRACO") {
    set_error(error, "not a Draco buffer (missing the DRACO header)");
    return false;
  }
  out.major = static_cast<std::uint8_t>(bytes[5]);
  out.minor = static_cast<std::uint8_t>(bytes[6]);
  out.type = static_cast<std::uint8_t>(bytes[7]);
  out.method = static_cast<std::uint8_t>(bytes[8]);
  out.flags = static_cast<std::uint16_t>(static_cast<std::uint8_t>(bytes[9]) |
                                         (static_cast<std::uint8_t>(bytes[10]) << 8));
  return true;
}

bool check_mesh_version(const DracoFixedHeader& header, std::string_view why, std::string* error) {
  if (header.major != draco::kDracoMeshBitstreamVersionMajor ||
      header.minor != draco::kDracoMeshBitstreamVersionMinor) {
    set_error(error, "unsupported Draco bitstream version " + std::to_string(header.major) + "." +
                         std::to_string(header.minor) + " (" + std::string(why) + ")");
    return false;
  }
  return true;
}

bool check_triangular_mesh(const DracoFixedHeader& header, std::string* error) {
  if (header.type != draco::TRIANGULAR_MESH) {
    set_error(error, "Draco buffer is not a triangular mesh (geometry type " +
                         std::to_string(header.type) + ")");
    return false;
  }
  return true;
}

bool check_no_flags(const DracoFixedHeader& header, std::string_view why, std::string* error) {
  if (header.flags != 0) {
    set_error(error, "Draco buffer has header flags " + std::to_string(header.flags) + " (" +
                         std::string(why) + ")");
    return false;
  }
  return true;
}

bool check_connectivity_counts(std::string_view bytes, std::uint8_t method,
                               const DracoCountLimits& limits, std::string* error) {
  HeaderReader r(bytes);
  r.skip(kHeaderBytes);
  std::uint32_t num_faces = 0;
  std::uint64_t num_points = 0;
  if (method == draco::MESH_SEQUENTIAL_ENCODING) {
    std::uint32_t points = 0;
    if (!r.varint(num_faces) || !r.varint(points)) {
      set_error(error, "truncated Draco connectivity header");
      return false;
    }
    num_points = points;
  } else if (method == draco::MESH_EDGEBREAKER_ENCODING) {
    std::uint8_t traversal = 0, num_attribute_data = 0;
    std::uint32_t encoded_vertices = 0, encoded_symbols = 0, split_symbols = 0;
    if (!r.u8(traversal) || !r.varint(encoded_vertices) || !r.varint(num_faces) ||
        !r.u8(num_attribute_data) || !r.varint(encoded_symbols) || !r.varint(split_symbols)) {
      set_error(error, "truncated Draco connectivity header");
      return false;
    }
    // note: split symbols each add a temporary vertex before deduplication
    num_points = std::uint64_t{encoded_vertices} + split_symbols;
  } else {
    set_error(error, "unknown Draco mesh encoding method " + std::to_string(method));
    return false;
  }
  if (num_faces == 0) {
    set_error(error, "Draco mesh has no triangles");
    return false;
  }
  if (num_faces > limits.max_faces || num_points > limits.max_points) {
    set_error(error, "Draco header counts " + std::to_string(num_faces) + " faces and " +
                         std::to_string(num_points) + " points, over " + std::string(limits.name) +
                         " of " + std::to_string(limits.max_faces) + " faces, " +
                         std::to_string(limits.max_points) + " points");
    return false;
  }
  return true;
}

std::unique_ptr<draco::Mesh> decode_draco_mesh(std::string_view bytes, std::string* error) {
  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok()) {
    set_error(error, std::string("Draco decode failed: ") + decoded.status().error_msg_string());
    return nullptr;
  }
  std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
  if (mesh == nullptr) {
    set_error(error, "Draco decode returned no mesh");
  } else if (mesh->num_faces() == 0) {
    set_error(error, "decoded mesh has no triangles");
    mesh.reset();
  }
  return mesh;
}

const draco::PointAttribute* float3_attribute(const draco::Mesh& mesh,
                                              draco::GeometryAttribute::Type type, const char* name,
                                              std::string* error) {
  const draco::PointAttribute* attr = mesh.GetNamedAttribute(type);
  if (attr == nullptr) {
    set_error(error, std::string("decoded mesh has no ") + name + " attribute");
    return nullptr;
  }
  if (attr->data_type() != draco::DT_FLOAT32 || attr->num_components() != 3) {
    set_error(error, std::string("decoded ") + name + " attribute is not float32 x3");
    return nullptr;
  }
  if (!attr->is_mapping_identity() && attr->indices_map_size() < mesh.num_points()) {
    set_error(error, std::string("decoded ") + name + " attribute maps too few points");
    return nullptr;
  }
  return attr;
}

bool read_float3(const draco::PointAttribute& attribute, draco::AttributeValueIndex index,
                 const char* name, std::array<float, 3>& value, std::string* error) {
  // note: GetValue with an output array checks the read against the buffer size
  if (index.value() >= attribute.size() || !attribute.GetValue<float, 3>(index, &value)) {
    set_error(error, std::string("decoded ") + name + " attribute index out of range");
    return false;
  }
  if (!std::isfinite(value[0]) || !std::isfinite(value[1]) || !std::isfinite(value[2])) {
    set_error(error, std::string("decoded ") + name + " attribute has a non-finite value");
    return false;
  }
  return true;
}

bool check_multiple_of_3(std::size_t size, const char* name, std::string* error) {
  if (size % 3 != 0) {
    set_error(error,
              std::string(name) + " size " + std::to_string(size) + " is not a multiple of 3");
    return false;
  }
  return true;
}

bool check_triangles(std::span<const std::uint32_t> indices, std::size_t n_points,
                     std::string* error) {
  for (std::size_t f = 0; 3 * f < indices.size(); ++f) {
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
  return true;
}

bool encode_draco_mesh(draco::Encoder& encoder, const DracoMeshArrays& arrays,
                       std::string_view attributes_refused, draco::EncoderBuffer& buffer,
                       std::string* error) {
  const auto n_points = static_cast<std::uint32_t>(arrays.positions_xyz.size() / 3);
  const std::size_t n_faces = arrays.indices.size() / 3;
  draco::Mesh mesh;
  mesh.set_num_points(n_points);
  // one identity-mapped float32 x3 attribute per array, POSITION first
  const auto add = [&](draco::GeometryAttribute::Type type, std::span<const float> values) {
    draco::GeometryAttribute ga;
    ga.Init(type, nullptr, 3, draco::DT_FLOAT32, false, 3 * sizeof(float), 0);
    const int id = mesh.AddAttribute(ga, true, n_points);
    if (id < 0) return false;
    mesh.attribute(id)->buffer()->Write(0, values.data(), values.size() * sizeof(float));
    return true;
  };
  if (!add(draco::GeometryAttribute::POSITION, arrays.positions_xyz) ||
      (!arrays.normals_xyz.empty() && !add(draco::GeometryAttribute::NORMAL, arrays.normals_xyz))) {
    set_error(error, std::string(attributes_refused));
    return false;
  }
  mesh.SetNumFaces(n_faces);
  for (std::size_t f = 0; f < n_faces; ++f) {
    const std::uint32_t* t = &arrays.indices[3 * f];
    mesh.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(f)),
                 {draco::PointIndex(t[0]), draco::PointIndex(t[1]), draco::PointIndex(t[2])});
  }
  const draco::Status status = encoder.EncodeMeshToBuffer(mesh, &buffer);
  if (!status.ok()) {
    set_error(error, std::string("Draco encode failed: ") + status.error_msg_string());
    return false;
  }
  return true;
}

}  // namespace sculpt::codec::internal
