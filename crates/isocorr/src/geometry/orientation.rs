//! Consistent face orientation per connected component, outward on closed
//! components, and vertex normals from the oriented faces. The handedness
//! criterion of [`crate::hypotheses`] reads these normals: an inconsistently
//! oriented input would otherwise make a correct map look like a reflection.

use super::{cross, dot, norm, sub};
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
    let (flip, report) = face_flips(mesh);
    for (f, &fl) in flip.iter().enumerate() {
        if fl {
            mesh.faces[f].swap(1, 2);
        }
    }
    report
}

/// Which faces [`orient_faces`] reverses (`true` = reversed), and its
/// report, without touching the mesh.
fn face_flips(mesh: &TriMesh) -> (Vec<bool>, OrientationReport) {
    let nf = mesh.faces.len();
    let nbrs = face_neighbours(mesh);
    // flip[f]: whether face f is reversed; None until reached
    let mut flip: Vec<Option<bool>> = vec![None; nf];
    let mut report = OrientationReport::default();
    let mut queue = VecDeque::new();
    let mut members = Vec::new();
    for start in 0..nf {
        if flip[start].is_some() {
            continue;
        }
        report.components += 1;
        flip[start] = Some(false);
        queue.push_back(start as u32);
        members.clear();
        let mut conflict = false;
        let mut is_closed = true;
        while let Some(f) = queue.pop_front() {
            members.push(f);
            let n = &nbrs[f as usize];
            is_closed &= n.closed;
            let ff = flip[f as usize].unwrap_or(false);
            for &(g, same) in &n.faces[..usize::from(n.len)] {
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
    let flip: Vec<bool> = flip.into_iter().map(|f| f == Some(true)).collect();
    report.flipped = (0..nf as u32).filter(|&f| flip[f as usize]).collect();
    (flip, report)
}

/// A face's neighbours across its edges shared by exactly two faces, each
/// with whether it runs through that edge in the same direction: at most
/// three (each of the face's three half-edges is in at most one pair).
#[derive(Clone, Copy)]
struct FaceNeighbours {
    faces: [(u32, bool); 3],
    len: u8,
    /// All the face's edges have exactly two faces.
    closed: bool,
}

/// Every face's [`FaceNeighbours`], each face's listed in increasing
/// order of the shared edge's (lower vertex, higher vertex) — the order of
/// a sort of all half-edges by (min, max, face, direction), which this
/// reproduces with a counting sort by the lower vertex and a small sort
/// within each vertex's half-edges (michael0: the global sort and a
/// `Vec` per face were most of the base frames' 25–50 ms).
fn face_neighbours(mesh: &TriMesh) -> Vec<FaceNeighbours> {
    let nf = mesh.faces.len();
    let nv = mesh.n_vertices();
    // half-edges bucketed by their lower vertex: (higher vertex, face, runs low→high)
    let mut start = vec![0u32; nv + 1];
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            start[a.min(b) as usize + 1] += 1;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    let mut fill: Vec<u32> = start[..nv].to_vec();
    let mut he: Vec<(u32, u32, bool)> = vec![(0, 0, false); 3 * nf];
    for (fi, f) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            let slot = &mut fill[a.min(b) as usize];
            he[*slot as usize] = (a.max(b), fi as u32, a < b);
            *slot += 1;
        }
    }
    let mut nbrs = vec![
        FaceNeighbours {
            faces: [(0, false); 3],
            len: 0,
            closed: true,
        };
        nf
    ];
    let mut push = |f: u32, g: u32, same: bool| {
        let n = &mut nbrs[f as usize];
        n.faces[usize::from(n.len)] = (g, same);
        n.len += 1;
    };
    let mut open: Vec<u32> = Vec::new();
    for v in 0..nv {
        let bucket = &mut he[start[v] as usize..start[v + 1] as usize];
        // a handful of half-edges per vertex: the tuple order is the
        // global sort's within one lower vertex
        bucket.sort_unstable();
        let mut i = 0;
        while i < bucket.len() {
            let mut j = i;
            while j < bucket.len() && bucket[j].0 == bucket[i].0 {
                j += 1;
            }
            if j - i == 2 {
                let (f, g) = (bucket[i].1, bucket[i + 1].1);
                let same = bucket[i].2 == bucket[i + 1].2;
                push(f, g, same);
                push(g, f, same);
            } else {
                open.extend(bucket[i..j].iter().map(|h| h.1));
            }
            i = j;
        }
    }
    for f in open {
        nbrs[f as usize].closed = false;
    }
    nbrs
}

/// Area-weighted unit vertex normals of `mesh` with its faces oriented as
/// [`orient_faces`] would orient them (the input is left as it is):
/// outward on closed components whatever the input's face order. #V
/// normals, zero where undefined. The same bits as [`super::vertex_normals`] of
/// an oriented copy: a reversed face's normal is the exact negation of its
/// cross product (IEEE products commute and a − b = −(b − a)), so no copy
/// is made.
pub fn oriented_vertex_normals(mesh: &TriMesh) -> (Vec<[f64; 3]>, OrientationReport) {
    let (flip, report) = face_flips(mesh);
    let mut n = vec![[0.0; 3]; mesh.n_vertices()];
    for (f, &fl) in mesh.faces.iter().zip(&flip) {
        let mut t = *f;
        if fl {
            t.swap(1, 2);
        }
        let p = t.map(|v| mesh.positions[v as usize]);
        let fnrm = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        for &v in &t {
            for k in 0..3 {
                n[v as usize][k] += fnrm[k];
            }
        }
    }
    for v in &mut n {
        let l = norm(*v);
        if l > 0.0 {
            *v = [v[0] / l, v[1] / l, v[2] / l];
        }
    }
    (n, report)
}

#[cfg(test)]
mod tests {
    use super::super::vertex_normals;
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
        let mut m = moebius_band();
        let r = orient_faces(&mut m);
        assert_eq!((r.components, r.non_orientable), (1, 1));
    }

    /// A strip of quads whose ends are glued with a half twist.
    fn moebius_band() -> TriMesh {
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
        TriMesh { positions, faces }
    }

    /// Each face's neighbours (other face, same direction) and whether all
    /// its edges have two faces, from one global sort of the half-edges.
    #[allow(clippy::type_complexity)]
    fn neighbours_plain(mesh: &TriMesh) -> (Vec<Vec<(u32, bool)>>, Vec<bool>) {
        let nf = mesh.faces.len();
        let mut he: Vec<(u32, u32, u32, bool)> = Vec::with_capacity(3 * nf);
        for (fi, f) in mesh.faces.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                he.push((a.min(b), a.max(b), fi as u32, a < b));
            }
        }
        he.sort_unstable();
        let mut nbrs: Vec<Vec<(u32, bool)>> = vec![Vec::new(); nf];
        let mut closed = vec![true; nf];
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
        (nbrs, closed)
    }

    /// The straightforward version the fast one replaced: one global sort
    /// of all half-edges, a `Vec` of neighbours per face, the walk, and the
    /// normals of an oriented copy.
    fn oriented_vertex_normals_plain(mesh: &TriMesh) -> (Vec<[f64; 3]>, OrientationReport) {
        let mut mesh = mesh.clone();
        let nf = mesh.faces.len();
        let (nbrs, closed) = neighbours_plain(&mesh);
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
            let (mut conflict, mut is_closed) = (false, true);
            while let Some(f) = queue.pop_front() {
                members.push(f);
                is_closed &= closed[f as usize];
                let ff = flip[f as usize].unwrap_or(false);
                for &(g, same) in &nbrs[f as usize] {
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
        (vertex_normals(&mesh), report)
    }

    /// The counting-sort neighbours and the copy-free normals give the
    /// plain version's report and normals to the bit: scrambled, inside-out,
    /// open (a boundary), several components, non-orientable, and a
    /// non-manifold edge (three faces on one edge).
    #[test]
    fn the_fast_orientation_equals_the_plain_one_bit_for_bit() {
        let mut scrambled = synth::creature(&synth::Pose::numbered(3));
        for (i, f) in scrambled.faces.iter_mut().enumerate() {
            match i % 7 {
                1 => f.swap(0, 1),
                4 => f.swap(1, 2),
                _ => {}
            }
        }
        let mut inside_out = synth::uv_sphere(1.0, 10, 20);
        for f in &mut inside_out.faces {
            f.swap(1, 2);
        }
        let mut open = synth::creature(&synth::Pose::numbered(1));
        open.faces.truncate(open.faces.len() * 2 / 3);
        for f in open.faces.iter_mut().step_by(3) {
            f.swap(0, 2);
        }
        // two components: the inside-out sphere beside the band, shifted
        let band = moebius_band();
        let mut two = inside_out.clone();
        let off = two.positions.len() as u32;
        two.positions
            .extend(band.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
        two.faces
            .extend(band.faces.iter().map(|f| f.map(|v| v + off)));
        // a fin: a third face on one edge of the sphere
        let mut fin = synth::uv_sphere(1.0, 8, 12);
        let [a, b, _] = fin.faces[5];
        fin.positions.push([0.0, 0.0, 3.0]);
        let tip = fin.positions.len() as u32 - 1;
        fin.faces.push([a, b, tip]);
        for (name, m) in [
            ("scrambled", &scrambled),
            ("inside out", &inside_out),
            ("open", &open),
            ("band", &band),
            ("two components", &two),
            ("fin", &fin),
        ] {
            // the neighbour lists themselves, in the same order (the walk,
            // and so a non-orientable component's flips, follow it)
            let (pnb, pclosed) = neighbours_plain(m);
            let nb = face_neighbours(m);
            for (f, (x, y)) in nb.iter().zip(&pnb).enumerate() {
                assert_eq!(&x.faces[..usize::from(x.len)], &y[..], "{name}: face {f}");
                assert_eq!(x.closed, pclosed[f], "{name}: face {f}");
            }
            let (n, r) = oriented_vertex_normals(m);
            let (pn, pr) = oriented_vertex_normals_plain(m);
            assert_eq!(r, pr, "{name}");
            assert_eq!(n.len(), pn.len(), "{name}");
            for (v, (x, y)) in n.iter().zip(&pn).enumerate() {
                assert!(
                    (0..3).all(|k| x[k].to_bits() == y[k].to_bits()),
                    "{name}: vertex {v}: {x:?} vs {y:?}"
                );
            }
            let mut oriented = m.clone();
            assert_eq!(orient_faces(&mut oriented), pr, "{name}");
        }
        // the fixtures reach every branch
        let reports: Vec<OrientationReport> = [&scrambled, &inside_out, &open, &two]
            .iter()
            .map(|m| oriented_vertex_normals(m).1)
            .collect();
        assert!(!reports[0].flipped.is_empty());
        assert_eq!(reports[1].turned_outward, 1);
        assert!(!reports[2].flipped.is_empty());
        assert_eq!((reports[3].components, reports[3].non_orientable), (2, 1));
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
