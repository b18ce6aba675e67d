//! The imitation margin of a report cell (issue 17): how much of the way from the best control
//! to same-domain TRPO a method gets,
//! `(method − best control) / (same-domain TRPO − best control)`.
//!
//! The controls are the scores any policy earns without the expert: a constant reward of +1
//! or −1 (what an adversarial reward's sign alone teaches), uniform random actions, and the
//! method's own **wrong-expert** control — the same method fed a uniform-random policy's
//! episodes instead of the expert's (column `<method>-wrong-expert`, `[demos] wrong_expert`),
//! where the report has it. A margin
//! near 0 means the method did no better than its reward's sign; 1 means it matched TRPO on the
//! true reward. A task where TRPO does not beat the best control has no margin: nothing there
//! separates imitation from the controls.

/// The report's control columns, which a margin is measured from.
pub const CONTROLS: [&str; 3] = ["const+1", "const-1", "random"];

/// Methods that are neither imitation nor a control of it: TRPO on the true reward (the upper
/// bound) and its BC warm-started variant, and the warm-started constant control.
const NOT_IMITATION: [&str; 3] = ["trpo", "trpo-bc", "const-bc"];

/// The suffix of a method's wrong-expert control column.
pub const WRONG_EXPERT_SUFFIX: &str = "-wrong-expert";

/// The column of `method`'s wrong-expert control.
pub fn wrong_expert_of(method: &str) -> String {
    format!("{method}{WRONG_EXPERT_SUFFIX}")
}

/// Whether a report column is an imitation method (one that gets a margin).
pub fn is_imitation(label: &str) -> bool {
    !CONTROLS.contains(&label)
        && !NOT_IMITATION.contains(&label)
        && !label.ends_with(WRONG_EXPERT_SUFFIX)
}

/// What a margin is measured against: the best control and same-domain TRPO.
#[derive(Debug, Clone, PartialEq)]
pub struct Baselines<'a> {
    /// The control with the highest mean return, and that mean.
    pub best_control: (&'a str, f64),
    /// Same-domain TRPO's mean return.
    pub trpo: f64,
}

impl<'a> Baselines<'a> {
    /// The baselines from the controls' means (`None` for a control without runs) and TRPO's;
    /// `None` if no control or no TRPO has runs.
    pub fn new(controls: &[(&'a str, Option<f64>)], trpo: Option<f64>) -> Option<Self> {
        let best = controls
            .iter()
            .filter_map(|&(l, m)| Some((l, m?)))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        Some(Self {
            best_control: best,
            trpo: trpo?,
        })
    }

    /// Whether TRPO beats the best control, so that a margin is defined.
    pub fn defined(&self) -> bool {
        self.trpo > self.best_control.1
    }

    /// The margin of a method's mean return; `None` where [`Baselines::defined`] is false.
    pub fn margin(&self, method: f64) -> Option<f64> {
        self.defined()
            .then(|| (method - self.best_control.1) / (self.trpo - self.best_control.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_margin_runs_from_the_best_control_to_trpo() {
        let b = Baselines::new(
            &[
                ("const+1", Some(500.0)),
                ("const-1", Some(9.0)),
                ("random", Some(22.0)),
            ],
            Some(498.0),
        )
        .unwrap();
        // CartPole-v1: const +1 survives as long as TRPO, so nothing has a margin.
        assert_eq!(b.best_control, ("const+1", 500.0));
        assert_eq!(b.margin(500.0), None);
        let b = Baselines::new(
            &[
                ("const+1", Some(20.0)),
                ("const-1", None),
                ("random", Some(30.0)),
            ],
            Some(830.0),
        )
        .unwrap();
        assert_eq!(b.best_control, ("random", 30.0));
        assert_eq!(b.margin(30.0), Some(0.0));
        assert_eq!(b.margin(830.0), Some(1.0));
        assert_eq!(b.margin(430.0), Some(0.5));
        assert!(b.margin(10.0).unwrap() < 0.0, "worse than the control");
        assert_eq!(Baselines::new(&[("random", None)], Some(1.0)), None);
        assert_eq!(Baselines::new(&[("random", Some(1.0))], None), None);
    }

    #[test]
    fn controls_and_trpo_get_no_margin() {
        for l in CONTROLS.iter().chain(&NOT_IMITATION) {
            assert!(!is_imitation(l), "{l}");
        }
        for l in [
            "dail-gan",
            "gail",
            "bc",
            "gama-pa",
            "dail-gan-coop-abs",
            "gwil",
        ] {
            assert!(is_imitation(l), "{l}");
            assert!(!is_imitation(&wrong_expert_of(l)), "{l}");
        }
    }
}
