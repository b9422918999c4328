//! Models under `tests/warn/` are accepted, each with at least one warning (a stable mode no
//! input reaches, a sample period slow against the loop, a threshold below the noise, ...): the
//! rendered warnings are snapshotted, and `--deny-warnings` turns them into exit code 1 (compiler/tests/semantic.rs).

use std::path::Path;

#[test]
fn meaning_level_warnings_are_reported_and_can_be_denied() {
    let mut files: Vec<_> = std::fs::read_dir("warn")
        .expect("tests/warn exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "icm"))
        .collect();
    files.sort();
    assert!(files.len() >= 5, "the corpus has {} models", files.len());
    for path in files {
        let rel = Path::new("warn").join(path.file_name().expect("a file name"));
        let (map, result) = icc::load(&rel);
        let model = result.unwrap_or_else(|e| panic!("{} was refused: {e:?}", rel.display()));
        assert!(!model.warnings.is_empty(), "{}: no warning", rel.display());
        assert!(model.warnings.iter().all(|w| w.is_warning()));
        let text = icc::diag::render(&map, &model.warnings, false);
        assert!(
            text.contains("warning:") && text.contains("warn/"),
            "{text}"
        );
        let name = rel
            .file_stem()
            .and_then(|s| s.to_str())
            .expect("utf-8")
            .to_string();
        insta::with_settings!({ snapshot_path => "snapshots/warn", prepend_module_to_snapshot => false }, {
            insta::assert_snapshot!(name, text);
        });
    }
}
