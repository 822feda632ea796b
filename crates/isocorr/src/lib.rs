//! # isocorr
//!
//! Point-to-point correspondence between two (nearly) isometric triangle
//! meshes, after Sahillioğlu & Yemez, "Minimum-Distortion Isometric Shape
//! Correspondence Using EM Algorithm" (IEEE TPAMI 2012).
//!
//! The modules follow the pipeline, lowest layer first; a module only uses
//! the ones above it in this list:
//!
//! | stage | module |
//! |---|---|
//! | meshes, ids, maps, file formats, validation | [`mesh`] |
//! | adjacency, areas, curvature, topology | [`geometry`] |
//! | geodesic distances (edge-graph Dijkstra), diameter | [`geodesic`] |
//! | COES base sampling, base neighbourhoods | [`sampling`] |
//! | isometric distortion d_iso, D_iso of a base map | [`distortion`] |
//! | dense cost matrix between two index sets | [`cost`] |
//! | spectral (MDS) initialisation | [`spectral`] |
//! | linear assignment on a cost matrix | [`assign`] |
//! | EM iterations: E-step, matching, greedy refinement | [`em`] |
//! | EM from many starts, handedness, choice and confidence | [`hypotheses`] |
//! | vertex-level refinement of the sparse map | [`refine`] |
//! | dense map: cotan Laplacian, eigenpairs, functional map + ZoomOut | [`dense`] |
//! | measures of a map: D_iso, D_grd, Princeton error | [`eval`] |
//! | procedural shapes with known ground truth | [`synth`] |
//!
//! [`pipeline`] strings the stages together for the common case, and
//! [`harness`] (above it) runs it over manifests of pairs: each pair's result
//! JSON, resume, summary.csv, shards and their merge.
#![warn(missing_docs)]

pub mod assign;
pub mod cost;
pub mod dense;
pub mod distortion;
pub mod em;
pub mod eval;
#[doc(hidden)]
pub mod fuzzing;
pub mod geodesic;
pub mod geometry;
pub mod harness;
pub mod hypotheses;
pub mod mesh;
pub mod pipeline;
pub mod refine;
pub mod sampling;
pub mod spectral;
pub mod synth;

/// How a heavy kernel may use threads. Results are identical either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Parallelism {
    /// One thread.
    Sequential,
    /// Rayon's current thread pool (the global one unless the caller runs
    /// inside `ThreadPool::install`).
    #[default]
    Rayon,
}

impl Parallelism {
    /// Run two independent closures, on two threads under `Rayon`, one after
    /// the other under `Sequential`. The results do not depend on which.
    pub fn join<A: Send, B: Send>(
        self,
        a: impl FnOnce() -> A + Send,
        b: impl FnOnce() -> B + Send,
    ) -> (A, B) {
        match self {
            Parallelism::Sequential => (a(), b()),
            Parallelism::Rayon => rayon::join(a, b),
        }
    }
}
