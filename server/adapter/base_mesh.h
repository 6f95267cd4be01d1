#pragma once
// Base meshes from a spec: a procedural primitive (the wire's CreateSession primitive,
// `sculpt-server replay --base SPEC`) or a mesh file (the offline runner only).
//
// SPEC is one of
//   icosphere:N[@x,y,z]  geodesic sphere of level N (0..9; 20 * 4^N faces), radius 1
//   cube[@x,y,z]         cube of half size 1 (12 big faces)
//   plane[@x,y,z]        open 2 x 2 square in the z = 0 plane, 32 x 32 cells (2048 faces)
//   torus[@x,y,z]        ring radius 1, tube radius 0.35, 64 x 24 segments (3072 faces)
//   PATH                 an OBJ, PLY or OFF file (engine/mesh/mesh_io.h)
// where @x,y,z places the primitive's centre (default the origin). A spec naming a
// primitive is never read as a file; write ./cube to read a file called "cube".
// Several specs make one mesh of disjoint components, in the order given.

#include <string>
#include <string_view>
#include <vector>

#include "engine/errors.h"
#include "engine/mesh/trimesh.h"

namespace sculpt::adapter {

inline constexpr int kMaxBaseIcosphereLevel = 9;  // 5'242'880 faces
// The primitive names a spec may start with (icosphere takes ":N").
inline constexpr std::string_view kPrimitiveNames[] = {"icosphere", "cube", "plane", "torus"};

// Builds the mesh of `spec` and appends it to `mesh` as a new component (vertex handles
// of `mesh` are kept; the new ones follow). On error `mesh` is unchanged and the status
// (invalid_argument for a bad spec, not_found for a file that cannot be read, or the
// reader's error) names the spec.
engine::Status append_base(std::string_view spec, engine::TriMesh& mesh);

// Replaces `out` with the union of the components of `specs` (at least one).
engine::Status build_base_mesh(const std::vector<std::string>& specs, engine::TriMesh& out);

// The mesh of one primitive spec (never a file: for specs that come over the network),
// built exactly as build_base_mesh({spec}) builds it. kResourceExhausted when it would have
// more than `max_faces` faces (an icosphere is refused before it is built).
engine::Status build_primitive_mesh(std::string_view spec, std::size_t max_faces,
                                    engine::TriMesh& out);

// Appends every live vertex and face of `src` to `dst`, translated by `offset`.
void append_mesh(const engine::TriMesh& src, const engine::Vec3& offset, engine::TriMesh& dst);

}  // namespace sculpt::adapter
