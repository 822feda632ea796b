//! `eval --shard K/N` and `eval-merge`, through the Slurm array script:
//! the shards of a manifest merge into exactly what one unsharded run
//! writes, and a merge refuses shards that do not belong together.

use super::{isocorr, json, repo, s, tmp};
use std::path::Path;
use std::process::Command;

/// Four rows, one failing: three over two shards, the slice rule visible.
const MANIFEST: &str = "\
name,group,source,target,ground_truth,radius,starts
c1-4,creature,builtin:creature:1,builtin:creature:4,identity,,8
c2-5,creature,builtin:creature:2,builtin:creature:5,identity,0.1,8
# a comment line is not a row
c0-3,other,builtin:creature:0,builtin:creature:3,none,0.1,8
broken,creature,builtin:creature:x,builtin:creature:1,identity,,8
";

/// The Slurm script as array task `k` of `n` (the variables Slurm sets), or
/// its merge step (`k` = 0).
fn slurm(k: usize, n: usize, manifest: &Path, out: &Path) -> std::process::Output {
    let mut c = Command::new("bash");
    c.arg(repo().join("scripts/slurm/eval-array.sh"))
        .env("ISOCORR", env!("CARGO_BIN_EXE_isocorr"));
    if k == 0 {
        c.args(["--merge", s(out)]);
    } else {
        c.args([s(manifest), s(out)])
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", n.to_string())
            .env("SLURM_ARRAY_TASK_MIN", "1");
    }
    c.output().unwrap()
}

fn pair_files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir.join("pairs"))
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// A pair result with what a rerun may change (timings, the thread
/// count) taken out.
fn timeless(p: &Path) -> serde_json::Value {
    let mut v = json(p);
    v.as_object_mut().unwrap().remove("timings_ms");
    v["options"].as_object_mut().unwrap().remove("threads");
    if let Some(d) = v["dense"].as_object_mut() {
        d.remove("timings_ms");
    }
    v
}

/// summary.md without the lines about the process that wrote it.
fn md_body(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("summary.md"))
        .unwrap()
        .lines()
        .filter(|l| {
            !(l.starts_with("- date:")
                || l.starts_with("- machine:")
                || l.starts_with("- command:"))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn three_shards_from_the_slurm_script_merge_into_the_unsharded_run() {
    let d = tmp("shard3");
    let m = d.join("m.csv");
    std::fs::write(&m, MANIFEST).unwrap();
    let whole = d.join("whole");
    let r = isocorr(&["eval", s(&m), "--out", s(&whole), "-q"]);
    assert_eq!(r.status.code(), Some(3), "one row fails");
    let out = d.join("slurm");
    for k in 1..=3 {
        let r = slurm(k, 3, &m, &out);
        // shard 1 holds rows 0 and 3 (the failing one): exit 3
        assert_eq!(
            r.status.code(),
            Some(if k == 1 { 3 } else { 0 }),
            "shard {k}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
    }
    // round-robin in manifest order, comment lines not counted
    assert_eq!(pair_files(&out.join("shard-1")), ["c1-4.json"]);
    assert_eq!(pair_files(&out.join("shard-2")), ["c2-5.json"]);
    assert_eq!(pair_files(&out.join("shard-3")), ["c0-3.json"]);
    let r = slurm(0, 3, &m, &out);
    assert_eq!(
        r.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let merged = out.join("merged");
    assert_eq!(pair_files(&merged), pair_files(&whole));
    for f in pair_files(&whole) {
        let (a, b) = (whole.join("pairs").join(&f), merged.join("pairs").join(&f));
        assert_eq!(
            timeless(&a),
            timeless(&b),
            "{f}: the shard's result differs"
        );
        // copied byte for byte from the shard
        let shard = ["c1-4.json", "c2-5.json", "c0-3.json"]
            .iter()
            .position(|x| *x == f)
            .unwrap();
        assert_eq!(
            std::fs::read(&b).unwrap(),
            std::fs::read(out.join(format!("shard-{}/pairs/{f}", shard + 1))).unwrap()
        );
    }
    // the same rows in the same order, the same numbers; seconds are each
    // run's own, so the whole run's differ
    let csv = |dir: &Path| std::fs::read_to_string(dir.join("summary.csv")).unwrap();
    let no_seconds = |t: &str| {
        t.lines()
            .map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                [&c[..17], &c[18..]].concat().join(",")
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(no_seconds(&csv(&whole)), no_seconds(&csv(&merged)));
    // a fresh run's seconds are its pair files' own, as a merge reads them
    for l in csv(&whole)
        .lines()
        .skip(1)
        .filter(|l| l.ends_with(",isocorr"))
    {
        let c: Vec<&str> = l.split(',').collect();
        if c[2] == "failed" || c[2] == "dense" {
            continue;
        }
        let total = json(&whole.join(format!("pairs/{}.json", c[0])))["timings_ms"]["total"]
            .as_f64()
            .unwrap();
        assert_eq!(c[17], format!("{:.3}", total / 1e3), "{l}");
    }
    assert!(csv(&merged).contains("broken,creature,failed,"));
    // byte for byte: an unsharded run over these very pair files (all kept
    // by --resume) writes the merge's summary.csv and summary.md
    let merged_csv = csv(&merged);
    let merged_md = md_body(&merged);
    let r = isocorr(&["eval", s(&m), "--out", s(&merged), "-q", "--resume"]);
    assert_eq!(r.status.code(), Some(3));
    assert_eq!(csv(&merged), merged_csv);
    assert_eq!(md_body(&merged), merged_md);
    // a resubmitted task keeps its finished pair
    let kept = || {
        std::fs::metadata(out.join("shard-2/pairs/c2-5.json"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before = kept();
    assert!(slurm(2, 3, &m, &out).status.success());
    assert_eq!(kept(), before, "a finished pair was redone");
    // a shard whose pair file was lost cannot be merged
    std::fs::remove_file(out.join("shard-3/pairs/c0-3.json")).unwrap();
    let r = slurm(0, 3, &m, &out);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(3), "{err}");
    assert!(
        err.contains("c0-3.json") && err.contains("missing"),
        "{err}"
    );
    // ... and the refused merge writes nothing (it copied the pairs it had
    // checked so far before it came to the lost one)
    let fresh = out.join("refused");
    let shards: Vec<String> = (1..=3)
        .map(|k| out.join(format!("shard-{k}")).display().to_string())
        .collect();
    let mut args = vec!["eval-merge"];
    args.extend(shards.iter().map(|x| x.as_str()));
    args.extend(["--out", s(&fresh)]);
    let r = isocorr(&args);
    assert_eq!(r.status.code(), Some(3));
    assert!(!fresh.exists(), "a refused merge wrote {}", fresh.display());
}

#[test]
fn a_shard_that_does_not_exist_is_refused() {
    let d = tmp("shardbad");
    let m = d.join("m.csv");
    std::fs::write(&m, MANIFEST).unwrap();
    for bad in ["0/3", "4/3", "x", "3", "1/0", "a/b", "1/3/3"] {
        let out = d.join("out");
        let r = isocorr(&["eval", s(&m), "--out", s(&out), "-q", "--shard", bad]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("1 ≤ K ≤ N"), "{bad}: {err}");
        assert!(!out.exists(), "{bad}: wrote output");
    }
    // without the array variables the script says what is missing
    let r = Command::new("bash")
        .arg(repo().join("scripts/slurm/eval-array.sh"))
        .args([s(&m), s(&d.join("y"))])
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("sbatch --array"));
    assert!(!d.join("y").exists());
}

#[test]
fn merge_refuses_other_manifests_missing_and_duplicate_shards() {
    let d = tmp("mergebad");
    // rows that fail at once: shards to merge without any matching
    let rows = |third: &str| {
        format!("name,source,target,ground_truth\na,builtin:creature:x,b,none\nb,builtin:creature:y,b,none\n{third},builtin:creature:z,b,none\n")
    };
    let (m1, m2) = (d.join("m1.csv"), d.join("m2.csv"));
    std::fs::write(&m1, rows("c")).unwrap();
    std::fs::write(&m2, rows("other")).unwrap();
    let shard = |m: &Path, k: usize, dir: &str| {
        let out = d.join(dir);
        let r = isocorr(&[
            "eval",
            s(m),
            "--out",
            s(&out),
            "-q",
            "--shard",
            &format!("{k}/2"),
        ]);
        assert_eq!(
            r.status.code(),
            Some(3),
            "{}",
            String::from_utf8_lossy(&r.stderr)
        );
        assert!(out.join("shard.json").is_file());
        out
    };
    let (a1, a2, b2) = (
        shard(&m1, 1, "a1"),
        shard(&m1, 2, "a2"),
        shard(&m2, 2, "b2"),
    );
    let merge = |dirs: &[&Path]| {
        let mut args = vec!["eval-merge"];
        args.extend(dirs.iter().map(|p| s(p)));
        let out = d.join("merged");
        args.extend(["--out", s(&out)]);
        let r = isocorr(&args);
        (
            r.status.code(),
            String::from_utf8_lossy(&r.stderr).into_owned(),
        )
    };
    // the right pair merges (its rows failed: exit 3, the failures listed)
    let (code, err) = merge(&[&a2, &a1]);
    assert_eq!(code, Some(3), "{err}");
    let csv = std::fs::read_to_string(d.join("merged/summary.csv")).unwrap();
    let names: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| &l[..l.find(',').unwrap()])
        .collect();
    assert_eq!(names, ["a", "b", "c"], "manifest order");
    std::fs::remove_dir_all(d.join("merged")).unwrap();
    let cases: [(&[&Path], &str); 4] = [
        (&[&a1, &b2], "different manifests: row \"other\""),
        (&[&a1], "shard(s) 2 of 2 missing"),
        (&[&a1, &a2, &a1], "are both shard 1/2"),
        (&[&a1, &m1], "not the output of `isocorr eval --shard K/N`"),
    ];
    for (dirs, want) in cases {
        let (code, err) = merge(dirs);
        assert_eq!(code, Some(3), "{err}");
        assert!(err.contains(want), "want {want:?}: {err}");
        assert!(!d.join("merged").exists(), "{want}: wrote output");
    }
    // other options
    let c2 = d.join("c2");
    let r = isocorr(&[
        "eval",
        s(&m1),
        "--out",
        s(&c2),
        "-q",
        "--shard",
        "2/2",
        "--no-dense",
    ]);
    assert_eq!(r.status.code(), Some(3));
    let (code, err) = merge(&[&a1, &c2]);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("different options"), "{err}");
}

/// Each pair's match runs on `--threads` threads, whatever `--jobs` is
/// (the Slurm script passes `--threads $SLURM_CPUS_PER_TASK`). Before, the
/// rows ran inside the jobs pool and a match got `--jobs` threads: one, by
/// default.
#[test]
fn each_pair_runs_on_the_threads_asked_for_whatever_the_jobs() {
    let dir = tmp("eval-threads");
    let manifest = dir.join("m.csv");
    std::fs::write(
        &manifest,
        "name,source,target,ground_truth,starts\nc1-4,builtin:creature:1,builtin:creature:4,none,1\n",
    )
    .unwrap();
    for (threads, jobs) in [(2, 1), (3, 2), (1, 1)] {
        let out = dir.join(format!("t{threads}j{jobs}"));
        let (t, j) = (threads.to_string(), jobs.to_string());
        let o = isocorr(&[
            "--threads",
            &t,
            "eval",
            s(&manifest),
            "--out",
            s(&out),
            "--jobs",
            &j,
            "--quiet",
            "--no-dense",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v = json(&out.join("pairs/c1-4.json"));
        assert_eq!(
            v["options"]["threads"], threads,
            "--threads {threads} --jobs {jobs}"
        );
    }
}
