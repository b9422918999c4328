//! ARCHITECTURE.md's structural invariants, checked against the source of `compiler/src`:
//! the stages' import graph has no cycles (between top-level modules, and between the files of
//! one module), subcommands do not import each other, plants are derived in one place, and only
//! the listed modules touch the file system; no file is over 800 lines and at most ten
//! functions over 80 (none of them a stage function).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every hand-written source file of the compiler, relative to `compiler/src`, with its code:
/// comments and `#[cfg(test)]` tails removed, so that doc links and unit tests do not count.
fn sources() -> BTreeMap<PathBuf, String> {
    sources_of("compiler")
}

/// The hand-written source files of the workspace crate in directory `krate`, as [`sources`].
fn sources_of(krate: &str) -> BTreeMap<PathBuf, String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(krate)
        .join("src");
    let mut out = BTreeMap::new();
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("compiler/src") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs")
                && path.file_name().is_some_and(|n| n != "tests.rs")
            {
                let text = std::fs::read_to_string(&path).expect("source");
                let code = text.split("#[cfg(test)]").next().unwrap_or_default();
                let code: String = code
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .map(|l| format!("{l}\n"))
                    .collect();
                out.insert(path.strip_prefix(&root).unwrap().to_path_buf(), code);
            }
        }
    }
    out
}

/// The modules named right after `prefix` (`prefix` `name` `::`, or each `name` of a
/// `prefix` `{a, b::c}` group).
fn segments(code: &str, prefix: &str) -> BTreeSet<String> {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_')
            .collect()
    };
    let mut found = BTreeSet::new();
    for (i, _) in code.match_indices(prefix) {
        let preceded = code[..i].chars().next_back();
        if preceded.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let rest = &code[i + prefix.len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let end = group
                .char_indices()
                .find(|&(_, c)| {
                    depth += i32::from(c == '{') - i32::from(c == '}');
                    depth < 0
                })
                .map_or(group.len(), |(k, _)| k);
            let mut item = String::new();
            let mut level = 0;
            for c in group[..end].chars().chain([',']) {
                level += i32::from(c == '{') - i32::from(c == '}');
                if c == ',' && level == 0 {
                    let name = ident(item.trim());
                    let after = &item.trim()[name.len()..];
                    if !name.is_empty() && (after.is_empty() || after.starts_with("::")) {
                        found.insert(name);
                    }
                    item.clear();
                } else {
                    item.push(c);
                }
            }
            continue;
        }
        let name = ident(rest);
        let after = &rest[name.len()..];
        if !name.is_empty() && (after.starts_with("::") || after.starts_with(';')) {
            found.insert(name);
        }
    }
    found
}

/// The first cycle of a directed graph, if any.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        match state.get(node) {
            Some(2) => return None,
            Some(1) => {
                let start = path.iter().position(|n| n == node).unwrap_or(0);
                let mut c = path[start..].to_vec();
                c.push(node.to_string());
                return Some(c);
            }
            _ => {}
        }
        state.insert(node.to_string(), 1);
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, graph, state, path) {
                return Some(c);
            }
        }
        path.pop();
        state.insert(node.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    graph
        .keys()
        .find_map(|n| visit(n, graph, &mut state, &mut Vec::new()))
}

fn parts(path: &Path) -> Vec<String> {
    path.with_extension("")
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect()
}

#[test]
fn the_module_graph_has_no_cycles() {
    let sources = sources();
    let mut top: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut siblings: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for (path, code) in &sources {
        let p = parts(path);
        if p[0] == "main" || p[0] == "cli" {
            continue;
        }
        let deps = segments(code, "crate::");
        top.entry(p[0].clone())
            .or_default()
            .extend(deps.iter().filter(|d| **d != p[0]).cloned());
        // Within a module: the file's node is its submodule (a file of `check/plant/` is node
        // `plant` of `check`); `super::` names a sibling only from a file whose parent is the
        // module itself.
        let (node, super_is_module) = match p.as_slice() {
            [_, leaf] if leaf != "mod" => (leaf.clone(), true),
            [_, sub, leaf] => (sub.clone(), leaf == "mod"),
            _ => continue,
        };
        // Paths through the module itself, and `super::` where it names the module.
        let through = if super_is_module { "super::" } else { "@@::" };
        let mut near = segments(
            &code.replace(&format!("crate::{}::", p[0]), through),
            through,
        );
        let exists = |n: &String| {
            sources.contains_key(&Path::new(&p[0]).join(format!("{n}.rs")))
                || sources.contains_key(&Path::new(&p[0]).join(n).join("mod.rs"))
        };
        near.retain(|n| n != &node && exists(n));
        siblings
            .entry(p[0].clone())
            .or_default()
            .entry(node)
            .or_default()
            .extend(near);
    }
    assert!(top.len() > 10, "the walk found the modules: {top:?}");
    assert_eq!(
        cycle(&top),
        None,
        "top-level modules import each other in a cycle"
    );
    for (module, graph) in &siblings {
        assert_eq!(
            cycle(graph),
            None,
            "files of `{module}` import each other in a cycle"
        );
    }
}

/// The runtime, the host library and the bench have no import cycle between their files
/// either (`crate::a` in `b.rs` and `crate::b` in `a.rs`, or `super::` from a sibling).
#[test]
fn no_crate_of_the_workspace_has_an_import_cycle() {
    for krate in ["runtime", "host", "bench"] {
        let sources = sources_of(krate);
        let modules: BTreeSet<String> = sources.keys().map(|p| parts(p)[0].clone()).collect();
        let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (path, code) in &sources {
            let node = parts(path)[0].clone();
            let mut deps = segments(code, "crate::");
            if parts(path).len() == 1 {
                deps.extend(segments(code, "super::"));
            }
            deps.retain(|d| *d != node && modules.contains(d) && d != "lib" && d != "main");
            graph.entry(node).or_default().extend(deps);
        }
        assert!(
            graph.len() > 3,
            "{krate}: the walk found its files: {graph:?}"
        );
        assert_eq!(
            cycle(&graph),
            None,
            "{krate}: files import each other in a cycle"
        );
    }
}

/// `check` is the first stage after parsing: it imports the shared vocabulary (the typed
/// model, diagnostics, the syntax tree, the names a crate can carry, the numeric door) and no
/// later stage, so that a stage's order is the import graph's.
#[test]
fn check_imports_no_later_stage() {
    let shared = ["check", "diag", "ir", "syntax", "names", "linalg"];
    let mut files = 0;
    for (path, code) in sources() {
        if !path.starts_with("check") {
            continue;
        }
        files += 1;
        let later: Vec<String> = segments(&code, "crate::")
            .into_iter()
            .filter(|m| !shared.contains(&m.as_str()))
            .collect();
        assert!(
            later.is_empty(),
            "{} imports {later:?}, a later stage",
            path.display()
        );
    }
    assert!(files > 10, "read check/");
}

/// Whether module `m` is a `#[cfg(test)]` module (the syntax-tree checks skip unit tests).
fn is_unit_test(m: &syn::ItemMod) -> bool {
    m.attrs
        .iter()
        .any(|a| a.path().is_ident("cfg") && a.to_token_stream().to_string().contains("test"))
}

/// The calls into the derive and design stages in one file's syntax tree: a call of a
/// function of `derive`, `design` or `mechanics` (by path or imported), or of a method that
/// extends a graph. Pure helpers (an index layout, a diagnostic's text) are allowed.
struct StageCalls {
    imported: BTreeSet<String>,
    found: Vec<String>,
}

const STAGES: &[&str] = &["derive", "design", "mechanics", "sanity", "verify", "fused"];
const STAGE_MODULES: &[&str] = &["fused", "sanity", "verify"];
const PURE: &[&str] = &["cov", "design_failed"];
const EXTENDING: &[&str] = &[
    "jacobian",
    "graph_of",
    "from_ir",
    "linearize",
    "add_estimations",
    "add_pulls",
];

impl StageCalls {
    fn is_function(name: &str) -> bool {
        name.starts_with(|c: char| c.is_ascii_lowercase())
            && !STAGE_MODULES.contains(&name)
            && !PURE.contains(&name)
    }
}

impl<'ast> syn::visit::Visit<'ast> for StageCalls {
    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        fn walk(tree: &syn::UseTree, in_stage: bool, out: &mut BTreeSet<String>) {
            match tree {
                syn::UseTree::Path(p) => {
                    let stage = in_stage || STAGES.contains(&p.ident.to_string().as_str());
                    walk(&p.tree, stage, out);
                }
                syn::UseTree::Name(n) if in_stage => {
                    out.insert(n.ident.to_string());
                }
                syn::UseTree::Rename(r) if in_stage => {
                    out.insert(r.rename.to_string());
                }
                syn::UseTree::Group(g) => g.items.iter().for_each(|t| walk(t, in_stage, out)),
                _ => {}
            }
        }
        walk(&u.tree, false, &mut self.imported);
    }

    fn visit_expr_call(&mut self, call: &'ast syn::ExprCall) {
        if let syn::Expr::Path(p) = &*call.func {
            let segs: Vec<String> = p
                .path
                .segments
                .iter()
                .map(|s| s.ident.to_string())
                .collect();
            let last = segs.last().cloned().unwrap_or_default();
            // `crate::design::f`, `icc::mechanics::f`, or through an import (`use
            // crate::design::{fused, linearize}`: `fused::f`, `linearize`); `design::run` in
            // cli/ is the subcommand's module.
            let rooted = matches!(segs[0].as_str(), "crate" | "icc")
                && segs[..segs.len() - 1]
                    .iter()
                    .any(|s| STAGES.contains(&s.as_str()));
            let staged = rooted || self.imported.contains(&segs[0]);
            if staged && StageCalls::is_function(&last) {
                self.found.push(format!("calls `{}`", segs.join("::")));
            }
        }
        syn::visit::visit_expr_call(self, call);
    }

    fn visit_expr_method_call(&mut self, call: &'ast syn::ExprMethodCall) {
        let name = call.method.to_string();
        if EXTENDING.contains(&name.as_str()) {
            self.found.push(format!("calls `.{name}(…)`"));
        }
        syn::visit::visit_expr_method_call(self, call);
    }

    fn visit_item_mod(&mut self, m: &'ast syn::ItemMod) {
        if !is_unit_test(m) {
            syn::visit::visit_item_mod(self, m);
        }
    }
}

/// The stages after design print what it made (#39): codegen, the runner generator, the
/// reports, the rigs and the subcommands call no function of `derive`, `design` or `mechanics`
/// and extend no graph; they read [`icc::Designed`] (its designs, its plants' `Equations`).
#[test]
fn later_stages_print_the_design_rather_than_recomputing_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let later = [
        "codegen",
        "simulate",
        "cli",
        "report.rs",
        "hardware.rs",
        "builder.rs",
        "sweep",
        "budget",
    ];
    let mut problems = Vec::new();
    let mut files = 0;
    for rel in sources().keys() {
        if !later.iter().any(|l| rel.starts_with(l)) {
            continue;
        }
        files += 1;
        let full = std::fs::read_to_string(root.join(rel)).unwrap();
        let file = syn::parse_file(&full).unwrap_or_else(|e| panic!("{}: {e}", rel.display()));
        let mut calls = StageCalls {
            imported: BTreeSet::new(),
            found: Vec::new(),
        };
        syn::visit::Visit::visit_file(&mut calls, &file);
        problems.extend(
            calls
                .found
                .into_iter()
                .map(|f| format!("{}: {f}", rel.display())),
        );
    }
    assert!(files > 20, "read the later stages ({files} files)");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The check above finds a stage call by path, by import and by method.
#[test]
fn stage_calls_are_found_by_path_import_and_method() {
    let code = "use crate::design::{linearize, fused};
        fn a() { crate::mechanics::aba(g, c, t); linearize(p, d, x); fused::cov(1, 0, 0); g.jacobian(&f, &x); other(); }";
    let mut calls = StageCalls {
        imported: BTreeSet::new(),
        found: Vec::new(),
    };
    syn::visit::Visit::visit_file(&mut calls, &syn::parse_file(code).unwrap());
    assert_eq!(
        calls.found,
        [
            "calls `crate::mechanics::aba`",
            "calls `linearize`",
            "calls `.jacobian(…)`"
        ]
    );
}

#[test]
fn subcommands_share_only_cli_common() {
    let sources = sources();
    let commands: Vec<&PathBuf> = sources
        .keys()
        .filter(|p| p.starts_with("cli") && !p.ends_with("mod.rs") && !p.ends_with("common.rs"))
        .collect();
    assert!(
        commands.len() >= 8,
        "one module per subcommand: {commands:?}"
    );
    for path in commands {
        let used = segments(&sources[path], "super::");
        assert!(
            used.iter().all(|m| m == "common"),
            "{} imports {used:?} (subcommands share cli/common.rs only)",
            path.display()
        );
    }
}

#[test]
fn plants_are_derived_in_one_place() {
    for (path, code) in sources() {
        let calls = code.contains("mechanics::derive(")
            || (path.starts_with("mechanics") && code.matches("derive(").count() > 1);
        let home = path == Path::new("derive.rs") || path == Path::new("mechanics/mod.rs");
        assert!(
            !calls || home,
            "{} derives a plant; later stages read icc::Derived",
            path.display()
        );
    }
}

#[test]
fn only_the_listed_modules_touch_the_file_system() {
    let allowed = [
        "builder.rs",
        "check/mod.rs",
        "codegen/mod.rs",
        "output.rs",
        "hardware.rs",
    ];
    for (path, code) in sources() {
        let touches = ["std::fs", "fs::", "File::create", "File::open"]
            .iter()
            .any(|k| code.contains(k));
        let listed = path.starts_with("cli")
            || path.starts_with("simulate")
            || path.starts_with("sweep")
            || path.starts_with("budget")
            || allowed.iter().any(|a| path == Path::new(a));
        assert!(
            !touches || listed,
            "{} touches the file system (ARCHITECTURE.md lists who may)",
            path.display()
        );
    }
}

#[test]
fn no_hand_written_rust_file_is_over_800_lines() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut stack = vec![root.clone()];
    let mut seen = 0;
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("dir") {
            let path = entry.expect("entry").path();
            let name = path.file_name().unwrap_or_default().to_string_lossy();
            if path.is_dir() {
                // Generated crates, build output and VCS data are not hand-written.
                let skip = name.starts_with("target")
                    || name.starts_with('.')
                    || path == root.join("generated");
                if !skip {
                    stack.push(path);
                }
            } else if name.ends_with(".rs") {
                seen += 1;
                let lines = std::fs::read_to_string(&path)
                    .expect("source")
                    .lines()
                    .count();
                assert!(
                    lines <= 800,
                    "{} has {lines} lines (split it: at most 800)",
                    path.display()
                );
            }
        }
    }
    assert!(seen > 100, "the walk found the sources ({seen})");
}

/// The functions of `code` (a file cut at its unit tests) as (name, lines), by counting braces
/// outside strings, character literals and comments from each `fn NAME` to its closing brace.
fn function_lengths(code: &str) -> Vec<(String, usize)> {
    let lines: Vec<&str> = code.lines().collect();
    let mut out = Vec::new();
    for (start, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let t = t.strip_prefix("pub(crate) ").unwrap_or(t);
        let t = t.strip_prefix("pub(super) ").unwrap_or(t);
        let t = t.strip_prefix("pub ").unwrap_or(t);
        let t = t.strip_prefix("const ").unwrap_or(t);
        let t = t.strip_prefix("unsafe ").unwrap_or(t);
        let Some(rest) = t.strip_prefix("fn ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() || line.trim_end().ends_with(';') {
            continue;
        }
        let (mut depth, mut opened) = (0i64, false);
        for (end, l) in lines.iter().enumerate().skip(start) {
            let code = l.split("//").next().unwrap_or_default();
            let (mut in_str, mut escaped) = (false, false);
            let chars: Vec<char> = code.chars().collect();
            let mut k = 0;
            while k < chars.len() {
                let c = chars[k];
                if in_str {
                    in_str = c != '"' || escaped;
                    escaped = c == '\\' && !escaped;
                } else if c == '"' {
                    in_str = true;
                } else if c == '\'' && chars.get(k + 2) == Some(&'\'') {
                    k += 2; // a character literal such as '{'
                } else if c == '{' {
                    depth += 1;
                    opened = true;
                } else if c == '}' {
                    depth -= 1;
                }
                k += 1;
            }
            if opened && depth <= 0 {
                out.push((name.clone(), end - start + 1));
                break;
            }
        }
    }
    out
}

#[test]
fn at_most_ten_functions_are_over_80_lines_and_no_stage_function() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut long = Vec::new();
    for path in sources().keys() {
        let text = std::fs::read_to_string(root.join(path)).expect("source");
        let code = text.split("#[cfg(test)]").next().unwrap_or_default();
        for (name, lines) in function_lengths(code) {
            if lines > 80 {
                long.push(format!("{}::{name} ({lines} lines)", path.display()));
            }
        }
    }
    // The pipeline's own stages: the one-function pipeline and every stage's entry.
    let stages = [
        "lib.rs::load",
        "lib.rs::load_str",
        "lib.rs::build",
        "check/mod.rs::check_file",
        "check/mod.rs::check_bytes",
        "check/mod.rs::check_bytes_with",
        "check/mod.rs::check_items",
        "derive.rs::derive",
        "design/mod.rs::design",
        "codegen/mod.rs::generate",
        "codegen/mod.rs::write",
        "codegen/mod.rs::write_crate",
    ];
    for f in &long {
        assert!(
            !stages.iter().any(|s| f.starts_with(&format!("{s} "))),
            "a stage function is over 80 lines: {f}"
        );
    }
    assert!(
        long.len() <= 10,
        "{} functions are over 80 lines (at most 10):\n{}",
        long.len(),
        long.join("\n")
    );
}

/// Across the workspace's hand-written crates (the runtime, the host library, the bench, the
/// tests' generator and the examples besides the compiler), functions over 80 lines stay at
/// at most ten (#39): the compiler's nine and the runtime's `care_schur`.
#[test]
fn at_most_ten_functions_in_the_workspace_are_over_80_lines() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut long = Vec::new();
    let mut files = 0;
    let mut stack: Vec<PathBuf> = [
        "compiler/src",
        "runtime/src",
        "host/src",
        "bench/src",
        "tests/src",
        "examples",
    ]
    .iter()
    .map(|d| root.join(d))
    .collect();
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("dir") {
            let path = entry.expect("entry").path();
            let name = path
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned();
            if path.is_dir() {
                if !name.starts_with("target") && !name.starts_with('.') {
                    stack.push(path);
                }
            } else if name.ends_with(".rs") && name != "tests.rs" {
                files += 1;
                let text = std::fs::read_to_string(&path).expect("source");
                let code = text.split("#[cfg(test)]").next().unwrap_or_default();
                for (f, lines) in function_lengths(code) {
                    if lines > 80 {
                        long.push(format!("{}::{f} ({lines} lines)", path.display()));
                    }
                }
            }
        }
    }
    assert!(files > 100, "{files} files read");
    assert!(
        long.len() <= 10,
        "{} functions are over 80 lines (at most 10):\n{}",
        long.len(),
        long.join("\n")
    );
}

#[test]
fn function_lengths_count_from_fn_to_its_closing_brace() {
    let code = "fn a() {\n    let s = \"}\";\n    let c = '{';\n    // }\n}\npub(crate) fn b(x: u8) -> u8 {\n    x\n}\nfn c();\n";
    assert_eq!(
        function_lengths(code),
        vec![("a".to_string(), 5), ("b".to_string(), 3)]
    );
}

use quote::ToTokens as _;

/// The kinds whose "How to add" list ARCHITECTURE.md keeps: the enum and the bullet's title.
const KINDS: &[(&str, &str)] = &[
    ("PlantKind", "A plant kind"),
    ("EstimatorKind", "An estimator"),
    ("Hold", "A hold"),
    ("Law", "A law"),
];

/// The partial matches on a kind in one file's syntax tree: a `matches!`, an `if let` or a
/// `let … else` naming one of its variants, or a `match` on it with a wildcard arm. A new
/// variant would fall silently into their "otherwise" (#39).
struct Partial<'a> {
    kind: &'a str,
    found: Vec<String>,
}

impl Partial<'_> {
    fn names(&self, tokens: &impl quote::ToTokens) -> bool {
        let text = tokens.to_token_stream().to_string();
        text.contains(&format!("{} ::", self.kind))
    }
}

impl<'ast> syn::visit::Visit<'ast> for Partial<'_> {
    fn visit_expr_match(&mut self, m: &'ast syn::ExprMatch) {
        let catch_all = |p: &syn::Pat| match p {
            syn::Pat::Wild(_) => true,
            syn::Pat::Ident(i) => i.subpat.is_none(),
            _ => false,
        };
        if m.arms.iter().any(|a| self.names(&a.pat)) && m.arms.iter().any(|a| catch_all(&a.pat)) {
            let on = m.expr.to_token_stream().to_string();
            self.found
                .push(format!("a match on `{on}` with a catch-all arm"));
        }
        syn::visit::visit_expr_match(self, m);
    }

    fn visit_macro(&mut self, mac: &'ast syn::Macro) {
        if mac.path.is_ident("matches") && self.names(&mac.tokens) {
            self.found.push(format!("matches!({})", mac.tokens));
        }
        syn::visit::visit_macro(self, mac);
    }

    fn visit_expr_let(&mut self, e: &'ast syn::ExprLet) {
        if self.names(&e.pat) {
            let pat = e.pat.to_token_stream().to_string();
            self.found.push(format!("if let {pat}"));
        }
        syn::visit::visit_expr_let(self, e);
    }

    fn visit_local(&mut self, l: &'ast syn::Local) {
        if l.init.as_ref().is_some_and(|i| i.diverge.is_some()) && self.names(&l.pat) {
            let pat = l.pat.to_token_stream().to_string();
            self.found.push(format!("let {pat} else"));
        }
        syn::visit::visit_local(self, l);
    }

    fn visit_item_mod(&mut self, m: &'ast syn::ItemMod) {
        // Unit tests may match as they like.
        if !is_unit_test(m) {
            syn::visit::visit_item_mod(self, m);
        }
    }
}

/// A kind answers for itself (#39): every match on a plant kind, an estimator kind, a hold or a law outside its
/// own `impl` is exhaustive, so adding a variant makes the compiler list each place that must
/// answer for it, and every file that names the kind is on ARCHITECTURE.md's "How to add" list
/// for it.
#[test]
fn kinds_are_matched_exhaustively_and_their_files_are_listed() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let architecture = std::fs::read_to_string(root.join("../../ARCHITECTURE.md")).unwrap();
    let mut problems = Vec::new();
    for (kind, title) in KINDS {
        let bullet: String = architecture
            .split("\n- **")
            .find(|b| b.starts_with(&format!("{title}**")))
            .unwrap_or_else(|| panic!("ARCHITECTURE.md has no \"How to add\" bullet `{title}`"))
            .to_string();
        for (rel, code) in sources() {
            let full = std::fs::read_to_string(root.join(&rel)).unwrap();
            let file = syn::parse_file(&full).unwrap_or_else(|e| panic!("{}: {e}", rel.display()));
            let mut partial = Partial {
                kind,
                found: Vec::new(),
            };
            syn::visit::Visit::visit_file(&mut partial, &file);
            for f in partial.found {
                problems.push(format!("{}: {f}", rel.display()));
            }
            let named = code.contains(&format!("{kind}::")) || code.contains(&format!("{kind} {{"));
            let listed = bullet.contains(&format!("`{}", rel.display()));
            if named && !listed {
                problems.push(format!(
                    "{} names `{kind}` but is not on ARCHITECTURE.md's list for {title}",
                    rel.display()
                ));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
