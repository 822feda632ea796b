//! The manifest of `eval`: a CSV file, one pair per line (format in
//! [`FORMAT`]), parsed whole before any pair runs so that a bad line
//! stops the run at once, naming its line.

use crate::geodesic::Method;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The manifest format (`isocorr help eval` shows it).
pub const FORMAT: &str = "\
MANIFEST FORMAT
  A CSV file, one pair per line, with a header line naming the columns (in any order):
    name,source,target,ground_truth      required
    group                                optional; without it, a pair's group is the name of the
                                         parent folder of its source file (`builtin` for built-in
                                         shapes): summary.md has one table per group
    landmarks,symmetry                   optional; TOSCA-style .pid and .sym.info files of the source,
                                         for the left/right flip check (both or neither)
    radius,bases,dims,max_iters          optional per-row options, as --radius, --bases, --dims,
                                         --max-iters of `isocorr match` (empty cell: the default)
    largest_component                    optional; `true` keeps each mesh's largest component
    allow_reflection                     optional; `true` accepts mirror-image maps, as
                                         --allow-reflection of `isocorr match`
    starts                               optional; EM starts, as --starts (1: the paper's single start)
    table3                               optional; puts the pair in a category of the paper's
                                         Table 3: within_humans, within_animals or across_humans
  No quoting: cells must not contain commas. Empty lines and lines starting with # are skipped.
  name: letters, digits, '-', '_' and '.', unique; the result goes to OUT/pairs/NAME.json.
  source, target: mesh files relative to the manifest's folder; `$ISOCORR_DATA/...` is resolved in
    the data folder (--data, else the ISOCORR_DATA variable, else ../shared/data);
    `builtin:creature:N` is pose N of the built-in creature.
  ground_truth: `identity` (same vertex order), `none`, or a file of `source_vertex target_vertex`
    lines (0-based).

  Example:
    name,group,source,target,ground_truth,bases
    cat0-cat2,tosca,$ISOCORR_DATA/tosca/cat0.off,$ISOCORR_DATA/tosca/cat2.off,identity,100

  --resume keeps a result only if it was made from the same row (every cell but name and group):
  rows whose cells changed are run again.

  --shard K/N runs rows i (0-based, in manifest order, comment lines not counted) with
  i % N == K - 1; `isocorr eval-merge` joins the N shard folders (docs/scale-out.md).
";

/// A manifest that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file could not be read.
    #[error("{}: cannot read manifest: {error}", file.display())]
    Read {
        /// The manifest.
        file: PathBuf,
        /// Why (not a `#[source]`: the message holds it).
        error: std::io::Error,
    },
    /// A line breaks a rule of [`FORMAT`].
    #[error("{}: line {line}: {message}", file.display())]
    Line {
        /// The manifest.
        file: PathBuf,
        /// 1-based line number (1 for the header and an empty file).
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// A category of the paper's Table 3 (manifest column `table3`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Table3 {
    /// Two poses of one human (David, Michael).
    WithinHumans,
    /// Two poses of one animal (cat, dog, wolf, horse).
    WithinAnimals,
    /// Two different humans.
    AcrossHumans,
}

impl Table3 {
    /// Every category, in the paper's row order.
    pub const ALL: [Table3; 3] = [
        Table3::AcrossHumans,
        Table3::WithinHumans,
        Table3::WithinAnimals,
    ];

    /// The manifest spelling.
    pub fn name(self) -> &'static str {
        match self {
            Table3::WithinHumans => "within_humans",
            Table3::WithinAnimals => "within_animals",
            Table3::AcrossHumans => "across_humans",
        }
    }

    /// A manifest `table3` cell.
    pub fn parse(cell: &str) -> Result<Self, String> {
        Table3::ALL
            .into_iter()
            .find(|c| c.name() == cell)
            .ok_or_else(|| {
                format!(
                    "'table3' must be one of within_humans, within_animals, across_humans (or empty), got {cell:?}"
                )
            })
    }
}

/// One manifest row, as written (empty optional cells are `None`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// 1-based line in the manifest.
    pub line: usize,
    /// Unique; the result goes to `pairs/NAME.json`.
    pub name: String,
    /// The summary's table (default: the source file's folder name).
    pub group: String,
    /// Source mesh cell, as written.
    pub source: String,
    /// Target mesh cell, as written.
    pub target: String,
    /// `identity`, `none` or a file, as written.
    pub ground_truth: String,
    /// Source landmarks (`.pid`), for the flip check.
    pub landmarks: Option<String>,
    /// Their symmetry (`.sym.info`).
    pub symmetry: Option<String>,
    /// Sampling radius r (fraction of the diameter).
    pub radius: Option<f64>,
    /// Target number of bases N.
    pub bases: Option<usize>,
    /// Spectral dimension M.
    pub dims: Option<usize>,
    /// Most EM iterations.
    pub max_iters: Option<usize>,
    /// Keep each mesh's largest component.
    pub largest_component: bool,
    /// Accept mirror-image maps.
    pub allow_reflection: bool,
    /// EM starts.
    pub starts: Option<usize>,
    /// The paper's Table 3 category.
    pub table3: Option<Table3>,
}

impl Row {
    /// Everything of the row that shapes its result (all but its line,
    /// name and group) and the run's options that do (`geodesics`,
    /// `truth_geodesics`, `dense`), as written: stored in the result as
    /// `eval_row` so that `--resume` can tell a stale result from a
    /// finished one.
    pub fn key(
        &self,
        geodesics: Method,
        truth_geodesics: Method,
        dense: bool,
    ) -> serde_json::Value {
        serde_json::json!({
            "source": self.source,
            "target": self.target,
            "ground_truth": self.ground_truth,
            "landmarks": self.landmarks,
            "symmetry": self.symmetry,
            "radius": self.radius,
            "bases": self.bases,
            "dims": self.dims,
            "max_iters": self.max_iters,
            "largest_component": self.largest_component,
            "allow_reflection": self.allow_reflection,
            "starts": self.starts,
            "geodesics": geodesics,
            "truth_geodesics": truth_geodesics,
            "dense": dense,
        })
    }
}

/// A parsed manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The file, as given (relative paths in it are relative to its folder).
    pub path: PathBuf,
    /// Its rows, in file order.
    pub rows: Vec<Row>,
}

/// The group of a row without a `group` cell: the name of the folder that
/// holds its source file (`builtin` for built-in shapes, `.` when the
/// path has no folder).
fn default_group(source: &str) -> String {
    if source.starts_with("builtin:") {
        return "builtin".into();
    }
    Path::new(source)
        .parent()
        .and_then(|d| d.file_name())
        .map(|d| d.to_string_lossy().into_owned())
        .unwrap_or_else(|| ".".into())
}

impl Manifest {
    /// Read and parse a manifest file.
    pub fn read(path: &Path) -> Result<Manifest, ManifestError> {
        let text = std::fs::read_to_string(path).map_err(|error| ManifestError::Read {
            file: path.to_path_buf(),
            error,
        })?;
        Manifest::parse(&text, path)
    }

    /// The folder its relative paths start from.
    pub fn dir(&self) -> PathBuf {
        self.path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
    }

    /// Parse a manifest's text; `path` names it in errors and is kept.
    pub fn parse(text: &str, path: &Path) -> Result<Manifest, ManifestError> {
        let bad = |line: usize, msg: &dyn std::fmt::Display| ManifestError::Line {
            file: path.to_path_buf(),
            line,
            message: msg.to_string(),
        };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (_, header) = lines.next().ok_or_else(|| bad(1, &"empty manifest"))?;
        let cols: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        for required in ["name", "source", "target", "ground_truth"] {
            if !cols.iter().any(|c| c == required) {
                return Err(bad(
                    1,
                    &format!("the header needs a '{required}' column (found {cols:?})"),
                ));
            }
        }
        let mut rows = Vec::new();
        let mut names = std::collections::BTreeSet::new();
        for (i, l) in lines {
            let line = i + 1;
            let cells: Vec<&str> = l.split(',').map(str::trim).collect();
            if cells.len() != cols.len() {
                return Err(bad(
                    line,
                    &format!("{} cells, the header has {}", cells.len(), cols.len()),
                ));
            }
            let get = |name: &str| {
                cols.iter()
                    .position(|c| c == name)
                    .map(|k| cells[k])
                    .filter(|c| !c.is_empty())
            };
            fn num<T: std::str::FromStr>(
                bad: &dyn Fn(usize, &dyn std::fmt::Display) -> ManifestError,
                line: usize,
                col: &str,
                v: Option<&str>,
            ) -> Result<Option<T>, ManifestError> {
                v.map(|s| {
                    s.parse::<T>()
                        .map_err(|_| bad(line, &format!("'{col}' is not a number: {s:?}")))
                })
                .transpose()
            }
            let name = get("name")
                .ok_or_else(|| bad(line, &"empty name"))?
                .to_string();
            if !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
            {
                return Err(bad(
                    line,
                    &format!("name {name:?} may hold only letters, digits, '-', '_' and '.'"),
                ));
            }
            if !names.insert(name.clone()) {
                return Err(bad(line, &format!("name {name:?} appears twice")));
            }
            let source = get("source")
                .ok_or_else(|| bad(line, &"empty source"))?
                .to_string();
            // an optional true/false cell (empty: false)
            let flag = |col: &str| match get(col) {
                None | Some("false") => Ok(false),
                Some("true") => Ok(true),
                Some(other) => Err(bad(
                    line,
                    &format!("'{col}' is true or false, not {other:?}"),
                )),
            };
            let allow_reflection = flag("allow_reflection")?;
            let largest_component = flag("largest_component")?;
            rows.push(Row {
                line,
                group: get("group")
                    .map(str::to_string)
                    .unwrap_or_else(|| default_group(&source)),
                source,
                target: get("target")
                    .ok_or_else(|| bad(line, &"empty target"))?
                    .to_string(),
                ground_truth: get("ground_truth").unwrap_or("none").to_string(),
                landmarks: get("landmarks").map(str::to_string),
                symmetry: get("symmetry").map(str::to_string),
                radius: num(&bad, line, "radius", get("radius"))?,
                bases: num(&bad, line, "bases", get("bases"))?,
                dims: num(&bad, line, "dims", get("dims"))?,
                max_iters: num(&bad, line, "max_iters", get("max_iters"))?,
                largest_component,
                allow_reflection,
                starts: num(&bad, line, "starts", get("starts"))?,
                table3: get("table3")
                    .map(Table3::parse)
                    .transpose()
                    .map_err(|e| bad(line, &e))?,
                name,
            });
        }
        Ok(Manifest {
            path: path.to_path_buf(),
            rows,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Manifest, ManifestError> {
        Manifest::parse(text, Path::new("m.csv"))
    }

    /// The line of a parse error, and its message.
    fn error(text: &str) -> (usize, String) {
        match parse(text) {
            Err(ManifestError::Line { line, message, .. }) => (line, message),
            other => panic!("expected a line error, got {other:?}"),
        }
    }

    const HEAD: &str = "name,source,target,ground_truth";

    #[test]
    fn rows_keep_their_order_lines_and_defaults() {
        let m = parse(&format!(
            "# a comment\n{HEAD},radius\n\na,x/s.off,x/t.off,identity,0.1\nb,builtin:creature:1,builtin:creature:2,,\n"
        ))
        .unwrap();
        let names: Vec<&str> = m.rows.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        assert_eq!((m.rows[0].line, m.rows[1].line), (4, 5));
        assert_eq!(m.rows[0].group, "x");
        assert_eq!(m.rows[1].group, "builtin");
        assert_eq!(m.rows[0].radius, Some(0.1));
        assert_eq!(m.rows[1].ground_truth, "none");
    }

    #[test]
    fn each_bad_line_is_named_with_what_is_wrong() {
        assert_eq!(error("").0, 1);
        assert!(error("name,source,target\n")
            .1
            .contains("'ground_truth' column"));
        let cases = [
            ("a,s,t\n", "3 cells, the header has 4"),
            ("a b,s,t,none\n", "may hold only letters"),
            (",s,t,none\n", "empty name"),
            ("a,s,t,none\na,s,t,none\n", "appears twice"),
        ];
        for (rows, want) in cases {
            let (line, message) = error(&format!("{HEAD}\n{rows}"));
            assert!(message.contains(want), "{message}");
            assert_eq!(line, 1 + rows.lines().count(), "{message}");
        }
        let (line, message) = error(&format!("{HEAD},radius\n\na,s,t,none,big\n"));
        assert_eq!(line, 3);
        assert!(message.contains("'radius' is not a number"), "{message}");
        let (_, message) = error(&format!("{HEAD},starts\na,s,t,none,-1\n"));
        assert!(message.contains("'starts' is not a number"), "{message}");
        let (_, message) = error(&format!("{HEAD},allow_reflection\na,s,t,none,yes\n"));
        assert!(message.contains("true or false"), "{message}");
        let (_, message) = error(&format!("{HEAD},table3\na,s,t,none,dogs\n"));
        assert!(message.contains("'table3' must be one of"), "{message}");
    }

    #[test]
    fn an_error_names_the_file_and_the_line() {
        let e = parse(&format!("{HEAD}\na,s,t\n")).unwrap_err();
        assert_eq!(e.to_string(), "m.csv: line 2: 3 cells, the header has 4");
        let e = Manifest::read(Path::new("/no/such/manifest.csv")).unwrap_err();
        assert!(e
            .to_string()
            .starts_with("/no/such/manifest.csv: cannot read manifest:"));
    }
}
