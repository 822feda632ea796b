//! Colours of a dense map, the way this field pictures one: the source
//! coloured by a smooth function of its position, the target coloured
//! through the map. A good map gives the target the same smooth rainbow;
//! a flip shows as mirrored colours, a wrong region as a patch of the wrong
//! hue.

use crate::picture::{MeshRef, SurfaceColours};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

type V3 = [f64; 3];

/// A dense map's surface colours, and how many target vertices no source
/// vertex maps to (coloured by the fill rule, see [`dense_colours`]).
#[derive(Debug, Clone)]
pub struct DenseColours {
    /// Per-vertex colours of both meshes.
    pub colours: SurfaceColours,
    /// Target vertices hit by no source vertex.
    pub unhit: usize,
    /// Of those, vertices reached by no hit vertex along the surface
    /// (another component): drawn grey.
    pub unreached: usize,
}

/// Source vertex colours: the position in camera coordinates (`axes`:
/// right, up, towards the viewer), each normalised over the source's
/// extent, as red, green, blue: red grows to the right, green upwards,
/// blue towards the viewer. Kept within [0.08, 0.92] of the range so
/// neither end is lost in black or white.
pub fn position_colours(positions: &[[f64; 3]], axes: [[f64; 3]; 3]) -> Vec<[u8; 3]> {
    let dot = |a: V3, b: V3| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let cam: Vec<V3> = positions.iter().map(|&p| axes.map(|a| dot(a, p))).collect();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for q in &cam {
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    cam.iter()
        .map(|q| {
            [0, 1, 2].map(|k| {
                let t = (q[k] - lo[k]) / (hi[k] - lo[k]).max(1e-12);
                ((0.08 + 0.84 * t) * 255.0).round().clamp(0.0, 255.0) as u8
            })
        })
        .collect()
}

/// The dense picture's colours: source by [`position_colours`]; each
/// target vertex the mean colour of the source vertices the map
/// (`target_of[source vertex] = target vertex`) sends to it. Target
/// vertices hit by none take the colour of the nearest hit vertex along
/// the mesh edges (Dijkstra on edge lengths, ties to the lower vertex id:
/// deterministic); a component with no hit vertex stays grey. Every
/// `target_of` entry must be a target vertex (the caller checks).
pub fn dense_colours(
    source: &MeshRef,
    target: &MeshRef,
    target_of: &[u32],
    axes: [[f64; 3]; 3],
) -> DenseColours {
    let src = position_colours(source.positions, axes);
    let nt = target.positions.len();
    let mut sum = vec![[0u64; 3]; nt];
    let mut count = vec![0u64; nt];
    for (s, &t) in target_of.iter().enumerate() {
        let (t, c) = (t as usize, src[s]);
        for k in 0..3 {
            sum[t][k] += u64::from(c[k]);
        }
        count[t] += 1;
    }
    let mut colour: Vec<Option<[u8; 3]>> = (0..nt)
        .map(|t| {
            (count[t] > 0)
                .then(|| [0, 1, 2].map(|k| ((sum[t][k] + count[t] / 2) / count[t]).min(255) as u8))
        })
        .collect();
    let unhit = colour.iter().filter(|c| c.is_none()).count();
    // spread to the unhit vertices from the nearest hit one
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); nt];
    for f in target.faces {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
    }
    let len = |a: u32, b: u32| {
        let (p, q) = (target.positions[a as usize], target.positions[b as usize]);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    let mut dist = vec![f64::INFINITY; nt];
    // (distance bits, vertex): non-negative f64s order like their bits
    let mut heap = BinaryHeap::new();
    for t in 0..nt {
        if colour[t].is_some() {
            dist[t] = 0.0;
            heap.push(Reverse((0u64, t as u32)));
        }
    }
    while let Some(Reverse((d, v))) = heap.pop() {
        let d = f64::from_bits(d);
        if d > dist[v as usize] {
            continue;
        }
        for &u in &adj[v as usize] {
            let nd = d + len(v, u);
            if nd < dist[u as usize] {
                dist[u as usize] = nd;
                colour[u as usize] = colour[v as usize];
                heap.push(Reverse((nd.to_bits(), u)));
            }
        }
    }
    let unreached = colour.iter().filter(|c| c.is_none()).count();
    DenseColours {
        colours: SurfaceColours {
            source: src,
            target: colour
                .into_iter()
                .map(|c| c.unwrap_or([200, 200, 205]))
                .collect(),
        },
        unhit,
        unreached,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AXES: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

    /// A strip of 2 × n vertices along x.
    fn strip(n: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for i in 0..n {
            p.push([i as f64, 0.0, 0.0]);
            p.push([i as f64, 1.0, 0.0]);
        }
        let mut f = Vec::new();
        for i in 0..n as u32 - 1 {
            f.push([2 * i, 2 * i + 2, 2 * i + 1]);
            f.push([2 * i + 1, 2 * i + 2, 2 * i + 3]);
        }
        (p, f)
    }

    #[test]
    fn identity_map_copies_the_colours_and_a_mirror_reverses_them() {
        let (p, f) = strip(10);
        let m = MeshRef {
            positions: &p,
            faces: &f,
        };
        let id: Vec<u32> = (0..p.len() as u32).collect();
        let d = dense_colours(&m, &m, &id, AXES);
        assert_eq!(d.colours.source, d.colours.target);
        assert_eq!(d.unhit, 0);
        // red grows to the right
        assert!(d.colours.source[18][0] > d.colours.source[0][0] + 150);
        // a left-right mirror: the target's left end gets the source's right colour
        let mirror: Vec<u32> = (0..p.len() as u32)
            .map(|v| 2 * (9 - v / 2) + v % 2)
            .collect();
        let d = dense_colours(&m, &m, &mirror, AXES);
        assert_eq!(d.colours.target[0], d.colours.source[18]);
    }

    #[test]
    fn unhit_vertices_take_the_nearest_hit_colour() {
        let (p, f) = strip(10);
        let m = MeshRef {
            positions: &p,
            faces: &f,
        };
        // every source vertex to target vertex 0 or 19 (the two ends)
        let ends: Vec<u32> = (0..p.len() as u32)
            .map(|v| if v < 10 { 0 } else { 19 })
            .collect();
        let d = dense_colours(&m, &m, &ends, AXES);
        assert_eq!(d.unhit, 18);
        assert_eq!(d.unreached, 0);
        // the left half of the target is coloured like vertex 0, the right like 19
        assert_eq!(d.colours.target[2], d.colours.target[0]);
        assert_eq!(d.colours.target[17], d.colours.target[19]);
        assert_ne!(d.colours.target[0], d.colours.target[19]);
    }
}
