#include "codec/draco_header.h"

#include <algorithm>
#include <utility>

namespace sculpt::codec::internal {
namespace {

constexpr std::size_t kHeaderBytes = 11;  // "DRACO", major, minor, type, method, flags (u16)

void set_error(std::string* error, std::string message) {
  if (error) *error = std::move(message);
}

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

bool read_connectivity_counts(std::string_view bytes, std::uint8_t method, DracoCounts& out,
                              std::string* error) {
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
  out.num_faces = num_faces;
  out.num_points = num_points;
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
  if (mesh == nullptr) set_error(error, "Draco decode returned no mesh");
  return mesh;
}

}  // namespace sculpt::codec::internal
