//! Unit tests of the parser.

use super::*;

fn show(e: &Expr) -> String {
    match &e.kind {
        ExprKind::Number(v) => format!("{v}"),
        ExprKind::Quantity(v, u) => format!("{v}[{u}]"),
        ExprKind::Var(i) => i.name.clone(),
        ExprKind::Velocity(i) => format!("{}'", i.name),
        ExprKind::Neg(a) => format!("(-{})", show(a)),
        ExprKind::Binary(op, a, b) => {
            let o = match op {
                BinOp::Add => "+",
                BinOp::Sub => "-",
                BinOp::Mul => "*",
                BinOp::Div => "/",
                BinOp::Pow => "^",
            };
            format!("({} {o} {})", show(a), show(b))
        }
        ExprKind::Call(f, args) => format!(
            "{}({})",
            f.name,
            args.iter()
                .map(|a| show(&a.value))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        ExprKind::Tuple(v) => {
            format!("({})", v.iter().map(show).collect::<Vec<_>>().join(", "))
        }
        ExprKind::Matrix(rows) => format!(
            "[{}]",
            rows.iter()
                .map(|r| r.iter().map(show).collect::<Vec<_>>().join(", "))
                .collect::<Vec<_>>()
                .join("; ")
        ),
    }
}

fn parse_const(src: &str) -> String {
    let text = format!("plant p {{ const c = {src} }}");
    let file = parse_file(0, &text).expect("parses");
    let Item::Plant(b) = &file.items[0] else {
        panic!()
    };
    let PlantStmt::Const { value, .. } = &b.stmts[0].kind else {
        panic!()
    };
    show(value)
}

#[test]
fn precedence_table() {
    for (src, want) in [
        ("1 + 2 * 3", "(1 + (2 * 3))"),
        ("1 - 2 - 3", "((1 - 2) - 3)"),
        ("2 ^ 3 ^ 2", "(2 ^ (3 ^ 2))"),
        ("-a ^ 2", "(-(a ^ 2))"),
        ("a ^ -b", "(a ^ (-b))"),
        ("2 * -3", "(2 * (-3))"),
        ("-a * b", "((-a) * b)"),
        ("a / b / c", "((a / b) / c)"),
        ("1/2*(x)*y'^2", "(((1 / 2) * x) * (y' ^ 2))"),
        ("sin(alpha)^2", "(sin(alpha) ^ 2)"),
        ("5.15 deg", "5.15[deg]"),
        ("0.008 kg.m^2", "0.008[kg.m^2]"),
        ("2 m_p", "2"),
        ("(1, 2 s)", "(1, 2[s])"),
        ("[1, 2; 3, 4]", "[1, 2; 3, 4]"),
        ("diag(1, 1, 0, 0)", "diag(1, 1, 0, 0)"),
    ] {
        assert_eq!(parse_const(src), want, "{src}");
    }
}

#[test]
fn unit_on_next_line_is_not_a_unit() {
    let text = "plant p {\n params s { c = 0.85\n V = 2.9 }\n}";
    let file = parse_file(0, text).expect("parses");
    let Item::Plant(b) = &file.items[0] else {
        panic!()
    };
    let PlantStmt::Params { values, .. } = &b.stmts[0].kind else {
        panic!()
    };
    assert_eq!(values.len(), 2);
}

#[test]
fn deep_inputs_are_diagnostics() {
    let deep = format!(
        "plant p {{ const c = {}1{} }}",
        "(".repeat(100_000),
        ")".repeat(100_000)
    );
    assert!(parse_file(0, &deep).is_err());
    let long_pow = format!("plant p {{ const c = 2{} }}", "^2".repeat(10_000));
    assert!(parse_file(0, &long_pow).is_err());
    let negs = format!("plant p {{ const c = {}1 }}", "-".repeat(10_000));
    assert!(parse_file(0, &negs).is_err());
}

/// Every bracket form nested to the documented limit parses at once: no rule re-parses a
/// bracketed group (two alternatives sharing `"(" ~ expr` once made this 2^depth).
#[test]
fn nesting_to_the_limit_is_linear() {
    let d = MAX_NESTING - 4; // the plant's braces and one spare
    let forms = [
        format!("{}q{}", "(".repeat(d), ")".repeat(d)),
        format!("{}q{}", "(".repeat(d), ")^2".repeat(d)),
        format!("{}q{}", "sin(".repeat(d), ")".repeat(d)),
        format!("{}q{}", "[".repeat(d), "]".repeat(d)),
        format!("{}q{}", "(1, ".repeat(d), ")".repeat(d)),
        format!("{}q{}", "[1, ".repeat(d), "]".repeat(d)),
        format!("{}q{}", "f(x = ".repeat(d), ")".repeat(d)),
        format!("{}q{}", "(q + (".repeat(d / 2), "))".repeat(d / 2)),
    ];
    for form in &forms {
        let text = format!("plant p {{ potential = {form} }}");
        let start = std::time::Instant::now();
        assert!(parse_file(0, &text).is_ok(), "{form}");
        // A hang guard, not a speed goal: exponential backtracking takes hours here.
        assert!(start.elapsed().as_secs() < 5, "{form}");
    }
}
