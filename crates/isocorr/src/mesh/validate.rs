//! Topological validation (SPEC §1): refuse non-manifold edges and several
//! components, warn about pinched vertices and zero-area faces, and count
//! what `isocorr info` reports.

use super::io::MeshErrorKind;
use super::TriMesh;
use std::fmt;

/// How to treat inputs that can be repaired while loading.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Keep only the largest connected component (by face count) instead of
    /// refusing a mesh with several. Dropped vertices keep their index and
    /// become unreferenced. Default: `false` (refuse), as the paper drops
    /// shapes with disconnected parts.
    pub largest_component: bool,
}

/// A problem that does not stop the method (SPEC §1).
#[derive(Debug, Clone, PartialEq)]
pub enum MeshWarning {
    /// Vertices whose faces form two or more fans (a pinched, non-manifold
    /// vertex). Edge-graph geodesics are unaffected.
    PinchedVertices {
        /// The vertices (0-based).
        vertices: Vec<u32>,
    },
    /// Faces of (numerically) zero area, left out of areas and curvature.
    ZeroAreaFaces {
        /// How many.
        count: usize,
        /// The first few (0-based triangle indices).
        first: Vec<u32>,
    },
    /// `--largest-component` dropped the other components.
    DroppedComponents {
        /// How many components were dropped.
        components: usize,
        /// How many vertices they held (now unreferenced).
        vertices: usize,
    },
    /// Vertices that no face uses; they keep their index and are ignored.
    UnreferencedVertices {
        /// How many.
        count: usize,
    },
    /// Edges whose two faces run through them in the same direction: the
    /// face orientation is not consistent (or the surface is not orientable).
    InconsistentOrientation {
        /// How many edges.
        edges: usize,
    },
    /// Faces whose vertex order was reversed so that every component is
    /// consistently oriented, outward where closed (done after loading,
    /// by `geometry::orient_faces`; this type only carries the message).
    FacesReoriented {
        /// How many faces.
        count: usize,
        /// The first few (0-based triangle indices).
        first: Vec<u32>,
        /// Components that cannot be oriented at all (non-orientable).
        non_orientable: usize,
    },
    /// The file goes on after everything its header announced (OFF: lines
    /// after the last face; PLY: lines or bytes after the last element).
    /// They are ignored, but often mean the header's counts are wrong.
    TrailingData {
        /// How much is left over.
        amount: usize,
        /// "line(s)" (text) or "byte(s)" (binary PLY).
        unit: &'static str,
        /// 1-based line where it starts (text formats).
        first_line: Option<usize>,
    },
}

impl fmt::Display for MeshWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshWarning::PinchedVertices { vertices } => write!(
                f,
                "{} pinched (non-manifold) vertex/vertices: {:?}; edge-graph geodesics are unaffected, going on",
                vertices.len(),
                &vertices[..vertices.len().min(10)]
            ),
            MeshWarning::ZeroAreaFaces { count, first } => write!(
                f,
                "{count} zero-area face(s) (first: {first:?}); left out of areas and curvature"
            ),
            MeshWarning::DroppedComponents { components, vertices } => write!(
                f,
                "kept the largest component; dropped {components} other component(s) with {vertices} vertices"
            ),
            MeshWarning::UnreferencedVertices { count } => {
                write!(f, "{count} vertex/vertices used by no face; ignored (their indices are kept)")
            }
            MeshWarning::InconsistentOrientation { edges } => write!(
                f,
                "face orientation is inconsistent across {edges} edge(s); normals may point both ways"
            ),
            MeshWarning::FacesReoriented { count, first, non_orientable } => {
                write!(f, "{count} face(s) reversed to orient the surface consistently and outward (first: {first:?})")?;
                if *non_orientable > 0 {
                    write!(f, "; {non_orientable} component(s) cannot be oriented (non-orientable): their normals, and the left/right test of the match, are unreliable")?;
                }
                Ok(())
            }
            MeshWarning::TrailingData { amount, unit, first_line } => {
                write!(f, "{amount} {unit} of data after the last element the header announces")?;
                if let Some(l) = first_line {
                    write!(f, " (from line {l})")?;
                }
                write!(f, " ignored; are the header's counts right?")
            }
        }
    }
}

/// What validation counted (for `isocorr info` and later stages).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Topology {
    /// Vertices used by at least one face.
    pub referenced_vertices: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    /// Edges on exactly one face.
    pub boundary_edges: usize,
    /// Closed loops of boundary edges.
    pub boundary_loops: usize,
    /// Connected components (after `largest_component`, if asked).
    pub components: usize,
    /// V − E + F over referenced vertices.
    pub euler_characteristic: i64,
    /// Genus of a connected manifold orientable surface,
    /// `(2 − χ − boundary_loops) / 2`; `None` when that formula does not apply
    /// (pinched vertices, inconsistent orientation).
    pub genus: Option<i64>,
    /// Pinched vertices found.
    pub pinched_vertices: usize,
    /// Zero-area faces found.
    pub zero_area_faces: usize,
    /// Edges with inconsistent face orientation.
    pub inconsistent_edges: usize,
}

/// Disjoint sets with path halving; hand-written because it is ten lines.
pub(crate) struct DisjointSets {
    parent: Vec<u32>,
}

impl DisjointSets {
    pub fn new(n: usize) -> Self {
        DisjointSets {
            parent: (0..n as u32).collect(),
        }
    }
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = p;
            x = p;
        }
        x
    }
    /// Union; the smaller root wins, so results do not depend on call order.
    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }
}

/// Every half-edge as `(min vertex, max vertex, face, forward)` sorted by
/// edge then face; `forward` says the face runs min → max.
///
/// Sorted by counting on the min vertex, then each vertex's few
/// half-edges by the rest of the key: the same order as sorting the whole
/// list (the key is lexicographic); with it TOSCA dog0 validates in 11 ms
/// instead of 16 (150K half-edges; busy 2-core machine, same run).
pub(crate) fn sorted_half_edges(faces: &[[u32; 3]]) -> Vec<(u32, u32, u32, bool)> {
    let nv = faces
        .iter()
        .flatten()
        .map(|&v| v as usize + 1)
        .max()
        .unwrap_or(0);
    let mut start = vec![0u32; nv + 1];
    for f in faces {
        for k in 0..3 {
            start[f[k].min(f[(k + 1) % 3]) as usize + 1] += 1;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    let mut he = vec![(0, 0, 0, false); faces.len() * 3];
    let mut fill = start.clone();
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            let slot = &mut fill[a.min(b) as usize];
            he[*slot as usize] = (a.min(b), a.max(b), fi as u32, a < b);
            *slot += 1;
        }
    }
    for v in 0..nv {
        he[start[v] as usize..start[v + 1] as usize].sort_unstable();
    }
    he
}

/// Twice the area of a triangle.
pub(crate) fn double_area(p: &[[f64; 3]], f: &[u32; 3]) -> f64 {
    let a = p[f[0] as usize];
    let b = p[f[1] as usize];
    let c = p[f[2] as usize];
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
}

/// Relative threshold below which a face counts as zero-area:
/// area ≤ `ZERO_AREA_REL` × (bounding-box diagonal)².
pub(crate) const ZERO_AREA_REL: f64 = 1e-14;

/// Check a parsed mesh (SPEC §1); returns it (possibly reduced to its
/// largest component), the warnings, and the counts found.
pub fn validate(
    mut mesh: TriMesh,
    opts: &LoadOptions,
) -> Result<(TriMesh, Vec<MeshWarning>, Topology), MeshErrorKind> {
    let nv = mesh.n_vertices();
    let mut warnings = Vec::new();

    // Non-manifold edges: three or more faces on one edge.
    let he = sorted_half_edges(&mesh.faces);
    let mut i = 0;
    while i < he.len() {
        let mut j = i;
        while j < he.len() && he[j].0 == he[i].0 && he[j].1 == he[i].1 {
            j += 1;
        }
        if j - i > 2 {
            return Err(MeshErrorKind::NonManifoldEdge {
                a: he[i].0 as usize,
                b: he[i].1 as usize,
                n_faces: j - i,
                faces: he[i..j].iter().take(6).map(|h| h.2 as usize).collect(),
            });
        }
        i = j;
    }

    // Connected components over faces.
    let comps = |faces: &[[u32; 3]]| {
        let mut ds = DisjointSets::new(nv);
        for f in faces {
            ds.union(f[0], f[1]);
            ds.union(f[1], f[2]);
        }
        ds
    };
    let mut ds = comps(&mesh.faces);
    // Vertices no face used in the input (dropped components' vertices are
    // counted in their own warning, not again as unreferenced).
    let referenced = mesh.referenced();
    let unreferenced_in_input = referenced.iter().filter(|&&u| !u).count();
    // (vertices, faces) per component, indexed by its root (a vector, not
    // a map: one entry per vertex was the costliest part of validation)
    let mut face_count = vec![(0usize, 0usize); nv];
    for (v, &used) in referenced.iter().enumerate() {
        if used {
            face_count[ds.find(v as u32) as usize].0 += 1;
        }
    }
    for f in &mesh.faces {
        face_count[ds.find(f[0]) as usize].1 += 1;
    }
    // components in order of their roots, as a sorted map would give them
    let face_count: Vec<(u32, (usize, usize))> = face_count
        .into_iter()
        .enumerate()
        .filter(|(_, c)| c.1 > 0)
        .map(|(r, c)| (r as u32, c))
        .collect();
    if face_count.len() > 1 {
        let mut sizes: Vec<(usize, usize, u32)> =
            face_count.iter().map(|&(r, (v, f))| (f, v, r)).collect();
        // Largest by faces; ties by the component's smallest vertex (its root).
        sizes.sort_by(|a, b| b.0.cmp(&a.0).then(a.2.cmp(&b.2)));
        if !opts.largest_component {
            let mut by_vertices: Vec<usize> = sizes.iter().map(|s| s.1).collect();
            by_vertices.sort_unstable_by(|a, b| b.cmp(a));
            by_vertices.truncate(10);
            return Err(MeshErrorKind::SeveralComponents {
                count: sizes.len(),
                sizes: by_vertices,
            });
        }
        let keep = sizes[0].2;
        let dropped_vertices: usize = sizes[1..].iter().map(|s| s.1).sum();
        mesh.faces.retain(|f| ds.find(f[0]) == keep);
        warnings.push(MeshWarning::DroppedComponents {
            components: sizes.len() - 1,
            vertices: dropped_vertices,
        });
        ds = comps(&mesh.faces);
    }
    let n_ref = mesh.referenced().iter().filter(|&&u| u).count();
    if unreferenced_in_input > 0 {
        warnings.push(MeshWarning::UnreferencedVertices {
            count: unreferenced_in_input,
        });
    }

    // Zero-area faces.
    let zero: Vec<u32> = mesh
        .zero_area_faces()
        .iter()
        .enumerate()
        .filter(|(_, &z)| z)
        .map(|(i, _)| i as u32)
        .collect();
    if zero.len() == mesh.faces.len() {
        return Err(MeshErrorKind::NoPositiveArea);
    }
    if !zero.is_empty() {
        warnings.push(MeshWarning::ZeroAreaFaces {
            count: zero.len(),
            first: zero.iter().take(10).copied().collect(),
        });
    }

    // Edges, boundary, orientation, and corner fans for pinched vertices.
    let he = if warnings
        .iter()
        .any(|w| matches!(w, MeshWarning::DroppedComponents { .. }))
    {
        sorted_half_edges(&mesh.faces)
    } else {
        he
    };
    let mut corners = DisjointSets::new(mesh.faces.len() * 3);
    let corner = |f: u32, v: u32, faces: &[[u32; 3]]| -> u32 {
        let k = faces[f as usize].iter().position(|&x| x == v).unwrap_or(0);
        f * 3 + k as u32
    };
    let mut edges = 0;
    let mut boundary = DisjointSets::new(nv);
    let mut boundary_edges = 0;
    let mut on_boundary = vec![false; nv];
    let mut inconsistent = 0;
    let mut i = 0;
    while i < he.len() {
        let (a, b) = (he[i].0, he[i].1);
        let mut j = i;
        while j < he.len() && he[j].0 == a && he[j].1 == b {
            j += 1;
        }
        edges += 1;
        if j - i == 1 {
            boundary_edges += 1;
            boundary.union(a, b);
            on_boundary[a as usize] = true;
            on_boundary[b as usize] = true;
        } else {
            let (f1, f2) = (he[i].2, he[i + 1].2);
            if he[i].3 == he[i + 1].3 {
                inconsistent += 1;
            }
            for v in [a, b] {
                corners.union(corner(f1, v, &mesh.faces), corner(f2, v, &mesh.faces));
            }
        }
        i = j;
    }
    let mut fans = vec![0u32; nv];
    for f in 0..mesh.faces.len() as u32 {
        for k in 0..3u32 {
            if corners.find(f * 3 + k) == f * 3 + k {
                fans[mesh.faces[f as usize][k as usize] as usize] += 1;
            }
        }
    }
    let pinched: Vec<u32> = (0..nv as u32).filter(|&v| fans[v as usize] > 1).collect();
    if !pinched.is_empty() {
        warnings.push(MeshWarning::PinchedVertices {
            vertices: pinched.clone(),
        });
    }
    if inconsistent > 0 {
        warnings.push(MeshWarning::InconsistentOrientation {
            edges: inconsistent,
        });
    }
    let boundary_loops = (0..nv as u32)
        .filter(|&v| on_boundary[v as usize] && boundary.find(v) == v)
        .count();
    let components = (0..nv as u32)
        .filter(|&v| referenced[v as usize] && ds.find(v) == v)
        .count();
    let chi = n_ref as i64 - edges as i64 + mesh.faces.len() as i64;
    let genus = (pinched.is_empty() && inconsistent == 0 && components == 1)
        .then(|| (2 - chi - boundary_loops as i64) / 2);
    let topology = Topology {
        referenced_vertices: n_ref,
        edges,
        boundary_edges,
        boundary_loops,
        components,
        euler_characteristic: chi,
        genus,
        pinched_vertices: pinched.len(),
        zero_area_faces: zero.len(),
        inconsistent_edges: inconsistent,
    };
    Ok((mesh, warnings, topology))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth;

    #[test]
    fn counted_half_edges_equal_the_plain_sort() {
        let plain = |faces: &[[u32; 3]]| {
            let mut he = Vec::new();
            for (fi, f) in faces.iter().enumerate() {
                for k in 0..3 {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    he.push((a.min(b), a.max(b), fi as u32, a < b));
                }
            }
            he.sort_unstable();
            he
        };
        let creature = synth::creature(&synth::Pose::numbered(1)).faces;
        // shuffled and with repeated and flipped faces: a non-manifold
        // edge, edges on three faces, an isolated high vertex
        let mut odd: Vec<[u32; 3]> = creature.iter().rev().step_by(3).copied().collect();
        odd.push(creature[5]);
        odd.push([creature[5][1], creature[5][0], creature[5][2]]);
        odd.push([0, 1, 9999]);
        for faces in [creature, odd, vec![]] {
            assert_eq!(sorted_half_edges(&faces), plain(&faces));
        }
    }
}
