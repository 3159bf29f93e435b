//! Serving an allocation policy folder — learned (`learned_policy`) or LP (`lp_policy`) —
//! without libtorch: what the allocator node loads on either binary, and what gsg-learn's
//! `AllocationPolicy` draws with.

use std::path::Path;
use std::rc::Rc;
use std::sync::Arc;

use gsg_core::{DeploymentPolicy, Game, Scenario};

use crate::deployment::DeploymentError;
use crate::{learned_policy, lp_policy};

/// Loads `dir` for `game`; all or nothing. Returns the policy and notes on scenario
/// differences that still let it run (`scenario_notes`).
pub fn load(dir: &Path, game: &Arc<Game>) -> Result<(Rc<dyn DeploymentPolicy>, Vec<String>), DeploymentError> {
    if lp_policy::is_lp(dir) {
        let (p, trained) = lp_policy::load_with_scenario(dir, game)?;
        return Ok((Rc::new(p), scenario_notes(&dir.join(lp_policy::LP_FILE), &trained, game.scenario())));
    }
    let p = learned_policy::LearnedPolicy::load(dir, game)?;
    let notes = scenario_notes(&dir.join(learned_policy::MANIFEST_FILE), p.trained(), game.scenario());
    Ok((Rc::new(p), notes))
}

/// What differs between the scenario a policy was trained on and the one it plays, where the
/// park and agents are the same (else `Scenario::trained_mismatch` refuses it).
pub fn scenario_notes(path: &Path, trained: &Scenario, playing: &Scenario) -> Vec<String> {
    let mut notes = Vec::new();
    if trained.patrol != playing.patrol {
        notes.push(format!(
            "{}: trained with beta {} kappa {}, playing beta {} kappa {}",
            path.display(),
            trained.patrol.beta,
            trained.patrol.kappa,
            playing.patrol.beta,
            playing.patrol.kappa
        ));
    }
    if trained.rewards != playing.rewards || trained.attacker != playing.attacker {
        notes.push(format!("{}: trained with other rewards or attacker settings", path.display()));
    }
    notes
}
