//! Where the camera stands: a rigid fit of the target onto the source
//! (Kabsch), the up direction of a shape, and the named views built on it.
//! Both panels of a picture (and the HTML page) use ONE camera, chosen on
//! the source, after the target has been moved onto the source by the
//! map's pairs: so both shapes are seen from the same side.

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn normalise(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        scale(a, 1.0 / l)
    } else {
        a
    }
}

/// A rotation and translation: `p ↦ rotation · p + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Row-major 3 × 3 rotation (det +1).
    pub rotation: [[f64; 3]; 3],
    /// Translation, in the units of the points.
    pub translation: [f64; 3],
}

impl Rigid {
    /// The identity motion.
    pub const IDENTITY: Rigid = Rigid {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0; 3],
    };

    /// The moved point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        [0, 1, 2].map(|i| dot(r[i], p) + self.translation[i])
    }
}

/// The proper rigid motion (rotation with det +1, no reflection, no
/// scaling) that moves the points `from` closest to `to` in the least-
/// squares sense (Kabsch): the SVD `H = U Σ Vᵀ` of the cross-covariance
/// `H = Σ (from − c_from)(to − c_to)ᵀ` gives `R = V D Uᵀ` with
/// `D = diag(1, 1, det(V Uᵀ))`, so a mirror fit is refused in favour of the
/// best rotation. `None` with fewer than 3 pairs, lengths that differ, or
/// points that do not span a plane (all on a line: the rotation about it
/// is unknown).
pub fn kabsch(from: &[[f64; 3]], to: &[[f64; 3]]) -> Option<Rigid> {
    if from.len() != to.len() || from.len() < 3 {
        return None;
    }
    let n = from.len() as f64;
    let centroid = |p: &[[f64; 3]]| {
        p.iter()
            .fold([0.0; 3], |c, q| [c[0] + q[0], c[1] + q[1], c[2] + q[2]])
            .map(|x| x / n)
    };
    let (cf, ct) = (centroid(from), centroid(to));
    let mut h = [[0.0; 3]; 3];
    for (a, b) in from.iter().zip(to) {
        let (a, b) = (sub(*a, cf), sub(*b, ct));
        for i in 0..3 {
            for j in 0..3 {
                h[i][j] += a[i] * b[j];
            }
        }
    }
    // a 3 × 3 SVD by faer (already in the build for the library)
    let m = faer::Mat::<f64>::from_fn(3, 3, |i, j| h[i][j]);
    let svd = m.svd().ok()?;
    let (u, v, s) = (svd.U(), svd.V(), svd.S().column_vector());
    // points on a line (or one point) leave the rotation about the line free
    // (NaN-safe: a NaN singular value refuses too)
    if s[1].is_nan() || s[1] <= 1e-9 * s[0].max(f64::MIN_POSITIVE) {
        return None;
    }
    let det3 = |a: &[[f64; 3]; 3]| dot(a[0], cross(a[1], a[2]));
    let vu: [[f64; 3]; 3] =
        [0, 1, 2].map(|i| [0, 1, 2].map(|j| (0..3).map(|k| v[(i, k)] * u[(j, k)]).sum()));
    let d = if det3(&vu) < 0.0 { -1.0 } else { 1.0 };
    let rotation = [0, 1, 2].map(|i| {
        [0, 1, 2].map(|j| {
            (0..3)
                .map(|k| v[(i, k)] * u[(j, k)] * if k == 2 { d } else { 1.0 })
                .sum()
        })
    });
    let moved = [0, 1, 2].map(|i| dot(rotation[i], cf));
    Some(Rigid {
        rotation,
        translation: sub(ct, moved),
    })
}

/// A named way to look at a shape, relative to its own up direction (see
/// [`up_axis`]) and its horizontal principal axes: `Front` looks at the
/// broad side of a standing figure (a person's front, or back: the mesh
/// alone cannot tell a face from a nape) and at the head of a long one (a
/// quadruped's front); `Side` is the profile of either; `Top` looks down.
/// `Auto` looks across the shape's thinnest horizontal axis, which shows
/// the most of it: a standing person from the front, a quadruped from the
/// side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum View {
    /// Front for a standing figure, side for a long one (the most area).
    #[default]
    Auto,
    /// The front.
    Front,
    /// The profile.
    Side,
    /// From above.
    Top,
    /// From behind (the front turned round).
    Back,
}

/// Extent of the points along a direction.
fn extent(p: &[[f64; 3]], d: V3) -> f64 {
    let (lo, hi) = p
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), q| {
            let x = dot(*q, d);
            (l.min(x), h.max(x))
        });
    (hi - lo).max(0.0)
}

/// The up direction of a shape, from the file's own axes and the shape's
/// bounding box (extents e_x, e_y, e_z). Meshes in this field come Y-up
/// (FAUST, SCAPE's scans, pdance/pjump, Horse Gallop, most OBJ/PLY) or
/// Z-up (TOSCA); principal axes alone put a standing person lying down,
/// and no shape statistic we tried (bottom slices, components of the
/// lowest slab, mass skew) told the two conventions apart reliably over the
/// shared data, so the rule reads the extents only:
/// 1. +Y when Y is the longest extent and the cross-section across it is
///    round-ish (the other two within a factor 2.2 of each other): a
///    standing figure in a Y-up file (a dancer, a FAUST person). A long
///    narrow quadruped lying along Y (TOSCA's cat: 200 long, 94 high,
///    33 wide) fails the round test.
/// 2. Otherwise whichever of Y and Z has the middle extent (a long figure
///    stands across its length: TOSCA's animals are Z-up, Horse Gallop is
///    Y-up).
/// 3. Otherwise (X is the middle extent: arms or a horse body spread along
///    X) the longer of Y and Z (TOSCA's people and centaurs stand along Z).
///
/// The sign is always + (files are not stored upside down). A caller that
/// knows better passes its own up (`render --up`).
pub fn up_axis(p: &[[f64; 3]]) -> [f64; 3] {
    let e = [0, 1, 2].map(|k| {
        let mut d = [0.0; 3];
        d[k] = 1.0;
        extent(p, d)
    });
    let (ex, ey, ez) = (e[0], e[1], e[2]);
    let round = |a: f64, b: f64| a.max(b) <= 2.2 * a.min(b).max(f64::MIN_POSITIVE);
    let y = [0.0, 1.0, 0.0];
    let z = [0.0, 0.0, 1.0];
    if ey >= ex && ey >= ez && round(ex, ez) {
        return y;
    }
    let middle = |a: f64, b: f64, c: f64| (a >= b.min(c)) && (a <= b.max(c));
    if middle(ey, ex, ez) && !middle(ez, ex, ey) {
        return y;
    }
    if middle(ez, ex, ey) && !middle(ey, ex, ez) {
        return z;
    }
    if ey >= ez {
        y
    } else {
        z
    }
}

/// Camera axes (right, up, towards the viewer) for `view` of the points
/// `p` whose up direction is `up` (unit): camera coordinates of a point q
/// are (right·q, up·q, towards·q).
///
/// The horizontal axes are the principal axes of the points projected on
/// the plane across `up` (a 2 × 2 covariance, solved in closed form): `wide`
/// (more variance: a person's shoulders, a quadruped's length) and `thin`.
/// A standing figure (extent along up at least its extent along `wide`)
/// faces along `thin`; a long one along `wide`. Each is signed to point
/// along + of the file axis it follows most, so the choice is repeatable.
pub fn camera(p: &[[f64; 3]], up: [f64; 3], view: View) -> [[f64; 3]; 3] {
    let up = normalise(up);
    // any two unit vectors spanning the plane across up
    let seed = if up[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let a = normalise(sub(seed, scale(up, dot(seed, up))));
    let b = cross(up, a);
    let n = p.len().max(1) as f64;
    let c = p
        .iter()
        .fold([0.0; 3], |c, q| [c[0] + q[0], c[1] + q[1], c[2] + q[2]])
        .map(|x| x / n);
    let (mut saa, mut sab, mut sbb) = (0.0, 0.0, 0.0);
    for q in p {
        let d = sub(*q, c);
        let (x, y) = (dot(d, a), dot(d, b));
        saa += x * x;
        sab += x * y;
        sbb += y * y;
    }
    // major axis of [[saa, sab], [sab, sbb]] at angle θ, tan 2θ = 2 sab / (saa − sbb)
    let theta = 0.5 * (2.0 * sab).atan2(saa - sbb);
    let sign_by_file = |v: V3| {
        let k = (0..3)
            .max_by(|&i, &j| v[i].abs().total_cmp(&v[j].abs()))
            .unwrap_or(0);
        if v[k] < 0.0 {
            scale(v, -1.0)
        } else {
            v
        }
    };
    let wide = sign_by_file(normalise(
        [0, 1, 2].map(|k| theta.cos() * a[k] + theta.sin() * b[k]),
    ));
    let thin = sign_by_file(cross(up, wide));
    let standing = extent(p, up) >= extent(p, wide);
    let (front, side) = if standing { (thin, wide) } else { (wide, thin) };
    let towards = match view {
        View::Auto => thin,
        View::Front => front,
        View::Back => scale(front, -1.0),
        View::Side => side,
        View::Top => up,
    };
    let screen_up = if view == View::Top {
        scale(front, -1.0)
    } else {
        up
    };
    let right = cross(screen_up, towards);
    [right, screen_up, towards]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot(axis: V3, angle: f64) -> [[f64; 3]; 3] {
        let [x, y, z] = normalise(axis);
        let (c, s) = (angle.cos(), angle.sin());
        let t = 1.0 - c;
        [
            [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
        ]
    }

    fn cloud() -> Vec<V3> {
        // deterministic scattered points, not on a plane
        (0..40)
            .map(|k| {
                let t = k as f64;
                [
                    (t * 0.37).sin() * 2.0,
                    (t * 0.91).cos(),
                    (t * 0.23).sin() * 0.5 + t * 0.01,
                ]
            })
            .collect()
    }

    #[test]
    fn kabsch_recovers_a_known_rotation_and_translation() {
        let r = rot([0.3, -1.0, 0.5], 2.1);
        let motion = Rigid {
            rotation: r,
            translation: [4.0, -2.0, 0.5],
        };
        let from = cloud();
        let to: Vec<V3> = from.iter().map(|&p| motion.apply(p)).collect();
        let fit = kabsch(&from, &to).unwrap();
        for (got, want) in fit.rotation.iter().flatten().zip(r.iter().flatten()) {
            assert!((got - want).abs() < 1e-9, "{:?}", fit.rotation);
        }
        for (got, want) in fit.translation.iter().zip(&motion.translation) {
            assert!((got - want).abs() < 1e-9);
        }
    }

    #[test]
    fn kabsch_refuses_a_reflection() {
        // the points mirrored (x ↦ −x): the least-squares orthogonal fit
        // would be the mirror; the answer must stay a rotation (det +1)
        let from = cloud();
        let to: Vec<V3> = from.iter().map(|p| [-p[0], p[1], p[2]]).collect();
        let fit = kabsch(&from, &to).unwrap();
        let r = fit.rotation;
        let det = dot(r[0], cross(r[1], r[2]));
        assert!((det - 1.0).abs() < 1e-9, "det {det}");
        // and it is orthonormal
        for (i, ri) in r.iter().enumerate() {
            for (j, rj) in r.iter().enumerate() {
                let d = dot(*ri, *rj);
                assert!((d - f64::from(u8::from(i == j))).abs() < 1e-9);
            }
        }
        // too few or degenerate points: no fit
        assert!(kabsch(&from[..2], &to[..2]).is_none());
        let line: Vec<V3> = (0..5).map(|k| [k as f64, 0.0, 0.0]).collect();
        assert!(kabsch(&line, &line).is_none());
    }

    /// A box-ish figure: points filling an axis-aligned box of the given
    /// extents (a stand-in for a shape's bounding volume).
    fn boxy(e: V3) -> Vec<V3> {
        let mut p = Vec::new();
        for i in 0..=6 {
            for j in 0..=6 {
                for k in 0..=6 {
                    p.push([
                        e[0] * i as f64 / 6.0,
                        e[1] * j as f64 / 6.0,
                        e[2] * k as f64 / 6.0,
                    ]);
                }
            }
        }
        p
    }

    #[test]
    fn a_standing_figure_stays_upright_and_front_shows_its_breadth() {
        // a dancer in a Y-up file: 1.96 tall (Y), 0.86 wide (X), 0.5 deep (Z)
        let p = boxy([0.86, 1.96, 0.5]);
        let up = up_axis(&p);
        assert_eq!(up, [0.0, 1.0, 0.0]);
        let auto = camera(&p, up, View::Auto);
        assert!(auto[1][1] > 0.999, "screen up is the figure's up: {auto:?}");
        let front = camera(&p, up, View::Front);
        // the front view looks along the depth (Z) and shows the width (X)
        assert!(front[2][2].abs() > 0.999, "{front:?}");
        assert!(front[0][0].abs() > 0.999, "{front:?}");
        assert_eq!(auto, front, "auto is the front of a standing figure");
        let side = camera(&p, up, View::Side);
        assert!(
            side[2][0].abs() > 0.999,
            "the profile looks along X: {side:?}"
        );
        let back = camera(&p, up, View::Back);
        assert!(dot(back[2], front[2]) < -0.999);
        // turned to face X (deeper than wide along Z, as pdance's dancer):
        // Z is then the middle extent, and only the round-section rule keeps
        // her standing; the front now looks along X
        let turned = boxy([0.5, 1.96, 0.86]);
        assert_eq!(up_axis(&turned), [0.0, 1.0, 0.0]);
        let front = camera(&turned, [0.0, 1.0, 0.0], View::Front);
        assert!(front[2][0].abs() > 0.999, "{front:?}");
    }

    #[test]
    fn a_quadruped_stands_on_its_feet_and_auto_shows_its_profile() {
        // TOSCA's cat (Z-up): 200 long along Y, 94 high along Z, 33 wide along X
        let p = boxy([33.0, 200.0, 94.0]);
        let up = up_axis(&p);
        assert_eq!(up, [0.0, 0.0, 1.0]);
        let auto = camera(&p, up, View::Auto);
        assert!(auto[1][2] > 0.999);
        let side = camera(&p, up, View::Side);
        assert_eq!(auto, side, "auto is the profile of a long figure");
        assert!(
            side[2][0].abs() > 0.999,
            "the profile looks across its width"
        );
        let front = camera(&p, up, View::Front);
        assert!(
            front[2][1].abs() > 0.999,
            "the front looks along its length"
        );
        // a Y-up horse (Horse Gallop): 2.1 long along Z, 1.35 high along Y
        assert_eq!(up_axis(&boxy([0.41, 1.35, 2.12])), [0.0, 1.0, 0.0]);
        // TOSCA's people, arms spread along X, standing along Z
        assert_eq!(up_axis(&boxy([161.0, 32.0, 167.0])), [0.0, 0.0, 1.0]);
    }

    #[test]
    fn every_camera_is_a_right_handed_orthonormal_frame() {
        let p = boxy([0.86, 1.96, 0.5]);
        for view in [View::Auto, View::Front, View::Side, View::Top, View::Back] {
            let [r, u, t] = camera(&p, [0.0, 1.0, 0.0], view);
            for (a, b) in [(r, u), (u, t), (r, t)] {
                assert!(dot(a, b).abs() < 1e-9, "{view:?}");
            }
            let c = cross(r, u);
            assert!(dot(c, t) > 0.999, "{view:?}: right × up = towards");
        }
    }
}
