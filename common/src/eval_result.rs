//! What an evaluation measured: every episode's return, length and success, with their summary.
//!
//! The actors run evaluation episodes and report one [`EpisodeOutcome`] each; whoever asked
//! (the learner, `dail eval`) puts them in episode order and summarises them here, so the
//! numbers are the same however many actors ran the episodes.

use serde::{Deserialize, Serialize};

/// One evaluation episode's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeOutcome {
    /// Sum of the env's float64 rewards.
    pub episode_return: f64,
    /// Steps until `terminated` or `truncated`.
    pub length: usize,
    /// Whether the episode succeeded, for envs that report success (`None` otherwise).
    pub success: Option<bool>,
}

/// Returns and lengths of evaluation episodes, with summary statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// Mean episodic return.
    pub mean: f64,
    /// Population standard deviation of the episodic return.
    pub std: f64,
    /// Number of episodes.
    pub episodes: usize,
    /// Every episode's return.
    pub returns: Vec<f64>,
    /// Every episode's length.
    pub lengths: Vec<usize>,
    /// Fraction of successful episodes; `None` for envs without a success flag (the
    /// classic-control ones).
    #[serde(default)]
    pub success_rate: Option<f64>,
    /// Every episode's success flag (`None` as for `success_rate`).
    #[serde(default)]
    pub successes: Option<Vec<bool>>,
}

impl EvalResult {
    /// Summarises a list of (return, length) pairs.
    pub fn from_episodes(returns: Vec<f64>, lengths: Vec<usize>) -> Self {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        Self {
            mean,
            std,
            episodes: returns.len(),
            returns,
            lengths,
            success_rate: None,
            successes: None,
        }
    }

    /// Summarises episode outcomes in episode order; success flags are kept if every episode
    /// has one.
    pub fn from_outcomes(outcomes: &[EpisodeOutcome]) -> Self {
        let returns = outcomes.iter().map(|o| o.episode_return).collect();
        let lengths = outcomes.iter().map(|o| o.length).collect();
        let r = Self::from_episodes(returns, lengths);
        match outcomes
            .iter()
            .map(|o| o.success)
            .collect::<Option<Vec<bool>>>()
        {
            Some(s) if !s.is_empty() => r.with_successes(s),
            _ => r,
        }
    }

    /// Adds every episode's success flag (one per episode).
    pub fn with_successes(mut self, successes: Vec<bool>) -> Self {
        debug_assert_eq!(successes.len(), self.episodes);
        let n = successes.len().max(1) as f64;
        self.success_rate = Some(successes.iter().filter(|&&s| s).count() as f64 / n);
        self.successes = Some(successes);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn success_rate_counts_episodes() {
        let r = EvalResult::from_episodes(vec![1.0, 2.0, 3.0, 4.0], vec![200; 4])
            .with_successes(vec![true, false, true, true]);
        assert_eq!(r.success_rate, Some(0.75));
    }

    #[test]
    fn outcomes_without_a_success_flag_have_no_rate() {
        let o = |r, s| EpisodeOutcome {
            episode_return: r,
            length: 10,
            success: s,
        };
        let r = EvalResult::from_outcomes(&[o(1.0, None), o(3.0, None)]);
        assert_eq!((r.mean, r.std, r.success_rate), (2.0, 1.0, None));
        let r = EvalResult::from_outcomes(&[o(1.0, Some(true)), o(3.0, Some(false))]);
        assert_eq!(r.success_rate, Some(0.5));
        assert_eq!(r.successes, Some(vec![true, false]));
    }
}
