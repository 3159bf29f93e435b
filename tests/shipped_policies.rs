//! Every policy shipped in `policies/` loads, beats random patrol on its scenario by a clear
//! margin on fixed seeds (greedy, 50 episodes per seed), and reproduces the evaluation figure
//! recorded in its manifest.

use std::path::Path;

use gsg_core::RandomPatrol;
use gsg_core::rollout::evaluate;
use gsg_learn::policy::LearnedPatrol;

/// The learned policy must keep its losses to at most 90% of random patrol's (utility is negative): at least 10% better.
const MAX_RATIO_TO_RANDOM: f64 = 0.9;

#[test]
fn shipped_policies_beat_random_patrol() {
    // The kernels' instruction set as `gsg` pins it (the manifests' figures are gsg's); this
    // binary's only test, so no other thread touches the environment.
    unsafe { gsg_learn::pin_cpu_kernels() };
    // One libtorch thread, as every gsg command (src/main.rs): the default pool spins against
    // other jobs on a 2-core machine and made this test about ten times slower.
    gsg_learn::tch::set_num_threads(1);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies");
    let mut checked = 0;
    let mut dirs: Vec<_> = std::fs::read_dir(&root)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("manifest.json").exists())
        .collect();
    dirs.sort();
    for dir in dirs {
        let m = gsg_learn::policy::read_manifest(&dir).unwrap();
        let scenario = m.scenario.clone();
        let l = gsg_scenario::build(gsg_scenario::Source {
            origin: scenario.name.clone(),
            scenario: scenario.clone(),
            base_dir: None,
        })
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        let (mut learned, notes) = LearnedPatrol::load(&dir, &scenario).unwrap_or_else(|e| panic!("{e}"));
        assert!(notes.is_empty(), "{notes:?}");
        let seeds = [11, 12];
        let ours = evaluate(&l.game, &mut learned, &seeds, 50).unwrap();
        let random = evaluate(&l.game, &mut RandomPatrol, &seeds, 50).unwrap();
        let (u, r) = (ours.utility.mean, random.utility.mean);
        eprintln!("{}: learned {u:.3}, random {r:.3}", dir.display());
        assert!(r < 0.0);
        assert!(u > r && u / r <= MAX_RATIO_TO_RANDOM, "{}: learned {u:.3} vs random {r:.3}", dir.display());

        // The manifest's evaluation is reproduced exactly.
        let ev = m.evaluation.as_ref().unwrap_or_else(|| panic!("{}: no evaluation in the manifest", dir.display()));
        let seeds: Vec<u64> = ev["seeds"].as_array().unwrap().iter().map(|s| s.as_u64().unwrap()).collect();
        let episodes = ev["episodes_per_seed"].as_u64().unwrap();
        let again = evaluate(&l.game, &mut learned, &seeds, episodes).unwrap();
        let recorded = ev["results"][0]["utility"]["mean"].as_f64().unwrap();
        assert!(
            (again.utility.mean - recorded).abs() < 1e-9,
            "{}: recorded {recorded}, now {}",
            dir.display(),
            again.utility.mean
        );
        checked += 1;
    }
    assert!(checked > 0, "no shipped policy found in {}", root.display());
}
