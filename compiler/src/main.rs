//! The `icc` command line.

use std::process::ExitCode;

use clap::Parser;

/// `println!` that ends quietly on a closed pipe (`icc linearize … | head -1`) instead of
/// panicking; any other write error is ignored too, as stdout is icc's report, not its output.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `print!` with the same rule as [`say!`].
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

mod cli;

use cli::{Cli, INTERNAL_ERROR, USER_ERROR};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { USER_ERROR } else { 0 });
        }
    };
    icc::output::cleanup_on_signal();
    // The front end is iterative where input size matters, but a roomy stack keeps the
    // remaining recursion (bounded by the nesting limits) far from the edge.
    let worker = std::thread::Builder::new()
        .stack_size(256 << 20)
        .spawn(move || cli::run(cli));
    match worker.map(|h| h.join()) {
        Ok(Ok(code)) => ExitCode::from(code),
        _ => {
            eprintln!(
                "internal error: icc stopped unexpectedly; please report this with the model file"
            );
            ExitCode::from(INTERNAL_ERROR)
        }
    }
}
