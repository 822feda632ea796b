//! The whole load-and-validate path, then preparation and sampling: the
//! first byte picks the format; whatever loads must prepare and sample
//! without a panic or a non-finite number.
#![no_main]
use isocorr::mesh::io::{parse_bytes, Format};
use isocorr::mesh::{validate, LoadOptions};
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else { return };
    let format = [Format::Off, Format::Obj, Format::Ply][pick as usize % 3];
    let Ok(mesh) = parse_bytes(rest, format) else { return };
    let Ok((mesh, _, _)) = validate(mesh, &LoadOptions { largest_component: pick & 4 != 0 }) else { return };
    if mesh.n_vertices() > 20_000 {
        return;
    }
    let p = PreparedMesh::new(mesh);
    assert!(p.diameter_estimate.is_finite() && p.area.is_finite());
    assert!(p.curvature.iter().all(|k| k.is_finite()));
    if let Ok(s) = p.sample(Spacing::Radius(0.25)) {
        let g = p.base_geodesics(&s, false, isocorr::Parallelism::Sequential);
        assert!(g.normalised.iter().all(|d| d.is_finite()));
    }
});
