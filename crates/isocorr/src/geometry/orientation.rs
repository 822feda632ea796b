//! Consistent face orientation per connected component, outward on closed
//! components, and vertex normals from the oriented faces. The handedness
//! criterion of [`crate::hypotheses`] reads these normals: an inconsistently
//! oriented input would otherwise make a correct map look like a reflection.

use super::{cross, dot, vertex_normals};
use crate::mesh::TriMesh;
use std::collections::VecDeque;

/// What [`orient_faces`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct OrientationReport {
    /// Faces whose vertex order was reversed (0-based, ascending).
    pub flipped: Vec<u32>,
    /// Edge-connected components of faces.
    pub components: usize,
    /// Components flipped as a whole so that a closed surface faces outward
    /// (positive signed volume).
    pub turned_outward: usize,
    /// Components that cannot be oriented (a Möbius-like band of faces):
    /// they keep the orientation the breadth-first walk gave them, which is
    /// consistent everywhere except along at least one edge.
    pub non_orientable: usize,
}

/// Orient every face consistently with its edge neighbours, one connected
/// component at a time (breadth-first from the component's lowest face,
/// which keeps its order), then reverse any closed component whose signed
/// volume is negative so that its normals point outward. Only edges shared
/// by exactly two faces connect faces; deterministic (no hashing).
///
/// Hand-written rather than taken from a crate: the mesh crates we found
/// either re-index vertices or need their own half-edge structure, and we
/// must keep the input's vertex and face indices.
pub fn orient_faces(mesh: &mut TriMesh) -> OrientationReport {
    let nf = mesh.faces.len();
    // half-edges (min, max, face, runs min→max), sorted: the two faces of
    // an edge end up side by side
    let mut he: Vec<(u32, u32, u32, bool)> = Vec::with_capacity(3 * nf);
    for (fi, f) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            he.push((a.min(b), a.max(b), fi as u32, a < b));
        }
    }
    he.sort_unstable();
    // neighbours of each face: (other face, same direction on the edge)
    let mut nbrs: Vec<Vec<(u32, bool)>> = vec![Vec::new(); nf];
    let mut closed = vec![true; nf]; // per face: all its edges have two faces
    let mut i = 0;
    while i < he.len() {
        let mut j = i;
        while j < he.len() && he[j].0 == he[i].0 && he[j].1 == he[i].1 {
            j += 1;
        }
        if j - i == 2 {
            let (f, g) = (he[i].2, he[i + 1].2);
            let same = he[i].3 == he[i + 1].3;
            nbrs[f as usize].push((g, same));
            nbrs[g as usize].push((f, same));
        } else {
            for h in &he[i..j] {
                closed[h.2 as usize] = false;
            }
        }
        i = j;
    }
    // flip[f]: whether face f is reversed; None until reached
    let mut flip: Vec<Option<bool>> = vec![None; nf];
    let mut report = OrientationReport::default();
    let mut queue = VecDeque::new();
    for start in 0..nf {
        if flip[start].is_some() {
            continue;
        }
        report.components += 1;
        flip[start] = Some(false);
        queue.push_back(start as u32);
        let mut members = Vec::new();
        let mut conflict = false;
        let mut is_closed = true;
        while let Some(f) = queue.pop_front() {
            members.push(f);
            is_closed &= closed[f as usize];
            let ff = flip[f as usize].unwrap_or(false);
            for &(g, same) in &nbrs[f as usize] {
                // two faces agree when they run through their shared edge in
                // opposite directions; `same` means g must differ from f
                let want = ff ^ same;
                match flip[g as usize] {
                    None => {
                        flip[g as usize] = Some(want);
                        queue.push_back(g);
                    }
                    Some(have) => conflict |= have != want,
                }
            }
        }
        if conflict {
            report.non_orientable += 1;
        } else if is_closed {
            // six times the signed volume, with the walk's orientation
            let vol: f64 = members
                .iter()
                .map(|&f| {
                    let mut t = mesh.faces[f as usize];
                    if flip[f as usize] == Some(true) {
                        t.swap(1, 2);
                    }
                    let p = t.map(|v| mesh.positions[v as usize]);
                    dot(p[0], cross(p[1], p[2]))
                })
                .sum();
            if vol < 0.0 {
                report.turned_outward += 1;
                for &f in &members {
                    flip[f as usize] = flip[f as usize].map(|x| !x);
                }
            }
        }
    }
    for (f, fl) in flip.iter().enumerate() {
        if *fl == Some(true) {
            mesh.faces[f].swap(1, 2);
            report.flipped.push(f as u32);
        }
    }
    report
}

/// Area-weighted unit vertex normals of `mesh` after [`orient_faces`] on a
/// copy (the input is left as it is): outward on closed components whatever
/// the input's face order. #V normals, zero where undefined.
pub fn oriented_vertex_normals(mesh: &TriMesh) -> (Vec<[f64; 3]>, OrientationReport) {
    let mut m = mesh.clone();
    let report = orient_faces(&mut m);
    (vertex_normals(&m), report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth;

    fn signed_volume(m: &TriMesh) -> f64 {
        m.faces
            .iter()
            .map(|t| {
                let p = t.map(|v| m.positions[v as usize]);
                dot(p[0], cross(p[1], p[2]))
            })
            .sum::<f64>()
            / 6.0
    }

    #[test]
    fn scrambled_faces_are_restored_and_counted() {
        let good = synth::creature(&synth::Pose::numbered(2));
        assert!(signed_volume(&good) > 0.0);
        let mut bad = good.clone();
        let scrambled: Vec<usize> = (0..bad.faces.len()).filter(|f| f % 7 == 3).collect();
        for &f in &scrambled {
            bad.faces[f].swap(0, 1);
        }
        let r = orient_faces(&mut bad);
        // face 0 keeps its order, so exactly the scrambled faces come back
        assert_eq!(
            r.flipped,
            scrambled.iter().map(|&f| f as u32).collect::<Vec<_>>()
        );
        assert_eq!((r.components, r.non_orientable), (1, 0));
        // same cyclic order as the original (a swap of 0,1 then of 1,2 is a rotation)
        for (a, b) in bad.faces.iter().zip(&good.faces) {
            let rot = |t: [u32; 3], k: usize| [t[k], t[(k + 1) % 3], t[(k + 2) % 3]];
            assert!((0..3).any(|k| rot(*a, k) == *b), "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn an_inside_out_closed_mesh_is_turned_outward() {
        let mut m = synth::uv_sphere(1.0, 10, 20);
        for f in &mut m.faces {
            f.swap(1, 2);
        }
        assert!(signed_volume(&m) < 0.0);
        let r = orient_faces(&mut m);
        assert_eq!(r.turned_outward, 1);
        assert_eq!(r.flipped.len(), m.faces.len());
        assert!(signed_volume(&m) > 0.0);
        // a consistent, outward mesh is left alone
        let again = orient_faces(&mut m);
        assert!(again.flipped.is_empty() && again.turned_outward == 0);
    }

    #[test]
    fn a_moebius_band_is_reported_non_orientable() {
        // a strip of n quads whose ends are glued with a half twist
        let n = 12usize;
        let mut positions = Vec::new();
        for i in 0..n {
            let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            for s in [-0.3, 0.3] {
                let w = s * (a / 2.0).cos();
                let h = s * (a / 2.0).sin();
                positions.push([(1.0 + w) * a.cos(), (1.0 + w) * a.sin(), h]);
            }
        }
        let mut faces = Vec::new();
        for i in 0..n {
            let (a, b) = (2 * i as u32, 2 * i as u32 + 1);
            let (c, d) = if i + 1 < n {
                (2 * (i + 1) as u32, 2 * (i + 1) as u32 + 1)
            } else {
                (1, 0) // the half twist
            };
            faces.push([a, c, b]);
            faces.push([b, c, d]);
        }
        let mut m = TriMesh { positions, faces };
        let r = orient_faces(&mut m);
        assert_eq!((r.components, r.non_orientable), (1, 1));
    }

    #[test]
    fn normals_of_a_scrambled_mesh_match_the_clean_ones() {
        let good = synth::creature(&synth::Pose::numbered(1));
        let mut bad = good.clone();
        for f in bad.faces.iter_mut().step_by(5) {
            f.swap(0, 2);
        }
        let (n, r) = oriented_vertex_normals(&bad);
        assert!(!r.flipped.is_empty());
        for (a, b) in n.iter().zip(vertex_normals(&good)) {
            assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-12));
        }
    }
}
