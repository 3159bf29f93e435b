//! The PG baseline (CombSGPO, AAMAS 2021, §5; Sutton et al. 2000, policy gradient): each side
//! learns a best response to the other's current policy by independent REINFORCE steps, taken
//! simultaneously — `dw_d = alpha g_d`, `dw_a = -alpha g_a` with the one-shot estimates of
//! `copo`. In a zero-sum game these steps are known to cycle; coPO's correction term is what
//! PG lacks. With the defender frozen it is also the attacker's best response to a fixed
//! defender (the Random baseline's attacker).

use crate::copo::{Derivatives, Vector, simultaneous_step};

/// One PG step `(dw_d, dw_a)`, each side with its own step.
pub fn pg_step(der: &dyn Derivatives, alpha_d: f64, alpha_a: f64) -> (Vector, Vector) {
    simultaneous_step(der, alpha_d, alpha_a)
}
