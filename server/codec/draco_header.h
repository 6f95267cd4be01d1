#pragma once
// Internal to server/codec/ (no other module includes it): Draco's headers, included once
// with the project's warnings kept off them, the guard that bounds hostile input, and the
// one call into Draco's mesh decoder.
//
// Draco sizes its tables from counts in the stream before it reads the data they describe
// (the edgebreaker corner table from num_faces, the sequential attributes from num_points),
// so a 30-byte hostile header could ask for gigabytes. The guard reads the same fields Draco
// reads first (bitstream 2.2, draco/compression/point_cloud/point_cloud_decoder.cc and
// mesh/mesh_{sequential,edgebreaker}_decoder*.cc) so that each decoder can refuse counts
// above its own limits before Draco allocates anything. The guard reads only `bytes`: it
// never allocates by a count it read.

// note: Draco's headers live under /usr/include (a system directory), so the project's
// -Wall -Wextra -Wshadow -Werror does not apply to them; push/pop keeps it that way if they
// are ever found elsewhere
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wsign-compare"
#include <draco/compression/config/compression_shared.h>
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/core/decoder_buffer.h>
#include <draco/core/encoder_buffer.h>
#include <draco/mesh/mesh.h>
#pragma GCC diagnostic pop

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

namespace sculpt::codec::internal {

// The fixed part of a Draco header: "DRACO", major, minor, geometry type, encoder method,
// flags (u16, little-endian). The caller judges the values (version, type and flags are
// policy: each codec words its own refusal).
struct DracoFixedHeader {
  std::uint8_t major = 0, minor = 0, type = 0, method = 0;
  std::uint16_t flags = 0;
};

// Reads the fixed header of `bytes`. False with "not a Draco buffer (missing the DRACO
// header)" in *error (when set) if `bytes` is shorter than it or lacks the magic.
bool read_fixed_header(std::string_view bytes, DracoFixedHeader& out, std::string* error);

// What a mesh's connectivity header asks Draco to allocate.
struct DracoCounts {
  std::uint32_t num_faces = 0;
  std::uint64_t num_points = 0;  // edgebreaker: encoded vertices + split symbols
};

// Reads the connectivity counts that follow the fixed header of `bytes` for the mesh
// encoder `method` (sequential or edgebreaker). False with a message in *error (when set)
// when they are cut short, the method is unknown, or the mesh has no triangles. Limits on
// the counts are the caller's.
bool read_connectivity_counts(std::string_view bytes, std::uint8_t method, DracoCounts& out,
                              std::string* error);

// Draco's decode of `bytes` (after the guard above has passed them): the mesh, or nullptr
// with "Draco decode failed: why" or "Draco decode returned no mesh" in *error (when set).
std::unique_ptr<draco::Mesh> decode_draco_mesh(std::string_view bytes, std::string* error);

}  // namespace sculpt::codec::internal
