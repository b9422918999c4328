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
