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
/// nominal parameters, each parameter set, each controller's design parameters), and the
/// controllers designed at a point share its linearisation; code generation linearises each
/// generated plant once more, for its symbolic A(φ), B(φ) in the crate's own graph.
#[test]
fn each_operating_point_is_linearised_once() {
    for name in ["rotpen", "standing", "tulip", "speed_motor"] {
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
            for p in sets.chain(designs) {
                if !distinct.contains(&p) {
                    distinct.push(p);
                }
            }
            points += distinct.len();
        }
        assert!(points < model.controllers.len() + model.plants.len() + 4);
        assert_eq!(
            icc::design::linearizations() - before,
            points,
            "{name}: one linearisation per plant and operating point at load"
        );
        let before = icc::design::linearizations();
        icc::codegen::generate(&model, path, &icc::codegen::Options::default()).expect("generates");
        assert_eq!(
            icc::design::linearizations() - before,
            1,
            "{name}: the crate's plant, once"
        );
    }
}
