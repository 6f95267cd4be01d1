#pragma once
// Procedural base meshes: the shelf of awkward shapes the tests and the replay runner start
// from (STYLE.md, "Tests"): an icosphere (uniform, closed), a cube of big faces (closed,
// sharp), an open plane (boundary) and a torus (genus 1).
//
// Every generator is deterministic (same arguments, bit-identical arrays on one platform),
// returns a compacted mesh (no deleted elements) with consistent orientation, and leaves
// vertex normals zero: AdaptiveMesh computes them. Segment and subdivision counts out of
// range are clamped to the documented range; sizes and radii must be positive and finite
// (not checked: the shapes would be degenerate, though still valid topology).

#include "engine/mesh/trimesh.h"

namespace sculpt::engine {

// Highest icosphere level accepted: 20 * 4^10 = 20'971'520 faces.
inline constexpr int kMaxIcosphereSubdivisions = 10;

// Geodesic sphere: the icosahedron with every triangle split 1:4 `subdivisions` times
// (clamped to [0, kMaxIcosphereSubdivisions]). Level n has F = 20 * 4^n faces,
// E = 30 * 4^n edges and V = 10 * 4^n + 2 vertices (n = 3: 642 / 1920 / 1280). Midpoints are
// shared between the two faces of an edge, so the mesh is closed and 2-manifold (chi = 2),
// and every vertex is projected onto the sphere (computed in double, rounded to float).
// Faces are counter-clockwise seen from outside. `radius` must be > 0.
// Cost: linear in the output; level 8 (1.3M faces) takes well under a second in Release.
TriMesh make_icosphere(int subdivisions, float radius = 1.0f, Vec3 center = Vec3(0, 0, 0));

// Axis-aligned cube of 8 vertices and 12 triangles (two per side, split along one
// diagonal): closed, chi = 2, outward orientation. `half_size` must be > 0.
TriMesh make_cube(float half_size = 1.0f, Vec3 center = Vec3(0, 0, 0));

// Open grid of cells_x * cells_y squares (each clamped to >= 1) in the z = 0 plane, centred
// at the origin, spanning size_x by size_y, two triangles per cell, normal +z. Has
// (cells_x + 1) * (cells_y + 1) vertices, 2 * cells_x * cells_y faces and
// 2 * (cells_x + cells_y) boundary edges; one boundary loop, chi = 1.
TriMesh make_plane(int cells_x, int cells_y, float size_x, float size_y);

// Torus around the z axis: `major_segments` steps around the ring, `minor_segments` around
// the tube (each clamped to >= 3), ring radius `major_radius`, tube radius `minor_radius`
// (requires major_radius > minor_radius > 0). major * minor vertices, twice as many faces,
// closed genus 1 (chi = 0), outward orientation.
TriMesh make_torus(int major_segments, int minor_segments, float major_radius, float minor_radius);

}  // namespace sculpt::engine
