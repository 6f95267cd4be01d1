#pragma once
// Internal to server/codec/ (no other module includes it): what the chunk codec and the mesh
// codec share of Draco. Draco's headers, included once with the project's warnings kept off
// them; the guard that bounds hostile input; the one call into Draco's mesh decoder and the
// reading of its float32 x3 attributes; the one way to build and encode a Draco mesh from
// flat arrays; and the wall that keeps Draco's exceptions inside the codec. Policy stays in
// each codec: its limits, the order of its checks and the words of its refusals.
//
// Draco sizes its tables from counts in the stream before it reads the data they describe
// (the edgebreaker corner table from num_faces, the sequential attributes from num_points),
// so a 30-byte hostile header could ask for gigabytes. The guard reads the same fields Draco
// reads first (bitstream 2.2, draco/compression/point_cloud/point_cloud_decoder.cc and
// mesh/mesh_{sequential,edgebreaker}_decoder*.cc) so that each decoder can refuse counts
// above its own limits before Draco allocates anything. The guard reads only `bytes`: it
// never allocates by a count it read.
//
// Errors as in the public codec headers: false (or nullptr) with a message in *error when
// error is not null.

// note: Draco's headers live under /usr/include (a system directory), so the project's
// -Wall -Wextra -Wshadow -Werror does not apply to them; push/pop keeps it that way if they
// are ever found elsewhere
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wsign-compare"
#include <draco/compression/attributes/normal_compression_utils.h>
#include <draco/compression/config/compression_shared.h>
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/core/decoder_buffer.h>
#include <draco/core/encoder_buffer.h>
#include <draco/core/quantization_utils.h>
#include <draco/mesh/mesh.h>
#pragma GCC diagnostic pop

#include <array>
#include <cstdint>
#include <exception>
#include <memory>
#include <new>
#include <span>
#include <string>
#include <string_view>
#include <utility>

namespace sculpt::codec::internal {

inline void set_error(std::string* error, std::string message) {
  if (error) *error = std::move(message);
}

// --- the header guard ----------------------------------------------------------------------

// The fixed part of a Draco header: "DRACO", major, minor, geometry type, encoder method,
// flags (u16, little-endian). The caller judges the values with the checks below, in its
// own order (version, type and flags are policy).
struct DracoFixedHeader {
  std::uint8_t major = 0, minor = 0, type = 0, method = 0;
  std::uint16_t flags = 0;
};

// Reads the fixed header of `bytes`. False with "not a Draco buffer (missing the DRACO
// header)" if `bytes` is shorter than it or lacks the magic.
bool read_fixed_header(std::string_view bytes, DracoFixedHeader& out, std::string* error);

// False with "unsupported Draco bitstream version M.m (why)" unless the header is Draco's
// mesh bitstream version (2.2). `why` is the codec's reason, e.g. "chunks are written as 2.2".
bool check_mesh_version(const DracoFixedHeader& header, std::string_view why, std::string* error);

// False with "Draco buffer is not a triangular mesh (geometry type N)" unless it is one.
bool check_triangular_mesh(const DracoFixedHeader& header, std::string* error);

// False with "Draco buffer has header flags N (why)" when any flag (metadata) is set.
bool check_no_flags(const DracoFixedHeader& header, std::string_view why, std::string* error);

// What a codec lets a header ask Draco to allocate, and what it calls that bound in its
// refusal ("the chunk limit", "the limit").
struct DracoCountLimits {
  std::uint64_t max_faces = 0;
  std::uint64_t max_points = 0;
  std::string_view name;
};

// Reads the connectivity counts that follow the fixed header of `bytes` for the mesh
// encoder `method` (sequential or edgebreaker; for edgebreaker the points are the encoded
// vertices plus the split symbols) and holds them against `limits`. False with a message
// when they are cut short, the method is unknown, the mesh has no triangles, or "Draco
// header counts F faces and P points, over <name> of X faces, Y points".
bool check_connectivity_counts(std::string_view bytes, std::uint8_t method,
                               const DracoCountLimits& limits, std::string* error);

// --- decode --------------------------------------------------------------------------------

// Draco's decode of `bytes` (after the guard above has passed them): the mesh, or nullptr
// with "Draco decode failed: why", "Draco decode returned no mesh" or "decoded mesh has no
// triangles". Throws what Draco throws (see contain_draco_exceptions).
std::unique_ptr<draco::Mesh> decode_draco_mesh(std::string_view bytes, std::string* error);

// The decoded mesh's attribute of `type` when it is float32 x3 and maps every point;
// otherwise nullptr with "decoded mesh has no NAME attribute", "decoded NAME attribute is
// not float32 x3" or "decoded NAME attribute maps too few points" (`name` as "POSITION").
const draco::PointAttribute* float3_attribute(const draco::Mesh& mesh,
                                              draco::GeometryAttribute::Type type, const char* name,
                                              std::string* error);

// Reads value `index` of a float3_attribute into `value`: false with "decoded NAME attribute
// index out of range" (the read is checked against the buffer) or "decoded NAME attribute
// has a non-finite value".
bool read_float3(const draco::PointAttribute& attribute, draco::AttributeValueIndex index,
                 const char* name, std::array<float, 3>& value, std::string* error);

// --- encode --------------------------------------------------------------------------------

// False with "NAME size N is not a multiple of 3" unless `size` is one (`name` as
// "positions").
bool check_multiple_of_3(std::size_t size, const char* name, std::string* error);

// Checks every triangle of `indices` (a multiple of 3) against `n_points`: false with
// "triangle F has an index >= vertex count N" or "triangle F repeats a vertex index"
// (edgebreaker drops such triangles silently) for the first that fails.
bool check_triangles(std::span<const std::uint32_t> indices, std::size_t n_points,
                     std::string* error);

// Flat arrays a codec has checked: sizes multiples of 3, normals empty or as many as the
// positions, every triangle passing check_triangles, at most 2^32 - 1 points and faces.
struct DracoMeshArrays {
  std::span<const float> positions_xyz;
  std::span<const float> normals_xyz;  // empty: the mesh has no NORMAL attribute
  std::span<const std::uint32_t> indices;
};

// Builds the Draco mesh of `arrays` (one point per vertex; identity-mapped float32 x3
// POSITION, then NORMAL; faces in the given order) and encodes it with `encoder`, which
// the caller has configured (speed, quantization), into `buffer`. False with
// `attributes_refused` (the codec's words) if Draco cannot add an attribute, or "Draco
// encode failed: why". Throws what Draco throws (see contain_draco_exceptions).
bool encode_draco_mesh(draco::Encoder& encoder, const DracoMeshArrays& arrays,
                       std::string_view attributes_refused, draco::EncoderBuffer& buffer,
                       std::string* error);

// --- exceptions ----------------------------------------------------------------------------

enum class DracoCall { kEncode, kDecode };

// Runs `body` (a callable returning bool that calls into Draco) and turns what it throws
// into false: "out of memory while encoding a THING" (or decoding) for std::bad_alloc,
// "Draco encode threw: what" (or decode) for any other std::exception, e.g. a
// std::length_error from a vector sized by a corrupt count. `thing` as "chunk".
template <class Body>
bool contain_draco_exceptions(DracoCall call, std::string_view thing, std::string* error,
                              Body&& body) {
  const bool encode = call == DracoCall::kEncode;
  try {
    return std::forward<Body>(body)();
  } catch (const std::bad_alloc&) {
    set_error(error, std::string(encode ? "out of memory while encoding a "
                                        : "out of memory while decoding a ") +
                         std::string(thing));
    return false;
  } catch (const std::exception& e) {
    set_error(error,
              std::string(encode ? "Draco encode threw: " : "Draco decode threw: ") + e.what());
    return false;
  }
}

}  // namespace sculpt::codec::internal
