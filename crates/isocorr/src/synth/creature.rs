//! A pose-able four-legged creature: body, neck and head, four two-segment
//! legs and a two-segment tail, as one closed genus-0 triangle mesh of about
//! five thousand vertices.
//!
//! Built once in a rest pose as the zero set of a smooth union of tapered
//! capsules (one per bone), triangulated by marching tetrahedra (a
//! piecewise-linear level set on a consistent tetrahedral grid is a closed
//! 2-manifold), then smoothed. A pose is applied by linear blend skinning
//! to the same skeleton, so every pose has the same vertex order and
//! connectivity: the identity is the ground-truth map, and two poses are
//! nearly isometric (skinning bends at joints, it does not stretch bones).

use crate::mesh::TriMesh;
use std::collections::HashMap;

type V3 = [f64; 3];

struct Bone {
    /// Proximal end (the joint the bone rotates about).
    a: V3,
    /// Distal end.
    b: V3,
    ra: f64,
    rb: f64,
    parent: Option<usize>,
}

const BODY: usize = 0;
const NECK: usize = 1;
const HEAD: usize = 2;
const THIGH: [usize; 4] = [3, 4, 5, 6];
const SHIN: [usize; 4] = [7, 8, 9, 10];
const TAIL1: usize = 11;
const TAIL2: usize = 12;
const N_BONES: usize = 13;

fn skeleton() -> Vec<Bone> {
    let bone = |a: V3, b: V3, ra: f64, rb: f64, parent: Option<usize>| Bone {
        a,
        b,
        ra,
        rb,
        parent,
    };
    let mut s = vec![
        bone([-0.55, 0.0, 0.95], [0.55, 0.0, 0.95], 0.26, 0.28, None),
        bone([0.50, 0.0, 1.00], [0.85, 0.0, 1.35], 0.14, 0.11, Some(BODY)),
        bone([0.85, 0.0, 1.35], [1.20, 0.0, 1.28], 0.15, 0.09, Some(NECK)),
    ];
    // legs: front-left, front-right, back-left, back-right
    let feet = [[0.42, 0.15], [0.42, -0.15], [-0.42, 0.15], [-0.42, -0.15]];
    for f in feet {
        s.push(bone(
            [f[0], f[1], 0.85],
            [f[0], f[1], 0.48],
            0.10,
            0.08,
            Some(BODY),
        ));
    }
    for (k, f) in feet.iter().enumerate() {
        s.push(bone(
            [f[0], f[1], 0.48],
            [f[0], f[1], 0.08],
            0.085,
            0.07,
            Some(THIGH[k]),
        ));
    }
    s.push(bone(
        [-0.60, 0.0, 1.00],
        [-0.95, 0.0, 1.15],
        0.09,
        0.07,
        Some(BODY),
    ));
    s.push(bone(
        [-0.95, 0.0, 1.15],
        [-1.30, 0.0, 1.10],
        0.065,
        0.05,
        Some(TAIL1),
    ));
    debug_assert_eq!(s.len(), N_BONES);
    s
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Signed distance-like value to a tapered capsule (negative inside).
fn capsule(p: V3, bone: &Bone) -> f64 {
    let ab = sub(bone.b, bone.a);
    let t = (dot(sub(p, bone.a), ab) / dot(ab, ab)).clamp(0.0, 1.0);
    let c = add(bone.a, scale(ab, t));
    let d = sub(p, c);
    dot(d, d).sqrt() - (bone.ra + t * (bone.rb - bone.ra))
}

fn smooth_min(a: f64, b: f64, k: f64) -> f64 {
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k / 4.0
}

fn field(p: V3, bones: &[Bone]) -> f64 {
    bones
        .iter()
        .map(|b| capsule(p, b))
        .fold(f64::INFINITY, |acc, d| smooth_min(acc, d, 0.06))
}

/// The six tetrahedra of a cube's Kuhn subdivision (corner bits: x = 1,
/// y = 2, z = 4). Every cube uses the same split, so neighbouring cubes
/// agree on the diagonals of their shared faces.
const KUHN: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// Marching tetrahedra over a grid of cell size `h` covering `lo..hi`.
fn marching_tetrahedra(f: impl Fn(V3) -> f64, lo: V3, hi: V3, h: f64) -> TriMesh {
    let n = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / h).ceil() as usize + 1);
    let gid = |i: usize, j: usize, k: usize| ((k * (n[1] + 1) + j) * (n[0] + 1) + i) as u32;
    let gpos = |i: usize, j: usize, k: usize| {
        [
            lo[0] + i as f64 * h,
            lo[1] + j as f64 * h,
            lo[2] + k as f64 * h,
        ]
    };
    let mut values = vec![0.0; (n[0] + 1) * (n[1] + 1) * (n[2] + 1)];
    for k in 0..=n[2] {
        for j in 0..=n[1] {
            for i in 0..=n[0] {
                let v = f(gpos(i, j, k));
                // keep the level set off grid points, so it is a regular value
                values[gid(i, j, k) as usize] = if v.abs() < 1e-9 { 1e-9 } else { v };
            }
        }
    }
    let mut positions: Vec<V3> = Vec::new();
    let mut edge_vertex: HashMap<(u32, u32), u32> = HashMap::new();
    let mut faces = Vec::new();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let corner = |c: usize| (i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                for tet in KUHN {
                    let ids = tet.map(|c| {
                        let (a, b, d) = corner(c);
                        gid(a, b, d)
                    });
                    let ps = tet.map(|c| {
                        let (a, b, d) = corner(c);
                        gpos(a, b, d)
                    });
                    let vs = ids.map(|g| values[g as usize]);
                    let inside: Vec<usize> = (0..4).filter(|&q| vs[q] < 0.0).collect();
                    if inside.is_empty() || inside.len() == 4 {
                        continue;
                    }
                    let outside: Vec<usize> = (0..4).filter(|&q| vs[q] >= 0.0).collect();
                    let mut vert = |a: usize, b: usize| -> u32 {
                        let key = (ids[a].min(ids[b]), ids[a].max(ids[b]));
                        *edge_vertex.entry(key).or_insert_with(|| {
                            // clamp away from the corners: no sliver triangles
                            let t = (vs[a] / (vs[a] - vs[b])).clamp(0.15, 0.85);
                            positions.push(add(ps[a], scale(sub(ps[b], ps[a]), t)));
                            (positions.len() - 1) as u32
                        })
                    };
                    let tris: Vec<[u32; 3]> = match inside.len() {
                        1 | 3 => {
                            let (lone, others) = if inside.len() == 1 {
                                (inside[0], &outside)
                            } else {
                                (outside[0], &inside)
                            };
                            vec![[
                                vert(lone, others[0]),
                                vert(lone, others[1]),
                                vert(lone, others[2]),
                            ]]
                        }
                        _ => {
                            let (a, b, c, d) = (inside[0], inside[1], outside[0], outside[1]);
                            let (ac, ad, bd, bc) = (vert(a, c), vert(a, d), vert(b, d), vert(b, c));
                            vec![[ac, ad, bd], [ac, bd, bc]]
                        }
                    };
                    // orient each triangle so its normal points from inside to outside
                    let dir = sub(ps[outside[0]], ps[inside[0]]);
                    for mut t in tris {
                        let [p0, p1, p2] = t.map(|v| positions[v as usize]);
                        let nrm = crate::geometry::cross(sub(p1, p0), sub(p2, p0));
                        if dot(nrm, dir) < 0.0 {
                            t.swap(1, 2);
                        }
                        faces.push(t);
                    }
                }
            }
        }
    }
    TriMesh { positions, faces }
}

/// Taubin smoothing (λ|μ): relaxes the marching-tetrahedra triangles
/// without shrinking the shape.
fn taubin(mesh: &mut TriMesh, rounds: usize) {
    let adj = crate::geometry::Adjacency::from_mesh(mesh);
    for _ in 0..rounds {
        for step in [0.5, -0.53] {
            let old = mesh.positions.clone();
            for (v, p) in mesh.positions.iter_mut().enumerate() {
                let (nb, _) = adj.row(v);
                if nb.is_empty() {
                    continue;
                }
                let mut c = [0.0; 3];
                for &u in nb {
                    c = add(c, old[u as usize]);
                }
                let c = scale(c, 1.0 / nb.len() as f64);
                *p = add(old[v], scale(sub(c, old[v]), step));
            }
        }
    }
}

/// Joint rotations of the creature, one axis-angle vector (radians) per
/// bone, applied about the bone's proximal joint, parents first.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    rotations: [V3; N_BONES],
}

impl Pose {
    /// The rest pose (all rotations zero): standing, legs straight.
    pub fn rest() -> Self {
        Pose {
            rotations: [[0.0; 3]; N_BONES],
        }
    }

    /// Pose number `n`: 0 is the rest pose; every other n is a different
    /// gait-like pose (legs swung and knees bent in a walking pattern, head
    /// turned, tail swung), deterministic in n.
    pub fn numbered(n: u32) -> Self {
        let mut p = Pose::rest();
        if n == 0 {
            return p;
        }
        let ph = n as f64 * 1.3;
        let offset = [0.0, std::f64::consts::PI, std::f64::consts::PI, 0.0];
        for leg in 0..4 {
            let s = (ph + offset[leg]).sin();
            // swing about the lateral (y) axis; knees bend backward only
            p.rotations[THIGH[leg]] = [0.0, 0.45 * s, 0.0];
            p.rotations[SHIN[leg]] = [
                0.0,
                -0.5 * (0.5 + 0.5 * (ph + offset[leg] + 1.0).sin()),
                0.0,
            ];
        }
        p.rotations[NECK] = [0.0, 0.25 * ph.cos(), 0.45 * (0.7 * ph).sin()];
        p.rotations[HEAD] = [
            0.3 * (1.7 * ph).sin(),
            0.2 * ph.sin(),
            0.3 * (1.1 * ph).cos(),
        ];
        p.rotations[TAIL1] = [0.0, -0.4 * (0.9 * ph).sin(), 0.6 * (1.2 * ph).cos()];
        p.rotations[TAIL2] = [0.0, -0.3 * ph.cos(), 0.5 * (0.8 * ph).sin()];
        p
    }
}

/// Rotation matrix of an axis-angle vector (Rodrigues).
fn rotation(w: V3) -> [[f64; 3]; 3] {
    let th = dot(w, w).sqrt();
    if th < 1e-15 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let k = scale(w, 1.0 / th);
    let (s, c) = th.sin_cos();
    let t = 1.0 - c;
    [
        [
            c + k[0] * k[0] * t,
            k[0] * k[1] * t - k[2] * s,
            k[0] * k[2] * t + k[1] * s,
        ],
        [
            k[1] * k[0] * t + k[2] * s,
            c + k[1] * k[1] * t,
            k[1] * k[2] * t - k[0] * s,
        ],
        [
            k[2] * k[0] * t - k[1] * s,
            k[2] * k[1] * t + k[0] * s,
            c + k[2] * k[2] * t,
        ],
    ]
}

/// An affine map x ↦ R x + t.
#[derive(Clone, Copy)]
struct Affine {
    r: [[f64; 3]; 3],
    t: V3,
}

impl Affine {
    fn apply(&self, x: V3) -> V3 {
        let m = &self.r;
        [
            m[0][0] * x[0] + m[0][1] * x[1] + m[0][2] * x[2] + self.t[0],
            m[1][0] * x[0] + m[1][1] * x[1] + m[1][2] * x[2] + self.t[1],
            m[2][0] * x[0] + m[2][1] * x[1] + m[2][2] * x[2] + self.t[2],
        ]
    }
    fn then(&self, outer: &Affine) -> Affine {
        // outer ∘ self
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (0..3).map(|k| outer.r[i][k] * self.r[k][j]).sum();
            }
        }
        Affine {
            r,
            t: outer.apply(self.t),
        }
    }
}

/// Rest-pose mesh and, per vertex, its (bone, weight) skinning pairs.
type Rig = (TriMesh, Vec<Vec<(usize, f64)>>);

/// The creature's rest-pose mesh (cached: it is rebuilt identically).
fn rest_mesh() -> &'static Rig {
    static REST: std::sync::OnceLock<Rig> = std::sync::OnceLock::new();
    REST.get_or_init(|| {
        let bones = skeleton();
        let mut mesh = marching_tetrahedra(
            |p| field(p, &bones),
            [-1.45, -0.4, -0.1],
            [1.45, 0.4, 1.6],
            0.065,
        );
        taubin(&mut mesh, 6);
        // skinning weights: soft-min of the distance to each bone's surface
        let weights = mesh
            .positions
            .iter()
            .map(|&p| {
                let d: Vec<f64> = bones.iter().map(|b| capsule(p, b)).collect();
                let dmin = d.iter().copied().fold(f64::INFINITY, f64::min);
                let mut w: Vec<(usize, f64)> = d
                    .iter()
                    .enumerate()
                    .map(|(b, &x)| (b, (-(x - dmin) / 0.025).exp()))
                    .filter(|&(_, x)| x > 1e-4)
                    .collect();
                let s: f64 = w.iter().map(|x| x.1).sum();
                for x in &mut w {
                    x.1 /= s;
                }
                w
            })
            .collect();
        (mesh, weights)
    })
}

/// The creature in `pose`. All poses share vertex order and faces.
pub fn creature(pose: &Pose) -> TriMesh {
    let (rest, weights) = rest_mesh();
    let bones = skeleton();
    let mut world: Vec<Affine> = Vec::with_capacity(N_BONES);
    for (b, bone) in bones.iter().enumerate() {
        let r = rotation(pose.rotations[b]);
        let j = bone.a;
        let rj = Affine { r, t: [0.0; 3] }.apply(j);
        let local = Affine { r, t: sub(j, rj) };
        let m = match bone.parent {
            Some(p) => local.then(&world[p]),
            None => local,
        };
        world.push(m);
    }
    let positions = rest
        .positions
        .iter()
        .zip(weights)
        .map(|(&p, w)| {
            let mut q = [0.0; 3];
            for &(b, x) in w {
                q = add(q, scale(world[b].apply(p), x));
            }
            q
        })
        .collect();
    TriMesh {
        positions,
        faces: rest.faces.clone(),
    }
}
