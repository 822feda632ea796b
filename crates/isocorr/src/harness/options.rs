//! The method's options as the command line and a manifest row give them
//! (plain numbers, the CLI's defaults), checked and turned into
//! [`MatchOptions`]: `isocorr match`, each `eval` row and the Python
//! bindings build their options here, so the same numbers mean the same run.

use crate::em::EmOptions;
use crate::geodesic::Method;
use crate::pipeline::MatchOptions;
use crate::sampling::Spacing;
use crate::spectral::{SpectralOptions, MAX_DIMS};

/// The method's settings; [`Default`] is `isocorr match`'s defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct MethodSettings {
    /// Sampling radius r, a fraction of the geodesic diameter in (0, 1];
    /// wins over `bases`. Neither: [`Spacing::default`] (r = 0.07).
    pub radius: Option<f64>,
    /// Target number of bases N (at least 2), searched over r.
    pub bases: Option<usize>,
    /// Spectral dimension M, 1 to [`MAX_DIMS`] (default 6).
    pub dims: usize,
    /// Most EM iterations after the spectral start (default 20).
    pub max_iters: usize,
    /// Accept mirror-image maps (default false).
    pub allow_reflection: bool,
    /// EM starts, at least 1; 1 is the paper's single start (default 64).
    pub starts: usize,
    /// Geodesics of the method (default edge-graph Dijkstra, the paper's).
    pub geodesics: Method,
    /// Geodesics of the ground-truth measures (default fast marching).
    pub truth_geodesics: Method,
    /// Refine the many-to-one map to mesh vertices (default true).
    pub refine: bool,
    /// Memory limit for the match's estimate (meshes, fields, base
    /// matrices, refinement, dense map), MiB (default 16384).
    pub memory_limit_mib: usize,
    /// Screen the EM starts on a coarse sampling above 300 bases
    /// ([`crate::hypotheses::screen`], default true); false runs every
    /// start at full size whatever N.
    pub screen: bool,
}

impl Default for MethodSettings {
    fn default() -> Self {
        MethodSettings {
            radius: None,
            bases: None,
            dims: 6,
            max_iters: 20,
            allow_reflection: false,
            starts: 64,
            geodesics: Method::EdgeDijkstra,
            truth_geodesics: Method::FastMarching,
            refine: true,
            memory_limit_mib: 16384,
            screen: true,
        }
    }
}

/// A setting out of range; the message names the command-line option.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SettingsError(pub String);

/// The spacing `radius` or `bases` ask for (radius first), checked.
pub fn spacing(radius: Option<f64>, bases: Option<usize>) -> Result<Spacing, SettingsError> {
    match (radius, bases) {
        (Some(r), _) if !(r.is_finite() && r > 0.0 && r <= 1.0) => Err(SettingsError(format!(
            "--radius must be in (0, 1] (a fraction of the geodesic diameter), got {r}"
        ))),
        (Some(r), _) => Ok(Spacing::Radius(r)),
        (None, Some(n)) if n < 2 => Err(SettingsError(format!(
            "--bases must be at least 2, got {n}"
        ))),
        (None, Some(n)) => Ok(Spacing::Bases(n)),
        (None, None) => Ok(Spacing::default()),
    }
}

impl MethodSettings {
    /// The pipeline's options (no dense map; the caller sets `dense`);
    /// `keep_target_fields` when ground truth will be measured.
    pub fn match_options(&self, keep_target_fields: bool) -> Result<MatchOptions, SettingsError> {
        if self.dims == 0 || self.dims > MAX_DIMS {
            return Err(SettingsError(format!(
                "--dims must be between 1 and {MAX_DIMS} (2^dims sign patterns are tried), got {}",
                self.dims
            )));
        }
        if self.starts == 0 {
            return Err(SettingsError(
                "--starts must be at least 1 (1 is the paper's single start)".into(),
            ));
        }
        Ok(MatchOptions {
            spacing: spacing(self.radius, self.bases)?,
            hypotheses: crate::hypotheses::HypothesisOptions {
                sign_patterns: self.starts,
                // the paper's single start means no exchange starts either
                exchange_patterns: if self.starts == 1 { 0 } else { 8 },
                allow_reflection: self.allow_reflection,
                screen: if self.screen {
                    Default::default()
                } else {
                    crate::hypotheses::ScreenOptions {
                        above_bases: usize::MAX,
                        ..Default::default()
                    }
                },
                ..Default::default()
            },
            spectral: SpectralOptions {
                dims: self.dims,
                ..Default::default()
            },
            em: EmOptions {
                max_iters: self.max_iters,
                ..Default::default()
            },
            geodesic: self.geodesics,
            truth_geodesic: self.truth_geodesics,
            keep_target_fields,
            memory_limit: Some(self.memory_limit_mib << 20),
            refine: self.refine.then(Default::default),
            dense: None,
            dense_tie_break: Default::default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_settings_are_refused_with_the_option_named() {
        let with = |f: &dyn Fn(&mut MethodSettings)| {
            let mut s = MethodSettings::default();
            f(&mut s);
            s.match_options(false).map(|_| ()).map_err(|e| e.0)
        };
        assert!(with(&|_| {}).is_ok());
        assert!(with(&|s| s.dims = MAX_DIMS).is_ok());
        assert!(with(&|s| s.dims = MAX_DIMS + 1)
            .unwrap_err()
            .starts_with("--dims"));
        assert!(with(&|s| s.dims = 0).unwrap_err().starts_with("--dims"));
        assert!(with(&|s| s.starts = 0).unwrap_err().starts_with("--starts"));
        assert!(with(&|s| s.radius = Some(-0.1))
            .unwrap_err()
            .starts_with("--radius"));
        assert!(with(&|s| s.bases = Some(1))
            .unwrap_err()
            .starts_with("--bases"));
        let one = MethodSettings {
            starts: 1,
            ..Default::default()
        };
        assert_eq!(
            one.match_options(false)
                .unwrap()
                .hypotheses
                .exchange_patterns,
            0
        );
    }
}
