#include "engine/mesh/surface_quality.h"

#include <algorithm>
#include <array>
#include <cfloat>
#include <cmath>
#include <cstddef>
#include <memory>
#include <utility>
#include <vector>

namespace sculpt::engine {
namespace {

using Vec3d = OpenMesh::Vec3d;

Vec3d to_double(const Vec3& p) { return Vec3d(p[0], p[1], p[2]); }

// --- triangle-triangle test --------------------------------------------------------------
// Every common point of two closed triangles lies on an edge of one of them that meets the
// other (the intersection is convex; its extreme points are on the boundary of one
// triangle), so the test is six segment/triangle tests after a plane-side rejection. A
// segment/triangle test classifies the segment's ends against the triangle's plane (with a
// tolerance, below): both strictly on one side is a miss, both on the plane is a 2D test in
// the plane, an end on the plane is a hit when it lies in the triangle, and ends on either
// side are a line/triangle test by signed volumes.

struct Tri {
  Vec3d p[3];
  Vec3d n;           // (p1 - p0) x (p2 - p0): twice the area, not normalized
  double inv_len;    // 1 / |n|
  double longest2;   // squared length of the longest edge
  double max_coord;  // largest absolute coordinate
  int axis;          // dominant axis of n, dropped by the 2D tests
};

Tri make_tri(const Vec3 q[3]) {
  Tri t;
  for (int i = 0; i < 3; ++i) t.p[i] = to_double(q[i]);
  t.n = OpenMesh::cross(t.p[1] - t.p[0], t.p[2] - t.p[0]);
  const double len = t.n.norm();
  t.inv_len = len > 0.0 ? 1.0 / len : 0.0;
  const double ax = std::fabs(t.n[0]), ay = std::fabs(t.n[1]), az = std::fabs(t.n[2]);
  t.axis = ax >= ay && ax >= az ? 0 : (ay >= az ? 1 : 2);
  t.longest2 = std::max(
      {(t.p[1] - t.p[0]).sqrnorm(), (t.p[2] - t.p[1]).sqrnorm(), (t.p[0] - t.p[2]).sqrnorm()});
  t.max_coord = 0.0;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) t.max_coord = std::max(t.max_coord, std::fabs(t.p[i][k]));
  return t;
}

// The distance below which a point counts as on the other triangle's plane: 1e-6 of the
// pair's longest edge (double rounding is far below it) plus 4 float ulps of the largest
// coordinate (what storing the positions as float can move a point off a plane).
double pair_tolerance(const Tri& a, const Tri& b) {
  return 1e-6 * std::sqrt(std::max(a.longest2, b.longest2)) +
         4.0 * FLT_EPSILON * std::max(a.max_coord, b.max_coord);
}

// Where a point is relative to a triangle's plane: its signed distance, and -1, 0 or +1
// for below, on (within the tolerance) or above.
struct Side {
  double d;
  int s;
};

Side side(const Tri& t, const Vec3d& x, double tol) {
  const double d = OpenMesh::dot(t.n, x - t.p[0]) * t.inv_len;
  return {d, d > tol ? 1 : (d < -tol ? -1 : 0)};
}

// six times the signed volume of (a, b, c, d)
double orient3d(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d) {
  return OpenMesh::dot(a - d, OpenMesh::cross(b - d, c - d));
}

struct P2 {
  double u, v;
};

P2 project(const Vec3d& x, int axis) {
  switch (axis) {
    case 0:
      return {x[1], x[2]};
    case 1:
      return {x[2], x[0]};
    default:
      return {x[0], x[1]};
  }
}

double orient2d(const P2& a, const P2& b, const P2& c) {
  return (b.u - a.u) * (c.v - a.v) - (b.v - a.v) * (c.u - a.u);
}

int sign(double x) { return x > 0.0 ? 1 : (x < 0.0 ? -1 : 0); }

// closed triangle (either orientation); the projection along the dominant axis of the
// normal never makes it degenerate
bool point_in_triangle_2d(const P2& p, const P2& a, const P2& b, const P2& c) {
  const double d1 = orient2d(a, b, p), d2 = orient2d(b, c, p), d3 = orient2d(c, a, p);
  const bool has_neg = d1 < 0.0 || d2 < 0.0 || d3 < 0.0;
  const bool has_pos = d1 > 0.0 || d2 > 0.0 || d3 > 0.0;
  return !(has_neg && has_pos);
}

// r, collinear with p and q, lies between them
bool within(const P2& p, const P2& q, const P2& r) {
  return std::min(p.u, q.u) <= r.u && r.u <= std::max(p.u, q.u) && std::min(p.v, q.v) <= r.v &&
         r.v <= std::max(p.v, q.v);
}

// closed segments pq and rs meet
bool segments_meet_2d(const P2& p, const P2& q, const P2& r, const P2& s) {
  const int o1 = sign(orient2d(p, q, r)), o2 = sign(orient2d(p, q, s));
  const int o3 = sign(orient2d(r, s, p)), o4 = sign(orient2d(r, s, q));
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;
  return (o1 == 0 && within(p, q, r)) || (o2 == 0 && within(p, q, s)) ||
         (o3 == 0 && within(r, s, p)) || (o4 == 0 && within(r, s, q));
}

// segment st, lying in t's plane (within the tolerance), meets t: judged in t's plane
bool segment_meets_triangle_2d(const Vec3d& s, const Vec3d& e, const Tri& t) {
  const P2 ps = project(s, t.axis), pe = project(e, t.axis);
  const P2 a = project(t.p[0], t.axis), b = project(t.p[1], t.axis), c = project(t.p[2], t.axis);
  if (point_in_triangle_2d(ps, a, b, c) || point_in_triangle_2d(pe, a, b, c)) return true;
  return segments_meet_2d(ps, pe, a, b) || segments_meet_2d(ps, pe, b, c) ||
         segments_meet_2d(ps, pe, c, a);
}

// closed triangle t contains point x (on its plane within the tolerance): judged in t's plane
bool point_in_triangle(const Vec3d& x, const Tri& t) {
  return point_in_triangle_2d(project(x, t.axis), project(t.p[0], t.axis), project(t.p[1], t.axis),
                              project(t.p[2], t.axis));
}

// segment se meets closed triangle t; ss and es are where its ends are relative to t's plane.
// note: an end on the plane within the tolerance, the other off it, is judged by where that
// end lies in the plane, never by extending the segment to the plane: a segment nearly
// parallel to the plane would reach it far from where it ends
bool segment_meets_triangle(const Vec3d& s, const Vec3d& e, Side ss, Side es, const Tri& t) {
  if (ss.s == es.s && ss.s != 0) return false;
  if (ss.s == 0 && es.s == 0) return segment_meets_triangle_2d(s, e, t);
  if ((ss.s == 0 && point_in_triangle(s, t)) || (es.s == 0 && point_in_triangle(e, t))) return true;
  if (!((ss.d < 0.0 && es.d > 0.0) || (ss.d > 0.0 && es.d < 0.0))) return false;
  // the segment crosses the plane: its line passes through t iff the three signed volumes
  // with t's edges agree in sign (zero: through an edge or a corner)
  const double o1 = orient3d(s, e, t.p[0], t.p[1]);
  const double o2 = orient3d(s, e, t.p[1], t.p[2]);
  const double o3 = orient3d(s, e, t.p[2], t.p[0]);
  return (o1 >= 0.0 && o2 >= 0.0 && o3 >= 0.0) || (o1 <= 0.0 && o2 <= 0.0 && o3 <= 0.0);
}

bool all_one_side(const Side s[3]) { return s[0].s != 0 && s[0].s == s[1].s && s[1].s == s[2].s; }

bool tris_intersect(const Tri& a, const Tri& b) {
  const double tol = pair_tolerance(a, b);
  Side sb[3], sa[3];
  for (int i = 0; i < 3; ++i) sb[i] = side(a, b.p[i], tol);
  if (all_one_side(sb)) return false;
  for (int i = 0; i < 3; ++i) sa[i] = side(b, a.p[i], tol);
  if (all_one_side(sa)) return false;
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    if (segment_meets_triangle(a.p[i], a.p[j], sa[i], sa[j], b)) return true;
  }
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    if (segment_meets_triangle(b.p[i], b.p[j], sb[i], sb[j], a)) return true;
  }
  return false;
}

// a.p[ia] == b.p[ib]. Their common part is convex and holds the shared vertex v, so it holds
// more than v iff it holds a segment from v, whose far end lies on the edge opposite v of one
// triangle (the chord of a triangle from a corner ends on the opposite edge) and in the
// other: test those two edges, which never pass through v.
bool tris_overlap_beyond_vertex(const Tri& a, int ia, const Tri& b, int ib) {
  const double tol = pair_tolerance(a, b);
  const Vec3d& a1 = a.p[(ia + 1) % 3];
  const Vec3d& a2 = a.p[(ia + 2) % 3];
  if (segment_meets_triangle(a1, a2, side(b, a1, tol), side(b, a2, tol), b)) return true;
  const Vec3d& b1 = b.p[(ib + 1) % 3];
  const Vec3d& b2 = b.p[(ib + 2) % 3];
  return segment_meets_triangle(b1, b2, side(a, b1, tol), side(a, b2, tol), a);
}

// --- faces of the mesh ---------------------------------------------------------------------

struct Box {
  float lo[3], hi[3];
};

bool overlaps(const Box& a, const Box& b) {
  for (int k = 0; k < 3; ++k)
    if (a.lo[k] > b.hi[k] || b.lo[k] > a.hi[k]) return false;
  return true;
}

// The box of a triangle padded by at least its share of the pair tolerance (pair_tolerance
// is at most the sum of the two triangles' shares; the sum of the box's extents bounds the
// longest edge) plus a float ulp of its largest coordinate for the rounding to float: a
// corner that counts as touching the other triangle lies in its padded box.
Box box_of(const Vec3 p[3]) {
  Box b;
  double extents = 0.0, max_coord = 0.0;
  for (int k = 0; k < 3; ++k) {
    b.lo[k] = std::min({p[0][k], p[1][k], p[2][k]});
    b.hi[k] = std::max({p[0][k], p[1][k], p[2][k]});
    extents += double{b.hi[k]} - b.lo[k];
    max_coord = std::max({max_coord, std::fabs(double{b.lo[k]}), std::fabs(double{b.hi[k]})});
  }
  const double pad = 1e-6 * extents + 5.0 * FLT_EPSILON * max_coord + FLT_MIN;
  for (int k = 0; k < 3; ++k) {
    b.lo[k] = static_cast<float>(b.lo[k] - pad);
    b.hi[k] = static_cast<float>(b.hi[k] + pad);
  }
  return b;
}

// The faces of a mesh as the intersection count reads them: vertex indices and whether the
// face takes part (live, finite, area at least min_area).
class FaceTable {
 public:
  FaceTable(const TriMesh& mesh, double min_area)
      : points_(mesh.points()), verts_(mesh.n_faces()), usable_(mesh.n_faces(), 0) {
    const OpenMesh::Attributes::StatusInfo* status = mesh.property(mesh.face_status_pph()).data();
    for (std::size_t i = 0; i < verts_.size(); ++i) {
      if (status[i].deleted()) continue;
      const FaceVertices fv = face_vertices(mesh, FaceHandle(static_cast<int>(i)));
      for (int k = 0; k < 3; ++k) verts_[i][k] = fv.v[k].idx();
      usable_[i] = usable_area(i, min_area);
    }
  }

  std::size_t size() const { return verts_.size(); }
  bool usable(std::size_t f) const { return usable_[f] != 0; }
  const std::array<int, 3>& verts(std::size_t f) const { return verts_[f]; }
  void corners(std::size_t f, Vec3 out[3]) const {
    for (int k = 0; k < 3; ++k) out[k] = points_[verts_[f][k]];
  }
  // the padded box (box_of)
  Box box(std::size_t f) const {
    Vec3 p[3];
    corners(f, p);
    return box_of(p);
  }

  // The number of vertices faces f and g share, and (when it is one) the corner of each
  // that holds it.
  int shared_corners(std::size_t f, std::size_t g, int& corner_f, int& corner_g) const {
    const std::array<int, 3>&vf = verts_[f], &vg = verts_[g];
    int shared = 0;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (vf[i] == vg[j]) {
          ++shared;
          corner_f = i;
          corner_g = j;
        }
    return shared;
  }

  Tri tri(std::size_t f) const {
    Vec3 p[3];
    corners(f, p);
    return make_tri(p);
  }

 private:
  char usable_area(std::size_t f, double min_area) const {
    Vec3 p[3];
    corners(f, p);
    for (int k = 0; k < 3; ++k)
      if (!std::isfinite(p[k][0]) || !std::isfinite(p[k][1]) || !std::isfinite(p[k][2])) return 0;
    const Vec3d a = to_double(p[0]);
    const double area = 0.5 * OpenMesh::cross(to_double(p[1]) - a, to_double(p[2]) - a).norm();
    return area >= min_area ? 1 : 0;
  }

  const Vec3* points_;
  std::vector<std::array<int, 3>> verts_;
  std::vector<char> usable_;
};

// A static bounding-volume tree over face boxes: median split of the box centres along the
// longest axis of their bounds, leaves of at most kLeaf faces. Balanced, so its depth is
// about log2(n / kLeaf) + 1. The split works on 16-byte (centre, face) items; node boxes are
// filled in bottom-up afterwards.
class BoxTree {
 public:
  struct Item {
    float c[3];  // box centre
    int face;
  };

  explicit BoxTree(const FaceTable& table, const std::vector<char>& in_set) {
    std::vector<Item> items;
    items.reserve(static_cast<std::size_t>(std::count(in_set.begin(), in_set.end(), 1)));
    for (std::size_t f = 0; f < table.size(); ++f) {
      if (!in_set[f]) continue;
      const Box b = table.box(f);
      Item it;
      for (int k = 0; k < 3; ++k) it.c[k] = 0.5f * (b.lo[k] + b.hi[k]);
      it.face = static_cast<int>(f);
      items.push_back(it);
    }
    if (items.empty()) return;
    nodes_.reserve(2 * (items.size() / kLeaf + 1));
    nodes_.emplace_back();
    split(0, items, 0, items.size());
    faces_.resize(items.size());
    boxes_.resize(items.size());
    for (std::size_t i = 0; i < items.size(); ++i) {
      faces_[i] = items[i].face;
      boxes_[i] = table.box(static_cast<std::size_t>(items[i].face));
    }
    fit(0);
  }

  BoxTree() = default;

  // Rebuilds the tree over `faces` with their boxes (`boxes[i]` of `faces[i]`; face indices
  // distinct), reusing the storage; `items` is scratch.
  void build(const std::vector<int>& faces, const std::vector<Box>& boxes,
             std::vector<Item>& items) {
    nodes_.clear();
    faces_.clear();
    boxes_.clear();
    items.clear();
    for (std::size_t i = 0; i < faces.size(); ++i) {
      Item it;
      for (int k = 0; k < 3; ++k) it.c[k] = 0.5f * (boxes[i].lo[k] + boxes[i].hi[k]);
      it.face = static_cast<int>(i);  // note: the position; ties fall to it, i.e. input order
      items.push_back(it);
    }
    if (items.empty()) return;
    nodes_.emplace_back();
    split(0, items, 0, items.size());
    faces_.resize(items.size());
    boxes_.resize(items.size());
    for (std::size_t i = 0; i < items.size(); ++i) {
      const auto at = static_cast<std::size_t>(items[i].face);
      faces_[i] = faces[at];
      boxes_[i] = boxes[at];
    }
    fit(0);
  }

  // Calls visit(face) for every face whose box meets `q` (closed boxes).
  template <class Visit>
  void query(const Box& q, Visit&& visit) const {
    if (nodes_.empty()) return;
    int stack[128];  // note: the tree is balanced; 2^64 faces would not fill this
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& n = nodes_[static_cast<std::size_t>(stack[--top])];
      if (!overlaps(n.box, q)) continue;
      if (n.count > 0) {
        for (int i = n.first; i < n.first + n.count; ++i)
          if (overlaps(boxes_[static_cast<std::size_t>(i)], q))
            visit(static_cast<std::size_t>(faces_[static_cast<std::size_t>(i)]));
      } else {
        stack[top++] = n.first + 1;
        stack[top++] = n.first;
      }
    }
  }

 private:
  static constexpr std::size_t kLeaf = 8;
  struct Node {
    Box box;
    int first = 0;  // leaf: first face; inner: left child (the right one follows it)
    int count = 0;  // faces of a leaf; 0 for an inner node
  };

  void split(std::size_t node, std::vector<Item>& items, std::size_t begin, std::size_t end) {
    if (end - begin <= kLeaf) {
      nodes_[node].first = static_cast<int>(begin);
      nodes_[node].count = static_cast<int>(end - begin);
      return;
    }
    float lo[3], hi[3];
    for (int k = 0; k < 3; ++k) lo[k] = hi[k] = items[begin].c[k];
    for (std::size_t i = begin + 1; i < end; ++i) {
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], items[i].c[k]);
        hi[k] = std::max(hi[k], items[i].c[k]);
      }
    }
    int axis = 0;
    for (int k = 1; k < 3; ++k)
      if (hi[k] - lo[k] > hi[axis] - lo[axis]) axis = k;
    const std::size_t mid = begin + (end - begin) / 2;
    // note: ties broken by face index, so the tree does not depend on the input order
    std::nth_element(items.begin() + static_cast<std::ptrdiff_t>(begin),
                     items.begin() + static_cast<std::ptrdiff_t>(mid),
                     items.begin() + static_cast<std::ptrdiff_t>(end),
                     [axis](const Item& x, const Item& y) {
                       return x.c[axis] < y.c[axis] || (x.c[axis] == y.c[axis] && x.face < y.face);
                     });
    const std::size_t left = nodes_.size();
    nodes_[node].first = static_cast<int>(left);
    nodes_[node].count = 0;
    nodes_.emplace_back();
    nodes_.emplace_back();
    split(left, items, begin, mid);
    split(left + 1, items, mid, end);
  }

  // the boxes of `node` and below, from the face boxes up
  void fit(std::size_t node) {
    Node& n = nodes_[node];
    if (n.count > 0) {
      Box box = boxes_[static_cast<std::size_t>(n.first)];
      for (int i = n.first + 1; i < n.first + n.count; ++i)
        merge(box, boxes_[static_cast<std::size_t>(i)]);
      n.box = box;
      return;
    }
    const auto left = static_cast<std::size_t>(n.first);
    fit(left);
    fit(left + 1);
    Box box = nodes_[left].box;
    merge(box, nodes_[left + 1].box);
    nodes_[node].box = box;
  }

  static void merge(Box& a, const Box& b) {
    for (int k = 0; k < 3; ++k) {
      a.lo[k] = std::min(a.lo[k], b.lo[k]);
      a.hi[k] = std::max(a.hi[k], b.hi[k]);
    }
  }

  std::vector<Node> nodes_;
  std::vector<int> faces_;  // leaf order
  std::vector<Box> boxes_;  // leaf order
};

// 1 for each live face in `faces` (null: each live face), 0 otherwise
std::vector<char> face_set(const TriMesh& mesh, const std::vector<FaceHandle>* faces) {
  const OpenMesh::Attributes::StatusInfo* status = mesh.property(mesh.face_status_pph()).data();
  const std::size_t nf = mesh.n_faces();
  std::vector<char> in_set(nf, 0);
  if (faces == nullptr) {
    for (std::size_t i = 0; i < nf; ++i) in_set[i] = status[i].deleted() ? 0 : 1;
  } else {
    for (const FaceHandle f : *faces) {
      if (f.idx() < 0 || static_cast<std::size_t>(f.idx()) >= nf) continue;
      const auto i = static_cast<std::size_t>(f.idx());
      if (!status[i].deleted()) in_set[i] = 1;
    }
  }
  return in_set;
}

}  // namespace

bool triangles_intersect(const Vec3 a[3], const Vec3 b[3]) {
  return tris_intersect(make_tri(a), make_tri(b));
}

bool triangles_overlap_beyond_shared_vertex(const Vec3 a[3], int ia, const Vec3 b[3], int ib) {
  return tris_overlap_beyond_vertex(make_tri(a), ia, make_tri(b), ib);
}

bool faces_intersect(const TriMesh& mesh, FaceHandle f, FaceHandle g, double min_area) {
  const int nf = static_cast<int>(mesh.n_faces());
  if (f == g || f.idx() < 0 || g.idx() < 0 || f.idx() >= nf || g.idx() >= nf) return false;
  if (mesh.status(f).deleted() || mesh.status(g).deleted()) return false;
  // note: a table of two faces would cost a pass over the mesh; build the pair by hand
  const FacePoints qf = face_points(mesh, f), qg = face_points(mesh, g);
  if (!overlaps(box_of(qf.p), box_of(qg.p))) return false;
  return faces_intersect_at(
      mesh, f, g, [&](VertexHandle v) { return mesh.point(v); }, min_area);
}

// note: the tree holds positions in these arrays, whose triangles are built once
struct PairScratch::Buffers {
  BoxTree tree;
  std::vector<int> slots;
  std::vector<Box> boxes;
  std::vector<BoxTree::Item> items;
  std::vector<FaceHandle> faces;
  std::vector<std::array<int, 3>> verts;
  std::vector<Tri> tris;
  std::vector<char> in_a;
};

PairScratch::PairScratch() = default;
PairScratch::~PairScratch() = default;
PairScratch::PairScratch(PairScratch&&) noexcept = default;
PairScratch& PairScratch::operator=(PairScratch&&) noexcept = default;

void intersecting_pairs_between(const TriMesh& mesh, const std::vector<FaceHandle>& a,
                                const std::vector<FaceHandle>& b, PairScratch& scratch,
                                std::vector<std::pair<FaceHandle, FaceHandle>>& out,
                                double min_area) {
  if (!scratch.buffers_) scratch.buffers_ = std::make_unique<PairScratch::Buffers>();
  PairScratch::Buffers& sc = *scratch.buffers_;
  sc.slots.clear();
  sc.boxes.clear();
  sc.faces.clear();
  sc.verts.clear();
  sc.tris.clear();
  sc.in_a.clear();
  const int nf = static_cast<int>(mesh.n_faces());
  const bool a_sorted = std::is_sorted(a.begin(), a.end());
  // the face's corners and vertex indices, when it is live and usable (finite, min_area)
  const auto load = [&](FaceHandle f, Vec3 p[3], std::array<int, 3>& vi) {
    if (f.idx() < 0 || f.idx() >= nf || mesh.status(f).deleted()) return false;
    const FaceVertices fv = face_vertices(mesh, f);
    for (int k = 0; k < 3; ++k) {
      vi[k] = fv.v[k].idx();
      p[k] = mesh.point(fv.v[k]);
      if (!std::isfinite(p[k][0]) || !std::isfinite(p[k][1]) || !std::isfinite(p[k][2]))
        return false;
    }
    const Vec3d o = to_double(p[0]);
    return 0.5 * OpenMesh::cross(to_double(p[1]) - o, to_double(p[2]) - o).norm() >= min_area;
  };
  for (const FaceHandle g : b) {
    Vec3 p[3];
    std::array<int, 3> vi;
    if (!load(g, p, vi)) continue;
    sc.slots.push_back(static_cast<int>(sc.faces.size()));
    sc.boxes.push_back(box_of(p));
    sc.faces.push_back(g);
    sc.verts.push_back(vi);
    sc.tris.push_back(make_tri(p));
    sc.in_a.push_back(a_sorted && std::binary_search(a.begin(), a.end(), g) ? 1 : 0);
  }
  sc.tree.build(sc.slots, sc.boxes, sc.items);
  FaceHandle previous;
  for (const FaceHandle f : a) {
    if (a_sorted && f == previous) continue;
    previous = f;
    Vec3 p[3];
    std::array<int, 3> vf;
    if (!load(f, p, vf)) continue;
    const Tri tf = make_tri(p);
    sc.tree.query(box_of(p), [&](std::size_t slot) {
      const FaceHandle g = sc.faces[slot];
      // note: a pair with both faces in `a` is tested from its lower face only
      if (g == f || (sc.in_a[slot] && g < f)) return;
      const std::array<int, 3>& vg = sc.verts[slot];
      int shared = 0, cf = -1, cg = -1;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          if (vf[i] == vg[j]) {
            ++shared;
            cf = i;
            cg = j;
          }
      if (shared >= 2) return;
      const Tri& tg = sc.tris[slot];
      if (shared == 1 ? tris_overlap_beyond_vertex(tf, cf, tg, cg) : tris_intersect(tf, tg))
        out.emplace_back(f, g);
    });
  }
}

std::size_t count_intersecting_pairs(const TriMesh& mesh, const std::vector<FaceHandle>* faces,
                                     double min_area,
                                     std::vector<std::pair<FaceHandle, FaceHandle>>* pairs,
                                     std::size_t max_listed) {
  const FaceTable table(mesh, min_area);
  std::vector<char> in_set = face_set(mesh, faces);
  for (std::size_t f = 0; f < in_set.size(); ++f)
    if (!table.usable(f)) in_set[f] = 0;
  const BoxTree tree(table, in_set);
  std::size_t count = 0, listed = 0;
  // every usable face g meets the set's tree; a pair with both faces in the set is seen
  // from both and counted from its lower face, one with only f in the set only from g
  for (std::size_t g = 0; g < table.size(); ++g) {
    if (!table.usable(g)) continue;
    const bool g_in_set = in_set[g] != 0;
    Tri tg;
    bool have_tg = false;  // note: g's triangle is built once, for its first candidate
    tree.query(table.box(g), [&](std::size_t f) {
      if (f == g || (g_in_set && f < g)) return;
      int cg = -1, cf = -1;
      const int shared = table.shared_corners(g, f, cg, cf);
      if (shared >= 2) return;  // an edge (or a duplicate face): touching by construction
      if (!have_tg) {
        tg = table.tri(g);
        have_tg = true;
      }
      const Tri tf = table.tri(f);
      if (shared == 1 ? !tris_overlap_beyond_vertex(tg, cg, tf, cf) : !tris_intersect(tg, tf))
        return;
      ++count;
      if (pairs != nullptr && listed < max_listed) {
        ++listed;
        pairs->emplace_back(FaceHandle(static_cast<int>(std::min(f, g))),
                            FaceHandle(static_cast<int>(std::max(f, g))));
      }
    });
  }
  return count;
}

SurfaceReport measure_surface(const TriMesh& mesh, const std::vector<FaceHandle>* faces,
                              const SurfaceOptions& opts) {
  SurfaceReport r;
  const std::vector<char> in_set = face_set(mesh, faces);
  const OpenMesh::Attributes::StatusInfo* status = mesh.property(mesh.face_status_pph()).data();
  const Vec3* points = mesh.points();
  const int nf = static_cast<int>(mesh.n_faces());
  // unit normal of a live face in double; false when it is degenerate or not finite
  const auto unit_normal = [&](FaceHandle f, Vec3d& n) {
    const FaceVertices fv = face_vertices(mesh, f);
    const Vec3d a = to_double(points[fv.v[0].idx()]);
    const Vec3d c =
        OpenMesh::cross(to_double(points[fv.v[1].idx()]) - a, to_double(points[fv.v[2].idx()]) - a);
    const double len = c.norm();
    if (!std::isfinite(len) || !(0.5 * len >= opts.min_area)) return false;
    n = c / len;
    return true;
  };
  BendTally tally;
  for (int i = 0; i < nf; ++i) {
    if (!in_set[static_cast<std::size_t>(i)]) continue;
    const FaceHandle f(i);
    Vec3d nf_unit;
    if (!unit_normal(f, nf_unit)) {
      ++r.degenerate_faces;
      continue;
    }
    for (const HalfedgeHandle h : face_halfedges(mesh, f)) {
      const FaceHandle g = mesh.face_handle(mesh.opposite_halfedge_handle(h));
      if (!g.is_valid() || g.idx() >= nf || status[g.idx()].deleted()) continue;  // boundary
      // note: an edge with both faces in the set is counted from its lower face
      if (in_set[static_cast<std::size_t>(g.idx())] && g.idx() < i) continue;
      Vec3d ng_unit;
      if (!unit_normal(g, ng_unit)) continue;
      tally.add(OpenMesh::dot(nf_unit, ng_unit));
    }
  }
  r.interior_edges = tally.edges;
  r.bends_over_30 = tally.over_30;
  r.bends_over_60 = tally.over_60;
  r.bends_over_90 = tally.over_90;
  r.max_bend_deg = tally.edges > 0 ? tally.max_bend_deg() : 0.0;
  if (opts.check_intersections) {
    r.intersecting_pairs = count_intersecting_pairs(mesh, faces, opts.min_area);
    r.intersections_checked = true;
  }
  return r;
}

}  // namespace sculpt::engine
