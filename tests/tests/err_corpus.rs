//! Every malformed model under `tests/err/` is rejected with diagnostics (never a panic), and the
//! rendered diagnostics are snapshotted.

use std::path::Path;

fn render(path: &Path) -> String {
    let (map, result) = icc::load(path);
    match result {
        Ok(model) => panic!(
            "{} was accepted: {} plants",
            path.display(),
            model.plants.len()
        ),
        Err(icc::CheckError::Io(msg)) => msg,
        Err(icc::CheckError::Bug(msg)) => panic!("{}: internal error: {msg}", path.display()),
        Err(icc::CheckError::Invalid(diags)) => {
            assert!(!diags.is_empty());
            icc::diag::render(&map, &diags, false)
        }
    }
}

#[test]
fn malformed_models_are_diagnosed() {
    let mut files: Vec<_> = std::fs::read_dir("err")
        .expect("tests/err exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "icm"))
        .collect();
    files.sort();
    assert!(files.len() >= 40, "the corpus has {} models", files.len());
    for path in files {
        let rel = Path::new("err").join(path.file_name().expect("a file name"));
        let text = render(&rel);
        // Every diagnostic names file:line:col.
        assert!(text.contains("err/"), "{text}");
        let name = rel
            .file_stem()
            .and_then(|s| s.to_str())
            .expect("utf-8 name")
            .to_string();
        insta::with_settings!({ snapshot_path => "snapshots/err", prepend_module_to_snapshot => false }, {
            insta::assert_snapshot!(name, text);
        });
    }
}

#[test]
fn import_lets_a_scenario_file_reuse_a_plant_file() {
    let dir = std::env::temp_dir().join(format!("icc-import-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("plant.icm"), "plant pend { param m = 1 kg; coord q; input u; kinetic = m*q'^2/2; force q = u; output q, q_dot }\n").unwrap();
    std::fs::write(
        dir.join("study.icm"),
        "import \"plant.icm\"\ncontroller cc for pend { sample 1 ms; lqr Q = diag(1, 1), R = 1; continuous }\nscenario s for cc { duration 1 s; at 0.5 s set m *= 2 }\n",
    )
    .unwrap();
    let (_, result) = icc::load(&dir.join("study.icm"));
    let model = result.expect("the import resolves");
    assert_eq!(model.plants[0].name, "pend");
    assert_eq!(model.scenarios[0].changes[0].value, 2.0);
    // A missing import is a diagnostic at the import statement.
    std::fs::write(dir.join("broken.icm"), "import \"nope.icm\"\n").unwrap();
    let (map, result) = icc::load(&dir.join("broken.icm"));
    let Err(icc::CheckError::Invalid(d)) = result else {
        panic!("accepted")
    };
    assert!(icc::diag::render(&map, &d, false).contains("broken.icm:1:1"));
}
