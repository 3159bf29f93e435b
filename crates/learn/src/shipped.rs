//! Where a scenario's shipped policies live: the one rule every launcher (`gsg launch
//! --policy shipped`, `launch_scripts/patrol.sh`, `launch_scripts/patrol.launch.py`, `gsg bench
//! dds`) and every default (`gsg train alloc`, `gsg eval exploit`, `gsg eval sweep`) uses.

use std::path::{Path, PathBuf};

use gsg_core::Scenario;

/// The folder name of a scenario's shipped policies: its name at beta = kappa = 0, else
/// `<name>-b<beta>-k<kappa>` (`ss-15-b0.25-k0.25`).
pub fn shipped_name(scenario: &Scenario) -> String {
    let (b, k) = (scenario.patrol.beta, scenario.patrol.kappa);
    if b == 0.0 && k == 0.0 { scenario.name.clone() } else { format!("{}-b{b}-k{k}", scenario.name) }
}

/// The shipped patrol policy of `scenario` under `root` (`policies/`): `root/<shipped name>` when
/// it is a patrol policy of the scenario's grid, else the first folder of `root` (by name) that is.
pub fn shipped_patrol(root: &Path, scenario: &Scenario) -> Option<PathBuf> {
    let fits = |d: &Path| crate::policy::read_manifest(d).is_ok_and(|m| m.scenario.park.grid == scenario.park.grid);
    let own = root.join(shipped_name(scenario));
    if fits(&own) {
        return Some(own);
    }
    let mut dirs: Vec<PathBuf> =
        std::fs::read_dir(root).ok()?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_dir()).collect();
    dirs.sort();
    dirs.into_iter().find(|d| fits(d))
}

/// The allocation policy served for `scenario`: training seed 0 of the coPO policy,
/// `root/alloc/<shipped name>/copo/seed-0`, else `root/alloc/<shipped name>/copo` (a folder of one
/// training seed); `None` when neither exists (the allocator then serves uniform deployments).
pub fn shipped_alloc(root: &Path, scenario: &Scenario) -> Option<PathBuf> {
    let copo = root.join("alloc").join(shipped_name(scenario)).join("copo");
    [copo.join("seed-0"), copo].into_iter().find(|d| d.join(crate::alloc_policy::ALLOC_MANIFEST).is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_the_uncertainty_level() {
        let mut s = Scenario::preset("ss-15").unwrap();
        assert_eq!(shipped_name(&s), "ss-15");
        s.patrol.beta = 0.25;
        s.patrol.kappa = 0.25;
        assert_eq!(shipped_name(&s), "ss-15-b0.25-k0.25");
        s.patrol.kappa = 0.75;
        assert_eq!(shipped_name(&s), "ss-15-b0.25-k0.75");
    }

    #[test]
    fn the_shipped_folders_are_found_and_fallbacks_fit_the_grid() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies");
        let ss15 = Scenario::preset("ss-15").unwrap();
        assert_eq!(shipped_patrol(&root, &ss15), Some(root.join("ss-15")));
        let mut level = ss15.clone();
        level.patrol.beta = 0.75;
        level.patrol.kappa = 0.75;
        assert_eq!(shipped_patrol(&root, &level), Some(root.join("ss-15-b0.75-k0.75")));
        // No policy of its own: the first folder of the same grid.
        let mut other = Scenario::preset("ms-10").unwrap();
        other.name = "no-such-scenario".into();
        let found = shipped_patrol(&root, &other).expect("a 10x10 policy is shipped");
        assert_eq!(crate::policy::read_manifest(&found).unwrap().scenario.park.grid, 10);
        assert_eq!(shipped_alloc(&root, &other), None);
        let ss10 = Scenario::preset("ss-10").unwrap();
        assert_eq!(shipped_alloc(&root, &ss10), Some(root.join("alloc/ss-10/copo/seed-0")));
    }
}
