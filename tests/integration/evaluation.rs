//! Evaluation runs on the actors: the same episodes give the same numbers whoever runs them.

use std::time::Duration;

use dail_tests::{read_json, scratch, train_ok, write_config};

/// The final evaluation of BC (the policy's mode) and of the random control (per-episode
/// action streams), split over 1 and over 3 actor processes: the summaries agree to the bit.
#[test]
fn evaluation_does_not_depend_on_how_many_actors_run_it() {
    let root = format!("{}/..", env!("CARGO_MANIFEST_DIR"));
    for algo in ["bc", "random"] {
        let mut seen = vec![];
        for actors in [1, 3] {
            let dir = scratch(&format!("eval-split-{algo}-{actors}"));
            let cfg = write_config(
                &dir,
                &format!(
                    "task = \"pendulum\"\nalgo = \"{algo}\"\nactors = {actors}\nseed = 3\n\
                     [demos]\nexpert = \"{root}/demos/pendulum.npz\"\n\
                     learner = \"{root}/demos/pendulum.npz\"\n"
                ),
            );
            let run = dir.join("run");
            train_ok(&cfg, &run, Duration::from_secs(300));
            let s = read_json(&run.join("summary.json"));
            assert_eq!(s["eval_episodes"], 100);
            assert!(s["final_eval_seconds"].as_f64().is_some_and(|t| t > 0.0));
            seen.push((
                s["eval_mean"].as_f64().unwrap(),
                s["eval_std"].as_f64().unwrap(),
            ));
        }
        assert_eq!(seen[0], seen[1], "{algo}: 1 actor vs 3 actors");
        // Pendulum returns vary from start to start: equal summaries are not a coincidence.
        assert!(seen[0].1 > 1.0, "{algo}: {seen:?}");
    }
}
