//! Source text → owned AST with byte spans (pest grammar in `icm.pest`).

pub mod ast;
mod parse;

pub use parse::{parse_file, MAX_NESTING};
