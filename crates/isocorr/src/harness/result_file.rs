//! A result file (`isocorr match`, `demo`, `eval`: RESULT.json) read back
//! and checked once, whole, before anything indexes with it: every reader
//! (render, the HTML page, `eval --resume`) takes a [`ResultFile`], so a
//! corrupted or hand-edited file is refused with a message naming it
//! (exit 3) instead of panicking deep inside a picture.

use crate::mesh::{LoadOptions, TriMesh};
use serde_json::Value;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// A result file that cannot be used; each names the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ResultFileError {
    /// The JSON is not a whole, consistent result.
    #[error("{}: not a valid result file: {what}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// What is wrong, naming the field.
        what: String,
    },
    /// The result has no map under the key asked for.
    #[error("{}: has no map '{key}'{why}", file.display())]
    NoMap {
        /// The file.
        file: PathBuf,
        /// The key asked for.
        key: String,
        /// Why it is missing, when known (`: the match ran with --no-refine`).
        why: &'static str,
    },
    /// The meshes given are not those the result was made on.
    #[error("{}: made on a {side} mesh of {recorded} vertices, but the {side} mesh given has {given}: is this the right result for these meshes?", file.display())]
    OtherMesh {
        /// The file.
        file: PathBuf,
        /// `source` or `target`.
        side: &'static str,
        /// The vertex count the result records.
        recorded: usize,
        /// The vertex count of the mesh given.
        given: usize,
    },
}

type Res<T> = Result<T, ResultFileError>;

/// The maps a result holds, in the order pages show them, with their labels.
pub const MAPS: [(&str, &str); 5] = [
    ("refined", "refined"),
    ("one_to_one", "final one-to-one"),
    ("many_to_one", "final many-to-one"),
    ("initial_one_to_one", "initial one-to-one"),
    ("spectral_baseline", "spectral baseline"),
];

/// One mesh as the result records it.
#[derive(Debug, Clone)]
pub struct Side {
    /// Its file, or a built-in name (`builtin:creature:N`).
    pub path: String,
    /// Its vertex count.
    pub vertices: usize,
    /// Base vertices (mesh vertex ids), in sampling order.
    pub bases: Vec<u32>,
    /// Per base, the other bases within its neighbourhood (mesh vertex
    /// ids); empty lists when the result has none.
    pub neighbours: Vec<Vec<u32>>,
}

/// One map of a result, with its per-pair errors.
#[derive(Debug, Clone)]
pub struct ResultMap {
    /// Its key in `maps` (`many_to_one`, …).
    pub key: &'static str,
    /// Its label in pictures and pages.
    pub label: &'static str,
    /// `(source vertex, target vertex)` pairs; sources are source bases,
    /// targets are target bases (any target vertex for `refined`).
    pub pairs: Vec<(u32, u32)>,
    /// Per pair, d_iso normalised by the diameters (not yet by r); empty
    /// when the result gives none (allowed for `refined` only).
    pub d_iso: Vec<f64>,
    /// Per pair, the ground-truth error normalised by the target diameter
    /// (not yet by r), `None` where unknown; `None` as a whole without
    /// ground truth.
    pub d_grd: Option<Vec<Option<f64>>>,
    /// Its headline measures (`measures.KEY`), where recorded.
    pub headline: Headline,
}

/// A map's headline measures as `measures.KEY` records them.
#[derive(Debug, Clone, Default)]
pub struct Headline {
    /// D_iso in multiples of r.
    pub d_iso_r: Option<f64>,
    /// D_grd in multiples of r.
    pub d_grd_r: Option<f64>,
    /// Princeton mean error (geodesic / sqrt(target area)).
    pub princeton_mean: Option<f64>,
}

impl Headline {
    fn read(v: &Value) -> Headline {
        let f = |k: &str| v[k].as_f64().filter(|x| x.is_finite());
        Headline {
            d_iso_r: f("D_iso_r"),
            d_grd_r: f("D_grd_r"),
            princeton_mean: f("princeton_mean"),
        }
    }

    /// `D_iso 0.378 r · D_grd 0.294 r · Princeton 0.0272`, the known ones.
    pub fn text(&self) -> String {
        let mut parts = Vec::new();
        if let Some(x) = self.d_iso_r {
            parts.push(format!("D_iso {x:.3} r"));
        }
        if let Some(x) = self.d_grd_r {
            parts.push(format!("D_grd {x:.3} r"));
        }
        if let Some(x) = self.princeton_mean {
            parts.push(format!("Princeton {x:.4}"));
        }
        if parts.is_empty() {
            "no measures recorded".into()
        } else {
            parts.join(" · ")
        }
    }
}

/// The dense map of a result (`maps.dense`): a target vertex for every
/// source vertex.
#[derive(Debug, Clone)]
pub struct DenseResult {
    /// `target_of[source vertex] = target vertex`, length = source vertices.
    pub target_of: Vec<u32>,
    /// Per source vertex, the ground-truth error normalised by the target
    /// diameter (`pair_errors.dense.d_grd`; `None` unknown), when given.
    pub d_grd: Option<Vec<Option<f64>>>,
    /// Its headline measures (`measures.dense`).
    pub headline: Headline,
}

/// A checked result file.
#[derive(Debug, Clone)]
pub struct ResultFile {
    /// The source mesh as recorded.
    pub source: Side,
    /// The target mesh as recorded.
    pub target: Side,
    /// Sampling radius r, as a fraction of the diameter.
    pub radius: f64,
    /// How the meshes were loaded (`--largest-component`): readers load
    /// them the same way, so that the vertex ids mean the same vertices.
    pub load: LoadOptions,
    /// The maps present, in [`MAPS`] order.
    pub maps: Vec<ResultMap>,
    /// The dense map, when present.
    pub dense: Option<DenseResult>,
    /// The key of the map the result reports (`result_map`), when given.
    pub result_map: Option<String>,
}

fn bad(path: &Path, msg: impl std::fmt::Display) -> ResultFileError {
    ResultFileError::Invalid {
        file: path.to_path_buf(),
        what: msg.to_string(),
    }
}

fn id(v: &Value) -> Option<u32> {
    v.as_u64().and_then(|x| u32::try_from(x).ok())
}

fn side(value: &Value, name: &str, path: &Path) -> Res<Side> {
    let v = &value[name];
    let file = v["path"]
        .as_str()
        .ok_or_else(|| bad(path, format!("no {name}.path")))?
        .to_string();
    let vertices = v["vertices"]
        .as_u64()
        .filter(|&n| n > 0 && n <= u32::MAX as u64)
        .ok_or_else(|| {
            bad(
                path,
                format!("{name}.vertices is not a positive vertex count"),
            )
        })? as usize;
    let ids = |list: &Value, what: &str| -> Res<Vec<u32>> {
        let a = list
            .as_array()
            .ok_or_else(|| bad(path, format!("{what} is not a list of vertex ids")))?;
        a.iter()
            .enumerate()
            .map(|(k, x)| match id(x) {
                Some(i) if (i as usize) < vertices => Ok(i),
                _ => Err(bad(
                    path,
                    format!(
                        "{what}[{k}] = {x} is not a vertex of the {vertices}-vertex {name} mesh"
                    ),
                )),
            })
            .collect()
    };
    let bases = ids(&v["bases"], &format!("{name}.bases"))?;
    if bases.is_empty() {
        return Err(bad(path, format!("{name}.bases is empty")));
    }
    let neighbours = match &v["neighbours"] {
        Value::Null => vec![Vec::new(); bases.len()],
        Value::Array(n) if n.len() == bases.len() => n
            .iter()
            .enumerate()
            .map(|(b, w)| ids(w, &format!("{name}.neighbours[{b}]")))
            .collect::<Res<_>>()?,
        Value::Array(n) => {
            return Err(bad(
                path,
                format!(
                    "{name}.neighbours has {} lists for {} bases",
                    n.len(),
                    bases.len()
                ),
            ))
        }
        _ => return Err(bad(path, format!("{name}.neighbours is not a list"))),
    };
    // neighbours are bases of the same mesh (W(s) in mesh vertex ids)
    let base_set: HashSet<u32> = bases.iter().copied().collect();
    for (b, w) in neighbours.iter().enumerate() {
        if let Some(x) = w.iter().find(|x| !base_set.contains(x)) {
            return Err(bad(
                path,
                format!("{name}.neighbours[{b}] holds vertex {x}, which is not a base of the {name} mesh"),
            ));
        }
    }
    Ok(Side {
        path: file,
        vertices,
        bases,
        neighbours,
    })
}

/// A per-pair error: a finite non-negative number.
fn error_value(x: &Value) -> Option<f64> {
    x.as_f64().filter(|e| e.is_finite() && *e >= 0.0)
}

/// A per-vertex or per-pair error list: numbers ≥ 0 or null (unknown).
fn errors_list(a: &[Value], key: &str, path: &Path) -> Res<Vec<Option<f64>>> {
    a.iter()
        .enumerate()
        .map(|(k, x)| match x {
            Value::Null => Ok(None),
            x => error_value(x).map(Some).ok_or_else(|| {
                bad(
                    path,
                    format!("pair_errors.{key}.d_grd[{k}] = {x} is not an error"),
                )
            }),
        })
        .collect()
}

/// `maps.dense` (an array indexed by source vertex, each a target vertex)
/// and its per-vertex errors, checked.
fn dense_map(value: &Value, source: &Side, target: &Side, path: &Path) -> Res<Option<DenseResult>> {
    let list = match &value["maps"]["dense"] {
        Value::Null => return Ok(None),
        Value::Array(a) => a,
        _ => return Err(bad(path, "maps.dense is not a list of target vertices")),
    };
    if list.len() != source.vertices {
        return Err(bad(
            path,
            format!(
                "maps.dense has {} entries for the {} source vertices",
                list.len(),
                source.vertices
            ),
        ));
    }
    let target_of = list
        .iter()
        .enumerate()
        .map(|(v, x)| match id(x) {
            Some(t) if (t as usize) < target.vertices => Ok(t),
            _ => Err(bad(
                path,
                format!(
                    "maps.dense[{v}] = {x} is not a vertex of the {}-vertex target mesh",
                    target.vertices
                ),
            )),
        })
        .collect::<Res<Vec<u32>>>()?;
    let d_grd = match &value["pair_errors"]["dense"]["d_grd"] {
        Value::Null => None,
        Value::Array(a) if a.len() == source.vertices => Some(errors_list(a, "dense", path)?),
        Value::Array(a) => {
            return Err(bad(
                path,
                format!(
                    "pair_errors.dense.d_grd has {} entries for the {} source vertices",
                    a.len(),
                    source.vertices
                ),
            ))
        }
        _ => return Err(bad(path, "pair_errors.dense.d_grd is not a list")),
    };
    Ok(Some(DenseResult {
        target_of,
        d_grd,
        headline: Headline::read(&value["measures"]["dense"]),
    }))
}

impl ResultFile {
    /// Check a result's JSON (`path` names it in messages): every map pair
    /// joins a source base to a target base, every base is a vertex of its
    /// mesh, every per-pair error list has one entry per pair, r is
    /// positive.
    pub fn check(value: &Value, path: &Path) -> Res<ResultFile> {
        if !value.is_object() {
            return Err(bad(path, "not a JSON object"));
        }
        let source = side(value, "source", path)?;
        let target = side(value, "target", path)?;
        let radius = value["radius"]
            .as_f64()
            .filter(|r| r.is_finite() && *r > 0.0)
            .ok_or_else(|| bad(path, "radius is not a positive number"))?;
        let largest_component = match &value["options"]["largest_component"] {
            // results written before the option was recorded
            Value::Null => false,
            Value::Bool(b) => *b,
            other => {
                return Err(bad(
                    path,
                    format!("options.largest_component is {other}, not true or false"),
                ))
            }
        };
        let (sb, tb): (HashSet<u32>, HashSet<u32>) = (
            source.bases.iter().copied().collect(),
            target.bases.iter().copied().collect(),
        );
        let mut maps = Vec::new();
        for (key, label) in MAPS {
            let list = &value["maps"][key];
            if list.is_null() {
                continue;
            }
            let list = list
                .as_array()
                .ok_or_else(|| bad(path, format!("maps.{key} is not a list of pairs")))?;
            let mut pairs = Vec::with_capacity(list.len());
            for (k, p) in list.iter().enumerate() {
                let pair = p
                    .as_array()
                    .filter(|a| a.len() == 2)
                    .and_then(|a| Some((id(&a[0])?, id(&a[1])?)))
                    .ok_or_else(|| {
                        bad(path, format!("maps.{key}[{k}] = {p} is not two vertex ids"))
                    })?;
                let target_ok = if key == "refined" {
                    (pair.1 as usize) < target.vertices
                } else {
                    tb.contains(&pair.1)
                };
                if key == "refined" && !(sb.contains(&pair.0) && target_ok) {
                    return Err(bad(
                        path,
                        format!(
                            "maps.refined[{k}] = [{}, {}] does not join a source base to a vertex of the {}-vertex target mesh",
                            pair.0, pair.1, target.vertices
                        ),
                    ));
                }
                if !sb.contains(&pair.0) || !target_ok {
                    return Err(bad(
                        path,
                        format!(
                            "maps.{key}[{k}] = [{}, {}] does not join a source base to a target base",
                            pair.0, pair.1
                        ),
                    ));
                }
                pairs.push(pair);
            }
            let errors = &value["pair_errors"][key];
            let fits = |what: &str, a: &[Value]| {
                if a.len() == pairs.len() {
                    Ok(())
                } else {
                    Err(bad(
                        path,
                        format!(
                            "pair_errors.{key}.{what} has {} entries for the {} pairs of maps.{key}",
                            a.len(),
                            pairs.len()
                        ),
                    ))
                }
            };
            let empty = Vec::new();
            let d_iso = match &errors["d_iso"] {
                // the refined map's per-pair distortions are optional
                Value::Null if key == "refined" => &empty,
                v => v
                    .as_array()
                    .ok_or_else(|| bad(path, format!("pair_errors.{key}.d_iso is not a list")))?,
            };
            if !d_iso.is_empty() || key != "refined" {
                fits("d_iso", d_iso)?;
            }
            let d_iso = d_iso
                .iter()
                .enumerate()
                .map(|(k, x)| {
                    error_value(x).ok_or_else(|| {
                        bad(
                            path,
                            format!("pair_errors.{key}.d_iso[{k}] = {x} is not a distortion"),
                        )
                    })
                })
                .collect::<Res<Vec<f64>>>()?;
            let d_grd = match &errors["d_grd"] {
                Value::Null => None,
                Value::Array(a) => {
                    fits("d_grd", a)?;
                    Some(errors_list(a, key, path)?)
                }
                _ => return Err(bad(path, format!("pair_errors.{key}.d_grd is not a list"))),
            };
            maps.push(ResultMap {
                key,
                label,
                pairs,
                d_iso,
                d_grd,
                headline: Headline::read(&value["measures"][key]),
            });
        }
        let dense = dense_map(value, &source, &target, path)?;
        if maps.is_empty() && dense.is_none() {
            return Err(bad(path, "it holds no map"));
        }
        Ok(ResultFile {
            source,
            target,
            radius,
            load: LoadOptions { largest_component },
            maps,
            dense,
            result_map: value["result_map"].as_str().map(str::to_string),
        })
    }

    /// The map stored under `key`.
    pub fn map(&self, key: &str, path: &Path) -> Res<&ResultMap> {
        self.maps
            .iter()
            .find(|m| m.key == key)
            .ok_or_else(|| ResultFileError::NoMap {
                file: path.to_path_buf(),
                key: key.to_string(),
                // a whole result without this map: say why it is missing
                why: match key {
                    "refined" => ": the match ran with --no-refine",
                    _ => "",
                },
            })
    }

    /// Check that meshes are the ones the result was made on (by vertex
    /// count: the ids index them).
    pub fn check_meshes(&self, path: &Path, source: &TriMesh, target: &TriMesh) -> Res<()> {
        for (name, side, mesh) in [
            ("source", &self.source, source),
            ("target", &self.target, target),
        ] {
            if mesh.n_vertices() != side.vertices {
                return Err(ResultFileError::OtherMesh {
                    file: path.to_path_buf(),
                    side: name,
                    recorded: side.vertices,
                    given: mesh.n_vertices(),
                });
            }
        }
        Ok(())
    }
}
