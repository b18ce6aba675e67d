//! `dail bench`: the transport benchmarks run through real processes and report sane figures
//! (no speed is asserted: that is what the benchmarks are for, not the tests).

use std::time::Duration;

use dail_tests::run_dail;

/// The transport benchmarks' JSON lines, by name.
fn transport_lines(threads: &str) -> Vec<serde_json::Value> {
    let out = run_dail(
        &[
            "bench",
            "--only",
            "transport/",
            "--seconds",
            "0.3",
            "--threads",
            threads,
        ],
        Duration::from_secs(120),
    );
    assert!(
        out.status.success(),
        "dail bench failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

/// Ingest from one and two publisher processes, and the weights → fragment round trip.
#[test]
fn transport_benchmarks_report_ingest_and_round_trips() {
    let lines = transport_lines("2");
    let named = |name: &str| -> Vec<&serde_json::Value> {
        lines.iter().filter(|l| l["bench"] == name).collect()
    };
    let ingest = named("transport/ingest");
    assert_eq!(ingest.len(), 2, "{lines:?}");
    for l in ingest {
        assert!(l["transitions_per_s"].as_f64().unwrap() > 0.0, "{l}");
        assert_eq!(l["rows_per_fragment"], 1024, "{l}");
    }
    let rt = named("transport/round_trip");
    assert_eq!(rt.len(), 1, "{lines:?}");
    let rt = rt[0];
    let (median, p99) = (
        rt["median_us"].as_f64().unwrap(),
        rt["p99_us"].as_f64().unwrap(),
    );
    assert!(median > 0.0 && p99 >= median, "{rt}");
    assert!(rt["round_trips_per_s"].as_f64().unwrap() > 0.0, "{rt}");
    assert_eq!(rt["weights_len"], 4618, "{rt}");
}

/// The learner's ceiling on CartPole's shapes: real runs on synthetic actors in both value-fit
/// schedules, alternated twice, each with a positive rate and the parts the learner logged
/// (the overlapped one times its fits; the serial one has none to time) and its processes'
/// CPU time.
#[test]
fn the_learner_ceiling_is_measured_in_both_schedules() {
    let out = run_dail(
        &["bench", "--only", "learner/ceiling/cartpole"],
        Duration::from_secs(300),
    );
    assert!(
        out.status.success(),
        "dail bench failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    assert_eq!(lines.len(), 3, "{lines:?}");
    for (l, overlap) in lines.iter().zip([false, true]) {
        assert_eq!(l["bench"], "learner/ceiling/cartpole", "{l}");
        assert_eq!(l["overlap_value_fit"], overlap, "{l}");
        assert_eq!(l["rows_per_update"], 1024, "{l}");
        let runs = l["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 2, "{l}");
        for r in runs {
            assert!(r["steps_per_s"].as_f64().unwrap() > 0.0, "{r}");
            assert!(r["update_s"].as_f64().unwrap() > 0.0, "{r}");
            assert_eq!(r["value_fit_s"].as_f64().is_some(), overlap, "{r}");
            // The CPU time of the run's learner and actors, not only of its supervisor: 14
            // updates of 1,024 rows (≈ 0.02 s each) and three processes' start-up.
            assert!(r["cpu_s"].as_f64().unwrap() > 0.2, "{r}");
        }
    }
    let ratio = lines[2]["overlapped_over_serial"].as_array().unwrap();
    assert_eq!(ratio.len(), 2, "{}", lines[2]);
    assert!(ratio.iter().all(|r| r.as_f64().unwrap() > 0.0));
}
