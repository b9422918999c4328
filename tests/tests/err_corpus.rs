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
