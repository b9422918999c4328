//! The pipeline runs each stage once: every later stage (the operating-point and control checks,
//! code generation with its C ABI, the simulation runner, the linearisation report, the offline
//! design) reads the plants derived by `load` instead of deriving them again.

use std::path::Path;

#[test]
fn every_command_derives_each_plant_once() {
    for name in ["rotpen", "standing", "tulip"] {
        let path = format!("{}/../models/{name}.icm", env!("CARGO_MANIFEST_DIR"));
        let path = Path::new(&path);
        let before = icc::mechanics::derivations();
        let model = icc::load(path).1.expect("valid model");
        assert_eq!(
            icc::mechanics::derivations() - before,
            model.plants.len(),
            "{name}: check"
        );
        let options = icc::codegen::Options {
            c_abi: true,
            ..Default::default()
        };
        icc::codegen::generate(&model, path, &options).expect("generates");
        for sc in &model.scenarios {
            icc::simulate::runner_source(&model, sc, "icc-gen-x", "icc-gen-x").expect("runner");
        }
        for plant in model.plant_ids() {
            let _ = icc::report::linear_report(&model, plant, None);
        }
        for c in &model.controllers {
            icc::design::offline(&model, c).expect("designs");
        }
        assert_eq!(
            icc::mechanics::derivations() - before,
            model.plants.len(),
            "{name}: build, sim, linearize and design derive nothing again"
        );
    }
}

/// Each plant is linearised once per distinct operating point the design stage checks (its
/// nominal parameters, each parameter set, each controller's design parameters, each scenario's
/// true parameters and each controller's own), the controllers designed at a point share its
/// linearisation, and nothing after the design stage linearises again: code generation, the
/// simulation runner's generator and `icc linearize`'s report read the design's.
#[test]
fn each_operating_point_is_linearised_once() {
    for name in [
        "rotpen",
        "standing",
        "tulip",
        "speed_motor",
        "held_pendulum",
    ] {
        let path = format!("{}/../models/{name}.icm", env!("CARGO_MANIFEST_DIR"));
        let path = Path::new(&path);
        let before = icc::design::linearizations();
        let model = icc::load(path).1.expect("valid model");
        let mut points = 0;
        for (pi, plant) in model.plant_ids().zip(&model.plants) {
            let mut distinct: Vec<Vec<f64>> = vec![plant.param_values(None)];
            let sets = plant.param_sets.keys().map(|s| plant.param_values(Some(s)));
            let designs = model
                .controllers
                .iter()
                .filter(|c| c.design_plant == pi)
                .map(|c| icc::design::design_params(&model, c));
            let scenarios = model
                .scenarios
                .iter()
                .filter(|sc| model.controllers[sc.controllers[0]].plant == pi)
                .map(|sc| sc.params.clone());
            let own = model
                .controllers
                .iter()
                .filter(|c| c.plant == pi)
                .map(|c| c.params.clone());
            for p in sets.chain(designs).chain(scenarios).chain(own) {
                if !distinct.contains(&p) {
                    distinct.push(p);
                }
            }
            points += distinct.len();
        }
        assert!(points < model.controllers.len() + model.plants.len() + 8);
        assert_eq!(
            icc::design::linearizations() - before,
            points,
            "{name}: one linearisation per plant and operating point at load"
        );
        let before = icc::design::linearizations();
        icc::codegen::generate(&model, path, &icc::codegen::Options::default()).expect("generates");
        for sc in &model.scenarios {
            icc::simulate::runner_source(&model, sc, "icc-gen-x", "icc-gen-x").expect("a runner");
        }
        for pi in model.plant_ids() {
            icc::report::linear_report(&model, pi, None).expect("the nominal linearisation");
        }
        assert_eq!(
            icc::design::linearizations() - before,
            0,
            "{name}: codegen, the runner and the report linearise nothing"
        );
    }
}
