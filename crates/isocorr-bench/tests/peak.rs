//! `perf`'s peak memory of a child does not include the spawner's own
//! (Linux carries a peak over `exec`): the bench measures through its
//! middleman, `isocorr-bench perf-child measure`.

use std::process::Command;

/// A spawner that has touched 256 MiB runs `true` through the middleman:
/// the reported peak is `true`'s few MiB, and a 64 MiB child's is above 64.
/// (Spawned directly, `true`'s `ru_maxrss` would be ≥ 256 MiB.)
#[test]
fn a_big_spawner_does_not_inflate_the_childs_peak() {
    let big: Vec<u8> = vec![1; 256 << 20];
    std::hint::black_box(&big);
    let d = std::env::temp_dir().join(format!("isocorr-bench-peak-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let measure = |args: &[&str]| -> serde_json::Value {
        let out = Command::new(env!("CARGO_BIN_EXE_isocorr-bench"))
            .args(["perf-child", "measure", "60000"])
            .arg(d.join("o"))
            .arg(d.join("e"))
            .arg("--")
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let small = measure(&["true"]);
    let touched = measure(&["python3", "-c", "b = bytearray(64 << 20)"]);
    let _ = std::fs::remove_dir_all(&d);
    let peak = |v: &serde_json::Value| v["peak_mib"].as_f64().unwrap();
    assert_eq!(small["code"], 0);
    assert!(peak(&small) < 32.0, "{small}");
    assert!(peak(&touched) > 64.0 && peak(&touched) < 200.0, "{touched}");
}
