//! A bounded fuzz smoke for CI (no nightly needed): deterministic random
//! mutations of valid OFF, OBJ and PLY files — byte flips, truncations,
//! deleted and duplicated lines, spliced tokens — must each end in a mesh
//! or a clear error, never a panic; a mesh that loads must go through
//! preparation and sampling without a panic or a NaN.

use isocorr::mesh::io::{parse_bytes, to_obj, to_off, to_ply, Format, PlyEncoding};
use isocorr::mesh::{validate, LoadOptions};
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() as usize) % n.max(1)
    }
}

const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-1",
    "0",
    "4294967296",
    "1e400",
    "x",
    "",
    "3 0 0 0",
    "\n",
    "end_header\n",
    "ply",
    "OFF",
    "99999999999999",
];

fn mutate(base: &[u8], rng: &mut Lcg) -> Vec<u8> {
    let mut b = base.to_vec();
    for _ in 0..1 + rng.below(3) {
        match rng.below(6) {
            0 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
            1 => b.truncate(rng.below(b.len() + 1)),
            2 => {
                // delete or duplicate a line
                let lines: Vec<&[u8]> = b.split(|&c| c == b'\n').collect();
                let k = rng.below(lines.len());
                let dup = rng.below(2) == 0;
                let mut out = Vec::new();
                for (i, l) in lines.iter().enumerate() {
                    if i == k && !dup {
                        continue;
                    }
                    out.extend_from_slice(l);
                    out.push(b'\n');
                    if i == k && dup {
                        out.extend_from_slice(l);
                        out.push(b'\n');
                    }
                }
                b = out;
            }
            3 if !b.is_empty() => {
                let i = rng.below(b.len());
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                b.splice(i..(i + rng.below(6)).min(b.len()), t.iter().copied());
            }
            4 if !b.is_empty() => {
                let i = rng.below(b.len());
                let v = (rng.next() & 0xff) as u8;
                b.insert(i, v);
            }
            _ => b.extend((0..rng.below(40)).map(|_| (rng.next() & 0xff) as u8)),
        }
    }
    b
}

#[test]
fn mutated_files_never_panic() {
    let mesh = isocorr::synth::uv_sphere(1.0, 6, 10);
    let cases = [
        (Format::Off, to_off(&mesh)),
        (Format::Obj, to_obj(&mesh)),
        (Format::Ply, to_ply(&mesh, PlyEncoding::Ascii)),
        (Format::Ply, to_ply(&mesh, PlyEncoding::BinaryLittleEndian)),
        (Format::Ply, to_ply(&mesh, PlyEncoding::BinaryBigEndian)),
    ];
    let mut rng = Lcg(2026);
    let (mut loaded, mut refused) = (0, 0);
    for (format, bytes) in &cases {
        for round in 0..4000 {
            let m = mutate(bytes, &mut rng);
            let outcome = std::panic::catch_unwind(|| {
                let mesh = parse_bytes(&m, *format)?;
                let (mesh, _, _) = validate(mesh, &LoadOptions::default())?;
                Ok::<_, isocorr::mesh::io::MeshErrorKind>(mesh)
            });
            let Ok(result) = outcome else {
                panic!(
                    "{format:?} mutation {round} panicked; input: {:?}",
                    String::from_utf8_lossy(&m)
                );
            };
            match result {
                Err(_) => refused += 1,
                Ok(mesh) => {
                    loaded += 1;
                    let ok = std::panic::catch_unwind(|| {
                        let p = PreparedMesh::new(mesh, isocorr::Parallelism::Rayon);
                        assert!(p.diameter_estimate.is_finite() && p.area.is_finite());
                        assert!(p.curvature.iter().all(|k| k.is_finite()));
                        if let Ok(s) = p.sample(Spacing::Radius(0.3)) {
                            let g = p.base_geodesics(&s, false, isocorr::Parallelism::Sequential);
                            assert!(g.normalised.iter().all(|d| !d.is_nan()));
                        }
                    });
                    assert!(ok.is_ok(), "{format:?} mutation {round}: a mesh that loaded panicked later; input: {:?}", String::from_utf8_lossy(&m));
                }
            }
        }
    }
    eprintln!("mutation smoke: {loaded} loaded, {refused} refused with an error");
    assert!(refused > 0 && loaded > 0);
}
