//! The meshes a manifest row (or a result file) names: a mesh file, read,
//! validated and oriented, or a built-in shape.

use crate::mesh::io::{read_mesh, LoadedMesh, MeshError};
use crate::mesh::{LoadOptions, MeshWarning, TriMesh};
use crate::synth;
use std::path::Path;

/// Prefix of a built-in mesh name: `builtin:creature:N` is pose N of the
/// built-in creature (usable wherever a manifest or result names a mesh).
pub const BUILTIN_CREATURE: &str = "builtin:creature:";

/// A named mesh could not be had.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// `builtin:creature:X` with X not a pose number.
    #[error("{name:?}: the pose of a built-in creature must be a number")]
    BadBuiltin {
        /// The name as given.
        name: String,
    },
    /// The mesh file is unreadable or invalid.
    #[error(transparent)]
    Mesh(#[from] MeshError),
}

/// The mesh a name stands for: a built-in name, else the mesh file `file`
/// (read and validated with `opts`, then oriented, see [`orient`]), with its
/// warnings (not printed).
pub fn named_mesh(
    name: &str,
    file: &Path,
    opts: &LoadOptions,
) -> Result<(TriMesh, Vec<MeshWarning>), InputError> {
    if let Some(n) = name.strip_prefix(BUILTIN_CREATURE) {
        let pose: u32 = n.parse().map_err(|_| InputError::BadBuiltin {
            name: name.to_string(),
        })?;
        return Ok((synth::creature(&synth::Pose::numbered(pose)), Vec::new()));
    }
    let l = read_oriented(file, opts)?;
    Ok((l.mesh, l.warnings))
}

/// Read and validate a mesh file and orient its faces ([`orient`]);
/// warnings are returned, not printed.
pub fn read_oriented(path: &Path, opts: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    let mut l = read_mesh(path, opts)?;
    orient(&mut l.mesh, &mut l.warnings);
    Ok(l)
}

/// Orient the faces of a loaded mesh consistently (outward where closed)
/// and say so: the match's left/right criterion reads normals of oriented
/// faces, and the pictures shade by them. Replaces the loader's
/// inconsistent-orientation warning, which the repair makes stale, unless
/// a component could not be oriented.
pub fn orient(mesh: &mut TriMesh, warnings: &mut Vec<MeshWarning>) {
    let r = crate::geometry::orient_faces(mesh);
    if r.flipped.is_empty() && r.non_orientable == 0 {
        return;
    }
    if r.non_orientable == 0 {
        warnings.retain(|w| !matches!(w, MeshWarning::InconsistentOrientation { .. }));
    }
    warnings.push(MeshWarning::FacesReoriented {
        count: r.flipped.len(),
        first: r.flipped.iter().take(10).copied().collect(),
        non_orientable: r.non_orientable,
    });
}
