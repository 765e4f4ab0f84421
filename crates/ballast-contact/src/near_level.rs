//! Near level of collision detection: the sensitivity cells of Agapov, Pogorelov & Bidulya.
//!
//! The sensitivity cell of edge `j` (from vertex `v_j` to `v_{j+1}`, unit direction `e_j`) of a
//! counter-clockwise polygon is bounded by the edge, the parallel line at the depth of
//! sensitivity `d` inside, and the inner bisectors `b_j`, `b_{j+1}` of the two neighbouring
//! angles. A point `r` of the other polygon is tested with the paper's oriented distances
//!
//! ```text
//! d_e      =  (e_j     x (r - v_j    ))_z     depth below the edge line, > 0 inside
//! d_b      =  (b_j     x (r - v_j    ))_z     <= 0 on the cell's side of b_j
//! d_b_next = -(b_{j+1} x (r - v_{j+1}))_z     <  0 on the cell's side of b_{j+1}
//! ```
//!
//! and lies in the cell when `-margin < d_e <= d`, `d_b <= 0` and `d_b_next < 0`. The start
//! bisector is inclusive and the end bisector exclusive, so a point exactly on a bisector belongs
//! to exactly one of the two cells that share it. When the two bisectors of a short edge cross
//! before depth `d`, the same three conditions describe a triangle; no special case is needed.
//! `margin >= 0` lets a step pick up vertices just outside the edge as zero-force elements.
//!
//! Which edge a vertex bears on (the support rule, docs/near-level.md): a vertex can bear on
//! an edge when neither of its own two edges runs deeper below that edge's line
//! ([`VertexCorner::supports`]). A vertex takes the paper's cell, unless it cannot bear on its
//! edge and lies on that cell's line (a corner entering a face exactly on the line of the
//! neighbouring edge: two boxes meeting face to face) or is the corner of a face entered square
//! to it and pressed flat against the neighbouring edge; it then takes an edge it can bear on
//! whose strip (over the edge, down to `d`) holds it ([`classify_vertex`]). Without the rule the
//! bodies pass through each other.
//!
//! In a non-convex polygon thinner than `2 d` the cells of opposite edges can overlap; a vertex
//! then takes only its shallowest cell (at most one contact per vertex per polygon). A vertex that
//! is inside the other polygon but in none of its cells has gone deeper than `d`: it creates no
//! contact and is counted, since the dynamics treat it as a fault.

use crate::ElementKey;
use ballast_geom::{Polygon, Pose, Vec2, cross};

/// Which body of a detected pair owns the penetrating vertex.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum VertexOwner {
    /// The vertex belongs to the first body of the pair and the edge to the second.
    First,
    /// The vertex belongs to the second body and the edge to the first.
    Second,
}

/// Shape of the cells: depth of sensitivity and outward margin, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellParams {
    /// Depth of sensitivity `d` (> 0): deeper vertices create no contact.
    pub depth: f64,
    /// Outward margin (>= 0): vertices up to this far outside the edge are reported with a
    /// negative depth, for zero-force contact elements that are ready before impact.
    pub margin: f64,
}

impl CellParams {
    /// Cells of depth `depth` without outward margin, as in the paper.
    pub fn with_depth(depth: f64) -> Self {
        Self { depth, margin: 0.0 }
    }

    /// Distance within which a point counts as on an edge line for the support rule, m
    /// ([`BOUNDARY_TOLERANCE`] of the depth): round-off of the rigid transforms.
    #[inline]
    fn on_the_line(&self) -> f64 {
        BOUNDARY_TOLERANCE * self.depth
    }
}

/// One vertex inside one sensitivity cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VertexEdgeContact {
    /// Which body owns the vertex; the other owns the edge.
    pub owner: VertexOwner,
    /// Index of the vertex in its polygon.
    pub vertex: u32,
    /// Index of the edge (from vertex `edge` to `edge + 1`) in the other polygon.
    pub edge: u32,
    /// Penetration depth `d_e`, m: positive inside, in `(-margin, d]`.
    pub depth: f64,
    /// Outward unit normal of the edge, world frame: the direction that pushes the vertex out.
    pub normal: Vec2,
    /// World position of the vertex, m.
    pub position: Vec2,
}

impl VertexEdgeContact {
    /// The element key of this contact found between bodies `first` and `second` (in the order
    /// the pair was tested).
    pub fn key(&self, first: u32, second: u32) -> crate::ElementKey {
        let (vertex_body, edge_body) = match self.owner {
            VertexOwner::First => (first, second),
            VertexOwner::Second => (second, first),
        };
        crate::ElementKey::new(vertex_body, self.vertex, edge_body, self.edge)
    }
}

/// Where a point stands with respect to the cells of one polygon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CellHit {
    /// In the cell of `edge`, at depth `depth` (the shallowest such cell).
    Cell {
        /// The edge.
        edge: usize,
        /// Its `d_e`.
        depth: f64,
    },
    /// Inside the polygon but deeper than `d` below every edge whose bisector wedge holds it.
    Deep,
    /// Outside every cell and not inside the polygon.
    Outside,
}

/// Classifies `point`, given in the polygon's own frame, against the polygon's cells: the
/// paper's rule for a bare point. A vertex of another polygon is classified by
/// [`classify_vertex`], which also knows the corner the vertex sits on.
pub fn classify_point(polygon: &Polygon, point: Vec2, cell: CellParams) -> CellHit {
    paper_cell(polygon, point, cell).hit
}

/// The paper's classification of a point, and whether the point is near enough to the polygon
/// (within the margin of every edge line of a convex polygon, within the grown bounding circle
/// of any) that an edge's band could hold it.
#[derive(Debug, Clone, Copy)]
struct PaperCell {
    hit: CellHit,
    near: bool,
}

impl PaperCell {
    fn far() -> Self {
        Self {
            hit: CellHit::Outside,
            near: false,
        }
    }

    fn near(hit: CellHit) -> Self {
        Self { hit, near: true }
    }
}

#[inline(always)]
fn paper_cell(polygon: &Polygon, point: Vec2, cell: CellParams) -> PaperCell {
    if point.distance_squared(polygon.centroid()) > (polygon.bounding_radius() + cell.margin).powi(2) {
        return PaperCell::far();
    }
    if polygon.is_convex() && polygon.len() <= CONVEX_FAST_PATH_VERTICES {
        classify_convex(polygon, point, cell)
    } else {
        paper_cell_general(polygon, point, cell)
    }
}

/// [`paper_cell`] for a non-convex polygon or a convex one of many vertices.
#[inline(never)]
fn paper_cell_general(polygon: &Polygon, point: Vec2, cell: CellParams) -> PaperCell {
    let n = polygon.len();
    let vertices = polygon.vertices();
    let directions = polygon.edge_directions();
    let bisectors = polygon.bisectors();
    let convex = polygon.is_convex();
    let mut best: Option<(usize, f64)> = None;
    let mut inside_every_edge = true;
    // Whether the point is inside the polygon, computed at most once and only when needed.
    let mut inside: Option<bool> = None;
    let mut is_inside = || *inside.get_or_insert_with(|| polygon.contains_point(point));
    for j in 0..n {
        let k = if j + 1 == n { 0 } else { j + 1 };
        let rel = point - vertices[j];
        let d_e = cross(directions[j], rel);
        inside_every_edge &= d_e > 0.0;
        if d_e <= -cell.margin {
            // Outside one edge line of a convex polygon by the margin: on a cell's side of its
            // bisectors a point is never further outside a neighbouring line than outside its
            // own, so no cell can hold it.
            if convex {
                // Exactly on a line without margin, the point may still be inside the polygon
                // (on the line of one edge, over the span of another).
                return if d_e < -cell.margin - cell.on_the_line() {
                    PaperCell::far()
                } else {
                    PaperCell::near(CellHit::Outside)
                };
            }
            continue;
        }
        if d_e > cell.depth {
            continue;
        }
        let d_b = cross(bisectors[j], rel);
        let d_b_next = -cross(bisectors[k], point - vertices[k]);
        // A point outside a non-convex polygon is held only by the margin band of its own edge
        // (d_e <= 0): the three distances alone would also put a point beyond the far side of a
        // part thinner than d into the cell of the near edge, a contact without touching whose
        // normal pushes it into the stone (docs/near-level.md). A convex polygon needs no test:
        // the early return above leaves no such point.
        if d_b <= 0.0
            && d_b_next < 0.0
            && best.is_none_or(|(_, d)| d_e < d)
            && (convex || d_e <= 0.0 || is_inside())
        {
            best = Some((j, d_e));
        }
    }
    PaperCell::near(match best {
        Some((edge, depth)) => CellHit::Cell { edge, depth },
        // A convex polygon contains exactly the points inside every edge line: no crossing test.
        None if convex && !inside_every_edge => CellHit::Outside,
        // Inside but in no cell: deeper than d, unless the point lies on the boundary itself
        // (d_e = 0 exactly, where the crossing rule may call it inside).
        None if is_inside() && distance_to_boundary(polygon, point) > cell.depth => CellHit::Deep,
        None => CellHit::Outside,
    })
}

/// Largest convex polygon classified by [`classify_convex`] (its depths fit on the stack).
const CONVEX_FAST_PATH_VERTICES: usize = 16;

/// [`classify_point`] for a convex polygon of at most [`CONVEX_FAST_PATH_VERTICES`] vertices,
/// with the same result: all edge depths first in one branch-free pass (a point outside one edge
/// line by the margin is outside every cell), then the bisector tests only for the edges whose
/// depth is within the cell's range.
#[inline(always)]
fn classify_convex(polygon: &Polygon, point: Vec2, cell: CellParams) -> PaperCell {
    let n = polygon.len();
    let vertices = polygon.vertices();
    let directions = polygon.edge_directions();
    let bisectors = polygon.bisectors();
    let mut depths = [0.0f64; CONVEX_FAST_PATH_VERTICES];
    // The three tests below need only the smallest depth.
    let mut shallowest = f64::INFINITY;
    for j in 0..n {
        let d_e = cross(directions[j], point - vertices[j]);
        depths[j] = d_e;
        // Not f64::min, whose NaN rule costs a blend per edge: a NaN point is caught upstream.
        if d_e < shallowest {
            shallowest = d_e;
        }
    }
    let outside = shallowest <= -cell.margin;
    let beyond = shallowest < -cell.margin - cell.on_the_line();
    let inside_every_edge = shallowest > 0.0;
    if outside {
        // Exactly on a line without margin, the point may still be inside the polygon (on the
        // line of one edge, over the span of another): near, for the support rule.
        return if beyond {
            PaperCell::far()
        } else {
            PaperCell::near(CellHit::Outside)
        };
    }
    let mut best: Option<(usize, f64)> = None;
    for (j, &d_e) in depths[..n].iter().enumerate() {
        if d_e > cell.depth {
            continue;
        }
        let k = if j + 1 == n { 0 } else { j + 1 };
        let d_b = cross(bisectors[j], point - vertices[j]);
        let d_b_next = -cross(bisectors[k], point - vertices[k]);
        if d_b <= 0.0 && d_b_next < 0.0 && best.is_none_or(|(_, d)| d_e < d) {
            best = Some((j, d_e));
        }
    }
    PaperCell::near(match best {
        Some((edge, depth)) => CellHit::Cell { edge, depth },
        None if !inside_every_edge => CellHit::Outside,
        None if polygon.contains_point(point) && distance_to_boundary(polygon, point) > cell.depth => {
            CellHit::Deep
        }
        None => CellHit::Outside,
    })
}

/// The corner of the vertex's own polygon at a penetrating vertex: the unit directions of the
/// edge that ends at the vertex and of the edge that starts there, in the vertex's own frame,
/// with the rotation from the frame of the polygon whose cells are tested into it (one rotation
/// per test instead of two per corner).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VertexCorner {
    /// Direction of the edge from the previous vertex to this one (vertex frame).
    incoming: Vec2,
    /// Direction of the edge from this vertex to the next one (vertex frame).
    outgoing: Vec2,
    /// The rotation from the edge polygon's frame into the vertex's (a unit complex number).
    into_vertex_frame: Vec2,
}

impl VertexCorner {
    /// The corner at vertex `i` of `polygon`, whose frame `rotation` (a unit complex number)
    /// turns into the frame of the other polygon.
    #[inline]
    pub fn of(polygon: &Polygon, i: usize, rotation: Vec2) -> Self {
        let directions = polygon.edge_directions();
        let previous = if i == 0 { directions.len() - 1 } else { i - 1 };
        Self {
            incoming: directions[previous],
            outgoing: directions[i],
            into_vertex_frame: Vec2::new(rotation.x, -rotation.y),
        }
    }

    /// Whether the vertex can bear on an edge of direction `edge_direction` (the other
    /// polygon's frame): neither of its own edges leaves it deeper below that edge's line (by
    /// more than [`SUPPORT_TOLERANCE`] per metre along the edge), so that the vertex is the point
    /// of its polygon that reaches furthest through the edge, the support point in the inward
    /// normal's direction (docs/near-level.md, "Support rule").
    #[inline]
    pub fn supports(&self, edge_direction: Vec2) -> bool {
        self.deeper_run(edge_direction) <= SUPPORT_TOLERANCE
    }

    /// Whether one of the vertex's own edges lies along a line of direction `edge_direction`
    /// (the other polygon's frame), within [`FACE_ALONG_TOLERANCE`]: the vertex is a corner of
    /// a face pressed flat against that line.
    #[inline]
    pub fn lies_along(&self, edge_direction: Vec2) -> bool {
        let inward = self.inward_normal(edge_direction);
        self.outgoing
            .dot(inward)
            .abs()
            .min(self.incoming.dot(inward).abs())
            <= FACE_ALONG_TOLERANCE
    }

    /// How steeply the vertex's own edges run deeper below a line of direction
    /// `edge_direction` (the other polygon's frame): the larger of the sines of their angles
    /// below it (negative when both rise out of it).
    #[inline]
    pub fn deeper_run(&self, edge_direction: Vec2) -> f64 {
        let inward = self.inward_normal(edge_direction);
        self.outgoing.dot(inward).max(-self.incoming.dot(inward))
    }

    /// The inward normal `u = (-e.y, e.x)` of a line of direction `e` (the other polygon's
    /// frame; `d_e = cross(e, r) = r . u`), turned into the vertex's frame.
    #[inline]
    fn inward_normal(&self, edge_direction: Vec2) -> Vec2 {
        self.into_vertex_frame
            .rotate(Vec2::new(-edge_direction.y, edge_direction.x))
    }
}

/// How far from parallel (the sine of the angle, about 1.1 degrees) a vertex's own edge may be
/// to a face for the vertex to count as a corner of a face pressed flat against it
/// ([`VertexCorner::lies_along`]): a vertex takes the neighbouring face of its cell's edge only
/// then ([`entered_face`]), so that its depth across that face is the faces' overlap.
pub const FACE_ALONG_TOLERANCE: f64 = 0.02;

/// How far a vertex's own edge may run deeper below an edge line, per metre along it, with the
/// vertex still counted as bearing on that edge (the sine of about 5.7 degrees): faces within
/// that angle of parallel bear at both of their corners, as face-to-face contact needs.
pub const SUPPORT_TOLERANCE: f64 = 0.1;

/// Classifies vertex `point` of another polygon, given in `polygon`'s own frame with its
/// `corner`, against `polygon`'s cells (docs/near-level.md, "Support rule"): the paper's cell ([`classify_point`]), unless the vertex cannot bear on its
/// edge and either the cell's depth is zero (the vertex on its line, within the round-off
/// allowance), when it takes the shallowest edge it can bear on whose band holds it (a depth
/// `-margin < d_e <= d`, in the polygon when `d_e > 0`, over the edge's span
/// `0 <= (r - v_j) . e_j <= L_j` or in its paper cell), or it is a face entered square to the
/// cell's edge ([`entered_face`]). Otherwise the paper's answer (a cell, deep or outside) stands.
pub fn classify_vertex(polygon: &Polygon, point: Vec2, corner: &VertexCorner, cell: CellParams) -> CellHit {
    classify(polygon, point, || *corner, cell)
}

/// The support rule ([`classify_vertex`]). `corner` is computed only where it is needed: a
/// candidate vertex far from every cell needs none.
#[inline(always)]
fn classify(
    polygon: &Polygon,
    point: Vec2,
    corner: impl FnOnce() -> VertexCorner,
    cell: CellParams,
) -> CellHit {
    let paper = paper_cell(polygon, point, cell);
    if !paper.near {
        return paper.hit;
    }
    let corner = corner();
    if let CellHit::Cell { edge, .. } = paper.hit
        && corner.supports(polygon.edge_direction(edge))
    {
        return paper.hit;
    }
    support_rule(polygon, point, &corner, cell, paper.hit)
}

/// [`classify`] past its common case (a vertex that can bear on its paper cell's edge), given the
/// paper's answer `paper`.
#[inline(never)]
fn support_rule(
    polygon: &Polygon,
    point: Vec2,
    corner: &VertexCorner,
    cell: CellParams,
    paper: CellHit,
) -> CellHit {
    if let CellHit::Cell { edge, depth } = paper {
        let on_the_line = cell.on_the_line();
        if depth > on_the_line {
            // Past the line: only a face entered square to the cell's edge bears on the
            // neighbouring face instead.
            return entered_face(polygon, point, corner, cell, edge)
                .map_or(paper, |(edge, depth)| CellHit::Cell { edge, depth });
        }
        if depth < -on_the_line {
            // In the margin, outside: nothing to bear on yet.
            return paper;
        }
    }
    match supported_cell(polygon, point, corner, cell) {
        Some((edge, depth)) => CellHit::Cell { edge, depth },
        None => paper,
    }
}

/// The shallowest edge of `polygon` that `corner` can bear on and whose band holds `point`
/// ([`classify_vertex`]), with its depth.
fn supported_cell(
    polygon: &Polygon,
    point: Vec2,
    corner: &VertexCorner,
    cell: CellParams,
) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for (j, &direction) in polygon.edge_directions().iter().enumerate() {
        let d_e = cross(direction, point - polygon.vertex(j));
        if in_depth_band(d_e, cell)
            && best.is_none_or(|(_, d)| d_e < d)
            && corner.supports(direction)
            && over_edge(polygon, point, j, cell)
        {
            best = Some((j, d_e));
        }
    }
    let (edge, depth) = best?;
    (depth <= 0.0 || in_material(polygon, point, cell)).then_some((edge, depth))
}

/// The neighbour of edge `cell_edge` that a vertex in `cell_edge`'s paper cell bears on as a face
/// entered square to `cell_edge` ([`entered_square`]) and pressed flat against the
/// neighbour ([`VertexCorner::lies_along`]), when that neighbour's band holds it, with its depth
/// (the shallower of the two neighbours).
fn entered_face(
    polygon: &Polygon,
    point: Vec2,
    corner: &VertexCorner,
    cell: CellParams,
    cell_edge: usize,
) -> Option<(usize, f64)> {
    let n = polygon.len();
    [(cell_edge + n - 1) % n, (cell_edge + 1) % n]
        .into_iter()
        .filter(|&face| {
            let along = polygon.edge_direction(face);
            entered_square(polygon, corner, face, cell_edge)
                && corner.supports(along)
                && corner.lies_along(along)
        })
        .filter_map(|face| band_depth(polygon, point, face, cell).map(|depth| (face, depth)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// The depth of `point` below edge `edge` of `polygon` when the edge's band holds it (the
/// depth band, over the edge, in the material below the edge line).
fn band_depth(polygon: &Polygon, point: Vec2, edge: usize, cell: CellParams) -> Option<f64> {
    let d_e = cross(polygon.edge_direction(edge), point - polygon.vertex(edge));
    (in_depth_band(d_e, cell)
        && over_edge(polygon, point, edge, cell)
        && (d_e <= 0.0 || in_material(polygon, point, cell)))
    .then_some(d_e)
}

/// Whether depth `d_e` is in a band's range, `-margin < d_e <= d` (on the line within the
/// round-off allowance counts as inside the margin).
#[inline]
fn in_depth_band(d_e: f64, cell: CellParams) -> bool {
    d_e > -cell.margin - cell.on_the_line() && d_e <= cell.depth
}

/// Whether `point` lies over edge `j` of `polygon`: over its span, `0 <= (r - v_j) . e_j <= L_j`
/// (within the round-off allowance: a corner of a face that meets this one exactly lies over
/// its end), or between the bisectors of its paper cell (which reach past the span at a reflex
/// vertex).
fn over_edge(polygon: &Polygon, point: Vec2, j: usize, cell: CellParams) -> bool {
    let k = if j + 1 == polygon.len() { 0 } else { j + 1 };
    let rel = point - polygon.vertex(j);
    let along = polygon.edge_direction(j).dot(rel);
    (-cell.on_the_line()..=polygon.edge_length(j) + cell.on_the_line()).contains(&along)
        || (cross(polygon.bisector(j), rel) <= 0.0
            && -cross(polygon.bisector(k), point - polygon.vertex(k)) < 0.0)
}

/// Whether `point` is in `polygon`, its boundary included (within the round-off allowance of a
/// line: a vertex of a face that meets another exactly lies on the line of the neighbouring
/// edge). Below an edge line a band holds only such points: beyond the far side of a part
/// thinner than d a contact would be one without touching.
fn in_material(polygon: &Polygon, point: Vec2, cell: CellParams) -> bool {
    let on_the_line = cell.on_the_line();
    if polygon.is_convex() {
        let directions = polygon.edge_directions();
        (0..polygon.len()).all(|j| cross(directions[j], point - polygon.vertex(j)) >= -on_the_line)
    } else {
        polygon.contains_point(point) || distance_to_boundary(polygon, point) <= on_the_line
    }
}

/// How steeply (the sine of the angle, 72 degrees) a vertex's own edge must run deeper below its
/// paper cell's edge for the vertex to count as the corner of a face entered square to that edge
/// ([`entered_square`]). Below it the paper's cell stands; the narrower the exceptions, the
/// fewer changes of edge at unequal depths, which add or take elastic energy (the validation's
/// elastic box measures it).
const FACE_ENTRY_RUN: f64 = 0.95;

/// Whether a vertex in the paper's cell of edge `cell_edge` is the corner of a face entered
/// square to it across the neighbouring edge `face` (docs/near-level.md, "Support rule"): the
/// corner between the two edges is not acute and one of the vertex's own edges runs steeply
/// deeper below `cell_edge`, so that the vertex came in through `face` and, moving on into the
/// stone, never goes deeper below `cell_edge`.
fn entered_square(polygon: &Polygon, corner: &VertexCorner, face: usize, cell_edge: usize) -> bool {
    let (e_face, e_cell) = (polygon.edge_direction(face), polygon.edge_direction(cell_edge));
    let n = polygon.len();
    let neighbours = cell_edge == (face + 1) % n || face == (cell_edge + 1) % n;
    // At a corner of interior angle alpha between consecutive edges, e_face . e_cell = -cos alpha.
    neighbours && e_face.dot(e_cell) >= -SUPPORT_TOLERANCE && corner.deeper_run(e_cell) > FACE_ENTRY_RUN
}

/// Distance, as a share of the depth of sensitivity, within which a point counts as on an edge
/// line for the support rule ([`CellParams::on_the_line`]): round-off of the rigid transforms,
/// far below any penetration.
const BOUNDARY_TOLERANCE: f64 = 1e-9;

/// Distance from `point` to the nearest edge segment of `polygon`, m.
fn distance_to_boundary(polygon: &Polygon, point: Vec2) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|j| {
            let a = polygon.vertex(j);
            let e = polygon.edge_direction(j);
            let s = (point - a).dot(e).clamp(0.0, polygon.edge_length(j));
            point.distance(a + s * e)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Counts of a near-level pass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NearLevelCounts {
    /// Contacts reported.
    pub contacts: usize,
    /// Vertices inside the other polygon deeper than the depth of sensitivity (a fault).
    pub deep_vertices: usize,
    /// Owner of the first deep vertex, for diagnostics.
    pub first_deep_owner: Option<VertexOwner>,
}

impl std::ops::AddAssign for NearLevelCounts {
    fn add_assign(&mut self, rhs: Self) {
        self.contacts += rhs.contacts;
        self.deep_vertices += rhs.deep_vertices;
        self.first_deep_owner = self.first_deep_owner.or(rhs.first_deep_owner);
    }
}

/// The near-level test of one pair, both directions: vertices of `first` against the cells of
/// `second`, then vertices of `second` against the cells of `first`. Polygons are in their body
/// frames, placed by their poses. Contacts are appended to `out` in a fixed order (owner, then
/// vertex index).
pub fn detect_pair(
    first: &Polygon,
    first_pose: &Pose,
    second: &Polygon,
    second_pose: &Pose,
    cell: CellParams,
    out: &mut Vec<VertexEdgeContact>,
) -> NearLevelCounts {
    let mut counts = NearLevelCounts::default();
    for direction in both_directions(first, first_pose, second, second_pose) {
        test_vertices(
            0..direction.vertex_polygon.len(),
            &direction,
            cell,
            &mut counts,
            |vertex, edge, depth| out.push(direction.contact(vertex, edge, depth)),
        );
    }
    counts
}

/// One direction of a pair: the vertices of one body against the cells of the other.
#[derive(Clone, Copy)]
struct Direction<'a> {
    vertex_polygon: &'a Polygon,
    vertex_pose: &'a Pose,
    edge_polygon: &'a Polygon,
    edge_pose: &'a Pose,
    owner: VertexOwner,
}

impl Direction<'_> {
    /// The contact of this direction's vertex `vertex` in the cell of edge `edge`.
    fn contact(&self, vertex: usize, edge: usize, depth: f64) -> VertexEdgeContact {
        VertexEdgeContact {
            owner: self.owner,
            vertex: vertex as u32,
            edge: edge as u32,
            depth,
            normal: self
                .edge_pose
                .rotation()
                .rotate(self.edge_polygon.edge_normal(edge)),
            position: self.vertex_pose.position
                + self
                    .vertex_pose
                    .rotation()
                    .rotate(self.vertex_polygon.vertex(vertex)),
        }
    }
}

/// The two directions of a pair, in the near level's order: the first body's vertices, then
/// the second's.
fn both_directions<'a>(
    first: &'a Polygon,
    first_pose: &'a Pose,
    second: &'a Polygon,
    second_pose: &'a Pose,
) -> [Direction<'a>; 2] {
    [
        Direction {
            vertex_polygon: first,
            vertex_pose: first_pose,
            edge_polygon: second,
            edge_pose: second_pose,
            owner: VertexOwner::First,
        },
        Direction {
            vertex_polygon: second,
            vertex_pose: second_pose,
            edge_polygon: first,
            edge_pose: first_pose,
            owner: VertexOwner::Second,
        },
    ]
}

/// The rigid transform from a vertex body's frame into an edge body's frame, computed once per
/// pair and direction, so that the edge polygon's precomputed directions and bisectors are used
/// as they are: `local = R_E^T (R_V v + x_V - x_E) = R_rel v + t_rel`.
#[derive(Debug, Clone, Copy)]
struct RelativeFrame {
    rotation: Vec2,
    translation: Vec2,
}

impl RelativeFrame {
    fn new(vertex_pose: &Pose, edge_pose: &Pose) -> Self {
        // R_E^T is the conjugate rotation.
        let edge_inverse = Vec2::new(edge_pose.rotation().x, -edge_pose.rotation().y);
        Self {
            rotation: edge_inverse.rotate(vertex_pose.rotation()),
            translation: edge_inverse.rotate(vertex_pose.position - edge_pose.position),
        }
    }

    #[inline]
    fn apply(&self, v: Vec2) -> Vec2 {
        self.translation + self.rotation.rotate(v)
    }
}

/// The vertices `indices` (increasing) of the direction's vertex polygon against the cells of
/// its edge polygon, through one relative frame: a contact goes to `found(vertex, edge, depth)`,
/// a deep vertex to `counts`.
#[inline(always)]
fn test_vertices(
    indices: impl IntoIterator<Item = usize>,
    direction: &Direction<'_>,
    cell: CellParams,
    counts: &mut NearLevelCounts,
    mut found: impl FnMut(usize, usize, f64),
) {
    let Direction {
        vertex_polygon,
        vertex_pose,
        edge_polygon,
        edge_pose,
        owner,
    } = *direction;
    let frame = RelativeFrame::new(vertex_pose, edge_pose);
    // Every cell lies inside the polygon's own box grown by the margin (and the support rule's
    // round-off allowance): a cheap first test.
    let bounds = edge_polygon
        .local_bounds()
        .expanded(cell.margin + cell.on_the_line());
    for i in indices {
        let v = vertex_polygon.vertex(i);
        let local = frame.apply(v);
        if local.x < bounds.min.x
            || local.x > bounds.max.x
            || local.y < bounds.min.y
            || local.y > bounds.max.y
        {
            continue;
        }
        let corner = || VertexCorner::of(vertex_polygon, i, frame.rotation);
        match classify(edge_polygon, local, corner, cell) {
            CellHit::Cell { edge, depth } => {
                counts.contacts += 1;
                found(i, edge, depth);
            }
            CellHit::Deep => {
                counts.deep_vertices += 1;
                counts.first_deep_owner.get_or_insert(owner);
            }
            CellHit::Outside => {}
        }
    }
}

/// A vertex of a pair that may come into a cell of the other body before the pair's
/// neighbour list is rebuilt: its owner and its index, packed in 32 bits.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct CandidateVertex(u32);

impl CandidateVertex {
    const SECOND: u32 = 1 << 31;

    /// Vertex `vertex` of the pair's `owner`.
    pub fn new(owner: VertexOwner, vertex: u32) -> Self {
        debug_assert!(vertex < Self::SECOND);
        match owner {
            VertexOwner::First => Self(vertex),
            VertexOwner::Second => Self(vertex | Self::SECOND),
        }
    }

    /// Which body of the pair owns the vertex.
    pub fn owner(self) -> VertexOwner {
        if self.0 & Self::SECOND == 0 {
            VertexOwner::First
        } else {
            VertexOwner::Second
        }
    }

    /// Its index in the owner's polygon.
    pub fn vertex(self) -> u32 {
        self.0 & !Self::SECOND
    }
}

/// Whether `point` (edge polygon frame) is within `reach` of every place a cell of
/// `edge_polygon` (with outward margin `margin`) could hold a point: inside the polygon's
/// bounding circle and box grown by `margin + reach`, and for a convex polygon inside every edge
/// line moved out by `margin + reach` (each grown by the support rule's round-off allowance).
/// Each of these distances is 1-Lipschitz in the point, so a point that fails the test cannot
/// reach a cell (or go deep) by moving less than `reach`.
fn may_reach_a_cell(edge_polygon: &Polygon, point: Vec2, cell: CellParams, reach: f64) -> bool {
    // The support rule counts points within round-off of an edge line as on it.
    let grow = cell.margin + cell.on_the_line() + reach;
    let bounds = edge_polygon.local_bounds().expanded(grow);
    if point.x < bounds.min.x || point.x > bounds.max.x || point.y < bounds.min.y || point.y > bounds.max.y {
        return false;
    }
    if point.distance_squared(edge_polygon.centroid()) > (edge_polygon.bounding_radius() + grow).powi(2) {
        return false;
    }
    if edge_polygon.is_convex() {
        // In a cell of a convex polygon every d_e exceeds -margin (see `classify_point`).
        let vertices = edge_polygon.vertices();
        let directions = edge_polygon.edge_directions();
        return (0..vertices.len()).all(|j| cross(directions[j], point - vertices[j]) > -grow);
    }
    true
}

/// The candidate vertices of a pair for a neighbour list: the vertices of either body that
/// could enter a cell of the other while the relative displacement of any vertex stays below
/// `reach`, in the order [`detect_pair`] reports (first body's vertices, then the
/// second's, by index). Appends to `out`; returns how many.
pub fn pair_candidates(
    first: &Polygon,
    first_pose: &Pose,
    second: &Polygon,
    second_pose: &Pose,
    cell: CellParams,
    reach: f64,
    out: &mut Vec<CandidateVertex>,
) -> usize {
    let before = out.len();
    for d in both_directions(first, first_pose, second, second_pose) {
        let frame = RelativeFrame::new(d.vertex_pose, d.edge_pose);
        for (i, v) in d.vertex_polygon.vertices().iter().enumerate() {
            if may_reach_a_cell(d.edge_polygon, frame.apply(*v), cell, reach) {
                out.push(CandidateVertex::new(d.owner, i as u32));
            }
        }
    }
    out.len() - before
}

/// The keys of the contacts [`detect_pair`] finds between bodies `first` and `second` (ids
/// `ids`, in that order), restricted to `candidates` (from [`pair_candidates`], in its
/// order), appended to `keys`: the same contacts in the same order as long as no vertex has
/// moved by `reach` or more relative to the other body since the candidates were listed. Only
/// the keys: the near level over a whole world needs no more, and a contact's normal and
/// position come from its element's geometry.
#[allow(clippy::too_many_arguments)]
pub fn detect_candidate_keys(
    first: &Polygon,
    first_pose: &Pose,
    second: &Polygon,
    second_pose: &Pose,
    cell: CellParams,
    candidates: &[CandidateVertex],
    ids: (u32, u32),
    keys: &mut Vec<ElementKey>,
) -> NearLevelCounts {
    let mut counts = NearLevelCounts::default();
    let split = candidates.partition_point(|c| c.owner() == VertexOwner::First);
    let (of_first, of_second) = candidates.split_at(split);
    for (listed, direction) in
        [of_first, of_second]
            .into_iter()
            .zip(both_directions(first, first_pose, second, second_pose))
    {
        if !listed.is_empty() {
            let (vertex_body, edge_body) = match direction.owner {
                VertexOwner::First => ids,
                VertexOwner::Second => (ids.1, ids.0),
            };
            let indices = listed.iter().map(|c| c.vertex() as usize);
            test_vertices(indices, &direction, cell, &mut counts, |vertex, edge, _| {
                keys.push(ElementKey::new(
                    vertex_body,
                    vertex as u32,
                    edge_body,
                    edge as u32,
                ))
            });
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::FRAC_PI_4;

    fn v(x: f64, y: f64) -> Vec2 {
        Vec2::new(x, y)
    }

    fn unit_square() -> Polygon {
        Polygon::rectangle(2.0, 2.0).unwrap()
    }

    #[test]
    fn point_just_below_an_edge_is_in_its_cell() {
        let sq = unit_square(); // edges: 0 bottom, 1 right, 2 top, 3 left
        let hit = classify_point(&sq, v(0.2, 0.95), CellParams::with_depth(0.1));
        match hit {
            CellHit::Cell { edge, depth } => {
                assert_eq!(edge, 2);
                assert_relative_eq!(depth, 0.05, epsilon = 1e-14);
            }
            other => panic!("expected the top cell, got {other:?}"),
        }
        assert_eq!(
            classify_point(&sq, v(0.2, 1.05), CellParams::with_depth(0.1)),
            CellHit::Outside
        );
    }

    #[test]
    fn vertex_deeper_than_d_is_counted_not_contacted() {
        let sq = unit_square();
        assert_eq!(
            classify_point(&sq, v(0.2, 0.5), CellParams::with_depth(0.1)),
            CellHit::Deep
        );
        // Through detect_pair: a small triangle whose tip is 0.5 deep in the square.
        let tri = Polygon::try_new(vec![v(-0.1, 0.0), v(0.1, 0.0), v(0.0, -0.3)]).unwrap();
        let (tri, _) = tri.centered();
        let mut out = Vec::new();
        let counts = detect_pair(
            &tri,
            &Pose::new(v(0.0, 0.7), 0.0),
            &sq,
            &Pose::default(),
            CellParams::with_depth(0.1),
            &mut out,
        );
        assert!(counts.deep_vertices >= 1, "{counts:?}");
    }

    #[test]
    fn on_a_bisector_of_a_non_convex_polygon_the_start_bisector_holds() {
        // The general path (non-convex): an L whose corner (1, 0) is the end of edge 0 and the
        // start of edge 1. The point lies on that corner's bisector, 0.125 inside both edges
        // (exact in binary, so both distances to the bisector are exactly 0): edge 1's cell
        // holds it (start inclusive), edge 0's does not (end exclusive), though both are
        // equally shallow.
        let l = Polygon::try_new(vec![
            v(0.0, 0.0),
            v(1.0, 0.0),
            v(1.0, 0.5),
            v(0.5, 0.5),
            v(0.5, 1.0),
            v(0.0, 1.0),
        ])
        .unwrap();
        assert!(!l.is_convex());
        assert_eq!(
            classify_point(&l, v(0.875, 0.125), CellParams::with_depth(0.2)),
            CellHit::Cell {
                edge: 1,
                depth: 0.125
            }
        );
    }

    #[test]
    fn point_on_a_bisector_belongs_to_exactly_one_cell() {
        let sq = unit_square();
        // On the bisector of vertex 2 (corner (1, 1)), 0.05 inside both the right and top edges.
        let p = v(0.95, 0.95);
        let hit = classify_point(&sq, p, CellParams::with_depth(0.1));
        // Vertex 2 is the start of edge 2 (inclusive) and the end of edge 1 (exclusive).
        assert_eq!(
            hit,
            CellHit::Cell {
                edge: 2,
                depth: 0.050000000000000044
            }
        );
        // Count membership over all cells directly, with the exact rules.
        let mut members = 0;
        for j in 0..4 {
            let k = (j + 1) % 4;
            let rel = p - sq.vertex(j);
            let d_e = cross(sq.edge_direction(j), rel);
            let in_cell = d_e > 0.0
                && d_e <= 0.1
                && cross(sq.bisector(j), rel) <= 0.0
                && -cross(sq.bisector(k), p - sq.vertex(k)) < 0.0;
            members += in_cell as usize;
        }
        assert_eq!(members, 1);
    }

    #[test]
    fn short_edge_cell_is_a_triangle() {
        // A thin wedge: edge 1 from (1, 0) to (1, 0.1) is short; its bisectors cross at depth
        // 0.05 < d = 0.2, so its cell is the triangle with apex near (0.95, 0.05).
        let p = Polygon::try_new(vec![v(-1.0, 0.0), v(1.0, 0.0), v(1.0, 0.1), v(-1.0, 0.1)]).unwrap();
        let cell = CellParams::with_depth(0.2);
        assert!(matches!(
            classify_point(&p, v(0.99, 0.05), cell),
            CellHit::Cell { edge: 1, .. }
        ));
        // Deeper than the apex along the mid-line: no longer in edge 1's cell.
        let hit = classify_point(&p, v(0.9, 0.05), cell);
        assert!(!matches!(hit, CellHit::Cell { edge: 1, .. }), "{hit:?}");
    }

    #[test]
    fn reflex_vertex_cells_cover_the_corner_without_overlap() {
        // L-shape with reflex vertex 3 at (1, 1); edges 2 ((2,1)->(1,1)) and 3 ((1,1)->(1,2)).
        let l = Polygon::try_new(vec![
            v(0.0, 0.0),
            v(2.0, 0.0),
            v(2.0, 1.0),
            v(1.0, 1.0),
            v(1.0, 2.0),
            v(0.0, 2.0),
        ])
        .unwrap();
        let cell = CellParams::with_depth(0.2);
        // Just below edge 2 near the reflex corner.
        assert!(matches!(
            classify_point(&l, v(1.1, 0.95), cell),
            CellHit::Cell { edge: 2, .. }
        ));
        // Just left of edge 3 near the corner.
        assert!(matches!(
            classify_point(&l, v(0.95, 1.1), cell),
            CellHit::Cell { edge: 3, .. }
        ));
        // In the quadrant beyond both edge ends, the bisector (-1,-1)/sqrt(2) (the line y = x)
        // splits it: above the diagonal is edge 3's cell (depth = distance to the line x = 1),
        // below it edge 2's (depth = distance to y = 1).
        match classify_point(&l, v(0.9, 0.95), cell) {
            CellHit::Cell { edge: 3, depth } => assert_relative_eq!(depth, 0.1, epsilon = 1e-14),
            other => panic!("{other:?}"),
        }
        match classify_point(&l, v(0.95, 0.9), cell) {
            CellHit::Cell { edge: 2, depth } => assert_relative_eq!(depth, 0.1, epsilon = 1e-14),
            other => panic!("{other:?}"),
        }
        // Outside, in the notch: nothing.
        assert_eq!(classify_point(&l, v(1.5, 1.5), cell), CellHit::Outside);
    }

    #[test]
    fn parallel_edges_resting_give_two_contacts() {
        // A 1 x 0.5 block whose bottom edge sinks 0.01 into the top of a wide floor.
        let (floor, _) = Polygon::rectangle(10.0, 1.0).unwrap().centered();
        let (block, _) = Polygon::rectangle(1.0, 0.5).unwrap().centered();
        let mut out = Vec::new();
        let counts = detect_pair(
            &block,
            &Pose::new(v(0.0, 0.5 + 0.25 - 0.01), 0.0),
            &floor,
            &Pose::default(),
            CellParams::with_depth(0.05),
            &mut out,
        );
        assert_eq!(counts.contacts, 2);
        assert_eq!(counts.deep_vertices, 0);
        for c in &out {
            assert_eq!(c.owner, VertexOwner::First);
            assert_eq!(c.edge, 2);
            assert_relative_eq!(c.depth, 0.01, epsilon = 1e-12);
            assert_relative_eq!(c.normal.y, 1.0, epsilon = 1e-14);
        }
    }

    #[test]
    fn both_directions_are_tested() {
        // Two squares rotated 45 degrees against each other, corner into edge both ways:
        // the diamond's bottom corner enters the square's top edge.
        let (sq, _) = unit_square().centered();
        let mut out = Vec::new();
        let diamond_pose = Pose::new(v(0.0, 1.0 + 2f64.sqrt() - 0.02), FRAC_PI_4);
        let counts = detect_pair(
            &sq,
            &Pose::default(),
            &sq,
            &diamond_pose,
            CellParams::with_depth(0.1),
            &mut out,
        );
        assert_eq!(counts.contacts, 1);
        assert_eq!(out[0].owner, VertexOwner::Second);
        assert_relative_eq!(out[0].depth, 0.02, epsilon = 1e-12);
        let counts = detect_pair(
            &sq,
            &diamond_pose,
            &sq,
            &Pose::default(),
            CellParams::with_depth(0.1),
            &mut out,
        );
        assert_eq!(counts.contacts, 1);
        assert_eq!(out[1].owner, VertexOwner::First);
    }

    #[test]
    fn vertex_exactly_on_the_boundary_is_not_deep() {
        let sq = unit_square();
        for p in [v(1.0, 1.0), v(0.3, 1.0), v(-1.0, -0.2)] {
            assert_eq!(
                classify_point(&sq, p, CellParams::with_depth(0.1)),
                CellHit::Outside,
                "{p}"
            );
        }
    }

    #[test]
    fn margin_reports_vertices_just_outside() {
        let sq = unit_square();
        let cell = CellParams {
            depth: 0.1,
            margin: 0.05,
        };
        match classify_point(&sq, v(0.2, 1.03), cell) {
            CellHit::Cell { edge: 2, depth } => assert_relative_eq!(depth, -0.03, epsilon = 1e-14),
            other => panic!("{other:?}"),
        }
    }
}
