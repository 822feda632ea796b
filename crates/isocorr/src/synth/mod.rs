//! Procedural shapes with known ground truth: a pose-able four-legged
//! creature (two poses share vertex order, so the identity is the true map),
//! and a plane patch, cylinder, sphere and torus for closed-form checks.

mod creature;

pub use creature::{creature, Pose};

use crate::mesh::TriMesh;
use std::f64::consts::PI;

/// A flat `nx × ny`-cell grid of size `width × height` in the z = 0 plane,
/// each cell split along its (i, j)–(i+1, j+1) diagonal. Vertex
/// `j·(nx+1) + i` sits at `(i·width/nx, j·height/ny, 0)`; normals point to +z.
pub fn plane_grid(nx: usize, ny: usize, width: f64, height: f64) -> TriMesh {
    let idx = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut positions = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        for i in 0..=nx {
            positions.push([
                i as f64 * width / nx as f64,
                j as f64 * height / ny as f64,
                0.0,
            ]);
        }
    }
    let mut faces = Vec::with_capacity(2 * nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            faces.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            faces.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    TriMesh { positions, faces }
}

/// An open cylinder (a tube without caps) of radius `radius` and height
/// `height`: `n_around` vertices per ring, `n_along + 1` rings. Vertex
/// `j·n_around + i` sits at angle `2πi/n_around`, height `j·height/n_along`.
/// Each quad is split along its (i, j)–(i+1, j+1) diagonal; normals point out.
pub fn cylinder(radius: f64, height: f64, n_around: usize, n_along: usize) -> TriMesh {
    let idx = |i: usize, j: usize| (j * n_around + i % n_around) as u32;
    let mut positions = Vec::new();
    for j in 0..=n_along {
        for i in 0..n_around {
            let t = 2.0 * PI * i as f64 / n_around as f64;
            positions.push([
                radius * t.cos(),
                radius * t.sin(),
                j as f64 * height / n_along as f64,
            ]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..n_along {
        for i in 0..n_around {
            faces.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            faces.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    TriMesh { positions, faces }
}

/// A UV sphere of radius `radius` centred at the origin: poles on ±z
/// (vertex 0 north, the last south), `n_lat − 1` rings of `n_lon` vertices.
pub fn uv_sphere(radius: f64, n_lat: usize, n_lon: usize) -> TriMesh {
    let mut positions = vec![[0.0, 0.0, radius]];
    for k in 1..n_lat {
        let th = PI * k as f64 / n_lat as f64;
        for i in 0..n_lon {
            let ph = 2.0 * PI * i as f64 / n_lon as f64;
            positions.push([
                radius * th.sin() * ph.cos(),
                radius * th.sin() * ph.sin(),
                radius * th.cos(),
            ]);
        }
    }
    let south = positions.len() as u32;
    positions.push([0.0, 0.0, -radius]);
    let ring = |k: usize, i: usize| (1 + (k - 1) * n_lon + i % n_lon) as u32;
    let mut faces = Vec::new();
    for i in 0..n_lon {
        faces.push([0, ring(1, i), ring(1, i + 1)]);
    }
    for k in 1..n_lat - 1 {
        for i in 0..n_lon {
            let (a, b, c, d) = (
                ring(k, i),
                ring(k, i + 1),
                ring(k + 1, i),
                ring(k + 1, i + 1),
            );
            faces.push([a, c, d]);
            faces.push([a, d, b]);
        }
    }
    for i in 0..n_lon {
        faces.push([south, ring(n_lat - 1, i + 1), ring(n_lat - 1, i)]);
    }
    TriMesh { positions, faces }
}

/// A torus (genus 1) around the z axis: tube centre radius `big`, tube
/// radius `small`, `nu × nv` vertices.
pub fn torus(big: f64, small: f64, nu: usize, nv: usize) -> TriMesh {
    let idx = |i: usize, j: usize| ((j % nv) * nu + i % nu) as u32;
    let mut positions = Vec::new();
    for j in 0..nv {
        let v = 2.0 * PI * j as f64 / nv as f64;
        for i in 0..nu {
            let u = 2.0 * PI * i as f64 / nu as f64;
            positions.push([
                (big + small * v.cos()) * u.cos(),
                (big + small * v.cos()) * u.sin(),
                small * v.sin(),
            ]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            faces.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            faces.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    TriMesh { positions, faces }
}

/// The mirror image of `m` across the plane where coordinate `axis` (0, 1
/// or 2) is zero: that coordinate negated and every face's corner order
/// reversed, so the copy still faces outward. Vertex ids are kept, so the
/// ground truth of `m` → mirror is the identity — a pair that only an
/// orientation-aware matcher tells from the mirror-image match.
pub fn mirrored(m: &TriMesh, axis: usize) -> TriMesh {
    TriMesh {
        positions: m
            .positions
            .iter()
            .map(|p| {
                let mut q = *p;
                q[axis] = -q[axis];
                q
            })
            .collect(),
        faces: m.faces.iter().map(|f| [f[0], f[2], f[1]]).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{validate, LoadOptions};

    /// Signed volume: positive for outward-oriented closed meshes.
    fn signed_volume(m: &TriMesh) -> f64 {
        m.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|v| m.positions[v as usize]);
                crate::geometry::dot(a, crate::geometry::cross(b, c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn closed_shapes_are_valid_and_outward() {
        for (name, m, genus) in [
            ("sphere", uv_sphere(1.0, 10, 16), 0),
            ("torus", torus(2.0, 0.5, 24, 12), 1),
            ("creature", creature(&Pose::rest()), 0),
            ("creature pose 3", creature(&Pose::numbered(3)), 0),
        ] {
            let (_, warnings, topo) = validate(m.clone(), &LoadOptions::default()).unwrap();
            assert!(warnings.is_empty(), "{name}: {warnings:?}");
            assert_eq!(topo.boundary_edges, 0, "{name}");
            assert_eq!(topo.genus, Some(genus), "{name}");
            assert!(signed_volume(&m) > 0.0, "{name} is inside-out");
        }
    }

    #[test]
    fn open_shapes_have_the_expected_boundary() {
        let (_, _, t) = validate(plane_grid(4, 3, 1.0, 1.0), &LoadOptions::default()).unwrap();
        assert_eq!((t.boundary_loops, t.genus), (1, Some(0)));
        let (_, _, t) = validate(cylinder(1.0, 2.0, 12, 5), &LoadOptions::default()).unwrap();
        assert_eq!((t.boundary_loops, t.genus), (2, Some(0)));
    }

    #[test]
    fn mirror_image_faces_outward_and_twice_is_the_original() {
        let m = creature(&Pose::numbered(2));
        for axis in 0..3 {
            let w = mirrored(&m, axis);
            assert!(signed_volume(&m) > 0.0);
            assert!((signed_volume(&w) - signed_volume(&m)).abs() < 1e-9 * signed_volume(&m));
            assert!(w
                .positions
                .iter()
                .zip(&m.positions)
                .all(|(p, q)| p[axis] == -q[axis]));
            assert_eq!(mirrored(&w, axis), m);
        }
    }
}
