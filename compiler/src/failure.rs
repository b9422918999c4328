//! Why a command failed after its model loaded (a simulation, a sweep, a rig run): the user's
//! input or environment, or a bug in icc, each with its exit code (docs/cli.md). Loading has
//! its own [`crate::CheckError`], whose variants carry their codes the same way.

use crate::codegen::GenError;

/// A failure after loading.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Failure {
    /// The user's input or environment (a file that cannot be written, a rig that sends
    /// nothing, a simulation that went non-finite): exit code 1.
    User(String),
    /// icc produced or met something it never should (a runner that does not parse, a trace
    /// without a column icc wrote): exit code 2.
    Bug(String),
}

impl Failure {
    /// A bug of icc's, described by `message`.
    pub fn bug(message: impl Into<String>) -> Failure {
        Failure::Bug(message.into())
    }

    /// The process's exit code for this failure: 1 or 2.
    pub const fn exit_code(&self) -> u8 {
        match self {
            Failure::User(_) => 1,
            Failure::Bug(_) => 2,
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::User(m) => f.write_str(m),
            Failure::Bug(m) => write!(f, "internal error: {m}"),
        }
    }
}

impl std::error::Error for Failure {}

/// A message of a later stage's helpers is the user's to act on, unless it says otherwise.
impl From<String> for Failure {
    fn from(message: String) -> Failure {
        Failure::User(message)
    }
}

impl From<&str> for Failure {
    fn from(message: &str) -> Failure {
        Failure::User(message.to_string())
    }
}

/// For a caller that only reports the message (a benchmark, a test helper).
impl From<Failure> for String {
    fn from(f: Failure) -> String {
        f.to_string()
    }
}

/// Generating a crate keeps its distinction: icc's bug, or the model's to fix.
impl From<GenError> for Failure {
    fn from(e: GenError) -> Failure {
        match e {
            GenError::Bug(m) => Failure::Bug(m),
            other => Failure::User(other.to_string()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_failure_has_its_exit_code_and_a_bug_says_so() {
        let user = Failure::from("cannot write out/".to_string());
        assert_eq!(
            (user.exit_code(), user.to_string()),
            (1, "cannot write out/".into())
        );
        let bug = Failure::bug("no column");
        assert_eq!(
            (bug.exit_code(), bug.to_string()),
            (2, "internal error: no column".into())
        );
        assert_eq!(Failure::from(GenError::Bug("x".into())).exit_code(), 2);
        assert_eq!(Failure::from(GenError::NoPlant).exit_code(), 1);
    }
}
